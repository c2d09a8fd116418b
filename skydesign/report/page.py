"""The frame every HTML report shares: the Jinja2 environment, the inline assets, the page head
(input, parameters, version, time of making, attribution) and the number formats of the page."""

from __future__ import annotations

import datetime as _dt
import math
import os
from importlib import resources
from pathlib import Path

import numpy as np
from jinja2 import Environment, FileSystemBytecodeCache, PackageLoader, StrictUndefined
from markupsafe import Markup

from skydesign import __version__

OSM_ATTRIBUTION = "Contains data © OpenStreetMap contributors, ODbL"


class _TemplateCache(FileSystemBytecodeCache):
    """Jinja2's cache of compiled templates, in its private folder of the temporary directory (checked to be
    the user's own, mode 0700): a report's template compiles in 0.15-0.2 s, loads in 3 ms. A template whose
    source changed is compiled again (the cache is keyed by its checksum). A cache that cannot be written is
    no error: the template is compiled each time."""

    def dump_bytecode(self, bucket) -> None:
        try:
            super().dump_bytecode(bucket)
        except OSError:
            pass


def _template_cache() -> FileSystemBytecodeCache | None:
    try:
        return _TemplateCache()
    except (OSError, RuntimeError):  # no temporary folder, or one not safe to load code from
        return None


def environment() -> Environment:
    """The reports' Jinja2 environment: autoescaping, strict undefined names, the ``m``, ``num``, ``focus``
    and ``elements`` filters, compiled templates cached (`_TemplateCache`)."""
    env = Environment(
        loader=PackageLoader("skydesign.report", "templates"),
        autoescape=True,
        undefined=StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        bytecode_cache=_template_cache(),
    )
    env.filters["m"] = fmt_m
    env.filters["num"] = fmt_num
    env.filters["focus"] = focus_attribute
    env.filters["elements"] = elements_attribute
    return env


def asset(name: str) -> str:
    """The text of a file in the reports' templates folder (CSS, the script)."""
    return resources.files("skydesign.report").joinpath("templates").joinpath(name).read_text(encoding="utf-8")


def fmt_m(x, digits: int = 3) -> str:
    """Metres for the page: fixed decimals, '—' for missing."""
    if x is None:
        return "—"
    x = float(x)
    if not math.isfinite(x):
        return "∞" if x > 0 else "—"
    return f"{x:.{digits}f}"


def focus_attribute(focus) -> Markup:
    """A table row's `` data-f="x,y,r"`` (where a click on it centres the map; metres), or nothing."""
    return Markup(' data-f="%s"') % ("%.3f,%.3f,%.3f" % (focus[0], focus[1], focus[2])) if focus else Markup("")


def elements_attribute(row) -> Markup:
    """A table row's `` data-el="nodes|airways"`` (the indices the map outlines), or nothing."""
    nodes, airways = row["el_nodes"], row["el_airways"]
    if not (nodes or airways):
        return Markup("")
    return Markup(' data-el="%s|%s"') % (" ".join(map(str, nodes)), " ".join(map(str, airways)))


def fmt_num(x) -> str:
    if x is None:
        return "—"
    if isinstance(x, (int, np.integer)):
        return f"{int(x):,}".replace(",", "\u202f")
    return f"{float(x):.4g}"


def generated_at(now=None) -> str:
    """ISO time of making (UTC); ``SOURCE_DATE_EPOCH`` makes regenerated reports reproducible."""
    if now is not None:
        return now if isinstance(now, str) else now.astimezone(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    when = _dt.datetime.fromtimestamp(int(epoch), _dt.timezone.utc) if epoch and epoch.isdigit() else _dt.datetime.now(_dt.timezone.utc)
    return when.strftime("%Y-%m-%dT%H:%M:%SZ")


def from_openstreetmap(network) -> bool:
    """True when the input came from OpenStreetMap (OSMnx graph attributes or osmid attributes)."""
    attrs = network.graph_attrs or {}
    for key in ("created_with", "created_by", "source"):
        text = str(attrs.get(key, "")).lower()
        if "osmnx" in text or "openstreetmap" in text:
            return True
    G = network.graph
    if G is None:
        return False
    for _, data in G.nodes(data=True):
        if "osmid" in data:
            return True
        break
    edges = G.edges(data=True)
    for item in edges:
        if "osmid" in item[-1]:
            return True
        break
    return False


def head(design, method: str, status: str, title: str, now=None) -> dict:
    """The page head of a report on ``design``: input, parameters, verdict, version, time, attribution."""
    net = design.network
    return {
        "title": title,
        "input_name": Path(net.source).name if net.source else "<memory>",
        "input_path": net.source,
        "sha256": net.sha256 or "—",
        "crs": net.crs or "local metres",
        "version": __version__,
        "generated_at": generated_at(now),
        "parameters": design.params.to_dict(),
        "method": method,
        "status": status,
        "ok": status in ("feasible", "certified", "pass"),
        "osm": from_openstreetmap(net),
        "attribution": OSM_ATTRIBUTION,
        "warnings": list(net.warnings),
    }
