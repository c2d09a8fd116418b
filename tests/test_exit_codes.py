"""The exit-code contract everywhere: bad input exits 2 with one message, never a traceback or 3."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
import shapely
from conftest import cli, write_graphml
from test_cli import HUB, HUB_EDGES

from skydesign import io
from skydesign.errors import InputError
from skydesign.io import graphml as graphml_reader


def one_error(err: str) -> str:
    lines = [line for line in err.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1 and "Traceback" not in err and "this is a bug" not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def hub(tmp_path_factory):
    return write_graphml(tmp_path_factory.mktemp("hub") / "hub.graphml", HUB, HUB_EDGES)


# --------------------------------------------------------------------------- parameters and config
@pytest.mark.parametrize("flag, value, words", [
    ("--r-it", "inf", "finite number"), ("--r-it", "nan", "finite number"), ("--r-it", "-5", "must be > 0"),
    ("--r-it", "0", "must be > 0"), ("--r-is", "-1", "must be >= 0"), ("--r-is", "-inf", "finite number"),
])
@pytest.mark.parametrize("command", ["certify", "simulate"])
def test_uniform_radii_must_be_finite_and_not_negative(hub, command, flag, value, words):
    other = {"--r-it": ("--r-is", "4"), "--r-is": ("--r-it", "20")}[flag]
    code, _, err = cli(command, hub, "-q", flag, value, *other)
    assert code == 2
    assert flag in one_error(err) and words in err


@pytest.mark.parametrize("command", ["certify", "simulate", "sweep"])
def test_config_radius_that_is_not_a_number(tmp_path, hub, command):
    cfg = tmp_path / "c.toml"
    cfg.write_text('r_it = "abc"\nr_is = 4.0\n')
    code, _, err = cli(command, hub, "-q", "--config", cfg, *(["--no-report", "--uavs", "1"] if command == "sweep" else []))
    assert code == 2
    assert "r_it = 'abc'" in one_error(err) and "c.toml" in err


def test_deeply_nested_toml(tmp_path, hub):
    cfg = tmp_path / "deep.toml"
    cfg.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    code, _, err = cli("certify", hub, "--config", cfg)
    assert code == 2 and "nests arrays or tables too deeply" in one_error(err)
    spec = tmp_path / "deep_spec.toml"
    spec.write_text("uavs = " + "[" * 5000 + "]" * 5000 + "\n")
    code, _, err = cli("sweep", hub, "--spec", spec, "--no-report")
    assert code == 2 and "too deeply" in one_error(err)


# --------------------------------------------------------------------------- the scheduler
@pytest.mark.parametrize("address, words", [
    ("nonsense", "is not an address"), ("tcp://", "names no host"), ("inproc://x", "the inproc:// protocol"),
    ("tls://10.0.0.1:8786", "TLS needs the cluster's certificates"), ("tcp://host:99999", "the port must be"),
    ("tcp://host:http", "the port must be"),
])
def test_bad_scheduler_addresses_exit_2(tmp_path, hub, address, words):
    code, _, err = cli("sweep", hub, "--size", "--uavs", "2", "--seeds", "0", "--no-report", "-o", tmp_path / "t.csv",
                       "--scheduler", address, "--scheduler-timeout", "1")
    assert code == 2 and words in one_error(err)


def test_a_bad_scheduler_address_leaves_no_exception_at_exit(hub):
    proc = subprocess.run([sys.executable, "-m", "skydesign", "sweep", str(hub), "--size", "--uavs", "2", "--seeds", "0",
                           "--no-report", "--scheduler", "tcp://", "--scheduler-timeout", "1"],
                          capture_output=True, text=True, cwd=hub.parent, timeout=120)
    assert proc.returncode == 2
    assert "names no host" in one_error(proc.stderr) and "Exception ignored" not in proc.stderr


CLUSTER = """
import time, distributed
cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1",
                                   dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
print(cluster.scheduler_address, flush=True)
while True:
    time.sleep(1)
"""


@pytest.mark.slow
def test_a_scheduler_that_dies_mid_sweep_is_one_message(tmp_path):
    pytest.importorskip("distributed")
    net = Path(__file__).resolve().parent.parent / "cases" / "city16.graphml"
    cluster = subprocess.Popen([sys.executable, "-c", CLUSTER], stdout=subprocess.PIPE, text=True)
    try:
        address = cluster.stdout.readline().strip()
        sweep = subprocess.Popen([sys.executable, "-m", "skydesign", "sweep", str(net), "--size", "--uavs", "2,3",
                                  "--seeds", "0-5", "--scheduler", address, "--scheduler-timeout", "2", "--no-report",
                                  "-o", str(tmp_path / "t.csv")], stderr=subprocess.PIPE, text=True, cwd=tmp_path)
        seen = []
        for line in sweep.stderr:
            seen.append(line)
            if "runs done" in line:
                cluster.kill()
                break
        err = "".join(seen) + sweep.stderr.read()
        assert sweep.wait(120) == 3
    finally:
        cluster.kill()
    assert "lost the Dask scheduler" in one_error(err) and "ERROR" not in err
    assert not (tmp_path / "t.csv").exists()


# --------------------------------------------------------------------------- library warnings
HEAD = ('<?xml version="1.0"?><graphml xmlns="http://graphml.graphdrawing.org/xmlns">'
        '<key id="x" for="node" attr.name="x" attr.type="double"/><key id="y" for="node" attr.name="y" attr.type="double"/>'
        '<key id="g" for="edge" attr.name="geometry" attr.type="string"/><graph edgedefault="undirected">')


def node(nid, x, y, inner=""):
    return f'<node id="{nid}">{inner}<data key="x">{x}</data><data key="y">{y}</data></node>'


def graphml(path, *parts):
    path.write_text(HEAD + "".join(parts) + "</graph></graphml>")
    return path


def test_networkx_and_numpy_warnings_do_not_reach_stderr(tmp_path):
    port = graphml(tmp_path / "port.graphml", node("a", 0, 0, '<port name="p"/>'), node("b", 300, 0),
                   '<edge source="a" target="b"/>')
    proc = subprocess.run([sys.executable, "-m", "skydesign", "certify", str(port), "--r-it", "20", "--r-is", "4", "-q"],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    huge = graphml(tmp_path / "huge.graphml", node("a", 0, 1e200), node("b", 300, -1e200), node("c", -300, 0),
                   node("d", 300, 0), '<edge source="a" target="b"/><edge source="c" target="d"/>')
    proc = subprocess.run([sys.executable, "-m", "skydesign", "certify", str(huge), "--r-it", "20", "--r-is", "4", "-q"],
                          capture_output=True, text=True)
    assert "Warning" not in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


# --------------------------------------------------------------------------- duplicate ids
def test_duplicate_node_ids_are_refused(tmp_path):
    path = graphml(tmp_path / "dup.graphml", node("a", 0, 0), node("a", 300, 0), node("b", 300, 300),
                   '<edge source="a" target="b"/>')
    code, _, err = cli("certify", path, "--r-it", "20", "--r-is", "4")
    assert code == 2 and "node id(s) 'a' are declared more than once" in one_error(err)


def test_duplicate_key_ids_are_refused(tmp_path):
    text = HEAD.replace('<graph edgedefault', '<key id="x" for="node" attr.name="z" attr.type="double"/><graph edgedefault')
    path = tmp_path / "dupkey.graphml"
    path.write_text(text + node("a", 0, 0) + node("b", 300, 0) + '<edge source="a" target="b"/></graph></graphml>')
    code, _, err = cli("certify", path, "--r-it", "20", "--r-is", "4")
    assert code == 2 and "key id(s) 'x' are declared more than once" in one_error(err)


# --------------------------------------------------------------------------- element caps
def test_element_count_is_capped_before_parsing(monkeypatch):
    data = b'<graphml xmlns="http://graphml.graphdrawing.org/xmlns"><graph>' + b"<node/>" * 2000 + b"</graph></graphml>"
    assert io.count_elements(data) == 2002
    monkeypatch.setattr(graphml_reader, "MAX_INPUT_ELEMENTS", 2001)
    with pytest.raises(InputError, match="2,002 XML elements, over the limit of 2,001.*SKYDESIGN_MAX_INPUT_ELEMENTS"):
        io.parse_graph(data)
    monkeypatch.setattr(graphml_reader, "MAX_INPUT_ELEMENTS", 2002)
    with pytest.raises(InputError, match="2000 <node> element.s. have no id") as excinfo:
        io.parse_graph(data)
    assert "XML elements" not in str(excinfo.value)


def test_59_mb_of_empty_nodes_is_refused_at_once():
    """7.4 M empty <node/> elements (59 MB) would cost 2.5 GB parsed: refused by the default cap."""
    data = b'<graphml xmlns="http://graphml.graphdrawing.org/xmlns"><graph>' + b"<node/>\n" * 7_400_000 + b"</graph></graphml>"
    with pytest.raises(InputError, match="over the limit of 5,000,000"):
        io.parse_graph(data)


def test_element_cap_is_configurable(tmp_path, hub):
    env = {**os.environ, "SKYDESIGN_MAX_INPUT_ELEMENTS": "10"}
    proc = subprocess.run([sys.executable, "-m", "skydesign", "certify", str(hub), "--r-it", "20", "--r-is", "4"],
                          capture_output=True, text=True, env=env)
    assert proc.returncode == 2 and "SKYDESIGN_MAX_INPUT_ELEMENTS" in one_error(proc.stderr)


# --------------------------------------------------------------------------- prepare
def zigzag(n: int, amplitude_m: float = 3.0, step_m: float = 0.5) -> np.ndarray:
    xy = np.column_stack([np.arange(n) * step_m, np.where(np.arange(n) % 2, amplitude_m, -amplitude_m)])
    xy[[0, -1], 1] = 0.0
    return xy


def test_simplify_equals_shapely_on_short_lines_and_stays_within_tolerance_on_long_ones():
    from skydesign.prepare.simplify import MAX_RUN_VERTICES, simplify_lines

    rng = np.random.default_rng(0)
    short = [shapely.linestrings(np.cumsum(rng.normal(size=(k, 2)) * 5, axis=0)) for k in (2, 3, 50, MAX_RUN_VERTICES)]
    expected = shapely.simplify(np.array(short, dtype=object), 2.0, preserve_topology=False)
    assert all(shapely.equals_exact(simplify_lines(np.array(short, dtype=object), 2.0), expected, 0.0))
    walk = shapely.linestrings(np.cumsum(rng.normal(size=(5 * MAX_RUN_VERTICES + 7, 2)), axis=0))
    out = simplify_lines(np.array([walk], dtype=object), 2.0)[0]
    assert shapely.get_num_coordinates(out) < shapely.get_num_coordinates(walk)
    assert shapely.hausdorff_distance(out, walk) <= 2.0 + 1e-9
    assert np.array_equal(shapely.get_coordinates(out)[[0, -1]], shapely.get_coordinates(walk)[[0, -1]])
    zig = shapely.linestrings(zigzag(3 * MAX_RUN_VERTICES))
    out = simplify_lines(np.array([zig], dtype=object), 2.0)[0]
    assert shapely.hausdorff_distance(out, zig) <= 2.0 + 1e-9


@pytest.mark.slow
def test_prepare_of_a_60000_vertex_zigzag_does_not_crash(tmp_path):
    xy = zigzag(60_000)
    wkt = "LINESTRING (" + ", ".join(f"{x:.2f} {y:.2f}" for x, y in xy) + ")"
    path = graphml(tmp_path / "zz.graphml", node("a", 0, 0), node("b", xy[-1, 0], 0),
                   f'<edge source="a" target="b"><data key="g">{wkt}</data></edge>')
    proc = subprocess.run(["bash", "-c", f'ulimit -v 8000000; exec "{sys.executable}" -m skydesign prepare "{path}" -q '
                           f'-o "{tmp_path / "out.graphml"}"'], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert io.read_graph(tmp_path / "out.graphml").graph.number_of_edges() >= 1


def lonlat_grid(path, crs=None):
    nodes = {f"n{i}_{j}": (24.93 + 0.001 * i, 60.16 + 0.0005 * j) for i in range(5) for j in range(5)}
    edges = [(f"n{i}_{j}", f"n{i + 1}_{j}") for i in range(4) for j in range(5)]
    edges += [(f"n{i}_{j}", f"n{i}_{j + 1}") for i in range(5) for j in range(4)]
    return write_graphml(path, nodes, edges, graph_attrs={"crs": crs} if crs else None)


def test_prepare_exits_2_when_nothing_is_left_and_suggests_the_crs(tmp_path):
    path = lonlat_grid(tmp_path / "ll.graphml")
    code, _, err = cli("prepare", path, "-q", "-o", tmp_path / "out.graphml")
    assert code == 2
    assert "nothing is left" in one_error(err) and "--crs EPSG:4326" in err
    assert not (tmp_path / "out.graphml").exists()
    code, _, err = cli("prepare", path, "-q", "--crs", "EPSG:4326", "-o", tmp_path / "out.graphml")
    assert code == 0, err
    assert nx.read_graphml(tmp_path / "out.graphml").number_of_edges() == 40


@pytest.mark.parametrize("vertex", ["100 nan", "inf 5", "100 -inf"])
def test_prepare_refuses_non_finite_wkt_vertices(tmp_path, vertex):
    path = graphml(tmp_path / "nan.graphml", node("a", 0, 0), node("b", 300, 0), node("c", 300, 300),
                   f'<edge source="a" target="b"><data key="g">LINESTRING (0 0, {vertex}, 200 5, 300 0)</data></edge>',
                   '<edge source="b" target="c"/>')
    code, _, err = cli("prepare", path, "-o", tmp_path / "out.graphml")
    assert code == 2
    assert "edge a-b has a geometry vertex that is not a finite point" in one_error(err)
    assert "Warning" not in err


def test_prepare_says_each_warning_and_its_summary_once(tmp_path):
    nodes = {"a": (0, 0, 0), "b": (300, 0, 5), "c": (300, 300, 10)}
    path = write_graphml(tmp_path / "z.graphml", nodes, [("a", "b"), ("b", "c")])
    for quiet in ([], ["-q"]):
        code, out, err = cli("prepare", path, *quiet, "-o", tmp_path / "out.graphml")
        assert code == 0, err
        text = out + err
        assert text.count("node z values from 0 to 10 are ignored") == 1, text
        assert text.count("prepared 3 nodes") == (0 if quiet else 1), text
