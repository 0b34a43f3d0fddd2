"""Visual stage speed: cell features (points/s, cells/s) against a pandas groupby of the same method (CPU and
wall seconds, issue #18), and folded inference vs scikit-learn ``predict``.

    python -m benchmarks.bench_visual [--minutes 5] [--repeats 3] [--peer-minutes 1]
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


def _median_cpu_wall(fn, repeats: int) -> tuple[float, float]:
    cpu, wall = [], []
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return float(np.median(cpu)), float(np.median(wall))


def survey_points(minutes: float):
    """``minutes`` of full-rate points of the benchmark scene (seed 3)."""
    from crustflow.simulate import Scene
    from crustflow.simulate.cruise import simulate_points
    from crustflow.simulate.vehicle import plan_track

    scene = Scene(seed=3)
    track = plan_track(scene, 0, "auv", minutes, 1.5e9, np.random.default_rng(0))
    return simulate_points(scene, track, track.time[0], track.time[-1])


def pandas_peer(minutes: float, repeats: int) -> dict:
    """Cell features of ``minutes`` of full-rate points against a pandas groupby (cells of at least 50 points, the
    13 features of each by ``tests.naive.cell_feature_row``) on the same points: CPU (all threads) and wall."""
    import pandas as pd

    from crustflow.visual import cell_features
    from tests.naive import cell_feature_row

    tile = survey_points(minutes)
    arrays = (tile.x, tile.y, tile.z, tile.red, tile.green, tile.blue)
    cell_features(*(a[:1000] for a in arrays))                     # kernels loaded
    cells = cell_features(*arrays)
    ours_cpu, ours_wall = _median_cpu_wall(lambda: cell_features(*arrays), repeats)
    frame = pd.DataFrame({"x": tile.x, "y": tile.y, "z": tile.z, "r": tile.red.astype(float), "g": tile.green.astype(float),
                          "b": tile.blue.astype(float)})
    frame["ix"] = np.floor(frame.x / 0.1).astype(int)
    frame["iy"] = np.floor(frame.y / 0.1).astype(int)

    def grouped():
        groups = frame.groupby(["ix", "iy"])
        sizes = groups.size()
        big = sizes[sizes >= 50].index
        kept = frame.set_index(["ix", "iy"]).loc[big].reset_index()
        return kept.groupby(["ix", "iy"]).apply(
            lambda g: pd.Series(cell_feature_row(g.x.values, g.y.values, g.z.values, g.r.values, g.g.values, g.b.values)),
            include_groups=False)

    theirs = grouped()
    assert len(theirs) == int(cells.valid.sum())                 # the same cells, so the same work
    pandas_cpu, pandas_wall = _median_cpu_wall(grouped, repeats)
    return {"points": len(tile), "features_s": ours_wall, "pandas_s": pandas_wall, "features_cpu_s": ours_cpu,
            "pandas_cpu_s": pandas_cpu, "features_vs_pandas": pandas_wall / ours_wall,
            "features_vs_pandas_cpu": pandas_cpu / ours_cpu}


def main(argv=None) -> dict:
    from crustflow.visual import ZETA9, cell_features
    from crustflow.visual.classifier import fit_svm
    from crustflow.visual.features import feature_matrix

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=5.0, help="minutes of full-rate survey to featurise")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--peer-minutes", type=float, default=0.0, help="minutes of points for the pandas peer (0: none)")
    args = parser.parse_args(argv)
    tile = survey_points(args.minutes)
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
    if args.peer_minutes > 0:
        out["peer"] = peer = pandas_peer(args.peer_minutes, args.repeats)
        print(f"cell features vs a pandas groupby on {peer['points']:,} points: {peer['features_vs_pandas_cpu']:.0f}x in CPU "
              f"({peer['features_cpu_s']:.3f} vs {peer['pandas_cpu_s']:.2f} s), {peer['features_vs_pandas']:.0f}x in wall "
              f"({peer['features_s']:.3f} vs {peer['pandas_s']:.2f} s) (target >= 30x)")
    print(f"inference on {len(big):,} cells ({out['support_vectors']} support vectors): folded {folded * 1e3:.1f} ms, "
          f"sklearn predict {sklearn * 1e3:.1f} ms, ratio {out['speedup']:.0f}x (target >= 10x)")
    return out


if __name__ == "__main__":
    main()
