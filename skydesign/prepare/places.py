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

#: Names shown at a junction, at most.
MAX_NAMES = 3


@dataclass(frozen=True, eq=False)
class Places:
    """Per airway and per node of one network, a description in street names ('' if unnamed)."""

    airway: tuple
    node: tuple

    def of(self, violation) -> str:
        """The place of a `skydesign.rules.check.Violation`: its nodes, airways and volumes' owners."""
        return self.at(violation.nodes, violation.airways, violation.volumes)

    def at(self, nodes=(), airways=(), volumes=()) -> str:
        """The place of node and airway indices and `skydesign.rules.check.VolumeRef` volumes (their
        owners), each street description once, joined by ``" / "``."""
        out = [self.node[v] for v in nodes] + [self.airway[e] for e in airways]
        out += [self.node[x.node] if x.airway < 0 else self.airway[x.airway] for x in volumes]
        return " / ".join(dict.fromkeys(p for p in out if p))


def labelled(label: str, place: str) -> str:
    """``label (place)``, or the label alone for a network without street names."""
    return f"{label} ({place})" if place else label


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
        return Places(airway=("",) * m, node=("",) * n)
    # imported here: scipy's sparse graphs are 0.1 s of imports that a network without street names never needs
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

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
    return Places(airway=tuple(airway_place), node=tuple(node_place))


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
