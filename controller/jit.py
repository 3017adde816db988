"""One decorator that lets the same function run interpreted (on a Pi) and compiled (in the simulator).

Behaviour and world-engine functions are written in the subset of Python that numba compiles and
decorated with :func:`jitable`. Called from Python they are plain Python functions (no numba
needed, which keeps the Pi install light). When a numba-compiled function calls them, numba
compiles them inline (``numba.extending.register_jitable``). The batch simulator compiles its
top-level loops with :func:`compile_njit`; ``--engine python`` calls the very same functions
uncompiled.
"""

from __future__ import annotations

import importlib.util

# numba is in the `sim` extra, not on a robot. It is imported only when something is compiled
# (compile_njit): importing a behaviour module, e.g. for `kobot --help` or on the Pi, stays light.
# A finder may also refuse numba by raising ImportError (an import guard, a broken install):
# that is "no numba" too, never a failed import of the behaviour.
try:
    HAVE_NUMBA = importlib.util.find_spec("numba") is not None
except ImportError:
    HAVE_NUMBA = False

#: functions marked before numba was loaded, with their register_jitable options
_PENDING: list = []
_REGISTERED = False


def _register(func, options):
    from numba.extending import register_jitable

    if options:
        register_jitable(**options)(func)
    else:
        register_jitable(func)


def _mark(func, options):
    if not HAVE_NUMBA:
        return func
    if _REGISTERED:
        _register(func, options)
    else:
        _PENDING.append((func, options))
    return func


def register_pending() -> None:
    """Hand every function marked so far to numba (done by compile_njit before it compiles; a
    function marked later is registered at once)."""
    global _REGISTERED
    if not HAVE_NUMBA:
        return
    _REGISTERED = True
    while _PENDING:
        _register(*_PENDING.pop(0))


def jitable(func):
    """Mark ``func`` as callable from both interpreted Python and numba-compiled code."""
    return _mark(func, {})


def hot_jitable(func):
    """:func:`jitable`, and inlined at numba's level into every compiled caller.

    For small functions on the per-robot path only: a call that is not inlined passes each
    array as a struct of seven or more machine words and checks an error status on return,
    which costs more than these functions' own arithmetic. Inlining a large function at
    numba's level makes compiling the simulator's loop slow, so keep this to leaves and
    near-leaves.
    """
    return _mark(func, {"inline": "always"})


def compile_njit(func, **options):
    """Compile ``func`` with numba (nopython, cached by default); raise a clear error without numba."""
    if not HAVE_NUMBA:
        raise RuntimeError(
            "the compiled engine needs numba: install the simulator extra with "
            "`pip install 'kobot[sim]'`, or use the interpreted engine (--engine python)"
        )
    import numba

    register_pending()
    options.setdefault("cache", True)
    return numba.njit(**options)(func)
