"""The detection bound's helpers (benchmarks/eval_detect_bound.py, issue 14): the SNR read at a known row counts
only a depth peak near it, and the alignment on known rows moves each column's row to one row."""
import numpy as np

from benchmarks.eval_detect_bound import shifted_to, snr_at_rows


def test_the_snr_at_a_row_is_the_largest_peak_within_one_row():
    snr = np.zeros((10, 4))
    snr[5, 0], snr[6, 1], snr[8, 2], snr[5, 3] = 7.0, 9.0, 12.0, 8.0
    peaks = snr > 0
    peaks[5, 3] = False                                             # high, but not a depth peak
    got = snr_at_rows(snr, peaks, np.array([5, 5, 5, -1, 5]), np.array([0, 1, 2, 0, 3]))
    np.testing.assert_array_equal(got, [7.0, 9.0, -np.inf, -np.inf, -np.inf])


def test_shifting_puts_each_columns_row_on_one_row():
    frame = np.zeros((20, 3))
    rows = np.array([4, 12, -1])
    frame[rows[:2], [0, 1]] = 1.0
    frame[7, 2] = 1.0
    out = shifted_to(frame, rows, 8)
    assert out[8, 0] == 1.0 and out[8, 1] == 1.0 and out.sum() == 3.0
    np.testing.assert_array_equal(out[:, 2], frame[:, 2])           # no row: unchanged
