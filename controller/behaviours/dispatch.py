"""One entry point for every algorithm: the robot and the simulator call behaviour_step(code, ...).

Each algorithm is one module (beeclust.py, lba.py, rla.py, srla.py) with its registry entry and
its `step`: the shared skeleton (skeleton.py: begin, the social situation and turn, the end)
around its own rules. One function for all four lets the simulator run any algorithm from one
compiled loop. The dispatch is inlined into it; each algorithm's `step` is one call (compiled
once on its own; the helpers inside it are inlined into it): the four steps inlined into the
simulator's one loop made numba's compile of that loop (which a first `make demo` waits for)
more than twice as long, for a few per cent of the loop's speed (docs/performance.md).
"""

from __future__ import annotations

from kobot.controller.jit import hot_jitable

from . import beeclust, lba, rla, srla
from .algorithms import ALGO_BEECLUST, ALGO_LBA, ALGO_RLA, algorithm


@hot_jitable
def behaviour_step(algo_code, state, q, params, obs, rand, cmd):
    """One control step of the algorithm `algo_code` (ALGO_*); see each module for its rules."""
    if algo_code == ALGO_BEECLUST:
        beeclust.step(state, q, params, obs, rand, cmd)
    elif algo_code == ALGO_LBA:
        lba.step(state, q, params, obs, rand, cmd)
    elif algo_code == ALGO_RLA:
        rla.step(state, q, params, obs, rand, cmd)
    else:
        srla.step(state, q, params, obs, rand, cmd)


def algo_code(name):
    """ALGO_* code of an algorithm name (see algorithms.py for the list)."""
    return algorithm(name).code


def uses_q_table(code):
    """True for the algorithms that learn a Q-table (RLA, SRLA)."""
    return algorithm(int(code)).uses_q_table
