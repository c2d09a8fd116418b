"""Street names beside violations (skydesign.prepare.places) and the prepare settings size advises (obstacles).

Hand-built street graphs: every expected name and number is read off the drawing in the docstring.
"""

from __future__ import annotations

import json

import networkx as nx
import pytest

from skydesign.rules.check import Violation, VolumeRef
from skydesign.network import build_network
from skydesign.params import Params
from skydesign.pipeline import size_json
from skydesign.prepare.places import places
from skydesign.prepare import prepare
from skydesign.sizing import size
from skydesign.sizing.diagnosis import city_allows, prepare_advice, summary_lines


def named_street() -> nx.Graph:
    """Main street A (0, 0) - B (100, 5) - C (200, 0) (B a bend), West street crossing at A,
    East street crossing at C, and a dead end Stub from C east to D (300, 0)."""
    G = nx.Graph()
    for n, (x, y) in {"A": (0, 0), "B": (100, 5), "C": (200, 0), "D": (300, 0), "AN": (0, 150), "AS": (0, -150),
                      "CN": (200, 150), "CS": (200, -150)}.items():
        G.add_node(n, x=float(x), y=float(y))
    G.add_edge("A", "B", name="Main")
    G.add_edge("B", "C", name="Main")
    G.add_edge("C", "D", name="Stub")
    for a, b, name in (("A", "AN", "West"), ("A", "AS", "West"), ("C", "CN", "East"), ("C", "CS", "East")):
        G.add_edge(a, b, name=name)
    return G


def test_airway_and_node_places_name_the_street_and_its_cross_streets():
    net = build_network(named_street())
    pl = places(net)
    e = {tuple(sorted(net.airway_ids(i))): i for i in range(net.n_airways)}
    assert pl.airway[e[("A", "B")]] == "Main between West and East"  # through the bend B to C
    assert pl.airway[e[("B", "C")]] == "Main between West and East"
    assert pl.airway[e[("C", "D")]] == "Stub at East"  # D is a dead end
    assert pl.node[net.index["C"]] == "at East, Main and Stub"
    assert pl.node[net.index["B"]] == "at Main"
    def violation(**place):
        return Violation("C3", "C3[...]", 3.0, 1.0, "clearance", "", "", **place)

    assert pl.of(violation()) == ""  # a violation that names no element
    assert pl.of(violation(nodes=(net.index["A"],), airways=(e[("A", "B")],))) == "at Main and West / Main between West and East"
    # rule X: the places of its two volumes' owners, the same street once
    side = 0 if net.node_ids[net.edges[e[("B", "C")], 0]] == "B" else 1
    cw = VolumeRef(-1, e[("B", "C")], side)
    assert pl.of(violation(volumes=(VolumeRef(net.index["C"], -1, -1), cw))) == "at East, Main and Stub / Main between West and East"
    assert pl.of(violation(volumes=(cw, VolumeRef(-1, e[("A", "B")], 1 - side)))) == "Main between West and East"
    unnamed = nx.relabel_nodes(named_street(), str)
    for _, _, d in unnamed.edges(data=True):
        d.pop("name")
    assert set(places(build_network(unnamed)).airway) == {""}


def two_crossroads(block_m: float = 40.0) -> nx.Graph:
    """Two crossroads H1 (0, 0) and H2 (block_m, 0) on "Katu", each with two 200 m arms north and
    south ("Pohjoinen", "Etelä" at H1; "Itä", "Länsi" at H2) and one 200 m arm along Katu outward.

    At the paper's values a four-way junction needs r_IT = sqrt(10.5^2 + (25.85 / (2 sin 45°))^2)
    = 21.08 m, so a 40 m block between two fails C1 (needs 2 x 21.08 + 3 = 45.2 m) but is longer
    than prepare's default shortest airway (36.3 m)."""
    G = nx.Graph()
    pts = {"H1": (0, 0), "H2": (block_m, 0), "W": (-200, 0), "E": (block_m + 200, 0), "N1": (0, 200), "S1": (0, -200),
           "N2": (block_m, 200), "S2": (block_m, -200)}
    for n, (x, y) in pts.items():
        G.add_node(n, x=float(x), y=float(y))
    for a, b, name in (("H1", "H2", "Katu"), ("W", "H1", "Katu"), ("H2", "E", "Katu"), ("H1", "N1", "Pohjoinen"),
                       ("H1", "S1", "Etelä"), ("H2", "N2", "Itä"), ("H2", "S2", "Länsi")):
        G.add_edge(a, b, name=name)
    return G


def test_size_advises_the_prepare_setting_that_merges_a_short_block_and_following_it_removes_the_failure():
    prepared = prepare(two_crossroads())
    result = size(build_network(prepared.graph), Params())
    assert not result.feasible
    c1 = [v for v in result.violations if v.rule == "C1"]
    assert len(c1) == 1 and c1[0].required == pytest.approx(2 * 21.08 + 3, abs=0.01)
    allows = city_allows(result)
    advice = [a for a in prepare_advice(allows) if a.flag == "--min-airway"]
    assert [(a.value_m, a.n, a.k) for a in advice] == [(41.0, 1, 1)]
    assert advice[0].now_m == pytest.approx(36.302, abs=1e-3)
    text = "\n".join(summary_lines(allows))
    assert "prepare: skydesign prepare --min-airway 41 (now 36.3 m) merges the two ends of 1 of these 1 blocks" in text
    data = size_json(result)
    c1_json = next(v for v in data["violations"] if v["rule"] == "C1")
    assert c1_json["place"] == "Katu between Etelä and Itä"
    cause = next(c for c in data["city_allows"]["causes"] if c["prepare_advice"])
    assert cause["prepare_advice"][0]["flag"] == "--min-airway" and data["city_allows"]["prepared"] is True
    # re-prepared as advised: the two crossroads are one intersection and no C1 failure is left
    again = prepare(two_crossroads(), min_airway_m=41.0)
    net = build_network(again.graph)
    hubs = [n for n, d in again.graph.nodes(data=True) if sorted(json.loads(d["source_nodes"])) == ["H1", "H2"]]
    assert len(hubs) == 1 and net.degree[net.index[hubs[0]]] == 6
    assert not [v for v in size(net, Params()).violations if v.rule == "C1"]


def test_a_network_not_made_by_prepare_gets_no_prepare_advice():
    result = size(build_network(two_crossroads()), Params())
    assert not result.feasible and prepare_advice(city_allows(result)) == ()
    assert "prepare:" not in "\n".join(summary_lines(city_allows(result)))


def test_report_geojson_and_city_json_name_the_street_beside_the_violation():
    """The C1 failure of the prepared two crossroads: "Katu between Etelä and Itä" (the block's street
    between the first cross street at each end) beside it in the HTML tables, the GeoJSON and the
    "what the city allows" JSON, with its ids kept."""
    from skydesign.export.geojson import sizing_geojson_text
    from skydesign.report import render_sizing_html

    result = size(build_network(prepare(two_crossroads()).graph), Params())
    c1 = next(v for v in result.violations if v.rule == "C1")
    place = "Katu between Etelä and Itä"
    html = render_sizing_html(result, now="2024-01-01T00:00:00Z")
    table = html[html.index('id="violations-table"'):]
    row = next(r for r in table[:table.index("</table>")].split("</tr>") if "<span class=\"rule\">C1</span>" in r)
    ids = c1.label[c1.label.index("[") + 1:-1]
    assert f'<td class="place">{ids}<span class="sub" data-name="street">{place}</span></td>' in row
    causes = html[html.index('id="causes-table"'):]
    causes = causes[:causes.index("</table>")]
    assert f'{c1.label}<span class="sub">{place}: ' in causes  # the short block is the worst of its cause
    cause = next(c for c in size_json(result)["city_allows"]["causes"] if c["worst"]["label"] == c1.label)
    assert cause["worst"]["place"] == place
    features = json.loads(sizing_geojson_text(result, crs="input"))["features"]
    found = [f["properties"] for f in features if f["properties"]["feature"] == "violation" and f["properties"]["label"] == c1.label]
    assert [p["place"] for p in found] == [place]
