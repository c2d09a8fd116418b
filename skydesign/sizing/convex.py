"""The sizing problem as a convex program (cvxpy + Clarabel), docs/model.md §4.

Variables ``r_IS_e``, ``r_IT_v``, ``t_e ≥ D_e`` and, in capacity mode, ``r_AW`` (uniform or per
airway). Proposition 3 is a pair of second-order cones per pair of airways at a node,

    r_IT_v - margin ≥ ‖(w_j, (r_a + (t_j + t_k)/2) / (2 sin(θ_jk/2)))‖   (and the same with w_k),

P1, P4, C1, C4, T linear, P2/C2/C3 linear in the variables for the candidate pairs of a spatial index.
Every constraint is built over arrays (one cvxpy constraint per rule, not per pair), and labelled by
rule so that a status or a dual maps back to the rule: the rule that sets a node's radius is the
one whose constraints at the node carry the largest dual (`binding_rules`, as PyPSA's
``assign_duals`` maps duals back by constraint name). Strict inequalities get ``+ margin``.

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

from skydesign.design import Design
from skydesign.errors import SolverFailure
from skydesign.network import TERMINATION, Network
from skydesign.params import Params
from skydesign.rules.added import c2_candidates, c3_candidates, least_h_IT, level_ends, t_required_nodes, vertical_ends
from skydesign.rules.codes import RuleCode, Status
from skydesign.rules.paper import MIN_SIN_HALF, connection_pairs, level_pairs, p2_pairs, p4_required

#: Capacity mode: weight of the pull on the mean radius that makes the widest design unique.
WIDTH_OBJECTIVE_PULL = 1e-7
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
    return p2_pairs(design), c2_candidates(design), c3_candidates(design)


@dataclass(frozen=True, eq=False)
class _Variables:
    """The program's variables and the expressions of the widths built from them."""

    r_IS: cp.Variable
    r_IT: cp.Variable
    t: cp.Variable  # t_e >= D_e
    r_AW: cp.Variable | None  # capacity mode only
    r_AW_e: cp.Expression | np.ndarray  # per airway: an expression in capacity mode, else the given width
    w: cp.Expression  # r_AW_e + r_IS / 2


@dataclass(frozen=True, eq=False)
class Constraints:
    """The program's constraints by rule label, and those that bound ``r_IT`` from below:
    (rule, node index per row, constraint), whose duals say which rule sets each radius."""

    by_rule: dict
    node_rows: list

    @property
    def all(self) -> list:
        return [c for group in self.by_rule.values() for c in group]


def _variables(network: Network, params: Params, maximize_width: bool, per_airway: bool) -> _Variables:
    m = network.n_airways
    r_IS = cp.Variable(m, name="r_IS")
    r_AW: cp.Variable | None = None
    r_AW_e: cp.Expression | np.ndarray = np.full(m, params.r_AW)
    if maximize_width:
        r_AW = cp.Variable(m if per_airway else 1, name="r_AW", nonneg=True)
        r_AW_e = r_AW if per_airway else r_AW[np.zeros(m, dtype=int)]
    return _Variables(r_IS, cp.Variable(network.n_nodes, name="r_IT"), cp.Variable(m, name="t"), r_AW, r_AW_e, r_AW_e + r_IS / 2)


def constraints(network: Network, params: Params, trial: Design, x: _Variables) -> Constraints:
    """Every constraint of the program, labelled by rule (``D`` for the diagonals ``t_e >= D_e``)."""
    out = Constraints({}, [])
    _strip_constraints(network, params, x, out)
    _node_constraints(network, params, x, out)
    _spacing_constraints(network, params, trial, x, out)
    return out


def _add(out: Constraints, rule: str, c, nodes=None) -> None:
    out.by_rule.setdefault(rule, []).append(c)
    if nodes is not None:
        out.node_rows.append((rule, nodes, c))


def _strip_constraints(network: Network, params: Params, x: _Variables, out: Constraints) -> None:
    """P1, P4 and the diagonals."""
    r_a, margin = params.r_a, params.margin
    _add(out, RuleCode.P1, x.r_IS >= r_a + margin)
    cnode, cj, ck, csin = connection_pairs(network)
    if len(cnode):
        req = p4_required(r_a, csin) + margin
        _add(out, RuleCode.P4, x.r_IS[cj] >= req)
        _add(out, RuleCode.P4, x.r_IS[ck] >= req)
    _add(out, "D", cp.SOC(x.t, cp.vstack([np.full(network.n_airways, params.h_AW), 2 * x.r_AW_e + x.r_IS]), axis=0))


def _node_constraints(network: Network, params: Params, x: _Variables, out: Constraints) -> None:
    """P3 (two cones per pair), C4, T and V: the lower bounds of ``r_IT``."""
    r_a, margin, r_IT, t, w = params.r_a, params.margin, x.r_IT, x.t, x.w
    pnode, pj, pk, psin = level_pairs(network)
    if len(pnode):
        along = (r_a + (t[pj] + t[pk]) / 2) / (2 * np.maximum(psin, MIN_SIN_HALF))
        for wide in (w[pj], w[pk]):
            _add(out, RuleCode.P3, cp.SOC(r_IT[pnode] - margin, cp.vstack([wide, along]), axis=0), pnode)
    turning = np.flatnonzero(network.kind != TERMINATION)
    if len(turning) and params.r_t > 0:
        _add(out, RuleCode.C4, r_IT[turning] >= params.r_t + margin, turning)
    tnode, tair = level_ends(network)
    sel = t_required_nodes(network)
    tnode, tair = tnode[sel], tair[sel]
    if len(tnode):
        _add(out, RuleCode.T, r_IT[tnode] >= w[tair], tnode)
    vnode, vair, vlevel = vertical_ends(network)
    if len(vnode):
        _add(out, RuleCode.V, r_IT[vnode] >= t[vair] / 2 + np.where(vlevel, r_a + margin, 0.0), vnode)


def _spacing_constraints(network: Network, params: Params, trial: Design, x: _Variables, out: Constraints) -> None:
    """C1, and P2, C2, C3 on the candidate pairs of the trial design."""
    r_a, margin, r_IT, t, w = params.r_a, params.margin, x.r_IT, x.t, x.w
    level = np.flatnonzero(~network.vertical)
    if len(level):
        u, v = network.edges[level, 0], network.edges[level, 1]
        _add(out, RuleCode.C1, r_IT[u] + r_IT[v] <= network.length_m[level] - r_a - margin)
    (i, j, d), (a, b, d_ab, gap2), (cv, ce, d_ve, gap3) = _candidate_pairs(trial)
    if len(i):
        _add(out, RuleCode.P2, (t[i] + t[j]) / 2 <= d - r_a - margin)
    near = gap2 < r_a
    if near.any():
        _add(out, RuleCode.C2, r_IT[a[near]] + r_IT[b[near]] <= d_ab[near] - np.sqrt(r_a**2 - gap2[near] ** 2) - margin)
    near = gap3 < r_a
    if near.any():
        e = ce[near]
        reach = cp.hstack([w[k] if not network.vertical[k] else t[k] / 2 for k in e]) if network.vertical[e].any() else w[e]
        _add(out, RuleCode.C3, r_IT[cv[near]] + reach <= d_ve[near] - np.sqrt(r_a**2 - gap3[near] ** 2) - margin)


def binding_rules(node_rows: list, n: int) -> np.ndarray:
    """Per node, the rule whose constraints at the node carry the largest dual at the optimum
    ('' where none has a positive dual). A cone's dual is that of its scalar part."""
    duals: dict = {}
    for rule, nodes, c in node_rows:
        value = c.dual_value[0] if isinstance(c, cp.SOC) else c.dual_value
        per_node = duals.setdefault(rule, np.zeros(n))
        np.add.at(per_node, nodes, np.asarray(value, dtype=float).reshape(-1))
    out = np.full(n, "", dtype=object)
    best = np.zeros(n)
    for rule, per_node in duals.items():  # in the order the rules were built: P3, C4, T, V
        better = per_node > best
        best = np.where(better, per_node, best)
        out[better] = rule
    return out


def _solve(problem: cp.Problem, options: dict, t0: float) -> tuple[float, float]:
    """Compile and solve with Clarabel: (compile_s, solve_s); a solver error is `SolverFailure`."""
    try:
        problem.get_problem_data(cp.CLARABEL)
        compile_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        with warnings.catch_warnings():  # cvxpy warns of inaccurate solutions; the status says it
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.CLARABEL, **options)
        return compile_s, time.perf_counter() - t1
    except (cp.error.SolverError, ArithmeticError, ValueError) as exc:
        raise SolverFailure(f"Clarabel failed ({type(exc).__name__}: {exc}); {TRY_INSTEAD}", status=cp.SOLVER_ERROR) from None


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
    x = _variables(network, params, maximize_width, per_airway)
    cons = constraints(network, params, trial, x)
    size_terms = cp.sum(x.r_IT) + cp.sum(x.r_IS)
    objective: cp.Minimize | cp.Maximize
    if x.r_AW is not None:
        objective = cp.Maximize(cp.sum(x.r_AW) - WIDTH_OBJECTIVE_PULL * size_terms / max(m + n, 1))
    else:
        objective = cp.Minimize(size_terms)
    problem = cp.Problem(objective, cons.all)
    options = dict(solver_options or {})
    if time_limit_s is not None:
        options["time_limit"] = float(time_limit_s)
    compile_s, solve_s = _solve(problem, options, t0)
    status = problem.status
    if status == cp.INFEASIBLE:
        return ConvexResult(Status.INFEASIBLE, None, None, None, compile_s, solve_s, len(cons.all))
    if status != cp.OPTIMAL:
        meaning = STATUS_MEANING.get(status, "an unknown status")
        raise SolverFailure(f"Clarabel returned status {status!r} ({meaning}), which is not a certificate; {TRY_INSTEAD}", status=status)
    _check_solution(cons.all, (x.r_IS, x.r_IT, x.t) + ((x.r_AW,) if x.r_AW is not None else ()), network)
    r_AW_val = np.broadcast_to(np.asarray(x.r_AW.value if x.r_AW is not None else x.r_AW_e, dtype=float), (m,)).copy()
    design = Design(network, params if not maximize_width or per_airway else params.with_(r_AW=float(r_AW_val[0])),
                    np.asarray(x.r_IS.value, dtype=float), np.asarray(x.r_IT.value, dtype=float),
                    least_h_IT(network, params), r_AW_val)
    max_r = float(r_AW_val.min()) if maximize_width else None
    return ConvexResult(Status.FEASIBLE, design, binding_rules(cons.node_rows, n), max_r, compile_s, solve_s, len(cons.all))
