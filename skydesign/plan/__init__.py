"""Network design: from a city's streets to a sized sky-highway network that certifies (``skydesign design``).

streets (read and project) -> candidates (merged junctions, straightened streets) -> conflicts (from the
rules) -> select (greedy or integer program) -> design (the loop select -> size -> certify -> learn).
"""

from skydesign.plan.design import DesignResult, DesignSettings, NoDesignFound, design_network, widest_design
from skydesign.plan.streets import Streets, Vertiport, read_streets, read_vertiports

__all__ = ["DesignResult", "DesignSettings", "NoDesignFound", "Streets", "Vertiport", "design_network",
           "read_streets", "read_vertiports", "widest_design"]
