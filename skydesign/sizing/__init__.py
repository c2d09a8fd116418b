"""Sizing: the least strip widths and intersection radii that make a network safe, the widest
carriageway it hosts, and why no design exists when none does.

Modules along the data flow: `closed_form` (the componentwise-least design), `convex` (the same as a
cvxpy/Clarabel program), `exact` (radii from exact distances), `widest` (capacity mode),
`diagnosis` (what the city allows, by cause) and `result` (`size`, which runs them).
"""

from skydesign.sizing.closed_form import least_design, least_strips, node_radii
from skydesign.sizing.result import SIZING_METHODS, SizingResult, size
from skydesign.sizing.widest import Capacity, capacity

__all__ = [
    "SIZING_METHODS",
    "Capacity",
    "SizingResult",
    "capacity",
    "least_design",
    "least_strips",
    "node_radii",
    "size",
]
