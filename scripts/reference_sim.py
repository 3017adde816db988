#!/usr/bin/env python3
"""Run the thesis' own simulator (github arash-sadeghi/RLA) side by side with this engine.

The simulator is never part of this project: the user supplies checkouts of it (one directory per
commit, e.g. made with ``git worktree add`` or ``git archive``) and a python that runs it (numpy <
1.24, opencv, matplotlib, termcolor, psutil, munch). Each run copies the checkout's
``MAIN_SIMULATOR_FILES/*.py`` unchanged into a scratch directory, writes a ``params.JSON`` there
(the chosen params file with only the settings the comparison may set: arena, robots, cue radius,
length, seed, method, ``communicate``, one iteration, and output-only flags off) and runs
``MAIN.py`` through ``scripts/reference_sim_runner.py`` under the reference's python. For
checkouts whose NAS logging is broken (before the simulator's 7ea5504) the runner applies the
one-line fix at run time, in memory.

Subcommands (all read one settings file, default ``experiments/reference.toml``):

  run    reference side: every (setting, algorithm, seed) not yet done, in file order,
         ``--jobs`` processes at once (default 1); per-run NAS series under
         ``--out/raw/<setting>/<algo>/ref_seed_<n>.json``;
  ours   this engine's side: ``kobot sim`` with the setting's profile, same geometry, length and
         trial count; per-trial series under ``--out/raw/<setting>/<algo>/ours.json``;
  table  the agreement tables from whatever raw data exists: ``--out/agreement.json``,
         ``agreement.csv`` and ``README.md`` (rendered from the JSON).

Example:
  scripts/reference_sim.py run --checkout 03d9b2e=/work/ref/RLA-03d9b2e \
      --checkout b61e1d7=/work/ref/RLA-b61e1d7 --checkout e5b3c3f=/work/ref/RLA-e5b3c3f \
      --python /work/ref/venv/bin/python --jobs 2
  scripts/reference_sim.py ours
  scripts/reference_sim.py table

Exit codes: 0 done, 2 bad input (one line naming the option or file).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

try:
    import tomllib
except ImportError:  # python < 3.11
    import tomli as tomllib

REPO = Path(__file__).resolve().parent.parent
RUNNER = Path(__file__).resolve().parent / "reference_sim_runner.py"
DEFAULT_CONFIG = REPO / "experiments" / "reference.toml"
DEFAULT_OUT = REPO / "experiments" / "results" / "reference"

# What the comparison may set in the simulator's params.JSON, and nothing else. The last four are
# output-only (video, frames, csv dumps): they do not touch the simulated dynamics or its random
# stream, and recording would write a PNG per step.
OUTPUT_FLAGS_OFF = ("record", "showFrames", "save_csv", "save_tables_videos")
METHOD = {"rla": "RL", "srla": "RL", "beeclust": "BEECLUST", "lba": "LBA"}


class BadInput(Exception):
    """One line for the user; exit code 2."""


def load_config(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            cfg = tomllib.load(fh)
    except FileNotFoundError:
        raise BadInput(f"--config: {path} does not exist") from None
    except tomllib.TOMLDecodeError as e:
        raise BadInput(f"--config: {path} is not valid TOML ({e})") from None
    settings = cfg.get("setting")
    if not settings:
        raise BadInput(f"--config: {path} has no [[setting]] tables")
    for s in settings:
        for key in ("id", "commit", "params", "algos", "duration_s", "seeds"):
            if key not in s:
                raise BadInput(f"--config: setting {s.get('id', '?')} lacks '{key}'")
        for a in s["algos"]:
            if a not in METHOD:
                raise BadInput(f"--config: setting {s['id']}: algo '{a}' is not one of {sorted(METHOD)}")
    return cfg


def parse_checkouts(items: list[str]) -> dict[str, Path]:
    out = {}
    for item in items:
        commit, sep, path = item.partition("=")
        if not sep or not commit or not path:
            raise BadInput(f"--checkout: '{item}' is not COMMIT=PATH")
        p = Path(path).expanduser().resolve()
        if not (p / "MAIN_SIMULATOR_FILES" / "MAIN.py").is_file():
            raise BadInput(f"--checkout: {p} has no MAIN_SIMULATOR_FILES/MAIN.py (not an RLA checkout)")
        out[commit] = p
    return out


def params_for(setting: dict, algo: str, seed: int, checkouts: dict[str, Path]) -> tuple[dict, dict]:
    """The params.JSON for one run, and the record of what was set."""
    src_commit, _, rel = setting["params"].partition(":")
    if src_commit not in checkouts:
        raise BadInput(f"--checkout: setting {setting['id']} needs the params of {src_commit}; "
                       f"give --checkout {src_commit}=PATH")
    src = checkouts[src_commit] / rel
    params = json.loads(src.read_text())
    applied = {}
    vals, flags = params["vals"], params["flags"]

    def put(table, key, value):
        table[key] = str(value)
        applied[key] = str(value)
    if "arena_m" in setting:
        put(vals, "Lx", setting["arena_m"][0])
        put(vals, "Ly", setting["arena_m"][1])
    if "robots" in setting:
        put(vals, "ROBN", setting["robots"])
    if "cue_radius_m" in setting:
        put(vals, "cueRaduis", setting["cue_radius_m"])
    put(vals, "FinalTime", int(setting["duration_s"]))
    put(vals, "HalfTime", int(setting["duration_s"]))   # only used with dynamic = True
    put(vals, "iteration", 1)
    put(vals, "seed_value", int(seed))
    put(vals, "method", METHOD[algo])
    if algo in ("rla", "srla") and setting.get("set_communicate", True):
        put(flags, "communicate", "True" if algo == "srla" else "False")
    for f in OUTPUT_FLAGS_OFF:
        if f in flags:
            put(flags, f, "False")
    return params, applied


def run_one(setting: dict, algo: str, seed: int, checkouts: dict[str, Path], python: str,
            out_dir: Path, scratch_root: Path) -> str:
    target = out_dir / "raw" / setting["id"] / algo / f"ref_seed_{seed}.json"
    if target.exists():
        return f"{setting['id']}/{algo}/seed {seed}: done before"
    commit = setting["commit"]
    if commit not in checkouts:
        raise BadInput(f"--checkout: setting {setting['id']} needs {commit}; give --checkout {commit}=PATH")
    params, applied = params_for(setting, algo, seed, checkouts)
    scratch = Path(tempfile.mkdtemp(prefix=f"{setting['id']}-{algo}-{seed}-", dir=scratch_root))
    for f in (checkouts[commit] / "MAIN_SIMULATOR_FILES").glob("*.py"):
        shutil.copy2(f, scratch / f.name)
    (scratch / "params.JSON").write_text(json.dumps(params, indent=1))
    out_json = scratch / "nas.json"
    cmd = [python, str(RUNNER), str(scratch), str(out_json)]
    if setting.get("fix_nas", False):
        cmd.append("--fix-nas")
    t0 = time.time()
    proc = subprocess.run(["nice", "-n", "10", *cmd], capture_output=True, text=True, check=False)
    record = {"setting": setting["id"], "commit": commit, "params_source": setting["params"],
              "algo": algo, "method": METHOD[algo], "seed": seed, "applied": applied,
              "fix_nas": bool(setting.get("fix_nas", False)), "duration_s": setting["duration_s"],
              "wall_s": round(time.time() - t0, 1)}
    target.parent.mkdir(parents=True, exist_ok=True)
    if proc.returncode != 0 or not out_json.exists():
        tail = [ln for ln in (proc.stderr or proc.stdout).strip().splitlines() if ln.strip()][-3:]
        record.update(failed=True, returncode=proc.returncode, error=" | ".join(tail))
        target.with_name(f"ref_seed_{seed}.failed.json").write_text(json.dumps(record, indent=1))
        shutil.rmtree(scratch, ignore_errors=True)
        return f"{setting['id']}/{algo}/seed {seed}: FAILED ({record['error'][-200:]})"
    data = json.loads(out_json.read_text())
    robots = int(params["vals"]["ROBN"])
    series = data["nas"][0]
    record.update(robots=robots, nas_period_s=float(params["vals"].get("samplingPeriodSmall", 10)),
                  cpu_s=round(data["cpu_s"], 1), nas_fix_patched=data["nas_fix_patched"],
                  on_cue_counts=[round(v * robots) for v in series])
    target.write_text(json.dumps(record))
    shutil.rmtree(scratch, ignore_errors=True)
    return f"{setting['id']}/{algo}/seed {seed}: {record['cpu_s']} s CPU"


def cmd_run(args) -> int:
    cfg = load_config(args.config)
    checkouts = parse_checkouts(args.checkout)
    if not Path(args.python).exists():
        raise BadInput(f"--python: {args.python} does not exist")
    scratch_root = Path(args.scratch or tempfile.gettempdir()).resolve()
    scratch_root.mkdir(parents=True, exist_ok=True)
    only = set(args.only or [])
    tasks = []
    for s in cfg["setting"]:
        if only and s["id"] not in only:
            continue
        if s["commit"] not in checkouts:
            raise BadInput(f"--checkout: setting {s['id']} needs {s['commit']}; give --checkout {s['commit']}=PATH")
        n = args.seeds or len(s["seeds"])
        for seed in s["seeds"][:n]:
            for algo in s["algos"]:
                tasks.append((s, algo, seed))
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for msg in pool.map(lambda t: run_one(t[0], t[1], t[2], checkouts, args.python,
                                              args.out, scratch_root), tasks):
            print(msg, flush=True)
    return 0


def cmd_ours(args) -> int:
    """This engine at each setting: the same code path as ``kobot sim`` (its parser, scenario
    and setups), keeping every trial's NAS series."""
    import argparse as _argparse

    from kobot.cli import sim as sim_cli
    from kobot.sim.runner import run_settings
    from kobot.sim.scenario import make_setups

    cfg = load_config(args.config)
    only = set(args.only or [])
    parser = _argparse.ArgumentParser(prog="kobot")
    sim_cli.register(parser.add_subparsers(dest="cmd"))
    for s in cfg["setting"]:
        if only and s["id"] not in only:
            continue
        if "profile" not in s:
            continue
        prof = REPO / "experiments" / "profiles" / f"{s['profile']}.toml"
        if not prof.exists():
            print(f"{s['id']}: profile {s['profile']} not in experiments/profiles/; skipped", flush=True)
            continue
        trials = args.trials or s.get("trials", len(s["seeds"]))
        for algo in s["algos"]:
            target = args.out / "raw" / s["id"] / algo / "ours.json"
            if target.exists() and not args.force:
                print(f"{s['id']}/{algo}: done before", flush=True)
                continue
            argv = ["sim", "--profile", s["profile"], "--algo", algo,
                    "--duration", str(s["duration_s"]), "--trials", str(trials),
                    "--seed", str(s.get("ours_seed", 1)), "--no-progress"]
            if "arena_m" in s:
                argv += ["--arena", f"{s['arena_m'][0]}x{s['arena_m'][1]}"]
            if "robots" in s:
                argv += ["--robots", str(s["robots"])]
            if "cue_radius_m" in s:
                argv += ["--cue-radius", str(s["cue_radius_m"])]
            for opt in args.set or []:
                key, _, value = opt.partition("=")
                argv += ["--" + key.replace("_", "-"), value]
            sargs = parser.parse_args(argv)
            scenario = sim_cli.build_scenario(sargs)
            setups, _world, _bp = make_setups(scenario, sargs)
            t0 = time.time()
            (batch,) = run_settings(setups, scenario["trials"], scenario["seed"],
                                    workers=args.workers, progress=False, label="reference")
            robots = int(scenario["robots"])
            rec = {"setting": s["id"], "algo": algo, "profile": s["profile"],
                   "command": "kobot " + " ".join(argv), "seed": scenario["seed"],
                   "robots": robots, "duration_s": scenario["duration_s"],
                   "nas_period_s": float(scenario["nas_period_s"]),
                   "wall_s": round(time.time() - t0, 1), "robot_steps": int(batch.robot_steps),
                   "project_commit": _project_commit(),
                   "on_cue_counts": [[round(float(v) * robots) for v in row] for row in batch.nas]}
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(json.dumps(rec))
            print(f"{s['id']}/{algo}: {trials} trials, {rec['wall_s']} s", flush=True)
    return 0


def _project_commit() -> str:
    """The checkout's commit (with '+changes' when the tree differs from it), for provenance."""
    from kobot.sim.provenance import project_commit
    return project_commit(REPO) or "unknown"


def cmd_table(args) -> int:
    from kobot.sim.reference import build_tables, render_markdown, write_csv
    cfg = load_config(args.config)
    tables = build_tables(cfg, args.out / "raw", seed=args.boot_seed)
    (args.out / "agreement.json").write_text(json.dumps(tables, indent=1) + "\n")
    write_csv(tables, args.out / "agreement.csv")
    (args.out / "README.md").write_text(render_markdown(tables))
    print(f"wrote {args.out}/agreement.json, agreement.csv, README.md "
          f"({len(tables['rows'])} rows, {len(tables['gaps'])} gaps)")
    return 0


def cmd_effect(args) -> int:
    """One rule's effect on this engine's side: per setting and algorithm, the difference of the
    medians of two ``ours`` runs (``--after`` minus ``--before``, e.g. one made with ``--set``),
    whole run and last half, with its bootstrap 95 % interval; and the same for SRLA - RLA."""
    import numpy as np

    from kobot.sim.reference import N_BOOT, load_side
    from kobot.sim.stats import bootstrap_stat_ci

    def med_diff(a, b):
        return np.median(a, axis=1) - np.median(b, axis=1)

    def gap_diff(a_s, a_r, b_s, b_r):
        return med_diff(a_s, a_r) - med_diff(b_s, b_r)

    rng = np.random.default_rng(args.boot_seed)
    cfg = load_config(args.config)
    print("| setting | row | metric | before | after | after - before [95 % CI] |")
    print("|---|---|---|---|---|---|")
    for s in cfg["setting"]:
        sides = {}
        for algo in s["algos"]:
            b = load_side(args.before / "raw" / s["id"] / algo)["ours"]
            a = load_side(args.after / "raw" / s["id"] / algo)["ours"]
            if not b or not a:
                continue
            sides[algo] = (b, a)
            for m in ("whole_run", "last_half"):
                bv = np.array([r[m] for r in b])
                av = np.array([r[m] for r in a])
                lo, hi = bootstrap_stat_ci([av, bv], med_diff, rng, N_BOOT)
                print(f"| {s['id']} | {algo} (n {len(av)}/{len(bv)}) | {m} | {np.median(bv):.3f} | "
                      f"{np.median(av):.3f} | {np.median(av) - np.median(bv):+.3f} [{lo:+.3f}, {hi:+.3f}] |")
        if "rla" in sides and "srla" in sides:
            for m in ("whole_run", "last_half"):
                (bs, as_), (br, ar) = ([np.array([r[m] for r in x]) for x in sides[k]]
                                       for k in ("srla", "rla"))
                lo, hi = bootstrap_stat_ci([as_, ar, bs, br], gap_diff, rng, N_BOOT)
                gb = np.median(bs) - np.median(br)
                ga = np.median(as_) - np.median(ar)
                print(f"| {s['id']} | SRLA - RLA | {m} | {gb:+.3f} | {ga:+.3f} | "
                      f"{ga - gb:+.3f} [{lo:+.3f}, {hi:+.3f}] |")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="reference_sim.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="settings TOML")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="results directory")
    ap.add_argument("--only", action="append", help="setting id (repeat); default all")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run the reference simulator")
    r.add_argument("--checkout", action="append", default=[], metavar="COMMIT=PATH",
                   help="a checkout of arash-sadeghi/RLA at COMMIT (repeat)")
    r.add_argument("--python", required=True, help="the python that runs the checkout")
    r.add_argument("--jobs", type=int, default=1, help="reference processes at once")
    r.add_argument("--seeds", type=int, help="only the first N seeds of each setting")
    r.add_argument("--scratch", help="directory for per-run scratch copies (default: the temp dir)")
    o = sub.add_parser("ours", help="run this engine at the same settings")
    o.add_argument("--trials", type=int, help="trials per setting (default: the setting's seed count)")
    o.add_argument("--workers", type=int, default=1)
    o.add_argument("--force", action="store_true", help="re-run settings done before")
    o.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="a behaviour parameter over the profile's (repeat), for a measurement "
                        "with one rule changed: write it to another --out")
    t = sub.add_parser("table", help="write the agreement tables")
    t.add_argument("--boot-seed", type=int, default=1, help="seed of the bootstrap")
    e = sub.add_parser("effect", help="one rule's effect on this engine's side (two ours runs)")
    e.add_argument("--before", type=Path, required=True, help="results directory of the first ours run")
    e.add_argument("--after", type=Path, required=True, help="results directory of the second")
    e.add_argument("--boot-seed", type=int, default=1, help="seed of the bootstrap")
    args = ap.parse_args(argv)
    try:
        return {"run": cmd_run, "ours": cmd_ours, "table": cmd_table, "effect": cmd_effect}[args.cmd](args)
    except BadInput as e:
        print(f"reference_sim.py: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
