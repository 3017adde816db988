"""Register map of the RNB board: Range-and-bearing board: 8 time-of-flight sectors that tell robots from obstacles.

Generated from protocol/rnb.toml by `kobot protocol generate`. DO NOT EDIT: change the spec and regenerate (`make generate`).
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass
from typing import ClassVar

from kobot.protocol.blocks import BlockCodec, FieldSpec

BOARD = "rnb"
I2C_ADDRESS = 0x60
MAGIC = 0x4252424B
PROTO_MAJOR = 2
PROTO_MINOR = 2
LAYOUT_HASH = 0x8F5052BE
MAP_SIZE = 254
BUS_HZ = 100000


class SectorClass(enum.IntEnum):
    NONE = 0  # nothing within max_range
    OBSTACLE = 1  # an object without a valid robot ID burst (wall, box)
    ROBOT = 2  # an object that sent a valid robot ID burst
    NO_DATA = 3  # the sector's sensor does not answer


class ResetCause(enum.IntEnum):
    UNKNOWN = 0  # no reset flag was set
    POWER_ON = 1  # power-on / power-down reset
    PIN = 2  # NRST pin
    WATCHDOG = 3  # independent or window watchdog
    SOFTWARE = 4  # software reset (SYSRESETREQ)
    BROWN_OUT = 5  # supply dropped below the PVD threshold before the reset


class Status(enum.IntFlag):
    CMD_TIMEOUT = 1 << 0  # no valid command for command_timeout_ms (the board keeps ranging)
    CLAMPED = 1 << 1  # a written value was outside its range and was clamped
    CRC_ERROR = 1 << 2  # a write was rejected because its block check (CRC-16) did not match
    WRITE_REJECTED = 1 << 3  # a write to a read-only register, a hole, past the map, a partial block or an unknown enum value was rejected
    BUS_ERROR = 1 << 4  # the I2C slave peripheral saw a bus error, arbitration loss or overrun
    WATCHDOG_RESET = 1 << 5  # the last reset was caused by the watchdog
    BROWN_OUT = 1 << 6  # the last reset followed a supply brown-out
    SENSOR_FAULT = 1 << 7  # at least one ranging sensor does not answer (see sensor_ok)
    EMITTER_OFF = 1 << 8  # IR emission is disabled: other robots see this one as an obstacle
    IR_SENT = 1 << 9  # a data frame from the IR outbox went on air whole
    IR_RECEIVED = 1 << 10  # the IR inbox holds a frame not yet consumed (ir_rx_tag != 0)
    IR_CRC_FAILED = 1 << 11  # an IR data frame was heard whole but its CRC-16 did not match (err_ir_crc)
    IR_COLLIDED = 1 << 12  # an IR data frame was broken: one heard broken after its header (another transmission, or noise), or this board's own frame aborted because another carrier appeared in its spaces (err_ir_collision)
    IR_TX_BUSY = 1 << 13  # the IR outbox holds a frame waiting for the channel or on air


STATUS_STICKY_MASK = 0x1A7E


@dataclass
class Legacy(BlockCodec):
    """One byte per sensor as the KOVAN lab's Kobot ROS package (github cemoke/kobot) reads it: level 0 = nothing in range, 1..7 growing as the object nears (level = 7 - range * 7 / max_range, 7 = touching), +128 when the object is a robot (128 = a robot heard beyond time-of-flight range); 0xFF = sensor out of service or no scan yet, a byte that package refuses (its fallback then treats the sector as nearing). Register r holds sector (4 - r) mod 8, so reading registers [4, 3, 2, 1, 0, 7, 6, 5] gives sectors 0..7, front first counter-clockwise. No CRC: that package reads it byte by byte with read_byte_data.

    Block 'legacy' (legacy) at 0x00, 8 bytes."""

    legacy_level: tuple[int, int, int, int, int, int, int, int] = (255, 255, 255, 255, 255, 255, 255, 255)

    NAME: ClassVar[str] = "legacy"
    ADDRESS: ClassVar[int] = 0x60
    OFFSET: ClassVar[int] = 0x00
    SIZE: ClassVar[int] = 8
    HAS_CRC: ClassVar[bool] = False
    WRITABLE: ClassVar[bool] = False
    FORMAT: ClassVar[struct.Struct] = struct.Struct("<BBBBBBBB")
    FIELDS: ClassVar[tuple[FieldSpec, ...]] = (
        FieldSpec("legacy_level", "legacy_level", 8, 1.0, None, None, "int", "count"),
    )


@dataclass
class Identity(BlockCodec):
    """What the board is: checked by the client before anything else.

    Block 'identity' (identity) at 0x08, 16 bytes, CRC-16 block check in the last two bytes."""

    magic: int = 1112687179
    layout_hash: int = 2404405950
    proto_major: int = 2
    proto_minor: int = 2
    fw_major: int = 0
    fw_minor: int = 0
    fw_patch: int = 0
    hw_rev: int = 0

    NAME: ClassVar[str] = "identity"
    ADDRESS: ClassVar[int] = 0x60
    OFFSET: ClassVar[int] = 0x08
    SIZE: ClassVar[int] = 16
    HAS_CRC: ClassVar[bool] = True
    WRITABLE: ClassVar[bool] = False
    FORMAT: ClassVar[struct.Struct] = struct.Struct("<IIBBBBBB2s")
    FIELDS: ClassVar[tuple[FieldSpec, ...]] = (
        FieldSpec("magic", "magic", 1, 1.0, None, None, "int", ""),
        FieldSpec("layout_hash", "layout_hash", 1, 1.0, None, None, "int", ""),
        FieldSpec("proto_major", "proto_major", 1, 1.0, None, None, "int", ""),
        FieldSpec("proto_minor", "proto_minor", 1, 1.0, None, None, "int", ""),
        FieldSpec("fw_major", "fw_major", 1, 1.0, None, None, "int", ""),
        FieldSpec("fw_minor", "fw_minor", 1, 1.0, None, None, "int", ""),
        FieldSpec("fw_patch", "fw_patch", 1, 1.0, None, None, "int", ""),
        FieldSpec("hw_rev", "hw_rev", 1, 1.0, None, None, "int", ""),
    )


@dataclass
class Command(BlockCodec):
    """Written by the controller once per cycle; applied at STOP only when the CRC matches.

    Block 'command' (command) at 0x18, 6 bytes, CRC-16 block check in the last two bytes."""

    status_clear: int = 0
    emitter_enable: int = 1
    ir_rx_consume: int = 0

    NAME: ClassVar[str] = "command"
    ADDRESS: ClassVar[int] = 0x60
    OFFSET: ClassVar[int] = 0x18
    SIZE: ClassVar[int] = 6
    HAS_CRC: ClassVar[bool] = True
    WRITABLE: ClassVar[bool] = True
    FORMAT: ClassVar[struct.Struct] = struct.Struct("<HBB2s")
    FIELDS: ClassVar[tuple[FieldSpec, ...]] = (
        FieldSpec("status_clear", "status_clear", 1, 1.0, None, None, "int", ""),
        FieldSpec("emitter_enable", "emitter_enable", 1, 1.0, 0, 1, "int", ""),
        FieldSpec("ir_rx_consume", "ir_rx_consume", 1, 1.0, None, None, "int", "count"),
    )


@dataclass
class Config(BlockCodec):
    """Ranging, filtering and identification settings.

    Block 'config' (config) at 0x20, 12 bytes, CRC-16 block check in the last two bytes."""

    command_timeout_s: float = 1.0  # s
    max_range_m: float = 0.2  # m
    robot_id: int = 0
    sample_rate_hz: int = 25  # Hz
    median_window: int = 3
    config_reserved: int = 0
    max_range_step_m: float = 0.06  # m

    NAME: ClassVar[str] = "config"
    ADDRESS: ClassVar[int] = 0x60
    OFFSET: ClassVar[int] = 0x20
    SIZE: ClassVar[int] = 12
    HAS_CRC: ClassVar[bool] = True
    WRITABLE: ClassVar[bool] = True
    FORMAT: ClassVar[struct.Struct] = struct.Struct("<HHBBBBH2s")
    FIELDS: ClassVar[tuple[FieldSpec, ...]] = (
        FieldSpec("command_timeout_s", "command_timeout_ms", 1, 0.001, 50, 10000, "int", "s"),
        FieldSpec("max_range_m", "max_range", 1, 0.001, 20, 2000, "int", "m"),
        FieldSpec("robot_id", "robot_id", 1, 1.0, 0, 254, "int", "count"),
        FieldSpec("sample_rate_hz", "sample_rate", 1, 1.0, 5, 50, "int", "Hz"),
        FieldSpec("median_window", "median_window", 1, 1.0, 1, 7, "int", "count"),
        FieldSpec("config_reserved", "config_reserved", 1, 1.0, 0, 0, "int", ""),
        FieldSpec("max_range_step_m", "max_range_step", 1, 0.001, 1, 2000, "int", "m"),
    )


@dataclass
class Telemetry(BlockCodec):
    """Published after every complete scan of the eight sectors; a read from its start returns one scan.

    Block 'telemetry' (telemetry) at 0x30, 64 bytes, CRC-16 block check in the last two bytes."""

    seq: int = 0
    uptime_s: float = 0.0  # s
    status: int = 0
    sensor_ok: int = 255
    telemetry_reserved: int = 0
    range_m: tuple[float, float, float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # m
    sector_class: tuple[int, int, int, int, int, int, int, int] = (0, 0, 0, 0, 0, 0, 0, 0)
    signal: tuple[int, int, int, int, int, int, int, int] = (0, 0, 0, 0, 0, 0, 0, 0)
    robot_id_seen: tuple[int, int, int, int, int, int, int, int] = (255, 255, 255, 255, 255, 255, 255, 255)
    nearest_robot_range_m: float = 0.0  # m
    nearest_robot_bearing_rad: float = 0.0  # rad
    nearest_obstacle_range_m: float = 0.0  # m
    nearest_obstacle_bearing_rad: float = 0.0  # rad
    nearest_robot_id: int = 255
    telemetry_reserved2: int = 0

    NAME: ClassVar[str] = "telemetry"
    ADDRESS: ClassVar[int] = 0x60
    OFFSET: ClassVar[int] = 0x30
    SIZE: ClassVar[int] = 64
    HAS_CRC: ClassVar[bool] = True
    WRITABLE: ClassVar[bool] = False
    FORMAT: ClassVar[struct.Struct] = struct.Struct("<IIHBBHHHHHHHHBBBBBBBBBBBBBBBBBBBBBBBBHhHhBB2s")
    FIELDS: ClassVar[tuple[FieldSpec, ...]] = (
        FieldSpec("seq", "seq", 1, 1.0, None, None, "int", ""),
        FieldSpec("uptime_s", "uptime", 1, 0.001, None, None, "int", "s"),
        FieldSpec("status", "status", 1, 1.0, None, None, "int", ""),
        FieldSpec("sensor_ok", "sensor_ok", 1, 1.0, None, None, "int", ""),
        FieldSpec("telemetry_reserved", "telemetry_reserved", 1, 1.0, None, None, "int", ""),
        FieldSpec("range_m", "range", 8, 0.001, None, None, "int", "m"),
        FieldSpec("sector_class", "sector_class", 8, 1.0, 0, 3, "int", ""),
        FieldSpec("signal", "signal", 8, 1.0, None, None, "int", "count"),
        FieldSpec("robot_id_seen", "robot_id_seen", 8, 1.0, None, None, "int", "count"),
        FieldSpec("nearest_robot_range_m", "nearest_robot_range", 1, 0.001, None, None, "int", "m"),
        FieldSpec("nearest_robot_bearing_rad", "nearest_robot_bearing", 1, 0.001, None, None, "int", "rad"),
        FieldSpec("nearest_obstacle_range_m", "nearest_obstacle_range", 1, 0.001, None, None, "int", "m"),
        FieldSpec("nearest_obstacle_bearing_rad", "nearest_obstacle_bearing", 1, 0.001, None, None, "int", "rad"),
        FieldSpec("nearest_robot_id", "nearest_robot_id", 1, 1.0, None, None, "int", "count"),
        FieldSpec("telemetry_reserved2", "telemetry_reserved2", 1, 1.0, None, None, "int", ""),
    )


@dataclass
class Diagnostics(BlockCodec):
    """Error counters (saturating at 65535) and reset information.

    Block 'diagnostics' (diagnostics) at 0x70, 24 bytes, CRC-16 block check in the last two bytes."""

    err_crc: int = 0
    err_rejected: int = 0
    err_clamped: int = 0
    err_timeout: int = 0
    err_bus: int = 0
    err_i2c_reset: int = 0
    err_sensor: int = 0
    reset_cause: int = 0
    diagnostics_reserved: int = 0
    err_ir_crc: int = 0
    err_ir_collision: int = 0
    err_ir_dropped: int = 0

    NAME: ClassVar[str] = "diagnostics"
    ADDRESS: ClassVar[int] = 0x60
    OFFSET: ClassVar[int] = 0x70
    SIZE: ClassVar[int] = 24
    HAS_CRC: ClassVar[bool] = True
    WRITABLE: ClassVar[bool] = False
    FORMAT: ClassVar[struct.Struct] = struct.Struct("<HHHHHHHBBHHH2s")
    FIELDS: ClassVar[tuple[FieldSpec, ...]] = (
        FieldSpec("err_crc", "err_crc", 1, 1.0, None, None, "int", ""),
        FieldSpec("err_rejected", "err_rejected", 1, 1.0, None, None, "int", ""),
        FieldSpec("err_clamped", "err_clamped", 1, 1.0, None, None, "int", ""),
        FieldSpec("err_timeout", "err_timeout", 1, 1.0, None, None, "int", ""),
        FieldSpec("err_bus", "err_bus", 1, 1.0, None, None, "int", ""),
        FieldSpec("err_i2c_reset", "err_i2c_reset", 1, 1.0, None, None, "int", ""),
        FieldSpec("err_sensor", "err_sensor", 1, 1.0, None, None, "int", ""),
        FieldSpec("reset_cause", "reset_cause", 1, 1.0, 0, 5, "int", ""),
        FieldSpec("diagnostics_reserved", "diagnostics_reserved", 1, 1.0, None, None, "int", ""),
        FieldSpec("err_ir_crc", "err_ir_crc", 1, 1.0, None, None, "int", ""),
        FieldSpec("err_ir_collision", "err_ir_collision", 1, 1.0, None, None, "int", ""),
        FieldSpec("err_ir_dropped", "err_ir_dropped", 1, 1.0, None, None, "int", ""),
    )


@dataclass
class IrOutbox(BlockCodec):
    """Queue one IR data frame for sending (the inbox is acknowledged with the command block's ir_rx_consume). The board adds its robot_id, the line code's preamble and the frame's CRC-16; the MAC is the sender's (HMAC-SHA256 under the swarm key over robot_id, type, seq, len, payload, first 4 bytes: kobot.controller.irlink). The board holds up to 2 frames; it sends each after the channel has been idle (listen before talk) and a random back-off, between its ID bursts, and retries a frame aborted by a collision up to 4 times. Write-only: reads return 0.

    Block 'ir_outbox' (bridge) at 0x88, 58 bytes, CRC-16 block check in the last two bytes."""

    ir_tx_send: int = 0
    ir_tx_type: int = 0
    ir_tx_seq: int = 0
    ir_tx_len: int = 0
    ir_tx_payload: tuple[int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int] = (0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    ir_tx_mac: tuple[int, int, int, int] = (0, 0, 0, 0)

    NAME: ClassVar[str] = "ir_outbox"
    ADDRESS: ClassVar[int] = 0x60
    OFFSET: ClassVar[int] = 0x88
    SIZE: ClassVar[int] = 58
    HAS_CRC: ClassVar[bool] = True
    WRITABLE: ClassVar[bool] = True
    FORMAT: ClassVar[struct.Struct] = struct.Struct("<BBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBB2s")
    FIELDS: ClassVar[tuple[FieldSpec, ...]] = (
        FieldSpec("ir_tx_send", "ir_tx_send", 1, 1.0, 0, 1, "int", ""),
        FieldSpec("ir_tx_type", "ir_tx_type", 1, 1.0, None, None, "int", "count"),
        FieldSpec("ir_tx_seq", "ir_tx_seq", 1, 1.0, None, None, "int", "count"),
        FieldSpec("ir_tx_len", "ir_tx_len", 1, 1.0, 0, 48, "int", "count"),
        FieldSpec("ir_tx_payload", "ir_tx_payload", 48, 1.0, None, None, "int", ""),
        FieldSpec("ir_tx_mac", "ir_tx_mac", 4, 1.0, None, None, "int", ""),
    )


@dataclass
class IrInbox(BlockCodec):
    """The oldest IR data frame received with a valid CRC-16 and not yet consumed (the board queues up to 4). Reading does not consume it: write its ir_rx_tag to ir_rx_consume (command block), so a corrupted read can be retried. The MAC is not checked by the board: the reader checks it (kobot.controller.irlink.decode_frame).

    Block 'ir_inbox' (bridge) at 0xC2, 60 bytes, CRC-16 block check in the last two bytes."""

    ir_rx_tag: int = 0
    ir_rx_sender: int = 255
    ir_rx_type: int = 0
    ir_rx_seq: int = 0
    ir_rx_len: int = 0
    ir_rx_sector: int = 255
    ir_rx_payload: tuple[int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int, int] = (0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    ir_rx_mac: tuple[int, int, int, int] = (0, 0, 0, 0)

    NAME: ClassVar[str] = "ir_inbox"
    ADDRESS: ClassVar[int] = 0x60
    OFFSET: ClassVar[int] = 0xC2
    SIZE: ClassVar[int] = 60
    HAS_CRC: ClassVar[bool] = True
    WRITABLE: ClassVar[bool] = False
    FORMAT: ClassVar[struct.Struct] = struct.Struct("<BBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBBB2s")
    FIELDS: ClassVar[tuple[FieldSpec, ...]] = (
        FieldSpec("ir_rx_tag", "ir_rx_tag", 1, 1.0, None, None, "int", "count"),
        FieldSpec("ir_rx_sender", "ir_rx_sender", 1, 1.0, None, None, "int", "count"),
        FieldSpec("ir_rx_type", "ir_rx_type", 1, 1.0, None, None, "int", "count"),
        FieldSpec("ir_rx_seq", "ir_rx_seq", 1, 1.0, None, None, "int", "count"),
        FieldSpec("ir_rx_len", "ir_rx_len", 1, 1.0, None, None, "int", "count"),
        FieldSpec("ir_rx_sector", "ir_rx_sector", 1, 1.0, None, None, "int", "count"),
        FieldSpec("ir_rx_payload", "ir_rx_payload", 48, 1.0, None, None, "int", ""),
        FieldSpec("ir_rx_mac", "ir_rx_mac", 4, 1.0, None, None, "int", ""),
    )


BLOCKS = {
    "legacy": Legacy,
    "identity": Identity,
    "command": Command,
    "config": Config,
    "telemetry": Telemetry,
    "diagnostics": Diagnostics,
    "ir_outbox": IrOutbox,
    "ir_inbox": IrInbox,
}
