"""Machine descriptions in TOML: load (a preset name or a path), validate, list presets, write back.

The TOML layout mirrors :mod:`planner.machine`::

    name = "my-mill"                  # optional; defaults to the preset/file stem
    description = "..."
    sample_time_s = 1e-4
    g00_mode = "independent"          # or "linear"
    standby_power_w = 150.0
    [controller]                      # optional: Controller fields (planner.machine.Controller)
    kind = "linuxcnc"                 # the default, or "exact-stop", "grbl"
    max_linear_velocity_mm_s = 50.0
    [axes.x]                          # Axis fields (name comes from the table key)
    mm_per_rev = 5.0
    [axes.x.motor]
    kind = "dc"                       # DCMotor fields, or kind = "pmsm" and PMSMMotor fields
    R_ohm = 0.8
    [tools.1]                         # optional: the machine's tool list, for the stock model
    diameter_mm = 6.0                 # (MachineTool fields)
    corner_radius_mm = 0.5

Every bad field raises :class:`planner.errors.MachineError` naming the field (``axes.z.motor.R_ohm``),
the value and the accepted range; unknown keys too (a typo must not silently fall back to a default).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from pathlib import Path
from typing import Any, Callable

from planner.errors import MachineError, UnknownMachineError
from planner.machine import (CONTROLLER_KINDS, G00_REFERENCES, Axis, Controller, DCMotor, Machine,
                             MachineTool, PMSMMotor)

PRESETS_DIR = Path(__file__).resolve().parent / "presets"
DEFAULT_MACHINE = "thesis-dc"
AXIS_NAMES = ("x", "y", "z", "a", "b", "c")
G00_MODES = ("independent", "linear")


# --- field rules: (check, "accepted range" text) -------------------------------------------------

def _positive(v: float) -> bool:
    return v > 0.0


def _non_negative(v: float) -> bool:
    return v >= 0.0


def _any(v: float) -> bool:
    return True


_REAL = "a number"
_POS = "a number > 0"
_NONNEG = "a number >= 0"

#: field -> (kind, check, accepted-range text, required)
_DC_FIELDS: dict[str, tuple[str, Callable, str, bool]] = {
    "R_ohm": ("real", _positive, _POS, True),
    "L_h": ("real", _positive, _POS, True),
    "lambda_v_s_rad": ("real", _positive, _POS, True),
    "J_kg_m2": ("real", _positive, _POS, True),
    "B_n_m_s_rad": ("real", _non_negative, _NONNEG, False),
    "I_max_a": ("real", _positive, _POS, True),
    "V_max_v": ("real", _positive, _POS, True),
}
_PMSM_FIELDS: dict[str, tuple[str, Callable, str, bool]] = {
    "R_ohm": ("real", _positive, _POS, True),
    "L_h": ("real", _positive, _POS, True),
    "lambda_v_s_rad": ("real", _positive, _POS, True),
    "poles": ("int", lambda v: v >= 2 and v % 2 == 0, "an even integer >= 2", True),
    "J_kg_m2": ("real", _positive, _POS, True),
    "B_n_m_s_rad": ("real", _non_negative, _NONNEG, False),
    "I_max_a": ("real", _positive, _POS, True),
    "V_dc_v": ("real", _positive, _POS, True),
    "id_min_a": ("real", lambda v: v <= 0.0, "a number <= 0 (and >= -I_max_a)", False),
    "constraints": ("str", lambda v: v in ("polygon", "circle"), '"polygon" or "circle"', False),
    "field_weakening": ("bool", _any, "true or false", False),
    "max_speed_rpm": ("real", _positive, _POS + " (the motor's maximum speed, rpm)", False),
}
_AXIS_FIELDS: dict[str, tuple[str, Callable, str, bool]] = {
    "mm_per_rev": ("real", _positive, _POS + " (mm, or deg for a rotary axis, per motor revolution)", True),
    "load_inertia_kg_m2": ("real", _non_negative, _NONNEG, False),
    "static_torque_n_m": ("real", _non_negative, _NONNEG, False),
    "gravity_torque_n_m": ("real", _any, _REAL, False),
    "current_bw_hz": ("real", _positive, _POS, False),
    "speed_bw_hz": ("real", _positive, _POS, False),
    "position_bw_hz": ("real", _positive, _POS, False),
    "rapid_mm_min": ("real", _positive, _POS + " (omit it to use the motor's limit)", False),
    "accel_mm_s2": ("real", _positive, _POS + " (omit it to use the motor's limit)", False),
    "travel_mm": ("range", _any, "[low, high] with low < high", False),
}
def _choices(options: tuple) -> str:
    return " or ".join(f'"{o}"' for o in options)


_CONTROLLER_FIELDS: dict[str, tuple[str, Callable, str, bool]] = {
    "kind": ("str", lambda v: v in CONTROLLER_KINDS, _choices(CONTROLLER_KINDS), False),
    "max_linear_velocity_mm_s": ("real", _positive, _POS + " (omit it: only the axes limit)", False),
    "max_linear_accel_mm_s2": ("real", _positive, _POS + " (omit it: only the axes limit)", False),
    "jerk_mm_s3": ("real", _positive, _POS + " (omit it: trapezoidal profiles)", False),
    "blend_tolerance_mm": ("real", _non_negative, _NONNEG + " (0: G64 without tolerance)", False),
    "lookahead_segments": ("int", lambda v: 1 <= v <= 10_000, "an integer in [1, 10000]", False),
    "junction_deviation_mm": ("real", _positive, _POS + " (grbl's $11)", False),
    "g00_reference": ("str", lambda v: v in G00_REFERENCES, _choices(G00_REFERENCES), False),
}
_MACHINE_FIELDS: dict[str, tuple[str, Callable, str, bool]] = {
    "name": ("str", lambda v: bool(v.strip()), "a non-empty string", False),
    "description": ("str", _any, "a string", False),
    "sample_time_s": ("real", lambda v: 0.0 < v <= 0.01, "a number in (0, 0.01] s", False),
    "g00_mode": ("str", lambda v: v in G00_MODES, '"independent" or "linear"', False),
    "standby_power_w": ("real", _non_negative, _NONNEG, False),
    "spindle_power_w": ("real", _non_negative, _NONNEG, False),
    "tool_change_time_s": ("real", _non_negative, _NONNEG, False),
    "clearance_mm": ("real", _any, _REAL + " (omit it to take it from the program)", False),
    "max_spindle_rpm": ("real", _positive, _POS + " rpm (omit it: 6000 or --max-spindle-rpm)", False),
}


def _convert(kind: str, value: Any, field: str, accepted: str, source: str) -> Any:
    def bad() -> MachineError:
        return MachineError(f"{value!r} is not valid; expected {accepted}", field=field, source=source)
    if kind == "real":
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise bad()
        return float(value)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad()
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise bad()
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise bad()
        return value
    if kind == "range":
        if (not isinstance(value, list) or len(value) != 2
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)
                or not value[0] < value[1]):
            raise bad()
        return (float(value[0]), float(value[1]))
    raise AssertionError(kind)


_TOOL_FIELDS: dict[str, tuple[str, Callable, str, bool]] = {
    "diameter_mm": ("real", _positive, _POS, True),
    "corner_radius_mm": ("real", _non_negative, _NONNEG + " (at most half the diameter)", False),
    "flute_length_mm": ("real", _positive, _POS, False),
}


def _build_tools(table: Any, source: str) -> "dict[int, MachineTool]":
    """The ``[tools.N]`` tables: tool number -> :class:`MachineTool`."""
    if not isinstance(table, dict):
        raise MachineError(f"expected a table of [tools.N] tables, got {table!r}", field="tools",
                           source=source)
    tools = {}
    for key, body in table.items():
        if not (isinstance(key, str) and key.isdigit()):
            raise MachineError("a tool number (an integer >= 0) is expected here",
                               field=f"tools.{key}", source=source)
        values = _read_table(body, _TOOL_FIELDS, f"tools.{key}.", source)
        if values.get("corner_radius_mm", 0.0) > 0.5 * values["diameter_mm"]:
            raise MachineError(f"{values['corner_radius_mm']!r} is out of range; expected at most "
                               f"half the diameter", field=f"tools.{key}.corner_radius_mm",
                               source=source)
        tools[int(key)] = MachineTool(**values)
    return dict(sorted(tools.items()))


def _read_table(table: Any, rules: dict, prefix: str, source: str, *, skip: tuple = ()) -> dict:
    """Check one TOML table against ``rules``: unknown keys, missing required keys, types, ranges."""
    where = prefix.rstrip(".") or "(top level)"
    if not isinstance(table, dict):
        raise MachineError(f"expected a table, got {table!r}", field=where, source=source)
    out: dict = {}
    for key, value in table.items():
        if key in skip:
            continue
        if key not in rules:
            accepted = ", ".join(sorted(list(rules) + list(skip)))
            raise MachineError(f"unknown key (accepted here: {accepted})", field=prefix + key,
                               source=source)
        kind, check, accepted, _ = rules[key]
        converted = _convert(kind, value, prefix + key, accepted, source)
        if not check(converted):
            raise MachineError(f"{value!r} is out of range; expected {accepted}", field=prefix + key,
                               source=source)
        out[key] = converted
    for key, (_, _, accepted, required) in rules.items():
        if required and key not in out:
            raise MachineError(f"missing (expected {accepted})", field=prefix + key, source=source)
    return out


def _build_motor(table: Any, prefix: str, source: str) -> "DCMotor | PMSMMotor":
    if not isinstance(table, dict):
        raise MachineError("missing motor table", field=prefix.rstrip("."), source=source)
    kind = table.get("kind")
    if kind == "dc":
        values = _read_table(table, _DC_FIELDS, prefix, source, skip=("kind",))
        values.setdefault("B_n_m_s_rad", 0.0)
        return DCMotor(**values)
    if kind == "pmsm":
        values = _read_table(table, _PMSM_FIELDS, prefix, source, skip=("kind",))
        values.setdefault("B_n_m_s_rad", 0.0)
        if "id_min_a" in values and values["id_min_a"] < -values["I_max_a"]:
            raise MachineError(f"{values['id_min_a']!r} is out of range; expected a number in "
                               f"[-I_max_a, 0] = [{-values['I_max_a']}, 0]",
                               field=prefix + "id_min_a", source=source)
        return PMSMMotor(**values)
    raise MachineError(f"{kind!r} is not valid; expected \"dc\" or \"pmsm\"", field=prefix + "kind",
                       source=source)


def _peak_torque_n_m(motor: "DCMotor | PMSMMotor") -> float:
    if motor.kind == "pmsm":
        return 1.5 * motor.pole_pairs * motor.lambda_v_s_rad * motor.I_max_a
    return motor.lambda_v_s_rad * motor.I_max_a


def _build_axis(name: str, table: Any, source: str) -> Axis:
    prefix = f"axes.{name}."
    if name not in AXIS_NAMES:
        raise MachineError(f"unknown axis (accepted: {', '.join(AXIS_NAMES)})", field=f"axes.{name}",
                           source=source)
    if not isinstance(table, dict):
        raise MachineError(f"expected a table, got {table!r}", field=f"axes.{name}", source=source)
    if "motor" not in table:
        raise MachineError("missing motor table ([axes.%s.motor] with kind = \"dc\" or \"pmsm\")"
                           % name, field=prefix + "motor", source=source)
    motor = _build_motor(table["motor"], prefix + "motor.", source)
    values = _read_table(table, _AXIS_FIELDS, prefix, source, skip=("motor",))
    axis = Axis(name=name, motor=motor, **values)
    # The drive must be able to hold and move the load at all: static + gravity below peak torque.
    peak = _peak_torque_n_m(motor)
    load = axis.static_torque_n_m + abs(axis.gravity_torque_n_m)
    if load >= peak:
        field = "gravity_torque_n_m" if axis.gravity_torque_n_m else "static_torque_n_m"
        raise MachineError(f"static + |gravity| torque {load:g} N·m needs at least the motor's peak "
                           f"torque {peak:g} N·m; expected less", field=prefix + field, source=source)
    return axis


def _with_base(data: dict, source: str, seen: tuple = ()) -> dict:
    """``data`` over the preset its ``base = "NAME"`` names (tables merged key by key, so a
    machine can be a preset plus an axis; every key but the preset's ``name``); without
    ``base``, ``data`` itself."""
    if "base" not in data:
        return data
    base = data["base"]
    if not isinstance(base, str) or not preset_path(base).exists():
        names = ", ".join(n for n, _ in list_presets())
        raise MachineError(f"{base!r} is not a preset; expected one of {names}", field="base",
                           source=source)
    if base in seen:
        raise MachineError(f"presets based on each other: {' -> '.join(seen + (base,))}",
                           field="base", source=source)
    with preset_path(base).open("rb") as fh:
        merged = _with_base(tomllib.load(fh), base, seen + (base,))

    def over(low: dict, high: dict) -> dict:
        out = dict(low)
        for key, value in high.items():
            out[key] = over(out[key], value) if isinstance(value, dict) and isinstance(
                out.get(key), dict) else value
        return out
    # the preset's own name is not the derived machine's: without a name of its own a file is
    # named by its stem (an audit of my_mill.toml on a preset must not read as the preset's)
    merged.pop("name", None)
    merged = over(merged, {k: v for k, v in data.items() if k != "base"})
    return merged


def machine_from_dict(data: dict, *, name: str, source: str) -> Machine:
    """Build and validate a :class:`Machine` from parsed TOML (``name`` is the fallback name;
    ``base = "PRESET"`` starts from a preset)."""
    data = _with_base(data, source)
    values = _read_table(data, _MACHINE_FIELDS, "", source, skip=("axes", "controller", "tools"))
    if "tools" in data:
        values["tools"] = _build_tools(data["tools"], source)
    if "controller" in data:
        values["controller"] = Controller(**_read_table(data["controller"], _CONTROLLER_FIELDS,
                                                        "controller.", source))
    axes_table = data.get("axes")
    if not isinstance(axes_table, dict) or not axes_table:
        raise MachineError("missing: at least one [axes.NAME] table (x, y, z, a, b, c)", field="axes",
                           source=source)
    axes = {}
    for axis_name in sorted(axes_table, key=lambda n: AXIS_NAMES.index(n) if n in AXIS_NAMES else 99):
        axes[axis_name] = _build_axis(axis_name, axes_table[axis_name], source)
    values.setdefault("name", name)
    values.setdefault("description", "")
    return Machine(axes=axes, source=source, **values)


def preset_path(name: str) -> Path:
    return PRESETS_DIR / f"{name}.toml"


def list_presets() -> "list[tuple[str, str]]":
    """``[(name, description)]`` of the presets shipped with offcut, sorted by name."""
    out = []
    for path in sorted(PRESETS_DIR.glob("*.toml")):
        try:
            with path.open("rb") as fh:
                description = str(tomllib.load(fh).get("description", ""))
        except (OSError, tomllib.TOMLDecodeError) as exc:
            description = f"(unreadable: {exc})"
        out.append((path.stem, description))
    return out


def presets_with_axis(axis: str) -> "list[str]":
    """The names of the presets that have ``axis`` (``"a"``), sorted."""
    out = []
    for path in sorted(PRESETS_DIR.glob("*.toml")):
        try:
            with path.open("rb") as fh:
                data = _with_base(tomllib.load(fh), path.stem)
        except (OSError, tomllib.TOMLDecodeError, MachineError):
            continue
        if axis in (data.get("axes") or {}):
            out.append(path.stem)
    return out


def resolve(name_or_path: "str | Path") -> "tuple[Path, str]":
    """The file a machine argument names, and the ``source`` label: a preset name (``thesis-dc``) or a
    path to a TOML file."""
    text = str(name_or_path)
    candidate = preset_path(text)
    if "/" not in text and "\\" not in text and not text.endswith(".toml") and candidate.exists():
        return candidate, text
    path = Path(text)
    if path.exists():
        return path, text
    presets = [n for n, _ in list_presets()]
    message = f"no preset or file named {text!r} (presets: {', '.join(presets)})"
    key = text.replace("_", "-").lower()
    close = (difflib.get_close_matches(key, presets, n=1, cutoff=0.6)
             or [n for n in presets if key and key in n][:1])
    if close:
        message += f"; did you mean {close[0]}?"
    if text.lower() in CONTROLLER_KINDS:
        # "--machine grbl": grbl is how a machine's controller runs the program, not a machine
        message += (f"; {text} is a controller: a machine file with base = \"PRESET\" and "
                    f"[controller] kind = \"{text.lower()}\" runs a preset's drives under it")
    raise UnknownMachineError(message, source=text)


def load_machine(name_or_path: "str | Path" = DEFAULT_MACHINE) -> Machine:
    """A validated :class:`Machine` from a preset name (``planner.list_presets()``) or a TOML path."""
    path, source = resolve(name_or_path)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise MachineError(f"not valid TOML: {exc}", source=source) from None
    return machine_from_dict(data, name=path.stem, source=source)


def loads_machine(text: str, *, name: str = "machine", source: str = "<string>") -> Machine:
    """Like :func:`load_machine` for TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MachineError(f"not valid TOML: {exc}", source=source) from None
    return machine_from_dict(data, name=name, source=source)


# --- writing ---------------------------------------------------------------------------------------

def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)          # repr round-trips exactly
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(value)


def _fields(obj: Any, skip: tuple = ()) -> "list[tuple[str, Any]]":
    return [(f.name, getattr(obj, f.name)) for f in dataclasses.fields(obj)
            if f.name not in skip and f.init and getattr(obj, f.name) is not None]


def machine_to_toml(machine: Machine) -> str:
    """TOML text that :func:`loads_machine` reads back to an equal machine (``source`` aside).
    Comments of the original file are not kept (``offcut machines show`` prints the file itself)."""
    lines = []
    for key, value in _fields(machine, skip=("axes", "source", "controller", "tools")):
        lines.append(f"{key} = {_toml_value(value)}")
    lines.append("")
    lines.append("[controller]")
    for key, value in _fields(machine.controller):
        lines.append(f"{key} = {_toml_value(value)}")
    for name, axis in machine.axes.items():
        lines.append("")
        lines.append(f"[axes.{name}]")
        for key, value in _fields(axis, skip=("name", "motor")):
            lines.append(f"{key} = {_toml_value(value)}")
        lines.append("")
        lines.append(f"[axes.{name}.motor]")
        lines.append(f"kind = {_toml_value(axis.motor.kind)}")
        for key, value in _fields(axis.motor):
            lines.append(f"{key} = {_toml_value(value)}")
    for number, tool in machine.tools.items():
        lines.append("")
        lines.append(f"[tools.{number}]")
        for key, value in _fields(tool):
            lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"
