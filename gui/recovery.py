"""Not losing work: recent files, autosave to a recovery file, and the offer after a crash.

Each running studio writes its document every 30 s (when it changed since the
last write) to ``<recovery dir>/autosave-<pid>.json`` with a small side file
``autosave-<pid>.info.json`` naming the document's path. A clean exit removes
both. At start, a recovery file whose process is gone is the sign of a crash:
the studio offers it back. The recovery folder is ``HYPARFLOW_RECOVERY_DIR`` when
set, else the application data folder (``QStandardPaths.AppDataLocation``).
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

from PySide6.QtCore import QObject, QSettings, QStandardPaths, QTimer, Signal

__all__ = ["RecentFiles", "Autosaver", "Recovery", "recovery_dir", "find_recoveries", "AUTOSAVE_INTERVAL_MS"]

AUTOSAVE_INTERVAL_MS = 30_000


def recovery_dir() -> Path:
    """Where recovery files go (``HYPARFLOW_RECOVERY_DIR`` overrides)."""
    env = os.environ.get("HYPARFLOW_RECOVERY_DIR")
    if env:
        return Path(env)
    base = QStandardPaths.writableLocation(QStandardPaths.AppDataLocation)
    return Path(base or Path.home() / ".hyparflow") / "recovery"


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", encoding="utf-8", newline="\n") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return False
    return True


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
    """A recovery file left by a studio that did not exit cleanly."""

    path: Path          # the autosaved graph JSON
    info_path: Path
    source: str | None  # the document it was autosaved from (None: untitled)
    saved_at: float     # time.time() of the write
    pid: int

    def text(self) -> str:
        return self.path.read_text(encoding="utf-8")

    def discard(self) -> None:
        for p in (self.path, self.info_path):
            try:
                p.unlink()
            except FileNotFoundError:
                pass


def find_recoveries(directory: Path | None = None) -> list[Recovery]:
    """Recovery files of studios that are no longer running, newest first."""
    directory = Path(directory) if directory is not None else recovery_dir()
    found = []
    if not directory.is_dir():
        return found
    for info_path in directory.glob("autosave-*.info.json"):
        try:
            info = json.loads(info_path.read_text(encoding="utf-8"))
            pid = int(info.get("pid", -1))
        except (OSError, ValueError, TypeError, AttributeError):
            continue
        path = info_path.with_name(info_path.name.replace(".info.json", ".json"))
        if not path.is_file() or _pid_alive(pid):
            continue
        source = info.get("source")
        found.append(Recovery(path, info_path, source if isinstance(source, str) else None,
                              float(info.get("saved_at", 0.0) or 0.0), pid))
    found.sort(key=lambda r: r.saved_at, reverse=True)
    return found


class Autosaver(QObject):
    """Writes the document to its recovery file every ``interval_ms`` when it changed.

    Parameters
    ----------
    snapshot : callable () -> (text, source path or None)
        The document's graph JSON and its file path.
    directory : Path, optional
        Default :func:`recovery_dir`.

    Call :meth:`mark_dirty` on every edit; :meth:`discard` on a clean exit.
    """

    saved = Signal(str)

    def __init__(self, snapshot, directory: Path | None = None, interval_ms: int = AUTOSAVE_INTERVAL_MS, parent=None):
        super().__init__(parent)
        self.snapshot = snapshot
        self.directory = Path(directory) if directory is not None else recovery_dir()
        self.path = self.directory / f"autosave-{os.getpid()}.json"
        self.info_path = self.directory / f"autosave-{os.getpid()}.info.json"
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
            text, source = self.snapshot()
            _atomic_write(self.path, text)
            info = {"pid": os.getpid(), "source": None if source is None else str(source), "saved_at": time.time()}
            _atomic_write(self.info_path, json.dumps(info, indent=2) + "\n")
        except Exception as exc:  # never let autosave take the app down; report it
            self.last_error = f"autosave failed: {exc}"
            return False
        self._dirty = False
        self.writes += 1
        self.saved.emit(str(self.path))
        return True

    def discard(self) -> None:
        """Remove this studio's recovery file (a clean exit, or the document was saved)."""
        for p in (self.path, self.info_path):
            try:
                p.unlink()
            except FileNotFoundError:
                pass
        self._dirty = False

    def stop(self) -> None:
        self.timer.stop()
