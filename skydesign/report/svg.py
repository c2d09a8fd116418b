"""Small inline SVG charts for the report (no plotting library, no external resources).

Every function returns an SVG string; text in it is escaped here, so the caller may mark it safe.
"""

from __future__ import annotations

import math

import numpy as np
from markupsafe import escape

MODE_COLOURS = ("#3b7dd8", "#e08a2e", "#3e9e6a", "#8a5cc2", "#c2410c", "#2a9aa6", "#b5a33a", "#9aa3ad")
#: Fixed colours of the simulator's modes (others take the palette in turn); None = not drawn.
MODE_COLOUR_BY_NAME = {"waiting": "#d5d9de", "highway": "#3b7dd8", "transit": "#e08a2e", "rotary": "#3e9e6a",
                       "arrived": None, "waypoint": "#8a5cc2"}


def mode_colours(mode_names) -> list:
    """One colour per mode name (None: not drawn, e.g. arrived UAVs)."""
    out, k = [], 0
    for name in mode_names:
        if str(name) in MODE_COLOUR_BY_NAME:
            out.append(MODE_COLOUR_BY_NAME[str(name)])
        else:
            out.append(MODE_COLOURS[k % len(MODE_COLOURS)])
            k += 1
    return out


def nice_ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    """Round tick values covering [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / max(n, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = min((s * mag for s in (1, 2, 2.5, 5, 10) if s * mag >= raw), default=10 * mag)
    start = math.ceil(lo / step) * step
    out = []
    v = start
    while v <= hi + 1e-9 * step:
        out.append(round(v, 10))
        v += step
    return out


#: Width and height (SVG units) of a character of the charts' 11-unit bold label font, on the wide side.
LABEL_CHAR_W, LABEL_H = 6.7, 13.0


def label_box(x: float, y: float, text: str, anchor: str = "start") -> tuple[float, float, float, float]:
    """The box (x0, y0, x1, y1) a label of the charts' font covers, with its baseline at ``y``."""
    w = LABEL_CHAR_W * len(text) + 2
    x0 = x if anchor == "start" else x - w if anchor == "end" else x - w / 2
    return (x0, y - LABEL_H + 3, x0 + w, y + 3)


def _overlap(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def place_labels(items, area, taken=()) -> list[tuple[float, float, str]]:
    """Positions for labels next to their points that overlap neither each other nor ``taken`` boxes.

    ``items``: (x, y, text) of each point, in SVG units; ``area``: the (x0, y0, x1, y1) the labels must stay
    in. Each label goes to the nearest free slot beside its point (right or left, above or below, stepping
    away one line at a time); when none is free, to the slot that overlaps least. Returns (x, y, anchor)
    per item: the text's anchor point and ``text-anchor``.
    """
    placed = list(taken)
    out = []
    for x, y, text in items:
        slots = []
        for step in range(12):
            for dy in ((-9 - LABEL_H * step), (18 + LABEL_H * step)):
                for dx, anchor in ((9, "start"), (-9, "end")):
                    slots.append((abs(dy) + 0.5 * (anchor == "end"), x + dx, y + dy, anchor))
        best: tuple | None = None
        best_cost = math.inf
        for _, tx, ty, anchor in sorted(slots):
            box = label_box(tx, ty, text, anchor)
            outside = box[0] < area[0] or box[1] < area[1] or box[2] > area[2] or box[3] > area[3]
            cost = sum(_overlap(box, other) for other in placed) + 100 * outside
            if cost < best_cost:
                best, best_cost = (tx, ty, anchor, box), cost
            if cost == 0:
                break
        assert best is not None  # every cost is finite: the first slot is always taken
        tx, ty, anchor, box = best
        placed.append(box)
        out.append((tx, ty, anchor))
    return out


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def bucket_min(t: np.ndarray, y: np.ndarray, buckets: int) -> tuple[np.ndarray, np.ndarray]:
    """Thin a series to at most ``buckets`` points keeping each bucket's minimum (the worst moment)."""
    if len(t) <= buckets:
        return t, y
    edges = np.linspace(0, len(t), buckets + 1).astype(int)
    tt, yy = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        if b <= a:
            continue
        seg = y[a:b]
        if np.all(~np.isfinite(seg)):
            continue
        k = a + int(np.nanargmin(seg))
        tt.append(t[k])
        yy.append(y[k])
    return np.asarray(tt), np.asarray(yy)


def line_chart(_unused, series, hlines=(), xlabel="time (s)", ylabel="", width=760, height=260, title="",
               y_cap=None) -> str:
    """A line chart: ``series`` = [(t, values, label, colour)], ``hlines`` = [(y, label, colour)].

    ``y_cap``: the axis ends there; larger values are drawn at the top edge.
    """
    ml, mr, mt, mb = 58, 16, 22, 38
    pw, ph = width - ml - mr, height - mt - mb
    ts = [np.asarray(t, dtype=float) for t, _, _, _ in series]
    ys = [np.asarray(v, dtype=float) for _, v, _, _ in series]
    finite = np.concatenate([y[np.isfinite(y)] for y in ys] + [np.asarray([h for h, _, _ in hlines], dtype=float)])
    allt = np.concatenate(ts) if ts else np.zeros(0)
    if allt.size == 0 or finite.size == 0:
        return ""
    y0 = min(0.0, float(finite.min()))
    y1 = float(finite.max()) * 1.08 or 1.0
    if y_cap is not None and y1 > y_cap:
        y1 = float(y_cap)
        ys = [np.minimum(y, y1) for y in ys]
    x0, x1 = float(allt.min()), float(allt.max())
    if x1 <= x0:
        x1 = x0 + 1.0

    def sx(v):
        return ml + (v - x0) / (x1 - x0) * pw

    def sy(v):
        return mt + ph - (v - y0) / (y1 - y0) * ph

    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" class="chart" viewBox="0 0 {width} {height}" role="img" aria-label="{escape(title or ylabel)}">']
    parts.append(f'<rect x="{ml}" y="{mt}" width="{pw}" height="{ph}" fill="#fff" stroke="#c8cdd3"/>')
    for v in nice_ticks(y0, y1):
        parts.append(f'<line x1="{ml}" x2="{ml + pw}" y1="{sy(v):.1f}" y2="{sy(v):.1f}" stroke="#eceef1"/>'
                     f'<text x="{ml - 6}" y="{sy(v) + 4:.1f}" text-anchor="end">{_fmt(v)}</text>')
    for v in nice_ticks(x0, x1, 8):
        parts.append(f'<line x1="{sx(v):.1f}" x2="{sx(v):.1f}" y1="{mt + ph}" y2="{mt + ph + 4}" stroke="#888"/>'
                     f'<text x="{sx(v):.1f}" y="{mt + ph + 16}" text-anchor="middle">{_fmt(v)}</text>')
    for (_, _, label, colour), t, y in zip(series, ts, ys):
        tt, yy = bucket_min(t, y, 1200)
        path, pen = [], "M"
        for a, b in zip(tt, yy):
            if not np.isfinite(b):
                pen = "M"
                continue
            path.append(f"{pen}{sx(a):.1f},{sy(b):.1f}")
            pen = "L"
        if path:
            parts.append(f'<path d="{"".join(path)}" fill="none" stroke="{escape(colour)}" stroke-width="1.6"><title>{escape(label)}</title></path>')
    for h, label, colour in hlines:
        parts.append(f'<line x1="{ml}" x2="{ml + pw}" y1="{sy(h):.1f}" y2="{sy(h):.1f}" stroke="{escape(colour)}" stroke-width="1.4" stroke-dasharray="6 4"/>'
                     f'<text x="{ml + pw - 4}" y="{sy(h) - 5:.1f}" text-anchor="end" fill="{escape(colour)}" font-weight="600">{escape(label)}</text>')
    parts.append(f'<text x="{ml + pw / 2}" y="{height - 4}" text-anchor="middle">{escape(xlabel)}</text>')
    parts.append(f'<text transform="translate(14 {mt + ph / 2}) rotate(-90)" text-anchor="middle">{escape(ylabel)}</text>')
    # legend
    lx = ml
    for _, _, label, colour in series:
        parts.append(f'<line x1="{lx}" x2="{lx + 18}" y1="{mt - 9}" y2="{mt - 9}" stroke="{escape(colour)}" stroke-width="2"/>'
                     f'<text x="{lx + 22}" y="{mt - 5}">{escape(label)}</text>')
        lx += 30 + 7 * len(label)
    parts.append("</svg>")
    return "".join(parts)


def mode_strip(t, modes, mode_names, width=760, max_rows=400) -> str:
    """Each UAV's mode over time: one row per UAV, one colour per mode (run-length rectangles)."""
    t = np.asarray(t, dtype=float)
    m = np.asarray(modes)
    if m.ndim != 2 or len(t) == 0 or m.shape[0] != len(t):
        return ""
    T, N = m.shape
    top = int(m.max()) + 1 if m.size else 0
    mode_names = list(mode_names) + [f"mode {k}" for k in range(len(mode_names), top)]
    colours = mode_colours(mode_names)
    rows = min(N, max_rows)
    row_h = max(2.0, min(10.0, 420.0 / rows))
    ml, mr, mt, mb = 58, 16, 8, 56
    pw = width - ml - mr
    ph = rows * row_h
    height = mt + ph + mb
    x0, x1 = float(t[0]), float(t[-1]) if t[-1] > t[0] else float(t[0]) + 1.0
    dt = np.diff(t).mean() if T > 1 else 1.0

    def sx(v):
        return ml + (v - x0) / (x1 - x0) * pw

    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" class="chart" viewBox="0 0 {width} {height:.0f}" role="img" aria-label="mode of each UAV over time">']
    parts.append(f'<rect x="{ml}" y="{mt}" width="{pw}" height="{ph:.1f}" fill="#f7f8fa" stroke="#c8cdd3"/>')
    for i in range(rows):
        col = m[:, i]
        change = np.flatnonzero(np.diff(col) != 0) + 1
        starts = np.concatenate([[0], change])
        ends = np.concatenate([change, [T]])
        y = mt + i * row_h
        for a, b in zip(starts, ends):
            k = int(col[a])
            if k < 0 or k >= len(colours) or colours[k] is None:
                continue
            xa = sx(t[a])
            xb = sx(t[b - 1] + dt) if b - 1 < T else sx(x1)
            parts.append(f'<rect x="{xa:.1f}" y="{y:.1f}" width="{max(xb - xa, 0.5):.1f}" height="{row_h * 0.86:.1f}" fill="{colours[k]}"/>')
    step = max(1, rows // 10)
    for i in range(0, rows, step):
        parts.append(f'<text x="{ml - 6}" y="{mt + i * row_h + row_h:.1f}" text-anchor="end">{i + 1}</text>')
    for v in nice_ticks(x0, x1, 8):
        parts.append(f'<text x="{sx(v):.1f}" y="{mt + ph + 14:.1f}" text-anchor="middle">{_fmt(v)}</text>')
    parts.append(f'<text x="{ml + pw / 2}" y="{mt + ph + 30:.1f}" text-anchor="middle">time (s); rows: UAVs{"" if rows == N else f" (first {rows} of {N})"}</text>')
    lx = ml
    for k, name in enumerate(mode_names):
        if colours[k] is None:
            continue
        parts.append(f'<rect x="{lx}" y="{mt + ph + 40:.1f}" width="12" height="10" fill="{colours[k]}"/>'
                     f'<text x="{lx + 16}" y="{mt + ph + 49:.1f}">{escape(str(name))}</text>')
        lx += 30 + 7 * len(str(name))
    parts.append("</svg>")
    return "".join(parts)


def _segments_path(segments) -> str:
    return "".join(f"M{_fmt(a)} {_fmt(b)}L{_fmt(c)} {_fmt(d)}" for a, b, c, d in segments)


def obstacle_map(data, max_titles: int = 5000) -> str:
    """The "what the city allows" map from `skydesign.report.mapdata.obstacle_map_data`.

    Airways are drawn in the colour of the width they can host; a halo in a cause's colour marks
    the airways that fail, and a dot the junctions. To scale, with a scale bar; one path per class,
    so a city of 100k airways stays a few MB.
    """
    if not data:
        return ""
    vx, vy, vw, vh = data["viewbox"]
    extent = float(data["extent"])
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="{_fmt(vx)} {_fmt(vy)} {_fmt(vw)} {_fmt(vh)}" role="img" '
             'aria-label="map of the widths the airways can host and of the obstacles" '
             'style="width:100%;height:auto;max-height:680px;background:#fff;border:1px solid #d9dde2;border-radius:8px">']
    for h in data["halos"]:
        if h["segments"]:
            parts.append(f'<path d="{_segments_path(h["segments"])}" fill="none" stroke="{escape(h["colour"])}" stroke-opacity="0.6" '
                         f'stroke-width="9" stroke-linecap="round" vector-effect="non-scaling-stroke"><title>{escape(h["cause"].replace("_", " "))}</title></path>')
    for b in data["bins"]:
        if b["segments"]:
            parts.append(f'<path d="{_segments_path(b["segments"])}" fill="none" stroke="{escape(b["colour"])}" stroke-width="2.5" '
                         f'stroke-linecap="round" vector-effect="non-scaling-stroke"><title>{escape(b["label"])}</title></path>')
    r = extent / 180.0
    for k, j in enumerate(data["junctions"]):
        title = f"<title>{escape(j['title'])}</title>" if k < max_titles else ""
        parts.append(f'<circle cx="{_fmt(j["x"])}" cy="{_fmt(j["y"])}" r="{_fmt(r)}" fill="{escape(j["colour"])}" stroke="#fff" '
                     f'stroke-width="1" vector-effect="non-scaling-stroke">{title}</circle>')
    # scale bar, bottom left
    target = vw / 5.0
    p = 10 ** math.floor(math.log10(target))
    step = max((s * p for s in (1, 2, 5, 10) if s * p <= target), default=p)
    x, y = vx + 0.03 * vw, vy + vh - 0.04 * vh
    font = extent / 45.0
    label = f"{step / 1000:g} km" if step >= 1000 else f"{step:g} m"
    parts.append(f'<path d="M{_fmt(x)} {_fmt(y - font / 2)}V{_fmt(y)}H{_fmt(x + step)}V{_fmt(y - font / 2)}" fill="none" stroke="#1d232b" '
                 f'stroke-width="2" vector-effect="non-scaling-stroke"/>'
                 f'<text x="{_fmt(x + step + font / 2)}" y="{_fmt(y)}" font-size="{_fmt(font)}" fill="#1d232b" '
                 f'font-family="system-ui,sans-serif">{escape(label)}</text>')
    parts.append("</svg>")
    return "".join(parts)
