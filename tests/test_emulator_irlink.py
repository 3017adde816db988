"""The IR data link between emulated RnB boards (the firmware cores, --boards core).

Each robot's core sends and decodes the frames; the swarm carries a robot's emission to the
robots that see it, in the sector they see it in (the world's nearest object per sector within
the RnB's reach: range, bearing and line of sight), and each receiver hears the union of every
carrier reaching it, so two senders at once garble each other. The Pi side is the real client
and kobot.controller.irlink (MAC).
"""

from __future__ import annotations

import math

import pytest

from kobot.controller import irlink as L
from kobot.emulator.faults import FaultConfig
from kobot.emulator.swarm import EmulatedSwarm
from kobot.protocol.client import RnbClient
from kobot.protocol.generated import rnb_map
from kobot.protocol.transport import SMBusTransport

KEY = b"swarm key for the tests, 32 byte"
S = rnb_map.Status
CLEAN = FaultConfig(ir_symbol_error_rate=0.0)


def clients(swarm):
    return [RnbClient(SMBusTransport(r.bus)) for r in swarm.robots]


def run(swarm, rnbs, seconds):
    """Advance, sending each board's command (heartbeat) every 0.1 s as a controller does."""
    for k in range(round(seconds / 0.02)):
        swarm.step()
        if k % 5 == 4:
            for c in rnbs:
                c.send_command()


def send(client, robot_id, seq, payload):
    frame = L.IrFrame(robot_id, L.TYPE_Q_TABLE, seq, payload)
    client.ir_send(*L.outbox_fields(KEY, frame))
    return frame


def received(swarm, client):
    """Every frame in the inbox, each consumed, MAC-checked (FrameRejected propagates). The
    inbox shows the next frame from the next published scan (40 ms at 25 Hz)."""
    out = []
    for _ in range(8):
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


def test_two_robots_that_face_each_other_exchange_a_frame_both_ways():
    swarm = EmulatedSwarm(2, seed=4, faults=CLEAN, poses=[(0.6, 1.4, 0.0), (0.78, 1.4, math.pi)])
    a, b = clients(swarm)
    run(swarm, (a, b), 0.3)
    fa = send(a, swarm.robots[0].robot_id, 1, bytes(range(46)))
    fb = send(b, swarm.robots[1].robot_id, 9, b"from b")
    run(swarm, (a, b), 1.5)
    assert received(swarm, b) == [(fa, 0)]  # heard in sector 0, the front
    assert received(swarm, a) == [(fb, 0)]
    for c in (a, b):
        st = c.read_telemetry().status
        assert st & S.IR_SENT and not st & S.IR_TX_BUSY
    # and they still see each other's IDs
    assert a.read_telemetry().robot_id_seen[0] == swarm.robots[1].robot_id


def test_a_robot_in_between_blocks_the_line_of_sight_and_out_of_range_hears_nothing():
    # A at x 0.5 sends; C at 0.68 is between A and B (0.86); D is 0.6 m away from A
    swarm = EmulatedSwarm(4, seed=5, faults=CLEAN,
                          poses=[(0.5, 1.4, 0.0), (0.86, 1.4, math.pi), (0.68, 1.4, math.pi),
                                 (0.5, 2.0, -math.pi / 2)])
    a, b, c, d = clients(swarm)
    run(swarm, (a, b, c, d), 0.3)
    fa = send(a, swarm.robots[0].robot_id, 3, b"only the nearest")
    run(swarm, (a, b, c, d), 1.5)
    assert received(swarm, c) == [(fa, 0)]
    assert received(swarm, b) == []
    assert received(swarm, d) == []


def test_senders_on_a_busy_channel_back_off_and_only_one_that_talked_over_a_frame_misses_it():
    # three robots that all see each other. Robot 0 sends; while its frame is on air robots 1
    # and 2 queue one each: both wait for the channel, then draw a back-off; equal draws start
    # together, see each other's carrier in their own spaces, abort and retry with a doubled
    # window. Two starts a sensing delay apart end otherwise: the first starter senses the
    # second's carrier in its first space and aborts, the second, already past its own first
    # space when the first stops, goes on, and its frame reaches every robot but the one that
    # was emitting over its header (a sender cannot hear while it emits, and frames are not
    # acknowledged): a frame is missed only by a robot that aborted its own frame then.
    r = 0.1
    poses = [(0.7 + r * math.cos(a), 1.4 + r * math.sin(a), a + math.pi)
             for a in (0.0, 2 * math.pi / 3, 4 * math.pi / 3)]
    swarm = EmulatedSwarm(3, seed=6, faults=CLEAN, poses=poses)
    cs = clients(swarm)
    ids = [rb.robot_id for rb in swarm.robots]

    def aborts():
        return [swarm.boards.lib.kb_rnb_ir_aborts(swarm.boards.handle, i) for i in range(3)]

    run(swarm, cs, 0.3)
    missed = []
    for rnd in range(16):
        sent = [send(cs[0], ids[0], rnd, bytes(40)).sequence]
        before = aborts()
        run(swarm, cs, 0.1)
        for i in (1, 2):
            sent.append(send(cs[i], ids[i], 100 * i + rnd, bytes([i]) * 40).sequence)
        run(swarm, cs, 1.2)
        lost_the_contention = [a > b for a, b in zip(aborts(), before)]
        for i, c in enumerate(cs):
            got = sorted((f.robot_id, f.sequence) for f, _ in received(swarm, c))
            want = sorted((ids[j], sent[j]) for j in range(3) if j != i)
            assert set(got) <= set(want) and len(got) == len(set(got))
            for frame in set(want) - set(got):
                assert lost_the_contention[i], (rnd, i, frame)
                missed.append((rnd, i, frame))
    assert len(missed) <= 2, missed  # of 96 frame deliveries
    diag = [c.read_block(rnb_map.Diagnostics) for c in cs]
    assert sum(aborts()) >= 1
    assert sum(d.err_ir_collision for d in diag) >= sum(aborts())  # each abort counted by its sender
    assert all(d.err_ir_dropped == 0 for d in diag)
    assert any(c.read_telemetry().status & S.IR_COLLIDED for c in cs)


def test_symbol_errors_are_refused_by_the_crc_and_counted():
    swarm = EmulatedSwarm(2, seed=7, faults=FaultConfig(ir_symbol_error_rate=0.01),
                          poses=[(0.6, 1.4, 0.0), (0.78, 1.4, math.pi)])
    a, b = clients(swarm)
    run(swarm, (a, b), 0.3)
    sent, got = 0, 0
    for seq in range(10):
        send(a, swarm.robots[0].robot_id, seq, bytes(range(40)))
        sent += 1
        run(swarm, (a, b), 0.5)
        got += len(received(swarm, b))  # a frame that arrives always checks out (decode_frame)
    d = b.read_block(rnb_map.Diagnostics)
    assert got < sent  # at 1 % per mark a 50-byte frame (201 marks) rarely survives
    assert d.err_ir_crc + d.err_ir_collision >= sent - got - 1
    assert b.read_telemetry().status & (S.IR_CRC_FAILED | S.IR_COLLIDED)


@pytest.mark.parametrize("rate", [FaultConfig().ir_symbol_error_rate])
def test_frame_loss_under_the_default_fault_rate_is_small(rate):
    swarm = EmulatedSwarm(2, seed=8, poses=[(0.6, 1.4, 0.0), (0.78, 1.4, math.pi)])
    assert swarm.faults_config.ir_symbol_error_rate == rate
    a, b = clients(swarm)
    run(swarm, (a, b), 0.3)
    n, got = 20, 0
    for seq in range(n):
        send(a, swarm.robots[0].robot_id, seq, bytes(range(46)))
        run(swarm, (a, b), 0.45)
        got += len(received(swarm, b))
    assert got >= n - 3
