"""The swarm simulator: UAVs flying the paper's flight modes through a sized network.

``simulate(design, SwarmSettings(...))`` returns a `SimulationResult` with the docs/interface.md
``simulation`` metrics, time series for plots and a decimated trajectory for replay.
"""

from skydesign.simulate.metrics import METRIC_KEYS, SimulationResult
from skydesign.simulate.settings import SwarmSettings
from skydesign.simulate.swarm import simulate

__all__ = ["METRIC_KEYS", "SimulationResult", "SwarmSettings", "simulate"]
