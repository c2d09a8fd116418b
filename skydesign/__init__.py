"""skydesign: design and verify sky highways for dense drone traffic.

After Q. Quan and M. Li, "Sky Highway Design for Dense Traffic".
"""

__version__ = "0.1.0"

from skydesign.design import Design, design_from_network
from skydesign.errors import InputError, SkydesignError, SolverFailure
from skydesign.network import Network, build_network, from_arrays, read_network
from skydesign.params import Params

__all__ = [
    "Design",
    "InputError",
    "Network",
    "Params",
    "SkydesignError",
    "SolverFailure",
    "build_network",
    "design_from_network",
    "from_arrays",
    "read_network",
]
