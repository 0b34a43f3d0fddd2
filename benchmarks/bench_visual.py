"""Visual stage speed: cell features (points/s, cells/s) and folded inference vs scikit-learn ``predict``.

    python -m benchmarks.bench_visual [--points 5000000] [--repeats 3]
"""
from __future__ import annotations

import argparse
import time

import numpy as np


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        fn()
        times.append(time.perf_counter() - started)
    return float(np.median(times))


def main(argv=None) -> dict:
    from crustflow.simulate import Scene
    from crustflow.simulate.cruise import simulate_points
    from crustflow.simulate.vehicle import plan_track
    from crustflow.visual import ZETA9, cell_features
    from crustflow.visual.classifier import fit_svm
    from crustflow.visual.features import feature_matrix

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=5.0, help="minutes of full-rate survey to featurise")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    scene = Scene(seed=3)
    track = plan_track(scene, 0, "auv", args.minutes, 1.5e9, np.random.default_rng(0))
    tile = simulate_points(scene, track, track.time[0], track.time[-1])
    arrays = (tile.x, tile.y, tile.z, tile.red, tile.green, tile.blue)
    cell_features(*(a[:1000] for a in arrays))                     # compile
    seconds = _median_time(lambda: cell_features(*arrays), args.repeats)
    cells = cell_features(*arrays)
    out = {"points": len(tile), "cells": int(cells.sizes["cell"]), "feature_s": seconds,
           "points_per_s": len(tile) / seconds, "cells_per_s": cells.sizes["cell"] / seconds}
    # inference: a poly-2 model on zeta-9, folded numba kernel vs sklearn predict on the same cells
    x = feature_matrix(cells, ZETA9)[cells.valid.values]
    rng = np.random.default_rng(0)
    y = rng.integers(0, 3, len(x))                                  # labels only shape the model's size
    y[: len(x) // 3] = 0
    model = fit_svm(x[:3000], (x[:3000, 4] > np.median(x[:3000, 4])).astype(int) + (x[:3000, 0] > np.median(x[:3000, 0])),
                    ZETA9, kernel="poly", C=1.0)
    big = np.tile(x, (max(1, 200_000 // len(x)), 1))
    model.predict(big[:10])
    z = (big - model.mean) / model.scale
    folded = _median_time(lambda: model.predict(big), args.repeats)
    sklearn = _median_time(lambda: model._sklearn.predict(z), args.repeats)
    assert np.array_equal(model.predict(big), model._sklearn.predict(z))
    out.update(inference_cells=len(big), support_vectors=len(model.support_vectors), folded_s=folded, sklearn_s=sklearn,
               speedup=sklearn / folded)
    print(f"cell features: {out['points']:,} points -> {out['cells']:,} cells in {seconds:.2f} s: "
          f"{out['points_per_s'] / 1e6:.1f} M points/s, {out['cells_per_s']:,.0f} cells/s")
    print(f"inference on {len(big):,} cells ({out['support_vectors']} support vectors): folded {folded * 1e3:.1f} ms, "
          f"sklearn predict {sklearn * 1e3:.1f} ms, ratio {out['speedup']:.0f}x (target >= 10x)")
    return out


if __name__ == "__main__":
    main()
