"""`kobot sim` and `kobot experiment`: the batch simulator's command line.

The output formats are a contract (scripts parse them): keep them stable.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

from kobot.cli import argtypes
from kobot.cli.argtypes import UsageError
from kobot.controller.behaviours.algorithms import ALGO_NAMES
from kobot.controller.runlog import kobot_version
from kobot.sim.scenario import ScenarioError, make_setups
from kobot.world.scenes import THESIS_ARENA_M, THESIS_CUE_RADIUS_M, arena_text

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ALGOS = ALGO_NAMES  # the registry: kobot.controller.behaviours.algorithms


parse_arena = argtypes.arena
_count = argtypes.number(int, what="a count", minimum=1)


def _world_option(text: str) -> tuple[str, float]:
    key, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"--world takes KEY=VALUE (a WorldConfig field), got {text!r}")
    v = value.strip().lower()
    if v in ("true", "false", "yes", "no", "on", "off"):
        return key.strip(), v in ("true", "yes", "on")
    try:
        return key.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--world {key}: {value!r} is not a number or true/false") from None


def add_scenario_arguments(p: argparse.ArgumentParser, *, default_robots: int = 5,
                           default_duration: float = 500_000.0) -> None:
    """Arena, cue, swarm and behaviour options shared by `kobot sim` and `kobot run --emulate`."""
    from kobot.controller.behaviours.param_options import add_arguments
    from kobot.controller.behaviours.params import BehaviourParams

    p.add_argument("--algo", action="append", choices=ALGOS, help="algorithm (repeat to compare)")
    p.add_argument("--arena", type=parse_arena, default=None, metavar="WxH",
                   help=f"arena width x height in m (default {arena_text(THESIS_ARENA_M)})")
    p.add_argument("--cue-radius", type=argtypes.number(float, what="a radius", unit="m", above=0),
                   default=None, metavar="M", help=f"cue radius in m (default {THESIS_CUE_RADIUS_M:g})")
    p.add_argument("--robots", type=_count, default=None, metavar="N",
                   help=f"swarm size (default {default_robots})")
    p.add_argument("--duration", type=argtypes.number(float, what="a duration", unit="s", above=0),
                   default=None, metavar="S",
                   help=f"simulated seconds per trial (default {default_duration:g} s)")
    p.add_argument("--seed", type=argtypes.seed, default=None, help="master seed (default 1)")
    p.add_argument("--world", type=_world_option, action="append", default=[], metavar="KEY=VALUE",
                   help="any WorldConfig field, e.g. --world camera_range_m=0.5")
    p.add_argument("--profile", default=None, metavar="NAME|FILE",
                   help="parameter profile: thesis (default), thesis-code, thesis-cases, "
                        "rla-reference, session1 (experiments/profiles/), or a TOML file")
    p.add_argument("--config", type=Path, default=None,
                   help="TOML file with [scenario], [world] and [behaviour] tables; command-line "
                        "options override it")
    add_arguments(p, BehaviourParams.for_simulation(*THESIS_ARENA_M), "the simulation's",
                  action_set_per_arena=True)


def register(subparsers) -> None:
    p = subparsers.add_parser("sim", help="batch-simulate swarm aggregation (compiled)",
                              description="Run trials x robots of BEECLUST / LBA / RLA / SRLA on "
                              "the shared world engine and report NAS.")
    add_scenario_arguments(p)
    p.add_argument("--trials", type=_count, default=None, metavar="N",
                   help="Monte-Carlo trials (default 5)")
    p.add_argument("--dt", type=argtypes.number(float, what="a time step", unit="s", above=0),
                   default=None, metavar="S", help="step in s (default 0.512 s)")
    p.add_argument("--engine", choices=("numba", "python"), default="numba",
                   help="numba: compiled (default); python: the same code interpreted (reference)")
    p.add_argument("--workers", type=_count, default=1, metavar="N",
                   help="local worker processes (default 1)")
    p.add_argument("--dask-scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run the trials on an existing dask.distributed cluster")
    p.add_argument("--json", action="store_true", help="print one JSON object (the contract)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--save-trajectories", type=Path, default=None, metavar="DIR",
                   help="save every trial's poses, modes and Q updates (and NAS) in DIR, for "
                        "`kobot replay DIR` and `kobot log export DIR --mcap` (runs in this "
                        "process: --workers is ignored)")
    p.add_argument("--trace-every", type=argtypes.number(float, what="a trace period", unit="s",
                                                         above=0),
                   default=1.0, metavar="S", help="with --save-trajectories: a frame every S "
                                                   "simulated seconds (default 1 s)")
    p.add_argument("--mcap", type=Path, default=None, metavar="FILE",
                   help="with --save-trajectories: also write trial 0 of each algorithm as MCAP "
                        "(FILE; FILE_<algo>.mcap with several algorithms)")
    p.set_defaults(func=run_sim)

    e = subparsers.add_parser("experiment", help="run a scenario file (e.g. experiments/thesis.toml)")
    e.add_argument("file", type=Path, nargs="?", help="experiment file (not with --check)")
    e.add_argument("--out", type=Path, default=None, help="output folder")
    e.add_argument("--profile", default=None, metavar="NAME|FILE",
                   help="parameter profile (default: the file's [experiment] profile, else thesis)")
    e.add_argument("--series", action="append", default=None, metavar="NAME",
                   help="run only the settings of this series (repeat for several)")
    e.add_argument("--check", type=Path, default=None, metavar="DIR",
                   help="re-derive DIR's report from its results.json; exit 1 on any difference")
    e.add_argument("--replot", type=Path, default=None, metavar="DIR",
                   help="redraw DIR's NAS curves, box plots and SRLA - RLA plot from its "
                        "results.json and nas_*.csv (no simulation)")
    e.add_argument("--figure-size", choices=("slide", "column"), default="slide",
                   help="figure size: slide (10 in wide, default) or column (3.5 in, a paper "
                        "column)")
    e.add_argument("--workers", type=_count, default=2, metavar="N",
                   help="local worker processes (default 2)")
    e.add_argument("--dask-scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run the trials on an existing dask.distributed cluster instead of "
                        "local workers")
    e.add_argument("--engine", choices=("numba", "python"), default="numba",
                   help="numba: compiled (default); python: the same code interpreted "
                        "(reference, slow)")
    e.add_argument("--trials", type=_count, default=None, metavar="N",
                   help="override the file's trial count")
    e.add_argument("--duration", type=argtypes.number(float, what="a duration", unit="s", above=0),
                   default=None, metavar="S", help="override the file's run length, s")
    e.add_argument("--max-duration", type=argtypes.number(float, what="a duration", unit="s", above=0),
                   default=None, metavar="S",
                   help="continue settings that are not settled up to this run length, s "
                        "(default: the file's max_duration_s; with --duration: no extension)")
    e.add_argument("--no-progress", action="store_true",
                   help="no progress lines (done/total, time left) on stderr")
    e.set_defaults(func=run_experiment)


# ---------------------------------------------------------------------------- scenario building
def load_toml(path: Path) -> dict:
    try:
        return tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise UsageError(f"config file {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{path} is not valid TOML: {exc}") from None


def _profile(name):
    from kobot.sim.profiles import DEFAULT_PROFILE, load_profile

    try:
        return load_profile(name or DEFAULT_PROFILE)
    except ValueError as exc:
        raise SystemExit(f"kobot: --profile: {exc}") from None


def _pick(sc: dict, where: str, cli, key, default, kind, **bounds):
    """The command line's value, else the file's, else the default; checked, and a bad one
    named by where it came from (--option, or [scenario] key in FILE)."""
    if cli is not None:
        return cli  # argparse checked it already
    if key not in sc:
        return default
    name = f"[scenario] {key} {where}"
    value = sc[key]
    if kind is int and isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            (kind is int and not isinstance(value, int)):
        raise UsageError(f"{name} = {value!r}: expected "
                         f"{'a whole number' if kind is int else 'a number'}")
    try:
        return argtypes.number(kind, what=name, **bounds)(str(value))
    except argparse.ArgumentTypeError as exc:
        raise UsageError(str(exc)) from None


def build_scenario(args, file_cfg: dict | None = None) -> dict:
    """Merge defaults < profile [scenario] < config file < command line into one scenario dict
    (all parameters)."""
    cfg = file_cfg or {}
    profile = _profile(getattr(args, "profile", None) or cfg.get("profile"))
    sc = dict(profile.scenario)
    sc.update(cfg.get("scenario", {}))
    known = {"algos", "arena", "cue_radius_m", "robots", "duration_s", "trials", "seed", "dt_s",
             "nas_period_s"}
    unknown = set(sc) - known
    if unknown:
        raise UsageError(f"unknown [scenario] key(s) {', '.join(sorted(unknown))}; "
                         f"known: {', '.join(sorted(known))}")

    where = f"in {args.config}" if getattr(args, "config", None) else "in the config"

    def pick(cli, option, key, default, kind, **bounds):
        return _pick(sc, where, cli, key, default, kind, **bounds)

    arena = getattr(args, "arena", None)
    if arena is None and "arena" in sc:
        raw = sc["arena"]
        try:
            arena = argtypes.arena("x".join(str(v) for v in raw) if isinstance(raw, list)
                                   else str(raw))
        except argparse.ArgumentTypeError as exc:
            raise UsageError(f"[scenario] arena {where}: {exc}") from None
    arena = arena or THESIS_ARENA_M
    positive = {"above": 0}
    raw_algos = sc.get("algos", ["srla"])
    if not isinstance(raw_algos, list) or not all(isinstance(a, str) for a in raw_algos):
        raise UsageError(f"[scenario] algos {where}: expected a list of names, e.g. "
                         f"[\"srla\", \"beeclust\"]")
    scenario = {
        "algos": list(getattr(args, "algo", None) or raw_algos),
        "arena": [float(arena[0]), float(arena[1])],
        "cue_radius_m": float(pick(args.cue_radius, "--cue-radius", "cue_radius_m", THESIS_CUE_RADIUS_M, float,
                                   **positive)),
        "robots": int(pick(args.robots, "--robots", "robots", 5, int, minimum=1)),
        "duration_s": float(pick(args.duration, "--duration", "duration_s", 500_000.0, float,
                                 **positive)),
        "trials": int(pick(getattr(args, "trials", None), "--trials", "trials", 5, int,
                           minimum=1)),
        "seed": int(pick(args.seed, "--seed", "seed", 1, int, minimum=0)),
        "dt_s": float(pick(getattr(args, "dt", None), "--dt", "dt_s", 0.512, float, **positive)),
        "nas_period_s": float(pick(None, "", "nas_period_s", 10.0, float, **positive)),
    }
    for a in scenario["algos"]:
        if a not in ALGOS:
            raise UsageError(f"unknown algorithm {a!r} (one of {', '.join(ALGOS)})")
    world = dict(cfg.get("world", {}))
    world.update(dict(getattr(args, "world", []) or []))
    scenario["world"] = world
    scenario["behaviour"] = dict(cfg.get("behaviour", {}))
    scenario["profile"] = profile.name
    scenario["profile_path"] = str(profile.path)

    _check_scenario(scenario, args, sc, where)
    return scenario


def _check_scenario(scenario: dict, args, sc: dict, where: str) -> None:
    """The checks across values: the cue fits the arena, the run covers a NAS sample, the step
    is shorter than the sample period; a bad value is named by where it came from."""
    world = scenario["world"]

    def named(cli, option, key):
        from_file = cli is None and key in sc
        return f"[scenario] {key} {where} =" if from_file else option

    w_m, h_m = scenario["arena"]
    centre = None
    if "cue_x_m" in world or "cue_y_m" in world:
        try:
            centre = (float(world.get("cue_x_m", w_m / 2)), float(world.get("cue_y_m", h_m / 2)))
        except (TypeError, ValueError):
            raise UsageError("cue_x_m / cue_y_m of [world] must be numbers (metres)") from None
    argtypes.check_cue_fits(scenario["arena"], scenario["cue_radius_m"], centre_m=centre,
                            option=named(args.cue_radius, "--cue-radius", "cue_radius_m"))
    argtypes.check_duration_covers_sample(
        scenario["duration_s"], scenario["nas_period_s"],
        option=named(args.duration, "--duration", "duration_s"))
    if not scenario["dt_s"] < scenario["nas_period_s"]:
        raise UsageError(f"{named(getattr(args, 'dt', None), '--dt', 'dt_s')} "
                         f"{scenario['dt_s']:g}: the step must be shorter than the NAS sample "
                         f"period ({scenario['nas_period_s']:g} s)")


def _jsonable(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if dataclasses.is_dataclass(obj):
        return _jsonable(dataclasses.asdict(obj))
    return obj


# ---------------------------------------------------------------------------- kobot sim
def _trajectory_folder(args):
    """--save-trajectories (made if missing) or None; --mcap needs it and the viz extra."""
    save = getattr(args, "save_trajectories", None)
    if getattr(args, "mcap", None) is not None and save is None:
        raise UsageError("--mcap needs --save-trajectories DIR (the trial it writes is saved there)")
    if save is not None:
        if args.mcap is not None:
            from kobot.cli.mcap_export import require_viz

            try:
                require_viz()
            except ValueError as exc:
                raise UsageError(str(exc)) from None
        try:
            save.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UsageError(f"--save-trajectories {save}: cannot create it ({exc.strerror})") from None
    return save


def _result_row(b) -> dict:
    """One algorithm's row of `kobot sim`'s results."""
    import numpy as np

    from kobot.sim.metrics import nas_final, summarise

    row = {"algo": b.setup.algo}
    row.update(summarise(b.nas, b.sample_times_s))
    # mean NAS over the whole run and over its last half, per trial and their medians over
    # trials (beside nas_final_*, the last 10 %)
    whole = np.asarray(b.nas).mean(axis=1)
    last_half = nas_final(b.nas, 0.5)
    row["nas_mean_median"] = float(np.median(whole))
    row["nas_last_half_median"] = float(np.median(last_half))
    row["nas_mean_per_trial"] = [float(v) for v in whole]
    row["nas_last_half_per_trial"] = [float(v) for v in last_half]
    return row


def _print_results(args, scenario, out, results, robot_steps, wall) -> None:
    if args.json:
        print(json.dumps({**out, "version": kobot_version()}))
    else:
        w, h = scenario["arena"]
        print(f"{w:g} x {h:g} m arena, cue radius {scenario['cue_radius_m']:g} m, "
              f"{scenario['robots']} robots, {scenario['duration_s']:g} s x {scenario['trials']} "
              f"trials, seed {scenario['seed']}")
        print(f"{'algo':10s} {'NAS final median':>17s} {'Q1':>7s} {'Q3':>7s} {'steady state':>14s}"
              f" {'whole-run mean':>15s} {'last-half mean':>15s}")
        for r in results:
            ss = "-" if r["steady_state_s"] is None else f"{r['steady_state_s']:.0f} s"
            print(f"{r['algo']:10s} {r['nas_final_median']:17.3f} {r['nas_final_q1']:7.3f} "
                  f"{r['nas_final_q3']:7.3f} {ss:>14s} {r['nas_mean_median']:15.3f} "
                  f"{r['nas_last_half_median']:15.3f}")
        print(f"{robot_steps:,} robot-steps in {wall:.1f} s: {robot_steps / wall:,.0f} robot-steps/s")


def run_sim(args) -> int:

    from kobot.sim.runner import run_settings

    file_cfg = load_toml(args.config) if args.config else None
    scenario = build_scenario(args, file_cfg)
    if scenario["trials"] < 1 or scenario["robots"] < 1:
        raise UsageError("--trials and --robots must be at least 1")
    try:
        setups, world, bp = make_setups(scenario, args)
    except ScenarioError as exc:
        raise UsageError(str(exc)) from None
    save = _trajectory_folder(args)
    t0 = time.perf_counter()
    try:
        if save is not None:
            from kobot.sim.engine import simulate

            every = max(1, round(args.trace_every / scenario["dt_s"]))
            batches = [simulate(su, scenario["trials"], scenario["seed"], engine=args.engine,
                                trace_every_steps=every) for su in setups]
        else:
            batches = run_settings(setups, scenario["trials"], scenario["seed"],
                                   engine=args.engine, workers=args.workers,
                                   dask_scheduler=args.dask_scheduler,
                                   progress=not args.no_progress, label="kobot sim")
    except ValueError as exc:  # a scenario the engine cannot set up (e.g. too many robots)
        raise UsageError(str(exc)) from None
    except RuntimeError as exc:
        print(f"kobot sim: {exc}", file=sys.stderr)
        return 1
    wall = time.perf_counter() - t0
    results = [_result_row(b) for b in batches]
    if save is not None:
        _save_trajectories(save, scenario, world, batches, every, args.mcap)
    robot_steps = sum(b.robot_steps for b in batches)
    full = dict(scenario, engine=args.engine, workers=args.workers,
                dask_scheduler=args.dask_scheduler, world=world, behaviour=bp)
    out = {"scenario": _jsonable(full), "results": results, "robot_steps": robot_steps,
           "wall_s": round(wall, 3), "robot_steps_per_s": round(robot_steps / wall, 1)}
    _print_results(args, scenario, out, results, robot_steps, wall)
    return 0


def _save_trajectories(folder: Path, scenario: dict, world, batches, every_steps: int,
                       mcap: Path | None) -> None:
    """trajectories.json and one <algo>_trial<k>.npz per trial (kobot.cli.recording reads them)."""
    import numpy as np

    from kobot.world.truthlog import arena_of

    files: dict[str, list[str]] = {}
    for b in batches:
        names = []
        t = b.trace_t_s
        for k, trial in enumerate(b.trials):
            name = f"{b.setup.algo}_trial{int(trial)}.npz"
            np.savez_compressed(folder / name, t_s=t, x_m=b.trace[k, :, 0], y_m=b.trace[k, :, 1],
                                theta_rad=b.trace[k, :, 2],
                                mode=b.trace_state[k, :, 0].astype(np.int8),
                                q_updates=b.trace_state[k, :, 1].astype(np.int32),
                                nas_t_s=b.sample_times_s, nas=b.nas[k])
            names.append(name)
        files[b.setup.algo] = names
    meta = {"scenario": _jsonable(dict(scenario)), "arena": arena_of(world),
            "trace_every_s": every_steps * scenario["dt_s"], "files": files,
            "arrays": "t_s (frames), x_m/y_m/theta_rad/mode/q_updates (frames, robots), "
                      "nas_t_s/nas (samples); mode: 0 walk, 1 wait, 2 turn, 3 goto"}
    (folder / "trajectories.json").write_text(json.dumps(meta, indent=1) + "\n")
    print(f"kobot sim: trajectories of {sum(len(v) for v in files.values())} trials in {folder}",
          file=sys.stderr)
    if mcap is not None:
        from kobot.cli.mcap_export import write_mcap
        from kobot.cli.recording import load_recording

        for algo in files:
            path = mcap if len(files) == 1 else mcap.with_name(f"{mcap.stem}_{algo}{mcap.suffix}")
            write_mcap(load_recording(folder, algo=algo, trial=0), path)
            print(f"kobot sim: {algo} trial 0 -> {path}", file=sys.stderr)


# ---------------------------------------------------------------------------- kobot experiment
def run_experiment(args) -> int:
    from kobot.sim.experiment import check_dir, load_experiment, run_file

    if args.replot is not None:
        from kobot.sim.plots import rerender

        try:
            written = rerender(args.replot, size=args.figure_size,
                               out=args.out if args.out is not None else None)
        except ValueError as exc:
            print(f"kobot experiment --replot: {exc}", file=sys.stderr)
            return 2
        print(f"kobot experiment --replot: wrote {', '.join(str(p) for p in written)}")
        return 0
    if args.check is not None:
        try:
            problems = check_dir(args.check)
        except ValueError as exc:
            print(f"kobot experiment --check: {exc}", file=sys.stderr)
            return 2
        for p in problems:
            print(f"kobot experiment --check {args.check}: {p}", file=sys.stderr)
        if not problems:
            print(f"kobot experiment --check {args.check}: report and statistics re-derived, identical")
        return 1 if problems else 0
    if args.file is None or args.out is None:
        print("kobot experiment: give FILE and --out DIR (or --check DIR)", file=sys.stderr)
        return 2
    try:
        exp = load_experiment(args.file)
        duration_s = exp.duration_s if args.duration is None else args.duration
        option = "--duration" if args.duration is not None else f"duration_s in {args.file}"
        argtypes.check_duration_covers_sample(duration_s, exp.nas_period_s, option=option)
        if args.max_duration is not None and args.max_duration < duration_s:
            raise ValueError(f"--max-duration {args.max_duration:g} is shorter than the run length "
                             f"({duration_s:g} s): give at least {duration_s:g}")
        for setting in exp.settings:
            argtypes.check_cue_fits(setting.arena, setting.cue_radius_m,
                                    option=f"setting {setting.name!r} in {args.file}: "
                                           f"cue_radius_m =")
        run_file(args.file, args.out, workers=args.workers, dask_scheduler=args.dask_scheduler,
                 engine=args.engine, trials=args.trials, duration_s=args.duration,
                 progress=not args.no_progress, profile=args.profile, series=args.series,
                 max_duration_s=args.max_duration, figure_size=args.figure_size)
    except ValueError as exc:  # the file or an override is wrong
        print(f"kobot experiment: {exc}", file=sys.stderr)
        return argtypes.EXIT_USAGE
    except RuntimeError as exc:
        print(f"kobot experiment: {exc}", file=sys.stderr)
        return 1
    return 0
