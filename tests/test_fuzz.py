"""Hostile input: the reader returns a network or raises InputError, never anything else.

A bounded fuzz of ``parse_graph`` + ``build_network`` over mutated GraphML (truncation, random bytes,
deep nesting, huge attribute values, wrong encodings, entity declarations, broken values), the CLI's
exit 2 with one-line messages on a few of them, and bounded time and memory for a gigantic file
and an XML bomb.
"""

from __future__ import annotations

import logging
import subprocess
import sys
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skydesign.errors import InputError
from skydesign.io import parse_graph
from skydesign.network import build_network

logging.getLogger("skydesign").setLevel(logging.ERROR)

NS = "http://graphml.graphdrawing.org/xmlns"
VALID = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    f'<graphml xmlns="{NS}">\n'
    '<key id="x" for="node" attr.name="x" attr.type="double"/>\n'
    '<key id="y" for="node" attr.name="y" attr.type="double"/>\n'
    '<key id="z" for="node" attr.name="z" attr.type="double"/>\n'
    '<key id="r" for="node" attr.name="r_IT" attr.type="double"/>\n'
    '<key id="s" for="edge" attr.name="r_IS" attr.type="string"/>\n'
    '<key id="c" for="graph" attr.name="crs" attr.type="string"/>\n'
    '<graph edgedefault="undirected">\n'
    '<node id="a"><data key="x">0</data><data key="y">0</data><data key="r">20</data></node>\n'
    '<node id="b"><data key="x">300</data><data key="y">0</data></node>\n'
    '<node id="c"><data key="x">0</data><data key="y">300</data><data key="z">0</data></node>\n'
    '<node id="d"><data key="x">-300</data><data key="y">20</data></node>\n'
    '<edge source="a" target="b"><data key="s">4.5</data></edge>\n'
    '<edge source="a" target="c"/>\n'
    '<edge source="a" target="d"/>\n'
    '</graph>\n</graphml>\n'
)

#: Fragments an attacker or a broken exporter puts into GraphML.
NASTY = [
    '<!DOCTYPE graphml [<!ENTITY e "x">]>', '<!ENTITY a SYSTEM "file:///etc/passwd">', "&e;", "&#0;", "&#xD800;",
    "<![CDATA[", "]]>", "<?pi x?>", "<!-- ", " -->", "<node", "</graph>", "<graph>", '<graph edgedefault="directed">',
    '<key id="x" for="node" attr.name="x" attr.type="int"/>', '<key id="x" for="edge" attr.name="x" attr.type="bogus"/>',
    '<data key="nokey">1</data>', '<data key="x">nan</data>', '<data key="x">1e400</data>', '<data key="x">-inf</data>',
    '<data key="x">0x1p3</data>', '<data key="x"></data>', '<data key="y">true</data>', '<edge source="a" target="a"/>',
    '<edge source="a"/>', '<edge target="zz"/>', '<edge source="a" target="ghost"/>', '<node id="a"/>', '<node/>',
    '<hyperedge><endpoint node="a"/></hyperedge>', '<port name="p"/>', '<node id="n"><graph id="g2"><node id="m"/></graph></node>',
    '<data key="c">EPSG:99999999</data>', '<data key="c">+proj=nonsense</data>', '<data key="c">EPSG:4326</data>',
    '<data key="c">EPSG:2263</data>', '<default>1</default>', "\x00", "\ufeff", "\u202e", "\udcff",
]


def _must_be_network_or_input_error(data) -> None:
    try:
        raw = parse_graph(data, source="fuzz.graphml")
        build_network(raw)
    except InputError as exc:
        assert exc.problems and all(isinstance(p, str) and p for p in exc.problems)


@st.composite
def mutated(draw):
    text = VALID
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["insert", "delete", "replace", "truncate", "duplicate"]))
        i = draw(st.integers(0, len(text)))
        if op == "insert":
            text = text[:i] + draw(st.one_of(st.sampled_from(NASTY), st.text(max_size=8))) + text[i:]
        elif op == "delete":
            text = text[:i] + text[i + draw(st.integers(1, 40)):]
        elif op == "replace":
            text = text[:i] + draw(st.sampled_from(NASTY)) + text[i + draw(st.integers(0, 20)):]
        elif op == "truncate":
            text = text[:i]
        else:
            j = draw(st.integers(i, len(text)))
            text = text[:j] + text[i:j] + text[j:]
    encoding = draw(st.sampled_from(["utf-8", "utf-16", "latin-1", "surrogate"]))
    if encoding == "surrogate":
        return text.encode("utf-8", "surrogatepass")
    return text.encode(encoding, "replace")


FUZZ = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large], database=None)


@settings(FUZZ, max_examples=250)
@given(data=mutated())
def test_fuzz_mutated_graphml_is_a_network_or_an_input_error(data):
    _must_be_network_or_input_error(data)


@settings(FUZZ, max_examples=100)
@given(data=st.binary(max_size=600))
def test_fuzz_random_bytes(data):
    _must_be_network_or_input_error(data)


@settings(FUZZ, max_examples=60)
@given(head=st.integers(0, len(VALID)), junk=st.binary(min_size=1, max_size=64))
def test_fuzz_valid_prefix_then_junk(head, junk):
    _must_be_network_or_input_error(VALID.encode()[:head] + junk)


@pytest.mark.parametrize(
    "text",
    [
        # deep nesting of elements (expat handles it; the reader must not recurse into it)
        f'<graphml xmlns="{NS}"><graph edgedefault="undirected">' + "<node id='n'><graph>" * 3000 + "</graph></node>" * 3000 + "</graph></graphml>",
        f'<graphml xmlns="{NS}">' + "<x>" * 100000 + "</x>" * 100000 + "</graphml>",
        # nested graphs inside nodes (networkx would recurse)
        VALID.replace('<node id="d">', '<node id="d"><graph edgedefault="undirected"><node id="e"/></graph>'),
        # a huge attribute value and a huge id
        VALID.replace('<data key="s">4.5</data>', '<data key="s">' + "9" * 2_000_000 + "</data>"),
        VALID.replace('id="b"', 'id="' + "b" * 1_000_000 + '"').replace('target="b"', 'target="' + "b" * 1_000_000 + '"'),
        # declared encodings that do not match the bytes
        VALID.replace('encoding="UTF-8"', 'encoding="UTF-16"'),
        VALID.replace('encoding="UTF-8"', 'encoding="no-such-codec"'),
        VALID.replace('encoding="UTF-8"', 'encoding="EBCDIC-US"'),
    ],
    ids=["nested-graphs-3000", "nested-elements-100k", "graph-in-node", "huge-value", "huge-id", "utf16-declared",
         "unknown-encoding", "ebcdic"],
)
def test_hostile_structures(text):
    t0 = time.perf_counter()
    _must_be_network_or_input_error(text.encode("utf-8"))
    assert time.perf_counter() - t0 < 5.0


def test_valid_file_still_reads():
    net = build_network(parse_graph(VALID))
    assert net.n_airways == 3 and net.r_IS[0] == 4.5


def _run(args, env=None, cwd=None):
    import os

    full_env = {k: v for k, v in os.environ.items() if k != "SKYDESIGN_MAX_INPUT_BYTES"}  # the default cap
    full_env.update(env or {})
    # the peak resident set of this process's own memory (VmHWM, reset at exec); ru_maxrss would also
    # count the pages of the pytest process it was forked from
    code = (
        "import runpy, sys\n"
        "sys.argv = ['skydesign'] + sys.argv[1:]\n"
        "try:\n"
        "    runpy.run_module('skydesign', run_name='__main__')\n"
        "finally:\n"
        "    hwm = [l.split()[1] for l in open('/proc/self/status') if l.startswith('VmHWM:')]\n"
        "    print('maxrss_kb', hwm[0], file=sys.stderr)\n"
    )
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True, env=full_env, cwd=cwd)
    return proc.returncode, proc.stdout, proc.stderr, time.perf_counter() - t0


def _errors(stderr):
    return [line for line in stderr.splitlines() if line.startswith("error:")]


@pytest.mark.parametrize(
    "name, content, message",
    [
        ("bomb.graphml", '<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol">'
         + "".join(f'<!ENTITY lol{i} "' + f"&lol{i - 1};" * 10 + '">' for i in range(1, 10)).replace("&lol0;", "&lol;")
         + f']><graphml xmlns="{NS}">&lol9;</graphml>', "DTD"),
        ("truncated.graphml", VALID[: len(VALID) // 2], "not well-formed XML"),
        ("utf16.graphml", VALID.replace('encoding="UTF-8"', 'encoding="UTF-16"').encode("utf-16"), None),
        ("utf16-declared-utf8.graphml", VALID.encode("utf-16"), "encoding specified in XML declaration is incorrect"),
        ("latin1-declared-utf8.graphml", VALID.replace("<graph ", "<graph name=\"Zürich\" ").encode("latin-1"), "not well-formed XML"),
    ],
)
def test_cli_exit_2_with_one_line_message(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    code, out, err, wall = _run(["certify", path, "--r-it", "30", "--r-is", "4"], cwd=tmp_path)
    if message is None:  # a UTF-16 file with a BOM is valid XML and a valid network
        assert code in (0, 1), err
        return
    assert code == 2, err
    errors = _errors(err)
    assert len(errors) == 1 and message in errors[0] and "Traceback" not in err
    assert wall < 30


def test_gigantic_file_is_refused_before_it_is_read(tmp_path):
    path = tmp_path / "huge.graphml"
    with open(path, "wb") as handle:  # a sparse 4 GiB file: refused by its size, never read
        handle.truncate(4 << 30)
    code, _, err, wall = _run(["certify", path], cwd=tmp_path)
    assert code == 2 and "over the 1024 MiB limit" in err and "SKYDESIGN_MAX_INPUT_BYTES" in err
    rss_mb = int(err.split("maxrss_kb")[-1].split()[0]) / 1024
    assert rss_mb < 400, rss_mb  # the interpreter and imports only
    # the cap is configurable: a 2 MB file over a 1 MB cap
    big = tmp_path / "big.graphml"
    big.write_bytes(VALID.encode() + b"<!--" + b"x" * 2_000_000 + b"-->")
    code, _, err, _ = _run(["certify", big], env={"SKYDESIGN_MAX_INPUT_BYTES": str(1 << 20)}, cwd=tmp_path)
    assert code == 2 and "over the 1 MiB limit" in err


def test_xml_bomb_is_refused_quickly_with_bounded_memory(tmp_path):
    bomb = '<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "' + "lol" * 10 + '">'
    bomb += "".join(f'<!ENTITY lol{i} "' + ("&lol;" if i == 1 else f"&lol{i - 1};") * 10 + '">' for i in range(1, 12))
    bomb += f']><graphml xmlns="{NS}"><graph>&lol11;</graph></graphml>'  # 10^11 expansions if expanded
    path = tmp_path / "bomb.graphml"
    path.write_text(bomb)
    code, _, err, wall = _run(["size", path, "--no-report", "-o", tmp_path / "o.graphml"], cwd=tmp_path)
    assert code == 2 and "DTD" in err and wall < 20
    assert int(err.split("maxrss_kb")[-1].split()[0]) / 1024 < 400
    assert not (tmp_path / "o.graphml").exists()
