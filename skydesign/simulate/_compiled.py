"""The sub-step of `skydesign.simulate.kernel`, compiled by numba (imported only when numba is).

Every expression repeats the numpy reference (`kernel.substep_numpy` and the functions of
`control`) operation by operation, in the same order, without fast-math (no reassociation, no
fused multiply-add), so the numbers are the same bit for bit. Pair sums are accumulated in pair
order, first over ``I`` then over ``J``, exactly as ``np.bincount(I) + np.bincount(J)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from skydesign.simulate.control import NORM_FLOOR_M, PUSH_CAP

_FLOOR = NORM_FLOOR_M
_CAP = PUSH_CAP
_EPS = 1e-6
_R2 = math.sqrt(2.0)


@njit(cache=True, inline="always")
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


@njit(cache=True)
def _barrier(x, r_in, r_a):
    """`control.barrier_push` for one distance (eps = eps_s = 1e-6)."""
    eps = _EPS
    x = _clip(x, _FLOOR, r_a)
    tau = _clip((x - r_in) / (r_a - r_in), 0.0, 1.0)
    sigma = (2.0 * tau - 3.0) * tau * tau + 1.0
    dsigma = 6.0 * tau * (tau - 1.0) / (r_a - r_in)
    # smooth_min1(x / r_in, eps)
    q = x / r_in
    x1 = 1.0 - eps * (1.0 - 1.0 / _R2)
    x2 = 1.0 + (_R2 - 1.0) * eps
    cx = x2
    cy = 1.0 - eps
    if q <= x1:
        s = q
        ds = 1.0
    elif q < x2:
        dx = q - cx
        root = math.sqrt(max(eps * eps - dx * dx, 0.0))
        s = cy + root
        ds = _clip(-dx / max(root, 1e-300), 0.0, 1.0)
    else:
        s = 1.0
        ds = 0.0
    D = max((1.0 + eps) * x - r_in * s, 1e-300)
    dD = (1.0 + eps) - ds
    w = r_a - r_in
    push = -(dsigma * D - sigma * dD) / (D * D) * (w * w)
    return min(push, _CAP)


# A numba kernel, longer than 80 lines on purpose: one function holds the loops of a whole sub-step,
# so the per-UAV and per-pair terms share their arrays without a Python call or temporary between
# them, and each block mirrors its numpy counterpart in `kernel.substep_numpy` line by line.
@njit(cache=True, parallel=True)
def substep_numba(p, v, live, kind, A, T, Nn, B, lat_lo, lat_hi, b_lo, b_hi, cyl_R, C, wp, s_end,
                  exit_t, exit_n, exit_lo, exit_hi, cw, s_lo, s_hi, vm, vl, ck,
                  IX, JX, wf_i, wf_j, wn_i, wn_j, IP, JP, wq_i, wq_j, consts, waypoint, fin, hit):
    lrate = consts[0]
    dts = consts[1]
    a_zoh = consts[2]
    b_zoh = consts[3]
    r_s = consts[4]
    r_a = consts[5]
    r_near = consts[6]
    share = consts[7]
    rate = consts[8]
    r_lag = consts[9]
    r_cap = consts[10]
    hand = consts[11]
    n = p.shape[0]
    xi = np.empty((n, 3))
    u = np.empty((n, 3))
    # ---- per-UAV terms: rotary frame, curbs, cylinder wall, line (each UAV on its own: parallel)
    for i in prange(n):
        for k in range(3):
            xi[i, k] = p[i, k] + v[i, k] / lrate
        r0 = xi[i, 0] - A[i, 0]
        r1 = xi[i, 1] - A[i, 1]
        r2 = xi[i, 2] - A[i, 2]
        is_ring = kind[i] == 1
        if is_ring:
            r = max(math.sqrt(r0 * r0 + r1 * r1), _FLOOR)
            e0 = r0 / r
            e1 = r1 / r
            T[i, 0] = -e1 * hand
            T[i, 1] = e0 * hand
            T[i, 2] = 0.0
            Nn[i, 0] = e0
            Nn[i, 1] = e1
            Nn[i, 2] = 0.0
        y = r0 * Nn[i, 0] + r1 * Nn[i, 1] + r2 * Nn[i, 2]
        z = r0 * B[i, 0] + r1 * B[i, 1] + r2 * B[i, 2]
        g = ck[i]
        d0 = y - lat_lo[i]
        d1 = lat_hi[i] - y
        d2 = z - b_lo[i]
        d3 = b_hi[i] - z
        q0 = _barrier(d0, r_s, r_a) * g if d0 < r_a else 0.0
        q1 = _barrier(d1, r_s, r_a) * g if d1 < r_a else 0.0
        q2 = _barrier(d2, r_s, r_a) * g if d2 < r_a else 0.0
        q3 = _barrier(d3, r_s, r_a) * g if d3 < r_a else 0.0
        f_n = q0 - q1
        f_b = q2 - q3
        lo = lat_lo[i]
        hi = lat_hi[i]
        if math.isfinite(lo) and math.isfinite(hi):
            cap = rate * abs(y - (lo + hi) / 2.0)
            f_n = _clip(f_n, -cap, cap)
        lo = b_lo[i]
        hi = b_hi[i]
        if math.isfinite(lo) and math.isfinite(hi):
            cap = rate * abs(z - (lo + hi) / 2.0)
            f_b = _clip(f_b, -cap, cap)
        for k in range(3):
            u[i, k] = f_n * Nn[i, k] + f_b * B[i, k]
        if math.isfinite(cyl_R[i]):
            h0 = xi[i, 0] - C[i, 0]
            h1 = xi[i, 1] - C[i, 1]
            r = max(math.sqrt(h0 * h0 + h1 * h1), _FLOOR)
            pc = _barrier(cyl_R[i] - r, r_s, r_a) * ck[i]
            u[i, 0] -= (pc / r) * h0
            u[i, 1] -= (pc / r) * h1
        if waypoint and not is_ring:
            t0 = wp[i, 0] - xi[i, 0]
            t1 = wp[i, 1] - xi[i, 1]
            t2 = wp[i, 2] - xi[i, 2]
            dist = max(math.sqrt(t0 * t0 + t1 * t1 + t2 * t2), _FLOOR)
            u[i, 0] += t0 / dist * vl[i]
            u[i, 1] += t1 / dist * vl[i]
            u[i, 2] += t2 / dist * vl[i]
        else:
            for k in range(3):
                u[i, k] += T[i, k] * vl[i]
    # ---- avoidance between UAVs: each pair's terms in parallel, then summed in pair order (I sums,
    # then J sums), serially, so the sums are those of the numpy reference bit for bit
    nx_ = IX.shape[0]
    cx = np.empty((nx_, 6))
    okx = np.zeros(nx_, dtype=np.bool_)
    for m in prange(nx_):
        i = IX[m]
        j = JX[m]
        if not (live[i] and live[j]):
            continue  # the numpy reference adds +-0.0 here: no change
        c0 = xi[i, 0] - xi[j, 0]
        c1 = xi[i, 1] - xi[j, 1]
        c2 = xi[i, 2] - xi[j, 2]
        x = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if not x < r_a:
            continue
        push = _barrier(x, 2.0 * r_s, r_a)
        ci = push * wf_i[m]
        cj = push * wf_j[m]
        push2 = _barrier(x, 2.0 * r_s, r_near)
        ci = ci + push2 * wn_i[m]
        cj = cj + push2 * wn_j[m]
        if x < _FLOOR:
            n0, n1, n2 = 1.0, 0.0, 0.0
        else:
            n0 = c0 / x
            n1 = c1 / x
            n2 = c2 / x
        vi0 = ci * n0
        vi1 = ci * n1
        vi2 = ci * n2
        vj0 = -cj * n0
        vj1 = -cj * n1
        vj2 = -cj * n2
        if share != 0.0:
            cos_i = -(n0 * T[i, 0] + n1 * T[i, 1] + n2 * T[i, 2])
            cos_j = n0 * T[j, 0] + n1 * T[j, 1] + n2 * T[j, 2]
            si = share * ci * cos_i
            sj = share * cj * cos_j
            vi0 -= si * Nn[i, 0]
            vi1 -= si * Nn[i, 1]
            vi2 -= si * Nn[i, 2]
            vj0 -= sj * Nn[j, 0]
            vj1 -= sj * Nn[j, 1]
            vj2 -= sj * Nn[j, 2]
        cx[m, 0] = vi0
        cx[m, 1] = vi1
        cx[m, 2] = vi2
        cx[m, 3] = vj0
        cx[m, 4] = vj1
        cx[m, 5] = vj2
        okx[m] = True
    acc_i = np.zeros((n, 3))
    acc_j = np.zeros((n, 3))
    for m in range(nx_):
        if okx[m]:
            i = IX[m]
            j = JX[m]
            acc_i[i, 0] += cx[m, 0]
            acc_i[i, 1] += cx[m, 1]
            acc_i[i, 2] += cx[m, 2]
            acc_j[j, 0] += cx[m, 3]
            acc_j[j, 1] += cx[m, 4]
            acc_j[j, 2] += cx[m, 5]
    # ---- `control.lag_barrier` on true positions (PP pairs): in parallel, then summed in pair order
    np_ = IP.shape[0]
    cq = np.empty((np_, 6))
    okq = np.zeros(np_, dtype=np.bool_)
    for m in prange(np_):
        i = IP[m]
        j = JP[m]
        if not (live[i] and live[j]):
            continue
        c0 = p[i, 0] - p[j, 0]
        c1 = p[i, 1] - p[j, 1]
        c2 = p[i, 2] - p[j, 2]
        x = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if not x < r_lag:
            continue
        e0 = xi[i, 0] - xi[j, 0]
        e1 = xi[i, 1] - xi[j, 1]
        e2 = xi[i, 2] - xi[j, 2]
        xx = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        push = _barrier(x, 2.0 * r_s, r_lag) - _barrier(xx, 2.0 * r_s, r_lag)
        if not push > 0.0:
            continue
        ci = push * wq_i[m]
        cj = push * wq_j[m]
        if x < _FLOOR:
            n0, n1, n2 = 1.0, 0.0, 0.0
        else:
            n0 = c0 / x
            n1 = c1 / x
            n2 = c2 / x
        cq[m, 0] = ci * n0
        cq[m, 1] = ci * n1
        cq[m, 2] = ci * n2
        cq[m, 3] = -cj * n0
        cq[m, 4] = -cj * n1
        cq[m, 5] = -cj * n2
        okq[m] = True
    acq_i = np.zeros((n, 3))
    acq_j = np.zeros((n, 3))
    for m in range(np_):
        if okq[m]:
            i = IP[m]
            j = JP[m]
            acq_i[i, 0] += cq[m, 0]
            acq_i[i, 1] += cq[m, 1]
            acq_i[i, 2] += cq[m, 2]
            acq_j[j, 0] += cq[m, 3]
            acq_j[j, 1] += cq[m, 4]
            acq_j[j, 2] += cq[m, 5]
    # ---- saturation, zero-order hold, finishing lines
    sp = np.empty(n)
    for i in prange(n):  # each UAV on its own: parallel
        a0 = (u[i, 0] + (acc_i[i, 0] + acc_j[i, 0])) + (acq_i[i, 0] + acq_j[i, 0])
        a1 = (u[i, 1] + (acc_i[i, 1] + acc_j[i, 1])) + (acq_i[i, 1] + acq_j[i, 1])
        a2 = (u[i, 2] + (acc_i[i, 2] + acc_j[i, 2])) + (acq_i[i, 2] + acq_j[i, 2])
        norm = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        scale = min(1.0, vm[i] / max(norm, _FLOOR))
        if live[i]:
            w0 = a0 * scale
            w1 = a1 * scale
            w2 = a2 * scale
        else:
            w0 = 0.0
            w1 = 0.0
            w2 = 0.0
        p0 = p[i, 0] + w0 * dts + (v[i, 0] - w0) * b_zoh
        p1 = p[i, 1] + w1 * dts + (v[i, 1] - w1) * b_zoh
        p2 = p[i, 2] + w2 * dts + (v[i, 2] - w2) * b_zoh
        v[i, 0] = w0 + (v[i, 0] - w0) * a_zoh
        v[i, 1] = w1 + (v[i, 1] - w1) * a_zoh
        v[i, 2] = w2 + (v[i, 2] - w2) * a_zoh
        p[i, 0] = p0
        p[i, 1] = p1
        p[i, 2] = p2
        q0 = p0 - A[i, 0]
        q1 = p1 - A[i, 1]
        q2 = p2 - A[i, 2]
        sp[i] = q0 * T[i, 0] + q1 * T[i, 1] + q2 * T[i, 2]
        if kind[i] == 1:
            ahead = q0 * exit_t[i, 0] + q1 * exit_t[i, 1] + q2 * exit_t[i, 2] > 0
            lat = q0 * exit_n[i, 0] + q1 * exit_n[i, 1] + q2 * exit_n[i, 2]
            f = ahead and lat >= exit_lo[i] and lat <= exit_hi[i]
        elif waypoint:
            e0 = p0 - wp[i, 0]
            e1 = p1 - wp[i, 1]
            e2 = p2 - wp[i, 2]
            f = e0 * e0 + e1 * e1 + e2 * e2 <= r_cap * r_cap
        else:
            f = sp[i] >= s_end[i]
        fin[i] = f and live[i]
    # ---- separations on true positions
    step_min = np.inf
    step_cross = np.inf
    two_rs = 2.0 * r_s
    for m in range(IP.shape[0]):
        i = IP[m]
        j = JP[m]
        hit[m] = False
        if not (live[i] and live[j]):
            continue
        c0 = p[i, 0] - p[j, 0]
        c1 = p[i, 1] - p[j, 1]
        c2 = p[i, 2] - p[j, 2]
        dist = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if not dist <= r_a:
            continue
        if dist < step_min:
            step_min = dist
        hit[m] = dist < two_rs
        if cw[i] >= 0 and cw[j] >= 0 and cw[i] != cw[j] and sp[i] >= s_lo[i] and sp[i] <= s_hi[i] \
                and sp[j] >= s_lo[j] and sp[j] <= s_hi[j]:
            if dist < step_cross:
                step_cross = dist
    return step_min, step_cross


@njit(cache=True)
def stale_numba(p, v, refx, refp, live, vm, lrate, half_skin, horizon):
    """`swarm` list check: some live UAV could leave ``half_skin`` of its reference within ``horizon``."""
    for i in range(p.shape[0]):
        if not live[i]:
            continue
        reach = half_skin - vm[i] * horizon
        lim = reach * reach if reach > 0 else -1.0
        fx = 0.0
        fp = 0.0
        dx0 = p[i, 0] + v[i, 0] / lrate - refx[i, 0]
        dx1 = p[i, 1] + v[i, 1] / lrate - refx[i, 1]
        dx2 = p[i, 2] + v[i, 2] / lrate - refx[i, 2]
        fx = dx0 * dx0 + dx1 * dx1 + dx2 * dx2
        d0 = p[i, 0] - refp[i, 0]
        d1 = p[i, 1] - refp[i, 1]
        d2 = p[i, 2] - refp[i, 2]
        fp = d0 * d0 + d1 * d1 + d2 * d2
        if max(fx, fp) > lim:
            return True
    return False


@njit(cache=True, inline="always")
def _in_airway(p, i, e, O, t, n, b, length, half_w, half_h, tol):
    if e < 0:
        return False
    r0 = p[i, 0] - O[e, 0]
    r1 = p[i, 1] - O[e, 1]
    r2 = p[i, 2] - O[e, 2]
    s = r0 * t[e, 0] + r1 * t[e, 1] + r2 * t[e, 2]
    y = r0 * n[e, 0] + r1 * n[e, 1] + r2 * n[e, 2]
    z = r0 * b[e, 0] + r1 * b[e, 1] + r2 * b[e, 2]
    return s >= -tol and s <= length[e] + tol and abs(y) <= half_w[e] + tol and abs(z) <= half_h + tol


@njit(cache=True, inline="always")
def _in_cylinder(p, i, k, centre, r_IT, half_h_IT, tol):
    if k < 0:
        return False
    r0 = p[i, 0] - centre[k, 0]
    r1 = p[i, 1] - centre[k, 1]
    r2 = p[i, 2] - centre[k, 2]
    r = math.sqrt(r0 * r0 + r1 * r1)
    return r <= r_IT[k] + tol and abs(r2) <= half_h_IT[k] + tol


@njit(cache=True, parallel=True)
def outside_numba(p, live, airway, node2, node, airway2, O, t, n, b, length, half_w, half_h, centre, r_IT,
                  half_h_IT, tol):
    """`metrics.Volumes.outside`, one pass."""
    out = np.zeros(p.shape[0], dtype=np.bool_)
    for i in prange(p.shape[0]):  # each UAV on its own: parallel
        if not live[i]:
            continue
        if _in_airway(p, i, airway[i], O, t, n, b, length, half_w, half_h, tol):
            continue
        if _in_cylinder(p, i, node2[i], centre, r_IT, half_h_IT, tol) or _in_cylinder(p, i, node[i], centre, r_IT,
                                                                                     half_h_IT, tol):
            continue
        if _in_airway(p, i, airway2[i], O, t, n, b, length, half_w, half_h, tol):
            continue
        out[i] = True
    return out
