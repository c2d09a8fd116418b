"""The HTML report of ``skydesign design``: the streets underneath, the design on top (to scale),
the coverage map, the figures, what was kept, merged, straightened and dropped, and the trade-off curve.

Render only: it reads a `skydesign.plan.design.DesignResult` and computes nothing of the design.
"""

from __future__ import annotations

import html
import math

import numpy as np

from skydesign.io import write_text_atomic
from skydesign.report.page import generated_at
from skydesign.report.sweep import xy_chart

MAP_WIDTH_PX = 900

_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1000px;padding:0 1em;box-sizing:border-box;color:#1f2933;line-height:1.4}
h1{font-size:1.5em;overflow-wrap:anywhere}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #d5d9de}
table{border-collapse:collapse;margin:.5em 0}td,th{padding:2px 10px;border-bottom:1px solid #eceff2;text-align:left;vertical-align:top}
.num{text-align:right;font-variant-numeric:tabular-nums}.ok{color:#1f7a3f;font-weight:600}.bad{color:#b42318;font-weight:600}
.legend span{display:inline-block;margin-right:1.2em}.sw{display:inline-block;width:14px;height:10px;margin-right:4px;vertical-align:middle}
details{margin:.3em 0}svg{background:#fbfbfa;border:1px solid #e3e6ea;max-width:100%;height:auto;box-sizing:border-box}
td{overflow-wrap:anywhere}
"""


def _e(x) -> str:
    return html.escape(str(x))


def _fmt(x, digits=2) -> str:
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}f}"


def design_map(result) -> str:
    """SVG: street centre lines, airways to scale (full width 2 r_AW + r_IS), intersection cylinders,
    and the street junctions, covered (green) or not (red)."""
    st = result.streets
    d = result.sizing.design
    net = result.built.network
    xy_all = np.vstack([st.xy, net.xyz[:, :2]]) if net.n_nodes else st.xy
    lo, hi = xy_all.min(axis=0) - 20, xy_all.max(axis=0) + 20
    span = max(float((hi - lo).max()), 1.0)
    scale = MAP_WIDTH_PX / span
    h_px = (hi[1] - lo[1]) * scale

    def P(p):
        return (p[0] - lo[0]) * scale, h_px - (p[1] - lo[1]) * scale

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{MAP_WIDTH_PX}" height="{h_px:.0f}" viewBox="0 0 {MAP_WIDTH_PX} {h_px:.0f}">']
    path = []
    for a, b in st.edges.tolist():
        (x1, y1), (x2, y2) = P(st.xy[a]), P(st.xy[b])
        path.append(f"M{x1:.1f} {y1:.1f}L{x2:.1f} {y2:.1f}")
    out.append(f'<path d="{"".join(path)}" stroke="#9aa3ad" stroke-width="1" fill="none"/>')
    # the design, in the street frame: built network positions, final radii by node id
    r_of = dict(zip(d.network.node_ids, d.r_IT.tolist()))
    key = {tuple(sorted(d.network.airway_ids(e))): e for e in range(d.network.n_airways)}
    for e, (u, v) in enumerate(net.edges.tolist()):
        e2 = key.get(tuple(sorted((net.node_ids[u], net.node_ids[v]))))
        W = float(d.W[e2]) if e2 is not None else 2 * result.params.r_AW
        (x1, y1), (x2, y2) = P(net.xyz[u, :2]), P(net.xyz[v, :2])
        name = result.graph.edges[net.node_ids[u], net.node_ids[v]].get("name", "")
        out.append(f'<line x1="{x1:.1f}" y1="{y1:.1f}" x2="{x2:.1f}" y2="{y2:.1f}" stroke="#3b7dd8" stroke-opacity=".55" '
                   f'stroke-width="{max(W * scale, 1.0):.2f}"><title>{_e(name)} ({net.length_m[e]:.0f} m, W = {W:.1f} m)</title></line>')
    for i, nid in enumerate(net.node_ids):
        x, y = P(net.xyz[i, :2])
        r = r_of.get(nid, 0.0) * scale
        vp = result.graph.nodes[nid].get("vertiport")
        colour = "#8a5cc2" if vp else "#e08a2e"
        out.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="{max(r, 1.5):.2f}" fill="{colour}" fill-opacity=".45" stroke="{colour}">'
                   f'<title>{_e(nid)}{" vertiport " + _e(vp) if vp else ""} r_IT = {r_of.get(nid, 0.0):.1f} m</title></circle>')
    for p, c in zip(result.junctions, result.covered):
        x, y = P(p)
        out.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="2.2" fill="{"#1f7a3f" if c else "#b42318"}"/>')
    bar = 100.0
    bx = 10
    out.append(f'<line x1="{bx}" y1="{h_px - 10:.0f}" x2="{bx + bar * scale:.1f}" y2="{h_px - 10:.0f}" stroke="#1f2933" stroke-width="2"/>'
               f'<text x="{bx}" y="{h_px - 14:.0f}" font-size="11">100 m</text>')
    out.append("</svg>")
    return "".join(out)


def _tradeoff_chart(result) -> str:
    pts = [t for t in result.tradeoff]
    if len(pts) < 2:
        return ""
    series = [{"label": "coverage (%)", "colour": "#3b7dd8", "x": [p["r_AW"] for p in pts],
               "y": [100 * (p["coverage"] or 0.0) for p in pts]}]
    marks = [{"x": result.params.r_AW, "y": 100 * result.coverage, "label": "this design", "colour": "#e08a2e", "key": "design"}]
    return xy_chart(series, "carriageway width r_AW (m)", "coverage of junctions (%)", "coverage against carriageway width", marks=marks)


def render_design_html(result, now=None) -> str:
    s = result.summary()
    cert = result.certificate
    rows = [
        ("certificate", f'<span class="{"ok" if result.certified else "bad"}">exact {cert.status}, paper '
                        f'{"certified" if cert.paper_certified else "not certified"}</span>'),
        ("coverage", f"{100 * s['coverage']:.1f} % of {s['junctions']} street junctions within {s['coverage_radius_m']:g} m"),
        ("carriageway r_AW", f"{result.params.r_AW:g} m (r_a = {result.params.r_a:g} m, h_AW = {result.params.h_AW:g} m)"),
        ("airways", f"{s['airways']} ({s['airway_km']:.2f} km)"),
        ("intersections", f"{s['intersections']} (junctions closer than {s['merge_radius_m']:.1f} m along the streets merged)"),
        ("corridor", f"farthest {s['corridor_max_m']:.2f} m from a street (allowed {s['corridor_m']:g} m)"),
        ("vertiports connected", f"{s['vertiports_connected']} of {s['vertiports']}"),
        ("airports", f"{s['airports']} (terminations with one airway, where simulated UAVs take off and land)"),
        ("detour (design / streets)", f"median {_fmt(s['detour']['median'])}, worst {_fmt(s['detour']['worst'])} "
                                      f"over {s['detour']['pairs']} pairs"),
        ("selection", f"{s['selection']}, {s['rounds']} rounds, {s['elapsed_s']:.1f} s"),
    ]
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>design {_e(result.streets.network.source)}</title>"
             f"<style>{_CSS}</style></head><body>",
             f"<h1>Sky highway design over {_e(result.streets.network.source)}</h1>",
             f"<p>Generated {_e(generated_at(now))} by skydesign design.</p>",
             "<h2>Figures</h2><table>" + "".join(f"<tr><th>{_e(k)}</th><td>{v}</td></tr>" for k, v in rows) + "</table>",
             "<h2>Map</h2><p class='legend'><span><i class='sw' style='background:#9aa3ad'></i>streets</span>"
             "<span><i class='sw' style='background:#3b7dd8'></i>airways (full width, to scale)</span>"
             "<span><i class='sw' style='background:#e08a2e'></i>intersections (r_IT)</span>"
             "<span><i class='sw' style='background:#1f7a3f'></i>covered junction</span>"
             "<span><i class='sw' style='background:#b42318'></i>uncovered junction</span></p>",
             design_map(result)]
    chart = _tradeoff_chart(result)
    if chart:
        parts.append("<h2>Trade-off: coverage against width</h2>" + chart + "<table><tr><th>r_AW (m)</th><th>coverage</th>"
                     "<th>airways</th><th>km</th></tr>" + "".join(
                         f"<tr><td class='num'>{p['r_AW']:g}</td><td class='num'>{100 * (p['coverage'] or 0):.1f} %</td>"
                         f"<td class='num'>{p['airways']}</td><td class='num'>{p['airway_km']:.2f}</td></tr>" for p in result.tradeoff)
                     + "</table>")
    parts.append("<h2>What was done</h2>")
    parts.append(f"<p><b>Kept</b> {len(s['kept'])} streets: {_e(', '.join(sorted(set(k for k in s['kept'])))[:3000])}</p>")
    parts.append(f"<p><b>Merged</b> {len(s['merged'])} junction clusters into one intersection each (junctions closer "
                 f"along the streets than {s['merge_radius_m']:.1f} m = 2 r_IT(90°) + r_a, where two intersections do not fit).</p>")
    parts.append(f"<p><b>Straightened</b> {len(s['straightened'])} streets into fewer straight airways within the corridor; "
                 f"{len(s['straightened_through'])} intersections where only two kept streets met were straightened through.</p>")
    parts.append("<p><b>Raised</b>: none (every airway is at one level).</p>")
    parts.append("<p><b>Dropped</b>, by cause:</p><table><tr><th>cause</th><th class='num'>streets</th><th>names</th></tr>")
    for d in s["dropped"]:
        parts.append(f"<tr><td>{_e(d['cause'])}</td><td class='num'>{d['count']}</td>"
                     f"<td>{_e(', '.join(sorted(set(d['streets'])))[:600])}</td></tr>")
    parts.append("</table></body></html>")
    return "".join(parts)


def write_design_report(path, result) -> None:
    from pathlib import Path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, render_design_html(result))
