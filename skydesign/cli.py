"""The command line: parse arguments, call the pipeline, map exceptions to exit codes.

Exit codes: 0 feasible / certified / simulation checks held; 1 infeasible / not certified / a
simulation check failed; 2 usage error or invalid input; 3 internal error.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import signal
import sys
import traceback
import warnings

import click

from skydesign import __version__
from skydesign.errors import InputError, SkydesignError, SolverFailure
from skydesign.params import uniform_radii
from skydesign.terminal import shown, shown_lines

EXIT_OK, EXIT_FAIL, EXIT_INPUT, EXIT_INTERNAL = 0, 1, 2, 3

log = logging.getLogger("skydesign")


class _StderrHandler(logging.Handler):
    def emit(self, record):
        prefix = "warning: " if record.levelno >= logging.WARNING else ""
        click.echo(prefix + shown(record.getMessage()), err=True)


def _setup_logging(quiet: bool) -> None:
    log.handlers[:] = [_StderrHandler()]
    log.setLevel(logging.WARNING if quiet else logging.INFO)
    log.propagate = False


class Terminated(BaseException):
    """SIGTERM or SIGHUP: unwinds the stack like Ctrl-C, so a half-written output is removed."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _terminate(signum, frame):
    raise Terminated(signum)


@contextlib.contextmanager
def _termination_unwinds():
    """SIGTERM and SIGHUP raise `Terminated` while a command runs (the handlers before are restored)."""
    previous = {}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        try:
            previous[sig] = signal.signal(sig, _terminate)
        except (ValueError, OSError):  # not the main thread (an embedding application): leave them
            pass
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _guarded(func):
    """Run a command; InputError -> 2, SolverFailure and unexpected errors -> 3, never a traceback."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            with _termination_unwinds(), _quiet_library_warnings():
                code = func(*args, **kwargs)
        except InputError as exc:
            for problem in exc.problems:
                click.echo(f"error: {shown(problem)}", err=True)
            sys.exit(EXIT_INPUT)
        except SolverFailure as exc:
            click.echo(f"error: solver failure: {shown(exc)}", err=True)
            sys.exit(EXIT_INTERNAL)
        except SkydesignError as exc:
            click.echo(f"error: {shown(exc)}", err=True)
            sys.exit(EXIT_INTERNAL)
        except KeyboardInterrupt:
            click.echo("interrupted: no output was left half-written", err=True)
            sys.exit(130)
        except Terminated as exc:
            click.echo(f"terminated by signal {exc.signum}: no output was left half-written", err=True)
            sys.exit(128 + exc.signum)
        except BrokenPipeError:  # stdout closed early where it is not written through _out
            _stdout_to_devnull()
            sys.exit(128 + signal.SIGPIPE)
        except click.exceptions.Exit:
            raise
        except Exception as exc:  # an internal error: say so, keep the traceback for --debug
            click.echo(f"internal error: {type(exc).__name__}: {shown(exc)}", err=True)
            if os.environ.get("SKYDESIGN_DEBUG"):
                traceback.print_exc()
            else:
                click.echo("this is a bug in skydesign; rerun with SKYDESIGN_DEBUG=1 for the traceback and report it", err=True)
            sys.exit(EXIT_INTERNAL)
        sys.exit(code)

    return wrapper


@contextlib.contextmanager
def _quiet_library_warnings():
    """numpy, shapely and networkx warnings are not for the user of the command line (every problem
    skydesign finds is an error or a warning of its own); SKYDESIGN_DEBUG=1 shows them."""
    with warnings.catch_warnings():
        if not os.environ.get("SKYDESIGN_DEBUG"):
            warnings.simplefilter("ignore")
        yield


def _quiet_dask_logs() -> None:
    """dask's own log lines (tracebacks of a lost scheduler) are not the user's: skydesign says what
    failed in one message; SKYDESIGN_DEBUG=1 keeps them."""
    if not os.environ.get("SKYDESIGN_DEBUG"):
        names = [n for n in logging.root.manager.loggerDict if n == "distributed" or n.startswith("distributed.")]
        for name in ["distributed", *names]:
            dask_log = logging.getLogger(name)
            dask_log.handlers[:] = [logging.NullHandler()]
            dask_log.propagate = False


def _stdout_to_devnull() -> None:
    """The reader of stdout has gone (``| head``): send the rest nowhere, quietly."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


def _out(text: str, err: bool = False) -> None:
    """Text for the terminal; a closed pipe (``| head``) ends the text, not the command."""
    try:
        click.echo(text, nl=False, err=err)
    except BrokenPipeError:
        _stdout_to_devnull()


def _check_outputs(outputs, inputs) -> None:
    from skydesign.io import check_outputs

    check_outputs(outputs, inputs)


def _refuse_two_documents(json_path, fmt=None, output=None) -> None:
    if json_path == "-" and fmt not in (None, "text") and not output:
        raise InputError(f"--format {fmt} and --json - would both go to stdout, two documents in one stream: "
                         f"give -o FILE for the {fmt} output, or --json FILE")


def _param_options(func):
    options = [
        click.option("--r-a", "r_a", type=float, help="separation r_a (m); default 3"),
        click.option("--r-aw", "r_AW", type=float, help="carriageway width r_AW (m); default 9"),
        click.option("--h-aw", "h_AW", type=float, help="airway height h_AW (m); default 9"),
        click.option("--r-t", "r_t", type=float, help="smallest turning radius r_t (m); default 0"),
        click.option("--margin", type=float, help="a strict inequality x > b is sized as x >= b + margin (m); default 0.001"),
        click.option("--config", "config_path", type=click.Path(dir_okay=False), help="TOML file with parameters (default: the project's skydesign.toml, or [tool.skydesign] "
                     "in pyproject.toml, found from the working directory upward)"),
        click.option("--crs", help="CRS of x/y when the file carries none, e.g. EPSG:4326"),
        click.option("--json", "json_path", help="write the JSON result to FILE ('-' = stdout)"),
        click.option("--quiet", "-q", is_flag=True, help="no progress on stderr"),
    ]
    for option in reversed(options):
        func = option(func)
    return func


def _flags(kwargs) -> dict:
    return {k: kwargs.pop(k) for k in ("r_a", "r_AW", "h_AW", "r_t", "margin")}


def _emit_json(json_path, data) -> None:
    from skydesign.io import json_text, write_text_atomic

    if not json_path:
        return
    text = json_text(data)
    if json_path == "-":
        _out(text)
    else:
        write_text_atomic(json_path, text)
        log.info("wrote %s", json_path)


def _geojson_options(func):
    """``--geojson FILE`` and ``--geojson-crs``: the volumes and violations for QGIS and web maps."""
    func = click.option("--geojson-crs", "geojson_crs", type=click.Choice(["wgs84", "input"]), default="wgs84", show_default=True,
                        help="wgs84: RFC 7946 longitude/latitude; input: the input's CRS, named in a 'crs' member (QGIS)")(func)
    return click.option("--geojson", "geojson_path", help="also write the designed volumes and the violations as GeoJSON to FILE")(func)


def _geojson_args(kwargs, network) -> tuple:
    from skydesign.io import refuse_overwriting_input

    path, crs = kwargs.pop("geojson_path", None), kwargs.pop("geojson_crs", "wgs84")
    if path:
        refuse_overwriting_input(path, network)
    return path, crs


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="skydesign")
def main():
    """Design and verify sky highways for dense drone traffic (Quan & Li)."""


# --------------------------------------------------------------------------- certify
def _found_config(config_path):
    """``--config FILE``, else the project's config file found from the working directory upward."""
    from skydesign.params import find_config

    return config_path if config_path else find_config()


@main.command()
@click.argument("networks", nargs=-1, required=True, type=click.Path(dir_okay=False))
@_param_options
@click.option("--method", type=click.Choice(["paper", "exact", "both"]), default="both", show_default=True,
              help="paper: Propositions 1-4 and C1-C4; exact: exact clearance between the volumes; both: exact decides, paper reported")
@click.option("--format", "fmt", type=click.Choice(["text", "json", "junit", "github", "sarif", "markdown"]), default="text",
              show_default=True, help="sarif: SARIF 2.1.0 for code scanning; markdown: a table per network (a CI job summary)")
@click.option("--output", "-o", "output", help="write the --format output to FILE instead of stdout")
@click.option("--r-it", "r_IT", type=float, help="uniform r_IT (m) for nodes the file gives none")
@click.option("--r-is", "r_IS", type=float, help="uniform r_IS (m) for airways the file gives none")
@click.option("--report", "report_path", help="also write an HTML report to FILE (one network)")
@click.option("--report-dir", "report_dir", help="also write one HTML report per network into DIR (<name>.html)")
@click.option("--sarif", "sarif_path", help="also write SARIF 2.1.0 to FILE")
@click.option("--step-summary", "summary_path", help="also append the Markdown summary to FILE, e.g. $GITHUB_STEP_SUMMARY")
@_geojson_options
@_guarded
def certify(networks, method, fmt, output, r_IT, r_IS, json_path, quiet, config_path, crs, report_path, report_dir,
            sarif_path, summary_path, **kwargs):
    """Judge the geometry stored in each NETWORK (exit 0 all certified, 1 one not certified, 2 one unreadable:
    the worst over the files). Parameters come from the flags, --config or the project's skydesign.toml /
    [tool.skydesign] in pyproject.toml (searched from the working directory upward), then the file."""
    from skydesign import export

    _setup_logging(quiet or fmt != "text" and not output)
    flags = _flags(kwargs)
    config_path = _found_config(config_path)
    if config_path:
        log.info("config: %s", config_path)
    several = len(networks) > 1
    if several and (report_path or kwargs.get("geojson_path")):
        raise InputError("--report and --geojson write one network: with several networks give --report-dir DIR "
                         "(and run certify per file for GeoJSON)")
    geojson_path, geojson_crs = _geojson_args(kwargs, networks[0])
    _refuse_two_documents(json_path, fmt, output)
    reports = _report_dir_targets(report_dir, networks)
    _check_outputs([("-o/--output", output), ("--json", json_path), ("--geojson", geojson_path), ("--report", report_path),
                    ("--sarif", sarif_path), ("--step-summary", summary_path)]
                   + [("--report-dir", target) for target in reports.values()], [*networks, config_path])
    outcomes = [_certify_one(path, several, method=method, crs=crs, flags=flags, config_path=config_path, r_IT=r_IT, r_IS=r_IS)
                for path in networks]
    _write_certify_outputs(outcomes, fmt, output, json_path, sarif_path, summary_path, several)
    cert = outcomes[0].certificate
    if geojson_path and cert is not None:
        from skydesign.pipeline import write_certificate_geojson

        write_certificate_geojson(geojson_path, cert, geojson_crs)
        log.info("wrote %s", geojson_path)
    if report_path and cert is not None:
        from skydesign.report import write_certificate_report

        write_certificate_report(report_path, cert)
        log.info("wrote %s", report_path)
    _write_report_dir(reports, outcomes)
    return export.worst_exit_code(outcomes)


def _certify_one(path, several: bool, **options):
    """One file's `Outcome`; with one file an error propagates as it always did (exit 2 or 3)."""
    from skydesign.export import Outcome
    from skydesign.pipeline import certify_file

    try:
        return Outcome(path, certify_file(path, progress=lambda msg: log.info("%s", msg), **options))
    except InputError as exc:
        if not several:
            raise
        return Outcome(path, problems=tuple(exc.problems))
    except SkydesignError as exc:
        if not several:
            raise
        return Outcome(path, problems=(f"internal error: {exc}",), error_status="internal_error")


def _write_certify_outputs(outcomes, fmt, output, json_path, sarif_path, summary_path, several) -> None:
    from pathlib import Path

    from skydesign import export
    from skydesign.io import json_text, write_text_atomic

    def sarif() -> str:
        texts = {o.path: Path(o.path).read_text(encoding="utf-8", errors="replace") for o in outcomes if o.certificate}
        return json_text(export.outcomes_sarif(outcomes, texts))

    cert = outcomes[0].certificate
    render = {
        "text": (lambda: export.outcomes_text(outcomes)) if several else (lambda: export.certificate_text(cert)),
        "json": lambda: json_text(export.outcomes_json(outcomes) if several else export.certificate_json(cert)),
        "junit": lambda: export.outcomes_junit(outcomes),
        "github": lambda: export.outcomes_github(outcomes),
        "sarif": sarif,
        "markdown": lambda: export.outcomes_markdown(outcomes),
    }
    text = render[fmt]()
    if output:
        write_text_atomic(output, text)
        log.info("wrote %s", output)
    elif json_path != "-":
        _out(text)
    elif log.isEnabledFor(logging.INFO):
        _out(text, err=True)  # stdout holds the JSON document alone
    if json_path:
        _emit_json(json_path, export.outcomes_json(outcomes) if several else export.certificate_json(cert))
    if sarif_path:
        write_text_atomic(sarif_path, text if fmt == "sarif" else sarif())
        log.info("wrote %s", sarif_path)
    if summary_path:
        with open(summary_path, "a", encoding="utf-8") as summary:
            summary.write(export.outcomes_markdown(outcomes))
        log.info("appended the summary to %s", summary_path)


def _report_dir_targets(report_dir, networks) -> dict:
    """``--report-dir DIR``: the report of each network, ``DIR/<name>.html`` (two files of one name get their
    folders in the name: ``a/b/net.graphml`` -> ``a__b__net.html``). The folder is made here."""
    from pathlib import Path

    if not report_dir:
        return {}
    folder = Path(report_dir)
    folder.mkdir(parents=True, exist_ok=True)
    stems = [Path(p).stem for p in networks]
    return {p: folder / f"{stem if stems.count(stem) == 1 else '__'.join(Path(p).with_suffix('').parts).lstrip('_.')}.html"
            for p, stem in zip(networks, stems)}


def _write_report_dir(reports: dict, outcomes) -> None:
    if not reports:
        return
    from skydesign.report import write_certificate_report  # jinja2: only when a report is written

    for o in outcomes:
        if o.path in reports and o.certificate is not None:
            write_certificate_report(reports[o.path], o.certificate)
            log.info("wrote %s", reports[o.path])


# --------------------------------------------------------------------------- size
@main.command()
@click.argument("network", type=click.Path(dir_okay=False))
@_param_options
@click.option("--method", type=click.Choice(["paper", "exact"]), default="paper", show_default=True,
              help="paper: Propositions 1-4 as stated; exact: least radii by exact geometry")
@click.option("--maximize-width", is_flag=True, help="capacity mode: the largest r_AW the network can host")
@click.option("--engine", type=click.Choice(["closed", "convex", "auto"]), default="closed", show_default=True,
              help="closed form, or the cvxpy/Clarabel convex program (same answer; a cross-check; a solver failure "
                   "exits 3), or auto: the convex program, falling back to the closed form when the solver fails")
@click.option("--output", "-o", "output", help="sized GraphML (default <stem>.sized.graphml beside the report)")
@click.option("--report", "report_path", help="HTML report (default reports/<stem>.html)")
@click.option("--no-report", is_flag=True, help="do not write the HTML report")
@click.option("--simulate/--no-simulate", "run_simulation", default=True, show_default=True,
              help="a short end-to-end simulation in the report")
@_geojson_options
@_guarded
def size(network, method, maximize_width, engine, output, report_path, no_report, run_simulation, json_path, quiet, config_path, crs, **kwargs):
    """Size NETWORK: least r_IS per airway and r_IT per intersection (exit 0 feasible, 1 infeasible)."""
    from skydesign import pipeline
    from skydesign.export import violations_text
    from skydesign.sizing import size as size_network

    _setup_logging(quiet)
    flags = _flags(kwargs)
    geojson_path, geojson_crs = _geojson_args(kwargs, network)
    config_path = _found_config(config_path)
    variant = "capacity" if maximize_width else "exact" if method == "exact" else None
    report_file, output_file = pipeline.default_outputs(network, report_path, output, variant=variant)
    _check_outputs([("-o/--output", output_file), ("--report", None if no_report else report_file), ("--json", json_path),
                    ("--geojson", geojson_path)], [network, config_path])
    net, params, _ = pipeline.load(network, crs=crs, flags=flags, config_path=config_path)
    result = size_network(net, params, method=method, maximize_width=maximize_width, engine=engine,
                          progress=lambda msg: log.info("%s", msg))
    d = result.design
    log.info("sized %s: %s (method %s)", network, result.status.upper(), method)
    if json_path != "-" or not quiet:
        _out(_size_summary(result) + shown_lines(violations_text(result.violations, network=result.design.network,
                                                                  total=result.certificate.n_failed,
                                                                  counted_all=result.certificate.counted_all)),
             err=json_path == "-")
    pipeline.write_sized(output_file, result)
    log.info("wrote %s", output_file)
    if geojson_path:
        pipeline.write_size_geojson(geojson_path, result, geojson_crs)
        log.info("wrote %s", geojson_path)
    sim = pipeline.short_simulation(d) if run_simulation and result.feasible and not no_report else None
    _emit_json(json_path, pipeline.size_json(result, sim))
    if not no_report:
        from skydesign.report import write_sizing_report

        write_sizing_report(report_file, result, simulation=sim)
        log.info("wrote %s", report_file)
    return EXIT_OK if result.feasible else EXIT_FAIL


def _size_summary(result) -> str:
    import numpy as np

    from skydesign.export import count_text, header_lines, stopped_text

    d = result.design
    lines = header_lines("size", d, result.method) + [
        f"  r_IS: {d.r_IS.min():.3f} to {d.r_IS.max():.3f} m; r_IT: {d.r_IT.min():.3f} to {d.r_IT.max():.3f} m",
    ]
    if result.method == "exact":
        ratio = d.r_IT / result.paper_r_IT
        lines.append(f"  exact radii / paper radii: median {np.median(ratio):.3f}, smallest {ratio.min():.3f}")
    if result.max_r_AW is not None:
        lines.append(f"  capacity: widest uniform carriageway r_AW = {result.max_r_AW:.4g} m")
    cert = result.certificate
    lines.append(f"  {result.status.upper()}: {count_text(cert.n_failed, cert.counted_all)} violation(s)")
    if not cert.counted_all:
        lines.append(f"  note: {stopped_text(cert.checks)}")
    lines += [f"  note: {note}" for note in result.notes]
    from skydesign.sizing.diagnosis import summary_lines

    lines += summary_lines(result.allows)  # obstacles by cause, widths most airways host
    return shown_lines(lines)


# --------------------------------------------------------------------------- simulate
@main.command()
@click.argument("network", type=click.Path(dir_okay=False))
@_param_options
@click.option("--uavs", type=int, default=80, show_default=True, help="number of UAVs")
@click.option("--seed", type=int, default=0, show_default=True, help="seed of the traffic (routes, speeds, spawns)")
@click.option("--duration", "duration_s", type=float, help="simulated seconds (default: until every route ends, bounded)")
@click.option("--dt", "dt_s", type=float, default=0.05, show_default=True, help="control step (s); sub-steps keep the barrier stable")
@click.option("--mode", type=click.Choice(["highway", "waypoint"]), default="highway", show_default=True,
              help="highway: finishing lines; waypoint: waypoints along the lane, each captured within r_a, in order (baseline)")
@click.option("--hub", type=click.Choice(["rotary", "rotary-paper", "direct"]), default="rotary", show_default=True,
              help="rotary island with skydesign's right of way; the paper's rotary island (no right of way); "
                   "or direct chords through hubs (baseline)")
@click.option("--rotation", type=click.Choice(["cw", "ccw"]), default="cw", show_default=True,
              help="rotary islands turn clockwise with left-hand traffic (the paper's) or counter-clockwise, keep right")
@click.option("--high-priority-share", "high_priority_share", type=float, default=0.0, show_default=True,
              help="share of UAVs with high priority (they do not yield to the others in the avoidance band)")
@click.option("--r-it", "r_IT", type=float, help="uniform r_IT (m) for nodes the file gives none")
@click.option("--r-is", "r_IS", type=float, help="uniform r_IS (m) for airways the file gives none")
@click.option("--size/--no-size", "size_first", default=False,
              help="size the network (paper method) first instead of flying the geometry stored in it")
@click.option("--report", "report_path", help="write an HTML report of the run to FILE")
@_guarded
def simulate(network, uavs, seed, duration_s, dt_s, mode, hub, rotation, high_priority_share, r_IT, r_IS, size_first,
             report_path, json_path, quiet, config_path, crs, **kwargs):
    """Fly UAVs through a sized NETWORK (exit 0 when every simulation check held, 1 otherwise)."""
    from skydesign import pipeline
    from skydesign.simulate import SwarmSettings
    from skydesign.simulate import simulate as run_swarm

    _setup_logging(quiet)
    flags = _flags(kwargs)
    config_path = _found_config(config_path)
    _check_outputs([("--report", report_path), ("--json", json_path)], [network, config_path])
    net, params, config = pipeline.load(network, crs=crs, flags=flags, config_path=config_path)
    r_IT, r_IS = uniform_radii(r_IT, r_IS, config, config_path)
    design = pipeline.simulation_design(net, params, size_first=size_first, r_IT=r_IT, r_IS=r_IS)
    settings = SwarmSettings(uavs=uavs, seed=seed, duration_s=duration_s, dt_s=dt_s, mode=mode, hub=hub,
                             rotation=rotation, high_priority_share=high_priority_share)
    from skydesign.certify import certify
    from skydesign.report.render import uncertified_note

    method = pipeline.flight_method(design, size_first)
    cert = certify(design, method)
    if not cert.certified:
        log.warning("simulate: %s", uncertified_note(cert))
    last = [-1.0]

    def progress(fraction, message=""):
        if fraction - last[0] >= 0.1 or fraction >= 1.0:
            last[0] = fraction
            log.info("simulate: %3.0f %% %s", 100 * fraction, message)

    result = run_swarm(design, settings, progress=progress)
    m = result.metrics

    def metres(x):
        return "n/a" if x is None else f"{x:.3f} m"

    line = (
        f"skydesign simulate {network}: {m['status'].upper()}: {m['completed']}/{m['uavs']} routes completed, "
        f"min separation {metres(m['min_separation_m'])} (between carriageways {metres(m['min_separation_cross_m'])}, "
        f"r_a = {params.r_a:g} m), {m['collisions']} collisions (closer than 2 r_s = {m['collision_distance_m']:.3g} m), "
        f"{m['containment_violations']} containment and {m['lane_violations']} lane violations, "
        f"{m['duration_s']:.1f} s simulated in {m['wall_s']:.1f} s"
        + ("" if cert.certified else f"; over an UNCERTIFIED geometry ({len(cert.violations)} violations, {method} check)"))
    if json_path != "-" or not quiet:
        _out(shown_lines([line]), err=json_path == "-")  # stdout holds the JSON document alone
    from skydesign.export import base_json

    data = base_json(net, design.params, "simulate", m["status"])
    data["simulation"] = m
    data["geometry"] = {"method": method, "certified": cert.certified, "violations": len(cert.violations)}
    _emit_json(json_path, data)
    if report_path:
        from skydesign.report import write_simulation_report

        write_simulation_report(report_path, pipeline.SimulationRun(design, cert, result))
        log.info("wrote %s", report_path)
    return EXIT_OK if m["status"] == "pass" else EXIT_FAIL


# --------------------------------------------------------------------------- prepare
@main.command()
@click.argument("network", type=click.Path(dir_okay=False))
@_param_options
@click.option("--output", "-o", "output", help="airway network GraphML (default <stem>.airways.graphml beside the input)")
@click.option("--simplify-tolerance", "simplify_tolerance_m", type=float,
              help="Douglas-Peucker tolerance (m) when bent streets become chains of straight airways; default r_a")
@click.option("--consolidate-tolerance", "consolidate_tolerance_m", type=float,
              help="junction nodes closer than this (m) become one intersection; default the least intersection "
                   "radius the parameters allow (16.65 m at the paper's values)")
@click.option("--merge-tolerance", "merge_tolerance_m", type=float,
              help="streets between the same two intersections, and the carriageways of one street, closer than this (m) "
                   "become one airway; default r_a + D, the P2 distance (25.85 m)")
@click.option("--min-stub", "min_stub_m", type=float,
              help="dead-end chains shorter than this (m) are clipped; default the shortest dead end that holds its "
                   "two intersections (30.15 m)")
@click.option("--min-airway", "min_airway_m", type=float,
              help="no airway shorter than this (m) is made at a bend; default two least intersections plus r_a (36.3 m)")
@_guarded
def prepare(network, output, json_path, quiet, config_path, crs, simplify_tolerance_m, consolidate_tolerance_m,
            merge_tolerance_m, min_stub_m, min_airway_m, **kwargs):
    """Turn a street network (OSMnx / BlueSky GraphML) into straight airways that size and certify read.

    The default tolerances come from the design parameters (--r-a, --r-aw, --h-aw, --r-t, --config).
    """
    from pathlib import Path

    from skydesign.io import read_graph
    from skydesign.params import read_config, resolve_params
    from skydesign.prepare import prepare as prepare_streets
    from skydesign.prepare import write_prepared

    _setup_logging(quiet)
    if output is None:
        path = Path(network)
        output = path.with_name(path.name.rsplit(".", 1)[0] + ".airways.graphml")
    config_path = _found_config(config_path)
    _check_outputs([("-o/--output", output), ("--json", json_path)], [network, config_path])
    config = read_config(config_path) if config_path else {}
    params = resolve_params(_flags(kwargs), config, None, config_source=str(config_path or "config"))
    raw = read_graph(network)
    prepared = prepare_streets(raw, crs=crs if crs is not None else config.get("crs"), params=params,
                               simplify_tolerance_m=simplify_tolerance_m, consolidate_tolerance_m=consolidate_tolerance_m,
                               merge_tolerance_m=merge_tolerance_m, min_stub_m=min_stub_m, min_airway_m=min_airway_m)
    write_prepared(output, prepared)  # prepare() has logged its warnings and its summary line, once each
    log.info("wrote %s", output)
    _emit_json(json_path, {"command": "prepare", "input": str(network), "output": str(output), "parameters": params.to_dict(),
                           "summary": prepared.summary.as_dict(), "warnings": list(prepared.warnings)})
    return EXIT_OK


# --------------------------------------------------------------------------- design
@main.command()
@click.argument("network", type=click.Path(dir_okay=False))
@_param_options
@click.option("--method", type=click.Choice(["paper", "exact"]), default="paper", show_default=True,
              help="sizing of the final design: paper (Propositions 1-4) or exact (least radii by exact geometry)")
@click.option("--vertiports", "vertiports_path", type=click.Path(dir_okay=False),
              help="places the design must connect: GeoJSON points (WGS 84) or CSV lon,lat / x,y / node")
@click.option("--corridor", "corridor_m", type=float, default=15.0, show_default=True,
              help="farthest an airway's centre line, outside its cylinders, may be from every street (m)")
@click.option("--coverage-radius", "coverage_radius_m", type=float, default=150.0, show_default=True,
              help="a street junction within this (m, horizontally) of the design is covered")
@click.option("--maximize-width", is_flag=True, help="the widest r_AW whose design still reaches --coverage-floor")
@click.option("--coverage-floor", type=float, default=0.8, show_default=True, help="with --maximize-width: least coverage (0-1)")
@click.option("--selection", type=click.Choice(["greedy", "milp"]), default="greedy", show_default=True,
              help="which streets to keep: the greedy heuristic or the integer program (HiGHS)")
@click.option("--output", "-o", "output", help="sized GraphML (default <stem>.design.graphml beside the report)")
@click.option("--report", "report_path", help="HTML report (default reports/<stem>.design.html)")
@click.option("--no-report", is_flag=True, help="do not write the HTML report")
@_guarded
def design(network, method, vertiports_path, corridor_m, coverage_radius_m, maximize_width, coverage_floor, selection,
           output, report_path, no_report, json_path, quiet, config_path, crs, **kwargs):
    """Design a certified sky-highway network over the street graph NETWORK (exit 0 certified, 1 none found)."""
    from skydesign.plan.output import run_design

    _setup_logging(quiet)
    config_path = _found_config(config_path)
    _check_outputs([("-o/--output", output), ("--report", None if no_report else report_path), ("--json", json_path)],
                   [network, config_path, vertiports_path])

    def echo(text="", nl=True):  # the text summary: stderr when stdout holds the JSON document (none with -q)
        if json_path != "-" or not quiet:
            _out(str(text) + ("\n" if nl else ""), err=json_path == "-")

    return run_design(network, flags=_flags(kwargs), config_path=config_path, crs=crs, method=method,
                      vertiports_path=vertiports_path, corridor_m=corridor_m, coverage_radius_m=coverage_radius_m,
                      maximize_width=maximize_width, coverage_floor=coverage_floor, selection=selection,
                      output=output, report_path=report_path, no_report=no_report, json_path=json_path,
                      echo=echo, emit_json=_emit_json)


# --------------------------------------------------------------------------- sweep
@main.command()
@click.argument("network", required=False, type=click.Path(dir_okay=False))
@_param_options
@click.option("--spec", "spec_path", type=click.Path(dir_okay=False),
              help="TOML sweep spec (keys network, uavs, spawn_rates_per_s, seeds, modes, hubs, duration_s, dt_s, rotation, "
                   "high_priority_share; "
                   "top level or a [sweep] table, whose file's top level may hold the parameters); flags override it")
@click.option("--uavs", help="traffic levels as UAVs per run, e.g. 10,20,40 (default); with --spawn-rates one count (default 40)")
@click.option("--spawn-rates", "spawn_rates", help="traffic levels as network-wide departures per second, e.g. 0.2,0.5,1")
@click.option("--seeds", help="seeds of the traffic, e.g. 0,1,2 or 0-4 (default 0-2)")
@click.option("--modes", help="flight modes: highway and/or waypoint, e.g. highway,waypoint (default highway)")
@click.option("--hubs", help="hub modes: rotary, rotary-paper and/or direct, e.g. rotary,direct (default rotary)")
@click.option("--rotation", help="cw (default, the paper's: clockwise, keep left) or ccw (counter-clockwise, keep right)")
@click.option("--high-priority-share", "high_priority_share", help="share of UAVs with high priority, e.g. 0.1 (default 0)")
@click.option("--duration", "duration_s", type=float, help="simulated seconds per run (default: until every route ends, bounded)")
@click.option("--dt", "dt_s", type=float, help="control step (s); default 0.05")
@click.option("--workers", type=int, help="local processes (default: the number of CPUs; 1 = in this process)")
@click.option("--scheduler", help="run the same tasks on the Dask cluster of this scheduler, tcp://HOST:PORT (needs skydesign[sweep])")
@click.option("--retries", type=int, default=2, show_default=True, help="with --scheduler: retries of a run that raised on a worker (runs of a lost worker are rerun by the scheduler)")
@click.option("--scheduler-timeout", "scheduler_timeout_s", type=float, default=10.0, show_default=True,
              help="with --scheduler: seconds to wait for the scheduler to answer")
@click.option("--r-it", "r_IT", type=float, help="uniform r_IT (m) for nodes the file gives none")
@click.option("--r-is", "r_IS", type=float, help="uniform r_IS (m) for airways the file gives none")
@click.option("--size/--no-size", "size_first", default=False,
              help="size the network (paper method) first instead of flying the geometry stored in it")
@click.option("--output", "-o", "output", help="the table of runs: FILE.csv or FILE.parquet (default <stem>.sweep.csv beside the report)")
@click.option("--report", "report_path", help="HTML report (default reports/<stem>.sweep.html)")
@click.option("--no-report", is_flag=True, help="do not write the HTML report")
@_guarded
def sweep(network, spec_path, uavs, spawn_rates, seeds, modes, hubs, rotation, high_priority_share, duration_s, dt_s,
          workers, scheduler, retries,
          scheduler_timeout_s, r_IT, r_IS, size_first, output, report_path, no_report, json_path, quiet, config_path, crs, **kwargs):
    """Capacity study: simulations over traffic levels x seeds x modes, and the flux-density diagram
    (exit 0 when every run's simulation check held, 1 otherwise)."""
    from pathlib import Path

    from skydesign import pipeline
    from skydesign import sweep  # the package (this function is the command)

    _setup_logging(quiet)
    flags = _flags(kwargs)
    problems: list[str] = []
    table: dict = {}
    config_file = config_path
    try:
        if spec_path:
            table, has_params = sweep.read_spec_file(spec_path)
            config_file = config_path or (spec_path if has_params else None)
        given = {"network": network, "uavs": uavs, "spawn_rates_per_s": spawn_rates, "seeds": seeds, "modes": modes,
                 "hubs": hubs, "duration_s": duration_s, "dt_s": dt_s, "rotation": rotation,
                 "high_priority_share": high_priority_share}
        spec = sweep.spec_from_sources(given, table, source=str(spec_path or "spec"),
                                       base_dir=Path(spec_path).parent if spec_path else None)
    except InputError as exc:
        problems += exc.problems
        spec = None
    if workers is not None and workers < 1:
        problems.append(f"--workers {workers}: give a whole number >= 1")
    if scheduler is not None:
        problems += sweep.scheduler_problems(scheduler)
    if scheduler is not None and workers is not None:
        problems.append("--workers sets local processes; with --scheduler the cluster's workers run the tasks: give one of them")
    if retries < 0:
        problems.append(f"--retries {retries}: give a whole number >= 0")
    if not scheduler_timeout_s > 0:
        problems.append(f"--scheduler-timeout {scheduler_timeout_s:g}: give a positive number of seconds")
    if problems:
        raise InputError(problems)
    assert spec is not None  # spec_from_sources either gave a spec or added its problems above
    config_file = _found_config(config_file)
    table_file, report_file = sweep.default_outputs(spec.network, output, report_path)
    _check_outputs([("-o/--output", table_file), ("--report", None if no_report else report_file), ("--json", json_path)],
                   [spec.network, spec_path, config_file])
    sweep.check_output(table_file)
    if not no_report:
        sweep.check_output(report_file)
    if scheduler is not None:
        sweep.import_distributed()  # say how to install it before any work
        _quiet_dask_logs()
    net, params, config = pipeline.load(spec.network, crs=crs, flags=flags, config_path=config_file)
    r_IT, r_IS = uniform_radii(r_IT, r_IS, config, config_file)
    design = pipeline.simulation_design(net, params, size_first, r_IT=r_IT, r_IS=r_IS)
    every = max(1, len(spec.tasks()) // 50)

    def progress(done, total, row):
        if done % every == 0 or done == total:
            log.info("sweep: %d/%d runs done (last: run %d, %d UAVs, seed %d, %s/%s: %s)", done, total, row["run"],
                     row["uavs"], row["seed"], row["mode"], row["hub"], row["status"])

    result = sweep.run_sweep(design, spec, workers=workers, scheduler=scheduler, retries=retries, progress=progress,
                             timeout_s=scheduler_timeout_s,
                             design_source="sized by the paper's method" if size_first else "radii stored in the network file")
    sweep.write_table(table_file, result)
    log.info("wrote %s", table_file)
    if not no_report:
        from skydesign.report import write_sweep_report

        write_sweep_report(report_file, result)
        log.info("wrote %s", report_file)
    if json_path != "-" or not quiet:
        _out(sweep.summary_text(result, spec.network), err=json_path == "-")  # stdout: the JSON alone
    _emit_json(json_path, sweep.sweep_json(result))
    return EXIT_OK if result.passed else EXIT_FAIL


if __name__ == "__main__":  # pragma: no cover
    main()
