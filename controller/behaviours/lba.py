"""LBA: landmark-based aggregation, the predecessor of RLA, and its landmark memory.

BEECLUST's walk and encounters, plus a memory: the robot remembers where it found the cue
relative to the last landmark it saw and, seeing that landmark again, drives back there by
odometry. Sensitive to odometry noise, which is what RLA set out to fix. Its parameters:
BEECLUST's, and arrive_tol_m, the action deadline and wait_on_arrival of BehaviourParams.

The robot stores the net displacement from the last landmark it saw to where it entered the
cue, expressed in that landmark's own frame (along its normal, across it). Seeing that landmark
again later, off the cue, it drives straight to the remembered spot by odometry. A net
displacement rather than the whole odometric path: the path's detours carry no information
about where the cue is, and replaying them only adds odometry error. The memory is refreshed at
every cue entry (a successful return or a new find overwrites it); one memory per robot. A return
is re-armed once its landmark has left the field of view, so the robot does not start again and
again while it still sees the marker it has just left.
"""

from __future__ import annotations

from kobot.controller.jit import hot_jitable, jitable

from .algorithm_entry import Algorithm
from .encounter import social_active, wait_alone
from .geometry import into_frame, out_of_frame
from .goto import (
    GOTO_RUNNING,
    end_action,
    goto_progress,
    landmark_in_odometry,
    start_goto,
    start_steering,
)
from .layout import (
    CMD_OMEGA_RAD_S,
    CMD_V_M_S,
    MODE_GOTO,
    NO_LANDMARK,
    OBS_LM_INDEX,
    OBS_ODO_X_M,
    OBS_ODO_Y_M,
    RAND_ANGLE,
    RAND_DECIDE,
    STATE_LAST_LM,
    STATE_LBA_ACROSS_M,
    STATE_LBA_ALONG_M,
    STATE_LBA_LM,
    STATE_MODE,
    STATE_ON_CUE_PREV,
    STATE_SEEN_LM,
    STATE_SEEN_LM_NORMAL_RAD,
    STATE_SEEN_LM_X_M,
    STATE_SEEN_LM_Y_M,
)
from .skeleton import begin_step, end_step, social_situation, social_turn
from .walk import walk_step

ALGORITHM = Algorithm(
    "lba", 1, "LBA", "BEECLUST plus a memory of where the cue was, relative to a landmark",
    uses_q_table=False, keeps_state=True, needs_landmarks=True, shares=False,
    line_style="-.", colour="tab:purple", thesis_rank=None,
    memory=(("lba_landmark", "STATE_LBA_LM", int),
            ("lba_along_m", "STATE_LBA_ALONG_M", float),
            ("lba_across_m", "STATE_LBA_ACROSS_M", float)),
    memory_layout="lba landmark memory")


@jitable
def remember_landmark(state, obs):
    x, y, normal = landmark_in_odometry(obs)
    state[STATE_SEEN_LM] = obs[OBS_LM_INDEX]
    state[STATE_SEEN_LM_X_M] = x
    state[STATE_SEEN_LM_Y_M] = y
    state[STATE_SEEN_LM_NORMAL_RAD] = normal


@jitable
def remember_cue(state, obs):
    """Store the robot's position relative to the last landmark seen, in that landmark's frame."""
    along, across = into_frame(obs[OBS_ODO_X_M] - state[STATE_SEEN_LM_X_M],
                               obs[OBS_ODO_Y_M] - state[STATE_SEEN_LM_Y_M],
                               state[STATE_SEEN_LM_NORMAL_RAD])
    state[STATE_LBA_LM] = state[STATE_SEEN_LM]
    state[STATE_LBA_ALONG_M] = along
    state[STATE_LBA_ACROSS_M] = across


@jitable
def remembered_cue_target(state):
    """The remembered cue spot, from the landmark's latest sighting, in the odometry frame."""
    dx, dy = out_of_frame(state[STATE_LBA_ALONG_M], state[STATE_LBA_ACROSS_M],
                          state[STATE_SEEN_LM_NORMAL_RAD])
    return state[STATE_SEEN_LM_X_M] + dx, state[STATE_SEEN_LM_Y_M] + dy


@jitable
def lba_observe(state, obs, params, rand, cue):
    """Every step, before encounters: track the landmark in view and remember cue entries.

    A return that enters the cue is over; with params.wait_on_arrival the robot waits there.
    """
    lm = int(obs[OBS_LM_INDEX])
    if lm != NO_LANDMARK:
        remember_landmark(state, obs)
    else:
        state[STATE_LAST_LM] = NO_LANDMARK
    if cue and state[STATE_ON_CUE_PREV] == 0.0 and state[STATE_SEEN_LM] != NO_LANDMARK:
        remember_cue(state, obs)
        if int(state[STATE_MODE]) == MODE_GOTO:
            end_action(state, obs, True)  # the return found the cue: done
            if params.wait_on_arrival != 0.0:
                wait_alone(state, obs, params, rand[RAND_ANGLE])


@jitable
def lba_free_step(state, obs, params, rand, cmd, cue):
    """The LBA step of a robot free of encounters: return to the cue, or start a return, or walk."""
    if int(state[STATE_MODE]) == MODE_GOTO:
        if goto_progress(state, obs, params, cmd) == GOTO_RUNNING:
            return
        end_action(state, obs, True)
    lm = int(obs[OBS_LM_INDEX])
    if (
        lm != NO_LANDMARK
        and not cue
        and lm == int(state[STATE_LBA_LM])
        and lm != int(state[STATE_LAST_LM])
    ):
        state[STATE_LAST_LM] = lm
        tx, ty = remembered_cue_target(state)
        start_goto(state, tx, ty, obs, params)
        cmd[CMD_V_M_S], cmd[CMD_OMEGA_RAD_S] = start_steering(state, obs, params)
    else:
        cmd[CMD_V_M_S], cmd[CMD_OMEGA_RAD_S] = walk_step(
            state, obs, params, rand[RAND_DECIDE], rand[RAND_ANGLE]
        )


@hot_jitable
def step(state, q, params, obs, rand, cmd):
    """One control step of LBA; q is unused (pass a dummy (1, 1) array)."""
    cue = begin_step(params, obs, cmd)
    lba_observe(state, obs, params, rand, cue)
    mode, sector = social_situation(state, params, obs)
    if social_active(mode, sector):
        social_turn(state, params, obs, rand, cmd, mode, sector)
    else:
        lba_free_step(state, obs, params, rand, cmd, cue)
    end_step(state, cue)
