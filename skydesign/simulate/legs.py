"""Legs: the pieces of volume a UAV flies through, one after another, and where each one ends.

A route (node sequence) becomes a sequence of legs:

* an **airway leg** per airway: the carriageway of the direction of travel (on the keep side of the
  direction: left with clockwise rotation, right with counter-clockwise; lateral offsets
  ``[r_IS/2, r_IS/2 + r_AW]``, height ``h_AW``), ending at its finishing line; in waypoint mode, a
  chain of legs on that carriageway, one per waypoint along the lane centre;
* a **transit leg** per node passed, by the kind of node and the hub mode:

  - *strip chord* (connections, and hubs in ``direct`` mode): the straight chord joining the ends of
    the isolation strips on the cylinder wall (Prop. 4), left curb on that chord, right curb on the
    parallel line through the outer carriageway edges (cut so that it stays in the cylinder). A
    chord that leaves heading into its next airway's isolation strip finishes ``handoff_lead_m``
    early (`LegBuilder`), so that a UAV hands off with its filtered position already in its next
    lane, where that lane's curb holds it;
  - *ring* (hubs in ``rotary`` mode): the annulus between an island of radius ``r_in`` (the largest
    carriageway-centre offset ``r_IS/2 + r_AW/2`` of the hub's airways) and the cylinder, travelled
    in the rotation's sense; it is left when the UAV is at the mouth of its next carriageway (ahead
    of the node along that airway, lateral offset between ``r_IS/2`` and the carriageway centre);
  - *merge chord* (any transit involving a vertical connector): a straight chord from the end of the
    inbound carriageway to the start of the outbound one, kept in the cylinder by its wall. It has
    no curbs and may cross the node's other transits: no condition of the paper or of skydesign
    separates the transits of such a node from each other (only from other volumes).

Straight legs are described by a frame (origin ``A``, direction ``t``, right normal ``n``, third axis
``b``), the finishing line ``s_end`` along ``t``, and walls on ``n`` and ``b``; rings by their centre,
radii and exit test. Vertical connectors carry their carriageways on either side of the x axis
through the connector (up traffic at +x, down traffic at -x, counter-clockwise; mirrored clockwise).
Each leg also names the carriageways it comes from and goes to (``cw_in``, ``cw_out``; ``cw = 2 e +
d`` for airway ``e`` travelled in direction ``d``) and whether the geometry separates it from the
opposite direction (``opposed``: airway legs, and chords at connections by Proposition 4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skydesign.design import Design
from skydesign.geometry import ranges
from skydesign.network import CONNECTION

STRAIGHT, RING = 0, 1
#: Mode codes recorded per UAV and sample.
MODE_NAMES = ("waiting", "highway", "transit", "rotary", "arrived", "waypoint")
WAITING, HIGHWAY, TRANSIT, ROTARY, ARRIVED, WAYPOINT = range(6)

EZ = np.array([0.0, 0.0, 1.0])
EX = np.array([1.0, 0.0, 0.0])


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of two 3-vectors, bit for bit (the same products and differences, each rounded),
    without its array set-up: a leg's frame is made of a few of these, thousands of legs a run."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


#: The fields of a leg by type: vectors (3 components), scalars, integers (``C`` is the centre of
#: the leg's node, ``opposed`` 0 or 1).
LEG_VECTORS = ("A", "t", "n", "b", "C", "wp", "exit_t", "exit_n")
LEG_SCALARS = ("lat_lo", "lat_hi", "b_lo", "b_hi", "cyl_R", "s_end", "s_lo", "s_hi", "exit_lo", "exit_hi")
LEG_INTS = ("kind", "cw", "mode", "airway", "airway2", "node", "node2", "cw_in", "cw_out", "opposed")


@dataclass(frozen=True, eq=False)
class LegRows:
    """The fields of many legs (the leg table, or the legs the UAVs in flight fly), stacked by type:
    ``vec`` (8, rows, 3) by `LEG_VECTORS`, ``sca`` (10, rows) by `LEG_SCALARS`, ``ints`` (10, rows)
    by `LEG_INTS`.

    `fields` gives each field as a contiguous view (written through): the sub-step's passes read them
    as separate arrays, each in one stream, and a leg switch copies all of a UAV's fields in three
    assignments instead of one per field.
    """

    vec: np.ndarray
    sca: np.ndarray
    ints: np.ndarray

    def fields(self) -> dict:
        """Every field by name, a view."""
        out = {name: self.vec[k] for k, name in enumerate(LEG_VECTORS)}
        out.update({name: self.sca[k] for k, name in enumerate(LEG_SCALARS)})
        out.update({name: self.ints[k] for k, name in enumerate(LEG_INTS)})
        return out

    def take(self, rows: np.ndarray) -> "LegRows":
        """A copy of the rows ``rows``."""
        return LegRows(np.take(self.vec, rows, axis=1), np.take(self.sca, rows, axis=1),
                       np.take(self.ints, rows, axis=1))

    def put(self, rows: np.ndarray, other: "LegRows", other_rows: np.ndarray) -> None:
        """Overwrite rows ``rows`` with the rows ``other_rows`` of ``other``."""
        self.vec[:, rows] = other.vec[:, other_rows]
        self.sca[:, rows] = other.sca[:, other_rows]
        self.ints[:, rows] = other.ints[:, other_rows]

    def concat(self, other: "LegRows") -> "LegRows":
        return LegRows(np.concatenate([self.vec, other.vec], axis=1), np.concatenate([self.sca, other.sca], axis=1),
                       np.concatenate([self.ints, other.ints], axis=1))

    @classmethod
    def zeros(cls, n: int = 0) -> "LegRows":
        """``n`` rows of zeros (fill them through `fields`)."""
        return cls(np.zeros((len(LEG_VECTORS), n, 3)), np.zeros((len(LEG_SCALARS), n)),
                   np.zeros((len(LEG_INTS), n), dtype=np.int64))


@dataclass(frozen=True, eq=False)
class LegTable:
    """Arrays of every leg used by the traffic, one row per leg (see the module docstring): views of
    ``rows``."""

    kind: np.ndarray
    mode: np.ndarray
    A: np.ndarray
    t: np.ndarray
    n: np.ndarray
    b: np.ndarray
    s_end: np.ndarray
    lat_lo: np.ndarray
    lat_hi: np.ndarray
    b_lo: np.ndarray
    b_hi: np.ndarray
    cyl_R: np.ndarray
    exit_t: np.ndarray
    exit_n: np.ndarray
    exit_lo: np.ndarray
    exit_hi: np.ndarray
    wp: np.ndarray
    cw: np.ndarray
    s_lo: np.ndarray
    s_hi: np.ndarray
    airway: np.ndarray
    airway2: np.ndarray
    node: np.ndarray
    node2: np.ndarray
    cw_in: np.ndarray
    cw_out: np.ndarray
    opposed: np.ndarray
    C: np.ndarray
    rows: LegRows
    label: tuple


class LegBuilder:
    """Builds legs on demand (shared between UAVs) and turns routes into leg sequences."""

    def __init__(self, design: Design, hub_mode: str = "rotary", rotation: str = "cw",
                 waypoint_spacing_m: float | None = None, handoff_lead_m: float = 0.0):
        self.design = design
        #: how far a UAV's filtered position can be ahead of its finishing line when it hands off,
        #: ``v_max (1 / l + dt_sub)`` (`transit_leg`)
        self.handoff_lead_m = handoff_lead_m
        self.net = design.network
        self.hub_mode = hub_mode
        #: +1: counter-clockwise rings, carriageways right of the direction; -1: clockwise, left
        self.hand = 1.0 if rotation == "ccw" else -1.0
        self.waypoint_spacing_m = waypoint_spacing_m
        self.r_a = design.params.r_a
        self.rows: list[dict] = []
        self.keys: dict = {}
        net = self.net
        self.pair_to_airway = {}
        for e, (u, v) in enumerate(net.edges):
            self.pair_to_airway[(int(u), int(v))] = (e, 0)
            self.pair_to_airway[(int(v), int(u))] = (e, 1)
        self._frames: dict = {}
        self._centre = (design.r_IS / 2.0 + design.r_AW / 2.0).tolist()  # `centre_offset` of each airway
        self._ring_inner: dict = {}  # `ring_inner` of each hub

    # ------------------------------------------------------------------ geometry helpers
    def frame(self, e: int, d: int):
        """Start node, end node, origin, t, n, b, length of airway ``e`` travelled in direction ``d``
        (computed once per airway and direction; the arrays are shared, never written to)."""
        key = (e, d)
        if key not in self._frames:
            self._frames[key] = self._frame(e, d)
        return self._frames[key]

    def _frame(self, e: int, d: int):
        net = self.net
        a, z = (int(net.edges[e, 0]), int(net.edges[e, 1])) if d == 0 else (int(net.edges[e, 1]), int(net.edges[e, 0]))
        A = net.xyz[a]
        vec = net.xyz[z] - A
        length = float(np.linalg.norm(vec))
        t = vec / max(length, 1e-12)
        if net.vertical[e]:
            n = self.hand * (EX if d == 0 else -EX)
            b = cross3(t, n)
        else:
            n = self.keep_normal(t)
            b = EZ
        return a, z, A, t, n, b, length

    def keep_normal(self, t: np.ndarray) -> np.ndarray:
        """The horizontal unit normal to ``t`` on the keep side (right counter-clockwise, left clockwise)."""
        n = cross3(t, EZ)
        return self.hand * n / max(float(np.linalg.norm(n)), 1e-12)

    def centre_offset(self, e: int) -> float:
        """Lateral offset of airway ``e``'s carriageway centres from its axis, ``r_IS / 2 + r_AW / 2``."""
        return self._centre[e]

    def ring_inner(self, node: int) -> float:
        """Inner radius of the rotary ring at ``node``: the largest `centre_offset` of its level airways."""
        if node not in self._ring_inner:
            net = self.net
            incident = net.half_edges.airway[net.half_edges.start[node]:net.half_edges.start[node + 1]]
            self._ring_inner[node] = max(self._centre[e] for e in incident.tolist() if not net.vertical[e])
        return self._ring_inner[node]

    def mouth(self, node: int, e: int) -> float:
        """Along-track distance from ``node`` where airway ``e``'s whole cross-section leaves the cylinder."""
        d = self.design
        if self.net.vertical[e]:
            return float(d.h_IT[node] / 2.0)
        return float(np.sqrt(max(d.r_IT[node] ** 2 - d.w[e] ** 2, 0.0)))

    def strip_end(self, node: int, e: int) -> float:
        """Along-track distance from ``node`` where the isolation strip's edge meets the cylinder wall."""
        d = self.design
        return float(np.sqrt(max(d.r_IT[node] ** 2 - (d.r_IS[e] / 2.0) ** 2, 0.0)))

    def inner(self, node: int, e: int) -> float:
        """Along-track distance where the carriageway centre is ``r_a`` inside the cylinder wall."""
        R = self.design.r_IT[node]
        c = self.centre_offset(e)
        return float(min(self.mouth(node, e), np.sqrt(max((R - self.r_a) ** 2 - c * c, 0.0))))

    def transit_kind(self, node: int, e1: int, e2: int) -> str:
        if self.net.vertical[e1] or self.net.vertical[e2]:
            return "merge"
        if self.net.kind[node] == CONNECTION or self.hub_mode == "direct":
            return "strip"
        return "ring"

    # ------------------------------------------------------------------ rows
    def _add(self, key, row) -> int:
        if key in self.keys:
            return self.keys[key]
        idx = len(self.rows)
        defaults = dict(exit_t=np.zeros(3), exit_n=np.zeros(3), exit_lo=0.0, exit_hi=0.0, cw_in=row["cw"],
                        cw_out=row["cw"], opposed=row["cw"] >= 0)
        self.rows.append({**defaults, **row})
        self.keys[key] = idx
        return idx

    def airway_leg(self, e: int, d: int, end: str, waypoint: int = 0, waypoints: int = 1) -> int:
        """The leg on airway ``e`` (direction ``d``) ending at ``end`` (``term``, ``strip`` or ``wall``
        transit); with ``waypoints > 1``, the part of it ending at waypoint ``waypoint`` of
        ``0 .. waypoints - 1``, equally spaced along the lane centre from the mouth to the end."""
        key = ("aw", e, d, end, waypoint, waypoints)
        if key in self.keys:
            return self.keys[key]
        des = self.design
        a, z, A, t, n, b, length = self.frame(e, d)
        s_lo = self.mouth(a, e)
        s_hi = length - self.mouth(z, e)
        if end == "term":
            s_end = s_hi
        elif end == "strip":
            s_end = length - self.strip_end(z, e)
        elif self.net.vertical[e]:
            s_end = length
        else:
            s_end = length - self.inner(z, e)
        s_end = s_lo + (s_end - s_lo) * (waypoint + 1) / waypoints if waypoint + 1 < waypoints else s_end
        c = self.centre_offset(e)
        row = dict(kind=STRAIGHT, mode=HIGHWAY, A=A, t=t, n=n, b=b, s_end=s_end,
                   lat_lo=des.r_IS[e] / 2.0, lat_hi=des.r_IS[e] / 2.0 + des.r_AW[e],
                   b_lo=-des.params.h_AW / 2.0, b_hi=des.params.h_AW / 2.0, cyl_R=np.inf,
                   wp=A + s_end * t + c * n, cw=2 * e + d, s_lo=s_lo, s_hi=s_hi,
                   airway=e, airway2=-1, node=a, node2=z,
                   label=f"airway {self.net.node_ids[a]}->{self.net.node_ids[z]}")
        return self._add(key, row)

    def _chord_finish(self, s_end: float, t: np.ndarray, n_out: np.ndarray) -> float:
        """The finishing line of a strip chord of length ``s_end`` and direction ``t`` whose next
        lane lies on the ``+n_out`` side of the strip edge it ends at.

        A chord leaving heading into the strip (``t . n_out < 0``, at an angle ``phi`` to its next
        airway) finishes ``handoff_lead_m`` early, at most half way: a point ``a >= 0`` inside the
        chord's curb, ``s`` along it, lies ``(s_end - s) sin(phi) + a cos(phi)`` inside the next
        lane's curb, and a UAV hands off at most ``v_max dt_sub`` past the finishing line with its
        filtered position at most ``v_max / l`` ahead, so that position is already in the lane.
        """
        if float(t @ n_out) >= 0.0:
            return s_end
        return max(s_end - self.handoff_lead_m, 0.5 * s_end)

    def transit_leg(self, node: int, e1: int, d1: int, e2: int, d2: int) -> int:
        key = ("tr", node, e1, d1, e2, d2)
        if key in self.keys:
            return self.keys[key]
        des, net = self.design, self.net
        o = net.xyz[node]
        R = float(des.r_IT[node])
        kind = self.transit_kind(node, e1, e2)
        _, _, _, t_in, n_in, _, l_in = self.frame(e1, d1)
        _, _, _, t_out, n_out, _, _ = self.frame(e2, d2)
        name = net.node_ids[node]
        common = dict(exit_t=np.zeros(3), exit_n=np.zeros(3), exit_lo=0.0, exit_hi=0.0, cw=-1, s_lo=0.0, s_hi=0.0,
                      airway=e1, airway2=e2, node=node, node2=-1, cw_in=2 * e1 + d1, cw_out=2 * e2 + d2, opposed=False)
        if kind == "ring":
            r_in = self.ring_inner(node)
            row = dict(kind=RING, mode=ROTARY, A=o, t=np.zeros(3), n=np.zeros(3), b=EZ, s_end=0.0,
                       lat_lo=r_in, lat_hi=R, b_lo=-des.params.h_AW / 2.0, b_hi=des.params.h_AW / 2.0, cyl_R=np.inf,
                       wp=o, label=f"rotary {name}", **common)
            row.update(exit_t=t_out, exit_n=n_out, exit_lo=des.r_IS[e2] / 2.0, exit_hi=self.centre_offset(e2))
            return self._add(key, row)
        if kind == "strip":
            u_in = -t_in
            P_in = o + self.strip_end(node, e1) * u_in + des.r_IS[e1] / 2.0 * n_in
            Q_in = P_in + des.r_AW[e1] * n_in
            P_out = o + self.strip_end(node, e2) * t_out + des.r_IS[e2] / 2.0 * n_out
            Q_out = P_out + des.r_AW[e2] * n_out
            chord = P_out - P_in
            s_end = float(np.linalg.norm(chord))
            t = chord / s_end if s_end > 1e-12 else t_out
            n = self.keep_normal(t)
            lat_hi = min(float((Q_in - P_in) @ n), float((Q_out - P_in) @ n), float((o - P_in) @ n) + R)
            row = dict(kind=STRAIGHT, mode=TRANSIT, A=P_in, t=t, n=n, b=EZ, s_end=self._chord_finish(s_end, t, n_out),
                       lat_lo=0.0, lat_hi=lat_hi,
                       b_lo=-des.params.h_AW / 2.0, b_hi=des.params.h_AW / 2.0, cyl_R=np.inf,
                       wp=P_in + s_end * t + lat_hi / 2.0 * n, label=f"chord {name}", **common)
            row["opposed"] = net.kind[node] == CONNECTION  # Proposition 4 separates the two chords
            return self._add(key, row)
        # merge chord (vertical connector involved)
        if net.vertical[e1]:
            A = o + self.centre_offset(e1) * n_in
        else:
            A = o - self.inner(node, e1) * t_in + self.centre_offset(e1) * n_in
        if net.vertical[e2]:
            B = o + self.centre_offset(e2) * n_out
        else:
            B = o + self.inner(node, e2) * t_out + self.centre_offset(e2) * n_out
        chord = B - A
        s_end = float(np.linalg.norm(chord))
        t = chord / s_end if s_end > 1e-12 else EX
        n = self.keep_normal(t)
        row = dict(kind=STRAIGHT, mode=TRANSIT, A=A, t=t, n=n, b=EZ, s_end=s_end, lat_lo=-np.inf, lat_hi=np.inf,
                   b_lo=-des.h_IT[node] / 2.0, b_hi=des.h_IT[node] / 2.0, cyl_R=R, wp=B,
                   label=f"merge {name}", **common)
        return self._add(key, row)

    def hop_legs(self, step: tuple, next_step: tuple, node: int) -> list[int]:
        """Legs of one hop of a route: airway ``step = (e, d)`` up to ``node``, then the transit
        through ``node`` to airway ``next_step``."""
        (e, d), (e2, d2) = step, next_step
        kind = self.transit_kind(node, e, e2)
        return self.lane(e, d, "strip" if kind == "strip" else "wall") + [self.transit_leg(node, e, d, e2, d2)]

    def last_legs(self, step: tuple) -> list[int]:
        """Legs of a route's last airway ``step = (e, d)``, to its airport."""
        e, d = step
        return self.lane(e, d, "term")

    def route_legs(self, route: np.ndarray) -> list[int]:
        """Leg indices of a route (node indices, airport to airport)."""
        steps = [self.pair_to_airway[(int(u), int(v))] for u, v in zip(route[:-1], route[1:])]
        legs = []
        for k in range(len(steps) - 1):
            legs.extend(self.hop_legs(steps[k], steps[k + 1], int(route[k + 1])))
        legs.extend(self.last_legs(steps[-1]))
        return legs

    def routes_legs(self, routes) -> tuple[np.ndarray, np.ndarray]:
        """Every route's legs concatenated (``seq``) and where each route's begin (``seq_start``, N + 1).

        The same legs as `route_legs` route by route, built in the same order (so the table is the
        same), but each distinct hop (airway in, airway out) is turned into legs once: the routes
        are split into hops with numpy and only the distinct ones are built in Python.
        """
        n_routes = len(routes)
        nodes = np.concatenate([np.asarray(r, dtype=np.int64) for r in routes])
        hops = np.array([len(r) - 1 for r in routes], dtype=np.int64)
        node_start = np.concatenate([[0], np.cumsum(hops + 1)])
        # hop j of route r goes from nodes[node_start[r] + k] to the next node
        route_of = np.repeat(np.arange(n_routes), hops)
        hop_start = np.concatenate([[0], np.cumsum(hops)])
        at = node_start[route_of] + np.arange(len(route_of)) - hop_start[route_of]
        u, v = nodes[at], nodes[at + 1]
        pairs = np.array(list(self.pair_to_airway), dtype=np.int64).reshape(-1, 2)
        steps = np.array(list(self.pair_to_airway.values()), dtype=np.int64).reshape(-1, 2)
        n = self.net.n_nodes
        order = np.argsort(pairs[:, 0] * n + pairs[:, 1])
        keys = (pairs[:, 0] * n + pairs[:, 1])[order]
        where = order[np.searchsorted(keys, u * n + v)]
        cw = 2 * steps[where, 0] + steps[where, 1]  # directed airway of every hop
        last = np.zeros(len(cw), dtype=bool)
        last[hop_start[1:] - 1] = True
        n_cw = 2 * self.net.n_airways
        nxt = np.where(last, 0, np.roll(cw, -1))
        item = np.where(last, n_cw * n_cw + cw, cw * n_cw + nxt)
        codes, first, inverse = np.unique(item, return_index=True, return_inverse=True)
        built: list = [None] * len(codes)
        for k in np.argsort(first, kind="stable"):  # first appearance: the order route_legs builds in
            j = first[k]
            step = (int(cw[j] // 2), int(cw[j] % 2))
            built[k] = (self.last_legs(step) if last[j]
                        else self.hop_legs(step, (int(nxt[j] // 2), int(nxt[j] % 2)), int(v[j])))
        size = np.array([len(b) for b in built], dtype=np.int64)
        flat = np.array([leg for b in built for leg in b], dtype=np.int64)
        flat_start = np.concatenate([[0], np.cumsum(size)])
        inverse = inverse.ravel()
        count = size[inverse]
        seq_start = np.concatenate([[0], np.cumsum(np.add.reduceat(count, hop_start[:-1]))]) if n_routes else np.zeros(1, np.int64)
        occ, offset = ranges(np.zeros(len(count), dtype=np.int64), count)
        seq = flat[flat_start[inverse[occ]] + offset]
        return seq, seq_start.astype(np.int64)

    def lane(self, e: int, d: int, end: str) -> list[int]:
        """The legs of one carriageway: one, or one per waypoint in waypoint mode."""
        if self.waypoint_spacing_m is None:
            return [self.airway_leg(e, d, end)]
        first = self.airway_leg(e, d, end)
        row = self.rows[first]
        m = max(1, round((row["s_end"] - row["s_lo"]) / self.waypoint_spacing_m))
        return [self.airway_leg(e, d, end, k, m) for k in range(m)]

    def spawn_point(self, leg: int) -> np.ndarray:
        """Departure point of a route's first leg: the carriageway centre at the airport's mouth."""
        row = self.rows[leg]
        return row["A"] + row["s_lo"] * row["t"] + (row["lat_lo"] + row["lat_hi"]) / 2.0 * row["n"]

    def table(self) -> LegTable:
        rows = self.rows
        node = np.array([r["node"] for r in rows], dtype=np.int64)
        packed = LegRows.zeros(len(rows))
        for k, name in enumerate(LEG_VECTORS):
            packed.vec[k] = self.net.xyz[node] if name == "C" else np.array([r[name] for r in rows]).reshape(-1, 3)
        for k, name in enumerate(LEG_SCALARS):
            packed.sca[k] = [r[name] for r in rows]
        for k, name in enumerate(LEG_INTS):
            packed.ints[k] = [r[name] for r in rows]
        return LegTable(**packed.fields(), rows=packed, label=tuple(r["label"] for r in rows))
