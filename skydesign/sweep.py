"""Capacity studies: sweeps of simulations over traffic levels, seeds and flight modes.

A `SweepSpec` (validated up front, every problem at once) expands into `SweepTask` rows, one
simulation per (traffic level, seed, mode, hub). Each task is a pure function of its row and the
design: the traffic comes from ``numpy.random.default_rng(seed)``, so the same row gives the same
numbers whichever engine runs it. Engines: local processes (``concurrent.futures``) by default, or
an existing Dask distributed cluster given by its scheduler address (dask is imported only then).

The result is a tidy table, one row per run: the row's spec columns, every metric of the
docs/interface.md simulation block, and the measures of the macroscopic fundamental diagram:

* ``carriageway_km`` = 2 × (sum of the airway lengths) / 1000: every airway carries two carriageways
  (intersections are not counted);
* ``mean_in_flight`` = the number of UAVs airborne, averaged over the control steps of the run;
* ``density_per_km`` = ``mean_in_flight / carriageway_km`` (UAVs per km of carriageway);
* flux = ``throughput_per_min`` (routes completed per minute of simulated time, from the simulator);
* ``mean_speed_mps`` = (sum of the route lengths of the completed UAVs, node to node along the
  airway axes) / (sum of their travel times): the space-mean speed of the completed trips.

By Little's law, ``mean_in_flight × duration_s`` equals the total time spent airborne, which is
``completed × mean_travel_time_s`` when every UAV has landed (up to one step per UAV).
"""

from __future__ import annotations

import logging
import math
import os
import time
import uuid
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from skydesign.design import Design
from skydesign.errors import InputError, SkydesignError
from skydesign.io import network_stem
from skydesign.simulate import METRIC_KEYS, SwarmSettings, simulate
from skydesign.simulate.settings import HUB_MODES, MODES

log = logging.getLogger("skydesign")

INSTALL_HINT = 'pip install "skydesign[sweep]"'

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


class SweepFailure(SkydesignError):
    """The engine failed (cluster unreachable, worker lost beyond the retries): exit code 3."""


# --------------------------------------------------------------------------- the spec
def _is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


def _is_number(x) -> bool:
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

        if not require_network:
            pass
        elif not isinstance(self.network, (str, os.PathLike)) or not str(self.network):
            out.append("sweep network: no network given: pass NETWORK on the command line or network = \"FILE.graphml\" in the spec")
        elif not Path(self.network).is_file():
            out.append(f"sweep network: {self.network} is not a file: check the path")
        sequence("uavs", self.uavs, "--uavs", lambda v: _is_int(v) and v >= 1, "whole numbers >= 1")
        if self.spawn_rates_per_s is not None:
            sequence("spawn_rates_per_s", self.spawn_rates_per_s, "--spawn-rates", lambda v: _is_number(v) and v > 0,
                     "positive numbers (departures per second)")
            if hasattr(self.uavs, "__len__") and not isinstance(self.uavs, str) and len(self.uavs) > 1:
                out.append(f"sweep uavs = {list(self.uavs)}: with spawn rates as the traffic levels give one UAV count "
                           "(flown at every rate), e.g. --uavs 60; or drop the spawn rates to make the counts the levels")
        sequence("seeds", self.seeds, "--seeds", lambda v: _is_int(v) and v >= 0, "whole numbers >= 0")
        sequence("modes", self.modes, "--modes", lambda v: v in MODES, f"flight modes: {' and/or '.join(MODES)}")
        sequence("hubs", self.hubs, "--hubs", lambda v: v in HUB_MODES, f"hub modes: {' and/or '.join(HUB_MODES)}")
        if self.duration_s is not None and not (_is_number(self.duration_s) and self.duration_s > 0):
            out.append(f"sweep duration_s = {self.duration_s!r} must be a positive number of seconds (--duration)")
        if not (_is_number(self.dt_s) and self.dt_s > 0):
            out.append(f"sweep dt_s = {self.dt_s!r} must be a positive number of seconds (--dt)")
        if not out:  # the simulator's own checks (e.g. r_s against r_a), once per distinct message
            seen = set()
            for task in self.tasks()[:1]:
                for p in task.settings().problems(r_a):
                    if p not in seen:
                        seen.add(p)
                        out.append(p)
        return out

    def validated(self, r_a: float | None = None) -> "SweepSpec":
        problems = self.problems(r_a)
        if problems:
            raise InputError(problems)
        return self

    def tasks(self, name: str | None = None) -> tuple["SweepTask", ...]:
        """One task per (level, seed, mode, hub), numbered in that order (``name``: the network column)."""
        out = []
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


# --------------------------------------------------------------------------- one run
def flow_measures(design: Design, result) -> dict:
    """The fundamental-diagram measures of one simulation (see the module docstring)."""
    net = design.network
    carriageway_km = 2.0 * float(np.sum(net.length_m)) / 1000.0
    in_flight = np.asarray(result.series.get("in_flight", ()), dtype=float)
    mean_in_flight = float(in_flight.mean()) if in_flight.size else 0.0
    arrive = np.asarray(result.traffic.get("arrive_s", ()), dtype=float)
    spawn = np.asarray(result.traffic.get("spawn_s", ()), dtype=float)
    done = np.flatnonzero(np.isfinite(arrive) & np.isfinite(spawn))
    index = net.index
    routes = result.traffic.get("routes", ())
    route_m = np.array([float(np.linalg.norm(np.diff(net.xyz[[index[str(v)] for v in routes[i]]], axis=0), axis=1).sum())
                        for i in done])
    airborne_s = float(np.sum(arrive[done] - spawn[done])) if len(done) else 0.0
    return {
        "carriageway_km": carriageway_km,
        "mean_in_flight": mean_in_flight,
        "density_per_km": mean_in_flight / carriageway_km if carriageway_km > 0 else None,
        "mean_speed_mps": float(route_m.sum()) / airborne_s if airborne_s > 0 else None,
    }


def _clean(value, kind):
    if value is None:
        return None
    if kind is float:
        value = float(value)
        return value if math.isfinite(value) else None
    if kind is int:
        return int(value)
    return str(value)


def task_row(design: Design, task: SweepTask, result) -> dict:
    """The table row of one finished run."""
    m = result.metrics
    if int(m["uavs"]) != task.uavs:
        raise SkydesignError(f"{task.label}: the simulator flew {m['uavs']} UAVs, not {task.uavs}")
    row = {k: getattr(task, k) for k, _ in SPEC_COLUMNS}
    flow = flow_measures(design, result)
    for name, kind in columns()[len(SPEC_COLUMNS):]:
        value = flow[name] if name in flow else m.get(name)
        row[name] = _clean(value, kind)
    return row


def run_task(design: Design, task: SweepTask) -> dict:
    """Run one task: a pure function of (design, task); the traffic comes from ``default_rng(task.seed)``."""
    result = simulate(design, task.settings(), rng=np.random.default_rng(task.seed))
    return task_row(design, task, result)


# --------------------------------------------------------------------------- engines
_WORKER_DESIGN: Design | None = None


def _init_worker(design: Design) -> None:
    global _WORKER_DESIGN
    _WORKER_DESIGN = design
    logging.getLogger("skydesign").setLevel(logging.WARNING)  # one summary line per run would flood stderr
    import signal
    import warnings

    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the CLI's handler is for the main process only
    if not os.environ.get("SKYDESIGN_DEBUG"):
        warnings.simplefilter("ignore")  # as in the CLI: numpy/shapely warnings are not for the user
    from skydesign.simulate.kernel import use_one_thread

    use_one_thread()  # the processes are the parallelism


def _run_in_worker(task: SweepTask) -> dict:
    return run_task(_WORKER_DESIGN, task)


def _submission_order(tasks) -> list:
    """Largest runs first, so the slowest do not start last (the table keeps the run order)."""
    return sorted(tasks, key=lambda t: (-t.uavs, -(t.spawn_rate_per_s or 0.0), t.run))


def run_local(design: Design, tasks, workers: int | None = None, progress=None) -> list[dict]:
    """Run the tasks in local processes (``workers`` = 1: in this process). Rows in run order."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    workers = min(workers or os.cpu_count() or 1, max(len(tasks), 1))
    rows: dict = {}
    if workers == 1:
        logger = logging.getLogger("skydesign")
        for task in _submission_order(tasks):
            level = logger.level
            logger.setLevel(max(level, logging.WARNING))  # as in the workers: no line per run from the simulator
            try:
                rows[task.run] = run_task(design, task)
            finally:
                logger.setLevel(level)
            if progress:
                progress(len(rows), len(tasks), rows[task.run])
        return [rows[t.run] for t in tasks]
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker, initargs=(design,))
    try:
        futures = {pool.submit(_run_in_worker, t): t for t in _submission_order(tasks)}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                task = futures[fut]
                try:
                    rows[task.run] = fut.result()
                except BrokenProcessPool as exc:
                    raise SweepFailure(f"a local worker process died during {task.label} ({exc}); "
                                       "out of memory? try fewer --workers")
                if progress:
                    progress(len(rows), len(tasks), rows[task.run])
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
    return [rows[t.run] for t in tasks]


def scheduler_problems(address: str) -> list[str]:
    """What is wrong with a scheduler address (``tcp://HOST[:PORT]``), before dask is asked to connect."""
    scheme, sep, rest = address.partition("://")
    if not sep:
        return [f"--scheduler {address!r} is not an address: give the Dask scheduler's tcp://HOST:PORT"]
    if scheme == "tls":
        return [f"--scheduler {address!r}: TLS needs the cluster's certificates, which skydesign does not configure; "
                "give tcp://HOST:PORT on a trusted network (or through an SSH tunnel)"]
    if scheme != "tcp":
        return [f"--scheduler {address!r}: the {scheme}:// protocol is not one skydesign can reach a cluster by; "
                "give tcp://HOST:PORT"]
    host, port = rest, "8786"
    if rest.startswith("["):  # [IPv6]:PORT
        host, _, tail = rest[1:].partition("]")
        port = tail[1:] if tail.startswith(":") else port if not tail else "?"
    elif ":" in rest:
        host, port = rest.rsplit(":", 1)
    if not host or "/" in host or "/" in port:
        return [f"--scheduler {address!r} names no host: give tcp://HOST:PORT"]
    if not (port.isdigit() and 0 < int(port) < 65536):
        return [f"--scheduler {address!r}: the port must be a number from 1 to 65535, e.g. tcp://{host}:8786"]
    return []


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise InputError(f"--scheduler needs dask.distributed, which is not installed: {INSTALL_HINT}")
    return distributed


def run_dask(design: Design, tasks, scheduler, retries: int = 2, progress=None, timeout_s: float = 10.0) -> list[dict]:
    """Run the tasks on a Dask distributed cluster. Rows in run order.

    ``scheduler`` is the scheduler's address (``tcp://HOST:PORT``) or a ``distributed.Client``. The
    design is sent to every worker once. When a worker is lost, the scheduler reruns its tasks on
    others (up to dask's ``distributed.scheduler.allowed-failures``); a task that raises is retried
    ``retries`` times (e.g. a transient OSError on a worker). The workers need skydesign installed
    (same version).
    """
    distributed = _import_distributed()
    from concurrent.futures import CancelledError

    from distributed.comm.core import CommClosedError

    own = not isinstance(scheduler, distributed.Client)
    if own:
        try:
            client = distributed.Client(scheduler, timeout=timeout_s, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepFailure(f"cannot reach the Dask scheduler at {scheduler}: {exc}; "
                               "check the address (tcp://HOST:PORT) and that the scheduler is running")
    else:
        client = scheduler
    futures = []
    try:
        shared = client.scatter(design, broadcast=True, hash=False)
        token = uuid.uuid4().hex[:10]
        by_key = {}
        for task in _submission_order(tasks):
            fut = client.submit(run_task, shared, task, key=f"skydesign-sweep-{token}-{task.run}", retries=retries, pure=False)
            futures.append(fut)
            by_key[fut.key] = task
        rows: dict = {}
        for fut in distributed.as_completed(futures, loop=client.loop):
            task = by_key[fut.key]
            try:
                rows[task.run] = fut.result()
            except SkydesignError:
                raise
            except distributed.KilledWorker as exc:
                raise SweepFailure(f"{task.label}: the Dask workers running it died more often than the scheduler "
                                   f"allows ({exc}); check the workers' memory, or raise the dask setting "
                                   "distributed.scheduler.allowed-failures")
            except ModuleNotFoundError as exc:
                raise SweepFailure(f"the Dask workers cannot import {exc.name or 'a module'}: install skydesign "
                                   f"on every worker ({INSTALL_HINT}, same version as here)")
            except (OSError, CommClosedError, TimeoutError) as exc:
                raise SweepFailure(f"lost the Dask cluster during {task.label}: {exc}")
            except CancelledError:  # the client lost its scheduler and cancelled every future
                raise SweepFailure(f"lost the Dask scheduler at {scheduler} during {task.label} ({len(rows)} of "
                                   f"{len(tasks)} runs done, no table written): check that the scheduler is running, "
                                   "and rerun the sweep")
            if progress:
                progress(len(rows), len(tasks), rows[task.run])
        return [rows[t.run] for t in tasks]
    except (OSError, CommClosedError) as exc:
        raise SweepFailure(f"lost the Dask cluster at {scheduler}: {exc}")
    finally:
        for fut in futures:
            if not fut.done():
                fut.cancel()
        if own:
            client.close()


# --------------------------------------------------------------------------- the sweep
@dataclass(frozen=True, eq=False)
class SweepResult:
    """A finished sweep: the spec, one row per run (in run order), and where it ran.

    Attributes
    ----------
    spec : the `SweepSpec`.
    rows : tuple of dicts, one per run, keyed by `columns()`.
    design : the design every run flew.
    engine : ``local`` or ``dask``; ``engine_detail`` says more (workers, scheduler address).
    wall_s : seconds the whole sweep took.
    design_source : how the design was made (radii from the file, or sized).
    """

    spec: SweepSpec
    rows: tuple
    design: Design
    engine: str = "local"
    engine_detail: str = ""
    wall_s: float = 0.0
    design_source: str = "radii stored in the network file"
    columns: tuple = field(default_factory=lambda: tuple(name for name, _ in columns()))

    @property
    def passed(self) -> bool:
        """Whether every run's simulation check held."""
        return all(r["status"] == "pass" for r in self.rows)

    @property
    def status(self) -> str:
        return "pass" if self.passed else "fail"

    def column(self, name: str) -> list:
        return [r[name] for r in self.rows]

    def comparable_rows(self) -> list[dict]:
        """The rows without the wall-time columns: equal whichever engine ran them."""
        return [{k: v for k, v in r.items() if k not in WALL_COLUMNS} for r in self.rows]


def run_sweep(design: Design, spec: SweepSpec, workers: int | None = None, scheduler=None, retries: int = 2,
              progress=None, design_source: str = "radii stored in the network file",
              timeout_s: float = 10.0) -> SweepResult:
    """Run every task of ``spec`` on ``design``, locally (``workers``) or on Dask (``scheduler``).

    Parameters
    ----------
    design : the design every run flies.
    spec : `SweepSpec` (validated here, with the design's r_a).
    workers : local processes; None = ``os.cpu_count()``; 1 = in this process.
    scheduler : Dask scheduler address or ``distributed.Client``; None = local processes.
    retries : Dask retries of a task that raised (lost workers' tasks are rerun by the scheduler).
    progress : optional ``callable(done, total, row)``.
    """
    problems = spec.problems(design.params.r_a, require_network=False)
    if workers is not None and (not _is_int(workers) or workers < 1):
        problems.append(f"--workers {workers!r}: give a whole number >= 1")
    if not _is_int(retries) or retries < 0:
        problems.append(f"--retries {retries!r}: give a whole number >= 0")
    if isinstance(scheduler, str):
        problems += scheduler_problems(scheduler)
    if problems:
        raise InputError(problems)
    tasks = spec.tasks(None if spec.network else Path(design.network.source).name)
    wall0 = time.perf_counter()
    if scheduler is None:
        n = min(workers or os.cpu_count() or 1, len(tasks))
        log.info("sweep: %d runs on %d local process(es)", len(tasks), n)
        rows = run_local(design, tasks, workers, progress)
        engine, detail = "local", f"{n} processes" if n > 1 else "this process"
    else:
        log.info("sweep: %d runs on the Dask cluster at %s", len(tasks), scheduler)
        rows = run_dask(design, tasks, scheduler, retries, progress, timeout_s)
        address = scheduler if isinstance(scheduler, str) else getattr(getattr(scheduler, "scheduler", None), "address", None)
        engine, detail = "dask", f"scheduler {address or scheduler!r}"
    return SweepResult(spec=spec, rows=tuple(rows), design=design, engine=engine, engine_detail=detail,
                       wall_s=time.perf_counter() - wall0, design_source=design_source)


# --------------------------------------------------------------------------- summaries
@dataclass(frozen=True)
class LevelSummary:
    """One traffic level of one mode, across its seeds (mean, min and max)."""

    level: float
    runs: int
    passed: int
    density_per_km: tuple  # (mean, min, max); None where undefined
    throughput_per_min: tuple
    mean_speed_mps: tuple
    min_separation_m: float | None
    min_separation_cross_m: float | None
    collisions: int


@dataclass(frozen=True)
class ModeSummary:
    """A flight mode (mode/hub) across the levels, and its point of maximum flux."""

    mode: str
    hub: str
    levels: tuple
    max_flux_level: float | None
    max_flux_per_min: float | None
    max_flux_density_per_km: float | None

    @property
    def label(self) -> str:
        return f"{self.mode}/{self.hub}"

    @property
    def at_highest_level(self) -> bool:
        """The flux is largest at the highest traffic level tried (the capacity may lie beyond it)."""
        return len(self.levels) > 1 and self.max_flux_level == max(s.level for s in self.levels)


def _stats(values) -> tuple:
    v = np.array([x for x in values if x is not None], dtype=float)
    if not v.size:
        return (None, None, None)
    return (float(v.mean()), float(v.min()), float(v.max()))


def _min(values):
    v = [x for x in values if x is not None]
    return min(v) if v else None


def summarise(result: SweepResult) -> tuple[ModeSummary, ...]:
    """Per mode and level: the spread across seeds; per mode: the level of maximum mean flux."""
    out = []
    for mode in result.spec.modes:
        for hub in result.spec.hubs:
            levels = []
            for level in result.spec.levels:
                rows = [r for r in result.rows if r["mode"] == mode and r["hub"] == hub and r["level"] == float(level)]
                levels.append(LevelSummary(
                    level=float(level), runs=len(rows), passed=sum(r["status"] == "pass" for r in rows),
                    density_per_km=_stats(r["density_per_km"] for r in rows),
                    throughput_per_min=_stats(r["throughput_per_min"] for r in rows),
                    mean_speed_mps=_stats(r["mean_speed_mps"] for r in rows),
                    min_separation_m=_min(r["min_separation_m"] for r in rows),
                    min_separation_cross_m=_min(r["min_separation_cross_m"] for r in rows),
                    collisions=sum(r["collisions"] or 0 for r in rows)))
            flux = [(s.throughput_per_min[0], k) for k, s in enumerate(levels) if s.throughput_per_min[0] is not None]
            best = levels[max(flux)[1]] if flux else None
            out.append(ModeSummary(mode=mode, hub=hub, levels=tuple(levels),
                                   max_flux_level=best.level if best else None,
                                   max_flux_per_min=best.throughput_per_min[0] if best else None,
                                   max_flux_density_per_km=best.density_per_km[0] if best else None))
    return tuple(out)


def summary_text(result: SweepResult, source: str) -> str:
    """The lines ``skydesign sweep`` prints."""
    n = len(result.rows)
    passed = sum(r["status"] == "pass" for r in result.rows)
    lines = [f"skydesign sweep {source}: {result.status.upper()}: {passed}/{n} runs passed every simulation check "
             f"({result.engine}, {result.engine_detail}, {result.wall_s:.1f} s)"]
    for m in summarise(result):
        if m.max_flux_per_min is None:
            lines.append(f"  {m.label}: no route completed")
            continue
        what = "UAVs" if result.spec.level_kind == "uavs" else "departures/s"
        dens = "n/a" if m.max_flux_density_per_km is None else f"{m.max_flux_density_per_km:.3g} UAVs/km"
        lines.append(f"  {m.label}: max flux {m.max_flux_per_min:.3g} UAVs/min at density {dens} ({m.max_flux_level:g} {what})"
                     + ("; the highest level tried, so not yet saturated: try more traffic" if m.at_highest_level else ""))
    for r in result.rows:
        if r["status"] != "pass":
            lines.append(f"  fail: run {r['run']} ({r['uavs']} UAVs, seed {r['seed']}, {r['mode']}/{r['hub']}): "
                         f"{r['completed']}/{r['uavs']} completed, {r['collisions']} collisions, "
                         f"{r['containment_violations']} containment and {r.get('lane_violations') or 0} lane violations"
                         + _below_r_a(r))
    return "\n".join(lines) + "\n"


def _below_r_a(row: dict) -> str:
    """``, ... below r_a`` for a run whose cross-carriageway or opposite-direction clearance failed."""
    r_a = row.get("r_a_m")
    out = ""
    for key, what in (("min_separation_cross_m", "between carriageways"),
                      ("min_separation_opposite_m", "opposite directions in intersections")):
        value = row.get(key)
        if value is not None and r_a is not None and value <= r_a:
            out += f", {value:.3f} m {what} (r_a = {r_a:g} m)"
    return out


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
        if _is_int(item):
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
            raw = origin[key]
            where = f"{source}: {key}" if origin is table else f"{FLAGS[key]}:"
            if key == "network":
                path = str(raw)
                if origin is table and base_dir is not None and not Path(path).is_absolute():
                    path = str(Path(base_dir) / path)
                values[key] = path
            elif key in ("uavs", "seeds"):
                parsed = _parse_ints(raw, key, where, problems, ranges=key == "seeds")
                if parsed is not None:
                    values[key] = parsed
            elif key == "spawn_rates_per_s":
                parsed = _parse_floats(raw, key, where, problems)
                if parsed is not None:
                    values[key] = parsed
            elif key in ("modes", "hubs"):
                values[key] = tuple(str(v) for v in _split(raw))
            elif key == "rotation":
                values[key] = str(raw)
            else:
                parsed = _parse_number(raw, key, where, problems)
                if parsed is not None:
                    values[key] = parsed
    if values.get("spawn_rates_per_s") and "uavs" not in values:
        values["uavs"] = (40,)  # one count flown at every rate
    spec = SweepSpec(**values)
    problems += spec.problems()
    if problems:
        raise InputError(problems)
    return spec


# --------------------------------------------------------------------------- the table on disk
def table_csv(result: SweepResult) -> str:
    """The table as CSV: a header of `columns()`, empty cells for undefined values."""
    import csv
    import io

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(result.columns)
    for row in result.rows:
        writer.writerow(["" if row[c] is None else repr(row[c]) if isinstance(row[c], float) else row[c]
                         for c in result.columns])
    return buffer.getvalue()


def _pyarrow():
    try:
        import pyarrow
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        raise InputError(f"a .parquet table needs pyarrow, which is not installed: {INSTALL_HINT}, or write .csv")
    return pyarrow


def table_arrow(result: SweepResult):
    """The table as a ``pyarrow.Table`` with typed, nullable columns."""
    pa = _pyarrow()
    types = {int: pa.int64(), float: pa.float64(), str: pa.string()}
    kinds = dict(columns())
    return pa.table({c: pa.array([r[c] for r in result.rows], type=types[kinds.get(c, float)]) for c in result.columns})


def is_parquet(path) -> bool:
    return str(path).lower().endswith(".parquet")


def default_outputs(network, output=None, report=None) -> tuple[Path, Path]:
    """The table and the report of a sweep, named by what they hold.

    Defaults ``reports/<stem>.sweep.csv`` and ``reports/<stem>.sweep.html``; given only ``-o FILE``,
    the report is FILE's name with ``.html``, beside it (a second study never replaces the first's
    report); given only ``--report``, the table is ``<stem>.sweep.csv`` beside the report.
    """
    stem = network_stem(Path(network).name)
    if report:
        report_file = Path(report)
    elif output:
        report_file = Path(output).with_suffix(".html")
    else:
        report_file = Path("reports") / f"{stem}.sweep.html"
    table_file = Path(output) if output else report_file.parent / f"{stem}.sweep.csv"
    return table_file, report_file


def check_output(path) -> None:
    """Before a long sweep: the table's format is available and its folder writable."""
    import tempfile

    if is_parquet(path):
        _pyarrow()
    folder = Path(path).parent if str(Path(path).parent) else Path(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".skydesign-write-check-"):
            pass
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror or exc}; choose a writable folder")


def write_table(path, result: SweepResult) -> None:
    """Write the table atomically: Parquet when ``path`` ends in .parquet, CSV otherwise."""
    from skydesign.io import write_bytes_atomic, write_text_atomic

    if is_parquet(path):
        import io

        pq = _pyarrow().parquet
        buffer = io.BytesIO()
        pq.write_table(table_arrow(result), buffer)
        write_bytes_atomic(path, buffer.getvalue())
    else:
        write_text_atomic(path, table_csv(result))


def sweep_json(result: SweepResult) -> dict:
    """The JSON result: the usual header, then the spec, the engine, the per-mode summary and every run."""
    from skydesign.formats import base_json

    d = result.design
    out = base_json(d.network, d.params, "sweep", result.status)
    out["sweep"] = {
        "spec": result.spec.to_dict(),
        "engine": result.engine,
        "engine_detail": result.engine_detail,
        "design": result.design_source,
        "wall_s": result.wall_s,
        "columns": list(result.columns),
        "modes": [{"mode": m.mode, "hub": m.hub, "max_flux_per_min": m.max_flux_per_min,
                   "max_flux_density_per_km": m.max_flux_density_per_km, "max_flux_level": m.max_flux_level}
                  for m in summarise(result)],
        "runs": [dict(r) for r in result.rows],
    }
    return out


__all__ = ["INSTALL_HINT", "SPEC_COLUMNS", "WALL_COLUMNS", "LevelSummary", "ModeSummary", "SweepFailure",
           "SweepResult", "SweepSpec", "SweepTask", "check_output", "columns", "flow_measures", "read_spec_file",
           "run_dask", "run_local", "run_sweep", "scheduler_problems", "run_task", "spec_from_sources", "summarise", "summary_text",
           "default_outputs", "sweep_json", "table_arrow", "table_csv", "task_row", "write_table"]
