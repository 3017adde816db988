"""The world engine's array layout: the fields of the state, noise and sensor arrays.

``world``   float64 (n_trials, W_SIZE, n_robots): the pose, odometry and bookkeeping of every
            robot, one field per ``W_*`` index (``world[:, W_X]`` is the (n_trials, n_robots)
            x; ``world[t]`` is one trial's state, what the per-trial kernels take as ``wt``).
``noise``   float64 (n_trials, n_robots, NZ_SIZE): one step's uniforms for every robot. A value of
            0.5 means "no error" for every noise term, so an array of 0.5 switches noise off.
``sense``   float64 (n_trials, n_robots, S_SIZE): what each robot's sensors report (``S_*``),
            in the behaviours' observation layout (see below).
"""

from __future__ import annotations

import math

from kobot.controller.behaviours import layout as _obs

PI = math.pi
TWO_PI = 2.0 * math.pi
N_SECTORS = 8
SECTOR_RAD = TWO_PI / N_SECTORS
HALF_SECTOR_RAD = SECTOR_RAD / 2.0

# ---- world state fields: world[:, W_*] is an (n_trials, n_robots) array ------------------------
W_X = 0
W_Y = 1
W_THETA = 2
W_COS_THETA = 3      # cached, so a robot that does not turn costs no trigonometry
W_SIN_THETA = 4
W_PREV_X = 5         # position before the last move: the contact solver's safe fallback
W_PREV_Y = 6
W_ODO_AIM_X = 7      # where the encoders say the robot went in the last move (world frame)
W_ODO_AIM_Y = 8
W_ODO_AIM_THETA = 9
# Odometry is kept as the rigid transform from the world frame to the robot's odometry frame:
# odo = R(off_theta) * pose + off. A move the encoders see exactly leaves it unchanged; slip,
# pushes, blocked tracks and odometry noise shift it. The odometry pose is derived when read
# (odometry_pose), so a noise-free robot that is not pushed costs nothing here.
W_ODO_OFF_X = 10
W_ODO_OFF_Y = 11
W_ODO_OFF_THETA = 12
W_ODO_OFF_COS = 13
W_ODO_OFF_SIN = 14
W_TRACK_LEFT_M = 15  # cumulative track travel as the encoders see it (commanded, before slip)
W_TRACK_RIGHT_M = 16
W_SIZE = 17

# ---- noise uniforms per robot and step ----------------------------------------------------------
NZ_SLIP_LEFT = 0
NZ_SLIP_RIGHT = 1
NZ_ODO_DIST = 2
NZ_ODO_HEADING = 3
NZ_RNB_RANGE = 4     # 8 values, one per sector
NZ_CAM_DIST = 12
NZ_CAM_BEARING = 13
NZ_CAM_NORMAL = 14
NZ_SIZE = 15
#: the wall reflection's uniform, after the noise terms: only in a world with
#: wall_reflect_distance_m > 0, whose noise arrays are WorldConfig.noise_width wide
NZ_REFLECT = NZ_SIZE

# ---- sensor record per robot --------------------------------------------------------------------
# The record is laid out as the behaviours' observation (kobot.controller.behaviours.layout,
# OBS_*), with the world's own fields after it, so the batch simulator hands a robot's record to
# its behaviour as it is: the loop writes the observation's time and odometry fields (OBS_T_S,
# OBS_DT_S, OBS_ODO_*) before each behaviour step, and the world writes everything else.
S_FLOOR = _obs.OBS_FLOOR                  # intensity 0..255 at the robot centre
S_LM_INDEX = _obs.OBS_LM_INDEX            # landmark index seen, -1 for none
S_LM_DIST_M = _obs.OBS_LM_DIST_M
S_LM_BEARING_RAD = _obs.OBS_LM_BEARING_RAD
S_LM_NORMAL_RAD = _obs.OBS_LM_NORMAL_RAD  # bearing of the marker's inward normal in the robot frame
S_RNB_RANGE_M = _obs.OBS_RNB_RANGE_M      # 8 values; inf when the sector sees nothing
S_RNB_CLASS = _obs.OBS_RNB_CLASS          # 8 values; RNB_NONE / RNB_OBSTACLE / RNB_ROBOT
S_RNB_ID = _obs.OBS_RNB_ID                # 8 values; index of the robot seen, -1 for none
# Flags of the reference simulator's mechanics, written only when the mechanic is on (0 otherwise)
S_BLOCKED = _obs.OBS_BLOCKED              # 1 when this step's move was not made (blocked_move_distance_m)
S_WALL_HIT = _obs.OBS_WALL_HIT            # 1 when the robot was turned away from a wall (wall_reflect_distance_m)
# the world's own fields, after the observation
S_ON_CUE = _obs.OBS_SIZE                  # 1 inside the cue radius (the NAS criterion), else 0
S_LM_ARUCO_ID = S_ON_CUE + 1              # the landmark's ArUco ID, -1 for none
S_AIMED = S_LM_ARUCO_ID + 1               # input: 1 while the heading was last set by an aim
#                                           (unwrapped_aim_headings)
#: 0 when every RnB sector is known to be empty (inf, RNB_NONE, -1), so clearing it again costs
#: nothing; 1 when a sector may hold a reading (set by whatever writes one)
S_RNB_WRITTEN = S_AIMED + 1
S_SIZE = S_RNB_WRITTEN + 1
#: the record with the mechanics' flags: the same record (they are part of it)
S_SIZE_MECH = S_SIZE

RNB_NONE = 0
RNB_OBSTACLE = 1
RNB_ROBOT = 2
