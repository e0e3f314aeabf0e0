"""The MCAP log of a real audit: what Foxglove would show matches the report's numbers."""

from __future__ import annotations

import pytest

from mcap_read import read_log
from tests.conftest import SAMPLES


def test_log_of_a_sample_matches_the_summary(tmp_path):
    try:
        from energy.pipeline import audit
        from planner.replan import replan  # noqa: F401
    except Exception as exc:
        pytest.skip(f"pipeline not available yet ({exc!r:.80})")
    from energy.mcap_log import McapLogger
    from gcode.source import Source

    path = SAMPLES / "pocket_adaptive.ngc"
    src = Source.from_path(path)
    log = tmp_path / "pocket.mcap"
    logger = McapLogger(log, rate_hz=200, rapid_rate_hz=2000, source_text=src.line_text)
    result = audit(path, "thesis-dc", on_segment=logger.on_segment, keep_top=0)
    logger.close(result.summary)
    s = result.summary

    last: dict[str, dict] = {}
    counts: dict[str, int] = {}
    segments = []
    info, _ = read_log(log, topics=["/summary"])
    schemas = {ch.topic: info.schemas[ch.schema_id].name for ch in info.channels.values()}
    _, messages = read_log(log, topics=[t for t in schemas if not t.endswith("/tool")],
                           log_time_order=True)
    for topic, _, _, data in messages:
        counts[topic] = counts.get(topic, 0) + 1
        if topic == "/segments":
            segments.append(data)
        elif topic.count("/") == 2:
            last[topic] = data
    axes = sorted(result.machine.axes)
    for version in ("original", "replanned"):
        for a in axes:
            assert schemas[f"/{version}/{a}"] == "offcut.AxisState"
        logged = sum(last[f"/{version}/{a}"]["energy_j"] for a in axes)
        assert logged == pytest.approx(s["axis_energy_j"][version], rel=1e-9, abs=1e-9)
        # the replanned rapids at 2 kHz, the rest at 200 Hz, plus the exact final sample
        rapid_s = sum(r.duration_original_s if version == "original" else r.duration_replanned_s
                      for r in result.segments if r.replanned)
        # stand-stills are the settling samples and the end point: at most 200 Hz
        still_s = sum(r.duration_original_s for r in result.segments
                      if r.kind in ("dwell", "tool_change"))
        moving_s = s["cycle_time_s"][version] - rapid_s - still_s
        n = counts[f"/{version}/{axes[0]}"]
        slack = 2 * s["replanned_rapids"] + 2
        # the decimation to 200 Hz picks on a clock across segments: ~0.2 % fewer than 200 per
        # second of motion (measured 28 of 18271; a settled stand-still no longer adds 0.4 s of
        # samples to make up for them)
        assert (rapid_s * 2000 + moving_s * 200) * 0.995 - slack <= n
        assert n <= rapid_s * 2000 + (moving_s + still_s) * 200 + slack
        assert last[f"/{version}/{axes[0]}"]["t_s"] == pytest.approx(s["cycle_time_s"][version])
    assert schemas["/toolpath"] == "foxglove.SceneUpdate"
    assert len(segments) == len([r for r in result.segments
                                 if r.duration_original_s > 0 or r.duration_replanned_s > 0])
    replanned = [m for m in segments if m["replanned"]]
    assert len(replanned) == s["replanned_rapids"]
    assert all(m["text"] == src.line_text(m["line"]) for m in segments)
    assert sum(m["energy_j"]["replanned"] for m in segments) == \
        pytest.approx(s["axis_energy_j"]["replanned"], rel=1e-9)


def test_a_tool_change_after_a_move_is_logged_though_each_axis_settles_in_its_own_time(tmp_path):
    """A stand-still comes from the simulator as each axis's settling samples and its end point;
    the axes settle at different times after an unequal move, and the log puts them on one grid
    (the cumulative energies still end on the summary's)."""
    import numpy as np

    from energy.mcap_log import McapLogger
    from energy.pipeline import audit
    from gcode.source import Source

    src = Source.from_text("G21 G90\nG0 Z5\nG0 X30 Y0.5\nM6 T2\nG0 X0 Y0\nM2\n", "tc.ngc")
    grids = []

    log = tmp_path / "tc.mcap"
    logger = McapLogger(log, rate_hz=None, rapid_rate_hz=None)

    def on_segment(version, planned, t0_s, sims):
        if planned.segment.kind == "tool_change":
            grids.append({a: len(s.t_s) for a, s in sims.items()})
        logger.on_segment(version, planned, t0_s, sims)

    result = audit(src, "thesis-dc", on_segment=on_segment, keep_top=0)
    logger.close(result.summary)
    assert any(len(set(g.values())) > 1 for g in grids)       # the case this test is about
    _, messages = read_log(log, log_time_order=True)
    times: dict[str, list] = {}
    last: dict[str, dict] = {}
    for topic, _, t_ns, data in messages:
        if topic.count("/") == 2 and not topic.endswith("/tool"):
            times.setdefault(topic, []).append(t_ns)
            last[topic] = data
    for version in ("original", "replanned"):
        stamps = {a: times[f"/{version}/{a}"] for a in "xyz"}
        assert stamps["x"] == stamps["y"] == stamps["z"]          # one grid for every axis
        assert np.all(np.diff(stamps["x"]) > 0)
        logged = sum(last[f"/{version}/{a}"]["energy_j"] for a in "xyz")
        assert logged == pytest.approx(result.summary["axis_energy_j"][version], rel=1e-9)
