"""The protocol's checksums.

- The block check (protocol 2): CRC-16, polynomial 0xA2EB (x^16 + x^15 + x^13 + x^9 + x^7 + x^6 +
  x^5 + x^3 + x + 1; Koopman's 0xD175, "CRC-16F/4.2": HD=4 up to 32751 data bits, HD=6 up to 93),
  initial value 0xFFFF, no reflection, no final xor, computed over the slave's 7-bit I2C address,
  the block's register offset and the block's bytes, and stored big-endian (most significant byte
  first, as the bits go out on the bus) in the block's last two bytes. See :func:`block_crc`.
- CRC-8/SMBUS (poly 0x07, init 0x00): protocol 1's block check, kept for the figures that show why
  it went (``kobot protocol crc``) and for the SMBus PEC byte.
- CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF): the serial framing.
- CRC-32/ISO-HDLC (zlib's): the layout hash of a spec.
"""

from __future__ import annotations

import binascii
import struct
import sys
import zlib
from array import array

BLOCK_CRC_POLY = 0xA2EB
BLOCK_CRC_INIT = 0xFFFF
BLOCK_CRC_BYTES = 2


def _crc8_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


def _crc16_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
        table.append(crc)
    return tuple(table)


_CRC8 = _crc8_table()
_CRC16_BLOCK = _crc16_table(BLOCK_CRC_POLY)


def crc8(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-8/SMBUS (the SMBus PEC polynomial). crc8(b"123456789") == 0xF4."""
    table = _CRC8
    for b in bytes(data):
        crc = table[crc ^ b]
    return crc


# Two bytes per step: the register is 16 bits wide, so one step over a big-endian word w is
# crc = T[crc ^ w] with T[x] = the byte table applied to x's high, then its low byte. Built at
# the first check (65 536 entries, 128 KB; a few ms here), not at import.
_CRC16_WORDS: array | None = None
_WORD_STRUCTS: dict[int, struct.Struct] = {}


def _word_table() -> array:
    global _CRC16_WORDS
    if _CRC16_WORDS is None:
        t8 = _CRC16_BLOCK
        _CRC16_WORDS = array("H", [((t8[hi] << 8) & 0xFFFF) ^ t8[(t8[hi] >> 8) ^ lo]
                                   for hi in range(256) for lo in range(256)])
    return _CRC16_WORDS


def crc16_block(data: bytes | bytearray | memoryview, crc: int = BLOCK_CRC_INIT) -> int:
    """The block check's CRC-16 (poly 0xA2EB, init 0xFFFF, MSB first, no final xor).
    crc16_block(b"123456789") == 0x9DB1."""
    data = bytes(data)
    n = len(data)
    words = _WORD_STRUCTS.get(n)
    if words is None:
        words = _WORD_STRUCTS[n] = struct.Struct(f">{n >> 1}H")
    table = _CRC16_WORDS or _word_table()
    for w in words.unpack_from(data):
        crc = table[crc ^ w]
    if n & 1:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC16_BLOCK[(crc >> 8) ^ data[-1]]
    return crc


def block_crc_python(address: int, offset: int, body: bytes | bytearray | memoryview) -> int:
    """:func:`block_crc` in Python (the word table above): what runs without crcmod's C code."""
    table = _CRC16_WORDS or _word_table()
    # the (address, offset) prefix is one word, taken from the initial value
    return crc16_block(body, table[BLOCK_CRC_INIT ^ ((address & 0x7F) << 8 | (offset & 0xFF))])


def _crcmod_block_crc():
    """:func:`block_crc` through crcmod's C extension (on a robot Raspberry Pi OS Bookworm's
    python3-crcmod), or None where crcmod is missing or runs in pure Python. A controller checks
    two or three blocks per cycle: in C that is ~0.3 us a block instead of ~3 us here."""
    try:
        import crcmod
    except ImportError:
        return None
    # its pure-Python fallback (no compiler when it was installed) is no faster than ours
    if not getattr(sys.modules.get("crcmod.crcmod"), "_usingExtension", False):
        return None
    crc = crcmod.mkCrcFun(0x10000 | BLOCK_CRC_POLY, initCrc=BLOCK_CRC_INIT, rev=False, xorOut=0)
    starts: dict[int, int] = {}  # (address, offset) word -> the register after it

    def block_crc(address: int, offset: int, body: bytes | bytearray | memoryview) -> int:
        key = (address & 0x7F) << 8 | (offset & 0xFF)
        start = starts.get(key)
        if start is None:
            start = starts[key] = crc(key.to_bytes(2, "big"))
        return crc(body, start)

    block_crc.__doc__ = block_crc_python.__doc__
    return block_crc


#: The check of one block: CRC-16 over (7-bit I2C address, register offset, the block's bytes
#: before its CRC), ``block_crc(address, offset, body) -> int``. Covering the address and the
#: offset means a block read from the wrong board, or written at a pointer that a bit error
#: moved, never checks out. crcmod's C code when it is there, else :func:`block_crc_python`
#: (the same values: tests/test_protocol_crc.py checks both against crcmod's definition).
block_crc = _crcmod_block_crc() or block_crc_python


def seal(address: int, offset: int, body: bytes | bytearray | memoryview) -> bytes:
    """``body`` followed by its block check, big-endian."""
    return bytes(body) + block_crc(address, offset, body).to_bytes(2, "big")


def check_ok(address: int, offset: int, block: bytes | bytearray | memoryview) -> bool:
    """Whether a whole block (body + 2 CRC bytes) carries its valid check."""
    block = bytes(block)
    return len(block) > 2 and block_crc(address, offset, block[:-2]) == int.from_bytes(block[-2:], "big")


def crc16(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE. crc16(b"123456789") == 0x29B1 (binascii's CRC-CCITT, in C)."""
    return binascii.crc_hqx(bytes(data), crc)


def crc32(data: bytes | bytearray | memoryview) -> int:
    """CRC-32/ISO-HDLC. crc32(b"123456789") == 0xCBF43926."""
    return zlib.crc32(bytes(data)) & 0xFFFFFFFF
