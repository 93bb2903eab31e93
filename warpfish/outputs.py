"""Output places: checked before any work starts, created on demand, tidied after a failure.

- :func:`check_dir` / :func:`check_file`: an output directory or file can be written (it is
  not a file where a directory is wanted, or the reverse; the nearest existing folder on its
  path is a folder this process can create files in, tried by creating one), raising
  :class:`OutputError` naming the flag.
- :class:`CreatedDirs`: directories made for a command, removed again (deepest first, only
  if still empty) when the command fails, so that a failed run leaves no empty directory.
- :func:`atomic_path` / :func:`atomic_write` / :func:`atomic_write_text`: warpfish writes every
  file through a hidden temporary ``.NAME.PID.tmp[.SUFFIX]`` beside it (:func:`temp_path`),
  renamed onto the file when complete and deleted on any error.
- :func:`remove_stale_temp_files`: only a killed process leaves a temporary file behind. Those
  of processes that are gone (or of this process id, reused) are deleted before a command
  writes into the folder again.
"""

from __future__ import annotations

import errno
import os
import re
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = [
    "CreatedDirs",
    "OutputError",
    "atomic_path",
    "atomic_write",
    "atomic_write_text",
    "check_dir",
    "check_file",
    "pid_alive",
    "remove_stale_temp_files",
    "temp_path",
]

_CANNOT_WRITE = {errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOSPC, errno.EDQUOT, errno.EFBIG}
"""The errors of a write that the place refused (permissions, a read-only or full disk)."""

TEMP_FILE = re.compile(r"^\..+\.(?P<pid>\d+)\.tmp(\.[A-Za-z0-9]+)?$")
"""The hidden temporary files of warpfish's atomic writes: ``.NAME.PID.tmp[.SUFFIX]``."""


class OutputError(ValueError):
    """An output place cannot be written; the message names the flag and the path."""


def temp_path(path: str | Path) -> Path:
    """The hidden temporary file beside ``path`` that an atomic write goes through:
    ``.NAME.PID.tmp.SUFFIX`` (the suffix kept, for writers that go by it)."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}.tmp{path.suffix}")


@contextmanager
def atomic_path(path: str | Path, *, durable: bool = False) -> Iterator[Path]:
    """The one atomic write: the block writes the temporary file :func:`temp_path` yields,
    which is renamed onto ``path`` when the block ends without an error and deleted on any
    error, so ``path`` is either the old file or the complete new one. ``durable`` also
    fsyncs the file before the rename and the folder after it."""
    path = Path(path)
    tmp = temp_path(path)
    try:
        yield tmp
        if durable:
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp, path)
    except OSError as exc:
        if exc.errno in _CANNOT_WRITE:  # name the file being written, not the hidden temporary one
            raise OutputError(f"{path}: cannot write it ({exc.strerror}); the previous {path.name}, if any, is "
                              f"unchanged") from exc  # fmt: skip
        raise
    finally:
        try:
            if tmp.exists():
                tmp.unlink()
        except OSError:  # a folder that turned read-only: the next command removes it (stale)
            pass
    if durable:
        try:  # make the rename itself durable
            fd = os.open(path.parent, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError:
            pass


def atomic_write(path: str | Path, write: Callable[[Path], object], *, durable: bool = False) -> None:
    """Write ``path`` atomically: ``write(tmp)`` writes the temporary file (its name ends in
    ``path``'s suffix, so numpy adds no ``.npz``), then :func:`atomic_path` renames it."""
    with atomic_path(path, durable=durable) as tmp:
        write(tmp)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``path`` so that it is either the old file or the complete new one."""
    atomic_write(path, lambda tmp: tmp.write_text(text))


def _nearest_existing(path: Path, flag: str = "", given: Path | None = None) -> Path:
    """The nearest folder (or file) on ``path`` that exists; a symlink on the way that leads
    nowhere (dangling, or a loop) is an :class:`OutputError` naming ``flag`` and ``given``:
    creating the folder there would fail with "File exists"."""
    p = path.absolute()
    while not p.exists() and p != p.parent:
        if p.is_symlink():
            raise OutputError(f"{flag} {given or path}: {_broken_link(p)}".strip())
        p = p.parent
    return p


def _broken_link(p: Path) -> str:
    """What is wrong with the symlink ``p`` that does not resolve."""
    target = os.readlink(p)
    try:
        os.stat(p)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return f"{p} is a symlink that loops (to {target}), not a folder"
    return f"{p} is a symlink to {target}, which does not exist (make the folder it points to, or remove the link)"


def _writable(folder: Path) -> bool:
    """Whether a file can be created in ``folder`` (tried: permissions, read-only mounts, root)."""
    try:
        fd, probe = tempfile.mkstemp(prefix=".warpfish-probe-", dir=folder)
    except OSError:
        return False
    os.close(fd)
    os.unlink(probe)
    return True


def _check_folder_path(folder: Path, flag: str, given: Path) -> None:
    """The nearest existing folder on ``folder`` is a folder this process can write into."""
    near = _nearest_existing(folder, flag, given)
    if not near.is_dir():
        raise OutputError(f"{flag} {given}: {near} is a file, not a directory")
    if not _writable(near):
        raise OutputError(f"{flag} {given}: cannot write into {near} (not writable)")


def check_dir(path: str | Path, flag: str) -> Path:
    """``path`` is, or can be made as, a writable directory; returns it as a ``Path``."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{flag} {path}: is a file, not a directory")
    _check_folder_path(path, flag, path)
    return path


def check_file(path: str | Path, flag: str, suffixes: tuple[str, ...] = ()) -> Path:
    """``path`` can be written as a file (its folder made if missing) and ends in one of
    ``suffixes`` (if given); returns it as a ``Path``."""
    path = Path(path)
    if suffixes and path.suffix not in suffixes:
        names = ", ".join(suffixes[:-1]) + (" or " if len(suffixes) > 1 else "") + suffixes[-1]
        raise OutputError(f"{flag} {path}: the file name must end in {names}")
    if path.is_dir():
        raise OutputError(f"{flag} {path}: is a directory, not a file")
    _check_folder_path(path.parent, flag, path)
    return path


class CreatedDirs:
    """Directories made by a command (``make``); ``remove_empty()`` takes those still empty
    away again, deepest first. As a context manager it does so when the block raises."""

    def __init__(self) -> None:
        self.made: list[Path] = []

    def make(self, path: str | Path) -> Path:
        path = Path(path)
        missing = []
        p = path.absolute()
        while not p.exists():
            missing.append(p)
            p = p.parent
        path.mkdir(parents=True, exist_ok=True)
        self.made.extend(reversed(missing))
        return path

    def remove_empty(self) -> None:
        for p in sorted(self.made, key=lambda q: len(q.parts), reverse=True):
            try:
                p.rmdir()
            except OSError:  # not empty (or gone): keep it
                pass
        self.made.clear()

    def __enter__(self) -> CreatedDirs:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.remove_empty()


def pid_alive(pid: int) -> bool:
    """Whether a process with id ``pid`` exists (one of another user counts as alive)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temp_files(folder: str | Path) -> list[Path]:
    """Delete the temporary files (``.NAME.PID.tmp[.SUFFIX]``) in ``folder`` whose process is
    gone, or whose id is this process's own (a killed run's id, reused). Returns them."""
    folder = Path(folder)
    removed: list[Path] = []
    if not folder.is_dir():
        return removed
    for p in folder.iterdir():
        m = TEMP_FILE.match(p.name)
        if m is None or not p.is_file():
            continue
        pid = int(m["pid"])
        if pid == os.getpid() or not pid_alive(pid):
            try:
                p.unlink()
                removed.append(p)
            except OSError:
                pass
    return removed
