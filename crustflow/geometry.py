"""Vehicle pose and acoustic beam geometry, exactly as ``docs/formats.md`` defines it.

One implementation used by every stage (simulator, acoustic stage, fusion).
Frames: body FRD; navigation NED with north = nav ``y``, east = nav ``x``,
down = nav ``depth``.  Angles are radians in code.
"""
from __future__ import annotations

import numpy as np


def rotation_x(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([one, zero, zero], -1), np.stack([zero, c, -s], -1), np.stack([zero, s, c], -1)], -2)


def rotation_y(b: np.ndarray) -> np.ndarray:
    c, s = np.cos(b), np.sin(b)
    one, zero = np.ones_like(b), np.zeros_like(b)
    return np.stack([np.stack([c, zero, s], -1), np.stack([zero, one, zero], -1), np.stack([-s, zero, c], -1)], -2)


def rotation_z(c_: np.ndarray) -> np.ndarray:
    c, s = np.cos(c_), np.sin(c_)
    one, zero = np.ones_like(c_), np.zeros_like(c_)
    return np.stack([np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1), np.stack([zero, zero, one], -1)], -2)


def body_to_ned(roll: np.ndarray, pitch: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """R_nb = Rz(heading) Ry(pitch) Rx(roll), shape (..., 3, 3)."""
    roll, pitch, heading = np.broadcast_arrays(*(np.asarray(v, float) for v in (roll, pitch, heading)))
    return rotation_z(heading) @ rotation_y(pitch) @ rotation_x(roll)


def beam_ned(roll, pitch, heading, gimbal_roll, gimbal_pitch) -> np.ndarray:
    """Unit beam direction in NED: R_nb Rx(gimbal_roll) Ry(gimbal_pitch) [0, 0, 1], shape (n, 3)."""
    down = np.array([0.0, 0.0, 1.0])
    gimbal = rotation_x(np.asarray(gimbal_roll, float)) @ rotation_y(np.asarray(gimbal_pitch, float))
    return (body_to_ned(roll, pitch, heading) @ gimbal @ down)


def probe_ned(x, y, depth, roll, pitch, heading, lever_arm_m) -> np.ndarray:
    """Gimbal centre in NED: [y, x, depth] + R_nb lever_arm, shape (n, 3)."""
    position = np.stack([np.asarray(y, float), np.asarray(x, float), np.asarray(depth, float)], -1)
    return position + body_to_ned(roll, pitch, heading) @ np.asarray(lever_arm_m, float)


def hit_xyz(x, y, depth, roll, pitch, heading, gimbal_roll, gimbal_pitch, lever_arm_m,
            two_way_time_s, water_m_s: float) -> np.ndarray:
    """Seafloor hit point (x east, y north, z = -down) of echoes at ``two_way_time_s``, shape (n, 3)."""
    r = water_m_s * np.asarray(two_way_time_s, float) / 2.0
    ned = probe_ned(x, y, depth, roll, pitch, heading, lever_arm_m) + r[..., None] * beam_ned(
        roll, pitch, heading, gimbal_roll, gimbal_pitch)
    return np.stack([ned[..., 1], ned[..., 0], -ned[..., 2]], -1)


def gimbal_for_beam(roll, pitch, heading, beam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gimbal (roll, pitch) that point the beam along the NED unit vectors ``beam`` (n, 3), unclipped."""
    body = np.einsum("...ji,...j->...i", body_to_ned(roll, pitch, heading), beam)   # R_nb^T beam
    # Rx(a) Ry(b) [0,0,1] = [sin b, -sin a cos b, cos a cos b]
    gimbal_pitch = np.arcsin(np.clip(body[..., 0], -1.0, 1.0))
    gimbal_roll = np.arctan2(-body[..., 1], body[..., 2])
    return gimbal_roll, gimbal_pitch


def interpolate_pose(nav_time, nav: dict[str, np.ndarray], times) -> dict[str, np.ndarray]:
    """Pose at ``times``, linear in time; angles (degrees in, radians out) unwrapped before interpolating."""
    times = np.asarray(times, float)
    out = {name: np.interp(times, nav_time, np.asarray(nav[name], float)) for name in ("x", "y", "depth")}
    for name in ("roll", "pitch", "heading"):
        unwrapped = np.unwrap(np.radians(np.asarray(nav[name], float)))
        out[name] = np.interp(times, nav_time, unwrapped)
    return out
