"""Finding node types: the Tab quick search popup and the palette dock.

:func:`fuzzy_score` ranks a node type by how well a typed query matches its type
id or title (letters in order, bonus for word starts and runs); the words of
its description and a small table of synonyms (:data:`SYNONYMS`: "hypar",
"bake", "slider", "3dm", "curvature", ...) find it too, ranked below a match
of its name. The popup lists the best matches and Enter places the first at
the cursor. The palette lists every registered type by category; dragging one
onto the canvas adds it there.
"""
from __future__ import annotations

import html
import re

from PySide6.QtCore import QMimeData, QPoint, Qt, Signal
from PySide6.QtGui import QColor, QDrag, QIcon, QPixmap, QPainter
from PySide6.QtWidgets import (
    QFrame,
    QLineEdit,
    QListWidget,
    QListWidgetItem,
    QTreeWidget,
    QTreeWidgetItem,
    QVBoxLayout,
    QWidget,
)

from . import theme
from .qt_param_widgets import plain_doc

__all__ = ["fuzzy_score", "rank_types", "QtQuickSearch", "QtPalette", "NODE_TYPE_MIME", "SYNONYMS"]

NODE_TYPE_MIME = "application/x-hyparflow-node-type"


def fuzzy_score(query: str, text: str) -> float | None:
    """How well ``query`` matches ``text`` as an in-order subsequence (None: no match).

    Higher is better: contiguous runs, matches at word starts (after ``.``,
    ``_``, a space) and an exact prefix score more.

    >>> fuzzy_score("lel", "transform.lelievre") > fuzzy_score("lel", "analyze.smoothness_level")
    True
    >>> fuzzy_score("tl", "transform.lelievre") is not None
    True
    >>> fuzzy_score("xyz", "net.thomsen") is None
    True
    >>> fuzzy_score("", "anything")
    0.0
    """
    q = query.lower().strip()
    t = text.lower()
    if not q:
        return 0.0
    if q in t:
        i = t.index(q)
        start = i == 0 or t[i - 1] in "._ "
        return 100.0 + len(q) * 4 + (30 if start else 0) - i * 0.5 - len(t) * 0.05
    score = 0.0
    ti = 0
    run = 0
    for ch in q:
        if ch == " ":
            continue
        found = t.find(ch, ti)
        if found < 0:
            return None
        if found == ti and ti > 0:
            run += 1
            score += 3 + run
        else:
            run = 0
        if found == 0 or t[found - 1] in "._ ":
            score += 6
        score -= (found - ti) * 0.3
        ti = found + 1
    return score - len(t) * 0.05


#: words users type for what the library calls otherwise -> type ids, or type id prefixes ending in "."
#: (entries for types that are not installed are ignored)
SYNONYMS: dict[str, tuple[str, ...]] = {
    "hypar": ("surface.bilinear", "transform.lelievre", "analyze.panels", "export.rhino"),
    "bilinear": ("surface.bilinear", "export.rhino"),
    "bake": ("export.rhino", "export.mesh"),
    "3dm": ("export.rhino",),
    "rhino": ("export.rhino",),
    "nurbs": ("export.rhino",),
    "obj": ("export.mesh",),
    "stl": ("export.mesh",),
    "ply": ("export.mesh",),
    "csv": ("export.table",),
    "png": ("export.image",),
    "picture": ("export.image",),
    "render": ("export.image",),
    "npz": ("export.array",),
    "numpy": ("export.array",),
    "slider": ("input.number", "input.integer"),
    "number": ("input.number",),
    "integer": ("input.integer",),
    "count": ("input.integer",),
    "boolean": ("input.toggle",),
    "curvature": ("analyze.isotropic", "analyze.gauss_image", "analyze.rulings"),
    "gauss": ("analyze.gauss_image",),
    "minimal": ("transform.lelievre", "net.thomsen", "net.enneper", "construct.bjorling", "construct.diagonal_strip"),
    "smooth": ("analyze.smoothness",),
    "c1": ("analyze.smoothness",),
    "planarity": ("analyze.smoothness",),
    "fit": ("construct.fit", "transform.fit_corners", "import."),
    "target": ("construct.fit", "import."),
    "import": ("import.",),
    "panel": ("analyze.panels", "export.table"),
    "schedule": ("analyze.panels", "export.table"),
    "mesh": ("surface.bilinear", "export.mesh"),
    "normals": ("transform.conormals", "analyze.axes"),
    "include": ("graph.subgraph",),
    "cluster": ("graph.subgraph",),
    "formula": ("math.expression",),
}
_WORD = re.compile(r"[a-z0-9]+")


def _synonym_rank(query: str, type_id: str) -> int | None:
    """Where ``type_id`` stands among the synonyms of the query's words (None: it is none of them)."""
    best = None
    for word in _WORD.findall(query.lower()):
        for k, target in enumerate(SYNONYMS.get(word, ())):
            if type_id == target or (target.endswith(".") and type_id.startswith(target)):
                best = k if best is None else min(best, k)
    return best


def _description_score(query: str, cls) -> float | None:
    """Every word of ``query`` starts a word of the type's description (None: not all do)."""
    words = _WORD.findall(query.lower())
    if not words:
        return None
    text = set(_WORD.findall(plain_doc(cls.doc()).lower()))
    for w in words:
        if not any(t.startswith(w) for t in text):
            return None
    return 40.0 + 2.0 * sum(len(w) for w in words)


def rank_types(query: str, types, limit: int = 30) -> list:
    """Node classes best matching ``query``, best first: on their type id or title (fuzzy), then on a
    synonym of the library's words (``bake`` finds ``export.rhino``), then on their description."""
    scored = []
    for cls in types:
        s1 = fuzzy_score(query, cls.type_id)
        s2 = fuzzy_score(query, cls.title)
        best = max((s for s in (s1, s2) if s is not None), default=None)
        if query.strip():
            rank = _synonym_rank(query, cls.type_id)
            if rank is not None:  # in the order the table lists them, just below a match of the name
                best = max(best if best is not None else 0.0, 95.0 - rank)
            if best is None or best < 40.0:
                desc = _description_score(query, cls)
                if desc is not None:
                    best = max(best if best is not None else desc, desc)
        if best is not None:
            scored.append((-best, cls.type_id, cls))
    scored.sort(key=lambda t: (t[0], t[1]))
    return [cls for _, _, cls in scored[:limit]]


def _swatch(color: QColor) -> QIcon:
    pm = QPixmap(12, 12)
    pm.fill(Qt.transparent)
    p = QPainter(pm)
    p.setRenderHint(QPainter.Antialiasing)
    p.setBrush(color)
    p.setPen(Qt.NoPen)
    p.drawRoundedRect(1, 1, 10, 10, 3, 3)
    p.end()
    return QIcon(pm)


def _type_tooltip(cls) -> str:
    doc = html.escape(plain_doc(cls.doc()))
    ins = ", ".join(i.name for i in cls.inputs) or "—"
    prms = ", ".join(p.name for p in cls.params) or "—"
    outs = ", ".join(o.name for o in cls.outputs) or "—"
    return (f"<b>{html.escape(cls.title)}</b> <span style='color:#9aa1ab'>{cls.type_id}</span><br>{doc}"
            f"<br><i>inputs</i>: {ins}<br><i>params</i>: {prms}<br><i>outputs</i>: {outs}")


class QtQuickSearch(QFrame):
    """A popup: type to filter node types, Up/Down to choose, Enter to place, Esc to close.

    Signals
    -------
    chosen(str)
        The type id picked.
    """

    chosen = Signal(str)

    def __init__(self, types, parent=None):
        super().__init__(parent, Qt.Popup | Qt.FramelessWindowHint)
        self.setObjectName("QuickSearch")
        self.types = list(types)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(6, 6, 6, 6)
        lay.setSpacing(4)
        self.edit = QLineEdit()
        self.edit.setPlaceholderText("search nodes…  (name, description, or e.g. bake, slider, 3dm)")
        self.edit.textChanged.connect(self._refilter)
        self.edit.returnPressed.connect(self.accept_current)
        self.edit.installEventFilter(self)
        self.list = QListWidget()
        self.list.itemActivated.connect(lambda _i: self.accept_current())
        self.list.itemClicked.connect(lambda _i: self.accept_current())
        lay.addWidget(self.edit)
        lay.addWidget(self.list)
        self.resize(340, 320)
        self._refilter("")

    def _refilter(self, text: str) -> None:
        self.list.clear()
        for cls in rank_types(text, self.types):
            item = QListWidgetItem(_swatch(theme.category_color(cls.category)), f"{cls.title}    ·  {cls.type_id}")
            item.setData(Qt.UserRole, cls.type_id)
            item.setToolTip(_type_tooltip(cls))
            self.list.addItem(item)
        if self.list.count():
            self.list.setCurrentRow(0)

    def matches(self) -> list[str]:
        """Type ids currently listed, best first."""
        return [self.list.item(i).data(Qt.UserRole) for i in range(self.list.count())]

    def accept_current(self) -> None:
        item = self.list.currentItem()
        if item is None:
            return
        type_id = item.data(Qt.UserRole)
        self.close()
        self.chosen.emit(type_id)

    def eventFilter(self, obj, event):  # noqa: N802
        if obj is self.edit and event.type() == event.Type.KeyPress:
            key = event.key()
            if key in (Qt.Key_Down, Qt.Key_Up, Qt.Key_PageDown, Qt.Key_PageUp):
                row = self.list.currentRow() + {Qt.Key_Down: 1, Qt.Key_Up: -1, Qt.Key_PageDown: 8,
                                                  Qt.Key_PageUp: -8}[key]
                self.list.setCurrentRow(max(0, min(self.list.count() - 1, row)))
                return True
            if key == Qt.Key_Escape:
                self.close()
                return True
        return super().eventFilter(obj, event)

    def popup(self, global_pos: QPoint) -> None:
        self.move(global_pos - QPoint(20, 16))
        self.show()
        self.edit.setFocus()


class _PaletteTree(QTreeWidget):
    def startDrag(self, actions):  # noqa: N802
        item = self.currentItem()
        type_id = item.data(0, Qt.UserRole) if item is not None else None
        if not type_id:
            return
        mime = QMimeData()
        mime.setData(NODE_TYPE_MIME, type_id.encode("utf-8"))
        mime.setText(type_id)
        drag = QDrag(self)
        drag.setMimeData(mime)
        drag.exec(Qt.CopyAction)


class QtPalette(QWidget):
    """Every node type by category, with a filter; drag onto the canvas or double-click to add.

    Signals
    -------
    activated(str)
        A type id double-clicked (the editor places it at the centre of the view).
    """

    activated = Signal(str)

    def __init__(self, registry, parent=None):
        super().__init__(parent)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        lay.setSpacing(4)
        self.filter = QLineEdit()
        self.filter.setPlaceholderText("filter…")
        self.filter.setClearButtonEnabled(True)
        self.filter.textChanged.connect(self._refilter)
        self.tree = _PaletteTree()
        self.tree.setHeaderHidden(True)
        self.tree.setDragEnabled(True)
        self.tree.setIndentation(12)
        self.tree.itemDoubleClicked.connect(self._on_double_click)
        lay.addWidget(self.filter)
        lay.addWidget(self.tree)
        self.set_registry(registry)

    def set_registry(self, registry) -> None:
        self.registry = registry
        self._refilter(self.filter.text())

    def _refilter(self, text: str) -> None:
        self.tree.clear()
        types = self.registry.types()
        if text.strip():
            types = rank_types(text, types, limit=len(types))
        by_cat: dict[str, list] = {}
        for cls in types:
            by_cat.setdefault(cls.category, []).append(cls)
        for cat in sorted(by_cat):
            top = QTreeWidgetItem([cat])
            top.setIcon(0, _swatch(theme.category_color(cat)))
            top.setFlags(Qt.ItemIsEnabled)
            f = top.font(0)
            f.setBold(True)
            top.setFont(0, f)
            classes = by_cat[cat] if text.strip() else sorted(by_cat[cat], key=lambda c: c.title)
            for cls in classes:
                child = QTreeWidgetItem([cls.title])
                child.setData(0, Qt.UserRole, cls.type_id)
                child.setToolTip(0, _type_tooltip(cls))
                child.setFlags(Qt.ItemIsEnabled | Qt.ItemIsSelectable | Qt.ItemIsDragEnabled)
                top.addChild(child)
            self.tree.addTopLevelItem(top)
            top.setExpanded(True)

    def type_ids(self) -> list[str]:
        out = []
        for i in range(self.tree.topLevelItemCount()):
            top = self.tree.topLevelItem(i)
            out.extend(top.child(j).data(0, Qt.UserRole) for j in range(top.childCount()))
        return out

    def _on_double_click(self, item, _col) -> None:
        type_id = item.data(0, Qt.UserRole)
        if type_id:
            self.activated.emit(type_id)
