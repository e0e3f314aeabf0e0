"""The interface every per-motor-kind solver offers ``planner.rapid``, and the registry by kind.

A solver plans one axis's rest-to-rest move over a signed shaft distance on the grid of ``Ts``:
``min_steps`` is the exact OT horizon (the fewest steps within the limits), ``estimate_steps`` a
cheap estimate of it whose relative error is at most ``ESTIMATE_REL_ERROR`` (``planner.rapid``
searches exactly only the axes whose estimate is that close to the slowest), ``solve_ot`` the
optimal-time move in ``min_steps`` steps and ``solve_oe`` the optimal-energy move in a given number
of steps. They raise :class:`planner.errors.PlanRejected` for a move they cannot plan.

The registry names modules, imported on first use: loading a machine file must not load the QP
and NLP solvers.
"""

from __future__ import annotations

import importlib
from typing import Mapping, Protocol, runtime_checkable

from planner.errors import PlanRejected, Reason
from planner.machine import Axis
from planner.plan import AxisSolution


@runtime_checkable
class MotorSolver(Protocol):
    """What ``planner.rapid`` calls for an axis of one motor kind (a module or an object)."""

    ESTIMATE_REL_ERROR: float

    def min_steps(self, axis: Axis, distance_rad: float, Ts: float) -> int: ...

    def estimate_steps(self, axis: Axis, distance_rad: float, Ts: float) -> int: ...

    def solve_ot(self, axis: Axis, distance_rad: float, Ts: float) -> AxisSolution: ...

    def solve_oe(self, axis: Axis, distance_rad: float, n_steps: int, Ts: float
                 ) -> AxisSolution: ...


SOLVER_MODULES = {
    "dc": "planner.dc_solver",
    "pmsm": "planner.pmsm_ocp",
}


def solver_for(axis: Axis, solvers: "Mapping[str, MotorSolver] | None" = None) -> MotorSolver:
    """The solver of ``axis``'s motor kind (from ``solvers`` when it names one: benchmarks and
    tests put an alternative in); PlanRejected for a kind without one."""
    kind = axis.motor.kind
    if solvers and kind in solvers:
        return solvers[kind]
    name = SOLVER_MODULES.get(kind)
    if name is None:
        raise PlanRejected(f"axis {axis.name}: no solver for motor kind {kind!r}", Reason.SOLVE_FAILED)
    return importlib.import_module(name)
