"""skydesign.sizing.diagnosis: what a city allows (obstacles by cause, hosted widths), in the text, JSON and report.

The fixture has three components 10 km apart, each failing for one known reason (paper parameters
r_a = 3, r_AW = h_AW = 9; every radius below is derived by hand from Proposition 3 and rule T):

- a short block: hubs A (0, 0) and B (30, 0), right-angle T junctions (r_IT ≈ 21.1 m), so the 30 m
  block A-B fails C1 (needs 2 r_IT + r_a ≈ 45 m); the two cylinders also reach the far streets of
  the other junction (C3 at A for B-BE, B-BN and at B for A-AW, A-AS): 5 violations;
- an acute fork: hub F with arms of 80 m east (FE) and at 20° (FT) and 400 m west: P3 at 20° needs
  r_IT ≈ 75 m, so both 80 m arms fail C1, and at a right angle (r_IT ≈ 21.1 m) they would fit: 2;
- two parallel streets 20 m apart (P1-P2, Q1-Q2), closer than r_a + D = 25.85 m (P2), their end
  cylinders (r_IT = w = 10.5 m) 20 - 21 < r_a apart (C2 twice) and 20 - 21 < r_a from the other
  street (C3 four times): 7.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from skydesign.network import from_arrays
from skydesign.params import Params
from skydesign.pipeline import size_json
from skydesign.report import render_sizing_html
from skydesign.sizing import size
from skydesign.sizing.diagnosis import (
    CAUSES,
    RULE_CAUSES,
    certificate_allows,
    city_allows,
    hosted_width,
    summary_lines,
)

HELSINKI = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "helsinki_center_drive.graphml"

C20, S20 = math.cos(math.radians(20)), math.sin(math.radians(20))
NODES = {
    "A": (0, 0), "B": (30, 0), "AW": (-300, 0), "AS": (0, -300), "BE": (330, 0), "BN": (30, 300),
    "F": (10000, 0), "FE": (10080, 0), "FT": (10000 + 80 * C20, 80 * S20), "FW": (9600, 0),
    "P1": (20000, 0), "P2": (20300, 0), "Q1": (20000, 20), "Q2": (20300, 20),
}
EDGES = [("A", "B"), ("A", "AW"), ("A", "AS"), ("B", "BE"), ("B", "BN"),
         ("F", "FE"), ("F", "FT"), ("F", "FW"), ("P1", "P2"), ("Q1", "Q2")]


def three_obstacles():
    ids = list(NODES)
    return from_arrays([NODES[k] for k in ids], [(ids.index(a), ids.index(b)) for a, b in EDGES], node_ids=ids)


@pytest.fixture(scope="module")
def result():
    return size(three_obstacles(), Params())


def names(net, airways):
    return sorted(net.airway_name(int(e)) for e in airways)


def test_fixture_radii_by_hand(result):
    """The premises of the module docstring: the hand-derived radii are the sized ones."""
    d = result.design
    w = 9 + 3.001 / 2
    A = 3 + math.hypot(9, 2 * 9 + 3.001)
    right = math.hypot(w, A / (2 * math.sin(math.radians(45)))) + 0.001
    fork = math.hypot(w, A / (2 * math.sin(math.radians(10)))) + 0.001
    idx = d.network.index
    assert d.r_IT[idx["A"]] == pytest.approx(right, abs=1e-9)
    assert d.r_IT[idx["F"]] == pytest.approx(fork, abs=1e-9)
    assert d.r_IT[idx["P1"]] == pytest.approx(w, abs=1e-12)
    assert len(result.violations) == 14


def test_each_failure_gets_its_cause(result):
    allows = city_allows(result)
    net = result.design.network
    groups = {g.cause: g for g in allows.groups}
    assert set(groups) == {"short_block", "acute_fork", "too_close"}
    short, acute, close = groups["short_block"], groups["acute_fork"], groups["too_close"]
    assert short.rules == {"C1": 1, "C3": 4}
    assert names(net, short.airways) == ["A-AS", "A-AW", "A-B", "B-BE", "B-BN"]
    assert sorted(net.node_ids[v] for v in short.nodes) == ["A", "B"]
    assert acute.rules == {"C1": 2}
    assert names(net, acute.airways) == ["F-FE", "F-FT"]
    assert [net.node_ids[v] for v in acute.acute_nodes] == ["F"]
    assert close.rules == {"C2": 2, "C3": 4, "P2": 1}
    assert names(net, close.airways) == ["P1-P2", "Q1-Q2"]
    assert sorted(net.node_ids[v] for v in close.nodes) == ["P1", "P2", "Q1", "Q2"]
    # one cause per violation, in the violations' order
    assert len(allows.causes) == len(result.violations)
    assert dict(zip((v.label for v in result.violations), allows.causes))["C1[airway F-FE]"] == "acute_fork"
    assert allows.node_cause[net.index["F"]] == "acute_fork"
    by_name = {net.airway_name(e): c for e, c in enumerate(allows.airway_cause)}
    assert by_name["A-B"] == "short_block" and by_name["F-FT"] == "acute_fork" and by_name["Q1-Q2"] == "too_close"
    assert by_name["F-FW"] == ""  # the 400 m west arm of F fails nothing


def test_widths_by_hand(result):
    """Capacity: the parallel streets host r_AW while 20 > r_a + hypot(h_AW, 2 r_AW + r_IS) (P2, their
    tightest rule); the whole network is bound by C1 on the 30 m block A-B."""
    allows = city_allows(result)
    w = allows.widths
    net = result.design.network
    e_pq = [e for e in range(net.n_airways) if net.airway_name(e) == "P1-P2"][0]
    assert w.per_airway[e_pq] == pytest.approx((math.sqrt(17**2 - 9**2) - 3.001) / 2, abs=1e-6)

    def c1_slack(r):  # 30 - (2 r_IT(r) + r_a) at the right-angle T junctions A, B
        wr = r + 3.001 / 2
        A = 3 + math.hypot(9, 2 * r + 3.001)
        return 30 - 2 * (math.hypot(wr, A / (2 * math.sin(math.radians(45)))) + 0.001) - 3

    r_star = brentq(c1_slack, 0.0, 9.0, xtol=1e-12)
    assert w.per_airway[0] == pytest.approx(r_star, abs=1e-6)  # airway A-B
    assert w.max_r_AW == pytest.approx(r_star - 0.001, abs=1e-6)  # as size --maximize-width reports it
    # shares: at least 50 % / 90 % of the airways host the width, and no larger width is hosted as widely
    for share, value in w.hosted.items():
        assert np.mean(w.per_airway >= value) >= share
        assert np.mean(w.per_airway > value) < share
    assert w.n_hosting_given == 1  # only the 400 m west arm of F hosts r_AW = 9 m


def test_hosted_width_definition():
    per = np.arange(10.0)[::-1]  # 9, 8, ..., 0
    assert hosted_width(per, 0.5) == 5.0  # 5 of 10 airways host 5 m or more; 6 m only 4
    assert hosted_width(per, 0.9) == 1.0
    assert hosted_width(per, 1.0) == 0.0
    assert hosted_width(np.array([3.0]), 0.9) == 3.0


def test_rule_table_covers_every_rule_and_cause():
    from skydesign.rules.catalogue import RULE_TITLES

    assert set(RULE_CAUSES) == set(RULE_TITLES)
    assert set(RULE_CAUSES.values()) <= set(CAUSES)
    assert RULE_CAUSES["C1"] == "short_block" and RULE_CAUSES["P3"] == "acute_fork" and RULE_CAUSES["P2"] == "too_close"


def test_exact_sizing_causes_from_the_two_volumes():
    result = size(three_obstacles(), Params(), method="exact")
    causes = dict(zip((v.label for v in result.violations), city_allows(result).causes))
    assert causes["X[intersection A | intersection B]"] == "short_block"  # the two ends of one block
    assert causes["X[carriageway F>FT | carriageway FE>F]"] == "acute_fork"  # two airways that meet
    assert causes["X[intersection P1 | intersection Q1]"] == "too_close"
    assert {c for label, c in causes.items() if "P2>P1" in label} == {"too_close"}


def test_text_json_and_report_say_the_same(result):
    allows = city_allows(result)
    text = "\n".join(summary_lines(allows))
    assert "what the city allows: the widest carriageway the whole network hosts is r_AW = 4.1 m" in text
    assert "fork too acute: 2 violation(s) (C1 2); 2 airway(s), 1 junction(s); sharpest fork 20° at node F" in text
    assert "block too short for two intersections: 5 violation(s) (C1 1, C3 4)" in text
    assert "parallel streets too close: 7 violation(s) (C2 2, C3 4, P2 1)" in text
    block = size_json(result)["city_allows"]
    assert sum(c["violations"] for c in block["causes"]) == len(result.violations)
    assert [c["cause"] for c in block["causes"]] == ["acute_fork", "short_block", "too_close"]
    assert block["causes"][0]["acute_junctions"] == [{"id": "F", "min_angle_deg": pytest.approx(20.0, abs=1e-6)}]
    assert block["widths"]["r_AW_hosted_by_90pct"] == pytest.approx(allows.widths.hosted[0.9], abs=1e-6)
    html = render_sizing_html(result)
    assert '<section id="city-allows">' in html
    for cause, n in (("acute_fork", 2), ("short_block", 5), ("too_close", 7)):
        assert re.search(rf'data-key="cause-{cause}-violations">{n}<', html)
    assert re.search(r'data-key="allows-max-r_AW">4\.100<', html)
    svg = html[html.index('<figure id="obstacle-map">'):]
    svg = svg[:svg.index("</figure>")]
    assert svg.count("<circle") == 2 + 1 + 4  # junctions marked: A, B; F; P1, P2, Q1, Q2
    assert "parallel streets too close (shown on 2 airways, 4 junctions)" in svg


def test_feasible_network_allows_the_given_width():
    from conftest import grid

    result = size(grid(3, 3, 200.0), Params())
    allows = city_allows(result)
    assert result.feasible and not allows.groups and allows.widths is None
    assert summary_lines(allows) == ["  what the city allows: the whole network hosts the given r_AW = 9 m "
                                     "(skydesign size --maximize-width finds the widest)"]
    html = render_sizing_html(result)
    assert "No obstacles: every street and junction hosts the design." in html
    assert '<figure id="obstacle-map">' not in html
    wide = size(grid(3, 3, 200.0), Params(), maximize_width=True)
    w = city_allows(wide).widths
    assert w.max_r_AW == pytest.approx(wide.max_r_AW) and w.n_hosting_given == wide.design.network.n_airways


def test_certificate_causes_of_a_stored_design(result):
    from skydesign.certify import certify

    cert = certify(result.design, "paper")
    allows = certificate_allows(cert)
    assert dict(zip((v.label for v in cert.violations), allows.causes)) == \
        dict(zip((v.label for v in result.violations), city_allows(result).causes))
    assert allows.widths is None


# --------------------------------------------------------------------------- Helsinki
@pytest.fixture(scope="module")
def helsinki_result():
    if not HELSINKI.exists():
        pytest.skip(f"{HELSINKI} not present")
    from skydesign.io import read_graph
    from skydesign.network import build_network
    from skydesign.prepare import prepare

    prepared = prepare(read_graph(HELSINKI))
    net = build_network(prepared.graph)
    return size(net, Params())


def test_helsinki_summary_and_geojson_agree_with_the_violations(helsinki_result):
    from skydesign.export.geojson import sizing_features

    r = helsinki_result
    allows = city_allows(r)
    net = r.design.network
    assert not r.feasible and len(r.violations) > 100  # hundreds, of all three causes
    assert sum(g.n_violations for g in allows.groups) == len(r.violations)
    assert {g.cause for g in allows.groups} == {"acute_fork", "short_block", "too_close"}
    assert allows.widths.max_r_AW == 0.0  # no width fits the whole centre (cases/README.md)
    assert 0 < allows.widths.n_hosting_given < net.n_airways
    fc = sizing_features(r)
    kinds = {}
    for f in fc["features"]:
        kinds.setdefault(f["properties"]["feature"], []).append(f)
    assert len(kinds["violation"]) == len(r.violations)
    assert [f["properties"]["cause"] for f in kinds["violation"]] == list(allows.causes)
    assert len(kinds["intersection"]) == net.n_nodes
    assert len(kinds["airway"]) == net.n_airways
    level = int((~net.vertical).sum())
    assert len(kinds["carriageway"]) + fc["skydesign"]["empty_carriageways"] == 2 * level
    assert all("osmid" in f["properties"] or "source_edges" in f["properties"] for f in kinds["airway"])
    lon = np.array([c[0] for f in kinds["airway"] for c in f["geometry"]["coordinates"]])
    lat = np.array([c[1] for f in kinds["airway"] for c in f["geometry"]["coordinates"]])
    assert 24.9 < lon.min() and lon.max() < 25.0 and 60.15 < lat.min() and lat.max() < 60.18  # central Helsinki
