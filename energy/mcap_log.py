"""The MCAP log of an audit: simulated drive states, the segments, and the tool path in 3D.

``McapLogger(path)`` is handed to ``energy.pipeline.audit(..., on_segment=logger.on_segment)``;
``close(summary)`` finishes the file. **Log time = simulated machine time** (ns from the program
start of that version), so the original and the replanned program can be scrubbed side by side in
Foxglove.

What is logged at which rate: the replanned rapids, in both versions (the plan and the G00 it
replaces), at ``rapid_rate_hz`` (default DEFAULT_RAPID_RATE_HZ); everything else at ``rate_hz``
(default DEFAULT_RATE_HZ), both on the machine-time grid; ``None`` for either means every sample
(the control rate, usually 10 kHz). The last sample of the program is always written (the final
cumulative energy is exact). A stand-still (dwell, tool change) comes from the simulator as its
settling samples and its end point, and is logged so. The rule applies to every time-series
channel; the tool spheres follow it up to TOOL_MAX_RATE_HZ (or ``rate_hz`` if higher), enough for
a 3D view.

Channels
- ``/original/<axis>``, ``/replanned/<axis>`` (protobuf ``offcut.AxisState``): machine time, segment
  and line, position (mm), speed, current(s), voltage(s), electrical power and the cumulative
  input energy of that axis since the program start. A rotary axis (A/B/C) has
  ``offcut.RotaryAxisState``: the same fields with ``position_deg`` and ``speed_deg_s``.
- ``/original/tool``, ``/replanned/tool`` (protobuf ``foxglove.SceneUpdate``): the tool as a 4 mm
  sphere at the simulated position, at the same times as the axis channels.
- ``/toolpath`` (protobuf ``foxglove.SceneUpdate``): the tool path of both versions as line strips
  (in metres, Foxglove's unit; original rapids red, replanned rapids green, cutting moves blue), at
  log time 0 so Foxglove's 3D panel shows it for the whole recording.
- ``/segments`` (JSON ``offcut.Segment``): one message per simulated segment (moves, dwells, tool
  changes; not the events without motion that the summary's ``segments`` also counts) at its original start time:
  line, source text, kind, rapid class, roles, time and energy before/after, whether it was
  replanned and why not.
- ``/summary`` (JSON ``offcut.Summary``): the audit summary (``AuditResult.summary``) once at the end.

Encoding, chosen by measurement (``bench/bench_outputs.py``): the time series are protobuf with a
fixed layout (doubles and fixed32 only, every field present), so a segment's messages are laid out
as one numpy structured array and written in bulk (``energy.mcap_writer``), not formatted one by
one: JSON through ``mcap.writer.Writer`` ran at ~30 k messages/s, this at millions; zstd chunks
shrink the repetitive layout several-fold. Segments and the summary are few and stay JSON.

The file is written under a temporary name beside the target and renamed by ``close``; ``abort``
(or an exception inside a ``with`` block) removes it.
"""

from __future__ import annotations

import bisect
import itertools
import json
import math
import os
import struct
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from gcode.motion import ROTARY_AXES


VERSIONS = ("original", "replanned")
STATE_FIELDS = ("position_mm", "speed_mm_s", "current_a", "voltage_v", "current_d_a", "voltage_d_v",
                "power_w", "energy_j")
#: The default rates, samples per second of machine time: of the replanned rapids (both versions:
#: the plan and the G00 it replaces; 1 kHz draws a 0.1 s rapid's profiles with 100 points) and of
#: everything else. Chosen for the file's size: ~40 MB per hour of a rapid-dense CAM program
#: (``bench/bench_outputs.py``); every sample is ``--log-rate full``.
DEFAULT_RAPID_RATE_HZ = 1000.0
DEFAULT_RATE_HZ = 20.0
#: The tool spheres (``/<version>/tool``) follow the channels' rate up to this one, or
#: ``--log-rate`` if higher: a 3D view redraws some 60 times a second, the 1 kHz of the rapids is for
#: the plots, and a sphere message is the size of the three axes' together.
TOOL_MAX_RATE_HZ = 100.0
#: Tool-path points per second of machine time in the 3D scene (plus every segment's end points);
#: the scene is a single message, so it is kept far coarser than the state channels.
SCENE_RATE_HZ = 50.0
SCENE_MAX_POINTS = 200_000

#: ``offcut.AxisState``: (field name, protobuf type) in field-number order (1, 2, ...). Time and the
#: cumulative energy are doubles (an hour at 0.1 ms, kJ to the µJ); the drive states are floats, 7
#: digits being more than a plot shows (they halve the file).
AXIS_STATE_FIELDS = (("t_s", "double"), ("segment", "fixed32"), ("line", "fixed32"),
                     ("position_mm", "double"), ("speed_mm_s", "float"), ("current_a", "float"),
                     ("voltage_v", "float"), ("current_d_a", "float"), ("voltage_d_v", "float"),
                     ("power_w", "float"), ("energy_j", "double"))
#: ``offcut.RotaryAxisState``, the schema of a rotary axis (A/B/C) channel: the same fields,
#: numbers and types (so the same bytes), the position and speed named in degrees.
ROTARY_AXIS_STATE_FIELDS = tuple(
    ({"position_mm": "position_deg", "speed_mm_s": "speed_deg_s"}.get(name, name), kind)
    for name, kind in AXIS_STATE_FIELDS)
_WIRE = {"double": (1, "<f8"), "fixed32": (5, "<u4"), "float": (5, "<f4")}  # wire type, layout
_D_FIELDS = ("current_d_a", "voltage_d_v")


def axis_state_layout(pmsm: bool) -> np.ndarray:
    """One AxisState message as a one-row structured array: each field its one-byte tag and its
    fixed-size value, tags filled in (a DC axis leaves out the d-axis fields, which read as 0)."""
    items, tags = [], {}
    for number, (name, kind) in enumerate(AXIS_STATE_FIELDS, 1):
        if name in _D_FIELDS and not pmsm:
            continue
        items += [(f"tag{number}", "u1"), (name, _WIRE[kind][1])]
        tags[f"tag{number}"] = (number << 3) | _WIRE[kind][0]
    row = np.zeros(1, dtype=np.dtype(items))
    for name, tag in tags.items():
        row[name] = tag
    return row


def _packer(layout: np.ndarray) -> "tuple[struct.Struct, tuple[int, ...]]":
    """``layout``'s message as a ``struct`` format and its tag bytes, in field order."""
    codes = {"u1": "B", "<f8": "d", "<u4": "I", "<f4": "f", "|u1": "B"}
    fmt = "<" + "".join(codes[layout.dtype[k].str] for k in range(len(layout.dtype)))
    tags = tuple(int(layout[0][k]) for k in range(0, len(layout.dtype), 2))
    return struct.Struct(fmt), tags


def _axis_state_descriptor(rotary: bool = False) -> bytes:
    """The FileDescriptorSet of ``offcut.AxisState`` (the schema Foxglove decodes it with), or
    with ``rotary`` of ``offcut.RotaryAxisState``."""
    from google.protobuf import descriptor_pb2
    name, fields = (("RotaryAxisState", ROTARY_AXIS_STATE_FIELDS) if rotary
                    else ("AxisState", AXIS_STATE_FIELDS))
    fds = descriptor_pb2.FileDescriptorSet()
    f = fds.file.add(name=f"offcut/{name}.proto", package="offcut", syntax="proto3")
    m = f.message_type.add(name=name)
    kinds = {"double": descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
             "fixed32": descriptor_pb2.FieldDescriptorProto.TYPE_FIXED32,
             "float": descriptor_pb2.FieldDescriptorProto.TYPE_FLOAT}
    for number, (name, kind) in enumerate(fields, 1):
        m.field.add(name=name, number=number, type=kinds[kind], json_name=name,
                    label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL)
    return fds.SerializeToString()


def _file_descriptor_set(message_class) -> bytes:
    """A generated protobuf class's file and its imports as a FileDescriptorSet."""
    from google.protobuf import descriptor_pb2
    fds = descriptor_pb2.FileDescriptorSet()
    seen: set[str] = set()

    def add(fd) -> None:
        for dep in fd.dependencies:
            if dep.name not in seen:
                seen.add(dep.name)
                add(dep)
        fd.CopyToProto(fds.file.add())
    add(message_class.DESCRIPTOR.file)
    return fds.SerializeToString()


_DOUBLE = struct.Struct("<d")


class _SphereTemplate:
    """``foxglove.SceneUpdate`` messages of one tool sphere that differ only in its position: one
    message serialised by protobuf with marker coordinates, copied and the three doubles
    overwritten per message (the layout is fixed: every field of the template is present)."""
    MARKS = (1234.5678901, 2345.6789012, 3456.7890123)

    def __init__(self, entity_id: str, colour: "dict[str, float]"):
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
        update = SceneUpdate()
        entity = update.entities.add(frame_id="machine", id=entity_id)
        sphere = entity.spheres.add()
        sphere.pose.position.x, sphere.pose.position.y, sphere.pose.position.z = self.MARKS
        sphere.pose.orientation.w = 1.0
        sphere.size.x = sphere.size.y = sphere.size.z = 0.004
        for k, v in colour.items():
            setattr(sphere.color, k, v)
        raw = update.SerializeToString()
        self._pieces = None
        self.template = np.frombuffer(raw, dtype=np.uint8)
        self.at = []
        for mark in self.MARKS:
            where = raw.find(np.float64(mark).tobytes())
            assert where >= 0 and raw.count(np.float64(mark).tobytes()) == 1
            self.at.append(where)

    def message(self, x_m: float, y_m: float, z_m: float) -> bytes:
        """One message (the few-at-a-time path of :meth:`messages`)."""
        if self._pieces is None:
            raw = self.template.tobytes()
            a, b, c = self.at
            self._pieces = (raw[:a], raw[a + 8:b], raw[b + 8:c], raw[c + 8:])
        p0, p1, p2, p3 = self._pieces
        return b"".join((p0, _DOUBLE.pack(x_m), p1, _DOUBLE.pack(y_m), p2, _DOUBLE.pack(z_m), p3))

    def messages(self, xyz_m: np.ndarray) -> bytes:
        """One message per row of ``xyz_m`` (k×3, metres), concatenated."""
        k = len(xyz_m)
        out = np.tile(self.template, (k, 1))
        for j, at in enumerate(self.at):
            out[:, at:at + 8] = np.ascontiguousarray(xyz_m[:, j], dtype="<f8").view(
                np.uint8).reshape(k, 8)
        return out.tobytes()


STOCK_REMOVAL_SCHEMA = {
    "type": "object",
    "properties": {"segment": {"type": "integer"}, "line": {"type": "integer"},
                   "removed_mm3": {"type": "number"}, "mrr_mm3_s": {"type": "number"},
                   "air": {"type": "boolean"}},
}
SEGMENT_SCHEMA = {
    "title": "offcut.Segment",
    "description": "One canonical segment of the program, original and replanned.",
    "type": "object",
    "properties": {
        "index": {"type": "integer"},
        "line": {"type": "integer", "description": "1-based source line"},
        "text": {"type": "string", "description": "source line text"},
        "kind": {"type": "string", "description": "rapid, feed, arc, dwell, tool_change, ..."},
        "tool": {"type": ["integer", "null"]},
        "rapid_class": {"type": ["string", "null"]},
        "eligible": {"type": "boolean"},
        "replanned": {"type": "boolean"},
        "reason_code": {"type": "string",
                        "description": "planner.errors.Reason code of a rapid kept as G00 (else empty)"},
        "reason": {"type": "string", "description": "why it was not replanned (empty if it was)"},
        "roles": {"type": "object", "additionalProperties": {"type": "string"}},
        "t0_s": {"type": "object", "description": "start time per version, s"},
        "duration_s": {"type": "object", "description": "duration per version, s"},
        "energy_j": {"type": "object",
                     "description": "electrical input energy of the axes per version, J"},
    },
}

SUMMARY_SCHEMA = {
    "title": "offcut.Summary",
    "description": "The audit summary (the same dict as offcut audit --json).",
    "type": "object",
}

_COLORS = {"rapid-original": {"r": 0.9, "g": 0.2, "b": 0.2, "a": 1.0},
           "rapid-replanned": {"r": 0.1, "g": 0.75, "b": 0.3, "a": 1.0},
           "cut": {"r": 0.2, "g": 0.45, "b": 0.95, "a": 1.0}}


@dataclass(slots=True)
class _Stream:
    """Decimation bookkeeping of one time-series channel (an axis or a tool of one version), and
    its messages not yet handed to the writer (handed over in batches of BUFFER_BYTES)."""
    channel: int
    layout: "np.ndarray | None" = None   # AxisState row template of an axis stream
    packer: "struct.Struct | None" = None    # the same layout, one message at a time
    tags: tuple = ()
    energy_offset_j: float = 0.0
    # the segment's last sample, not yet written: written only if it ends the program (the next
    # segment starts with it); a function building (stamps, payload, size), called only then
    last: "Callable[[], tuple[np.ndarray, bytes, int]] | None" = None
    count: int = 0
    stamps: list = field(default_factory=list)
    payloads: list = field(default_factory=list)
    size: int = 0                     # payload bytes of one message
    buffered: int = 0                 # bytes in ``payloads``


@dataclass(slots=True)
class _Clock:
    """Where the decimation of one version stands (its axis and tool channels move together)."""
    #: machine time of the last sample logged (None: none yet). The grid points still to serve
    #: are counted from it at each segment's own rate: kept as "the next grid point" of the rate
    #: before, a 1 kHz rapid after a 20 Hz feed lost its first up to 50 ms to the coarse grid
    last_t_s: "float | None" = None
    end_written: bool = False         # the previous segment's last sample was written

    def first_grid(self, rate_hz: float) -> int:
        """The first grid point m (time m / rate_hz) not served yet."""
        return 0 if self.last_t_s is None else math.floor(self.last_t_s * rate_hz + 1e-9) + 1


#: At most this many messages of a segment are packed one by one (``struct``); more, as one numpy
#: structured array (numpy's per-call cost is then paid once for many messages).
FEW = 16

#: Messages of a stream are handed to the writer once this many bytes are buffered (one bulk call
#: for many short segments).
BUFFER_BYTES = 1 << 20


@dataclass(slots=True)
class _Path:
    """Tool-path polylines of one version for the 3D scene: a new strip when the colour changes."""
    strips: "list[tuple[str, list[tuple[float, float, float]]]]" = field(default_factory=list)
    points: int = 0


def _rows(times_s: np.ndarray, stream: _Clock, rate_hz: "float | None") -> "np.ndarray | list[int]":
    """The samples of a segment to log (indices into ``times_s``, machine time, s), moving the
    stream on. Decimated: the first sample at or after each grid point m / rate_hz after the
    last sample logged (one pick may serve several grid points of a sparse stand-still); full
    rate: every sample but the first when the previous segment's last (the same instant) was
    written. Segments of different rates follow each other on one stream."""
    n = len(times_s)
    if rate_hz is None:
        stream.last_t_s = float(times_s[-1])
        return np.arange(1 if stream.end_written else 0, n)
    first = stream.first_grid(rate_hz)
    last = math.floor(times_s[-1] * rate_hz + 1e-9)
    if last - first < FEW:            # few grid points: bisect each, the same rule without numpy
        def grid_of(t: float) -> int:
            return math.floor(t * rate_hz + 1e-9)
        picks: list[int] = []
        for m in range(first, last + 1):
            k = bisect.bisect_left(times_s, m, key=grid_of)
            if not picks or k != picks[-1]:
                picks.append(k)
        if picks:
            stream.last_t_s = float(times_s[picks[-1]])
        return picks
    grid = np.floor(times_s * rate_hz + 1e-9).astype(np.int64)
    prev = np.empty(n, dtype=np.int64)
    prev[0] = first - 1
    prev[1:] = grid[:-1]
    rows = np.flatnonzero((grid >= first) & (grid > prev))
    if len(rows):
        stream.last_t_s = float(times_s[rows[-1]])
    return rows


def on_common_grid(sims: "Mapping[str, Any]") -> "dict[str, Any]":
    """The axes of one segment on one time grid, the union of theirs. A stand-still comes from
    the simulator as each axis's settling samples and its end point, and each axis settles in its
    own time: between its last settling sample and its end point an axis's states are linear in
    time (constant once settled, the energy growing at the holding power), so they are
    interpolated so."""
    from types import SimpleNamespace
    grids = [np.asarray(sim.t_s, dtype=float) for sim in sims.values() if len(sim.t_s)]
    ends = {float(g[-1]) for g in grids}
    if len(ends) > 1:
        raise ValueError(f"axes of one segment end at different times: {sorted(ends)}")
    t = np.unique(np.concatenate(grids))
    out: dict[str, Any] = {}
    for name, sim in sims.items():
        if not len(sim.t_s):
            out[name] = sim
            continue
        own = np.asarray(sim.t_s, dtype=float)
        fields = {"t_s": t}
        for field_name in STATE_FIELDS:
            arr = getattr(sim, field_name, None)
            fields[field_name] = None if arr is None else np.interp(t, own, arr)
        out[name] = SimpleNamespace(**fields)
    return out


class McapLogger:
    """Write an audit's simulated states, segments and tool path to an MCAP file.

    ``rate_hz``, ``rapid_rate_hz``: samples per second of machine time of everything else and of
    the replanned rapids (``None`` = every sample). ``source_text(line)``, if given, returns the
    source text of a line for the ``/segments`` messages.
    """

    def __init__(self, path: "str | os.PathLike", rate_hz: "float | None" = DEFAULT_RATE_HZ, *,
                 rapid_rate_hz: "float | None" = DEFAULT_RAPID_RATE_HZ,
                 source_text: "Callable[[int], str] | None" = None):
        for name, rate in (("rate_hz", rate_hz), ("rapid_rate_hz", rapid_rate_hz)):
            if rate is not None and not rate > 0:
                raise ValueError(f"{name} must be > 0 (or None for every sample), got {rate}")
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

        from energy.mcap_writer import BulkMcapWriter
        self.path = Path(path)
        self.rate_hz = None if rate_hz is None else float(rate_hz)
        self.rapid_rate_hz = None if rapid_rate_hz is None else float(rapid_rate_hz)
        self.source_text = source_text
        folder = self.path.parent if str(self.path.parent) else Path(".")
        fd, self._tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=folder)
        self._fh = os.fdopen(fd, "wb")
        self._writer = BulkMcapWriter(self._fh)
        self._writer.start(profile="", library="offcut")
        self._schemas = {
            "offcut.AxisState": self._writer.register_schema(
                "offcut.AxisState", "protobuf", _axis_state_descriptor()),
            "foxglove.SceneUpdate": self._writer.register_schema(
                "foxglove.SceneUpdate", "protobuf", _file_descriptor_set(SceneUpdate)),
            **{name: self._writer.register_schema(name, "jsonschema", json.dumps(schema).encode())
               for name, schema in (("offcut.Segment", SEGMENT_SCHEMA),
                                    ("offcut.Summary", SUMMARY_SCHEMA))}}
        self._segments_channel = self._channel("/segments", "offcut.Segment")
        self._streams: dict[tuple[str, str], _Stream] = {}
        self._spheres = {v: _SphereTemplate(f"tool-{v}", _COLORS["rapid-original" if v == "original"
                                                                  else "rapid-replanned"])
                         for v in VERSIONS}
        self._clocks = {v: _Clock() for v in VERSIONS}
        self._tool_clocks = {v: _Clock() for v in VERSIONS}      # the spheres' own decimation
        self._pending: dict[int, dict] = {}
        self._pieced: "set[tuple[str, int]]" = set()     # (version, segment) logged by pieces
        self._paths = {v: _Path() for v in VERSIONS}
        self._end_ns = 0
        self.closed = False

    # -------------------------------------------------------------------------------------
    def _channel(self, topic: str, schema: str) -> int:
        encoding = "json" if self._schemas_encoding(schema) == "jsonschema" else "protobuf"
        return self._writer.register_channel(topic=topic, message_encoding=encoding,
                                             schema_id=self._schemas[schema])

    @staticmethod
    def _schemas_encoding(schema: str) -> str:
        return ("jsonschema" if schema in ("offcut.Segment", "offcut.Summary", "offcut.StockRemoval")
                else "protobuf")

    def _stream(self, version: str, name: str, topic: str, schema: str) -> _Stream:
        stream = self._streams.get((version, name))
        if stream is None:
            stream = self._streams[(version, name)] = _Stream(self._channel(topic, schema))
        return stream

    def _write(self, stream: _Stream, stamps: "np.ndarray | list[int]", payloads: bytes,
               size: int) -> None:
        """Messages of one stream, log times ``stamps`` (ns); buffered, handed over in bulk."""
        if not len(stamps):
            return
        stream.count += len(stamps)
        self._end_ns = max(self._end_ns, int(stamps[-1]))
        if len(payloads) >= BUFFER_BYTES // 16:       # big enough to go on its own
            self._hand_over(stream)
            self._writer.add_messages(stream.channel, stamps, payloads, size)
            return
        stream.stamps.append(stamps)
        stream.payloads.append(payloads)
        stream.size = size
        stream.buffered += len(payloads)
        if stream.buffered >= BUFFER_BYTES:
            self._hand_over(stream)

    def _hand_over(self, stream: _Stream) -> None:
        if stream.stamps:
            stamps = np.fromiter(itertools.chain.from_iterable(stream.stamps), dtype=np.int64)
            self._writer.add_messages(stream.channel, stamps, b"".join(stream.payloads),
                                      stream.size)
        stream.stamps, stream.payloads, stream.buffered = [], [], 0

    def _picks(self, clock: _Clock, times_s: np.ndarray, rate: "float | None"
               ) -> "tuple[np.ndarray | list, bool]":
        """The samples of one segment to log and whether its last is one of them (otherwise the
        last is left pending on every stream)."""
        n = len(times_s)
        if rate is not None and math.floor(times_s[-1] * rate + 1e-9) < clock.first_grid(rate):
            picks = []                    # a short segment between two grid points: no numpy
        else:
            picks = _rows(times_s, clock, rate)
        last_is_pick = bool(len(picks)) and picks[-1] == n - 1
        clock.end_written = last_is_pick
        return picks, last_is_pick

    def _log(self, stream: _Stream, picks, last_is_pick: bool, n: int,
             build: "Callable[[Any], tuple[np.ndarray, bytes, int]]") -> None:
        if len(picks):
            self._write(stream, *build(picks))
        stream.last = None if last_is_pick else (lambda: build([n - 1]))

    def on_segment(self, version: str, planned: Any, t0_s: float,
                   sims: "Mapping[str, Any]", *, piece: bool = False) -> None:
        """Log one simulated segment of ``version`` (``"original"`` or ``"replanned"``) that starts
        at machine time ``t0_s``; ``sims`` maps axis name to a ``SimulatedAxis`` (all on one time
        grid, as the pipeline simulates them). ``piece``: a piece of a long segment (times from
        the segment's start); its samples are logged, and the segment's own call that follows
        the pieces (whose arrays are a decimation of them) logs only the segment."""
        key = (version, int(planned.index))
        if piece:
            self._pieced.add(key)
            self._log_samples(version, planned, t0_s, sims)
            return
        if key in self._pieced:
            self._pieced.discard(key)
            timed = [sim for sim in sims.values() if len(sim.t_s)]
            energy = sum(float(sim.energy_j[-1] - sim.energy_j[0]) for sim in timed)
            duration = max((float(sim.t_s[-1]) for sim in timed), default=0.0)
        else:
            energy, duration = self._log_samples(version, planned, t0_s, sims)
        record = self._pending.setdefault(planned.index, {"planned": planned})
        record[version] = (t0_s, duration, energy)
        if all(v in record for v in VERSIONS):
            self._write_segment(self._pending.pop(planned.index))

    def _log_samples(self, version: str, planned: Any, t0_s: float, sims: "Mapping[str, Any]"
                     ) -> "tuple[float, float]":
        """The samples of ``sims`` on the state, tool and path channels; (energy J, duration s)."""
        energy = 0.0
        duration = 0.0
        # the replanned rapids and the G00s they replace at their own rate, the rest decimated
        rate = self.rapid_rate_hz if getattr(planned, "plan", None) is not None else self.rate_hz
        timed = [sim for sim in sims.values() if len(sim.t_s)]
        if timed and any(len(sim.t_s) != len(timed[0].t_s) for sim in timed):
            sims = on_common_grid(sims)
            timed = [sim for sim in sims.values() if len(sim.t_s)]
        if timed:
            n = len(timed[0].t_s)
            times = t0_s + np.asarray(timed[0].t_s, dtype=float)
            picks, last_is_pick = self._picks(self._clocks[version], times, rate)
            for axis, sim in sims.items():
                if len(sim.t_s):
                    self._log_axis(version, axis, planned, times, sim, picks, last_is_pick)
                    energy += float(sim.energy_j[-1] - sim.energy_j[0])
                    duration = max(duration, float(sim.t_s[-1]))
            if rate is not None and self.rate_hz is not None:
                rate = min(rate, max(self.rate_hz, TOOL_MAX_RATE_HZ))
            self._log_tool(version, times, sims, *self._picks(self._tool_clocks[version], times,
                                                              rate))
        else:
            duration = float(getattr(planned, "duration_s", 0.0) or 0.0)
            if version == "replanned" and getattr(planned, "plan", None) is not None:
                duration = float(planned.plan.duration_s)
        self._add_path(version, planned, t0_s, sims)
        return energy, duration

    def _log_axis(self, version: str, axis: str, planned: Any, times: np.ndarray, sim: Any,
                  picks, last_is_pick: bool) -> None:
        if axis in ROTARY_AXES and "offcut.RotaryAxisState" not in self._schemas:
            # (registered with the first rotary axis: a 3-axis log has no such schema)
            self._schemas["offcut.RotaryAxisState"] = self._writer.register_schema(
                "offcut.RotaryAxisState", "protobuf", _axis_state_descriptor(rotary=True))
        stream = self._stream(version, axis, f"/{version}/{axis}", "offcut.RotaryAxisState"
                              if axis in ROTARY_AXES else "offcut.AxisState")
        if stream.layout is None:
            stream.layout = axis_state_layout(getattr(sim, "current_d_a", None) is not None)
            stream.packer, stream.tags = _packer(stream.layout)
        layout, packer, tags = stream.layout, stream.packer, stream.tags
        names = layout.dtype.names[7::2]                  # the state fields, after t, segment, line
        cols = [getattr(sim, name) for name in names]
        e0 = float(sim.energy_j[0])
        offset = stream.energy_offset_j - e0              # cumulative energy = offset + e[k]
        index, line = int(planned.index), int(planned.line)

        def build(rows) -> "tuple[np.ndarray | list[int], bytes, int]":
            if len(rows) <= FEW:
                out, stamps = [], []
                args = [x for tag in tags for x in (tag, 0)]     # tag, value, tag, value, ...
                args[3], args[5] = index, line
                for k in rows:
                    t_k = float(times[k])
                    args[1] = t_k
                    for j, c in enumerate(cols):
                        args[7 + 2 * j] = float(c[k])
                    args[-1] += offset                          # energy_j, cumulative
                    out.append(packer.pack(*args))
                    stamps.append(round(t_k * 1e9))
                return stamps, b"".join(out), packer.size
            rec = np.repeat(layout, len(rows))
            rec["t_s"] = times[rows]
            rec["segment"] = index
            rec["line"] = line
            for name, col in zip(names, cols):
                col = np.asarray(col, dtype=float)[rows]
                rec[name] = offset + col if name == "energy_j" else col
            return np.round(times[rows] * 1e9).astype(np.int64), rec.tobytes(), rec.dtype.itemsize

        self._log(stream, picks, last_is_pick, len(times), build)
        stream.energy_offset_j += float(sim.energy_j[-1]) - e0

    def _log_tool(self, version: str, times: np.ndarray, sims: Mapping[str, Any], picks,
                  last_is_pick: bool) -> None:
        """The tool as a sphere on ``/<version>/tool`` at the times of the axis channels, so the
        3D panel shows where each version's tool is at the playhead."""
        if not all(a in sims for a in ("x", "y", "z")):
            return
        stream = self._stream(version, "tool", f"/{version}/tool", "foxglove.SceneUpdate")
        sphere = self._spheres[version]
        xyz_mm = [sims[a].position_mm for a in "xyz"]

        def build(rows) -> "tuple[np.ndarray | list[int], bytes, int]":
            if len(rows) <= FEW:
                return ([round(float(times[k]) * 1e9) for k in rows],
                        b"".join(sphere.message(*(float(p[k]) / 1000.0 for p in xyz_mm))
                                 for k in rows), len(sphere.template))
            rows = np.asarray(rows)
            xyz = np.column_stack([np.asarray(p, dtype=float)[rows] / 1000.0 for p in xyz_mm])
            return (np.round(times[rows] * 1e9).astype(np.int64), sphere.messages(xyz),
                    len(sphere.template))

        self._log(stream, picks, last_is_pick, len(times), build)

    def _add_path(self, version: str, planned: Any, t0_s: float, sims: Mapping[str, Any]) -> None:
        seg = planned.segment
        if getattr(seg, "kind", "") not in ("rapid", "feed", "arc"):
            return
        path = self._paths[version]
        if path.points >= SCENE_MAX_POINTS:
            return
        if seg.kind == "rapid":
            replanned = version == "replanned" and getattr(planned, "plan", None) is not None
            colour = "rapid-replanned" if replanned else "rapid-original"
        else:
            colour = "cut"
        pts: list[tuple[float, float, float]] = []
        if sims and all(a in sims for a in ("x", "y", "z")) and \
                (seg.kind == "arc" or colour == "rapid-replanned"):
            t = np.asarray(sims["x"].t_s, dtype=float)
            n = len(t)
            if n:
                every = max(1, int(round(1.0 / (SCENE_RATE_HZ * max(t[1] - t[0], 1e-9))))) \
                    if n > 1 else 1
                idx = list(range(0, n, every))
                if idx[-1] != n - 1:
                    idx.append(n - 1)
                xs, ys, zs = (np.asarray(sims[a].position_mm, dtype=float) for a in "xyz")
                pts = [(xs[k], ys[k], zs[k]) for k in idx]
        if not pts:
            pts = [tuple(seg.start[:3]), tuple(seg.end[:3])]
        if path.strips and path.strips[-1][0] == colour:
            strip = path.strips[-1][1]
            if strip and max(abs(a - b) for a, b in zip(strip[-1], pts[0])) <= 1e-9:
                pts = pts[1:]
            strip.extend(pts)
        else:
            path.strips.append((colour, list(pts)))
        path.points += len(pts)

    def _write_segment(self, record: dict) -> None:
        planned = record["planned"]
        seg = planned.segment
        plan = getattr(planned, "plan", None)
        text = ""
        if self.source_text is not None:
            try:
                text = self.source_text(planned.line) or ""
            except (IndexError, KeyError, ValueError):
                text = ""
        message = {
            "index": int(planned.index), "line": int(planned.line), "text": text,
            "kind": seg.kind, "tool": planned.tool, "rapid_class": planned.rapid_class,
            "eligible": bool(planned.eligible), "replanned": plan is not None,
            "reason_code": (planned.reason_code or "") if plan is None else "",
            "reason": planned.reason or "",
            "roles": dict(plan.roles) if plan is not None else {},
            "t0_s": {v: record[v][0] for v in VERSIONS},
            "duration_s": {v: record[v][1] for v in VERSIONS},
            "energy_j": {v: record[v][2] for v in VERSIONS},
        }
        t_ns = round(record["original"][0] * 1e9)
        self._writer.add_message(self._segments_channel, t_ns, json.dumps(message).encode())


    def _scene(self) -> bytes:
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
        update = SceneUpdate()
        for version in VERSIONS:
            entity = update.entities.add(frame_id="machine", id=version)
            entity.metadata.add(key="version", value=version)
            entity.metadata.add(key="units", value="m (program mm / 1000)")
            for colour, pts in self._paths[version].strips:
                if len(pts) < 2:
                    continue
                line = entity.lines.add(type=0, thickness=2.0 if colour.startswith("rapid") else 1.0,
                                        scale_invariant=True)
                line.pose.orientation.w = 1.0
                for k, v in _COLORS[colour].items():
                    setattr(line.color, k, v)
                for x, y, z in pts:
                    line.points.add(x=x / 1000.0, y=y / 1000.0, z=z / 1000.0)
        return update.SerializeToString()

    # -------------------------------------------------------------------------------------
    def add_stock(self, stock: Any, t0_s: "Mapping[int, float]", duration_s: "Mapping[int, float]"
                  ) -> None:
        """The stock model's figures (``energy.stock.StockResult``): ``/stock`` — the final height
        field as a ``foxglove.Grid`` (frame ``machine``, metres, one FLOAT32 ``height`` per cell) —
        and ``/stock/removal`` — per move that cut or cut air, its removed volume, removal rate and
        air flag (JSON), stamped at the move's start in the original program (``t0_s``)."""
        if stock is None or not stock.modelled or stock.field_mm is None:
            return
        from foxglove_schemas_protobuf.Grid_pb2 import Grid
        from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
        if "foxglove.Grid" not in self._schemas:
            self._schemas["foxglove.Grid"] = self._writer.register_schema(
                "foxglove.Grid", "protobuf", _file_descriptor_set(Grid))
            self._schemas["offcut.StockRemoval"] = self._writer.register_schema(
                "offcut.StockRemoval", "jsonschema", json.dumps(STOCK_REMOVAL_SCHEMA).encode())
        h = np.ascontiguousarray(stock.field_mm, dtype=np.float32) / np.float32(1000.0)
        ny, nx = h.shape
        x0, y0 = stock.box.x0, stock.box.y0
        grid = Grid(frame_id="machine", column_count=nx, row_stride=4 * nx, cell_stride=4,
                    data=h.tobytes())
        grid.timestamp.FromNanoseconds(self._end_ns)
        grid.cell_size.x = grid.cell_size.y = stock.resolution_mm / 1000.0
        grid.pose.position.x, grid.pose.position.y = x0 / 1000.0, y0 / 1000.0
        grid.pose.orientation.w = 1.0
        grid.fields.add(name="height", offset=0, type=PackedElementField.FLOAT32)
        self._writer.add_message(self._channel("/stock", "foxglove.Grid"), self._end_ns,
                                 grid.SerializeToString())
        channel = self._writer.register_channel(topic="/stock/removal", message_encoding="json",
                                                schema_id=self._schemas["offcut.StockRemoval"])
        for index, line, removed, air in zip(stock.index, stock.line, stock.removed_mm3, stock.air):
            if removed <= 0.0 and not air:
                continue
            d = duration_s.get(index, 0.0)
            stamp = int(round(t0_s.get(index, 0.0) * 1e9))
            self._writer.add_message(channel, stamp, json.dumps(
                {"segment": int(index), "line": int(line), "removed_mm3": float(removed),
                 "mrr_mm3_s": float(removed / d) if d > 0 else 0.0, "air": bool(air)}).encode())

    def close(self, summary: "Mapping[str, Any] | None" = None) -> Path:
        """Flush the pending samples and segments, write the tool-path scene and the summary, and
        rename the finished file to ``path``."""
        if self.closed:
            return self.path
        try:
            for stream in self._streams.values():
                if stream.last is not None:
                    self._write(stream, *stream.last())
                    stream.last = None
                self._hand_over(stream)
            for index in sorted(self._pending):
                record = self._pending[index]
                for v in VERSIONS:
                    record.setdefault(v, record.get("original") or record.get("replanned"))
                self._write_segment(record)
            self._pending.clear()
            self._writer.add_message(self._channel("/toolpath", "foxglove.SceneUpdate"), 0,
                                     self._scene())
            if summary is not None:
                self._writer.add_message(self._channel("/summary", "offcut.Summary"), self._end_ns,
                                         json.dumps(summary, default=_jsonable).encode())
                self._writer.add_metadata("offcut.summary", {
                    k: json.dumps(v, default=_jsonable) for k, v in summary.items()})
            self._writer.finish()
            self._fh.close()
            os.chmod(self._tmp, 0o666 & ~_umask())
            os.replace(self._tmp, self.path)
        except BaseException:
            self.abort()
            raise
        self.closed = True
        return self.path

    def abort(self) -> None:
        """Drop the unfinished file (nothing is left at ``path`` or under the temporary name)."""
        self.closed = True
        try:
            self._fh.close()
        except Exception:
            pass
        try:
            os.unlink(self._tmp)
        except FileNotFoundError:
            pass

    def __enter__(self) -> "McapLogger":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()
        elif not self.closed:
            self.close()


def _jsonable(value: Any) -> Any:
    """numpy scalars/arrays and other odd values in a summary, as JSON can hold them."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
