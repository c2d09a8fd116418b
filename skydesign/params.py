"""The design parameters, in metres, validated once.

Precedence when resolving (docs/interface.md): command-line flag > ``--config`` TOML file > graph
attributes of the network file > built-in defaults (the paper's simulation).
"""

from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from skydesign.errors import InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: The graph-attribute / TOML key of each parameter and the command-line flag that sets it.
PARAM_FLAGS = {"r_a": "--r-a", "r_AW": "--r-aw", "h_AW": "--h-aw", "r_t": "--r-t", "margin": "--margin"}


@dataclass(frozen=True)
class Params:
    """UAV and airway parameters of a design, in metres.

    Attributes
    ----------
    r_a : separation below which two UAVs must react to each other.
    r_AW : width of one carriageway.
    h_AW : height of an airway.
    r_t : smallest turning radius of the UAVs (``v**2 / a``).
    margin : a strict inequality ``x > b`` is sized as ``x >= b + margin``.
    """

    r_a: float = 3.0
    r_AW: float = 9.0
    h_AW: float = 9.0
    r_t: float = 0.0
    margin: float = 0.001

    def problems(self) -> list[str]:
        """Every invalid value, as messages naming the parameter and the fix."""
        out = []
        for f in fields(self):
            value = getattr(self, f.name)
            flag = PARAM_FLAGS[f.name]
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                out.append(f"parameter {f.name} = {value!r} is not a finite number: set {flag} to a value in metres")
            elif f.name in ("r_a", "r_AW", "h_AW") and value <= 0:
                out.append(f"parameter {f.name} = {value:g} m must be positive: set {flag} to a value > 0")
            elif f.name in ("r_t", "margin") and value < 0:
                out.append(f"parameter {f.name} = {value:g} m must not be negative: set {flag} to a value >= 0")
        return out

    def validated(self) -> "Params":
        problems = self.problems()
        if problems:
            raise InputError(problems)
        return self

    def to_dict(self) -> dict:
        return {k: float(v) for k, v in asdict(self).items()}

    def with_(self, **changes) -> "Params":
        return replace(self, **changes)


def _as_float(value, name: str, source: str, problems: list[str]):
    try:
        number = float(value)
    except (TypeError, ValueError):
        problems.append(f"{source}: parameter {name} = {value!r} is not a number: give it in metres, e.g. {name} = 3.0")
        return None
    return number


def read_config(path: str | Path) -> dict:
    """Parameters from a TOML file: top-level keys, or a ``[skydesign]`` table, named as in `Params`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot read config file {path}: {exc.strerror or exc}; check the path given to --config")
    except UnicodeDecodeError:
        raise InputError(f"config file {path} is not UTF-8 text: save it as UTF-8 TOML")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"config file {path} is not valid TOML: {exc}")
    except RecursionError:
        raise InputError(f"config file {path} nests arrays or tables too deeply to read; a config is a flat table of numbers")
    if path.name == "pyproject.toml":
        table = data.get("tool", {}).get("skydesign") if isinstance(data.get("tool"), dict) else None
        if not isinstance(table, dict):
            raise InputError(f"config file {path} has no [tool.skydesign] table: put the parameters there")
        return table
    if isinstance(data.get("skydesign"), dict):
        data = data["skydesign"]
    return data


def find_config(start: str | Path | None = None) -> Path | None:
    """The config file of a project, found as ruff and mypy find theirs.

    From ``start`` (default the working directory) up to the root, the first folder holding a
    ``skydesign.toml``, or a ``pyproject.toml`` with a ``[tool.skydesign]`` table, gives the file; ``None``
    when there is none. ``--config FILE`` replaces the search.
    """
    here = Path(start if start is not None else Path.cwd()).resolve()
    for folder in (here, *here.parents):
        own = folder / "skydesign.toml"
        if own.is_file():
            return own
        pyproject = folder / "pyproject.toml"
        if pyproject.is_file() and "skydesign" in _pyproject_tools(pyproject):
            return pyproject
    return None


def _pyproject_tools(path: Path) -> dict:
    """The ``[tool]`` tables of a pyproject.toml that mentions skydesign ({} for any other)."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return {}
    if "skydesign" not in text:
        return {}
    try:
        tool = tomllib.loads(text).get("tool", {})
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        reason = exc if isinstance(exc, tomllib.TOMLDecodeError) else "it nests arrays or tables too deeply"
        raise InputError(f"{path} (searched for a [tool.skydesign] table) cannot be read as TOML: {reason}; "
                         "fix it or give --config FILE")
    return tool if isinstance(tool, dict) else {}


def resolve_params(
    flags: dict | None = None,
    config: dict | None = None,
    graph_attrs: dict | None = None,
    config_source: str = "config",
) -> Params:
    """Combine parameter sources by precedence flag > config > graph attribute > default.

    ``flags`` maps parameter names to values (``None`` = not given). Unknown keys in ``config``
    are reported, since a misspelt parameter silently ignored is a wrong design.
    """
    problems: list[str] = []
    names = [f.name for f in fields(Params)]
    values: dict[str, float] = {}
    for source_name, source in (("graph attribute", graph_attrs or {}), (config_source, config or {}), ("flag", flags or {})):
        for name in names:
            if source.get(name) is None:
                continue
            number = _as_float(source[name], name, source_name, problems)
            if number is not None:
                values[name] = number
    if config:
        known = set(names) | {"r_it", "r_is", "crs", "simulate"}
        unknown = sorted(k for k in config if k not in known and not isinstance(config[k], dict))
        if unknown:
            problems.append(
                f"{config_source}: unknown key(s) {', '.join(unknown)}; the parameters are {', '.join(names)}"
            )
    params = Params(**values)
    problems += params.problems()
    if problems:
        raise InputError(problems)
    return params


def uniform_radii(r_IT=None, r_IS=None, config: dict | None = None, config_source=None) -> tuple:
    """The uniform ``r_IT`` and ``r_IS`` (m) that fill what a network file lacks: flag > config.

    Each is None (not given) or a finite number, ``r_IT > 0`` and ``r_IS >= 0``; `InputError`
    names every bad value and where it came from.
    """
    config = config or {}
    problems: list[str] = []
    out: list[float | None] = []
    for name, key, flag, value, least in (("r_IT", "r_it", "--r-it", r_IT, "> 0"), ("r_IS", "r_is", "--r-is", r_IS, ">= 0")):
        where = flag
        if value is None and config.get(key) is not None:
            value, where = config[key], f"{config_source or 'config'}: {key}"
        if value is None:
            out.append(None)
            continue
        number = None if isinstance(value, bool) else _number_or_none(value)
        if number is None or not math.isfinite(number):
            problems.append(f"{where} = {value!r}: {name} must be a finite number of metres")
        elif number < 0 or (least == "> 0" and number == 0):
            problems.append(f"{where} = {number:g}: {name} must be {least} m")
        out.append(number)
    if problems:
        raise InputError(problems)
    return tuple(out)


def _number_or_none(value):
    try:
        return float(value)
    except (TypeError, ValueError):
        return None
