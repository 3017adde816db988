"""The `kobot` command line.

Each subcommand lives in its own small module exposing ``register(subparsers)``, which adds an
argparse parser and sets ``func`` on it. Registration must stay cheap: heavy imports (numba,
OpenCV, the emulator) happen inside the handlers, so ``kobot --help`` and the Pi-side commands
start fast.
"""

from __future__ import annotations

import argparse
import atexit
import gc
import importlib
import importlib.util
import sys

EXIT_USAGE = 2  # bad command line, config or input file
EXIT_HARDWARE = 3  # a bus, port or board that is missing or does not answer

# (module, doc) in the order they appear in --help. A module that is not part of this install
# (e.g. the simulator on a Pi without the `sim` extra's code) is simply not offered.
SUBCOMMAND_MODULES = (
    "kobot.protocol.cli",          # kobot protocol generate|check|docs
    "kobot.cli.demo",   # kobot demo
    "kobot.cli.run",    # kobot run, kobot calibrate
    "kobot.cli.flash",  # kobot flash
    "kobot.cli.rnb",    # kobot rnb id|set-id
    "kobot.cli.doctor",  # kobot doctor
    "kobot.cli.emulate",           # kobot emulate
    "kobot.cli.sim",               # kobot sim, kobot experiment
    "kobot.cli.nas",               # kobot nas (score a tracking log)
    "kobot.cli.swarm",             # kobot swarm (supervise robots from a laptop)
    "kobot.cli.logs",              # kobot log export, kobot replay
    "kobot.cli.bench",  # kobot bench
)
#: which module registers each command: `kobot run ...` imports only kobot.cli.run (importing
#: every command's module cost 0.3 s of CPU at each start). tests/test_cli_help.py checks it
#: against what the modules register; a command missing here just takes the full parser.
COMMAND_MODULES = {
    "protocol": "kobot.protocol.cli", "demo": "kobot.cli.demo", "run": "kobot.cli.run",
    "calibrate": "kobot.cli.run", "flash": "kobot.cli.flash", "rnb": "kobot.cli.rnb",
    "doctor": "kobot.cli.doctor", "emulate": "kobot.cli.emulate", "sim": "kobot.cli.sim",
    "experiment": "kobot.cli.sim", "nas": "kobot.cli.nas", "swarm": "kobot.cli.swarm",
    "log": "kobot.cli.logs", "replay": "kobot.cli.logs", "bench": "kobot.cli.bench",
}


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: what was wrong, and where to read more (exit status 2)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The `kobot` parser with every command; with ``command`` (a command name), only that
    command's module is imported and registered (the full parser when that does not give it)."""
    parser = Parser(
        prog="kobot",
        description="Kobot-T swarm stack: protocol tools, emulator, controller and simulator.",
    )
    from kobot.controller.runlog import kobot_version

    parser.add_argument("--version", action="version", version=f"kobot {kobot_version()}",
                        help="print kobot's version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    only = COMMAND_MODULES.get(command) if command else None
    if only is not None and importlib.util.find_spec(only) is not None:
        importlib.import_module(only).register(sub)
        if command in sub.choices:
            return parser
        return build_parser()
    for name in SUBCOMMAND_MODULES:
        if importlib.util.find_spec(name) is None:
            continue
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    if argv is None:  # the `kobot` program itself, which exits when this returns
        # Exit without the interpreter's last garbage collections over every object left
        # (numba's alone are ~10^5): they took 0.3 s of CPU after a run had printed its result.
        # atexit runs this last of its functions, after the others' cleanups.
        atexit.register(gc.freeze)
    words = sys.argv[1:] if argv is None else argv
    parser = build_parser(words[0] if words and not words[0].startswith("-") else None)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from kobot.cli.argtypes import HardwareError, UsageError

    try:
        rc = args.func(args)
    except KeyboardInterrupt:
        return 130
    except UsageError as exc:
        print(f"kobot {args.command}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except HardwareError as exc:
        print(f"kobot {args.command}: {exc}", file=sys.stderr)
        return EXIT_HARDWARE
    except Exception as exc:
        # the emulator without its compiled boards (the firmware cores): say how to get them
        native = sys.modules.get("kobot.emulator.native")
        if native is not None and isinstance(exc, native.BoardsUnavailable):
            print(f"kobot {args.command}: {exc}", file=sys.stderr)
            return 3
        raise
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
