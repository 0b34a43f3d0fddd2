"""The benchmark suite's smoke version, so that its code cannot rot (the figures come from `make bench`)."""
import pytest

pytestmark = pytest.mark.timeout(900)


def test_the_end_to_end_suite_runs_on_a_tiny_dive(sim_model, tmp_path):
    from benchmarks import bench_e2e

    out = bench_e2e.main(["--minutes", "1", "--decimate", "16", "--repeats", "1", "--work", str(tmp_path),
                          "--model", str(sim_model), "--peer-minutes", "0.1"])
    p = out["process"]
    assert p["seconds"] > p["floor_seconds"] > 0 and p["realtime_factor"] > 0 and p["peak_rss_mib_per_worker"] > 50
    assert set(p["stage_seconds"]) == {"visual", "acoustic", "fusion"} and p["sections"] >= 1
    assert out["ingest"]["mb_s"] > 0 and out["ingest"]["copy_mb_s"] > 0
    assert 0 < out["workers"]["efficiency"] < 2
    assert [r["minutes"] for r in out["scaling"]["runs"]] == [0.25, 0.5, 1.0]
    assert out["overhead"]["tasks"] > 0 and out["overhead"]["flow_s"] > 0
    peers = out["peers"]
    assert peers["features_vs_pandas"] > 1 and peers["inference_vs_sklearn"] > 1 and peers["csd_vs_scipy"] > 1


def test_the_fixed_cost_suite_runs_on_a_tiny_cruise(sim_model, tmp_path):
    from benchmarks import bench_sections

    out = bench_sections.main(["--dives", "1", "--minutes", "1", "--decimate", "16", "--work", str(tmp_path),
                               "--model", str(sim_model)])
    for mode in ("sequential", "default"):
        runs = out["modes"][mode]["runs"]
        assert runs[1.0]["section_stages"] > runs[10.0]["section_stages"] >= 3
        assert runs[1.0]["seconds"] > 0 and runs[10.0]["rerun_s"] > 0 and out["modes"][mode]["ratio"] > 0
    assert out["run"]["stages"] > 0 and out["run"]["default_s"] > 0
