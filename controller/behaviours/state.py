"""Fresh per-robot arrays: the behaviour state, an empty observation, a command."""

from __future__ import annotations

import math

import numpy as np

from kobot.controller.jit import jitable

from .layout import (
    CMD_PARTNER_ID,
    CMD_SIZE,
    MODE_WALK,
    N_PAIR_FLAGS,
    N_RNB_SECTORS,
    NO_LANDMARK,
    NO_ROBOT,
    OBS_LM_DIST_M,
    OBS_LM_INDEX,
    OBS_RNB_ID,
    OBS_RNB_RANGE_M,
    OBS_SIZE,
    STATE_ACTION,
    STATE_ACTION_ROW,
    STATE_EPS_SHARED,
    STATE_FLAG_ID,
    STATE_FLAG_UNTIL_S,
    STATE_IGNORE_ROBOTS_UNTIL_S,
    STATE_LAST_LM,
    STATE_LAST_REWARD,
    STATE_LBA_LM,
    STATE_MODE,
    STATE_PAIR_ID,
    STATE_PAIR_UNTIL_S,
    STATE_PARTNER_ID,
    STATE_SEEN_LM,
    STATE_SIZE,
    STATE_VDBE_EPS,
    VDBE_MAX_STATES,
)


@jitable
def new_state():
    """Walking, no action, nothing learnt or remembered; counters and times at zero."""
    state = np.zeros(STATE_SIZE)
    state[STATE_MODE] = MODE_WALK
    state[STATE_PARTNER_ID] = NO_ROBOT
    state[STATE_IGNORE_ROBOTS_UNTIL_S] = -math.inf
    state[STATE_PAIR_ID] = NO_ROBOT
    state[STATE_PAIR_UNTIL_S] = -math.inf
    state[STATE_LAST_LM] = NO_LANDMARK
    state[STATE_ACTION] = -1.0
    state[STATE_ACTION_ROW] = -1.0
    state[STATE_LAST_REWARD] = math.nan
    state[STATE_SEEN_LM] = NO_LANDMARK
    state[STATE_LBA_LM] = NO_LANDMARK
    state[STATE_EPS_SHARED] = math.nan  # no smaller epsilon taken at a meeting (meet-average)
    for k in range(VDBE_MAX_STATES):
        state[STATE_VDBE_EPS + k] = 1.0  # VDBE starts exploring everywhere (the simulator's epsilon 1)
    for j in range(N_PAIR_FLAGS):
        state[STATE_FLAG_ID + j] = NO_ROBOT  # encounter_pair_flags_multi: no robot met
        state[STATE_FLAG_UNTIL_S + j] = -math.inf
    return state


@jitable
def new_observation():
    """An observation of nothing: no landmark, every sector empty (range inf, class none, ID -1)."""
    obs = np.zeros(OBS_SIZE)
    obs[OBS_LM_INDEX] = NO_LANDMARK
    obs[OBS_LM_DIST_M] = math.inf
    for k in range(N_RNB_SECTORS):
        obs[OBS_RNB_RANGE_M + k] = math.inf
        obs[OBS_RNB_ID + k] = NO_ROBOT
    return obs


@jitable
def new_command():
    cmd = np.zeros(CMD_SIZE)
    cmd[CMD_PARTNER_ID] = NO_ROBOT
    return cmd
