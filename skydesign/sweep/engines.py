"""Running the tasks: in this process, in local processes (``concurrent.futures``) or on an existing
Dask distributed cluster (imported only then). Each task is a pure function of its row and the
design, so the same row gives the same numbers whichever engine runs it."""

from __future__ import annotations

import logging
import math
import os
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skydesign.design import Design
from skydesign.errors import InputError, SkydesignError
from skydesign.simulate import simulate
from skydesign.sweep.spec import SPEC_COLUMNS, WALL_COLUMNS, SweepSpec, SweepTask, columns, is_int

log = logging.getLogger("skydesign")


INSTALL_HINT = 'pip install "skydesign[sweep]"'


class SweepFailure(SkydesignError):
    """The engine failed (cluster unreachable, worker lost beyond the retries): exit code 3."""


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


#: The design a worker process runs its tasks on (set once by `_init_worker`, the pool's initializer).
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
    assert _WORKER_DESIGN is not None  # the pool runs _init_worker in each process before any task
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


def import_distributed():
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
    distributed = import_distributed()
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
    if workers is not None and (not is_int(workers) or workers < 1):
        problems.append(f"--workers {workers!r}: give a whole number >= 1")
    if not is_int(retries) or retries < 0:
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
