"""SRLA: RLA plus Q-table sharing between robots, and every rule of that sharing.

The step raises CMD_SHARE (share_command) on the step a wait starts, with CMD_PARTNER_ID the
robot met. Whoever carries tables between robots then merges: the simulator in-process for a
whole trial (kobot.sim.exchange, under BehaviourParams.sharing_rule, which asks may_merge), a
robot for each table that arrives (controller/comms.py, which asks it too). Under the
thesis' rule, per entry the higher value wins and unvisited entries stay empty (merge_q); the
merge is an element-wise max, so the order of the two merges of one exchange does not matter.
Its parameters: RLA's, and sharing_rule.
"""

from __future__ import annotations

from kobot.controller.jit import hot_jitable, jitable

from .algorithm_entry import Algorithm
from .encounter import SOCIAL_WAIT_STARTED, social_active
from .layout import (
    CMD_PARTNER_ID,
    CMD_SHARE,
    MODE_TURN,
    MODE_WAIT,
    OBS_RNB_ID,
    SHARE_CUE_MAX_ALL,
    SHARE_MEET_AVERAGE,
    SHARE_PAIR_MAX_AT_WAIT,
)
from .qtable import merge_q  # noqa: F401  (the SRLA merge is part of this module's interface)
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
    one. The simulator asks it for each robot that raised CMD_SHARE (sim/exchange.py); a robot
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


@jitable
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
