"""Property tests of the conventional profiles over random moves and random machines (hypothesis,
modest example counts): end on target at rest, limits of the trapezoid respected, one time grid,
linear mode on the straight line, independent mode = the slowest axis's closed-form time."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings, strategies as st

import planner
from planner.conventional import axis_limits, rapid_trajectories, segment_trajectories
from planner.trapezoid import trapezoid_time_s
from gcode.motion import Feed

BASE = planner.load_machine("thesis-dc")
coord = st.floats(-80.0, 80.0, allow_nan=False).map(lambda v: round(v, 3))


@st.composite
def machines(draw):
    axes = {}
    for name, ax in BASE.axes.items():
        motor = dataclasses.replace(ax.motor, J_kg_m2=draw(st.floats(5e-5, 5e-4)),
                                    B_n_m_s_rad=draw(st.sampled_from([0.0, 1e-4])))
        axes[name] = dataclasses.replace(ax, motor=motor, mm_per_rev=draw(st.sampled_from([2.0, 5.0, 10.0])),
                                         static_torque_n_m=draw(st.sampled_from([0.0, 0.02])))
    return dataclasses.replace(BASE, axes=axes, g00_mode=draw(st.sampled_from(["independent", "linear"])),
                               sample_time_s=draw(st.sampled_from([1e-4, 5e-4])))


@settings(max_examples=40, deadline=None)
@given(machines(), coord, coord, coord, coord, coord, coord)
def test_rapid_properties(machine, x0, y0, z0, x1, y1, z1):
    start, end = {"x": x0, "y": y0, "z": z0}, {"x": x1, "y": y1, "z": z1}
    d, tr = rapid_trajectories(machine, start, end)
    moving = [a for a in "xyz" if abs(end[a] - start[a]) > 1e-9]
    if not moving:
        assert (d, tr) == (0.0, {})
        return
    Ts = machine.sample_time_s
    assert len({t.samples for t in tr.values()}) == 1
    assert math.isclose((next(iter(tr.values())).samples - 1) * Ts, d)
    times = []
    for a in "xyz":
        t = tr[a]
        lim = axis_limits(machine.axes[a])
        assert t.position_mm[0] == start[a] and t.position_mm[-1] == end[a]
        assert t.speed_mm_s[-1] == 0.0 and t.speed_mm_s[0] == 0.0
        assert np.max(np.abs(t.speed_mm_s)) <= lim.speed_mm_s * (1 + 1e-9)
        assert np.max(np.abs(t.alpha_rad_s2)) <= lim.accel_rad_s2 * (1 + 1e-9)
        # monotone: inside the box of the end points
        lo, hi = sorted((start[a], end[a]))
        assert lo - 1e-9 <= t.position_mm.min() and t.position_mm.max() <= hi + 1e-9
        times.append(trapezoid_time_s(abs(end[a] - start[a]), lim.speed_mm_s, lim.accel_mm_s2))
    if machine.g00_mode == "independent":
        assert max(times) <= d + 1e-12 < max(times) + Ts + 1e-12
    else:
        delta = np.array([end[a] - start[a] for a in "xyz"])
        u = delta / np.linalg.norm(delta)
        pos = np.stack([tr[a].position_mm for a in "xyz"]) - np.array([start[a] for a in "xyz"])[:, None]
        # on the line: the component orthogonal to u is zero at every sample
        off = pos - np.outer(u, u @ pos)
        assert np.max(np.abs(off)) < 1e-7
        assert d >= max(times) - 1e-12      # never faster than any axis alone


@settings(max_examples=25, deadline=None)
@given(coord, coord, coord, coord, st.floats(600.0, 20000.0))
def test_feed_never_exceeds_programmed_feed(x0, y0, x1, y1, feed):
    seg = Feed((x0, y0, 0, 0, 0, 0), (x1, y1, 0, 0, 0, 0), feed, line=1)
    d, tr = segment_trajectories(BASE, seg)
    if not tr:
        assert abs(x1 - x0) < 1e-9 and abs(y1 - y0) < 1e-9
        return
    speed = np.hypot(tr["x"].speed_mm_s, tr["y"].speed_mm_s)
    assert np.max(speed) <= feed / 60.0 * (1 + 1e-9)
    length = math.hypot(x1 - x0, y1 - y0)
    assert d >= length / (feed / 60.0) - 1e-12
