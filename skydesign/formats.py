"""Result documents: the JSON result, a text summary, JUnit XML, GitHub annotations, SARIF 2.1.0 and a
Markdown summary (the last four also for several files at once, as pre-commit and CI pass them).

Pure functions from results to strings; the CLI writes them.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote
from xml.sax.saxutils import escape, quoteattr, unescape

import numpy as np

from skydesign import __version__
from skydesign.certify import (
    MAX_PER_ELEMENT,
    MAX_PER_RULE,
    Certificate,
    airway_requirements,
    check_label,
    node_requirements,
    reported,
)
from skydesign.network import KIND_NAMES, Network
from skydesign.places import places
from skydesign.propositions import RULE_DESCRIPTIONS, RULE_TITLES, min_angles
from skydesign.terminal import github_data, github_property, plain_path, shown, shown_lines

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
        "path": plain_path(network.source),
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
    smallest = min_angles(network)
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
    out["violations"] = violation_dicts(cert.violations, net)
    out["violations_total"] = cert.n_failed
    out["violations_truncated"] = cert.violations_truncated
    out["checks"] = {
        "count": cert.n_checks,
        "failed": cert.n_failed,
        "by_rule": _counts_by_rule(cert.checks),
    }
    if cert.method != "paper":
        out["exact"] = {"min_clearance_m": _num(cert.min_clearance_m), "pairs_within_m": _num(cert.clearance_cutoff_m)}
    if cert.method == "both":
        out["paper"] = {
            "status": "certified" if cert.paper_certified else "not_certified",
            "checks": {"count": sum(len(c) for c in cert.paper_checks), "failed": cert.paper_n_failed,
                       "by_rule": _counts_by_rule(cert.paper_checks)},
            "violations": violation_dicts(cert.paper_violations, net),
            "violations_total": cert.paper_n_failed,
            "violations_truncated": max(0, cert.paper_n_failed - len(cert.paper_violations)),
        }
    return out


def violation_dicts(violations, network) -> list[dict]:
    """The JSON form of violations: `Violation.to_dict` and ``place``, the street names (or '')."""
    if not violations:
        return []
    where = places(network)
    return [{**v.to_dict(), "place": where.of(v.where)} for v in violations]


def _counts_by_rule(checks) -> dict:
    out: dict = {}
    for c in checks:
        row = out.setdefault(c.rule, {"count": 0, "failed": 0})
        row["count"] += len(c)
        row["failed"] += int((~c.passed).sum())
    return out


# --------------------------------------------------------------------------- text
def violations_text(violations, limit: int = 20, indent: str = "  ", network=None, total: int | None = None) -> list[str]:
    """The first ``limit`` violations, one line each with its place in street names when
    ``network`` has them (`skydesign.places`), and the fix; then how many more there are
    (``total``: every failure, listed or not)."""
    lines = []
    where = places(network) if network is not None and violations else None
    for v in violations[:limit]:
        short = "" if v.required is None or v.actual is None else f" (short by {v.required - v.actual:.3g} m)"
        place = where.of(v.where) if where is not None else ""
        lines.append(f"{indent}{v.label}{f' ({place})' if place else ''}: {v.message}{short}")
        if v.fix:
            lines.append(f"{indent}  fix: {v.fix}")
    total = len(violations) if total is None else max(total, len(violations))
    if len(violations) > limit:
        lines.append(f"{indent}... and {len(violations) - limit} more listed (see --json or the report)")
    if total > len(violations):
        lines.append(f"{indent}{total - len(violations)} more failures are counted, not listed "
                     f"(at most {MAX_PER_ELEMENT} per rule and element, {MAX_PER_RULE} per rule, the worst first)")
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
    lines.append(f"  {verdict}: {cert.n_checks} checks, {cert.n_failed} failed")
    lines += violations_text(cert.violations, limit, network=d.network, total=cert.n_failed)
    if cert.method == "both":
        word = "hold" if cert.paper_certified else f"fail in {cert.paper_n_failed} places"
        lines.append(f"  the paper's conditions (Propositions 1-4, C1-C4, T, V) {word}; they are sufficient, not necessary, and do not decide")
        lines += violations_text(cert.paper_violations, min(limit, 10), indent="    ", network=d.network,
                                 total=cert.paper_n_failed)
    return shown_lines(lines)


# --------------------------------------------------------------------------- CI formats
#: A rule with at most this many instances gets one JUnit testcase per instance; a larger one gets its
#: listed failures, one testcase for the instances that pass and one for the failures not listed.
JUNIT_CASES_PER_RULE = 2000


def junit_xml(cert: Certificate) -> str:
    """JUnit XML: testcases with unique names, failures with required vs actual (bounded per rule)."""
    return "\n".join(['<?xml version="1.0" encoding="utf-8"?>', "<testsuites>", *_junit_suite(cert), "</testsuites>"]) + "\n"


def _junit_suite(cert: Certificate) -> list[str]:
    """The lines of one ``<testsuite>`` element: a testcase per check instance, or for a rule with more
    than `JUNIT_CASES_PER_RULE` instances its listed failures and two counting testcases."""
    net = cert.design.network
    vol = None
    failures = {v.label: v for v in cert.violations}
    cases = []
    n_failures = 0

    def case(rule, label, v=None, text=None):
        body = ""
        if v is not None:
            body = (f"<failure message={quoteattr(shown(v.message))} type={quoteattr(v.rule)}>"
                    f"{escape(shown(f'required {v.required} m, actual {v.actual} m. fix: {v.fix}'))}</failure>")
        elif text is not None:
            body = f"<failure message={quoteattr(text)} type={quoteattr(rule)}>{escape(text)}</failure>"
        cases.append(f'    <testcase classname={quoteattr("skydesign." + rule)} name={quoteattr(shown(label))}>{body}</testcase>')

    for check in cert.checks:
        if check.rule == "X" and vol is None:
            from skydesign.geometry import volumes

            vol = volumes(cert.design)
        if len(check) <= JUNIT_CASES_PER_RULE:
            passed = check.passed
            for i in range(len(check)):
                label = check_label(check, i, net, vol)
                v = failures.get(label)
                n_failures += not passed[i]
                text = None if passed[i] or v is not None else (
                    f"required {check.required[i]:.6g} m, actual {check.actual[i]:.6g} m "
                    f"(counted, not listed: the worst of each rule and place are)")
                case(check.rule, label, v, text)
            continue
        listed = reported(check)
        for i in listed:
            label = check_label(check, int(i), net, vol)
            n_failures += label in failures
            case(check.rule, label, failures.get(label))
        bad = int((~check.passed).sum())
        case(check.rule, f"{check.rule}[{len(check) - bad} instances that pass]")
        if bad > len(listed):
            n_failures += 1
            case(check.rule, f"{check.rule}[{bad - len(listed)} failures not listed]",
                 text=f"{bad - len(listed)} more instances of {check.rule} fail; the worst are listed")
    name = shown(f"skydesign certify {net.source} ({cert.method})")
    head = f'  <testsuite name={quoteattr(name)} tests="{len(cases)}" failures="{n_failures}" errors="0">'
    return [head, *cases, "  </testsuite>"]


def github_annotations(cert: Certificate) -> str:
    """GitHub Actions ``::error`` lines, worst first, then a ``::notice`` with the verdict.

    Escaped as GitHub's toolkit escapes (`skydesign.terminal.github_property`, `github_data`), so
    no id or file name can end a property, start another command or hide the ones after it.
    """
    path = github_property(cert.design.network.source)
    lines = [
        f"::error file={path},title={github_property(v.label)}::{github_data(v.message + '. fix: ' + v.fix)}"
        for v in cert.violations
    ]
    more = f" ({cert.violations_truncated} not annotated: the worst are)" if cert.violations_truncated else ""
    lines.append(f"::notice file={path},title=skydesign certify::{cert.status}: {cert.n_checks} checks, {cert.n_failed} failed{more}")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- several files (pre-commit, CI)
EXIT_CODES = {"certified": 0, "not_certified": 1, "input_error": 2, "internal_error": 3}


@dataclass(frozen=True)
class Outcome:
    """What ``certify`` made of one network file: its certificate, or the problems that stopped it.

    ``status`` is ``certified``, ``not_certified``, ``input_error`` (exit 2) or ``internal_error`` (exit 3).
    """

    path: str
    certificate: Certificate | None = None
    problems: tuple = ()
    error_status: str = "input_error"

    @property
    def status(self) -> str:
        return self.error_status if self.certificate is None else self.certificate.status

    @property
    def exit_code(self) -> int:
        return EXIT_CODES[self.status]


def worst_exit_code(outcomes) -> int:
    """The exit code of several files: the worst of theirs (0 < 1 < 2 < 3)."""
    return max((o.exit_code for o in outcomes), default=0)


def failed_count(cert: Certificate) -> int:
    """Failed checks that decide, counting those a bounded violation list leaves out."""
    total = getattr(cert, "violations_total", None)
    return len(cert.violations) if total is None else int(total)


def _clearance(cert: Certificate) -> str:
    """The least exact clearance, or the distance within which no foreign volumes are."""
    if cert.min_clearance_m is None:
        return f"over {cert.clearance_cutoff_m:g} m"
    return f"{cert.min_clearance_m:.3f} m"


def outcome_line(outcome: Outcome) -> str:
    """One line per file: ``net.graphml: NOT CERTIFIED (13 checks, 2 failed)``."""
    cert = outcome.certificate
    if cert is None:
        more = f" (and {len(outcome.problems) - 1} more problems)" if len(outcome.problems) > 1 else ""
        return f"{outcome.path}: ERROR: {outcome.problems[0]}{more}"
    verdict = "CERTIFIED" if cert.certified else "NOT CERTIFIED"
    clearance = "" if cert.method == "paper" else f", exact clearance {_clearance(cert)}"
    return f"{outcome.path}: {verdict} ({cert.n_checks} checks, {failed_count(cert)} failed{clearance}, method {cert.method})"


def outcomes_text(outcomes, limit: int = 5) -> str:
    """The text output of ``certify`` on several files: a line per file, its worst violations, a total."""
    lines = []
    for o in outcomes:
        lines.append(outcome_line(o))
        if o.certificate is None:
            lines += [f"  error: {p}" for p in o.problems[1:]]
        else:
            lines += violations_text(o.certificate.violations, limit, network=o.certificate.design.network)
    counts = {s: sum(o.status == s for o in outcomes) for s in EXIT_CODES}
    errors = counts["input_error"] + counts["internal_error"]
    lines.append(f"skydesign certify: {len(outcomes)} networks: {counts['certified']} certified, "
                 f"{counts['not_certified']} not certified, {errors} not checked (errors)")
    return shown_lines(lines)


def outcomes_json(outcomes) -> dict:
    """The JSON result of several files: each file's certificate result (or its errors) under ``files``."""
    worst = worst_exit_code(outcomes)
    files = [certificate_json(o.certificate) if o.certificate is not None
             else {"input": {"path": plain_path(o.path)}, "status": o.status, "errors": list(o.problems)} for o in outcomes]
    return {
        "schema_version": SCHEMA_VERSION,
        "tool": {"name": "skydesign", "version": __version__},
        "status": {v: k for k, v in EXIT_CODES.items()}[worst] if outcomes else "certified",
        "exit_code": worst,
        "files": files,
    }


def outcomes_junit(outcomes) -> str:
    """JUnit XML with one testsuite per file; a file that could not be checked is one ``<error>``."""
    suites = []
    for o in outcomes:
        if o.certificate is not None:
            suites += _junit_suite(o.certificate)
            continue
        text = escape("\n".join(shown(p) for p in o.problems))
        suites += [f'  <testsuite name={quoteattr(shown(f"skydesign certify {o.path}"))} tests="1" failures="0" errors="1">',
                   f'    <testcase classname="skydesign.input" name={quoteattr(shown(o.path))}>'
                   f'<error message={quoteattr(shown(o.problems[0]))} type={quoteattr(o.status)}>{text}</error></testcase>',
                   "  </testsuite>"]
    return "\n".join(['<?xml version="1.0" encoding="utf-8"?>', "<testsuites>", *suites, "</testsuites>"]) + "\n"


def outcomes_github(outcomes) -> str:
    """GitHub annotations of several files; a file that could not be checked is one ``::error``."""
    parts = []
    for o in outcomes:
        if o.certificate is not None:
            parts.append(github_annotations(o.certificate))
        else:
            parts += [f"::error file={github_property(o.path)},title=skydesign certify::{github_data(p)}\n" for p in o.problems]
    return "".join(parts)


# --------------------------------------------------------------------------- SARIF 2.1.0
SARIF_SCHEMA_URI = "https://json.schemastore.org/sarif-2.1.0.json"
_GRAPHML_ELEMENT = re.compile(r"<(graph|node|edge)\b[^>]*>")
_XML_ATTRIBUTE = re.compile(r"""\b(id|source|target)\s*=\s*(?:"([^"]*)"|'([^']*)')""")


def graphml_lines(text: str) -> dict:
    """Line numbers (1-based) of the GraphML elements: ``("graph",)``, ``("node", id)`` and
    ``("edge", source, target)`` (both orders)."""
    out: dict = {}
    line, last = 1, 0
    for match in _GRAPHML_ELEMENT.finditer(text):
        attrs = {m.group(1): unescape(m.group(2) if m.group(2) is not None else m.group(3), {"&quot;": '"', "&apos;": "'"})
                 for m in _XML_ATTRIBUTE.finditer(match.group(0))}
        line, last = line + text.count("\n", last, match.start()), match.start()
        if match.group(1) == "graph":
            out.setdefault(("graph",), line)
        elif match.group(1) == "node" and "id" in attrs:
            out.setdefault(("node", attrs["id"]), line)
        elif "source" in attrs and "target" in attrs:
            out.setdefault(("edge", attrs["source"], attrs["target"]), line)
            out.setdefault(("edge", attrs["target"], attrs["source"]), line)
    return out


def _places(where: dict) -> list[tuple[str, tuple]]:
    """The nodes and airways a violation's ``where`` names: ``("node", (id,))``, ``("airway", (u, v))``."""
    out = []

    def add(key, value):
        if key in ("node", "intersection"):
            out.append(("node", (value,)))
        elif key in ("airway", "connector", "carriageway"):
            out.append(("airway", tuple(value)))
        elif key == "nodes":
            out.extend(("node", (n,)) for n in value)
        elif key == "airways":
            out.extend(("airway", tuple(a)) for a in value)
        elif key == "volumes":
            for volume in value:
                for k, v in volume.items():
                    add(k, v)

    for key, value in where.items():
        add(key, value)
    return list(dict.fromkeys(out))


def _sarif_rule(rule: str) -> dict:
    title = RULE_TITLES.get(rule, rule)
    words = re.sub(r"[^A-Za-z0-9 ]", " ", title.split(":", 1)[-1]).split()
    description = RULE_DESCRIPTIONS.get(rule, title)
    return {
        "id": rule,
        "name": "".join(w[:1].upper() + w[1:] for w in words) or rule,
        "shortDescription": {"text": title},
        "fullDescription": {"text": description},
        "help": {"text": description},
        "defaultConfiguration": {"level": "error"},
    }


def _artifact_uri(path: str) -> dict:
    p = Path(path)
    if p.is_absolute():
        return {"uri": p.as_uri()}
    return {"uri": quote(p.as_posix()), "uriBaseId": "SRCROOT"}


def _sarif_result(v, rule_index: dict, artifact: dict, index: int, lines: dict, decides: bool) -> dict:
    places = _places(v.where)
    logical = [{"name": "-".join(ids), "kind": "element", "fullyQualifiedName": f"{kind} {'-'.join(ids)}"} for kind, ids in places]
    physical: dict = {"artifactLocation": {**artifact, "index": index}}
    line = next((lines[(("node",) if kind == "node" else ("edge",)) + ids] for kind, ids in places
                 if (("node",) if kind == "node" else ("edge",)) + ids in lines), None)
    # GitHub code scanning places a result by its line: the element's, else the graph's, else the first
    physical["region"] = {"startLine": line if line is not None else lines.get(("graph",), 1)}
    text = f"{v.label}: {v.message}" + (f". Fix: {v.fix}" if v.fix else "")
    if not decides:
        text = "the paper's condition fails (sufficient, not necessary; the exact check decides): " + text
    location = {"physicalLocation": physical}
    if logical:
        location["logicalLocations"] = logical
    return {
        "ruleId": v.rule,
        "ruleIndex": rule_index[v.rule],
        "level": "error" if decides else "note",
        "message": {"text": text},
        "locations": [location],
        "partialFingerprints": {"skydesignLabel/v1": f"{artifact['uri']}:{v.label}"},
        "properties": {"label": v.label, "quantity": v.quantity, "required_m": _num(v.required),
                       "actual_m": _num(v.actual), "fix": v.fix},
    }


def outcomes_sarif(outcomes, texts: dict | None = None, root: str | None = None) -> dict:
    """A SARIF 2.1.0 log: one run, one result per violation, located in its file and at its node or airway.

    Parameters
    ----------
    outcomes : the `Outcome` of each file.
    texts : each file's GraphML text by path, to give the line of the node or edge a result is about.
    root : the directory relative paths are relative to (``SRCROOT``; default the working directory).
    """
    texts = texts or {}
    rules = list(RULE_TITLES)
    for o in outcomes:
        if o.certificate is not None:
            rules += [v.rule for v in (*o.certificate.violations, *o.certificate.paper_violations) if v.rule not in rules]
    rule_index = {r: i for i, r in enumerate(rules)}
    artifacts, results, notifications = [], [], []
    for index, o in enumerate(outcomes):
        artifact = _artifact_uri(o.path)
        artifacts.append({"location": artifact} if o.certificate is None else
                         {"location": artifact, "hashes": {"sha-256": o.certificate.design.network.sha256}})
        if o.certificate is None:
            notifications += [{"level": "error", "message": {"text": f"{o.path}: {p}"},
                               "locations": [{"physicalLocation": {"artifactLocation": {**artifact, "index": index}}}]}
                              for p in o.problems]
            continue
        lines = graphml_lines(texts[o.path]) if o.path in texts else {}
        results += [_sarif_result(v, rule_index, artifact, index, lines, True) for v in o.certificate.violations]
        results += [_sarif_result(v, rule_index, artifact, index, lines, False) for v in o.certificate.paper_violations]
    worst = worst_exit_code(outcomes)
    run = {
        "tool": {"driver": {"name": "skydesign", "version": __version__, "semanticVersion": __version__,
                            "rules": [_sarif_rule(r) for r in rules]}},
        "originalUriBaseIds": {"SRCROOT": {"uri": Path(root or os.getcwd()).as_uri() + "/"}},
        "invocations": [{"executionSuccessful": worst < 2, "exitCode": worst, "toolExecutionNotifications": notifications}],
        "artifacts": artifacts,
        "results": results,
    }
    return {"$schema": SARIF_SCHEMA_URI, "version": "2.1.0", "runs": [run]}


# --------------------------------------------------------------------------- Markdown (a CI job summary)
def _md(text) -> str:
    return shown(text).replace("\\", "\\\\").replace("|", "\\|").replace("\r", " ").replace("\n", " ")


def _md_metres(x) -> str:
    return "—" if x is None or not math.isfinite(float(x)) else f"{float(x):.3f}"


def outcomes_markdown(outcomes, limit: int = 5) -> str:
    """A Markdown summary: per file a table of its verdict and checks, and a table of its worst violations."""
    certified = sum(o.status == "certified" for o in outcomes)
    lines = [f"## skydesign certify: {certified} of {len(outcomes)} networks certified", ""]
    for o in outcomes:
        cert = o.certificate
        mark = {"certified": "✅", "not_certified": "❌"}.get(o.status, "⚠️")
        lines += [f"### {mark} {_md(o.path)}", ""]
        if cert is None:
            lines += ["| verdict | problem |", "|---|---|"] + [f"| {o.status.replace('_', ' ')} | {_md(p)} |" for p in o.problems] + [""]
            continue
        clearance = "—" if cert.method == "paper" else _clearance(cert)
        paper = {None: "—", True: "hold", False: f"fail ({cert.paper_n_failed})"}[cert.paper_certified]
        lines += ["| verdict | method | checks | failed | least exact clearance | r_a | paper's conditions |",
                  "|---|---|---|---|---|---|---|",
                  f"| {cert.status.replace('_', ' ')} | {cert.method} | {cert.n_checks} | {failed_count(cert)} | {clearance} "
                  f"| {cert.design.params.r_a:g} m | {paper} |", ""]
        if cert.violations:
            shown = cert.violations[:limit]
            lines += [f"Worst violations ({len(shown)} of {failed_count(cert)}):", "",
                      "| rule | where | required (m) | actual (m) | fix |", "|---|---|---|---|---|"]
            lines += [f"| {_md(v.rule)} | {_md(v.label)} | {_md_metres(v.required)} | {_md_metres(v.actual)} | {_md(v.fix)} |"
                      for v in shown] + [""]
    return "\n".join(lines) + "\n"
