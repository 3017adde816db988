"""The emulated boards are the firmware cores: faults act on the real cores, the library builds
cleanly from the firmware sources, and an emulator without it says how to get it."""

import math
import shutil
import subprocess

import pytest

from kobot.emulator import native
from kobot.emulator.faults import FaultConfig
from kobot.emulator.swarm import EmulatedSwarm, emulator_world_config
from kobot.protocol.client import LlcClient, RnbClient
from kobot.protocol.generated import llc_map, rnb_map
from kobot.protocol.transport import SMBusTransport

ARENA = emulator_world_config(1.4, 2.8, 0.3)
WARN = ["-Wall", "-Wextra", "-Werror", "-Wshadow", "-Wdouble-promotion", "-Wundef"]


def clients(robot):
    t = SMBusTransport(robot.bus)
    return LlcClient(t), RnbClient(t)


def drive(swarm, llc, left, right, seconds, period_s=0.1):
    for _ in range(round(seconds / period_s)):
        llc.set_wheel_speeds(left, right)
        swarm.advance(period_s)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
@pytest.mark.parametrize("defines", [[], ["-DKOBOT_CRC16_BYTE_TABLE"]])
def test_the_boards_library_builds_from_the_firmware_sources_with_the_firmwares_warnings(
        tmp_path, defines):
    sources, includes = native.read_sources()
    cmd = ["gcc", "-std=c11", "-O1", *WARN, *defines, "-fPIC", "-shared", *(f"-I{d}" for d in includes),
           *map(str, sources), "-lm", "-o", str(tmp_path / "lib.so")]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr


def test_without_a_compiler_or_a_built_library_the_emulator_says_how_to_get_them(monkeypatch):
    monkeypatch.setattr(native, "_LIB", None)
    monkeypatch.setattr(native, "_packaged", lambda: None)
    monkeypatch.setattr(native, "_compiler", lambda: None)
    with pytest.raises(native.BoardsUnavailable, match="install a C compiler"):
        native.load()


def test_a_board_reset_mid_run_reruns_the_cores_init():
    swarm = EmulatedSwarm(1, ARENA, seed=1, poses=[(0.7, 0.5, math.pi / 2)], robot_ids=[7])
    llc, rnb = clients(swarm.robots[0])
    drive(swarm, llc, 0.08, 0.08, 2.0)
    before = llc.read_telemetry()
    assert before.encoder_counts[0] > 1000 and before.active_mode == llc_map.ControlMode.VELOCITY
    assert swarm.robots[0].rnb.robot_id == 7
    swarm.robots[0].llc.power_cycle("watchdog")
    swarm.robots[0].rnb.power_cycle("watchdog")
    swarm.advance(0.1)
    after = llc.read_telemetry()
    # the core starts over: uptime, encoders from 0, no mode until the master commands again
    assert after.uptime_s < 0.2 < before.uptime_s
    assert abs(after.encoder_counts[0]) < 100
    assert after.active_mode == llc_map.ControlMode.OFF
    assert after.status & llc_map.Status.WATCHDOG_RESET
    assert llc.read_diagnostics().reset_cause == llc_map.ResetCause.WATCHDOG
    # the RnB firmware keeps the robot ID in RAM: a reset forgets it until it is configured
    assert rnb.read_block(rnb_map.Config).robot_id == 0 and swarm.robots[0].rnb.robot_id == 0
    assert rnb.read_telemetry().status & rnb_map.Status.WATCHDOG_RESET
    rnb.configure(robot_id=7)
    swarm.advance(0.1)
    assert swarm.robots[0].rnb.robot_id == 7


def test_a_stalled_track_does_not_move_and_the_core_flags_an_encoder_fault():
    swarm = EmulatedSwarm(1, ARENA, seed=1, poses=[(0.7, 1.4, 0.0)])
    llc, _ = clients(swarm.robots[0])
    swarm.robots[0].llc.stalled[0] = True
    drive(swarm, llc, 0.1, 0.1, 1.5)
    tel = llc.read_telemetry()
    assert tel.encoder_counts[0] == 0 and tel.encoder_counts[1] > 500
    assert tel.pwm_duty[0] > 0.5  # the speed loop pushes against the blocked track
    assert tel.status & llc_map.Status.ENCODER_FAULT
    # the robot turned about the stalled left track
    assert swarm.robots[0].pose()[2] > 0.5


def test_a_dead_tof_sensor_is_taken_out_of_service_and_comes_back():
    # a wall 0.05 m in front of the robot (sector 0)
    swarm = EmulatedSwarm(1, ARENA, seed=1, poses=[(0.7, 2.8 - 0.11, math.pi / 2)])
    _, rnb = clients(swarm.robots[0])
    swarm.advance(0.3)
    assert rnb.read_sectors().sectors[0].kind == "obstacle"
    swarm.robots[0].rnb.dead_sensors.add(0)
    swarm.advance(0.3)
    reading = rnb.read_sectors()
    assert reading.sectors[0].kind == "no_data"
    assert not reading.telemetry.sensor_ok & 1 and reading.telemetry.sensor_ok & 0xFE == 0xFE
    assert reading.telemetry.status & rnb_map.Status.SENSOR_FAULT
    swarm.robots[0].rnb.dead_sensors.discard(0)
    swarm.advance(1.5)  # the driver retries a sensor out of service once a second
    reading = rnb.read_sectors()
    assert reading.sectors[0].kind == "obstacle" and reading.telemetry.sensor_ok == 0xFF


def test_the_track_top_speed_is_the_motor_models_at_full_duty():
    swarm = EmulatedSwarm(1, ARENA, seed=1, poses=[(0.7, 0.3, math.pi / 2)])
    llc, _ = clients(swarm.robots[0])
    for _ in range(10):
        llc.set_pwm(1.0, 1.0)
        swarm.advance(0.1)
    tel = llc.read_telemetry()
    # the robot's top track speed at its 5 V supply (kobot-t.md: ~0.12 m/s), described once in
    # protocol/robot.toml and used by the one motor model
    from kobot.protocol.generated import robot

    assert robot.TRACK_SPEED_MAX_M_S == pytest.approx(0.12)
    assert tel.wheel_speed_m_s[0] == pytest.approx(robot.TRACK_SPEED_MAX_M_S, abs=0.004)
    assert swarm.robots[0].llc.track_speed_m_s(0) == pytest.approx(robot.TRACK_SPEED_MAX_M_S,
                                                                    abs=0.002)


def test_stalled_tracks_as_a_fault_rate_stall_and_release():
    swarm = EmulatedSwarm(2, ARENA, seed=3,
                          faults=FaultConfig(stalled_track_per_s=2.0, fault_duration_s=0.2))
    swarm.advance(3.0)
    assert swarm.injector.events["stalled_track"] > 3
    swarm.injector.config = FaultConfig()
    swarm.advance(0.5)
    assert not any(any(r.llc.stalled) for r in swarm.robots)


def test_kobot_commands_that_need_the_boards_exit_3_with_the_way_to_get_them(monkeypatch, capsys):
    from kobot.cli import main as cli

    monkeypatch.setattr(native, "_LIB", None)
    monkeypatch.setattr(native, "_packaged", lambda: None)
    monkeypatch.setattr(native, "_compiler", lambda: None)
    assert cli.main(["run", "--emulate", "--algo", "beeclust", "--robots", "1", "--duration", "10"]) == 3
    err = capsys.readouterr().err
    assert "install a C compiler" in err and "Traceback" not in err


def test_an_installed_copy_without_the_library_says_to_get_the_wheel_or_reinstall_from_source(
        monkeypatch):
    """An installed copy holds no firmware sources, so 'install a compiler' alone would not do:
    the way out is the default wheel, or a compiler and a reinstall from the sdist/a checkout."""
    monkeypatch.setattr(native, "_LIB", None)
    monkeypatch.setattr(native, "_checkout_sources", lambda: None)
    monkeypatch.setattr(native, "_packaged", lambda: None)
    with pytest.raises(native.BoardsUnavailable) as info:
        native.load()
    message = str(info.value)
    assert "\n" not in message and "not in this installed copy" in message
    assert "default wheel" in message and "install a C compiler" in message
    assert "sdist" in message and "checkout" in message and ".tar.gz" in message


@pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None,
                    reason="needs a C compiler")
def test_a_checkout_builds_the_library_at_first_use_into_the_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("KOBOT_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(native, "_LIB", None)
    monkeypatch.setattr(native, "_packaged", lambda: None)  # not the extension of an install
    lib = native.library_path()
    assert lib.is_file() and lib.parent.parent == tmp_path
    assert native.load().kb_abi_version() == native.ABI_VERSION
    # the same sources again: the cached library, not a second build
    mtime = lib.stat().st_mtime_ns
    assert native.library_path() == lib and lib.stat().st_mtime_ns == mtime


def test_a_toolchain_that_refuses_the_fast_flags_still_builds_the_boards(monkeypatch, tmp_path):
    """The library is built with link-time optimisation first; a compiler that refuses those
    flags (no LTO plugin) builds it with the plain ones, so the emulator still runs."""
    monkeypatch.setenv("KOBOT_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(native, "_LIB", None)
    monkeypatch.setattr(native, "_packaged", lambda: None)
    monkeypatch.setattr(native, "FAST_CFLAGS", ["-fno-such-flag-kobot"])
    lib = native.library_path()
    assert lib.is_file() and lib.parent.parent == tmp_path
    assert native.load().kb_abi_version() == native.ABI_VERSION


def test_a_floor_noise_burst_widens_the_raw_readings_the_core_averages():
    import statistics

    swarm = EmulatedSwarm(1, ARENA, seed=1, poses=[(0.7, 0.4, 0.0)])  # dark floor, off the cue
    llc, _ = clients(swarm.robots[0])

    def spread():
        raws = []
        for _ in range(25):
            swarm.advance(0.02)
            raws.append(llc.read_telemetry().floor_raw[0])
        return statistics.pstdev(raws)

    quiet = spread()
    swarm.robots[0].llc.noise_burst_ticks = 50
    burst = spread()
    assert swarm.robots[0].llc.noise_burst_ticks == 25
    # 8 counts per sample averaged over 8 scans: ~3 counts; 20 times more in the burst
    assert quiet < 8 and burst > 5 * quiet


def test_the_motor_model_on_its_own_is_the_one_the_cores_drive():
    """The flashed-image boards (``--boards elf``) drive their tracks through the library's
    motor/track model: the same top speed at full duty, a first-order rise with the 60 ms
    mechanical time constant, static friction in the dead band, a stalled track that stays."""
    from kobot.protocol.generated import robot

    motor = native.NativeMotor()
    moved_m = motor.step(1.0, True, 0.06)  # one time constant
    assert motor.speed_m_s == pytest.approx(robot.TRACK_SPEED_MAX_M_S * (1 - math.exp(-1)),
                                            rel=0.02)
    assert 0 < moved_m < 0.06 * motor.speed_m_s
    motor.step(1.0, True, 0.94)
    assert motor.speed_m_s == pytest.approx(robot.TRACK_SPEED_MAX_M_S, abs=0.001)
    assert motor.position_m == pytest.approx(robot.TRACK_SPEED_MAX_M_S * (1.0 - 0.06), rel=0.03)
    motor.step(-0.04, True, 0.5)  # inside the dead band: friction brings the track to rest
    assert abs(motor.speed_m_s) < 1e-4
    stuck = native.NativeMotor()
    stuck.set_stalled(True)
    assert stuck.step(1.0, True, 0.2) == 0.0 and stuck.speed_m_s == 0.0


def test_every_block_the_emulated_boards_publish_carries_the_reference_block_check():
    # the library computes the check a byte at a time (KOBOT_CRC16_BYTE_TABLE), the boards'
    # flash a nibble at a time: protocol/crc.py (crcmod) is the reference for both
    from kobot.protocol.blocks import check_block

    swarm = EmulatedSwarm(2, ARENA, seed=3)
    llc, _ = clients(swarm.robots[0])
    drive(swarm, llc, 0.05, -0.03, 1.0)
    for robot in swarm.robots:
        for board, blocks in ((robot.llc, llc_map.BLOCKS), (robot.rnb, rnb_map.BLOCKS)):
            image = board.published()
            checked = 0
            for cls in blocks.values():
                if cls.HAS_CRC and not cls.WRITABLE:
                    check_block(cls, image[cls.OFFSET:cls.OFFSET + cls.SIZE])
                    checked += 1
            assert checked >= 3
