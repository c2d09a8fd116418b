"""Distances and shapes: vectorised segment distances, spatial candidate pairs, and the exact
clearance between the actual volumes (geometry.md §3).

Volumes, all vertical prisms (footprint × altitude interval):

- a carriageway of a level airway: its side strip of the airway rectangle (width ``r_AW``, between the
  isolation strip and the curb), minus the disks of the two intersections (disks approximated by an
  *inscribed* polygon, which removes less, so every distance found is ≤ the true one), altitude
  ``z ± h_AW/2``;
- a vertical connector: the disk of radius ``D/2`` round its axis (a *circumscribed* polygon), altitude
  between the tops/bottoms of its two intersections;
- an intersection: the disk of radius ``r_IT`` (circumscribed polygon), altitude ``z ± h_IT/2``.

The distance between two prisms is exactly ``sqrt(d_2D(footprints)**2 + gap_z**2)``. Two volumes are
*foreign* unless they are the two carriageways of one airway (Proposition 1 covers those) or an
intersection and an airway that meets it; every foreign pair must be more than ``r_a`` apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely import STRtree

from skydesign.design import Design

#: Vertices of the polygons standing for circles (inscribed when cut out, circumscribed when standing
#: alone). With 128 vertices the radius error is at most r (1 - cos(pi/128)) = 0.03 % of r.
CIRCLE_VERTICES = 128


# --------------------------------------------------------------------------- distances on arrays
def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Euclidean distance between segments [p0, p1] and [q0, q1], row by row ((k, d) arrays).

    Clamped closest-point parameters (Ericson, Real-Time Collision Detection, §5.1.9), exact for
    parallel and degenerate segments.
    """
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    denom = a * e - b * b
    tiny = 1e-300
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-12 * np.maximum(a * e, tiny), np.clip((b * f - c * e) / np.maximum(denom, tiny), 0, 1), 0.0)
        t = np.where(e > tiny, (b * s + f) / np.maximum(e, tiny), 0.0)
        # t outside [0, 1]: clamp and recompute s for the clamped t
        s = np.where(t < 0, np.where(a > tiny, np.clip(-c / np.maximum(a, tiny), 0, 1), 0.0), s)
        s = np.where(t > 1, np.where(a > tiny, np.clip((b - c) / np.maximum(a, tiny), 0, 1), 0.0), s)
    t = np.clip(t, 0, 1)
    closest = (p0 + d1 * s[:, None]) - (q0 + d2 * t[:, None])
    return np.linalg.norm(closest, axis=1)


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p to segments [a, b], row by row."""
    ab = b - a
    denom = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / denom, 0.0, 1.0)
    return np.linalg.norm(p - (a + ab * t[:, None]), axis=1)


def interval_gap(lo1: np.ndarray, hi1: np.ndarray, lo2: np.ndarray, hi2: np.ndarray) -> np.ndarray:
    """Gap between intervals [lo1, hi1] and [lo2, hi2] (0 where they overlap)."""
    return np.maximum(0.0, np.maximum(lo1 - hi2, lo2 - hi1))


def prism_clearance(d_2d: np.ndarray, gap_z: np.ndarray) -> np.ndarray:
    """Distance between two prisms from footprint distance and vertical gap."""
    return np.hypot(np.maximum(d_2d, 0.0), np.maximum(gap_z, 0.0))


# --------------------------------------------------------------------------- spatial candidates
def near_pairs(geoms_a, geoms_b, distance: float, same: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j) of geometries within ``distance`` of each other, from an STRtree.

    With ``same=True`` the two sets are one set and each unordered pair is given once (i < j).
    """
    tree = STRtree(geoms_b)
    i, j = tree.query(geoms_a, predicate="dwithin", distance=float(distance))
    if same:
        keep = i < j
        i, j = i[keep], j[keep]
    return i.astype(np.int64), j.astype(np.int64)


def centre_lines_2d(design: Design) -> np.ndarray:
    """Shapely line strings of the airway centre lines' footprints (points for vertical connectors)."""
    net = design.network
    a = net.xyz[net.edges[:, 0], :2]
    b = net.xyz[net.edges[:, 1], :2]
    coords = np.stack([a, b], axis=1)
    lines = shapely.linestrings(coords)
    vertical = net.vertical
    if vertical.any():
        lines[vertical] = shapely.points(a[vertical])
    return lines


def airway_z_range(design: Design) -> tuple[np.ndarray, np.ndarray]:
    """Altitude interval of each airway's whole volume (vertical connectors: end to end)."""
    net = design.network
    z = net.xyz[net.edges, 2]
    lo, hi = z.min(axis=1), z.max(axis=1)
    level = ~net.vertical
    half = design.params.h_AW / 2.0
    return np.where(level, lo - half, lo), np.where(level, hi + half, hi)


# --------------------------------------------------------------------------- volumes
@dataclass(frozen=True)
class Volumes:
    """The prisms of a design: footprints, altitude intervals, and what each one belongs to.

    ``owner_airway`` is the airway of a carriageway or connector (-1 for intersections);
    ``owner_node`` the node of an intersection (-1 otherwise); ``side`` 0/1 for the right/left
    carriageway of the airway's orientation (-1 otherwise).
    """

    footprint: np.ndarray
    z_lo: np.ndarray
    z_hi: np.ndarray
    owner_airway: np.ndarray
    owner_node: np.ndarray
    side: np.ndarray


def _circle(center_xy: np.ndarray, radius: np.ndarray, circumscribed: bool) -> np.ndarray:
    k = CIRCLE_VERTICES
    angles = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
    scale = 1.0 / np.cos(np.pi / k) if circumscribed else 1.0
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    coords = center_xy[:, None, :] + (radius * scale)[:, None, None] * ring[None, :, :]
    coords = np.concatenate([coords, coords[:, :1]], axis=1)
    return shapely.polygons(coords)


def carriageway_rectangles(design: Design) -> tuple[np.ndarray, np.ndarray]:
    """(m,) right and left carriageway rectangles of level airways (full length, before the cuts).

    Right/left are relative to the airway's orientation ``edges[e]``: the right carriageway carries
    the traffic from ``edges[e, 0]`` to ``edges[e, 1]`` (keep right).
    """
    net = design.network
    a = net.xyz[net.edges[:, 0], :2]
    b = net.xyz[net.edges[:, 1], :2]
    t = b - a
    t = t / np.maximum(np.linalg.norm(t, axis=1), 1e-300)[:, None]
    right = np.stack([t[:, 1], -t[:, 0]], axis=1)
    inner = (design.r_IS / 2.0)[:, None]
    outer = (design.r_IS / 2.0 + design.r_AW)[:, None]
    out = []
    for sign in (1.0, -1.0):
        n = right * sign
        quad = np.stack([a + n * inner, b + n * inner, b + n * outer, a + n * outer, a + n * inner], axis=1)
        out.append(shapely.polygons(quad))
    return out[0], out[1]


def volumes(design: Design) -> Volumes:
    """Every carriageway, vertical connector and intersection of a design as a prism."""
    net = design.network
    m, n = net.n_airways, net.n_nodes
    level = np.flatnonzero(~net.vertical)
    vert = np.flatnonzero(net.vertical)
    xy = net.xyz[:, :2]
    z = net.xyz[:, 2]
    cut = _circle(xy, design.r_IT, circumscribed=False)
    right, left = carriageway_rectangles(design)
    feet, zlo, zhi, owner_e, owner_v, side = [], [], [], [], [], []
    u, v = net.edges[level, 0], net.edges[level, 1]
    holes = shapely.union(cut[u], cut[v])
    for s, rect in enumerate((right, left)):
        feet.append(shapely.difference(rect[level], holes))
        zlo.append(z[u] - design.params.h_AW / 2)
        zhi.append(z[u] + design.params.h_AW / 2)
        owner_e.append(level)
        owner_v.append(np.full(len(level), -1))
        side.append(np.full(len(level), s))
    if len(vert):
        a, b = net.edges[vert, 0], net.edges[vert, 1]
        low = np.where(z[a] <= z[b], a, b)
        high = np.where(z[a] <= z[b], b, a)
        feet.append(_circle(xy[a], design.D[vert] / 2.0, circumscribed=True))
        zlo.append(z[low] + design.h_IT[low] / 2)
        zhi.append(z[high] - design.h_IT[high] / 2)
        owner_e.append(vert)
        owner_v.append(np.full(len(vert), -1))
        side.append(np.full(len(vert), -1))
    feet.append(_circle(xy, design.r_IT, circumscribed=True))
    zlo.append(z - design.h_IT / 2)
    zhi.append(z + design.h_IT / 2)
    owner_e.append(np.full(n, -1))
    owner_v.append(np.arange(n))
    side.append(np.full(n, -1))
    return Volumes(
        footprint=np.concatenate(feet),
        z_lo=np.concatenate(zlo),
        z_hi=np.concatenate(zhi),
        owner_airway=np.concatenate(owner_e).astype(np.int64),
        owner_node=np.concatenate(owner_v).astype(np.int64),
        side=np.concatenate(side).astype(np.int64),
    )


@dataclass(frozen=True)
class Clearances:
    """Exact clearances of the foreign volume pairs closer than the cut-off ``within``."""

    a: np.ndarray
    b: np.ndarray
    clearance: np.ndarray
    volumes: Volumes
    within: float


def exact_clearances(design: Design, within: float | None = None) -> Clearances:
    """Exact distances between every foreign pair of volumes closer than ``within`` (default 2 r_a).

    Pairs come from an STRtree on the footprints (the footprint distance is a lower bound of the
    3-D distance, so no pair closer than ``within`` is missed).
    """
    within = 2.0 * design.params.r_a if within is None else float(within)
    vol = volumes(design)
    net = design.network
    fp = vol.footprint
    empty = shapely.is_empty(fp) | (vol.z_hi < vol.z_lo)
    i, j = near_pairs(fp, fp, within, same=True)
    keep = ~empty[i] & ~empty[j]
    i, j = i[keep], j[keep]
    ea, eb = vol.owner_airway[i], vol.owner_airway[j]
    va, vb = vol.owner_node[i], vol.owner_node[j]
    same_airway = (ea >= 0) & (ea == eb)
    ends = net.edges
    touches_a = (vb >= 0) & (ea >= 0) & ((ends[np.maximum(ea, 0), 0] == vb) | (ends[np.maximum(ea, 0), 1] == vb))
    touches_b = (va >= 0) & (eb >= 0) & ((ends[np.maximum(eb, 0), 0] == va) | (ends[np.maximum(eb, 0), 1] == va))
    foreign = ~(same_airway | touches_a | touches_b)
    i, j = i[foreign], j[foreign]
    d2 = shapely.distance(fp[i], fp[j])
    gap = interval_gap(vol.z_lo[i], vol.z_hi[i], vol.z_lo[j], vol.z_hi[j])
    return Clearances(a=i, b=j, clearance=prism_clearance(d2, gap), volumes=vol, within=within)
