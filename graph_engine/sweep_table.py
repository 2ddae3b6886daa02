"""``sweep.csv``, written as the variants finish, so that a stopped sweep keeps what it computed.

While a sweep runs, each finished row is appended to ``sweep.csv.partial`` and
flushed. Its first line says which sweep it belongs to (a digest of the graph,
the ranges, the metrics and the options); then come the header and the rows in
the order they finished. At the end the rows are sorted by variant into
``sweep.csv`` (:func:`graph_engine.atomic.atomic_write`) and the partial file is removed.

An interrupted sweep, or one whose disk filled up, leaves ``sweep.csv.partial``
behind; the same sweep with ``resume`` reads its rows back (a row cut short by
the stop is dropped) and runs only the variants missing from it. A finished
sweep leaves the digest beside its table, in ``.sweep.csv.key``, so that
``resume`` of a sweep that is complete runs nothing.

Examples
--------
>>> _cell(0.1), _cell(True), _cell(3), _parse_cell("0.1"), _parse_cell("true"), _parse_cell("")
('0.1', 'true', '3', 0.1, True, None)
"""
from __future__ import annotations

import contextlib
import csv
import io
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from .atomic import AtomicWriteError, atomic_write
from .sweep_spec import SweepError, SweepWriteError

__all__ = ["SweepTable", "write_csv", "atomic_write_text"]

_MARK = "# hyparflow sweep in progress; finish it with --resume; sweep "
_STATES = ("ok", "warning", "error")
_INT = re.compile(r"^[+-]?\d+\Z")


class SweepTable:
    """The ``sweep.csv`` of one sweep in ``folder``: ``columns`` in order, ``key`` naming the sweep."""

    def __init__(self, folder, columns: Sequence[str], key: str, *, name: str = "sweep.csv"):
        self.folder = Path(folder)
        self.columns = list(columns)
        self.key = key
        self.path = self.folder / name
        self.partial = self.folder / f"{name}.partial"
        self.key_file = self.folder / f".{name}.key"
        self._file: Any = None  # the partial file, open for appending while the sweep runs
        self.written = 0
        self.kept: dict[int, dict[str, Any]] = {}
        self.complete = False  # resume found this sweep finished (kept holds every row)

    # -- start -----------------------------------------------------------------------------------
    def start(self, variant: Callable[[int], Mapping[str, Any]], total: int, names: Sequence[str], *,
              resume: bool = False) -> dict[int, dict[str, Any]]:
        """Write the header (the check that the folder takes files) and return the rows kept for ``resume``.

        ``variant(k)`` gives the varied values of variant ``k`` (of ``total``);
        a kept row must match them. Raises SweepError when the folder cannot
        take files or, with ``resume``, the partial file is another sweep's.
        """
        kept: dict[int, dict[str, Any]] = {}
        if resume and self.partial.is_file():
            kept = self._read(variant, total, names)
        with contextlib.suppress(OSError):  # sweep.csv is about to be another table
            self.key_file.unlink()
        lines = io.StringIO()
        lines.write(_MARK + self.key + "\n")
        w = csv.writer(lines, lineterminator="\n")
        w.writerow(self.columns)
        for row in kept.values():
            w.writerow(self._cells(row))
        try:
            atomic_write_text(self.partial, lines.getvalue())
            self._file = open(self.partial, "a", encoding="utf-8", newline="")
        except OSError as e:
            raise SweepError(f"cannot write to the output folder {str(self.folder)!r}: {e.strerror or e}") from None
        self.written = len(kept)
        self.kept = kept
        return kept

    def finished(self, variant: Callable[[int], Mapping[str, Any]], total: int,
                 names: Sequence[str]) -> dict[int, dict[str, Any]] | None:
        """The rows of ``sweep.csv`` when it is this sweep's, finished (its digest beside it), else None."""
        try:
            if self.partial.exists() or self.key_file.read_text(encoding="utf-8").strip() != self.key:
                return None
            with open(self.path, encoding="utf-8", newline="") as f:
                text = f.read()
        except (OSError, UnicodeDecodeError):
            return None
        try:
            kept = self._rows(text, self.path, variant, total, names)
        except SweepError:  # edited since: not the table this sweep wrote
            return None
        return kept if len(kept) == total else None

    def _read(self, variant, total: int, names: Sequence[str]) -> dict[int, dict[str, Any]]:
        try:
            with open(self.partial, encoding="utf-8", newline="") as f:
                first = f.readline()
                if not first.startswith(_MARK):
                    raise SweepError(f"--resume: {str(self.partial)!r} is not the file of an unfinished sweep")
                if first[len(_MARK):].strip() != self.key:
                    raise SweepError(
                        f"--resume: {str(self.partial)!r} holds another sweep (another graph file, ranges, metrics "
                        f"or options); run without --resume to start this one afresh")
                text = f.read()
        except (OSError, UnicodeDecodeError) as e:
            raise SweepError(f"--resume: cannot read {str(self.partial)!r}: {getattr(e, 'strerror', None) or e}") \
                from None
        return self._rows(text, self.partial, variant, total, names)

    def _rows(self, text: str, path: Path, variant, total: int, names: Sequence[str]) -> dict[int, dict[str, Any]]:
        """The rows of the table ``text`` (header first) that match their variants; SweepError for other columns."""
        reader = csv.reader(io.StringIO(text[:text.rfind("\n") + 1]), strict=True)  # a cut-short row ends no line
        if next(reader, None) != self.columns:
            raise SweepError(f"--resume: {str(path)!r} has other columns than this sweep")
        kept: dict[int, dict[str, Any]] = {}
        try:
            for cells in reader:
                row = self._row(cells, variant, total, names)
                if row is not None:
                    kept.setdefault(row["variant"], row)
        except csv.Error:  # a row cut short inside a quoted cell: the rows before it count
            pass
        return kept

    def _row(self, cells: list[str], variant, total: int, names: Sequence[str]) -> dict[str, Any] | None:
        """The row of ``cells``, or None when it is cut short or does not match its variant."""
        if len(cells) != len(self.columns) or not _INT.match(cells[0]):
            return None
        k = int(cells[0])
        row = dict(zip(self.columns, cells))
        if not 0 <= k < total or row["state"] not in _STATES:
            return None
        combo = variant(k)
        if any(row[n] != _cell(combo[n]) for n in names):
            return None
        try:
            seconds = float(row["time"])
        except ValueError:
            return None
        out: dict[str, Any] = {"variant": k, **combo}
        for c in self.columns:
            if c not in out:
                out[c] = _parse_cell(row[c])
        out.update(state=row["state"], time=seconds, error=row["error"])
        return out

    # -- rows ------------------------------------------------------------------------------------
    def append(self, row: Mapping[str, Any]) -> None:
        """Append ``row`` to the partial file and flush it; SweepWriteError when the disk refuses."""
        if self._file is None:
            raise SweepWriteError(f"{self.partial} is closed", kept=self.written, path=self.partial)
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(self._cells(row))
        try:
            self._file.write(buf.getvalue())
            self._file.flush()
        except OSError as e:
            self._abandon()
            raise SweepWriteError(f"cannot write {self.partial}: {e.strerror or e}", kept=self.written,
                                  path=self.partial) from None
        self.written += 1

    def finish(self, rows: Sequence[Mapping[str, Any]]) -> Path:
        """Write every row, sorted by variant, to ``sweep.csv`` (atomically), its digest beside it, and remove
        the partial file."""
        self.close()
        try:
            write_csv(sorted(rows, key=lambda r: r["variant"]), self.path, self.columns)
            atomic_write_text(self.key_file, self.key + "\n")
        except OSError as e:
            raise SweepWriteError(f"cannot write {self.path}: {e.strerror or e}", kept=self.written,
                                  path=self.partial) from None
        with contextlib.suppress(OSError):
            self.partial.unlink()
        return self.path

    def close(self) -> None:
        """Close the partial file (it stays, with every row written so far)."""
        f, self._file = self._file, None
        if f is not None:
            try:
                f.close()
            except OSError:
                pass

    def _abandon(self) -> None:
        f, self._file = self._file, None
        if f is not None:
            with contextlib.suppress(OSError):
                f.close()

    def _cells(self, row: Mapping[str, Any]) -> list[str]:
        return ["" if row.get(c) is None else _cell(row.get(c)) for c in self.columns]


# -- whole files -------------------------------------------------------------------------------
def write_csv(rows: Sequence[Mapping[str, Any]], path, columns: Sequence[str]) -> Path:
    """Write ``rows`` as CSV (``columns`` in order; None as empty) atomically (:func:`atomic_write_text`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for row in rows:
        w.writerow(["" if row.get(c) is None else _cell(row.get(c)) for c in columns])
    atomic_write_text(path, buf.getvalue())
    return path


def atomic_write_text(path, text: str) -> None:
    """Replace ``path`` by ``text`` all at once (:func:`graph_engine.atomic.atomic_write`: a temp file
    beside it named for this process, fsync, rename, fsync the folder; a replaced file keeps its mode).

    An OSError carries the system's reason (``No space left on device``).
    """
    path = Path(path)
    try:
        atomic_write(path, lambda tmp: _write_text(tmp, text), what=path.name)
    except AtomicWriteError as e:
        raise OSError(e.errno, e.reason or str(e)) from None


def _write_text(path: Path, text: str) -> None:
    path.write_text(text, encoding="utf-8", newline="")


def _cell(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _parse_cell(text: str) -> Any:
    """The value a cell was written from, as far as the text tells (``_cell`` of it gives the text back)."""
    if text == "":
        return None
    if text in ("true", "false"):
        return text == "true"
    if _INT.match(text) and str(int(text)) == text:
        return int(text)
    try:
        value = float(text)
    except ValueError:
        return text
    return value if repr(value) == text else text
