"""Exploration schedules for the epsilon-greedy action choice of RLA/SRLA.

Epsilon is a pure function of nu, the number of actions the robot has picked at a new landmark
(or of its Q updates), so it needs no state of its own and is the same on a robot and in the
simulator. VDBE (value-difference based exploration, the reference simulator's other schedule)
keeps one epsilon per state in the behaviour state, updated with the Q table (qtable.update_q).

The one exception is the sharing rule "meet-average" (the reference simulator's talk at 03d9b2e,
HEADER.py:618-620): two robots that average their tables both keep the smaller of their two
epsilons. There epsilon is a per-robot number that the schedule overwrites at the robot's next
Q update (cyclical, H:928-931) or multiplies there (classic, H:912-913), and that VDBE does not
read (H:840-841). So the smaller epsilon is kept in the state with the schedule's count when it
was taken: it holds until that count moves on, then the cyclic and constant schedules take over
again and the decay schedule goes on decaying from it.
"""

from __future__ import annotations

import math

from kobot.controller.jit import jitable

from .layout import (
    EPS_CONSTANT,
    EPS_COUNT_UPDATES,
    EPS_DECAY,
    EPS_VDBE,
    STATE_EPS_SHARED,
    STATE_EPS_SHARED_AT,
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
def schedule_count(params, state):
    """nu of the cyclic / decay schedules: actions started, or Q updates (epsilon_counts)."""
    if int(params.epsilon_counts) == EPS_COUNT_UPDATES:
        return state[STATE_N_UPDATES]
    return state[STATE_LM_CHANGES]


@jitable
def epsilon_for(params, state, row):
    """Exploration probability of a choice in Q-table row `row`: VDBE's epsilon of that state,
    else the schedule at nu (actions started, or Q updates with epsilon_counts = "updates"), or
    the smaller epsilon taken at a meeting (meet-average) while nu has not moved on since."""
    if int(params.eps_schedule) == EPS_VDBE:
        eps = max(state[STATE_VDBE_EPS + row], params.eps_min)
        return min(eps, 1.0)
    nu = schedule_count(params, state)
    shared = state[STATE_EPS_SHARED]
    if math.isnan(shared):
        return epsilon_at(params, nu)
    steps = nu - state[STATE_EPS_SHARED_AT]
    if int(params.eps_schedule) == EPS_DECAY:
        eps = shared * params.eps_decay ** steps
    elif steps == 0.0:
        eps = shared
    else:
        return epsilon_at(params, nu)
    eps = max(eps, params.eps_min)
    return min(eps, 1.0)


@jitable
def keep_smaller_epsilon(params, state_a, state_b):
    """meet-average: two robots that averaged their tables both keep the smaller epsilon
    (03d9b2e HEADER.py:618-620); VDBE's per-state epsilons are not touched (H:840-841)."""
    if int(params.eps_schedule) == EPS_VDBE:
        return
    eps = min(epsilon_for(params, state_a, 0), epsilon_for(params, state_b, 0))
    state_a[STATE_EPS_SHARED] = eps
    state_a[STATE_EPS_SHARED_AT] = schedule_count(params, state_a)
    state_b[STATE_EPS_SHARED] = eps
    state_b[STATE_EPS_SHARED_AT] = schedule_count(params, state_b)
