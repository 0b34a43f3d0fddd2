"""The one way crustflow writes a file: whole or not at all."""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator


@contextlib.contextmanager
def atomic_output(path: str | Path, *, mode: int = 0o644, durable: bool = True) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; on success it replaces ``path`` in one step, so readers
    see the old or the new file, never a mix. The file gets ``mode`` (readable by the other users of a
    shared store, unlike ``mkstemp``'s 0600); on failure the temporary file is removed. ``durable`` flushes it
    to disk first (``fsync``); without, a power cut may lose it, as it may a result folder: for what crustflow
    writes again when it is missing (a group's ``zarr.json``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    try:
        yield Path(tmp)
        if durable:
            with open(tmp, "rb") as stream:
                os.fsync(stream.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | Path, text: str, *, mode: int = 0o644, durable: bool = True) -> None:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_output`)."""
    with atomic_output(path, mode=mode, durable=durable) as tmp:
        tmp.write_text(text, encoding="utf-8")


@contextlib.contextmanager
def atomic_directory(path: str | Path, *, scratch: str | Path | None = None) -> Iterator[Path]:
    """A temporary folder beside ``path`` (or in ``scratch``, on the same file system) to fill; on success it
    takes the place of ``path`` (an older folder of that name is removed first), so a reader finds the old
    folder, the new one or none, never half of one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    where = Path(scratch) if scratch is not None else path.parent
    where.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=where, prefix=f".{path.name}.", suffix=".tmp"))
    try:
        yield tmp
        os.chmod(tmp, 0o755)                  # readable by the other users of a shared store, unlike mkdtemp's 0700
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
