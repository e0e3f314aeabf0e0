"""OT and OE moves of a PMSM axis: the NLP (6.42) solved with CasADi/IPOPT over the whole move.

Same interface as the DC solver modules, so ``planner.rapid.plan_rapid`` dispatches on
``axis.motor.kind``: :func:`min_steps`, :func:`estimate_steps`, :func:`solve_ot`, :func:`solve_oe`.
These answer from the verified fast paths of :mod:`planner.pmsm_fast` (a phase-plane OT, the
i_d = 0 QP for OE) where those apply and fall back to the NLP otherwise; ``nlp_min_steps``,
``nlp_solve_ot`` and ``nlp_solve_oe`` are the NLP alone (the fast paths' oracle in tests and
benchmarks). The rest of this docstring describes the NLP.

Method (why it is not the thesis's forward Euler at Ts = 1e-4 s over every step):

* **Discretisation.** Multiple shooting on a coarse grid of ``M_INTERVALS`` = 96 intervals, refined
  geometrically towards both ends (the current rises and falls within ~L·I/V there); the voltages
  (v_d, v_q) are free at the nodes and linear in between (first-order hold: a piecewise-constant
  input over a 10 ms interval cannot follow the field-weakening voltage rotation and cost 1.6 % of
  OT time on the notional machine); classic RK4 with 6 substeps per interval. Voltage resolution
  matters more than substeps: 48 intervals of 12 substeps cost the same per iteration and made
  OT 0.1 % slower. The current limits are imposed at every substep, shrunk by
  ``CURRENT_MARGIN_REL`` (0.2 %) so the true continuous current stays inside I_max between
  checkpoints; the voltage limits (convex) at the nodes. ~600 variables instead of 6·N (N ~ 5000).
* **One NLP per structure, compiled.** The machine's numbers, the target angle, the gravity
  direction, the holding current and the interval lengths are NLP parameters, so one CasADi
  ``nlpsol`` serves every axis with the same limit shape and field-weakening switch, per problem
  kind (free/fixed time). Its functions are generated as C and compiled once, cached on disk
  (:mod:`planner.nlp_compile`): ~2x faster IPOPT iterations than CasADi's virtual machine.
* **OT.** Free final time (min T) on that grid gives T*; N = ceil(T*/Ts), and the free-time
  optimum itself, held at rest for the last fraction of a step, is the trajectory (a fixed-time
  copper-loss re-solve at N·Ts, TOMPC's last step, changed next to nothing with less than one step
  of slack and cost as much as the OT solve). N-1 is not checked: T* is the optimum of a
  restriction of the continuous problem, 0.1-0.2 % above the fine-step forward-Euler optimum
  (bench/bench_pmsm.py).
* **OE.** The fixed-time NLP with the copper-loss objective ∫(i_d²+i_q²)dt, started from a
  cubic. Every NLP starts from a point that only its own move decides (no earlier solution), so
  a plan's answer does not depend on what the process solved before.
* **Re-simulation.** The piecewise-linear input is integrated exactly as solved (RK4, 4 substeps per
  step, on the union of the Ts grid and the coarse nodes, :func:`planner.pmsm_model.simulate_foh`);
  its states at k·Ts are the trajectory. Acceptance: |i_dq| <= I_max and |v_dq| <= V_dc/√3 (the
  physical circles, which contain the polygon/hexagon) at every point, ends on target at rest;
  else :class:`PlanRejected` with the reason. IPOPT failures raise it too.
* **Field weakening off** (``field_weakening = false``): v_d is not a free input but the decoupling
  feed-forward v_d = -ω L i_q, so i_d stays exactly 0 (a conventional drive); the voltage limit is
  checked at the substeps.
* :func:`estimate_steps` is a quasi-steady estimate that ``plan_rapid`` uses to rank axes.

Negative moves use the mirror symmetry of (6.14) (i_q, v_q, ω, θ change sign; i_d, v_d do not, the
limit sets are symmetric in q); gravity, which breaks the symmetry, flips sign in the mirrored frame.
Copper loss convention: amplitude-invariant dq, P = (3/2) R (i_d² + i_q²), integrated over the
re-simulation's RK4 substeps (every solver's answer the same way: a trapezoid over the Ts samples
read the i_d = 0 moves' current, bent inside their held steps, up to 3.8 % high and the NLP's
smooth one within 0.1 %).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from planner import nlp_compile
from planner.errors import PlanRejected, Reason
from planner.machine import Axis
from planner.plan import AxisSolution
from planner.pmsm_check import (CURRENT_MARGIN_REL, CURRENT_TOL_REL, END_TOL_ABS_E_RAD,  # noqa: F401
                                 END_TOL_REL, FINE_SUBSTEPS, VOLTAGE_TOL_REL, check_resimulation)
from planner.pmsm_estimate import ot_time_estimate_s
from planner.pmsm_model import (COULOMB_EPS_E_RAD_S, PMSMParams, current_polygon,
                                holding_current_a, params_of, simulate_foh, voltage_hexagon,
                                voltage_violation)
from planner.trajectory import AxisTrajectory
from planner.trapezoid import trapezoid_time_s

M_INTERVALS = 96                # coarse shooting intervals (of a move up to MAX_OMEGA_DT ...)
MAX_OMEGA_DT = 2.0              # electrical rad per RK4 substep at the peak speed; longer moves
                                # take 2x, 4x, 8x the intervals (RK4 on the dq rotation is
                                # unstable beyond 2.83: the lab's 600 mm move diverged at 2.9;
                                # at 3.1 the mill's 400 mm OT read 0.13 % slower than at 1.45;
                                # at 2.3 the notional 400 mm move's current bulged 0.04 % out)
PEAK_OVER_MEAN = 1.6            # peak / mean speed of OT moves (1.55-1.6 on the mill)
MAX_INTERVALS = 768
GRADED_INTERVALS = 8            # intervals at each end shrinking geometrically ...
GRADE_RATIO = 1.6               # ... by this ratio each
PHASES = 1                      # 1: one end-graded grid; 2: accelerating + decelerating phases
RK4_SUBSTEPS = 6                # RK4 steps inside an interval
CHECK_EVERY = 1                 # current limits at every CHECK_EVERY-th substep (and the end)
IPOPT_OPTIONS = {
    "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
    # tol 1e-7 took 10-20 % more iterations for T* 3e-5 shorter (one step of 2712 on the lab)
    "ipopt.max_iter": 150, "ipopt.tol": 1e-6, "ipopt.acceptable_tol": 1e-5,
    "ipopt.mu_strategy": "adaptive",
    # a bound on a stuck solve: they take 0.05-1 s (M = 96) to ~3 s (M = 384); a slow OE of the
    # gravity axis (1.5 mm in 11x its OT time) took 150 iterations of ~0.1 s without converging
    "ipopt.max_cpu_time": 5.0,
    "show_eval_warnings": False,        # NaN reports go to IPOPT (it backtracks), not stderr
}
def ipopt_options(base: dict) -> dict:
    """``base`` with IPOPT's console output at ``$OFFCUT_IPOPT_PRINT_LEVEL`` (0-12; IPOPT's own
    levels, 5 = one line per iteration) when the user asks for it; silent otherwise."""
    import os
    level = os.environ.get("OFFCUT_IPOPT_PRINT_LEVEL", "").strip()
    if not level.isdigit() or int(level) == 0:
        return dict(base)
    return {**base, "ipopt.print_level": min(int(level), 12), "print_time": True,
            "show_eval_warnings": True}


def grid_shape(M: "int | None" = None) -> np.ndarray:
    """Relative interval lengths of the two phases (accelerating, decelerating: M/2 intervals each,
    each phase's lengths summing to 1), refined geometrically (ratio GRADE_RATIO over GRADED_INTERVALS intervals) towards
    both ends of each phase, where the current rises, reverses and falls within ~L·I/V."""
    M = M_INTERVALS if M is None else M
    m = M // PHASES
    g = np.ones(m)
    k = min(GRADED_INTERVALS, m // 4)
    for j in range(k):
        g[j] = g[m - 1 - j] = GRADE_RATIO ** -(k - j)
    g /= g.sum()
    return np.concatenate([g] * PHASES)


def _allocate(n: int, w: np.ndarray) -> np.ndarray:
    """n whole steps over intervals shaped like w (largest-remainder rounding; at least one step
    per interval when n allows)."""
    m = len(w)
    if n >= m:
        base, rest = np.ones(m, dtype=int), n - m
    else:
        base, rest = np.zeros(m, dtype=int), n
    raw = w / w.sum() * rest
    fl = np.floor(raw).astype(int)
    order = np.argsort(-(raw - fl), kind="stable")
    fl[order[:rest - fl.sum()]] += 1
    return base + fl


def steps_per_interval(n_steps: int, split: float = 0.5, M: "int | None" = None) -> np.ndarray:
    """Whole numbers of Ts per coarse interval summing to ``n_steps``: ``split`` of them in the
    accelerating phase, the rest in the decelerating one, each shaped like :func:`grid_shape`."""
    w = grid_shape(M)
    if PHASES == 1:
        return _allocate(n_steps, w)
    m = len(w) // 2
    n1 = int(round(min(max(split, 0.0), 1.0) * n_steps))
    return np.concatenate([_allocate(n1, w[:m]), _allocate(n_steps - n1, w[m:])])


# ----------------------------------------------------------------------------------------------
# The NLP


@dataclass
class _Problem:
    """One NLP structure (limit shape, field weakening on/off, free/fixed time); the machine's
    numbers are NLP parameters (:func:`_machine_vector`), so one compiled solver serves every
    axis of that structure."""
    solver: object
    nx: int
    nu: int
    M: int
    lbx: np.ndarray
    ubx: np.ndarray
    free_time: bool
    compiled: bool = False
    last_stats: "dict | None" = None     # IPOPT's statistics of the latest solve (benchmarks)


_PROBLEMS: "dict[tuple, _Problem]" = {}
_G_BOUNDS: "dict[tuple, tuple[np.ndarray, np.ndarray]]" = {}


class _Infeasible(PlanRejected):
    """IPOPT did not converge (infeasible at this N, or stuck)."""


# The machine as NLP parameters, in this order (all SI, electrical speeds):
_MACHINE_FIELDS = ("R/L", "lambda/L", "1/L", "L", "accel_per_a", "B/J", "pp*T_static/J",
                   "pp*T_gravity/J", "I_max", "V_max", "W", "I_check", "beta", "c1")


def _structure(p: PMSMParams) -> "tuple[str, bool]":
    return (p.constraints, bool(p.field_weakening))


def _machine_vector(p: PMSMParams) -> np.ndarray:
    """The numbers of :data:`_MACHINE_FIELDS` for axis ``p``: the polygon's β (6.37) and the
    hexagon's c1 (6.36) are their shape; their right-hand sides are the bounds of the rows."""
    Ai, _ = current_polygon(p)
    Av, _ = voltage_hexagon(p)
    J = p.J_kg_m2
    return np.array([p.R_ohm / p.L_h, p.lambda_v_s_rad / p.L_h, 1.0 / p.L_h, p.L_h,
                     p.accel_per_a_e, p.B_n_m_s_rad / J, p.pole_pairs * p.static_torque_n_m / J,
                     p.pole_pairs * p.gravity_torque_n_m / J, p.I_max_a, p.V_max_v,
                     _speed_scale(p), p.I_max_a * (1.0 - CURRENT_MARGIN_REL), Ai[2, 1],
                     -Av[2, 0]])


def _interval_function(constraints: str, field_weakening: bool, S: int):
    """One shooting interval as a CasADi function (SX inside, so its derivatives are generated
    once and mapped over the grid): (x_a scaled, u_a, u_b scaled, h_s, [θ_target, direction],
    machine :data:`_MACHINE_FIELDS`) -> (x_b scaled, ∫(i_d²+i_q²)dt, current-limit rows at the
    checkpoints, voltage rows)."""
    import casadi as ca

    decouple = not field_weakening
    xa = ca.SX.sym("xa", 4)
    ua = ca.SX.sym("ua", 2)
    ub = ca.SX.sym("ub", 2)
    h = ca.SX.sym("h")
    par = ca.SX.sym("par", 2)
    mp = ca.SX.sym("machine", len(_MACHINE_FIELDS))
    R_L, lam_L, inv_L, L, accel, B_J, static_J, grav_J, I, V, W, Ic, beta, c1 = \
        [mp[k] for k in range(len(_MACHINE_FIELDS))]
    theta_t, direction = par[0], par[1]
    xscale = ca.vertcat(I, I, W, theta_t)
    one = ca.SX(1.0)
    Ai = ca.blockcat([[one, 0], [-one, 0], [-one, beta], [-one, -beta]])
    Av = ca.blockcat([[one, 0], [-one, 0], [-c1, one], [-c1, -one], [c1, one], [c1, -one]])

    def rhs(x, u):
        i_d, i_q, w = x[0], x[1], x[2]
        vd = -w * L * i_q if decouple else u[0]
        load = static_J * w / (w + COULOMB_EPS_E_RAD_S) + direction * grav_J
        return ca.vertcat(-R_L * i_d + w * i_q + inv_L * vd,
                          -R_L * i_q - w * i_d - w * lam_L + inv_L * u[1],
                          accel * i_q - B_J * w - load,
                          w), vd

    def cur_rows(x):
        """Current-limit rows at a checkpoint (the circle or the polygon) and ω >= 0; bounds in
        :func:`_current_row_bounds`."""
        if constraints == "circle":
            c = (x[0] ** 2 + x[1] ** 2) / Ic ** 2
        else:
            c = ca.mtimes(Ai, x[:2]) / Ic
        return ca.vertcat(c, x[2] / W)            # last row: ω >= 0 (monotone motion)

    def volt_rows(vd, vq):
        if constraints == "circle":
            return (vd ** 2 + vq ** 2) / V ** 2
        return ca.mtimes(Av, ca.vertcat(vd, vq)) / V

    x = xa * xscale
    Ua, Ub = ua * V, ub * V
    dt = h / S
    energy = 0
    cur, volt = [], []
    for s in range(S):
        u0 = Ua + (Ub - Ua) * (s / S)
        um = Ua + (Ub - Ua) * ((s + 0.5) / S)
        u1 = Ua + (Ub - Ua) * ((s + 1.0) / S)
        k1, vd1 = rhs(x, u0)
        k2, _ = rhs(x + 0.5 * dt * k1, um)
        k3, _ = rhs(x + 0.5 * dt * k2, um)
        k4, _ = rhs(x + dt * k3, u1)
        xn = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        energy += 0.5 * dt * ((x[0] ** 2 + x[1] ** 2) + (xn[0] ** 2 + xn[1] ** 2))
        if decouple and s % CHECK_EVERY == 0:
            volt.append(volt_rows(vd1, u0[1]))
        x = xn
        if s % CHECK_EVERY == CHECK_EVERY - 1 or s == S - 1:
            cur.append(cur_rows(x))
    if decouple:
        _, vd_end = rhs(x, Ub)
        volt.append(volt_rows(vd_end, Ub[1]))
    outs = [x / xscale, energy, ca.vertcat(*cur), ca.vertcat(*volt) if volt else ca.SX(0, 1)]
    return ca.Function("pmsm_interval", [xa, ua, ub, h, par, mp], outs)


def _speed_scale(p: PMSMParams) -> float:
    return max(p.omega_idmin_e if p.field_weakening else p.base_speed_e, 1.0)


def _build(constraints: str, field_weakening: bool, free_time: bool, M: "int | None" = None,
           S: "int | None" = None) -> _Problem:
    """The NLP of one structure. Decision vector: [X_0..X_M (4 each, scaled), U_0..U_M (2 each,
    scaled: node voltages, linear in between), (τ_1..τ_PHASES)]. Parameters: [θ_target_e,
    direction, i_hold, T_ref, obj_scale, h_0..h_{M-1}, machine (:data:`_MACHINE_FIELDS`)] where
    h_j are the interval lengths in s (fixed time) or fractions of each phase's duration τ_k·T_ref
    (free time), and obj_scale divides the fixed-time objective (:func:`_objective_scale`). The
    constraint bounds depend on the axis: :func:`_g_bounds`."""
    import casadi as ca

    M = M_INTERVALS if M is None else M
    S = RK4_SUBSTEPS if S is None else S
    decouple = not field_weakening
    F = _interval_function(constraints, field_weakening, S).map(M, "serial")
    nm = len(_MACHINE_FIELDS)
    P = ca.MX.sym("P", 5 + M + nm)
    hpar = P[5:5 + M].T
    mp = P[5 + M:]
    Xn = ca.MX.sym("X", 4, M + 1)
    Un = ca.MX.sym("U", 2, M + 1)
    tau = ca.MX.sym("tau", PHASES) if free_time else None
    m = M // PHASES
    if free_time:
        taus = ca.horzcat(*[ca.repmat(tau[k], 1, m if k < PHASES - 1 else M - m * (PHASES - 1))
                            for k in range(PHASES)])
        H = hpar * taus * P[3]
    else:
        H = hpar
    Xb, E, C, Vr = F(Xn[:, :M], Un[:, :M], Un[:, 1:], H, ca.repmat(P[0:2], 1, M),
                     ca.repmat(mp, 1, M))
    rows = 1 if decouple else 0
    g = [ca.vec(Xn[rows:, 1:] - Xb[rows:, :]),          # continuity (i_d ≡ 0 when decoupled)
         ca.vec(C)]
    if decouple:
        g.append(ca.vec(Vr))
    elif constraints == "circle":
        g.append(ca.vec(Un[0, :] ** 2 + Un[1, :] ** 2))
    else:
        c1 = mp[_MACHINE_FIELDS.index("c1")]
        one = ca.MX(1.0)
        Av = ca.blockcat([[one, 0], [-one, 0], [-c1, one], [-c1, -one], [c1, one], [c1, -one]])
        g.append(ca.vec(ca.mtimes(Av, Un)))

    if free_time:
        f = ca.sum1(tau)
    else:
        # copper loss, normalised by this move's own scale P[4] (its start's copper relative to
        # I_max² T): normalised by I_max² alone a light axis's objective was ~1e-3 and IPOPT's
        # tolerance stopped it 1-2 % above its optimum; a tiny input regularisation keeps idle
        # inputs determined
        I = mp[_MACHINE_FIELDS.index("I_max")]
        f = ca.sum2(E) / (I ** 2 * ca.sum2(hpar) * P[4]) + 1e-8 * ca.sumsqr(Un) / M

    z = ca.vertcat(ca.vec(Xn), ca.vec(Un), *([tau] if free_time else []))
    nlp = {"x": z, "f": f, "g": ca.vertcat(*g), "p": P}
    name = f"pmsm_{'ot' if free_time else 'oe'}_{constraints}_{'fw' if field_weakening else 'nofw'}"
    opts = ipopt_options(IPOPT_OPTIONS)
    (solver,), compiled = nlp_compile.solvers(name, nlp, [opts])

    nz = z.shape[0]
    lbx = np.full(nz, -np.inf)
    ubx = np.full(nz, np.inf)
    nX = 4 * (M + 1)
    nU = 2 * (M + 1)
    lbx[nX:nX + nU] = -1.0               # the limit sets bound the inputs anyway; boxes help IPOPT
    ubx[nX:nX + nU] = 1.0
    if decouple:
        lbx[nX:nX + nU:2] = 0.0          # v_d input unused
        ubx[nX:nX + nU:2] = 0.0
        lbx[0:nX:4] = 0.0                # i_d ≡ 0
        ubx[0:nX:4] = 0.0
    if free_time:
        lbx[nX + nU:] = 1e-4
        ubx[nX + nU:] = 1e3
    return _Problem(solver, 4, 2, M, lbx, ubx, free_time, compiled)


def _g_bounds(p: PMSMParams, M: "int | None" = None, S: "int | None" = None
              ) -> "tuple[np.ndarray, np.ndarray]":
    """(lbg, ubg) of the NLP for axis ``p``, in the order :func:`_build` stacks the rows:
    continuity, current rows per interval, voltage rows (at the substeps when decoupled, else at
    the nodes)."""
    M = M_INTERVALS if M is None else M
    S = RK4_SUBSTEPS if S is None else S
    key = (p, M, S, CHECK_EVERY)
    if key in _G_BOUNDS:
        return _G_BOUNDS[key]
    decouple = not p.field_weakening
    n_cont = (3 if decouple else 4) * M
    lo = [np.zeros(n_cont)]
    hi = [np.zeros(n_cont)]
    clo, chi = _current_row_bounds(p, S)
    lo.append(np.tile(clo, M))
    hi.append(np.tile(chi, M))
    if p.constraints == "circle":
        vhi = np.ones(1)
    else:
        _, bv = voltage_hexagon(p)
        vhi = bv / p.V_max_v
    if decouple:
        n_volt_pts = len([s for s in range(S) if s % CHECK_EVERY == 0]) + 1
        vhi = np.tile(vhi, n_volt_pts * M)
    else:
        vhi = np.tile(vhi, M + 1)
    lo.append(np.full(len(vhi), -np.inf))
    hi.append(vhi)
    _G_BOUNDS[key] = (np.concatenate(lo), np.concatenate(hi))
    return _G_BOUNDS[key]


def _current_row_bounds(p: PMSMParams, S: int) -> "tuple[np.ndarray, np.ndarray]":
    """Bounds of one interval's current rows, as :func:`_interval_function` stacks them: the
    circle or the polygon, and 0 <= ω <= the speed limit, at every checkpoint (the configured
    acceleration is not a row of the NLP: its answers are checked against it). (Both were tried at the nodes only:
    without the i_d faces |i| left the circle by 0.05 %; without ω >= 0 a slow OE of the
    gravity axis reversed between nodes and broke the path check.)"""
    n = len([s for s in range(S) if s % CHECK_EVERY == CHECK_EVERY - 1 or s == S - 1])
    w_hi = p.omega_cap_e * (1.0 - CURRENT_MARGIN_REL) / _speed_scale(p)     # the speed limit
    if p.constraints == "circle":
        lo, hi = np.array([-np.inf, -1e-6]), np.array([1.0, w_hi])
    else:
        _, bi = current_polygon(p)
        lo, hi = np.r_[np.full(4, -np.inf), -1e-6], np.r_[bi / p.I_max_a, w_hi]
    return np.tile(lo, n), np.tile(hi, n)


def _problem(p: PMSMParams, free_time: bool, M: "int | None" = None) -> _Problem:
    M = M_INTERVALS if M is None else M
    key = (*_structure(p), free_time, M, RK4_SUBSTEPS, CHECK_EVERY)
    if key not in _PROBLEMS:
        _PROBLEMS[key] = _build(*_structure(p), free_time, M)
    return _PROBLEMS[key]


def intervals_for(p: PMSMParams, theta_e: float, T_s: float) -> int:
    """Shooting intervals for a move over ``theta_e`` in about ``T_s``: ``M_INTERVALS``, doubled
    until an interior RK4 substep turns the dq frame by at most ``MAX_OMEGA_DT`` at the move's
    peak speed (taken as PEAK_OVER_MEAN x the mean). Raises PlanRejected beyond
    ``MAX_INTERVALS`` (the move keeps its conventional profile)."""
    w = PEAK_OVER_MEAN * theta_e / max(T_s, 1e-12)
    M = M_INTERVALS
    while w * T_s * float(grid_shape(M).max()) / RK4_SUBSTEPS > MAX_OMEGA_DT:
        if 2 * M > MAX_INTERVALS:
            raise PlanRejected(f"PMSM move of {theta_e:.0f} rad (electrical) in about {T_s:.2f} s "
                               f"is longer than the planner's grid resolves "
                               f"({MAX_INTERVALS} intervals)", Reason.GRID_TOO_COARSE)
        M *= 2
    return M


# ----------------------------------------------------------------------------------------------
# Solving


@dataclass
class _Coarse:
    """A solved coarse move in the solver's frame (positive direction, electrical units)."""
    z: np.ndarray            # the NLP's decision vector (scaled)
    h_s: np.ndarray          # interval lengths, s
    T_s: float
    split: float = 0.5       # fraction of the time in the accelerating phase


def base_speed_trapezoid_s(p: PMSMParams, theta_e: float) -> float:
    """Rest-to-rest time (s) of a trapezoid at full-current acceleration and base speed
    (electrical): a time scale, an initial guess and the free-time NLP's N estimate."""
    return trapezoid_time_s(theta_e, p.base_speed_e, p.accel_per_a_e * p.I_max_a)


def _guess(p: PMSMParams, theta_e: float, T: float, h: np.ndarray, prob: _Problem,
           i_hold: float) -> np.ndarray:
    """Initial decision vector: a smooth cubic-position profile over the grid ``h``. Only the
    move decides it (no solution of an earlier move), so the answer of a plan does not depend on
    what was solved before it."""
    M = prob.M
    I, V = p.I_max_a, p.V_max_v
    W = max(p.omega_idmin_e if p.field_weakening else p.base_speed_e, 1.0)
    t = np.concatenate([[0.0], np.cumsum(h)])
    s = t / t[-1]
    th = theta_e * (3 * s ** 2 - 2 * s ** 3)
    w = theta_e * (6 * s - 6 * s ** 2) / t[-1]
    acc = theta_e * (6 - 12 * s) / t[-1] ** 2
    iq = (acc + (p.B_n_m_s_rad / p.J_kg_m2) * w) / p.accel_per_a_e + i_hold
    iq = np.clip(iq, -0.95 * I, 0.95 * I)
    X = np.vstack([np.zeros_like(s), iq / I, w / W, th / theta_e])
    vq = (p.R_ohm * iq + p.lambda_v_s_rad * w)
    vd = -w * p.L_h * iq
    U = np.vstack([vd / V, vq / V]).clip(-0.9, 0.9)
    parts = [X.T.ravel(), U.T.ravel()]
    if prob.free_time:
        parts.append(np.full(PHASES, 1.0 / PHASES))
    z = np.concatenate(parts)
    if not p.field_weakening:
        z[4 * (M + 1):6 * (M + 1):2] = 0.0
    return z


def _objective_scale(z: np.ndarray, h: np.ndarray, M: int) -> float:
    """The copper of the start ``z`` (its node currents, trapezoidal over the intervals ``h``)
    relative to I_max² T: the scale of the fixed-time objective (floored at 1e-6)."""
    X = z[:4 * (M + 1)].reshape(M + 1, 4)
    sq = X[:, 0] ** 2 + X[:, 1] ** 2
    return max(float(np.sum(0.5 * (sq[:-1] + sq[1:]) * h) / np.sum(h)), 1e-6)


def _solve(p: PMSMParams, theta_e: float, direction: float, h: np.ndarray, T_ref: float,
           free_time: bool, z_start: "np.ndarray | None" = None) -> _Coarse:
    """One IPOPT solve; ``z_start``: the initial point (else the cubic profile of
    :func:`_guess`)."""
    prob = _problem(p, free_time, len(h))
    M = prob.M
    i_hold = holding_current_a(p, direction)
    T0 = T_ref if free_time else float(np.sum(h))
    hh = h * T_ref / PHASES if free_time else h
    z0 = _guess(p, theta_e, T0, hh, prob, i_hold) if z_start is None else z_start
    scale = 1.0 if free_time else _objective_scale(z0, hh, M)
    par = np.concatenate([[theta_e, direction, i_hold, T_ref, scale], h, _machine_vector(p)])
    lbg, ubg = _g_bounds(p, M)
    lbx, ubx = prob.lbx.copy(), prob.ubx.copy()
    # boundary conditions: rest at 0 with the holding current; rest on target
    x0 = np.array([0.0, i_hold / p.I_max_a, 0.0, 0.0])
    xN = np.array([0.0, i_hold / p.I_max_a, 0.0, 1.0])
    lbx[0:4] = ubx[0:4] = x0
    lbx[4 * M:4 * M + 4] = ubx[4 * M:4 * M + 4] = xN
    sol = prob.solver(x0=z0, p=par, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = prob.last_stats = prob.solver.stats()
    if not stats.get("success", False):
        raise _Infeasible(f"PMSM {'OT' if free_time else 'fixed-time'} NLP did not converge "
                           f"({stats.get('return_status', '?')}) for {theta_e:.4g} rad (electrical)",
                           Reason.SOLVE_FAILED)
    z = np.asarray(sol["x"]).ravel()
    m = M // PHASES
    if free_time:
        taus = z[6 * (M + 1):] * T_ref
        h_s = h * taus[np.minimum(np.arange(M) // m, PHASES - 1)]
    else:
        h_s = h
    T = float(np.sum(h_s))
    T1 = float(np.sum(h_s[:m])) if PHASES == 2 else 0.5 * T
    return _Coarse(z=z, h_s=h_s, T_s=T, split=T1 / T if T > 0 else 0.5)


def ot_time_s(axis: Axis, distance_rad: float) -> float:
    """Continuous-time optimum of the OT move on the coarse grid (free final time), s."""
    p = params_of(axis)
    theta_e = abs(distance_rad) * p.pole_pairs
    if theta_e == 0.0:
        return 0.0
    return _ot_coarse(p, theta_e, 1.0 if distance_rad >= 0 else -1.0).T_s


_OT_CACHE: "dict[tuple, _Coarse]" = {}


def _ot_coarse(p: PMSMParams, theta_e: float, direction: float) -> _Coarse:
    key = (p, round(theta_e, 9), direction)
    if key not in _OT_CACHE:
        T_ref = base_speed_trapezoid_s(p, theta_e)
        M = intervals_for(p, theta_e, ot_time_estimate_s(p, theta_e))
        _OT_CACHE[key] = _solve(p, theta_e, direction, grid_shape(M), T_ref, True)
    return _OT_CACHE[key]


# ----------------------------------------------------------------------------------------------
# Fine trajectories


@dataclass
class _Fine:
    n_steps: int
    X: np.ndarray            # (N+1, 4) states, solver frame, electrical
    v_d: np.ndarray          # (N+1,) input samples, linear in between
    v_q: np.ndarray
    solve_time_s: float
    copper_loss_j: float     # (3/2) R ∫(i_d² + i_q²) dt of the re-simulation (its substeps)


_FINE_CACHE: "dict[tuple, _Fine]" = {}


def expand_foh(U_nodes: np.ndarray, h_s: np.ndarray, n_steps: int, Ts: float
               ) -> "tuple[np.ndarray, np.ndarray]":
    """Node voltages (M+1, 2), linear over the coarse intervals ``h_s`` -> the voltage ramp
    sampled at the n_steps+1 instants k·Ts (joined linearly again by the re-simulation; a coarse
    node falling inside a step of Ts is smoothed over that step)."""
    t_nodes = np.concatenate([[0.0], np.cumsum(h_s)])
    t = np.arange(n_steps + 1) * Ts
    return (np.interp(t, t_nodes, U_nodes[:, 0]), np.interp(t, t_nodes, U_nodes[:, 1]))


def _fixed(p: PMSMParams, theta_e: float, direction: float, n_steps: int, Ts: float,
           split: float = 0.5, z_start: "np.ndarray | None" = None) -> _Fine:
    """Fixed-time minimum-copper-loss move in n_steps·Ts (``split`` of it in the first,
    accelerating, phase when PHASES = 2), re-simulated at Ts."""
    split = round(split, 3)
    key = (p, round(theta_e, 9), direction, n_steps, Ts, split)
    if key in _FINE_CACHE:
        return _FINE_CACHE[key]
    t0 = time.perf_counter()
    # the OT's grid shape, stretched to n_steps·Ts (so the OT solution stays a feasible start)
    h = grid_shape(intervals_for(p, theta_e, n_steps * Ts)) * (n_steps * Ts)
    co = _solve(p, theta_e, direction, h, float(n_steps * Ts), False, z_start)
    M = len(h)
    U = co.z[4 * (M + 1):6 * (M + 1)].reshape(M + 1, 2) * p.V_max_v
    X, vd, vq, copper = _resimulate(p, theta_e, direction, h, U, n_steps, Ts)
    fine = _Fine(n_steps, X, vd, vq, time.perf_counter() - t0, copper)
    _FINE_CACHE[key] = fine
    return fine


def _resimulate(p: PMSMParams, theta_e: float, direction: float, h: np.ndarray, U: np.ndarray,
                n_steps: int, Ts: float) -> "tuple[np.ndarray, np.ndarray, np.ndarray, float]":
    """Integrate the solved piecewise-linear input (node voltages U over intervals h) exactly as
    solved, on the union of the Ts grid and the coarse nodes (a node inside a step of Ts is a kink
    of the input); check it (:func:`_check`); return the states and inputs at k·Ts, k = 0..n_steps,
    and the copper loss (J) of the whole re-simulation.
    When the move is shorter than n_steps·Ts (the free-time OT, T* < N·Ts) the axis then holds at
    rest on target for the remaining fraction of a step (v_d = 0, v_q = R·i_hold)."""
    i_hold = holding_current_a(p, direction)
    t_nodes = np.concatenate([[0.0], np.cumsum(h)])
    T_end = float(t_nodes[-1])
    t_fine = np.arange(n_steps + 1) * Ts
    inside = t_fine < T_end - 1e-12
    tA = np.union1d(t_fine[inside], t_nodes)
    tA = tA[tA <= T_end]
    vdA, vqA = np.interp(tA, t_nodes, U[:, 0]), np.interp(tA, t_nodes, U[:, 1])
    tB = t_fine[~inside]
    if len(tB) and tB[0] - T_end <= 1e-12:      # the move ends on a sample: no tail
        tB = tB[1:]
    t_all = np.concatenate([tA, [T_end] if len(tB) else [], tB])
    hold_q = p.R_ohm * i_hold
    vd_all = np.concatenate([vdA, np.zeros(len(tB) + (1 if len(tB) else 0))])
    vq_all = np.concatenate([vqA, np.full(len(tB) + (1 if len(tB) else 0), hold_q)])
    X_all, copper = simulate_foh(p, [0.0, i_hold, 0.0, 0.0], vd_all, vq_all, np.diff(t_all),
                                 FINE_SUBSTEPS, direction, decouple_d=not p.field_weakening,
                                 copper=True)
    if not p.field_weakening:
        vd_all = -X_all[:, 2] * p.L_h * X_all[:, 1]
    check_resimulation(p, theta_e, X_all, vd_all, vq_all, i_hold)
    nA = len(tA)
    idx = np.minimum(np.searchsorted(tA, t_fine - 1e-12), nA - 1)    # robust to float noise
    if len(tB):
        idx = np.concatenate([idx[:int(inside.sum())], nA + 1 + np.arange(len(tB))])
    keep = idx
    return X_all[keep], vd_all[keep], vq_all[keep], copper


def _trajectory(axis: Axis, p: PMSMParams, fine: _Fine, direction: float, Ts: float,
                theta0_rad: float = 0.0) -> AxisTrajectory:
    """Solver frame (electrical, positive) -> axis frame (mechanical, signed, mm). The small
    end-angle error of the re-simulation (bounded by ``check_resimulation``) is spread smoothly over the move
    so the trajectory ends exactly on target."""
    X = fine.X
    n = fine.n_steps
    t = np.arange(n + 1) * Ts
    theta_e = X[:, 3].copy()
    pp = p.pole_pairs
    omega = X[:, 2] / pp
    theta = theta_e / pp
    if n > 0:
        alpha = np.gradient(omega, Ts)
    else:
        alpha = np.zeros(1)
    traj = AxisTrajectory(
        t_s=t, theta_rad=theta0_rad + direction * theta, omega_rad_s=direction * omega,
        alpha_rad_s2=direction * alpha, current_a=direction * X[:, 1],
        voltage_v=direction * fine.v_q, position_mm=np.zeros(n + 1), speed_mm_s=np.zeros(n + 1),
        current_d_a=X[:, 0].copy(), voltage_d_v=fine.v_d.copy())
    return traj


def _finish(axis: Axis, traj: AxisTrajectory, distance_rad: float) -> AxisTrajectory:
    th = traj.theta_rad
    if len(th) > 1:
        err = distance_rad - (th[-1] - th[0])
        s = np.linspace(0.0, 1.0, len(th))
        th += err * (3 * s ** 2 - 2 * s ** 3)       # smooth, zero slope at both ends
        traj.omega_rad_s[-1] = 0.0
    traj.position_mm[:] = traj.theta_rad / (2 * math.pi) * axis.mm_per_rev
    traj.speed_mm_s[:] = traj.omega_rad_s / (2 * math.pi) * axis.mm_per_rev
    return traj


def _still(axis: Axis, Ts: float, n_steps: int, role: str) -> AxisSolution:
    z = np.zeros(n_steps + 1)
    p = params_of(axis)
    i_hold = holding_current_a(p)
    iq = np.full(n_steps + 1, i_hold)
    traj = AxisTrajectory(np.arange(n_steps + 1) * Ts, z.copy(), z.copy(), z.copy(), iq,
                          p.R_ohm * iq, z.copy(), z.copy(), z.copy(), z.copy())
    return AxisSolution(role, n_steps, traj, 1.5 * p.R_ohm * i_hold ** 2 * n_steps * Ts, "none")


# ----------------------------------------------------------------------------------------------
# Public interface


# how far below min_steps estimate_steps may be (planner.rapid searches every axis within it):
# -6 % on the datasheet mill's 600 mm moves, within 1 % on the thesis machines
ESTIMATE_REL_ERROR = 0.07


def estimate_steps(axis: Axis, distance_rad: float, Ts: float) -> int:
    """A cheap estimate of :func:`min_steps` (no NLP), for ranking the axes of a rapid: the
    quasi-steady bang-bang time of :mod:`planner.pmsm_estimate`, 0-6 % low on the presets."""
    p = params_of(axis)
    theta_e = abs(distance_rad) * p.pole_pairs
    if theta_e == 0.0:
        return 0
    return max(1, math.ceil(ot_time_estimate_s(p, theta_e) / Ts))


def min_steps(axis: Axis, distance_rad: float, Ts: float) -> int:
    """Smallest number of steps of Ts in which the axis goes rest to rest over the signed
    mechanical shaft angle ``distance_rad`` (the OT horizon), within the limits of its mode: the
    verified fast move of :mod:`planner.pmsm_fast` where there is one, else the NLP."""
    from planner import pmsm_fast
    fast = pmsm_fast.ot_move(axis, distance_rad, Ts)
    return fast.n_steps if fast is not None else nlp_min_steps(axis, distance_rad, Ts)


def solve_ot(axis: Axis, distance_rad: float, Ts: float) -> AxisSolution:
    """Optimal-time move: the verified fast move where there is one, else the NLP."""
    from planner import pmsm_fast
    t0 = time.perf_counter()
    fast = pmsm_fast.ot_move(axis, distance_rad, Ts)
    if fast is None:
        return nlp_solve_ot(axis, distance_rad, Ts)
    return _fast_solution(axis, distance_rad, Ts, fast, "OT", t0)


def solve_oe(axis: Axis, distance_rad: float, n_steps: int, Ts: float) -> AxisSolution:
    """Optimal-energy (minimum copper loss) move over ``distance_rad`` in exactly ``n_steps``·Ts:
    the i_d = 0 QP optimum (:mod:`planner.pmsm_fast`) where no voltage limit is active, else the
    NLP. Raises PlanRejected when the move is infeasible in that time."""
    from planner import pmsm_fast
    t0 = time.perf_counter()
    p = params_of(axis)
    theta_e = abs(distance_rad) * p.pole_pairs
    if theta_e > 0.0 and not _too_short(p, theta_e, n_steps, Ts):
        fast = pmsm_fast.oe_move(axis, distance_rad, n_steps, Ts)
        if fast is not None:
            return _fast_solution(axis, distance_rad, Ts, fast, "OE", t0)
    return nlp_solve_oe(axis, distance_rad, n_steps, Ts)


def _fast_solution(axis: Axis, distance_rad: float, Ts: float, move, role: str, t0: float
                   ) -> AxisSolution:
    p = params_of(axis)
    fine = _Fine(move.n_steps, move.X, move.v_d, move.v_q, 0.0, move.copper_loss_j)
    direction = 1.0 if distance_rad >= 0 else -1.0
    traj = _finish(axis, _trajectory(axis, p, fine, direction, Ts), distance_rad)
    return AxisSolution(role, move.n_steps, traj, move.copper_loss_j, move.solver,
                        time.perf_counter() - t0)


def _too_short(p: PMSMParams, theta_e: float, n_steps: int, Ts: float) -> bool:
    """A lower bound of the OT time (full-current acceleration, no speed limit, no load): below it
    every solver is infeasible, and IPOPT takes long to prove that."""
    return n_steps * Ts < 2.0 * math.sqrt(theta_e / (p.accel_per_a_e * p.I_max_a))


# ----------------------------------------------------------------------------------------------
# The NLP's answers (the oracle of the fast path, and its fallback)


def nlp_min_steps(axis: Axis, distance_rad: float, Ts: float) -> int:
    """The OT horizon from the NLP."""
    return _ot_fine(axis, distance_rad, Ts)[0]


def _ot_fine(axis: Axis, distance_rad: float, Ts: float) -> "tuple[int, _Fine | None, float]":
    p = params_of(axis)
    theta_e = abs(distance_rad) * p.pole_pairs
    if theta_e == 0.0:
        return 0, None, 0.0
    direction = 1.0 if distance_rad >= 0 else -1.0
    t0 = time.perf_counter()
    co = _ot_coarse(p, theta_e, direction)
    n = max(1, math.ceil(co.T_s / Ts - 1e-6))
    key = (p, round(theta_e, 9), direction, n, Ts, "ot")
    fine = _FINE_CACHE.get(key)
    if fine is None:
        # the free-time optimum itself, held at rest for the last fraction of a step: no second
        # NLP (a fixed-time copper-loss re-solve at N·Ts, TOMPC's last step, changes next to
        # nothing with less than one step of slack and cost as much as the OT solve)
        M = len(co.h_s)
        U = co.z[4 * (M + 1):6 * (M + 1)].reshape(M + 1, 2) * p.V_max_v
        X, vd, vq, copper = _resimulate(p, theta_e, direction, co.h_s, U, n, Ts)
        fine = _Fine(n, X, vd, vq, time.perf_counter() - t0, copper)
        _FINE_CACHE[key] = fine
    return n, fine, time.perf_counter() - t0


def nlp_solve_ot(axis: Axis, distance_rad: float, Ts: float) -> AxisSolution:
    """Optimal-time move by the NLP."""
    t0 = time.perf_counter()
    n, fine, _ = _ot_fine(axis, distance_rad, Ts)
    if fine is None:
        return _still(axis, Ts, 0, "OT")
    p = params_of(axis)
    direction = 1.0 if distance_rad >= 0 else -1.0
    traj = _finish(axis, _trajectory(axis, p, fine, direction, Ts), distance_rad)
    return AxisSolution("OT", n, traj, fine.copper_loss_j, "ipopt",
                        time.perf_counter() - t0)


def nlp_solve_oe(axis: Axis, distance_rad: float, n_steps: int, Ts: float) -> AxisSolution:
    """Optimal-energy (minimum copper loss) move by the NLP over ``distance_rad`` in exactly
    ``n_steps``·Ts. Raises PlanRejected when the NLP fails or the move is infeasible in that time."""
    t0 = time.perf_counter()
    p = params_of(axis)
    theta_e = abs(distance_rad) * p.pole_pairs
    if theta_e == 0.0:
        return _still(axis, Ts, n_steps, "OE")
    direction = 1.0 if distance_rad >= 0 else -1.0
    if _too_short(p, theta_e, n_steps, Ts):
        raise PlanRejected(f"PMSM OE: {n_steps} steps of {Ts:g} s are shorter than the fastest "
                           f"possible move over {abs(distance_rad):.4g} rad", Reason.SOLVE_FAILED)
    fine = _fixed(p, theta_e, direction, n_steps, Ts)
    traj = _finish(axis, _trajectory(axis, p, fine, direction, Ts), distance_rad)
    return AxisSolution("OE", n_steps, traj, fine.copper_loss_j, "ipopt",
                        time.perf_counter() - t0)


def problem_for(p: PMSMParams, free_time: bool, M: "int | None" = None) -> _Problem:
    """The NLP of ``p``'s limit structure (built, compiled when possible, on first use; shared by
    every axis with that structure). The benchmarks time this build."""
    return _problem(p, free_time, M)


def clear_solution_caches() -> None:
    """Forget the solved OT and fixed-time moves (the built NLPs stay)."""
    _OT_CACHE.clear()
    _FINE_CACHE.clear()
