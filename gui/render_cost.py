"""What a frame of the 3D view costs on this machine, and so how much it may draw (no Qt, no VTK).

The event loop waits while the 3D view renders: with software OpenGL a scene
of 300 000 vertices takes 150-300 ms, hardware draws it in a few. So the
previews' budget is a *time* — the longest a frame should take
(:data:`gui.qt_viewport.FRAME_TIME_LIMIT_S`) — turned into vertices by a cost
model of this machine:

    t = scale * (fixed + antialias * fxaa + per_vertex * V)

``fixed`` is what any frame filling the view costs (clearing, shading the
pixels, reading the picture back), ``fxaa`` what the anti-aliasing pass adds,
``per_vertex`` what each drawn vertex adds. :meth:`RenderCost.calibrate` takes
them from three renders of a view-filling surface as the viewport opens;
``scale`` then follows every render since (a busier machine, a larger window)
as a running geometric mean of measured over predicted times, so one slow
frame moves it a little and a lasting change all the way.

Examples
--------
>>> c = RenderCost()
>>> c.budget(0.035) is None                      # nothing measured yet
True
>>> c.calibrate(coarse=(1_000, 0.010, 0.012), fine=(41_000, 0.052))
>>> round(c.fixed, 4), round(c.fxaa, 4), round(c.per_vertex * 1e6, 3)
(0.009, 0.002, 1.0)
>>> c.budget(0.035), c.budget(0.035, antialias=True)
(26000, 24000)
>>> for _ in range(30):
...     c.observe(24_000, 0.070, antialias=True)  # frames take twice as long now
>>> round(c.scale, 2), c.budget(0.035, antialias=True)
(2.0, 6500)
"""
from __future__ import annotations

import math

__all__ = ["RenderCost"]

#: weight of a new frame in the running mean of ``log(measured / predicted)``
_WEIGHT = 0.3
#: one frame moves the scale by at most this factor (a hiccup of the machine is not a new machine)
_STEP = 4.0


class RenderCost:
    """The cost model of the module docstring; ``calibrated`` once :meth:`calibrate` has run."""

    def __init__(self):
        self.fixed = 0.0
        self.fxaa = 0.0
        self.per_vertex = 0.0
        self.scale = 1.0
        self.calibrated = False
        self.frames = 0

    def calibrate(self, coarse: tuple[int, float, float], fine: tuple[int, float]) -> None:
        """The model from a view-filling surface drawn at two sizes.

        ``coarse``: (vertices, seconds without anti-aliasing, seconds with it);
        ``fine``: (vertices, seconds with anti-aliasing), more vertices than ``coarse``.
        """
        (v1, plain, aa), (v2, aa2) = coarse, fine
        if not v2 > v1 >= 0 or min(plain, aa, aa2) <= 0:
            raise ValueError(f"render cost: expected a coarse and a finer surface with times > 0, got "
                             f"{coarse} and {fine}")
        self.per_vertex = max((aa2 - aa) / (v2 - v1), 1e-9)
        self.fixed = max(plain - self.per_vertex * v1, 0.0)
        self.fxaa = max(aa - plain, 0.0)
        self.scale = 1.0
        self.calibrated = True

    def predict(self, vertices: int, *, antialias: bool = True) -> float:
        """Seconds a frame of ``vertices`` should take."""
        return self.scale * (self.fixed + (self.fxaa if antialias else 0.0) + self.per_vertex * max(vertices, 0))

    def observe(self, vertices: int, seconds: float, *, antialias: bool) -> None:
        """A frame of ``vertices`` took ``seconds``: follow it (nothing before :meth:`calibrate`)."""
        if not self.calibrated or seconds <= 0:
            return
        predicted = self.predict(vertices, antialias=antialias) / self.scale
        if predicted <= 0:
            return
        ratio = min(max(seconds / (predicted * self.scale), 1.0 / _STEP), _STEP)
        self.scale = math.exp((1.0 - _WEIGHT) * math.log(self.scale) + _WEIGHT * math.log(self.scale * ratio))
        self.frames += 1

    def budget(self, seconds: float, *, antialias: bool = False) -> int | None:
        """The vertices a frame may draw in ``seconds`` (0 when even an empty one takes longer; None
        before :meth:`calibrate`), rounded down to a multiple of 500."""
        if not self.calibrated:
            return None
        room = seconds / self.scale - self.fixed - (self.fxaa if antialias else 0.0)
        return max(0, int(room / self.per_vertex) // 500 * 500)
