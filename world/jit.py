"""Compile a numba loop with an on-disk cache that notices changes in *every* file it inlines.

numba's own ``cache=True`` keys a compiled function on its own source file only: edit a
``jitable`` function in another file (a behaviour, the world engine, a layout constant) and the
cached loop silently keeps the old code, so the compiled engine would stop agreeing with the
interpreted one. Here the loop is handed to numba as if it lived in a small file of its own
whose name carries a hash of its dependencies; a change in any of them gives a new name and so
a fresh compilation, while unchanged code loads from the cache in well under a second.

The hash is taken over what numba compiles, not over the files: the bytecode and the plain
global values of the modules as this process imported them (:func:`compiled_code_digest`), and
numba compiles that same in-memory code. Hashing the files instead would let a file edited
while a run is going (after its import, before or during the compile) put the old, in-memory
code into the cache under the hash of the new file, and every later run would load it.
"""

from __future__ import annotations

import contextlib
import gc
import hashlib
import importlib
import inspect
import os
import pkgutil
import sys
import tempfile
import types
from pathlib import Path

from kobot.controller.jit import compile_njit


def cache_dir() -> Path:
    """Where the generated modules and numba's cache of them go (made if missing)."""
    base = os.environ.get("KOBOT_JIT_CACHE_DIR") or os.environ.get("NUMBA_CACHE_DIR")
    path = Path(base) if base else Path.home() / ".cache" / "kobot" / "jit"
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError:  # a read-only home: compile into a temporary directory instead
        path = Path(tempfile.gettempdir()) / "kobot-jit"
        path.mkdir(parents=True, exist_ok=True)
    return path


COMPILE_NOTICE = ("kobot: compiling the simulator, about 90 s the first time (numba keeps it in "
                  "{where}; later runs start at once)")


def numba_cached(source: Path) -> bool:
    """Whether numba holds a cached compilation of the generated module ``source`` (its index
    file, in ``__pycache__`` beside it or under $NUMBA_CACHE_DIR)."""
    pattern = f"{source.stem}.*.nbi"
    if any((source.parent / "__pycache__").glob(pattern)):
        return True
    numba_dir = os.environ.get("NUMBA_CACHE_DIR")
    return bool(numba_dir) and any(Path(numba_dir).rglob(pattern))


def announce_compile(where: Path, stream=None) -> None:
    """One line on stderr before a first (uncached) numba compile, once per process tree (the
    environment tells worker processes it was said)."""
    if os.environ.get("KOBOT_JIT_ANNOUNCED"):
        return
    os.environ["KOBOT_JIT_ANNOUNCED"] = "1"
    stream = stream or sys.stderr
    print(COMPILE_NOTICE.format(where=where), file=stream, flush=True)


def is_cached(dispatcher) -> bool | None:
    """Whether numba's on-disk cache holds compiled code for ``dispatcher`` (one made here and
    not yet called), so that its first call loads rather than compiles; None when this numba
    does not say. Used to tell a user before a long first compilation that it is coming."""
    if getattr(dispatcher, "signatures", None):
        return True  # compiled (or loaded) in this process already
    try:  # numba's cache index, checked against the source's stamp as numba itself does
        return bool(dispatcher._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - a private API of numba's: no answer rather than a failure
        return None


def dependency_modules(modules) -> list:
    """The modules the given ones stand for, in name order: a package stands for every module
    in it (imported here if not yet: every process then hashes the same set)."""
    found = {}
    for mod in modules:
        found[mod.__name__] = mod
        if Path(mod.__file__).name == "__init__.py":
            for info in pkgutil.iter_modules(mod.__path__):
                if not info.ispkg:
                    name = f"{mod.__name__}.{info.name}"
                    found[name] = importlib.import_module(name)
    return [found[k] for k in sorted(found)]


def _code_digest(h, code) -> None:
    """What numba compiles of a code object: its bytecode, names and constants (nested code
    objects too), not its file name or line numbers, which only place error messages, nor the
    ``__future__`` flags (the generated module of a loop has no ``from __future__ import``)."""
    for part in (code.co_name, code.co_argcount, code.co_posonlyargcount, code.co_kwonlyargcount,
                 code.co_flags & 0xFFFF, code.co_names, code.co_varnames, code.co_freevars,
                 code.co_cellvars):
        h.update(repr(part).encode())
    h.update(code.co_code)
    for const in code.co_consts:
        if inspect.iscode(const):
            _code_digest(h, const)
        else:
            h.update(_const_repr(const).encode())


def _const_repr(const) -> str:
    """A code constant's text, the same in every process (a frozenset's order is not)."""
    if isinstance(const, frozenset):
        return "frozenset(" + ",".join(sorted(_const_repr(c) for c in const)) + ")"
    if isinstance(const, tuple):
        return "(" + ",".join(_const_repr(c) for c in const) + ")"
    return f"{type(const).__name__}:{const!r}"


def _value_repr(value) -> str | None:
    """A global's value as numba freezes it into compiled code (numbers, strings, tuples of them,
    numpy arrays and scalars); None for anything else, which numba cannot freeze (and which may
    change while a process runs, e.g. a module's cache of compiled functions)."""
    if value is None or isinstance(value, (bool, int, float, complex, str, bytes)):
        return f"{type(value).__name__}:{value!r}"
    if isinstance(value, tuple):
        items = [_value_repr(v) for v in value]
        return None if None in items else f"tuple({','.join(items)})"
    if type(value).__module__ == "numpy" and hasattr(value, "tobytes"):
        return f"numpy:{value.dtype}:{getattr(value, 'shape', ())}:{value.tobytes().hex()}"
    return None


def compiled_code_digest(modules, options=()) -> str:
    """A hash of what numba compiles from ``modules`` as loaded in this process: every function
    defined in each (its bytecode, :func:`_code_digest`) and every plain global (its value). It
    does not read the files, so a file edited after its import does not change it."""
    h = hashlib.sha256()
    h.update(sys.version.encode())  # the bytecode's format
    for mod in dependency_modules(modules):
        h.update(f"module {mod.__name__}\n".encode())
        for key, value in sorted(vars(mod).items()):
            if key.startswith("__") and key.endswith("__"):
                continue
            code = getattr(value, "__code__", None)
            if code is not None and getattr(value, "__module__", None) == mod.__name__:
                h.update(f"def {key}\n".encode())
                _code_digest(h, code)
                continue
            # a function defined elsewhere is hashed with its own module (when a dependency);
            # None globals are skipped too: a module's "compiled yet?" slot goes None -> object
            text = None if value is None else _value_repr(value)
            if text is not None:
                h.update(f"{key}={text}\n".encode())
    h.update(repr(sorted(dict(options).items())).encode())
    return h.hexdigest()[:16]


_LOADED: dict[str, object] = {}  # generated name -> its dispatcher, made once per process


def compile_with_dependencies(func, modules, **options):
    """numba-compile ``func`` (cached on disk) so that a change in any of ``modules`` recompiles.

    ``func`` must be a module-level function; it keeps seeing its own module's globals. The
    cache key is :func:`compiled_code_digest` of the modules as this process imported them, and
    numba compiles ``func``'s code as imported too (never its file read again), so what is
    stored is what the key names even when a file is edited while a run compiles. numba's cache
    is keyed on a function's file: the function is given a file of its own, named by the key
    (``<cache_dir>/_kobot_jit_<name>_<key>.py``, a one-line stand-in, never executed).
    """
    digest = compiled_code_digest(list(modules) + [sys.modules[func.__module__]], options)
    name = f"_kobot_jit_{func.__name__}_{digest}"
    if name in _LOADED:
        return _LOADED[name]
    path = cache_dir() / f"{name}.py"
    if not path.exists():
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(f"# numba's cache of {func.__module__}.{func.__qualname__} (kobot.world.jit): "
                       "the code compiled is the module's as imported, not this file\n")
        os.replace(tmp, path)  # atomic, so concurrent workers never read half a file
    code = func.__code__.replace(co_filename=str(path))
    twin = types.FunctionType(code, func.__globals__, func.__name__, func.__defaults__,
                              func.__closure__)
    twin.__qualname__ = func.__qualname__
    compiled = _LOADED[name] = compile_njit(twin, **options)
    if not numba_cached(path):
        # said when numba really compiles it (its first call), not for a loop never called
        _announce_when_compiled(compiled, path.parent)
    return compiled


_WATCHED: dict[int, Path] = {}  # id(dispatcher) -> cache folder, for the uncached ones
_LISTENING = False


def _announce_when_compiled(dispatcher, where: Path) -> None:
    """:func:`announce_compile` at the start of ``dispatcher``'s first real compilation (numba's
    "numba:compile" event comes after a miss in its disk cache, never for a load from it)."""
    global _LISTENING
    try:
        from numba.core import event
    except ImportError:  # a stand-in compiler (tests) or no numba: say it now
        announce_compile(where)
        return
    _WATCHED[id(dispatcher)] = where
    if _LISTENING:
        return

    class _FirstCompile(event.Listener):
        def on_start(self, ev) -> None:
            folder = _WATCHED.pop(id((ev.data or {}).get("dispatcher")), None)
            if folder is not None:
                announce_compile(folder)

        def on_end(self, ev) -> None:
            pass

    event.register("numba:compile", _FirstCompile())
    _LISTENING = True


@contextlib.contextmanager
def collector_paused():
    """Python's cyclic garbage collector off for the block (as it was after): numba's first
    load of compiled code in a process builds its typing and target registries, ~10^5 objects,
    and the collector, triggered over and over while they are made, was about a third of that
    load's time (0.1 s of a `kobot run --emulate` start)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def load_for(dispatcher, *args) -> None:
    """Have ``dispatcher`` (numba's) ready for arguments of these types now, loaded from its
    disk cache (or compiled), with the collector paused: what its first call with them would
    do, without running it."""
    import numba

    with collector_paused():
        dispatcher.compile(tuple(numba.typeof(a) for a in args))
