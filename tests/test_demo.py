"""`make demo` runs `kobot demo`: the boards identified, a full-stack swarm, the batch comparison."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_demo_runs_end_to_end_and_prints_its_three_parts(tmp_path):
    out = subprocess.run([sys.executable, "-m", "kobot.cli.main", "demo", "--full-stack-s", "30",
                          "--sim-duration-s", "3000", "--out", str(tmp_path / "demo")],
                         cwd=ROOT, capture_output=True, text=True, timeout=600, check=False)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert "Traceback" not in out.stderr
    text = out.stdout
    assert text.count(": accepted") == 2                       # both boards identified
    assert "Q-table exchanges over UDP" in text                 # the full-stack SRLA swarm
    for algo in ("SRLA", "RLA", "BEECLUST"):                    # the batch comparison's table
        assert f" {algo} " in text
    assert (tmp_path / "demo" / "report.md").is_file()


def test_a_cold_cache_compiles_the_batch_simulator_beside_parts_1_and_2(monkeypatch, capsys):
    """A second process starts at once (parts 1 and 2 keep one core busy, it takes the other):
    it looks at the cache and, when cold, says so and compiles; part 3 waits for it, and a
    failed one is said and part 3 compiles itself."""
    import subprocess

    from kobot.cli import demo
    from kobot.sim import engine

    started = []

    class Compile:
        def __init__(self, argv, **kw):
            started.append((argv, kw["env"].get("KOBOT_JIT_ANNOUNCED")))
            self.returncode = None

        def poll(self):
            return self.returncode

        def communicate(self):
            self.returncode = 1
            return "", "Traceback ...\nMemoryError: out of memory\n"

    monkeypatch.setattr(subprocess, "Popen", Compile)
    proc = demo._start_sim_compile()
    ((argv, announced),) = started
    assert "compile_sim_if_cold()" in argv[-1] and announced == "1"
    monkeypatch.setattr(demo, "_sim_cached", lambda: False)
    demo._wait_for_sim_compile(proc)
    out = capsys.readouterr().out
    assert "waiting for the batch simulator's compilation" in out
    assert "background compilation failed (MemoryError: out of memory): compiling here" in out
    # the second process itself: compiles only a cold cache, and says so first
    compiled = []
    monkeypatch.setattr(engine, "warm_up", lambda: compiled.append(1))
    demo.compile_sim_if_cold()
    assert compiled == [1]
    assert "compiling the batch simulator in the background" in capsys.readouterr().out
    monkeypatch.setattr(demo, "_sim_cached", lambda: True)
    demo.compile_sim_if_cold()
    assert compiled == [1] and capsys.readouterr().out == ""
