"""Generate the hostile-input corpus: inputs a careless or malicious user gives skydesign.

Every case is a set of files (GraphML, TOML, links) and a command line; the command must end with
the exit code the case names (2 for every bad input) and one message naming the problem, never a
traceback, and leave every file it was given as it was. ``tests/test_hostile.py`` runs the cases;
``python tests/hostile/make_corpus.py DIR`` writes them into DIR (one folder per case, with
``case.json``) to replay by hand.

Families: ``graphml`` (malformed or ambiguous network files), ``limits`` (what a file may cost),
``config`` (TOML), ``flags`` (parameters on the command line), ``scheduler`` (sweep engine addresses),
``outputs`` (outputs that would overwrite an input, each other, a folder), ``stdout`` (two documents in
one stream), ``prepare`` (street files), ``terminal`` (ids that try to inject CI workflow commands or
rewrite the terminal: the verdict, escaped).
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

NS = "http://graphml.graphdrawing.org/xmlns"
HEAD = f'<?xml version="1.0" encoding="utf-8"?>\n<graphml xmlns="{NS}">\n'
XY_KEYS = ('<key id="x" for="node" attr.name="x" attr.type="double"/>'
           '<key id="y" for="node" attr.name="y" attr.type="double"/>\n')
GEOMETRY_KEY = '<key id="g" for="edge" attr.name="geometry" attr.type="string"/>\n'
#: A hub with three arms (the same as tests/test_cli.py's HUB): certified with --r-it 20 --r-is 4.
HUB = {"a": (0, 0), "b": (300, 0), "c": (0, 300), "d": (-300, 20)}
HUB_EDGES = [("a", "b"), ("a", "c"), ("a", "d")]
RADII = ["--r-it", "20", "--r-is", "4"]


def attr(text: str) -> str:
    """An XML attribute value: quoted, with the characters XML would normalise kept as references."""
    out = text.replace("&", "&amp;").replace("<", "&lt;").replace('"', "&quot;")
    return '"' + out.replace("\n", "&#10;").replace("\r", "&#13;").replace("\t", "&#9;") + '"'


def node(nid: str, x, y, inner: str = "") -> str:
    return f'<node id={attr(nid)}>{inner}<data key="x">{x}</data><data key="y">{y}</data></node>\n'


def edge(u: str, v: str, inner: str = "") -> str:
    return f"<edge source={attr(u)} target={attr(v)}>{inner}</edge>\n"


def network(nodes=None, edges=None, keys: str = XY_KEYS, extra: str = "", directed: bool = False) -> bytes:
    nodes = HUB if nodes is None else nodes
    edges = HUB_EDGES if edges is None else edges
    body = "".join(node(n, *xy) for n, xy in nodes.items()) + "".join(edge(u, v) for u, v in edges)
    kind = "directed" if directed else "undirected"
    return (HEAD + keys + f'<graph edgedefault="{kind}">\n' + body + extra + "</graph>\n</graphml>\n").encode("utf-8")


def streets(geometry: str | None, nodes=None, edges=None) -> bytes:
    """A street file whose first edge carries the WKT ``geometry``."""
    nodes = {"a": (0, 0), "b": (300, 0), "c": (300, 300)} if nodes is None else nodes
    edges = [("a", "b"), ("b", "c")] if edges is None else edges
    inner = "" if geometry is None else f'<data key="g">{geometry}</data>'
    body = "".join(node(n, *xy) for n, xy in nodes.items())
    body += edge(*edges[0], inner) + "".join(edge(u, v) for u, v in edges[1:])
    return (HEAD + XY_KEYS + GEOMETRY_KEY + '<graph edgedefault="undirected">\n' + body + "</graph>\n</graphml>\n").encode()


@dataclass(frozen=True)
class Case:
    """One hostile input.

    Attributes
    ----------
    name, family : what it is (family: see the module).
    files : name -> bytes, or ``("symlink", target)`` / ``("hardlink", target)``.
    args : the command line; ``{dir}`` stands for the case's folder.
    exit : the exit code it must end with.
    message : words the one error message must hold (for exit 2), or that stdout must hold.
    env : environment variables the command runs with (e.g. a lower element cap).
    """

    name: str
    family: str
    files: dict
    args: tuple
    exit: int = 2
    message: str = ""
    env: dict = field(default_factory=dict)


def _graphml_cases() -> list[Case]:
    hub = network()
    hub_text = hub.decode()
    lines = []

    def case(name, data, message, command="certify"):
        radii = RADII if command == "certify" else ["--no-report"]
        lines.append(Case(name, "graphml", {"net.graphml": data}, (command, "{dir}/net.graphml", "-q", *radii), 2, message))

    case("duplicate-node-id", network(extra=node("a", 500, 500)), "node id(s) 'a' are declared more than once")
    case("duplicate-key-id", hub_text.replace("<graph ", '<key id="x" for="node" attr.name="z" attr.type="double"/><graph ', 1).encode(),
         "key id(s) 'x' are declared more than once")
    case("node-without-id", network(extra='<node><data key="x">1</data><data key="y">1</data></node>\n'),
         "have no id attribute")
    case("nan-coordinate", network({**HUB, "b": ("NaN", 0)}), "not a finite number")
    case("inf-coordinate", network({**HUB, "b": (300, "INF")}), "not a finite number")
    case("missing-y", hub_text.replace('<data key="y">0</data></node>', "</node>", 1).encode(), "has no y coordinate")
    case("self-loop", network(edges=HUB_EDGES + [("b", "b")]), "self-loop")
    case("zero-length", network({**HUB, "b": (0, 0)}), "zero length")
    case("undeclared-node", network(edges=HUB_EDGES + [("a", "ghost")]), "'ghost', which is not declared")
    case("empty-graph", network({}, []), "has no airways")
    case("empty-file", b"", "is empty")
    case("binary", b"\x00\x01\x02GraphML?" * 50, "is binary")
    case("not-xml", b"x,y\n0,0\n300,0\n", "not well-formed XML")
    case("truncated", hub[: len(hub) // 2], "not well-formed XML")
    case("wrong-root", b'<?xml version="1.0"?><svg xmlns="http://www.w3.org/2000/svg"></svg>', "not GraphML")
    case("two-graphs", hub_text.replace("</graphml>", '<graph edgedefault="undirected"></graph></graphml>').encode(),
         "holds 2 graphs")
    case("dtd-entity", b'<?xml version="1.0"?><!DOCTYPE g [<!ENTITY e "x">]>' + hub[hub.index(b"<graphml"):], "DTD")
    case("billion-laughs", b'<?xml version="1.0"?><!DOCTYPE l [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;'
         b'&a;&a;&a;&a;">]><graphml xmlns="http://graphml.graphdrawing.org/xmlns">&b;</graphml>', "DTD")
    case("undeclared-data-key", hub_text.replace('<data key="x">300</data>', '<data key="nokey">1</data><data key="x">300</data>', 1).encode(),
         "invalid GraphML")
    case("size-duplicate-node-id", network(extra=node("b", 900, 900)), "node id(s) 'b' are declared more than once", "size")
    return lines


def _limit_cases() -> list[Case]:
    bomb = (HEAD + '<graph edgedefault="undirected">' + "<node/>" * 5000 + "</graph></graphml>").encode()
    return [
        Case("empty-node-flood", "limits", {"net.graphml": bomb}, ("certify", "{dir}/net.graphml", "-q"), 2,
             "XML elements, over the limit of 1,000", {"SKYDESIGN_MAX_INPUT_ELEMENTS": "1000"}),
        Case("data-flood", "limits", {"net.graphml": network(extra="<data key='x'>1</data>" * 3000)},
             ("size", "{dir}/net.graphml", "-q", "--no-report"), 2, "SKYDESIGN_MAX_INPUT_ELEMENTS", {"SKYDESIGN_MAX_INPUT_ELEMENTS": "1000"}),
    ]


def _config_cases() -> list[Case]:
    out = []
    for name, text, message in [
        ("radius-not-a-number", 'r_it = "abc"\nr_is = 4.0\n', "r_it = 'abc': r_IT must be a finite number"),
        ("radius-infinite", "r_it = inf\nr_is = 4.0\n", "r_IT must be a finite number"),
        ("radius-negative", "r_it = 20.0\nr_is = -4.0\n", "r_IS must be >= 0"),
        ("parameter-not-a-number", 'r_a = "three"\nr_it = 20.0\nr_is = 4.0\n', "parameter r_a = 'three' is not a number"),
        ("parameter-array", "r_AW = [1, 2]\nr_it = 20.0\nr_is = 4.0\n", "parameter r_AW"),
        ("unknown-key", "r_aw = 6.0\nr_it = 20.0\nr_is = 4.0\n", "unknown key(s) r_aw"),
        ("deep-nesting", "x = " + "[" * 4000 + "]" * 4000 + "\n", "nests arrays or tables too deeply"),
        ("invalid-toml", "r_a = = 3\n", "is not valid TOML"),
    ]:
        out.append(Case(f"config-{name}", "config", {"net.graphml": network(), "c.toml": text.encode()},
                        ("certify", "{dir}/net.graphml", "-q", "--config", "{dir}/c.toml"), 2, message))
    out.append(Case("config-not-utf8", "config", {"net.graphml": network(), "c.toml": b"r_a = 3.0 # caf\xe9\n"},
                    ("certify", "{dir}/net.graphml", "-q", "--config", "{dir}/c.toml", *RADII), 2, "is not UTF-8"))
    out.append(Case("spec-deep-nesting", "config", {"net.graphml": network(), "s.toml": ("uavs = " + "[" * 4000 + "]" * 4000).encode()},
                    ("sweep", "{dir}/net.graphml", "--spec", "{dir}/s.toml", "-q", "--no-report"), 2, "too deeply"))
    return out


def _flag_cases() -> list[Case]:
    out = []
    for flag, value, message in [("--r-it", "inf", "r_IT must be a finite number"), ("--r-it", "nan", "r_IT must be a finite number"),
                                 ("--r-it", "-5", "r_IT must be > 0"), ("--r-it", "0", "r_IT must be > 0"),
                                 ("--r-is", "-1", "r_IS must be >= 0"), ("--r-is", "-inf", "r_IS must be a finite number")]:
        other = ["--r-is", "4"] if flag == "--r-it" else ["--r-it", "20"]
        for command in ("certify", "simulate"):
            out.append(Case(f"{command}{flag}={value}", "flags", {"net.graphml": network()},
                            (command, "{dir}/net.graphml", "-q", flag, value, *other), 2, message))
    for flag, value, message in [("--r-a", "-1", "must be positive"), ("--margin", "nan", "not a finite number"),
                                 ("--r-aw", "inf", "not a finite number")]:
        out.append(Case(f"size{flag}={value}", "flags", {"net.graphml": network()},
                        ("size", "{dir}/net.graphml", "-q", "--no-report", flag, value), 2, message))
    return out


def _scheduler_cases() -> list[Case]:
    out = []
    for address, message in [("nonsense", "is not an address"), ("tcp://", "names no host"),
                             ("inproc://x", "protocol is not one skydesign can reach"),
                             ("tls://10.0.0.1:8786", "TLS needs the cluster's certificates"),
                             ("tcp://host:0", "the port must be"), ("tcp://host:99999", "the port must be")]:
        out.append(Case(f"scheduler-{address.replace('/', '').replace(':', '-')}", "scheduler", {"net.graphml": network()},
                        ("sweep", "{dir}/net.graphml", "-q", "--no-report", "--uavs", "2", "--seeds", "0",
                         "--scheduler", address, "--scheduler-timeout", "1", *RADII), 2, message))
    return out


def _output_cases() -> list[Case]:
    base = {"net.graphml": network()}
    net = "{dir}/net.graphml"
    out = []
    for command, flag, extra in [("certify", "-o", RADII), ("certify", "--json", RADII), ("certify", "--report", RADII),
                                 ("certify", "--sarif", RADII), ("size", "--json", ["--no-report"]),
                                 ("size", "-o", ["--no-report"]), ("simulate", "--json", RADII), ("simulate", "--report", RADII),
                                 ("sweep", "--json", ["--no-report", *RADII]), ("sweep", "-o", ["--no-report", *RADII])]:
        out.append(Case(f"{command}{flag}-is-the-network", "outputs", base, (command, net, "-q", *extra, flag, net), 2,
                        "is the input file"))
    out += [
        Case("output-is-the-config", "outputs", {**base, "c.toml": b"r_a = 3.0\n"},
             ("certify", net, "-q", *RADII, "--config", "{dir}/c.toml", "-o", "{dir}/c.toml"), 2, "is the input file"),
        Case("output-symlink-to-the-network", "outputs", {**base, "alias.json": ("symlink", "net.graphml")},
             ("certify", net, "-q", *RADII, "--json", "{dir}/alias.json"), 2, "is the input file"),
        Case("output-hardlink-to-the-network", "outputs", {**base, "hard.json": ("hardlink", "net.graphml")},
             ("certify", net, "-q", *RADII, "--json", "{dir}/hard.json"), 2, "is the input file"),
        Case("output-is-the-spec", "outputs", {**base, "s.toml": b'network = "net.graphml"\nuavs = [1]\n'},
             ("sweep", "--spec", "{dir}/s.toml", "-q", "--no-report", *RADII, "--json", "{dir}/s.toml"), 2, "is the input file"),
        Case("two-outputs-one-file", "outputs", base, ("certify", net, "-q", *RADII, "-o", "{dir}/x", "--json", "{dir}/x"), 2,
             "is also the -o/--output file"),
        Case("output-under-a-file", "outputs", base,
             ("size", net, "-q", "--no-simulate", "-o", "{dir}/ok.graphml", "--report", "{dir}/net.graphml/r.html"), 2,
             "is a file, not a folder"),
        Case("output-is-a-folder", "outputs", base, ("certify", net, "-q", *RADII, "--json", "{dir}"), 2, "it is a folder"),
    ]
    return out


def _stdout_cases() -> list[Case]:
    net = "{dir}/net.graphml"
    return [Case(f"format-{fmt}-and-json-stdout", "stdout", {"net.graphml": network()},
                 ("certify", net, *RADII, "--format", fmt, "--json", "-"), 2, "two documents in one stream")
            for fmt in ("json", "junit", "github", "sarif")]


def _prepare_cases() -> list[Case]:
    lonlat = {f"n{i}_{j}": (24.93 + 0.001 * i, 60.16 + 0.0005 * j) for i in range(4) for j in range(4)}
    grid = [(f"n{i}_{j}", f"n{i + 1}_{j}") for i in range(3) for j in range(4)] + [(f"n{i}_{j}", f"n{i}_{j + 1}") for i in range(4) for j in range(3)]
    out = [Case(f"prepare-wkt-{name}", "prepare", {"streets.graphml": streets(f"LINESTRING (0 0, {vertex}, 200 5, 300 0)")},
                ("prepare", "{dir}/streets.graphml", "-q", "-o", "{dir}/out.graphml"), 2, "not a finite point")
           for name, vertex in [("nan", "100 nan"), ("inf", "inf 5"), ("minus-inf", "100 -inf")]]
    out += [
        Case("prepare-wkt-not-wkt", "prepare", {"streets.graphml": streets("LINESTRNG (0 0, 300 0)")},
             ("prepare", "{dir}/streets.graphml", "-q", "-o", "{dir}/out.graphml"), 2, "which is not WKT"),
        Case("prepare-wkt-polygon", "prepare", {"streets.graphml": streets("POLYGON ((0 0, 300 0, 300 10, 0 0))")},
             ("prepare", "{dir}/streets.graphml", "-q", "-o", "{dir}/out.graphml"), 2, "a street's geometry is one LINESTRING"),
        Case("prepare-lonlat-without-crs", "prepare", {"streets.graphml": network(lonlat, grid)},
             ("prepare", "{dir}/streets.graphml", "-q", "-o", "{dir}/out.graphml"), 2, "--crs EPSG:4326"),
        Case("prepare-output-is-the-input", "prepare", {"streets.graphml": streets(None)},
             ("prepare", "{dir}/streets.graphml", "-q", "-o", "{dir}/streets.graphml"), 2, "is the input file"),
    ]
    return out


INJECTED = "x\n::stop-commands::x"
PROPERTY = "q,file=src/main.py,line=1::"
BIDI = "b\u202eevil\u0085"


def _terminal_cases() -> list[Case]:
    nodes = {INJECTED: HUB["a"], PROPERTY: HUB["b"], BIDI: HUB["c"], "d": HUB["d"]}
    data = network(nodes, [(INJECTED, PROPERTY), (INJECTED, BIDI), (INJECTED, "d")])
    net = "{dir}/net.graphml"
    tight = ["--r-it", "15", "--r-is", "3.5"]
    return [Case(f"hostile-ids-{fmt}", "terminal", {"net.graphml": data}, ("certify", net, *tight, "--format", fmt), 1,
                 "stop-commands") for fmt in ("text", "github", "junit", "markdown")] + [
        Case("hostile-ids-size", "terminal", {"net.graphml": data}, ("size", net, "--no-report", "--r-aw", "250"), 1, "stop-commands"),
        Case("hostile-ids-errors", "terminal", {"net.graphml": network({**nodes, "e": ("NaN", 0)}, [(INJECTED, PROPERTY), (BIDI, "e")])},
             ("certify", net, "-q", *RADII), 2, "not a finite number"),
    ]


def cases() -> list[Case]:
    """Every case of the corpus, in families."""
    return (_graphml_cases() + _limit_cases() + _config_cases() + _flag_cases() + _scheduler_cases() + _output_cases()
            + _stdout_cases() + _prepare_cases() + _terminal_cases())


def write_case(case: Case, folder: Path) -> tuple[str, ...]:
    """Write the case's files into ``folder``; returns its command line with ``{dir}`` filled in."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, content in case.files.items():
        if isinstance(content, bytes):
            (folder / name).write_bytes(content)
    for name, content in case.files.items():
        if isinstance(content, tuple):
            kind, target = content
            (folder / name).symlink_to(target) if kind == "symlink" else os.link(folder / target, folder / name)
    return tuple(a.replace("{dir}", str(folder)) for a in case.args)


def main(out: str) -> None:
    root = Path(out)
    for case in cases():
        folder = root / case.family / case.name
        args = write_case(case, folder)
        (folder / "case.json").write_text(json.dumps({"args": ["skydesign", *args], "exit": case.exit, "message": case.message,
                                                      "env": case.env}, indent=2) + "\n")
    print(f"{len(cases())} cases written under {root}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "hostile-corpus")
