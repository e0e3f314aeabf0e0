"""Speed of the output side: the annotating emitter and the MCAP logger, each against its floor.

    .venv/bin/python bench/bench_outputs.py [LINES]

- emitter: ``gcode.emit.emit_lines`` + ``write_atomic`` on a CAM-style program of LINES lines
  (default 1,000,000) with a note on every rapid, against the floor of reading and writing the same
  bytes line by line (``Source.lines()`` + one write per line).
- MCAP: ``McapLogger.on_segment`` on simulated-looking segments (3 axes x 2 versions, 10 kHz):
  axis-samples/s at the full rate, and MB and seconds per hour of machining at the default rate,
  each against the JSON logger it replaced (loaded from git, same segments, same run).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from energy.mcap_log import McapLogger  # noqa: E402
from gcode.emit import detect_style, emit_lines, write_atomic  # noqa: E402
from gcode.motion import Rapid  # noqa: E402
from gcode.source import Source  # noqa: E402


def program(lines: int) -> bytes:
    rng = np.random.default_rng(1)
    out = ["(bench program)", "G21 G90 G94", "G0 Z5."]
    k = 0
    while len(out) < lines - 1:
        x, y = rng.uniform(-100, 100, 2)
        if k % 5 == 0:
            out.append(f"G0 X{x:.3f} Y{y:.3f}")
        else:
            out.append(f"G1 X{x:.3f} Y{y:.3f} F1200.")
        k += 1
    out.append("M30")
    return ("\n".join(out) + "\n").encode()


def bench_emitter(lines: int) -> None:
    raw = program(lines)
    src = Source.from_bytes(raw, "bench.ngc")
    notes = {n: "offcut: traverse OT x OE y, 0.120 s -> 0.118 s, 5.10 J -> 3.90 J"
             for n, text, _ in src.lines() if text.startswith("G0 X")}
    with tempfile.TemporaryDirectory() as tmp:
        floor_path = Path(tmp) / "copy.ngc"
        t = time.perf_counter()
        with open(floor_path, "wb") as fh:
            for _, _, line in src.lines():
                fh.write(line)
        floor = time.perf_counter() - t
        t = time.perf_counter()
        style = detect_style(src.lines())
        write_atomic(Path(tmp) / "out.ngc",
                     (b for b, _ in emit_lines(src.lines(), notes=notes, style=style,
                                               header=["offcut bench"])))
        ours = time.perf_counter() - t
        size = os.path.getsize(Path(tmp) / "out.ngc")
    print(f"emitter  {lines:,} lines, {len(notes):,} notes: {lines / ours / 1e3:,.0f} k lines/s "
          f"({ours:.2f} s, {size / 1e6:.1f} MB out); floor (read+write lines) "
          f"{lines / floor / 1e3:,.0f} k lines/s; ratio floor/ours {ours / floor:.2f}")


def _baseline_logger():
    """The JSON logger this one replaced (``energy/mcap_log.py`` at the commit named by
    OFFCUT_MCAP_BASELINE, default ``c84b856``), loaded from git as a module of its own."""
    import importlib.util
    import subprocess
    rev = os.environ.get("OFFCUT_MCAP_BASELINE", "c84b856")
    root = Path(__file__).resolve().parent.parent
    try:
        text = subprocess.run(["git", "show", f"{rev}:energy/mcap_log.py"], cwd=root, check=True,
                              capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    folder = Path(tempfile.mkdtemp())
    path = folder / "mcap_log_baseline.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("mcap_log_baseline", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module           # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module.McapLogger


def _segments(seconds: float, seg_s: float, replanned_every: int):
    """Simulated-looking segments (3 axes, 10 kHz): every ``replanned_every``-th a replanned
    rapid (logged at its own rate), the rest feeds."""
    ts = 1e-4
    n = int(round(seg_s / ts)) + 1
    t = np.arange(n) * ts
    sim = SimpleNamespace(t_s=t, position_mm=np.sin(t), speed_mm_s=np.cos(t),
                          current_a=np.sin(3 * t), voltage_v=np.cos(3 * t), power_w=np.ones(n),
                          energy_j=t.copy(), current_d_a=None, voltage_d_v=None)
    sims = {a: sim for a in "xyz"}
    out = []
    for k in range(int(seconds / seg_s)):
        rapid = replanned_every and k % replanned_every == 0
        seg = Rapid(start=(0.0,) * 6, end=(1.0,) * 6, line=k + 1)
        plan = SimpleNamespace(duration_s=seg_s, roles={}) if rapid else None
        out.append((SimpleNamespace(index=k, line=k + 1, segment=seg, tool=None,
                                    rapid_class="traverse" if rapid else None, eligible=bool(rapid),
                                    reason="", plan=plan, duration_s=seg_s), k * seg_s, sims))
    return out


def _log(logger, segments) -> "tuple[float, int]":
    """(CPU s, messages): CPU time, the machine being shared (wall time is printed beside)."""
    start = time.process_time()
    for planned, t0, sims in segments:
        for version in ("original", "replanned"):
            logger.on_segment(version, planned, t0, sims)
    logger.close({})
    return time.process_time() - start, sum(s.count for s in logger._streams.values())


def bench_mcap(seconds: float = 20.0) -> None:
    """Full rate and default rate, this logger against the baseline (same segments, same run)."""
    from energy.mcap_log import DEFAULT_RATE_HZ
    baseline = _baseline_logger()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "b.mcap"
        segs = _segments(seconds, 0.25, replanned_every=0)
        axis_samples = 2 * 3 * sum(len(s["x"].t_s) - 1 for _, _, s in segs)
        ours_t, ours_n = _log(McapLogger(out, rate_hz=None), segs)
        ours_mb = os.path.getsize(out) / 1e6
        line = (f"mcap full rate, {seconds:g} s of machine time (3 axes x 2 versions, 10 kHz): "
                f"{axis_samples / ours_t / 1e6:.2f} M axis-samples/s ({ours_n:,} messages incl. "
                f"tool, {ours_t:.2f} s CPU, {ours_mb:.0f} MB)")
        if baseline is not None:
            base_t, base_n = _log(baseline(out, rate_hz=1e4), segs)
            line += (f"; baseline JSON logger at 10 kHz: {axis_samples / base_t / 1e6:.2f} M "
                     f"axis-samples/s ({os.path.getsize(out) / 1e6:.0f} MB); "
                     f"ratio {base_t / ours_t:.1f}x")
        print(line)
        hour = 120.0                       # 2 min of machining, scaled to an hour
        segs = _segments(hour, 0.25, replanned_every=20)
        ours_t, ours_n = _log(McapLogger(out), segs)
        mb_h = os.path.getsize(out) / 1e6 * 3600 / hour
        line = (f"mcap default ({DEFAULT_RATE_HZ:g} Hz, 1 rapid in 20 replanned at its own "
                f"rate): {mb_h:.1f} MB per hour of machining, {ours_t * 3600 / hour:.1f} s CPU "
                f"of logging per hour")
        if baseline is not None:
            base_t, _ = _log(baseline(out, rate_hz=1000.0), segs)
            line += (f"; baseline (1 kHz JSON, its default): "
                     f"{os.path.getsize(out) / 1e6 * 3600 / hour:.0f} MB/h, "
                     f"{base_t * 3600 / hour:.0f} s/h")
        print(line)


if __name__ == "__main__":
    bench_emitter(int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000)
    bench_mcap()
