"""Index layout of the flat float64 arrays that cross the behaviour boundary.

The world engine (simulator) and the Pi-side control loop (robot) fill ``obs``; a behaviour step
reads it, updates ``state`` (and ``q``) in place and writes ``cmd``. Every index is a module-level
int so numba folds it into a constant. The table is pinned by docs/design/contracts.md
("Observation, command and randomness"); change it only together with every user.
"""

from __future__ import annotations

from .params import (  # noqa: F401  (re-exported: the step functions read them from here)
    EPS_CONSTANT,
    EPS_COUNT_UPDATES,
    EPS_CYCLIC,
    EPS_DECAY,
    EPS_VDBE,
    LBA_MAX_LANDMARKS,
    Q_FIRST_FROM_ZERO,
    Q_FIRST_TAKE_REWARD,
    SHARE_CUE_MAX_ALL,
    SHARE_MEET_AVERAGE,
    SHARE_PAIR_MAX_AT_WAIT,
    VDBE_MAX_STATES,
    WAIT_FORMULA_LINEAR,
    WAIT_FORMULA_QUADRATIC,
)

# ---------------------------------------------------------------------------------------------
# Range-and-bearing geometry: sector k looks at bearing 2*pi*k/N_RNB_SECTORS (CCW, 0 = front).
N_RNB_SECTORS = 8

RNB_CLASS_NONE = 0
RNB_CLASS_OBSTACLE = 1
RNB_CLASS_ROBOT = 2

NO_LANDMARK = -1  # OBS_LM_INDEX when no landmark is in view
NO_ROBOT = -1  # OBS_RNB_ID / CMD_PARTNER_ID when there is no robot

# ---------------------------------------------------------------------------------------------
# Observation: one robot, one control step.
OBS_T_S = 0  # time since start, s
OBS_DT_S = 1  # length of this control step, s
OBS_FLOOR = 2  # floor intensity 0..255
OBS_LM_INDEX = 3  # landmark seen 0..n_landmarks-1, or NO_LANDMARK
OBS_LM_DIST_M = 4  # landmark centre: distance from the robot, m
OBS_LM_BEARING_RAD = 5  # landmark centre: bearing, CCW from the robot's heading, rad
OBS_LM_NORMAL_RAD = 6  # bearing (robot frame) of the marker's normal, pointing into the arena
OBS_ODO_X_M = 7  # the robot's own odometry pose (its own frame)
OBS_ODO_Y_M = 8
OBS_ODO_THETA_RAD = 9
OBS_RNB_RANGE_M = 10  # + k, k = 0..7: range in sector k, inf when nothing
OBS_RNB_CLASS = OBS_RNB_RANGE_M + N_RNB_SECTORS  # + k: RNB_CLASS_*
OBS_RNB_ID = OBS_RNB_CLASS + N_RNB_SECTORS  # + k: robot ID seen in sector k, NO_ROBOT when none
# Flags of the simulator's mechanics (0 on a robot and in worlds without them):
OBS_BLOCKED = OBS_RNB_ID + N_RNB_SECTORS  # 1: the last move was not made (another robot too close)
OBS_WALL_HIT = OBS_BLOCKED + 1  # 1: the world turned the robot away from a wall (its reflection)
OBS_SIZE = OBS_WALL_HIT + 1

# ---------------------------------------------------------------------------------------------
# Command written by a behaviour step.
CMD_V_M_S = 0  # forward speed, m/s (never negative: no backward motion is used)
CMD_OMEGA_RAD_S = 1  # turn rate, rad/s, CCW positive
CMD_WAITING = 2  # 1 while waiting on the cue after a robot encounter
CMD_PARTNER_ID = 3  # robot ID the robot is waiting with, NO_ROBOT otherwise
CMD_SHARE = 4  # 1 on the step the behaviour wants a Q-table exchange with CMD_PARTNER_ID (SRLA)
CMD_AIMED = 5  # 1 while the heading was last set by aiming at a target (LBA's straight return)
CMD_SIZE = 6

# ---------------------------------------------------------------------------------------------
# Random numbers: RAND_PER_STEP uniforms in [0, 1) drawn by the caller for each robot step.
# Each draw has one job per step; the branches that share a draw are mutually exclusive.
RAND_DECIDE = 0  # epsilon test when picking an action; spontaneous-turn test while walking
RAND_PICK = 1  # which action (exploration, or among equal greedy values)
RAND_ANGLE = 2  # turn angle after an encounter, or of a spontaneous random-walk turn
RAND_PER_STEP = 3

# ---------------------------------------------------------------------------------------------
# Per-robot behaviour state.
MODE_WALK = 0  # forward at u_max with obstacle avoidance (random walk)
MODE_WAIT = 1  # stopped on the cue after meeting a robot
MODE_TURN = 2  # turning in place to STATE_TURN_TARGET_RAD, then back to MODE_WALK
MODE_GOTO = 3  # driving by odometry to (STATE_TARGET_X_M, STATE_TARGET_Y_M): RLA/SRLA action, LBA return

STATE_MODE = 0
STATE_WAIT_UNTIL_S = 1  # end of the current wait
STATE_TURN_TARGET_RAD = 2  # odometric heading the turn ends at
STATE_PARTNER_ID = 3  # robot met at the start of the current wait, NO_ROBOT otherwise
STATE_IGNORE_ROBOTS_UNTIL_S = 4  # after an encounter: robots are not met again before this time
STATE_LAST_LM = 5  # landmark the last action started from (not used again right away), -1 none
STATE_ACTION = 6  # action index being executed, -1 none (LBA return: -1 as well)
STATE_ACTION_ROW = 7  # Q-table row (state) the running action was picked in
STATE_TARGET_X_M = 8  # odometric target of the running action / LBA return
STATE_TARGET_Y_M = 9
STATE_ACTION_DEADLINE_S = 10  # give up the running action (no reward) after this time
STATE_LM_CHANGES = 11  # nu: number of actions picked at a new landmark (drives the epsilon schedule)
STATE_N_UPDATES = 12  # Q-table updates so far
STATE_LAST_REWARD = 13  # last reward applied (for logs), nan before the first
STATE_N_WAITS = 14  # number of waits started
STATE_WALK_SINCE_S = 15  # when the robot last started walking without an action (no-landmark state)
STATE_SEEN_LM = 16  # LBA: last landmark seen, -1 none
STATE_SEEN_LM_X_M = 17  # LBA: its position in the odometry frame
STATE_SEEN_LM_Y_M = 18
STATE_SEEN_LM_NORMAL_RAD = 19  # LBA: its normal in the odometry frame
STATE_LBA_LM = 20  # LBA memory: landmark the cue was found from, -1 none
STATE_LBA_ALONG_M = 21  # LBA memory: cue position along the landmark's normal, m
STATE_LBA_ACROSS_M = 22  # LBA memory: cue position across the normal (CCW side positive), m
STATE_ON_CUE_PREV = 23  # 1 when the previous step was on the cue
STATE_EPSILON = 24  # epsilon used at the last action choice (for logs)
STATE_RESUME_GOTO = 25  # 1: a wait interrupted the running action, which goes on after it (aim once)
# encounter_pair_flags (the simulator's per-pair meeting flags, R16): the robot whose pair flag is
# set, when that pair met, and until when it is not met again (inf: from the end of the turn-away)
STATE_PAIR_ID = 26  # NO_ROBOT when none
STATE_PAIR_SINCE_S = 27
STATE_PAIR_UNTIL_S = 28
STATE_VDBE_EPS = 29  # + row, row < VDBE_MAX_STATES: VDBE's epsilon of each state
# LBA with lba_vector_per_landmark (one vector per landmark k < LBA_MAX_LANDMARKS):
STATE_LBA_WANTS_VECTOR = STATE_VDBE_EPS + VDBE_MAX_STATES  # 1: saw a landmark with no vector
STATE_LBA_KNOWN = STATE_LBA_WANTS_VECTOR + 1  # + k: 1 when landmark k has a vector
STATE_LBA_VEC_ALONG_M = STATE_LBA_KNOWN + LBA_MAX_LANDMARKS  # + k: the cue spot along k's normal
STATE_LBA_VEC_ACROSS_M = STATE_LBA_VEC_ALONG_M + LBA_MAX_LANDMARKS  # + k: ... across it (CCW +)
STATE_LBA_HITS = STATE_LBA_VEC_ACROSS_M + LBA_MAX_LANDMARKS  # + k: returns from k that hit (LBA)
# meet-average's epsilon rule: the smaller epsilon taken at a meeting, nan none, and the schedule's
# count (nu) when it was taken
STATE_LBA_AIMED = STATE_LBA_HITS + LBA_MAX_LANDMARKS  # 1: the heading was last set by a return's aim
STATE_EPS_SHARED = STATE_LBA_AIMED + 1
STATE_EPS_SHARED_AT = STATE_EPS_SHARED + 1
# encounter_pair_flags_multi (the simulator's symmetric per-pair flags, R16, pairflags.py): slot
# j < N_PAIR_FLAGS holds a robot met (NO_ROBOT none), when the pair met, and until when it is not
# met again (inf: from the end of the turn-away)
N_PAIR_FLAGS = N_RNB_SECTORS
STATE_FLAG_ID = STATE_EPS_SHARED_AT + 1
STATE_FLAG_SINCE_S = STATE_FLAG_ID + N_PAIR_FLAGS
STATE_FLAG_UNTIL_S = STATE_FLAG_SINCE_S + N_PAIR_FLAGS
STATE_SIZE = STATE_FLAG_UNTIL_S + N_PAIR_FLAGS

# ---------------------------------------------------------------------------------------------
# Parameters: a typed record (a numpy record, its dtype record_dtype() in params.py), built by
# BehaviourParams.to_record(); a step reads ``params.w_max_s``. A new number field `foo_s` of
# BehaviourParams is the record's field ``foo_s`` with no edit here. The choice codes
# (WAIT_FORMULA_*, EPS_*, Q_FIRST_*, SHARE_*) are defined in params.py and re-exported above.
