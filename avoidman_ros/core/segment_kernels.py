"""Compiled closest approach of many segments to many primitives, in one call.

:class:`~avoidman_ros.core.geometry.ObstacleSet` evaluates every link segment of a GA
population (3 × 64 configurations × links) against every primitive each control period. The
numpy kernels of :mod:`avoidman_ros.core.geometry` (each primitive's ``_segment_kernel``) stay
the reference: these compiled kernels follow them operation for operation, per (segment,
primitive) pair, and the tests check both agree to 1e-12 m (and with coal).

Primitives are packed once (:func:`pack_primitives`) into a type code and a row of 18 floats:

============  ===============================================================================
type          row layout
============  ===============================================================================
sphere (0)    centre [0:3], radius [3]
box (1)       centre [0:3], rotation row-major [3:12], half extents [12:15]
cylinder (2)  centre [0:3], rotation row-major [3:12], radius [12], half length [13]
capsule (3)   axis start [0:3], axis end [3:6], radius [6]
half-space(4) unit normal [0:3], offset [3]
============  ===============================================================================

Link capsules (:func:`compute_capsule_clearances`) take one segment per link, optionally
shortened at its far end (the hand link's tip allowance): the one geometry path of the
simulator's collision check, the truth monitor and the potential. Where a bare segment reaches
a primitive, the part of it inside (:func:`_inside_interval`) is returned as well, and
:func:`~avoidman_ros.core.obstacle_objects.compute_object_row` turns the per-primitive results
into the clearance of each link to each object.
"""

from __future__ import annotations

import math

import numpy as np

from avoidman_ros.core.compiled import kernel

SPHERE, BOX, CYLINDER, CAPSULE, HALF_SPACE = 0, 1, 2, 3, 4
#: Length of a packed primitive row.
ROW_LENGTH = 18

# Same constants as geometry.py (imported there from here would create a cycle of meaning:
# geometry owns the definitions, these mirror them and a test checks they are equal).
_TINY = 1e-300
_TOUCH_TOLERANCE_M = 1e-12
BISECTION_ITERATIONS = 8
RIM_NEWTON_STEPS = 4


@kernel
def _normalize(vx, vy, vz, fx, fy, fz):
    """Unit vector along v; the fallback f (already unit) where v vanishes."""
    norm = math.sqrt(vx * vx + vy * vy + vz * vz)
    if norm > _TINY:
        return vx / norm, vy / norm, vz / norm
    return fx, fy, fz


@kernel
def _any_perpendicular(vx, vy, vz):
    """A unit vector perpendicular to v (+z where v is zero), as geometry._any_perpendicular."""
    ax, ay, az = -abs(vx), -abs(vy), -abs(vz)
    # Cross with the world axis least aligned with v (argmax of −|v|, lowest index on ties).
    if ax >= ay and ax >= az:
        return _normalize(0.0, vz, -vy, 0.0, 0.0, 1.0)  # v × e_x
    if ay >= az:
        return _normalize(-vz, 0.0, vx, 0.0, 0.0, 1.0)  # v × e_y
    return _normalize(vy, -vx, 0.0, 0.0, 0.0, 1.0)  # v × e_z


@kernel
def _closest_fraction(sx, sy, sz, dx, dy, dz, px, py, pz):
    length_sq = dx * dx + dy * dy + dz * dz
    t = ((px - sx) * dx + (py - sy) * dy + (pz - sz) * dz) / length_sq if length_sq > 0.0 else 0.0
    return min(max(t, 0.0), 1.0)


@kernel
def _sphere(sx, sy, sz, dx, dy, dz, row):
    cx, cy, cz, radius = row[0], row[1], row[2], row[3]
    t = _closest_fraction(sx, sy, sz, dx, dy, dz, cx, cy, cz)
    ox, oy, oz = sx + t * dx - cx, sy + t * dy - cy, sz + t * dz - cz
    sd = math.sqrt(ox * ox + oy * oy + oz * oz) - radius
    # Segment through the centre: moving sideways is the fastest way out.
    fx, fy, fz = _any_perpendicular(dx, dy, dz)
    gx, gy, gz = _normalize(ox, oy, oz, fx, fy, fz)
    return sd, t, gx, gy, gz


@kernel
def _to_local(sx, sy, sz, dx, dy, dz, row):
    """Start relative to the centre, and the direction, in the frame whose axes are R's columns."""
    px, py, pz = sx - row[0], sy - row[1], sz - row[2]
    return (
        px * row[3] + py * row[6] + pz * row[9],
        px * row[4] + py * row[7] + pz * row[10],
        px * row[5] + py * row[8] + pz * row[11],
        dx * row[3] + dy * row[6] + dz * row[9],
        dx * row[4] + dy * row[7] + dz * row[10],
        dx * row[5] + dy * row[8] + dz * row[11],
    )


@kernel
def _to_world(row, gx, gy, gz):
    return (
        row[3] * gx + row[4] * gy + row[5] * gz,
        row[6] * gx + row[7] * gy + row[8] * gz,
        row[9] * gx + row[10] * gy + row[11] * gz,
    )


# The box kernels keep their (3,) and (8,) vectors in one work array at fixed offsets instead of
# slicing it: each array view costs numba a reference-count update (~10 ns, as much as the
# arithmetic of a whole axis).
_A, _D, _H, _KNOTS, _SLOPES = 0, 3, 6, 9, 17


@kernel
def _box_slope(t, w):
    """F'(t)/2 = Σ_i (p_i − clip(p_i, −h_i, h_i)) d_i, summed in axis order as the numpy path does."""
    total = 0.0
    for i in range(3):
        p = w[_A + i] + t * w[_D + i]
        outside = (p - min(max(p, -w[_H + i]), w[_H + i])) * w[_D + i]
        total = outside if i == 0 else total + outside
    return total


@kernel
def _box_excess_max(t, w):
    return max(max(abs(w[_A] + t * w[_D]) - w[_H], abs(w[_A + 1] + t * w[_D + 1]) - w[_H + 1]),
               abs(w[_A + 2] + t * w[_D + 2]) - w[_H + 2])


@kernel
def _box_sd_at(t, w):
    e0, e1, e2 = (abs(w[_A] + t * w[_D]) - w[_H], abs(w[_A + 1] + t * w[_D + 1]) - w[_H + 1],
                  abs(w[_A + 2] + t * w[_D + 2]) - w[_H + 2])
    o0, o1, o2 = max(e0, 0.0), max(e1, 0.0), max(e2, 0.0)
    return math.sqrt(o0 * o0 + o1 * o1 + o2 * o2) + min(max(max(e0, e1), e2), 0.0)


@kernel
def _box_fraction(w):
    """geometry._box_segment_fraction_scalar, compiled (the method is in _box_segment_fraction).

    ``w`` holds the box-frame start, direction and half extents at _A, _D, _H, and work space.
    """
    if w[_D] == 0.0 and w[_D + 1] == 0.0 and w[_D + 2] == 0.0:
        return 0.0
    w[_KNOTS] = 0.0
    w[_KNOTS + 1] = 1.0
    for i in range(3):
        a, d, h = w[_A + i], w[_D + i], w[_H + i]
        w[_KNOTS + 2 + i] = min(max((h - a) / d, 0.0), 1.0) if d != 0.0 else 0.0
        w[_KNOTS + 5 + i] = min(max((-h - a) / d, 0.0), 1.0) if d != 0.0 else 0.0
    # Insertion sort: numba's ndarray.sort costs ~0.8 µs for 8 values, this ~20 ns.
    for k in range(1, 8):
        value = w[_KNOTS + k]
        j = k - 1
        while j >= 0 and w[_KNOTS + j] > value:
            w[_KNOTS + j + 1] = w[_KNOTS + j]
            j -= 1
        w[_KNOTS + j + 1] = value
    rising = 0
    for k in range(8):
        slope = _box_slope(w[_KNOTS + k], w)
        w[_SLOPES + k] = slope
        if slope < 0.0:
            rising += 1
    upper, lower = min(rising, 7), max(rising - 1, 0)
    s_lo, s_hi = w[_SLOPES + lower], w[_SLOPES + upper]
    t_lo, t_hi = w[_KNOTS + lower], w[_KNOTS + upper]
    jump = s_hi - s_lo
    fraction = min(max(-s_lo / (jump if jump > 0.0 else np.inf), 0.0), 1.0)
    t = t_lo + (t_hi - t_lo) * fraction
    gap_sq = 0.0
    for i in range(3):
        q = w[_A + i] + t * w[_D + i]
        gap = q - min(max(q, -w[_H + i]), w[_H + i])
        gap_sq = gap * gap if i == 0 else gap_sq + gap * gap
    if gap_sq > _TOUCH_TOLERANCE_M * _TOUCH_TOLERANCE_M:
        return t
    # The segment touches or enters the box: also the minimiser of max_i(|a_i + t d_i| − h_i).
    best, best_value = 0.0, np.inf
    for c in range(11):
        if c < 2:
            candidate = float(c)
        else:
            i, j = (c - 2) // 3, (c - 2) % 3
            rise = (1.0 if w[_D + i] >= 0.0 else -1.0) * w[_A + i] - w[_H + i]
            fall = -(1.0 if w[_D + j] >= 0.0 else -1.0) * w[_A + j] - w[_H + j]
            denominator = abs(w[_D + i]) + abs(w[_D + j])
            candidate = min(max((fall - rise) / denominator if denominator > 0.0 else 0.0, 0.0), 1.0)
        value = _box_excess_max(candidate, w)
        if value < best_value:
            best, best_value = candidate, value
    return best if _box_sd_at(best, w) < _box_sd_at(t, w) else t


@kernel
def _box(sx, sy, sz, dx, dy, dz, row, w):
    w[_A], w[_A + 1], w[_A + 2], w[_D], w[_D + 1], w[_D + 2] = _to_local(sx, sy, sz, dx, dy, dz, row)
    w[_H], w[_H + 1], w[_H + 2] = row[12], row[13], row[14]
    t = _box_fraction(w)
    x, y, z = w[_A] + t * w[_D], w[_A + 1] + t * w[_D + 1], w[_A + 2] + t * w[_D + 2]
    e0, e1, e2 = abs(x) - row[12], abs(y) - row[13], abs(z) - row[14]
    o0, o1, o2 = max(e0, 0.0), max(e1, 0.0), max(e2, 0.0)
    outside_norm = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
    largest = max(max(e0, e1), e2)
    sd = outside_norm + min(largest, 0.0)
    sign_x, sign_y, sign_z = (1.0 if x >= 0.0 else -1.0), (1.0 if y >= 0.0 else -1.0), (1.0 if z >= 0.0 else -1.0)
    if largest > 0.0:
        gx, gy, gz = sign_x * o0 / outside_norm, sign_y * o1 / outside_norm, sign_z * o2 / outside_norm
    elif e0 >= e1 and e0 >= e2:  # inside (and on the surface): the nearest face's normal
        gx, gy, gz = sign_x, 0.0, 0.0
    elif e1 >= e2:
        gx, gy, gz = 0.0, sign_y, 0.0
    else:
        gx, gy, gz = 0.0, 0.0, sign_z
    wx, wy, wz = _to_world(row, gx, gy, gz)
    return sd, t, wx, wy, wz


@kernel
def _cylinder_sd_local(x, y, z, radius, half_length):
    radial_excess = math.sqrt(x * x + y * y) - radius
    axial_excess = abs(z) - half_length
    return math.hypot(max(radial_excess, 0.0), max(axial_excess, 0.0)) + min(max(radial_excess, axial_excess), 0.0)


@kernel
def _cylinder_slope(t, ad, dd, aa, az, dz, radius, half_length):
    # With ρ(t)² = |a_xy|² + 2t a_xy·d_xy + t²|d_xy|², the radial rate is (a_xy·d_xy + t|d_xy|²)/ρ.
    radial_dot = ad + t * dd
    rho = math.sqrt(max(aa + t * (ad + radial_dot), 0.0))
    z = az + t * dz
    radial_excess = rho - radius
    axial_excess = abs(z) - half_length
    axial_rate = dz if z >= 0.0 else -dz
    if max(radial_excess, axial_excess) > 0.0:
        return max(radial_excess, 0.0) * (radial_dot / max(rho, _TINY)) + max(axial_excess, 0.0) * axial_rate
    # Inside only the sign matters, and radial_dot has the radial rate's sign.
    return radial_dot if radial_excess >= axial_excess else axial_rate


@kernel
def _cylinder_fraction(ax, ay, az, dx, dy, dz, radius, half_length, candidates):
    # candidates: (8,) work space
    """geometry._cylinder_segment_fraction for one segment (the method is in its docstrings)."""
    dd = dx * dx + dy * dy
    ad = ax * dx + ay * dy
    aa = ax * ax + ay * ay
    t_side = min(max(-ad / (dd if dd > 0.0 else np.inf), 0.0), 1.0)
    rho_side_sq = aa + t_side * (2.0 * ad + t_side * dd)
    if abs(az) <= half_length and abs(az + dz) <= half_length and rho_side_sq > radius * radius:
        return t_side
    slope_0 = _cylinder_slope(0.0, ad, dd, aa, az, dz, radius, half_length)
    slope_1 = _cylinder_slope(1.0, ad, dd, aa, az, dz, radius, half_length)
    lo, width = 0.0, 1.0
    for _ in range(BISECTION_ITERATIONS):
        width *= 0.5
        if _cylinder_slope(lo + width, ad, dd, aa, az, dz, radius, half_length) < 0.0:
            lo += width
    if slope_0 >= 0.0:
        lo, hi = 0.0, 0.0
    elif slope_1 <= 0.0:
        lo, hi = 1.0, 1.0
    else:
        hi = lo + width
    t_bisect = 0.5 * (lo + hi)
    # Newton on the squared distance to the nearer rim circle, rim side fixed at the bracket.
    z_side = 1.0 if az + t_bisect * dz >= 0.0 else -1.0
    t_rim = t_bisect
    for _ in range(RIM_NEWTON_STEPS):
        radial_dot = ad + t_rim * dd
        rho = max(math.sqrt(max(aa + t_rim * (ad + radial_dot), 0.0)), _TINY)
        rho_rate = radial_dot / rho
        rho_curvature = max(dd - rho_rate * rho_rate, 0.0) / rho
        radial_excess = rho - radius
        axial_excess = z_side * (az + t_rim * dz) - half_length
        g_rate = radial_excess * rho_rate + axial_excess * z_side * dz
        g_curvature = rho_rate * rho_rate + radial_excess * rho_curvature + dz * dz
        step = g_rate / g_curvature if g_curvature > 0.0 else 0.0
        t_rim = min(max(t_rim - step, lo), hi)
    candidates[0] = t_bisect
    candidates[1] = t_rim
    candidates[2] = -ad / dd if dd > 0.0 else 0.0
    candidates[3] = -az / dz if dz != 0.0 else 0.0
    # ρ(t) = r + σ(a_z + t d_z) − h, squared: α t² + 2β t + γ = 0 per σ, roots q/α and γ/q.
    for s in range(2):
        sigma = 1.0 if s == 0 else -1.0
        c = radius - half_length + sigma * az
        m = sigma * dz
        alpha = dd - m * m
        beta = ad - c * m
        gamma = aa - c * c
        disc = math.sqrt(max(beta * beta - alpha * gamma, 0.0))
        q = -(beta + (disc if beta >= 0.0 else -disc))
        candidates[4 + 2 * s] = q / alpha if alpha != 0.0 else 0.0
        candidates[5 + 2 * s] = gamma / q if q != 0.0 else 0.0
    best, best_sd = 0.0, np.inf
    for k in range(8):
        candidate = min(max(candidates[k], 0.0), 1.0)
        sd = _cylinder_sd_local(ax + candidate * dx, ay + candidate * dy, az + candidate * dz, radius, half_length)
        # Bisection result first: it wins ties, so t* = 0 for zero-length segments.
        if sd < best_sd:
            best, best_sd = candidate, sd
    return best


@kernel
def _cylinder(sx, sy, sz, dx, dy, dz, row, scratch):
    ax, ay, az, ux, uy, uz = _to_local(sx, sy, sz, dx, dy, dz, row)
    radius, half_length = row[12], row[13]
    t = _cylinder_fraction(ax, ay, az, ux, uy, uz, radius, half_length, scratch)
    x, y, z = ax + t * ux, ay + t * uy, az + t * uz
    rho = math.hypot(x, y)
    radial_excess = rho - radius
    axial_excess = abs(z) - half_length
    out_r, out_z = max(radial_excess, 0.0), max(axial_excess, 0.0)
    outside_norm = math.hypot(out_r, out_z)
    sd = outside_norm + min(max(radial_excess, axial_excess), 0.0)
    # On the axis every radial direction is a subgradient; the local x axis is one.
    e_x, e_y = (1.0, 0.0) if rho <= _TINY else (x / rho, y / rho)
    if outside_norm > 0.0:
        weight_rho, weight_z = out_r / outside_norm, out_z / outside_norm
    elif radial_excess >= axial_excess:  # inside: the nearer face's normal
        weight_rho, weight_z = 1.0, 0.0
    else:
        weight_rho, weight_z = 0.0, 1.0
    wx, wy, wz = _to_world(row, weight_rho * e_x, weight_rho * e_y, weight_z * (1.0 if z >= 0.0 else -1.0))
    return sd, t, wx, wy, wz


@kernel
def _capsule(sx, sy, sz, dx, dy, dz, row):
    """Segment–segment closest points: the best of five candidates (geometry.Capsule._segment_kernel)."""
    px, py, pz = row[0], row[1], row[2]
    ex, ey, ez = row[3] - px, row[4] - py, row[5] - pz
    rx, ry, rz = sx - px, sy - py, sz - pz
    aa = dx * dx + dy * dy + dz * dz
    ee = ex * ex + ey * ey + ez * ez
    ae = dx * ex + dy * ey + dz * ez
    ar = dx * rx + dy * ry + dz * rz
    er = ex * rx + ey * ry + ez * rz
    denom = aa * ee - ae * ae
    best_s, best_t, best_sq = 0.0, 0.0, np.inf
    # Query endpoints first so that ties (e.g. zero-length segments) give t* = 0.
    for k in range(5):
        if k == 0:
            s, t = 0.0, _closest_fraction(px, py, pz, ex, ey, ez, sx, sy, sz)
        elif k == 1:
            s, t = 1.0, _closest_fraction(px, py, pz, ex, ey, ez, sx + dx, sy + dy, sz + dz)
        elif k == 2:
            s, t = _closest_fraction(sx, sy, sz, dx, dy, dz, px, py, pz), 0.0
        elif k == 3:
            s, t = _closest_fraction(sx, sy, sz, dx, dy, dz, row[3], row[4], row[5]), 1.0
        else:
            s = min(max((ae * er - ar * ee) / denom if denom > 0.0 else 0.0, 0.0), 1.0)
            t = min(max((aa * er - ae * ar) / denom if denom > 0.0 else 0.0, 0.0), 1.0)
        gx = (sx + s * dx) - (px + t * ex)
        gy = (sy + s * dy) - (py + t * ey)
        gz = (sz + s * dz) - (pz + t * ez)
        squared = gx * gx + gy * gy + gz * gz
        if squared < best_sq:
            best_s, best_t, best_sq = s, t, squared
    ox = (sx + best_s * dx) - (px + best_t * ex)
    oy = (sy + best_s * dy) - (py + best_t * ey)
    oz = (sz + best_s * dz) - (pz + best_t * ez)
    sd = math.sqrt(ox * ox + oy * oy + oz * oz) - row[6]
    # Crossing the axis: leave perpendicular to both segments, else to whichever exists.
    if ee > 0.0:
        fx, fy, fz = _any_perpendicular(ex, ey, ez)
    else:
        fx, fy, fz = _any_perpendicular(dx, dy, dz)
    fx, fy, fz = _normalize(dy * ez - dz * ey, dz * ex - dx * ez, dx * ey - dy * ex, fx, fy, fz)
    gx, gy, gz = _normalize(ox, oy, oz, fx, fy, fz)
    return sd, best_s, gx, gy, gz


@kernel
def _half_space(sx, sy, sz, dx, dy, dz, row):
    # sd is linear in t, so the minimum is at an endpoint (t = 0 on ties).
    nx, ny, nz, offset = row[0], row[1], row[2], row[3]
    sd_start = sx * nx + sy * ny + sz * nz - offset
    sd_end = (sx + dx) * nx + (sy + dy) * ny + (sz + dz) * nz - offset
    t = 1.0 if sd_end < sd_start else 0.0
    return min(sd_start, sd_end), t, nx, ny, nz


@kernel
def _slab_lower_bound(sx, sy, sz, dx, dy, dz, row, hx, hy, hz):
    """Lower bound of the distance of a segment to the oriented box (centre, R, h) of ``row``.

    Along each box axis the gap between the segment's projection and the box's extent is a
    lower bound; the largest of the three is returned.
    """
    ax, ay, az, ux, uy, uz = _to_local(sx, sy, sz, dx, dy, dz, row)
    bound = -np.inf
    for a, u, h in ((ax, ux, hx), (ay, uy, hy), (az, uz, hz)):
        low, high = min(a, a + u), max(a, a + u)
        bound = max(bound, max(low - h, -h - high))
    return bound


@kernel
def _beyond_cutoff(sx, sy, sz, dx, dy, dz, kind, row, cutoff_m):
    """Whether a (segment, box or cylinder) pair is provably farther than a finite ``cutoff_m``.

    The slab bound of :func:`compute_segment_distances`; False for the other types and for an
    infinite cutoff. Small, so it inlines: the pruned pairs never call the large kernels.
    """
    if not (cutoff_m < np.inf) or not (kind == BOX or kind == CYLINDER):
        return False
    if kind == BOX:
        bound = _slab_lower_bound(sx, sy, sz, dx, dy, dz, row, row[12], row[13], row[14])
    else:
        bound = _slab_lower_bound(sx, sy, sz, dx, dy, dz, row, row[12], row[12], row[13])
    return bound > cutoff_m


@kernel
def _quadratic_interval(alpha, beta, gamma):
    """The t with α t² + 2β t + γ ≤ 0 (α ≥ 0) as ``(lo, hi)``; empty is ``(+inf, −inf)``."""
    if alpha <= 0.0:  # then β = 0 for the callers (a direction with no component)
        return (-np.inf, np.inf) if gamma <= 0.0 else (np.inf, -np.inf)
    discriminant = beta * beta - alpha * gamma
    if discriminant < 0.0:
        return np.inf, -np.inf
    root = math.sqrt(discriminant)
    return (-beta - root) / alpha, (-beta + root) / alpha


@kernel
def _slab_interval(a, d, h):
    """The t with |a + t d| ≤ h as ``(lo, hi)``; empty is ``(+inf, −inf)``."""
    if d == 0.0:
        return (-np.inf, np.inf) if abs(a) <= h else (np.inf, -np.inf)
    first, second = (-h - a) / d, (h - a) / d
    return min(first, second), max(first, second)


@kernel
def _inside_interval(sx, sy, sz, dx, dy, dz, kind, row):
    """Fractions t ∈ [0, 1] of the segment ``s + t d`` inside one packed primitive (closed sets).

    The primitives are convex, so the part of a segment inside is one interval: slabs for a
    box (each local axis), a quadratic for a sphere, radial quadratic ∩ axial slab for a
    cylinder, the union of the two end balls and the radial ∩ axial part for a capsule, a
    linear inequality for a half-space.

    Returns:
        ``(lo, hi)`` clipped to [0, 1], with lo > hi when the segment stays outside.
    """
    lo, hi = 0.0, 1.0
    if kind == SPHERE:
        px, py, pz = sx - row[0], sy - row[1], sz - row[2]
        first, last = _quadratic_interval(dx * dx + dy * dy + dz * dz, px * dx + py * dy + pz * dz,
                                          px * px + py * py + pz * pz - row[3] * row[3])
        lo, hi = max(lo, first), min(hi, last)
    elif kind == BOX:
        ax, ay, az, ux, uy, uz = _to_local(sx, sy, sz, dx, dy, dz, row)
        for a, u, h in ((ax, ux, row[12]), (ay, uy, row[13]), (az, uz, row[14])):
            first, last = _slab_interval(a, u, h)
            lo, hi = max(lo, first), min(hi, last)
    elif kind == CYLINDER:
        ax, ay, az, ux, uy, uz = _to_local(sx, sy, sz, dx, dy, dz, row)
        radius = row[12]
        first, last = _quadratic_interval(ux * ux + uy * uy, ax * ux + ay * uy, ax * ax + ay * ay - radius * radius)
        lo, hi = max(lo, first), min(hi, last)
        first, last = _slab_interval(az, uz, row[13])
        lo, hi = max(lo, first), min(hi, last)
    elif kind == CAPSULE:
        radius = row[6]
        ex, ey, ez = row[3] - row[0], row[4] - row[1], row[5] - row[2]
        px, py, pz = sx - row[0], sy - row[1], sz - row[2]
        qx, qy, qz = sx - row[3], sy - row[4], sz - row[5]
        dd = dx * dx + dy * dy + dz * dz
        union_lo, union_hi = np.inf, -np.inf
        for c in range(3):
            if c == 0:  # ball at the axis start
                first, last = _quadratic_interval(dd, px * dx + py * dy + pz * dz,
                                                  px * px + py * py + pz * pz - radius * radius)
            elif c == 1:  # ball at the axis end
                first, last = _quadratic_interval(dd, qx * dx + qy * dy + qz * dz,
                                                  qx * qx + qy * qy + qz * qz - radius * radius)
            else:  # within the radius of the axis line and between the end planes
                ee = ex * ex + ey * ey + ez * ez
                if not ee > 0.0:
                    continue
                pe, de = (px * ex + py * ey + pz * ez) / ee, (dx * ex + dy * ey + dz * ez) / ee
                rx, ry, rz = px - pe * ex, py - pe * ey, pz - pe * ez
                vx, vy, vz = dx - de * ex, dy - de * ey, dz - de * ez
                first, last = _quadratic_interval(vx * vx + vy * vy + vz * vz, rx * vx + ry * vy + rz * vz,
                                                  rx * rx + ry * ry + rz * rz - radius * radius)
                axial_lo, axial_hi = _slab_interval(pe - 0.5, de, 0.5)
                first, last = max(first, axial_lo), min(last, axial_hi)
            first, last = max(first, 0.0), min(last, 1.0)
            if first <= last:
                union_lo, union_hi = min(union_lo, first), max(union_hi, last)
        lo, hi = union_lo, union_hi
    else:  # half-space n·x ≤ offset
        start = sx * row[0] + sy * row[1] + sz * row[2] - row[3]
        end = (sx + dx) * row[0] + (sy + dy) * row[1] + (sz + dz) * row[2] - row[3]
        if start > 0.0 and end > 0.0:
            return np.inf, -np.inf
        if start > 0.0:
            lo = start / (start - end)
        elif end > 0.0:
            hi = start / (start - end)
    if not lo <= hi:
        return np.inf, -np.inf
    return lo, hi


@kernel
def _pair_distance(sx, sy, sz, dx, dy, dz, kind, row, scratch):
    """Closest approach of one segment to one packed primitive: ``(sd, t, gx, gy, gz)``."""
    if kind == BOX:
        return _box(sx, sy, sz, dx, dy, dz, row, scratch)
    if kind == SPHERE:
        return _sphere(sx, sy, sz, dx, dy, dz, row)
    if kind == CYLINDER:
        return _cylinder(sx, sy, sz, dx, dy, dz, row, scratch)
    if kind == CAPSULE:
        return _capsule(sx, sy, sz, dx, dy, dz, row)
    return _half_space(sx, sy, sz, dx, dy, dz, row)


@kernel
def compute_segment_distances(starts, directions, kinds, rows, signed_distance, fraction, point, gradient,
                              cutoff_m=np.inf):
    """Closest approach of segments ``start + t·direction`` (t ∈ [0, 1]) to every packed primitive.

    Args:
        starts: Segment starts in m, (N, 3).
        directions: Segment end minus start in m, (N, 3).
        kinds: Primitive type codes, (K,).
        rows: Packed primitive parameters, (K, 18).
        signed_distance: Output, signed distance of the bare segment in m, (N, K).
        fraction: Output, fraction t of the closest point along the segment, (N, K).
        point: Output, closest point ``start + t·direction`` in m, (N, K, 3).
        gradient: Output, unit ∂sd/∂x at that point, (N, K, 3).
        cutoff_m: Pairs (segment, box or cylinder) whose slab lower bound (:func:`_slab_lower_bound`
            of the box or of the cylinder's bounding box) exceeds this are not computed: they get
            distance +inf, fraction 0, point = start and gradient 0. Spheres, capsules and
            half-spaces are always exact (their kernels cost less than the bound).
    """
    scratch = np.empty(25)  # work space of the box and cylinder kernels (no allocation per pair)
    for k in range(kinds.shape[0]):
        kind = kinds[k]
        row = rows[k]
        for n in range(starts.shape[0]):
            sx, sy, sz = starts[n, 0], starts[n, 1], starts[n, 2]
            dx, dy, dz = directions[n, 0], directions[n, 1], directions[n, 2]
            if _beyond_cutoff(sx, sy, sz, dx, dy, dz, kind, row, cutoff_m):
                signed_distance[n, k] = np.inf
                fraction[n, k] = 0.0
                for i in range(3):
                    point[n, k, i] = starts[n, i]
                    gradient[n, k, i] = 0.0
                continue
            sd, t, gx, gy, gz = _pair_distance(sx, sy, sz, dx, dy, dz, kind, row, scratch)
            signed_distance[n, k] = sd
            fraction[n, k] = t
            point[n, k, 0] = sx + t * dx
            point[n, k, 1] = sy + t * dy
            point[n, k, 2] = sz + t * dz
            gradient[n, k, 0] = gx
            gradient[n, k, 1] = gy
            gradient[n, k, 2] = gz


@kernel
def compute_capsule_clearances(origins, hand_position, link_indices, end_fractions, kinds, rows, radius_m, cutoff_m,
                               clearance, fraction, gradient, inside, link_length):
    """Clearances of link capsules ``P[i-1]–P[i]`` straight from a chain state, in one call.

    Link l's segment may be shortened at its far end: it runs from ``P[i-1]`` to
    ``P[i-1] + e_l (P[i] − P[i-1])`` with ``e_l = end_fractions[l]`` (the tip allowance of the
    hand link, :attr:`~avoidman_ros.core.robot.Robot.checked_link_end_fractions`); e_l = 1 is the
    whole link with the same bits as without shortening. The output fraction is measured along
    the whole link (``e_l`` times the fraction along the shortened segment), so the closest point
    is ``P[i-1] + t (P[i] − P[i-1])`` and moves with :math:`(1-t) J_{P[i-1]} + t J_{P[i]}`.

    What :func:`~avoidman_ros.core.potential.compute_link_clearances` does with
    ``link_points_m``, ``_as_segment`` and :func:`compute_segment_distances` (same operations, so
    the same bits), without the intermediate arrays: ``P[i]`` is joint origin i for i < n and
    the hand for i = n.

    Args:
        origins: Joint origins in m, (B, n, 3).
        hand_position: Hand positions in m, (B, 3).
        link_indices: 1-based links, (L,).
        end_fractions: Kept fraction of each link from ``P[i-1]``, in (0, 1], (L,).
        kinds: Primitive type codes, (K,).
        rows: Packed primitive parameters, (K, 18).
        radius_m: Capsule radius subtracted from the bare segment's distance, m.
        cutoff_m: Slab cutoff of the bare segment (:func:`compute_segment_distances`), m.
        clearance: Output ρ in m, (B, L, K).
        fraction: Output t, (B, L, K).
        gradient: Output unit ∂ρ/∂x, (B, L, K, 3).
        inside: Output, for pairs whose bare segment reaches the primitive (signed distance ≤ 0),
            the whole-link fractions ``(t_in, t_out)`` of the part inside
            (:func:`_inside_interval`); ``(+inf, −inf)`` for the others, (B, L, K, 2).
        link_length: Output ``|P[i] − P[i-1]|`` of each link (not shortened), m, (B, L).
    """
    scratch = np.empty(25)  # work space of the box and cylinder kernels (no allocation per pair)
    joints = origins.shape[1]
    # Primitive outermost, its row taken once: a view per pair (``rows[k]`` in the inner loop)
    # costs a reference count update each, about as much as the pruned pairs themselves. The
    # segment of a link is read inline (here and in planner._transition_clearances): a shared
    # helper returning the six floats measured 3× slower (11 → 35 µs for the GA's batch).
    for b in range(clearance.shape[0]):
        for l in range(link_indices.shape[0]):
            link = link_indices[l]
            if link < joints:
                ex, ey, ez = origins[b, link, 0], origins[b, link, 1], origins[b, link, 2]
            else:
                ex, ey, ez = hand_position[b, 0], hand_position[b, 1], hand_position[b, 2]
            ex, ey, ez = ex - origins[b, link - 1, 0], ey - origins[b, link - 1, 1], ez - origins[b, link - 1, 2]
            link_length[b, l] = math.sqrt(ex * ex + ey * ey + ez * ez)
    for k in range(kinds.shape[0]):
        kind = kinds[k]
        row = rows[k]
        for b in range(clearance.shape[0]):
            for l in range(link_indices.shape[0]):
                link = link_indices[l]
                sx, sy, sz = origins[b, link - 1, 0], origins[b, link - 1, 1], origins[b, link - 1, 2]
                if link < joints:
                    ex, ey, ez = origins[b, link, 0], origins[b, link, 1], origins[b, link, 2]
                else:
                    ex, ey, ez = hand_position[b, 0], hand_position[b, 1], hand_position[b, 2]
                inside[b, l, k, 0] = np.inf
                inside[b, l, k, 1] = -np.inf
                kept = end_fractions[l]
                dx, dy, dz = (ex - sx) * kept, (ey - sy) * kept, (ez - sz) * kept
                if _beyond_cutoff(sx, sy, sz, dx, dy, dz, kind, row, cutoff_m):
                    clearance[b, l, k] = np.inf - radius_m
                    fraction[b, l, k] = 0.0
                    gradient[b, l, k, 0] = gradient[b, l, k, 1] = gradient[b, l, k, 2] = 0.0
                    continue
                sd, t, gx, gy, gz = _pair_distance(sx, sy, sz, dx, dy, dz, kind, row, scratch)
                clearance[b, l, k] = sd - radius_m
                fraction[b, l, k] = t * kept
                if sd <= 0.0:  # the bare segment reaches inside: how much of it (per-object depth)
                    first, last = _inside_interval(sx, sy, sz, dx, dy, dz, kind, row)
                    if first <= last:
                        inside[b, l, k, 0] = first * kept
                        inside[b, l, k, 1] = last * kept
                gradient[b, l, k, 0] = gx
                gradient[b, l, k, 1] = gy
                gradient[b, l, k, 2] = gz

