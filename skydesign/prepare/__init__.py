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
   `write_prepared`.

The default tolerances come from the design parameters (`tolerances`). `places` describes where a
node or an airway of a prepared network is, in street names.
"""

from skydesign.prepare.bends import prune_bends
from skydesign.prepare.carriageways import dual_carriageway_links
from skydesign.prepare.chains import Chains, clip_stubs, merge_parallel
from skydesign.prepare.consolidate import cluster_geometry, consolidate_labels, rewire
from skydesign.prepare.output import (
    PROVENANCE_ATTRS,
    PreparedNetwork,
    PrepareSummary,
    airway_graph,
    stable_order,
    write_prepared,
)
from skydesign.prepare.pieces import Pieces
from skydesign.prepare.points import (
    contract_short_airways,
    merge_close_points,
    merge_duplicate_airways,
    snap_points_to_airways,
)
from skydesign.prepare.run import prepare
from skydesign.prepare.simplify import simplify_lines
from skydesign.prepare.streets import Streets, parse_value, read_streets
from skydesign.prepare.tolerances import (
    LeastLengths,
    Tolerances,
    default_tolerances,
    least_lengths,
    resolve_tolerances,
)

__all__ = [
    "PROVENANCE_ATTRS",
    "Chains",
    "LeastLengths",
    "Pieces",
    "PrepareSummary",
    "PreparedNetwork",
    "Streets",
    "Tolerances",
    "airway_graph",
    "clip_stubs",
    "cluster_geometry",
    "consolidate_labels",
    "contract_short_airways",
    "default_tolerances",
    "dual_carriageway_links",
    "least_lengths",
    "merge_close_points",
    "merge_duplicate_airways",
    "merge_parallel",
    "parse_value",
    "prepare",
    "prune_bends",
    "read_streets",
    "resolve_tolerances",
    "rewire",
    "simplify_lines",
    "snap_points_to_airways",
    "stable_order",
    "write_prepared",
]
