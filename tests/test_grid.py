"""The cell classifier (crustflow.grid) against a plain dictionary of cells."""
import warnings

import numpy as np

from crustflow.classes import INVALID
from crustflow.grid import cell_classifier, cell_index


def test_cell_classifier_is_a_dictionary_lookup_of_the_cells_last_code_wins_unknown_and_non_finite_invalid():
    rng = np.random.default_rng(1)
    ix, iy, codes = rng.integers(-50, 50, 5000), rng.integers(-50, 50, 5000), rng.integers(0, 3, 5000)
    lookup = dict(zip(zip(ix.tolist(), iy.tolist()), codes.tolist()))       # a cell given twice: its last code
    x, y = rng.uniform(-6, 6, 20000), rng.uniform(-6, 6, 20000)
    x[:5] = [np.nan, np.inf, -np.inf, 1e30, -1e30]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)                     # NaN cast to an index
        cx, cy = cell_index(x, y, 0.1)
        got = cell_classifier(ix, iy, codes, 0.1)(x, y)
    expected = np.array([lookup.get(key, INVALID) for key in zip(cx.tolist(), cy.tolist())], np.int8)
    assert got.dtype == np.int8 and np.array_equal(got, expected)
    assert (got[:5] == INVALID).all() and 0.1 < (got == INVALID).mean() < 0.9
    assert cell_classifier(ix[:0], iy[:0], codes[:0], 0.1)(x[5:8], y[5:8]).tolist() == [INVALID] * 3
