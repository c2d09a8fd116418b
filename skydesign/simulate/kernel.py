"""One control sub-step of the whole swarm, in numpy and (optionally) compiled by numba.

A sub-step evaluates every term of the velocity command (docs/flight-control.md) on all UAVs and
candidate pairs, integrates the zero-order hold, measures separations on the true positions and
flags the UAVs that crossed their finishing line (or reached their rotary exit). Both
implementations take the same arrays and perform the same floating-point operations in the same
order, so they give the same numbers bit for bit (``tests/test_simulate.py`` checks it when numba
is installed); the numpy one, `substep_numpy`, is the reference and works everywhere.

Why a compiled kernel: at 10,000 UAVs a numpy sub-step is ~100 array passes of 10,000 rows, each
paying memory traffic and temporaries; the fused loop does one pass (about 10x less time), which
is what the field uses for swarm simulators (numba is a PyPI wheel, and a dependency). Where numba
cannot be imported (a platform without its wheel), or with ``SKYDESIGN_SIM_KERNEL=numpy``, the numpy
sub-step runs, with the same results. The
compiled passes run on one thread: split over threads, every block of a sub-step ends with the
threads waiting for each other, and on a shared machine that wait cost more than the split saved
(measured at 10,000 UAVs under load: 3.5x the CPU time and 5x the wall time of one thread).

Arguments of both, in order: ``p, v`` (n, 3) positions and velocities (updated in place);
``live`` (n,) bool; the leg fields of each UAV ``kind, A, T, Nn, B, lat_lo, lat_hi, b_lo, b_hi,
cyl_R, C, wp, s_end, exit_t, exit_n, exit_lo, exit_hi, cw, s_lo, s_hi`` (``T`` and ``Nn`` are
rewritten in place on rotary legs); ``vm, vl, ck`` (n,) maximum speed, speed of the line term (``vm`` times the give-way factor of
`yielding.give_way`) and curb gain; the avoidance
pairs ``IX, JX`` on filtered positions with their gains ``wf_i, wf_j`` (full band) and ``wn_i,
wn_j`` (inner band up to ``r_near``); the separation pairs ``IP, JP`` on true positions with the
gains ``wq_i, wq_j`` of the lag barrier (`control.lag_barrier`, band up to ``r_lag``);
``consts = (l, dt_sub, a_zoh, b_zoh, r_s, r_a, r_near, side_share, midline_rate, r_lag, r_capture, hand)``
(``r_capture``: a waypoint is reached within it; ``hand``: +1 rings turn counter-clockwise, -1
clockwise); ``waypoint``;
and the outputs ``fin`` (n,) bool and ``hit`` (len(IP),) bool (pair closer than ``2 r_s``).
They return ``(step_min, step_cross)``: the smallest separation of a live pair (and of a live pair
in different carriageways) among the distances ``<= r_a``, ``inf`` if none.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from skydesign.simulate.control import NORM_FLOOR_M, avoidance, barrier_push, curb_terms, dot3, lag_barrier, sat
from skydesign.simulate.legs import RING, LegRows
from skydesign.simulate.metrics import opposite_separation
from skydesign.simulate.yielding import weights_numpy, yielding_numpy

log = logging.getLogger("skydesign")

#: Environment variable choosing the sub-step: ``auto`` (default), ``numba`` or ``numpy``.
KERNEL_ENV = "SKYDESIGN_SIM_KERNEL"
#: With ``auto``, the compiled kernel is used from this many UAVs on, or for a run expected to last
#: `AUTO_MIN_PERIODS` control periods or more. Below both, loading the compiled code (1-3 s from its
#: cache) costs more than it saves: with a few dozen UAVs a numpy period is ~3.5 ms of array calls
#: on small arrays, a compiled one ~0.5 ms (the 16-node city's 28 UAVs, 5,146 periods: 18 s against 2.4 s).
AUTO_MIN_UAVS = 500
AUTO_MIN_PERIODS = 1000


def substep_numpy(p, v, live, kind, A, T, Nn, B, lat_lo, lat_hi, b_lo, b_hi, cyl_R, C, wp, s_end,  # noqa: PLR0915 (the reference the compiled kernel mirrors block by block)
                  exit_t, exit_n, exit_lo, exit_hi, cw, s_lo, s_hi, vm, vl, ck,
                  IX, JX, wf_i, wf_j, wn_i, wn_j, IP, JP, wq_i, wq_j, consts, waypoint, fin, hit):
    """The reference sub-step (see the module docstring for the arguments)."""
    lrate, dts, a_zoh, b_zoh, r_s, r_a, r_near, share, rate, r_lag, r_cap, hand = (float(c) for c in consts)
    ring = kind == RING
    any_ring = bool(ring.any())
    xi = p + v / lrate
    rel = xi - A
    if any_ring:
        rr = rel[ring, :2]
        r = np.maximum(np.sqrt(rr[:, 0] * rr[:, 0] + rr[:, 1] * rr[:, 1]), NORM_FLOOR_M)
        er = rr / r[:, None]
        T[ring] = np.column_stack([-er[:, 1] * hand, er[:, 0] * hand, np.zeros(len(r))])
        Nn[ring] = np.column_stack([er, np.zeros(len(r))])
    u = curb_terms(rel, Nn, B, lat_lo, lat_hi, b_lo, b_hi, ck, r_s, r_a, rate)
    cyl = np.isfinite(cyl_R)
    if np.any(cyl):
        rh = xi[cyl, :2] - C[cyl, :2]
        r = np.maximum(np.sqrt(rh[:, 0] * rh[:, 0] + rh[:, 1] * rh[:, 1]), NORM_FLOOR_M)
        pc = barrier_push(cyl_R[cyl] - r, r_s, r_a) * ck[cyl]
        u[cyl, :2] -= (pc / r)[:, None] * rh
    if waypoint:
        to = wp - xi
        dist = np.maximum(np.sqrt(dot3(to, to)), NORM_FLOOR_M)
        line = np.where(ring[:, None], T, to / dist[:, None]) * vl[:, None]
    else:
        line = T * vl[:, None]
    u += line
    if len(IX) and not live.all():
        lv = (live[IX] & live[JX]).astype(float)
        wf_i, wf_j, wn_i, wn_j = wf_i * lv, wf_j * lv, wn_i * lv, wn_j * lv
    avoidance(xi, IX, JX, wf_i, wf_j, r_s, r_a, wn_i, wn_j, r_near, T, Nn, share, out=u)
    if len(IP):
        if not live.all():
            lq = (live[IP] & live[JP]).astype(float)
            wq_i, wq_j = wq_i * lq, wq_j * lq
        lag_barrier(p, xi, IP, JP, wq_i, wq_j, r_s, r_lag, out=u)
    vc = sat(u, vm)
    vc[~live] = 0.0
    p_new = p + vc * dts + (v - vc) * b_zoh
    v[...] = vc + (v - vc) * a_zoh
    p[...] = p_new
    sp = dot3(p - A, T)
    step_min = step_cross = np.inf
    hit[...] = False
    if len(IP):
        lp = live[IP] & live[JP]
        dpp = np.take(p, IP, axis=0) - np.take(p, JP, axis=0)
        dist = np.sqrt(dot3(dpp, dpp))
        dist = np.where(lp & (dist <= r_a), dist, np.inf)
        step_min = float(dist.min())
        hit[...] = dist < 2.0 * r_s
        in_cw = (cw >= 0) & (sp >= s_lo) & (sp <= s_hi)
        cross = in_cw[IP] & in_cw[JP] & (cw[IP] != cw[JP])
        if np.any(cross):
            step_cross = float(dist[cross].min())
    if waypoint:  # a waypoint is reached when the UAV is within r_capture of it
        dw = p - wp
        f = ~ring & (dot3(dw, dw) <= r_cap * r_cap)
    else:  # a finishing line is reached when the UAV crosses it
        f = ~ring & (sp >= s_end)
    if any_ring:
        relp = p[ring] - A[ring]
        ahead = dot3(relp, exit_t[ring]) > 0
        lat = dot3(relp, exit_n[ring])
        f[ring] = ahead & (lat >= exit_lo[ring]) & (lat <= exit_hi[ring])
    fin[...] = f & live
    return step_min, step_cross


def use_one_thread() -> None:
    """Keep numba to one thread in a pool of processes, which are the parallelism (the compiled
    passes here are serial; this also holds numba's own threaded functions to one thread)."""
    if numba_available():
        import numba

        numba.set_num_threads(1)


def compiled_cache_is_empty(dispatcher) -> bool:
    """True when numba has no cached code of ``dispatcher`` (a ``cache=True`` function) on this machine, so
    that its first call compiles it; False when it has, or when this numba does not say where its cache
    lies (the index file's path is numba's own attribute, not its documented API)."""
    try:
        index = dispatcher._cache._cache_file._index_path
    except AttributeError:
        return False
    return not os.path.exists(index)


def numba_available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def stale_numpy(p, v, refx, refp, live, vm, lrate, half_skin, horizon) -> bool:
    """Whether some live UAV could leave ``half_skin`` of its reference positions within ``horizon`` s."""
    if not np.any(live):
        return False
    dx = p[live] + v[live] / lrate - refx[live]
    dp = p[live] - refp[live]
    far = np.maximum(dot3(dx, dx), dot3(dp, dp))
    reach = half_skin - vm[live] * horizon
    return bool(np.any(far > np.where(reach > 0, reach * reach, -1.0)))


def canonical_pairs(pairs: np.ndarray, key: np.ndarray) -> np.ndarray:
    """The pairs ``(a, b)`` oriented so that ``key[a] < key[b]`` and sorted by ``(key[a], key[b])``.

    With ``key`` the UAV ids, the sub-step adds each UAV's pair terms in an order that depends only
    on which UAVs are near, not on how the pairs were found (tree, grid) or on when the lists were
    built: the flight is the same whatever the skin.
    """
    if not len(pairs):
        return pairs
    a, b = pairs[:, 0], pairs[:, 1]
    swap = key[a] > key[b]
    lo, hi = np.where(swap, b, a), np.where(swap, a, b)
    order = np.argsort(key[lo] * (int(key.max()) + 1) + key[hi])  # unique keys
    out = np.empty((len(order), 2), dtype=np.int64, order="F")  # contiguous columns: one layout for numba
    out[:, 0], out[:, 1] = lo[order], hi[order]
    return out


def _index_numpy(pts: np.ndarray, cell_m: float):
    return cKDTree(pts)


def _pairs_numpy(index, r_m: float) -> np.ndarray:
    return index.query_pairs(r_m, output_type="ndarray")


def _near_numpy(index, q: np.ndarray, r_m: float) -> tuple[np.ndarray, np.ndarray]:
    m = cKDTree(q).sparse_distance_matrix(index, r_m, output_type="ndarray")
    return m["i"], m["j"]


def _closest_numpy(pts: np.ndarray, cell_m: float) -> float:
    dd, _ = cKDTree(pts).query(pts, k=2)
    return float(dd[:, 1].min())


@dataclass(frozen=True)
class Kernel:
    """The compiled or numpy versions of the per-sub-step and per-period passes.

    Besides the sub-step and the leg switches after it (``step``): ``stale`` (the Verlet-list
    check), ``outside``, ``out_of_lane`` and ``opposite`` (the containment and lane checks of
    `skydesign.simulate.metrics.Volumes` and `skydesign.simulate.metrics.opposite_separation`),
    ``yielding`` and ``weights`` (the right of way, give-way factor and pair gains of
    `skydesign.simulate.yielding`), and the neighbour search: ``index(pts, cell_m)`` indexes
    points, ``pairs(index, r_m)`` gives every pair of them within ``r_m`` (rows into ``pts``, any
    order), ``near(index, q, r_m)`` every ``(i, j)`` with ``|q_i - pts_j| <= r_m``,
    ``closest(pts, cell_m)`` the least distance between two points, ``canonical`` is
    `canonical_pairs`. The
    numpy versions use k-d trees, the compiled ones a cell grid (`skydesign.simulate._grid`): the
    same pairs. The compiled containment and lane checks skip the UAVs that a margin measured at an
    earlier check proves still inside (``until``, per slot, `metrics.MARGIN_M`; reset when the leg
    changes); the numpy ones check every UAV: the same flags.
    """

    name: str
    step: Callable[..., tuple[float, float]]  # (sub, switch, now_s) -> (step_min, step_cross): `step_numpy`
    stale: Callable[..., bool]
    outside: Callable[..., np.ndarray]  # (volumes, p, live, airway, node2, node, airway2, vm, until, now_s) -> bool array
    out_of_lane: Callable[..., tuple[np.ndarray, float]]  # (volumes, p, live, F, legs, hand, vm, until, now_s) -> (bool array, depth)
    opposite: Callable[..., float]  # (p, live, F, I, J, r_a) -> least distance
    yielding: Callable[..., tuple[np.ndarray, np.ndarray]]  # (p, v, A, t, cw, s_lo, kind, live, vm, I, J, lrate, r_s, r_a, hand, paper_rotary) -> (local, vl)
    weights: Callable[..., tuple]  # (IX, JX, IP, JP, pr, local, ak) -> (wf_i, wf_j, wn_i, wn_j, wq_i, wq_j)
    index: Callable[..., Any] = _index_numpy
    pairs: Callable[..., np.ndarray] = _pairs_numpy
    near: Callable[..., tuple[np.ndarray, np.ndarray]] = _near_numpy
    closest: Callable[..., float] = _closest_numpy
    canonical: Callable[..., np.ndarray] = canonical_pairs


def switch_numpy(rows, now_s, idx, ptr, seq, seq_start, status, t_arrive, p, live, prev, until_vol, until_lane, vec, sca,
                 ints, L_vec, L_sca, L_ints, arrived):
    """Slots ``rows`` (of UAVs ``idx``) finished their leg at ``now_s``: each UAV's leg pointer ``ptr``
    into ``seq`` moves on; past its last leg (``seq_start``) the UAV has arrived (``status`` set to
    ``arrived``, ``t_arrive``, its fleet position ``p`` NaN, its slot not ``live``), else its slot's leg
    (``vec, sca, ints``, stacked as `legs.LegRows`) becomes the next leg's row of the leg table
    (``L_vec, L_sca, L_ints``) and ``prev`` the leg it finished. The slots' ``until_vol, until_lane``
    (the checks' margins, `Kernel`) are reset."""
    until_vol[rows] = -np.inf
    until_lane[rows] = -np.inf
    g = idx[rows]
    ptr[g] += 1
    done = ptr[g] >= seq_start[g + 1]
    if np.any(done):
        gd = g[done]
        status[gd] = arrived
        t_arrive[gd] = now_s
        live[rows[done]] = False
        p[gd] = np.nan
    keep = rows[~done]
    if len(keep):
        at = ptr[idx[keep]]
        LegRows(vec, sca, ints).put(keep, LegRows(L_vec, L_sca, L_ints), seq[at])
        prev[keep] = seq[at - 1]


def step_numpy(sub, switch, now_s):
    """One sub-step, `substep_numpy` on the arguments ``sub``, then `switch_numpy` (arguments
    ``switch`` after ``rows, now_s``) for the UAVs that finished their leg; ``(step_min, step_cross)``."""
    step_min, step_cross = substep_numpy(*sub)
    rows = np.flatnonzero(sub[-2])
    if len(rows):
        switch_numpy(rows, now_s, *switch)
    return step_min, step_cross


def _outside_numpy(volumes, p, live, airway, node2, node, airway2, vm=None, until=None, now_s=None):
    """Every live UAV checked (no margins: ``vm, until, now_s`` are the compiled pass's)."""
    return volumes.outside(p, live, airway, node2, node, airway2)


def _out_of_lane_numpy(volumes, p, live, F, legs, hand, vm=None, until=None, now_s=None):
    """Every live UAV checked (no margins: ``vm, until, now_s`` are the compiled pass's)."""
    return volumes.out_of_lane(p, live, F, legs, hand)


#: The leg fields the compiled lane check reads, of each UAV's leg and of the leg table (the leg flown before).
_LANE_FIELDS = ("A", "n", "b", "kind", "cyl_R", "cw", "lat_lo", "lat_hi", "b_lo", "b_hi", "node")


def _grid_passes():
    """``index, pairs, near, closest`` on the compiled cell grid."""
    from skydesign.simulate import _grid as grid

    def index(pts, cell_m):
        return (pts,) + tuple(grid.grid_build(pts, float(cell_m))) + (float(cell_m),)

    def pairs(ix, r_m):
        pts, order, keys, _, _, nx, ny, cell = ix
        return grid.grid_pairs(pts, order, keys, nx, ny, cell, float(r_m))

    def near(ix, q, r_m):
        pts, order, keys, x0, y0, nx, ny, cell = ix
        return grid.grid_cross(np.ascontiguousarray(q, dtype=float), pts, order, keys, x0, y0, nx, ny, cell, float(r_m))

    def closest(pts, cell_m):
        order, keys, _, _, nx, ny = grid.grid_build(pts, float(cell_m))
        d = float(grid.grid_closest(pts, order, keys, nx, ny, float(cell_m)))
        return d if np.isfinite(d) else _closest_numpy(pts, cell_m)  # no pair within a cell: the tree

    return index, pairs, near, closest, grid.canonical_pairs_numba


def choose(n_uavs: int, periods: float = 0.0) -> Kernel:
    """The passes to use: compiled (``name == "numba"``) or numpy.

    ``SKYDESIGN_SIM_KERNEL=numpy`` or ``numba`` forces one (``numba`` without numba installed
    falls back to numpy); ``auto`` (default) uses numba when installed and
    ``n_uavs >= AUTO_MIN_UAVS`` or the run is expected to last ``periods >= AUTO_MIN_PERIODS``
    control periods. The results are the same either way.
    """
    want = os.environ.get(KERNEL_ENV, "auto").strip().lower() or "auto"
    small = n_uavs < AUTO_MIN_UAVS and periods < AUTO_MIN_PERIODS
    if want == "numpy" or (want == "auto" and small) or not numba_available():
        return Kernel("numpy", step_numpy, stale_numpy, _outside_numpy, _out_of_lane_numpy, opposite_separation,
                      yielding_numpy, weights_numpy)
    from skydesign.simulate import _compiled as compiled
    from skydesign.simulate.metrics import CONTAIN_TOL_M

    if compiled_cache_is_empty(compiled.step_numba):
        log.info("simulate: compiling the simulator's kernel for this machine (numba, once: about half a minute on "
                 "2 cores; later runs load it from its cache)")

    def outside(vol, p, live, airway, node2, node, airway2, vm, until, now_s):
        return compiled.outside_numba(p, live, airway, node2, node, airway2, vol.O, vol.t, vol.n, vol.b, vol.length_m,
                               vol.half_width_m, float(vol.half_height_m), vol.centre, vol.r_IT, vol.half_h_IT,
                               CONTAIN_TOL_M, vm, until, float(now_s))

    def out_of_lane(vol, p, live, F, legs, hand, vm, until, now_s):
        own = tuple(F[k] for k in _LANE_FIELDS)
        table = tuple(getattr(legs, k) for k in _LANE_FIELDS)
        args = (p, live, *own, F["cw_in"], F["cw_out"], F["prev"], *table, vol.O, vol.t, vol.n, vol.b, vol.length_m,
                vol.lane_lo_m, vol.lane_hi_m, float(vol.half_height_m), vol.centre, vol.r_IT, vol.half_h_IT, float(hand),
                CONTAIN_TOL_M, vm, until, float(now_s))
        return compiled.out_of_lane_numba(*args)

    def opposite(p, live, F, I, J, r_a):
        return float(compiled.opposite_numba(p, live, F["A"], F["t"], F["cw"], F["s_lo"], F["s_hi"], F["cw_in"], F["cw_out"],
                                      F["opposed"], I, J, float(r_a)))

    return Kernel("numba", compiled.step_numba, compiled.stale_numba, outside, out_of_lane, opposite,
                  compiled.yielding_numba, compiled.pair_weights_numba, *_grid_passes())
