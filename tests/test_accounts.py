"""Accounts: axis_account keys and values, segment_table aggregation, summarize by hand."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from energy.accounts import AXIS_VALUES, AccountsBuilder, axis_account, segment_table, summarize
from energy.simulate import simulate_axis
from simulate_refs import DT, dc_axis, dc_reference

BRIEF_KEYS = {"duration_s", "input_energy_j", "input_energy_noregen_j", "copper_loss_j",
              "mech_work_j", "friction_loss_j", "static_work_j", "kinetic_change_j",
              "magnetic_change_j", "peak_current_a", "peak_voltage_v", "saturated_s",
              "final_error_mm"}


def test_axis_account_has_the_documented_values():
    axis = dc_axis(B=1e-4, static=0.02)
    ref = dc_reference(axis, 2 * math.pi * 4, 0.3)
    sim, _ = simulate_axis(axis, ref, dt_s=DT)
    acc = axis_account(axis, sim)
    assert BRIEF_KEYS <= set(acc) and set(acc) == set(AXIS_VALUES)
    assert acc["duration_s"] == pytest.approx(0.3)
    assert acc["peak_current_a"] == pytest.approx(abs(sim.current_a).max())
    assert acc["peak_voltage_v"] == pytest.approx(abs(sim.voltage_v).max())
    # rest to rest: no kinetic change; all the input is lost (copper, viscous, static friction)
    assert abs(acc["kinetic_change_j"]) < 1e-6 * acc["input_energy_j"]
    lost = acc["copper_loss_j"] + acc["friction_loss_j"] + acc["static_work_j"]
    assert acc["input_energy_j"] == pytest.approx(lost + acc["magnetic_change_j"], rel=1e-9)
    # the static work is T_static times the distance travelled (one direction)
    assert acc["static_work_j"] == pytest.approx(0.02 * 2 * math.pi * 4, rel=1e-3)
    assert acc["input_energy_noregen_j"] >= acc["input_energy_j"]


def _row(version, segment, axis, kind, e, t, *, tool=1, rapid_class=None, replanned=False,
         reason="", spindle=True, reason_code=""):
    values = {k: 0.0 for k in AXIS_VALUES}
    values.update(duration_s=t, input_energy_j=e, input_energy_noregen_j=e, copper_loss_j=e,
                  peak_current_a=e, final_error_mm=-e)
    return dict(version=version, segment=segment, axis=axis, line=segment + 1, kind=kind,
                tool=tool, rapid_class=rapid_class, replanned=replanned, reason=reason,
                spindle_on=spindle, t0_s=0.0, values=values, reason_code=reason_code)


def table():
    b = AccountsBuilder()
    for version, scale, t_rapid in (("original", 1.0, 0.5), ("replanned", 0.6, 0.5)):
        for ax, e in (("x", 2.0), ("y", 1.0)):
            b.add(**_row(version, 0, ax, "rapid", e * scale, t_rapid, rapid_class="traverse",
                         replanned=True, spindle=False))
            b.add(**_row(version, 1, ax, "feed", 3.0, 2.0))
            b.add(**_row(version, 2, ax, "rapid", 1.5, 0.25, rapid_class="retract",
                         reason="retract: opt-in", tool=None,
                         reason_code="retract_not_allowed"))
            b.add(**_row(version, 3, ax, "feed", 0.5, 1.0, rapid_class="fast-feed",
                         reason="fast-feed: below clearance", reason_code="below_clearance"))
    return b.frame()


def test_segment_table_sums_axes_and_takes_maxima():
    acc = table()
    assert len(acc) == 16 and list(acc.columns[:3]) == ["version", "segment", "axis"]
    seg = segment_table(acc)
    assert len(seg) == 8
    r = seg[(seg.segment == 0) & (seg.version == "original")].iloc[0]
    assert r.input_energy_j == pytest.approx(3.0)
    assert r.peak_current_a == pytest.approx(2.0)      # max over axes
    assert r.final_error_mm == pytest.approx(2.0)      # largest magnitude
    assert r.duration_s == pytest.approx(0.5)
    assert r.kind == "rapid" and r.rapid_class == "traverse"


def test_summarize_by_hand():
    machine = SimpleNamespace(name="m", standby_power_w=100.0, spindle_power_w=1000.0)
    s = summarize(table(), machine, file="p.nc")
    t = 0.5 + 2.0 + 0.25 + 1.0
    assert s["cycle_time_s"] == {"original": pytest.approx(t), "replanned": pytest.approx(t)}
    assert s["axis_energy_j"]["original"] == pytest.approx(3 + 6 + 3 + 1)
    assert s["axis_energy_j"]["replanned"] == pytest.approx(1.8 + 6 + 3 + 1)
    assert s["standby_energy_j"]["original"] == pytest.approx(100 * t)
    assert s["spindle_energy_j"]["original"] == pytest.approx(1000 * (t - 0.5))
    tot_o = 13 + 100 * t + 1000 * (t - 0.5)
    tot_r = 11.8 + 100 * t + 1000 * (t - 0.5)
    assert s["total_energy_j"]["original"] == pytest.approx(tot_o)
    assert s["savings_pct"] == pytest.approx((tot_o - tot_r) / tot_o * 100)
    assert s["axis_savings_pct"] == pytest.approx(1.2 / 13 * 100)
    assert s["total_kwh"]["original"] == pytest.approx(tot_o / 3.6e6)
    assert s["rapids"] == 3 and s["replanned_rapids"] == 1
    assert s["not_replanned"] == {"retract_not_allowed": 1, "below_clearance": 1}
    assert [g["code"] for g in s["not_replanned_groups"]] == ["below_clearance", "retract_not_allowed"]
    cats = s["energy_by_category_j"]
    # G00s only: the fast-feed G1 (segment 3) has its own category, in both versions (a
    # "Rapids (G00)" row that took in the G1s run as rapids grew under its G00 label)
    assert cats["rapids"] == {"original": pytest.approx(3 + 3), "replanned": pytest.approx(1.8 + 3)}
    assert cats["rapid_feeds"] == {"original": pytest.approx(1), "replanned": pytest.approx(1)}
    assert cats["feeds"]["original"] == pytest.approx(6)
    assert cats["arcs"]["original"] == 0.0
    assert cats["standby"] == s["standby_energy_j"]
    assert set(s["by_tool"]) == {0, 1}                                # None -> 0
    assert s["by_tool"][0]["time_s"]["original"] == pytest.approx(0.25)
    assert s["by_tool"][0]["energy_j"]["original"] == pytest.approx(3 + 100 * 0.25 + 1000 * 0.25)
    assert s["file"] == "p.nc" and s["machine"] == "m"


def test_empty_table():
    machine = SimpleNamespace(name="m", standby_power_w=100.0, spindle_power_w=0.0)
    empty = AccountsBuilder().frame()
    assert isinstance(empty, pd.DataFrame) and empty.empty
    assert segment_table(empty).empty
    s = summarize(empty, machine)
    assert s["cycle_time_s"]["original"] == 0.0 and s["savings_pct"] == 0.0


def test_not_replanned_reasons_group_by_code_with_value_ranges():
    """A summary counts one reason code once, whatever height it names, and shows the range of the
    heights; the groups the user can opt in come first, whatever their count."""
    from energy.accounts import ReasonGroups

    g = ReasonGroups()
    for z in (2.0, 5.0, 3.5) * 6:
        g.add("below_clearance", z, 10.0)
    for _ in range(40):
        g.add("single_axis")
    g.add("no_saving", 0.22)
    g.add("no_saving", 0.01)
    g.add("some_future_code")
    assert g.counts() == {"below_clearance": 18, "single_axis": 40, "no_saving": 2, "rejected": 1}
    rows = g.table()
    assert rows[0]["code"] == "below_clearance" and rows[0]["opt_in"]
    assert rows[0]["text"] == ("traverse below clearance: Z = 2.0-5.0 mm < 10.0 mm clearance, "
                               "18 rapids (lower the safe height with --clearance MM)")
    assert rows[0]["value_range"] == [2.0, 5.0] and rows[0]["limit_range"] == [10.0, 10.0]
    assert rows[1]["code"] == "single_axis"
    saving = next(r for r in rows if r["code"] == "no_saving")
    assert "0.01-0.2 J more than G00, 2 rapids" in saving["text"]


def test_segment_table_of_consecutive_rows_equals_the_grouped_one():
    """The numpy path (rows of a segment and version consecutive, as the pipeline adds them) gives
    pandas groupby's table."""
    from energy.accounts import _segment_table_grouped
    rng = np.random.default_rng(3)
    b = AccountsBuilder()
    for seg in range(40):
        for version in ("original", "replanned"):
            for ax in ("x", "y", "z"):
                r = _row(version, seg, ax, "rapid" if seg % 3 else "feed", *rng.uniform(0, 5, 2),
                         rapid_class="traverse" if seg % 3 else None, reason_code="")
                r["values"].update({k: float(rng.normal()) for k in AXIS_VALUES})
                b.add(**r)
    acc = b.frame()
    fast, grouped = segment_table(acc), _segment_table_grouped(acc)
    pd.testing.assert_frame_equal(fast, grouped, check_dtype=False)
    shuffled = acc.sample(frac=1.0, random_state=1).reset_index(drop=True)
    pd.testing.assert_frame_equal(segment_table(shuffled), grouped, check_dtype=False)
