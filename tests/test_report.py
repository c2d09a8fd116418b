"""The HTML report: self-contained, escaped, numbers equal to the JSON result, and it works
in a real browser (Debian's chromium driven by Playwright; skipped with a reason where absent)."""

from __future__ import annotations

import json
import os
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path
from types import SimpleNamespace

import networkx as nx
import numpy as np
import pytest

from skydesign.certify import certify
from skydesign.network import build_network, from_arrays
from skydesign.params import Params
from skydesign.pipeline import regenerate_case_reports, simulation_run, size_json
from skydesign.report import (
    render_certificate_html,
    render_simulation_html,
    render_sizing_html,
    write_certificate_report,
    write_simulation_report,
    write_sizing_report,
)
from skydesign.report.page import OSM_ATTRIBUTION
from skydesign.report.render import json_for_script
from skydesign.sizing import size

EVIL = "<script>alert('x')</script>"
NOW = "2024-01-01T00:00:00Z"


# --------------------------------------------------------------------------- networks
def city(k: int = 3, spacing_m: float = 200.0, stub_m: float = 120.0, first_id: str = EVIL):
    """A k × k grid of hubs with an airport stub at both ends of each row; node 0 has a hostile id."""
    xy = [(i * spacing_m, j * spacing_m) for i in range(k) for j in range(k)]
    edges = []
    for i in range(k):
        for j in range(k):
            a = i * k + j
            if i + 1 < k:
                edges.append((a, a + k))
            if j + 1 < k:
                edges.append((a, a + 1))
    for j in range(k):
        xy.append((-stub_m, j * spacing_m))
        edges.append((len(xy) - 1, j))
        xy.append(((k - 1) * spacing_m + stub_m, j * spacing_m))
        edges.append((len(xy) - 1, (k - 1) * k + j))
    ids = [first_id] + [f"n{i}" for i in range(1, len(xy))]
    return from_arrays(np.array(xy), np.array(edges), node_ids=ids)


def grid(k: int, spacing_m: float = 200.0):
    xy = [(i * spacing_m, j * spacing_m) for i in range(k) for j in range(k)]
    edges = [(i * k + j, i * k + j + 1) for i in range(k) for j in range(k - 1)]
    edges += [(i * k + j, (i + 1) * k + j) for i in range(k - 1) for j in range(k)]
    return from_arrays(np.array(xy), np.array(edges))


@pytest.fixture(scope="module")
def feasible():
    return size(city(), Params())


@pytest.fixture(scope="module")
def infeasible():
    result = size(city(spacing_m=40.0, stub_m=30.0), Params())
    assert not result.feasible
    return result


def fake_simulation(design, n_uavs: int = 5, samples: int = 40):
    """A stand-in with the shape of `skydesign.simulate.SimulationResult` (no simulation run)."""
    t = np.linspace(0.0, 20.0, 4 * samples)
    st = t[::4]
    net = design.network
    a, b = net.xyz[net.edges[0], :2]
    frac = np.clip((st[:, None] - np.arange(n_uavs)[None, :]) / 15.0, 0, 1)
    pos = a + (b - a) * frac[..., None]
    pos = np.concatenate([pos, np.zeros((samples, n_uavs, 1))], axis=2).astype(np.float32)
    modes = np.where(frac < 1, 1, 4).astype(np.int8)
    pos[frac >= 1] = np.nan
    sep = 5.0 + np.sin(t)
    metrics = {"status": "pass", "uavs": n_uavs, "completed": n_uavs, "duration_s": 20.0,
               "min_separation_m": float(sep.min()), "min_separation_cross_m": None, "collisions": 0,
               "containment_violations": 0, "throughput_per_min": 15.0, "mean_travel_time_s": 15.0,
               "steps": len(t), "wall_s": 0.1, "collision_distance_m": 2.0}
    series = {"t_s": t, "min_separation_m": sep, "min_separation_cross_m": np.full(len(t), np.nan),
              "in_flight": np.full(len(t), n_uavs), "sample_t_s": st, "sample_min_separation_m": sep[::4],
              "modes": modes, "mode_names": ("waiting", "highway", "transit", "rotary", "arrived", "waypoint"),
              "positions": pos}
    traffic = {"arrive_s": 15.0 + np.arange(n_uavs, dtype=float)}
    return SimpleNamespace(metrics=metrics, series=series, traffic=traffic, settings={})


# --------------------------------------------------------------------------- reading a page
class _Keys(HTMLParser):
    """Text of every element with a data-key attribute, and the CSP meta tag."""

    def __init__(self):
        super().__init__()
        self.keys: dict = {}
        self.csp = None
        self.stack: list = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "meta" and a.get("http-equiv") == "Content-Security-Policy":
            self.csp = a.get("content")
        if tag in ("meta", "br", "input", "img", "link"):
            return
        self.stack.append(a.get("data-key"))
        if a.get("data-key"):
            self.keys[a["data-key"]] = ""

    def handle_endtag(self, tag):
        if tag in ("meta", "br", "input", "img", "link"):
            return
        if self.stack:
            self.stack.pop()

    def handle_data(self, data):
        for key in self.stack:
            if key:
                self.keys[key] += data


def page_keys(html: str) -> _Keys:
    p = _Keys()
    p.feed(html)
    return p


def assert_self_contained(html: str) -> None:
    lowered = html.lower()
    assert "<link" not in lowered and "@import" not in lowered and "url(" not in lowered
    assert not re.search(r"""\b(src|href|action)\s*=\s*["']?\s*(https?:|//)""", lowered)
    assert not re.search(r"<script[^>]*\bsrc=", lowered)
    assert "fetch(" not in html and "XMLHttpRequest" not in html and "WebSocket" not in html


# --------------------------------------------------------------------------- the page as text
def test_sizing_report_is_self_contained_with_csp(feasible):
    html = render_sizing_html(feasible, now=NOW)
    assert_self_contained(html)
    csp = page_keys(html).csp
    assert csp and "default-src 'none'" in csp and "script-src 'sha256-" in csp
    assert "unsafe-eval" not in csp and "connect-src" not in csp


def test_size_and_its_report_load_neither_the_sweep_nor_the_simulator_nor_prepare_steps():
    # skydesign.sweep imports the simulator, and skydesign.prepare's steps scipy's sparse graphs
    # (0.15 s each of a `size --report` process that runs none of them); what the outputs need of
    # them (the sweep report, prepare.places) is still there when asked for
    import subprocess
    import sys

    code = ("import sys, skydesign.pipeline, skydesign.cli, skydesign.report as r\n"
            "print(sorted(m for m in sys.modules if m.startswith(('skydesign.sweep', 'skydesign.simulate', 'scipy',\n"
            "                                                     'skydesign.prepare.'))))\n"
            "print(callable(r.render_sweep_html), callable(r.write_sweep_report))\n"
            "from skydesign.report import write_sweep_report\n"
            "from skydesign.prepare import prepare, snap_points_to_airways\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.splitlines() == ["['skydesign.prepare.places']", "True True"]


def test_untrusted_node_id_is_escaped(feasible):
    html = render_sizing_html(feasible, now=NOW)
    assert EVIL not in html
    assert "&lt;script&gt;alert(&#39;x&#39;)&lt;/script&gt;" in html
    # in the inline data the id cannot close the script element either
    data = html[html.index('id="skd-data">'):]
    data = data[: data.index("</script>")]
    assert "<" not in data[len('id="skd-data">'):]
    assert "\\u003cscript\\u003e" in data


def test_json_for_script_escapes_closing_tags():
    text = str(json_for_script({"id": "</script><!--", "amp": "&"}))
    assert "</" not in text and "<!--" not in text and "&" not in text
    assert json.loads(text) == {"id": "</script><!--", "amp": "&"}


def test_sizing_numbers_match_json(feasible):
    html = render_sizing_html(feasible, now=NOW)
    data = size_json(feasible)
    keys = page_keys(html).keys
    assert keys["status"] == data["status"] == "feasible"
    assert int(keys["violations"]) == len(data["violations"]) == 0
    assert int(keys["nodes"]) == data["input"]["nodes"] and int(keys["airways"]) == data["input"]["airways"]
    assert float(keys["max-r_IT"]) == pytest.approx(max(n["r_IT"] for n in data["nodes"]), abs=5e-4)
    for name, value in data["parameters"].items():
        assert float(keys[f"param-{name}"]) == pytest.approx(value)
    assert keys["version"] == data["tool"]["version"]
    assert keys["generated-at"] == NOW
    assert keys["sentence"].startswith("Feasible")


def test_every_intersection_is_a_row_worst_first(feasible):
    html = render_sizing_html(feasible, now=NOW)
    body = html[html.index('id="nodes-table"'):]
    body = body[: body.index("</table>")]
    assert body.count("<tr data-f=") == feasible.design.network.n_nodes
    slack = [float(s) for s in re.findall(r"<td>(-?\d+\.\d+)</td></tr>", body)]
    assert slack == sorted(slack)


def test_infeasible_report_lists_violations_worst_first(infeasible):
    html = render_sizing_html(infeasible, now=NOW)
    data = size_json(infeasible)
    keys = page_keys(html).keys
    assert keys["status"] == "infeasible"
    assert int(keys["violations"]) == len(data["violations"]) > 0
    table = html[html.index('id="violations-table"'):]
    table = table[: table.index("</table>")]
    assert table.count("<tr data-f=") == len(data["violations"])
    worst = data["violations"][0]
    assert f"{worst['required']:.3f}" in table.split("</tr>")[1]
    assert keys["sentence"].startswith("Infeasible") and worst["label"].split("[")[0] in keys["sentence"]


def test_templates_compile_once_and_a_cache_that_cannot_be_kept_is_no_error(infeasible, tmp_path, monkeypatch):
    """The compiled template is kept in Jinja2's private folder of the temporary directory and loaded from
    there by the next report, which is the same page; with no such folder, or one that cannot be written,
    the template is compiled each time and the report is still written."""
    import tempfile

    from jinja2 import FileSystemBytecodeCache

    from skydesign.report import page

    cert = certify(infeasible.design, "both")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    first = render_certificate_html(cert, now=NOW)
    kept = list((tmp_path / f"_jinja2-cache-{os.getuid()}").glob("__jinja2_*.cache"))
    assert len(kept) == 1 and kept[0].stat().st_size > 0
    assert render_certificate_html(cert, now=NOW) == first
    (tmp_path / "not-a-folder").write_text("")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "not-a-folder"))
    assert page.environment().bytecode_cache is None
    assert render_certificate_html(cert, now=NOW) == first
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "elsewhere"))
    (tmp_path / "elsewhere").mkdir()

    def full_disk(self, bucket):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(FileSystemBytecodeCache, "dump_bytecode", full_disk)
    assert render_certificate_html(cert, now=NOW) == first


def test_certificate_report_shows_exact_and_paper(infeasible):
    cert = certify(infeasible.design, "both")
    html = render_certificate_html(cert, now=NOW)
    keys = page_keys(html).keys
    assert keys["status"] == cert.status
    assert int(keys["violations"]) == len(cert.violations)
    assert keys["paper-status"] == ("certified" if cert.paper_certified else "not_certified")
    assert float(keys["min-clearance"]) == pytest.approx(cert.min_clearance_m, abs=5e-4)
    assert_self_contained(html)


def test_osm_attribution_only_for_openstreetmap_input():
    G = nx.Graph(created_with="OSMnx 1.9.1", crs=None)
    G.graph.pop("crs")
    for i, (x, y) in enumerate([(0, 0), (300, 0), (600, 0), (300, 300)]):
        G.add_node(str(i), x=float(x), y=float(y), osmid=1000 + i)
    G.add_edges_from([("0", "1"), ("1", "2"), ("1", "3")])
    osm = render_sizing_html(size(build_network(G), Params()), now=NOW)
    assert OSM_ATTRIBUTION in osm and page_keys(osm).keys["attribution"] == OSM_ATTRIBUTION
    plain = render_sizing_html(size(city(first_id="a"), Params()), now=NOW)
    assert OSM_ATTRIBUTION not in plain


def test_simulation_section_present_only_with_a_result(feasible):
    assert 'id="simulation"' not in render_sizing_html(feasible, now=NOW)
    sim = fake_simulation(feasible.design)
    html = render_sizing_html(feasible, simulation=sim, now=NOW)
    keys = page_keys(html).keys
    assert keys["sim-status"] == "pass" and keys["sim-sentence"].startswith("Every simulation check held")
    assert int(keys["sim-uavs"]) == 5
    assert "r_a = 3 m" in html  # the r_a line of the separation chart
    assert 'id="play"' in html and 'id="scrub"' in html
    assert_self_contained(html)


def test_simulation_report(feasible):
    html = render_simulation_html(simulation_run(feasible.design, fake_simulation(feasible.design)), now=NOW)
    assert page_keys(html).keys["status"] == "pass"


def test_writers_write_the_rendered_page(tmp_path, feasible, infeasible):
    write_sizing_report(tmp_path / "a" / "s.html", feasible, simulation=None)
    write_certificate_report(tmp_path / "c.html", certify(infeasible.design, "paper"))
    write_simulation_report(tmp_path / "sim.html", simulation_run(feasible.design, fake_simulation(feasible.design)))
    for name in ("a/s.html", "c.html", "sim.html"):
        text = (tmp_path / name).read_text(encoding="utf-8")
        assert text.startswith("<!DOCTYPE html>") and text.rstrip().endswith("</html>")
    assert not list(tmp_path.rglob("*.tmp"))


def test_large_grid_report_stays_small():
    net = grid(23)  # 1012 airways
    assert net.n_airways > 1000
    html = render_sizing_html(size(net, Params()), now=NOW)
    assert len(html.encode("utf-8")) < 3_000_000


def test_regenerate_case_reports(tmp_path):
    cases = tmp_path / "cases"
    cases.mkdir()
    G = nx.Graph()
    for i, (x, y) in enumerate([(0, 0), (300, 0), (600, 0), (300, 300)]):
        G.add_node(str(i), x=float(x), y=float(y))
    G.add_edges_from([("0", "1"), ("1", "2"), ("1", "3")])
    nx.write_graphml(G, cases / "tee.graphml")
    out = regenerate_case_reports(cases, tmp_path / "reports", simulate=False)
    assert [p.name for p in out] == ["tee.html"]
    assert page_keys(out[0].read_text(encoding="utf-8")).keys["status"] == "feasible"


# --------------------------------------------------------------------------- in a real browser
CHROMIUM = os.environ.get("SKYDESIGN_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _no_browser(reason: str):
    """Skip, or fail where CI demands the browser tests (SKYDESIGN_REQUIRE_BROWSER=1)."""
    if os.environ.get("SKYDESIGN_REQUIRE_BROWSER") == "1":
        pytest.fail(reason + " and SKYDESIGN_REQUIRE_BROWSER=1")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def browser():
    try:
        from playwright import sync_api
    except ImportError:
        _no_browser("playwright is not installed (pip install playwright; no 'playwright install' needed)")
    if not (Path(CHROMIUM).exists() or shutil.which(CHROMIUM)):
        _no_browser(f"no Chromium at {CHROMIUM} (apt-get install chromium, or set SKYDESIGN_CHROMIUM)")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


def open_report(browser, path: Path):
    """Open a report; returns (page, console errors, requests other than the file itself)."""
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    page.set_default_timeout(5000)
    errors, outside = [], []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    url = path.resolve().as_uri()
    page.on("request", lambda r: outside.append(r.url) if r.url != url else None)
    page.goto(url)
    page.wait_for_load_state("load")
    return page, errors, outside


def map_ink(page) -> int:
    """Pixels of the map canvas that differ from its background."""
    return page.evaluate("""() => {
        const c = document.getElementById('map'), g = c.getContext('2d');
        const d = g.getImageData(0, 0, c.width, c.height).data; let n = 0;
        for (let i = 0; i < d.length; i += 4) if (d[i] < 240 || d[i+1] < 240 || d[i+2] < 240) n++;
        return n; }""")


def test_browser_sizing_report(browser, tmp_path, infeasible):
    path = tmp_path / "report.html"
    write_sizing_report(path, infeasible, simulation=fake_simulation(infeasible.design))
    data = size_json(infeasible)
    page, errors, outside = open_report(browser, path)
    try:
        assert page.locator("[data-key=status]").inner_text().strip().lower() == data["status"]
        assert int(page.locator("[data-key=violations]").inner_text()) == len(data["violations"])
        assert float(page.locator("[data-key=max-r_IT]").inner_text()) == pytest.approx(
            max(n["r_IT"] for n in data["nodes"]), abs=5e-4)
        assert page.locator("#violations-table tbody tr").count() == len(data["violations"])
        assert page.locator("#nodes-table tbody tr").count() == data["input"]["nodes"]
        assert map_ink(page) > 1000
        # the hostile node id is text, not markup: no alert, and it reads back verbatim
        assert EVIL in page.locator("#nodes-table").inner_text()
        # sorting by a header reorders the rows
        page.locator("#nodes-table thead th", has_text="r_IT (m)").first.click()
        first = page.locator("#nodes-table tbody tr").first.inner_text()
        page.locator("#nodes-table thead th", has_text="r_IT (m)").first.click()
        assert page.locator("#nodes-table tbody tr").first.inner_text() != first
        # a violation row takes the map there; zoom, colour mode and replay run without errors
        page.locator("#violations-table tbody tr").first.click()
        page.locator("input[name=colour][value=status]").check()
        page.locator("#zoom-out").click()
        page.locator("#play").click()
        page.wait_for_timeout(300)
        page.locator("#play").click()
        page.locator("#scrub").fill("20")
        page.mouse.move(400, 500)
        page.mouse.wheel(0, -300)
        assert map_ink(page) > 1000
        assert not errors, errors
        assert not outside, outside
    finally:
        page.close()


def test_browser_certificate_report(browser, tmp_path, feasible):
    path = tmp_path / "cert.html"
    cert = certify(feasible.design, "both")
    write_certificate_report(path, cert)
    page, errors, outside = open_report(browser, path)
    try:
        assert page.locator("[data-key=status]").inner_text().strip().lower() == cert.status
        if cert.min_clearance_m is None:
            assert float(page.locator("[data-key=clearance-cutoff]").inner_text()) == pytest.approx(cert.clearance_cutoff_m, abs=5e-4)
        else:
            assert float(page.locator("[data-key=min-clearance]").inner_text()) == pytest.approx(cert.min_clearance_m, abs=5e-4)
        assert map_ink(page) > 1000
        assert not errors, errors
        assert not outside, outside
    finally:
        page.close()


def test_exact_sizing_report_puts_paper_and_exact_radii_side_by_side():
    result = size(city(), Params(), method="exact")
    html = render_sizing_html(result, now=NOW)
    data = size_json(result)
    assert 'id="comparison"' in html and "paper r_IT (m)" in html
    assert float(page_keys(html).keys["max-r_IT"]) == pytest.approx(max(n["r_IT"] for n in data["nodes"]), abs=5e-4)
    table = html[html.index('id="comparison"'):]
    assert f"{max(n['paper_r_IT'] for n in data['nodes']):.3f}" in table[: table.index("</table>")]


def test_report_of_a_real_simulation(feasible):
    simulate_mod = pytest.importorskip("skydesign.simulate", reason="the simulator is not installed")
    sim = simulate_mod.simulate(feasible.design, simulate_mod.SwarmSettings(uavs=3, seed=1))
    html = render_sizing_html(feasible, simulation=sim, now=NOW)
    keys = page_keys(html).keys
    assert keys["sim-status"] == sim.metrics["status"]
    assert int(keys["sim-completed"]) == sim.metrics["completed"]
    assert float(keys["sim-min_separation_m"]) == pytest.approx(sim.metrics["min_separation_m"], rel=1e-3)
    assert 'id="play"' in html and "minimum separation" in html


# --------------------------------------------------------------------------- reports that scale
LONG = "Mannerheimintie-between-Kaivokatu-and-Postikatu-" * 2  # an id with no place to break


@pytest.fixture(scope="module")
def crowded():
    """An 8 x 8 grid of 40 m blocks, too short for two intersections: well over a page of violations."""
    net = city(k=8, spacing_m=40.0, stub_m=30.0, first_id=LONG + "0")
    result = size(net, Params())
    assert not result.feasible and len(result.violations) > 100
    return result


def visible_rows(page, table: str) -> int:
    return page.evaluate(f"() => Array.from(document.querySelectorAll('#{table} tbody tr')).filter(r => !r.hidden).length")


def test_browser_long_tables_show_one_page_at_a_time(browser, tmp_path, crowded):
    path = tmp_path / "crowded.html"
    write_sizing_report(path, crowded)
    n = len(crowded.violations)
    context = browser.new_context(java_script_enabled=False, viewport={"width": 1280, "height": 900})
    plain = context.new_page()
    plain.goto(path.resolve().as_uri())
    unpaged_px = plain.evaluate("document.getElementById('violations-table').offsetHeight")
    context.close()
    page, errors, outside = open_report(browser, path)
    try:
        assert visible_rows(page, "violations-table") == 25 and page.locator("#violations-table tbody tr").count() == n
        pager = page.locator("#violations .pager")
        assert pager.locator(".info").inner_text() == f"rows 1–25 of {n} · page 1 of {-(-n // 25)}"
        first_rows = page.locator("#violations-table tbody tr:not([hidden])").first.inner_text()
        pager.locator("button[title='next page']").click()
        assert page.locator("#violations-table tbody tr:not([hidden]) td").first.inner_text() == "26"
        # a filter finds the rows holding a text, on every page
        label = crowded.violations[-1].label
        place = label[label.index("[") + 1:-1]
        pager.locator("input[type=search]").fill(place)
        matching = [v for v in crowded.violations if place in f"{v.label} {v.message} {v.fix}"]
        assert visible_rows(page, "violations-table") == min(25, len(matching)) >= 1
        pager.locator("input[type=search]").fill("")
        page.locator("#violations-table thead th", has_text="short by").click()  # sorting goes back to page 1
        assert visible_rows(page, "violations-table") == 25
        assert page.locator("#violations-table tbody tr:not([hidden])").first.inner_text() != first_rows
        paged_px = page.evaluate("document.getElementById('violations-table').offsetHeight")
        assert paged_px < unpaged_px / 3, (paged_px, unpaged_px)  # 25 of over 100 rows
        assert not errors, errors
        assert not outside, outside
    finally:
        page.close()


@pytest.fixture(scope="module")
def every_report(tmp_path_factory, crowded, feasible):
    """One report of each kind, each with a long id or file name (`LONG`): sizing and certificate
    (the crowded grid), a feasible sizing with its simulation (the settings tables beside the chart),
    design (the OSMnx street fixture) and sweep (a T, 2 levels x 2 flight modes x 2 hub modes)."""
    from skydesign.plan.design import design_network
    from skydesign.report import write_sweep_report
    from skydesign.report.design import write_design_report
    from skydesign.sweep import SweepSpec, run_sweep

    folder = tmp_path_factory.mktemp("every-report")
    paths = {kind: folder / f"{kind}.html" for kind in ("sizing", "simulated", "certificate", "design", "sweep")}
    write_sizing_report(paths["sizing"], crowded)
    from skydesign.simulate import SwarmSettings, simulate

    write_sizing_report(paths["simulated"], feasible, simulation=simulate(feasible.design, SwarmSettings(uavs=3, seed=1)))
    write_certificate_report(paths["certificate"], certify(crowded.design, "both"))
    streets = folder / f"{LONG}.graphml"
    shutil.copy(Path(__file__).parent / "fixtures" / "streets_osmnx_utm.graphml", streets)
    write_design_report(paths["design"], design_network(str(streets), tradeoff=True))
    tee = folder / f"{LONG}-tee.graphml"
    nx.write_graphml(nx.Graph([("h", k) for k in "abc"]), tee)
    G = nx.read_graphml(tee)
    for n, (x, y) in {"h": (0, 0), "a": (60, 0), "b": (0, 60), "c": (-60, 0)}.items():
        G.nodes[n].update(x=float(x), y=float(y))
    nx.write_graphml(G, tee)
    spec = SweepSpec(network=str(tee), uavs=(2, 4), seeds=(0,), modes=("highway", "waypoint"), hubs=("rotary", "direct"),
                     duration_s=20)
    write_sweep_report(paths["sweep"], run_sweep(size(build_network(G), Params()).design, spec, workers=1))
    return paths


@pytest.mark.parametrize("width", [1280, 1024, 800])
@pytest.mark.parametrize("kind", ["sizing", "simulated", "certificate", "design", "sweep"])
def test_browser_every_table_of_every_report_fits_the_page(browser, every_report, kind, width):
    """With every <details> open, no table is wider than the box it is in (which would scroll sideways
    or cover what is beside it) or reaches past the page's right edge, and the page does not scroll
    sideways."""
    page = browser.new_page(viewport={"width": width, "height": 900})
    try:
        page.goto(every_report[kind].resolve().as_uri())
        opened = page.evaluate("() => { const d = document.querySelectorAll('details'); d.forEach(x => x.open = true); return d.length; }")
        tables = page.evaluate("() => document.querySelectorAll('table').length")
        assert tables >= {"sizing": 5, "simulated": 6, "certificate": 5, "design": 3, "sweep": 2}[kind] and opened >= (kind != "design")
        if kind == "sizing":
            assert LONG in page.locator("#causes-table").inner_text() or LONG in page.locator("#violations-table").inner_text()
        wide = page.evaluate("""() => Array.from(document.querySelectorAll('table')).filter(t =>
            t.getBoundingClientRect().width > t.parentElement.clientWidth + 1 || t.parentElement.scrollWidth > t.parentElement.clientWidth + 1 ||
            t.getBoundingClientRect().right > document.documentElement.clientWidth + 1).map(t => t.id || t.className || 'table')""")
        assert wide == []
        assert page.evaluate("document.documentElement.scrollWidth") <= width
    finally:
        page.close()


def test_sweep_runs_table_lists_shared_columns_once_and_the_rest_per_run(every_report):
    """The runs table holds the columns that tell runs apart; a column with one value in every run is
    listed once above it; every other column is in each run's details row: each value of every run
    is on the page once."""
    from skydesign.report.sweep import RUN_TABLE_COLUMNS
    from skydesign.sweep.spec import columns

    html = every_report["sweep"].read_text(encoding="utf-8")
    runs = html[html.index('id="runs-section"'):]
    head = runs[runs.index("<thead>"):runs.index("</thead>")]
    table = [re.sub(r"<[^>]+>", "", th) for th in re.findall(r"<th>(.*?)</th>", head)]
    shared = re.findall(r"<dt>(.*?)</dt>", runs[runs.index('id="runs-shared"'):runs.index("</dl>")])
    shared = [re.sub(r"<[^>]+>", "", c) for c in shared]
    details = runs[runs.index('class="more'):]
    per_run = [re.sub(r"<[^>]+>", "", c) for c in re.findall(r"<dt>(.*?)</dt>", details[:details.index("</dl>")])]
    names = [c for c, _ in columns()]
    assert sorted(table + shared + per_run) == sorted(names) and len(set(table + shared + per_run)) == len(names)
    assert table[0] == "run" and set(table) <= set(RUN_TABLE_COLUMNS) and {"mode", "hub", "level"} <= set(table)
    assert {"network", "dt_s", "level_kind", "r_a_m"} <= set(shared) and "seed" in shared  # one seed in this sweep
    assert runs.count('<tr class="more') == 8 and len(table) <= 12


def test_browser_a_violation_opens_a_view_with_its_context(browser, tmp_path, crowded):
    path = tmp_path / "crowded.html"
    write_sizing_report(path, crowded)
    page, errors, _ = open_report(browser, path)
    try:
        rows = page.locator("#violations-table tbody tr")
        rows.nth(0).click()
        page.wait_for_timeout(200)
        panel = page.locator("#focus-panel")
        worst = crowded.violations[0]
        assert panel.is_visible() and panel.locator("h3").inner_text() == worst.label[worst.label.index("[") + 1:-1]
        assert worst.fix in panel.inner_text() and worst.message in panel.inner_text()
        assert f"row 1 of {len(crowded.violations)}" in panel.inner_text()
        x, y, rad = map(float, rows.nth(0).get_attribute("data-f").split(","))
        cx, cy, k = map(float, page.locator("#map").get_attribute("data-view").split(","))
        box = page.locator("#map").bounding_box()
        assert (cx, cy) == (pytest.approx(x, abs=1e-3), pytest.approx(y, abs=1e-3))
        # the place fills a third of the view: its neighbours are in sight around it
        assert 2 * rad * k == pytest.approx(min(box["width"], box["height"]) / 1.7, rel=1e-3)
        panel.locator("button.next").click()
        second = crowded.violations[1].label
        assert panel.locator("h3").inner_text() == second[second.index("[") + 1:-1]
        assert "current" in (rows.nth(1).get_attribute("class") or "")
        page.keyboard.press("Escape")
        assert not panel.is_visible()
        assert not errors, errors
    finally:
        page.close()


def test_a_violation_is_framed_by_its_elements_and_a_bounded_radius():
    """A click on a row centres the map on the middle of the violation's elements, with their largest
    radius round them (up to twice their half extent, at least 4 r_a): by hand on one airway."""
    from types import SimpleNamespace

    from skydesign.report.mapdata import focus_of

    net = from_arrays([(0.0, 0.0), (300.0, 0.0), (300.0, 40.0)], [(0, 1), (1, 2)])
    design = SimpleNamespace(network=net, r_IT=np.array([12.0, 30.0, 1e7]), w=np.array([9.0, 9.0]), params=Params(r_a=3.0))
    assert focus_of([0], [0], design) == (150.0, 0.0, 150.0 + 12.0)  # half extent 150, radii 12 and w = 9
    assert focus_of([2], [1], design) == (300.0, 20.0, 20.0 + 60.0)  # 1e7 m bounded by 20 r_a (> 2 x 20 m)
    assert focus_of([1], [], design) == (300.0, 0.0, 30.0)
    assert focus_of([], [], design) is None


def test_map_fits_the_network_not_its_largest_circle():
    from dataclasses import replace

    from skydesign.report import mapdata

    result = size(city(k=4), Params())
    r_IT = result.design.r_IT.copy()
    r_IT[3] = 1e7  # one absurd radius (a degenerate fork)
    design = replace(result.design, r_IT=r_IT)
    x0, y0, x1, y1 = design.network.bounds
    b = mapdata.map_data(design, result.binding_r_IT, result.binding_r_IS, [])["bounds"]
    extent = max(x1 - x0, y1 - y0)
    assert b[0] >= x0 - 0.25 * extent - 1e-6 and b[2] <= x1 + 0.25 * extent + 1e-6
    assert b[1] >= y0 - 0.25 * extent - 1e-6 and b[3] <= y1 + 0.25 * extent + 1e-6
    assert b[0] < x0 and b[3] > y1  # still room round the edge nodes


def test_report_shows_the_total_of_a_bounded_violation_list(crowded):
    cert = certify(crowded.design, "paper")
    listed = len(cert.violations)
    object.__setattr__(cert, "violations_total", listed + 1000)  # a result that lists the worst, counts the rest
    keys = page_keys(render_certificate_html(cert, now=NOW)).keys
    assert keys["violations"] == str(listed + 1000) and keys["violations-listed"] == str(listed)
    assert f"of {listed + 1000} are shown" in keys["violations-table-truncated"]
    sized = size(crowded.design.network, Params())
    object.__setattr__(sized.certificate, "violations_total", len(sized.violations) + 7)
    keys = page_keys(render_sizing_html(sized, now=NOW)).keys
    assert keys["violations"] == str(len(sized.violations) + 7) and keys["violations-listed"] == str(len(sized.violations))


def test_chart_labels_are_placed_apart():
    from skydesign.report import svg

    rng = np.random.default_rng(3)
    items = [(300 + rng.normal(0, 6), 150 + rng.normal(0, 6), f"max flux {k}: 31.5/min at 138/km") for k in range(6)]
    spots = svg.place_labels(items, (60, 20, 600, 300))
    boxes = [svg.label_box(x, y, text, anchor) for (x, y, anchor), (_, _, text) in zip(spots, items)]
    assert all(not svg._overlap(a, b) for i, a in enumerate(boxes) for b in boxes[i + 1:])
    assert all(b[0] >= 60 and b[2] <= 600 and b[1] >= 20 and b[3] <= 300 for b in boxes)


def test_browser_chart_labels_do_not_overlap_when_rendered(browser):
    from markupsafe import escape

    from skydesign.report.sweep import xy_chart

    series = [{"label": f"mode {k}", "colour": "#3b7dd8", "x": [10, 50, 100, 138], "y": [5, 20, 30, 31 + k / 10]} for k in range(4)]
    marks = [{"x": 138, "y": 31 + k / 10, "label": f"max flux {31 + k / 10:.3g}/min at 138/km", "colour": "#8a5cc2",
              "key": f"m{k}"} for k in range(4)]
    chart = xy_chart(series, "density", "flux", "flux vs density", hlines=[(31.2, "r_a = 31.2", "#d62839")], marks=marks)
    page = browser.new_page(viewport={"width": 700, "height": 400})
    try:
        page.set_content(f"<html><body style='margin:0'><div style='width:620px'>{chart}</div></body></html>")
        rects = page.evaluate("""() => Array.from(document.querySelectorAll('svg text')).filter(t => /max flux|r_a/.test(t.textContent))
            .map(t => { const r = t.getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]; })""")
        assert len(rects) == 5
        overlaps = [(a, b) for i, a in enumerate(rects) for b in rects[i + 1:]
                    if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]]
        assert overlaps == [], escape(str(overlaps))
    finally:
        page.close()
