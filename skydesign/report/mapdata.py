"""What the report's map and replay draw: compact arrays for the inline canvas script.

Pure functions from a design (and its violations) to plain dicts of lists, rounded to a precision
that keeps the file small and the drawing to scale (a thousandth of ``r_a``).
"""

from __future__ import annotations

import math

import numpy as np

from skydesign.rules.catalogue import painted_elements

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


def precision_digits(r_a: float) -> int:
    """Decimals that keep a thousandth of ``r_a`` (at least millimetres for r_a of a few metres)."""
    return max(1, 3 - int(math.floor(math.log10(max(r_a, 1e-9)))))


def _round(values, digits: int) -> list:
    arr = np.round(np.asarray(values, dtype=float), digits)
    out = arr.tolist()
    return [None if (isinstance(v, float) and not math.isfinite(v)) else (int(v) if float(v).is_integer() else v) for v in out]


def focus_of(nodes: list, airways: list, design) -> tuple[float, float, float] | None:
    """Centre (x, y) and a radius (m) that frame the elements of a violation on the map.

    A violation has a few elements: Python floats, not arrays (a table of thousands of rows calls it
    once a row)."""
    net = design.network
    ends = [int(x) for e in airways for x in net.edges[e].tolist()]
    pts = [net.xyz[v, :2].tolist() for v in [*nodes, *ends]]
    if not pts:
        return None
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    lo_x, hi_x, lo_y, hi_y = min(xs), max(xs), min(ys), max(ys)
    span = max(hi_x - lo_x, hi_y - lo_y) / 2
    finite = [x for x in [*(float(design.r_IT[v]) for v in nodes), *(float(design.w[e]) for e in airways)] if math.isfinite(x)]
    # the elements' own radii frame them, up to a bound: a degenerate radius must not zoom out to a city
    reach = min(max(finite, default=0.0), max(2 * span, 20 * design.params.r_a))
    r = max(span + reach, 4 * design.params.r_a)
    return (lo_x + hi_x) / 2, (lo_y + hi_y) / 2, r


def network_pad(design) -> float:
    """The margin (m) the map's "fit" leaves round the nodes: room for most intersections, never more than a
    quarter of the network's extent, so that one huge radius does not shrink the network to a dot."""
    net = design.network
    if not net.n_nodes:
        return 0.0
    x0, y0, x1, y1 = net.bounds
    extent = max(x1 - x0, y1 - y0)
    finite = design.r_IT[np.isfinite(design.r_IT)]
    typical = float(np.quantile(finite, 0.9)) if finite.size else 0.0
    width = float(np.max(design.w)) if net.n_airways else 0.0
    room = typical + width
    return room if extent <= 0 else min(room, 0.25 * extent)


def map_data(design, node_binding, airway_binding, violations) -> dict:
    """The arrays the canvas draws: nodes, airways, their colours by rule and by pass/fail."""
    net = design.network
    digits = precision_digits(design.params.r_a)
    bad_nodes = np.zeros(net.n_nodes, dtype=bool)
    bad_airways = np.zeros(net.n_airways, dtype=bool)
    for v in violations:
        nodes, airways = painted_elements(v)
        bad_nodes[nodes] = True
        bad_airways[airways] = True
    rules = sorted({str(b or "") for b in node_binding} | {str(b or "") for b in airway_binding})
    code = {r: i for i, r in enumerate(rules)}
    xy = net.xyz[:, :2]
    x0, y0, x1, y1 = net.bounds
    pad = network_pad(design)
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


# --------------------------------------------------------------------------- what the city allows
#: Colours of the widths an airway can host (none, up to 1/3, 2/3, under the sized width, the sized width).
WIDTH_COLOURS = ("#c0262f", "#f08c3a", "#e9c46a", "#8ab17d", "#2a9d8f")
UNKNOWN_WIDTH_COLOUR = "#8a8f98"
#: Colours of the obstacle causes (`skydesign.sizing.diagnosis.CAUSES`).
CAUSE_COLOURS = {"acute_fork": "#6a3d9a", "short_block": "#1f78b4", "too_close": "#e7298a", "undersized": "#8c564b"}


def width_bins(reference_m: float) -> list[tuple]:
    """(lo, hi, label) of the width classes: 0, (0, r/3), [r/3, 2r/3), [2r/3, r), >= r for r = ``reference_m``."""
    r = reference_m if reference_m > 0 else 1.0
    a, b = r / 3.0, 2.0 * r / 3.0
    return [
        (0.0, 0.0, "no width (0 m)"),
        (0.0, a, f"below {a:.3g} m"),
        (a, b, f"{a:.3g}–{b:.3g} m"),
        (b, r, f"{b:.3g}–{r:.3g} m"),
        (r, math.inf, f"at least {r:.3g} m (the sized width)"),
    ]


def width_class(per_airway: np.ndarray, reference_m: float, cap: float = math.inf) -> np.ndarray:
    """Index into `width_bins` of each airway's hostable width (a limit at ``cap`` means at least ``cap``)."""
    r = reference_m if reference_m > 0 else 1.0
    per = np.asarray(per_airway, dtype=float)
    out = np.where(per <= 0.0, 0, np.where(per < r / 3.0, 1, np.where(per < 2.0 * r / 3.0, 2, np.where(per < r, 3, 4))))
    return np.where((per >= cap) & (per >= r), 4, out).astype(int)


def obstacle_map_data(design, allows) -> dict | None:
    """What the obstacle map draws: airways by the width they can host, failing airways and
    junctions by cause (`skydesign.sizing.diagnosis.CityAllows`). Coordinates are metres with y flipped
    (SVG's y points down). None when there is nothing to show (a feasible design, no widths)."""
    if allows is None or (allows.widths is None and not allows.violations):
        return None
    net = design.network
    x0, y0, x1, y1 = net.bounds
    extent = max(x1 - x0, y1 - y0, 1e-9)
    digits = max(0, 3 - int(math.floor(math.log10(extent))))
    xy = net.xyz[:, :2]
    level = np.flatnonzero(~net.vertical)
    seg = np.concatenate([xy[net.edges[level, 0]], xy[net.edges[level, 1]]], axis=1) * np.array([1, -1, 1, -1])
    seg = np.round(seg, digits)
    reference = design.params.r_AW
    bins = []
    if allows.widths is not None:
        cls = width_class(allows.widths.per_airway[level], reference, allows.widths.cap)
        for k, (_, _, label) in enumerate(width_bins(reference)):
            sel = cls == k
            bins.append({"label": label, "colour": WIDTH_COLOURS[k], "count": int(sel.sum()), "segments": seg[sel].tolist()})
    else:
        bins.append({"label": "width not computed", "colour": UNKNOWN_WIDTH_COLOUR, "count": len(level), "segments": seg.tolist()})
    halos, junctions = [], []
    cause_level = allows.airway_cause[level]
    for cause, colour in CAUSE_COLOURS.items():
        sel = cause_level == cause
        nodes = np.flatnonzero(allows.node_cause == cause)
        if not sel.any() and not len(nodes):
            continue
        halos.append({"cause": cause, "colour": colour, "airways": int(sel.sum()), "junctions": len(nodes),
                      "segments": seg[sel].tolist()})
        for v in nodes:
            junctions.append({"x": round(float(xy[v, 0]), digits), "y": round(-float(xy[v, 1]), digits),
                              "colour": colour, "title": f"node {net.node_ids[v]}: {cause.replace('_', ' ')}"})
    pad = 0.04 * extent
    return {
        "viewbox": [round(x0 - pad, digits), round(-y1 - pad, digits), round(x1 - x0 + 2 * pad, digits), round(y1 - y0 + 2 * pad, digits)],
        "extent": extent,
        "bins": bins,
        "halos": halos,
        "junctions": junctions,
    }
