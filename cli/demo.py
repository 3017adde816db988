"""`kobot demo`: the main job on the emulator, end to end (what `make demo` runs).

1. The protocol: an emulated robot's LLC and RnB boards are identified through the board
   clients over a virtual I2C bus with smbus2's API.
2. The full stack: four Kobot-T controllers (the code a robot runs) drive four emulated robots in
   one emulated world with SRLA, sharing Q-tables over loopback UDP, in virtual time.
3. The batch simulator: BEECLUST, RLA and SRLA with 4 robots in the 1.4 x 2.8 m arena
   (experiments/demo.toml), printing the NAS table and writing the plots.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEMO_FILE = ROOT / "experiments" / "demo.toml"


def register(subparsers) -> None:
    p = subparsers.add_parser("demo", help="run the main job on the emulator (what `make demo` runs)")
    p.add_argument("--out", type=Path, default=Path("results/demo"), help="where the plots go")
    p.add_argument("--full-stack-s", type=float, default=300.0,
                   help="virtual seconds of the full-stack SRLA run (default 300)")
    p.add_argument("--sim-duration-s", type=float, default=None,
                   help="override the simulated seconds per trial of experiments/demo.toml")
    p.add_argument("--workers", type=int, default=2,
                   help="local worker processes for the batch simulation (default 2)")
    p.set_defaults(func=run)


def _protocol() -> None:
    from kobot.emulator.swarm import EmulatedSwarm
    from kobot.protocol.client import LlcClient, RnbClient
    from kobot.protocol.transport import SMBusTransport

    swarm = EmulatedSwarm(1, seed=1)
    transport = SMBusTransport(swarm.robots[0].bus)
    llc, rnb = LlcClient(transport), RnbClient(transport)
    for client in (llc, rnb):
        ident = client.identify()
        print(f"  {client.name}: magic 0x{ident.magic:08X}, protocol {ident.proto_major}."
              f"{ident.proto_minor}, firmware {ident.fw_version}, layout hash "
              f"0x{ident.layout_hash:08X}: accepted")
    for _ in range(10):
        llc.set_wheel_speeds(0.10, 0.10)
        swarm.advance(0.1)
    tel = llc.read_telemetry()
    print(f"  after 1 s at 0.10 m/s: encoder counts {tel.encoder_counts}, measured speed "
          f"{tel.wheel_speed_m_s[0]:.3f} / {tel.wheel_speed_m_s[1]:.3f} m/s, floor "
          f"{tel.floor_intensity}, status 0x{tel.status:04X}")


def _full_stack(seconds: float) -> None:
    from kobot.emulator.emulated_run import run_emulated

    t0 = time.perf_counter()
    res = run_emulated("srla", 4, duration_s=seconds, seed=1)
    line = ", ".join(f"{t:.0f} s: {v:.2f}" for t, v in res.nas[:: max(1, len(res.nas) // 6)])
    print(f"  NAS over time: {line}")
    shares = sum(s.get("shares", 0) for s in res.robot_stats)
    updates = sum(s.get("q_updates", 0) for s in res.robot_stats)
    print(f"  nas_final {res.nas_final:.2f} over the last 10 % ({seconds:g} virtual s in "
          f"{time.perf_counter() - t0:.1f} s wall; {updates} Q updates, {shares} Q-table exchanges "
          "over UDP)")


def _batch(out: Path, duration_s: float | None, workers: int) -> None:
    from kobot.sim.experiment import run_file

    summary = run_file(DEMO_FILE, out, workers=workers, duration_s=duration_s, progress=True)
    print(f"  {'setting':22s} {'algorithm':10s} {'steady-state NAS [Q1, Q3]':>27s} "
          f"{'settled':>8s} {'thesis':>7s}")
    for setting in summary["settings"]:
        for a in setting["algos"]:
            thesis = "-" if a.get("thesis") is None else f"{a['thesis']:.2f}"
            print(f"  {setting['name'][:22]:22s} {a['algo'].upper():10s} "
                  f"{a['steady_median']:10.2f} [{a['steady_q1']:.2f}, {a['steady_q3']:.2f}]"
                  f"{'':6s} {'yes' if a['settled'] else 'no':>8s} {thesis:>7s}")
    print(f"  plots and report: {out}/ (nas_curves.png, nas_boxplots.png, arena.png, report.md)")
    (out / "demo.json").write_text(json.dumps(summary, indent=1))


# The CPU time numba took here to compile, from an empty cache, the emulated world (the tick and
# the boards' inputs: 21.6 s with the process's start, load 6) and the batch simulator
# (`warm_up()`: 75 s at load 11, where it took 178 s before the algorithms' steps became calls
# of their own; eighth session, docs/performance.md); on a loaded machine the wait is longer;
# later runs load them at once
COMPILE_ABOUT_S = {"emulator": 20, "sim": 75}


def _compile_notice(what: str) -> None:
    """One line before numba compiles ``what`` ("emulator" or "sim"), when its cache is cold."""
    try:
        if what == "emulator":
            from kobot.emulator.swarm import compiled_functions
        else:
            from kobot.sim.engine import compiled_functions
        from kobot.world.jit import cache_dir, is_cached
    except ImportError:  # no numba: the interpreted engines run, nothing compiles
        return
    if all(is_cached(f) for f in compiled_functions()):
        return
    print(f"  compiling the {'emulated world' if what == 'emulator' else 'batch simulator'} "
          f"(about {COMPILE_ABOUT_S[what]} s of CPU, once; later runs load it from {cache_dir()})",
          flush=True)


def _sim_cached() -> bool | None:
    """Whether the batch simulator's compiled loop is in numba's cache (None: no numba here)."""
    try:
        from kobot.sim.engine import compiled_functions
        from kobot.world.jit import is_cached
    except ImportError:
        return None
    return all(is_cached(f) for f in compiled_functions())


def compile_sim_if_cold() -> None:
    """What the demo's second process does: with a cold cache, say so and compile the batch
    simulator (a warm one: nothing)."""
    if _sim_cached() is not False:
        return
    print(f"  compiling the batch simulator in the background for part 3 (about "
          f"{COMPILE_ABOUT_S['sim']} s of CPU, once)", flush=True)
    from kobot.sim.engine import warm_up

    warm_up()


def _start_sim_compile() -> subprocess.Popen:
    """A second process that compiles the batch simulator when its cache is cold, while parts 1
    and 2 run here (they use one core; the compile, ~75 s of CPU, takes the other): part 3 then
    loads it. Even the look at the cache (importing the simulator) happens there, off the
    critical path; with a warm cache the process just ends."""
    return subprocess.Popen([sys.executable, "-c",
                             "from kobot.cli.demo import compile_sim_if_cold; compile_sim_if_cold()"],
                            env=dict(os.environ, KOBOT_JIT_ANNOUNCED="1"),
                            stderr=subprocess.PIPE, text=True)


def _wait_for_sim_compile(proc: subprocess.Popen | None) -> None:
    """Part 3 starts once the background compile is done; if it failed, part 3 compiles."""
    if proc is None:
        return
    if proc.poll() is None and _sim_cached() is False:
        print("  waiting for the batch simulator's compilation to finish", flush=True)
    _out, err = proc.communicate()
    if proc.returncode != 0:
        last = (err or "").strip().splitlines()[-1:] or ["no message"]
        print(f"  the background compilation failed ({last[0]}): compiling here", flush=True)


def run(args) -> int:
    if not DEMO_FILE.is_file():  # an installed copy (a wheel) holds no experiments/
        print(f"kobot demo: {DEMO_FILE} is not here: the demo runs from a source checkout "
              "(`make demo`); an installed kobot runs `kobot run --emulate` and "
              "`kobot experiment FILE`", file=sys.stderr)
        return 2
    # the demo says itself when it compiles (_compile_notice), not kobot.world.jit once more
    os.environ["KOBOT_JIT_ANNOUNCED"] = "1"
    print("1. protocol: identify the emulated boards through the board clients", flush=True)
    compiling = _start_sim_compile()
    try:
        _compile_notice("emulator")
        _protocol()
        print(f"2. full stack: 4 controllers drive 4 emulated robots with SRLA for "
              f"{args.full_stack_s:g} virtual s (1.4 x 2.8 m, cue radius 0.3 m)")
        _full_stack(args.full_stack_s)
        print("3. batch simulator: BEECLUST vs RLA vs SRLA, 4 robots, 1.4 x 2.8 m "
              "(experiments/demo.toml)", flush=True)
        _wait_for_sim_compile(compiling)
        compiling = None
    finally:
        if compiling is not None and compiling.poll() is None:  # interrupted: not left behind
            compiling.kill()
            compiling.wait()
    _compile_notice("sim")
    _batch(args.out, args.sim_duration_s, args.workers)
    return 0
