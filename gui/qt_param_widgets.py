"""Editors for node parameters, shared by the nodes on the canvas and the inspector.

:func:`make_param_widget` picks the editor from the :class:`~graph_engine.node.Param`
kind: a slider with a numeric entry for bounded numbers, spin boxes, a check box,
a combo box, three fields for a vector, a line edit for text and paths. Every
editor emits ``edited(value, merge_key)``: ``merge_key`` is the same object for
all the values of one slider drag (so the undo stack folds them into one step)
and ``None`` for a single edit. Editors never touch the graph; whoever owns the
editor turns ``edited`` into an engine command.

A value the param refuses (out of its range, an open bound reached, a negative
count) is never edited in: the editor keeps the old value, emits
``refused(reason)`` with the param's own message ("param 'u_count': must be
>= 2, got -5"), and the full editor shows the reason under the field. Spin
boxes take any number as typed (Qt's own range would silently clamp it or drop
a sign); their arrows and the slider stop at the bounds, inside an open one.
"""
from __future__ import annotations

import math
import re

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPlainTextEdit,
    QPushButton,
    QSizePolicy,
    QSlider,
    QSpinBox,
    QStyle,
    QStyleOptionSlider,
    QToolButton,
    QVBoxLayout,
    QWidget,
)

__all__ = ["QtParamWidget", "make_param_widget", "decimals_for", "parse_points", "format_value", "slider_range",
           "plain_doc", "fit_height", "offered_params"]

_INT_LIMIT = 2**31 - 1
_FLOAT_LIMIT = 1e300  # what a float entry takes as typed (the param refuses what it must)
_SLIDER_STEPS = 1000
#: the widest int range edited with a slider (wider ones: the entry alone, so no click jumps a count by
#: thousands and starts a huge evaluation)
INT_SLIDER_SPAN = 1000


def decimals_for(param) -> int:
    """Decimals a float editor shows: from ``step`` when given, else from the range.

    >>> from graph_engine.node import Param
    >>> decimals_for(Param("a", "float", 0.5, min=0, max=1, step=0.01))
    2
    >>> decimals_for(Param("b", "float", 10.0, min=0, max=1000))
    2
    """
    if param.step:
        return max(0, min(6, int(math.ceil(-math.log10(abs(param.step)) - 1e-9))))
    if param.min is not None and param.max is not None and param.max > param.min:
        span = param.max - param.min
        return max(2, min(6, 3 - int(math.floor(math.log10(span)))))
    return 3


_RST_LITERAL = re.compile(r"``([^`]+)``")
_RST_ROLE = re.compile(r":[a-z]+:`~?([^`]+)`")


def plain_doc(text: str) -> str:
    """A docstring's first paragraph as plain text (reST literals and roles unwrapped).

    >>> plain_doc("A slider: ``value`` in [``min``, ``max``] (:class:`Param`).\\n\\nMore.")
    'A slider: value in [min, max] (Param).'
    """
    first = (text or "").strip().split("\n\n", 1)[0]
    first = _RST_ROLE.sub(lambda m: m.group(1).rsplit(".", 1)[-1], first)
    first = _RST_LITERAL.sub(r"\1", first)
    return " ".join(first.split())


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def slider_bounds(param, lo, hi, step=None):
    """The values at the two ends of a slider over ``[lo, hi]``: inside an open bound by one step.

    >>> import math
    >>> from graph_engine.node import Param
    >>> a = Param("alpha", "float", 0.6, min=0.0, max=math.pi / 2, min_exclusive=True, max_exclusive=True)
    >>> lo, hi = slider_bounds(a, 0.0, math.pi / 2)
    >>> 0.0 < lo < 0.002 and math.pi / 2 - 0.002 < hi < math.pi / 2
    True
    >>> slider_bounds(Param("n", "int", 3, min=2, max=9, min_exclusive=True), 2, 9)
    (3, 9)
    """
    if lo is None or hi is None:
        return lo, hi
    integer = param.kind == "int"
    delta = (max(1, int(step or 1)) if integer else (step or (hi - lo) / _SLIDER_STEPS))
    open_lo = param.min_exclusive and param.min is not None and lo <= param.min
    open_hi = param.max_exclusive and param.max is not None and hi >= param.max
    return (lo + delta if open_lo else lo), (hi - delta if open_hi else hi)


def format_value(param, value) -> str:
    """A short text of a param value (for tooltips and linked rows)."""
    if param.kind == "float":
        return f"{float(value):.{decimals_for(param)}f}"
    if param.kind == "vector":
        return "(" + ", ".join(f"{float(c):g}" for c in value) + ")"
    if param.kind == "points":
        return f"{len(value)} points"
    if param.kind == "rows":
        return f"{len(value)} rows"
    return str(value)


_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def parse_points(text: str) -> list[list[float]]:
    """Points from text, one ``x, y, z`` per line (numbers only; nothing is evaluated).

    >>> parse_points("0, 0, 0\\n1 2 3.5")
    [[0.0, 0.0, 0.0], [1.0, 2.0, 3.5]]
    >>> parse_points("1, 2")
    Traceback (most recent call last):
    ...
    ValueError: line 1: expected three numbers x, y, z, got '1, 2'
    """
    points = []
    for k, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        rest = _NUMBER.sub(" ", stripped).replace(",", " ").replace(";", " ").strip()
        nums = _NUMBER.findall(stripped)
        if rest or len(nums) != 3:
            raise ValueError(f"line {k}: expected three numbers x, y, z, got {stripped!r}")
        points.append([float(n) for n in nums])
    return points


def parse_rows(text: str, width: int) -> list[list[float]]:
    """Rows of ``width`` numbers from text, one row per line (numbers only; whole numbers stay integers).

    >>> parse_rows("4, 3, 0, 1.5, 2\\n0 0 1 2 3", 5)
    [[4, 3, 0, 1.5, 2], [0, 0, 1, 2, 3]]
    >>> parse_rows("1, 2", 5)
    Traceback (most recent call last):
    ...
    ValueError: line 1: expected 5 numbers, got '1, 2'
    """
    rows = []
    for k, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        rest = _NUMBER.sub(" ", stripped).replace(",", " ").replace(";", " ").strip()
        nums = _NUMBER.findall(stripped)
        if rest or len(nums) != width:
            raise ValueError(f"line {k}: expected {width} numbers, got {stripped!r}")
        rows.append([int(n) if re.fullmatch(r"[-+]?\d+", n) else float(n) for n in nums])
    return rows


def _compact_spin(spin, compact: bool) -> None:
    # the arrows are hidden by the style sheet (#compact): QAbstractSpinBox.NoButtons
    # with a style sheet stops Fusion from drawing the text
    if compact:
        spin.setObjectName("compact")
    spin.setAlignment(Qt.AlignRight | Qt.AlignVCenter)
    spin.setMinimumWidth(28)


class _NoWheelMixin:
    """Spin boxes and combos take the wheel only when focused (the canvas zooms otherwise)."""

    def wheelEvent(self, event):  # noqa: N802
        if self.hasFocus():
            super().wheelEvent(event)
        else:
            event.ignore()


class _LimitedSteps:
    """Arrow keys and buttons stop at the editor's bounds (one step inside an open one);
    a typed value is not clamped (the editor refuses it with a reason instead)."""

    limits = (None, None, False, False)  # lo, hi, lo open, hi open

    def stepBy(self, steps: int) -> None:  # noqa: N802
        lo, hi, lo_open, hi_open = self.limits
        v = self.value() + steps * self.singleStep()
        if lo is not None and (v < lo or (lo_open and v <= lo)):
            v = self.value() if lo_open else lo
        if hi is not None and (v > hi or (hi_open and v >= hi)):
            v = self.value() if hi_open else hi
        if v != self.value():
            self.setValue(v)


class _SpinBox(_LimitedSteps, _NoWheelMixin, QSpinBox):
    def __init__(self, *args):
        super().__init__(*args)
        self.setRange(-_INT_LIMIT, _INT_LIMIT)  # "-5" stays -5 (and is refused by name), never becomes 5


class _DoubleSpinBox(_LimitedSteps, _NoWheelMixin, QDoubleSpinBox):
    """Holds values to 12 decimals, shows ``display_decimals`` (tiny and huge values in ``%g`` form)."""

    def __init__(self, *args):
        super().__init__(*args)
        self.display_decimals = 3
        QDoubleSpinBox.setDecimals(self, 12)
        self.setRange(-_FLOAT_LIMIT, _FLOAT_LIMIT)

    def setDecimals(self, n: int) -> None:  # noqa: N802
        self.display_decimals = int(n)
        self.update()

    def decimals(self) -> int:
        return self.display_decimals

    def textFromValue(self, v: float) -> str:  # noqa: N802
        d = self.display_decimals
        if v != 0 and abs(v) < 0.5 * 10.0 ** -d:
            return f"{v:.3g}"
        if abs(v) >= 1e9:
            return f"{v:.6g}"
        if abs(v - round(v, d)) > 1e-12 * max(1.0, abs(v)):
            return f"{v:.6g}" if abs(v) < 1e6 else f"{v:.{d}f}"
        return f"{v:.{d}f}"

    def valueFromText(self, text: str) -> float:  # noqa: N802
        body = text.strip()
        if self.suffix():
            body = body.replace(self.suffix().strip(), "").strip()
        try:
            return float(body or 0.0)
        except ValueError:
            return self.value()

    def validate(self, text: str, pos: int):
        from PySide6.QtGui import QValidator

        body = text.replace(self.suffix(), "").strip() if self.suffix() else text.strip()
        if body in ("", "-", "+", ".", "-.", "+.") or body.lower().endswith(("e", "e-", "e+")):
            return QValidator.Intermediate, text, pos
        try:
            v = float(body)
        except ValueError:
            return QValidator.Invalid, text, pos
        if v < self.minimum() or v > self.maximum():
            return QValidator.Intermediate, text, pos
        return QValidator.Acceptable, text, pos


class _ComboBox(_NoWheelMixin, QComboBox):
    pass


class _Slider(_NoWheelMixin, QSlider):
    """A slider whose handle jumps to a left click on its groove and is dragged from there.

    Qt's own groove click steps a page at a time and repeats while the button
    is held: many separate edits (and undo steps) for one gesture. Here the
    press puts the slider down first (``sliderPressed``: a new drag), then
    moves the handle under the cursor, so the jump and the drag that follows
    are one edit.
    """

    def mousePressEvent(self, event):  # noqa: N802
        if event.button() != Qt.LeftButton or self.maximum() <= self.minimum():
            super().mousePressEvent(event)
            return
        opt = QStyleOptionSlider()
        self.initStyleOption(opt)
        style = self.style()
        handle = style.subControlRect(QStyle.CC_Slider, opt, QStyle.SC_SliderHandle, self)
        pos = event.position().toPoint()
        if not handle.contains(pos):
            groove = style.subControlRect(QStyle.CC_Slider, opt, QStyle.SC_SliderGroove, self)
            if self.orientation() == Qt.Horizontal:
                length, start, at = handle.width(), groove.x(), pos.x()
                span = groove.width() - length
            else:
                length, start, at = handle.height(), groove.y(), pos.y()
                span = groove.height() - length
            value = QStyle.sliderValueFromPosition(self.minimum(), self.maximum(), at - start - length // 2,
                                                   max(span, 1), opt.upsideDown)
            self.setSliderDown(True)
            self.setValue(value)
        super().mousePressEvent(event)  # on the handle now: Qt starts the drag


class QtParamWidget(QWidget):
    """Base of the param editors: ``edited(value, merge_key)``, ``refused(reason)``, ``set_value(value)``, ``value()``.

    Full (non-``compact``) editors show a refusal under the field (:attr:`message`).
    """

    edited = Signal(object, object)
    refused = Signal(str)

    def __init__(self, param, parent=None, *, compact: bool = True):
        super().__init__(parent)
        self.param = param
        self._value = param.default
        outer = QVBoxLayout(self)
        outer.setContentsMargins(0, 0, 0, 0)
        outer.setSpacing(1)
        self.row = QHBoxLayout()
        self.row.setContentsMargins(0, 0, 0, 0)
        self.row.setSpacing(4)
        outer.addLayout(self.row)
        self.message: QLabel | None = None
        if not compact:
            self.message = QLabel()
            self.message.setObjectName("ParamRefusal")
            self.message.setWordWrap(True)
            self.message.setStyleSheet("color: #ff6b5e;")
            self.message.setVisible(False)
            outer.addWidget(self.message)
        self.refusal: str | None = None
        self.setToolTip(param_tooltip(param))

    def value(self):
        return self._value

    def set_value(self, value) -> None:
        """Show ``value`` without emitting ``edited``."""
        self._value = value
        self.blockSignals(True)
        try:
            self._show(value)
        finally:
            self.blockSignals(False)

    def _show(self, value) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def _emit(self, value, key=None) -> None:
        self.clear_refusal()
        self._value = value
        self.edited.emit(value, key)

    def show_refusal(self, reason: str) -> None:
        """Keep the old value on show and say why the new one was refused (and emit ``refused``)."""
        self.refusal = str(reason)
        self.set_value(self._value)
        if self.message is not None:
            self.message.setText(self.refusal)
            self.message.setVisible(True)
        self.setToolTip(f"<span style='color:#ff6b5e'>{_html_escape(self.refusal)}</span><br>"
                        + param_tooltip(self.param))
        self.refused.emit(self.refusal)

    def clear_refusal(self) -> None:
        if self.refusal is None:
            return
        self.refusal = None
        if self.message is not None:
            self.message.clear()
            self.message.setVisible(False)
        self.setToolTip(param_tooltip(self.param))


def _html_escape(text: str) -> str:
    import html

    return html.escape(text)


def param_tooltip(param) -> str:
    """Doc, unit and range of a param as one tooltip text."""
    bits = [f"<b>{param.name}</b> ({param.kind})"]
    if param.doc:
        bits.append(_html_escape(plain_doc(param.doc)))
    rng = range_text(param)
    if rng:
        bits.append(_html_escape(rng))
    bits.append(f"default: {_html_escape(format_value(param, param.default))}")
    return "<br>".join(bits)


def bounds_text(param) -> str:
    """The param's range as inequalities (an open bound with ``<``).

    >>> import math
    >>> from graph_engine.node import Param
    >>> bounds_text(Param("alpha", "float", 0.6, min=0.0, max=math.pi / 2, min_exclusive=True, max_exclusive=True))
    '0 < alpha < 1.5708'
    >>> bounds_text(Param("u_count", "int", 17, min=2))
    'u_count ≥ 2'
    """
    lo, hi = param.min, param.max
    lo_op = "<" if param.min_exclusive else "≤"
    hi_op = "<" if param.max_exclusive else "≤"
    if lo is not None and hi is not None:
        return f"{_fmt(lo)} {lo_op} {param.name} {hi_op} {_fmt(hi)}"
    if lo is not None:
        return f"{param.name} {'>' if param.min_exclusive else '≥'} {_fmt(lo)}"
    if hi is not None:
        return f"{param.name} {hi_op} {_fmt(hi)}"
    return ""


def range_text(param) -> str:
    parts = []
    bounds = bounds_text(param)
    if bounds:
        parts.append(bounds)
    if param.step:
        parts.append(f"step {param.step:g}")
    if param.unit:
        parts.append(f"unit {param.unit}")
    if param.kind == "choice":
        parts.append("one of " + ", ".join(map(str, param.choices)))
    return ", ".join(parts)


class _NumberWidget(QtParamWidget):
    """Float or int: a slider (when the range is bounded) and a spin box.

    The range is the param's ``min``/``max`` unless :meth:`set_range` gives
    another (a number-slider node's own ``min``/``max``/``step`` params).
    """

    def __init__(self, param, parent=None, *, compact=True):
        super().__init__(param, parent, compact=compact)
        self._integer = param.kind == "int"
        self._compact = compact
        self._drag_key = None
        self.bounded = False
        self.lo = self.hi = self.step = None
        if self._integer:
            self.spin = _SpinBox()
        else:
            self.spin = _DoubleSpinBox()
            self.spin.setDecimals(decimals_for(param))
        self.spin.setKeyboardTracking(False)
        self.spin.setFocusPolicy(Qt.StrongFocus)
        _compact_spin(self.spin, compact)
        self.spin.valueChanged.connect(self._on_spin)
        if param.unit and not compact:
            self.spin.setSuffix(f" {param.unit}")
        self.slider = _Slider(Qt.Horizontal)
        self.slider.setFocusPolicy(Qt.StrongFocus)
        self.slider.sliderPressed.connect(self._on_slider_pressed)
        self.slider.sliderReleased.connect(self._on_slider_released)
        self.slider.valueChanged.connect(self._on_slider)
        self.slider.setSizePolicy(QSizePolicy.Expanding, QSizePolicy.Fixed)
        self.row.addWidget(self.slider, 3)
        self.row.addWidget(self.spin, 1)
        self.set_range(param.min, param.max, param.step)
        self.set_value(param.default)

    def set_range(self, lo, hi, step=None) -> None:
        """Bounds of the editor (None: open); a slider shows when both ends are finite.

        A range given here (a number slider node's own ``min``/``max``) is
        enforced like the param's: a value outside it is refused with a reason.
        """
        p = self.param
        self._extra = (lo, hi)
        lo = p.min if lo is None else (lo if p.min is None else max(lo, p.min))
        hi = p.max if hi is None else (hi if p.max is None else min(hi, p.max))
        self.lo, self.hi = lo, hi
        self.step = step if step else p.step
        bounded = lo is not None and hi is not None and hi > lo
        s_lo, s_hi = slider_bounds(p, lo, hi, self.step)
        if bounded and not s_hi > s_lo:
            bounded = False
        self.slider_lo, self.slider_hi = s_lo, s_hi
        self.spin.limits = (lo, hi, bool(p.min_exclusive and lo == p.min), bool(p.max_exclusive and hi == p.max))
        if self._integer:
            bounded = bounded and hi - lo <= INT_SLIDER_SPAN  # 2 ... 100000: a pixel would be hundreds
            if self.step:
                self.spin.setSingleStep(max(1, int(self.step)))
        else:
            self.spin.setSingleStep(self.step or _nice_step(lo if lo is not None else -1e12,
                                                           hi if hi is not None else 1e12))
            if self.step:
                self.spin.setDecimals(max(decimals_for(p), _step_decimals(self.step)))
        self.bounded = bounded
        self.slider.setVisible(bounded)
        if bounded:
            self.slider.blockSignals(True)
            if self._integer:
                self.slider.setRange(int(s_lo), int(s_hi))
                self.slider.setSingleStep(max(1, int(self.step or 1)))
            else:
                self.slider.setRange(0, _SLIDER_STEPS)
            self.slider.setValue(self._to_slider(self._value))
            self.slider.blockSignals(False)
            self.spin.setFixedWidth(64 if self._compact else 84)
        else:
            self.spin.setMinimumWidth(28)
            self.spin.setMaximumWidth(16777215)

    def why_refused(self, v) -> str | None:
        """The reason ``v`` cannot be edited in (the param's own message), or None."""
        from graph_engine.node import ParamError

        try:
            self.param.validate(v)
        except ParamError as exc:
            return str(exc)
        lo, hi = self._extra
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            lo_t = "−∞" if lo is None else _fmt(lo)
            hi_t = "∞" if hi is None else _fmt(hi)
            return (f"param {self.param.name!r}: must be within the slider's range {lo_t} … {hi_t} "
                    f"(its min and max), got {v!r}")
        return None

    # slider position <-> value
    def _to_slider(self, v) -> int:
        if self._integer:
            return int(v)
        span = (self.slider_hi - self.slider_lo) or 1.0
        return int(round((float(v) - self.slider_lo) / span * _SLIDER_STEPS))

    def _from_slider(self, i: int):
        lo, hi = self.slider_lo, self.slider_hi
        if self._integer:
            v = int(i)
            if self.step and self.step > 1:
                v = int(self.lo + round((v - self.lo) / self.step) * self.step)
            return int(min(max(v, lo), hi))
        v = lo + (hi - lo) * i / _SLIDER_STEPS
        if self.step:
            v = self.lo + round((v - self.lo) / self.step) * self.step
        v = round(v, max(decimals_for(self.param), _step_decimals(self.step)))
        v = float(min(max(v, lo), hi))
        if self.why_refused(v) is not None:  # rounding reached an open bound: stay one position inside
            v = float(lo if i < _SLIDER_STEPS / 2 else hi)
        return v

    def _show(self, value) -> None:
        if self._integer:
            self.spin.setValue(int(value))
        else:
            self.spin.setValue(float(value))
        if self.bounded:
            self.slider.blockSignals(True)
            self.slider.setValue(self._to_slider(value))
            self.slider.blockSignals(False)

    def _on_spin(self, v) -> None:
        v = int(v) if self._integer else float(v)
        if v == self._value:
            return
        why = self.why_refused(v)
        if why is not None:
            self.show_refusal(why)  # the old value stays, on show and in the graph
            return
        if self.bounded:
            self.slider.blockSignals(True)
            self.slider.setValue(self._to_slider(v))
            self.slider.blockSignals(False)
        self._emit(v, None)

    def _on_slider_pressed(self) -> None:
        self._drag_key = object()

    def _on_slider_released(self) -> None:
        self._drag_key = None

    def _on_slider(self, i: int) -> None:
        v = self._from_slider(i)
        self.spin.blockSignals(True)
        self.spin.setValue(v)
        self.spin.blockSignals(False)
        key = self._drag_key if self.slider.isSliderDown() else None
        if v != self._value:
            self._emit(v, key)

    def begin_drag(self) -> None:
        """Start one undo step for the following slider moves (what pressing the handle does)."""
        self.slider.setSliderDown(True)
        self._drag_key = object()

    def end_drag(self) -> None:
        self.slider.setSliderDown(False)
        self._drag_key = None


def _step_decimals(step) -> int:
    if not step:
        return 0
    return max(0, min(6, int(math.ceil(-math.log10(abs(step)) - 1e-9))))


def _nice_step(lo: float, hi: float) -> float:
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi - lo > 1e6:
        return 0.1
    return 10 ** math.floor(math.log10(max(hi - lo, 1e-9)) - 2)


class _BoolWidget(QtParamWidget):
    def __init__(self, param, parent=None, *, compact=True):
        super().__init__(param, parent, compact=compact)
        self.box = QCheckBox()
        self.box.toggled.connect(lambda on: self._emit(bool(on)))
        self.row.addWidget(self.box)
        self.row.addStretch(1)
        self.set_value(param.default)

    def _show(self, value) -> None:
        self.box.blockSignals(True)
        self.box.setChecked(bool(value))
        self.box.blockSignals(False)


class _ChoiceWidget(QtParamWidget):
    def __init__(self, param, parent=None, *, compact=True):
        super().__init__(param, parent, compact=compact)
        self.combo = _ComboBox()
        self.combo.setFocusPolicy(Qt.StrongFocus)
        for c in param.choices:
            self.combo.addItem(str(c), c)
        self.combo.activated.connect(lambda i: self._emit(self.combo.itemData(i)))
        self.row.addWidget(self.combo, 1)
        self.set_value(param.default)

    def _show(self, value) -> None:
        self.combo.blockSignals(True)
        i = self.combo.findData(value)
        self.combo.setCurrentIndex(max(i, 0))
        self.combo.blockSignals(False)


class _VectorWidget(QtParamWidget):
    def __init__(self, param, parent=None, *, compact=True):
        super().__init__(param, parent, compact=compact)
        self.fields = []
        for axis in "xyz":
            f = _DoubleSpinBox()
            f.setRange(-1e9, 1e9)
            f.setDecimals(3)
            f.setKeyboardTracking(False)
            f.setFocusPolicy(Qt.StrongFocus)
            _compact_spin(f, True)
            f.setToolTip(f"{param.name}.{axis}")
            f.valueChanged.connect(self._on_field)
            self.fields.append(f)
            self.row.addWidget(f, 1)
        self.set_value(param.default)

    def _show(self, value) -> None:
        for f, c in zip(self.fields, value):
            f.blockSignals(True)
            f.setValue(float(c))
            f.blockSignals(False)

    def _on_field(self, _v) -> None:
        self._emit([float(f.value()) for f in self.fields])


class _TextWidget(QtParamWidget):
    def __init__(self, param, parent=None, *, compact=True):
        super().__init__(param, parent, compact=compact)
        self.edit = QLineEdit()
        self.edit.editingFinished.connect(self._on_finished)
        self.row.addWidget(self.edit, 1)
        if param.kind == "path" and not compact:
            browse = QToolButton()
            browse.setText("…")
            browse.setToolTip("choose a file")
            browse.clicked.connect(self._browse)
            self.row.addWidget(browse)
        self.set_value(param.default)

    def _show(self, value) -> None:
        self.edit.setText(str(value))

    def _on_finished(self) -> None:
        text = self.edit.text()
        if text != self._value:
            self._emit(text)

    def _browse(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, f"{self.param.name}", self.edit.text())
        if path:
            self.edit.setText(path)
            self._on_finished()


class _PointsWidget(QtParamWidget):
    """A list of points: a count on the canvas, an editable ``x, y, z`` per line in the inspector."""

    def __init__(self, param, parent=None, *, compact=True):
        super().__init__(param, parent, compact=compact)
        self.compact = compact
        self.error = None
        if compact:
            self.label = QLabel()
            self.row.addWidget(self.label, 1)
            self.text = None
        else:
            box = QWidget()
            col = QVBoxLayout(box)
            col.setContentsMargins(0, 0, 0, 0)
            self.text = QPlainTextEdit()
            self.text.setMinimumHeight(80)
            self.text.setPlaceholderText("x, y, z per line")
            apply = QPushButton("Apply")
            apply.clicked.connect(self._apply)
            self.error = QLabel()
            self.error.setObjectName("ParamDoc")
            self.error.setWordWrap(True)
            col.addWidget(self.text)
            row = QHBoxLayout()
            row.addWidget(self.error, 1)
            row.addWidget(apply)
            col.addLayout(row)
            self.row.addWidget(box, 1)
        self.set_value(param.default)

    NOUN = "points"      # what the canvas counts
    NUMBER = "g"         # how the inspector writes each number

    def _parse(self, text: str) -> list:
        return parse_points(text)

    def _show(self, value) -> None:
        if self.text is None:
            self.label.setText(f"{len(value)} {self.NOUN}")
        else:
            self.text.setPlainText("\n".join(", ".join(format(c, self.NUMBER) for c in p) for p in value))

    def _apply(self) -> None:
        try:
            value = self._parse(self.text.toPlainText())
        except ValueError as exc:
            self.error.setText(f"{self.param.name}: {exc}")
            return
        self.error.setText("")
        self._emit(value)


class _RowsWidget(_PointsWidget):
    """Rows of numbers (a fit's pins ``i, j, x, y, z``): a count on the canvas, one row per line in the inspector."""

    NOUN = "rows"
    NUMBER = ".15g"

    def __init__(self, param, parent=None, *, compact=True):
        super().__init__(param, parent, compact=compact)
        if self.text is not None:
            self.text.setPlaceholderText(f"{param.width} numbers per line")

    def _parse(self, text: str) -> list:
        return parse_rows(text, self.param.width)


_EDITORS = {
    "float": _NumberWidget,
    "int": _NumberWidget,
    "bool": _BoolWidget,
    "choice": _ChoiceWidget,
    "vector": _VectorWidget,
    "str": _TextWidget,
    "path": _TextWidget,
    "points": _PointsWidget,
    "rows": _RowsWidget,
}


def make_param_widget(param, value=None, parent=None, *, compact: bool = True) -> QtParamWidget:
    """The editor of ``param`` showing ``value`` (the default when None).

    ``compact`` editors fit a node on the canvas; the inspector uses the full ones.
    """
    cls = _EDITORS[param.kind]
    w = cls(param, parent, compact=compact)
    if value is not None:
        w.set_value(value)
    return w


def fit_height(editor: QWidget, height: int) -> None:
    """Make a compact editor and its parts exactly ``height`` pixels tall (a row on a node)."""
    for child in editor.findChildren(QWidget):
        child.setMinimumHeight(1)
        child.setMaximumHeight(height)
        if child.minimumWidth() == 0 and child.minimumSizeHint().width() > 40:
            child.setMinimumWidth(28)
    editor.setFixedHeight(height)


def offered_params(graph, node_id: str, params_spec) -> list:
    """The params a node offers for editing: a deprecated one is kept for old files (read, checked and saved
    back unchanged) but not offered, unless a link feeds it (then it shows where its value comes from)."""
    return [p for p in params_spec if not p.deprecated or graph.link_to(f"{node_id}.{p.name}") is not None]


def slider_range(params_spec, values: dict):
    """``(lo, hi, step)`` of a number-slider node's ``value`` param, else None.

    A node with params ``value``, ``min``, ``max`` (and optionally ``step``) of a
    number kind is a slider whose range is its own ``min``/``max`` (Grasshopper's
    number slider; ``input.number``, ``input.integer``).
    """
    names = {p.name: p for p in params_spec}
    v = names.get("value")
    if v is None or v.kind not in ("float", "int") or "min" not in names or "max" not in names:
        return None
    if names["min"].kind not in ("float", "int") or names["max"].kind not in ("float", "int"):
        return None
    lo, hi = values.get("min"), values.get("max")
    if lo is None or hi is None or not hi > lo:
        return None
    step = values.get("step") if "step" in names else None
    return lo, hi, step or None
