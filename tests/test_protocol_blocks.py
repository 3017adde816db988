"""Every block of both boards round-trips through pack/unpack, SI conversion included."""

import math
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kobot.protocol.blocks import CrcError
from kobot.protocol.crc import seal
from kobot.protocol.generated import llc_map, rnb_map

ALL = [(m.BOARD, cls) for m in (llc_map, rnb_map) for cls in m.BLOCKS.values()]


TYPE_LIMITS = {"B": (0, 255), "b": (-128, 127), "H": (0, 65535), "h": (-32768, 32767),
               "I": (0, 2**32 - 1), "i": (-(2**31), 2**31 - 1)}


def field_strategies(cls):
    """One strategy per field: values that fit its wire type and its valid range."""
    codes = cls.FORMAT.format.lstrip("<")
    out, i = [], 0
    for f in cls.FIELDS:
        code = codes[i]
        i += f.count
        if code == "f":
            lo = f.min if f.min is not None else -1e6
            hi = f.max if f.max is not None else 1e6
            elem = st.floats(lo, hi, width=32, allow_nan=False)
        else:
            lo, hi = TYPE_LIMITS[code]
            lo = max(lo, int(f.min)) if f.min is not None else lo
            hi = min(hi, int(f.max)) if f.max is not None else hi
            elem = st.integers(lo, hi)
        out.append(st.lists(elem, min_size=f.count, max_size=f.count))
    return out


@pytest.mark.parametrize("board,cls", ALL, ids=[f"{b}.{c.NAME}" for b, c in ALL])
def test_block_round_trips_through_bytes(board, cls):
    @settings(max_examples=60, deadline=None)
    @given(st.tuples(*field_strategies(cls)))
    def check(raws):
        flat = [v for raw in raws for v in raw]
        body = cls.FORMAT.pack(*flat, *([b"\0\0"] if cls.HAS_CRC else []))
        if cls.HAS_CRC:
            body = seal(cls.ADDRESS, cls.OFFSET, body[:-2])
        block = cls.from_bytes(body)
        assert block.to_bytes() == body
        assert cls.from_bytes(block.to_bytes()) == block

    check()


def test_si_conversion_of_a_wheel_speed():
    cmd = llc_map.Command(wheel_speed_setpoint_m_s=(0.1, -0.0994))
    raw = cmd.to_raw()
    assert raw[2:4] == [100, -99]
    back = llc_map.Command.from_bytes(cmd.to_bytes())
    assert back.wheel_speed_setpoint_m_s == (pytest.approx(0.1), pytest.approx(-0.099))


def test_a_corrupted_block_is_refused_with_its_crc():
    data = bytearray(llc_map.Telemetry().to_bytes())
    data[5] ^= 0x01
    with pytest.raises(CrcError, match="telemetry: block check"):
        llc_map.Telemetry.from_bytes(data)


def test_a_block_from_another_board_or_offset_is_refused():
    """The check covers the board's address and the block's offset: the same bytes sealed for
    the RnB board, or for another offset, do not read as an LLC block."""
    body = llc_map.Diagnostics().to_bytes()[:-2]
    assert llc_map.Diagnostics.from_bytes(seal(llc_map.I2C_ADDRESS, llc_map.Diagnostics.OFFSET, body))
    for addr, off in ((rnb_map.I2C_ADDRESS, llc_map.Diagnostics.OFFSET),
                      (llc_map.I2C_ADDRESS, llc_map.Diagnostics.OFFSET + 1)):
        with pytest.raises(CrcError):
            llc_map.Diagnostics.from_bytes(seal(addr, off, body))


def test_all_zero_or_all_one_bytes_never_read_as_a_block():
    """A bus stuck low reads zeros, an undriven one 0xFF: neither passes the check of any block."""
    for m in (llc_map, rnb_map):
        for cls in m.BLOCKS.values():
            if cls.HAS_CRC:
                for fill in (0x00, 0xFF):
                    with pytest.raises(CrcError):
                        cls.from_bytes(bytes([fill]) * cls.SIZE)


def test_non_finite_values_are_refused_before_the_bus():
    with pytest.raises(ValueError, match="not a finite number"):
        llc_map.Config(pid_kp_s_m=(math.nan, 1.0)).to_bytes()
    with pytest.raises(ValueError, match="not a finite number"):
        llc_map.Command(wheel_speed_setpoint_m_s=(math.inf, 0.0)).to_bytes()


def test_defaults_are_the_spec_reset_values():
    assert llc_map.Config().command_timeout_s == pytest.approx(0.5)
    assert rnb_map.Config().max_range_m == pytest.approx(0.2)
    assert llc_map.Config().to_bytes() == llc_map.Config.from_bytes(llc_map.Config().to_bytes()).to_bytes()


def test_out_of_range_fractional_and_miscounted_values_are_refused_naming_the_field():
    with pytest.raises(ValueError, match=r"command\.wheel_speed_setpoint_m_s = 0\.2 m/s is outside "
                                         r"its range \[-0\.15, 0\.15\] m/s"):
        llc_map.Command(wheel_speed_setpoint_m_s=(0.2, 0.0)).to_bytes()
    with pytest.raises(ValueError, match=r"command\.control_mode = 9 is outside its range \[0, 4\]"):
        llc_map.Command(control_mode=9).to_bytes()
    with pytest.raises(ValueError, match=r"command\.move_seq: 1\.5 must be a whole number"):
        llc_map.Command(move_seq=1.5).to_bytes()
    with pytest.raises(ValueError, match=r"command\.move_target_counts: expected 2 values, got 3"):
        llc_map.Command(move_target_counts=(1, 2, 3)).to_bytes()
    # a whole float and an int-like enum are taken as the integers they are
    assert llc_map.Command(move_seq=3.0, control_mode=llc_map.ControlMode.VELOCITY).to_raw()[-2:] == [
        int(llc_map.ControlMode.VELOCITY), 3]


def test_a_read_block_holds_the_wire_values_times_their_scale():
    """Decoded against struct directly: every register's raw value, scaled by the spec."""
    raw = list(range(1, 1 + len(rnb_map.Telemetry.FORMAT.unpack(bytes(rnb_map.Telemetry.SIZE))) - 1))
    body = rnb_map.Telemetry.FORMAT.pack(*raw, b"\0\0")[:-2]
    tel = rnb_map.Telemetry.from_bytes(seal(rnb_map.I2C_ADDRESS, rnb_map.Telemetry.OFFSET, body))
    assert tel.seq == 1 and tel.uptime_s == pytest.approx(0.002) and tel.status == 3
    assert tel.range_m == pytest.approx(tuple(0.001 * v for v in raw[5:13]))
    assert tel.sector_class == tuple(raw[13:21])
    assert tel.nearest_robot_id == raw[-2]


def test_every_register_is_encoded_as_its_field_spec_converts_it():
    """The block encoders' inline paths (plain floats scaled and rounded, f32 values, in-range
    integers) give every register the raw value FieldSpec.to_raw gives, and anything else the same
    error: for every field of every block, whole, fractional, huge, rounding-edge and non-finite
    values."""
    import random

    from kobot.protocol.blocks import BlockCodec

    rng = random.Random(25)
    edge = [math.inf, -math.inf, math.nan, 0.0, -0.0, 0.0005, -0.0005, 0.0015, 1.5, 2.5, True]
    for cls in [v for m in (llc_map, rnb_map) for v in vars(m).values()
                if isinstance(v, type) and issubclass(v, BlockCodec) and "OFFSET" in v.__dict__]:
        for f in cls.FIELDS:
            for _ in range(300):
                pick = rng.random()
                value = (rng.uniform(-2, 2) * 10 ** rng.randint(-4, 6) if pick < 0.4 else
                         rng.randint(-70000, 70000) if pick < 0.6 else
                         rng.choice(edge) if pick < 0.7 else
                         float(rng.randint(-2000, 2000)) * f.scale)
                block = cls(**{f.attr: value if f.count == 1 else (value,) * f.count})
                values = [getattr(block, g.attr) for g in cls.FIELDS]
                try:
                    want = [g.to_raw(x, cls.NAME) for g, v in zip(cls.FIELDS, values)
                            for x in ((v,) if g.count == 1 else v)]
                except ValueError as exc:
                    with pytest.raises(ValueError, match=re.escape(str(exc))):
                        block.to_raw()
                else:
                    got = block.to_raw()
                    assert got == want and list(map(type, got)) == list(map(type, want)), (f, value)
