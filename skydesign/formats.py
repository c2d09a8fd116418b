"""Result documents: the JSON result of interface.md, a text summary, JUnit XML and GitHub annotations.

Pure functions from results to strings; the CLI writes them.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from skydesign import __version__
from skydesign.certify import (
    Certificate,
    airway_requirements,
    check_label,
    node_requirements,
)
from skydesign.network import KIND_NAMES, Network

SCHEMA_VERSION = "1"


def _num(x, digits: int = 6):
    if x is None:
        return None
    x = float(x)
    if not math.isfinite(x):
        return None
    return round(x, digits)


def input_block(network: Network) -> dict:
    return {
        "path": network.source,
        "sha256": network.sha256,
        "crs": network.crs,
        "nodes": network.n_nodes,
        "airways": network.n_airways,
    }


def node_rows(network: Network, r_IT, checks, binding=None) -> list[dict]:
    """Per node: id, kind, degree, smallest angle, r_IT, the largest r_IT required, binding rule, slack."""
    required, rule = node_requirements(checks, network.n_nodes)
    if binding is not None:
        rule = binding
    pairs = network.node_pairs
    smallest = np.full(network.n_nodes, np.nan)
    if len(pairs.node):
        np.fmin.at(smallest, pairs.node, pairs.theta)
    rows = []
    for i, node in enumerate(network.node_ids):
        rows.append({
            "id": node,
            "kind": KIND_NAMES[network.kind[i]],
            "degree": int(network.degree[i]),
            "min_angle_deg": _num(np.degrees(smallest[i]), 3),
            "r_IT": _num(r_IT[i]),
            "required_r_IT": _num(required[i]),
            "binding": rule[i] or None,
            "slack": _num(r_IT[i] - required[i]),
        })
    return rows


def airway_rows(network: Network, r_IS, checks, binding=None) -> list[dict]:
    required, rule = airway_requirements(checks, network.n_airways)
    if binding is not None:
        rule = binding
    rows = []
    for e in range(network.n_airways):
        u, v = network.edges[e]
        rows.append({
            "u": network.node_ids[u],
            "v": network.node_ids[v],
            "length": _num(network.length_m[e]),
            "vertical": bool(network.vertical[e]),
            "r_IS": _num(r_IS[e]),
            "required_r_IS": _num(required[e]),
            "binding": rule[e] or None,
        })
    return rows


def base_json(network: Network, params, method: str, status: str) -> dict:
    return {
        "schema_version": SCHEMA_VERSION,
        "tool": {"name": "skydesign", "version": __version__},
        "input": input_block(network),
        "parameters": params.to_dict(),
        "method": method,
        "status": status,
    }


def certificate_json(cert: Certificate) -> dict:
    d = cert.design
    net = d.network
    table_checks = cert.paper_checks or cert.checks
    out = base_json(net, d.params, cert.method, cert.status)
    out["nodes"] = node_rows(net, d.r_IT, table_checks)
    out["airways"] = airway_rows(net, d.r_IS, table_checks)
    out["violations"] = [v.to_dict() for v in cert.violations]
    out["checks"] = {
        "count": cert.n_checks,
        "failed": len(cert.violations),
        "by_rule": _counts_by_rule(cert.checks),
    }
    if cert.method != "paper":
        out["exact"] = {"min_clearance_m": _num(cert.min_clearance_m), "pairs_within_m": _num(cert.clearance_cutoff_m)}
    if cert.method == "both":
        out["paper"] = {
            "status": "certified" if cert.paper_certified else "not_certified",
            "checks": {"count": sum(len(c) for c in cert.paper_checks), "failed": len(cert.paper_violations),
                       "by_rule": _counts_by_rule(cert.paper_checks)},
            "violations": [v.to_dict() for v in cert.paper_violations],
        }
    return out


def _counts_by_rule(checks) -> dict:
    out: dict = {}
    for c in checks:
        row = out.setdefault(c.rule, {"count": 0, "failed": 0})
        row["count"] += len(c)
        row["failed"] += int((~c.passed).sum())
    return out


# --------------------------------------------------------------------------- text
def violations_text(violations, limit: int = 20, indent: str = "  ") -> list[str]:
    lines = []
    for v in violations[:limit]:
        short = "" if v.required is None or v.actual is None else f" (short by {v.required - v.actual:.3g} m)"
        lines.append(f"{indent}{v.label}: {v.message}{short}")
        if v.fix:
            lines.append(f"{indent}  fix: {v.fix}")
    if len(violations) > limit:
        lines.append(f"{indent}... and {len(violations) - limit} more (see --json or the report)")
    return lines


def header_lines(command: str, design, method: str) -> list[str]:
    """The first lines of a text summary: command, network counts, effective parameters."""
    net = design.network
    s = net.summary()
    return [
        f"skydesign {command} {net.source}  (method {method})",
        f"  network: {s['nodes']} nodes ({s['hubs']} hubs, {s['connections']} connections, {s['terminations']} terminations), {s['airways']} airways",
        "  parameters: " + ", ".join(f"{k} = {v:g} m" for k, v in design.params.to_dict().items()),
    ]


def certificate_text(cert: Certificate, limit: int = 20) -> str:
    d = cert.design
    lines = header_lines("certify", d, cert.method)
    if cert.method != "paper":
        if cert.min_clearance_m is None:
            lines.append(f"  exact clearance: no foreign volumes within {cert.clearance_cutoff_m:g} m of each other")
        else:
            lines.append(f"  exact clearance: {cert.min_clearance_m:.3f} m at the closest foreign pair (r_a = {d.params.r_a:g} m)")
    verdict = "CERTIFIED" if cert.certified else "NOT CERTIFIED"
    lines.append(f"  {verdict}: {cert.n_checks} checks, {len(cert.violations)} failed")
    lines += violations_text(cert.violations, limit)
    if cert.method == "both":
        word = "hold" if cert.paper_certified else f"fail in {len(cert.paper_violations)} places"
        lines.append(f"  the paper's conditions (Propositions 1-4, C1-C4, T, V) {word}; they are sufficient, not necessary, and do not decide")
        lines += violations_text(cert.paper_violations, min(limit, 10), indent="    ")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- CI formats
def junit_xml(cert: Certificate) -> str:
    """One testcase per check instance (unique names), failures with required vs actual."""
    net = cert.design.network
    vol = None
    failures = {v.label: v for v in cert.violations}
    cases = []
    for check in cert.checks:
        if check.rule == "X":
            from skydesign.geometry import volumes

            vol = volumes(cert.design)
        for i in range(len(check)):
            label = check_label(check, i, net, vol)
            body = ""
            if label in failures:
                v = failures[label]
                body = (f"<failure message={quoteattr(v.message)} type={quoteattr(v.rule)}>"
                        f"{escape(f'required {v.required} m, actual {v.actual} m. fix: {v.fix}')}</failure>")
            cases.append(f'    <testcase classname={quoteattr("skydesign." + check.rule)} name={quoteattr(label)}>{body}</testcase>')
    name = f"skydesign certify {net.source} ({cert.method})"
    head = (f'<?xml version="1.0" encoding="utf-8"?>\n<testsuites>\n  <testsuite name={quoteattr(name)} '
            f'tests="{len(cases)}" failures="{len(cert.violations)}" errors="0">')
    return "\n".join([head, *cases, "  </testsuite>", "</testsuites>"]) + "\n"


def github_annotations(cert: Certificate) -> str:
    """GitHub Actions ``::error`` lines, worst first, then a ``::notice`` with the verdict."""
    path = cert.design.network.source

    def esc(text: str) -> str:
        return text.replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")

    lines = [
        f"::error file={esc(path)},title={esc(v.label)}::{esc(v.message + '. fix: ' + v.fix)}"
        for v in cert.violations
    ]
    lines.append(f"::notice file={esc(path)},title=skydesign certify::{cert.status}: {cert.n_checks} checks, {len(cert.violations)} failed")
    return "\n".join(lines) + "\n"
