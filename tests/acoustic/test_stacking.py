"""The stacked picker's longer stacks across gaps in the interface track (issue 14): a weak interface that the
0.2 m stack cannot see is found by a longer one where the track continues on both sides, and nothing is
found where there is no interface, or only clutter off the track."""
import numpy as np
import pytest

from crustflow.acoustic.picking import bridge_guide, column_stack_m, multiscale_track
from crustflow.config import Config

ROWS, QUIET_ROWS, COLUMNS, ROW = 120, 40, 700, 60          # 7 m of trace at 0.01 m; the interface at row 60


def frame(weak_amplitude: float, weak: slice, *, clutter_row: int | None = None, seed: int = 0):
    """A spatial frame of Rayleigh noise (an envelope's) with an interface echo (3 rows wide) at ``ROW``: strong
    (8 noise sigmas in a single column) outside ``weak``, ``weak_amplitude`` inside; optional coherent clutter
    of 0.8 sigmas at ``clutter_row`` inside ``weak``. Returns (spatial (row, column), quiet (row, column))."""
    rng = np.random.default_rng(seed)
    spatial = rng.rayleigh(1.0, (ROWS, COLUMNS))
    quiet = rng.rayleigh(1.0, (QUIET_ROWS, COLUMNS))
    sigma = np.sqrt((4 - np.pi) / 2)                                # of Rayleigh(1)
    amplitude = np.full(COLUMNS, 8.0 * sigma)
    amplitude[weak] = weak_amplitude * sigma
    shape = np.exp(-0.5 * ((np.arange(ROWS) - ROW) / 1.0) ** 2)[:, None]
    spatial += shape * amplitude[None, :]
    if clutter_row is not None:
        bump = np.zeros(COLUMNS)
        bump[weak] = 0.8 * sigma
        spatial += np.exp(-0.5 * ((np.arange(ROWS) - clutter_row) / 1.0) ** 2)[:, None] * bump[None, :]
    return spatial, quiet


def track(spatial, quiet, **constants):
    config = Config(**constants)
    allowed = np.arange(ROWS) >= 10
    return multiscale_track(spatial, quiet, allowed, np.ones(COLUMNS, bool), config)


WEAK = slice(250, 400)                                              # 1.5 m, shorter than stack_bridge_m (2 m)


def test_a_weak_interface_silent_in_the_short_stack_is_found_by_a_longer_one_on_the_track():
    spatial, quiet = frame(0.8, WEAK)
    inner = slice(WEAK.start + 30, WEAK.stop - 30)                  # away from the strong ends' smear
    short_rows, *_ = track(spatial, quiet, stack_long_m=())
    assert np.mean(short_rows[inner] >= 0) < 0.2                    # the 0.2 m stack is (mostly) silent there
    rows, stacked, snr, scale = track(spatial, quiet)
    assert np.mean(rows[inner] >= 0) > 0.95
    picked = rows[inner][rows[inner] >= 0]
    assert np.all(np.abs(picked - ROW) <= 1)
    silent = short_rows[inner] < 0
    assert np.all(scale[inner][silent] >= 1) and np.all(scale[inner][~silent] == 0)   # longer stacks fill the gaps
    assert np.all(snr[rows[inner][rows[inner] >= 0], np.arange(inner.start, inner.stop)[rows[inner] >= 0]]
                  >= Config().min_interface_snr)
    np.testing.assert_array_equal(rows[:200], short_rows[:200])     # where the short stack sees it, it is kept


@pytest.mark.parametrize("case", ["no interface", "clutter off the track", "gap too long"])
def test_no_interface_or_clutter_or_a_long_gap_stays_silent(case):
    weak = slice(150, 500) if case == "gap too long" else WEAK     # 3.5 m: longer than stack_bridge_m
    amplitude = 0.8 if case == "gap too long" else 0.0      # found in a 1.5 m gap (the test above)
    spatial, quiet = frame(amplitude, weak, clutter_row=30 if case == "clutter off the track" else None)
    inner = slice(weak.start + 30, weak.stop - 30)
    if case == "clutter off the track":                             # the clutter does stand out in a long stack
        _, _, snr_long, _ = track(spatial, quiet, stack_m=1.0, stack_long_m=())
        assert np.median(snr_long[30, inner]) > Config().min_interface_snr
    short_rows, *_ = track(spatial, quiet, stack_long_m=())
    assert np.all(short_rows[inner] < 0)                            # nothing to hold on to in the gap
    rows, _, _, scale = track(spatial, quiet)
    assert np.all(rows[inner] < 0) and np.all(scale[inner] < 0)


def test_bridge_guide_interpolates_short_gaps_between_agreeing_ends_only():
    rows = np.array([10, -1, -1, 13, -1, -1, -1, -1, -1, -1, 20, -1, -1, 30, -1, 20])
    guide = bridge_guide(rows, max_gap=4, max_step=3)
    np.testing.assert_allclose(guide[:4], [-1, 11, 12, -1])         # a 3-column gap, bridged linearly
    assert np.all(guide[4:10] == -1)                                # a 7-column gap is too long
    assert np.all(guide[11:13] == -1) and guide[14] == -1           # ends 10 rows apart: not bridged
    np.testing.assert_allclose(bridge_guide(np.array([-1, -1, -1, 7, -1]), 4, 3), [-1, 7, 7, -1, 7])   # frame ends
    assert np.all(bridge_guide(np.full(5, -1), 4, 3) == -1)


def test_isolated_clutter_picks_in_a_silent_stretch_are_dropped():
    spatial, quiet = frame(0.0, WEAK)                               # no interface in the gap ...
    sigma = np.sqrt((4 - np.pi) / 2)
    for start, row in ((270, 25), (320, 35), (370, 45)):           # ... but three 5 cm inclusions, each at its depth
        spatial[row - 1:row + 2, start:start + 5] += 8.0 * sigma
    unsupported, *_ = track(spatial, quiet, stack_min_support=0.0, stack_long_m=())
    gap = slice(WEAK.start + 15, WEAK.stop - 15)
    assert (unsupported[gap] >= 0).sum() >= 10                      # the 0.2 m stack alone picks them
    rows, *_ = track(spatial, quiet)
    assert np.all(rows[gap] < 0)
    np.testing.assert_array_equal(rows[:200], unsupported[:200])    # the continuous interface keeps its picks


def test_a_pick_on_a_column_outside_the_crust_track_says_the_short_stack():
    # columns: crust on the 0.2 m stack, crust on the 1 m stack, a non-crust column's row (scale -1), no row
    lengths = (0.2, 0.5, 1.0)
    got = column_stack_m(np.array([40, 41, 42, -1]), np.array([0, 2, -1, -1], np.int8), lengths)
    np.testing.assert_array_equal(got, [0.2, 1.0, 0.2, np.nan])
