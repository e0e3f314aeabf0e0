"""IPOPT solvers whose NLP functions are compiled C, cached on disk.

CasADi evaluates an NLP's functions (constraints, their Jacobian, the Lagrangian's Hessian) in
its virtual machine. For the PMSM shooting NLPs that is most of an IPOPT iteration; the same
functions generated as C and compiled with ``gcc -O1`` run ~4x faster. Compiling takes ~15 s, so
the library is kept in a cache folder under the SHA-256 of the generated source (any change of
the formulation, the grid or the CasADi version is a new file) and reused by every later process.
The NLPs are parametric in the machine, so one library serves every axis of its structure.

Where no C compiler is found, compiling fails, or ``OFFCUT_COMPILE_NLP=0`` is set, the solver
evaluates in CasADi's virtual machine: slower, same results.

Cache folder: ``$OFFCUT_CACHE_DIR``, else ``$XDG_CACHE_HOME/offcut``, else ``~/.cache/offcut``.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

log = logging.getLogger("offcut.planner")

COMPILE_FLAGS = ("-O1", "-shared", "-fPIC", "-pipe")
COMPILE_TIMEOUT_S = 900.0
_LOCK = threading.Lock()          # generate_dependencies writes into the working directory


def cache_dir() -> Path:
    env = os.environ.get("OFFCUT_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "offcut"


def compiler() -> "str | None":
    """The C compiler to use, or None when compiling is off or none is installed."""
    if os.environ.get("OFFCUT_COMPILE_NLP", "1").strip().lower() in ("0", "no", "false", "off"):
        return None
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")


def solvers(name: str, nlp: dict, option_sets: "list[dict]") -> "tuple[list, bool]":
    """IPOPT ``nlpsol`` instances for ``nlp`` (a CasADi NLP dict), one per option set (sharing one
    compiled library), and whether they run compiled code."""
    import casadi as ca

    vm = ca.nlpsol(name, "ipopt", nlp, option_sets[0])    # also the source of the C code
    lib = None
    cc = compiler()
    if cc is not None:
        try:
            lib = _library(name, vm, cc)
        except (OSError, subprocess.SubprocessError, RuntimeError) as e:
            log.warning("could not compile the %s NLP (%s); evaluating it in CasADi's virtual "
                        "machine, which is slower", name, e)
    if lib is None:
        return [vm] + [ca.nlpsol(name, "ipopt", nlp, o) for o in option_sets[1:]], False
    return [ca.nlpsol(name, "ipopt", str(lib), o) for o in option_sets], True


def _library(name: str, vm, cc: str) -> Path:
    """The compiled shared library of ``vm``'s NLP functions, built on first use."""
    with tempfile.TemporaryDirectory(prefix="offcut-nlp-") as tmp:
        src = Path(tmp) / f"{name}.c"
        with _LOCK:
            cwd = os.getcwd()
            os.chdir(tmp)
            try:
                vm.generate_dependencies(src.name)
            finally:
                os.chdir(cwd)
        code = src.read_bytes()
        digest = hashlib.sha256(code + " ".join(COMPILE_FLAGS).encode()).hexdigest()[:20]
        folder = cache_dir()
        lib = folder / f"{name}-{digest}.so"
        if lib.exists():
            return lib
        folder.mkdir(parents=True, exist_ok=True)
        log.warning("compiling the %s NLP to C once (about 15 s); cached in %s", name, folder)
        part = Path(tmp) / f"{name}.so"
        run = subprocess.run([cc, *COMPILE_FLAGS, src.name, "-o", part.name], cwd=tmp,
                             capture_output=True, text=True, timeout=COMPILE_TIMEOUT_S)
        if run.returncode != 0:
            raise RuntimeError(f"{cc} exited with {run.returncode}: {run.stderr.strip()[:300]}")
        # move into the cache in one step: a concurrent process sees the whole file or none
        staged = folder / f".{lib.name}.{os.getpid()}.tmp"
        shutil.copyfile(part, staged)
        os.replace(staged, lib)
        return lib
