"""The Q-table datagram: its layout, its value rules, its sequence numbers, its signature.

SRLA robots send their Q-tables to each other in these datagrams (signed with the swarm key,
HMAC-SHA256); kobot.controller.comms carries them over UDP and decides which to accept.

Datagram format (version 1, all fields little-endian)::

    offset size  field
    0      4     magic             b"KQT\\x00"
    4      1     version           1
    5      1     flags             0 (reserved; non-zero is refused)
    6      2     robot_id          uint16, sender's robot ID (0..65534)
    8      8     sequence          uint64, strictly increasing per sender
    16     8     time_s            float64, sender's clock (Unix time, s); informative
    24     1     behaviour_state   uint8: 0 moving, 1 waiting
    25     1     reserved          0
    26     2     partner_id        uint16, robot waited with; 65535 = none
    28     2     n_states          uint16 (>= 1)
    30     2     n_actions         uint16 (>= 1)
    32     8*n   q                 float64[n_states * n_actions], row-major (state, action)
    32+8n  32    mac               HMAC-SHA256(swarm key, bytes 0 .. 32+8n)

Values are float64 so that a table survives the trip bit-exactly (a merge must not move a value
that both robots already agree on). The datagram is at most ``MAX_DATAGRAM_BYTES`` (8192) bytes:
one Wi-Fi frame holds the real-robot table (7 x 6, 400 bytes) and the simulator's 7 x 44 table
(2 528 bytes) needs two IP fragments; anything bigger is refused.

Value rules: a Q entry is either a finite number in [-1, 255] (rewards are floor intensities
0..255 or -1 for an obstacle, and a convex update never leaves that range) or the canonical quiet
NaN (bit pattern 0x7FF8000000000000), which means "never visited" and never wins a merge. The
sender canonicalises every NaN; any other NaN bit pattern, and +-inf, is refused as non-finite.

Sequence numbers are ``epoch << 32 | counter`` with the robot's boot counter as the epoch
(:func:`next_boot_epoch`); which ones a receiver accepts is kobot.controller.comms'.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kobot.controller.config import check_swarm_key

MAGIC = b"KQT\x00"
VERSION = 1
HEADER = struct.Struct("<4sBBHQdBBHHH")
HEADER_BYTES = HEADER.size  # 32
MAC_BYTES = 32
MAX_DATAGRAM_BYTES = 8192
MAX_Q_ENTRIES = (MAX_DATAGRAM_BYTES - HEADER_BYTES - MAC_BYTES) // 8
NO_PARTNER = 0xFFFF
MAX_ROBOT_ID = 0xFFFE
Q_MIN = -1.0
Q_MAX = 255.0
STATE_MOVING = 0
STATE_WAITING = 1
_CANONICAL_NAN_BITS = np.uint64(0x7FF8000000000000)
_CANONICAL_NAN = np.array([_CANONICAL_NAN_BITS], dtype="<u8").view("<f8")[0]

DROP_REASONS = (
    "oversize",       # longer than MAX_DATAGRAM_BYTES
    "truncated",      # too short for header + MAC, or shorter than its own dimensions say
    "garbage",        # wrong magic
    "bad_version",    # a version this code does not speak
    "bad_mac",        # HMAC does not verify under our swarm key
    "malformed",      # MAC fine but fields inconsistent (length, flags, zero dimensions)
    "own",            # our own broadcast coming back
    "wrong_shape",    # Q-table shape differs from ours
    "non_finite",     # inf, or a NaN that is not the "never visited" marker
    "out_of_range",   # finite value outside [-1, 255]
    "replayed",       # sequence number equal to the last accepted from that sender
    "stale",          # sequence number below the last accepted from that sender, or (when
                      # the receiver checks clocks) a send time too far from ours
    "too_far_ahead",  # sequence number further ahead than the sender could have counted
    "rate_limited",   # more datagrams from one source address than a robot sends
    "over_budget",    # the MAC budget (MACS_PER_S, all sources together) was spent
)

SEQUENCE_COUNTER_BITS = 32
MAX_EPOCH = 2**32 - 1


def sequence_epoch(sequence: int) -> int:
    return sequence >> SEQUENCE_COUNTER_BITS


def initial_sequence(epoch: int) -> int:
    """The first sequence number of a boot with this epoch."""
    if not 0 <= epoch <= MAX_EPOCH:
        raise ValueError(f"boot epoch {epoch} outside 0..{MAX_EPOCH}")
    return epoch << SEQUENCE_COUNTER_BITS


def next_boot_epoch(path, wall_clock=time.time) -> int:
    """Increment the boot counter kept in ``path`` and return it (the epoch of this boot).

    The file is JSON ``{"boot": N}``, written atomically. A missing file starts at the Unix
    time in seconds, so a robot that had no counter before still continues above the
    clock-based epochs receivers may remember. A damaged file is replaced the same way."""
    import json

    from kobot.controller.persistence import atomic_write_bytes

    path = Path(path)
    try:
        boot = int(json.loads(path.read_text())["boot"])
        if not 0 <= boot < MAX_EPOCH:
            raise ValueError
    except FileNotFoundError:
        boot = int(wall_clock())
    except (OSError, ValueError, KeyError, TypeError, RecursionError):
        boot = max(int(wall_clock()), 0)
    boot = min(boot + 1, MAX_EPOCH)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, (json.dumps({"boot": boot}) + "\n").encode())
    return boot


class MessageRejected(Exception):
    """Why a datagram was refused (``reason`` is one of DROP_REASONS)."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class QTableMessage:
    robot_id: int
    sequence: int
    time_s: float
    waiting: bool
    partner_id: int  # -1 when not waiting with anyone
    q: np.ndarray    # float64 (n_states, n_actions), read-only




def encode_message(key: bytes, robot_id: int, sequence: int, q: np.ndarray, *,
                   waiting: bool = False, partner_id: int = -1,
                   time_s: float | None = None) -> bytes:
    """Build one signed datagram. Raises ValueError on a table that receivers would refuse."""
    key = check_swarm_key(key)
    if not 0 <= robot_id <= MAX_ROBOT_ID:
        raise ValueError(f"robot_id {robot_id} outside 0..{MAX_ROBOT_ID}")
    if not (partner_id == -1 or 0 <= partner_id <= MAX_ROBOT_ID):
        raise ValueError(f"partner_id {partner_id} must be -1 (none) or 0..{MAX_ROBOT_ID}")
    if not 0 <= sequence < 2**64:
        raise ValueError("sequence must fit in uint64")
    table = np.asarray(q, dtype=np.float64)
    if table.ndim != 2 or table.shape[0] < 1 or table.shape[1] < 1:
        raise ValueError(f"Q-table must be 2-D (n_states, n_actions), got shape {table.shape}")
    if table.shape[0] > 0xFFFF or table.shape[1] > 0xFFFF or table.size > MAX_Q_ENTRIES:
        raise ValueError(f"Q-table {table.shape} exceeds {MAX_Q_ENTRIES} entries "
                         f"({MAX_DATAGRAM_BYTES}-byte datagram limit)")
    nan = np.isnan(table)
    finite = table[~nan]
    if not np.all(np.isfinite(finite)):
        raise ValueError("Q-table holds inf; only finite values and NaN (never visited) are sent")
    if finite.size and (finite.min() < Q_MIN or finite.max() > Q_MAX):
        raise ValueError(f"Q-table values must lie in [{Q_MIN}, {Q_MAX}]")
    payload = np.ascontiguousarray(table, dtype="<f8").copy()
    payload[nan] = _CANONICAL_NAN
    header = HEADER.pack(
        MAGIC, VERSION, 0, robot_id, sequence, float(time.time() if time_s is None else time_s),
        STATE_WAITING if waiting else STATE_MOVING, 0,
        NO_PARTNER if partner_id < 0 else partner_id, table.shape[0], table.shape[1],
    )
    body = header + payload.tobytes()
    return body + hmac.new(key, body, hashlib.sha256).digest()


def decode_message(key: bytes, data: bytes,
                   expected_shape: tuple[int, int] | None = None) -> QTableMessage:
    """Parse and verify one datagram; raise MessageRejected(reason) for anything unacceptable.

    Stateless: sequence checks are the receiver's job (``QTableReceiver``).
    """
    n = len(data)
    if n > MAX_DATAGRAM_BYTES:
        raise MessageRejected("oversize")
    if n < HEADER_BYTES + MAC_BYTES:
        raise MessageRejected("truncated")
    data = bytes(data)
    if data[:4] != MAGIC:
        raise MessageRejected("garbage")
    if data[4] != VERSION:
        raise MessageRejected("bad_version")
    body, mac = data[:-MAC_BYTES], data[-MAC_BYTES:]
    # Authenticate before trusting any field beyond magic and version.
    if not hmac.compare_digest(hmac.new(key, body, hashlib.sha256).digest(), mac):
        raise MessageRejected("bad_mac")
    (_, _, flags, robot_id, sequence, time_s, state, reserved, partner,
     n_states, n_actions) = HEADER.unpack_from(body)
    if n_states == 0 or n_actions == 0:
        raise MessageRejected("malformed")
    expected_len = HEADER_BYTES + 8 * n_states * n_actions
    if len(body) < expected_len:
        raise MessageRejected("truncated")
    if (len(body) != expected_len or flags != 0 or reserved != 0 or robot_id > MAX_ROBOT_ID
            or state not in (STATE_MOVING, STATE_WAITING)):
        raise MessageRejected("malformed")
    if expected_shape is not None and (n_states, n_actions) != tuple(expected_shape):
        raise MessageRejected("wrong_shape")
    bits = np.frombuffer(body, dtype="<u8", offset=HEADER_BYTES)
    q = bits.view("<f8")
    nan = np.isnan(q)
    if not np.all(np.isfinite(q[~nan])) or np.any(bits[nan] != _CANONICAL_NAN_BITS):
        raise MessageRejected("non_finite")
    finite = q[~nan]
    if finite.size and (finite.min() < Q_MIN or finite.max() > Q_MAX):
        raise MessageRejected("out_of_range")
    table = q.astype(np.float64).reshape(n_states, n_actions)
    table.flags.writeable = False
    return QTableMessage(
        robot_id=robot_id, sequence=sequence, time_s=time_s, waiting=state == STATE_WAITING,
        partner_id=-1 if partner == NO_PARTNER else partner, q=table,
    )
