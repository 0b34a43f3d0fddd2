import numpy as np
import pytest

from crustflow import geometry


def test_level_vehicle_vertical_beam_hits_below_the_lever_arm():
    hit = geometry.hit_xyz([100.0], [200.0], [1000.0], [0.0], [0.0], [0.0], [0.0], [0.0], [0.4, 0.0, 0.35],
                           [2 * 1.5 / 1500.0], 1500.0)
    # heading 0 = north: forward lever arm moves north (+y); 1.5 m range straight down
    assert hit[0] == pytest.approx([100.0, 200.4, -(1000.0 + 0.35 + 1.5)])


def test_heading_east_moves_forward_lever_arm_east():
    hit = geometry.hit_xyz([0.0], [0.0], [10.0], [0.0], [0.0], [np.pi / 2], [0.0], [0.0], [1.0, 0.0, 0.0], [0.0], 1500.0)
    assert hit[0] == pytest.approx([1.0, 0.0, -10.0], abs=1e-12)


def test_gimbal_pitch_tilts_the_beam_forward():
    beam = geometry.beam_ned([0.0], [0.0], [0.0], [0.0], [np.radians(30)])
    assert beam[0] == pytest.approx([np.sin(np.radians(30)), 0.0, np.cos(np.radians(30))])


def test_gimbal_for_beam_inverts_beam_ned():
    rng = np.random.default_rng(0)
    n = 200
    roll, pitch, heading = rng.uniform(-0.1, 0.1, n), rng.uniform(-0.1, 0.1, n), rng.uniform(-np.pi, np.pi, n)
    gr, gp = rng.uniform(-0.25, 0.25, n), rng.uniform(-0.7, 0.7, n)
    beam = geometry.beam_ned(roll, pitch, heading, gr, gp)
    gr2, gp2 = geometry.gimbal_for_beam(roll, pitch, heading, beam)
    assert np.allclose(gr2, gr) and np.allclose(gp2, gp)


def test_interpolate_pose_unwraps_heading():
    pose = geometry.interpolate_pose(np.array([0.0, 1.0]), {"x": [0, 1], "y": [0, 0], "depth": [5, 5], "roll": [0, 0],
                                                            "pitch": [0, 0], "heading": [359.0, 1.0]}, [0.5])
    assert np.degrees(pose["heading"][0]) % 360 == pytest.approx(0.0, abs=1e-9)
