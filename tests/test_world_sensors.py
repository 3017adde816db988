"""Sensors computed from the world: floor (cue), range-and-bearing sectors and the camera."""

import itertools
import math

import numpy as np
import pytest

from kobot.world import engine as W
from kobot.world.config import Landmark, WorldConfig

R = 0.06


def sensed(cfg, poses, noise=None):
    """Sensor records for robots at poses [(x, y, theta), ...] in one trial."""
    n = len(poses)
    world = W.new_world(1, n)
    W.set_poses(world, cfg, [[p[0] for p in poses]], [[p[1] for p in poses]],
                [[p[2] for p in poses]])
    sense = W.new_sense(1, n)
    W.sense_world(cfg.pack(), world, W.quiet_noise(1, n) if noise is None else noise, sense)
    return sense[0]


def sectors(rec, field):
    return rec[field:field + 8]


# ---- floor and cue ------------------------------------------------------------------------------
def test_floor_intensity_is_a_gaussian_peaking_at_255_on_the_cue_centre_and_zero_outside():
    cfg = WorldConfig(cue_sigma_m=0.35)  # 2.5 x 5 m, cue r = 0.7 m at (1.25, 2.5)
    p = cfg.pack()
    assert W.floor_intensity(p, 1.25, 2.5) == 255.0
    assert W.floor_intensity(p, 1.25 + 0.35, 2.5) == pytest.approx(255 * math.exp(-0.5))
    assert W.floor_intensity(p, 1.25, 2.5 + 0.69) == pytest.approx(255 * math.exp(-0.69**2 / 0.245))
    assert W.floor_intensity(p, 1.25, 2.5 + 0.71) == 0.0
    assert W.floor_intensity(p, 0.2, 0.2) == 0.0
    along = [W.floor_intensity(p, 1.25 + d, 2.5) for d in np.linspace(0, 0.69, 20)]
    assert all(a > b for a, b in itertools.pairwise(along))


def test_the_default_gradient_is_as_wide_as_the_cue_and_still_grey_at_its_edge():
    cfg = WorldConfig(cue_radius_m=0.3)
    assert cfg.cue_sigma == pytest.approx(0.3)
    p = cfg.pack()
    edge = W.floor_intensity(p, cfg.cue_centre_m[0] + 0.299, cfg.cue_centre_m[1])
    assert edge == pytest.approx(255 * math.exp(-0.5 * (0.299 / 0.3) ** 2))


def test_on_the_cue_means_inside_its_radius_and_nas_counts_those_robots():
    cfg = WorldConfig(cue_x_m=1.0, cue_y_m=1.0, cue_radius_m=0.3, cue_sigma_m=0.2)
    p = cfg.pack()
    assert W.on_cue(p, 1.0, 1.29) and not W.on_cue(p, 1.0, 1.31)
    world = W.new_world(2, 4)
    W.set_poses(world, cfg, [[1.0, 1.2, 2.0, 0.5], [2.0, 2.0, 0.5, 0.2]],
                [[1.0, 1.0, 1.0, 2.0], [3.0, 1.0, 3.0, 0.2]], np.zeros((2, 4)))
    out = np.zeros(2)
    W.nas_world(p, world, out)
    assert out.tolist() == [0.5, 0.0]
    rec = sensed(cfg, [(1.0, 1.0, 0.0), (2.0, 2.0, 0.0)])
    assert rec[0, W.S_ON_CUE] == 1.0 and rec[0, W.S_FLOOR] == 255.0
    assert rec[1, W.S_ON_CUE] == 0.0 and rec[1, W.S_FLOOR] == 0.0


def test_the_four_floor_sensors_sit_front_left_front_right_rear_left_rear_right():
    # a cue edge: only sensors within 0.3 m of (1.0, 1.0) see grey
    cfg = WorldConfig(cue_x_m=1.0, cue_y_m=1.0, cue_radius_m=0.3)
    p = cfg.pack()
    out = np.zeros(4)
    # robot facing +y at (1.0 - 0.3, 1.0): its right side (+x) is nearer the cue centre
    W.floor_sensor_intensities(p, 0.70, 1.0, math.pi / 2, out)
    fl, fr, rl, rr = out
    assert fr > 0 and rr > 0 and fl == 0 and rl == 0
    assert fr == pytest.approx(rr)


# ---- range and bearing --------------------------------------------------------------------------
def test_a_wall_straight_ahead_is_an_obstacle_in_the_front_sector_at_its_rim_distance():
    cfg = WorldConfig()
    rec = sensed(cfg, [(2.5 - R - 0.03, 1.0, 0.0)])[0]
    assert rec[W.S_RNB_CLASS] == W.RNB_OBSTACLE
    assert rec[W.S_RNB_RANGE_M] == pytest.approx(0.03)
    assert rec[W.S_RNB_ID] == -1
    # the neighbouring sectors' nearest edge (22.5 deg off) still sees it, a little farther
    oblique = (R + 0.03) / math.cos(math.pi / 8) - R
    assert rec[W.S_RNB_CLASS + 1] == W.RNB_OBSTACLE and rec[W.S_RNB_CLASS + 7] == W.RNB_OBSTACLE
    assert rec[W.S_RNB_RANGE_M + 1] == pytest.approx(oblique)
    # at 67.5 deg off the wall is 0.17 m away along the ray: beyond 0.06 m
    assert rec[W.S_RNB_CLASS + 2] == W.RNB_NONE and rec[W.S_RNB_CLASS + 6] == W.RNB_NONE
    assert math.isinf(rec[W.S_RNB_RANGE_M + 4])


def test_a_wall_on_the_right_of_a_robot_heading_north_is_in_sector_6():
    cfg = WorldConfig()
    rec = sensed(cfg, [(2.5 - R - 0.01, 2.0, math.pi / 2)])[0]
    cls = sectors(rec, W.S_RNB_CLASS)
    assert cls[6] == W.RNB_OBSTACLE
    assert rec[W.S_RNB_RANGE_M + 6] == pytest.approx(0.01)
    # 0.01 m from the wall the oblique sectors 5 and 7 still see it: ray at 22.5 deg off normal
    assert rec[W.S_RNB_RANGE_M + 5] == pytest.approx((R + 0.01) / math.cos(math.pi / 8) - R)
    assert cls[[0, 1, 2, 3, 4]].tolist() == [0, 0, 0, 0, 0]


def test_a_corner_shows_both_walls():
    cfg = WorldConfig()
    rec = sensed(cfg, [(R + 0.02, R + 0.02, 0.0)])[0]
    cls = sectors(rec, W.S_RNB_CLASS)
    assert cls[4] == W.RNB_OBSTACLE and cls[6] == W.RNB_OBSTACLE and cls[5] == W.RNB_OBSTACLE
    assert cls[0] == W.RNB_NONE and cls[2] == W.RNB_NONE


def test_another_robot_is_reported_as_a_robot_with_its_id_in_the_sector_of_its_bearing():
    cfg = WorldConfig()
    # robot 0 faces +x; robot 1 sits on its left (bearing +90 deg), 0.04 m rim to rim
    rec = sensed(cfg, [(1.0, 1.0, 0.0), (1.0, 1.0 + 2 * R + 0.04, math.pi)])
    assert rec[0, W.S_RNB_CLASS + 2] == W.RNB_ROBOT
    assert rec[0, W.S_RNB_ID + 2] == 1
    assert rec[0, W.S_RNB_RANGE_M + 2] == pytest.approx(0.04)
    # robot 1 faces -x, so robot 0 (towards -y) is on its left as well
    assert rec[1, W.S_RNB_CLASS + 2] == W.RNB_ROBOT
    assert rec[1, W.S_RNB_ID + 2] == 0
    # nothing else around
    assert np.count_nonzero(sectors(rec[0], W.S_RNB_CLASS)) == 1


def test_objects_beyond_the_sensing_range_are_not_reported():
    cfg = WorldConfig(rnb_max_range_m=0.06)
    rec = sensed(cfg, [(1.0, 1.0, 0.0), (1.0 + 2 * R + 0.07, 1.0, 0.0)])
    assert np.all(sectors(rec[0], W.S_RNB_CLASS) == W.RNB_NONE)
    longer = sensed(WorldConfig(rnb_max_range_m=0.2), [(1.0, 1.0, 0.0), (1.0 + 2 * R + 0.07, 1.0, 0.0)])
    assert longer[0, W.S_RNB_CLASS] == W.RNB_ROBOT and longer[0, W.S_RNB_ID] == 1


def test_the_nearest_object_in_a_sector_wins():
    cfg = WorldConfig(rnb_max_range_m=0.3)
    # a robot 0.05 m ahead and the wall 0.25 m ahead: the robot is reported
    rec = sensed(cfg, [(2.5 - R - 0.25, 1.0, 0.0), (2.5 - R - 0.25 + 2 * R + 0.05, 1.0, 0.0)])
    assert rec[0, W.S_RNB_CLASS] == W.RNB_ROBOT
    assert rec[0, W.S_RNB_RANGE_M] == pytest.approx(0.05)


def test_range_noise_stays_within_its_amplitude():
    cfg = WorldConfig(rnb_max_range_m=0.3, rnb_range_noise_m=0.01)
    noise = W.quiet_noise(1, 1)
    noise[0, 0, W.NZ_RNB_RANGE] = 0.0
    low = sensed(cfg, [(2.5 - R - 0.1, 1.0, 0.0)], noise)[0, W.S_RNB_RANGE_M]
    noise[0, 0, W.NZ_RNB_RANGE] = 0.999999
    high = sensed(cfg, [(2.5 - R - 0.1, 1.0, 0.0)], noise)[0, W.S_RNB_RANGE_M]
    assert low == pytest.approx(0.09) and high == pytest.approx(0.11, abs=1e-6)


# ---- camera and landmarks -----------------------------------------------------------------------
def test_six_landmarks_sit_at_a_quarter_half_and_three_quarters_of_each_long_wall():
    lms = WorldConfig(arena_width_m=2.5, arena_height_m=5.0).landmark_list()
    assert [(lm.x_m, lm.y_m) for lm in lms] == [
        (0.0, 1.25), (0.0, 2.5), (0.0, 3.75), (2.5, 1.25), (2.5, 2.5), (2.5, 3.75)]
    assert [lm.normal_rad for lm in lms] == [0.0] * 3 + [math.pi] * 3
    assert [lm.aruco_id for lm in lms] == list(range(6))
    wide = WorldConfig(arena_width_m=4.0, arena_height_m=2.0).landmark_list()
    assert [(lm.x_m, lm.y_m) for lm in wide][:3] == [(1.0, 0.0), (2.0, 0.0), (3.0, 0.0)]
    assert wide[3].normal_rad == pytest.approx(-math.pi / 2)


def test_a_landmark_ahead_within_range_gives_index_id_distance_bearing_and_normal():
    cfg = WorldConfig(landmark_ids=(10, 11, 12, 13, 14, 15))
    # facing the x = 2.5 wall, 0.25 m from landmark 4 at (2.5, 2.5), slightly left of it
    rec = sensed(cfg, [(2.25, 2.45, 0.0)])[0]
    assert rec[W.S_LM_INDEX] == 4 and rec[W.S_LM_ARUCO_ID] == 14
    assert rec[W.S_LM_DIST_M] == pytest.approx(math.hypot(0.25, 0.05))
    assert rec[W.S_LM_BEARING_RAD] == pytest.approx(math.atan2(0.05, 0.25))
    # the marker's normal points back at the robot: bearing pi (folded to -pi)
    assert abs(rec[W.S_LM_NORMAL_RAD]) == pytest.approx(math.pi)


def test_landmarks_behind_outside_the_field_of_view_or_too_far_are_not_seen():
    cfg = WorldConfig(camera_fov_rad=math.radians(62.2))  # a real robot's Pi camera v2
    assert sensed(cfg, [(2.25, 2.5, math.pi)])[0, W.S_LM_INDEX] == -1        # behind
    assert sensed(cfg, [(2.25, 2.5, math.radians(40))])[0, W.S_LM_INDEX] == -1  # fov 62 deg
    assert sensed(cfg, [(2.25, 2.5, math.radians(25))])[0, W.S_LM_INDEX] == 4
    assert sensed(cfg, [(2.15, 2.5, 0.0)])[0, W.S_LM_INDEX] == -1          # 0.35 m > 0.3 m
    assert sensed(WorldConfig(camera_range_m=0.5), [(2.15, 2.5, 0.0)])[0, W.S_LM_INDEX] == 4


def test_the_thesis_simulation_sees_a_landmark_in_range_in_any_direction():
    # the reference simulator's detection is a distance test: a marker behind the robot counts
    assert sensed(WorldConfig(), [(2.25, 2.5, math.pi)])[0, W.S_LM_INDEX] == 4
    assert sensed(WorldConfig(), [(2.25, 2.5, math.radians(40))])[0, W.S_LM_INDEX] == 4
    assert sensed(WorldConfig(), [(2.15, 2.5, math.pi)])[0, W.S_LM_INDEX] == -1  # 0.35 m > 0.3 m


def test_a_marker_seen_too_obliquely_is_not_detected():
    cfg = WorldConfig(camera_max_incidence_rad=math.radians(45), camera_fov_rad=math.pi)
    # 0.2 m from the wall, 0.25 m along it: 51 deg off the marker's normal
    rec = sensed(cfg, [(2.3, 2.25, 0.0)])[0]
    assert rec[W.S_LM_INDEX] == -1
    rec = sensed(cfg, [(2.3, 2.4, 0.0)])[0]  # 27 deg off normal
    assert rec[W.S_LM_INDEX] == 4


def test_the_nearest_of_several_visible_landmarks_is_reported():
    lms = (Landmark(2.5, 2.4, math.pi, 7), Landmark(2.5, 2.6, math.pi, 8))
    cfg = WorldConfig(landmarks=lms)
    rec = sensed(cfg, [(2.3, 2.55, 0.0)])[0]
    assert rec[W.S_LM_INDEX] == 1 and rec[W.S_LM_ARUCO_ID] == 8


def test_a_landmark_standing_inside_the_arena_is_seen_from_far_off_every_wall():
    # the camera skips its search for a robot far from every wall only as far as the landmarks
    # allow: this one stands 1.25 m inside, the robot 0.2 m from it and 1.05 m from any wall
    lms = (Landmark(0.0, 2.5, 0.0, 1), Landmark(1.25, 2.5, 0.0, 2))
    cfg = WorldConfig(landmarks=lms)
    rec = sensed(cfg, [(1.45, 2.5, math.pi)])[0]
    assert rec[W.S_LM_INDEX] == 1 and rec[W.S_LM_DIST_M] == pytest.approx(0.2)
    assert sensed(cfg, [(1.65, 2.5, math.pi)])[0, W.S_LM_INDEX] == -1  # 0.4 m: out of range


def test_camera_noise_is_bounded_by_its_amplitudes():
    cfg = WorldConfig(camera_distance_noise_m=0.02, camera_bearing_noise_rad=0.05)
    noise = W.quiet_noise(1, 1)
    noise[0, 0, [W.NZ_CAM_DIST, W.NZ_CAM_BEARING, W.NZ_CAM_NORMAL]] = 0.0
    rec = sensed(cfg, [(2.3, 2.5, 0.0)], noise)[0]
    assert rec[W.S_LM_DIST_M] == pytest.approx(0.18)
    assert rec[W.S_LM_BEARING_RAD] == pytest.approx(-0.05)
    assert rec[W.S_LM_NORMAL_RAD] == pytest.approx(math.pi - 0.05)


def test_config_errors_say_what_to_fix():
    with pytest.raises(ValueError, match="arena_width_m must be > 0"):
        WorldConfig(arena_width_m=0)
    with pytest.raises(ValueError, match="landmark_ids needs one ID per generated landmark"):
        WorldConfig(landmark_ids=(1, 2))
    assert not WorldConfig().has_noise and WorldConfig(track_slip=0.1).has_noise
