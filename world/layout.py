"""The world engine's array layout: the fields of the state, noise and sensor arrays.

``world``   float64 (n_trials, W_SIZE, n_robots): the pose, odometry and bookkeeping of every
            robot, one field per ``W_*`` index (``world[:, W_X]`` is the (n_trials, n_robots)
            x; ``world[t]`` is one trial's state, what the per-trial kernels take as ``wt``).
``noise``   float64 (n_trials, n_robots, NZ_SIZE): one step's uniforms for every robot. A value of
            0.5 means "no error" for every noise term, so an array of 0.5 switches noise off.
``sense``   float64 (n_trials, n_robots, S_SIZE): what each robot's sensors report (``S_*``).
"""

from __future__ import annotations

import math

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
S_FLOOR = 0          # intensity 0..255 at the robot centre
S_ON_CUE = 1         # 1 inside the cue radius (the NAS criterion), else 0
S_LM_INDEX = 2       # landmark index seen, -1 for none
S_LM_ARUCO_ID = 3    # its ArUco ID, -1 for none
S_LM_DIST_M = 4
S_LM_BEARING_RAD = 5
S_LM_NORMAL_RAD = 6  # bearing of the marker's inward normal in the robot frame
S_RNB_RANGE_M = 7    # 8 values; inf when the sector sees nothing
S_RNB_CLASS = 15     # 8 values; RNB_NONE / RNB_OBSTACLE / RNB_ROBOT
S_RNB_ID = 23        # 8 values; index of the robot seen, -1 for none
S_SIZE = 31
# Flags of the reference simulator's mechanics, after the fixed record: only in a sense array
# of S_SIZE_MECH columns (the batch simulator's), written only when the mechanic is on.
S_BLOCKED = S_SIZE   # 1 when this step's move was not made (blocked_move_distance_m)
S_WALL_HIT = S_SIZE + 1  # 1 when the robot was turned away from a wall (wall_reflect_distance_m)
S_AIMED = S_SIZE + 2  # input: 1 while the robot's heading was last set by an aim (unwrapped_aim_headings)
S_SIZE_MECH = S_SIZE + 3

RNB_NONE = 0
RNB_OBSTACLE = 1
RNB_ROBOT = 2
