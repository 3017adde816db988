"""`kobot run --emulate`: N controllers against N emulated robots in one world, in virtual time."""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

from kobot.cli import argtypes
from kobot.cli.argtypes import UsageError
from kobot.cli.run_common import (
    EXIT_BOARD_FAILURE,
    error,
    install_stop_signals,
    log,
    restore_signals,
    robot_behaviour_params,
)
from kobot.controller.runlog import kobot_version


def _emulated_config(args) -> None:
    """`kobot run --emulate --config F`: F's files.state places the emulated robots' learning
    state (beside it: robot-N-state.json), its persistence.save_every_updates their saves and
    its swarm.sharing how SRLA's tables travel, unless --state-dir / --save-every / --sharing
    say otherwise; said in one line. UsageError for a bad F."""
    from kobot.controller.config import ConfigError, load_config

    if args.config is None:
        if args.save_every is None:
            args.save_every = 10
        return
    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    if args.state_dir is None and cfg.state_path is not None:
        args.state_dir = str(Path(cfg.state_path).parent)
        log.info("learning state of the emulated robots in %s (robot-N-state.json): beside "
                 "files.state of %s", args.state_dir, args.config)
    if args.save_every is None:
        args.save_every = cfg.save_every_updates
    if getattr(args, "sharing", None) is None:
        args.sharing = cfg.sharing          # swarm.sharing, as on a robot (--sharing overrides)


def _emulated_inputs(args, duration_s: float):
    """(world, params, faults) of an emulated run from its command line; UsageError (or
    ValueError, OSError) naming the option that is wrong."""
    from kobot.emulator.emulated_run import DEFAULT_NAS_PERIOD_S
    from kobot.emulator.swarm import emulator_world_config

    argtypes.check_cue_fits(args.arena, args.cue_radius)
    argtypes.check_duration_covers_sample(duration_s, DEFAULT_NAS_PERIOD_S)
    if args.period_s > DEFAULT_NAS_PERIOD_S:
        raise UsageError(f"--period-s {args.period_s:g}: longer than the NAS sample period "
                         f"({DEFAULT_NAS_PERIOD_S:g} s) of an emulated run; give at most "
                         f"{DEFAULT_NAS_PERIOD_S:g} s (default 0.1 s: 10 Hz)")
    _emulated_config(args)
    for option, folder in (("--state-dir", args.state_dir), ("--log-dir", args.log_dir)):
        if folder:
            argtypes.check_writable_dir(folder, option)
    # the emulated robots see the emulated arena: no frames, no printed markers
    for option, value in (("--camera", args.camera), ("--marker-length-m", args.marker_length_m)):
        if value is not None:
            raise UsageError(f"{option}: the emulated robots' camera reports the emulated "
                             f"arena's markers directly (no frames); drop {option} with "
                             "--emulate (--camera-range-m and --landmark-ids apply)")
    overrides = {}
    if args.camera_range_m is not None:  # the emulated camera's range
        overrides["camera_range_m"] = args.camera_range_m
    world = emulator_world_config(args.arena[0], args.arena[1], args.cue_radius, **overrides)
    if args.landmark_ids is not None:  # the IDs printed on the emulated arena's markers
        world = emulator_world_config(args.arena[0], args.arena[1], args.cue_radius,
                                      landmark_ids=_emulated_landmark_ids(
                                          args.landmark_ids, world.n_landmarks), **overrides)
    params = robot_behaviour_params(args, world.n_landmarks)
    faults = None
    if args.faults:
        from kobot.emulator.faults import FaultConfig

        if not Path(args.faults).is_file():
            raise UsageError(f"--faults {args.faults}: no such file; give a TOML file with a "
                             f"[faults] table (docs/emulator.md)")
        faults = FaultConfig.from_toml(args.faults)
    return world, params, faults


def _progress_printer(args, duration_s: float):
    """on_sample for run_emulated: one line per NAS sample with the time left (none with
    --json)."""
    started = time.monotonic()

    def on_sample(t: float, nas: float) -> None:
        if not args.json:
            # the time left at the pace so far (virtual seconds run per wall second)
            elapsed = time.monotonic() - started
            left = elapsed * (duration_s - t) / t if t > 0 else float("nan")
            eta = ("done" if t >= duration_s else f"~{left:.0f} s left" if left < 120
                   else f"~{left / 60:.0f} min left")
            print(f"t = {t:8.1f} s  NAS = {nas:.3f}  ({eta})", flush=True)

    return on_sample


def _print_emulated_result(args, result) -> None:
    """The run's summary (one JSON object with --json), and each robot that gave up or could
    not save its learning state."""
    if args.json:
        print(json.dumps({**result.as_dict(), "version": kobot_version()}))
    else:
        totals = result.totals()
        print(f"{args.algo}, {args.robots} robots, {result.duration_s:g} s virtual in "
              f"{result.wall_s:.1f} s ({result.cpu_s:.1f} s CPU): mean NAS over the last 10 % "
              f"= {result.nas_final:.3f}; cycles {totals['cycles_ok']} ok, "
              f"{totals['cycles_failed']} failed {totals['failures'] or ''}".rstrip())
    for robot_id, message in result.failed_robots.items():
        print(f"kobot: robot {robot_id} gave up: {message}", file=sys.stderr)
    for robot_id in result.unsaved_robots:
        print(f"kobot: robot {robot_id}: the learning state could not be saved in "
              f"{args.state_dir}", file=sys.stderr)


def run_emulate(args) -> int:
    from kobot.controller.persistence import StateMismatchError
    from kobot.controller.robot import PersistentBoardFailure
    from kobot.emulator.emulated_run import run_emulated
    from kobot.emulator.loopback import LoopbackDeliveryError
    from kobot.emulator.stm32.swarm_workers import ElfWorkerError
    from kobot.protocol.client import BoardError

    duration_s = 600.0 if args.duration is None else args.duration
    if getattr(args, "elf_workers", None) is not None and args.boards != "elf":
        return error("--elf-workers: the worker processes run flashed images; add --boards elf "
                     "or drop --elf-workers")
    try:
        world, params, faults = _emulated_inputs(args, duration_s)
    except (ValueError, OSError) as exc:
        return error(str(exc))
    stop = threading.Event()
    previous = install_stop_signals(stop)

    on_sample = _progress_printer(args, duration_s)
    try:
        result = run_emulated(args.algo, args.robots, world=world, params=params,
                              duration_s=duration_s, seed=args.seed, period_s=args.period_s,
                              state_dir=args.state_dir, save_every_updates=args.save_every,
                              log_dir=args.log_dir, faults=faults,
                              max_failed_cycles=args.max_failed_cycles, on_sample=on_sample,
                              stop_event=stop, link_grace_s=args.link_grace_s,
                              sharing=args.sharing or "wifi",
                              **({} if args.boards == "core" else
                                 {"boards": args.boards, "elf_workers": args.elf_workers}))
    except (ValueError, StateMismatchError, ImportError) as exc:
        return error(str(exc))
    except (PersistentBoardFailure, BoardError) as exc:
        return error(str(exc), EXIT_BOARD_FAILURE)
    except LoopbackDeliveryError as exc:   # the machine lost or held a datagram: no result
        return error(str(exc), 1)
    except ElfWorkerError as exc:          # an image worker died or its boards failed
        return error(str(exc), 1)
    finally:
        restore_signals(previous)
    _print_emulated_result(args, result)
    return EXIT_BOARD_FAILURE if result.failed_robots or result.unsaved_robots else 0


def _emulated_landmark_ids(ids: tuple[int, ...], n_landmarks: int) -> tuple[int, ...]:
    """--landmark-ids for an emulated run: one distinct, non-negative ArUco ID per landmark of
    the emulated arena, in landmark order (the markers carry them, the controllers look for
    them)."""
    text = ",".join(str(i) for i in ids)
    if len(ids) != n_landmarks or len(set(ids)) != len(ids) or min(ids, default=-1) < 0:
        raise UsageError(f"--landmark-ids {text or '(empty)'}: the emulated arena has "
                         f"{n_landmarks} landmarks; give {n_landmarks} distinct ArUco IDs >= 0 in "
                         f"landmark order, or leave it out for 0..{n_landmarks - 1}")
    return tuple(ids)
