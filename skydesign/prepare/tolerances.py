"""The distances that decide what prepare merges, straightens and clips, derived from the design
parameters (`default_tolerances`).

An airway shorter than two least intersections with ``r_a`` between them can never hold both (rule
C1), whatever the rest of the design, so prepare makes none from bends, and clips dead ends that
short (`least_lengths`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from skydesign.errors import InputError
from skydesign.params import Params
from skydesign.rules.paper import p3_required


#: Two points closer than this are one point (matches ``network.MIN_LENGTH_M``).
SAME_POINT_M = 1e-6


@dataclass(frozen=True)
class Tolerances:
    """The distances, metres, that decide what prepare merges, straightens and clips.

    Attributes
    ----------
    simplify_m : Douglas–Peucker tolerance: a bend is kept only where the street leaves the chord
        by more than this.
    consolidate_m : junction nodes closer than this are one intersection; a bend closer than this
        to a node of another street merges with it.
    merge_m : two edges between the same two intersections whose centre lines are within this
        Hausdorff distance are one airway; the two carriageways of one street within it are one.
    min_stub_m : dead-end branches shorter than this are clipped.
    min_airway_m : no airway shorter than this is made by splitting a street at its bends.
    """

    simplify_m: float
    consolidate_m: float
    merge_m: float
    min_stub_m: float
    min_airway_m: float

    def problems(self) -> list[str]:
        return [
            f"{name} = {value!r}: give a number of metres >= 0"
            for name, value in asdict(self).items()
            if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0)
        ]


@dataclass(frozen=True)
class LeastLengths:
    """Lengths every design with the given parameters needs, metres (paper method, least strips).

    Attributes
    ----------
    r_IT_m : the least intersection radius at a connection of a straight street (θ = π), from
        Proposition 3 with the least strip ``r_IS = r_a`` (P1, P4 at θ = π), and C4 (``r_t``):
        ``max(sqrt(w**2 + (A / 2)**2), r_t)``, ``w = r_AW + r_a / 2``, ``A = r_a + D``,
        ``D = sqrt(h_AW**2 + (2 r_AW + r_a)**2)``; every other angle needs more.
    airway_m : the shortest airway that can hold its two intersections, ``2 r_IT_m + r_a`` (C1).
    stub_m : the shortest dead end that can hold a junction's intersection and the termination's
        (``r_IT >= w``, rule T), ``r_IT_m + w + r_a`` (C1).
    apart_m : two airways whose centre lines are closer than ``r_a + D`` fail P2.
    """

    r_IT_m: float
    airway_m: float
    stub_m: float
    apart_m: float


def least_lengths(params: Params) -> LeastLengths:
    """The `LeastLengths` of ``params`` (the margins of strict inequalities left out)."""
    r_a = float(params.r_a)
    w = params.r_AW + r_a / 2.0
    D = math.hypot(params.h_AW, 2.0 * params.r_AW + r_a)
    r_IT = max(float(p3_required(r_a, w, w, D, D, 1.0)), float(params.r_t))
    return LeastLengths(r_IT_m=r_IT, airway_m=2.0 * r_IT + r_a, stub_m=r_IT + w + r_a, apart_m=r_a + D)


def default_tolerances(params: Params | None = None) -> Tolerances:
    """Tolerances derived from the design parameters (the paper's when ``params`` is None).

    ``simplify_m = r_a`` (a street straightened by less than the UAVs' separation distance);
    ``consolidate_m`` = the least intersection radius (a junction within it lies inside the other's
    cylinder); ``merge_m = r_a + D`` (two streets between one pair of junctions closer than this
    cannot be two airways, P2); ``min_stub_m`` and ``min_airway_m`` the shortest dead end and
    airway that can hold their intersections (`least_lengths`). At the paper's values
    (``r_a = 3``, ``r_AW = h_AW = 9``): 3, 16.65, 25.85, 30.15 and 36.3 m.
    """
    least = least_lengths(params or Params())
    return Tolerances(simplify_m=float((params or Params()).r_a), consolidate_m=least.r_IT_m, merge_m=least.apart_m,
                      min_stub_m=least.stub_m, min_airway_m=least.airway_m)


def resolve_tolerances(params: Params | None = None, **given) -> Tolerances:
    """`default_tolerances` with the values given (not None) put in; every bad value reported at once.

    Keywords are the `Tolerances` fields with ``_tolerance`` spelt out as `prepare` takes them:
    ``simplify_tolerance_m``, ``consolidate_tolerance_m``, ``merge_tolerance_m``, ``min_stub_m``,
    ``min_airway_m``.
    """
    d = default_tolerances(params)
    names = {"simplify_tolerance_m": "simplify_m", "consolidate_tolerance_m": "consolidate_m",
             "merge_tolerance_m": "merge_m", "min_stub_m": "min_stub_m", "min_airway_m": "min_airway_m"}
    values = {field: getattr(d, field) for field in names.values()}
    bad = []
    for key, value in given.items():
        if value is None:
            continue
        if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0):
            bad.append(f"{key} = {value!r}: give a number of metres >= 0")
            continue
        values[names[key]] = float(value)
    if bad:
        raise InputError(bad)
    return Tolerances(**values)
