"""Which candidate chains cover which junctions, without listing every pair (`Coverage`).

A junction is covered by a chain when it lies within the coverage radius of the chain's polyline
(shapely's ``dwithin``). Where many chains pass near many junctions (a fan of near-parallel streets,
each within the radius of most junctions) the pairs are quadratic in number. Here the junctions are
sorted along a quadtree (Morton order), so that each node of the tree holds a range of them, and a
chain covers whole nodes (*blocks*: the node's box lies within the radius of one of the chain's
segments, its four corners measured) and single junctions of the leaves its radius only crosses (each
measured in numpy, and by shapely within rounding of the radius). Nodes that lie farther than the radius
from every segment are left out whole. A chain whose surroundings hold few junctions
(`SPARSE_JUNCTIONS`) is measured against each of them, as a street of a city is. A chain's blocks and
single junctions are disjoint, so counts are sums.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np
import shapely
from scipy.sparse import csr_matrix

from skydesign.geometry import distinct, ranges

#: Junctions a tree node holds before it is split in four.
LEAF_JUNCTIONS = 16
#: Levels of the quadtree (Morton codes of this many bits per axis).
DEPTH = 20
#: Chains whose grown bounding box meets tree nodes of at most this many junctions in all are measured
#: against each of those junctions (an STRtree), not through the tree's blocks.
SPARSE_JUNCTIONS = 256
#: Junctions of the leaves measured at once against their chains (bounds the arrays held).
SINGLES_PIECE = 1 << 18
#: Margin of the block and far tests against rounding, metres (plus 1e-12 of the coordinates' size).
MARGIN_M = 1e-6
#: `Coverage.covering` gathers at most this many positions by slices, more through `ranges`.
FEW_POSITIONS = 64


@dataclass(frozen=True, eq=False)
class Coverage:
    """Chains against junctions: chain ``c`` covers the junctions at positions ``lo[n]:hi[n]`` of
    ``order`` for each of its blocks ``n``, and those at its single positions.

    Attributes
    ----------
    n_chains, n_junctions : the shape of the relation.
    order : (J,) the junction at each position (positions are the tree's order).
    node_lo, node_hi : (m,) the positions of each tree node (its range).
    block_start, block_node : per chain, the nodes it covers whole (CSR).
    single_start, single_pos : per chain, the positions it covers outside its blocks (CSR).
    node_chains_start, node_chains : per node, the chains that cover it whole (CSR).
    pos_chains_start, pos_chains : per position, the chains that cover it as a single position (CSR).
    pos_blocks_start, pos_blocks : per position, the nodes holding it that some chain covers whole (CSR).
    """

    n_chains: int
    n_junctions: int
    order: np.ndarray
    node_lo: np.ndarray
    node_hi: np.ndarray
    block_start: np.ndarray
    block_node: np.ndarray
    single_start: np.ndarray
    single_pos: np.ndarray
    node_chains_start: np.ndarray
    node_chains: np.ndarray
    pos_chains_start: np.ndarray
    pos_chains: np.ndarray
    pos_blocks_start: np.ndarray
    pos_blocks: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return (self.n_chains, self.n_junctions)

    @classmethod
    def build(cls, n_chains: int, n_junctions: int, order: np.ndarray, node_lo: np.ndarray, node_hi: np.ndarray,
              blocks: tuple[np.ndarray, np.ndarray], singles: tuple[np.ndarray, np.ndarray]) -> "Coverage":
        """The relation of ``blocks`` (chain, node) and ``singles`` (chain, position) over the nodes'
        ranges of positions (a chain's blocks and singles disjoint)."""
        bc, bn = blocks
        sc, sp = singles
        pos, node = _holding(distinct(bn), node_lo, node_hi)

        def by(key):
            return np.argsort(key, kind="stable")

        return cls(n_chains, n_junctions, order, node_lo, node_hi, _starts(bc, n_chains), bn[by(bc)], _starts(sc, n_chains),
                   sp[by(sc)], _starts(bn, len(node_lo)), bc[by(bn)], _starts(sp, n_junctions), sc[by(sp)],
                   _starts(pos, n_junctions), node[by(pos)])

    @classmethod
    def of_matrix(cls, matrix) -> "Coverage":
        """The relation of a (c, J) sparse matrix whose nonzero entries are the pairs, as single positions."""
        m = csr_matrix(matrix)
        m.eliminate_zeros()
        rows = np.repeat(np.arange(m.shape[0]), np.diff(m.indptr))
        empty = np.zeros(0, dtype=np.int64)
        return cls.build(m.shape[0], m.shape[1], np.arange(m.shape[1]), np.array([0]), np.array([m.shape[1]]),
                         (empty, empty), (rows, m.indices.astype(np.int64)))

    def counts(self) -> np.ndarray:
        """(c,) junctions each chain covers."""
        owner = np.repeat(np.arange(self.n_chains), np.diff(self.block_start))
        size = (self.node_hi - self.node_lo)[self.block_node]
        return np.bincount(owner, weights=size, minlength=self.n_chains).astype(np.int64) + np.diff(self.single_start)

    @cached_property
    def _starts(self) -> tuple[list, list, list, list]:
        """The CSR starts as Python lists (the greedy reads them one chain or position at a time):
        single_start, block_start, pos_chains_start, pos_blocks_start."""
        return (self.single_start.tolist(), self.block_start.tolist(), self.pos_chains_start.tolist(),
                self.pos_blocks_start.tolist())

    def positions(self, c: int) -> np.ndarray:
        """The positions chain ``c`` covers (its blocks' ranges, then its single positions)."""
        single_start, block_start, _, _ = self._starts
        singles = self.single_pos[single_start[c]:single_start[c + 1]]
        if block_start[c] == block_start[c + 1]:
            return singles
        nodes = self.block_node[block_start[c]:block_start[c + 1]]
        _, pos = ranges(self.node_lo[nodes], self.node_hi[nodes] - self.node_lo[nodes])
        return np.concatenate([pos, singles])

    def junctions(self, c: int) -> np.ndarray:
        """The junctions chain ``c`` covers."""
        return self.order[self.positions(c)]

    def covering(self, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The chains covering any of the distinct positions ``pos`` and how many of them each covers, as
        entries that may repeat a chain (its counts add up): one per single position it covers, one per
        block of it holding some of ``pos``. Not made distinct: a caller adding the counts up
        (``np.add.at``) needs no sort."""
        _, _, start, blocks = self._starts
        if len(pos) <= FEW_POSITIONS:  # slices: fewer numpy calls than `ranges` for a few positions
            at = pos.tolist()
            chains = np.concatenate([self.pos_chains[start[p]:start[p + 1]] for p in at])
            if all(blocks[p] == blocks[p + 1] for p in at):
                return chains, np.ones(len(chains), dtype=np.int64)
        else:
            first = self.pos_chains_start
            chains = self.pos_chains[ranges(first[pos], first[pos + 1] - first[pos])[1]]
        b0, b1 = self.pos_blocks_start[pos], self.pos_blocks_start[pos + 1]
        if not (b1 > b0).any():
            return chains, np.ones(len(chains), dtype=np.int64)
        _, b = ranges(b0, b1 - b0)
        node, per_node = np.unique(self.pos_blocks[b], return_counts=True)
        q, m = ranges(self.node_chains_start[node], self.node_chains_start[node + 1] - self.node_chains_start[node])
        return np.concatenate([chains, self.node_chains[m]]), np.concatenate([np.ones(len(chains), dtype=np.int64), per_node[q]])

    def covered_by(self, chains) -> np.ndarray:
        """(J,) over positions: covered by one of ``chains``."""
        chains = distinct(np.asarray(chains, dtype=np.int64))
        out = np.zeros(self.n_junctions + 1, dtype=np.int64)
        _, b = ranges(self.block_start[chains], np.diff(self.block_start)[chains])
        nodes = self.block_node[b]
        np.add.at(out, self.node_lo[nodes], 1)  # +1 over each block's range, as a running sum
        np.add.at(out, self.node_hi[nodes], -1)
        mask = np.cumsum(out[:-1]) > 0
        _, s = ranges(self.single_start[chains], np.diff(self.single_start)[chains])
        mask[self.single_pos[s]] = True
        return mask

    def to_csr(self) -> csr_matrix:
        """The relation as a (c, J) sparse 0/1 matrix (every pair listed)."""
        q, b = ranges(self.block_start[:-1], np.diff(self.block_start))
        nodes = self.block_node[b]
        r, pos = ranges(self.node_lo[nodes], self.node_hi[nodes] - self.node_lo[nodes])
        chain_of_single = np.repeat(np.arange(self.n_chains), np.diff(self.single_start))
        rows = np.concatenate([q[r], chain_of_single])
        cols = self.order[np.concatenate([pos, self.single_pos])]
        m = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=self.shape)
        m.sum_duplicates()
        return m


def _starts(key: np.ndarray, n: int) -> np.ndarray:
    """CSR starts of the rows 0..n-1 of entries with row ``key``."""
    return np.r_[0, np.cumsum(np.bincount(key, minlength=n))].astype(np.int64)


def _holding(blocked: np.ndarray, node_lo: np.ndarray, node_hi: np.ndarray):
    """(position, node) for every position and every node in ``blocked`` that holds it."""
    q, pos = ranges(node_lo[blocked], node_hi[blocked] - node_lo[blocked])
    return pos, blocked[q]


# --------------------------------------------------------------------------- the tree
def _spread_bits(v: np.ndarray) -> np.ndarray:
    """The bits of ``v`` (< 2**DEPTH) at the even places of a uint64."""
    v = v.astype(np.uint64)
    out = np.zeros_like(v)
    for bit in range(DEPTH):
        out |= ((v >> np.uint64(bit)) & np.uint64(1)) << np.uint64(2 * bit)
    return out


class Tree(NamedTuple):
    """A quadtree of points (`junction_tree`): positions are the points sorted by Morton code; node
    ``n`` (node 0 the root) holds the positions ``lo[n]:hi[n]``, lies at depth ``level[n]`` and, unless
    a leaf, has ``children[n]`` children from ``first_child[n]`` on; its box is the bounding box of its
    own points (``box_lo``, ``box_hi``)."""

    order: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    level: np.ndarray
    first_child: np.ndarray
    children: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray


def junction_tree(xy: np.ndarray) -> Tree:
    """The quadtree of the points ``xy`` (J, 2): a node holding more than `LEAF_JUNCTIONS` points
    above level `DEPTH` is split in its (up to four) non-empty quarters."""
    J = len(xy)
    base = xy.min(axis=0)
    span = max(float((xy.max(axis=0) - base).max()), 1e-9)
    cell = np.clip(((xy - base) / span * (1 << DEPTH)).astype(np.int64), 0, (1 << DEPTH) - 1)
    code = _spread_bits(cell[:, 0]) | (_spread_bits(cell[:, 1]) << np.uint64(1))
    order = np.argsort(code, kind="stable")
    code = code[order]
    lo, hi, levels = [np.array([0])], [np.array([J])], [np.array([0])]
    count = 1
    split = np.array([0]) if J > LEAF_JUNCTIONS else np.zeros(0, dtype=np.int64)
    split_lo, split_hi = np.array([0]), np.array([J])
    parents = []
    for level in range(1, DEPTH + 1):
        if not len(split):
            break
        q, pos = ranges(split_lo, split_hi - split_lo)
        prefix = code[pos] >> np.uint64(2 * (DEPTH - level))
        at = np.flatnonzero(np.r_[True, (prefix[1:] != prefix[:-1]) | (q[1:] != q[:-1])])
        c_lo, c_hi = pos[at], pos[np.r_[at[1:], len(pos)] - 1] + 1
        ids = count + np.arange(len(at))
        parents.append((split[q[at]], ids))
        lo.append(c_lo)
        hi.append(c_hi)
        levels.append(np.full(len(at), level))
        count += len(at)
        grow = (c_hi - c_lo > LEAF_JUNCTIONS) & (level < DEPTH)
        split, split_lo, split_hi = ids[grow], c_lo[grow], c_hi[grow]
    node_lo, node_hi, node_level = (np.concatenate(x).astype(np.int64) for x in (lo, hi, levels))
    first_child = np.full(count, -1, dtype=np.int64)
    children = np.zeros(count, dtype=np.int64)
    for parent, ids in parents:  # the children of one parent are consecutive ids
        head = np.r_[True, parent[1:] != parent[:-1]]
        first_child[parent[head]] = ids[head]
        np.add.at(children, parent, 1)
    sxy = np.vstack([xy[order], xy[order][-1:]])
    idx = np.stack([node_lo, node_hi], axis=1).ravel()
    return Tree(order, node_lo, node_hi, node_level, first_child, children,
                np.minimum.reduceat(sxy, idx, axis=0)[::2], np.maximum.reduceat(sxy, idx, axis=0)[::2])


# --------------------------------------------------------------------------- chains against the tree
def chain_coverage(junction_xy: np.ndarray, polylines, radius_m: float, skip=()) -> Coverage:
    """Which polylines pass within ``radius_m`` of which junctions (shapely's ``dwithin``), the rows
    ``skip`` (chains that are never kept) empty (module docstring)."""
    C, J = len(polylines), len(junction_xy)
    live = np.setdiff1d(np.arange(C), np.asarray(skip, dtype=np.int64))
    empty = np.zeros(0, dtype=np.int64)
    if not len(live) or not J:
        return Coverage.build(C, J, np.arange(J), np.array([0]), np.array([J]), (empty, empty), (empty, empty))
    junction_xy = np.asarray(junction_xy, dtype=float)
    tree = junction_tree(junction_xy)
    pts = [np.asarray(polylines[i], dtype=float) for i in live.tolist()]
    n_pts = np.array([len(p) for p in pts], dtype=np.int64)
    flat = np.concatenate(pts)
    last = np.cumsum(n_pts) - 1
    seg = np.setdiff1d(np.arange(len(flat) - 1), last)  # each point but a polyline's last starts a segment
    seg_start = np.r_[0, np.cumsum(n_pts - 1)]
    seg_a, seg_b = flat[seg], flat[seg + 1]
    margin = MARGIN_M + 1e-12 * float(max(np.abs(junction_xy).max(), np.abs(flat).max()))
    lines = shapely.linestrings(flat, indices=np.repeat(np.arange(len(pts)), n_pts))
    points = shapely.points(junction_xy)
    chain, node = _first_nodes(tree, flat, n_pts, radius_m + margin)
    sparse = np.flatnonzero(np.bincount(chain, weights=tree.hi[node] - tree.lo[node], minlength=len(pts)) <= SPARSE_JUNCTIONS)
    j, k = shapely.STRtree(lines[sparse]).query(points, predicate="dwithin", distance=radius_m)
    position = np.empty(J, dtype=np.int64)
    position[tree.order] = np.arange(J)
    dense = ~np.isin(chain, sparse)
    chain, node = chain[dense], node[dense]
    blocks, leaves = [(empty, empty)], [(empty, empty)]
    while len(chain):
        near, full = _against_boxes(chain, node, seg_start, seg_a, seg_b, tree, radius_m, margin)
        chain, node, full = chain[near], node[near], full[near]
        blocks.append((chain[full], node[full]))
        chain, node = chain[~full], node[~full]
        leaf = tree.children[node] == 0
        leaves.append((chain[leaf], node[leaf]))
        q, kid = ranges(tree.first_child[node[~leaf]], tree.children[node[~leaf]])
        chain, node = chain[~leaf][q], kid
    bc, bn = (np.concatenate(x) for x in zip(*blocks))
    lc, ln = (np.concatenate(x) for x in zip(*leaves))
    size = tree.hi[ln] - tree.lo[ln]
    cut = np.r_[0, np.flatnonzero(np.diff(np.cumsum(size) // SINGLES_PIECE)) + 1, len(ln)]  # pieces of the leaf pairs
    hits = [_leaf_singles(lc[a:b], ln[a:b], tree, junction_xy, (seg_start, seg_a, seg_b), lines, points, radius_m, margin)
            for a, b in zip(cut[:-1], cut[1:]) if b > a]
    chain, pos = (np.concatenate(x) for x in zip(*hits)) if hits else (empty, empty)
    singles = (live[np.concatenate([sparse[k], chain])], np.concatenate([position[j], pos]))
    return Coverage.build(C, J, tree.order, tree.lo, tree.hi, (live[bc], bn), singles)


def _leaf_singles(chain, leaf, tree: Tree, junction_xy, segments, lines, points, radius_m: float, margin: float):
    """(chain, position) of the junctions of each pair's leaf within ``radius_m`` of its chain: measured
    in numpy, and by shapely's ``dwithin`` where within ``margin`` (rounding) of the radius."""
    q, pos = ranges(tree.lo[leaf], tree.hi[leaf] - tree.lo[leaf])
    chain = chain[q]
    xy = junction_xy[tree.order[pos]]
    near = _point_polyline(xy, chain, *segments)
    hit = near <= radius_m - margin
    unsure = np.flatnonzero(~hit & (near <= radius_m + margin))
    if len(unsure):
        hit[unsure] = shapely.dwithin(lines[chain[unsure]], points[tree.order[pos[unsure]]], radius_m)
    return chain[hit], pos[hit]


def _first_nodes(tree: Tree, flat: np.ndarray, n_pts: np.ndarray, reach_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(chain, node) pairs to start the descent from: the nodes of the level whose side is about
    ``reach_m`` (and the leaves above it: every point in one of them) whose boxes meet the chain's
    bounding box grown by ``reach_m``. The others lie farther than that from the chain."""
    span = float((tree.box_hi[0] - tree.box_lo[0]).max())
    start = int(np.clip(np.floor(np.log2(max(span, 1e-300) / reach_m)), 0, DEPTH)) if span > reach_m else 0
    cut = np.flatnonzero((tree.level == start) | ((tree.children == 0) & (tree.level < start)))
    first = np.r_[0, np.cumsum(n_pts)[:-1]]
    c_lo, c_hi = np.minimum.reduceat(flat, first, axis=0) - reach_m, np.maximum.reduceat(flat, first, axis=0) + reach_m
    boxes = shapely.box(tree.box_lo[cut, 0], tree.box_lo[cut, 1], tree.box_hi[cut, 0], tree.box_hi[cut, 1])
    chain, k = shapely.STRtree(boxes).query(shapely.box(c_lo[:, 0], c_lo[:, 1], c_hi[:, 0], c_hi[:, 1]))
    return chain, cut[k]


def _against_boxes(chain, node, seg_start, seg_a, seg_b, tree: Tree, radius_m: float, margin: float):
    """Per (chain, node): whether the node's box may come within ``radius_m`` of the chain (a lower
    bound of their distance within it, plus ``margin``), and whether the whole box lies within it of one
    of the chain's segments (every corner closer than ``radius_m - margin``)."""
    q, s, starts = _chain_segments(chain, seg_start)
    lo, hi = tree.box_lo[node[q]], tree.box_hi[node[q]]
    a, b = seg_a[s], seg_b[s]
    gap = np.maximum(np.maximum(lo - np.maximum(a, b), np.minimum(a, b) - hi), 0.0)  # box to the segment's box
    centre, half = (lo + hi) / 2.0, np.hypot(*((hi - lo) / 2.0).T)
    lower = np.maximum(np.hypot(gap[:, 0], gap[:, 1]), segment_distance_m(centre, a, b) - half)
    far = np.zeros(len(q))
    for corner in (lo, hi, np.stack([lo[:, 0], hi[:, 1]], axis=1), np.stack([hi[:, 0], lo[:, 1]], axis=1)):
        far = np.maximum(far, segment_distance_m(corner, a, b))
    near = np.minimum.reduceat(lower, starts) <= radius_m + margin
    full = np.minimum.reduceat(far, starts) <= radius_m - margin
    return near, full


def _point_polyline(xy: np.ndarray, chain: np.ndarray, seg_start: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray) -> np.ndarray:
    """(k,) distance of each point to its chain's polyline (the least over the chain's segments)."""
    q, s, starts = _chain_segments(chain, seg_start)
    d = segment_distance_m(xy[q], seg_a[s], seg_b[s])
    return np.minimum.reduceat(d, starts) if len(d) else d


def _chain_segments(chain: np.ndarray, seg_start: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(q, s, starts)``: per entry ``q`` of ``chain`` each of its chain's segments ``s``, by entry, and
    where each entry's run of segments starts (for ``reduceat``)."""
    count = seg_start[chain + 1] - seg_start[chain]
    q, s = ranges(seg_start[chain], count)
    return q, s, np.r_[0, np.cumsum(count)[:-1]]


def segment_distance_m(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(k,) distance of each point to its segment (2-D), metres."""
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0.0, 1.0)
    return np.hypot(*(p - a - t[:, None] * d).T)
