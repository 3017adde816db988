"""The IR data link between flashed RnB images (`--boards elf`, emulator/stm32).

Each robot's RnB image (the cross-built firmware on an emulated STM32F103) plays its data frames
on TIM1 and decodes others' from its TIM2/TIM3 input captures; the image swarm carries a robot's
emitter envelope to the receivers of the robots that see it, one control tick (20 ms) later,
through a TSOP-like delay (emulator/stm32/swarm_boards.py). The Pi side is the real client with
kobot.controller.irlink's MAC.
"""

from __future__ import annotations

import math

from tests.elf_support import build_image

KEY = b"swarm key for the tests, 32 byte"


def _setup(n, poses, rate=0.0, seed=3):
    build_image("rnb")
    build_image("llc")
    from kobot.emulator.faults import FaultConfig
    from kobot.emulator.swarm import EmulatedSwarm
    from kobot.protocol.client import RnbClient
    from kobot.protocol.transport import SMBusTransport
    swarm = EmulatedSwarm(n, seed=seed, boards="elf", poses=poses,
                          faults=FaultConfig(ir_symbol_error_rate=rate))
    return swarm, [RnbClient(SMBusTransport(r.bus)) for r in swarm.robots]


def _run(swarm, cs, seconds):
    for k in range(round(seconds / 0.02)):
        swarm.step()
        if k % 5 == 4:
            for c in cs:
                c.send_command()


def _send(client, robot_id, seq, payload):
    from kobot.controller import irlink as L
    frame = L.IrFrame(robot_id, L.TYPE_Q_TABLE, seq, payload)
    client.ir_send(*L.outbox_fields(KEY, frame))
    return frame


def _received(swarm, client):
    from kobot.controller import irlink as L
    out = []
    for _ in range(6):
        box = client.read_ir_inbox()
        if box.ir_rx_tag == 0:
            break
        raw = L.inbox_frame_bytes(box.ir_rx_sender, box.ir_rx_type, box.ir_rx_seq,
                                  bytes(box.ir_rx_payload[:box.ir_rx_len]), bytes(box.ir_rx_mac))
        out.append((L.decode_frame(KEY, raw), box.ir_rx_sector))
        client.ir_consume(box.ir_rx_tag)
        for _ in range(3):
            swarm.step()
    return out


FACING = [(0.6, 1.4, 0.0), (0.78, 1.4, math.pi)]


def test_two_images_exchange_a_frame_through_their_emitter_envelopes():
    from kobot.protocol.generated import rnb_map
    swarm, (a, b) = _setup(2, FACING)
    _run(swarm, (a, b), 0.2)
    frame = _send(a, swarm.robots[0].robot_id, 7, bytes(range(46)))
    _run(swarm, (a, b), 0.8)
    assert _received(swarm, b) == [(frame, 0)]  # sector 0: the front
    st = a.read_telemetry().status
    assert st & rnb_map.Status.IR_SENT and not st & rnb_map.Status.IR_TX_BUSY
    assert b.read_telemetry().robot_id_seen[0] == swarm.robots[0].robot_id  # still seen
    assert b.read_block(rnb_map.Diagnostics).err_ir_crc == 0


def test_noise_on_the_envelope_is_refused_by_the_image_and_flagged():
    from kobot.protocol.generated import rnb_map
    swarm, (a, b) = _setup(2, FACING, rate=0.03, seed=4)
    _run(swarm, (a, b), 0.2)
    # four frames, two at a time (the outbox's depth): a frame broken inside its 4-byte header
    # (the first 16 marks: 38 % at this rate) is not a frame to the receiver and counts nowhere;
    # one broken later is refused, counted and answered (its sender retries)
    sent, got = [], []
    for batch in ((1, 2), (3, 4)):
        sent += [_send(a, swarm.robots[0].robot_id, seq, bytes(range(40))) for seq in batch]
        _run(swarm, (a, b), 1.4)
        got += [f for f, _ in _received(swarm, b)]  # whatever arrives checks out (MAC, CRC)
    assert all(f in sent for f in got)
    assert len(got) < len(sent)  # at 3 % per mark a 50-byte frame (201 marks) rarely survives
    d = b.read_block(rnb_map.Diagnostics)
    assert d.err_ir_crc + d.err_ir_collision >= 1
    assert b.read_telemetry().status & (rnb_map.Status.IR_CRC_FAILED | rnb_map.Status.IR_COLLIDED)


def test_a_third_sender_collides_and_the_images_sense_and_flag_it():
    """Robots 0 and 2 queue a frame in the same cycle; robot 1 sees both. The image path
    carries envelopes one tick (20 ms) late, longer than the first back-off windows (up to
    7 x 2.4 ms) and than a receiver's carrier sense can bridge, so listen before talk cannot
    keep the senders apart here (on the cores' path, 1 ms, it does: test_emulator_irlink.py).
    What must hold: the images sense the collisions (their own frames aborted, or frames heard
    broken), flag and count them, never deliver a wrong frame, and leave no frame hanging."""
    from kobot.protocol.generated import rnb_map
    r = 0.1
    poses = [(0.7 + r * math.cos(t), 1.4 + r * math.sin(t), t + math.pi)
             for t in (0.0, 2 * math.pi / 3, 4 * math.pi / 3)]
    swarm, cs = _setup(3, poses, seed=5)
    ids = [rb.robot_id for rb in swarm.robots]
    _run(swarm, cs, 0.2)
    f0 = _send(cs[0], ids[0], 1, bytes(30))
    f2 = _send(cs[2], ids[2], 2, bytes([2]) * 30)
    got = []
    for _ in range(6):
        _run(swarm, cs, 0.5)
        for c in cs:
            got += [f for f, _ in _received(swarm, c)]  # MAC and CRC checked
    assert all(f in (f0, f2) for f in got)
    diag = [c.read_block(rnb_map.Diagnostics) for c in cs]
    status = [c.read_telemetry().status for c in cs]
    assert sum(d.err_ir_collision for d in diag) >= 1
    assert any(st & rnb_map.Status.IR_COLLIDED for st in status)
    assert not any(st & rnb_map.Status.IR_TX_BUSY for st in status)  # sent or given up
