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


def __getattr__(name: str):
    """The sweep report's functions, imported when first asked for: `skydesign.report.sweep` loads
    `skydesign.sweep` and with it the simulator, which the other reports do not need."""
    if name in ("render_sweep_html", "write_sweep_report"):
        from skydesign.report import sweep

        return getattr(sweep, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
