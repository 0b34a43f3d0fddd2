"""Where the moving window stands (thesis 3.4 and the option ``window_centres``, issue #16).

The thesis moves the window of influence "to the next point where a thickness
measurement was taken". Taken literally, the window is centred only at pings
with a thickness, which are all over crust, so the cover and mass of the
series are biased upwards. crustflow centres it at every ping footprint
(``"pings"``, the default, method.md §4); ``"thickness_pings"`` is the thesis
reading as printed.
"""
from __future__ import annotations

import numpy as np

from ..errors import CrustflowError

CENTRES = ("pings", "thickness_pings")


def window_positions(ping_thickness_mm, centres: str = "pings") -> np.ndarray:
    """Boolean mask of the window positions to keep, one per ping of the series."""
    t = np.asarray(ping_thickness_mm, float)
    if centres == "pings":
        return np.ones(len(t), bool)
    if centres == "thickness_pings":
        return np.isfinite(t)
    raise CrustflowError(f"window_centres must be one of {CENTRES}, got {centres!r}")
