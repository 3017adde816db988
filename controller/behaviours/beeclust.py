"""BEECLUST: random walk with obstacle avoidance; on meeting a robot on the cue, wait.

The waiting time grows with the floor intensity (encounter.wait_time_s), so robots gather where
the cue is brightest without knowing where it is. Its step is the shared skeleton
(skeleton.py) with the random walk (walk.py) when nothing social goes on; every other algorithm
builds on it. Its parameters: the driving, avoidance, encounter and walk groups of
BehaviourParams (params.py).
"""

from __future__ import annotations

from kobot.controller.jit import jitable

from .algorithm_entry import Algorithm
from .encounter import social_active
from .layout import CMD_OMEGA_RAD_S, CMD_V_M_S, RAND_ANGLE, RAND_DECIDE
from .skeleton import begin_step, end_step, social_situation, social_turn
from .walk import walk_step

ALGORITHM = Algorithm(
    "beeclust", 0, "BEECLUST", "random walk; wait on the cue when meeting a robot",
    uses_q_table=False, keeps_state=False, needs_landmarks=False, shares=False,
    line_style=":", colour="tab:green", thesis_rank=2)


@jitable
def step(state, q, params, obs, rand, cmd):
    """One control step of BEECLUST; q is unused (pass a dummy (1, 1) array)."""
    cue = begin_step(params, obs, cmd)
    mode, sector = social_situation(state, params, obs)
    if social_active(mode, sector):
        social_turn(state, params, obs, rand, cmd, mode, sector)
    else:
        cmd[CMD_V_M_S], cmd[CMD_OMEGA_RAD_S] = walk_step(
            state, obs, params, rand[RAND_DECIDE], rand[RAND_ANGLE])
    end_step(state, cue)
