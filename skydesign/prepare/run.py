"""`prepare`: the steps chained, one log line with the counts."""

from __future__ import annotations

import logging
import time

import networkx as nx
import numpy as np
import shapely

from skydesign import crs as frames
from skydesign.errors import InputError
from skydesign.io import RawGraph, gc_paused
from skydesign.params import Params
from skydesign.prepare.chains import Chains, street_chains
from skydesign.prepare.output import (
    AirwayArrays,
    PreparedNetwork,
    PrepareSummary,
    airway_arrays,
    airway_graph,
    airway_lengths_m,
    graph_attributes,
)
from skydesign.prepare.pieces import Pieces, airway_pieces
from skydesign.prepare.streets import Streets, read_streets
from skydesign.prepare.tolerances import Tolerances, resolve_tolerances
from skydesign.progress import Every

log = logging.getLogger("skydesign")


def prepare(
    raw: RawGraph | nx.Graph,
    crs: str | None = None,
    simplify_tolerance_m: float | None = None,
    consolidate_tolerance_m: float | None = None,
    min_stub_m: float | None = None,
    merge_tolerance_m: float | None = None,
    min_airway_m: float | None = None,
    params: Params | None = None,
) -> PreparedNetwork:
    """Turn a street graph into a network of straight, level airways.

    Parameters
    ----------
    raw : a `RawGraph` from `skydesign.io.read_graph`, or a networkx graph (Graph, DiGraph,
        MultiGraph or MultiDiGraph; attributes typed or all text, as OSMnx writes them).
    crs : CRS of the node coordinates; wins over the graph's ``crs`` attribute. Neither: metres in
        a local frame (but ``lon``/``lat`` node attributes without ``x``/``y`` are EPSG:4326).
    simplify_tolerance_m, consolidate_tolerance_m, merge_tolerance_m, min_stub_m, min_airway_m :
        the `Tolerances`, metres; each one not given comes from ``params`` (`default_tolerances`).
    params : the design parameters the defaults are derived from (default: the paper's).

    Returns
    -------
    PreparedNetwork
        ``.graph`` is accepted by `skydesign.network.build_network` (no duplicate, zero-length or
        sloped airways); ``.summary`` counts what was done.

    Raises
    ------
    InputError
        Listing every problem: missing or non-numeric coordinates, bad WKT, unknown CRS, bad
        tolerances.
    """
    raw = RawGraph.of(raw)
    made, summary, warnings = _prepare(raw, crs, params, True, simplify_tolerance_m=simplify_tolerance_m,
                                       consolidate_tolerance_m=consolidate_tolerance_m, min_stub_m=min_stub_m,
                                       merge_tolerance_m=merge_tolerance_m, min_airway_m=min_airway_m)
    return PreparedNetwork(graph=made, summary=summary, warnings=warnings, source=raw.path, sha256=raw.sha256)


def prepare_arrays(raw: RawGraph | nx.Graph, crs: str | None = None, params: Params | None = None,
                   **tolerances) -> tuple[AirwayArrays, PrepareSummary, tuple]:
    """`prepare` without its graph: what `skydesign.network.build_network` reads from it, as
    `AirwayArrays` (the same nodes, positions and airways in the same order), with the summary and
    the warnings (logged as `prepare` logs them). For `skydesign.plan.streets.read_streets`, which
    needs no other street attribute: building and reading back the graph was most of a city's read."""
    return _prepare(RawGraph.of(raw), crs, params, False, **tolerances)


def _prepare(raw: RawGraph, crs: str | None, params: Params | None, graph: bool, **tolerances):
    """The steps of `prepare`; the graph (``graph``) or its `AirwayArrays`, the summary, the warnings."""
    t0 = time.perf_counter()
    params = (params or Params()).validated()
    tol = resolve_tolerances(params, **tolerances)
    clock = Every()

    def stage(name: str) -> None:
        if clock.due():
            log.info("prepare: %s (%.1f s so far)", name, time.perf_counter() - t0)

    with gc_paused():  # a few small containers per street edge, none in a cycle: the collector would rescan them all
        st = read_streets(raw, crs)
        warnings = list(st.warnings)
        counts: dict = {}
        stage("the street chains: junctions consolidated, parallel edges merged, stubs clipped")
        chains, labels, centre = street_chains(st, tol, counts, warnings, raw.path)
        stage("the airway pieces: bends split, close points and twice-made airways merged")
        pieces = airway_pieces(st, chains, labels, centre, tol, counts)
        stage("the airway graph")
        attrs = graph_attributes(st, raw, tol, params)
        airway_m = airway_lengths_m(pieces)
        made = airway_graph(st, chains, pieces, attrs, airway_m) if graph else airway_arrays(st, chains, pieces, attrs)
    summary = _summary(st, tol, counts, pieces, airway_m, _max_offset(chains, pieces), t0)
    if not len(pieces.edges):
        raise InputError(_nothing_left(raw.path, st, len(st.u)))
    log.info(summary.line())
    for w in warnings:
        log.warning(w)
    return made, summary, tuple(warnings)


def _summary(st: Streets, tol: Tolerances, counts: dict, pieces: Pieces, airway_m: np.ndarray, max_offset_m: float,
             t0: float) -> PrepareSummary:
    """The `PrepareSummary` of one run: the steps' ``counts``, the sizes in and out (``airway_m`` the
    airways' lengths), the tolerances."""
    return PrepareSummary(
        input_nodes=len(st.node_ids),
        input_edges=len(st.u),
        **counts,
        output_nodes=len(pieces.node_xy_m),
        output_airways=len(pieces.edges),
        min_airway_length_m=float(airway_m.min()) if len(airway_m) else 0.0,
        total_airway_length_m=float(airway_m.sum()),
        max_offset_m=max_offset_m,
        simplify_tolerance_m=tol.simplify_m,
        consolidate_tolerance_m=tol.consolidate_m,
        merge_tolerance_m=tol.merge_m,
        min_stub_m=tol.min_stub_m,
        min_airway_m=tol.min_airway_m,
        crs=st.frame.crs,
        elapsed_s=time.perf_counter() - t0,
    )


def _nothing_left(source: str, st, edges_in: int) -> str:
    """Why ``prepare`` has no airway to write, and what to try."""
    if edges_in == 0:
        return (f"{source} has no edges ({len(st.xy_in)} node(s)): a street graph needs at least one street "
                "between two nodes; is it the whole file, or an empty extract?")
    if st.frame.crs is None and frames.looks_like_lonlat(st.xy_in):
        hint = ("x and y look like longitude/latitude but the file has no crs, so they were read as metres "
                "and every junction is within the consolidation tolerance of the others: pass --crs EPSG:4326")
    else:
        hint = "check the file's crs and the tolerances (--consolidate-tolerance, --min-stub)"
    return f"{source}: nothing is left after preparing its {edges_in} edge(s): no airway to write; {hint}"


def _max_offset(chains: Chains, pieces: Pieces) -> float:
    """The farthest a street centre line lies from the airways made of it (Hausdorff), metres."""
    if not len(chains.street_m):
        return 0.0
    size = np.fromiter(map(len, pieces.chain_nodes), dtype=np.int64, count=len(pieces.chain_nodes))
    made = np.empty(int(np.count_nonzero(size)), dtype=object)  # each chain's airways as one line (a point if one node)
    live = size[size > 0]
    flat = np.fromiter((i for s in pieces.chain_nodes for i in s), dtype=np.int64, count=int(size.sum()))
    owner = np.repeat(np.arange(len(live)), live)
    line = live[owner] > 1
    if line.any():
        made[live > 1] = shapely.linestrings(pieces.node_xy_m[flat[line]], indices=(np.cumsum(live > 1) - 1)[owner[line]])
    made[live == 1] = shapely.points(pieces.node_xy_m[flat[~line]])
    streets = chains.street_m[size > 0]
    return float(np.max(shapely.hausdorff_distance(streets, made))) if len(made) else 0.0
