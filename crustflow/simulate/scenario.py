"""Named simulation scenarios: ``default`` (the easy path) and ``hard`` (issue 14).

A scenario fixes the scene, the vehicle's attitude and the acoustic instrument settings. ``hard`` is a
steep cross slope where the gimbal rides its stops (and reads a fraction of a degree past them), rough
roll, 2x the receiver noise, a crust/substrate echo down to a third of the default, crust of
40-130 mm with attenuating scatterers inside it, the thesis's 6.1 % (1 sigma) spread of the crust sound
speed, transmit ringing and reverberation at the start of every record, more crust under thin sediment,
more spikes, dropped and saturated pings, and one glitched gimbal reading per ping file.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

from ..errors import CrustflowError
from .scene import Scene

# the crust sound-speed field is fbm of ~0.54 standard deviation: this gives 6.1 % (1 sigma, thesis 3.5)
_SPEED_FIELD_SD = 0.54


@dataclass(frozen=True)
class Acoustics:
    """Acoustic instrument settings of the simulation."""

    noise_counts: float = 60.0      # 1 sigma of the receiver noise
    gain_counts: float = 9000.0     # seafloor echo of flat crust at normal incidence
    spike_rate: float = 0.3         # shot-noise spikes per ping
    drop_rate: float = 0.002        # dropped pings (all zeros)
    saturate_rate: float = 0.003    # saturated pings (clipped)
    interface_min: float = 1.0      # crust/substrate reflectivity varies smoothly between this and 1 (x default)
    inclusion_gain: float = 0.05    # coherent inclusions inside crust, x the seafloor echo ...
    inclusion_attenuated: bool = False   # ... attenuated with depth like the interface
    ringing_counts: float = 0.0     # transmit ringing at the start of the record (decays over ~100 us)
    reverb_counts: float = 0.0      # reverberation noise in the first ~0.5 ms of the record
    gimbal_read_sd_deg: float = 0.0  # reading error of the gimbal encoders (a gimbal at its stop reads past it)
    gimbal_glitches_per_file: int = 0    # readings far out of range (or NaN), one ping each


@dataclass(frozen=True)
class Scenario:
    name: str
    scene: dict = field(default_factory=dict)       # Scene overrides
    acoustics: Acoustics = Acoustics()
    roll_scale: float = 1.0                          # vehicle roll/pitch wander x default
    gimbal_sweep_deg: float = 9.0                    # servo hunting of the gimbal roll


SCENARIOS = {
    "default": Scenario("default"),
    "hard": Scenario(
        "hard",
        # a 12 deg flank across the first dive's track (15 deg north of east), thickening along it
        scene={"gradient_x": -0.055, "gradient_y": 0.206, "thickness_mean_m": 0.080, "thickness_sd_m": 0.016,
               "thickness_min_m": 0.040, "thickness_max_m": 0.130, "thickness_trend": (0.00116, 0.00031),
               "v_crust_rel_sd": 0.061 / _SPEED_FIELD_SD, "cover_threshold": 0.45},
        acoustics=Acoustics(noise_counts=120.0, spike_rate=1.0, drop_rate=0.01, saturate_rate=0.01, interface_min=1 / 3,
                            inclusion_gain=0.08, inclusion_attenuated=True, ringing_counts=6000.0, reverb_counts=400.0,
                            gimbal_read_sd_deg=0.15, gimbal_glitches_per_file=1),
        roll_scale=2.5, gimbal_sweep_deg=10.0),
}


def scenario(name: str, *, seed: int = 0, noise_counts: float | None = None) -> tuple[Scenario, Scene, Acoustics]:
    """The named scenario, its scene for ``seed`` and its acoustics (``noise_counts`` overrides the noise)."""
    if name not in SCENARIOS:
        raise CrustflowError(f"unknown scenario {name!r}: expected one of {sorted(SCENARIOS)}")
    chosen = SCENARIOS[name]
    acoustics = chosen.acoustics if noise_counts is None else replace(chosen.acoustics, noise_counts=noise_counts)
    return chosen, Scene(seed=seed, **chosen.scene), acoustics
