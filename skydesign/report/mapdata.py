"""What the report's map and replay draw: compact arrays for the inline canvas script.

Pure functions from a design (and its violations) to plain dicts of lists, rounded to a precision
that keeps the file small and the drawing to scale (a thousandth of ``r_a``).
"""

from __future__ import annotations

import math

import numpy as np

#: Colours by rule (intersections: P3, C4, T, V; airways: P1, P4) and by status. Shared with the legend.
RULE_COLOURS = {
    "P1": "#5b8fc7",
    "P4": "#e08a2e",
    "P3": "#8a5cc2",
    "C4": "#9c6b3f",
    "T": "#3e9e6a",
    "V": "#2a9aa6",
    "X": "#c2410c",
    "": "#8a8f98",
}
PASS_COLOUR = "#5f9e7c"
FAIL_COLOUR = "#d62839"

#: Rules whose failure is about the node's radius / the airway's strip alone.
NODE_RULES = ("P3", "C4", "T", "V")
AIRWAY_RULES = ("P1", "P4")


def precision_digits(r_a: float) -> int:
    """Decimals that keep a thousandth of ``r_a`` (at least millimetres for r_a of a few metres)."""
    return max(1, 3 - int(math.floor(math.log10(max(r_a, 1e-9)))))


def _round(values, digits: int) -> list:
    arr = np.round(np.asarray(values, dtype=float), digits)
    out = arr.tolist()
    return [None if (isinstance(v, float) and not math.isfinite(v)) else (int(v) if float(v).is_integer() else v) for v in out]


def airway_index(network) -> dict:
    """(node index, node index) sorted -> airway index."""
    return {(int(min(u, v)), int(max(u, v))): e for e, (u, v) in enumerate(network.edges)}


def violation_elements(violation, network, pairs: dict) -> tuple[list, list]:
    """Node and airway indices a violation is about (the ones to paint red)."""
    where = violation.where or {}
    idx = network.index
    nodes, airways = [], []

    def node(n):
        if n in idx:
            nodes.append(idx[n])

    def airway(ab):
        if ab and len(ab) == 2 and ab[0] in idx and ab[1] in idx:
            a, b = idx[ab[0]], idx[ab[1]]
            e = pairs.get((min(a, b), max(a, b)))
            if e is not None:
                airways.append(e)

    if "node" in where:
        node(where["node"])
    for n in where.get("nodes", ()):
        node(n)
    if "airway" in where:
        airway(where["airway"])
    for ab in where.get("airways", ()):
        airway(ab)
    for vol in where.get("volumes", ()):
        if "intersection" in vol:
            node(vol["intersection"])
        for key in ("carriageway", "connector"):
            if key in vol:
                airway(vol[key])
    if violation.rule in NODE_RULES and nodes:
        airways = []
    elif violation.rule in AIRWAY_RULES and airways:
        nodes = []
    return nodes, airways


def focus_of(nodes: list, airways: list, design) -> tuple[float, float, float] | None:
    """Centre (x, y) and a radius (m) that frame the elements of a violation on the map."""
    net = design.network
    pts, rad = [], []
    for v in nodes:
        pts.append(net.xyz[v, :2])
        rad.append(float(design.r_IT[v]))
    for e in airways:
        a, b = net.xyz[net.edges[e], :2]
        pts.extend([a, b])
        rad.append(float(design.w[e]))
    if not pts:
        return None
    pts = np.asarray(pts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = (lo + hi) / 2
    r = max(float(np.max(hi - lo)) / 2 + max(rad), 4 * design.params.r_a)
    return float(centre[0]), float(centre[1]), r


def map_data(design, node_binding, airway_binding, violations) -> dict:
    """The arrays the canvas draws: nodes, airways, their colours by rule and by pass/fail."""
    net = design.network
    digits = precision_digits(design.params.r_a)
    pairs = airway_index(net)
    bad_nodes = np.zeros(net.n_nodes, dtype=bool)
    bad_airways = np.zeros(net.n_airways, dtype=bool)
    for v in violations:
        nodes, airways = violation_elements(v, net, pairs)
        bad_nodes[nodes] = True
        bad_airways[airways] = True
    rules = sorted({str(b or "") for b in node_binding} | {str(b or "") for b in airway_binding})
    code = {r: i for i, r in enumerate(rules)}
    xy = net.xyz[:, :2]
    x0, y0, x1, y1 = net.bounds
    pad = float(np.max(design.r_IT)) if net.n_nodes else 0.0
    return {
        "bounds": _round([x0 - pad, y0 - pad, x1 + pad, y1 + pad], digits),
        "r_a": float(design.params.r_a),
        "rules": rules,
        "rule_colours": [RULE_COLOURS.get(r, RULE_COLOURS[""]) for r in rules],
        "pass_colour": PASS_COLOUR,
        "fail_colour": FAIL_COLOUR,
        "nodes": {
            "id": list(net.node_ids),
            "x": _round(xy[:, 0], digits),
            "y": _round(xy[:, 1], digits),
            "z": _round(net.xyz[:, 2], digits),
            "r": _round(design.r_IT, digits),
            "kind": net.kind.astype(int).tolist(),
            "rule": [code[str(b or "")] for b in node_binding],
            "fail": bad_nodes.astype(int).tolist(),
        },
        "airways": {
            "u": net.edges[:, 0].astype(int).tolist(),
            "v": net.edges[:, 1].astype(int).tolist(),
            "s": _round(design.r_IS, digits),
            "a": _round(design.r_AW, digits),
            "vert": net.vertical.astype(int).tolist(),
            "D": _round(design.D, digits),
            "rule": [code[str(b or "")] for b in airway_binding],
            "fail": bad_airways.astype(int).tolist(),
        },
        "kinds": ["termination", "connection", "hub"],
    }


def replay_data(design, t_s, positions, modes=None, mode_names=(), max_values: int = 600_000) -> dict | None:
    """Decimated UAV positions for the replay: ``positions`` (T, N, 2|3) in the design's metres, NaN
    where a UAV is not in the air. Frames are thinned to keep at most ``max_values`` numbers
    (the replay is for small and medium runs; None when there is nothing to show)."""
    if positions is None or t_s is None:
        return None
    pos = np.asarray(positions, dtype=float)
    t = np.asarray(t_s, dtype=float)
    if pos.ndim != 3 or pos.shape[0] == 0 or pos.shape[0] != len(t):
        return None
    T, N = pos.shape[:2]
    step = max(1, int(math.ceil(2 * T * N / max_values)))
    keep = np.arange(0, T, step)
    pos = pos[keep, :, :2]
    t = t[keep]
    q = 10.0 ** -precision_digits(design.params.r_a) * 10  # a hundredth of r_a
    flat = pos.reshape(-1)
    ints = np.where(np.isfinite(flat), np.round(flat / q), np.nan)
    xy = [None if not math.isfinite(v) else int(v) for v in ints.tolist()]
    out = {"t": _round(t, 3), "n": int(N), "q": q, "xy": xy, "step": step}
    if modes is not None:
        m = np.asarray(modes)
        if m.shape[:2] == (T, N):
            out["mode"] = m[keep].reshape(-1).astype(int).tolist()
            out["mode_names"] = list(mode_names)
    return out
