"""Writing files so that a crash, a kill or a power loss leaves the old file or the new one.

:func:`atomic_write` writes into a temporary file beside the target, flushes
it to the disk (``fsync``), renames it over the target (``os.replace``) and
flushes the folder, keeping the mode of the file it replaces. The temporary
file carries the writer's process id (``.name.<pid>-<random>.tmp.suffix``), so
:func:`remove_stale_temps` can tell the leftovers of dead runs from the files
a live one is writing. :func:`lock_folder` keeps two runs out of one output
folder.

Examples
--------
>>> import tempfile
>>> d = Path(tempfile.mkdtemp())
>>> _ = atomic_write(d / "a.txt", lambda p: p.write_text("hello"))
>>> (d / "a.txt").read_text(), sorted(q.name for q in d.iterdir())
('hello', ['a.txt'])
"""
from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import stat
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from .node import NodeError

__all__ = ["AtomicWriteError", "atomic_write", "remove_stale_temps", "FolderLocked", "lock_folder", "pid_alive"]

_TEMP = re.compile(r"\.(?P<name>.+)\.(?P<pid>\d+)-[0-9a-f]{8}\.tmp(?P<suffix>\..*)?\Z")
_LEGACY = re.compile(r"\..+\.[0-9a-z_]{8}\.tmp(\..*)?\Z")  # earlier releases: no pid in the name
_LEGACY_AGE = 3600.0  # seconds: a temp file of an earlier release this old was left by a dead run


class AtomicWriteError(NodeError, OSError):
    """A file could not be written; the old one, if any, is intact. Names what and where;
    ``reason`` is the system's own words (``No space left on device``)."""

    reason: str = ""

    def __str__(self) -> str:
        return str(self.strerror)


def _fsync_folder(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return  # some file systems do not open folders: the rename is still atomic
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(target: Path, write: Callable[[Path], None], *, what: str = "param 'path'") -> Path:
    """Write ``target`` through ``write(tmp_path)`` into a temporary file beside it, then rename it.

    The temporary file keeps the target's suffix (some writers dispatch on it)
    and is removed whatever happens; the old ``target`` stays intact unless
    the rename succeeds. The new file gets the mode of the one it replaces
    (a new file: ``0o666`` less the umask); file and folder are flushed to the
    disk. An OSError becomes an :class:`AtomicWriteError` naming ``what`` and the file.
    """
    target = Path(target)
    tmp = target.with_name(f".{target.stem}.{os.getpid()}-{secrets.token_hex(4)}.tmp{target.suffix}")
    try:
        try:
            mode = stat.S_IMODE(os.stat(target).st_mode)
        except FileNotFoundError:
            mode = None
        # O_EXCL: never reuse or follow an existing file; the umask applies as for any new file
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        write(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            if mode is not None:
                os.fchmod(fd, mode)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, target)
        _fsync_folder(target.parent)
    except OSError as exc:
        reason = str(exc.strerror or exc)
        err = AtomicWriteError(exc.errno or errno.EIO, f"{what}: could not write {str(target)!r}: {reason}")
        err.reason = reason
        raise err from None
    finally:
        with contextlib.suppress(FileNotFoundError, NotADirectoryError):
            os.unlink(tmp)
    return target


def pid_alive(pid: int) -> bool:
    """Whether a process with this id runs (someone else's too); False for ids that name no process.

    >>> pid_alive(os.getpid()), pid_alive(0), pid_alive(-1)
    (True, False, False)
    """
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's live process
    except OSError:
        return False
    return True


def remove_stale_temps(folder: Path) -> list[Path]:
    """Remove, under ``folder``, the temporary files of writers that are no longer running.

    A temp file of this release names its writer's pid and goes when that
    process is gone; one of an earlier release (no pid) goes when it is more
    than an hour old. Returns the files removed.
    """
    removed: list[Path] = []
    folder = Path(folder)
    if not folder.is_dir():
        return removed
    now = time.time()
    for root, _dirs, files in os.walk(folder):
        for name in files:
            if not name.startswith("."):
                continue
            p = Path(root) / name
            m = _TEMP.match(name)
            if m is not None:
                stale = not pid_alive(int(m.group("pid")))
            elif _LEGACY.match(name):
                try:
                    stale = now - p.lstat().st_mtime > _LEGACY_AGE
                except OSError:
                    continue
            else:
                continue
            if stale:
                with contextlib.suppress(OSError):
                    p.unlink()
                    removed.append(p)
    return removed


class FolderLocked(OSError):
    """Another live process holds the folder's lock; ``pid`` names it (None if unknown)."""

    def __init__(self, folder: Path, pid: int | None):
        self.folder, self.pid = Path(folder), pid
        who = f"process {pid}" if pid else "another process"
        super().__init__(errno.EBUSY, f"{str(folder)!r} is in use by another hyparflow run ({who})")


def _lock_holder(folder: Path) -> int | None:
    """The pid holding an flock on ``folder``, from ``/proc/locks`` (None where that is not known)."""
    try:
        st = os.stat(folder)
        wanted = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
        with open("/proc/locks", encoding="ascii", errors="replace") as f:
            for line in f:
                parts = line.split()
                if len(parts) >= 6 and parts[1] == "FLOCK" and parts[5] == wanted:
                    return int(parts[4])
    except (OSError, ValueError):
        pass
    return None


@contextlib.contextmanager
def lock_folder(folder: Path) -> Iterator[Path]:
    """Hold an exclusive lock on ``folder`` (created if missing) while the block runs.

    The lock is an ``flock`` on the folder itself (nothing is written into
    it); the system releases it when the holder dies, even by kill -9. A second
    holder gets :class:`FolderLocked` at once, naming the holder's pid.
    """
    import fcntl

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise FolderLocked(folder, _lock_holder(folder)) from None
        yield folder
    finally:
        os.close(fd)  # releases the lock
