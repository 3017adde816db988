"""The RnB firmware's IR data frames against kobot.controller.irlink, run on the same bytes.

The Python module is the design's executable model (docs/design/ir-link.md); the firmware core
(firmware/rnb/core/rnb_irdata.c, built for the host) is what the board runs. Neither is a copy
of the other: these tests make both encode, and each decode the other's output, and require
them to agree bit for bit; and they send a frame through the board's registers (the outbox
written by the Pi-side client) and check it on air, and one heard back through the inbox.
"""

import ctypes
import subprocess
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kobot.controller import irlink as L
from kobot.protocol.client import RnbClient
from kobot.protocol.generated import rnb_map
from kobot.protocol.transport import InProcessTransport

RNB_DIR = Path(__file__).resolve().parents[1] / "firmware" / "rnb"
LIB = RNB_DIR / "build" / "host" / "librnb_host.so"
KEY = b"swarm key for the tests, 32 byte"


@pytest.fixture(scope="module")
def lib():
    subprocess.run(["make", "-s", "-C", str(RNB_DIR), "host"], check=True)
    lib = ctypes.CDLL(str(LIB))
    vp, u8, u16, u32 = ctypes.c_void_p, ctypes.c_uint8, ctypes.c_uint16, ctypes.c_uint32
    buf = ctypes.c_char_p
    sig = {
        "rnb_ird_build": (u8, [u8, u8, u8, buf, u8, buf, ctypes.c_void_p]),
        "rnb_ird_units": (u8, [buf, u8, u16]),
        "rnb_ird_airtime_us": (u32, [buf, u8]),
        "rnb_host_ird_decode": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_void_p, u32, ctypes.c_void_p]),
        "rnb_sim_new": (vp, [u8, u32]), "rnb_sim_free": (None, [vp]),
        "rnb_sim_run": (u32, [vp, u32]),
        "rnb_sim_data_frame": (None, [vp, u8, u8, buf, u8, u32]),
        "rnb_sim_frames_started": (u32, [vp]),
        "rnb_sim_frame_on_air": (u8, [vp, ctypes.c_void_p]),
        "kobot_slave_start_write": (None, [vp]), "kobot_slave_rx": (None, [vp, u8]),
        "kobot_slave_start_read": (None, [vp]), "kobot_slave_tx": (u8, [vp]),
        "kobot_slave_stop": (None, [vp]),
    }
    for name, (res, args) in sig.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    return lib


def c_build(lib, frame: L.IrFrame, mac: bytes) -> bytes:
    out = ctypes.create_string_buffer(64)
    n = lib.rnb_ird_build(frame.robot_id, frame.type, frame.sequence, bytes(frame.payload),
                          len(frame.payload), bytes(mac), out)
    return out.raw[:n]


def c_durations_us(lib, raw: bytes) -> list[int]:
    out = []
    i = 0
    while (u := lib.rnb_ird_units(raw, len(raw), i)) != 0:
        out.append(u * 300)
        i += 1
    return out


def marks_of(durations_us, on_us=0.0, off_us=0.0):
    t, marks = 0.0, []
    for i, d in enumerate(durations_us):
        if i % 2 == 0:
            marks.append((1000.0 + t + on_us, 1000.0 + t + d + off_us))
        t += d
    return marks


def c_decode(lib, marks) -> bytes | int:
    n = len(marks)
    starts = (ctypes.c_uint32 * n)(*[round(s) for s, _ in marks])
    ends = (ctypes.c_uint32 * n)(*[round(e) for _, e in marks])
    out = ctypes.create_string_buffer(64)
    r = lib.rnb_host_ird_decode(starts, ends, n, out)
    return out.raw[:r] if r > 0 else r


frames = st.builds(L.IrFrame, st.integers(0, 254), st.integers(0, 255), st.integers(0, 255),
                   st.binary(max_size=L.MAX_PAYLOAD_BYTES))


@settings(max_examples=150, deadline=None)
@given(frames)
def test_the_firmware_builds_the_frame_irlink_encodes_bit_for_bit(lib, frame):
    want = L.encode_frame(KEY, frame)
    _, _, _, mac = L.outbox_fields(KEY, frame)
    got = c_build(lib, frame, mac)
    assert got == want
    assert L.decode_frame(KEY, got) == frame


@settings(max_examples=100, deadline=None)
@given(frames, st.floats(100, 250), st.floats(-125, 150))
def test_each_line_code_decoder_reads_the_others_durations(lib, frame, on_us, width_us):
    raw = L.encode_frame(KEY, frame)
    durations = L.frame_durations_us(raw)
    assert c_durations_us(lib, raw) == durations
    assert lib.rnb_ird_airtime_us(raw, len(raw)) * 1e-6 == pytest.approx(
        L.frame_airtime_s(len(frame.payload), frame=raw) - L.RNB_IR_LINK.end_gap_t * L.RNB_IR_LINK.t_s)
    distorted = marks_of(durations, on_us, on_us + width_us)
    assert c_decode(lib, distorted) == raw  # Python's line code -> firmware decoder
    c_marks = marks_of(c_durations_us(lib, raw), on_us, on_us + width_us)
    assert L.decode_frame(KEY, L.durations_to_frame(c_marks)) == frame  # firmware's -> Python's


class _Sim:
    """The simulated board as a slave on an in-process bus."""

    def __init__(self, lib, seed):
        self.lib, self.h = lib, lib.rnb_sim_new(0, seed)

    def start_write(self):
        self.lib.kobot_slave_start_write(self.h)

    def rx(self, b):
        self.lib.kobot_slave_rx(self.h, b)

    def start_read(self):
        self.lib.kobot_slave_start_read(self.h)

    def tx(self):
        return self.lib.kobot_slave_tx(self.h)

    def stop(self):
        self.lib.kobot_slave_stop(self.h)


def test_a_frame_written_to_the_outbox_goes_on_air_as_irlink_encodes_it(lib):
    sim = _Sim(lib, 5)
    try:
        client = RnbClient(InProcessTransport({rnb_map.I2C_ADDRESS: sim}))
        client.configure(robot_id=12)
        frame = L.IrFrame(12, L.TYPE_Q_TABLE, 200, bytes(range(40)))
        client.ir_send(*L.outbox_fields(KEY, frame))
        for _ in range(20):
            lib.rnb_sim_run(sim.h, 50_000)
        assert lib.rnb_sim_frames_started(sim.h) == 1
        out = ctypes.create_string_buffer(64)
        n = lib.rnb_sim_frame_on_air(sim.h, out)
        assert L.decode_frame(KEY, out.raw[:n]) == frame
        status = client.read_telemetry().status
        assert status & rnb_map.Status.IR_SENT and not status & rnb_map.Status.IR_TX_BUSY
    finally:
        lib.rnb_sim_free(sim.h)


def test_a_frame_heard_is_read_from_the_inbox_and_checks_out_with_the_key(lib):
    sim = _Sim(lib, 6)
    try:
        client = RnbClient(InProcessTransport({rnb_map.I2C_ADDRESS: sim}))
        client.configure(robot_id=3)
        frame = L.IrFrame(8, L.TYPE_Q_TABLE, 17, b"q-table fragment")
        raw = L.encode_frame(KEY, frame)
        lib.rnb_sim_data_frame(sim.h, 5, 1, raw, len(raw), 2000)
        lib.rnb_sim_run(sim.h, 400_000)
        box = client.read_ir_inbox()
        assert (box.ir_rx_tag, box.ir_rx_sender, box.ir_rx_sector) == (1, 8, 5)
        got = L.inbox_frame_bytes(box.ir_rx_sender, box.ir_rx_type, box.ir_rx_seq,
                                  bytes(box.ir_rx_payload[:box.ir_rx_len]), bytes(box.ir_rx_mac))
        assert L.decode_frame(KEY, got) == frame
        with pytest.raises(L.FrameRejected, match="bad_mac"):
            L.decode_frame(b"another swarm's key, 32 bytes..", got)
        client.ir_consume(box.ir_rx_tag)
        lib.rnb_sim_run(sim.h, 100_000)
        assert client.read_ir_inbox().ir_rx_tag == 0
    finally:
        lib.rnb_sim_free(sim.h)


def test_the_client_refuses_a_frame_that_does_not_fit_before_the_bus_is_touched():
    class NoBus:
        def __getattr__(self, name):
            raise AssertionError("the bus was touched")

    client = RnbClient(NoBus())
    with pytest.raises(ValueError, match="0..48 payload bytes and a 4-byte MAC"):
        client.ir_send(L.TYPE_Q_TABLE, 1, bytes(49), bytes(4))
    with pytest.raises(ValueError, match="4-byte MAC"):
        client.ir_send(L.TYPE_Q_TABLE, 1, b"x", bytes(3))
