"""The controller degrades and recovers instead of crashing (issue 14): lost and hung links, full
disks, board resets, the boards' own status, and a swarm run that one robot's trouble never ends."""

from __future__ import annotations

import errno
import json
import socket
import threading
import time
from contextlib import closing

import numpy as np
import pytest

from kobot.controller.behaviours.params import BehaviourParams
from kobot.controller.persistence import StateStore
from kobot.controller.robot import (
    LinkLostFailure,
    PersistentBoardFailure,
    RobotController,
    learning_layout,
)
from kobot.emulator.bridge import TcpBridge
from kobot.emulator.emulated_run import EmulatedCamera, run_emulated, state_path
from kobot.emulator.faults import FaultConfig
from kobot.emulator.swarm import EmulatedSwarm, emulator_world_config
from kobot.protocol.client import (
    BoardCommunicationError,
    LinkLostError,
    LlcClient,
    RnbClient,
    classify_os_error,
)
from kobot.protocol.generated import llc_map, rnb_map
from kobot.protocol.transport import InProcessTransport, SerialTransport, SMBusTransport

PERIOD_S = 0.1


def controller_on(swarm, transport, index=0, algo="beeclust", clock=None, **kw):
    """A controller on ``transport``; its cycle budget runs on the swarm's virtual clock (as in
    ``kobot run --emulate``) unless ``clock`` is given: a real link (TCP) needs the wall clock."""
    robot = swarm.robots[index]
    ids = [lm.aruco_id for lm in swarm.config.landmark_list()]
    if clock is None:
        def clock():
            return swarm.time_s
    c = RobotController(LlcClient(transport, clock=clock), RnbClient(transport, clock=clock), algo=algo,
                        robot_id=robot.robot_id, params=kw.pop("params", BehaviourParams.for_robot()),
                        seed=3, camera=EmulatedCamera(robot), landmark_ids=ids, **kw)
    c.start()
    return c


def cycles(swarm, c, seconds, t0=None):
    """Run the controller in virtual time; returns the records."""
    out = []
    for _ in range(round(seconds / PERIOD_S)):
        out.append(c.cycle(swarm.time_s))
        swarm.advance(PERIOD_S)
    return out


def board_view(robot):
    """A fault-free look at the LLC board (not through the robot's faulty bus)."""
    return LlcClient(InProcessTransport({llc_map.I2C_ADDRESS: robot.llc}))


# ------------------------------------------------------------------ 1. the link
def test_pyserials_errno_less_exception_is_a_lost_link_not_a_traceback():
    serial = pytest.importorskip("serial")
    # pyserial's SerialException is an OSError without errno: it used to be re-raised as is
    assert classify_os_error(serial.SerialException("device disconnected")) == "link_lost"
    assert classify_os_error(serial.SerialTimeoutException("write timeout")) == "retry_timeout"
    assert classify_os_error(OSError(errno.EBADF, "closed")) == "link_lost"
    assert classify_os_error(OSError(errno.EREMOTEIO, "nak")) == "retry_io"

    class Unplugged:
        def write(self, data):
            raise serial.SerialException("write failed: [Errno 5] device disconnected")

        def read(self, n):
            return b""

    llc = LlcClient(SerialTransport(Unplugged()))
    with pytest.raises(LinkLostError, match="the link is gone"):
        llc.read_telemetry()
    assert llc.stats.retries == 0  # not retried: reconnect instead


def test_a_dropped_tcp_link_is_counted_reconnected_and_the_robot_drives_again():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=11)
    robot = swarm.robots[0]
    bridge = TcpBridge(robot.bus)
    port = bridge.port
    transport = SerialTransport(bridge.url, timeout_s=0.2)
    try:
        c = controller_on(swarm, transport, clock=time.monotonic, link_grace_s=30.0)
        assert all(r.ok for r in cycles(swarm, c, 1.0)[1:])
        bridge.close()  # the emulator (the robot's boards' end of the cable) goes away
        recs = cycles(swarm, c, 1.0)
        assert not any(r.ok for r in recs)
        assert c.stats.failures["link_lost"] + c.stats.failures["timeout"] == len(recs)
        assert c.stats.reconnect_attempts >= 2  # with back-off: not every cycle
        assert c.stats.reconnect_attempts < len(recs)
        bridge = TcpBridge(robot.bus, port=port)  # back on the same port
        recs = cycles(swarm, c, 4.0)  # the back-off is at most 2 s
        assert c.stats.reconnects >= 1
        assert recs[-1].ok and all(r.ok for r in recs[-5:])
        assert board_view(robot).read_telemetry().active_mode == llc_map.ControlMode.VELOCITY
    finally:
        transport.close()
        bridge.close()


def test_a_link_lost_for_longer_than_the_grace_time_ends_the_run_with_what_to_check():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=12)
    c = controller_on(swarm, SMBusTransport(swarm.robots[0].bus), link_grace_s=1.5,
                      max_failed_cycles=5)
    cycles(swarm, c, 1.0)
    swarm.robots[0].bus.faults.unplugged = True
    swarm.robots[0].bus.close()
    with pytest.raises(LinkLostFailure, match="lost for 1.5 s") as info:
        cycles(swarm, c, 5.0)
    assert "serial cable" in str(info.value)
    # link-down cycles are not board failures: max_failed_cycles = 5 did not end it at 0.5 s
    assert c.stats.failures["link_lost"] == 16
    assert isinstance(info.value, PersistentBoardFailure)  # kobot run exits 3 on these
    # nothing got through meanwhile: the LLC's own heartbeat timeout stopped the tracks
    tel = board_view(swarm.robots[0]).read_telemetry()
    assert tel.active_mode == llc_map.ControlMode.OFF and tel.status & llc_map.Status.CMD_TIMEOUT


class _Silent:
    """A TCP peer that accepts and never answers: a hung link."""

    def __init__(self):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(1)
        self.url = f"socket://127.0.0.1:{self.sock.getsockname()[1]}"
        self.conns = []
        self._t = threading.Thread(target=self._accept, daemon=True)
        self._t.start()

    def _accept(self):
        try:
            while True:
                self.conns.append(self.sock.accept()[0])
        except OSError:
            pass

    def close(self):
        for s in self.conns:
            s.close()
        self.sock.close()


def test_a_hung_link_costs_a_bounded_time_per_cycle_not_retries_times_timeouts():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=13)
    robot = swarm.robots[0]
    silent = _Silent()
    # start on a working link, then swap the port for one that never answers
    with TcpBridge(robot.bus) as bridge, closing(SerialTransport(bridge.url)) as transport:
        c = controller_on(swarm, transport, clock=time.monotonic, link_grace_s=60.0)
        cycles(swarm, c, 0.3)
        transport.url = silent.url
        transport.reopen()
        took = []
        for _ in range(3):
            t0 = time.monotonic()
            rec = c.cycle(swarm.time_s)
            took.append(time.monotonic() - t0)
            swarm.advance(PERIOD_S)
            assert not rec.ok
    silent.close()
    # before: 4 attempts x 0.5 s per read plus a stop with its own retries, ~4 s a cycle
    assert max(took) < 2.0, took  # about 0.35 s: the budget plus one short stop attempt
    assert c.stats.failures["timeout"] + c.stats.failures["link_lost"] == 3


# ------------------------------------------------------------------ 2. the disk
class FullDisk:
    def __init__(self):
        self.full = False
        self.refused = 0

    def write_bytes(self, path, data):
        from kobot.controller.persistence import atomic_write_bytes

        if self.full:
            self.refused += 1
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        atomic_write_bytes(path, data)


def test_a_full_disk_costs_no_cycle_and_the_learning_is_written_when_space_returns(tmp_path):
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=14)
    params = BehaviourParams.for_robot()
    disk = FullDisk()
    store = StateStore(tmp_path / "s.json", params.new_q_table().shape,
                       layout=learning_layout("rla", params), save_every_updates=1,
                       write_bytes=disk.write_bytes)
    c = controller_on(swarm, SMBusTransport(swarm.robots[0].bus), algo="rla", params=params,
                      store=store, save_retry_s=1.0)
    disk.full = True
    c.stats.q_updates += 5  # learning that happened meanwhile
    c._note_learning(1, 0)
    recs = cycles(swarm, c, 3.0)
    assert all(r.ok for r in recs[1:])  # the loop never stopped
    assert c.save_pending and c.stats.save_failures >= 3
    assert disk.refused <= 5  # retried every save_retry_s, not every cycle
    assert not (tmp_path / "s.json").exists()
    disk.full = False
    cycles(swarm, c, 1.5)
    assert not c.save_pending
    saved = StateStore(tmp_path / "s.json", params.new_q_table().shape,
                       layout=learning_layout("rla", params)).load()
    assert saved.counters["updates"] == c.stats.q_updates == 6


def test_a_save_failing_at_shutdown_is_reported_not_raised(tmp_path):
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=15)
    params = BehaviourParams.for_robot()
    disk = FullDisk()
    store = StateStore(tmp_path / "s.json", params.new_q_table().shape,
                       layout=learning_layout("rla", params), write_bytes=disk.write_bytes)
    c = controller_on(swarm, SMBusTransport(swarm.robots[0].bus), algo="rla", params=params,
                      store=store)
    cycles(swarm, c, 0.5)
    disk.full = True
    assert c.shutdown(save_attempts=3, sleep=lambda s: None) is False
    assert disk.refused == 3
    # and the tracks were stopped all the same
    swarm.advance(0.04)
    assert board_view(swarm.robots[0]).read_telemetry().active_mode == llc_map.ControlMode.OFF


def test_one_robots_full_disk_neither_ends_the_swarm_run_nor_skips_the_others_saves(tmp_path):
    from kobot.emulator import swarm as swarm_mod

    real = swarm_mod.FaultInjector

    class OneFullDisk(real):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            self.disks[0].full = True

    swarm_mod.FaultInjector = OneFullDisk
    try:
        result = run_emulated("rla", 3, duration_s=60.0, seed=2, state_dir=tmp_path,
                              save_every_updates=1)
    finally:
        swarm_mod.FaultInjector = real
    assert not result.failed_robots
    assert result.unsaved_robots == [1]
    assert not state_path(tmp_path, 1).exists()
    for rid in (2, 3):
        assert state_path(tmp_path, rid).exists()
    assert result.robot_stats[0]["save_failures"] >= 1
    assert result.as_dict()["cycles_failed"] == 0


# ------------------------------------------------------------------ 3. board resets
def test_a_brown_out_gets_the_floor_calibration_and_gains_back_before_the_robot_moves():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=16)
    robot = swarm.robots[0]
    transport = SMBusTransport(robot.bus)
    llc = LlcClient(transport)
    llc.identify()
    llc.calibrate_floor((3000,) * 4, (900,) * 4)
    llc.configure_pid(kp_s_m=7.5)
    RnbClient(transport).configure(sample_rate_hz=40)
    c = controller_on(swarm, transport)
    cycles(swarm, c, 1.0)
    robot.llc.power_cycle("brown_out")
    robot.rnb.power_cycle("brown_out")
    view = board_view(robot)
    assert view.read_block(llc_map.FloorCalibration).floor_black == (3600,) * 4  # factory again
    rec = c.cycle(swarm.time_s)
    swarm.advance(PERIOD_S)
    assert not rec.ok and "board_reset" in rec.error
    assert c.stats.board_resets == {"llc": 1, "rnb": 1}
    assert c.stats.reconfigurations == {"llc": 1, "rnb": 1}
    cal = view.read_block(llc_map.FloorCalibration)
    assert cal.floor_black == (3000,) * 4 and cal.floor_white == (900,) * 4
    assert view.read_block(llc_map.Config).pid_kp_s_m == pytest.approx((7.5, 7.5))
    rnb_view = RnbClient(InProcessTransport({rnb_map.I2C_ADDRESS: robot.rnb}))
    assert rnb_view.read_block(rnb_map.Config).sample_rate_hz == 40
    # the reset cycle commanded a stop; motion resumes on the next one
    assert view.read_telemetry().active_mode == llc_map.ControlMode.OFF
    recs = cycles(swarm, c, 1.0)
    assert all(r.ok for r in recs)
    tel = view.read_telemetry()
    assert tel.active_mode == llc_map.ControlMode.VELOCITY
    assert not tel.status & llc_map.Status.BROWN_OUT  # the reset's sticky reason was cleared


def test_an_rnb_reset_alone_is_detected_and_handled():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=17)
    robot = swarm.robots[0]
    c = controller_on(swarm, SMBusTransport(robot.bus))
    cycles(swarm, c, 1.0)
    robot.rnb.power_cycle("watchdog")
    cycles(swarm, c, 1.0)
    assert c.stats.board_resets == {"llc": 0, "rnb": 1}
    assert c.stats.reconfigurations["rnb"] == 1
    assert c.stats.failures["board_reset"] == 1


def test_a_changed_magic_mid_run_is_not_ok():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=18)
    robot = swarm.robots[0]
    c = controller_on(swarm, SMBusTransport(robot.bus), identity_check_s=1.0,
                      max_failed_cycles=1000)
    cycles(swarm, c, 1.0)
    # another board answers at 0x14: its firmware writes another magic into its registers
    robot.llc.device_write(robot.llc.spec.register("magic").offset,
                           (0x12345678).to_bytes(4, "little"))
    recs = cycles(swarm, c, 2.0)
    assert c.stats.failures["identity"] >= 10
    assert not any(r.ok for r in recs[10:])
    assert board_view(robot).read_telemetry().active_mode == llc_map.ControlMode.OFF


# ------------------------------------------------------------------ 4. the board's status
def test_with_every_write_dropped_no_cycle_is_ok_and_the_robot_gives_up():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=19)
    robot = swarm.robots[0]
    c = controller_on(swarm, SMBusTransport(robot.bus), max_failed_cycles=30)
    cycles(swarm, c, 1.0)
    robot.bus.faults = FaultConfig(drop_write_rate=1.0).bus_faults(seed=1)
    with pytest.raises(PersistentBoardFailure, match="30 control cycles"):
        cycles(swarm, c, 10.0)
    assert c.stats.failures["command_not_taken"] == 30


def test_a_dropped_command_write_is_seen_on_read_back_and_written_again():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=20)
    robot = swarm.robots[0]
    robot.bus.faults = FaultConfig(drop_write_rate=0.2).bus_faults(seed=2)
    c = controller_on(swarm, SMBusTransport(robot.bus))
    view = board_view(robot)
    ok_and_held = 0
    for _ in range(200):
        rec = c.cycle(swarm.time_s)
        if rec.ok:  # an ok cycle means the board holds the command we sent
            assert view.read_block(llc_map.Command).to_bytes() == c.llc.command.to_bytes()
            ok_and_held += 1
        swarm.advance(PERIOD_S)
    assert robot.bus.faults.injected["drop_write"] > 20
    assert c.llc.stats.verify_mismatches > 10  # noticed on read-back and written again
    assert ok_and_held >= 195
    assert c.stats.failed_cycles == c.stats.failures["command_not_taken"]


def test_a_refused_write_is_a_failed_cycle_and_the_flag_is_cleared():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=21)
    robot = swarm.robots[0]
    transport = SMBusTransport(robot.bus)
    c = controller_on(swarm, transport)
    cycles(swarm, c, 0.5)
    block = bytearray(llc_map.Command().to_bytes())
    block[-1] ^= 0x5A  # whatever the check is, this block no longer passes it
    transport.write(llc_map.I2C_ADDRESS, bytes([llc_map.Command.OFFSET]) + bytes(block))
    swarm.advance(0.02)
    rec = c.cycle(swarm.time_s)
    swarm.advance(PERIOD_S)
    assert not rec.ok and "crc_error" in rec.error
    recs = cycles(swarm, c, 0.5)
    assert all(r.ok for r in recs)
    assert not board_view(robot).read_telemetry().status & llc_map.Status.CRC_ERROR


# ------------------------------------------------------------------ faults and delays
def test_delayed_transactions_use_up_the_cycle_budget_in_virtual_time():
    faults = FaultConfig(delay_rate=1.0, delay_s=0.2, bus_timeout_s=1.0)
    result = run_emulated("beeclust", 1, duration_s=5.0, seed=1, faults=faults)
    totals = result.totals()
    # each transaction stretches 0.2 s of a 0.25 s budget: the second read never starts
    assert totals["cycles_ok"] == 0
    assert totals["failures"]
    assert result.faults_injected["delay"] > 0


def test_a_stretch_past_the_bus_timeout_is_etimedout():
    faults = FaultConfig(delay_rate=1.0, delay_s=2.0, bus_timeout_s=0.5).bus_faults(seed=0)
    slept = []
    faults.sleep = slept.append
    with pytest.raises(OSError) as info:
        faults.stretch(0x14)
    assert info.value.errno == errno.ETIMEDOUT
    assert slept == [0.5]


def test_an_emulated_run_reports_cycles_ok_failed_and_causes():
    faults = FaultConfig(nak_rate=0.3, bit_flip_rate=0.05, drop_write_rate=0.05)
    d = run_emulated("beeclust", 2, duration_s=20.0, seed=4, faults=faults).as_dict()
    assert d["cycles_ok"] + d["cycles_failed"] == 400
    assert d["cycles_failed"] == sum(d["failures"].values()) > 0
    assert set(d["failures"]) <= {"io", "crc", "command_not_taken", "board_write_rejected"}
    assert len(d["per_robot"]) == 2


def test_client_deadline_stops_retries():
    clock = [0.0]

    class Naks:
        def write_read(self, address, data, n):
            clock[0] += 0.2
            raise OSError(errno.EREMOTEIO, "nak")

        def write(self, address, data):
            raise OSError(errno.EREMOTEIO, "nak")

        def close(self):
            pass

    llc = LlcClient(Naks(), retries=10, clock=lambda: clock[0])
    llc.set_deadline(0.5)
    with pytest.raises(BoardCommunicationError) as info:
        llc.read_telemetry()
    assert info.value.cause == "io"
    assert clock[0] == pytest.approx(0.6)  # three attempts, then the budget was spent
    assert np.isclose(llc.stats.retries, 2)


# ------------------------------------------------------------------ `kobot run` as a process
def test_kobot_run_whose_emulator_dies_exits_3_after_the_grace_time_without_a_traceback(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    kobot = [sys.executable, "-m", "kobot.cli.main"]
    emu = subprocess.Popen(kobot + ["emulate", "--robots", "1", "--serve", "tcp", "--realtime",
                                    "--seed", "2"], cwd=root, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    ctl = None
    try:
        line = emu.stdout.readline()
        assert "tcp 127.0.0.1:" in line, line + emu.stderr.read()
        url = "socket://" + line.rsplit(" ", 1)[1].strip()
        config = tmp_path / "robot.toml"
        config.write_text('robot_id = 1\n[swarm]\nbroadcast_address = "127.255.255.255"\nkey_hex = "' + os.urandom(32).hex() + '"\n')
        cycles_log = tmp_path / "cycles.jsonl"
        ctl = subprocess.Popen(kobot + ["run", "--algo", "beeclust", "--config", str(config),
                                        "--serial", url, "--link-grace-s", "2", "--json",
                                        "--log", str(cycles_log)],
                               cwd=root, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
        # wait until the robot drives; the watcher only observes, so on a loaded machine its
        # reads get a long timeout and a missed reply is asked again (the robot is under test)
        with closing(SerialTransport(url, timeout_s=5.0)) as watch:
            llc = LlcClient(watch)
            deadline = time.monotonic() + 60
            while True:
                try:
                    if llc.read_telemetry().active_mode == llc_map.ControlMode.VELOCITY:
                        break
                except BoardCommunicationError:
                    pass
                assert ctl.poll() is None, ctl.communicate()
                assert time.monotonic() < deadline, "the controller never drove"
                time.sleep(0.1)
        time.sleep(0.5)
        emu.kill()  # the robot's end of the link is gone
        emu.communicate(timeout=10)
        t0 = time.monotonic()
        out, err = ctl.communicate(timeout=30)
        took = time.monotonic() - t0
    finally:
        for proc in (emu, ctl):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.communicate(timeout=10)
    assert ctl.returncode == 3, err
    assert "Traceback" not in err
    assert "link to the boards has been lost" in err
    # before: ~120 s to exit; now the grace time plus bounded cycles and the exit
    assert took < 15.0, took
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["cycles_ok"] >= 1
    assert summary["failures"].get("link_lost", 0) + summary["failures"].get("timeout", 0) > 0


def test_learning_is_saved_as_soon_as_the_link_is_lost(tmp_path):
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=22)
    params = BehaviourParams.for_robot()
    store = StateStore(tmp_path / "s.json", params.new_q_table().shape,
                       layout=learning_layout("rla", params), save_every_updates=1000)
    c = controller_on(swarm, SMBusTransport(swarm.robots[0].bus), algo="rla", params=params,
                      store=store)
    cycles(swarm, c, 0.5)
    c._note_learning(3, 0)  # three updates, not yet due for a save
    assert not (tmp_path / "s.json").exists()
    swarm.robots[0].bus.faults.unplugged = True
    swarm.robots[0].bus.close()
    c.cycle(swarm.time_s)
    saved = StateStore(tmp_path / "s.json", params.new_q_table().shape,
                       layout=learning_layout("rla", params)).load()
    assert saved.counters["updates"] == 3


def test_a_clamped_write_is_counted_in_the_emulators_reject_counts():

    swarm = EmulatedSwarm(1, emulator_world_config(), seed=23)
    robot = swarm.robots[0]
    llc = LlcClient(InProcessTransport({llc_map.I2C_ADDRESS: robot.llc}))
    block = robot.llc.spec.block("config")
    image = bytearray(block.end)
    image[block.offset:block.end] = llc.read_config().to_bytes()
    reg = robot.llc.spec.register("command_timeout_ms")
    image[reg.offset:reg.offset + 2] = (10).to_bytes(2, "little")  # below its 50 ms minimum
    from kobot.protocol.crc import seal

    image[block.offset:block.end] = seal(llc_map.I2C_ADDRESS, block.offset,
                                         bytes(image[block.offset:block.end - 2]))
    # a well-formed write the host codec would not make
    before = robot.llc.get("err_clamped")
    llc.transport.write(llc_map.I2C_ADDRESS, bytes([block.offset]) + bytes(image[block.offset:]))
    swarm.step()   # the firmware core publishes its counters at its next tick
    assert robot.llc.get("err_clamped") == before + 1
    assert llc.read_config().command_timeout_s == pytest.approx(0.05)


def test_kobot_run_emulate_with_every_write_dropped_reports_no_ok_cycle_and_exits_3(
        tmp_path, capsys):
    from kobot.cli import main as cli

    faults = tmp_path / "faults.toml"
    faults.write_text("[faults]\ndrop_write_rate = 1.0\n")
    rc = cli.main(["run", "--emulate", "--algo", "beeclust", "--robots", "2", "--duration", "10",
                   "--faults", str(faults), "--json"])
    captured = capsys.readouterr()
    assert rc == 3
    d = json.loads(captured.out)
    assert d["cycles_ok"] == 0  # before: 4 800 of 4 800 cycles "ok" while the robot stood still
    assert d["failures"] == {"command_not_taken": 60}  # 30 each, then each robot gave up
    assert set(d["failed_robots"]) == {"1", "2"}
    assert "gave up" in captured.err and "Traceback" not in captured.err


def test_kobot_run_emulate_with_a_state_of_the_wrong_shape_says_so_in_one_line(tmp_path, capsys):
    from kobot.cli import main as cli
    from kobot.emulator.emulated_run import state_key

    # a valid state of the folder (signed with its key), learnt with another layout
    StateStore(state_path(tmp_path, 1), (3, 3), layout="rla other",
               key=state_key(tmp_path)).save(StateStore(state_path(tmp_path, 1), (3, 3)).fresh())
    rc = cli.main(["run", "--emulate", "--algo", "rla", "--robots", "1", "--duration", "10",
                   "--state-dir", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "holds a Q-table of shape (3, 3)" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_kobot_run_emulate_with_a_state_path_that_is_a_directory_says_what_to_set(
        tmp_path, capsys):
    from kobot.cli import main as cli

    state_path(tmp_path, 1).mkdir(parents=True)
    rc = cli.main(["run", "--emulate", "--algo", "rla", "--robots", "1", "--duration", "10",
                   "--state-dir", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "is a directory" in err and "Traceback" not in err


def test_an_rnb_board_that_refused_a_write_fails_the_cycle_and_is_cleared():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=24)
    robot = swarm.robots[0]
    transport = SMBusTransport(robot.bus)
    c = controller_on(swarm, transport)
    cycles(swarm, c, 0.5)
    block = bytearray(rnb_map.Config(robot_id=robot.robot_id).to_bytes())
    block[-1] ^= 0x5A  # fails its check, whatever the check is
    transport.write(rnb_map.I2C_ADDRESS, bytes([rnb_map.Config.OFFSET]) + bytes(block))
    swarm.advance(0.1)  # the next scan publishes the flag
    rec = c.cycle(swarm.time_s)
    swarm.advance(PERIOD_S)
    assert not rec.ok and "RnB board refused a write" in rec.error
    recs = cycles(swarm, c, 0.5)
    assert all(r.ok for r in recs)


def test_kobot_run_takes_its_sequence_numbers_from_the_persisted_boot_counter(tmp_path, caplog):
    import logging
    import types

    from kobot.cli.run_robot import _open_link, _report
    from kobot.controller.config import RobotConfig

    cfg = RobotConfig(robot_id=3, swarm_key=bytes(32), udp_port=0,
                      broadcast_address="127.0.0.1", state_path=tmp_path / "state.json")
    first = _open_link(cfg, (7, 6))
    epoch = first.next_sequence >> 32
    first.close()
    second = _open_link(cfg, (7, 6))
    try:
        assert second.next_sequence >> 32 == epoch + 1  # whatever the clock says
        assert (tmp_path / "state.json.boot").exists()
        c = types.SimpleNamespace(robot_id=3, stats=__import__(
            "kobot.controller.robot", fromlist=["LoopStats"]).LoopStats())
        with caplog.at_level(logging.INFO, logger="kobot.run"):
            _report(c, second, types.SimpleNamespace(algo="srla", json=False))
        assert any("Q-table link: 0 accepted" in r.message for r in caplog.records)
    finally:
        second.close()


def test_a_cycle_log_on_a_full_disk_costs_log_lines_not_cycles():
    class FullLog:
        def write(self, text):
            raise OSError(errno.ENOSPC, "No space left on device")

        def flush(self):
            pass

    swarm = EmulatedSwarm(1, emulator_world_config(), seed=25)
    c = controller_on(swarm, SMBusTransport(swarm.robots[0].bus), log_file=FullLog())
    recs = cycles(swarm, c, 1.0)
    assert all(r.ok for r in recs)
    assert c.stats.log_failures == 1 + 10   # the segment_start line and ten cycle lines


def test_a_second_reset_the_uptime_cannot_show_is_caught_by_the_setup_check():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=26)
    robot = swarm.robots[0]
    transport = SMBusTransport(robot.bus)
    LlcClient(transport).calibrate_floor((3000,) * 4, (900,) * 4)
    c = controller_on(swarm, transport, setup_check_s=2.0)
    cycles(swarm, c, 1.0)
    robot.llc.power_cycle("software")
    swarm.advance(0.02)
    c.cycle(swarm.time_s)  # sees the first reset (uptime 0.02 s) and re-configures
    swarm.advance(0.01)
    robot.llc.power_cycle("software")  # again, 10 ms later:
    swarm.advance(0.1)  # by the next cycle its uptime (0.1 s) is above the last one seen
    view = board_view(robot)
    assert view.read_block(llc_map.FloorCalibration).floor_black == (3600,) * 4
    cycles(swarm, c, 2.5)
    assert view.read_block(llc_map.FloorCalibration).floor_black == (3000,) * 4
    assert c.stats.board_resets["llc"] == 2 == c.stats.reconfigurations["llc"]


def test_an_emulated_run_keeps_its_state_in_the_robots_keyed_format(tmp_path):
    """As `kobot run` does under the swarm key: an HMAC, not a plain SHA-256 anyone can redo;
    the key stays in the state folder (mode 0600), so the next run resumes from the files."""
    import json
    import stat

    from kobot.controller.persistence import StateStore
    from kobot.emulator.emulated_run import STATE_KEY_FILE, run_emulated, state_key, state_path

    run_emulated("rla", 2, duration_s=30.0, seed=3, state_dir=tmp_path, save_every_updates=1)
    doc = json.loads(state_path(tmp_path, 1).read_text())
    # before: {"sha256": ...}, which an edit can recompute
    assert "hmac_sha256" in doc and "sha256" not in doc
    key_file = tmp_path / STATE_KEY_FILE
    assert stat.S_IMODE(key_file.stat().st_mode) & 0o077 == 0
    params_shape = (7, 6)
    store = StateStore(state_path(tmp_path, 1), params_shape, layout=doc["layout"],
                       key=state_key(tmp_path))
    assert store.load().counters == doc["counters"]           # verifies under the kept key
    unkeyed = StateStore(state_path(tmp_path, 2), params_shape, layout=doc["layout"])
    before = state_path(tmp_path, 2).read_bytes()
    unkeyed.load()                                            # without the key: refused
    assert not state_path(tmp_path, 2).exists()               # (moved aside, not trusted)
    assert any(p.read_bytes() == before for p in tmp_path.glob("robot-2-state.json.corrupt-*"))
