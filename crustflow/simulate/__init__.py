"""Survey simulator: raw cruises in the ship formats, with ground truth. Uses the base layer and the io writers only."""
from .cruise import Acoustics, simulate_cruise, simulate_pings, simulate_points
from .scene import Scene

__all__ = ["Acoustics", "Scene", "simulate_cruise", "simulate_pings", "simulate_points"]
