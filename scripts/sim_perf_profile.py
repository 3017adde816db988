"""Where a robot-step of the batch simulator goes: `perf record` of the bench scene, with the
compiled loop's own functions named.

numba's code has no symbols perf can see (it is loaded from numba's cache into anonymous memory),
so this script reads the compiled object file out of numba's cache, takes each function's
place in it from `objdump -t`, and maps every sample that fell into the loaded code to the
function holding it. Only the samples taken while the measured `simulate` ran are counted (perf
records with CLOCK_MONOTONIC, the same clock the measured run reads).

    python scripts/sim_perf_profile.py                 # 8 trials x 100 000 s of the bench scene
    python scripts/sim_perf_profile.py --trials 4 --top 30
    python scripts/sim_perf_profile.py --profile thesis-code --arena 5 10 --cue 0.7 --robots 20
    python scripts/sim_perf_profile.py --hot 25      # also the 25 hottest instructions, disassembled

Needs `perf` (software clock sampling is enough: no hardware counters are used) and `objdump`.
Reads numba's private cache layout, so a numba upgrade may need this script updated. Noisy on
a shared machine like any sampling profile: compare shares, not absolute times.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def scene(args):
    """The bench scene, or a setting of a parameter profile (--profile)."""
    from kobot.sim.bench import bench_scene
    from kobot.sim.scenario import make_setups

    if args.profile is None:
        return bench_scene(args.duration)
    sc = {"arena": list(args.arena), "cue_radius_m": args.cue, "robots": args.robots,
          "duration_s": args.duration, "dt_s": 0.512, "nas_period_s": 10.0, "world": {},
          "behaviour": {}, "profile": args.profile, "algos": [args.algo]}
    return make_setups(sc)[0][0]


def child(args, out: Path) -> None:
    """Run in the profiled process: warm up, say where the loop is, run the measured part."""
    from kobot.sim.engine import compiled_run_steps, simulate, warm_up

    trials = args.trials
    setup = scene(args)
    warm_up(setup)
    d = compiled_run_steps()
    cres = d.overloads[d.signatures[0]]
    entry = cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name)
    # numba caches a function beside the file its code names (kobot.world.jit's stand-in)
    source = Path(d.py_func.__code__.co_filename)
    nbc = sorted((source.parent / "__pycache__").glob(f"{source.stem}.run_steps-*.nbc"),
                 key=lambda p: p.stat().st_mtime)
    t0 = time.clock_gettime(time.CLOCK_MONOTONIC)
    c0 = time.process_time()
    res = simulate(setup, trials, 1)
    cpu = time.process_time() - c0
    t1 = time.clock_gettime(time.CLOCK_MONOTONIC)
    out.write_text(json.dumps({"entry": entry, "symbol": cres.fndesc.llvm_func_name,
                               "nbc": str(nbc[-1]) if nbc else None, "t0": t0, "t1": t1,
                               "cpu_s": cpu, "robot_steps": res.robot_steps}))


def object_code(nbc: Path) -> bytes:
    """The ELF object numba keeps in its cache file (pickled bytes: 'B' + u32 length)."""
    data = nbc.read_bytes()
    at = data.find(b"\x7fELF")
    if at < 5 or data[at - 5:at - 4] != b"B":
        raise SystemExit(f"{nbc}: no object code found (numba's cache layout changed?)")
    (length,) = struct.unpack("<I", data[at - 4:at])
    return data[at:at + length]


def readable(symbol: str) -> str:
    """kobot.world.contacts._relax_pass from numba's mangled name (_ZN5kobot5world...B...E...)."""
    if not symbol.startswith("_ZN"):
        return symbol[:60]
    words, at = [], 3
    while at < len(symbol) and symbol[at].isdigit():
        m = re.match(r"\d+", symbol[at:])
        at += len(m.group())
        words.append(symbol[at:at + int(m.group())])
        at += int(m.group())
    words = [w for w in words if not w.startswith("_kobot_jit_")]  # the cache's stand-in module
    return ".".join(words) or symbol[:60]


def functions(obj: Path) -> list[tuple[int, int, str, str]]:
    """(offset, size, readable name, symbol) of each function in the object's .ltext."""
    out = []
    text = subprocess.run(["objdump", "-t", str(obj)], capture_output=True, text=True,
                          check=True).stdout
    for line in text.splitlines():
        parts = line.split()
        if len(parts) >= 6 and " F " in line and ".ltext" in line:
            out.append((int(parts[0], 16), int(parts[-2], 16), readable(parts[-1]), parts[-1]))
    return sorted(out)


def hottest(obj: Path, funcs, script: str, info: dict, base: int, top: int) -> list[str]:
    """The `top` compiled instructions with the most samples of the measured run, each with its
    function, its share of the samples and its disassembly (objdump), for reading the hot spots
    inside a function that numba inlined into one body."""
    per_ip: collections.Counter = collections.Counter()
    total = 0
    end = max(off + size for off, size, _, _ in funcs)
    for line in script.splitlines():
        parts = line.split()
        if len(parts) < 2 or not info["t0"] <= float(parts[0].rstrip(":")) <= info["t1"]:
            continue
        total += 1
        off = int(parts[1], 16) - base
        if 0 <= off < end:
            per_ip[off] += 1
    dis = subprocess.run(["objdump", "-d", "--no-show-raw-insn", str(obj)], capture_output=True,
                         text=True, check=True).stdout
    text = {}
    for line in dis.splitlines():
        m = re.match(r"\s*([0-9a-f]+):\s+(.*)", line)
        if m:
            # a jump's target without its (mangled, very long) symbol name
            text[int(m.group(1), 16)] = re.sub(r"\s*<[^>]*>", "", m.group(2)).strip()
    out = [(f"hottest instructions (of {total} samples; a sample lands on the instruction after "
            "the one that waited):")]
    for off, c in per_ip.most_common(top):
        name = next((n for o, s, n, _ in funcs if o <= off < o + s), "?")
        out.append(f"{100 * c / max(total, 1):5.2f} %  {off:#8x}  {name:45s} {text.get(off, '?')}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--duration", type=float, default=100_000.0, help="simulated s per trial")
    ap.add_argument("--top", type=int, default=20)
    ap.add_argument("--profile", help="a parameter profile's setting instead of the bench scene")
    ap.add_argument("--arena", type=float, nargs=2, default=(5.0, 10.0), metavar=("W", "H"))
    ap.add_argument("--cue", type=float, default=0.7, help="cue radius, m (with --profile)")
    ap.add_argument("--robots", type=int, default=20, help="with --profile")
    ap.add_argument("--algo", default="srla", help="with --profile")
    ap.add_argument("--hot", type=int, default=0, metavar="N",
                    help="also print the N compiled instructions with the most samples (disassembled)")
    ap.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(args, args.child)
        return 0
    for tool in ("perf", "objdump"):
        if shutil.which(tool) is None:
            print(f"sim_perf_profile: needs `{tool}` on the PATH", file=sys.stderr)
            return 2
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        info_path, data = tmp / "info.json", tmp / "perf.data"
        cmd = ["perf", "record", "-q", "-F", "2000", "-k", "CLOCK_MONOTONIC", "-o", str(data),
               sys.executable, __file__, "--child", str(info_path), "--trials", str(args.trials),
               "--duration", str(args.duration), "--cue", str(args.cue), "--robots",
               str(args.robots), "--algo", args.algo, "--arena", *map(str, args.arena)]
        if args.profile:
            cmd += ["--profile", args.profile]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        info = json.loads(info_path.read_text())
        if not info["nbc"]:
            print("sim_perf_profile: numba's cache file of the loop was not found", file=sys.stderr)
            return 2
        obj = tmp / "run_steps.o"
        obj.write_bytes(object_code(Path(info["nbc"])))
        funcs = functions(obj)
        # where the object's .ltext was loaded: the loop's entry point minus its offset there
        base = info["entry"] - next(off for off, _, _, sym in funcs if sym == info["symbol"])
        script = subprocess.run(["perf", "script", "-i", str(data), "-F", "time,ip,sym,dso"],
                                capture_output=True, text=True, check=True).stdout
        hot_lines = hottest(obj, funcs, script, info, base, args.hot) if args.hot else []
    end = max(off + size for off, size, _, _ in funcs)
    counts: collections.Counter = collections.Counter()
    total = 0
    for line in script.splitlines():
        parts = line.split()
        if len(parts) < 2:
            continue
        t = float(parts[0].rstrip(":"))
        if not info["t0"] <= t <= info["t1"]:
            continue
        total += 1
        off = int(parts[1], 16) - base
        if 0 <= off < end:
            name = next((n for o, s, n, _ in funcs if o <= off < o + s), "compiled, unnamed")
            counts[f"[loop] {name}"] += 1
        else:
            sym = parts[2] if len(parts) > 2 else "?"
            dso = Path(parts[-1].strip("()")).name
            counts[f"{dso}: {sym}"] += 1
    ns = info["cpu_s"] / info["robot_steps"] * 1e9
    print(f"{info['robot_steps'] / info['cpu_s'] / 1e6:.2f} M robot-steps per CPU-s "
          f"({ns:.0f} ns per robot-step), {total} samples in the measured run, "
          f"load {os.getloadavg()[0]:.1f}")
    for name, c in counts.most_common(args.top):
        print(f"{100 * c / total:5.1f} %  {c / total * ns:5.1f} ns  {name}")
    for line in hot_lines:
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
