"""The sub-step of `skydesign.simulate.kernel`, compiled by numba (imported only when numba is).

Every expression repeats the numpy reference (`kernel.substep_numpy` and the functions of
`control`) operation by operation, in the same order, without fast-math (no reassociation, no
fused multiply-add), so the numbers are the same bit for bit. Pair terms are added to the UAVs'
command in pair order (each pair's ``I`` term, then its ``J`` term), as `control.avoidance` and
`control.lag_barrier` add them with ``np.add.at``.
Every pass runs on one thread (`skydesign.simulate.kernel` says why).
"""

from __future__ import annotations

import math

import numpy as np

from skydesign.simulate._grid import jit
from skydesign.simulate.control import NORM_FLOOR_M, PUSH_CAP
from skydesign.simulate.metrics import MARGIN_M, MARGIN_REL

_FLOOR = NORM_FLOOR_M
_CAP = PUSH_CAP
_EPS = 1e-6
_R2 = math.sqrt(2.0)


@jit(inline="always")
def _clip(x, lo, hi):
    return min(max(x, lo), hi)


@jit()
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


@jit()
def _filtered(p, v, lrate, xi):
    """The filtered positions ``xi = p + v / l``, as one flat loop over the coordinates, which LLVM
    vectorises: the divisions run in vector lanes, exactly rounded as one by one (the same bits)."""
    pf = p.ravel()
    vf = v.ravel()
    xf = xi.ravel()  # xi is C-contiguous: a view
    for k in range(xf.shape[0]):
        xf[k] = pf[k] + vf[k] / lrate


@jit()
def _own_terms(p, v, kind, A, T, Nn, B, lat_lo, lat_hi, b_lo, b_hi, cyl_R, C, wp, vl, ck, lrate, r_s, r_a, rate, hand,
               waypoint, xi, u):
    """Per UAV: the filtered position ``xi``, the rotary frame, and the curb, cylinder-wall and line
    terms in ``u``."""
    _filtered(p, v, lrate, xi)
    for i in range(p.shape[0]):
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
        # the midline cap; _clip returns a zero push (+0.0 or -0.0) unchanged whatever the cap
        lo = lat_lo[i]
        hi = lat_hi[i]
        if f_n != 0.0 and math.isfinite(lo) and math.isfinite(hi):
            cap = rate * abs(y - (lo + hi) / 2.0)
            f_n = _clip(f_n, -cap, cap)
        lo = b_lo[i]
        hi = b_hi[i]
        if f_b != 0.0 and math.isfinite(lo) and math.isfinite(hi):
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


@jit()
def _avoid_terms(xi, live, T, Nn, IX, JX, wf_i, wf_j, wn_i, wn_j, r_s, r_a, r_near, share, u):
    """`control.avoidance` on the pairs ``IX, JX``, added to ``u`` in pair order."""
    for m in range(IX.shape[0]):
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
        if x < r_near:  # from r_near on the inner barrier is -0.0 (gains >= 0): adding it changes no bit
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
        u[i, 0] += vi0
        u[i, 1] += vi1
        u[i, 2] += vi2
        u[j, 0] += vj0
        u[j, 1] += vj1
        u[j, 2] += vj2


@jit()
def _lag_terms(p, xi, live, IP, JP, wq_i, wq_j, r_s, r_lag, u):
    """`control.lag_barrier` on the pairs ``IP, JP`` (true positions), added to ``u`` like `_avoid_terms`."""
    for m in range(IP.shape[0]):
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
        u[i, 0] += ci * n0
        u[i, 1] += ci * n1
        u[i, 2] += ci * n2
        u[j, 0] += -cj * n0
        u[j, 1] += -cj * n1
        u[j, 2] += -cj * n2


@jit()
def _integrate(p, v, live, kind, A, T, wp, s_end, exit_t, exit_n, exit_lo, exit_hi, vm, u, dts, a_zoh, b_zoh, r_cap,
               waypoint, sp, fin):
    """Saturation of the command ``u``, zero-order hold and the finishing lines; ``sp`` the new
    position along ``T``."""
    for i in range(p.shape[0]):
        a0 = u[i, 0]
        a1 = u[i, 1]
        a2 = u[i, 2]
        norm = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        v_max = vm[i]
        if norm <= v_max and v_max >= _FLOOR:  # min(1, v_max / max(norm, floor)) is 1.0: no division
            scale = 1.0
        else:
            scale = min(1.0, v_max / max(norm, _FLOOR))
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


@jit()
def _separations(p, live, cw, s_lo, s_hi, sp, IP, JP, r_s, r_a, hit):
    """The least distance of a live pair within ``r_a``, and of such a pair in different carriageways;
    ``hit`` the pairs closer than ``2 r_s``."""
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


@jit()
def substep_numba(p, v, live, kind, A, T, Nn, B, lat_lo, lat_hi, b_lo, b_hi, cyl_R, C, wp, s_end,
                  exit_t, exit_n, exit_lo, exit_hi, cw, s_lo, s_hi, vm, vl, ck,
                  IX, JX, wf_i, wf_j, wn_i, wn_j, IP, JP, wq_i, wq_j, consts, waypoint, fin, hit):
    """`kernel.substep_numpy`, compiled: one pass per block, on one thread (threads waiting for each
    other at every block cost more than they save on a shared machine)."""
    lrate, dts, a_zoh, b_zoh, r_s, r_a = consts[0], consts[1], consts[2], consts[3], consts[4], consts[5]
    r_near, share, rate, r_lag, r_cap, hand = consts[6], consts[7], consts[8], consts[9], consts[10], consts[11]
    n = p.shape[0]
    xi = np.empty((n, 3))
    u = np.empty((n, 3))
    _own_terms(p, v, kind, A, T, Nn, B, lat_lo, lat_hi, b_lo, b_hi, cyl_R, C, wp, vl, ck, lrate, r_s, r_a, rate, hand,
               waypoint, xi, u)
    _avoid_terms(xi, live, T, Nn, IX, JX, wf_i, wf_j, wn_i, wn_j, r_s, r_a, r_near, share, u)
    _lag_terms(p, xi, live, IP, JP, wq_i, wq_j, r_s, r_lag, u)
    sp = np.empty(n)
    _integrate(p, v, live, kind, A, T, wp, s_end, exit_t, exit_n, exit_lo, exit_hi, vm, u, dts, a_zoh, b_zoh, r_cap,
               waypoint, sp, fin)
    return _separations(p, live, cw, s_lo, s_hi, sp, IP, JP, r_s, r_a, hit)


@jit()
def stale_numba(p, v, refx, refp, live, vm, lrate, half_skin, horizon):
    """`swarm` list check: some live UAV could leave ``half_skin`` of its reference within ``horizon``."""
    xi = np.empty(p.shape)
    _filtered(p, v, lrate, xi)
    for i in range(p.shape[0]):
        if not live[i]:
            continue
        reach = half_skin - vm[i] * horizon
        lim = reach * reach if reach > 0 else -1.0
        dx0 = xi[i, 0] - refx[i, 0]
        dx1 = xi[i, 1] - refx[i, 1]
        dx2 = xi[i, 2] - refx[i, 2]
        fx = dx0 * dx0 + dx1 * dx1 + dx2 * dx2
        d0 = p[i, 0] - refp[i, 0]
        d1 = p[i, 1] - refp[i, 1]
        d2 = p[i, 2] - refp[i, 2]
        fp = d0 * d0 + d1 * d1 + d2 * d2
        if max(fx, fp) > lim:
            return True
    return False


# The helpers of the containment and lane passes take scalars, not arrays: a call with array
# arguments, even inlined, costs more than the test itself.
@jit(inline="always")
def _in_box(r0, r1, r2, t0, t1, t2, n0, n1, n2, b0, b1, b2, length, half_w, half_h, tol):
    """Whether the point ``r`` (from the box's origin) is in the box, and how far inside it is (the
    least distance to a face, tolerance included)."""
    s = r0 * t0 + r1 * t1 + r2 * t2
    y = r0 * n0 + r1 * n1 + r2 * n2
    z = r0 * b0 + r1 * b1 + r2 * b2
    inside = s >= -tol and s <= length + tol and abs(y) <= half_w + tol and abs(z) <= half_h + tol
    return inside, min(min(s + tol, length + tol - s), min(half_w + tol - abs(y), half_h + tol - abs(z)))


@jit(inline="always")
def _in_cyl(r0, r1, r2, r_IT, half_h_IT, tol):
    """Whether the point ``r`` (from the cylinder's centre) is in the cylinder, and how far inside it is."""
    r = math.sqrt(r0 * r0 + r1 * r1)
    return r <= r_IT + tol and abs(r2) <= half_h_IT + tol, min(r_IT + tol - r, half_h_IT + tol - abs(r2))


@jit(inline="always")
def _until(now_s, margin_m, vm):
    """Until when a UAV ``margin_m`` inside a volume at ``now_s`` stays inside (`metrics.MARGIN_M`)."""
    m = margin_m * (1.0 - MARGIN_REL) - MARGIN_M
    return now_s + m / vm if m > 0.0 else -np.inf


@jit()
def outside_numba(p, live, airway, node2, node, airway2, O, t, n, b, length, half_w, half_h, centre, r_IT,
                  half_h_IT, tol, vm, until, now_s):
    """`metrics.Volumes.outside`, one pass, skipping the UAVs still inside until after ``now_s`` (``until``,
    updated from the margin of the volume each checked UAV is in)."""
    out = np.zeros(p.shape[0], dtype=np.bool_)
    for i in range(p.shape[0]):
        if not live[i] or now_s < until[i]:
            continue
        inside = False
        margin = 0.0
        for q in range(4):
            if q == 0 or q == 3:
                e = airway[i] if q == 0 else airway2[i]
                if e >= 0:
                    inside, margin = _in_box(p[i, 0] - O[e, 0], p[i, 1] - O[e, 1], p[i, 2] - O[e, 2], t[e, 0], t[e, 1],
                                             t[e, 2], n[e, 0], n[e, 1], n[e, 2], b[e, 0], b[e, 1], b[e, 2], length[e],
                                             half_w[e], half_h, tol)
            else:
                k = node2[i] if q == 1 else node[i]
                if k >= 0:
                    inside, margin = _in_cyl(p[i, 0] - centre[k, 0], p[i, 1] - centre[k, 1], p[i, 2] - centre[k, 2],
                                             r_IT[k], half_h_IT[k], tol)
            if inside:
                break
        out[i] = not inside
        until[i] = _until(now_s, margin, vm[i]) if inside else -np.inf
    return out


@jit(inline="always")
def _in_leg(px, py, pz, A0, A1, A2, n0, n1, n2, b0, b1, b2, ring, cyl_R, cw, lat_lo, lat_hi, b_lo, b_hi, k, c0, c1, c2,
            r_IT, half_h_IT, tol):
    """`metrics.Volumes._in_leg` for one point and one leg (``k`` its node, ``c`` that node's centre,
    its ``r_IT`` and ``half_h_IT``): (inside, depth)."""
    r0 = px - A0
    r1 = py - A1
    r2 = pz - A2
    merge = not ring and math.isfinite(cyl_R)
    transit = cw < 0
    chord = transit and not ring and not merge
    z = r0 * b0 + r1 * b1 + r2 * b2
    lat = math.sqrt(r0 * r0 + r1 * r1) if ring else r0 * n0 + r1 * n1 + r2 * n2
    ok = True
    wmax = -np.inf
    for q in range(4):
        if q == 0:
            d = lat_lo - lat
        elif q == 1:
            d = lat - lat_hi
        elif q == 2:
            d = b_lo - z
        else:
            d = z - b_hi
        if not math.isfinite(d):
            d = -np.inf
        ok = ok and d <= tol
        wmax = max(wmax, d)
    in_cyl = transit and k >= 0 and _in_cyl(px - c0, py - c1, pz - c2, r_IT, half_h_IT, tol)[0]
    if chord:
        ok = ok and in_cyl
    if merge:
        ok = in_cyl
    if not (merge or chord):
        return ok, wmax
    rc = math.hypot(px - c0, py - c1) - r_IT  # how far out of the cylinder
    rz = abs(pz - c2) - half_h_IT
    return ok, (max(rc, rz) if merge else max(wmax, max(rc, rz)))


@jit(inline="always")
def _in_carriageway(r0, r1, r2, side, t0, t1, t2, n0, n1, n2, b0, b1, b2, length, lane_lo, lane_hi, half_h, tol):
    s = r0 * t0 + r1 * t1 + r2 * t2
    y = side * (r0 * n0 + r1 * n1 + r2 * n2)
    z = r0 * b0 + r1 * b1 + r2 * b2
    return s >= -tol and s <= length + tol and y >= lane_lo - tol and y <= lane_hi + tol and abs(z) <= half_h + tol


@jit()
def out_of_lane_numba(p, live, A, n, b, kind, cyl_R, cw, lat_lo, lat_hi, b_lo, b_hi, node, cw_in, cw_out, prev,
                      L_A, L_n, L_b, L_kind, L_cyl_R, L_cw, L_lat_lo, L_lat_hi, L_b_lo, L_b_hi, L_node,
                      O, t, en, eb, length, lane_lo, lane_hi, half_h, centre, r_IT, half_h_IT, hand, tol, vm, until,
                      now_s):
    """`metrics.Volumes.out_of_lane`, one pass: (out, deepest excursion, 0 if none). The fields of
    each UAV's leg come first, then the leg table (``L_*``, for the leg flown before). The UAVs still
    inside their own leg's volume until after ``now_s`` (``until``) are skipped; ``until`` is updated
    from the margin of each checked UAV inside it (its walls' ``tol - depth``)."""
    out = np.zeros(p.shape[0], dtype=np.bool_)
    deepest = -np.inf
    for i in range(p.shape[0]):
        if not live[i] or now_s < until[i]:
            continue
        px = p[i, 0]
        py = p[i, 1]
        pz = p[i, 2]
        k = node[i] if cw[i] < 0 else -1
        v = max(k, 0)
        ok, depth = _in_leg(px, py, pz, A[i, 0], A[i, 1], A[i, 2], n[i, 0], n[i, 1], n[i, 2], b[i, 0], b[i, 1], b[i, 2],
                            kind[i] == 1, cyl_R[i], cw[i], lat_lo[i], lat_hi[i], b_lo[i], b_hi[i], k, centre[v, 0],
                            centre[v, 1], centre[v, 2], r_IT[v], half_h_IT[v], tol)
        until[i] = _until(now_s, tol - depth, vm[i]) if ok else -np.inf
        if ok:
            continue
        if cw[i] < 0:
            for c in (cw_in[i], cw_out[i]):
                if c >= 0:
                    e = c // 2
                    side = hand * (1.0 - 2.0 * (c % 2))
                    ok = ok or _in_carriageway(px - O[e, 0], py - O[e, 1], pz - O[e, 2], side, t[e, 0], t[e, 1],
                                               t[e, 2], en[e, 0], en[e, 1], en[e, 2], eb[e, 0], eb[e, 1], eb[e, 2],
                                               length[e], lane_lo[e], lane_hi[e], half_h, tol)
            if ok:
                continue
        w = prev[i]
        if w >= 0 and L_cw[w] < 0:
            k = L_node[w]
            v = max(k, 0)
            if _in_leg(px, py, pz, L_A[w, 0], L_A[w, 1], L_A[w, 2], L_n[w, 0], L_n[w, 1], L_n[w, 2], L_b[w, 0],
                       L_b[w, 1], L_b[w, 2], L_kind[w] == 1, L_cyl_R[w], L_cw[w], L_lat_lo[w], L_lat_hi[w], L_b_lo[w],
                       L_b_hi[w], k, centre[v, 0], centre[v, 1], centre[v, 2], r_IT[v], half_h_IT[v], tol)[0]:
                continue
        out[i] = True
        deepest = max(deepest, depth)
    return out, max(deepest, 0.0)


@jit()
def opposite_numba(p, live, A, t, cw, s_lo, s_hi, cw_in, cw_out, opposed, I, J, r_a):
    """`metrics.opposite_separation`, one pass over the pairs."""
    best = np.inf
    for m in range(I.shape[0]):
        i = I[m]
        j = J[m]
        if not (live[i] and live[j] and opposed[i] and opposed[j]):
            continue
        c0 = p[i, 0] - p[j, 0]
        c1 = p[i, 1] - p[j, 1]
        c2 = p[i, 2] - p[j, 2]
        dist = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if not dist <= r_a:
            continue
        b1 = cw_in[j] ^ 1
        b2 = cw_out[j] ^ 1
        if not (cw_in[i] == b1 or cw_in[i] == b2 or cw_out[i] == b1 or cw_out[i] == b2):
            continue
        both_out = True
        for k in (i, j):
            sp = (p[k, 0] - A[k, 0]) * t[k, 0] + (p[k, 1] - A[k, 1]) * t[k, 1] + (p[k, 2] - A[k, 2]) * t[k, 2]
            both_out = both_out and cw[k] >= 0 and sp >= s_lo[k] and sp <= s_hi[k]
        if not both_out and dist < best:
            best = dist
    return best


@jit()
def yielding_numba(p, v, A, t, cw, s_lo, kind, live, vm, I, J, lrate, r_s, r_a, hand, paper_rotary):
    """`yielding.yielding_numpy`, one pass over the UAVs and one over the pairs."""
    n = p.shape[0]
    xi = np.empty((n, 3))
    _filtered(p, v, lrate, xi)
    local = np.zeros(n, dtype=np.int64)
    for i in range(n):
        if paper_rotary:
            continue
        if kind[i] == 1:
            local[i] = 1
        else:
            sp = (p[i, 0] - A[i, 0]) * t[i, 0] + (p[i, 1] - A[i, 1]) * t[i, 1] + (p[i, 2] - A[i, 2]) * t[i, 2]
            if cw[i] >= 0 and sp < s_lo[i]:
                local[i] = 2
    g = np.ones(n)
    d1 = 2.0 * r_s
    for m in range(I.shape[0]):
        i = I[m]
        j = J[m]
        if local[i] == local[j] or not (live[i] and live[j]):
            continue
        c0 = xi[j, 0] - xi[i, 0]
        c1 = xi[j, 1] - xi[i, 1]
        c2 = xi[j, 2] - xi[i, 2]
        x = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if not x < r_a:
            continue
        tau = _clip((x - d1) / (r_a - d1), 0.0, 1.0)
        sigma = (2.0 * tau - 3.0) * tau * tau + 1.0
        xs = max(x, _FLOOR)
        w = i if local[i] < local[j] else j  # the one that gives way
        if kind[w] == 1:  # the ring tangent at xi
            h0 = xi[w, 0] - A[w, 0]
            h1 = xi[w, 1] - A[w, 1]
            r = max(math.sqrt(h0 * h0 + h1 * h1), _FLOOR)
            t0 = -hand * h1 / r
            t1 = hand * h0 / r
            t2 = 0.0
        else:
            t0 = t[w, 0]
            t1 = t[w, 1]
            t2 = t[w, 2]
        along = c0 * t0 + c1 * t1 + c2 * t2
        ahead = max(along / xs, 0.0) if w == i else max(-along / xs, 0.0)
        g[w] = min(g[w], 1.0 - sigma * ahead)
    vl = np.empty(n)
    for i in range(n):
        vl[i] = vm[i] * g[i]
    return local, vl


@jit()
def pair_weights_numba(IX, JX, IP, JP, pr, local, ak):
    """`step.pair_weights`' gains ``(wf_i, wf_j, wn_i, wn_j, wq_i, wq_j)``, one pass per list."""
    m = IX.shape[0]
    wf_i = np.empty(m)
    wf_j = np.empty(m)
    wn_i = np.empty(m)
    wn_j = np.empty(m)
    for q in range(m):
        i = IX[q]
        j = JX[q]
        full_i = 1.0 if pr[i] <= pr[j] and local[i] <= local[j] else 0.0
        full_j = 1.0 if pr[j] <= pr[i] and local[j] <= local[i] else 0.0
        wf_i[q] = ak[i] * full_i
        wf_j[q] = ak[j] * full_j
        wn_i[q] = ak[i] * (1.0 - full_i)
        wn_j[q] = ak[j] * (1.0 - full_j)
    wq_i = np.empty(IP.shape[0])
    wq_j = np.empty(IP.shape[0])
    for q in range(IP.shape[0]):
        wq_i[q] = ak[IP[q]]
        wq_j[q] = ak[JP[q]]
    return wf_i, wf_j, wn_i, wn_j, wq_i, wq_j


@jit()
def switch_numba(rows, now_s, idx, ptr, seq, seq_start, status, t_arrive, p, live, prev, until_vol, until_lane, vec,
                 sca, ints, L_vec, L_sca, L_ints, arrived):
    """`kernel.switch_numpy`, one pass over the slots ``rows``."""
    for q in range(rows.shape[0]):
        r = rows[q]
        g = idx[r]
        until_vol[r] = -np.inf
        until_lane[r] = -np.inf
        ptr[g] += 1
        if ptr[g] >= seq_start[g + 1]:
            status[g] = arrived
            t_arrive[g] = now_s
            live[r] = False
            for k in range(3):
                p[g, k] = np.nan
            continue
        leg = seq[ptr[g]]
        for f in range(vec.shape[0]):
            for k in range(3):
                vec[f, r, k] = L_vec[f, leg, k]
        for f in range(sca.shape[0]):
            sca[f, r] = L_sca[f, leg]
        for f in range(ints.shape[0]):
            ints[f, r] = L_ints[f, leg]
        prev[r] = seq[ptr[g] - 1]


@jit()
def step_numba(sub, switch, now_s):
    """`kernel.step_numpy`: `substep_numba` on the arguments ``sub``, then `switch_numba` for the UAVs
    that finished their leg, in one call (a return to Python between them costs more than the switch)."""
    step_min, step_cross = substep_numba(*sub)
    rows = np.flatnonzero(sub[-2])
    if rows.shape[0]:
        switch_numba(rows, now_s, *switch)
    return step_min, step_cross
