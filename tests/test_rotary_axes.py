"""Rotary axes in the machine: the 4th-axis preset, A rapids replanned like linear ones, and the
error for a machine without the axis naming the presets that have it.

The audits run on a few lines of the corpus 4th-axis program (its head) with A-indexing rapids
added (the corpus program itself moves A only in feeds): the PMSM solves of a preset cost seconds
per rapid, so the program has two replannable rapids.
"""

from __future__ import annotations

import pytest

from energy.pipeline import audit
from planner import load_machine
from planner.machine_file import loads_machine
from planner.errors import MachineError
from planner.rapid import plan_rapid

PRESET = "vmc-yaskawa-sgmsh-4axis"
INDEXING = "G0 Z44.9024\nG0 X40 A90\nG1 Z19.9 F50\nG1 X41 A95\nG0 Z44.9024\nG0 X0 A0\nM30\n"


def test_preset_is_the_vmc_plus_a_rotary_a_axis():
    four, three = load_machine(PRESET), load_machine("vmc-yaskawa-sgmsh")
    assert list(four.axes) == ["x", "y", "z", "a"] and four.axes["a"].rotary
    assert four.axes["a"].mm_per_rev == pytest.approx(360.0 / 90.0)   # worm 90:1
    assert all(four.axes[n] == three.axes[n] for n in "xyz")
    assert (four.standby_power_w, four.g00_mode) == (three.standby_power_w, three.g00_mode)


def test_a_rapid_is_planned_as_one_more_independent_drive():
    machine = load_machine(PRESET)
    plan = plan_rapid(machine, {"x": 0.0, "a": 0.0}, {"x": 40.0, "a": 90.0})
    assert set(r for n, r in plan.roles.items() if n in "xa") <= {"OT", "OE"}
    assert plan.roles["y"] == plan.roles["z"] == "still"
    assert plan.duration_s <= plan.conventional_duration_s + machine.sample_time_s
    a = plan.trajectories["a"]
    assert a.position_mm[-1] == pytest.approx(90.0, abs=1e-6)
    # no faster than bang-bang at peak torque on A allows (closed form, friction ignored):
    # T = (3/2)(p/2) lambda I_max, 90 deg = 22.5 motor turns, t = 2 sqrt(theta / (T / J))
    ax = machine.axes["a"]
    m = ax.motor
    torque = 1.5 * (m.poles / 2) * m.lambda_v_s_rad * m.I_max_a
    theta = 90.0 * ax.rad_per_mm
    assert plan.duration_s >= 2 * (theta / (torque / ax.J_total_kg_m2)) ** 0.5


def test_base_key_errors_are_clear():
    with pytest.raises(MachineError, match="not a preset"):
        loads_machine('base = "no-such-mill"\n')
    m = loads_machine(f'base = "{PRESET}"\nname = "mine"\nstandby_power_w = 900.0\n')
    assert m.name == "mine" and m.standby_power_w == 900.0 and "a" in m.axes


def _program(corpus, tmp_path):
    head = (corpus / "fourth_axis_projected_rotation.ngc").read_text().splitlines()[:12]
    path = tmp_path / "indexing.ngc"
    path.write_text("\n".join(head) + "\n" + INDEXING)
    return path


def test_corpus_4th_axis_program_audits_and_its_a_rapids_are_replanned(corpus, tmp_path):
    # (~10 s: two PMSM rapids, each solved for 4 axes)
    r = audit(_program(corpus, tmp_path), PRESET, keep_top=0)
    s = r.summary
    assert s["rapids"] == 6 and s["replanned_rapids"] == 2
    assert s["cycle_time_s"]["replanned"] <= s["cycle_time_s"]["original"]


def test_a_machine_without_the_axis_names_the_presets_that_have_it(corpus, tmp_path):
    with pytest.raises(MachineError) as info:
        audit(_program(corpus, tmp_path), "vmc-yaskawa-sgmsh", keep_top=0)
    err = info.value
    assert "moves axis A" in str(err) and "does not have" in str(err)
    assert (err.line, err.col) == (14, 8)            # the A word of `G0 X40 A90`
    assert PRESET in err.hint


def test_a_file_based_on_a_preset_has_its_own_name_not_the_presets(tmp_path):
    # an audit of my_mill.toml (base = a preset) read "machine vmc-yaskawa-sgmsh" in its header,
    # its JSON and a library audit's machine column, mixing it up with the preset itself
    path = tmp_path / "my_mill.toml"
    path.write_text('base = "vmc-yaskawa-sgmsh"\n[controller]\nkind = "grbl"\n')
    assert load_machine(path).name == "my_mill"
    assert loads_machine('base = "vmc-yaskawa-sgmsh"\n', name="fallback").name == "fallback"
    assert load_machine(PRESET).name == PRESET          # a preset's own name stays
