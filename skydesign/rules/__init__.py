"""The rules a design must meet, as data: `catalogue.RULES` holds one `Rule` record per rule, and the
check functions are grouped by source: `paper` (Propositions 1–4, with C4 as P3's ``r_t`` term),
`added` (C1–C3, T, V) and `exact` (X). `check` holds what a check returns (`Check`) and what a
failure of it is (`Violation`); `codes` the names of rules, methods and statuses."""

from skydesign.rules.catalogue import RULES, Rule
from skydesign.rules.check import Check, Violation, VolumeRef
from skydesign.rules.codes import Method, RuleCode, Status

__all__ = ["RULES", "Check", "Method", "Rule", "RuleCode", "Status", "Violation", "VolumeRef"]
