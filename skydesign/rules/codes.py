"""The names of rules, methods and statuses: string constants (`str` subclasses, so they compare,
hash, format and serialise to JSON as their text)."""

from __future__ import annotations

import enum


class StrConstant(str, enum.Enum):
    """A string constant: ``Method.PAPER == "paper"``, ``f"{Method.PAPER}" == "paper"``
    (`enum.StrEnum` from Python 3.11, written out for 3.10)."""

    def __str__(self) -> str:
        return str.__str__(self)

    def __format__(self, spec: str) -> str:
        return str.__format__(str(self), spec)


class RuleCode(StrConstant):
    """The code of each rule (`skydesign.rules.catalogue.RULES` describes them)."""

    P1 = "P1"
    P2 = "P2"
    P3 = "P3"
    P4 = "P4"
    C1 = "C1"
    C2 = "C2"
    C3 = "C3"
    C4 = "C4"
    T = "T"
    V = "V"
    X = "X"


class Method(StrConstant):
    """How a design is judged: the paper's sufficient conditions, the exact clearance, or both
    (exact decides, paper reported)."""

    PAPER = "paper"
    EXACT = "exact"
    BOTH = "both"


class Status(StrConstant):
    """The verdict of a certificate (``certified``, ``not_certified``) and of sizing (``feasible``,
    ``infeasible``)."""

    CERTIFIED = "certified"
    NOT_CERTIFIED = "not_certified"
    FEASIBLE = "feasible"
    INFEASIBLE = "infeasible"


class Strictness(StrConstant):
    """How ``actual`` must compare with ``required``: ``>``, ``>=``, or per instance (rule V)."""

    STRICT = ">"
    AT_LEAST = ">="
    MIXED = "> or >="
