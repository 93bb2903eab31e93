"""A lock on a run directory: one ``warpfish evolve`` at a time writes into it.

``RunLock(folder)`` holds an exclusive ``flock`` on ``folder/.warpfish.lock`` (the file
holds the owner's process id, for the message). The kernel drops the lock the moment its
process ends, however it ends, so a lock left by a killed run never blocks the next one
(``--resume``); the file itself is removed on release (where the folder still allows it: a
release never fails, so that the error that ended the run is the one reported). A second run into a locked folder is
refused with :class:`RunLockedError`, naming the process that holds it.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

__all__ = ["LOCK_NAME", "RunLock", "RunLockedError"]

LOCK_NAME = ".warpfish.lock"


class RunLockedError(RuntimeError):
    """Another process holds the run directory's lock."""


class RunLock:
    """``with RunLock(folder): ...``: hold ``folder``'s lock for the block (``folder`` exists)."""

    def __init__(self, folder: str | Path):
        self.path = Path(folder) / LOCK_NAME
        self._fd: int | None = None

    def acquire(self) -> RunLock:
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise RunLockedError(
                    f"{self.path.parent}: cannot lock it for the run ({exc.strerror} creating {self.path.name}): the "
                    f"run directory must be writable"
                ) from exc
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 32).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise RunLockedError(
                    f"{self.path.parent}: another warpfish run (process {holder}) is writing into it; "
                    f"wait for it to end or choose another --out"
                ) from None
            try:  # the file may have been removed by its last owner between our open and lock
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            self.path.unlink()
        except OSError:  # gone, or the folder turned read-only: a file left behind blocks nothing
            pass
        os.close(self._fd)  # closing drops the lock
        self._fd = None

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
