"""Certification: a verdict on a design, recomputed from its geometry alone, with every violation.

Methods (docs/interface.md):

- ``paper``: Propositions 1–4 and the added conditions C1–C4, T, V (sufficient conditions);
- ``exact``: the exact clearance between the actual volumes (rule X) plus the conditions that are not
  distances between volumes and are exact in themselves: P1 (the strip is the gap between the two
  carriageways), P4 (the chords through a connection), C4, T and V (the cylinder holds the mouths);
- ``both`` (default): the exact method decides; the paper's conditions are reported beside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from skydesign.design import Design
from skydesign.errors import InputError
from skydesign.geometry import clearance_cutoff_m, volumes
from skydesign.rules.added import c1_fit, c2_intersections, c2_pieces, c3_intersection_airway, t_mouth, v_connector, v_stacked
from skydesign.rules.catalogue import check_label, check_message
from skydesign.rules.check import MAX_PER_ELEMENT, Check, Violation, bounded_check, reported, volume_ref
from skydesign.rules.codes import Method, RuleCode, Status
from skydesign.rules.exact import degenerate_fork, t_all_mouths, v_fit, x_check, x_pieces
from skydesign.rules.paper import c4_turning, p1_isolation_strip, p2_airways, p3_intersection, p4_connection

#: The checks of the paper method, in the order they are listed.
PAPER_CHECKS = (
    p1_isolation_strip,
    p2_airways,
    p3_intersection,
    p4_connection,
    c1_fit,
    c2_intersections,
    c3_intersection_airway,
    c4_turning,
    t_mouth,
    v_connector,
    v_stacked,
)


@dataclass(frozen=True, eq=False)
class Certificate:
    """The verdict on a design.

    ``violations`` are the failures of the checks that decide (worst first), at most
    `skydesign.rules.check.MAX_PER_ELEMENT` per element and `skydesign.rules.check.MAX_PER_RULE` per rule; ``violations_total`` counts every
    failed instance (the verdict). With method ``both`` the paper's failures are in
    ``paper_violations`` (``paper_violations_total`` in all) and do not decide. Where a check stopped
    counting (`counted_all` False: `skydesign.rules.check.MAX_FAILED` failures of one rule), the totals
    are lower bounds and ``min_clearance_m`` is the least clearance among the pairs checked.
    """

    design: Design
    method: Method
    checks: tuple
    violations: tuple
    paper_checks: tuple = ()
    paper_violations: tuple = ()
    min_clearance_m: float | None = None
    clearance_cutoff_m: float | None = None
    violations_total: int | None = None
    paper_violations_total: int | None = None

    def __post_init__(self):
        if self.violations_total is None:
            object.__setattr__(self, "violations_total", failed_count(self.checks))
        if self.paper_violations_total is None:
            object.__setattr__(self, "paper_violations_total", failed_count(self.paper_checks))

    @property
    def n_failed(self) -> int:
        """Every failed instance of the checks that decide (``violations_total``)."""
        assert self.violations_total is not None  # __post_init__ counts it when it is not given
        return self.violations_total

    @property
    def paper_n_failed(self) -> int:
        """Every failed instance of the paper's checks (``paper_violations_total``)."""
        assert self.paper_violations_total is not None  # __post_init__ counts it when it is not given
        return self.paper_violations_total

    @property
    def counted_all(self) -> bool:
        """Every instance of the checks that decide was checked: ``violations_total`` is exact (else a
        lower bound)."""
        return all(c.counted_all for c in self.checks)

    @property
    def paper_counted_all(self) -> bool:
        """As `counted_all`, for the paper's checks."""
        return all(c.counted_all for c in self.paper_checks)

    @property
    def certified(self) -> bool:
        return self.n_failed == 0 and not self.violations

    @property
    def violations_truncated(self) -> int:
        """Failed instances not listed in ``violations``."""
        return max(0, self.n_failed - len(self.violations))

    @property
    def status(self) -> Status:
        return Status.CERTIFIED if self.certified else Status.NOT_CERTIFIED

    @property
    def n_checks(self) -> int:
        return sum(len(c) for c in self.checks)

    @property
    def paper_certified(self) -> bool | None:
        if not self.paper_checks:
            return None
        return self.paper_n_failed == 0 and not self.paper_violations


def failed_count(checks) -> int:
    """Failed instances of all the checks."""
    return int(sum(c.n_failed for c in checks))


# --------------------------------------------------------------------------- violations
def _finite(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _per_fork(listed: np.ndarray, check: Check, design: Design, volumes) -> np.ndarray:
    """The listed X failures, at most `skydesign.rules.check.MAX_PER_ELEMENT` of them between
    carriageways of a degenerate pair at one node (`skydesign.rules.exact.degenerate_fork`: one named
    problem, "they overlap", however many airways leave the node together)."""
    seen: dict = {}
    keep = []
    for i in listed:
        fork = degenerate_fork(design, int(volumes.owner_airway[check.node[i]]), int(volumes.owner_airway[check.node2[i]]))
        if fork is not None:
            seen[fork[0]] = seen.get(fork[0], 0) + 1
            if seen[fork[0]] > MAX_PER_ELEMENT:
                continue
        keep.append(i)
    return np.asarray(keep, dtype=np.int64)


def instance_place(check: Check, i: int, volumes=None) -> dict:
    """The `Violation` fields ``nodes``, ``airways`` (the instance's indices that are set) or, for
    rule X, ``volumes``."""
    if check.rule == RuleCode.X:
        return {"volumes": (volume_ref(volumes, int(check.node[i])), volume_ref(volumes, int(check.node2[i])))}
    nodes = tuple(int(x) for x in (check.node[i], check.node2[i]) if x >= 0)
    airways = tuple(int(x) for x in (check.airway[i], check.airway2[i]) if x >= 0)
    return {"nodes": nodes, "airways": airways}


def violations_of(checks, design: Design, volumes=None) -> list[Violation]:
    """The failed instances of the checks to list (`reported`), worst (largest shortfall) first."""
    out = []
    net = design.network
    for check in checks:
        listed = reported(check)
        if check.rule == RuleCode.X:
            listed = _per_fork(listed, check, design, volumes)
        for i in listed:
            what, fix = check_message(check, i, design, volumes)
            out.append(Violation(
                rule=check.rule,
                label=check_label(check, i, net, volumes),
                required=_finite(check.required[i]),
                actual=_finite(check.actual[i]),
                quantity=check.quantity,
                message=what,
                fix=fix,
                **instance_place(check, i, volumes),
            ))
    out.sort(key=lambda v: (-v.shortfall, v.rule, v.label))
    return out


# --------------------------------------------------------------------------- the checks of each method
#: The checks whose instances certify builds in pieces (`skydesign.rules.check.bounded_check`: a
#: crowded place can fail them millions of times).
PIECES = {c2_intersections: c2_pieces}


def paper_checks(design: Design, bounded: bool = False, progress=None) -> tuple:
    """Every paper condition P1–P4 and added condition C1–C4, T, V (``bounded``: those of `PIECES`
    as bounded checks, holding only the failures they can list beside their counts, and telling
    ``progress`` how far they are on long runs)."""
    return tuple(bounded_check(PIECES[f](design), progress=progress) if bounded and f in PIECES else f(design)
                 for f in PAPER_CHECKS)


def exact_checks(design: Design):
    """Rule X plus P1, P4, C4, T (every mouth) and V (connector fits); returns (checks, clearances)."""
    x, cl = x_check(design)
    return _with_x(design, x), cl


def bounded_exact_checks(design: Design, progress=None):
    """`exact_checks` with rule X as a bounded check (`skydesign.rules.check.bounded_check`, telling
    ``progress`` how far it is on long runs); returns (checks, the volumes X's indices name)."""
    vol = volumes(design)
    return _with_x(design, bounded_check(x_pieces(design, vol), progress=progress)), vol


def _with_x(design: Design, x: Check) -> tuple:
    """P1, P4, C4, T (every mouth), V (connector fits) and ``x``."""
    return (p1_isolation_strip(design), p4_connection(design), c4_turning(design), t_all_mouths(design), v_fit(design), x)


def certify(design: Design, method: str = "both", progress=None) -> Certificate:
    """Judge a design (see the module docstring for the methods). ``progress(message)``, when given,
    hears each stage as it starts and, on long runs, the counts of the checks built in pieces."""
    if method not in tuple(Method):
        raise InputError(f"method must be one of {', '.join(Method)}, not {method!r}")
    method = Method(method)
    say = progress or (lambda message: None)
    paper: tuple = ()
    if method in (Method.PAPER, Method.BOTH):
        say("certify: the paper's checks (P1–P4, C1–C4, T, V)")
        paper = paper_checks(design, bounded=True, progress=progress)
    paper_v = tuple(violations_of(paper, design)) if paper else ()
    if method == Method.PAPER:
        return Certificate(design, method, paper, paper_v)
    say("certify: the exact clearance between the volumes (X)")
    exact, vol = bounded_exact_checks(design, progress)
    exact_v = tuple(violations_of(exact, design, vol))
    return Certificate(
        design, method, exact, exact_v,
        paper_checks=paper if method == Method.BOTH else (),
        paper_violations=paper_v if method == Method.BOTH else (),
        min_clearance_m=exact[-1].least_actual,
        clearance_cutoff_m=clearance_cutoff_m(design.params),
    )


# --------------------------------------------------------------------------- per-element tables
def node_requirements(checks, n: int):
    """Per node: the largest r_IT any check requires, and the rule that requires it."""
    return _largest_requirements(checks, n, "r_IT", "node")


def airway_requirements(checks, m: int):
    """Per airway: the largest r_IS any check requires, and the rule that requires it."""
    return _largest_requirements(checks, m, "r_IS", "airway")


def _largest_requirements(checks, size: int, quantity: str, column: str):
    """(largest ``required`` per element of ``column`` over the checks of ``quantity``, the rule of it;
    the first check wins a tie)."""
    required = np.zeros(size)
    binding = np.full(size, "", dtype=object)
    for check in checks:
        if check.quantity != quantity or not len(check):
            continue
        top = np.full(size, -np.inf)
        np.maximum.at(top, getattr(check, column), check.required)
        better = top > required
        required = np.where(better, top, required)
        binding[better] = check.rule
    return required, binding
