"""A cruise's systematic errors: the true cruise-mean crust sound speed and crust density, drawn per cruise.

crustflow converts echo delays to thickness at one crust sound speed (``sound_speed_crust_m_s``) and
tonnes at one density (``density_kg_m3``). The method (thesis 3.5) treats their errors as systematic:
a cruise's true mean speed and density differ from the assumed ones by a draw of sd
``sound_speed_crust_sd_m_s`` and ``density_sd_kg_m3`` that does not average out over the pings. The
simulator makes that error only when asked (``simulate_cruise(systematic_errors=True)``): the scene's
crust speed field is then centred on the drawn speed (so the echoes carry it and crustflow's thickness
is off by drawn / assumed), and the truth's tonnes use the drawn density. Off by default: nothing else
changes.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from ..config import Config
from .scene import Scene

SYSTEMATIC_STREAM = 4242          # the draw's own random stream ([seed, SYSTEMATIC_STREAM]): other draws unchanged


@dataclass(frozen=True)
class Systematic:
    """A cruise's true mean crust sound speed and density, and the values the method assumes."""

    v_crust_mean_m_s: float
    density_kg_m3: float
    assumed_v_crust_m_s: float
    assumed_density_kg_m3: float

    def as_dict(self) -> dict:
        return asdict(self)


def draw_systematic(seed: int, config: Config | None = None) -> Systematic:
    """The seed's cruise-mean crust sound speed ~ N(speed, speed sd) and density ~ N(density, density sd),
    from ``config`` (default: the method's constants)."""
    config = config or Config()
    rng = np.random.default_rng([seed, SYSTEMATIC_STREAM])
    speed, density = rng.standard_normal(2)
    return Systematic(float(config.sound_speed_crust_m_s + config.sound_speed_crust_sd_m_s * speed),
                      float(config.density_kg_m3 + config.density_sd_kg_m3 * density),
                      config.sound_speed_crust_m_s, config.density_kg_m3)


def with_systematic(scene: Scene, draw: Systematic) -> Scene:
    """The scene whose crust sound speed field is centred on the drawn cruise mean (relative spread kept)."""
    return replace(scene, v_crust_m_s=draw.v_crust_mean_m_s)


def read_systematic(truth_dir: str | Path) -> Systematic | None:
    """The cruise's systematic draw as recorded in ``<truth>/scene.json``; None if the simulator made none."""
    saved = json.loads((Path(truth_dir) / "scene.json").read_text()).get("systematic")
    return Systematic(**saved) if saved else None


def true_density_kg_m3(truth_dir: str | Path, assumed_kg_m3: float) -> float:
    """The crust density the truth's tonnes use: the drawn one, or ``assumed_kg_m3`` without a draw."""
    draw = read_systematic(truth_dir)
    return draw.density_kg_m3 if draw else assumed_kg_m3
