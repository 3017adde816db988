"""`kobot emulate`: an emulated swarm served to controllers in other processes.

    kobot emulate --robots N --serve pty|tcp [--port P] [--seed S] [--arena WxH]
                  [--cue-radius R] [--faults FILE.toml] [--as-fast-as-possible]
    kobot emulate bootloader ...

prints one line per robot, named by the ID its RnB board sends (1..N, as `kobot run --robot-id`
and the robots' logs and state files call it), with the boards on its bus and the endpoint that
reaches them, e.g.

    robot 1: llc 0x14 rnb 0x60 serial /dev/pts/5
    robot 2: llc 0x14 rnb 0x60 tcp 127.0.0.1:40123

Virtual time runs at wall-clock speed by default, as on a robot, so a `kobot run --serial` paired
with it sees the heartbeat timing it would see on hardware; --as-fast-as-possible steps it as fast
as the machine allows (for tests and batch runs whose controllers keep up).

then steps the world and serves until SIGINT or SIGTERM (exit status 0, every bridge closed).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from kobot.cli import argtypes
from kobot.protocol.stm32_bootloader import STM32F103C8_CHIP_ID
from kobot.world.scenes import LAB_ARENA_M, LAB_CUE_RADIUS_M, arena_text


def register(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "emulate",
        help="serve an emulated swarm on ptys or TCP ports",
        description="Build an emulated swarm (world, LLC and RnB boards behind the register "
                    "protocol) and serve each robot's I2C bus as framed register operations on a "
                    "pty or a TCP port of 127.0.0.1. One line per robot names its boards and "
                    "endpoint; open it with kobot.protocol.transport.SerialTransport (a /dev/pts "
                    "path, or socket://127.0.0.1:PORT). Runs until SIGINT/SIGTERM.",
    )
    p.add_argument("--robots", type=_positive_int, default=1, metavar="N",
                   help="number of robots (default 1)")
    p.add_argument("--serve", choices=("pty", "tcp"),
                   help="where each robot's bus is served: a new pty, or a TCP port on 127.0.0.1")
    p.add_argument("--port", type=_port, default=0, metavar="P",
                   help="with --serve tcp: the robot with RnB ID i listens on P+i-1 (default 0: "
                        "any free ports)")
    p.add_argument("--seed", type=argtypes.seed, default=0,
                   help="seed of every random draw (default 0)")
    p.add_argument("--boards", choices=("core", "elf"), default="core",
                   help="core: the boards' firmware cores; elf: the flashed images on emulated "
                        "STM32F103s (needs the elf extra and the firmware builds)")
    p.add_argument("--arena", type=_arena, default=None, metavar="WxH",
                   help=f"arena width x height in metres, e.g. 2.5x5 (default "
                        f"{arena_text(LAB_ARENA_M)})")
    p.add_argument("--cue-radius", type=_non_negative_float, default=None, metavar="R",
                   help=f"cue radius in metres (default {LAB_CUE_RADIUS_M:g})")
    p.add_argument("--faults", metavar="FILE.toml", default=None,
                   help="fault injection config: rates of NAKs, bit flips, dropped writes (per "
                        "transaction) and board resets, brown-outs, stuck encoders, noise "
                        "bursts, boards or sensors that stop answering (per second); see "
                        "docs/emulator.md")
    pace = p.add_mutually_exclusive_group()
    p.add_argument("--supervision-config", metavar="FILE", default=None,
                   help="TOML with the swarm's [swarm] key_hex: send the emulated world's ground "
                        "truth (poses, cue) to `kobot swarm` twice a second")
    p.add_argument("--supervision-address", default="127.255.255.255", metavar="ADDR:PORT",
                   help="where to send it (default the loopback broadcast, port from the config "
                        "or 47801)")
    pace.add_argument("--realtime", dest="realtime", action="store_true",
                      help="pace virtual time to wall-clock time, as a robot runs (the default)")
    pace.add_argument("--as-fast-as-possible", dest="realtime", action="store_false",
                      help="step virtual time as fast as the machine allows (faster than real "
                           "time: a controller on the other end must keep up)")
    p.set_defaults(func=_run, realtime=True)
    sub = p.add_subparsers(dest="emulate_command", metavar="SUBCOMMAND")
    sub.required = False  # `kobot emulate --robots 2 --serve tcp` has no subcommand
    register_bootloader(sub)
    return p


# ---------------------------------------------------------------------- argument types
def _checked(convert, what: str, ok, rule: str):
    """An argparse type: ``convert`` the text, then require ``ok(value)``; errors say which."""
    def parse(text: str):
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        if not ok(value):
            raise argparse.ArgumentTypeError(f"{rule}, got {text!r}")
        return value
    return parse


_positive_int = _checked(int, "a whole number of robots", lambda v: v >= 1,
                         "need at least one robot")
_port = _checked(int, "a TCP port number", lambda v: 0 <= v <= 65535,
                 "TCP ports are 0..65535 (0: any free)")
_non_negative_float = _checked(float, "a length in metres", lambda v: v >= 0,
                               "expected a length >= 0 m")


_arena = argtypes.arena


def _run(args: argparse.Namespace) -> int:
    if args.serve is None:
        print("kobot emulate: say where to serve the robots: --serve pty or --serve tcp "
              "(or use `kobot emulate bootloader`)", file=sys.stderr)
        return 2
    if args.port and args.serve != "tcp":
        print("kobot emulate: --port only applies to --serve tcp", file=sys.stderr)
        return 2
    if args.port and args.port + args.robots - 1 > 65535:
        print(f"kobot emulate: ports {args.port}..{args.port + args.robots - 1} run past 65535; "
              "choose a lower --port or 0", file=sys.stderr)
        return 2

    from kobot.emulator.faults import FaultConfig
    from kobot.emulator.serve import serve_swarm
    from kobot.emulator.swarm import EmulatedSwarm, emulator_world_config

    world = {}
    if args.arena is not None:
        world["arena_width_m"], world["arena_height_m"] = args.arena
    if args.cue_radius is not None:
        world["cue_radius_m"] = args.cue_radius
    try:
        if args.faults and not Path(args.faults).is_file():
            raise ValueError(f"--faults {args.faults}: no such file; give a TOML file with a "
                             f"[faults] table (docs/emulator.md)")
        faults = FaultConfig.from_toml(args.faults) if args.faults else None
        # the emulator's hardware-like defaults (RnB and camera ranges, track saturation), with
        # the arena and cue the user asked for
        config = emulator_world_config(**world)
        argtypes.check_cue_fits((config.arena_width_m, config.arena_height_m),
                                config.cue_radius_m)
        boards = {} if args.boards == "core" else {"boards": args.boards}
        swarm = EmulatedSwarm(args.robots, config, args.seed, faults=faults, **boards)
    except (ValueError, ImportError) as exc:
        print(f"kobot emulate: {exc}", file=sys.stderr)
        return 2

    world_status = None
    if args.supervision_config:
        from kobot.cli.supervisor import load_swarm_settings
        from kobot.emulator.world_status import WorldStatusSender

        try:
            key, sup_port = load_swarm_settings(args.supervision_config)
            host, _, port_text = args.supervision_address.partition(":")
            dest = (host, int(port_text) if port_text else (sup_port or 47801))
        except ValueError as exc:
            print(f"kobot emulate: {exc}".replace("--config", "--supervision-config"),
                  file=sys.stderr)
            return 2
        world_status = WorldStatusSender(swarm, key, [dest])

    stop = threading.Event()

    def on_signal(signum, frame) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return serve_swarm(swarm, args.serve, realtime=args.realtime, stop_event=stop,
                           port=args.port, world_status=world_status)
    except OSError as exc:  # e.g. a --port that is taken
        print(f"kobot emulate: {exc}", file=sys.stderr)
        return 1
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


# ---- `kobot emulate bootloader` ---------------------------------------------------------------


def register_bootloader(emulate_subparsers) -> argparse.ArgumentParser:
    p = emulate_subparsers.add_parser(
        "bootloader",
        help="emulate the STM32F103C8 serial bootloader on a pty",
        description="Serve an emulated STM32F103C8 ROM bootloader (AN3155) on a new pty. The pty "
                    "path is printed on the first line; point `kobot flash --port` or stm32flash "
                    "at it. Runs until SIGINT/SIGTERM.",
    )
    p.add_argument("--chip-id", type=argtypes.int_auto, default=STM32F103C8_CHIP_ID,
                   help="product ID reported by GET ID (default 0x410, medium density)")
    p.add_argument("--flash-kb", type=_flash_kb, default=64, metavar="KB",
                   help="flash size in KB (default 64)")
    p.add_argument("--extended-erase", action="store_true",
                   help="offer EXTENDED ERASE (0x44) instead of ERASE (0x43), as newer ROMs do")
    p.add_argument("--no-boot0", action="store_true",
                   help="emulate a board reset with BOOT0 low: never answer")
    p.add_argument("--load", metavar="FILE", help="preload the flash with this binary image")
    p.add_argument("--dump", metavar="FILE", help="write the flash image to FILE on exit")
    p.add_argument("--verbose", action="store_true", help="log every NACK and its reason to stderr")
    p.set_defaults(func=_run_bootloader_cli)
    return p


def _flash_kb(text: str) -> int:
    return argtypes.number(int, what="a flash size in KB", minimum=1, maximum=1024)(text)


def _run_bootloader_cli(args: argparse.Namespace) -> int:
    from kobot.emulator.stm32.bootloader import serve_bootloader

    image = None
    if args.load:
        try:
            with open(args.load, "rb") as f:
                image = f.read()
        except OSError as exc:
            print(f"error: cannot read --load file: {exc}", file=sys.stderr)
            return 2
    try:
        server = serve_bootloader(chip_id=args.chip_id, flash_size_bytes=args.flash_kb * 1024,
                                  boot0=not args.no_boot0, extended_erase=args.extended_erase,
                                  image=image)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    print(server.path, flush=True)
    reported = 0
    try:
        while not stop.wait(0.1) and server.error is None:
            if args.verbose:
                while reported < len(server.chip.nacks):
                    print(f"NACK: {server.chip.nacks[reported]}", file=sys.stderr, flush=True)
                    reported += 1
    finally:
        server.stop()
        for s, handler in previous.items():
            signal.signal(s, handler)
    if server.error is not None:
        print(f"error: emulator failed: {server.error!r}", file=sys.stderr)
        return 1
    if args.dump:
        try:
            with open(args.dump, "wb") as f:
                f.write(bytes(server.chip.flash))
        except OSError as exc:
            print(f"error: cannot write --dump file: {exc}", file=sys.stderr)
            return 1
    return 0
