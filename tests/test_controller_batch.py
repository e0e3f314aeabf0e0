"""The lookahead planner's emission of segments (no LinuxCNC needed).

Reference: the program itself — every G1 of a raster segment moves, so each gets its own part of
the blended path (duration > 0, its trajectory ending near its programmed end).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import gcode
import planner
from gcode.motion import Feed, Rapid
from gcode.source import Source
from planner.controller import conventional_stream

HERE = Path(__file__).resolve().parent
CORPUS = HERE.parent.parent / "shared" / "corpus"
RASTER = CORPUS / "raster3d_mb31_150k.nc"


def linuxcnc(name: str = planner.DEFAULT_MACHINE):
    m = planner.load_machine(name)
    return dataclasses.replace(m, controller=dataclasses.replace(m.controller, kind="linuxcnc"))


def raster_head(lines: int) -> str:
    if not RASTER.exists():
        pytest.skip("corpus not available (../shared/corpus)")
    return "\n".join(RASTER.read_text().splitlines()[:lines]) + "\nM2\n"


def test_every_raster_move_owns_its_part_of_the_path():
    # A segment whose end fell half a sample past the planned pieces used to lose its owner while
    # it waited, and came out with no duration (its motion given to the next segment).
    m = linuxcnc()
    items = list(conventional_stream(m, gcode.interpret(
        Source.from_text(raster_head(60), name="raster.nc"), dialect="linuxcnc")))
    feeds = [(seg, d, tr) for seg, d, tr, _, _ in items if isinstance(seg, Feed)]
    assert len(feeds) > 50
    for seg, d, tr in feeds:
        assert d > 0.0, f"line {seg.line}"
        # within the blend tolerance of its programmed end (a quarter of a 0.15 mm move)
        end = np.array([tr[a].position_mm[-1] for a in "xyz"])
        assert np.max(np.abs(end - np.array(seg.end[:3]))) < 0.05, f"line {seg.line}"


# --- the compiled planner of straight runs against the Python planner it replaces -------------------

PROGRAMS = HERE / "linuxcnc_programs"
LCNC = planner.load_machine(str(PROGRAMS / "lcnc-50.toml"))
FIELDS = ("t_s", "theta_rad", "omega_rad_s", "alpha_rad_s2", "current_a", "voltage_v",
          "position_mm", "speed_mm_s", "current_d_a", "voltage_d_v")


def _interpret(text: str, name: str = "t.ngc"):
    return list(gcode.interpret(Source.from_text(text, name=name), dialect="linuxcnc"))


def assert_same_stream(machine, segs, monkeypatch) -> int:
    """The batched stream equals the per-segment Python planner's bit for bit; returns how many
    segments the compiled planner took."""
    from planner import controller_kernels as ck
    taken = []
    plan_lines = ck.plan_lines

    def counting(*args):
        n = plan_lines(*args)
        taken.append(n)
        return n
    monkeypatch.setattr(ck, "plan_lines", counting)
    ref = list(conventional_stream(machine, segs, batched=False))
    got = list(conventional_stream(machine, segs))
    assert len(got) == len(ref)
    for (s1, d1, tr1, a1, b1), (s2, d2, tr2, a2, b2) in zip(ref, got):
        where = f"line {getattr(s1, 'line', '?')}"
        assert s2 is s1 and d2 == d1 and (a2, b2) == (a1, b1), where
        assert tr2.keys() == tr1.keys(), where
        for axis in tr1:
            for name in FIELDS:
                x, y = getattr(tr1[axis], name), getattr(tr2[axis], name)
                assert (x is None) == (y is None), where
                if x is not None:
                    np.testing.assert_array_equal(y, x, err_msg=f"{where} {axis} {name}")
    return sum(taken)


def test_batched_raster_is_the_python_plan(monkeypatch):
    segs = _interpret(raster_head(3000), "raster.nc")
    assert assert_same_stream(linuxcnc(), segs, monkeypatch) > 2900


@pytest.mark.parametrize("name", sorted(p.name for p in PROGRAMS.glob("*.ngc")))
def test_batched_linuxcnc_programs_are_the_python_plan(name, monkeypatch):
    assert_same_stream(LCNC, _interpret((PROGRAMS / name).read_text(), name), monkeypatch)


def _mixed_program() -> str:
    """Straight runs broken by everything that ends one: feed changes, linear G0s, zero-length
    moves, reversals, G64 P, G61, an arc, a dwell, M-codes."""
    rng = np.random.default_rng(7)
    lines = ["G21 G90 G64", "G0 X0 Y0 Z5", "G1 Z0 F600"]
    x = y = 0.0
    for k in range(400):
        if k % 97 == 40:
            lines.append("G0 Z3")
            lines.append(f"G0 X{x + 2:.4f}")
            lines.append("G1 Z0")
            x += 2
        if k % 61 == 30:
            lines.append(f"F{int(rng.integers(300, 2400))}")
        if k == 150:
            lines.append("G64 P0.01")
        if k == 220:
            lines.append("G61")
        if k == 240:
            lines.append("G64")
        if k == 300:
            lines.append(f"G2 X{x + 4:.4f} Y{y:.4f} I2 J0")
            x += 4
        if k == 330:
            lines.append("G4 P0.2")
        if k == 360:
            lines.append("M8")
        if k % 53 == 10:
            lines.append(f"G1 X{x:.4f} Y{y:.4f}")                 # zero length
        if k % 71 == 20:
            lines.append(f"G1 X{x - 1:.4f}")                      # reversal
            lines.append(f"G1 X{x:.4f}")
        x += float(rng.uniform(0.05, 1.5))
        y += float(rng.uniform(-0.8, 0.8)) * (k % 5 != 0)        # some collinear steps
        lines.append(f"G1 X{x:.4f} Y{y:.4f} Z{0.1 * np.sin(0.3 * k):.4f}")
    lines.append("M2")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("machine, batched", [("lcnc-50", 150), ("default", 250)])
def test_batched_mixed_program_is_the_python_plan(machine, batched, monkeypatch):
    # (lcnc-50's G0s are lines: the Python planner takes the moves until each has come out)
    m = LCNC if machine == "lcnc-50" else linuxcnc()
    assert assert_same_stream(m, _interpret(_mixed_program()), monkeypatch) > batched


def test_batched_rotary_lines_blend_parabolically_as_the_python_plan(monkeypatch):
    # LinuxCNC draws no blend arc where a rotary axis moves: every corner of these X/Y/A lines is
    # a parabolic blend, the two moves overlapping (the compiled planner and sampler draw it too)
    from planner import controller
    m = linuxcnc("vmc-yaskawa-sgmsh-4axis")
    rng = np.random.default_rng(3)
    lines, x, a = ["G21 G90 G64", "G0 X0 Y0 Z0 A0", "G1 F3000"], 0.0, 0.0
    for k in range(120):
        x += float(rng.uniform(0.5, 5.0))
        a += float(rng.uniform(-20.0, 20.0)) * (k % 3 != 0)
        lines.append(f"G1 X{x:.3f} Y{(k % 7) * 0.5:.3f} A{a:.3f}")
    segs = _interpret("\n".join(lines) + "\nM2\n")
    drawn = []
    cap = controller._overlap_speed_cap
    monkeypatch.setattr(controller, "_overlap_speed_cap",
                        lambda *args: drawn.append(cap(*args)) or drawn[-1])
    list(conventional_stream(m, segs, batched=False))
    assert len(drawn) > 100
    assert assert_same_stream(m, segs, monkeypatch) > 100


def test_parabolic_blend_into_a_move_shorter_than_its_overlap(monkeypatch):
    # a rotary micro-move between two X lines: LinuxCNC's blend time keeps it running past the
    # end of the line before it, and so does offcut once the start is on the servo cycle (each
    # piece ends after the one blending into it), in both planners
    from planner import controller
    m = linuxcnc("vmc-yaskawa-sgmsh-4axis")
    text = "G21 G90 G64\nG0 X0 Y0 Z0 A0\nG1 F3000\n" + "".join(
        f"G1 X{10 * (k + 1)}\nG1 A{0.001 * (k + 1):.3f}\n" for k in range(20)) + "M2\n"
    segs = _interpret(text)
    planned = []
    profile = controller._Lookahead._profile
    monkeypatch.setattr(controller._Lookahead, "_profile",
                        lambda self, p: planned.append(p) or profile(self, p))
    list(conventional_stream(m, segs, batched=False))
    ends = [p.t0 + p.ta + p.tc + p.td for p in planned]
    para = [k for k, p in enumerate(planned[:-1]) if p.parabolic]
    assert len(para) >= 38
    for k in para:
        assert planned[k + 1].t0 < ends[k] <= ends[k + 1]
    assert any(ends[k] == pytest.approx(ends[k + 1], abs=1e-4) for k in para)   # (held there)
    assert assert_same_stream(m, segs, monkeypatch) > 30


def test_batched_move_of_a_missing_axis_is_reported_as_before():
    from planner.errors import MachineError
    text = "G21 G90 G64\n" + "".join(f"G1 X{k} F600\n" for k in range(1, 20)) + "G1 A5\nM2\n"
    errors = []
    for batched in (False, True):
        with pytest.raises(MachineError) as info:
            list(conventional_stream(LCNC, _interpret(text), batched=batched))
        errors.append(str(info.value))
    assert errors[0] == errors[1]


def _reading(segs, log):
    for seg in segs:
        log.append(seg)
        yield seg


@pytest.mark.parametrize("machine", ["lcnc-50", "default"])
def test_batched_stream_reads_no_further_ahead_at_rapids(machine):
    # the replanner classifies a rapid by the running clearance of what has been read when the
    # rapid comes out (planner.replan): batching must not read further ahead there
    m = LCNC if machine == "lcnc-50" else linuxcnc()
    segs = _interpret(_mixed_program())
    seen = {}
    for batched in (False, True):
        log: list = []
        seen[batched] = [(seg.line, len(log)) for seg, *_ in
                         conventional_stream(m, _reading(segs, log), batched=batched)
                         if isinstance(seg, Rapid)]
    assert len(seen[True]) > 5
    assert seen[True] == seen[False]


def test_batched_error_is_raised_while_its_segment_is_the_last_read():
    # energy.pipeline names the line of a planner error by the segment read last
    from planner.errors import MachineError
    text = "G21 G90 G64\n" + "".join(f"G1 X{k} Y{k % 3} F600\n" for k in range(1, 200)) \
        + "G1 A5\n" + "".join(f"G1 X{k} F600\n" for k in range(200, 300)) + "M2\n"
    for batched in (False, True):
        log: list = []
        with pytest.raises(MachineError):
            list(conventional_stream(LCNC, _reading(_interpret(text), log), batched=batched))
        assert log[-1].line == 201


# --- long moves a window at a time ---------------------------------------------------------------

def _windows(tr, size: int = 97) -> dict:
    """Every field of a trajectory read back in windows of ``size`` samples, joined."""
    from planner.trajectory import WindowedTrajectory
    assert isinstance(tr, WindowedTrajectory)
    parts = [tr.window(lo, min(lo + size - 1, tr.n_steps)) for lo in range(0, tr.samples, size)]
    return {name: None if getattr(parts[0], name) is None else
            np.concatenate([getattr(p, name) for p in parts]) for name in FIELDS}


@pytest.mark.parametrize("machine", ["lcnc-50", "default", "grbl"])
@pytest.mark.parametrize("batched", [True, False])
def test_long_moves_in_windows_are_the_whole_moves(machine, batched, monkeypatch):
    # A move longer than PIECE_STEPS comes out as WindowedTrajectory objects whose windows are
    # evaluated from the planned pieces when asked for: the same samples, bit for bit, as the
    # whole block of the stretch (pieces switched off by raising PIECE_STEPS)
    from planner import trajectory
    from planner.trajectory import WindowedTrajectory
    m = (LCNC if machine == "lcnc-50" else linuxcnc() if machine == "default" else
         dataclasses.replace(LCNC, controller=dataclasses.replace(LCNC.controller, kind="grbl")))
    segs = _interpret(_mixed_program())
    monkeypatch.setattr(trajectory, "PIECE_STEPS", 10 ** 12)
    ref = list(conventional_stream(m, segs, batched=batched))
    monkeypatch.setattr(trajectory, "PIECE_STEPS", 40)
    got = list(conventional_stream(m, segs, batched=batched))
    assert len(got) == len(ref)
    windowed = 0
    for (s1, d1, tr1, a1, b1), (s2, d2, tr2, a2, b2) in zip(ref, got):
        where = f"line {getattr(s1, 'line', '?')}"
        assert s2 is s1 and d2 == d1 and (a2, b2) == (a1, b1), where
        assert list(tr2) == list(tr1), where
        for axis in tr1:
            if isinstance(tr2[axis], WindowedTrajectory):
                y = _windows(tr2[axis])
                windowed += 1
            else:
                y = {name: getattr(tr2[axis], name) for name in FIELDS}
            for name in FIELDS:
                x = getattr(tr1[axis], name)
                assert (x is None) == (y[name] is None), where
                if x is not None:
                    np.testing.assert_array_equal(y[name], x, err_msg=f"{where} {axis} {name}")
    assert windowed > 100


def test_a_long_move_of_a_missing_axis_is_reported_as_a_short_one(monkeypatch):
    from planner import trajectory
    from planner.errors import MachineError
    text = "G21 G90 G64\n" + "".join(f"G1 X{k} F600\n" for k in range(1, 40)) + "G1 A5\nM2\n"
    errors = []
    for steps in (10 ** 12, 150):
        monkeypatch.setattr(trajectory, "PIECE_STEPS", steps)
        for batched in (False, True):
            with pytest.raises(MachineError) as info:
                list(conventional_stream(LCNC, _interpret(text), batched=batched))
            errors.append(str(info.value))
    assert len(set(errors)) == 1, errors
