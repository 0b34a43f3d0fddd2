"""Shared checks for the CSV tables of the format (nav.csv, samples.csv)."""
from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import InputError
from .files import MAX_CSV_BYTES, read_bounded_text
from .meta import project_lonlat

HEADER_ROWS = 1  # file line of data row i is i + HEADER_ROWS + 1


def read_csv_text(path: Path, warnings: list[str] | None = None) -> pd.DataFrame:
    """All cells as text, so that type errors can be reported with their row.

    A file whose last line has no line end may have been cut inside that line (``...,59.048`` arriving as
    ``...,59``): that row is not used, and a warning naming the file and the row is appended to ``warnings``."""
    text = read_bounded_text(path, MAX_CSV_BYTES)
    tail = text[max(text.rfind("\n"), text.rfind("\r")) + 1:]
    unterminated = bool(tail.strip()) and text.strip().count("\n") + text.strip().count("\r") > 0
    try:
        frame = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False, skipinitialspace=True)
    except pd.errors.EmptyDataError:
        raise InputError(path, "file", "expected a header row and data rows, got an empty file") from None
    except (pd.errors.ParserError, csv.Error, ValueError, OverflowError) as exc:
        raise InputError(path, "file", f"expected comma-separated values ({exc})") from None
    frame.columns = [str(c).strip() for c in frame.columns]
    line_no, short = 0, None

    def bad_row(line: int, fields: int) -> InputError:
        return InputError(path, f"row {line}", f"expected {len(frame.columns)} fields as in the header, got {fields} "
                          f"(truncated or malformed row)")
    try:
        for line_no, row in enumerate(csv.reader(io.StringIO(text, newline="")), start=1):
            if short is not None:             # a bad row that is not the last: the file is bad
                raise bad_row(*short)
            if row and len(row) != len(frame.columns):
                short = (line_no, len(row))
    except csv.Error as exc:      # e.g. a field longer than the csv module's limit (131,072 characters)
        raise InputError(path, f"row {line_no + 1}", f"expected comma-separated values ({exc})") from None
    if short is not None and not unterminated:  # the last row with its line end: bad; without one, cut (below)
        raise bad_row(*short)
    if unterminated and len(frame) > 0:
        row = len(frame) - 1 + HEADER_ROWS + 1
        frame = frame.iloc[:-1]
        if warnings is not None:
            warnings.append(f"{path}: row {row}: the last row has no line end, so the file may have been cut inside it: "
                            f"the row is not used (a complete file ends with a line end)")
    duplicated = [c for c in frame.columns if list(frame.columns).count(c) > 1]
    if duplicated:
        raise InputError(path, f"column {duplicated[0]!r}", "expected each column once")
    if len(frame) == 0:
        raise InputError(path, "file", "expected at least one data row")
    return frame


def require_columns(frame: pd.DataFrame, path: Path, columns: list[str]) -> None:
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise InputError(path, f"column {missing[0]!r}", f"expected this column; header has {list(frame.columns)}")


def numeric_column(frame: pd.DataFrame, path: Path, column: str, *, required: bool = True) -> np.ndarray:
    """A float64 column; a non-number names its row, a NaN/empty in a required column too."""
    text = frame[column].astype(str).str.strip()
    values = pd.to_numeric(text, errors="coerce").to_numpy(dtype=float)
    blank = text.str.len().eq(0).to_numpy() | text.str.lower().isin(["nan", "na", "null"]).to_numpy()
    not_number = np.isnan(values) & ~blank
    if not_number.any():
        i = int(np.argmax(not_number))
        raise InputError(path, f"row {i + HEADER_ROWS + 1}, column {column!r}", f"expected a number, got {text.iloc[i]!r}")
    if required:
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(path, f"row {i + HEADER_ROWS + 1}, column {column!r}",
                             f"expected a finite value in this required field, got {text.iloc[i]!r}")
    return values


def xy_columns(frame: pd.DataFrame, path: Path, crs) -> tuple[np.ndarray, np.ndarray]:
    """x/y in the CRS, from x/y or from lat/lon (WGS84 degrees)."""
    if {"x", "y"} <= set(frame.columns):
        return numeric_column(frame, path, "x"), numeric_column(frame, path, "y")
    if {"lat", "lon"} <= set(frame.columns):
        lat = numeric_column(frame, path, "lat")
        lon = numeric_column(frame, path, "lon")
        for name, values, limit in (("lat", lat, 90.0), ("lon", lon, 180.0)):
            bad = np.abs(values) > limit
            if bad.any():
                i = int(np.argmax(bad))
                raise InputError(path, f"row {i + HEADER_ROWS + 1}, column {name!r}",
                                 f"expected degrees within ±{limit:g}, got {float(values[i])}")
        if crs is None:
            raise InputError(path, "columns 'lat', 'lon'", "expected a projected CRS to convert to (none is known for this file)")
        return project_lonlat(lon, lat, crs)
    raise InputError(path, "columns 'x', 'y'", f"expected 'x' and 'y' (or 'lat' and 'lon'); header has {list(frame.columns)}")


def check_increasing(values: np.ndarray, path: Path, column: str, *, row_offset: int = HEADER_ROWS + 1, unit: str = "row") -> None:
    step = np.diff(values)
    bad = ~(step > 0)
    if bad.any():
        i = int(np.argmax(bad)) + 1
        raise InputError(path, f"{unit} {i + row_offset}, {column}",
                         f"expected strictly increasing values, got {float(values[i])!r} after {float(values[i - 1])!r}")
