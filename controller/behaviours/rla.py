"""RLA: reinforcement-learning aggregation, and the learning core SRLA shares.

BEECLUST's walk and encounters, plus learning where to go from each landmark. Its parameters:
BEECLUST's, and the learning group of BehaviourParams (alpha, the epsilon schedule, the action
set, the deadline, the reference simulator's switches).

On seeing a landmark other than the one its last action started from, the robot picks an action
epsilon-greedily from that landmark's row of the Q-table and drives by odometry to R + a_i: R is
the landmark centre, a_i a vector of the action's length at the action's angle measured from the
wall (angle 0 along the wall clockwise of the normal, pi/2 along the normal into the arena, pi
along the wall the other way). On arrival the reward is the floor intensity; an obstacle hit on
the way gives -1; a deadline passed gives nothing. (Meeting a robot is handled, and ends the
action without a reward, in skeleton.social_turn.) Q <- (1 - alpha) Q + alpha r, gamma = 0.
"""

from __future__ import annotations

import math

from kobot.controller.jit import hot_jitable, jitable

from .algorithm_entry import Algorithm
from .encounter import on_cue, social_active, wait_alone
from .epsilon import epsilon_for
from .goto import (
    GOTO_ARRIVED,
    GOTO_HIT,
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
    CMD_WAITING,
    MODE_GOTO,
    NO_LANDMARK,
    OBS_FLOOR,
    OBS_LM_INDEX,
    OBS_ODO_THETA_RAD,
    OBS_ODO_X_M,
    OBS_ODO_Y_M,
    OBS_T_S,
    RAND_ANGLE,
    RAND_DECIDE,
    RAND_PICK,
    STATE_ACTION,
    STATE_ACTION_ROW,
    STATE_EPSILON,
    STATE_LAST_LM,
    STATE_LM_CHANGES,
    STATE_MODE,
    STATE_WALK_SINCE_S,
)
from .qtable import choose_action, choose_action_empty_as_zero, update_q
from .skeleton import begin_step, end_step, social_situation, social_turn
from .walk import walk_step

ALGORITHM = Algorithm(
    "rla", 2, "RLA", "BEECLUST plus Q-learning of where to go from each landmark",
    uses_q_table=True, keeps_state=True, needs_landmarks=True, shares=False,
    line_style="--", colour="tab:orange", thesis_rank=1)

REWARD_HIT = -1.0


@jitable
def action_target(params, action, origin_x_m, origin_y_m, normal_rad):
    length = params.action_length_m[action]
    direction = normal_rad - 0.5 * math.pi + params.action_angle_rad[action]
    return origin_x_m + length * math.cos(direction), origin_y_m + length * math.sin(direction)


@jitable
def maybe_start_action(state, q, params, obs, rand, cmd):
    """In MODE_WALK: start an action when a new landmark is in view; True when one started.

    The "no landmark" row (the last one) is used only when params.no_lm_action_s > 0: after walking
    that long off the cue without a landmark, the robot acts from its own pose, its heading
    taking the place of the marker's normal.
    """
    no_lm_row = q.shape[0] - 1
    lm = int(obs[OBS_LM_INDEX])
    t = obs[OBS_T_S]
    if lm >= 0 and lm < no_lm_row and (lm != int(state[STATE_LAST_LM])
                                       or params.act_on_any_landmark != 0.0):
        row = lm
        origin_x, origin_y, normal = landmark_in_odometry(obs)
    elif (
        lm < 0
        and params.no_lm_action_s > 0.0
        and t - state[STATE_WALK_SINCE_S] >= params.no_lm_action_s
        and not on_cue(obs[OBS_FLOOR], params.cue_threshold)
    ):
        row = no_lm_row
        origin_x = obs[OBS_ODO_X_M]
        origin_y = obs[OBS_ODO_Y_M]
        normal = obs[OBS_ODO_THETA_RAD]
    else:
        return False
    eps = epsilon_for(params, state, row)
    if params.q_greedy_zero != 0.0:
        action = choose_action_empty_as_zero(q, row, eps, rand[RAND_DECIDE], rand[RAND_PICK])
    else:
        action = choose_action(q, row, eps, rand[RAND_DECIDE], rand[RAND_PICK])
    state[STATE_EPSILON] = eps
    state[STATE_LM_CHANGES] += 1.0
    state[STATE_LAST_LM] = row
    state[STATE_ACTION] = action
    state[STATE_ACTION_ROW] = row
    tx, ty = action_target(params, action, origin_x, origin_y, normal)
    start_goto(state, tx, ty, obs, params)
    cmd[CMD_V_M_S], cmd[CMD_OMEGA_RAD_S] = start_steering(state, obs, params)
    return True


@hot_jitable
def learning_free_step(state, q, params, obs, rand, cmd):
    """The RLA/SRLA step of a robot free of encounters: run the action, or pick one, or walk."""
    if int(state[STATE_MODE]) == MODE_GOTO:
        outcome = goto_progress(state, obs, params, cmd)
        if outcome == GOTO_RUNNING:
            return
        row = int(state[STATE_ACTION_ROW])
        action = int(state[STATE_ACTION])
        if outcome == GOTO_ARRIVED:
            update_q(q, row, action, obs[OBS_FLOOR], params, state)
        elif outcome == GOTO_HIT:
            update_q(q, row, action, REWARD_HIT, params, state)
        end_action(state, obs, True)
        if (
            outcome == GOTO_ARRIVED
            and params.wait_on_arrival != 0.0
            and on_cue(obs[OBS_FLOOR], params.cue_threshold)
        ):
            wait_alone(state, obs, params, rand[RAND_ANGLE])
            cmd[CMD_V_M_S] = 0.0
            cmd[CMD_OMEGA_RAD_S] = 0.0
            cmd[CMD_WAITING] = 1.0
            return
    # Most steps see no landmark: skip the (six-array) call then, unless the "no landmark"
    # state is in use.
    if obs[OBS_LM_INDEX] < 0 and params.forget_lm != 0.0:
        state[STATE_LAST_LM] = NO_LANDMARK  # out of view: the next sighting is a new state
    may_act = obs[OBS_LM_INDEX] >= 0 or params.no_lm_action_s > 0.0
    if not (may_act and maybe_start_action(state, q, params, obs, rand, cmd)):
        cmd[CMD_V_M_S], cmd[CMD_OMEGA_RAD_S] = walk_step(
            state, obs, params, rand[RAND_DECIDE], rand[RAND_ANGLE]
        )


@jitable
def step(state, q, params, obs, rand, cmd):
    """One control step of RLA; q is the robot's Q-table (n_landmarks + 1, n_actions)."""
    cue = begin_step(params, obs, cmd)
    mode, sector = social_situation(state, params, obs)
    if social_active(mode, sector):
        social_turn(state, params, obs, rand, cmd, mode, sector)
    else:
        learning_free_step(state, q, params, obs, rand, cmd)
    end_step(state, cue)
