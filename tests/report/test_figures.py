"""The report's figures say what they draw: a clipped colour scale, every shaded band in a legend off the data."""
import numpy as np
import pytest

from crustflow.config import Config
from crustflow.errors import ConfigError
from crustflow.report.build import map_caption
from crustflow.report.figures import colour_extend, colour_limits, sample_profiles_figure


def test_a_clipped_colour_scale_has_arrows_on_the_clipped_sides_and_its_caption_says_so():
    values = np.array([37.0, 51.0, 60.0, 80.0, 84.0, np.nan])
    assert colour_extend(values, 51.0, 80.0) == "both"
    assert colour_extend(values, 30.0, 80.0) == "max" and colour_extend(values, 51.0, 90.0) == "min"
    assert colour_extend(values, 30.0, 90.0) == "neither"
    assert "clipped to the 1st-99th percentile" in map_caption("thickness_mm", Config().report_colour_percentiles)
    assert "clipped" not in map_caption("cover_pct", (1.0, 99.0))       # drawn 0-100 %: nothing clipped


def test_the_colour_scale_and_its_caption_follow_the_configured_percentiles():
    values = np.append(np.arange(101.0), np.nan)
    assert colour_limits(values, None, Config().report_colour_percentiles) == (1.0, 99.0)
    assert colour_limits(values, (0, 100), (5.0, 95.0)) == (0, 100)            # fixed limits (cover) stand
    percentiles = Config.from_mapping({"report_colour_percentiles": [2.5, 90]}).report_colour_percentiles
    assert colour_limits(values, None, percentiles) == (2.5, 90.0)
    assert "clipped to the 2.5th-90th percentile" in map_caption("thickness_mm", percentiles)
    for bad in ([99, 1], [-1, 50], [50, 101], [5, 5]):
        with pytest.raises(ConfigError, match="report_colour_percentiles"):
            Config.from_mapping({"report_colour_percentiles": bad})


def test_sample_profiles_name_every_band_in_a_legend_off_the_data():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-1, 1, 500), rng.uniform(-1, 1, 500)
    thickness = rng.normal(65, 5, 500)
    row = {"sample_id": "S1", "n": 500, "x": 0.0, "y": 0.0, "thickness_mm": 70.0, "min_mm": 50.0, "max_mm": 80.0,
           "estimate_mm": 65.0, "se_mm": 1.0, "verdict": "agrees", "z": 1.0}
    fig = sample_profiles_figure([row], x, y, thickness, 1.0)
    [ax] = [a for a in fig.axes if a.get_visible()]
    legend = ax.get_legend()
    labels = [t.get_text() for t in legend.get_texts()]
    assert any(label.startswith("measured range 50.0-80.0 mm") for label in labels) and len(labels) == 4
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    assert not legend.get_window_extent(renderer).overlaps(ax.get_window_extent(renderer))
