"""`kobot calibrate floor`: black and white references of the floor sensors, written to the LLC
board and kept in the config's files.floor_calibration (restored by `kobot run`)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from kobot.cli.argtypes import HardwareError, UsageError
from kobot.cli.run_common import EXIT_BOARD_FAILURE, error, lock_robot, log, open_board_transport


def _floor_file(args, cfg) -> Path | None:
    out = getattr(args, "output", None)
    if out:
        return Path(out)
    return cfg.floor_calibration_path if cfg is not None else None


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


def restore_floor_calibration(llc, path: Path | None) -> None:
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
            return error(f"{exc} (or pass --output FILE to keep the copy elsewhere)")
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
        robot_lock = lock_robot(args, cfg.robot_id if cfg is not None else 0)
        transport = open_board_transport(args)
        llc = LlcClient(transport)
        llc.identify()
        cal = calibrate_floor(llc, args.seconds, prompt=prompt, black=args.black_counts,
                              white=args.white_counts)
    except (BoardError, OSError, HardwareError) as exc:
        return error(f"floor calibration failed: {exc}", EXIT_BOARD_FAILURE)
    except (ValueError, RuntimeError, UsageError) as exc:
        return error(str(exc))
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
