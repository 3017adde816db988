"""Decision rules of the swarm behaviours, one test per rule, on hand-made observations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kobot.controller.behaviours import layout as L
from kobot.controller.behaviours.avoidance import obstacle_force
from kobot.controller.behaviours.beeclust import step as beeclust_step
from kobot.controller.behaviours.dispatch import algo_code, behaviour_step
from kobot.controller.behaviours.encounter import wait_time_s
from kobot.controller.behaviours.epsilon import epsilon_at
from kobot.controller.behaviours.lba import step as lba_step
from kobot.controller.behaviours.params import BehaviourParams
from kobot.controller.behaviours.qtable import choose_action, merge_q
from kobot.controller.behaviours.rla import step as rla_step
from kobot.controller.behaviours.srla import step as srla_step
from kobot.controller.behaviours.state import new_command, new_observation, new_state

DT_S = 0.512


def observe(t_s=0.0, floor=0.0, pose=(0.0, 0.0, 0.0), landmark=None, sectors=None, dt_s=DT_S):
    """landmark = (index, dist_m, bearing_rad, normal_rad); sectors = {k: (range_m, class, id)}."""
    obs = new_observation()
    obs[L.OBS_T_S] = t_s
    obs[L.OBS_DT_S] = dt_s
    obs[L.OBS_FLOOR] = floor
    obs[L.OBS_ODO_X_M], obs[L.OBS_ODO_Y_M], obs[L.OBS_ODO_THETA_RAD] = pose
    if landmark is not None:
        index, dist, bearing, normal = landmark
        obs[L.OBS_LM_INDEX] = index
        obs[L.OBS_LM_DIST_M] = dist
        obs[L.OBS_LM_BEARING_RAD] = bearing
        obs[L.OBS_LM_NORMAL_RAD] = normal
    for k, (range_m, cls, robot_id) in (sectors or {}).items():
        obs[L.OBS_RNB_RANGE_M + k] = range_m
        obs[L.OBS_RNB_CLASS + k] = cls
        obs[L.OBS_RNB_ID + k] = robot_id
    return obs


def robot_at(k, range_m=0.05, robot_id=7):
    return {k: (range_m, L.RNB_CLASS_ROBOT, robot_id)}


def obstacle_at(k, range_m=0.05):
    return {k: (range_m, L.RNB_CLASS_OBSTACLE, -1)}


def draws(decide=0.99, pick=0.0, angle=0.0):
    """One step's uniforms; the default decides nothing random (no exploration, no random turn)."""
    rand = np.zeros(L.RAND_PER_STEP)
    rand[L.RAND_DECIDE] = decide
    rand[L.RAND_PICK] = pick
    rand[L.RAND_ANGLE] = angle
    return rand


class Robot:
    """One robot's behaviour arrays, stepped on hand-made observations."""

    def __init__(self, step, params=None, q=None):
        self.step_fn = step
        self.p = params or BehaviourParams.for_simulation(1.4, 2.8, walk_turn_rate_hz=0.0)
        self.params = self.p.to_record()
        self.state = new_state()
        self.q = self.p.new_q_table() if q is None else q
        self.cmd = new_command()

    def step(self, obs, rand=None):
        self.step_fn(self.state, self.q, self.params, obs, draws() if rand is None else rand,
                     self.cmd)
        return self.cmd

    @property
    def mode(self):
        return int(self.state[L.STATE_MODE])

    def target(self):
        return self.state[L.STATE_TARGET_X_M], self.state[L.STATE_TARGET_Y_M]


def wrap(angle):
    return (angle + math.pi) % (2 * math.pi) - math.pi


U_MAX = 0.12
CUE = 200.0  # a floor intensity well inside the cue


def lab_wait_s(intensity):
    return 90.0 * intensity**2 / (intensity**2 + 25000.0)


# --- driving and obstacle avoidance ----------------------------------------------------------


def test_a_robot_with_nothing_around_drives_straight_at_top_speed():
    cmd = Robot(beeclust_step).step(observe())
    assert cmd[L.CMD_V_M_S] == pytest.approx(U_MAX)
    assert cmd[L.CMD_OMEGA_RAD_S] == 0.0
    assert cmd[L.CMD_WAITING] == 0.0


def test_an_obstacle_dead_ahead_stops_the_robot_and_turns_it_round():
    cmd = Robot(beeclust_step).step(observe(sectors=obstacle_at(0, 0.03)))
    assert cmd[L.CMD_V_M_S] == 0.0
    assert abs(cmd[L.CMD_OMEGA_RAD_S]) == pytest.approx(0.8)


def test_an_obstacle_front_left_turns_the_robot_right():
    cmd = Robot(beeclust_step).step(observe(sectors=obstacle_at(1, 0.03)))
    assert cmd[L.CMD_OMEGA_RAD_S] < 0.0


def test_a_wall_on_the_right_bends_the_robot_left_without_stopping_it():
    cmd = Robot(beeclust_step).step(observe(sectors=obstacle_at(6, 0.1)))
    assert cmd[L.CMD_OMEGA_RAD_S] > 0.0
    assert 0.0 < cmd[L.CMD_V_M_S] < U_MAX


def force(obs, params):
    """The virtual force with the avoidance parameters of `params`."""
    return obstacle_force(obs, params.avoid_range_m, params.avoid_desired_m,
                          params.avoid_quadratic != 0.0)


def test_obstacles_beyond_the_avoidance_range_do_not_push():
    params = BehaviourParams(avoid_range_m=0.2).to_record()
    assert force(observe(sectors=obstacle_at(0, 0.25)), params) == (0.0, 0.0)
    fx, fy = force(observe(sectors=obstacle_at(0, 0.1)), params)
    assert fx < 0.0 and fy == pytest.approx(0.0)


def test_the_quadratic_force_of_one_obstacle_at_contact_is_minus_one_over_n():
    params = BehaviourParams().to_record()
    fx, _ = force(observe(sectors=obstacle_at(0, 0.0)), params)
    assert fx == pytest.approx(-1.0 / L.N_RNB_SECTORS)


def test_robots_are_not_avoided_by_the_virtual_force():
    params = BehaviourParams().to_record()
    assert force(observe(sectors=robot_at(0, 0.03)), params) == (0.0, 0.0)


def test_a_spontaneous_random_walk_turn_happens_at_its_rate():
    p = BehaviourParams(walk_turn_rate_hz=0.1)
    robot = Robot(beeclust_step, p)
    robot.step(observe(), draws(decide=0.06, angle=0.5))  # 0.06 > 0.1 Hz x 0.512 s: no turn
    assert robot.mode == L.MODE_WALK
    robot.step(observe(), draws(decide=0.04, angle=0.75))  # < 0.0512: turn by +pi/2
    assert robot.mode == L.MODE_TURN
    assert robot.state[L.STATE_TURN_TARGET_RAD] == pytest.approx(math.pi / 2)
    assert robot.cmd[L.CMD_V_M_S] == 0.0 and robot.cmd[L.CMD_OMEGA_RAD_S] > 0.0


# --- encounters (BEECLUST) ---------------------------------------------------------------------


def test_a_robot_on_the_cue_that_meets_a_robot_stops_and_waits_the_lab_wait_time():
    robot = Robot(beeclust_step)
    cmd = robot.step(observe(t_s=10.0, floor=CUE, sectors=robot_at(2, robot_id=3)))
    assert cmd[L.CMD_V_M_S] == 0.0 and cmd[L.CMD_OMEGA_RAD_S] == 0.0
    assert cmd[L.CMD_WAITING] == 1.0 and cmd[L.CMD_PARTNER_ID] == 3.0
    w = lab_wait_s(CUE)
    # still waiting just before the wait is over, even with the other robot gone
    cmd = robot.step(observe(t_s=10.0 + w - 0.01, floor=CUE))
    assert cmd[L.CMD_WAITING] == 1.0 and cmd[L.CMD_V_M_S] == 0.0
    cmd = robot.step(observe(t_s=10.0 + w + 0.01, floor=CUE))
    assert cmd[L.CMD_WAITING] == 0.0 and robot.mode == L.MODE_TURN


def test_a_robot_alone_on_the_cue_does_not_stop():
    robot = Robot(beeclust_step)
    cmd = robot.step(observe(floor=255.0, sectors=obstacle_at(4, 0.2)))
    assert cmd[L.CMD_WAITING] == 0.0 and cmd[L.CMD_V_M_S] > 0.0


def test_a_waiting_robot_does_not_start_a_second_wait_with_a_newcomer():
    robot = Robot(beeclust_step)
    robot.step(observe(floor=CUE, sectors=robot_at(0, robot_id=3)))
    cmd = robot.step(observe(t_s=1.0, floor=CUE, sectors=robot_at(4, robot_id=5)))
    assert cmd[L.CMD_PARTNER_ID] == 3.0 and robot.state[L.STATE_N_WAITS] == 1


def test_the_listing_wait_formula_waits_w_max_i_over_i_plus_ic():
    p = BehaviourParams(wait_formula="linear", wait_const=100.0)
    assert wait_time_s(150.0, p.to_record()) == pytest.approx(90.0 * 150.0 / 250.0)
    default_linear = BehaviourParams(wait_formula="linear").to_record()
    lab = BehaviourParams().to_record()
    # both defaults wait half of w_max at the same intensity, sqrt(25000)
    assert wait_time_s(math.sqrt(25000.0), default_linear) == pytest.approx(45.0)
    assert wait_time_s(math.sqrt(25000.0), lab) == pytest.approx(45.0)


def test_brighter_floor_means_a_longer_wait():
    params = BehaviourParams().to_record()
    assert wait_time_s(50.0, params) < wait_time_s(150.0, params) < wait_time_s(255.0, params) < 90


def test_after_waiting_the_robot_turns_away_by_the_other_robots_bearing_plus_the_random_angle():
    for u, extra in ((0.0, math.pi / 2), (0.5, math.pi), (1.0, 1.5 * math.pi)):
        robot = Robot(beeclust_step)
        robot.step(observe(floor=CUE, pose=(0.0, 0.0, 0.3), sectors=robot_at(2)), draws(angle=u))
        expected = 0.3 + 2 * math.pi * 2 / 8 + extra  # sector 2 is at +90 deg
        assert wrap(robot.state[L.STATE_TURN_TARGET_RAD] - expected) == pytest.approx(0.0)


def test_the_turn_away_ends_at_its_heading_and_the_robot_walks_on():
    robot = Robot(beeclust_step)
    robot.step(observe(floor=CUE, sectors=robot_at(0)), draws(angle=0.5))  # target heading pi
    w = lab_wait_s(CUE)
    theta, t = 0.0, w + 0.1
    for _ in range(100):
        cmd = robot.step(observe(t_s=t, floor=CUE, pose=(0.0, 0.0, theta)))
        if robot.mode == L.MODE_WALK:
            break
        assert cmd[L.CMD_V_M_S] == 0.0  # turns in place
        theta += cmd[L.CMD_OMEGA_RAD_S] * DT_S
        t += DT_S
    assert robot.mode == L.MODE_WALK
    assert abs(wrap(theta - math.pi)) <= 0.1
    cmd = robot.step(observe(t_s=t + DT_S, floor=CUE, pose=(0.0, 0.0, theta)))
    assert cmd[L.CMD_V_M_S] == pytest.approx(U_MAX)


def test_off_the_cue_a_met_robot_is_turned_away_from_without_waiting():
    robot = Robot(beeclust_step)
    cmd = robot.step(observe(floor=0.0, sectors=robot_at(0)), draws(angle=0.5))
    assert cmd[L.CMD_WAITING] == 0.0 and robot.mode == L.MODE_TURN
    assert robot.state[L.STATE_N_WAITS] == 0


def test_a_floor_at_the_cue_threshold_is_not_the_cue():
    p = BehaviourParams.for_robot()  # the lab's threshold, 50
    robot = Robot(beeclust_step, p)
    robot.step(observe(floor=50.0, sectors=robot_at(0)))
    assert robot.cmd[L.CMD_WAITING] == 0.0
    robot = Robot(beeclust_step, p)
    robot.step(observe(floor=51.0, sectors=robot_at(0)))
    assert robot.cmd[L.CMD_WAITING] == 1.0


def test_robots_that_just_parted_do_not_meet_again_within_the_cooldown():
    robot = Robot(beeclust_step)
    robot.step(observe(floor=0.0, sectors=robot_at(0)), draws(angle=0.0))  # turn to +pi/2
    robot.step(observe(t_s=1.0, floor=0.0, pose=(0.0, 0.0, math.pi / 2)))  # turn done
    assert robot.mode == L.MODE_WALK
    cmd = robot.step(observe(t_s=2.0, floor=CUE, pose=(0.0, 0.0, math.pi / 2),
                             sectors=robot_at(4)))
    assert cmd[L.CMD_WAITING] == 0.0 and cmd[L.CMD_V_M_S] > 0.0
    cmd = robot.step(observe(t_s=1.0 + 3.0, floor=CUE, pose=(0.0, 0.0, math.pi / 2),
                             sectors=robot_at(4)))
    assert cmd[L.CMD_WAITING] == 1.0


# --- RLA -----------------------------------------------------------------------------------------

# A landmark 0.2 m straight ahead whose normal points back at the robot (into the arena).
LANDMARK_AHEAD = (2, 0.2, 0.0, math.pi)


def rla_robot(step=rla_step, **overrides):
    values = {"walk_turn_rate_hz": 0.0, "cue_threshold": 0.0}
    values.update(overrides)
    p = BehaviourParams.for_robot(**values)
    return Robot(step, p)


def test_seeing_a_landmark_starts_an_action_towards_the_landmark_plus_the_action_vector():
    robot = rla_robot()
    # all entries unvisited: the pick draw chooses; 1/6 -> action 1 = (1 m, 90 deg)
    robot.step(observe(landmark=LANDMARK_AHEAD), draws(pick=1.5 / 6))
    assert robot.mode == L.MODE_GOTO and robot.state[L.STATE_ACTION] == 1
    x, y = robot.target()
    # 90 deg is straight along the normal: 1 m back past the robot
    assert (x, y) == (pytest.approx(0.2 - 1.0), pytest.approx(0.0, abs=1e-12))


def test_action_angles_are_measured_from_the_wall_clockwise_of_the_normal():
    robot = rla_robot()
    robot.step(observe(pose=(1.0, 2.0, math.pi / 2), landmark=LANDMARK_AHEAD),
               draws(pick=0.0))  # action 0 = (1 m, 36 deg)
    # robot heading +y: landmark at (1, 2.2), normal -y; 36 deg from the wall direction -x
    direction = -math.pi / 2 - math.pi / 2 + math.radians(36)
    x, y = robot.target()
    assert x == pytest.approx(1.0 + math.cos(direction))
    assert y == pytest.approx(2.2 + math.sin(direction))


def test_the_landmark_just_used_does_not_start_another_action():
    robot = rla_robot()
    robot.step(observe(landmark=LANDMARK_AHEAD))
    robot.state[L.STATE_MODE] = L.MODE_WALK  # as if the action had ended
    robot.step(observe(t_s=1.0, landmark=LANDMARK_AHEAD))
    assert robot.mode == L.MODE_WALK and robot.state[L.STATE_LM_CHANGES] == 1


def drive_to_target(robot, floor_at_target, pick=0.0, max_steps=400, sectors_at=None):
    """Start an action at LANDMARK_AHEAD and integrate the commands until it ends."""
    robot.step(observe(landmark=LANDMARK_AHEAD), draws(pick=pick))
    x, y, theta, t = 0.0, 0.0, 0.0, 0.0
    for i in range(max_steps):
        t += DT_S
        sectors = sectors_at(i) if sectors_at else None
        cmd = robot.step(observe(t_s=t, floor=floor_at_target(x, y), pose=(x, y, theta),
                                 sectors=sectors))
        if robot.mode != L.MODE_GOTO:
            return x, y
        theta += cmd[L.CMD_OMEGA_RAD_S] * DT_S
        x += cmd[L.CMD_V_M_S] * math.cos(theta) * DT_S
        y += cmd[L.CMD_V_M_S] * math.sin(theta) * DT_S
    raise AssertionError("the action never ended")


def test_the_robot_drives_to_its_target_and_arrival_on_the_cue_rewards_the_action_with_the_intensity():
    robot = rla_robot()
    tx = 0.2 - 1.0

    def floor(x, y):
        return 180.0 if abs(x - tx) < 0.1 and abs(y) < 0.1 else 0.0

    x, y = drive_to_target(robot, floor, pick=1.5 / 6)
    assert math.hypot(x - tx, y) <= 0.05
    assert robot.q[2, 1] == pytest.approx(0.1 * 180.0)
    assert np.isnan(np.delete(robot.q.ravel(), 2 * robot.q.shape[1] + 1)).all()


def test_an_obstacle_hit_on_the_way_rewards_minus_one():
    robot = rla_robot()
    # by step 15 the robot has turned round and drives towards its target
    drive_to_target(robot, lambda x, y: CUE, pick=1.5 / 6,
                    sectors_at=lambda i: obstacle_at(0, 0.04) if i == 15 else None)
    assert robot.q[2, 1] == pytest.approx(-0.1)


def test_walls_beside_or_behind_or_ahead_before_turning_to_the_target_are_no_hit():
    robot = rla_robot()

    def walls(i):
        if i < 3:
            return obstacle_at(0, 0.03)  # the wall the robot faced when it saw the marker
        if i < 20:  # then, passing things on its left and behind
            return {2: (0.03, L.RNB_CLASS_OBSTACLE, -1), 4: (0.03, L.RNB_CLASS_OBSTACLE, -1)}
        return None

    drive_to_target(robot, lambda x, y: CUE, pick=1.5 / 6, sectors_at=walls)
    assert robot.q[2, 1] == pytest.approx(0.1 * CUE)


def test_meeting_a_robot_on_the_way_ends_the_action_without_a_reward_and_waits_on_the_cue():
    robot = rla_robot()
    drive_to_target(robot, lambda x, y: CUE, pick=1.5 / 6,
                    sectors_at=lambda i: robot_at(0) if i == 5 else None)
    assert np.isnan(robot.q).all()
    assert robot.mode == L.MODE_WAIT and robot.state[L.STATE_ACTION] == -1


def test_an_action_that_never_arrives_is_given_up_without_a_reward():
    robot = rla_robot()
    robot.step(observe(landmark=LANDMARK_AHEAD))
    deadline = robot.state[L.STATE_ACTION_DEADLINE_S]
    robot.step(observe(t_s=deadline + 0.1, pose=(5.0, 5.0, 0.0)))  # odometry far off
    assert robot.mode == L.MODE_WALK and np.isnan(robot.q).all()


def test_a_second_reward_moves_the_entry_by_alpha():
    robot = rla_robot()
    robot.q[2, 1] = 100.0
    drive_to_target(robot, lambda x, y: 200.0, pick=1.5 / 6)
    assert robot.q[2, 1] == pytest.approx(0.9 * 100.0 + 0.1 * 200.0)


def test_the_first_update_can_take_the_reward_itself():
    robot = rla_robot(q_first_update="reward")
    drive_to_target(robot, lambda x, y: 200.0, pick=1.5 / 6)
    assert robot.q[2, 1] == pytest.approx(200.0)


def test_greedy_choice_takes_the_best_visited_entry_and_never_an_unvisited_one():
    q = np.full((1, 5), np.nan)
    q[0, 3] = -0.1  # the only visited entry, even though it was a failure
    assert choose_action(q, 0, 0.0, 0.5, 0.9) == 3
    q[0, 1] = 20.0
    assert choose_action(q, 0, 0.0, 0.5, 0.9) == 1


def test_equal_best_entries_are_chosen_between_by_the_pick_draw():
    q = np.array([[5.0, np.nan, 5.0, 1.0]])
    assert choose_action(q, 0, 0.0, 0.5, 0.2) == 0
    assert choose_action(q, 0, 0.0, 0.5, 0.7) == 2


def test_a_row_with_nothing_visited_picks_uniformly():
    q = np.full((1, 4), np.nan)
    assert [choose_action(q, 0, 0.0, 0.5, u) for u in (0.0, 0.3, 0.6, 0.99)] == [0, 1, 2, 3]


def test_with_probability_epsilon_the_robot_explores():
    q = np.array([[0.0, 50.0, 0.0, 0.0]])
    assert choose_action(q, 0, 0.3, 0.29, 0.0) == 0  # explore: the pick draw decides
    assert choose_action(q, 0, 0.3, 0.31, 0.0) == 1  # exploit


def test_the_epsilon_schedules():
    constant = BehaviourParams(epsilon_schedule="constant", epsilon=0.2).to_record()
    decay = BehaviourParams(epsilon_schedule="decay").to_record()
    cyclic = BehaviourParams(epsilon_schedule="cyclic").to_record()
    assert epsilon_at(constant, 0) == epsilon_at(constant, 500) == pytest.approx(0.2)
    assert epsilon_at(decay, 0) == 1.0 and epsilon_at(decay, 1000) == pytest.approx(0.999**1000)
    assert [epsilon_at(cyclic, nu) for nu in (0, 25, 50, 100)] == pytest.approx([1, 0.5, 0, 1])


def test_each_new_landmark_advances_the_cyclic_schedule():
    robot = rla_robot()
    robot.step(observe(landmark=LANDMARK_AHEAD))
    robot.state[L.STATE_MODE] = L.MODE_WALK
    robot.step(observe(t_s=1.0, landmark=(4, 0.2, 0.0, math.pi)))
    assert robot.state[L.STATE_LM_CHANGES] == 2
    assert robot.state[L.STATE_EPSILON] == pytest.approx(0.5 * (1 + math.cos(2 * math.pi / 100)))


def test_the_no_landmark_state_acts_from_the_robot_itself_after_walking_long_enough():
    robot = rla_robot(no_landmark_action_s=30.0)
    robot.step(observe(t_s=29.0))
    assert robot.mode == L.MODE_WALK
    robot.step(observe(t_s=31.0, pose=(1.0, 1.0, 0.0)), draws(pick=1.5 / 6))  # (1 m, 90 deg)
    assert robot.mode == L.MODE_GOTO
    assert robot.state[L.STATE_ACTION_ROW] == robot.q.shape[0] - 1
    assert robot.target() == (pytest.approx(2.0), pytest.approx(1.0))  # straight ahead


# --- SRLA ----------------------------------------------------------------------------------------


def test_srla_asks_for_a_q_table_exchange_once_when_a_wait_on_the_cue_starts():
    robot = rla_robot(srla_step)
    cmd = robot.step(observe(floor=CUE, sectors=robot_at(1, robot_id=4)))
    assert cmd[L.CMD_SHARE] == 1.0 and cmd[L.CMD_PARTNER_ID] == 4.0
    cmd = robot.step(observe(t_s=1.0, floor=CUE, sectors=robot_at(1, robot_id=4)))
    assert cmd[L.CMD_WAITING] == 1.0 and cmd[L.CMD_SHARE] == 0.0
    assert cmd[L.CMD_PARTNER_ID] == 4.0


def test_srla_does_not_share_when_meeting_a_robot_off_the_cue():
    robot = rla_robot(srla_step, cue_threshold=50.0)
    cmd = robot.step(observe(floor=20.0, sectors=robot_at(1, robot_id=4)))
    assert cmd[L.CMD_SHARE] == 0.0 and cmd[L.CMD_PARTNER_ID] == -1.0


def test_rla_never_asks_to_share():
    robot = rla_robot(rla_step)
    cmd = robot.step(observe(floor=CUE, sectors=robot_at(1, robot_id=4)))
    assert cmd[L.CMD_WAITING] == 1.0 and cmd[L.CMD_SHARE] == 0.0


def test_merge_keeps_the_higher_entry_and_leaves_unvisited_entries_empty():
    nan = np.nan
    mine = np.array([[1.0, nan, 5.0, nan], [-0.1, 3.0, nan, nan]])
    other = np.array([[2.0, 4.0, 1.0, nan], [-1.0, nan, nan, nan]])
    changed = merge_q(mine, other)
    expected = np.array([[2.0, 4.0, 5.0, nan], [-0.1, 3.0, nan, nan]])
    assert np.array_equal(mine, expected, equal_nan=True)
    assert changed == 2


def test_an_exchange_leaves_both_robots_with_the_same_table():
    rng = np.random.default_rng(5)
    a = np.where(rng.random((7, 44)) < 0.5, rng.uniform(-1, 255, (7, 44)), np.nan)
    b = np.where(rng.random((7, 44)) < 0.5, rng.uniform(-1, 255, (7, 44)), np.nan)
    a_before = a.copy()
    merge_q(a, b)
    merge_q(b, a_before)
    assert np.array_equal(a, b, equal_nan=True)
    assert np.array_equal(np.isnan(a), np.isnan(a_before) & np.isnan(b))


# --- LBA -----------------------------------------------------------------------------------------


def test_lba_remembers_the_cue_relative_to_the_last_landmark_and_returns_to_it():
    robot = Robot(lba_step, BehaviourParams(walk_turn_rate_hz=0.0))
    # landmark 1 at (0, 1) seen from the origin, normal pointing -y (into the arena)
    robot.step(observe(landmark=(1, 1.0, math.pi / 2, -math.pi / 2)))
    robot.step(observe(t_s=1.0, pose=(0.5, 0.2, 0.0)))  # walking, off the cue
    robot.step(observe(t_s=2.0, floor=CUE, pose=(0.8, -0.5, 0.0)))  # the cue is found here
    assert robot.state[L.STATE_LBA_LM] == 1
    # later, seen from elsewhere with another heading: the same landmark pose in odometry
    robot.step(observe(t_s=50.0, pose=(-1.0, 0.5, math.pi), landmark=(1, math.hypot(1.0, 0.5),
                                                                       math.atan2(0.5, 1.0) - math.pi,
                                                                       -math.pi / 2 - math.pi)))
    assert robot.mode == L.MODE_GOTO
    assert robot.target() == (pytest.approx(0.8), pytest.approx(-0.5))


def test_lba_ignores_other_landmarks():
    robot = Robot(lba_step, BehaviourParams(walk_turn_rate_hz=0.0))
    robot.step(observe(landmark=(1, 1.0, math.pi / 2, -math.pi / 2)))
    robot.step(observe(t_s=2.0, floor=CUE, pose=(0.8, -0.5, 0.0)))
    robot.step(observe(t_s=50.0, landmark=(3, 0.5, 0.0, math.pi)))
    assert robot.mode == L.MODE_WALK


def lba_return_reaching_the_cue(**overrides):
    robot = Robot(lba_step, BehaviourParams(walk_turn_rate_hz=0.0, **overrides))
    robot.step(observe(landmark=(1, 1.0, math.pi / 2, -math.pi / 2)))
    robot.step(observe(t_s=2.0, floor=CUE, pose=(0.8, -0.5, 0.0)))
    robot.step(observe(t_s=3.0, floor=0.0, pose=(0.8, -0.8, 0.0)))
    robot.step(observe(t_s=50.0, landmark=(1, 1.0, math.pi / 2, -math.pi / 2)))
    assert robot.mode == L.MODE_GOTO
    robot.step(observe(t_s=51.0, floor=CUE, pose=(0.3, 0.0, 0.0)))
    return robot


def test_an_lba_return_ends_where_it_enters_the_cue_and_the_robot_waits_there():
    robot = lba_return_reaching_the_cue()
    assert robot.mode == L.MODE_WAIT and robot.cmd[L.CMD_WAITING] == 1.0
    assert robot.state[L.STATE_WAIT_UNTIL_S] == pytest.approx(51.0 + lab_wait_s(CUE))


def test_without_wait_on_arrival_an_lba_return_ends_on_the_cue_and_walks_on():
    robot = lba_return_reaching_the_cue(wait_on_arrival=0.0)
    assert robot.mode == L.MODE_WALK and robot.cmd[L.CMD_V_M_S] > 0.0


# --- dispatcher ------------------------------------------------------------------------------


def test_the_dispatcher_runs_the_algorithm_named():
    for name, step in (("beeclust", beeclust_step), ("lba", lba_step), ("rla", rla_step),
                       ("srla", srla_step)):
        a, b = Robot(step), Robot(step)
        obs = observe(floor=CUE, sectors=robot_at(1, robot_id=2))
        a.step(obs)
        behaviour_step(algo_code(name), b.state, b.q, b.params, obs, draws(), b.cmd)
        assert np.array_equal(a.cmd, b.cmd) and np.array_equal(a.state, b.state, equal_nan=True)


def test_an_unknown_algorithm_name_says_which_exist():
    with pytest.raises(ValueError, match="beeclust, lba, rla, srla"):
        algo_code("pso")


# --- waiting where an action ends ------------------------------------------------------------


def test_an_action_ending_on_the_cue_waits_there_for_the_wait_time():
    robot = rla_robot()
    drive_to_target(robot, lambda x, y: CUE, pick=1.5 / 6)
    assert robot.mode == L.MODE_WAIT and robot.cmd[L.CMD_WAITING] == 1.0
    assert robot.cmd[L.CMD_PARTNER_ID] == -1.0 and robot.cmd[L.CMD_V_M_S] == 0.0
    assert robot.q[2, 1] == pytest.approx(0.1 * CUE)  # and the action is still rewarded


def test_without_wait_on_arrival_an_action_ending_on_the_cue_walks_on():
    robot = rla_robot(wait_on_arrival=0.0)
    drive_to_target(robot, lambda x, y: CUE, pick=1.5 / 6)
    assert robot.mode == L.MODE_WALK and robot.cmd[L.CMD_V_M_S] > 0.0


def test_a_robot_joining_one_that_waits_alone_becomes_its_partner_and_srla_shares():
    robot = rla_robot(srla_step)
    drive_to_target(robot, lambda x, y: CUE, pick=1.5 / 6)
    t = robot.state[L.STATE_WAIT_UNTIL_S] - 1.0
    cmd = robot.step(observe(t_s=t, floor=CUE, sectors=robot_at(5, robot_id=9)))
    assert cmd[L.CMD_WAITING] == 1.0 and cmd[L.CMD_PARTNER_ID] == 9.0
    assert cmd[L.CMD_SHARE] == 1.0
    cmd = robot.step(observe(t_s=t + 0.5, floor=CUE, sectors=robot_at(5, robot_id=9)))
    assert cmd[L.CMD_SHARE] == 0.0 and cmd[L.CMD_PARTNER_ID] == 9.0


def test_a_landmark_that_went_out_of_view_can_start_a_new_action():
    robot = rla_robot()
    robot.step(observe(landmark=LANDMARK_AHEAD))
    robot.state[L.STATE_MODE] = L.MODE_WALK  # as if the action had ended
    robot.step(observe(t_s=1.0))  # nothing in view: the "no landmark" state
    robot.step(observe(t_s=2.0, landmark=LANDMARK_AHEAD))
    assert robot.mode == L.MODE_GOTO


def test_with_forgetting_off_a_used_landmark_stays_used_after_it_went_out_of_view():
    robot = rla_robot(forget_landmark_out_of_view=0.0)
    robot.step(observe(landmark=LANDMARK_AHEAD))
    robot.state[L.STATE_MODE] = L.MODE_WALK
    robot.step(observe(t_s=1.0))
    robot.step(observe(t_s=2.0, landmark=LANDMARK_AHEAD))
    assert robot.mode == L.MODE_WALK
