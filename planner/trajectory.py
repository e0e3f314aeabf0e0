"""Sampled per-axis trajectories: the data the planner produces and the simulator consumes.

A trajectory is one axis over one segment (or one rapid), sampled at the machine's planning step
``Ts``: ``n + 1`` samples from ``t = 0`` to ``t = n·Ts`` (both ends included; a standing axis has
the same shape with constant position). Conventional (G00/G01/G02/G03 as the machine moves today) and
OT/OE trajectories have the same shape, so the simulator and the report never care where one came
from. All fields are 1-D float64 numpy arrays of equal length.

Motor-side and axis-side quantities both appear: the planner works in motor units (rad, rad/s, A, V),
the G-code world in mm. ``position_mm = theta_rad / (2π) · mm_per_rev`` (for a rotary axis, degrees
per motor revolution instead of mm).

For a PMSM axis, ``current_a`` / ``voltage_v`` are the q-axis (torque-producing) components and
``current_d_a`` / ``voltage_d_v`` the d-axis ones; ``omega_rad_s`` / ``theta_rad`` stay *mechanical*
(electrical = mechanical · poles / 2). For a DC axis the d-components are zeros.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

#: A segment longer than this many steps is handed on as :class:`WindowedTrajectory` objects and
#: simulated in pieces of this many steps (3.3 s at 10 kHz): memory does not grow with a segment's
#: duration. Measured on a 120 s feed and an arc (three axes): the audit's peak of traced memory
#: 26 MB with pieces of 2^15 steps, 42 MB with 2^16, 24 MB with 2^14 (whole: ~1.5 GB).
PIECE_STEPS = 1 << 15


@dataclass(slots=True)
class AxisTrajectory:
    t_s: np.ndarray               # s, from 0
    theta_rad: np.ndarray          # motor shaft angle (mechanical), rad, absolute
    omega_rad_s: np.ndarray        # motor shaft speed (mechanical), rad/s
    alpha_rad_s2: np.ndarray       # motor shaft acceleration, rad/s²
    current_a: np.ndarray          # armature current (DC) / q-axis current (PMSM), A
    voltage_v: np.ndarray          # armature voltage (DC) / q-axis voltage (PMSM), V
    position_mm: np.ndarray        # axis position, mm (deg for rotary axes)
    speed_mm_s: np.ndarray         # axis speed, mm/s (deg/s)
    current_d_a: "np.ndarray | None" = None   # PMSM d-axis current, A (None for DC)
    voltage_d_v: "np.ndarray | None" = None   # PMSM d-axis voltage, V (None for DC)

    @property
    def speed(self) -> np.ndarray:
        """Alias of ``speed_mm_s`` (the name the planner issue uses)."""
        return self.speed_mm_s

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1]) if len(self.t_s) else 0.0

    @property
    def samples(self) -> int:
        return len(self.t_s)

    def window(self, lo: int, hi: int) -> "AxisTrajectory":
        """Samples ``lo..hi`` (both included) as views; ``t_s`` still from the segment's start."""
        def cut(a):
            return None if a is None else a[lo:hi + 1]
        return AxisTrajectory(*(cut(getattr(self, name)) for name in ARRAY_FIELDS))


#: the array fields of :class:`AxisTrajectory`, in its order
ARRAY_FIELDS = ("t_s", "theta_rad", "omega_rad_s", "alpha_rad_s2", "current_a", "voltage_v",
                "position_mm", "speed_mm_s", "current_d_a", "voltage_d_v")


class TrajectoryBlock:
    """The references of consecutive segments in one array (what the blended controllers build for
    a stretch of the path at once, ``planner.controller``): ``arrays`` is 8 × axes × samples (θ
    rad, ω rad/s, α rad/s², current A, voltage V, position mm, speed mm/s, d-axis voltage V of
    each axis of ``names``, ``pmsm`` saying which are PMSMs), each segment's samples one
    contiguous run of its columns; ``t_grid`` is ``t_s`` from 0 for the longest of the segments.
    A segment's :class:`BlockTrajectories` builds its :class:`AxisTrajectory` objects only when
    someone asks for them."""

    __slots__ = ("names", "pmsm", "arrays", "t_grid", "_rows")

    def __init__(self, names: tuple, pmsm: tuple, arrays: np.ndarray, t_grid: np.ndarray):
        self.names, self.pmsm, self.arrays, self.t_grid = names, pmsm, arrays, t_grid
        self._rows = None

    def _axis_rows(self) -> list:
        """Per axis: its name, PMSM or not, its 1-D rows of ``arrays`` and its ``current_d_a``
        row (zeros; None for a DC axis)."""
        if self._rows is None:
            zeros = None
            if any(self.pmsm):
                zeros = np.zeros(self.arrays.shape[2])
                zeros.flags.writeable = False
            self._rows = [(name, d, *self.arrays[:, q], zeros if d else None)
                          for q, (name, d) in enumerate(zip(self.names, self.pmsm))]
        return self._rows

    def trajectories(self, off: int, samples: int) -> "dict[str, AxisTrajectory]":
        """The :class:`AxisTrajectory` of every axis over the segment of ``samples`` samples from
        column ``off`` (views)."""
        t = self.t_grid[:samples]
        w = slice(off, off + samples)
        return {name: AxisTrajectory(t, r0[w], r1[w], r2[w], r3[w], r4[w], r5[w], r6[w],
                                     zd[w] if d else None, r7[w] if d else None)
                for name, d, r0, r1, r2, r3, r4, r5, r6, r7, zd in self._axis_rows()}


class BlockTrajectories(Mapping):
    """``{axis: AxisTrajectory}`` of one segment of a :class:`TrajectoryBlock` (columns ``off`` ..
    ``off + samples − 1``), the objects made on first access."""

    __slots__ = ("block", "off", "samples", "_axes")

    def __init__(self, block: TrajectoryBlock, off: int, samples: int):
        self.block, self.off, self.samples, self._axes = block, off, samples, None

    def _built(self) -> "dict[str, AxisTrajectory]":
        axes = self._axes
        if axes is None:
            axes = self._axes = self.block.trajectories(self.off, self.samples)
        return axes

    def __getitem__(self, name: str) -> AxisTrajectory:
        return self._built()[name]

    def __iter__(self):
        return iter(self.block.names)

    def __len__(self) -> int:
        return len(self.block.names)

    def __contains__(self, name) -> bool:
        return name in self.block.names

    def __repr__(self) -> str:
        return f"BlockTrajectories({list(self.block.names)}, samples={self.samples})"


class _Steps:
    """``samples`` and ``duration_s`` of a trajectory held by its step count ``n_steps`` and step
    ``Ts_s`` rather than by arrays."""

    __slots__ = ()

    @property
    def samples(self) -> int:
        return self.n_steps + 1

    @property
    def duration_s(self) -> float:
        return self.n_steps * self.Ts_s


class WindowedTrajectory(_Steps):
    """An axis over a long segment, its samples made a window at a time rather than held: a 55 s
    feed at 10 kHz is 550k samples per array, ~35 MB per axis. ``source(lo, hi)`` gives every
    axis of the segment over samples ``lo..hi`` (both included, ``t_s`` from the segment's start)
    as :class:`AxisTrajectory` objects, the same values as the whole segment's at those samples;
    the axes of one segment share the source, which keeps its last window so that they are
    evaluated together. The simulator runs such a reference in pieces (``energy.simulate``,
    ``energy.pipeline``). The whole-array attributes are there for anyone who wants them, built on
    access (and costing the memory this class avoids)."""

    __slots__ = ("name", "n_steps", "Ts_s", "source", "pmsm")

    def __init__(self, name: str, n_steps: int, Ts_s: float, source, pmsm: bool = False):
        self.name, self.n_steps, self.Ts_s, self.source, self.pmsm = name, n_steps, Ts_s, source, pmsm

    def window(self, lo: int, hi: int) -> AxisTrajectory:
        return self.source(lo, hi)[self.name]

    def whole(self) -> AxisTrajectory:
        return self.window(0, self.n_steps)

    def __getattr__(self, name: str):
        if name in ARRAY_FIELDS or name == "speed":
            return getattr(self.whole(), name)
        raise AttributeError(name)


class WindowSource:
    """The shared ``source`` of a segment's :class:`WindowedTrajectory` objects: ``evaluate(lo,
    hi)`` -> {axis: AxisTrajectory}, the last window kept."""

    __slots__ = ("evaluate", "_last")

    def __init__(self, evaluate):
        self.evaluate = evaluate
        self._last = None

    def __call__(self, lo: int, hi: int) -> "dict[str, AxisTrajectory]":
        if self._last is None or self._last[0] != (lo, hi):
            self._last = ((lo, hi), self.evaluate(lo, hi))
        return self._last[1]


@dataclass(frozen=True, slots=True)
class StandingTrajectory(_Steps):
    """An axis standing still for ``n_steps`` steps of ``Ts_s`` (a dwell, a tool change), held by
    its constants rather than by samples: a ten-hour dwell at 10 kHz would be 360 M samples per
    array. The simulator treats it in closed form (``energy.simulate``); the array attributes of
    :class:`AxisTrajectory` are there for anyone who wants them, built on access (the constant
    ones as zero-stride read-only views, so only ``t_s`` costs memory)."""
    Ts_s: float
    n_steps: int
    hold_theta_rad: float          # motor shaft angle held, rad
    hold_position_mm: float        # axis position held, mm (deg for rotary axes)
    hold_current_a: float          # armature / q-axis current held (against gravity), A
    hold_voltage_v: float          # armature / q-axis voltage at rest (R·i), V
    pmsm: bool = False             # d-axis arrays present (zeros), as for a PMSM AxisTrajectory

    def _const(self, value: float) -> np.ndarray:
        return np.broadcast_to(np.float64(value), (self.samples,))

    @property
    def t_s(self) -> np.ndarray:
        return np.arange(self.samples, dtype=float) * self.Ts_s

    @property
    def theta_rad(self) -> np.ndarray:
        return self._const(self.hold_theta_rad)

    @property
    def omega_rad_s(self) -> np.ndarray:
        return self._const(0.0)

    @property
    def alpha_rad_s2(self) -> np.ndarray:
        return self._const(0.0)

    @property
    def current_a(self) -> np.ndarray:
        return self._const(self.hold_current_a)

    @property
    def voltage_v(self) -> np.ndarray:
        return self._const(self.hold_voltage_v)

    @property
    def position_mm(self) -> np.ndarray:
        return self._const(self.hold_position_mm)

    @property
    def speed_mm_s(self) -> np.ndarray:
        return self._const(0.0)

    @property
    def speed(self) -> np.ndarray:
        return self.speed_mm_s

    @property
    def current_d_a(self) -> "np.ndarray | None":
        return self._const(0.0) if self.pmsm else None

    @property
    def voltage_d_v(self) -> "np.ndarray | None":
        return self._const(0.0) if self.pmsm else None

    def steps(self, n_steps: int) -> "StandingTrajectory":
        """The same stand-still over ``n_steps`` steps (a chunk of it)."""
        return StandingTrajectory(self.Ts_s, n_steps, self.hold_theta_rad, self.hold_position_mm,
                                  self.hold_current_a, self.hold_voltage_v, self.pmsm)

    def sampled(self) -> AxisTrajectory:
        """The same reference as an :class:`AxisTrajectory` of ``samples`` samples (owning arrays)."""
        d = np.zeros(self.samples) if self.pmsm else None
        return AxisTrajectory(self.t_s, np.array(self.theta_rad), np.zeros(self.samples),
                              np.zeros(self.samples), np.array(self.current_a),
                              np.array(self.voltage_v), np.array(self.position_mm),
                              np.zeros(self.samples), current_d_a=d,
                              voltage_d_v=None if d is None else d.copy())
