"""The PMSM solvers' fast paths, each answer checked on the nonlinear model before it is used.

``planner.pmsm_ocp``'s public functions ask here first and solve the NLP only when this returns
None:

* **OT:** the phase-plane construction of :mod:`planner.pmsm_phase` (field weakening, polygon
  limits), else the certified i_d = 0 move of :mod:`planner.pmsm_linear`.
* **OE:** the i_d = 0 QP optimum of :mod:`planner.pmsm_linear` when no voltage limit is active
  (then it is the optimum of the full problem: i_d only adds copper loss); else the field-weakening
  optimum by sequential convex programming (:mod:`planner.pmsm_scp`), started from that i_d = 0
  move or from the axis's own OT move. On slow moves of an axis with static friction the SCP
  polishes the i_d = 0 move too (:data:`POLISH_COULOMB_SHARE`): the QP's DC model has constant
  Coulomb friction, the PMSM model's fades out near rest. When neither certifies a move and the
  axis's own OT move takes exactly the horizon (it ties with the OT axis), that move
  (:func:`ot_at_horizon`).

Check of a constructed move (held d and q voltages): re-simulated from rest by
:func:`planner.pmsm_model.simulate_zoh` (an integration independent of the construction's own),
the same states within ``CONSISTENCY_REL``; current inside the circle at every sample and inside
the polygon within the NLP's margin; voltages inside the hexagon (6.36); no reversal of the
motion (``REVERSE_TOL_E_RAD``); on target at rest (the NLP's checks,
``planner.pmsm_check.check_resimulation``). Results are cached per axis, |distance| (1e-9 rad), direction, Ts
(and N for OE): CAM programs repeat their moves.
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict

import numpy as np

from planner.machine import Axis
from planner.pmsm_linear import VerifiedMove, linear_move, oe_start, within_caps
from planner.pmsm_check import CURRENT_MARGIN_REL, FINE_SUBSTEPS, VOLTAGE_TOL_REL, check_resimulation
from planner.pmsm_model import (COULOMB_EPS_E_RAD_S, PMSMParams, current_violation,
                                holding_current_a, params_of, simulate_zoh, voltage_violation)

CONSISTENCY_REL = 1e-6          # re-simulated states vs constructed ones, relative to the scale
LIMIT_TOL_REL = 1e-6
REVERSE_TOL_E_RAD = 1e-6       # the re-simulated angle may fall this far (electrical rad) below its
                                # running maximum: 4e-7 mm on the mill, 5e-7 mm on the lab, inside
                                # planner.rapid's monotone check (1e-6 mm), which every plan passes
                                # too. A bound on ω (-1e-7 x base speed) failed converged SCP OEs of
                                # slow Z moves whose speed dipped to -1e-3 rad/s in one step at
                                # an end (a creep of 1e-7 rad); at 1e-9 an OT went to the NLP for 7 s
POLISH_COULOMB_SHARE = 0.15    # i_d = 0 OE moves slower than this (coulomb_overstated) are also
                                # solved by the SCP: on the mill's bench moves the share was 0.19-0.39
                                # where the QP's copper was 0.24-1.1 % over the NLP's (SCP: < 0.2 %),
                                # below 0.17 on all the others (at most +0.21 %)
CACHE_SIZE = 1024
ENABLED = True                  # False: every answer from the NLP (benchmarks' baseline)

_OT: "OrderedDict[tuple, VerifiedMove | None]" = OrderedDict()
_OE: "OrderedDict[tuple, VerifiedMove | None]" = OrderedDict()


def clear_caches() -> None:
    """Forget the verified fast moves."""
    _OT.clear()
    _OE.clear()


def _remember(cache: OrderedDict, key, value):
    cache[key] = value
    while len(cache) > CACHE_SIZE:
        cache.popitem(last=False)
    return value


def _frame(axis: Axis, distance_rad: float) -> "tuple[PMSMParams, float, float]":
    """The axis's numbers, the electrical distance rounded as the caches key it (the move is
    solved for the key, so a cached answer does not depend on which move solved it first) and
    the direction."""
    p = params_of(axis)
    return p, round(abs(distance_rad) * p.pole_pairs, 9), (1.0 if distance_rad >= 0 else -1.0)


def ot_move(axis: Axis, distance_rad: float, Ts: float) -> "VerifiedMove | None":
    """The verified fast OT move over the signed shaft angle ``distance_rad``, or None."""
    p, theta_e, direction = _frame(axis, distance_rad)
    if theta_e == 0.0 or not ENABLED:
        return None
    key = (p, theta_e, direction, float(Ts))
    if key in _OT:
        return _OT[key]
    from planner import pmsm_phase
    mv = pmsm_phase.phase_ot(p, theta_e, direction, Ts)
    out = verify_held(p, theta_e, direction, mv.X, mv.U, Ts) if mv is not None else None
    if out is None:
        out = linear_move(axis, p, theta_e, direction, Ts)
    return _remember(_OT, key, out)


def oe_move(axis: Axis, distance_rad: float, n_steps: int, Ts: float) -> "VerifiedMove | None":
    """The verified fast OE move in exactly ``n_steps``, or None."""
    p, theta_e, direction = _frame(axis, distance_rad)
    if theta_e == 0.0 or not ENABLED:
        return None
    key = (p, theta_e, direction, float(Ts), int(n_steps))
    if key not in _OE:
        out = linear_move(axis, p, theta_e, direction, Ts, int(n_steps))
        if out is None:
            out = (scp_move(axis, p, theta_e, direction, int(n_steps), Ts)
                   or ot_at_horizon(axis, distance_rad, int(n_steps), Ts))
        elif coulomb_overstated(p, out.X[:, 2]) >= POLISH_COULOMB_SHARE:
            # the i_d = 0 QP's DC model brakes with the full Coulomb torque at every speed; the
            # PMSM's fades below ~ε (pmsm_model): on slow moves the QP pays current for friction
            # that is not there. The SCP solves the nonlinear model itself: the cheaper of the two
            polished = scp_move(axis, p, theta_e, direction, int(n_steps), Ts)
            if polished is not None and polished.copper_loss_j < out.copper_loss_j:
                out = polished
        _remember(_OE, key, out)
    return _OE[key]


def ot_at_horizon(axis: Axis, distance_rad: float, n_steps: int, Ts: float
                  ) -> "VerifiedMove | None":
    """The axis's own verified OT move as its OE move when it takes exactly ``n_steps`` (a rapid
    whose OT axis ties with this one), else None. Every move in n_steps is then within a fraction
    of a step of it, and the SCP's and the NLP's limits, kept inside the physical ones by their
    margins, leave none at all: on a mill rapid whose Y and Z both needed 60 steps the NLP ran
    to IPOPT's CPU-time limit and the rapid kept its G00."""
    ot = ot_move(axis, distance_rad, Ts)
    if ot is None or ot.n_steps != n_steps:
        return None
    return dataclasses.replace(ot, solver=f"{ot.solver}-at-horizon")


def coulomb_overstated(p: PMSMParams, omega_e: np.ndarray) -> float:
    """The mean share of the Coulomb torque T_s that a constant-friction (DC) model overstates
    along the speeds ``omega_e`` (electrical rad/s): mean of ε/(|ω| + ε); 0 without static
    friction."""
    if p.static_torque_n_m <= 0.0 or len(omega_e) == 0:
        return 0.0
    return float(np.mean(COULOMB_EPS_E_RAD_S / (np.abs(omega_e) + COULOMB_EPS_E_RAD_S)))


def scp_move(axis: Axis, p: PMSMParams, theta_e: float, direction: float, n_steps: int,
             Ts: float) -> "VerifiedMove | None":
    """The OE move with field weakening (:mod:`planner.pmsm_scp`), from the i_d = 0 move in
    n_steps, else from the axis's own OT move followed by rest; verified, or None."""
    from planner import pmsm_scp
    start = oe_start(axis, p, theta_e, direction, Ts, n_steps)
    if start is None:
        ot = ot_move(axis, direction * theta_e / p.pole_pairs, Ts)
        if ot is None or ot.n_steps > n_steps:
            return None
        rest = n_steps - ot.n_steps
        U = np.column_stack([ot.v_d[:-1], ot.v_q[:-1]])
        hold = [0.0, p.R_ohm * holding_current_a(p, direction)]
        start = (np.vstack([ot.X, np.tile(ot.X[-1], (rest, 1))]),
                 np.vstack([U, np.tile(hold, (rest, 1))]))
    return pmsm_scp.solve(p, theta_e, direction, n_steps, Ts, *start,
                          omega_cap_e=p.omega_cap_e * (1.0 - pmsm_scp.CAP_MARGIN_REL),
                          alpha_cap_e=p.alpha_cap_e * (1.0 - pmsm_scp.CAP_MARGIN_REL),
                          accept=lambda X, U: verify_held(p, theta_e, direction, X, U, Ts, "scp"))


def reversal_e_rad(theta_e: np.ndarray) -> float:
    """How far the angle falls back below its running maximum at most (the motion's reversal)."""
    return float(np.max(np.maximum.accumulate(theta_e) - theta_e, initial=0.0))


def verify_held(p: PMSMParams, theta_e: float, direction: float, X: np.ndarray, U: np.ndarray,
                Ts: float, solver: str = "phase-plane") -> "VerifiedMove | None":
    """The constructed move (states X (N+1, 4), held voltages U (N, 2)) if it passes the checks
    of the module docstring, with the re-simulated states; else None."""
    from planner.errors import PlanRejected
    if len(U) == 0:
        return None
    i_hold = holding_current_a(p, direction)
    Xs, copper = simulate_zoh(p, [0.0, i_hold, 0.0, 0.0], U[:, 0], U[:, 1], Ts, FINE_SUBSTEPS,
                              direction, copper=True)
    scale = np.array([p.I_max_a, p.I_max_a, max(p.base_speed_e, 1.0), max(theta_e, 1.0)])
    if not np.all(np.abs(Xs - X) <= CONSISTENCY_REL * scale):
        return None
    vd = np.append(U[:, 0], U[-1, 0])
    vq = np.append(U[:, 1], U[-1, 1])
    # the polygon within the NLP's own margin (its re-simulation leaves it by as much between
    # checkpoints); the circle, the physical limit, strictly (_check)
    if (current_violation(p, Xs[:, 0], Xs[:, 1]).max() > CURRENT_MARGIN_REL * p.I_max_a
            or voltage_violation(p, vd, vq).max() > LIMIT_TOL_REL * p.V_max_v
            or reversal_e_rad(Xs[:, 3]) > REVERSE_TOL_E_RAD or not within_caps(p, Xs[:, 2], Ts)):
        return None
    try:
        check_resimulation(p, theta_e, Xs, vd, vq, i_hold)
    except PlanRejected:
        return None
    return VerifiedMove(len(U), Xs, vd, vq, solver, copper)
