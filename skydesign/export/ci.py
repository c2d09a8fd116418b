"""Results for CI: JUnit XML, GitHub annotations and SARIF 2.1.0 (with GraphML line numbers), for one
file or several, as pre-commit and CI pass them.

Pure functions from results to strings; the CLI writes them."""

from __future__ import annotations

import os
import re
from pathlib import Path
from urllib.parse import quote
from xml.sax.saxutils import escape, quoteattr, unescape

from skydesign import __version__
from skydesign.certify import Certificate, instance_place
from skydesign.export.outcome import worst_exit_code
from skydesign.export.text import count_text, stopped_text
from skydesign.io import json_number
from skydesign.prepare.places import labelled, places
from skydesign.rules.catalogue import RULE_DESCRIPTIONS, RULE_TITLES, check_label
from skydesign.rules.check import reported
from skydesign.rules.names import volume_where
from skydesign.terminal import github_data, github_property, shown

# --------------------------------------------------------------------------- CI formats
#: A rule with at most this many instances gets one JUnit testcase per instance; a larger one gets its
#: listed failures, one testcase for the instances that pass and one for the failures not listed.
JUNIT_CASES_PER_RULE = 2000


def junit_xml(cert: Certificate) -> str:
    """JUnit XML: testcases with unique names (the labels), failures with their place in street names
    where the network has them (`skydesign.prepare.places`) and required vs actual (bounded per rule)."""
    return "\n".join(['<?xml version="1.0" encoding="utf-8"?>', "<testsuites>", *_junit_suite(cert), "</testsuites>"]) + "\n"


def _junit_suite(cert: Certificate) -> list[str]:
    """The lines of one ``<testsuite>`` element: a testcase per check instance, or for a rule with more
    than `JUNIT_CASES_PER_RULE` instances its listed failures and two counting testcases. A failure's
    message and text begin with its place in street names (``Mannerheimintie between Kaivokatu and
    Postikatu: ...``) where the network has them."""
    net = cert.design.network
    where = places(net)
    vol = None
    failures = {v.label: v for v in cert.violations}
    cases = []
    n_failures = 0

    def case(rule, label, v=None, text=None, place=""):
        body = ""
        at = _at(where.of(v) if v is not None else place)
        if v is not None:
            body = (f"<failure message={quoteattr(shown(at + v.message))} type={quoteattr(v.rule)}>"
                    f"{escape(shown(f'{at}required {v.required} m, actual {v.actual} m. fix: {v.fix}'))}</failure>")
        elif text is not None:
            body = f"<failure message={quoteattr(shown(at + text))} type={quoteattr(rule)}>{escape(shown(at + text))}</failure>"
        cases.append(f'    <testcase classname={quoteattr("skydesign." + rule)} name={quoteattr(shown(label))}>{body}</testcase>')

    for check in cert.checks:
        if check.rule == "X" and vol is None:
            from skydesign.geometry import volumes

            vol = volumes(cert.design)
        if check.complete and len(check) <= JUNIT_CASES_PER_RULE:
            passed = check.passed
            for i in range(len(check)):
                label = check_label(check, i, net, vol)
                v = failures.get(label)
                n_failures += not passed[i]
                counted = not passed[i] and v is None
                text = None if not counted else (
                    f"required {check.required[i]:.6g} m, actual {check.actual[i]:.6g} m "
                    f"(counted, not listed: the worst of each rule and place are)")
                case(check.rule, label, v, text, where.at(**instance_place(check, i, vol)) if counted else "")
            continue
        listed = reported(check)
        for i in listed:
            label = check_label(check, int(i), net, vol)
            n_failures += label in failures
            case(check.rule, label, failures.get(label))
        bad = check.n_failed
        every = check.counted_all
        case(check.rule, f"{check.rule}[{count_text(len(check) - bad, every)} instances that pass]")
        if bad > len(listed):
            n_failures += 1
            more = "" if every else f" (it stopped counting there: {stopped_text([check])})"
            case(check.rule, f"{check.rule}[{count_text(bad - len(listed), every)} failures not listed]",
                 text=f"{count_text(bad - len(listed), every)} more instances of {check.rule} fail; the worst are listed{more}")
    name = shown(f"skydesign certify {net.source} ({cert.method})")
    head = f'  <testsuite name={quoteattr(name)} tests="{len(cases)}" failures="{n_failures}" errors="0">'
    return [head, *cases, "  </testsuite>"]


def github_annotations(cert: Certificate) -> str:
    """GitHub Actions ``::error`` lines, worst first, then a ``::notice`` with the verdict. The title
    is the violation's label; the message begins with its place in street names where the network has
    them (`skydesign.prepare.places`).

    Escaped as GitHub's toolkit escapes (`skydesign.terminal.github_property`, `github_data`), so
    no id or file name can end a property, start another command or hide the ones after it.
    """
    path = github_property(cert.design.network.source)
    lines: list[str] = []
    if cert.violations:  # the street places are looked up only when there is a violation to place
        where = places(cert.design.network)
        lines = [
            f"::error file={path},title={github_property(v.label)}::{github_data(_at(where.of(v)) + v.message + '. fix: ' + v.fix)}"
            for v in cert.violations
        ]
    every = cert.counted_all
    more = f" ({count_text(cert.violations_truncated, every)} not annotated: the worst are)" if cert.violations_truncated else ""
    stopped = "" if every else f"; {stopped_text(cert.checks)}"
    lines.append(f"::notice file={path},title=skydesign certify::{cert.status}: {count_text(cert.n_checks, every)} checks, "
                 f"{count_text(cert.n_failed, every)} failed{more}{stopped}")
    return "\n".join(lines) + "\n"


def _at(place: str) -> str:
    """``"<place>: "`` before a message, or nothing for a network without street names."""
    return f"{place}: " if place else ""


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


def _elements(v, net) -> list[tuple[str, tuple]]:
    """The nodes and airways a violation names, in ids: ``("node", (id,))``, ``("airway", (u, v))``."""
    out = [("node", (net.node_ids[x],)) for x in v.nodes] + [("airway", tuple(net.airway_ids(e))) for e in v.airways]
    for ref in v.volumes:
        (kind, ids), = volume_where(net, ref).items()
        out.append(("node", (ids,)) if kind == "intersection" else ("airway", tuple(ids)))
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


def _sarif_result(v, net, rule_index: dict, artifact: dict, index: int, lines: dict, decides: bool) -> dict:
    """One SARIF result: the message ``label (street place): what failed. Fix: ...``, the element's line,
    its ids as logical locations, and in ``properties`` the label, numbers, fix and ``place``."""
    elements = _elements(v, net)
    logical = [{"name": "-".join(ids), "kind": "element", "fullyQualifiedName": f"{kind} {'-'.join(ids)}"} for kind, ids in elements]
    physical: dict = {"artifactLocation": {**artifact, "index": index}}
    line = next((lines[(("node",) if kind == "node" else ("edge",)) + ids] for kind, ids in elements
                 if (("node",) if kind == "node" else ("edge",)) + ids in lines), None)
    # GitHub code scanning places a result by its line: the element's, else the graph's, else the first
    physical["region"] = {"startLine": line if line is not None else lines.get(("graph",), 1)}
    place = places(net).of(v)
    text = f"{labelled(v.label, place)}: {v.message}" + (f". Fix: {v.fix}" if v.fix else "")
    if not decides:
        text = "the paper's condition fails (sufficient, not necessary; the exact check decides): " + text
    location: dict[str, object] = {"physicalLocation": physical}
    if logical:
        location["logicalLocations"] = logical
    return {
        "ruleId": v.rule,
        "ruleIndex": rule_index[v.rule],
        "level": "error" if decides else "note",
        "message": {"text": text},
        "locations": [location],
        "partialFingerprints": {"skydesignLabel/v1": f"{artifact['uri']}:{v.label}"},
        "properties": {"label": v.label, "quantity": v.quantity, "required_m": json_number(v.required),
                       "actual_m": json_number(v.actual), "fix": v.fix, "place": place},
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
        net = o.certificate.design.network
        results += [_sarif_result(v, net, rule_index, artifact, index, lines, True) for v in o.certificate.violations]
        results += [_sarif_result(v, net, rule_index, artifact, index, lines, False) for v in o.certificate.paper_violations]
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
