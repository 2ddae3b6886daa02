"""When a sweep starts its workers: the estimate of what they save against what they cost to start."""
from __future__ import annotations

from types import SimpleNamespace

from graph_engine.sweep_schedulers import _pays, _Timing


def timing(first: float, *recent: float) -> _Timing:
    t = _Timing()
    for s in (first, *recent):
        t.add(s)
    return t


POOL = SimpleNamespace(workers=2, start_seconds=0.7)


def test_heavy_variants_start_the_workers_after_one_warm_timing():
    assert _pays(timing(0.2, 0.069), 126, POOL) is True  # 4.3 s saved for 0.7 s


def test_light_variants_stay_here():
    assert _pays(timing(0.05, 0.002), 62, POOL) is False  # 0.06 s saved


def test_a_close_call_waits_for_more_timings_then_decides():
    assert _pays(timing(0.05, 0.017), 62, POOL) is None  # 0.53 s on one timing: not sure yet
    assert _pays(timing(0.05, 0.017, 0.010, 0.009, 0.010), 59, POOL) is False  # 0.30 s: stays here
    assert _pays(timing(0.05, 0.030, 0.031, 0.029, 0.030), 200, POOL) is True  # 3 s


def test_one_worker_never_pays_and_the_first_variant_alone_tells_nothing():
    assert _pays(timing(0.2, 0.069), 126, SimpleNamespace(workers=1, start_seconds=0.7)) is False
    assert _pays(timing(0.2), 126, POOL) is None  # the first variant warms up: its time is not typical
