"""AMSIP: avoidance manipulability shape index with potential, :math:`S = E + U` (000 eq.22).

Contact choice (documented as ALGORITHMS.md §2 asks): when any intermediate link touches or
penetrates an obstacle (clearance ρ ≤ 0) the index is capped,
:math:`S = \\min(E + U,\\; -(1 + \\sum \\text{depth}/1\\,\\mathrm{m}))`, so S < 0 on contact whatever
the FIRAS gain, and deeper penetration scores lower. Away from contact S = E + U exactly; since
U → −∞ as ρ → 0⁺ (bounded only by the linear floor of
:class:`~avoidman_ros.core.potential.FirasPotential`), S also falls below zero before contact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avoidman_ros.core.avoidance import (
    AvoidanceEllipsoid,
    compute_amsi,
    compute_batch_avoidance_volumes,
    compute_ellipsoid,
    compute_first_avoidance_matrices,
    compute_nominal_ranks,
    compute_null_space_projector,
    intermediate_tip_jacobians,
)
from avoidman_ros.core.potential import JointLimitBarrier, LinkClearances, ObstaclePotential
from avoidman_ros.core.robot import Robot


@dataclass(frozen=True)
class AmsipBatch:
    """AMSIP and its parts for a batch of B configurations.

    Attributes:
        amsi: E, (B,).
        potential: U ≤ 0 (obstacles plus joint-limit barrier), (B,).
        amsip: S, (B,).
        ranks: Rank of ¹M_i for the intermediate links, (B, n-1).
        volumes: ¹V_i, (B, n-1).
        manipulability: Yoshikawa w, (B,).
        min_clearance_m: Smallest clearance of any intermediate link to any obstacle, (B,).
        contact: True where some intermediate link has clearance ≤ 0, (B,).
        clearances: The per-link, per-primitive query.
    """

    amsi: np.ndarray
    potential: np.ndarray
    amsip: np.ndarray
    ranks: np.ndarray
    volumes: np.ndarray
    manipulability: np.ndarray
    min_clearance_m: np.ndarray
    contact: np.ndarray
    clearances: LinkClearances


class AmsipEvaluator:
    """Evaluates AMSIP of configurations of one robot among obstacles.

    Attributes:
        robot: The manipulator.
        obstacle_potential: FIRAS potential of the intermediate links.
        joint_limit_barrier: Optional barrier added to U.
        link_weights: a_i of AMSI, (n-1,).
        nominal_ranks: Dimension in which each link's volume is measured (000 §V-A), (n-1,):
            the generic rank of ¹M_i over seeded random configurations.
    """

    def __init__(
        self,
        robot: Robot,
        obstacle_potential: ObstaclePotential,
        joint_limit_barrier: JointLimitBarrier | None = None,
        link_weights: np.ndarray | None = None,
    ) -> None:
        self.robot: Robot = robot
        self.obstacle_potential: ObstaclePotential = obstacle_potential
        self.joint_limit_barrier: JointLimitBarrier | None = joint_limit_barrier
        weights = np.ones(robot.nq - 1) if link_weights is None else np.asarray(link_weights, dtype=float)
        if weights.shape != (robot.nq - 1,) or np.any(weights < 0.0):
            raise ValueError(f"link_weights must be {robot.nq - 1} non-negative numbers, got {weights.tolist()}")
        self.link_weights: np.ndarray = weights
        self.nominal_ranks: np.ndarray = _generic_ranks(robot)

    def compute_amsip(self, configurations: np.ndarray) -> np.ndarray:
        """AMSIP only, (B,): equal to ``compute_batch(configurations).amsip``, computed faster.

        Pairs (link, box or cylinder) provably beyond the potential's influence distance are not
        resolved exactly (:meth:`ObstaclePotential.compute_near_clearances`): their potential is 0
        and they cannot be in contact, so the AMSIP is the same number. This is the GA's
        evaluation, which needs nothing else.
        """
        return self.compute_batch(configurations, exact_clearances=False).amsip

    def compute_batch(self, configurations: np.ndarray, exact_clearances: bool = True) -> AmsipBatch:
        """AMSIP of a batch of configurations (B, n), with its parts.

        Args:
            configurations: Joint angles in rad, (B, n).
            exact_clearances: False: clearances beyond the influence distance are +inf
                (see :meth:`compute_amsip`); the AMSIP and contact flags are unchanged.
        """
        q = np.atleast_2d(np.asarray(configurations, dtype=float))
        state = self.robot.compute_chain_state(q)
        point_jacobians = self.robot.kinematics.compute_link_point_jacobians(state)
        task_jacobians = self.robot.compute_batch_task_jacobians(state, point_jacobians)
        ranks, volumes, manipulability = compute_batch_avoidance_volumes(
            intermediate_tip_jacobians(point_jacobians, self.robot.workspace_dimension),
            task_jacobians,
            self.nominal_ranks,
        )
        amsi = compute_amsi(volumes, self.link_weights)
        if exact_clearances:
            clearances = self.obstacle_potential.compute_clearances(state)
        else:
            clearances = self.obstacle_potential.compute_near_clearances(state)
        potential = self.obstacle_potential.compute_potential(clearances)
        if self.joint_limit_barrier is not None:
            potential = potential + self.joint_limit_barrier.compute_value(q)
        per_link = clearances.minimum_per_link()
        min_clearance = per_link.min(axis=-1)
        contact = min_clearance <= 0.0
        depth = np.sum(np.clip(-clearances.clearance_m, 0.0, None), axis=(-2, -1))
        amsip = amsi + potential
        amsip = np.where(contact, np.minimum(amsip, -(1.0 + depth)), amsip)
        return AmsipBatch(
            amsi=amsi,
            potential=potential,
            amsip=amsip,
            ranks=ranks,
            volumes=volumes,
            manipulability=manipulability,
            min_clearance_m=min_clearance,
            contact=contact,
            clearances=clearances,
        )

    def compute_ellipsoids(self, q: np.ndarray) -> list[AvoidanceEllipsoid]:
        """Full ellipsoids (axes, semi-axes, actual rank) of the intermediate links of one configuration.

        Uses the pinocchio reference path. Each ellipsoid's ``volume`` uses its actual rank; AMSI
        uses :attr:`nominal_ranks`, which differ only at rank-deficient configurations.
        """
        jacobians = self.robot.compute_link_point_jacobians(q)
        first_matrices = _first_matrices(self.robot, jacobians, self.robot.compute_task_jacobian(q))
        return [compute_ellipsoid(matrix) for matrix in first_matrices]


def _first_matrices(robot: Robot, point_jacobians: np.ndarray, task_jacobians: np.ndarray) -> np.ndarray:
    null_projector = compute_null_space_projector(task_jacobians)
    return compute_first_avoidance_matrices(
        intermediate_tip_jacobians(point_jacobians, robot.workspace_dimension), null_projector
    )


_NOMINAL_RANK_CACHE: dict[tuple[str, int], np.ndarray] = {}


def _generic_ranks(robot: Robot, sample_count: int = 32) -> np.ndarray:
    """Generic ranks of ¹M_i (cached per robot): rank-deficient configurations have measure zero,
    so the maximum over a few seeded random configurations is the generic rank."""
    key = (robot.name, id(robot))
    if key not in _NOMINAL_RANK_CACHE:
        rng = np.random.default_rng(0)
        lower = np.maximum(robot.lower_limits_rad, -np.pi)
        upper = np.minimum(robot.upper_limits_rad, np.pi)
        q = rng.uniform(lower, upper, size=(sample_count, robot.nq))
        state = robot.compute_chain_state(q)
        matrices = _first_matrices(
            robot, robot.kinematics.compute_link_point_jacobians(state), robot.compute_batch_task_jacobians(state)
        )
        _NOMINAL_RANK_CACHE[key] = compute_nominal_ranks(matrices)
    return _NOMINAL_RANK_CACHE[key]
