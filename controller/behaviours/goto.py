"""Driving to a point of the odometry frame: the execution of an RLA action and the LBA return.

The target is fixed in the odometry frame when the action starts, so the robot needs no
landmark in view on the way; odometry errors grow with the path length, which is why both
algorithms end an action on arrival, on an obstacle hit, or at a deadline.
"""

from __future__ import annotations

import math

from kobot.controller.jit import jitable

from .avoidance import clamp_turn_rate, front_obstacle_m, steer
from .geometry import into_frame, wrap_angle_rad
from .layout import (
    CMD_OMEGA_RAD_S,
    CMD_V_M_S,
    MODE_GOTO,
    MODE_WALK,
    OBS_LM_BEARING_RAD,
    OBS_LM_DIST_M,
    OBS_LM_NORMAL_RAD,
    OBS_ODO_THETA_RAD,
    OBS_ODO_X_M,
    OBS_ODO_Y_M,
    OBS_T_S,
    OBS_WALL_HIT,
    STATE_ACTION,
    STATE_ACTION_DEADLINE_S,
    STATE_ACTION_ROW,
    STATE_MODE,
    STATE_TARGET_X_M,
    STATE_TARGET_Y_M,
    STATE_WALK_SINCE_S,
)

GOTO_RUNNING = 0
GOTO_ARRIVED = 1
GOTO_HIT = 2  # an obstacle within the hit range: the action failed
GOTO_TIMEOUT = 3  # deadline passed without arriving or hitting


@jitable
def landmark_in_odometry(obs):
    """Position (x, y) and normal direction of the landmark in view, in the odometry frame."""
    theta = obs[OBS_ODO_THETA_RAD]
    bearing = theta + obs[OBS_LM_BEARING_RAD]
    x = obs[OBS_ODO_X_M] + obs[OBS_LM_DIST_M] * math.cos(bearing)
    y = obs[OBS_ODO_Y_M] + obs[OBS_LM_DIST_M] * math.sin(bearing)
    return x, y, wrap_angle_rad(theta + obs[OBS_LM_NORMAL_RAD])


@jitable
def distance_to_target_m(state, obs):
    # sqrt of the sum of squares, not math.hypot: CPython's hypot is its own algorithm while
    # numba calls the C library's, and the two can differ in the last bit
    dx = state[STATE_TARGET_X_M] - obs[OBS_ODO_X_M]
    dy = state[STATE_TARGET_Y_M] - obs[OBS_ODO_Y_M]
    return math.sqrt(dx * dx + dy * dy)


@jitable
def start_goto(state, target_x_m, target_y_m, obs, params):
    state[STATE_MODE] = MODE_GOTO
    state[STATE_TARGET_X_M] = target_x_m
    state[STATE_TARGET_Y_M] = target_y_m
    path_m = distance_to_target_m(state, obs)
    factor = params.action_timeout_factor
    if factor == math.inf:  # no deadline: the action runs until it arrives, hits or meets
        state[STATE_ACTION_DEADLINE_S] = math.inf
        return
    state[STATE_ACTION_DEADLINE_S] = (
        obs[OBS_T_S]
        + factor * path_m / params.u_max_m_s
        + params.action_timeout_extra_s
    )


@jitable
def target_in_robot_frame(state, obs):
    """(x ahead, y left, distance) of the odometric target as the robot sees it."""
    dx = state[STATE_TARGET_X_M] - obs[OBS_ODO_X_M]
    dy = state[STATE_TARGET_Y_M] - obs[OBS_ODO_Y_M]
    dist = math.sqrt(dx * dx + dy * dy)
    if dist == 0.0:
        return 1.0, 0.0, 0.0  # on the target exactly (zero arrival tolerance): straight on
    ahead, left = into_frame(dx, dy, obs[OBS_ODO_THETA_RAD])
    return ahead, left, dist


@jitable
def steer_to_target(state, obs, params):
    """(v, omega) towards the odometric target."""
    gx, gy, dist = target_in_robot_frame(state, obs)
    return steer(gx, gy, dist, obs, params)


@jitable
def aim_at_target(state, obs, params):
    """(u_max, omega) that turn the robot at the target and drive on (goto_aim_once: with the
    world's instant turns, K_p = 1/dt and no turn-rate limit the turn is made outright)."""
    gx, gy, _ = target_in_robot_frame(state, obs)
    e = math.atan2(gy, gx) if gy != 0.0 or gx < 0.0 else 0.0
    return params.u_max_m_s, clamp_turn_rate(params.kp_heading_per_s * e,
                                                     params.omega_max_rad_s)


@jitable
def start_steering(state, obs, params):
    """The command of an action's (or a return's) first step."""
    if params.goto_aim_once != 0.0:
        return aim_at_target(state, obs, params)
    return steer_to_target(state, obs, params)


@jitable
def goto_progress(state, obs, params, cmd):
    """Check the running action and steer on; returns GOTO_*. Writes the command when RUNNING.

    A hit is the world's wall reflection (OBS_WALL_HIT), or an obstacle within the hit range
    (0: none) in the front sectors while the target is ahead (within 45 degrees): the way is
    blocked. Walls beside or behind, or ahead while the robot is
    still turning towards its target (it starts facing the marker it has just seen, often close
    to the wall), are no hit: the obstacle force steers round them.
    """
    if obs[OBS_WALL_HIT] != 0.0:
        return GOTO_HIT  # the world turned the robot away from a wall (its wall reflection)
    gx, gy, dist = target_in_robot_frame(state, obs)
    if dist <= params.arrive_tol_m:
        return GOTO_ARRIVED
    hit_range = params.hit_range_m
    if hit_range > 0.0 and gx > abs(gy) and front_obstacle_m(obs) <= hit_range:
        return GOTO_HIT
    if obs[OBS_T_S] >= state[STATE_ACTION_DEADLINE_S]:
        return GOTO_TIMEOUT
    if params.goto_aim_once != 0.0:
        cmd[CMD_V_M_S] = params.u_max_m_s  # straight on, as aimed when the action started
        cmd[CMD_OMEGA_RAD_S] = 0.0
        return GOTO_RUNNING
    cmd[CMD_V_M_S], cmd[CMD_OMEGA_RAD_S] = steer(gx, gy, dist, obs, params)
    return GOTO_RUNNING


@jitable
def end_action(state, obs, back_to_walk):
    state[STATE_ACTION] = -1.0
    state[STATE_ACTION_ROW] = -1.0
    if back_to_walk:
        state[STATE_MODE] = MODE_WALK
        state[STATE_WALK_SINCE_S] = obs[OBS_T_S]
