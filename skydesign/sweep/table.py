"""The result table (one row per run, CSV or Parquet), its per-mode summaries and the JSON document."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skydesign.errors import InputError
from skydesign.io import network_stem
from skydesign.sweep.engines import INSTALL_HINT, SweepResult
from skydesign.sweep.spec import columns

# --------------------------------------------------------------------------- summaries
@dataclass(frozen=True)
class LevelSummary:
    """One traffic level of one mode, across its seeds (mean, min and max)."""

    level: float
    runs: int
    passed: int
    density_per_km: tuple  # (mean, min, max); None where undefined
    throughput_per_min: tuple
    mean_speed_mps: tuple
    min_separation_m: float | None
    min_separation_cross_m: float | None
    collisions: int


@dataclass(frozen=True)
class ModeSummary:
    """A flight mode (mode/hub) across the levels, and its point of maximum flux."""

    mode: str
    hub: str
    levels: tuple
    max_flux_level: float | None
    max_flux_per_min: float | None
    max_flux_density_per_km: float | None

    @property
    def label(self) -> str:
        return f"{self.mode}/{self.hub}"

    @property
    def at_highest_level(self) -> bool:
        """The flux is largest at the highest traffic level tried (the capacity may lie beyond it)."""
        return len(self.levels) > 1 and self.max_flux_level == max(s.level for s in self.levels)


def _stats(values) -> tuple:
    v = np.array([x for x in values if x is not None], dtype=float)
    if not v.size:
        return (None, None, None)
    return (float(v.mean()), float(v.min()), float(v.max()))


def _min(values):
    v = [x for x in values if x is not None]
    return min(v) if v else None


def summarise(result: SweepResult) -> tuple[ModeSummary, ...]:
    """Per mode and level: the spread across seeds; per mode: the level of maximum mean flux."""
    out = []
    for mode in result.spec.modes:
        for hub in result.spec.hubs:
            levels = []
            for level in result.spec.levels:
                rows = [r for r in result.rows if r["mode"] == mode and r["hub"] == hub and r["level"] == float(level)]
                levels.append(LevelSummary(
                    level=float(level), runs=len(rows), passed=sum(r["status"] == "pass" for r in rows),
                    density_per_km=_stats(r["density_per_km"] for r in rows),
                    throughput_per_min=_stats(r["throughput_per_min"] for r in rows),
                    mean_speed_mps=_stats(r["mean_speed_mps"] for r in rows),
                    min_separation_m=_min(r["min_separation_m"] for r in rows),
                    min_separation_cross_m=_min(r["min_separation_cross_m"] for r in rows),
                    collisions=sum(r["collisions"] or 0 for r in rows)))
            flux = [(s.throughput_per_min[0], k) for k, s in enumerate(levels) if s.throughput_per_min[0] is not None]
            best = levels[max(flux)[1]] if flux else None
            out.append(ModeSummary(mode=mode, hub=hub, levels=tuple(levels),
                                   max_flux_level=best.level if best else None,
                                   max_flux_per_min=best.throughput_per_min[0] if best else None,
                                   max_flux_density_per_km=best.density_per_km[0] if best else None))
    return tuple(out)


def summary_text(result: SweepResult, source: str) -> str:
    """The lines ``skydesign sweep`` prints."""
    n = len(result.rows)
    passed = sum(r["status"] == "pass" for r in result.rows)
    lines = [f"skydesign sweep {source}: {result.status.upper()}: {passed}/{n} runs passed every simulation check "
             f"({result.engine}, {result.engine_detail}, {result.wall_s:.1f} s)"]
    for m in summarise(result):
        if m.max_flux_per_min is None:
            lines.append(f"  {m.label}: no route completed")
            continue
        what = "UAVs" if result.spec.level_kind == "uavs" else "departures/s"
        dens = "n/a" if m.max_flux_density_per_km is None else f"{m.max_flux_density_per_km:.3g} UAVs/km"
        lines.append(f"  {m.label}: max flux {m.max_flux_per_min:.3g} UAVs/min at density {dens} ({m.max_flux_level:g} {what})"
                     + ("; the highest level tried, so not yet saturated: try more traffic" if m.at_highest_level else ""))
    for r in result.rows:
        if r["status"] != "pass":
            lines.append(f"  fail: run {r['run']} ({r['uavs']} UAVs, seed {r['seed']}, {r['mode']}/{r['hub']}): "
                         f"{r['completed']}/{r['uavs']} completed, {r['collisions']} collisions, "
                         f"{r['containment_violations']} containment and {r.get('lane_violations') or 0} lane violations"
                         + _below_r_a(r))
    return "\n".join(lines) + "\n"


def _below_r_a(row: dict) -> str:
    """``, ... below r_a`` for a run whose cross-carriageway or opposite-direction clearance failed."""
    r_a = row.get("r_a_m")
    out = ""
    for key, what in (("min_separation_cross_m", "between carriageways"),
                      ("min_separation_opposite_m", "opposite directions in intersections")):
        value = row.get(key)
        if value is not None and r_a is not None and value <= r_a:
            out += f", {value:.3f} m {what} (r_a = {r_a:g} m)"
    return out


# --------------------------------------------------------------------------- the table on disk
def table_csv(result: SweepResult) -> str:
    """The table as CSV: a header of `columns()`, empty cells for undefined values."""
    import csv
    import io

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(result.columns)
    for row in result.rows:
        writer.writerow(["" if row[c] is None else repr(row[c]) if isinstance(row[c], float) else row[c]
                         for c in result.columns])
    return buffer.getvalue()


def _pyarrow():
    try:
        import pyarrow
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        raise InputError(f"a .parquet table needs pyarrow, which is not installed: {INSTALL_HINT}, or write .csv")
    return pyarrow


def table_arrow(result: SweepResult):
    """The table as a ``pyarrow.Table`` with typed, nullable columns."""
    pa = _pyarrow()
    types = {int: pa.int64(), float: pa.float64(), str: pa.string()}
    kinds = dict(columns())
    return pa.table({c: pa.array([r[c] for r in result.rows], type=types[kinds.get(c, float)]) for c in result.columns})


def is_parquet(path) -> bool:
    return str(path).lower().endswith(".parquet")


def default_outputs(network, output=None, report=None) -> tuple[Path, Path]:
    """The table and the report of a sweep, named by what they hold.

    Defaults ``reports/<stem>.sweep.csv`` and ``reports/<stem>.sweep.html``; given only ``-o FILE``,
    the report is FILE's name with ``.html``, beside it (a second study never replaces the first's
    report); given only ``--report``, the table is ``<stem>.sweep.csv`` beside the report.
    """
    stem = network_stem(Path(network).name)
    if report:
        report_file = Path(report)
    elif output:
        report_file = Path(output).with_suffix(".html")
    else:
        report_file = Path("reports") / f"{stem}.sweep.html"
    table_file = Path(output) if output else report_file.parent / f"{stem}.sweep.csv"
    return table_file, report_file


def check_output(path) -> None:
    """Before a long sweep: the table's format is available and its folder writable."""
    import tempfile

    if is_parquet(path):
        _pyarrow()
    folder = Path(path).parent if str(Path(path).parent) else Path(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".skydesign-write-check-"):
            pass
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror or exc}; choose a writable folder")


def write_table(path, result: SweepResult) -> None:
    """Write the table atomically: Parquet when ``path`` ends in .parquet, CSV otherwise."""
    from skydesign.io import write_bytes_atomic, write_text_atomic

    if is_parquet(path):
        import io

        pq = _pyarrow().parquet
        buffer = io.BytesIO()
        pq.write_table(table_arrow(result), buffer)
        write_bytes_atomic(path, buffer.getvalue())
    else:
        write_text_atomic(path, table_csv(result))


def sweep_json(result: SweepResult) -> dict:
    """The JSON result: the usual header, then the spec, the engine, the per-mode summary and every run."""
    from skydesign.export.json import base_json

    d = result.design
    out = base_json(d.network, d.params, "sweep", result.status)
    out["sweep"] = {
        "spec": result.spec.to_dict(),
        "engine": result.engine,
        "engine_detail": result.engine_detail,
        "design": result.design_source,
        "wall_s": result.wall_s,
        "columns": list(result.columns),
        "modes": [{"mode": m.mode, "hub": m.hub, "max_flux_per_min": m.max_flux_per_min,
                   "max_flux_density_per_km": m.max_flux_density_per_km, "max_flux_level": m.max_flux_level}
                  for m in summarise(result)],
        "runs": [dict(r) for r in result.rows],
    }
    return out
