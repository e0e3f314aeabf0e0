"""The compiled sampling of planned pieces against the plain numpy evaluation it replaced.

Reference: ``_evaluate_numpy`` below, the per-sample profile and geometry of
:mod:`planner.controller` written with numpy array operations (the implementation checked against
LinuxCNC in ``tests/test_controller_linuxcnc.py`` before the kernel existed). Every evaluation the
stream makes on the LinuxCNC test programs and on the first segments of corpus programs is done
both ways and must agree to 1e-9 (mm, mm/s, mm/s²).
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pytest

import gcode
import planner
from gcode.motion import AXES
from planner import controller

HERE = Path(__file__).resolve().parent
PROGRAMS = sorted((HERE / "linuxcnc_programs").glob("*.ngc"))
CORPUS = HERE.parent.parent / "shared" / "corpus"
LCNC = planner.load_machine(str(HERE / "linuxcnc_programs" / "lcnc-50.toml"))

_LINE, _BLEND, _ARC = 0, 1, 2


def _evaluate_numpy(prims: "list[_Prim]", t: np.ndarray) -> "tuple[np.ndarray, np.ndarray, np.ndarray]":
    """Pose, velocity and acceleration (6 × n each) of the planned ``prims`` (in time order) at
    times ``t``. A time between two pieces (a stop rounded to the servo cycle) or past the last one
    is at rest on the end of the piece before it. In a parabolic blend's overlap (from the next
    piece's start to the end of the one blending into it) the displacement of both is added."""
    if not prims:
        z = np.zeros((len(AXES), t.size))
        return z, z.copy(), z.copy()
    t0 = np.array([p.t0 for p in prims])
    k = np.clip(np.searchsorted(t0, t, side="right") - 1, 0, len(prims) - 1)
    pos, vel, acc = _on_pieces(prims, t, k)
    for j, p in enumerate(prims[:-1]):
        end = p.t0 + (p.ta + p.tc + p.td)          # (as the planner adds it)
        sel = (t >= prims[j + 1].t0) & (t < end)
        if p.parabolic and sel.any():
            pj, vj, aj = _on_pieces(prims, t[sel], np.full(int(sel.sum()), j))
            corner = _on_pieces(prims, np.array([end + 1.0]), np.array([j]))[0]
            pos[:, sel] += pj - corner
            vel[:, sel] += vj
            acc[:, sel] += aj
    return pos, vel, acc


def _on_pieces(prims, t, k):
    """Pose, velocity and acceleration (6 × n each) at times ``t``, each on piece ``k[i]``."""
    n = t.size
    pos = np.zeros((len(AXES), n))
    vel = np.zeros_like(pos)
    acc = np.zeros_like(pos)
    t0 = np.array([p.t0 for p in prims])
    ta = np.array([p.ta for p in prims])
    tc = np.array([p.tc for p in prims])
    td = np.array([p.td for p in prims])
    v0 = np.array([p.v_start for p in prims])
    a = np.array([p.accel for p in prims])
    vpk = np.array([p.vpk for p in prims])
    length = np.array([p.length for p in prims])
    tau_raw = t - t0[k]
    dur = ta[k] + tc[k] + td[k]
    tau = np.clip(tau_raw, 0.0, dur)
    after = tau_raw > dur
    ak, v0k, vpkk, tak, tck = a[k], v0[k], vpk[k], ta[k], tc[k]
    s_a = v0k * tak + 0.5 * ak * tak * tak
    x_dec = tau - tak - tck
    in_acc = tau < tak
    in_dec = ~in_acc & (x_dec > 0.0)
    s = np.where(in_acc, v0k * tau + 0.5 * ak * tau * tau,
                 np.where(in_dec, s_a + vpkk * (tck + x_dec) - 0.5 * ak * x_dec * x_dec,
                          s_a + vpkk * (tau - tak)))
    v = np.where(in_acc, v0k + ak * tau, np.where(in_dec, vpkk - ak * x_dec, vpkk))
    at = np.where(in_acc, ak, np.where(in_dec, -ak, 0.0))
    np.clip(s, 0.0, length[k], out=s)
    v[after] = np.array([p.v_end for p in prims])[k[after]]
    at[after] = 0.0
    kind = np.array([_LINE if p.kind == "line" else _BLEND if p.kind == "blend" else _ARC
                     for p in prims])[k]
    zero6 = np.zeros(len(AXES))
    p0 = np.array([p.p0 if p.p0 is not None else zero6 for p in prims])
    line = kind == _LINE
    if line.any():
        u = np.array([p.u if p.u is not None else zero6 for p in prims])
        kl = k[line]
        pos[:, line] = (p0[kl] + u[kl] * s[line, None]).T
        d1 = u[kl].T
        vel[:, line] = d1 * v[line]
        acc[:, line] = d1 * at[line]
    blend = kind == _BLEND
    if blend.any():
        e1 = np.array([p.e1 if p.e1 is not None else zero6 for p in prims])
        e2 = np.array([p.e2 if p.e2 is not None else zero6 for p in prims])
        radius = np.array([max(p.radius, 1e-300) for p in prims])
        kb = k[blend]
        phi = s[blend] / radius[kb]
        c, sn = np.cos(phi), np.sin(phi)
        radial = e1[kb] * c[:, None] + e2[kb] * sn[:, None]
        pos[:, blend] = (p0[kb] + radius[kb, None] * radial).T
        d1 = (-e1[kb] * sn[:, None] + e2[kb] * c[:, None]).T
        d2 = (-radial / radius[kb, None]).T
        vb = v[blend]
        vel[:, blend] = d1 * vb
        acc[:, blend] = d2 * (vb * vb) + d1 * at[blend]
    for j in np.unique(k[kind == _ARC]):
        sel = k == j
        P, d1, d2 = prims[j].arc.eval(s[sel])
        vj = v[sel]
        pos[:, sel] = P
        vel[:, sel] = d1 * vj
        acc[:, sel] = d2 * (vj * vj) + d1 * at[sel]
    return pos, vel, acc


def _checked(calls):
    fast = controller._evaluate

    def both(prims, t):
        got = fast(prims, t)
        ref = _evaluate_numpy(prims, t)
        for g, r in zip(got, ref):
            np.testing.assert_allclose(g, r, rtol=0, atol=1e-9)
        calls.append(t.size)
        return got
    return both


def _run(monkeypatch, machine, segments):
    calls = []
    monkeypatch.setattr(controller, "_evaluate", _checked(calls))
    for _ in controller.conventional_stream(machine, segments):
        pass
    return calls


def _kinds(machine):
    for kind in ("linuxcnc", "grbl"):
        yield dataclasses.replace(machine, controller=dataclasses.replace(machine.controller,
                                                                          kind=kind))


@pytest.mark.parametrize("path", PROGRAMS, ids=lambda p: p.stem)
def test_kernel_matches_numpy_on_linuxcnc_programs(monkeypatch, path):
    for m in _kinds(LCNC):
        calls = _run(monkeypatch, m, gcode.interpret(str(path), dialect="linuxcnc"))
        assert sum(calls) > 0


@pytest.mark.parametrize("name,count", [("raster3d_mb31_150k.nc", 1500),
                                        ("cambam_ordbot_handle_helical.nc", 300)])
def test_kernel_matches_numpy_on_corpus(monkeypatch, name, count):
    path = CORPUS / name
    if not path.exists():
        pytest.skip("../shared/corpus not present")
    segments = list(itertools.islice(gcode.interpret(str(path)), count))
    m = dataclasses.replace(LCNC, controller=dataclasses.replace(LCNC.controller, kind="linuxcnc"))
    assert sum(_run(monkeypatch, m, segments)) > 0
