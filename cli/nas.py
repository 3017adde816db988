"""`kobot nas`: score a real experiment from its motion-capture export.

    kobot nas CAPTURE --cue X,Y,R [--arena WxH] [--layout plain|optitrack|vicon]
              [--up y|z] [--origin X,Y[,YAW]] [--markers-per-robot N]
              [--robot-logs DIR] [--capture-start ISO8601] [--capture-tz ZONE]
              [--period 10] [--max-gap 2] [--smooth 10] [--label NAME] [--out DIR] [--json]

Exit status: 0 scored, 2 for a bad option or a file that cannot be used (one line says which,
where, and what to do). The layouts and rules are documented in docs/swarm.md.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path

from kobot.controller.runlog import kobot_version

EXIT_USAGE = 2
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
# argparse takes any word starting with '-' that is not a plain negative number for an option,
# so `--cue -0.9,1.3,0.3` would be "expected one argument". This parser has no option that looks
# like a number, so a comma-separated list of numbers starting with '-' is always a value, and
# so is a negative UTC offset (--capture-tz -04:00).
NEGATIVE_VALUE = re.compile(rf"^-(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?:,{_NUMBER})*$"
                            r"|^-\d{1,2}:?\d{2}$")


def _cue(text: str) -> tuple[float, float, float]:
    try:
        x, y, r = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected the cue as X,Y,R in metres (centre and radius), got {text!r}") from None
    if not all(math.isfinite(v) for v in (x, y, r)) or not r > 0:
        raise argparse.ArgumentTypeError(f"the cue needs finite X, Y and a radius > 0 m, got {text!r}")
    return x, y, r


def _origin(text: str) -> tuple[float, float, float]:
    from kobot.sim.tracking.frame import parse_origin

    try:
        return parse_origin(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _arena(text: str) -> tuple[float, float]:
    try:
        w, h = (float(v) for v in text.lower().replace("×", "x").split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected the arena as WIDTHxHEIGHT in m, got {text!r}") \
            from None
    if not (math.isfinite(w) and math.isfinite(h) and w > 0 and h > 0):
        raise argparse.ArgumentTypeError(f"arena sides must be finite and > 0 m, got {text!r}")
    return w, h


def _positive(kind, what):
    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be a number, got {text!r}") from None
        if not (v > 0 and math.isfinite(v)):
            raise argparse.ArgumentTypeError(f"{what} must be > 0, got {text!r}")
        return v
    return parse


def _non_negative(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (v >= 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"expected seconds >= 0, got {text!r}")
    return v


def register(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "nas", help="score a real experiment: NAS from a motion-capture export",
        description="Read a motion-capture export (plain time,robot,x,y CSV, OptiTrack Motive, "
                    "Vicon Nexus or Tracker), place the arena in its frame, resample it every "
                    "--period seconds and compute NAS (robots on the cue / all robots), its "
                    "moving average and the steady-state figures with the batch simulator's "
                    "metric code. With --robot-logs, only the time the capture shares with the "
                    "robots' logs is scored (docs/swarm.md).")
    p._negative_number_matcher = NEGATIVE_VALUE
    p.add_argument("tracking_file", type=Path, metavar="CAPTURE",
                   help="the export: a CSV file from Motive, Vicon Nexus/Tracker, or plain")
    p.add_argument("--cue", type=_cue, required=True, metavar="X,Y,R",
                   help="cue centre and radius in m, in the arena's frame (negative values as "
                        "they are: --cue -0.9,1.3,0.3)")
    p.add_argument("--arena", type=_arena, default=None, metavar="WxH",
                   help="arena size in m (origin at a corner): positions outside it are an error")
    p.add_argument("--layout", choices=("plain", "optitrack", "vicon"), default=None,
                   help="the export's layout (default: detected from its first line)")
    p.add_argument("--up", choices=("y", "z"), default=None,
                   help="the capture's vertical axis (default: y for Motive, z for Vicon); the "
                        "floor is (X, -Z) when Y is up, (X, Y) when Z is up")
    p.add_argument("--origin", type=_origin, default=(0.0, 0.0, 0.0), metavar="X,Y[,YAW]",
                   help="where the arena's origin corner is in the capture's floor plane (m) and "
                        "the angle from the capture's x axis to the arena's (degrees, "
                        "counter-clockwise); default 0,0,0")
    p.add_argument("--markers-per-robot", type=_positive(int, "--markers-per-robot"),
                   default=None, metavar="N",
                   help="a marker-only take: pool every marker and group them N to a robot "
                        "(default: labelled markers by subject, unlabelled ones by the "
                        "nearest-track rule)")
    p.add_argument("--robot-logs", type=Path, default=None, metavar="DIR",
                   help="the robots' cycle logs (kobot swarm collect's DIR): report the time "
                        "window they share with the capture and score only that window")
    p.add_argument("--capture-start", default=None, metavar="ISO8601",
                   help="UTC time of the capture's time 0 (Motive's take start, Vicon's frame 1)"
                        ", with a zone, e.g. 2026-12-23T16:45:00.000Z; overrides the file's")
    p.add_argument("--capture-tz", default=None, metavar="ZONE",
                   help="the capture PC's time zone, for Motive's local Capture Start Time "
                        "(UTC, +03:00, or a name such as Europe/Istanbul)")
    p.add_argument("--period", type=_positive(float, "--period"), default=10.0,
                   help="sample period in s (default 10, as in the thesis)")
    p.add_argument("--max-gap", type=_non_negative, default=2.0,
                   help="longest tracking gap in s bridged by interpolation (default 2); a robot "
                        "in a longer gap is untracked and not counted on the cue")
    p.add_argument("--smooth", type=_positive(int, "--smooth"), default=10,
                   help="moving-average window in samples (default 10, the thesis' real-robot "
                        "figures; the simulations use 1000)")
    p.add_argument("--steady", type=_positive(int, "--steady"), default=None,
                   help="samples of the steady-state window (default: the simulator's 500, "
                        "or the whole log when shorter)")
    p.add_argument("--label", default="real", help="column prefix in the CSV (default real)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="write nas_<name>.csv (kobot experiment's layout) and nas_<name>.png")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)
    return p


def _fail(message: str) -> int:
    print(f"kobot nas: {message}", file=sys.stderr)
    return EXIT_USAGE


class _Refused(Exception):
    """A bad input, said in one line by run() (exit 2)."""


def _read_tracks(args, tracking):
    """(capture, frame, tracks, found, window, logs) from --tracking-file (and --robot-logs:
    the window the capture and the logs share); _Refused naming what is wrong."""
    try:
        capture = tracking.read_capture(args.tracking_file, args.layout)
        frame = tracking.arena_frame(capture, args.up, args.origin)
        tracks, found = tracking.tracks_from_capture(capture, frame,
                                                     markers_per_robot=args.markers_per_robot)
        start_utc = None
        if args.robot_logs or args.capture_start or args.capture_tz:
            start_utc = tracking.capture_start_utc(capture, args.capture_start, args.capture_tz)
        capture.start_utc = start_utc
        window = logs = None
        if args.robot_logs is not None:
            if start_utc is None:
                raise _Refused(f"{args.tracking_file}: the export does not say when it started "
                               "(Vicon and plain exports never do): give --capture-start, the "
                               "UTC time of its time 0, to line it up with --robot-logs")
            logs = tracking.read_robot_logs(args.robot_logs)
            span = (min(float(t.time_s[0]) for t in tracks),
                    max(float(t.time_s[-1]) for t in tracks))
            window = tracking.shared_window(start_utc, span, logs)
    except tracking.TrackingFormatError as exc:
        raise _Refused(str(exc)) from None
    except OSError as exc:
        raise _Refused(f"{args.tracking_file}: cannot read it ({exc.strerror or exc}); pass a "
                       "CSV export") from None
    if args.arena is not None:
        outside = tracking.positions_outside(tracks, args.arena)
        if outside:
            raise _Refused(f"{', '.join(outside[:5])} leave the {args.arena[0]:g} x "
                           f"{args.arena[1]:g} m arena: check --arena, --up and --origin (where "
                           "the arena's corner is in the capture's frame)")
        cx, cy, _ = args.cue
        if not (0 <= cx <= args.arena[0] and 0 <= cy <= args.arena[1]):
            raise _Refused(f"--cue centre ({cx:g}, {cy:g}) is outside the arena")
    return capture, frame, tracks, found, window, logs


def _figures(args, tracking, result, capture, frame, found, window, logs) -> dict:
    """What `kobot nas` reports: the summary of the NAS curve, the cue, the capture's frame and
    the window shared with the robots' logs."""
    from kobot.sim.metrics import STEADY_SAMPLES

    x, y, r = args.cue
    start_utc = capture.start_utc
    steady = args.steady or min(STEADY_SAMPLES, result.nas.size)
    figures = tracking.summary(result, args.smooth, steady)
    figures.update({"cue": {"x_m": x, "y_m": y, "radius_m": r}, "period_s": args.period,
                    "file": str(args.tracking_file)})
    figures["capture"] = {"layout": capture.layout, "what": capture.description,
                          "robots_from": found, "up": frame.up,
                          "origin": {"x_m": frame.origin_x_m, "y_m": frame.origin_y_m,
                                     "yaw_rad": frame.yaw_rad},
                          "start_text": capture.start_text,
                          "start_utc": tracking.iso(start_utc) if start_utc else None}
    if window is not None:
        t0, t1 = window
        figures["window"] = {"start_utc": tracking.iso(tracking.time_utc(start_utc, t0)),
                             "end_utc": tracking.iso(tracking.time_utc(start_utc, t1)),
                             "capture_t0_s": round(t0, 6), "capture_t1_s": round(t1, 6),
                             "duration_s": round(t1 - t0, 6),
                             "robot_logs": [lg.as_dict() for lg in logs]}
    return figures


def _warn(args, found, tracks, logs, figures) -> None:
    """Warnings on stderr: markers that are not whole robots, strays, robot clocks that
    stepped, untracked samples."""
    if found.get("rule") == "nearest-track":
        n, uneven = found.get("markers_per_robot"), found.get("seed_groups_not_whole_robots", 0)
        if n and uneven:
            print(f"kobot nas: warning: in the seed frame ({found['seed_time_s']:g} s), {uneven} "
                  f"group(s) of markers are not whole robots of {n} markers (a hidden marker or "
                  f"a stray): check the robot count ({len(tracks)})", file=sys.stderr)
        if found.get("stray_marker_fraction", 0.0) > 0.05:
            print(f"kobot nas: warning: {100 * found['stray_marker_fraction']:.1f} % of the "
                  "markers seen were near no robot (strays, or a robot that entered after the "
                  "first second)", file=sys.stderr)
    for lg in logs or ():
        if lg.clock_steps_s:
            print(f"kobot nas: warning: {lg.path}: the robot's wall clock stepped by "
                  + ", ".join(f"{v:+.3f} s" for v in lg.clock_steps_s[:3])
                  + " during a run (NTP setting it?); its span is taken as written",
                  file=sys.stderr)
    if figures["untracked_fraction"] > 0.01:
        print(f"kobot nas: warning: {100 * figures['untracked_fraction']:.1f} % of robot-samples "
              f"are untracked (gaps over {args.max_gap:g} s); they count as off the cue",
              file=sys.stderr)


def _write_out(args, tracking, result, figures) -> None:
    """--out: the NAS curve as CSV and PNG, the figures as JSON; _Refused when it cannot."""
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        name = args.tracking_file.stem
        tracking.write_csv(args.out / f"nas_{name}.csv", result, args.label, args.smooth)
        tracking.plot(args.out / f"nas_{name}.png", result, args.label, args.smooth,
                      f"{name}: NAS of {len(result.robots)} tracked robots")
        (args.out / f"nas_{name}.json").write_text(json.dumps(figures, indent=2) + "\n")
    except OSError as exc:
        raise _Refused(f"--out {args.out}: cannot write there ({exc.strerror or exc})") from None


def _print_summary(args, capture, found, window, logs, figures) -> None:
    print(f"{capture.description}: {figures['robots']} robots ({found['rule']})")
    if window is not None:
        w = figures["window"]
        print(f"capture and {len(logs)} robot logs share {w['start_utc']} .. {w['end_utc']}"
              f" ({w['duration_s']:g} s); only that window is scored")
    ss = figures["steady_state_s"]
    print(f"{figures['robots']} robots, {figures['samples']} samples every {args.period:g} s "
          f"over {figures['duration_s']:g} s")
    print(f"NAS mean {figures['nas_mean']:.3f}, last 10 % {figures['nas_final']:.3f}, "
          + ("steady from " + f"{ss:g} s" if ss is not None else "not settled"))


def run(args) -> int:
    from kobot.sim import tracking

    if not args.label.replace("_", "").replace("-", "").isalnum():
        return _fail(f"--label must be letters, digits, '-' or '_' (got {args.label!r})")
    try:
        capture, frame, tracks, found, window, logs = _read_tracks(args, tracking)
        x, y, r = args.cue
        try:
            result = tracking.score(tracks, (x, y), r, period_s=args.period,
                                    max_gap_s=args.max_gap, window_s=window)
        except ValueError as exc:
            raise _Refused(f"{args.tracking_file}: {exc}") from None
        figures = _figures(args, tracking, result, capture, frame, found, window, logs)
        _warn(args, found, tracks, logs, figures)
        if args.out is not None:
            _write_out(args, tracking, result, figures)
    except _Refused as exc:
        return _fail(str(exc))
    if args.json:
        print(json.dumps({**figures, "version": kobot_version()}))
    else:
        _print_summary(args, capture, found, window, logs, figures)
    return 0
