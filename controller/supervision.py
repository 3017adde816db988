"""A robot's end of the supervision channel: its status out, a supervisor's commands in.

Every robot that runs `kobot run` sends a status datagram at ``STATUS_PERIOD_S`` (1 Hz) and
listens for commands from a supervisor (`kobot swarm` on a laptop); the datagrams, signed with
the swarm key, are kobot.controller.supervision_wire's. What a RobotController shows and obeys
through this agent is kobot.controller.supervised_controller.

Commands (body ``{"robot": ID, "session": S, "op": OP, "args": {...}}``):

- ``start`` / ``resume``: drive the behaviour; ``stop``: motors stopped, learning state saved,
  the robot then holds still (it stays reachable); ``pause``: motors stopped, the behaviour's
  state kept as it is; ``save``: write the learning state now;
- ``set`` with ``args = {"params": {NAME: VALUE, ...}}``: behaviour parameters, validated
  against ``BehaviourParams`` as one change (all or none) and applied between two control
  cycles; a change that would reshape the Q-table (the action set, the landmark count) is
  refused; ``args = {"reset": true}`` returns to the config's values (`set --reset`);
- ``fetch`` with ``args = {"file": "log" | "state" | "config", "offset": N}``: a chunk of the
  robot's file (the config without its swarm key), for ``kobot swarm collect``; with
  ``"stream": true`` the ack carries instead a one-time ticket for the robot's TCP file server,
  which sends ``[offset, size)`` and a signed SHA-256 of the whole file
  (kobot.controller.transfer): what `collect` uses, at the link's speed;
- ``ping``: nothing; its signed ack (echoing the command's fresh sequence number) is how a
  supervisor verifies that a status came from the live robot at that address, not a recording
  (kobot.cli.supervisor).

Replay protection: a robot accepts a command only when its sequence number is above the last one
it accepted from that supervisor *and* it names the robot's current ``session`` (a random number
drawn when `kobot run` starts, sent in every status). A command recorded before a robot
restarted therefore names a dead session and is refused, without the robot having to persist
anything. The exact duplicate of the last command accepted from a supervisor (a retry after a
lost ack) is answered with the same ack again and not applied twice: commands are idempotent.
A robot remembers ``MAX_SUPERVISORS`` supervisors (each `kobot swarm` run is one, with a random
ID); of those it forgot it keeps the highest sequence, refuses any unknown supervisor's command
at or below it, and says it in its status (``command_floor``), so a supervisor whose clock is
behind (a second laptop without NTP) starts its sequence above it before its first command.

A robot never raises on what it receives: every refusal is counted by reason in
``SupervisionStats.refused`` and reported in the status.

Under flood (anyone on the network can send junk to the port, keyless): the control loop calls
``poll`` once per cycle (it drains the socket until it is empty or ``POLL_BUDGET_S`` is spent)
and sleeps between cycles in ``wait``, which drains the socket as datagrams arrive, so the
kernel's buffer does not fill while the loop sleeps and a signed ``stop`` is acted on as soon as
it arrives. Before any MAC a datagram must pass the cheap checks: its size, magic, version, kind
(a robot takes commands only) and length field; then its source *address* (not port: rotating
ports gains nothing) must be under ``RATE_PER_SOURCE_PER_S``, all sources together under
``RATE_TOTAL_PER_S`` (``rate_limited``), and the cycle's MAC budget must not be spent
(``MACS_PER_POLL``; supervisor IDs this robot has not accepted a command from draw on a smaller
share, ``MACS_PER_POLL_NEWCOMERS``, so forged headers naming random IDs cannot use up what a
known supervisor needs; ``over_budget``). The kernel's own drops on a full buffer are read from
``SO_RXQ_OVFL`` and reported as ``kernel_drops``. The supervisor repeats a command until it is
acknowledged (kobot.cli.supervisor), so one dropped datagram costs one retry, not the command.
"""

from __future__ import annotations

import base64
import errno
import os
import secrets
import socket
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from kobot.controller.config import check_swarm_key
from kobot.controller.ratelimit import RateLimiter, drain_while_waiting
from kobot.controller.supervision_wire import (
    FILES,
    KIND_ACK,
    KIND_COMMAND,
    KIND_STATUS,
    MAX_DATAGRAM_BYTES,
    OPS,
    REFUSAL_REASONS,
    STATUS_VERSION,
    Refused,
    decode,
    encode,
    precheck,
)

FETCH_CHUNK_BYTES = 2048           # raw bytes per fetched chunk (base64 in the ack: 2 732)
STATUS_PERIOD_S = 1.0
MAX_SUPERVISORS = 16               # per-supervisor sequence state kept (least recently used out)
POLL_BUDGET_S = 0.01               # time a cycle's poll may spend draining the socket
RATE_PER_SOURCE_PER_S = 200.0      # datagrams past the cheap checks, per source address ...
RATE_BURST = 200.0                 # ... (token bucket; a collect's chunks fit under it)
RATE_TOTAL_PER_S = 1000.0          # ... and from every source together
MACS_PER_POLL = 64                 # MACs one poll (or one wait slice) may compute in all ...
MACS_PER_POLL_NEWCOMERS = 16       # ... of which for supervisor IDs not yet known
MAX_SOURCES = 1024                 # per-address rate state kept
SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40)  # Linux <asm-generic/socket.h>
_RECV_BUFFER_BYTES = 1 << 20


class Supervised(Protocol):
    """What the agent needs of a robot's control loop (RobotController's adapter)."""

    def status_fields(self) -> dict: ...
    def stop_motors(self) -> bool: ...
    def save(self) -> None: ...
    def set_params(self, values: dict[str, Any]) -> None: ...   # ValueError/KeyError refuse
    # optional: def reset_params(self) -> None (`set` with args {"reset": true})
    def file_path(self, name: str) -> Path | None: ...


@dataclass
class SupervisionStats:
    commands_applied: int = 0
    duplicates_answered: int = 0
    received: int = 0
    kernel_drops: int = 0      # datagrams the kernel dropped on a full buffer (SO_RXQ_OVFL)
    budget_exhausted: int = 0  # drains that stopped on their time budget with data queued
    status_sent: int = 0
    status_bytes: int = 0
    send_errors: int = 0
    refused: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REFUSAL_REASONS, 0))

    @property
    def refused_total(self) -> int:
        return sum(self.refused.values())


def redacted_config(text: str) -> str:
    """The config file's text without the swarm key (it never leaves the robot).

    The key is found by parsing the file (whatever TOML spelling holds it: a table, a dotted or
    quoted key, an inline table) and every occurrence of its value is replaced; ValueError when
    the file does not parse or the key's digits would still be in the text, so that the caller
    refuses to send it rather than risk the key."""
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    import re

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"the config does not parse ({exc})") from None
    swarm = data.get("swarm") if isinstance(data.get("swarm"), dict) else {}
    key = swarm.get("key_hex")
    out = text
    if isinstance(key, str) and key.strip():
        out = re.sub(re.escape(key.strip()), "<redacted>", out, flags=re.IGNORECASE)
        digits = re.sub(r"[^0-9a-f]", "", key.lower())
        if len(digits) >= 16 and digits in re.sub(r"[^0-9a-f]", "", out.lower()):
            raise ValueError("the swarm key is written in a form that cannot be redacted")
    return out


class SupervisionAgent:
    """A robot's end of the supervision channel; call ``poll()`` once per control cycle.

    It owns the robot's run state (``running``, ``paused``, ``stopped``); the control loop
    drives the behaviour only while it is ``running`` and otherwise holds the tracks still.
    Commands are applied inside ``poll``, i.e. between two cycles. ``poll`` never blocks and
    never raises on network trouble or hostile input.
    """

    def __init__(self, robot_id: int, key: bytes, robot: Supervised, *, port: int,
                 bind_address: str = "", status_destinations: list[tuple[str, int]],
                 broadcast: bool = True, start_running: bool = True,
                 status_period_s: float = STATUS_PERIOD_S, clock: Callable[[], float] = time.monotonic,
                 session: int | None = None, on_event: Callable[[str], None] | None = None):
        if not 0 <= robot_id <= 0xFFFE:
            raise ValueError(f"robot_id {robot_id} outside 0..65534")
        self.robot_id = robot_id
        self._key = check_swarm_key(key)
        self.robot = robot
        self.run_state = "running" if start_running else "stopped"
        self.session = secrets.randbits(32) if session is None else session
        self.status_destinations = list(status_destinations)
        self.status_period_s = status_period_s
        self.stats = SupervisionStats()
        self._clock = clock
        self._started = clock()
        self._next_status = clock()
        self._sequence = time.time_ns() // 1000
        self._last: OrderedDict[int, tuple[int, bytes, bytes]] = OrderedDict()  # sid -> seq, raw, ack
        self._forgotten_max_sequence = -1
        self._on_event = on_event or (lambda message: None)
        self._bind_address = bind_address
        self._file_server = None
        self._limiter = RateLimiter(RATE_PER_SOURCE_PER_S, RATE_BURST,
                                    total_per_s=RATE_TOTAL_PER_S, max_sources=MAX_SOURCES)
        self._macs_left = MACS_PER_POLL
        self._newcomer_macs_left = MACS_PER_POLL_NEWCOMERS
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:  # room for what arrives during a cycle; the kernel's drop count with each
                self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _RECV_BUFFER_BYTES)
                self._sock.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)
                self._rxq_ovfl = True
            except OSError:
                self._rxq_ovfl = False
            if broadcast:
                self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
            self._sock.bind((bind_address, port))
        except OSError as exc:
            self._sock.close()
            if exc.errno == errno.EADDRINUSE:
                raise OSError(exc.errno, f"UDP port {port} (supervision) is already in use; "
                              "stop the other controller or set swarm.supervision_port") from None
            raise
        self._sock.setblocking(False)

    @property
    def address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    @property
    def uptime_s(self) -> float:
        return self._clock() - self._started

    def close(self) -> None:
        self._sock.close()
        if self._file_server is not None:
            self._file_server.close()
            self._file_server = None

    # -- the control loop's calls
    def poll(self, budget_s: float = POLL_BUDGET_S) -> None:
        """Once per control cycle: drain the socket (until it is empty or ``budget_s`` is
        spent), answer the commands, send the status when it is due. A new cycle's MAC budget
        starts here."""
        self._macs_left = MACS_PER_POLL
        self._newcomer_macs_left = MACS_PER_POLL_NEWCOMERS
        self._drain(time.monotonic() + budget_s)
        now = self._clock()
        if now >= self._next_status:
            self._next_status = now + self.status_period_s
            self.send_status()

    def wait(self, timeout_s: float, stop_event=None) -> None:
        """Sleep ``timeout_s`` between two cycles, draining the socket and answering commands
        as they arrive (so a flood cannot fill the socket's buffer while the loop sleeps and a
        ``stop`` is acted on at once). Returns early when ``stop_event`` is set."""
        drain_while_waiting([self], timeout_s, stop_event)

    def fileno(self) -> int:
        return self._sock.fileno()

    def drain_ready(self) -> None:
        """Read what arrived (``drain_while_waiting`` calls this between cycles)."""
        self._drain(time.monotonic() + POLL_BUDGET_S)

    def _drain(self, t_end: float) -> None:
        sock = self._sock
        cmsg_space = socket.CMSG_SPACE(4) if self._rxq_ovfl else 0
        n = 0
        while True:
            if n and (n & 15) == 0 and time.monotonic() > t_end:
                self.stats.budget_exhausted += 1
                return
            n += 1
            try:
                if cmsg_space:
                    data, ancdata, _flags, addr = sock.recvmsg(MAX_DATAGRAM_BYTES + 1, cmsg_space)
                    for level, kind, value in ancdata:
                        if level == socket.SOL_SOCKET and kind == SO_RXQ_OVFL and len(value) >= 4:
                            # the kernel's running count of drops on this socket
                            self.stats.kernel_drops = int.from_bytes(value[:4], "little")
                else:
                    data, addr = sock.recvfrom(MAX_DATAGRAM_BYTES + 1)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                continue
            reply = self.receive(data, addr)
            if reply is not None:
                self._send(reply, addr)

    def receive(self, data: bytes, addr) -> bytes | None:
        """One datagram from the network: the cheap checks (size, magic, version, kind, length;
        then the source address' rate and the cycle's MAC budget, which known supervisors and
        newcomers draw from separately) before any MAC, then ``handle``."""
        self.stats.received += 1
        reason = precheck(data)
        if reason is not None:
            if reason != "not_command":   # another robot's status or ack on a shared port
                self.stats.refused[reason] += 1
            return None
        sender = int.from_bytes(data[6:8], "little")
        known = sender in self._last
        source = addr[0] if isinstance(addr, tuple) else addr
        if not (self._limiter.allow_source_only(source) if known
                else self._limiter.allow(source)):
            self.stats.refused["rate_limited"] += 1
            return None
        if known and self._macs_left > 0:
            self._macs_left -= 1
        elif not known and self._newcomer_macs_left > 0 and self._macs_left > 0:
            self._newcomer_macs_left -= 1
            self._macs_left -= 1
        else:
            self.stats.refused["over_budget"] += 1
            return None
        return self.handle(data)

    def send_status(self) -> None:
        data = encode(self._key, KIND_STATUS, self.robot_id, self._next_sequence(),
                      self.status_body())
        for dest in self.status_destinations:
            if self._send(data, dest):
                self.stats.status_sent += 1
                self.stats.status_bytes += len(data)

    def status_body(self) -> dict:
        body = {"status_version": STATUS_VERSION, "robot": self.robot_id,
                "session": self.session, "run": self.run_state,
                "uptime_s": round(self.uptime_s, 1)}
        try:
            body.update(self.robot.status_fields())
        except Exception as exc:  # noqa: BLE001 - a status must go out even if a field fails
            body["status_error"] = type(exc).__name__
        if self.run_state != "running":
            body["mode"] = self.run_state
        body["refused"] = {k: v for k, v in self.stats.refused.items() if v}
        body["kernel_drops"] = self.stats.kernel_drops
        body["commands_applied"] = self.stats.commands_applied
        if self._forgotten_max_sequence >= 0:
            # what a supervisor this robot does not remember must start above (its own clock
            # may be behind the forgotten ones'): kobot swarm reads it before its first command
            body["command_floor"] = self._forgotten_max_sequence
        return body

    # -- commands
    def handle(self, data: bytes) -> bytes | None:
        """The ack to send for one received datagram, or None (refused, or not a command)."""
        try:
            msg = decode(self._key, data)
        except Refused as r:
            self.stats.refused[r.reason] += 1
            return None
        except Exception:  # noqa: BLE001 - hostile input must never end the robot
            self.stats.refused["garbage"] += 1
            return None
        if msg.kind != KIND_COMMAND:
            return None           # another robot's status or ack on a shared port
        body = msg.body
        if body.get("robot") != self.robot_id:
            return None           # for another robot (a broadcast command names each target)
        last = self._last.get(msg.sender)
        if last is None and msg.sequence <= self._forgotten_max_sequence:
            # a supervisor this robot no longer remembers: nothing at or below the highest
            # sequence it forgot may pass (else 16 other supervisors would reopen a replay)
            self.stats.refused["replayed"] += 1
            return None
        if last is not None:
            last_seq, last_raw, last_ack = last
            if msg.sequence == last_seq and msg.raw == last_raw:
                self.stats.duplicates_answered += 1
                return last_ack
            if msg.sequence <= last_seq:
                self.stats.refused["replayed"] += 1
                return None
        if body.get("session") != self.session:
            self.stats.refused["wrong_session"] += 1
            return None
        try:
            result = self._apply(body)
            ok, error = True, ""
        except Refused as r:
            self.stats.refused[r.reason] += 1
            result, ok, error = {}, False, f"{r.reason}: {r.detail}" if r.detail else r.reason
        except Exception as exc:  # noqa: BLE001 - a signed but absurd command never ends the robot
            self.stats.refused["malformed"] += 1
            result, ok, error = {}, False, f"malformed: {type(exc).__name__}"
        # A signed, fresh command was decided (applied or refused by rule): remember it so
        # neither it nor anything older is acted on again.
        ack = encode(self._key, KIND_ACK, self.robot_id, self._next_sequence(),
                     {"robot": self.robot_id, "session": self.session, "ack": msg.sequence,
                      "supervisor": msg.sender, "ok": ok, "error": error,
                      "run": self.run_state, **result})
        self._last[msg.sender] = (msg.sequence, msg.raw, ack)
        self._last.move_to_end(msg.sender)
        while len(self._last) > MAX_SUPERVISORS:
            _sid, (forgotten_seq, _raw, _ack) = self._last.popitem(last=False)
            self._forgotten_max_sequence = max(self._forgotten_max_sequence, forgotten_seq)
        return ack

    def _apply(self, body: dict) -> dict:
        op = body.get("op")
        args = body.get("args", {})
        if not isinstance(op, str) or op not in OPS:
            raise Refused("unknown_op", f"{op!r}")
        if not isinstance(args, dict):
            raise Refused("malformed", "args must be an object")
        if op == "fetch":
            return self._fetch(args)
        if op == "ping":     # a supervisor's challenge: the signed ack is the answer
            return {}
        if op in ("start", "resume"):
            if self.run_state != "running":
                self._on_event(f"{op}: running")
            self.run_state = "running"
        elif op == "pause":
            self.robot.stop_motors()
            if self.run_state == "running":
                self._on_event("pause: motors stopped, behaviour state kept")
                self.run_state = "paused"
        elif op == "stop":
            self.robot.stop_motors()
            self._save()
            if self.run_state != "stopped":
                self._on_event("stop: motors stopped, state saved")
            self.run_state = "stopped"
        elif op == "save":
            self._save()
        elif op == "set" and args.get("reset") is True:
            reset = getattr(self.robot, "reset_params", None)
            if reset is None:
                raise Refused("unknown_op", "this robot cannot reset its parameters")
            reset()
            self._on_event("set --reset: the config's parameters")
        elif op == "set":
            values = args.get("params")
            if not isinstance(values, dict) or not values:
                raise Refused("malformed", "set needs args.params, a non-empty object")
            try:
                self.robot.set_params(values)
            except KeyError as exc:
                raise Refused("unknown_param", str(exc.args[0] if exc.args else exc)) from None
            except (ValueError, TypeError, OverflowError) as exc:
                raise Refused("bad_value", str(exc)) from None
            self._on_event("set " + ", ".join(f"{k}={v}" for k, v in sorted(values.items())))
        self.stats.commands_applied += 1
        return {}

    def _save(self) -> None:
        try:
            self.robot.save()
        except OSError as exc:   # the robot's own retry logic keeps the learning in memory
            self._on_event(f"save failed: {exc}")

    def _fetch(self, args: dict) -> dict:
        name, offset = args.get("file"), args.get("offset", 0)
        if name not in FILES or not isinstance(offset, int) or isinstance(offset, bool) \
                or offset < 0:
            raise Refused("bad_value", "fetch needs file in log/state/config and offset >= 0")
        path = self.robot.file_path(name)
        if path is None:
            return {"file": name, "offset": offset, "data": "", "eof": True, "missing": True}
        from kobot.controller.config import MAX_CONFIG_BYTES
        from kobot.controller.safefile import open_regular_file, read_regular_file

        try:
            if name == "config":
                try:
                    text = read_regular_file(path, MAX_CONFIG_BYTES).decode("utf-8")
                    blob = redacted_config(text).encode("utf-8")
                except ValueError as exc:   # UnicodeDecodeError too
                    return {"file": name, "offset": offset, "data": "", "eof": True,
                            "missing": True, "reason": f"{exc}; copy it with scp instead"}
                if args.get("stream") is True:
                    return {"file": name, **self._files().open_ticket(blob=blob, offset=offset)}
                chunk, size = blob[offset:offset + FETCH_CHUNK_BYTES], len(blob)
            elif args.get("stream") is True:
                # the bytes go over TCP from the file server's thread (kobot.controller.transfer)
                return {"file": name, **self._files().open_ticket(path=Path(path), offset=offset)}
            else:   # never a FIFO or a link to /dev/zero: a chunk at an offset of a real file
                fd, size = open_regular_file(path)
                try:
                    chunk = os.pread(fd, FETCH_CHUNK_BYTES, min(offset, size))
                finally:
                    os.close(fd)
        except OSError as exc:
            return {"file": name, "offset": offset, "data": "", "eof": True,
                    "missing": True, "reason": exc.strerror or str(exc)}
        return {"file": name, "offset": offset, "size": size,
                "data": base64.b64encode(chunk).decode("ascii"),
                "eof": offset + len(chunk) >= size}

    def _files(self):
        """The file server of `collect`'s streams, started at the first one."""
        if self._file_server is None:
            from kobot.controller.transfer import FileServer

            self._file_server = FileServer(self._key, bind_address=self._bind_address)
        return self._file_server

    # -- plumbing
    def _next_sequence(self) -> int:
        self._sequence += 1
        return self._sequence

    def _send(self, data: bytes, dest) -> bool:
        try:
            self._sock.sendto(data, dest)
            return True
        except OSError:
            self.stats.send_errors += 1
            return False
