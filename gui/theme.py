"""The dark theme of hyparflow studio: Fusion style, a dark palette and a small style sheet.

The colours match the 3D viewport's dark background so the editor, the docks and
the viewport read as one surface. Node category colours and node state colours
live here too, so every view draws them the same way.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

from PySide6.QtGui import QColor, QFont, QPalette
from PySide6.QtWidgets import QApplication

__all__ = [
    "BACKGROUND",
    "CANVAS",
    "CANVAS_GRID",
    "CANVAS_GRID_MAJOR",
    "NODE_BODY",
    "TEXT",
    "TEXT_DIM",
    "ACCENT",
    "STATE_COLORS",
    "category_color",
    "font",
    "apply_dark_theme",
]

BACKGROUND = "#1f2227"        # window and docks
CANVAS = "#24272d"            # node editor canvas
CANVAS_GRID = "#2b2f36"
CANVAS_GRID_MAJOR = "#33383f"
NODE_BODY = "#30343b"
NODE_BODY_BYPASS = "#2a2c30"
TEXT = "#e3e6ea"
TEXT_DIM = "#9aa1ab"
ACCENT = "#4f8fe6"
PREVIEW_NOTE = "#d8b25a"      # "this preview is decimated / hidden"
MISSING_TITLE = "#5b5560"     # title bar of a node whose type is not installed

#: border colours of a node by evaluation state
STATE_COLORS = {
    "ok": "#4caf50",
    "warning": "#ff9800",
    "waiting": "#ffa726",   # a required input is not connected yet: incomplete, not failed (Grasshopper's orange)
    "error": "#f44336",
    "blocked": "#8e2b2b",
    "stale": "#6b7078",
    "missing": "#c678dd",   # the node type is not installed (a placeholder that keeps the file's node)
}

_CATEGORY_COLORS = {
    "input": "#3f7f4f",
    "math": "#4a6a8a",
    "curve": "#a0672c",
    "net": "#3866a8",
    "transform": "#7048a8",
    "construct": "#8a4f8f",
    "isotropic": "#5e5aa8",
    "analyze": "#a84868",
    "surface": "#6c8a2e",
    "export": "#5c6470",
    "graph": "#4b7a7a",
    "demo": "#566070",
}


def category_color(category: str) -> QColor:
    """The title bar colour of a node category (a stable muted hue for unknown ones).

    >>> category_color("net").name()
    '#3866a8'
    >>> category_color("unheard_of") == category_color("unheard_of")
    True
    """
    hexcode = _CATEGORY_COLORS.get(category)
    if hexcode is not None:
        return QColor(hexcode)
    h = int(hashlib.sha1(category.encode("utf-8")).hexdigest()[:4], 16) % 360
    return QColor.fromHsl(h, 90, 95)


def font(size: float = 9.0, bold: bool = False) -> QFont:
    """The canvas's font at ``size`` points."""
    f = QFont()
    f.setPointSizeF(size)
    f.setBold(bold)
    return f


def _palette() -> QPalette:
    p = QPalette()
    window = QColor(BACKGROUND)
    base = QColor("#181a1e")
    text = QColor(TEXT)
    disabled = QColor("#6b7078")
    p.setColor(QPalette.Window, window)
    p.setColor(QPalette.WindowText, text)
    p.setColor(QPalette.Base, base)
    p.setColor(QPalette.AlternateBase, QColor("#23262b"))
    p.setColor(QPalette.ToolTipBase, QColor("#2b2f36"))
    p.setColor(QPalette.ToolTipText, text)
    p.setColor(QPalette.PlaceholderText, disabled)
    p.setColor(QPalette.Text, text)
    p.setColor(QPalette.Button, QColor("#2d3137"))
    p.setColor(QPalette.ButtonText, text)
    p.setColor(QPalette.BrightText, QColor("#ff5252"))
    p.setColor(QPalette.Link, QColor(ACCENT))
    p.setColor(QPalette.Highlight, QColor(ACCENT))
    p.setColor(QPalette.HighlightedText, QColor("#ffffff"))
    p.setColor(QPalette.Light, QColor("#3a3f46"))
    p.setColor(QPalette.Midlight, QColor("#33373d"))
    p.setColor(QPalette.Mid, QColor("#2a2d33"))
    p.setColor(QPalette.Dark, QColor("#141619"))
    p.setColor(QPalette.Shadow, QColor("#000000"))
    for role in (QPalette.WindowText, QPalette.Text, QPalette.ButtonText):
        p.setColor(QPalette.Disabled, role, disabled)
    return p


def apply_dark_theme(app: QApplication) -> None:
    """Fusion style, the dark palette and ``dark.qss`` on ``app``."""
    app.setStyle("Fusion")
    app.setPalette(_palette())
    qss = Path(__file__).with_name("dark.qss")
    if qss.is_file():
        app.setStyleSheet(qss.read_text(encoding="utf-8"))
