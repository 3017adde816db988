"""LBA: landmark-based aggregation, the predecessor of RLA, and its landmark memory.

BEECLUST's walk and encounters, plus a memory: the robot remembers where it found the cue
relative to the last landmark it saw and, seeing that landmark again, drives back there by
odometry. Sensitive to odometry noise, which is what RLA set out to fix. Its parameters:
BEECLUST's, arrive_tol_m, the action deadline, wait_on_arrival and the lba_* switches of
BehaviourParams.

The robot stores the net displacement from the last landmark it saw to where it entered the
cue, expressed in that landmark's own frame (along its normal, across it). Seeing that landmark
again later, off the cue, it drives straight to the remembered spot by odometry. A net
displacement rather than the whole odometric path: the path's detours carry no information
about where the cue is, and replaying them only adds odometry error. The memory is refreshed at
every cue entry (a successful return or a new find overwrites it); one memory per robot. A return
is re-armed once its landmark has left the field of view, so the robot does not start again and
again while it still sees the marker it has just left.

The reference simulator's LBA (github arash-sadeghi/RLA, HEADER.py at 03d9b2e and b61e1d7) is
here too, as three switches (off by default; docs/design/fidelity.md R35):

- ``lba_vector_per_landmark``: one vector per landmark. Seeing a landmark that has none makes
  the robot want one; it learns it (its position relative to the last landmark seen) when it
  meets a robot on the cue with no landmark in view. Seeing a landmark that has one, while no
  return runs, starts the return from it (on the cue or off it).
- ``lba_drive_straight``: the return heads once for landmark + vector and drives straight on;
  there is no arrival and the cue does not end it: a meeting (which ends it, in skeleton.social_turn) or a
  hit does.
- ``lba_aim_on_meeting``: a meeting ends the return and, if the robot sees a landmark with a
  vector, aims it there in the same step, waiting or not (the aim replaces the turn-away of a
  robot that walks on; a waiting robot's return is armed to run from the wait's end, heading
  the aim unless the wait's end turns it away from a robot in range).
- ``lba_forget_after_hits``: every return that ends in a hit adds one to the count of the last
  landmark seen, never reset; at the limit that landmark's memory is forgotten.
"""

from __future__ import annotations

import math

from kobot.controller.jit import jitable

from .algorithm_entry import Algorithm
from .avoidance import front_obstacle_m
from .encounter import social_active, wait_alone
from .geometry import into_frame, out_of_frame
from .goto import (
    GOTO_HIT,
    GOTO_RUNNING,
    aim_at_target,
    end_action,
    goto_progress,
    landmark_in_odometry,
    start_goto,
    start_steering,
    target_in_robot_frame,
)
from .layout import (
    CMD_AIMED,
    CMD_OMEGA_RAD_S,
    CMD_V_M_S,
    LBA_MAX_LANDMARKS,
    MODE_GOTO,
    MODE_WAIT,
    MODE_WALK,
    NO_LANDMARK,
    OBS_LM_INDEX,
    OBS_ODO_THETA_RAD,
    OBS_ODO_X_M,
    OBS_ODO_Y_M,
    OBS_WALL_HIT,
    RAND_ANGLE,
    RAND_DECIDE,
    STATE_LAST_LM,
    STATE_LBA_ACROSS_M,
    STATE_LBA_AIMED,
    STATE_LBA_ALONG_M,
    STATE_LBA_HITS,
    STATE_LBA_KNOWN,
    STATE_LBA_LM,
    STATE_LBA_VEC_ACROSS_M,
    STATE_LBA_VEC_ALONG_M,
    STATE_LBA_WANTS_VECTOR,
    STATE_MODE,
    STATE_ON_CUE_PREV,
    STATE_RESUME_GOTO,
    STATE_SEEN_LM,
    STATE_SEEN_LM_NORMAL_RAD,
    STATE_SEEN_LM_X_M,
    STATE_SEEN_LM_Y_M,
    STATE_TURN_TARGET_RAD,
)
from .skeleton import begin_step, end_step, social_situation, social_turn
from .walk import walk_step

ALGORITHM = Algorithm(
    "lba", 1, "LBA", "BEECLUST plus a memory of where the cue was, relative to a landmark",
    uses_q_table=False, keeps_state=True, needs_landmarks=True, shares=False,
    line_style="-.", colour="tab:purple", thesis_rank=None,
    memory=(("lba_landmark", "STATE_LBA_LM", int),
            ("lba_along_m", "STATE_LBA_ALONG_M", float),
            ("lba_across_m", "STATE_LBA_ACROSS_M", float),
            # lba_vector_per_landmark: each landmark's vector and its hit count (never reset)
            *((f"lba_vector_{k}_{name}", f"{field}+{k}", kind)
              for k in range(LBA_MAX_LANDMARKS)
              for name, field, kind in (("known", "STATE_LBA_KNOWN", int),
                                        ("along_m", "STATE_LBA_VEC_ALONG_M", float),
                                        ("across_m", "STATE_LBA_VEC_ACROSS_M", float),
                                        ("hits", "STATE_LBA_HITS", int)))),
    memory_layout="lba landmark memory")

AIMED_NOW = 2.0  # STATE_LBA_AIMED on the step of the aim itself


@jitable
def remember_landmark(state, obs):
    x, y, normal = landmark_in_odometry(obs)
    state[STATE_SEEN_LM] = obs[OBS_LM_INDEX]
    state[STATE_SEEN_LM_X_M] = x
    state[STATE_SEEN_LM_Y_M] = y
    state[STATE_SEEN_LM_NORMAL_RAD] = normal


@jitable
def cue_in_landmark_frame(state, obs):
    """(along, across): the robot's position relative to the last landmark seen, in its frame."""
    return into_frame(obs[OBS_ODO_X_M] - state[STATE_SEEN_LM_X_M],
                      obs[OBS_ODO_Y_M] - state[STATE_SEEN_LM_Y_M],
                      state[STATE_SEEN_LM_NORMAL_RAD])


@jitable
def remember_cue(state, obs):
    """Store the robot's position relative to the last landmark seen, in that landmark's frame."""
    along, across = cue_in_landmark_frame(state, obs)
    state[STATE_LBA_LM] = state[STATE_SEEN_LM]
    state[STATE_LBA_ALONG_M] = along
    state[STATE_LBA_ACROSS_M] = across


@jitable
def remembered_cue_target(state, along_m, across_m):
    """The spot (along, across) of the landmark's latest sighting, in the odometry frame."""
    dx, dy = out_of_frame(along_m, across_m, state[STATE_SEEN_LM_NORMAL_RAD])
    return state[STATE_SEEN_LM_X_M] + dx, state[STATE_SEEN_LM_Y_M] + dy


@jitable
def has_vector(state, lm):
    """lba_vector_per_landmark: True when landmark lm has a vector."""
    return 0 <= lm < LBA_MAX_LANDMARKS and state[STATE_LBA_KNOWN + lm] != 0.0


@jitable
def count_return_hit(state, params):
    """A return ended in a hit: one more for the last landmark seen; forget its memory at the
    limit (lba_forget_after_hits, 0: never)."""
    limit = params.lba_forget_after_hits
    lm = int(state[STATE_SEEN_LM])
    if limit <= 0.0 or lm < 0 or lm >= LBA_MAX_LANDMARKS:
        return
    state[STATE_LBA_HITS + lm] += 1.0
    if state[STATE_LBA_HITS + lm] >= limit:
        state[STATE_LBA_KNOWN + lm] = 0.0
        if int(state[STATE_LBA_LM]) == lm:
            state[STATE_LBA_LM] = NO_LANDMARK


@jitable
def straight_return_hit(state, obs, params):
    """A straight return (lba_drive_straight) is running, or suspended by a wait, and hits: the
    world's wall reflection, or an obstacle within the hit range ahead."""
    if int(state[STATE_MODE]) != MODE_GOTO and state[STATE_RESUME_GOTO] == 0.0:
        return False
    if obs[OBS_WALL_HIT] != 0.0:
        return True
    hit_range = params.hit_range_m
    return hit_range > 0.0 and front_obstacle_m(obs) <= hit_range


@jitable
def lba_observe(state, obs, params, rand, cue):
    """Every step, before encounters: track the landmark in view and remember cue entries (one
    memory) or which landmarks want a vector (one per landmark); end a straight return that hit.

    A return that enters the cue is over, unless it drives straight; with params.wait_on_arrival
    the robot waits there.
    """
    lm = int(obs[OBS_LM_INDEX])
    per_landmark = params.lba_vector_per_landmark != 0.0
    straight = params.lba_drive_straight != 0.0
    if lm != NO_LANDMARK:
        remember_landmark(state, obs)
        if per_landmark and not has_vector(state, lm):
            state[STATE_LBA_WANTS_VECTOR] = 1.0
    else:
        state[STATE_LAST_LM] = NO_LANDMARK
    if straight and straight_return_hit(state, obs, params):
        count_return_hit(state, params)
        state[STATE_RESUME_GOTO] = 0.0
        if int(state[STATE_MODE]) == MODE_GOTO:
            end_action(state, obs, True)
    if per_landmark:
        return
    if cue and state[STATE_ON_CUE_PREV] == 0.0 and state[STATE_SEEN_LM] != NO_LANDMARK:
        remember_cue(state, obs)
        if int(state[STATE_MODE]) == MODE_GOTO and not straight:
            end_action(state, obs, True)  # the return found the cue: done
            if params.wait_on_arrival != 0.0:
                wait_alone(state, obs, params, rand[RAND_ANGLE])


@jitable
def lba_met_robot(state, obs, params, cue):
    """A robot was met this step. lba_vector_per_landmark: a robot that wants a vector, on the
    cue with no landmark in view, learns it for the last landmark seen."""
    if (
        params.lba_vector_per_landmark == 0.0
        or state[STATE_LBA_WANTS_VECTOR] == 0.0
        or not cue
        or int(obs[OBS_LM_INDEX]) != NO_LANDMARK
    ):
        return
    lm = int(state[STATE_SEEN_LM])
    if lm < 0 or lm >= LBA_MAX_LANDMARKS:
        return
    state[STATE_LBA_WANTS_VECTOR] = 0.0
    along, across = cue_in_landmark_frame(state, obs)
    state[STATE_LBA_KNOWN + lm] = 1.0
    state[STATE_LBA_VEC_ALONG_M + lm] = along
    state[STATE_LBA_VEC_ACROSS_M + lm] = across


@jitable
def lba_aim_after_meeting(state, obs, params, cmd, cue):
    """lba_aim_on_meeting: a robot met one this step (its return, if any, ended) and sees a
    landmark with a vector: it aims at once (the simulator resets checkArrived at every meeting
    and its LBA pass, after the meetings, aims any robot so reset, waiting or not: 03d9b2e
    H:419-434, H:665-677). Only where the turn-away took no step (turn_and_move)."""
    if params.lba_aim_on_meeting == 0.0 or params.lba_vector_per_landmark == 0.0:
        return
    mode = int(state[STATE_MODE])
    if mode != MODE_WALK and mode != MODE_WAIT:
        return
    start, tx, ty = return_target(state, obs, params, cue)
    if not start:
        return
    start_goto(state, tx, ty, obs, params)
    if mode == MODE_WAIT:  # armed: it runs from the wait's end (turn_away_step resumes it)
        state[STATE_MODE] = MODE_WAIT
        state[STATE_RESUME_GOTO] = 1.0
        gx, gy, _ = target_in_robot_frame(state, obs)
        if gy != 0.0 or gx < 0.0:
            state[STATE_TURN_TARGET_RAD] = obs[OBS_ODO_THETA_RAD] + math.atan2(gy, gx)
        else:
            state[STATE_TURN_TARGET_RAD] = obs[OBS_ODO_THETA_RAD]
        return
    cmd[CMD_V_M_S], cmd[CMD_OMEGA_RAD_S] = aim_at_target(state, obs, params)
    state[STATE_LBA_AIMED] = AIMED_NOW


@jitable
def return_target(state, obs, params, cue):
    """(start, x, y): whether a return starts now, and the odometric spot it heads for."""
    lm = int(obs[OBS_LM_INDEX])
    if lm == NO_LANDMARK:
        return False, 0.0, 0.0
    if params.lba_vector_per_landmark != 0.0:
        if not has_vector(state, lm):
            return False, 0.0, 0.0
        tx, ty = remembered_cue_target(state, state[STATE_LBA_VEC_ALONG_M + lm],
                                       state[STATE_LBA_VEC_ACROSS_M + lm])
        return True, tx, ty
    if cue or lm != int(state[STATE_LBA_LM]) or lm == int(state[STATE_LAST_LM]):
        return False, 0.0, 0.0
    state[STATE_LAST_LM] = lm
    tx, ty = remembered_cue_target(state, state[STATE_LBA_ALONG_M], state[STATE_LBA_ACROSS_M])
    return True, tx, ty


@jitable
def lba_free_step(state, obs, params, rand, cmd, cue):
    """The LBA step of a robot free of encounters: return to the cue, or start a return, or walk."""
    straight = params.lba_drive_straight != 0.0
    if int(state[STATE_MODE]) == MODE_GOTO:
        if straight:  # straight on until a meeting or a hit (lba_observe) ends it
            cmd[CMD_V_M_S] = params.u_max_m_s
            cmd[CMD_OMEGA_RAD_S] = 0.0
            return
        outcome = goto_progress(state, obs, params, cmd)
        if outcome == GOTO_RUNNING:
            return
        if outcome == GOTO_HIT:
            count_return_hit(state, params)
        end_action(state, obs, True)
    start, tx, ty = return_target(state, obs, params, cue)
    if start:
        start_goto(state, tx, ty, obs, params)
        if straight:
            cmd[CMD_V_M_S], cmd[CMD_OMEGA_RAD_S] = aim_at_target(state, obs, params)
            state[STATE_LBA_AIMED] = AIMED_NOW
        else:
            cmd[CMD_V_M_S], cmd[CMD_OMEGA_RAD_S] = start_steering(state, obs, params)
    else:
        cmd[CMD_V_M_S], cmd[CMD_OMEGA_RAD_S] = walk_step(
            state, obs, params, rand[RAND_DECIDE], rand[RAND_ANGLE]
        )


@jitable
def lba_report_aim(state, obs, cmd):
    """After the step: CMD_AIMED = 1 while the heading is still the one a straight return aimed
    at (any other turn, or the world's wall reflection, sets a heading of another kind). The
    simulator leaves an aimed heading unwrapped, which its wall test does not match (the world's
    unwrapped_aim_headings)."""
    aimed = state[STATE_LBA_AIMED]
    if aimed == AIMED_NOW:
        state[STATE_LBA_AIMED] = 1.0
    elif aimed != 0.0 and (cmd[CMD_OMEGA_RAD_S] != 0.0 or obs[OBS_WALL_HIT] != 0.0):
        state[STATE_LBA_AIMED] = 0.0
    cmd[CMD_AIMED] = state[STATE_LBA_AIMED]


@jitable
def step(state, q, params, obs, rand, cmd):
    """One control step of LBA; q is unused (pass a dummy (1, 1) array)."""
    cue = begin_step(params, obs, cmd)
    lba_observe(state, obs, params, rand, cue)
    mode, sector = social_situation(state, params, obs)
    if social_active(mode, sector):
        social_turn(state, params, obs, rand, cmd, mode, sector)
        if sector >= 0:
            lba_met_robot(state, obs, params, cue)  # (lba_vector_per_landmark) learn here
            lba_aim_after_meeting(state, obs, params, cmd, cue)
    else:
        lba_free_step(state, obs, params, rand, cmd, cue)
    lba_report_aim(state, obs, cmd)
    end_step(state, cue)
