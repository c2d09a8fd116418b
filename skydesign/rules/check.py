"""What a check returns and what a failure of it is: `Check` (every instance of one rule, as arrays)
and `Violation` (one failed instance, its place as indices), which failures are listed, and a check
built from pieces that keeps only those it can list (`bounded_check`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from skydesign.progress import Every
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

    The arrays hold every instance, unless ``bound`` is given (`bounded_check`): then they hold the
    failed instances `reported` may list (in their order among all instances), ``len`` is the number
    of instances, `n_failed` and `least_actual` are those of every instance, and ``bound`` is
    (instances, failed, least actual, per_element, per_rule, counted_all): the limits up to which
    `reported` is that of every instance, and whether every instance was checked (`counted_all`).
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
    bound: tuple | None

    def __init__(self, rule: RuleCode, quantity: str, required: np.ndarray, actual: np.ndarray,
                 strict: bool | np.ndarray, node: np.ndarray, airway: np.ndarray,
                 node2: np.ndarray | None = None, airway2: np.ndarray | None = None, bound: tuple | None = None):
        k = len(required)
        values = {
            "rule": rule, "quantity": quantity, "required": required, "actual": actual,
            "strict": np.broadcast_to(np.asarray(strict, dtype=bool), (k,)), "node": node, "airway": airway,
            "node2": no_index(k) if node2 is None else node2, "airway2": no_index(k) if airway2 is None else airway2,
            "bound": bound,
        }
        for name, value in values.items():
            object.__setattr__(self, name, value)

    def __len__(self) -> int:
        """How many instances the check has (a bounded check holds fewer rows)."""
        return len(self.required) if self.bound is None else self.bound[0]

    @property
    def complete(self) -> bool:
        """The arrays hold every instance."""
        return self.bound is None

    @property
    def counted_all(self) -> bool:
        """Every instance was checked. When not (`bounded_check` stopped after `MAX_FAILED` failures),
        ``len``, `n_failed` and `least_actual` are those of the instances checked: the first two are
        lower bounds of the whole check's, the third an upper bound, and `reported` lists the worst
        failures among them."""
        return self.bound is None or self.bound[5]

    @property
    def n_failed(self) -> int:
        """How many instances fail."""
        return int((~self.passed).sum()) if self.bound is None else self.bound[1]

    @property
    def least_actual(self) -> float | None:
        """The least ``actual`` over every instance (NaN if one is NaN; None without instances)."""
        if self.bound is not None:
            return self.bound[2]
        return float(self.actual.min()) if len(self.actual) else None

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
    A bounded check (`bounded_check`) answers up to the limits it was built for.
    """
    if check.bound is not None and (per_element > check.bound[3] or per_rule > check.bound[4]):
        raise ValueError(f"{check.rule}: built to list {check.bound[3]} per element and {check.bound[4]} in all, "
                         f"not {per_element} and {per_rule}")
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
    """Per entry, how many entries before it have the same ``group``.

    The entries in order of (group, position): one sort of distinct integer keys where they fit in
    int64 (faster than a stable sort of the groups), then each run of a group counted from its start.
    """
    k = len(group)
    pos = np.arange(k)
    if not k:
        return pos
    lo = int(group.min())
    if (int(group.max()) - lo + 1) * k < 2**62:
        by = np.argsort((group.astype(np.int64) - lo) * k + pos)
    else:
        by = np.argsort(group, kind="stable")
    sk = group[by]
    new = np.ones(k, dtype=bool)
    np.not_equal(sk[1:], sk[:-1], out=new[1:])
    rank = np.empty(k, dtype=np.int64)
    rank[by] = pos - np.maximum.accumulate(np.where(new, pos, 0))
    return rank


# --------------------------------------------------------------------------- checks built in pieces
#: `bounded_check` keeps every row of a check of at most this many instances ...
FULL_ROWS = 1 << 16
#: ... and checks no further piece once this many have failed (2,097,152: about a second of one rule's
#: pairs; past it a count tells nothing more, and a crowded place can fail a check n² times).
MAX_FAILED = 1 << 21

_ROWS = ("required", "actual", "strict", "node", "airway", "node2", "airway2")


def bounded_check(pieces: Iterable[Check], full_rows: int | None = None, per_element: int = MAX_PER_ELEMENT,
                  per_rule: int = MAX_PER_RULE, progress: Callable[[str], None] | None = None,
                  max_failed: int | None = None) -> Check:
    """One check from consecutive pieces of it (one at least; their instances, in order, are the check's).

    While they hold at most ``full_rows`` (default `FULL_ROWS`) instances, every row (their concatenation). Beyond, a bounded
    check (`Check`): the counts of every instance, and the failed instances `reported` may list up to
    ``per_element`` and ``per_rule`` (`listable`), reduced after each piece, so that it holds
    O(elements + piece) rows however many instances fail. Time is that of the pieces plus a sort of the
    rows held at each piece. Once ``max_failed`` (default `MAX_FAILED`) instances have failed and a
    piece is left, the pieces left are not checked: the counts are then those of the instances before
    (`Check.counted_all` is False), so that the time stays bounded however many fail.
    ``progress(message)``, when given, hears the counts so far before a piece when one is due
    (`skydesign.progress.Every`).
    """
    full_rows = FULL_ROWS if full_rows is None else full_rows
    max_failed = MAX_FAILED if max_failed is None else max_failed
    held, bounded, counted_all = None, False, True
    instances, failed, least = 0, 0, []
    clock = Every()
    for piece in pieces:
        if held is not None and failed >= max_failed:
            counted_all = False
            break
        if progress is not None and clock.due():
            progress(f"{piece.rule}: {instances:,} instances checked so far, {failed:,} failed")
        instances += len(piece)
        failed += piece.n_failed
        if len(piece):
            least.append(piece.actual.min())
        if bounded:
            piece = _rows(piece, ~piece.passed)
        held = piece if held is None else _joined(held, piece)
        if instances > full_rows:
            if not bounded:
                held, bounded = _rows(held, ~held.passed), True
            held = _reduced(held, (instances, failed, float(np.min(least)), per_element, per_rule, True))
    if held is None:
        raise ValueError("bounded_check needs one piece at least")
    if not counted_all:
        held = _reduced(held if bounded else _rows(held, ~held.passed),
                        (instances, failed, float(np.min(least)) if least else None, per_element, per_rule, False))
    return held


def _reduced(failures: Check, bound: tuple) -> Check:
    """The bounded check ``bound`` (as `Check.bound`) of the rows of ``failures`` (failed rows only)
    that `reported` may list up to its limits (`listable`). The rows of a check reduced so already
    are kept whole."""
    keep = listable(failures, bound[3], bound[4])
    return _made(failures, {name: getattr(failures, name)[keep] for name in _ROWS}, bound)


def _joined(a: Check, b: Check) -> Check:
    """The rows of ``a`` then those of ``b``."""
    return _made(a, {name: np.concatenate([getattr(a, name), getattr(b, name)]) for name in _ROWS})


def _rows(check: Check, keep: np.ndarray) -> Check:
    """The rows ``keep`` (a mask) of ``check``, in order."""
    return _made(check, {name: getattr(check, name)[keep] for name in _ROWS})


def _made(check: Check, rows: dict, bound: tuple | None = None) -> Check:
    """A check of ``check``'s rule and quantity with the arrays ``rows`` (by field name)."""
    return Check(check.rule, check.quantity, rows["required"], rows["actual"], rows["strict"], rows["node"], rows["airway"],
                 node2=rows["node2"], airway2=rows["airway2"], bound=bound)


def listable(check: Check, per_element: int, per_rule: int) -> np.ndarray:
    """Mask of the failed rows ``reported(check, per_element, per_rule)`` of a check holding these rows
    and more after them may list, and of those that decide it: in the order `reported` ranks them, the
    first ``per_element`` of each element in each column, and the first ``per_rule`` of those that
    name no element.

    Whether a failure is listed depends only on the failures ranked before it, and in a column only on
    the first ``per_element`` of its element there; so `reported` of the rows kept is that of all of
    them, and keeping these after each piece of a check gives those of the whole check.
    """
    bad = ~check.passed
    key = np.where(bad, -np.nan_to_num(check.shortfall, nan=np.inf), np.inf)
    order = np.argsort(key, kind="stable")
    order = order[bad[order]]
    keep = np.zeros(len(key), dtype=bool)
    unnamed = np.ones(len(order), dtype=bool)
    for col in (check.node, check.node2, check.airway, check.airway2):
        group = col[order]
        named = group >= 0
        if named.any():
            keep[order[named & (_rank_in_groups(group) < per_element)]] = True
            unnamed &= ~named
    keep[order[unnamed][:per_rule]] = True
    return keep
