"""Capacity studies: sweeps of simulations over traffic levels, seeds and flight modes.

A `SweepSpec` (validated up front, every problem at once) expands into `SweepTask` rows, one
simulation per (traffic level, seed, mode, hub). Each task is a pure function of its row and the
design: the traffic comes from ``numpy.random.default_rng(seed)``, so the same row gives the same
numbers whichever engine runs it. Engines: local processes (``concurrent.futures``) by default, or
an existing Dask distributed cluster given by its scheduler address (dask is imported only then).

The result is a tidy table, one row per run: the row's spec columns, every metric of the
docs/interface.md simulation block, and the measures of the macroscopic fundamental diagram:

* ``carriageway_km`` = 2 × (sum of the airway lengths) / 1000: every airway carries two carriageways
  (intersections are not counted);
* ``mean_in_flight`` = the number of UAVs airborne, averaged over the control steps of the run;
* ``density_per_km`` = ``mean_in_flight / carriageway_km`` (UAVs per km of carriageway);
* flux = ``throughput_per_min`` (routes completed per minute of simulated time, from the simulator);
* ``mean_speed_mps`` = (sum of the route lengths of the completed UAVs, node to node along the
  airway axes) / (sum of their travel times): the space-mean speed of the completed trips.

By Little's law, ``mean_in_flight × duration_s`` equals the total time spent airborne, which is
``completed × mean_travel_time_s`` when every UAV has landed (up to one step per UAV).

Modules: `spec` (the specification and the columns), `engines` (running the tasks), `table` (the
table, summaries and JSON).
"""

from skydesign.sweep.engines import (
    INSTALL_HINT,
    SweepFailure,
    SweepResult,
    flow_measures,
    import_distributed,
    run_dask,
    run_local,
    run_sweep,
    run_task,
    scheduler_problems,
    task_row,
)
from skydesign.sweep.spec import (
    SPEC_COLUMNS,
    WALL_COLUMNS,
    SweepSpec,
    SweepTask,
    columns,
    read_spec_file,
    spec_from_sources,
)
from skydesign.sweep.table import (
    LevelSummary,
    ModeSummary,
    check_output,
    default_outputs,
    summarise,
    summary_text,
    sweep_json,
    table_arrow,
    table_csv,
    write_table,
)

__all__ = [
    "INSTALL_HINT",
    "LevelSummary",
    "ModeSummary",
    "SPEC_COLUMNS",
    "SweepFailure",
    "SweepResult",
    "SweepSpec",
    "SweepTask",
    "WALL_COLUMNS",
    "check_output",
    "columns",
    "default_outputs",
    "flow_measures",
    "import_distributed",
    "read_spec_file",
    "run_dask",
    "run_local",
    "run_sweep",
    "run_task",
    "scheduler_problems",
    "spec_from_sources",
    "summarise",
    "summary_text",
    "sweep_json",
    "table_arrow",
    "table_csv",
    "task_row",
    "write_table",
]
