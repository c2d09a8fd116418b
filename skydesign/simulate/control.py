"""The terms of the velocity command (docs/flight-control.md), vectorised over UAVs and pairs.

All feedback acts on the filtered position ``xi = p + v / l``. The avoidance and curb terms are
the barrier form of the note::

    V(x) = k sigma(x; r_in, r_a) / D(x),   D(x) = (1 + eps) x - r_in s(x / r_in, eps_s)
    -V'(x) = -k (sigma' D - sigma D') / D**2,   D'(x) = (1 + eps) - s'(x / r_in)

with ``r_in = 2 r_s`` between UAVs and ``r_in = r_s`` at walls. ``-V'(x) >= 0`` for every ``x > 0``
(``sigma' <= 0`` and ``D' >= eps > 0``), so the term always pushes *away*; `barrier_push` returns it
normalised by ``(r_a - r_in)**2`` so that a gain in m/s sets its size at every scale.

The barrier on ``xi`` keeps the filtered positions ``2 r_s`` apart; the vehicles lag them by
``v / l``, so `lag_barrier` adds the same barrier on the true positions, in the innermost part of
the band, wherever the lag brings them closer than the filtered ones.
"""

from __future__ import annotations

import numpy as np

#: Norms are floored at this (metres) before dividing.
NORM_FLOOR_M = 1e-9
#: The barrier push is capped here (dimensionless, before the gain): far beyond any saturation.
PUSH_CAP = 1e12


def dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of (N, 3) arrays, evaluated as ``(a0 b0 + a1 b1) + a2 b2``.

    Spelled out (not ``einsum``, whose summation order depends on numpy's build) so that the
    compiled kernel (`skydesign.simulate.kernel`) can repeat every operation in the same order and
    give the same numbers bit for bit.
    """
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def sat(u: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """Norm saturation row by row: ``u`` if ``|u| <= limit`` else ``limit u / |u|`` (keeps direction)."""
    norm = np.sqrt(dot3(u, u))
    scale = np.minimum(1.0, limit / np.maximum(norm, NORM_FLOOR_M))
    return u * scale[:, None]


def bump(x: np.ndarray, d1: float, d2: float) -> tuple[np.ndarray, np.ndarray]:
    """Smoothstep bump sigma(x; d1, d2) and its derivative: 1 below d1, 0 above d2."""
    tau = np.clip((x - d1) / (d2 - d1), 0.0, 1.0)
    sigma = (2.0 * tau - 3.0) * tau * tau + 1.0
    dsigma = 6.0 * tau * (tau - 1.0) / (d2 - d1)
    return sigma, dsigma


def smooth_min1(x: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """``s(x, eps)``: min(x, 1) with a C1 circular fillet of radius eps at the corner, and ``s'``.

    The fillet circle is tangent to ``y = x`` at ``x1 = 1 - eps (1 - 1/sqrt 2)`` and to ``y = 1`` at
    ``x2 = 1 + (sqrt 2 - 1) eps``; its centre is ``(1 + (sqrt 2 - 1) eps, 1 - eps)``.
    """
    r2 = np.sqrt(2.0)
    x1 = 1.0 - eps * (1.0 - 1.0 / r2)
    x2 = 1.0 + (r2 - 1.0) * eps
    cx, cy = x2, 1.0 - eps
    s = np.where(x <= x1, x, 1.0)
    ds = np.where(x <= x1, 1.0, 0.0)
    mid = (x > x1) & (x < x2)
    if np.any(mid):
        dx = x[mid] - cx
        root = np.sqrt(np.maximum(eps * eps - dx * dx, 0.0))
        s[mid] = cy + root
        ds[mid] = np.clip(-dx / np.maximum(root, 1e-300), 0.0, 1.0)
    return s, ds


def barrier_push(x: np.ndarray, r_in: float, r_a: float, eps: float = 1e-6, eps_s: float = 1e-6) -> np.ndarray:
    """``-V'(x) (r_a - r_in)**2 / k >= 0``: the size of the barrier's push away at distance ``x``.

    Zero for ``x >= r_a``; grows without bound as ``x -> 0`` (capped at `PUSH_CAP`); a distance at or
    below zero (already through a wall) gets the cap, never a push the wrong way.
    """
    x = np.clip(x, NORM_FLOOR_M, r_a)
    sigma, dsigma = bump(x, r_in, r_a)
    s, ds = smooth_min1(x / r_in, eps_s)
    D = np.maximum((1.0 + eps) * x - r_in * s, 1e-300)
    dD = (1.0 + eps) - ds  # chain rule: d/dx [r_in s(x / r_in)] = s'(x / r_in)
    w = r_a - r_in
    push = -(dsigma * D - sigma * dD) / (D * D) * (w * w)
    return np.minimum(push, PUSH_CAP)


def _unit(diff: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Unit vectors of pair differences (length x); coincident points get +x rather than a NaN."""
    unit = diff / np.maximum(x, NORM_FLOOR_M)[:, None]
    unit[x < NORM_FLOOR_M] = (1.0, 0.0, 0.0)
    return unit


def _add_pairs(out: np.ndarray, I: np.ndarray, J: np.ndarray, vi: np.ndarray, vj: np.ndarray) -> np.ndarray:
    """Add the pair terms ``vi`` (on I) and ``vj`` (on J) to the rows of ``out`` in pair order (pair 0's
    I term, its J term, pair 1's I term, ...), the order the compiled kernel sums them in; ``out``."""
    np.add.at(out, np.column_stack([I, J]).ravel(), np.stack([vi, vj], axis=1).reshape(-1, 3))
    return out


def avoidance(xi: np.ndarray, I: np.ndarray, J: np.ndarray, weight_i: np.ndarray, weight_j: np.ndarray,
              r_s: float, r_a: float, near_i: np.ndarray | None = None, near_j: np.ndarray | None = None,
              r_near: float | None = None, t: np.ndarray | None = None, n_right: np.ndarray | None = None,
              side_share: float = 0.0, out: np.ndarray | None = None) -> np.ndarray:
    """Avoidance velocity terms (N, 3) from candidate pairs ``(I, J)``, added to ``out`` (default zeros)
    in pair order and returned.

    ``u_i = sum_j w_ij push(x_ij) (xi_i - xi_j) / x_ij``; ``weight_i`` (per pair) is the gain of
    UAV ``I`` in m/s, zero where ``I`` does not yield to ``J`` (higher priority) or either is gone.
    ``near_i``/``near_j`` (optional) are gains of a second, shorter barrier with outer edge
    ``r_near < r_a``: a UAV with right of way keeps only that one, so it reacts later than the UAV
    that yields but still never lets the protected discs meet.
    With the UAVs' directions of travel ``t`` and right normals ``n_right`` (N, 3), each UAV also
    steers sideways by ``side_share * push * w * cos``, to its left when the other is straight ahead
    (``cos = 1``) and to its right when it is straight behind: right-hand traffic passes on the
    left, and the share vanishes side by side (so no switching of sides). Without it a faster UAV
    straight behind a slower one only queues (the push is collinear with the lane).
    Coincident filtered positions get a fixed direction (+x for ``I``) rather than a NaN.
    """
    out = np.zeros((len(xi), 3)) if out is None else out
    if len(I) == 0:
        return out
    diff = np.take(xi, I, axis=0) - np.take(xi, J, axis=0)
    x = np.sqrt(dot3(diff, diff))
    near = x < r_a
    if not np.any(near):
        return out
    I, J, diff, x = I[near], J[near], diff[near], x[near]
    push = barrier_push(x, 2.0 * r_s, r_a)
    ci = push * weight_i[near]
    cj = push * weight_j[near]
    if near_i is not None:
        assert near_j is not None and r_near is not None, "near_i, near_j and r_near come together"
        push2 = barrier_push(x, 2.0 * r_s, r_near)
        ci = ci + push2 * near_i[near]
        cj = cj + push2 * near_j[near]
    unit = _unit(diff, x)
    vi = ci[:, None] * unit
    vj = -cj[:, None] * unit
    if t is not None and side_share:
        assert n_right is not None, "the side share needs the right normals"
        # unit points from J to I: J is ahead of I where unit . t_I < 0
        cos_i = -dot3(unit, np.take(t, I, axis=0))
        cos_j = dot3(unit, np.take(t, J, axis=0))
        vi -= (side_share * ci * cos_i)[:, None] * np.take(n_right, I, axis=0)
        vj -= (side_share * cj * cos_j)[:, None] * np.take(n_right, J, axis=0)
    return _add_pairs(out, I, J, vi, vj)


def lag_barrier(p: np.ndarray, xi: np.ndarray, I: np.ndarray, J: np.ndarray, weight_i: np.ndarray,
                weight_j: np.ndarray, r_s: float, r_near: float, out: np.ndarray | None = None) -> np.ndarray:
    """The barrier on true positions where the vehicle lag brings them closer than the filtered ones.

    The avoidance barrier acts on ``xi`` and keeps ``|xi_i - xi_j| >= 2 r_s``, but the vehicles are
    at ``p = xi - v / l``: ``p_i - p_j = xi_i - xi_j - (v_i - v_j) / l``, up to ``2 v_max / l`` (4 m
    at 10 m/s and ``l = 5``) closer than the filtered positions, four times the band
    ``r_a - 2 r_s``. Measured on hub6x3: collisions at 1.95-1.99 m between UAVs whose filtered
    positions never came within 2.45 m (relative speeds of 10-11 m/s, UAVs crossing at a rotary
    or converging on a waypoint). The term, for pairs ``(I, J)`` listed on true positions, is::

        u_i = w_ij max(0, push(|p_ij|) - push(|xi_ij|)) (p_i - p_j) / |p_ij|

    with ``push`` the barrier of `barrier_push` over the inner band ``2 r_s .. r_near``. It is zero
    where the true positions are at least as far apart as the filtered ones (the ``xi`` barrier then
    binds), so it changes nothing in steady lanes or while closing in; it is continuous, and grows
    without bound as ``|p_ij| -> 2 r_s`` while ``|xi_ij|`` stays above, so the true positions are
    kept apart too. It is mutual (weights are the UAVs' gains whatever their priorities): a safety
    barrier, not a yielding rule. The terms are added to ``out`` (default zeros) in pair order.
    """
    out = np.zeros((len(p), 3)) if out is None else out
    if len(I) == 0:
        return out
    dp = np.take(p, I, axis=0) - np.take(p, J, axis=0)
    xp = np.sqrt(dot3(dp, dp))
    near = xp < r_near
    if not np.any(near):
        return out
    dx = np.take(xi, I, axis=0) - np.take(xi, J, axis=0)
    xx = np.sqrt(dot3(dx, dx))
    I, J, dp, xp, xx = I[near], J[near], dp[near], xp[near], xx[near]
    push = barrier_push(xp, 2.0 * r_s, r_near) - barrier_push(xx, 2.0 * r_s, r_near)
    hot = push > 0.0
    if not np.any(hot):
        return out
    I, J, dp, xp, push = I[hot], J[hot], dp[hot], xp[hot], push[hot]
    ci = push * weight_i[near][hot]
    cj = push * weight_j[near][hot]
    unit = _unit(dp, xp)
    return _add_pairs(out, I, J, ci[:, None] * unit, -cj[:, None] * unit)


def curb_terms(rel: np.ndarray, n: np.ndarray, b: np.ndarray, lat_lo: np.ndarray, lat_hi: np.ndarray,
               b_lo: np.ndarray, b_hi: np.ndarray, gain_mps: np.ndarray, r_s: float, r_a: float,
               rate_per_s: float = np.inf) -> np.ndarray:
    """Curb, floor and ceiling repulsion (N, 3) of a carriageway: ``u = -sum_w V_t'(d_w) n_w``.

    ``rel`` is ``xi`` relative to the leg origin; walls lie at lateral offsets ``lat_lo`` (inward
    normal ``+n``) and ``lat_hi`` (``-n``) and at ``b_lo`` (``+b``), ``b_hi`` (``-b``); an infinite
    offset is no wall. The push always points into the carriageway, also from outside a wall.

    Two opposite walls push in balance at their midline. Where both bands overlap (a carriageway
    narrower than ``2 r_a``) their net push is stiff there, and a discrete step overshoots the
    midline and chatters at full speed across the lane; ``rate_per_s`` caps the net push of a wall
    pair at ``rate_per_s * |offset from the midline|`` (with ``rate_per_s * dt_sub <= 1`` no step
    can cross the midline). The cap keeps the sign, so the push still points inward.
    """
    y = dot3(rel, n)
    z = dot3(rel, b)
    d = np.stack([y - lat_lo, lat_hi - y, z - b_lo, b_hi - z])
    push = np.zeros_like(d)
    hot = d < r_a  # only walls closer than r_a push (most UAVs fly clear of every wall)
    if np.any(hot):
        push[hot] = barrier_push(d[hot], r_s, r_a) * np.broadcast_to(gain_mps, d.shape)[hot]
    f_n = push[0] - push[1]
    f_b = push[2] - push[3]
    if np.isfinite(rate_per_s):
        f_n = np.clip(f_n, *_midline_cap(y, lat_lo, lat_hi, rate_per_s))
        f_b = np.clip(f_b, *_midline_cap(z, b_lo, b_hi, rate_per_s))
    return f_n[:, None] * n + f_b[:, None] * b


def _midline_cap(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, rate_per_s: float):
    both = np.isfinite(lo) & np.isfinite(hi)
    mid = (np.where(both, lo, 0.0) + np.where(both, hi, 0.0)) / 2.0
    cap = np.where(both, rate_per_s * np.abs(x - mid), np.inf)
    return -cap, cap
