"""Machine TOML: presets load, validation names field/value/range, round trip, the CLI listing."""

from __future__ import annotations

import dataclasses
import math
import re

import pytest

import planner
from planner.errors import MachineError
from planner.machine_file import load_machine, loads_machine, machine_to_toml, preset_path

MINIMAL = """
[axes.x]
mm_per_rev = 5.0
[axes.x.motor]
kind = "dc"
R_ohm = 0.8
L_h = 0.42e-3
lambda_v_s_rad = 0.095
J_kg_m2 = 1.4e-4
I_max_a = 8.0
V_max_v = 24.0
"""


def test_thesis_dc_matches_table_5_2():
    m = planner.load_machine(planner.DEFAULT_MACHINE)
    assert planner.DEFAULT_MACHINE == "thesis-dc" and m.name == "thesis-dc"
    assert set(m.axes) == {"x", "y", "z"}
    assert m.g00_mode == "independent" and m.sample_time_s == 1e-4
    for axis in m.axes.values():
        mot = axis.motor
        assert (mot.kind, mot.R_ohm, mot.L_h, mot.lambda_v_s_rad, mot.J_kg_m2, mot.I_max_a, mot.V_max_v) == \
            ("dc", 0.8, 0.42e-3, 0.095, 1.4e-4, 8.0, 24.0)
        assert axis.mm_per_rev == 5.0
        assert (axis.current_bw_hz, axis.speed_bw_hz, axis.position_bw_hz) == (350.0, 35.0, 3.5)
    assert m.axes["z"].gravity_torque_n_m == 0.15 and m.axes["x"].gravity_torque_n_m == 0.0
    assert "14e-4" in m.description and "1.4e-4" in m.description
    assert m.standby_power_w > 0 and m.tool_change_time_s > 0


def test_every_preset_number_has_a_source_comment():
    text = preset_path("thesis-dc").read_text()
    # the x axis is the reference copy (y and z say "as x"): every numeric line there has a comment
    block = text.split("[axes.x]")[1].split("[axes.y]")[0]
    numeric = [l for l in block.splitlines() if re.match(r"^\s*\w+\s*=\s*[-0-9]", l)]
    assert len(numeric) >= 14 and all("#" in l for l in numeric)
    top = text.split("[axes.x]")[0]
    for key in ("sample_time_s", "standby_power_w", "spindle_power_w", "tool_change_time_s"):
        assert re.search(rf"^{key} = .*#", top, re.M) or re.search(rf"#.*\n{key} =", top), key


def test_presets_cite_the_thesis_by_title_not_by_a_path_users_do_not_have():
    from planner.machine_file import list_presets
    for name, _ in list_presets():
        text = preset_path(name).read_text()
        assert not re.search(r"(^|[\s\"'(])/(work|home|root|tmp)/|seed/", text), name
        if name.startswith("thesis-"):
            assert "Performance of multi-drive systems" in text, name


def test_list_presets_has_thesis_dc_with_description():
    presets = dict(planner.list_presets())
    assert "thesis-dc" in presets and "M642TE" in presets["thesis-dc"]


def test_every_shipped_preset_loads():
    for name, _ in planner.list_presets():
        m = planner.load_machine(name)
        assert m.axes and m.source == name


def test_round_trip_every_preset():
    for name, _ in planner.list_presets():
        m = planner.load_machine(name)
        back = loads_machine(machine_to_toml(m), name="other", source=name)
        assert back == m


def test_load_from_path_and_defaults(tmp_path):
    p = tmp_path / "mill.toml"
    p.write_text(MINIMAL)
    m = planner.load_machine(str(p))
    assert m.name == "mill" and m.source == str(p)
    ax = m.axes["x"]
    assert ax.motor.B_n_m_s_rad == 0.0 and ax.current_bw_hz == 350.0 and ax.rapid_mm_min is None
    assert m.g00_mode == "independent" and m.clearance_mm is None


def _error(text: str) -> MachineError:
    with pytest.raises(MachineError) as info:
        loads_machine(text, source="bad.toml")
    return info.value


@pytest.mark.parametrize("replace, field, words", [
    ("R_ohm = 0.8", "axes.x.motor.R_ohm", ["-1.0", "> 0"]),
    ("I_max_a = 8.0", "axes.x.motor.I_max_a", ["'eight'", "> 0"]),
    ("kind = \"dc\"", "axes.x.motor.kind", ["'stepper'", "pmsm"]),
    ("mm_per_rev = 5.0", "axes.x.mm_per_rev", ["0.0", "> 0"]),
])
def test_bad_field_names_field_value_and_range(replace, field, words):
    bad = {"R_ohm = 0.8": "R_ohm = -1.0", "I_max_a = 8.0": 'I_max_a = "eight"',
           "kind = \"dc\"": 'kind = "stepper"', "mm_per_rev = 5.0": "mm_per_rev = 0.0"}[replace]
    err = _error(MINIMAL.replace(replace, bad))
    assert err.field == field
    text = str(err)
    assert text.startswith("bad.toml: " + field)
    for w in words:
        assert w in text


def test_unknown_keys_rejected():
    err = _error(MINIMAL.replace("R_ohm = 0.8", "R_ohm = 0.8\nR_ohms = 0.8"))
    assert err.field == "axes.x.motor.R_ohms" and "unknown key" in str(err) and "R_ohm" in str(err)
    err = _error("sample_tme_s = 1e-4\n" + MINIMAL)
    assert err.field == "sample_tme_s"
    err = _error(MINIMAL.replace("[axes.x]", "[axes.q]").replace("[axes.x.motor]", "[axes.q.motor]"))
    assert err.field == "axes.q"


def test_machine_level_ranges():
    assert _error('g00_mode = "dogleg"\n' + MINIMAL).field == "g00_mode"
    assert _error("sample_time_s = 0.0\n" + MINIMAL).field == "sample_time_s"
    assert _error("standby_power_w = -5\n" + MINIMAL).field == "standby_power_w"
    assert _error("").field == "axes"
    assert _error(MINIMAL.replace("V_max_v = 24.0", "")).field == "axes.x.motor.V_max_v"
    # gravity beyond the peak torque λ·I_max = 0.76 N·m cannot be held
    err = _error(MINIMAL.replace("mm_per_rev = 5.0", "mm_per_rev = 5.0\ngravity_torque_n_m = 1.0"))
    assert err.field == "axes.x.gravity_torque_n_m" and "0.76" in str(err)
    assert _error(MINIMAL.replace("mm_per_rev = 5.0", "mm_per_rev = 5.0\ntravel_mm = [10, 0]")
                  ).field == "axes.x.travel_mm"


def test_pmsm_motor_loads_and_validates():
    text = MINIMAL.replace("""kind = "dc"
R_ohm = 0.8
L_h = 0.42e-3
lambda_v_s_rad = 0.095
J_kg_m2 = 1.4e-4
I_max_a = 8.0
V_max_v = 24.0""", """kind = "pmsm"
R_ohm = 0.7
L_h = 43e-3
lambda_v_s_rad = 0.356
poles = 6
J_kg_m2 = 4.3e-3
I_max_a = 5.0
V_dc_v = 250.0
id_min_a = -2.5""")
    m = loads_machine(text)
    mot = m.axes["x"].motor
    assert mot.kind == "pmsm" and mot.poles == 6 and mot.id_min == -2.5
    assert math.isclose(mot.V_max_v, 250 / math.sqrt(3))
    assert _error(text.replace("poles = 6", "poles = 5")).field == "axes.x.motor.poles"
    assert _error(text.replace("id_min_a = -2.5", "id_min_a = -9.0")).field == "axes.x.motor.id_min_a"
    assert _error(text.replace("V_dc_v = 250.0", "V_max_v = 250.0")).field == "axes.x.motor.V_max_v"
    assert loads_machine(machine_to_toml(m)) == dataclasses.replace(m, source="<string>")


def test_missing_preset_lists_the_presets():
    with pytest.raises(MachineError, match="thesis-dc"):
        planner.load_machine("no-such-machine")


def _machines_cli(argv):
    """Run ``offcut machines ...`` through its own sub-parser (independent of the other commands)."""
    import argparse
    from energy.cli import machines
    parser = argparse.ArgumentParser(prog="offcut")
    machines.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def test_cli_lists_and_shows(capsys, tmp_path):
    assert _machines_cli(["machines"]) == 0
    assert "thesis-dc" in capsys.readouterr().out
    assert _machines_cli(["machines", "show", "thesis-dc"]) == 0
    shown = capsys.readouterr().out
    assert "Table 5.2" in shown            # the file itself, sources included
    assert loads_machine(shown, name="thesis-dc", source="thesis-dc") == planner.load_machine("thesis-dc")
    assert _machines_cli(["machines", "show", "thesis-dc", "--resolved"]) == 0
    resolved = capsys.readouterr().out
    assert loads_machine(resolved, name="thesis-dc", source="thesis-dc") == planner.load_machine("thesis-dc")
    bad = tmp_path / "bad.toml"
    bad.write_text(MINIMAL.replace("R_ohm = 0.8", "R_ohm = 0"))
    with pytest.raises(MachineError, match="axes.x.motor.R_ohm"):   # offcut's main prints it, exit 2
        _machines_cli(["machines", "show", str(bad)])


def test_a_shown_preset_saved_as_a_file_is_named_by_the_file(capsys, tmp_path):
    """``machines show PRESET > my_mill.toml``, edited: the copy is named my_mill (its file), not
    labelled as the preset; --resolved the same; the name line is there, as a comment, to read;
    a machine file shown is printed as it is, its own name kept."""
    for preset in ("thesis-dc", "vmc-yaskawa-sgmsh-4axis"):      # the latter has base = "..."
        for extra in ([], ["--resolved"]):
            assert _machines_cli(["machines", "show", preset, *extra]) == 0
            shown = capsys.readouterr().out
            assert f'# name = "{preset}"' in shown
            assert not re.search(r"^name\s*=", shown, re.M)
            copy = tmp_path / "my_mill.toml"
            copy.write_text(shown)
            machine = planner.load_machine(copy)
            assert machine.name == "my_mill"
            assert dataclasses.replace(machine, name=preset, source=preset) == \
                dataclasses.replace(planner.load_machine(preset), source=preset)
    named = tmp_path / "shop.toml"
    named.write_text('base = "thesis-dc"\nname = "shop mill 2"\n')
    assert _machines_cli(["machines", "show", str(named)]) == 0
    assert capsys.readouterr().out == named.read_text()
    assert planner.load_machine(named).name == "shop mill 2"


def test_controller_table_defaults_and_presets():
    # no [controller] table: LinuxCNC's planner with the executable G00
    text = machine_to_toml(planner.load_machine("thesis-dc"))
    bare = re.sub(r"\[controller\]\n(?:[^\[\n][^\n]*\n)*", "", text)
    assert "[controller]" not in bare
    c = loads_machine(bare).controller
    assert (c.kind, c.g00_reference, c.blend_tolerance_mm) == ("linuxcnc", "executable", 0.0)
    # thesis-dc reproduces the thesis: exact stop and the (5.8) G00; every other preset blends
    for name, _ in planner.list_presets():
        c = planner.load_machine(name).controller
        if name == "thesis-dc":
            assert (c.kind, c.g00_reference) == ("exact-stop", "thesis")
        else:
            assert (c.kind, c.g00_reference) == ("linuxcnc", "executable")


@pytest.mark.parametrize("line, field, words", [
    ('kind = "fanuc"', "controller.kind", '"linuxcnc" or "exact-stop" or "grbl"'),
    ("junction_deviation_mm = 0", "controller.junction_deviation_mm", "> 0"),
    ("max_linear_velocity_mm_s = 0", "controller.max_linear_velocity_mm_s", "> 0"),
    ("max_linear_accel_mm_s2 = -5", "controller.max_linear_accel_mm_s2", "> 0"),
    ("jerk_mm_s3 = 0", "controller.jerk_mm_s3", "> 0"),
    ("blend_tolerance_mm = -0.01", "controller.blend_tolerance_mm", ">= 0"),
    ("lookahead_segments = 0", "controller.lookahead_segments", "[1, 10000]"),
    ("lookahead_segments = 2.5", "controller.lookahead_segments", "integer"),
    ('g00_reference = "nominal"', "controller.g00_reference", '"executable" or "thesis"'),
    ("blend = true", "controller.blend", "accepted here"),
])
def test_controller_fields_validated(line, field, words):
    text = machine_to_toml(planner.load_machine("thesis-dc"))
    text = text.replace("[controller]\n", f"[controller]\n{line}\n", 1)
    # a key given twice is a TOML error, not ours: drop the default line of the same key
    key = line.split(" =")[0]
    text = re.sub(rf"(\[controller\]\n{re.escape(line)}\n(?:.*\n)*?){key} = [^\n]*\n", r"\1", text)
    with pytest.raises(MachineError) as exc:
        loads_machine(text)
    assert field in str(exc.value) and words in str(exc.value)


def test_executable_g00_follows_the_voltage_at_full_current():
    from planner.conventional import axis_limits
    m = planner.load_machine("thesis-dc")
    ax = m.axes["x"]
    mo = ax.motor
    ex = axis_limits(ax, "executable")
    th = axis_limits(ax, "thesis")
    # DC: v = R·I_max + λ·ω at the end of the acceleration must not exceed V_max (thesis 5.9)
    assert mo.R_ohm * mo.I_max_a + mo.lambda_v_s_rad * ex.speed_rad_s == pytest.approx(mo.V_max_v)
    assert mo.R_ohm * mo.I_max_a + mo.lambda_v_s_rad * th.speed_rad_s > mo.V_max_v
    assert ex.accel_rad_s2 == pytest.approx(th.accel_rad_s2)
    # configured limits only lower it
    slow = dataclasses.replace(ax, rapid_mm_min=600.0, accel_mm_s2=1e6)
    lim = axis_limits(slow, "executable")
    assert lim.speed_mm_s == pytest.approx(10.0) and lim.accel_mm_s2 == pytest.approx(ex.accel_mm_s2)


def test_preset_comments_cite_sources_by_title_not_by_a_path_on_someones_machine():
    """A preset's sources are for every user: a title and section, never a file path of the
    machine it was written on."""
    import re
    from pathlib import Path
    import planner
    folder = Path(planner.__file__).parent / "presets"
    presets = sorted(folder.glob("*.toml"))
    assert presets
    path = re.compile(r"(?<![\w.:/])(?:/(?:home|work|tmp|usr|mnt|opt|root|Users|var)/|[A-Z]:\\)")
    for p in presets:
        for n, line in enumerate(p.read_text().splitlines(), 1):
            assert not path.search(line), f"{p.name}:{n}: {line}"


@pytest.mark.parametrize("typed, says", [
    ("vmc_yaskawa_sgmsh", "did you mean vmc-yaskawa-sgmsh?"),
    ("lathe", "did you mean lathe-yaskawa-sgmsh?"),
    ("grbl", '[controller] kind = "grbl"'),
])
def test_a_mistyped_machine_name_gets_the_preset_it_is_closest_to(typed, says):
    with pytest.raises(MachineError, match="no preset or file named") as err:
        load_machine(typed)
    assert says in str(err.value)
    with pytest.raises(MachineError) as err:
        load_machine("foo")
    assert "did you mean" not in str(err.value)
