"""Capacity sweeps (skydesign.sweep): the same table from every engine (local processes, this process,
a Dask LocalCluster, the CLI on that cluster), the spec's validation, the flow measures against numbers
derived by hand, the report's maximum-flux mark, and the CLI's exit codes and output files."""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
import tempfile

import numpy as np
import pytest
from conftest import write_graphml

from skydesign import pipeline
from skydesign.errors import InputError
from skydesign.simulate import METRIC_KEYS
from skydesign.sweep import (
    WALL_COLUMNS,
    SweepSpec,
    columns,
    run_sweep,
    spec_from_sources,
    summarise,
    table_csv,
)

ARM_M = 60.0  # a T: a hub with three 60 m airways to three airports, so every route is 120 m long
NODES = {"h": (0, 0), "a": (ARM_M, 0), "b": (0, ARM_M), "c": (-ARM_M, 0)}
EDGES = [("h", "a"), ("h", "b"), ("h", "c")]
LEVELS, SEEDS, HUBS = (2, 4), (0, 1), ("rotary", "direct")
#: No dashboard; the scheduler's small HTTP server (health checks) on a free port, not on a busy 8787.
NO_DASHBOARD = dict(dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})


def run_cli(*args, cwd=None, env=None):
    """The CLI in a scratch folder (default outputs never land in the checkout)."""
    cwd = cwd or tempfile.mkdtemp(prefix="skydesign-sweep-")
    proc = subprocess.run([sys.executable, "-m", "skydesign", "sweep", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, env=env)
    return proc.returncode, proc.stdout, proc.stderr


def comparable(rows):
    return [{k: v for k, v in r.items() if k not in WALL_COLUMNS} for r in rows]


def read_csv_rows(path):
    """CSV rows typed back by the table's column types (empty cell = None)."""
    kinds = dict(columns())
    with open(path, newline="") as f:
        return [{k: None if v == "" else kinds[k](v) for k, v in row.items()} for row in csv.DictReader(f)]


@pytest.fixture(scope="module")
def t_file(tmp_path_factory):
    return write_graphml(tmp_path_factory.mktemp("sweep") / "tee.graphml", NODES, EDGES)


@pytest.fixture(scope="module")
def design(t_file):
    net, params, _ = pipeline.load(t_file)
    return pipeline.simulation_design(net, params, size_first=True)


@pytest.fixture(scope="module")
def spec(t_file):
    return SweepSpec(network=str(t_file), uavs=LEVELS, seeds=SEEDS, modes=("highway",), hubs=HUBS)


@pytest.fixture(scope="module")
def local(design, spec):
    """The reference table: the default engine, two local processes."""
    return run_sweep(design, spec, workers=2)


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp", host="127.0.0.1",
                                  **NO_DASHBOARD) as c:
        yield c


# ----------------------------------------------------------------------------- engines
def test_dask_local_cluster_gives_the_same_table(design, spec, local, cluster):
    result = run_sweep(design, spec, scheduler=cluster.scheduler_address)
    assert result.engine == "dask" and local.engine == "local"
    assert len(result.rows) == len(spec.tasks()) == len(LEVELS) * len(SEEDS) * len(HUBS)
    assert result.comparable_rows() == local.comparable_rows()
    assert all(r["wall_s"] > 0 for r in result.rows)  # measured, only left out of the comparison


def test_a_lost_worker_changes_nothing(design, spec, local):
    """A worker process killed mid-run: the scheduler reruns its runs elsewhere, the table is the same."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, **NO_DASHBOARD) as c, \
            distributed.Client(c) as client:
        killed = []

        def kill_a_busy_worker(done, total, row):
            if killed:
                return
            busy = {w for w, keys in client.processing().items() if keys}
            for nanny in c.workers.values():
                if nanny.worker_address in busy:
                    nanny.process.process.kill()
                    killed.append(nanny.worker_address)
                    return

        result = run_sweep(design, spec, scheduler=client, progress=kill_a_busy_worker)
    assert killed, "no worker was busy after the first run: nothing was tested"
    assert result.comparable_rows() == local.comparable_rows()


def test_cli_on_the_cluster_writes_the_same_csv(t_file, local, cluster, tmp_path):
    out = tmp_path / "runs.csv"
    code, stdout, stderr = run_cli(t_file, "--size", "--uavs", "2,4", "--seeds", "0-1", "--hubs", "rotary,direct",
                                   "--scheduler", cluster.scheduler_address, "-o", out, "--no-report")
    assert code == 0, stderr
    assert "8/8 runs passed" in stdout and "dask" in stdout
    assert "sweep: 8/8 runs done" in stderr  # progress on stderr
    assert comparable(read_csv_rows(out)) == local.comparable_rows()
    assert out.read_text().splitlines()[0].split(",") == list(local.columns)


# ----------------------------------------------------------------------------- the table and its numbers
def test_table_has_spec_columns_every_metric_and_flow_measures(local, spec):
    cols = set(local.columns)
    assert set(METRIC_KEYS) <= cols
    assert {"level", "seed", "mode", "hub", "density_per_km", "mean_in_flight", "mean_speed_mps", "carriageway_km"} <= cols
    got = sorted((r["uavs"], r["seed"], r["mode"], r["hub"]) for r in local.rows)
    assert got == sorted((n, s, "highway", h) for n in LEVELS for s in SEEDS for h in HUBS)
    assert [r["run"] for r in local.rows] == list(range(len(local.rows)))
    assert local.passed and all(r["status"] == "pass" for r in local.rows)


def test_flux_density_and_speed_against_the_runs_own_metrics(local):
    carriageway_km = 2 * 3 * ARM_M / 1000  # three airways, two carriageways each
    route_m = 2 * ARM_M  # airport - hub - airport, node to node
    for r in local.rows:
        assert r["carriageway_km"] == pytest.approx(carriageway_km, rel=1e-12)
        assert r["density_per_km"] == pytest.approx(r["mean_in_flight"] / carriageway_km, rel=1e-12)
        # flux: routes completed per simulated minute
        assert r["throughput_per_min"] == pytest.approx(r["completed"] * 60.0 / r["duration_s"], rel=1e-12)
        # every route is 120 m: the space-mean speed is 120 m over the mean travel time
        assert r["mean_speed_mps"] == pytest.approx(route_m / r["mean_travel_time_s"], rel=1e-9)
        # Little's law: UAVs airborne x time = the sum of the travel times, up to one step per UAV
        airborne_uav_s = r["mean_in_flight"] * r["duration_s"]
        assert abs(airborne_uav_s - r["completed"] * r["mean_travel_time_s"]) <= r["uavs"] * r["dt_s"] + 1e-9
    # more UAVs in the same network: denser
    for hub in HUBS:
        dens = [np.mean([r["density_per_km"] for r in local.rows if r["hub"] == hub and r["uavs"] == n]) for n in LEVELS]
        assert dens[1] > dens[0]


def test_csv_text_round_trips(local, tmp_path):
    path = tmp_path / "t.csv"
    path.write_text(table_csv(local))
    assert read_csv_rows(path) == [dict(r) for r in local.rows]


# ----------------------------------------------------------------------------- the report
def test_report_marks_the_density_of_maximum_flux(local):
    from skydesign.report import render_sweep_html

    html = render_sweep_html(local)
    assert "<script" not in html and "http://" not in html.replace("http://www.w3.org/2000/svg", "")
    for hub in HUBS:
        rows = [r for r in local.rows if r["hub"] == hub]
        flux = {n: np.mean([r["throughput_per_min"] for r in rows if r["uavs"] == n]) for n in LEVELS}
        best = max(flux, key=flux.get)
        density = np.mean([r["density_per_km"] for r in rows if r["uavs"] == best])
        mark = re.search(rf'data-key="max-flux-highway-{hub}" data-x="([^"]+)" data-y="([^"]+)"', html)
        assert mark, f"no maximum-flux mark for highway/{hub}"
        assert float(mark.group(1)) == pytest.approx(density, rel=1e-5)
        assert float(mark.group(2)) == pytest.approx(flux[best], rel=1e-5)
        assert f'data-key="max-flux-row-highway-{hub}"' in html
    assert html.count('aria-label="throughput vs density"') == 1
    assert html.count('aria-label="mean speed vs density"') == 1
    assert 'aria-label="separation minima per traffic level"' in html
    m = {s.hub: s for s in summarise(local)}
    assert m["rotary"].levels[0].min_separation_m == min(r["min_separation_m"] for r in local.rows
                                                         if r["hub"] == "rotary" and r["uavs"] == LEVELS[0])


# ----------------------------------------------------------------------------- the spec
def test_spec_reports_every_problem_at_once(tmp_path):
    bad = SweepSpec(network=str(tmp_path / "missing.graphml"), uavs=(0, 5, 5), seeds=(-1,), modes=("train",),
                    hubs=("square",), duration_s=-2.0, dt_s=0.0)
    with pytest.raises(InputError) as info:
        bad.validated()
    text = "\n".join(info.value.problems)
    assert len(info.value.problems) == 7
    for needle in ("missing.graphml is not a file", "uavs: 0 is not allowed", "seeds: -1", "'train'", "'square'",
                   "duration_s = -2.0", "dt_s = 0.0"):
        assert needle in text


def test_spec_spawn_rates_need_one_uav_count(t_file):
    with pytest.raises(InputError, match="give one UAV count"):
        SweepSpec(network=str(t_file), uavs=(5, 10), spawn_rates_per_s=(0.5, 1.0)).validated()
    spec = SweepSpec(network=str(t_file), uavs=(5,), spawn_rates_per_s=(0.5, 1.0), seeds=(3,)).validated()
    tasks = spec.tasks()
    assert [(t.level_kind, t.level, t.uavs, t.spawn_rate_per_s) for t in tasks] == [("spawn_rate", 0.5, 5, 0.5),
                                                                                     ("spawn_rate", 1.0, 5, 1.0)]
    assert tasks[1].settings().spawn_rate_per_s == 1.0 and tasks[1].settings().seed == 3


def test_spec_from_flags_over_toml(t_file):
    table = {"network": t_file.name, "uavs": [10, 20], "seeds": "0-3", "modes": ["highway", "waypoint"], "dt_s": 0.1}
    spec = spec_from_sources({"uavs": "5,7", "hubs": "direct", "duration_s": 30.0}, table, source="s.toml",
                             base_dir=t_file.parent)
    assert spec.network == str(t_file)  # relative to the spec file
    assert spec.uavs == (5, 7) and spec.seeds == (0, 1, 2, 3) and spec.hubs == ("direct",)
    assert spec.modes == ("highway", "waypoint") and spec.dt_s == 0.1 and spec.duration_s == 30.0
    assert len(spec.tasks()) == 2 * 4 * 2
    with pytest.raises(InputError) as info:
        spec_from_sources({"seeds": "a"}, {"network": str(t_file), "uavz": [1]}, source="s.toml")
    assert any("unknown sweep key(s) uavz" in p for p in info.value.problems)
    assert any("--seeds: 'a' is not a whole number" in p for p in info.value.problems)


# ----------------------------------------------------------------------------- CLI
def test_cli_spec_file_parquet_report_json_in_this_process(t_file, local, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    spec_file = tmp_path / "study.toml"
    spec_file.write_text(f'r_a = 3.0\n[sweep]\nnetwork = "{t_file}"\nuavs = [2, 4]\nseeds = [0, 1]\n'
                         'hubs = ["rotary", "direct"]\n')
    out, report, js = tmp_path / "runs.parquet", tmp_path / "study.html", tmp_path / "study.json"
    code, stdout, stderr = run_cli("--spec", spec_file, "--size", "--workers", "1", "-o", out, "--report", report,
                                   "--json", js, "-q")
    assert code == 0, stderr
    assert stderr == ""  # --quiet
    rows = pq.read_table(out).to_pylist()
    assert comparable(rows) == local.comparable_rows()
    assert 'data-key="max-flux-highway-rotary"' in report.read_text()
    data = json.loads(js.read_text())
    assert data["status"] == "pass" and len(data["sweep"]["runs"]) == 8 and data["parameters"]["r_a"] == 3.0


def test_cli_exit_1_when_a_run_fails(t_file, tmp_path):
    out = tmp_path / "short.csv"
    code, stdout, stderr = run_cli(t_file, "--size", "--uavs", "2", "--seeds", "0", "--duration", "2",
                                   "--workers", "1", "-o", out, "--no-report")
    assert code == 1, stderr
    assert "FAIL" in stdout and "0/2 completed" in stdout
    (row,) = read_csv_rows(out)
    assert row["status"] == "fail" and row["completed"] == 0


def test_cli_exit_2_on_bad_input_and_never_overwrites_the_input(t_file, tmp_path):
    code, _, stderr = run_cli("--uavs", "0,x", "--modes", "fly", "--workers", "0")
    assert code == 2
    assert "no network given" in stderr and "'x' is not a whole number" in stderr and "'fly'" in stderr
    assert "--workers 0" in stderr and "Traceback" not in stderr
    before = t_file.read_bytes()
    code, _, stderr = run_cli(t_file, "--size", "-o", t_file, "--no-report")
    assert code == 2 and "never overwrites its input" in stderr
    assert t_file.read_bytes() == before


def test_cli_exit_2_without_dask_says_how_to_install(t_file, tmp_path):
    fake = tmp_path / "nodask" / "distributed"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text("raise ImportError('no dask here')\n")
    env = {**__import__("os").environ, "PYTHONPATH": str(fake.parent)}
    code, _, stderr = run_cli(t_file, "--size", "--scheduler", "tcp://127.0.0.1:8786", env=env)
    assert code == 2
    assert 'pip install "skydesign[sweep]"' in stderr


def test_cli_exit_3_when_the_scheduler_is_unreachable(t_file):
    code, _, stderr = run_cli(t_file, "--size", "--uavs", "2", "--seeds", "0", "--scheduler", "tcp://127.0.0.1:9",
                              "--scheduler-timeout", "0.5", "--no-report")
    assert code == 3
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in stderr and "Traceback" not in stderr
