"""Shared figure conventions: the thesis's class colours, a headless backend, saving."""
from __future__ import annotations

from pathlib import Path

CLASS_NAMES = ("crust", "nodules", "sediment")
# thesis figures: crust red, nodules green, sediment blue; invalid cells light grey
CLASS_COLOURS = {0: "#d62728", 1: "#2ca02c", 2: "#1f77b4", -1: "#dddddd"}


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
