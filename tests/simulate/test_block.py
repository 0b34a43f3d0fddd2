import json

import numpy as np
import pytest
from matplotlib.path import Path as MplPath

from crustflow.io.polygon import read_polygon
from crustflow.simulate import Scene, simulate_cruise
from crustflow.simulate.block import BlockPlan, block_track, block_truth, transect_length_m


def test_block_transects_are_parallel_lines_inside_the_block():
    scene, plan = Scene(seed=1), BlockPlan(transects=3, spacing_m=10.0, angle_deg=30.0)
    ring = plan.polygon(scene, transect_length_m(2.0))[0]
    along, across = plan.axes()
    offsets = []
    for d in range(3):
        track = block_track(scene, plan, d, 2.0, 0.0, np.random.default_rng(d))
        inside = MplPath(ring).contains_points(np.column_stack([track.x, track.y]))
        assert inside.mean() > 0.97                     # the ends touch the polygon's edge
        offsets.append(np.mean((track.x - scene.origin_x) * across[0] + (track.y - scene.origin_y) * across[1]))
    np.testing.assert_allclose(np.diff(offsets), 10.0, atol=0.3)


def test_block_truth_total_is_the_sum_over_the_inside_cells():
    scene = Scene(seed=2)
    ring = np.array([[520000.0, 3510000.0], [520004.0, 3510000.0], [520004.0, 3510003.0], [520000.0, 3510000.0]])
    maps, facts = block_truth(scene, [ring])
    cx, cy = np.meshgrid(520000.05 + 0.1 * np.arange(40), 3510000.05 + 0.1 * np.arange(30), indexing="ij")
    inside = MplPath(ring).contains_points(np.column_stack([cx.ravel(), cy.ravel()]))
    cls, thickness, _ = scene.truth(cx.ravel()[inside], cy.ravel()[inside])
    expected_t = float(np.sum(np.where(cls == 0, 1920.0 * thickness, 0.0)) * 0.01 / 1000)
    assert facts["total_t"] == pytest.approx(expected_t, rel=1e-9)
    assert facts["area_m2"] == pytest.approx(inside.sum() * 0.01)
    assert np.isnan(maps["mass_kg_m2"]).any()           # map cells outside the triangle


def test_simulate_cruise_with_a_block_writes_its_polygon_and_truth(tmp_path):
    root = simulate_cruise(tmp_path, "BK", dives=2, minutes=0.3, seed=5, decimate=32,
                           block=BlockPlan(transects=2, spacing_m=4.0))
    truth = tmp_path / "BK-truth"
    rings = read_polygon(truth / "block.geojson")
    facts = json.loads((truth / "block_truth.json").read_text())
    assert facts["plan"]["transects"] == 2 and facts["total_t"] > 0
    assert facts["area_m2"] == pytest.approx(transect_length_m(0.3) * 8.0, rel=0.05)
    assert len(rings) == 1 and (truth / "block_truth.nc").exists()
    assert json.loads((truth / "scene.json").read_text())["block"]["spacing_m"] == 4.0
    assert sorted(p.name for p in root.iterdir() if p.is_dir()) == ["BK-D01", "BK-D02"]
