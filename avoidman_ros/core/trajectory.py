"""Desired hand trajectory r_d(t): a chain of straight, circular and dwell segments.

The seeds give their hand paths as straight parts with durations (000 §VII: A→B→…→F, five
0.75 m parts in 50 s) or as straight / curved paths of 20 s (001/002 §VI). Both are a piecewise
path parametrised by time; here each segment moves at **constant speed** along its own geometry
(a line at constant velocity, an arc at constant angular rate; the segments and their
equations are :mod:`avoidman_ros.core.trajectory_segments`, METHODS §6), so the speed is
length / duration per segment and the velocity steps at segment boundaries. The preview
controllers only need r_d at sampled future times and ṙ_d now, and the task feedback
``ṙ_d + K_p (r_d − r)`` absorbs those steps.

Time convention: the trajectory starts at t = 0 and ends at ``duration_s``. Before 0 the target is
the start point, after the end it is the end point; the velocity is zero there, and also at
exactly ``t = duration_s`` (the hand has arrived). At a boundary between two segments the later
segment is used (half-open intervals ``[t_k, t_{k+1})``).

Approach direction (PA10 5-D task, METHODS §7): a unit vector, constant over each segment —
the trajectory's default or the segment's own. The approach rows of the task velocity are
therefore zero. A change of approach between segments is a step, which the task feedback then
tracks; planar tasks ignore it.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from avoidman_ros.core.robot import HandTarget, TaskKind
from avoidman_ros.core.trajectory_segments import (
    ArcSegment,
    DwellSegment,
    HoldSegment,
    LineSegment,
    Segment,
    check_unit_vector3,
)

# The segments are re-exported: a trajectory and its pieces are imported from one module.
__all__ = [
    "CONTINUITY_TOLERANCE_M",
    "DEFAULT_APPROACH",
    "ArcSegment",
    "DwellSegment",
    "HandTargetBatch",
    "HandTrajectory",
    "LineSegment",
    "Segment",
]

#: Consecutive segments must join within this distance (m); arcs are built from cos/sin, so the
#: end point of an arc is exact only to rounding.
CONTINUITY_TOLERANCE_M = 1e-6

#: Default approach: the world +z axis (the planar HandTarget convention).
DEFAULT_APPROACH = (0.0, 0.0, 1.0)


@dataclass(frozen=True, eq=False)
class HandTargetBatch:
    """Desired hand task values at B times.

    Attributes:
        times_s: The query times, (B,) s.
        position_m: Desired positions, (B, 3) m.
        approach: Desired approach directions, unit (B, 3).
    """

    times_s: np.ndarray
    position_m: np.ndarray
    approach: np.ndarray

    def __len__(self) -> int:
        return int(self.times_s.shape[0])

    def __getitem__(self, index: int) -> HandTarget:
        return HandTarget(self.position_m[index].copy(), self.approach[index].copy())


def _scalar_form(segment: object) -> tuple | None:
    """Float form of a line or dwell for :func:`_scalar_position`, or None (arcs).

    ``("line", start, end − start, duration, velocity)`` or ``("hold", position, velocity)``;
    the differences and the velocity are computed component by component exactly as
    :meth:`LineSegment.compute_positions` and :meth:`LineSegment.compute_velocities` compute them.
    """
    # Exact types: a subclass may compute its positions otherwise.
    if type(segment) is LineSegment:
        start, end = segment.start_m.tolist(), segment.end_m.tolist()
        delta = tuple(e - s for s, e in zip(start, end))
        velocity = tuple(d / segment.duration_s for d in delta)
        return ("line", tuple(start), delta, segment.duration_s, velocity)
    if type(segment) is HoldSegment:
        return (
            "hold",
            tuple(np.asarray(segment.position_m, dtype=float).tolist()),
            (0.0, 0.0, 0.0),
        )
    return None


def _scalar_position(form: tuple, local_time_s: float) -> list[float]:
    """Position at a time since the segment start, m: the float form of ``compute_positions``.

    Line: ``start + clip(τ / T, 0, 1) · (end − start)`` per component (the clip keeps −0.0 as
    ``np.clip`` does); dwell: its position.
    """
    if form[0] == "hold":
        return list(form[1])
    _, (sx, sy, sz), (dx, dy, dz), duration, _ = form
    fraction = local_time_s / duration
    fraction = 0.0 if fraction < 0.0 else (1.0 if fraction > 1.0 else fraction)
    return [sx + fraction * dx, sy + fraction * dy, sz + fraction * dz]


#: Up to this many times, :meth:`HandTrajectory.compute_targets` works on floats; beyond, on arrays.
_SCALAR_BATCH_MAX = 8


def _line_batch_form(forms: tuple) -> tuple | None:
    """The scalar forms of all segments as arrays, or None (an arc, or a line of no duration).

    ``(line starts (S, 3), line differences (S, 3), line durations (S,), dwell positions (S, 3),
    is dwell (S,))``; a dwell's line entries are placeholders (start and difference 0, duration 1)
    that its position replaces.
    """
    if any(form is None for form in forms):
        return None
    count = len(forms)
    starts, deltas, holds = np.zeros((count, 3)), np.zeros((count, 3)), np.zeros((count, 3))
    durations, is_hold = np.ones(count), np.zeros(count, dtype=bool)
    for k, form in enumerate(forms):
        if form[0] == "hold":
            holds[k], is_hold[k] = form[1], True
            continue
        _, start, delta, duration, _ = form
        if not duration > 0.0:
            return None
        starts[k], deltas[k], durations[k] = start, delta, duration
    return starts, deltas, durations, holds, is_hold


class HandTrajectory:
    """A continuous chain of segments starting at t = 0 (see the module docstring).

    Attributes:
        segments: The segments as given.
        approach: Default tool approach, unit (3,).
        start_times_s: Start time of each segment, (S,) s.
        end_times_s: End time of each segment, (S,) s.
        duration_s: Total duration, s.
        length_m: Total path length, m.
    """

    def __init__(
        self, segments: Sequence[Segment], approach: Sequence[float] = DEFAULT_APPROACH
    ) -> None:
        """Build and check the chain.

        Args:
            segments: At least one segment; not only dwells (a dwell needs a position).
            approach: Default tool approach (normalised), used where a segment has none.

        Raises:
            ValueError: No segments, only dwells, or a segment that does not start where the
                previous one ended (within :data:`CONTINUITY_TOLERANCE_M`).
        """
        self.segments: tuple[Segment, ...] = tuple(segments)
        if not self.segments:
            raise ValueError("a trajectory needs at least one segment")
        for index, segment in enumerate(self.segments):
            if not isinstance(segment, (LineSegment, ArcSegment, DwellSegment)):
                raise ValueError(f"segments[{index}] is not a segment: {type(segment).__name__}")
        self.approach: np.ndarray = check_unit_vector3(approach, "trajectory approach")
        moving = [s for s in self.segments if not isinstance(s, DwellSegment)]
        if not moving:
            raise ValueError("a trajectory of dwells only has no position; add a line or an arc")
        previous_end: np.ndarray | None = None
        for index, segment in enumerate(self.segments):
            if isinstance(segment, DwellSegment):
                continue
            if previous_end is not None:
                gap = float(np.linalg.norm(segment.start_m - previous_end))
                if gap > CONTINUITY_TOLERANCE_M:
                    raise ValueError(
                        f"segments[{index}] starts at {np.round(segment.start_m, 9).tolist()} but "
                        "the "
                        f"previous segment ends at {np.round(previous_end, 9).tolist()} ({gap:.3g} "
                        "m apart)"
                    )
            previous_end = segment.end_m
        # Resolve dwells to fixed positions: the previous end, or the first start for leading
        # dwells.
        resolved = []
        hold = moving[0].start_m
        for segment in self.segments:
            if isinstance(segment, DwellSegment):
                resolved.append(HoldSegment(np.array(hold), segment.duration_s))
            else:
                resolved.append(segment)
                hold = segment.end_m
        self._resolved: tuple = tuple(resolved)
        durations = np.array([segment.duration_s for segment in self.segments])
        self.end_times_s: np.ndarray = np.cumsum(durations)
        self.start_times_s: np.ndarray = self.end_times_s - durations
        self.duration_s: float = float(self.end_times_s[-1])
        self.length_m: float = float(sum(segment.length_m for segment in self.segments))
        self._approaches: np.ndarray = np.array(
            [self.approach if s.approach is None else s.approach for s in self.segments]
        )
        self._end_times_list: list[float] = self.end_times_s.tolist()
        self._start_times_list: list[float] = self.start_times_s.tolist()
        self._start_position: np.ndarray = self._resolved[0].compute_positions(np.zeros(1))[0]
        last = self._resolved[-1]
        self._end_position: np.ndarray = last.compute_positions(np.array([last.duration_s]))[0]
        # Scalar forms of the lines and dwells for one-time queries (the controller, camera and
        # truth monitor ask for one to three times per step, where numpy's per-call overhead is
        # ten times the arithmetic). They perform the same IEEE operations in the same order as
        # the segments' numpy methods, so the numbers are identical; arcs keep numpy's cos / sin
        # (math.cos need not round like numpy's) and go through the batched path.
        self._scalar_segments: tuple = tuple(_scalar_form(segment) for segment in self._resolved)
        self._approach_lists: tuple = tuple(tuple(row) for row in self._approaches.tolist())
        self._line_batch: tuple | None = _line_batch_form(self._scalar_segments)

    # -- queries -----------------------------------------------------------------------------

    @property
    def start_target(self) -> HandTarget:
        """r_d(0)."""
        return self.compute_target(0.0)

    @property
    def end_target(self) -> HandTarget:
        """r_d(duration_s)."""
        return self.compute_target(self.duration_s)

    def _segment_indices(self, times_s: np.ndarray) -> np.ndarray:
        # Half-open [t_k, t_{k+1}); times at or after the end fall in the last segment (clipped).
        indices = np.searchsorted(self.end_times_s, times_s, side="right")
        return np.clip(indices, 0, len(self.segments) - 1)

    def _as_times(self, times_s: np.ndarray | Sequence[float]) -> np.ndarray:
        times = np.asarray(times_s, dtype=float)
        if times.ndim != 1:
            raise ValueError(f"times_s must have shape (B,), got {times.shape}")
        if not np.all(np.isfinite(times)):
            raise ValueError("times_s must be finite")
        return times

    def compute_positions(self, times_s: np.ndarray | Sequence[float]) -> np.ndarray:
        """r_d position at B times, clamped to the ends outside [0, duration], (B, 3) m."""
        times = self._as_times(times_s)
        clamped = np.clip(times, 0.0, self.duration_s)
        indices = self._segment_indices(clamped)
        if (
            indices.size and indices.min() == indices.max()
        ):  # the common case: one segment (no masks)
            k = int(indices[0])
            return self._resolved[k].compute_positions(clamped - self.start_times_s[k])
        positions = np.empty((times.shape[0], 3))
        for k in np.unique(indices):
            rows = indices == k
            positions[rows] = self._resolved[k].compute_positions(
                clamped[rows] - self.start_times_s[k]
            )
        return positions

    def compute_velocities(self, times_s: np.ndarray | Sequence[float]) -> np.ndarray:
        """Linear velocity ṙ_d at B times, zero for t < 0 and t ≥ duration, (B, 3) m/s."""
        times = self._as_times(times_s)
        indices = self._segment_indices(times)
        velocities = np.zeros((times.shape[0], 3))
        active = (times >= 0.0) & (times < self.duration_s)
        for k in np.unique(indices[active]):
            rows = active & (indices == k)
            velocities[rows] = self._resolved[k].compute_velocities(
                times[rows] - self.start_times_s[k]
            )
        return velocities

    def compute_targets(self, times_s: np.ndarray | Sequence[float]) -> HandTargetBatch:
        """r_d at B times (the batched path; :meth:`compute_target` is its B = 1 view).

        Args:
            times_s: Query times, (B,) s; clamped to [0, duration].

        Returns:
            Positions (B, 3) m and approaches (B, 3).
        """
        times = np.asarray(times_s, dtype=float)
        if times.ndim == 1 and self._line_batch is not None and times.size > _SCALAR_BATCH_MAX:
            if bool(np.isfinite(times).all()):
                positions, indices = self._compute_line_positions(times)
                return HandTargetBatch(times.copy(), positions, self._approaches[indices])
        if times.ndim == 1:
            values = times.tolist()
            # _as_times' finiteness check on floats; the array path below raises its errors.
            fast = (
                self._compute_scalar_positions(values) if all(map(math.isfinite, values)) else None
            )
            if fast is not None:
                positions, segment_list = fast
                approaches = np.array([self._approach_lists[k] for k in segment_list])
                return HandTargetBatch(times.copy(), positions, approaches)
        times = self._as_times(times_s)
        indices = self._segment_indices(np.clip(times, 0.0, self.duration_s))
        return HandTargetBatch(
            times.copy(), self.compute_positions(times), self._approaches[indices].copy()
        )

    def _compute_scalar_positions(self, times: list[float]) -> tuple[np.ndarray, list[int]] | None:
        """:meth:`compute_positions` and each time's segment on floats.

        None if an arc is involved. Same clamping as ``np.clip`` (which keeps −0.0, like the
        comparisons here) and the same segment search (bisect_right on the end times equals
        ``searchsorted(side="right")``).
        """
        if not times:
            return None
        duration = self.duration_s
        rows, segment_list = [], []
        for time_s in times:
            clamped = 0.0 if time_s < 0.0 else (duration if time_s > duration else time_s)
            k = self._segment_of(clamped)
            form = self._scalar_segments[k]
            if form is None:
                return None
            rows.append(_scalar_position(form, clamped - self._start_times_list[k]))
            segment_list.append(k)
        return np.array(rows), segment_list

    def _compute_line_positions(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_compute_scalar_positions` of finite times as array operations, lines and dwells.

        Element for element the same operations (the clamps as comparisons, as there), so the
        same numbers; for a batch, a dozen numpy calls cost less than a Python pass per time.

        Returns:
            Positions (B, 3) m and each time's segment index (B,).
        """
        starts, deltas, durations, holds, is_hold = self._line_batch
        duration = self.duration_s
        clamped = np.where(times < 0.0, 0.0, np.where(times > duration, duration, times))
        indices = np.minimum(
            self.end_times_s.searchsorted(clamped, side="right"), len(self.segments) - 1
        )
        fraction = (clamped - self.start_times_s[indices]) / durations[indices]
        fraction = np.where(fraction < 0.0, 0.0, np.where(fraction > 1.0, 1.0, fraction))
        positions = starts[indices] + fraction[:, None] * deltas[indices]
        hold_rows = is_hold[indices]
        if hold_rows.any():
            positions[hold_rows] = holds[indices[hold_rows]]
        return positions, indices

    def _segment_of(self, time_s: float) -> int:
        """:meth:`_segment_indices` of one time (bisect on floats: numpy costs more per call)."""
        return min(bisect.bisect_right(self._end_times_list, time_s), len(self.segments) - 1)

    def compute_target(self, time_s: float) -> HandTarget:
        """r_d(t) as a :class:`~avoidman_ros.core.robot.HandTarget`.

        Equal to ``compute_targets([t])[0]``.
        """
        time_s = float(time_s)
        if not math.isfinite(time_s):
            raise ValueError("times_s must be finite")
        clamped = min(max(time_s, 0.0), self.duration_s)
        k = self._segment_of(clamped)
        form = self._scalar_segments[k]
        if form is None:
            position = self._resolved[k].compute_positions(
                np.array([clamped - self._start_times_list[k]])
            )[0]
        else:
            position = np.array(_scalar_position(form, clamped - self._start_times_list[k]))
        return HandTarget(position, np.array(self._approach_lists[k]))

    def compute_task_velocities(
        self, times_s: np.ndarray | Sequence[float], task_kind: TaskKind
    ) -> np.ndarray:
        """Task velocity ṙ_d at B times in the rows of the task Jacobian, (B, m).

        Planar: (ẋ, ẏ). PA10 5-D: linear velocity (3) then the two approach-rate rows
        (x_toolᵀω, y_toolᵀω), which are zero because the approach is constant on every segment.
        """
        linear = self.compute_velocities(times_s)
        if task_kind is TaskKind.PLANAR_POSITION:
            return linear[:, 0:2]
        return np.concatenate([linear, np.zeros((linear.shape[0], 2))], axis=1)

    def compute_task_velocity(self, time_s: float, task_kind: TaskKind) -> np.ndarray:
        """ṙ_d(t), (m,): the B = 1 view of :meth:`compute_task_velocities` (same numbers)."""
        time_s = float(time_s)
        if not math.isfinite(time_s):
            raise ValueError("times_s must be finite")
        planar = task_kind is TaskKind.PLANAR_POSITION
        if 0.0 <= time_s < self.duration_s:
            k = self._segment_of(time_s)
            form = self._scalar_segments[k]
            if form is not None:
                # Lines and dwells have a constant velocity (computed as their numpy method does).
                vx, vy, vz = form[-1]
                return np.array([vx, vy]) if planar else np.array([vx, vy, vz, 0.0, 0.0])
        rows = 2 if planar else 5
        velocity = np.zeros(rows)
        if 0.0 <= time_s < self.duration_s:
            linear = self._resolved[k].compute_velocities(
                np.array([time_s - self._start_times_list[k]])
            )[0]
            velocity[: min(rows, 3)] = linear[: min(rows, 3)]
        return velocity

    def compute_segment_index(self, time_s: float) -> int:
        """Index of the segment active at t (clamped to the first / last)."""
        clamped = min(max(float(time_s), 0.0), self.duration_s)
        return int(self._segment_indices(np.array([clamped]))[0])
