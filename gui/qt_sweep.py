"""Sweeps from the studio: vary one number param, record a scalar output, plot one against the other.

:class:`QtSweepDialog` asks for the param (``node.param`` of a number kind),
its range and count, and the metric (a scalar output ``node.output``).
:class:`QtSweep` runs :func:`graph_engine.sweep.sweep` on the graph's JSON in
a worker thread (the same code as ``hyparflow sweep``; in-process scheduler)
and reports progress and the rows as queued Qt signals; the main window plots
``metric`` against the param in the plots dock.
"""
from __future__ import annotations

import threading

from PySide6.QtCore import QObject, Qt, Signal, Slot
from PySide6.QtWidgets import (
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QDoubleSpinBox,
    QFormLayout,
    QLabel,
    QSpinBox,
)

__all__ = ["QtSweep", "QtSweepDialog", "sweepable_params", "scalar_outputs"]

_SCALARS = ("float", "int")


def sweepable_params(graph) -> list[tuple[str, object]]:
    """``("node.param", Param)`` of every unlinked number param, in node order."""
    out = []
    for n in graph.node_ids():
        for p in graph.params_of(n):
            if p.kind in _SCALARS and graph.link_to(f"{n}.{p.name}") is None:
                out.append((f"{n}.{p.name}", p))
    return out


def scalar_outputs(graph) -> list[str]:
    """``"node.output"`` of every output whose port type is a number."""
    return [f"{n}.{o.name}" for n in graph.node_ids() for o in graph.outputs_of(n) if o.type.name in _SCALARS]


class QtSweepDialog(QDialog):
    """Choose a param, its range and count, and the metric to record."""

    def __init__(self, graph, parent=None):
        super().__init__(parent)
        self.setWindowTitle("Sweep")
        self.graph = graph
        form = QFormLayout(self)
        self.param = QComboBox()
        self._params = sweepable_params(graph)
        for name, _p in self._params:
            self.param.addItem(name, name)
        self.metric_box = QComboBox()
        for name in scalar_outputs(graph):
            self.metric_box.addItem(name, name)
        self.start = QDoubleSpinBox()
        self.stop = QDoubleSpinBox()
        for box in (self.start, self.stop):
            box.setDecimals(6)
            box.setRange(-1e9, 1e9)
        self.count = QSpinBox()
        self.count.setRange(2, 1000)
        self.count.setValue(11)
        self.info = QLabel()
        self.info.setObjectName("ParamDoc")
        self.info.setWordWrap(True)
        form.addRow("param", self.param)
        form.addRow("from", self.start)
        form.addRow("to", self.stop)
        form.addRow("count", self.count)
        form.addRow("metric", self.metric_box)
        form.addRow(self.info)
        buttons = QDialogButtonBox(QDialogButtonBox.Ok | QDialogButtonBox.Cancel)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        form.addRow(buttons)
        self.ok_button = buttons.button(QDialogButtonBox.Ok)
        self.param.currentIndexChanged.connect(self._on_param)
        self._on_param(self.param.currentIndex())
        if not self._params or not self.metric_box.count():
            self.ok_button.setEnabled(False)
            self.info.setText("A sweep needs an unlinked number param and a node with a number output.")

    def _on_param(self, index: int) -> None:
        if index < 0 or index >= len(self._params):
            return
        name, p = self._params[index]
        node, pname = name.split(".")
        value = float(self.graph.node(node).params[pname])
        lo = p.min if p.min is not None else value - abs(value or 1.0)
        hi = p.max if p.max is not None else value + abs(value or 1.0)
        self.start.setValue(float(lo))
        self.stop.setValue(float(hi))
        if p.kind == "int":
            self.count.setValue(int(min(max(2, hi - lo + 1), 21)))
        self.info.setText(p.doc or "")

    def spec(self) -> tuple[str, float, float, int, str]:
        """(param, start, stop, count, metric) as chosen."""
        return (self.param.currentData(), self.start.value(), self.stop.value(), self.count.value(),
                self.metric_box.currentData())


class QtSweep(QObject):
    """Runs one sweep at a time on a worker thread.

    Signals
    -------
    progress(int, int)
    finished(object, str, str)
        rows, x column (the param), y column (the metric).
    failed(str)
    """

    progress = Signal(int, int)
    finished = Signal(object, str, str)
    failed = Signal(str)
    _progress_relay = Signal(int, int)
    _done_relay = Signal(object, str, str, str)

    def __init__(self, parent=None):
        super().__init__(parent)
        self._progress_relay.connect(self.progress, Qt.QueuedConnection)
        self._done_relay.connect(self._on_done, Qt.QueuedConnection)
        self._thread: threading.Thread | None = None
        self.rows: list | None = None

    @property
    def busy(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, graph_json: str, param: str, start: float, stop: float, count: int, metric: str,
              *, base_dir=None, integer: bool = False) -> bool:
        """Sweep ``param`` over ``count`` values from ``start`` to ``stop``, recording ``metric``."""
        if self.busy:
            return False
        if integer:
            import numpy as np

            values = sorted({int(round(v)) for v in np.linspace(start, stop, count)})
            varies = [(param, values)]
        else:
            varies = [f"{param}={start!r}:{stop!r}:{int(count)}"]

        def run():
            from graph_engine.sweep import sweep

            try:
                rows = sweep(graph_json, varies, metrics=[metric], scheduler="inprocess", base_dir=base_dir,
                             progress=lambda done, total: self._progress_relay.emit(int(done), int(total)))
            except Exception as exc:  # SweepError, GraphFileError: shown to the user as is
                self._done_relay.emit(None, param, metric, str(exc))
                return
            self._done_relay.emit(rows, param, metric, "")

        self._thread = threading.Thread(target=run, name="hyparflow-sweep", daemon=True)
        self._thread.start()
        return True

    def wait(self, timeout: float = 60.0) -> bool:
        from PySide6.QtCore import QCoreApplication, QElapsedTimer, QEventLoop, QThread

        t = QElapsedTimer()
        t.start()
        while self.busy or self.rows is None:
            if t.elapsed() > timeout * 1000:
                return False
            QCoreApplication.processEvents(QEventLoop.AllEvents, 20)
            QThread.msleep(2)
            if not self.busy:
                QCoreApplication.processEvents()
                break
        return True

    @Slot(object, str, str, str)
    def _on_done(self, rows, param: str, metric: str, error: str) -> None:
        if error:
            self.rows = []
            self.failed.emit(error)
            return
        self.rows = rows
        self.finished.emit(rows, param, metric)
