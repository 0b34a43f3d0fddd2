"""Pose faults per ping: gimbal and attitude readings checked against the probe's range (issue 14).

A gimbal that rides its stop on a steep slope reads a fraction of a degree past it; that is the stop,
not a fault. A reading further out, or not finite, is a fault of that one ping: it gets no footprint and
no thickness, and the file's other pings are kept.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PoseCheck:
    """Per ping: gimbal angles to use (deg, clipped to the stops) and the two flags."""

    gimbal_roll_deg: np.ndarray
    gimbal_pitch_deg: np.ndarray
    pose_clipped: np.ndarray         # a reading within the tolerance past a stop, clipped to it
    bad_pose: np.ndarray             # beyond that, or not finite: no footprint, no thickness


def check_pose(gimbal_roll_deg: np.ndarray, gimbal_pitch_deg: np.ndarray, gimbal_range_deg: tuple[float, float], *,
               tolerance_deg: float, attitude_deg: dict[str, np.ndarray] | None = None) -> PoseCheck:
    """Clip gimbal readings just past their stops, flag the impossible ones.

    Parameters
    ----------
    gimbal_roll_deg, gimbal_pitch_deg : (ping,) as recorded
    gimbal_range_deg : the stops (roll, pitch), +-degrees, from the dive's ``[probe]`` table
    tolerance_deg : how far past a stop a reading is still the stop (``pose_clip_tolerance_deg``)
    attitude_deg : optional vehicle roll/pitch/heading at the pings; a non-finite value, or a roll or pitch
        beyond +-90 deg, makes the ping's pose bad
    """
    roll = np.asarray(gimbal_roll_deg, float)
    pitch = np.asarray(gimbal_pitch_deg, float)
    clipped = np.zeros(len(roll), bool)
    bad = np.zeros(len(roll), bool)
    out = []
    for values, limit in ((roll, gimbal_range_deg[0]), (pitch, gimbal_range_deg[1])):
        finite = np.isfinite(values)
        past = np.abs(np.where(finite, values, 0.0)) - limit
        bad |= ~finite | (past > tolerance_deg)
        clipped |= finite & (past > 0) & (past <= tolerance_deg)
        out.append(np.clip(values, -limit, limit))
    for name, values in (attitude_deg or {}).items():
        values = np.asarray(values, float)
        bad |= ~np.isfinite(values)
        if name in ("roll", "pitch"):
            bad |= np.abs(np.nan_to_num(values)) > 90.0
    clipped &= ~bad
    return PoseCheck(np.where(bad, np.nan, out[0]), np.where(bad, np.nan, out[1]), clipped, bad)
