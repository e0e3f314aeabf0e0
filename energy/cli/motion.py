"""``offcut motion FILE``: print a program's canonical motion, one segment per line.

The motion is what every later stage works from (machine coordinates in mm, inch programs
converted, canned cycles and subprograms expanded), so this is the command to check how offcut
read a program. ``--json`` prints one JSON object per line (``kind``, ``line``, ``start``/``end`` as
``{"x":..,"y":..,"z":..}`` in mm, ``feed_mm_min``, and for arcs ``center``, ``plane``,
``clockwise``, ``turns``). Bad input: every error found is printed (``file:line:col: message``, the
line, a caret) and the exit status is 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gcode import GCodeError, GCodeErrors, Settings, interpret, load_tool_table
from gcode.motion import AXES, segment_dict
from energy.cli import add_dialect_option


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "motion", help="print the canonical motion of a program (one segment per line)",
        description="Interpret FILE as a controller would and print its canonical motion: rapids, "
                    "feeds, arcs, dwells, tool/spindle/coolant changes and events, in machine "
                    "coordinates (mm). Exit status 2 with every error listed on bad input.")
    p.add_argument("file", metavar="FILE", type=Path, help="NC program (G-code)")
    add_dialect_option(p)
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.add_argument("--tool-table", metavar="F", type=Path,
                   help="LinuxCNC .tbl tool table (mm) for G43 tool length offsets and the "
                        "G41/G42 cutter diameters (default: all tools have zero length, "
                        "compensation is not applied)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    settings = Settings(tools=load_tool_table(args.tool_table)) if args.tool_table else Settings()
    out = sys.stdout
    write = out.write
    errors: list[GCodeError] = []
    try:
        for seg in interpret(args.file, dialect=args.dialect, settings=settings,
                             errors="collect"):
            if seg.kind == "event" and seg.code == "dialect":
                print(f"dialect: {seg.detail}", file=sys.stderr)
                if not args.json:
                    continue
            write((json.dumps(_json_ready(segment_dict(seg))) if args.json else format_segment(seg))
                  + "\n")
    except GCodeErrors as exc:
        errors = exc.errors
    except GCodeError as exc:
        errors = [exc]
    if errors:
        out.flush()
        for e in errors:
            print(str(e), file=sys.stderr)
        print(f"offcut: {len(errors)} error{'s' if len(errors) != 1 else ''} in {args.file}",
              file=sys.stderr)
        return 2
    return 0


def _json_ready(d: dict) -> dict:
    for key, value in d.items():
        if isinstance(value, float) and value != value:  # NaN is not JSON
            d[key] = None
    return d


def _pose(p) -> str:
    text = f"X{p[0]:.4f} Y{p[1]:.4f} Z{p[2]:.4f}"
    for name, v in zip(AXES[3:], p[3:]):
        if v:
            text += f" {name.upper()}{v:.4f}"
    return text


def format_segment(seg) -> str:
    """One readable line for a segment (mm, mm/min, s)."""
    kind = seg.kind
    head = f"{seg.line:>6}  {kind:<11}"
    if kind == "rapid":
        return f"{head} {_pose(seg.end)}" + ("" if seg.origin == "g0" else f"  ({seg.origin})")
    if kind == "feed":
        extra = "" if seg.origin == "g1" else f"  ({seg.origin})"
        return f"{head} {_pose(seg.end)}  F{seg.feed_mm_min:.4g}{extra}"
    if kind == "arc":
        turns = f" P{seg.turns}" if seg.turns != 1 else ""
        return (f"{head} {_pose(seg.end)}  centre {_pose(seg.center)}  "
                f"{'cw' if seg.clockwise else 'ccw'} {seg.plane}{turns}  F{seg.feed_mm_min:.4g}")
    if kind == "dwell":
        return f"{head} {seg.seconds:g} s"
    if kind == "tool_change":
        return f"{head} T{seg.tool}"
    if kind == "spindle":
        return f"{head} {seg.direction} S{seg.speed_rpm:g}"
    if kind == "coolant":
        return f"{head} mist {'on' if seg.mist else 'off'}, flood {'on' if seg.flood else 'off'}"
    if kind == "feed_rate":
        return f"{head} F{seg.feed_mm_min:g} mm/min"
    if kind == "event":
        return f"{head} {seg.code} {seg.detail}".rstrip()
    if kind == "program_end":
        return f"{head} {seg.code}"
    return f"{head} {segment_dict(seg)}"
