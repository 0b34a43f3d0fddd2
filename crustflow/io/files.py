"""Which ship files may be read at all, and reading them with a size bound (issue #15).

Only regular files inside the cruise folder are read. A symbolic link is refused unless the
caller follows links, and then only when it leads to a regular file; FIFOs, devices and
sockets are never opened (reading one can block forever or never end). Text files are read
with a size bound, so a wrong file cannot fill the memory.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path

from ..errors import InputError

# bounds on what a text file of the format can reasonably hold: a day of 10 Hz navigation
# is ~90 MB of CSV, a label file of a dive a few MB, a TOML a few hundred bytes
MAX_TOML_BYTES = 1 << 20
MAX_JSON_BYTES = 256 << 20
MAX_CSV_BYTES = 2 << 30


def refusal(path: Path, *, follow_symlinks: bool = False) -> str | None:
    """Why ``path`` must not be read (``"symbolic link"``, ``"not a regular file (FIFO)"``, ...), or None."""
    try:
        info = os.lstat(path)
    except OSError as exc:
        return f"cannot be examined ({exc.strerror})"
    if stat.S_ISLNK(info.st_mode):
        if not follow_symlinks:
            return "symbolic link (pass --follow-symlinks to read what it points to)"
        try:
            info = os.stat(path)
        except OSError:
            return "symbolic link to nothing"
    if not stat.S_ISREG(info.st_mode):
        return f"not a regular file ({_kind(info.st_mode)})"
    return None


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "folder"), (stat.S_ISFIFO, "FIFO"), (stat.S_ISCHR, "character device"),
                       (stat.S_ISBLK, "block device"), (stat.S_ISSOCK, "socket")):
        if test(mode):
            return name
    return "special file"


def is_dir_here(path: Path, *, follow_symlinks: bool = False) -> bool:
    """A folder that may be walked: a real folder, or a link to one when links are followed."""
    if path.is_symlink() and not follow_symlinks:
        return False
    return path.is_dir()


def read_bounded_bytes(path: str | Path, limit: int) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes, else an :class:`InputError`."""
    path = Path(path)
    why = refusal(path, follow_symlinks=True)
    if why is not None:
        raise InputError(path, "file", f"expected a regular file, got a {why}")
    with open(path, "rb") as stream:
        data = stream.read(limit + 1)
    if len(data) > limit:
        raise InputError(path, "file", f"expected at most {limit:,} bytes for this kind of file, got more")
    return data


def read_bounded_text(path: str | Path, limit: int) -> str:
    """UTF-8 text of a file of at most ``limit`` bytes (see :func:`read_bounded_bytes`)."""
    data = read_bounded_bytes(path, limit)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(path, "file", f"expected UTF-8 text ({exc})") from None
