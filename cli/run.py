"""`kobot run` (the controller, on a robot or against the emulator) and `kobot calibrate floor`.

    kobot run --algo {beeclust,lba,rla,srla} [--robot-id N] [--config FILE] [--bus 1 | --serial PORT]
              [--seed S] [--log FILE] [behaviour options]
    kobot run --emulate --robots N --algo ... --arena WxH --cue-radius R --duration S --seed S
              [--json] [--state-dir DIR] [--log-dir DIR] [behaviour options]
    kobot calibrate floor [--config FILE] [--bus 1 | --serial PORT] [--yes]
                          [--black-counts A,B,C,D --white-counts A,B,C,D]

Exit status of `kobot run`: 0 after SIGINT/SIGTERM or the end of --duration (motors stopped,
state saved), 2 for a bad command line or config, 3 when the boards cannot be reached, failed
for --max-failed-cycles cycles in a row, or the link to them stayed lost for --link-grace-s
seconds, or the learning state could not be saved at exit (the message says what to check; under
--emulate: when any robot gave up or could not save, after the others ran to the end).

On the way, nothing ends the run but those: a failed cycle (board error, a command the board did
not take, a board reset being re-configured, a lost link being reopened) is counted by cause; a
failing save is logged and retried with the learning kept in memory. `--json` prints the counts
(cycles_ok, cycles_failed, failures by cause) at the end, on a robot and with --emulate; the
Q-table link's receive counters (accepted, dropped by reason, kernel drops) are logged at exit.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
import time
from pathlib import Path

from kobot.cli import argtypes
from kobot.cli.argtypes import HardwareError, UsageError
from kobot.cli.links import add_board_link_arguments
from kobot.controller.behaviours.algorithms import ALGO_NAMES, algorithm
from kobot.controller.runlog import kobot_version
from kobot.protocol.generated.robot import (
    LANDMARK_DETECTION_RANGE_M,
    LANDMARK_MARKER_LENGTH_M,
    MAX_ROBOT_ID,
)
from kobot.world.scenes import LAB_ARENA_M, LAB_CUE_RADIUS_M, arena_text

EXIT_USAGE = 2
EXIT_BOARD_FAILURE = 3
#: the RnB board sends the robot's ID as one byte, 255 meaning "none" (protocol/rnb.toml robot_id)
RNB_MAX_ROBOT_ID = MAX_ROBOT_ID  # protocol/robot.toml: the RnB sends one byte, 255 = none

log = logging.getLogger("kobot.run")


# ---------------------------------------------------------------------- argument types
_arena = argtypes.arena



def _positive(kind, what="a number", unit=""):
    return argtypes.number(kind, what=what, unit=unit, above=0)


def _counts4(text: str) -> tuple[int, int, int, int]:
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4 or not all(0 <= v <= 4095 for v in values):
        raise argparse.ArgumentTypeError(
            f"expected four raw ADC counts 0..4095 separated by commas (one per floor sensor: "
            f"front-left, front-right, rear-left, rear-right), got {text!r}")
    return values


def _camera(text: str):
    from kobot.controller.camera import parse_camera_spec

    try:
        return parse_camera_spec(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _int_list(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None


def register(subparsers) -> None:
    from kobot.controller.behaviours import params as bparams

    p = subparsers.add_parser(
        "run", help="run a swarm behaviour on a robot, or N robots against the emulator",
        description="Run the control loop (10 Hz: read the boards, odometry, camera, behaviour, "
                    "command) on this robot, or with --emulate run N such controllers against "
                    "N emulated robots in one world in virtual time and print NAS over time.")
    p.add_argument("--algo", required=True, choices=ALGO_NAMES, help="the swarm behaviour")
    p.add_argument("--robot-id", type=argtypes.number(int, what="a robot ID", minimum=0,
                                                      maximum=RNB_MAX_ROBOT_ID),
                   default=None, metavar="N",
                   help="this robot's ID (default: robot_id from the config; must agree with it)")
    add_board_link_arguments(p)
    p.add_argument("--seed", type=argtypes.seed, default=0,
                   help="seed of the behaviour's random draws (combined with the robot ID)")
    p.add_argument("--log", metavar="FILE", help="write one JSON line per control cycle here")
    p.add_argument("--log-mcap", metavar="FILE", default=None,
                   help="when the run ends, also write its log as MCAP for Foxglove (needs --log, "
                        "or --log-dir with --emulate; the viz extra; docs/foxglove/)")
    p.add_argument("--sharing", choices=("wifi", "ir"), default=None,
                   help="SRLA: swap Q-tables over Wi-Fi (UDP, the default) or over the RnB "
                        "board's infrared link (default: the config's swarm.sharing)")
    p.add_argument("--period-s", type=_positive(float, "a period", "s"), default=0.1, metavar="S",
                   help="control period in seconds (default 0.1: 10 Hz)")
    p.add_argument("--max-failed-cycles", type=_positive(int, "a number of cycles"), default=30,
                   metavar="K",
                   help="stop the robot and exit after K failed cycles in a row (default 30)")
    p.add_argument("--link-grace-s", type=_positive(float, "a grace time", "s"), default=5.0,
                   metavar="SECONDS",
                   help="a lost link to the boards is reopened with back-off; exit 3 when it is "
                        "still lost after this long (default 5 s)")
    p.add_argument("--duration", type=_positive(float, "a duration", "s"), default=None,
                   metavar="SECONDS",
                   help="stop after this long (emulated: virtual seconds, default 600)")
    sup = p.add_argument_group("supervision (kobot swarm, docs/swarm.md)")
    sup.add_argument("--wait-for-start", action="store_true",
                     help="hold still after start-up until `kobot swarm start`")
    sup.add_argument("--supervision-bind-port", default=None, metavar="PORT",
                     type=argtypes.number(int, what="a UDP port", minimum=0, maximum=65535),
                     help="UDP port this robot takes commands on (default: the config's "
                          "swarm.supervision_port; 0 = any free port, for several robots on one "
                          "machine)")
    cam = p.add_argument_group("camera (LBA, RLA, SRLA on a robot)")
    cam.add_argument("--camera", type=_camera, default=None, metavar="SPEC",
                     help="where frames come from: picamera2[:N] (the Pi camera), opencv:N or "
                          "opencv:/dev/videoN (V4L2), file:PATH (a video or an image folder, "
                          "for replays), or auto (default: picamera2 when it is installed, "
                          "else opencv:0); not with --emulate, whose robots see the emulated "
                          "arena")
    cam.add_argument("--marker-length-m", type=_positive(float, "a length", "m"), default=None,
                     metavar="M",
                     help=f"printed side of the landmarks' ArUco markers, m (default "
                          f"{LANDMARK_MARKER_LENGTH_M:g}, the lab's); not with --emulate, whose "
                          "camera sees no image")
    cam.add_argument("--landmark-ids", type=_int_list, default=None, metavar="ID,ID,...",
                     help="ArUco IDs of the landmarks, in landmark order (default 0..n-1); "
                          "with --emulate, the IDs the emulated arena's markers carry (6)")
    cam.add_argument("--camera-range-m", type=_positive(float, "a distance", "m"), default=None,
                     metavar="M",
                     help=f"markers farther than this are ignored (default "
                          f"{LANDMARK_DETECTION_RANGE_M:g}, the lab's); with --emulate, the "
                          "emulated camera's range")
    emu = p.add_argument_group("emulation (--emulate)")
    emu.add_argument("--emulate", action="store_true",
                     help="run N controllers against N emulated robots in virtual time")
    emu.add_argument("--robots", type=_positive(int, "a number of robots"), default=4, metavar="N",
                     help="number of emulated robots (default 4)")
    emu.add_argument("--arena", type=_arena, default=LAB_ARENA_M, metavar="WxH",
                     help=f"arena width x height in metres (default {arena_text(LAB_ARENA_M)})")
    emu.add_argument("--cue-radius", type=_positive(float, "a radius", "m"),
                     default=LAB_CUE_RADIUS_M, metavar="R",
                     help=f"cue radius in metres (default {LAB_CUE_RADIUS_M:g})")
    emu.add_argument("--json", action="store_true",
                     help="print one JSON object at the end: cycles_ok, cycles_failed, failures "
                          "by cause (and with --emulate algo, robots, duration_s, nas, nas_final)")
    emu.add_argument("--state-dir", metavar="DIR",
                     help="keep each emulated robot's learning state in DIR (robot-N-state.json; "
                          "default: beside the --config's files.state, if given, else none)")
    emu.add_argument("--log-dir", metavar="DIR", help="one JSON-lines cycle log per robot in DIR")
    emu.add_argument("--save-every", type=_positive(int, "a number of updates"), default=None,
                     metavar="N",
                     help="save the learning state every N updates (default: the --config's "
                          "persistence.save_every_updates, else 10)")
    emu.add_argument("--faults", metavar="FILE", help="emulator fault rates (TOML, [faults])")
    emu.add_argument("--boards", choices=("core", "elf"), default="core",
                     help="core: the boards' firmware cores; elf: the flashed images on "
                          "emulated STM32F103s (needs the elf extra and the firmware builds)")
    bparams.add_arguments(p, bparams.BehaviourParams.for_robot(), "the robot's")
    # config None: not given (with --emulate a given config's files.state is used, run() says)
    p.set_defaults(func=run, config=None)

    c = subparsers.add_parser("calibrate", help="calibrate the robot's sensors")
    csub = c.add_subparsers(dest="calibrate_what", metavar="WHAT")
    csub.required = True
    f = csub.add_parser(
        "floor", help="floor sensors: black and white references",
        description="Average each floor sensor's raw ADC reading over black and over white, "
                    "write floor_black/floor_white to the LLC board (CRC-checked, read back) "
                    "and keep a copy in the config's files.floor_calibration.")
    add_board_link_arguments(f)
    f.add_argument("--seconds", type=_positive(float, "a duration", "s"), default=1.0, metavar="S",
                   help="how long to average each reading (default 1.0)")
    f.add_argument("--yes", action="store_true",
                   help="do not wait for Enter before each measurement")
    f.add_argument("--black-counts", type=_counts4, metavar="A,B,C,D",
                   help="write these black references instead of measuring them")
    f.add_argument("--white-counts", type=_counts4, metavar="A,B,C,D",
                   help="write these white references instead of measuring them")
    f.add_argument("--output", metavar="FILE",
                   help="where to keep the copy (default: files.floor_calibration of the config)")
    f.set_defaults(func=run_calibrate_floor)


# ---------------------------------------------------------------------- helpers
def _error(message: str, code: int = EXIT_USAGE) -> int:
    print(f"kobot run: {message}", file=sys.stderr)
    return code


def _install_stop_signals(stop: threading.Event) -> dict:
    def on_signal(signum, frame) -> None:
        stop.set()

    return {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}


def _restore_signals(previous: dict) -> None:
    for s, handler in previous.items():
        signal.signal(s, handler)


def _open_transport(args):
    from kobot.cli.links import open_transport

    return open_transport(args)


def _behaviour_params(args, n_landmarks: int):
    from kobot.controller.behaviours.params import BehaviourParams, from_args

    params = from_args(args, BehaviourParams.for_robot(n_landmarks=n_landmarks))
    params.validate_for_robot()   # a Kobot-T's (or its emulation's) top speed and turn rate
    return params


# ---------------------------------------------------------------------- kobot run
def run(args) -> int:
    from kobot.controller.config import DEFAULT_CONFIG_PATH

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    _check_log_mcap(args)
    if args.emulate:
        rc, source = run_emulate(args), args.log_dir
    else:
        if args.config is None:
            args.config = str(DEFAULT_CONFIG_PATH)
        rc, source = run_robot(args), args.log
    if rc in (0, EXIT_BOARD_FAILURE) and source:
        return _log_mcap(args, source) or rc
    return rc


def _emulated_config(args) -> None:
    """`kobot run --emulate --config F`: F's files.state places the emulated robots' learning
    state (beside it: robot-N-state.json) and its persistence.save_every_updates their saves,
    unless --state-dir / --save-every say otherwise; said in one line. UsageError for a bad F."""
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


def run_emulate(args) -> int:
    from kobot.controller.persistence import StateMismatchError
    from kobot.controller.robot import PersistentBoardFailure
    from kobot.emulator.emulated_run import DEFAULT_NAS_PERIOD_S, run_emulated
    from kobot.emulator.swarm import emulator_world_config
    from kobot.protocol.client import BoardError

    duration_s = 600.0 if args.duration is None else args.duration
    try:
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
        params = _behaviour_params(args, world.n_landmarks)
        faults = None
        if args.faults:
            from kobot.emulator.faults import FaultConfig

            if not Path(args.faults).is_file():
                raise UsageError(f"--faults {args.faults}: no such file; give a TOML file with a "
                                 f"[faults] table (docs/emulator.md)")
            faults = FaultConfig.from_toml(args.faults)
    except (ValueError, OSError) as exc:
        return _error(str(exc))
    stop = threading.Event()
    previous = _install_stop_signals(stop)

    started = time.monotonic()

    def on_sample(t: float, nas: float) -> None:
        if not args.json:
            # the time left at the pace so far (virtual seconds run per wall second)
            elapsed = time.monotonic() - started
            left = elapsed * (duration_s - t) / t if t > 0 else float("nan")
            eta = ("done" if t >= duration_s else f"~{left:.0f} s left" if left < 120
                   else f"~{left / 60:.0f} min left")
            print(f"t = {t:8.1f} s  NAS = {nas:.3f}  ({eta})", flush=True)

    try:
        result = run_emulated(args.algo, args.robots, world=world, params=params,
                              duration_s=duration_s, seed=args.seed, period_s=args.period_s,
                              state_dir=args.state_dir, save_every_updates=args.save_every,
                              log_dir=args.log_dir, faults=faults,
                              max_failed_cycles=args.max_failed_cycles, on_sample=on_sample,
                              stop_event=stop, link_grace_s=args.link_grace_s,
                              sharing=args.sharing or "wifi",
                              **({} if args.boards == "core" else {"boards": args.boards}))
    except (ValueError, StateMismatchError, ImportError) as exc:
        return _error(str(exc))
    except (PersistentBoardFailure, BoardError) as exc:
        return _error(str(exc), EXIT_BOARD_FAILURE)
    finally:
        _restore_signals(previous)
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


def _floor_file(args, cfg) -> Path | None:
    out = getattr(args, "output", None)
    if out:
        return Path(out)
    return cfg.floor_calibration_path if cfg is not None else None


def _log_mcap(args, source) -> int | None:
    """``--log-mcap``: the run's log (a file, or an emulated run's log dir) as MCAP; an error's
    exit status, or None."""
    if not getattr(args, "log_mcap", None):
        return None
    from kobot.cli.mcap_export import write_mcap
    from kobot.cli.recording import RecordingError, load_log_file, load_recording

    try:
        rec = load_recording(source) if Path(source).is_dir() else load_log_file(source)
        counts = write_mcap(rec, args.log_mcap)
    except (RecordingError, ValueError, OSError) as exc:
        return _error(f"--log-mcap {args.log_mcap}: {exc}")
    print(f"kobot run: {sum(counts.values())} messages -> {args.log_mcap}", file=sys.stderr)
    return None


def _check_log_mcap(args) -> None:
    if getattr(args, "log_mcap", None):
        need = args.log_dir if args.emulate else args.log
        if not need:
            raise UsageError(f"--log-mcap needs {'--log-dir DIR' if args.emulate else '--log FILE'}"
                             " (the MCAP is written from that log when the run ends)")
        from kobot.cli.mcap_export import require_viz

        try:
            require_viz()
        except ValueError as exc:
            raise UsageError(str(exc).replace("--mcap", "--log-mcap")) from None


def run_robot(args) -> int:
    from kobot.controller.behaviours.dispatch import algo_code, uses_q_table
    from kobot.controller.config import ConfigError, load_config
    from kobot.controller.irshare import SHARE_WINDOW_S, ir_link
    from kobot.controller.odometry import Odometry, OdometryCalibration
    from kobot.controller.persistence import StateMismatchError, StateStore, StateUnusableError
    from kobot.controller.robot import (
        NoCamera,
        PersistentBoardFailure,
        RobotController,
        learning_layout,
    )
    from kobot.controller.sdnotify import Notifier
    from kobot.protocol.client import BoardError, LlcClient, RnbClient

    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        return _error(str(exc))
    robot_id = cfg.robot_id if args.robot_id is None else args.robot_id
    if not 0 <= cfg.robot_id <= RNB_MAX_ROBOT_ID:
        return _error(f"robot_id = {cfg.robot_id} in {args.config}: the RnB board sends IDs "
                      f"0..{RNB_MAX_ROBOT_ID} in one byte (255 means none); choose one of those")
    if robot_id != cfg.robot_id:
        return _error(f"--robot-id {robot_id} disagrees with robot_id = {cfg.robot_id} in "
                      f"{args.config}; fix one of them (the ID must be the one the robot's RnB "
                      f"board sends)")
    try:
        cal = (OdometryCalibration.load(cfg.odometry_calibration_path)
               if cfg.odometry_calibration_path else OdometryCalibration())
        params = _behaviour_params(args, len(args.landmark_ids) if args.landmark_ids else 6)
    except ValueError as exc:
        return _error(str(exc))
    base_params = params
    params, overrides = _restore_set_params(cfg, params)
    code = algo_code(args.algo)
    shape = params.new_q_table().shape if uses_q_table(code) else (1, 1)
    store = None
    spec = algorithm(args.algo)
    try:
        if args.log:
            argtypes.check_writable_file(args.log, "--log")
        if spec.keeps_state and cfg.state_path is not None:
            # checked now, before the robot moves: a state file that cannot be written would
            # otherwise only show at the first save, after the learning it was meant to keep
            argtypes.check_writable_file(cfg.state_path, f"files.state in {args.config}")
    except UsageError as exc:
        return _error(str(exc))
    if spec.keeps_state:
        if cfg.state_path is None:
            log.warning("files.state is not set in %s: what this robot learns is lost at exit",
                        args.config)
        else:
            store = StateStore(cfg.state_path, shape, layout=learning_layout(args.algo, params),
                               save_every_updates=cfg.save_every_updates, key=cfg.swarm_key)
            try:
                aside = store.check_file()
            except StateUnusableError as exc:
                return _error(str(exc))
            if aside is not None:   # before anything moves: the user hears it, not a log line
                return _error(f"the learning state {cfg.state_path} is unusable "
                              f"({store.corrupt_reason}); moved it to {aside}. Run again to "
                              "start with an empty Q-table, or put a good state file back")
    try:
        robot_lock = _lock_robot(args, robot_id)
    except UsageError as exc:
        return _error(str(exc))
    camera = NoCamera()
    link = None
    log_file = None
    transport = None
    supervisor = None
    stop = threading.Event()
    previous = _install_stop_signals(stop)
    try:
        if spec.needs_landmarks:
            camera = _open_camera(args, cfg, params)
        sharing = args.sharing or cfg.sharing
        if spec.shares and sharing == "wifi":
            link = _open_link(cfg, shape)
        if args.log:
            log_file = open(args.log, "a", encoding="utf-8")  # noqa: SIM115 - closed below
        try:
            transport = _open_transport(args)
        except OSError as exc:  # pyserial's SerialException too (an OSError without errno)
            where = args.serial or f"/dev/i2c-{args.bus}"
            return _error(f"cannot open the link to the boards ({where}): {exc}. Check the "
                          "device / URL (--serial, --bus) and its permissions",
                          EXIT_BOARD_FAILURE)
        llc, rnb = LlcClient(transport), RnbClient(transport)
        if spec.shares and sharing == "ir":
            link = ir_link(rnb, robot_id, cfg.swarm_key, shape)
        controller = RobotController(
            llc, rnb, algo=args.algo, robot_id=robot_id, params=params, seed=args.seed,
            share_window_s=SHARE_WINDOW_S[sharing],
            camera=camera, landmark_ids=args.landmark_ids, odometry=Odometry(cal), link=link,
            store=store, log_file=log_file, period_s=args.period_s,
            max_failed_cycles=args.max_failed_cycles, link_grace_s=args.link_grace_s)
        try:
            controller.start()
            _check_rnb_id(rnb, robot_id, args.algo)
            _restore_floor_calibration(llc, cfg.floor_calibration_path)
            controller.remember_board_setup()  # what a reset board gets back
        except (BoardError, OSError) as exc:
            return _error(f"cannot start: {exc}", EXIT_BOARD_FAILURE)
        except (StateMismatchError, StateUnusableError) as exc:
            return _error(str(exc))
        if overrides:
            controller.log_event("params_restored", params=overrides)
        failure = None
        try:
            supervisor = _open_supervision(args, cfg, controller, llc, rnb,
                                           base_params=base_params, overrides=overrides)
        except OSError as exc:
            return _error(f"supervision: {exc.strerror or exc}")
        log.info("robot %d running %s at %.3g Hz%s", robot_id, args.algo, 1.0 / args.period_s,
                 "; waiting for `kobot swarm start`" if args.wait_for_start else "")
        # systemd (Type=notify, WatchdogSec): up now, and alive as long as the loop cycles
        notifier = Notifier()
        notifier.ready(f"robot {robot_id} running {args.algo}")
        try:
            controller.run(stop, duration_s=args.duration, supervisor=supervisor,
                           watchdog=notifier.watchdog)
        except PersistentBoardFailure as exc:
            failure = exc
        notifier.stopping()
        notifier.close()
        saved = controller.shutdown()
        _report(controller, link, args)
        if failure is not None:
            return _error(str(failure), EXIT_BOARD_FAILURE)
        if not saved:
            return _error(f"the learning state could not be saved to {cfg.state_path}; free "
                          "space there or set files.state to a writable place",
                          EXIT_BOARD_FAILURE)
        return 0
    except HardwareError as exc:
        return _error(str(exc), EXIT_BOARD_FAILURE)
    except (ValueError, RuntimeError) as exc:
        return _error(str(exc))
    finally:
        _restore_signals(previous)
        for thing in (camera, link, log_file, transport, supervisor, robot_lock):
            close = getattr(thing, "close", None)
            if close is not None:
                close()


def _lock_robot(args, robot_id: int):
    """The exclusive lock on this robot's link (kobot.controller.runlock): a second controller
    on the same boards is refused (UsageError naming the PID that holds it)."""
    from kobot.controller.runlock import LockHeld, RobotLock, link_key

    what = args.serial or f"/dev/i2c-{args.bus}"
    lock = RobotLock(link_key(bus=args.bus, serial=args.serial), robot_id, what)
    try:
        return lock.acquire()
    except LockHeld as exc:
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise UsageError(f"cannot take the lock {lock.path} ({exc.strerror or exc}); set "
                         "KOBOT_RUNTIME_DIR to a writable folder") from None


class _TransportBus:
    """smbus2's two block calls the INA219 driver uses, over any of our transports (a serial
    bridge to the robot's I2C bus carries the INA219 as it carries the boards)."""

    def __init__(self, transport):
        self.transport = transport

    def read_i2c_block_data(self, address: int, register: int, length: int) -> list[int]:
        return list(self.transport.write_read(address, bytes([register]), length))

    def write_i2c_block_data(self, address: int, register: int, data) -> None:
        self.transport.write(address, bytes([register, *data]))


def _battery_monitor(transport):
    """The INA219 on the robot's I2C bus, for the status' battery voltage: on the SMBus itself,
    or through the transport (a serial bridge, an emulator's TCP port); None when the chip does
    not answer (the status then has no battery_v and the views show '-')."""
    from kobot.controller.peripherals import INA219

    bus = getattr(transport, "bus", None)
    if bus is None:
        bus = _TransportBus(transport)
    try:
        monitor = INA219(bus)
        monitor.configure()
        return monitor
    except (OSError, ValueError, TimeoutError, RuntimeError) as exc:
        log.warning("battery monitor: %s; the status goes without battery voltage", exc)
        return None


def _restore_set_params(cfg, params):
    """(params, overrides): the config's ``params`` with what `kobot swarm set` changed before
    a restart applied again (kobot.controller.param_overrides), said in one line; a file that
    cannot be used is named in one warning and the config's values apply."""
    from kobot.controller import param_overrides
    from kobot.controller.supervision import changed_params

    path = param_overrides.overrides_path(cfg.state_path)
    try:
        overrides = param_overrides.load_overrides(path)
        if not overrides:
            return params, {}
        restored = changed_params(params, overrides)
    except (ValueError, KeyError) as exc:
        log.warning("parameters kept from `kobot swarm set` not applied (%s); the config's "
                    "values apply (`kobot swarm set --reset` removes %s)",
                    exc if isinstance(exc, ValueError) else f"{path}: no parameter {exc}", path)
        return params, {}
    log.info("parameters set by `kobot swarm set` applied again from %s: %s", path,
             ", ".join(f"{k}={v}" for k, v in sorted(overrides.items())))
    return restored, overrides


def _open_supervision(args, cfg, controller, llc, rnb, *, base_params=None, overrides=None):
    """The robot's end of `kobot swarm` (docs/swarm.md): statuses out, signed commands in."""
    from kobot.controller import param_overrides
    from kobot.controller.supervision import ControllerSupervision, SupervisionAgent

    identities = {}
    for name, client in (("llc", llc), ("rnb", rnb)):
        try:
            ident = client.identify(check=False)
            identities[name] = {"firmware": ident.fw_version,
                                "layout_hash": f"0x{ident.layout_hash:08X}"}
        except Exception:  # noqa: BLE001 - the status reports what it could read
            identities[name] = {"firmware": None, "layout_hash": None}
    files = {"log": args.log, "state": cfg.state_path, "config": args.config}
    robot = ControllerSupervision(controller, files=files, identities=identities,
                                  battery=_battery_monitor(llc.transport),
                                  base_params=base_params,
                                  params_file=param_overrides.overrides_path(cfg.state_path),
                                  overrides=overrides)
    port = cfg.supervision_port if args.supervision_bind_port is None else args.supervision_bind_port
    return SupervisionAgent(
        controller.robot_id, cfg.swarm_key, robot, port=port,
        status_destinations=[(cfg.broadcast_address, cfg.supervision_port)],
        start_running=not args.wait_for_start,
        on_event=lambda message: log.info("supervisor: %s", message))


def _open_link(cfg, shape):
    """The robot's Q-table link, its sequence numbers from the boot counter kept beside the
    learning state (so a robot whose clock went back is not stale to the others)."""
    from kobot.controller.comms import QTableLink, initial_sequence, next_boot_epoch

    first = None
    if cfg.state_path is not None:
        boot_file = Path(cfg.state_path).with_name(Path(cfg.state_path).name + ".boot")
        try:
            first = initial_sequence(next_boot_epoch(boot_file))
        except OSError as exc:
            log.warning("cannot keep the boot counter in %s (%s): Q-table sequence numbers "
                        "follow the clock", boot_file, exc.strerror or exc)
    else:
        log.warning("files.state is not set: Q-table sequence numbers follow the clock (a "
                    "robot whose clock goes back is ignored by the others for up to 30 s)")
    return QTableLink.from_config(cfg, shape, initial_sequence=first)


def _report(controller, link, args) -> None:
    """The run's counts: logged, and printed as one JSON object with --json."""
    s = controller.stats
    log.info("stopped: %d cycles, %d ok, %d failed %s, %d Q updates, %d saves (%d failed), "
             "board resets %s, reconnects %d", s.cycles, s.cycles_ok, s.failed_cycles,
             {k: v for k, v in s.failures.items() if v}, s.q_updates, s.saves, s.save_failures,
             s.board_resets, s.reconnects)
    summary = {"robot_id": controller.robot_id, "algo": args.algo, **s.summary()}
    if link is not None and hasattr(link, "ir_summary"):
        summary.update(link.ir_summary())
        log.info("IR link: %s", link.ir_summary())
    elif link is not None:
        udp = link.stats.as_dict()
        udp["sent"] = link.send_stats.sent
        udp["send_errors"] = link.send_stats.errors
        log.info("Q-table link: %d accepted, dropped %s, %d kernel drops, %d sent, %d send "
                 "errors", udp["accepted"], udp["dropped"], udp["kernel_drops"], udp["sent"],
                 udp["send_errors"])
        summary["udp"] = udp
    if args.json:
        print(json.dumps({**summary, "version": kobot_version()}), flush=True)


def _open_camera(args, cfg, params):
    from kobot.controller.camera import (
        ArucoCamera,
        CameraError,
        CameraMissing,
        CameraWithSource,
        open_camera,
        parse_camera_spec,
    )
    from kobot.controller.landmarks import CameraIntrinsics, LandmarkDetector

    if cfg.camera_calibration_path is None:
        raise ValueError(f"{args.algo} needs the camera: set files.camera_calibration in "
                         f"{args.config} (docs/robot.md, 'Calibrating the camera')")
    ids = args.landmark_ids or tuple(range(params.n_landmarks))
    detector = LandmarkDetector(
        CameraIntrinsics.load(cfg.camera_calibration_path),
        LANDMARK_MARKER_LENGTH_M if args.marker_length_m is None else args.marker_length_m, ids,
        max_distance_m=LANDMARK_DETECTION_RANGE_M if args.camera_range_m is None else args.camera_range_m)
    camera_arg = "auto" if args.camera is None else args.camera
    spec = parse_camera_spec(camera_arg) if isinstance(camera_arg, str) else camera_arg
    try:
        source = open_camera(spec, size_px=detector.intrinsics.image_size_px)
    except CameraMissing as exc:   # hardware: exit 3, which the systemd unit retries
        raise HardwareError(str(exc)) from None
    except CameraError as exc:
        raise ValueError(str(exc)) from None
    log.info("camera: %s", spec)
    return CameraWithSource(ArucoCamera(detector, frame_source=source), source)


def _check_rnb_id(rnb, robot_id: int, algo: str) -> None:
    """Make the RnB board send this robot's ID. The board keeps it in RAM only (it starts at 0
    after every reset), so the config's robot_id is the lasting copy, written here at start."""
    from kobot.protocol.generated import rnb_map

    board_id = rnb.read_block(rnb_map.Config).robot_id
    if board_id == robot_id:
        return
    rnb.configure(robot_id=robot_id)  # CRC-checked, read back and compared
    log.info("the RnB board sent robot ID %d; set to %d from the config (the board forgets it "
             "at reset)", board_id, robot_id)


# ---------------------------------------------------------------------- floor calibration
def load_floor_file(path: Path) -> tuple[tuple[int, ...], tuple[int, ...]]:
    import tomllib

    try:
        table = tomllib.loads(Path(path).read_text(encoding="utf-8"))["floor"]
        black, white = tuple(table["black_counts"]), tuple(table["white_counts"])
    except (OSError, KeyError, TypeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"{path}: not a floor calibration file ({exc}); rewrite it with "
                         "`kobot calibrate floor`") from None
    if len(black) != 4 or len(white) != 4:
        raise ValueError(f"{path}: black_counts and white_counts need four values each")
    return black, white


def save_floor_file(path: Path, black, white) -> None:

    from kobot.controller.persistence import atomic_write_bytes

    text = ("# written by `kobot calibrate floor`: raw ADC counts per floor sensor\n"
            "# (front-left, front-right, rear-left, rear-right)\n"
            f"[floor]\nblack_counts = {list(black)}\nwhite_counts = {list(white)}\n"
            f'measured_at = "{time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}"\n')
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, text.encode("utf-8"))


def _restore_floor_calibration(llc, path: Path | None) -> None:
    """A board reflashed or reset to its defaults gets the robot's calibration back."""
    if path is None or not Path(path).exists():
        return
    black, white = load_floor_file(path)
    from kobot.protocol.generated import llc_map

    board = llc.read_block(llc_map.FloorCalibration)
    if tuple(board.floor_black) != black or tuple(board.floor_white) != white:
        llc.calibrate_floor(black, white)
        log.info("floor calibration restored from %s", path)


def measure_floor_raw(llc, seconds: float, sample_period_s: float = 0.02,
                      sleep=None) -> tuple[int, int, int, int]:
    """Mean raw reading of each floor sensor over ``seconds`` (a fresh telemetry read each
    ``sample_period_s``; the LLC publishes at 50 Hz)."""

    sleep = sleep or time.sleep
    n = max(1, round(seconds / sample_period_s))
    sums = [0, 0, 0, 0]
    for _ in range(n):
        raw = llc.read_telemetry().floor_raw
        for k in range(4):
            sums[k] += raw[k]
        sleep(sample_period_s)
    return tuple(round(s / n) for s in sums)


def calibrate_floor(llc, seconds: float = 1.0, prompt=None, sleep=None, black=None, white=None):
    """Measure (or take) the black and white references, write them, read them back.

    ``prompt(surface)`` is called before each measurement ("black", "white") to let the user
    put the robot there. Returns the FloorCalibration the board holds afterwards.
    """
    from kobot.protocol.generated import llc_map

    if black is None:
        if prompt is not None:
            prompt("black")
        black = measure_floor_raw(llc, seconds, sleep=sleep)
    if white is None:
        if prompt is not None:
            prompt("white")
        white = measure_floor_raw(llc, seconds, sleep=sleep)
    for k, (b, w) in enumerate(zip(black, white)):
        if b <= w:
            raise ValueError(f"floor sensor {k} reads {b} over black and {w} over white: black "
                             "must read higher. Were the surfaces swapped, or is the sensor "
                             "off the floor?")
    llc.calibrate_floor(black, white)  # CRC-checked, read back and compared
    back = llc.read_block(llc_map.FloorCalibration)
    if tuple(back.floor_black) != tuple(black) or tuple(back.floor_white) != tuple(white):
        raise RuntimeError("the LLC board holds other floor references than were written; "
                           "check the bus and try again")
    return back


def run_calibrate_floor(args) -> int:
    from kobot.controller.config import ConfigError, load_config
    from kobot.protocol.client import BoardError, LlcClient

    cfg = None
    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        if not args.output:
            return _error(f"{exc} (or pass --output FILE to keep the copy elsewhere)")
    target = _floor_file(args, cfg)

    def prompt(surface: str) -> None:
        where = ("the darkest part of the floor (black card under all four sensors)"
                 if surface == "black" else "the brightest part (white paper under all four)")
        print(f"Put the robot on {where}.", flush=True)
        if not args.yes:
            input("Press Enter to measure... ")

    transport = None
    robot_lock = None
    try:
        robot_lock = _lock_robot(args, cfg.robot_id if cfg is not None else 0)
        transport = _open_transport(args)
        llc = LlcClient(transport)
        llc.identify()
        cal = calibrate_floor(llc, args.seconds, prompt=prompt, black=args.black_counts,
                              white=args.white_counts)
    except (BoardError, OSError, HardwareError) as exc:
        return _error(f"floor calibration failed: {exc}", EXIT_BOARD_FAILURE)
    except (ValueError, RuntimeError, UsageError) as exc:
        return _error(str(exc))
    finally:
        if transport is not None:
            transport.close()
        if robot_lock is not None:
            robot_lock.release()
    print(f"floor_black = {list(cal.floor_black)}\nfloor_white = {list(cal.floor_white)}")
    if target is None:
        print("files.floor_calibration is not set in the config: no copy kept; `kobot run` "
              "cannot restore these values after a board reset", file=sys.stderr)
    else:
        save_floor_file(Path(target), cal.floor_black, cal.floor_white)
        print(f"kept a copy in {target}")
    return 0
