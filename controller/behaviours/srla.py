"""SRLA: RLA plus Q-table sharing between robots, and every rule of that sharing.

The step raises CMD_SHARE (share_command) on the step a wait starts, with CMD_PARTNER_ID the
robot met. Whoever carries tables between robots then merges: the simulator in-process for a
whole trial (swarm_exchange, under the sharing rule of BehaviourParams.sharing_rule), a robot
for each table that arrives over UDP (controller/comms.py, which asks may_merge). Under the
thesis' rule, per entry the higher value wins and unvisited entries stay empty (merge_q); the
merge is an element-wise max, so the order of the two merges of one exchange does not matter.
Its parameters: RLA's, and sharing_rule.
"""

from __future__ import annotations

from kobot.controller.jit import hot_jitable, jitable

from .algorithm_entry import Algorithm
from .encounter import SOCIAL_WAIT_STARTED, social_active
from .epsilon import keep_smaller_epsilon
from .layout import (
    CMD_PARTNER_ID,
    CMD_SHARE,
    CMD_WAITING,
    MODE_TURN,
    MODE_WAIT,
    OBS_RNB_ID,
    SHARE_CUE_MAX_ALL,
    SHARE_MEET_AVERAGE,
    SHARE_PAIR_MAX_AT_WAIT,
)
from .qtable import average_q, copy_q, merge_q, merge_q_empty_as_zero
from .rla import learning_free_step
from .skeleton import begin_step, end_step, social_situation, social_turn

ALGORITHM = Algorithm(
    "srla", 3, "SRLA", "RLA whose robots merge Q-tables when they wait together",
    uses_q_table=True, keeps_state=True, needs_landmarks=True, shares=True,
    line_style="-", colour="tab:blue", thesis_rank=0)


@jitable
def may_merge(own_id, own_in_exchange, own_partner_id, other_id, other_waiting,
              other_partner_id):
    """SRLA's one rule for *when* two robots merge tables: this robot is in an exchange with
    the other (its wait with it started, or goes on), and the other says it is waiting with this
    one. The simulator asks it for each robot that raised CMD_SHARE (share_q_tables); a robot
    asks it for each table that arrives (controller/comms.py)."""
    return (own_in_exchange and own_partner_id == other_id and other_waiting
            and other_partner_id == own_id)


@hot_jitable
def share_command(params, obs, cmd, social, mode, sector):
    """After a social turn: raise CMD_SHARE when the sharing rule exchanges tables now."""
    rule = int(params.sharing_rule)
    if rule == SHARE_PAIR_MAX_AT_WAIT and social == SOCIAL_WAIT_STARTED:
        cmd[CMD_SHARE] = 1.0
    elif rule == SHARE_MEET_AVERAGE and sector >= 0 and mode != MODE_WAIT and mode != MODE_TURN:
        cmd[CMD_SHARE] = 1.0  # met a robot (anywhere): average tables with it
        cmd[CMD_PARTNER_ID] = obs[OBS_RNB_ID + sector]


@hot_jitable
def step(state, q, params, obs, rand, cmd):
    """One control step of SRLA; q is the robot's Q-table (n_landmarks + 1, n_actions)."""
    cue = begin_step(params, obs, cmd)
    mode, sector = social_situation(state, params, obs)
    if social_active(mode, sector):
        social = social_turn(state, params, obs, rand, cmd, mode, sector)
        share_command(params, obs, cmd, social, mode, sector)
    else:
        learning_free_step(state, q, params, obs, rand, cmd)
    if cue and int(params.sharing_rule) == SHARE_CUE_MAX_ALL:
        cmd[CMD_SHARE] = 1.0  # on the cue: in the pool of tables every robot on the cue maxes over
    end_step(state, cue)


# --- the exchange in the simulator: every robot of one trial at once ----------------------------
@jitable
def share_q_tables(qt, ct):
    """SRLA exchange in one trial: a robot that starts waiting with a partner who is waiting with
    it merges tables with it (both ways, so both end with the entry-wise max). Returns the number
    of exchanges."""
    n = ct.shape[0]
    exchanges = 0
    for i in range(n):
        if ct[i, CMD_SHARE] != 1.0:
            continue  # the common case, answered before anything else is read
        j = int(ct[i, CMD_PARTNER_ID])
        if j < 0 or j >= n or j == i:
            continue
        if not may_merge(i, ct[i, CMD_SHARE] == 1.0, j, j, ct[j, CMD_WAITING] == 1.0,
                         int(ct[j, CMD_PARTNER_ID])):
            continue
        if ct[j, CMD_SHARE] == 1.0 and j < i:
            continue  # both started this step: the pair was handled at j
        merge_q(qt[i], qt[j])
        merge_q(qt[j], qt[i])
        exchanges += 1
    return exchanges


@jitable
def share_on_cue(qt, ct):
    """SRLA exchange of the reference simulator at b61e1d7 (HEADER.py talk): every robot that is
    on the cue this step (CMD_SHARE) takes the entry-wise max of all their tables, an empty
    entry counting as 0. Returns the number of robots whose table was pooled with others'
    (0 when fewer than two are on the cue)."""
    n = ct.shape[0]
    first = -1
    members = 0
    for i in range(n):
        if ct[i, CMD_SHARE] != 1.0:
            continue
        members += 1
        if first < 0:
            first = i
        else:
            merge_q_empty_as_zero(qt[first], qt[i])
    if members < 2:
        return 0
    for i in range(first + 1, n):
        if ct[i, CMD_SHARE] == 1.0:
            copy_q(qt[i], qt[first])
    return members


@jitable
def share_at_meetings(params, qt, ct, st):
    """SRLA exchange of the reference simulator's talk at 03d9b2e: every pair that met this step
    averages its two tables (each pair once) and both keep the smaller epsilon (st: the trial's
    behaviour states). Returns the number of pairs."""
    n = ct.shape[0]
    pairs = 0
    for i in range(n):
        if ct[i, CMD_SHARE] != 1.0:
            continue
        j = int(ct[i, CMD_PARTNER_ID])
        if j < 0 or j >= n or j == i:
            continue
        if ct[j, CMD_SHARE] == 1.0 and int(ct[j, CMD_PARTNER_ID]) == i and j < i:
            continue  # both reported the meeting: the pair was averaged at j
        average_q(qt[i], qt[j])
        keep_smaller_epsilon(params, st[i], st[j])
        pairs += 1
    return pairs


@jitable
def swarm_exchange(params, qt, ct, st):
    """The SRLA exchange of one trial and step under the sharing rule (the simulator carries
    tables in-process; on robots controller/comms.py carries them); the number of exchanges."""
    rule = int(params.sharing_rule)
    if rule == SHARE_CUE_MAX_ALL:
        return share_on_cue(qt, ct)
    if rule == SHARE_MEET_AVERAGE:
        return share_at_meetings(params, qt, ct, st)
    return share_q_tables(qt, ct)
