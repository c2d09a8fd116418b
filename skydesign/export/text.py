"""Text for people: the certificate summary on the terminal and the Markdown step summary, for one
file or several.

Pure functions from results to strings; the CLI writes them."""

from __future__ import annotations

import math

from skydesign.certify import Certificate
from skydesign.export.outcome import EXIT_CODES, Outcome
from skydesign.prepare.places import labelled, places
from skydesign.rules import check as rule_check
from skydesign.rules.check import MAX_PER_ELEMENT, MAX_PER_RULE
from skydesign.terminal import shown, shown_lines


# --------------------------------------------------------------------------- text
def count_text(n: int, counted_all: bool = True) -> str:
    """A count of checks or failures: ``n``, or ``at least n`` where a check stopped counting
    (`skydesign.rules.check.Check.counted_all`)."""
    return f"{n}" if counted_all else f"at least {n}"


def stopped_text(checks) -> str:
    """Why the counts are lower bounds ('' where every check counted all its instances)."""
    stopped = [f"{c.rule} at {c.n_failed}" for c in checks if not c.counted_all]
    if not stopped:
        return ""
    return (f"counting stopped after {rule_check.MAX_FAILED} failures of a rule ({', '.join(stopped)}); its other instances were not "
            f"checked, and the worst of those checked are listed")


def violations_text(violations, limit: int = 20, indent: str = "  ", network=None, total: int | None = None,
                    counted_all: bool = True) -> list[str]:
    """The first ``limit`` violations, one line each with its place in street names when
    ``network`` has them (`skydesign.prepare.places`), and the fix; then how many more there are
    (``total``: every failure, listed or not; a lower bound where not ``counted_all``)."""
    lines = []
    where = places(network) if network is not None and violations else None
    for v in violations[:limit]:
        short = "" if v.required is None or v.actual is None else f" (short by {v.required - v.actual:.3g} m)"
        lines.append(f"{indent}{labelled(v.label, where.of(v) if where is not None else '')}: {v.message}{short}")
        if v.fix:
            lines.append(f"{indent}  fix: {v.fix}")
    total = len(violations) if total is None else max(total, len(violations))
    if len(violations) > limit:
        lines.append(f"{indent}... and {len(violations) - limit} more listed (see --json or the report)")
    if total > len(violations):
        lines.append(f"{indent}{count_text(total - len(violations), counted_all)} more failures are counted, not listed "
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
            lines.append(f"  exact clearance: {_clearance(cert)} at the closest foreign pair (r_a = {d.params.r_a:g} m)")
    verdict = "CERTIFIED" if cert.certified else "NOT CERTIFIED"
    every = cert.counted_all
    lines.append(f"  {verdict}: {count_text(cert.n_checks, every)} checks, {count_text(cert.n_failed, every)} failed")
    if not every:
        lines.append(f"  note: {stopped_text(cert.checks)}")
    lines += violations_text(cert.violations, limit, network=d.network, total=cert.n_failed, counted_all=every)
    if cert.method == "both":
        every = cert.paper_counted_all
        word = "hold" if cert.paper_certified else f"fail in {count_text(cert.paper_n_failed, every)} places"
        lines.append(f"  the paper's conditions (Propositions 1-4, C1-C4, T, V) {word}; they are sufficient, not necessary, and do not decide")
        if not every:
            lines.append(f"    note: {stopped_text(cert.paper_checks)}")
        lines += violations_text(cert.paper_violations, min(limit, 10), indent="    ", network=d.network,
                                 total=cert.paper_n_failed, counted_all=every)
    return shown_lines(lines)


def _clearance(cert: Certificate) -> str:
    """The least exact clearance ("at most" where a check stopped counting), or the distance within
    which no foreign volumes are."""
    if cert.min_clearance_m is None:
        return f"over {cert.clearance_cutoff_m:g} m"
    return f"{'' if cert.counted_all else 'at most '}{cert.min_clearance_m:.3f} m"


def outcome_line(outcome: Outcome) -> str:
    """One line per file: ``net.graphml: NOT CERTIFIED (13 checks, 2 failed)``."""
    cert = outcome.certificate
    if cert is None:
        more = f" (and {len(outcome.problems) - 1} more problems)" if len(outcome.problems) > 1 else ""
        return f"{outcome.path}: ERROR: {outcome.problems[0]}{more}"
    verdict = "CERTIFIED" if cert.certified else "NOT CERTIFIED"
    clearance = "" if cert.method == "paper" else f", exact clearance {_clearance(cert)}"
    every = cert.counted_all
    return (f"{outcome.path}: {verdict} ({count_text(cert.n_checks, every)} checks, {count_text(cert.n_failed, every)} failed"
            f"{clearance}, method {cert.method})")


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


# --------------------------------------------------------------------------- Markdown (a CI job summary)
def _md(text) -> str:
    return shown(text).replace("\\", "\\\\").replace("|", "\\|").replace("\r", " ").replace("\n", " ")


def _md_metres(x) -> str:
    return "—" if x is None or not math.isfinite(float(x)) else f"{float(x):.3f}"


def outcomes_markdown(outcomes, limit: int = 5) -> str:
    """A Markdown summary: per file a table of its verdict and checks, and a table of its worst violations
    (each with its place in street names where the network has them)."""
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
        paper = {None: "—", True: "hold", False: f"fail ({count_text(cert.paper_n_failed, cert.paper_counted_all)})"}[cert.paper_certified]
        every = cert.counted_all
        lines += ["| verdict | method | checks | failed | least exact clearance | r_a | paper's conditions |",
                  "|---|---|---|---|---|---|---|",
                  f"| {cert.status.replace('_', ' ')} | {cert.method} | {count_text(cert.n_checks, every)} "
                  f"| {count_text(cert.n_failed, every)} | {clearance} "
                  f"| {cert.design.params.r_a:g} m | {paper} |", ""]
        if cert.violations:
            shown = cert.violations[:limit]
            where = places(cert.design.network)
            lines += [f"Worst violations ({len(shown)} of {count_text(cert.n_failed, every)}):", "",
                      "| rule | where | required (m) | actual (m) | fix |", "|---|---|---|---|---|"]
            lines += [f"| {_md(v.rule)} | {_md(labelled(v.label, where.of(v)))} | {_md_metres(v.required)} "
                      f"| {_md_metres(v.actual)} | {_md(v.fix)} |" for v in shown] + [""]
    return "\n".join(lines) + "\n"
