"""The supervision channel's datagrams: their layout, their signature, their vocabulary.

Every robot that runs `kobot run` sends a status datagram and takes commands from a supervisor
(`kobot swarm` on a laptop). Both directions are signed with the swarm key (HMAC-SHA256, as the
Q-table datagrams), so only a holder of the key can see a robot's state as genuine or tell it
what to do. The robot's end is kobot.controller.supervision; the supervisor's kobot.cli.supervisor.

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

A command's body is ``{"robot": ID, "session": S, "op": OP, "args": {...}}`` with OP one of
``OPS``; what each does is the robot's (kobot.controller.supervision).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import struct
from dataclasses import dataclass

from kobot.controller.config import check_swarm_key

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




def encode(key: bytes, kind: int, sender: int, sequence: int, body: dict) -> bytes:
    """One signed datagram; ValueError when it would not fit or a field is out of range."""
    key = check_swarm_key(key)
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
