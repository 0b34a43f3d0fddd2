"""Survey simulator: raw cruises in the ship formats, with ground truth. Uses the base layer and the io writers only."""
from .cruise import simulate_cruise, simulate_pings, simulate_points
from .scenario import SCENARIOS, Acoustics, Scenario, scenario
from .scene import Scene

__all__ = ["Acoustics", "SCENARIOS", "Scenario", "Scene", "scenario", "simulate_cruise", "simulate_pings", "simulate_points"]
