"""How the HTML reports scale: page height, file size and tables wider than the page (figures, not tests).

    python benchmarks/report_scale.py [--airways 7000] [--spacing 40] [--out reports-scale] [--shots]

Builds an infeasible jittered grid city (blocks too short for two intersections, so every airway fails
C1 and many C2/C3), sizes it, writes its sizing report, and opens it in headless Chromium
(``/usr/bin/chromium`` through Playwright) at 1280, 1024 and 800 px: it prints the file size, the page
height, and every table wider than its box (with every ``<details>`` opened, as a reader may). With ``--shots`` it saves screenshots of the top, the
violations table, the causes table and the view after a click on the worst violation. The sweep report of
``cases/hub6x3.sweep.csv`` (rebuilt from the table) is measured the same way, with the overlaps of its
chart labels.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import networkx as nx

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_core import grid_city  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
MEASURE = """() => {
  const closed = Array.from(document.querySelectorAll('details')).filter(d => !d.open);
  closed.forEach(d => d.open = true);
  const page = document.documentElement.clientWidth;
  const wide = Array.from(document.querySelectorAll('table')).filter(t => {
    const box = t.parentElement;
    return t.getBoundingClientRect().right > page + 1 || t.getBoundingClientRect().width > box.clientWidth + 1 || box.scrollWidth > box.clientWidth + 1; })
    .map(t => `${t.id || t.className}: ${Math.round(t.scrollWidth)} px in ${t.parentElement.clientWidth} px`);
  const boxes = Array.from(document.querySelectorAll('svg.chart text')).map(t => [t, t.getBoundingClientRect()]);
  let overlaps = 0;
  for (let i = 0; i < boxes.length; i++) for (let j = i + 1; j < boxes.length; j++) {
    const a = boxes[i][1], b = boxes[j][1];
    if (a.width && b.width && a.left < b.right && b.left < a.right && a.top < b.bottom && b.top < a.bottom) overlaps++;
  }
  closed.forEach(d => d.open = false);
  return {height: document.documentElement.scrollHeight, wide, overlaps}; }"""


def sized_city(airways: int, spacing_m: float, folder: Path):
    from skydesign import pipeline

    path = folder / f"grid{airways}.graphml"
    nx.write_graphml(grid_city(airways, spacing_m=spacing_m, seed=1), path)
    net, params, _ = pipeline.load(path)
    t = time.perf_counter()
    result = pipeline.size(net, params)
    print(f"{path.name}: {net.n_airways} airways, {result.status}, {len(result.violations)} violations "
          f"(sized in {time.perf_counter() - t:.1f} s)")
    return result


def sweep_result(table: Path):
    """The SweepResult of a sweep table (the rows and columns as the CSV holds them, the design sized again)."""
    from skydesign import pipeline, sweep

    types = dict(sweep.columns())
    rows = []
    with open(table, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        for raw in reader:
            rows.append({k: (None if v == "" else types.get(k, str)(float(v)) if types.get(k) in (int, float) else v)
                         for k, v in raw.items()})
    network = table.parent / rows[0]["network"]
    net, params, _ = pipeline.load(network)
    spec = sweep.SweepSpec(network=str(network), uavs=tuple(sorted({int(r["uavs"]) for r in rows})),
                           seeds=tuple(sorted({int(r["seed"]) for r in rows})), modes=tuple(dict.fromkeys(r["mode"] for r in rows)),
                           hubs=tuple(dict.fromkeys(r["hub"] for r in rows)))
    return sweep.SweepResult(spec=spec, rows=tuple(rows), design=pipeline.size(net, params).design,
                             columns=tuple(reader.fieldnames or ()))


def measure(browser, path: Path, shots: Path | None, click: str | None = None) -> None:
    for width in (1280, 1024, 800):
        page = browser.new_page(viewport={"width": width, "height": 900})
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(path.resolve().as_uri())
        page.wait_for_load_state("load")
        m = page.evaluate(MEASURE)
        print(f"  {width} px wide: page {m['height']:,} px tall; tables wider than their box: {m['wide'] or 'none'}; "
              f"overlapping chart labels: {m['overlaps']}; script errors: {errors or 'none'}")
        if shots and width == 1280:
            page.screenshot(path=str(shots / f"{path.stem}-top.png"))
            for section in ("violations", "city-allows"):
                if page.locator(f"#{section}").count():
                    page.evaluate(f"document.getElementById('{section}').scrollIntoView()")
                    page.screenshot(path=str(shots / f"{path.stem}-{section}.png"))
            if click and page.locator(click).count():
                page.locator(click).first.click()
                page.wait_for_timeout(800)
                page.screenshot(path=str(shots / f"{path.stem}-clicked.png"))
        page.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--airways", type=int, default=7000)
    parser.add_argument("--spacing", type=float, default=40.0, help="block length (m); 40 m fails C1 at the paper's values")
    parser.add_argument("--out", default="reports-scale", help="folder for the networks, reports and screenshots")
    parser.add_argument("--shots", action="store_true", help="save screenshots")
    args = parser.parse_args(argv)
    from playwright.sync_api import sync_playwright

    from skydesign.report import write_sizing_report, write_sweep_report

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = sized_city(args.airways, args.spacing, out)
    report = out / f"grid{args.airways}.html"
    write_sizing_report(report, result)
    sweep_report = out / "hub6x3.sweep.html"
    write_sweep_report(sweep_report, sweep_result(HERE.parent / "cases" / "hub6x3.sweep.csv"))
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--headless", "--no-sandbox", "--disable-gpu"])
        for path, click in ((report, "#violations-table tbody tr"), (sweep_report, None)):
            print(f"{path}: {path.stat().st_size / 1e6:.2f} MB")
            measure(browser, path, out if args.shots else None, click)
        browser.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
