"""The Pi-side control loop against emulated robots: what it observes, commands and survives."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from kobot.controller.behaviours.layout import (
    CMD_PARTNER_ID,
    CMD_WAITING,
    NO_LANDMARK,
    OBS_FLOOR,
    OBS_LM_DIST_M,
    OBS_LM_INDEX,
    OBS_RNB_CLASS,
    OBS_RNB_ID,
    OBS_RNB_RANGE_M,
    RNB_CLASS_NONE,
    RNB_CLASS_ROBOT,
)
from kobot.controller.behaviours.params import BehaviourParams
from kobot.controller.comms import QTableLink
from kobot.controller.robot import (
    TRACK_SPEED_LIMIT_M_S,
    PersistentBoardFailure,
    RobotController,
)
from kobot.emulator.emulated_run import EmulatedCamera, run_emulated
from kobot.emulator.faults import FaultConfig
from kobot.emulator.swarm import EmulatedSwarm, emulator_world_config
from kobot.protocol.client import BoardCommunicationError, LlcClient, RnbClient
from kobot.protocol.generated import llc_map
from kobot.protocol.transport import SMBusTransport

LANDMARK_IDS = (10, 11, 12, 13, 14, 15)


def make_controller(swarm, index=0, algo="beeclust", landmark_ids=None, **kw):
    robot = swarm.robots[index]
    transport = SMBusTransport(robot.bus)
    params = kw.pop("params", None) or BehaviourParams.for_robot()
    ids = landmark_ids or [lm.aruco_id for lm in swarm.config.landmark_list()]
    def clock():  # the cycle budget in virtual time, as kobot run --emulate has it
        return swarm.time_s
    c = RobotController(LlcClient(transport, clock=clock), RnbClient(transport, clock=clock), algo=algo,
                        robot_id=robot.robot_id, params=params, seed=3,
                        camera=EmulatedCamera(robot), landmark_ids=ids, **kw)
    c.start()
    return c


def run_cycles(swarm, controllers, seconds):
    for _ in range(round(seconds / 0.1)):
        for c in controllers:
            c.cycle(swarm.time_s)
        swarm.advance(0.1)


def test_a_robot_facing_another_sees_it_ahead_with_its_id():
    world = emulator_world_config()
    swarm = EmulatedSwarm(2, world, seed=1, poses=[(0.7, 1.0, math.pi / 2),
                                                  (0.7, 1.15, -math.pi / 2)])
    swarm.advance(0.5)  # let the RnB boards complete a few scans
    c = make_controller(swarm, 0)
    c.cycle(swarm.time_s)
    assert c.obs[OBS_RNB_CLASS + 0] == RNB_CLASS_ROBOT
    assert c.obs[OBS_RNB_ID + 0] == swarm.robots[1].robot_id
    assert 0.0 <= c.obs[OBS_RNB_RANGE_M + 0] < 0.1  # 3 cm gap between the shells
    behind = 4
    assert c.obs[OBS_RNB_CLASS + behind] == RNB_CLASS_NONE
    assert math.isinf(c.obs[OBS_RNB_RANGE_M + behind])


def test_floor_observation_is_the_mean_of_the_four_calibrated_sensors():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=2, poses=[(0.7, 1.45, 0.3)])
    swarm.advance(0.2)
    c = make_controller(swarm)
    c.cycle(swarm.time_s)
    tel = LlcClient(SMBusTransport(swarm.robots[0].bus)).read_telemetry()  # same publication
    assert c.obs[OBS_FLOOR] == pytest.approx(np.mean(tel.floor_intensity))
    assert c.obs[OBS_FLOOR] > 200  # near the cue's centre the floor is nearly white


def test_landmark_index_comes_from_the_aruco_id_in_the_configured_order():
    world = emulator_world_config(landmark_ids=LANDMARK_IDS)
    # in front of the first landmark on the x = 0 wall (ArUco 10), looking at it from 0.3 m
    swarm = EmulatedSwarm(1, world, seed=0, poses=[(0.3, 0.7, math.pi)])
    permuted = (12, 10, 11, 13, 14, 15)
    c = make_controller(swarm, landmark_ids=permuted)
    c.cycle(swarm.time_s)
    assert c.obs[OBS_LM_INDEX] == permuted.index(10)
    assert c.obs[OBS_LM_DIST_M] == pytest.approx(0.3, abs=0.02)
    # a marker whose ID is not one of the landmarks is no landmark
    c2 = make_controller(swarm, landmark_ids=(20, 21, 22, 23, 24, 25))
    c2.cycle(swarm.time_s)
    assert c2.obs[OBS_LM_INDEX] == NO_LANDMARK


def test_track_speeds_turn_by_the_axle_and_keep_curvature_when_saturated():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=0)
    c = make_controller(swarm)
    left, right = c.track_speeds(0.1, 0.5)
    assert (right - left) / 0.099 == pytest.approx(0.5)
    assert (left + right) / 2 == pytest.approx(0.1)
    left, right = c.track_speeds(0.14, 0.8)  # right track would need 0.18 m/s
    assert max(abs(left), abs(right)) == pytest.approx(TRACK_SPEED_LIMIT_M_S)
    assert (right - left) / 0.099 / ((left + right) / 2) == pytest.approx(0.8 / 0.14)


def test_each_cycle_writes_the_behaviours_command_and_silence_stops_the_tracks():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=4)
    c = make_controller(swarm)
    run_cycles(swarm, [c], 2.0)
    llc = LlcClient(SMBusTransport(swarm.robots[0].bus))
    sent = llc.read_block(llc_map.Command)
    assert sent.control_mode == llc_map.ControlMode.VELOCITY
    expected = c.track_speeds(c.cmd[0], c.cmd[1])
    assert sent.wheel_speed_setpoint_m_s == pytest.approx(expected, abs=1e-3)
    tel = llc.read_telemetry()
    assert tel.active_mode == llc_map.ControlMode.VELOCITY
    assert not tel.status & llc_map.Status.CMD_TIMEOUT
    assert min(tel.wheel_speed_m_s) > 0.05  # walking forward
    # the controller goes quiet: the board's heartbeat timeout (0.5 s) stops the tracks
    swarm.advance(0.6)
    tel = llc.read_telemetry()
    assert tel.active_mode == llc_map.ControlMode.OFF
    assert tel.status & llc_map.Status.CMD_TIMEOUT


def test_a_board_that_stops_answering_briefly_costs_cycles_not_the_run():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=5)
    c = make_controller(swarm, max_failed_cycles=10)
    run_cycles(swarm, [c], 1.0)
    swarm.robots[0].rnb.answering = False
    run_cycles(swarm, [c], 0.3)
    swarm.robots[0].rnb.answering = True
    run_cycles(swarm, [c], 1.0)
    assert c.stats.failed_cycles == 3
    assert c.stats.consecutive_failures == 0
    assert c.stats.cycles == 23
    tel = LlcClient(SMBusTransport(swarm.robots[0].bus)).read_telemetry()
    assert tel.active_mode == llc_map.ControlMode.VELOCITY  # driving again


def test_a_board_failing_for_k_cycles_stops_the_robot_and_says_what_to_check():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=6)
    c = make_controller(swarm, max_failed_cycles=5)
    run_cycles(swarm, [c], 1.0)
    swarm.robots[0].rnb.answering = False  # the LLC still answers: the stop gets through
    with pytest.raises(PersistentBoardFailure, match="i2cdetect") as info:
        run_cycles(swarm, [c], 1.0)
    assert "5 control cycles in a row" in str(info.value)
    assert c.stats.failed_cycles == 5
    tel = LlcClient(SMBusTransport(swarm.robots[0].bus)).read_telemetry()
    assert tel.active_mode == llc_map.ControlMode.OFF  # commanded off, not merely timed out
    assert not tel.status & llc_map.Status.CMD_TIMEOUT


def test_a_dead_bus_stops_the_run_and_the_boards_own_timeout_stops_the_tracks():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=7)
    c = make_controller(swarm, max_failed_cycles=4)
    run_cycles(swarm, [c], 1.0)
    swarm.robots[0].bus.faults = FaultConfig(nak_rate=1.0).bus_faults(seed=0)
    with pytest.raises(PersistentBoardFailure, match="failed 4 control cycles"):
        run_cycles(swarm, [c], 1.0)
    # not even the stop got through; the LLC's heartbeat timeout is the last line of defence
    swarm.advance(0.6)
    swarm.robots[0].bus.faults = FaultConfig().bus_faults(seed=0)
    tel = LlcClient(SMBusTransport(swarm.robots[0].bus)).read_telemetry()
    assert tel.active_mode == llc_map.ControlMode.OFF
    assert tel.status & llc_map.Status.CMD_TIMEOUT


def test_an_emulated_run_that_cannot_reach_its_boards_says_so_at_start():
    with pytest.raises(BoardCommunicationError, match="LLC board at 0x14"):
        run_emulated("beeclust", 2, duration_s=5.0, seed=0, faults=FaultConfig(nak_rate=1.0))


def test_the_same_seed_gives_the_same_emulated_run():
    a = run_emulated("beeclust", 2, duration_s=15.0, seed=11, nas_period_s=5.0)
    b = run_emulated("beeclust", 2, duration_s=15.0, seed=11, nas_period_s=5.0)
    assert a.nas == b.nas
    assert a.robot_stats == b.robot_stats


def test_srla_robots_meeting_on_the_cue_merge_their_q_tables_over_udp():
    world = emulator_world_config()
    cx, cy = world.cue_centre_m
    swarm = EmulatedSwarm(2, world, seed=8, poses=[(cx, cy - 0.08, math.pi / 2),
                                                  (cx, cy + 0.08, -math.pi / 2)])
    swarm.advance(0.5)
    params = BehaviourParams.for_robot()
    key = bytes(range(32))
    links = [QTableLink(r.robot_id, key, port=0, bind_address="127.0.0.1",
                        expected_shape=params.new_q_table().shape) for r in swarm.robots]
    try:
        links[0].destinations = [links[1].address]
        links[1].destinations = [links[0].address]
        a, b = (make_controller(swarm, i, algo="srla", params=params, link=links[i])
                for i in range(2))
        a.q[0, 0], b.q[2, 1] = 10.0, 20.0
        b.q[0, 0] = 5.0  # lower than a's: a's value wins on both sides
        run_cycles(swarm, [a, b], 1.0)
    finally:
        for link in links:
            link.close()
    assert a.cmd[CMD_WAITING] and a.cmd[CMD_PARTNER_ID] == b.robot_id
    for c in (a, b):
        assert c.q[0, 0] == 10.0 and c.q[2, 1] == 20.0
        assert np.isnan(c.q).sum() == c.q.size - 2  # unvisited entries stay empty
        assert c.stats.shares == 1


def test_the_robot_camera_reports_the_nearest_marker_it_sees_while_it_is_fresh():
    import cv2

    from kobot.controller.camera import ArucoCamera
    from kobot.controller.landmarks import CameraIntrinsics, LandmarkDetector

    marker_px, focal_px = 120, 600.0
    image = np.full((480, 640), 255, np.uint8)
    marker = cv2.aruco.generateImageMarker(
        cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), 12, marker_px)
    image[180:180 + marker_px, 260:260 + marker_px] = marker  # centred, facing the camera
    intrinsics = CameraIntrinsics(np.array([[focal_px, 0, 320], [0, focal_px, 240], [0, 0, 1]]),
                                  np.zeros(5), (640, 480))
    detector = LandmarkDetector(intrinsics, 0.10, LANDMARK_IDS)
    frames = []

    def frame_source():
        frames.append(1)
        return image if len(frames) < 5 else None  # then the camera goes dark

    camera = ArucoCamera(detector, frame_source=frame_source, max_age_s=0.2)
    try:
        sighting = None
        for _ in range(100):
            sighting = sighting or camera.look()
            if len(frames) >= 5:
                break
            time.sleep(0.01)
        assert sighting is not None and sighting.aruco_id == 12
        assert sighting.distance_m == pytest.approx(focal_px * 0.10 / marker_px, rel=0.03)
        assert abs(sighting.bearing_rad) < 0.02
        time.sleep(0.3)
        assert camera.look() is None  # an old sighting says nothing about where the marker is now
    finally:
        camera.close()


def test_lba_remembers_where_the_cue_was_across_a_restart(tmp_path):
    from kobot.controller.behaviours.layout import (
        STATE_LBA_ACROSS_M,
        STATE_LBA_ALONG_M,
        STATE_LBA_LM,
    )
    from kobot.controller.persistence import StateStore
    from kobot.controller.robot import learning_layout

    swarm = EmulatedSwarm(1, emulator_world_config(), seed=9)
    params = BehaviourParams.for_robot()

    def store():
        return StateStore(tmp_path / "lba.json", (1, 1), layout=learning_layout("lba", params))

    first = make_controller(swarm, algo="lba", params=params, store=store())
    first.state[STATE_LBA_LM], first.state[STATE_LBA_ALONG_M] = 2.0, 0.64
    first.state[STATE_LBA_ACROSS_M] = -0.45
    first.shutdown()
    again = make_controller(swarm, algo="lba", params=params, store=store())
    assert again.state[STATE_LBA_LM] == 2.0
    assert (again.state[STATE_LBA_ALONG_M], again.state[STATE_LBA_ACROSS_M]) == (0.64, -0.45)


def test_lba_keeps_each_landmarks_vector_and_hit_count_across_a_restart(tmp_path):
    """The reference simulator's LBA (lba_vector_per_landmark) learns one vector per landmark
    and counts the returns from each that hit a wall, never reset: a restart of the controller
    keeps them all, as it keeps a Q-table, and a landmark never learnt stays unknown."""
    import json

    from kobot.controller.behaviours.layout import (
        STATE_LBA_HITS,
        STATE_LBA_KNOWN,
        STATE_LBA_VEC_ACROSS_M,
        STATE_LBA_VEC_ALONG_M,
    )
    from kobot.controller.persistence import StateStore
    from kobot.controller.robot import learning_layout

    swarm = EmulatedSwarm(1, emulator_world_config(), seed=9)
    params = BehaviourParams.for_robot(lba_vector_per_landmark=1.0, lba_drive_straight=1.0,
                                       lba_forget_after_hits=4.0)
    path = tmp_path / "lba.json"

    def store():
        return StateStore(path, (1, 1), layout=learning_layout("lba", params))

    first = make_controller(swarm, algo="lba", params=params, store=store())
    learnt = {1: (0.52, 0.31, 2.0), 4: (1.25, -0.2, 0.0), 5: (0.0, 0.0, 3.0)}
    for k, (along, across, hits) in learnt.items():
        first.state[STATE_LBA_KNOWN + k] = 0.0 if k == 5 else 1.0  # 5: forgotten, hits kept
        first.state[STATE_LBA_VEC_ALONG_M + k] = along
        first.state[STATE_LBA_VEC_ACROSS_M + k] = across
        first.state[STATE_LBA_HITS + k] = hits
    first.shutdown()
    saved = json.loads(path.read_text())
    assert "lba_vector_1_along_m" in json.dumps(saved)
    again = make_controller(swarm, algo="lba", params=params, store=store())
    for k in range(6):
        along, across, hits = learnt.get(k, (0.0, 0.0, 0.0))
        assert again.state[STATE_LBA_KNOWN + k] == (1.0 if k in (1, 4) else 0.0)
        assert again.state[STATE_LBA_VEC_ALONG_M + k] == along
        assert again.state[STATE_LBA_VEC_ACROSS_M + k] == across
        assert again.state[STATE_LBA_HITS + k] == hits
