"""gcode: NC program text -> parsed blocks -> canonical motion (and back to text).

Imports nothing else of offcut. See ``gcode.motion`` for the segments every later stage works from
and ``gcode.errors.GCodeError`` for the one error type raised for bad input.

    >>> import gcode
    >>> for seg in gcode.interpret("part.nc"):        # doctest: +SKIP
    ...     print(seg.kind, seg.line)
"""

from gcode.errors import GCodeError, GCodeErrors
from gcode.motion import (AXES, Arc, Coolant, Dwell, Event, Feed, FeedRate, ProgramEnd, Rapid,
                          Segment, Spindle, ToolChange, pose_dict, segment_dict)
from gcode.settings import Settings, Tool, load_tool_table
from gcode.interpreter import interpret, read_motion


def __getattr__(name):
    # the parser side (lark and its grammar) loads on first use: code that only needs the
    # contracts (motion, errors, settings) does not pay for it
    if name == "Source":
        from gcode.source import Source
        return Source
    if name in ("parse_line", "iter_blocks"):
        from gcode import parser
        return getattr(parser, name)
    raise AttributeError(f"module 'gcode' has no attribute {name!r}")


__all__ = ["GCodeError", "GCodeErrors", "AXES", "Arc", "Coolant", "Dwell", "Event", "Feed",
           "FeedRate", "ProgramEnd", "Rapid", "Segment", "Spindle", "ToolChange", "pose_dict",
           "segment_dict", "Settings", "Tool", "load_tool_table", "interpret", "read_motion",
           "Source", "parse_line", "iter_blocks"]
