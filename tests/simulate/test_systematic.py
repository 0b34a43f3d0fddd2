"""The simulator's per-cruise systematic errors (sound speed and density, #16): off changes nothing, on
moves the echoes by the drawn speed and records the draw in the truth."""
import hashlib
import json

import numpy as np
import pytest

from crustflow.config import Config
from crustflow.simulate import simulate_cruise
from crustflow.simulate.systematic import draw_systematic, read_systematic, true_density_kg_m3
from crustflow.simulate.truth import read_truth_table


def _digest(root):
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("systematic")
    kwargs = dict(dives=1, minutes=0.25, decimate=16, seed=5)
    return {name: simulate_cruise(out / name, "C", **kwargs, **extra)
            for name, extra in (("default", {}), ("off", {"systematic_errors": False}), ("on", {"systematic_errors": True}))}


def test_the_draw_follows_the_method_spreads():
    config = Config()
    draws = [draw_systematic(seed) for seed in range(400)]
    speed = np.array([d.v_crust_mean_m_s for d in draws])
    density = np.array([d.density_kg_m3 for d in draws])
    assert draw_systematic(7) == draws[7] and draws[7] != draws[8]
    assert abs(speed.mean() - config.sound_speed_crust_m_s) < 3 * 179 / 20 and 150 < speed.std() < 210
    assert abs(density.mean() - config.density_kg_m3) < 3 * 36 / 20 and 30 < density.std() < 42
    assert {d.assumed_v_crust_m_s for d in draws} == {2932.0} and {d.assumed_density_kg_m3 for d in draws} == {1920.0}


def test_off_is_the_ordinary_simulator(runs):
    assert _digest(runs["off"]) == _digest(runs["default"])
    truth = runs["off"].parent / "C-truth"
    assert _digest(truth) == _digest(runs["default"].parent / "C-truth")
    assert read_systematic(truth) is None and true_density_kg_m3(truth, 1920.0) == 1920.0


def test_on_the_echoes_carry_the_drawn_speed_and_the_truth_records_the_draw(runs):
    draw = draw_systematic(5)
    on, off = runs["on"].parent / "C-truth", runs["off"].parent / "C-truth"
    assert read_systematic(on) == draw and true_density_kg_m3(on, 1920.0) == draw.density_kg_m3
    assert json.loads((on / "scene.json").read_text())["scene"]["v_crust_m_s"] == draw.v_crust_mean_m_s
    p_on, p_off = read_truth_table(on, "C-D01", "pings"), read_truth_table(off, "C-D01", "pings")
    crust = (p_on["class"] == 0) & np.isfinite(p_on["cos_refracted"]) & np.isfinite(p_off["cos_refracted"])
    assert crust.sum() > 50
    # the same ground: the same hits and thickness, the whole speed field scaled by drawn / assumed
    np.testing.assert_array_equal(p_on["thickness_mm"], p_off["thickness_mm"])
    np.testing.assert_allclose(p_on["v_crust_m_s"] / p_off["v_crust_m_s"], draw.v_crust_mean_m_s / 2932.0, rtol=1e-12)
    delay_on = (p_on["tau1_s"] - p_on["tau0_s"])[crust]
    expected = 2 * p_on["thickness_mm"][crust] / 1000 / (p_on["v_crust_m_s"][crust] * p_on["cos_refracted"][crust])
    np.testing.assert_allclose(delay_on, expected)
    # so thickness read at the assumed 2932 m/s is off by drawn / assumed (refraction, which grows with the
    # speed, adds < 1 % on these near-normal beams)
    ratio = delay_on / (p_off["tau1_s"] - p_off["tau0_s"])[crust]
    assert abs(np.median(ratio) / (2932.0 / draw.v_crust_mean_m_s) - 1) < 0.01
    assert abs(draw.v_crust_mean_m_s - 2932.0) > 5       # seed 5 does draw an error the test can see
    # nothing but the pings and the recorded scene changes
    d_on, d_off = _digest(runs["on"]), _digest(runs["off"])
    changed = {k for k in d_on if d_on[k] != d_off[k]}
    assert changed and all(k.startswith("C-D01/pings/") for k in changed)
    t_on, t_off = _digest(on), _digest(off)
    assert {k for k in t_on if t_on[k] != t_off[k]} == {"scene.json", "C-D01_pings.nc", "C-D01_cells.nc"}
    c_on, c_off = read_truth_table(on, "C-D01", "cells"), read_truth_table(off, "C-D01", "cells")
    for name in c_on.keys() - {"v_crust_m_s"}:
        np.testing.assert_array_equal(c_on[name], c_off[name])
    np.testing.assert_allclose(c_on["v_crust_m_s"] / c_off["v_crust_m_s"], draw.v_crust_mean_m_s / 2932.0, rtol=1e-6)
