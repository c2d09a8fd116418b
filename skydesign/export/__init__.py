"""Outputs that render a result: JSON (`json`), text and Markdown (`text`), CI formats (`ci`: JUnit,
GitHub annotations, SARIF) and GeoJSON (`geojson`, imported on its own: it needs pyproj).

Every function here is pure: from results to strings or plain data. The CLI writes them.
"""

from skydesign.export.ci import (
    JUNIT_CASES_PER_RULE,
    SARIF_SCHEMA_URI,
    github_annotations,
    graphml_lines,
    junit_xml,
    outcomes_github,
    outcomes_junit,
    outcomes_sarif,
)
from skydesign.export.json import (
    SCHEMA_VERSION,
    airway_rows,
    base_json,
    certificate_json,
    counts_by_rule,
    input_block,
    node_rows,
    outcomes_json,
    violation_counts,
    violation_dicts,
    violation_places,
)
from skydesign.export.outcome import EXIT_CODES, Outcome, worst_exit_code
from skydesign.export.text import (
    certificate_text,
    count_text,
    header_lines,
    outcome_line,
    outcomes_markdown,
    outcomes_text,
    stopped_text,
    violations_text,
)

__all__ = [
    "EXIT_CODES",
    "JUNIT_CASES_PER_RULE",
    "SARIF_SCHEMA_URI",
    "SCHEMA_VERSION",
    "Outcome",
    "airway_rows",
    "base_json",
    "certificate_json",
    "certificate_text",
    "counts_by_rule",
    "count_text",
    "github_annotations",
    "graphml_lines",
    "header_lines",
    "input_block",
    "junit_xml",
    "node_rows",
    "outcome_line",
    "outcomes_github",
    "outcomes_json",
    "outcomes_junit",
    "outcomes_markdown",
    "outcomes_sarif",
    "outcomes_text",
    "stopped_text",
    "violation_counts",
    "violation_dicts",
    "violation_places",
    "violations_text",
    "worst_exit_code",
]
