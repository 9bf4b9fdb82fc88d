"""Avoidance manipulability (seed 000 §III–V): avoidance matrices, ellipsoids, AMSI.

With the redundancy resolution :math:`\\dot q = J_n^+ \\dot r_d + N l`,
:math:`N = I_n - J_n^+ J_n`, the tip of intermediate link i moves by
:math:`\\Delta^1 \\dot r_i = {}^1M_i\\, l` with the first avoidance matrix
:math:`{}^1M_i = J_i N` (000 eq.5). For :math:`\\|l\\| \\le 1` the reachable avoidance velocities fill
an ellipsoid whose semi-axes are the nonzero singular values of :math:`{}^1M_i` along its left
singular vectors (000 eq.8, 11): complete when the rank equals the workspace dimension, partial
otherwise. AMSI is the weighted sum of the ellipsoid volumes (000 eq.18–21).

Every function takes stacked matrices (leading batch axes), so one implementation serves one
configuration and a whole GA population.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Singular values at or below this (relative to 1, i.e. in m per unit of l) count as zero.
DEFAULT_RANK_TOLERANCE = 1e-9


def unit_ball_volume(rank: int) -> float:
    """Volume :math:`c_r = \\pi^{r/2} / \\Gamma(r/2 + 1)` of the unit r-ball (2, π, 4π/3 for r = 1, 2, 3)."""
    return math.pi ** (rank / 2.0) / math.gamma(rank / 2.0 + 1.0)


def compute_pseudo_inverse(matrices: np.ndarray, relative_tolerance: float = 1e-9) -> np.ndarray:
    """Moore–Penrose pseudo-inverse of stacked matrices (..., r, c) -> (..., c, r)."""
    return np.linalg.pinv(matrices, rtol=relative_tolerance)


def compute_null_space_projector(task_jacobians: np.ndarray) -> np.ndarray:
    """:math:`N = I_n - J_n^+ J_n` (000 eq.2), task_jacobians (..., m, n) -> (..., n, n)."""
    n = task_jacobians.shape[-1]
    return np.eye(n) - compute_pseudo_inverse(task_jacobians) @ task_jacobians


def compute_first_avoidance_matrices(tip_jacobians: np.ndarray, null_projector: np.ndarray) -> np.ndarray:
    """:math:`{}^1M_i = J_i (I_n - J_n^+ J_n)` (000 eq.5).

    Args:
        tip_jacobians: Link-tip Jacobians, shape (..., L, w, n).
        null_projector: N, shape (..., n, n).

    Returns:
        Shape (..., L, w, n).
    """
    return tip_jacobians @ null_projector[..., None, :, :]


def compute_second_avoidance_matrix(
    tip_jacobian: np.ndarray, null_projector: np.ndarray, first_matrix: np.ndarray
) -> np.ndarray:
    """:math:`{}^2M_j = J_j N (I_n - {}^1M_i^+\\, {}^1M_i)` (000 eq.15), once link i used ¹l.

    Args:
        tip_jacobian: :math:`J_j`, shape (..., w, n) (or (..., L, w, n) for several j).
        null_projector: N, shape (..., n, n).
        first_matrix: :math:`{}^1M_i`, shape (..., w, n).
    """
    n = null_projector.shape[-1]
    remaining = np.eye(n) - compute_pseudo_inverse(first_matrix) @ first_matrix
    projector = null_projector @ remaining
    if tip_jacobian.ndim == null_projector.ndim + 1:
        return tip_jacobian @ projector[..., None, :, :]
    return tip_jacobian @ projector


def compute_third_avoidance_matrix(
    tip_jacobian: np.ndarray, null_projector: np.ndarray, first_matrix: np.ndarray, second_matrix: np.ndarray
) -> np.ndarray:
    """:math:`{}^3M_k = J_k N (I - {}^1M_i^+{}^1M_i)(I - {}^2M_j^+{}^2M_j)` (000 eq.17)."""
    n = null_projector.shape[-1]
    identity = np.eye(n)
    first_remaining = identity - compute_pseudo_inverse(first_matrix) @ first_matrix
    second_remaining = identity - compute_pseudo_inverse(second_matrix) @ second_matrix
    projector = null_projector @ first_remaining @ second_remaining
    if tip_jacobian.ndim == null_projector.ndim + 1:
        return tip_jacobian @ projector[..., None, :, :]
    return tip_jacobian @ projector


@dataclass(frozen=True)
class AvoidanceEllipsoid:
    """Avoidance manipulability ellipsoid of one link tip.

    Attributes:
        rank: Rank r of the avoidance matrix.
        semi_axes: The r nonzero singular values, descending, in m per unit ‖l‖.
        axes: Directions of the semi-axes (left singular vectors), shape (w, r).
        volume: :math:`c_r \\prod_k \\sigma_k` (000 eq.18–20): a length for r = 1, an area for
            r = 2, a volume for r = 3; 0 for rank 0 (the tip cannot move without moving the hand).
        complete: True when r equals the workspace dimension (000 "complete" ellipsoid), False for
            a partial ellipsoid (a segment or disc inside the workspace).
    """

    rank: int
    semi_axes: np.ndarray
    axes: np.ndarray
    volume: float
    complete: bool


def compute_ellipsoid(matrix: np.ndarray, rank_tolerance: float = DEFAULT_RANK_TOLERANCE) -> AvoidanceEllipsoid:
    """The ellipsoid :math:`\\Delta^T ({}^1M^+)^T {}^1M^+ \\Delta \\le 1` of one matrix (w, n)."""
    left, singular_values, _ = np.linalg.svd(matrix)
    rank = int(np.count_nonzero(singular_values > rank_tolerance))
    semi_axes = singular_values[:rank].copy()
    volume = unit_ball_volume(rank) * float(np.prod(semi_axes)) if rank > 0 else 0.0
    return AvoidanceEllipsoid(
        rank=rank,
        semi_axes=semi_axes,
        axes=left[:, :rank].copy(),
        volume=volume,
        complete=rank == matrix.shape[0],
    )


def compute_ellipsoid_volumes(
    matrices: np.ndarray,
    rank_tolerance: float = DEFAULT_RANK_TOLERANCE,
    nominal_ranks: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Ranks and volumes of stacked avoidance matrices (..., L, w, n).

    Args:
        matrices: Avoidance matrices.
        rank_tolerance: Singular values at or below this count as zero for ``ranks``.
        nominal_ranks: If given, (L,) the dimension in which each link's volume is measured
            (000 §V-A: for m = 2, V_1 and V_{n-1} are lengths, the others areas). The volume is then
            :math:`c_r \\prod_{k \\le r} \\sigma_k` with r the nominal rank, which goes continuously to
            0 when the actual rank drops. Without it, r is the actual rank, and the volume jumps
            (an area of ≈0 becomes a segment length) exactly at rank-deficient configurations.

    Returns:
        ``(ranks, volumes)``, each of shape (..., L): actual ranks, volumes.
    """
    singular_values = np.linalg.svd(matrices, compute_uv=False)  # (..., min(w, n)), descending
    nonzero = singular_values > rank_tolerance
    ranks = np.count_nonzero(nonzero, axis=-1)
    ball_volumes = np.array([unit_ball_volume(r) for r in range(singular_values.shape[-1] + 1)])
    if nominal_ranks is None:
        products = np.prod(np.where(nonzero, singular_values, 1.0), axis=-1)
        volumes = np.where(ranks > 0, ball_volumes[ranks] * products, 0.0)
        return ranks, volumes
    nominal = np.asarray(nominal_ranks, dtype=int)
    used = np.arange(singular_values.shape[-1]) < nominal[:, None]  # (L, k)
    products = np.prod(np.where(used, singular_values, 1.0), axis=-1)
    volumes = np.where(nominal > 0, ball_volumes[nominal] * products, 0.0)
    return ranks, volumes


def compute_nominal_ranks(matrices: np.ndarray, rank_tolerance: float = DEFAULT_RANK_TOLERANCE) -> np.ndarray:
    """Generic rank of each link's avoidance matrix: the largest rank over a sample of configurations.

    Args:
        matrices: ¹M_i of many configurations, (B, L, w, n).

    Returns:
        (L,) ranks (e.g. 1, 2, ..., 2, 1 for a planar arm; 0, 0, 1, 1, 0, 0 for the PA10 5-D task).
    """
    ranks, _ = compute_ellipsoid_volumes(matrices, rank_tolerance)
    return ranks.max(axis=0)


def compute_amsi(volumes: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """AMSI :math:`{}^1E = \\sum_{i=1}^{n-1} a_i\\, {}^1V_i` (000 eq.21).

    Args:
        volumes: Volumes of the intermediate links, shape (..., n-1).
        weights: :math:`a_i`, shape (n-1,); default 1 (i.e. 1 m⁻¹ for lengths, 1 m⁻² for areas,
            1 m⁻³ for volumes, which makes E unitless as in 000 §V-A).
    """
    if weights is None:
        return np.sum(volumes, axis=-1)
    return volumes @ np.asarray(weights, dtype=float)


def compute_manipulability(task_jacobians: np.ndarray) -> np.ndarray:
    """Yoshikawa manipulability :math:`w = \\sqrt{\\det(J_n J_n^T)}` (002 eq.15), (..., m, n) -> (...)."""
    gram = task_jacobians @ np.swapaxes(task_jacobians, -1, -2)
    return np.sqrt(np.clip(np.linalg.det(gram), 0.0, None))


def intermediate_tip_jacobians(link_point_jacobians: np.ndarray, workspace_dimension: int) -> np.ndarray:
    """Tip Jacobians ``J_i`` of intermediate links i = 1..n-1 from the link-point Jacobians.

    Args:
        link_point_jacobians: Jacobians of ``P[0..n]``, shape (..., n+1, 3, n).
        workspace_dimension: Rows kept (2 planar, 3 spatial).

    Returns:
        Shape (..., n-1, w, n).
    """
    return link_point_jacobians[..., 1:-1, :workspace_dimension, :]
