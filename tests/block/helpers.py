"""Tiny simulated blocks for the block tests: the true 0.5 m maps along parallel transects (a perfect survey)."""
import numpy as np

from crustflow.simulate import Scene
from crustflow.simulate.block import BlockPlan, block_track, swath_truth_maps, transect_length_m


def tiny_block(seed: int = 3, transects: int = 4, spacing_m: float = 12.0, minutes: float = 6.0):
    """(maps per dive, polygon rings, scene, plan): 4 transects of 36 m, 12 m apart."""
    scene, plan = Scene(seed=seed), BlockPlan(transects=transects, spacing_m=spacing_m)
    maps = {f"B-D{d + 1:02d}": swath_truth_maps(scene, block_track(scene, plan, d, minutes, 0.0,
                                                                   np.random.default_rng([seed, d])))
            for d in range(transects)}
    return maps, plan.polygon(scene, transect_length_m(minutes)), scene, plan
