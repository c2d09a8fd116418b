"""Swarm settings: one frozen, validated dataclass."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from skydesign.errors import InputError

MODES = ("highway", "waypoint")
#: ``rotary``: skydesign's rotary island (local right of way: entering < ring < leaving, and the
#: give-way rule); ``rotary-paper``: the paper's rotary island, the same ring with neither;
#: ``direct``: straight chords through hubs.
HUB_MODES = ("rotary", "rotary-paper", "direct")
#: Sense of rotation at rotary islands and the keep-side that goes with it: clockwise with
#: left-hand traffic (the paper's demonstrations), or counter-clockwise with right-hand traffic.
ROTATIONS = ("cw", "ccw")

#: Largest number of sub-steps per control period the simulator accepts: beyond it the period is
#: far too long for the barrier band (a period of seconds at highway speeds) and the run would
#: take ages while pretending to be a control period; shorten ``dt_s`` instead.
MAX_SUBSTEPS = 1000


def default_speeds(r_a: float) -> tuple[float, float]:
    """The journal paper's 6-10 m/s at r_a = 3 m, scaled with r_a."""
    return 2.0 * r_a, 10.0 * r_a / 3.0


def substeps(settings: "SwarmSettings", v_max_mps: float, r_a: float, r_s: float) -> int:
    """Sub-steps per control period so that ``2 v_max dt_sub <= fraction (r_a - 2 r_s)``."""
    band = r_a - 2.0 * r_s
    return max(1, math.ceil(2.0 * v_max_mps * settings.dt_s / (settings.substep_band_fraction * band)))


def substep_problem(settings: "SwarmSettings", v_max_mps: float, r_a: float, r_s: float) -> str:
    """The message refusing a ``dt_s`` that needs more than `MAX_SUBSTEPS` sub-steps."""
    band = r_a - 2.0 * r_s
    n = substeps(settings, v_max_mps, r_a, r_s)
    dt_ok = MAX_SUBSTEPS * settings.substep_band_fraction * band / (2.0 * v_max_mps)
    return (f"simulation setting dt_s = {settings.dt_s:g} s is too long: at {v_max_mps:g} m/s a sub-step may move a "
            f"UAV pair at most {settings.substep_band_fraction:g} x the avoidance band ({band:g} m), which takes {n} "
            f"sub-steps per period (at most {MAX_SUBSTEPS}); use dt_s <= {dt_ok:.3g} s (--dt)")


@dataclass(frozen=True)
class SwarmSettings:
    """How many UAVs fly, how they behave, and how the simulation steps.

    Attributes
    ----------
    uavs : number of UAVs (routes).
    seed : seed of the default ``numpy.random.Generator``.
    duration_s : simulated time limit; None = long enough for every route (a bound computed from the
        routes, speeds and spawn schedule), the run stops early once every UAV has arrived.
    dt_s : control period; each period is split into sub-steps so that ``2 v_max dt_sub`` is at most
        ``substep_band_fraction (r_a - 2 r_s)`` (the barrier band is never jumped); refused when that
        takes more than `MAX_SUBSTEPS` sub-steps.
    mode : ``highway`` (finishing-line attraction) or ``waypoint`` (the paper's waypoint flight: the
        lane centre carries a waypoint every ``waypoint_spacing_m``, each one reached when the UAV is
        within ``waypoint_capture_m`` of it, followed in order, "like trains on a railway").
    hub : ``rotary`` (skydesign's rotary island, with its local right of way), ``rotary-paper``
        (the paper's rotary island: the same ring without right of way) or ``direct`` (straight
        chord through hubs).
    rotation : ``cw`` (default, the paper's: rings turn clockwise and carriageways keep left) or
        ``ccw`` (counter-clockwise, keep right). The two are mirror images: a network mirrored in a
        vertical plane and flown with the other rotation gives the mirrored trajectories.
    waypoint_spacing_m : distance between the waypoints along a lane; None = ``10 r_a``.
    waypoint_capture_m : a waypoint counts as reached within this distance of the true position;
        None = ``r_a``.
    r_s_m : safety radius; None = ``r_a / 3``. Must satisfy ``2 r_s < r_a``.
    speed_min_mps, speed_max_mps : per-UAV maximum speed drawn uniformly from this range; None =
        ``2 r_a`` and ``10 r_a / 3`` per second (the journal paper's 6-10 m/s at ``r_a = 3 m``).
    spawn_rate_per_s : network-wide Poisson rate of departures; None = every UAV is ready at t = 0
        and leaves as soon as its airport's departure point is clear.
    spawn_times_s : explicit departure times (one per UAV), overriding the rate.
    routes : explicit routes, one node-id sequence per UAV (airport to airport); None = random
        origin/destination airports and shortest paths by length.
    speeds_mps : explicit per-UAV maximum speeds, overriding the range.
    priorities : explicit per-UAV priorities, overriding ``priority_levels``.
    priority_levels : priorities drawn uniformly from ``0 .. priority_levels - 1`` (1 = all equal);
        a UAV of higher priority does not yield to lower ones in the avoidance band, but keeps the
        inner safety barrier (outer edge halfway through the band) against everyone.
    high_priority_share : when > 0, each UAV has priority 1 with this probability and 0 otherwise
        (instead of ``priority_levels``).
    l_per_s : velocity-tracking rate ``l`` of the vehicle model. The zero-order-hold update is the
        exact solution of the model over a sub-step, stable for every ``l dt_sub``; refused when the
        lag ``v_max / l`` of the vehicle behind its filtered position exceeds ``r_a``.
    avoid_gain, curb_gain : barrier gains relative to a UAV's maximum speed
        (``k = gain v_max (r_a - r_in)**2``).
    substep_band_fraction : see ``dt_s``.
    sample_hz : rate of the recorded trajectory / mode samples.
    record_trajectory : keep the decimated positions (off for large benchmarks).
    """

    uavs: int = 80
    seed: int = 0
    duration_s: float | None = None
    dt_s: float = 0.05
    mode: str = "highway"
    hub: str = "rotary"
    rotation: str = "cw"
    waypoint_spacing_m: float | None = None
    waypoint_capture_m: float | None = None
    r_s_m: float | None = None
    speed_min_mps: float | None = None
    speed_max_mps: float | None = None
    spawn_rate_per_s: float | None = None
    spawn_times_s: tuple | None = None
    routes: tuple | None = None
    speeds_mps: tuple | None = None
    priorities: tuple | None = None
    priority_levels: int = 1
    high_priority_share: float = 0.0
    l_per_s: float = 5.0
    avoid_gain: float = 1.0
    curb_gain: float = 1.0
    substep_band_fraction: float = 0.25
    sample_hz: float = 2.0
    record_trajectory: bool = True

    def problems(self, r_a: float | None = None) -> list[str]:
        """Every invalid setting, as messages naming it and the fix (``r_a`` enables the r_s check)."""
        out = []

        def positive(name, value, allow_none=False):
            if value is None and allow_none:
                return
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                out.append(f"simulation setting {name} = {value!r} must be a positive finite number")

        if isinstance(self.uavs, bool) or not isinstance(self.uavs, int) or self.uavs < 1:
            out.append(f"simulation setting uavs = {self.uavs!r} must be a whole number >= 1 (--uavs)")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            out.append(f"simulation setting seed = {self.seed!r} must be a whole number >= 0 (--seed)")
        positive("duration_s", self.duration_s, allow_none=True)
        positive("dt_s", self.dt_s)
        if self.mode not in MODES:
            out.append(f"simulation setting mode = {self.mode!r}: use highway or waypoint (--mode)")
        if self.hub not in HUB_MODES:
            out.append(f"simulation setting hub = {self.hub!r}: use {', '.join(HUB_MODES)} (--hub)")
        if self.rotation not in ROTATIONS:
            out.append(f"simulation setting rotation = {self.rotation!r}: use cw or ccw (--rotation)")
        positive("waypoint_spacing_m", self.waypoint_spacing_m, allow_none=True)
        positive("waypoint_capture_m", self.waypoint_capture_m, allow_none=True)
        share = self.high_priority_share
        if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0.0 <= share <= 1.0:
            out.append(f"simulation setting high_priority_share = {share!r} must be a number in [0, 1]")
        positive("r_s_m", self.r_s_m, allow_none=True)
        positive("speed_min_mps", self.speed_min_mps, allow_none=True)
        positive("speed_max_mps", self.speed_max_mps, allow_none=True)
        if (self.speed_min_mps is not None and self.speed_max_mps is not None
                and all(isinstance(v, (int, float)) for v in (self.speed_min_mps, self.speed_max_mps))
                and self.speed_min_mps > self.speed_max_mps):
            out.append(f"simulation setting speed_min_mps = {self.speed_min_mps:g} exceeds speed_max_mps = {self.speed_max_mps:g}")
        positive("spawn_rate_per_s", self.spawn_rate_per_s, allow_none=True)
        out += self._per_uav_problems()
        if isinstance(self.priority_levels, bool) or not isinstance(self.priority_levels, int) or self.priority_levels < 1:
            out.append(f"simulation setting priority_levels = {self.priority_levels!r} must be a whole number >= 1")
        positive("l_per_s", self.l_per_s)
        positive("avoid_gain", self.avoid_gain)
        positive("curb_gain", self.curb_gain)
        positive("sample_hz", self.sample_hz)
        if not (isinstance(self.substep_band_fraction, (int, float)) and 0 < self.substep_band_fraction <= 1):
            out.append(f"simulation setting substep_band_fraction = {self.substep_band_fraction!r} must be in (0, 1]")
        if r_a is not None:
            out += self._radius_problems(r_a, checked=not out)
        return out

    def _per_uav_problems(self) -> list[str]:
        """The explicit per-UAV settings (spawn times, routes, speeds, priorities): one value per UAV."""
        out = []
        if self.spawn_times_s is not None:
            try:
                times = [float(t) for t in self.spawn_times_s]
            except (TypeError, ValueError):
                times = None
            if times is None or len(times) != self.uavs or not all(math.isfinite(t) and t >= 0 for t in times):
                out.append(f"simulation setting spawn_times_s must give {self.uavs} finite times >= 0 (one per UAV)")
        if self.routes is not None and (not hasattr(self.routes, "__len__") or len(self.routes) != self.uavs):
            out.append(f"simulation setting routes must give {self.uavs} routes (one per UAV)")
        for name in ("speeds_mps", "priorities"):
            value = getattr(self, name)
            if value is None:
                continue
            try:
                arr = [float(x) for x in value]
            except (TypeError, ValueError):
                arr = None
            if arr is None or len(arr) != self.uavs or not all(math.isfinite(x) for x in arr) \
                    or (name == "speeds_mps" and min(arr) <= 0) or (name == "priorities" and any(x != int(x) for x in arr)):
                out.append(f"simulation setting {name} must give {self.uavs} values (one per UAV): "
                           + ("positive speeds in m/s" if name == "speeds_mps" else "whole numbers"))
        return out

    def _radius_problems(self, r_a: float, checked: bool) -> list[str]:
        """The settings that must fit ``r_a``: r_s, and (when every other setting is valid, ``checked``)
        the sub-steps and the lag rate."""
        out = []
        if self.r_s_m is not None and isinstance(self.r_s_m, (int, float)) and 2 * self.r_s_m >= r_a:
            out.append(
                f"safety radius r_s = {self.r_s_m:g} m is too large for r_a = {r_a:g} m: the avoidance acts on "
                f"2 r_s < d < r_a, so r_s must be below {r_a / 2:g} m (default r_a / 3)"
            )
        if checked and not out:
            v_top = self.top_speed(r_a)
            r_s = self.r_s_m if self.r_s_m is not None else r_a / 3.0
            if substeps(self, v_top, r_a, r_s) > MAX_SUBSTEPS:
                out.append(substep_problem(self, v_top, r_a, r_s))
            if v_top / self.l_per_s > r_a:
                out.append(
                    f"simulation setting l_per_s = {self.l_per_s:g} /s is too slow for {v_top:g} m/s: the vehicle lags "
                    f"its filtered position (on which the control acts) by up to v_max / l = {v_top / self.l_per_s:.3g} m, "
                    f"more than r_a = {r_a:g} m, so the avoidance band cannot keep the true positions apart "
                    f"(measured: collisions at l = 2 /s, 10 m/s, r_a = 3 m); use l_per_s >= {v_top / r_a:.3g}"
                )
        return out

    def top_speed(self, r_a: float) -> float:
        """The largest maximum speed a UAV can draw with these settings (m/s)."""
        if self.speeds_mps is not None:
            return float(max(self.speeds_mps))
        lo, hi = default_speeds(r_a)
        lo = self.speed_min_mps if self.speed_min_mps is not None else lo
        hi = self.speed_max_mps if self.speed_max_mps is not None else max(hi, lo)
        return float(max(lo, hi))

    def validated(self, r_a: float | None = None) -> "SwarmSettings":
        problems = self.problems(r_a)
        if problems:
            raise InputError(problems)
        return self

    def to_dict(self) -> dict:
        out = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "routes" and value is not None:
                value = [list(map(str, r)) for r in value]
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out
