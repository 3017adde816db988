"""R16's symmetric multi-flag form (behaviour `encounter_pair_flags_multi`, the reference
simulator's flagsR at b61e1d7: one flag per pair, HEADER.py:46, 277-293, 360-386): statements
about whom a robot counts as "just met", checked on hand-made scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_reference_mechanics import DT_S, draws, observe, reference_params

from kobot.controller.behaviours import layout as L
from kobot.controller.behaviours.dispatch import algo_code, behaviour_step
from kobot.controller.behaviours.state import new_command, new_state
from kobot.sim.engine import SimSetup, simulate
from kobot.sim.profiles import load_profile

BEECLUST = algo_code("beeclust")


def params_of(multi):
    return reference_params(encounter_pair_flags_multi=1.0 if multi else 0.0).to_record()


def flags_held(state, t_s):
    return sorted(int(state[L.STATE_FLAG_ID + j]) for j in range(L.N_PAIR_FLAGS)
                  if state[L.STATE_FLAG_ID + j] != L.NO_ROBOT and t_s < state[L.STATE_FLAG_UNTIL_S + j])


def turn_rad(cmd):
    return cmd[L.CMD_OMEGA_RAD_S] * DT_S


def meet_two_off_cue(params):
    """Off the cue at t = 10 s robot 2 (ahead, nearer) and robot 5 (to the left) come in range."""
    state, cmd, q = new_state(), new_command(), np.zeros((1, 1))
    behaviour_step(BEECLUST, state, q, params,
                   observe(t_s=10.0, sectors={0: (0.1, 2), 2: (0.15, 5)}), draws(angle=0.5), cmd)
    return state, cmd, q


def test_a_robot_met_by_two_at_once_turns_from_the_higher_id_and_flags_both():
    state, cmd, _ = meet_two_off_cue(params_of(True))
    # the turn the simulator applies last is the highest-index pair's: robot 5, to the left
    # (bearing 90 deg + the middle of U[90, 270] = 270 deg, i.e. -90 deg)
    assert turn_rad(cmd) == pytest.approx(-math.pi / 2)
    assert flags_held(state, 10.0 + DT_S) == [2, 5]


def test_with_both_flags_neither_is_met_on_the_next_step_but_a_third_robot_is():
    params = params_of(True)
    state, _, q = meet_two_off_cue(params)
    cmd = new_command()
    behaviour_step(BEECLUST, state, q, params,
                   observe(t_s=10.0 + DT_S, sectors={0: (0.05, 2), 2: (0.1, 5)}), draws(angle=0.5), cmd)
    assert cmd[L.CMD_OMEGA_RAD_S] == 0.0 and cmd[L.CMD_V_M_S] > 0  # walks straight on
    state, _, q = meet_two_off_cue(params)
    behaviour_step(BEECLUST, state, q, params,
                   observe(t_s=10.0 + DT_S, sectors={0: (0.05, 2), 2: (0.1, 5), 4: (0.12, 1)}),
                   draws(angle=0.5), cmd)
    assert turn_rad(cmd) == pytest.approx(0.0, abs=1e-12)  # from robot 1 behind: 180 + 180 deg
    assert 1 in flags_held(state, 10.0 + 2 * DT_S)
    # two steps after the meeting the flags are clear: both are met again
    state, _, q = meet_two_off_cue(params)
    behaviour_step(BEECLUST, state, q, params, observe(t_s=10.0 + DT_S), draws(angle=0.5), cmd)
    behaviour_step(BEECLUST, state, q, params,
                   observe(t_s=10.0 + 2 * DT_S, sectors={0: (0.05, 2), 2: (0.1, 5)}), draws(angle=0.5), cmd)
    assert turn_rad(cmd) == pytest.approx(-math.pi / 2)


def test_with_one_flag_the_robot_meets_the_other_of_two_again_on_the_next_step():
    """The form the engine had before: the flag is for the nearest robot met only."""
    params = params_of(False)
    state, _, q = meet_two_off_cue(params)
    cmd = new_command()
    behaviour_step(BEECLUST, state, q, params,
                   observe(t_s=10.0 + DT_S, sectors={0: (0.05, 2), 2: (0.1, 5)}), draws(angle=0.5), cmd)
    assert turn_rad(cmd) == pytest.approx(-math.pi / 2)  # robot 5 met again


def wait_with(params, partner, t0=10.0):
    state, cmd, q = new_state(), new_command(), np.zeros((1, 1))
    behaviour_step(BEECLUST, state, q, params,
                   observe(t_s=t0, floor=200.0, sectors={0: (0.1, partner)}), draws(angle=0.5), cmd)
    assert int(state[L.STATE_MODE]) == L.MODE_WAIT and state[L.STATE_PARTNER_ID] == partner
    return state, cmd, q


def test_a_waiting_robot_meets_a_newcomer_keeps_its_partner_and_flags_both():
    params = params_of(True)
    state, cmd, q = wait_with(params, 3)
    behaviour_step(BEECLUST, state, q, params,
                   observe(t_s=10.0 + DT_S, floor=200.0, sectors={0: (0.1, 3), 4: (0.12, 7)}),
                   draws(angle=0.5), cmd)
    assert int(state[L.STATE_MODE]) == L.MODE_WAIT and state[L.STATE_PARTNER_ID] == 3.0
    assert cmd[L.CMD_WAITING] == 1.0
    assert flags_held(state, 10.0 + 2 * DT_S) == [3, 7]


@pytest.mark.parametrize("newcomer_step, turns_from", [(2, 9), (3, 3)])
def test_leaving_a_wait_the_robot_turns_from_the_highest_id_in_range_whose_flag_is_clear(
        newcomer_step, turns_from):
    """Robot 3 met the robot at step 0 and robot 9 joined at `newcomer_step`; the wait ends at
    step 237. A pair in range re-meets every second step, so at 237 robot 3's flag is clear (237
    steps after the meeting) and robot 9's is clear when it came at an even step (the robot turns
    from it, the higher ID) and set when it came at an odd one (it met the robot now and has
    turned it; the robot then turns from robot 3, whose flag is clear)."""
    params = params_of(True)
    state, cmd, q = wait_with(params, 3)
    near = {0: (0.1, 3), 2: (0.12, 9)}  # robot 3 ahead, robot 9 to the left
    behaviour_step(BEECLUST, state, q, params,
                   observe(t_s=10.0 + newcomer_step * DT_S, floor=200.0, sectors=near), draws(angle=0.5), cmd)
    state[L.STATE_WAIT_UNTIL_S] = 10.0 + 236.5 * DT_S
    behaviour_step(BEECLUST, state, q, params,
                   observe(t_s=10.0 + 237 * DT_S, floor=200.0, sectors=near), draws(angle=0.5), cmd)
    assert int(state[L.STATE_MODE]) == L.MODE_WALK
    bearing = {3: 0.0, 9: math.pi / 2}[turns_from]
    assert math.remainder(turn_rad(cmd) - (bearing + math.pi), 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_a_flag_taken_while_waiting_is_released_after_the_turn_away():
    """Flags of robots met during a wait hold for the cooldown after the turn, then clear."""
    params = params_of(True)
    state, cmd, q = wait_with(params, 3)
    behaviour_step(BEECLUST, state, q, params,
                   observe(t_s=10.0 + DT_S, floor=200.0, sectors={0: (0.1, 3), 4: (0.12, 7)}),
                   draws(angle=0.5), cmd)
    state[L.STATE_WAIT_UNTIL_S] = 10.0 + 9.5 * DT_S
    behaviour_step(BEECLUST, state, q, params, observe(t_s=10.0 + 10 * DT_S, floor=200.0), draws(angle=0.5), cmd)
    assert int(state[L.STATE_MODE]) == L.MODE_WALK
    assert flags_held(state, 10.0 + 12 * DT_S) == []


@pytest.mark.parametrize("profile", ["thesis-code", "rla-reference"])
def test_the_multi_flag_form_runs_identically_compiled_and_interpreted(profile):
    prof = load_profile(profile)
    world = prof.world_config(1.4, 2.8, 0.3)
    bp = prof.behaviour_params(1.4, 2.8, world.n_landmarks, {"encounter_pair_flags_multi": 1.0})
    for algo in ("srla", "lba"):
        setup = SimSetup(algo=algo, world=world, behaviour=bp, n_robots=6, duration_s=300.0)
        a = simulate(setup, 2, 11, engine="numba")
        b = simulate(setup, 2, 11, engine="python")
        assert np.array_equal(a.nas, b.nas)
        assert np.array_equal(a.run_state.q, b.run_state.q, equal_nan=True)
        assert np.array_equal(a.final_world, b.final_world)
