"""The emulated RnB board skips its main loop's idle passes (a pass before the core's next due
event, with no receiver edge due and no data frame arriving, changes nothing) and still does
everything at the same time as the board whose loop runs every pass: the same registers after
every tick, the same bursts, frames, aborts and symbol errors, through ID bursts, data frames,
collisions, back-offs, symbol errors, moving robots and a board reset.
"""

from __future__ import annotations

import math

from kobot.controller import irlink as L
from kobot.emulator.faults import FaultConfig
from kobot.emulator.swarm import EmulatedSwarm
from kobot.protocol.client import LlcClient, RnbClient
from kobot.protocol.transport import SMBusTransport

KEY = b"swarm key for the tests, 32 byte"


def _swarm(skip: bool, faults: FaultConfig, poses, seed: int):
    swarm = EmulatedSwarm(len(poses), seed=seed, faults=faults, poses=poses)
    swarm.boards.skip_idle_passes(skip)
    clients = [(LlcClient(SMBusTransport(r.bus)), RnbClient(SMBusTransport(r.bus)))
               for r in swarm.robots]
    return swarm, clients


def _observed(swarm) -> tuple:
    """What the Pi and the other robots can see of every RnB board after a tick, and when its
    loop acted: its clock with the sensor bus's time, the bus transactions, the ring's refreshes."""
    lib, h = swarm.boards.lib, swarm.boards.handle
    return tuple((r.rnb.published(), lib.kb_rnb_bursts(h, r.index), lib.kb_rnb_ir_frames(h, r.index),
                  lib.kb_rnb_ir_aborts(h, r.index), lib.kb_rnb_ir_symbol_errors(h, r.index),
                  swarm.boards.rnb_clock(r.index))
                 for r in swarm.robots)


def _script(swarm, clients, ticks: int):
    """Drive, send data frames now and then (with heartbeats every 0.1 s, as a controller
    does), consume what arrives, reset one board midway; yield after every tick."""
    for k in range(ticks):
        if k % 5 == 0:
            for i, (llc, rnb) in enumerate(clients):
                turn = 0.04 * math.sin(0.013 * k + i)
                llc.set_wheel_speeds(0.06 + turn, 0.06 - turn)
                rnb.send_command()
        if k % 60 == 7:
            for i, (_, rnb) in enumerate(clients[: 1 + (k // 60) % len(clients)]):
                rid = swarm.robots[i].robot_id
                rnb.ir_send(*L.outbox_fields(KEY, L.IrFrame(rid, L.TYPE_Q_TABLE, k % 256,
                                                            bytes([i]) * 40)))
        if k % 25 == 13:
            for _, rnb in clients:
                box = rnb.read_ir_inbox()
                if box.ir_rx_tag:
                    rnb.ir_consume(box.ir_rx_tag)
        if k == ticks // 2:
            swarm.robots[1].rnb.power_cycle("watchdog")
        swarm.step()
        yield k


def _compare(faults: FaultConfig, poses, seed: int, ticks: int) -> tuple[int, int]:
    ref, ref_clients = _swarm(False, faults, poses, seed)
    fast, fast_clients = _swarm(True, faults, poses, seed)
    for k, _ in zip(_script(ref, ref_clients, ticks), _script(fast, fast_clients, ticks)):
        assert _observed(fast) == _observed(ref), f"the boards differ after tick {k}"
    assert fast.poses().tolist() == ref.poses().tolist()
    lib, h = fast.boards.lib, fast.boards.handle
    assert sum(lib.kb_rnb_ir_frames(h, i) for i in range(fast.n)) > 0  # data frames were sent
    run = skipped = 0
    for i in range(fast.n):
        r, s = fast.boards.rnb_passes(i)
        run, skipped = run + r, skipped + s
        assert ref.boards.rnb_passes(i)[1] == 0
    return run, skipped


def test_a_board_that_skips_its_idle_passes_acts_as_one_that_runs_every_pass():
    # three robots that see each other (bursts, frames, collisions), one farther off
    r = 0.1
    poses = [(0.7 + r * math.cos(a), 1.4 + r * math.sin(a), a + math.pi)
             for a in (0.0, 2 * math.pi / 3, 4 * math.pi / 3)] + [(0.7, 2.0, 0.3)]
    run, skipped = _compare(FaultConfig(ir_symbol_error_rate=0.0), poses, seed=6, ticks=900)
    assert skipped > 0.3 * (run + skipped)  # and it did skip


def test_with_symbol_errors_the_same_errors_fall_on_the_same_marks():
    poses = [(0.6, 1.4, 0.0), (0.78, 1.4, math.pi), (0.69, 1.55, -math.pi / 2)]
    _compare(FaultConfig(ir_symbol_error_rate=2e-3), poses, seed=3, ticks=600)
