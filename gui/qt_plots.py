"""The plots dock: top views of nets, the generating curves of translational nets, sweeps (pyqtgraph).

Three tabs:

* **Top view** — the (x, y) projection of every previewed net: its two
  families of polylines f_i. and f_.j (one curve per family, polylines
  separated by gaps), polylines and line segments likewise.
* **Generating curves** — the polylines u and v of each translational net
  n_ij = u_i + v_j (eq. 4), with their vertices, in the viewport's
  isometric view (a parallel projection: the curves are often planar in
  vertical planes, which a top view would flatten to segments).
* **Sweep** — a sweep's metric against its parameter (:meth:`QtPlots.show_sweep`).

Which values are plotted how is a table (:data:`PLOTTERS`), like the 3D
viewport's :data:`gui.visuals.VISUALS`. The curves of a value are plain numpy
(:func:`curves_for`, within a budget of points: a large net is drawn by every
s-th polyline), so the studio makes them off the GUI thread;
:meth:`QtPlots.show_curves` then updates a node's curves in place.
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QRectF, QTimer
from PySide6.QtWidgets import QGraphicsItem, QTabWidget, QVBoxLayout, QWidget

from gui.visuals import CONORMAL_COLOR, LINES_COLOR, NET_COLOR, POLYLINE_COLOR
from nodes.geometry.types import AffineMinimalNet, TranslationalNet
from nodes.types import Lines

__all__ = ["QtPlots", "PLOTTERS", "PLOT_BACKGROUND", "U_COLOR", "V_COLOR", "ISO_VIEW", "iso_projection", "curves_for",
           "PLOT_BUDGET", "MAX_SYMBOLS"]

PLOT_BACKGROUND = "#1f2227"
PLOT_FOREGROUND = "#c9ced6"
U_COLOR = "#ff7a59"   # the generating polyline u (index i)
V_COLOR = "#4dd0b5"   # the generating polyline v (index j)
SWEEP_COLOR = "#ffd54f"
#: points one value's curves may have (a larger net is plotted by every s-th row and column)
PLOT_BUDGET = 8_000
#: curves with more points are drawn without antialiasing (several times faster to paint)
SMOOTH_POINTS = 2_000
#: curves with more points show no vertex symbols (thousands of markers read as a thick line, and
#: cost tens of milliseconds to make)
MAX_SYMBOLS = 200
#: a plot that follows its curves re-frames them when they leave the view or fill less of it than this
REFRAME_FILL = 0.6
#: while the studio is busy, new curves wait for its end at most this long (then what there is is shown)
BUSY_DEFER_MS = 1000

# (plot name, curve label or None, x, y, pen colour, symbol or None); x and y may hold NaN gaps
Curve = tuple[str, str, np.ndarray, np.ndarray, str, str | None]


def _box(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float, float] | None:
    """(x min, x max, y min, y max) of a curve's finite points (None: it has none)."""
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        return None
    xs, ys = np.asarray(x)[ok], np.asarray(y)[ok]
    return float(xs.min()), float(xs.max()), float(ys.min()), float(ys.max())


def _gapped(polylines) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate (K, >=2) polylines into x, y arrays with a NaN between consecutive polylines."""
    xs, ys = [], []
    for line in polylines:
        xs.extend([line[:, 0], [np.nan]])
        ys.extend([line[:, 1], [np.nan]])
    if not xs:
        return np.empty(0), np.empty(0)
    return np.concatenate(xs[:-1]), np.concatenate(ys[:-1])


def _families(points: np.ndarray, color: str, what: str, budget: int = PLOT_BUDGET) -> list[Curve]:
    """The polylines f_i. (rows) and f_.j (columns) of an (M, N, 3) net, one curve per family."""
    from gui.visuals import grid_take, net_stride

    M, N = points.shape[:2]
    if 2 * M * N > budget:  # every s-th row and column: the plot shows the net's shape, not each polyline
        s = net_stride(M, N, budget // 2)
        points = points[grid_take(M, s)][:, grid_take(N, s)]
        M, N = points.shape[:2]
    # a NaN column/row after each polyline separates them; one reshape, no Python loop
    rows = np.concatenate([points[..., :2], np.full((M, 1, 2), np.nan)], axis=1).reshape(-1, 2)[:-1]
    cols = np.concatenate([points.transpose(1, 0, 2)[..., :2], np.full((N, 1, 2), np.nan)], axis=1).reshape(-1, 2)[:-1]
    # one legend entry per net: its two families share the colour (the second curve has no label)
    return [("top", what, rows[:, 0], rows[:, 1], color, None),
            ("top", None, cols[:, 0], cols[:, 1], color, None)]


def _net_curves(value, port: str, budget: int) -> list[Curve]:
    points = np.asarray(value.points if isinstance(value, AffineMinimalNet) else value, dtype=float)
    return _families(points, NET_COLOR, port, budget)


#: the parallel projection of the generating-curves plot: the viewport's iso view direction and up vector
ISO_VIEW = ((-1.0, -1.35, 0.95), (0.0, 0.0, 1.0))


def iso_projection(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Screen coordinates (right, up) of 3D points seen along :data:`ISO_VIEW`.

    >>> r, u = iso_projection(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    >>> float(r[1]), round(float(u[1]), 3)
    (0.0, 0.87)
    """
    d, up = (np.asarray(v, dtype=float) for v in ISO_VIEW)
    d /= np.linalg.norm(d)
    right = np.cross(-d, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, -d)
    p = np.asarray(points, dtype=float)
    return p @ right, p @ true_up


def _translational_curves(n: TranslationalNet, port: str, budget: int) -> list[Curve]:
    from gui.visuals import translational_grid

    curves = _families(translational_grid(n, budget // 2)[0], CONORMAL_COLOR, port, budget)
    for label, poly, color, symbol in (("u", n.u, U_COLOR, "o"), ("v", n.v, V_COLOR, "s")):
        r, u = iso_projection(poly)
        curves.append(("curves", f"{port} {label}", r, u, color, symbol))
    return curves


def _array_curves(arr: np.ndarray, port: str, budget: int) -> list[Curve]:
    if arr.dtype.kind not in "fiu" or arr.shape[-1:] != (3,):
        return []
    if arr.ndim == 3 and min(arr.shape[:2]) >= 1:
        return _net_curves(arr, port, budget)
    if arr.ndim == 2 and arr.shape[0] >= 2:
        a = np.asarray(arr[:: max(1, -(-len(arr) // budget))], dtype=float)
        return [("top", port, a[:, 0], a[:, 1], POLYLINE_COLOR, None)]
    return []


def _lines_curves(lines: Lines, port: str, budget: int) -> list[Curve]:
    seg = np.asarray(lines.segments).reshape(-1, 2, 3)
    if not len(seg):
        return []
    seg = np.asarray(seg[:: max(1, -(-3 * len(seg) // budget))], dtype=float)
    x, y = _gapped(seg)
    return [("top", f"{port} ({lines.name})", x, y, LINES_COLOR, None)]


#: value type -> fn(value, port, budget) -> curves
PLOTTERS: dict[type, Callable[[object, str, int], list[Curve]]] = {
    AffineMinimalNet: _net_curves,
    TranslationalNet: _translational_curves,
    np.ndarray: _array_curves,
    Lines: _lines_curves,
}


def curves_for(value, port: str, budget: int = PLOT_BUDGET) -> list[Curve]:
    """The plot curves of one output value (no Qt: safe off the GUI thread), within ``budget`` points."""
    for cls in type(value).__mro__:
        fn = PLOTTERS.get(cls)
        if fn is not None:
            return fn(value, port, budget)
    return []


def node_curves(values: dict, budget: int = PLOT_BUDGET) -> list[Curve]:
    """The curves of every output of a node."""
    out: list[Curve] = []
    for port, value in (values or {}).items():
        out.extend(curves_for(value, str(port), budget))
    return out


class QtPlots(QWidget):
    """2D plots of the previewed nets and of sweeps (see the module docstring)."""

    def __init__(self, parent=None):
        super().__init__(parent)
        pg.setConfigOptions(background=PLOT_BACKGROUND, foreground=PLOT_FOREGROUND, antialias=True)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        self.tabs = QTabWidget(self)
        layout.addWidget(self.tabs)
        self.plots: dict[str, pg.PlotWidget] = {}
        for key, title, xl, yl, equal in (("top", "Top view", "x", "y", True),
                                           ("curves", "Generating curves", "iso view", "", True),
                                           ("sweep", "Sweep", "", "", False)):
            w = pg.PlotWidget(self)
            item = w.getPlotItem()
            item.showGrid(x=True, y=True, alpha=0.18)
            item.setLabel("bottom", xl)
            item.setLabel("left", yl)
            if equal:
                w.setAspectLocked(True)
            item.addLegend(offset=(8, 8), labelTextColor=PLOT_FOREGROUND, brush=pg.mkBrush(31, 34, 39, 200))
            for side in ("left", "bottom", "top", "right"):
                # the axes (and the grid they draw) are re-drawn from a pixmap unless their range or size
                # changed: a curve's new points repaint the curve, not the grid's dozens of translucent lines
                item.getAxis(side).setCacheMode(QGraphicsItem.DeviceCoordinateCache)
            if key != "sweep":
                # framed by show_curves (once, and only when the curves leave the view): pyqtgraph's auto
                # range re-frames on every new point and re-lays the axes out each time, a second paint
                item.getViewBox().disableAutoRange()
                item.getViewBox().sigRangeChangedManually.connect(lambda *_, key=key: self._stop_following(key))
            self.plots[key] = w
            self.tabs.addTab(w, title)
        self._follow = {key: True for key in self.plots}   # False once the user zoomed or panned the plot
        self._items: dict[str, list[tuple[str, pg.PlotDataItem]]] = {}
        self._bounds: dict[int, tuple[float, float, float, float] | None] = {}   # id(curve) -> its data's box
        self.sweep_item: pg.PlotDataItem | None = None
        self.node_label = lambda node_id: node_id
        self.busy = False
        self._pending: dict[str, list] = {}   # node id -> curves waiting for the end of a busy spell
        self._apply_timer = QTimer(self)       # applies them, one node per turn of the event loop
        self._apply_timer.setSingleShot(True)
        self._apply_timer.setInterval(0)
        self._apply_timer.timeout.connect(self._apply_pending)
        self._defer_timer = QTimer(self)
        self._defer_timer.setSingleShot(True)
        self._defer_timer.setInterval(BUSY_DEFER_MS)
        self._defer_timer.timeout.connect(self._on_overdue)
        self._overdue = False                 # the curves waited BUSY_DEFER_MS: shown even while busy

    # ------------------------------------------------------------------ busy spells
    def set_busy(self, busy: bool) -> None:
        """While the studio evaluates or builds previews, new curves wait for its end (at most
        :data:`BUSY_DEFER_MS`) and are then applied one node per turn.

        pyqtgraph paints in Python: next to a worker thread building previews it gets the interpreter
        half the time, and every node's curves would repaint the plot; at the end, the plot is painted
        once for all of them, alone. Curves still waiting when the studio is busy again (a vertex
        drag's next step) wait for that spell's end too: their paint would share the CPUs and the
        interpreter with the fit the user waits for (at most :data:`BUSY_DEFER_MS` from then on).
        """
        self.busy = bool(busy)
        if not self._pending:
            return
        if not self.busy:
            self._defer_timer.stop()
            self._apply_timer.start()
        elif not self._overdue and not self._defer_timer.isActive():
            self._defer_timer.start()

    def _on_overdue(self) -> None:
        self._overdue = True
        self._apply_timer.start()

    def _apply_pending(self) -> None:
        """Show the waiting curves of one node (the next turn shows the next), unless the studio is busy again."""
        if self._pending and (not self.busy or self._overdue):
            self._apply_one()
        if self._pending and (not self.busy or self._overdue):
            self._apply_timer.start()

    def _apply_one(self) -> None:
        node_id = next(iter(self._pending))
        self._show_curves_now(node_id, self._pending.pop(node_id))
        if not self._pending:
            self._overdue = False

    # ------------------------------------------------------------------ nodes
    def show_values(self, node_id: str, values: dict) -> None:
        """Plot a node's nets, translational nets, polylines and lines (replacing its previous curves)."""
        self.show_curves(node_id, node_curves(values))

    def show_curves(self, node_id: str, curves: list) -> None:
        """Show a node's curves: in place (``setData``) when they are the same curves with new points.

        New curves re-frame their plot; new points keep the view while they stay in it and fill it
        (see :meth:`_frame`), and a view the user zoomed or panned is kept.
        """
        if self.busy:
            self._pending[node_id] = curves
            if not self._defer_timer.isActive():
                self._defer_timer.start()
            return
        self._pending.pop(node_id, None)
        self._show_curves_now(node_id, curves)

    @property
    def pending(self) -> bool:
        """Whether curves wait to be shown (the end of a busy spell, or the next turns)."""
        return bool(self._pending)

    def flush(self) -> None:
        """Apply the curves waiting for the end of a busy spell now."""
        while self._pending:
            self._apply_one()
        self._defer_timer.stop()

    def _show_curves_now(self, node_id: str, curves: list) -> None:
        """Each curve that a node had before (the same plot, legend entry and colour) gets its new points in
        place (``setData``); only the others are made, and those it no longer has removed."""
        old = self._items.get(node_id, [])
        free: dict[tuple, list[pg.PlotDataItem]] = {}
        for plot, item in old:
            free.setdefault((plot, item.opts.get("name"), item.curve_color), []).append(item)
        items, changed, added = [], set(), set()
        for plot, label, x, y, color, symbol in curves:
            name = self._legend(node_id, label)
            symbol = symbol if symbol and len(x) <= MAX_SYMBOLS else None
            same = free.get((plot, name, color))
            if same:
                item = same.pop(0)
                item.setData(x, y, antialias=len(x) <= SMOOTH_POINTS, symbol=symbol)
                changed.add(plot)
            else:
                item = pg.PlotDataItem(x, y, pen=pg.mkPen(color, width=2 if plot == "curves" else 1.2),
                                       connect="finite", name=name, antialias=len(x) <= SMOOTH_POINTS,
                                       symbol=symbol, symbolSize=6, symbolBrush=color, symbolPen=None,
                                       # a change of the vertical range does not feed every curve its data
                                       # again (the limit guards against extreme zoom; these are drawings)
                                       dynamicRangeLimit=None)
                item.curve_label = label  # the legend is "<node name>.<label>": renaming the node rebuilds it
                item.curve_color = color
                self.plots[plot].addItem(item)
                added.add(plot)
            self._bounds[id(item)] = _box(x, y)
            items.append((plot, item))
        for plot, item in old:
            if item in free.get((plot, item.opts.get("name"), item.curve_color), ()):
                self.plots[plot].removeItem(item)
                self._bounds.pop(id(item), None)
                changed.add(plot)
        if items:
            self._items[node_id] = items
        else:
            self._items.pop(node_id, None)
        for plot in added | changed:
            self._frame(plot, new=plot in added)

    def _stop_following(self, plot: str) -> None:
        """The user zoomed or panned ``plot``: keep that view."""
        self._follow[plot] = False

    def _frame(self, plot: str, *, new: bool) -> None:
        """Frame a plot's curves: new curves always; changed ones, while the plot follows them (the user has
        not zoomed or panned it since, or asked for auto range again with its "A" button), only when they
        leave the view or fill less than :data:`REFRAME_FILL` of it. One range change, one layout of the axes."""
        vb = self.plots[plot].getPlotItem().getViewBox()
        if any(vb.autoRangeEnabled()):     # the "A" button: follow the curves again (framed here, not by pyqtgraph)
            vb.disableAutoRange()
            self._follow[plot] = True
            new = True
        if new:
            self._follow[plot] = True
        elif not self._follow[plot]:
            return
        boxes = [b for node in self._items.values() for p, item in node if p == plot
                 for b in (self._bounds.get(id(item)),) if b is not None]
        if not boxes:
            return
        x0, x1 = min(b[0] for b in boxes), max(b[1] for b in boxes)
        y0, y1 = min(b[2] for b in boxes), max(b[3] for b in boxes)
        if not new:
            (vx0, vx1), (vy0, vy1) = vb.viewRange()
            inside = vx0 <= x0 and x1 <= vx1 and vy0 <= y0 and y1 <= vy1
            fill = max((x1 - x0) / max(vx1 - vx0, 1e-300), (y1 - y0) / max(vy1 - vy0, 1e-300))
            if inside and fill >= REFRAME_FILL:
                return
        vb.setRange(QRectF(x0, y0, x1 - x0, y1 - y0), disableAutoRange=False)

    def _legend(self, node_id: str, label: str | None) -> str | None:
        """The legend entry of a curve: the node's name (its nickname) and the curve's label (None: none)."""
        return None if label is None else f"{self.node_label(node_id)}.{label}"

    def set_node_label(self, fn) -> None:
        """How nodes are named in legends (``fn(node_id) -> str``, e.g. their nicknames)."""
        self.node_label = fn

    def rename_node(self, node_id: str) -> None:
        """A node's name changed: rename its legend entries."""
        items = self._items.get(node_id)
        if not items:
            return
        for plot, item in items:
            label = getattr(item, "curve_label", None)
            if label is None:
                continue
            new = self._legend(node_id, label)
            item.opts["name"] = new
            legend = self.plots[plot].getPlotItem().legend
            if legend is not None:
                legend.removeItem(item)
                legend.addItem(item, new)

    def items_for(self, node_id: str) -> list[pg.PlotDataItem]:
        """The curves currently plotted for ``node_id``."""
        return [item for _, item in self._items.get(node_id, [])]

    def remove_node(self, node_id: str, *, frame: bool = True) -> None:
        """Remove a node's curves (no error if it has none); the plots that follow their curves frame the rest."""
        self._pending.pop(node_id, None)
        if not self._pending:
            self._overdue = False
        removed = self._items.pop(node_id, [])
        for plot, item in removed:
            self.plots[plot].removeItem(item)
            self._bounds.pop(id(item), None)
        if frame:
            for plot in {p for p, _ in removed}:
                self._frame(plot, new=False)

    def clear(self) -> None:
        """Remove every node's curves and the sweep."""
        for node_id in list(self._items):
            self.remove_node(node_id, frame=False)
        if self.sweep_item is not None:
            self.plots["sweep"].removeItem(self.sweep_item)
            self.sweep_item = None

    # ------------------------------------------------------------------ sweeps
    def show_sweep(self, rows: list[dict], x: str, y: str) -> pg.PlotDataItem:
        """Plot column ``y`` of a sweep's rows against column ``x`` (sorted by x) and show the Sweep tab.

        Rows whose ``y`` is missing, None or NaN (a failed sweep point) are left out.
        Raises ValueError naming the column and row when a column is absent from
        every row or a value is not a number.
        """
        if not rows:
            raise ValueError("sweep: no rows to plot")
        for col in (x, y):
            if not any(col in r for r in rows):
                known = sorted({k for r in rows for k in r})
                raise ValueError(f"sweep: column {col!r} is in no row (columns: {', '.join(known)})")
        xs, ys = [], []
        for k, r in enumerate(rows):
            vx, vy = r.get(x), r.get(y)
            if vy is None or vx is None:
                continue
            for col, v in ((x, vx), (y, vy)):
                if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                    raise ValueError(f"sweep: row {k}, column {col!r}: expected a number, got {v!r}")
            if math.isnan(float(vy)) or math.isnan(float(vx)):
                continue
            xs.append(float(vx))
            ys.append(float(vy))
        order = np.argsort(xs, kind="stable")
        xa, ya = np.asarray(xs)[order], np.asarray(ys)[order]
        plot = self.plots["sweep"]
        if self.sweep_item is not None:
            plot.removeItem(self.sweep_item)
        self.sweep_item = pg.PlotDataItem(xa, ya, pen=pg.mkPen(SWEEP_COLOR, width=2), symbol="o", symbolSize=7,
                                          symbolBrush=SWEEP_COLOR, symbolPen=None, name=f"{y} vs {x}")
        plot.addItem(self.sweep_item)
        item = plot.getPlotItem()
        item.setLabel("bottom", x)
        item.setLabel("left", y)
        item.enableAutoRange()
        self.tabs.setCurrentWidget(plot)
        return self.sweep_item
