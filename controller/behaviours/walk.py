"""The random walk all behaviours fall back on: forward at u_max, bent by the obstacle force.

Straight-line walking with a deterministic virtual force can lock a robot into a periodic path
(bouncing between two walls on one line). Spontaneous turns by U[-pi, pi) at a small Poisson rate
break such orbits; rate 0 gives the pure "forward until something happens" walk of the source.
"""

from __future__ import annotations

import math

from kobot.controller.jit import hot_jitable

from .avoidance import steer, turn_towards
from .encounter import start_turn
from .layout import (
    OBS_DT_S,
    OBS_ODO_THETA_RAD,
    STATE_TURN_TARGET_RAD,
)


@hot_jitable
def walk_step(state, obs, params, u_decide, u_angle):
    """(v, omega) of one step of the random walk (state in MODE_WALK).

    The draws come in as scalars (RAND_DECIDE, RAND_ANGLE) to keep arrays off this hot call.
    """
    rate = params.walk_turn_rate_hz
    # Probability rate * dt per step: the Poisson 1 - exp(-rate dt) to first order (rate dt is
    # ~0.02 at the defaults), and no exp() in the hottest path of the simulator.
    if rate > 0.0 and u_decide < rate * obs[OBS_DT_S]:
        theta = obs[OBS_ODO_THETA_RAD]
        start_turn(state, theta + (2.0 * u_angle - 1.0) * math.pi, False)
        omega, _ = turn_towards(state[STATE_TURN_TARGET_RAD], theta, params)
        return 0.0, omega
    return steer(1.0, 0.0, math.inf, obs, params)
