"""From a street graph to a sized, certified sky-highway network (``skydesign design``).

The orchestrator: streets -> candidate chains (`candidates`) -> static conflicts (`conflicts`) ->
loop { select (`select`) -> build -> least design -> the failures become conflicts } until the least
design passes the paper's checks; then the design is written as a graph, read back, sized by
`skydesign.sizing.size` and certified by `skydesign.certify.certify` (paper and exact); a failure
there is learned the same way and the loop goes on. No design leaves this module uncertified.
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass, field, replace

import networkx as nx
import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from skydesign import __version__
from skydesign.certify import Certificate, certify
from skydesign.errors import InputError, SkydesignError
from skydesign.geometry import ranges
from skydesign.io import gc_deferred
from skydesign.network import Network, build_network
from skydesign.params import Params
from skydesign.plan import conflicts
from skydesign.plan.candidates import Candidates, candidates
from skydesign.plan.coverage import chain_coverage, segment_distance_m
from skydesign.plan.select import Problem, Selection, greedy, milp_select
from skydesign.plan.streets import HIGHWAY_RANK, Streets, read_streets
from skydesign.progress import Every
from skydesign.sizing import SizingResult, least_design, size

log = logging.getLogger("skydesign")

CORRIDOR_M = 15.0
COVERAGE_RADIUS_M = 150.0
#: Largest number of select -> check rounds before the design is given up as not found.
MAX_ROUNDS = 400
#: Spacing of the points at which the finished airways are measured against the streets, metres.
MEASURE_STEP_M = 0.25
#: Nodes between which detours are measured when no vertiports are given.
DETOUR_NODES = 16
#: Carriageway widths of the trade-off curve, as multiples of the design's r_AW (capped by the corridor).
TRADEOFF_FACTORS = (0.5, 0.75, 1.25, 1.5)
#: Resolution of the widest-width search, metres.
WIDTH_RESOLUTION_M = 0.25


class NoDesignFound(SkydesignError):
    """No certified design with an airway exists for these streets and parameters (exit 1)."""


@dataclass(frozen=True)
class DesignSettings:
    """What the design is asked for.

    Attributes
    ----------
    corridor_m : farthest an airway's centre line (outside its cylinders) may be from every street.
    coverage_radius_m : a junction within this, horizontally, of the design is covered.
    method : sizing of the final design, ``paper`` or ``exact`` (as `skydesign.sizing.size`).
    selection : ``greedy`` or ``milp``.
    milp_time_s : time limit of one integer program.
    """

    corridor_m: float = CORRIDOR_M
    coverage_radius_m: float = COVERAGE_RADIUS_M
    method: str = "paper"
    selection: str = "greedy"
    milp_time_s: float = 20.0

    def problems(self, params: Params) -> list[str]:
        out = []
        for name in ("corridor_m", "coverage_radius_m", "milp_time_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                out.append(f"{name} = {value!r}: give a positive number")
        if not out and self.corridor_m < params.r_AW:
            out.append(f"the corridor ({self.corridor_m:g} m) is narrower than the carriageway (r_AW = {params.r_AW:g} m): "
                       "widen it (--corridor) or narrow the carriageway (--r-aw)")
        if self.method not in ("paper", "exact"):
            out.append(f"--method must be paper or exact, not {self.method!r}")
        if self.selection not in ("greedy", "milp"):
            out.append(f"--selection must be greedy or milp, not {self.selection!r}")
        return out


@dataclass(frozen=True, eq=False)
class DesignResult:
    """A designed network and what it took.

    ``sizing`` is the final `SizingResult` (its design is the one written); ``certificate`` its
    certification by both methods; ``graph`` the networkx graph written as the sized GraphML;
    ``problem`` the selection model of the last round (static and learned conflicts).
    """

    streets: Streets
    candidates: Candidates
    built: conflicts.Built
    selection: Selection
    sizing: SizingResult
    certificate: Certificate
    graph: nx.Graph
    params: Params
    settings: DesignSettings
    vertiports: tuple
    covered: np.ndarray
    junctions: np.ndarray
    corridor_per_airway_m: np.ndarray
    detours: np.ndarray
    rounds: int
    elapsed_s: float
    levers: dict = field(default_factory=dict)
    tradeoff: tuple = ()
    problem: Problem | None = None

    @property
    def certified(self) -> bool:
        return bool(self.certificate.certified and self.certificate.paper_certified)

    @property
    def coverage(self) -> float:
        return float(self.covered.mean()) if len(self.covered) else 1.0

    @property
    def vertiports_connected(self) -> int:
        """Vertiports that are intersections of the (connected) design."""
        names = {n for _, d in self.graph.nodes(data=True) for n in str(d.get("vertiport", "")).split("; ") if n}
        return sum(1 for vp in self.vertiports if vp.name in names)

    @property
    def airway_km(self) -> float:
        return float(self.sizing.design.network.length_m.sum() / 1000.0)

    def summary(self) -> dict:
        """The JSON ``design`` block."""
        net = self.sizing.design.network
        det = self.detours
        return {
            "coverage": _r(self.coverage),
            "junctions": len(self.covered),
            "junctions_covered": int(self.covered.sum()),
            "coverage_radius_m": self.settings.coverage_radius_m,
            "corridor_m": self.settings.corridor_m,
            "corridor_max_m": _r(float(self.corridor_per_airway_m.max(initial=0.0))),
            "airway_km": _r(self.airway_km),
            "airways": int(net.n_airways),
            "intersections": int(net.n_nodes),
            "airports": len(net.airports),
            "r_AW": self.params.r_AW,
            "vertiports": len(self.vertiports),
            "vertiports_connected": self.vertiports_connected,
            "connected": bool(nx.is_connected(self.graph)) if self.graph.number_of_nodes() else False,
            "detour": {"pairs": len(det), "median": _r(float(np.median(det))) if len(det) else None,
                       "worst": _r(float(det.max())) if len(det) else None},
            "selection": self.selection.method,
            "rounds": self.rounds,
            "elapsed_s": _r(self.elapsed_s),
            **self.levers,
            "tradeoff": [dict(t) for t in self.tradeoff],
        }


def _r(x, digits: int = 4):
    return None if x is None or not math.isfinite(x) else round(float(x), digits)


# --------------------------------------------------------------------------- vertiports on streets
def place_vertiports(streets: Streets, vertiports, corridor_m: float) -> tuple[Streets, list]:
    """Put each vertiport on its nearest street (a node there, the street split); `InputError` for a
    vertiport farther than the corridor from every street, or vertiports in different street components."""
    if not vertiports:
        return streets, []
    xy = [p for p in streets.xy]
    edges = streets.edges.tolist()
    rank, names = list(streets.rank), list(streets.names)
    src = list(streets.source_nodes)
    nodes, problems = [], []
    for vp in vertiports:
        p = np.asarray(vp.xy, dtype=float)
        lines = shapely.linestrings(np.stack([np.asarray(xy)[np.asarray(edges)[:, 0]], np.asarray(xy)[np.asarray(edges)[:, 1]]], axis=1))
        e = int(shapely.STRtree(lines).nearest(shapely.Point(p)))
        d = float(shapely.distance(shapely.Point(p), lines[e]))
        if d > corridor_m:
            problems.append(f"vertiport {vp.name!r} is {d:.1f} m from the nearest street, farther than the corridor "
                            f"({corridor_m:g} m): move it onto a street or widen --corridor")
            continue
        a, b = edges[e]
        t = float(shapely.line_locate_point(lines[e], shapely.Point(p)))
        q = np.asarray(shapely.get_coordinates(shapely.line_interpolate_point(lines[e], t))[0])
        near = [n for n in (a, b) if np.hypot(*(np.asarray(xy[n]) - q)) < 1.0]
        if near:
            nodes.append(near[0])
            continue
        xy.append(q)
        src.append(())
        k = len(xy) - 1
        edges[e] = [a, k]
        edges.append([k, b])
        rank.append(rank[e])
        names.append(names[e])
        nodes.append(k)
    if problems:
        raise InputError(problems)
    junction = np.zeros(len(xy), dtype=bool)
    junction[: len(streets.junction)] = streets.junction
    out = Streets(streets.network, np.asarray(xy), np.asarray(edges, dtype=np.int64), np.asarray(rank), tuple(names), junction, tuple(src))
    G = out.graph
    comp = {n: i for i, cc in enumerate(nx.connected_components(G)) for n in cc}
    if len({comp[n] for n in nodes}) > 1:
        groups: dict = {}
        for vp, n in zip(vertiports, nodes):
            groups.setdefault(comp[n], []).append(vp.name)
        raise InputError("the vertiports lie in different components of the street graph, which no design can join: "
                         + "; ".join(", ".join(g) for g in groups.values()))
    return out, nodes


# --------------------------------------------------------------------------- model pieces
def covered_mask(junction_xy: np.ndarray, network: Network, radius_m: float) -> np.ndarray:
    """Junctions within ``radius_m`` horizontally of an airway centre line or intersection."""
    if not len(junction_xy):
        return np.zeros(0, dtype=bool)
    xy = network.xyz[:, :2]
    geoms = list(shapely.linestrings(np.stack([xy[network.edges[:, 0]], xy[network.edges[:, 1]]], axis=1))) + list(shapely.points(xy))
    j, _ = shapely.STRtree(geoms).query(shapely.points(junction_xy), predicate="dwithin", distance=radius_m)
    out = np.zeros(len(junction_xy), dtype=bool)
    out[j] = True
    return out


def corridor_per_airway(design, streets: Streets, step_m: float = MEASURE_STEP_M) -> np.ndarray:
    """Farthest point of each airway's centre line, outside its two cylinders, from every street, metres.

    The centre line is measured at points ``step_m`` apart: the largest of their distances to the
    nearest street (`_farthest_of_runs`, to within `CORRIDOR_SLACK_M`).
    """
    net = design.network
    u, v = net.edges[:, 0], net.edges[:, 1]
    start_m, end_m = design.r_IT[u], net.length_m - design.r_IT[v]
    measured = np.flatnonzero(~(end_m <= start_m))
    count = np.zeros(net.n_airways, dtype=np.int64)
    count[measured] = np.maximum(2, np.ceil((end_m[measured] - start_m[measured]) / step_m).astype(np.int64) + 1)
    out = np.zeros(net.n_airways)
    for lo in range(0, len(measured), CORRIDOR_BLOCK):
        e = measured[lo:lo + CORRIDOR_BLOCK]
        out[e] = _farthest_of_runs(streets, _centre_line_points(net, e, start_m[e], end_m[e], count[e]), count[e])
    return out


def _centre_line_points(net: Network, e: np.ndarray, start_m: np.ndarray, end_m: np.ndarray,
                        count: np.ndarray) -> np.ndarray:
    """The ``count[k]`` points of airway ``e[k]``'s centre line evenly from ``start_m[k]`` to ``end_m[k]``
    along it, one run after another: ``np.linspace``'s numbers, bit for bit (k steps plus the start,
    the end exact), for all the runs at once."""
    run, local = ranges(np.zeros(len(e), dtype=np.int64), count)
    along = local * ((end_m - start_m) / (count - 1))[run] + start_m[run]
    along[np.cumsum(count) - 1] = end_m
    t = along / net.length_m[e][run]
    p, q = net.xyz[net.edges[e, 0], :2], net.xyz[net.edges[e, 1], :2]
    return p[run] + t[:, None] * (q - p)[run]


#: Points of an airway's centre line whose nearest street is searched first (one in this many, and the last:
#: 16 m apart at `MEASURE_STEP_M`). The others are bounded by the nearest pieces of the two around them;
#: a denser search costs more than the points it spares (the 30,000-airway infeasible city's design:
#: 3.9 s at 16, 1.8 s at 64, 1.5 s at 128, the same distances to within 1.2e-12 m).
COARSE_STRIDE = 64
#: Airways measured at once by `corridor_per_airway` (bounds the point geometries held).
CORRIDOR_BLOCK = 256
#: How far below the largest sampled distance `_farthest_of_runs` may answer, metres (the sampling's own
#: error is up to half the sample spacing).
CORRIDOR_SLACK_M = 1e-6


def _farthest_of_runs(streets: Streets, xy: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Per run of points (``count[k]`` rows of ``xy`` (n, 2), one run after another), the largest
    distance of its points to the nearest street, or less by at most `CORRIDOR_SLACK_M`.

    The nearest street is searched at every `COARSE_STRIDE`-th point of a run (and its last); every
    other point is measured against the nearest street pieces of the two searched points around it
    (segments, in numpy), which bounds its distance from above. Only the points whose bound exceeds
    their run's largest distance so far by more than the slack are searched too: the others cannot
    raise it by more. Stretches between two searched points whose bounds all stay within it are left
    out before any of their points is measured (`_open_intervals`).
    """
    start = np.r_[0, np.cumsum(count)[:-1]]
    run, local = ranges(np.zeros(len(count), dtype=np.int64), count)
    left = start[run] + local // COARSE_STRIDE * COARSE_STRIDE
    right = np.minimum(left + COARSE_STRIDE, start[run] + count[run] - 1)
    first = left == np.arange(len(xy))  # each stretch's first point
    coarse = first | (local == count[run] - 1)
    near = np.full(len(xy), -1)
    dist = np.full(len(xy), np.nan)
    near[coarse], dist[coarse] = streets.nearest(xy[coarse])
    best = np.full(len(count), -np.inf)
    np.maximum.at(best, run[coarse], dist[coarse])
    rest = np.flatnonzero(~coarse)
    rest = rest[_open_intervals(xy, streets, near, dist, best, run, first, right)[left[rest]]]
    bound = np.minimum(_segment_distance_m(xy[rest], streets, near[left[rest]]),
                       _segment_distance_m(xy[rest], streets, near[right[rest]]))
    fine = rest[bound > best[run[rest]] + CORRIDOR_SLACK_M]
    _, dist[fine] = streets.nearest(xy[fine])
    np.maximum.at(best, run[fine], dist[fine])
    return best


def _open_intervals(xy, streets: Streets, near, dist, best, run, first, right) -> np.ndarray:
    """Per point, True where it starts a stretch between two searched points (``first``, to ``right``)
    whose inner points' bound (`_farthest_of_runs`) may exceed their run's largest distance so far.

    Along a straight run the distance to one street piece is convex, so on a stretch it is largest at
    an end: ``min`` over the two ends' nearest pieces of the larger of their two ends' distances bounds
    every inner point's bound from above. A stretch it keeps within the slack (less a rounding margin)
    holds no point that `_farthest_of_runs` would search: leaving it out gives the same answer.
    """
    lo = np.flatnonzero(first)
    hi = right[lo]
    lo, hi = lo[hi > lo + 1], hi[hi > lo + 1]  # stretches with inner points
    upper = np.minimum(np.maximum(dist[lo], _segment_distance_m(xy[hi], streets, near[lo])),
                       np.maximum(_segment_distance_m(xy[lo], streets, near[hi]), dist[hi]))
    margin = 1e-9 + 1e-14 * float(np.abs(xy).max(initial=0.0))  # the rounding of a distance, metres
    open_ = np.zeros(len(xy), dtype=bool)
    open_[lo[upper + margin > best[run[lo]] + CORRIDOR_SLACK_M]] = True
    return open_


def _segment_distance_m(xy: np.ndarray, streets: Streets, piece: np.ndarray) -> np.ndarray:
    """(k,) distance of each point to its street piece (a segment), metres."""
    return segment_distance_m(xy, streets.xy[streets.edges[piece, 0]], streets.xy[streets.edges[piece, 1]])


# --------------------------------------------------------------------------- the loop
def _select(problem: Problem, settings: DesignSettings, traces: dict | None = None) -> Selection:
    if settings.selection == "milp":
        return milp_select(problem, settings.milp_time_s)
    return greedy(problem, traces=traces)


def _round_trip(built: conflicts.Built, cands: Candidates, streets: Streets, params: Params, settings: DesignSettings, vertiports):
    """The built network as the output graph, read back, sized and certified."""
    G = output_graph(built, cands, streets, params, settings, vertiports)
    net = build_network(G)
    sized = size(net, params, method=settings.method)
    cert = certify(sized.design, "both")
    return G, net, sized, cert


def _learn_from_final(built: conflicts.Built, sized: SizingResult) -> list:
    """Failures of the read-back design, as conflicts on the built network's chains."""
    net = sized.design.network
    pos = {nid: i for i, nid in enumerate(built.network.node_ids)}
    node_map = np.array([pos[n] for n in net.node_ids])
    key = {(min(a, b), max(a, b)): e for e, (a, b) in enumerate(built.network.edges.tolist())}
    edge_map = [key[(min(node_map[a], node_map[b]), max(node_map[a], node_map[b]))] for a, b in net.edges.tolist()]
    chains_of = tuple(built.airway_chains[edge_map[e]] for e in range(net.n_airways))
    shadow = replace(built, network=net, airway_chains=chains_of)
    return conflicts.learned_conflicts(shadow, sized.design, exact=True)


def design_network(source, params: Params | None = None, settings: DesignSettings | None = None, vertiports=(),
                   crs: str | None = None, streets: Streets | None = None, progress=None, tradeoff: bool = False) -> DesignResult:
    """Design a sky-highway network over a street graph (module docstring).

    Parameters
    ----------
    source : a street GraphML path, a `RawGraph` or a networkx graph (ignored when ``streets`` is given).
    params : r_a, r_AW, h_AW, r_t, margin (default the paper's).
    settings : corridor, coverage radius, sizing method, selection method.
    vertiports : `Vertiport` records (street frame) the design must serve.
    crs : CRS of the street graph's x/y when it carries none.
    streets : an already read street base (`read_streets`), to design it again at other parameters.
    tradeoff : also design at the widths `TRADEOFF_FACTORS` times ``r_AW`` (the trade-off curve).

    Returns
    -------
    DesignResult
        Certified by the paper's and the exact checks (`DesignResult.certified`).

    Raises
    ------
    InputError
        Bad input: no street in the corridor, a vertiport off the streets or in another component,
        a corridor narrower than the carriageway.
    NoDesignFound
        No certified design was found.
    """
    t0 = time.perf_counter()
    params = (params or Params()).validated()
    settings = settings or DesignSettings()
    bad = settings.problems(params)
    if bad:
        raise InputError(bad)
    say = progress or (lambda msg: None)
    with gc_deferred():  # each step builds ~10 containers per street beside the street base (`gc_deferred`)
        base = streets if streets is not None else read_streets(source, crs)
        base, vp_nodes = place_vertiports(base, list(vertiports), settings.corridor_m)
        cands = _candidates(base, params, settings, vertiports, vp_nodes)
        say(f"{cands.n_chains} candidate streets between {cands.n_nodes} intersections")
        say("the conflicts between candidate streets: the paper's checks on them side by side")
        banned, static = conflicts.static_conflicts(cands, params)
        junction_xy = base.xy[base.junction]
        copies = [c for c, rule in banned.items() if rule == conflicts.COINCIDENT]  # each covers what its group's kept one does
        cover = chain_coverage(junction_xy, cands.vertices, settings.coverage_radius_m, skip=copies)
        forced = tuple(int(v) for v in np.flatnonzero(cands.forced))
        problem = Problem(cands.n_nodes, cands.ends, cands.weight, cands.length_m, cover, forced, dict(banned), static=static)
    problem, (sel, built, G, sized, cert), rounds = _certify_loop(problem, cands, base, params, settings, vertiports, say)
    _check_vertiports_served(G, vertiports)
    say(f"design certified after {rounds} rounds: {sized.design.network.n_airways} airways")
    with gc_deferred():
        covered = covered_mask(junction_xy, built.network, settings.coverage_radius_m)
        corridor = corridor_per_airway(_in_street_frame(built, sized), base)
        detours = detour_ratios(built, base, cands, vp_nodes)
    result = DesignResult(
        streets=base, candidates=cands, built=built, selection=sel, sizing=sized, certificate=cert, graph=G,
        params=params, settings=settings, vertiports=tuple(vertiports), covered=covered, junctions=junction_xy,
        corridor_per_airway_m=corridor, detours=detours, rounds=rounds, elapsed_s=time.perf_counter() - t0,
        problem=problem,
    )
    result = replace(result, levers=levers(result, banned, problem))
    if tradeoff:
        result = replace(result, tradeoff=tradeoff_curve(base, params, settings, vertiports, result))
    log.info("designed %s: coverage %.1f %% of %d junctions, %d airways, %.2f km, corridor max %.1f m, %d rounds, %.1f s",
             getattr(base.network, "source", "streets"), 100 * result.coverage, len(covered), sized.design.network.n_airways,
             result.airway_km, float(corridor.max(initial=0.0)), rounds, result.elapsed_s)
    return result


def _candidates(base: Streets, params: Params, settings: DesignSettings, vertiports, vp_nodes) -> Candidates:
    """The candidate chains of the street base, vertiports named; InputError when none is left."""
    cands = _name_vertiports(candidates(base, params, settings.corridor_m, vp_nodes), vertiports, vp_nodes)
    if cands.n_chains == 0:
        raise InputError(f"no street is left in the corridor: every street between two intersections is too short "
                         f"for two cylinders at r_AW = {params.r_AW:g} m (streets are merged within "
                         f"{cands.merge_radius_m:.1f} m); narrow the carriageway (--r-aw) or give a larger area")
    return cands


def _certify_loop(problem: Problem, cands: Candidates, base: Streets, params: Params, settings: DesignSettings,
                  vertiports, say=lambda message: None) -> tuple:
    """Select, build and check until a selection certifies (paper and exact) after its round trip.

    Each round adds the conflicts its failures teach (by the least design first, then by the
    read-back design); when a failed round teaches nothing, the selected chain of lowest weight is
    given up. Returns (the last problem, (selection, built, graph, sizing, certificate), rounds).
    ``say`` hears the round, its selection and the conflicts learned when a message is due
    (`skydesign.progress.Every`).
    """
    static = problem  # the static conflicts, indexed once
    learned: dict = {}
    runs_cache: dict = {}
    traces: dict = {}  # the greedy's growths, resumed by the next round (`GrowthTrace`)
    rounds = 0
    clock = Every()
    while rounds < MAX_ROUNDS:
        with gc_deferred():  # a round's networks and checks, collected when it ends
            rounds += 1
            problem = static.with_conflicts(learned.values())
            sel = _select(problem, settings, traces)
            if not sel.chains:
                break
            if clock.due():
                say(f"round {rounds}: {len(sel.chains)} candidate streets selected, {len(learned)} conflicts learned so far")
            built = conflicts.build(cands, sel.chains, params, settings.corridor_m, runs_cache)
            least, _, _ = least_design(built.network, params)
            new = [c for c in conflicts.learned_conflicts(built, least) if c.chains not in learned]
            if not new:
                G, _, sized, cert = _round_trip(built, cands, base, params, settings, vertiports)
                if cert.certified and cert.paper_certified:
                    return problem, (sel, built, G, sized, cert), rounds
                new = [c for c in _learn_from_final(built, sized) if c.chains not in learned]
                if not new:  # nothing to learn from: give up the chain of lowest weight among the selected
                    worst = min(sel.chains, key=lambda c: (cands.weight[c], cands.length_m[c]))
                    new = [conflicts.Conflict((worst,), "X")]
            for c in new:
                learned[c.chains] = c
    raise NoDesignFound(f"no certified design was found in {rounds} rounds ({len(learned)} conflicts learned): "
                        "try a smaller --r-aw or a wider --corridor")


def _check_vertiports_served(G, vertiports) -> None:
    """NoDesignFound when a vertiport is not on the certified graph."""
    served = {n for _, d in G.nodes(data=True) for n in str(d.get("vertiport", "")).split("; ") if n}
    missing = [vp.name for vp in vertiports if vp.name not in served]
    if missing:
        raise NoDesignFound(f"no certified design connects every vertiport: {', '.join(missing)} could not be joined "
                            "to the others without a conflict (too close to another vertiport or on streets that cannot "
                            "carry an airway); move them or narrow the carriageway")


def _name_vertiports(cands: Candidates, vertiports, vp_nodes) -> Candidates:
    if not vertiports:
        return cands
    names = list(cands.vertiport)
    where = {int(s): k for k, s in enumerate(cands.node_street)}
    for vp, n in zip(vertiports, vp_nodes):
        k = where.get(int(n))
        if k is not None:
            names[k] = vp.name if not names[k] else names[k] + "; " + vp.name
    return replace(cands, vertiport=tuple(names))


def _in_street_frame(built: conflicts.Built, sized: SizingResult):
    """The final radii on the built network (street frame, same node order by id)."""
    r = dict(zip(sized.design.network.node_ids, sized.design.r_IT.tolist()))
    r_IT = np.array([r[n] for n in built.network.node_ids])

    @dataclass(frozen=True)
    class _Frame:
        network: Network
        r_IT: np.ndarray

    return _Frame(built.network, r_IT)


# --------------------------------------------------------------------------- detours
#: Most distances `path_lengths_m` holds at once (it searches from the nodes in blocks of this many values).
PATH_BLOCK_VALUES = 1 << 22


def detour_ratios(built: conflicts.Built, streets: Streets, cands: Candidates, vp_nodes) -> np.ndarray:
    """Route length on the design over route length on the streets, between vertiport pairs (or,
    without vertiports, between up to `DETOUR_NODES` intersections of the design spread over it).

    A pair counts when both routes exist and the street route is longer than zero; pairs are in the
    order of the picked nodes (each with those after it).
    """
    net = built.network
    street_of = {}
    for i, k in enumerate(built.node_cand.tolist()):
        if k >= 0:
            street_of[i] = int(cands.node_street[k])
    if vp_nodes:
        want = {int(s) for s in vp_nodes}
        picks = [i for i, s in street_of.items() if s in want]
    else:
        picks = _spread([i for i in street_of if net.degree[i] != 2] or list(street_of), net.xyz[:, :2], DETOUR_NODES)
    if len(picks) < 2:
        return np.zeros(0)
    picks_street = np.array([street_of[i] for i in picks], dtype=np.int64)
    d_design = path_lengths_m(net.n_nodes, net.edges, net.length_m, np.asarray(picks, dtype=np.int64))
    d_street = path_lengths_m(len(streets.xy), streets.edges, streets.length_m, picks_street)
    out = []
    for a in range(len(picks) - 1):
        dd, ds = d_design[a, a + 1:], d_street[a, a + 1:]
        keep = np.isfinite(dd) & np.isfinite(ds) & (ds > 0)
        out.append(dd[keep] / ds[keep])
    return np.concatenate(out)


def path_lengths_m(n_nodes: int, edges: np.ndarray, length_m: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """(k, k) shortest route lengths between the ``nodes`` over an undirected graph, metres (row: from,
    column: to; ``inf`` where no route exists).

    Parameters
    ----------
    n_nodes : number of nodes; ``edges`` index them.
    edges : (m, 2) the two nodes of each edge (parallel edges count by the shortest; loops are ignored).
    length_m : (m,) non-negative length of each edge; an edge of length zero joins its nodes at no cost.
    nodes : (k,) the nodes routes start from and end at.

    Notes
    -----
    Dijkstra's search (`scipy.sparse.csgraph.dijkstra`) on a CSR matrix holding every edge in both
    directions, zero lengths kept as explicit entries (stored entries are edges there, whatever their
    value). A route's length is the sum of its edges' lengths from the source out, and the one reported
    is the least such sum: floating-point addition is monotone, so it does not depend on the order in
    which the search settles nodes of equal distance (any exact Dijkstra gives the same bits).
    """
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    length_m = np.asarray(length_m, dtype=float)
    loop = edges[:, 0] == edges[:, 1]
    u = np.concatenate([edges[~loop, 0], edges[~loop, 1]])
    v = np.concatenate([edges[~loop, 1], edges[~loop, 0]])
    w = np.concatenate([length_m[~loop], length_m[~loop]])
    order = np.lexsort((w, v, u))  # by (u, v), shortest first: keep the first of each pair
    u, v, w = u[order], v[order], w[order]
    first = np.ones(len(u), dtype=bool)
    first[1:] = (u[1:] != u[:-1]) | (v[1:] != v[:-1])
    graph = csr_matrix((w[first], (u[first], v[first])), shape=(n_nodes, n_nodes))
    nodes = np.asarray(nodes, dtype=np.int64)
    block = max(1, PATH_BLOCK_VALUES // max(n_nodes, 1))
    out = np.empty((len(nodes), len(nodes)))
    for lo in range(0, len(nodes), block):
        out[lo:lo + block] = dijkstra(graph, directed=True, indices=nodes[lo:lo + block])[:, nodes]
    return out


def _spread(nodes: list, xy: np.ndarray, k: int) -> list:
    """Up to ``k`` nodes spread out (farthest-point order from the first)."""
    if len(nodes) <= k:
        return nodes
    pts = xy[nodes]
    chosen = [0]
    dist = np.linalg.norm(pts - pts[0], axis=1)
    while len(chosen) < k:
        i = int(np.argmax(dist))
        chosen.append(i)
        dist = np.minimum(dist, np.linalg.norm(pts - pts[i], axis=1))
    return [nodes[i] for i in chosen]


# --------------------------------------------------------------------------- output graph
def _street_id(streets: Streets, node: int) -> str:
    src = streets.source_nodes[node] if node < len(streets.source_nodes) else ()
    if src:
        return "+".join(str(s) for s in src)
    if node < streets.network.n_nodes:
        return str(streets.network.node_ids[node])
    return f"v{node}"


def output_graph(built: conflicts.Built, cands: Candidates, streets: Streets, params: Params, settings: DesignSettings, vertiports) -> nx.Graph:
    """The design as a graph in the input's coordinates, with where each element came from."""
    net = built.network
    xy_in = streets.to_input(net.xyz[:, :2]) if net.n_nodes else np.zeros((0, 2))
    G = nx.Graph()
    if streets.network.crs is not None:
        G.graph["crs"] = streets.network.crs
    G.graph.update(designed_by=f"skydesign {__version__} design", corridor_m=float(settings.corridor_m),
                   coverage_radius_m=float(settings.coverage_radius_m))
    for i, nid in enumerate(net.node_ids):
        k = int(built.node_cand[i])
        attrs: dict[str, float | str] = {"x": float(xy_in[i, 0]), "y": float(xy_in[i, 1])}
        if k >= 0:
            attrs["role"] = "intersection"
            attrs["street_node"] = _street_id(streets, int(cands.node_street[k]))
            if len(cands.members[k]) > 1:
                attrs["merged_junctions"] = json.dumps([_street_id(streets, m) for m in cands.members[k]])
            if cands.vertiport[k]:
                attrs["vertiport"] = cands.vertiport[k]
        else:
            attrs["role"] = "bend"
        G.add_node(nid, **attrs)
    for e, (u, v) in enumerate(net.edges.tolist()):
        chains = built.airway_chains[e]
        names = list(dict.fromkeys(n for c in chains for n in cands.name[c].split("; ") if n))
        rank = min(int(cands.rank[c]) for c in chains)
        attrs = {"chains": json.dumps([int(c) for c in chains]), "length_m": float(net.length_m[e])}
        if names:
            attrs["name"] = "; ".join(names)
        if rank < len(HIGHWAY_RANK):
            attrs["highway_class"] = HIGHWAY_RANK[rank][0]
        G.add_edge(net.node_ids[u], net.node_ids[v], **attrs)
    return G


# --------------------------------------------------------------------------- what was done
def levers(result: DesignResult, banned: dict, problem: Problem) -> dict:
    """What was kept, merged, straightened, dropped and raised, with causes and street names."""
    cands = result.candidates
    sel = set(result.selection.chains)
    streets = result.streets

    def label(c):
        return cands.name[c] or f"unnamed street {_street_id(streets, cands.street_nodes[c][0])}-{_street_id(streets, cands.street_nodes[c][-1])}"

    dropped: dict = {}
    for seq, name, why in cands.dropped:
        dropped.setdefault(why, []).append(name or f"unnamed street {_street_id(streets, seq[0])}-{_street_id(streets, seq[-1])}")
    reasons = result.selection.reasons
    same_as = conflicts.coincident_chains(cands) if conflicts.COINCIDENT in banned.values() else None
    for c in range(cands.n_chains):
        if c in sel:
            continue
        b = reasons.get(c)
        if same_as is not None and banned.get(c) == conflicts.COINCIDENT:
            why = f"the same airway as {label(int(same_as[c]))} (coincident streets: one kept at most)"
        elif c in banned:
            why = conflicts.RULE_CAUSE.get(banned[c], banned[c]) + " (on its own)"
        elif b is None:
            why = "not needed for coverage or not reachable without a conflict"
        else:
            others = [label(o) for o in b.chains if o != c]
            why = conflicts.RULE_CAUSE.get(b.rule, b.rule) + (f" with {', '.join(others[:2])}" if others else "")
        dropped.setdefault(why, []).append(label(c))
    merged = [{"intersection": _street_id(streets, int(cands.node_street[k])),
               "junctions": [_street_id(streets, m) for m in cands.members[k]]}
              for k in range(cands.n_nodes) if len(cands.members[k]) > 1]
    straightened = [{"street": label(c), "street_vertices": len(cands.raw[c]), "airway_vertices": len(cands.vertices[c])}
                    for c in sorted(sel) if len(cands.raw[c]) > len(cands.vertices[c])]
    return {
        "kept": [label(c) for c in sorted(sel)],
        "merged": merged,
        "straightened": straightened,
        "straightened_through": [_street_id(streets, int(cands.node_street[v])) for v in result.built.straightened_through],
        "dropped": [{"cause": k, "streets": v, "count": len(v)} for k, v in sorted(dropped.items(), key=lambda kv: -len(kv[1]))],
        "raised": [],
        "merge_radius_m": _r(cands.merge_radius_m),
    }


# --------------------------------------------------------------------------- width
def _point(result: DesignResult | None, r_AW: float) -> dict:
    if result is None:
        return {"r_AW": r_AW, "coverage": 0.0, "airways": 0, "airway_km": 0.0, "certified": False}
    return {"r_AW": r_AW, "coverage": _r(result.coverage), "airways": int(result.sizing.design.network.n_airways),
            "airway_km": _r(result.airway_km), "certified": result.certified}


def _try(streets, params, settings, vertiports, r_AW):
    try:
        return design_network(None, params.with_(r_AW=r_AW), settings, vertiports, streets=streets)
    except NoDesignFound:
        return None


def tradeoff_curve(streets: Streets, params: Params, settings: DesignSettings, vertiports, at: DesignResult) -> tuple:
    """Coverage against r_AW: the design at `TRADEOFF_FACTORS` times ``r_AW`` and the given one."""
    points = {params.r_AW: _point(at, params.r_AW)}
    for f in TRADEOFF_FACTORS:
        r = round(min(params.r_AW * f, settings.corridor_m), 3)
        if r not in points and r > 0:
            points[r] = _point(_try(streets, params, settings, vertiports, r), r)
    return tuple(points[r] for r in sorted(points))


def widest_design(streets: Streets, params: Params, settings: DesignSettings, vertiports, coverage_floor: float,
                  progress=None) -> DesignResult:
    """The design at the widest r_AW (to `WIDTH_RESOLUTION_M`, at most the corridor) whose coverage
    reaches ``coverage_floor``: steps of 1.5x from the given r_AW, then bisection. The widths tried
    are the trade-off curve."""
    say = progress or (lambda msg: None)
    tried: dict = {}

    def ok(r):
        res = _try(streets, params, settings, vertiports, r)
        tried[r] = res
        say(f"r_AW = {r:.2f} m: " + ("no design" if res is None else f"coverage {100 * res.coverage:.1f} %"))
        return res is not None and res.coverage >= coverage_floor

    cap = settings.corridor_m
    r = min(params.r_AW, cap)
    if ok(r):  # widen until a width fails (hi) or the corridor is reached
        lo, hi = r, cap
        while lo < cap:
            nxt = min(lo * 1.5, cap)
            if not ok(nxt):
                hi = nxt
                break
            lo = nxt
    else:  # narrow until a width passes (lo)
        hi = r
        while True:
            if hi <= WIDTH_RESOLUTION_M:
                raise NoDesignFound(f"no carriageway width down to {hi:.2f} m gives a design covering "
                                    f"{100 * coverage_floor:.0f} % of the junctions")
            nxt = hi / 1.5
            if ok(nxt):
                lo = nxt
                break
            hi = nxt
    while hi - lo > WIDTH_RESOLUTION_M:
        mid = (lo + hi) / 2.0
        if ok(mid):
            lo = mid
        else:
            hi = mid
    best = tried[lo]
    curve = tuple(_point(tried[k], round(k, 3)) for k in sorted(tried))
    return replace(best, tradeoff=curve, levers={**best.levers, "coverage_floor": coverage_floor, "max_r_AW": _r(lo)})
