"""Sizing: the least strip widths and intersection radii that make a network safe.

With ``r_a, r_AW, h_AW, r_t`` fixed every requirement grows with the strip widths, so there is a
componentwise-least design (docs/model.md §4):

1. ``r_IS_e = max(r_a, r_a / sin(θ/2) at each connection end) + margin`` (P1, P4);
2. ``r_IT_v = max(P3 bound + margin, r_t + margin, w_e, V bound (+ margin))`` (P3, C4, T, V);
3. ``h_IT_v = h_AW``.

C1–C3 and P2 then only test that least design: if it fails them, no design with these parameters
exists, and the violations say where and by how much. `convex_least_design` states the same as a
cvxpy/Clarabel program (a test checks the two agree); `skydesign.sizing.widest` finds the widest
carriageways (capacity mode) by a vectorised bisection per constraint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skydesign.design import Design
from skydesign.network import TERMINATION, Network
from skydesign.params import Params
from skydesign.rules.added import least_h_IT, level_ends, t_required_nodes, v_required, vertical_ends
from skydesign.rules.codes import RuleCode
from skydesign.rules.paper import connection_pairs, p3_degenerate, p3_pairs, p3_required, p4_required


# --------------------------------------------------------------------------- closed form
def least_strips(network: Network, params: Params) -> tuple[np.ndarray, np.ndarray]:
    """Least r_IS per airway and its binding rule (P1 or P4)."""
    m = network.n_airways
    r_IS = np.full(m, params.r_a + params.margin)
    binding = np.full(m, RuleCode.P1, dtype=object)
    node, j, k, sin_half = connection_pairs(network)
    req = p4_required(params.r_a, sin_half) + params.margin
    for airway in (j, k):
        top = np.full(m, -np.inf)
        np.maximum.at(top, airway, req)
        better = top > r_IS
        r_IS = np.where(better, top, r_IS)
        binding[better] = RuleCode.P4
    return r_IS, binding


@dataclass(frozen=True)
class NodeRules:
    """The per-node requirement terms of one network, grouped by node for fast re-evaluation."""

    p3_node: np.ndarray
    p3_j: np.ndarray
    p3_k: np.ndarray
    p3_sin: np.ndarray
    t_node: np.ndarray
    t_airway: np.ndarray
    v_node: np.ndarray
    v_airway: np.ndarray
    v_with_level: np.ndarray
    c4: np.ndarray


def node_rules(network: Network, params: Params, w: np.ndarray, D: np.ndarray) -> NodeRules:
    node, j, k, sin_half = p3_pairs(network, params.r_a, w, D)
    t_node, t_airway = level_ends(network)
    sel = t_required_nodes(network)
    v_node, v_airway, v_with_level = vertical_ends(network)
    return NodeRules(node, j, k, sin_half, t_node[sel], t_airway[sel], v_node, v_airway, v_with_level,
                      network.kind != TERMINATION)


def _p3_terms(network: Network, params: Params, rules: NodeRules, w: np.ndarray, D: np.ndarray):
    """(requirement + margin, length of the shorter airway) of every P3 pair."""
    j, k = rules.p3_j, rules.p3_k
    req = p3_required(params.r_a, w[j], w[k], D[j], D[k], rules.p3_sin) + params.margin
    return req, np.minimum(network.length_m[j], network.length_m[k])


def node_radii(network: Network, params: Params, r_IS: np.ndarray, r_AW) -> tuple[np.ndarray, np.ndarray]:
    """Least r_IT per node (margins included) and the binding rule, for strips ``r_IS`` and widths ``r_AW``.

    ``r_AW`` is a scalar or one value per airway. A *degenerate* pair, whose P3 radius would reach
    past the end of the shorter of its two airways (`skydesign.rules.paper.p3_degenerate`), does not set the
    radius: no intersection separates those airways, P3 fails there and names them; the node keeps
    what its other airways need (at least every mouth, ``w``), so radii stay bounded by the network.
    """
    r_AW = np.broadcast_to(np.asarray(r_AW, dtype=float), r_IS.shape)
    w = r_AW + r_IS / 2.0
    D = np.hypot(params.h_AW, 2.0 * r_AW + r_IS)
    rules = node_rules(network, params, w, D)
    n = network.n_nodes
    r_IT = np.zeros(n)
    binding = np.full(n, "", dtype=object)
    p3, shorter = _p3_terms(network, params, rules, w, D)
    degenerate = p3_degenerate(p3, shorter)
    he_node, he_airway = level_ends(network)
    at_degenerate = np.isin(he_node, rules.p3_node[degenerate])
    terms = [
        (RuleCode.P3, rules.p3_node[~degenerate], p3[~degenerate]),
        (RuleCode.P3, he_node[at_degenerate], w[he_airway[at_degenerate]]),
        (RuleCode.C4, np.flatnonzero(rules.c4), np.full(int(rules.c4.sum()), params.r_t + params.margin)),
        (RuleCode.T, rules.t_node, w[rules.t_airway]),
        (RuleCode.V, rules.v_node, v_required(params.r_a, D[rules.v_airway], rules.v_with_level) + np.where(rules.v_with_level, params.margin, 0.0)),
    ]
    for rule, node, req in terms:
        top = np.full(n, -np.inf)
        np.maximum.at(top, node, req)
        better = top > r_IT
        r_IT = np.where(better, top, r_IT)
        binding[better] = rule
    return r_IT, binding


def least_design(network: Network, params: Params, r_AW=None) -> tuple[Design, np.ndarray, np.ndarray]:
    """The componentwise-least design by the paper's conditions, with binding rules (r_IS, r_IT)."""
    r_AW = params.r_AW if r_AW is None else r_AW
    r_IS, bind_is = least_strips(network, params)
    r_IT, bind_it = node_radii(network, params, r_IS, r_AW)
    design = Design(
        network=network,
        params=params.with_(r_AW=float(np.max(r_AW))) if np.ndim(r_AW) == 0 else params,
        r_IS=r_IS,
        r_IT=r_IT,
        h_IT=least_h_IT(network, params),  # h_AW, raised where V (stacked connectors) needs it
        r_AW=np.broadcast_to(np.asarray(r_AW, dtype=float), (network.n_airways,)).copy(),
    )
    return design, bind_is, bind_it
