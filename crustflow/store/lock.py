"""The store's locks: one writer of parts and manifest at a time, one ``process`` run at a time."""
from __future__ import annotations

import datetime
import os
import socket
from pathlib import Path

from filelock import FileLock, Timeout

from ..errors import StoreError, StoreLockedError
from . import layout


class StoreLock:
    """Exclusive lock of a store; a second holder waits ``wait_s`` then gets :class:`StoreLockedError`.

    ``what`` names the lock: ``"ingest"`` (``.lock``, the writers of parts and the manifest) or
    ``"process"`` (``.process.lock``, one ``crustflow process`` at a time). The operating system
    releases a lock whose holder dies, so a killed run never blocks the next.
    """

    def __init__(self, path: Path, wait_s: float = 0.0, what: str = "ingest"):
        self.path = Path(path)
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StoreError(f"{self.path}: cannot create the store folder ({exc.strerror or exc})") from None
        self.wait_s = wait_s
        self.what = what
        lock_file = layout.lock(self.path, what)
        self._lock = FileLock(str(lock_file))
        self._info = lock_file.with_name(f"{lock_file.name}.info")

    def __enter__(self) -> "StoreLock":
        try:
            self._lock.acquire(timeout=self.wait_s)
        except Timeout:
            holder = self._info.read_text().strip() if self._info.exists() else "unknown process"
            raise StoreLockedError(
                f"{self.path}: another {self.what} is using this store ({holder}); "
                f"waited {self.wait_s:g} s. Wait for it to finish or pass a longer --wait.") from None
        except OSError as exc:       # a read-only file system or a folder we may not write (after Timeout: its base)
            raise StoreError(f"{self.path}: cannot take the {self.what} lock, the store is not writable "
                             f"({exc.strerror or exc})") from None
        self._info.write_text(f"pid {os.getpid()} on {socket.gethostname()} since "
                              f"{datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')}")
        return self

    def __exit__(self, *exc) -> None:
        self._info.unlink(missing_ok=True)
        self._lock.release()
