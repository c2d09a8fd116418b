"""Steps 6-7 on the chains: the airway pieces (`airway_pieces`), from the chains split at their
pruned bends (`skydesign.prepare.bends`) and their close points merged (`skydesign.prepare.points`)."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import shapely

from skydesign.geometry import distinct, distinct_pairs
from skydesign.prepare.bends import prune_bends
from skydesign.prepare.chains import Chains, clip_stubs
from skydesign.prepare.points import (
    contract_short_airways,
    merge_close_points,
    merge_duplicate_airways,
    snap_points_to_airways,
)
from skydesign.prepare.streets import Streets
from skydesign.prepare.tolerances import Tolerances


#: Rounds of snapping nodes onto airways and contracting short airways, at most (each may make work
#: for the other; real cities settle in two).
MERGE_ROUNDS = 4


@dataclass(frozen=True, eq=False)
class Pieces:
    """Airway pieces of the chains after steps 6-7: nodes (metres) and airways with their chains.

    ``node_xy_m`` (k, 2), ``node_xy_in`` (k, 2) input coordinates, ``is_bend`` (k,),
    ``node_sources`` per node the street-graph node ids, ``node_attrs`` per node the attributes
    copied from its single input node; ``edges`` (m, 2) node indices, ``chains_of`` per airway the
    chain indices it lies on; ``chain_nodes`` per chain its node sequence.
    """

    node_xy_m: np.ndarray
    node_xy_in: np.ndarray
    is_bend: np.ndarray
    node_sources: tuple
    node_attrs: tuple
    edges: np.ndarray
    chains_of: tuple
    chain_nodes: tuple


def airway_pieces(st: Streets, chains: Chains, labels: np.ndarray, centre: np.ndarray, tol: Tolerances, counts: dict) -> Pieces:
    """Steps 6-7: split the chains at their bends (pruned), then merge close points and twice-made airways."""
    used = distinct(np.concatenate([chains.a, chains.b])) if len(chains.a) else np.zeros(0, dtype=np.int64)
    where = np.full(len(centre), -1, dtype=np.int64)
    where[used] = np.arange(len(used))
    members_of: list[list[int]] = [[] for _ in range(len(centre))]
    for i, lab in enumerate(labels):
        members_of[lab].append(i)
    xy_parts = [centre[used]]
    where_ = where.tolist()
    sources = [[st.node_ids[i] for i in members_of[c]] for c in used]
    attrs = [dict(st.node_attrs[members_of[c][0]]) if len(members_of[c]) == 1 else {} for c in used]
    n = len(used)
    seqs, pruned = [], 0
    coords_all, owner = shapely.get_coordinates(np.asarray(chains.lines_m), return_index=True)
    cut = np.searchsorted(owner, np.arange(1, len(chains.a)))
    for coords, ca, cb in zip(np.split(coords_all, cut), chains.a.tolist(), chains.b.tolist()):
        kept = prune_bends(coords, tol.min_airway_m)
        pruned += len(coords) - len(kept)
        inner = kept[1:-1]
        xy_parts.append(inner)
        seqs.append([where_[ca], *range(n, n + len(inner)), where_[cb]])
        n += len(inner)
    xy_m = np.concatenate(xy_parts)
    is_bend = np.arange(n) >= len(used)
    sources += [[] for _ in range(n - len(used))]
    attrs += [{} for _ in range(n - len(used))]
    counts.update(bends_pruned=pruned, bends_split=int(np.count_nonzero(is_bend)))
    # single junctions keep their exact input coordinates
    xy_in = st.frame.from_m(xy_m) if n else np.zeros((0, 2))
    for row, c in enumerate(used):
        if len(members_of[c]) == 1:
            xy_in[row] = st.xy_in[members_of[c][0]]
    return _merged_pieces(_Nodes(xy_m, xy_in, is_bend, tuple(sources), tuple(attrs)), seqs, st, tol, counts)


@dataclass(frozen=True, eq=False)
class _Nodes:
    """Airway nodes while they are merged: metres, input coordinates, bend flag, street ids, attributes."""

    xy_m: np.ndarray
    xy_in: np.ndarray
    is_bend: np.ndarray
    sources: tuple
    attrs: tuple


def _regroup(nodes: _Nodes, group: np.ndarray, frame, xy_m: np.ndarray | None = None) -> _Nodes:
    """The nodes of each group made one: at ``xy_m`` (per group) if given, else at the mean of the
    group's junctions (of its bends if it has none); a group of one keeps its node as it is."""
    k = int(group.max()) + 1 if len(group) else 0
    size = np.bincount(group, minlength=k)
    junctions = np.bincount(group, weights=~nodes.is_bend, minlength=k)
    if xy_m is None:
        weight = np.where(junctions[group] > 0, (~nodes.is_bend).astype(float), 1.0)
        total = np.bincount(group, weights=weight, minlength=k)
        xy_m = np.column_stack([np.bincount(group, weights=weight * nodes.xy_m[:, d], minlength=k) for d in (0, 1)]) / total[:, None]
    xy_m = np.array(xy_m, dtype=float).reshape(k, 2)
    xy_in = frame.from_m(xy_m) if k else np.zeros((0, 2))
    lone = np.flatnonzero(size[group] == 1)
    xy_in[group[lone]] = nodes.xy_in[lone]
    xy_m[group[lone]] = nodes.xy_m[lone]
    sources: list[list] = [[] for _ in range(k)]
    attrs: list[dict] = [{} for _ in range(k)]
    size_ = size.tolist()
    for i, g in enumerate(group.tolist()):
        sources[g].extend(nodes.sources[i])
        if size_[g] == 1:
            attrs[g] = nodes.attrs[i]
    return _Nodes(xy_m=xy_m, xy_in=xy_in, is_bend=(junctions == 0) & (size == 1), sources=tuple(sources), attrs=tuple(attrs))


def _merged_pieces(nodes: _Nodes, seqs: list, st: Streets, tol: Tolerances, counts: dict) -> Pieces:
    """Step 7 on the split chains: close points merged, nodes beside airways snapped onto them,
    too-short airways contracted; each airway made twice kept once."""
    group = merge_close_points(nodes.xy_m, nodes.is_bend, tol.consolidate_m)
    counts["points_merged"] = len(group) - (int(group.max()) + 1 if len(group) else 0)
    nodes = _regroup(nodes, group, st.frame)
    seqs = _relabel(seqs, group)
    counts.update(points_snapped=0, short_airways_contracted=0)
    for _ in range(MERGE_ROUNDS):  # a contraction can put a node beside another airway, and so on
        seqs, snapped = _snap_chains(nodes.xy_m, seqs, tol.consolidate_m)
        group, xy_m = contract_short_airways(nodes.xy_m, _unique_pieces(seqs), tol.min_airway_m)
        counts["points_snapped"] += snapped
        counts["short_airways_contracted"] += len(group) - len(xy_m)
        nodes = _regroup(nodes, group, st.frame, xy_m)
        seqs = _relabel(seqs, group)
        if not snapped and len(group) == len(xy_m):
            break
    pieces = [(p, q, c) for c, seq in enumerate(seqs) for p, q in itertools.pairwise(seq)]
    edges = np.array([(p, q) for p, q, _ in pieces], dtype=np.int64).reshape(-1, 2)
    unique, of = merge_duplicate_airways(edges)
    # contraction can leave a dead end shorter than a stub: clipped as in step 5
    short_end = clip_stubs(unique[:, 0], unique[:, 1], np.linalg.norm(nodes.xy_m[unique[:, 0]] - nodes.xy_m[unique[:, 1]], axis=1),
                           tol.min_stub_m)
    counts["stubs_clipped"] += int(np.count_nonzero(~short_end))
    row_of = np.where(short_end, np.cumsum(short_end) - 1, -1)
    of = np.where(of >= 0, row_of[np.maximum(of, 0)], -1)
    unique = unique[short_end]
    chains_of: list[list] = [[] for _ in range(len(unique))]
    for (_, _, c), row in zip(pieces, of):
        if row >= 0 and c not in chains_of[row]:
            chains_of[row].append(c)
    counts["airways_merged"] = int(np.count_nonzero(of >= 0) - len(unique) - _repeats_within_chain(pieces, of))
    used = np.zeros(len(nodes.xy_m), dtype=bool)
    used[unique.ravel()] = True
    remap = np.cumsum(used) - 1
    kept = np.flatnonzero(used)
    return Pieces(
        node_xy_m=nodes.xy_m[used], node_xy_in=nodes.xy_in[used], is_bend=nodes.is_bend[used],
        node_sources=tuple(nodes.sources[g] for g in kept), node_attrs=tuple(nodes.attrs[g] for g in kept),
        edges=remap[unique], chains_of=tuple(chains_of),
        chain_nodes=tuple([int(remap[s]) for s in seq if used[s]] for seq in seqs),
    )


def _unique_pieces(seqs: list) -> np.ndarray:
    """(m, 2) the distinct node pairs, smaller first, of consecutive nodes of the chains."""
    pairs = np.array([(p, q) for seq in seqs for p, q in itertools.pairwise(seq) if p != q], dtype=np.int64).reshape(-1, 2)
    if not len(pairs):
        return pairs
    return np.column_stack(distinct_pairs(pairs[:, 0], pairs[:, 1], int(pairs.max()) + 1))


def _dedup_runs(seq: list) -> list:
    """A node sequence without consecutive repeats (pieces that point merging made self-loops)."""
    return [x for x, _ in itertools.groupby(seq)]


def _relabel(seqs: list, group: np.ndarray) -> list:
    """The node sequences with each node replaced by its group, without consecutive repeats."""
    of = group.tolist()
    return [_dedup_runs([of[s] for s in seq]) for seq in seqs]


def _snap_chains(xy_m: np.ndarray, seqs: list, tolerance_m: float) -> tuple[list, int]:
    """Insert into the chains' node sequences the nodes `snap_points_to_airways` finds beside them.

    Returns the new sequences and the number of nodes snapped.
    """
    edges = _unique_pieces(seqs)  # all the pieces: the chains repeat no node in a row (`_dedup_runs`)
    if not len(edges):
        return seqs, 0
    node, airway, t = snap_points_to_airways(xy_m, edges, tolerance_m)
    if not len(node):
        return seqs, 0
    inserted: dict = {}
    ends = edges.tolist()
    for n_, e, tt in sorted(zip(node.tolist(), airway.tolist(), t.tolist()), key=lambda r: r[2]):
        inserted.setdefault(tuple(ends[e]), []).append(n_)
    touched = {p for key in inserted for p in key}
    out = []
    for seq in seqs:
        if touched.isdisjoint(seq):  # no piece of it takes a node: as it is
            out.append(seq)
            continue
        new = [seq[0]]
        for p, q in itertools.pairwise(seq):
            if (p, q) in inserted:
                new += inserted[(p, q)]
            elif (q, p) in inserted:
                new += inserted[(q, p)][::-1]
            new.append(q)
        out.append(_dedup_runs(new))
    return out, len(node)


def _repeats_within_chain(pieces, of) -> int:
    """Airway pieces that repeat an earlier piece of the same chain (a chain folding back on a merged point)."""
    seen, n = set(), 0
    for (_, _, c), row in zip(pieces, of):
        if row >= 0:
            n += (row, c) in seen
            seen.add((row, c))
    return n
