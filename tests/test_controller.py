"""The controller model without LinuxCNC: closed-form cases, limits, continuity, streaming.

References: closed-form trapezoids (thesis 5.2), the blend geometry of LinuxCNC's
``blendComputeParameters`` written out for a 90° corner, and exact-stop profiles of
:mod:`planner.conventional`. The comparison with LinuxCNC's own planner is
``tests/test_controller_linuxcnc.py``.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import gcode
import planner
from gcode.motion import Arc, Feed, Rapid
from gcode.source import Source
from planner.controller import _Lookahead, conventional_stream
from planner.conventional import segment_trajectories

HERE = Path(__file__).resolve().parent
M = planner.load_machine(str(HERE / "linuxcnc_programs" / "lcnc-50.toml"))
V, A = 50.0, 500.0


def program(text: str):
    return gcode.interpret(Source.from_text(text, name="t.ngc"), dialect="linuxcnc")


def stream(text: str, machine=M):
    return list(conventional_stream(machine, program(text)))


def total(items) -> float:
    return sum(d for _, d, _, _, _ in items)


def path(items, axes="xyz"):
    pos = [np.vstack([tr[a].position_mm for a in axes]) for _, _, tr, _, _ in items if tr]
    return np.hstack([p[:, 1:] if k else p for k, p in enumerate(pos)])


def trapezoid(L, v, a):
    return L / v + v / a if L >= v * v / a else 2 * math.sqrt(L / a)


def test_last_move_blends_into_nothing_at_half_acceleration():
    # LinuxCNC: a G64 move with nothing after it keeps half acceleration (harness README)
    items = stream("G21 G90 G64\nG1 X40 F1800\nM2\n")
    assert total(items) == pytest.approx(trapezoid(40.0, 30.0, A / 2), abs=2e-3)


def test_collinear_moves_run_as_one():
    # tangent moves pass at speed at full acceleration; only the last (10 mm, nothing to blend
    # into) has half: 0 -> 30 mm/s at 500 mm/s² (0.9 mm), 30 -> 0 at 250 mm/s² (1.8 mm)
    four = total(stream("G21 G90 G64\nG1 X10 F1800\nG1 X20\nG1 X30\nG1 X40\nM2\n"))
    assert four == pytest.approx(30 / A + (40 - 0.9 - 1.8) / 30 + 30 / (A / 2), abs=2e-3)


def test_exact_stop_modes_and_transitions_stop():
    items = stream("G21 G90 G61\nG1 X20 F1800\nG1 Y20\nG64\nG1 X0\nG0 Y0\nM2\n")
    moves = [(s, r0, r1) for s, d, _, r0, r1 in items if isinstance(s, (Feed, Rapid))]
    assert moves[0][2] and moves[1][2]            # G61: rest at both corners
    assert moves[2][2] and moves[3][1]            # G1 -> G0: rest
    # G61 corners at 0.9 a (LinuxCNC's tangent-kink ratio), full a at the G1 -> G0 stop
    g61 = total(stream("G21 G90 G61\nG1 X20 F1800\nG1 Y20\nG0 X0\nM2\n"))
    assert g61 > 2 * trapezoid(20.0, 30.0, 0.9 * A)


def test_g61_passes_tangent_junctions_and_g61_1_stops_at_them():
    # LinuxCNC's tpSetupTangent: a junction whose one-cycle kink takes less than 10 % of the axes'
    # acceleration (5 % next to an arc) is tangent, in exact path (G61) as in G64; exact stop
    # (G61.1) stops at every block (measured live: tests/linuxcnc_programs/g61_tangent.ngc)
    chain = "G1 X20 F1800\nG3 X20 Y20 I0 J10\nG1 X0 Y20\nG1 X-20 Y20\nM2\n"
    for mode, stops in (("G61", False), ("G61.1", True)):
        items = stream(f"G21 G90 G17 {mode}\n" + chain)
        ends = [r1 for s, _, _, _, r1 in items if s.kind in ("feed", "arc")]
        assert ends[:-1] == [stops] * 3 and ends[-1], mode
    # at 30 mm/s a line-line kink passes below 0.1·500/(30/0.001 + 500) = 1.6 mrad, not above
    for dy, stops in ((0.02, False), (0.06, True)):
        items = stream(f"G21 G90 G61\nG1 X20 F1800\nG1 X40 Y{dy}\nM2\n")
        assert [r1 for s, _, _, _, r1 in items if s.kind == "feed"][0] is stops, dy


def test_offset_changes_stop_the_motion():
    # LinuxCNC's task runs SET_G5X_OFFSET, SET_G92_OFFSET and USE_TOOL_LENGTH_OFFSET only once
    # the motion before them has finished (emctaskmain.cc, measured live: offsets.ngc)
    for word in ("G92 X0", "G55", "G43 H0", "G10 L2 P1 X1"):
        items = stream(f"G21 G90 G64 G54\nG1 X20 F1800\n{word}\nG1 X40 Y5\nM2\n")
        first = next(item for item in items if isinstance(item[0], Feed))
        assert first[4], word
    items = stream("G21 G90 G64 G54\nG1 X20 F1800\nG10 L2 P2 X1\nG1 X40 Y5\nM2\n")
    assert not next(item for item in items if isinstance(item[0], Feed))[4]   # (not in effect)


def test_micrometre_moves_take_a_servo_cycle_each():
    # tcClampVelocityByLength: every piece takes at least one 1 ms cycle, 1.02 after a tangent
    # junction, so 200 collinear 0.5 µm moves at F100 take 200 · 1.02 ms, not 0.1 mm / 1.67 mm/s
    text = "G21 G90 G64\nG1 F100\n" + "".join(f"G1 X{0.0005 * (k + 1):.4f}\n" for k in range(200))
    assert total(stream(text + "M2\n")) == pytest.approx(200 * 1.02e-3, rel=0.02)


def test_corner_blend_within_tolerance_and_normal_acceleration():
    fine = dataclasses.replace(M, sample_time_s=1e-4)
    for p_mm in (0.01, 0.1):
        items = stream(f"G21 G90 G64 P{p_mm}\nG1 X30 F2400\nG1 Y30\nM2\n", fine)
        xy = path(items, "xy")
        corner = np.array([[30.0], [0.0]])
        d = np.linalg.norm(xy - corner, axis=0).min()
        # the blend arc passes the corner at h = R (1/sin θ − 1) <= P (θ = 45°)
        # the nearest sample is up to half a sample step (40 mm/s · Ts / 2) from the arc's apex
        assert 0.5 * p_mm < d <= p_mm + (40.0 * fine.sample_time_s / 2) ** 2 / (2 * p_mm)
    # blend radius: v²/R <= a_n = √(1 − 0.25)·a, and the arc's speed is √(a_n·R)
    items = stream("G21 G90 G64\nG1 X30 F2400\nG1 Y30\nM2\n")
    speeds = np.hypot(*[np.concatenate([tr[a].speed_mm_s for _, _, tr, _, _ in items if tr])
                        for a in "xy"])
    assert speeds.max() <= 40.0 + 1e-9


def test_axis_limits_hold_on_random_zigzags():
    rng = np.random.default_rng(3)
    for _ in range(5):
        pts = rng.uniform(-30, 30, size=(12, 3))
        text = "G21 G90 G64\nG1 F3000\n" + "".join(
            f"G1 X{x:.3f} Y{y:.3f} Z{z:.3f}\n" for x, y, z in pts) + "M2\n"
        items = stream(text)
        for _, _, trajs, _, _ in items:
            for name, tr in trajs.items():
                assert np.abs(tr.speed_mm_s).max() <= V * (1 + 1e-9)
                acc = tr.alpha_rad_s2 / M.axes[name].rad_per_mm
                assert np.abs(acc).max() <= A * (1 + 1e-9)


def test_segments_join_sample_to_sample():
    text = "G21 G90 G64 P0.05\nG0 Z5\nG0 X20 Y10\nG1 Z-1 F600\nG1 X30 F1500\n" \
           "G2 X40 Y20 I0 J10\nG1 X40 Y30\nG3 X30 Y40 I-10 J0\nG4 P0.5\nG1 X0\nM2\n"
    items = stream(text)
    last = None
    for seg, d, trajs, _, _ in items:
        if not trajs:
            continue
        n = {tr.samples for tr in trajs.values()}
        assert len(n) == 1 and (n.pop() - 1) * M.sample_time_s == pytest.approx(d)
        if last is not None:
            for name, tr in trajs.items():
                assert tr.position_mm[0] == pytest.approx(last[name], abs=1e-9)
        last = {name: tr.position_mm[-1] for name, tr in trajs.items()}
    assert last["x"] == pytest.approx(0.0) and last["y"] == pytest.approx(40.0)


def test_naive_cam_merge_with_q():
    # points within Q of the line run as one line; without Q they blend (and slow) at each kink
    wiggle = "".join(f"G1 X{k} Y{0.002 * (k % 2):.3f}\n" for k in range(1, 41))
    merged = total(stream("G21 G90 G64 P0.01 Q0.005\nG1 F2400\n" + wiggle + "M2\n"))
    single = total(stream("G21 G90 G64\nG1 X40 Y0 F2400\nM2\n"))
    assert merged == pytest.approx(single, abs=5e-3)


def test_exact_stop_kind_is_the_per_segment_profile():
    ex = dataclasses.replace(M, controller=dataclasses.replace(M.controller, kind="exact-stop"))
    text = "G21 G90\nG0 X10 Y5\nG1 X20 F900\nG2 X30 Y15 I0 J10\nM2\n"
    for (seg, d, trajs, r0, r1) in conventional_stream(ex, program(text)):
        d2, t2 = segment_trajectories(ex, seg)
        assert d == d2 and r0 and r1
        for name in trajs:
            np.testing.assert_array_equal(trajs[name].position_mm, t2[name].position_mm)


def test_stream_memory_is_flat():
    planner_ = _Lookahead(M)

    def long_program():
        yield from program("G21 G90 G64\nG1 F3000\n" + "".join(
            f"G1 X{10 * (k % 2)} Y{0.5 * k}\n" for k in range(4000)) + "M2\n")
    peak = 0
    for seg in long_program():
        for _ in planner_.feed(seg):
            pass
        peak = max(peak, len(planner_.prims) + len(planner_.planned) + len(planner_.order))
    list(planner_.finish())
    assert peak <= 8 * M.controller.lookahead_segments


def test_replan_keeps_blended_rapids_and_replans_rest_to_rest_ones():
    from planner.replan import ReplanOptions, replan
    text = "G21 G90 G64\nG0 Z10\nG1 Z5 F600\nG0 Z10\nG0 X40 Y30\nG0 X60 Y45\nG0 Z5\nG1 Z2 F600\n" \
           "G0 Z10\nG1 X61 F600\nG0 X0 Y0\nG1 Z0 F600\nM2\n"
    out = list(replan(M, list(program(text)), options=ReplanOptions(plan=False,
                                                                                   clearance_mm=10)))
    traverses = [p for p in out if p.rapid_class == "traverse"]
    assert traverses
    blended = [p for p in traverses if "blended" in p.reason]
    alone = [p for p in traverses if "blended" not in p.reason]
    assert blended and not any(p.eligible for p in blended)
    assert alone and all(p.eligible for p in alone)


def test_grbl_junction_deviation_corner():
    # grbl 1.1: a 90° corner is passed at v = √(a·δ·sin(θ/2)/(1 − sin(θ/2))), θ = 90° between
    # the reversed first direction and the second; no corner rounding, no half acceleration
    grbl = dataclasses.replace(M, controller=dataclasses.replace(
        M.controller, kind="grbl", junction_deviation_mm=0.02))
    items = stream("G21 G90\nG1 X30 F2400\nG1 Y30\nM2\n", grbl)
    # the junction vector (−1, 1)/√2 allows 500·√2 mm/s²
    s = math.sqrt(0.5)
    vj = math.sqrt(A * math.sqrt(2) * 0.02 * s / (1 - s))
    v = 40.0
    leg = (v / A) + (30 - v * v / (2 * A) - (v * v - vj * vj) / (2 * A)) / v + (v - vj) / A
    assert total(items) == pytest.approx(2 * leg, abs=2e-3)
    xy = path(items, "xy")
    # through the vertex itself (the nearest sample within half a step at the junction speed)
    assert np.linalg.norm(xy - np.array([[30.0], [0.0]]), axis=0).min() <= vj * M.sample_time_s / 2 + 1e-9
    # G0 blends with G1 in grbl (no stop at the transition)
    items = stream("G21 G90\nG0 X30\nG1 Y30 F2400\nM2\n", grbl)
    rapid = [it for it in items if isinstance(it[0], Rapid)][0]
    assert not rapid[4]


# --- a parabolic blend against LinuxCNC's servo-cycle stepping ----------------------------------

def _trapezoid_cycle(s, v, L, a, v_cap, dt):
    """One servo cycle of a move as LinuxCNC 2.9 steps it, ending at rest
    (``tpCalculateTrapezoidalAccel`` with ``findTrapezoidalDesiredVel``, then
    ``tcUpdateDistFromAccel``): ``(s, v, on its final deceleration)`` after the cycle."""
    dx = L - s
    half = 0.5 * a * dt
    disc = a * (2.0 * dx - v * dt) + half * half
    desired = -half + (math.sqrt(disc) if disc > half * half else 0.0)
    acc = min(max((min(desired, v_cap) - v) / dt, -a), a)
    v_next = v + acc * dt
    if v_next < 0.0:
        v_next = 0.0
        s = L if dx < v * dt else s
    else:
        s = min(s + 0.5 * (v_next + v) * dt, L)
    return s, v_next, abs(desired - v_next) < 1e-8 and acc < 0.0


def _linuxcnc_parabolic(first, second, dt=1e-3):
    """Path lengths ``(s1, s2)`` of two moves in a parabolic blend at each servo cycle, as
    LinuxCNC 2.9's ``tpRunCycle`` runs them: the first from rest to rest; once it is on its final
    deceleration below its blend speed (``tcIsBlending``, latched) the second is stepped in the same
    cycle from rest (``tpUpdateBlend``: its rising target is not what its trapezoid reads), then on
    alone. ``first``/``second``: (length mm, acceleration mm/s², speed cap mm/s[, blend speed])."""
    (L1, a1, cap1, vb1), (L2, a2, cap2) = first, second
    s1 = v1 = s2 = v2 = 0.0
    blending = False
    out = [(0.0, 0.0)]
    while s2 < L2 - 1e-9 or v2 > 0.0:
        if s1 < L1:
            s1, v1, final = _trapezoid_cycle(s1, v1, L1, a1, cap1, dt)
            blending |= final and v1 < vb1
            if blending:
                s2, v2, _ = _trapezoid_cycle(s2, v2, L2, a2, cap2, dt)
        else:
            s2, v2, _ = _trapezoid_cycle(s2, v2, L2, a2, cap2, dt)
        out.append((s1, s2))
        if len(out) > 10 ** 5:
            raise AssertionError("the stepped moves do not end")
    return np.array(out)


def test_parabolic_blend_overlaps_as_linuxcncs_servo_cycles(monkeypatch):
    # helix.ngc's first corner: a full circle into a helix (not in one plane, no blend arc); the
    # two pieces as offcut planned them (lengths, halved accelerations, caps, blend speed), their
    # overlap stepped cycle by cycle as LinuxCNC does, both moves' progress summed
    from planner import controller
    planned = []
    profile = controller._Lookahead._profile
    monkeypatch.setattr(controller._Lookahead, "_profile",
                        lambda self, p: planned.append(p) or profile(self, p))
    fine = dataclasses.replace(M, sample_time_s=1e-4)
    items = stream("G21 G90 G17 G64\nG0 X40 Y10\nG1 F2400\nG3 X40 Y10 I-5 J0\n"
                   "G2 X50 Y20 I0 J10 Z-2\nM2\n", fine)
    circle, helix = (p for p in planned if p.kind == "arc")
    assert circle.parabolic and not helix.parabolic
    stepped = _linuxcnc_parabolic((circle.length, circle.accel, circle.vmax, circle.blend_vel),
                                  (helix.length, helix.accel, helix.vmax))
    corner = circle.end_point()[:3]
    theirs = (circle.arc.eval(stepped[:, 0])[0][:3] + helix.arc.eval(stepped[:, 1])[0][:3]
              - corner[:, None])
    arcs = [item for item in items if isinstance(item[0], Arc)]
    ours = path(arcs)
    moving = total(arcs)
    # the same time (to a servo cycle), the same corner cut (1.6 mm), the same path (to 0.02 µm;
    # 0.010 mm when offcut started the second move within the cycle instead of at its start)
    assert moving == pytest.approx((len(stepped) - 1) * 1e-3, abs=1.5e-3)
    def cut(p):          # (the circle starts on the corner too: from a third of the way on)
        return np.linalg.norm(p[:, p.shape[1] // 3:] - corner[:, None], axis=0).min()
    assert cut(ours) == pytest.approx(cut(theirs), abs=0.002)
    assert cut(ours) > 1.5
    from scipy.spatial import cKDTree
    assert cKDTree(ours.T).query(theirs.T)[0].max() <= 0.002


def test_parabolic_overlap_keeps_the_axis_speed_limits(monkeypatch):
    # a circle into a nearly tangent line out of its plane (1.4°): parabolic, and the circle
    # still runs along Y when the line reaches its feed. LinuxCNC's overlap took Y to 52.8 mm/s
    # against its 50 mm/s limit (harness, LCNC_MDI=G64); offcut starts the line later instead
    from planner import controller
    text = "G21 G90 G17 G64\nG0 X40 Y10\nG1 F2400\nG3 X40 Y10 I-5 J0\nG1 X40 Y30 Z-0.5\nM2\n"

    def peak_y(items):
        return max(np.abs(tr["y"].speed_mm_s).max() for _, _, tr, _, _ in items if tr)
    items = stream(text)
    assert peak_y(items) <= V * (1 + 1e-9)
    corner = np.array([[40.0], [10.0], [0.0]])
    xyz = path([item for item in items if isinstance(item[0], (Arc, Feed))])
    # the corner is still cut (0.16 mm; LinuxCNC, over the limit: 0.23 mm); the circle starts on
    # the corner too, so from half way on
    assert np.linalg.norm(xyz[:, xyz.shape[1] // 2:] - corner, axis=0).min() > 0.1
    monkeypatch.setattr(controller, "_overlap_speed_cap", lambda *args: math.inf)
    uncapped = stream(text)
    assert peak_y(uncapped) == pytest.approx(52.8, abs=0.1)
    # starting the line later costs what LinuxCNC gained over the limit (it ran 2.539 s)
    assert total(uncapped) < total(items) < total(uncapped) + 0.03
