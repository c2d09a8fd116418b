"""The HTML report of a sweep: the fundamental diagram per flight mode and the separation minima.

``render_sweep_html(result) -> str`` is pure; ``write_sweep_report(path, result)`` writes it atomically.
The page is self-contained and has no script: inline CSS (the reports' stylesheet) and inline SVG
charts; every text from the input goes through Jinja2's autoescaping or `markupsafe.escape`.

Charts: throughput (flux) vs density and mean speed vs density, one colour per mode, the line
through the mean across seeds of each traffic level, the band from the smallest to the largest
seed, every run as a dot; the density of maximum mean flux of each mode marked by a dashed line.
Separation minima: per level, the smallest separation over the seeds, with r_a and the collision
distance drawn.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from markupsafe import Markup, escape

from skydesign.io import write_text_atomic
from skydesign.report import svg
from skydesign.report.page import asset, environment, head
from skydesign.sweep.spec import columns
from skydesign.sweep.table import summarise

if TYPE_CHECKING:
    from skydesign.sweep import SweepResult

CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'none'; base-uri 'none'; form-action 'none'"

#: Runs listed in the page's table; the CSV/Parquet table has them all.
MAX_RUN_ROWS = 5000
#: The columns of the runs table itself (those that differ between runs): what a run is and what the
#: charts and the levels table show of it. Every other column is in the run's details row, or listed
#: once above the table when it is the same in every run: 38 columns side by side are over 2,800 px wide.
RUN_TABLE_COLUMNS = ("run", "level", "seed", "mode", "hub", "status", "completed", "throughput_per_min",
                     "density_per_km", "mean_speed_mps", "min_separation_m", "collisions")


def _finite(v) -> bool:
    return v is not None and math.isfinite(float(v))


class _Frame:
    """The plot area of a chart: margins, size, data ranges and the data -> pixel maps ``sx``, ``sy``."""

    def __init__(self, ml, mt, pw, ph, x0, x1, y0, y1):
        self.ml, self.mt, self.pw, self.ph = ml, mt, pw, ph
        self.x0, self.x1, self.y0, self.y1 = x0, x1, y0, y1

    def sx(self, v) -> float:
        return self.ml + (float(v) - self.x0) / (self.x1 - self.x0) * self.pw

    def sy(self, v) -> float:
        return self.mt + self.ph - (float(v) - self.y0) / (self.y1 - self.y0) * self.ph


def _extent(series, hlines) -> tuple[list, list]:
    """The finite x and y values a chart must show."""
    xs, ys = [], []
    for s in series:
        xs += [x for x in s["x"] if _finite(x)]
        ys += [y for key in ("y", "lo", "hi") for y in s.get(key, ()) if _finite(y)]
        for x, y in s.get("dots", ()):
            if _finite(x) and _finite(y):
                xs.append(x)
                ys.append(y)
    ys += [h for h, _, _ in hlines if _finite(h)]
    return xs, ys


def xy_chart(series, xlabel: str, ylabel: str, title: str, hlines=(), marks=(), width: int = 620,
             height: int = 330) -> str:
    """A chart of lines with markers, min–max bands, dots and marks, as an SVG string.

    ``series``: dicts with ``label``, ``colour``, ``x``, ``y`` (the line; None = gap), optional ``lo``
    and ``hi`` (the band at each x), ``dots`` ((x, y) pairs) and ``dash`` (dashed line).
    ``hlines``: (y, label, colour). ``marks``: dicts with ``x``, ``y``, ``label``, ``colour`` and
    ``key`` (a vertical dashed line from the axis to the point, a ring at the point; the group gets
    ``data-key`` and ``data-x``/``data-y`` so the marked values can be read back).
    """
    ml, mr, mt, mb = 62, 16, 20 + 16 * ((len(series) + 2) // 3), 42
    pw, ph = width - ml - mr, height - mt - mb
    xs, ys = _extent(series, hlines)
    if not xs or not ys:
        return ""
    x0, x1 = min(0.0, min(xs)), max(xs) * 1.06
    y0, y1 = min(0.0, min(ys)), max(ys) * 1.1
    if x1 <= x0:
        x1 = x0 + 1.0
    if y1 <= y0:
        y1 = y0 + 1.0
    f = _Frame(ml, mt, pw, ph, x0, x1, y0, y1)
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" class="chart" viewBox="0 0 {width} {height}" role="img" aria-label="{escape(title)}">',
             f'<rect x="{ml}" y="{mt}" width="{pw}" height="{ph}" fill="#fff" stroke="#c8cdd3"/>']
    for v in svg.nice_ticks(y0, y1):
        parts.append(f'<line x1="{ml}" x2="{ml + pw}" y1="{f.sy(v):.1f}" y2="{f.sy(v):.1f}" stroke="#eceef1"/>'
                     f'<text x="{ml - 6}" y="{f.sy(v) + 4:.1f}" text-anchor="end">{svg._fmt(v)}</text>')
    for v in svg.nice_ticks(x0, x1, 7):
        parts.append(f'<line x1="{f.sx(v):.1f}" x2="{f.sx(v):.1f}" y1="{mt + ph}" y2="{mt + ph + 4}" stroke="#888"/>'
                     f'<text x="{f.sx(v):.1f}" y="{mt + ph + 16}" text-anchor="middle">{svg._fmt(v)}</text>')
    for s in series:
        parts += _series_svg(f, s)
    taken: list[tuple] = []  # label boxes and mark rings placed so far: no label may cover them
    parts += _hlines_svg(f, hlines, taken)
    parts += _marks_svg(f, marks, taken)
    parts.append(f'<text x="{ml + pw / 2}" y="{height - 6}" text-anchor="middle">{escape(xlabel)}</text>')
    parts.append(f'<text transform="translate(14 {mt + ph / 2}) rotate(-90)" text-anchor="middle">{escape(ylabel)}</text>')
    for k, s in enumerate(series):  # legend, three per line
        lx, ly = ml + (k % 3) * (pw / 3), 14 + 16 * (k // 3)
        dash = ' stroke-dasharray="5 3"' if s.get("dash") else ""
        parts.append(f'<line x1="{lx:.1f}" x2="{lx + 18:.1f}" y1="{ly - 4}" y2="{ly - 4}" stroke="{escape(s["colour"])}" stroke-width="2"{dash}/>'
                     f'<text x="{lx + 22:.1f}" y="{ly}">{escape(s["label"])}</text>')
    parts.append("</svg>")
    return "".join(parts)


def _series_svg(f: _Frame, s: dict) -> list[str]:
    """One series: its min–max band and whiskers, its dots, its line and the markers on it."""
    sx, sy = f.sx, f.sy
    parts = []
    colour = escape(s["colour"])
    lo, hi = s.get("lo"), s.get("hi")
    if lo is not None and hi is not None:
        band = [(x, a, b) for x, a, b in zip(s["x"], lo, hi) if _finite(x) and _finite(a) and _finite(b)]
        if len(band) >= 2:
            pts = [f"{sx(x):.1f},{sy(b):.1f}" for x, _, b in band] + [f"{sx(x):.1f},{sy(a):.1f}" for x, a, _ in reversed(band)]
            parts.append(f'<polygon points="{" ".join(pts)}" fill="{colour}" fill-opacity="0.16" stroke="none">'
                         f'<title>{escape(s["label"])}: smallest to largest over the seeds</title></polygon>')
        for x, a, b in band:  # whiskers: also visible with one level
            parts.append(f'<line x1="{sx(x):.1f}" x2="{sx(x):.1f}" y1="{sy(a):.1f}" y2="{sy(b):.1f}" stroke="{colour}" stroke-opacity="0.5"/>')
    for x, y in s.get("dots", ()):
        if _finite(x) and _finite(y):
            parts.append(f'<circle cx="{sx(x):.1f}" cy="{sy(y):.1f}" r="2" fill="{colour}" fill-opacity="0.45"/>')
    path, pen = [], "M"
    for x, y in zip(s["x"], s["y"]):
        if not (_finite(x) and _finite(y)):
            pen = "M"
            continue
        path.append(f"{pen}{sx(x):.1f},{sy(y):.1f}")
        pen = "L"
    dash = ' stroke-dasharray="5 3"' if s.get("dash") else ""
    if path:
        parts.append(f'<path d="{"".join(path)}" fill="none" stroke="{colour}" stroke-width="1.8"{dash}><title>{escape(s["label"])}</title></path>')
    for x, y in zip(s["x"], s["y"]):
        if _finite(x) and _finite(y):
            parts.append(f'<circle cx="{sx(x):.1f}" cy="{sy(y):.1f}" r="3.2" fill="{colour}"><title>{escape(s["label"])}: '
                         f'{svg._fmt(x)}, {svg._fmt(y)}</title></circle>')
    return parts


def _hlines_svg(f: _Frame, hlines, taken: list) -> list[str]:
    """The horizontal reference lines, each label where it covers no label placed before (``taken`` grows)."""
    ml, pw = f.ml, f.pw
    parts = []
    for h, label, colour in hlines:
        if not _finite(h):
            continue
        y = f.sy(h)
        spots = ((ml + pw - 4, y - 5, "end"), (ml + 4, y - 5, "start"), (ml + pw - 4, y + 14, "end"), (ml + 4, y + 14, "start"))
        tx, ty, anchor = next((p for p in spots if not any(svg._overlap(svg.label_box(*p[:2], label, p[2]), b) for b in taken)),
                              spots[0])
        taken.append(svg.label_box(tx, ty, label, anchor))
        parts.append(f'<line x1="{ml}" x2="{ml + pw}" y1="{y:.1f}" y2="{y:.1f}" stroke="{escape(colour)}" stroke-width="1.3" stroke-dasharray="6 4"/>'
                     f'<text x="{tx:.1f}" y="{ty:.1f}" text-anchor="{anchor}" fill="{escape(colour)}" font-weight="600">{escape(label)}</text>')
    return parts


def _marks_svg(f: _Frame, marks, taken: list) -> list[str]:
    """The marks: a dashed line from the axis, a ring, and a label placed clear of ``taken`` and the rings."""
    sx, sy, mt, ph = f.sx, f.sy, f.mt, f.ph
    parts = []
    shown = [mk for mk in marks if _finite(mk["x"]) and _finite(mk["y"])]
    rings = [(sx(mk["x"]) - 8, sy(mk["y"]) - 8, sx(mk["x"]) + 8, sy(mk["y"]) + 8) for mk in shown]
    spots = svg.place_labels([(sx(mk["x"]), sy(mk["y"]), mk["label"]) for mk in shown], (f.ml, mt, f.ml + f.pw, mt + ph), taken + rings)
    for mk, (tx, ty, anchor) in zip(shown, spots):
        colour = escape(mk["colour"])
        X, Y = sx(mk["x"]), sy(mk["y"])
        near = abs(ty - Y) <= 18 + 1e-9
        leader = "" if near else (f'<line x1="{X:.1f}" y1="{Y + (6.5 if ty > Y else -6.5):.1f}" x2="{tx:.1f}" '
                                  f'y2="{ty - 4:.1f}" stroke="{colour}" stroke-width="0.8"/>')
        parts.append(f'<g class="mark" data-key="{escape(mk["key"])}" data-x="{float(mk["x"]):.6g}" data-y="{float(mk["y"]):.6g}">'
                     f'<line x1="{X:.1f}" x2="{X:.1f}" y1="{mt + ph}" y2="{Y:.1f}" stroke="{colour}" stroke-width="1.3" stroke-dasharray="4 3"/>'
                     f'<circle cx="{X:.1f}" cy="{Y:.1f}" r="6.5" fill="none" stroke="{colour}" stroke-width="2"/>{leader}'
                     f'<text x="{tx:.1f}" y="{ty:.1f}" text-anchor="{anchor}" fill="{colour}" font-weight="600">{escape(mk["label"])}</text></g>')
    return parts


def _mode_series(result: SweepResult, modes, key: str) -> list[dict]:
    out = []
    for k, m in enumerate(modes):
        rows = [r for r in result.rows if r["mode"] == m.mode and r["hub"] == m.hub]
        stat = [getattr(s, key) for s in m.levels]
        out.append({"label": m.label, "colour": svg.MODE_COLOURS[k % len(svg.MODE_COLOURS)],
                    "x": [s.density_per_km[0] for s in m.levels], "y": [v[0] for v in stat],
                    "lo": [v[1] for v in stat], "hi": [v[2] for v in stat],
                    "dots": [(r["density_per_km"], r[key]) for r in rows]})
    return out


def _slug(m) -> str:
    return f"{m.mode}-{m.hub}"


def charts(result: SweepResult, modes=None) -> dict:
    """The three charts of the page (SVG strings marked safe)."""
    modes = modes if modes is not None else summarise(result)
    density = "density (UAVs airborne per km of carriageway)"
    flux_marks, speed_marks = [], []
    for k, m in enumerate(modes):
        colour = svg.MODE_COLOURS[k % len(svg.MODE_COLOURS)]
        if m.max_flux_density_per_km is None:
            continue
        flux_marks.append({"x": m.max_flux_density_per_km, "y": m.max_flux_per_min, "colour": colour,
                           "key": f"max-flux-{_slug(m)}",
                           "label": f"max flux {m.max_flux_per_min:.3g}/min at {m.max_flux_density_per_km:.3g}/km"})
        best = next(s for s in m.levels if s.level == m.max_flux_level)
        if best.mean_speed_mps[0] is not None:
            speed_marks.append({"x": m.max_flux_density_per_km, "y": best.mean_speed_mps[0], "colour": colour,
                                "key": f"max-flux-speed-{_slug(m)}", "label": f"at max flux: {best.mean_speed_mps[0]:.3g} m/s"})
    r_a = result.design.params.r_a
    sep_series: list[dict] = []
    for k, m in enumerate(modes):
        colour = svg.MODE_COLOURS[k % len(svg.MODE_COLOURS)]
        levels = [s.level for s in m.levels]
        sep_series.append({"label": f"{m.label}: any two", "colour": colour, "x": levels,
                           "y": [s.min_separation_m for s in m.levels]})
        if any(s.min_separation_cross_m is not None for s in m.levels):
            sep_series.append({"label": f"{m.label}: different carriageways", "colour": colour, "dash": True, "x": levels,
                               "y": [s.min_separation_cross_m for s in m.levels]})
    collision = [r["collision_distance_m"] for r in result.rows if r["collision_distance_m"] is not None]
    hlines = [(r_a, f"r_a = {r_a:g} m", "#d62839")]
    if collision:
        hlines.append((min(collision), f"collision distance {min(collision):.3g} m", "#7a1d24"))
    level_name = "UAVs per run" if result.spec.level_kind == "uavs" else "departures per second (network-wide)"
    return {
        "flux": Markup(xy_chart(_mode_series(result, modes, "throughput_per_min"), density, "flux: throughput (UAVs / min)",
                                "throughput vs density", marks=flux_marks)),
        "speed": Markup(xy_chart(_mode_series(result, modes, "mean_speed_mps"), density, "mean speed (m/s)",
                                 "mean speed vs density", marks=speed_marks)),
        "separation": Markup(xy_chart(sep_series, f"traffic level: {level_name}", "smallest separation over the seeds (m)",
                                      "separation minima per traffic level", hlines=hlines, width=1240, height=340)),
    }


def run_columns(columns, rows) -> dict:
    """How the runs table lays out ``columns`` over ``rows``: ``shared`` (column, value) for the
    columns with one value in every row, ``table`` the `RUN_TABLE_COLUMNS` that differ (``run``
    always), ``details`` the other columns that differ, shown per run under its row."""
    shared = [c for c in columns if c != "run" and rows and all(r.get(c) == rows[0].get(c) for r in rows)]
    table = [c for c in columns if c in RUN_TABLE_COLUMNS and c not in shared]
    return {"shared": [(c, rows[0].get(c)) for c in shared], "table": table,
            "details": [c for c in columns if c not in table and c not in shared]}


def sweep_context(result: SweepResult, now=None) -> dict:
    """Everything the page shows (plain data; the template only lays it out)."""
    modes = summarise(result)
    ctx = head(result.design, result.design_source, result.status, "sweep", now)
    n = len(result.rows)
    passed = sum(r["status"] == "pass" for r in result.rows)
    spec = result.spec
    sentence = (f"{f'All {n} runs' if passed == n and n != 1 else 'The run' if passed == n else f'{n - passed} of {n} runs'} "
                f"{'held every simulation check' if passed == n else 'failed a simulation check'}: "
                f"{len(spec.levels)} traffic level(s) × {len(spec.seeds)} seed(s) × {len(spec.modes) * len(spec.hubs)} mode(s)")
    if passed < n:
        bad = [r for r in result.rows if r["status"] != "pass"]
        sentence += (f" (routes left unfinished in {sum(r['completed'] < r['uavs'] for r in bad)}, collisions in "
                     f"{sum((r['collisions'] or 0) > 0 for r in bad)}, containment violations in "
                     f"{sum((r['containment_violations'] or 0) > 0 for r in bad)})")
    best = [m for m in modes if m.max_flux_per_min is not None]
    if best:
        top = max(best, key=lambda m: m.max_flux_per_min or 0.0)  # None filtered out above
        dens = "" if top.max_flux_density_per_km is None else f" at {top.max_flux_density_per_km:.3g} UAVs/km"
        sentence += f"; the highest mean flux is {top.max_flux_per_min:.3g} UAVs/min{dens} ({top.label})"
        if all(m.at_highest_level for m in best):
            sentence += ", at the highest traffic level tried: the design is not saturated yet, try more traffic"
    kinds = dict(columns())
    rows = list(result.rows[:MAX_RUN_ROWS])
    ctx.update(
        sentence=sentence + ".",
        runs=n, passed=passed, failed=n - passed,
        engine=result.engine, engine_detail=result.engine_detail, wall_s=result.wall_s,
        spec=spec.to_dict(), level_kind=spec.level_kind,
        modes=modes, charts=charts(result, modes),
        numeric={c: kinds.get(c) in (int, float) for c in result.columns},
        rows=rows, max_rows=MAX_RUN_ROWS, layout=run_columns(result.columns, rows),
        r_a=result.design.params.r_a,
    )
    return ctx


def render_sweep_html(result: SweepResult, now=None) -> str:
    """The sweep report of a `SweepResult` as one self-contained HTML page."""
    context = dict(sweep_context(result, now), csp=CSP, css=Markup(asset("report.css") + asset("sweep.css")))
    return environment().get_template("sweep.html.j2").render(**context)


def write_sweep_report(path, result: SweepResult) -> None:
    write_text_atomic(path, render_sweep_html(result))


__all__ = ["RUN_TABLE_COLUMNS", "charts", "render_sweep_html", "run_columns", "sweep_context", "write_sweep_report", "xy_chart"]
