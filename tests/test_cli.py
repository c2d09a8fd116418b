"""The command line: bad input exits 2 with a message, round trips, formats, exit codes.

The commands run in this process (`conftest.cli`); tests/test_exit_codes.py and tests/test_outputs.py
run them as processes where the process is the point (signals, pipes, the exit status itself).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import networkx as nx
import pytest
from conftest import cli, write_graphml

HUB = {"a": (0, 0), "b": (300, 0), "c": (0, 300), "d": (-300, 20)}
HUB_EDGES = [("a", "b"), ("a", "c"), ("a", "d")]


def graphml(tmp_path, text, name="net.graphml"):
    path = tmp_path / name
    path.write_text(text)
    return path


HEAD = '<?xml version="1.0"?>\n<graphml xmlns="http://graphml.graphdrawing.org/xmlns">\n'
KEYS = '<key id="x" for="node" attr.name="x" attr.type="double"/><key id="y" for="node" attr.name="y" attr.type="double"/>\n'


@pytest.mark.parametrize(
    "body, message",
    [
        ('<graph edgedefault="undirected"><node id="a"><data key="x">0</data></node><node id="b"><data key="x">5</data><data key="y">0</data></node><edge source="a" target="b"/></graph>',
         "node 'a' has no y coordinate"),
        ('<graph edgedefault="undirected"><node id="a"><data key="x">NaN</data><data key="y">0</data></node><node id="b"><data key="x">50</data><data key="y">0</data></node><edge source="a" target="b"/></graph>',
         "not a finite number"),
        ('<graph edgedefault="undirected"><node id="a"><data key="x">0</data><data key="y">0</data></node><node id="b"><data key="x">50</data><data key="y">0</data></node><edge source="a" target="a"/><edge source="a" target="b"/></graph>',
         "self-loop"),
        ('<graph edgedefault="undirected"><node id="a"><data key="x">0</data><data key="y">0</data></node><node id="b"><data key="x">0</data><data key="y">0</data></node><edge source="a" target="b"/></graph>',
         "zero length"),
        ('<graph edgedefault="directed"><node id="a"><data key="x">0</data><data key="y">0</data></node><node id="b"><data key="x">50</data><data key="y">0</data></node><edge source="a" target="b"/><edge source="a" target="b"/></graph>',
         "appears more than once"),
        ('<graph edgedefault="undirected"><node id="a"><data key="x">0</data><data key="y">0</data></node><edge source="a" target="ghost"/></graph>',
         "refers to node 'ghost', which is not declared"),
        ('<graph edgedefault="undirected"></graph>', "has no airways"),
    ],
)
def test_bad_networks_exit_2_with_message(tmp_path, body, message):
    path = graphml(tmp_path, HEAD + KEYS + body + "</graphml>")
    for command in ("size", "certify"):
        code, out, err = cli(command, path, "--no-report" if command == "size" else "--quiet")
        assert code == 2, (command, err)
        assert message in err
        assert "Traceback" not in err


def test_each_of_two_self_loops_at_one_node_is_named_by_its_key(tmp_path):
    body = ('<graph edgedefault="directed"><node id="a"><data key="x">0</data><data key="y">0</data></node>'
            '<node id="b"><data key="x">50</data><data key="y">0</data></node><edge source="a" target="b"/>'
            '<edge id="0" source="a" target="a"/><edge id="1" source="a" target="a"/></graph>')
    code, _, err = cli("certify", graphml(tmp_path, HEAD + KEYS + body + "</graphml>"))
    assert code == 2
    assert "edge a-a (key 0) is a self-loop" in err and "edge a-a (key 1) is a self-loop" in err


def test_every_problem_reported_at_once(tmp_path):
    body = ('<graph edgedefault="undirected"><node id="a"><data key="x">0</data></node><node id="b"><data key="x">0</data><data key="y">0</data></node>'
            '<edge source="b" target="b"/><edge source="a" target="b"/></graph>')
    code, _, err = cli("certify", graphml(tmp_path, HEAD + KEYS + body + "</graphml>"))
    assert code == 2 and "no y coordinate" in err and "self-loop" in err


@pytest.mark.parametrize(
    "text, message",
    [
        ('<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;">]><graphml xmlns="http://graphml.graphdrawing.org/xmlns">&lol2;</graphml>', "DTD"),
        ('<?xml version="1.0"?><!DOCTYPE x [<!ENTITY xxe SYSTEM "file:///etc/passwd">]><graphml>&xxe;</graphml>', "DTD"),
        ("this is not xml", "not well-formed XML"),
        ("<root/>", "not GraphML"),
        ("", "is empty"),
    ],
)
def test_hostile_or_broken_files_exit_2(tmp_path, text, message):
    code, _, err = cli("certify", graphml(tmp_path, text))
    assert code == 2 and message in err and "Traceback" not in err


def test_binary_junk_exits_2(tmp_path):
    path = tmp_path / "junk.graphml"
    path.write_bytes(bytes(range(256)) * 10)
    code, _, err = cli("certify", path)
    assert code == 2 and "binary" in err


def test_missing_file_and_bad_parameters(tmp_path):
    code, _, err = cli("certify", tmp_path / "nope.graphml")
    assert code == 2 and "cannot read" in err
    path = write_graphml(tmp_path / "hub.graphml", HUB, HUB_EDGES)
    code, _, err = cli("size", path, "--r-a", "-1", "--no-report")
    assert code == 2 and "r_a = -1 m must be positive" in err
    code, _, err = cli("size", path, "--method", "bogus")
    assert code == 2


def test_sloped_airway_is_refused(tmp_path):
    path = write_graphml(tmp_path / "s.graphml", {"a": (0, 0, 0), "b": (100, 0, 20)}, [("a", "b")])
    code, _, err = cli("certify", path, "--r-it", "20", "--r-is", "4")
    assert code == 2 and "climbs +20.000 m" in err


def test_crossing_airways_are_a_design_error(tmp_path):
    path = write_graphml(tmp_path / "x.graphml", {"a": (-300, 0), "b": (300, 0), "c": (0, -300), "d": (0, 300)}, [("a", "b"), ("c", "d")])
    code, out, err = cli("size", path, "--no-report", "-o", tmp_path / "x.sized.graphml")
    assert code == 1
    assert "cross without a node" in out


def test_size_then_certify_round_trip(tmp_path):
    path = write_graphml(tmp_path / "hub.graphml", HUB, HUB_EDGES, graph_attrs={"note": "kept"})
    sized = tmp_path / "hub.sized.graphml"
    code, out, err = cli("size", path, "--no-report", "-o", sized, "--json", tmp_path / "size.json")
    assert code == 0, err
    data = json.loads((tmp_path / "size.json").read_text())
    assert data["status"] == "feasible" and data["method"] == "paper"
    G = nx.read_graphml(sized)
    assert G.graph["note"] == "kept" and G.graph["r_a"] == 3.0 and G.graph["method"] == "paper"
    assert {"r_IT", "h_IT", "kind", "x", "y"} <= set(G.nodes["a"])
    code, out, err = cli("certify", sized, "--json", "-")
    assert code == 0, err + out
    cert = json.loads(out[out.index("{"):]) if not out.startswith("{") else json.loads(out)
    assert cert["status"] == "certified"


def test_radius_3_percent_under_its_bound_fails_at_that_node(tmp_path):
    path = write_graphml(tmp_path / "hub.graphml", HUB, HUB_EDGES)
    sized = tmp_path / "hub.sized.graphml"
    assert cli("size", path, "--no-report", "-o", sized)[0] == 0
    G = nx.read_graphml(sized)
    G.nodes["a"]["r_IT"] = (G.nodes["a"]["r_IT"] - 0.001) * 0.97
    bad = tmp_path / "bad.graphml"
    nx.write_graphml(G, bad)
    code, out, err = cli("certify", bad, "--method", "paper", "--format", "json")
    assert code == 1
    data = json.loads(out)
    assert data["status"] == "not_certified"
    worst = data["violations"][0]
    assert worst["rule"] == "P3" and worst["where"]["node"] == "a"
    assert worst["required"] > worst["actual"]


def test_input_is_never_overwritten(tmp_path):
    path = write_graphml(tmp_path / "hub.graphml", HUB, HUB_EDGES)
    before = path.read_bytes()
    code, _, err = cli("size", path, "-o", path, "--no-report")
    assert code == 2 and "never overwrites its input" in err
    assert path.read_bytes() == before


def test_junit_and_github_formats(tmp_path):
    path = write_graphml(tmp_path / "hub.graphml", HUB, HUB_EDGES)
    code, out, _ = cli("certify", path, "--r-it", "15", "--r-is", "3.5", "--format", "junit")
    assert code == 1
    import xml.etree.ElementTree as ET

    root = ET.fromstring(out)
    cases = root.findall(".//testcase")
    names = [c.get("name") for c in cases]
    assert len(names) == len(set(names)) and len(names) > 5
    failed = [c for c in cases if c.find("failure") is not None]
    assert failed and "required" in failed[0].find("failure").text
    code, out, _ = cli("certify", path, "--r-it", "15", "--r-is", "3.5", "--format", "github")
    lines = out.strip().splitlines()
    assert code == 1 and lines[0].startswith("::error file=") and lines[-1].startswith("::notice")


def test_parameter_precedence(tmp_path):
    path = write_graphml(tmp_path / "hub.graphml", HUB, HUB_EDGES, graph_attrs={"r_a": 2.0, "r_AW": 5.0})
    cfg = tmp_path / "p.toml"
    cfg.write_text("r_AW = 6.0\nh_AW = 7.0\n")
    code, out, err = cli("size", path, "--config", cfg, "--h-aw", "8", "--no-report", "--json", "-", "-q")
    data = json.loads(out[out.index("{\n"):])
    assert data["parameters"] == {"r_a": 2.0, "r_AW": 6.0, "h_AW": 8.0, "r_t": 0.0, "margin": 0.001}
    cfg.write_text("r_aw = 6.0\n")
    code, _, err = cli("size", path, "--config", cfg, "--no-report")
    assert code == 2 and "unknown key(s) r_aw" in err


def test_lonlat_warning_and_crs(tmp_path):
    nodes = {"a": (24.9370245, 60.1643249), "b": (24.9404286, 60.164349)}
    path = write_graphml(tmp_path / "ll.graphml", nodes, [("a", "b")])
    code, out, err = cli("size", path, "--no-report", "-o", tmp_path / "o.graphml")
    assert "look like longitude/latitude" in err and "--crs EPSG:4326" in err
    code, out, err = cli("size", path, "--no-report", "-o", tmp_path / "o.graphml", "--crs", "EPSG:4326", "--json", "-", "-q")
    data = json.loads(out[out.index("{\n"):])
    # 0.0034041 degrees of longitude at 60.164 N: pyproj's geodesic says about 189 m
    from pyproj import Geod

    geod = Geod(ellps="WGS84")
    _, _, dist = geod.inv(*nodes["a"], *nodes["b"])
    assert data["airways"][0]["length"] == pytest.approx(dist, rel=1e-4)


def test_version():
    """``python -m skydesign`` is the command line (the module's entry point, in its own process)."""
    proc = subprocess.run([sys.executable, "-m", "skydesign", "--version"], capture_output=True, text=True)
    assert proc.returncode == 0 and "skydesign" in proc.stdout


def test_the_package_and_the_command_line_start_without_the_numerical_libraries():
    """``import skydesign`` and ``skydesign --help`` import no numpy, networkx, pyproj, shapely or scipy (a
    tenth of a second, not half a second); each public name is then the one its module defines."""
    code = ("import sys, skydesign, skydesign.cli\n"
            "from click.testing import CliRunner\n"
            "assert CliRunner().invoke(skydesign.cli.main, ['--help']).exit_code == 0\n"
            "print(sorted(m for m in ('numpy', 'networkx', 'pyproj', 'shapely', 'scipy') if m in sys.modules))\n"
            "from skydesign import Design, InputError, Network, Params, read_network\n"
            "import skydesign.design, skydesign.errors, skydesign.network, skydesign.params\n"
            "print(Design is skydesign.design.Design, InputError is skydesign.errors.InputError,\n"
            "      Network is skydesign.network.Network, Params is skydesign.params.Params,\n"
            "      read_network is skydesign.network.read_network, hasattr(skydesign, 'nope'))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == ["[]", "True True True True True False"]


def test_simulate_size_first_refuses_an_infeasible_network():
    net = Path(__file__).resolve().parent.parent / "cases" / "flight_experiment.graphml"
    code, out, err = cli("simulate", net, "--size", "--uavs", "2", "-q")
    assert code == 2
    assert "is infeasible with these parameters" in err and "run skydesign size to see why" in err
    assert "Traceback" not in err


def test_simulate_reads_the_method_from_the_file_and_flags_an_uncertified_geometry(tmp_path):
    """The flight over a file sized with --method exact is judged by the exact check (the
    file's graph attribute), and a flight over radii that do not certify says so (stdout, stderr, JSON)."""
    net = write_graphml(tmp_path / "hub.graphml", HUB, HUB_EDGES)
    sized = tmp_path / "hub.sized.graphml"
    code, _, err = cli("size", net, "--method", "exact", "-o", sized, "--no-report", "-q")
    assert code == 0, err
    code, out, err = cli("simulate", sized, "--uavs", "2", "--json", "-")
    data = json.loads(out)
    assert data["geometry"] == {"method": "exact", "certified": True, "violations": 0}
    assert "UNCERTIFIED" not in err and "uncertified" not in err
    code, out, err = cli("simulate", net, "--r-it", "12", "--r-is", "3.1", "--uavs", "2", "--json", "-")
    data = json.loads(out)  # the summary line goes to stderr when stdout holds the JSON
    assert data["geometry"]["certified"] is False and data["geometry"]["violations"] > 0
    assert "over an UNCERTIFIED geometry" in err
    assert "The flight is over an uncertified geometry" in err
    assert "closer than 2 r_s = 2 m" in err
