#!/usr/bin/env python
"""Regenerate the example reports: size every cases/*.graphml and write reports/<stem>.html.

    python reports/regenerate.py [--cases cases] [--reports reports] [--no-simulate] [--method paper|exact]

Set SOURCE_DATE_EPOCH to stamp the reports with a fixed time (reproducible files).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from skydesign.errors import SkydesignError
from skydesign.pipeline import regenerate_case_reports

HERE = Path(__file__).resolve().parent


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=None, help="folder of *.graphml cases (default: the repository's cases/)")
    parser.add_argument("--reports", default=None, help="folder the reports are written to (default: this folder)")
    parser.add_argument("--no-simulate", action="store_true", help="skip the short simulation of feasible designs")
    parser.add_argument("--method", choices=["paper", "exact"], default="paper")
    args = parser.parse_args(argv)
    if args.cases is None and args.reports is None:
        os.chdir(HERE.parent)  # relative input paths in the reports: cases/<name>.graphml
        args.cases, args.reports = "cases", "reports"
    args.cases = args.cases or str(HERE.parent / "cases")
    args.reports = args.reports or str(HERE)
    try:
        written = regenerate_case_reports(args.cases, args.reports, simulate=not args.no_simulate,
                                          method=args.method, progress=print)
    except SkydesignError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not written:
        print(f"no *.graphml in {args.cases}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
