"""Obstacle avoidance by virtual force, and the heading controller every behaviour drives with.

Each range-and-bearing sector k at bearing phi_k = 2 pi k / N that sees an *obstacle* (not a robot)
closer than the avoidance range pushes with f_k = -(sigma - sigma_d)^2 / C (or the linear form
(sigma - sigma_d) / C), C = sigma_d^2 (or sigma_d) so that f_k is in [-1, 0]. The mean force
p = (1/N) sum f_k e^{i phi_k} bends the goal direction h: a = (h + beta p) / |h + beta p|.
Then omega = K_p e with e the angle of a in the robot frame, and u = cos(e)^gamma u_max while
|e| < pi/2, else 0 (turn in place).
"""

from __future__ import annotations

import math

from kobot.controller.jit import hot_jitable, jitable

from .geometry import wrap_angle_rad
from .layout import (
    N_RNB_SECTORS,
    OBS_DT_S,
    OBS_RNB_CLASS,
    OBS_RNB_RANGE_M,
    RNB_CLASS_OBSTACLE,
)

# Unit vectors of the sector bearings, so the force needs no trigonometry at run time.
SECTOR_COS = tuple(math.cos(2.0 * math.pi * k / N_RNB_SECTORS) for k in range(N_RNB_SECTORS))
SECTOR_SIN = tuple(math.sin(2.0 * math.pi * k / N_RNB_SECTORS) for k in range(N_RNB_SECTORS))


@jitable
def sector_bearing_rad(k):
    return 2.0 * math.pi * k / N_RNB_SECTORS


@hot_jitable
def obstacle_force(obs, avoid_range_m, sigma_d, quadratic):
    """Mean virtual force (x forward, y left) of the obstacles in range; (0, 0) when none.

    Takes the parameters as scalars: in compiled code every array passed to a function costs a
    pair of atomic reference-count updates, which dominate a step this small.
    """
    px = 0.0
    py = 0.0
    for k in range(N_RNB_SECTORS):
        if obs[OBS_RNB_CLASS + k] != RNB_CLASS_OBSTACLE:
            continue
        sigma = obs[OBS_RNB_RANGE_M + k]
        if not sigma < avoid_range_m:
            continue
        sigma = min(sigma, sigma_d)  # beyond sigma_d an obstacle neither pushes nor pulls
        if quadratic:
            f = -((sigma - sigma_d) * (sigma - sigma_d)) / (sigma_d * sigma_d)
        else:
            f = (sigma - sigma_d) / sigma_d
        px += f * SECTOR_COS[k]
        py += f * SECTOR_SIN[k]
    return px / N_RNB_SECTORS, py / N_RNB_SECTORS


@jitable
def clamp_turn_rate(omega, limit):
    if omega > limit:
        return limit
    if omega < -limit:
        return -limit
    return omega


@jitable
def steer(goal_x, goal_y, goal_dist_m, obs, params):
    """(v, omega) towards a goal direction (robot frame, any length > 0), bent by the obstacle force.

    goal_dist_m caps the forward speed so the robot does not overshoot a target within one
    step (pass inf when walking with no target). Written to need no trigonometry when the way
    is clear and the goal is straight ahead, the most common step by far in a simulation.
    """
    px, py = obstacle_force(obs, params.avoid_range_m, params.avoid_desired_m,
                            params.avoid_quadratic != 0.0)
    beta = params.avoid_beta
    if goal_x == 1.0 and goal_y == 0.0:
        # the walk's goal: already a unit vector (x / sqrt(x * x) would give the same bits)
        ax = 1.0 + beta * px
        ay = beta * py
    else:
        norm = math.sqrt(goal_x * goal_x + goal_y * goal_y)
        ax = goal_x / norm + beta * px
        ay = goal_y / norm + beta * py
    if ax == 1.0 and ay == 0.0:
        # Clear path straight ahead, the most common step by far: e = 0 and cos(e) = 1
        # exactly, so skip the square root and divisions of the general case below.
        omega = clamp_turn_rate(params.kp_heading_per_s * 0.0, params.omega_max_rad_s)
        v = params.u_max_m_s
        dt = obs[OBS_DT_S]
        if dt > 0.0 and v * dt > goal_dist_m:
            v = goal_dist_m / dt
        return v, omega
    if ay == 0.0:
        # Straight ahead, or exactly behind (goal and obstacles cancel or reverse): turn round
        # to the left rather than stand still.
        e = 0.0 if ax > 0.0 else math.pi
    else:
        e = math.atan2(ay, ax)
    omega = clamp_turn_rate(params.kp_heading_per_s * e, params.omega_max_rad_s)
    if ax <= 0.0:  # |e| >= pi/2: turn in place
        return 0.0, omega
    cos_e = ax / math.sqrt(ax * ax + ay * ay)
    gamma = params.avoid_gamma
    if gamma == 1.0:
        v = cos_e * params.u_max_m_s
    else:
        v = cos_e**gamma * params.u_max_m_s
    dt = obs[OBS_DT_S]
    if dt > 0.0 and v * dt > goal_dist_m:
        v = goal_dist_m / dt
    return v, omega


@jitable
def turn_towards(target_heading_rad, heading_rad, params):
    """Turn rate of an in-place turn towards an odometric heading, and whether it is done."""
    e = wrap_angle_rad(target_heading_rad - heading_rad)
    if abs(e) <= params.turn_tol_rad:
        return 0.0, True
    return clamp_turn_rate(params.kp_heading_per_s * e, params.omega_max_rad_s), False


@jitable
def front_obstacle_m(obs):
    """Range of the closest obstacle (not robot) in the three front sectors; inf when none."""
    best = math.inf
    for k in (N_RNB_SECTORS - 1, 0, 1):
        if obs[OBS_RNB_CLASS + k] == RNB_CLASS_OBSTACLE and obs[OBS_RNB_RANGE_M + k] < best:
            best = obs[OBS_RNB_RANGE_M + k]
    return best
