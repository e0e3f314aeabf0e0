"""The linuxcnc controller model against LinuxCNC 2.9's own trajectory planner, run live.

Each program of ``tests/linuxcnc_programs`` runs through ``../shared/tools/linuxcnc-tp/
run_program.sh`` (LinuxCNC's interpreter, motion controller and planner in simulation, headless, in
real time; ``LCNC_MDI=G64`` so that a program without a G64 word blends without tolerance, as the
offcut machine file says) and through :func:`planner.controller.conventional_stream` on
``lcnc-50.toml`` (the same limits: 50 mm/s and 500 mm/s² on every axis and [TRAJ]). Compared:

* cycle time within 2 %;
* the path: every LinuxCNC sample within the G64 P tolerance of offcut's path (programs without P:
  within ``PATH_TOL_NO_P_MM``, where both cut corners by up to a quarter of a segment);
* peak axis speed and acceleration: offcut's within the limits, and at LinuxCNC's;
* G0: offcut's rest-to-rest rapids on the straight line, as LinuxCNC's.

Nothing LinuxCNC writes is kept: every session asks LinuxCNC again (about 3 minutes of wall time in
all: each run is its cycle time plus ~9 s of start-up; ``linuxcnc_live`` starts them in the
background when the tests are collected and runs this file last, so that the wait overlaps the other
tests). Skipped without LinuxCNC or without ``../shared``.
"""

from __future__ import annotations

import math

import linuxcnc_live
import numpy as np
import pytest

import gcode
import planner
from gcode.motion import AXES, Rapid
from planner.controller import conventional_stream

PROGRAMS = linuxcnc_live.PROGRAMS
LIMIT_V_MM_S = 50.0
LIMIT_A_MM_S2 = 500.0
PATH_TOL_NO_P_MM = 0.05
CASES = {            # program: G64 P tolerance it runs with (None: no P)
    "corners": None,
    "arcs": None,
    "chords": None,
    "mixed": 0.01,
    "g61_p001": 0.01,
    "g61_tangent": None,
    "helix": None,
    "arcs_p002": 0.02,
    "helix_reversals": None,
    "cycles": None,
    "offsets": None,
    "g10_tools": None,
    "arc_end": None,
}
#: The tool-table writes a program makes (G10 L1/L10/L11): LinuxCNC's task waits for iocontrol to
#: write the table, which it polls every [EMCIO] CYCLE_TIME (0.100 s in the harness's
#: config/headless.ini.in): each write adds 0 to one io cycle that offcut, which stops without the
#: wait, does not model (measured: LinuxCNC 7.585-7.749 s on g10_tools against offcut's 7.529 s).
TOOL_TABLE_WRITES = {"g10_tools": 3}
EMCIO_CYCLE_S = 0.100

pytestmark = pytest.mark.skipif(not linuxcnc_live.available(),
                                reason="needs LinuxCNC (milltask) and ../shared/tools/linuxcnc-tp")


@pytest.fixture(scope="module")
def machine():
    return planner.load_machine(str(PROGRAMS / "lcnc-50.toml"))


@pytest.fixture(scope="module")
def linuxcnc_runs():
    """Every program run through LinuxCNC once (in the background from the session's start, one
    after the other: one simulator per machine; ``linuxcnc_live``)."""
    done, failure = linuxcnc_live.results(list(CASES))
    if failure is not None:
        name, rc, stderr = failure
        if rc == linuxcnc_live.LOCKED:
            pytest.skip("another LinuxCNC simulator is running on this machine")
        pytest.fail(f"{name}: run_program.sh exit {rc}: {stderr[-2000:]}")
    return {name: (summary, np.loadtxt(tsv, comments="#", skiprows=2))
            for name, (summary, tsv) in done.items()}


def _offcut(machine, name):
    """offcut's sampled path (6 × n positions, speeds, accelerations per sample) and its
    rest-to-rest rapids, for one program."""
    pos, vel, acc, rapids, total = [], [], [], [], 0.0
    for seg, duration, trajs, rest0, rest1 in conventional_stream(
            machine, gcode.interpret(PROGRAMS / f"{name}.ngc")):
        total += duration
        if not trajs:
            continue
        n = max(tr.samples for tr in trajs.values())
        p = np.zeros((3, n))
        v = np.zeros((3, n))
        a = np.zeros((3, n))
        for k, axis in enumerate("xyz"):
            tr = trajs[axis]
            p[k] = tr.position_mm
            v[k] = tr.speed_mm_s
            a[k] = tr.alpha_rad_s2 / machine.axes[axis].rad_per_mm
        pos.append(p[:, 1:] if pos else p)
        vel.append(v[:, 1:] if vel else v)
        acc.append(a[:, 1:] if acc else a)
        if isinstance(seg, Rapid):
            rapids.append((seg, p, rest0 and rest1))
    return np.hstack(pos), np.hstack(vel), np.hstack(acc), rapids, total


def _densify(path: np.ndarray, step_mm: float = 0.002) -> np.ndarray:
    """The polyline through ``path``'s samples, resampled every ``step_mm`` (the sample spacing at
    50 mm/s and 1 ms is 0.05 mm: too coarse to measure a 0.01 mm deviation against)."""
    d = np.linalg.norm(np.diff(path, axis=1), axis=0)
    s = np.concatenate([[0.0], np.cumsum(d)])
    fine = np.arange(0.0, s[-1], step_mm)
    return np.vstack([np.interp(fine, s, row) for row in path])


@pytest.mark.parametrize("name", CASES)
def test_cycle_time_within_2_percent(machine, linuxcnc_runs, name):
    summary, _ = linuxcnc_runs[name]
    _, _, _, _, total = _offcut(machine, name)
    lcnc = summary["cycle_time_s"]
    io_wait_s = TOOL_TABLE_WRITES.get(name, 0) * EMCIO_CYCLE_S
    assert total * 0.98 <= lcnc <= total * 1.02 + io_wait_s, (
        f"{name}: offcut {total:.3f} s, LinuxCNC {lcnc:.3f} s (io waits up to {io_wait_s:.1f} s)")


@pytest.mark.parametrize("name", CASES)
def test_path_within_tolerance_of_linuxcnc(machine, linuxcnc_runs, name):
    from scipy.spatial import cKDTree
    _, data = linuxcnc_runs[name]
    pos, _, _, _, _ = _offcut(machine, name)
    theirs = data[:, 1:4]
    tree = cKDTree(_densify(pos).T)
    dist, _ = tree.query(theirs)
    tol = CASES[name] if CASES[name] is not None else PATH_TOL_NO_P_MM
    # + half the densified step, + halsampler's 1e-6 mm print resolution
    assert dist.max() <= tol + 0.001 + 1e-5, (
        f"{name}: LinuxCNC's path is {dist.max():.4f} mm from offcut's (tolerance {tol} mm)")
    # and the other way round: offcut's samples lie on LinuxCNC's path
    back, _ = cKDTree(_densify(theirs.T).T).query(pos.T)
    assert back.max() <= tol + 0.001 + 1e-5


@pytest.mark.parametrize("name", CASES)
def test_peak_axis_speed_and_acceleration(machine, linuxcnc_runs, name):
    _, data = linuxcnc_runs[name]
    _, vel, acc, _, _ = _offcut(machine, name)
    dt = 1e-3
    theirs_v = np.abs(np.diff(data[:, 1:4], axis=0)).max(axis=0) / dt
    ours_v = np.abs(vel).max(axis=1)
    ours_a = np.abs(acc).max(axis=1)
    assert np.all(ours_v <= LIMIT_V_MM_S * (1 + 1e-9))
    assert np.all(ours_a <= LIMIT_A_MM_S2 * (1 + 1e-9))
    # LinuxCNC keeps its axes within the same limits, and reaches the same peak speeds
    assert np.all(theirs_v <= LIMIT_V_MM_S * 1.01)
    for k in range(3):
        if theirs_v[k] > 1.0:
            assert ours_v[k] == pytest.approx(theirs_v[k], rel=0.03, abs=0.5), "xyz"[k]


def _off_line_mm(x: np.ndarray, lines) -> np.ndarray:
    """Distance of each point (n × 3) from the nearest of the segments ``lines`` [(a, b)]."""
    best = np.full(len(x), math.inf)
    for a, b in lines:
        length = np.linalg.norm(b - a)
        u = (b - a) / length
        t = np.clip((x - a) @ u, 0.0, length)
        best = np.minimum(best, np.linalg.norm(x - a - t[:, None] * u, axis=1))
    return best


@pytest.mark.parametrize("name", ["mixed"])
def test_g0_on_the_straight_line(machine, linuxcnc_runs, name):
    _, data = linuxcnc_runs[name]
    _, _, _, rapids, _ = _offcut(machine, name)
    assert len(rapids) >= 10
    lines = [(np.asarray(s.start[:3]), np.asarray(s.end[:3])) for s, _, _ in rapids]
    for (seg, p, at_rest), line in zip(rapids, lines):
        dev = _off_line_mm(p.T, [line])
        if at_rest:
            assert dev.max() <= 1e-9
        # blended into the next G0: on the line except where it turns into the next one
        assert np.quantile(dev, 0.5) <= 1e-9
    ours = np.concatenate([_off_line_mm(p.T, lines) for _, p, _ in rapids])
    # LinuxCNC's G0 samples (motion type 1) stay on the programmed rapids' lines as offcut's do
    # (both leave them only in the blends between consecutive G0s, by at most the blend's cut)
    theirs = _off_line_mm(data[data[:, 5] == 1][:, 1:4], lines)
    assert np.quantile(theirs, 0.9) <= 0.002
    assert np.quantile(ours, 0.9) <= 0.002
    assert theirs.max() == pytest.approx(ours.max(), abs=0.05)
