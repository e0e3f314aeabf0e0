"""The DC axis's solver as ``planner.solver.MotorSolver``: OT from ``planner.dc_ot``, OE from
``planner.dc_oe``."""

from __future__ import annotations

from planner.dc_oe import solve_oe
from planner.dc_ot import estimate_steps, min_steps, solve_ot

# The greedy pieces joined at their speed crossing, without the window LP, are within a step or
# two of the exact horizon (tests/test_dc_ot.py); 2 % covers short moves, where two steps are most.
ESTIMATE_REL_ERROR = 0.02

__all__ = ["ESTIMATE_REL_ERROR", "estimate_steps", "min_steps", "solve_oe", "solve_ot"]
