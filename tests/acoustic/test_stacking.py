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


def test_normal_rows_moves_each_beam_row_to_its_depth_normal_to_the_seafloor():
    from crustflow.acoustic.picking import normal_rows

    lead, rows = 8, 120
    cos = np.array([1.0, 0.9, 0.8, 0.6])
    beam_row = lead + 40 / cos                                      # 40 rows normal to the seafloor
    frame = np.exp(-0.5 * ((np.arange(rows)[:, None] - beam_row[None, :]) / 2.0) ** 2)
    out = normal_rows(frame, cos, lead)
    np.testing.assert_array_equal(out[:, 0], frame[:, 0])           # cos 1: unchanged
    assert np.all(np.abs(np.argmax(out, axis=0) - (lead + 40)) <= 0.5)
    np.testing.assert_allclose(out[lead], frame[lead])              # the seafloor peak's row stays
    ramp = np.arange(rows, dtype=float)[:, None] * np.ones(4)      # linear between rows, the last row below
    expect = np.minimum(lead + (np.arange(rows)[:, None] - lead) / cos[None, :], rows - 1)
    np.testing.assert_allclose(normal_rows(ramp, cos, lead), np.maximum(expect, 0.0))


def _oblique_section(stack_normal_depth: bool, seed: int = 3):
    """A weak interface 50 rows (73 mm) normal to the seafloor under pings whose refracted angle varies from ping
    to ping (cos 0.75-1: 50-67 rows along the beam), one ping per column, no own peaks; the stacked picker's
    depth along the beam per ping against the truth, in rows."""
    from crustflow.acoustic.picking import stacked_interface

    rng = np.random.default_rng(seed)
    lead, n, v_res = 8, 600, 0.00147
    cos = rng.uniform(0.75, 1.0, n)
    beam_row = lead + 50 / cos
    sigma = np.sqrt((4 - np.pi) / 2)
    spatial = rng.rayleigh(1.0, (ROWS, n)) + 2.0 * sigma * np.exp(-0.5 * ((np.arange(ROWS)[:, None] - beam_row) / 1.0) ** 2)
    profiles = {"depth_m": (np.arange(ROWS) - lead) * v_res, "lead_rows": lead, "quiet": rng.rayleigh(1.0, (n, QUIET_ROWS)),
                "filtered": np.zeros((ROWS, n)), "noise_floor": np.ones(n)}
    out = stacked_interface(spatial, np.arange(n), np.arange(n) * 0.01, np.zeros(n, np.int8), profiles, np.ones(n, bool),
                            Config(stack_normal_depth=stack_normal_depth), own=(np.zeros((ROWS, n)), np.zeros((ROWS, n))),
                            cos_refracted=cos)
    return out["depth_mm"] / 1000 / v_res, beam_row - lead


def test_stacking_normal_to_the_seafloor_finds_an_interface_that_the_beams_incidence_smears():
    along_beam, truth = _oblique_section(stack_normal_depth=False)
    assert np.mean(np.abs(along_beam - truth) <= 1.5) < 0.5         # stacked along the beam: mostly silent or off
    normal, truth = _oblique_section(stack_normal_depth=True)
    inner = slice(20, -20)
    assert np.mean(np.isfinite(normal[inner])) > 0.95
    assert np.all(np.abs(normal[inner] - truth[inner])[np.isfinite(normal[inner])] <= 1.5)   # depth along each beam
