"""A replan is kept only when it saves total energy (axis + stand-by + spindle over its duration):
the audit's figures, the annotations and ``optimize`` follow the one decision
(``energy.pipeline.plan_loss_j``)."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from energy.pipeline import audit
from planner import load_machine


@pytest.fixture(scope="module")
def thesis():
    return load_machine("thesis-dc")


def _program(tmp_path, moves, name="p.nc"):
    """A traverse at Z10 between the points ``moves`` [(x, y), ...], a plunge at each (so every
    traverse is at the program's clearance height)."""
    lines = ["G21 G90 G17", "G0 Z10"]
    for x, y in moves:
        lines += [f"G0 X{x:.3f} Y{y:.3f}", "G1 Z-1 F300", "G1 Z10 F300"]
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def _total_j(machine, rec, version):
    duration = rec.duration_original_s if version == "original" else rec.duration_replanned_s
    energy = rec.energy_original_j if version == "original" else rec.energy_replanned_j
    return energy + machine.standby_power_w * duration         # the spindle is off


def test_the_equal_diagonal_that_loses_keeps_its_g00(tmp_path, thesis):
    """``G0 X37.5 Y37.5`` from (-37.5, -37.5) on thesis-dc: the OE axis has no slack and the plan is
    slower and dearer than the G00 (0.420 s -> 0.421 s, 9.52 J -> 9.72 J before this rule)."""
    result = audit(str(_program(tmp_path, [(-37.5, -37.5), (37.5, 37.5)])), thesis, keep_top=0)
    diag = [r for r in result.segments if r.kind == "rapid" and r.rapid_class == "traverse"]
    assert len(diag) == 2
    for rec in diag:
        assert not rec.replanned and "saves no energy" in rec.reason
        assert rec.duration_replanned_s == rec.duration_original_s
        assert rec.energy_replanned_j == rec.energy_original_j
    s = result.summary
    assert s["not_replanned"].get("no_saving") == 2
    assert s["savings_pct"] == 0.0 and s["total_energy_j"]["replanned"] == s["total_energy_j"]["original"]
    assert (result.accounts.loc[result.accounts.line == 6, "reason_code"] == "no_saving").all()


coordinate = st.floats(-45.0, 45.0, allow_nan=False).map(lambda v: round(v, 3))
near_diagonal = st.tuples(coordinate, coordinate, st.floats(2.0, 40.0), st.floats(-0.08, 0.08),
                          st.sampled_from((-1.0, 1.0)), st.sampled_from((-1.0, 1.0)))


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(near_diagonal, min_size=2, max_size=2))
def test_no_accepted_plan_loses_total_energy(tmp_path_factory, thesis, moves):
    """Random diagonal and near-diagonal traverses: every plan the audit keeps costs less total
    energy than its G00, and the program as a whole never loses."""
    points = []
    for x, y, d, skew, sx, sy in moves:
        points += [(x, y), (x + sx * d, y + sy * d * (1.0 + skew))]
    path = _program(tmp_path_factory.mktemp("diag"), points)
    result = audit(str(path), thesis, keep_top=0)
    for rec in result.segments:
        if rec.replanned:
            assert _total_j(thesis, rec, "replanned") < _total_j(thesis, rec, "original"), rec
        elif rec.rapid_class is not None:
            # the same G00; only the state a plan before it left (sub-nm) differs
            assert rec.energy_replanned_j == pytest.approx(rec.energy_original_j, rel=1e-9)
    assert result.summary["savings_pct"] >= 0.0


def test_optimize_follows_the_same_decision(tmp_path, thesis):
    """The annotations and the rewrite keep the G00 the audit kept, and say why."""
    from energy.optimize import optimize
    src = _program(tmp_path, [(-37.5, -37.5), (37.5, 37.5)])
    out = tmp_path / "out.nc"
    result = optimize(src, out, thesis, mode="rewrite")
    assert not result.rewritten
    line6 = result.notes[6]
    assert "saves no energy" in line6 and "replanned" not in line6.split("kept")[0]
    code = [ln for ln in out.read_text().splitlines() if not ln.startswith("(")]
    assert sum(ln.startswith(("G1 ", "G01")) for ln in code) == 4          # only the plunges
