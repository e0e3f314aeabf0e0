"""The PMSM solvers' re-simulation check and its tolerances: a planned move, re-simulated on the
nonlinear model (``planner.pmsm_model``), must stay inside the physical current and voltage circles
and end on target at rest. Shared by the NLP (``planner.pmsm_ocp``) and the fast paths
(``planner.pmsm_fast``, ``planner.pmsm_linear``)."""

from __future__ import annotations

import numpy as np

from planner.errors import PlanRejected, Reason
from planner.pmsm_model import PMSMParams

FINE_SUBSTEPS = 4               # RK4 steps per Ts in the re-simulation
CURRENT_MARGIN_REL = 2e-3       # the NLP keeps |i| this far inside the limits: between its
                                # checkpoints and from RK4 error the true current bulges ~1e-3
CURRENT_TOL_REL = 1e-6          # re-simulated |i| <= I_max (1 + this), as planner.rapid checks
VOLTAGE_TOL_REL = 1e-6
END_TOL_REL = 2e-3              # end-angle error of the re-simulation, fraction of the distance
END_TOL_ABS_E_RAD = 0.02        # ... or this many electrical rad, whichever is larger


def check_resimulation(p: PMSMParams, theta_e: float, X: np.ndarray, vd, vq, i_hold: float) -> None:
    """Re-simulation checks against the *physical* limits, the circles |i| <= I_max (6.16) and
    |v| <= V_dc/√3 (6.19): the polygon/hexagon of the NLP lie inside them, and between the NLP's
    checkpoints the re-simulated current may leave the polygon by a hair (e.g. i_d = +0.05 A while
    |i| stays well inside the circle). End on target at rest."""
    ci = float(np.max(np.hypot(X[:, 0], X[:, 1]) - p.I_max_a, initial=0.0))
    if ci > CURRENT_TOL_REL * p.I_max_a:
        raise PlanRejected(f"PMSM re-simulation exceeds the current limit by {ci:.3g} A "
                           f"(I_max {p.I_max_a:g} A)", Reason.CURRENT_LIMIT,
                           value=p.I_max_a + ci, limit=p.I_max_a)
    cv = float(np.max(np.hypot(vd, vq) - p.V_max_v, initial=0.0))
    if cv > VOLTAGE_TOL_REL * p.V_max_v:
        raise PlanRejected(f"PMSM input exceeds the voltage limit by {cv:.3g} V", Reason.VOLTAGE_LIMIT,
                           value=p.V_max_v + cv, limit=p.V_max_v)
    err = abs(X[-1, 3] - theta_e)
    if err > max(END_TOL_REL * theta_e, END_TOL_ABS_E_RAD):
        raise PlanRejected(f"PMSM re-simulation ends {err:.3g} rad (electrical) off target",
                           Reason.OFF_TARGET)
    if abs(X[-1, 2]) > max(1e-2 * p.base_speed_e, 1.0) or abs(X[-1, 1] - i_hold) > 0.05 * p.I_max_a:
        raise PlanRejected("PMSM re-simulation does not end at rest", Reason.OFF_TARGET)
