"""LBA as the reference simulator has it (R35), and meet-average's epsilon rule (R34).

github arash-sadeghi/RLA, MAIN_SIMULATOR_FILES/HEADER.py at 03d9b2e (H0) and b61e1d7 (H): one
vector per marker, learnt at a meeting on the cue (H0:656-696); a robot that sees a marker with a
vector heads straight for it and keeps going until a meeting or a wall (no arrival); 4 wall hits
in all forget the vector (H0:140, H0:484-494); the aimed heading is left unwrapped, so the wall
test never matches a negative one (H0:668-672, H0:463-466); two robots that average their tables
both keep the smaller epsilon (H0:606-621).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from kobot.controller.behaviours import layout as L
from kobot.controller.behaviours.dispatch import algo_code, behaviour_step
from kobot.controller.behaviours.epsilon import epsilon_for, keep_smaller_epsilon
from kobot.controller.behaviours.params import BehaviourParams
from kobot.controller.behaviours.state import new_command, new_observation, new_state
from kobot.sim.engine import SimSetup, simulate
from kobot.sim.exchange import share_at_meetings
from kobot.sim.profiles import load_profile
from kobot.world import engine as W

DT_S = 0.512
LBA = algo_code("lba")
ARENA = (2.85, 5.65)


def reference(**changes):
    return load_profile("rla-reference").behaviour_params(*ARENA, 6, changes)


def observe(t_s, x=0.0, y=0.0, theta=0.0, floor=0.0, landmark=None, robot=None, wall_hit=False):
    """The robot at odometry (x, y, theta); landmark = (index, x, y): a marker at that odometric
    position, its normal along +x; robot = (sector, id): a robot met 0.05 m away."""
    obs = new_observation()
    obs[L.OBS_T_S] = t_s
    obs[L.OBS_DT_S] = DT_S
    obs[L.OBS_FLOOR] = floor
    obs[L.OBS_ODO_X_M], obs[L.OBS_ODO_Y_M], obs[L.OBS_ODO_THETA_RAD] = x, y, theta
    if landmark is not None:
        k, lx, ly = landmark
        bearing = math.atan2(ly - y, lx - x) - theta
        obs[L.OBS_LM_INDEX] = k
        obs[L.OBS_LM_DIST_M] = math.hypot(lx - x, ly - y)
        obs[L.OBS_LM_BEARING_RAD] = bearing
        obs[L.OBS_LM_NORMAL_RAD] = -theta  # on a wall x = const, facing +x
    if robot is not None:
        sector, rid = robot
        obs[L.OBS_RNB_RANGE_M + sector] = 0.05
        obs[L.OBS_RNB_CLASS + sector] = L.RNB_CLASS_ROBOT
        obs[L.OBS_RNB_ID + sector] = rid
    obs[L.OBS_WALL_HIT] = 1.0 if wall_hit else 0.0
    return obs


def run(state, params, obs, angle=0.5):
    cmd = new_command()
    rand = np.zeros(L.RAND_PER_STEP)
    rand[L.RAND_DECIDE], rand[L.RAND_ANGLE] = 0.99, angle
    behaviour_step(LBA, state, np.zeros((1, 1)), params, obs, rand, cmd)
    return cmd


MARKER = (1, 0.0, 1.0)  # landmark 1 at odometric (0, 1)


def free(state):
    """The wait and the turn-away are over: walking, and robots are met again."""
    state[L.STATE_MODE] = L.MODE_WALK
    state[L.STATE_IGNORE_ROBOTS_UNTIL_S] = -math.inf


def learnt(params):
    """A robot that saw landmark 1 and then met a robot on the cue at odometric (1.5, 3)."""
    state = new_state()
    run(state, params, observe(10.0, x=0.2, y=1.1, landmark=MARKER))
    run(state, params, observe(60.0, x=1.5, y=3.0, floor=200.0, robot=(0, 4)))
    return state


def test_a_robot_that_saw_a_marker_without_a_vector_learns_one_where_it_meets_a_robot_on_the_cue():
    params = reference().to_record()
    state = new_state()
    run(state, params, observe(10.0, x=0.2, y=1.1, landmark=MARKER))
    assert state[L.STATE_LBA_WANTS_VECTOR] == 1.0 and state[L.STATE_LBA_KNOWN + 1] == 0.0
    run(state, params, observe(40.0, x=1.0, y=2.0, floor=0.0, robot=(0, 4)))  # off the cue
    assert state[L.STATE_LBA_KNOWN + 1] == 0.0
    run(state, params, observe(60.0, x=1.5, y=3.0, floor=200.0, robot=(0, 4)))
    assert state[L.STATE_LBA_KNOWN + 1] == 1.0 and state[L.STATE_LBA_WANTS_VECTOR] == 0.0
    assert int(state[L.STATE_MODE]) == L.MODE_WAIT  # and it waits there, as BEECLUST does


def test_seeing_the_marker_again_sends_the_robot_straight_through_the_spot_and_the_cue():
    p = reference()
    params = p.to_record()
    state = learnt(params)
    free(state)
    cmd = run(state, params, observe(300.0, x=0.3, y=0.8, theta=0.0, landmark=MARKER))
    assert int(state[L.STATE_MODE]) == L.MODE_GOTO
    assert (state[L.STATE_TARGET_X_M], state[L.STATE_TARGET_Y_M]) == pytest.approx((1.5, 3.0))
    assert cmd[L.CMD_OMEGA_RAD_S] * DT_S == pytest.approx(math.atan2(3.0 - 0.8, 1.5 - 0.3))
    assert cmd[L.CMD_AIMED] == 1.0
    # on the spot and on the cue, with nobody there: straight on (there is no arrival)
    cmd = run(state, params, observe(340.0, x=1.5, y=3.0, floor=220.0))
    assert (cmd[L.CMD_V_M_S], cmd[L.CMD_OMEGA_RAD_S]) == (p.u_max_m_s, 0.0)
    assert int(state[L.STATE_MODE]) == L.MODE_GOTO and cmd[L.CMD_AIMED] == 1.0
    # a robot met on the cue ends the return: the robot waits
    run(state, params, observe(341.0, x=1.52, y=3.02, floor=220.0, robot=(2, 6)))
    assert int(state[L.STATE_MODE]) == L.MODE_WAIT


def test_four_wall_hits_on_returns_forget_the_vector_and_the_count_is_never_reset():
    params = reference().to_record()
    state = learnt(params)
    t = 300.0
    for hit in range(1, 5):
        free(state)
        run(state, params, observe(t, x=0.3, y=0.8, landmark=MARKER))
        assert int(state[L.STATE_MODE]) == L.MODE_GOTO
        cmd = run(state, params, observe(t + 30.0, x=2.7, y=5.0, wall_hit=True))
        assert int(state[L.STATE_MODE]) == L.MODE_WALK and cmd[L.CMD_AIMED] == 0.0
        assert state[L.STATE_LBA_HITS + 1] == hit
        t += 100.0
    assert state[L.STATE_LBA_KNOWN + 1] == 0.0  # forgotten: the marker wants a vector again
    free(state)
    run(state, params, observe(t, x=0.3, y=0.8, landmark=MARKER))
    assert int(state[L.STATE_MODE]) == L.MODE_WALK and state[L.STATE_LBA_WANTS_VECTOR] == 1.0
    run(state, params, observe(t + 60.0, x=1.5, y=3.0, floor=200.0, robot=(0, 5)))
    assert state[L.STATE_LBA_KNOWN + 1] == 1.0
    free(state)
    run(state, params, observe(t + 300.0, x=0.3, y=0.8, landmark=MARKER))
    run(state, params, observe(t + 330.0, x=2.7, y=5.0, wall_hit=True))
    assert state[L.STATE_LBA_KNOWN + 1] == 0.0  # relearnt, and forgotten at the next hit


def test_a_wall_hit_while_walking_counts_nothing():
    params = reference().to_record()
    state = learnt(params)
    free(state)
    run(state, params, observe(300.0, x=2.7, y=5.0, wall_hit=True))
    assert state[L.STATE_LBA_HITS + 1] == 0.0 and state[L.STATE_LBA_KNOWN + 1] == 1.0


def test_the_thesis_profiles_keep_the_one_memory_learnt_at_cue_entry():
    for name in ("thesis", "session1"):
        b = load_profile(name).behaviour_params(*ARENA, 6)
        w = load_profile(name).world_config(*ARENA, 1.0)
        assert not (b.lba_vector_per_landmark or b.lba_drive_straight or b.lba_forget_after_hits)
        assert not w.unwrapped_aim_headings
    for name in ("rla-reference", "thesis-code", "thesis-cases"):
        b = load_profile(name).behaviour_params(*ARENA, 6)
        w = load_profile(name).world_config(*ARENA, 1.0)
        assert b.lba_vector_per_landmark and b.lba_drive_straight and b.lba_forget_after_hits == 4
        assert w.unwrapped_aim_headings


def test_with_unwrapped_aim_headings_a_robot_aimed_towards_x0_is_never_turned_from_the_wall():
    cfg = load_profile("rla-reference").world_config(*ARENA, 1.0)
    p = cfg.pack()
    for aimed, theta, reflected in ((1.0, math.pi, False), (0.0, math.pi, True),
                                    (1.0, 0.0, True)):
        x = 0.1 if theta == math.pi else ARENA[0] - 0.1  # near the wall it heads at
        world = W.new_world(1, 1)
        W.set_poses(world, cfg, [[x]], [[2.0]], [[theta]])
        st = W.new_sense(1, 1, W.S_SIZE_MECH)[0]
        st[0, W.S_AIMED] = aimed
        W.step_trial(p, world[0], np.zeros(1), np.zeros(1), DT_S, np.full((1, cfg.noise_width), 0.5), st)
        assert (st[0, W.S_WALL_HIT] == 1.0) == reflected
        assert (abs(math.cos(world[0, W.W_THETA, 0]) - math.cos(theta)) > 1e-9) == reflected


def test_lba_under_the_reference_rules_runs_identically_compiled_and_interpreted():
    prof = load_profile("rla-reference")
    world = prof.world_config(*ARENA, 1.0)
    bp = prof.behaviour_params(*ARENA, world.n_landmarks)
    setup = SimSetup(algo="lba", world=world, behaviour=bp, n_robots=10, duration_s=1500.0)
    a = simulate(setup, 1, 3, engine="numba")
    b = simulate(setup, 1, 3, engine="python")
    assert np.array_equal(a.nas, b.nas) and np.array_equal(a.final_world, b.final_world)
    assert np.array_equal(a.run_state.state, b.run_state.state, equal_nan=True)
    assert a.run_state.state[0, :, L.STATE_LBA_KNOWN:L.STATE_LBA_KNOWN + 6].sum() > 0  # it learnt


# ------------------------------------------------------------------ meet-average's epsilon rule
def _two(params, n_a, n_b):
    a, b = new_state(), new_state()
    a[L.STATE_N_UPDATES], b[L.STATE_N_UPDATES] = n_a, n_b
    return a, b


def test_two_robots_that_average_their_tables_keep_the_smaller_epsilon_until_their_next_update():
    p = BehaviourParams(epsilon_schedule="cyclic", epsilon_period=100.0, epsilon_counts="updates")
    params = p.to_record()
    a, b = _two(params, 10, 40)  # eps 0.905 and 0.095
    eps_b = epsilon_for(params, b, 0)
    q = np.zeros((2, 1, 1))
    cmd = np.zeros((2, L.CMD_SIZE))
    cmd[:, L.CMD_SHARE] = 1.0
    cmd[0, L.CMD_PARTNER_ID], cmd[1, L.CMD_PARTNER_ID] = 1, 0
    st = np.stack([a, b])
    assert share_at_meetings(params, q, cmd, st) == 1
    a, b = st
    assert epsilon_for(params, a, 0) == epsilon_for(params, b, 0) == eps_b
    a[L.STATE_N_UPDATES] += 1  # the schedule overwrites it at the next update
    assert epsilon_for(params, a, 0) == pytest.approx(0.5 * (1 + math.cos(2 * math.pi * 11 / 100)))
    assert epsilon_for(params, b, 0) == eps_b


def test_with_a_decaying_epsilon_the_smaller_one_decays_on():
    p = BehaviourParams(epsilon_schedule="decay", epsilon_decay=0.9, epsilon_counts="updates")
    params = p.to_record()
    a, b = _two(params, 2, 5)
    keep_smaller_epsilon(params, a, b)
    assert epsilon_for(params, a, 0) == pytest.approx(0.9 ** 5)
    a[L.STATE_N_UPDATES] += 2
    assert epsilon_for(params, a, 0) == pytest.approx(0.9 ** 7)


def test_vdbe_epsilons_are_not_shared():
    params = BehaviourParams(epsilon_schedule="vdbe").to_record()
    a, b = _two(params, 0, 0)
    a[L.STATE_VDBE_EPS + 1] = 0.2
    keep_smaller_epsilon(params, a, b)
    assert epsilon_for(params, b, 1) == 1.0 and math.isnan(b[L.STATE_EPS_SHARED])


def test_srla_averaging_at_meetings_runs_identically_compiled_and_interpreted():
    prof = load_profile("rla-reference")
    world = prof.world_config(*ARENA, 1.0)
    bp = prof.behaviour_params(*ARENA, world.n_landmarks)
    assert bp.sharing_rule == "meet-average"
    setup = SimSetup(algo="srla", world=world, behaviour=bp, n_robots=10, duration_s=600.0)
    a = simulate(setup, 1, 5, engine="numba")
    b = simulate(setup, 1, 5, engine="python")
    assert a.merges[0] > 0 and np.array_equal(a.merges, b.merges)
    assert np.array_equal(a.nas, b.nas) and np.array_equal(a.final_world, b.final_world)
    assert np.array_equal(a.run_state.q, b.run_state.q, equal_nan=True)
    assert np.array_equal(a.run_state.state, b.run_state.state, equal_nan=True)
    assert not np.isnan(a.run_state.state[0, :, L.STATE_EPS_SHARED]).all()  # the rule acted
