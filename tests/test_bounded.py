"""Checks built in pieces (`skydesign.rules.check.bounded_check`): a check whose failures are too many
keeps only those it can list, with the counts of every instance; certify's outputs are those of the
plain construction that holds every pair."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_widest import _place

from skydesign import geometry
from skydesign.certify import Certificate, certify, exact_checks, paper_checks, violations_of
from skydesign.errors import InputError
from skydesign.export import ci
from skydesign.export.json import certificate_json
from skydesign.export.text import certificate_text
from skydesign.geometry import grown_box_pair_pieces, grown_box_pairs, prism_clearance
from skydesign import progress as progress_module
from skydesign.params import Params
from skydesign.rules import check as check_module
from skydesign.rules.added import c2_intersections
from skydesign.rules.check import Check, bounded_check, no_index, reported
from skydesign.rules.codes import Method
from skydesign.sizing import least_design


def _listed_by_full_sort(rows, per_element, per_rule):
    """Reference for `reported`: every failure sorted, worst first (ties by index), ranked per element.
    ``rows``: (failed, shortfall, node, node2, airway, airway2) per instance."""
    bad = [i for i, r in enumerate(rows) if r[0]]
    short = {i: (math.inf if math.isnan(rows[i][1]) else rows[i][1]) for i in bad}
    seen: dict = {}
    out = []
    for i in sorted(bad, key=lambda i: (-short[i], i)):
        places = [(c, v) for c, v in enumerate(rows[i][2:]) if v >= 0]
        if all(seen.get(place, 0) < per_element for place in places):
            out.append(i)
        for place in places:
            seen[place] = seen.get(place, 0) + 1
    return out[:per_rule]


def _row(check, i):
    actual = float(check.actual[i])
    return (float(check.required[i]), "nan" if math.isnan(actual) else actual, bool(check.strict[i]), int(check.node[i]),
            int(check.node2[i]), int(check.airway[i]), int(check.airway2[i]))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(0, 1500), elements=st.integers(1, 300),
       per_element=st.integers(1, 4), per_rule=st.sampled_from([1, 5, 50, 1000]), full_rows=st.sampled_from([0, 10, 400, 5000]),
       pieces=st.integers(1, 12))
def test_bounded_check_counts_and_lists_as_every_instance(seed, k, elements, per_element, per_rule, full_rows, pieces):
    """Split in pieces and reduced after each, a check keeps the counts of every instance and lists the
    same failures, in the same order, as sorting them all (many ties, columns without elements)."""
    rng = np.random.default_rng(seed)
    actual = rng.choice([0.0, 0.0, 1.0, 2.5, 3.0, 4.0, np.nan], k) if seed % 2 else rng.uniform(0, 4, k)
    strict = rng.random(k) < 0.5
    node = rng.integers(-1, elements, k) if seed % 7 else no_index(k)
    node2 = rng.integers(0, elements, k) if seed % 3 else no_index(k)
    airway = rng.integers(-1, elements, k) if seed % 5 == 0 else no_index(k)
    whole = Check("C2", "clearance", np.full(k, 3.0), actual, strict, node, airway, node2=node2)
    cuts = np.sort(rng.integers(0, k + 1, pieces - 1))
    parts = [Check("C2", "clearance", *(a for a in (whole.required[s], whole.actual[s], whole.strict[s], whole.node[s], whole.airway[s])),
                   node2=whole.node2[s]) for s in (slice(a, b) for a, b in zip(np.r_[0, cuts], np.r_[cuts, k]))]
    got = bounded_check(parts, full_rows=full_rows, per_element=per_element, per_rule=per_rule)
    failed = ~whole.passed
    assert len(got) == k and got.n_failed == int(failed.sum())
    want_least = None if k == 0 else float(np.min(actual))
    assert (got.least_actual is None) == (want_least is None)
    if want_least is not None:
        assert got.least_actual == want_least or (math.isnan(got.least_actual) and math.isnan(want_least))
    assert got.complete == (k <= full_rows)
    rows = [(bool(failed[i]), float(whole.shortfall[i]), int(node[i]), int(node2[i]), int(airway[i]), -1) for i in range(k)]
    want = [_row(whole, i) for i in _listed_by_full_sort(rows, per_element, per_rule)]
    assert [_row(got, i) for i in reported(got, per_element, per_rule)] == want
    if not got.complete:
        assert len(got.required) <= 3 * per_element * elements + per_rule + 1  # only what it can list
        with pytest.raises(ValueError, match="built to list"):
            reported(got, per_element + 1, per_rule)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 400), pairs=st.sampled_from([1, 17, 500, 1 << 19]))
def test_box_pair_pieces_are_the_pairs_in_order(seed, n, pairs):
    rng = np.random.default_rng(seed)
    lo = rng.uniform(0, 100, (n, 2))
    hi = lo + rng.uniform(0, 3, (n, 2))
    grow = rng.uniform(0, 10, n)
    parts = list(grown_box_pair_pieces(lo, hi, grow, pairs))
    i, j = grown_box_pairs(lo, hi, grow, lo, hi, None, same=True)
    assert len(parts) >= 1
    np.testing.assert_array_equal(np.concatenate([p[0] for p in parts]), i)
    np.testing.assert_array_equal(np.concatenate([p[1] for p in parts]), j)


def _every_c2_pair(design):
    """Reference: C2 over every node pair not joined by an airway, as {(u, v): clearance} of the pairs
    whose centres are within r_IT_u + r_IT_v + r_a, and the set of those that fail."""
    net, r_a = design.network, design.params.r_a
    u, v = np.triu_indices(net.n_nodes, k=1)
    joined = {tuple(sorted(e)) for e in net.edges.tolist()}
    keep = np.array([(a, b) not in joined for a, b in zip(u.tolist(), v.tolist())], dtype=bool)
    u, v = u[keep], v[keep]
    xy, z, h = net.xyz[:, :2], net.xyz[:, 2], design.h_IT
    d = np.linalg.norm(xy[u] - xy[v], axis=1)
    near = d <= design.r_IT[u] + design.r_IT[v] + r_a
    u, v, d = u[near], v[near], d[near]
    gap = np.maximum(0.0, np.maximum((z[u] - h[u] / 2) - (z[v] + h[v] / 2), (z[v] - h[v] / 2) - (z[u] + h[u] / 2)))
    clearance = prism_clearance(d - design.r_IT[u] - design.r_IT[v], gap)
    pairs = dict(zip(zip(u.tolist(), v.tolist()), clearance.tolist()))
    return pairs, {p for p, c in pairs.items() if not c > r_a}


def _every_instance_certificate(design, method):
    """Reference certificate: the checks with every instance (`paper_checks`, `exact_checks`)."""
    paper = paper_checks(design) if method in ("paper", "both") else ()
    paper_v = tuple(violations_of(paper, design)) if paper else ()
    if method == "paper":
        return Certificate(design, Method(method), paper, paper_v)
    exact, cl = exact_checks(design)
    return Certificate(design, Method(method), exact, tuple(violations_of(exact, design, cl.volumes)),
                       paper_checks=paper if method == "both" else (), paper_violations=paper_v if method == "both" else (),
                       min_clearance_m=float(cl.clearance.min()) if len(cl.clearance) else None, clearance_cutoff_m=cl.within)


def _outputs(cert):
    return certificate_json(cert), ci.junit_xml(cert), ci.github_annotations(cert), certificate_text(cert, limit=10**6)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), kinds=st.lists(st.integers(0, 2), min_size=1, max_size=4),
       r_AW=st.sampled_from([0.5, 2.0, 9.0]), full_rows=st.sampled_from([0, 5, 200]), pairs=st.sampled_from([1, 9, 300]))
def test_certify_in_pieces_is_certify_of_every_pair(seed, kinds, r_AW, full_rows, pairs):
    """On fans of sub-degree forks, crowded airports and ordinary forks: C2's instances are those of
    every node pair; and certify, with C2 and X built in small pieces and reduced beyond a few rows,
    counts, lists and writes (JSON, JUnit, GitHub, text) what the checks of every instance give."""
    try:
        net = _place(seed, kinds)
    except InputError:
        return  # two airports generated at one place: not a network
    design = least_design(net, Params(r_AW=r_AW))[0]
    full = c2_intersections(design)
    pairs_c2, failing = _every_c2_pair(design)
    got_pairs = dict(zip(zip(full.node.tolist(), full.node2.tolist()), full.actual.tolist()))
    assert got_pairs.keys() == pairs_c2.keys() and len(full) == len(pairs_c2)
    np.testing.assert_allclose([got_pairs[p] for p in pairs_c2], list(pairs_c2.values()), rtol=0, atol=1e-9)
    assert full.n_failed == len(failing)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(check_module, "FULL_ROWS", full_rows)
        mp.setattr(geometry, "PIECE_PAIRS", pairs)
        mp.setattr(ci, "JUNIT_CASES_PER_RULE", full_rows)  # as certify's: JUnit lists every instance of complete checks only
        for method in ("paper", "exact", "both"):
            got = certify(design, method)
            want = _every_instance_certificate(design, method)
            assert got.n_failed == want.n_failed and got.n_checks == want.n_checks
            assert got.min_clearance_m == want.min_clearance_m
            assert _outputs(got) == _outputs(want)


def test_junit_lists_every_instance_only_of_checks_certify_keeps_whole():
    """JUnit writes one case per instance of a check up to `ci.JUNIT_CASES_PER_RULE` instances: every
    such check keeps all its rows (`check.FULL_ROWS`)."""
    assert ci.JUNIT_CASES_PER_RULE <= check_module.FULL_ROWS


def test_a_crowded_fan_holds_a_few_rows_per_airport():
    """300 airports 2 cm apart in a 0.1° fan: C2 fails for each of their 44,850 pairs; the bounded check
    counts every one, holds a few per airport, and lists what the check of every pair lists."""
    k = 300
    design = _crowded_fan(k)
    _, failing = _every_c2_pair(design)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(check_module, "FULL_ROWS", 1000)
        mp.setattr(geometry, "PIECE_PAIRS", 2000)
        got = certify(design, "paper")
    c2 = next(c for c in got.checks if c.rule == "C2")
    assert len(failing) == k * (k - 1) // 2 and c2.n_failed == len(failing) and not c2.complete
    assert len(c2.required) <= 2 * 3 * k
    listed = [v for v in got.violations if v.rule == "C2"]
    assert listed == violations_of((c2_intersections(design),), design)
    assert listed and all(sum(v.nodes[c] == w.nodes[c] for w in listed) <= 3 for v in listed for c in (0, 1))


def _crowded_fan(k: int = 300):
    """A design of ``k`` airports 2 cm apart in a 0.1° fan: C2 fails for every pair of them."""
    from skydesign.network import from_arrays

    length = 400.0 + 0.02 * np.arange(k)
    angle = np.radians(np.linspace(0.0, 0.1, k))
    xy = [(0.0, 0.0)] + list(zip(length * np.cos(angle), length * np.sin(angle)))
    return least_design(from_arrays(xy, [(0, i + 1) for i in range(k)]), Params())[0]


def _pieces_of(check, cuts):
    """``check`` (every row) cut into consecutive pieces at ``cuts``."""
    bounds = np.r_[0, cuts, len(check.required)]
    return [Check(check.rule, check.quantity, check.required[a:b], check.actual[a:b], check.strict[a:b], check.node[a:b],
                  check.airway[a:b], node2=check.node2[a:b], airway2=check.airway2[a:b]) for a, b in zip(bounds[:-1], bounds[1:])]


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 800), elements=st.integers(1, 60), pieces=st.integers(1, 10),
       max_failed=st.integers(0, 600), full_rows=st.sampled_from([0, 50, 5000]))
def test_bounded_check_stops_after_the_piece_that_reaches_max_failed(seed, k, elements, pieces, max_failed, full_rows):
    """Once ``max_failed`` instances have failed, no further piece is checked: the counts, the least
    actual value and the failures listed are those of the pieces up to that one (sorting all their
    failures), and `counted_all` says whether a piece was left unchecked."""
    rng = np.random.default_rng(seed)
    whole = Check("C2", "clearance", np.full(k, 3.0), rng.choice([0.0, 1.0, 2.5, 3.0, 4.0], k), rng.random(k) < 0.5,
                  rng.integers(-1, elements, k), no_index(k), node2=rng.integers(0, elements, k))
    parts = _pieces_of(whole, np.sort(rng.integers(0, k + 1, pieces - 1)))
    failed = np.cumsum([p.n_failed for p in parts])
    reached = np.flatnonzero(failed >= max_failed)
    used = len(parts) if not len(reached) else int(reached[0]) + 1
    got = bounded_check(parts, full_rows=full_rows, max_failed=max_failed)
    assert got.counted_all == (used == len(parts))
    checked = sum(len(p) for p in parts[:used])
    assert len(got) == checked and got.n_failed == int(failed[used - 1])
    want_least = float(np.min(whole.actual[:checked])) if checked else None
    assert got.least_actual == want_least
    rows = [(not bool(whole.passed[i]), float(whole.shortfall[i]), int(whole.node[i]), int(whole.node2[i]), -1, -1)
            for i in range(checked)]
    assert [_row(got, i) for i in reported(got)] == [_row(whole, i) for i in _listed_by_full_sort(rows, 3, 1000)]


@pytest.mark.parametrize("max_failed, counted_all, n_failed", [
    (4, False, 5),   # the second piece reaches 4 and a third is left: it is not checked
    (5, False, 5),   # reaching the limit exactly stops as well
    (6, True, 9),    # the third piece is checked, and it is the last
    (9, True, 9),
    (10, True, 9),
])
def test_bounded_check_counts_on_until_max_failed_have_failed(max_failed, counted_all, n_failed):
    """Pieces failing 3, 2 and 4 times: the limit is reached when the failures so far are at least it."""
    parts = [Check("C2", "clearance", np.full(n, 3.0), np.zeros(n), True, no_index(n), no_index(n)) for n in (3, 2, 4)]
    got = bounded_check(parts, full_rows=0, max_failed=max_failed)
    assert (got.counted_all, got.n_failed, len(got)) == (counted_all, n_failed, n_failed)


def test_certify_of_a_crowded_fan_stops_counting_and_says_so(monkeypatch):
    """With `check.MAX_FAILED` at 10,000, certify of the 300-airport fan (44,850 C2 failures) checks C2's
    pieces until 10,000 have failed; the verdict stays "not certified", and JSON, text, JUnit and
    GitHub give the totals as lower bounds with the rule that stopped."""
    design = _crowded_fan()
    monkeypatch.setattr(geometry, "PIECE_PAIRS", 50)  # the first piece: 50 airports' pairs
    monkeypatch.setattr(check_module, "MAX_FAILED", 10_000)
    from skydesign.rules.added import c2_pieces

    failed = np.cumsum([p.n_failed for p in c2_pieces(design)])
    want = int(failed[np.flatnonzero(failed >= 10_000)[0]])
    assert 10_000 <= want < failed[-1] == 300 * 299 // 2
    cert = certify(design, "paper")
    c2 = next(c for c in cert.checks if c.rule == "C2")
    assert not c2.counted_all and c2.n_failed == want and not cert.certified and not cert.counted_all
    out = certificate_json(cert)
    assert out["violations_counted_all"] is False and out["checks"]["by_rule"]["C2"]["counted_all"] is False
    assert out["checks"]["by_rule"]["P1"]["counted_all"] is True
    assert out["violations_total"] == cert.n_failed >= want
    text = certificate_text(cert)
    assert f"at least {cert.n_failed} failed" in text
    assert f"counting stopped after 10000 failures of a rule (C2 at {want})" in text
    assert f"at least {cert.n_failed} failed" in ci.github_annotations(cert)
    assert "at least" in ci.junit_xml(cert) and f"C2 at {want}" in ci.junit_xml(cert)
    from skydesign.report.render import render_certificate_html

    html = render_certificate_html(cert)
    assert f"violations at least (counting stopped after 10000 failures of a rule (C2 at {want})" in html
    assert f"Not certified: at least {cert.n_failed} of at least {cert.n_checks} checks" in html


def test_certify_counts_every_failure_below_max_failed():
    """The same fan under the default limit: every one of its 44,850 C2 failures is counted."""
    cert = certify(_crowded_fan(), "paper")
    c2 = next(c for c in cert.checks if c.rule == "C2")
    assert c2.counted_all and c2.n_failed == 300 * 299 // 2 and cert.counted_all
    out = certificate_json(cert)
    assert out["violations_counted_all"] is True and "at least" not in certificate_text(cert)


def test_the_certify_command_exits_1_with_lower_bounds_when_counting_stops(tmp_path, monkeypatch):
    from conftest import cli, write_graphml

    k = 120
    length = 400.0 + 0.02 * np.arange(k)
    angle = np.radians(np.linspace(0.0, 0.1, k))
    nodes = {"h": (0.0, 0.0)} | {f"a{i}": (float(length[i] * np.cos(angle[i])), float(length[i] * np.sin(angle[i])))
                                 for i in range(k)}
    path = tmp_path / "fan.graphml"
    write_graphml(path, nodes, [("h", f"a{i}") for i in range(k)])
    monkeypatch.setattr(check_module, "MAX_FAILED", 1000)
    monkeypatch.setattr(geometry, "PIECE_PAIRS", 20)
    code, out, err = cli("certify", path, "--method", "paper", "--r-it", "9", "--r-is", "5", "--format", "json")
    import json

    data = json.loads(out)
    assert code == 1, err
    assert data["violations_counted_all"] is False and data["checks"]["by_rule"]["C2"]["counted_all"] is False
    assert 1000 <= data["checks"]["by_rule"]["C2"]["failed"] < k * (k - 1) // 2


def _c2_parts(sizes, seed=3):
    """Pieces of a C2 check of ``sizes`` instances each, clearances uniform in 0..6 m against 3 m."""
    rng = np.random.default_rng(seed)
    return [Check("C2", "clearance", np.full(k, 3.0), rng.uniform(0.0, 6.0, k), np.zeros(k, dtype=bool), no_index(k),
                  no_index(k)) for k in sizes]


def test_bounded_check_tells_progress_the_counts_of_the_pieces_before(monkeypatch):
    """Once `skydesign.progress.EVERY_S` has passed (0 here), each piece starts by telling ``progress`` how many
    instances the pieces before it held and how many of them failed (counted here from the pieces)."""
    monkeypatch.setattr(progress_module, "EVERY_S", 0.0)
    sizes = [5, 0, 7, 4]
    parts = _c2_parts(sizes)
    heard: list = []
    got = bounded_check(parts, full_rows=0, progress=heard.append)
    before = [(sum(sizes[:i]), sum(int(np.sum(~p.passed)) for p in parts[:i])) for i in range(len(parts))]
    assert heard == [f"C2: {n:,} instances checked so far, {f:,} failed" for n, f in before]
    assert got.n_failed == sum(int(np.sum(~p.passed)) for p in parts)


def test_bounded_check_is_silent_until_progress_is_due(monkeypatch):
    monkeypatch.setattr(progress_module, "EVERY_S", 1e9)
    heard: list = []
    bounded_check(_c2_parts([5, 7, 4]), full_rows=0, progress=heard.append)
    assert heard == []


@pytest.mark.parametrize("method, stages", [
    ("paper", ["certify: the paper's checks (P1–P4, C1–C4, T, V)"]),
    ("exact", ["certify: the exact clearance between the volumes (X)"]),
    ("both", ["certify: the paper's checks (P1–P4, C1–C4, T, V)", "certify: the exact clearance between the volumes (X)"]),
])
def test_certify_tells_progress_each_stage_it_runs(method, stages):
    design = least_design(_place(5, [0, 1, 2]), Params())[0]
    heard: list = []
    cert = certify(design, method, progress=heard.append)
    assert heard == stages
    assert cert.n_failed == certify(design, method).n_failed  # progress changes nothing it finds


def test_certify_passes_progress_to_the_checks_built_in_pieces(monkeypatch):
    """With `skydesign.progress.EVERY_S` at 0, the pieces of C2 (paper) and X (exact) report as they go."""
    monkeypatch.setattr(progress_module, "EVERY_S", 0.0)
    design = least_design(_place(5, [0, 1, 2]), Params())[0]
    heard: list = []
    certify(design, "both", progress=heard.append)
    assert [m.split(":")[0] for m in heard] == ["certify", "C2", "certify", "X"]


def _three_arm_hub(tmp_path):
    """A GraphML file of one hub with three 300 m airways at right angles."""
    from conftest import write_graphml

    path = tmp_path / "net.graphml"
    write_graphml(path, {"h": (0, 0), "a": (300, 0), "b": (0, 300), "c": (-300, 0)}, [("h", "a"), ("h", "b"), ("h", "c")])
    return path


def test_the_certify_command_says_each_stage_on_stderr_unless_quiet(tmp_path):
    from conftest import cli

    path = _three_arm_hub(tmp_path)
    code, _, err = cli("certify", path, "--r-it", "20", "--r-is", "5")
    assert code == 0, err
    assert "certify: the paper's checks (P1–P4, C1–C4, T, V)" in err
    assert "certify: the exact clearance between the volumes (X)" in err
    code_quiet, _, err_quiet = cli("certify", path, "--r-it", "20", "--r-is", "5", "--quiet")
    assert code_quiet == 0 and "certify:" not in err_quiet


def test_the_size_command_says_the_certification_stage_too(tmp_path):
    from conftest import cli

    path = _three_arm_hub(tmp_path)
    code, _, err = cli("size", path, "--no-report", "--no-simulate")
    assert code == 0, err
    assert "certify: the paper's checks (P1–P4, C1–C4, T, V)" in err
