"""Containment tests, the opposite-direction clearance and the result of a simulation.

Two containment tests run on the true positions at the end of every control period:

* *in the volumes* (``containment_violations``): a UAV is inside the cuboid of its airway (both
  carriageways and the isolation strip), an intersection cylinder of its leg or its next airway;
* *in its lane* (``lane_violations``): a UAV on an airway is inside its own carriageway (lateral
  offsets ``[r_IS/2, r_IS/2 + r_AW]`` on its keep side, height ``h_AW``); in a transit, inside the
  carriageway it comes from or goes to, or inside its transit volume: on a chord through a
  connection or a direct hub, the chord's strip (between its curbs, height ``h_AW``) within the
  cylinder; on a rotary ring, the ring (between the island and the cylinder wall, height
  ``h_AW``); on a merge chord (a vertical connector's node), the cylinder.

The opposite-direction clearance (``min_separation_opposite_m``) is the least distance, among
pairs within ``r_a``, between UAVs flying opposite directions where the geometry separates them
and at least one of them is inside an intersection cylinder (where the cross-carriageway
separation ``min_separation_cross_m`` does not look): the two carriageways of one airway, and at a
connection the two chords and the carriageways they join (Proposition 4). It is measured at the
end of every control period.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skydesign.design import Design
from skydesign.simulate.control import dot3
from skydesign.simulate.legs import EX, EZ, RING

#: Positions this close outside a volume still count as inside (floating-point slack), metres.
CONTAIN_TOL_M = 1e-9

#: A UAV found ``m`` metres inside its volume (or lane) at a check stays inside while it has flown less
#: than ``m``, and it flies at most ``v_max`` per second (``|p'| = |v| <= v_max``): the compiled
#: checks skip it until ``m (1 - MARGIN_REL) - MARGIN_M`` metres at ``v_max`` have passed (the
#: slack covers the rounding of the margin), or its leg changes. Same flags as checking every UAV.
MARGIN_M = 1e-6
MARGIN_REL = 1e-9

#: The docs/interface.md keys of the "simulation" block, in order.
METRIC_KEYS = ("status", "uavs", "completed", "duration_s", "min_separation_m", "min_separation_cross_m",
               "collisions", "containment_violations", "throughput_per_min", "mean_travel_time_s", "steps", "wall_s")


@dataclass(frozen=True, eq=False)
class Volumes:
    """Airway cuboids and intersection cylinders of a design, as arrays for the containment test."""

    O: np.ndarray
    t: np.ndarray
    n: np.ndarray
    b: np.ndarray
    length_m: np.ndarray
    half_width_m: np.ndarray
    half_height_m: float
    centre: np.ndarray
    r_IT: np.ndarray
    half_h_IT: np.ndarray
    lane_lo_m: np.ndarray
    lane_hi_m: np.ndarray

    @classmethod
    def of(cls, design: Design) -> "Volumes":
        net = design.network
        O = net.xyz[net.edges[:, 0]]
        t = net.delta / np.maximum(net.length_m, 1e-12)[:, None]
        n = np.cross(t, EZ)
        n /= np.maximum(np.linalg.norm(n, axis=1), 1e-12)[:, None]
        b = np.tile(EZ, (len(t), 1))
        vert = net.vertical
        n[vert] = EX
        b[vert] = np.cross(t[vert], EX)
        return cls(O=O, t=t, n=n, b=b, length_m=net.length_m, half_width_m=design.w,
                   half_height_m=design.params.h_AW / 2.0, centre=net.xyz, r_IT=design.r_IT, half_h_IT=design.h_IT / 2.0,
                   lane_lo_m=design.r_IS / 2.0, lane_hi_m=design.r_IS / 2.0 + design.r_AW)

    def in_carriageway(self, p: np.ndarray, cw: np.ndarray, hand: float) -> np.ndarray:
        """Whether each point lies in carriageway ``cw = 2 e + d`` (False where ``cw < 0``).

        ``hand`` = +1: the carriageway of direction ``d`` is right of it (counter-clockwise rings),
        -1: left of it (clockwise).
        """
        ok = cw >= 0
        cc = np.where(ok, cw, 0)
        e = cc // 2
        side = hand * (1.0 - 2.0 * (cc % 2))
        rel = p - self.O[e]
        s = dot3(rel, self.t[e])
        y = side * dot3(rel, self.n[e])
        z = dot3(rel, self.b[e])
        tol = CONTAIN_TOL_M
        return ok & (s >= -tol) & (s <= self.length_m[e] + tol) & (y >= self.lane_lo_m[e] - tol) \
            & (y <= self.lane_hi_m[e] + tol) & (np.abs(z) <= self.half_height_m + tol)

    def in_airway(self, p: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Whether each point ``p[i]`` lies in airway ``e[i]``'s cuboid (False where ``e < 0``)."""
        ok = e >= 0
        ee = np.where(ok, e, 0)
        rel = p - self.O[ee]
        s = dot3(rel, self.t[ee])
        y = dot3(rel, self.n[ee])
        z = dot3(rel, self.b[ee])
        tol = CONTAIN_TOL_M
        return ok & (s >= -tol) & (s <= self.length_m[ee] + tol) & (np.abs(y) <= self.half_width_m[ee] + tol) \
            & (np.abs(z) <= self.half_height_m + tol)

    def outside(self, p: np.ndarray, live: np.ndarray, airway, node2, node, airway2) -> np.ndarray:
        """Live UAVs outside their leg's airway, both cylinders and the next airway (numpy)."""
        out = live & ~self.in_airway(p, airway)
        for check, key in ((self.in_cylinder, node2), (self.in_cylinder, node), (self.in_airway, airway2)):
            if np.any(out):
                rows = np.flatnonzero(out)
                out[rows[check(p[rows], key[rows])]] = False
        return out

    def in_cylinder(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Whether each point lies in node ``v[i]``'s intersection cylinder (False where ``v < 0``)."""
        ok = v >= 0
        vv = np.where(ok, v, 0)
        rel = p - self.centre[vv]
        r = np.sqrt(rel[:, 0] * rel[:, 0] + rel[:, 1] * rel[:, 1])
        tol = CONTAIN_TOL_M
        return ok & (r <= self.r_IT[vv] + tol) & (np.abs(rel[:, 2]) <= self.half_h_IT[vv] + tol)

    def out_of_lane(self, p: np.ndarray, live: np.ndarray, F: dict, legs, hand: float) -> tuple[np.ndarray, float]:
        """Live UAVs outside their own lane (see the module docstring), and the deepest of them
        outside their leg's own walls (metres; 0 if none).

        ``F`` holds the fields of each UAV's leg (`legs.LegTable` columns gathered per UAV, with
        ``prev`` the leg it flew before, -1 for none): a UAV that has just handed off from a transit
        counts as in its lane while still inside that transit's volume.
        """
        ok, depth = self._in_leg(p, F)
        transit = F["cw"] < 0
        near = self.in_carriageway(p, np.where(transit, F["cw_in"], -1), hand) \
            | self.in_carriageway(p, np.where(transit, F["cw_out"], -1), hand)
        out = live & ~(ok | near)
        if np.any(out):
            o = np.flatnonzero(out)
            prev = F["prev"][o]
            back = (prev >= 0) & (legs.cw[np.maximum(prev, 0)] < 0)
            if np.any(back):
                rows = o[back]
                G = {k: getattr(legs, k)[prev[back]] for k in ("kind", "A", "n", "b", "lat_lo", "lat_hi", "b_lo", "b_hi",
                                                              "cyl_R", "node", "cw")}
                out[rows[self._in_leg(p[rows], G)[0]]] = False
        if not np.any(out):
            return out, 0.0
        return out, float(max(depth[out].max(), 0.0))

    def _in_leg(self, p: np.ndarray, F: dict) -> tuple[np.ndarray, np.ndarray]:
        """Whether each point is inside its leg's own volume, and how far outside its walls (m)."""
        tol = CONTAIN_TOL_M
        rel = p - F["A"]
        ring = F["kind"] == RING
        merge = ~ring & np.isfinite(F["cyl_R"])
        transit = F["cw"] < 0
        chord = transit & ~ring & ~merge
        z = dot3(rel, F["b"])
        lat = np.where(ring, np.sqrt(rel[:, 0] * rel[:, 0] + rel[:, 1] * rel[:, 1]), dot3(rel, F["n"]))
        walls = np.column_stack([F["lat_lo"] - lat, lat - F["lat_hi"], F["b_lo"] - z, z - F["b_hi"]])
        walls = np.where(np.isfinite(walls), walls, -np.inf)
        ok = np.all(walls <= tol, axis=1)
        node = np.where(transit, F["node"], -1)
        in_cyl = self.in_cylinder(p, node)
        ok = np.where(chord, ok & in_cyl, ok)
        ok = np.where(merge, in_cyl, ok)
        vv = np.maximum(node, 0)
        rc = np.hypot(p[:, 0] - self.centre[vv, 0], p[:, 1] - self.centre[vv, 1]) - self.r_IT[vv]
        rz = np.abs(p[:, 2] - self.centre[vv, 2]) - self.half_h_IT[vv]
        depth = np.where(merge, np.maximum(rc, rz), walls.max(axis=1))
        depth = np.where(chord, np.maximum(depth, np.maximum(rc, rz)), depth)
        return ok, depth


def opposite_separation(p: np.ndarray, live: np.ndarray, F: dict, I: np.ndarray, J: np.ndarray, r_a: float) -> float:
    """Least distance within ``r_a`` of a pair flying opposite directions that the geometry separates,
    at least one of the two inside an intersection cylinder (module docstring); ``inf`` if none."""
    if not len(I):
        return np.inf
    d = np.take(p, I, axis=0) - np.take(p, J, axis=0)
    dist = np.sqrt(dot3(d, d))
    m = live[I] & live[J] & (dist <= r_a) & (F["opposed"][I] != 0) & (F["opposed"][J] != 0)
    if not np.any(m):
        return np.inf
    I, J, dist = I[m], J[m], dist[m]
    a1, a2, b1, b2 = F["cw_in"][I], F["cw_out"][I], F["cw_in"][J] ^ 1, F["cw_out"][J] ^ 1
    opposite = (a1 == b1) | (a1 == b2) | (a2 == b1) | (a2 == b2)
    sp = dot3(p - F["A"], F["t"])
    outside = (F["cw"] >= 0) & (sp >= F["s_lo"]) & (sp <= F["s_hi"])  # in a carriageway, out of every cylinder
    m = opposite & ~(outside[I] & outside[J])
    return float(dist[m].min()) if np.any(m) else np.inf


def clean(value):
    """A JSON-safe number: None for NaN or infinity, plain Python types."""
    if value is None:
        return None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if np.isfinite(value) else None
    return value


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """What `simulate` returns.

    Attributes
    ----------
    metrics : the docs/interface.md ``simulation`` keys (`METRIC_KEYS`) plus extras; never NaN or infinity
        (None where undefined).
    series : time series for plots and replay: ``t_s`` and ``min_separation_m`` per control step
        (NaN: no pair within r_a; values are exact below r_a), ``in_flight``, ``step_wall_s`` and
        ``step_cpu_s`` (wall and process CPU time of each step);
        ``sample_t_s``, ``sample_min_separation_m`` (exact nearest pair at the sample times),
        ``modes`` (samples, N) int8 codes named by ``mode_names``, ``positions`` (samples, N, 3)
        float32 (NaN when not in flight; empty when trajectories are not recorded).
    traffic : per UAV: ``routes`` (node ids), ``speed_max_mps``, ``priority``, ``depart_s``,
        ``spawn_s``, ``arrive_s`` (NaN if not arrived).
    settings : the settings used, as a dict.
    """

    metrics: dict
    series: dict
    traffic: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return self.metrics["status"] == "pass"

    def to_json(self) -> dict:
        return {"simulation": dict(self.metrics)}
