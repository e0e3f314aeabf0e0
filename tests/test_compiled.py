"""``planner.compiled.njit_cached``: numba's on-disk cache where one can be written; without any
writable cache folder (a read-only install, no home) every compiled module still imports and its
functions run, compiled in the process. numba's cache locators are emptied in a subprocess to make
"nowhere to write" (numba itself refuses ``cache=True`` then)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

SCRIPT = """
from numba.core import caching
caching.CacheImpl._locator_classes = []          # numba finds no writable cache folder
from energy import kernels
from energy.stock import zmap
from planner import (controller_kernels, conventional_zoh, dc_model, dc_riccati, pmsm_model,
                     pmsm_phase)
for f in (kernels.dc_kernel_batch, kernels.pmsm_kernel_batch, dc_model._simulate,
          pmsm_model._simulate, dc_riccati._sweeps, controller_kernels.sample_pieces,
          zmap.sweep_moves, pmsm_model.state_derivative, conventional_zoh.scurve_kernel.compiled):
    assert type(f._cache).__name__ == "NullCache", f
print(kernels._clip(5.0, 0.0, 1.0), kernels._clip(-5.0, 0.0, 1.0))
"""


def test_compiled_modules_work_without_a_writable_cache(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["1.0", "0.0"]
    assert not (tmp_path / "cache").exists()                # nothing written


def test_cache_is_used_where_writable(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    script = ("from energy import kernels; "
              "print(type(kernels.dc_kernel_batch._cache).__name__)")
    out = subprocess.run([sys.executable, "-c", script], env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "FunctionCache"


def test_sincos_is_sin_and_cos_bit_for_bit():
    """``planner.compiled.sincos_intrinsic``: the pair libm's ``sin`` and ``cos`` give (the blend
    arcs' samples must not change with it), on angles of every size and sign."""
    import math

    import numpy as np
    from numba import njit

    from planner.compiled import sincos_intrinsic

    sincos = sincos_intrinsic()

    @njit
    def both(x, s, c, s_ref, c_ref):
        for i in range(x.size):
            s[i], c[i] = sincos(x[i])
            s_ref[i], c_ref[i] = math.sin(x[i]), math.cos(x[i])

    rng = np.random.default_rng(7)
    x = np.concatenate([rng.uniform(-4.0, 4.0, 100_000), rng.uniform(-1e-3, 1e-3, 10_000),
                        10.0 ** rng.uniform(-300, 6, 10_000), [0.0, -0.0, math.pi, 1e22]])
    s, c, s_ref, c_ref = (np.empty_like(x) for _ in range(4))
    both(x, s, c, s_ref, c_ref)
    assert np.array_equal(s, s_ref) and np.array_equal(c, c_ref)


NOTICE_SCRIPT = """
import sys
sys.path.insert(0, sys.argv[1])
from planner.compiled import announce_compiles
announce_compiles("compiling, once")
import twice                                      # a module of one compiled function
print(twice.twice(2.5))
"""


def test_a_compile_is_announced_once_and_a_cached_load_not(tmp_path):
    """``announce_compiles``: its text on stderr at the first real compile of a process, once;
    nothing when the function comes from numba's disk cache (a later run)."""
    (tmp_path / "twice.py").write_text(
        "from planner.compiled import njit_cached\n\n\n@njit_cached()\n"
        "def twice(x):\n    return 2.0 * x\n\n\n@njit_cached()\ndef thrice(x):\n    return 3.0 * x\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    runs = [subprocess.run([sys.executable, "-c", NOTICE_SCRIPT + ("print(twice.thrice(1.0))\n" if
                                                                     first else ""), str(tmp_path)],
                           env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
            for first in (True, False)]
    for out in runs:
        assert out.returncode == 0, out.stderr
    assert runs[0].stdout.split() == ["5.0", "3.0"] and runs[1].stdout.split() == ["5.0"]
    assert runs[0].stderr.count("compiling, once") == 1          # two compiles, one notice
    assert "compiling" not in runs[1].stderr                     # from the cache: silent


def test_unliteral_makes_one_compile_of_a_callee():
    """``planner.compiled.unliteral_intrinsic``: a constant passed through it from compiled code
    reaches the callee as a plain value, so a caller passing the constant and one passing a run-time
    value share one compile (without it numba compiles the callee once for the literal ``False``);
    the value is unchanged."""
    from numba import njit

    from planner.compiled import unliteral_intrinsic

    unliteral = unliteral_intrinsic()

    @njit
    def callee(x, flag, k):
        return x + k if flag else x - k

    @njit
    def with_constants(x):
        return callee(x, unliteral(False), unliteral(3)), callee(x, unliteral(True), unliteral(3))

    @njit
    def with_values(x, flag, k):
        return callee(x, flag, k)

    assert with_constants(1.0) == (-2.0, 4.0)
    assert with_values(1.0, False, 3) == -2.0
    assert len(callee.signatures) == 1
