"""What ``skydesign design`` writes: the sized GraphML, the JSON result with its ``design`` block,
and the text summary. Rendering only; the design itself is computed in `skydesign.plan.design`."""

from __future__ import annotations

from skydesign.io import network_stem, refuse_overwriting_input
from skydesign.pipeline import size_json, write_sized
from skydesign.plan.design import DesignResult


#: Why a design with fewer than two airports says so (`skydesign simulate` flies between airports).
AIRPORTS_NOTE = ("skydesign simulate needs two; a design has them only where its streets end "
                 "(vertiports become intersections)")


def design_json(result: DesignResult, input_path: str | None = None, sha256: str = "") -> dict:
    """The JSON of `size` for the final design, with ``input`` naming the street file and a ``design`` block."""
    data = size_json(result.sizing)
    data["status"] = "certified" if result.certified else "not_certified"
    data["certificate"] = {
        "exact": result.certificate.status,
        "paper": "certified" if result.certificate.paper_certified else "not_certified",
        "min_clearance_m": result.certificate.min_clearance_m,
    }
    streets = result.streets.network
    data["input"] = {"path": input_path or streets.source, "sha256": sha256 or streets.sha256, "crs": streets.crs,
                     "street_nodes": int(streets.n_nodes), "street_pieces": int(streets.n_airways)}
    data["design"] = result.summary()
    net = result.built.network
    offset = {frozenset(net.airway_ids(e)): float(result.corridor_per_airway_m[e]) for e in range(net.n_airways)}
    for row in data["airways"]:
        row["street_offset_m"] = round(offset.get(frozenset((row["u"], row["v"])), 0.0), 3)
    return data


def write_design(path, result: DesignResult, input_path=None) -> None:
    """The sized GraphML of the design (never over the street file)."""
    if input_path is not None:
        refuse_overwriting_input(path, input_path)
    write_sized(path, result.sizing)


def summary_text(result: DesignResult) -> str:
    """A few lines for the terminal."""
    s = result.summary()
    det = s["detour"]
    lines = [
        f"design: {'CERTIFIED' if result.certified else 'NOT CERTIFIED'} (paper and exact), r_AW = {result.params.r_AW:g} m",
        f"  coverage {100 * s['coverage']:.1f} % of {s['junctions']} street junctions within {s['coverage_radius_m']:g} m",
        f"  {s['airways']} airways, {s['airway_km']:.2f} km, {s['intersections']} nodes; corridor max "
        f"{s['corridor_max_m']:.1f} m of {s['corridor_m']:g} m",
    ]
    if det["pairs"]:
        lines.append(f"  detour over the streets: median {det['median']:.2f}, worst {det['worst']:.2f} ({det['pairs']} pairs)")
    if s["vertiports"]:
        lines.append(f"  vertiports connected: {s['vertiports_connected']} of {s['vertiports']}")
    n = s["airports"]
    lines.append(f"  {n} airport{'' if n == 1 else 's'} (terminations with one airway)" + ("" if n >= 2 else f": {AIRPORTS_NOTE}"))
    lines.append(f"  {len(s['kept'])} streets kept, {len(s['merged'])} junction clusters merged, "
                 f"{len(s['straightened'])} streets straightened, {sum(d['count'] for d in s['dropped'])} dropped")
    for d in s["dropped"][:4]:
        lines.append(f"    dropped {d['count']}: {d['cause']}")
    rest = s["dropped"][4:]
    if rest:
        lines.append(f"    dropped {sum(d['count'] for d in rest)} more for {len(rest)} other causes (see the report)")
    return "\n".join(lines) + "\n"


def default_paths(input_path, report=None, output=None):
    """``reports/<stem>.design.html`` and ``<stem>.design.graphml`` beside it."""
    from pathlib import Path

    stem = network_stem(Path(input_path).name)
    report_path = Path(report) if report else Path("reports") / f"{stem}.design.html"
    output_path = Path(output) if output else report_path.parent / f"{stem}.design.graphml"
    return report_path, output_path


def run_design(network, flags, config_path, crs, method, vertiports_path, corridor_m, coverage_radius_m, maximize_width,
               coverage_floor, selection, output, report_path, no_report, json_path, echo, emit_json) -> int:
    """``skydesign design``: read, design, write; the exit code (0 certified, 1 no design found)."""
    import logging

    from skydesign.errors import InputError
    from skydesign.io import read_graph
    from skydesign.params import read_config, resolve_params
    from skydesign.plan.design import (
        DesignSettings,
        NoDesignFound,
        design_network,
        widest_design,
    )
    from skydesign.plan.streets import read_streets, read_vertiports

    log = logging.getLogger("skydesign")
    config = read_config(config_path) if config_path else {}
    raw = read_graph(network)
    log.info("design: reading the streets of %s and preparing them", network)
    streets = read_streets(raw, crs if crs is not None else config.get("crs"))
    params = resolve_params(flags, config, streets.network.graph_attrs, config_source=str(config_path or "config"))
    settings = DesignSettings(corridor_m=corridor_m, coverage_radius_m=coverage_radius_m, method=method, selection=selection)
    problems = settings.problems(params)
    if maximize_width and not (0.0 <= coverage_floor <= 1.0):
        problems.append(f"--coverage-floor {coverage_floor:g} is not a share between 0 and 1")
    if problems:
        raise InputError(problems)
    vertiports = read_vertiports(vertiports_path, streets) if vertiports_path else []
    report_file, output_file = default_paths(network, report_path, output)
    refuse_overwriting_input(output_file, network)
    if not no_report:
        refuse_overwriting_input(report_file, network)
    progress = lambda msg: log.info("%s", msg)
    try:
        if maximize_width:
            result = widest_design(streets, params, settings, vertiports, coverage_floor, progress=progress)
        else:
            result = design_network(None, params, settings, vertiports, streets=streets, progress=progress,
                                    tradeoff=not no_report)
    except NoDesignFound as exc:
        echo(f"design: no certified design found: {exc}")
        return 1
    echo(summary_text(result), nl=False)
    write_design(output_file, result, network)
    log.info("wrote %s", output_file)
    emit_json(json_path, design_json(result, str(network), raw.sha256))
    if not no_report:
        from skydesign.report.design import write_design_report

        write_design_report(report_file, result)
        log.info("wrote %s", report_file)
    return 0 if result.certified else 1
