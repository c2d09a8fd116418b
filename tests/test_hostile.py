"""The hostile-input corpus (tests/hostile/make_corpus.py): each case ends with its exit code and one
message, never a traceback, leaves every file it was given as it was and writes nothing else."""

from __future__ import annotations

import hashlib
import re
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

sys.path.insert(0, str(Path(__file__).resolve().parent / "hostile"))
from make_corpus import cases, write_case  # noqa: E402

from skydesign.cli import main  # noqa: E402
from skydesign.io import graphml  # noqa: E402

CASES = {case.name: case for case in cases()}
#: An annotation line of ours: two properties, neither holding a raw ',' or ':'.
ANNOTATION = re.compile(r"^::(error|notice) file=[^,:]*,title=[^,:]*::")
RAW = ("\u202e", "\u0085", "\x1b", "\r")


def snapshot(folder: Path) -> dict:
    return {p.relative_to(folder): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "link"
            for p in sorted(folder.rglob("*"))}


@pytest.mark.parametrize("name", sorted(CASES))
def test_hostile_case(tmp_path, monkeypatch, name):
    case = CASES[name]
    args = write_case(case, tmp_path / "case")
    before = snapshot(tmp_path)
    if "SKYDESIGN_MAX_INPUT_ELEMENTS" in case.env:
        monkeypatch.setattr(graphml, "MAX_INPUT_ELEMENTS", int(case.env["SKYDESIGN_MAX_INPUT_ELEMENTS"]))
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(main, list(args))
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception  # a traceback
    out, err = result.stdout, result.stderr
    assert result.exit_code == case.exit, err
    assert "Traceback" not in err and "internal error" not in err
    if case.exit == 2:
        errors = [line for line in err.splitlines() if line.startswith("error: ")]
        assert len(errors) == 1 and case.message in errors[0], err
        assert snapshot(tmp_path) == before  # nothing overwritten, nothing written
    else:
        assert case.message in out + err
    for line in (out + err).splitlines():
        assert not line.lstrip().startswith("::") or ANNOTATION.match(line), line
    assert not any(char in out + err for char in RAW)


def test_the_corpus_covers_every_family():
    families = {case.family for case in CASES.values()}
    assert families == {"graphml", "limits", "config", "flags", "scheduler", "outputs", "stdout", "prepare", "terminal"}
    assert len(CASES) == len(cases())  # names are unique
