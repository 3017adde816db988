"""Q-tables over the RnB board's infrared link: the link budget, the data frame and a compact table
encoding (issue 26, first piece; design and derivation in docs/design/ir-link.md).

Nothing here touches the board: this module is pure computation that the robot's controller, the
emulator's link model and the batch simulator's link model can all share.

Line code of a data frame (same unit, marks and preamble as the ID bursts of
firmware/rnb/core/rnb_ir.h, so the same receivers and capture path carry it):

- unit T = 12 carrier cycles of 40 kHz = 300 us; every mark is 1 T (12 cycles, above the
  receivers' 10-cycle minimum burst);
- preamble: start mark 4 T, start space 2 T (start period 6 T, as the ID bursts);
- then 2 bits per symbol, MSB first: the period from one mark start to the next is (3 + d) T for
  the dibit d = 0..3, so every space is at least 2 T = 24 cycles and symbols are 1 T apart (the
  +-0.5 T acceptance windows of the ID decoder);
- a stop mark of 1 T closes the last period; the frame ends after an end gap of 4 T.

Frame (bytes, each sent as four symbols)::

    robot_id  1   sender's RnB ID (0..254), also what the receivers take the bearing from
    type      1   message type (TYPE_*)
    sequence  1   per sender, wraps at 256
    length    1   payload bytes, 0..MAX_PAYLOAD_BYTES
    payload   n
    mac       4   HMAC-SHA256(swarm key, robot_id .. payload), first 4 bytes
    crc       2   CRC-16 0xA2EB init 0xFFFF (the protocol's block check), over robot_id .. mac,
                  big-endian

Q-table encoding (:func:`encode_q_table`): values in [Q_MIN, Q_MAX] are quantised to ``bits``-bit
codes, code 0 meaning "never visited" (NaN). Either every entry is sent (dense), or a bitmap of
the entries whose code differs from a baseline followed by those entries' codes (sparse); the
encoder picks the shorter. With no baseline the bitmap lists the visited entries; with the table
last sent to this partner as the baseline it lists the entries changed since that exchange.
"""

from __future__ import annotations

import hashlib
import hmac
import itertools
import math
import struct
from dataclasses import dataclass

import numpy as np

from kobot.controller.config import check_swarm_key
from kobot.protocol.crc import crc16_block

Q_MIN = -1.0     # the same value range as the UDP channel (kobot.controller.comms)
Q_MAX = 255.0

# --- the link --------------------------------------------------------------------------------


@dataclass(frozen=True)
class IrLinkParams:
    """Timing of the data line code; defaults are the RnB board's (firmware/rnb/core/rnb_ir.h)."""

    carrier_hz: float = 40_000.0
    cycles_per_t: int = 12           # one unit T; RNB_IR_T_US = 300
    start_mark_t: int = 4            # RNB_IR_START_MARK_T
    start_space_t: int = 2           # RNB_IR_START_SPACE_T
    mark_t: int = 1
    min_symbol_period_t: int = 3     # dibit 0; dibits 1..3 add 1 T each
    bits_per_symbol: int = 2
    end_gap_t: int = 4               # RNB_IR_END_GAP_T
    lbt_idle_t: int = 8              # listen before talk: channel idle this long before a frame
    frame_overhead_bytes: int = 10   # robot_id, type, sequence, length, MAC 4, CRC 2

    @property
    def t_s(self) -> float:
        return self.cycles_per_t / self.carrier_hz

    @property
    def n_symbol_levels(self) -> int:
        return 1 << self.bits_per_symbol

    @property
    def max_symbol_period_t(self) -> int:
        return self.min_symbol_period_t + self.n_symbol_levels - 1

    @property
    def mean_symbol_period_t(self) -> float:
        return self.min_symbol_period_t + (self.n_symbol_levels - 1) / 2

    @property
    def bit_rate_bps(self) -> float:
        """Mean rate over uniformly distributed bits (MAC and CRC bytes are)."""
        return self.bits_per_symbol / (self.mean_symbol_period_t * self.t_s)

    @property
    def worst_bit_rate_bps(self) -> float:
        """Rate when every symbol is the longest one: the guaranteed rate."""
        return self.bits_per_symbol / (self.max_symbol_period_t * self.t_s)

    @property
    def max_bursts_per_s(self) -> float:
        """Marks per second when every symbol is the shortest one (what the AGC sees at worst)."""
        return 1.0 / (self.min_symbol_period_t * self.t_s)

    @property
    def max_envelope_duty(self) -> float:
        return self.mark_t / self.min_symbol_period_t

    @property
    def min_gap_cycles(self) -> int:
        return (self.min_symbol_period_t - self.mark_t) * self.cycles_per_t

    @property
    def mark_cycles(self) -> int:
        return self.mark_t * self.cycles_per_t


RNB_IR_LINK = IrLinkParams()
MAX_PAYLOAD_BYTES = 48   # a frame stays under ~0.1 s, so a collision or a lost frame costs little


def frame_airtime_s(payload_bytes: int, params: IrLinkParams = RNB_IR_LINK, *,
                    worst_case: bool = True, frame: bytes | None = None) -> float:
    """On-air time of one data frame including its end gap: the worst case (every symbol the
    longest), the mean, or, given the frame's bytes, the exact time."""
    p = params
    n_symbols = (payload_bytes + p.frame_overhead_bytes) * 8 // p.bits_per_symbol
    if frame is not None:
        if len(frame) != payload_bytes + p.frame_overhead_bytes:
            raise ValueError("frame length does not match payload_bytes")
        periods_t = sum(p.min_symbol_period_t + d for d in _symbols(frame, p.bits_per_symbol))
    elif worst_case:
        periods_t = n_symbols * p.max_symbol_period_t
    else:
        periods_t = n_symbols * p.mean_symbol_period_t
    return (p.start_mark_t + p.start_space_t + periods_t + p.mark_t + p.end_gap_t) * p.t_s


def transfer_time_s(message_bytes: int, params: IrLinkParams = RNB_IR_LINK, *,
                    worst_case: bool = True, max_payload_bytes: int = MAX_PAYLOAD_BYTES) -> float:
    """Time to send a message of message_bytes as back-to-back frames (each with FRAGMENT_BYTES
    of fragment header in its payload), without contention: per frame the listen-before-talk idle
    time plus the frame's airtime."""
    if message_bytes < 0:
        raise ValueError("message_bytes must be >= 0")
    per_frame = max_payload_bytes - FRAGMENT_BYTES
    n_frames = max(1, math.ceil(message_bytes / per_frame))
    total = 0.0
    left = message_bytes
    for _ in range(n_frames):
        chunk = min(left, per_frame)
        left -= chunk
        total += params.lbt_idle_t * params.t_s
        total += frame_airtime_s(chunk + FRAGMENT_BYTES, params, worst_case=worst_case)
    return total


def _symbols(data: bytes, bits_per_symbol: int):
    mask = (1 << bits_per_symbol) - 1
    for byte in data:
        for shift in range(8 - bits_per_symbol, -1, -bits_per_symbol):
            yield (byte >> shift) & mask


def frame_durations_us(frame: bytes, params: IrLinkParams = RNB_IR_LINK) -> list[int]:
    """The frame as alternating mark/space durations in microseconds (marks first), the form
    rnb_ir_encode gives the board's emitter for an ID burst."""
    p = params
    t_us = round(p.t_s * 1e6)
    d = [p.start_mark_t * t_us, p.start_space_t * t_us]
    for sym in _symbols(frame, p.bits_per_symbol):
        d += [p.mark_t * t_us, (p.min_symbol_period_t + sym - p.mark_t) * t_us]
    d.append(p.mark_t * t_us)
    return d


def durations_to_frame(edges_us: list[tuple[float, float]],
                       params: IrLinkParams = RNB_IR_LINK) -> bytes:
    """Reference decoder of the line code from a receiver's marks, as (start, end) times in us.

    Reads only the periods between mark starts (a TSOP moves mark ends more than starts), each
    rounded to the nearest whole T; raises ValueError on a preamble or a period outside the
    code. For the link models and tests; the board's decoder is the firmware's.
    """
    p = params
    t_us = p.t_s * 1e6
    if len(edges_us) < 2:
        raise ValueError("no frame")
    starts = [s for s, _ in edges_us]
    start_period = round((starts[1] - starts[0]) / t_us)
    if start_period != p.start_mark_t + p.start_space_t:
        raise ValueError("bad preamble")
    symbols = []
    for a, b in itertools.pairwise(starts[1:]):
        d = round((b - a) / t_us) - p.min_symbol_period_t
        if not 0 <= d < p.n_symbol_levels:
            raise ValueError(f"period of {b - a:.0f} us is no symbol")
        symbols.append(d)
    per_byte = 8 // p.bits_per_symbol
    if len(symbols) % per_byte:
        raise ValueError("frame does not end on a byte")
    out = bytearray()
    for i in range(0, len(symbols), per_byte):
        byte = 0
        for d in symbols[i:i + per_byte]:
            byte = (byte << p.bits_per_symbol) | d
        out.append(byte)
    return bytes(out)


# --- frames ----------------------------------------------------------------------------------

TYPE_Q_TABLE = 1
MAC_BYTES = 4
CRC_BYTES = 2
_HEADER = struct.Struct("BBBB")


class FrameRejected(ValueError):
    """A received frame that must not be used; reason is one of 'truncated', 'bad_crc',
    'bad_mac', 'malformed'."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class IrFrame:
    robot_id: int
    type: int
    sequence: int
    payload: bytes


def _mac(key: bytes, body: bytes) -> bytes:
    return hmac.new(key, body, hashlib.sha256).digest()[:MAC_BYTES]


def encode_frame(key: bytes, frame: IrFrame) -> bytes:
    key = check_swarm_key(key)
    if not 0 <= frame.robot_id <= 254:
        raise ValueError(f"robot_id {frame.robot_id} outside the RnB IDs 0..254")
    if not (0 <= frame.type <= 255 and 0 <= frame.sequence <= 255):
        raise ValueError("type and sequence must fit in a byte")
    if len(frame.payload) > MAX_PAYLOAD_BYTES:
        raise ValueError(f"payload of {len(frame.payload)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    body = _HEADER.pack(frame.robot_id, frame.type, frame.sequence, len(frame.payload))
    body += bytes(frame.payload)
    body += _mac(key, body)
    return body + crc16_block(body).to_bytes(2, "big")


def decode_frame(key: bytes, data: bytes) -> IrFrame:
    """Check CRC, then MAC, then fields; raise FrameRejected(reason) on anything wrong."""
    key = check_swarm_key(key)
    data = bytes(data)
    if len(data) < _HEADER.size + MAC_BYTES + CRC_BYTES:
        raise FrameRejected("truncated")
    body, crc = data[:-CRC_BYTES], data[-CRC_BYTES:]
    if crc16_block(body).to_bytes(2, "big") != crc:
        raise FrameRejected("bad_crc")
    signed, mac = body[:-MAC_BYTES], body[-MAC_BYTES:]
    if not hmac.compare_digest(_mac(key, signed), mac):
        raise FrameRejected("bad_mac")
    robot_id, typ, seq, length = _HEADER.unpack_from(signed)
    if length != len(signed) - _HEADER.size or length > MAX_PAYLOAD_BYTES or robot_id == 255:
        raise FrameRejected("malformed")
    return IrFrame(robot_id, typ, seq, signed[_HEADER.size:])


# --- Q-tables --------------------------------------------------------------------------------

KIND_DENSE = 0
KIND_SPARSE = 1
_TABLE_HEADER = struct.Struct("BBBB")   # kind, bits, n_states, n_actions
FRAGMENT_BYTES = 2                      # fragment index, fragment count


def quantisation_step(bits: int) -> float:
    """Spacing of the codes 1 .. 2**bits - 1 over [Q_MIN, Q_MAX]."""
    return (Q_MAX - Q_MIN) / ((1 << bits) - 2)


def quantisation_error_bound(bits: int) -> float:
    """|decoded - sent| <= this for every visited entry (half a step, plus float rounding)."""
    return quantisation_step(bits) / 2 * (1 + 1e-9)


def quantise(q: np.ndarray, bits: int) -> np.ndarray:
    """Codes: 0 for NaN (never visited), else 1 + round((v - Q_MIN) / step)."""
    if bits not in (8, 16):
        raise ValueError("bits must be 8 or 16")
    q = np.asarray(q, dtype=np.float64)
    nan = np.isnan(q)
    finite = q[~nan]
    if not np.all(np.isfinite(finite)):
        raise ValueError("Q-table holds inf; only finite values and NaN (never visited) are sent")
    if finite.size and (finite.min() < Q_MIN or finite.max() > Q_MAX):
        raise ValueError(f"Q-table values must lie in [{Q_MIN}, {Q_MAX}]")
    codes = np.zeros(q.shape, dtype=np.int64)
    codes[~nan] = 1 + np.rint((finite - Q_MIN) / quantisation_step(bits)).astype(np.int64)
    return codes


def dequantise(codes: np.ndarray, bits: int) -> np.ndarray:
    codes = np.asarray(codes, dtype=np.int64)
    out = np.full(codes.shape, np.nan)
    vis = codes != 0
    out[vis] = np.minimum(Q_MIN + (codes[vis] - 1) * quantisation_step(bits), Q_MAX)
    return out


def _pack_codes(codes: np.ndarray, bits: int) -> bytes:
    return codes.astype(">u1" if bits == 8 else ">u2").tobytes()


def encode_q_table(q: np.ndarray, *, bits: int = 8, baseline: np.ndarray | None = None,
                   kind: int | None = None) -> bytes:
    """The table as bytes: dense, or sparse relative to baseline (None: all unvisited); the
    shorter of the two unless kind forces one. The receiver must hold the same baseline."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or not (1 <= q.shape[0] <= 255 and 1 <= q.shape[1] <= 255):
        raise ValueError(f"Q-table must be 2-D with 1..255 states and actions, got {q.shape}")
    codes = quantise(q, bits).ravel()
    header_dense = _TABLE_HEADER.pack(KIND_DENSE, bits, *q.shape)
    dense = header_dense + _pack_codes(codes, bits)
    base = np.zeros_like(codes) if baseline is None else quantise(baseline, bits).ravel()
    if base.shape != codes.shape:
        raise ValueError("baseline has another shape than the table")
    changed = codes != base
    sparse = (_TABLE_HEADER.pack(KIND_SPARSE, bits, *q.shape)
              + np.packbits(changed).tobytes() + _pack_codes(codes[changed], bits))
    if kind == KIND_DENSE:
        return dense
    if kind == KIND_SPARSE:
        return sparse
    return sparse if len(sparse) < len(dense) else dense


def decode_q_table(data: bytes, *, baseline: np.ndarray | None = None,
                   expected_shape: tuple[int, int] | None = None) -> np.ndarray:
    """Inverse of encode_q_table; ValueError on anything inconsistent."""
    data = bytes(data)
    if len(data) < _TABLE_HEADER.size:
        raise ValueError("Q-table message too short")
    kind, bits, n_s, n_a = _TABLE_HEADER.unpack_from(data)
    if bits not in (8, 16) or n_s == 0 or n_a == 0 or kind not in (KIND_DENSE, KIND_SPARSE):
        raise ValueError("Q-table message header is malformed")
    if expected_shape is not None and (n_s, n_a) != tuple(expected_shape):
        raise ValueError(f"Q-table shape {(n_s, n_a)} differs from {tuple(expected_shape)}")
    n = n_s * n_a
    width = bits // 8
    dtype = ">u1" if bits == 8 else ">u2"
    body = data[_TABLE_HEADER.size:]
    if kind == KIND_DENSE:
        if len(body) != n * width:
            raise ValueError("dense Q-table message has the wrong length")
        codes = np.frombuffer(body, dtype=dtype).astype(np.int64)
    else:
        n_map = (n + 7) // 8
        if len(body) < n_map:
            raise ValueError("sparse Q-table message too short for its bitmap")
        changed = np.unpackbits(np.frombuffer(body[:n_map], dtype=np.uint8))[:n].astype(bool)
        values = body[n_map:]
        if len(values) != int(changed.sum()) * width:
            raise ValueError("sparse Q-table message has the wrong length")
        if baseline is None:
            codes = np.zeros(n, dtype=np.int64)
        else:
            if np.shape(baseline) != (n_s, n_a):
                raise ValueError("baseline has another shape than the message")
            codes = quantise(baseline, bits).ravel()
        codes[changed] = np.frombuffer(values, dtype=dtype).astype(np.int64)
    if np.any(codes > (1 << bits) - 1):
        raise ValueError("code out of range")
    return dequantise(codes.reshape(n_s, n_a), bits)


def fragment(message: bytes, max_payload_bytes: int = MAX_PAYLOAD_BYTES) -> list[bytes]:
    """Frame payloads carrying message: (index, count) then up to max_payload - 2 bytes."""
    per = max_payload_bytes - FRAGMENT_BYTES
    n = max(1, math.ceil(len(message) / per))
    if n > 255:
        raise ValueError("message needs more than 255 frames")
    return [bytes([i, n]) + message[i * per:(i + 1) * per] for i in range(n)]


def reassemble(payloads: list[bytes]) -> bytes:
    """Inverse of fragment for a complete set in any order; ValueError if incomplete."""
    parts: dict[int, bytes] = {}
    count = None
    for p in payloads:
        if len(p) < FRAGMENT_BYTES:
            raise ValueError("fragment too short")
        i, n = p[0], p[1]
        if count is None:
            count = n
        if n != count or i >= n:
            raise ValueError("fragments of different messages")
        parts[i] = p[FRAGMENT_BYTES:]
    if count is None or len(parts) != count:
        raise ValueError("message incomplete")
    return b"".join(parts[i] for i in range(count))


# --- the board's registers (protocol/rnb.toml ir_outbox / ir_inbox) -----------------------------


def outbox_fields(key: bytes, frame: IrFrame) -> tuple[int, int, bytes, bytes]:
    """(type, sequence, payload, mac) to write into the RnB's IR outbox for this frame: the board
    adds frame.robot_id (its own, as configured) and the CRC, so the MAC is computed here over the
    robot_id the board will send."""
    raw = encode_frame(key, frame)
    n = len(frame.payload)
    return frame.type, frame.sequence, bytes(frame.payload), raw[_HEADER.size + n:_HEADER.size + n + MAC_BYTES]


def inbox_frame_bytes(sender: int, msg_type: int, seq: int, payload: bytes, mac: bytes) -> bytes:
    """The frame as it was on air, from the inbox's fields (the board checked its CRC and drops
    it): the bytes decode_frame checks."""
    body = _HEADER.pack(sender, msg_type, seq, len(payload)) + bytes(payload) + bytes(mac)
    return body + crc16_block(body).to_bytes(2, "big")
