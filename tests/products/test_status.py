"""`crustflow status`'s per-dive states from the stage counts."""
from crustflow.products.status import _watch
from crustflow.products.watch_state import WAITING_FOR_MODEL


def test_stale_sections_are_done_sections_not_more_of_them():
    done = {stage: {"done": 3, "failed": 0, "pending": 0, "stale": 3} for stage in ("visual", "acoustic", "fusion")}
    assert _watch(None, True, done, has_model=False) is None          # processed, if stale: not waiting for a model
    todo = {**done, "fusion": {"done": 1, "failed": 0, "pending": 2, "stale": 0}}
    assert _watch(None, True, todo, has_model=False)["state"] == WAITING_FOR_MODEL
