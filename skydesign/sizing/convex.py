"""The sizing problem as a convex program (cvxpy + Clarabel), docs/model.md §4.

Variables ``r_IS_e``, ``r_IT_v``, ``t_e ≥ D_e`` and, in capacity mode, ``r_AW`` (uniform or per
airway). Proposition 3 is a pair of second-order cones per pair of airways at a node,

    r_IT_v - margin ≥ ‖(w_j, (r_a + (t_j + t_k)/2) / (2 sin(θ_jk/2)))‖   (and the same with w_k),

P1, P4, C1, C4, T linear, P2/C2/C3 linear in the variables for the candidate pairs of a spatial index.
Every constraint is built over arrays (one cvxpy constraint per rule, not per pair), and labelled by
rule so that a status or a dual maps back to the rule. Strict inequalities get ``+ margin``.

The least design is the optimum of any strictly increasing objective; we minimise
``Σ r_IT + Σ r_IS``. In capacity mode we maximise the width (with a tiny pull on the radii to make
the optimum unique).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from skydesign import propositions as P
from skydesign.design import Design
from skydesign.errors import SolverFailure
from skydesign.network import TERMINATION, Network
from skydesign.params import Params

#: Capacity mode: weight of the pull on the mean radius that makes the widest design unique.
WIDTH_OBJECTIVE_PULL = 1e-7
#: A rule binds a node when its requirement exceeds the others' by more than this, relatively.
BINDING_RTOL = 1e-7
#: What each cvxpy status other than optimal and infeasible means for the sizing program.
STATUS_MEANING = {
    cp.OPTIMAL_INACCURATE: "Clarabel stopped near an optimum without reaching its accuracy",
    cp.INFEASIBLE_INACCURATE: "Clarabel found the program nearly infeasible without reaching its accuracy",
    cp.UNBOUNDED: "the program is unbounded, which a sizing program never is",
    cp.UNBOUNDED_INACCURATE: "the program looks unbounded, which a sizing program never is",
    "infeasible_or_unbounded": "Clarabel could not tell infeasible from unbounded",
    cp.USER_LIMIT: "Clarabel stopped at its iteration or time limit",
    cp.SOLVER_ERROR: "Clarabel reported an error",
    None: "Clarabel returned no status",
}
#: What a user can do instead when the solver fails (the closed form is the same least design).
TRY_INSTEAD = ("try --engine closed (the closed form computes the same least design without a solver), "
               "--engine auto (the convex program, falling back to the closed form), or a larger --margin")
#: A solution whose constraints are violated by more than this (metres, times max(1, the network's
#: extent / 1 km)) is not trusted even when the status is optimal. Clarabel's own tolerances are ~1e-8.
RESIDUAL_TOL_M = 1e-5


def _check_solution(constraints, variables, network: Network) -> None:
    """Refuse an "optimal" answer with missing or non-finite values or violated constraints."""
    for var in variables:
        if var.value is None or not np.all(np.isfinite(var.value)):
            raise SolverFailure(f"Clarabel returned status 'optimal' without finite values of {var.name()}; {TRY_INSTEAD}",
                                status="no_solution")
    extent = float(np.ptp(network.xyz, axis=0).max()) if network.n_nodes else 0.0
    tol = RESIDUAL_TOL_M * max(1.0, extent / 1000.0)
    worst = max((float(np.max(c.violation(), initial=0.0)) for c in constraints), default=0.0)
    if not worst <= tol:
        raise SolverFailure(f"Clarabel returned status 'optimal' but its answer violates a constraint by {worst:.3g} m "
                            f"(tolerance {tol:.3g} m); {TRY_INSTEAD}", status="inaccurate_solution")


@dataclass(frozen=True, eq=False)
class ConvexResult:
    """Outcome of the convex program.

    ``status`` is ``"feasible"`` or ``"infeasible"`` (anything else raises `SolverFailure`).
    ``binding_r_IT`` per node: the rule whose constraint sets ``r_IT`` at the optimum.
    """

    status: str
    design: Design | None
    binding_r_IT: np.ndarray | None
    max_r_AW: float | None
    compile_s: float
    solve_s: float
    n_constraints: int


def _candidate_pairs(design: Design):
    """P2, C2, C3 candidates at a trial design (pairs that cannot fail there are left out)."""
    return P.p2_pairs(design), P.c2_candidates(design), P.c3_candidates(design)


def solve(
    network: Network,
    params: Params,
    trial: Design,
    maximize_width: bool = False,
    per_airway: bool = False,
    solver_options: dict | None = None,
    time_limit_s: float | None = None,
) -> ConvexResult:
    """Solve the sizing program; ``trial`` is a design whose neighbourhoods give the candidate pairs.

    Raises `SolverFailure` (with the cvxpy status in ``.status``) for a solver error and for any
    status other than optimal or infeasible: an inaccurate status, an iteration or time limit
    (``time_limit_s``, Clarabel's ``time_limit``) is never taken as an answer; nor is an "optimal"
    answer with missing or non-finite values or with constraints violated by more than
    `RESIDUAL_TOL_M` (times the network's scale).
    """
    t0 = time.perf_counter()
    m, n = network.n_airways, network.n_nodes
    r_a, h, margin = params.r_a, params.h_AW, params.margin
    r_IS = cp.Variable(m, name="r_IS")
    r_IT = cp.Variable(n, name="r_IT")
    t = cp.Variable(m, name="t")  # t_e >= D_e
    if maximize_width:
        r_AW = cp.Variable(m if per_airway else 1, name="r_AW", nonneg=True)
        r_AW_e = r_AW if per_airway else r_AW[np.zeros(m, dtype=int)]
    else:
        r_AW = None
        r_AW_e = np.full(m, params.r_AW)
    w = r_AW_e + r_IS / 2
    cons: dict[str, list] = {}
    node_req: list[tuple[str, np.ndarray, object]] = []  # (rule, node index, requirement expression)

    def add(rule, c):
        cons.setdefault(rule, []).append(c)

    add("P1", r_IS >= r_a + margin)
    cnode, cj, ck, csin = P.connection_pairs(network)
    if len(cnode):
        req = P.p4_required(r_a, csin) + margin
        add("P4", r_IS[cj] >= req)
        add("P4", r_IS[ck] >= req)
    add("D", cp.SOC(t, cp.vstack([np.full(m, h), 2 * r_AW_e + r_IS]), axis=0))
    pnode, pj, pk, psin = P.level_pairs(network)
    if len(pnode):
        along = (r_a + (t[pj] + t[pk]) / 2) / (2 * np.maximum(psin, P.MIN_SIN_HALF))
        for wide in (w[pj], w[pk]):
            add("P3", cp.SOC(r_IT[pnode] - margin, cp.vstack([wide, along]), axis=0))
        node_req.append(("P3", pnode, None))
    turning = np.flatnonzero(network.kind != TERMINATION)
    if len(turning) and params.r_t > 0:
        add("C4", r_IT[turning] >= params.r_t + margin)
        node_req.append(("C4", turning, np.full(len(turning), params.r_t + margin)))
    tnode, tair = P.level_ends(network)
    sel = P.t_required_nodes(network)
    tnode, tair = tnode[sel], tair[sel]
    if len(tnode):
        add("T", r_IT[tnode] >= w[tair])
        node_req.append(("T", tnode, w[tair]))
    vnode, vair, vlevel = P.vertical_ends(network)
    if len(vnode):
        vreq = t[vair] / 2 + np.where(vlevel, r_a + margin, 0.0)
        add("V", r_IT[vnode] >= vreq)
        node_req.append(("V", vnode, vreq))
    level = np.flatnonzero(~network.vertical)
    if len(level):
        u, v = network.edges[level, 0], network.edges[level, 1]
        add("C1", r_IT[u] + r_IT[v] <= network.length_m[level] - r_a - margin)
    (i, j, d), (a, b, d_ab, gap2), (cv, ce, d_ve, gap3) = _candidate_pairs(trial)
    if len(i):
        add("P2", (t[i] + t[j]) / 2 <= d - r_a - margin)
    near = gap2 < r_a
    if near.any():
        add("C2", r_IT[a[near]] + r_IT[b[near]] <= d_ab[near] - np.sqrt(r_a**2 - gap2[near] ** 2) - margin)
    near = gap3 < r_a
    if near.any():
        e = ce[near]
        reach = cp.hstack([w[k] if not network.vertical[k] else t[k] / 2 for k in e]) if network.vertical[e].any() else w[e]
        add("C3", r_IT[cv[near]] + reach <= d_ve[near] - np.sqrt(r_a**2 - gap3[near] ** 2) - margin)
    constraints = [c for group in cons.values() for c in group]
    size_terms = cp.sum(r_IT) + cp.sum(r_IS)
    if maximize_width:
        objective = cp.Maximize(cp.sum(r_AW) - WIDTH_OBJECTIVE_PULL * size_terms / max(m + n, 1))
    else:
        objective = cp.Minimize(size_terms)
    problem = cp.Problem(objective, constraints)
    options = dict(solver_options or {})
    if time_limit_s is not None:
        options["time_limit"] = float(time_limit_s)
    try:
        data = problem.get_problem_data(cp.CLARABEL)
        compile_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        with warnings.catch_warnings():  # cvxpy warns of inaccurate solutions; the status says it
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.CLARABEL, **options)
        solve_s = time.perf_counter() - t1
    except (cp.error.SolverError, ArithmeticError, ValueError) as exc:
        raise SolverFailure(f"Clarabel failed ({type(exc).__name__}: {exc}); {TRY_INSTEAD}", status=cp.SOLVER_ERROR) from None
    del data
    status = problem.status
    if status == cp.INFEASIBLE:
        return ConvexResult("infeasible", None, None, None, compile_s, solve_s, len(constraints))
    if status != cp.OPTIMAL:
        meaning = STATUS_MEANING.get(status, "an unknown status")
        raise SolverFailure(f"Clarabel returned status {status!r} ({meaning}), which is not a certificate; {TRY_INSTEAD}", status=status)
    _check_solution(constraints, (r_IS, r_IT, t) + ((r_AW,) if maximize_width else ()), network)
    r_AW_val = np.broadcast_to(np.asarray(r_AW_e.value if maximize_width else r_AW_e, dtype=float), (m,)).copy()
    design = Design(network, params if not maximize_width or per_airway else params.with_(r_AW=float(r_AW_val[0])),
                    np.asarray(r_IS.value, dtype=float), np.asarray(r_IT.value, dtype=float),
                    P.least_h_IT(network, params), r_AW_val)
    binding = _binding(network, node_req, design, pnode, pj, pk, psin, r_a, margin)
    max_r = float(r_AW_val.min()) if maximize_width else None
    return ConvexResult("feasible", design, binding, max_r, compile_s, solve_s, len(constraints))


def _binding(network, node_req, design, pnode, pj, pk, psin, r_a, margin):
    """Per node, the rule whose requirement expression is largest at the optimum."""
    n = network.n_nodes
    best = np.full(n, -np.inf)
    rule = np.full(n, "", dtype=object)
    t = design.D
    for name, nodes, expr in node_req:
        if name == "P3":
            req = P.p3_required(r_a, design.w[pj], design.w[pk], t[pj], t[pk], psin) + margin
        else:
            req = np.asarray(expr.value if hasattr(expr, "value") else expr, dtype=float)
        top = np.full(n, -np.inf)
        np.maximum.at(top, nodes, req)
        with np.errstate(invalid="ignore"):
            better = np.isfinite(top) & (top > best + BINDING_RTOL * np.maximum(1.0, np.abs(np.where(np.isfinite(top), top, 0.0))))
        best = np.where(better, top, best)
        rule[better] = name
    return rule
