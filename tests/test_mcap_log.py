"""energy.mcap_log: read the log back with mcap's own reader (protobuf decoded from the file's own
schemas by mcap-protobuf-support) and check what it holds against closed-form simulated axes."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from energy.mcap_log import McapLogger
from mcap_read import as_dict, read_log
from gcode.motion import Feed, Rapid
from planner.plan import PlannedSegment, RapidPlan

TS = 1e-4


def _sim(duration_s, start, end, power_w):
    """A closed-form simulated axis: smoothstep motion, constant power (energy = P·t exactly)."""
    n = int(round(duration_s / TS))
    t = np.arange(n + 1) * TS
    u = t / duration_s
    pos = start + (end - start) * (3 * u ** 2 - 2 * u ** 3)
    speed = np.gradient(pos, t)
    return SimpleNamespace(t_s=t, position_mm=pos, speed_mm_s=speed, current_a=np.full_like(t, 2.0),
                           voltage_v=np.full_like(t, power_w / 2.0), power_w=np.full_like(t, power_w),
                           energy_j=power_w * t)


def _program():
    """Three segments: a replanned traverse, a feed, an unplanned rapid; durations in s."""
    segs = [
        (Rapid(start=(0, 0, 5, 0, 0, 0), end=(40, 30, 5, 0, 0, 0), line=3), 0.35, 0.35, True),
        (Feed(start=(40, 30, 5, 0, 0, 0), end=(40, 30, -1, 0, 0, 0), feed_mm_min=300, line=4),
         1.2, 1.2, False),
        (Rapid(start=(40, 30, -1, 0, 0, 0), end=(40, 30, 5, 0, 0, 0), line=5), 0.05, 0.05, False),
    ]
    out = []
    for index, (seg, d_orig, d_rep, replanned) in enumerate(segs):
        plan = None
        if replanned:
            plan = RapidPlan(start_mm={}, end_mm={}, duration_s=d_rep,
                             roles={"x": "OT", "y": "OE", "z": "still"}, trajectories={},
                             copper_loss_j={}, conventional_duration_s=d_orig)
        planned = PlannedSegment(index=index, segment=seg, conventional={}, duration_s=d_orig,
                                 tool=1, rapid_class="traverse" if replanned else None,
                                 eligible=replanned, reason="" if replanned else "single-axis",
                                 plan=plan)
        out.append((planned, d_orig, d_rep))
    return out


def _run(path, rate_hz, rapid_rate_hz=None):
    logger = McapLogger(path, rate_hz=rate_hz, rapid_rate_hz=rapid_rate_hz,
                        source_text=lambda n: f"line {n} text")
    expected = {"original": 0.0, "replanned": 0.0}
    totals = {"original": 0.0, "replanned": 0.0}
    for version, power in (("original", {"x": 10.0, "y": 6.0, "z": 1.0}),
                           ("replanned", {"x": 8.0, "y": 3.0, "z": 1.0})):
        t0 = 0.0
        for planned, d_orig, d_rep in _program():
            d = d_orig if version == "original" else d_rep
            seg = planned.segment
            sims = {a: _sim(d, seg.start[i], seg.end[i], power[a]) for i, a in enumerate("xyz")}
            logger.on_segment(version, planned, t0, sims)
            expected[version] += sum(p * d for p in power.values())
            t0 += d
        totals[version] = t0
    summary = {"axis_energy_j": expected, "cycle_time_s": totals}
    logger.close(summary)
    return summary


def _read(path):
    return read_log(path, log_time_order=True)


def _by_topic(messages):
    by_topic: dict[str, list] = {}
    for topic, _, t_ns, data in messages:
        by_topic.setdefault(topic, []).append((t_ns, data))
    return by_topic


def test_channels_schemas_counts_and_energies(tmp_path):
    path = tmp_path / "run.mcap"
    rate = 1000.0
    summary = _run(path, rate)
    assert not [p for p in tmp_path.iterdir() if p.name != "run.mcap"]   # temp name renamed
    info, messages = _read(path)
    topics = {ch.topic: info.schemas[ch.schema_id].name for ch in info.channels.values()}
    assert topics == {"/segments": "offcut.Segment", "/toolpath": "foxglove.SceneUpdate",
                      "/summary": "offcut.Summary",
                      "/original/tool": "foxglove.SceneUpdate",
                      "/replanned/tool": "foxglove.SceneUpdate",
                      **{f"/{v}/{a}": "offcut.AxisState"
                         for v in ("original", "replanned") for a in "xyz"}}
    for ch in info.channels.values():
        schema = info.schemas[ch.schema_id]
        json_channel = schema.name in ("offcut.Segment", "offcut.Summary")
        assert ch.message_encoding == ("json" if json_channel else "protobuf")
        assert schema.encoding == ("jsonschema" if json_channel else "protobuf")
    assert info.statistics.message_count == len(messages)

    by_topic = _by_topic(messages)
    # the replanned traverse (0.35 s) at every sample in both versions, the rest (1.25 s) on the
    # 1 kHz grid: grid points 0.35 + 1 ms ... 1.6 s, plus the program's final sample
    full = int(round(0.35 / TS)) + 1
    decimated = math.floor(1.6 * rate + 1e-9) - math.floor(0.35 * rate + 1e-9)
    for v in ("original", "replanned"):
        for a in "xyz":
            samples = by_topic[f"/{v}/{a}"]
            assert len(samples) == full + decimated
            times = [t for t, _ in samples]
            assert times == sorted(times) and len(set(times)) == len(times)
            assert all(abs(d["t_s"] * 1e9 - t) < 1 for t, d in samples)   # log time = machine time
            assert all(d["current_d_a"] == 0.0 for _, d in samples)       # a DC axis
            # every value is the simulated one at that instant (floats to 7 digits)
            i = "xyz".index(a)
            refs = [(t0, _sim(dur, p.segment.start[i], p.segment.end[i], 1.0))
                    for t0, dur, (p, _, _) in zip((0.0, 0.35, 1.55), (0.35, 1.2, 0.05),
                                                  _program())]
            for t_ns, d in samples[::97]:
                k = d["segment"]
                t0, ref = refs[k]
                j = int(round((d["t_s"] - t0) / TS))
                assert d["position_mm"] == pytest.approx(ref.position_mm[j], abs=1e-9)
                assert d["speed_mm_s"] == pytest.approx(ref.speed_mm_s[j], rel=1e-6, abs=1e-6)
                assert d["line"] == [3, 4, 5][k]
        final = sum(by_topic[f"/{v}/{a}"][-1][1]["energy_j"] for a in "xyz")
        assert final == pytest.approx(summary["axis_energy_j"][v], rel=1e-12)
    # energy is cumulative across segments (monotone for positive power)
    xs = [d["energy_j"] for _, d in by_topic["/original/x"]]
    assert all(b >= a - 1e-12 for a, b in zip(xs, xs[1:]))

    segs = [d for _, d in by_topic["/segments"]]
    assert [s["line"] for s in segs] == [3, 4, 5]
    assert segs[0]["roles"] == {"x": "OT", "y": "OE", "z": "still"} and segs[0]["replanned"]
    assert segs[0]["text"] == "line 3 text"
    assert segs[2]["reason"] == "single-axis"
    assert segs[0]["energy_j"]["original"] == pytest.approx(17.0 * 0.35)
    assert segs[0]["energy_j"]["replanned"] == pytest.approx(12.0 * 0.35)
    assert sum(s["energy_j"]["original"] for s in segs) == pytest.approx(
        summary["axis_energy_j"]["original"])

    (t_scene, scene), = by_topic["/toolpath"]
    scene = as_dict(scene)
    assert t_scene == 0
    ids = [e["id"] for e in scene["entities"]]
    assert ids == ["original", "replanned"]
    lines = scene["entities"][1]["lines"]
    assert lines and all(ln["type"] == "LINE_STRIP" and len(ln["points"]) >= 2 for ln in lines)
    first = lines[0]["points"]
    assert (first[0]["x"], first[-1]["x"]) == pytest.approx((0.0, 0.04))   # metres
    # the tool marker: at the times of the axis channels, at the simulated position
    tool = by_topic["/replanned/tool"]
    assert [t for t, _ in tool] == [t for t, _ in by_topic["/replanned/x"]]
    t_ns, msg = tool[-1]
    sphere = as_dict(msg)["entities"][0]["spheres"][0]["pose"]["position"]
    assert (sphere["x"], sphere["y"], sphere["z"]) == pytest.approx((0.04, 0.03, 0.005))
    (_, summ), = by_topic["/summary"]
    assert summ["axis_energy_j"] == pytest.approx(summary["axis_energy_j"])


def test_lower_rate_decimates_every_channel(tmp_path):
    path = tmp_path / "slow.mcap"
    _run(path, 10.0, rapid_rate_hz=10.0)
    _, messages = _read(path)
    by_topic = _by_topic(messages)
    # grid 0, 0.1, ..., 1.6 s -> 17 samples, on the axis and the tool channels alike
    for topic in ("/original/x", "/replanned/z", "/original/tool", "/replanned/tool"):
        assert len(by_topic[topic]) == 17, topic


def test_full_rate_logs_every_sample_once(tmp_path):
    path = tmp_path / "full.mcap"
    _run(path, None)
    _, messages = read_log(path, topics=["/original/x"])
    xs = _by_topic(messages)["/original/x"]
    # every sample of the three segments, the shared instants between segments once
    n = sum(int(round(d / TS)) for d in (0.35, 1.2, 0.05)) + 1
    assert len(xs) == n
    assert len({t for t, _ in xs}) == n


def test_abort_leaves_nothing(tmp_path):
    path = tmp_path / "bad.mcap"
    with pytest.raises(RuntimeError):
        with McapLogger(path) as logger:
            planned, d, _ = _program()[0]
            logger.on_segment("original", planned, 0.0, {"x": _sim(d, 0, 1, 1.0)})
            raise RuntimeError("solver blew up")
    assert list(tmp_path.iterdir()) == []


def test_the_tool_spheres_follow_a_rapid_at_most_at_their_own_rate(tmp_path):
    """Default rates (20 Hz, replanned rapids at 1 kHz): the 0.35 s replanned traverse has its
    1 kHz samples on the axis channels, the spheres at most TOOL_MAX_RATE_HZ; elsewhere the two
    agree, and every sphere is at the time of an axis sample."""
    from energy.mcap_log import DEFAULT_RAPID_RATE_HZ, DEFAULT_RATE_HZ, TOOL_MAX_RATE_HZ
    path = tmp_path / "default.mcap"
    _run(path, DEFAULT_RATE_HZ, rapid_rate_hz=DEFAULT_RAPID_RATE_HZ)
    _, messages = _read(path)
    by_topic = _by_topic(messages)
    rapid_ns = 0.35e9
    for version in ("original", "replanned"):
        axis = [t for t, _ in by_topic[f"/{version}/x"]]
        tool = [t for t, _ in by_topic[f"/{version}/tool"]]
        assert set(tool) <= set(axis)
        in_rapid = [t for t in axis if t <= rapid_ns]
        tool_in_rapid = [t for t in tool if t <= rapid_ns]
        assert len(in_rapid) >= 0.35 * DEFAULT_RAPID_RATE_HZ
        assert 0.35 * TOOL_MAX_RATE_HZ - 1 <= len(tool_in_rapid) <= 0.35 * TOOL_MAX_RATE_HZ + 2
        assert [t for t in tool if t > rapid_ns] == [t for t in axis if t > rapid_ns]


def test_a_replanned_rapid_after_a_decimated_feed_is_logged_at_its_rate_from_its_start(tmp_path):
    """A 1.234 s feed at 20 Hz, then a 0.1 s replanned rapid at 1 kHz: the rapid's samples start
    at its first millisecond. The stream's "next grid point" was kept on the 20 Hz grid (1.25 s),
    so the rapid's first 16 ms — up to 50 ms of a rapid, its acceleration — were never logged."""
    from energy.mcap_log import DEFAULT_RAPID_RATE_HZ, DEFAULT_RATE_HZ
    feed = Feed(start=(0, 0, 5, 0, 0, 0), end=(40, 0, 5, 0, 0, 0), feed_mm_min=1945, line=3)
    rapid = Rapid(start=(40, 0, 5, 0, 0, 0), end=(0, 30, 5, 0, 0, 0), line=4)
    plan = RapidPlan(start_mm={}, end_mm={}, duration_s=0.1, roles={"x": "OT", "y": "OE"},
                     trajectories={}, copper_loss_j={}, conventional_duration_s=0.1)
    segs = [(PlannedSegment(index=0, segment=feed, conventional={}, duration_s=1.234, tool=1,
                            rapid_class=None, eligible=False, reason="", plan=None), 1.234),
            (PlannedSegment(index=1, segment=rapid, conventional={}, duration_s=0.1, tool=1,
                            rapid_class="traverse", eligible=True, reason="", plan=plan), 0.1)]
    path = tmp_path / "after_feed.mcap"
    logger = McapLogger(path, rate_hz=DEFAULT_RATE_HZ, rapid_rate_hz=DEFAULT_RAPID_RATE_HZ)
    for version in ("original", "replanned"):
        t0 = 0.0
        for planned, d in segs:
            seg = planned.segment
            logger.on_segment(version, planned, t0,
                              {a: _sim(d, seg.start[i], seg.end[i], 5.0) for i, a in enumerate("xy")})
            t0 += d
    logger.close({"cycle_time_s": {"original": 1.334, "replanned": 1.334}})
    by_topic = _by_topic(_read(path)[1])
    for version in ("original", "replanned"):
        times = np.array([t for t, _ in by_topic[f"/{version}/x"]]) / 1e9
        in_rapid = times[times > 1.234 + 1e-9]
        assert in_rapid[0] <= 1.234 + 1.0 / DEFAULT_RAPID_RATE_HZ + 1e-9, in_rapid[:3]
        assert len(in_rapid) >= 0.1 * DEFAULT_RAPID_RATE_HZ
        before = times[times <= 1.234 + 1e-9]
        assert len(before) <= 1.234 * DEFAULT_RATE_HZ + 2        # the feed stays decimated


def test_a_rotary_axis_has_its_position_and_speed_in_degrees_by_name(tmp_path):
    # /original/a stored degrees in fields named position_mm / speed_mm_s: a rotary axis's
    # channel has offcut.RotaryAxisState (the same fields and numbers, named _deg, _deg_s),
    # decoded here from the file's own schema as Foxglove decodes it; X keeps offcut.AxisState
    path = tmp_path / "rot.mcap"
    seg = Rapid(start=(0, 0, 5, 0, 0, 0), end=(10, 0, 5, 90, 0, 0), line=3)
    planned = PlannedSegment(index=0, segment=seg, conventional={}, duration_s=0.2, tool=1,
                             rapid_class=None, eligible=False, reason="single-axis", plan=None)
    logger = McapLogger(path, rate_hz=None, source_text=lambda n: "")
    for version in ("original", "replanned"):
        logger.on_segment(version, planned, 0.0, {"x": _sim(0.2, 0.0, 10.0, 1.0),
                                                  "a": _sim(0.2, 0.0, 90.0, 1.0)})
    logger.close({"axis_energy_j": {"original": 0.4, "replanned": 0.4}})
    info, messages = _read(path)
    topics = {ch.topic: info.schemas[ch.schema_id].name for ch in info.channels.values()}
    assert topics["/original/a"] == topics["/replanned/a"] == "offcut.RotaryAxisState"
    assert topics["/original/x"] == "offcut.AxisState"
    by_topic = _by_topic(messages)
    last_a = by_topic["/original/a"][-1][1]
    assert last_a["position_deg"] == pytest.approx(90.0, abs=1e-9)
    assert "position_mm" not in last_a and "speed_deg_s" in last_a
    assert by_topic["/original/x"][-1][1]["position_mm"] == pytest.approx(10.0, abs=1e-9)
