"""numba's ``njit`` with its on-disk cache where one can be written, for every compiled loop.

``njit(cache=True)`` keeps the machine code beside the module (``__pycache__``) or, when that
folder is read-only (an installed package), in numba's user-wide cache folder
(``NUMBA_CACHE_DIR``, else ``~/.cache``): only the first process of an install compiles. When no
folder is writable at all (a read-only install run by a user without a home), numba refuses to
decorate; the function is then compiled in each process instead, silently.

Every function is compiled without numba's C-callable wrapper (``no_cfunc_wrapper``): that
wrapper only serves a compiled function passed as a first-class value into another one, which no
loop here does, and building and optimising it is a few per cent of a fresh install's compile.
"""

from __future__ import annotations


class Tiered:
    """A compiled loop used once it pays for its compile: the first ``after`` calls in a process go
    to ``first`` (numpy, no compile), the later ones to ``compiled`` (compiled on its first call,
    or loaded from numba's disk cache). The two give the same values bit for bit (each use has a
    test), so which one ran never shows in a result; a short program — the README's sample on a
    fresh install — does not wait for the compiler on a loop it calls a few hundred times."""

    __slots__ = ("first", "compiled", "left")

    def __init__(self, first, compiled, after: int):
        self.first, self.compiled, self.left = first, compiled, int(after)

    def __call__(self, *args):
        if self.left > 0:
            self.left -= 1                  # (a race between threads only moves the switch)
            return self.first(*args)
        return self.compiled(*args)


_NOTICE = {"text": None, "listening": False}


def announce_compiles(text: str) -> None:
    """Print ``text`` on stderr (a terminal's), once per process, when numba starts compiling a function (a
    fresh install, or code changed since the cache was written); never when every function comes
    from the disk cache. Hooked in when numba is first used here: asking costs no numba import."""
    _NOTICE["text"] = text
    import sys
    if "numba" in sys.modules:
        _listen()


def _listen() -> None:
    if _NOTICE["listening"] or _NOTICE["text"] is None:
        return
    import sys

    from numba.core import event

    class _Once(event.Listener):
        def on_start(self, ev):
            text, _NOTICE["text"] = _NOTICE["text"], None
            if text is not None:            # (a progress bar's line cleared first: a terminal)
                print("\r\x1b[K" + text, file=sys.stderr, flush=True)

        def on_end(self, ev):
            pass

    # "numba:compile" fires only on a real compile, after the disk cache was asked
    event.register("numba:compile", _Once())
    _NOTICE["listening"] = True


def njit_cached(**options):
    """``numba.njit(cache=True, no_cfunc_wrapper=True, **options)`` as a decorator, without the
    cache when numba finds nowhere to write it."""
    from numba import njit

    _listen()

    options = {"no_cfunc_wrapper": True, **options}

    def decorate(func):
        try:
            return njit(cache=True, **options)(func)
        except RuntimeError as exc:         # "cannot cache function ...: no locator available"
            if "no locator" not in str(exc):
                raise
            return njit(**options)(func)
    return decorate


def fma_intrinsic():
    """``fma(a, b, c)`` = ``a·b + c`` rounded once (LLVM's ``llvm.fma.f64``), for compiled loops
    that must reproduce numpy: numpy's dot of short float64 vectors accumulates ``s = fma(a_i,
    b_i, s)`` in order (OpenBLAS's tail loop), which a plain ``s += a_i * b_i`` does not match."""
    from numba import types
    from numba.extending import intrinsic

    @intrinsic
    def fma(typingctx, a, b, c):
        sig = types.float64(types.float64, types.float64, types.float64)

        def codegen(context, builder, signature, args):
            return builder.fma(*args)
        return sig, codegen
    return fma


def unliteral_intrinsic():
    """``unliteral(x)``: x as a value of its plain type. A constant (``False``, ``400``) passed
    from compiled code to another compiled function arrives typed as that one literal value,
    and numba compiles the callee once for it and once more for the run-time value another
    caller passes (``planner.pmsm_model.rk4_step``'s ``decouple``: ~0.5 s of a fresh install)."""
    from numba import types
    from numba.extending import intrinsic

    @intrinsic
    def unliteral(typingctx, x):
        plain = types.unliteral(x)

        def codegen(context, builder, signature, args):
            return context.cast(builder, args[0], x, plain)
        return plain(x), codegen
    return unliteral


def sincos_intrinsic():
    """``sincos(x)`` = ``(sin(x), cos(x))`` in one libm call where the C library has one (glibc's
    ``sincos`` runs the same reduction and polynomials as its ``sin`` and ``cos``, so the pair is
    theirs bit for bit, at about the cost of one); elsewhere the two calls numba makes for
    ``math.sin`` and ``math.cos``."""
    import ctypes

    import llvmlite.ir as lir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    try:                                        # the process's own symbols (libm among them)
        have = hasattr(ctypes.CDLL(None), "sincos")
    except OSError:                             # no dlopen(NULL) (Windows)
        have = False

    @intrinsic
    def sincos(typingctx, x):
        sig = types.UniTuple(types.float64, 2)(types.float64)

        def codegen(context, builder, signature, args):
            dbl = lir.DoubleType()
            if have:
                fnty = lir.FunctionType(lir.VoidType(), [dbl, dbl.as_pointer(), dbl.as_pointer()])
                fn = cgutils.get_or_insert_function(builder.module, fnty, "sincos")
                ps, pc = cgutils.alloca_once(builder, dbl), cgutils.alloca_once(builder, dbl)
                builder.call(fn, [args[0], ps, pc])
                s, c = builder.load(ps), builder.load(pc)
            else:
                s = builder.call(builder.module.declare_intrinsic("llvm.sin", [dbl]), args)
                c = builder.call(builder.module.declare_intrinsic("llvm.cos", [dbl]), args)
            return context.make_tuple(builder, signature.return_type, [s, c])
        return sig, codegen
    return sincos
