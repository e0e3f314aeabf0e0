"""``planner.compiled.njit_cached``: numba's on-disk cache where one can be written; without any
writable cache folder (a read-only install, no home) the kernels still import and run, compiled in
the process. numba's cache locators are emptied in a subprocess to make "nowhere to write" (the
subprocess compiles the DC kernel: ~5-20 s, the only way to see the uncached path)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

SCRIPT = """
import sys
from numba.core import caching
caching.CacheImpl._locator_classes = []          # numba finds no writable cache folder
from energy.simulate import simulate_axis
from energy import kernels
sys.path.insert(0, {tests!r})
from simulate_refs import DT, dc_axis, dc_reference
axis = dc_axis()
sim, _ = simulate_axis(axis, dc_reference(axis, 1.0, 0.05), dt_s=DT)
assert kernels.dc_kernel_batch._cache.__class__.__name__ == "NullCache"
print(repr(sim.input_energy_j))
"""


def test_kernels_run_without_a_writable_cache(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    out = subprocess.run([sys.executable, "-c", SCRIPT.format(tests=str(ROOT / "tests"))],
                         env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    from energy.simulate import simulate_axis
    from simulate_refs import DT, dc_axis, dc_reference
    axis = dc_axis()
    sim, _ = simulate_axis(axis, dc_reference(axis, 1.0, 0.05), dt_s=DT)
    assert float(out.stdout) == sim.input_energy_j          # the same machine code's result
    assert not (tmp_path / "cache").exists()                # and nothing written
