"""Potential fields: Khatib's FIRAS on link segments (003) and joint-limit barriers.

Sign convention. Khatib's FIRAS energy is positive and grows near obstacles; the seeds' AMSIP
(000 eq.22) adds a *non-positive* potential ``U`` to AMSI, so here
:math:`U = -\\sum_{links} \\sum_{primitives} u(\\rho)` with the FIRAS energy
:math:`u(\\rho) = \\tfrac12 \\eta (1/\\rho - 1/\\rho_0)^2` for :math:`\\rho \\le \\rho_0` (003 eq.22).
Ascending U moves links away from obstacles: :math:`\\partial U/\\partial q = -\\sum u'(\\rho)\\,
\\nabla\\rho^T J_{psp}` is the joint-space form of Khatib's repulsive force
:math:`\\Gamma = J_{psp}^T F` (003 eq.23–24).

Contact. u diverges as ρ → 0 and is undefined inside an obstacle. Below ``floor_distance_m``
u continues along its tangent (C¹, finite, still decreasing in ρ), so a GA can rank penetrating
configurations by depth instead of seeing infinities; :mod:`avoidman_ros.core.amsip` then caps S
below zero on contact.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from avoidman_ros.core import segment_kernels
from avoidman_ros.core.compiled import kernel
from avoidman_ros.core.geometry import ObstacleSet, Primitive
from avoidman_ros.core.kinematics import ChainState


@dataclass(frozen=True)
class FirasPotential:
    """FIRAS energy of one point-subject-to-potential as a function of its clearance.

    Attributes:
        gain: η, in (energy unit)·m² so that u is in the energy unit (AMSI units here).
        influence_distance_m: ρ₀: no potential beyond this clearance.
        floor_distance_m: Below this clearance u continues linearly (see module docstring).
    """

    gain: float
    influence_distance_m: float
    floor_distance_m: float = 1e-3

    def __post_init__(self) -> None:
        if not self.gain >= 0.0:
            raise ValueError(f"potential gain must be >= 0, got {self.gain}")
        if not self.influence_distance_m > 0.0:
            raise ValueError(f"potential influence_distance_m must be > 0, got {self.influence_distance_m}")
        if not 0.0 < self.floor_distance_m < self.influence_distance_m:
            raise ValueError(
                f"potential floor_distance_m must be in (0, influence_distance_m={self.influence_distance_m}),"
                f" got {self.floor_distance_m}"
            )

    def compute_value(self, clearance_m: np.ndarray) -> np.ndarray:
        """u(ρ) ≥ 0 (003 eq.22), same shape as ``clearance_m``."""
        value, _ = self.compute_value_and_derivative(clearance_m)
        return value

    def compute_value_and_derivative(self, clearance_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """u(ρ) and du/dρ ≤ 0; du/dρ = −η (1/ρ − 1/ρ₀)/ρ² (the FIRAS force magnitude, 003 eq.23)."""
        rho = np.asarray(clearance_m, dtype=float)
        inverse_influence = 1.0 / self.influence_distance_m
        clipped = np.maximum(rho, self.floor_distance_m)
        excess = 1.0 / clipped - inverse_influence
        value_at = 0.5 * self.gain * excess**2
        slope_at = -self.gain * excess / clipped**2
        below_floor = rho < self.floor_distance_m
        # min(ρ, floor) − floor is ρ − floor below the floor and 0 elsewhere (also for ρ = +inf).
        value = np.where(below_floor, value_at + slope_at * (np.minimum(rho, self.floor_distance_m) - self.floor_distance_m), value_at)
        inside = rho <= self.influence_distance_m
        return np.where(inside, value, 0.0), np.where(inside, slope_at, 0.0)


@dataclass(frozen=True)
class LinkClearances:
    """Closest points of a batch of link capsules to every primitive.

    Attributes:
        clearance_m: Capsule-to-primitive signed distance ρ (negative = penetration), (B, L, K).
        segment_fraction: Fraction t of the closest point along each link segment, (B, L, K).
        gradient: Unit ∂ρ/∂x at the closest point, (B, L, K, 3).
        link_indices: The links (1-based) the rows of L refer to.
    """

    clearance_m: np.ndarray
    segment_fraction: np.ndarray
    gradient: np.ndarray
    link_indices: tuple[int, ...]

    def minimum_per_link(self) -> np.ndarray:
        """Smallest clearance of each link over all primitives, (B, L); +inf with no primitives."""
        if self.clearance_m.shape[-1] == 0:
            return np.full(self.clearance_m.shape[:-1], np.inf)
        return self.clearance_m.min(axis=-1)


def compute_link_clearances(
    state: ChainState,
    obstacles: Sequence[Primitive] | ObstacleSet,
    link_radius_m: float,
    link_indices: Sequence[int],
) -> LinkClearances:
    """Clearances of the given links (segments ``P[i-1]–P[i]`` with radius) to every primitive.

    Every (link, primitive) pair is evaluated by one compiled call straight from the chain state
    (:func:`~avoidman_ros.core.segment_kernels.compute_capsule_clearances`); the reference is
    :meth:`ObstacleSet.compute_segment_distances_reference` on ``link_points_m``.

    Args:
        state: Batched chain state.
        obstacles: Obstacle primitives (K of them), or an :class:`ObstacleSet` built once.
        link_radius_m: Capsule radius of the links.
        link_indices: 1-based link indices, e.g. intermediate links 1..n-1.
    """
    obstacle_set = obstacles if isinstance(obstacles, ObstacleSet) else ObstacleSet(tuple(obstacles))
    joint_count = state.joint_origins_m.shape[1]
    if isinstance(link_indices, (tuple, range)):  # hashable: checked once (the simulator's every step)
        indices, link_tuple = _checked_link_tuple(link_indices, joint_count)
    else:
        indices, link_tuple = _check_link_indices(link_indices, joint_count)
    return _capsule_clearances(state, obstacle_set, float(link_radius_m), indices, link_tuple, math.inf)


def _check_link_indices(link_indices: Sequence[int], joint_count: int) -> tuple[np.ndarray, tuple[int, ...]]:
    """Links as an int64 array and a tuple, checked to lie in 1..n (the kernel does not bounds-check)."""
    indices = np.asarray(link_indices, dtype=np.int64).reshape(-1)
    if indices.size and (indices.min() < 1 or indices.max() > joint_count):
        raise IndexError(f"link indices must be in 1..{joint_count}, got {indices.tolist()}")
    indices.setflags(write=False)
    return indices, tuple(int(i) for i in indices)


@functools.lru_cache(maxsize=64)
def _checked_link_tuple(link_indices: tuple[int, ...] | range, joint_count: int) -> tuple[np.ndarray, tuple[int, ...]]:
    """:func:`_check_link_indices` of a hashable sequence, cached (read-only array)."""
    return _check_link_indices(link_indices, joint_count)


def _capsule_clearances(
    state: ChainState, obstacle_set: ObstacleSet, radius_m: float, indices: np.ndarray,
    link_tuple: tuple[int, ...], cutoff_m: float,
) -> LinkClearances:
    """The compiled query shared by :func:`compute_link_clearances` and :class:`ObstaclePotential`."""
    origins = state.joint_origins_m
    shape = (origins.shape[0], indices.shape[0], len(obstacle_set))
    clearance, fraction, gradient = np.empty(shape), np.empty(shape), np.empty(shape + (3,))
    if shape[2]:
        segment_kernels.compute_capsule_clearances(
            origins, state.hand_position_m, indices, obstacle_set._packed_kinds, obstacle_set._packed_rows,
            radius_m, cutoff_m, clearance, fraction, gradient,
        )
    return LinkClearances(clearance, fraction, gradient, link_tuple)


class ObstaclePotential:
    """:math:`U = -\\sum u(\\rho)` over links × primitives, with its joint-space gradient.

    Attributes:
        obstacles: The primitives that create potential spaces.
        firas: The FIRAS energy.
        link_radius_m: Capsule radius of the links.
        link_indices: Links subject to the potential (default: intermediate links 1..n-1).
    """

    def __init__(
        self,
        obstacles: Sequence[Primitive],
        firas: FirasPotential,
        link_radius_m: float,
        link_indices: Sequence[int],
    ) -> None:
        self.obstacles: tuple[Primitive, ...] = tuple(obstacles)
        self.firas: FirasPotential = firas
        self.link_radius_m: float = float(link_radius_m)
        self.link_indices: tuple[int, ...] = tuple(int(i) for i in link_indices)
        # Stacked kernel parameters per primitive type, built once per obstacle tuple.
        self.obstacle_set: ObstacleSet = ObstacleSet(self.obstacles)
        self._link_array: np.ndarray = np.asarray(self.link_indices, dtype=np.int64)
        if self._link_array.size and self._link_array.min() < 1:
            raise ValueError(f"link indices must be >= 1, got {list(self.link_indices)}")
        self._last_link: int = int(self._link_array.max()) if self._link_array.size else 0

    def compute_clearances(self, state: ChainState) -> LinkClearances:
        """Closest points of every subject link to every primitive."""
        links = self._checked_links(state.joint_origins_m.shape[1])
        return _capsule_clearances(state, self.obstacle_set, self.link_radius_m, links, self.link_indices, math.inf)

    def compute_near_clearances(self, state: ChainState) -> LinkClearances:
        """Like :meth:`compute_clearances`, exact only where the potential can be nonzero.

        A pair (link, box or cylinder) whose slab clearance to the box or to the cylinder's
        bounding box (the largest gap between the link's and the box's projections on one box
        axis, a lower bound) exceeds ρ₀ has u = 0 and du/dρ = 0, so its exact closest point is not
        needed for U or ∂U/∂q: it gets clearance +inf, fraction 0 and gradient 0. The others
        (and every half-space) are computed exactly. U and ∂U/∂q from the result equal those
        from :meth:`compute_clearances`; the clearances themselves are exact only below ρ₀.
        This is the fast path of the potential controller (one configuration, few near pairs).
        """
        # The bare segment's distance is the capsule's plus the radius.
        links = self._checked_links(state.joint_origins_m.shape[1])
        return _capsule_clearances(state, self.obstacle_set, self.link_radius_m, links, self.link_indices,
                                   self.near_cutoff_m)

    @property
    def near_cutoff_m(self) -> float:
        """Slab cutoff of the bare segments in :meth:`compute_near_clearances`: ρ₀ + radius, m."""
        return float(self.firas.influence_distance_m + self.link_radius_m)

    def _checked_links(self, joint_count: int) -> np.ndarray:
        """The subject links as int64, checked against a chain of ``joint_count`` joints.

        The compiled kernels do not bounds-check: a link beyond the chain must fail here.
        """
        if self._last_link > joint_count:
            raise IndexError(f"link indices must be in 1..{joint_count}, got {list(self.link_indices)}")
        return self._link_array

    def compute_potential(self, clearances: LinkClearances) -> np.ndarray:
        """U ≤ 0 for each configuration of the batch, (B,)."""
        # 0.0 - x rather than -x: no "-0" in reports when nothing is near.
        return 0.0 - np.sum(self.firas.compute_value(clearances.clearance_m), axis=(-2, -1))

    def compute_potential_gradient(self, clearances: LinkClearances, link_point_jacobians: np.ndarray) -> np.ndarray:
        """∂U/∂q, (B, n).

        The closest point on link i at fraction t moves with :math:`(1-t) J_{P[i-1]} + t J_{P[i]}`
        (both points are fixed in link i), and :math:`\\partial\\rho/\\partial q = \\nabla\\rho^T J_{psp}`
        (the closest point may slide along the link, but to first order that does not change ρ).

        Args:
            clearances: From :meth:`compute_clearances` on the same state.
            link_point_jacobians: Jacobians of ``P[0..n]``, (B, n+1, 3, n).
        """
        _, derivative = self.firas.compute_value_and_derivative(clearances.clearance_m)  # (B, L, K)
        gradient = np.empty((link_point_jacobians.shape[0], link_point_jacobians.shape[-1]))
        _accumulate_potential_gradient(
            np.ascontiguousarray(derivative), np.ascontiguousarray(clearances.gradient),
            np.ascontiguousarray(clearances.segment_fraction), np.ascontiguousarray(link_point_jacobians),
            np.asarray(self.link_indices, dtype=np.int64), gradient,
        )
        return gradient


@dataclass(frozen=True)
class JointLimitBarrier:
    """Barrier at each joint bound (003 §6): :math:`\\Gamma_i = \\eta (1/\\rho_i - 1/\\rho_{i0})/\\rho_i^2`.

    Uses the same sign convention as :class:`ObstaclePotential`: the value is
    :math:`-\\sum \\tfrac12\\eta(1/\\rho_i - 1/\\rho_{i0})^2` with :math:`\\rho_i = q_i - q_{i,min}`
    (and :math:`q_{i,max} - q_i`), active within ρ_{i0}; its gradient pushes joints inwards.

    Attributes:
        lower_limits_rad: (n,).
        upper_limits_rad: (n,).
        gain: η.
        influence_rad: ρ_{i0}.
        floor_rad: Linear continuation below this margin (finite at and beyond the bound).
    """

    lower_limits_rad: np.ndarray
    upper_limits_rad: np.ndarray
    gain: float
    influence_rad: float
    floor_rad: float = 1e-3

    def _firas(self) -> FirasPotential:
        firas = self.__dict__.get("_firas_cache")
        if firas is None:
            firas = FirasPotential(self.gain, self.influence_rad, self.floor_rad)
            object.__setattr__(self, "_firas_cache", firas)  # frozen dataclass: cache by hand
        return firas

    def compute_value(self, configurations: np.ndarray) -> np.ndarray:
        """Barrier value ≤ 0, configurations (B, n) -> (B,)."""
        value, _ = self.compute_value_and_gradient(configurations)
        return value

    def compute_value_and_gradient(self, configurations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Barrier value (B,) and its gradient (B, n)."""
        q = np.atleast_2d(configurations)
        firas = self._firas()
        count = q.shape[-1]
        margins = np.concatenate([q - self.lower_limits_rad, self.upper_limits_rad - q], axis=-1)
        if margins.min() > self.influence_rad:  # nothing within ρ_{i0}: value and gradient are 0
            return np.zeros(q.shape[:-1]), np.zeros(q.shape)
        values, slopes = firas.compute_value_and_derivative(margins)  # one pass over both bounds
        value = 0.0 - np.sum(values[..., :count] + values[..., count:], axis=-1)
        gradient = -(slopes[..., :count] - slopes[..., count:])
        return value, gradient


@kernel
def _accumulate_potential_gradient(derivative, distance_gradient, fraction, point_jacobians, link_indices, out):
    """out[b] = −Σ_{l,k} u'(ρ) ∇ρᵀ ((1 − t) J_{P[i−1]} + t J_{P[i]}) (:meth:`ObstaclePotential.compute_potential_gradient`)."""
    batch, links, primitives = derivative.shape
    joints = point_jacobians.shape[-1]
    for b in range(batch):
        for j in range(joints):
            out[b, j] = 0.0
        for l in range(links):
            link = link_indices[l]
            for k in range(primitives):
                slope = derivative[b, l, k]
                if slope == 0.0:  # outside ρ₀: no contribution (and its gradient may be a placeholder)
                    continue
                t = fraction[b, l, k]
                for j in range(joints):
                    rate = 0.0
                    for c in range(3):
                        moving = (1.0 - t) * point_jacobians[b, link - 1, c, j] + t * point_jacobians[b, link, c, j]
                        rate += distance_gradient[b, l, k, c] * moving
                    out[b, j] -= slope * rate
