"""What `kobot run` and `kobot calibrate floor` share: exit codes, one-line errors, the stop
signals, the link to the boards and its lock, the robot's behaviour parameters."""

from __future__ import annotations

import logging
import signal
import sys
import threading

from kobot.cli.argtypes import UsageError
from kobot.protocol.generated.robot import MAX_ROBOT_ID

EXIT_USAGE = 2
EXIT_BOARD_FAILURE = 3
#: the RnB board sends the robot's ID as one byte, 255 meaning "none" (protocol/rnb.toml robot_id)
RNB_MAX_ROBOT_ID = MAX_ROBOT_ID  # protocol/robot.toml: the RnB sends one byte, 255 = none

log = logging.getLogger("kobot.run")


# ---------------------------------------------------------------------- helpers
def error(message: str, code: int = EXIT_USAGE) -> int:
    print(f"kobot run: {message}", file=sys.stderr)
    return code


def install_stop_signals(stop: threading.Event) -> dict:
    def on_signal(signum, frame) -> None:
        stop.set()

    return {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}


def restore_signals(previous: dict) -> None:
    for s, handler in previous.items():
        signal.signal(s, handler)


def open_board_transport(args):
    from kobot.cli.links import open_transport

    return open_transport(args)


def robot_behaviour_params(args, n_landmarks: int):
    from kobot.controller.behaviours.param_options import from_args
    from kobot.controller.behaviours.params import BehaviourParams

    params = from_args(args, BehaviourParams.for_robot(n_landmarks=n_landmarks))
    params.validate_for_robot()   # a Kobot-T's (or its emulation's) top speed and turn rate
    return params


def lock_robot(args, robot_id: int):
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
