"""From a street graph to a network of straight airways.

A street network saved by OSMnx (``ox.save_graphml``) or used by BlueSky's urban plugins is not yet
a sky-highway network: streets bend (a WKT ``geometry`` on the edge), a two-way street is two
directed edges, a boulevard is two one-way carriageways a few metres apart, two streets may join
the same two junctions, one road junction is often a cluster of OSM nodes a few metres apart, and
short stubs hang off the junctions. `prepare` turns such a graph into an undirected graph of
straight, level airways that `skydesign.network.build_network` accepts, with the original ids and
street names kept as attributes so that results map back to streets.

The steps, in order, one module each (`run.prepare` chains them and logs one line):

1. `streets`: `read_streets`, node positions and edge centre lines in ground metres;
2. `carriageways` and `consolidate`: `dual_carriageway_links` and `consolidate_labels` make the
   junction nodes closer than ``consolidate_tolerance_m``, and the ends of the two one-way
   carriageways of one street, one intersection; `rewire` moves the streets onto it;
3. `chains`: self-loops dropped;
4. `simplify` and `chains`: every centre line simplified (Douglas–Peucker, ``simplify_tolerance_m``),
   `merge_parallel` merges the edges between the same two intersections;
5. `chains`: `clip_stubs` clips dead-end branches shorter than ``min_stub_m``;
6. `bends`: `prune_bends` splits each chain at its bends, never into an airway shorter than
   ``min_airway_m``;
7. `points` and `pieces`: `merge_close_points`, `snap_points_to_airways`,
   `contract_short_airways`, `merge_duplicate_airways`;
8. `output`: `airway_graph`, short ids in a stable order and the street attributes;
   `write_prepared`. `run.prepare_arrays` gives, instead of the graph, what `build_network` reads
   from it (`AirwayArrays`): `skydesign.plan` reads its street base so.

The default tolerances come from the design parameters (`tolerances`). `places` describes where a
node or an airway of a prepared network is, in street names.
"""

import importlib

#: The module of each public name: imported when the name is first asked for, so that `places`
#: (which every output of size and certify reads) does not bring in the steps and the scipy they use.
_MODULE_OF = {
    "prune_bends": "bends",
    "dual_carriageway_links": "carriageways",
    "Chains": "chains", "clip_stubs": "chains", "merge_parallel": "chains",
    "cluster_geometry": "consolidate", "consolidate_labels": "consolidate", "rewire": "consolidate",
    "PROVENANCE_ATTRS": "output", "PreparedNetwork": "output", "PrepareSummary": "output", "airway_graph": "output",
    "AirwayArrays": "output", "airway_arrays": "output",
    "stable_order": "output", "write_prepared": "output",
    "Pieces": "pieces",
    "contract_short_airways": "points", "merge_close_points": "points", "merge_duplicate_airways": "points",
    "snap_points_to_airways": "points",
    "prepare": "run", "prepare_arrays": "run",
    "simplify_lines": "simplify",
    "Streets": "streets", "parse_value": "streets", "read_streets": "streets",
    "LeastLengths": "tolerances", "Tolerances": "tolerances", "default_tolerances": "tolerances",
    "least_lengths": "tolerances", "resolve_tolerances": "tolerances",
}

#: The step modules, also reachable as attributes of the package.
_MODULES = ("bends", "carriageways", "chains", "consolidate", "output", "pieces", "places", "points", "run",
            "simplify", "streets", "tolerances")

__all__ = sorted(_MODULE_OF)


def __getattr__(name: str):
    """A public name or a step module of the package, imported when first asked for."""
    if name in _MODULE_OF:
        return getattr(importlib.import_module(f"{__name__}.{_MODULE_OF[name]}"), name)
    if name in _MODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_MODULE_OF, *_MODULES])
