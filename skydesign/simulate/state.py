"""The explicit state of one simulation run: what is fixed (`Plan`), the per-UAV state (`Fleet`) and
the running safety figures (`Tally`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from skydesign.simulate.kernel import Kernel
from skydesign.simulate.legs import LegTable
from skydesign.simulate.metrics import Volumes

#: UAV status codes of `Fleet.status`.
WAITING_UAV, FLYING_UAV, ARRIVED_UAV = 0, 1, 2


@dataclass(frozen=True, eq=False)
class Plan:
    """What stays fixed during a run.

    Attributes
    ----------
    legs : the leg table; ``seq`` every UAV's legs one after another, UAV ``g``'s from
        ``seq_start[g]`` to ``seq_start[g + 1]``.
    spawn_pt : (N, 3) departure points; ``port_of`` (N,) index of each UAV's airport;
        ``depart_s`` (N,) when each is ready to leave.
    volumes : the airway cuboids and intersection cylinders.
    vmax, avoid_k, curb_k, prio : per UAV maximum speed, avoidance and curb gains (m/s), priority;
        ``v_top`` the largest maximum speed.
    dt_s, dts, n_sub : control period, sub-step and sub-steps per period; ``lrate`` the lag rate l.
    r_a, r_s, hand : avoidance and safety radii; +1 rings turn counter-clockwise, -1 clockwise.
    waypoint : waypoint flight (else highway); ``paper_rotary``: no local right of way.
    half_skin, list_r, check_every : Verlet lists (`skydesign.simulate.neighbours`): half the skin,
        the list radius and the sub-steps between staleness checks.
    clear_m : a departure point must be this clear of every UAV in flight.
    consts : the sub-step's constants (`skydesign.simulate.kernel`); ``kernel`` its passes.
    """

    legs: LegTable
    seq: np.ndarray
    seq_start: np.ndarray
    spawn_pt: np.ndarray
    port_of: np.ndarray
    depart_s: np.ndarray
    volumes: Volumes
    vmax: np.ndarray
    v_top: float
    avoid_k: np.ndarray
    curb_k: np.ndarray
    prio: np.ndarray
    dt_s: float
    dts: float
    n_sub: int
    lrate: float
    r_a: float
    r_s: float
    hand: float
    waypoint: bool
    paper_rotary: bool
    half_skin: float
    list_r: float
    check_every: int
    clear_m: float
    consts: np.ndarray
    kernel: Kernel

    @property
    def n(self) -> int:
        return len(self.vmax)


@dataclass(eq=False)
class Fleet:
    """Per-UAV state over the whole run (rows = UAVs).

    ``status`` (`WAITING_UAV`, `FLYING_UAV`, `ARRIVED_UAV`); ``p, v`` positions (NaN when not in
    flight) and velocities, written back from the slots at samples and list builds; ``ptr`` the
    current leg's index in ``Plan.seq``; ``t_spawn, t_arrive`` (NaN until then); ``ever_out``,
    ``ever_off_lane`` whether a UAV ever left every volume of its leg, or its own lane.
    """

    status: np.ndarray
    p: np.ndarray
    v: np.ndarray
    ptr: np.ndarray
    t_spawn: np.ndarray
    t_arrive: np.ndarray
    ever_out: np.ndarray
    ever_off_lane: np.ndarray

    @classmethod
    def start(cls, plan: Plan) -> "Fleet":
        n = plan.n
        return cls(status=np.zeros(n, dtype=np.int8), p=np.full((n, 3), np.nan), v=np.zeros((n, 3)),
                   ptr=plan.seq_start[:-1].copy(), t_spawn=np.full(n, np.nan), t_arrive=np.full(n, np.nan),
                   ever_out=np.zeros(n, dtype=bool), ever_off_lane=np.zeros(n, dtype=bool))


@dataclass(eq=False)
class Tally:
    """The running safety figures: least separations (all pairs within r_a, pairs in different
    carriageways, opposite directions), the deepest lane excursion and the colliding UAV pairs."""

    min_sep: float = math.inf
    min_cross: float = math.inf
    min_opposite: float = math.inf
    lane_depth: float = 0.0
    collided: set = field(default_factory=set)
