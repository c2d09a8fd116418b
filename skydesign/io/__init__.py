"""Files in and out: GraphML networks (`graphml`) and safe writing of every output (`files`).

Only this package, the report writer and the CLI touch the disk.
"""

from skydesign.io.files import (
    OutputTarget,
    check_outputs,
    json_number,
    json_text,
    network_stem,
    output_target,
    refuse_overwriting_input,
    write_bytes_atomic,
    write_geojson,
    write_text_atomic,
)
from skydesign.io.graphml import (
    MAX_INPUT_BYTES,
    MAX_INPUT_ELEMENTS,
    RawGraph,
    count_elements,
    gc_deferred,
    gc_paused,
    graphml_text,
    parse_graph,
    read_graph,
    with_attributes,
)

__all__ = [
    "MAX_INPUT_BYTES",
    "MAX_INPUT_ELEMENTS",
    "OutputTarget",
    "RawGraph",
    "check_outputs",
    "count_elements",
    "gc_deferred",
    "gc_paused",
    "graphml_text",
    "json_number",
    "json_text",
    "network_stem",
    "output_target",
    "parse_graph",
    "read_graph",
    "refuse_overwriting_input",
    "with_attributes",
    "write_bytes_atomic",
    "write_geojson",
    "write_text_atomic",
]
