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

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from avoidman_ros.core.geometry import Primitive, compute_segment_distance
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
        value = np.where(below_floor, value_at + slope_at * (rho - self.floor_distance_m), value_at)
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
    obstacles: Sequence[Primitive],
    link_radius_m: float,
    link_indices: Sequence[int],
) -> LinkClearances:
    """Clearances of the given links (segments ``P[i-1]–P[i]`` with radius) to every primitive.

    Args:
        state: Batched chain state.
        obstacles: Obstacle primitives (K of them).
        link_radius_m: Capsule radius of the links.
        link_indices: 1-based link indices, e.g. intermediate links 1..n-1.
    """
    points = state.link_points_m
    indices = np.asarray(link_indices, dtype=int)
    starts, ends = points[:, indices - 1], points[:, indices]
    batch, links = starts.shape[:2]
    count = len(obstacles)
    clearance = np.empty((batch, links, count))
    fraction = np.empty((batch, links, count))
    gradient = np.empty((batch, links, count, 3))
    for k, primitive in enumerate(obstacles):
        result = compute_segment_distance(primitive, starts, ends)
        clearance[..., k] = result.signed_distance_m - link_radius_m
        fraction[..., k] = result.segment_fraction
        gradient[..., k, :] = result.gradient
    return LinkClearances(clearance, fraction, gradient, tuple(int(i) for i in indices))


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

    def compute_clearances(self, state: ChainState) -> LinkClearances:
        """Closest points of every subject link to every primitive."""
        return compute_link_clearances(state, self.obstacles, self.link_radius_m, self.link_indices)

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
        indices = np.asarray(self.link_indices, dtype=int)
        _, derivative = self.firas.compute_value_and_derivative(clearances.clearance_m)  # (B, L, K)
        start_jacobians = link_point_jacobians[:, indices - 1]  # (B, L, 3, n)
        end_jacobians = link_point_jacobians[:, indices]
        t = clearances.segment_fraction[..., None, None]  # (B, L, K, 1, 1)
        point_jacobians = (1.0 - t) * start_jacobians[:, :, None] + t * end_jacobians[:, :, None]
        distance_gradient = np.einsum("blkx,blkxn->blkn", clearances.gradient, point_jacobians)
        return -np.einsum("blk,blkn->bn", derivative, distance_gradient)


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
        return FirasPotential(self.gain, self.influence_rad, self.floor_rad)

    def compute_value(self, configurations: np.ndarray) -> np.ndarray:
        """Barrier value ≤ 0, configurations (B, n) -> (B,)."""
        value, _ = self.compute_value_and_gradient(configurations)
        return value

    def compute_value_and_gradient(self, configurations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Barrier value (B,) and its gradient (B, n)."""
        q = np.atleast_2d(configurations)
        firas = self._firas()
        lower_margin = q - self.lower_limits_rad
        upper_margin = self.upper_limits_rad - q
        lower_value, lower_slope = firas.compute_value_and_derivative(lower_margin)
        upper_value, upper_slope = firas.compute_value_and_derivative(upper_margin)
        value = 0.0 - np.sum(lower_value + upper_value, axis=-1)
        gradient = -(lower_slope - upper_slope)
        return value, gradient
