"""A robot that drives away from another is never reported nearer than it is.

The RnB board keeps a sector "robot" for a hold time after the last ID burst, so that one lost
burst does not turn a robot into an obstacle. On the wire, range 0 means "no range measured"
(protocol 2.1, protocol/robot.toml: rnb_range_unmeasured_mm); an object at the sensor face reads
1 mm. The firmware used to report a departing robot as "robot, range 0" for up to 0.4 s, which
the client and the controller read as a robot touching this one: a false encounter.
"""

from __future__ import annotations

import math

import pytest

from kobot.controller.behaviours.encounter import nearest_robot_sector
from kobot.controller.behaviours.layout import (
    N_RNB_SECTORS,
    NO_ROBOT,
    OBS_RNB_CLASS,
    OBS_RNB_RANGE_M,
    RNB_CLASS_ROBOT,
)
from kobot.controller.behaviours.params import BehaviourParams
from kobot.controller.robot import RobotController
from kobot.emulator.emulated_run import EmulatedCamera
from kobot.emulator.swarm import EmulatedSwarm, emulator_world_config
from kobot.protocol.client import LlcClient, RnbClient, rnb_range_m
from kobot.protocol.generated import rnb_map, robot
from kobot.protocol.transport import SMBusTransport

RADIUS_M = robot.ROBOT_RADIUS_M
# the sector filter (median of three scans at 25 Hz) lags a receding robot by about 15 mm
LAG_M = 0.04


def shell_gap_m(swarm) -> float:
    p = swarm.poses()
    return math.hypot(p[1, 0] - p[0, 0], p[1, 1] - p[0, 1]) - 2 * RADIUS_M


def departing_pair():
    """Robot 1 touches robot 0 from the front, then drives straight away at full speed."""
    swarm = EmulatedSwarm(2, emulator_world_config(), seed=1,
                          poses=[(0.7, 1.0, math.pi / 2), (0.7, 1.0 + 2 * RADIUS_M, math.pi / 2)])
    swarm.advance(0.6)  # a few scans and bursts: robot 1 is known as a robot
    leaver = LlcClient(SMBusTransport(swarm.robots[1].bus))
    leaver.set_wheel_speeds(robot.TRACK_SPEED_MAX_M_S, robot.TRACK_SPEED_MAX_M_S)
    return swarm, leaver


def test_a_touching_robot_reads_a_range_of_a_millimetre_not_unknown():
    swarm, _ = departing_pair()
    front = RnbClient(SMBusTransport(swarm.robots[0].bus)).read_sectors().sectors[0]
    assert front.kind == "robot" and front.robot_id == swarm.robots[1].robot_id
    assert 0.0 < front.range_m <= 0.005


def test_a_robot_driving_away_is_never_read_nearer_than_it_is():
    swarm, leaver = departing_pair()
    rnb = RnbClient(SMBusTransport(swarm.robots[0].bus))
    other = swarm.robots[1].robot_id
    seen_ranged, gone_since_s = False, None
    for _ in range(150):  # 3 s at the LLC's 50 Hz: from touching to 0.36 m apart
        leaver.heartbeat()
        gap = shell_gap_m(swarm)
        for s in rnb.read_sectors().sectors:
            if s.kind != "robot":
                continue
            assert s.robot_id == other
            assert s.range_m >= gap - LAG_M, (swarm.time_s, gap, s)
            # out of the board's reach, it is out of the sector within the filter's lag: the
            # hold (0.4 s) bridges lost bursts of a robot still there, not one that has left
            assert gone_since_s is None or swarm.time_s - gone_since_s < 0.2, (swarm.time_s, s)
            seen_ranged |= math.isfinite(s.range_m) and s.range_m > 0.1
        if gap > 0.2 and gone_since_s is None:
            gone_since_s = swarm.time_s  # beyond the emulated board's 0.2 m reach
        swarm.advance(0.02)
    assert seen_ranged  # the robot was followed out, not lost at once
    final = rnb.read_sectors().sectors
    assert all(s.kind == "none" for s in final)
    assert swarm.time_s - gone_since_s > 0.4


def test_the_controller_never_meets_a_robot_that_has_left():
    swarm, leaver = departing_pair()
    transport = SMBusTransport(swarm.robots[0].bus)
    c = RobotController(LlcClient(transport, clock=lambda: swarm.time_s),
                        RnbClient(transport, clock=lambda: swarm.time_s), algo="beeclust",
                        robot_id=swarm.robots[0].robot_id, params=BehaviourParams.for_robot(),
                        seed=3, camera=EmulatedCamera(swarm.robots[0]),
                        landmark_ids=[lm.aruco_id for lm in swarm.config.landmark_list()])
    c.start()
    for _ in range(30):  # 3 s at the controller's 10 Hz
        leaver.heartbeat()
        c.cycle(swarm.time_s)
        gap = shell_gap_m(swarm)
        for k in range(N_RNB_SECTORS):
            if c.obs[OBS_RNB_CLASS + k] == RNB_CLASS_ROBOT:
                assert c.obs[OBS_RNB_RANGE_M + k] >= gap - LAG_M, (swarm.time_s, gap, k)
        swarm.advance(0.1)
    assert shell_gap_m(swarm) > 0.3
    assert nearest_robot_sector(c.obs, math.inf, NO_ROBOT) == -1


def test_a_robot_heard_beyond_ranging_reach_is_far_for_the_controller_never_touching():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=2)
    transport = SMBusTransport(swarm.robots[0].bus)
    c = RobotController(LlcClient(transport, clock=lambda: swarm.time_s),
                        RnbClient(transport, clock=lambda: swarm.time_s), algo="beeclust",
                        robot_id=1, params=BehaviourParams.for_robot(), seed=3,
                        camera=EmulatedCamera(swarm.robots[0]), landmark_ids=list(range(6)))
    # what the board publishes for robot 7 heard in sector 2 but not ranged: class robot, range 0
    tel = rnb_map.Telemetry(sector_class=(0, 0, int(rnb_map.SectorClass.ROBOT), 0, 0, 0, 0, 0),
                            range_m=(0.0,) * 8, robot_id_seen=(255, 255, 7, 255, 255, 255, 255, 255))
    tel = rnb_map.Telemetry.from_bytes(tel.to_bytes())  # as it comes off the bus
    c._fill_rnb(tel)
    assert c.obs[OBS_RNB_CLASS + 2] == RNB_CLASS_ROBOT
    assert math.isinf(c.obs[OBS_RNB_RANGE_M + 2])
    assert nearest_robot_sector(c.obs, 0.1, NO_ROBOT) == -1  # not met as one touching
    assert nearest_robot_sector(c.obs, math.inf, NO_ROBOT) == 2  # with no range limit, a robot is a robot


@pytest.mark.parametrize("register_m, expected", [(0.0, math.inf), (0.001, 0.001), (0.2, 0.2)])
def test_range_registers_decode_zero_as_unmeasured_and_the_nearest_as_a_millimetre(register_m, expected):
    assert rnb_range_m(register_m) == expected
