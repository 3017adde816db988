"""LBA's re-aim at a meeting, as the reference simulator has it (R35, `lba_aim_on_meeting`).

github arash-sadeghi/RLA, MAIN_SIMULATOR_FILES/HEADER.py at 03d9b2e: every meeting resets a
robot's checkArrived (H:419-422, H:431-434), and the LBA pass, which runs after the meetings in
the same step, aims any robot so reset that sees a marker with a vector, waiting or not
(H:665-677). So a robot that meets another within sight of such a marker heads for the cue at
once instead of turning away, and a waiting robot met by a newcomer there leaves its wait on a
return (heading the aim unless a robot still in range turns it away).
"""

from __future__ import annotations

import math

import pytest
from test_reference_lba import DT_S, MARKER, free, learnt, observe, reference, run

from kobot.controller.behaviours import layout as L


def test_a_robot_meeting_another_within_sight_of_a_known_marker_heads_for_the_cue_at_once():
    params = reference().to_record()
    state = learnt(params)
    free(state)
    cmd = run(state, params, observe(300.0, x=0.3, y=0.8, landmark=MARKER, robot=(2, 6)))
    assert int(state[L.STATE_MODE]) == L.MODE_GOTO
    assert (state[L.STATE_TARGET_X_M], state[L.STATE_TARGET_Y_M]) == pytest.approx((1.5, 3.0))
    assert cmd[L.CMD_V_M_S] > 0.0
    assert cmd[L.CMD_OMEGA_RAD_S] * DT_S == pytest.approx(math.atan2(3.0 - 0.8, 1.5 - 0.3))
    assert cmd[L.CMD_AIMED] == 1.0  # the aim is left unwrapped, as the simulator's


def test_without_the_rule_the_meeting_turns_the_robot_away_and_the_return_waits_a_step():
    params = reference(lba_aim_on_meeting=0.0).to_record()
    state = learnt(params)
    free(state)
    cmd = run(state, params, observe(300.0, x=0.3, y=0.8, landmark=MARKER, robot=(2, 6)))
    assert int(state[L.STATE_MODE]) != L.MODE_GOTO and cmd[L.CMD_AIMED] == 0.0


def test_a_meeting_during_a_return_within_sight_of_the_marker_aims_it_again():
    params = reference().to_record()
    state = learnt(params)
    free(state)
    run(state, params, observe(300.0, x=0.3, y=0.8, landmark=MARKER))
    assert int(state[L.STATE_MODE]) == L.MODE_GOTO
    cmd = run(state, params, observe(301.0, x=0.2, y=0.9, theta=1.0, landmark=MARKER,
                                     robot=(0, 6)))
    assert int(state[L.STATE_MODE]) == L.MODE_GOTO and cmd[L.CMD_AIMED] == 1.0
    assert cmd[L.CMD_OMEGA_RAD_S] * DT_S == pytest.approx(
        math.atan2(3.0 - 0.9, 1.5 - 0.2) - 1.0)


def waiting_met_by_newcomer(params):
    """A robot waiting on the cue within sight of landmark 1, met there by a newcomer."""
    state = learnt(params)
    assert int(state[L.STATE_MODE]) == L.MODE_WAIT
    until = state[L.STATE_WAIT_UNTIL_S]
    run(state, params, observe(61.0, x=1.5, y=3.0, floor=200.0, landmark=MARKER, robot=(3, 7)))
    assert int(state[L.STATE_MODE]) == L.MODE_WAIT  # it still waits
    return state, until


def test_a_waiting_robot_met_within_sight_of_a_known_marker_leaves_its_wait_on_a_return():
    params = reference().to_record()
    state, until = waiting_met_by_newcomer(params)
    assert state[L.STATE_RESUME_GOTO] == 1.0
    # the wait ends with nobody in range: it leaves along the aim at landmark 1's spot
    cmd = run(state, params, observe(until + 0.1, x=1.5, y=3.0, theta=0.5, floor=200.0,
                                     landmark=MARKER))
    assert int(state[L.STATE_MODE]) == L.MODE_GOTO
    tx, ty = state[L.STATE_TARGET_X_M], state[L.STATE_TARGET_Y_M]
    assert cmd[L.CMD_V_M_S] > 0.0
    assert cmd[L.CMD_OMEGA_RAD_S] * DT_S == pytest.approx(
        math.atan2(ty - 3.0, tx - 1.5) - 0.5)


def test_without_the_rule_a_waiting_robot_met_there_leaves_on_a_walk():
    params = reference(lba_aim_on_meeting=0.0).to_record()
    state, until = waiting_met_by_newcomer(params)
    assert state[L.STATE_RESUME_GOTO] == 0.0
    run(state, params, observe(until + 0.1, x=1.5, y=3.0, theta=0.5, floor=200.0))
    assert int(state[L.STATE_MODE]) == L.MODE_WALK


def test_the_profiles_that_follow_the_simulator_have_it_and_the_thesis_ones_do_not():
    from kobot.sim.profiles import load_profile
    for name, on in (("rla-reference", 1.0), ("thesis-code", 1.0), ("thesis-cases", 1.0),
                     ("thesis", 0.0), ("session1", 0.0)):
        b = load_profile(name).behaviour_params(2.85, 5.65, 6, {})
        assert b.lba_aim_on_meeting == on, name
