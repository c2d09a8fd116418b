"""skydesign: design and verify sky highways for dense drone traffic.

After Q. Quan and M. Li, "Sky Highway Design for Dense Traffic".

The names below are imported when first used (PEP 562), so that ``import skydesign`` and the
command line's start (``skydesign --help``) do not pay for numpy, networkx and pyproj before a
command needs them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

#: Each public name and the module that defines it.
_HOME = {
    "Design": "skydesign.design",
    "design_from_network": "skydesign.design",
    "InputError": "skydesign.errors",
    "SkydesignError": "skydesign.errors",
    "SolverFailure": "skydesign.errors",
    "Network": "skydesign.network",
    "build_network": "skydesign.network",
    "from_arrays": "skydesign.network",
    "read_network": "skydesign.network",
    "Params": "skydesign.params",
}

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

if TYPE_CHECKING:
    from skydesign.design import Design, design_from_network
    from skydesign.errors import InputError, SkydesignError, SolverFailure
    from skydesign.network import Network, build_network, from_arrays, read_network
    from skydesign.params import Params


def __getattr__(name: str):
    if name not in _HOME:
        raise AttributeError(f"module 'skydesign' has no attribute {name!r}")
    value = getattr(importlib.import_module(_HOME[name]), name)
    globals()[name] = value  # looked up once
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOME))
