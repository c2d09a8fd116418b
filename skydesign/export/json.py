"""The JSON result document (schema ``SCHEMA_VERSION``): input, parameters, per-node and per-airway rows,
the certificate and its violations, for one file or several.

Pure functions from results to plain data; the CLI writes them."""

from __future__ import annotations

import numpy as np

from skydesign import __version__
from skydesign.certify import (
    Certificate,
    airway_requirements,
    node_requirements,
)
from skydesign.export.outcome import EXIT_CODES, worst_exit_code
from skydesign.io import json_number
from skydesign.network import KIND_NAMES, Network
from skydesign.prepare.places import places
from skydesign.rules.paper import min_angles
from skydesign.terminal import plain_path

SCHEMA_VERSION = "1"




def input_block(network: Network) -> dict:
    return {
        "path": plain_path(network.source),
        "sha256": network.sha256,
        "crs": network.crs,
        "nodes": network.n_nodes,
        "airways": network.n_airways,
    }


def node_rows(network: Network, r_IT, checks, binding=None) -> list[dict]:
    """Per node: id, kind, degree, smallest angle, r_IT, the largest r_IT required, binding rule, slack."""
    required, rule = node_requirements(checks, network.n_nodes)
    if binding is not None:
        rule = binding
    smallest = min_angles(network)
    rows = []
    for i, node in enumerate(network.node_ids):
        rows.append({
            "id": node,
            "kind": KIND_NAMES[network.kind[i]],
            "degree": int(network.degree[i]),
            "min_angle_deg": json_number(np.degrees(smallest[i]), 3),
            "r_IT": json_number(r_IT[i]),
            "required_r_IT": json_number(required[i]),
            "binding": rule[i] or None,
            "slack": json_number(r_IT[i] - required[i]),
        })
    return rows


def airway_rows(network: Network, r_IS, checks, binding=None) -> list[dict]:
    required, rule = airway_requirements(checks, network.n_airways)
    if binding is not None:
        rule = binding
    rows = []
    for e in range(network.n_airways):
        u, v = network.edges[e]
        rows.append({
            "u": network.node_ids[u],
            "v": network.node_ids[v],
            "length": json_number(network.length_m[e]),
            "vertical": bool(network.vertical[e]),
            "r_IS": json_number(r_IS[e]),
            "required_r_IS": json_number(required[e]),
            "binding": rule[e] or None,
        })
    return rows


def base_json(network: Network, params, method: str, status: str) -> dict:
    return {
        "schema_version": SCHEMA_VERSION,
        "tool": {"name": "skydesign", "version": __version__},
        "input": input_block(network),
        "parameters": params.to_dict(),
        "method": method,
        "status": status,
    }


def certificate_json(cert: Certificate) -> dict:
    d = cert.design
    net = d.network
    table_checks = cert.paper_checks or cert.checks
    out = base_json(net, d.params, cert.method, cert.status)
    out["nodes"] = node_rows(net, d.r_IT, table_checks)
    out["airways"] = airway_rows(net, d.r_IS, table_checks)
    out["violations"] = violation_dicts(cert.violations, net)
    out.update(violation_counts(cert.n_failed, cert.violations, cert.counted_all))
    out["checks"] = {
        "count": cert.n_checks,
        "failed": cert.n_failed,
        "by_rule": counts_by_rule(cert.checks),
    }
    if cert.method != "paper":
        out["exact"] = {"min_clearance_m": json_number(cert.min_clearance_m), "pairs_within_m": json_number(cert.clearance_cutoff_m)}
    if cert.method == "both":
        out["paper"] = {
            "status": "certified" if cert.paper_certified else "not_certified",
            "checks": {"count": sum(len(c) for c in cert.paper_checks), "failed": cert.paper_n_failed,
                       "by_rule": counts_by_rule(cert.paper_checks)},
            "violations": violation_dicts(cert.paper_violations, net),
            **violation_counts(cert.paper_n_failed, cert.paper_violations, cert.paper_counted_all),
        }
    return out


def violation_dicts(violations, network) -> list[dict]:
    """The JSON form of violations: `Violation.to_dict` and ``place``, the street names (or '')."""
    return [{**v.to_dict(network), "place": p} for v, p in zip(violations, violation_places(violations, network))]


def violation_places(violations, network) -> list[str]:
    """Each violation's place in street names, "Mannerheimintie between Kaivokatu and Postikatu"
    (`skydesign.prepare.places`; '' where the network has no names)."""
    if not violations:
        return []
    where = places(network)
    return [where.of(v) for v in violations]


def violation_counts(total: int, listed, counted_all: bool) -> dict:
    """``violations_total`` (every failure, ``total``), ``violations_truncated`` (those not among the
    ``listed`` violations) and ``violations_counted_all`` (False: a check stopped counting, the totals
    are lower bounds and ``exact.min_clearance_m`` the least among the pairs checked)."""
    return {"violations_total": total, "violations_truncated": max(0, total - len(listed)),
            "violations_counted_all": counted_all}


def counts_by_rule(checks) -> dict:
    """Per rule (in the order first met), its instances, failures and whether every instance was
    checked: ``{rule: {"count", "failed", "counted_all"}}``."""
    out: dict = {}
    for c in checks:
        row = out.setdefault(c.rule, {"count": 0, "failed": 0, "counted_all": True})
        row["count"] += len(c)
        row["failed"] += c.n_failed
        row["counted_all"] = row["counted_all"] and c.counted_all
    return out


def outcomes_json(outcomes) -> dict:
    """The JSON result of several files: each file's certificate result (or its errors) under ``files``."""
    worst = worst_exit_code(outcomes)
    files = [certificate_json(o.certificate) if o.certificate is not None
             else {"input": {"path": plain_path(o.path)}, "status": o.status, "errors": list(o.problems)} for o in outcomes]
    return {
        "schema_version": SCHEMA_VERSION,
        "tool": {"name": "skydesign", "version": __version__},
        "status": {v: k for k, v in EXIT_CODES.items()}[worst] if outcomes else "certified",
        "exit_code": worst,
        "files": files,
    }
