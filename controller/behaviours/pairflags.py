"""Whom a robot counts as "just met": the reference simulator's symmetric per-pair flags (R16).

With `encounter_pair_flags_multi` (and `encounter_pair_flags`) a robot holds a flag for every robot
it met, not only for one. In the simulator (github arash-sadeghi/RLA at b61e1d7, HEADER.py) every
pair within the meeting range whose flag is 0 meets, both robots flag the pair (H:281, H:293: one
flag per pair, so it is symmetric, and a robot met by two robots at once holds two), a pair's flag
is cleared at the end of the next step's check (collisionDelay = 1, H:46, H:377-386), and pairs are
taken in index order with each turn overriding the last, so a robot meeting several turns from its
highest-index partner (H:277-279, H:289-291). The meetings go on while a robot waits (the check
runs for every pair, H:360-373): a robot joining a waiting one flags the pair and turns it, and a
pair waiting together re-meets every second step. When a wait ends the robot turns away from each
robot in range whose flag is 0, the highest index last (H:264-269, H:389-407); one whose flag is
set (it re-met this step) has already turned it.

Here each robot keeps N_PAIR_FLAGS slots (robot ID, when the pair met, until when it is not met
again). At a step it meets every robot in range that it holds no live flag for, all at once, and
turns from the one with the highest ID. The flag holds during the wait and the turn-away (pending)
and for `encounter_cooldown_s` after the turn ends, as the single flag does; when a wait ends every
flag of a robot still in range follows the parity of the steps since that pair met (an even number:
they re-met now, the flag is set), the others are cleared. A robot can run this: it is about which
of the robots its range-and-bearing sensor reports it reacts to.
"""

from __future__ import annotations

import math

from kobot.controller.jit import hot_jitable, jitable

from .layout import (
    N_PAIR_FLAGS,
    N_RNB_SECTORS,
    NO_ROBOT,
    OBS_DT_S,
    OBS_RNB_CLASS,
    OBS_RNB_ID,
    OBS_RNB_RANGE_M,
    OBS_T_S,
    RNB_CLASS_ROBOT,
    STATE_FLAG_ID,
    STATE_FLAG_SINCE_S,
    STATE_FLAG_UNTIL_S,
)


@hot_jitable
def holds_flag(state, robot_id, t_s):
    """True when the robot holds a live flag for `robot_id` (not to be met now)."""
    for j in range(N_PAIR_FLAGS):
        if state[STATE_FLAG_ID + j] == robot_id and t_s < state[STATE_FLAG_UNTIL_S + j]:
            return True
    return False


@jitable
def robot_in_range(obs, robot_id, encounter_range_m):
    for k in range(N_RNB_SECTORS):
        if (obs[OBS_RNB_CLASS + k] == RNB_CLASS_ROBOT and obs[OBS_RNB_ID + k] == robot_id
                and obs[OBS_RNB_RANGE_M + k] <= encounter_range_m):
            return True
    return False


@hot_jitable
def highest_unflagged_sector(state, obs, encounter_range_m):
    """Sector of the robot with the highest ID in range that the robot holds no live flag for
    (the partner whose turn the simulator applies last), -1 when none."""
    t = obs[OBS_T_S]
    best = -1
    best_id = -1.0
    for k in range(N_RNB_SECTORS):
        if obs[OBS_RNB_CLASS + k] != RNB_CLASS_ROBOT or not obs[OBS_RNB_RANGE_M + k] <= encounter_range_m:
            continue
        rid = obs[OBS_RNB_ID + k]
        if rid > best_id and not holds_flag(state, rid, t):
            best = k
            best_id = rid
    return best


@jitable
def _slot_for(state, obs, robot_id, encounter_range_m):
    """The slot to flag `robot_id` in: its own, else one expired, else one whose robot is out of
    range (its flag is cleared at the next wait end anyway; the simulator clears it a step later)."""
    t = obs[OBS_T_S]
    for j in range(N_PAIR_FLAGS):
        if state[STATE_FLAG_ID + j] == robot_id:
            return j
    for j in range(N_PAIR_FLAGS):
        if state[STATE_FLAG_ID + j] == NO_ROBOT or not t < state[STATE_FLAG_UNTIL_S + j]:
            return j
    for j in range(N_PAIR_FLAGS):
        if not robot_in_range(obs, state[STATE_FLAG_ID + j], encounter_range_m):
            return j
    return 0  # unreachable: at most N_RNB_SECTORS robots are in range, one of them unflagged


@jitable
def flag_all_met(state, obs, params):
    """Every robot in range the robot holds no live flag for is met now: flag each (pending
    until the turn-away ends)."""
    t = obs[OBS_T_S]
    r = params.encounter_range_m
    for k in range(N_RNB_SECTORS):
        if obs[OBS_RNB_CLASS + k] != RNB_CLASS_ROBOT or not obs[OBS_RNB_RANGE_M + k] <= r:
            continue
        rid = obs[OBS_RNB_ID + k]
        if holds_flag(state, rid, t):
            continue
        j = _slot_for(state, obs, rid, r)
        state[STATE_FLAG_ID + j] = rid
        state[STATE_FLAG_SINCE_S + j] = t
        state[STATE_FLAG_UNTIL_S + j] = math.inf


@jitable
def flags_at_wait_end(state, obs, params):
    """A wait ends: a robot still in range re-met the robot now when an even number of steps
    passed since the pair met (its flag stays set, pending until the turn-away ends); every
    other flag is cleared."""
    t = obs[OBS_T_S]
    for j in range(N_PAIR_FLAGS):
        rid = state[STATE_FLAG_ID + j]
        if rid == NO_ROBOT or not t < state[STATE_FLAG_UNTIL_S + j]:
            continue
        steps = math.floor((t - state[STATE_FLAG_SINCE_S + j]) / obs[OBS_DT_S] + 0.5)
        if robot_in_range(obs, rid, params.encounter_range_m) and steps % 2 == 0:
            state[STATE_FLAG_UNTIL_S + j] = math.inf
        else:
            state[STATE_FLAG_UNTIL_S + j] = -math.inf


@jitable
def turn_away_sector_at_wait_end(state, obs, params):
    """The robot a robot leaving a wait turns from: the highest ID in range not flagged, else
    (all in range re-met it now) the highest ID in range; -1 when none is in range."""
    k = highest_unflagged_sector(state, obs, params.encounter_range_m)
    if k >= 0:
        return k
    best = -1
    best_id = -1.0
    for s in range(N_RNB_SECTORS):
        if (obs[OBS_RNB_CLASS + s] == RNB_CLASS_ROBOT and obs[OBS_RNB_RANGE_M + s] <= params.encounter_range_m
                and obs[OBS_RNB_ID + s] > best_id):
            best = s
            best_id = obs[OBS_RNB_ID + s]
    return best


@jitable
def start_cooldowns(state, t_s, cooldown_s):
    """The turn-away ended at t_s: every pending flag holds for cooldown_s more."""
    for j in range(N_PAIR_FLAGS):
        if state[STATE_FLAG_UNTIL_S + j] == math.inf:
            state[STATE_FLAG_UNTIL_S + j] = t_s + cooldown_s


@jitable
def clear_flags(state):
    for j in range(N_PAIR_FLAGS):
        state[STATE_FLAG_ID + j] = NO_ROBOT
        state[STATE_FLAG_SINCE_S + j] = 0.0
        state[STATE_FLAG_UNTIL_S + j] = -math.inf
