"""numba's ``njit`` with its on-disk cache where one can be written, for every compiled loop.

``njit(cache=True)`` keeps the machine code beside the module (``__pycache__``) or, when that
folder is read-only (an installed package), in numba's user-wide cache folder
(``NUMBA_CACHE_DIR``, else ``~/.cache``): only the first process of an install compiles. When no
folder is writable at all (a read-only install run by a user without a home), numba refuses to
decorate; the function is then compiled in each process instead, silently.
"""

from __future__ import annotations


def njit_cached(**options):
    """``numba.njit(cache=True, **options)`` as a decorator, without the cache when numba finds
    nowhere to write it."""
    from numba import njit

    def decorate(func):
        try:
            return njit(cache=True, **options)(func)
        except RuntimeError as exc:         # "cannot cache function ...: no locator available"
            if "no locator" not in str(exc):
                raise
            return njit(**options)(func)
    return decorate
