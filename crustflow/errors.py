"""Exceptions of crustflow; each names the file, the field or row, and what was expected.

Each kind carries the exit code the command line ends with (:class:`ExitCode`, the one table of them).
"""
from __future__ import annotations

import enum
from pathlib import Path


class ExitCode(enum.IntEnum):
    """Exit codes of every ``crustflow`` command (README, "Exit codes")."""

    OK = 0
    UNEXPECTED = 1         # not a crustflow error: a bug (the traceback says where)
    BAD_INPUT = 2          # a file, option or store that cannot be used as it is
    INCOMPLETE = 3         # the data needed is not there yet: no model, a dive not fully processed
    SECTION_FAILED = 4     # the run finished, but some sections failed (their records say why)


class CrustflowError(Exception):
    """Base of every error crustflow raises on purpose."""

    exit_code: ExitCode = ExitCode.BAD_INPUT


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


class ConfigError(CrustflowError):
    """A configuration value that is unknown or out of range."""


class StoreError(CrustflowError):
    """A cruise store that is missing, of another layout, or inconsistent."""


class StoreLockedError(StoreError):
    """Another process holds the store's write lock."""


class IncompleteDataError(CrustflowError):
    """What a step needs is not in the store yet (a model, a fully processed dive, files still pending or
    quarantined)."""

    exit_code = ExitCode.INCOMPLETE


class NoModelError(IncompleteDataError):
    """No trained model to classify with: none in the store, or not the one asked for."""


class SectionsFailedError(CrustflowError):
    """A run ended with failed sections (each recorded with its error)."""

    exit_code = ExitCode.SECTION_FAILED


def exit_code(exc: BaseException) -> ExitCode:
    """The exit code a command ends with after ``exc`` (a crustflow error's kind; anything else is a bug)."""
    return exc.exit_code if isinstance(exc, CrustflowError) else ExitCode.UNEXPECTED
