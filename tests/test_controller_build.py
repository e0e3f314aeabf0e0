"""The batched trajectory building of the blended controllers against the per-segment path it
replaced.

Reference: :class:`_PerSegment` below, :class:`planner.controller._Lookahead` with the sampling it
had before :func:`planner.controller_kernels.build_segments`: every segment's trajectories built on
their own from the evaluated path with :func:`planner.conventional.moving_axes` (the inverse
dynamics of :mod:`planner.inverse_dynamics`, numpy) and ``with_standing``. The stream of every
LinuxCNC test program, and of the first segments of corpus programs, is run both ways on DC and
PMSM machines and both controllers: every item, every axis, every array, duration and rest flag
must be the same, bit for bit.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

import gcode
import planner
from gcode.motion import AXES
from planner import controller, conventional
from planner.conventional import axes_of, moving_axes, segment_trajectories, with_standing
from planner.controller import _EPS, _REST_MM_S, _evaluate
from planner.errors import MachineError
from planner.trajectory import AxisTrajectory, WindowedTrajectory

HERE = Path(__file__).resolve().parent
PROGRAMS = sorted((HERE / "linuxcnc_programs").glob("*.ngc"))
CORPUS = HERE.parent.parent / "shared" / "corpus"
LCNC = planner.load_machine(str(HERE / "linuxcnc_programs" / "lcnc-50.toml"))
FIELDS = ("t_s", "theta_rad", "omega_rad_s", "alpha_rad_s2", "current_a", "voltage_v",
          "position_mm", "speed_mm_s", "current_d_a", "voltage_d_v")


class _PerSegment(controller._Lookahead):
    """The lookahead planner with its former per-segment sampling (the oracle)."""

    def _emit(self) -> Iterator:
        """Yield the segments at the head of the program whose trajectory is final."""
        Ts = self.Ts
        while self.order:
            n = self.order[0]
            pend = self.segs[n]
            if pend.moving:
                if not pend.closed:
                    return
                t_end = self._end_time(n)
                if t_end is None:
                    return
                seg = pend.seg
                k0 = self.k
                rest0 = self._speed_at(k0 * Ts) <= _REST_MM_S
                rest1 = self._speed_at(t_end) <= _REST_MM_S
                # at a stop the last sample is on or after it (at rest, on the end point)
                k1 = int(math.ceil(t_end / Ts - 1e-9)) if rest1 else int(round(t_end / Ts))
                k1 = max(k1, k0)
                if self.prims and self.planned_end and k1 * Ts > self.planned_end[-1] + 1e-12:
                    return                 # its last sample needs the pieces after it
                if k1 == k0:
                    item = (seg, 0.0, {}, rest0, rest1)
                else:
                    item = (seg, (k1 - k0) * Ts, self._sample(seg, k0, k1), rest0, rest1)
                self.k = k1
            else:
                duration, trajs = segment_trajectories(self.m, pend.seg)
                steps = int(round(duration / Ts))
                self.k += steps
                self.t = max(self.t, self.k * Ts)     # the plan resumes on the grid after it
                self.buf = None
                item = (pend.seg, duration, trajs, True, True)
            self.order.pop(0)
            del self.segs[n]
            self._drop_planned()
            yield item

    def _sample(self, seg, k0: int, k1: int) -> "dict[str, AxisTrajectory]":
        """Segment ``seg``'s trajectories on samples ``k0..k1`` of the global grid."""
        Ts = self.Ts
        buf = self.buf
        if buf is None or not (buf[0] <= k0 and k1 <= buf[0] + buf[1].shape[1] - 1):
            # evaluate every sample the planned pieces decide, in one pass
            k_last = int(math.floor(self.planned_end[-1] / Ts + 1e-9)) if self.planned_end else k1
            buf = self.buf = (k0, *_evaluate(self._overlapping(k0 * Ts, max(k_last, k1) * Ts),
                                             np.arange(k0, max(k_last, k1) + 1) * Ts))
        lo, hi = k0 - buf[0], k1 - buf[0] + 1
        pos, vel, acc = buf[1][:, lo:hi], buf[2][:, lo:hi], buf[3][:, lo:hi]
        if self.edge is not None and self.edge[0] == k0:
            # the first sample is the previous segment's last: the same instant, the same values
            pos, vel, acc = pos.copy(), vel.copy(), acc.copy()
            _, pos[:, 0], vel[:, 0], acc[:, 0] = self.edge
        self.edge = (k1, pos[:, -1].copy(), vel[:, -1].copy(), acc[:, -1].copy())
        if any(abs(pos[k, -1] - pos[k, 0]) > _EPS for k in self.absent):
            axes_of(self.m, dict(zip(AXES, pos[:, 0])), dict(zip(AXES, pos[:, -1])),
                    f"the move at line {seg.line}")        # raises: names the axis
        first, last = pos[:, 0].tolist(), pos[:, -1].tolist()
        axes = [(axis, first[k], last[k]) for axis, k in self.rows]
        rows = [k for _, k in self.rows]
        sub, vsub = pos[rows], vel[rows]
        still = ((sub.max(axis=1) - sub.min(axis=1)) <= _EPS) & (np.abs(vsub).max(axis=1) <= _EPS)
        moving = [ax for ax, st in zip(axes, still.tolist()) if not st]
        n = k1 - k0
        if not moving:
            return with_standing(axes, {}, Ts, n)
        idx = [k for (_, k), st in zip(self.rows, still.tolist()) if not st]
        moved = moving_axes(moving, Ts, pos[idx] - pos[idx, :1], vel[idx], acc[idx])
        return with_standing(axes, moved, Ts, n)


def _stream(machine, segments, oracle: bool):
    conventional.clear_cache()          # the G00s of the independent mode come from its cache
    if not oracle:
        yield from controller.conventional_stream(machine, segments)
        return
    p = _PerSegment(machine)
    for seg in segments:
        yield from p.feed(seg)
    yield from p.finish()


def _kind(machine, kind):
    return dataclasses.replace(machine, controller=dataclasses.replace(machine.controller, kind=kind))


def _assert_same(machine, segments) -> int:
    """Both streams item by item; the number of sampled axis trajectories compared."""
    compared = 0
    for got, ref in itertools.zip_longest(_stream(machine, segments, False),
                                          _stream(machine, segments, True)):
        assert got is not None and ref is not None, "the streams differ in length"
        assert got[0] is ref[0]
        assert got[1] == ref[1] and got[3:] == ref[3:]
        assert list(got[2]) == list(ref[2])
        for name, tr in ref[2].items():
            g = got[2][name]
            # (a move longer than PIECE_STEPS comes out a window at a time: its whole arrays
            # built on access)
            assert type(g) is type(tr) or (type(g) is WindowedTrajectory
                                           and type(tr) is AxisTrajectory)
            for field in FIELDS:
                a, b = getattr(g, field), getattr(tr, field)
                if b is None:
                    assert a is None, field
                    continue
                assert a.shape == b.shape, field
                np.testing.assert_array_equal(a, b, err_msg=field)
            compared += 1
    return compared


MACHINES = {"lcnc-50": LCNC, **{name: planner.load_machine(name) for name in (
    "vmc-yaskawa-sgmsh", "thesis-dc", "thesis-pmsm-lab", "vmc-yaskawa-sgmsh-4axis")}}


@pytest.mark.parametrize("kind", ["linuxcnc", "grbl"])
@pytest.mark.parametrize("path", PROGRAMS, ids=lambda p: p.stem)
def test_build_matches_per_segment_on_linuxcnc_programs(path, kind):
    for machine in (LCNC, MACHINES["vmc-yaskawa-sgmsh"]):
        segments = list(gcode.interpret(str(path), dialect="linuxcnc"))
        assert _assert_same(_kind(machine, kind), segments) > 0


@pytest.mark.parametrize("name,count,machine", [
    ("raster3d_mb31_150k.nc", 3000, "thesis-dc"),
    ("raster3d_mb31_150k.nc", 1500, "vmc-yaskawa-sgmsh"),
    ("cambam_ordbot_handle_helical.nc", 600, "vmc-yaskawa-sgmsh"),
    ("linuxcnc_example_hole_circle.ngc", 0, "thesis-dc"),
    ("pcb2gcode_drill_g81_inch.ngc", 0, "lcnc-50"),
    ("raster3d_mb31_150k.nc", 800, "thesis-pmsm-lab"),          # viscous friction
    ("fourth_axis_projected_rotation.ngc", 600, "vmc-yaskawa-sgmsh-4axis"),   # a rotary axis
])
def test_build_matches_per_segment_on_corpus(name, count, machine):
    path = CORPUS / name
    if not path.exists():
        pytest.skip("../shared/corpus not present")
    segments = gcode.interpret(str(path))
    segments = list(itertools.islice(segments, count) if count else segments)
    assert _assert_same(_kind(MACHINES[machine], "linuxcnc"), segments) > 0


def test_a_move_of_an_axis_the_machine_has_not_fails_at_the_same_segment():
    path = CORPUS / "fourth_axis_projected_rotation.ngc"
    if not path.exists():
        pytest.skip("../shared/corpus not present")
    segments = list(itertools.islice(gcode.interpret(str(path)), 400))   # A moves from the 172nd
    machine = _kind(MACHINES["vmc-yaskawa-sgmsh"], "linuxcnc")        # no A axis
    outcomes = []
    for oracle in (False, True):
        count = 0
        with pytest.raises(MachineError) as err:
            for _ in _stream(machine, segments, oracle):
                count += 1
        outcomes.append((count, str(err.value)))
    assert outcomes[0] == outcomes[1]
    assert outcomes[0][0] < 172 and "moves axis a" in outcomes[0][1]


def test_built_arrays_are_read_only():
    """Segments share the buffers they are views of: nobody may write into one."""
    segments = list(gcode.interpret(str(HERE / "linuxcnc_programs" / "corners.ngc"),
                                    dialect="linuxcnc"))
    for _, _, trajs, _, _ in controller.conventional_stream(_kind(LCNC, "linuxcnc"), segments):
        for tr in trajs.values():
            with pytest.raises(ValueError):
                tr.current_a[0] = 1.0
