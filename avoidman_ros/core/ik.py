"""Redundancy parametrisations and closed-form inverse kinematics.

The planner of ALGORITHMS §4 searches the redundancy of the arm for the configuration of highest
AMSIP ("imaginary manipulators"). Searching raw joint angles wastes samples on configurations that
do not reach the hand target, so the search runs over a *redundancy parametrisation*: a continuous
parameter vector plus a discrete branch index, which closed-form inverse kinematics (IK) maps to a
configuration that reaches the target exactly.

Two parametrisations are provided:

* :class:`PlanarRedundancy`: an n-link planar arm; the parameters are the first n − 2 joint angles
  (the seeds' (q1, q2) for n = 4, 000 §VI) and the last two joints come from the 2-link IK, with
  the elbow sign as the branch.
* :class:`Pa10ArmAngleIK`: the PA10-7C S-R-S arm with the 5-D task (hand position + approach);
  the parameter is the arm angle ψ of the elbow on its circle and the branch encodes the signs of
  q2, q4, q6 (ALGORITHMS §7, Shimizu et al., IEEE T-RO 2008). The seeds' (q1, q2) view (002 §VI,
  Fig. 17) is available on top of it.

Everything is batched with a leading batch axis ``B``: the genetic algorithm evaluates 64–256
parameter vectors per control period, so there is no Python loop over the batch. All lengths are in
metres, angles in radians.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple, Union

import numpy as np

from avoidman_ros.core.compiled import kernel
from avoidman_ros.core.robot import Robot, TaskKind

ArrayLike = Union[np.ndarray, Sequence[float], float]

TWO_PI = 2.0 * np.pi

#: Angles within this distance of a joint limit count as inside it (rounding of the closed forms).
LIMIT_TOLERANCE_RAD = 1e-12


@dataclass(frozen=True)
class IKSolution:
    """Result of a batched inverse-kinematics evaluation.

    Attributes:
        configurations: ``(B, n)`` joint angles in rad. Rows where ``reachable`` is True hold the
            exact geometric solution (wrapped into the joint-limit window where possible), even
            when it violates the limits, so callers can measure the violation. Unreachable rows
            hold a finite placeholder (``q_reference`` if given, else zeros); never NaN.
        feasible: ``(B,)`` bool, an exact IK solution exists *and* is within the joint limits.
        reachable: ``(B,)`` bool, a geometric IK solution exists (joint limits ignored).
    """

    configurations: np.ndarray
    feasible: np.ndarray
    reachable: np.ndarray


def wrap_to_pi(angles: ArrayLike) -> np.ndarray:
    r"""Wrap angles to :math:`(-\pi, \pi]`.

    Args:
        angles: Angles in rad, any shape.

    Returns:
        The equivalent angles in :math:`(-\pi, \pi]`, same shape.
    """
    angles = np.asarray(angles, dtype=float)
    wrapped = np.mod(angles + np.pi, TWO_PI) - np.pi
    # np.mod maps +pi to -pi; keep +pi so atan2-style outputs are unchanged by wrapping.
    return np.where(wrapped == -np.pi, np.pi, wrapped)


def wrap_into_limits(
    q: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    anchor: Optional[np.ndarray] = None,
    tolerance: float = LIMIT_TOLERANCE_RAD,
) -> Tuple[np.ndarray, np.ndarray]:
    r"""Choose, per joint, the representative of :math:`q \bmod 2\pi` inside the limits.

    Revolute joints with a range of 2π or more (planar arms, PA10 E2/W2 at ±255°) have several
    equivalent angles inside their window; the one closest to ``anchor`` is taken so that a
    sequence of solutions stays continuous when the previous configuration is the anchor.

    Args:
        q: ``(B, n)`` joint angles in rad.
        lower: ``(n,)`` lower limits in rad.
        upper: ``(n,)`` upper limits in rad.
        anchor: ``(B, n)`` or ``(n,)`` preferred angles in rad; defaults to ``q`` itself, which
            keeps ``q`` whenever it is already inside the limits.
        tolerance: Slack on the limits in rad.

    Returns:
        Tuple ``(q_wrapped, inside)``: ``(B, n)`` angles (unchanged where no representative is
        inside the limits) and ``(B, n)`` bool, a representative is inside the limits.
    """
    q = np.asarray(q, dtype=float)
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    anchor = q if anchor is None else np.broadcast_to(np.asarray(anchor, dtype=float), q.shape)
    span = float(np.max(upper - lower)) if lower.size else 0.0
    k_max = int(np.ceil(span / (2.0 * TWO_PI))) + 1
    shifts = TWO_PI * np.arange(-k_max, k_max + 1, dtype=float)  # (K,)
    # Start from the representative nearest the window centre so that the few shifts cover the
    # whole window whatever the magnitude of q.
    centre = 0.5 * (lower + upper)
    base = q - TWO_PI * np.round((q - centre) / TWO_PI)
    candidates = base[..., None] + shifts  # (B, n, K)
    inside = (candidates >= lower[:, None] - tolerance) & (candidates <= upper[:, None] + tolerance)
    distance = np.where(inside, np.abs(candidates - anchor[..., None]), np.inf)
    best = np.argmin(distance, axis=-1)
    chosen = np.take_along_axis(candidates, best[..., None], axis=-1)[..., 0]
    any_inside = inside.any(axis=-1)
    return np.where(any_inside, chosen, q), any_inside



# ==============================================================================================
# Compiled kernels (core/compiled.py). The transcendental functions (arccos, arctan2) and the
# matrix products stay in numpy: numpy's SIMD arccos / arctan2 and BLAS's fused multiply-adds do
# not round as the scalar libm calls and products of a kernel do, and the planner's results must
# stay bit for bit the same. The kernels take the elementwise arithmetic and the 2π wrapping,
# which are exact replicas of the numpy expressions.
# ==============================================================================================


@kernel
def _any_outside(values: np.ndarray, count: int) -> bool:
    """Whether some of the int ``values`` is outside 0..count−1."""
    for value in values:
        if value < 0 or value >= count:
            return True
    return False


@kernel
def _wrap_angle_to_pi(angle: float) -> float:
    """:func:`wrap_to_pi` of one angle (same operations: mod 2π after +π, then −π; −π → +π)."""
    shifted = angle + np.pi
    # The modulo is the identity on (0, 2π): skip the costly fmod there.
    if not (shifted > 0.0 and shifted < TWO_PI):
        shifted = shifted % TWO_PI
    wrapped = shifted - np.pi
    return np.pi if wrapped == -np.pi else wrapped


@kernel
def _finalise_configurations(
    q_raw: np.ndarray,
    reachable: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    q_reference: np.ndarray,
    has_reference: bool,
    tolerance: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`RedundancyParametrization._finalise` (with :func:`wrap_into_limits`) in one pass.

    Args:
        q_raw: ``(B, n)`` raw joint angles, rad.
        reachable: ``(B,)`` bool, a geometric solution exists.
        lower, upper: ``(n,)`` joint limits, rad.
        q_reference: ``(B, n)`` or ``(1, n)`` (shared) wrapping anchor and placeholder (ignored
            without ``has_reference``: the anchor is then q_raw itself and the placeholder zeros).
        has_reference: Whether ``q_reference`` is given.
        tolerance: Slack on the limits, rad.

    Returns:
        Tuple ``(configurations (B, n), feasible (B,), reachable (B,))`` as in :class:`IKSolution`.
    """
    batch, n = q_raw.shape
    span = np.max(upper - lower) if n else 0.0
    k_max = int(np.ceil(span / (2.0 * TWO_PI))) + 1
    configurations = np.empty((batch, n))
    feasible = np.empty(batch, dtype=np.bool_)
    reachable_out = np.empty(batch, dtype=np.bool_)
    wrapped = np.empty(n)
    shared = q_reference.shape[0] == 1
    for row in range(batch):
        reference_row = 0 if shared else row
        all_inside = True
        all_finite = True
        for joint in range(n):
            q = q_raw[row, joint]
            anchor = q_reference[reference_row, joint] if has_reference else q
            low, high = lower[joint] - tolerance, upper[joint] + tolerance
            # Representative nearest the window centre, then the shifts around it (as numpy).
            centre = 0.5 * (lower[joint] + upper[joint])
            base = q - TWO_PI * np.rint((q - centre) / TWO_PI)
            any_inside = False
            best_distance = 0.0
            best_candidate = q
            for k in range(-k_max, k_max + 1):
                candidate = base + TWO_PI * float(k)
                inside = candidate >= low and candidate <= high
                any_inside = any_inside or inside
                distance = abs(candidate - anchor) if inside else np.inf
                # np.argmin's choice: the first minimum, or the first NaN.
                if k == -k_max or (not np.isnan(best_distance) and (np.isnan(distance) or distance < best_distance)):
                    best_distance, best_candidate = distance, candidate
            wrapped[joint] = best_candidate if any_inside else q
            all_inside = all_inside and any_inside
            all_finite = all_finite and np.isfinite(wrapped[joint])
        row_reachable = reachable[row] and all_finite
        for joint in range(n):
            if row_reachable:
                configurations[row, joint] = wrapped[joint]
            else:
                configurations[row, joint] = q_reference[reference_row, joint] if has_reference else 0.0
        reachable_out[row] = row_reachable
        feasible[row] = row_reachable and all_inside
    return configurations, feasible, reachable_out


@kernel
def _planar_parameters(q: np.ndarray, d: int) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`PlanarRedundancy.compute_parameters`: wrapped first d joints, branch = [q_n < 0]."""
    batch = q.shape[0]
    parameters = np.empty((batch, d))
    branches = np.empty(batch, dtype=np.int64)
    for row in range(batch):
        for k in range(d):
            parameters[row, k] = _wrap_angle_to_pi(q[row, k])
        branches[row] = 1 if _wrap_angle_to_pi(q[row, q.shape[1] - 1]) < 0.0 else 0
    return parameters, branches


@kernel
def _cumulative_angles(parameters: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Absolute link angles :math:`\\phi_k = \\sum_{j \\le k} q_j` (as np.cumsum) and the last one (0 if none)."""
    batch, d = parameters.shape
    phi = np.empty((batch, d))
    phi_last = np.zeros(batch)
    for row in range(batch):
        total = 0.0
        for k in range(d):
            total = parameters[row, k] if k == 0 else total + parameters[row, k]
            phi[row, k] = total
        if d:
            phi_last[row] = total
    return phi, phi_last


@kernel
def _planar_elbow_cosine(
    target: np.ndarray,
    base_x: np.ndarray,
    base_y: np.ndarray,
    branches: np.ndarray,
    squared_a: float,
    squared_b: float,
    denominator: float,
    reach_limit: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """First half of :meth:`PlanarRedundancy.compute_configurations`, up to arccos.

    ``target`` is ``(B, 2)``, or ``(1, 2)`` for one target shared by all rows.

    Returns:
        Tuple ``(r (B, 2) from P_{n−2} to the target, cos q_n clipped to [−1, 1] (B,), reachable
        (B,), sign of q_n (B,))``.
    """
    batch = base_x.shape[0]
    r = np.empty((batch, 2))
    cosine = np.empty(batch)
    reachable = np.empty(batch, dtype=np.bool_)
    sign = np.empty(batch)
    shared = target.shape[0] == 1
    for row in range(batch):
        target_row = 0 if shared else row
        rx = target[target_row, 0] - base_x[row]
        ry = target[target_row, 1] - base_y[row]
        r[row, 0], r[row, 1] = rx, ry
        value = (rx * rx + ry * ry - squared_a - squared_b) / denominator
        reachable[row] = abs(value) <= reach_limit  # False for NaN too
        # np.clip(np.nan_to_num(value), −1, 1): NaN → 0, ±inf → ±1.
        if np.isnan(value):
            value = 0.0
        cosine[row] = -1.0 if value < -1.0 else (1.0 if value > 1.0 else value)
        sign[row] = 1.0 if branches[row] == 0 else -1.0
    return r, cosine, reachable, sign


@kernel
def _planar_configurations(
    parameters: np.ndarray, phi_last: np.ndarray, q_n: np.ndarray, angle_r: np.ndarray, angle_elbow: np.ndarray
) -> np.ndarray:
    """Raw planar configurations: parameters, :math:`q_{n-1} = \\phi_{n-1} - \\phi_{n-2}` wrapped, q_n."""
    batch, d = parameters.shape
    q_raw = np.empty((batch, d + 2))
    for row in range(batch):
        for k in range(d):
            q_raw[row, k] = parameters[row, k]
        q_raw[row, d] = _wrap_angle_to_pi(angle_r[row] - angle_elbow[row] - phi_last[row])
        q_raw[row, d + 1] = q_n[row]
    return q_raw


#: ``q_reference`` argument of :func:`_planar_solutions` without a reference (replaced there).
_NO_REFERENCE = np.zeros((1, 0))


@kernel
def _planar_solutions(
    parameters: np.ndarray,
    phi_last: np.ndarray,
    q_n: np.ndarray,
    angle_r: np.ndarray,
    angle_elbow: np.ndarray,
    reachable: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    q_reference: np.ndarray,
    has_reference: bool,
    tolerance: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_planar_configurations` then :func:`_finalise_configurations`, in one call.

    The GA solves one batch per period; one dispatch instead of two, and no raw array handed
    back to Python in between (the same operations, so the same bits).
    """
    q_raw = _planar_configurations(parameters, phi_last, q_n, angle_r, angle_elbow)
    if not has_reference:
        q_reference = q_raw
    return _finalise_configurations(q_raw, reachable, lower, upper, q_reference, has_reference, tolerance)


class RedundancyParametrization(abc.ABC):
    """Map (continuous redundancy parameters, discrete branch) to configurations reaching a target.

    Attributes:
        nq: Number of joints n.
        parameter_dimension: Number d of continuous redundancy parameters.
        parameter_lower: ``(d,)`` lower search bounds of the parameters.
        parameter_upper: ``(d,)`` upper search bounds of the parameters.
        branch_count: Number of discrete IK branches; branch indices are ``0..branch_count-1``.
        lower_limits_rad: ``(n,)`` joint lower limits in rad.
        upper_limits_rad: ``(n,)`` joint upper limits in rad.
    """

    nq: int
    parameter_dimension: int
    parameter_lower: np.ndarray
    parameter_upper: np.ndarray
    branch_count: int
    lower_limits_rad: np.ndarray
    upper_limits_rad: np.ndarray

    @abc.abstractmethod
    def compute_configurations(
        self,
        target,
        parameters: np.ndarray,
        branches: np.ndarray,
        q_reference: Optional[np.ndarray] = None,
    ) -> IKSolution:
        """Closed-form IK for a batch of (parameters, branch) pairs.

        Args:
            target: Hand task target (see the subclass); a single target or one per batch row.
            parameters: ``(B, d)`` redundancy parameters.
            branches: ``(B,)`` int branch indices (a scalar is broadcast).
            q_reference: ``(n,)`` or ``(B, n)`` reference configuration in rad (typically the
                current one): source of the free angles at singularities, anchor of the 2π
                wrapping and placeholder of unreachable rows. Optional.

        Returns:
            The batched :class:`IKSolution`.
        """

    @abc.abstractmethod
    def compute_parameters(self, q: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Inverse map: configurations to (parameters, branch).

        Args:
            q: ``(B, n)`` joint angles in rad.

        Returns:
            Tuple ``(parameters (B, d), branches (B,) int)`` such that
            :meth:`compute_configurations` with ``q_reference=q`` gives back ``q``.
        """

    def compute_configuration(
        self,
        target,
        parameters: ArrayLike,
        branch: int,
        q_reference: Optional[np.ndarray] = None,
    ) -> Tuple[np.ndarray, bool, bool]:
        """Single-configuration view (B = 1) of :meth:`compute_configurations`.

        Args:
            target: A single hand task target.
            parameters: ``(d,)`` redundancy parameters.
            branch: Branch index.
            q_reference: ``(n,)`` reference configuration in rad, optional.

        Returns:
            Tuple ``(q (n,), feasible, reachable)``.
        """
        parameters = np.asarray(parameters, dtype=float).reshape(1, self.parameter_dimension)
        solution = self.compute_configurations(
            target, parameters, np.array([int(branch)]), q_reference
        )
        return (
            solution.configurations[0],
            bool(solution.feasible[0]),
            bool(solution.reachable[0]),
        )

    @property
    def parameter_joint_indices(self) -> Optional[Tuple[int, ...]]:
        """The joints whose angles are the parameters (0-based), or None if the parameters are not joints.

        A motion between two configurations then moves those parameters by the joints' own
        (unwrapped) difference, the way the arm travels (core/reachability.py).
        """
        return None

    def sample_parameters(
        self, rng: np.random.Generator, count: int
    ) -> Tuple[np.ndarray, np.ndarray]:
        """Draw parameters uniformly within their bounds and branches uniformly.

        Args:
            rng: Random generator.
            count: Batch size B.

        Returns:
            Tuple ``(parameters (B, d), branches (B,) int)``.
        """
        parameters = rng.uniform(
            self.parameter_lower, self.parameter_upper, size=(count, self.parameter_dimension)
        )
        branches = rng.integers(0, self.branch_count, size=count)
        return parameters, branches

    def check_limits(self, q: np.ndarray) -> np.ndarray:
        """Whether configurations are within the joint limits (as given, no wrapping).

        Args:
            q: ``(B, n)`` joint angles in rad.

        Returns:
            ``(B,)`` bool.
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        return np.all(
            (q >= self.lower_limits_rad - LIMIT_TOLERANCE_RAD)
            & (q <= self.upper_limits_rad + LIMIT_TOLERANCE_RAD),
            axis=-1,
        )

    # -- helpers shared by the subclasses ------------------------------------------------------

    def _as_parameter_batch(self, parameters: ArrayLike) -> np.ndarray:
        parameters = np.asarray(parameters, dtype=float)
        if parameters.ndim <= 1:
            # (B,) is a batch of scalars when d = 1, otherwise a single parameter vector.
            if self.parameter_dimension == 1:
                parameters = parameters.reshape(-1, 1)
            else:
                parameters = parameters.reshape(1, self.parameter_dimension)
        if parameters.shape[-1] != self.parameter_dimension:
            raise ValueError(
                f"parameters must have {self.parameter_dimension} columns, got {parameters.shape}"
            )
        return parameters

    def _as_branch_batch(self, branches: ArrayLike, batch: int) -> np.ndarray:
        branches = np.asarray(branches, dtype=int)
        if branches.shape != (batch,):
            branches = np.broadcast_to(branches, (batch,))
        if batch and _any_outside(branches, self.branch_count):  # one compiled pass, not min() and max()
            raise ValueError(f"branch indices must be in 0..{self.branch_count - 1}")
        return branches

    def _as_reference_batch(
        self, q_reference: Optional[np.ndarray], batch: int
    ) -> Optional[np.ndarray]:
        if q_reference is None:
            return None
        return np.broadcast_to(np.asarray(q_reference, dtype=float), (batch, self.nq))

    def _finalise(
        self,
        q_raw: np.ndarray,
        reachable: np.ndarray,
        q_reference: Optional[np.ndarray],
    ) -> IKSolution:
        """Wrap into the limits, check them, and replace unreachable rows by the placeholder.

        :func:`wrap_into_limits` and the placeholder rule in one compiled pass
        (:func:`_finalise_configurations`).
        """
        q_raw = np.ascontiguousarray(q_raw, dtype=float)
        has_reference = q_reference is not None
        configurations, feasible, reachable = _finalise_configurations(
            q_raw,
            np.ascontiguousarray(reachable, dtype=bool),
            self.lower_limits_rad,
            self.upper_limits_rad,
            self._reference_rows(q_reference) if has_reference else q_raw,
            has_reference,
            LIMIT_TOLERANCE_RAD,
        )
        return IKSolution(configurations=configurations, feasible=feasible, reachable=reachable)

    def _reference_rows(self, q_reference: np.ndarray) -> np.ndarray:
        """The IK reference as the ``(B, n)`` or ``(1, n)`` (shared) rows the kernels take.

        A reference broadcast from one row is passed as that row (no B × n copy).
        """
        reference = np.asarray(q_reference, dtype=float)
        if reference.ndim == 2 and reference.shape[0] > 1 and reference.strides[0] == 0:
            reference = reference[:1]
        return np.ascontiguousarray(reference.reshape(-1, self.nq))


def _validate_limits(
    lower: Optional[ArrayLike], upper: Optional[ArrayLike], n: int, default: float
) -> Tuple[np.ndarray, np.ndarray]:
    lower = np.full(n, -default) if lower is None else np.asarray(lower, dtype=float).reshape(n)
    upper = np.full(n, default) if upper is None else np.asarray(upper, dtype=float).reshape(n)
    if np.any(lower > upper):
        raise ValueError("lower limits must not exceed upper limits")
    return lower.copy(), upper.copy()


# ==============================================================================================
# Planar n-link arm
# ==============================================================================================


class PlanarRedundancy(RedundancyParametrization):
    r"""n-link planar arm: first n − 2 joints as parameters, last two from the 2-link IK.

    Joints rotate about z, the base is at the origin, and the absolute angle of link k is
    :math:`\phi_k = \sum_{j \le k} q_j`. The parameters fix the point
    :math:`P_{n-2} = \sum_{k=1}^{n-2} L_k (\cos\phi_k, \sin\phi_k)`, then the two last links solve
    the 2-link problem towards the target :math:`t`, with :math:`r = t - P_{n-2}`:

    .. math::

        \cos q_n = \frac{|r|^2 - L_{n-1}^2 - L_n^2}{2 L_{n-1} L_n}, \quad
        \phi_{n-1} = \operatorname{atan2}(r_y, r_x)
                     - \operatorname{atan2}(L_n \sin q_n, L_{n-1} + L_n \cos q_n),

    and :math:`q_{n-1} = \phi_{n-1} - \phi_{n-2}`.

    Branch 0 is :math:`q_n \ge 0` (elbow of the last two links turning counter-clockwise),
    branch 1 is :math:`q_n \le 0`.

    Attributes:
        link_lengths_m: ``(n,)`` link lengths :math:`L_1..L_n` in m.
        reach_tolerance: Slack on :math:`|\cos q_n| \le 1` so that targets exactly at full
            stretch (rounding) stay reachable; :math:`\cos q_n` is clipped to [−1, 1].
    """

    link_lengths_m: np.ndarray
    reach_tolerance: float

    @property
    def parameter_joint_indices(self) -> Tuple[int, ...]:
        """The parameters are joints 1..n−2 (indices 0..n−3)."""
        return tuple(range(self.nq - 2))

    def __init__(
        self,
        link_lengths_m: ArrayLike,
        lower_limits_rad: Optional[ArrayLike] = None,
        upper_limits_rad: Optional[ArrayLike] = None,
        parameter_lower: Optional[ArrayLike] = None,
        parameter_upper: Optional[ArrayLike] = None,
        reach_tolerance: float = 1e-9,
    ) -> None:
        """Build the parametrisation.

        Args:
            link_lengths_m: Link lengths in m, n ≥ 2 of them.
            lower_limits_rad: ``(n,)`` joint lower limits in rad, default −π.
            upper_limits_rad: ``(n,)`` joint upper limits in rad, default π.
            parameter_lower: ``(n−2,)`` parameter lower bounds in rad, default −π.
            parameter_upper: ``(n−2,)`` parameter upper bounds in rad, default π.
            reach_tolerance: Slack on the 2-link cosine, see the class attributes.
        """
        self.link_lengths_m = np.asarray(link_lengths_m, dtype=float).reshape(-1).copy()
        if self.link_lengths_m.size < 2 or np.any(self.link_lengths_m <= 0.0):
            raise ValueError("need at least two links of positive length")
        self.nq = int(self.link_lengths_m.size)
        self.parameter_dimension = self.nq - 2
        self.branch_count = 2
        self.lower_limits_rad, self.upper_limits_rad = _validate_limits(
            lower_limits_rad, upper_limits_rad, self.nq, np.pi
        )
        self.parameter_lower, self.parameter_upper = _validate_limits(
            parameter_lower, parameter_upper, self.parameter_dimension, np.pi
        )
        self.reach_tolerance = float(reach_tolerance)

    def compute_configurations(
        self,
        target: ArrayLike,
        parameters: np.ndarray,
        branches: np.ndarray,
        q_reference: Optional[np.ndarray] = None,
    ) -> IKSolution:
        """Closed-form IK for a batch of parameter vectors.

        Args:
            target: Hand position ``(2,)`` or one per row ``(B, 2)``, in m.
            parameters: ``(B, n−2)`` first joint angles in rad.
            branches: ``(B,)`` elbow branch of the last two joints (0: q_n ≥ 0, 1: q_n ≤ 0).
            q_reference: ``(n,)`` or ``(B, n)`` reference configuration in rad, optional (2π
                wrapping anchor and placeholder of unreachable rows).

        Returns:
            The batched :class:`IKSolution`.
        """
        parameters = np.ascontiguousarray(self._as_parameter_batch(parameters))
        batch = parameters.shape[0]
        target = np.asarray(target, dtype=float)
        if target.shape not in ((2,), (batch, 2)):
            target = np.broadcast_to(target, (batch, 2))  # raises on a wrong shape
        branches = self._as_branch_batch(branches, batch)
        if q_reference is not None:
            q_reference = np.asarray(q_reference, dtype=float)
            if q_reference.shape not in ((self.nq,), (batch, self.nq)):
                q_reference = self._as_reference_batch(q_reference, batch)  # raises on a wrong shape
        lengths = self.link_lengths_m

        # Tip of link n−2 from the parameters (cumulative angle sums). The products stay numpy
        # (BLAS) calls, and so do arccos and arctan2, see the compiled-kernels note above.
        phi, phi_last = _cumulative_angles(parameters)  # (B, n−2), (B,)
        base_x, base_y = np.cos(phi) @ lengths[:-2], np.sin(phi) @ lengths[:-2]

        # 2-link IK of the last two links towards the target.
        length_a, length_b = lengths[-2], lengths[-1]
        r, cos_qn, reachable, sign = _planar_elbow_cosine(
            np.ascontiguousarray(target.reshape(-1, 2)),
            base_x,
            base_y,
            np.ascontiguousarray(branches, dtype=np.int64),
            length_a**2,
            length_b**2,
            2.0 * length_a * length_b,
            1.0 + self.reach_tolerance,
        )
        q_n = sign * np.arccos(cos_qn)
        angle_elbow = np.arctan2(length_b * np.sin(q_n), length_a + length_b * np.cos(q_n))
        has_reference = q_reference is not None
        configurations, feasible, reachable = _planar_solutions(
            parameters,
            phi_last,
            q_n,
            np.arctan2(r[:, 1], r[:, 0]),
            angle_elbow,
            reachable,
            self.lower_limits_rad,
            self.upper_limits_rad,
            self._reference_rows(q_reference) if has_reference else _NO_REFERENCE,
            has_reference,
            LIMIT_TOLERANCE_RAD,
        )
        return IKSolution(configurations=configurations, feasible=feasible, reachable=reachable)

    def compute_parameters(self, q: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Inverse map: parameters are the first n − 2 joints, the branch is the sign of q_n.

        Args:
            q: ``(B, n)`` joint angles in rad.

        Returns:
            Tuple ``(parameters (B, n−2) wrapped to (−π, π], branches (B,))``; q_n = 0 maps to
            branch 0 (both branches coincide there).
        """
        q = np.ascontiguousarray(np.atleast_2d(np.asarray(q, dtype=float)))
        return _planar_parameters(q, self.parameter_dimension)


# ==============================================================================================
# PA10-7C, S-R-S arm, arm-angle parametrisation (ALGORITHMS §7)
# ==============================================================================================

#: Standard DH offsets d_i of the PA10-7C in m (a_i = 0, no joint offsets), ALGORITHMS §7.
PA10_DH_D_M: Tuple[float, ...] = (0.317, 0.0, 0.450, 0.0, 0.480, 0.0, 0.070)
#: Standard DH twists α_i of the PA10-7C in rad, ALGORITHMS §7.
PA10_DH_ALPHA_RAD: Tuple[float, ...] = (
    -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, np.pi / 2, 0.0,
)
#: Position limits (deg) S1, S2, S3, E1, E2, W1, W2, ALGORITHMS §7.
PA10_LIMITS_DEG: Tuple[float, ...] = (177.0, 94.0, 174.0, 137.0, 255.0, 165.0, 255.0)
#: Default tool length in m along the flange z axis: the seeds' 0.160 m hand = 0.070 + 0.090.
PA10_TOOL_LENGTH_M: float = 0.09


@dataclass(frozen=True)
class Pa10Target:
    """5-D hand task target of the PA10.

    Attributes:
        position_m: ``(3,)`` or ``(B, 3)`` tool centre point position in the base frame, in m.
        approach: ``(3,)`` or ``(B, 3)`` tool approach direction (flange z axis) in the base frame;
            normalised on use.
    """

    position_m: np.ndarray
    approach: np.ndarray


Pa10TargetLike = Union[Pa10Target, Tuple[ArrayLike, ArrayLike], np.ndarray]


def _rz_rx(angle: np.ndarray, alpha: float | np.ndarray) -> np.ndarray:
    r"""Batched :math:`R_z(q) R_x(\alpha)`, ``angle.shape + (3, 3)``: the rotation of DH frames.

    ``alpha`` is a twist in rad, or an array broadcasting against ``angle`` (one twist per row
    of a ``(J, B)`` stack of joint angles).
    """
    c, s = np.cos(angle), np.sin(angle)
    ca, sa = np.cos(alpha), np.sin(alpha)
    # Filled in place: nine nested np.stack calls cost more than the arithmetic.
    rotation = np.empty(np.shape(c) + (3, 3))
    rotation[..., 0, 0], rotation[..., 0, 1], rotation[..., 0, 2] = c, -s * ca, s * sa
    rotation[..., 1, 0], rotation[..., 1, 1], rotation[..., 1, 2] = s, c * ca, -c * sa
    rotation[..., 2, 0], rotation[..., 2, 1], rotation[..., 2, 2] = 0.0, sa, ca
    return rotation


def _solve_spherical_pair(
    direction: np.ndarray,
    sign: np.ndarray,
    k: float,
    free_angle: np.ndarray,
    singular_tolerance: float,
) -> Tuple[np.ndarray, np.ndarray]:
    r"""Solve :math:`R_z(q_a) R_x(\alpha_a) R_z(q_b) R_x(\alpha_b)\,\hat z = v` for a unit v.

    With :math:`\alpha_a = -\alpha_b = \mp\pi/2` (true of the three PA10 pairs) the product is

    .. math::

        v = (k \cos q_a \sin q_b,\; k \sin q_a \sin q_b,\; \cos q_b), \quad k = \sin\alpha_b,

    so :math:`q_b = \operatorname{atan2}(\sigma\rho, v_z)` with
    :math:`\rho = \sqrt{v_x^2 + v_y^2}` and the branch sign :math:`\sigma = \pm 1` (the sign of
    :math:`\sin q_b`), and :math:`q_a = \operatorname{atan2}(k\sigma v_y, k\sigma v_x)`. The other
    branch is :math:`(q_a + \pi, -q_b)`. At :math:`\rho = 0` (:math:`\sin q_b = 0`) q_a is free and
    ``free_angle`` is used.

    Args:
        direction: ``(B, 3)`` unit vector v in the frame before joint a.
        sign: ``(B,)`` branch sign σ of sin q_b.
        k: ``sin α_b`` (±1).
        free_angle: ``(B,)`` value of q_a at the singularity, rad.
        singular_tolerance: ρ below which the pair is treated as singular.

    Returns:
        Tuple ``(q_a, q_b)`` of ``(B,)`` angles in rad, in (−π, π].
    """
    vx, vy, vz = direction[:, 0], direction[:, 1], direction[:, 2]
    rho = np.hypot(vx, vy)
    q_b = np.arctan2(sign * rho, vz)
    q_a = np.arctan2(k * sign * vy, k * sign * vx)
    q_a = np.where(rho < singular_tolerance, free_angle, q_a)
    return q_a, q_b


@kernel
def _nan_to_num(value: float) -> float:
    """``np.nan_to_num`` of one float: NaN → 0, ±inf → ± the largest finite double."""
    if np.isnan(value):
        return 0.0
    if value == np.inf:
        return _LARGEST_DOUBLE
    if value == -np.inf:
        return -_LARGEST_DOUBLE
    return value


_LARGEST_DOUBLE = float(np.finfo(np.float64).max)


@kernel
def _elbow_circle(wrist, shoulder, d3_sq, d5_sq, two_d3_d5, two_d3, reach_limit, singular_tolerance,
                  u, n0, m0, cos_beta, sin_beta, reachable):
    """Elbow circle of each wrist centre: :meth:`Pa10ArmAngleIK._compute_circle_from_wrist_reference`.

    Same operations in the same order as the numpy expressions (norms as ((x² + y²) + z²),
    ``0.0 − x`` where numpy subtracts from a zero component, the cross product as ``np.cross``
    forms it), so the same bits.
    """
    for b in range(wrist.shape[0]):
        sx, sy, sz = wrist[b, 0] - shoulder[0], wrist[b, 1] - shoulder[1], wrist[b, 2] - shoulder[2]
        distance = np.sqrt(sx * sx + sy * sy + sz * sz)
        cos_q4 = (distance * distance - d3_sq - d5_sq) / two_d3_d5
        reachable[b] = abs(cos_q4) <= reach_limit  # False for NaN
        safe = distance > 1e-15
        if safe:
            ux, uy, uz = _nan_to_num(sx / distance), _nan_to_num(sy / distance), _nan_to_num(sz / distance)
        else:
            ux, uy, uz = 0.0, 0.0, 1.0
        u[b, 0], u[b, 1], u[b, 2] = ux, uy, uz
        # Reference n0: +z minus its u component; base x when s–w is vertical.
        zx, zy, zz = 0.0 - uz * ux, 0.0 - uz * uy, 1.0 - uz * uz
        if np.sqrt(zx * zx + zy * zy + zz * zz) < singular_tolerance:
            nx, ny, nz = 1.0 - ux * ux, 0.0 - ux * uy, 0.0 - ux * uz
        else:
            nx, ny, nz = zx, zy, zz
        norm = np.sqrt(nx * nx + ny * ny + nz * nz)
        nx, ny, nz = nx / norm, ny / norm, nz / norm
        n0[b, 0], n0[b, 1], n0[b, 2] = nx, ny, nz
        m0[b, 0] = uy * nz - uz * ny
        m0[b, 1] = uz * nx - ux * nz
        m0[b, 2] = ux * ny - uy * nx
        value = _nan_to_num((d3_sq + distance * distance - d5_sq) / (two_d3 * (distance if safe else 1.0)))
        value = -1.0 if value < -1.0 else (1.0 if value > 1.0 else value)
        cos_beta[b] = value
        sin_beta[b] = np.sqrt(1.0 - value * value)


class Pa10ArmAngleIK(RedundancyParametrization):
    r"""Analytic IK of the PA10-7C S-R-S arm for the 5-D task, parametrised by the arm angle ψ.

    **Kinematics** (standard DH, a = 0, ALGORITHMS §7): frame i from frame i−1 is
    :math:`T_i = R_z(q_i)\,T_z(d_i)\,R_x(\alpha_i)`. With :math:`d_2 = d_4 = d_6 = 0` the shoulder
    :math:`s = (0, 0, d_1)`, elbow :math:`e = s + d_3 z_2` and wrist :math:`w = e + d_5 z_4` are
    the origins of frames 1(=2), 3(=4) and 5(=6). The tool centre point (TCP) is
    :math:`p = w + (d_7 + l_\mathrm{tool})\,a` with the approach :math:`a = z_7 = z_6`.

    **Task.** The target is (p, a). W2 (q7) rotates about a and changes neither p, a nor any link
    position, so it is not a redundancy parameter: it is set to ``q_reference[6]`` when a
    reference is given, else 0.

    **Elbow circle.** :math:`w = p - (d_7 + l_\mathrm{tool})\,a`, :math:`D = |w - s|`,
    :math:`u = (w - s)/D`. The elbow angle follows from the law of cosines (q4 = 0 is the
    straight arm):

    .. math::

        \cos q_4 = \frac{D^2 - d_3^2 - d_5^2}{2 d_3 d_5},

    reachable iff :math:`|d_3 - d_5| \le D \le d_3 + d_5` (up to ``reach_tolerance`` on the
    cosine). The elbow lies on the circle of centre :math:`c = s + d_3 \cos\beta\, u` and radius
    :math:`r = d_3 \sin\beta`, :math:`\cos\beta = (d_3^2 + D^2 - d_5^2)/(2 d_3 D)`.

    **Arm angle ψ** (this module's definition):

    .. math::

        e(\psi) = c + r\,(\cos\psi\, n_0 + \sin\psi\, (u \times n_0)),\qquad
        n_0 = \frac{\hat z - (\hat z\cdot u)\,u}{|\hat z - (\hat z\cdot u)\,u|},

    i.e. ψ = 0 puts the elbow in the vertical plane through s and w, on the +z side of the
    shoulder–wrist line, and ψ grows by the right-hand rule about u (from s towards w). When the
    shoulder–wrist line is vertical (:math:`|\hat z \times u| <` ``singular_tolerance``) the base
    x axis replaces :math:`\hat z` in :math:`n_0`. Any global choice of reference must be
    discontinuous somewhere (hairy-ball theorem): ψ jumps when the wrist passes straight above or
    below the shoulder, so a tracker should re-derive ψ with :meth:`compute_parameters` there.

    **Joint angles.** :math:`z_2 = (e - s)/d_3` gives (q1, q2), :math:`z_4 = (w - e)/d_5`
    expressed in frame 2 gives (q3, q4), and a expressed in frame 4 gives (q5, q6); each pair is
    a spherical-angle map with a ± branch (:func:`_solve_spherical_pair`).

    **Branch index** ``b = 4·[σ2 < 0] + 2·[σ4 < 0] + [σ6 < 0]`` where :math:`\sigma_j` is the sign
    of :math:`\sin q_j` chosen for the pair ending in joint j (so b = 0 is (+, +, +), b = 7 is
    (−, −, −)). Flipping :math:`\sigma_j` maps :math:`(q_{j-1}, q_j)` to
    :math:`(q_{j-1} + \pi, -q_j)`; the eight branches of one ψ have the same link points.

    **Singularities.** sin q2 = 0 (upper arm vertical), sin q4 = 0 (straight arm), sin q6 = 0
    (approach along the forearm) leave q1, q3, q5 respectively free: they are taken from
    ``q_reference`` (else 0). The solution stays exact and finite.

    Attributes:
        d_m: ``(7,)`` DH offsets in m.
        alpha_rad: ``(7,)`` DH twists in rad (fixed to the PA10's).
        tool_length_m: Tool length beyond the flange along z7, in m.
        shoulder_m: ``(3,)`` shoulder centre s in m.
        upper_arm_m: d3 in m.
        forearm_m: d5 in m.
        wrist_to_tcp_m: d7 + tool length in m.
        reach_tolerance: Slack on :math:`|\cos q_4| \le 1`.
        singular_tolerance: Below this, :math:`\sin q_j` (or :math:`|\hat z \times u|`) counts
            as zero; the resulting position error is at most about this value times a link length.
    """

    d_m: np.ndarray
    alpha_rad: np.ndarray
    tool_length_m: float
    shoulder_m: np.ndarray
    upper_arm_m: float
    forearm_m: float
    wrist_to_tcp_m: float
    reach_tolerance: float
    singular_tolerance: float

    def __init__(
        self,
        d_m: Sequence[float] = PA10_DH_D_M,
        tool_length_m: float = PA10_TOOL_LENGTH_M,
        lower_limits_rad: Optional[ArrayLike] = None,
        upper_limits_rad: Optional[ArrayLike] = None,
        reach_tolerance: float = 1e-9,
        singular_tolerance: float = 1e-10,
    ) -> None:
        """Build the IK.

        Args:
            d_m: The seven DH offsets in m; d2, d4, d6 must be 0 (intersecting S and W axes).
            tool_length_m: Tool length along the flange z axis in m.
            lower_limits_rad: ``(7,)`` joint lower limits in rad, default −PA10_LIMITS_DEG.
            upper_limits_rad: ``(7,)`` joint upper limits in rad, default +PA10_LIMITS_DEG.
            reach_tolerance: Slack on the elbow cosine.
            singular_tolerance: Singularity threshold, see the class attributes.
        """
        self.d_m = np.asarray(d_m, dtype=float).reshape(7).copy()
        if np.any(self.d_m[[1, 3, 5]] != 0.0):
            raise ValueError("the S-R-S closed form needs d2 = d4 = d6 = 0")
        if np.any(self.d_m[[2, 4]] <= 0.0):
            raise ValueError("upper arm d3 and forearm d5 must be positive")
        self.alpha_rad = np.asarray(PA10_DH_ALPHA_RAD, dtype=float)
        self.tool_length_m = float(tool_length_m)
        self.nq = 7
        self.parameter_dimension = 1
        self.parameter_lower = np.array([-np.pi])
        self.parameter_upper = np.array([np.pi])
        self.branch_count = 8
        limits = np.deg2rad(np.asarray(PA10_LIMITS_DEG))
        lower = -limits if lower_limits_rad is None else lower_limits_rad
        upper = limits if upper_limits_rad is None else upper_limits_rad
        self.lower_limits_rad, self.upper_limits_rad = _validate_limits(lower, upper, 7, np.pi)
        self.shoulder_m = np.array([0.0, 0.0, self.d_m[0]])
        self.upper_arm_m = float(self.d_m[2])
        self.forearm_m = float(self.d_m[4])
        self.wrist_to_tcp_m = float(self.d_m[6] + self.tool_length_m)
        self.reach_tolerance = float(reach_tolerance)
        self.singular_tolerance = float(singular_tolerance)

    # -- branch encoding -----------------------------------------------------------------------

    @staticmethod
    def encode_branch(signs: np.ndarray) -> np.ndarray:
        """Branch index from sign flags.

        Args:
            signs: ``(B, 3)`` (σ2, σ4, σ6), each ±1 (0 counts as +1).

        Returns:
            ``(B,)`` int, ``4·[σ2 < 0] + 2·[σ4 < 0] + [σ6 < 0]``.
        """
        negative = (np.asarray(signs) < 0).astype(int)
        return 4 * negative[..., 0] + 2 * negative[..., 1] + negative[..., 2]

    @staticmethod
    def decode_branch(branches: np.ndarray) -> np.ndarray:
        """Sign flags from branch indices.

        Args:
            branches: ``(B,)`` int in 0..7.

        Returns:
            ``(B, 3)`` float (σ2, σ4, σ6), each ±1.
        """
        branches = np.asarray(branches, dtype=int)
        bits = np.stack([(branches >> 2) & 1, (branches >> 1) & 1, branches & 1], axis=-1)
        return 1.0 - 2.0 * bits

    # -- forward kinematics (used by compute_parameters) ----------------------------------------

    def compute_frames(self, q: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Batched DH forward kinematics.

        Args:
            q: ``(B, 7)`` joint angles in rad.

        Returns:
            Tuple ``(origins (B, 8, 3), rotations (B, 8, 3, 3))`` of frames 0..7 in the base
            frame, in m.
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        batch = q.shape[0]
        rotation = np.broadcast_to(np.eye(3), (batch, 3, 3))
        origin = np.zeros((batch, 3))
        origins, rotations = [origin], [rotation]
        # The seven joint rotations in one call: (7, B, 3, 3), each [i] contiguous as before.
        joint_rotations = _rz_rx(np.ascontiguousarray(q.T), self.alpha_rad[:, None])
        for i in range(7):
            # T_i = Rz(q_i) Tz(d_i) Rx(α_i): translation d_i along the previous z, then rotate.
            origin = origin + self.d_m[i] * rotation[:, :, 2]
            rotation = rotation @ joint_rotations[i]
            origins.append(origin)
            rotations.append(rotation)
        return np.stack(origins, axis=1), np.stack(rotations, axis=1)

    def compute_link_points(self, q: np.ndarray) -> np.ndarray:
        """Link points P[0..7] in the DESIGN convention, from the DH frames.

        P[i] (i = 0..6) is the origin of DH frame i, on the axis of joint i+1 (P[1] = P[2] = s,
        P[3] = P[4] = e, P[5] = P[6] = w), and P[7] is the TCP.

        Args:
            q: ``(B, 7)`` joint angles in rad.

        Returns:
            ``(B, 8, 3)`` positions in m.
        """
        origins, rotations = self.compute_frames(q)
        points = origins.copy()
        points[:, 7] = origins[:, 7] + self.tool_length_m * rotations[:, 7, :, 2]
        return points

    def compute_hand_poses(self, q: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """TCP position and tool rotation.

        Args:
            q: ``(B, 7)`` joint angles in rad.

        Returns:
            Tuple ``(positions (B, 3) in m, rotations (B, 3, 3))``; the approach is
            ``rotations[:, :, 2]``.
        """
        origins, rotations = self.compute_frames(q)
        rotation = rotations[:, 7]
        return origins[:, 7] + self.tool_length_m * rotation[:, :, 2], rotation

    # -- elbow circle ----------------------------------------------------------------------------

    def _as_target_batch(self, target: Pa10TargetLike, batch: int) -> Tuple[np.ndarray, np.ndarray]:
        if isinstance(target, Pa10Target):
            position, approach = target.position_m, target.approach
        elif isinstance(target, np.ndarray) and target.shape[-1] == 6:
            position, approach = target[..., :3], target[..., 3:]
        else:
            position, approach = target
        position = np.broadcast_to(np.asarray(position, dtype=float), (batch, 3))
        approach = np.broadcast_to(np.asarray(approach, dtype=float), (batch, 3))
        with np.errstate(invalid="ignore", divide="ignore"):
            approach = approach / np.linalg.norm(approach, axis=-1, keepdims=True)
        return position, approach

    @staticmethod
    def _target_batch_size(target: Pa10TargetLike) -> int:
        if isinstance(target, Pa10Target):
            parts = (target.position_m, target.approach)
        elif isinstance(target, np.ndarray) and target.shape[-1] == 6:
            parts = (target[..., :3],)
        else:
            parts = tuple(target)
        sizes = [np.asarray(part).shape[0] for part in parts if np.ndim(part) == 2]
        return max(sizes) if sizes else 1

    def _compute_circle_from_wrist(self, wrist: np.ndarray) -> dict:
        """Elbow circle for a batch of wrist centres (ALGORITHMS §7), compiled.

        :func:`_elbow_circle` repeats the operations of
        :meth:`_compute_circle_from_wrist_reference` in its order (same bits, tests): at one
        configuration (``compute_parameters`` of the arm, every period) the numpy version is
        ~30 array operations, ~55 µs.
        """
        wrist = np.asarray(wrist, dtype=float)
        batch = wrist.shape[0]
        u, n0, m0 = np.empty((batch, 3)), np.empty((batch, 3)), np.empty((batch, 3))
        cos_beta, sin_beta = np.empty(batch), np.empty(batch)
        reachable = np.empty(batch, dtype=np.bool_)
        d3, d5 = self.upper_arm_m, self.forearm_m
        _elbow_circle(
            wrist, self.shoulder_m, d3**2, d5**2, 2.0 * d3 * d5, 2.0 * d3, 1.0 + self.reach_tolerance,
            self.singular_tolerance, u, n0, m0, cos_beta, sin_beta, reachable,
        )
        return {
            "wrist": wrist,
            "u": u,
            "n0": n0,
            "m0": m0,
            "cos_beta": cos_beta,
            "sin_beta": sin_beta,
            "reachable": reachable,
        }

    def _compute_circle_from_wrist_reference(self, wrist: np.ndarray) -> dict:
        """:meth:`_compute_circle_from_wrist` by numpy array operations (the reference)."""
        d3, d5 = self.upper_arm_m, self.forearm_m
        shoulder_to_wrist = wrist - self.shoulder_m
        distance = np.linalg.norm(shoulder_to_wrist, axis=-1)
        cos_q4 = (distance**2 - d3**2 - d5**2) / (2.0 * d3 * d5)
        reachable = np.abs(cos_q4) <= 1.0 + self.reach_tolerance  # False for NaN
        # Guard the direction only where D = 0 (possible only with d3 = d5): any u is valid there.
        safe = distance > 1e-15
        u = np.where(
            safe[:, None],
            shoulder_to_wrist / np.where(safe, distance, 1.0)[:, None],
            np.array([0.0, 0.0, 1.0]),
        )
        u = np.nan_to_num(u)
        # Reference n0: component of +z orthogonal to u; base x when s–w is vertical.
        z_axis = np.array([0.0, 0.0, 1.0])
        x_axis = np.array([1.0, 0.0, 0.0])
        n_from_z = z_axis - u[:, 2:3] * u
        norm_z = np.linalg.norm(n_from_z, axis=-1)
        n_from_x = x_axis - u[:, 0:1] * u
        vertical = norm_z < self.singular_tolerance
        n0 = np.where(vertical[:, None], n_from_x, n_from_z)
        n0 = n0 / np.linalg.norm(n0, axis=-1, keepdims=True)
        m0 = np.cross(u, n0)
        cos_beta = np.clip(
            np.nan_to_num((d3**2 + distance**2 - d5**2) / (2.0 * d3 * np.where(safe, distance, 1.0))),
            -1.0,
            1.0,
        )
        sin_beta = np.sqrt(1.0 - cos_beta**2)
        return {
            "wrist": wrist,
            "u": u,
            "n0": n0,
            "m0": m0,
            "cos_beta": cos_beta,
            "sin_beta": sin_beta,
            "reachable": reachable,
        }

    def compute_elbow_circle(
        self, target: Pa10TargetLike
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Circle on which the elbow lies for a target (e.g. for drawing).

        Args:
            target: :class:`Pa10Target`, ``(position, approach)`` or a ``(..., 6)`` array.

        Returns:
            Tuple ``(centre (B, 3) m, radius (B,) m, n0 (B, 3), m0 (B, 3), reachable (B,))``, with
            ``e(ψ) = centre + radius (cos ψ n0 + sin ψ m0)``.
        """
        batch = self._target_batch_size(target)
        position, approach = self._as_target_batch(target, batch)
        circle = self._compute_circle_from_wrist(position - self.wrist_to_tcp_m * approach)
        centre = self.shoulder_m + self.upper_arm_m * circle["cos_beta"][:, None] * circle["u"]
        radius = self.upper_arm_m * circle["sin_beta"]
        return centre, radius, circle["n0"], circle["m0"], circle["reachable"]

    # -- IK ----------------------------------------------------------------------------------------

    def _solve(
        self,
        approach: np.ndarray,
        circle: dict,
        psi: np.ndarray,
        branches: np.ndarray,
        q_reference: Optional[np.ndarray],
    ) -> np.ndarray:
        """Raw joint angles (no limit handling) for a batch; rows follow ``psi``."""
        batch = psi.shape[0]
        signs = self.decode_branch(branches)
        free = np.zeros((batch, 7)) if q_reference is None else q_reference
        d3 = self.upper_arm_m
        # Elbow on the circle (ALGORITHMS §7): e − s = d3 (cos β u + sin β (cos ψ n0 + sin ψ m0)).
        radial = np.cos(psi)[:, None] * circle["n0"] + np.sin(psi)[:, None] * circle["m0"]
        z2 = circle["cos_beta"][:, None] * circle["u"] + circle["sin_beta"][:, None] * radial
        elbow = self.shoulder_m + d3 * z2
        forearm = circle["wrist"] - elbow
        z4 = forearm / np.linalg.norm(forearm, axis=-1, keepdims=True)

        # (q1, q2): z2 = Rz(q1) Rx(−π/2) Rz(q2) Rx(π/2) ẑ = (c1 s2, s1 s2, c2), k = sin α2 = +1.
        q1, q2 = _solve_spherical_pair(z2, signs[:, 0], 1.0, free[:, 0], self.singular_tolerance)
        pair = _rz_rx(np.stack([q1, q2]), self.alpha_rad[0:2, None])  # both rotations in one call
        rotation_2 = pair[0] @ pair[1]
        # (q3, q4): z4 in frame 2 = Rz(q3) Rx(π/2) Rz(q4) Rx(−π/2) ẑ = (−c3 s4, −s3 s4, c4).
        z4_in_2 = np.einsum("bji,bj->bi", rotation_2, z4)
        q3, q4 = _solve_spherical_pair(
            z4_in_2, signs[:, 1], -1.0, free[:, 2], self.singular_tolerance
        )
        pair = _rz_rx(np.stack([q3, q4]), self.alpha_rad[2:4, None])
        rotation_4 = rotation_2 @ pair[0] @ pair[1]
        # (q5, q6): a in frame 4 = Rz(q5) Rx(−π/2) Rz(q6) Rx(π/2) ẑ = (c5 s6, s5 s6, c6).
        approach_in_4 = np.einsum("bji,bj->bi", rotation_4, approach)
        q5, q6 = _solve_spherical_pair(
            approach_in_4, signs[:, 2], 1.0, free[:, 4], self.singular_tolerance
        )
        # W2 does not affect the 5-D task nor any link point: keep the reference (or 0).
        q7 = free[:, 6]
        return np.stack([q1, q2, q3, q4, q5, q6, q7], axis=-1)

    def compute_configurations(
        self,
        target: Pa10TargetLike,
        parameters: np.ndarray,
        branches: np.ndarray,
        q_reference: Optional[np.ndarray] = None,
    ) -> IKSolution:
        """Closed-form IK for a batch of (ψ, branch).

        Args:
            target: :class:`Pa10Target`, ``(position (3,)|(B,3) m, approach (3,)|(B,3))`` or a
                ``(6,)``/``(B, 6)`` array (position then approach, as ``Robot.compute_task_value``).
            parameters: ``(B, 1)`` (or ``(B,)``) arm angles ψ in rad.
            branches: ``(B,)`` branch indices 0..7 (see the class docstring).
            q_reference: ``(7,)`` or ``(B, 7)`` reference configuration in rad: free angles at
                singularities, q7, 2π-wrapping anchor, placeholder of unreachable rows. Optional.

        Returns:
            The batched :class:`IKSolution`.
        """
        psi = self._as_parameter_batch(parameters)[:, 0]
        batch = max(psi.shape[0], self._target_batch_size(target))
        psi = np.broadcast_to(psi, (batch,))
        branches = self._as_branch_batch(branches, batch)
        q_reference = self._as_reference_batch(q_reference, batch)
        position, approach = self._as_target_batch(target, batch)
        circle = self._compute_circle_from_wrist(position - self.wrist_to_tcp_m * approach)
        with np.errstate(invalid="ignore", divide="ignore"):
            q_raw = self._solve(approach, circle, psi, branches, q_reference)
        return self._finalise(q_raw, circle["reachable"], q_reference)

    def compute_parameters(self, q: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        r"""Arm angle and branch of configurations.

        :math:`\psi = \operatorname{atan2}((e - s)\cdot m_0, (e - s)\cdot n_0)` with the circle
        frame of the configuration's own wrist, and :math:`\sigma_j = \operatorname{sign}
        \sin q_j` (0 counts as +).

        Args:
            q: ``(B, 7)`` joint angles in rad.

        Returns:
            Tuple ``(psi (B, 1) in [−π, π], branches (B,))``.
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        points = self.compute_link_points(q)
        circle = self._compute_circle_from_wrist(points[:, 5])
        elbow_offset = points[:, 3] - self.shoulder_m
        psi = np.arctan2(
            np.sum(elbow_offset * circle["m0"], axis=-1),
            np.sum(elbow_offset * circle["n0"], axis=-1),
        )
        signs = np.where(np.sin(q[:, [1, 3, 5]]) < 0.0, -1.0, 1.0)
        return psi[:, None], self.encode_branch(signs)

    # -- the seeds' (q1, q2) view (002 §VI, Fig. 17) ---------------------------------------------

    def compute_q1_q2(
        self,
        target: Pa10TargetLike,
        psi: np.ndarray,
        branches: np.ndarray,
        q_reference: Optional[np.ndarray] = None,
    ) -> np.ndarray:
        """Map (ψ, branch) to the seeds' redundancy coordinates (q1, q2).

        Args:
            target: Hand target, as in :meth:`compute_configurations`.
            psi: ``(B,)`` arm angles in rad.
            branches: ``(B,)`` branch indices.
            q_reference: Optional reference configuration, as in :meth:`compute_configurations`.

        Returns:
            ``(B, 2)`` (q1, q2) in rad; unreachable rows hold the placeholder's first two joints.
        """
        solution = self.compute_configurations(target, psi, branches, q_reference)
        return solution.configurations[:, :2].copy()

    def compute_configurations_from_q1_q2(
        self,
        target: Pa10TargetLike,
        q1q2: np.ndarray,
        tolerance_m: float = 0.005,
        q_reference: Optional[np.ndarray] = None,
    ) -> IKSolution:
        r"""IK from the seeds' parameters (q1, q2) (002 §VI).

        (q1, q2) fix the elbow :math:`e = s + d_3 z_2(q_1, q_2)`; an exact solution needs
        :math:`|w - e| = d_5`, a curve in the (q1, q2) plane (the "circles" of 002 Fig. 17). A
        point is accepted when :math:`\big||w - e| - d_5\big| \le` ``tolerance_m``. The returned
        configuration is the exact one whose elbow is the point of the elbow circle closest to e
        (so q1, q2 move by up to about tolerance / d3 rad), with σ2 chosen so that (q1, q2) stay
        closest to the input and (σ4, σ6) the best of the four: feasible first, then closest to
        ``q_reference`` if given, else largest normalised joint-limit margin.

        The default 5 mm tolerance is about half the elbow displacement of a 1° step in q1 or q2
        (d3 · 1° ≈ 7.9 mm), so a 1° grid of the (q1, q2) map shows the feasible curves unbroken.

        Args:
            target: Hand target, as in :meth:`compute_configurations` (one target, or one per row).
            q1q2: ``(B, 2)`` joint angles q1, q2 in rad.
            tolerance_m: Acceptance band on the forearm length in m.
            q_reference: ``(7,)`` or ``(B, 7)`` optional reference configuration.

        Returns:
            :class:`IKSolution`; ``reachable`` is True when the wrist is reachable *and* the point is
            within the band, ``feasible`` additionally requires the joint limits. Rows with a
            reachable wrist hold the snapped configuration even outside the band.
        """
        q1q2 = np.atleast_2d(np.asarray(q1q2, dtype=float))
        batch = max(q1q2.shape[0], self._target_batch_size(target))
        q1q2 = np.broadcast_to(q1q2, (batch, 2))
        q_reference = self._as_reference_batch(q_reference, batch)
        position, approach = self._as_target_batch(target, batch)
        circle = self._compute_circle_from_wrist(position - self.wrist_to_tcp_m * approach)

        q1, q2 = q1q2[:, 0], q1q2[:, 1]
        z2 = np.stack([np.cos(q1) * np.sin(q2), np.sin(q1) * np.sin(q2), np.cos(q2)], axis=-1)
        elbow = self.shoulder_m + self.upper_arm_m * z2
        forearm_error = np.abs(np.linalg.norm(circle["wrist"] - elbow, axis=-1) - self.forearm_m)
        # Closest circle point: same azimuth about u as the given elbow.
        offset = elbow - self.shoulder_m
        psi = np.arctan2(
            np.sum(offset * circle["m0"], axis=-1), np.sum(offset * circle["n0"], axis=-1)
        )

        # Evaluate all 8 branches at once: rows (b, k) -> b * 8 + k.
        count = self.branch_count
        all_branches = np.tile(np.arange(count), batch)
        repeat = lambda array: np.repeat(array, count, axis=0)  # noqa: E731
        circle_all = {key: repeat(value) for key, value in circle.items()}
        reference_all = None if q_reference is None else repeat(q_reference)
        with np.errstate(invalid="ignore", divide="ignore"):
            q_raw = self._solve(
                repeat(approach), circle_all, repeat(psi), all_branches, reference_all
            )
        solution = self._finalise(q_raw, circle_all["reachable"], reference_all)
        q_all = solution.configurations.reshape(batch, count, 7)
        feasible_all = solution.feasible.reshape(batch, count)

        # σ2 group: (q1, q2) closest to the input (σ4, σ6 do not change q1, q2).
        distance_q12 = np.linalg.norm(
            wrap_to_pi(q_all[:, :, :2] - q1q2[:, None, :]), axis=-1
        )  # (B, 8)
        group_distance = np.stack(
            [distance_q12[:, :4].min(axis=-1), distance_q12[:, 4:].min(axis=-1)], axis=-1
        )
        in_group = (np.arange(count)[None, :] >= 4) == (
            group_distance[:, 1] < group_distance[:, 0]
        )[:, None]
        if q_reference is not None:
            distance = np.linalg.norm(
                wrap_to_pi(q_all[:, :, :6] - q_reference[:, None, :6]), axis=-1
            )
            secondary = distance / (1.0 + distance)
        else:
            span = self.upper_limits_rad - self.lower_limits_rad
            margin = np.minimum(
                q_all - self.lower_limits_rad, self.upper_limits_rad - q_all
            ) / span
            secondary = np.clip(0.5 - margin.min(axis=-1), 0.0, 0.999)
        score = np.where(in_group, 0.0, 4.0) + np.where(feasible_all, 0.0, 2.0) + secondary
        best = np.argmin(score, axis=-1)
        rows = np.arange(batch)
        within = forearm_error <= tolerance_m
        reachable = circle["reachable"] & within
        return IKSolution(
            configurations=np.ascontiguousarray(q_all[rows, best]),
            feasible=feasible_all[rows, best] & within,
            reachable=reachable,
        )


def make_redundancy_parametrization(robot: Robot) -> RedundancyParametrization:
    """The default redundancy parametrisation of a registered robot (core/ik.py).

    Planar arms: :class:`PlanarRedundancy` with the robot's link lengths and joint limits (the
    seeds' (q1, q2) for n = 4, 000 §VI). PA10: :class:`Pa10ArmAngleIK` with the robot's limits and
    tool length (ψ and 8 branches, ALGORITHMS §7).

    Args:
        robot: A robot from :func:`~avoidman_ros.core.robots.load_robot`.

    Returns:
        The parametrisation.
    """
    if robot.task_kind is TaskKind.PLANAR_POSITION:
        return PlanarRedundancy(robot.link_lengths_m, robot.lower_limits_rad, robot.upper_limits_rad)
    # |P[7] − P[6]| = d7 + tool length (DESIGN.md link-point convention).
    tool_length_m = float(robot.link_lengths_m[-1] - PA10_DH_D_M[6])
    return Pa10ArmAngleIK(
        tool_length_m=tool_length_m,
        lower_limits_rad=robot.lower_limits_rad,
        upper_limits_rad=robot.upper_limits_rad,
    )
