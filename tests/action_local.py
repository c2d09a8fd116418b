"""Run the steps of a composite GitHub Action (``action.yml``) on this machine, as a runner would.

Each ``run:`` step runs in its shell with the environment variables GitHub sets (``GITHUB_OUTPUT``,
``GITHUB_STEP_SUMMARY``, ``GITHUB_WORKSPACE``, ``RUNNER_TEMP``, ``GITHUB_EVENT_PATH``, ...) and its ``env:``
with the ``${{ }}`` expressions resolved (``inputs``, ``github``, ``steps.<id>.outputs``, ``runner``); what a step
writes to ``GITHUB_OUTPUT`` becomes its outputs. ``uses:`` steps (other actions) are not run: they are recorded
with their resolved ``with:``, so a caller can check what they would have been given. Steps named in ``skip``
(by id) are recorded as skipped, e.g. the install step where the package is already installed.

    python tests/action_local.py action.yml --input paths="nets/*.graphml" --workspace DIR [--event event.json]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import yaml

_EXPRESSION = re.compile(r"\$\{\{\s*(.*?)\s*\}\}")
_CONTEXT = re.compile(r"\b(inputs|github|steps|runner|env)((?:\.[A-Za-z_][A-Za-z0-9_-]*)+)")
_SHELLS = {"bash": ["bash", "--noprofile", "--norc", "-eo", "pipefail", "{0}"], "python": [sys.executable, "{0}"],
           "sh": ["sh", "-e", "{0}"]}


@dataclass
class StepRecord:
    """What one step did: ``ran`` / ``skipped`` / ``uses`` (not run), its exit code, outputs and stdout."""

    id: str | None
    name: str
    kind: str
    returncode: int = 0
    outputs: dict = field(default_factory=dict)
    stdout: str = ""
    stderr: str = ""
    uses: str | None = None
    with_: dict = field(default_factory=dict)


@dataclass
class ActionRun:
    steps: list
    summary: str
    outputs: dict

    @property
    def failed(self) -> StepRecord | None:
        return next((s for s in self.steps if s.kind == "ran" and s.returncode != 0), None)


def parse_outputs(text: str) -> dict:
    """``name=value`` lines and ``name<<DELIMITER`` blocks, as GitHub reads ``GITHUB_OUTPUT``."""
    out, lines = {}, iter(text.splitlines())
    for line in lines:
        if "<<" in line and ("=" not in line or line.index("<<") < line.index("=")):
            name, delimiter = line.split("<<", 1)
            block = []
            for value in lines:
                if value == delimiter:
                    break
                block.append(value)
            out[name] = "\n".join(block)
        elif "=" in line:
            name, value = line.split("=", 1)
            out[name] = value
    return out


class _Contexts:
    def __init__(self, inputs, github, runner):
        self.inputs, self.github, self.runner, self.steps = inputs, github, runner, {}

    def lookup(self, root: str, path: str) -> str:
        value = {"inputs": self.inputs, "github": self.github, "runner": self.runner, "steps": self.steps,
                 "env": dict(os.environ)}[root]
        for key in path.strip(".").split("."):
            value = value.get(key, "") if isinstance(value, dict) else ""
        return "" if value is None else value

    def evaluate(self, expression: str):
        """The small part of GitHub's expression language an action uses: contexts, '', ==, !=, &&, ||, !, always()."""
        names: dict = {}

        def name(match):
            key = f"_v{len(names)}"
            names[key] = self.lookup(match.group(1), match.group(2))
            return key

        python = _CONTEXT.sub(name, expression)
        python = re.sub(r"\b(always|success)\(\)", "True", python).replace("failure()", "False")
        python = python.replace("&&", " and ").replace("||", " or ")
        python = re.sub(r"!(?!=)", " not ", python)
        return eval(python, {"__builtins__": {}}, {**names, "true": True, "false": False})  # noqa: S307

    def substitute(self, text) -> str:
        return _EXPRESSION.sub(lambda m: str(self.evaluate(m.group(1))), str(text))


def run_action(action_file, inputs: dict | None = None, workspace=None, event: dict | None = None,
               event_name: str = "push", skip=(), env: dict | None = None) -> ActionRun:
    """Run the composite action's steps in ``workspace`` and return what each did and the job summary."""
    action_file = Path(action_file).resolve()
    action = yaml.safe_load(action_file.read_text(encoding="utf-8"))
    given = dict(inputs or {})
    values = {k: str(given.pop(k, spec.get("default", ""))) for k, spec in action.get("inputs", {}).items()}
    if given:
        raise ValueError(f"unknown inputs {sorted(given)}; the action has {sorted(values)}")
    workspace = Path(workspace or os.getcwd()).resolve()
    temp = Path(tempfile.mkdtemp(prefix="runner-temp-"))
    event_path = temp / "event.json"
    event_path.write_text(json.dumps(event or {}), encoding="utf-8")
    github = {"action_path": str(action_file.parent), "workspace": str(workspace), "event_name": event_name,
              "event": event or {}}
    ctx = _Contexts(values, github, {"temp": str(temp), "os": "Linux"})
    records, summaries = [], []
    for number, step in enumerate(action["runs"]["steps"]):
        record = StepRecord(step.get("id"), step.get("name", f"step {number}"), "ran")
        records.append(record)
        if "if" in step and not ctx.evaluate(str(step["if"]).removeprefix("${{").removesuffix("}}")):
            record.kind = "skipped"
            continue
        if record.id in skip:
            record.kind = "skipped"
            continue
        if "uses" in step:
            record.kind, record.uses = "uses", step["uses"]
            record.with_ = {k: ctx.substitute(v) for k, v in step.get("with", {}).items()}
            continue
        output_file, summary_file = temp / f"output-{number}", temp / f"summary-{number}"
        output_file.touch()
        summary_file.touch()
        script = temp / f"step-{number}"
        script.write_text(ctx.substitute(step["run"]), encoding="utf-8")
        step_env = {**os.environ, **(env or {}), "CI": "true", "GITHUB_ACTIONS": "true", "GITHUB_WORKSPACE": str(workspace),
                    "GITHUB_ACTION_PATH": str(action_file.parent), "GITHUB_EVENT_NAME": event_name,
                    "GITHUB_EVENT_PATH": str(event_path), "GITHUB_OUTPUT": str(output_file),
                    "GITHUB_STEP_SUMMARY": str(summary_file), "RUNNER_TEMP": str(temp)}
        step_env.update({k: ctx.substitute(v) for k, v in step.get("env", {}).items()})
        command = [str(script) if part == "{0}" else part for part in _SHELLS[step["shell"]]]
        done = subprocess.run(command, cwd=workspace, env=step_env, capture_output=True, text=True)
        record.returncode, record.stdout, record.stderr = done.returncode, done.stdout, done.stderr
        record.outputs = parse_outputs(output_file.read_text(encoding="utf-8"))
        summaries.append(summary_file.read_text(encoding="utf-8"))
        if record.id:
            ctx.steps[record.id] = {"outputs": record.outputs}
        if done.returncode != 0:
            break
    outputs = {k: ctx.substitute(spec.get("value", "")) for k, spec in action.get("outputs", {}).items()}
    return ActionRun(records, "".join(summaries), outputs)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("action", help="the action.yml")
    parser.add_argument("--input", action="append", default=[], help="NAME=VALUE, an input of the action")
    parser.add_argument("--workspace", help="the checkout the steps run in (default: the working directory)")
    parser.add_argument("--event", help="a JSON event payload (e.g. a pull_request with base.sha)")
    parser.add_argument("--event-name", default="push")
    parser.add_argument("--skip", action="append", default=[], help="the id of a step not to run (e.g. install)")
    args = parser.parse_args(argv)
    inputs = dict(item.split("=", 1) for item in args.input)
    event = json.loads(Path(args.event).read_text(encoding="utf-8")) if args.event else None
    run = run_action(args.action, inputs, args.workspace, event, args.event_name, skip=tuple(args.skip))
    for step in run.steps:
        print(f"--- {step.name} [{step.kind}{'' if step.kind != 'ran' else f', exit {step.returncode}'}]"
              + (f" {step.uses} with {step.with_}" if step.uses else ""))
        sys.stdout.write(step.stdout + step.stderr)
        if step.outputs:
            print(f"    outputs: {step.outputs}")
    print("--- job summary\n" + run.summary)
    print(f"--- action outputs: {run.outputs}")
    return run.failed.returncode if run.failed else 0


if __name__ == "__main__":
    sys.exit(main())
