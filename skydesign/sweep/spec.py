"""The sweep specification and the table's columns: flags, a TOML file or both, validated up front
(every problem at once), and its expansion into `SweepTask` rows, one simulation per (traffic
level, seed, mode, hub)."""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from skydesign.errors import InputError
from skydesign.simulate import METRIC_KEYS, SwarmSettings
from skydesign.simulate.settings import HUB_MODES, MODES

#: Columns that measure the machine, not the simulation: left out when engines are compared.
WALL_COLUMNS = ("wall_s", "real_time_factor")


#: The spec columns of the table (what the run was asked to do).
SPEC_COLUMNS = (("run", int), ("network", str), ("level_kind", str), ("level", float), ("uavs", int),
                ("spawn_rate_per_s", float), ("seed", int), ("mode", str), ("hub", str),
                ("max_duration_s", float), ("dt_s", float), ("rotation", str), ("high_priority_share", float))


#: Types of the docs/interface.md simulation keys and the simulator's extras kept in the table.
_METRIC_TYPES = {"status": str, "uavs": int, "completed": int, "duration_s": float, "min_separation_m": float,
                 "min_separation_cross_m": float, "collisions": int, "containment_violations": int,
                 "throughput_per_min": float, "mean_travel_time_s": float, "steps": int, "wall_s": float}


EXTRA_METRICS = (("mean_wait_s", float), ("collision_distance_m", float), ("r_a_m", float), ("real_time_factor", float),
                 ("lane_violations", int), ("lane_excursion_max_m", float), ("min_separation_opposite_m", float),
                 ("high_priority_uavs", int), ("mean_travel_time_high_priority_s", float),
                 ("mean_travel_time_other_s", float))


#: The fundamental-diagram measures (see the module docstring).
FLOW_COLUMNS = (("carriageway_km", float), ("mean_in_flight", float), ("density_per_km", float),
                ("mean_speed_mps", float))


SPEC_KEYS = ("network", "uavs", "spawn_rates_per_s", "seeds", "modes", "hubs", "duration_s", "dt_s", "rotation",
             "high_priority_share")


#: The command-line flag of each spec key (for messages).
FLAGS = {"network": "NETWORK", "uavs": "--uavs", "spawn_rates_per_s": "--spawn-rates", "seeds": "--seeds",
         "modes": "--modes", "hubs": "--hubs", "duration_s": "--duration", "dt_s": "--dt", "rotation": "--rotation",
         "high_priority_share": "--high-priority-share"}


def columns() -> tuple[tuple[str, type], ...]:
    """Every column of the table, in order, with its type (spec, simulation block, extras, flow)."""
    metric = tuple((k, _METRIC_TYPES.get(k, float)) for k in METRIC_KEYS if k != "uavs")
    return SPEC_COLUMNS + metric + EXTRA_METRICS + FLOW_COLUMNS


# --------------------------------------------------------------------------- the spec
def is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


def is_number(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool) and math.isfinite(x)


@dataclass(frozen=True)
class SweepSpec:
    """What a capacity study flies: one simulation per (level, seed, mode, hub).

    Attributes
    ----------
    network : path of the GraphML network.
    uavs : UAV counts. They are the traffic levels unless ``spawn_rates_per_s`` is given; then they
        must be one count, flown at every rate.
    spawn_rates_per_s : traffic levels as network-wide Poisson departure rates (per second); None =
        every UAV is ready at t = 0 (the levels are the UAV counts).
    seeds : seeds of the traffic; one ``numpy.random.default_rng(seed)`` per run, so the flight
        modes of one (level, seed) fly the same routes, departures and speeds.
    modes : ``highway`` and/or ``waypoint``.
    hubs : ``rotary``, ``rotary-paper`` and/or ``direct``.
    duration_s : simulated time per run; None = until every route ends (bounded by the simulator).
    dt_s : control step of the simulator.
    rotation : ``cw`` (the paper's, keep left) or ``ccw`` (keep right), for every run.
    high_priority_share : share of UAVs drawn with high priority (0 = all equal), for every run.
    """

    network: str = ""
    uavs: tuple = (10, 20, 40)
    spawn_rates_per_s: tuple | None = None
    seeds: tuple = (0, 1, 2)
    modes: tuple = ("highway",)
    hubs: tuple = ("rotary",)
    duration_s: float | None = None
    dt_s: float = 0.05
    rotation: str = "cw"
    high_priority_share: float = 0.0

    @property
    def level_kind(self) -> str:
        """``uavs`` or ``spawn_rate``: what the traffic levels are."""
        return "uavs" if self.spawn_rates_per_s is None else "spawn_rate"

    @property
    def levels(self) -> tuple:
        return tuple(self.uavs) if self.spawn_rates_per_s is None else tuple(self.spawn_rates_per_s)

    def problems(self, r_a: float | None = None, require_network: bool = True) -> list[str]:
        """Every invalid entry, each naming the key, the flag and the fix.

        ``require_network=False``: the design is given in memory, ``network`` only names it.
        """
        out: list[str] = []

        def sequence(name, value, flag, ok, what):
            if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) == 0:
                out.append(f"sweep {name} = {value!r}: give a non-empty list of {what} ({flag} or {name} = [...] in the spec)")
                return False
            bad = [v for v in value if not ok(v)]
            if bad:
                out.append(f"sweep {name}: {', '.join(repr(v) for v in bad[:5])} {'is' if len(bad) == 1 else 'are'} "
                           f"not allowed: give {what} ({flag})")
                return False
            twice = sorted({repr(v) for v in value if list(value).count(v) > 1})
            if twice:
                out.append(f"sweep {name}: {', '.join(twice)} listed more than once; each run would be repeated")
                return False
            return True

        if require_network:
            out += self._network_problems()
        sequence("uavs", self.uavs, "--uavs", lambda v: is_int(v) and v >= 1, "whole numbers >= 1")
        if self.spawn_rates_per_s is not None:
            sequence("spawn_rates_per_s", self.spawn_rates_per_s, "--spawn-rates", lambda v: is_number(v) and v > 0,
                     "positive numbers (departures per second)")
            if hasattr(self.uavs, "__len__") and not isinstance(self.uavs, str) and len(self.uavs) > 1:
                out.append(f"sweep uavs = {list(self.uavs)}: with spawn rates as the traffic levels give one UAV count "
                           "(flown at every rate), e.g. --uavs 60; or drop the spawn rates to make the counts the levels")
        sequence("seeds", self.seeds, "--seeds", lambda v: is_int(v) and v >= 0, "whole numbers >= 0")
        sequence("modes", self.modes, "--modes", lambda v: v in MODES, f"flight modes: {' and/or '.join(MODES)}")
        sequence("hubs", self.hubs, "--hubs", lambda v: v in HUB_MODES, f"hub modes: {' and/or '.join(HUB_MODES)}")
        if self.duration_s is not None and not (is_number(self.duration_s) and self.duration_s > 0):
            out.append(f"sweep duration_s = {self.duration_s!r} must be a positive number of seconds (--duration)")
        if not (is_number(self.dt_s) and self.dt_s > 0):
            out.append(f"sweep dt_s = {self.dt_s!r} must be a positive number of seconds (--dt)")
        if not out:  # the simulator's own checks (e.g. r_s against r_a), once per distinct message
            out += self._simulator_problems(r_a)
        return out

    def _network_problems(self) -> list[str]:
        if not isinstance(self.network, (str, os.PathLike)) or not str(self.network):
            return ["sweep network: no network given: pass NETWORK on the command line or network = \"FILE.graphml\" in the spec"]
        if not Path(self.network).is_file():
            return [f"sweep network: {self.network} is not a file: check the path"]
        return []

    def _simulator_problems(self, r_a: float | None) -> list[str]:
        """The simulator's own checks of the first run's settings, each message once."""
        return list(dict.fromkeys(p for task in self.tasks()[:1] for p in task.settings().problems(r_a)))

    def validated(self, r_a: float | None = None) -> "SweepSpec":
        problems = self.problems(r_a)
        if problems:
            raise InputError(problems)
        return self

    def tasks(self, name: str | None = None) -> tuple["SweepTask", ...]:
        """One task per (level, seed, mode, hub), numbered in that order (``name``: the network column)."""
        out: list[SweepTask] = []
        name = name or (Path(str(self.network)).name if self.network else "<memory>")
        for level in self.levels:
            for seed in self.seeds:
                for mode in self.modes:
                    for hub in self.hubs:
                        rate = None if self.spawn_rates_per_s is None else float(level)
                        out.append(SweepTask(
                            run=len(out), network=name, level_kind=self.level_kind, level=float(level),
                            uavs=int(level) if rate is None else int(self.uavs[0]), spawn_rate_per_s=rate,
                            seed=int(seed), mode=str(mode), hub=str(hub),
                            max_duration_s=None if self.duration_s is None else float(self.duration_s),
                            dt_s=float(self.dt_s), rotation=str(self.rotation),
                            high_priority_share=float(self.high_priority_share)))
        return tuple(out)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["network"] = str(self.network)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


@dataclass(frozen=True)
class SweepTask:
    """One run of a sweep: its row of spec columns (`SPEC_COLUMNS`)."""

    run: int
    network: str
    level_kind: str
    level: float
    uavs: int
    spawn_rate_per_s: float | None
    seed: int
    mode: str
    hub: str
    max_duration_s: float | None
    dt_s: float
    rotation: str = "cw"
    high_priority_share: float = 0.0

    @property
    def label(self) -> str:
        lvl = f"{self.uavs} UAVs" if self.level_kind == "uavs" else f"{self.spawn_rate_per_s:g}/s x {self.uavs} UAVs"
        return f"run {self.run}: {lvl}, seed {self.seed}, {self.mode}/{self.hub}"

    def settings(self) -> SwarmSettings:
        """The simulator's settings of this run (no trajectory kept: a sweep needs the metrics)."""
        return SwarmSettings(uavs=self.uavs, seed=self.seed, duration_s=self.max_duration_s, dt_s=self.dt_s,
                             mode=self.mode, hub=self.hub, spawn_rate_per_s=self.spawn_rate_per_s,
                             rotation=self.rotation, high_priority_share=self.high_priority_share,
                             record_trajectory=False)


# --------------------------------------------------------------------------- building a spec from flags and TOML
def _split(value) -> list:
    if isinstance(value, str):
        return [p.strip() for p in value.split(",") if p.strip()]
    if isinstance(value, (list, tuple)):
        return list(value)
    return [value]


def _parse_ints(value, name, where, problems, ranges=False):
    out = []
    for item in _split(value):
        if is_int(item):
            out.append(int(item))
            continue
        text = str(item).strip()
        try:
            if ranges and "-" in text.lstrip("-"):
                a, b = text.split("-", 1)
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                out.extend(range(lo, hi + 1))
            else:
                out.append(int(text))
        except ValueError:
            hint = " or a range such as 0-4" if ranges else ""
            problems.append(f"{where} {item!r} is not a whole number{hint}")
            return None
    return tuple(out)


def _parse_floats(value, name, where, problems):
    out = []
    for item in _split(value):
        try:
            if isinstance(item, bool):
                raise ValueError
            out.append(float(item))
        except (TypeError, ValueError):
            problems.append(f"{where} {item!r} is not a number")
            return None
    return tuple(out)


def _parse_number(value, name, where, problems):
    try:
        if isinstance(value, bool):
            raise ValueError
        return float(value)
    except (TypeError, ValueError):
        problems.append(f"{where} {value!r} is not a number of seconds")
        return None


def read_spec_file(path) -> tuple[dict, bool]:
    """The sweep keys of a TOML spec: its ``[sweep]`` table, or its top level when it has none.

    Returns the table and whether the file's top level holds other keys (then they are the run's
    parameters, as a ``--config`` file holds them).
    """
    from skydesign.params import read_config  # the same TOML reader and messages as --config

    data = read_config(path)
    if isinstance(data.get("sweep"), dict):
        rest = {k: v for k, v in data.items() if k != "sweep"}
        return dict(data["sweep"]), bool(rest)
    return dict(data), False


def _spec_value(key: str, raw, where: str, problems: list, base_dir=None):
    """One spec entry parsed (None after a problem); a relative ``network`` is under ``base_dir``."""
    if key == "network":
        path = str(raw)
        return str(Path(base_dir) / path) if base_dir is not None and not Path(path).is_absolute() else path
    if key in ("uavs", "seeds"):
        return _parse_ints(raw, key, where, problems, ranges=key == "seeds")
    if key == "spawn_rates_per_s":
        return _parse_floats(raw, key, where, problems)
    if key in ("modes", "hubs"):
        return tuple(str(v) for v in _split(raw))
    if key == "rotation":
        return str(raw)
    return _parse_number(raw, key, where, problems)


def spec_from_sources(flags: dict | None = None, table: dict | None = None, source: str = "spec",
                      base_dir=None) -> SweepSpec:
    """A validated `SweepSpec` from flags (strings, None = not given) over a TOML table over defaults.

    Flags take comma lists (``--uavs 10,20,40``, ``--seeds 0-4``). In the table, ``network`` is
    relative to the spec file's folder (``base_dir``). Every problem is reported at once.
    """
    flags = {k: v for k, v in (flags or {}).items() if v is not None}
    table = dict(table or {})
    problems: list[str] = []
    unknown = sorted(k for k in table if k not in SPEC_KEYS)
    if unknown:
        problems.append(f"{source}: unknown sweep key(s) {', '.join(unknown)}; the keys are {', '.join(SPEC_KEYS)}")
    values: dict = {}
    for origin in (table, flags):
        for key in SPEC_KEYS:
            if key not in origin:
                continue
            where = f"{source}: {key}" if origin is table else f"{FLAGS[key]}:"
            parsed = _spec_value(key, origin[key], where, problems, base_dir if origin is table else None)
            if parsed is not None:
                values[key] = parsed
    if values.get("spawn_rates_per_s") and "uavs" not in values:
        values["uavs"] = (40,)  # one count flown at every rate
    spec = SweepSpec(**values)
    problems += spec.problems()
    if problems:
        raise InputError(problems)
    return spec
