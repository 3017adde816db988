"""Frame loss of the RnB's IR data link between emulated boards (the firmware cores).

Robot A sends N frames of a given payload to robot B, 0.18 m apart and facing each other, one
every --period-s, under the emulator's fault rates (FaultConfig defaults unless --symbol-error-rate
is given); with --third, a third robot that sees both sends as well (contention). Prints the frames
sent, received whole at B (MAC checked), lost, and B's CRC/collision counters. Virtual time:
the figures do not depend on the machine's load.

    .venv/bin/python scripts/ir_link_loss.py --frames 200
"""

from __future__ import annotations

import argparse
import math

from kobot.controller import irlink as L
from kobot.emulator.faults import FaultConfig
from kobot.emulator.swarm import EmulatedSwarm
from kobot.protocol.client import RnbClient
from kobot.protocol.generated import rnb_map
from kobot.protocol.transport import SMBusTransport
from kobot.sim.irshare import frame_error_rate

KEY = b"ir link loss measurement key 32b"


def drain(swarm, client) -> int:
    n = 0
    while True:
        box = client.read_ir_inbox()
        if box.ir_rx_tag == 0:
            return n
        raw = L.inbox_frame_bytes(box.ir_rx_sender, box.ir_rx_type, box.ir_rx_seq,
                                  bytes(box.ir_rx_payload[:box.ir_rx_len]), bytes(box.ir_rx_mac))
        L.decode_frame(KEY, raw)
        n += 1
        client.ir_consume(box.ir_rx_tag)
        for _ in range(3):
            swarm.step()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--payload", type=int, default=L.MAX_PAYLOAD_BYTES)
    ap.add_argument("--period-s", type=float, default=0.6)
    ap.add_argument("--symbol-error-rate", type=float, default=None)
    ap.add_argument("--third", action="store_true")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    faults = FaultConfig() if a.symbol_error_rate is None else FaultConfig(
        ir_symbol_error_rate=a.symbol_error_rate)
    poses = [(0.6, 1.4, 0.0), (0.78, 1.4, math.pi)]
    if a.third:
        poses.append((0.69, 1.54, -math.pi / 2))
    swarm = EmulatedSwarm(len(poses), seed=a.seed, faults=faults, poses=poses)
    cs = [RnbClient(SMBusTransport(r.bus)) for r in swarm.robots]
    ids = [r.robot_id for r in swarm.robots]
    got = 0
    ticks = round(a.period_s / 0.02)
    for seq in range(a.frames):
        for i in ([0, 2] if a.third else [0]):
            f = L.IrFrame(ids[i], L.TYPE_Q_TABLE, seq & 0xFF, bytes(a.payload))
            cs[i].ir_send(*L.outbox_fields(KEY, f))
        for k in range(ticks):
            swarm.step()
            if k % 5 == 4:
                for c in cs:
                    c.send_command()
        got += drain(swarm, cs[1])
    sent = a.frames * (2 if a.third else 1)
    d = cs[1].read_block(rnb_map.Diagnostics)
    aborts = sum(swarm.boards.lib.kb_rnb_ir_aborts(swarm.boards.handle, i) for i in range(len(cs)))
    senders = [0, 2] if a.third else [0]
    attempts = sum(swarm.boards.lib.kb_rnb_ir_frames(swarm.boards.handle, i) for i in senders)
    print(f"symbol error rate {faults.ir_symbol_error_rate:g} per mark, payload {a.payload} B, "
          f"{'3 robots' if a.third else '2 robots'}")
    print(f"sent {sent}, received at B {got}, lost {sent - got} ({100 * (sent - got) / sent:.1f} %); "
          f"B: err_ir_crc {d.err_ir_crc}, err_ir_collision {d.err_ir_collision}, "
          f"err_ir_dropped {d.err_ir_dropped}; sender aborts {aborts}")
    # per attempt (a sender resends a frame it aborted), the figure kobot.sim.irshare's
    # frame-error rate models (docs/design/ir-link.md)
    print(f"attempts {attempts}, failed {attempts - got} ({100 * (attempts - got) / attempts:.1f} %"
          f" per attempt); the batch model's frame-error rate at this symbol-error rate "
          f"{100 * frame_error_rate(a.payload, faults.ir_symbol_error_rate):.1f} %")


if __name__ == "__main__":
    main()
