"""Douglas–Peucker simplification of street centre lines, with its cost and recursion bounded.

GEOS simplifies a line recursively: on a zig-zag whose every vertex stays, the recursion is as deep
as the line is long, and 60,000 vertices overflow the C stack (a crash, not an error) after time
quadratic in the length. Lines longer than `MAX_RUN_VERTICES` are therefore simplified in runs of
that many vertices that share their end vertices: every vertex dropped is still within the
tolerance of the simplified line, the recursion depth is bounded by the run length and the time is
linear in the number of runs.
"""

from __future__ import annotations

import numpy as np
import shapely

#: Vertices of one run simplified by GEOS at once.
MAX_RUN_VERTICES = 1000


def simplify_lines(lines: np.ndarray, tolerance_m: float) -> np.ndarray:
    """``shapely.simplify(lines, tolerance_m, preserve_topology=False)``, bounded (see the module).

    Lines of at most `MAX_RUN_VERTICES` vertices give exactly shapely's result; a longer line keeps
    the ends of its runs besides what Douglas–Peucker keeps within each run.
    """
    lines = np.asarray(lines, dtype=object)
    counts = shapely.get_num_coordinates(lines)
    out = lines.copy()
    short = counts <= MAX_RUN_VERTICES
    out[short] = shapely.simplify(lines[short], tolerance_m, preserve_topology=False)
    for e in np.flatnonzero(~short):
        out[e] = _simplify_in_runs(lines[e], tolerance_m)
    return out


def _simplify_in_runs(line, tolerance_m: float):
    coords = shapely.get_coordinates(line, include_z=bool(shapely.has_z(line)))
    step = MAX_RUN_VERTICES - 1
    starts = range(0, len(coords) - 1, step)
    pieces = [coords[s: s + step + 1] for s in starts]
    which = np.repeat(np.arange(len(pieces)), [len(p) for p in pieces])
    runs = shapely.simplify(shapely.linestrings(np.concatenate(pieces), indices=which), tolerance_m,
                            preserve_topology=False)
    kept = [coords[:1]]
    for s, run in zip(starts, runs):
        part = shapely.get_coordinates(run, include_z=coords.shape[1] == 3)
        if len(part) < 2:  # a run that closes on itself may collapse: keep its ends
            part = coords[[s, min(s + step, len(coords) - 1)]]
        kept.append(part[1:])
    return shapely.linestrings(np.concatenate(kept))
