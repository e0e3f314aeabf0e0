"""PMSM moves where the axis is linear: i_d ≡ 0 turns the q axis into a brushed DC motor (thesis 6.x).

With i_d held at 0 by the decoupling feed-forward v_d = -ω_e L i_q, the dq model (6.14) leaves

    L di_q/dt = -R i_q - (p/2) λ ω_m + v_q,      J dω_m/dt = (3/2)(p/2) λ i_q - B ω_m - T_L,

which is the DC model (5.5) with a torque constant 3/2 times its back-emf constant. In the scaled
current i' = c·i_q and voltage v' = c·v_q, c = √(3/2), it is exactly a DC motor with
λ' = c (p/2) λ, I' = c I_max, V' = c V_box, and its copper loss R Σ i'² is the PMSM's
(3/2) R Σ i_q². So the DC solvers (``planner.dc_oe``, ``planner.dc_ot``: the QP (5.16) and its
fast exact paths) solve the PMSM move, at the 10 kHz grid, in milliseconds.

The voltage limit: the NLP's hexagon (6.36) rows with v_d = -ω L i_q read
|v_q| <= V - c1·ω L |i_q| (and ω L |i_q| <= -v_d,min); the circle (6.19): v_q² <= V² - (ω L i_q)².
The DC box is V_max, the most q voltage any input of the limit set has; the solved move's samples
must then keep the full limit set with their v_d, else the move is handed back.

Certificate, verified on every move against the nonlinear model: the inputs (v_q held over each
step, v_d the feed-forward) drive :func:`planner.pmsm_model.simulate_zoh` (RK4 of (6.14) with its
Coulomb friction), and every sample must keep the current limit, the NLP's voltage set at both ends
of each step, ω >= 0, and end on target at rest (``planner.pmsm_ocp``'s checks). When it does, the
move is the optimum of the i_d = 0 problem, and for an OE move of the full problem: i_d produces no
torque and only adds copper loss, so with no voltage row active it stays 0 at the optimum (the
bench and tests compare against the NLP). Otherwise the caller solves the NLP.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from planner.machine import Axis, DCMotor
from planner.pmsm_check import CURRENT_MARGIN_REL, FINE_SUBSTEPS, VOLTAGE_TOL_REL, check_resimulation
from planner.pmsm_model import PMSMParams, holding_current_a, simulate_zoh, voltage_hexagon
from planner.trapezoid import trapezoid_time_s

C_SCALE = math.sqrt(1.5)        # i' = c i_q: makes the torque and back-emf constants equal
CURRENT_SHRINK = 1e-3           # the DC current limit sits this far inside I_max: the DC model's
                                # Coulomb torque is constant, the PMSM's fades in below ~ε, so the
                                # braking current of the nonlinear model overshoots by ~2e-4
OE_SUBSTEPS = 2                 # OE inputs held over Ts/2: at Ts the ZOH class cost up to 0.6 %
                                # more copper than the NLP's linear voltage ramps on 6 ms moves
OE_SUBSTEPS_BELOW = 1000        # ... for horizons up to this many steps: beyond, held over Ts
                                # cost at most 0.08 % more copper (the exact integral of either
                                # input, 59 bench axes of 1000-4000 steps, median 0.005 %) and the
                                # QP of 2N steps took up to 10x as long (its box binds at the ends)
OE_LOW_SPEED_SHARE = 0.01       # an OE may use its whole q box only below ω L I_max = this x V_max
OE_BOX_MARGIN = OE_LOW_SPEED_SHARE  # ... and the box is that much below V_max, so there
                                # |v_q| <= V_max - c1 |v_d| holds (c1 <= 1) with |v_d| <= ω L I_max
OMEGA_TOL_REL = 1e-9
CAP_TOL_REL = 1e-6
CAP_SHRINK = 1e-4               # the DC solvers keep the speed/acceleration limits this far inside
                                # (the nonlinear re-simulation differs from their model slightly)
RICCATI_ITER = 12               # the OE's Riccati active set hands over to its interior point after
                                # this many iterations: on 400 bench rapids of the lab and the mill
                                # it settled within 7 or crept on for all 60 (dc_riccati.MAX_ITER;
                                # the box binds over stretches): 124 of the lab's 301 OE solves
                                # and 258 of the mill's 364, 10-20 ms each
OT_BOX_SHARES = (1.0, 0.995, 0.99)  # the OT's q box as shares of V_max, tried in turn while ...
OT_RETRY_EXCESS_REL = 1e-2      # ... the held voltages leave the limit set by at most this x V_max


@dataclasses.dataclass
class VerifiedMove:
    """A move checked on the nonlinear model, in the solver's frame (positive direction,
    electrical units)."""
    n_steps: int
    X: np.ndarray               # (N+1, 4) states of the nonlinear model at k·Ts
    v_d: np.ndarray             # (N+1,) the feed-forward -ω L i_q at the samples
    v_q: np.ndarray             # (N+1,) q voltage, held over each step (last: repeated)
    solver: str
    copper_loss_j: float        # (3/2) R ∫(i_d² + i_q²) dt of the re-simulation, over its
                                # substeps (planner.pmsm_model.simulate_zoh)


def dc_equivalent(axis: Axis, p: PMSMParams, direction: float, v_box: float) -> Axis:
    """The brushed DC axis that the i_d = 0 PMSM axis is (module docstring), in the solver's frame:
    moves go positive, gravity flipped with ``direction`` as in ``planner.pmsm_ocp``."""
    c = C_SCALE
    motor = DCMotor(R_ohm=p.R_ohm, L_h=p.L_h, lambda_v_s_rad=c * p.pole_pairs * p.lambda_v_s_rad,
                    J_kg_m2=p.J_kg_m2, B_n_m_s_rad=p.B_n_m_s_rad,
                    I_max_a=c * p.I_max_a * (1.0 - CURRENT_SHRINK), V_max_v=c * v_box)
    # the speed and acceleration limits (electrical in p) as the DC axis's configured ones
    mm_per_rad = axis.mm_per_rev / (2.0 * math.pi) / p.pole_pairs
    keep = 1.0 - CAP_SHRINK
    rapid = p.omega_cap_e * mm_per_rad * 60.0 * keep if math.isfinite(p.omega_cap_e) else None
    accel = p.alpha_cap_e * mm_per_rad * keep if math.isfinite(p.alpha_cap_e) else None
    return Axis(name=axis.name, motor=motor, mm_per_rev=axis.mm_per_rev,
                static_torque_n_m=p.static_torque_n_m,
                gravity_torque_n_m=direction * p.gravity_torque_n_m, rapid_mm_min=rapid,
                accel_mm_s2=accel)


def _q_room(p: PMSMParams, v_d: np.ndarray) -> np.ndarray:
    """Largest |v_q| the limit set leaves at each v_d (negative where v_d alone is outside)."""
    V = p.V_max_v
    if p.constraints == "circle":
        return np.sqrt(np.maximum(V * V - v_d ** 2, 0.0)) - np.where(np.abs(v_d) > V, 1.0, 0.0)
    A, b = voltage_hexagon(p)
    c1 = -A[2, 0]
    return np.where(np.abs(v_d) <= b[0], V - c1 * np.abs(v_d), -1.0)


_LAST: dict = {}                # the last OE answer of _simulate: oe_start asks again for the move
                                # that linear_move just failed to certify (the SCP's start)


def _simulate(axis: Axis, p: PMSMParams, direction: float, v_box: float, theta_m: float,
              n_steps: "int | None", Ts: float):
    """Solve the DC-equivalent move (OT when ``n_steps`` is None, else OE in n_steps) and drive the
    nonlinear model with its inputs. Returns (n, X, v_d, v_q, solver name)."""
    if n_steps is None:
        return _solve_and_drive(axis, p, direction, v_box, theta_m, n_steps, Ts)
    key = (axis.name, axis.mm_per_rev, p, direction, v_box, theta_m, n_steps, Ts)
    if key not in _LAST:
        _LAST.clear()
        try:
            _LAST[key] = _solve_and_drive(axis, p, direction, v_box, theta_m, n_steps, Ts)
        except (RuntimeError, ValueError) as e:
            _LAST[key] = e
    out = _LAST[key]
    if isinstance(out, Exception):
        raise out
    return out


def _solve_and_drive(axis: Axis, p: PMSMParams, direction: float, v_box: float, theta_m: float,
                     n_steps: "int | None", Ts: float):
    from planner import dc_oe, dc_ot
    dc = dc_equivalent(axis, p, direction, v_box)
    if n_steps is None:
        sol = dc_ot.solve_ot(dc, theta_m, Ts)
        n, i_dc, v_dc, name = sol.n_steps, sol.trajectory.current_a, sol.trajectory.voltage_v, sol.solver
    else:
        if beyond_reach(dc, theta_m, n_steps * Ts):
            # the interior point behind the Riccati path took 0.2-0.3 s to give up on these
            # (4 of 200 lab rapids); the SCP then starts from the axis's own OT move
            raise ValueError(f"axis {axis.name}: {theta_m:.6g} rad is beyond the i_d = 0 "
                             f"axis's reach in {n_steps} steps")
        # the DC solver's Riccati active set only (its interior-point fallbacks take ~0.3 s at
        # these horizons): where it gives up, the current-form dual took 0.1-0.2 s on 80-160
        # steps (12 s on 5300) and none of its moves in 400 bench rapids was certified (the box
        # binds at speed: field weakening), so planner.pmsm_scp answers at once
        S, U, name = dc_oe.solve_oe_states(dc, theta_m, n_steps, Ts, method="riccati",
                                           riccati_iter=RICCATI_ITER)
        n, i_dc, v_dc = n_steps, S[:, 0], np.append(U, U[-1] if len(U) else 0.0)
    c = C_SCALE
    vq = v_dc / c
    X, copper = simulate_zoh(p, [0.0, i_dc[0] / c, 0.0, 0.0], np.zeros(n), vq[:-1], Ts,
                             _fine_substeps(), direction, decouple_d=True, copper=True)
    vd = -X[:, 2] * p.L_h * X[:, 1]
    return n, X, vd, vq, name, copper


def beyond_reach(dc: Axis, theta_m: float, duration_s: float) -> bool:
    """Whether the DC axis ``dc`` cannot cover ``theta_m`` (rad, > 0) from rest to rest within
    ``duration_s``: the time at top speed, top acceleration and top deceleration alone (a
    trapezoid or a triangle) is longer. Top speed: full voltage against the disturbance torque's
    current; top acceleration (deceleration): full current against (with) that torque; viscous
    friction left out of all three (each higher than the axis reaches), each capped by the axis's
    configured limit. The rest-to-rest move of the QP (5.16) is slower still (the current ramps),
    so the bound fails only on speed overshoots of the electrical transient; a move wrongly called
    beyond reach costs the SCP its better start (planner.pmsm_fast), never a wrong answer."""
    from planner.dc_common import oriented_plant
    pl, _ = oriented_plant(dc, theta_m)
    X = abs(theta_m)
    T, lam = pl.T_dist_n_m, pl.lam
    w = min((pl.V_max_v - pl.R_ohm * T / lam) / lam, pl.omega_cap_rad_s)
    a_up = min((lam * pl.I_max_a - T) / pl.J_kg_m2, pl.alpha_cap_rad_s2)
    a_down = min((lam * pl.I_max_a + T) / pl.J_kg_m2, pl.alpha_cap_rad_s2)
    if w <= 0.0 or a_up <= 0.0 or a_down <= 0.0:
        return True
    # Unequal ramps cover the distance of equal ones at their harmonic-mean acceleration.
    a_mean = 2.0 / (1.0 / a_up + 1.0 / a_down)
    return trapezoid_time_s(X, w, a_mean) > duration_s


def _fine_substeps() -> int:
    return FINE_SUBSTEPS


def voltage_excess(p: PMSMParams, vd: np.ndarray, vq: np.ndarray) -> float:
    """How far (V) the held q voltages leave the limit set: v_q is held over each step while v_d
    moves with the state, so both ends of every step are checked."""
    room = np.minimum(_q_room(p, vd[:-1]), _q_room(p, vd[1:]))
    return float(np.max(np.abs(vq[:-1]) - room, initial=0.0))


def oe_start(axis: Axis, p: PMSMParams, theta_e: float, direction: float, Ts: float,
             n_steps: int) -> "tuple[np.ndarray, np.ndarray] | None":
    """The i_d = 0 OE move in n_steps as it is, checked or not (states (N+1, 4), held inputs
    (N, 2)): a start for ``planner.pmsm_scp``. None when the DC-equivalent QP has no solution."""
    from planner.errors import PlanRejected
    try:
        _, X, vd, vq, _, _ = _simulate(axis, p, direction, p.V_max_v * (1.0 - OE_BOX_MARGIN),
                                    theta_e / p.pole_pairs, n_steps, Ts)
    except (RuntimeError, ValueError, PlanRejected):
        return None
    return X, np.column_stack([vd[:-1], vq[:-1]])


def linear_move(axis: Axis, p: PMSMParams, theta_e: float, direction: float, Ts: float,
                n_steps: "int | None" = None) -> "VerifiedMove | None":
    """The i_d = 0 move over ``theta_e`` (electrical rad, > 0) — OT when ``n_steps`` is None, else
    OE in exactly n_steps — verified on the nonlinear model; None when it cannot be certified.
    OE inputs of horizons up to OE_SUBSTEPS_BELOW change every Ts/OE_SUBSTEPS when that can be
    certified (the current's first and last steps need twice the voltage in half a step), else
    every Ts."""
    if n_steps is None:
        # the OT's bang-bang q voltage at the hexagon's corner V_max leaves it as soon as the
        # feed-forward v_d = -ω L i_q is not 0: on moves of a few µm (the current ramps are the
        # whole move) by up to 0.3 % of V_max; a box that much lower still has the NLP's horizon
        for share in OT_BOX_SHARES:
            move, excess = _linear_move(axis, p, theta_e, direction, Ts, None, share)
            if move is not None or not 0.0 < excess <= OT_RETRY_EXCESS_REL * p.V_max_v:
                return move
        return None
    if n_steps <= OE_SUBSTEPS_BELOW:
        fine, _ = _linear_move(axis, p, theta_e, direction, Ts / OE_SUBSTEPS, n_steps * OE_SUBSTEPS)
        if fine is not None:
            K = OE_SUBSTEPS
            return VerifiedMove(n_steps, fine.X[::K], fine.v_d[::K], fine.v_q[::K], fine.solver,
                                fine.copper_loss_j)
    return _linear_move(axis, p, theta_e, direction, Ts, n_steps)[0]


def _linear_move(axis: Axis, p: PMSMParams, theta_e: float, direction: float, Ts: float,
                 n_steps: "int | None", box_share: float = 1.0
                 ) -> "tuple[VerifiedMove | None, float]":
    """The move (or None) and by how much (V) its held voltages left the limit set (0 when they
    did not)."""
    from planner.errors import PlanRejected
    theta_m = theta_e / p.pole_pairs
    V = p.V_max_v
    i_hold = holding_current_a(p, direction)
    v_box = V * box_share if n_steps is None else V * (1.0 - OE_BOX_MARGIN)
    try:
        n, X, vd, vq, name, copper = _simulate(axis, p, direction, v_box, theta_m, n_steps, Ts)
    except (RuntimeError, ValueError, PlanRejected):
        return None, 0.0
    excess = voltage_excess(p, vd, vq)
    if excess > VOLTAGE_TOL_REL * V:
        return None, excess
    # OE: the i_d = 0 optimum is the full problem's where no voltage row is active; where the
    # box is (the current's first and last steps), the speed must be too low for field weakening
    # to lend the q axis any voltage (ω L I_max below OE_LOW_SPEED_SHARE of V_max)
    active = np.abs(vq[:-1]) >= v_box * (1.0 - 1e-6)
    if n_steps is not None and np.any(X[:-1, 2][active] * p.L_h * p.I_max_a
                                      > OE_LOW_SPEED_SHARE * V):
        return None, 0.0
    if X[:, 2].min() < -OMEGA_TOL_REL * max(p.base_speed_e, 1.0) or not within_caps(p, X[:, 2], Ts):
        return None, 0.0
    try:
        check_resimulation(p, theta_e, X, vd, vq, i_hold)
    except PlanRejected:
        return None, 0.0
    if n_steps is None and p.field_weakening and not ot_certified(p, float(X[:, 2].max())):
        return None, 0.0
    box = "" if box_share == 1.0 else f"-box{box_share:g}"
    return VerifiedMove(n, X, vd, vq, f"idq0-{name}{box}", copper), 0.0


def within_caps(p: PMSMParams, omega_e: np.ndarray, Ts: float) -> bool:
    """Whether the sampled speeds keep the axis's speed limit and the per-step speed changes its
    acceleration limit (``planner.rapid.check_plan`` checks the same on the trajectory)."""
    if not p.capped:
        return True
    ok = omega_e.max(initial=0.0) <= p.omega_cap_e * (1.0 + CAP_TOL_REL)
    if math.isfinite(p.alpha_cap_e) and len(omega_e) > 1:
        ok = ok and np.abs(np.diff(omega_e)).max() <= p.alpha_cap_e * Ts * (1.0 + CAP_TOL_REL)
    return bool(ok)


def ot_certified(p: PMSMParams, omega_peak_e: float, margin: float = 0.01) -> bool:
    """Whether the i_d = 0 OT reaching ``omega_peak_e`` is the OT of the full problem with field
    weakening (without, i_d = 0 is the problem). It had the
    whole q voltage (the DC box V_max: |v_q| <= V_max holds for every input of the limit set, so
    no other input raises or reverses i_q faster), and up to the peak speed full current needs
    less than the limit set's voltage (``margin`` of V_max spare) with i_d = 0 (so field
    weakening, which only lowers the admissible i_q below base speed, cannot accelerate harder).
    A negative i_d adds -ω L i_d to the q equation, but while the current is at its limit more
    q voltage buys nothing, and when reversing it works against the fall."""
    V, I = p.V_max_v, p.I_max_a
    vd_ss = omega_peak_e * p.L_h * I
    vq_ss = p.R_ohm * I + omega_peak_e * p.lambda_v_s_rad
    return vq_ss <= float(_q_room(p, np.array([vd_ss]))[0]) - margin * V
