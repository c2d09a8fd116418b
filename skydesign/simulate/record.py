"""The time series of a run: per control period, and decimated samples for plots and replay."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from skydesign.simulate.legs import ARRIVED, HIGHWAY, MODE_NAMES, WAITING, WAYPOINT
from skydesign.simulate.neighbours import Slots
from skydesign.simulate.state import FLYING_UAV, WAITING_UAV, Fleet, Plan, Tally


@dataclass(eq=False)
class Recorder:
    """Collects `SimulationResult.series` while the run goes on."""

    trajectory: bool
    t_s: list = field(default_factory=list)
    min_sep: list = field(default_factory=list)
    min_cross: list = field(default_factory=list)
    in_flight: list = field(default_factory=list)
    wall_s: list = field(default_factory=list)
    cpu_s: list = field(default_factory=list)
    sample_t: list = field(default_factory=list)
    sample_min: list = field(default_factory=list)
    modes: list = field(default_factory=list)
    positions: list = field(default_factory=list)

    def period(self, t: float, step_min: float, step_cross: float, in_flight: int, wall_s: float, cpu_s: float) -> None:
        self.t_s.append(t)
        self.min_sep.append(step_min)
        self.min_cross.append(step_cross)
        self.in_flight.append(in_flight)
        self.wall_s.append(wall_s)
        self.cpu_s.append(cpu_s)

    def sample(self, t: float, plan: Plan, fleet: Fleet, slots: Slots, tally: Tally) -> None:
        """The exact nearest pair of UAVs in flight (also counted in ``tally.min_sep``), every UAV's mode
        and, when recorded, the positions."""
        slots.write_back(fleet)
        fl = np.flatnonzero(fleet.status == FLYING_UAV)
        if len(fl) >= 2:
            exact = plan.kernel.closest(fleet.p[fl], plan.list_r)
            tally.min_sep = min(tally.min_sep, exact)
        else:
            exact = math.nan
        modes = np.where(fleet.status == WAITING_UAV, WAITING, ARRIVED).astype(np.int8)
        if len(fl):
            lm = plan.legs.mode[plan.seq[np.minimum(fleet.ptr[fl], len(plan.seq) - 1)]]
            if plan.waypoint:
                lm = np.where(lm == HIGHWAY, WAYPOINT, lm)
            modes[fl] = lm
        self.sample_t.append(t)
        self.sample_min.append(exact)
        self.modes.append(modes)
        if self.trajectory:
            self.positions.append(fleet.p.astype(np.float32))

    def series(self, n_uavs: int) -> dict:
        """The `SimulationResult.series` arrays."""
        return {
            "t_s": np.asarray(self.t_s),
            "min_separation_m": np.where(np.isfinite(self.min_sep), self.min_sep, np.nan),
            "min_separation_cross_m": np.where(np.isfinite(self.min_cross), self.min_cross, np.nan),
            "in_flight": np.asarray(self.in_flight),
            "step_wall_s": np.asarray(self.wall_s),
            "step_cpu_s": np.asarray(self.cpu_s),
            "sample_t_s": np.asarray(self.sample_t),
            "sample_min_separation_m": np.asarray(self.sample_min, dtype=float),
            "modes": np.asarray(self.modes, dtype=np.int8).reshape(len(self.sample_t), n_uavs),
            "mode_names": MODE_NAMES,
            "positions": np.asarray(self.positions, dtype=np.float32).reshape(-1, n_uavs, 3),
        }
