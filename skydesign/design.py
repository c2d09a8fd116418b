"""A concrete design: the network plus the parameters and every airway's strip and intersection's radius.

Certification judges a `Design`; sizing produces one; the simulator flies through one.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from skydesign.errors import InputError
from skydesign.network import Network
from skydesign.params import Params


@dataclass(frozen=True, eq=False)
class Design:
    """Radii of a network's volumes, metres.

    Attributes
    ----------
    network : the network.
    params : r_a, r_AW, h_AW, r_t, margin.
    r_IS : (m,) isolation-strip width of each airway.
    r_IT : (n,) radius of each intersection cylinder.
    h_IT : (n,) height of each intersection cylinder (centred on the node, ``h_IT >= h_AW``).
    r_AW : (m,) carriageway width of each airway (uniform ``params.r_AW`` unless capacity mode
        sized it per airway).
    """

    network: Network
    params: Params
    r_IS: np.ndarray
    r_IT: np.ndarray
    h_IT: np.ndarray
    r_AW: np.ndarray

    @cached_property
    def W(self) -> np.ndarray:
        """(m,) full airway width W_e = 2 r_AW + r_IS_e."""
        return 2.0 * self.r_AW + self.r_IS

    @cached_property
    def w(self) -> np.ndarray:
        """(m,) half-width w_e = r_AW + r_IS_e / 2."""
        return self.r_AW + self.r_IS / 2.0

    @cached_property
    def D(self) -> np.ndarray:
        """(m,) cross-section diagonal D_e = sqrt(h_AW**2 + W_e**2)."""
        return np.hypot(self.params.h_AW, self.W)

    @cached_property
    def reach(self) -> np.ndarray:
        """(m,) how far the airway's volume reaches horizontally from its centre line.

        ``w_e`` for a level airway; ``D_e / 2`` for a vertical connector (its cross-section, of
        unknown heading, lies in the disk of that radius round the axis).
        """
        return np.where(self.network.vertical, self.D / 2.0, self.w)


def design_from_network(
    network: Network,
    params: Params,
    r_IT: float | None = None,
    r_IS: float | None = None,
    h_IT: float | None = None,
) -> Design:
    """The design stored in the network file, with uniform values filling what the file lacks.

    Raises `InputError` naming every node or airway left without a value, and every intersection
    lower than the airways (``h_IT < h_AW``).
    """
    problems = []
    r_IT_arr = network.r_IT.copy()
    r_IS_arr = network.r_IS.copy()
    h_IT_arr = network.h_IT.copy()
    if r_IT is not None:
        r_IT_arr[np.isnan(r_IT_arr)] = r_IT
    if r_IS is not None:
        r_IS_arr[np.isnan(r_IS_arr)] = r_IS
    h_IT_arr[np.isnan(h_IT_arr)] = params.h_AW if h_IT is None else h_IT
    missing_nodes = np.flatnonzero(np.isnan(r_IT_arr))
    if len(missing_nodes):
        names = ", ".join(repr(network.node_ids[i]) for i in missing_nodes[:8])
        more = f" and {len(missing_nodes) - 8} more" if len(missing_nodes) > 8 else ""
        problems.append(
            f"{network.source}: {len(missing_nodes)} node(s) have no r_IT ({names}{more}): "
            "size the network first (skydesign size) or pass --r-it for a uniform radius"
        )
    missing_airways = np.flatnonzero(np.isnan(r_IS_arr))
    if len(missing_airways):
        names = ", ".join(network.airway_name(e) for e in missing_airways[:8])
        more = f" and {len(missing_airways) - 8} more" if len(missing_airways) > 8 else ""
        problems.append(
            f"{network.source}: {len(missing_airways)} airway(s) have no r_IS ({names}{more}): "
            "size the network first (skydesign size) or pass --r-is for a uniform strip width"
        )
    low = np.flatnonzero(h_IT_arr < params.h_AW)
    for i in low[:8]:
        problems.append(
            f"{network.source}: node {network.node_ids[i]!r} has h_IT = {h_IT_arr[i]:g} m, below h_AW = "
            f"{params.h_AW:g} m: an intersection must be at least as tall as its airways"
        )
    if problems:
        raise InputError(problems)
    return Design(
        network=network,
        params=params,
        r_IS=r_IS_arr,
        r_IT=r_IT_arr,
        h_IT=h_IT_arr,
        r_AW=np.full(network.n_airways, params.r_AW),
    )
