"""Swarm behaviours (BEECLUST, LBA, RLA, SRLA), written once and run everywhere.

Each behaviour is one module (beeclust, lba, rla, srla) whose step works on flat float64 arrays
(see :mod:`.layout`) and a typed parameter record (:mod:`.params`) in the subset of
Python numba compiles. The Pi calls them interpreted; the batch simulator compiles them inline
through :func:`kobot.controller.jit.jitable`. See README.md in this folder for every choice made
where the source is ambiguous. The algorithms are listed once in :mod:`.algorithms`.

The names below are loaded on first use (PEP 562), so that importing a light submodule
(``algorithms``, ``params``) for command-line help does not load numpy or numba.
"""

import importlib

_EXPORTS = {
    "ALGO_BEECLUST": "algorithms",
    "ALGO_LBA": "algorithms",
    "ALGO_NAMES": "algorithms",
    "ALGO_RLA": "algorithms",
    "ALGO_SRLA": "algorithms",
    "BehaviourParams": "params",
    "algo_code": "dispatch",
    "behaviour_step": "dispatch",
    "merge_q": "qtable",
    "new_command": "state",
    "new_observation": "state",
    "new_state": "state",
    "uses_q_table": "dispatch",
}

__all__ = [
    "ALGO_BEECLUST",
    "ALGO_LBA",
    "ALGO_NAMES",
    "ALGO_RLA",
    "ALGO_SRLA",
    "BehaviourParams",
    "algo_code",
    "behaviour_step",
    "merge_q",
    "new_command",
    "new_observation",
    "new_state",
    "uses_q_table",
]


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
