"""Board clients: typed, SI-unit access to the LLC and RnB boards over any transport.

Every block goes over the bus in one transaction and is checked against its block check. Failed
operations (CRC mismatch, ``EREMOTEIO``/``EIO``, timeouts) are retried a bounded number of times
and counted in :attr:`BoardClient.stats`; after the last retry a :class:`BoardCommunicationError`
names the board and the cause (``error.cause``: ``crc``, ``io``, ``timeout``, ``verify``). A link
that is gone rather than noisy (pyserial's ``SerialException``, which carries no errno; ``EBADF``,
``EPIPE``, ``ECONNRESET``, ``ENODEV``...) is not retried: :class:`LinkLostError` (cause
``link_lost``) at once, so the controller can stop, save and reconnect.

Time is bounded: give an operation an absolute ``deadline`` (of the client's ``clock``) with
:meth:`BoardClient.set_deadline` and no retry starts after it; a transport with
``limit_next_operation(seconds)`` (the serial link) also shortens its own reply timeout to what is
left, so a hung link costs at most the remaining budget, not retries x timeout.
Before anything else, :meth:`BoardClient.identify` checks that the board is the one this code was
generated for.
"""

from __future__ import annotations

import errno
import logging
import math
import time
from dataclasses import dataclass, field, replace

from .blocks import BlockCodec, CrcError, check_block
from .generated import llc_map, rnb_map, robot
from .transport import Transport

log = logging.getLogger(__name__)

RETRY_ERRNOS = {errno.EREMOTEIO, errno.EIO, errno.ETIMEDOUT, errno.EAGAIN, errno.ENXIO}
#: the link itself is gone (closed descriptor, unplugged USB adapter, dropped TCP connection):
#: retrying the same descriptor cannot help, reconnecting might
LINK_LOST_ERRNOS = {errno.EBADF, errno.EPIPE, errno.ECONNRESET, errno.ECONNABORTED,
                    errno.ENOTCONN, errno.ENODEV, errno.ESHUTDOWN, errno.ECONNREFUSED,
                    errno.ENETDOWN, errno.EHOSTUNREACH}

# Drive geometry of Kobot-T (protocol/robot.toml); the controller's calibration file refines them.
WHEEL_RADIUS_M = robot.WHEEL_RADIUS_M
COUNTS_PER_REV = robot.ENCODER_COUNTS_PER_REV


class BoardError(Exception):
    """Base of the errors a board client raises."""


class BoardIdentityError(BoardError):
    """The board at this address is not the board (or protocol, or map) this code expects."""


class BoardCommunicationError(BoardError):
    """An operation still failed after every retry (``cause`` says why, for the statistics)."""

    def __init__(self, message: str, cause: str = "io") -> None:
        super().__init__(message)
        self.cause = cause


class LinkLostError(BoardCommunicationError):
    """The transport to the boards is gone (not a noisy bus): reconnect, do not retry."""

    def __init__(self, message: str) -> None:
        super().__init__(message, "link_lost")


def classify_os_error(exc: OSError) -> str:
    """``retry_io``, ``retry_timeout``, ``link_lost`` or ``other`` for an error a transport
    raised. pyserial's SerialException is an OSError with no errno: the port is gone, except
    its write-timeout subclass (a stalled, not a lost, link)."""
    name = type(exc).__name__
    if name == "SerialTimeoutException" or isinstance(exc, TimeoutError):
        return "retry_timeout"
    if exc.errno is None or exc.errno in LINK_LOST_ERRNOS or name == "SerialException":
        return "link_lost"
    if exc.errno == errno.ETIMEDOUT:
        return "retry_timeout"
    if exc.errno in RETRY_ERRNOS:
        return "retry_io"
    return "other"


@dataclass
class LinkStats:
    operations: int = 0
    retries: int = 0
    crc_errors: int = 0
    io_errors: int = 0
    timeouts: int = 0
    verify_mismatches: int = 0
    failures: int = 0
    last_error: str = ""


@dataclass
class Identity:
    magic: int
    proto_major: int
    proto_minor: int
    fw_version: str
    hw_rev: int
    layout_hash: int


class BoardClient:
    MAP = None  # the generated map module

    def __init__(self, transport: Transport, address: int | None = None, retries: int = 3,
                 retry_delay_s: float = 0.0, name: str | None = None, clock=time.monotonic) -> None:
        self.transport = transport
        self.address = self.MAP.I2C_ADDRESS if address is None else address
        self.retries = retries
        self.retry_delay_s = retry_delay_s
        self.name = name or f"{self.MAP.BOARD.upper()} board at 0x{self.address:02X}"
        self.stats = LinkStats()
        self.clock = clock
        self.deadline: float | None = None
        self._read_ops: dict[type, object] = {}  # block class -> one read attempt (read_block)
        self._limit_of: object = None  # the transport whose limit_next_operation is in _limit
        self._limit = None

    def set_deadline(self, deadline: float | None) -> None:
        """No attempt starts after ``deadline`` (of ``clock``); None: no limit."""
        self.deadline = deadline

    def _transport_limit(self):
        """The transport's ``limit_next_operation`` (None: it has none), looked up once per
        transport: most have none, and a failed attribute look-up per operation is not free."""
        transport = self.transport
        if transport is not self._limit_of:
            self._limit_of = transport
            self._limit = getattr(transport, "limit_next_operation", None)
        return self._limit

    def _limit_to_deadline(self) -> None:
        limit = self._transport_limit()
        if limit is not None and self.deadline is not None:
            limit(max(self.deadline - self.clock(), 0.0))

    # ------------------------------------------------------------------ raw operations
    def _retry(self, what, op):
        """``op()``, retried on the errors a noisy bus gives; ``what`` names the operation in
        errors: a string, or a callable that makes it (only an error needs the text)."""
        self.stats.operations += 1
        deadline = self.deadline
        if deadline is not None:
            if self.clock() >= deadline:
                self.stats.failures += 1
                self.stats.timeouts += 1
                raise BoardCommunicationError(
                    f"{self.name}: {_what(what)} not started: the cycle's time budget is spent (a "
                    "slow or hung link)", "timeout")
            limit = self._transport_limit()
            if limit is not None:
                limit(max(deadline - self.clock(), 0.0))
        try:  # the first attempt, as every operation on a healthy bus: nothing else to do
            return op()
        except (CrcError, _VerifyMismatch, OSError) as exc:
            first = exc
        return self._retry_after(_what(what), op, first)

    def _retry_after(self, what: str, op, first: Exception):
        """The rest of :meth:`_retry` once the first attempt raised ``first``: its error counted
        (or raised, for a lost link or an error that is not the bus's), then the retries."""
        last: Exception | None = None
        cause = "io"
        attempts = 0
        limit = self._transport_limit()
        for attempt in range(self.retries + 1):
            if attempt:
                if self.deadline is not None and self.clock() >= self.deadline:
                    break  # the cycle's time budget is spent: fail now, with the last cause
                self.stats.retries += 1
                if self.retry_delay_s:
                    time.sleep(self.retry_delay_s)
                if limit is not None and self.deadline is not None:
                    limit(max(self.deadline - self.clock(), 0.0))
            attempts += 1
            try:
                if attempt:
                    return op()
                raise first
            except CrcError as exc:
                self.stats.crc_errors += 1
                last, cause = exc, "crc"
            except _VerifyMismatch as exc:
                self.stats.verify_mismatches += 1
                last, cause = exc, "verify"
            except OSError as exc:
                kind = classify_os_error(exc)
                if kind == "other":
                    raise
                self.stats.failures += kind == "link_lost"
                if kind == "link_lost":
                    self.stats.last_error = str(exc) or type(exc).__name__
                    raise LinkLostError(
                        f"{self.name}: the link is gone during {what} ({type(exc).__name__}: "
                        f"{exc or 'no detail'}). Check the serial cable / USB adapter or the "
                        "emulator's TCP port; the controller reconnects meanwhile.") from exc
                if kind == "retry_timeout":
                    self.stats.timeouts += 1
                    last, cause = exc, "timeout"
                else:
                    self.stats.io_errors += 1
                    last, cause = exc, "io"
        self.stats.failures += 1
        self.stats.last_error = str(last)
        raise BoardCommunicationError(
            f"{self.name}: {what} failed after {attempts} attempt{'s' if attempts > 1 else ''}: {last}. Check the "
            "wiring, the bus speed and the board's power; the error counters are in stats.",
            cause) from last

    def read_raw(self, offset: int, length: int) -> bytes:
        def op():
            data = self.transport.write_read(self.address, bytes([offset]), length)
            if len(data) != length:
                raise OSError(errno.EIO, f"short read: {len(data)} of {length} bytes")
            return data
        return self._retry(lambda: f"read 0x{offset:02X}+{length}", op)

    def read_block(self, cls: type[BlockCodec]):
        op = self._read_ops.get(cls)
        if op is None:
            op = self._read_ops[cls] = self._read_op(cls)
        return self._retry(cls.READ_WHAT, op)

    def _read_op(self, cls: type[BlockCodec]):
        """One attempt at reading ``cls``, made once per block (a controller reads the same
        blocks every cycle): the transport is looked up at each call, so it can be replaced."""
        pointer, size, decode = bytes([cls.OFFSET]), cls.SIZE, cls.from_bytes

        def op():
            return decode(self.transport.write_read(self.address, pointer, size))
        return op

    def write_block(self, block: BlockCodec, verify: bool = False) -> None:
        """Write one block in one transaction (CRC appended). With ``verify`` the block is read
        back and compared, and the write repeated if the board did not take it."""
        # raises ValueError (naming the field) before the bus is touched
        self._write_payload(block, block.to_bytes(), verify)

    def _write_payload(self, block: BlockCodec, payload: bytes, verify: bool) -> None:
        """:meth:`write_block` with the block's bytes (``block.to_bytes()``) already made."""
        cls = type(block)
        message = cls.POINTER + payload

        def op():
            self.transport.write(self.address, message)
            if verify:
                self._limit_to_deadline()  # the read-back shares the budget too
                back = self.transport.write_read(self.address, cls.POINTER, cls.SIZE)
                if back != payload:  # bytes for bytes: the board holds exactly what was sent
                    if len(back) != cls.SIZE:
                        raise ValueError(f"{cls.NAME}: expected {cls.SIZE} bytes, got {len(back)}")
                    check_block(cls, back)  # a corrupt read-back is a CRC error, not a mismatch
                    raise _VerifyMismatch(f"block {cls.NAME!r} read back differently "
                                          f"({back.hex()} vs {payload.hex()})")
        self._retry(cls.WRITE_WHAT, op)

    # ------------------------------------------------------------------ identity
    def identity_problems(self, ident: Identity) -> list[str]:
        """What makes ``ident`` another board than this package drives (empty when none)."""
        m = self.MAP
        problems = []
        if ident.magic != m.MAGIC:
            problems.append(f"magic 0x{ident.magic:08X} (expected 0x{m.MAGIC:08X}: is this "
                            f"the right board at this address?)")
        if ident.proto_major != m.PROTO_MAJOR:
            problems.append(f"protocol {ident.proto_major}.{ident.proto_minor} (expected "
                            f"{m.PROTO_MAJOR}.x)")
        if ident.layout_hash != m.LAYOUT_HASH:
            problems.append(f"layout hash 0x{ident.layout_hash:08X} (expected "
                            f"0x{m.LAYOUT_HASH:08X}: the firmware was built from another "
                            "register map)")
        return problems

    def identify(self, check: bool = True) -> Identity:
        m = self.MAP
        raw = self.read_block(m.Identity)
        ident = Identity(raw.magic, raw.proto_major, raw.proto_minor,
                         f"{raw.fw_major}.{raw.fw_minor}.{raw.fw_patch}", raw.hw_rev, raw.layout_hash)
        if check:
            problems = self.identity_problems(ident)
            if problems:
                raise BoardIdentityError(
                    f"{self.name} reported " + "; ".join(problems) + ". Flash the firmware built "
                    "from this checkout (see docs/flashing.md) or install the matching kobot version."
                )
            if ident.proto_minor != m.PROTO_MINOR:
                log.warning("%s speaks protocol %d.%d, this host %d.%d: only the common registers "
                            "are used", self.name, ident.proto_major, ident.proto_minor,
                            m.PROTO_MAJOR, m.PROTO_MINOR)
        return ident

    def read_diagnostics(self):
        return self.read_block(self.MAP.Diagnostics)


class _VerifyMismatch(Exception):
    pass


def _what(what) -> str:
    """An operation's name for an error: given as text or as a function that makes it."""
    return what if isinstance(what, str) else what()


def _changed(block, **changes):
    """``dataclasses.replace`` for the generated blocks (plain dataclasses, every field an init
    field), without its per-call field introspection: the command is rebuilt every cycle."""
    values = dict(block.__dict__)
    values.update(changes)
    return type(block)(**values)


# ---------------------------------------------------------------------- LLC
class LlcClient(BoardClient):
    """The LLC board: tracks, encoders, floor sensors, UART bridge."""

    MAP = llc_map

    def __init__(self, transport: Transport, address: int | None = None, **kw) -> None:
        super().__init__(transport, address, **kw)
        self.command = llc_map.Command()  # the last command sent: resent by heartbeat()
        # (command, its fields then, the set_wheel_speeds arguments, its bytes)
        self._last_velocity: tuple | None = None

    def read_telemetry(self) -> llc_map.Telemetry:
        return self.read_block(llc_map.Telemetry)

    def send_command(self, command: llc_map.Command | None = None, verify: bool = False) -> None:
        """Write the command (``verify``: read it back, and write again if the board did not
        take it, e.g. a write lost on the bus)."""
        if command is not None:
            self.command = command
        self.write_block(self.command, verify=verify)

    heartbeat = send_command

    def set_wheel_speeds(self, left_m_s: float, right_m_s: float, status_clear: int = 0,
                         verify: bool = False) -> None:
        # A robot mostly sends the command it sent last cycle: its bytes (range checks, packing
        # and CRC) are made again only when a field differs from the last one encoded here.
        last = self._last_velocity
        if last is not None and last[0] is self.command and last[1] == self.command.__dict__ \
                and last[2] == (left_m_s, right_m_s, status_clear):
            self._write_payload(self.command, last[3], verify)
            return
        command = _changed(self.command, control_mode=llc_map.ControlMode.VELOCITY,
                           wheel_speed_setpoint_m_s=(left_m_s, right_m_s),
                           status_clear=status_clear)
        self.command = command  # as send_command: kept even if its bytes cannot be made
        payload = command.to_bytes()  # ValueError (naming the field) before the bus is touched
        self._last_velocity = (command, dict(command.__dict__), (left_m_s, right_m_s, status_clear),
                               payload)
        self._write_payload(command, payload, verify)

    def set_pwm(self, left: float, right: float) -> None:
        self.send_command(replace(self.command, control_mode=llc_map.ControlMode.PWM,
                                  pwm_duty_setpoint=(left, right)))

    def stop(self, brake: bool = False, verify: bool = False) -> None:
        mode = llc_map.ControlMode.BRAKE if brake else llc_map.ControlMode.OFF
        self.send_command(replace(self.command, control_mode=mode,
                                  wheel_speed_setpoint_m_s=(0.0, 0.0), pwm_duty_setpoint=(0.0, 0.0)),
                          verify=verify)

    def clear_status(self, bits: int) -> None:
        self.send_command(replace(self.command, status_clear=int(bits)))
        self.command = replace(self.command, status_clear=0)

    def move_by_counts(self, left_counts: int, right_counts: int, speed_m_s: float) -> int:
        """Start a position move; returns its move_seq (compare with telemetry.move_done_seq)."""
        seq = (self.command.move_seq + 1) & 0xFF
        self.send_command(replace(self.command, control_mode=llc_map.ControlMode.POSITION,
                                  move_target_counts=(int(left_counts), int(right_counts)),
                                  wheel_speed_setpoint_m_s=(abs(speed_m_s), abs(speed_m_s)),
                                  move_seq=seq))
        return seq

    def move_by_distance(self, left_m: float, right_m: float, speed_m_s: float,
                         wheel_radius_m: float = WHEEL_RADIUS_M,
                         counts_per_rev: int = COUNTS_PER_REV) -> int:
        per_m = counts_per_rev / (2 * math.pi * wheel_radius_m)
        return self.move_by_counts(round(left_m * per_m), round(right_m * per_m), speed_m_s)

    def move_done(self, seq: int, telemetry: llc_map.Telemetry | None = None) -> bool:
        tel = telemetry or self.read_telemetry()
        return tel.move_done_seq == seq

    def read_config(self) -> llc_map.Config:
        return self.read_block(llc_map.Config)

    def configure(self, **changes) -> llc_map.Config:
        """Change configuration fields (SI names, e.g. pid_kp_s_m=(6.0, 6.0),
        command_timeout_s=0.5); read-modify-write with read-back verification."""
        cfg = replace(self.read_config(), **changes)
        self.write_block(cfg, verify=True)
        return cfg

    def configure_pid(self, kp_s_m=None, ki_per_m=None, kd_s2_m=None, feedforward_s_m=None):
        def both(v):
            return None if v is None else (tuple(v) if isinstance(v, (tuple, list)) else (v, v))
        changes = {k: both(v) for k, v in (("pid_kp_s_m", kp_s_m), ("pid_ki_per_m", ki_per_m),
                                           ("pid_kd_s2_m", kd_s2_m),
                                           ("feedforward_s_m", feedforward_s_m)) if v is not None}
        return self.configure(**changes)

    def calibrate_floor(self, black_counts, white_counts) -> llc_map.FloorCalibration:
        """Store the raw ADC readings of each floor sensor over black and over white."""
        cal = llc_map.FloorCalibration(floor_black=tuple(int(v) for v in black_counts),
                                       floor_white=tuple(int(v) for v in white_counts))
        for b, w in zip(cal.floor_black, cal.floor_white):
            if b == w:
                raise ValueError("a floor sensor reads the same over black and white: check that "
                                 "it is over the floor and that both readings were taken")
        self.write_block(cal, verify=True)
        return cal

    def uart_write(self, data: bytes) -> None:
        for i in range(0, len(data), 16):
            chunk = bytes(data[i:i + 16])
            self.write_block(llc_map.UartTx(uart_tx_len=len(chunk),
                                            uart_tx_data=tuple(chunk.ljust(16, b"\0"))))

    def uart_read(self) -> bytes:
        """Bytes received from the legacy sensor (consumed after a CRC-checked read)."""
        rx = self.read_block(llc_map.UartRx)
        data = bytes(rx.uart_rx_data[:rx.uart_rx_len])
        if data:
            self.write_block(llc_map.UartTx(uart_rx_consume=len(data)))
        return data


# ---------------------------------------------------------------------- RnB
#: an RnB range register at this value (protocol 2.1) means "no range measured": nothing in
#: range, no data, or a robot heard beyond time-of-flight range. It never means touching: the
#: firmware reports an object at the sensor face as the nearest range, 1 mm.
RNB_RANGE_UNMEASURED_M = robot.RNB_RANGE_UNMEASURED_MM * 1e-3


def rnb_range_m(register_m: float) -> float:
    """An RnB range register (range_m[k], nearest_*_range_m) as a distance: ``math.inf`` when no
    range was measured, so that a robot heard but not ranged is never taken for one touching."""
    return math.inf if register_m <= RNB_RANGE_UNMEASURED_M else register_m


@dataclass(frozen=True)
class Sector:
    index: int          # 0 front, counter-clockwise
    bearing_rad: float  # 2*pi*index/8, wrapped to -pi..pi
    range_m: float      # math.inf when nothing is seen or no range was measured
    kind: str           # "none", "obstacle", "robot", "no_data"
    signal: int
    robot_id: int       # -1 when none


@dataclass
class RnbReading:
    telemetry: rnb_map.Telemetry
    sectors: list[Sector] = field(default_factory=list)


class RnbClient(BoardClient):
    """The range-and-bearing board: eight sectors, robot IDs, nearest robot and obstacle."""

    MAP = rnb_map
    N_SECTORS = 8
    LEGACY_ORDER = (4, 3, 2, 1, 0, 7, 6, 5)  # registers read by the old Pi driver, front first

    def read_telemetry(self) -> rnb_map.Telemetry:
        return self.read_block(rnb_map.Telemetry)

    def read_sectors(self) -> RnbReading:
        tel = self.read_telemetry()
        sectors = []
        for k in range(self.N_SECTORS):
            kind = rnb_map.SectorClass(tel.sector_class[k]).name.lower()
            bearing = math.atan2(math.sin(2 * math.pi * k / 8), math.cos(2 * math.pi * k / 8))
            rng = rnb_range_m(tel.range_m[k]) if kind in ("obstacle", "robot") else math.inf
            rid = tel.robot_id_seen[k]
            sectors.append(Sector(k, bearing, rng, kind, tel.signal[k], -1 if rid == robot.RNB_NO_ROBOT_ID else rid))
        return RnbReading(tel, sectors)

    def __init__(self, transport: Transport, address: int | None = None, **kw) -> None:
        super().__init__(transport, address, **kw)
        self.command = rnb_map.Command()

    def send_command(self, command: rnb_map.Command | None = None) -> None:
        if command is not None:
            self.command = command
        self.write_block(self.command)

    heartbeat = send_command

    def set_emitter(self, on: bool) -> None:
        self.send_command(replace(self.command, emitter_enable=int(bool(on))))

    def configure(self, **changes) -> rnb_map.Config:
        cfg = replace(self.read_block(rnb_map.Config), **changes)
        self.write_block(cfg, verify=True)
        return cfg

    # ---- the IR data link (docs/design/ir-link.md): the MAC is the caller's (kobot.controller.irlink)
    def ir_send(self, msg_type: int, seq: int, payload: bytes, mac: bytes) -> None:
        """Queue one data frame in the board's IR outbox (watch status ir_tx_busy / ir_sent)."""
        payload, mac = bytes(payload), bytes(mac)
        empty = rnb_map.IrOutbox()
        n = len(empty.ir_tx_payload)
        if len(payload) > n or len(mac) != len(empty.ir_tx_mac):
            raise ValueError(f"an IR frame carries 0..{n} payload bytes and a 4-byte MAC")
        self.write_block(rnb_map.IrOutbox(ir_tx_send=1, ir_tx_type=int(msg_type), ir_tx_seq=int(seq),
                                          ir_tx_len=len(payload),
                                          ir_tx_payload=tuple(payload.ljust(n, b"\0")),
                                          ir_tx_mac=tuple(mac)))

    def read_ir_inbox(self) -> rnb_map.IrInbox:
        """The oldest received frame (ir_rx_tag 0: none); reading does not consume it."""
        return self.read_block(rnb_map.IrInbox)

    def ir_consume(self, tag: int) -> None:
        """Free the inbox frame with this tag: sent with the command, and with every heartbeat
        after it (harmless: the next frame has another tag)."""
        self.send_command(replace(self.command, ir_rx_consume=int(tag) & 0xFF))

    def read_legacy(self) -> list[tuple[int, bool]]:
        """The legacy window as the lab's Kobot package reads it: [(level, is_robot)] front first,
        level 0 = nothing in range .. 7 = touching; (-1, False) for a sector with no data (0xFF)."""
        raw = self.read_raw(0x00, 8)
        out = []
        for reg in self.LEGACY_ORDER:
            b = raw[reg]
            out.append((-1, False) if b == 0xFF else (b & 0x7F, b >= 128))
        return out
