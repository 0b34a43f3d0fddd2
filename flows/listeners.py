"""Whoever runs a flow in this process (the CLI's progress bar) listens here to each section's record.

A module of its own, referenced as a module: dask ships a flow's function by value together with the
globals it names, and a listener (holding a terminal and its locks) cannot travel; a module can.
"""
from __future__ import annotations

from typing import Any, Callable

LISTENERS: list[Callable[[dict[str, Any]], None]] = []


def notify(record: dict[str, Any]) -> None:
    for listener in list(LISTENERS):
        listener(record)
