"""What a check returns and what a failure of it is: `Check` (every instance of one rule, as arrays)
and `Violation` (one failed instance, its place as indices), and which failures are listed."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from skydesign.rules.codes import RuleCode
from skydesign.rules.names import volume_where

#: At most this many violations of one rule are listed per node, airway or volume (the worst ones) ...
MAX_PER_ELEMENT = 3
#: ... and at most this many of one rule in all; every failure is counted (``n_failed``).
MAX_PER_RULE = 1000


@dataclass(frozen=True, init=False)
class Check:
    """All instances of one condition.

    ``quantity`` names what ``actual`` and ``required`` measure (``r_IT``, ``r_IS``, ``length``,
    ``distance``, ``clearance``). ``node``/``node2`` and ``airway``/``airway2`` are indices (-1 = none;
    ``node2`` and ``airway2`` default to none). ``strict`` is one flag for every instance or one per
    instance.
    """

    rule: RuleCode
    quantity: str
    required: np.ndarray
    actual: np.ndarray
    strict: np.ndarray
    node: np.ndarray
    airway: np.ndarray
    node2: np.ndarray
    airway2: np.ndarray

    def __init__(self, rule: RuleCode, quantity: str, required: np.ndarray, actual: np.ndarray,
                 strict: bool | np.ndarray, node: np.ndarray, airway: np.ndarray,
                 node2: np.ndarray | None = None, airway2: np.ndarray | None = None):
        k = len(required)
        values = {
            "rule": rule, "quantity": quantity, "required": required, "actual": actual,
            "strict": np.broadcast_to(np.asarray(strict, dtype=bool), (k,)), "node": node, "airway": airway,
            "node2": no_index(k) if node2 is None else node2, "airway2": no_index(k) if airway2 is None else airway2,
        }
        for name, value in values.items():
            object.__setattr__(self, name, value)

    def __len__(self) -> int:
        return len(self.required)

    @property
    def passed(self) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return np.where(self.strict, self.actual > self.required, self.actual >= self.required)

    @property
    def shortfall(self) -> np.ndarray:
        """required − actual (positive where the check fails)."""
        return self.required - self.actual


def no_index(k: int) -> np.ndarray:
    """``k`` indices that name nothing (-1)."""
    return np.full(k, -1, dtype=np.int64)


class VolumeRef(NamedTuple):
    """One volume of rule X: an intersection (``node``; ``airway`` = -1), a vertical connector
    (``airway``; ``side`` = -1) or a carriageway (``airway``; ``side`` 0 runs u>v, 1 runs v>u)."""

    node: int
    airway: int
    side: int


@dataclass(frozen=True)
class Violation:
    """One failed check instance: rule, stable label, place, required vs actual (metres), and a fix.

    The place is indices: ``nodes`` and ``airways`` the instance names (rule X: none), ``volumes``
    the two volumes of rule X. `where` writes them as ids.
    """

    rule: RuleCode
    label: str
    required: float | None
    actual: float | None
    quantity: str
    message: str
    fix: str
    nodes: tuple[int, ...] = ()
    airways: tuple[int, ...] = ()
    volumes: tuple[VolumeRef, ...] = ()

    @property
    def shortfall(self) -> float:
        if self.required is None or self.actual is None:
            return math.inf
        return self.required - self.actual

    def elements(self) -> tuple[list[int], list[int]]:
        """Every node and airway index the violation names, its volumes' owners included."""
        nodes = list(self.nodes) + [x.node for x in self.volumes if x.airway < 0]
        airways = list(self.airways) + [x.airway for x in self.volumes if x.airway >= 0]
        return nodes, airways

    def where(self, net) -> dict:
        """The place in ids: ``node``/``nodes``, ``airway``/``airways`` (id pairs), or ``volumes``."""
        if self.volumes:
            return {"volumes": [volume_where(net, x) for x in self.volumes]}
        out: dict = {}
        if len(self.nodes) == 1:
            out["node"] = net.node_ids[self.nodes[0]]
        elif self.nodes:
            out["nodes"] = [net.node_ids[v] for v in self.nodes]
        if len(self.airways) == 1:
            out["airway"] = net.airway_ids(self.airways[0])
        elif self.airways:
            out["airways"] = [net.airway_ids(e) for e in self.airways]
        return out

    def to_dict(self, net) -> dict:
        """The JSON form, ids from network ``net``."""
        return {
            "rule": self.rule,
            "label": self.label,
            "where": self.where(net),
            "required": self.required,
            "actual": self.actual,
            "quantity": self.quantity,
            "message": self.message,
            "fix": self.fix,
        }


def volume_ref(volumes, k: int) -> VolumeRef:
    """The `VolumeRef` of volume ``k`` of `skydesign.geometry.Volumes`."""
    return VolumeRef(int(volumes.owner_node[k]), int(volumes.owner_airway[k]), int(volumes.side[k]))


def reported(check: Check, per_element: int = MAX_PER_ELEMENT, per_rule: int = MAX_PER_RULE) -> np.ndarray:
    """Indices of the failed instances to list, worst (largest shortfall) first: at most ``per_element``
    for each node, airway or volume they name (in each of their columns), ``per_rule`` in all.

    Ties keep the order of the instances. Computed once per check and limits (a read-only array).
    """
    cache = check.__dict__.setdefault("_reported", {})
    if (per_element, per_rule) not in cache:
        listed = _worst_listed(check, per_element, per_rule)
        listed.setflags(write=False)
        cache[per_element, per_rule] = listed
    return cache[per_element, per_rule]


#: `reported` ranks the first this many failures in order first, and all of them only when fewer
#: than ``per_rule`` of those are listed (whether a failure is listed depends only on those before it).
FIRST_RANKED = 16384


def _worst_listed(check: Check, per_element: int, per_rule: int) -> np.ndarray:
    bad = np.flatnonzero(~check.passed)
    key = -np.nan_to_num(check.shortfall[bad], nan=np.inf)
    columns = [col for col in (check.node, check.node2, check.airway, check.airway2) if (col[bad] >= 0).any()]
    if len(key) > FIRST_RANKED:
        listed = _listed_among(key, bad, columns, _leading(key, FIRST_RANKED), per_element)
        if len(listed) >= per_rule:
            return listed[:per_rule]
    return _listed_among(key, bad, columns, None, per_element)[:per_rule]


def _leading(key: np.ndarray, count: int) -> np.ndarray:
    """Positions, ascending, of the ``count`` entries first in the order of ``key`` (ties by position),
    without sorting."""
    bound = np.partition(key, count - 1)[count - 1]
    below = np.flatnonzero(key < bound)
    at = np.flatnonzero(key == bound)[: count - len(below)]
    return np.sort(np.concatenate([below, at]))


def _listed_among(key: np.ndarray, bad: np.ndarray, columns: list, sel: np.ndarray | None, per_element: int) -> np.ndarray:
    """The instances ``bad[sel]`` (``sel`` ascending, every entry before one of them in order among
    them; None: all) that are among the first ``per_element`` of their element in each column, in
    order of ``key`` (ties by position)."""
    order = np.argsort(key if sel is None else key[sel], kind="stable")
    ranked = bad[order] if sel is None else bad[sel[order]]
    del order
    keep = np.ones(len(ranked), dtype=bool)
    for col in columns:
        group = col[ranked]
        keep &= (group < 0) | (_rank_in_groups(group) < per_element)
    return ranked[keep]


def _rank_in_groups(group: np.ndarray) -> np.ndarray:
    """Per entry, how many entries before it have the same ``group``."""
    by = np.argsort(group, kind="stable")
    sk = group[by]
    rank = np.empty(len(group), dtype=np.int64)
    rank[by] = np.arange(len(group)) - np.searchsorted(sk, sk, side="left")
    return rank
