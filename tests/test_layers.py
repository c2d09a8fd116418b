"""The layers: report/ only renders. Its modules import nothing that sizes, certifies, simulates or plans;
from the modules that compute they take only tables and read-only helpers over a computed result."""

from __future__ import annotations

import ast
from pathlib import Path

REPORT = Path(__file__).resolve().parents[1] / "skydesign" / "report"

#: Modules whose every name only renders or writes.
RENDERING = ("skydesign.errors", "skydesign.export", "skydesign.io", "skydesign.report", "skydesign.terminal")
#: What report/ may take from the other skydesign modules: tables, and helpers that read a computed result.
READ_ONLY = {
    "skydesign": {"__version__"},
    "skydesign.certify": {"airway_requirements", "node_requirements"},
    "skydesign.rules.catalogue": {"RULE_TITLES", "painted_elements"},
    "skydesign.sizing.diagnosis": {"ACUTE_DEG", "CAUSE_EXPLANATIONS", "CAUSE_TITLES", "RIGHT_ANGLE_DEG", "RULE_CAUSES",
                                   "group_street_names", "widths_sentence"},
    "skydesign.sweep.spec": {"columns"},
    "skydesign.sweep.table": {"summarise"},
}


def _type_checking_only(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"


def computing_imports(source: str, module: str) -> list[str]:
    """The skydesign imports of ``source`` (the module ``module``) that neither render nor are read-only."""
    tree = ast.parse(source)
    skipped = {id(n) for block in ast.walk(tree) if _type_checking_only(block) for n in ast.walk(block)}
    package = module.rsplit(".", 1)[0]
    bad = []
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            pairs = [(alias.name, None) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
            pairs = [(base, alias.name) for alias in node.names]
        else:
            continue
        for name, attr in pairs:
            if not (name == "skydesign" or name.startswith("skydesign.")):
                continue
            if any(name == r or name.startswith(r + ".") for r in RENDERING):
                continue
            if attr is not None and attr in READ_ONLY.get(name, ()):
                continue
            bad.append(f"{module}: {name}" + (f".{attr}" if attr else ""))
    return bad


def test_report_imports_nothing_that_computes():
    found = []
    for path in sorted(REPORT.glob("*.py")):
        module = "skydesign.report" if path.stem == "__init__" else f"skydesign.report.{path.stem}"
        found += computing_imports(path.read_text(encoding="utf-8"), module)
    assert found == []


def test_the_import_check_sees_what_computes():
    source = ("from skydesign.certify import certify, node_requirements\nimport skydesign.sizing\n"
              "from skydesign.pipeline import short_simulation\nfrom skydesign.rules.catalogue import RULE_TITLES\n"
              "from . import svg\nfrom .page import head\n"
              "def f():\n    from skydesign.simulate import simulate\n"
              "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from skydesign.sweep import SweepResult\n")
    assert computing_imports(source, "skydesign.report.x") == [
        "skydesign.report.x: skydesign.certify.certify", "skydesign.report.x: skydesign.sizing",
        "skydesign.report.x: skydesign.pipeline.short_simulation", "skydesign.report.x: skydesign.simulate.simulate"]
