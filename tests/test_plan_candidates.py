"""Straightening a street into airways: the search by number of airways against the dynamic programme
over every pair of vertices it replaces (same kept vertices), its cost on long collinear polylines
(the chains through a cluster of coincident leaves), and the bound that lets a piece skip sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skydesign.params import Params
from skydesign.plan import candidates
from skydesign.plan.candidates import SAMPLE_M, connection_radius, least_w, max_deviation_m, straighten

PAPER = Params(r_a=3.0, r_AW=9.0, h_AW=9.0)


# --------------------------------------------------------------------------- the all-pairs programme
def _all_pieces(points, corridor_m, exempt_m) -> dict:
    """Every piece (i, j) that passes the sampled corridor test, scanning from each i."""
    line = shapely.linestrings(points)
    limit = corridor_m - SAMPLE_M / 2.0
    ok = {}
    for i in range(len(points) - 1):
        failures = 0
        for j in range(i + 1, len(points)):
            p, q = points[i], points[j]
            length = float(np.hypot(*(q - p)))
            if length <= 0:
                continue
            if j == i + 1 or candidates._piece_within(line, p, q, length, limit, exempt_m):
                ok[(i, j)] = length
                failures = 0
            else:
                failures += 1
                if failures >= candidates.LOOKAHEAD_FAILURES:
                    break
    return ok


def _reference_straighten(points, params, corridor_m, end_radius_m=None):
    """The dynamic programme over (previous vertex, vertex) in order of the vertex, over all pieces."""
    k = len(points) - 1
    if k < 1:
        return None
    w = least_w(params)
    r_end = w if end_radius_m is None else end_radius_m
    pieces = _all_pieces(points, corridor_m, w)
    out_of: dict = {}
    for (i, j), length in pieces.items():
        out_of.setdefault(i, []).append(j)
    best = {(0, j): (1, r_end, None) for j in out_of.get(0, [])}
    final = None
    for j in range(1, k + 1):
        for i, _ in [s for s in best if s[1] == j]:
            cost, r_i, _ = best[(i, j)]
            if j == k:
                if pieces[(i, j)] > r_i + r_end + params.r_a and (final is None or cost < best[final][0]):
                    final = (i, j)
                continue
            u1 = (points[i] - points[j]) / max(float(np.hypot(*(points[i] - points[j]))), 1e-12)
            for l in out_of.get(j, []):
                u2 = (points[l] - points[j]) / max(float(np.hypot(*(points[l] - points[j]))), 1e-12)
                r_j = float(connection_radius(params, np.linalg.norm(u1 - u2) / 2.0))
                if pieces[(i, j)] > r_i + r_j + params.r_a:
                    cand = (cost + 1, r_j, (i, j))
                    if (j, l) not in best or cand[:2] < best[(j, l)][:2]:
                        best[(j, l)] = cand
    if final is None:
        return None
    keep, state = [k], final
    while state is not None:
        keep.append(state[0])
        state = best[state][2]
    return keep[::-1]


# --------------------------------------------------------------------------- polylines
def _rotate(points, angle):
    c, s = math.cos(angle), math.sin(angle)
    return points @ np.array([[c, s], [-s, c]])


def _polyline(kind, n, spacing_m, turn, noise_m, seed):
    rng = np.random.default_rng(seed)
    if kind == "walk":
        heading = np.cumsum(rng.normal(0.0, turn, n))
        steps = spacing_m * np.c_[np.cos(heading), np.sin(heading)]
    elif kind == "L":  # two collinear legs
        a = n // 2
        heading = np.r_[np.zeros(a), np.full(n - a, turn * 3.0)]
        steps = spacing_m * np.c_[np.cos(heading), np.sin(heading)]
    else:  # "out and back": along one ray, then back towards the start
        back = n // 3
        steps = spacing_m * np.c_[np.r_[np.ones(n - back), -np.ones(back)], np.zeros(n)]
    pts = np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])
    return pts + rng.normal(0.0, noise_m, pts.shape) * (noise_m > 0)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(["walk", "L", "out and back"]), n=st.integers(1, 28),
       spacing_m=st.floats(0.5, 40.0), turn=st.floats(0.0, 1.0), noise_m=st.sampled_from([0.0, 0.01, 2.0]),
       angle=st.floats(0.0, 2 * math.pi), corridor_m=st.floats(2.0, 30.0), r_aw=st.floats(2.0, 12.0),
       end_radius_m=st.sampled_from([None, 5.0, 25.0]), seed=st.integers(0, 10**6))
def test_straighten_keeps_the_vertices_of_the_all_pairs_programme(kind, n, spacing_m, turn, noise_m, angle,
                                                                    corridor_m, r_aw, end_radius_m, seed):
    points = _rotate(_polyline(kind, n, spacing_m, turn, noise_m, seed), angle)
    params = Params(r_a=3.0, r_AW=r_aw, h_AW=9.0).validated()
    assert straighten(points, params, corridor_m, end_radius_m) == _reference_straighten(points, params, corridor_m,
                                                                                          end_radius_m)


def test_straighten_of_a_long_collinear_street_tests_each_vertex_once(monkeypatch):
    """A street through a cluster of coincident leaves, 0.5 m apart: out along one ray and back.

    One airway from end to end covers it (it lies on the street), so the straightening keeps the two
    ends; the all-pairs programme tests every pair of its vertices and every connection of three."""
    points = _rotate(_polyline("out and back", 600, 0.5, 0.0, 0.0, 0), 0.6)
    k = len(points) - 1
    calls = {"pieces": 0, "radii": 0}
    piece_within, radius = candidates._piece_within, candidates.connection_radius

    def count(name, fn):
        def wrapped(*args):
            calls[name] += 1
            return fn(*args)
        return wrapped

    monkeypatch.setattr(candidates, "_piece_within", count("pieces", piece_within))
    monkeypatch.setattr(candidates, "connection_radius", count("radii", radius))
    length_m = float(np.hypot(*(points[-1] - points[0])))
    assert length_m == pytest.approx(100.0) and length_m > 2 * least_w(PAPER) + PAPER.r_a
    assert straighten(points, PAPER, 15.0) == [0, k]
    assert calls["pieces"] <= k and calls["radii"] <= k


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 40), noise_m=st.floats(0.0, 5.0), seed=st.integers(0, 10**6))
def test_max_deviation_bounds_the_distance_from_each_piece_to_the_polyline(n, noise_m, seed):
    rng = np.random.default_rng(seed)
    points = np.cumsum(rng.normal(0.0, 10.0, (n, 2)) + [5.0, 0.0], axis=0) + rng.normal(0.0, noise_m, (n, 2))
    line = shapely.linestrings(points)
    dev = max_deviation_m(points, 0, 1, n)
    for j in range(1, n):
        t = np.linspace(0.0, 1.0, 101)[:, None]
        on_piece = points[0] + t * (points[j] - points[0])
        assert shapely.distance(shapely.points(on_piece), line).max() <= dev[j - 1] + 1e-9


@settings(max_examples=80, deadline=None)
@given(labels=st.lists(st.integers(-1, 6), max_size=40), extra=st.integers(0, 3))
def test_members_of_each_intersection_are_the_nodes_labelled_with_it(labels, extra):
    """`candidates._members` (one sort) against a pass over the labels per intersection: the same
    increasing street nodes, as Python ints, intersections without a node left empty."""
    label = np.asarray(labels, dtype=np.int64)
    k = int(label.max(initial=-1)) + 1 + extra
    want = tuple(tuple(int(i) for i in np.flatnonzero(label == c)) for c in range(k))
    got = candidates._members(label, k)
    assert got == want
    assert all(type(i) is int for m in got for i in m)
