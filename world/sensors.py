"""Sensing: the RnB board's eight sectors (robots and walls) and the Pi camera's landmarks.

- RnB: 8 sectors of 45 deg, sector k centred on bearing k*45 deg (0 = front, counter-clockwise).
  A range is measured from the robot's rim: for another robot it is the centre distance minus
  both radii and the robot goes into the sector holding the bearing of its centre; for a wall
  it is the distance from the robot's centre to the wall along the sector's ray closest to the
  wall's perpendicular, minus the robot radius. Each sector reports its nearest object.
- Camera: at the robot's centre looking along the heading. A landmark is detected when its centre
  is within ``camera_range_m``, within half the field of view of the heading and viewed no more
  obliquely than ``camera_max_incidence_rad``; the nearest such landmark is reported.

The robot-robot readings come from a pass over pairs; the contact solver (world/contacts.py) runs
that pass itself on its last, contact-free sweep, so a step costs one pass, not two.
"""

from __future__ import annotations

import math

import numpy as np

from kobot.controller.geometry import wrap_angle_rad
from kobot.controller.jit import hot_jitable, jitable
from kobot.world.config import (
    LM_ARUCO_ID,
    LM_NORMAL_RAD,
    LM_STRIDE,
    LM_X_M,
    LM_Y_M,
    P_ARENA_H_M,
    P_ARENA_W_M,
    P_CAM_BEARING_NOISE_RAD,
    P_CAM_DIST_NOISE_M,
    P_CAM_FOV_RAD,
    P_CAM_MAX_INCIDENCE_RAD,
    P_CAM_RANGE_M,
    P_LM_BASE,
    P_N_LANDMARKS,
    P_RNB_MAX_RANGE_M,
    P_RNB_RANGE_NOISE_M,
    P_RNB_SENSES_WALLS,
    P_ROBOT_RADIUS_M,
)
from kobot.world.floor import floor_intensity, on_cue
from kobot.world.layout import (
    HALF_SECTOR_RAD,
    N_SECTORS,
    NZ_CAM_BEARING,
    NZ_CAM_DIST,
    NZ_CAM_NORMAL,
    NZ_RNB_RANGE,
    PI,
    RNB_NONE,
    RNB_OBSTACLE,
    RNB_ROBOT,
    S_FLOOR,
    S_LM_ARUCO_ID,
    S_LM_BEARING_RAD,
    S_LM_DIST_M,
    S_LM_INDEX,
    S_LM_NORMAL_RAD,
    S_ON_CUE,
    S_RNB_CLASS,
    S_RNB_ID,
    S_RNB_RANGE_M,
    S_RNB_WRITTEN,
    SECTOR_RAD,
    W_THETA,
    W_X,
    W_Y,
)


@hot_jitable
def sector_of(bearing_rad):
    """The RnB sector (0..7, 0 = front, counter-clockwise) holding a robot-frame bearing."""
    k = math.floor(wrap_angle_rad(bearing_rad) / SECTOR_RAD + 0.5)
    return (k + N_SECTORS) % N_SECTORS


@hot_jitable
def clear_sectors(st, n):
    """Every robot's RnB sectors empty (those already empty are left as they are)."""
    for i in range(n):
        if st[i, S_RNB_WRITTEN] == 0.0:
            continue
        for k in range(N_SECTORS):
            st[i, S_RNB_RANGE_M + k] = math.inf
            st[i, S_RNB_CLASS + k] = RNB_NONE
            st[i, S_RNB_ID + k] = -1.0
        st[i, S_RNB_WRITTEN] = 0.0


@hot_jitable
def _robot_into_sector(st, i, j, bearing_rad, rng):
    k = sector_of(bearing_rad)
    if rng < st[i, S_RNB_RANGE_M + k]:
        st[i, S_RNB_RANGE_M + k] = rng
        st[i, S_RNB_CLASS + k] = RNB_ROBOT
        st[i, S_RNB_ID + k] = j
        st[i, S_RNB_WRITTEN] = 1.0


@hot_jitable
def robot_pair_seen(wt, st, i, j, dx, dy, d2, two_r, reach):
    """Robots i and j (j - i = (dx, dy), centres within reach + 2r) report each other."""
    rng = max(math.sqrt(d2) - two_r, 0.0)
    if rng > reach:  # the squared-distance test let a rounding error through
        return
    b = math.atan2(dy, dx)
    _robot_into_sector(st, i, j, b - wt[W_THETA, i], rng)
    _robot_into_sector(st, j, i, b + PI - wt[W_THETA, j], rng)


@hot_jitable
def near_count(xs, ys, i, reach2):
    """How many robots j > i have their centre within sqrt(reach2) of robot i's (a count
    without branches, so the compiler runs it over four robots at a time)."""
    xi = xs[i]
    yi = ys[i]
    count = 0
    for j in range(i + 1, xs.shape[0]):
        # an unsigned index: compiled code then skips the negative-index wrap-around, which
        # turns the four-at-a-time loads into element-by-element ones (measured: about half
        # the time of this count for 20 robots)
        u = np.uint64(j)
        dx = xs[u] - xi
        dy = ys[u] - yi
        count += not (dx * dx + dy * dy > reach2)
    return count


@hot_jitable
def rnb_reach(params):
    """Largest rim-to-rim range that is recorded before noise (noise can bring it inside)."""
    return params[P_RNB_MAX_RANGE_M] + params[P_RNB_RANGE_NOISE_M]


@jitable
def robots_into_sectors(params, wt, st):
    """RnB readings of robots by robots, from a pass over all pairs (sectors cleared before)."""
    n = wt.shape[1]
    two_r = 2.0 * params[P_ROBOT_RADIUS_M]
    reach = rnb_reach(params)
    centre_reach = reach + two_r
    centre_reach2 = centre_reach * centre_reach
    xs = wt[W_X]
    ys = wt[W_Y]
    for i in range(n):
        if near_count(xs, ys, i, centre_reach2) == 0:
            continue
        xi = xs[i]
        yi = ys[i]
        for j in range(i + 1, n):
            dx = xs[j] - xi
            dy = ys[j] - yi
            d2 = dx * dx + dy * dy
            if d2 <= centre_reach2:
                robot_pair_seen(wt, st, i, j, dx, dy, d2, two_r, reach)


@jitable
def _wall_into_sectors(st, i, perp_m, outward_bearing_rad, r, reach):
    """Report a wall at perpendicular distance perp_m (centre to wall) in the sectors it falls in."""
    k0 = sector_of(outward_bearing_rad)
    for m in range(-2, 3):
        k = (k0 + m + N_SECTORS) % N_SECTORS
        off = abs(wrap_angle_rad(outward_bearing_rad - k * SECTOR_RAD)) - HALF_SECTOR_RAD
        off = max(off, 0.0)
        if off >= 0.5 * PI:
            continue
        # cos(off) <= 1 - off^2/2 + off^4/24: a wall this far along the ray is surely out of
        # reach, which spares the cosine (the margin is far beyond the rounding of the test)
        off2 = off * off
        if perp_m > (reach + r) * (1.0 - 0.5 * off2 + off2 * off2 / 24.0) * (1.0 + 1e-9):
            continue
        # inside the sector the ray along the perpendicular is used: cos(0) = 1 exactly
        rng = (perp_m if off == 0.0 else perp_m / math.cos(off)) - r
        rng = max(rng, 0.0)
        if rng <= reach and rng < st[i, S_RNB_RANGE_M + k]:
            st[i, S_RNB_RANGE_M + k] = rng
            st[i, S_RNB_CLASS + k] = RNB_OBSTACLE
            st[i, S_RNB_ID + k] = -1.0
            st[i, S_RNB_WRITTEN] = 1.0


@hot_jitable
def _camera_pick(params, x, y, th, cam_r2, half_fov, cos_max_inc):
    """The nearest landmark the camera detects: (index or -1, squared distance, bearing)."""
    best = -1
    best_d2 = math.inf
    best_b = 0.0
    for k in range(int(params[P_N_LANDMARKS])):
        base = P_LM_BASE + LM_STRIDE * k
        dx = params[base + LM_X_M] - x
        dy = params[base + LM_Y_M] - y
        d2 = dx * dx + dy * dy
        if d2 > cam_r2 or d2 >= best_d2:
            continue
        nrm = params[base + LM_NORMAL_RAD]
        d = math.sqrt(d2)
        # cosine of the angle between the marker's normal and the line from marker to robot
        if d > 0.0 and -(dx * math.cos(nrm) + dy * math.sin(nrm)) / d < cos_max_inc - 1e-12:
            continue
        b = wrap_angle_rad(math.atan2(dy, dx) - th)
        if abs(b) > half_fov:
            continue
        best = k
        best_d2 = d2
        best_b = b
    return best, best_d2, best_b


@hot_jitable
def landmark_wall_depth_m(params, w, h):
    """How deep inside the arena the landmark farthest from every wall sits (0 when all are on
    or beyond the walls, as by default): a robot whose centre is farther than camera range plus
    this from every wall sees no landmark (for a landmark whose nearest wall is e, the distance
    to it is at least the robot's distance to e minus the landmark's)."""
    depth = 0.0
    for k in range(int(params[P_N_LANDMARKS])):
        base = P_LM_BASE + LM_STRIDE * k
        lx = params[base + LM_X_M]
        ly = params[base + LM_Y_M]
        depth = max(depth, min(min(lx, w - lx), min(ly, h - ly)))
    return depth


@jitable
def sense_own(params, wt, nt, st):
    """Everything but the robot-robot readings: floor, walls, camera, then noise and range
    cut-off on every sector (robots included, so they must be in st already)."""
    n = wt.shape[1]
    r = params[P_ROBOT_RADIUS_M]
    max_rng = params[P_RNB_MAX_RANGE_M]
    rng_noise = params[P_RNB_RANGE_NOISE_M]
    reach = rnb_reach(params)
    w = params[P_ARENA_W_M]
    h = params[P_ARENA_H_M]
    sees_walls = params[P_RNB_SENSES_WALLS] != 0.0
    cam_r2 = params[P_CAM_RANGE_M] * params[P_CAM_RANGE_M]
    half_fov = 0.5 * params[P_CAM_FOV_RAD]
    cos_max_inc = math.cos(params[P_CAM_MAX_INCIDENCE_RAD])
    cam_dist_noise = params[P_CAM_DIST_NOISE_M]
    cam_bearing_noise = params[P_CAM_BEARING_NOISE_RAD]
    # beyond this from every wall no landmark is within camera range (the margin is far beyond
    # the rounding of the squared distances the camera compares)
    cam_clear_m = (params[P_CAM_RANGE_M] + landmark_wall_depth_m(params, w, h)) * (1.0 + 1e-9) + 1e-12
    for i in range(n):
        x = wt[W_X, i]
        y = wt[W_Y, i]
        th = wt[W_THETA, i]
        st[i, S_FLOOR] = floor_intensity(params, x, y)
        st[i, S_ON_CUE] = 1.0 if on_cue(params, x, y) else 0.0
        # walls: perpendicular distance and outward direction of each of the four
        if sees_walls:
            if x - r <= reach:
                _wall_into_sectors(st, i, x, PI - th, r, reach)
            if w - x - r <= reach:
                _wall_into_sectors(st, i, w - x, -th, r, reach)
            if y - r <= reach:
                _wall_into_sectors(st, i, y, -0.5 * PI - th, r, reach)
            if h - y - r <= reach:
                _wall_into_sectors(st, i, h - y, 0.5 * PI - th, r, reach)
        if min(min(x, w - x), min(y, h - y)) > cam_clear_m:
            best, best_d2, best_b = -1, math.inf, 0.0  # no landmark in range: spare the search
        else:
            best, best_d2, best_b = _camera_pick(params, x, y, th, cam_r2, half_fov, cos_max_inc)
        if best < 0:
            st[i, S_LM_INDEX] = -1.0
            st[i, S_LM_ARUCO_ID] = -1.0
            st[i, S_LM_DIST_M] = math.inf
            st[i, S_LM_BEARING_RAD] = 0.0
            st[i, S_LM_NORMAL_RAD] = 0.0
        else:
            base = P_LM_BASE + LM_STRIDE * best
            dist = math.sqrt(best_d2)
            nrm_b = wrap_angle_rad(params[base + LM_NORMAL_RAD] - th)
            if cam_dist_noise > 0.0:
                dist = max(0.0, dist + cam_dist_noise * (2.0 * nt[i, NZ_CAM_DIST] - 1.0))
            if cam_bearing_noise > 0.0:
                best_b = wrap_angle_rad(
                    best_b + cam_bearing_noise * (2.0 * nt[i, NZ_CAM_BEARING] - 1.0))
                nrm_b = wrap_angle_rad(nrm_b + cam_bearing_noise * (2.0 * nt[i, NZ_CAM_NORMAL] - 1.0))
            st[i, S_LM_INDEX] = best
            st[i, S_LM_ARUCO_ID] = params[base + LM_ARUCO_ID]
            st[i, S_LM_DIST_M] = dist
            st[i, S_LM_BEARING_RAD] = best_b
            st[i, S_LM_NORMAL_RAD] = nrm_b
        if rng_noise == 0.0 or st[i, S_RNB_WRITTEN] == 0.0:
            continue  # without noise nothing beyond max_rng was recorded; or nothing at all
        for k in range(N_SECTORS):
            if st[i, S_RNB_CLASS + k] == RNB_NONE:
                continue
            rng = max(0.0, st[i, S_RNB_RANGE_M + k]
                      + rng_noise * (2.0 * nt[i, NZ_RNB_RANGE + k] - 1.0))
            if rng > max_rng:
                st[i, S_RNB_RANGE_M + k] = math.inf
                st[i, S_RNB_CLASS + k] = RNB_NONE
                st[i, S_RNB_ID + k] = -1.0
            else:
                st[i, S_RNB_RANGE_M + k] = rng


@jitable
def sense_trial(params, wt, nt, st):
    """Fill st[i, :] for every robot i of one trial from its state wt (noise nt)."""
    clear_sectors(st, wt.shape[1])
    robots_into_sectors(params, wt, st)
    sense_own(params, wt, nt, st)
