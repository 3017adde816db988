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

import logging
import sys
from pathlib import Path

from kobot.cli.argtypes import UsageError
from kobot.cli.floor_calibration import run_calibrate_floor
from kobot.cli.run_common import EXIT_BOARD_FAILURE, error
from kobot.cli.run_emulate import run_emulate
from kobot.cli.run_options import add_run_parsers
from kobot.cli.run_robot import run_robot


def register(subparsers) -> None:
    add_run_parsers(subparsers, run, run_calibrate_floor)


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
        return error(f"--log-mcap {args.log_mcap}: {exc}")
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
