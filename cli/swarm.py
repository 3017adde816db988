"""`kobot swarm`: run a swarm from a laptop over the robots' Wi-Fi.

    kobot swarm status    [--config FILE] [--port P] [--wait S] [--json]
    kobot swarm watch     [--config FILE] [--port P]
    kobot swarm start|stop|pause|resume [ID ...] [--expect N]
    kobot swarm set NAME=VALUE [NAME=VALUE ...] [--robots ID,ID]
    kobot swarm save      [ID ...]
    kobot swarm collect DIR [ID ...]
    kobot swarm dashboard [--http-port 8080]

The swarm key comes from ``--config`` (a robot's config file, or any TOML file with a
``[swarm]`` table holding ``key_hex`` and optionally ``supervision_port``). Robots are found by
their status datagrams (broadcast on the supervision port): no addresses to type. Exit status:
0 when every robot addressed acknowledged, 1 when some did not or refused, 2 for a bad option
or config. docs/swarm.md walks through an experiment.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time
from pathlib import Path

from kobot.cli import argtypes
from kobot.cli.run_common import install_stop_signals, restore_signals

EXIT_USAGE = 2
EXIT_PARTIAL = 1
DEFAULT_SUPERVISION_PORT = 47801   # the swarm's Q-table port (47800) + 1


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", default="swarm.toml", metavar="FILE",
                   help="TOML with [swarm] key_hex (a robot's config works); default swarm.toml")
    p.add_argument("--port", type=int, default=None,
                   help=f"supervision UDP port (default: the config's swarm.supervision_port, "
                        f"else {DEFAULT_SUPERVISION_PORT})")
    p.add_argument("--bind", default="", metavar="ADDRESS",
                   help="local address to listen on (default all)")
    p.add_argument("--wait", type=float, default=2.5, metavar="S",
                   help="how long to listen for robots first (default 2.5 s)")
    p.add_argument("--expect", type=int, default=None, metavar="N",
                   help="stop listening as soon as N robots were heard")


def _add_repeat(p: argparse.ArgumentParser, op: str) -> None:
    from kobot.cli.supervisor import COMMAND_TIMEOUT_S, RETRY_S, STOP_TIMEOUT_S

    default = STOP_TIMEOUT_S if op == "stop" else COMMAND_TIMEOUT_S
    p.add_argument("--timeout", type=float, default=default, metavar="S",
                   help=f"repeat the command every {RETRY_S:g} s until each robot acknowledged "
                        f"it, for at most S seconds (default {default:g})")
    p.add_argument("--retries", type=int, default=None, metavar="N",
                   help="and at most N repeats (default: as many as the timeout allows)")


def register(subparsers) -> None:
    p = subparsers.add_parser("swarm", help="supervise a swarm: status, start/stop, set, collect",
                              description=__doc__.split("\n\n")[0].strip(),
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="swarm_command", metavar="COMMAND")
    sub.required = True
    s = sub.add_parser("status", help="one line per robot (stale robots marked)")
    _add_common(s)
    s.add_argument("--json", action="store_true", help="print the statuses as one JSON object")
    s.set_defaults(func=run_status)
    w = sub.add_parser("watch", help="a live terminal view of every robot")
    _add_common(w)
    w.add_argument("--refresh", type=argtypes.number(float, unit="s", minimum=0.05, maximum=3600),
                   default=0.5, help="seconds between redraws (0.05-3600)")
    w.add_argument("--once", action="store_true", help="draw one frame and exit (for scripts)")
    w.set_defaults(func=run_watch)
    for op, what in (("start", "drive the behaviour"),
                     ("stop", "stop the motors and save the learning state"),
                     ("pause", "stop the motors, keep the behaviour's state"),
                     ("resume", "continue after pause"),
                     ("save", "save the learning state now")):
        c = sub.add_parser(op, help=f"{what} (all robots, or the IDs given)")
        _add_common(c)
        c.add_argument("ids", nargs="*", type=int, metavar="ID",
                       help="only these robots (default: every robot heard)")
        _add_repeat(c, op)
        c.set_defaults(func=run_command, op=op)
    c = sub.add_parser("set", help="set behaviour parameters on robots (validated, atomic)")
    _add_common(c)
    c.add_argument("assignments", nargs="*", metavar="NAME=VALUE",
                   help="behaviour parameters to change, e.g. w_max_s=60 (kept across the "
                        "robot's restarts)")
    c.add_argument("--reset", action="store_true",
                   help="return to the parameters of each robot's config (drops every earlier "
                        "set)")
    c.add_argument("--robots", default="", metavar="ID,ID", help="only these robots")
    _add_repeat(c, "set")
    c.set_defaults(func=run_set)
    c = sub.add_parser("collect", help="fetch each robot's log, state and config into DIR")
    _add_common(c)
    c.add_argument("dir", type=Path, metavar="DIR",
                   help="where to write robot-N/ folders (made if missing)")
    c.add_argument("ids", nargs="*", type=int, metavar="ID", help="only these robots")
    c.add_argument("--restart", action="store_true",
                   help="fetch each log from its start instead of continuing what an earlier "
                        "or interrupted collect left in DIR")
    c.set_defaults(func=run_collect)
    d = sub.add_parser("dashboard", help="a local web page with every robot's state, live")
    _add_common(d)
    d.add_argument("--http-port", type=int, default=8080, help="web page port (default 8080)")
    d.add_argument("--http-bind", default="127.0.0.1",
                   help="web page address (default 127.0.0.1: this laptop only)")
    d.add_argument("--mocap", default=None, metavar="URL",
                   help="poses from a motion capture: optitrack://HOST, vicon://HOST, "
                        "qualisys://HOST, vrpn://HOST (the mocap extra), or a UDP JSON feed "
                        "udp://127.0.0.1:PORT (kobot.cli.mocap)")
    d.add_argument("--nas-period", type=argtypes.number(float, what="a NAS period", unit="s",
                                                        above=0),
                   default=10.0, metavar="S", help="NAS sampling period (default 10 s, the thesis')")
    d.add_argument("--low-battery-v", type=argtypes.number(float, what="a voltage", unit="V",
                                                           above=0),
                   default=None, metavar="V", help="flag a battery below this (default 3.5 V)")
    d.set_defaults(func=run_dashboard)


# ------------------------------------------------------------------------------ helpers
def _fail(message: str, code: int = EXIT_USAGE) -> int:
    print(f"kobot swarm: {message}", file=sys.stderr)
    return code


def _seen_path(port: int) -> Path:
    """Where `kobot swarm` keeps the robots' highest (session, sequence) seen, per port: a
    restarted supervisor refuses replays of what an earlier one saw (kobot.cli.supervisor)."""
    import os

    base = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local",
                                                              "state")
    return Path(base) / "kobot" / f"swarm-seen-{port}.json"


def _open(args):
    from kobot.cli.supervisor import Supervisor, load_swarm_settings

    key, port = load_swarm_settings(args.config)
    port = args.port if args.port is not None else (port or DEFAULT_SUPERVISION_PORT)
    if not 0 <= port <= 65535:
        raise ValueError(f"--port {port} is not a UDP port")
    if args.wait < 0 or (args.expect is not None and args.expect < 1):
        raise ValueError("--wait must be >= 0 s and --expect >= 1")
    timeout = getattr(args, "timeout", 1.0)
    if not 0 < timeout <= 3600 or (getattr(args, "retries", None) or 0) < 0:
        raise ValueError("--timeout must be in (0, 3600] s and --retries >= 0")
    sup = Supervisor(key, port=port, bind_address=args.bind, seen_path=_seen_path(port))
    sup.discover(args.wait, args.expect)
    return sup


def status_line(rid: int, view, now: float, stale_s: float) -> str:
    """One robot on one line, whatever its status holds (kobot.cli.swarm_view)."""
    from kobot.cli import swarm_view

    return swarm_view.status_line(swarm_view.view_row(rid, view, now, stale_s))


# ------------------------------------------------------------------------------ commands
def run_status(args) -> int:
    try:
        sup = _open(args)
    except (ValueError, OSError) as exc:
        return _fail(str(exc))
    with sup:
        now = time.monotonic()
        if args.json:
            print(json.dumps({str(r): {**v.status, "age_s": round(v.age_s(now), 2),
                                       "stale": sup.is_stale(r), "address": list(v.address)}
                              for r, v in sorted(sup.robots.items())}))
        elif not sup.robots:
            print("no robot heard: are they running `kobot run` with the same swarm key and "
                  "supervision port, on this network?", file=sys.stderr)
            return EXIT_PARTIAL
        else:
            for rid, view in sorted(sup.robots.items()):
                print(status_line(rid, view, now, 3.0))
    return 0


def _targets(sup, ids) -> list[int]:
    return sorted(ids) if ids else sorted(sup.robots)


def _report(results, op: str) -> int:
    bad = 0
    for rid, ack in sorted(results.items()):
        if ack is None:
            print(f"robot {rid}: no acknowledgement ({op}); is it running and in range?")
            bad += 1
        elif not ack.ok:
            print(f"robot {rid}: refused {op}: {ack.error}")
            bad += 1
        else:
            print(f"robot {rid}: {op} ok ({ack.body.get('run')}, {ack.latency_s * 1000:.0f} ms, "
                  f"attempt {ack.attempts})")
    return 0 if bad == 0 and results else EXIT_PARTIAL


def run_command(args) -> int:
    try:
        sup = _open(args)
    except (ValueError, OSError) as exc:
        return _fail(str(exc))
    with sup:
        targets = _targets(sup, args.ids)
        if not targets:
            return _fail("no robot heard; nothing to command", EXIT_PARTIAL)
        t0 = time.monotonic()
        results = sup.command(targets, args.op, retries=args.retries, timeout_s=args.timeout)
        rc = _report(results, args.op)
        print(f"{sum(1 for a in results.values() if a and a.ok)} of {len(targets)} robots "
              f"acknowledged {args.op} in {time.monotonic() - t0:.3f} s")
        return rc


def parse_param_value(text: str) -> bool | float | int | list | str:
    """A `kobot swarm set NAME=VALUE` value: a number, true/false, or a comma list of numbers."""
    t = text.strip()
    if t.lower() in ("true", "false"):
        return t.lower() == "true"
    try:
        if "," in t:
            return [float(v) for v in t.split(",") if v.strip()]
        v = float(t)
    except ValueError:
        return t
    if not math.isfinite(v):
        raise ValueError(f"{text!r} is not a finite number")
    return int(v) if v.is_integer() and "." not in t and "e" not in t.lower() else v


def run_set(args) -> int:
    from kobot.controller.behaviours.params import BehaviourParams, check_value

    if args.reset == bool(args.assignments):
        return _fail("give NAME=VALUE assignments (e.g. w_max_s=60) or --reset, not both"
                     if args.reset else "give NAME=VALUE assignments, e.g. w_max_s=60, or --reset")
    values = {}
    names = set(BehaviourParams.field_names())
    for item in args.assignments:
        name, sep, value = item.partition("=")
        name = name.strip().replace("-", "_")
        if not sep or not name:
            return _fail(f"{item!r}: write NAME=VALUE, e.g. w_max_s=60")
        if name not in names:
            return _fail(f"{name}: not a behaviour parameter; valid names: {', '.join(sorted(names))}")
        try:
            values[name] = parse_param_value(value)
            if isinstance(values[name], (int, float, list)) and \
                    not isinstance(values[name], bool):
                check_value(name, values[name])     # the registry's (and the robot's) bounds
        except ValueError as exc:
            return _fail(f"{name}: {exc}")
    try:
        ids = [int(v) for v in args.robots.split(",") if v.strip()]
    except ValueError:
        return _fail(f"--robots {args.robots!r}: expected IDs like 1,2,5")
    try:
        sup = _open(args)
    except (ValueError, OSError) as exc:
        return _fail(str(exc))
    with sup:
        targets = _targets(sup, ids)
        if not targets:
            return _fail("no robot heard; nothing to set", EXIT_PARTIAL)
        body = {"reset": True} if args.reset else {"params": values}
        return _report(sup.command(targets, "set", body, retries=args.retries,
                                   timeout_s=args.timeout),
                       "set --reset" if args.reset else "set")


def run_collect(args) -> int:
    try:
        sup = _open(args)
    except (ValueError, OSError) as exc:
        return _fail(str(exc))
    try:
        args.dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return _fail(f"{args.dir}: cannot create it ({exc.strerror})")
    rc = 0
    with sup:
        targets = _targets(sup, args.ids)
        if not targets:
            return _fail("no robot heard; nothing to collect", EXIT_PARTIAL)
        for rid in targets:
            folder = args.dir / f"robot-{rid}"
            folder.mkdir(exist_ok=True)
            sums = {}
            for name, filename in (("log", "cycles.jsonl"), ("state", "learning-state.json"),
                                   ("config", "robot.toml")):
                try:
                    got = sup.collect_file(rid, name, folder / filename,
                                           resume=name == "log" and not args.restart)
                except (TimeoutError, RuntimeError) as exc:
                    print(f"robot {rid}: {exc}")
                    rc = EXIT_PARTIAL
                    continue
                if got is None:
                    print(f"robot {rid}: no {name} file")
                    continue
                sums[filename] = got["sha256"]
                how = (f", resumed at {got['resumed_from']} bytes" if got["resumed_from"] else "")
                how += ", fetched again: the robot's file changed" if got["refetched"] else ""
                print(f"robot {rid}: {name} -> {folder / filename} ({got['bytes']} bytes, "
                      f"sha256 {got['sha256'][:16]}…{how})")
            if sums:
                # `sha256sum -c SHA256SUMS` in the folder checks the copies later
                (folder / "SHA256SUMS").write_text(
                    "".join(f"{h}  {f}\n" for f, h in sorted(sums.items())))
            (folder / "status.json").write_text(json.dumps(sup.robots[rid].status, indent=2))
    return rc


def run_watch(args) -> int:
    try:
        sup = _open(args)
    except (ValueError, OSError) as exc:
        return _fail(str(exc))
    from rich.console import Console
    from rich.live import Live
    from rich.markup import escape
    from rich.table import Table

    from kobot.cli import swarm_view

    def table() -> Table:
        now = time.monotonic()
        t = Table(title=f"Kobot-T swarm: {len(sup.robots)} robots", expand=True)
        for _key, header in swarm_view.COLUMNS:
            t.add_column(header)
        for rid, view in sorted(sup.robots.items()):
            cells = swarm_view.view_row(rid, view, now, 3.0)
            if cells["link"] == "STALE":
                cells["link"] = "[red]STALE"
            else:
                cells["link"] = "[green]ok"
            # a robot's text never becomes rich markup
            t.add_row(*(cells[k] if k == "link" else escape(cells[k])
                        for k, _ in swarm_view.COLUMNS))
        refused = {k: v for k, v in sup.stats.refused.items() if v}
        if refused:
            t.caption = "datagrams refused: " + ", ".join(f"{k} {v}" for k, v in refused.items())
        return t

    console = Console()
    with sup:
        if args.once:
            console.print(table())
            return 0
        # Ctrl-C and SIGTERM stop the view through handlers of its own (as `kobot run` and
        # `kobot emulate` have), not Python's KeyboardInterrupt: a process started where SIGINT
        # is ignored (from a script, a CI job, `cmd &` in a non-interactive shell) inherits the
        # ignore, and Python then never installs its handler
        stop = threading.Event()
        previous = install_stop_signals(stop)
        try:
            with Live(table(), console=console, refresh_per_second=4) as live:
                next_draw = time.monotonic() + args.refresh
                while not stop.is_set():  # listen in short slices: a stop is seen within 0.25 s
                    sup.receive(min(args.refresh, 0.25))
                    if time.monotonic() >= next_draw:
                        live.update(table())
                        next_draw = time.monotonic() + args.refresh
        finally:
            restore_signals(previous)
        return 0


def run_dashboard(args) -> int:
    try:
        sup = _open(args)
    except (ValueError, OSError) as exc:
        return _fail(str(exc))
    from kobot.cli.dashboard import LOW_BATTERY_V, LiveSource, serve

    mocap = None
    if args.mocap is not None:
        from kobot.cli.mocap import open_mocap

        try:
            mocap = open_mocap(args.mocap)
        except ValueError as exc:
            sup.close()
            return _fail(str(exc))
    source = LiveSource(sup, mocap=mocap, nas_period_s=args.nas_period,
                        low_battery_v=args.low_battery_v or LOW_BATTERY_V)
    stop = threading.Event()
    previous = install_stop_signals(stop)  # as the watch: Ctrl-C / SIGTERM, even if inherited ignored
    with sup:
        try:
            serve(source, host=args.http_bind, port=args.http_port, nas_period_s=args.nas_period,
                  stop=stop)
        except OSError as exc:
            return _fail(f"--http-port {args.http_port}: {exc.strerror or exc}")
        except KeyboardInterrupt:
            pass
        finally:
            restore_signals(previous)
    return 0
