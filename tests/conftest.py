"""Named tiny networks reused across the tests, and the command line run in this process (`cli`)."""

from __future__ import annotations

import logging
import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

from skydesign.network import from_arrays
from skydesign.params import Params


def polar(length: float, deg: float) -> tuple[float, float]:
    return (length * math.cos(math.radians(deg)), length * math.sin(math.radians(deg)))


def star(angles_deg, length=400.0):
    """A hub at the origin with one airway per angle, each ending at a termination."""
    xy = [(0.0, 0.0)] + [polar(length, a) for a in angles_deg]
    return from_arrays(xy, [(0, i + 1) for i in range(len(angles_deg))])


NETWORKS = {
    "cross": lambda: star([0, 90, 180, 270]),
    "T": lambda: star([0, 90, 180]),
    "star5": lambda: star([0, 50, 130, 200, 290]),
    "collinear": lambda: from_arrays([(0, 0), (300, 0), (600, 0)], [(0, 1), (1, 2)]),
    "right_angle": lambda: from_arrays([(300, 0), (0, 0), (0, 300)], [(0, 1), (1, 2)]),
    "acute": lambda: star([0, 4, 180]),
    "short": lambda: from_arrays([(0, 0), (8, 0)], [(0, 1)]),
    "grid": lambda: grid(4, 4, 120.0),
    "zigzag": lambda: from_arrays([(0, 0), (200, 0), (300, 150), (500, 150), (600, 0)], [(0, 1), (1, 2), (2, 3), (3, 4)]),
}


def grid(nx_: int, ny: int, spacing: float):
    xy = [(i * spacing, j * spacing) for i in range(nx_) for j in range(ny)]
    edges = []
    for i in range(nx_):
        for j in range(ny):
            a = i * ny + j
            if i + 1 < nx_:
                edges.append((a, a + ny))
            if j + 1 < ny:
                edges.append((a, a + 1))
    return from_arrays(xy, edges)


@pytest.fixture
def params():
    return Params()


@pytest.fixture(params=sorted(NETWORKS))
def any_network(request):
    return NETWORKS[request.param]()


def write_graphml(path, nodes, edges, graph_attrs=None, node_attrs=None, edge_attrs=None, directed=False):
    """Write a small typed GraphML file: nodes = {id: (x, y[, z])}."""
    import networkx as nx

    G = nx.DiGraph(**(graph_attrs or {})) if directed else nx.Graph(**(graph_attrs or {}))
    for node, pos in nodes.items():
        attrs = {"x": float(pos[0]), "y": float(pos[1])}
        if len(pos) > 2:
            attrs["z"] = float(pos[2])
        attrs.update((node_attrs or {}).get(node, {}))
        G.add_node(str(node), **attrs)
    for u, v in edges:
        G.add_edge(str(u), str(v), **(edge_attrs or {}).get((u, v), {}))
    nx.write_graphml(G, path)
    return path


__all__ = ["NETWORKS", "grid", "polar", "star", "write_graphml", "np"]


def cli(*args, cwd=None) -> tuple[int, str, str]:
    """``skydesign ARGS`` in this process (click's CliRunner): (exit code, stdout, stderr).

    Runs in ``cwd`` (default: a scratch folder, so default outputs never land in the checkout), with
    `Path` arguments made absolute first; the ``skydesign`` logger the command sets up is put back as
    it was. An exception other than the exit is raised (from the command line it would be a traceback).
    """
    from click.testing import CliRunner

    from skydesign.cli import main

    args = [str(Path(a).resolve()) if isinstance(a, Path) else str(a) for a in args]
    log = logging.getLogger("skydesign")
    handlers, level, propagate = log.handlers[:], log.level, log.propagate
    here = os.getcwd()
    os.chdir(cwd or tempfile.mkdtemp(prefix="skydesign-cli-"))
    try:
        result = CliRunner().invoke(main, args)
    finally:
        os.chdir(here)
        log.handlers[:], log.level, log.propagate = handlers, level, propagate
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result.exit_code, result.stdout, result.stderr
