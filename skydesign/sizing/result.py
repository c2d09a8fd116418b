"""`size`: the least design by one method, its certificate, and for an infeasible network the
diagnosis (capacity and what the city allows)."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from skydesign.certify import Certificate, certify
from skydesign.design import Design
from skydesign.errors import InputError, SolverFailure
from skydesign.network import Network
from skydesign.params import Params
from skydesign.rules.catalogue import SPACING_RULES
from skydesign.rules.codes import Method, Status
from skydesign.sizing.closed_form import least_design
from skydesign.sizing.diagnosis import CityAllows, city_allows
from skydesign.sizing.widest import Capacity, capacity

log = logging.getLogger("skydesign")


SIZING_METHODS = (Method.PAPER, Method.EXACT)
#: How the paper method's least design is computed: closed form, convex program, convex with fallback.
SIZING_ENGINES = ("closed", "convex", "auto")


@dataclass(frozen=True, eq=False)
class SizingResult:
    """The outcome of `size`.

    Attributes
    ----------
    design : the least design (at ``max_r_AW`` in capacity mode).
    method : ``paper`` or ``exact``.
    certificate : the certification of ``design`` with the same method (``paper`` or ``exact``).
    binding_r_IS, binding_r_IT : per airway / node, the rule that sets the value.
    paper_r_IT : the paper method's radii (equal to ``design.r_IT`` for ``method="paper"``).
    max_r_AW : capacity mode: the widest uniform carriageway the geometry hosts (None otherwise).
    max_r_AW_local : capacity mode: per airway, the widest carriageway its own conditions allow.
    capacity : the `Capacity` computed along the way (capacity mode, or the diagnosis of an
        infeasible design); None when none was needed. ``allows`` holds its widths.
    """

    design: Design
    method: str
    certificate: Certificate
    binding_r_IS: np.ndarray
    binding_r_IT: np.ndarray
    paper_r_IT: np.ndarray
    max_r_AW: float | None = None
    max_r_AW_local: np.ndarray | None = None
    notes: tuple = field(default=())
    capacity: "Capacity | None" = None

    @cached_property
    def allows(self) -> CityAllows:
        """What the city allows (`skydesign.sizing.diagnosis`): the violations by cause and, when a
        capacity was computed, the widths the network hosts. Derived from the result, once, when an
        output (text, JSON, GeoJSON, HTML) first asks."""
        return city_allows(self)

    @property
    def feasible(self) -> bool:
        return self.certificate.certified

    @property
    def status(self) -> str:
        return Status.FEASIBLE if self.feasible else Status.INFEASIBLE

    @property
    def violations(self) -> tuple:
        return self.certificate.violations


# --------------------------------------------------------------------------- diagnosis
def _diagnose(network: Network, params: Params, cert: Certificate) -> tuple[Certificate, str, "Capacity"]:
    """Add to each violation of an infeasible least design the widest r_AW that would pass there."""
    from dataclasses import replace

    cap = capacity(network, params)
    out = []
    for v in cert.violations:
        limits = [cap.per_airway[e] for e in v.airways] + [cap.per_node[x] for x in v.nodes]
        if limits and v.rule in SPACING_RULES:
            widest = min(limits)
            hint = (f"; the widest carriageway that passes here is r_AW = {widest:.3g} m" if widest > 0
                    else "; no carriageway width passes here")
            v = replace(v, fix=v.fix + hint)
        out.append(v)
    if cap.max_r_AW > 0:
        note = (f"no design exists with r_AW = {params.r_AW:g} m; the widest uniform carriageway this network "
                f"hosts is r_AW = {cap.max_r_AW:.4g} m (skydesign size --maximize-width)")
    else:
        note = "no design exists at any carriageway width: the violations name the airways and nodes to change"
    return replace(cert, violations=tuple(out)), note, cap


# --------------------------------------------------------------------------- size
def size(
    network: Network,
    params: Params,
    method: str = "paper",
    maximize_width: bool = False,
    engine: str = "closed",
    progress=None,
) -> SizingResult:
    """Size a network: the least design by ``method`` (``paper`` or ``exact``), certified.

    With ``maximize_width`` the carriageway width ``r_AW`` is the largest the geometry hosts
    (``params.r_AW`` is then ignored) and the design is the least one at that width.
    ``engine="convex"`` solves the paper method's program with cvxpy/Clarabel instead of the closed
    form (the same answer to solver tolerance; for cross-checking); a solver failure raises
    `SolverFailure`. ``engine="auto"`` does the same but falls back to the closed form (and says so
    in ``notes``) when the solver fails.
    """
    if method not in SIZING_METHODS:
        raise InputError(f"method must be one of {', '.join(SIZING_METHODS)}, not {method!r}")
    if engine not in SIZING_ENGINES:
        raise InputError(f"engine must be one of {', '.join(SIZING_ENGINES)}, not {engine!r}")
    notes: list[str] = []
    max_r = local = cap = None
    if maximize_width:
        params, cap, max_r = _widest(network, params, progress, notes)
        local = cap.per_airway
    design, bind_is, bind_it = least_design(network, params)
    if engine in ("convex", "auto"):
        design, bind_it = _convex(network, params, design, bind_it, engine, progress, notes)
    paper_r_IT = design.r_IT.copy()
    if method == Method.EXACT:
        design, bind_it = _exact(design, bind_it, progress)
    cert = certify(design, Method.PAPER if method == Method.PAPER else Method.EXACT, progress)
    if not cert.certified and not maximize_width:
        cert, note, cap = _diagnose(network, params, cert)
        notes.append(note)
    return SizingResult(
        design=design,
        method=method,
        certificate=cert,
        binding_r_IS=bind_is,
        binding_r_IT=bind_it,
        paper_r_IT=paper_r_IT,
        max_r_AW=max_r,
        max_r_AW_local=local,
        notes=tuple(notes),
        capacity=cap,
    )


def _widest(network: Network, params: Params, progress, notes: list) -> tuple:
    """(params at the widest width the network hosts, its `Capacity`, that width), for ``maximize_width``."""
    if progress:
        progress("capacity: bisection over r_AW")
    cap = capacity(network, params, progress)
    max_r = max(0.0, cap.max_r_AW - params.margin) if cap.max_r_AW < cap.cap else cap.max_r_AW
    if max_r <= 0.0:
        notes.append("no carriageway width makes this network feasible: see the violations at r_AW = the given value")
        return params, cap, max_r
    return params.with_(r_AW=max_r), cap, max_r


def _convex(network: Network, params: Params, design: Design, bind_it, engine: str, progress, notes: list) -> tuple:
    """(design, binding r_IT rules) from the convex program; the closed form's when it is infeasible, or
    with engine ``auto`` when the solver fails (said in ``notes``)."""
    from skydesign.sizing.convex import solve

    if progress:
        progress("convex program (cvxpy + Clarabel)")
    try:
        solved = solve(network, params, design)
    except SolverFailure as exc:
        if engine == "convex":
            raise
        # sound: at a fixed carriageway width the program and the closed form are one least design
        notes.append(f"the convex solver failed (status {exc.status}); engine auto used the closed-form least design "
                     "instead, which is the same least design computed without a solver")
        return design, bind_it
    if solved.design is not None and solved.binding_r_IT is not None:  # feasible
        return solved.design, solved.binding_r_IT
    notes.append("the convex program is infeasible: the violations below are those of the closed-form least design")
    return design, bind_it


def _exact(design: Design, bind_it, progress) -> tuple:
    """(design, binding r_IT rules) with the tightest radii by exact clearance."""
    from skydesign.sizing.exact import exact_radii

    if progress:
        progress("exact: tightest radii by exact clearance")
    r_IT_exact, bind_exact = exact_radii(design, bind_it)
    return Design(design.network, design.params, design.r_IS, r_IT_exact, design.h_IT, design.r_AW), bind_exact
