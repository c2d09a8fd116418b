"""CI certification as users wire it: several files per call, SARIF 2.1.0, the job summary, the config
file search, the composite GitHub Action run locally, and the pre-commit hook."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
from action_local import run_action
from conftest import cli, polar, write_graphml

REPO = Path(__file__).resolve().parents[1]
SCHEMA = Path(__file__).parent / "schemas" / "sarif-schema-2.1.0.json"
CROSS = {"h": (0, 0), **{k: polar(400, a) for k, a in zip("abcd", (0, 90, 180, 270))}}
CROSS_EDGES = [("h", k) for k in "abcd"]
# at r_a = 3, r_AW = h_AW = 9, r_IS = 4 (w = 11, A = 3 + sqrt(9^2 + 22^2) = 26.77 m) P3 asks at the hub of a
# right-angle cross r_IT > sqrt(11^2 + (A / (2 sin 45°))^2) = 21.893 m for the 4 pairs at 90° and
# sqrt(11^2 + (A / 2)^2) = 17.325 m for the 2 at 180°: 40 m passes, 12 m fails all 6
GOOD_R_IT, BAD_R_IT = 40.0, 12.0


def cross(path, r_IT, **graph_attrs):
    return write_graphml(path, CROSS, CROSS_EDGES, graph_attrs=graph_attrs, node_attrs={k: {"r_IT": r_IT} for k in CROSS},
                         edge_attrs={e: {"r_IS": 4.0} for e in CROSS_EDGES})


@pytest.fixture
def nets(tmp_path):
    cross(tmp_path / "good.graphml", GOOD_R_IT)
    cross(tmp_path / "bad.graphml", BAD_R_IT)
    (tmp_path / "broken.graphml").write_text("<graphml>", encoding="utf-8")
    return tmp_path


def sarif_errors(log: dict) -> list[str]:
    schema = json.loads(SCHEMA.read_text(encoding="utf-8"))
    validator = jsonschema.Draft4Validator(schema, format_checker=jsonschema.Draft4Validator.FORMAT_CHECKER)
    return [f"{'/'.join(map(str, e.path))}: {e.message}" for e in validator.iter_errors(log)]


# --------------------------------------------------------------------------- several files
@pytest.mark.parametrize("files, code", [
    (["good.graphml"], 0),
    (["good.graphml", "good.graphml"], 0),
    (["good.graphml", "bad.graphml"], 1),
    (["bad.graphml", "good.graphml"], 1),
    (["good.graphml", "broken.graphml", "bad.graphml"], 2),
    (["missing.graphml", "good.graphml"], 2),
])
def test_several_files_exit_with_the_worst_code(nets, files, code):
    got, out, err = cli("certify", *files, cwd=nets)
    assert got == code, err
    if len(files) > 1:
        summary = [line for line in out.splitlines() if not line.startswith(" ")]
        assert [line.split(":")[0] for line in summary[:-1]] == files  # one line per file, in order
        assert summary[-1].startswith(f"skydesign certify: {len(files)} networks: {files.count('good.graphml')} certified")
        assert "Traceback" not in err


def test_several_files_name_each_verdict_and_the_violation(nets):
    code, out, _ = cli("certify", "good.graphml", "bad.graphml", "broken.graphml", "--method", "paper", cwd=nets)
    lines = out.splitlines()
    assert code == 2
    assert lines[0].startswith("good.graphml: CERTIFIED (")
    assert lines[1].startswith("bad.graphml: NOT CERTIFIED (") and "6 failed" in lines[1]
    assert "P3[hub h: airways h-a,h-b]" in out and "more than 21.893 m" in out  # the worst violation, its bound above
    assert any(line.startswith("broken.graphml: ERROR: ") for line in lines)


def test_several_files_json_junit_and_refused_single_file_outputs(nets):
    code, out, _ = cli("certify", "good.graphml", "bad.graphml", "--format", "json", cwd=nets)
    data = json.loads(out)
    assert code == 1 and data["exit_code"] == 1 and data["status"] == "not_certified"
    assert [f["status"] for f in data["files"]] == ["certified", "not_certified"]
    code, out, _ = cli("certify", "good.graphml", "broken.graphml", "--format", "junit", cwd=nets)
    import xml.etree.ElementTree as ET

    suites = ET.fromstring(out).findall("testsuite")
    assert code == 2 and len(suites) == 2 and suites[1].get("errors") == "1"
    code, _, err = cli("certify", "good.graphml", "bad.graphml", "--report", "r.html", cwd=nets)
    assert code == 2 and "--report-dir" in err and not (nets / "r.html").exists()


def test_report_dir_holds_one_report_per_file(nets):
    (nets / "sub").mkdir()
    cross(nets / "sub" / "good.graphml", GOOD_R_IT)
    code, _, err = cli("certify", "good.graphml", "bad.graphml", "sub/good.graphml", "--report-dir", "out", cwd=nets)
    assert code == 1, err
    assert sorted(p.name for p in (nets / "out").iterdir()) == ["bad.html", "good.html", "sub__good.html"]
    shutil.copy(nets / "good.graphml", nets / "net.html")  # a network whose report would land on it
    before = (nets / "net.html").read_bytes()
    code, _, err = cli("certify", "net.html", "bad.graphml", "--report-dir", ".", cwd=nets)
    assert code == 2 and "is the input file" in err and (nets / "net.html").read_bytes() == before


# --------------------------------------------------------------------------- config file search
def test_config_is_found_from_the_working_directory_upward(nets):
    cross(nets / "wide.graphml", GOOD_R_IT)
    deep = nets / "a" / "b"
    deep.mkdir(parents=True)
    (nets / "pyproject.toml").write_text('[project]\nname = "x"\n\n[tool.skydesign]\nr_a = 2.5\n', encoding="utf-8")
    _, out, _ = cli("certify", nets / "good.graphml", "--format", "json", cwd=deep)
    assert json.loads(out)["parameters"]["r_a"] == 2.5
    (nets / "a" / "skydesign.toml").write_text("r_a = 4.0\n", encoding="utf-8")  # nearer: wins
    _, out, err = cli("certify", nets / "good.graphml", "--format", "json", cwd=deep)
    assert json.loads(out)["parameters"]["r_a"] == 4.0
    explicit = nets / "mine.toml"
    explicit.write_text("[skydesign]\nr_a = 3.5\n", encoding="utf-8")
    _, out, _ = cli("certify", nets / "good.graphml", "--format", "json", "--config", explicit, cwd=deep)
    assert json.loads(out)["parameters"]["r_a"] == 3.5
    _, out, _ = cli("certify", nets / "good.graphml", "--format", "json", "--r-a", "1", cwd=deep)
    assert json.loads(out)["parameters"]["r_a"] == 1.0
    (nets / "a" / "skydesign.toml").write_text("r_aa = 4.0\n", encoding="utf-8")
    code, _, err = cli("certify", nets / "good.graphml", cwd=deep)
    assert code == 2 and "unknown key(s) r_aa" in err and "skydesign.toml" in err


def test_prepare_and_design_find_the_config_too(tmp_path):
    """The --config default (the project's file found upward) holds for every command that takes it."""
    streets = REPO / "tests" / "fixtures" / "streets_osmnx_utm.graphml"
    (tmp_path / "skydesign.toml").write_text("r_a = 2.5\n", encoding="utf-8")
    deep = tmp_path / "a"
    deep.mkdir()
    code, out, err = cli("prepare", streets, "-o", tmp_path / "p.graphml", "--json", "-", "-q", cwd=deep)
    assert code == 0, err
    assert json.loads(out)["parameters"]["r_a"] == 2.5
    code, out, err = cli("design", streets, "--no-report", "-o", tmp_path / "d.graphml", "--json", "-", "-q", cwd=deep)
    assert code == 0, err
    assert json.loads(out)["parameters"]["r_a"] == 2.5


def test_a_pyproject_without_the_table_is_passed_over(nets):
    (nets / "pyproject.toml").write_text('[project]\nname = "skydesign-user"\n', encoding="utf-8")
    code, out, err = cli("certify", "good.graphml", "--format", "json", cwd=nets)
    assert code == 0 and json.loads(out)["parameters"]["r_a"] == 3.0, err


# --------------------------------------------------------------------------- SARIF
def test_sarif_is_valid_and_has_one_result_per_violation(nets):
    code, out, err = cli("certify", "good.graphml", "bad.graphml", "broken.graphml", "--format", "sarif",
                         "--json", "result.json", cwd=nets)
    log = json.loads(out)
    assert code == 2 and sarif_errors(log) == []
    results = json.loads((nets / "result.json").read_text())["files"]
    bad = results[1]
    run_ = log["runs"][0]
    errors = [r for r in run_["results"] if r["level"] == "error"]
    notes = [r for r in run_["results"] if r["level"] == "note"]
    assert len(errors) == len(bad["violations"]) and len(notes) == len(bad["paper"]["violations"]) > 0
    rules = run_["tool"]["driver"]["rules"]
    assert {r["id"] for r in rules} >= {"P1", "P2", "P3", "P4", "C1", "C2", "C3", "C4", "T", "V", "X"}
    for result in run_["results"]:
        rule = rules[result["ruleIndex"]]
        assert rule["id"] == result["ruleId"] and rule["help"]["text"] and rule["shortDescription"]["text"]
        location = result["locations"][0]
        assert location["physicalLocation"]["artifactLocation"]["uri"] == "bad.graphml"
        assert location["physicalLocation"]["region"]["startLine"] >= 1  # GitHub code scanning needs a line
    p3 = next(r for r in notes if r["ruleId"] == "P3")
    assert [loc["name"] for loc in p3["locations"][0]["logicalLocations"]][:1] == ["h"]
    hub_line = next(i for i, line in enumerate((nets / "bad.graphml").read_text().splitlines(), 1) if '<node id="h"' in line)
    assert p3["locations"][0]["physicalLocation"]["region"]["startLine"] == hub_line
    notes_ = run_["invocations"][0]["toolExecutionNotifications"]
    assert run_["invocations"][0]["executionSuccessful"] is False and "broken.graphml" in notes_[0]["message"]["text"]


def test_the_schema_check_rejects_a_broken_log(nets):
    _, out, _ = cli("certify", "bad.graphml", "--format", "sarif", cwd=nets)
    log = json.loads(out)
    log["runs"][0]["results"][0]["level"] = "fatal"
    del log["runs"][0]["tool"]["driver"]["name"]
    assert len(sarif_errors(log)) == 2


# --------------------------------------------------------------------------- street names
@pytest.fixture
def named_cross(tmp_path):
    """The cross as streets: "Katu" runs west-east through the hub, "Tie" south-north; prepared
    (short node ids) and certified with r_IT = 12 m, r_IS = 4 m, so P3 fails at the hub for all 6
    pairs (see `BAD_R_IT`): the 3 worst listed, 3 counted. Returns (folder, the hub's id)."""
    names = {"a": "Katu", "c": "Katu", "b": "Tie", "d": "Tie"}
    write_graphml(tmp_path / "streets.graphml", CROSS, CROSS_EDGES, edge_attrs={e: {"name": names[e[1]]} for e in CROSS_EDGES})
    code, _, err = cli("prepare", "streets.graphml", "-o", "cross.graphml", "-q", cwd=tmp_path)
    assert code == 0, err
    import networkx as nx

    G = nx.read_graphml(tmp_path / "cross.graphml")
    hub = next(n for n in G if G.degree[n] == 4)
    assert hub != "h" and sorted(d["name"] for *_, d in G.edges(data=True)) == ["Katu", "Katu", "Tie", "Tie"]
    return tmp_path, hub


#: The places of a P3 violation at the hub, read off the drawing: the hub where Katu and Tie meet,
#: and its two airways, each a street that runs from the hub to a dead end.
HUB, KATU, TIE = "at Katu and Tie", "Katu at Tie", "Tie at Katu"


def _hub_place_ok(place: str) -> bool:
    """The place of a P3 violation at the hub: the hub first, then one or both streets."""
    parts = place.split(" / ")
    return parts[0] == HUB and set(parts[1:]) in ({KATU, TIE}, {KATU}, {TIE}) and len(parts) == len(set(parts))


def certify_named(folder, fmt):
    code, out, err = cli("certify", "cross.graphml", "--r-it", BAD_R_IT, "--r-is", 4, "--method", "paper", "--format", fmt,
                         cwd=folder)
    assert code == 1, err
    return out


def test_github_annotations_name_the_streets_beside_each_violation(named_cross):
    folder, hub = named_cross
    errors = [line for line in certify_named(folder, "github").splitlines() if line.startswith("::error")]
    assert len(errors) == 3
    for line in errors:
        props, message = line[len("::error "):].split("::", 1)
        assert props.startswith(f"file=cross.graphml,title=P3[hub {hub}%3A airways ")  # the label, as before
        place, what = message.split(": ", 1)
        assert _hub_place_ok(place) and what.startswith("airways ") and f"at hub {hub}" in what


def test_junit_failures_name_the_streets_listed_or_counted(named_cross):
    import xml.etree.ElementTree as ET

    folder, hub = named_cross
    cases = ET.fromstring(certify_named(folder, "junit")).findall("testsuite/testcase")
    failed = [(c.get("name"), c.find("failure")) for c in cases if c.find("failure") is not None]
    assert len(failed) == 6 and all(name.startswith(f"P3[hub {hub}: airways ") for name, _ in failed)
    counted = 0
    for _, failure in failed:
        place, what = failure.get("message").split(": ", 1)
        assert _hub_place_ok(place) and failure.text.startswith(place + ": required ")
        counted += "counted, not listed" in what
    assert counted == 3
    # the two pairs of one street (180°) name it once, the four of two streets (90°) both
    assert sorted(len(f.get("message").split(": ", 1)[0].split(" / ")) for _, f in failed) == [2, 2, 3, 3, 3, 3]


def test_sarif_names_the_streets_and_stays_valid(named_cross):
    folder, hub = named_cross
    log = json.loads(certify_named(folder, "sarif"))
    assert sarif_errors(log) == []
    results = log["runs"][0]["results"]
    assert len(results) == 3
    for r in results:
        label, place = r["properties"]["label"], r["properties"]["place"]
        assert label.startswith(f"P3[hub {hub}: ") and _hub_place_ok(place)
        assert r["message"]["text"].startswith(f"{label} ({place}): airways ")
        assert r["locations"][0]["logicalLocations"][0]["name"] == hub  # the ids stay


def test_markdown_summary_names_the_streets_beside_the_label(named_cross):
    folder, hub = named_cross
    rows = [line for line in certify_named(folder, "markdown").splitlines() if line.startswith("| P3 |")]
    assert len(rows) == 3
    for row in rows:
        where = row.split(" | ")[1]
        label, place = where.split(" (", 1)
        assert label.startswith(f"P3[hub {hub}: ") and _hub_place_ok(place.removesuffix(")"))


# --------------------------------------------------------------------------- the GitHub Action
def action_env(tmp_path):
    """The venv's bin first on PATH (its skydesign is this checkout via PYTHONPATH): the install step is skipped."""
    path = os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]])
    return {"PATH": path, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}


def test_action_certifies_globs_writes_summary_sarif_and_reports(nets):
    (nets / "broken.graphml").unlink()
    (nets / "sub").mkdir()
    cross(nets / "sub" / "other.graphml", GOOD_R_IT)
    run_ = run_action(REPO / "action.yml", {"paths": "*.graphml sub"}, nets, skip=("install",), env=action_env(nets))
    by_id = {s.id: s for s in run_.steps if s.id}
    assert by_id["install"].kind == "skipped"
    assert by_id["files"].outputs["count"] == "3"
    certify = by_id["certify"]
    assert certify.returncode == 0 and certify.outputs["exit-code"] == "1"
    assert "::error file=bad.graphml,title=X[" in certify.stdout
    summary = run_.summary
    assert summary.startswith("## skydesign certify: 2 of 3 networks certified")
    sections = {part.split("\n")[0].split(" ", 1)[1]: part for part in summary.split("### ")[1:]}  # "❌ bad.graphml"
    assert sorted(sections) == ["bad.graphml", "good.graphml", "sub/other.graphml"]
    for name, verdict in (("bad.graphml", "not certified"), ("good.graphml", "certified"), ("sub/other.graphml", "certified")):
        assert f"| {verdict} | both |" in sections[name]
    assert "Worst violations (4 of 4)" in summary and "| X | X[carriageway h>a \\| carriageway d>h] | 3.000 | 0.000 |" in summary
    assert sarif_errors(json.loads((nets / "skydesign.sarif").read_text())) == []
    upload = next(s for s in run_.steps if s.uses and s.uses.startswith("actions/upload-artifact"))
    assert upload.with_["name"] == "skydesign-reports"
    assert sorted(p.name for p in Path(upload.with_["path"]).iterdir()) == ["bad.html", "good.html", "other.html"]
    verdict = run_.steps[-1]
    assert verdict.returncode == 1 and run_.failed is verdict and run_.outputs["exit-code"] == "1"
    lenient = run_action(REPO / "action.yml", {"paths": "good.graphml bad.graphml", "fail-on-violation": "false"}, nets,
                         skip=("install",), env=action_env(nets))
    assert lenient.failed is None and lenient.outputs["exit-code"] == "1"


def test_action_on_a_pull_request_certifies_the_changed_files(tmp_path):
    git = ["git", "-c", "user.email=ci@example.org", "-c", "user.name=ci"]
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    cross(tmp_path / "old.graphml", BAD_R_IT)  # already on the base branch: not this pull request's business
    cross(tmp_path / "kept.graphml", GOOD_R_IT)
    subprocess.run([*git, "add", "."], cwd=tmp_path, check=True)
    subprocess.run([*git, "commit", "-qm", "base"], cwd=tmp_path, check=True)
    base = subprocess.run(["git", "rev-parse", "HEAD"], cwd=tmp_path, capture_output=True, text=True).stdout.strip()
    cross(tmp_path / "new.graphml", GOOD_R_IT)
    cross(tmp_path / "kept.graphml", GOOD_R_IT + 1)
    (tmp_path / "notes.txt").write_text("not a network\n")
    subprocess.run([*git, "add", "."], cwd=tmp_path, check=True)
    subprocess.run([*git, "commit", "-qm", "head"], cwd=tmp_path, check=True)
    event = {"pull_request": {"base": {"sha": base}}}
    run_ = run_action(REPO / "action.yml", {}, tmp_path, event=event, event_name="pull_request", skip=("install",),
                      env=action_env(tmp_path))
    listing = Path(next(s for s in run_.steps if s.id == "files").outputs["list"]).read_text().split()
    assert listing == ["kept.graphml", "new.graphml"]
    assert run_.failed is None and run_.outputs["exit-code"] == "0"
    assert "2 of 2 networks certified" in run_.summary


def test_readme_workflow_uses_the_action_inputs():
    import yaml

    readme = (REPO / "README.md").read_text(encoding="utf-8")
    block = readme.split("```yaml\n", 1)[1].split("```", 1)[0]
    workflow = yaml.safe_load(block)
    inputs = yaml.safe_load((REPO / "action.yml").read_text(encoding="utf-8"))["inputs"]
    steps = [s for job in workflow["jobs"].values() for s in job["steps"]]
    ours = [s for s in steps if "skydesign" in s.get("uses", "")]
    assert ours and all(set(s.get("with", {})) <= set(inputs) for s in ours)


# --------------------------------------------------------------------------- pre-commit
def checkout_of_this_repository(target: Path) -> Path:
    """A git repository holding this checkout's tracked files as they are now, in one commit."""
    listed = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, text=True)
    if listed.returncode != 0:
        pytest.skip("not a git checkout: pre-commit installs hooks from a git repository")
    for name in filter(None, listed.stdout.split("\0")):
        if (REPO / name).is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, target / name)
    subprocess.run(["git", "init", "-q", str(target)], check=True)
    subprocess.run(["git", "add", "."], cwd=target, check=True)
    subprocess.run(["git", "-c", "user.email=ci@example.org", "-c", "user.name=ci", "commit", "-qm", "checkout"], cwd=target, check=True)
    return target


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("git") is None, reason="pre-commit needs git")
def test_pre_commit_hook_passes_the_good_network_and_fails_the_bad(tmp_path):
    hooks = checkout_of_this_repository(tmp_path / "skydesign")
    project = tmp_path / "project"
    project.mkdir()
    subprocess.run(["git", "init", "-q", str(project)], check=True)
    cross(project / "good.graphml", GOOD_R_IT)
    cross(project / "bad.graphml", BAD_R_IT)
    (project / "README.txt").write_text("not a network\n")
    subprocess.run(["git", "add", "."], cwd=project, check=True)
    env = {**os.environ, "PRE_COMMIT_HOME": str(tmp_path / "pre-commit-home")}
    env.pop("PYTHONPATH", None)  # the hook runs in its own environment, installed from the repository

    def try_repo(*args):  # the same repository and commit: the second call reuses the hook's environment
        proc = subprocess.run([sys.executable, "-m", "pre_commit", "try-repo", str(hooks), "skydesign-certify",
                               "--ref", "HEAD", *args], cwd=project, env=env, capture_output=True, text=True)
        return proc.returncode, proc.stdout + proc.stderr

    code, out = try_repo("--files", "good.graphml", "README.txt")
    assert code == 0, out
    assert "skydesign certify" in out and "Passed" in out
    code, out = try_repo("--all-files")
    assert code == 1, out
    assert "bad.graphml: NOT CERTIFIED" in out and "good.graphml: CERTIFIED" in out
    assert "X[carriageway h>a | carriageway d>h]" in out
