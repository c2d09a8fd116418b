"""Reliability: sound verdicts on adversarial random networks, numerical robustness, solver failures.

The soundness oracle lives in ``tests/oracle.py`` (``benchmarks/soundness.py`` runs it on thousands of cases);
it shares no code with ``skydesign.geometry``: footprints are exact regions bounded by segments and
circular arcs, distances are closed-form. Here hypothesis draws the networks (hubs of 3-8 airways at
random angles, chains, grids, two levels joined by vertical connectors) and a seed for the radii near
their bounds, and checks: certified (paper, exact or both) => every two volumes of different
carriageways, and every foreign intersection, more than r_a apart.
"""

from __future__ import annotations

import json
import logging
import math

import numpy as np
import pytest
import oracle
from conftest import star
from hypothesis import HealthCheck, event, given, settings, target
from hypothesis import strategies as st

from skydesign.certify import certify
from skydesign.design import Design, design_from_network
from skydesign.geometry import CIRCLE_VERTICES, exact_clearances
from skydesign.network import from_arrays
from skydesign.params import Params
from skydesign.sizing import least_design, size

logging.getLogger("skydesign").setLevel(logging.ERROR)  # unit-scale networks look like lon/lat

FAST = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


# =========================================================================== strategies
def _min_gap_deg(angles):
    a = sorted(x % 360 for x in angles)
    return min((b - a_) for a_, b in zip(a, a[1:] + [a[0] + 360]))


hub_cases = st.builds(
    lambda angles, lengths: oracle.Case(
        "hub",
        np.column_stack([np.vstack([[0, 0], oracle.polar(np.radians(angles)) * np.asarray(lengths[: len(angles)])[:, None]]),
                         np.zeros(len(angles) + 1)]),
        np.array([(0, i + 1) for i in range(len(angles))]),
        {},
    ),
    st.lists(st.floats(0, 360), min_size=3, max_size=8).filter(lambda a: _min_gap_deg(a) > 3),
    st.lists(st.floats(1.0, 2.0), min_size=8, max_size=8),
)


@st.composite
def chain_cases(draw):
    k = draw(st.integers(3, 7))
    heading = draw(st.floats(0, 2 * math.pi))
    xy = [np.zeros(2)]
    for _ in range(k - 1):
        xy.append(xy[-1] + oracle.polar(heading) * draw(st.floats(1.0, 2.0)))
        heading += draw(st.floats(-math.radians(150), math.radians(150)))
    xyz = np.column_stack([np.array(xy), np.zeros(k)])
    return oracle.Case("chain", xyz, np.array([(i, i + 1) for i in range(k - 1)]), {})


@st.composite
def grid_cases(draw):
    nx_, ny = draw(st.integers(2, 4)), draw(st.integers(2, 3))
    jitter = np.array(draw(st.lists(st.floats(-0.15, 0.15), min_size=2 * nx_ * ny, max_size=2 * nx_ * ny))).reshape(-1, 2)
    xy = np.array([(i, j) for i in range(nx_) for j in range(ny)], float) + jitter
    edges = [(i * ny + j, (i + 1) * ny + j) for i in range(nx_ - 1) for j in range(ny)]
    edges += [(i * ny + j, i * ny + j + 1) for i in range(nx_) for j in range(ny - 1)]
    drop = draw(st.sets(st.integers(0, len(edges) - 1), max_size=max(0, len(edges) - 3)))
    edges = [e for k, e in enumerate(edges) if k not in drop]
    used = sorted({v for e in edges for v in e})
    remap = {v: k for k, v in enumerate(used)}
    return oracle.Case("grid", np.column_stack([xy[used], np.zeros(len(used))]), np.array([(remap[a], remap[b]) for a, b in edges]), {})


multilevel_cases = st.one_of(hub_cases, chain_cases(), grid_cases()).map(lambda c: oracle.Case("multilevel", c.xyz, c.edges, {}))

params_strategy = st.builds(
    lambda r_a, aw, h, t, turn: {"r_a": r_a, "r_AW": r_a * aw, "h_AW": r_a * h, "r_t": r_a * t if turn else 0.0, "margin": r_a * 1e-4},
    st.floats(0.3, 5.0), st.floats(0.3, 3.0), st.floats(0.4, 3.0), st.floats(0.5, 8.0), st.booleans(),
)


def _judge_case(case, params, seed):
    """Size near the bounds, certify by every method, and check the oracle where one passes."""
    rng = np.random.default_rng(seed)
    design, case = oracle.random_design(rng, oracle.Case(case.family, case.xyz, case.edges, params))
    r_a = design.params.r_a
    paper = certify(design, "paper")
    exact = certify(design, "exact")
    both = certify(design, "both")
    assert both.certified == exact.certified  # method both: the exact check decides
    cl = oracle.oracle_for_design(design)
    truth = cl.minimum()
    event(f"certified: paper={paper.certified}, exact={exact.certified}")
    if paper.certified or exact.certified:
        target(-(truth - r_a) / r_a, label="least relative margin of a certified design")  # seek the tightest
        k = int(np.argmin(cl.clearance))
        assert truth > r_a, (
            f"{case.family}: certified (paper={paper.certified}, exact={exact.certified}) but "
            f"{cl.describe(k, design.network.node_ids)} <= r_a = {r_a}"
        )
    return design, cl


@settings(FAST, max_examples=80)
@given(case=hub_cases, params=params_strategy, seed=st.integers(0, 2**32 - 1))
def test_soundness_random_hubs_3_to_8(case, params, seed):
    _judge_case(case, params, seed)


@settings(FAST, max_examples=40)
@given(case=chain_cases(), params=params_strategy, seed=st.integers(0, 2**32 - 1))
def test_soundness_random_chains(case, params, seed):
    _judge_case(case, params, seed)


@settings(FAST, max_examples=40)
@given(case=grid_cases(), params=params_strategy, seed=st.integers(0, 2**32 - 1))
def test_soundness_random_grids(case, params, seed):
    _judge_case(case, params, seed)


@settings(FAST, max_examples=100)
@given(case=multilevel_cases, params=params_strategy, seed=st.integers(0, 2**32 - 1))
def test_soundness_random_two_levels_with_connectors(case, params, seed):
    _judge_case(case, params, seed)


@settings(FAST, max_examples=25)
@given(case=st.one_of(hub_cases, grid_cases(), multilevel_cases), params=params_strategy, seed=st.integers(0, 2**32 - 1))
def test_oracle_agrees_with_the_exact_clearance(case, params, seed):
    """The oracle and skydesign.geometry compute one distance two ways: geometry's conservative
    polygons may fall short of the oracle's exact value by the polygons' radius error only."""
    rng = np.random.default_rng(seed)
    design, _ = oracle.random_design(rng, oracle.Case(case.family, case.xyz, case.edges, params))
    within = 4.0 * design.params.r_a
    cl = oracle.oracle_for_design(design, within=within)
    exact_m = min(cl.minimum(skip_same_airway=True), within)
    g = exact_clearances(design, within=within)
    found = min(float(g.clearance.min()) if len(g.clearance) else math.inf, within)
    tol = 2 * float(design.r_IT.max()) * (1 / math.cos(math.pi / CIRCLE_VERTICES) - 1) + 1e-7 * within
    assert found <= exact_m + 1e-7 * within
    assert exact_m - found <= tol


# --------------------------------------------------------------------------- the oracle by hand
def test_oracle_by_hand_right_angle_hub():
    # airways along +x and +y: the near carriageway corners are at (sqrt(r^2 - w^2), w) and (w, sqrt(...))
    params = Params()
    r, r_IS = 16.0, 3.1
    w = params.r_AW + r_IS / 2
    d = design_from_network(star([0, 90]), params, r_IT=r, r_IS=r_IS)
    cl = oracle.oracle_for_design(d, within=100.0)
    assert cl.minimum(carriageways_only=True, skip_same_airway=True) == pytest.approx(math.sqrt(2) * (math.sqrt(r * r - w * w) - w), abs=1e-9)
    vol = cl.volumes
    same = (vol.kind[cl.a] == 0) & (vol.kind[cl.b] == 0) & (vol.airway[cl.a] == vol.airway[cl.b])
    assert cl.clearance[same] == pytest.approx(np.full(int(same.sum()), r_IS), abs=1e-12)  # one airway's two


def test_oracle_by_hand_arcs_facing_across_a_straight_connection():
    # carriageway ends on one side face each other across the cylinder: 2 sqrt(r^2 - w^2) at the curb
    params = Params()
    r_IS = 3.1
    w = params.r_AW + r_IS / 2
    r = w + 0.2
    d = design_from_network(from_arrays([(-300, 0), (0, 0), (300, 0)], [(0, 1), (1, 2)]), params, r_IT=r, r_IS=r_IS)
    cl = oracle.oracle_for_design(d, within=100.0)
    assert cl.minimum(carriageways_only=True, skip_same_airway=True) == pytest.approx(2 * math.sqrt(r * r - w * w), abs=1e-9)


def test_oracle_by_hand_levels_and_disks():
    params = Params()
    # two airways crossing 15 m apart vertically (h_AW = 9): 6 m; the cylinders 300 m away do not matter
    d = design_from_network(from_arrays([(-300, 0, 0), (300, 0, 0), (0, -300, 15), (0, 300, 15)], [(0, 1), (2, 3)]), params, r_IT=12.0, r_IS=3.1)
    assert oracle.oracle_for_design(d).minimum(skip_same_airway=True) == pytest.approx(6.0, abs=1e-12)
    # parallel airways 50 m apart: curbs 50 - 2 w; cylinders at their ends 50 - 24 (exact disks)
    d = design_from_network(from_arrays([(0, 0), (300, 0), (0, 50), (300, 50)], [(0, 1), (2, 3)]), params, r_IT=12.0, r_IS=3.1)
    cl = oracle.oracle_for_design(d, within=100.0)
    assert cl.minimum(carriageways_only=True, skip_same_airway=True) == pytest.approx(50 - 2 * 10.55, abs=1e-9)
    assert cl.minimum(skip_same_airway=True) == pytest.approx(26.0, abs=1e-9)


def test_oracle_sees_a_carriageway_inside_a_foreign_cylinder():
    # a node 5 m beside the middle of an airway: its cylinder overlaps the carriageway (distance 0)
    params = Params()
    net = from_arrays([(0, 0), (300, 0), (150, 5), (150, 300)], [(0, 1), (2, 3)])
    d = design_from_network(net, params, r_IT=12.0, r_IS=3.1)
    assert oracle.oracle_for_design(d).minimum() == 0.0
    assert not certify(d, "paper").certified and not certify(d, "exact").certified


# --------------------------------------------------------------------------- regression: stacked connectors
def _stacked(h_IT_mid=None, params=None):
    """A level airway at z = 20, an airport 20 m below its end B and a node 20 m above B."""
    params = params or Params(r_a=3.0, r_AW=2.0, h_AW=2.0)
    xyz = [(0, 0, 20), (200, 0, 20), (200, 0, 0), (200, 0, 40), (0, 200, 40)]
    net = from_arrays(xyz, [(0, 1), (1, 2), (1, 3), (3, 4)], node_ids=["A", "B", "airport", "C", "D"])
    d, _, _ = least_design(net, params)
    if h_IT_mid is not None:
        h = d.h_IT.copy()
        h[1] = h_IT_mid
        d = Design(net, params, d.r_IS, d.r_IT, h, d.r_AW)
    return d


def test_regression_connectors_above_and_below_a_node_need_h_IT_over_r_a():
    """Found by benchmarks/soundness.py: the paper method certified a node with a connector up and one
    down 2 m apart (h_IT = h_AW = 2 < r_a = 3): P2 skips airways sharing a node, and V only looks at
    the level airways. Now rule V checks h_IT > r_a there, and sizing raises h_IT to r_a + margin."""
    bad = _stacked(h_IT_mid=2.0)
    assert oracle.oracle_for_design(bad).minimum() == pytest.approx(2.0, abs=1e-12)  # the two connectors
    cert = certify(bad, "paper")
    assert not cert.certified
    v = [x for x in cert.violations if x.rule == "V"]
    assert [x.label for x in v] == ["V[hub B: connectors B-C,B-airport]"]
    assert v[0].required == 3.0 and v[0].actual == 2.0 and "raise h_IT at node B above 3 m" in v[0].fix
    assert not certify(bad, "exact").certified  # X sees it too
    good = _stacked()  # the least design: h_IT(B) = r_a + margin
    assert good.h_IT[1] == pytest.approx(3.001)
    assert certify(good, "paper").certified
    assert oracle.oracle_for_design(good).minimum() > 3.0
    # (the exact method rejects this least design: the V radius leaves 1 mm, less than its polygons' error)
    result = size(good.network, good.params)
    assert result.feasible and result.design.h_IT[1] == pytest.approx(3.001)


# =========================================================================== solver failures
import cvxpy as cp  # noqa: E402
from click.testing import CliRunner  # noqa: E402
from conftest import NETWORKS, write_graphml  # noqa: E402

from skydesign.cli import main as cli_main  # noqa: E402
from skydesign.errors import SolverFailure  # noqa: E402
from skydesign.sizing import convex  # noqa: E402

_real_solve = cp.Problem.solve


def _raise_solver_error(self, *args, **kwargs):
    raise cp.error.SolverError("Solver 'CLARABEL' failed. Try another solver.")


def _status_after_solving(status):
    def fake(self, *args, **kwargs):
        out = _real_solve(self, *args, **kwargs)
        self._status = status  # the values are there, the status says they are not to be trusted
        return out

    return fake


def _nan_values(self, *args, **kwargs):
    out = _real_solve(self, *args, **kwargs)
    for var in self.variables():
        var.save_value(np.full(var.shape, np.nan))  # bypasses the setter's validation, as a broken solver would
    return out


def _shrunk_values(self, *args, **kwargs):
    out = _real_solve(self, *args, **kwargs)
    for var in self.variables():
        if var.name() == "r_IT":
            var.value = var.value * 0.9  # "optimal", yet 10 % short of Proposition 3
    return out


FAILURES = {
    "solver_error": _raise_solver_error,
    "optimal_inaccurate": _status_after_solving(cp.OPTIMAL_INACCURATE),
    "infeasible_inaccurate": _status_after_solving(cp.INFEASIBLE_INACCURATE),
    "user_limit": _status_after_solving(cp.USER_LIMIT),
    "unbounded": _status_after_solving(cp.UNBOUNDED),
    "no_solution": _nan_values,
    "inaccurate_solution": _shrunk_values,
}


@pytest.mark.parametrize("status", sorted(FAILURES))
def test_solver_failure_is_a_named_status_never_feasible(monkeypatch, status):
    net, params = NETWORKS["grid"](), Params()
    monkeypatch.setattr(cp.Problem, "solve", FAILURES[status])
    with pytest.raises(SolverFailure) as info:
        size(net, params, engine="convex")
    assert info.value.status == status
    assert "--engine closed" in str(info.value) and "\n" not in str(info.value)


def test_solver_time_limit_is_reported_as_user_limit():
    net, params = NETWORKS["grid"](), Params()
    d, _, _ = least_design(net, params)
    with pytest.raises(SolverFailure) as info:
        convex.solve(net, params, d, time_limit_s=1e-9)  # a real Clarabel timeout
    assert info.value.status == cp.USER_LIMIT and "time limit" in str(info.value)


def test_engine_auto_falls_back_to_the_closed_form(monkeypatch):
    net, params = NETWORKS["grid"](), Params()
    closed = size(net, params, engine="closed")
    monkeypatch.setattr(cp.Problem, "solve", _status_after_solving(cp.OPTIMAL_INACCURATE))
    auto = size(net, params, engine="auto")
    assert auto.feasible and np.array_equal(auto.design.r_IT, closed.design.r_IT)
    assert any("engine auto used the closed-form least design" in n and "optimal_inaccurate" in n for n in auto.notes)
    monkeypatch.setattr(cp.Problem, "solve", _real_solve)
    solved = size(net, params, engine="auto")  # the solver works: its answer, no note
    assert not solved.notes and np.allclose(solved.design.r_IT, closed.design.r_IT, atol=1e-6)


def _cli(args):
    result = CliRunner().invoke(cli_main, [str(a) for a in args])
    return result.exit_code, result.stdout, result.stderr


@pytest.mark.parametrize("status", ["solver_error", "optimal_inaccurate", "user_limit"])
def test_cli_convex_solver_failure_exits_3_with_one_message(monkeypatch, tmp_path, status):
    path = write_graphml(tmp_path / "hub.graphml", {"a": (0, 0), "b": (300, 0), "c": (0, 300), "d": (-300, 20)},
                         [("a", "b"), ("a", "c"), ("a", "d")])
    out = tmp_path / "hub.sized.graphml"
    monkeypatch.setattr(cp.Problem, "solve", FAILURES[status])
    code, stdout, stderr = _cli(["size", path, "--engine", "convex", "--no-report", "-o", out, "-q", "--json", tmp_path / "r.json"])
    assert code == 3
    errors = [line for line in stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and f"status {status!r}" in errors[0] or f"({'SolverError'}" in errors[0]
    assert "--engine closed" in errors[0] and "Traceback" not in stderr
    assert "FEASIBLE" not in stdout and not out.exists() and not (tmp_path / "r.json").exists()
    code, stdout, stderr = _cli(["size", path, "--engine", "auto", "--no-report", "-o", out, "-q", "--json", "-"])
    assert code == 0 and out.exists()
    data = json.loads(stdout[stdout.index("{\n"):])
    assert data["status"] == "feasible" and any("engine auto used the closed-form" in n for n in data["notes"])


# =========================================================================== numerical robustness
from skydesign.export import certificate_json  # noqa: E402
from skydesign.io import json_text, parse_graph  # noqa: E402
from skydesign.network import build_network  # noqa: E402
from skydesign.pipeline import size_json  # noqa: E402
from skydesign.rules.paper import MIN_SIN_HALF  # noqa: E402


def _all_finite_json(result_or_cert) -> dict:
    """The JSON document, written with allow_nan=False (NaN or infinity would raise), read back."""
    data = size_json(result_or_cert) if hasattr(result_or_cert, "binding_r_IS") else certificate_json(result_or_cert)
    return json.loads(json_text(data))


def _finite_design(d):
    for name in ("r_IS", "r_IT", "h_IT", "r_AW", "W", "w", "D"):
        assert np.all(np.isfinite(getattr(d, name))), name


@pytest.mark.parametrize("eps_deg", [1.0, 1e-3, 1e-7, 1e-12, 0.0])
def test_near_collinear_connection_and_hub(eps_deg):
    """θ → π: P4 tends to r_a / sin(π/2) = r_a and P3 to its straight-road value, continuously."""
    params = Params()
    chain = from_arrays([(-300, 0), (0, 0), polar_deg(300, eps_deg)], [(0, 1), (1, 2)])
    result = size(chain, params)
    _finite_design(result.design)
    assert result.feasible
    # P4: r_a / sin(θ/2) + margin with θ = π - ε
    assert result.design.r_IS[0] == pytest.approx(params.r_a / math.cos(math.radians(eps_deg) / 2) + params.margin, rel=1e-12)
    for method in ("paper", "exact", "both"):
        data = _all_finite_json(certify(result.design, method))
        assert data["status"] == "certified"
    hub = star([0, 90, 180 - eps_deg])
    res = size(hub, params)
    _finite_design(res.design)
    assert res.feasible and _all_finite_json(res)["status"] == "feasible"
    straight = size(star([0, 90, 180]), params).design.r_IT[0]
    # Lipschitz in the angle (dr/dθ of P3 at the 90° pair is below r): no jump as θ reaches π
    assert abs(res.design.r_IT[0] - straight) <= straight * (2 * math.radians(eps_deg) + 1e-12)


def polar_deg(length, eps_deg):
    a = math.radians(eps_deg)
    return (length * math.cos(a), length * math.sin(a))


@pytest.mark.parametrize("theta_deg", [5.0, 1e-3, 1e-6, 1e-9, 0.0])
def test_near_zero_angle_is_finite_and_named(theta_deg):
    """θ → 0: requirements grow like 1/θ but stay finite (MIN_SIN_HALF); the fork is one named problem
    (the two airways overlap) and the sized radius stays bounded (what the node's other pairs need)."""
    params = Params()
    net = from_arrays([(0, 0), (400, 0), polar_deg(300, theta_deg), (-400, 0)], [(0, 1), (0, 2), (0, 3)])
    result = size(net, params)
    _finite_design(result.design)
    data = _all_finite_json(result)
    assert data["status"] == "infeasible"  # airways so close in angle: no intersection separates them
    sin_half = max(math.sin(math.radians(theta_deg) / 2), MIN_SIN_HALF)
    w, A = result.design.w[0], params.r_a + result.design.D[0]
    fork_r = math.hypot(w, A / (2 * sin_half))
    if fork_r + params.margin < 300.0:  # 5°: 296.6 m, inside the 300 m airway: it sets the radius, C1 fails
        assert result.design.r_IT[0] == pytest.approx(fork_r + params.margin, rel=1e-9)
    else:  # sharper: past the end of airway 0-2, so the pair is degenerate, named, and does not set the radius
        fork = [v for v in result.violations if v.rule == "P3"]
        assert len(fork) == 1 and "0-1" in fork[0].label and "0-2" in fork[0].label and "overlap" in fork[0].message
        assert fork[0].required >= fork_r * 0.999
        # bounded: the near-straight pair 0-2, 0-3 (θ = 180° - θ_fork) binds, far below 300 m
        assert result.design.r_IT[0] == pytest.approx(math.hypot(w, A / (2 * math.sin(math.radians(180 - theta_deg) / 2))) + params.margin, rel=1e-9)
    cert = certify(result.design, "both")
    cj = _all_finite_json(cert)
    assert cj["status"] == "not_certified" and all(v["required"] is None or math.isfinite(v["required"]) for v in cj["violations"])
    d = design_from_network(net, params, r_IT=30.0, r_IS=4.0)
    paper = certify(d, "paper")
    p3 = [v for v in paper.violations if v.rule == "P3" and "0-2" in v.label]
    assert p3 and math.isfinite(p3[0].required)
    if theta_deg < 1e-6:
        assert "in the same direction" in p3[0].message
    _all_finite_json(paper)


def test_degenerate_zero_angle_refused_or_named_through_the_reader(tmp_path):
    # two airways on one ray (0-1 inside 0-2): exactly θ = 0; the paper's P3 is named, the exact method fails X
    text = ('<graphml xmlns="http://graphml.graphdrawing.org/xmlns"><key id="x" for="node" attr.name="x" attr.type="double"/>'
            '<key id="y" for="node" attr.name="y" attr.type="double"/><graph edgedefault="undirected">'
            '<node id="0"><data key="x">0</data><data key="y">0</data></node><node id="1"><data key="x">100</data><data key="y">0</data></node>'
            '<node id="2"><data key="x">200</data><data key="y">0</data></node><node id="3"><data key="x">0</data><data key="y">150</data></node>'
            '<edge source="0" target="1"/><edge source="0" target="2"/><edge source="0" target="3"/></graph></graphml>')
    net = build_network(parse_graph(text))
    cert = certify(design_from_network(net, Params(), r_IT=20.0, r_IS=4.0), "both")
    data = _all_finite_json(cert)
    assert data["status"] == "not_certified"
    assert any("in the same direction" in v.message for v in cert.paper_violations)


@settings(FAST, max_examples=15)
@given(case=st.one_of(hub_cases, grid_cases(), multilevel_cases), params=params_strategy, seed=st.integers(0, 2**32 - 1),
       log_scale=st.floats(-2.5, 3.0), offset=st.tuples(st.floats(-2e6, 2e6), st.floats(-1e7, 1e7)))
def test_verdicts_stable_under_utm_offsets_and_scaling(case, params, seed, log_scale, offset):
    """Translating by UTM-sized offsets and scaling geometry and parameters by 10^-2.5..10^3 changes no
    verdict, and the radii scale exactly (relative 1e-9): no tolerance hides a unit."""
    rng = np.random.default_rng(seed)
    design, _ = oracle.random_design(rng, oracle.Case(case.family, case.xyz, case.edges, params))
    net = design.network
    s = 10.0**log_scale

    def moved(scale, shift):
        xyz = net.xyz * scale + np.array([shift[0], shift[1], 0.0])
        n2 = from_arrays(xyz, net.edges)
        p2 = Params(**{k: v * scale for k, v in design.params.to_dict().items()})
        return Design(n2, p2, design.r_IS * scale, design.r_IT * scale, design.h_IT * scale, design.r_AW * scale)

    for other in (moved(1.0, offset), moved(s, (0.0, 0.0)), moved(s, offset)):
        scale = other.params.r_a / design.params.r_a
        # UTM offsets: the network re-centres on a whole-km origin; positions agree up to that shift
        shift = (other.network.xyz - net.xyz * scale).mean(axis=0)
        assert np.allclose(other.network.xyz, net.xyz * scale + shift, rtol=0, atol=1e-9 * max(1.0, abs(offset[0]), abs(offset[1])))
        assert np.abs(other.network.xyz).max() <= np.abs(net.xyz * scale).max() + 2 * max(1e5, np.ptp(net.xyz * scale))
        for method in ("paper", "exact"):
            a, b = certify(design, method), certify(other, method)
            worst_a = min((abs(c.actual - c.required).min() / max(1.0, float(np.abs(c.required).max())) for c in a.checks if len(c)), default=1.0)
            if worst_a > 1e-6:  # a verdict decided by more than rounding cannot change
                assert a.certified == b.certified, (method, s, offset)
        ra, rb = size(net, design.params), size(other.network, other.params)
        assert np.allclose(rb.design.r_IT, ra.design.r_IT * scale, rtol=1e-9)
        assert np.allclose(rb.design.r_IS, ra.design.r_IS * scale, rtol=1e-9)
        assert all(np.isfinite(v).all() for v in (rb.design.r_IT, rb.design.r_IS))
        _all_finite_json(rb)


def test_utm_coordinates_from_a_file_are_recentred_ground_metres(tmp_path):
    nodes = {"a": (500_000.0, 6_600_000.0), "b": (500_300.0, 6_600_000.0), "c": (500_000.0, 6_600_300.0), "d": (499_700.0, 6_600_020.0)}
    path = write_graphml(tmp_path / "utm.graphml", nodes, [("a", "b"), ("a", "c"), ("a", "d")], graph_attrs={"crs": "EPSG:32635"})
    from skydesign.network import read_network

    net = read_network(path)
    assert np.abs(net.xyz).max() < 1e3  # the local frame is centred on the data
    local = star_like = from_arrays(np.array([nodes[k] for k in "abcd"]) - np.array([500_000.0, 6_600_000.0]), [(0, 1), (0, 2), (0, 3)])
    # on UTM's central meridian its scale is 0.9996: a UTM metre there is 1/0.9996 m on the ground
    assert net.length_m == pytest.approx(local.length_m / 0.9996, rel=1e-7)
    assert size(net, Params()).design.r_IT == pytest.approx(size(local, Params()).design.r_IT, rel=1e-12)
    assert star_like.n_airways == 3


def test_tiny_lab_and_mixed_scale_networks():
    # the flight experiment's scale (metres, r_a = 0.4) and a network mixing a 2 m airway with 50 km ones
    lab = Params(r_a=0.4, r_AW=0.6, h_AW=0.6)
    net = from_arrays([(0, 0, 1), (2.4, 0, 1), (0, 2.8, 1), (2.4, 2.8, 1), (0, 0, 0)], [(0, 1), (0, 2), (1, 3), (2, 3), (4, 0)])
    r = size(net, lab)
    _finite_design(r.design)
    data = _all_finite_json(r)
    assert data["status"] in ("feasible", "infeasible") and all(v["required"] is not None for v in data["violations"])
    mixed = from_arrays([(0, 0), (50_000, 0), (50_002, 0), (50_002, 50_000), (-50_000, 3)], [(0, 1), (1, 2), (2, 3), (0, 4)])
    r = size(mixed, Params())
    _finite_design(r.design)
    data = _all_finite_json(r)
    assert data["status"] == "infeasible"
    assert any(v["rule"] == "C1" and v["where"]["airway"] == ["1", "2"] for v in data["violations"])
    cert = _all_finite_json(certify(r.design, "both"))
    assert cert["status"] == "not_certified"


def test_crs_that_is_not_of_map_coordinates_is_refused(tmp_path):
    from skydesign.errors import InputError
    from skydesign.network import read_network

    nodes = {"a": (0.0, 0.0), "b": (300.0, 0.0)}
    for crs, words in (("EPSG:4978", "geocentric"), ("EPSG:5714", "vertical"), ("x" * 5000, "is not a CRS pyproj knows")):
        path = write_graphml(tmp_path / "c.graphml", nodes, [("a", "b")], graph_attrs={"crs": crs})
        with pytest.raises(InputError) as info:
            read_network(path)
        assert words in str(info.value) and len(str(info.value)) < 400


# --------------------------------------------------------------------------- known: geometry.py polygons vs margin
def _airport_at_a_connection():
    """Default parameters; node 0 joins one level airway (z = 30) and an airport connector below it."""
    return from_arrays([(0, 0, 30), (400, 0, 30), (400, 300, 30), (0, 0, 0)], [(0, 1), (1, 2), (3, 0)])


def test_regression_exact_check_accepts_the_paper_least_design_at_a_connector():
    # was: rule X drew the connector's disk as a circumscribed 128-gon (+3.4 mm) and measured to the
    # cut intersection disk's inscribed chords (-4.3 mm), so it reported 2.9967 < r_a at a true 3.001
    # and rejected the paper's least design; distances to cylinders are now closed forms
    net, params = _airport_at_a_connection(), Params()
    paper = size(net, params)
    assert paper.feasible
    assert oracle.oracle_for_design(paper.design).minimum() > params.r_a  # truly safe: 3.001 m
    assert certify(paper.design, "exact").certified
    assert size(net, params, method="exact").feasible
