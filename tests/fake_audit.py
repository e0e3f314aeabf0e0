"""A small hand-made ``AuditResult``-shaped object for the report and CLI tests.

It follows the shape ``energy.pipeline.audit`` returns (``energy.pipeline.AuditResult``):
``summary`` dict, long ``accounts`` DataFrame (one row per version, segment, axis), ``segments``
records and ``top_rapids`` as ``(PlannedSegment, {version: {axis: SimulatedAxis}})``. The simulated
arrays are closed-form profiles (a trapezoid for the original G00, a smoother OE-like profile for the
replanned move), so the numbers are known exactly.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from energy.accounts import AXIS_VALUES, AccountsBuilder, summarize
from gcode.motion import Feed, Rapid
from planner.plan import PlannedSegment, RapidPlan
from planner.trajectory import AxisTrajectory

DT = 1e-3
MACHINE = SimpleNamespace(name="thesis-dc", description="fake machine for the report tests",
                          standby_power_w=200.0, spindle_power_w=500.0)
AXES = ("x", "y", "z")


def _traj(t, pos):
    speed = np.gradient(pos, t)
    z = np.zeros_like(t)
    return AxisTrajectory(t_s=t, theta_rad=pos, omega_rad_s=speed, alpha_rad_s2=z, current_a=z,
                          voltage_v=z, position_mm=pos, speed_mm_s=speed)


def _sim(t, pos, gain):
    speed = np.gradient(pos, t)
    current = np.gradient(speed, t) * gain
    voltage = 2.0 * current + 0.1 * speed
    power = voltage * current
    energy = np.concatenate([[0.0], np.cumsum(power[1:] * np.diff(t))])
    return SimpleNamespace(t_s=t, position_mm=pos, speed_mm_s=speed, current_a=current,
                           voltage_v=voltage, power_w=power, energy_j=energy)


def _profiles(start, end, duration_o, duration_r):
    """Original: a symmetric trapezoid (G00-like); replanned: a quintic smoothstep (OE-like)."""
    to = np.arange(0.0, duration_o + DT / 2, DT)
    tr = np.arange(0.0, duration_r + DT / 2, DT)
    u = np.clip(to / duration_o, 0, 1)
    ta = 0.25                      # trapezoid: a quarter of the time accelerating
    vp = 1.0 / (1.0 - ta)
    frac = np.where(u < ta, 0.5 * vp / ta * u ** 2,
                    np.where(u < 1 - ta, 0.5 * vp * ta + vp * (u - ta),
                             1.0 - 0.5 * vp / ta * (1 - u) ** 2))
    orig = start + (end - start) * frac
    w = np.clip(tr / duration_r, 0, 1)
    rep = start + (end - start) * (10 * w ** 3 - 15 * w ** 4 + 6 * w ** 5)
    return to, orig, tr, rep


def make_result(n_rapids: int = 12, n_feeds: int = 30, with_evil_text: bool = True):
    """A fake audit of a program with ``n_rapids`` replanned traverses among ``n_feeds`` feeds."""
    builder = AccountsBuilder()
    t0 = {"original": 0.0, "replanned": 0.0}
    segments, tops = [], []
    pose = [0.0] * 6
    line = 1
    index = 0
    rng = np.random.default_rng(7)
    for k in range(n_rapids + n_feeds):
        is_rapid = k % 3 == 0 and sum(s.kind == "rapid" for s in segments) < n_rapids
        end = list(pose)
        end[0] += float(rng.uniform(-40, 40))
        end[1] += float(rng.uniform(-40, 40))
        start_t, end_t = tuple(pose), tuple(end)
        tool = 1 if k < (n_rapids + n_feeds) // 2 else 2
        if is_rapid:
            seg = Rapid(start=start_t, end=end_t, line=line)
            dur_o = 0.2 + 0.01 * k
            dur_r = dur_o
            rclass, eligible = "traverse", k % 6 == 0 or k < 30
            reason = "" if eligible else "traverse below clearance Z=2.000 < 5.000 mm"
            code = "" if eligible else "below_clearance"
        else:
            seg = Feed(start=start_t, end=end_t, feed_mm_min=600.0, line=line)
            dur_o = dur_r = 1.0 + 0.05 * k
            rclass, eligible, reason, code = None, False, "", ""
        conv, planned_trajs, sims = {}, {}, {"original": {}, "replanned": {}}
        for i, ax in enumerate(AXES):
            to, po, tr, pr = _profiles(start_t[i], end_t[i], dur_o, dur_r)
            conv[ax] = _traj(to, po)
            planned_trajs[ax] = _traj(tr, pr)
            sims["original"][ax] = _sim(to, po, 1.0 + i * 0.1)
            sims["replanned"][ax] = _sim(tr, pr, 1.0 + i * 0.1) if eligible else sims["original"][ax]
        plan = None
        if eligible:
            roles = {"x": "OT", "y": "OE", "z": "still"}
            plan = RapidPlan(start_mm=dict(zip(AXES, start_t)), end_mm=dict(zip(AXES, end_t)),
                             duration_s=dur_r, roles=roles, trajectories=planned_trajs,
                             copper_loss_j={a: 1.0 for a in AXES}, conventional_duration_s=dur_o)
        ps = PlannedSegment(index=index, segment=seg, conventional=conv, duration_s=dur_o,
                            tool=tool, rapid_class=rclass, eligible=eligible, reason=reason,
                            plan=plan, reason_code=code, reason_values=(2.0, 5.0) if code else (None, None))
        for version in ("original", "replanned"):
            for i, ax in enumerate(AXES):
                base = 5.0 + k + i
                e = base if version == "original" or not eligible else base * 0.7
                values = {name: 0.0 for name in AXIS_VALUES}
                values.update(duration_s=dur_o if version == "original" else dur_r,
                              input_energy_j=e, input_energy_noregen_j=e * 1.1,
                              copper_loss_j=e * 0.8, mech_work_j=e * 0.2,
                              peak_current_a=3.0 + i, peak_voltage_v=12.0,
                              final_error_mm=1e-4, max_error_mm=2e-4)
                builder.add(version=version, segment=index, axis=ax, line=line, kind=seg.kind,
                            tool=tool, rapid_class=rclass, replanned=bool(eligible),
                            reason=reason, spindle_on=k > 0, t0_s=t0[version], values=values,
                            reason_code=code)
            t0[version] += dur_o if version == "original" else dur_r
        segments.append(SimpleNamespace(index=index, line=line, kind=seg.kind, tool=tool,
                                        rapid_class=rclass, eligible=eligible, reason=reason,
                                        roles=plan.roles if plan else {},
                                        duration_original_s=dur_o, duration_replanned_s=dur_r))
        if eligible:
            tops.append((ps, sims))
        pose = end
        line += 1
        index += 1
    accounts = builder.frame()
    tops = tops[:10]
    summary = summarize(accounts, MACHINE, file="fake.nc")
    if with_evil_text:
        evil = "<script>alert('x')</script> & \"quoted\""
        summary["not_replanned"][evil] = 1
        summary["not_replanned_groups"].append({"code": evil, "count": 1, "text": evil})
    path = "<evil>&\"name\".nc" if with_evil_text else "fake.nc"
    summary["file"] = path
    return SimpleNamespace(path=path, machine=MACHINE,
                           dialect="linuxcnc", segments=segments, accounts=accounts,
                           summary=summary, top_rapids=tops)


