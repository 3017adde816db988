"""Supervising a swarm: status datagrams from each robot, authenticated commands to it.

Every robot that runs `kobot run` sends a status datagram at ``STATUS_PERIOD_S`` (1 Hz) and
listens for commands from a supervisor (`kobot swarm` on a laptop). Both directions are signed
with the swarm key (HMAC-SHA256, as the Q-table datagrams), so only a holder of the key can
see a robot's state as genuine or tell it what to do.

Datagram (all integers little-endian)::

    offset size  field
    0      4     magic      b"KSV\\x00"
    4      1     version    1
    5      1     kind       1 status, 2 command, 3 ack
    6      2     sender     robot ID (status, ack) or supervisor ID (command)
    8      8     sequence   uint64, strictly increasing per sender
    16     2     length     n, bytes of the JSON body
    18     n     body       UTF-8 JSON object
    18+n   32    mac        HMAC-SHA256(swarm key, bytes 0 .. 18+n)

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
import hashlib
import hmac
import json
import math
import os
import secrets
import socket
import struct
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from kobot.controller.config import check_swarm_key
from kobot.controller.ratelimit import RateLimiter, drain_while_waiting

MAGIC = b"KSV\x00"
VERSION = 1
#: the status body's own version (its ``status_version`` field; a status without one is 1):
#: 2 added ``status_version`` itself, ``run_id`` and ``version`` (the controller's kobot version)
STATUS_VERSION = 2
KIND_STATUS = 1
KIND_COMMAND = 2
KIND_ACK = 3
HEADER = struct.Struct("<4sBBHQH")
HEADER_BYTES = HEADER.size  # 18
MAC_BYTES = 32
MAX_DATAGRAM_BYTES = 4096
MAX_BODY_BYTES = MAX_DATAGRAM_BYTES - HEADER_BYTES - MAC_BYTES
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
SUPERVISOR_ID_MAX = 0xFFFF
WORLD_SENDER = 0xFFFF             # an emulator's ground-truth status (never a robot ID)

OPS = ("start", "stop", "pause", "resume", "save", "set", "fetch", "ping")
FILES = ("log", "state", "config")
MODES = ("walking", "acting", "waiting", "stopped", "paused")
RUN_STATES = ("running", "paused", "stopped")

REFUSAL_REASONS = (
    "garbage",         # wrong magic, version or kind, or undecodable
    "truncated",       # shorter than its header + MAC, or than its own length field
    "oversize",        # longer than MAX_DATAGRAM_BYTES
    "bad_mac",         # not signed with our swarm key
    "malformed",       # signed, but the body is not the documented JSON
    "replayed",        # sequence at or below the last accepted from that supervisor
    "wrong_session",   # addressed to an earlier run of this robot
    "unknown_op",      # an operation this robot does not know
    "unknown_param",   # `set` of a parameter BehaviourParams does not have
    "bad_value",       # `set` out of range or of the wrong type, or a bad fetch
    "rate_limited",    # more datagrams past the cheap checks than a supervisor sends, from
                       # one source address or from all together (dropped before the MAC)
    "over_budget",     # the poll's MAC budget was spent (dropped before the MAC)
)


class Refused(Exception):
    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason
        self.detail = detail


@dataclass(frozen=True)
class Datagram:
    kind: int
    sender: int
    sequence: int
    body: dict
    raw: bytes


_check_key = check_swarm_key  # one rule for every signed channel (kobot.controller.config)


def encode(key: bytes, kind: int, sender: int, sequence: int, body: dict) -> bytes:
    """One signed datagram; ValueError when it would not fit or a field is out of range."""
    key = _check_key(key)
    if kind not in (KIND_STATUS, KIND_COMMAND, KIND_ACK):
        raise ValueError(f"unknown datagram kind {kind}")
    if not 0 <= sender <= 0xFFFF or not 0 <= sequence < 2 ** 64:
        raise ValueError("sender must fit in uint16 and sequence in uint64")
    payload = json.dumps(body, separators=(",", ":"), allow_nan=False).encode("utf-8")
    if len(payload) > MAX_BODY_BYTES:
        raise ValueError(f"the body is {len(payload)} bytes, over {MAX_BODY_BYTES}")
    head = HEADER.pack(MAGIC, VERSION, kind, sender, sequence, len(payload)) + payload
    return head + hmac.new(key, head, hashlib.sha256).digest()


def precheck(data: bytes, kinds: tuple[int, ...] = (KIND_COMMAND,)) -> str | None:
    """What is wrong with a datagram by its size and header alone (no MAC, no parsing beyond
    the fixed header): a refusal reason, ``"not_command"`` for a well-formed datagram of a kind
    not in ``kinds``, or None when it may be worth a MAC."""
    n = len(data)
    if n > MAX_DATAGRAM_BYTES:
        return "oversize"
    if n < HEADER_BYTES + MAC_BYTES:
        return "truncated"
    if data[:4] != MAGIC or data[4] != VERSION or data[5] not in (KIND_STATUS, KIND_COMMAND,
                                                                  KIND_ACK):
        return "garbage"
    length = int.from_bytes(data[16:18], "little")
    if n != HEADER_BYTES + length + MAC_BYTES:
        return "truncated" if n < HEADER_BYTES + length + MAC_BYTES else "malformed"
    if data[5] not in kinds:
        return "not_command"
    return None


def decode(key: bytes, data: bytes) -> Datagram:
    """Verify and parse one datagram; raises Refused(reason) for anything unacceptable."""
    n = len(data)
    if n > MAX_DATAGRAM_BYTES:
        raise Refused("oversize")
    if n < HEADER_BYTES + MAC_BYTES:
        raise Refused("truncated")
    data = bytes(data)
    magic, version, kind, sender, sequence, length = HEADER.unpack_from(data)
    if magic != MAGIC or version != VERSION or kind not in (KIND_STATUS, KIND_COMMAND, KIND_ACK):
        raise Refused("garbage")
    if n != HEADER_BYTES + length + MAC_BYTES:
        raise Refused("truncated" if n < HEADER_BYTES + length + MAC_BYTES else "malformed")
    head, mac = data[:-MAC_BYTES], data[-MAC_BYTES:]
    if not hmac.compare_digest(hmac.new(key, head, hashlib.sha256).digest(), mac):
        raise Refused("bad_mac")
    try:
        body = json.loads(head[HEADER_BYTES:].decode("utf-8"),
                          parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise Refused("malformed", "the body is not JSON") from None
    if not isinstance(body, dict):
        raise Refused("malformed", "the body is not a JSON object")
    return Datagram(kind, sender, sequence, body, data)


# ------------------------------------------------------------------------------ robot side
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
        self._key = _check_key(key)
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


def load_swarm_settings(path: str | Path) -> tuple[bytes, int | None]:
    """(key, supervision port or None) from a TOML file's [swarm] table; ValueError names the
    problem."""
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib

    from kobot.controller.config import MAX_CONFIG_BYTES
    from kobot.controller.safefile import read_regular_file

    path = Path(path)
    try:
        data = tomllib.loads(read_regular_file(path, MAX_CONFIG_BYTES).decode("utf-8"))
    except FileNotFoundError:
        raise ValueError(f"--config {path}: no such file; copy a robot's config here or write a "
                         "swarm.toml with [swarm] key_hex = \"...\"") from None
    except OSError as exc:
        raise ValueError(f"--config {path}: cannot read it ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"--config {path}: cannot read it as TOML ({exc})") from None
    swarm = data.get("swarm")
    if not isinstance(swarm, dict) or not isinstance(swarm.get("key_hex"), str):
        raise ValueError(f"--config {path}: needs a [swarm] table with key_hex, the robots' key")
    try:
        key = bytes.fromhex(swarm["key_hex"])
    except ValueError:
        raise ValueError(f"--config {path}: swarm.key_hex is not hex") from None
    try:
        key = check_swarm_key(key)
    except ValueError as exc:
        raise ValueError(f"--config {path}: {exc}") from None
    if len(set(key)) == 1:   # the robots' config refuses such a key too
        raise ValueError(f"--config {path}: swarm.key_hex is one repeated byte, not a secret; "
                         "use the robots' key")
    port = swarm.get("supervision_port")
    if port is not None and (not isinstance(port, int) or not 1024 <= port <= 65535):
        raise ValueError(f"--config {path}: swarm.supervision_port must be 1024..65535")
    return key, port


def parse_param_value(text: str) -> Any:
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


def changed_params(params, values: dict[str, Any]):
    """``params`` (a BehaviourParams) with ``values`` applied as one change, validated.

    KeyError for a name BehaviourParams does not have; ValueError for a value of the wrong
    type, out of range, or one that would reshape the Q-table (the action set or the landmark
    count cannot change under a running robot's learning).
    """
    names = set(params.field_names())
    clean: dict[str, Any] = {}
    for raw_name, value in values.items():
        name = str(raw_name).replace("-", "_")
        if name not in names:
            raise KeyError(name)
        current = getattr(params, name)
        if isinstance(current, bool) or current is None and isinstance(value, bool):
            ok = isinstance(value, bool)
        elif isinstance(current, (int, float)) or current is None:
            try:
                ok = isinstance(value, (int, float)) and not isinstance(value, bool) \
                    and math.isfinite(value)
            except OverflowError:   # an integer beyond any float
                ok = False
        elif isinstance(current, str):
            ok = isinstance(value, str)
        elif isinstance(current, (tuple, list)):
            ok = isinstance(value, list) and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            value = tuple(float(v) for v in value) if ok else value
        else:
            ok = False
        if not ok:
            raise ValueError(f"{name} cannot be {value!r} (it is {type(current).__name__})")
        clean[name] = value
    new = params.replace(**clean)
    new.validate_for_robot()        # the Kobot-T's own limits (top speed, turn rate), too
    if (new.n_states, new.n_actions) != (params.n_states, params.n_actions):
        raise ValueError(", ".join(sorted(clean)) + " would change the Q-table's shape "
                         f"({params.n_states}x{params.n_actions}); restart the robot with it")
    return new


class ControllerSupervision:
    """What a RobotController shows and obeys through the agent (the `Supervised` protocol).

    The run loop hands it each cycle's record (``note``); the status is built from that, the
    controller's counters, the boards' identities read at start and an optional battery monitor.
    """

    def __init__(self, controller, *, profile: str = "robot", files: dict | None = None,
                 identities: dict | None = None, battery=None, base_params=None,
                 params_file: Path | None = None, overrides: dict | None = None):
        self.controller = controller
        self.profile = profile
        # `set` parameters are kept in params_file (kobot.controller.param_overrides) so that a
        # restart applies them again; base_params are the config's, what `set --reset` returns to
        self.base_params = base_params if base_params is not None else controller.params
        self.params_file = None if params_file is None else Path(params_file)
        self.overrides: dict[str, Any] = dict(overrides or {})
        self.files = {k: (None if v is None else Path(v)) for k, v in (files or {}).items()}
        self.identities = identities or {}
        self.battery = battery
        self.last = None
        self._battery_v = None
        self._battery_at = -math.inf

    def note(self, record) -> None:
        self.last = record

    def status_fields(self) -> dict:
        c = self.controller
        s = c.stats
        rec = self.last
        floor = float(rec.floor) if rec is not None and rec.ok else math.nan
        mode = "walking"
        if rec is not None and rec.ok:
            # the behaviour's modes: walk and turn (random walk, turning away), wait, goto (an
            # RL action or LBA's return, driven by odometry)
            mode = "waiting" if rec.waiting else ("acting" if rec.mode == "goto" else "walking")
        links = {"llc": c.llc.stats, "rnb": c.rnb.stats}
        body = {
            "algo": c.algo, "profile": self.profile, "mode": mode,
            "behaviour_state": rec.mode if rec is not None else "",
            "on_cue": bool(math.isfinite(floor) and floor > c.params.cue_threshold),
            "floor": None if not math.isfinite(floor) else round(floor, 1),
            "q_updates": s.q_updates, "shares": s.shares, "merged_entries": s.merged_entries,
            "cycles": s.cycles, "cycles_failed": s.failed_cycles, "saves": s.saves,
            "bus_errors": {name: st.crc_errors + st.io_errors + getattr(st, "timeouts", 0)
                           for name, st in links.items()},
            "firmware": {k: v.get("firmware") for k, v in self.identities.items()},
            "layout_hash": {k: v.get("layout_hash") for k, v in self.identities.items()},
            "pose": None if rec is None or not rec.ok else
            [round(rec.x_m, 3), round(rec.y_m, 3), round(rec.theta_rad, 3)],
            "params_set": self.overrides,
        }
        stamp = getattr(c, "stamp", None)
        if stamp is not None:
            body["run_id"] = stamp.run_id
            body["version"] = stamp.version
        battery_v = self._read_battery()
        if battery_v is not None:
            body["battery_v"] = round(battery_v, 3)
        return body

    def _read_battery(self):
        if self.battery is None:
            return None
        now = time.monotonic()
        if now - self._battery_at > 5.0:          # an I2C read every 5 s is plenty for a LiPo
            self._battery_at = now
            try:
                self._battery_v = float(self.battery.read().bus_voltage_v)
            except (OSError, ValueError, AttributeError):
                self._battery_v = None
        return self._battery_v

    def stop_motors(self) -> bool:
        return self.controller.stop_motors()

    def save(self) -> None:
        self.controller.save()

    def set_params(self, values: dict[str, Any]) -> None:
        c = self.controller
        new = changed_params(c.params, values)
        c.params = new
        c.params_record = new.to_record()
        for name in values:
            value = getattr(new, str(name).replace("-", "_"))
            self.overrides[str(name).replace("-", "_")] = \
                list(value) if isinstance(value, tuple) else value
        self._keep_overrides()
        # the cycle log records when the experiment's parameters changed
        c.log_event("set", params=values, cycle=c.stats.cycles)

    def reset_params(self) -> None:
        """`kobot swarm set --reset`: back to the config's parameters (the kept file goes)."""
        c = self.controller
        if (self.base_params.n_states, self.base_params.n_actions) != \
                (c.params.n_states, c.params.n_actions):  # pragma: no cover - set refuses those
            raise ValueError("the config's parameters have another Q-table shape")
        c.params = self.base_params
        c.params_record = self.base_params.to_record()
        self.overrides = {}
        self._keep_overrides()
        c.log_event("set_reset", cycle=c.stats.cycles)

    def _keep_overrides(self) -> None:
        from kobot.controller import param_overrides

        if self.params_file is None:
            return
        c = self.controller
        try:
            if self.overrides:
                stamp = c.stamp.fields()
                param_overrides.save_overrides(self.params_file, self.overrides,
                                               updated_utc=stamp["wall_utc"],
                                               run_id=stamp["run_id"])
            else:
                param_overrides.clear_overrides(self.params_file)
        except OSError as exc:  # the change holds in memory; a restart would lose it
            import logging

            logging.getLogger("kobot.supervision").warning(
                "cannot keep the parameters in %s (%s): a restart returns to the config's "
                "values", self.params_file, exc.strerror or exc)

    def file_path(self, name: str) -> Path | None:
        return self.files.get(name)
