"""Exploration schedules for the epsilon-greedy action choice of RLA/SRLA.

Epsilon is a pure function of nu, the number of actions the robot has picked at a new landmark
(or of its Q updates), so it needs no state of its own and is the same on a robot and in the
simulator. VDBE (value-difference based exploration, the reference simulator's other schedule)
keeps one epsilon per state in the behaviour state, updated with the Q table (qtable.update_q).
"""

from __future__ import annotations

import math

from kobot.controller.jit import jitable

from .layout import (
    EPS_CONSTANT,
    EPS_COUNT_UPDATES,
    EPS_DECAY,
    EPS_VDBE,
    STATE_LM_CHANGES,
    STATE_N_UPDATES,
    STATE_VDBE_EPS,
)
from .params import EPS_SCHEDULE_NAMES  # noqa: F401  (the schedules' names, re-exported)


@jitable
def epsilon_at(params, nu):
    """Exploration probability for the nu-th landmark change (nu = 0, 1, ...)."""
    schedule = int(params.eps_schedule)
    if schedule == EPS_CONSTANT:
        eps = params.eps0
    elif schedule == EPS_DECAY:
        eps = params.eps0 * params.eps_decay ** nu
    else:
        # Cyclic: starts fully exploring, becomes greedy at nu = p/2 and explores again at nu = p,
        # so a swarm keeps re-checking its table when the world (or its neighbours) change.
        eps = 0.5 * (1.0 + math.cos(2.0 * math.pi * nu / params.eps_period))
    floor = params.eps_min
    eps = max(eps, floor)
    eps = min(eps, 1.0)
    return eps



@jitable
def epsilon_for(params, state, row):
    """Exploration probability of a choice in Q-table row `row`: VDBE's epsilon of that state,
    else the schedule at nu (actions started, or Q updates with epsilon_counts = "updates")."""
    if int(params.eps_schedule) == EPS_VDBE:
        eps = max(state[STATE_VDBE_EPS + row], params.eps_min)
        return min(eps, 1.0)
    if int(params.epsilon_counts) == EPS_COUNT_UPDATES:
        return epsilon_at(params, state[STATE_N_UPDATES])
    return epsilon_at(params, state[STATE_LM_CHANGES])
