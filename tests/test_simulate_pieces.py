"""Long segments in pieces: a feed or arc longer than ``planner.trajectory.PIECE_STEPS`` steps is
handed on a window at a time (``planner.conventional``; ``planner.controller`` for the blending
controllers) and simulated piece by piece, the drive's state carried from piece to piece
(``energy.simulate.simulate_segment_pieces``, ``energy.pipeline``). The reference is the same
segment built and simulated whole (pieces switched off by raising ``PIECE_STEPS``): the same
samples, the same state, the same figures to the round-off of summing ~10^5-10^6 steps in another
order; and memory that does not grow with the duration."""

from __future__ import annotations

import math
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from energy import simulate
from energy.simulate import simulate_axis, simulate_segment_pieces
from gcode import Source
from gcode.motion import Arc, Feed
from planner import conventional, load_machine, trajectory
from planner.trajectory import WindowedTrajectory
from simulate_refs import (DT, dc_axis, dc_reference, pmsm_axis, pmsm_reference,
                           assert_tables_close, summary_items)

ENERGIES = ("input_energy_j", "input_energy_noregen_j", "copper_loss_j", "friction_loss_j",
            "static_work_j", "mech_work_j", "kinetic_change_j", "magnetic_change_j")
EXTREMES = ("final_error_mm", "max_error_mm", "peak_current_a", "peak_voltage_v", "duration_s")
FIELDS = ("t_s", "theta_rad", "omega_rad_s", "alpha_rad_s2", "current_a", "voltage_v",
          "position_mm", "speed_mm_s")
#: relative agreement of the summed figures: the whole segment's sums of 10^5-10^6 steps carry
#: round-off of this order themselves (measured: 2e-12 to 6e-12 on a 55 s feed and an arc); a
#: figure that is a difference of large terms (a feed's shaft work, -2e-5 J) is compared to 1e-9 J
SUM_REL = 1e-10

LONG_FEED = Feed(start=(1.0, 2.0, 3.0, 0.0, 0.0, 0.0), end=(301.0, 52.0, 3.0, 0.0, 0.0, 0.0),
                 feed_mm_min=300.0, line=5)
LONG_ARC = Arc(start=(10.0, 0.0, -1.0, 0.0, 0.0, 0.0), end=(10.0, 0.0, -3.0, 0.0, 0.0, 0.0),
               center=(0.0, 0.0, -1.0, 0.0, 0.0, 0.0), plane="xy", clockwise=False, turns=3,
               feed_mm_min=250.0, line=7)


@pytest.fixture
def whole(monkeypatch):
    """Pieces off: every segment built and simulated whole (the reference)."""
    def switch():
        monkeypatch.setattr(trajectory, "PIECE_STEPS", 10 ** 12)
    return switch


@pytest.mark.parametrize("seg", [LONG_FEED, LONG_ARC], ids=["feed", "arc"])
def test_a_long_move_comes_in_windows_equal_to_the_whole(seg, whole):
    machine = load_machine("thesis-dc")
    duration, lazy = conventional.segment_trajectories(machine, seg)
    assert all(isinstance(tr, WindowedTrajectory) for tr in lazy.values())
    assert lazy["x"].n_steps > 4 * trajectory.PIECE_STEPS
    whole()
    duration_whole, full = conventional.segment_trajectories(machine, seg)
    assert duration == duration_whole and list(lazy) == list(full)
    n = full["x"].samples - 1
    assert n == lazy["x"].n_steps
    step = 50_000                      # windows across every phase (ramps, cruise, the end)
    for name, tr in full.items():
        windows = [lazy[name].window(lo, min(lo + step, n)) for lo in range(0, n, step)]
        for f in FIELDS:
            got = np.concatenate([getattr(windows[0], f)] + [getattr(w, f)[1:] for w in windows[1:]])
            assert np.array_equal(got, getattr(tr, f)), (name, f)
    assert lazy["x"].position_mm[-1] == seg.end[0]           # the whole, on demand


@pytest.mark.parametrize("kind", ["dc", "pmsm"])
def test_a_long_reference_simulated_in_pieces_is_the_whole_simulation(kind):
    if kind == "dc":
        axis = dc_axis("z", B=1e-4, static=0.02, gravity=0.1)
        ref = dc_reference(axis, 400.0, 30.0)
    else:
        axis = pmsm_axis("z", static=0.05, gravity=0.5)
        ref = pmsm_reference(axis, 300.0, 9.0)
    sim, state = simulate_axis(axis, ref, dt_s=DT)
    seen = []
    pieces, states = simulate_segment_pieces(
        {"z": axis}, {"z": ref}, {"z": None}, dt_s=DT, piece_steps=40_000,
        on_piece=lambda piece: seen.append((piece["z"].t_s[0], piece["z"].t_s[-1],
                                            float(piece["z"].energy_j[-1]))))
    got = pieces["z"]
    assert states["z"] == state                                # the state carried, exactly
    for name in ENERGIES:
        assert getattr(got, name) == pytest.approx(getattr(sim, name), rel=SUM_REL, abs=1e-12)
    assert got.saturated_s == pytest.approx(sim.saturated_s, rel=1e-12, abs=1e-15)
    for name in EXTREMES:
        assert getattr(got, name) == getattr(sim, name), name
    # the pieces: consecutive, from the segment's start, the cumulative energy carried
    n = ref.samples - 1
    assert len(seen) == math.ceil(n / 40_000)
    assert seen[0][0] == 0.0 and seen[-1][1] == pytest.approx(n * DT)
    assert seen[-1][2] == pytest.approx(sim.energy_j[-1], rel=SUM_REL)
    # the kept samples: evenly spaced, both ends, the whole simulation's values there
    assert got.samples <= simulate.KEEP_SAMPLES + 1
    k = np.rint(got.t_s / DT).astype(int)
    assert k[0] == 0 and k[-1] == n
    for f in ("position_mm", "speed_mm_s", "current_a", "voltage_v", "power_w"):
        assert np.array_equal(getattr(got, f), getattr(sim, f)[k]), f
    assert np.allclose(got.energy_j, sim.energy_j[k], rtol=SUM_REL, atol=1e-9)


def _long_program(seconds_of_feed: float) -> Source:
    """Two feeds of ``seconds_of_feed`` each at 300 mm/min (out and back: the rapids after them
    stay short), an arc, a plunge and rapids around them."""
    length = 5.0 * seconds_of_feed
    text = (f"G21 G90 G94\nG0 Z5\nG0 X0 Y0\nG1 Z-1 F200\nG1 X{length:.3f} Y40 F300\n"
            f"G2 X{length:.3f} Y40 I-20 J0 F250\nG1 X0 Y40\nG0 Z5\nG0 X10 Y10\nG4 P2\nM2\n")
    return Source.from_text(text, f"long{seconds_of_feed:g}.ngc")


def _long_rapid_program() -> Source:
    """A 1.1 m traverse (4.8 s: replanned, its plan simulated in pieces) between two others."""
    text = ("G21 G90 G94\nG0 Z5\nG0 X-450 Y-300\nG0 X500 Y400\nG1 Z0 F300\nG0 Z5\n"
            "G0 X0 Y0\nM2\n")
    return Source.from_text(text, "long_rapid.ngc")


PROGRAMS = {"feeds": lambda: _long_program(60.0), "rapid": _long_rapid_program}


#: exact stop, and a LinuxCNC controller blending the feeds (``planner.controller``)
MACHINES = {"thesis-dc": "thesis-dc",
            "lcnc-50": str(Path(__file__).parent / "linuxcnc_programs" / "lcnc-50.toml")}


#: (the long rapid lasts under 2^15 steps of lcnc-50's 1 ms, and lcnc-50 blends it: not replanned)
CASES = [("feeds", "thesis-dc"), ("rapid", "thesis-dc"), ("feeds", "lcnc-50")]


@pytest.mark.parametrize("program, machine", CASES)
def test_an_audit_with_long_segments_is_the_whole_segment_audit(program, machine, whole):
    from energy.pipeline import audit
    pieced = audit(PROGRAMS[program](), MACHINES[machine])
    Ts = load_machine(MACHINES[machine]).sample_time_s
    long = [rec for rec in pieced.segments if rec.duration_original_s > trajectory.PIECE_STEPS * Ts]
    assert long and (program == "feeds" or any(rec.replanned for rec in long))
    # lcnc-50's feeds are larger sums: the round-off of a difference of large terms (the shaft
    # work, measured 1.5e-9 J) is compared to 1e-8 J there
    atol = 1e-9 if machine == "thesis-dc" else 1e-8
    whole()
    full = audit(PROGRAMS[program](), MACHINES[machine])

    a = summary_items(pieced.summary)
    b = summary_items(full.summary)
    assert a.keys() == b.keys()
    for key, value in b.items():
        if isinstance(value, float):
            assert a[key] == pytest.approx(value, rel=SUM_REL, abs=atol), key
        else:
            assert a[key] == value, key
    assert pieced.summary["replanned_rapids"] >= 1 or machine != "thesis-dc"
    # the per-segment table too
    assert_tables_close(pieced.segment_table, full.segment_table, rtol=SUM_REL, atol=atol)


@pytest.mark.parametrize("machine", list(MACHINES))
def test_an_audit_s_memory_does_not_grow_with_a_segment_s_duration(machine):
    """Feeds of 60 s and of 240 s: the larger program holds four times the samples (~15 M
    axis-samples per version), and the audit's peak of traced memory (numpy's buffers included)
    stays the same."""
    from energy.pipeline import audit
    audit(_long_program(20.0), MACHINES[machine], keep_top=0)    # warm: caches, compiled code
    peaks = {}
    for seconds in (60.0, 240.0):
        tracemalloc.start()
        audit(_long_program(seconds), MACHINES[machine], keep_top=0)
        peaks[seconds] = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
    assert peaks[240.0] < peaks[60.0] + 10.0, peaks
    assert peaks[240.0] < 120.0, peaks            # one piece: ~25 MB of arrays (whole: ~1.5 GB)


@pytest.mark.parametrize("program, machine", CASES)
def test_the_log_of_a_long_segment_is_the_whole_segment_log(program, machine, tmp_path, whole):
    """The MCAP log receives the pieces as they are simulated: the same messages at the same
    times as when the segment is simulated whole, the cumulative energy the same to round-off."""
    from mcap_read import read_log
    from energy.mcap_log import McapLogger
    from energy.pipeline import audit

    from energy.pipeline import SimulationOptions

    def log(path):
        # the full simulation (no shortcuts): pieces against whole, bit for bit where they are
        # (the shortcuts against it: tests/test_simulate_shortcuts.py)
        full_sim = SimulationOptions(share_versions=False, standing_closed_form=False,
                                     cruise_closed_form=False)
        with McapLogger(path) as logger:
            result = audit(PROGRAMS[program](), MACHINES[machine], on_segment=logger.on_segment,
                           simulation=full_sim)
            logger.close(result.summary)
        return read_log(path)[1]
    def key(message):
        return message[0], message[2]
    pieced = sorted(log(tmp_path / "pieced.mcap"), key=key)
    whole()
    full = sorted(log(tmp_path / "whole.mcap"), key=key)
    assert len(pieced) == len(full)
    for (topic_a, _, t_a, m_a), (topic_b, _, t_b, m_b) in zip(pieced, full):
        assert (topic_a, t_a) == (topic_b, t_b)
        if isinstance(m_b, dict) and "energy_j" in m_b and isinstance(m_b["energy_j"], float):
            assert m_a["energy_j"] == pytest.approx(m_b["energy_j"], rel=SUM_REL, abs=1e-9)
            assert m_a["position_mm"] == m_b["position_mm"]
