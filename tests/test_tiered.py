"""planner.compiled.Tiered: the first calls of a process go to numpy, later ones to the compiled
loop; which one ran must never show in a result."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import planner
from planner import conventional, conventional_zoh, rapid
from planner.compiled import Tiered
from planner.trapezoid import trapezoid_phases

SAMPLES = Path(__file__).resolve().parent.parent / "samples"
TIERS = [(conventional, "_STRAIGHT"), (conventional_zoh, "trapezoid_fill"), (rapid, "_peaks_kernel"),
         (conventional_zoh, "scurve_kernel")]


def test_tiered_switches_after_its_count():
    calls = []
    t = Tiered(lambda x: calls.append(("first", x)), lambda x: calls.append(("compiled", x)), 2)
    for k in range(4):
        t(k)
    assert calls == [("first", 0), ("first", 1), ("compiled", 2), ("compiled", 3)]


def test_the_trapezoid_fill_is_the_same_in_both_tiers():
    rng = np.random.default_rng(5)
    for _ in range(200):
        accel = float(rng.uniform(10, 5000))
        t1 = float(rng.uniform(0, 0.2))
        T = 2 * t1 + float(rng.uniform(0, 0.3)) * (rng.random() < 0.7)
        vpk = accel * t1
        distance = vpk * (T - t1)
        t = np.arange(int(rng.integers(1, 900))) * 1e-3 * float(rng.uniform(0.1, 1.0))
        got = [np.empty_like(t) for _ in range(3)]
        want = [np.empty_like(t) for _ in range(3)]
        conventional_zoh.trapezoid_fill.first(t, distance, t1, T, accel, vpk, *got)
        conventional_zoh.trapezoid_fill.compiled(t, distance, t1, T, accel, vpk, *want)
        for g, w in zip(got, want):
            np.testing.assert_array_equal(g, w)


def test_the_scurve_positions_are_the_same_in_both_tiers():
    """The S-curve's windowed positions (numpy first, the loop once it pays): every sample equal
    bit for bit (signed zeros too), across triangles and trapezoids, windows shorter and longer
    than the ramps, and grids that end before or after the move."""
    rng = np.random.default_rng(11)
    for _ in range(300):
        accel, speed = float(rng.uniform(10, 5000)), float(rng.uniform(1, 500))
        distance = float(np.exp(rng.uniform(np.log(1e-3), np.log(2000))))
        ramp, Ts = float(rng.uniform(1e-4, 0.05)), float(rng.choice([1e-4, 2.5e-4, 1e-3]))
        t1, T0 = trapezoid_phases(distance, speed, accel)
        n = min(int((T0 + ramp) / Ts) + int(rng.integers(-3, 5)), 50000)
        got, want = np.empty(n + 1), np.empty(n + 1)
        conventional_zoh.scurve_kernel.first(n, Ts, distance, accel, t1, T0, ramp, got)
        conventional_zoh.scurve_kernel.compiled(n, Ts, distance, accel, t1, T0, ramp, want)
        np.testing.assert_array_equal(got.view(np.int64), want.view(np.int64))


def _audit(monkeypatch, tier: str, sample: str, machine: str):
    from energy.pipeline import audit
    for module, name in TIERS:
        t = getattr(module, name)
        monkeypatch.setattr(module, name, Tiered(t.first, t.compiled, 10**9 if tier == "first" else 0))
    rapid.clear_cache()                     # plans solved afresh, their checks run again
    result = audit(str(SAMPLES / sample), planner.load_machine(machine))
    return result.summary, result.segment_table


def _untimed(d):
    if isinstance(d, dict):
        return {k: _untimed(v) for k, v in d.items()
                if not (isinstance(k, str) and any(w in k for w in ("wall", "cpu", "solve_time")))}
    if isinstance(d, list):
        return [_untimed(v) for v in d]
    return d


@pytest.mark.parametrize("sample, machine", [("drill_pattern.ngc", "thesis-dc"),
                                             ("contour_leadin.ngc", "thesis-dc"),
                                             ("drill_pattern.ngc", "vmc-yaskawa-sgmsh")])
def test_an_audit_is_the_same_whichever_tier_ran(monkeypatch, sample, machine):
    s1, t1 = _audit(monkeypatch, "first", sample, machine)
    s2, t2 = _audit(monkeypatch, "compiled", sample, machine)
    assert json.dumps(_untimed(s1), default=str, sort_keys=True) == \
        json.dumps(_untimed(s2), default=str, sort_keys=True)
    cols = [c for c in t1.columns if not any(w in c for w in ("wall", "cpu", "solve_time"))]
    assert len(t1) > 10
    pd.testing.assert_frame_equal(t1[cols], t2[cols])
