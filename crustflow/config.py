"""Every constant of the method in one typed, validated, hashable object.

The defaults are those of ``docs/method.md`` (§0 and the stage
sections); a cruise overrides them in the ``[constants]`` table of its
``cruise.toml``.  Every result written by crustflow carries
:meth:`Config.as_record` (the values and their hash).
"""
from __future__ import annotations

import functools
import hashlib
import json
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .errors import ConfigError

_PositiveFloat = Field(gt=0)


class Config(BaseModel):
    """Constants of the crustflow method (SI units unless the name says otherwise)."""

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)

    # --- §0 constants -------------------------------------------------------
    cell_size_m: float = Field(0.10, gt=0, le=1.0, description="visual cell size (thesis 3.2)")
    section_length_m: float = Field(10.0, ge=1.0, le=1000.0, description="along-track section length (thesis 3.1)")
    sound_speed_crust_m_s: float = Field(2932.0, ge=1000.0, le=6000.0, description="thesis 3.3, 3.5")
    sound_speed_crust_sd_m_s: float = Field(179.0, ge=0.0, le=1000.0, description="1 sigma, thesis 3.5")
    sound_speed_water_m_s: float = Field(1500.0, ge=1400.0, le=1600.0, description="default when dive.toml gives none")
    attenuation_db_cm: float = Field(1.266, ge=0.0, le=10.0, description="crust attenuation, thesis 3.3")
    density_kg_m3: float = Field(1920.0, ge=500.0, le=5000.0, description="crust density, thesis 3.5")
    density_sd_kg_m3: float = Field(36.0, ge=0.0, le=1000.0, description="1 sigma, thesis 3.5")
    sample_rate_hz: float = Field(2.0e6, gt=0, le=1e8, description="probe ADC rate, thesis 3.3")
    samples_per_ping: int = Field(8192, ge=256, le=1 << 20, description="record length")
    ping_rate_hz: float = Field(20.0, gt=0, le=1000.0, description="pings per second")
    csd_band_low_hz: float = Field(70.0e3, gt=0, description="CSD band, thesis 3.3")
    csd_band_high_hz: float = Field(300.0e3, gt=0, description="CSD band, thesis 3.3")
    window_of_influence_m: float = Field(1.0, gt=0, le=20.0, description="d_th; not in the thesis: our choice")
    area_error_pct: float = Field(9.17, ge=0, le=100, description="mapped-area error, thesis 3.5")
    cover_error_pct: float = Field(10.0, ge=0, le=100, description="cover error, thesis 3.5")
    # method §5 states the relative errors as rounded percentages (6.1 = 179/2932, 1.9 ~ 36/1920); the
    # thesis's check figures (18 %, 27.2 %) are sums of these rounded values, so they are constants too.
    thickness_error_pct: float = Field(6.1, ge=0, le=100, description="crust sound-speed error, thesis 3.5")
    density_error_pct: float = Field(1.9, ge=0, le=100, description="density error, thesis 3.5")

    # --- §1 cells and features ---------------------------------------------
    min_points_per_cell: int = Field(50, ge=3, le=100000)
    section_margin_s: float = Field(5.0, ge=0, le=600, description="points read around a section to complete its edge cells")
    map_cell_size_m: float = Field(0.5, gt=0, le=10.0, description="coarse map grid (method §4)")
    section_halo_m: float = Field(3.0, ge=0, le=100.0,
                                  description="along-track reach of the neighbouring sections whose cells and pings "
                                              "a section's footprints and windows use (at least d_th)")

    # --- §2 classifier -----------------------------------------------------
    crust_class_weight: float = Field(2.0, gt=0, le=100.0)
    train_cells: int = Field(5000, ge=10)
    test_cells: int = Field(5000, ge=10)
    selection_split: Literal["test", "cv"] = Field(
        "test", description="split that chooses the feature set (hyper-parameters: always the test split); 'cv' is "
                            "the thesis, and makes the CV score optimistic")
    # what `crustflow train` warns of (not in the thesis): a kept model that CV scores worse, a class CV does not back
    cv_crust_f1_margin: float = Field(
        0.02, ge=0, le=1, description="train warns when another candidate's CV crust F1 beats the kept model's by "
                                      "more than this (the kept one chosen on selection_split = 'test')")
    cv_recall_warn_pct: float = Field(
        50.0, ge=0, le=100, description="train warns of each class whose CV recall (% of its CV cells called it) is "
                                        "below this, or which has no CV cells: its map is not validated")
    cv_crust_ok_pct: float = Field(
        90.0, ge=0, le=100, description="train says another class's CV errors leave the crust results (cover, "
                                        "thickness, tonnes) standing only when crust's CV recall and precision both "
                                        "reach this")

    # --- §3 thickness ---------------------------------------------------------
    acoustic_frame_m: float = Field(10.0, ge=1.0, le=1000.0,
                                    description="track length of one acoustic frame (thesis: one section); fixed "
                                                "multiples from the track start, independent of section_length_m")
    csd_x_shift: int = Field(2, ge=1, le=64, description="samples between CSD outputs")
    csd_window_samples: int = Field(64, ge=8, le=4096, description="CSD window (longer than the 40-sample pulse)")
    roi_lead_samples: int = Field(100, ge=0, le=1 << 16, description="region of interest starts this early")
    roi_samples: int = Field(1000, ge=64, le=1 << 20, description="CSD region of interest around the first echo")
    pulse_length_s: float = Field(20e-6, gt=0, le=1e-3)
    closing_rows: int = Field(11, ge=1, le=201)
    closing_pings: int = Field(6, ge=1, le=201)
    min_run_mm: float = Field(7.5, ge=0, le=100)
    median_filter_mm: float = Field(5.0, ge=0, le=100)
    hough_min_length_m: float = Field(0.6, gt=0, le=100)
    hough_max_gap_m: float = Field(0.1, ge=0, le=100)
    trace_step_m: float = Field(0.01, gt=0, le=1.0, description="horizontal resampling of the spatial frame")
    peak_search_px: int = Field(3, ge=0, le=50)
    thickness_min_mm: float = Field(10.0, ge=0, le=1000)
    thickness_max_mm: float = Field(300.0, gt=0, le=2000)
    echo_over_noise: float = Field(8.0, gt=0, le=1000, description="a first echo stands this far over the record's level")
    saturation_counts: int = Field(32000, ge=1, le=32767, description="|ADC counts| at which a sample is clipped")
    saturated_samples: int = Field(3, ge=1, le=1 << 20, description="a ping with this many clipped samples or more "
                                   "is flagged saturated")
    prominence_rows: int = Field(4, ge=1, le=100, description="flank over which a depth peak's prominence is measured")
    min_echo_snr: float = Field(2.0, ge=0, le=1000, description="secondary echo over the ping's noise floor to count")
    # "stacked" (default, issue 14) and "viterbi" go beyond the thesis; "hough" is eq. 3.14-3.15 as printed
    picker: Literal["hough", "viterbi", "stacked"] = "stacked"
    viterbi_penalty: float = Field(0.05, ge=0, le=100, description="continuity penalty per pixel of depth change")
    buried_min_fraction: float = Field(0.3, ge=0, le=1, description="share of a non-crust run with a second layer to flag it")
    buried_min_quality: float = Field(0.2, ge=0, le=10, description="secondary / primary amplitude of a buried layer")
    # s5 (#14): a footprint this close to a nodule or sediment cell may lie on it: its thickness must be its own echo
    class_boundary_m: float = Field(0.035, ge=0, le=1.0, description="a crust footprint within this distance of a nodule "
                                    "or sediment cell keeps a thickness only from its own echo (0: off)")
    # issue 14: pose faults per ping, silence where the interface track has no support, refraction at the seafloor
    record_blank_s: float = Field(0.5e-3, ge=0, le=1.0, description="start of each record skipped (ringing); 0.375 m of range")
    pose_clip_tolerance_deg: float = Field(0.5, ge=0, le=10, description="a gimbal reading this far past its stop is the stop")
    track_support_m: float = Field(0.5, gt=0, le=100, description="trace length over which the interface track's support is counted")
    min_track_support: float = Field(0.0, ge=0, le=1, description="share of crust columns near a pick that must have one too")
    despike_ratio: float = Field(4.0, ge=0, le=1000, description="a sample this many times both neighbours is a spike (0: off)")
    despike_floor_counts: float = Field(1000.0, ge=0, le=32767, description="and at least this many counts")
    stack_m: float = Field(0.2, gt=0, le=10, description="trace over which the stacked picker averages the spatial frame")
    # a crust column silent at stack_m is stacked again over each of these lengths in turn (its noise sigma
    # shrinks as 1/sqrt(pings)); a longer stack smooths a thickness trend over its length. (): off
    stack_long_m: tuple[float, ...] = Field((0.5, 1.0), description="stacked picker: longer stacks where a shorter one has no interface")
    # a thick crust under a weak interface leaves isolated 6-sigma clutter peaks (inclusions) on the 0.2 m track:
    # in s4's hard dive of seed 6 a 6 m stretch of such picks was 85 mm too shallow; the track needs this share
    # of the crust columns within track_support_m picked around a pick (min_track_support, if higher, wins)
    stack_min_support: float = Field(0.4, ge=0, le=1, description="stacked picker: share of crust columns near a pick that must have one too")
    stack_bridge_m: float = Field(2.0, ge=0, le=100, description="stacked picker: longest gap in the track a longer stack may fill")
    min_interface_snr: float = Field(6.0, ge=0, le=1000, description="stacked picker: interface peak in noise sigmas to count")
    own_pick_snr: float = Field(4.0, ge=0, le=1000, description="stacked picker: a ping's own peak this far over its noise floor sets its depth")
    # issue 14 (s5): along the beam the interface's delay follows each ping's incidence angle; normal to the
    # seafloor it follows the crust, so neighbouring pings stack at one depth (needs the refraction's cosines)
    stack_normal_depth: bool = Field(True, description="stacked picker: stack the profiles at depth normal to the seafloor")
    stack_normal_min_cos: float = Field(0.5, gt=0, le=1, description="stacked picker: refraction cosines under this are "
                                        "taken as this (pings within a few degrees of the critical angle)")
    refraction: bool = Field(True, description="thickness normal to the seafloor after Snell refraction (needs the terrain)")

    # --- §4-6 fusion, uncertainty, validation -------------------------------
    fusion_weights: Literal["normalised", "thesis"] = "normalised"
    window_centres: Literal["pings", "thickness_pings"] = Field(
        "pings", description="moving-window positions: every ping footprint (default), or only pings with a thickness "
                             "(thesis 3.4 as printed; biases cover upwards)")
    error_combine: Literal["linear", "rss"] = "linear"
    sample_radius_m: float = Field(1.0, gt=0, le=1000,
                                   description="pings within this distance validate a sample (thesis 4.4.1: 10 m)")
    sample_thickness_sd_mm: float = Field(5.0, gt=0, le=500, description="1 sigma of a sample's own thickness; not in "
                                                                          "the thesis")
    sample_min_pings: int = Field(3, ge=1, le=100000, description="fewer measured pings near a sample: no verdict")
    simulated_sampling_repeats: int = Field(50, ge=1, le=100000)
    sample_bias_level: float = Field(0.95, gt=0, lt=1, description="level of the Student-t interval of the cruise's "
                                     "sample bias; one that excludes 0 is significant, and the summary doubtful")
    # --- what makes an estimate partial beyond missing files and sections (README "Exit codes"; not in the thesis)
    partial_unseen_area_pct: float = Field(
        1.0, ge=0, le=100, description="a dive is partial when more of its valid cells than this (%) lie beyond d_th "
                                       "along track of every usable ping (one with a footprint and an echo): pings "
                                       "flagged bad_pose, dropped or without an echo leave their stretch unmeasured")
    partial_outside_pings_pct: float = Field(
        1.0, ge=0, le=100, description="a dive is partial when more of its ingested pings than this (%) lie outside "
                                       "its sections (before the navigation's first fix or after its last)")
    partial_unknown_crust_pct: float = Field(
        50.0, ge=0, le=100, description="a dive is partial when more of the crust cells in its area than this (%) have "
                                        "no thickness measured within d_th (their windows' mass is taken from the "
                                        "transect's measured windows; the "
                                        "hard scenario's 10-minute dive has 29 %)")
    partial_unclassified_pct: float = Field(
        1.0, ge=0, le=100, description="a dive is partial when more of its cells with enough points than this (%) have "
                                       "no class (tiles without colour, for a model that uses colour)")
    # --- ingest: checks across a cruise's dives (issue #15, docs/formats.md "nav.csv"; not in the thesis) -----
    dive_overlap_tolerance_s: float = Field(
        1.0, ge=0, le=3600, description="two dives of one vehicle whose navigations share more time than this overlap "
                                        "(fixes come at least every 1 s: dives that follow each other share at most one)")
    same_track_m: float = Field(
        1.0, gt=0, le=1000, description="two dives at one time whose positions at the shared fixes lie this close "
                                        "(median) are one dive delivered twice, whatever vehicles they name")
    # a positioning dropout holds the last fix while time runs on; a vehicle standing still logs its positioning's
    # noise, not one value to 0.1 mm for seconds
    nav_frozen_min_s: float = Field(10.0, gt=0, le=86400, description="fixes at one position (x and y unchanged) "
                                    "for this long or longer are a frozen navigation: flagged, and the dive partial")
    nav_frozen_max_pct: float = Field(50.0, gt=0, le=100, description="a nav.csv frozen over more of its time than "
                                      "this (%) is not a track: quarantined")
    # a lost ping file leaves a stretch of navigated track without a ping; at 20 Hz a probe pings every 0.05 s
    ping_gap_min_s: float = Field(2.0, gt=0, le=86400, description="a stretch of navigated track this long or longer "
                                  "without a ping is a gap in the pings (a ping file missing?): flagged, and the dive "
                                  "partial; gaps inside a ping file are found at ingest, with the value of that time")
    nav_area_margin_deg: float = Field(5.0, ge=0, le=180, description="fixes farther than this (degrees of longitude "
                                       "or latitude) outside the dive CRS's area of use quarantine the nav.csv "
                                       "(x and y exchanged, another CRS)")
    # --- ingest: plausibility of one file (issue #15, docs/formats.md "Errors and what is rejected"; not in the
    # thesis). Each decides what ingest quarantines; none is read by a processing stage (STAGE_CONSTANTS)
    nav_min_rate_hz: float = Field(1.0, gt=0, le=1000, description="a nav.csv with two fixes further apart than 1 / "
                                   "this (s) has a gap in its track: quarantined")
    # an AUV or ROV flies at 0.1-2 m/s: a fix implying more is a jump, not a track
    nav_max_speed_m_s: float = Field(5.0, gt=0, le=1000, description="a nav.csv fix that implies a faster move than "
                                     "this from the one before is a jump, not a track: quarantined")
    # the probe flies 1.5 m over the seafloor; 20 m is far beyond any echo it can hear
    max_probe_range_m: float = Field(20.0, gt=0, le=1000, description="a ping file whose record_delay_s puts its "
                                     "first sample farther from the probe than this (there and back at the slowest "
                                     "sound speed of sea water, 1400 m/s: 28.6 ms at 20 m) is quarantined")
    max_outside_nav_s: float = Field(10.0, ge=0, le=86400, description="a tile or ping file whose times run further "
                                     "than this past either end of the navigation is quarantined")
    # points lie within the swath (1.5 m) of the track; 25 m allows for drift
    max_track_distance_m: float = Field(25.0, gt=0, le=10000, description="a tile with a point farther than this from "
                                        "the track (the vehicle's position at the point's time, or the nearest fix) "
                                        "is quarantined, so are labels with no polygon this close to it; train says "
                                        "labels this far from every cell are of another dive or CRS")
    # vertically, a tile's points lie on the seafloor the navigation gives, z = -(depth + altitude): the pressure
    # depth is good to ~0.1 % of depth (1.5 m at 1,500 m), the DVL altitude to centimetres, the swath's cross-slope
    # adds under 1 m and a tile placed by its nearest fix (no times) up to 25 m off on a 10-20 deg flank a few
    # metres more. A flipped sign is off by twice the depth (kilometres), a depth given for an elevation or feet for
    # metres by hundreds of metres, an ellipsoid for sea level by tens: 10 m lies between the two
    max_seafloor_offset_m: float = Field(10.0, gt=0, le=10000, description="a tile whose points lie farther than this "
                                         "(median) from the seafloor the navigation gives, -(depth + altitude), is "
                                         "quarantined")
    # two ping files or tiles of a dive hold the same data twice when one has an item well inside the other's time
    # range; files that follow each other may share the instant at their boundary: a ping (half an interval apart is
    # the same ping) or, for tiles, a fix (untimed tiles take their nearest fixes' times, and tiles that follow each
    # other share those at their boundary, more in turns): 1 s, the navigation's slowest rate
    touching_pings_intervals: float = Field(0.5, ge=0, le=100, description="a ping of one file this many ping "
                                            "intervals (1 / ping_rate_hz) or less inside another ping file's time "
                                            "range is their shared boundary, not an overlap")
    touching_points_s: float = Field(1.0, ge=0, le=3600, description="a point of one tile this long (s) or less "
                                     "inside another tile's time range is their shared boundary, not an overlap")
    # tiles may also be cut by area: two tiles of one time then image different places. Laser-line points lie
    # 1.4 x 6.7 mm apart; 5 cm allows for re-export's rounding and re-timing; a tile boundary inside the swath puts
    # only the points within 5 cm of it near the other tile's
    same_place_m: float = Field(0.05, gt=0, le=100, description="a point of a tile with a point of another tile of "
                                "its time this close images the same place")
    same_place_min_pct: float = Field(50.0, ge=0, le=100, description="tiles of one time overlap (the same data "
                                      "twice: quarantined) when at least this share (%) of a spread sample of the "
                                      "new tile's points of that time image the same place as the other's")
    # the probe sits on the vehicle: an arm of hundreds of "metres" is millimetres
    max_lever_arm_m: float = Field(5.0, gt=0, le=1000, description="a dive.toml whose [probe].lever_arm_m has a "
                                   "component beyond +- this is quarantined (millimetres given for metres?)")
    # --- #16 uncertainty from the data ----------------------------------------
    cover_correction: Literal["confusion", "none"] = Field(
        "confusion", description="correct the cover for the classifier's held-out confusion matrix (not in the thesis)")
    cover_draws: int = Field(4000, ge=100, le=1000000, description="Dirichlet draws over the confusion counts")
    bootstrap_resamples: int = Field(2000, ge=100, le=1000000, description="block-bootstrap replicates of the total")
    bootstrap_block_factor: float = Field(1.0, gt=0, le=100,
                                          description="block length = this x the mass series' practical range")
    bootstrap_min_block_m: float = Field(2.0, gt=0, le=10000, description="shortest block (a window spans 2 d_th)")
    picking_error_mm: float = Field(1.5, ge=0, le=100, description="per-ping picking error where the pings carry none "
                                                                   "(about one depth pixel, V_res)")
    slope_error_deg: float = Field(2.0, ge=0, le=45, description="1 sigma of the slope used by a refraction correction")
    # --- s3/s5: pick quality in fusion (issues #14, #16; beyond the thesis) -----------------------------
    # calibration of the stacked picker's `quality` (interface SNR, noise sigmas) on simulator truth: the mean
    # absolute picking error at V_res of the picks in each band, fitted on seeds 11-13 of the default and the
    # hard scenario pooled (benchmarks/calibrate_quality.py, README "Hard ground"); the picks under
    # quality_relative_min of their frame's median quality have their own table. The picking sigma of a ping
    # is sqrt(pi / 2) x its band's error
    quality_band_edges: tuple[float, ...] = Field((6.0, 10.0, 20.0, 40.0),
                                                  description="lower edges of the quality bands (sigma), increasing")
    quality_band_mae_mm: tuple[float, ...] = Field((1.2, 1.1, 0.8, 0.6),
                                                   description="mean absolute picking error (mm at V_res) per band")
    quality_relative_min: float = Field(0.5, ge=0, le=10, description="a pick under this share of its frame's median "
                                        "quality takes quality_band_mae_weak_mm")
    quality_band_mae_weak_mm: tuple[float, ...] = Field((3.5, 3.0, 1.2, 1.2), description="the same for those picks")
    # s5: picking errors of neighbouring picks correlate (they share stacks and the interface track): on simulator
    # truth their correlation is shared x exp(-d / l) (benchmarks.calibrate_quality, seeds 11-13 of both
    # scenarios: 0.64, 0.21 m), used by the sigma maps
    picking_error_shared: float = Field(0.64, ge=0, le=1, description="correlation of the picking errors of two picks "
                                        "close together (0: independent)")
    picking_error_correlation_m: float = Field(0.21, gt=0, le=100, description="distance over which that correlation "
                                               "falls by e")
    # s6: what the thickness sigma map holds (crustflow.fusion.sigma_map): the picking error, the interpolation
    # error from the thickness variogram of the section's batch (bins with fewer pairs than variogram_min_pairs are not
    # fitted), the crust sound speed's spread (sound_speed_crust_sd_m_s, one bias shared by the dive's cells) and
    # an empirical term for the bias of the picks where many crust pings around a cell are silent
    thickness_sigma_parts: tuple[Literal["picking", "interpolation", "sound_speed", "silent"], ...] = Field(
        ("picking", "interpolation", "sound_speed", "silent"), min_length=1,
        description="the parts of the fused thickness's error that thickness_sigma_mm holds")
    variogram_min_pairs: int = Field(30, ge=1, le=10 ** 9, description="pairs of measured cells a lag bin of the "
                                     "thickness variogram needs to enter its fit")
    silent_share_sigma_rel: float = Field(0.2, ge=0, le=10, description="the silent pings' part of the sigma map: "
                                          "this x the share of a window's crust pings without a thickness x T "
                                          "(fitted on simulator seeds 11-13)")
    variogram_local_prior: float = Field(2.0, ge=0, description="the fitted variogram weighs as this many measured "
                                         "cells against a window's own spread of thicknesses (inf: the variogram alone)")
    fusion_min_quality: float = Field(0.0, ge=0, le=1000,
                                      description="stacked picks with a lower quality are left out of fusion (0: none)")
    column_from: Literal["cells", "pings"] = Field(
        "cells", description="vertical column for mass per horizontal m2: the extrapolated thickness / cos of each "
                             "cell's own slope (f1), or the pings' column_mm extrapolated like the thickness")
    column_max_slope_deg: float = Field(80.0, ge=0, lt=90, description="cell slopes steeper than this count as this "
                                                                       "steep in the column (column_from = 'cells')")
    fusion_quality_weights: Literal["inverse_variance", "equal"] = Field(
        "inverse_variance", description="weight of a pick in the thickness extrapolation: 1 / sigma^2 of its band, "
                                        "or equal (the thesis)")

    # --- block estimate (issue #19, beyond the thesis; defaults argued in README "Block estimate") ----------
    block_cell_m: float = Field(5.0, gt=0, le=1000.0, description="block grid cell; multiple of map_cell_size_m")
    block_min_support_pct: float = Field(10.0, gt=0, le=100,
                                         description="share of a block cell the surveyed 0.5 m cells must cover "
                                                     "for the cell to be a datum")
    block_data_margin_m: float = Field(200.0, ge=0, le=1e5, description="data used up to this far outside the polygon")
    block_variogram_model: Literal["auto", "exponential", "spherical", "gaussian"] = "auto"
    block_max_lag_m: float = Field(150.0, gt=0, le=1e5, description="longest lag of the experimental variograms")
    block_realisations: int = Field(200, ge=2, le=100000, description="conditional simulations of the block")
    block_seed: int = Field(0, ge=0, description="seed of the conditional simulations")
    block_nugget_in_cells: bool = Field(True, description="simulated cells carry the nugget as real variability")
    block_class_rule: Literal["variance", "distance"] = "variance"
    block_measured_max_rel_var: float = Field(0.5, gt=0, le=2, description="measured: kriging var / sill at most this")
    block_indicated_max_rel_var: float = Field(0.8, gt=0, le=2, description="indicated: kriging var / sill at most this")
    block_measured_max_range_frac: float = Field(0.33, gt=0, le=10,
                                                 description="distance rule: measured within this share of the range")
    block_indicated_max_range_frac: float = Field(1.0, gt=0, le=10,
                                                  description="distance rule: indicated within this share of the range")

    # --- report (crustflow report; not in the thesis) -------------------------------------------------------
    report_colour_percentiles: tuple[float, float] = Field(
        (1.0, 99.0), description="percentiles (low, high) of the values the overview maps' colour scale is clipped "
                                 "to, where the map has no fixed limits (cover is drawn 0-100 %)")

    @model_validator(mode="after")
    def _check_ranges(self) -> "Config":
        if self.csd_band_low_hz >= self.csd_band_high_hz:
            raise ValueError("csd_band_low_hz must be below csd_band_high_hz")
        if self.csd_band_high_hz > self.sample_rate_hz / 2:
            raise ValueError("csd_band_high_hz must be below the Nyquist frequency sample_rate_hz / 2")
        if self.thickness_min_mm >= self.thickness_max_mm:
            raise ValueError("thickness_min_mm must be below thickness_max_mm")
        if self.section_halo_m < self.window_of_influence_m:
            raise ValueError("section_halo_m must be at least window_of_influence_m (d_th)")
        if self.ping_gap_min_s < 10 / self.ping_rate_hz:     # a few pings lost in a row are not a gap of track
            raise ValueError("ping_gap_min_s must be at least 10 ping intervals (10 / ping_rate_hz)")
        if self.map_cell_size_m < self.cell_size_m:
            raise ValueError("map_cell_size_m must not be finer than cell_size_m")
        if abs(self.block_cell_m / self.map_cell_size_m - round(self.block_cell_m / self.map_cell_size_m)) > 1e-9:
            raise ValueError("block_cell_m must be a whole multiple of map_cell_size_m")
        if self.block_measured_max_rel_var > self.block_indicated_max_rel_var or \
                self.block_measured_max_range_frac > self.block_indicated_max_range_frac:
            raise ValueError("the measured thresholds must not exceed the indicated ones")
        low, high = self.report_colour_percentiles
        if not 0 <= low < high <= 100:
            raise ValueError("report_colour_percentiles must be (low, high) with 0 <= low < high <= 100")
        return self

    @model_validator(mode="after")
    def _check_quality_bands(self) -> "Config":
        edges, mae = self.quality_band_edges, self.quality_band_mae_mm
        if not edges or len(edges) != len(mae) or len(edges) != len(self.quality_band_mae_weak_mm):
            raise ValueError("quality_band_edges, quality_band_mae_mm and quality_band_mae_weak_mm need one value per "
                             "band, at least one band")
        if any(b <= a for a, b in zip(edges, edges[1:])) or edges[0] < 0:
            raise ValueError("quality_band_edges must be >= 0 and increasing")
        if any(not 0 <= m < 1000 for m in (*mae, *self.quality_band_mae_weak_mm)):
            raise ValueError("quality_band_mae_mm must be in [0, 1000) mm")
        return self

    @model_validator(mode="after")
    def _check_stack_lengths(self) -> "Config":
        lengths = (self.stack_m, *self.stack_long_m)
        if any(b <= a for a, b in zip(lengths, lengths[1:])) or lengths[-1] > 10:
            raise ValueError("stack_long_m must be increasing, longer than stack_m and at most 10 m")
        return self

    # --- construction -------------------------------------------------------
    @classmethod
    def from_mapping(cls, values: dict[str, Any] | None, *, source: str = "constants") -> "Config":
        """Build a config from overrides; unknown keys and bad values raise :class:`ConfigError`."""
        try:
            return cls(**(values or {}))
        except ValidationError as exc:
            problems = "; ".join(
                f"{'.'.join(str(p) for p in err['loc']) or 'constants'}: {err['msg']}"
                + (f" (got {err['input']!r})" if err["type"] != "missing" and err["loc"] else "")
                for err in exc.errors()
            )
            raise ConfigError(f"{source}: {problems}") from None

    @classmethod
    def from_toml(cls, path: str | Path) -> "Config":
        """Read the ``[constants]`` table of a ``cruise.toml`` (defaults where absent)."""
        path = Path(path)
        try:
            doc = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{path}: cannot read TOML: {exc}") from None
        constants = doc.get("constants", {})
        if not isinstance(constants, dict):
            raise ConfigError(f"{path}: [constants] must be a table")
        return cls.from_mapping(constants, source=f"{path} [constants]")

    def values(self) -> dict[str, Any]:
        return self.model_dump()

    def config_hash(self) -> str:
        """SHA-256 (hex, 16 chars) of the canonical JSON of every value (computed once per object: it is asked
        for a few times per section stage, ~0.3 ms each, #18)."""
        return self._config_hash

    @functools.cached_property
    def _config_hash(self) -> str:
        return _digest(self.values())

    def stage_hash(self, stage: str) -> str:
        """:meth:`config_hash` of the constants ``stage`` reads alone (``STAGE_CONSTANTS``: ``visual``,
        ``acoustic``, ``fusion``, ``maps``); what the stage's key holds of the config."""
        try:
            return self._stage_hashes[stage]
        except KeyError:
            raise ConfigError(f"no constants are listed for stage {stage!r}; stages: {', '.join(STAGE_CONSTANTS)}") from None

    @functools.cached_property
    def _stage_hashes(self) -> dict[str, str]:
        values = self.values()
        return {stage: _digest({name: values[name] for name in names}) for stage, names in STAGE_CONSTANTS.items()}

    def judged_by(self, kind: str) -> dict[str, Any]:
        """The values of the constants ingest judges a ``kind`` of file by (``INGEST_CONSTANTS``)."""
        return {name: getattr(self, name) for name in INGEST_CONSTANTS.get(kind, ())}

    def model_copy(self, *, update: dict[str, Any] | None = None, deep: bool = False) -> "Config":
        """pydantic's copy without the hashes of the values copied from (pydantic copies the object's ``__dict__``,
        where the hash is kept)."""
        copy = super().model_copy(update=update, deep=deep)
        for cached in ("_config_hash", "_stage_hashes"):
            copy.__dict__.pop(cached, None)
        return copy

    def as_record(self) -> dict[str, Any]:
        """What every result stores: the values and their hash."""
        return {"config_hash": self.config_hash(), "config": self.values()}

    def __hash__(self) -> int:  # pydantic frozen models hash fields; make it the content hash
        return int(self.config_hash(), 16)


# The constants each step of processing reads: a section stage's key (``crustflow.pipeline.stage_inputs``) and the
# dive maps' record hold the hash of these alone (:meth:`Config.stage_hash`), so that a constant of ingest,
# training, the summary, the report or the block estimate changed in ``cruise.toml`` leaves processed sections
# standing, and an acoustic constant leaves the visual stage's. A stage's results still record every value
# (``Config.as_record``). tests/test_stage_constants.py runs every stage under a Config that records which
# constants it reads, with each picker and fusion option, and fails on one read but not listed here.
STAGE_CONSTANTS: dict[str, tuple[str, ...]] = {
    "visual": (
        "cell_size_m", "min_points_per_cell", "section_margin_s",
    ),
    "acoustic": (
        "cell_size_m", "sound_speed_crust_m_s", "attenuation_db_cm", "sample_rate_hz", "csd_band_low_hz",
        "csd_band_high_hz", "section_margin_s", "section_halo_m", "acoustic_frame_m", "csd_x_shift",
        "csd_window_samples", "roi_lead_samples", "roi_samples", "pulse_length_s", "closing_rows", "closing_pings",
        "min_run_mm", "median_filter_mm", "hough_min_length_m", "hough_max_gap_m", "trace_step_m", "peak_search_px",
        "thickness_min_mm", "thickness_max_mm", "echo_over_noise", "saturation_counts", "saturated_samples",
        "prominence_rows", "min_echo_snr", "picker", "viterbi_penalty", "buried_min_fraction", "buried_min_quality",
        "class_boundary_m", "record_blank_s", "pose_clip_tolerance_deg", "track_support_m", "min_track_support",
        "despike_ratio", "despike_floor_counts", "stack_m", "stack_long_m", "stack_min_support", "stack_bridge_m",
        "min_interface_snr", "own_pick_snr", "stack_normal_depth", "stack_normal_min_cos", "refraction",
    ),
    "fusion": (
        "cell_size_m", "sound_speed_crust_m_s", "sound_speed_crust_sd_m_s", "density_kg_m3", "window_of_influence_m",
        "section_halo_m", "acoustic_frame_m", "picker", "fusion_weights", "picking_error_mm", "quality_band_edges",
        "quality_band_mae_mm", "quality_relative_min", "quality_band_mae_weak_mm", "picking_error_shared",
        "picking_error_correlation_m", "thickness_sigma_parts", "variogram_min_pairs", "silent_share_sigma_rel",
        "variogram_local_prior", "fusion_min_quality", "column_from", "column_max_slope_deg",
        "fusion_quality_weights",
    ),
    "maps": (
        "cell_size_m", "map_cell_size_m",
    ),
}

# The constants ingest judges each kind of ship file by (what it accepts, flags or quarantines, and the facts it
# records of it, such as a nav's frozen stretches or a ping file's gaps). A file's manifest entry records their
# values (``judged_by``), and a file ingested or quarantined under other values is read and judged again at the
# next ingest (``crustflow.stages.ingest_files``); a processing stage reads none of them (STAGE_CONSTANTS).
# tests/test_stage_constants.py ingests every kind under a Config that records what is read, and fails on a
# constant read but not listed here.
INGEST_CONSTANTS: dict[str, tuple[str, ...]] = {
    "meta": ("max_lever_arm_m",),
    "nav": ("section_length_m", "nav_min_rate_hz", "nav_max_speed_m_s", "nav_area_margin_deg", "nav_frozen_min_s",
            "nav_frozen_max_pct", "dive_overlap_tolerance_s", "same_track_m"),
    "points": ("max_outside_nav_s", "max_track_distance_m", "max_seafloor_offset_m", "touching_points_s",
               "same_place_m", "same_place_min_pct"),
    "pings": ("sample_rate_hz", "samples_per_ping", "ping_rate_hz", "csd_band_low_hz", "csd_band_high_hz",
              "max_probe_range_m", "max_outside_nav_s", "touching_pings_intervals", "ping_gap_min_s"),
    "labels": ("max_track_distance_m",),
    "samples": (),
}


def _digest(values: dict[str, Any]) -> str:
    """SHA-256 (hex, 16 chars) of the canonical JSON of ``values``."""
    return hashlib.sha256(json.dumps(values, sort_keys=True, separators=(",", ":")).encode()).hexdigest()[:16]


DEFAULT = Config()
