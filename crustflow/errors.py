"""Exceptions of crustflow; each names the file, the field or row, and what was expected."""
from __future__ import annotations

from pathlib import Path


class CrustflowError(Exception):
    """Base of every error crustflow raises on purpose."""


class InputError(CrustflowError):
    """A ship file that cannot be trusted.

    Parameters
    ----------
    path : file that was being read
    where : the row, field, attribute or element at fault (``"row 17"``, ``"column 'time'"``)
    expected : what the format contract asks for (and, ideally, what was found)
    """

    def __init__(self, path: str | Path, where: str, expected: str):
        self.path = str(path)
        self.where = where
        self.expected = expected
        super().__init__(f"{self.path}: {where}: {expected}")


class IncompleteError(CrustflowError):
    """Data that is not all there: a dive not fully processed, files still pending or quarantined.
    The command line exits with code 3 for it (2 is bad input, 4 a failed section)."""


class ConfigError(CrustflowError):
    """A configuration value that is unknown or out of range."""


class StoreError(CrustflowError):
    """A cruise store that is missing, of another layout, or inconsistent."""


class StoreLockedError(StoreError):
    """Another process holds the store's write lock."""
