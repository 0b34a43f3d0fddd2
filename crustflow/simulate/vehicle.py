"""Vehicle tracks: AUV transects and ROV ridge-following, attitude, terrain following, drift, gimbal."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import geometry
from .scene import Scene

NAV_RATE_HZ = 10.0


@dataclass
class Track:
    """True and logged vehicle state at the navigation rate; angles in degrees (as in nav.csv)."""

    time: np.ndarray
    x: np.ndarray            # true
    y: np.ndarray
    depth: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    heading: np.ndarray
    altitude: np.ndarray     # DVL altitude
    x_logged: np.ndarray     # what nav.csv says (dead-reckoning drift)
    y_logged: np.ndarray

    def pose(self, times: np.ndarray, *, logged: bool = False) -> dict[str, np.ndarray]:
        """Pose at ``times`` (radians), interpolated as crustflow does (formats.md)."""
        nav = {"x": self.x_logged if logged else self.x, "y": self.y_logged if logged else self.y,
               "depth": self.depth, "roll": self.roll, "pitch": self.pitch, "heading": self.heading}
        return geometry.interpolate_pose(self.time, nav, times)


def _smooth_noise(rng: np.random.Generator, t: np.ndarray, amplitude: float, periods_s=(7.0, 19.0, 43.0)) -> np.ndarray:
    """Band-limited wander: sum of sines with random phases and periods near ``periods_s``."""
    out = np.zeros_like(t)
    for period in periods_s:
        period *= rng.uniform(0.8, 1.25)
        out += np.sin(2 * np.pi * t / period + rng.uniform(0, 2 * np.pi)) / len(periods_s)
    return amplitude * out * np.sqrt(2.0)


def plan_track(scene: Scene, index: int, kind: str, minutes: float, start_time: float, rng: np.random.Generator,
               *, drift_m_per_h: float = 0.0, roll_scale: float = 1.0) -> Track:
    """A dive of ``minutes`` through the scene centre (so dives cross), AUV or ROV."""
    speed = 0.10 if kind == "auv" else 0.15
    n = int(round(minutes * 60 * NAV_RATE_HZ))
    t = np.arange(n) / NAV_RATE_HZ
    length = speed * t[-1] if n > 1 else 0.0
    if kind == "auv":
        angle = np.radians(15.0 + 67.0 * index)            # transects in several directions, all crossing the centre
        along = speed * t - length / 2
        lateral = 0.04 * length * np.sin(np.pi * (along / max(length, 1e-9) + 0.5)) * (1 if index % 2 else -1)
        lateral += _smooth_noise(rng, t, 0.15, (30.0, 90.0))
    else:
        angle = np.radians(scene.ridge_angle_deg)          # follow the crust ridge, rougher piloting
        along = speed * t - length / 2
        lateral = _smooth_noise(rng, t, 0.8, (60.0, 150.0))
    along = along + _smooth_noise(rng, t, 0.02, (5.0, 11.0))
    direction = np.array([np.cos(angle), np.sin(angle)])     # (east, north)
    normal = np.array([-direction[1], direction[0]])
    x = scene.origin_x + along * direction[0] + lateral * normal[0]
    y = scene.origin_y + along * direction[1] + lateral * normal[1]
    heading_path = np.degrees(np.arctan2(np.gradient(x), np.gradient(y))) if n > 1 else np.zeros(n)
    rough = 1.0 if kind == "auv" else 2.5
    heading = np.mod(heading_path + _smooth_noise(rng, t, 2.0 * rough), 360.0)
    roll = _smooth_noise(rng, t, 1.2 * rough * roll_scale, (4.0, 9.0, 23.0))
    pitch = _smooth_noise(rng, t, 1.5 * rough * roll_scale, (5.0, 13.0, 29.0))
    floor = scene.elevation(x, y, large=True)
    window = int(3 * NAV_RATE_HZ)                          # the vehicle follows the terrain smoothed over ~3 s
    kernel = np.ones(window) / window
    padded = np.pad(floor, window, mode="edge")
    floor_smooth = np.convolve(padded, kernel, mode="same")[window:-window]
    altitude_target = 1.5 + _smooth_noise(rng, t, 0.12, (25.0, 61.0)) + _smooth_noise(rng, t, 0.03, (3.0,))
    depth = -(floor_smooth + altitude_target)
    altitude = -depth - scene.elevation(x, y) + rng.normal(0, 0.005, n)
    drift_dir = rng.uniform(0, 2 * np.pi)
    drift = drift_m_per_h * t / 3600.0
    x_logged = x + drift * np.sin(drift_dir)
    y_logged = y + drift * np.cos(drift_dir)
    return Track(start_time + t, x, y, depth, roll, pitch, heading, altitude, x_logged, y_logged)


def gimbal_angles(scene: Scene, pose: dict[str, np.ndarray], lever_arm_m, t: np.ndarray, rng: np.random.Generator,
                  *, sweep_deg: float = 9.0) -> tuple[np.ndarray, np.ndarray]:
    """Gimbal roll/pitch (rad) that point the beam at the local seafloor normal, plus the servo's sweep.

    The controller aims at the normal of the terrain below the probe, smoothed
    over ~0.3 m; its hunting sweeps the roll axis, so footprints zigzag across
    the swath (thesis 3.4, Fig. 4-4).
    """
    probe = geometry.probe_ned(pose["x"], pose["y"], pose["depth"], pose["roll"], pose["pitch"], pose["heading"], lever_arm_m)
    px, py = probe[:, 1], probe[:, 0]
    h = 0.15
    z = scene.elevation(np.concatenate([px + h, px - h, px, px]), np.concatenate([py, py, py + h, py - h]), large=True)
    zx1, zx0, zy1, zy0 = np.split(z, 4)
    gx, gy = (zx1 - zx0) / (2 * h), (zy1 - zy0) / (2 * h)
    up = np.stack([-gx, -gy, np.ones_like(gx)], -1)
    up /= np.linalg.norm(up, axis=-1, keepdims=True)
    beam = np.stack([-up[:, 1], -up[:, 0], up[:, 2]], -1)          # NED, into the seafloor
    gimbal_roll, gimbal_pitch = geometry.gimbal_for_beam(pose["roll"], pose["pitch"], pose["heading"], beam)
    phase = rng.uniform(0, 2 * np.pi, 2)
    gimbal_roll = gimbal_roll + np.radians(sweep_deg) * np.sin(2 * np.pi * 0.15 * t + phase[0]) + np.radians(0.3) * rng.standard_normal(len(t))
    gimbal_pitch = gimbal_pitch + np.radians(4.0) * np.sin(2 * np.pi * 0.09 * t + phase[1]) + np.radians(0.3) * rng.standard_normal(len(t))
    return np.clip(gimbal_roll, -np.radians(15), np.radians(15)), np.clip(gimbal_pitch, -np.radians(45), np.radians(45))
