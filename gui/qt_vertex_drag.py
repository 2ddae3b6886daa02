"""Shape a fitted surface by hand: drag a vertex of a ``construct.fit`` node's net in the 3D view.

With **Drag Vertices** on (the 3D view's toolbar, key ``G``) and one fit node
selected, the net's vertices are drawn as point markers and its pins (param
``pins``, rows ``[i, j, x, y, z]``) as larger blue ones. A left press within
:data:`PICK_RADIUS_PX` of a marker (the nearest on screen) takes that vertex;
moving the mouse drags it in the plane through it parallel to the view plane,
and every move sets the vertex's pin (its row replaced, or appended) and the
fit's ``live_iterations`` (:data:`LIVE_ITERATIONS`: a step is at most that many
iterations from the last solution, a bounded time however far the mouse
went) through the undo stack, as one :class:`DragEdit` that merges with the
drag's next (a step evaluates the fit once: the studio's evaluation of a drag step
starts with the edit's last param); the release sets ``live_iterations`` back (one converged solve
from where the drag left the net) in the same edit, so the whole drag is one
undo step and the saved graph never holds the live setting. Each
step re-evaluates the fit, warm from its last solution, first and alone: its
net is shown as soon as it is solved, and the nodes downstream of it follow
in a second evaluation that the next step cancels (they stay stale meanwhile;
after the last step they finish). The studio's evaluation coalesces steps (a
step made while one evaluates supersedes any other waiting), and the net
stays an exact affine minimal net throughout.
A press away from the markers orbits the camera as usual; during a vertex drag
the camera sees none of the mouse's events.

The vertices are projected to the screen with the camera's matrix in numpy
(no VTK picker); a net with more vertices than the preview budget offers every
k-th row and column (and its border), pins always.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
from PySide6.QtCore import QObject, Qt, Signal

from graph_engine.commands import Command

__all__ = ["QtVertexDrag", "DragEdit", "FIT_TYPE", "PICK_RADIUS_PX", "LIVE_ITERATIONS", "with_pin", "marker_grid"]

FIT_TYPE = "construct.fit"
#: a press this close to a marker (screen pixels) takes its vertex
PICK_RADIUS_PX = 14.0
VERTEX_COLOR = "#dfe3e8"
PIN_COLOR = "#2fb8ff"   # apart from the orange of the selection
VERTEX_SIZE = 11.0
PIN_SIZE = 16.0
#: the fit's ``live_iterations`` while the mouse moves (measured: benchmarks/bench_drag.py, bench_fit.py)
LIVE_ITERATIONS = 2


class DragEdit(Command):
    """Params of one node set together (a drag's pin and live setting); it merges with the next ``DragEdit``
    of the same node and ``merge_key``, so a drag is one undo step that restores every param it set."""

    def __init__(self, node_id: str, values: dict, merge_key):
        self.node_id, self.values, self.merge_key = node_id, dict(values), merge_key
        self.text = f"Drag a vertex of {node_id}"
        self._old: dict | None = None
        self.settling = False  # True while ``do`` sets any value but the last

    def do(self, graph) -> None:
        params = graph.node(self.node_id).params
        if self._old is None:
            self._old = {k: copy.deepcopy(params.get(k)) for k in self.values}
        done = []
        try:
            for n, (k, v) in enumerate(self.values.items()):
                self.settling = n < len(self.values) - 1
                graph.set_param(self.node_id, k, v)
                done.append(k)
        except Exception:  # all or nothing
            for k in reversed(done):
                graph.set_param(self.node_id, k, self._old[k])
            raise
        finally:
            self.settling = False

    def undo(self, graph) -> None:
        for k in reversed(list(self._old)):
            graph.set_param(self.node_id, k, self._old[k])

    def merge(self, other) -> bool:
        if not (isinstance(other, DragEdit) and other.node_id == self.node_id and self.merge_key is not None
                and other.merge_key == self.merge_key):
            return False
        for k, v in other.values.items():
            if k not in self._old:
                self._old[k] = other._old[k]
            self.values[k] = v
        return True


def with_pin(pins, i: int, j: int, point) -> list:
    """``pins`` with the row of vertex (i, j) set to ``point`` (replaced where it is, else appended).

    >>> with_pin([[0, 0, 1.0, 2.0, 3.0], [2, 1, 0.0, 0.0, 0.0]], 2, 1, (5, 6, 7))
    [[0, 0, 1.0, 2.0, 3.0], [2, 1, 5.0, 6.0, 7.0]]
    >>> with_pin([], 1, 3, (0.5, 0, 0))
    [[1, 3, 0.5, 0.0, 0.0]]
    """
    row = [int(i), int(j), *(float(c) for c in point)]
    out, placed = [], False
    for r in pins or ():
        if int(r[0]) == i and int(r[1]) == j:
            if not placed:
                out.append(row)
                placed = True
        else:
            out.append(list(r))
    if not placed:
        out.append(row)
    return out


def marker_grid(rows: int, columns: int, budget: int | None) -> np.ndarray:
    """The (i, j) of the vertices offered as markers: all of them, or within ``budget`` every k-th row and
    column and the border rows and columns.

    >>> marker_grid(3, 2, None).tolist()
    [[0, 0], [0, 1], [1, 0], [1, 1], [2, 0], [2, 1]]
    >>> len(marker_grid(201, 201, 10_000)) <= 10_000
    True
    """
    step = 1
    if budget is not None and rows * columns > budget:
        step = math.ceil(math.sqrt(rows * columns / max(budget, 1)))
        while len(_steps(rows, step)) * len(_steps(columns, step)) > budget and step < max(rows, columns):
            step += 1
    ii, jj = np.meshgrid(_steps(rows, step), _steps(columns, step), indexing="ij")
    return np.stack([ii.ravel(), jj.ravel()], axis=1)


def _steps(n: int, step: int) -> np.ndarray:
    idx = np.arange(0, n, step)
    return idx if idx[-1] == n - 1 else np.r_[idx, n - 1]


@dataclass
class _Drag:
    i: int
    j: int
    start: np.ndarray      # the point the drag moves (the vertex, or its pin)
    offset: tuple          # press position minus the marker's screen position
    pins: list             # the pins when the drag began
    key: object            # merge key: every step of this drag is one undo step
    live: int = 0          # the fit's live_iterations when the drag began (set back on release)
    steps: int = 0


class QtVertexDrag(QObject):
    """The "Drag Vertices" tool of a :class:`~gui.qt_viewport.QtViewport`.

    Parameters
    ----------
    viewport : QtViewport
    graph_of : callable
        ``graph_of()`` -> the document's graph (it changes with the document).
    values_of : callable
        ``values_of(node_id)`` -> the node's last evaluated outputs, or None.
    push : callable
        ``push(command)`` -> bool: an engine command (a :class:`DragEdit`) done through the undo stack
        (False: refused, the editor says why).
    budget_of : callable, optional
        ``budget_of()`` -> the most markers to draw (the preview budget).

    Signals
    -------
    stepped(str, int, int)
        A drag step set the pin of vertex (i, j) of the node.
    finished(str, int, int)
        A drag ended (the mouse let go).
    """

    stepped = Signal(str, int, int)
    finished = Signal(str, int, int)

    def __init__(self, viewport, *, graph_of, values_of, push, budget_of=None, parent=None):
        super().__init__(parent)
        self.viewport = viewport
        self._graph_of, self._values_of, self._push, self._budget_of = graph_of, values_of, push, budget_of
        self.node_id: str | None = None    # the selected fit (whatever the mode)
        self.drag: _Drag | None = None
        self._pushing: DragEdit | None = None   # the step's edit being done
        self._ij = np.zeros((0, 2), dtype=int)   # the vertices offered, and where they are
        self._points = np.zeros((0, 3))
        self.action = viewport.actions_by_name["drag"]
        self.action.toggled.connect(self._on_toggled)
        self._update_enabled()
        viewport.set_tool(self)

    # -- state -------------------------------------------------------------------------------------
    @property
    def enabled(self) -> bool:
        """The mode is on (markers drawn for the selected fit, presses on them drag)."""
        return self.action.isChecked()

    def dragged_node(self) -> str | None:
        """The fit whose vertex is being dragged (None: no drag in progress)."""
        if self.drag is None or (self._pushing is not None and self._pushing.settling):
            return None  # (a step's edit half done evaluates with the rest of it, not at once)
        return self.node_id

    def set_enabled(self, flag: bool) -> None:
        self.action.setChecked(bool(flag))

    def set_selection(self, node_ids) -> None:
        """The canvas selection changed: one selected ``construct.fit`` is the node whose net is offered."""
        ids = list(node_ids or ())
        node = ids[0] if len(ids) == 1 and self._is_fit(ids[0]) else None
        if node != self.node_id:
            self._end_drag()
            self.node_id = node
        self._update_enabled()
        self.refresh()

    def _is_fit(self, node_id: str) -> bool:
        graph = self._graph_of()
        return node_id in graph and graph.node(node_id).type.type_id == FIT_TYPE

    def _update_enabled(self) -> None:
        tip = self.action.toolTip().split("\n")[0]
        if self.node_id is None:
            tip += "\nSelect a Fit To Target node to drag the vertices of its net"
        self.action.setStatusTip(tip.replace("\n", ": "))

    def _on_toggled(self, _on: bool) -> None:
        if not self.enabled:
            self._end_drag()
        self.refresh()

    def pins(self) -> list:
        """The pins of the offered fit (its ``pins`` param as it is now)."""
        if self.node_id is None or self.node_id not in self._graph_of():
            return []
        return list(self._graph_of().node(self.node_id).params.get("pins") or [])

    def net_points(self) -> np.ndarray | None:
        """(M, N, 3) vertices of the offered fit's net from its last evaluation (None: none yet)."""
        if self.node_id is None:
            return None
        values = self._values_of(self.node_id)
        net = (values or {}).get("net")
        pts = getattr(net, "points", None)
        return None if pts is None else np.asarray(pts)

    # -- markers -----------------------------------------------------------------------------------
    def refresh(self) -> None:
        """Draw the markers of the offered fit as it is now (none when the mode is off or no fit is offered)."""
        vp = self.viewport
        pts = self.net_points() if self.enabled and self.node_id is not None and self._is_fit(self.node_id) else None
        if pts is None:
            self._ij, self._points = np.zeros((0, 2), dtype=int), np.zeros((0, 3))
            vp.clear_markers("vertices")
            vp.clear_markers("pins")
            return
        budget = self._budget_of() if self._budget_of is not None else None
        ij = marker_grid(pts.shape[0], pts.shape[1], budget)
        self._ij, self._points = ij, pts[ij[:, 0], ij[:, 1]]
        urgent = self.drag is None  # during a drag: drawn in the frame of the new net (one render a step)
        vp.set_markers("vertices", self._points, color=VERTEX_COLOR, size=VERTEX_SIZE, urgent=urgent)
        self._show_pins(self.pins(), urgent=urgent)

    def _show_pins(self, pins, *, urgent: bool = True) -> None:
        if pins:
            self.viewport.set_markers("pins", np.array([r[2:5] for r in pins], dtype=float),
                                      color=PIN_COLOR, size=PIN_SIZE, urgent=urgent)
        else:
            self.viewport.clear_markers("pins", urgent=urgent)

    def pick(self, x: float, y: float) -> tuple[int, int, np.ndarray, np.ndarray] | None:
        """The vertex whose marker is nearest to widget point (x, y) within :data:`PICK_RADIUS_PX`:
        (i, j, the point its drag moves, its screen position), else None. A pin is picked at its point."""
        pins = self.pins()
        ij = self._ij
        pts = self._points
        if pins:
            pinned = np.array([r[:2] for r in pins], dtype=int)
            ij = np.r_[pinned, ij]
            pts = np.r_[np.array([r[2:5] for r in pins], dtype=float), pts]
        if not len(ij):
            return None
        screen = self.viewport.project(pts)
        d2 = np.nansum((screen - (x, y)) ** 2, axis=1)
        d2[np.isnan(screen).any(axis=1)] = np.inf
        k = int(np.argmin(d2))
        if not d2[k] <= PICK_RADIUS_PX ** 2:
            return None
        return int(ij[k, 0]), int(ij[k, 1]), pts[k].copy(), screen[k]

    # -- the mouse (QtViewport.set_tool) -----------------------------------------------------------------
    def mouse_event(self, kind: str, x: float, y: float, button) -> bool:
        if kind == "press":
            return self._press(x, y, button)
        if self.drag is None:
            return False
        if kind == "move":
            self._move(x, y)
        else:
            self._end_drag()
        return True

    def _press(self, x: float, y: float, button) -> bool:
        if self.drag is not None:  # a second button during a drag: ignored, the drag goes on
            return True
        if not self.enabled or self.node_id is None or button != Qt.MouseButton.LeftButton:
            return False
        hit = self.pick(x, y)
        if hit is None:
            return False  # not on a vertex: the camera orbits as usual
        i, j, start, screen = hit
        live = int(self._graph_of().node(self.node_id).params.get("live_iterations") or 0)
        self.drag = _Drag(i, j, start, (x - screen[0], y - screen[1]), self.pins(), object(), live)
        self.viewport.set_dragging(True)
        return True

    def _move(self, x: float, y: float) -> None:
        d = self.drag
        if self.node_id is None or self.node_id not in self._graph_of():
            self._end_drag()
            return
        point = self.viewport.on_view_plane(x - d.offset[0], y - d.offset[1], d.start)
        pins = with_pin(d.pins, d.i, d.j, point)
        # one evaluation per step, at the edit's last param (the studio evaluates a drag step's edit at once; while
        # the others are set dragged_node() is None): at the first step, which sets live_iterations too, the pin
        # alone would start a full solve, the live one waiting behind it (two solves, two previews)
        self._pushing = cmd = DragEdit(self.node_id, {"live_iterations": LIVE_ITERATIONS, "pins": pins}, d.key)
        try:
            ok = self._push(cmd)
        finally:
            self._pushing = None
        if not ok:
            self._end_drag()  # refused (the editor says why in the status bar)
            return
        d.steps += 1
        # the pin is drawn with the net it shapes, in one frame when the fit's preview is in: a render now
        # would take a CPU from the fit's solve
        self._show_pins(pins, urgent=False)
        self.stepped.emit(self.node_id, d.i, d.j)

    def _end_drag(self) -> None:
        d, self.drag = self.drag, None
        if d is None:
            return
        self.viewport.set_dragging(False)
        if d.steps and self.node_id is not None and self.node_id in self._graph_of():
            # the release: the fit converges from the last live step; the same undo step as the drag's moves
            self._push(DragEdit(self.node_id, {"live_iterations": d.live}, d.key))
        if self.node_id is not None:
            self.finished.emit(self.node_id, d.i, d.j)
