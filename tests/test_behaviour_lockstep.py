"""Lock-step: the interpreted behaviours (as on a Pi) and the numba-compiled ones (as in the batch
simulator) make identical decisions, bit for bit, on the same observations and random draws.

Two robots run closed-loop for thousands of steps on random but structured worlds: their
odometry integrates their own commands, the floor is bright around spots on a grid, landmarks,
obstacles and the other robot come and go at random, and an SRLA share exchanges the two
Q-tables with merge_q, exactly as the simulator does it. Every command, every mode, the final
states and the final Q-tables must be equal (NaN included) for every algorithm.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from kobot.controller.behaviours import algorithms as A
from kobot.controller.behaviours import layout as L
from kobot.controller.behaviours.dispatch import behaviour_step
from kobot.controller.behaviours.params import BehaviourParams
from kobot.controller.behaviours.qtable import merge_q
from kobot.controller.behaviours.state import new_command, new_observation, new_state
from kobot.controller.jit import HAVE_NUMBA, compile_njit

N_ROBOTS = 2
N_STEPS = 6000
CUE_SPACING_M = 1.2  # bright spots on a grid, so a wandering robot keeps finding one


def run_swarm(algo, states, qs, params, events, rand, dt_s, cmds_out, modes_out):
    """Closed-loop driver shared by both engines; events[i, r] holds that step's world noise."""
    n_steps = events.shape[0]
    n_robots = states.shape[0]
    poses = np.zeros((n_robots, 3))
    obs = new_observation()
    cmd = new_command()
    for i in range(n_steps):
        for r in range(n_robots):
            ev = events[i, r]
            obs[:] = ev
            obs[L.OBS_T_S] = i * dt_s
            obs[L.OBS_DT_S] = dt_s
            # distance to the nearest bright spot; no transcendental needed
            dx = poses[r, 0] - CUE_SPACING_M * math.floor(poses[r, 0] / CUE_SPACING_M + 0.5)
            dy = poses[r, 1] - CUE_SPACING_M * math.floor(poses[r, 1] / CUE_SPACING_M + 0.5)
            obs[L.OBS_FLOOR] = math.floor(max(0.0, 255.0 * (1.0 - (dx * dx + dy * dy) / 0.16)))
            obs[L.OBS_ODO_X_M] = poses[r, 0]
            obs[L.OBS_ODO_Y_M] = poses[r, 1]
            obs[L.OBS_ODO_THETA_RAD] = poses[r, 2]
            behaviour_step(algo, states[r], qs[r], params, obs, rand[i, r], cmd)
            if cmd[L.CMD_SHARE] == 1.0:
                other = (r + 1) % n_robots
                mine = qs[r].copy()
                merge_q(qs[r], qs[other])
                merge_q(qs[other], mine)
            theta = poses[r, 2] + cmd[L.CMD_OMEGA_RAD_S] * dt_s
            poses[r, 0] += cmd[L.CMD_V_M_S] * math.cos(theta) * dt_s
            poses[r, 1] += cmd[L.CMD_V_M_S] * math.sin(theta) * dt_s
            poses[r, 2] = theta
            cmds_out[i, r, :] = cmd
            modes_out[i, r] = states[r, L.STATE_MODE]


def world_events(seed, n_steps):
    """Random sightings: landmarks, obstacles and the other robot, each lasting a few steps."""
    rng = np.random.default_rng(seed)
    events = np.empty((n_steps, N_ROBOTS, L.OBS_SIZE))
    events[:] = new_observation()
    for r in range(N_ROBOTS):
        for start in np.flatnonzero(rng.random(n_steps) < 0.02):  # landmarks
            stop = start + rng.integers(1, 6)
            events[start:stop, r, L.OBS_LM_INDEX] = rng.integers(0, 7)  # 6 is not in the map
            events[start:stop, r, L.OBS_LM_DIST_M] = rng.uniform(0.05, 0.3)
            events[start:stop, r, L.OBS_LM_BEARING_RAD] = rng.uniform(-0.5, 0.5)
            events[start:stop, r, L.OBS_LM_NORMAL_RAD] = rng.uniform(-math.pi, math.pi)
        for start in np.flatnonzero(rng.random(n_steps) < 0.03):  # obstacles and robots
            stop = start + rng.integers(1, 4)
            k = rng.integers(0, L.N_RNB_SECTORS)
            robot = rng.random() < 0.4
            events[start:stop, r, L.OBS_RNB_RANGE_M + k] = rng.uniform(0.0, 0.35)
            events[start:stop, r, L.OBS_RNB_CLASS + k] = (
                L.RNB_CLASS_ROBOT if robot else L.RNB_CLASS_OBSTACLE
            )
            events[start:stop, r, L.OBS_RNB_ID + k] = (r + 1) % N_ROBOTS if robot else -1
    rand = rng.random((n_steps, N_ROBOTS, L.RAND_PER_STEP))
    return events, rand


SCENARIOS = {
    # thesis simulation: 44 actions in a 1.4 x 2.8 m arena, dt 0.512 s, decaying epsilon,
    # walking on after an action
    "simulation": (BehaviourParams.for_simulation(1.4, 2.8, epsilon_schedule="decay",
                                                  w_max_s=20.0, wait_on_arrival=0.0), 0.512),
    # real robot: 6 actions, 10 Hz, cyclic epsilon, a cue threshold, the listing wait formula,
    # the "no landmark" state and waiting where an action ends
    "robot": (BehaviourParams.for_robot(wait_formula="linear", w_max_s=20.0, epsilon_period=20.0,
                                        no_landmark_action_s=40.0, cue_threshold=30.0), 0.1),
}


def run(engine, algo, params, dt_s, events, rand):
    states = np.array([new_state() for _ in range(N_ROBOTS)])
    qs = np.array([params.new_q_table() for _ in range(N_ROBOTS)])
    cmds = np.zeros((events.shape[0], N_ROBOTS, L.CMD_SIZE))
    modes = np.zeros((events.shape[0], N_ROBOTS))
    engine(algo, states, qs, params.to_record(compiled=engine is not run_swarm), events, rand,
           dt_s, cmds, modes)
    return states, qs, cmds, modes


@pytest.fixture(scope="module")
def compiled():
    if not HAVE_NUMBA:
        pytest.skip("numba is not installed (a robot install): nothing to compare against")
    return compile_njit(run_swarm, cache=False)


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
@pytest.mark.parametrize("algo", range(len(A.ALGO_NAMES)), ids=A.ALGO_NAMES)
def test_interpreted_and_compiled_behaviours_decide_identically(compiled, algo, scenario):
    params, dt_s = SCENARIOS[scenario]
    events, rand = world_events(seed=100 * algo + len(scenario), n_steps=N_STEPS)
    s_py, q_py, c_py, m_py = run(run_swarm, algo, params, dt_s, events, rand)
    s_nb, q_nb, c_nb, m_nb = run(compiled, algo, params, dt_s, events, rand)

    first_diff = np.flatnonzero((c_py != c_nb).any(axis=(1, 2)))
    assert first_diff.size == 0, f"commands differ first at step {first_diff[:1]}"
    assert np.array_equal(m_py, m_nb)
    assert np.array_equal(s_py, s_nb, equal_nan=True)
    assert np.array_equal(q_py, q_nb, equal_nan=True)

    # The streams must have exercised the decisions, or equality would prove little.
    visited = set(np.unique(m_py).astype(int))
    assert {L.MODE_WALK, L.MODE_WAIT, L.MODE_TURN} <= visited
    assert s_py[:, L.STATE_N_WAITS].sum() > 5
    if algo != A.ALGO_BEECLUST:
        assert L.MODE_GOTO in visited
    if algo in (A.ALGO_RLA, A.ALGO_SRLA):
        assert s_py[:, L.STATE_N_UPDATES].sum() > 10
        values = q_py[np.isfinite(q_py)]
        assert (values < 0).any() and (values > 0).any()  # hits and rewarded arrivals
    if algo == A.ALGO_SRLA:
        assert c_py[:, :, L.CMD_SHARE].sum() > 5


def test_the_reference_lba_rules_decide_identically_interpreted_and_compiled(compiled):
    """LBA under rla-reference's switches (one vector per landmark, straight returns, the re-aim
    at every meeting, waiting or not: lba_aim_on_meeting), where the re-aim changes decisions."""
    from kobot.sim.profiles import load_profile

    algo = A.ALGO_NAMES.index("lba")
    params = load_profile("rla-reference").behaviour_params(1.4, 2.8, 4)
    events, rand = world_events(seed=7, n_steps=N_STEPS)
    s_py, _, c_py, m_py = run(run_swarm, algo, params, 0.512, events, rand)
    s_nb, _, c_nb, m_nb = run(compiled, algo, params, 0.512, events, rand)
    assert np.array_equal(c_py, c_nb) and np.array_equal(m_py, m_nb)
    assert np.array_equal(s_py, s_nb, equal_nan=True)
    off = replace(params, lba_aim_on_meeting=0.0)
    _, _, c_off, _ = run(run_swarm, algo, off, 0.512, events, rand)
    assert not np.array_equal(c_py, c_off)  # the scene does exercise the re-aim
