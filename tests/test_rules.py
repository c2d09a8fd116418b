"""The rule catalogue (skydesign.rules): one record per rule, the tables derived from it, and the
string constants for rules, methods and statuses."""

from __future__ import annotations

import json

import pytest
from conftest import NETWORKS

from skydesign.certify import certify, exact_checks, paper_checks
from skydesign.design import Design
from skydesign.network import from_arrays
from skydesign.params import Params
from skydesign.rules import RULES, Method, RuleCode, Status
from skydesign.rules.catalogue import AIRWAY_RULES, NODE_RULES, RULE_TITLES, SPACING_RULES, painted_elements
from skydesign.rules.codes import Strictness
from skydesign.sizing import least_design
from skydesign.sizing.diagnosis import RULE_CAUSES


def test_constants_are_their_text_in_json_and_formats():
    assert json.dumps({RuleCode.P3: [Method.BOTH, Status.NOT_CERTIFIED]}) == '{"P3": ["both", "not_certified"]}'
    assert f"{RuleCode.C4}|{RuleCode.T:>3}|{Method.EXACT}" == "C4|  T|exact"
    assert RuleCode("X") is RuleCode.X and Method("paper") == "paper" and {"V": 1}[RuleCode.V] == 1


def test_tables_derived_from_the_records_are_the_project_tables():
    # the tables that were written out by hand in each module before there was one catalogue
    assert list(RULE_TITLES) == ["P1", "P2", "P3", "P4", "C1", "C2", "C3", "C4", "T", "V", "X"] == list(RuleCode)
    assert NODE_RULES == ("P3", "C4", "T", "V") and AIRWAY_RULES == ("P1", "P4")
    assert set(SPACING_RULES) == {"C1", "C2", "C3", "P2"}
    assert list(RULE_CAUSES.items()) == [
        ("C1", "short_block"), ("P3", "acute_fork"), ("P4", "acute_fork"), ("P2", "too_close"), ("C2", "too_close"),
        ("C3", "too_close"), ("X", "too_close"), ("P1", "undersized"), ("C4", "undersized"), ("T", "undersized"),
        ("V", "undersized")]
    assert RULES["C4"].reference.startswith("Quan & Li, Proposition 3")


def hub_with_airports() -> Design:
    """A T hub at the origin with a vertical connector down to an airport 60 m below and one up to a
    node 60 m above: every rule has instances (P4 at the bend of the western arm)."""
    net = from_arrays([(0, 0, 0), (200, 0, 0), (0, 200, 0), (-200, 0, 0), (-300, 80, 0), (0, 0, -60), (0, 0, 60)],
                      [(0, 1), (0, 2), (0, 3), (3, 4), (0, 5), (0, 6)])
    design, _, _ = least_design(net, Params(r_t=5.0))
    return design


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_every_check_is_described_by_its_record(method):
    design = hub_with_airports()
    checks = paper_checks(design) if method == "paper" else exact_checks(design)[0]
    assert {c.rule for c in checks} == (set(RuleCode) - {"X"} if method == "paper" else {"P1", "P4", "C4", "T", "V", "X"})
    for check in checks:
        rule = RULES[check.rule]
        assert check.quantity in rule.quantities
        if rule.strictness == Strictness.STRICT:
            assert check.strict.all(), check.rule
        elif rule.strictness == Strictness.AT_LEAST:
            assert not check.strict.any(), check.rule


def test_violations_name_their_elements_by_index_and_paint_by_rule():
    # the 4° fork of the "acute" star: P3 at the hub (a node rule: the map paints the node only)
    design, _, _ = least_design(NETWORKS["acute"](), Params())
    shrunk = Design(design.network, design.params, design.r_IS, design.r_IT * 0.5, design.h_IT, design.r_AW)
    v = next(v for v in certify(shrunk, "paper").violations if v.rule == "P3")
    assert v.nodes == (0,) and len(v.airways) == 2 and v.volumes == ()
    assert v.where(design.network) == {"node": "0", "airways": [design.network.airway_ids(e) for e in v.airways]}
    assert painted_elements(v) == ([0], [])
    assert v.to_dict(design.network)["where"]["node"] == "0"
    assert len(set(v.airways)) == 2
