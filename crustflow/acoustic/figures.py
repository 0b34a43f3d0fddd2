"""Figures of the acoustic stage: thesis Fig. 3-13 (frame steps) and Fig. 3-15 (spatial frame and thickness)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ..plotting import pyplot, save


def frame_steps(frames: xr.Dataset, pings: xr.Dataset, path: str | Path, *, title: str = "") -> Path:
    """CSD frame, binary signal region after threshold and closing, and the detected seafloor peak."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(12, 7), sharex=True)
    csd = frames.csd.values
    axes[0].imshow(np.log10(csd + 1), aspect="auto", cmap="gray_r")
    axes[0].set_title("CSD band-filtered frame (log envelope)")
    axes[1].imshow(frames.signal_region.values, aspect="auto", cmap="Greys", interpolation="nearest")
    axes[1].set_title("signal region: median, Otsu threshold, closing 11 x 6")
    for ax in axes:
        ax.set_ylabel(f"row ({pings.attrs.get('v_res_m', 0) * 1000:.2f} mm in crust)")
    axes[1].set_xlabel("ping in section")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save(fig, path)


def spatial_frame(frames: xr.Dataset, pings: xr.Dataset, path: str | Path, *, truth_mm: np.ndarray | None = None,
                  title: str = "") -> Path:
    """The spatial frame (depth below the seafloor echo vs trace distance) with the picked interface, and
    the thickness profile per ping."""
    plt = pyplot()
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(12, 7.5), gridspec_kw={"height_ratios": [2, 1]})
    depth_mm = frames.depth_m.values * 1000
    trace = frames.trace_m.values
    if trace.size:
        ax.imshow(np.log10(frames.spatial.values + 1), aspect="auto", cmap="gray_r",
                  extent=[trace[0], trace[-1], depth_mm[-1], depth_mm[0]])
        picked = frames.picked_row.values
        ok = picked >= 0
        ax.plot(trace[ok], depth_mm[picked[ok]], ".", color="tab:cyan", markersize=2, label="picked interface")
        ax.legend(loc="lower right", fontsize=8)
    ax.set_xlabel("trace distance (m)")
    ax.set_ylabel("depth below seafloor echo (mm)")
    stacked = pings.attrs.get("picker") == "stacked"
    ax.set_title("spatial frame, stacked over 0.2 m" if stacked else "spatial frame, attenuation corrected")
    t = pings.thickness_mm.values
    ax2.plot(np.arange(len(t)), t, ".", markersize=2, color="tab:red", label="crustflow")
    if truth_mm is not None:
        ax2.plot(np.arange(len(t)), truth_mm, "-", color="black", linewidth=0.8, label="truth")
    ax2.set_xlabel("ping in section")
    ax2.set_ylabel("thickness (mm)")
    ax2.set_title("thickness of each ping of the section, in time order (not on the trace axis above)", fontsize=9)
    ax2.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save(fig, path)
