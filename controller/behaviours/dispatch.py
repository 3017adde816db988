"""The step every behaviour shares, and one entry point for all of them.

behaviour_step is the skeleton: clear the social outputs, (LBA) update the landmark memory, meet
robots / wait / turn away (encounter.py), else let the algorithm drive: BEECLUST walks, LBA
returns to its remembered cue (landmark_memory.py), RLA and SRLA act and learn (learning.py).
One function for all four lets the simulator run any algorithm from one compiled loop, and keeps
the common path to a few calls (each array passed to a call costs two atomic reference-count
updates in compiled code).
"""

from __future__ import annotations

from kobot.controller.jit import hot_jitable

from .algorithms import algorithm
from .encounter import (
    SOCIAL_WAIT_STARTED,
    clear_social_outputs,
    on_cue,
    robot_to_meet,
    social_active,
    social_step,
    wait_blocked,
)
from .goto import end_action
from .landmark_memory import lba_free_step, lba_observe
from .layout import (
    ALGO_BEECLUST,
    ALGO_LBA,
    ALGO_SHARES,
    CMD_OMEGA_RAD_S,
    CMD_PARTNER_ID,
    CMD_SHARE,
    CMD_V_M_S,
    MODE_GOTO,
    MODE_TURN,
    MODE_WAIT,
    OBS_BLOCKED,
    OBS_FLOOR,
    OBS_RNB_ID,
    OBS_T_S,
    RAND_ANGLE,
    RAND_DECIDE,
    SHARE_CUE_MAX_ALL,
    SHARE_MEET_AVERAGE,
    SHARE_PAIR_MAX_AT_WAIT,
    STATE_IGNORE_ROBOTS_UNTIL_S,
    STATE_MODE,
    STATE_ON_CUE_PREV,
    STATE_PARTNER_ID,
)
from .learning import learning_free_step
from .walk import walk_step


@hot_jitable
def behaviour_step(algo_code, state, q, params, obs, rand, cmd):
    """One control step of the algorithm `algo_code` (ALGO_*); see each module for its rules."""
    clear_social_outputs(cmd)
    cue = on_cue(obs[OBS_FLOOR], params.cue_threshold)
    if algo_code == ALGO_LBA:
        lba_observe(state, obs, params, rand, cue)
    mode = int(state[STATE_MODE])
    if obs[OBS_BLOCKED] != 0.0 and mode != MODE_WAIT and params.wait_when_blocked != 0.0:
        wait_blocked(state, obs, params)  # the move was not made: a forced wait
        mode = MODE_WAIT
    sector = robot_to_meet(obs, mode, obs[OBS_T_S], state[STATE_IGNORE_ROBOTS_UNTIL_S],
                           params.encounter_range_m, state[STATE_PARTNER_ID])
    if social_active(mode, sector):
        social = social_step(state, obs, params, rand, cmd, sector)
        if mode == MODE_GOTO:
            end_action(state, obs, False)  # a meeting ends an action (or a return), no reward
        if ALGO_SHARES[algo_code]:
            rule = int(params.sharing_rule)
            if rule == SHARE_PAIR_MAX_AT_WAIT and social == SOCIAL_WAIT_STARTED:
                cmd[CMD_SHARE] = 1.0
            elif rule == SHARE_MEET_AVERAGE and sector >= 0 and mode != MODE_WAIT and mode != MODE_TURN:
                cmd[CMD_SHARE] = 1.0  # met a robot (anywhere): average tables with it
                cmd[CMD_PARTNER_ID] = obs[OBS_RNB_ID + sector]
    elif algo_code == ALGO_BEECLUST:
        cmd[CMD_V_M_S], cmd[CMD_OMEGA_RAD_S] = walk_step(
            state, obs, params, rand[RAND_DECIDE], rand[RAND_ANGLE]
        )
    elif algo_code == ALGO_LBA:
        lba_free_step(state, obs, params, rand, cmd, cue)
    else:
        learning_free_step(state, q, params, obs, rand, cmd)
    if ALGO_SHARES[algo_code] and cue and int(params.sharing_rule) == SHARE_CUE_MAX_ALL:
        cmd[CMD_SHARE] = 1.0  # on the cue: in the pool of tables every robot on the cue maxes over
    state[STATE_ON_CUE_PREV] = 1.0 if cue else 0.0


def algo_code(name):
    """ALGO_* code of an algorithm name (see algorithms.py for the list)."""
    return algorithm(name).code


def uses_q_table(code):
    """True for the algorithms that learn a Q-table (RLA, SRLA)."""
    return algorithm(int(code)).uses_q_table
