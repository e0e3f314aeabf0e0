"""Closed-loop simulation of one axis following a reference trajectory (thesis 5.3.4, 5.4, App. 4).

The reference (position, speed, current and voltage of an :class:`AxisTrajectory`, conventional or
OT/OE) is fed forward into a conventional cascade — P (optionally PD) position loop, P speed loop,
PI current loop — tuned from the axis's bandwidths as in Appendix 4::

    Kpc = L·ω_cc,  Kic = R·ω_cc,  Kps = J·ω_sc/K_t,  Kpp = ω_sc/9     (ω = 2π·bandwidth)

(``K_t`` = λ for DC, (3/2)(p/2)λ for the PMSM). The same controller with the same gains moves the
original and the replanned program, so the comparison is fair. The speed loop's output is limited
to ±I_max (the current circle for a PMSM), the current loop's to ±V_max (the voltage circle
V_dc/√3) with anti-windup.

Feed-forward of the reference *voltage* (``ControllerOptions.voltage_feedforward``, default on):
the references carry the model's input, and feeding it forward makes the current PI correct only
model error; without it the integrator has to build the back-emf (up to the whole 24 V of the
thesis motor) and the current lags by a profile-dependent amount, which would blur the comparison
between profiles with an artefact of the PI rather than of the trajectories.

Plants: DC — the exact ZOH discretisation of (5.5) with the load torque held over each step
(``energy.discretise``); PMSM — the nonlinear dq model (6.14) integrated with fixed RK4 substeps
(``pmsm_substeps`` per control period). The load torque is gravity (constant, sign fixed: positive
pulls towards negative positions) plus static friction: the torque that would bring the shaft to rest
within the step, limited to ±T_static (= Coulomb ``T_static·sign(ω)`` while moving, stiction at rest).

Stand-stills (a dwell, a tool change: a ``planner.trajectory.StandingTrajectory``, held by its
constants) are simulated sample by sample only until the closed loop has settled from the move
before — one more control period changes no state variable beyond round-off — and the rest is the
settled state's per-step energy times the steps left: time and memory do not grow with the
duration, and the result is the sampled simulation's to round-off
(``tests/test_simulate_standstill.py``).

The same closed form serves a sampled reference that holds its axis still for long
(``standing_closed_form``: the axes a long feed leaves standing, :func:`standing_of`), its result
filled onto the reference's grid; and :func:`simulate_runs_in_pieces` simulates an axis once for
two runs (the original and the replanned program) whose references are the same and whose states
agree (:func:`states_agree`).

A long segment (``planner.trajectory.PIECE_STEPS`` steps and more) is simulated in pieces by
:func:`simulate_segment_pieces`, the state carried from piece to piece as from segment to segment:
the same samples and state as the whole segment, its sums to round-off, in the memory of a piece
(``tests/test_simulate_pieces.py``).

``simulate_axis`` carries the controller and plant state (:class:`AxisState`) from segment to
segment; ``simulate_axis_batch`` does the same for a list of consecutive segments in one kernel
call (what the pipeline uses). ``plant_axis`` simulates a different true plant under the
controller tuned for ``axis`` (e.g. inertia +10%, thesis 6.7); ``noise`` adds seeded Gaussian
measurement noise on the current.

Known behaviour worth knowing: a reference whose current steps (the thesis's trapezoids start at
full acceleration, so i_ref jumps 0 -> I_max at t = 0) makes the actual current overshoot I_max by
up to ~20% for a few periods (feed-forward plus P action on the step); OT/OE references start from
zero current and do not. The speed loop's *command* is always limited to ±I_max.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from energy import kernels, reference_loop
from energy.discretise import dc_step
from planner.machine import Axis
from planner import trajectory
from planner.trajectory import AxisTrajectory, StandingTrajectory

#: Largest |eigenvalue|·step of one RK4 substep of the PMSM plant: RK4's local error on a mode of
#: rate r over a step h is ~(r·h)^5/120, i.e. < 1e-7 relative at 0.1 (stability ends at 2.8).
PMSM_RK4_RH = 0.1


def pmsm_substeps(axis: Axis, dt_s: float) -> int:
    """RK4 substeps per control period for a PMSM plant: its fastest rates are the electrical
    R/L and the electrical speed at the highest reachable mechanical speed (field weakening at most
    doubles the no-load speed V_max/(pp·λ))."""
    m = axis.motor
    w_e_max = 2.0 * m.V_max_v / m.lambda_v_s_rad
    rate = max(m.R_ohm / m.L_h, w_e_max)
    return max(1, math.ceil(dt_s * rate / PMSM_RK4_RH))


@dataclass(frozen=True, slots=True)
class ControllerOptions:
    """``position_kd`` is the position loop's derivative gain Kdp (dimensionless: ω* gets
    ``Kdp·(ω_ref − ω)``, the thesis's PD of 5.4, whose value it does not give); 0 = a P loop."""
    voltage_feedforward: bool = True
    position_kd: float = 0.0


@dataclass(frozen=True, slots=True)
class CurrentNoise:
    """Gaussian measurement noise on the current(s), standard deviation ``std_a`` (A), seeded."""
    std_a: float
    seed: int = 0


def draws_noise(noise: "CurrentNoise | None") -> bool:
    """Whether ``noise`` draws anything (a simulation with it is not repeatable from the state
    alone: no shortcut that reuses or extrapolates one applies)."""
    return noise is not None and noise.std_a > 0.0


@dataclass(slots=True)
class AxisState:
    """What one axis carries from one segment to the next: plant state (current(s), mechanical speed
    and angle) and the current PI integrator(s); the noise generator when noise is on."""
    current_a: float = 0.0
    omega_rad_s: float = 0.0
    theta_rad: float = 0.0
    integrator_v: float = 0.0
    current_d_a: float = 0.0
    integrator_d_v: float = 0.0
    rng: "np.random.Generator | None" = None

    def copy(self) -> "AxisState":
        return AxisState(self.current_a, self.omega_rad_s, self.theta_rad, self.integrator_v,
                         self.current_d_a, self.integrator_d_v, self.rng)

    @classmethod
    def at_rest(cls, axis: Axis, ref: AxisTrajectory) -> "AxisState":
        """At rest on the reference's first sample with the reference current flowing (a vertical
        axis holding its weight)."""
        return cls(current_a=float(ref.current_a[0]) if ref.samples else 0.0,
                   omega_rad_s=float(ref.omega_rad_s[0]) if ref.samples else 0.0,
                   theta_rad=float(ref.theta_rad[0]) if ref.samples else 0.0,
                   current_d_a=(float(ref.current_d_a[0])
                                if ref.current_d_a is not None and ref.samples else 0.0))


@dataclass(slots=True)
class SimulatedAxis:
    """One axis over one segment as simulated: ``n + 1`` samples on the reference's grid (sample 0 =
    the state carried in). ``voltage_v[k]`` is the voltage held over [t_k, t_k+1] (the last sample
    repeats it); ``power_w = voltage·current`` (PMSM: (3/2)(v_d i_d + v_q i_q)) at the samples;
    ``energy_j`` the exact cumulative electrical input from the segment start. The scalars are the
    segment's exact integrals (J) and extremes."""
    axis: str
    t_s: np.ndarray
    position_mm: np.ndarray
    speed_mm_s: np.ndarray
    current_a: np.ndarray
    voltage_v: np.ndarray
    power_w: np.ndarray
    energy_j: np.ndarray
    current_d_a: "np.ndarray | None" = None
    voltage_d_v: "np.ndarray | None" = None
    input_energy_j: float = 0.0
    input_energy_noregen_j: float = 0.0
    copper_loss_j: float = 0.0
    friction_loss_j: float = 0.0
    static_work_j: float = 0.0
    mech_work_j: float = 0.0           # shaft work λ∫i·ω dt (= torque·speed)
    kinetic_change_j: float = 0.0
    magnetic_change_j: float = 0.0
    saturated_s: float = 0.0           # time the voltage limit was active
    final_error_mm: float = 0.0        # reference − simulated position at the last sample
    max_error_mm: float = 0.0          # largest |reference − simulated| position over the segment
    peak_current_a: float = 0.0        # largest |i| (PMSM: |(i_d, i_q)|)
    peak_voltage_v: float = 0.0        # largest |v| (PMSM: |(v_d, v_q)|)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1]) if len(self.t_s) else 0.0

    @property
    def samples(self) -> int:
        return len(self.t_s)

    def copy(self) -> "SimulatedAxis":
        """A copy owning its arrays (the batch simulator returns views into shared buffers)."""
        out = SimulatedAxis.__new__(SimulatedAxis)
        for name in self.__slots__:
            value = getattr(self, name)
            setattr(out, name, value.copy() if isinstance(value, np.ndarray) else value)
        return out


def controller_vector(axis: Axis, dt_s: float, options: ControllerOptions) -> np.ndarray:
    """The gains of Appendix 4 for ``axis`` in the layout ``reference_loop.CTRL``."""
    m = axis.motor
    w_cc = 2.0 * math.pi * axis.current_bw_hz
    w_sc = 2.0 * math.pi * axis.speed_bw_hz
    if m.kind == "dc":
        k_t = m.lambda_v_s_rad
    else:
        k_t = 1.5 * m.pole_pairs * m.lambda_v_s_rad
    Kps = axis.J_total_kg_m2 * w_sc / k_t
    # Appendix 4 sets Kpp = ω_sc/9 (damping 3/2 with the speed loop as a first-order lag of ω_sc);
    # the axis's own position bandwidth (default 3.5 Hz = ω_sc/10) is the documented nominal.
    Kpp = w_sc / 9.0
    return np.array([m.L_h * w_cc, m.R_ohm * w_cc, Kps, Kpp, options.position_kd,
                     m.I_max_a, m.V_max_v, dt_s, 1.0 if options.voltage_feedforward else 0.0])


_controller_vector = lru_cache(maxsize=512)(controller_vector)


@lru_cache(maxsize=512)
def _dc_plant_vector(plant: Axis) -> np.ndarray:
    pm = plant.motor
    return np.array([pm.lambda_v_s_rad, plant.J_total_kg_m2, pm.B_n_m_s_rad,
                     plant.static_torque_n_m, plant.gravity_torque_n_m,
                     plant.mm_per_rev / (2.0 * math.pi)])


_DEFAULT_OPTIONS = ControllerOptions()
_NO_NOISE = np.zeros(0)


def simulate_axis(axis: Axis, ref: AxisTrajectory, state: "AxisState | None" = None, *,
                  dt_s: float, plant_axis: "Axis | None" = None,
                  noise: "CurrentNoise | None" = None,
                  controller: "ControllerOptions | None" = None,
                  engine: str = "kernel") -> "tuple[SimulatedAxis, AxisState]":
    """Simulate ``axis`` following ``ref`` (sampled at ``dt_s``) from ``state`` (``None`` = at rest on
    the reference's start). Returns the simulated segment and the state at its end (a new object;
    ``state`` is not modified). ``engine="python"`` runs the plain reference loop (slow; the oracle).
    """
    sims, st = simulate_axis_batch(axis, [ref], state, dt_s=dt_s, plant_axis=plant_axis,
                                   noise=noise, controller=controller, engine=engine)
    return sims[0], st


def _cat(arrays: "list[np.ndarray]") -> np.ndarray:
    """The references end to end, float64, as a read-only view: a plan's arrays are read-only, a
    concatenation is not, and numba compiles a kernel once for each argument type it meets (a
    second compile of the PMSM kernel on a fresh install, 1.8 s)."""
    out = (np.ascontiguousarray(arrays[0], dtype=float) if len(arrays) == 1
           else np.concatenate(arrays).astype(float, copy=False)).view()
    out.flags.writeable = False
    return out


def simulate_axis_batch(axis: Axis, refs: "list[AxisTrajectory]",
                        state: "AxisState | None" = None, *, dt_s: float,
                        plant_axis: "Axis | None" = None, noise: "CurrentNoise | None" = None,
                        controller: "ControllerOptions | None" = None,
                        engine: str = "kernel", standing_closed_form: bool = False,
                        cruise_closed_form: bool = False
                        ) -> "tuple[list[SimulatedAxis], AxisState]":
    """Simulate consecutive segments of one axis (the state carried from each to the next) in one
    kernel call; the same results as one :func:`simulate_axis` call per reference, in a fraction
    of the time when segments are short. The simulated arrays are views into shared buffers.
    ``standing_closed_form``: a sampled reference of more than STANDING_MIN_STEPS steps that holds
    the axis still (:func:`standing_of`) is simulated as the stand-still it is (closed form once
    settled; its result on the reference's whole grid, :func:`_on_grid`) — its figures the sampled
    ones to round-off (no effect with current noise). ``cruise_closed_form``: the same for a
    sampled reference whose axis cruises (:func:`cruise_of`: constant speed, current and voltage
    for more than CRUISE_MIN_STEPS steps): sampled until the loop has settled on the cruise, the
    rest of it the settled step repeated (:func:`_simulate_cruise`), on the reference's grid; and
    a run of short references holding the axis still with the same inputs
    (:func:`_held_runs`) likewise."""
    if engine not in ("kernel", "python"):
        raise ValueError(f"engine must be 'kernel' or 'python', not {engine!r}")
    nonempty = [r for r in refs if r.samples]
    if state is None:
        st = AxisState.at_rest(axis, nonempty[0]) if nonempty else AxisState()
    else:
        st = state.copy()
    args = dict(dt_s=dt_s, plant_axis=plant_axis, noise=noise, controller=controller, engine=engine)
    closed_form = standing_closed_form and not draws_noise(noise)
    cruising = cruise_closed_form and not draws_noise(noise)
    out: "list[SimulatedAxis]" = []
    run: "list[AxisTrajectory]" = []
    held_runs = _held_runs(refs) if cruising and len(refs) > 1 else {}
    j = 0
    while j < len(refs):
        ref = refs[j]
        j += 1
        end = held_runs.get(j - 1)
        standing = (ref if isinstance(ref, StandingTrajectory)
                    else standing_of(ref, dt_s) if closed_form and end is None else None)
        cruise = cruise_of(ref) if cruising and standing is None and end is None else None
        if standing is not None or cruise is not None or end is not None:
            if run:
                sims, st = _simulate_sampled(axis, run, st, **args)
                out.extend(sims)
                run = []
            if end is not None:
                sims, st = _simulate_held_run(axis, refs[j - 1:end], st, **args)
                out.extend(sims)
                j = end
                continue
            if cruise is not None:
                sim, st = _simulate_cruise(axis, ref, cruise, st, **args)
                out.append(sim)
                continue
            sim, st = _simulate_standstill(axis, standing, st, **args)
            out.append(sim if standing is ref else _on_grid(sim, ref, dt_s))
        else:
            run.append(ref)
    if run or not out:
        sims, st = _simulate_sampled(axis, run, st, **args)
        out.extend(sims)
    return out, st


def _simulate_sampled(axis: Axis, refs: "list[AxisTrajectory]", st: AxisState, *, dt_s: float,
                      plant_axis: "Axis | None", noise: "CurrentNoise | None",
                      controller: "ControllerOptions | None", engine: str
                      ) -> "tuple[list[SimulatedAxis], AxisState]":
    """:func:`simulate_axis_batch` over sampled references only; ``st`` is updated in place."""
    plant = plant_axis or axis
    options = controller or _DEFAULT_OPTIONS
    nonempty = [r for r in refs if r.samples]
    if not nonempty:
        empty = np.zeros(0)
        return [SimulatedAxis(axis.name, empty, empty, empty, empty, empty, empty, empty)
                for _ in refs], st
    counts = np.array([r.samples for r in nonempty], dtype=np.int64)
    offsets = np.zeros(len(nonempty) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    N = int(offsets[-1])
    ctrl = _controller_vector(axis, dt_s, options)
    if draws_noise(noise) and st.rng is None:
        st.rng = np.random.default_rng(noise.seed)
    noisy = st.rng is not None and draws_noise(noise)
    pm = plant.motor
    totals = np.zeros((len(nonempty), 11))
    mm_per_rad = plant.mm_per_rev / (2.0 * math.pi)
    th_ref = _cat([r.theta_rad for r in nonempty])
    w_ref = _cat([r.omega_rad_s for r in nonempty])
    i_ref = _cat([r.current_a for r in nonempty])
    v_ref = _cat([r.voltage_v for r in nonempty])
    position, speed, e = np.empty(N), np.empty(N), np.empty(N)
    i, v, power = np.empty(N), np.empty(N), np.empty(N)
    i_d = v_d = None
    python = engine == "python"
    if pm.kind == "dc":
        noise_arr = st.rng.normal(0.0, noise.std_a, N - len(nonempty)) if noisy else _NO_NOISE
        step = dc_step(pm.R_ohm, pm.L_h, pm.lambda_v_s_rad, plant.J_total_kg_m2, pm.B_n_m_s_rad,
                       dt_s)
        pvec = _dc_plant_vector(plant)
        s = np.array([st.current_a, st.omega_rad_s, st.theta_rad, st.integrator_v])
        if python:
            for j in range(len(nonempty)):
                a, b = offsets[j], offsets[j + 1]
                nz = noise_arr[a - j:b - j - 1] if noisy else noise_arr
                reference_loop.dc_loop(ctrl, pvec, step.Phi, step.Q, th_ref[a:b], w_ref[a:b],
                                       i_ref[a:b], v_ref[a:b], nz, s, i[a:b], speed[a:b],
                                       position[a:b], v[a:b], power[a:b], e[a:b], totals[j])
        else:
            kernels.dc_kernel_batch(ctrl, pvec, step.Phi, step.Qflat, offsets, th_ref, w_ref,
                                    i_ref, v_ref, noise_arr, s, i, speed, position, v, power, e,
                                    totals)
        st.current_a, st.omega_rad_s, st.theta_rad, st.integrator_v = (float(x) for x in s)
    else:
        if noisy:      # drawn segment by segment, d then q: the stream of one call each
            draws = [(st.rng.normal(0.0, noise.std_a, r.samples - 1),
                      st.rng.normal(0.0, noise.std_a, r.samples - 1)) for r in nonempty]
            nd = np.concatenate([d for d, _ in draws])
            nq = np.concatenate([q for _, q in draws])
        else:
            nd = nq = _NO_NOISE
        pvec = np.array([pm.R_ohm, pm.L_h, pm.lambda_v_s_rad, pm.pole_pairs, plant.J_total_kg_m2,
                         pm.B_n_m_s_rad, plant.static_torque_n_m, plant.gravity_torque_n_m,
                         mm_per_rad])
        s = np.array([st.current_d_a, st.current_a, st.omega_rad_s, st.theta_rad,
                      st.integrator_d_v, st.integrator_v])
        idr = _cat([r.current_d_a if r.current_d_a is not None else np.zeros(r.samples)
                    for r in nonempty])
        vdr = _cat([r.voltage_d_v if r.voltage_d_v is not None else np.zeros(r.samples)
                    for r in nonempty])
        i_d, v_d = np.empty(N), np.empty(N)
        sub = pmsm_substeps(plant, dt_s)
        if python:
            for j in range(len(nonempty)):
                a, b = offsets[j], offsets[j + 1]
                ndj = nd[a - j:b - j - 1] if noisy else nd
                nqj = nq[a - j:b - j - 1] if noisy else nq
                reference_loop.pmsm_loop(ctrl, pvec, sub, th_ref[a:b], w_ref[a:b], i_ref[a:b],
                                         v_ref[a:b], idr[a:b], vdr[a:b], ndj, nqj, s, i_d[a:b],
                                         i[a:b], speed[a:b], position[a:b], v_d[a:b], v[a:b],
                                         power[a:b], e[a:b], totals[j])
        else:
            kernels.pmsm_kernel_batch(ctrl, pvec, sub, offsets, th_ref, w_ref, i_ref, v_ref, idr,
                                      vdr, nd, nq, s, i_d, i, speed, position, v_d, v, power, e,
                                      totals)
        (st.current_d_a, st.current_a, st.omega_rad_s, st.theta_rad, st.integrator_d_v,
         st.integrator_v) = (float(x) for x in s)
    J = plant.J_total_kg_m2
    half_L = 0.5 * pm.L_h if pm.kind == "dc" else 0.75 * pm.L_h
    out: "list[SimulatedAxis]" = []
    rows = totals.tolist()
    bounds = offsets.tolist()
    # end samples of every segment at once (Python floats), not one numpy scalar at a time
    first, last = offsets[:-1], offsets[1:] - 1
    w0s = (speed[first] / mm_per_rad).tolist()
    w1s = (speed[last] / mm_per_rad).tolist()
    sq0s = i[first] ** 2
    sq1s = i[last] ** 2
    if i_d is not None:
        sq0s = sq0s + i_d[first] ** 2
        sq1s = sq1s + i_d[last] ** 2
    sq0s, sq1s = sq0s.tolist(), sq1s.tolist()
    j = 0
    for ref in refs:
        if not ref.samples:
            empty = np.zeros(0)
            out.append(SimulatedAxis(axis.name, empty, empty, empty, empty, empty, empty, empty))
            continue
        a, b = bounds[j], bounds[j + 1]
        t = rows[j]
        w0, w1 = w0s[j], w1s[j]
        out.append(SimulatedAxis(
            axis.name, ref.t_s, position[a:b], speed[a:b], i[a:b], v[a:b], power[a:b], e[a:b],
            None if i_d is None else i_d[a:b], None if v_d is None else v_d[a:b],
            t[0], t[1], t[2], t[3], t[4], t[5], 0.5 * J * (w1 * w1 - w0 * w0),
            half_L * (sq1s[j] - sq0s[j]), t[6] * dt_s, t[8], t[7], t[9], t[10]))
        j += 1
    return out, st


#: A stand-still is simulated sample by sample, in chunks of STANDSTILL_CHUNK steps, only until the
#: closed loop has settled (the transient the previous move left); the rest is the settled state's
#: energy per step times the steps left. The samples of the first STANDSTILL_KEEP steps are kept for
#: the log and the plots, beyond that only the totals (memory does not grow with the duration).
STANDSTILL_CHUNK = 4096
STANDSTILL_KEEP = 100_000
#: Settled: one more control period changes no state variable (currents, speed, angle, integrators)
#: by more than this, relative to 1 + |value| — round-off, so the extrapolated tail is the sampled
#: one to round-off (``tests/test_simulate_standstill.py``).
SETTLED_TOL = 1e-13

_STATE_FIELDS = ("current_a", "omega_rad_s", "theta_rad", "integrator_v", "current_d_a",
                 "integrator_d_v")
_SUMMED = ("input_energy_j", "input_energy_noregen_j", "copper_loss_j", "friction_loss_j",
           "static_work_j", "mech_work_j")
_ARRAYS = ("position_mm", "speed_mm_s", "current_a", "voltage_v", "power_w", "current_d_a",
           "voltage_d_v")


#: A sampled reference that holds its axis still is treated as a stand-still
#: (``standing_closed_form``) only beyond this many steps: a stand-still costs a few kernel calls of its own (a probe, a
#: chunk), which a shorter reference costs less sampled in its batch's one call.
STANDING_MIN_STEPS = 4096


def _constant(a: np.ndarray) -> "float | None":
    """The value of ``a`` when all its elements have the same bits (+0.0 and -0.0 differ), else
    None."""
    bits = a.view(np.uint64) if a.dtype == np.float64 and a.ndim == 1 else None
    if bits is None or not len(bits) or not (bits == bits[0]).all():
        return None
    return float(a[0])


def standing_of(ref: AxisTrajectory, dt_s: float) -> "StandingTrajectory | None":
    """``ref`` as the :class:`StandingTrajectory` it is when it holds its axis still for more than
    STANDING_MIN_STEPS steps (and at most STANDSTILL_KEEP: all its settling's samples are kept,
    which :func:`_on_grid` needs) — the inputs the simulator reads (angle, speed, current(s),
    voltage(s)) constant, the speed and the d-axis quantities +0.0 — so that
    ``standing_of(ref).sampled()`` feeds the simulator the same bits as ``ref``; else None."""
    if (isinstance(ref, StandingTrajectory)
            or not STANDING_MIN_STEPS < ref.samples - 1 <= STANDSTILL_KEEP):
        return None
    if _constant(ref.omega_rad_s) != 0.0 or np.signbit(ref.omega_rad_s[0]):
        return None
    held = [_constant(ref.theta_rad), _constant(ref.current_a), _constant(ref.voltage_v)]
    pmsm = ref.current_d_a is not None
    if pmsm:
        for arr in (ref.current_d_a, ref.voltage_d_v):
            value = None if arr is None else _constant(arr)
            if value != 0.0 or np.signbit(arr[0]):
                return None
    if any(value is None for value in held):
        return None
    theta, current, voltage = held
    return StandingTrajectory(dt_s, ref.samples - 1, theta, float(ref.position_mm[0]), current,
                              voltage, pmsm)


def _on_grid(sim: SimulatedAxis, ref: AxisTrajectory, dt_s: float) -> SimulatedAxis:
    """A stand-still's result (the samples of its settling, steps 0..k, and its end point) on
    every sample of ``ref``'s grid, as the sampled simulation would give it: past step k the
    settled state (the end point's values) and an energy growing by the same amount each step."""
    n = ref.samples - 1
    k = int(round(float(sim.t_s[-2]) / dt_s)) if sim.samples > 1 else 0
    out = SimulatedAxis.__new__(SimulatedAxis)
    for name in SimulatedAxis.__slots__:
        value = getattr(sim, name)
        if isinstance(value, np.ndarray) and name != "t_s" and k < n:
            full = np.empty(n + 1)
            full[:k + 1] = value[:k + 1]
            if name == "energy_j":
                e_k, e_n = float(value[k]), float(value[-1])
                full[k + 1:] = e_k + (e_n - e_k) * (np.arange(1, n - k + 1) / (n - k))
            else:
                full[k + 1:] = value[-1]
            value = full
        setattr(out, name, value)
    out.t_s = ref.t_s
    return out


#: A sampled reference is simulated as a cruise (``cruise_closed_form``) only where it holds its
#: speed, current(s) and voltage(s) for more than this many steps (a cruise costs kernel calls of
#: its own, one per CRUISE_CHUNK steps until settled; a short one costs less sampled in its
#: batch's one call). It is sampled in chunks of CRUISE_CHUNK steps until two in a row agree.
CRUISE_MIN_STEPS = 4096
CRUISE_CHUNK = 1024
#: The cruise's angle must advance by the same step throughout to this relative tolerance (the
#: reference's round-off; a reference that accelerates by any amount is not a cruise).
CRUISE_LINEAR_TOL = 1e-12
#: Settled on a cruise: two consecutive chunks' energies per step (every summed figure) agree to
#: this, relative to the chunk's input energy, and the state (the angle relative to the
#: reference's) changed over the chunk by no more than CRUISE_STATE_TOL relative to 1 + |value|.
#: Per chunk, not per step: the state jitters by round-off of the reference's angle (a few 1e-14
#: at 100 rad), which a chunk's sums average out and a step's change does not. Measured on 6 s
#: trapezoids (DC and PMSM): the repeated step's energies 1e-12 of the sampled ones.
CRUISE_SETTLED_TOL = 1e-12
CRUISE_STATE_TOL = 1e-11
#: ... and the last CRUISE_TAIL samples of the chunk hold one state to CRUISE_TAIL_TOL relative
#: to 1 + |value|: not a limit cycle (whose swings are of the order of the values), only the
#: step-to-step jitter of the reference's round-off (measured up to 1.2e-11 on a PMSM's voltage).
CRUISE_TAIL = 8
CRUISE_TAIL_TOL = 1e-9


def _same_bits(a: np.ndarray) -> np.ndarray:
    """Per step k (``len(a) − 1`` of them): whether ``a[k]`` has the bits of ``a[k + 1]``."""
    bits = a.view(np.uint64)
    return bits[1:] == bits[:-1]


def cruise_of(ref: AxisTrajectory) -> "tuple[int, int] | None":
    """The longest run of samples ``a..b`` of ``ref`` over which every input of the simulator
    but the angle holds its bits (speed, current(s), voltage(s)) and the angle advances by one
    step (to CRUISE_LINEAR_TOL; a step of zero is a stand-still), when it is more than
    CRUISE_MIN_STEPS steps long; else None. Over such a run the closed loop sees the same inputs
    at every step relative to the reference's angle, and its state relative to that angle
    settles: a feed's cruise, or an axis standing through part of a long segment."""
    n = ref.samples - 1
    if isinstance(ref, StandingTrajectory) or n <= CRUISE_MIN_STEPS:
        return None
    w = ref.omega_rad_s
    if w.dtype != np.float64:
        return None
    same = _same_bits(w)
    for arr in (ref.current_a, ref.voltage_v, ref.current_d_a, ref.voltage_d_v):
        if arr is not None:
            same &= _same_bits(np.asarray(arr, dtype=float))
    # runs of steps k whose sample k has the bits of k + 1: samples a..b, b − a steps
    edges = np.flatnonzero(np.diff(np.concatenate(([0], same.view(np.int8), [0]))))
    if not len(edges):
        return None
    starts, ends = edges[0::2], edges[1::2]
    j = int(np.argmax(ends - starts))
    a, b = int(starts[j]), int(ends[j])
    if b - a <= CRUISE_MIN_STEPS:
        return None
    th = ref.theta_rad[a:b + 1]
    step = (float(th[-1]) - float(th[0])) / (b - a)
    drift = th - (float(th[0]) + step * np.arange(b - a + 1))
    scale = max(abs(float(th[0])), abs(float(th[-1])), 1.0)
    if float(np.abs(drift).max()) > CRUISE_LINEAR_TOL * scale:
        return None
    return a, b


def _cruise_settled(prev: SimulatedAxis, chunk: SimulatedAxis, before: AxisState,
                    after: AxisState, ref_before: float, ref_after: float) -> bool:
    """Two consecutive chunks of a cruise, ``prev`` and ``chunk`` (from state ``before`` to
    ``after``, the reference's angle ``ref_before`` to ``ref_after``), show the loop settled: their
    figures per step agree (CRUISE_SETTLED_TOL), the state over ``chunk`` (CRUISE_STATE_TOL)."""
    m_prev, m = prev.samples - 1, chunk.samples - 1
    scale = CRUISE_SETTLED_TOL * max(abs(chunk.input_energy_j), chunk.input_energy_noregen_j,
                                     chunk.copper_loss_j, 1e-300) / m
    for name in _SUMMED + ("saturated_s",):
        if abs(getattr(chunk, name) / m - getattr(prev, name) / m_prev) > scale:
            return False
    for name in _STATE_FIELDS:
        if name == "theta_rad":
            x, y = ref_before - before.theta_rad, ref_after - after.theta_rad
        else:
            x, y = getattr(before, name), getattr(after, name)
        if abs(y - x) > CRUISE_STATE_TOL * (1.0 + abs(y)):
            return False
    # and from step to step over the chunk's last steps: a loop in a limit cycle whose period
    # divides the chunk (a drive sampled too slowly for its current loop) is not settled
    for name in ("current_a", "speed_mm_s", "voltage_v", "current_d_a", "voltage_d_v"):
        arr = getattr(chunk, name)
        if arr is not None:
            tail = arr[-CRUISE_TAIL:]
            if float(tail.max() - tail.min()) > CRUISE_TAIL_TOL * (1.0 + abs(float(tail[-1]))):
                return False
    return True


def _settled_cruise(chunk: SimulatedAxis, ref: AxisTrajectory, lo: int, hi: int,
                    error_rad: float, mm_per_rad: float) -> SimulatedAxis:
    """Samples ``lo..hi`` of a cruise on which the closed loop has settled (``chunk``: the steps
    before ``lo``, the last of those that showed it; ``error_rad`` the reference's angle less the
    simulated one at ``lo``): every step the chunk's mean step, the samples the chunk's last,
    the angle the reference's less that error, the energy growing by the mean step."""
    m = hi - lo
    per = m / (chunk.samples - 1)
    th_ref = ref.theta_rad

    def held(arr):
        return None if arr is None else np.full(m + 1, float(arr[-1]))
    return SimulatedAxis(
        chunk.axis, ref.t_s[lo:hi + 1], (np.asarray(th_ref[lo:hi + 1]) - error_rad) * mm_per_rad,
        held(chunk.speed_mm_s), held(chunk.current_a), held(chunk.voltage_v),
        held(chunk.power_w),
        chunk.input_energy_j / (chunk.samples - 1) * np.arange(m + 1, dtype=float),
        held(chunk.current_d_a), held(chunk.voltage_d_v),
        *(per * getattr(chunk, name) for name in _SUMMED), 0.0, 0.0, per * chunk.saturated_s,
        error_rad * mm_per_rad, chunk.max_error_mm, chunk.peak_current_a, chunk.peak_voltage_v)


def _simulate_cruise(axis: Axis, ref: AxisTrajectory, cruise: "tuple[int, int]", st: AxisState,
                     *, dt_s: float, **args) -> "tuple[SimulatedAxis, AxisState]":
    """``ref`` whose samples ``a..b`` are a cruise (:func:`cruise_of`) from ``st``: sampled up to
    ``a``, then in chunks of CRUISE_CHUNK steps until two in a row show the loop settled
    (:func:`_cruise_settled`); the rest of the cruise is the last chunk's mean step repeated
    (:func:`_settled_cruise`), the state carried to ``b`` with the angle advanced by the
    reference's; then sampled to the end. The result is on the reference's whole grid."""
    a, b = cruise
    n = ref.samples - 1
    mm_per_rad = (args.get("plant_axis") or axis).mm_per_rev / (2.0 * math.pi)
    parts: "list[SimulatedAxis]" = []

    def sampled(lo: int, hi: int) -> SimulatedAxis:
        nonlocal st
        (sim,), st = _simulate_sampled(axis, [ref.window(lo, hi)], st, dt_s=dt_s, **args)
        parts.append(sim)
        return sim

    if a > 0:
        sampled(0, a)
    k, prev = a, None
    th_ref = ref.theta_rad
    while k < b:
        m = min(CRUISE_CHUNK, b - k)
        before = st.copy()
        chunk = sampled(k, k + m)
        k += m
        if (prev is not None and m == CRUISE_CHUNK and k < b
                and _cruise_settled(prev, chunk, before, st, float(th_ref[k - m]),
                                    float(th_ref[k]))):
            error_rad = float(th_ref[k]) - st.theta_rad
            parts.append(_settled_cruise(chunk, ref, k, b, error_rad, mm_per_rad))
            st.theta_rad = float(th_ref[b]) - error_rad
            k = b
        prev = chunk
    if b < n:
        sampled(b, n)
    return _joined(parts), st


def _held_key(ref: AxisTrajectory) -> "tuple | None":
    """The bits of the inputs of a sampled reference that holds its axis still throughout (angle,
    speed, current(s), voltage(s) each constant), else None: references with the same key feed
    the simulator the same inputs. (A reference of more than STANDING_MIN_STEPS steps is
    :func:`standing_of`'s.)"""
    if isinstance(ref, StandingTrajectory) or not 1 < ref.samples <= STANDING_MIN_STEPS + 1:
        return None
    w, th = ref.omega_rad_s, ref.theta_rad
    if w[0] != 0.0 or w[-1] != 0.0 or th[0] != th[-1]:      # a moving axis, told cheaply
        return None
    key = []
    for arr in (th, w, ref.current_a, ref.voltage_v, ref.current_d_a, ref.voltage_d_v):
        if arr is None:
            key.append(None)
            continue
        if arr.dtype != np.float64 or _constant(arr) is None:
            return None
        key.append(int(arr[:1].view(np.uint64)[0]))
    return tuple(key)


def _held_runs(refs: "list[AxisTrajectory]") -> "dict[int, int]":
    """{first: end} of the runs ``refs[first:end]`` of consecutive references that hold the axis
    still with the same inputs (:func:`_held_key`), of more than CRUISE_MIN_STEPS steps in all
    and two references at least: a stand-still through a stretch of short segments (the axis a
    contour leaves standing)."""
    runs, first, key, steps = {}, 0, None, 0
    keys = [_held_key(ref) for ref in refs] + [None]
    for j, k in enumerate(keys):
        if k is None or k != key:
            if key is not None and j - first >= 2 and steps > CRUISE_MIN_STEPS:
                runs[first] = j
            first, key, steps = j, k, 0
        if k is not None:
            steps += refs[j].samples - 1
    return runs


def _simulate_held_run(axis: Axis, refs: "list[AxisTrajectory]", st: AxisState, *,
                       dt_s: float, **args) -> "tuple[list[SimulatedAxis], AxisState]":
    """A run of references holding the axis still with the same inputs (:func:`_held_runs`):
    each sampled on its own until two in a row show the loop settled (:func:`_cruise_settled`),
    the rest the last one's mean step repeated on their grids (:func:`_settled_cruise`), the
    state carried through unchanged."""
    mm_per_rad = (args.get("plant_axis") or axis).mm_per_rev / (2.0 * math.pi)
    out: "list[SimulatedAxis]" = []
    prev = settled = None
    error_rad = 0.0
    for ref in refs:
        n = ref.samples - 1
        if settled is not None:
            out.append(_settled_cruise(settled, ref, 0, n, error_rad, mm_per_rad))
            continue
        before = st.copy()
        (sim,), st = _simulate_sampled(axis, [ref], st, dt_s=dt_s, **args)
        out.append(sim)
        held = float(ref.theta_rad[0])
        if prev is not None and _cruise_settled(prev, sim, before, st, held, held):
            settled, error_rad = sim, held - st.theta_rad
        prev = sim
    return out, st


def _joined(parts: "list[SimulatedAxis]") -> SimulatedAxis:
    """Consecutive pieces of one segment (each piece's first sample the previous one's last) as
    the segment's one :class:`SimulatedAxis`: arrays end to end (each piece's last sample left to
    the next, whose first holds the voltage held after it), energy cumulative, sums summed,
    extremes the largest."""
    if len(parts) == 1:
        return parts[0]
    arrays = {name: [] for name in ("t_s",) + _ARRAYS}
    energy, e0 = [], 0.0
    for j, sim in enumerate(parts):
        hi = sim.samples if j == len(parts) - 1 else sim.samples - 1
        for name, chunks in arrays.items():
            arr = getattr(sim, name)
            if arr is not None:
                chunks.append(arr[:hi])
        energy.append(e0 + sim.energy_j[:hi])
        e0 += float(sim.energy_j[-1])
    cat = {name: (np.concatenate(chunks) if chunks else None) for name, chunks in arrays.items()}
    last = parts[-1]
    return SimulatedAxis(
        last.axis, cat["t_s"], cat["position_mm"], cat["speed_mm_s"], cat["current_a"],
        cat["voltage_v"], cat["power_w"], np.concatenate(energy), cat["current_d_a"],
        cat["voltage_d_v"], *(math.fsum(getattr(p, name) for p in parts) for name in _SUMMED),
        sum(p.kinetic_change_j for p in parts), sum(p.magnetic_change_j for p in parts),
        sum(p.saturated_s for p in parts), last.final_error_mm,
        max(p.max_error_mm for p in parts), max(p.peak_current_a for p in parts),
        max(p.peak_voltage_v for p in parts))


def states_agree(a: "AxisState | None", b: "AxisState | None") -> bool:
    """``a`` and ``b`` differ in no state variable by more than SETTLED_TOL relative to
    1 + |value| — round-off — and neither draws noise (``None``, at rest on the reference's start,
    agrees only with ``None``). Two closed loops from such states follow one reference to the same
    figures to round-off (the loop is stable: it damps a difference, never amplifies it beyond its
    gain), which is what lets a stand-still's settled tail be extrapolated and the two versions of
    a segment share one simulation. (Bitwise equality is rarer than it looks: the current PI's
    integrator keeps an ulp of difference long after every other variable agrees to the bit.)"""
    if a is None or b is None:
        return a is b
    if a.rng is not None or b.rng is not None:
        return False
    for name in _STATE_FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        if abs(y - x) > SETTLED_TOL * (1.0 + abs(y)):
            return False
    return True


def _simulate_standstill(axis: Axis, ref: StandingTrajectory, st: AxisState, *, dt_s: float,
                         **args) -> "tuple[SimulatedAxis, AxisState]":
    """One stand-still (no commanded motion for ``ref.n_steps`` steps) from ``st``: sampled until the
    loop settles, then in closed form. The result holds the samples of the settling (at most
    STANDSTILL_KEEP steps) and the segment's end point; its totals are those of the whole
    duration. With current noise there is no rest state: it is simulated in chunks throughout."""
    noise = args.get("noise")
    noisy = draws_noise(noise)
    n = ref.n_steps
    chunk = ref.steps(min(STANDSTILL_CHUNK, n)).sampled()
    probe = ref.steps(1).sampled()
    kept: "list[tuple[int, SimulatedAxis]]" = []     # (first step, chunk) of the kept samples
    sums = dict.fromkeys(_SUMMED, 0.0)
    kinetic = magnetic = saturated = 0.0
    max_error = peak_i = peak_v = 0.0
    last: "SimulatedAxis | None" = None
    done = 0

    def account(sim: SimulatedAxis, first_step: int, times: int = 1) -> None:
        nonlocal kinetic, magnetic, saturated, max_error, peak_i, peak_v, last
        for name in _SUMMED:
            sums[name] += times * getattr(sim, name)
        if times == 1:                         # the settled steps change neither (to round-off)
            kinetic += sim.kinetic_change_j
            magnetic += sim.magnetic_change_j
        saturated += times * sim.saturated_s
        max_error = max(max_error, sim.max_error_mm)
        peak_i, peak_v = max(peak_i, sim.peak_current_a), max(peak_v, sim.peak_voltage_v)
        if first_step < STANDSTILL_KEEP:
            kept.append((first_step, sim))
        last = sim

    while done < n:
        if not noisy:     # a probe first: an axis that stood before arrives settled
            before = st.copy()
            (sim,), st = _simulate_sampled(axis, [probe], st, dt_s=dt_s, **args)
            account(sim, done)
            done += 1
            if states_agree(before, st) and done < n:
                account(sim, STANDSTILL_KEEP, times=n - done)   # the settled steps left, per step
                done = n
            if done >= n:
                break
        m = min(STANDSTILL_CHUNK, n - done)
        (sim,), st = _simulate_sampled(axis, [chunk if m == chunk.samples - 1
                                              else ref.steps(m).sampled()], st, dt_s=dt_s, **args)
        account(sim, done)
        done += m
    assert last is not None
    parts = {name: [] for name in _ARRAYS}
    times, energy = [], []
    e0 = 0.0
    for j, (first_step, sim) in enumerate(kept):
        # a chunk's first sample is the previous one's last, where the voltage held after it is
        # known: each chunk gives its samples but the last, the last chunk kept all of them
        hi = sim.samples if j == len(kept) - 1 else sim.samples - 1
        times.append((first_step + np.arange(hi)) * dt_s)
        energy.append(e0 + sim.energy_j[:hi])
        e0 += float(sim.energy_j[-1])
        for name in _ARRAYS:
            arr = getattr(sim, name)
            if arr is not None:
                parts[name].append(arr[:hi])
    kept_steps = kept[-1][0] + kept[-1][1].samples - 1
    if kept_steps < n:                         # the end point of what was not kept
        times.append(np.array([n * dt_s]))
        energy.append(np.array([sums["input_energy_j"]]))
        for name in _ARRAYS:
            arr = getattr(last, name)
            if arr is not None:
                parts[name].append(arr[-1:])
    cat = {name: (np.concatenate(p) if p else None) for name, p in parts.items()}
    return SimulatedAxis(
        axis.name, np.concatenate(times), cat["position_mm"], cat["speed_mm_s"], cat["current_a"],
        cat["voltage_v"], cat["power_w"], np.concatenate(energy), cat["current_d_a"],
        cat["voltage_d_v"], *(sums[name] for name in _SUMMED),
        kinetic, magnetic, saturated, last.final_error_mm, max_error, peak_i, peak_v), st


def standing_trajectory(axis: Axis, position_mm: float, n_samples: int, dt_s: float,
                        current_a: float = 0.0) -> AxisTrajectory:
    """A reference that stands at ``position_mm`` for ``n_samples`` samples, holding
    ``current_a`` (for an axis a segment's trajectories leave out)."""
    theta = position_mm * axis.rad_per_mm
    z = np.zeros(n_samples)
    return AxisTrajectory(t_s=np.arange(n_samples) * dt_s, theta_rad=np.full(n_samples, theta),
                          omega_rad_s=z, alpha_rad_s2=z.copy(), current_a=np.full(n_samples, current_a),
                          voltage_v=np.full(n_samples, current_a * axis.motor.R_ohm),
                          position_mm=np.full(n_samples, position_mm), speed_mm_s=z.copy(),
                          current_d_a=None if axis.motor.kind == "dc" else z.copy(),
                          voltage_d_v=None if axis.motor.kind == "dc" else z.copy())


#: The samples a long segment's simulated result keeps (evenly spaced, both ends included) for the
#: report's plots and the callers that read the arrays; its figures are those of every sample.
KEEP_SAMPLES = 8192


class _PieceTotals:
    """One axis of a long segment simulated in pieces: the segment's figures summed and maximised
    over the pieces, its cumulative energy carried, every ``every``-th sample kept."""

    def __init__(self, axis: str, n_steps: int):
        self.axis = axis
        self.n = n_steps
        self.every = max(1, -(-n_steps // KEEP_SAMPLES))
        self.sums = dict.fromkeys(_SUMMED, 0.0)
        self.kinetic = self.magnetic = self.saturated = 0.0
        self.max_error = self.peak_i = self.peak_v = 0.0
        self.final_error = 0.0
        self.energy_j = 0.0
        self.kept: "dict[str, list[np.ndarray]]" = {name: [] for name in ("t_s", "energy_j") + _ARRAYS}

    def add(self, sim: SimulatedAxis, lo: int) -> SimulatedAxis:
        """Account the piece ``sim`` (samples ``lo..`` of the segment); returns it with its
        ``energy_j`` cumulative from the segment's start (a new array: ``sim`` may be another
        run's piece too)."""
        sim = replace(sim, energy_j=sim.energy_j + self.energy_j)
        self.energy_j = float(sim.energy_j[-1])
        for name in _SUMMED:
            self.sums[name] += getattr(sim, name)
        self.kinetic += sim.kinetic_change_j
        self.magnetic += sim.magnetic_change_j
        self.saturated += sim.saturated_s
        self.max_error = max(self.max_error, sim.max_error_mm)
        self.peak_i = max(self.peak_i, sim.peak_current_a)
        self.peak_v = max(self.peak_v, sim.peak_voltage_v)
        self.final_error = sim.final_error_mm
        # a piece's last sample is the next one's first, where the voltage held after it is known:
        # each piece gives its samples but the last, the segment's last piece all of them
        m = sim.samples if lo + sim.samples - 1 >= self.n else sim.samples - 1
        rows = np.arange((-lo) % self.every, m, self.every)
        if lo + sim.samples - 1 >= self.n and (not len(rows) or rows[-1] != sim.samples - 1):
            rows = np.append(rows, sim.samples - 1)
        for name in self.kept:
            arr = getattr(sim, name)
            if arr is not None:
                self.kept[name].append(np.asarray(arr)[rows])
        return sim

    def result(self) -> SimulatedAxis:
        cat = {name: (np.concatenate(parts) if parts else None) for name, parts in self.kept.items()}
        return SimulatedAxis(
            self.axis, cat["t_s"], cat["position_mm"], cat["speed_mm_s"], cat["current_a"],
            cat["voltage_v"], cat["power_w"], cat["energy_j"], cat["current_d_a"],
            cat["voltage_d_v"], *(self.sums[name] for name in _SUMMED), self.kinetic,
            self.magnetic, self.saturated, self.final_error, self.max_error, self.peak_i,
            self.peak_v)


def piece_bounds(n_steps: int, piece_steps: "int | None" = None) -> "list[tuple[int, int]]":
    """The pieces ``(lo, hi)`` (samples, both included; each piece's first the previous one's
    last) of a segment of ``n_steps`` steps (``piece_steps``: default
    ``planner.trajectory.PIECE_STEPS``)."""
    piece_steps = piece_steps or trajectory.PIECE_STEPS
    return [(lo, min(lo + piece_steps, n_steps)) for lo in range(0, max(n_steps, 1), piece_steps)]


def simulate_segment_pieces(axes: "dict[str, Axis]", refs: "dict[str, AxisTrajectory]",
                            states: "dict[str, AxisState | None]", *, dt_s: float,
                            plants: "dict[str, Axis] | None" = None,
                            noise: "CurrentNoise | None" = None,
                            controller: "ControllerOptions | None" = None,
                            on_piece=None, piece_steps: "int | None" = None
                            ) -> "tuple[dict[str, SimulatedAxis], dict[str, AxisState]]":
    """Simulate one long segment, every axis of ``refs`` (all of ``n + 1`` samples on one grid;
    :class:`planner.trajectory.WindowedTrajectory` or whole), in pieces of ``piece_steps`` steps,
    the axes in step: each axis's state carried from piece to piece as from segment to segment, so
    the result is the whole segment's (its sums to round-off; the state and the extremes the
    same). ``on_piece({axis: SimulatedAxis})`` sees each piece (``t_s`` from the segment's start,
    ``energy_j`` cumulative from it; arrays valid during the call only). Returns per axis the
    segment's :class:`SimulatedAxis` — its figures of every sample, its arrays KEEP_SAMPLES of
    them evenly spaced — and the states at its end. Memory: one piece's. With current noise the
    draws are made piece by piece (for a PMSM d then q per piece, so not the draws of the whole
    segment: the same statistics)."""
    return simulate_runs_in_pieces(axes, [(refs, states, on_piece)], dt_s=dt_s, plants=plants,
                                   noise=noise, controller=controller,
                                   piece_steps=piece_steps)[0]


def simulate_runs_in_pieces(axes: "dict[str, Axis]", runs: list, *, dt_s: float,
                            plants: "dict[str, Axis] | None" = None,
                            noise: "CurrentNoise | None" = None,
                            controller: "ControllerOptions | None" = None,
                            piece_steps: "int | None" = None, share: bool = False,
                            standing_closed_form: bool = False,
                            cruise_closed_form: bool = False) -> list:
    """:func:`simulate_segment_pieces` of several runs ``(refs, states, on_piece)`` over one
    segment (the original and the replanned program where both follow the same references), piece
    by piece together: each window of a :class:`planner.trajectory.WindowedTrajectory` is
    evaluated once for all of them (its source keeps the last window). ``share``: an axis whose
    reference is the same object in two runs and whose states at a piece's start agree
    (:func:`states_agree`) is simulated once for that piece and the result given to both (the
    figures of simulating it twice to round-off; the same bits when the states are); a replanned
    rapid's transient dies out during a long feed, after which the versions are one simulation.
    ``standing_closed_form``: as for :func:`simulate_axis_batch`, piece by piece (an axis that
    stands during a long feed costs a probe per piece once settled); ``cruise_closed_form``
    likewise (an axis that cruises through a piece from a settled state: a probe). Returns
    ``(sims, states)`` per run."""
    n = next(iter(runs[0][0].values())).samples - 1
    share = share and not draws_noise(noise)   # each run draws its own
    totals = [{name: _PieceTotals(name, n) for name in refs} for refs, _, _ in runs]
    states = [dict(st) for _, st, _ in runs]
    for lo, hi in piece_bounds(n, piece_steps):
        starts = [dict(st) for st in states]
        raw: "list[dict[str, SimulatedAxis]]" = [{} for _ in runs]
        for r, ((refs, _, on_piece), run_states, run_totals) in enumerate(zip(runs, states, totals)):
            piece = {}
            for name, ref in refs.items():
                twin = next((q for q in range(r) if runs[q][0].get(name) is ref
                             and states_agree(starts[q][name], starts[r][name])),
                            None) if share else None
                if twin is not None:
                    sim, run_states[name] = raw[twin][name], states[twin][name]
                else:
                    (sim,), run_states[name] = simulate_axis_batch(
                        axes[name], [ref.window(lo, hi)], run_states[name], dt_s=dt_s,
                        plant_axis=None if plants is None else plants[name], noise=noise,
                        controller=controller, standing_closed_form=standing_closed_form,
                        cruise_closed_form=cruise_closed_form)
                raw[r][name] = sim
                piece[name] = run_totals[name].add(sim, lo)
            if on_piece is not None:
                on_piece(piece)
    return [({name: tot.result() for name, tot in run_totals.items()}, run_states)
            for run_totals, run_states in zip(totals, states)]
