"""The reference simulator's mechanics (github arash-sadeghi/RLA at b61e1d7), each a switch of
the world or the behaviour, off in the profiles that do not ask for them: statements about
what a robot does under them, checked on hand-made scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kobot.controller.behaviours import layout as L
from kobot.controller.behaviours.dispatch import algo_code, behaviour_step
from kobot.controller.behaviours.encounter import wait_time_s
from kobot.controller.behaviours.params import BehaviourParams
from kobot.controller.behaviours.qtable import average_q, update_q
from kobot.controller.behaviours.state import new_command, new_observation, new_state
from kobot.sim.engine import SimSetup, simulate
from kobot.sim.exchange import share_at_meetings, share_on_cue
from kobot.sim.profiles import load_profile
from kobot.world import engine as W
from kobot.world.config import WorldConfig

DT_S = 0.512
PX_M = 2 / 512  # the reference simulator's pixel


def world_of(cfg, poses):
    xs, ys, ths = zip(*poses)
    world = W.new_world(1, len(poses))
    W.set_poses(world, cfg, [list(xs)], [list(ys)], [list(ths)])
    return world


def step(cfg, world, v_m_s, omega_rad_s, noise=None):
    """One world step of trial 0 with every robot commanded (v, omega); returns the sense record."""
    p = cfg.pack()
    n = world.shape[2]
    vl = np.zeros(n)
    vr = np.zeros(n)
    for i in range(n):
        vl[i], vr[i] = W.tracks_from_unicycle(p, v_m_s[i], omega_rad_s[i])
    st = W.new_sense(1, n, W.S_SIZE_MECH)[0]
    nz = np.full((n, cfg.noise_width), 0.5) if noise is None else noise
    W.step_trial(p, world[0], vl, vr, DT_S, nz, st)
    return st


def reference_params(**changes):
    prof = load_profile("thesis-code")
    return prof.behaviour_params(2.5, 5.0, 6, changes)


def observe(t_s=10.0, floor=0.0, theta=0.0, sectors=None, blocked=False, wall_hit=False):
    obs = new_observation()
    obs[L.OBS_T_S] = t_s
    obs[L.OBS_DT_S] = DT_S
    obs[L.OBS_FLOOR] = floor
    obs[L.OBS_ODO_THETA_RAD] = theta
    for k, (range_m, robot_id) in (sectors or {}).items():
        obs[L.OBS_RNB_RANGE_M + k] = range_m
        obs[L.OBS_RNB_CLASS + k] = L.RNB_CLASS_ROBOT
        obs[L.OBS_RNB_ID + k] = robot_id
    obs[L.OBS_BLOCKED] = 1.0 if blocked else 0.0
    obs[L.OBS_WALL_HIT] = 1.0 if wall_hit else 0.0
    return obs


def draws(decide=0.99, pick=0.0, angle=0.0):
    rand = np.zeros(L.RAND_PER_STEP)
    rand[L.RAND_DECIDE], rand[L.RAND_PICK], rand[L.RAND_ANGLE] = decide, pick, angle
    return rand


# ------------------------------------------------------------------------------ world mechanics
def test_a_move_that_would_bring_two_robots_closer_than_42_px_is_not_made():
    cfg = WorldConfig(blocked_move_distance_m=42 * PX_M)
    # robot 0 drives at robot 1, which stands 0.19 m ahead: after 0.0547 m the gap would be 0.135 m
    world = world_of(cfg, [(1.0, 2.0, 0.0), (1.19, 2.0, 0.0)])
    st = step(cfg, world, [0.0546875, 0.0], [0.0, 0.0])
    assert world[0, W.W_X, 0] == 1.0 and st[0, W.S_BLOCKED] == 1.0
    assert st[1, W.S_BLOCKED] == 0.0  # standing still is never blocked
    # the same move with room to spare is made
    world = world_of(cfg, [(1.0, 2.0, 0.0), (1.30, 2.0, 0.0)])
    st = step(cfg, world, [0.0546875, 0.0], [0.0, 0.0])
    assert world[0, W.W_X, 0] == pytest.approx(1.0 + 0.0546875 * DT_S) and st[0, W.S_BLOCKED] == 0.0


def test_robots_move_in_index_order_so_the_first_one_to_move_takes_the_gap():
    cfg = WorldConfig(blocked_move_distance_m=42 * PX_M)
    stride = 0.0546875 * DT_S  # 0.028 m a step
    # head-on, 0.25 m apart: both moves leave more than 0.164 m (0.222 m, then 0.194 m)
    world = world_of(cfg, [(1.0, 2.0, 0.0), (1.25, 2.0, math.pi)])
    st = step(cfg, world, [0.0546875, 0.0546875], [0.0, 0.0])
    assert st[0, W.S_BLOCKED] == 0.0 and st[1, W.S_BLOCKED] == 0.0
    # from 0.194 m robot 0 moves first (0.166 m left), and then robot 1 may not (0.138 m)
    st = step(cfg, world, [0.0546875, 0.0546875], [0.0, 0.0])
    assert st[0, W.S_BLOCKED] == 0.0 and st[1, W.S_BLOCKED] == 1.0
    assert world[0, W.W_X, 0] == pytest.approx(1.0 + 2 * stride)
    assert world[0, W.W_X, 1] == pytest.approx(1.25 - stride)


def test_with_instant_turns_a_robot_turns_and_moves_along_its_new_heading_in_one_step():
    cfg = WorldConfig(instant_turns=True)
    world = world_of(cfg, [(1.0, 2.0, 0.0)])
    step(cfg, world, [0.1], [(math.pi / 2) / DT_S])
    assert world[0, W.W_THETA, 0] == pytest.approx(math.pi / 2)
    assert world[0, W.W_X, 0] == pytest.approx(1.0, abs=1e-12)
    assert world[0, W.W_Y, 0] == pytest.approx(2.0 + 0.1 * DT_S)
    # without them the move follows the old heading (Euler), as before
    cfg = WorldConfig()
    world = world_of(cfg, [(1.0, 2.0, 0.0)])
    step(cfg, world, [0.1], [(math.pi / 2) / DT_S])
    assert world[0, W.W_X, 0] == pytest.approx(1.0 + 0.1 * DT_S)


@pytest.mark.parametrize("pose, away", [
    ((2.4, 2.0, 0.3), (math.pi / 2, 3 * math.pi / 2)),  # at x = w heading +x: leaves towards -x
    ((0.05 + 0.06, 2.0, math.pi), (-math.pi / 2, math.pi / 2)),  # at x = 0
    ((1.0, 4.9, 1.2), (math.pi, 2 * math.pi)),  # at y = h
    ((1.0, 0.1, -1.0), (0.0, math.pi)),  # at y = 0
])
def test_a_robot_heading_at_a_wall_within_30_px_is_given_a_random_heading_away_from_it(pose, away):
    cfg = WorldConfig(wall_reflect_distance_m=30 * PX_M)
    headings = []
    for u in (0.05, 0.5, 0.95):
        world = world_of(cfg, [pose])
        noise = np.full((1, cfg.noise_width), 0.5)
        noise[0, W.NZ_REFLECT] = u
        st = step(cfg, world, [0.0], [0.0], noise)
        assert st[0, W.S_WALL_HIT] == 1.0
        th = world[0, W.W_THETA, 0]
        normal = 0.5 * (away[0] + away[1])  # the wall's inward normal
        off = math.remainder(th - normal, 2 * math.pi)
        assert abs(off) < math.pi / 2
        headings.append(th)
    assert len(set(headings)) == 3  # the draw decides where in the half-plane


def test_a_robot_heading_away_from_a_near_wall_or_far_from_every_wall_keeps_its_heading():
    cfg = WorldConfig(wall_reflect_distance_m=30 * PX_M)
    for pose in ((2.4, 2.0, 3.0), (1.25, 2.5, 0.0)):
        world = world_of(cfg, [pose])
        st = step(cfg, world, [0.0], [0.0])
        assert st[0, W.S_WALL_HIT] == 0.0 and world[0, W.W_THETA, 0] == pose[2]


def test_grid_initial_poses_sit_on_an_84_px_grid_with_ten_headings():
    cfg = WorldConfig(start_grid_spacing_m=84 * PX_M, start_grid_headings=10)
    world = W.new_world(50, 10)
    W.place_robots(world, cfg, seed=3)
    xs, ys = world[:, W.W_X] / (84 * PX_M), world[:, W.W_Y] / (84 * PX_M)
    assert np.allclose(xs, np.round(xs)) and np.allclose(ys, np.round(ys))
    assert xs.min() >= 1 - 1e-9 and xs.max() * 84 * PX_M < 2.5 - 84 * PX_M
    cells = xs * 100 + ys
    assert all(len(set(np.round(c, 6))) == 10 for c in cells)  # without replacement
    # headings rho in linspace(0, 360, 10) from the long side: theta = 90 deg - rho
    rho = (90.0 - np.degrees(world[:, W.W_THETA])) % 360.0
    assert set(np.round(rho, 6).ravel()) <= set(np.round(np.linspace(0, 360, 10) % 360, 6))


def test_the_cue_centre_at_three_quarters_of_the_long_side():
    cfg = WorldConfig(arena_width_m=2.5, arena_height_m=5.0, cue_centre_long_fraction=0.75)
    assert cfg.cue_centre_m == (1.25, 3.75)
    wide = WorldConfig(arena_width_m=5.0, arena_height_m=2.5, cue_centre_long_fraction=0.75)
    assert wide.cue_centre_m == (3.75, 1.25)


# -------------------------------------------------------------------------- behaviour mechanics
def test_a_robot_blocked_on_the_cue_waits_as_after_a_meeting_and_off_the_cue_leaves_at_once():
    p = reference_params()
    params = p.to_record()
    state, cmd, q = new_state(), new_command(), np.zeros((1, 1))
    behaviour_step(algo_code("beeclust"), state, q, params, observe(floor=200.0, blocked=True),
                   draws(), cmd)
    assert int(state[L.STATE_MODE]) == L.MODE_WAIT and cmd[L.CMD_V_M_S] == 0.0
    assert state[L.STATE_WAIT_UNTIL_S] == pytest.approx(10.0 + wait_time_s(200.0, params))
    assert wait_time_s(200.0, params) == pytest.approx(120 * 200**2 / (200**2 + 5000))
    # off the cue there is nothing to wait for: it moves on in the same step
    state, cmd = new_state(), new_command()
    behaviour_step(algo_code("beeclust"), state, q, params, observe(floor=0.0, blocked=True),
                   draws(), cmd)
    assert int(state[L.STATE_MODE]) == L.MODE_WALK and cmd[L.CMD_V_M_S] == p.u_max_m_s
    # and without the rule a blocked robot does not wait
    params = reference_params(wait_when_blocked=0.0).to_record()
    state, cmd = new_state(), new_command()
    behaviour_step(algo_code("beeclust"), state, q, params, observe(floor=200.0, blocked=True),
                   draws(), cmd)
    assert int(state[L.STATE_MODE]) == L.MODE_WALK


def test_after_a_wait_a_robot_turns_away_from_the_robot_in_range_with_the_highest_id():
    params = reference_params().to_record()
    state, cmd, q = new_state(), new_command(), np.zeros((1, 1))
    state[L.STATE_MODE] = L.MODE_WAIT
    state[L.STATE_WAIT_UNTIL_S] = 5.0
    state[L.STATE_PARTNER_ID] = 3.0
    state[L.STATE_TURN_TARGET_RAD] = 0.0
    # robots 2 (front) and 4 (left) in range when the wait ends; angle draw 0.5: + 180 deg
    obs = observe(t_s=10.0, floor=100.0, theta=0.0, sectors={0: (0.02, 2), 2: (0.03, 4)})
    behaviour_step(algo_code("beeclust"), state, q, params, obs, draws(angle=0.5), cmd)
    # away from robot 4 at +90 deg: 90 + 180 = 270 deg, and on at once (instant turns)
    assert cmd[L.CMD_OMEGA_RAD_S] * DT_S == pytest.approx(-math.pi / 2)
    assert cmd[L.CMD_V_M_S] > 0 and int(state[L.STATE_MODE]) == L.MODE_WALK


def test_an_action_ends_with_r_minus_1_when_the_world_turns_the_robot_away_from_a_wall():
    p = reference_params()
    params = p.to_record()
    state, cmd = new_state(), new_command()
    q = p.new_q_table()
    state[L.STATE_MODE] = L.MODE_GOTO
    state[L.STATE_ACTION] = 5.0
    state[L.STATE_ACTION_ROW] = 2.0
    state[L.STATE_TARGET_X_M] = 3.0
    state[L.STATE_TARGET_Y_M] = 0.0
    state[L.STATE_ACTION_DEADLINE_S] = math.inf
    behaviour_step(algo_code("rla"), state, q, params, observe(wall_hit=True), draws(), cmd)
    assert q[2, 5] == pytest.approx(0.1 * -1.0) and int(state[L.STATE_MODE]) == L.MODE_WALK


def test_an_action_aimed_once_is_driven_straight_and_survives_a_forced_wait():
    p = reference_params()
    params = p.to_record()
    state, cmd = new_state(), new_command()
    q = p.new_q_table()
    state[L.STATE_MODE] = L.MODE_GOTO
    state[L.STATE_ACTION] = 5.0
    state[L.STATE_ACTION_ROW] = 2.0
    state[L.STATE_TARGET_X_M] = 1.0
    state[L.STATE_TARGET_Y_M] = 1.0  # off to the left: no re-aiming
    state[L.STATE_ACTION_DEADLINE_S] = math.inf
    behaviour_step(algo_code("rla"), state, q, params, observe(), draws(), cmd)
    assert (cmd[L.CMD_V_M_S], cmd[L.CMD_OMEGA_RAD_S]) == (p.u_max_m_s, 0.0)
    behaviour_step(algo_code("rla"), state, q, params, observe(t_s=11.0, floor=0.0, blocked=True),
                   draws(), cmd)
    assert int(state[L.STATE_MODE]) == L.MODE_GOTO and state[L.STATE_ACTION] == 5.0
    assert np.isnan(q[2, 5])  # no reward for being blocked


def test_vdbe_lowers_a_states_epsilon_by_its_value_difference():
    p = reference_params()
    params = p.to_record()
    state = new_state()
    q = p.new_q_table()
    update_q(q, 3, 7, 200.0, params, state)
    e = math.exp(-abs(20.0) / 50.0)
    f = (1 - e) / (1 + e)
    assert state[L.STATE_VDBE_EPS + 3] == pytest.approx(f / 44 + (1 - 1 / 44) * 1.0)
    assert state[L.STATE_VDBE_EPS + 2] == 1.0  # other states keep theirs


def test_on_the_cue_every_robot_takes_the_entrywise_max_of_all_tables_of_robots_on_the_cue():
    q = np.full((4, 2, 3), np.nan)
    q[0, 0, 0], q[1, 0, 0], q[2, 0, 0] = 5.0, 9.0, 100.0
    q[0, 1, 2] = -0.1  # the others' empty entry counts as 0, the simulator's table of zeros
    q[3, 1, 1] = 7.0
    cmd = np.zeros((4, L.CMD_SIZE))
    cmd[[0, 1, 3], L.CMD_SHARE] = 1.0  # robot 2 is off the cue
    assert share_on_cue(q, cmd) == 3
    for i in (0, 1, 3):
        assert q[i, 0, 0] == 9.0 and q[i, 1, 1] == 7.0 and not q[i, 1, 2] < 0
    assert q[2, 0, 0] == 100.0 and np.isnan(q[2, 1, 1])


def test_a_pair_that_meets_averages_its_tables_to_three_decimals():
    q = np.full((2, 1, 2), np.nan)
    q[0, 0, 0], q[1, 0, 0], q[0, 0, 1] = 1.0, 2.0001, 0.5
    cmd = np.zeros((2, L.CMD_SIZE))
    cmd[:, L.CMD_SHARE] = 1.0
    cmd[0, L.CMD_PARTNER_ID], cmd[1, L.CMD_PARTNER_ID] = 1, 0
    params = BehaviourParams().to_record()
    st = np.stack([new_state(), new_state()])
    assert share_at_meetings(params, q, cmd, st) == 1
    assert list(q[0, 0]) == list(q[1, 0]) == [1.5, 0.25]
    a, b = np.array([[np.nan]]), np.array([[np.nan]])
    average_q(a, b)
    assert np.isnan(a[0, 0])  # an entry neither visited stays empty


# ------------------------------------------------------------------------------------- profiles
def test_thesis_code_turns_every_mechanic_on_and_the_older_profiles_keep_them_off():
    prof = load_profile("thesis-code")
    w = prof.world_config(2.5, 5.0, 0.35)
    b = prof.behaviour_params(2.5, 5.0, 6)
    assert w.instant_turns and w.blocked_move_distance_m == 42 * PX_M
    assert w.wall_reflect_distance_m == 30 * PX_M and w.start_grid_spacing_m == 84 * PX_M
    assert w.cue_sigma == pytest.approx(2.5 / 8) and w.cue_centre_m == (1.25, 3.75)
    assert w.camera_range_m == 0.5 and b.epsilon_schedule == "vdbe" and b.vdbe_sigma == 50.0
    assert b.sharing_rule == "cue-max-all" and b.n_actions == 44
    cases = load_profile("thesis-cases").behaviour_params(2.5, 5.0, 6)
    assert (cases.epsilon_schedule, cases.epsilon_period, cases.epsilon_counts) == ("cyclic", 100.0, "updates")
    assert load_profile("thesis-cases").world_config(2.5, 5.0, 0.35).camera_range_m == 76 * PX_M
    for name in ("thesis", "session1"):
        p = load_profile(name)
        w = p.world_config(2.5, 5.0, 0.7)
        b = p.behaviour_params(2.5, 5.0, 6)
        assert not (w.instant_turns or w.blocked_move_distance_m or w.wall_reflect_distance_m
                    or w.start_grid_spacing_m or w.cue_centre_long_fraction)
        assert not (b.turn_and_move or b.wait_when_blocked or b.turn_away_in_range
                    or b.goto_aim_once or b.act_on_any_landmark)
        assert b.sharing_rule == "pair-max-at-wait" and b.epsilon_schedule != "vdbe"


@pytest.mark.parametrize("profile", ["thesis-code", "thesis-cases"])
def test_the_reference_mechanics_run_identically_compiled_and_interpreted(profile):
    prof = load_profile(profile)
    world = prof.world_config(1.4, 2.8, 0.3)
    bp = prof.behaviour_params(1.4, 2.8, world.n_landmarks)
    setup = SimSetup(algo="srla", world=world, behaviour=bp, n_robots=4, duration_s=400.0)
    a = simulate(setup, 2, 7, engine="numba")
    b = simulate(setup, 2, 7, engine="python")
    assert np.array_equal(a.nas, b.nas) and np.array_equal(a.final_world, b.final_world)
    assert np.array_equal(a.run_state.q, b.run_state.q, equal_nan=True)
    assert np.array_equal(a.merges, b.merges)


# --------------------------------------------------------------- per-pair meeting flags (R16)
def _meet_off_cue(params, partner_id=2):
    """A walking robot meets `partner_id` ahead of it off the cue at t = 10 s (turns, moves on)."""
    state, cmd, q = new_state(), new_command(), np.zeros((1, 1))
    behaviour_step(algo_code("beeclust"), state, q, params,
                   observe(t_s=10.0, sectors={0: (0.1, partner_id)}), draws(angle=0.5), cmd)
    assert int(state[L.STATE_MODE]) == L.MODE_WALK and cmd[L.CMD_V_M_S] > 0
    return state, q


def test_with_pair_flags_a_robot_that_just_turned_from_one_robot_meets_a_third_on_the_next_step():
    """The one-flag form (encounter_pair_flags_multi = 0); the simulator's multi-flag form, on in
    thesis-code, is tests/test_pair_flags_multi.py."""
    assert reference_params().encounter_pair_flags == 1.0  # on in thesis-code
    params = reference_params(encounter_pair_flags_multi=0.0).to_record()
    state, q = _meet_off_cue(params)
    cmd = new_command()
    # next step: the robot it met (2) is still ahead, a third one (5) to its left
    behaviour_step(algo_code("beeclust"), state, q, params,
                   observe(t_s=10.0 + DT_S, sectors={0: (0.05, 2), 2: (0.1, 5)}), draws(angle=0.5), cmd)
    # robot 5 is met (the nearer robot 2 is not): turned away from it, 90 + 180 deg
    assert cmd[L.CMD_OMEGA_RAD_S] * DT_S == pytest.approx(-math.pi / 2)
    assert state[L.STATE_PAIR_ID] == 5.0
    # robot 2 alone on that step is not met: the robot walks straight on
    state, q = _meet_off_cue(params)
    cmd = new_command()
    behaviour_step(algo_code("beeclust"), state, q, params,
                   observe(t_s=10.0 + DT_S, sectors={0: (0.05, 2)}), draws(angle=0.5), cmd)
    assert cmd[L.CMD_OMEGA_RAD_S] == 0.0 and state[L.STATE_PAIR_ID] == 2.0
    # and two steps after the meeting the flag is clear: robot 2 is met again
    behaviour_step(algo_code("beeclust"), state, q, params,
                   observe(t_s=10.0 + 2 * DT_S, sectors={0: (0.05, 2)}), draws(angle=0.5), cmd)
    assert abs(cmd[L.CMD_OMEGA_RAD_S] * DT_S) == pytest.approx(math.pi)


def test_without_pair_flags_a_robot_meets_nobody_on_the_step_after_a_meeting():
    params = reference_params(encounter_pair_flags=0.0).to_record()
    state, q = _meet_off_cue(params)
    cmd = new_command()
    behaviour_step(algo_code("beeclust"), state, q, params,
                   observe(t_s=10.0 + DT_S, sectors={0: (0.05, 2), 2: (0.1, 5)}), draws(angle=0.5), cmd)
    assert cmd[L.CMD_OMEGA_RAD_S] == 0.0 and int(state[L.STATE_MODE]) == L.MODE_WALK


@pytest.mark.parametrize("wait_steps, partner_met_next", [(236, False), (237, True)])
def test_a_pair_that_waited_together_meets_again_after_the_wait_when_it_ended_an_odd_number_of_steps_after_the_meeting(
        wait_steps, partner_met_next):
    """In the simulator a pair waiting together re-meets every second step, so whether its flag is
    set when the wait ends (and the partner is not met on the next step) is the wait's parity."""
    params = reference_params(encounter_pair_flags_multi=0.0).to_record()  # the one-flag form
    state, cmd, q = new_state(), new_command(), np.zeros((1, 1))
    t0 = 10.0
    behaviour_step(algo_code("beeclust"), state, q, params,
                   observe(t_s=t0, floor=200.0, sectors={0: (0.1, 3)}), draws(angle=0.5), cmd)
    assert int(state[L.STATE_MODE]) == L.MODE_WAIT and state[L.STATE_PARTNER_ID] == 3.0
    state[L.STATE_WAIT_UNTIL_S] = t0 + (wait_steps - 0.5) * DT_S  # this wait ends at step `wait_steps`
    t_end = t0 + wait_steps * DT_S
    behaviour_step(algo_code("beeclust"), state, q, params,
                   observe(t_s=t_end, floor=200.0, sectors={0: (0.1, 3)}), draws(angle=0.5), cmd)
    assert int(state[L.STATE_MODE]) == L.MODE_WALK and cmd[L.CMD_V_M_S] > 0
    behaviour_step(algo_code("beeclust"), state, q, params,
                   observe(t_s=t_end + DT_S, floor=200.0, sectors={4: (0.15, 3)}), draws(angle=0.5), cmd)
    assert (int(state[L.STATE_MODE]) == L.MODE_WAIT) == partner_met_next
