"""The application layer: each result is built here once, for the command line and the Python API.

A sizing result derives its analysis once (`SizingResult.allows`); a simulation run carries the certificate
of the geometry it flew (`SimulationRun`). The outputs (`skydesign.export`, `skydesign.report`) only
render them.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import numpy as np

from skydesign.certify import Certificate, certify
from skydesign.crs import check_margin
from skydesign.design import Design, design_from_network
from skydesign.errors import InputError
from skydesign.export import airway_rows, base_json, node_rows, violation_counts, violation_dicts
from skydesign.io import (
    graphml_text,
    json_number,
    network_stem,
    read_graph,
    refuse_overwriting_input,
    with_attributes,
    write_text_atomic,
)
from skydesign.network import KIND_NAMES, Network, build_network
from skydesign.params import Params, read_config, resolve_params, uniform_radii
from skydesign.sizing import SizingResult, size

log = logging.getLogger("skydesign")


def load(path, crs=None, flags: dict | None = None, config_path=None) -> tuple[Network, Params, dict]:
    """Read and validate a network and resolve its parameters (flag > config > graph > default).

    Refuses (`InputError`) a network whose local frame could err past the margin (`check_margin`).

    Returns the network, the parameters, and the config table (for other keys it may hold).
    """
    config = read_config(config_path) if config_path else {}
    raw = read_graph(path)
    crs = crs if crs is not None else config.get("crs")
    network = build_network(raw, crs=crs)
    params = resolve_params(flags, config, network.graph_attrs, config_source=str(config_path or "config"))
    try:
        check_margin(network.frame, params.margin, float(network.length_m.max(initial=0.0)))
    except InputError as err:
        raise InputError([f"{network.source}: {p}" for p in err.problems]) from None
    log.info(
        "read %s: %d nodes, %d airways; parameters %s",
        network.source, network.n_nodes, network.n_airways,
        ", ".join(f"{k}={v:g}" for k, v in params.to_dict().items()),
    )
    return network, params, config


def certify_file(path, method="both", crs=None, flags=None, config_path=None, r_IT=None, r_IS=None,
                 progress=None) -> Certificate:
    network, params, config = load(path, crs, flags, config_path)
    r_IT, r_IS = uniform_radii(r_IT, r_IS, config, config_path)
    design = design_from_network(network, params, r_IT=r_IT, r_IS=r_IS)
    return certify(design, method, progress)


# --------------------------------------------------------------------------- sizing outputs
def size_json(result: SizingResult, simulation=None) -> dict:
    """The JSON result of ``size`` (docs/interface.md), with the metrics of ``simulation`` when one ran."""
    d = result.design
    net = d.network
    cert = result.certificate
    out = base_json(net, d.params, result.method, result.status)
    out["nodes"] = node_rows(net, d.r_IT, cert.checks, binding=result.binding_r_IT)
    for row, paper in zip(out["nodes"], result.paper_r_IT):
        row["paper_r_IT"] = json_number(paper)
        row.pop("required_r_IT", None)
        row.pop("slack", None)
    out["airways"] = airway_rows(net, d.r_IS, cert.checks, binding=result.binding_r_IS)
    for row in out["airways"]:
        row.pop("required_r_IS", None)
    if result.max_r_AW_local is not None:
        for row, lim in zip(out["airways"], result.max_r_AW_local):
            row["max_r_AW"] = json_number(lim)
    out["violations"] = violation_dicts(result.violations, net)
    out.update(violation_counts(cert.n_failed, cert.violations, cert.counted_all))
    if result.max_r_AW is not None:
        out["max_r_AW"] = json_number(result.max_r_AW)
    if result.method == "exact":
        ratio = d.r_IT / np.maximum(result.paper_r_IT, 1e-300)
        out["exact"] = {
            "min_clearance_m": json_number(cert.min_clearance_m),
            "r_IT_exact_over_paper": {"min": json_number(ratio.min()), "median": json_number(np.median(ratio)), "max": json_number(ratio.max())},
        }
    out["notes"] = list(result.notes)
    out["city_allows"] = result.allows.to_dict()  # obstacles by cause, hosted widths
    if simulation is not None:
        out["simulation"] = simulation.metrics
    return out


def sized_attributes(result: SizingResult) -> tuple[dict, dict, dict]:
    """What `size` adds to the input graph: graph, per-node and per-edge attributes (docs/interface.md).

    Nodes and edges are keyed as in the input graph (edges ``(u, v)`` or ``(u, v, key)``).
    """
    d = result.design
    net = d.network
    G = _input_graph(net)
    nodes = {}
    raw = None  # the graph's own node keys by their string ids, for graphs whose keys are not strings
    for node, r_IT, h_IT, kind in zip(net.node_ids, d.r_IT.tolist(), d.h_IT.tolist(), net.kind.tolist()):
        if node not in G:
            raw = raw if raw is not None else {str(n): n for n in G.nodes}
            node = raw[node]
        nodes[node] = {"r_IT": r_IT, "h_IT": h_IT, "kind": KIND_NAMES[kind]}
    edges = {}
    r_IS = d.r_IS.tolist()
    r_AW = None if np.all(d.r_AW == d.params.r_AW) else d.r_AW.tolist()
    multi = G.is_multigraph()
    for e, refs in enumerate(net.edge_refs):
        extra = {"r_IS": r_IS[e]} if r_AW is None else {"r_IS": r_IS[e], "r_AW": r_AW[e]}
        for ref in refs:
            edges[tuple(ref) if multi else (ref[0], ref[1])] = extra
    return {**d.params.to_dict(), "method": result.method}, nodes, edges


def _input_graph(net: Network) -> nx.Graph:
    """The graph ``net`` was built from, which the sized outputs extend; `InputError` for a network
    made without one."""
    if net.graph is None:
        raise InputError(f"{net.source}: the network has no input graph (Network.graph is None), so "
                         "there is no graph to add the design to: build it with build_network, read_network or from_arrays")
    return net.graph


def sized_graph(result: SizingResult) -> nx.Graph:
    """The input graph with every attribute kept, plus the design (docs/interface.md)."""
    return with_attributes(_input_graph(result.design.network), *sized_attributes(result), drop_defaults=True)


def write_sized(path, result: SizingResult) -> None:
    """The sized GraphML (`sized_graph`), written without copying the input graph."""
    refuse_overwriting_input(path, result.design.network.source)
    graph_extra, node_extra, edge_extra = sized_attributes(result)
    G = _input_graph(result.design.network)
    write_text_atomic(path, graphml_text(G, graph_extra, node_extra, edge_extra, drop_defaults=True))


def write_size_geojson(path, result: SizingResult, crs: str = "wgs84") -> None:
    """``size --geojson``: the sized volumes, violations and their causes (`skydesign.export.geojson`)."""
    from skydesign.export.geojson import sizing_geojson_text, warn_if_local
    from skydesign.io import write_geojson

    warn_if_local(result.design.network, crs)
    write_geojson(path, sizing_geojson_text(result, crs), result.design.network.source)


def write_certificate_geojson(path, cert: Certificate, crs: str = "wgs84") -> None:
    """``certify --geojson``: the certified volumes and the violations, with their causes."""
    from skydesign.export.geojson import geojson_text, warn_if_local
    from skydesign.io import write_geojson
    from skydesign.sizing.diagnosis import certificate_allows

    paper = certificate_allows(cert, paper=True) if cert.method == "both" else None
    warn_if_local(cert.design.network, crs)
    text = geojson_text(cert.design, cert, allows=certificate_allows(cert), paper_allows=paper, crs=crs)
    write_geojson(path, text, cert.design.network.source)


def short_simulation(design: Design):
    """The end-to-end check of ``size``: a short, bounded run (4 UAVs per airport, at most 40)."""
    from skydesign.simulate import SwarmSettings, simulate

    uavs = min(40, 4 * max(1, int((design.network.kind == 0).sum())))
    log.info("simulating %d UAVs through the design (--no-simulate skips this)", uavs)
    return simulate(design, SwarmSettings(uavs=uavs, seed=0))


def simulation_design(network: Network, params: Params, size_first: bool = False, r_IT=None, r_IS=None) -> Design:
    """The design a simulation flies: the radii stored in the file (uniform ``r_IT``/``r_IS`` filling
    gaps), or with ``size_first`` the paper's least design (`InputError` when it is infeasible)."""
    if not size_first:
        return design_from_network(network, params, r_IT=r_IT, r_IS=r_IS)
    sized = size(network, params)
    if not sized.feasible:
        raise InputError(f"{network.source} is infeasible with these parameters ({len(sized.violations)} violations): "
                         "run skydesign size to see why")
    return sized.design


@dataclass(frozen=True, eq=False)
class SimulationRun:
    """A simulation and the certificate of the geometry it flew (``certificate.method``: `flight_method`)."""

    design: Design
    certificate: Certificate
    simulation: object


def flight_method(design: Design, size_first: bool = False) -> str:
    """The check of a flown geometry: ``paper`` for a design sized first, else the method its file
    was sized with (graph attribute ``method``), else ``both``."""
    if size_first:
        return "paper"
    method = str(design.network.graph_attrs.get("method", "")).strip().lower()
    return method if method in ("paper", "exact") else "both"


def simulation_run(design: Design, simulation, method: str | None = None) -> SimulationRun:
    """``simulation`` over ``design`` with the certificate of that geometry (by ``method``, default `flight_method`)."""
    return SimulationRun(design, certify(design, method or flight_method(design)), simulation)


def default_outputs(input_path, report=None, output=None, variant: str | None = None) -> tuple[Path, Path]:
    """The report and the sized GraphML of ``size``, named by what they hold.

    Defaults ``reports/<stem>.html`` and ``<stem>.sized.graphml`` beside the report; a ``variant``
    (``capacity``, ``exact``) joins the stem, so designs of different kinds never replace each
    other. Given only ``-o X.sized.graphml``, the report is ``X.html`` beside it.
    """
    stem = network_stem(Path(input_path).name) + (f".{variant}" if variant else "")
    if report:
        report_path = Path(report)
    elif output:
        name = network_stem(Path(output).name)
        report_path = Path(output).with_name((name[: -len(".sized")] if name.endswith(".sized") else name) + ".html")
    else:
        report_path = Path("reports") / f"{stem}.html"
    output_path = Path(output) if output else report_path.parent / f"{stem}.sized.graphml"
    return report_path, output_path


def regenerate_case_reports(cases_dir="cases", reports_dir="reports", simulate: bool = True, method: str = "paper",
                            progress=None) -> list[Path]:
    """Size every ``cases_dir/*.graphml`` and write ``reports_dir/<stem>.html`` (what ``size`` writes).

    With ``simulate`` a short simulation is added to feasible designs (as ``skydesign size`` does).
    Returns the written paths.
    """
    from skydesign.report import write_sizing_report

    out = []
    for case in sorted(Path(cases_dir).glob("*.graphml")):
        if case.name.endswith(".sized.graphml"):
            continue
        net, params, _ = load(case)
        result = size(net, params, method=method)
        sim = short_simulation(result.design) if simulate and result.feasible else None
        report, _ = default_outputs(case, Path(reports_dir) / (case.name[: -len(".graphml")] + ".html"))
        write_sizing_report(report, result, simulation=sim)
        if progress:
            progress(f"{case}: {result.status}, wrote {report} ({report.stat().st_size / 1024:.0f} KiB)")
        out.append(report)
    return out


__all__ = [
    "SimulationRun",
    "certify_file",
    "default_outputs",
    "flight_method",
    "load",
    "regenerate_case_reports",
    "short_simulation",
    "simulation_design",
    "simulation_run",
    "size_json",
    "sized_attributes",
    "sized_graph",
    "write_certificate_geojson",
    "write_size_geojson",
    "write_sized",
]
