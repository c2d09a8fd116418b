"""No output may harm an input or a device; stdout and logs that scripts and CI can trust."""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import threading
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from conftest import write_graphml
from test_cli import HUB, HUB_EDGES

from skydesign import io
from skydesign.errors import InputError


def run(*args, cwd=None):
    """The CLI as its own process (stdout, devices and pipes are the point here), in a scratch folder
    so that default outputs never land in the checkout."""
    import tempfile

    cwd = cwd or tempfile.mkdtemp(prefix="skydesign-cli-")
    args = [str(Path(a).resolve()) if isinstance(a, Path) else str(a) for a in args]
    proc = subprocess.run([sys.executable, "-m", "skydesign", *args], capture_output=True, text=True, cwd=cwd)
    return proc.returncode, proc.stdout, proc.stderr


@pytest.fixture(scope="module")
def sized(tmp_path_factory):
    """A certified hub network and its folder."""
    folder = tmp_path_factory.mktemp("sized")
    path = write_graphml(folder / "hub.graphml", HUB, HUB_EDGES)
    out = folder / "hub.sized.graphml"
    code, _, err = run("size", path, "--no-report", "-q", "-o", out)
    assert code == 0, err
    return out


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


# --------------------------------------------------------------------------- outputs against inputs
@pytest.mark.parametrize("command, flag", [
    ("certify", "-o"), ("certify", "--json"), ("certify", "--report"), ("certify", "--geojson"),
    ("size", "--json"), ("size", "--report"), ("simulate", "--json"), ("simulate", "--report"),
])
def test_no_output_overwrites_the_network(tmp_path, sized, command, flag):
    net = tmp_path / "net.graphml"
    net.write_bytes(sized.read_bytes())
    before = net.read_bytes()
    extra = {"size": ["--no-simulate", "-o", tmp_path / "o.graphml"], "simulate": ["--uavs", "1"]}.get(command, [])
    code, _, err = run(command, net, "-q", *extra, flag, net)
    assert code == 2, err
    assert "is the input file" in err and "Traceback" not in err
    assert net.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["net.graphml"]


def test_output_through_a_symlink_or_a_hard_link_to_the_input_is_refused(tmp_path, sized):
    net = tmp_path / "net.graphml"
    net.write_bytes(sized.read_bytes())
    (tmp_path / "alias.json").symlink_to(net)
    os.link(net, tmp_path / "hard.json")
    before = net.read_bytes()
    for alias in ("alias.json", "hard.json"):
        code, _, err = run("certify", net, "-q", "--json", tmp_path / alias)
        assert code == 2 and "is the input file" in err, err
    assert net.read_bytes() == before


def test_config_is_never_overwritten(tmp_path, sized):
    cfg = tmp_path / "c.toml"
    cfg.write_text("r_a = 3.0\n")
    code, _, err = run("certify", sized, "--config", cfg, "-o", cfg)
    assert code == 2 and "is the input file" in err
    assert cfg.read_text() == "r_a = 3.0\n"


def test_sweep_outputs_never_overwrite_the_spec_or_the_network(tmp_path, sized):
    spec = tmp_path / "study.toml"
    spec.write_text(f'network = "{sized}"\nuavs = [1]\nseeds = [0]\n')
    before = spec.read_text()
    for flag in ("--json", "-o", "--report"):
        code, _, err = run("sweep", "--spec", spec, "--workers", "1", flag, spec)
        assert code == 2 and "is the input file" in err, (flag, err)
    code, _, err = run("sweep", "--spec", spec, "--workers", "1", "--json", sized)
    assert code == 2 and "is the input file" in err
    assert spec.read_text() == before


def test_two_outputs_to_one_file_are_refused(tmp_path, sized):
    out = tmp_path / "both"
    code, _, err = run("certify", sized, "-q", "-o", out, "--json", out)
    assert code == 2 and "is also the -o/--output file" in err
    assert not out.exists()


# --------------------------------------------------------------------------- devices, FIFOs, symlinks
def test_a_fifo_is_written_through_not_replaced(tmp_path, sized):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    code, _, err = run("certify", sized, "-q", "--format", "json", "-o", fifo)
    reader.join(30)
    assert code == 0, err
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert json.loads(got[0])["status"] == "certified"


def test_a_symlink_is_followed_and_kept(tmp_path, sized):
    real = tmp_path / "real.xml"
    real.write_text("old")
    os.chmod(real, 0o640)
    link = tmp_path / "link.xml"
    link.symlink_to(real)
    code, _, err = run("certify", sized, "-q", "--format", "junit", "-o", link)
    assert code == 0, err
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert ET.fromstring(real.read_text()).tag == "testsuites"
    assert stat.S_IMODE(real.stat().st_mode) == 0o640
    assert leftovers(tmp_path) == []


def test_a_character_device_is_written_through(tmp_path, monkeypatch):
    """The branch /dev/null takes, without touching /dev/null: a FIFO stands in for the device."""
    fifo = tmp_path / "device"
    os.mkfifo(fifo)
    real_stat = os.stat

    def as_char_device(path, *args, **kwargs):
        st = real_stat(path, *args, **kwargs)
        if Path(path) == fifo:
            return os.stat_result((stat.S_IFCHR | 0o666,) + tuple(st)[1:])
        return st

    monkeypatch.setattr(os, "stat", as_char_device)
    target = io.output_target(fifo)
    assert target.stream and not target.regular
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    io.write_text_atomic(fifo, "through\n")
    reader.join(10)
    assert got == [b"through\n"] and stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_dev_stdout_is_written_through(tmp_path, sized):
    code, out, err = run("certify", sized, "-q", "--format", "json", "-o", "/dev/stdout")
    assert code == 0, err
    assert json.loads(out)["status"] == "certified"


def test_block_devices_and_folders_are_refused():
    with pytest.raises(InputError, match="is a folder"):
        io.check_outputs([("--json", "/tmp")], [])
    blocks = [p for p in ("/dev/loop0", "/dev/sda", "/dev/vda", "/dev/nvme0n1") if Path(p).exists()]
    for block in blocks[:1]:
        with pytest.raises(InputError, match="block device"):
            io.check_outputs([("-o", block)], [])


# --------------------------------------------------------------------------- all or nothing
def test_every_output_is_checked_before_the_first_is_written(tmp_path):
    net = write_graphml(tmp_path / "hub.graphml", HUB, HUB_EDGES)
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    code, _, err = run("size", net, "-q", "--no-simulate", "-o", tmp_path / "ok.graphml", "--report", blocker / "r.html")
    assert code == 2 and "not-a-folder" in err, err
    assert not (tmp_path / "ok.graphml").exists()


def test_sigterm_removes_the_temporary_file(tmp_path, sized):
    """SIGTERM while an output is being written: exit 143, no hidden .tmp, no partial output."""
    out = tmp_path / "cert.txt"
    script = (
        "import os, signal, sys\n"
        "real = os.fsync\n"
        "def fsync(fd):\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    real(fd)\n"
        "os.fsync = fsync\n"
        "from skydesign.cli import main\n"
        f"main(['certify', {str(sized)!r}, '-q', '-o', {str(out)!r}])\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, proc.stderr
    assert "no output was left half-written" in proc.stderr
    assert leftovers(tmp_path) == [] and not out.exists()


# --------------------------------------------------------------------------- default names
def test_capacity_and_exact_designs_do_not_replace_the_least_design(tmp_path):
    net = write_graphml(tmp_path / "hub.graphml", HUB, HUB_EDGES)
    for extra in ([], ["--maximize-width"], ["--method", "exact"]):
        code, _, err = run("size", net, "-q", "--no-simulate", *extra, cwd=tmp_path)
        assert code == 0, err
    reports = tmp_path / "reports"
    assert sorted(p.name for p in reports.iterdir()) == [
        "hub.capacity.html", "hub.capacity.sized.graphml", "hub.exact.html", "hub.exact.sized.graphml",
        "hub.html", "hub.sized.graphml"]
    import networkx as nx

    assert nx.read_graphml(reports / "hub.sized.graphml").graph["r_AW"] == 9.0
    assert nx.read_graphml(reports / "hub.capacity.sized.graphml").graph["r_AW"] > 9.0


def test_a_second_size_with_its_own_output_keeps_the_first_report(tmp_path):
    net = write_graphml(tmp_path / "hub.graphml", HUB, HUB_EDGES)
    assert run("size", net, "-q", "--no-simulate", cwd=tmp_path)[0] == 0
    first = (tmp_path / "reports" / "hub.html").read_bytes()
    code, _, err = run("size", net, "-q", "--no-simulate", "--r-aw", "6", "-o", tmp_path / "narrow.sized.graphml", cwd=tmp_path)
    assert code == 0, err
    assert (tmp_path / "narrow.html").exists()
    assert (tmp_path / "reports" / "hub.html").read_bytes() == first


def test_a_second_sweep_with_its_own_table_keeps_the_first_report():
    from skydesign.sweep import default_outputs

    assert default_outputs("nets/city.graphml") == (Path("reports/city.sweep.csv"), Path("reports/city.sweep.html"))
    assert default_outputs("city.graphml", "out/other.csv") == (Path("out/other.csv"), Path("out/other.html"))
    assert default_outputs("city.graphml", None, "r/s.html") == (Path("r/city.sweep.csv"), Path("r/s.html"))


# --------------------------------------------------------------------------- stdout holds one document
@pytest.mark.parametrize("command, extra", [
    ("size", ["--no-report"]), ("certify", []), ("simulate", ["--uavs", "2"]),
])
@pytest.mark.parametrize("quiet", [[], ["-q"]])
def test_json_to_stdout_is_the_only_thing_on_stdout(tmp_path, sized, command, extra, quiet):
    if command == "size":
        extra = extra + ["-o", tmp_path / "o.graphml"]
    code, out, err = run(command, sized, "--json", "-", *quiet, *extra)
    assert code == 0, err
    assert json.loads(out)["status"] in ("feasible", "certified", "pass")
    if not quiet:
        assert f"skydesign {command}" in err  # the text summary went to stderr


@pytest.mark.parametrize("fmt", ["json", "junit", "github"])
def test_two_documents_on_stdout_are_refused(sized, fmt):
    code, out, err = run("certify", sized, "--format", fmt, "--json", "-")
    assert code == 2 and out == "" and "two documents" in err


def test_a_closed_stdout_ends_quietly_with_every_file_written(tmp_path):
    """``skydesign size ... | head``: the reader goes early; outputs are still written, the verdict kept."""
    net = write_graphml(tmp_path / "hub.graphml", HUB, HUB_EDGES)
    proc = subprocess.Popen([sys.executable, "-m", "skydesign", "size", str(net), "--no-simulate", "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(120) == 0, err
    assert "rror" not in err
    assert (tmp_path / "reports" / "hub.sized.graphml").exists() and (tmp_path / "reports" / "hub.html").exists()


# --------------------------------------------------------------------------- text for terminals and CI logs
INJECTED = "x\n::stop-commands::x"
PROPERTY = "q,file=src/main.py,line=1::"
BIDI = "b\u202eevil\u0085"


def hostile_hub(tmp_path, name="hub.graphml"):
    """The hub network with a hub id that injects a workflow command, and hostile termination ids."""
    nodes = {INJECTED: HUB["a"], PROPERTY: HUB["b"], BIDI: HUB["c"], "d": HUB["d"]}
    return write_graphml(tmp_path / name, nodes, [(INJECTED, PROPERTY), (INJECTED, BIDI), (INJECTED, "d")])


def github_unescape(text: str) -> str:
    for code, char in (("%3A", ":"), ("%2C", ","), ("%0D", "\r"), ("%0A", "\n"), ("%25", "%")):
        text = text.replace(code, char)
    return text


def test_github_annotations_are_escaped_per_githubs_rules(tmp_path):
    net = hostile_hub(tmp_path, "a,b:c%.graphml")
    code, out, err = run("certify", net, "--r-it", "15", "--r-is", "3.5", "--format", "github")
    assert code == 1, err
    lines = out.splitlines()
    assert all(line.startswith(("::error ", "::notice ")) for line in lines)
    errors = lines[:-1]
    assert len(errors) >= 2 and lines[-1].startswith("::notice ")
    for line in errors:
        head, message = line[len("::error "):].split("::", 1)
        properties = dict(item.split("=", 1) for item in head.split(","))
        assert sorted(properties) == ["file", "title"]
        assert github_unescape(properties["file"]) == str(net)
        assert "\n" not in github_unescape(message) and "\u202e" not in github_unescape(message)
    assert any("stop-commands" in line for line in errors)


def test_text_output_and_logs_show_control_and_bidi_characters_escaped(tmp_path):
    net = hostile_hub(tmp_path, "n\n::error file=x::fake.graphml")
    code, out, err = run("certify", net, "--r-it", "15", "--r-is", "3.5")
    assert code == 1
    code, out2, err2 = run("size", net, "--no-report", "-o", tmp_path / "o.graphml", "--r-aw", "250")
    assert code == 1
    for text in (out, err, out2, err2):
        assert not any(line.lstrip().startswith("::") for line in text.splitlines()), text
        assert "\u202e" not in text and "\u0085" not in text
    assert "x\\n::stop-commands::x" in out and "b\\u202eevil\\x85" in out
    assert "n\\n::error file=x::fake.graphml" in out2 + err2


def test_junit_is_well_formed_whatever_the_file_name(tmp_path, sized):
    net = tmp_path / "e\x1bvil\u202e.graphml"
    net.write_bytes(sized.read_bytes())
    code, out, err = run("certify", net, "--format", "junit")
    assert code == 0, err
    suite = ET.fromstring(out).find("testsuite")
    assert "e\\x1bvil\\u202e.graphml" in suite.get("name")


def test_a_file_name_that_is_not_utf8_is_no_internal_error(tmp_path, sized):
    folder = os.fsencode(tmp_path)
    net = folder + b"/caf\xe9.graphml"
    with open(net, "wb") as handle:
        handle.write(sized.read_bytes())
    outputs = [b"-o", folder + b"/j.xml", b"--format", b"junit", b"--json", folder + b"/c.json",
               b"--report", folder + b"/r.html"]
    proc = subprocess.run([os.fsencode(sys.executable), b"-m", b"skydesign", b"certify", net, *outputs],
                          capture_output=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "c.json").read_text())["input"]["path"].endswith("caf\\xe9.graphml")
    assert "caf\\xe9.graphml" in ET.fromstring((tmp_path / "j.xml").read_text()).find("testsuite").get("name")
    proc = subprocess.run([os.fsencode(sys.executable), b"-m", b"skydesign", b"certify", net], capture_output=True)
    assert proc.returncode == 0 and b"caf\\xe9.graphml" in proc.stdout, proc.stderr


def test_design_json_to_stdout_alone_and_never_over_its_inputs(tmp_path):
    import networkx as nx

    G = nx.Graph()
    for i in range(3):
        for j in range(3):
            G.add_node(f"{i}_{j}", x=250.0 * i, y=250.0 * j)
    G.add_edges_from((f"{i}_{j}", f"{i + 1}_{j}") for i in range(2) for j in range(3))
    G.add_edges_from((f"{i}_{j}", f"{i}_{j + 1}") for i in range(3) for j in range(2))
    streets = tmp_path / "streets.graphml"
    nx.write_graphml(G, streets)
    before = streets.read_bytes()
    code, _, err = run("design", streets, "-q", "--no-report", "-o", tmp_path / "d.graphml", "--json", streets)
    assert code == 2 and "is the input file" in err and streets.read_bytes() == before
    assert not (tmp_path / "d.graphml").exists()
    code, out, err = run("design", streets, "--no-report", "-o", tmp_path / "d.graphml", "--json", "-")
    assert code == 0, err
    assert json.loads(out)["status"] == "certified"
