"""A terminal progress bar that listens to engine events (or is driven by a sweep).

The bar draws only on a terminal: by default it is enabled when its stream
(stderr) is a TTY, so redirected output and logs stay clean.

Examples
--------
>>> import io
>>> out = io.StringIO()
>>> bar = ProgressBar(stream=out, enabled=True, width=10, min_interval=0)
>>> bar.update(5, 10, "normals")
>>> bar.render("normals")
'[#####.....]  5/10  50%  normals'
>>> bar.close()
"""
from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

__all__ = ["ProgressBar"]


class ProgressBar:
    """``[#####.....]  5/10  50%  label  eta 3s`` redrawn in place with ``\\r``.

    Parameters
    ----------
    total : int
        Number of steps (may be given later by :meth:`update` or a ``progress`` event).
    stream : text stream
        Where to draw (default ``sys.stderr``).
    enabled : bool, optional
        Draw at all; default: whether ``stream`` is a terminal.
    width : int
        Characters of the bar itself.
    min_interval : float
        Seconds between redraws (the last step always draws).
    """

    def __init__(
        self,
        total: int = 0,
        *,
        stream: TextIO | None = None,
        enabled: bool | None = None,
        width: int = 30,
        min_interval: float = 0.1,
    ):
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            try:
                enabled = bool(self.stream.isatty())
            except Exception:
                enabled = False
        self.enabled = enabled
        self.total = int(total)
        self.done = 0
        self.width = int(width)
        self.min_interval = float(min_interval)
        self._start = time.perf_counter()
        self._last_draw = float("-inf")
        self._last_len = 0
        self._drawn = False

    # -- driving -----------------------------------------------------------------
    def update(self, done: int, total: int | None = None, label: str = "") -> None:
        """Show ``done`` of ``total`` steps (``label``: what is running or just finished)."""
        self.done = int(done)
        if total is not None:
            self.total = int(total)
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.done < self.total and now - self._last_draw < self.min_interval:
            return
        self._last_draw = now
        self._draw(self.render(label, now - self._start))

    def render(self, label: str = "", elapsed: float = 0.0) -> str:
        """The text of the bar (without ``\\r``)."""
        total = max(self.total, 0)
        frac = min(self.done / total, 1.0) if total else 0.0
        filled = int(round(frac * self.width))
        digits = len(str(total))
        text = f"[{'#' * filled}{'.' * (self.width - filled)}] {self.done:>{digits}}/{total} {frac:4.0%}"
        if label:
            text += f"  {label}"
        if 0 < self.done < total and elapsed > 0:
            eta = elapsed / self.done * (total - self.done)
            text += f"  eta {_duration(eta)}"
        return text

    def close(self) -> None:
        """End the line (if anything was drawn)."""
        if self.enabled and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- listening to an engine -----------------------------------------------------
    def attach(self, events) -> Callable[[], None]:
        """Follow an evaluation's ``progress`` and ``evaluation_finished`` events; returns a detach function.

        Events may come from an evaluation thread; drawing is a plain write.
        """
        offs = [
            events.connect("progress", self._on_progress),
            events.connect("evaluation_finished", self._on_evaluation_finished),
        ]

        def detach() -> None:
            for off in offs:
                off()

        return detach

    def _on_progress(self, done: int, total: int, node_id: str = "", **_) -> None:
        self.update(done, total, node_id or "")

    def _on_evaluation_finished(self, **_) -> None:
        if self.total:
            self.update(self.total, self.total)
        self.close()

    def _draw(self, text: str) -> None:
        pad = " " * max(self._last_len - len(text), 0)
        self._last_len = len(text)
        self.stream.write("\r" + text + pad)
        self.stream.flush()
        self._drawn = True


def _duration(seconds: float) -> str:
    """``42s``, ``3m05s``, ``1h02m``.

    >>> _duration(42.4), _duration(185), _duration(3725)
    ('42s', '3m05s', '1h02m')
    """
    s = int(round(seconds))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{s % 3600 // 60:02d}m"
