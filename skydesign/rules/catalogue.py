"""The catalogue of rules: one `Rule` record per rule (the data in ``rules.toml``), and every table
about rules derived from it.

A record holds what a reader, a report and the diagnosis need to know of its rule: its code and
title, a description (the help text of SARIF rules), the quantities its checks measure, how
``actual`` must compare with ``required``, the functions that name a failed instance (label) and
say what failed and how to fix it (message), the cause the diagnosis gives its failures
(`skydesign.sizing.diagnosis`), what a map paints for a failure (the node, the airway, or every
element named), and where the rule comes from.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources

from skydesign.rules import added, exact, paper
from skydesign.rules.check import Check, Violation
from skydesign.rules.codes import RuleCode, Strictness

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


@dataclass(frozen=True)
class Rule:
    """One rule.

    ``paints`` is ``"node"`` when a failure is about the node's radius alone (a map paints the
    node), ``"airway"`` when it is about the airway's strip alone, ``""`` when it is about every
    element it names. ``bounds_from_above``: the rule limits radii and widths from above (the paper
    method meets the others by growing the radii; these it can only fail). ``cause`` is the
    diagnosis cause of a failure (rule X: split by what its two volumes are; C1, C2, C3, P2 may
    become ``acute_fork``: `skydesign.sizing.diagnosis`).
    """

    code: RuleCode
    title: str
    description: str
    quantities: tuple[str, ...]
    strictness: Strictness
    label: Callable[..., str]
    message: Callable[..., tuple[str, str]]
    cause: str
    paints: str
    reference: str
    bounds_from_above: bool = False


#: The modules a rule's ``source`` names.
SOURCES = {"paper": paper, "added": added, "exact": exact}


def _record(code: str, entry: dict) -> Rule:
    """A `Rule` from its table in ``rules.toml``; its label and message are ``<code>_label`` and
    ``<code>_message`` of its source module."""
    module = SOURCES[entry["source"]]
    return Rule(
        code=RuleCode(code),
        title=entry["title"],
        description=entry["description"],
        quantities=tuple(entry["quantities"]),
        strictness=Strictness(entry["strictness"]),
        label=getattr(module, f"{code.lower()}_label"),
        message=getattr(module, f"{code.lower()}_message"),
        cause=entry["cause"],
        paints=entry["paints"],
        reference=entry["reference"],
        bounds_from_above=entry["bounds_from_above"],
    )


def _read_catalogue() -> dict[str, Rule]:
    text = resources.files("skydesign.rules").joinpath("rules.toml").read_text(encoding="utf-8")
    return {code: _record(code, entry) for code, entry in tomllib.loads(text).items()}


#: Every rule, by code, in the order the outputs list them (``rules.toml``).
RULES: dict[str, Rule] = _read_catalogue()

#: Title of each rule (reports, SARIF short descriptions).
RULE_TITLES = {code: r.title for code, r in RULES.items()}
#: What each rule requires and how to satisfy it (the help text of SARIF rules).
RULE_DESCRIPTIONS = {code: r.description for code, r in RULES.items()}
#: Rules whose failure is about the node's radius alone (a map paints the node) ...
NODE_RULES = tuple(code for code, r in RULES.items() if r.paints == "node")
#: ... and about the airway's strip alone (a map paints the airway).
AIRWAY_RULES = tuple(code for code, r in RULES.items() if r.paints == "airway")
#: The rules that limit radii and widths from above: C1, C2, C3, P2.
SPACING_RULES = tuple(code for code, r in RULES.items() if r.bounds_from_above)


def check_label(check: Check, i: int, net, volumes=None) -> str:
    """The stable label of instance ``i``: ``P3[hub 16: airways 16-7,16-9]``."""
    return RULES[check.rule].label(check, i, net, volumes)


def check_message(check: Check, i: int, design, volumes=None) -> tuple[str, str]:
    """(what failed, how to fix it) for instance ``i``."""
    return RULES[check.rule].message(check, i, design, volumes)


def painted_elements(violation: Violation) -> tuple[list[int], list[int]]:
    """The node and airway indices a map paints for a violation: `Violation.elements`, without the
    airways of a node rule and the nodes of an airway rule (`Rule.paints`)."""
    nodes, airways = violation.elements()
    paints = RULES[violation.rule].paints
    if paints == "node" and nodes:
        airways = []
    elif paints == "airway" and airways:
        nodes = []
    return nodes, airways
