"""HTML reports: one self-contained page per sizing, certificate or simulation result.

``render_*_html`` return the page as a string (pure); ``write_*_report`` write it atomically.
"""

from skydesign.report.render import (
    render_certificate_html,
    render_simulation_html,
    render_sizing_html,
    write_certificate_report,
    write_simulation_report,
    write_sizing_report,
)
from skydesign.report.sweep import render_sweep_html, write_sweep_report

__all__ = [
    "render_certificate_html",
    "render_simulation_html",
    "render_sizing_html",
    "write_certificate_report",
    "write_simulation_report",
    "write_sizing_report",
    "render_sweep_html",
    "write_sweep_report",
]
