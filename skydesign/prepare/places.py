"""Where a violation is, in street names: "Mannerheimintie between Kaivokatu and Postikatu".

A prepared network (`skydesign.prepare`) keeps the street names on its airways (edge attribute
``name``, several joined by ``"; "``). A street runs through the connections whose two airways
carry its name; it ends at a node where it meets other streets, or at a dead end. An airway's
place is its street between the streets at the two ends of that run; a node's place is the
streets that meet there. A network without names has no places (empty strings).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

#: Names shown at a junction, at most.
MAX_NAMES = 3


@dataclass(frozen=True, eq=False)
class Places:
    """Per airway and per node of one network, a description in street names ('' if unnamed)."""

    airway: tuple
    node: tuple
    pairs: dict

    def of(self, where: dict) -> str:
        """The place of a violation's ``where`` (node ids, airways as id pairs, exact volumes)."""
        out: list[str] = []
        where = where or {}
        if "node" in where:
            out.append(self._node(where["node"]))
        out += [self._node(n) for n in where.get("nodes", ())]
        if "airway" in where:
            out.append(self._airway(where["airway"]))
        out += [self._airway(ab) for ab in where.get("airways", ())]
        for vol in where.get("volumes", ()):
            if "intersection" in vol:
                out.append(self._node(vol["intersection"]))
            for key in ("carriageway", "connector"):
                if key in vol:
                    out.append(self._airway(vol[key]))
        return " / ".join(dict.fromkeys(p for p in out if p))

    def _node(self, node_id) -> str:
        i = self.pairs.get(("node", str(node_id)))
        return self.node[i] if i is not None else ""

    def _airway(self, ab) -> str:
        if not ab or len(ab) != 2:
            return ""
        e = self.pairs.get(tuple(sorted(map(str, ab))))
        return self.airway[e] if e is not None else ""


def _names(value: str) -> list[str]:
    return [x.strip() for x in (value or "").split(";") if x.strip()]


#: The places of each network alive, computed once (text, JSON and the city summary each ask).
_COMPUTED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def places(network) -> Places:
    """The `Places` of a `skydesign.network.Network` (its airways' ``name`` attributes)."""
    found = _COMPUTED.get(network)
    if found is None:
        found = _COMPUTED[network] = _street_places(network)
    return found


def _street_places(network) -> Places:
    from skydesign.sizing.diagnosis import airway_attribute

    m, n = network.n_airways, network.n_nodes
    names = [_names(x) for x in airway_attribute(network, "name")]
    if not any(names):
        return Places(airway=("",) * m, node=("",) * n, pairs={})
    street = [x[0] if x else "" for x in names]
    he = network.half_edges
    at_node: list[list[int]] = [he.airway[he.start[v]:he.start[v + 1]].tolist() for v in range(n)]
    # a street runs on through a connection whose two airways carry one name
    through = [v for v in range(n) if len(at_node[v]) == 2 and street[at_node[v][0]] and
               street[at_node[v][0]] == street[at_node[v][1]]]
    j = np.array([at_node[v][0] for v in through], dtype=np.int64)
    k = np.array([at_node[v][1] for v in through], dtype=np.int64)
    _, run = connected_components(coo_matrix((np.ones(len(j)), (j, k)), shape=(m, m)), directed=False)
    passing = np.zeros(n, dtype=bool)
    passing[through] = True
    ends: dict = {}
    for e, (u, v) in enumerate(network.edges):
        for x in (int(u), int(v)):
            if not passing[x]:
                ends.setdefault(int(run[e]), []).append(x)
    node_names = [sorted({s for e in at_node[v] for s in names[e]}) for v in range(n)]
    airway_place = []
    for e in range(m):
        s = street[e]
        if not s:
            airway_place.append("")
            continue
        airway_place.append(_between(s, [[x for x in node_names[v] if x != s] for v in dict.fromkeys(ends.get(int(run[e]), []))]))
    node_place = [_junction(x) for x in node_names]
    ids = [str(x) for x in network.node_ids]
    pairs: dict = {tuple(sorted((ids[u], ids[v]))): e for e, (u, v) in enumerate(network.edges)}
    pairs.update({("node", nid): i for i, nid in enumerate(ids)})
    return Places(airway=tuple(airway_place), node=tuple(node_place), pairs=pairs)


def _between(street: str, others: list) -> str:
    """``S between A and B`` from the other streets at the two ends of its run (``S at A`` where
    only one end meets another street, or both meet only the same one)."""
    named = [o for o in others if o]
    if not named:
        return street
    first = named[0][0]
    second = next((x for o in named[1:] for x in o if x != first), "")
    return f"{street} between {first} and {second}" if second else f"{street} at {first}"


def _junction(names: list) -> str:
    """``at A``, ``at A and B``, ``at A, B and C``, ``at A, B, C and 2 more`` ('' without names)."""
    if len(names) <= 1:
        return f"at {names[0]}" if names else ""
    shown = names[:MAX_NAMES]
    rest = len(names) - len(shown)
    if rest:
        return "at " + ", ".join(shown) + f" and {rest} more"
    return "at " + ", ".join(shown[:-1]) + " and " + shown[-1]
