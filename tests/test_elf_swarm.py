"""`--boards elf`: the flashed images as a swarm robot's boards, driven through the world."""

from __future__ import annotations

import math

from tests.elf_support import build_image


def test_a_robot_whose_firmware_is_the_flashed_binary_drives_in_the_world():
    build_image("llc")
    build_image("rnb")
    from kobot.emulator.llc_board import COUNTS_PER_M
    from kobot.emulator.swarm import EmulatedSwarm
    from kobot.protocol.client import LlcClient, RnbClient
    from kobot.protocol.transport import SMBusTransport
    from kobot.world import engine as W
    swarm = EmulatedSwarm(1, seed=3, boards="elf", poses=[(0.7, 1.4, 0.0)])
    robot = swarm.robots[0]
    llc = LlcClient(SMBusTransport(robot.bus))
    rnb = RnbClient(SMBusTransport(robot.bus))
    llc.identify()
    rnb.identify()
    assert robot.robot_id == rnb.read_block(rnb.MAP.Config).robot_id == 1
    x0, y0, _ = robot.pose()
    llc.set_wheel_speeds(0.05, 0.05)
    for k in range(50):
        swarm.step()
        if k % 5 == 4:
            llc.send_command()
    x1, y1, _ = robot.pose()
    moved_m = math.hypot(x1 - x0, y1 - y0)
    assert 0.035 < moved_m < 0.06  # 1 s at 0.05 m/s, less the speed loop's rise
    travel = swarm.world[0][W.W_TRACK_LEFT_M, 0]
    tel = llc.read_telemetry()
    assert abs(tel.encoder_counts[0] - travel * COUNTS_PER_M) <= 0.1 * travel * COUNTS_PER_M + 2
    assert rnb.read_telemetry().sensor_ok == 0xFF  # all eight VL6180X models answered


def test_two_images_hear_each_others_ir_bursts():
    """Robot A's emitter envelope, as its image switches TIM1, decoded by robot B's image from
    its TIM2/TIM3 input captures: each reports the other's ID in the facing sector."""
    build_image("rnb")
    build_image("llc")
    from kobot.emulator.swarm import EmulatedSwarm
    from kobot.protocol.client import RnbClient
    from kobot.protocol.transport import SMBusTransport
    swarm = EmulatedSwarm(2, seed=3, boards="elf",
                          poses=[(0.6, 1.4, 0.0), (0.72, 1.4, math.pi)])
    # 0.8 s: six IR frames (8 slots of 16 ms). The envelope reaches the other image one tick
    # (20 ms) late, so in some frames a robot's slot starts while the other's burst is still
    # arriving and its burst is deferred (a busy channel): with these IDs two of the first four
    # frames can go so, depending on sub-millisecond phases of the images' main loops
    for _ in range(40):
        swarm.step()
    a, b = swarm.robots
    seen_by_a = RnbClient(SMBusTransport(a.bus)).read_telemetry().robot_id_seen
    seen_by_b = RnbClient(SMBusTransport(b.bus)).read_telemetry().robot_id_seen
    assert seen_by_a[0] == b.robot_id and seen_by_b[0] == a.robot_id  # sector 0: the front
    assert all(rid == 255 for rid in seen_by_a[1:] + seen_by_b[1:])
