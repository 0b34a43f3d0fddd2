"""The summary and the report say how the model that classified the dives was validated, also when it was given by
path from elsewhere, and never take a model of the same name for it (session 10, a new user's trial)."""
import numpy as np

from crustflow import pipeline
from crustflow.products.summary import model_confusion
from crustflow.report.build import classifier_card
from crustflow.stages.inputs import model_ref
from tests.builders import quick_model
from tests.conftest import SIM_CRUISE, fresh_store

DIVE = f"{SIM_CRUISE}-D01"
CONFUSION = [[50, 3, 2], [4, 30, 1], [2, 2, 40]]


def _validated_model(path, created):
    from crustflow.visual.classifier import fit_svm
    from crustflow.visual.features import ZETA9

    y = np.repeat(np.arange(3), 60).astype(np.int8)
    x = np.random.default_rng(0).normal(size=(len(y), len(ZETA9))) + y[:, None]
    metadata = {"name": "m", "created": created, "training_dive": "OTHER-D09", "cv_dive": "OTHER-D10",
                "scores": {"cv": {"confusion": CONFUSION, "crust_f1": 0.9, "n": 144}}}
    return fit_svm(x, y, ZETA9, kernel="poly", C=2.0, metadata=metadata).save(path)


def test_a_model_given_by_path_is_described_by_the_copy_processing_keeps(sim_cruise, tmp_path):
    store, _ = fresh_store(sim_cruise, tmp_path, "s")
    elsewhere = _validated_model(tmp_path / "elsewhere" / "m", "2026-01-01T00:00:00+00:00")
    quick_model(store, f"{SIM_CRUISE}-D02", "m")               # the store's own model of the same name, not it
    pipeline.run_waves(store, [DIVE], model=str(elsewhere))
    used = model_confusion(store, [DIVE])
    assert used is not None and used["model"] == model_ref(elsewhere) and used["confusion"] == CONFUSION
    assert used["validated_on"] == "OTHER-D10"
    card = classifier_card(store, [DIVE])
    assert "OTHER-D09" in card and "poly kernel" in card and "not kept" not in card
    # results processed before the copy was kept: the store's model of that name is not taken for it
    from crustflow.store import layout

    layout.model_card(store.path, model_ref(elsewhere)).unlink()
    assert model_confusion(store, [DIVE]) is None
    assert "its attributes were not kept" in classifier_card(store, [DIVE])
