"""Redundancy-resolution controllers: one class per choice of the null-space vector l.

Every controller commands (ALGORITHMS §1; 000 eq.23, 001 eq.1)

.. math::

    \\dot q = J_n^{+}_{DLS}\\,\\big(\\dot r_d + K_p (r_d - r)\\big) + N\\, l, \\qquad
    N = I_n - J_n^+ J_n,

and the subclasses only choose l (ALGORITHMS §5 table):

=================  ============================================================  ==================
mode               l(t)                                                          source
=================  ============================================================  ==================
local              0 (minimum-norm joint velocity)                               baseline
potential          :math:`k_U\\,\\partial U/\\partial q`, FIRAS + joint-limit barrier  003
single_preview     :math:`K_v [q_d(t + \\hat t) - q(t)]`                           000 eq.24
multi_preview      :math:`K_v [\\sum_i k_i q_d(t_i^*) - q(t)]`                      000 eq.25
predictive1/2      :math:`K_v \\sum_i k_i [q_d(t_i^*) - \\hat q(t_i^*)]`             001 eq.9, 002 eq.8
path_planning      :math:`\\dot q_{plan}(t) + K_v [q_{plan}(t) - q(t)]`              000 §VI (p = ∞)
=================  ============================================================  ==================

Choices made here (ALGORITHMS leaves them open):

* **Damped least squares** for the task part only: :math:`J^+_{DLS} = J^T (J J^T + \\lambda^2 I)^{-1}
  = V\\,\\mathrm{diag}(\\sigma_i / (\\sigma_i^2 + \\lambda^2))\\,U^T` with the variable damping of
  Nakamura & Hanafusa (1986) / Maciejewski & Klein (1988):
  :math:`\\lambda^2 = \\lambda_{max}^2 (1 - (\\sigma_{min}/\\epsilon)^2)` when the smallest singular value
  :math:`\\sigma_{min} < \\epsilon` (``singular_threshold``), else 0. λ² is continuous in σ_min, so
  the command does not jump when the damping switches on; away from singularities the task is
  tracked exactly. At an exact singularity
  :math:`\\|J^+_{DLS}\\| \\le 1/(2\\lambda_{max})`.
* **Exact projector** :math:`N = I - V_r V_r^T` from the same SVD (V_r the right singular vectors of
  the singular values above ``rank_tolerance``·σ_max), so N l never moves the hand, also where the
  task part is damped. Damping N as well would leak l into the task.
* **l restricted to the redundancy joints** (001 eq.8: the seeds use joints 1..j): entries of l
  outside ``redundancy_joints`` are zeroed before the projection. Default: planar arms the first
  n − 2 joints (the redundancy parameters of :class:`~avoidman_ros.core.ik.PlanarRedundancy`),
  the PA10 (q1, q2) (001/002 §5).
* **Invalid previews.** Where the planner has no q_d(t_i*) (``plan.valid[i]`` False), the weights
  are renormalised over the valid previews, :math:`\\tilde k_i = k_i / \\sum_{valid} k_j`; if no
  valid preview has positive weight (or there is no plan) l = 0, i.e. the controller falls back to
  the local (minimum-norm) one for that step.
* **Joint-speed scaling.** If any :math:`|\\dot q_j| > v_{max,j}` the whole command is divided by
  :math:`\\max_j |\\dot q_j| / v_{max,j}`: the direction (and so the hand path direction and the
  null-space share) is kept, only the speed drops (``speed_scaled``).

Speed: one pinocchio pass (``computeJointJacobians`` + the hand frame) and one 5×7 SVD per step;
the batched :class:`~avoidman_ros.core.kinematics.SerialChainKinematics` at B = 1 is still about
10× slower than pinocchio for one configuration (numpy's per-call overhead), so it is not used
here. The potential mode computes exact closest points only for the link–obstacle pairs that a
cheap slab bound cannot place beyond ρ₀
(:meth:`~avoidman_ros.core.potential.ObstaclePotential.compute_near_clearances`).
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np
import pinocchio as pin

from avoidman_ros.core.geometry import Primitive
from avoidman_ros.core.potential import FirasPotential, JointLimitBarrier, ObstaclePotential
from avoidman_ros.core.predictor import ConfigurationPredictor
from avoidman_ros.core.robot import HandTarget, Robot, TaskKind
from avoidman_ros.core.robots import ROBOT_SPECS

#: Modes accepted by :func:`make_controller`, in the order of ALGORITHMS §5.
CONTROLLER_MODES = (
    "local",
    "potential",
    "single_preview",
    "multi_preview",
    "predictive1",
    "predictive2",
    "path_planning",
)

#: Tolerance on the sum of the preview weights.
WEIGHT_SUM_TOLERANCE = 1e-9

_LOCAL_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

try:
    # The LAPACK gufunc behind np.linalg.svd(full_matrices=False) (numpy's private module).
    from numpy.linalg._umath_linalg import svd_s as _numpy_thin_svd
except (ImportError, AttributeError):  # another numpy layout: its public wrapper
    _numpy_thin_svd = None


def compute_thin_svd(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.linalg.svd(matrix, full_matrices=False)`` of a float64 (m, n) matrix, bit for bit.

    Calls numpy's LAPACK gufunc directly. For the 5 × 7 PA10 Jacobian, numpy's Python wrapper
    (array checks, type dispatch, an ``errstate`` context) took 6 of 16 µs back to back. After
    3 ms asleep, as a controller node waits for its inputs, the wrapper took about 100 of
    250–280 µs (the wrapper's code is evicted from the caches as well).

    ``matrix`` must hold no Inf: LAPACK's gesdd does not return on one (``np.linalg.svd`` hangs
    as well). The controller's matrix is a pinocchio Jacobian, which holds none: a non-finite
    joint angle gives NaN there (tested). A check here (``np.isfinite(matrix).all()``) would
    give back about a third of what the direct call saves once the caches are cold: after 3 ms
    asleep, in five rounds, the check took 0–46 µs (median 23) and the wrapper 3–119 µs (median 61).

    Args:
        matrix: Shape (m, n), float64.

    Returns:
        ``(U (m, k), σ (k,) descending, Vᵀ (k, n))``, k = min(m, n).

    Raises:
        numpy.linalg.LinAlgError: The SVD did not converge (a NaN in ``matrix``).
    """
    if _numpy_thin_svd is None:
        return np.linalg.svd(matrix, full_matrices=False)
    left, singular, right_t = _numpy_thin_svd(matrix, signature="d->ddd")
    if not singular[0] == singular[0]:  # LAPACK's failure: NaN everywhere, as numpy checks
        raise np.linalg.LinAlgError("SVD did not converge")
    return left, singular, right_t


# ------------------------------------------------------------------------------------------------
# Data types (docs/DESIGN.md, "Control system (issue 3)")
# ------------------------------------------------------------------------------------------------


class PlanLike(Protocol):
    """What the controllers read of ``planner.PlannerOutput`` (duck-typed).

    Attributes:
        time_s: Time the plan was made for, s.
        future_times_s: Preview times t_i* = t + i·t̂, shape (p,), s.
        configurations: q_d(t_i*), shape (p, n), rad.
        amsip: S of each q_d, shape (p,) (−inf where none).
        valid: Whether q_d(t_i*) exists, shape (p,) bool.
    """

    time_s: float
    future_times_s: np.ndarray
    configurations: np.ndarray
    amsip: np.ndarray
    valid: np.ndarray


class ConfigurationPath(Protocol):
    """A precomputed joint path (the p = ∞ "path planning" baseline, duck-typed)."""

    def compute_configuration(self, time_s: float) -> np.ndarray:
        """q_plan(t), shape (n,), rad."""

    def compute_velocity(self, time_s: float) -> np.ndarray:
        """q̇_plan(t), shape (n,), rad/s."""


@dataclass(frozen=True)
class ControllerInput:
    """Everything a controller reads in one control period.

    Attributes:
        time_s: Current time t, s.
        q: Measured joint angles q(t), shape (n,), rad.
        q_history: Previous samples q(t−h), q(t−2h), ..., most recent first, shape (k, n); may be
            shorter (even empty) at the start.
        target: Desired hand task value r_d(t).
        task_velocity: Desired task velocity ṙ_d(t), shape (m,) (rows of the task Jacobian).
        plan: Latest planner output, or None.
        seen_obstacles: Every obstacle primitive seen so far.
    """

    time_s: float
    q: np.ndarray
    q_history: np.ndarray
    target: HandTarget
    task_velocity: np.ndarray
    plan: PlanLike | None = None
    seen_obstacles: tuple[Primitive, ...] = ()


@dataclass(frozen=True)
class ControllerOutput:
    """One control command and its parts.

    The first five fields are the DESIGN contract; the last three are diagnostics the controller
    has at no extra cost (an episode logger would otherwise redo the kinematics).

    Attributes:
        joint_velocity: Command q̇, shape (n,), rad/s, after speed scaling.
        null_space_term: N l before speed scaling, shape (n,), rad/s.
        redundancy_vector: l (restricted to the redundancy joints), shape (n,), rad/s.
        predictions: q̂(t_i*) of the predictive modes, shape (p, n), rad; None otherwise.
        speed_scaled: Whether the command was scaled down to the joint speed limits.
        speed_scale: Factor applied to the unscaled command (1 when not scaled).
        task_error: r_d − r at q(t), shape (m,) (m and rad rows, see ``Robot.compute_task_error``).
        damping: DLS damping λ used this step (0 away from singularities).
    """

    joint_velocity: np.ndarray
    null_space_term: np.ndarray
    redundancy_vector: np.ndarray
    predictions: np.ndarray | None
    speed_scaled: bool
    speed_scale: float = 1.0
    task_error: np.ndarray | None = None
    damping: float = 0.0


@dataclass(frozen=True)
class ControllerParameters:
    """Gains and options of the controllers (one set for every mode; each uses what it needs).

    Attributes:
        task_gain: K_p of the task feedback, 1/s (≥ 0).
        redundancy_gain: K_v = diag(k_v), 1/s: one number or one per joint (> 0) (000 eq.24).
            The default 0.5 keeps the first-order predictive loop stable with the 002 §VI
            numbers: it needs K_v (Σ k_i τ_i + h/2) < 1, i.e. K_v < 0.64 here
            (:func:`~avoidman_ros.core.predictor.compute_loop_spectral_radius`).
        preview_time_s: t̂, the interval between preview times, s (> 0).
        preview_count: p, the number of previews (≥ 1).
        preview_weights: k_1..k_p, 0 ≤ k_i, Σ k_i = 1 (000 eq.25; default 002 §VI).
        step_s: h, the control / history sample time, s (> 0) (001 §5: 0.03 s).
        damping_max: λ_max of the variable DLS damping, in the units of J (m/rad) (≥ 0).
        singular_threshold: ε, the damping is on while σ_min < ε, units of J (> 0).
        rank_tolerance: Singular values ≤ this · σ_max are zero for N (relative, in (0, 1)).
        redundancy_joints: Joint indices (0-based) l may use; None for the robot default.
        potential_step_gain: k_U, l = k_U ∂U/∂q, rad/s per unit of ∂U/∂q (≥ 0).
        potential_gain: FIRAS η; None for the robot registry default.
        influence_distance_m: FIRAS ρ₀ in m; None for the robot registry default.
        joint_limit_gain: η of the joint-limit barrier (≥ 0; 0 disables it).
        joint_limit_influence_rad: ρ_{i0} of the joint-limit barrier, rad (> 0).
        prediction_difference_steps: m, the predictive modes difference the history over m·h
            (1 = 001/002 eq.12–13; see :mod:`avoidman_ros.core.predictor`). ``q_history`` must
            then hold 2m samples for the second order.
    """

    task_gain: float = 10.0
    redundancy_gain: float | tuple[float, ...] = 0.5
    preview_time_s: float = 0.6
    preview_count: int = 3
    preview_weights: tuple[float, ...] = (0.1, 0.2, 0.7)
    step_s: float = 0.03
    damping_max: float = 0.04
    singular_threshold: float = 0.04
    rank_tolerance: float = 1e-12
    redundancy_joints: tuple[int, ...] | None = None
    potential_step_gain: float = 1.0
    potential_gain: float | None = None
    influence_distance_m: float | None = None
    joint_limit_gain: float = 1e-4
    joint_limit_influence_rad: float = 0.2
    prediction_difference_steps: int = 1

    def __post_init__(self) -> None:
        """Validate; every error names the parameter.

        Raises:
            ValueError: On an invalid value.
        """
        _require(self.task_gain >= 0.0, "task_gain", "must be >= 0", self.task_gain)
        gains = np.atleast_1d(np.asarray(self.redundancy_gain, dtype=float))
        _require(gains.ndim == 1 and gains.size >= 1 and bool(np.all(gains > 0.0)),
                 "redundancy_gain", "must be > 0 (one number or one per joint)", self.redundancy_gain)
        _require(self.preview_time_s > 0.0, "preview_time_s", "must be > 0", self.preview_time_s)
        _require(isinstance(self.preview_count, (int, np.integer)) and self.preview_count >= 1,
                 "preview_count", "must be an integer >= 1", self.preview_count)
        weights = np.asarray(self.preview_weights, dtype=float)
        _require(weights.ndim == 1 and weights.size == self.preview_count, "preview_weights",
                 f"must have preview_count = {self.preview_count} entries", list(weights.ravel()))
        _require(bool(np.all(weights >= 0.0)), "preview_weights", "must all be >= 0", weights.tolist())
        _require(abs(float(weights.sum()) - 1.0) <= WEIGHT_SUM_TOLERANCE, "preview_weights",
                 f"must sum to 1 (sum = {weights.sum():.12g})", weights.tolist())
        _require(self.step_s > 0.0, "step_s", "must be > 0", self.step_s)
        _require(self.damping_max >= 0.0, "damping_max", "must be >= 0", self.damping_max)
        _require(self.singular_threshold > 0.0, "singular_threshold", "must be > 0", self.singular_threshold)
        _require(0.0 < self.rank_tolerance < 1.0, "rank_tolerance", "must be in (0, 1)", self.rank_tolerance)
        _require(self.potential_step_gain >= 0.0, "potential_step_gain", "must be >= 0", self.potential_step_gain)
        if self.potential_gain is not None:
            _require(self.potential_gain >= 0.0, "potential_gain", "must be >= 0", self.potential_gain)
        if self.influence_distance_m is not None:
            _require(self.influence_distance_m > 0.0, "influence_distance_m", "must be > 0",
                     self.influence_distance_m)
        _require(self.joint_limit_gain >= 0.0, "joint_limit_gain", "must be >= 0", self.joint_limit_gain)
        _require(self.joint_limit_influence_rad > 0.0, "joint_limit_influence_rad", "must be > 0",
                 self.joint_limit_influence_rad)
        steps = self.prediction_difference_steps
        _require(isinstance(steps, (int, np.integer)) and steps >= 1, "prediction_difference_steps",
                 "must be an integer >= 1", steps)
        # Store the tuples as tuples even when given as lists (the dataclass is frozen and hashable).
        object.__setattr__(self, "preview_weights", tuple(float(w) for w in weights))
        if self.redundancy_joints is not None:
            object.__setattr__(self, "redundancy_joints", tuple(int(j) for j in self.redundancy_joints))
        if np.ndim(self.redundancy_gain):
            object.__setattr__(self, "redundancy_gain", tuple(float(g) for g in gains))


def _require(condition: bool, name: str, requirement: str, value: object) -> None:
    if not condition:
        raise ValueError(f"controller parameter {name} {requirement}, got {value!r}")


def default_redundancy_joints(robot: Robot) -> tuple[int, ...]:
    """Joints l may use by default (001 eq.8): planar the first n − 2, the PA10 (q1, q2)."""
    if robot.task_kind is TaskKind.PLANAR_POSITION:
        return tuple(range(robot.nq - 2))
    return (0, 1)


def compute_preview_weights(weights: np.ndarray, valid: np.ndarray) -> np.ndarray | None:
    """Weights renormalised over the valid previews.

    Args:
        weights: k_i, shape (p,), non-negative, summing to 1.
        valid: Whether q_d(t_i*) exists, shape (p,).

    Returns:
        :math:`k_i [valid_i] / \\sum_j k_j [valid_j]`, shape (p,), or None when no valid preview has
        positive weight (the caller then uses l = 0).
    """
    weights, flags = np.asarray(weights, dtype=float), np.asarray(valid, dtype=bool)
    if weights.ndim == 1 and 0 < weights.shape[0] < 8 and flags.shape == weights.shape:
        # On floats (p is 1..3 in practice): numpy sums fewer than 8 numbers left to right
        # (its pairwise summation starts at blocks of 8), so the total and the quotients are
        # the array path's bits.
        masked = [weight if flag else 0.0 for weight, flag in zip(weights.tolist(), flags.tolist())]
        total = masked[0]
        for value in masked[1:]:
            total += value
        if not total > 0.0:
            return None
        return np.array([value / total for value in masked])
    masked = np.where(valid, weights, 0.0)
    total = masked.sum()
    if not total > 0.0:
        return None
    return masked / total


def scale_to_speed_limits(joint_velocity: np.ndarray, limits_rad_s: np.ndarray) -> tuple[np.ndarray, float]:
    """Uniform scaling so that no joint exceeds its speed limit.

    Args:
        joint_velocity: q̇, shape (n,), rad/s.
        limits_rad_s: v_max, shape (n,), rad/s (> 0).

    Returns:
        ``(scaled q̇, scale)`` with scale = 1 / max_j(|q̇_j| / v_max_j) when that ratio exceeds 1,
        else 1; the direction of q̇ is unchanged.
    """
    velocity, limits = np.asarray(joint_velocity, dtype=float), np.asarray(limits_rad_s, dtype=float)
    limit_list = limits.tolist() if limits.ndim == 1 else []
    if velocity.ndim == 1 and velocity.shape == limits.shape and velocity.size and min(limit_list) > 0.0:
        # max_j |q̇_j| / v_max_j on floats; a NaN ratio makes the maximum NaN, as in numpy.
        ratio = -math.inf
        for value, limit in zip(velocity.tolist(), limit_list):
            quotient = abs(value) / limit
            if quotient != quotient:
                ratio = quotient
                break
            if quotient > ratio:
                ratio = quotient
    else:
        ratio = float((np.abs(joint_velocity) / limits_rad_s).max())
    if ratio > 1.0:
        scale = 1.0 / ratio
        return joint_velocity * scale, scale
    return joint_velocity, 1.0


# ------------------------------------------------------------------------------------------------
# Building blocks
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TaskState:
    """Task Jacobian and error at one configuration.

    Attributes:
        jacobian: J_n, shape (m, n).
        error: r_d − r, shape (m,).
    """

    jacobian: np.ndarray
    error: np.ndarray


class TaskKinematics:
    """One pinocchio pass per control step: the task Jacobian and error, and link data.

    Single-configuration fast path of ``Robot.compute_task_jacobian`` / ``compute_task_error``
    (same formulas, checked equal in the tests) that runs the kinematics once instead of once per
    quantity. It owns a pinocchio ``Data`` so it never disturbs ``robot.data``.

    Attributes:
        robot: The manipulator.
        data: Pinocchio data, valid for the last :meth:`compute_task_state` configuration.
    """

    def __init__(self, robot: Robot) -> None:
        self.robot: Robot = robot
        self.data: pin.Data = robot.model.createData()
        self._model = robot.model
        self._frame_id = robot.hand_frame_id
        self._planar = robot.task_kind is TaskKind.PLANAR_POSITION

    def compute_task_state(self, q: np.ndarray, target: HandTarget) -> TaskState:
        """J_n and r_d − r at q (and leaves every joint Jacobian of q in :attr:`data`).

        Args:
            q: Joint angles, shape (n,), rad.
            target: r_d.
        """
        model, data, frame_id = self._model, self.data, self._frame_id
        pin.computeJointJacobians(model, data, q)
        placement = pin.updateFramePlacement(model, data, frame_id)
        hand_jacobian = pin.getFrameJacobian(model, data, frame_id, _LOCAL_WORLD_ALIGNED)
        if self._planar:
            return TaskState(hand_jacobian[0:2], target.position_m[0:2] - placement.translation[0:2])
        rotation = placement.rotation
        # Approach rows: x_tool^T ω, y_tool^T ω (robot.task_jacobian_from_hand).
        jacobian = np.concatenate((hand_jacobian[0:3], rotation[:, 0:2].T @ hand_jacobian[3:6]))
        # robot.task_error projects the rotation vector a × a_d (a = z_tool) on the tool x, y axes;
        # by the triple product x·(z × a_d) = −y·a_d and y·(z × a_d) = x·a_d.
        projected = target.approach @ rotation
        error = np.empty(5)
        error[0:3] = target.position_m - placement.translation
        error[3] = -projected[1]
        error[4] = projected[0]
        return TaskState(jacobian, error)


class DampedLeastSquares:
    """SVD of J_n giving the variable-damping DLS inverse and the exact null-space projection.

    Attributes:
        damping_max: λ_max, units of J.
        singular_threshold: ε, units of J.
        rank_tolerance: Relative rank cut for N.
    """

    def __init__(self, damping_max: float, singular_threshold: float, rank_tolerance: float) -> None:
        self.damping_max: float = float(damping_max)
        self.singular_threshold: float = float(singular_threshold)
        self.rank_tolerance: float = float(rank_tolerance)

    def compute_damping(self, smallest_singular_value: float) -> float:
        """λ² = λ_max² (1 − (σ_min/ε)²) for σ_min < ε, else 0 (Nakamura & Hanafusa 1986)."""
        if smallest_singular_value >= self.singular_threshold:
            return 0.0
        ratio = smallest_singular_value / self.singular_threshold
        return self.damping_max * self.damping_max * (1.0 - ratio * ratio)

    def compute_command_parts(
        self, jacobian: np.ndarray, task_command: np.ndarray, redundancy_vector: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Task part and null-space part of q̇.

        Args:
            jacobian: J_n, shape (m, n).
            task_command: ṙ_d + K_p (r_d − r), shape (m,).
            redundancy_vector: l, shape (n,).

        Returns:
            ``(J⁺_DLS task_command, N l, λ²)``.
        """
        left, singular, right_t = compute_thin_svd(jacobian)
        values = singular.tolist()  # m <= 6 numbers: plain floats are cheaper than numpy here
        cut = self.rank_tolerance * values[0]
        rank = sum(1 for value in values if value > cut) if values[0] > 0.0 else 0
        damping_squared = self.compute_damping(values[-1] if rank == len(values) else 0.0)
        if rank < len(values):
            # Directions below the rank cut get 0: neither the task nor N can use them.
            left, singular, right_t = left[:, :rank], singular[:rank], right_t[:rank]
        inverse_values = singular / (singular * singular + damping_squared)
        task_part = (inverse_values * (task_command @ left)) @ right_t
        null_part = redundancy_vector - (right_t @ redundancy_vector) @ right_t
        return task_part, null_part, damping_squared


# ------------------------------------------------------------------------------------------------
# Controllers
# ------------------------------------------------------------------------------------------------


class RedundancyController(abc.ABC):
    """Base: :math:`\\dot q = J^+_{DLS}(\\dot r_d + K_p (r_d - r)) + N l`; subclasses choose l.

    Attributes:
        mode: Name in :data:`CONTROLLER_MODES`.
        robot: The manipulator.
        parameters: Gains and options.
        redundancy_joints: Joints l may use (0-based).
        redundancy_gain: K_v diagonal, shape (n,), 1/s.
        task_kinematics: The per-step kinematics pass.
        inverse: DLS inverse and projector.
    """

    mode: ClassVar[str]

    def __init__(self, robot: Robot, parameters: ControllerParameters | None = None) -> None:
        """Build the controller.

        Args:
            robot: The manipulator.
            parameters: Gains and options; defaults to ``ControllerParameters()``.

        Raises:
            ValueError: Redundancy joints or per-joint gains that do not fit the robot.
        """
        self.robot: Robot = robot
        self.parameters: ControllerParameters = ControllerParameters() if parameters is None else parameters
        count = robot.nq
        joints = self.parameters.redundancy_joints
        joints = default_redundancy_joints(robot) if joints is None else joints
        if len(joints) == 0 or any(not 0 <= j < count for j in joints) or len(set(joints)) != len(joints):
            raise ValueError(f"controller parameter redundancy_joints must be distinct indices in 0..{count - 1},"
                             f" got {list(joints)}")
        self.redundancy_joints: tuple[int, ...] = tuple(joints)
        self._redundancy_mask = np.zeros(count)
        self._redundancy_mask[list(joints)] = 1.0
        gains = np.atleast_1d(np.asarray(self.parameters.redundancy_gain, dtype=float))
        if gains.size not in (1, count):
            raise ValueError(
                f"controller parameter redundancy_gain must be one number or {count}, got {gains.tolist()}"
            )
        self.redundancy_gain: np.ndarray = np.broadcast_to(gains, (count,)).copy()
        self.task_kinematics: TaskKinematics = TaskKinematics(robot)
        self.inverse: DampedLeastSquares = DampedLeastSquares(
            self.parameters.damping_max, self.parameters.singular_threshold, self.parameters.rank_tolerance
        )
        self._task_gain = float(self.parameters.task_gain)
        self._speed_limits = np.asarray(robot.velocity_limits_rad_s, dtype=float)

    def compute_command(self, controller_input: ControllerInput) -> ControllerOutput:
        """One control step.

        Args:
            controller_input: Measurements, target and plan at t.

        Returns:
            The command and its parts.
        """
        q = np.asarray(controller_input.q, dtype=float)
        task = self.task_kinematics.compute_task_state(q, controller_input.target)
        task_command = controller_input.task_velocity + self._task_gain * task.error
        redundancy_vector, predictions = self.compute_redundancy_vector(controller_input)
        # 001 eq.8: only the redundancy joints carry l.
        redundancy_vector = redundancy_vector * self._redundancy_mask
        task_part, null_part, damping_squared = self.inverse.compute_command_parts(
            task.jacobian, task_command, redundancy_vector
        )
        joint_velocity, scale = scale_to_speed_limits(task_part + null_part, self._speed_limits)
        return ControllerOutput(
            joint_velocity=joint_velocity,
            null_space_term=null_part,
            redundancy_vector=redundancy_vector,
            predictions=predictions,
            speed_scaled=scale < 1.0,
            speed_scale=scale,
            task_error=task.error,
            damping=math.sqrt(damping_squared),
        )

    @abc.abstractmethod
    def compute_redundancy_vector(self, controller_input: ControllerInput) -> tuple[np.ndarray, np.ndarray | None]:
        """l before the restriction to the redundancy joints, and the predictions if any.

        Called after the task kinematics of ``controller_input.q``, so :attr:`task_kinematics`
        holds that configuration's pinocchio data.

        Returns:
            ``(l (n,) rad/s, predictions (p, n) rad or None)``.
        """


class LocalController(RedundancyController):
    """l = 0: the minimum-norm joint velocity, no use of the redundancy (baseline)."""

    mode = "local"

    def compute_redundancy_vector(self, controller_input: ControllerInput) -> tuple[np.ndarray, None]:
        """l = 0."""
        return np.zeros(self.robot.nq), None


class PotentialController(RedundancyController):
    """Khatib's local potential field used at velocity level (003; ALGORITHMS §3).

    :math:`l = k_U\\,\\partial U/\\partial q` with :math:`U \\le 0` the FIRAS potential of the
    intermediate links (1..n−1) against ``controller_input.seen_obstacles`` plus the joint-limit
    barrier (both from :mod:`avoidman_ros.core.potential`). Ascending U is Khatib's repulsion
    :math:`\\Gamma = J_{psp}^T F`; N keeps it from disturbing the hand. Known limit: local minima
    (003 §10) — it only sees the present.

    Attributes:
        firas: FIRAS energy (η, ρ₀ from the parameters or the robot registry).
        joint_limit_barrier: Barrier at the joint bounds, or None when its gain is 0.
        link_indices: Links subject to the potential (intermediate links 1..n−1).
    """

    mode = "potential"

    def __init__(self, robot: Robot, parameters: ControllerParameters | None = None) -> None:
        super().__init__(robot, parameters)
        spec = ROBOT_SPECS.get(robot.name)
        gain = self.parameters.potential_gain
        influence = self.parameters.influence_distance_m
        if gain is None or influence is None:
            if spec is None:
                raise ValueError(f"robot {robot.name} is not registered: set potential_gain and influence_distance_m")
            gain = spec.potential_gain if gain is None else gain
            influence = spec.influence_distance_m if influence is None else influence
        self.firas: FirasPotential = FirasPotential(float(gain), float(influence))
        self.joint_limit_barrier: JointLimitBarrier | None = None
        if self.parameters.joint_limit_gain > 0.0:
            self.joint_limit_barrier = JointLimitBarrier(
                robot.lower_limits_rad, robot.upper_limits_rad,
                self.parameters.joint_limit_gain, self.parameters.joint_limit_influence_rad,
            )
        self.link_indices: tuple[int, ...] = tuple(range(1, robot.nq))
        self._potential: ObstaclePotential | None = None
        self._potential_obstacles: tuple[Primitive, ...] = ()

    def _potential_for(self, obstacles: tuple[Primitive, ...]) -> ObstaclePotential:
        """The obstacle potential, rebuilt only when the obstacle tuple changes (element identity)."""
        same = (
            self._potential is not None
            and len(obstacles) == len(self._potential_obstacles)
            and all(a is b for a, b in zip(obstacles, self._potential_obstacles))
        )
        if not same:
            self._potential = ObstaclePotential(obstacles, self.firas, self.robot.link_radius_m, self.link_indices)
            self._potential_obstacles = obstacles  # holding them keeps identity comparison sound
        return self._potential

    def compute_potential_gradient(self, controller_input: ControllerInput) -> np.ndarray:
        """∂U/∂q at q(t), shape (n,) (obstacles + joint-limit barrier)."""
        gradient = np.zeros(self.robot.nq)
        obstacles = controller_input.seen_obstacles
        if obstacles:
            potential = self._potential_for(tuple(obstacles))
            # Exact closest points only for pairs within ρ₀ (the others add nothing to ∂U/∂q).
            state = self.robot.compute_chain_state(np.asarray(controller_input.q, dtype=float)[None, :])
            clearances = potential.compute_near_clearances(state)
            if np.any(clearances.clearance_m <= self.firas.influence_distance_m):  # else ∂U/∂q = 0
                jacobians = self.robot.kinematics.compute_link_point_jacobians(state)
                gradient += potential.compute_potential_gradient(clearances, jacobians)[0]
        if self.joint_limit_barrier is not None:
            _, barrier_gradient = self.joint_limit_barrier.compute_value_and_gradient(
                np.asarray(controller_input.q, dtype=float)[None, :]
            )
            gradient += barrier_gradient[0]
        return gradient

    def compute_redundancy_vector(self, controller_input: ControllerInput) -> tuple[np.ndarray, None]:
        """l = k_U ∂U/∂q."""
        return self.parameters.potential_step_gain * self.compute_potential_gradient(controller_input), None


class _PreviewController(RedundancyController):
    """Shared plan handling of the preview and predictive modes."""

    def __init__(self, robot: Robot, parameters: ControllerParameters | None = None) -> None:
        super().__init__(robot, parameters)
        self._weights = np.asarray(self.parameters.preview_weights, dtype=float)
        self._count = int(self.parameters.preview_count)

    def _read_plan(self, plan: PlanLike, count: int) -> tuple[np.ndarray, np.ndarray]:
        """First ``count`` configurations (count, n) and valid flags (count,) of the plan."""
        configurations = np.asarray(plan.configurations, dtype=float)
        if configurations.ndim != 2 or configurations.shape[0] < count or configurations.shape[1] != self.robot.nq:
            raise ValueError(
                f"{self.mode} controller needs a plan with at least {count} configurations of"
                f" {self.robot.nq} joints, got shape {configurations.shape}"
            )
        return configurations[:count], np.asarray(plan.valid, dtype=bool)[:count]


class SinglePreviewController(_PreviewController):
    """000 eq.24: :math:`l = K_v [q_d(t + \\hat t) - q(t)]`, the first preview of the plan.

    l = 0 when there is no plan or its first preview is not valid.
    """

    mode = "single_preview"

    def compute_redundancy_vector(self, controller_input: ControllerInput) -> tuple[np.ndarray, None]:
        """l from q_d(t_1*)."""
        plan = controller_input.plan
        if plan is None:
            return np.zeros(self.robot.nq), None
        configurations, valid = self._read_plan(plan, 1)
        if not valid[0]:
            return np.zeros(self.robot.nq), None
        return self.redundancy_gain * (configurations[0] - controller_input.q), None


class MultiPreviewController(_PreviewController):
    """000 eq.25: :math:`l = K_v [\\sum_i k_i q_d(t_i^*) - q(t)]`, k renormalised over valid previews."""

    mode = "multi_preview"

    def compute_redundancy_vector(self, controller_input: ControllerInput) -> tuple[np.ndarray, None]:
        """l from the weighted previews."""
        plan = controller_input.plan
        if plan is None:
            return np.zeros(self.robot.nq), None
        configurations, valid = self._read_plan(plan, self._count)
        weights = compute_preview_weights(self._weights, valid)
        if weights is None:
            return np.zeros(self.robot.nq), None
        return self.redundancy_gain * (weights @ configurations - controller_input.q), None


class PredictiveController(_PreviewController):
    """001 eq.9–13 / 002 eq.8–14: :math:`l = K_v \\sum_i k_i [q_d(t_i^*) - \\hat q(t_i^*)]`.

    The horizons are :math:`\\tau_i = t_i^* - t` from the plan's own preview times (equal to
    i·t̂ for a plan made at t; a plan made one period earlier is still compared at the right
    times), clipped at 0. Without a plan l = 0 and the predictions are made for τ_i = i·t̂, so
    they can still be logged (001 Fig.6–7).

    Stability (reported, not hidden): the history is the controller's own output of the last
    steps, amplified by the prediction coefficients (∝ τ/δ and τ²/δ², δ = m·h). Along a null-space
    direction the loop is stable iff
    :func:`~avoidman_ros.core.predictor.compute_loop_spectral_radius` < 1. With the 002 §VI
    numbers (h = 0.03 s, t̂ = 0.6 s, k = (0.1, 0.2, 0.7)) and the seeds' δ = h, the first order
    needs K_v < 0.635 and the second order K_v < 0.011 (radius 1.48 at K_v = 0.02);
    ``prediction_difference_steps`` = 20 (δ = t̂) makes it stable up to K_v ≈ 1.3.

    Attributes:
        predictor: The configuration predictor (order 1 or 2, step h).
    """

    mode = "predictive"

    def __init__(self, robot: Robot, parameters: ControllerParameters | None = None, order: int = 1) -> None:
        """Build the controller.

        Args:
            robot: The manipulator.
            parameters: Gains and options.
            order: Prediction order, 1 (predictive1) or 2 (predictive2).
        """
        super().__init__(robot, parameters)
        self.predictor: ConfigurationPredictor = ConfigurationPredictor(
            order, self.parameters.step_s, self.parameters.prediction_difference_steps
        )
        self.mode = f"predictive{order}"
        self._nominal_horizons = self.parameters.preview_time_s * np.arange(1, self._count + 1)

    def compute_horizons(self, controller_input: ControllerInput) -> np.ndarray:
        """τ_i, shape (p,), s."""
        plan = controller_input.plan
        if plan is None:
            return self._nominal_horizons
        times = np.asarray(plan.future_times_s, dtype=float)[: self._count]
        return np.maximum(times - controller_input.time_s, 0.0)

    def compute_redundancy_vector(self, controller_input: ControllerInput) -> tuple[np.ndarray, np.ndarray]:
        """l from the weighted differences between imaginary and predicted configurations."""
        predictions = self.predictor.compute_predictions(
            controller_input.q, controller_input.q_history, self.compute_horizons(controller_input)
        )
        plan = controller_input.plan
        if plan is None:
            return np.zeros(self.robot.nq), predictions
        configurations, valid = self._read_plan(plan, self._count)
        weights = compute_preview_weights(self._weights, valid)
        if weights is None:
            return np.zeros(self.robot.nq), predictions
        return self.redundancy_gain * (weights @ (configurations - predictions)), predictions


class PathPlanningController(RedundancyController):
    """The p = ∞ baseline (000 §VI, VII-B): follow a precomputed joint path in the null space.

    :math:`l = \\dot q_{plan}(t) + K_v [q_{plan}(t) - q(t)]`: feed-forward of the path's joint
    velocity plus feedback towards it; N removes the part that would move the hand.

    Attributes:
        path: Object with ``compute_configuration(t)`` and ``compute_velocity(t)`` (duck-typed).
    """

    mode = "path_planning"

    def __init__(self, robot: Robot, parameters: ControllerParameters | None = None,
                 path: ConfigurationPath | None = None) -> None:
        """Build the controller.

        Raises:
            ValueError: Without a path.
        """
        super().__init__(robot, parameters)
        if path is None:
            raise ValueError("path_planning controller needs a path (compute_configuration, compute_velocity)")
        self.path: ConfigurationPath = path

    def compute_redundancy_vector(self, controller_input: ControllerInput) -> tuple[np.ndarray, None]:
        """l from the path at t."""
        t = controller_input.time_s
        configuration = np.asarray(self.path.compute_configuration(t), dtype=float)
        velocity = np.asarray(self.path.compute_velocity(t), dtype=float)
        return velocity + self.redundancy_gain * (configuration - controller_input.q), None


def make_controller(
    mode: str,
    robot: Robot,
    parameters: ControllerParameters | None = None,
    path: ConfigurationPath | None = None,
) -> RedundancyController:
    """Build the controller of a mode.

    Args:
        mode: One of :data:`CONTROLLER_MODES`.
        robot: The manipulator.
        parameters: Gains and options; defaults to ``ControllerParameters()``.
        path: The precomputed path, required by ``path_planning`` (ignored otherwise).

    Raises:
        ValueError: Unknown mode (the message lists the modes) or invalid parameters.
    """
    if mode == "local":
        return LocalController(robot, parameters)
    if mode == "potential":
        return PotentialController(robot, parameters)
    if mode == "single_preview":
        return SinglePreviewController(robot, parameters)
    if mode == "multi_preview":
        return MultiPreviewController(robot, parameters)
    if mode == "predictive1":
        return PredictiveController(robot, parameters, order=1)
    if mode == "predictive2":
        return PredictiveController(robot, parameters, order=2)
    if mode == "path_planning":
        return PathPlanningController(robot, parameters, path=path)
    raise ValueError(f"unknown controller mode {mode!r}; expected one of {', '.join(CONTROLLER_MODES)}")
