r"""The segments of a desired hand path: straight lines, circular arcs and dwells.

The seeds' hand paths are straight parts with durations (000 §VII: A→B→…→F, five 0.75 m parts in
50 s) and straight or curved paths of 20 s (001/002 §VI); METHODS §6 builds them from these three
pieces, each moving at **constant speed** along its own geometry. With τ the time since the
segment start, clipped to [0, T] (T its duration):

* :class:`LineSegment` from s to e: :math:`p(\tau) = s + (\tau / T)(e - s)`, velocity
  :math:`(e - s) / T`.
* :class:`ArcSegment` about centre c, radius R, in the plane of unit normal n:
  :math:`p(\theta) = c + R(\cos\theta\, u_0 + \sin\theta\, v_0)` with θ linear in τ from
  θ_start to θ_end, velocity :math:`R \dot\theta (-\sin\theta\, u_0 + \cos\theta\, v_0)`
  (speed R |θ̇|).
* :class:`DwellSegment`: the hand holds still, velocity 0. Its position is that of its
  neighbours, so :class:`~avoidman_ros.core.trajectory.HandTrajectory` resolves it to a
  :class:`HoldSegment` at the previous end (or the first start).

Each segment may carry its own tool approach (a unit vector, constant over the segment; the
PA10 5-D task, METHODS §7) or leave the trajectory's default. The chain itself — continuity,
timing, the queries at B times — is :mod:`avoidman_ros.core.trajectory`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence, Union

import numpy as np


def _vector3(value: Sequence[float], name: str) -> np.ndarray:
    array = np.array(value, dtype=float)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be 3 finite numbers, got {np.asarray(value).tolist()}")
    array.setflags(write=False)
    return array


def check_unit_vector3(value: Sequence[float], name: str) -> np.ndarray:
    """Check a direction and normalise it.

    Args:
        value: Three finite numbers, not all (near) zero.
        name: What it is, for the error message.

    Returns:
        The unit vector, (3,), read-only.

    Raises:
        ValueError: Not 3 finite numbers, or a norm below 1e-12.
    """
    array = np.array(_vector3(value, name))
    norm = float(np.linalg.norm(array))
    if norm < 1e-12:
        raise ValueError(f"{name} must be a non-zero vector, got {array.tolist()}")
    array = array / norm
    array.setflags(write=False)
    return array


def _duration(value: float, name: str = "duration_s") -> float:
    number = float(value)
    if not np.isfinite(number) or number <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return number


@dataclass(frozen=True, eq=False)
class LineSegment:
    """Straight segment traversed at constant velocity.

    Attributes:
        start_m: Start point, shape (3,), m.
        end_m: End point, shape (3,), m.
        duration_s: Time to traverse it, s (> 0).
        approach: Tool approach on this segment, unit (3,), or None for the trajectory default.
    """

    start_m: np.ndarray
    end_m: np.ndarray
    duration_s: float
    approach: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "start_m", _vector3(self.start_m, "line start_m"))
        object.__setattr__(self, "end_m", _vector3(self.end_m, "line end_m"))
        object.__setattr__(self, "duration_s", _duration(self.duration_s, "line duration_s"))
        if self.approach is not None:
            object.__setattr__(self, "approach", check_unit_vector3(self.approach, "line approach"))

    @property
    def length_m(self) -> float:
        """Path length, m."""
        return float(np.linalg.norm(self.end_m - self.start_m))

    def compute_positions(self, local_times_s: np.ndarray) -> np.ndarray:
        """Positions at times since the segment start (clipped to [0, duration]), (B, 3) m."""
        fraction = np.clip(local_times_s / self.duration_s, 0.0, 1.0)[:, None]
        return self.start_m + fraction * (self.end_m - self.start_m)

    def compute_velocities(self, local_times_s: np.ndarray) -> np.ndarray:
        """Velocities (constant), (B, 3) m/s."""
        velocity = (self.end_m - self.start_m) / self.duration_s
        return np.broadcast_to(velocity, (local_times_s.shape[0], 3)).copy()


@dataclass(frozen=True, eq=False)
class ArcSegment:
    r"""Circular arc traversed at constant angular rate.

    The circle lies in the plane through ``center_m`` perpendicular to ``normal``. Its in-plane
    frame is :math:`u_0` = ``reference_axis`` projected on that plane and normalised, and
    :math:`v_0 = n \times u_0`; the point at angle θ is

    .. math:: p(\theta) = c + R(\cos\theta\, u_0 + \sin\theta\, v_0),

    so θ = 0 lies along the reference axis and θ grows counter-clockwise seen from the tip of
    ``normal`` (right-hand rule about n). θ runs linearly from ``start_angle_rad`` to
    ``end_angle_rad`` (either direction; |Δθ| may exceed 2π). For an arc in the xy plane with
    normal +z and reference +x, θ is the usual polar angle.

    Attributes:
        center_m: Circle centre, (3,) m.
        radius_m: Radius, m (> 0).
        start_angle_rad: θ at the segment start, rad.
        end_angle_rad: θ at the segment end, rad (≠ start).
        normal: Plane normal, unit (3,) (normalised on construction).
        duration_s: Time to traverse it, s (> 0).
        reference_axis: Direction of θ = 0 before projection, (3,); must not be parallel to the
            normal. Default world +x.
        approach: Tool approach on this segment, unit (3,), or None for the trajectory default.
        u0: In-plane unit vector of θ = 0, (3,) (derived).
        v0: In-plane unit vector of θ = π/2, (3,) (derived).
    """

    center_m: np.ndarray
    radius_m: float
    start_angle_rad: float
    end_angle_rad: float
    normal: np.ndarray
    duration_s: float
    reference_axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    approach: np.ndarray | None = None
    u0: np.ndarray = field(init=False, repr=False)
    v0: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center_m", _vector3(self.center_m, "arc center_m"))
        radius = float(self.radius_m)
        if not np.isfinite(radius) or radius <= 0.0:
            raise ValueError(f"arc radius_m must be a finite number > 0, got {self.radius_m!r}")
        object.__setattr__(self, "radius_m", radius)
        start, end = float(self.start_angle_rad), float(self.end_angle_rad)
        if not (np.isfinite(start) and np.isfinite(end)) or start == end:
            raise ValueError(f"arc angles must be finite and differ, got {start!r} and {end!r}")
        object.__setattr__(self, "start_angle_rad", start)
        object.__setattr__(self, "end_angle_rad", end)
        normal = check_unit_vector3(self.normal, "arc normal")
        object.__setattr__(self, "normal", normal)
        object.__setattr__(self, "duration_s", _duration(self.duration_s, "arc duration_s"))
        reference = np.array(_vector3(self.reference_axis, "arc reference_axis"))
        in_plane = reference - float(reference @ normal) * normal
        norm = float(np.linalg.norm(in_plane))
        if norm < 1e-9 * max(float(np.linalg.norm(reference)), 1e-300):
            raise ValueError(
                f"arc reference_axis {reference.tolist()} is parallel to the normal "
                f"{normal.tolist()}"
            )
        u0 = in_plane / norm
        v0 = np.cross(normal, u0)
        u0.setflags(write=False)
        v0.setflags(write=False)
        reference.setflags(write=False)
        object.__setattr__(self, "reference_axis", reference)
        object.__setattr__(self, "u0", u0)
        object.__setattr__(self, "v0", v0)
        if self.approach is not None:
            object.__setattr__(self, "approach", check_unit_vector3(self.approach, "arc approach"))

    @property
    def angular_rate_rad_s(self) -> float:
        """dθ/dt, rad/s (negative for a clockwise arc)."""
        return (self.end_angle_rad - self.start_angle_rad) / self.duration_s

    @property
    def length_m(self) -> float:
        """Path length R |Δθ|, m."""
        return self.radius_m * abs(self.end_angle_rad - self.start_angle_rad)

    @property
    def start_m(self) -> np.ndarray:
        """Start point, (3,) m."""
        return self.compute_positions(np.zeros(1))[0]

    @property
    def end_m(self) -> np.ndarray:
        """End point, (3,) m."""
        return self.compute_positions(np.array([self.duration_s]))[0]

    def _angles(self, local_times_s: np.ndarray) -> np.ndarray:
        local = np.clip(local_times_s, 0.0, self.duration_s)
        return self.start_angle_rad + self.angular_rate_rad_s * local

    def compute_positions(self, local_times_s: np.ndarray) -> np.ndarray:
        """Positions at times since the segment start (clipped to [0, duration]), (B, 3) m."""
        theta = self._angles(local_times_s)[:, None]
        return self.center_m + self.radius_m * (np.cos(theta) * self.u0 + np.sin(theta) * self.v0)

    def compute_velocities(self, local_times_s: np.ndarray) -> np.ndarray:
        """Velocities R θ̇ (−sin θ u0 + cos θ v0), (B, 3) m/s; speed R |θ̇| is constant."""
        theta = self._angles(local_times_s)[:, None]
        return (self.radius_m * self.angular_rate_rad_s) * (
            -np.sin(theta) * self.u0 + np.cos(theta) * self.v0
        )


@dataclass(frozen=True, eq=False)
class DwellSegment:
    """The hand holds still for a while.

    It holds at the end of the previous segment, or at the start of the next one when the dwell
    comes first.

    Attributes:
        duration_s: Dwell time, s (> 0).
        approach: Tool approach while dwelling, unit (3,), or None for the trajectory default.
    """

    duration_s: float
    approach: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "duration_s", _duration(self.duration_s, "dwell duration_s"))
        if self.approach is not None:
            object.__setattr__(
                self, "approach", check_unit_vector3(self.approach, "dwell approach")
            )

    @property
    def length_m(self) -> float:
        """Path length (0), m."""
        return 0.0


Segment = Union[LineSegment, ArcSegment, DwellSegment]


@dataclass(frozen=True)
class HoldSegment:
    """A :class:`DwellSegment` resolved to the position it holds.

    Attributes:
        position_m: The held position, (3,) m.
        duration_s: Dwell time, s.
    """

    position_m: np.ndarray
    duration_s: float

    def compute_positions(self, local_times_s: np.ndarray) -> np.ndarray:
        """The held position at every time, (B, 3) m."""
        return np.broadcast_to(self.position_m, (local_times_s.shape[0], 3)).copy()

    def compute_velocities(self, local_times_s: np.ndarray) -> np.ndarray:
        """Velocities (zero), (B, 3) m/s."""
        return np.zeros((local_times_s.shape[0], 3))
