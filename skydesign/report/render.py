"""The HTML report: one self-contained file per result.

``render_*_html(...) -> str`` are pure; ``write_*_report(path, ...)`` write them atomically. The page
has no external resource: CSS, the script and the data are inline, the Content-Security-Policy
allows only the inline script (by its hash) and inline styles, and every text from the input (node
ids, file names) goes through Jinja2's autoescaping or ``textContent``.
"""

from __future__ import annotations

import base64
import hashlib
import json
import logging
import math

import numpy as np
from markupsafe import Markup

from skydesign.certify import airway_requirements, node_requirements
from skydesign.export import airway_rows, count_text, counts_by_rule, node_rows, stopped_text, violation_places
from skydesign.io import json_number, write_text_atomic
from skydesign.rules.catalogue import RULE_TITLES, painted_elements
from skydesign.report import mapdata, svg
from skydesign.report.page import asset, environment, fmt_m, head
from skydesign.sizing.diagnosis import (
    ACUTE_DEG,
    CAUSE_EXPLANATIONS,
    CAUSE_TITLES,
    RIGHT_ANGLE_DEG,
    RULE_CAUSES,
    group_street_names,
    widths_sentence,
)

log = logging.getLogger("skydesign")

#: Rows shown per table; the JSON result (--json) has them all.
MAX_TABLE_ROWS = 5000
#: Simulations with more UAV samples than this are not replayed (the charts remain).
MAX_REPLAY_VALUES = 600_000


# --------------------------------------------------------------------------- shared pieces
def json_for_script(data) -> Markup:
    """JSON safe inside ``<script type="application/json">`` (no ``</script>``, no ``<!--``)."""
    text = json.dumps(data, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    text = text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    text = text.replace("\u2028", "\\u2028").replace("\u2029", "\\u2029")
    return Markup(text)


def _counts(design) -> dict:
    s = design.network.summary()
    return {"nodes": s["nodes"], "airways": s["airways"], "hubs": s["hubs"],
            "connections": s["connections"], "terminations": s["terminations"]}


def _rule_table(checks) -> list[dict]:
    return [{"rule": rule, "title": RULE_TITLES.get(rule, rule), **row} for rule, row in counts_by_rule(checks).items()]


def _place(label: str) -> str:
    return label[label.index("[") + 1:-1] if "[" in label and label.endswith("]") else label


def _violation_rows(violations, design) -> list[dict]:
    """The rows of a violations table: ``place`` the ids of the label, ``street`` its place in street names."""
    out = []
    shown = violations[:MAX_TABLE_ROWS]
    for v, street in zip(shown, violation_places(shown, design.network)):
        nodes, airways = painted_elements(v)
        focus = mapdata.focus_of(nodes, airways, design)
        short = None if v.required is None or v.actual is None else v.required - v.actual
        out.append({
            "rule": v.rule, "label": v.label, "place": _place(v.label), "street": street, "required": v.required,
            "actual": v.actual, "short": short, "quantity": v.quantity, "message": v.message, "fix": v.fix,
            "focus": focus, "el_nodes": nodes, "el_airways": airways,
        })
    return out


def violations_total(result, violations) -> int:
    """How many violations there are: ``violations_total`` where the result (or a sizing result's certificate)
    bounds its list, else the list's length."""
    total = getattr(result, "violations_total", None)
    if total is None:
        total = getattr(getattr(result, "certificate", None), "violations_total", None)
    return len(violations) if total is None else max(int(total), len(violations))


def _node_table(design, r_IT, checks, binding, paper_r_IT=None) -> list[dict]:
    rows = node_rows(design.network, r_IT, checks, binding=binding)
    xy = design.network.xyz[:, :2]
    for i, row in enumerate(rows):
        row["focus"] = (float(xy[i, 0]), float(xy[i, 1]), max(3.0 * float(r_IT[i]), 4 * design.params.r_a))
        row["paper_r_IT"] = None if paper_r_IT is None else json_number(paper_r_IT[i])
        row["ok"] = row["slack"] is None or row["slack"] >= -1e-9
    rows.sort(key=lambda r: (math.inf if r["slack"] is None else r["slack"], r["id"]))
    return rows


def _airway_table(design, r_IS, checks, binding, local_r_AW=None) -> list[dict]:
    rows = airway_rows(design.network, r_IS, checks, binding=binding)
    net = design.network
    for e, row in enumerate(rows):
        a, b = net.xyz[net.edges[e], :2]
        c = (a + b) / 2
        row["focus"] = (float(c[0]), float(c[1]), max(float(net.length_m[e]) / 2 + float(design.w[e]), 4 * design.params.r_a))
        row["max_r_AW"] = None if local_r_AW is None else json_number(local_r_AW[e])
        row["slack"] = None if row["required_r_IS"] is None else json_number(row["r_IS"] - row["required_r_IS"])
    rows.sort(key=lambda r: (math.inf if r["slack"] is None else r["slack"], r["u"], r["v"]))
    return rows


def _largest(design) -> dict:
    net = design.network
    if not net.n_nodes:
        return {}
    i = int(np.argmax(design.r_IT))
    return {
        "max_r_IT": json_number(design.r_IT[i]), "max_r_IT_node": net.node_ids[i],
        "min_r_IS": json_number(design.r_IS.min()) if net.n_airways else None,
        "max_r_IS": json_number(design.r_IS.max()) if net.n_airways else None,
    }


def _legend(md: dict) -> list[dict]:
    return [{"rule": r or "—", "title": RULE_TITLES.get(r, "no rule binds"), "colour": c}
            for r, c in zip(md["rules"], md["rule_colours"])]


def _render(context: dict) -> str:
    env = environment()
    script = asset("report.js")
    digest = base64.b64encode(hashlib.sha256(script.encode("utf-8")).digest()).decode("ascii")
    csp = ("default-src 'none'; img-src data:; style-src 'unsafe-inline'; "
           f"script-src 'sha256-{digest}'; base-uri 'none'; form-action 'none'")
    context = dict(context, csp=csp, css=Markup(asset("report.css")), script=Markup(script),
                   data_json=json_for_script(context.pop("data")), fmt_m=fmt_m)
    return env.get_template("report.html.j2").render(**context)


# --------------------------------------------------------------------------- simulation
def _first(*values):
    """The first value that is not None (arrays have no truth value)."""
    for v in values:
        if v is not None:
            return v
    return None


def _get(obj, *names):
    """A field of a result object or mapping under the first of ``names`` it has."""
    if obj is None:
        return None
    for name in names:
        if isinstance(obj, dict):
            if name in obj and obj[name] is not None:
                return obj[name]
        elif getattr(obj, name, None) is not None:
            return getattr(obj, name)
    return None


#: The simulation metrics shown in the main table, with their labels (the others follow under their keys).
SIMULATION_LABELS = {
    "status": "verdict", "uavs": "UAVs", "completed": "completed their route", "duration_s": "simulated time (s)",
    "min_separation_m": "min separation, any two UAVs (m)",
    "min_separation_cross_m": "min separation, different carriageways (m; the geometry guarantees more than r_a)",
    "collisions": "collisions (two UAVs closer than 2 r_s)",
    "containment_violations": "containment violations (outside every volume)",
    "lane_violations": "lane violations (outside its own carriageway or chord)",
    "min_separation_opposite_m": "min separation, opposite directions inside intersections (m; more than r_a)",
    "throughput_per_min": "throughput (UAVs / min)",
    "mean_travel_time_s": "mean travel time (s)", "steps": "steps", "wall_s": "wall time (s)",
}
_POSITIONS = ("positions", "xy", "trajectory", "trajectories", "positions_m")


def simulation_context(sim, design) -> dict | None:
    """The simulation section: metrics, charts (inline SVG) and the replay data; None without a result."""
    if sim is None:
        return None
    metrics = dict(_get(sim, "metrics") or {})
    series = _get(sim, "series")
    r_a = design.params.r_a
    t = _get(series, "t_s", "t")
    charts, replay = {}, None
    replay_legend: list = []
    if t is not None:
        t = np.asarray(t, dtype=float)
        charts = _simulation_charts(sim, series, t, r_a)
        replay, replay_legend = _replay(sim, series, t, design)
    rows: list = []
    extra: list = []
    for key, value in metrics.items():
        if isinstance(value, (dict, list, tuple)):
            continue
        (rows if key in SIMULATION_LABELS else extra).append({"key": key, "label": SIMULATION_LABELS.get(key, key), "value": value})
    return {
        "metrics": metrics,
        "rows": rows,
        "extra": extra,
        "ok": metrics.get("status") == "pass",
        "charts": charts,
        "replay": replay,
        "replay_legend": replay_legend,
        "replay_omitted": replay is None and _get(series, *_POSITIONS) is not None,
        "sentence": _simulation_sentence(metrics, r_a),
    }


def _simulation_charts(sim, series, t: np.ndarray, r_a: float) -> dict:
    """The separation, arrivals and mode charts of a simulation (inline SVG), those its series allow."""
    charts = {}
    sep = _get(series, "min_separation_m", "min_sep_m", "min_separation")
    cross = _get(series, "min_separation_cross_m", "min_sep_cross_m")
    lines = []
    if sep is not None and len(sep) == len(t):
        lines.append((t, np.asarray(sep, dtype=float), "any two UAVs", "#3b7dd8"))
    if cross is not None and len(cross) == len(t):
        lines.append((t, np.asarray(cross, dtype=float), "different carriageways", "#e08a2e"))
    st, ss = _get(series, "sample_t_s"), _get(series, "sample_min_separation_m")
    if st is not None and ss is not None and len(st) == len(ss) and len(st):
        lines.append((np.asarray(st, dtype=float), np.asarray(ss, dtype=float), "nearest pair at the samples", "#9aa3ad"))
    if lines:
        charts["separation"] = Markup(svg.line_chart(
            None, lines, hlines=[(r_a, f"r_a = {r_a:g} m", "#d62839")], ylabel="min separation (m)",
            title="minimum separation between UAVs over time", y_cap=6 * r_a))
    flow = _flow_lines(sim, series, t)
    if flow:
        charts["arrivals"] = Markup(svg.line_chart(None, flow, ylabel="UAVs", title="UAVs in flight and arrived", height=220))
    modes = _get(series, "mode", "modes")
    if modes is not None:
        mode_names = _mode_names(sim, series)
        mode_t = np.asarray(_first(_get(series, "mode_t_s", "sample_t_s"), t), dtype=float)
        m = np.asarray(modes)
        if m.ndim == 2 and m.shape[0] != len(mode_t) and m.shape[1] == len(mode_t):
            m = m.T
        charts["modes"] = Markup(svg.mode_strip(mode_t, m, mode_names or [f"mode {k}" for k in range(int(m.max()) + 1 if m.size else 0)]))
    return charts


def _flow_lines(sim, series, t: np.ndarray) -> list:
    """The lines of the arrivals chart: UAVs arrived (cumulative, a step line) and in flight."""
    flow = []
    arrive = _get(_get(sim, "traffic"), "arrive_s")
    if arrive is not None:
        a = np.sort(np.asarray(arrive, dtype=float))
        a = a[np.isfinite(a)]
        if len(a):
            ta = np.concatenate([[t[0]], np.repeat(a, 2), [max(t[-1], a[-1])]])
            ya = np.concatenate([[0.0], np.repeat(np.arange(len(a) + 1, dtype=float), 2)[1:-1], [float(len(a))]])
            flow.append((ta, ya, "arrived (cumulative)", "#3e9e6a"))
    in_flight = _get(series, "in_flight")
    if in_flight is not None and len(in_flight) == len(t):
        flow.append((t, np.asarray(in_flight, dtype=float), "in flight", "#3b7dd8"))
    return flow


def _mode_names(sim, series) -> tuple:
    return tuple(_first(_get(series, "mode_names"), _get(sim, "mode_names"), ()))


def _replay(sim, series, t: np.ndarray, design) -> tuple[dict | None, list]:
    """The replay data of the recorded positions (None when there are none or too many) and its legend."""
    positions = _get(series, *_POSITIONS)
    if positions is None:
        return None, []
    pos_t = np.asarray(_first(_get(series, "positions_t_s", "trajectory_t_s", "sample_t_s", "mode_t_s"), t), dtype=float)
    pos = np.asarray(positions, dtype=float)
    if pos.ndim == 3 and pos.shape[0] != len(pos_t) and pos.shape[1] == len(pos_t):
        pos = pos.transpose(1, 0, 2)
    T, N = pos.shape[:2] if pos.ndim == 3 else (0, 0)
    if not 0 < T * N <= 20 * MAX_REPLAY_VALUES:
        return None, []
    modes = _get(series, "mode", "modes")
    mode_names = _mode_names(sim, series)
    m = np.asarray(modes) if modes is not None else None
    if m is not None and m.ndim == 2 and m.shape != (T, N) and m.shape == (N, T):
        m = m.T
    replay = mapdata.replay_data(design, pos_t, pos, m if m is not None and m.shape == (T, N) else None,
                                 mode_names or (), MAX_REPLAY_VALUES)
    if replay is None:
        return None, []
    replay["mode_colours"] = svg.mode_colours(mode_names)
    return replay, [{"name": nm, "colour": c} for nm, c in zip(mode_names, replay["mode_colours"]) if c]


def _simulation_sentence(metrics: dict, r_a: float) -> str:
    if not metrics:
        return "The simulation ran; it reported no metrics."
    n, done = metrics.get("uavs"), metrics.get("completed")
    sep, cross = metrics.get("min_separation_m"), metrics.get("min_separation_cross_m")
    head = "Every simulation check held" if metrics.get("status") == "pass" else "A simulation check failed"
    parts = []
    if n is not None:
        parts.append(f"{done if done is not None else '?'} of {n} UAVs completed their routes")
    if sep is not None:
        coll = metrics.get("collision_distance_m")
        parts.append(f"the closest two UAVs came {float(sep):.3f} m apart"
                     + (f" (a collision is two UAVs closer than 2 r_s = {float(coll):g} m, the distance the controller "
                        "keeps inside one carriageway)" if coll is not None else ""))
    if cross is not None:
        parts.append(f"UAVs in different carriageways came {float(cross):.3f} m apart (the geometry guarantees more "
                     f"than r_a = {r_a:g} m between carriageways)")
    elif "min_separation_cross_m" in metrics:
        radius = metrics.get("search_radius_m")
        parts.append("UAVs in different carriageways never came within "
                     + (f"{float(radius):.3g} m" if radius is not None else "the search radius") + f" (r_a = {r_a:g} m)")
    if metrics.get("collisions") is not None:
        parts.append(f"{metrics['collisions']} collision(s)")
    if metrics.get("containment_violations") is not None:
        parts.append(f"{metrics['containment_violations']} containment violation(s)")
    if metrics.get("lane_violations") is not None:
        parts.append(f"{metrics['lane_violations']} UAV(s) left their own carriageway or chord")
    opposite = metrics.get("min_separation_opposite_m")
    if opposite is not None:
        parts.append(f"opposite directions inside intersections came {float(opposite):.3f} m apart (more than "
                     f"r_a = {r_a:g} m required)")
    if metrics.get("throughput_per_min") is not None:
        parts.append(f"throughput {float(metrics['throughput_per_min']):.3g} UAVs/min")
    return head + (": " + "; ".join(parts) if parts else "") + "."


# --------------------------------------------------------------------------- sizing
def _sizing_sentence(result, n_checks: int) -> str:
    d = result.design
    method = "the paper's method (Propositions 1–4 with C1–C4, T, V)" if result.method == "paper" else "exact geometry"
    if result.feasible:
        s = f"Feasible: the least design by {method} passes all {n_checks} checks"
        if d.network.n_nodes:
            i = int(np.argmax(d.r_IT))
            s += f"; the largest intersection is r_IT = {d.r_IT[i]:.3f} m at node {d.network.node_ids[i]}"
        if result.max_r_AW is not None:
            s += f"; the widest uniform carriageway it hosts is r_AW = {result.max_r_AW:.4g} m"
        return s + "."
    v, cert = result.violations, result.certificate
    s = (f"Infeasible: no design exists with these parameters — the least design by {method} fails "
         f"{count_text(violations_total(result, v), cert.counted_all)} of {count_text(n_checks, cert.counted_all)} checks")
    if v:
        w = v[0]
        short = "" if w.required is None or w.actual is None else f" (short by {w.required - w.actual:.3f} m)"
        s += f"; the worst is {w.label}{short}"
    return s + "."


def sizing_context(result, simulation=None, now=None) -> dict:
    """Everything the sizing report shows (plain data; the template only lays it out)."""
    d = result.design
    cert = result.certificate
    ctx = head(d, result.method, result.status, "sizing", now)
    n_checks = cert.n_checks
    nodes = _node_table(d, d.r_IT, cert.checks, result.binding_r_IT,
                        paper_r_IT=result.paper_r_IT if result.method != "paper" else None)
    for row in nodes:
        if row["binding"] == "X":  # set by the exact clearance: no closed-form radius to compare with
            row["required_r_IT"] = row["slack"] = None
            row["ok"] = True
    nodes.sort(key=lambda r: (math.inf if r["slack"] is None else r["slack"], r["id"]))
    airways = _airway_table(d, d.r_IS, cert.checks, result.binding_r_IS, result.max_r_AW_local)
    md = mapdata.map_data(d, result.binding_r_IT, result.binding_r_IS, result.violations)
    ctx.update(
        kind="sizing",
        sentence=_sizing_sentence(result, n_checks),
        counts=_counts(d),
        n_checks=n_checks,
        n_violations=violations_total(result, result.violations),
        n_listed=len(result.violations),
        stopped=stopped_text(cert.checks),
        largest=_largest(d),
        max_r_AW=result.max_r_AW,
        min_clearance=cert.min_clearance_m,
        clearance_cutoff=cert.clearance_cutoff_m if cert.method != "paper" else None,
        rules=_rule_table(cert.checks),
        violations=_violation_rows(result.violations, d),
        violations_title="Violations",
        paper_violations=None,
        paper_rules=None,
        paper_status=None,
        nodes=nodes,
        airways=airways,
        show_paper_r_IT=result.method != "paper",
        show_max_r_AW=result.max_r_AW_local is not None,
        comparison=_comparison(result) if result.method != "paper" else None,
        legend=_legend(md),
        notes=list(result.notes),
        simulation=simulation_context(simulation, d),
        max_rows=MAX_TABLE_ROWS,
    )
    ctx["allows"] = allows_context(result)  # what the city allows
    ctx["data"] = {"map": md, "replay": ctx["simulation"]["replay"] if ctx["simulation"] else None}
    return ctx


def allows_context(result) -> dict:
    """The "what the city allows" section of the sizing report (`skydesign.sizing.diagnosis`)."""
    a = result.allows
    d = result.design
    net = d.network
    angles = a.min_angle_deg
    groups = []
    for g in a.groups:
        k = a.causes.index(g.cause)
        nodes, airways = painted_elements(a.violations[k])
        names = group_street_names(a, g)
        sharpest = ""
        if len(g.acute_nodes) and np.isfinite(angles[g.acute_nodes]).any():
            i = int(g.acute_nodes[int(np.nanargmin(angles[g.acute_nodes]))])
            sharpest = f"{angles[i]:.0f}° at node {net.node_ids[i]}"
        groups.append({
            "cause": g.cause, "title": g.title, "explanation": CAUSE_EXPLANATIONS[g.cause],
            "colour": mapdata.CAUSE_COLOURS.get(g.cause, "#888"),
            "rules": ", ".join(f"{r} {n}" for r, n in g.rules.items()), "violations": g.n_violations,
            "airways": len(g.airways), "streets": len({a.streets[e] for e in g.airways}), "junctions": len(g.nodes),
            "names": ", ".join(names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else ""),
            "sharpest": sharpest, "worst_label": g.worst_label, "worst_place": g.worst_place, "worst_message": g.worst_message,
            "focus": mapdata.focus_of(nodes, airways, d), "el_nodes": nodes, "el_airways": airways,
        })
    widths = None
    if a.widths is not None:
        w = a.widths
        widths = {"max_r_AW": w.max_r_AW, "max_at_least": w.max_r_AW >= w.cap,
                  "hosted": [{"pct": round(100 * s), "r_AW": v, "at_least": v >= w.cap} for s, v in w.hosted.items()],
                  "n_hosting": w.n_hosting_given, "airways": len(w.per_airway), "share_pct": 100 * w.share_hosting_given,
                  "given": d.params.r_AW}
    md = mapdata.obstacle_map_data(d, a)
    return {
        "sentence": widths_sentence(a)[:1].upper() + widths_sentence(a)[1:] + ".",
        "feasible": a.feasible,
        "widths": widths,
        "groups": groups,
        "map": Markup(svg.obstacle_map(md)) if md else None,
        "bins": [] if not md else [{"label": b["label"], "colour": b["colour"], "count": b["count"]} for b in md["bins"]],
        "halos": [] if not md else [{"title": CAUSE_TITLES[h["cause"]], "colour": h["colour"], "airways": h["airways"],
                                     "junctions": h["junctions"]} for h in md["halos"]],
        "rule_table": [{"rule": r, "title": RULE_TITLES.get(r, r), "cause": CAUSE_TITLES[c]} for r, c in RULE_CAUSES.items()],
        "acute_deg": ACUTE_DEG, "right_angle_deg": RIGHT_ANGLE_DEG,
    }


def _comparison(result) -> dict:
    d = result.design
    ratio = d.r_IT / np.maximum(result.paper_r_IT, 1e-300)
    return {"min": float(ratio.min()), "median": float(np.median(ratio)), "max": float(ratio.max()),
            "paper_max": float(result.paper_r_IT.max()), "exact_max": float(d.r_IT.max()),
            "paper_sum": float(result.paper_r_IT.sum()), "exact_sum": float(d.r_IT.sum())}


def render_sizing_html(result, simulation=None, now=None) -> str:
    """The sizing report of a `SizingResult` (and an optional `SimulationResult`) as one HTML page."""
    return _render(sizing_context(result, simulation, now))


def write_sizing_report(path, result, simulation=None) -> None:
    write_text_atomic(path, render_sizing_html(result, simulation))


# --------------------------------------------------------------------------- certificate
def _certificate_sentence(cert) -> str:
    n = cert.n_checks
    d = cert.design
    if cert.method == "paper":
        base = "the paper's conditions (Propositions 1–4 with C1–C4, T, V)"
    else:
        base = "the exact clearance between the volumes (rule X) and P1, P4, C4, T, V"
    if cert.certified:
        s = f"Certified: {base} hold in all {n} checks"
        if cert.min_clearance_m is not None:
            s += f"; the closest two foreign volumes are {cert.min_clearance_m:.3f} m apart (r_a = {d.params.r_a:g} m)"
    else:
        v = cert.violations
        every = cert.counted_all
        s = f"Not certified: {count_text(violations_total(cert, v), every)} of {count_text(n, every)} checks of {base} fail"
        if v:
            w = v[0]
            short = "" if w.required is None or w.actual is None else f" (short by {w.required - w.actual:.3f} m)"
            s += f"; the worst is {w.label}{short}"
    if cert.method == "both":
        s += (". The paper's sufficient conditions hold too" if cert.paper_certified
              else f". The paper's sufficient conditions fail in {count_text(cert.paper_n_failed, cert.paper_counted_all)} places "
                   "(they do not decide)")
    return s + "."


def certificate_context(cert, now=None) -> dict:
    d = cert.design
    ctx = head(d, cert.method, cert.status, "certificate", now)
    table_checks = cert.paper_checks or cert.checks
    _, binding = node_requirements(table_checks, d.network.n_nodes)
    _, a_binding = airway_requirements(table_checks, d.network.n_airways)
    md = mapdata.map_data(d, binding, a_binding, cert.violations)
    ctx.update(
        kind="certificate",
        sentence=_certificate_sentence(cert),
        counts=_counts(d),
        n_checks=cert.n_checks,
        n_violations=violations_total(cert, cert.violations),
        n_listed=len(cert.violations),
        stopped=stopped_text(cert.checks),
        largest=_largest(d),
        max_r_AW=None,
        min_clearance=cert.min_clearance_m,
        clearance_cutoff=cert.clearance_cutoff_m if cert.method != "paper" else None,
        rules=_rule_table(cert.checks),
        violations=_violation_rows(cert.violations, d),
        violations_title="Violations",
        paper_violations=_violation_rows(cert.paper_violations, d) if cert.method == "both" else None,
        paper_rules=_rule_table(cert.paper_checks) if cert.method == "both" else None,
        paper_status=("certified" if cert.paper_certified else "not_certified") if cert.method == "both" else None,
        nodes=_node_table(d, d.r_IT, table_checks, None),
        airways=_airway_table(d, d.r_IS, table_checks, None),
        show_paper_r_IT=False,
        show_max_r_AW=False,
        comparison=None,
        legend=_legend(md),
        notes=[],
        simulation=None,
        max_rows=MAX_TABLE_ROWS,
    )
    ctx["data"] = {"map": md, "replay": None}
    return ctx


def render_certificate_html(cert, now=None) -> str:
    """The certification report of a `Certificate` as one HTML page."""
    return _render(certificate_context(cert, now))


def write_certificate_report(path, cert) -> None:
    write_text_atomic(path, render_certificate_html(cert))


# --------------------------------------------------------------------------- simulation report
def simulation_report_context(run, now=None) -> dict:
    """The simulation page of a `skydesign.pipeline.SimulationRun`: the certificate page with the simulation on top."""
    design, cert = run.design, run.certificate
    sim = simulation_context(run.simulation, design)
    status = (sim or {}).get("metrics", {}).get("status", "pass" if sim and sim["ok"] else "fail")
    ctx = certificate_context(cert, now)
    ctx.update(head(design, cert.method, status, "simulation", now))
    sentence = sim["sentence"] if sim else "No simulation result."
    if not cert.certified:
        sentence = uncertified_note(cert) + " " + sentence
    ctx.update(kind="simulation", simulation=sim, sentence=sentence)
    ctx["data"] = {"map": ctx["data"]["map"], "replay": sim["replay"] if sim else None}
    return ctx


def uncertified_note(cert) -> str:
    """The warning that a simulation flew over a geometry that does not certify."""
    return (f"The flight is over an uncertified geometry ({len(cert.violations)} violation(s) by the {cert.method} "
            "check): the separation between carriageways is not guaranteed there, and the simulation verdict "
            "covers only the traffic that was flown.")


def render_simulation_html(run, now=None) -> str:
    """The simulation report of a `skydesign.pipeline.SimulationRun`: the design's map and tables with the
    simulation on top."""
    return _render(simulation_report_context(run, now))


def write_simulation_report(path, run) -> None:
    write_text_atomic(path, render_simulation_html(run))
