"""Visual stage: cells, features and seafloor classification (thesis 3.2, method.md §1-2)."""
from .features import BATHYMETRIC, FEATURES, IMAGE, ZETA9, cell_features

__all__ = ["BATHYMETRIC", "FEATURES", "IMAGE", "ZETA9", "cell_features"]
