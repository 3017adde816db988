"""Robot-to-robot encounters: wait on the cue, then turn away from the other robot.

A robot is "met" when a range-and-bearing sector of class robot is closer than the encounter
range. On the cue (floor intensity above the threshold) the robot stops for the wait time, then
turns to (its heading at the meeting) + phi_o + U[turn_min, turn_max], phi_o being the other
robot's bearing, and walks on. Off the cue it turns away the same way without waiting (the other
robot is then just something in the way; the virtual force deliberately ignores robots).
After a turn-away robots are not met again for the cooldown, so two robots that have just parted
do not meet each other again while they are still in sensing range; with encounter_pair_flags the
cooldown holds for the pair only (the reference simulator's per-pair flags) and a third robot can
be met on the next step; with encounter_pair_flags_multi as well, a robot holds the simulator's
symmetric flag for every robot it met (pairflags.py).
"""

from __future__ import annotations

import math

from kobot.controller.jit import hot_jitable, jitable

from .avoidance import sector_bearing_rad, turn_towards
from .layout import (
    CMD_OMEGA_RAD_S,
    CMD_PARTNER_ID,
    CMD_SHARE,
    CMD_V_M_S,
    CMD_WAITING,
    MODE_GOTO,
    MODE_TURN,
    MODE_WAIT,
    MODE_WALK,
    N_RNB_SECTORS,
    NO_ROBOT,
    OBS_DT_S,
    OBS_FLOOR,
    OBS_ODO_THETA_RAD,
    OBS_RNB_CLASS,
    OBS_RNB_ID,
    OBS_RNB_RANGE_M,
    OBS_T_S,
    RAND_ANGLE,
    RNB_CLASS_ROBOT,
    STATE_ACTION,
    STATE_ACTION_ROW,
    STATE_IGNORE_ROBOTS_UNTIL_S,
    STATE_MODE,
    STATE_N_WAITS,
    STATE_PAIR_ID,
    STATE_PAIR_SINCE_S,
    STATE_PAIR_UNTIL_S,
    STATE_PARTNER_ID,
    STATE_RESUME_GOTO,
    STATE_TURN_TARGET_RAD,
    STATE_WAIT_UNTIL_S,
    STATE_WALK_SINCE_S,
    WAIT_FORMULA_LINEAR,
)
from .pairflags import (
    flag_all_met,
    flags_at_wait_end,
    highest_unflagged_sector,
    start_cooldowns,
    turn_away_sector_at_wait_end,
)

# What social_step() reports to the skeleton that called it.
SOCIAL_BUSY = 1  # waiting or turning away: the command is written
SOCIAL_WAIT_STARTED = 2  # a wait on the cue started this step: the command is written


@jitable
def on_cue(floor_intensity, cue_threshold):
    return floor_intensity > cue_threshold


@jitable
def wait_time_s(intensity, params):
    """BEECLUST waiting time for a meeting at floor intensity I."""
    if intensity <= 0.0:
        return 0.0
    c = params.wait_const
    if int(params.wait_formula) == WAIT_FORMULA_LINEAR:
        return params.w_max_s * intensity / (intensity + c)
    i2 = intensity * intensity
    return params.w_max_s * i2 / (i2 + c)


@hot_jitable
def nearest_robot_sector(obs, encounter_range_m, skip_id):
    """Sector of the closest robot inside the encounter range other than robot `skip_id` (NO_ROBOT:
    none skipped), -1 when none."""
    best = -1
    best_range = encounter_range_m
    for k in range(N_RNB_SECTORS):
        if obs[OBS_RNB_CLASS + k] != RNB_CLASS_ROBOT:
            continue
        if skip_id != NO_ROBOT and obs[OBS_RNB_ID + k] == skip_id:
            continue
        r = obs[OBS_RNB_RANGE_M + k]
        if r <= best_range:
            best = k
            best_range = r
    return best


@hot_jitable
def clear_social_outputs(cmd):
    cmd[CMD_WAITING] = 0.0
    cmd[CMD_PARTNER_ID] = NO_ROBOT
    cmd[CMD_SHARE] = 0.0


@jitable
def start_turn(state, target_heading_rad, after_encounter):
    state[STATE_MODE] = MODE_TURN
    state[STATE_TURN_TARGET_RAD] = target_heading_rad
    if after_encounter:
        # Robots stay ignored until the turn is over; the cooldown starts from there.
        state[STATE_IGNORE_ROBOTS_UNTIL_S] = math.inf


@hot_jitable
def multi_flags(params):
    """True when the simulator's per-pair flags are held in their symmetric multi-flag form."""
    return (params.encounter_pair_flags_multi != 0.0) & (params.encounter_pair_flags != 0.0)  # no branch


@jitable
def set_pair_flag(state, obs, params, sector):
    """encounter_pair_flags: the robot in `sector` was met now; the pair is not met again until
    encounter_cooldown_s after the turn-away (pending, inf, until then)."""
    if params.encounter_pair_flags != 0.0:
        state[STATE_PAIR_ID] = obs[OBS_RNB_ID + sector]
        state[STATE_PAIR_SINCE_S] = obs[OBS_T_S]
        state[STATE_PAIR_UNTIL_S] = math.inf


@jitable
def pair_flag_at_wait_end(state, obs, params):
    """encounter_pair_flags, a wait with a partner ends: in the simulator a pair waiting together
    meets again every second step (its flag is cleared one step after it is set, H:360-386), so
    the flag is set now when the partner is still in range and an even number of steps passed
    since the meeting; then the pair is not met for encounter_cooldown_s after the turn-away."""
    partner = state[STATE_PARTNER_ID]
    if params.encounter_pair_flags == 0.0 or partner == NO_ROBOT:
        return
    in_range = False
    for k in range(N_RNB_SECTORS):
        if (obs[OBS_RNB_CLASS + k] == RNB_CLASS_ROBOT and obs[OBS_RNB_ID + k] == partner
                and obs[OBS_RNB_RANGE_M + k] <= params.encounter_range_m):
            in_range = True
    steps = math.floor((obs[OBS_T_S] - state[STATE_PAIR_SINCE_S]) / obs[OBS_DT_S] + 0.5)
    state[STATE_PAIR_ID] = partner
    state[STATE_PAIR_UNTIL_S] = math.inf if in_range and steps % 2 == 0 else -math.inf


@jitable
def meet_robot(state, obs, params, rand, sector):
    """React to the robot in `sector`; True when the robot starts waiting on the cue."""
    turn = params.turn_min_rad + rand[RAND_ANGLE] * (
        params.turn_max_rad - params.turn_min_rad
    )
    start_turn(state, obs[OBS_ODO_THETA_RAD] + sector_bearing_rad(sector) + turn, True)
    if multi_flags(params):
        flag_all_met(state, obs, params)
    else:
        set_pair_flag(state, obs, params, sector)
    if on_cue(obs[OBS_FLOOR], params.cue_threshold):
        state[STATE_MODE] = MODE_WAIT
        state[STATE_WAIT_UNTIL_S] = obs[OBS_T_S] + wait_time_s(obs[OBS_FLOOR], params)
        state[STATE_PARTNER_ID] = obs[OBS_RNB_ID + sector]
        state[STATE_N_WAITS] += 1.0
        return True
    state[STATE_PARTNER_ID] = NO_ROBOT
    return False


@jitable
def wait_alone(state, obs, params, u_angle):
    """Start a wait on the cue with no robot met (an RLA action or LBA return ended there).

    The same wait time as after a meeting; the turn-away afterwards is relative to the robot's
    own heading, as there is no other robot's bearing to turn from.
    """
    turn = params.turn_min_rad + u_angle * (params.turn_max_rad - params.turn_min_rad)
    start_turn(state, obs[OBS_ODO_THETA_RAD] + turn, True)
    state[STATE_MODE] = MODE_WAIT
    state[STATE_WAIT_UNTIL_S] = obs[OBS_T_S] + wait_time_s(obs[OBS_FLOOR], params)
    state[STATE_PARTNER_ID] = NO_ROBOT
    state[STATE_N_WAITS] += 1.0


@jitable
def highest_id_robot_sector(obs, encounter_range_m):
    """Sector of the robot in range with the highest ID (the reference simulator's last pair),
    -1 when none."""
    best = -1
    best_id = -1.0
    for k in range(N_RNB_SECTORS):
        if obs[OBS_RNB_CLASS + k] != RNB_CLASS_ROBOT or not obs[OBS_RNB_RANGE_M + k] <= encounter_range_m:
            continue
        if obs[OBS_RNB_ID + k] > best_id:
            best = k
            best_id = obs[OBS_RNB_ID + k]
    return best


@jitable
def wait_blocked(state, obs, params):
    """The last move was not made (another robot too close): wait as after a meeting, w(I) on
    the cue and none off it, keeping the heading to leave along (the reference simulator's
    aggregate(forced=True)). A running action is suspended when actions aim once (it goes on
    after the wait, as in the simulator), else it ends without a reward."""
    if int(state[STATE_MODE]) == MODE_GOTO:
        if params.goto_aim_once != 0.0:
            state[STATE_RESUME_GOTO] = 1.0
        else:
            state[STATE_ACTION] = -1.0
            state[STATE_ACTION_ROW] = -1.0
    start_turn(state, obs[OBS_ODO_THETA_RAD], False)
    state[STATE_MODE] = MODE_WAIT
    state[STATE_WAIT_UNTIL_S] = obs[OBS_T_S] + wait_time_s(obs[OBS_FLOOR], params)
    state[STATE_PARTNER_ID] = NO_ROBOT
    state[STATE_N_WAITS] += 1.0


@jitable
def turn_away_step(state, obs, params, cmd, u_angle):
    """The wait is over (or there was none): turn in place to the turn-away heading, then walk
    (or, with turn_and_move, turn and move on in the same step)."""
    t = obs[OBS_T_S]
    if int(state[STATE_MODE]) == MODE_WAIT:
        state[STATE_MODE] = MODE_TURN
        multi = multi_flags(params)
        if multi:
            flags_at_wait_end(state, obs, params)
        else:
            pair_flag_at_wait_end(state, obs, params)
        state[STATE_PARTNER_ID] = NO_ROBOT
        if params.turn_away_in_range != 0.0:
            if multi:
                k = turn_away_sector_at_wait_end(state, obs, params)
            else:
                k = highest_id_robot_sector(obs, params.encounter_range_m)
            if k >= 0:
                turn = params.turn_min_rad + u_angle * (
                    params.turn_max_rad - params.turn_min_rad)
                state[STATE_TURN_TARGET_RAD] = obs[OBS_ODO_THETA_RAD] + sector_bearing_rad(k) + turn
    omega, done = turn_towards(state[STATE_TURN_TARGET_RAD], obs[OBS_ODO_THETA_RAD], params)
    cmd[CMD_V_M_S] = 0.0
    cmd[CMD_OMEGA_RAD_S] = omega
    if params.turn_and_move != 0.0:
        cmd[CMD_V_M_S] = params.u_max_m_s
        done = True
    if done:
        state[STATE_MODE] = MODE_WALK
        state[STATE_WALK_SINCE_S] = t
        if state[STATE_RESUME_GOTO] != 0.0:
            state[STATE_RESUME_GOTO] = 0.0
            state[STATE_MODE] = MODE_GOTO
        if multi_flags(params):
            start_cooldowns(state, t, params.encounter_cooldown_s)  # also flags met while waiting
            if state[STATE_IGNORE_ROBOTS_UNTIL_S] == math.inf:
                state[STATE_IGNORE_ROBOTS_UNTIL_S] = t  # the others can be met on the next step
        elif state[STATE_IGNORE_ROBOTS_UNTIL_S] == math.inf:
            if params.encounter_pair_flags != 0.0:
                state[STATE_IGNORE_ROBOTS_UNTIL_S] = t  # the others can be met on the next step
                if state[STATE_PAIR_UNTIL_S] == math.inf:
                    state[STATE_PAIR_UNTIL_S] = t + params.encounter_cooldown_s
            else:
                state[STATE_IGNORE_ROBOTS_UNTIL_S] = t + params.encounter_cooldown_s


@hot_jitable
def robot_to_meet(obs, mode, t_s, ignore_robots_until_s, encounter_range_m, partner_id, pair_id,
                  pair_until_s):
    """Sector of a robot met now, -1 when none.

    A walking (or acting) robot meets robots outside the cooldown, and (encounter_pair_flags)
    not the robot of its pair flag while that is set; a robot waiting alone (see wait_alone)
    takes the first robot that comes as its partner; a turning robot meets none.
    Kept apart from social_step so that the common step, with nothing social going on, costs a
    single one-array call in compiled code.
    """
    if mode == MODE_TURN:
        return -1
    if mode == MODE_WAIT:
        if partner_id != NO_ROBOT:
            return -1
    elif t_s < ignore_robots_until_s:
        return -1
    return nearest_robot_sector(obs, encounter_range_m, pair_id if t_s < pair_until_s else NO_ROBOT)


@hot_jitable
def robot_to_meet_multi(state, obs, mode, params):
    """robot_to_meet with encounter_pair_flags_multi: the sector of the highest-ID robot in range
    the robot holds no flag for, -1 when none; a waiting robot meets newcomers too (the
    simulator's check runs for every pair, H:360-373), a turning one none."""
    if mode == MODE_TURN:
        return -1
    if mode != MODE_WAIT and obs[OBS_T_S] < state[STATE_IGNORE_ROBOTS_UNTIL_S]:
        return -1
    return highest_unflagged_sector(state, obs, params.encounter_range_m)


@jitable
def social_active(mode, sector):
    """True when social_step has something to do: waiting, turning away or a robot to meet."""
    return mode == MODE_WAIT or mode == MODE_TURN or sector >= 0


@jitable
def meet_while_waiting(state, obs, params, rand, sector):
    """A robot comes to one that waits; True when the wait had no partner (the two now wait
    together, SRLA shares on this). With encounter_pair_flags_multi a waiting robot meets every
    newcomer as the simulator's does: it flags them and they turn it (H:277-279, H:289-291)."""
    started = False
    if state[STATE_PARTNER_ID] == NO_ROBOT:
        state[STATE_PARTNER_ID] = obs[OBS_RNB_ID + sector]
        started = True
    if multi_flags(params):
        flag_all_met(state, obs, params)
        turn = params.turn_min_rad + rand[RAND_ANGLE] * (params.turn_max_rad - params.turn_min_rad)
        state[STATE_TURN_TARGET_RAD] = obs[OBS_ODO_THETA_RAD] + sector_bearing_rad(sector) + turn
    else:
        set_pair_flag(state, obs, params, sector)
    state[STATE_RESUME_GOTO] = 0.0  # a meeting ends a suspended action (no reward)
    state[STATE_ACTION] = -1.0
    state[STATE_ACTION_ROW] = -1.0
    return started


@jitable
def social_step(state, obs, params, rand, cmd, sector):
    """Meet the robot in `sector`, or carry on waiting / turning away; writes the command.

    Call it only when social_active(mode, sector), sector from robot_to_meet(). Returns
    SOCIAL_WAIT_STARTED on the step a wait with a partner starts (a meeting on the cue, or a
    robot joining one waiting alone), else SOCIAL_BUSY. A meeting from a
    free mode (walking or executing an action) makes the caller abandon its action.
    """
    mode = int(state[STATE_MODE])
    started = False
    if mode != MODE_WAIT and mode != MODE_TURN:
        started = meet_robot(state, obs, params, rand, sector)
    elif mode == MODE_WAIT and sector >= 0:
        started = meet_while_waiting(state, obs, params, rand, sector)
    if int(state[STATE_MODE]) == MODE_WAIT and obs[OBS_T_S] < state[STATE_WAIT_UNTIL_S]:
        # Still waiting, the most common step of an aggregated swarm: answered without a call.
        cmd[CMD_V_M_S] = 0.0
        cmd[CMD_OMEGA_RAD_S] = 0.0
        cmd[CMD_WAITING] = 1.0
        cmd[CMD_PARTNER_ID] = state[STATE_PARTNER_ID]
    else:
        turn_away_step(state, obs, params, cmd, rand[RAND_ANGLE])
    return SOCIAL_WAIT_STARTED if started else SOCIAL_BUSY
