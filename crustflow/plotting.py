"""Shared figure conventions: the thesis's class colours, a headless backend, saving."""
from __future__ import annotations

from pathlib import Path

from .classes import CLASS_COLOURS, CLASS_NAMES  # noqa: F401  (the figures' class conventions)


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path: str | Path, dpi: int = 150) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    pyplot().close(fig)
    return path


def rgb_raster(x, y, red, green, blue, *, x0: float, y0: float, width_m: float, height_m: float, pixel_m: float = 0.01):
    """Mean colour of the points in each pixel, as an (rows, cols, 4) RGBA image (transparent where empty)."""
    import numpy as np

    cols, rows = max(1, int(np.ceil(width_m / pixel_m))), max(1, int(np.ceil(height_m / pixel_m)))
    c = np.clip(((np.asarray(x) - x0) / pixel_m).astype(np.int64), 0, cols - 1)
    r = np.clip(((np.asarray(y) - y0) / pixel_m).astype(np.int64), 0, rows - 1)
    flat = r * cols + c
    count = np.bincount(flat, minlength=rows * cols)
    image = np.zeros((rows * cols, 4))
    for k, channel in enumerate((red, green, blue)):
        image[:, k] = np.bincount(flat, weights=np.asarray(channel, float), minlength=rows * cols) / np.maximum(count, 1) / 255
    image[:, 3] = count > 0
    return image.reshape(rows, cols, 4)
