"""The acoustic frame's numba kernels (issue #18) against scipy.ndimage / numpy on small data: the same
results to the last bit, edges and ties included."""
import numpy as np
import pytest
from scipy import ndimage

from crustflow.acoustic import _kernels, filters, picking
from crustflow.acoustic.csd import first_echo
from crustflow.acoustic.footprint import terrain_from_points
from crustflow.config import Config
from crustflow.errors import CrustflowError
from tests import naive

SHAPES = [(1, 1), (1, 6), (2, 3), (7, 4), (31, 17)]


@pytest.mark.parametrize("size", [(3, 3), (5, 1), (1, 5), (3, 1), (5, 3), (7, 7)])
def test_median_filter_is_scipys(size):
    rng = np.random.default_rng(0)
    for shape in SHAPES:
        for values in (rng.integers(0, 4, shape).astype(float), rng.normal(0, 1, shape)):   # ties, then none
            assert np.array_equal(filters.median_filter(values, size), ndimage.median_filter(values, size=size))


def test_median_filter_rejects_an_even_window():
    with pytest.raises(Exception, match="odd"):
        filters.median_filter(np.ones((4, 4)), (2, 3))


@pytest.mark.parametrize("rect", [(11, 6), (6, 11), (1, 1), (2, 2), (4, 1), (3, 5)])
def test_binary_closing_is_scipys(rect):
    rng = np.random.default_rng(1)
    for shape in [*SHAPES, (12, 40), (40, 9)]:               # some smaller than the rectangle
        for share in (0.2, 0.5, 0.8):
            binary = rng.random(shape) < share
            assert np.array_equal(filters.binary_closing(binary, rect),
                                  ndimage.binary_closing(binary, structure=np.ones(rect)))


def test_seafloor_peaks_are_the_argmax_and_subpixel_of_each_window():
    rng = np.random.default_rng(2)
    csd = rng.integers(0, 6, (40, 30)).astype(float)        # ties: the first of equals
    csd[3] = 1.0                                            # flat: no parabola
    start = rng.integers(0, 30, 40)
    start[:3] = [0, 29, 27]                                 # the first row, the last, a window past the end
    usable = rng.random(40) < 0.8
    row, sub = np.full(40, -1), np.full(40, np.nan)
    _kernels.seafloor_peaks(csd, start, 5, usable, row, sub)
    for p in range(40):
        if not usable[p]:
            assert row[p] == -1 and np.isnan(sub[p])
            continue
        expect = start[p] + int(np.argmax(csd[p, start[p]:start[p] + 5]))
        assert row[p] == expect and sub[p] == picking.subpixel(csd[p], expect)


def test_echo_search_is_first_echo_after_the_blank_and_counts_negative_full_scale_as_clipped():
    rng = np.random.default_rng(3)
    a = rng.normal(0, 300, (5, 3000)).astype(np.int16)
    a[:, 1800:1840] += 5000
    a[1] = 0
    a[2, 10:14] = -32768                                    # numpy's int16 abs wraps this to -32768
    a[3, 2000:2002] = 32767
    n = len(a)
    onset, peak, noise, largest, clipped = (np.empty(n, np.int64), np.empty(n), np.empty(n), np.empty(n),
                                            np.empty(n, np.int64))
    _kernels.echo_search(a, 500, 20, 1000, 0.25, 32000.0, onset, peak, noise, largest, clipped)
    ref = np.empty(n, np.int64), np.empty(n), np.empty(n)
    _kernels.first_echo(a[:, 500:], 20, 1000, 0.25, *ref)
    assert np.array_equal(onset, ref[0] + 500) and np.array_equal(peak, ref[1]) and np.array_equal(noise, ref[2])
    magnitude = np.abs(a.astype(np.int32))
    assert np.array_equal(largest, magnitude.max(axis=1)) and np.array_equal(clipped, (magnitude >= 32000).sum(axis=1))
    assert first_echo(a, 40)[2].tolist() == [False, False, True, False, False]       # saturated: 3+ clipped samples


def test_the_clipped_samples_that_flag_a_ping_saturated_are_the_configured_saturated_samples():
    a = np.random.default_rng(3).normal(0, 300, (3, 3000)).astype(np.int16)
    a[:, 1800:1840] += 5000
    a[1, 2000:2002] = 32767                                 # 2 clipped samples
    a[2, 2000:2004] = -32768                                # 4
    assert first_echo(a, 40)[2].tolist() == [False, False, True]
    assert first_echo(a, 40, config=Config(saturated_samples=2))[2].tolist() == [False, True, True]
    assert first_echo(a, 40, config=Config(saturated_samples=5))[2].tolist() == [False, False, False]


def test_echo_search_sums_exactly_as_the_plain_moving_mean_of_the_median_over_the_full_int16_range():
    # the kernel sums |a| and its median as integers: the levels must be exactly the floating-point ones
    rng = np.random.default_rng(8)
    a = rng.integers(-32768, 32768, (4, 8192), dtype=np.int16)
    a[1] = rng.normal(0, 20, 8192).astype(np.int16)
    a[1, 5000:5040] = -32768
    a[2, :2] = 0
    n = len(a)
    onset, peak, noise, largest, clipped = (np.empty(n, np.int64), np.empty(n), np.empty(n), np.empty(n),
                                            np.empty(n, np.int64))
    _kernels.echo_search(a, 3, 20, 1000, 0.25, 32767.0, onset, peak, noise, largest, clipped)
    for p in range(n):
        level = naive.first_echo_level(a[p, 3:], 20)
        assert peak[p] == level.max() and onset[p] == 3 + np.argmax(level >= 0.25 * level.max())
        assert noise[p] == pytest.approx(level[20:1000].mean(), rel=1e-12)
    assert clipped[1] == 40 and largest[1] == 32768


@pytest.mark.parametrize("shape", [(1, 3), (2, 5), (9, 1), (220, 300)])
def test_normal_rows_is_numpys_take_along_axis_interpolation(shape):
    rng = np.random.default_rng(9)
    frame = rng.gamma(2.0, 1.0, shape)
    cos = np.r_[1.0, 0.5, rng.uniform(0.5, 1.0, shape[1])][:shape[1]]
    for lead in (0, min(8, shape[0] - 1)):
        assert np.array_equal(picking.normal_rows(frame, cos, lead), naive.normal_rows(frame, cos, lead))
    with pytest.raises(CrustflowError, match="cosines"):
        picking.normal_rows(frame, np.zeros(shape[1]), 0)


def test_otsu_threshold_is_skimages_on_the_chosen_columns():
    from skimage.filters import threshold_otsu

    rng = np.random.default_rng(10)
    for t in range(40):
        shape = (int(rng.integers(1, 40)), int(rng.integers(1, 40)))
        values = [rng.normal(0, 1, shape), rng.integers(0, 5, shape).astype(float),        # ties on bin edges
                  np.log10(rng.gamma(1.0, 100.0, shape) + 1.0), np.full(shape, 0.5)][t % 4]
        columns = rng.random(shape[1]) < 0.7
        columns[0] |= not columns.any()
        assert filters.otsu_threshold(values, columns) == threshold_otsu(values[:, columns])
    with pytest.raises(CrustflowError, match="otsu_threshold"):
        filters.otsu_threshold(np.ones((3, 4)), np.zeros(4, bool))


def test_depth_window_is_numpys_gather_of_each_pings_rows():
    rng = np.random.default_rng(11)
    csd = rng.gamma(2.0, 1.0, (6, 30))
    start, use = np.array([-3, 0, 5, 25, 40, 2]), np.array([True, True, True, True, True, False])
    out = np.empty((12, 6))
    _kernels.depth_window(csd, start, use, out)
    assert np.array_equal(out, naive.depth_window(csd, start, use, 12))
    assert out[0, 0] == 0.0 and out[3, 0] == csd[0, 0] and (out[:, 4] == 0).all() and (out[:, 5] == 0).all()


def test_despike_window_is_the_despiked_piece_of_the_record():
    rng = np.random.default_rng(4)
    a = rng.normal(0, 200, (6, 120)).astype(np.int16)
    a[:, ::17] = 20000                                      # spikes
    start = np.array([-3, 0, 10, 50, 100, 119])             # windows before, at, past the record's ends
    out = np.empty((6, 25), np.float32)
    _kernels.despike_window(a, start, 4.0, 1000.0, out)
    index = start[:, None] + np.arange(25)
    piece = np.where((index >= 0) & (index < 120), a[np.arange(6)[:, None], np.clip(index, 0, 119)], 0)
    assert np.array_equal(out, naive.despike(piece, 4.0, 1000.0).astype(np.float32))


def test_csd_kernel_sums_each_window_in_tap_order():
    rng = np.random.default_rng(5)
    amplitude = rng.normal(0, 100, (3, 300)).astype(np.float32)
    kernel = rng.normal(0, 1, 64) + 1j * rng.normal(0, 1, 64)
    for shift in (1, 2, 3):
        starts = np.array([-10, 0, 250])                    # windows reading zeros before and past the record
        out = np.empty((3, 40))
        _kernels.csd_envelope(amplitude, starts, 40, shift, kernel.real.copy(), kernel.imag.copy(), out)
        assert np.array_equal(out, naive.csd_direct(amplitude, starts, 40, shift, kernel))


def test_terrain_cell_sums_are_bincounts():
    rng = np.random.default_rng(6)
    x, y = rng.uniform(-3.05, 2.0, 5000), rng.uniform(10.0, 11.3, 5000)
    z = rng.normal(-1500, 0.2, 5000)
    terrain = terrain_from_points(x, y, z, 0.1)
    ix, iy = np.floor(x / 0.1).astype(np.int64), np.floor(y / 0.1).astype(np.int64)
    shape = (ix.max() - ix.min() + 1, iy.max() - iy.min() + 1)
    flat = (ix - ix.min()) * shape[1] + (iy - iy.min())
    count = np.bincount(flat, minlength=shape[0] * shape[1]).reshape(shape)
    total = np.bincount(flat, weights=z, minlength=shape[0] * shape[1]).reshape(shape)
    assert (terrain.ix0, terrain.iy0, terrain.z_m.shape) == (ix.min(), iy.min(), shape)
    known = count > 0
    assert np.array_equal(terrain.z_m[known], total[known] / count[known])


# --- the interface picking's kernels (crustflow/acoustic/_pick_kernels.py) against the numpy code they replaced ---

def _peaky(rng, shape):
    """Values with ties (small integers), flat stretches and a few NaN."""
    values = rng.integers(0, 5, shape).astype(float)
    values[rng.random(shape) < 0.02] = np.nan
    return values


@pytest.mark.parametrize("k", [1, 2, 4, 9])
def test_peak_map_is_the_shifted_minima(k):
    rng = np.random.default_rng(7)
    assert picking.peak_map(np.ones((0, 3)), np.ones(0, bool), k).shape == (0, 3)     # numpy's edge pad raised
    for shape in [(1, 4), (2, 3), (3, 1), (5, 6), (60, 45)]:               # some shorter than the flanks
        allowed = rng.random(shape[0]) < 0.8
        for values in (_peaky(rng, shape), rng.normal(0, 1, shape), rng.normal(0, 1, shape).astype(np.float32)):
            got, expect = picking.peak_map(values, allowed, k), naive.peak_map(values, allowed, k)
            assert got.dtype == expect.dtype
            assert np.array_equal(got, expect, equal_nan=True)


def test_window_peak_is_the_first_largest_value_above_zero():
    rng = np.random.default_rng(8)
    values = _peaky(rng, (30, 50)) - 1.0                                   # zeros and negatives: no peak
    values[:, 0] = 0.0
    centre = rng.integers(0, 40, 400)                                     # some past the last row
    centre[:3] = [0, 29, 35]
    columns = rng.integers(0, 50, 400)
    for w in (0, 1, 3, 40):
        assert np.array_equal(picking.window_peak(values, centre, columns, w),
                              naive.window_peak(values, centre, columns, w))


def test_subpixel_rows_is_subpixel():
    rng = np.random.default_rng(9)
    frame = np.vstack([rng.normal(0, 1, (20, 15)), np.ones((1, 15))])    # a flat row: no parabola
    rows = np.concatenate([[0, 20, 19], rng.integers(0, 21, 200)])
    columns = rng.integers(0, 15, len(rows))
    expect = [picking.subpixel(frame[:, c], r) for r, c in zip(rows, columns)]
    assert np.array_equal(picking.subpixel_rows(frame, rows, columns), expect)


def test_depth_support_is_the_offset_sum():
    from crustflow.config import Config

    rng = np.random.default_rng(10)
    for n in (1, 7, 300):
        rows = np.where(rng.random(n) < 0.3, -1, rng.integers(20, 40, n))
        columns = rng.random(n) < 0.7
        for step, search in ((0.25, 0), (0.01, 3), (0.001, 2)):           # half 1, 25, 250 (past the frame)
            config = Config(trace_step_m=step, peak_search_px=search)
            half = max(1, int(round(config.track_support_m / step / 2)))
            assert np.array_equal(picking.depth_support(rows, columns, config),
                                  naive.depth_support(rows, columns, half, search))


def _picking_inputs(rng, n_pings=300, n_cols=120, n_rows=40):
    profile = np.abs(rng.normal(0, 1, (n_rows, n_pings))) * rng.integers(1, 4, (n_rows, n_pings))   # ties
    profile[:, :5] = 0.0                                                  # silent pings: floored denominators
    corrected = profile * np.linspace(1, 3, n_rows)[:, None]
    allowed = np.arange(n_rows) > 5
    return {"profile": profile, "corrected": corrected, "own_peaks": naive.peak_map(corrected, allowed, 4),
            "noise_floor": rng.uniform(0.1, 0.6, n_pings), "candidates": rng.random(n_pings) < 0.8,
            "col_rows": np.where(rng.random(n_cols) < 0.3, -1, rng.integers(0, n_rows, n_cols)),
            "column_of": rng.integers(0, n_cols, n_pings)}


def test_refine_pings_is_the_loop_over_pings():
    from crustflow.config import Config

    rng = np.random.default_rng(11)
    for _ in range(3):
        i = _picking_inputs(rng)
        args = (i["col_rows"], i["column_of"], i["candidates"], i["own_peaks"], i["profile"], i["corrected"],
                i["noise_floor"], 6, 0.00075, Config(min_echo_snr=3.0))
        for got, expect in zip(picking.refine_pings(*args), naive.refine_pings(*args)):
            assert got.dtype == expect.dtype and np.array_equal(got, expect, equal_nan=True)


def test_own_picks_is_the_loop_over_pings():
    from crustflow.config import Config

    rng = np.random.default_rng(12)
    for _ in range(3):
        i = _picking_inputs(rng)
        n, n_cols = len(i["candidates"]), len(i["col_rows"])
        stacked = np.abs(rng.normal(0, 1, (40, n_cols)))
        stacked[:, :3] = 0.0
        profiles = {"filtered": i["profile"], "noise_floor": i["noise_floor"], "lead_rows": 6,
                    "depth_m": np.arange(40) * 0.00075}
        scale = rng.integers(-1, 3, n_cols)
        outs = [{"depth_mm": np.full(n, np.nan), "snr": np.full(n, np.nan), "ratio": np.full(n, np.nan),
                 "reason": np.where(i["candidates"], 4, 0).astype(np.int8), "stack_length_m": np.full(n, np.nan),
                 "own_snr": np.full(n, np.nan)} for _ in range(2)]
        rest = (i["column_of"], i["col_rows"], picking.column_stack_m(i["col_rows"], scale, (0.2, 0.5, 1.0)), stacked, stacked * 3, profiles,
                (i["corrected"], i["own_peaks"]), Config(own_pick_snr=4.0))
        for ping_cos in (None, rng.uniform(0.5, 1.0, n)):              # frames at depth along the beam, or normal
            outs = [{k: np.full_like(v, np.nan) if v.dtype.kind == "f" else np.where(i["candidates"], 4, 0).astype(np.int8)
                     for k, v in outs[0].items()} for _ in range(2)]
            picking.own_picks(outs[0], np.flatnonzero(i["candidates"]), *rest, ping_cos=ping_cos)
            naive.own_picks(outs[1], i["candidates"], *rest, ping_cos=ping_cos)
            for key in outs[0]:
                assert np.array_equal(outs[0][key], outs[1][key], equal_nan=True), key
