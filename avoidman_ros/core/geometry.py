"""Convex obstacle primitives with batched signed distances and segment queries.

Robot links are capsules (segment ``a–b`` with radius ``r``). Every obstacle here is
a convex solid, so the distance from a link to an obstacle is the minimum, over the
link's segment, of the obstacle's signed distance, minus the link radius. This module
computes that minimum for the segment (radius 0); callers subtract their link radius.

All functions are batched over leading axes: points have shape ``(..., 3)``, segment
endpoints ``(..., 3)`` (broadcast against each other). All lengths are in metres.

Conventions:
    * Signed distance ``sd(x)``: Euclidean distance to the surface, negative inside.
    * Gradient: the unit vector ``∂sd/∂x``. Where ``sd`` is not differentiable (the
      centre of a sphere, the axis of a capsule, medial planes inside a box) any
      element of the subdifferential that is a unit vector is returned, never NaN.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Iterator, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from avoidman_ros.core import segment_kernels

FloatArray = NDArray[np.float64]

#: Bisection steps on ``[0, 1]`` for cylinder segment queries. They only have to
#: bracket the minimiser well enough (``2**-16 ≈ 1.5e-5``) for the rim Newton steps,
#: which converge quadratically from there; every other piece of the distance along
#: the segment has a closed-form candidate. (On 4e5 random segments 8 steps already
#: matched a 60-step bisection to 3e-15 m.)
BISECTION_ITERATIONS = 8

#: Newton steps on the rim-circle piece after bisection (1.5e-5 → 1e-10 → rounding).
RIM_NEWTON_STEPS = 4

# Orthonormality tolerance for user-supplied rotation matrices: loose enough for
# matrices computed from quaternions or rpy in float64, tight enough that the
# distance error it implies (~tolerance * size) is negligible.
_ROTATION_TOLERANCE = 1e-8

# Vectors shorter than this have no usable direction.
_TINY = 1e-300

_EYE3 = np.eye(3)
_EYE3.setflags(write=False)


# --------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------


# Reductions over a trailing axis of length 3 are slow in numpy (an order of magnitude
# on batch-sized arrays); explicit component arithmetic is used instead.


def _dot(u: FloatArray, v: FloatArray) -> FloatArray:
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]


def _norm(v: FloatArray) -> FloatArray:
    return np.sqrt(_dot(v, v))


def _max3(x: FloatArray) -> FloatArray:
    return np.maximum(np.maximum(x[..., 0], x[..., 1]), x[..., 2])


def _argmax3(x: FloatArray) -> NDArray[np.intp]:
    """Index of the largest component, lowest index on ties."""
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    return np.where((x0 >= x1) & (x0 >= x2), 0, np.where(x1 >= x2, 1, 2))


def _as_points(points: ArrayLike, name: str = "points") -> FloatArray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3), got shape {arr.shape}")
    return arr


def _as_segment(seg_start: ArrayLike, seg_end: ArrayLike) -> tuple[FloatArray, FloatArray]:
    start = _as_points(seg_start, "seg_start")
    end = _as_points(seg_end, "seg_end")
    try:
        start, end = np.broadcast_arrays(start, end)
    except ValueError:
        raise ValueError(
            f"seg_start and seg_end must broadcast, got shapes {start.shape} and {end.shape}"
        ) from None
    return start, end - start


def _normalize(v: FloatArray, fallback: ArrayLike) -> FloatArray:
    """Unit vector along ``v``; ``fallback`` (already unit) where ``v`` vanishes."""
    norm = _norm(v)[..., None]
    ok = norm > _TINY
    return np.where(ok, v / np.where(ok, norm, 1.0), fallback)


def _any_perpendicular(v: FloatArray) -> FloatArray:
    """A unit vector perpendicular to ``v`` (``+z`` where ``v`` is zero)."""
    # Crossing with the world axis least aligned with v keeps the result well conditioned.
    axis = _EYE3[_argmax3(-np.abs(v))]
    return _normalize(np.cross(v, axis), _EYE3[2])


def _sign_nonnegative(x: FloatArray) -> FloatArray:
    # sign(0) = +1 so that a valid (unit) subgradient is always produced.
    return np.where(x >= 0.0, 1.0, -1.0)


def _to_local(x: FloatArray, center: FloatArray, rotation: FloatArray) -> FloatArray:
    """World point → primitive frame. ``rotation`` may carry leading axes."""
    return _direction_to_local(x - center, rotation)


# Rotations of many vectors. A batched ``@`` of 1 × 3 by 3 × 3 matrices pays numpy's per-matrix
# overhead for every vector, so vectors are gathered into (N, 3) blocks multiplied by one matrix
# per primitive (one BLAS call each); the result equals the row-by-row product to rounding.


def _rotate_rows(v: FloatArray, rotation: FloatArray) -> FloatArray:
    """``v @ rotation`` for v (..., 3) and rotation (3, 3), or (..., K, 3) and (K, 3, 3)."""
    if rotation.ndim == 2:
        return (v.reshape(-1, 3) @ rotation).reshape(v.shape)
    if rotation.ndim == 3 and v.ndim >= 2 and v.shape[-2] == rotation.shape[0]:
        count = rotation.shape[0]
        blocks = np.moveaxis(v.reshape(-1, count, 3), 1, 0)  # (K, N, 3)
        return np.moveaxis(blocks @ rotation, 0, 1).reshape(v.shape)
    return (v[..., None, :] @ rotation)[..., 0, :]


def _direction_to_local(v: FloatArray, rotation: FloatArray) -> FloatArray:
    """``v @ R`` (components in the frame whose axes are R's columns)."""
    if rotation.ndim == 3 and v.ndim >= 2 and v.shape[-2] == 1 and rotation.shape[0] != 1:
        v = np.broadcast_to(v, v.shape[:-2] + (rotation.shape[0], 3))
    return _rotate_rows(v, rotation)


def _direction_to_world(v: FloatArray, rotation: FloatArray) -> FloatArray:
    """``R @ v``."""
    return _rotate_rows(v, np.swapaxes(rotation, -1, -2))


def _closest_fraction(start: FloatArray, direction: FloatArray, point: FloatArray) -> FloatArray:
    """Fraction in [0, 1] of the point of segment ``start + t*direction`` closest to ``point``."""
    length_sq = _dot(direction, direction)
    ok = length_sq > 0.0
    t = np.where(ok, _dot(point - start, direction) / np.where(ok, length_sq, 1.0), 0.0)
    return np.clip(t, 0.0, 1.0)


def _bits_per_round(size: int) -> int:
    """Bisection steps done per vectorised round (k-section with k = 2**bits).

    One round of k-section evaluates the slope at the k − 1 interior points of the
    bracket at once and keeps the sub-interval where its sign changes, which is exactly
    ``bits`` bisection steps (same dyadic points, same bracket) for a monotone slope.
    Small batches are dominated by numpy's per-call overhead, so they take more points
    per round and fewer rounds; large batches are dominated by arithmetic and bisect.
    """
    if size <= 64:
        return 4
    if size <= 512:
        return 2
    return 1


def _bisect_convex(slope_of_fraction, shape: tuple[int, ...], iterations: int):
    """Bracket the minimiser in [0, 1] of a convex ``φ(t)`` by bisection.

    ``slope_of_fraction(t)`` must return a value with the sign of some subgradient of
    ``φ`` at ``t``. Any selection of subgradients of a convex function is
    non-decreasing, so its sign change brackets the minimiser. An endpoint is the
    exact minimiser when the slope there already points outwards (this also covers
    zero-length segments, whose slope is 0, giving t* = 0).

    The bisection steps are grouped in rounds of k-section (:func:`_bits_per_round`);
    the bracket is the one plain bisection would give.

    Returns:
        ``(t, lo, hi)``: the estimate and a bracket ``lo <= t <= hi`` of width
        ``2**-iterations`` (or the exact endpoint, with a zero-width bracket).
    """
    ends = slope_of_fraction(np.broadcast_to(np.array([0.0, 1.0]).reshape((2,) + (1,) * len(shape)), (2,) + shape))
    slope_0, slope_1 = ends[0], ends[1]
    lo = np.zeros(shape)
    width = 1.0
    bits = _bits_per_round(int(np.prod(shape)))
    done = 0
    while done < iterations:
        step_bits = min(bits, iterations - done)
        sections = 1 << step_bits
        width /= sections
        if sections == 2:
            lo = lo + (slope_of_fraction(lo + width) < 0.0) * width
        else:
            offsets = (np.arange(1, sections, dtype=np.float64) * width).reshape((sections - 1,) + (1,) * len(shape))
            below = slope_of_fraction(lo + offsets) < 0.0
            lo = lo + np.count_nonzero(below, axis=0) * width
        done += step_bits
    at_start = slope_0 >= 0.0
    at_end = ~at_start & (slope_1 <= 0.0)
    hi = np.where(at_start, 0.0, np.where(at_end, 1.0, lo + width))
    lo = np.where(at_start, 0.0, np.where(at_end, 1.0, lo))
    return 0.5 * (lo + hi), lo, hi


def rpy_to_rotation(rpy: ArrayLike) -> FloatArray:
    """Rotation matrix from roll-pitch-yaw (URDF convention).

    ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``: rotations about the fixed X, Y, Z axes
    applied in that order, as in URDF ``<origin rpy="...">``.

    Args:
        rpy: Roll, pitch, yaw in rad, shape ``(..., 3)``.

    Returns:
        Rotation matrices, shape ``(..., 3, 3)``.
    """
    rpy = np.asarray(rpy, dtype=np.float64)
    if rpy.ndim == 0 or rpy.shape[-1] != 3:
        raise ValueError(f"rpy must have shape (..., 3), got shape {rpy.shape}")
    cr, cp, cy = np.cos(rpy[..., 0]), np.cos(rpy[..., 1]), np.cos(rpy[..., 2])
    sr, sp, sy = np.sin(rpy[..., 0]), np.sin(rpy[..., 1]), np.sin(rpy[..., 2])
    rows = (
        (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        (-sp, cp * sr, cp * cr),
    )
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def rotation_to_rpy(rotation: ArrayLike) -> FloatArray:
    """Roll-pitch-yaw (URDF convention) of a rotation matrix; inverse of :func:`rpy_to_rotation`.

    At gimbal lock (pitch = ±π/2) roll is set to 0 and the whole rotation about the
    vertical is put in yaw.

    Args:
        rotation: Rotation matrices, shape ``(..., 3, 3)``.

    Returns:
        Roll, pitch, yaw in rad, shape ``(..., 3)``, pitch in ``[-π/2, π/2]``.
    """
    r = np.asarray(rotation, dtype=np.float64)
    if r.ndim < 2 or r.shape[-2:] != (3, 3):
        raise ValueError(f"rotation must have shape (..., 3, 3), got shape {r.shape}")
    cos_pitch = np.hypot(r[..., 0, 0], r[..., 1, 0])
    pitch = np.arctan2(-r[..., 2, 0], cos_pitch)
    locked = cos_pitch < 1e-12
    roll = np.where(locked, 0.0, np.arctan2(r[..., 2, 1], r[..., 2, 2]))
    yaw = np.where(
        locked,
        np.arctan2(-r[..., 0, 1], r[..., 1, 1]),
        np.arctan2(r[..., 1, 0], r[..., 0, 0]),
    )
    return np.stack([roll, pitch, yaw], axis=-1)


# --------------------------------------------------------------------------------------
# Validation (errors name the field and what was expected)
# --------------------------------------------------------------------------------------


def _frozen(arr: FloatArray) -> FloatArray:
    arr = np.array(arr, dtype=np.float64)  # private copy: the dataclass is frozen
    arr.setflags(write=False)
    return arr


def _check_vector3(value: Any, name: str) -> FloatArray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 3 numbers, got {value!r}") from None
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return _frozen(arr)


def _check_length(value: Any, name: str, allow_zero: bool = False) -> float:
    bound = ">= 0" if allow_zero else "> 0"
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number {bound}, got {value!r}") from None
    if not np.isfinite(number) or number < 0.0 or (number == 0.0 and not allow_zero):
        raise ValueError(f"{name} must be {bound}, got {value!r}")
    return number


def _check_rotation(value: Any, name: str) -> FloatArray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 3x3 rotation matrix, got {value!r}") from None
    if arr.shape != (3, 3):
        raise ValueError(f"{name} must have shape (3, 3), got shape {arr.shape}")
    if (
        not np.all(np.isfinite(arr))
        or not np.allclose(arr.T @ arr, _EYE3, rtol=0.0, atol=_ROTATION_TOLERANCE)
        or np.linalg.det(arr) < 0.0
    ):
        raise ValueError(
            f"{name} must be a rotation matrix (R.T @ R = I within {_ROTATION_TOLERANCE:g}, "
            f"det R = +1), got {arr.tolist()}"
        )
    return _frozen(arr)


def _read_fields(
    d: Mapping[str, Any], type_name: str, required: Sequence[str], optional: Sequence[str] = ()
) -> dict[str, Any]:
    if not isinstance(d, Mapping):
        raise ValueError(f"{type_name} description must be a mapping, got {type(d).__name__}")
    if d.get("type", type_name) != type_name:
        raise ValueError(f"{type_name}.from_dict got type {d['type']!r}; expected {type_name!r}")
    allowed = set(required) | set(optional) | {"type"}
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise ValueError(
            f"{type_name}: unknown key(s) {', '.join(map(repr, unknown))}; "
            f"expected {', '.join(sorted(allowed - {'type'}))}"
        )
    missing = [key for key in required if key not in d]
    if missing:
        raise ValueError(f"{type_name}: missing key(s) {', '.join(map(repr, missing))}")
    return {key: d[key] for key in (*required, *optional) if key in d}


def _floats(arr: FloatArray) -> list[float]:
    # Plain Python floats so that yaml.safe_dump writes ordinary numbers.
    return [float(x) for x in arr]


# --------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SegmentDistance:
    """Closest approach between segments ``a + t(b − a)``, t ∈ [0, 1], and obstacles.

    Attributes:
        signed_distance_m: ``min_t sd(a + t(b − a))`` in m, shape ``(...,)``; negative
            when the segment penetrates. Subtract the link radius for a capsule link.
        segment_fraction: Minimising ``t*`` in [0, 1], shape ``(...,)``.
        segment_point_m: ``a + t*(b − a)`` in m, shape ``(..., 3)``.
        gradient: Unit ``∂sd/∂x`` at ``segment_point_m``, shape ``(..., 3)``: the
            direction in which moving that point increases the distance fastest.
    """

    signed_distance_m: FloatArray
    segment_fraction: FloatArray
    segment_point_m: FloatArray
    gradient: FloatArray


# --------------------------------------------------------------------------------------
# Primitives
# --------------------------------------------------------------------------------------


class Primitive(abc.ABC):
    """Convex 3-D obstacle.

    Subclasses implement vectorised kernels whose parameters broadcast, so that
    :class:`ObstacleSet` can evaluate several primitives of one type in a single call
    (parameters with a leading axis ``K``, queries with a matching axis).
    """

    type_name: ClassVar[str]

    # -- kernels -----------------------------------------------------------------------

    @abc.abstractmethod
    def _kernel_parameters(self) -> dict[str, FloatArray]:
        """Parameters passed to the kernels as keyword arguments."""

    @staticmethod
    @abc.abstractmethod
    def _point_kernel(points: FloatArray, **params: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Signed distance ``(...,)`` and unit gradient ``(..., 3)``."""

    @staticmethod
    @abc.abstractmethod
    def _segment_kernel(
        start: FloatArray, direction: FloatArray, **params: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Signed distance, fraction, point, gradient for segments ``start + t*direction``."""

    # -- public API --------------------------------------------------------------------

    def compute_signed_distance(self, points: ArrayLike) -> FloatArray:
        """Exact Euclidean signed distance of points to the primitive.

        Args:
            points: Query points in m, shape ``(..., 3)``.

        Returns:
            Signed distance in m, shape ``(...,)``, negative inside.
        """
        return self.compute_signed_distance_and_gradient(points)[0]

    def compute_signed_distance_and_gradient(
        self, points: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """Signed distance and its gradient with respect to the point.

        Args:
            points: Query points in m, shape ``(..., 3)``.

        Returns:
            Tuple ``(sd, gradient)``: signed distance in m, shape ``(...,)``, and the
            unit vector ``∂sd/∂x``, shape ``(..., 3)`` (outward normal of the nearest
            surface point; a unit subgradient where ``sd`` has a kink).
        """
        return self._point_kernel(_as_points(points), **self._kernel_parameters())

    def compute_segment_distance(self, seg_start: ArrayLike, seg_end: ArrayLike) -> SegmentDistance:
        """Minimum of the signed distance over segments ``a + t(b − a)``, t ∈ [0, 1].

        Args:
            seg_start: Segment starts ``a`` in m, shape ``(..., 3)``.
            seg_end: Segment ends ``b`` in m, shape ``(..., 3)``, broadcast with ``a``.

        Returns:
            The closest approach, arrays of the broadcast batch shape.
        """
        start, direction = _as_segment(seg_start, seg_end)
        result = self._segment_kernel(start, direction, **self._kernel_parameters())
        return SegmentDistance(*(np.asarray(x, dtype=np.float64) for x in result))

    @abc.abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """Plain-type description (YAML-ready), readable by :func:`primitive_from_dict`."""

    @classmethod
    @abc.abstractmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Primitive:
        """Inverse of :meth:`to_dict`; the ``type`` key is optional but must match."""


@dataclass(frozen=True, eq=False)
class Sphere(Primitive):
    """Solid ball.

    Attributes:
        center_m: Centre in m, shape ``(3,)``.
        radius_m: Radius in m, > 0.
    """

    center_m: FloatArray
    radius_m: float

    type_name: ClassVar[str] = "sphere"

    def __post_init__(self) -> None:
        object.__setattr__(self, "center_m", _check_vector3(self.center_m, "sphere center_m"))
        object.__setattr__(self, "radius_m", _check_length(self.radius_m, "sphere radius_m"))

    def _kernel_parameters(self) -> dict[str, FloatArray]:
        return {"center": self.center_m, "radius": np.float64(self.radius_m)}

    @staticmethod
    def _point_kernel(points, center, radius):
        offset = points - center
        sd = _norm(offset) - radius
        return sd, _normalize(offset, _EYE3[2])

    @staticmethod
    def _segment_kernel(start, direction, center, radius):
        t = _closest_fraction(start, direction, center)
        point = start + t[..., None] * direction
        offset = point - center
        sd = _norm(offset) - radius
        # Segment through the centre: moving sideways is the fastest way out.
        gradient = _normalize(offset, _any_perpendicular(direction))
        return sd, t, point, gradient

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": self.type_name,
            "center_m": _floats(self.center_m),
            "radius_m": self.radius_m,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Sphere:
        return cls(**_read_fields(d, cls.type_name, ("center_m", "radius_m")))


def _box_sd_local(p: FloatArray, half_extents: FloatArray) -> FloatArray:
    excess = np.abs(p) - half_extents
    outside = np.maximum(excess, 0.0)
    return _norm(outside) + np.minimum(_max3(excess), 0.0)


def _box_point_local(p: FloatArray, half_extents: FloatArray) -> tuple[FloatArray, FloatArray]:
    excess = np.abs(p) - half_extents
    outside_excess = np.maximum(excess, 0.0)
    outside_norm = _norm(outside_excess)
    largest = _max3(excess)
    sd = outside_norm + np.minimum(largest, 0.0)
    sign = _sign_nonnegative(p)
    outside = largest > 0.0
    gradient_outside = sign * outside_excess / np.where(outside, outside_norm, 1.0)[..., None]
    # Inside (and on the surface) sd = max_i excess_i: the nearest face's normal.
    gradient_inside = sign * _EYE3[_argmax3(excess)]
    return sd, np.where(outside[..., None], gradient_outside, gradient_inside)


#: Outside gap (m) below which :func:`_box_segment_fraction` also tries the inside minimiser:
#: rounding of F(t*) = 0 leaves ~1e-16 × the coordinates, far below this for any scene of
#: metres (a real gap this small changes nothing: the better candidate is kept).
_TOUCH_TOLERANCE_M = 1e-12


def _box_segment_fraction(a: FloatArray, d: FloatArray, h: FloatArray) -> FloatArray:
    """Minimiser ``t*`` in [0, 1] of ``sd(a + t d)`` for a box of half extents ``h``, exact.

    All arguments are (N, 3) in box coordinates. Two convex problems, both closed form:

    * Outside. ``F(t) = Σ_i max(|a_i + t d_i| − h_i, 0)²`` is the squared distance
      wherever the segment is outside the box. It is convex and C¹, and its derivative
      ``F'(t)/2 = Σ_i (p_i − clip(p_i, −h_i, h_i)) d_i`` is non-decreasing and linear
      between the knots {0, 1, (±h_i − a_i)/d_i}. So the minimiser is the first knot
      where F' ≥ 0 (t = 0 when F'(0) ≥ 0), or the root of the line through the two
      knots that bracket the sign change: exact, no search.
    * Inside. Where F reaches 0 (the segment touches or enters the box), sd along the
      segment is minimised inside the box, where it equals
      ``M(t) = max_i (|a_i + t d_i| − h_i)``, the maximum of six affine functions (and
      M ≤ sd everywhere). Per axis one of them rises (slope |d_i|) and one falls; a
      minimum of such a maximum lies at t ∈ {0, 1} or where a rising line crosses a
      falling one (9 pairs, the vertex of each |·| included), and a plateau of a flat
      piece always contains such a crossing or an endpoint. Every candidate is
      evaluated exactly and the best kept.

    Ties resolve to the smallest candidate index, t = 0 first (zero-length segments give
    t* = 0).
    """
    count = a.shape[0]
    moving = np.flatnonzero(d.any(axis=1))
    if moving.size < count:
        # Zero-length segments (coincident joint origins, e.g. the PA10's shoulder and wrist):
        # every candidate ties and t* = 0, as the general path below would return.
        t = np.zeros(count)
        if moving.size:
            t[moving] = _box_segment_fraction(a[moving], d[moving], h[moving])
        return t
    if count <= _BOX_SCALAR_ROWS:
        rows = zip(a.tolist(), d.tolist(), h.tolist())
        return np.array([_box_segment_fraction_scalar(*row) for row in rows], dtype=np.float64).reshape(count)
    knots = np.zeros((count, 8))
    knots[:, 1] = 1.0
    moving_axes = d != 0.0
    # Breakpoints (±h_i − a_i)/d_i; an axis the segment does not move along has none (0).
    np.divide(h - a, d, out=knots[:, 2:5], where=moving_axes)
    np.divide(-h - a, d, out=knots[:, 5:8], where=moving_axes)
    np.minimum(np.maximum(knots, 0.0, out=knots), 1.0, out=knots)
    knots.sort(axis=1)
    a3, d3, h3 = a[:, None, :], d[:, None, :], h[:, None, :]
    p = a3 + knots[:, :, None] * d3  # (N, 8, 3)
    outside = p - np.minimum(np.maximum(p, -h3), h3)
    outside *= d3
    slope = outside[..., 0] + outside[..., 1] + outside[..., 2]
    rising = (slope < 0.0).sum(axis=1)  # index of the first knot with F' >= 0
    rows = np.arange(count)
    upper = np.minimum(rising, 7)
    lower = np.maximum(rising - 1, 0)
    t_lo, t_hi = knots[rows, lower], knots[rows, upper]
    s_lo, s_hi = slope[rows, lower], slope[rows, upper]
    jump = s_hi - s_lo
    # jump > 0 wherever the sign changes between the two knots; elsewhere the fraction is 0.
    fraction = np.minimum(np.maximum(-s_lo / np.where(jump > 0.0, jump, np.inf), 0.0), 1.0)
    t = t_lo + (t_hi - t_lo) * fraction
    q = a + t[:, None] * d
    gap = q - np.minimum(np.maximum(q, -h), h)
    # F(t) = 0 up to rounding: the segment may touch or enter the box. The inside minimiser
    # is then a second candidate, kept only where its exact sd is lower.
    touching = np.flatnonzero(_dot(gap, gap) <= _TOUCH_TOLERANCE_M * _TOUCH_TOLERANCE_M)
    if touching.size:
        a_in, d_in, h_in = a[touching], d[touching], h[touching]
        t_in = _box_inside_fraction(a_in, d_in, h_in)
        t_out = t[touching]
        better = _box_sd_local(a_in + t_in[:, None] * d_in, h_in) < _box_sd_local(a_in + t_out[:, None] * d_in, h_in)
        t[touching] = np.where(better, t_in, t_out)
    return t


#: Up to this many rows :func:`_box_segment_fraction` runs the same arithmetic on Python floats
#: (:func:`_box_segment_fraction_scalar`): for one or two segments numpy's per-call overhead
#: (about 60 array operations) costs more than the arithmetic itself.
_BOX_SCALAR_ROWS = 2


def _box_segment_fraction_scalar(a: Sequence[float], d: Sequence[float], h: Sequence[float]) -> float:
    """:func:`_box_segment_fraction` for one segment, on Python floats, operation for operation.

    Every operation is the IEEE-rounded counterpart of the vectorised one, in the same order,
    so both return the same float (test_vectorised checks equality).
    """
    knots = [0.0, 1.0]
    for sign in (1.0, -1.0):
        for i in range(3):
            value = (sign * h[i] - a[i]) / d[i] if d[i] != 0.0 else 0.0
            knots.append(min(max(value, 0.0), 1.0))
    knots.sort()
    slopes = []
    for knot in knots:
        total = 0.0
        for i in range(3):
            p = a[i] + knot * d[i]
            outside = (p - min(max(p, -h[i]), h[i])) * d[i]
            total = outside if i == 0 else total + outside
        slopes.append(total)
    rising = sum(1 for slope in slopes if slope < 0.0)
    upper, lower = min(rising, 7), max(rising - 1, 0)
    jump = slopes[upper] - slopes[lower]
    fraction = min(max(-slopes[lower] / (jump if jump > 0.0 else math.inf), 0.0), 1.0)
    t = knots[lower] + (knots[upper] - knots[lower]) * fraction
    gap_sq = 0.0
    for i in range(3):
        q = a[i] + t * d[i]
        gap = q - min(max(q, -h[i]), h[i])
        gap_sq = gap * gap if i == 0 else gap_sq + gap * gap
    if gap_sq > _TOUCH_TOLERANCE_M * _TOUCH_TOLERANCE_M:
        return t
    speed = [abs(x) for x in d]
    direction_sign = [1.0 if x >= 0.0 else -1.0 for x in d]
    rise = [direction_sign[i] * a[i] - h[i] for i in range(3)]
    fall = [-direction_sign[i] * a[i] - h[i] for i in range(3)]
    candidates = [0.0, 1.0]
    for i in range(3):
        for j in range(3):
            denominator = speed[i] + speed[j]
            value = (fall[j] - rise[i]) / denominator if denominator > 0.0 else 0.0
            candidates.append(min(max(value, 0.0), 1.0))
    best, best_value = 0.0, math.inf
    for candidate in candidates:
        excess = [abs(a[i] + candidate * d[i]) - h[i] for i in range(3)]
        value = max(max(excess[0], excess[1]), excess[2])
        if value < best_value:
            best, best_value = candidate, value

    def box_sd(fraction: float) -> float:
        excess = [abs(a[i] + fraction * d[i]) - h[i] for i in range(3)]
        outside = [max(x, 0.0) for x in excess]
        norm = math.sqrt(outside[0] * outside[0] + outside[1] * outside[1] + outside[2] * outside[2])
        return norm + min(max(max(excess[0], excess[1]), excess[2]), 0.0)

    return best if box_sd(best) < box_sd(t) else t


def _box_inside_fraction(a: FloatArray, d: FloatArray, h: FloatArray) -> FloatArray:
    """Minimiser in [0, 1] of ``max_i (|a_i + t d_i| − h_i)`` (see :func:`_box_segment_fraction`)."""
    count = a.shape[0]
    speed = np.abs(d)
    direction_sign = np.where(d >= 0.0, 1.0, -1.0)
    rise_intercept = direction_sign * a - h  # rising line of axis i: rise_intercept_i + speed_i t
    fall_intercept = -direction_sign * a - h  # falling line of axis j: fall_intercept_j − speed_j t
    denominator = speed[:, :, None] + speed[:, None, :]  # (N, i, j)
    ok = denominator > 0.0
    crossing = np.where(
        ok, (fall_intercept[:, None, :] - rise_intercept[:, :, None]) / np.where(ok, denominator, 1.0), 0.0
    )
    candidates = np.empty((count, 11))
    candidates[:, 0] = 0.0
    candidates[:, 1] = 1.0
    candidates[:, 2:] = crossing.reshape(count, 9)
    np.clip(candidates, 0.0, 1.0, out=candidates)
    p = a[:, None, :] + candidates[:, :, None] * d[:, None, :]
    excess = np.abs(p) - h[:, None, :]
    value = _max3(excess)
    return candidates[np.arange(count), np.argmin(value, axis=1)]




@dataclass(frozen=True, eq=False)
class Box(Primitive):
    """Solid oriented box.

    Attributes:
        center_m: Centre in m, shape ``(3,)``.
        half_extents_m: Half side lengths along the box axes in m, shape ``(3,)``, > 0.
        rotation: Box axes in the world frame (columns), shape ``(3, 3)``.
    """

    center_m: FloatArray
    half_extents_m: FloatArray
    rotation: FloatArray = field(default_factory=lambda: np.eye(3))

    type_name: ClassVar[str] = "box"

    def __post_init__(self) -> None:
        object.__setattr__(self, "center_m", _check_vector3(self.center_m, "box center_m"))
        half = _check_vector3(self.half_extents_m, "box half_extents_m")
        if np.any(half <= 0.0):
            raise ValueError(f"box half_extents_m must all be > 0, got {half.tolist()}")
        object.__setattr__(self, "half_extents_m", half)
        object.__setattr__(self, "rotation", _check_rotation(self.rotation, "box rotation"))

    def _kernel_parameters(self) -> dict[str, FloatArray]:
        return {
            "center": self.center_m,
            "rotation": self.rotation,
            "half_extents": self.half_extents_m,
        }

    @staticmethod
    def _point_kernel(points, center, rotation, half_extents):
        sd, gradient = _box_point_local(_to_local(points, center, rotation), half_extents)
        return sd, _direction_to_world(gradient, rotation)

    @staticmethod
    def _segment_kernel(start, direction, center, rotation, half_extents):
        """Closest approach of segments to the box, exact (no iteration).

        ``φ(t) = sd(a + t(b − a))`` is convex (sd of a convex set is convex) and, in
        box coordinates, piecewise simple (:func:`_box_segment_fraction`), so its
        minimiser has a closed form on each piece.
        """
        a = _to_local(start, center, rotation)
        d = _direction_to_local(direction, rotation)
        if a.shape != d.shape:
            a, d = np.broadcast_arrays(a, d)
        h = half_extents if np.shape(half_extents) == a.shape else np.broadcast_to(half_extents, a.shape)
        shape = a.shape[:-1]
        t = _box_segment_fraction(a.reshape(-1, 3), d.reshape(-1, 3), h.reshape(-1, 3)).reshape(shape)
        sd, gradient = _box_point_local(a + t[..., None] * d, h)
        point = start + t[..., None] * direction
        return sd, t, point, _direction_to_world(gradient, rotation)

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": self.type_name,
            "center_m": _floats(self.center_m),
            "half_extents_m": _floats(self.half_extents_m),
            "rpy_rad": _floats(rotation_to_rpy(self.rotation)),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Box:
        f = _read_fields(d, cls.type_name, ("center_m", "half_extents_m"), ("rpy_rad",))
        rpy = _check_vector3(f.pop("rpy_rad", (0.0, 0.0, 0.0)), "box rpy_rad")
        return cls(**f, rotation=rpy_to_rotation(rpy))


def _cylinder_sd_local(p: FloatArray, radius: FloatArray, half_length: FloatArray) -> FloatArray:
    radial_excess = np.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2) - radius
    axial_excess = np.abs(p[..., 2]) - half_length
    return np.hypot(np.maximum(radial_excess, 0.0), np.maximum(axial_excess, 0.0)) + np.minimum(
        np.maximum(radial_excess, axial_excess), 0.0
    )


def _cylinder_point_local(p: FloatArray, radius: FloatArray, half_length: FloatArray):
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    rho = np.hypot(x, y)
    radial_excess = rho - radius
    axial_excess = np.abs(z) - half_length
    out_r = np.maximum(radial_excess, 0.0)
    out_z = np.maximum(axial_excess, 0.0)
    outside_norm = np.hypot(out_r, out_z)
    sd = outside_norm + np.minimum(np.maximum(radial_excess, axial_excess), 0.0)

    # On the axis every radial direction is a subgradient; the local x axis is one.
    on_axis = rho <= _TINY
    inverse_rho = 1.0 / np.where(on_axis, 1.0, rho)
    e_rho_x = np.where(on_axis, 1.0, x * inverse_rho)
    e_rho_y = np.where(on_axis, 0.0, y * inverse_rho)
    # Outside: (out_r e_ρ + out_z e_z) / |(out_r, out_z)|; inside (and on the surface) the
    # nearer face's normal: e_ρ where the radial excess is the larger, else e_z.
    outside = outside_norm > 0.0
    inverse_norm = 1.0 / np.where(outside, outside_norm, 1.0)
    radial_inside = radial_excess >= axial_excess
    weight_rho = np.where(outside, out_r * inverse_norm, radial_inside)
    weight_z = np.where(outside, out_z * inverse_norm, ~radial_inside) * _sign_nonnegative(z)
    gradient = np.empty(p.shape)
    np.multiply(weight_rho, e_rho_x, out=gradient[..., 0])
    np.multiply(weight_rho, e_rho_y, out=gradient[..., 1])
    gradient[..., 2] = weight_z
    return sd, gradient


def _cylinder_segment_fraction(
    a: FloatArray, d: FloatArray, radius: FloatArray, half_length: FloatArray, iterations: int
) -> FloatArray:
    """Minimiser ``t*`` of ``sd(a + t d)`` for the cylinder, (N, 3) local coordinates, (N,) sizes.

    Fast exact case first: a segment that lies within the slab |z| ≤ h (both ends) and whose
    closest approach to the axis line stays outside the radius is outside the cylinder
    everywhere with sd = ρ(t) − r, so t* is that closest approach (clamped to [0, 1]). The other
    segments take the general search (:func:`_cylinder_general_fraction`).
    """
    az, dz = a[:, 2], d[:, 2]
    dd_radial = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    ad_radial = a[:, 0] * d[:, 0] + a[:, 1] * d[:, 1]
    aa_radial = a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1]
    t_side = np.minimum(np.maximum(-ad_radial / np.where(dd_radial > 0.0, dd_radial, np.inf), 0.0), 1.0)
    rho_side_sq = aa_radial + t_side * (2.0 * ad_radial + t_side * dd_radial)
    side_only = (
        (np.abs(az) <= half_length) & (np.abs(az + dz) <= half_length) & (rho_side_sq > radius * radius)
    )
    t = t_side
    rest = np.flatnonzero(~side_only)
    if rest.size:
        t[rest] = _cylinder_general_fraction(a[rest], d[rest], radius[rest], half_length[rest], iterations)
    return t


def _cylinder_general_fraction(
    a: FloatArray, d: FloatArray, radius: FloatArray, half_length: FloatArray, iterations: int
) -> FloatArray:
    """The general search of :meth:`Cylinder._segment_kernel` (docstring there), (N, 3) -> (N,)."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
    dd_radial = dx * dx + dy * dy
    ad_radial = ax * dx + ay * dy
    aa_radial = ax * ax + ay * ay
    minus_dz = -dz

    def slope_of_fraction(t):
        # With ρ(t)² = |a_xy|² + 2t a_xy·d_xy + t²|d_xy|², the radial rate is
        # (a_xy·d_xy + t|d_xy|²)/ρ; on the axis 0 is a valid radial subgradient.
        radial_dot = ad_radial + t * dd_radial
        rho = np.sqrt(np.maximum(aa_radial + t * (ad_radial + radial_dot), 0.0))
        z = az + t * dz
        radial_excess = rho - radius
        axial_excess = np.abs(z) - half_length
        axial_rate = np.where(z >= 0.0, dz, minus_dz)
        slope_outside = np.maximum(radial_excess, 0.0) * (
            radial_dot / np.maximum(rho, _TINY)
        ) + np.maximum(axial_excess, 0.0) * axial_rate
        # Inside only the sign matters, and radial_dot has the radial rate's sign.
        slope_inside = np.where(radial_excess >= axial_excess, radial_dot, axial_rate)
        outside = np.maximum(radial_excess, axial_excess) > 0.0
        return np.where(outside, slope_outside, slope_inside)

    t_bisect, lo, hi = _bisect_convex(slope_of_fraction, ad_radial.shape, iterations)

    # Newton on g(t) = (ρ − r)² + (|z| − h)², the squared distance to the nearer
    # rim circle, with the rim side fixed at the bracket.
    z_side = np.where(az + t_bisect * dz >= 0.0, 1.0, -1.0)
    t_rim = t_bisect
    for _ in range(RIM_NEWTON_STEPS):
        radial_dot = ad_radial + t_rim * dd_radial
        rho_sq = aa_radial + t_rim * (ad_radial + radial_dot)
        rho = np.maximum(np.sqrt(np.maximum(rho_sq, 0.0)), _TINY)
        rho_rate = radial_dot / rho
        rho_curvature = np.maximum(dd_radial - rho_rate * rho_rate, 0.0) / rho
        radial_excess = rho - radius
        axial_excess = z_side * (az + t_rim * dz) - half_length
        g_rate = radial_excess * rho_rate + axial_excess * z_side * dz
        g_curvature = rho_rate * rho_rate + radial_excess * rho_curvature + dz * dz
        ok = g_curvature > 0.0
        step = np.where(ok, g_rate / np.where(ok, g_curvature, 1.0), 0.0)
        t_rim = np.clip(t_rim - step, lo, hi)

    ok = dd_radial > 0.0
    t_side = np.where(ok, -ad_radial / np.where(ok, dd_radial, 1.0), 0.0)
    ok = dz != 0.0
    t_mid_plane = np.where(ok, -az / np.where(ok, dz, 1.0), 0.0)
    candidates = [t_bisect, t_rim, t_side, t_mid_plane]
    # ρ(t) = r + σ(a_z + t d_z) − h, squared: a quadratic α t² + 2β t + γ = 0 per σ.
    for sigma in (1.0, -1.0):
        c = radius - half_length + sigma * az
        m = sigma * dz
        alpha = dd_radial - m * m
        beta = ad_radial - c * m
        gamma = aa_radial - c * c
        disc = np.sqrt(np.maximum(beta * beta - alpha * gamma, 0.0))
        # Roots q/α and γ/q with q = −(β + sign(β)·√disc) avoid cancellation.
        q = -(beta + np.where(beta >= 0.0, disc, -disc))
        ok = alpha != 0.0
        candidates.append(np.where(ok, q / np.where(ok, alpha, 1.0), 0.0))
        ok = q != 0.0
        candidates.append(np.where(ok, gamma / np.where(ok, q, 1.0), 0.0))
    candidates = np.clip(np.stack(candidates), 0.0, 1.0)
    sd = _cylinder_sd_local(a + candidates[..., None] * d, radius, half_length)
    # Bisection result first: it wins ties, so t* = 0 for zero-length segments.
    t = np.take_along_axis(candidates, np.argmin(sd, axis=0)[None], axis=0)[0]
    return t


@dataclass(frozen=True, eq=False)
class Cylinder(Primitive):
    """Solid finite cylinder with flat caps.

    Attributes:
        center_m: Centre in m, shape ``(3,)``.
        radius_m: Radius in m, > 0.
        half_length_m: Half the length along the axis in m, > 0.
        rotation: Cylinder frame in the world (columns); the axis is ``rotation[:, 2]``.
    """

    center_m: FloatArray
    radius_m: float
    half_length_m: float
    rotation: FloatArray = field(default_factory=lambda: np.eye(3))

    type_name: ClassVar[str] = "cylinder"

    def __post_init__(self) -> None:
        object.__setattr__(self, "center_m", _check_vector3(self.center_m, "cylinder center_m"))
        object.__setattr__(self, "radius_m", _check_length(self.radius_m, "cylinder radius_m"))
        object.__setattr__(
            self, "half_length_m", _check_length(self.half_length_m, "cylinder half_length_m")
        )
        object.__setattr__(self, "rotation", _check_rotation(self.rotation, "cylinder rotation"))

    @property
    def axis(self) -> FloatArray:
        """Unit axis direction in the world frame, shape ``(3,)``."""
        return self.rotation[:, 2]

    def _kernel_parameters(self) -> dict[str, FloatArray]:
        return {
            "center": self.center_m,
            "rotation": self.rotation,
            "radius": np.float64(self.radius_m),
            "half_length": np.float64(self.half_length_m),
        }

    @staticmethod
    def _point_kernel(points, center, rotation, radius, half_length):
        local = _to_local(points, center, rotation)
        sd, gradient = _cylinder_point_local(local, radius, half_length)
        return sd, _direction_to_world(gradient, rotation)

    @staticmethod
    def _segment_kernel(start, direction, center, rotation, radius, half_length,
                        iterations: int = BISECTION_ITERATIONS):
        """Closest approach of segments to the cylinder.

        ``φ(t) = sd(a + t(b − a))`` is convex (sd of a convex set is convex), so
        bisection on the sign of a directional subgradient brackets its minimiser
        (halving per evaluation, faster than golden section's 0.618 per evaluation);
        endpoints are taken exactly when the slope there points outwards. The result
        then competes with candidates that are exact where the pieces of ``φ`` are
        simple: the closest approach to the axis (side of the cylinder), the crossing
        of the mid-plane ``z = 0`` and the crossings of the radial and axial pieces
        ``ρ − r = |z| − h`` (inside), and with Newton steps, kept inside the bracket,
        on the only piece without a closed form, the distance to a rim circle (a
        quartic), which converge quadratically from the bracket's width.
        """
        a = _to_local(start, center, rotation)
        d = _direction_to_local(direction, rotation)
        if a.shape != d.shape:
            a, d = np.broadcast_arrays(a, d)
        shape = a.shape[:-1]
        t = _cylinder_segment_fraction(
            a.reshape(-1, 3), d.reshape(-1, 3),
            np.broadcast_to(radius, shape).reshape(-1), np.broadcast_to(half_length, shape).reshape(-1), iterations,
        ).reshape(shape)
        sd, gradient = _cylinder_point_local(a + t[..., None] * d, radius, half_length)
        point = start + t[..., None] * direction
        return sd, t, point, _direction_to_world(gradient, rotation)

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": self.type_name,
            "center_m": _floats(self.center_m),
            "radius_m": self.radius_m,
            "half_length_m": self.half_length_m,
            "rpy_rad": _floats(rotation_to_rpy(self.rotation)),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Cylinder:
        f = _read_fields(
            d, cls.type_name, ("center_m", "radius_m", "half_length_m"), ("rpy_rad",)
        )
        rpy = _check_vector3(f.pop("rpy_rad", (0.0, 0.0, 0.0)), "cylinder rpy_rad")
        return cls(**f, rotation=rpy_to_rotation(rpy))


@dataclass(frozen=True, eq=False)
class Capsule(Primitive):
    """Solid capsule: all points within ``radius_m`` of the segment ``start_m–end_m``.

    Attributes:
        start_m: First axis endpoint in m, shape ``(3,)``.
        end_m: Second axis endpoint in m, shape ``(3,)`` (may equal ``start_m``: a sphere).
        radius_m: Radius in m, >= 0 (0 is a bare segment, whose interior is empty).
    """

    start_m: FloatArray
    end_m: FloatArray
    radius_m: float

    type_name: ClassVar[str] = "capsule"

    def __post_init__(self) -> None:
        object.__setattr__(self, "start_m", _check_vector3(self.start_m, "capsule start_m"))
        object.__setattr__(self, "end_m", _check_vector3(self.end_m, "capsule end_m"))
        object.__setattr__(
            self, "radius_m", _check_length(self.radius_m, "capsule radius_m", allow_zero=True)
        )

    def _kernel_parameters(self) -> dict[str, FloatArray]:
        return {
            "axis_start": self.start_m,
            "axis_end": self.end_m,
            "radius": np.float64(self.radius_m),
        }

    @staticmethod
    def _point_kernel(points, axis_start, axis_end, radius):
        axis = axis_end - axis_start
        s = _closest_fraction(axis_start, axis, points)
        offset = points - (axis_start + s[..., None] * axis)
        sd = _norm(offset) - radius
        return sd, _normalize(offset, _any_perpendicular(axis))

    @staticmethod
    def _segment_kernel(start, direction, axis_start, axis_end, radius):
        """Segment–segment closest points, robust for parallel and degenerate segments.

        The minimum of ``|a + s·d − (p + t·e)|`` over the unit square is either at a
        stationary point of the unconstrained quadratic or on the square's boundary,
        where one parameter is 0 or 1 and the other is a clamped projection. All five
        candidates are evaluated and the best is kept, so no parallelism threshold is
        needed: a badly conditioned stationary point is merely a worse candidate.
        """
        axis = axis_end - axis_start
        end = start + direction
        r = start - axis_start
        aa = _dot(direction, direction)
        ee = _dot(axis, axis)
        ae = _dot(direction, axis)
        ar = _dot(direction, r)
        er = _dot(axis, r)
        denom = aa * ee - ae * ae
        ok = denom > 0.0
        safe = np.where(ok, denom, 1.0)
        zeros = np.zeros_like(denom)
        ones = np.ones_like(denom)
        # Query endpoints first so that ties (e.g. zero-length segments) give t* = 0.
        s_candidates = np.stack([
            zeros,
            ones,
            _closest_fraction(start, direction, axis_start) + zeros,
            _closest_fraction(start, direction, axis_end) + zeros,
            np.clip(np.where(ok, (ae * er - ar * ee) / safe, 0.0), 0.0, 1.0),
        ])
        t_candidates = np.stack([
            _closest_fraction(axis_start, axis, start) + zeros,
            _closest_fraction(axis_start, axis, end) + zeros,
            zeros,
            ones,
            np.clip(np.where(ok, (aa * er - ae * ar) / safe, 0.0), 0.0, 1.0),
        ])
        gaps = (start + s_candidates[..., None] * direction) - (
            axis_start + t_candidates[..., None] * axis
        )
        best = np.argmin(_dot(gaps, gaps), axis=0)[None]
        s = np.take_along_axis(s_candidates, best, axis=0)[0]
        t = np.take_along_axis(t_candidates, best, axis=0)[0]

        point = start + s[..., None] * direction
        offset = point - (axis_start + t[..., None] * axis)
        sd = _norm(offset) - radius
        # Crossing the axis: leave perpendicular to both segments, else to whichever exists.
        fallback = _normalize(
            np.cross(direction, axis),
            _any_perpendicular(np.where((ee > 0.0)[..., None], axis, direction)),
        )
        return sd, s, point, _normalize(offset, fallback)

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": self.type_name,
            "start_m": _floats(self.start_m),
            "end_m": _floats(self.end_m),
            "radius_m": self.radius_m,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Capsule:
        return cls(**_read_fields(d, cls.type_name, ("start_m", "end_m", "radius_m")))


@dataclass(frozen=True, eq=False)
class HalfSpace(Primitive):
    """Solid half-space ``{x : n·x ≤ offset_m}``: everything behind a plane.

    Attributes:
        normal: Outward unit normal ``n``, shape ``(3,)``; normalised on construction.
        offset_m: Plane offset along ``n`` in m (the plane is ``n·x = offset_m``),
            interpreted after normalisation.
    """

    normal: FloatArray
    offset_m: float

    type_name: ClassVar[str] = "half_space"

    def __post_init__(self) -> None:
        normal = _check_vector3(self.normal, "half_space normal")
        norm = float(np.linalg.norm(normal))
        if norm < 1e-12:
            raise ValueError(f"half_space normal must be non-zero, got {normal.tolist()}")
        object.__setattr__(self, "normal", _frozen(normal / norm))
        try:
            offset = float(self.offset_m)
        except (TypeError, ValueError):
            raise ValueError(
                f"half_space offset_m must be a number, got {self.offset_m!r}"
            ) from None
        if not np.isfinite(offset):
            raise ValueError(f"half_space offset_m must be finite, got {self.offset_m!r}")
        object.__setattr__(self, "offset_m", offset)

    def _kernel_parameters(self) -> dict[str, FloatArray]:
        return {"normal": self.normal, "offset": np.float64(self.offset_m)}

    @staticmethod
    def _point_kernel(points, normal, offset):
        sd = _dot(points, normal) - offset
        return sd, np.broadcast_to(normal, sd.shape + (3,)).copy()

    @staticmethod
    def _segment_kernel(start, direction, normal, offset):
        # sd is linear in t, so the minimum is at an endpoint (t = 0 on ties).
        sd_start = _dot(start, normal) - offset
        sd_end = _dot(start + direction, normal) - offset
        t = np.where(sd_end < sd_start, 1.0, 0.0)
        sd = np.minimum(sd_start, sd_end)
        point = start + t[..., None] * direction
        return sd, t, point, np.broadcast_to(normal, point.shape).copy()

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type_name, "normal": _floats(self.normal), "offset_m": self.offset_m}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> HalfSpace:
        return cls(**_read_fields(d, cls.type_name, ("normal", "offset_m")))


# --------------------------------------------------------------------------------------
# Dispatch and collections
# --------------------------------------------------------------------------------------

PRIMITIVE_TYPES: dict[str, type[Primitive]] = {
    cls.type_name: cls for cls in (Box, Capsule, Cylinder, HalfSpace, Sphere)
}


def primitive_from_dict(d: Mapping[str, Any]) -> Primitive:
    """Build a primitive from its :meth:`Primitive.to_dict` description.

    Args:
        d: Mapping with a ``type`` key (one of ``box, capsule, cylinder, half_space,
            sphere``) and that type's fields.

    Returns:
        The primitive.

    Raises:
        ValueError: Unknown type, missing/unknown keys or invalid values.
    """
    if not isinstance(d, Mapping):
        raise ValueError(f"obstacle description must be a mapping, got {type(d).__name__}")
    expected = ", ".join(sorted(PRIMITIVE_TYPES))
    if "type" not in d:
        raise ValueError(f"obstacle description has no 'type'; expected one of {expected}")
    type_name = d["type"]
    if type_name not in PRIMITIVE_TYPES:
        raise ValueError(f"unknown obstacle type {type_name!r}; expected one of {expected}")
    return PRIMITIVE_TYPES[type_name].from_dict(d)


def compute_segment_distance(
    primitive: Primitive, seg_start: ArrayLike, seg_end: ArrayLike
) -> SegmentDistance:
    """Closest approach of segments ``a + t(b − a)``, t ∈ [0, 1], to one primitive.

    Args:
        primitive: The obstacle.
        seg_start: Segment starts ``a`` in m, shape ``(..., 3)``.
        seg_end: Segment ends ``b`` in m, shape ``(..., 3)``, broadcast with ``a``.

    Returns:
        ``SegmentDistance`` with the signed distance of the bare segment (radius 0);
        subtract the link radius for a capsule link.
    """
    return primitive.compute_segment_distance(seg_start, seg_end)


def _pack_primitives(primitives: Sequence[Primitive]) -> tuple[NDArray[np.int64], FloatArray]:
    """Type codes and parameter rows of :mod:`~avoidman_ros.core.segment_kernels` (layout there)."""
    kinds = np.empty(len(primitives), dtype=np.int64)
    rows = np.zeros((len(primitives), segment_kernels.ROW_LENGTH))
    for index, primitive in enumerate(primitives):
        row = rows[index]
        if isinstance(primitive, Sphere):
            kinds[index] = segment_kernels.SPHERE
            row[0:3], row[3] = primitive.center_m, primitive.radius_m
        elif isinstance(primitive, Box):
            kinds[index] = segment_kernels.BOX
            row[0:3], row[3:12], row[12:15] = primitive.center_m, primitive.rotation.ravel(), primitive.half_extents_m
        elif isinstance(primitive, Cylinder):
            kinds[index] = segment_kernels.CYLINDER
            row[0:3], row[3:12] = primitive.center_m, primitive.rotation.ravel()
            row[12], row[13] = primitive.radius_m, primitive.half_length_m
        elif isinstance(primitive, Capsule):
            kinds[index] = segment_kernels.CAPSULE
            row[0:3], row[3:6], row[6] = primitive.start_m, primitive.end_m, primitive.radius_m
        elif isinstance(primitive, HalfSpace):
            kinds[index] = segment_kernels.HALF_SPACE
            row[0:3], row[3] = primitive.normal, primitive.offset_m
        else:
            raise ValueError(f"no compiled kernel for primitive type {type(primitive).__name__}")
    rows.setflags(write=False)
    kinds.setflags(write=False)
    return kinds, rows


@dataclass(frozen=True, eq=False)
class ObstacleSet:
    """A fixed collection of primitives queried together.

    Primitives of one type are evaluated in a single vectorised call, so the cost
    grows with the number of distinct types rather than the number of obstacles.

    Attributes:
        primitives: The obstacles, in output order (trailing axis ``K``).
    """

    primitives: tuple[Primitive, ...]
    _packed_kinds: NDArray[np.int64] = field(init=False, repr=False)
    _packed_rows: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        primitives = tuple(self.primitives)
        for index, primitive in enumerate(primitives):
            if not isinstance(primitive, Primitive):
                raise ValueError(
                    f"ObstacleSet primitives[{index}] must be a Primitive, "
                    f"got {type(primitive).__name__}"
                )
        object.__setattr__(self, "primitives", primitives)
        kinds, rows = _pack_primitives(primitives)
        object.__setattr__(self, "_packed_kinds", kinds)
        object.__setattr__(self, "_packed_rows", rows)

    @property
    def _groups(self) -> tuple[tuple[type[Primitive], NDArray[np.intp], dict[str, FloatArray]], ...]:
        """Stacked numpy-kernel parameters per primitive type (point queries, the reference path).

        Built on first use: the controllers rebuild their set whenever the camera reports new
        obstacle objects, and segment queries (the compiled kernel) never need it.
        """
        groups = self.__dict__.get("_groups_cache")
        if groups is None:
            built = []
            for cls in PRIMITIVE_TYPES.values():
                members = [i for i, p in enumerate(self.primitives) if type(p) is cls]
                if members:
                    params = [self.primitives[i]._kernel_parameters() for i in members]
                    stacked = {key: _frozen(np.stack([p[key] for p in params])) for key in params[0]}
                    built.append((cls, np.array(members, dtype=np.intp), stacked))
            groups = tuple(built)
            object.__setattr__(self, "_groups_cache", groups)  # frozen dataclass: cache by hand
        return groups

    def __len__(self) -> int:
        return len(self.primitives)

    def __iter__(self) -> Iterator[Primitive]:
        return iter(self.primitives)

    @classmethod
    def from_dicts(cls, descriptions: Sequence[Mapping[str, Any]]) -> ObstacleSet:
        """Build from a list of :func:`primitive_from_dict` descriptions (e.g. a YAML list)."""
        return cls(tuple(primitive_from_dict(d) for d in descriptions))

    def to_dicts(self) -> list[dict[str, Any]]:
        """Plain-type descriptions of all primitives, in order."""
        return [p.to_dict() for p in self.primitives]

    def compute_signed_distance_and_gradient(
        self, points: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """Signed distance of points to every primitive.

        Args:
            points: Query points in m, shape ``(..., 3)``.

        Returns:
            ``(sd, gradient)`` of shapes ``(..., K)`` and ``(..., K, 3)``.
        """
        x = _as_points(points)[..., None, :]
        sd = np.empty(x.shape[:-2] + (len(self),))
        gradient = np.empty(sd.shape + (3,))
        for cls, members, params in self._groups:
            sd[..., members], gradient[..., members, :] = cls._point_kernel(x, **params)
        return sd, gradient

    def compute_signed_distance(self, points: ArrayLike) -> FloatArray:
        """Signed distance of points to every primitive, shape ``(..., K)``, in m."""
        return self.compute_signed_distance_and_gradient(points)[0]

    def compute_segment_distances(
        self, seg_start: ArrayLike, seg_end: ArrayLike, cutoff_m: float = math.inf
    ) -> SegmentDistance:
        """Closest approach of every segment to every primitive.

        Args:
            seg_start: Segment starts in m, shape ``(..., 3)``.
            seg_end: Segment ends in m, shape ``(..., 3)``.
            cutoff_m: Pairs with a box or cylinder provably farther than this (slab bound,
                :func:`~avoidman_ros.core.segment_kernels.compute_segment_distances`) get
                distance +inf and gradient 0 instead of their exact closest point.

        Returns:
            ``SegmentDistance`` with a trailing primitive axis: distances and fractions
            ``(..., K)``, points and gradients ``(..., K, 3)``.
        """
        start, direction = _as_segment(seg_start, seg_end)
        batch = start.shape[:-1]
        count = int(np.prod(batch))
        primitive_count = len(self)
        sd = np.empty((count, primitive_count))
        fraction = np.empty((count, primitive_count))
        point = np.empty((count, primitive_count, 3))
        gradient = np.empty((count, primitive_count, 3))
        # One compiled call for every (segment, primitive) pair: the per-type numpy kernels
        # (``_segment_kernel``, the reference the tests compare against) cost ~60 array
        # operations per type and call, which dominates at GA batch sizes.
        segment_kernels.compute_segment_distances(
            np.ascontiguousarray(start.reshape(count, 3)), np.ascontiguousarray(direction.reshape(count, 3)),
            self._packed_kinds, self._packed_rows, sd, fraction, point, gradient, float(cutoff_m),
        )
        shape = batch + (primitive_count,)
        return SegmentDistance(sd.reshape(shape), fraction.reshape(shape), point.reshape(shape + (3,)),
                               gradient.reshape(shape + (3,)))

    def compute_segment_distances_reference(
        self, seg_start: ArrayLike, seg_end: ArrayLike
    ) -> SegmentDistance:
        """:meth:`compute_segment_distances` through the numpy kernels of each type (the reference)."""
        start, direction = _as_segment(seg_start, seg_end)
        start, direction = start[..., None, :], direction[..., None, :]
        batch = start.shape[:-2] + (len(self),)
        sd = np.empty(batch)
        fraction = np.empty(batch)
        point = np.empty(batch + (3,))
        gradient = np.empty(batch + (3,))
        for cls, members, params in self._groups:
            g_sd, g_t, g_point, g_gradient = cls._segment_kernel(start, direction, **params)
            sd[..., members] = g_sd
            fraction[..., members] = g_t
            point[..., members, :] = g_point
            gradient[..., members, :] = g_gradient
        return SegmentDistance(sd, fraction, point, gradient)
