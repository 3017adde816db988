"""The parts of a control step every algorithm shares, in the order each algorithm's `step` calls
them: begin (clear the social outputs, read the cue), the social situation (a forced wait when
the move was blocked, the robot to meet), the social turn (meet / wait / turn away, which ends a
running action without a reward) and the end (remember the cue). Between them each algorithm
module (beeclust.py, lba.py, rla.py, srla.py) puts its own rules; see encounter.py for the
encounter rules themselves.
"""

from __future__ import annotations

from kobot.controller.jit import hot_jitable

from .encounter import (
    clear_social_outputs,
    multi_flags,
    on_cue,
    robot_to_meet,
    robot_to_meet_multi,
    social_step,
    wait_blocked,
)
from .goto import end_action
from .layout import (
    MODE_GOTO,
    MODE_WAIT,
    OBS_BLOCKED,
    OBS_FLOOR,
    OBS_T_S,
    STATE_IGNORE_ROBOTS_UNTIL_S,
    STATE_MODE,
    STATE_ON_CUE_PREV,
    STATE_PAIR_ID,
    STATE_PAIR_UNTIL_S,
    STATE_PARTNER_ID,
)


@hot_jitable
def begin_step(params, obs, cmd):
    """Clear the social outputs; True when the robot is on the cue."""
    clear_social_outputs(cmd)
    return on_cue(obs[OBS_FLOOR], params.cue_threshold)


@hot_jitable
def social_situation(state, params, obs):
    """(mode, sector): the behaviour mode after a blocked move's forced wait, and the sector of
    a robot to meet now (-1 none)."""
    mode = int(state[STATE_MODE])
    if obs[OBS_BLOCKED] != 0.0 and mode != MODE_WAIT and params.wait_when_blocked != 0.0:
        wait_blocked(state, obs, params)  # the move was not made: a forced wait
        mode = MODE_WAIT
    if multi_flags(params):
        return mode, robot_to_meet_multi(state, obs, mode, params)
    sector = robot_to_meet(obs, mode, obs[OBS_T_S], state[STATE_IGNORE_ROBOTS_UNTIL_S],
                           params.encounter_range_m, state[STATE_PARTNER_ID],
                           state[STATE_PAIR_ID], state[STATE_PAIR_UNTIL_S])
    return mode, sector


@hot_jitable
def social_turn(state, params, obs, rand, cmd, mode, sector):
    """Meet, wait or turn away (call when encounter.social_active(mode, sector)); returns
    social_step's SOCIAL_* report. A meeting ends a running action (or LBA return), no reward."""
    social = social_step(state, obs, params, rand, cmd, sector)
    if mode == MODE_GOTO:
        end_action(state, obs, False)
    return social


@hot_jitable
def end_step(state, cue):
    state[STATE_ON_CUE_PREV] = 1.0 if cue else 0.0
