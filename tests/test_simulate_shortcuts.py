"""The audit's simulation shortcuts against the full simulation they replace (the oracle:
``SimulationOptions(share_versions=False, standing_closed_form=False, cruise_closed_form=False)``,
every axis of both versions simulated sample by sample):

- ``share_versions``: an axis that follows the same reference in both versions from states that
  agree to round-off (``energy.simulate.states_agree``) is simulated once and accounted to both.
  Every figure is the full simulation's to round-off (the same bits until the versions part).
- ``standing_closed_form``: an axis that stands through a long segment gets the stand-still's
  closed form once settled. Its figures are the sampled ones to the round-off of multiplying the
  settled step's energy instead of summing it (1e-11 of the segment's energies, as for a dwell).
- ``cruise_closed_form``: an axis that cruises (constant speed, current and voltage) through a
  long stretch gets the settled step repeated once the loop has settled on the cruise, its angle
  the reference's less the settled error: the same round-off.
"""

from __future__ import annotations

import contextlib
import json
import math

import numpy as np
import pytest

from energy import simulate
from energy.pipeline import SimulationOptions, audit
from energy.simulate import (AxisState, states_agree, simulate_axis, simulate_axis_batch,
                             simulate_runs_in_pieces, standing_of, standing_trajectory)
from gcode import Source
from planner import trajectory
from simulate_refs import (DT, dc_axis, dc_reference, pmsm_axis, pmsm_reference,
                           assert_tables_close, summary_items)

FULL = SimulationOptions(share_versions=False, standing_closed_form=False,
                         cruise_closed_form=False)
SHARED = SimulationOptions(standing_closed_form=False, cruise_closed_form=False)
CLOSED = SimulationOptions(share_versions=False, cruise_closed_form=False)
CRUISE = SimulationOptions(share_versions=False, standing_closed_form=False)
#: the shortcuts' figures against the full simulation's: relative (as a dwell's closed form,
#: ``tests/test_simulate_standstill.py``), and absolute for the figures that are differences of
#: large terms (a feed's shaft or static-friction work, ~1e-5 J from sums of ~10 J: measured
#: 3e-12 J apart), as for a segment in pieces (``tests/test_simulate_pieces.py``)
REL = 1e-11
ABS_J = 1e-9
ENERGIES = ("input_energy_j", "input_energy_noregen_j", "copper_loss_j", "friction_loss_j",
            "static_work_j", "mech_work_j", "kinetic_change_j", "magnetic_change_j")
EXACT = ("saturated_s", "final_error_mm", "max_error_mm", "peak_current_a", "peak_voltage_v",
         "duration_s", "samples")
ARRAYS = ("t_s", "position_mm", "speed_mm_s", "current_a", "voltage_v", "power_w", "energy_j",
          "current_d_a", "voltage_d_v")


def _move(axis, X_rad: float, T_s: float, theta0: float = 0.0):
    """A quintic move of ``X_rad`` in ``T_s`` from ``theta0`` (DC or PMSM by the axis)."""
    if axis.motor.kind == "dc":
        return dc_reference(axis, X_rad, T_s, theta0=theta0)
    ref = pmsm_reference(axis, X_rad, T_s)
    ref.theta_rad = ref.theta_rad + theta0
    ref.position_mm = ref.position_mm + theta0 * axis.mm_per_rev / (2 * math.pi)
    return ref


def _axis(kind: str):
    if kind == "dc":
        axis = dc_axis("z", B=1e-4, static=0.02, gravity=0.1)
    else:
        axis = pmsm_axis("z", static=0.05, gravity=0.5)
    return axis, _move(axis, 20.0, 0.3)


def _assert_close(got, ref, rel=1e-11, extreme_abs=1e-12):
    """``got`` is ``ref`` to round-off: energies to ``rel`` of the largest, extremes and sample
    grid the same (the extremes to 1e-11 relative or 1e-12 mm, A, V: a move after a closed-form
    stand-still or a shared segment starts from the other state to round-off), arrays to
    round-off."""
    scale = max(abs(ref.input_energy_j), ref.input_energy_noregen_j, ref.copper_loss_j, 1e-12)
    for name in ENERGIES:
        assert getattr(got, name) == pytest.approx(getattr(ref, name), rel=0,
                                                   abs=rel * scale), name
    for name in EXACT:
        assert getattr(got, name) == pytest.approx(getattr(ref, name), rel=1e-11,
                                                   abs=extreme_abs), name
    for name in ARRAYS:
        a, b = getattr(got, name), getattr(ref, name)
        if b is None:
            assert a is None, name
            continue
        assert a.shape == b.shape, name
        # round-off of the array's own size, or of its units (1e-11 mm, mm/s, A, V, W, J: an axis
        # stuck in static friction creeps at ~1e-12 mm/s, by round-off of its position error)
        assert np.allclose(a, b, rtol=1e-10, atol=max(1e-11, rel * float(np.abs(b).max()))), name


@contextlib.contextmanager
def _sampled_calls():
    """The number of samples of each ``simulate._simulate_sampled`` call made in the block (what
    a shortcut left to the sampled simulation)."""
    calls = []
    real = simulate._simulate_sampled

    def counting(axis_, run, st, **kw):
        calls.append(sum(r.samples for r in run))
        return real(axis_, run, st, **kw)
    simulate._simulate_sampled = counting
    try:
        yield calls
    finally:
        simulate._simulate_sampled = real


def test_standing_of_recognises_a_standing_reference_only():
    axis, move = _axis("pmsm")
    n = simulate.STANDING_MIN_STEPS + 10
    still = standing_trajectory(axis, 12.5, n + 1, DT, 0.3)
    found = standing_of(still, DT)
    assert found is not None and found.n_steps == n and found.pmsm
    # the stand-still's own samples feed the simulator the same bits as the reference
    for name in ("theta_rad", "omega_rad_s", "current_a", "voltage_v", "current_d_a",
                 "voltage_d_v"):
        assert getattr(found.sampled(), name).tobytes() == getattr(still, name).tobytes(), name
    assert standing_of(standing_trajectory(axis, 12.5, simulate.STANDING_MIN_STEPS, DT), DT) is None
    assert standing_of(move, DT) is None                    # it moves
    crept = standing_trajectory(axis, 12.5, n + 1, DT)
    crept.theta_rad = crept.theta_rad.copy()
    crept.theta_rad[-1] = np.nextafter(crept.theta_rad[-1], 1.0)
    assert standing_of(crept, DT) is None                   # one ulp of motion is motion
    signed = standing_trajectory(axis, 12.5, n + 1, DT)
    signed.omega_rad_s = -signed.omega_rad_s                # -0.0: other bits, not the same input
    assert standing_of(signed, DT) is None


@pytest.mark.parametrize("kind", ["dc", "pmsm"])
def test_a_standing_reference_in_closed_form_is_the_sampled_simulation(kind):
    """Move, stand (arriving unsettled), stand again (arriving settled), move: in one batch, with
    and without the closed form."""
    axis, move = _axis(kind)
    end = float(move.position_mm[-1])
    hold = float(move.current_a[-1])
    stand = standing_trajectory(axis, end, 30_001, DT, hold)
    stand2 = standing_trajectory(axis, end, 9_001, DT, hold)
    back = _move(axis, -20.0, 0.3, float(move.theta_rad[-1]))
    refs = [move, stand, stand2, back]
    sampled, st_s = simulate_axis_batch(axis, refs, dt_s=DT)
    with _sampled_calls() as calls:
        closed, st_c = simulate_axis_batch(axis, refs, dt_s=DT, standing_closed_form=True)
    assert sum(calls) < sum(r.samples for r in refs) - 15_000     # the settled parts not sampled
    for got, ref in zip(closed, sampled):
        _assert_close(got, ref)
    for name in simulate._STATE_FIELDS:
        assert getattr(st_c, name) == pytest.approx(getattr(st_s, name), rel=1e-11, abs=1e-12)


def _trapezoid(axis, X_rad: float, V: float, A: float, theta0: float = 0.0):
    """A trapezoidal move (speed V rad/s, acceleration A rad/s²) with its exact speed and
    acceleration, through the planner's inverse dynamics: its cruise holds speed, current and
    voltage to the bit, as a conventional feed's does."""
    from planner.inverse_dynamics import axis_trajectory
    t1, tf = V / A, X_rad / V + V / A
    t = np.arange(int(math.ceil(tf / DT)) + 1) * DT
    th = np.where(t < t1, 0.5 * A * t**2, np.where(
        t < tf - t1, 0.5 * A * t1**2 + V * (t - t1), X_rad - 0.5 * A * np.maximum(tf - t, 0.0)**2))
    w = np.where(t < t1, A * t, np.where(t < tf - t1, V, np.maximum(A * (tf - t), 0.0)))
    a = np.where(t < t1, A, np.where(t < tf - t1, 0.0, np.where(t < tf, -A, 0.0)))
    return axis_trajectory(axis, DT, th + theta0, w, a)


def test_cruise_of_finds_the_constant_stretch_only():
    axis, move = _axis("pmsm")
    ref = _trapezoid(axis, 60.0, 20.0, 200.0, 5.0)
    a, b = simulate.cruise_of(ref)
    assert a == pytest.approx(0.1 / DT, abs=2) and b == pytest.approx(3.0 / DT, abs=2)
    assert simulate.cruise_of(move) is None                     # a quintic never cruises
    still = simulate.cruise_of(standing_trajectory(axis, 1.0, 30_000, DT))   # a stand-still is one
    assert still == (0, 29_999)
    bent = _trapezoid(axis, 60.0, 20.0, 200.0)
    bent.theta_rad = bent.theta_rad.copy()
    bent.theta_rad[b // 2:] += 1e-6                             # the angle jumps: no cruise
    assert simulate.cruise_of(bent) is None


@pytest.mark.parametrize("kind", ["dc", "pmsm"])
def test_a_cruise_in_closed_form_is_the_sampled_simulation(kind):
    """A long trapezoid (arriving from a move's transient), then another from its end (its cruise
    entered from the decelerated state), in one batch: with and without the closed form."""
    axis, move = _axis(kind)
    end = float(move.theta_rad[-1])
    feed = _trapezoid(axis, 150.0, 20.0, 200.0, end)
    back = _trapezoid(axis, -100.0, -15.0, 300.0, float(feed.theta_rad[-1]))
    refs = [move, feed, back]
    sampled, st_s = simulate_axis_batch(axis, refs, dt_s=DT)
    with _sampled_calls() as calls:
        closed, st_c = simulate_axis_batch(axis, refs, dt_s=DT, cruise_closed_form=True)
    assert sum(calls) < sum(r.samples for r in refs) / 2          # the settled cruises not sampled
    for got, ref in zip(closed, sampled):
        # a cruise's energies are ~50k steps summed against a mean step multiplied: measured up
        # to 6e-12 of the segment's input energy apart (the shaft work of a regenerating move);
        # where the axis comes to rest, static friction holds it within a few 1e-12 mm of either
        # end point
        _assert_close(got, ref, rel=1e-11, extreme_abs=1e-11)
    for name in simulate._STATE_FIELDS:
        assert getattr(st_c, name) == pytest.approx(getattr(st_s, name), rel=1e-11, abs=1e-11), name


def test_a_crawl_that_does_not_settle_is_sampled_after_its_tries_and_remembered():
    """vmc-yaskawa-sgmsh's X crawling at 0.143 mm/s (the 58-minute ``G1 X500 Y300 F10``'s speed:
    static friction, the loop never settles on the cruise to CRUISE_SETTLED_TOL), 8 s twice in
    one batch, then once more in a batch of its own: the first crawl is probed in CRUISE_TRIES
    chunks and sampled to its end in one call, the others (their inputs remembered in
    ``unsettled``) sampled whole in their batch's call; the figures the full simulation's."""
    from planner import load_machine
    machine = load_machine("vmc-yaskawa-sgmsh")
    assert machine.sample_time_s == DT
    axis = machine.axes["x"]
    speed = 0.143 / axis.mm_per_rev * 2.0 * math.pi                        # rad/s
    crawl = _trapezoid(axis, 8.0 * speed, speed, 100.0 * speed, 60.0)
    again = _trapezoid(axis, 8.0 * speed, speed, 100.0 * speed, float(crawl.theta_rad[-1]))
    full, st_f = simulate_axis_batch(axis, [crawl, again], dt_s=DT)
    full_3, st_f3 = simulate_axis_batch(axis, [again], st_f, dt_s=DT)
    unsettled: set = set()
    with _sampled_calls() as calls:
        got, st_g = simulate_axis_batch(axis, [crawl, again], dt_s=DT,
                                        cruise_closed_form=True, unsettled=unsettled)
        got_3, st_g3 = simulate_axis_batch(axis, [again], st_g, dt_s=DT,
                                           cruise_closed_form=True, unsettled=unsettled)
    a, b = simulate.cruise_of(crawl)
    probed = simulate.CRUISE_TRIES * simulate.CRUISE_CHUNK
    assert calls == ([a + 1] + [simulate.CRUISE_CHUNK + 1] * simulate.CRUISE_TRIES
                     + [crawl.samples - a - probed, again.samples, again.samples])
    assert len(unsettled) == 1
    for got_, ref in zip(got + got_3, full + full_3):
        _assert_close(got_, ref, rel=1e-11, extreme_abs=1e-11)
    for name in simulate._STATE_FIELDS:
        assert getattr(st_g3, name) == pytest.approx(getattr(st_f3, name), rel=1e-12,
                                                     abs=1e-12), name


@pytest.mark.parametrize("kind", ["dc", "pmsm"])
def test_a_stand_through_short_segments_in_closed_form_is_the_sampled_simulation(kind):
    """A move, then eighty short references holding the axis where it ended (the axis a contour
    leaves standing, segment by segment), then a move back: the run of stand-stills sampled
    until the loop has settled, the rest in closed form on each one's grid."""
    axis, move = _axis(kind)
    end = float(move.position_mm[-1])
    hold = float(move.current_a[-1])
    stands = [standing_trajectory(axis, end, 700, DT, hold) for _ in range(80)]
    back = _move(axis, -20.0, 0.3, float(move.theta_rad[-1]))
    refs = [move, *stands, back]
    sampled, st_s = simulate_axis_batch(axis, refs, dt_s=DT)
    with _sampled_calls() as calls:
        closed, st_c = simulate_axis_batch(axis, refs, dt_s=DT, cruise_closed_form=True)
    assert sum(calls) < sum(r.samples for r in refs) / 2          # the settled stands not sampled
    for got, ref in zip(closed, sampled):
        _assert_close(got, ref, extreme_abs=1e-11)
    for name in simulate._STATE_FIELDS:
        assert getattr(st_c, name) == pytest.approx(getattr(st_s, name), rel=1e-11, abs=1e-11), name


def test_states_agree_to_round_off_only():
    a = AxisState(current_a=0.1, theta_rad=2.0, integrator_v=0.3)
    assert states_agree(a, a.copy()) and states_agree(None, None)
    assert not states_agree(a, None)
    b = a.copy()
    b.integrator_v = np.nextafter(0.3, 1.0)          # the ulp a PI integrator keeps
    assert states_agree(a, b)
    b.theta_rad = 2.0 + 1e-9                          # a nanoradian is a state of its own
    assert not states_agree(a, b)
    e = a.copy()
    e.rng = np.random.default_rng(0)
    assert not states_agree(e, e)                     # noise: each version draws its own


@pytest.mark.parametrize("kind", ["dc", "pmsm"])
def test_runs_in_pieces_share_an_axis_once_the_states_agree(kind, monkeypatch):
    """Two runs of one long reference, the second from the state a different move left: shared
    from the first piece whose start states agree, the result the unshared one's: the same bits
    before, round-off after (the other version's integrator had an ulp more or less)."""
    axis, move = _axis(kind)
    monkeypatch.setattr(trajectory, "PIECE_STEPS", 2000)
    feed = _move(axis, 60.0, 3.0, float(move.theta_rad[-1]))
    _, st_a = simulate_axis(axis, move, dt_s=DT)
    _, st_b = simulate_axis(axis, _move(axis, 20.0, 0.5), dt_s=DT)
    assert not states_agree(st_a, st_b)
    axes = {"z": axis}
    runs = [({"z": feed}, {"z": st_a}, None), ({"z": feed}, {"z": st_b}, None)]
    plain = simulate_runs_in_pieces(axes, runs, dt_s=DT)
    calls = []
    real = simulate.simulate_axis_batch

    def counting(*args, **kw):
        calls.append(1)
        return real(*args, **kw)
    monkeypatch.setattr(simulate, "simulate_axis_batch", counting)
    shared = simulate_runs_in_pieces(axes, runs, dt_s=DT, share=True)
    pieces = math.ceil((feed.samples - 1) / 2000)
    assert pieces < len(calls) < 2 * pieces                 # joined after a few pieces
    for (sims_p, states_p), (sims_s, states_s) in zip(plain, shared):
        _assert_close(sims_s["z"], sims_p["z"], rel=1e-13)
        assert states_agree(states_s["z"], states_p["z"])
    # the first run is simulated as without sharing: its bits
    for name in ENERGIES + EXACT:
        assert getattr(shared[0][0]["z"], name) == getattr(plain[0][0]["z"], name), name


def _program(feed_s: float) -> Source:
    """A replanned traverse, then a long X feed (Y and Z stand through it), a dwell, an arc, a
    replanned traverse back: the versions differ after each traverse until the feed's transient
    dies out."""
    length = 5.0 * feed_s
    text = ("G21 G90 G94\nG0 Z5\nG0 X0 Y0\nG0 X20 Y15\nG1 Z-1 F200\n"
            f"G1 X{20 + length:.3f} F300\nG4 P0.8\nG2 X{20 + length:.3f} Y35 I0 J10 F250\n"
            "G0 Z5\nG0 X0 Y0\nG1 X30 Y40 F900\nG1 X30 Y20 F600\nM2\n")
    return Source.from_text(text, f"shortcuts{feed_s:g}.ngc")


def _log(program, machine, options):
    seen = {}

    def on_segment(version, ps, t0, sims, piece=False):
        if not piece:
            seen[(version, ps.index)] = (t0, {a: s.copy() for a, s in sims.items()})
    result = audit(program, machine, simulation=options, on_segment=on_segment)
    return result, seen


@pytest.mark.parametrize("machine, feed_s", [("thesis-dc", 12.0), ("thesis-pmsm-lab", 4.0)])
def test_an_audit_with_the_shortcuts_is_the_full_simulation(machine, feed_s, monkeypatch):
    """Every figure of the summary and the segment table, and every segment both versions hand
    the MCAP log and the plots: the full simulation's to round-off, with either shortcut and
    both; the original version's figures its bits with sharing alone."""
    monkeypatch.setattr(trajectory, "PIECE_STEPS", 1 << 14)      # the feed comes in pieces
    full, full_log = _log(_program(feed_s), machine, FULL)
    assert full.summary["replanned_rapids"] >= 1
    Ts = full.machine.sample_time_s
    assert any(rec.duration_original_s > trajectory.PIECE_STEPS * Ts for rec in full.segments)
    for options in (SHARED, CLOSED, CRUISE, SimulationOptions()):
        got, got_log = _log(_program(feed_s), machine, options)
        a = summary_items(got.summary)
        b = summary_items(full.summary)
        assert a.keys() == b.keys()
        for key, value in b.items():
            if isinstance(value, float):
                assert a[key] == pytest.approx(value, rel=REL, abs=ABS_J), (options, key)
            else:
                assert a[key] == value, (options, key)
        assert_tables_close(got.segment_table, full.segment_table, rtol=REL, atol=ABS_J)
        # both versions reach the log and the plots, segment by segment
        assert got_log.keys() == full_log.keys()
        assert {v for v, _ in got_log} == {"original", "replanned"}
        for key, (t0, sims) in full_log.items():
            t1, sims_got = got_log[key]
            assert t1 == pytest.approx(t0, rel=1e-15) and sims_got.keys() == sims.keys()
            for name, sim in sims.items():
                if options is SHARED and key[0] == "original":      # simulated as before
                    for field in ENERGIES + EXACT:
                        assert getattr(sims_got[name], field) == getattr(sim, field), field
                else:
                    _assert_close(sims_got[name], sim, REL)
        assert len(got.top_rapids) == len(full.top_rapids)


def test_with_current_noise_each_version_draws_its_own(monkeypatch):
    """Noise: nothing is shared (a shared state would hand one version's noise generator to the
    other) and nothing is in closed form: the audit is the full simulation's to the bit."""
    from energy.simulate import CurrentNoise
    monkeypatch.setattr(trajectory, "PIECE_STEPS", 1 << 14)
    noise = CurrentNoise(0.01, seed=5)

    def program():    # a first feed in a batch of its own: the versions' states agree at its start
        return Source.from_text("G21 G90 G94\nG1 X10 F200\nG0 Z5\nG0 X40 Y25\nG1 Z-1 F200\n"
                                "G1 X60 F300\nM2\n", "noisy.ngc")
    got = audit(program(), "thesis-dc", simulation=SimulationOptions(noise=noise)).summary
    full = audit(program(), "thesis-dc", simulation=SimulationOptions(
        noise=noise, share_versions=False, standing_closed_form=False,
        cruise_closed_form=False)).summary
    assert full["replanned_rapids"] == 1
    assert json.dumps(got, default=str) == json.dumps(full, default=str)
