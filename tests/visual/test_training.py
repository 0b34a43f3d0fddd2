"""Training, model files, inference and the visual stage of `process`, on a small simulated cruise."""
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from crustflow.cli import app
from crustflow.stages.ingest import ingest
from crustflow.store import CruiseStore
from crustflow.simulate import simulate_cruise
from crustflow.stages.visual import dive_cells, label_cells
from crustflow.visual.classifier import fit_svm
from crustflow.visual.features import ZETA9, feature_matrix
from crustflow.visual.selection import make_split, select
from crustflow.pipeline import process_section
from crustflow.products.summary import process_cruise
from crustflow.stages.training import list_models, load_model, train_model
from crustflow.stages.visual import open_section_cells
from crustflow.visual.classify import classify_cells, percent_cover
from crustflow.config import Config


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("visual")
    cruise = simulate_cruise(root / "in", "TV", dives=2, minutes=4, seed=4, decimate=8, labels=True)
    with open(cruise / "cruise.toml", "a") as stream:        # small splits keep the search fast
        stream.write("\n[constants]\ntrain_cells = 600\ntest_cells = 600\n")
    ingest(cruise, root / "TV.zarr")
    return CruiseStore(root / "TV.zarr")


def test_sections_partition_the_dive_cells(store):
    cells = dive_cells(store, "TV-D02")
    keys = list(zip(cells.ix.values.tolist(), cells.iy.values.tolist()))
    assert len(keys) == len(set(keys))                            # every cell once, in one section
    points = store.points("TV-D02")
    from crustflow.visual import cell_features

    whole = cell_features(*(points[n].values for n in ("x", "y", "z", "red", "green", "blue")))
    assert set(keys) == set(zip(whole.ix.values.tolist(), whole.iy.values.tolist()))
    merged = dict(zip(keys, cells.n_points.values))
    assert all(merged[k] == n for k, n in zip(zip(whole.ix.values.tolist(), whole.iy.values.tolist()), whole.n_points.values))


def test_folded_labels_equal_sklearn_on_every_cell_of_a_dive(store):
    cells = dive_cells(store, "TV-D02")
    labels = label_cells(cells, store.labels_geojson("TV-D02"))
    x = feature_matrix(cells, ZETA9)
    ok = cells.valid.values
    train = ok & (labels >= 0)
    model = fit_svm(x[train], labels[train], ZETA9, kernel="poly", C=2.0, coef0=1.0)
    ours = model.predict(x[ok])
    theirs = model._sklearn.predict((x[ok] - model.mean) / model.scale)
    assert ok.sum() > 2000 and np.array_equal(ours, theirs)


def test_split_rules():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(30000, 13)), rng.integers(0, 3, 30000)
    split = make_split(x, y, None, None, Config(), rng)
    assert len(split.train[1]) == 5000 and len(split.test[1]) == 5000 and split.cv_is_test
    assert "stands in" in split.note
    small = make_split(x[:3000], y[:3000], x[3000:4000], y[3000:4000], Config(), rng)
    assert len(small.train[1]) == 1500 and len(small.cv[1]) == 1000 and not small.cv_is_test and "half" in small.note


@pytest.fixture(scope="module")
def trained(store):
    return train_model(store, "TV-D02", cv_dive="TV-D01", name="m-test", search="quick", scheduler="threads")


def test_train_stores_a_scored_model(store, trained):
    m = trained.metadata
    assert m["name"] == "m-test" and m["training_dive"] == "TV-D02" and not m["cv_is_test_split"]
    for which in ("train", "test", "cv"):
        s = m["scores"][which]
        assert set(s) >= {"crust_f1", "crust_precision", "crust_recall", "accuracy", "confusion"}
        assert np.array(s["confusion"]).shape == (3, 3) and np.array(s["confusion"]).sum() == s["n"]
    assert m["scores"]["cv"]["crust_f1"] > 0.8
    assert m["before"]["features"] == list(ZETA9) and "cv" in m["zeta9_tuned"]
    families = {r["family"] for r in m["feature_search"]}
    assert families == {"image", "bathymetric", "mixed"}
    assert {r["kernel"] for r in m["hyper_search"]} == {"poly", "rbf", "linear"}
    assert m["config_hash"] == store.config().config_hash()
    loaded = load_model(store, "m-test")
    assert loaded.features == trained.features and [r["name"] for r in list_models(store)][0] == "m-test"


def test_model_trained_on_one_store_applies_to_another(store, trained, tmp_path):
    path = trained.save(tmp_path / "exported")
    model = load_model(store, str(path))
    cells = classify_cells(dive_cells(store, "TV-D01"), model, probabilities=True)
    assert set(np.unique(cells.class_code.values)) <= {-1, 0, 1, 2}
    ok = cells.class_code.values >= 0
    assert np.allclose(cells.probability.values[ok].sum(1), 1.0)
    assert 0 <= percent_cover(cells) <= 100


def test_process_writes_section_cells(store, trained):
    records = [process_section(store, "TV-D01", k, "visual", model="m-test")
               for k in range(store.sections("TV-D01").sizes["section"])]
    assert all(r["status"] == "done" and r["model"].startswith("m-test@") for r in records)
    ds = open_section_cells(store, "TV-D01", 0)
    assert ds.class_code.chunks is None and ds.attrs["model"] == "m-test"      # packed (#18): read whole, small
    assert ds.slope_deg.attrs["units"] == "deg" and "config_hash" in ds.attrs
    assert records[0]["summary"]["cover_pct"] == pytest.approx(percent_cover(ds.load()))
    assert process_section(store, "TV-D01", 0, "visual", model="m-test")["skipped"]


def test_cli_models_and_figures(store, trained, tmp_path):
    from crustflow.products.training_figures import training_figures

    paths = training_figures(store, trained, tmp_path / "fig")
    assert all(p.exists() and p.stat().st_size > 10_000 for p in paths) and len(paths) == 4
    result = CliRunner().invoke(app, ["models", "--store", str(store.path), "--json"])
    assert result.exit_code == 0 and json.loads(result.output)[0]["name"] == "m-test"


def test_selection_runs_on_a_dask_cluster(store):
    from distributed import Client, LocalCluster

    cells = dive_cells(store, "TV-D02")
    labels = label_cells(cells, store.labels_geojson("TV-D02"))
    split = make_split(feature_matrix(cells), labels, None, None,
                       Config(train_cells=300, test_cells=300), np.random.default_rng(1))
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None) as cluster:
        with Client(cluster) as client:
            report = select(split, "quick", scheduler=cluster.scheduler_address)
            assert len(client.scheduler_info()["workers"]) == 2
    assert report["winner"]["cv"]["crust_f1"] > 0.5


def test_process_cli_runs_both_stages_and_frames_draws_them(store, trained, tmp_path):
    from crustflow.stages.acoustic import open_section_pings

    runner = CliRunner()
    # one dive of two: the summary stands on part of the cruise, which exits 3 unless --allow-partial (#15)
    partial = runner.invoke(app, ["process", "--store", str(store.path), "--dive", "TV-D01", "--model", "m-test"])
    assert partial.exit_code == 3, partial.output
    result = runner.invoke(app, ["process", "--store", str(store.path), "--dive", "TV-D01", "--model", "m-test",
                                 "--allow-partial"])
    assert result.exit_code == 0, result.output
    assert "0 failed" in result.output and "cruise:" in result.output
    pings = open_section_pings(store, "TV-D01", 0)
    assert {"thickness_mm", "footprint_class", "quality", "buried_crust", "hit_x"} <= set(pings.data_vars)
    assert pings.attrs["picker"] == store.config().picker == "stacked" and "config_hash" in pings.attrs
    classified = open_section_cells(store, "TV-D01", 0)
    crust_share = float((classified.class_code == 0).sum() / (classified.class_code >= 0).sum())
    measured = np.isfinite(pings.thickness_mm.values)
    assert (measured.any() or crust_share < 0.05) and np.all(pings.footprint_class.values[measured] == 0)
    figures = runner.invoke(app, ["frames", "--store", str(store.path), "--dive", "TV-D01", "--section", "0",
                                  "--out", str(tmp_path)])
    assert figures.exit_code == 0, figures.output
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["TV-D01_s00000_frame.png", "TV-D01_s00000_spatial.png"]


def test_full_search_enumerates_every_subset_of_each_family():
    from crustflow.visual.selection import all_subsets

    counts = {family: len(all_subsets(family)) for family in ("bathymetric", "image", "mixed")}
    assert counts == {"bathymetric": 15, "image": 511, "mixed": 8191 - 15 - 511}
    assert all(set(s) & {"slope_deg", "z_std_m", "roughness_mean_m", "roughness_std_m"} for s in all_subsets("mixed"))


def test_summary_after_process(store, trained):
    process_cruise(store, model="m-test")
    result = CliRunner().invoke(app, ["summary", "--store", str(store.path), "--json"])
    assert result.exit_code == 0, result.output
    facts = json.loads(result.output)
    rows = {r["dive"]: r for r in facts["transects"]}
    assert set(rows) == {"TV-D01", "TV-D02"}
    cruise = facts["cruise"]
    assert cruise["area_m2"] < sum(r["area_m2"] for r in rows.values())      # the crossing is counted once
    lin = facts["budget_linear"]
    assert lin["mass_kg_m2"]["value"] == pytest.approx(1920 * cruise["thickness_mm_mean"] / 1000 * cruise["cover_pct_mean"] / 100)
    assert lin["total_t"]["relative_pct"] == pytest.approx(27.17) and facts["budget_rss"]["total_t"]["relative_pct"] < 27.17
    # samples farther than sample_radius_m from every transect are listed, not used (#15, #16)
    assert facts["samples_estimate"]["n"] >= 2 and facts["samples_estimate"]["samples_needed"] == 269
    assert facts["samples_estimate"]["n"] + len(facts["samples_far"]) >= 7
    for key in ("area_m2", "cover_pct", "thickness_mm"):
        assert set(facts[key]) == {"mean", "sd", "uncertainty"}
    assert set(facts["mass_kg_m2"]) == {"mean", "sd", "uncertainty", "uncertainty_rss"}
    assert facts["mass_t"]["value"] == pytest.approx(cruise["total_t"])
    assert facts["cells"]["total"] == sum(facts["cells"][k] for k in ("crust", "nodules", "sediment", "invalid"))
    assert facts["pings"]["with_thickness"] <= facts["pings"]["on_crust"] <= facts["pings"]["total"]
    validation = facts["samples"]
    assert len(validation) == facts["samples_estimate"]["n"] and all(v["verdict"] for v in validation)
    assert all(v["nearest_ping_m"] > facts["config"]["sample_radius_m"] for v in validation if v["verdict"] == "too far")
    judged = [v for v in validation if v["verdict"] in ("agrees", "disagrees")]
    assert all(v["min_mm"] <= v["median_mm"] <= v["max_mm"] and v["se_mm"] > 0 for v in judged)
    assert sum(facts["sample_bias"]["verdicts"].values()) == len(validation)
    table = CliRunner().invoke(app, ["summary", "--store", str(store.path)])
    assert table.exit_code == 0 and "Table 4.3" in table.output


def _metadata(cv_f1: float, confusion, candidate_f1: float = 0.95, crust_recall: float = 0.99,
              crust_precision: float = 0.99) -> dict:
    cv = {"crust_f1": cv_f1, "crust_recall": crust_recall, "crust_precision": crust_precision, "confusion": confusion}
    return {"scores": {"cv": cv}, "cv_dive": "B", "cv_is_test_split": False, "selection": {"feature_set_on": "test"},
            "feature_search": [{"features": ["a"], "kernel": "poly", "family": "image", "cv_crust_f1": candidate_f1}],
            "hyper_search": [{"features": ["a"], "kernel": "rbf", "stage": "grid", "test_crust_f1": 0.99}]}


def test_train_warns_when_another_candidate_scores_better_on_cv():
    from crustflow.stages.training import training_checks

    fine = [[100, 0, 0], [0, 100, 0], [0, 0, 100]]
    checks = training_checks(_metadata(0.90, fine), Config())
    assert checks["better_on_cv"]["cv_crust_f1"] == 0.95 and checks["kept_cv_crust_f1"] == 0.90
    assert training_checks(_metadata(0.94, fine), Config())["better_on_cv"] is None        # within the margin
    assert training_checks({**_metadata(0.90, fine), "cv_is_test_split": True}, Config())["better_on_cv"] is None
    output = _printed_checks(checks)
    assert "0.900" in output and "0.950" in output and 'selection_split = "cv"' in output and "[constants]" in output


def test_no_better_on_cv_warning_when_the_feature_set_was_already_chosen_on_cv():
    from crustflow.stages.training import training_checks

    fine = [[100, 0, 0], [0, 100, 0], [0, 0, 100]]
    chosen_on_cv = {**_metadata(0.90, fine), "selection": {"feature_set_on": "cv"}}
    assert training_checks(chosen_on_cv, Config())["better_on_cv"] is None


def test_better_on_cv_compares_only_the_feature_search_finalists():
    from crustflow.stages.training import training_checks

    fine = [[100, 0, 0], [0, 100, 0], [0, 0, 100]]
    # hyper-parameters (and the tuned zeta-9 set) are chosen on the test split whatever selection_split says
    metadata = _metadata(0.90, fine, candidate_f1=0.85)
    metadata["hyper_search"].append({"features": ["a"], "kernel": "rbf", "stage": "random", "cv_crust_f1": 0.99})
    metadata["zeta9_tuned"] = {"cv": {"crust_f1": 0.99}}
    assert training_checks(metadata, Config())["better_on_cv"] is None
    metadata["feature_search"].append({"features": ["a", "b"], "kernel": "poly", "family": "mixed", "cv_crust_f1": 0.97})
    assert training_checks(metadata, Config())["better_on_cv"]["cv_crust_f1"] == 0.97


def test_train_warns_of_each_class_cv_does_not_back_and_says_crust_stands():
    from crustflow.stages.training import training_checks

    checks = training_checks(_metadata(0.996, [[2904, 19, 5], [0, 0, 0], [1, 351, 121]]), Config())
    assert [(w["code"], w["n"]) for w in checks["weak_classes"]] == [(1, 0), (2, 473)]
    assert checks["weak_classes"][1]["recall_pct"] == pytest.approx(25.6, abs=0.1) and checks["crust_ok"]
    output = _printed_checks(checks)
    assert "the nodules map is not validated" in output and "CV recall of 26 %" in output
    assert "351 as nodules" in output and output.count("crust results (cover, thickness, tonnes) are unaffected") == 2
    bad_crust = training_checks(_metadata(0.5, [[10, 90, 0], [0, 100, 0], [0, 0, 100]], crust_recall=0.1), Config())
    assert not bad_crust["crust_ok"] and "unaffected" not in _printed_checks(bad_crust)


def test_crust_results_are_said_unaffected_only_at_90_pct_crust_recall_and_precision():
    from crustflow.stages.training import training_checks

    nodules_weak = [[55, 20, 25], [40, 30, 30], [0, 0, 100]]
    middling = training_checks(_metadata(0.55, nodules_weak, crust_recall=0.55, crust_precision=0.55), Config())
    assert [w["code"] for w in middling["weak_classes"]] == [1] and not middling["crust_ok"]
    output = _printed_checks(middling)
    assert "unaffected" not in output and "crust CV recall 55 %, precision 55 %" in output
    good = training_checks(_metadata(0.95, nodules_weak, crust_recall=0.92, crust_precision=0.90), Config())
    assert good["crust_ok"] and "unaffected: crust CV recall 92 %, precision 90 %" in _printed_checks(good)


def _printed_checks(checks: dict) -> str:
    from crustflow import cli

    with cli.console.capture() as captured:
        cli._print_training_checks(checks)
    return " ".join(captured.get().split())
