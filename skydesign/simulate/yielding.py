"""Who yields to whom: the local right of way at rotary islands, the give-way factor on the line
term and the gains of the listed pairs.

All three are evaluated once per control period, before the sub-steps (`skydesign.simulate.step`).
`yielding_numpy` and `weights_numpy` are the references; the compiled kernel's ``yielding`` and
``weights`` (`skydesign.simulate._compiled`) repeat them operation by operation (the dot products
spelled out by `control.dot3`), so both give the same numbers bit for bit.
"""

from __future__ import annotations

import numpy as np

from skydesign.simulate.control import NORM_FLOOR_M, bump, dot3
from skydesign.simulate.legs import RING


def right_of_way(p: np.ndarray, A: np.ndarray, t: np.ndarray, cw: np.ndarray, s_lo: np.ndarray,
                 kind: np.ndarray) -> np.ndarray:
    """Local right of way at rotary islands (higher goes first), from each UAV's position and leg.

    A UAV leaving the ring (on its next airway, still inside the cylinder) goes before the ring,
    and the ring goes before UAVs approaching it: entering traffic yields to circulating traffic,
    which yields to leaving traffic. Without this order, UAVs entering, circulating and leaving a
    busy ring push against each other in a cycle and the ring locks (measured: a 4-arm hub at 200
    UAVs). Like a UAV's own priority, right of way does not switch avoidance off: the UAV that
    has it keeps a shorter barrier (outer edge halfway through the band), so separation is mutual
    near ``2 r_s``.
    """
    leaving = (cw >= 0) & (dot3(p - A, t) < s_lo)
    return np.where(kind == RING, 1, np.where(leaving, 2, 0))


def give_way(xi: np.ndarray, t: np.ndarray, ring: np.ndarray, A: np.ndarray, local: np.ndarray, I: np.ndarray,
             J: np.ndarray, live: np.ndarray, r_s: float, r_a: float, hand: float = 1.0) -> np.ndarray:
    """The factor (n,) on each UAV's line term: a UAV that gives way does not press on.

    A UAV that yields under the local right of way (`right_of_way`) to a UAV *ahead* of it (along its
    own direction of travel ``t``) within the avoidance band fades its line term by
    ``1 - sigma(x; 2 r_s, r_a) max(0, cos)`` (``x = |xi_i - xi_j|``, ``cos`` the angle between ``t``
    and the direction to the other UAV: zero at ``2 r_s`` straight ahead, one at ``r_a`` or abeam;
    continuous), the smallest over such pairs; the avoidance and curb terms are unchanged. Without it, a ring UAV
    that yields to a leaving UAV but whose own exit lies across the leaving lane kept pushing along
    the ring into it; pinned between that UAV and the outer wall (which it cannot yield through),
    it stopped the leaving UAV behind it, and that one the ring: the rotary lock
    (measured on hub6x3 at 1,200-2,400 UAVs: the head of the stopped leaving queue 2.3 m behind
    two ring UAVs at 1.5 m from the wall). Fading, the yielding UAV is pushed back by the barrier
    and opens the way. The order (entering < ring < leaving) has no cycle, so neither does this.
    ``hand``: +1 rings turn counter-clockwise, -1 clockwise.
    """
    g = np.ones(len(xi))
    differ = local[I] != local[J]  # only a pair with a right of way between them can give way
    if not np.any(differ):
        return g
    I, J = I[differ], J[differ]
    if np.any(ring):  # the ring tangent at xi (the legs' t of a ring is set by the sub-step)
        rr = xi[ring, :2] - A[ring, :2]
        r = np.maximum(np.sqrt(rr[:, 0] * rr[:, 0] + rr[:, 1] * rr[:, 1]), NORM_FLOOR_M)
        t = t.copy()
        t[ring] = np.column_stack([-hand * rr[:, 1] / r, hand * rr[:, 0] / r, np.zeros(len(r))])
    lv = live[I] & live[J]
    d = np.take(xi, J, axis=0) - np.take(xi, I, axis=0)
    x = np.sqrt(dot3(d, d))
    band = lv & (x < r_a)
    if not np.any(band):
        return g
    sigma = bump(x, 2.0 * r_s, r_a)[0]
    xs = np.maximum(x, NORM_FLOOR_M)
    ahead_i = np.maximum(dot3(d, np.take(t, I, axis=0)) / xs, 0.0)  # cos, J ahead of I
    ahead_j = np.maximum(-dot3(d, np.take(t, J, axis=0)) / xs, 0.0)
    i_gives = band & (local[I] < local[J])
    j_gives = band & (local[J] < local[I])
    np.minimum.at(g, I[i_gives], 1.0 - (sigma * ahead_i)[i_gives])
    np.minimum.at(g, J[j_gives], 1.0 - (sigma * ahead_j)[j_gives])
    return g


def yielding_numpy(p, v, A, t, cw, s_lo, kind, live, vm, I, J, lrate, r_s, r_a, hand, paper_rotary):
    """The local right of way of each UAV (`right_of_way`; all 0 with ``paper_rotary``) and the speed
    of its line term: ``vm`` times the give-way factor (`give_way`) on the filtered positions
    ``xi = p + v / lrate`` and the pairs ``I, J``."""
    local = np.zeros(len(p), dtype=np.int64) if paper_rotary else right_of_way(p, A, t, cw, s_lo, kind)
    xi = p + v / lrate
    return local, vm * give_way(xi, t, kind == RING, A, local, I, J, live, r_s, r_a, hand)


def weights_numpy(IX, JX, IP, JP, pr, local, ak) -> tuple:
    """The gains of the listed pairs (`step.pair_weights`): ``(wf_i, wf_j, wn_i, wn_j, wq_i, wq_j)``.

    On the pairs ``IX, JX`` (filtered positions) a UAV yields in the whole avoidance band (``wf``)
    unless it has priority ``pr`` or the local right of way ``local`` (higher goes first); then it
    keeps only the inner barrier (``wn``). On ``IP, JP`` (true positions) the lag barrier is mutual
    (``wq``). ``ak`` is each UAV's avoidance gain.
    """
    full_i = (pr[IX] <= pr[JX]) & (local[IX] <= local[JX])
    full_j = (pr[JX] <= pr[IX]) & (local[JX] <= local[IX])
    aki, akj = ak[IX], ak[JX]
    return aki * full_i, akj * full_j, aki * ~full_i, akj * ~full_j, ak[IP], ak[JP]
