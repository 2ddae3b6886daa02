"""Not losing work: recent files, autosave to a recovery file, and the offer after a crash.

Each running studio is a *session* with a name of its own,
``<pid>-<start time>-<random>``, so a restarted studio that happens to get the
same process id (a container restarts its one process as pid 1 every time)
never takes an earlier session's files for its own. Every 30 s (when the
document changed since the last write) the session writes its document to
``<recovery dir>/autosave-<session>.json`` with a small side file
``autosave-<session>.info.json`` naming the document's path. While it runs it
holds an exclusive lock on ``autosave-<session>.lock``; the operating system
drops the lock when the process ends, however it ends. A clean exit removes
the three files.

At every start, with or without a file to open, the studio offers the
*unclaimed* recovery files: those whose session's lock nobody holds (the
studio that wrote them is gone). The user recovers, discards or keeps each
for later; a recovery file is only removed after that choice (a recovered one
once the new session has written its own copy). The recovery folder is
``HYPARFLOW_RECOVERY_DIR`` when set, else the application data folder
(``QStandardPaths.AppDataLocation``).
"""
from __future__ import annotations

import json
import os
import secrets
import time
from dataclasses import dataclass
from pathlib import Path

from PySide6.QtCore import QObject, QSettings, QStandardPaths, QTimer, Signal

from graph_engine.atomic import atomic_write, pid_alive, remove_stale_temps

__all__ = ["RecentFiles", "Autosaver", "Recovery", "SessionLock", "recovery_dir", "find_recoveries",
           "new_session_id", "AUTOSAVE_INTERVAL_MS"]

AUTOSAVE_INTERVAL_MS = 30_000
_PREFIX = "autosave-"


def recovery_dir() -> Path:
    """Where recovery files go (``HYPARFLOW_RECOVERY_DIR`` overrides)."""
    env = os.environ.get("HYPARFLOW_RECOVERY_DIR")
    if env:
        return Path(env)
    base = QStandardPaths.writableLocation(QStandardPaths.AppDataLocation)
    return Path(base or Path.home() / ".hyparflow") / "recovery"


def new_session_id() -> str:
    """A name no other studio session has: process id, start time (ms) and 32 random bits.

    >>> a, b = new_session_id(), new_session_id()
    >>> a != b and a.split("-")[0] == str(os.getpid())
    True
    """
    return f"{os.getpid()}-{int(time.time() * 1000)}-{secrets.token_hex(4)}"


def _write_text(path: Path, text: str) -> None:
    """``text`` into ``path`` through a temporary file renamed over it (:func:`graph_engine.atomic.atomic_write`)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8", newline="\n"), what="autosave")


class SessionLock:
    """An exclusive lock on a file, held while a session lives (``fcntl.flock``; ``msvcrt`` on Windows).

    The operating system releases it when the process ends, even by ``kill -9``,
    so "nobody holds the lock" means "the session is gone" — whatever its pid.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self._fd: int | None = None

    def acquire(self) -> bool:
        """Take the lock without waiting; False when another process holds it."""
        if self._fd is not None:
            return True
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o600)
        try:
            _lock(fd)
        except OSError:
            os.close(fd)
            return False
        self._fd = fd
        return True

    def release(self, *, remove: bool = False) -> None:
        if self._fd is None:
            return
        if remove:  # unlink while still holding it: nobody can take a lock on a file about to vanish
            self.path.unlink(missing_ok=True)
        try:
            _unlock(self._fd)
        finally:
            os.close(self._fd)
            self._fd = None

    @property
    def held(self) -> bool:
        return self._fd is not None


try:
    import fcntl

    def _lock(fd: int) -> None:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)

    def _unlock(fd: int) -> None:
        fcntl.flock(fd, fcntl.LOCK_UN)
except ImportError:  # pragma: no cover - Windows
    import msvcrt

    def _lock(fd: int) -> None:
        os.lseek(fd, 0, os.SEEK_SET)
        msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)

    def _unlock(fd: int) -> None:
        os.lseek(fd, 0, os.SEEK_SET)
        msvcrt.locking(fd, msvcrt.LK_UNLCK, 1)


class RecentFiles:
    """The most recently opened or saved graph files, kept in QSettings (newest first)."""

    KEY = "recentFiles"

    def __init__(self, settings: QSettings, limit: int = 10):
        self.settings = settings
        self.limit = limit

    def paths(self) -> list[str]:
        value = self.settings.value(self.KEY, [])
        if isinstance(value, str):
            value = [value] if value else []
        return [str(v) for v in (value or [])]

    def add(self, path) -> None:
        p = str(Path(path).resolve())
        items = [q for q in self.paths() if q != p]
        self.settings.setValue(self.KEY, [p] + items[: self.limit - 1])
        self.settings.sync()

    def remove(self, path) -> None:
        p = str(Path(path).resolve())
        self.settings.setValue(self.KEY, [q for q in self.paths() if q != p])
        self.settings.sync()

    def clear(self) -> None:
        self.settings.setValue(self.KEY, [])
        self.settings.sync()


@dataclass
class Recovery:
    """A recovery file left by a studio session that did not exit cleanly."""

    path: Path          # the autosaved graph JSON
    info_path: Path
    source: str | None  # the document it was autosaved from (None: untitled)
    saved_at: float     # time.time() of the write
    pid: int
    session: str = ""
    lock_path: Path | None = None

    def text(self) -> str:
        return self.path.read_text(encoding="utf-8")

    def claim(self) -> SessionLock | None:
        """Hold the dead session's lock while the user decides (None: another studio claimed it first)."""
        if self.lock_path is None:
            return None
        lock = SessionLock(self.lock_path)
        return lock if lock.acquire() else None

    def discard(self) -> None:
        """Remove the recovery file, its side file and its lock file."""
        for p in (self.path, self.info_path, self.lock_path):
            if p is not None:
                p.unlink(missing_ok=True)


def _session_of(info_path: Path) -> str:
    return info_path.name[len(_PREFIX):-len(".info.json")]


def _unclaimed(lock_path: Path, pid: int) -> bool:
    """Whether the session behind a recovery file is gone."""
    if lock_path.exists():
        probe = SessionLock(lock_path)
        if not probe.acquire():
            return False  # its studio still runs
        probe.release()
        return True
    # written by a studio without session locks (a name with its pid only): another process with that
    # pid may be anything, so only a pid that is not running proves it gone -- and our own pid never
    # names a file of ours (this session's names carry its start time and a random part)
    return pid == os.getpid() or not pid_alive(pid)


def find_recoveries(directory: Path | None = None, *, own_session: str | None = None) -> list[Recovery]:
    """Recovery files of studio sessions that are gone, newest first (``own_session`` is never listed).

    Lock files of ended sessions that never wrote a recovery file, and the temporary files of autosaves
    that a dead studio left half-written, are removed on the way.
    """
    directory = Path(directory) if directory is not None else recovery_dir()
    found = []
    if not directory.is_dir():
        return found
    remove_stale_temps(directory)
    for info_path in directory.glob(f"{_PREFIX}*.info.json"):
        session = _session_of(info_path)
        if session == own_session:
            continue
        try:
            info = json.loads(info_path.read_text(encoding="utf-8"))
            pid = int(info.get("pid", -1))
        except (OSError, ValueError, TypeError, AttributeError):
            continue
        path = info_path.with_name(f"{_PREFIX}{session}.json")
        lock_path = info_path.with_name(f"{_PREFIX}{session}.lock")
        if not path.is_file() or not _unclaimed(lock_path, pid):
            continue
        source = info.get("source")
        try:
            saved_at = float(info.get("saved_at", 0.0) or 0.0)
        except (TypeError, ValueError):
            saved_at = 0.0
        found.append(Recovery(path, info_path, source if isinstance(source, str) else None, saved_at, pid,
                              session, lock_path if lock_path.exists() else None))
    for lock_path in directory.glob(f"{_PREFIX}*.lock"):  # sessions that ended without unsaved work
        session = lock_path.name[len(_PREFIX):-len(".lock")]
        if session != own_session and not lock_path.with_name(f"{_PREFIX}{session}.info.json").exists():
            probe = SessionLock(lock_path)
            if probe.acquire():
                probe.release(remove=True)
    found.sort(key=lambda r: r.saved_at, reverse=True)
    return found


class Autosaver(QObject):
    """Writes the document to this session's recovery file every ``interval_ms`` when it changed.

    Parameters
    ----------
    snapshot : callable () -> (text, source path or None)
        The document's graph JSON and its file path.
    directory : Path, optional
        Default :func:`recovery_dir`.

    Call :meth:`mark_dirty` on every edit; :meth:`discard` when the work is saved
    and :meth:`close` on a clean exit.
    """

    saved = Signal(str)

    def __init__(self, snapshot, directory: Path | None = None, interval_ms: int = AUTOSAVE_INTERVAL_MS, parent=None):
        super().__init__(parent)
        self.snapshot = snapshot
        self.directory = Path(directory) if directory is not None else recovery_dir()
        self.session = new_session_id()
        self.started_at = time.time()
        self.path = self.directory / f"{_PREFIX}{self.session}.json"
        self.info_path = self.directory / f"{_PREFIX}{self.session}.info.json"
        self.lock = SessionLock(self.directory / f"{_PREFIX}{self.session}.lock")
        self._dirty = False
        self.writes = 0
        self.last_error: str | None = None
        self.timer = QTimer(self)
        self.timer.setInterval(interval_ms)
        self.timer.timeout.connect(self.autosave)
        self.timer.start()

    def mark_dirty(self) -> None:
        self._dirty = True

    def autosave(self, force: bool = False) -> bool:
        """Write the recovery file now if the document changed (or ``force``); returns whether it wrote."""
        if not (self._dirty or force):
            return False
        try:
            if not self.lock.acquire():  # pragma: no cover - a session name is never shared
                raise OSError(f"{self.lock.path} is locked by another process")
            text, source = self.snapshot()
            _write_text(self.path, text)
            info = {"pid": os.getpid(), "session": self.session, "started_at": self.started_at,
                    "source": None if source is None else str(source), "saved_at": time.time()}
            _write_text(self.info_path, json.dumps(info, indent=2) + "\n")
        except Exception as exc:  # never let autosave take the app down; report it
            self.last_error = f"autosave failed: {exc}"
            return False
        self._dirty = False
        self.writes += 1
        self.saved.emit(str(self.path))
        return True

    def discard(self) -> None:
        """Remove this session's recovery file (the document was saved, or knowingly discarded)."""
        for p in (self.path, self.info_path):
            p.unlink(missing_ok=True)
        self._dirty = False

    def stop(self) -> None:
        self.timer.stop()

    def close(self) -> None:
        """A clean exit: stop, remove the recovery file, release and remove the session lock."""
        self.stop()
        self.discard()
        self.lock.release(remove=True)
