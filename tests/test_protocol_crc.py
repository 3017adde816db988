"""The protocol's checksums match their published check values, computed by an independent
implementation (crcmod) where one exists."""

import crcmod
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kobot.protocol import crc as crc_module
from kobot.protocol.crc import (
    BLOCK_CRC_INIT,
    BLOCK_CRC_POLY,
    block_crc,
    block_crc_python,
    check_ok,
    crc8,
    crc16,
    crc16_block,
    crc32,
    seal,
)


def test_crc8_smbus_check_value():
    assert crc8(b"123456789") == 0xF4


def test_crc32_check_value():
    assert crc32(b"123456789") == 0xCBF43926


def test_crc16_ccitt_false_check_value():
    assert crc16(b"123456789") == 0x29B1


def test_the_block_crc_is_koopmans_0xd175_as_crcmod_computes_it():
    # Koopman's 0xD175 (implicit +1) is 0x1A2EB with the x^16 term: 0xA2EB in "normal" form
    assert (0xD175 << 1 | 1) == 0x1A2EB == (1 << 16) | BLOCK_CRC_POLY
    reference = crcmod.mkCrcFun(0x1A2EB, initCrc=BLOCK_CRC_INIT, rev=False, xorOut=0)
    assert crc16_block(b"123456789") == reference(b"123456789") == 0x9DB1
    for data in (b"", b"\x00" * 64, bytes(range(256)), b"\xff" * 3):
        assert crc16_block(data) == reference(data)


def test_the_check_covers_address_offset_and_bytes():
    body = bytes(range(20))
    reference = crcmod.mkCrcFun(0x1A2EB, initCrc=0xFFFF, rev=False, xorOut=0)
    assert block_crc(0x14, 0x10, body) == reference(b"\x14\x10" + body)
    sealed = seal(0x14, 0x10, body)
    assert sealed[-2:] == reference(b"\x14\x10" + body).to_bytes(2, "big")  # big-endian
    assert check_ok(0x14, 0x10, sealed)
    assert not check_ok(0x60, 0x10, sealed) and not check_ok(0x14, 0x11, sealed)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=80), st.integers(0, 0x7F), st.integers(0, 0xFF))
def test_the_block_check_agrees_with_crcmod_for_any_length_board_and_offset(body, address, offset):
    """Two bytes per table step, an odd byte last, the (address, offset) word folded into the
    initial value: all of it checked against crcmod's bitwise definition."""
    reference = crcmod.mkCrcFun(0x1A2EB, initCrc=0xFFFF, rev=False, xorOut=0)
    assert crc16_block(body) == reference(body)
    want = reference(bytes([address, offset]) + body)
    # the Python tables (a robot without crcmod's C code) and what block_crc runs here
    assert block_crc_python(address, offset, body) == want
    assert block_crc(address, offset, body) == want
    assert block_crc(address, offset, bytearray(body)) == want
    assert block_crc(address, offset, memoryview(body)) == want


def test_block_crc_runs_crcmods_c_code_where_it_is_built_and_the_python_tables_elsewhere():
    """The clients check every block they read: in C when crcmod has its extension (a robot
    with python3-crcmod), in Python otherwise; both are the same function of the bytes."""
    import sys

    uses_c = getattr(sys.modules.get("crcmod.crcmod"), "_usingExtension", False)
    assert (block_crc is not block_crc_python) == bool(uses_c)
    assert crc_module._crcmod_block_crc() is None or uses_c


@pytest.mark.parametrize("size", [16, 22, 44, 64])
def test_zero_blocks_never_check_out(size):
    """Zeros (a bus stuck low, an erased buffer) are not a valid block at any offset of either
    board: the non-zero initial value and the address in the check see to it."""
    for address in (0x14, 0x60):
        for offset in range(256 - size):
            assert not check_ok(address, offset, bytes(size))
