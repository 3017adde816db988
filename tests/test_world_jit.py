"""The compiled-loop cache notices edits in the files a loop inlines (numba's own does not)."""

import subprocess
import sys
import textwrap


def _run(tmp_path, cache):
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(tmp_path)!r})
        import dep, loop
        from kobot.world.jit import compile_with_dependencies
        print(compile_with_dependencies(loop.total, [dep])(3))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={"KOBOT_JIT_CACHE_DIR": str(cache), "PATH": "/usr/bin:/bin"},
                         check=True)
    return out.stdout.strip()


def test_editing_an_inlined_helper_in_another_file_recompiles_the_cached_loop(tmp_path):
    cache = tmp_path / "cache"
    (tmp_path / "dep.py").write_text(
        "from kobot.controller.jit import jitable\n\n@jitable\ndef weight(i):\n    return 1\n")
    (tmp_path / "loop.py").write_text(
        "from dep import weight\n\ndef total(n):\n    s = 0\n"
        "    for i in range(n):\n        s += weight(i)\n    return s\n")
    assert _run(tmp_path, cache) == "3"
    assert _run(tmp_path, cache) == "3"  # from the cache
    (tmp_path / "dep.py").write_text(
        "from kobot.controller.jit import jitable\n\n@jitable\ndef weight(i):\n    return 10\n")
    assert _run(tmp_path, cache) == "30"
    assert len(list(cache.glob("_kobot_jit_total_*.py"))) == 2


def _announced(tmp_path, cache, call: bool):
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(tmp_path)!r})
        import dep, loop
        from kobot.world.jit import compile_with_dependencies
        f = compile_with_dependencies(loop.total, [dep])
        g = compile_with_dependencies(loop.unused, [dep])  # made, never called: never compiled
        if {call!r}:
            print(f(3))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={"KOBOT_JIT_CACHE_DIR": str(cache), "PATH": "/usr/bin:/bin"},
                         check=True)
    return out.stdout.strip(), out.stderr.strip().splitlines()


def test_a_first_compile_is_announced_in_one_line_and_a_cached_one_is_not(tmp_path):
    """`make demo` is not silent while numba compiles: one line says so before a compilation
    (once per process tree); loading from the cache, or a loop that is never called, says
    nothing."""
    from kobot.world import jit as world_jit

    cache = tmp_path / "cache"
    (tmp_path / "dep.py").write_text(
        "from kobot.controller.jit import jitable\n\n@jitable\ndef weight(i):\n    return 1\n")
    (tmp_path / "loop.py").write_text(
        "from dep import weight\n\ndef total(n):\n    s = 0\n"
        "    for i in range(n):\n        s += weight(i)\n    return s\n\n"
        "def unused(n):\n    return n + 1\n")
    assert _announced(tmp_path, cache, call=False) == ("", [])       # nothing compiled
    out, err = _announced(tmp_path, cache, call=True)
    assert out == "3" and err == [world_jit.COMPILE_NOTICE.format(where=cache)]
    assert "about 90 s the first time" in err[0]
    assert _announced(tmp_path, cache, call=True) == ("3", [])       # from the cache


def _cached_before_and_after(tmp_path, cache):
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(tmp_path)!r})
        import dep, loop
        from kobot.world.jit import compile_with_dependencies, is_cached
        f = compile_with_dependencies(loop.total, [dep])
        before = is_cached(f)
        f(3)
        print(before, is_cached(f))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={"KOBOT_JIT_CACHE_DIR": str(cache), "PATH": "/usr/bin:/bin"},
                         check=True)
    return out.stdout.strip()


def test_a_cold_cache_is_known_before_the_first_call_so_a_user_can_be_told(tmp_path):
    # `make demo` prints "compiling ..." only when the first call will compile, not load
    cache = tmp_path / "cache"
    (tmp_path / "dep.py").write_text(
        "from kobot.controller.jit import jitable\n\n@jitable\ndef weight(i):\n    return 1\n")
    (tmp_path / "loop.py").write_text(
        "from dep import weight\n\ndef total(n):\n    s = 0\n"
        "    for i in range(n):\n        s += weight(i)\n    return s\n")
    assert _cached_before_and_after(tmp_path, cache) == "False True"  # compiled, then cached
    assert _cached_before_and_after(tmp_path, cache) == "True True"   # a later run loads it
    (tmp_path / "dep.py").write_text(
        "from kobot.controller.jit import jitable\n\n@jitable\ndef weight(i):\n    return 2\n")
    assert _cached_before_and_after(tmp_path, cache) == "False True"  # an edit: compiled again


def _run_editing_first(tmp_path, cache, edit: str, new_text: str):
    """A run that imports the loop, then sees ``edit`` (a file name) rewritten on disk before it
    compiles (a user editing the source while a run is going), then compiles and calls it."""
    code = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(tmp_path)!r})
        import dep, loop
        from pathlib import Path
        Path({str(tmp_path / edit)!r}).write_text({new_text!r})
        from kobot.world.jit import compile_with_dependencies
        print(compile_with_dependencies(loop.total, [dep])(3))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={"KOBOT_JIT_CACHE_DIR": str(cache), "PATH": "/usr/bin:/bin"},
                         check=True)
    return out.stdout.strip()


DEP_1 = "from kobot.controller.jit import jitable\n\n@jitable\ndef weight(i):\n    return 1\n"
DEP_10 = DEP_1.replace("return 1", "return 10")
LOOP = ("from dep import weight\n\ndef total(n):\n    s = 0\n"
        "    for i in range(n):\n        s += weight(i)\n    return s\n")


def test_a_helper_edited_while_a_run_compiles_never_poisons_the_cache(tmp_path):
    """The run computes with the code it imported; the cache files that code under what was
    compiled, so the next run, which imports the edited file, compiles the new code."""
    cache = tmp_path / "cache"
    (tmp_path / "dep.py").write_text(DEP_1)
    (tmp_path / "loop.py").write_text(LOOP)
    assert _run_editing_first(tmp_path, cache, "dep.py", DEP_10) == "3"   # the imported code
    assert _run(tmp_path, cache) == "30"                                  # the edited one
    (tmp_path / "dep.py").write_text(DEP_1)
    assert _run(tmp_path, cache) == "3"     # back to the first code: its cached compilation


def test_a_loop_edited_while_a_run_compiles_is_cached_as_the_code_that_ran(tmp_path):
    cache = tmp_path / "cache"
    (tmp_path / "dep.py").write_text(DEP_1)
    (tmp_path / "loop.py").write_text(LOOP)
    doubled = LOOP.replace("s += weight(i)", "s += 2 * weight(i)")
    assert _run_editing_first(tmp_path, cache, "loop.py", doubled) == "3"
    assert _run(tmp_path, cache) == "6"                      # the edited loop, compiled afresh
    (tmp_path / "loop.py").write_text(LOOP)
    assert _run(tmp_path, cache) == "3"
    assert len(list(cache.glob("_kobot_jit_total_*.py"))) == 2
