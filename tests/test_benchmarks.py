"""The benchmark suite's smoke version, so that its code cannot rot (the figures come from `make bench`).

Every part of each benchmark runs once on a tiny dive; the options that only repeat a part at other sizes or
modes (more scaling sizes, the sequential mode of the section-length runs, the temporary Prefect server, whose
path `tests/test_flows.py` covers) are cut to keep the suite's time."""
import numpy as np
import pytest

pytestmark = pytest.mark.timeout(900)


def test_the_end_to_end_suite_runs_on_a_tiny_dive(sim_model, tmp_path):
    from benchmarks import bench_e2e

    out = bench_e2e.main(["--minutes", "1", "--decimate", "16", "--repeats", "1", "--work", str(tmp_path),
                          "--model", str(sim_model), "--peer-minutes", "0.1", "--scaling", "0.5",
                          "--empty-seconds", "60", "--no-prefect"])
    p = out["process"]
    assert p["seconds"] > p["floor_seconds"] > 0 and p["realtime_factor"] > 0 and p["peak_rss_mib_per_worker"] > 50
    assert set(p["stage_seconds"]) == {"visual", "acoustic", "fusion"} and p["sections"] >= 1
    assert out["ingest"]["mb_s"] > 0 and out["ingest"]["copy_mb_s"] > 0
    assert 0 < out["workers"]["efficiency"] < 2
    assert [r["minutes"] for r in out["scaling"]["runs"]] == [0.5, 1.0]
    o = out["overhead"]
    assert o["stages"] >= 3 and o["default_s"] > 0 and o["sequential_s"] > 0 and "prefect_s" not in o
    peers = out["peers"]
    assert peers["features_vs_pandas"] > 1 and peers["inference_vs_sklearn"] > 1 and peers["csd_vs_scipy"] > 1
    from benchmarks.fixed_split import OUTSIDE, fixed_cost_split        # the parts of the nearly empty run

    split = fixed_cost_split(tmp_path / "empty-60s" / "EM01.zarr")
    parts = split["parts"]
    assert {"sections' visual stage", "dive maps", "summary", "consolidated metadata", OUTSIDE} <= set(parts)
    assert parts["sections' visual stage"]["calls"] == parts["sections' fusion stage"]["calls"] == o["stages"] // 3
    assert split["total"]["cpu_s"] > sum(p["cpu_s"] for name, p in parts.items() if name != OUTSIDE) > 0
    assert split["total"]["imports_cpu_s"] > 0
    from benchmarks import bench_memory                     # the same store: its last run's waves, then per section

    w = bench_memory.waves(tmp_path / "main.zarr")
    assert w["waves_s"] > 0 and w["stage_seconds"] > 0 and w["peak_rss_mib_records"] > 50
    rows = bench_memory.main([str(tmp_path / "main.zarr"), "--sections"])["sections"]
    assert {r["stage"] for r in rows[:-2]} == {"visual", "acoustic", "fusion"} and len(rows[:-2]) == 3 * p["sections"]
    assert all(r["rss_after_mib"] > 0 and r["peak_above_mib"] >= 0 for r in rows[:-2])
    assert rows[-1]["end_rss_mib"] >= rows[-1]["after_caches_cleared_mib"] > 0 and "memo_mib" in rows[-2]


def test_the_section_length_suite_runs_on_a_tiny_cruise(sim_model, tmp_path):
    from benchmarks import bench_sections

    out = bench_sections.main(["--dives", "1", "--minutes", "1", "--decimate", "16", "--work", str(tmp_path),
                               "--model", str(sim_model), "--modes", "default"])
    assert list(out["modes"]) == ["default"]
    runs = out["modes"]["default"]["runs"]
    assert runs[1.0]["section_stages"] > runs[10.0]["section_stages"] >= 3
    assert runs[1.0]["seconds"] > 0 and runs[10.0]["rerun_s"] > 0 and out["modes"]["default"]["ratio"] > 0


def test_the_ingest_hardening_benchmark_runs_on_a_tiny_dive(tmp_path):
    from benchmarks import bench_ingest

    out = bench_ingest.main(["--minutes", "0.25", "--decimate", "16", "--repeats", "1", "--work", str(tmp_path)])
    assert out["checked_s"] > 0 and out["unchecked_s"] > 0 and out["checks_ratio"] > 0 and out["vs_copy"] > 0
    assert bench_ingest.lines(out)[0].startswith("- ingest of a 0.25-minute")


@pytest.fixture(scope="module")
def tiny_work(tmp_path_factory):
    """One work folder for the peers' smoke tests, so that they simulate the 1-minute dive once."""
    return tmp_path_factory.mktemp("bench-peers")


def test_the_acoustic_peer_gives_the_stage_s_thickness(tiny_work):
    from benchmarks import peer_acoustic

    # the hard ground: a 1-minute default dive has no gap in the interface track for the longer stacks to bridge
    # and few clutter picks for the depth support to drop, so a peer without them agreed there on every ping
    # (on this dive it agreed on 74 % of the detections)
    out = peer_acoustic.main(["--minutes", "1", "--decimate", "16", "--scenario", "hard", "--work", str(tiny_work)])
    assert out["pings"] > 1000 and 0.3 * out["pings"] < out["with_thickness"] < out["pings"]
    assert out["longer_stack"] > 50                        # the dive exercises the bridging of gaps
    # the same steps: the plain implementation measures the same pings, to a tenth of a millimetre, on the same stacks
    assert out["same_detection"] >= 0.995 and out["within_0_1mm"] >= 0.995 and out["same_stack_length"] == 1.0
    assert out["stage_cpu_s"] > 0 and out["peer_cpu_s"] > 0 and out["ratio"] > 0


def test_the_reference_script_gives_crustflow_s_transect(sim_model, tiny_work):
    from benchmarks import reference_chain

    # the acoustic peer's hard dive (its thickness is the script's): a drift of the peer from the stage shows here too
    out = reference_chain.main(["--minutes", "1", "--decimate", "16", "--scenario", "hard", "--work", str(tiny_work),
                                "--model", str(sim_model)])
    ours, theirs = out["crustflow"], out["reference"]
    for key in ("area_m2", "cover_pct_mean", "thickness_mm_mean", "total_t"):
        assert ours[key] > 0 and abs(ours[key] - theirs[key]) <= 0.01 * ours[key], key
    # the pings and their thickness: the same to 0.5 % of the pings and 0.1 % of the mean (cover and tonnes move a
    # little with the script's departures in the cells: no section margins)
    assert abs(ours["pings_with_thickness"] - theirs["pings_with_thickness"]) <= 0.005 * ours["pings_with_thickness"]
    assert abs(ours["thickness_mm_mean"] - theirs["thickness_mm_mean"]) <= 0.001 * ours["thickness_mm_mean"]
    assert out["crustflow_cpu_s"] > 0 and out["reference_cpu_s"] > 0


def test_the_long_lived_process_suite_runs_on_tiny_dives(sim_model, tmp_path):
    from benchmarks import bench_warm

    out = bench_warm.main(["--minutes", "0.5", "1", "--decimate", "16", "--repeats", "1", "--work", str(tmp_path),
                           "--model", str(sim_model)])
    assert [r["minutes"] for r in out["runs"]] == [0.5, 1.0] and out["warm_up_s"] > 0
    assert all(r["seconds"] > 0 and r["cpu_s"] > 0 and r["section_work_s"] > 0 for r in out["runs"])
    assert np.isfinite(out["loglog_slope"]) and np.isfinite(out["loglog_slope_section_work"])


def test_the_targets_section_replaces_itself(tmp_path):
    from benchmarks.bench_targets import HEADING, loglog_slope, replace_section

    results = tmp_path / "RESULTS.md"
    results.write_text("# Benchmark results\n\n## Before\n\nkept\n")
    replace_section(results, [HEADING, "", "first"])
    replace_section(results, [HEADING, "", "second"])
    text = results.read_text()
    assert text.count(HEADING) == 1 and "second" in text and "first" not in text and "kept" in text
    runs = [{"minutes": m, "seconds": 2 * m} for m in (10, 15, 30, 60)]
    assert abs(loglog_slope(runs, "seconds") - 1.0) < 1e-9 and loglog_slope(runs[:2], "seconds") is None


def test_the_targets_table_is_replaced_and_the_earlier_sessions_kept(tmp_path):
    from benchmarks import bench_targets

    results = tmp_path / "RESULTS.md"
    results.write_text("# Benchmark results\n\n## Issue #18 targets\n\nold table\n\n### Session 6\n\nwhat guided it\n")
    bench_targets.replace_section(results, ["## Issue #18 targets", "", "new table"])
    text = results.read_text()
    assert "new table" in text and "old table" not in text and text.index("new table") < text.index("### Session 6")
    kept = bench_targets.history(text)
    assert kept.startswith(bench_targets.HISTORY) and "what guided it" in kept and "new table" not in kept
