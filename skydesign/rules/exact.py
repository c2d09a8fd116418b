"""The exact check X: every two foreign volumes more than ``r_a`` apart, measured between the
actual volumes (`skydesign.geometry.exact_clearances`), with the exact method's forms of T (every
mouth) and V (the connector fits), and X's label and message."""

from __future__ import annotations

import math

import numpy as np

from skydesign.design import Design
from skydesign.geometry import clearance_cutoff_m, clearance_pieces, exact_clearances
from skydesign.rules.added import level_ends, vertical_ends
from skydesign.rules.check import Check, volume_ref
from skydesign.rules.codes import RuleCode
from skydesign.rules.names import airway_from, fmt, node_title, pair_angle, volume_name
from skydesign.rules.paper import p3_degenerate, p3_required


def x_check(design: Design):
    """Rule X: every foreign volume pair closer than 2 r_a, with its exact clearance.

    ``clearance > r_a + frame.slack_m(max r_IT)``: in a map frame, the disks cut out of the airways
    may cover a strip that wide beyond the ground's (`skydesign.crs.LocalFrame.slack_m`; 0 in metres).
    Returns (check, clearances); the check's ``node`` and ``node2`` are volume indices.
    """
    cl = exact_clearances(design)
    return x_rows(design, cl.a, cl.b, cl.clearance), cl


def x_pieces(design: Design, vol):
    """`x_check`'s check in consecutive pieces (`skydesign.geometry.clearance_pieces` of the volumes
    ``vol`` at the cut-off 2 r_a): their instances, in order, are its."""
    for a, b, clearance in clearance_pieces(design, vol, clearance_cutoff_m(design.params)):
        yield x_rows(design, a, b, clearance)


def x_rows(design: Design, a: np.ndarray, b: np.ndarray, clearance: np.ndarray) -> Check:
    """The X instances of the volume pairs (a, b) at their exact ``clearance``."""
    k = len(a)
    required = design.params.r_a + design.network.frame.slack_m(design.r_IT.max(initial=0.0))
    return Check(RuleCode.X, "clearance", np.full(k, required), clearance, True, a, np.full(k, -1), node2=b)


def t_all_mouths(design: Design) -> Check:
    """T at every level airway end: ``r_IT_v >= w_e`` (the exact method has no P3 to hold the mouths)."""
    node, airway = level_ends(design.network)
    return Check(RuleCode.T, "r_IT", design.w[airway], design.r_IT[node], False, node, airway)


def v_fit(design: Design) -> Check:
    """V, the connector fits its intersection: ``r_IT_v >= D_e/2`` at every vertical connector end."""
    node, airway, _ = vertical_ends(design.network)
    return Check(RuleCode.V, "r_IT", design.D[airway] / 2.0, design.r_IT[node], False, node, airway)


def degenerate_fork(design: Design, e: int, e2: int):
    """(node, θ) when level airways ``e`` and ``e2`` meet at a node as a degenerate pair
    (`skydesign.rules.paper.p3_degenerate`), else None."""
    net = design.network
    if e < 0 or e2 < 0 or e == e2 or net.vertical[e] or net.vertical[e2]:
        return None
    shared = set(net.edges[e].tolist()) & set(net.edges[e2].tolist())
    if len(shared) != 1:
        return None
    node = shared.pop()
    theta = pair_angle(net, node, e, e2)
    req = p3_required(design.params.r_a, design.w[e], design.w[e2], design.D[e], design.D[e2], np.sin(theta / 2.0))
    shorter = min(float(net.length_m[e]), float(net.length_m[e2]))
    return (node, theta) if p3_degenerate(float(req), shorter) else None


def x_label(check: Check, i: int, net, volumes=None) -> str:
    a, b = volume_ref(volumes, int(check.node[i])), volume_ref(volumes, int(check.node2[i]))
    return f"X[{volume_name(net, a)} | {volume_name(net, b)}]"


def x_message(check: Check, i: int, design: Design, volumes=None) -> tuple[str, str]:
    net = design.network
    ra, rb = volume_ref(volumes, int(check.node[i])), volume_ref(volumes, int(check.node2[i]))
    a, b = volume_name(net, ra), volume_name(net, rb)
    act = fmt(float(check.actual[i]))
    fork = degenerate_fork(design, ra.airway, rb.airway)
    if fork is not None:
        node, theta = fork
        return (f"airways {airway_from(net, ra.airway, node)} and {airway_from(net, rb.airway, node)} leave "
                f"{node_title(net, node)} at {math.degrees(theta):.2g}°: they overlap ({a} and {b} are {act} m apart, "
                f"and no intersection short of the shorter airway's end separates them)",
                "merge them or move one (open the angle between them)")
    return (f"{a} and {b} are {act} m apart; UAVs in them must be more than r_a = {fmt(float(check.required[i]))} m apart",
            "enlarge the intersection between them, widen the isolation strip, or move the airways apart")
