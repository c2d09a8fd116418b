"""How rules name what they are about in labels and messages: numbers, nodes, airways seen from a
node, volumes, the angle between two airways."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from skydesign.network import KIND_NAMES

if TYPE_CHECKING:
    from skydesign.rules.check import VolumeRef


def fmt(x: float) -> str:
    """A length for a message: at most three decimals, no trailing zeros."""
    return f"{x:.3f}".rstrip("0").rstrip(".") if abs(x) < 1e6 else f"{x:.4g}"


def airway_from(net, e: int, node: int) -> str:
    """Airway ``e`` named from ``node``: ``"16-7"`` for the airway from node 16 to node 7."""
    u, v = net.edges[e]
    far = v if u == node else u
    return f"{net.node_ids[node]}-{net.node_ids[far]}"


def node_title(net, v: int) -> str:
    """``hub 16``, ``connection 3``, ``termination 9``."""
    return f"{KIND_NAMES[net.kind[v]]} {net.node_ids[v]}"


def volume_name(net, ref: VolumeRef) -> str:
    """``carriageway 1>2``, ``connector 1-7`` or ``intersection 5``."""
    if ref.airway < 0:
        return f"intersection {net.node_ids[ref.node]}"
    if ref.side < 0:
        return f"connector {net.airway_name(ref.airway)}"
    a, b = _carriageway_ends(net, ref)
    return f"carriageway {net.node_ids[a]}>{net.node_ids[b]}"


def volume_where(net, ref: VolumeRef) -> dict:
    """``{"intersection": id}``, ``{"connector": [u, v]}`` or ``{"carriageway": [from, to]}``."""
    if ref.airway < 0:
        return {"intersection": net.node_ids[ref.node]}
    if ref.side < 0:
        return {"connector": net.airway_ids(ref.airway)}
    a, b = _carriageway_ends(net, ref)
    return {"carriageway": [net.node_ids[a], net.node_ids[b]]}


def _carriageway_ends(net, ref: VolumeRef):
    """(from, to) node indices of a carriageway, in its direction."""
    u, v = net.edges[ref.airway]
    return (u, v) if ref.side == 0 else (v, u)


def pair_angle(net, node: int, e: int, e2: int) -> float:
    """The angle θ (rad) at ``node`` between airways ``e`` and ``e2``: 2 asin(‖u_e − u_e2‖ / 2)."""
    def unit(a):
        u, w = net.edges[a]
        vec = net.xyz[w if u == node else u] - net.xyz[node]
        return vec / max(float(np.linalg.norm(vec)), 1e-300)

    return 2.0 * math.asin(min(1.0, float(np.linalg.norm(unit(e) - unit(e2))) / 2.0))


def radius_message(what: str, check, i: int, net) -> tuple[str, str]:
    """(what failed, how to fix it) of a rule that asks for a node's ``r_IT`` (P3, C4, T, V):
    ``what`` then where and the radius the node has."""
    v, req = int(check.node[i]), float(check.required[i])
    op = at_least(check, i)
    return (f"{what} at {node_title(net, v)}; it is {fmt(float(check.actual[i]))} m",
            f"enlarge r_IT at node {net.node_ids[v]} to {op} {fmt(req)} m")


def at_least(check, i: int) -> str:
    """``more than`` for a strict instance, ``at least`` otherwise."""
    return "more than" if check.strict[i] else "at least"
