"""`--boards elf` on several cores: the robots' images in worker processes
(emulator/stm32/swarm_workers.py) make the very run the swarm's own process makes."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from tests.elf_support import ROOT, build_image

#: every fault the flashed images take, often enough to hit each in a few seconds of 3 robots
FAULTS = {"nak_rate": 0.02, "bit_flip_rate": 0.01, "drop_write_rate": 0.01, "delay_rate": 0.01,
          "board_reset_per_s": 0.3, "brown_out_per_s": 0.2, "stuck_encoder_per_s": 0.5,
          "stalled_track_per_s": 0.5, "noise_burst_per_s": 0.5, "stop_answering_per_s": 0.3,
          "dead_sensor_per_s": 0.5, "i2c_lockup_per_s": 0.2, "ir_symbol_error_rate": 0.01,
          "fault_duration_s": 0.3}


def _images():
    build_image("llc")
    build_image("rnb")


def _run(workers: int, algo: str, n_robots: int, **kw) -> str:
    from kobot.emulator.emulated_run import run_emulated
    result = run_emulated(algo, n_robots, boards="elf", elf_workers=workers, **kw)
    return json.dumps(result.as_dict())  # failed_robots in the order the robots gave up


def test_robots_whose_images_run_in_two_workers_make_the_in_process_run_byte_for_byte():
    _images()
    from kobot.emulator.faults import FaultConfig
    kw = {"duration_s": 3.0, "seed": 2, "nas_period_s": 1.0, "faults": FaultConfig(**FAULTS)}
    alone = _run(1, "srla", 3, **kw)
    split = _run(2, "srla", 3, **kw)
    assert split == alone
    faults = json.loads(alone).get("faults_injected", {})
    assert len(faults) >= 5  # the run exercised the faults through the workers' boards


def test_robots_that_give_up_in_workers_give_up_in_the_same_order_as_in_process():
    _images()
    from kobot.emulator.faults import FaultConfig
    kw = {"duration_s": 5.0, "seed": 0, "max_failed_cycles": 2,
          "faults": FaultConfig(stop_answering_per_s=1.0, fault_duration_s=3.0)}
    alone = _run(1, "srla", 3, **kw)
    assert len(json.loads(alone)["failed_robots"]) >= 2  # the order they gave up in is kept
    assert _run(2, "srla", 3, **kw) == alone


def test_robots_that_swap_q_tables_from_two_workers_hear_what_they_hear_in_process():
    """Their cycles run at once (one thread per robot) when the images are in workers; SRLA's
    datagrams still reach each robot as if the robots had cycled one after the other."""
    _images()
    from kobot.emulator.emulated_run import run_emulated
    from kobot.emulator.swarm import emulator_world_config
    small = emulator_world_config(0.6, 0.6, 0.25)  # the three meet within seconds
    runs = [run_emulated("srla", 3, world=small, duration_s=4.0, seed=2, nas_period_s=1.0,
                         boards="elf", elf_workers=workers) for workers in (1, 2)]
    alone, split = ((r.robot_stats, r.as_dict()) for r in runs)
    assert split == alone  # the counts of every robot's cycles, shares and datagrams too
    stats = runs[0].robot_stats
    assert all(s["udp"]["received"] > 0 and s["shares"] > 0 for s in stats)


def test_an_ir_frame_crosses_from_one_workers_image_to_the_others():
    _images()
    from kobot.controller import irlink as L
    from kobot.emulator.swarm import EmulatedSwarm
    from kobot.protocol.client import RnbClient
    from kobot.protocol.transport import SMBusTransport
    key = b"swarm key for the tests, 32 byte"
    swarm = EmulatedSwarm(2, seed=3, boards="elf", elf_workers=2,
                          poses=[(0.6, 1.4, 0.0), (0.78, 1.4, math.pi)])
    try:
        assert swarm.elf_pool.owner == {0: 0, 1: 1}
        a, b = (RnbClient(SMBusTransport(r.bus)) for r in swarm.robots)

        def run(seconds):
            for k in range(round(seconds / 0.02)):
                swarm.step()
                if k % 5 == 4:
                    a.send_command()
                    b.send_command()

        run(0.2)
        frame = L.IrFrame(swarm.robots[0].robot_id, L.TYPE_Q_TABLE, 7, bytes(range(46)))
        a.ir_send(*L.outbox_fields(key, frame))
        run(0.8)
        box = b.read_ir_inbox()
        assert box.ir_rx_tag != 0 and box.ir_rx_sector == 0  # heard in front
        raw = L.inbox_frame_bytes(box.ir_rx_sender, box.ir_rx_type, box.ir_rx_seq,
                                  bytes(box.ir_rx_payload[:box.ir_rx_len]), bytes(box.ir_rx_mac))
        assert L.decode_frame(key, raw) == frame
    finally:
        swarm.close()


def test_workers_are_for_flashed_images_only():
    from kobot.emulator.swarm import EmulatedSwarm
    with pytest.raises(ValueError, match="boards='elf'"):
        EmulatedSwarm(2, boards="core", elf_workers=2)


def test_the_default_is_a_worker_per_core_and_never_more_than_the_robots():
    from kobot.emulator.stm32.swarm_workers import default_workers
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert default_workers(1) == 1
    assert default_workers(64) == min(cores, 64)


def _gone(pid: int) -> bool:
    """The process has exited (reaped, or a zombie waiting for its new parent)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


def _wait_gone(pids, guard_s=60.0) -> bool:
    # a guard against hanging the suite, not a bound on how fast they go
    deadline = time.monotonic() + guard_s
    while time.monotonic() < deadline:
        if all(_gone(p) for p in pids):
            return True
        time.sleep(0.05)
    return False


def test_a_worker_that_dies_ends_the_run_with_one_line_and_takes_the_others_along():
    _images()
    from kobot.emulator.stm32.swarm_workers import ElfWorkerError
    from kobot.emulator.swarm import EmulatedSwarm
    swarm = EmulatedSwarm(3, seed=1, boards="elf", elf_workers=2)
    pool = swarm.elf_pool
    swarm.step()
    os.kill(pool.procs[1].pid, signal.SIGKILL)
    pool.procs[1].wait()
    with pytest.raises(ElfWorkerError) as info:
        swarm.step()
    message = str(info.value)
    assert "\n" not in message
    assert "worker 1" in message and "robot indices 1" in message and "signal 9" in message
    assert all(p.poll() is not None for p in pool.procs)  # the other one stopped and reaped
    swarm.close()


def test_a_failing_board_call_in_a_worker_is_one_line_and_stops_the_workers():
    _images()
    from kobot.emulator.stm32.swarm_workers import ElfWorkerError
    from kobot.emulator.swarm import EmulatedSwarm
    swarm = EmulatedSwarm(2, seed=1, boards="elf", elf_workers=2)
    pool = swarm.elf_pool
    with pytest.raises(ElfWorkerError) as info:
        swarm.robots[0].llc._call("no_such_call")
    assert "\n" not in str(info.value) and "AttributeError" in str(info.value)
    assert all(p.poll() is not None for p in pool.procs)


@pytest.mark.parametrize("workers", [1, 2])
def test_an_image_rebooting_in_a_worker_naks_the_pi_as_it_does_in_process(workers):
    _images()
    import errno

    from kobot.emulator.swarm import EmulatedSwarm
    from kobot.protocol.generated import rnb_map
    swarm = EmulatedSwarm(2, seed=1, boards="elf", elf_workers=workers)
    try:
        robot = swarm.robots[1]
        assert len(robot.bus.read_i2c_block_data(rnb_map.I2C_ADDRESS, 0, 4)) == 4
        robot.rnb.power_cycle("software")  # its I2C1 slave is off until the image boots again
        with pytest.raises(OSError) as info:
            robot.bus.read_i2c_block_data(rnb_map.I2C_ADDRESS, 0, 4)
        assert info.value.errno == errno.EREMOTEIO
    finally:
        swarm.close()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc and PR_SET_PDEATHSIG")
def test_the_workers_die_with_a_parent_that_is_killed():
    _images()
    script = textwrap.dedent("""
        import os, signal, sys
        from kobot.emulator.swarm import EmulatedSwarm
        swarm = EmulatedSwarm(2, seed=1, boards="elf", elf_workers=2)
        swarm.step()
        print(" ".join(str(p) for p in swarm.elf_pool.pids()), flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          cwd=ROOT, check=False)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    pids = [int(p) for p in proc.stdout.split()]
    assert len(pids) == 2
    assert _wait_gone(pids)
