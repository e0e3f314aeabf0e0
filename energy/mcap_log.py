"""The MCAP log of an audit: simulated drive states, the segments, and the tool path in 3D.

``McapLogger(path, rate_hz=1000)`` is handed to ``energy.pipeline.audit(..., on_segment=logger.
on_segment)``; ``close(summary)`` finishes the file. Written with the ``mcap`` package, JSON
messages with JSON Schemas, **log time = simulated machine time** (ns from the program start of that
version), so the original and the replanned program can be scrubbed side by side in Foxglove.

Channels
- ``/original/<axis>``, ``/replanned/<axis>`` (schema ``offcut.AxisState``): position (mm or deg),
  speed, current(s), voltage(s), electrical power and the cumulative input energy of that axis since
  the program start, decimated to ``rate_hz`` on the machine-time grid (the last sample of the
  program is always written, so the final cumulative energy is exact).
- ``/segments`` (``offcut.Segment``): one message per segment at its original start time: line,
  source text, kind, rapid class, roles, time and energy before/after, whether it was replanned
  and why not.
- ``/toolpath`` (``foxglove.SceneUpdate``): the tool path of both versions as line strips (in metres,
  Foxglove's unit; original rapids red, replanned rapids green, cutting moves blue), at log time 0 so
  Foxglove's 3D panel shows it for the whole recording.
- ``/original/tool``, ``/replanned/tool`` (``foxglove.SceneUpdate``): the tool as a 4 mm sphere at
  50 Hz, so the 3D panel shows where each version's tool is at the playhead.
- ``/summary`` (``offcut.Summary``): the audit summary (``AuditResult.summary``) once at the end.

The file is written under a temporary name beside the target and renamed by ``close``; ``abort``
(or an exception inside a ``with`` block) removes it.

Cost: one message per axis, version and 1/rate_hz of machine time. Decimation and formatting are
vectorised per segment; what remains is ``mcap``'s own ``Writer.add_message`` (about 10 us a
message), so a 3-axis log at 1 kHz costs about 0.1 s per second of machine time
(``bench/bench_outputs.py``); ``--log-rate`` trades resolution for speed and size.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
from mcap.writer import CompressionType, Writer

VERSIONS = ("original", "replanned")
STATE_FIELDS = ("position_mm", "speed_mm_s", "current_a", "voltage_v", "current_d_a", "voltage_d_v",
                "power_w", "energy_j")
#: Tool-path points per second of machine time in the 3D scene (plus every segment's end points);
#: the scene is a single message, so it is kept far coarser than the state channels.
SCENE_RATE_HZ = 50.0
SCENE_MAX_POINTS = 200_000

AXIS_STATE_SCHEMA = {
    "title": "offcut.AxisState",
    "description": "Simulated state of one drive axis (closed-loop simulation, machine time).",
    "type": "object",
    "properties": {
        "t_s": {"type": "number", "description": "machine time since program start, s"},
        "segment": {"type": "integer", "description": "segment index in the program"},
        "line": {"type": "integer", "description": "source line of the segment"},
        "position_mm": {"type": "number", "description": "axis position, mm (deg for rotary)"},
        "speed_mm_s": {"type": "number", "description": "axis speed, mm/s (deg/s)"},
        "current_a": {"type": "number", "description": "armature / q-axis current, A"},
        "voltage_v": {"type": "number", "description": "armature / q-axis voltage, V"},
        "current_d_a": {"type": "number", "description": "PMSM d-axis current, A (0 for DC)"},
        "voltage_d_v": {"type": "number", "description": "PMSM d-axis voltage, V (0 for DC)"},
        "power_w": {"type": "number", "description": "electrical input power, W"},
        "energy_j": {"type": "number",
                     "description": "cumulative electrical input energy since program start, J"},
    },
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

_TIME = {"type": "object", "title": "time",
         "properties": {"sec": {"type": "integer", "minimum": 0},
                        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_DURATION = {"type": "object", "title": "duration",
             "properties": {"sec": {"type": "integer"},
                            "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_VEC3 = {"title": "foxglove.Vector3", "type": "object",
         "properties": {k: {"type": "number"} for k in "xyz"}}
_POINT3 = {"title": "foxglove.Point3", "type": "object",
           "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"title": "foxglove.Quaternion", "type": "object",
         "properties": {k: {"type": "number"} for k in "xyzw"}}
_POSE = {"title": "foxglove.Pose", "type": "object",
         "properties": {"position": _VEC3, "orientation": _QUAT}}
_COLOR = {"title": "foxglove.Color", "type": "object",
          "properties": {k: {"type": "number"} for k in "rgba"}}
_LINE = {
    "title": "foxglove.LinePrimitive", "type": "object",
    "properties": {
        "type": {"title": "foxglove.LineType",
                 "oneOf": [{"title": "LINE_STRIP", "const": 0}, {"title": "LINE_LOOP", "const": 1},
                           {"title": "LINE_LIST", "const": 2}]},
        "pose": _POSE,
        "thickness": {"type": "number"},
        "scale_invariant": {"type": "boolean"},
        "points": {"type": "array", "items": _POINT3},
        "color": _COLOR,
        "colors": {"type": "array", "items": _COLOR},
        "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}},
    },
}
_SPHERE = {"title": "foxglove.SpherePrimitive", "type": "object",
           "properties": {"pose": _POSE, "size": _VEC3, "color": _COLOR}}
#: The parts of Foxglove's ``foxglove.SceneUpdate`` JSON Schema (foxglove/schemas,
#: schemas/jsonschema/SceneUpdate.json) that this log uses; the other primitive arrays are declared
#: as arrays and always written empty.
SCENE_UPDATE_SCHEMA = {
    "title": "foxglove.SceneUpdate",
    "description": "An update to the entities displayed in a 3D scene",
    "type": "object",
    "properties": {
        "deletions": {"type": "array", "items": {
            "title": "foxglove.SceneEntityDeletion", "type": "object",
            "properties": {"timestamp": _TIME, "type": {"type": "integer"},
                           "id": {"type": "string"}}}},
        "entities": {"type": "array", "items": {
            "title": "foxglove.SceneEntity", "type": "object",
            "properties": {
                "timestamp": _TIME,
                "frame_id": {"type": "string"},
                "id": {"type": "string"},
                "lifetime": _DURATION,
                "frame_locked": {"type": "boolean"},
                "metadata": {"type": "array", "items": {
                    "title": "foxglove.KeyValuePair", "type": "object",
                    "properties": {"key": {"type": "string"}, "value": {"type": "string"}}}},
                "arrows": {"type": "array"}, "cubes": {"type": "array"},
                "spheres": {"type": "array", "items": _SPHERE}, "cylinders": {"type": "array"},
                "lines": {"type": "array", "items": _LINE},
                "triangles": {"type": "array"}, "texts": {"type": "array"},
                "models": {"type": "array"},
            }}},
    },
}

_COLORS = {"rapid-original": {"r": 0.9, "g": 0.2, "b": 0.2, "a": 1.0},
           "rapid-replanned": {"r": 0.1, "g": 0.75, "b": 0.3, "a": 1.0},
           "cut": {"r": 0.2, "g": 0.45, "b": 0.95, "a": 1.0}}


def _num(x: float) -> str:
    """A finite float as JSON (NaN/inf become null, which JSON has no number for)."""
    return repr(float(x)) if math.isfinite(x) else "null"


@dataclass(slots=True)
class _Stream:
    """Decimation and cumulative-energy bookkeeping of one (version, axis) channel."""
    channel: int
    next_m: int = 0                   # index of the next grid point (m / rate_hz)
    energy_offset_j: float = 0.0
    last: "str | None" = None         # the last sample not yet written (the program's final one)
    last_t_ns: int = 0
    count: int = 0


@dataclass(slots=True)
class _Path:
    """Tool-path polylines of one version for the 3D scene: a new strip when the colour changes."""
    strips: "list[tuple[str, list[tuple[float, float, float]]]]" = field(default_factory=list)
    points: int = 0


class McapLogger:
    """Write an audit's simulated states, segments and tool path to an MCAP file.

    ``rate_hz``: samples per second of machine time on the state channels (default 1 kHz; the
    simulation runs at the machine's control period, usually 10 kHz). ``source_text(line)``, if
    given, returns the source text of a line for the ``/segments`` messages.
    """

    def __init__(self, path: "str | os.PathLike", rate_hz: float = 1000.0, *,
                 source_text: "Callable[[int], str] | None" = None,
                 compression: CompressionType = CompressionType.ZSTD):
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        self.path = Path(path)
        self.rate_hz = float(rate_hz)
        self.source_text = source_text
        folder = self.path.parent if str(self.path.parent) else Path(".")
        fd, self._tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=folder)
        self._fh = os.fdopen(fd, "wb")
        self._writer = Writer(self._fh, compression=compression)
        self._writer.start(profile="", library="offcut")
        self._schemas = {
            name: self._writer.register_schema(name=name, encoding="jsonschema",
                                               data=json.dumps(schema).encode())
            for name, schema in (("offcut.AxisState", AXIS_STATE_SCHEMA),
                                 ("offcut.Segment", SEGMENT_SCHEMA),
                                 ("offcut.Summary", SUMMARY_SCHEMA),
                                 ("foxglove.SceneUpdate", SCENE_UPDATE_SCHEMA))}
        self._segments_channel = self._channel("/segments", "offcut.Segment")
        self._streams: dict[tuple[str, str], _Stream] = {}
        self._pending: dict[int, dict] = {}
        self._paths = {v: _Path() for v in VERSIONS}
        self._tool_next_m = {v: 0 for v in VERSIONS}
        self._tool_channels: dict[str, int] = {}
        self._end_ns = 0
        self._sequence = 0
        self.closed = False

    # -------------------------------------------------------------------------------------
    def _channel(self, topic: str, schema: str) -> int:
        return self._writer.register_channel(topic=topic, message_encoding="json",
                                             schema_id=self._schemas[schema])

    def _write(self, channel: int, t_ns: int, data: bytes) -> None:
        self._sequence += 1
        self._writer.add_message(channel_id=channel, log_time=t_ns, data=data,
                                 publish_time=t_ns, sequence=self._sequence)
        if t_ns > self._end_ns:
            self._end_ns = t_ns

    def on_segment(self, version: str, planned: Any, t0_s: float,
                   sims: "Mapping[str, Any]") -> None:
        """Log one simulated segment of ``version`` (``"original"`` or ``"replanned"``) that starts
        at machine time ``t0_s``; ``sims`` maps axis name to a ``SimulatedAxis``."""
        energy = 0.0
        duration = 0.0
        for axis, sim in sims.items():
            self._log_axis(version, axis, planned, t0_s, sim)
            if len(sim.t_s):
                energy += float(sim.energy_j[-1] - sim.energy_j[0])
                duration = max(duration, float(sim.t_s[-1]))
        if not sims:
            duration = float(getattr(planned, "duration_s", 0.0) or 0.0)
            if version == "replanned" and getattr(planned, "plan", None) is not None:
                duration = float(planned.plan.duration_s)
        self._add_path(version, planned, t0_s, sims)
        self._log_tool(version, t0_s, sims)
        record = self._pending.setdefault(planned.index, {"planned": planned})
        record[version] = (t0_s, duration, energy)
        if all(v in record for v in VERSIONS):
            self._write_segment(self._pending.pop(planned.index))

    def _log_axis(self, version: str, axis: str, planned: Any, t0_s: float, sim: Any) -> None:
        key = (version, axis)
        stream = self._streams.get(key)
        if stream is None:
            stream = self._streams[key] = _Stream(self._channel(f"/{version}/{axis}",
                                                                "offcut.AxisState"))
        t = np.asarray(sim.t_s, dtype=float)
        if not len(t):
            return
        e0 = float(sim.energy_j[0])
        times = t0_s + t
        n = len(times)
        # sample k is written when it is the first at or after a grid point m / rate_hz of this
        # stream (vectorised: one searchsorted per segment, not per sample)
        rate = self.rate_hz
        m_last = math.floor(times[-1] * rate + 1e-9)
        if m_last >= stream.next_m:
            grid = np.arange(stream.next_m, m_last + 1) / rate
            picks = np.unique(np.searchsorted(times, grid - 1e-12))
            picks = picks[picks < n]
        else:
            picks = np.empty(0, dtype=np.int64)
        if len(picks):
            stream.next_m = math.floor(times[picks[-1]] * rate + 1e-9) + 1
        last_k = n - 1
        rows = picks if (len(picks) and picks[-1] == last_k) else np.append(picks, last_k)
        cols = [times[rows]]
        for name in STATE_FIELDS:
            col = getattr(sim, name, None)
            if name == "energy_j":
                cols.append(stream.energy_offset_j + (np.asarray(col)[rows] - e0))
            elif col is None:
                cols.append(np.zeros(len(rows)))
            else:
                cols.append(np.asarray(col, dtype=float)[rows])
        table = np.column_stack(cols)
        if not np.isfinite(table).all():
            table = np.where(np.isfinite(table), table, 0.0)   # JSON has no NaN; never expected
        head = f'"segment":{int(planned.index)},"line":{int(planned.line)}'
        template = ('{"t_s":%r,' + head + "," +
                    ",".join(f'"{name}":%r' for name in STATE_FIELDS) + "}")
        texts = [template % tuple(row) for row in table.tolist()]
        stamps = np.round(times[rows] * 1e9).astype(np.int64).tolist()
        written_last = bool(len(picks)) and picks[-1] == last_k
        upto = len(texts) if written_last else len(texts) - 1
        for k in range(upto):
            self._write(stream.channel, stamps[k], texts[k].encode())
        stream.count += upto
        if written_last:
            stream.last = None
        else:                             # the segment's last sample: written only if it ends
            stream.last = texts[-1]       # the program (the next segment starts at this time)
            stream.last_t_ns = stamps[-1]
        stream.energy_offset_j += float(sim.energy_j[-1]) - e0

    def _log_tool(self, version: str, t0_s: float, sims: Mapping[str, Any]) -> None:
        """The tool as a sphere on ``/<version>/tool`` (SceneUpdate) at SCENE_RATE_HZ, so the 3D
        panel shows where each version's tool is at the playhead."""
        if not all(a in sims for a in ("x", "y", "z")):
            return
        t = t0_s + np.asarray(sims["x"].t_s, dtype=float)
        if not len(t):
            return
        m_last = math.floor(t[-1] * SCENE_RATE_HZ + 1e-9)
        m0 = self._tool_next_m[version]
        if m_last < m0:
            return
        picks = np.unique(np.searchsorted(t, np.arange(m0, m_last + 1) / SCENE_RATE_HZ - 1e-12))
        picks = picks[picks < len(t)]
        if not len(picks):
            return
        self._tool_next_m[version] = math.floor(t[picks[-1]] * SCENE_RATE_HZ + 1e-9) + 1
        channel = self._tool_channels.get(version)
        if channel is None:
            channel = self._tool_channels[version] = self._channel(f"/{version}/tool",
                                                                   "foxglove.SceneUpdate")
        colour = _COLORS["rapid-original" if version == "original" else "rapid-replanned"]
        xyz = np.column_stack([np.asarray(sims[a].position_mm, dtype=float)[picks] / 1000.0
                               for a in "xyz"]).tolist()
        for k, (x, y, z) in zip(picks.tolist(), xyz):
            t_ns = round(t[k] * 1e9)
            stamp = {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}
            message = {"deletions": [], "entities": [{
                "timestamp": stamp, "frame_id": "machine", "id": f"tool-{version}",
                "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": [],
                "arrows": [], "cubes": [], "cylinders": [], "lines": [], "triangles": [],
                "texts": [], "models": [],
                "spheres": [{"pose": {"position": {"x": x, "y": y, "z": z},
                                      "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
                             "size": {"x": 0.004, "y": 0.004, "z": 0.004},
                             "color": colour}]}]}
            self._write(channel, t_ns, json.dumps(message).encode())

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
            if strip and np.allclose(strip[-1], pts[0], atol=1e-9):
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
        self._write(self._segments_channel, t_ns, json.dumps(message).encode())

    def _scene(self) -> bytes:
        entities = []
        for version in VERSIONS:
            lines = []
            for colour, pts in self._paths[version].strips:
                if len(pts) < 2:
                    continue
                lines.append({
                    "type": 0,
                    "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                             "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
                    "thickness": 2.0 if colour.startswith("rapid") else 1.0,
                    "scale_invariant": True,
                    "points": [{"x": p[0] / 1000.0, "y": p[1] / 1000.0, "z": p[2] / 1000.0}
                               for p in pts],
                    "color": _COLORS[colour], "colors": [], "indices": []})
            entities.append({
                "timestamp": {"sec": 0, "nsec": 0}, "frame_id": "machine", "id": version,
                "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
                "metadata": [{"key": "version", "value": version},
                             {"key": "units", "value": "m (program mm / 1000)"}],
                "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": lines,
                "triangles": [], "texts": [], "models": []})
        return json.dumps({"deletions": [], "entities": entities}).encode()

    # -------------------------------------------------------------------------------------
    def close(self, summary: "Mapping[str, Any] | None" = None) -> Path:
        """Flush the pending samples and segments, write the tool-path scene and the summary, and
        rename the finished file to ``path``."""
        if self.closed:
            return self.path
        try:
            for stream in self._streams.values():
                if stream.last is not None:
                    self._write(stream.channel, stream.last_t_ns, stream.last.encode())
                    stream.count += 1
                    stream.last = None
            for index in sorted(self._pending):
                record = self._pending[index]
                for v in VERSIONS:
                    record.setdefault(v, record.get("original") or record.get("replanned"))
                self._write_segment(record)
            self._pending.clear()
            self._write(self._channel("/toolpath", "foxglove.SceneUpdate"), 0, self._scene())
            if summary is not None:
                self._write(self._channel("/summary", "offcut.Summary"), self._end_ns,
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
