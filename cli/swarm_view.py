"""One robot's status as the supervisor's views show it (`kobot swarm status`, `watch`, the
dashboard): every cell a string, whatever the robot sent.

A robot's status is whatever its `kobot run` put in it: a robot waiting for ``start`` or just
restarted has no floor reading yet (``"floor": null``), one without a battery monitor sends no
``battery_v``, a degraded one reports ``status_error`` or bus errors, an older controller sends
fewer fields and a newer one fields and types this laptop does not know. Every cell here is
built by a formatter that takes any JSON value: a number that is not a finite number shows as
``-``, a count that is not a count as ``?``, a field that is absent as ``-``. Nothing a robot
sends can stop a view; unknown fields are ignored, and a status version newer than this
laptop's is named in the ``note`` column.
"""

from __future__ import annotations

import math
from typing import Any

from kobot.controller.supervision_wire import STATUS_VERSION

#: what a view shows for a value the robot did not send or that is not a number
MISSING = "-"
UNKNOWN = "?"

#: (key, header) of every column, in order; the dashboard and watch show them all, status too
COLUMNS = (
    ("robot", "robot"), ("link", "link"), ("algo", "algo"), ("run", "run"), ("mode", "mode"),
    ("cue", "cue"), ("floor", "floor"), ("battery", "battery"), ("q_updates", "Q updates"),
    ("shares", "shares"), ("failed", "failed"), ("bus_errors", "bus err"),
    ("refused", "refused"), ("firmware", "fw"), ("uptime", "uptime"), ("age", "age"),
    ("note", "note"),
)


def _finite(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def number(value: Any, fmt: str = ".1f", unit: str = "") -> str:
    """A finite number formatted, else ``-`` (null, absent, NaN, a string, an object)."""
    v = _finite(value)
    if v is None:
        return MISSING
    return f"{v:{fmt}}{unit}"


def count(value: Any) -> str:
    """A count: an integer (or a whole float) as it is; ``-`` when absent, ``?`` otherwise."""
    if value is None:
        return MISSING
    v = _finite(value)
    if v is None or not v.is_integer():
        return UNKNOWN
    return str(int(v))


def total(value: Any) -> str:
    """The sum of a table of counts (``{"crc": 1, "io": 2}``); ``-`` absent, ``?`` not counts."""
    if value is None:
        return MISSING
    if not isinstance(value, dict):
        return count(value)
    numbers = [_finite(v) for v in value.values()]
    if any(v is None for v in numbers):
        return UNKNOWN
    return str(int(sum(numbers)))


def text(value: Any, width: int = 12) -> str:
    """A short text field: strings as they are (cut to ``width``), anything else ``?``."""
    if value is None:
        return MISSING
    if isinstance(value, str):
        return value[:width] if value else MISSING
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return str(value)
    return UNKNOWN


def yes_no(value: Any) -> str:
    if value is None:
        return MISSING
    return "yes" if value is True else ("no" if value is False else UNKNOWN)


def firmware(value: Any) -> str:
    """``{"llc": "2.0.1", "rnb": null}`` -> ``2.0.1/-``."""
    if value is None:
        return MISSING
    if not isinstance(value, dict):
        return text(value)
    return "/".join(text(v, 10) for v in value.values()) or MISSING


def status_version(status: dict) -> int | None:
    """The status' version: 1 for a status without one (the first controllers), None for a
    value that is not a version number."""
    v = status.get("status_version", 1)
    return v if isinstance(v, int) and not isinstance(v, bool) and v >= 1 else None


def note(status: dict, restarts: int = 0) -> str:
    """What the view should say besides the columns: waiting, restarted, degraded, version."""
    parts = []
    version = status_version(status)
    if version is None:
        parts.append("status version unreadable")
    elif version > STATUS_VERSION:
        parts.append(f"status v{version} (newer than this kobot's v{STATUS_VERSION}: update it)")
    elif version < STATUS_VERSION:
        parts.append(f"status v{version} (older controller)")
    if status.get("run") == "stopped" and not status.get("cycles"):
        parts.append("waiting for start")
    if restarts:
        parts.append(f"restarted{'' if restarts == 1 else f' x{restarts}'}")
    if status.get("status_error"):
        parts.append(f"status error: {text(status.get('status_error'), 24)}")
    missing = [name for name in ("floor", "pose") if name in status and status[name] is None]
    if missing and status.get("run") == "running":
        parts.append("no " + "/".join(missing) + " yet")
    return "; ".join(parts)


def row(robot_id: Any, status: Any, *, age_s: float, stale: bool, restarts: int = 0) -> dict:
    """Every column of one robot as a string (keys of COLUMNS)."""
    s = status if isinstance(status, dict) else {}
    uptime = _finite(s.get("uptime_s"))
    return {
        "robot": str(robot_id),
        "link": "STALE" if stale else "ok",
        "algo": text(s.get("algo"), 8),
        "run": text(s.get("run"), 8),
        "mode": text(s.get("mode"), 8),
        "cue": yes_no(s.get("on_cue")),
        "floor": number(s.get("floor"), ".1f"),
        "battery": number(s.get("battery_v"), ".2f", " V"),
        "q_updates": count(s.get("q_updates")),
        "shares": count(s.get("shares")),
        "failed": count(s.get("cycles_failed")),
        "bus_errors": total(s.get("bus_errors")),
        "refused": total(s.get("refused")),
        "firmware": firmware(s.get("firmware")),
        "uptime": MISSING if uptime is None else f"{uptime:.0f} s",
        "age": number(age_s, ".1f", " s"),
        "note": note(s, restarts) if isinstance(status, dict) else "status is not an object",
    }


def view_row(robot_id: int, view, now: float, stale_s: float) -> dict:
    """``row`` of a kobot.cli.supervisor.RobotView."""
    age = view.age_s(now)
    # a robot that has not answered a challenge yet may be a recording: stale until it does
    stale = age > stale_s or not getattr(view, "verified", True)
    return row(robot_id, view.status, age_s=age, stale=stale,
               restarts=getattr(view, "restarts", 0))


def status_line(cells: dict) -> str:
    """One robot on one line (`kobot swarm status`)."""
    line = (f"robot {cells['robot']:>3}  {cells['link']:<5} {cells['algo']:<8} {cells['run']:<8} "
            f"{cells['mode']:<8} cue={cells['cue']:<3} floor={cells['floor']:>5} "
            f"batt={cells['battery']:>6} q_updates={cells['q_updates']} shares={cells['shares']} "
            f"failed={cells['failed']} bus_err={cells['bus_errors']} fw={cells['firmware']} "
            f"up={cells['uptime'].replace(' ', '')} age={cells['age'].replace(' ', '')}")
    return line + (f"  ({cells['note']})" if cells["note"] else "")
