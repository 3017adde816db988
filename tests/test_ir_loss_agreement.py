"""The batch simulator's IR frame loss is the emulated boards' at the same symbol-error rate.

The two count different things unless one is careful: the batch model (kobot.sim.irshare) loses
a frame *attempt* with ``1 - (1 - p)^marks`` and sends it again; the emulated boards' sender
aborts and resends a frame when it senses a collision, and a frame broken by noise after its
header ends in one (the receiver answers it at once with its ID burst, docs/design/ir-link.md),
so of the frames queued far fewer are lost in the end than attempts fail. Per attempt the two agree: the emulator's
attempts fail as often as the model's frame-error rate says, plus the collisions the link has
without any noise (its ID bursts against the frames; measured here at rate 0).
"""

from __future__ import annotations

import math

from kobot.controller import irlink as L
from kobot.emulator.faults import FaultConfig
from kobot.emulator.swarm import EmulatedSwarm
from kobot.protocol.client import RnbClient
from kobot.protocol.transport import SMBusTransport
from kobot.sim.irshare import frame_error_rate

KEY = b"ir loss agreement test key, 32 B"
# scripts/ir_link_loss.py's scene: B faces A 0.18 m away, one of B's sectors sees A
POSES = [(0.6, 1.4, 0.0), (0.78, 1.4, math.pi)]


def _attempts(symbol_error_rate: float, frames: int, seed: int) -> tuple[int, int]:
    """A sends ``frames`` full frames to B, one every 0.6 s: (A's attempts, frames B received
    whole, MAC checked)."""
    swarm = EmulatedSwarm(2, seed=seed, poses=POSES,
                          faults=FaultConfig(ir_symbol_error_rate=symbol_error_rate))
    a, b = (RnbClient(SMBusTransport(r.bus)) for r in swarm.robots)
    sender = swarm.robots[0].robot_id
    received = 0
    for seq in range(frames):
        a.ir_send(*L.outbox_fields(KEY, L.IrFrame(sender, L.TYPE_Q_TABLE, seq & 0xFF,
                                                  bytes(L.MAX_PAYLOAD_BYTES))))
        for k in range(30):
            swarm.step()
            if k % 5 == 4:
                a.send_command()
                b.send_command()
        while (box := b.read_ir_inbox()).ir_rx_tag:
            L.decode_frame(KEY, L.inbox_frame_bytes(
                box.ir_rx_sender, box.ir_rx_type, box.ir_rx_seq,
                bytes(box.ir_rx_payload[:box.ir_rx_len]), bytes(box.ir_rx_mac)))
            received += 1
            b.ir_consume(box.ir_rx_tag)
            for _ in range(3):                 # the board takes the consume at its next pass
                swarm.step()
    return swarm.boards.lib.kb_rnb_ir_frames(swarm.boards.handle, 0), received


def test_an_attempt_fails_as_often_in_the_emulator_as_the_batch_model_says():
    p = 1e-3
    model = frame_error_rate(L.MAX_PAYLOAD_BYTES, p)       # 20.9 % for a full frame
    clean_attempts, clean_received = _attempts(0.0, 200, seed=2)
    assert clean_received == 200                              # nothing lost without noise
    collisions = 1 - clean_received / clean_attempts          # the link's own (~2.4 %)
    attempts, received = _attempts(p, 400, seed=1)
    failed = 1 - received / attempts
    expected = 1 - (1 - model) * (1 - collisions)
    sd = math.sqrt(expected * (1 - expected) / attempts)
    print(f"\nper attempt at {p:g}: emulator {failed:.3f} ({attempts} attempts), model "
          f"{model:.3f} with the link's collisions {collisions:.3f}: {expected:.3f}; end loss "
          f"{1 - received / 400:.3f}")
    assert abs(failed - expected) <= 4 * sd
    # and the emulator's end loss is not the model's per-attempt loss: the difference the two
    # figures in ir-link.md were read as
    assert 1 - received / 400 < model - 4 * sd
