"""The per-motor-kind solver interface (planner.solver) and solving from several threads."""

from __future__ import annotations

import inspect
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import planner
from planner import dc_oe
from planner.errors import PlanRejected
from planner.machine import Axis
from planner.solver import MotorSolver, solver_for


def _params(fn):
    """The positional parameters (a solver may add keyword-only options)."""
    return [name for name, p in inspect.signature(fn).parameters.items()
            if name != "self" and p.kind != p.KEYWORD_ONLY]


@pytest.mark.parametrize("preset, axis", [("thesis-dc", "x"), ("thesis-pmsm-lab", "x")])
def test_every_motor_kind_has_a_solver_with_the_declared_interface(preset, axis):
    solver = solver_for(planner.load_machine(preset).axes[axis])
    assert isinstance(solver, MotorSolver)
    for name in ("min_steps", "estimate_steps", "solve_ot", "solve_oe"):
        assert _params(getattr(solver, name)) == _params(getattr(MotorSolver, name)), name
    assert 0.0 < solver.ESTIMATE_REL_ERROR < 0.5


def test_a_motor_kind_without_a_solver_is_a_rejection():
    class Stepper:
        kind = "stepper"
    with pytest.raises(PlanRejected, match="no solver for motor kind 'stepper'"):
        solver_for(Axis("x", Stepper(), 5.0))


def test_oe_solves_in_threads_equal_the_serial_ones():
    # nearly time-optimal OE moves: the fast path gives up and hands its relaxed iterate to the
    # active set; concurrent solves must not see each other's intermediate results
    machine = planner.load_machine("thesis-dc")
    axis, Ts = machine.axes["y"], machine.sample_time_s
    cases = [(26.560911963462452, 1877), (59.83825423930374, 3711)] * 2
    def solve(case):
        mm, N = case
        return dc_oe.solve_oe_states(axis, mm * axis.rad_per_mm, N, Ts, method="active-set")

    serial = [solve(c) for c in cases]
    with ThreadPoolExecutor(max_workers=4) as pool:
        threaded = list(pool.map(solve, cases))
    for (S1, U1, n1), (S2, U2, n2) in zip(serial, threaded):
        assert n1 == n2 == "oe-active-set"
        np.testing.assert_allclose(S2, S1, rtol=0, atol=1e-12)
