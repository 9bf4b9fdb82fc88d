"""Imaginary-manipulator planning: the 1-step GA with niching, reachability DP, offline baseline.

The multi-preview controller of 000 §VI needs, at the current time t and at the future times
:math:`t_i^* = t + i\\hat t` (i = 1..p), the configurations of highest AMSIP that put the hand on
the previewed targets :math:`r_d(t_i^*)` — the "imaginary manipulators" :math:`q_d(t_i^*)` — and
among those a *reachable* sequence (000 §II, Fig. 2). This module provides:

* :class:`OneStepGeneticAlgorithm`: a generic GA over (continuous parameters, discrete branch)
  whose population lives across control periods and advances a fixed number of generations per
  call (one, in the seeds' real-time "1-step GA", ALGORITHMS §4), with niching by clearing
  (Pétrowski 1996) so that several peaks survive (the AMSIP landscape is multi-peaked, 000 Fig. 9).
* :func:`compute_reachable_sequence`: dynamic programming over layered candidate nodes with the
  joint-speed reachability constraint, the collision (S < 0) exclusion (000 §II) and, lazily,
  a transition test on the edges: :class:`~avoidman_ros.core.reachability.HandPathMotion`
  rejects an edge whose motion with the hand on the path is IK-infeasible, too fast between
  samples or in contact, so consecutive configurations are connected by the motion the arm
  makes, not only fast enough (000 §II, Fig. 2).
* :class:`ImaginaryManipulatorPlanner`: one GA population per future index i, fitness = AMSIP of
  the closed-form IK configuration (core/ik.py), all populations evaluated in one batch.
* :class:`PathPlanner`: the offline p = ∞ baseline (000 §VI–VII-B): dense candidates at every
  sample time of the whole trajectory, DP over time.

No rclpy here. Angles in rad, lengths in m, times in s.
"""

from __future__ import annotations

import abc
import ctypes
import dataclasses
import functools
import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numba.np.random._constants import fi_double as _ZIGGURAT_F
from numba.np.random._constants import ki_double as _ZIGGURAT_K
from numba.np.random._constants import wi_double as _ZIGGURAT_W
from numba.np.random._constants import ziggurat_nor_inv_r as _ZIGGURAT_INVERSE_R
from numba.np.random._constants import ziggurat_nor_r as _ZIGGURAT_R

from avoidman_ros.core.amsip import AmsipEvaluator
from avoidman_ros.core.compiled import kernel
from avoidman_ros.core.geometry import Primitive
from avoidman_ros.core.ik import (
    IKSolution,
    Pa10Target,
    RedundancyParametrization,
    _any_outside,
    make_redundancy_parametrization,
)
from avoidman_ros.core.reachability import (
    BRANCH_POLICIES,
    HandPathMotion,
    MotionSettings,
    compute_path_samples_per_preview,
    compute_reachable_step_rad,
    interpolate_path,
    sample_path,
)
from avoidman_ros.core.potential import (
    FirasPotential,
    JointLimitBarrier,
    ObstaclePotential,
)
from avoidman_ros.core.robot import HandTarget, Robot, TaskKind

#: Fitness function of the GA: (parameters (P, d), branches (P,)) -> (fitness (P,), feasible (P,))
#: or (fitness, feasible, configurations (P, n), amsip (P,)) to attach payloads to the peaks.
FitnessFunction = Callable[[np.ndarray, np.ndarray], tuple]


# ==============================================================================================
# Data types
# ==============================================================================================


@dataclass(frozen=True, eq=False)
class Peak:
    """One niche winner of a GA population.

    Attributes:
        parameters: ``(d,)`` redundancy parameters (rad for the arm parametrisations).
        branch: IK branch index.
        fitness: GA fitness of the winner at its last evaluation.
        configuration: ``(n,)`` joint angles in rad of the imaginary manipulator, or None when the
            GA is used on a plain function.
        amsip: AMSIP S of ``configuration`` (000 eq.22); equals ``fitness`` for a plain function.
    """

    parameters: np.ndarray
    branch: int
    fitness: float
    configuration: np.ndarray | None
    amsip: float


def _make_peak(parameters: np.ndarray, branch: int, fitness: float, configuration: np.ndarray | None,
               amsip: float) -> Peak:
    """``Peak(...)`` without the frozen dataclass's ``object.__setattr__`` per field.

    The GA makes peak_count peaks per population every period (12 on planar_af); the generated
    ``__init__`` costs ~0.85 µs each. The instance is the same: the fields in its ``__dict__``.
    """
    peak = object.__new__(Peak)
    peak.__dict__.update(parameters=parameters, branch=branch, fitness=fitness, configuration=configuration,
                         amsip=amsip)
    return peak


@dataclass(frozen=True, eq=False)
class PlannerOutput:
    """Imaginary manipulators at the future times and the chosen reachable sequence (DESIGN.md).

    Attributes:
        time_s: Current time t in s.
        future_times_s: ``(p,)`` :math:`t_i^* = t + i\\hat t` in s.
        configurations: ``(p, n)`` :math:`q_d(t_i^*)` of the chosen sequence in rad. Rows that are not
            ``valid`` hold the last valid row (or the current configuration if none) so that a
            consumer forgetting the mask holds still rather than jumps.
        amsip: ``(p,)`` S of each chosen :math:`q_d`; −inf where not ``valid``.
        valid: ``(p,)`` bool: a :math:`q_d` exists for :math:`t_i^*` (target visible, IK-feasible,
            collision-free and on the chosen reachable sequence).
        peaks: Per i, the feasible niche winners (best first); empty where the target is invisible.
    """

    time_s: float
    future_times_s: np.ndarray
    configurations: np.ndarray
    amsip: np.ndarray
    valid: np.ndarray
    peaks: list[list[Peak]]


@dataclass(frozen=True)
class ReachableSequence:
    """Result of :func:`compute_reachable_sequence`.

    Attributes:
        indices: Chosen node index at each level 0..depth−1.
        total_score: Sum of the chosen nodes' scores (−inf when depth = 0).
        depth: Number of consecutive levels, from the first, that some sequence reaches.
        checked_transitions: Edges the transition check was asked about (0 without a check).
        rejected_transitions: Of those, the edges it rejected.
        budget_exhausted: The edge-check budget ran out; the sequence is the best over the
            edges checked so far (see :func:`compute_reachable_sequence`).
    """

    indices: tuple[int, ...]
    total_score: float
    depth: int
    checked_transitions: int = 0
    rejected_transitions: int = 0
    budget_exhausted: bool = False


@dataclass(frozen=True, eq=False)
class PlannedPath:
    """Offline configuration path of :class:`PathPlanner` (p = ∞, 000 §VI–VII-B).

    Attributes:
        times_s: ``(T,)`` increasing sample times in s.
        configurations: ``(T, n)`` planned joint angles in rad; row 0 is the initial configuration.
            Rows past the last valid one repeat it (the plan holds).
        amsip: ``(T,)`` S of each row; −inf where not ``valid``.
        valid: ``(T,)`` bool, a valid prefix: the DP reached this sample.
    """

    times_s: np.ndarray
    configurations: np.ndarray
    amsip: np.ndarray
    valid: np.ndarray

    @property
    def times(self) -> np.ndarray:
        """Alias of :attr:`times_s`."""
        return self.times_s

    @property
    def depth(self) -> int:
        """Number of valid samples (a prefix)."""
        return int(np.count_nonzero(self.valid))

    @property
    def total_amsip(self) -> float:
        """Sum of S over the valid samples after the initial one (the DP objective)."""
        return float(np.sum(self.amsip[1 : self.depth])) if self.depth > 1 else 0.0

    def compute_configuration(self, time_s: float) -> np.ndarray:
        """Planned configuration at ``time_s`` by linear interpolation, (n,) rad.

        Clamped to the first / last valid sample outside the valid time span.
        """
        depth = max(self.depth, 1)
        times = self.times_s[:depth]
        configurations = self.configurations[:depth]
        if depth == 1 or time_s <= times[0]:
            return configurations[0].copy()
        if time_s >= times[-1]:
            return configurations[-1].copy()
        k = int(np.searchsorted(times, time_s, side="right")) - 1
        fraction = (time_s - times[k]) / (times[k + 1] - times[k])
        return configurations[k] + fraction * (configurations[k + 1] - configurations[k])

    def compute_velocity(self, time_s: float) -> np.ndarray:
        """Planned joint velocity at ``time_s``: slope of the containing segment, (n,) rad/s.

        Zero outside the valid time span (the plan holds there); at a sample time the slope of the
        segment that starts there is returned.
        """
        depth = self.depth
        n = self.configurations.shape[1]
        times = self.times_s[:depth]
        if depth < 2 or time_s < times[0] or time_s >= times[-1]:
            return np.zeros(n)
        k = int(np.searchsorted(times, time_s, side="right")) - 1
        return (self.configurations[k + 1] - self.configurations[k]) / (times[k + 1] - times[k])


# ==============================================================================================
# Compiled draws from numpy's PCG64 stream. A Generator call costs 1–5 µs whatever its size (the
# GA made ten per population and period, a third of its time), so the kernels draw themselves,
# on the generator's own state: the same numbers, in the same order, as the numpy calls they
# replace (PCG64 XSL-RR, numpy's next_uint32 buffering, Lemire's bounded integers and the
# ziggurat normals of numpy/random/src/distributions, tables from numba's port of them).
# ==============================================================================================

_MASK_32 = np.uint64(0xFFFFFFFF)
#: PCG_DEFAULT_MULTIPLIER_128 = 2^64 · high + low.
_PCG_MULTIPLIER_HIGH = np.uint64(2549297995355413924)
_PCG_MULTIPLIER_LOW = np.uint64(4865540595714422341)


def _pcg64_state_views(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Arrays aliasing the C state of a PCG64 generator (valid while the generator lives).

    Returns:
        Tuple ``(core, head)``: ``core`` = ``(4,)`` uint64 (state low, state high, increment
        low, increment high) of ``pcg64_random_t``; ``head`` = ``(4,)`` uint32 of
        ``pcg64_state`` (pointer halves, ``has_uint32``, ``uinteger``: the buffered half draw).
    """
    if type(rng.bit_generator) is not np.random.PCG64:
        raise TypeError(f"the GA needs a PCG64 generator (np.random.default_rng), got {type(rng.bit_generator).__name__}")
    address = rng.bit_generator.ctypes.state_address
    head = np.ctypeslib.as_array((ctypes.c_uint32 * 4).from_address(address))
    pointer = int(np.ctypeslib.as_array((ctypes.c_uint64 * 1).from_address(address))[0])
    core = np.ctypeslib.as_array((ctypes.c_uint64 * 4).from_address(pointer))
    return core, head


@kernel
def _multiply_high(a: np.uint64, b: np.uint64) -> np.uint64:
    """High 64 bits of the 128-bit product a · b."""
    a_low, a_high = a & _MASK_32, a >> np.uint64(32)
    b_low, b_high = b & _MASK_32, b >> np.uint64(32)
    cross = ((a_low * b_low) >> np.uint64(32)) + ((a_high * b_low) & _MASK_32) + a_low * b_high
    return ((a_high * b_low) >> np.uint64(32)) + (cross >> np.uint64(32)) + a_high * b_high


@kernel
def _next_uint64(core: np.ndarray) -> np.uint64:
    """PCG64 (numpy's pcg64_random_r): state ← state · M + inc (mod 2^128), XSL-RR output."""
    state_low, state_high = core[0], core[1]
    low = state_low * _PCG_MULTIPLIER_LOW
    high = _multiply_high(state_low, _PCG_MULTIPLIER_LOW) + state_low * _PCG_MULTIPLIER_HIGH + state_high * _PCG_MULTIPLIER_LOW
    new_low = low + core[2]
    new_high = high + core[3] + (np.uint64(1) if new_low < low else np.uint64(0))
    core[0], core[1] = new_low, new_high
    value = new_high ^ new_low
    rotation = new_high >> np.uint64(58)
    return (value >> rotation) | (value << ((np.uint64(64) - rotation) & np.uint64(63)))


@kernel
def _next_uint32(core: np.ndarray, head: np.ndarray) -> np.uint64:
    """numpy's pcg64_next32: the low half of a 64-bit draw, the high half kept for the next call."""
    if head[2] != 0:
        head[2] = np.uint32(0)
        return np.uint64(head[3])
    value = _next_uint64(core)
    head[2] = np.uint32(1)
    head[3] = np.uint32(value >> np.uint64(32))
    return value & _MASK_32


@kernel
def _next_double(core: np.ndarray) -> float:
    """Uniform [0, 1) double of ``Generator.random``: 53 high bits of a 64-bit draw."""
    return float(_next_uint64(core) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@kernel
def _next_bounded(core: np.ndarray, head: np.ndarray, low: int, high: int) -> int:
    """One ``Generator.integers(low, high)`` draw, high − low ≤ 2^32 − 1 (Lemire, 32-bit).

    A range of one value draws nothing (as numpy).
    """
    span = np.uint64(high - low - 1)
    if span == np.uint64(0):
        return low
    excluded = span + np.uint64(1)
    product = _next_uint32(core, head) * excluded
    leftover = product & _MASK_32
    if leftover < excluded:
        threshold = (_MASK_32 - span) % excluded
        while leftover < threshold:
            product = _next_uint32(core, head) * excluded
            leftover = product & _MASK_32
    return low + np.int64(product >> np.uint64(32))


@kernel
def _next_standard_normal(core: np.ndarray) -> float:
    """One ``Generator.standard_normal`` draw (numpy's 256-layer ziggurat)."""
    while True:
        bits = _next_uint64(core)
        layer = np.int64(bits & np.uint64(0xFF))
        bits = bits >> np.uint64(8)
        magnitude = (bits >> np.uint64(1)) & np.uint64(0x000FFFFFFFFFFFFF)
        x = float(magnitude) * _ZIGGURAT_W[layer]
        if bits & np.uint64(1):
            x = -x
        if magnitude < _ZIGGURAT_K[layer]:
            return x  # 99.3 % of the draws
        if layer == 0:
            while True:
                # Tail beyond r, with 1 − U (no log 0), as numpy.
                xx = -_ZIGGURAT_INVERSE_R * np.log1p(-_next_double(core))
                yy = -np.log1p(-_next_double(core))
                if yy + yy > xx * xx:
                    return -(_ZIGGURAT_R + xx) if (magnitude >> np.uint64(8)) & np.uint64(1) else _ZIGGURAT_R + xx
        elif (_ZIGGURAT_F[layer - 1] - _ZIGGURAT_F[layer]) * _next_double(core) + _ZIGGURAT_F[layer] < np.exp(-0.5 * x * x):
            return x


# ==============================================================================================
# Compiled kernels of the GA (core/compiled.py): one population of 64 is too small for numpy,
# whose per-call overhead dominated (dozens of calls per generation and population)
# ==============================================================================================


@kernel
def _niche_distance(parameters: np.ndarray, i: int, j: int, width: np.ndarray, periodic: bool) -> float:
    """Euclidean distance of rows i and j in parameter units, the shortest way round if periodic.

    The operations are those of the former numpy expression (|Δ|, then mod and min with the
    bound width, then the root of the sum of squares in joint order), so results are bitwise
    the same.
    """
    total = 0.0
    for k in range(parameters.shape[1]):
        difference = abs(parameters[i, k] - parameters[j, k])
        if periodic:
            # Shortest way round the circle of circumference = the bound width. The modulo is
            # skipped when it is the identity (0 ≤ |Δ| < width, always true of bounded
            # parameters): fmod is by far the costliest operation here.
            if difference >= width[k]:
                difference = difference % width[k]
            other = width[k] - difference
            if other < difference:
                difference = other
        total += difference * difference
    return np.sqrt(total)


@kernel
def _compute_niche_distances(
    parameters: np.ndarray, branches: np.ndarray, width: np.ndarray, periodic: bool
) -> np.ndarray:
    """Pairwise niche distances ``(P, P)``, +inf across branches (see :func:`_niche_distance`)."""
    count = parameters.shape[0]
    distances = np.empty((count, count))
    for i in range(count):
        for j in range(count):
            if branches[i] == branches[j]:
                distances[i, j] = _niche_distance(parameters, i, j, width, periodic)
            else:
                distances[i, j] = np.inf
    return distances


@kernel
def _sort_by_keys(first: np.ndarray, second: np.ndarray, fitness: np.ndarray) -> np.ndarray:
    """Stable order by ``first`` descending, then ``second`` descending, then fitness descending.

    Equal to ``np.lexsort((-fitness, ~second, ~first))`` for bool keys and non-NaN fitness.
    Insertion sort: P is a few dozen individuals, and it is stable by construction.
    """
    count = fitness.shape[0]
    order = np.arange(count)
    for position in range(1, count):
        index = order[position]
        cursor = position
        while cursor > 0:
            other = order[cursor - 1]
            # Does ``index`` go strictly before ``other``? Ties keep the population order.
            if first[index] != first[other]:
                before = first[index]
            elif second[index] != second[other]:
                before = second[index]
            else:
                before = fitness[index] > fitness[other]
            if not before:
                break
            order[cursor] = other
            cursor -= 1
        order[cursor] = index
    return order


@kernel
def _select_marked(indices: np.ndarray, marked: np.ndarray) -> np.ndarray:
    """The entries ``i`` of ``indices`` with ``marked[i]``, in their order (int64).

    The mask compaction of the clearing (winners in fitness order) and of the generation step
    (feasible winners), shared.
    """
    count = 0
    for index in indices:
        if marked[index]:
            count += 1
    selected = np.empty(count, dtype=np.int64)
    position = 0
    for index in indices:
        if marked[index]:
            selected[position] = index
            position += 1
    return selected


@kernel
def _clear_niches(
    parameters: np.ndarray,
    branches: np.ndarray,
    fitness: np.ndarray,
    feasible: np.ndarray,
    width: np.ndarray,
    periodic: bool,
    niche_radius: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Clearing with capacity 1 and the ranks, see :meth:`OneStepGeneticAlgorithm.compute_clearing`.

    ``fitness`` has no NaN (the caller maps NaN to −inf). Only the winners' rows of the distance
    matrix are needed, so they are computed on the fly.
    """
    count = fitness.shape[0]
    # Feasible first, then by fitness descending; stable so ties keep the population order.
    order = _sort_by_keys(feasible, np.zeros(count, dtype=np.bool_), fitness)
    cleared = np.zeros(count, dtype=np.bool_)
    is_winner = np.zeros(count, dtype=np.bool_)
    for index in order:
        if cleared[index]:
            continue
        is_winner[index] = True
        for other in range(count):
            if cleared[other]:
                continue  # clearing twice changes nothing: skip the distance
            # Other branches are other niches: their distance is +inf, inside only if the radius is.
            if branches[other] == branches[index]:
                inside = _niche_distance(parameters, index, other, width, periodic) <= niche_radius
            else:
                inside = np.inf <= niche_radius
            if inside:
                cleared[other] = True
    winners = _select_marked(order, is_winner)
    # Rank order (feasible, winner, fitness; stable): within each feasibility block of ``order``
    # the winners come first, then the cleared, each in ``order``'s order — a stable partition.
    ranks = np.empty(count, dtype=np.int64)
    rank = 0
    block_start = 0
    while block_start < count:
        block_end = block_start
        while block_end < count and feasible[order[block_end]] == feasible[order[block_start]]:
            block_end += 1
        for wanted in (True, False):
            for position in range(block_start, block_end):
                if is_winner[order[position]] == wanted:
                    ranks[order[position]] = rank
                    rank += 1
        block_start = block_end
    return winners, ranks


@kernel
def _bound_value(value: float, lower: float, upper: float, width: float, periodic: bool) -> float:
    """One parameter back inside its bounds: wrapped if periodic, else clipped (NaN stays NaN)."""
    if periodic:
        offset = value - lower
        # The modulo is the identity on (0, width) (the common case, a small step): skip it.
        if not (offset > 0.0 and offset < width):
            offset = offset % width
        return lower + offset
    if value < lower:
        return lower
    if value > upper:
        return upper
    return value


@kernel
def _breed_offspring(
    parameters: np.ndarray,
    branches: np.ndarray,
    ranks: np.ndarray,
    contenders: np.ndarray,
    uniforms: np.ndarray,
    forced_gene: np.ndarray,
    noise: np.ndarray,
    jump_draws: np.ndarray,
    shifts: np.ndarray,
    bounds: np.ndarray,
    periodic: bool,
    branch_count: int,
    constants: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Offspring of one generation from pre-drawn random numbers (see :func:`_advance_population`).

    Args:
        parameters: ``(P, d)`` evaluated population.
        branches: ``(P,)`` int64 its branches.
        ranks: ``(P,)`` int64 selection ranks, 0 the best.
        contenders: ``(2, C, T)`` int64 tournament contenders of the two parents.
        uniforms: ``(2 C d + C,)`` uniform [0, 1) draws: blend (C, d), crossing (C,), mutate (C, d).
        forced_gene: ``(C,)`` int64 gene mutated in a child that would be a clone.
        noise: ``(C, d)`` standard normal draws.
        jump_draws: ``(C,)`` uniform draws of the branch jump (empty if one branch).
        shifts: ``(C,)`` int64 branch shifts 1..branch_count−1 (empty if one branch).
        bounds: ``(4, d)`` lower bounds, upper bounds, their difference (the width) and the
            mutation standard deviation (mutation_scale × width), parameter units.
        periodic: Parameters wrap.
        branch_count: Number of branches.
        constants: ``(6,)`` BLX-α interval start −α and length (1 + α) − (−α), crossover rate,
            mutation rate, mating radius (parameter units), branch mutation rate.

    Returns:
        Tuple ``(children (C, d), child_branches (C,) int64)``.
    """
    offspring_count = contenders.shape[1]
    d = parameters.shape[1]
    lower, upper, width, mutation_sigma = bounds[0], bounds[1], bounds[2], bounds[3]
    blend_low, blend_range, crossover_rate, mutation_rate, mating_radius, branch_mutation_rate = (
        constants[0], constants[1], constants[2], constants[3], constants[4], constants[5]
    )
    children = np.empty((offspring_count, d))
    child_branches = np.empty(offspring_count, dtype=np.int64)
    difference = np.empty(d)
    mutate = np.empty(d, dtype=np.bool_)
    crossing_offset = offspring_count * d
    mutate_offset = crossing_offset + offspring_count
    for child in range(offspring_count):
        # Tournament on the ranks: the first contender of lowest rank (np.argmin's tie rule).
        first = second = 0
        for side in range(2):
            best = contenders[side, child, 0]
            for slot in range(1, contenders.shape[2]):
                contender = contenders[side, child, slot]
                if ranks[contender] < ranks[best]:
                    best = contender
            if side == 0:
                first = best
            else:
                second = best
        for k in range(d):
            value = parameters[second, k] - parameters[first, k]
            if periodic:
                value = value - width[k] * np.rint(value / width[k])
            difference[k] = value
        # Squared length summed as numpy's reduction does for d ≤ 8: first term + (0 + the rest).
        rest = 0.0
        for k in range(1, d):
            rest += difference[k] * difference[k]
        squared = difference[0] * difference[0] + rest if d > 1 else difference[0] * difference[0]
        # BLX-α with mating restriction (same branch, within mating_radius), as in :meth:`OneStepGeneticAlgorithm.advance`.
        mates = branches[first] == branches[second] and np.sqrt(squared) <= mating_radius
        crossing = uniforms[crossing_offset + child] < crossover_rate and mates
        any_mutation = False
        for k in range(d):
            mutate[k] = uniforms[mutate_offset + child * d + k] < mutation_rate
            any_mutation = any_mutation or mutate[k]
        if not crossing and not any_mutation:
            mutate[forced_gene[child]] = True
        for k in range(d):
            weight = blend_low + blend_range * uniforms[child * d + k] if crossing else 0.0
            value = parameters[first, k] + weight * difference[k]
            step = noise[child, k] * mutation_sigma[k] if mutate[k] else 0.0
            children[child, k] = _bound_value(value + step, lower[k], upper[k], width[k], periodic)
        child_branches[child] = branches[first]
        if branch_count > 1 and jump_draws[child] < branch_mutation_rate:
            child_branches[child] = (child_branches[child] + shifts[child]) % branch_count
    return children, child_branches



@kernel
def _advance_population(
    core: np.ndarray,
    head: np.ndarray,
    parameters: np.ndarray,
    branches: np.ndarray,
    fitness: np.ndarray,
    feasible: np.ndarray,
    niche_radius: float,
    elite_count: int,
    bounds: np.ndarray,
    periodic: bool,
    branch_count: int,
    constants: np.ndarray,
    tournament_size: int,
    immigrant_count: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One generation after the evaluation: clearing, ranks, then the next population.

    Next population = elites, offspring (:func:`_breed_offspring`), immigrants. The draws are
    those the numpy version made, in its order: tournament contenders ``integers(0, P, (2, C,
    T))``; blend, crossing and mutation doubles (2 C d + C); forced genes ``integers(0, d, C)``;
    ``normal(0, 1, (C, d))``; with several branches the jump doubles (C) and shifts
    ``integers(1, branch_count, C)``; immigrants ``lower + width · random((I, d))`` and
    ``integers(0, branch_count, I)``.

    Args:
        core, head: :func:`_pcg64_state_views` of the generator (advanced in place).
        parameters, branches: ``(P, d)``, ``(P,)`` int64 the evaluated population.
        fitness: ``(P,)`` fitness (NaN counts as −inf).
        feasible: ``(P,)`` bool.
        niche_radius: Clearing radius.
        elite_count: Most feasible niche winners kept.
        bounds, periodic, branch_count, constants: As in :func:`_breed_offspring`.
        tournament_size: T.
        immigrant_count: I.

    Returns:
        Tuple ``(winners, feasible_winners, parameters, branches, keep_priority)``: the niche
        winners and the feasible ones (best first) of the evaluated population, then the next
        population and its replacement priority for :meth:`OneStepGeneticAlgorithm.inject`
        (elites E..1, then 0).
    """
    cleaned = fitness.copy()
    for index in range(cleaned.shape[0]):
        if np.isnan(cleaned[index]):
            cleaned[index] = -np.inf
    winners, ranks = _clear_niches(parameters, branches, cleaned, feasible, bounds[2], periodic, niche_radius)
    feasible_winners = _select_marked(winners, feasible)
    elites = feasible_winners[: min(elite_count, feasible_winners.shape[0])]

    size, d = parameters.shape
    elite_count = elites.shape[0]
    offspring_count = size - elite_count - immigrant_count
    contenders = np.empty((2, offspring_count, tournament_size), dtype=np.int64)
    for side in range(2):
        for child in range(offspring_count):
            for slot in range(tournament_size):
                contenders[side, child, slot] = _next_bounded(core, head, 0, size)
    uniforms = np.empty(2 * offspring_count * d + offspring_count)
    for position in range(uniforms.shape[0]):
        uniforms[position] = _next_double(core)
    forced_gene = np.empty(offspring_count, dtype=np.int64)
    for child in range(offspring_count):
        forced_gene[child] = _next_bounded(core, head, 0, d)
    noise = np.empty((offspring_count, d))
    for child in range(offspring_count):
        for k in range(d):
            noise[child, k] = 0.0 + 1.0 * _next_standard_normal(core)  # normal(loc=0, scale=1)
    jump_draws = np.zeros(offspring_count)
    shifts = np.zeros(offspring_count, dtype=np.int64)
    if branch_count > 1:
        for child in range(offspring_count):
            jump_draws[child] = _next_double(core)
        for child in range(offspring_count):
            shifts[child] = _next_bounded(core, head, 1, branch_count)
    children, child_branches = _breed_offspring(
        parameters, branches, ranks, contenders, uniforms, forced_gene, noise, jump_draws, shifts,
        bounds, periodic, branch_count, constants,
    )
    new_parameters = np.empty((size, d))
    new_branches = np.empty(size, dtype=np.int64)
    keep_priority = np.zeros(size)
    # Element copies: a row assignment builds two reference-counted views per row.
    for row in range(elite_count):
        for k in range(d):
            new_parameters[row, k] = parameters[elites[row], k]
        new_branches[row] = branches[elites[row]]
        keep_priority[row] = float(elite_count - row)
    for child in range(offspring_count):
        for k in range(d):
            new_parameters[elite_count + child, k] = children[child, k]
        new_branches[elite_count + child] = child_branches[child]
    first_immigrant = elite_count + offspring_count
    for row in range(immigrant_count):
        for k in range(d):
            new_parameters[first_immigrant + row, k] = bounds[0, k] + bounds[2, k] * _next_double(core)
    for row in range(immigrant_count):
        new_branches[first_immigrant + row] = _next_bounded(core, head, 0, branch_count)
    return winners, feasible_winners, new_parameters, new_branches, keep_priority


@kernel
def _inject_rows(
    parameters: np.ndarray,
    branches: np.ndarray,
    keep_priority: np.ndarray,
    new_parameters: np.ndarray,
    new_branches: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    width: np.ndarray,
    periodic: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`OneStepGeneticAlgorithm.inject` on copies of the population.

    The slots are those of lowest ``keep_priority``, among equals the last slots first (as
    ``np.lexsort((-arange(P), keep_priority))``); ``keep_priority`` is set to +inf there, in place.

    Returns:
        Tuple ``(parameters (P, d), branches (P,), slots (k,) int64)``.
    """
    size = keep_priority.shape[0]
    order = np.empty(size, dtype=np.int64)
    for position in range(size):
        order[position] = size - 1 - position
    # Stable insertion sort by priority, from the last slot to the first.
    for position in range(1, size):
        index = order[position]
        cursor = position
        while cursor > 0 and keep_priority[index] < keep_priority[order[cursor - 1]]:
            order[cursor] = order[cursor - 1]
            cursor -= 1
        order[cursor] = index
    count = new_parameters.shape[0]
    slots = order[:count].copy()
    parameters = parameters.copy()
    branches = branches.copy()
    for row in range(count):
        slot = slots[row]
        for k in range(parameters.shape[1]):
            parameters[slot, k] = _bound_value(new_parameters[row, k], lower[k], upper[k], width[k], periodic)
        branches[slot] = new_branches[row]
        keep_priority[slot] = np.inf
    return parameters, branches, slots


# ==============================================================================================
# Genetic algorithm
# ==============================================================================================


@dataclass(frozen=True)
class GeneticAlgorithmSettings:
    """Settings of :class:`OneStepGeneticAlgorithm` (the seeds leave them open, ALGORITHMS §4).

    Attributes:
        population_size: P individuals per population.
        mutation_rate: Probability that a gene receives Gaussian noise.
        mutation_scale: Standard deviation of that noise as a fraction of the bound width.
        crossover_rate: Probability that a child is a blend of two parents (else a copy).
        niche_radius: Clearing radius in parameter units (rad for the arm parametrisations).
        peak_count: Maximum number of peaks returned.
        elite_count: Maximum number of feasible niche winners copied unchanged to the next
            generation (they are re-evaluated there, so a moving optimum is tracked, 000 §VI).
        branch_mutation_rate: Probability that a child jumps to another random branch.
        tournament_size: Individuals per selection tournament.
        immigrant_count: Uniformly random newcomers per generation, so that peaks that appear
            over time (000 Fig. 9) are discovered.
        blend_alpha: BLX-α extension of the blend interval beyond the two parents.
        mating_radius_factor: Parents mate (blend) only if in the same branch and within this
            many niche radii; otherwise the child is a mutated copy of the first parent.
    """

    population_size: int = 64
    mutation_rate: float = 0.3
    mutation_scale: float = 0.03
    crossover_rate: float = 0.6
    niche_radius: float = 0.3
    peak_count: int = 5
    elite_count: int = 8
    branch_mutation_rate: float = 0.05
    tournament_size: int = 2
    immigrant_count: int = 4
    blend_alpha: float = 0.3
    mating_radius_factor: float = 3.0

    def __post_init__(self) -> None:
        if self.population_size < 2:
            raise ValueError(f"population_size must be >= 2, got {self.population_size}")
        for name in ("mutation_rate", "crossover_rate", "branch_mutation_rate"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value}")
        if not self.mutation_scale >= 0.0:
            raise ValueError(f"mutation_scale must be >= 0, got {self.mutation_scale}")
        if not self.niche_radius >= 0.0:
            raise ValueError(f"niche_radius must be >= 0, got {self.niche_radius}")
        if self.peak_count < 1:
            raise ValueError(f"peak_count must be >= 1, got {self.peak_count}")
        if self.elite_count < 0 or self.immigrant_count < 0:
            raise ValueError("elite_count and immigrant_count must be >= 0")
        if self.elite_count + self.immigrant_count >= self.population_size:
            raise ValueError(
                f"elite_count + immigrant_count must be < population_size={self.population_size},"
                f" got {self.elite_count} + {self.immigrant_count}"
            )
        if self.tournament_size < 1:
            raise ValueError(f"tournament_size must be >= 1, got {self.tournament_size}")
        if not self.blend_alpha >= 0.0:
            raise ValueError(f"blend_alpha must be >= 0, got {self.blend_alpha}")
        if not self.mating_radius_factor >= 0.0:
            raise ValueError(f"mating_radius_factor must be >= 0, got {self.mating_radius_factor}")


class OneStepGeneticAlgorithm:
    """Real-time GA over (parameters, branch) with niching by clearing (ALGORITHMS §4).

    One generation is: evaluate the whole current population with the fitness of *now*, clear
    the niches, report the peaks, breed the next population (elites + offspring + immigrants).
    The population persists between calls, so with one generation per control period the search
    keeps following optima that move as the targets move (the seeds' 1-step GA, 000 §VI, 001 §3).
    Elites are carried over *and re-evaluated*, so their fitness is never stale.

    Ranking (feasibility rule, then clearing): feasible before infeasible, then niche winners
    before cleared individuals, then fitness. Infeasible individuals (no IK solution) carry no
    information in the seeds' landscape (constant 0, 002 Fig. 17), so they never outrank a
    feasible one.

    Clearing (Pétrowski 1996, capacity 1): in rank order, an individual not yet cleared becomes
    a niche winner and clears every other individual of the *same branch* within
    ``niche_radius`` (wrapped distance if ``periodic``). Different branches are different niches.

    The population can also be driven step by step (ask/tell): read :attr:`parameters` and
    :attr:`branches`, evaluate them, then call :meth:`advance` — the planner does so to evaluate
    several populations in one batch.

    Attributes:
        parameter_lower: ``(d,)`` lower bounds.
        parameter_upper: ``(d,)`` upper bounds.
        branch_count: Number of branches (indices 0..branch_count−1).
        settings: The GA settings.
        periodic: Parameters are angles: bounds wrap around, distances are wrapped.
        rng: The random generator (the only source of randomness).
        parameters: ``(P, d)`` current (to-be-evaluated) population.
        branches: ``(P,)`` int current branches.
        generation: Number of generations run so far.
        last_fitness: ``(P,)`` fitness of the last evaluated population (None before any).
        last_feasible: ``(P,)`` feasibility of the last evaluated population.
        last_winners: Indices (into the last evaluated population) of its niche winners, best first.
    """

    parameter_lower: np.ndarray
    parameter_upper: np.ndarray
    branch_count: int
    settings: GeneticAlgorithmSettings
    periodic: bool
    rng: np.random.Generator
    parameters: np.ndarray
    branches: np.ndarray
    generation: int
    last_fitness: np.ndarray | None
    last_feasible: np.ndarray | None
    last_winners: np.ndarray

    def __init__(
        self,
        parameter_lower: np.ndarray,
        parameter_upper: np.ndarray,
        branch_count: int = 1,
        population_size: int = 64,
        mutation_rate: float = 0.3,
        mutation_scale: float = 0.03,
        crossover_rate: float = 0.6,
        niche_radius: float = 0.3,
        peak_count: int = 5,
        elite_count: int = 8,
        periodic: bool = False,
        rng: np.random.Generator | None = None,
        branch_mutation_rate: float = 0.05,
        tournament_size: int = 2,
        immigrant_count: int = 4,
        blend_alpha: float = 0.3,
        mating_radius_factor: float = 3.0,
    ) -> None:
        """Create the GA with a uniformly random initial population.

        Args:
            parameter_lower: ``(d,)`` lower bounds.
            parameter_upper: ``(d,)`` upper bounds (> lower).
            branch_count: Number of discrete branches (≥ 1).
            population_size: See :class:`GeneticAlgorithmSettings` (same for the next arguments).
            mutation_rate: Per-gene mutation probability.
            mutation_scale: Mutation standard deviation as a fraction of the bound width.
            crossover_rate: Blend-crossover probability.
            niche_radius: Clearing radius in parameter units.
            peak_count: Maximum number of peaks returned.
            elite_count: Maximum number of niche winners kept unchanged.
            periodic: True if the parameters are angles that wrap at the bounds.
            rng: Random generator; a fresh ``default_rng(0)`` if None (deterministic).
            branch_mutation_rate: Probability of a jump to another branch.
            tournament_size: Tournament size of the selection.
            immigrant_count: Random newcomers per generation.
            blend_alpha: BLX-α of the crossover.
            mating_radius_factor: Mating restriction, in niche radii.
        """
        settings = GeneticAlgorithmSettings(
            population_size=population_size,
            mutation_rate=mutation_rate,
            mutation_scale=mutation_scale,
            crossover_rate=crossover_rate,
            niche_radius=niche_radius,
            peak_count=peak_count,
            elite_count=elite_count,
            branch_mutation_rate=branch_mutation_rate,
            tournament_size=tournament_size,
            immigrant_count=immigrant_count,
            blend_alpha=blend_alpha,
            mating_radius_factor=mating_radius_factor,
        )
        self._setup(parameter_lower, parameter_upper, branch_count, settings, periodic, rng)

    @classmethod
    def from_settings(
        cls,
        parameter_lower: np.ndarray,
        parameter_upper: np.ndarray,
        branch_count: int,
        settings: GeneticAlgorithmSettings,
        periodic: bool,
        rng: np.random.Generator,
    ) -> "OneStepGeneticAlgorithm":
        """Create the GA from a :class:`GeneticAlgorithmSettings`."""
        ga = cls.__new__(cls)
        ga._setup(parameter_lower, parameter_upper, branch_count, settings, periodic, rng)
        return ga

    def _setup(
        self,
        parameter_lower: np.ndarray,
        parameter_upper: np.ndarray,
        branch_count: int,
        settings: GeneticAlgorithmSettings,
        periodic: bool,
        rng: np.random.Generator | None,
    ) -> None:
        self.parameter_lower = np.atleast_1d(np.asarray(parameter_lower, dtype=float)).copy()
        self.parameter_upper = np.atleast_1d(np.asarray(parameter_upper, dtype=float)).copy()
        if self.parameter_lower.shape != self.parameter_upper.shape or self.parameter_lower.ndim != 1:
            raise ValueError("parameter_lower and parameter_upper must be (d,) arrays of the same d")
        if not np.all(self.parameter_upper > self.parameter_lower):
            raise ValueError("parameter_upper must exceed parameter_lower in every dimension")
        if int(branch_count) < 1:
            raise ValueError(f"branch_count must be >= 1, got {branch_count}")
        self.branch_count = int(branch_count)
        self.settings = settings
        self.periodic = bool(periodic)
        self.rng = np.random.default_rng(0) if rng is None else rng
        self._random_state_of = None
        self._random_state()  # a PCG64 generator is required (TypeError otherwise)
        self._width = self.parameter_upper - self.parameter_lower
        # Arguments of _breed_offspring computed once (the settings are frozen).
        self._bounds = np.stack(
            [self.parameter_lower, self.parameter_upper, self._width, settings.mutation_scale * self._width]
        )
        self._breed_constants = np.array(
            [
                -settings.blend_alpha,
                (1.0 + settings.blend_alpha) - (-settings.blend_alpha),
                settings.crossover_rate,
                settings.mutation_rate,
                settings.mating_radius_factor * settings.niche_radius,
                settings.branch_mutation_rate,
            ]
        )
        self.parameters, self.branches = self._sample(settings.population_size)
        # Replacement priority of the pending population for inject(): higher = keep longer.
        # Elites get their rank; bred and random individuals are unevaluated and rank lowest.
        self._keep_priority = np.zeros(settings.population_size)
        self.generation = 0
        self.last_fitness = None
        self.last_feasible = None
        self.last_winners = np.zeros(0, dtype=int)

    # -- properties ----------------------------------------------------------------------------

    @property
    def parameter_dimension(self) -> int:
        """Number d of continuous parameters."""
        return int(self.parameter_lower.size)

    @property
    def population_size(self) -> int:
        """Number P of individuals."""
        return self.settings.population_size

    # -- geometry of the parameter space ---------------------------------------------------------

    def _sample(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        # lower + width · U[0, 1) is what ``Generator.uniform(lower, upper)`` computes, draw for draw.
        parameters = self.parameter_lower + self._width * self.rng.random((count, self.parameter_dimension))
        branches = self.rng.integers(0, self.branch_count, size=count)
        return parameters, branches

    def _bound(self, parameters: np.ndarray) -> np.ndarray:
        """Bring parameters back inside the bounds: wrap if periodic, clip otherwise."""
        if self.periodic:
            return self.parameter_lower + np.mod(parameters - self.parameter_lower, self._width)
        return np.clip(parameters, self.parameter_lower, self.parameter_upper)

    def compute_distances(self, parameters: np.ndarray, branches: np.ndarray) -> np.ndarray:
        """Pairwise niche distances of a population, ``(P, P)``; +inf across branches.

        Args:
            parameters: ``(P, d)`` parameters.
            branches: ``(P,)`` branches.

        Returns:
            Euclidean distances in parameter units (wrapped if periodic).
        """
        parameters = np.ascontiguousarray(parameters, dtype=float)
        branches = np.ascontiguousarray(branches, dtype=np.int64)
        return _compute_niche_distances(parameters, branches, self._width, self.periodic)

    # -- niching and ranking -----------------------------------------------------------------------

    def compute_clearing(
        self, parameters: np.ndarray, branches: np.ndarray, fitness: np.ndarray, feasible: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Clearing with capacity 1 (Pétrowski 1996) and the selection ranks.

        Args:
            parameters: ``(P, d)`` evaluated population.
            branches: ``(P,)`` its branches.
            fitness: ``(P,)`` fitness (higher is better; NaN counts as −inf).
            feasible: ``(P,)`` bool.

        Returns:
            Tuple ``(winners, ranks)``: niche-winner indices in rank order (best first), and
            ``(P,)`` int ranks, 0 the best (feasible, winner, fitness; lexicographic).
        """
        fitness = np.asarray(fitness, dtype=float)
        fitness = np.where(np.isnan(fitness), -np.inf, fitness)
        return _clear_niches(
            np.ascontiguousarray(parameters, dtype=float),
            np.ascontiguousarray(branches, dtype=np.int64),
            fitness,
            np.ascontiguousarray(feasible, dtype=bool),
            self._width,
            self.periodic,
            float(self.settings.niche_radius),
        )

    # -- the generation ----------------------------------------------------------------------------

    def advance(
        self,
        fitness: np.ndarray,
        feasible: np.ndarray,
        configurations: np.ndarray | None = None,
        amsip: np.ndarray | None = None,
    ) -> list[Peak]:
        """Complete one generation from the evaluation of the current population (tell).

        Clearing and ranks as :meth:`compute_clearing`; then the next population = elites, then
        offspring, then immigrants. Offspring: tournament selection on the ranks (scale-free:
        AMSIP magnitudes differ between robots); BLX-α blend along the (wrapped) segment between
        the parents with mating restriction (only parents of the same branch within
        mating_radius mate, since a blend of two different peaks usually lands in a valley
        between them); Gaussian mutation per gene, one gene forced in a child that would
        otherwise be a clone (cleared at once, a wasted evaluation); branch mutation, a jump to
        another branch (same parameters, other IK solution). All in one compiled call
        (:func:`_advance_population`), which draws from :attr:`rng` itself.

        Args:
            fitness: ``(P,)`` fitness of :attr:`parameters` / :attr:`branches`.
            feasible: ``(P,)`` bool; infeasible individuals are never peaks nor elites.
            configurations: Optional ``(P, n)`` payload copied into the peaks.
            amsip: Optional ``(P,)`` payload copied into the peaks (default: the fitness).

        Returns:
            Up to ``peak_count`` feasible niche winners of the evaluated population, best first.
        """
        settings = self.settings
        size = settings.population_size
        fitness = np.ascontiguousarray(fitness, dtype=float).reshape(size)
        feasible = np.ascontiguousarray(feasible, dtype=bool).reshape(size)
        core, head = self._random_state()
        parameters, branches = self.parameters, self.branches
        # Clearing, then elites + offspring + immigrants (see _advance_population), in one kernel.
        winners, feasible_winners, self.parameters, self.branches, self._keep_priority = _advance_population(
            core,
            head,
            np.ascontiguousarray(parameters),
            np.ascontiguousarray(branches),
            fitness,
            feasible,
            float(settings.niche_radius),
            settings.elite_count,
            self._bounds,
            self.periodic,
            self.branch_count,
            self._breed_constants,
            settings.tournament_size,
            settings.immigrant_count,
        )
        # One gathered copy per payload; each peak holds a row of it (no copy per peak).
        chosen = feasible_winners[: settings.peak_count]
        chosen_parameters = parameters[chosen]
        chosen_configurations = None if configurations is None else np.asarray(configurations, dtype=float)[chosen]
        chosen_fitness = fitness[chosen].tolist()
        chosen_amsip = chosen_fitness if amsip is None else np.asarray(amsip, dtype=float)[chosen].tolist()
        peaks = [
            _make_peak(
                chosen_parameters[k],
                branch,
                chosen_fitness[k],
                None if chosen_configurations is None else chosen_configurations[k],
                chosen_amsip[k],
            )
            for k, branch in enumerate(branches[chosen].tolist())
        ]
        self.last_fitness = fitness.copy()
        self.last_feasible = feasible.copy()
        self.last_winners = winners
        self.generation += 1
        return peaks

    def __getstate__(self) -> dict:
        # The state views alias this process's generator memory: a copy or a pickle rebuilds them
        # from its own generator on first use.
        state = self.__dict__.copy()
        state["_random_state_of"] = state["_random_views"] = None
        return state

    def _random_state(self) -> tuple[np.ndarray, np.ndarray]:
        """State views of :attr:`rng` for the kernels (rebuilt if the generator was replaced)."""
        if self._random_state_of is not self.rng:
            self._random_views = _pcg64_state_views(self.rng)
            self._random_state_of = self.rng
        return self._random_views

    def inject(self, parameters: np.ndarray, branches: np.ndarray) -> np.ndarray:
        """Replace the worst pending individuals by given ones (evaluated at the next generation).

        The planner injects the actual arm's parameters every period so that the GA always
        evaluates where the arm is. Unevaluated offspring and immigrants are replaced first (the
        last ones first), elites only if more individuals are injected than there are non-elites.

        Args:
            parameters: ``(k, d)`` parameters (wrapped / clipped into the bounds).
            branches: ``(k,)`` branches (or a scalar).

        Returns:
            ``(k,)`` int population slots that now hold the injected individuals.
        """
        parameters = np.ascontiguousarray(parameters, dtype=float).reshape(-1, self.parameter_dimension)
        count = parameters.shape[0]
        if count > self.population_size:
            raise ValueError(f"cannot inject {count} individuals into a population of {self.population_size}")
        branches = np.asarray(branches, dtype=np.int64)
        branches = np.ascontiguousarray(branches if branches.shape == (count,) else np.broadcast_to(branches, (count,)))
        if _any_outside(branches, self.branch_count):  # one compiled pass, not min() and max()
            raise ValueError(f"branches must be in 0..{self.branch_count - 1}")
        # Lowest priority first; among equals, the last slots first (see _inject_rows).
        self.parameters, self.branches, slots = _inject_rows(
            self.parameters,
            self.branches,
            self._keep_priority,
            parameters,
            branches,
            self.parameter_lower,
            self.parameter_upper,
            self._width,
            self.periodic,
        )
        return slots

    def evolve(self, fitness_fn: FitnessFunction, generations: int = 1) -> list[Peak]:
        """Run exactly ``generations`` generations (one per control period in the 1-step GA).

        Args:
            fitness_fn: ``(parameters (P, d), branches (P,)) -> (fitness (P,), feasible (P,))``,
                optionally returning ``(fitness, feasible, configurations (P, n), amsip (P,))``.
            generations: Number of generations (≥ 1).

        Returns:
            The peaks of the last evaluated generation, best first.
        """
        if generations < 1:
            raise ValueError(f"generations must be >= 1, got {generations}")
        peaks: list[Peak] = []
        for _ in range(generations):
            result = fitness_fn(self.parameters, self.branches)
            peaks = self.advance(*result)
        return peaks


# ==============================================================================================
# Reachability dynamic programming (000 §II, Fig. 2)
# ==============================================================================================


#: Above this many node pairs per level the DP transition uses spatial hashing (same result).
DENSE_TRANSITION_PAIRS = 262144

#: ``blocked`` argument of :func:`_run_dense_levels` when no edge is excluded.
_NO_BLOCKED_EDGES = np.zeros((0, 3), dtype=np.int64)


@kernel
def _run_dense_levels(
    start: int,
    stop: int,
    root: np.ndarray,
    configurations: np.ndarray,
    offsets: np.ndarray,
    scores: np.ndarray,
    allowed: np.ndarray,
    steps: np.ndarray,
    root_label: int,
    labels: np.ndarray,
    use_labels: bool,
    blocked: np.ndarray,
    values: np.ndarray,
    back_pointers: np.ndarray,
) -> int:
    """DP levels ``start..stop−1`` over all node pairs (:func:`compute_reachable_sequence`).

    Level i's nodes are rows ``offsets[i]:offsets[i+1]`` of the flat arrays; level −1 is the
    root (value 0). A node's value is the best value of a reachable predecessor plus its score,
    −inf if it has none or is not ``allowed``; its back pointer is that predecessor's index in
    its level, the lowest index among ties (0 if none), as ``np.argmax`` would pick.

    Args:
        start: First level to compute; levels before it hold their values already.
        stop: One past the last level to compute.
        root: ``(n,)`` root configuration.
        configurations: ``(K, n)`` node configurations of all levels.
        offsets: ``(L + 1,)`` int64 first row of each level, then K.
        scores: ``(K,)`` node scores.
        allowed: ``(K,)`` bool, nodes that may be used.
        steps: ``(L, n)`` largest joint moves into each level.
        root_label: Branch label of the root (with ``use_labels``).
        labels: ``(K,)`` int64 node labels; an edge must join equal labels (with ``use_labels``).
        use_labels: Whether labels constrain the edges.
        blocked: ``(m, 3)`` int64 rows (level, predecessor index, node index) of excluded edges.
        values: ``(K,)`` DP values, written for the computed levels.
        back_pointers: ``(K,)`` int64 back pointers, written for the computed levels.

    Returns:
        The first level in ``start..stop−1`` without allowed nodes or without any reachable one
        (the depth reached), or ``stop``.
    """
    n = root.shape[0]
    for level in range(start, stop):
        begin, end = offsets[level], offsets[level + 1]
        previous_begin = 0 if level == 0 else offsets[level - 1]
        previous_count = 1 if level == 0 else offsets[level] - previous_begin
        excluded = np.zeros((previous_count, end - begin), dtype=np.bool_)
        for row in range(blocked.shape[0]):
            if blocked[row, 0] == level:
                excluded[blocked[row, 1], blocked[row, 2]] = True
        any_allowed = False
        any_reached = False
        for node in range(begin, end):
            values[node] = -np.inf
            back_pointers[node] = 0
            if not allowed[node]:
                continue
            any_allowed = True
            best_value = -np.inf
            best_previous = 0
            for previous in range(previous_count):
                previous_value = 0.0 if level == 0 else values[previous_begin + previous]
                # A predecessor that cannot beat the best so far is never chosen (strict >, the
                # lowest index wins ties): skip its joint test.
                if not previous_value > best_value:
                    continue
                if not np.isfinite(previous_value) or excluded[previous, node - begin]:
                    continue
                if use_labels:
                    previous_label = root_label if level == 0 else labels[previous_begin + previous]
                    if previous_label != labels[node]:
                        continue
                within = True
                for joint in range(n):
                    previous_joint = root[joint] if level == 0 else configurations[previous_begin + previous, joint]
                    if not abs(configurations[node, joint] - previous_joint) <= steps[level, joint]:
                        within = False
                        break
                if within:
                    best_value = previous_value
                    best_previous = previous
            back_pointers[node] = best_previous
            if np.isfinite(best_value):
                values[node] = best_value + scores[node]
                any_reached = True
        if not any_allowed or not any_reached:
            return level
    return stop


def _compute_transitions_hashed(
    previous_configurations: np.ndarray,
    previous_values: np.ndarray,
    configurations: np.ndarray,
    steps: np.ndarray,
    hash_joints: np.ndarray,
    blocked: tuple[np.ndarray, np.ndarray] | None = None,
    labels: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Same as the dense transition, enumerating only pairs in neighbouring hash cells.

    With cells of one step per hashed joint, :math:`|\\Delta q_j| \\le s_j` implies the cell indices
    differ by at most one, so the 3^h neighbouring cells hold every reachable predecessor: exact.
    Ties go to the lowest predecessor index, as in the dense transition
    (:func:`_run_dense_levels`). ``blocked`` = (predecessor indices, node indices among the
    allowed) of edges excluded besides the speed test; ``labels`` = (predecessor labels, node
    labels): an edge must join equal labels.
    """
    count = configurations.shape[0]
    best_value = np.full(count, -np.inf)
    best_previous = np.zeros(count, dtype=int)
    alive = np.flatnonzero(np.isfinite(previous_values))
    if alive.size == 0 or count == 0:
        return best_value, best_previous
    scale = steps[hash_joints]
    cells_previous = np.floor(previous_configurations[alive][:, hash_joints] / scale).astype(np.int64)
    cells = np.floor(configurations[:, hash_joints] / scale).astype(np.int64)
    low = np.minimum(cells_previous.min(axis=0), cells.min(axis=0)) - 1
    extent = np.maximum(cells_previous.max(axis=0), cells.max(axis=0)) - low + 2

    def cell_key(cell: np.ndarray) -> np.ndarray:
        key = np.zeros(cell.shape[0], dtype=np.int64)
        for k in range(cell.shape[1]):
            key = key * extent[k] + (cell[:, k] - low[k])
        return key

    keys_previous = cell_key(cells_previous)
    # Stable: inside a cell the predecessors stay in increasing index order (tie rule below).
    order = np.argsort(keys_previous, kind="stable")
    sorted_keys = keys_previous[order]
    sorted_index = alive[order]
    sorted_values = previous_values[sorted_index]
    previous_columns = np.ascontiguousarray(previous_configurations[sorted_index].T)  # (n, K_alive)
    columns = np.ascontiguousarray(configurations.T)  # (n, K)
    blocked_keys = None
    if blocked is not None and blocked[0].size:
        blocked_keys = np.unique(blocked[0].astype(np.int64) * count + blocked[1])
    for offset in itertools.product((-1, 0, 1), repeat=hash_joints.size):
        keys = cell_key(cells + np.asarray(offset, dtype=np.int64))
        left = np.searchsorted(sorted_keys, keys, side="left")
        counts = np.searchsorted(sorted_keys, keys, side="right") - left
        occupied = np.flatnonzero(counts)
        if occupied.size == 0:
            continue
        run_counts = counts[occupied]
        total = int(run_counts.sum())
        run_starts = np.cumsum(run_counts) - run_counts
        # Pair p belongs to run r (next node occupied[r]); its predecessor sits at sorted position
        # left + (p − run start): every run is one cell, contiguous in the sorted order.
        run_of_pair = np.repeat(np.arange(occupied.size), run_counts)
        position = np.repeat(left[occupied] - run_starts, run_counts) + np.arange(total)
        next_index = occupied[run_of_pair]
        within = np.ones(total, dtype=bool)
        for joint in range(columns.shape[0]):
            within &= np.abs(columns[joint][next_index] - previous_columns[joint][position]) <= steps[joint]
        if blocked_keys is not None:
            within &= ~np.isin(sorted_index[position].astype(np.int64) * count + next_index, blocked_keys)
        if labels is not None:
            within &= labels[0][sorted_index[position]] == labels[1][next_index]
        values = np.where(within, sorted_values[position], -np.inf)
        run_best = np.maximum.reduceat(values, run_starts)
        # First position reaching the run's best = lowest predecessor index among the ties.
        hits = np.flatnonzero((values == run_best[run_of_pair]) & within)
        if hits.size == 0:
            continue
        runs, first = np.unique(run_of_pair[hits], return_index=True)
        candidate_value = run_best[runs]
        candidate_previous = sorted_index[position[hits[first]]]
        targets = occupied[runs]
        current_value, current_previous = best_value[targets], best_previous[targets]
        better = (candidate_value > current_value) | (
            (candidate_value == current_value) & (candidate_previous < current_previous)
        )
        best_value[targets[better]] = candidate_value[better]
        best_previous[targets[better]] = candidate_previous[better]
    return best_value, best_previous


def _choose_hash_joints(
    previous_configurations: np.ndarray, configurations: np.ndarray, steps: np.ndarray, count: int
) -> np.ndarray:
    """The ``count`` joints whose value span is largest in steps: the most selective cells."""
    usable = np.isfinite(steps) & (steps > 0.0)
    both = np.concatenate([previous_configurations, configurations], axis=0)
    span = np.where(usable, (both.max(axis=0) - both.min(axis=0)) / np.where(usable, steps, 1.0), -1.0)
    chosen = np.argsort(-span, kind="stable")[:count]
    return np.sort(chosen[span[chosen] > 1.0])


#: Signature of a transition (edge) test: ``(levels (E,), starts (E, n), ends (E, n)) -> passable
#: (E,)``. ``levels[e]`` is the index of the level edge e enters (0: from the root); one call checks
#: the edges of all levels of a round (one batch, one FK).
TransitionCheck = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]

#: The lazy edge search of :func:`compute_reachable_sequence` verifies, in round r = 0, 1, ...,
#: the sequences ending at the best min(2^r, this) nodes of the deepest level in one batch.
TRANSITION_BATCH_MAX = 16


#: Lowest node score of a reachable sequence: S < 0 is a collision (000 §II).
SEQUENCE_MINIMUM_SCORE = 0.0
#: Joints the spatial hash of large DP levels uses (:func:`compute_reachable_sequence`).
SEQUENCE_HASH_JOINTS = 3


def compute_reachable_sequence(
    root_configuration: np.ndarray,
    level_configurations: Sequence[np.ndarray],
    level_scores: Sequence[np.ndarray],
    max_joint_steps: np.ndarray,
    minimum_score: float = SEQUENCE_MINIMUM_SCORE,
    hash_joint_count: int = SEQUENCE_HASH_JOINTS,
    transition_check: TransitionCheck | None = None,
    max_transition_checks: int | None = None,
    root_branch: int | None = None,
    level_branches: Sequence[np.ndarray] | None = None,
) -> ReachableSequence:
    """Best reachable sequence through layered nodes (000 §II): DP over the levels.

    Level 0 follows the root (the current configuration). A node of level i can follow a node of
    level i−1 if every joint moves by at most its step bound, :math:`|q_{b,j} - q_{a,j}| \\le
    \\Delta_{i,j}` (the actual joint values: the arm must really travel that far), and, with a
    ``transition_check``, if that check passes the edge (e.g. the motion between the two
    configurations does not collide, :class:`~avoidman_ros.core.reachability.HandPathMotion`), and, with branch
    labels, if both lie on the same IK branch. Nodes whose score is
    below ``minimum_score`` (S < 0 is a collision, 000 §II) or not finite are excluded. Among the
    sequences that reach the deepest level, the one of highest total score wins; so a sequence
    through the best first node that leads only into collisions later is not chosen.

    Transitions are vectorised over all node pairs for small levels; for large ones (the offline
    planner's thousands of candidates per sample) the pairs are enumerated through a spatial hash
    on ``hash_joint_count`` joints, which gives the same result.

    Edge checks are lazy (as in Lazy PRM, Bohlin & Kavraki 2000): checking every speed-feasible
    edge is far too costly (thousands per control period), but only the edges of the chosen
    sequence matter. The DP first runs with unchecked edges passable; the edges of the best
    sequences found are checked in one batch (round r checks the sequences ending at the best
    min(2^r, :data:`TRANSITION_BATCH_MAX`) deepest nodes), failed edges are excluded, and the DP
    is rerun from the first level that lost an edge, until the best sequence has only checked,
    passable edges. Since excluding edges can only lower the optimum, that sequence is optimal
    (deepest, then highest total) over the passable edges: the same depth and total as checking
    every edge up front. Each edge is checked at most once per call.

    Args:
        root_configuration: ``(n,)`` configuration before level 0.
        level_configurations: Per level i, ``(k_i, n)`` node configurations.
        level_scores: Per level i, ``(k_i,)`` node scores (AMSIP).
        max_joint_steps: ``(n,)`` or ``(L, n)`` largest allowed move of each joint into level i
            (e.g. :math:`v_{max,j}\\,\\hat t`).
        minimum_score: Nodes scoring below this are excluded.
        hash_joint_count: Joints used by the spatial hash of large levels (0 = always dense).
        transition_check: Optional edge test, see :data:`TransitionCheck`; None = every
            speed-feasible edge is passable (the speed test alone).
        max_transition_checks: Budget of edge checks per call (None: unlimited). When the next
            round would exceed it, the search stops and returns the deepest, then best, sequence
            over the edges already checked passable (``budget_exhausted``): still a sequence the
            check passed, possibly shallower or worse than the optimum.
        root_branch: IK branch of the root; with ``level_branches`` (per level, ``(k_i,)`` int
            branches of the nodes) an edge must keep the branch. Checked for every pair (cheap),
            before any transition check.
        level_branches: See ``root_branch``; both or neither.

    Returns:
        The chosen :class:`ReachableSequence` (ties: lowest node index, for the edges known when
        the search stopped).
    """
    levels = len(level_configurations)
    if len(level_scores) != levels:
        raise ValueError("level_configurations and level_scores must have the same length")
    root = np.ascontiguousarray(root_configuration, dtype=float).reshape(-1)
    n = root.shape[0]
    steps_given = np.asarray(max_joint_steps, dtype=float)
    steps = np.empty((levels, n))
    steps[:] = steps_given if steps_given.ndim == 1 else steps_given.reshape(levels, n)
    # All levels in flat arrays: level i is rows offsets[i]:offsets[i+1] (one kernel call per DP).
    level_configurations = [np.asarray(c, dtype=float).reshape(-1, n) for c in level_configurations]
    sizes = [c.shape[0] for c in level_configurations]
    offsets = np.array([0, *itertools.accumulate(sizes)], dtype=np.int64)
    configurations = np.concatenate(level_configurations, axis=0) if levels else np.zeros((0, n))
    scores = np.concatenate([np.asarray(v, dtype=float).reshape(-1) for v in level_scores]) if levels else np.zeros(0)
    if scores.shape[0] != configurations.shape[0]:
        raise ValueError("each level needs one score per node")
    allowed = np.isfinite(scores) & (scores >= minimum_score)
    if (root_branch is None) != (level_branches is None):
        raise ValueError("give both root_branch and level_branches, or neither")
    labels = np.zeros(configurations.shape[0], dtype=np.int64)
    if level_branches is not None:
        if len(level_branches) != levels:
            raise ValueError("level_branches must have one array per level")
        labels = np.concatenate(
            [np.asarray(b, dtype=np.int64).reshape(sizes[i]) for i, b in enumerate(level_branches)]
        ) if levels else labels
    use_labels = level_branches is not None
    root_label = int(root_branch) if use_labels else 0
    return _search_reachable_sequence(
        root, configurations, offsets, sizes, scores, allowed, steps, labels, use_labels, root_label,
        hash_joint_count, transition_check, max_transition_checks,
    )


def _search_reachable_sequence(
    root: np.ndarray,
    configurations: np.ndarray,
    offsets: np.ndarray,
    sizes: list[int],
    scores: np.ndarray,
    allowed: np.ndarray,
    steps: np.ndarray,
    labels: np.ndarray,
    use_labels: bool,
    root_label: int,
    hash_joint_count: int,
    transition_check: TransitionCheck | None,
    max_transition_checks: int | None,
) -> ReachableSequence:
    """The search of :func:`compute_reachable_sequence` on its flat, validated arrays.

    The on-line planner gathers its nodes into flat arrays anyway and calls this directly (no
    per-level lists, conversions and concatenations every period).

    Args:
        root: ``(n,)`` float64 root configuration.
        configurations: ``(K, n)`` C-contiguous float64 nodes of all levels, level i in rows
            ``offsets[i]:offsets[i+1]``.
        offsets: ``(L + 1,)`` int64, 0 then the cumulative ``sizes``.
        sizes: Nodes per level.
        scores: ``(K,)`` float64 node scores.
        allowed: ``(K,)`` bool: finite score at least the minimum score.
        steps: ``(L, n)`` float64 largest joint moves into each level.
        labels: ``(K,)`` int64 branch labels (used with ``use_labels``).
        use_labels: Whether an edge must join equal labels.
        root_label: Label of the root.
        hash_joint_count, transition_check, max_transition_checks: As in
            :func:`compute_reachable_sequence`.
    """
    levels = len(sizes)
    n = root.shape[0]
    bounds = offsets.tolist()  # Python ints: slicing and indexing without numpy scalars

    def level_slice(level: int) -> slice:
        return slice(bounds[level], bounds[level + 1])

    # Large levels (the offline planner's) go through the spatial hash; decided once per level
    # since it depends on the node counts and configurations only.
    hash_joints_of: list[np.ndarray | None] = [None] * levels
    for level in range(levels):
        previous_count = 1 if level == 0 else sizes[level - 1]
        if hash_joint_count <= 0 or previous_count * sizes[level] <= DENSE_TRANSITION_PAIRS:
            continue  # small for sure (the allowed nodes are fewer): dense
        allowed_count = int(np.count_nonzero(allowed[level_slice(level)]))
        if previous_count * allowed_count > DENSE_TRANSITION_PAIRS:
            previous = root[None] if level == 0 else configurations[level_slice(level - 1)]
            joints = _choose_hash_joints(
                previous, configurations[level_slice(level)][allowed[level_slice(level)]], steps[level], hash_joint_count
            )
            hash_joints_of[level] = joints if joints.size else None
    all_dense = not any(joints is not None for joints in hash_joints_of)

    # Best total per node (−inf if unreachable) and back pointers: every computed level writes
    # all its entries (both DP paths), and only computed levels are read.
    values = np.empty(configurations.shape[0])
    back_pointers = np.empty(configurations.shape[0], dtype=np.int64)
    verified: list[set[tuple[int, int]]] = [set() for _ in range(levels)]  # passable edges
    blocked: list[set[tuple[int, int]]] = [set() for _ in range(levels)]  # failed edges

    def run_hashed_level(level: int) -> bool:
        """One level through :func:`_compute_transitions_hashed`; False if nothing is reached."""
        rows = level_slice(level)
        level_allowed = allowed[rows]
        previous = root[None] if level == 0 else configurations[level_slice(level - 1)]
        previous_values = np.zeros(1) if level == 0 else values[level_slice(level - 1)]
        excluded = None
        if blocked[level]:
            pairs = np.array(sorted(blocked[level]), dtype=int).reshape(-1, 2)
            excluded = (pairs[:, 0], (np.cumsum(level_allowed) - 1)[pairs[:, 1]])
        level_labels = None
        if use_labels:
            previous_labels = np.array([root_label]) if level == 0 else labels[level_slice(level - 1)]
            level_labels = (previous_labels, labels[rows][level_allowed])
        best_value, best_allowed = _compute_transitions_hashed(
            previous,
            previous_values,
            configurations[rows][level_allowed],
            steps[level],
            hash_joints_of[level],
            excluded,
            level_labels,
        )
        level_values = np.full(sizes[level], -np.inf)
        level_values[level_allowed] = np.where(np.isfinite(best_value), best_value + scores[rows][level_allowed], -np.inf)
        best_previous = np.zeros(sizes[level], dtype=np.int64)
        best_previous[level_allowed] = best_allowed
        values[rows], back_pointers[rows] = level_values, best_previous
        return bool(level_allowed.any()) and bool(np.any(np.isfinite(level_values)))

    def run_from(start: int) -> int:
        """(Re)compute levels start.. (the earlier ones are kept); returns the depth reached."""
        rows = [(level, a, b) for level in range(start, levels) for a, b in sorted(blocked[level])]
        blocked_rows = np.array(rows, dtype=np.int64).reshape(-1, 3) if rows else _NO_BLOCKED_EDGES
        if all_dense:  # the on-line planner's levels: one kernel call
            return _run_dense_levels(
                start, levels, root, configurations, offsets, scores, allowed, steps, root_label, labels,
                use_labels, blocked_rows, values, back_pointers,
            )
        level = start
        while level < levels:
            if hash_joints_of[level] is not None:
                if not run_hashed_level(level):
                    return level
                level += 1
                continue
            stop = level + 1
            while stop < levels and hash_joints_of[stop] is None:
                stop += 1
            reached = _run_dense_levels(
                level, stop, root, configurations, offsets, scores, allowed, steps, root_label, labels,
                use_labels, blocked_rows, values, back_pointers,
            )
            if reached < stop:
                return reached
            level = stop
        return levels

    def backtrack(depth: int, index: int) -> list[int]:
        indices = [index]
        for level in range(depth - 1, 0, -1):
            indices.append(int(back_pointers[bounds[level] + indices[-1]]))
        return indices[::-1]

    def edges_of(indices: list[int]) -> list[tuple[int, int, int]]:
        return [(level, 0 if level == 0 else indices[level - 1], indices[level]) for level in range(len(indices))]

    checked = rejected = 0

    def result(indices: Sequence[int], total: float, exhausted: bool = False) -> ReachableSequence:
        return ReachableSequence(
            indices=tuple(int(i) for i in indices),
            total_score=float(total) if indices else -np.inf,
            depth=len(indices),
            checked_transitions=checked,
            rejected_transitions=rejected,
            budget_exhausted=exhausted,
        )

    start = 0
    check_round = 0
    while True:
        depth = run_from(start)
        if depth == 0:
            return result((), -np.inf)
        final_values = values[level_slice(depth - 1)]
        best = backtrack(depth, int(final_values.argmax()))
        unknown_best = [e for e in edges_of(best) if (e[1], e[2]) not in verified[e[0]]]
        if transition_check is None or not unknown_best:
            return result(best, final_values[best[-1]])
        remaining = None if max_transition_checks is None else max_transition_checks - checked
        if remaining is not None and remaining < len(unknown_best):
            # Out of budget: the best sequence over the edges known to be passable.
            indices, total = _compute_verified_sequence(
                [scores[level_slice(i)] for i in range(levels)], [allowed[level_slice(i)] for i in range(levels)], verified
            )
            return result(indices, total, exhausted=True)
        # This round's batch: the unknown edges of the sequences to the best few deepest nodes.
        batch = min(2**check_round, TRANSITION_BATCH_MAX)
        unknown: dict[tuple[int, int, int], None] = dict.fromkeys(unknown_best)
        if batch > 1:
            ends = np.argsort(-final_values, kind="stable")[:batch]
            for end in ends[1:][np.isfinite(final_values[ends[1:]])]:
                for edge in edges_of(backtrack(depth, int(end))):
                    if (edge[1], edge[2]) not in verified[edge[0]]:
                        unknown[edge] = None
        edges = list(unknown)  # the best sequence's edges first
        if remaining is not None:
            edges = edges[:remaining]
        edge_levels = np.array([edge[0] for edge in edges], dtype=int)
        # Start and end configurations of the edges: rows of the flat array (the root for level 0).
        starts = np.empty((len(edges), n))
        for row, (level, a, _) in enumerate(edges):
            starts[row] = root if level == 0 else configurations[bounds[level - 1] + a]
        finals = configurations[[bounds[level] + b for level, _, b in edges]]
        passable = np.asarray(transition_check(edge_levels, starts, finals), dtype=bool).reshape(len(edges)).tolist()
        checked += len(edges)
        rejected += passable.count(False)
        for (level, previous_index, index), ok in zip(edges, passable):
            (verified if ok else blocked)[level].add((previous_index, index))
        if not any(not ok for edge, ok in zip(edges, passable) if edge in unknown_best):
            # The best sequence passed: still optimal after excluding the others' failed edges.
            return result(best, final_values[best[-1]])
        start = min(edge[0] for edge, ok in zip(edges, passable) if not ok)
        check_round += 1


def _compute_verified_sequence(
    scores: Sequence[np.ndarray], allowed: Sequence[np.ndarray], verified: Sequence[set[tuple[int, int]]]
) -> tuple[list[int], float]:
    """Deepest, then best, sequence using only the given (checked, passable) edges: a sparse DP.

    Ties go to the lowest predecessor, then the lowest final node index, as in the dense DP.
    """
    previous_values = {0: 0.0}  # the root
    back_pointers: list[dict[int, int]] = []
    final: dict[int, float] = {}
    for level, edges in enumerate(verified):
        level_values: dict[int, float] = {}
        pointers: dict[int, int] = {}
        for previous_index, index in sorted(edges):
            if previous_index not in previous_values or not allowed[level][index]:
                continue
            value = previous_values[previous_index] + float(scores[level][index])
            if index not in level_values or value > level_values[index]:
                level_values[index], pointers[index] = value, previous_index
        if not level_values:
            break
        back_pointers.append(pointers)
        previous_values = final = level_values
    if not back_pointers:
        return [], -np.inf
    best_value = max(final.values())
    index = min(i for i, v in final.items() if v == best_value)
    indices = [index]
    for level in range(len(back_pointers) - 1, 0, -1):
        indices.append(back_pointers[level][indices[-1]])
    return indices[::-1], best_value


# ==============================================================================================
# Helpers shared by the planners
# ==============================================================================================


def build_amsip_evaluator(
    robot: Robot,
    obstacles: Sequence[Primitive],
    firas: FirasPotential,
    link_radius_m: float | None = None,
    joint_limit_barrier: JointLimitBarrier | None = None,
    link_weights: np.ndarray | None = None,
) -> AmsipEvaluator:
    """AMSIP evaluator whose potential spaces surround the given obstacles.

    The potential acts on the links the robot checks (:meth:`ObstaclePotential.for_robot`: links
    1..n−1 and link n short of the tip allowance), per object of the obstacles.
    """
    potential = ObstaclePotential.for_robot(robot, tuple(obstacles), firas, link_radius_m)
    return AmsipEvaluator(robot, potential, joint_limit_barrier, link_weights)


def _ik_targets(robot: Robot, targets: Sequence[HandTarget], counts: Sequence[int]):
    """Per-row IK targets for a batch made of ``counts[k]`` rows aimed at ``targets[k]``."""
    positions = np.repeat(np.array([target.position_m for target in targets], dtype=float), counts, axis=0)
    if robot.task_kind is TaskKind.PLANAR_POSITION:
        return positions[:, :2]
    approaches = np.repeat(np.array([target.approach for target in targets], dtype=float), counts, axis=0)
    return Pa10Target(positions, approaches)


def _primitive_key(primitive: Primitive) -> tuple:
    """Exact value of a primitive: its type and the bytes of every field (arrays as float64)."""
    values = []
    for item in dataclasses.fields(primitive):
        value = np.asarray(getattr(primitive, item.name))
        values.append((value.dtype.str, value.shape, value.tobytes()))
    return (type(primitive), tuple(values))


class _EvaluatorCache:
    """Rebuild the AMSIP evaluator only when the obstacles change (by identity, else by value).

    The nodes and the episode loop receive the seen obstacles as new objects every period (they
    are decoded from a message), so an identity test alone rebuilt the evaluator every period,
    a few hundred µs. Primitives equal in every field, bit for bit, give the same evaluator, so
    the cached one is kept for them; primitives that are not dataclasses are compared by
    identity only.
    """

    def __init__(self, factory: Callable[[tuple[Primitive, ...]], AmsipEvaluator]) -> None:
        self._factory = factory
        self._obstacles: tuple[Primitive, ...] | None = None
        self._keys: tuple | None = None
        self._evaluator: AmsipEvaluator | None = None

    def get(self, obstacles: Sequence[Primitive]) -> AmsipEvaluator:
        obstacles = tuple(obstacles)
        cached = self._obstacles
        if cached is not None and len(obstacles) == len(cached) and all(a is b for a, b in zip(obstacles, cached)):
            return self._evaluator
        keys = None
        if all(dataclasses.is_dataclass(p) for p in obstacles):
            keys = tuple(_primitive_key(p) for p in obstacles)
            if keys == self._keys:
                # Holding the new tuple keeps the identity fast path for the next period.
                self._obstacles = obstacles
                return self._evaluator
        # Holding the tuple keeps its elements alive, so identity comparison stays sound.
        self._obstacles = obstacles
        self._keys = keys
        self._evaluator = self._factory(obstacles)
        return self._evaluator


def _evaluate_feasible(
    evaluator: AmsipEvaluator, configurations: np.ndarray, feasible: np.ndarray, chunk_size: int = 8192
) -> np.ndarray:
    """AMSIP of the feasible rows (−inf elsewhere), in chunks to bound the memory."""
    if configurations.shape[0] <= chunk_size:  # one call, no gather (the GA's batches)
        return evaluator.compute_amsip_where(configurations, feasible)
    amsip = np.full(configurations.shape[0], -np.inf)
    rows = np.flatnonzero(feasible)
    for start in range(0, rows.size, chunk_size):
        chunk = rows[start : start + chunk_size]
        amsip[chunk] = evaluator.compute_amsip(configurations[chunk])
    return amsip


# ==============================================================================================
# On-line planner: imaginary manipulators (000 §VI, 001 §3)
# ==============================================================================================


class RedundancyPlanner(abc.ABC):
    """Base of the planners: a robot, its redundancy parametrisation and the AMSIP settings.

    Attributes:
        robot: The manipulator.
        parametrization: Redundancy parameters → IK configurations (core/ik.py).
        firas: FIRAS potential of the potential spaces (core/potential.py).
        link_radius_m: Link capsule radius for the clearances, m.
        joint_limit_barrier: Optional barrier added to U.
        link_weights: Optional AMSI weights a_i, (n−1,).
        speed_margin: Fraction of the joint speed limits the reachability test allows (≤ 1 keeps
            headroom for the tracking feedback).
        branch_policy: ``"fixed"`` (stay on the initial IK branch) or ``"free"``
            (core/reachability.py).
        check_transitions: Whether each DP edge is checked along the motion the arm makes
            (:class:`~avoidman_ros.core.reachability.HandPathMotion`); False: the speed test alone.
        transition_clearance_m: Clearance every checked link must exceed along a transition, m.
        max_transition_checks: Edge checks allowed per DP (None: unlimited), see
            :func:`compute_reachable_sequence`.
        motion: The transition check.
    """

    robot: Robot
    parametrization: RedundancyParametrization
    firas: FirasPotential
    link_radius_m: float
    joint_limit_barrier: JointLimitBarrier | None
    link_weights: np.ndarray | None
    speed_margin: float
    branch_policy: str
    check_transitions: bool
    transition_clearance_m: float
    max_transition_checks: int | None
    motion: HandPathMotion

    def __init__(
        self,
        robot: Robot,
        parametrization: RedundancyParametrization | None,
        firas: FirasPotential,
        link_radius_m: float | None,
        joint_limit_barrier: JointLimitBarrier | None,
        link_weights: np.ndarray | None,
        speed_margin: float,
        branch_policy: str = "fixed",
        check_transitions: bool = True,
        transition_clearance_m: float = 0.0,
        max_transition_checks: int | None = None,
    ) -> None:
        self.robot = robot
        self.parametrization = make_redundancy_parametrization(robot) if parametrization is None else parametrization
        if self.parametrization.nq != robot.nq:
            raise ValueError(f"parametrization has {self.parametrization.nq} joints, robot {robot.name} has {robot.nq}")
        self.firas = firas
        self.link_radius_m = robot.link_radius_m if link_radius_m is None else float(link_radius_m)
        self.joint_limit_barrier = joint_limit_barrier
        self.link_weights = link_weights
        if not speed_margin > 0.0:
            raise ValueError(f"speed_margin must be > 0, got {speed_margin}")
        self.speed_margin = float(speed_margin)
        if branch_policy not in BRANCH_POLICIES:
            raise ValueError(f"branch_policy must be one of {', '.join(BRANCH_POLICIES)}, got {branch_policy!r}")
        self.branch_policy = branch_policy
        self.check_transitions = bool(check_transitions)
        if not np.isfinite(transition_clearance_m):
            raise ValueError(f"transition_clearance_m must be finite, got {transition_clearance_m}")
        self.transition_clearance_m = float(transition_clearance_m)
        if max_transition_checks is not None and max_transition_checks < 1:
            raise ValueError(f"max_transition_checks must be >= 1 or None, got {max_transition_checks}")
        self.max_transition_checks = None if max_transition_checks is None else int(max_transition_checks)
        self.motion = HandPathMotion(
            robot,
            self.parametrization,
            MotionSettings(
                clearance_m=self.transition_clearance_m,
                speed_limits_rad_s=self.speed_margin * robot.velocity_limits_rad_s,
                branch_policy=branch_policy,
            ),
        )
        self._evaluators = _EvaluatorCache(self._build_evaluator)

    def _build_evaluator(self, obstacles: tuple[Primitive, ...]) -> AmsipEvaluator:
        return build_amsip_evaluator(
            self.robot, obstacles, self.firas, self.link_radius_m, self.joint_limit_barrier, self.link_weights
        )

    def compute_evaluator(self, obstacles: Sequence[Primitive]) -> AmsipEvaluator:
        """AMSIP evaluator for the obstacles (cached while the same primitives are passed)."""
        return self._evaluators.get(obstacles)

    def make_transition_check(
        self,
        evaluators: AmsipEvaluator | Callable[[int], AmsipEvaluator],
        interior_path: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
        intervals_s: np.ndarray,
    ) -> TransitionCheck | None:
        """The DP edge test of :func:`compute_reachable_sequence`, or None when disabled.

        Args:
            evaluators: The evaluator of the obstacles (all levels), or ``level -> evaluator``.
            interior_path: ``levels (E,) -> (positions, approaches)``, each ``(E, c, 3)``: the
                hand path strictly between the times of each edge's two ends
                (core/reachability.py).
            intervals_s: ``(L,)`` time of an edge into each level, s.

        Returns:
            ``(levels, starts, ends) -> passable``: :meth:`HandPathMotion.check`; None if
            :attr:`check_transitions` is False.
        """
        if not self.check_transitions:
            return None

        def check(levels: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
            intervals = np.asarray(intervals_s, dtype=float)[levels]
            if not callable(evaluators):  # one obstacle set: all edges in one call
                return self.motion.check(evaluators, starts, ends, *interior_path(levels), intervals)
            passable = np.zeros(levels.size, dtype=bool)
            for level in np.unique(levels).tolist():  # one evaluator (obstacle set) per level
                rows = np.flatnonzero(levels == level)
                passable[rows] = self.motion.check(
                    evaluators(level), starts[rows], ends[rows], *interior_path(levels[rows]), intervals[rows]
                )
            return passable

        return check

    def compute_max_joint_steps(self, interval_s: float | np.ndarray) -> np.ndarray:
        """Largest joint moves over interval(s), :math:`\\text{margin}\\cdot v_{max,j}\\,\\Delta t`, rad."""
        interval = np.asarray(interval_s, dtype=float)
        return self.speed_margin * interval[..., None] * self.robot.velocity_limits_rad_s

    def compute_candidates(
        self,
        targets: Sequence[HandTarget],
        parameters: np.ndarray,
        branches: np.ndarray,
        counts: Sequence[int],
        q_reference: np.ndarray,
        evaluator: AmsipEvaluator,
    ) -> tuple[IKSolution, np.ndarray]:
        """IK and AMSIP of a batch made of ``counts[k]`` rows aimed at ``targets[k]``.

        Args:
            targets: Hand targets.
            parameters: ``(B, d)`` parameters, B = sum(counts).
            branches: ``(B,)`` branches.
            counts: Rows per target.
            q_reference: ``(n,)`` IK reference (wrapping anchor), rad.
            evaluator: The AMSIP evaluator.

        Returns:
            Tuple ``(ik_solution, amsip (B,))`` with −inf where the IK is infeasible.
        """
        ik_targets = _ik_targets(self.robot, targets, counts)
        solution = self.parametrization.compute_configurations(ik_targets, parameters, branches, q_reference)
        return solution, _evaluate_feasible(evaluator, solution.configurations, solution.feasible)


class ImaginaryManipulatorPlanner(RedundancyPlanner):
    """1-step GA per future time + reachability DP (000 §II, §VI; 001 §3; ALGORITHMS §4).

    Every control period, for each future index i = 1..p with a visible target, the population i
    advances ``generations_per_period`` generations with fitness = AMSIP (000 eq.22) of the
    closed-form IK configuration of each individual, IK anchored at the current configuration.
    Obstacles are only those the camera has seen. IK-infeasible individuals score 0 (the black
    region of 002 Fig. 17) and are never peaks. The actual arm's own parameters are injected
    (into population 1, or into every population with ``inject_current_into_all``), so the GA
    always evaluates where the arm is and breeds around it. With them come
    ``local_sample_count`` Gaussian neighbours of the arm's parameters (standard deviation
    ``local_sample_scale``): reachable stepping stones, so the sequence can climb towards a
    peak even when every peak is farther than the joints can move in :math:`\\hat t`.

    Then the DP of :func:`compute_reachable_sequence` picks, from the root (the current q at t),
    the collision-free sequence reachable within :math:`\\hat t` with the best total AMSIP among
    those reaching the deepest i; an invisible target ends the sequence, and a sequence through a
    peak that leads only into collisions later is not chosen (000 §II, Fig. 2). Reachable means the
    arm can make each transition by the motion it really makes (core/reachability.py): every joint
    within the gap the redundancy controller closes in :math:`\\hat t`
    (:func:`~avoidman_ros.core.reachability.compute_reachable_step_rad` of K_v, the speed limits
    and the niche radius; the speed limits alone, :math:`v_{max}\\hat t`, without K_v), and, with
    ``check_transitions``, the motion with the hand on the camera's path samples and the
    redundancy parameters moving linearly is IK-feasible, within the joint speeds between samples
    and collision-free against the seen obstacles
    (:class:`~avoidman_ros.core.reachability.HandPathMotion`). The edge checks are lazy (only the
    edges of the best sequences are checked).

    IK branches (``branch_policy``): ``"fixed"`` (default) keeps every individual and every edge
    on the arm's initial branch (the GA breeds that branch only, so no individual is one the DP
    could never use); ``"free"`` breeds all branches and lets an edge cross the boundary between
    two only where the motion passes it continuously (the two branch solutions meet) and
    collision-free.

    DP nodes (``sequence_nodes``): ``"peaks"`` uses the niche winners only (the literal reading of
    000 Fig. 2) plus the evaluated current-arm individuals; ``"population"`` (default) uses every
    feasible individual evaluated this period (the peaks are among them). With
    :math:`v_{max}\\hat t` small compared with the distance between peaks (PA10, t̂ = 0.6 s), the
    peaks alone are often all out of reach, and the sequence would only ever hold the current
    parameters; the individuals bred around the arm are reachable stepping stones uphill.

    Attributes:
        preview_count: p.
        preview_time_s: :math:`\\hat t` in s.
        generations_per_period: GA generations per call of :meth:`compute_plan`.
        settings: GA settings shared by the p populations.
        populations: The p GAs (index i−1 for :math:`t_i^*`).
        sequence_nodes: ``"population"`` or ``"peaks"``, see above.
        inject_current_into_all: Inject the current parameters into every population, not only 1.
        local_sample_count: Neighbours of the current parameters injected with them.
        local_sample_scale: Standard deviation of those neighbours, parameter units.
        redundancy_gain_per_s: K_v of the controller the plan is for, 1/s (None: speed limits only).
        reach_tolerance_rad: Remaining gap at which a transition counts as made, rad.
        transition_step_s: Spacing of the chord samples used where no path samples are given, s.
        rng: The planner's random generator (shared by the populations).
        last_sequence: The :class:`ReachableSequence` of the last :meth:`compute_plan` (with its
            transition-check counts), None before the first.
    """

    preview_count: int
    preview_time_s: float
    generations_per_period: int
    settings: GeneticAlgorithmSettings
    populations: list[OneStepGeneticAlgorithm]
    sequence_nodes: str
    inject_current_into_all: bool
    local_sample_count: int
    local_sample_scale: float
    redundancy_gain_per_s: float | None
    reach_tolerance_rad: float
    transition_step_s: float
    rng: np.random.Generator
    last_sequence: ReachableSequence | None

    def __init__(
        self,
        robot: Robot,
        parametrization: RedundancyParametrization | None = None,
        firas: FirasPotential | None = None,
        link_radius_m: float | None = None,
        joint_limit_barrier: JointLimitBarrier | None = None,
        settings: GeneticAlgorithmSettings | None = None,
        preview_count: int = 3,
        preview_time_s: float = 1.0,
        seed: int = 0,
        generations_per_period: int = 1,
        link_weights: np.ndarray | None = None,
        speed_margin: float = 1.0,
        periodic_parameters: bool = True,
        sequence_nodes: str = "population",
        inject_current_into_all: bool = True,
        local_sample_count: int = 4,
        local_sample_scale: float | None = None,
        check_transitions: bool = True,
        transition_clearance_m: float = 0.0,
        max_transition_checks: int | None = 64,
        branch_policy: str = "fixed",
        redundancy_gain_per_s: float | None = None,
        reach_tolerance_rad: float | None = None,
        transition_step_s: float = 0.5,
    ) -> None:
        """Build the planner.

        Args:
            robot: The manipulator.
            parametrization: IK parametrisation; default :func:`make_redundancy_parametrization`.
            firas: FIRAS potential; default ``FirasPotential(1e-4, 0.05)``.
            link_radius_m: Capsule radius, default the robot's.
            joint_limit_barrier: Optional barrier added to U.
            settings: GA settings; default :class:`GeneticAlgorithmSettings()`.
            preview_count: p ≥ 1.
            preview_time_s: :math:`\\hat t` > 0, s.
            seed: Seed of the planner's random generator (all p populations share it).
            generations_per_period: Generations per :meth:`compute_plan` call (1 = the seeds').
            link_weights: Optional AMSI weights.
            speed_margin: Fraction of the speed limits used by the reachability test.
            periodic_parameters: The parameters are angles that wrap (true of both
                parametrisations in core/ik.py).
            sequence_nodes: ``"population"`` or ``"peaks"``, see the class docstring.
            inject_current_into_all: See the class attributes.
            local_sample_count: Neighbours of the current parameters injected with them (≥ 0).
            local_sample_scale: Their standard deviation in parameter units; default half the
                smallest joint move allowed in :math:`\\hat t` (min v_max · t̂ · margin / 2).
            check_transitions: Check each DP edge along the motion the arm makes (False: the
                speed test alone).
            transition_clearance_m: Clearance an edge's samples must exceed, m.
            max_transition_checks: Edge checks per period (None: unlimited); bounds the cost
                when many edges fail (the arm boxed in).
            branch_policy: ``"fixed"`` or ``"free"``, see the class docstring.
            redundancy_gain_per_s: K_v of the controller (None: the joint test allows the speed
                limits' :math:`v_{max}\\hat t`).
            reach_tolerance_rad: Remaining gap at which a transition counts as made, rad;
                default the GA's niche radius (closer configurations share a peak).
            transition_step_s: Spacing of the chord samples between targets where
                :meth:`compute_plan` gets no path samples, s.
        """
        super().__init__(
            robot,
            parametrization,
            FirasPotential(1e-4, 0.05) if firas is None else firas,
            link_radius_m,
            joint_limit_barrier,
            link_weights,
            speed_margin,
            branch_policy,
            check_transitions,
            transition_clearance_m,
            max_transition_checks,
        )
        if preview_count < 1:
            raise ValueError(f"preview_count must be >= 1, got {preview_count}")
        if not preview_time_s > 0.0:
            raise ValueError(f"preview_time_s must be > 0, got {preview_time_s}")
        if generations_per_period < 1:
            raise ValueError(f"generations_per_period must be >= 1, got {generations_per_period}")
        if sequence_nodes not in ("population", "peaks"):
            raise ValueError(f"sequence_nodes must be 'population' or 'peaks', got {sequence_nodes!r}")
        self.preview_count = int(preview_count)
        self.preview_time_s = float(preview_time_s)
        self.generations_per_period = int(generations_per_period)
        self.settings = GeneticAlgorithmSettings() if settings is None else settings
        self.sequence_nodes = sequence_nodes
        self.inject_current_into_all = bool(inject_current_into_all)
        if local_sample_count < 0 or local_sample_count + 1 > self.settings.population_size - self.settings.elite_count:
            raise ValueError(
                f"local_sample_count must be in 0..population_size - elite_count - 1, got {local_sample_count}"
            )
        self.local_sample_count = int(local_sample_count)
        if local_sample_scale is None:
            local_sample_scale = 0.5 * float(np.min(self.compute_max_joint_steps(self.preview_time_s)))
        if not local_sample_scale >= 0.0:
            raise ValueError(f"local_sample_scale must be >= 0, got {local_sample_scale}")
        self.local_sample_scale = float(local_sample_scale)
        if redundancy_gain_per_s is not None and not redundancy_gain_per_s >= 0.0:
            raise ValueError(f"redundancy_gain_per_s must be >= 0 or None, got {redundancy_gain_per_s}")
        self.redundancy_gain_per_s = None if redundancy_gain_per_s is None else float(redundancy_gain_per_s)
        reach_tolerance_rad = self.settings.niche_radius if reach_tolerance_rad is None else reach_tolerance_rad
        if not reach_tolerance_rad > 0.0:
            raise ValueError(f"reach_tolerance_rad must be > 0, got {reach_tolerance_rad}")
        self.reach_tolerance_rad = float(reach_tolerance_rad)
        if not transition_step_s > 0.0:
            raise ValueError(f"transition_step_s must be > 0, got {transition_step_s}")
        self.transition_step_s = float(transition_step_s)
        self.rng = np.random.default_rng(seed)
        self.last_sequence = None
        # With the fixed policy the GA breeds one branch (its label 0), the arm's initial one,
        # known at the first plan; ``_branch_of_label`` maps GA labels to IK branches.
        fixed = self.branch_policy == "fixed"
        self._branch_of_label: np.ndarray = np.arange(self.parametrization.branch_count)
        self._branch_known: bool = not fixed
        self.populations = [
            OneStepGeneticAlgorithm.from_settings(
                self.parametrization.parameter_lower,
                self.parametrization.parameter_upper,
                1 if fixed else self.parametrization.branch_count,
                self.settings,
                periodic_parameters,
                self.rng,
            )
            for _ in range(self.preview_count)
        ]

    def compute_future_times(self, time_s: float) -> np.ndarray:
        """:math:`t_i^* = t + i\\hat t`, i = 1..p, (p,) s."""
        return time_s + self.preview_time_s * np.arange(1, self.preview_count + 1)

    def compute_plan(
        self,
        time_s: float,
        q_current: np.ndarray,
        future_targets: Sequence[HandTarget | None],
        seen_obstacles: Sequence[Primitive],
        path_targets: Sequence[HandTarget | None] | None = None,
    ) -> PlannerOutput:
        """One control period of the planner.

        Args:
            time_s: Current time t, s.
            q_current: ``(n,)`` measured joint angles, rad.
            future_targets: p targets :math:`r_d(t_i^*)`, None where outside the camera window.
            seen_obstacles: Every primitive seen so far (what the camera has not seen is unused).
            path_targets: The camera's hand-path samples at :math:`t + j\\hat t/M`, j = 1..pM
                (:class:`~avoidman_ros.core.camera.Measurement`), along which the transitions are
                checked; None: chords between the targets, sampled every ``transition_step_s``.

        Returns:
            The :class:`PlannerOutput`.
        """
        n = self.robot.nq
        q_current = np.asarray(q_current, dtype=float).reshape(n)
        if len(future_targets) != self.preview_count:
            raise ValueError(f"expected {self.preview_count} future targets, got {len(future_targets)}")
        evaluator = self.compute_evaluator(seen_obstacles)
        visible = [i for i, target in enumerate(future_targets) if target is not None]
        targets = [future_targets[i] for i in visible]
        peaks: list[list[Peak]] = [[] for _ in range(self.preview_count)]

        # The arm's own parameters (first row) and neighbours, evaluated in the first generation.
        injected: dict[int, np.ndarray] = {}
        current_parameters, current_branch = self.parametrization.compute_parameters(q_current[None])
        fixed = self.branch_policy == "fixed"
        if not self._branch_known:  # the fixed policy's branch: the arm's at the first plan
            self._branch_of_label = current_branch.astype(np.int64).copy()
            self._branch_known = True
        if visible:
            receivers = visible if self.inject_current_into_all else [i for i in visible if i == 0]
            count, d = self.local_sample_count, current_parameters.shape[1]
            # One normal() call for all receivers draws the same numbers as one per receiver, in
            # receiver order (nothing else draws in between).
            noise = self.rng.normal(0.0, self.local_sample_scale, (len(receivers), count, d))
            injections = np.empty((len(receivers), count + 1, d))
            injections[:, 0] = current_parameters
            np.add(current_parameters, noise, out=injections[:, 1:])  # no temporary
            # GA labels: the fixed policy's one label is 0 (the arm's parameters on that branch).
            injected_branches = (np.zeros_like(current_branch) if fixed else current_branch).repeat(count + 1)
            for k, i in enumerate(receivers):
                injected[i] = self.populations[i].inject(injections[k], injected_branches)

        size = self.settings.population_size
        counts = [size] * len(visible)
        # Reachability over the consecutive visible prefix (an invisible target ends the sequence).
        depth_visible = 0
        while depth_visible < self.preview_count and future_targets[depth_visible] is not None:
            depth_visible += 1
        if visible and self.sequence_nodes == "population" and self.generations_per_period == 1:
            # The seeds' 1-step GA with every feasible individual a node: the levels 0..depth−1
            # are the first depth populations of the one batch, so their nodes are a prefix of
            # the batch's feasible rows, gathered once into the flat arrays the DP works on.
            solution, amsip, fitness, branches = self._evaluate_populations(visible, targets, counts, q_current, evaluator)
            feasible = solution.feasible
            for k, i in enumerate(visible):
                rows = slice(k * size, (k + 1) * size)
                peaks[i] = self.populations[i].advance(fitness[rows], feasible[rows], solution.configurations[rows], amsip[rows])
            keep = np.flatnonzero(feasible[: depth_visible * size])
            level_bounds = keep.searchsorted(np.arange(depth_visible + 1) * size)
            node_configurations = solution.configurations[keep]
            node_scores = amsip[keep]
            node_labels = branches[keep]
        else:
            node_configurations, node_scores, node_labels, level_bounds = self._gather_nodes(
                visible, targets, counts, q_current, evaluator, injected, peaks, depth_visible
            )
        if fixed and int(self._branch_of_label[0]) != 0:
            peaks = [[dataclasses.replace(peak, branch=int(self._branch_of_label[0])) for peak in level] for level in peaks]
        # The IK branch of each node is the one its individual was solved on (no re-derivation).
        use_labels = fixed
        steps = np.empty((depth_visible, n))
        steps[:] = self.compute_reachable_steps()
        bounds = level_bounds.tolist()
        interior_positions, interior_approaches = self._interior_path(q_current, future_targets, path_targets, depth_visible)
        sequence = _search_reachable_sequence(
            np.ascontiguousarray(q_current),
            node_configurations,
            level_bounds,
            [bounds[i + 1] - bounds[i] for i in range(depth_visible)],
            node_scores,
            np.isfinite(node_scores) & (node_scores >= SEQUENCE_MINIMUM_SCORE),
            steps,
            np.ascontiguousarray(node_labels, dtype=np.int64) if use_labels else np.zeros(node_scores.shape[0], dtype=np.int64),
            use_labels,
            int(current_branch[0]) if use_labels else 0,
            SEQUENCE_HASH_JOINTS,
            self.make_transition_check(
                evaluator,
                lambda levels: (interior_positions[levels], interior_approaches[levels]),
                np.full(depth_visible, self.preview_time_s),
            ),
            self.max_transition_checks,
        )
        self.last_sequence = sequence

        # Rows past the chosen sequence hold its last row, or the current configuration.
        depth = sequence.depth
        output_configurations = np.empty((self.preview_count, n))
        output_amsip = np.full(self.preview_count, -np.inf)
        valid = np.zeros(self.preview_count, dtype=bool)
        if depth:
            nodes = [bounds[i] + index for i, index in enumerate(sequence.indices)]
            output_configurations[:depth] = node_configurations[nodes]
            output_amsip[:depth] = node_scores[nodes]
            valid[:depth] = True
            output_configurations[depth:] = node_configurations[nodes[-1]]
        else:
            output_configurations[:] = q_current
        return PlannerOutput(
            time_s=float(time_s),
            future_times_s=self.compute_future_times(time_s),
            configurations=output_configurations,
            amsip=output_amsip,
            valid=valid,
            peaks=peaks,
        )

    def compute_reachable_steps(self) -> np.ndarray:
        """Largest joint moves the DP allows into each level, ``(n,)`` rad (module reachability)."""
        limits = self.speed_margin * self.robot.velocity_limits_rad_s
        if self.redundancy_gain_per_s is None:
            return limits * self.preview_time_s
        return compute_reachable_step_rad(self.redundancy_gain_per_s, limits, self.preview_time_s, self.reach_tolerance_rad)

    def _interior_path(
        self,
        q_current: np.ndarray,
        future_targets: Sequence[HandTarget | None],
        path_targets: Sequence[HandTarget | None] | None,
        depth: int,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per level i < depth, the hand path strictly between :math:`t_i^*` and :math:`t_{i+1}^*` (t_0^* = t).

        Returns:
            Positions and approaches, ``(depth, c, 3)`` each (:func:`~avoidman_ros.core.reachability.sample_path`):
            the camera's path samples, those outside the window on the chord between their known
            neighbours; without path samples, chords every ``transition_step_s``.
        """
        position, rotation = self.robot.compute_hand_pose(q_current)
        start = HandTarget(position, rotation[:, 2].copy())  # the hand now: the root's target
        if path_targets is None:
            interior = compute_path_samples_per_preview(self.preview_time_s, self.transition_step_s) - 1
            knots: list[HandTarget | None] = [start]
            for target in future_targets[:depth]:  # the visible prefix: no None
                knots += [None] * interior + [target]
        else:
            samples = len(path_targets) // self.preview_count
            interior = samples - 1
            knots = [start, *path_targets[: depth * samples]]
        return sample_path(knots, interior)

    def _evaluate_populations(
        self,
        visible: list[int],
        targets: list[HandTarget],
        counts: list[int],
        q_current: np.ndarray,
        evaluator: AmsipEvaluator,
    ) -> tuple[IKSolution, np.ndarray, np.ndarray, np.ndarray]:
        """One batched IK + AMSIP call for the current individuals of all visible populations.

        Returns:
            Tuple ``(ik_solution, amsip, fitness, branches)`` of the batch (population k of
            ``visible`` in rows k·P..(k+1)·P−1): fitness = AMSIP where IK-feasible, else 0.
        """
        parameters = np.concatenate([self.populations[i].parameters for i in visible], axis=0)
        branches = self._branch_of_label[np.concatenate([self.populations[i].branches for i in visible])]
        # One batched IK + AMSIP call for all visible populations (performance, DESIGN.md).
        solution, amsip = self.compute_candidates(targets, parameters, branches, counts, q_current, evaluator)
        return solution, amsip, np.where(solution.feasible, amsip, 0.0), branches

    def _gather_nodes(
        self,
        visible: list[int],
        targets: list[HandTarget],
        counts: list[int],
        q_current: np.ndarray,
        evaluator: AmsipEvaluator,
        injected: dict[int, np.ndarray],
        peaks: list[list[Peak]],
        depth_visible: int,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The generations of a period and the DP nodes of the visible prefix, the general way.

        For several generations per period or ``sequence_nodes == "peaks"``; sets ``peaks``.

        Returns:
            Tuple ``(configurations (K, n), scores (K,), branches (K,), level bounds
            (depth_visible + 1,) int64)``: the nodes of level i are rows ``bounds[i]:bounds[i+1]``.
        """
        n = self.robot.nq
        size = self.settings.population_size
        node_configurations: dict[int, list[np.ndarray]] = {i: [] for i in visible}
        node_scores: dict[int, list[np.ndarray]] = {i: [] for i in visible}
        node_branches: dict[int, list[np.ndarray]] = {i: [] for i in visible}  # IK branch of each node
        for generation in range(self.generations_per_period if visible else 0):
            solution, amsip, fitness, branches = self._evaluate_populations(visible, targets, counts, q_current, evaluator)
            if self.sequence_nodes == "population":
                # Every feasible individual is a node: one gather for all populations, then the
                # rows of population k are a slice of it (keep is sorted).
                keep_all = np.flatnonzero(solution.feasible)
                bounds = np.searchsorted(keep_all, np.arange(len(visible) + 1) * size).tolist()
                kept = (solution.configurations[keep_all], amsip[keep_all], branches[keep_all])
            for k, i in enumerate(visible):
                rows = slice(k * size, (k + 1) * size)
                feasible = solution.feasible[rows]
                configurations = solution.configurations[rows]
                peaks[i] = self.populations[i].advance(fitness[rows], feasible, configurations, amsip[rows])
                if self.sequence_nodes == "population":
                    nodes = slice(bounds[k], bounds[k + 1])
                    node_configurations[i].append(kept[0][nodes])
                    node_scores[i].append(kept[1][nodes])
                    node_branches[i].append(kept[2][nodes])
                    continue
                keep = injected[i][feasible[injected[i]]] if generation == 0 and i in injected else np.zeros(0, dtype=int)
                node_configurations[i].append(configurations[keep])
                node_scores[i].append(amsip[rows][keep])
                node_branches[i].append(branches[rows][keep])

        level_configurations, level_scores, level_branches = [], [], []
        for i in range(depth_visible):
            configurations = node_configurations[i]
            scores = node_scores[i]
            node_branch = node_branches[i]
            if self.sequence_nodes == "peaks":
                configurations = configurations + [np.array([peak.configuration for peak in peaks[i]]).reshape(-1, n)]
                scores = scores + [np.array([peak.amsip for peak in peaks[i]], dtype=float)]
                node_branch = node_branch + [self._branch_of_label[np.array([peak.branch for peak in peaks[i]], dtype=int)]]
            level_configurations.append(np.concatenate(configurations).reshape(-1, n))
            level_scores.append(np.concatenate(scores).astype(float, copy=False))
            level_branches.append(np.concatenate(node_branch).astype(np.int64, copy=False))
        sizes = [c.shape[0] for c in level_configurations]
        level_bounds = np.array([0, *itertools.accumulate(sizes)], dtype=np.int64)
        if not depth_visible:
            return np.zeros((0, n)), np.zeros(0), np.zeros(0, dtype=np.int64), level_bounds
        return (
            np.concatenate(level_configurations, axis=0),
            np.concatenate(level_scores),
            np.concatenate(level_branches),
            level_bounds,
        )


# ==============================================================================================
# Off-line planner: p = ∞ (000 §VI–VII-B)
# ==============================================================================================


ObstacleSchedule = Sequence[Primitive] | Sequence[Sequence[Primitive]] | Callable[[float], Sequence[Primitive]]


class PathPlanner(RedundancyPlanner):
    """Offline global baseline (p = ∞, 000 §VI–VII-B): whole trajectory and world known.

    At every sample time the candidates are a dense set over the redundancy parameters and all
    branches (a grid for d ≤ 2, e.g. 90 × 90 × 2 for the planar 4-link, 360 × 8 for the PA10;
    seeded uniform samples for d > 2), mapped through the closed-form IK (anchored at the initial
    configuration) and scored by AMSIP. IK-infeasible and colliding (S < 0) candidates are
    dropped; only if more than ``max_candidates`` remain, the best candidate per parameter cell of
    ``suppression_cell_rad`` in joint space (spatial non-max suppression) is kept, then the best
    by AMSIP. Cells in joint space, not parameter space, because reachability is judged on every
    joint and the IK-derived joints can move much more than the parameters. Such
    thinning costs reachability: the grid spacing must stay well below the joint step
    :math:`v_{max}\\Delta t` (in every joint, including those the IK derives). Dynamic
    programming then finds, from the initial configuration, the sequence that reaches the latest
    sample with every joint within its speed limit over each interval and the highest total AMSIP.

    With ``check_transitions`` the DP also rejects an edge whose motion with the hand on the
    trajectory (``transition_samples`` interior samples of each interval, the redundancy
    parameters moving linearly; core/reachability.py) is IK-infeasible, faster than the joint
    speed limits between samples or in contact with the obstacles of both sample times, as the
    on-line planner does; the checks are lazy (only the edges of the chosen path and its
    runners-up). Branches follow ``branch_policy`` as in the on-line planner: ``"fixed"`` keeps
    the candidates on the initial configuration's branch (the others could never be used),
    ``"free"`` lets an interval cross the boundary between two branches only where the motion
    passes it continuously. The joint test allows the speed limits over each interval: the
    path-planning controller feeds the planned velocity forward, so it is not limited by K_v.

    Limitation: candidates are anchored at ``q_initial`` (IK wrapping, core/ik.py), so a joint
    cannot plan to move more than about π away from its initial value.

    Attributes:
        sample_interval_s: Default spacing of :meth:`compute_sample_times`, s.
        grid_counts: Grid points per parameter (d ≤ 2).
        random_sample_count: Number of uniform samples for d > 2.
        suppression_cell_rad: Joint-space cell size of the non-max suppression, rad (0: off).
        max_candidates: Cap on the candidates per sample time.
        seed: Seed of the random samples (d > 2).
        transition_samples: Interior samples of each interval's motion check.
        last_sequence: The DP result of the last :meth:`compute_path` (check counts), or None.
    """

    sample_interval_s: float
    grid_counts: tuple[int, ...]
    random_sample_count: int
    suppression_cell_rad: float
    max_candidates: int
    seed: int
    transition_samples: int
    last_sequence: ReachableSequence | None

    def __init__(
        self,
        robot: Robot,
        parametrization: RedundancyParametrization | None = None,
        firas: FirasPotential | None = None,
        link_radius_m: float | None = None,
        joint_limit_barrier: JointLimitBarrier | None = None,
        sample_interval_s: float = 0.5,
        grid_counts: Sequence[int] | int | None = None,
        random_sample_count: int = 20000,
        suppression_cell_rad: float | None = None,
        max_candidates: int = 20000,
        link_weights: np.ndarray | None = None,
        speed_margin: float = 1.0,
        seed: int = 0,
        transition_samples: int = 4,
        transition_clearance_m: float = 0.0,
        max_transition_checks: int | None = None,
        branch_policy: str = "fixed",
        check_transitions: bool = True,
    ) -> None:
        """Build the offline planner.

        Args:
            robot: The manipulator.
            parametrization: IK parametrisation; default :func:`make_redundancy_parametrization`.
            firas: FIRAS potential; default ``FirasPotential(1e-4, 0.05)``.
            link_radius_m: Capsule radius, default the robot's.
            joint_limit_barrier: Optional barrier added to U.
            sample_interval_s: Spacing of :meth:`compute_sample_times`, s.
            grid_counts: Grid points per parameter; default 90 per parameter for d = 2 and 360
                for d = 1.
            random_sample_count: Candidates per sample time when d > 2.
            suppression_cell_rad: NMS cell size in joint space, rad; default a third of the
                smallest joint step over one sample interval (so merged candidates are close).
            max_candidates: Cap on the candidates per sample time (memory and DP time); the
                default keeps every candidate of the default grids.
            link_weights: Optional AMSI weights.
            speed_margin: Fraction of the speed limits used by the reachability test.
            seed: Seed of the random candidates (d > 2).
            transition_samples: Interior samples of each interval's motion (≥ 0).
            transition_clearance_m: Clearance those samples must exceed, m.
            max_transition_checks: Budget of edge checks (None: unlimited).
            branch_policy: ``"fixed"`` or ``"free"``, see the class docstring.
            check_transitions: Check each interval's motion (False: the speed test alone).
        """
        super().__init__(
            robot,
            parametrization,
            FirasPotential(1e-4, 0.05) if firas is None else firas,
            link_radius_m,
            joint_limit_barrier,
            link_weights,
            speed_margin,
            branch_policy,
            check_transitions,
            transition_clearance_m,
            max_transition_checks,
        )
        if int(transition_samples) != transition_samples or transition_samples < 0:
            raise ValueError(f"transition_samples must be an integer >= 0, got {transition_samples}")
        self.transition_samples = int(transition_samples)
        if not sample_interval_s > 0.0:
            raise ValueError(f"sample_interval_s must be > 0, got {sample_interval_s}")
        if max_candidates < 1:
            raise ValueError(f"max_candidates must be >= 1, got {max_candidates}")
        d = self.parametrization.parameter_dimension
        self.sample_interval_s = float(sample_interval_s)
        if grid_counts is None:
            grid_counts = 360 if d == 1 else 90
        counts = np.broadcast_to(np.asarray(grid_counts, dtype=int), (d,))
        if np.any(counts < 1):
            raise ValueError(f"grid_counts must be >= 1, got {counts.tolist()}")
        self.grid_counts = tuple(int(c) for c in counts)
        self.random_sample_count = int(random_sample_count)
        if suppression_cell_rad is None:
            suppression_cell_rad = float(np.min(self.compute_max_joint_steps(self.sample_interval_s))) / 3.0
        if not suppression_cell_rad >= 0.0:
            raise ValueError(f"suppression_cell_rad must be >= 0, got {suppression_cell_rad}")
        self.suppression_cell_rad = float(suppression_cell_rad)
        self.max_candidates = int(max_candidates)
        self.seed = int(seed)
        self.last_sequence = None
        self._candidate_parameters, self._candidate_branches = self._build_candidate_parameters()

    def _build_candidate_parameters(self) -> tuple[np.ndarray, np.ndarray]:
        """Parameter × branch candidates, the same at every sample time."""
        lower, upper = self.parametrization.parameter_lower, self.parametrization.parameter_upper
        d = lower.size
        if d <= 2:
            # Angles wrap: the upper bound is the lower one, so leave it out. The half-step offset
            # keeps the grid off q_j = 0 and ±π, where links align and the avoidance matrices
            # lose rank: AMSI is discontinuous there (an ellipse area becomes a segment length,
            # core/avoidance.py), a measure-zero set whose spurious values must not win.
            axes = [
                lower[k] + (np.arange(self.grid_counts[k]) + 0.5) * (upper[k] - lower[k]) / self.grid_counts[k]
                for k in range(d)
            ]
            grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, d)
        else:
            grid = np.random.default_rng(self.seed).uniform(lower, upper, size=(self.random_sample_count, d))
        branch_count = self.parametrization.branch_count
        parameters = np.tile(grid, (branch_count, 1))
        branches = np.repeat(np.arange(branch_count), grid.shape[0])
        return parameters, branches

    def compute_sample_times(self, start_s: float, end_s: float) -> np.ndarray:
        """Sample times from ``start_s`` to ``end_s`` every :attr:`sample_interval_s` (end included), s."""
        count = int(np.floor((end_s - start_s) / self.sample_interval_s + 1e-9))
        times = start_s + self.sample_interval_s * np.arange(count + 1)
        if end_s - times[-1] > 1e-9:
            times = np.append(times, end_s)
        return times

    def _suppress(self, configurations: np.ndarray, amsip: np.ndarray) -> np.ndarray:
        """Indices kept: all if few enough, else best per joint-space cell, then the best by AMSIP."""
        if amsip.size <= self.max_candidates:
            return np.arange(amsip.size)
        order = np.argsort(-amsip, kind="stable")
        if self.suppression_cell_rad > 0.0:
            cells = np.floor(configurations[order] / self.suppression_cell_rad).astype(np.int64)
            _, first = np.unique(cells, axis=0, return_index=True)
            order = order[np.sort(first)]  # still sorted by AMSIP descending
        return order[: self.max_candidates]

    def _obstacles_at(self, obstacles: ObstacleSchedule, times: np.ndarray) -> list[tuple[Primitive, ...]]:
        if callable(obstacles):
            return [tuple(obstacles(float(t))) for t in times]
        obstacles = list(obstacles)
        if len(obstacles) == len(times) and len(obstacles) > 0 and all(
            not isinstance(item, Primitive) for item in obstacles
        ):
            return [tuple(item) for item in obstacles]
        static = tuple(obstacles)
        return [static] * len(times)

    def compute_path(
        self,
        trajectory_times: np.ndarray,
        targets: Sequence[HandTarget],
        obstacles: ObstacleSchedule,
        q_initial: np.ndarray,
        target_at: Callable[[float], HandTarget] | None = None,
    ) -> PlannedPath:
        """Plan the whole path offline.

        Args:
            trajectory_times: ``(T,)`` increasing sample times in s (e.g. from
                :meth:`compute_sample_times`); ``q_initial`` is the configuration at the first.
            targets: T hand targets :math:`r_d` at those times.
            obstacles: Static primitives, or one tuple per sample time, or a callable
                ``time_s -> primitives`` (e.g. ``World.compute_obstacles``): all known in advance.
            q_initial: ``(n,)`` initial configuration, rad.
            target_at: ``time_s -> r_d``, the trajectory between the sample times (the motion
                checks' samples); None: chords between consecutive targets.

        Returns:
            The :class:`PlannedPath`; its valid prefix ends early only if no reachable
            collision-free candidate sequence goes further.
        """
        times = np.asarray(trajectory_times, dtype=float).reshape(-1)
        if len(targets) != times.size:
            raise ValueError(f"got {times.size} times and {len(targets)} targets")
        if times.size > 1 and not np.all(np.diff(times) > 0.0):
            raise ValueError("trajectory_times must be increasing")
        n = self.robot.nq
        q_initial = np.asarray(q_initial, dtype=float).reshape(n)
        obstacle_sets = self._obstacles_at(obstacles, times)
        root_branch = int(self.parametrization.compute_parameters(q_initial[None])[1][0])
        candidate_parameters, candidate_branches = self._candidate_parameters, self._candidate_branches
        if self.branch_policy == "fixed":  # only candidates the policy can use
            keep = candidate_branches == root_branch
            candidate_parameters, candidate_branches = candidate_parameters[keep], candidate_branches[keep]

        level_configurations, level_scores = [], []
        for k in range(1, times.size):
            evaluator = self.compute_evaluator(obstacle_sets[k])
            grid_count = candidate_parameters.shape[0]
            solution, amsip = self.compute_candidates(
                [targets[k]], candidate_parameters, candidate_branches, [grid_count], q_initial, evaluator
            )
            keep = np.flatnonzero(solution.feasible & (amsip >= 0.0))
            chosen = keep[self._suppress(solution.configurations[keep], amsip[keep])]
            level_configurations.append(solution.configurations[chosen])
            level_scores.append(amsip[chosen])

        def transition_evaluator(level: int) -> AmsipEvaluator:
            # Edge into sample level + 1: the obstacles of both its end times.
            before, after = obstacle_sets[level], obstacle_sets[level + 1]
            union = tuple(after) + tuple(p for p in before if not any(p is q for q in after))
            return self._build_evaluator(union) if len(union) > len(after) else self.compute_evaluator(after)

        fractions = np.arange(1, self.transition_samples + 1) / (self.transition_samples + 1.0)

        @functools.lru_cache(maxsize=None)
        def level_path(level: int) -> tuple[np.ndarray, np.ndarray]:
            # Edge into sample level + 1: the trajectory strictly between the two sample times.
            first, last = targets[level], targets[level + 1]
            if target_at is None:
                return interpolate_path(first.position_m, first.approach, last.position_m, last.approach, fractions)
            start, end = float(times[level]), float(times[level + 1])
            inner = [target_at(start + fraction * (end - start)) for fraction in fractions.tolist()]
            return sample_path([first, *inner, last], len(inner))
        
        def interior_path(levels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            paths = [level_path(level) for level in levels.tolist()]
            return np.stack([p[0].reshape(-1, 3) for p in paths]), np.stack([p[1].reshape(-1, 3) for p in paths])

        # With the fixed policy every candidate is on the root's branch: no labels needed.
        sequence = compute_reachable_sequence(
            q_initial,
            level_configurations,
            level_scores,
            self.compute_max_joint_steps(np.diff(times)),
            transition_check=self.make_transition_check(transition_evaluator, interior_path, np.diff(times)),
            max_transition_checks=self.max_transition_checks,
        )
        self.last_sequence = sequence
        initial_amsip = float(self.compute_evaluator(obstacle_sets[0]).compute_batch(q_initial[None]).amsip[0])
        configurations = np.empty((times.size, n))
        amsip = np.full(times.size, -np.inf)
        valid = np.zeros(times.size, dtype=bool)
        configurations[0], amsip[0], valid[0] = q_initial, initial_amsip, True
        held = q_initial
        for k in range(1, times.size):
            if k - 1 < sequence.depth:
                node = sequence.indices[k - 1]
                held = level_configurations[k - 1][node]
                amsip[k] = level_scores[k - 1][node]
                valid[k] = True
            configurations[k] = held
        return PlannedPath(times_s=times, configurations=configurations, amsip=amsip, valid=valid)


__all__ = [
    "FitnessFunction",
    "GeneticAlgorithmSettings",
    "ImaginaryManipulatorPlanner",
    "OneStepGeneticAlgorithm",
    "PathPlanner",
    "Peak",
    "PlannedPath",
    "PlannerOutput",
    "ReachableSequence",
    "RedundancyPlanner",
    "TransitionCheck",
    "build_amsip_evaluator",
    "compute_reachable_sequence",
    "make_redundancy_parametrization",
]
