"""A look at simulated data: top view of the colour point cloud with ping footprints, and the acoustic frame."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.pings import read_pings
from ..io.points import read_tile

from ..plotting import CLASS_COLOURS, rgb_raster


def section_figure(cruise_dir: str | Path, dive: str, out_png: str | Path, *, t0_s: float = 0.0, seconds: float = 40.0) -> Path:
    """Top view of ``seconds`` of survey from ``t0_s`` after the first ping file starts, beside its acoustic frame."""
    import h5netcdf
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cruise_dir = Path(cruise_dir)
    folder = cruise_dir / dive
    tile_path = sorted((folder / "points").glob("tile_*"))[0]
    tile = read_tile(tile_path)
    pings = read_pings(sorted((folder / "pings").glob("*.nc"))[0])
    start = pings.time[0] + t0_s
    keep = (tile.time >= start) & (tile.time < start + seconds)
    ping_keep = (pings.time >= start) & (pings.time < start + seconds)
    truth_dir = cruise_dir.parent / f"{cruise_dir.name}-truth"
    with h5netcdf.File(truth_dir / f"{dive}_pings.nc", "r") as nc:
        t_truth = nc.variables["time"][...]
        sel = (t_truth >= start) & (t_truth < start + seconds)
        hx, hy = nc.variables["hit_x"][...][sel], nc.variables["hit_y"][...][sel]
        hit_class = nc.variables["class"][...][sel]
        thickness = nc.variables["thickness_mm"][...][sel]
        tau0 = nc.variables["tau0_s"][...][sel]

    x0, y0 = tile.x[keep].min(), tile.y[keep].min()
    fig, (ax_top, ax_frame) = plt.subplots(1, 2, figsize=(13, 5.5), gridspec_kw={"width_ratios": [1, 1.5]})
    width, height = tile.x[keep].max() - x0, tile.y[keep].max() - y0
    image = rgb_raster(tile.x[keep], tile.y[keep], tile.red[keep], tile.green[keep], tile.blue[keep],
                       x0=x0, y0=y0, width_m=width, height_m=height)
    ax_top.imshow(image, origin="lower", extent=[0, image.shape[1] * 0.01, 0, image.shape[0] * 0.01], interpolation="nearest")
    for code, name in ((0, "crust"), (1, "nodules"), (2, "sediment")):
        m = hit_class == code
        ax_top.scatter(hx[m] - x0, hy[m] - y0, s=3, c=CLASS_COLOURS[code], label=f"ping on {name}")
    ax_top.set_aspect("equal")
    ax_top.set_xlabel("easting - %.0f (m)" % x0)
    ax_top.set_ylabel("northing - %.0f (m)" % y0)
    ax_top.set_title(f"{dive}: colour point cloud and ping footprints ({seconds:.0f} s)")
    ax_top.legend(loc="upper left", fontsize=8, markerscale=3)

    amp = np.abs(pings.amplitude[ping_keep].astype(float))
    centre = int(np.nanmedian(tau0) * pings.sample_rate_hz)
    first = int(np.nanmin(tau0) * pings.sample_rate_hz) - 60
    last = int(np.nanmax(tau0) * pings.sample_rate_hz) + 260     # room for 114 mm of crust (156 samples)
    rows = slice(max(0, first), min(amp.shape[1], last))
    image = amp[:, rows].T
    extent = [0, ping_keep.sum(), (rows.stop - centre) / pings.sample_rate_hz * 1e6, (rows.start - centre) / pings.sample_rate_hz * 1e6]
    ax_frame.imshow(np.log10(image + 1.0), aspect="auto", cmap="gray_r", extent=extent, vmin=1.5, vmax=4.2)
    tau_rel = (tau0 - np.nanmedian(tau0)) * 1e6
    ax_frame.plot(np.arange(len(tau_rel)) + 0.5, tau_rel + 2 * thickness / 1000 / 2932 * 1e6, ".", color="tab:red",
                  markersize=1.0, alpha=0.5, label="true crust/substrate interface")
    ax_frame.set_xlabel("ping")
    ax_frame.set_ylabel("two-way time from the median seafloor echo (µs)")
    ax_frame.set_title("acoustic frame, log |amplitude|")
    ax_frame.legend(loc="lower right", fontsize=8, markerscale=8)
    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=130)
    plt.close(fig)
    return out_png
