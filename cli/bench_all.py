"""`kobot bench all`: the speed record (docs/performance.md), the four figures a user waits on.

1. ``sim_robot_steps_per_s``: ``kobot bench sim``'s compiled figure, two worker processes
   (the batch simulator's SRLA scene, 20 robots, 5 x 10 m).
2. ``full_stack_4x600_realtime_factor``: ``kobot run --emulate --robots 4 --algo srla
   --duration 600 --json``, virtual seconds over the command's wall-clock time, the process's
   start (imports, numba's cache) included.
3. ``full_stack_20x300_realtime_factor``: the same with 20 robots for 300 virtual seconds.
4. ``demo_s``: the wall-clock time of ``kobot demo`` from an installed checkout (the install,
   which a fresh clone's ``make demo`` adds, is not in it); only from a source checkout.
   ``demo_first_output_s``: how long its first line took. With ``--cold-demo`` also
   ``demo_cold_cache_s`` (and its first output, CPU): the same from empty numba and boards
   caches (temporary folders), what a fresh clone's first run compiles.

Each command runs as its own process, as a user runs it. Beside each wall-clock figure is the
same figure over the process's CPU time (user + system, children included), which depends far
less on what else the machine runs; the record names the machine, its load average before and
after, and the Python, numpy and numba versions, so that figures are compared like with like.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FULL_STACK_RUNS = ((4, 600.0), (20, 300.0))


def register(sub) -> None:
    a = sub.add_parser("all", help="the speed record: simulator, full stack (4 and 20 robots), "
                                   "demo (docs/performance.md)")
    a.add_argument("--json", action="store_true", help="print one JSON object")
    a.add_argument("--no-demo", action="store_true",
                   help="leave out the demo's time (the longest of the four)")
    a.add_argument("--cold-demo", action="store_true",
                   help="also time the demo from empty numba and boards caches (a fresh "
                        "clone's first run: it compiles the emulated world and the simulator)")
    a.add_argument("--workers", type=int, default=2,
                   help="worker processes of the simulator figure (default 2)")
    a.set_defaults(func=run)


def _timed_command(argv: list[str], cwd: Path | None = None) -> tuple[float, float, str]:
    """Run ``argv``; wall-clock seconds, CPU seconds of the process and its children, stdout."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run(argv, capture_output=True, text=True, check=False, cwd=cwd)
    wall_s = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        tail = (out.stderr or out.stdout).strip().splitlines()[-1:] or ["(no output)"]
        raise RuntimeError(f"{' '.join(argv[2:])} exited with {out.returncode}: {tail[0]}")
    cpu_s = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall_s, cpu_s, out.stdout


def _timed_lines(argv: list[str], cwd: Path | None = None,
                 env: dict | None = None) -> tuple[float, float, float | None]:
    """Run ``argv``: wall-clock seconds, CPU seconds (children included) and the seconds until
    its first line of output (None without any)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    first_s = None
    with subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          cwd=cwd, env=env) as proc:
        for _line in proc.stdout:
            if first_s is None:
                first_s = time.perf_counter() - t0
        err = proc.stderr.read()
    wall_s = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        tail = err.strip().splitlines()[-1:] or ["(no output)"]
        raise RuntimeError(f"{' '.join(argv[2:])} exited with {proc.returncode}: {tail[0]}")
    cpu_s = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall_s, cpu_s, first_s


def _kobot(*args: str) -> list[str]:
    return [sys.executable, "-m", "kobot.cli.main", *args]


def full_stack(n_robots: int, duration_s: float) -> dict:
    wall_s, cpu_s, stdout = _timed_command(_kobot(
        "run", "--emulate", "--robots", str(n_robots), "--algo", "srla",
        "--duration", f"{duration_s:g}", "--seed", "1", "--json"))
    result = json.loads(stdout.strip().splitlines()[-1])
    return {"realtime_factor": round(duration_s / wall_s, 1),
            "cpu_realtime_factor": round(duration_s / cpu_s, 1),
            "wall_s": round(wall_s, 2), "cpu_s": round(cpu_s, 2),
            "cycles_ok": result["cycles_ok"], "nas_final": result["nas_final"]}


def demo(cold: bool = False) -> dict | None:
    """``kobot demo``'s times; ``cold``: from empty numba and boards caches (temporary)."""
    from kobot.cli.demo import DEMO_FILE

    if not DEMO_FILE.is_file():
        return None
    with tempfile.TemporaryDirectory(prefix="kobot-bench-demo-") as out:
        env = None
        if cold:
            env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
            env.update(KOBOT_JIT_CACHE_DIR=str(Path(out) / "jit"),
                       KOBOT_CACHE_DIR=str(Path(out) / "boards"))
        wall_s, cpu_s, first_s = _timed_lines(_kobot("demo", "--out", str(Path(out) / "demo")),
                                              cwd=DEMO_FILE.parent.parent, env=env)
    return {"wall_s": round(wall_s, 1), "cpu_s": round(cpu_s, 1),
            "first_output_s": None if first_s is None else round(first_s, 2)}


def _machine() -> dict:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": model, "cores": os.cpu_count(), "system": platform.platform()}


def _versions() -> dict:
    from importlib import metadata

    versions = {"python": platform.python_version()}
    for dist in ("kobot", "numpy", "numba"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = None
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, check=False, cwd=Path(__file__).resolve().parent.parent)
        versions["commit"] = commit.stdout.strip() or None
    except OSError:
        versions["commit"] = None
    return versions


def record(with_demo: bool = True, workers: int = 2, cold_demo: bool = False) -> dict:
    from kobot.sim.bench import measure

    rec = {"machine": _machine(), "versions": _versions(),
           "load_average_before": [round(x, 2) for x in os.getloadavg()]}
    sim = measure(workers=workers)
    rec["sim_robot_steps_per_s"] = sim["robot_steps_per_s"]
    rec["sim_robot_steps_per_s_if_cores_idle"] = sim["robot_steps_per_s_if_cores_idle"]
    rec["sim_workers"] = sim["workers"]
    for n, duration_s in FULL_STACK_RUNS:
        fs = full_stack(n, duration_s)
        key = f"full_stack_{n}x{duration_s:g}"
        rec[f"{key}_realtime_factor"] = fs["realtime_factor"]
        rec[f"{key}_cpu_realtime_factor"] = fs["cpu_realtime_factor"]
        rec[f"{key}_wall_s"] = fs["wall_s"]
    d = demo() if with_demo else None
    rec["demo_s"] = None if d is None else d["wall_s"]
    rec["demo_cpu_s"] = None if d is None else d["cpu_s"]
    rec["demo_first_output_s"] = None if d is None else d["first_output_s"]
    if cold_demo:
        c = demo(cold=True)
        rec["demo_cold_cache_s"] = None if c is None else c["wall_s"]
        rec["demo_cold_cache_cpu_s"] = None if c is None else c["cpu_s"]
        rec["demo_cold_cache_first_output_s"] = None if c is None else c["first_output_s"]
    rec["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    return rec


def table_row(rec: dict) -> str:
    """One row of docs/performance.md's table."""
    def num(v, fmt):
        return "-" if v is None else format(v, fmt)

    return (f"| {rec['versions'].get('kobot')} ({rec['versions'].get('commit') or '?'}) "
            f"| {num(rec['sim_robot_steps_per_s'] / 1e6, '.1f')} M "
            f"| {num(rec['full_stack_4x600_realtime_factor'], '.0f')}x "
            f"({num(rec['full_stack_4x600_cpu_realtime_factor'], '.0f')}x CPU) "
            f"| {num(rec['full_stack_20x300_realtime_factor'], '.0f')}x "
            f"({num(rec['full_stack_20x300_cpu_realtime_factor'], '.0f')}x CPU) "
            f"| {num(rec['demo_s'], '.0f')} s "
            f"| {rec['load_average_before'][0]:.1f} / {rec['load_average_after'][0]:.1f} "
            f"| Python {rec['versions']['python']}, numba {rec['versions'].get('numba')} |")


def run(args) -> int:
    if args.workers < 1:
        print("kobot bench all: --workers must be >= 1", file=sys.stderr)
        return 2
    try:
        rec = record(with_demo=not args.no_demo, workers=args.workers,
                     cold_demo=args.cold_demo)
    except ImportError as exc:
        print(f"kobot bench all: needs the sim extra (pip install 'kobot[sim]'): {exc}",
              file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"kobot bench all: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(rec))
    else:
        for k, v in rec.items():
            print(f"{k:40s} {v}")
        print("docs/performance.md row:")
        print(table_row(rec))
    return 0
