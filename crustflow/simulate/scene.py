"""The simulated seamount flank: terrain, seafloor types, crust thickness and sound speed."""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from . import _kernels as K


@dataclass(frozen=True)
class Scene:
    """Parameters of the procedural scene (lengths in m, speeds in m/s). Defaults: a Takuyo-Daigo-like flank."""

    seed: int = 0
    origin_x: float = 520000.0            # scene origin in the CRS (UTM 54N)
    origin_y: float = 3510000.0
    crs: str = "EPSG:32654"
    depth0_m: float = 1475.0              # depth at the origin
    gradient_x: float = 0.18              # flank slope (depth increase per m east / north)
    gradient_y: float = 0.10
    relief_m: float = 2.5                 # metre-scale relief ...
    relief_wavelength_m: float = 30.0
    meso_m: float = 0.35                  # ... and its smaller companion
    meso_wavelength_m: float = 4.0
    ledge_height_m: float = 0.45          # ledges and small cliffs
    ledge_spacing: float = 0.35
    ledge_wavelength_m: float = 25.0
    crust_threshold: float = 0.05         # thresholds of the patch fields
    patch_wavelength_m: float = 14.0
    cover_threshold: float = 0.55         # crust under thin sediment where the cover field exceeds this
    nodule_threshold: float = 0.15
    ridge_angle_deg: float = 30.0         # a crust ridge through the origin (ROV dives follow it)
    ridge_width_m: float = 6.0
    ridge_height_m: float = 1.5
    thickness_mean_m: float = 0.070       # crust thickness field (clipped to 40-114 mm)
    thickness_sd_m: float = 0.016
    thickness_min_m: float = 0.040
    thickness_max_m: float = 0.114
    thickness_trend: tuple[float, float] = (0.0, 0.0)     # regional thickness gradient (m per m east, north)
    thickness_wavelength_m: float = 15.0
    v_crust_m_s: float = 2932.0           # sound speed in crust, +-6 %
    v_crust_rel_sd: float = 0.06 / 1.6
    nodule_max_m: float = 0.12            # nodule diameters 1-12 cm
    sediment_cover_m: tuple[float, float] = (0.01, 0.04)   # thin sediment over buried crust
    v_sediment_m_s: float = 1550.0
    palette: tuple = field(default=((70, 64, 58, 0.24), (52, 46, 41, 0.19), (186, 172, 146, 0.66), (182, 168, 142, 0.66)))

    def params(self) -> np.ndarray:
        """The parameter vector the kernels take (indices in _kernels.P_*)."""
        p = np.zeros(K.N_PARAMS)
        p[K.P_SEED] = self.seed
        p[K.P_DEPTH0], p[K.P_GX], p[K.P_GY] = self.depth0_m, self.gradient_x, self.gradient_y
        p[K.P_RELIEF_M], p[K.P_RELIEF_L] = self.relief_m, self.relief_wavelength_m
        p[K.P_MESO_M], p[K.P_MESO_L] = self.meso_m, self.meso_wavelength_m
        p[K.P_LEDGE_H], p[K.P_LEDGE_SPACING], p[K.P_LEDGE_L] = self.ledge_height_m, self.ledge_spacing, self.ledge_wavelength_m
        p[K.P_CRUST_T], p[K.P_CRUST_L], p[K.P_COVER_T] = self.crust_threshold, self.patch_wavelength_m, self.cover_threshold
        p[K.P_NODULE_T], p[K.P_PATCH_L] = self.nodule_threshold, self.patch_wavelength_m
        p[K.P_RIDGE_A], p[K.P_RIDGE_W], p[K.P_RIDGE_H] = np.radians(self.ridge_angle_deg), self.ridge_width_m, self.ridge_height_m
        p[K.P_THK_MEAN], p[K.P_THK_SD], p[K.P_THK_L] = self.thickness_mean_m, self.thickness_sd_m, self.thickness_wavelength_m
        p[K.P_V_CRUST], p[K.P_V_SD] = self.v_crust_m_s, self.v_crust_rel_sd
        p[K.P_NODULE_MAX] = self.nodule_max_m
        p[K.P_THK_MIN], p[K.P_THK_MAX] = self.thickness_min_m, self.thickness_max_m
        p[K.P_THK_GX], p[K.P_THK_GY] = self.thickness_trend
        return p

    def palette_array(self) -> np.ndarray:
        return np.asarray(self.palette, dtype=float)

    def as_dict(self) -> dict:
        return asdict(self)

    # --- vectorised views, local coordinates ---------------------------------------
    def to_local(self, x, y):
        return np.asarray(x, float) - self.origin_x, np.asarray(y, float) - self.origin_y

    def truth(self, x, y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(class code 0-3, thickness m, crust sound speed m/s) at CRS positions."""
        lx, ly = self.to_local(x, y)
        lx, ly = np.ascontiguousarray(lx.ravel()), np.ascontiguousarray(ly.ravel())
        cls = np.empty(len(lx), np.int8)
        thickness = np.empty(len(lx))
        speed = np.empty(len(lx))
        K.truth_cells(lx, ly, self.params(), cls, thickness, speed)
        return cls, thickness, speed

    def surface(self, x, y, *, large: bool = False) -> np.ndarray:
        """(n, 4): elevation (m), class, reflectance, on-nodule flag at CRS positions; ``large``: elevation
        without cm-scale texture only (column 0)."""
        lx, ly = self.to_local(x, y)
        out = np.zeros((lx.size, 4))
        K.surface_many(np.ascontiguousarray(lx.ravel()), np.ascontiguousarray(ly.ravel()), self.params(), large, out)
        return out

    def elevation(self, x, y, *, large: bool = False) -> np.ndarray:
        return self.surface(x, y, large=large)[:, 0].reshape(np.shape(x))
