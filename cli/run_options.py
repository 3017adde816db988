"""The command lines of `kobot run` and `kobot calibrate floor`: their options and argument types."""

from __future__ import annotations

import argparse

from kobot.cli import argtypes
from kobot.cli.links import add_board_link_arguments
from kobot.cli.run_common import RNB_MAX_ROBOT_ID
from kobot.controller.behaviours.algorithms import ALGO_NAMES
from kobot.protocol.generated.robot import LANDMARK_DETECTION_RANGE_M, LANDMARK_MARKER_LENGTH_M
from kobot.world.scenes import LAB_ARENA_M, LAB_CUE_RADIUS_M, arena_text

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


def add_run_parsers(subparsers, run, run_calibrate_floor) -> None:
    """`kobot run` (handled by ``run``) and `kobot calibrate floor` (``run_calibrate_floor``)."""
    from kobot.controller.behaviours.param_options import add_arguments
    from kobot.controller.behaviours.params import BehaviourParams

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
    _add_supervision_arguments(p)
    _add_camera_arguments(p)
    _add_emulation_arguments(p)
    add_arguments(p, BehaviourParams.for_robot(), "the robot's")
    # config None: not given (with --emulate a given config's files.state is used, run() says)
    p.set_defaults(func=run, config=None)

    _add_calibrate_parser(subparsers, run_calibrate_floor)


def _add_supervision_arguments(p) -> None:
    sup = p.add_argument_group("supervision (kobot swarm, docs/swarm.md)")
    sup.add_argument("--wait-for-start", action="store_true",
                     help="hold still after start-up until `kobot swarm start`")
    sup.add_argument("--supervision-bind-port", default=None, metavar="PORT",
                     type=argtypes.number(int, what="a UDP port", minimum=0, maximum=65535),
                     help="UDP port this robot takes commands on (default: the config's "
                          "swarm.supervision_port; 0 = any free port, for several robots on one "
                          "machine)")


def _add_camera_arguments(p) -> None:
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


def _add_emulation_arguments(p) -> None:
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
    emu.add_argument("--elf-workers", type=_positive(int, "a number of processes"), default=None,
                     metavar="N",
                     help="with --boards elf: run the robots' images in N worker processes at "
                          "once (the same result; default: one per core, at most one per "
                          "robot; 1: in this process)")


def _add_calibrate_parser(subparsers, run_calibrate_floor) -> None:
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
