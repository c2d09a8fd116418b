"""Containment test and the result of a simulation (metrics dict, time series, JSON)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from skydesign.design import Design
from skydesign.simulate.control import dot3
from skydesign.simulate.legs import EX, EZ

#: Positions this close outside a volume still count as inside (floating-point slack), metres.
CONTAIN_TOL_M = 1e-9

#: The interface.md keys of the "simulation" block, in order.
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
                   half_height_m=design.params.h_AW / 2.0, centre=net.xyz, r_IT=design.r_IT, half_h_IT=design.h_IT / 2.0)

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
    metrics : the interface.md ``simulation`` keys (`METRIC_KEYS`) plus extras; never NaN or infinity
        (None where undefined).
    series : time series for plots and replay: ``t_s`` and ``min_separation_m`` per control step
        (NaN: no pair within r_a; values are exact below r_a), ``in_flight``;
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
