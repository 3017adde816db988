"""The swarm algorithms: the registry, collected from the one module of each algorithm.

Every list of algorithms in the project is read from :data:`ALGORITHMS`: the choices of
`kobot run`, `kobot sim`, `kobot bench` and experiment files, the robot loop (what it loads,
saves and shares), the simulator's engine, the plots' line styles and colours, and the codes
``ALGO_<NAME>`` the compiled step switches on. An algorithm is one module (beeclust.py, lba.py,
rla.py, srla.py): its registry entry ``ALGORITHM``, its rules and its ``step``. Adding one is a
module, its name in :data:`MODULES` and its branch in
:func:`kobot.controller.behaviours.dispatch.behaviour_step` (docs/design/recipes.md).

Importing the modules loads neither numpy nor numba (kobot.controller.jit registers with numba
only when something is compiled), so command-line help can list the algorithms cheaply.
"""

from __future__ import annotations

from . import beeclust, lba, rla, srla
from .algorithm_entry import Algorithm

#: one module per algorithm, each with its entry (ALGORITHM), its rules and its step
MODULES = (beeclust, lba, rla, srla)
ALGORITHMS: tuple[Algorithm, ...] = tuple(m.ALGORITHM for m in MODULES)

ALGO_NAMES: tuple[str, ...] = tuple(a.name for a in ALGORITHMS)
_BY_NAME = {a.name: a for a in ALGORITHMS}
_BY_CODE = {a.code: a for a in ALGORITHMS}
assert len(_BY_NAME) == len(_BY_CODE) == len(ALGORITHMS), "algorithm names and codes must be unique"
assert sorted(_BY_CODE) == list(range(len(ALGORITHMS))), "codes are 0..n-1 (they index arrays)"

# The codes dispatch.behaviour_step switches on: ALGO_<NAME> = its code.
ALGO_BEECLUST = beeclust.ALGORITHM.code
ALGO_LBA = lba.ALGORITHM.code
ALGO_RLA = rla.ALGORITHM.code
ALGO_SRLA = srla.ALGORITHM.code
#: ALGO_SHARES[code]: the algorithm exchanges Q-tables with the robot it waits with (SRLA)
ALGO_SHARES = tuple(a.shares for a in ALGORITHMS)


def algorithm(name_or_code) -> Algorithm:
    """The registry entry of an algorithm name ("srla", any case) or ALGO_* code."""
    if isinstance(name_or_code, Algorithm):
        return name_or_code
    if isinstance(name_or_code, int) and not isinstance(name_or_code, bool):
        if name_or_code in _BY_CODE:
            return _BY_CODE[name_or_code]
        raise ValueError(f"unknown algorithm code {name_or_code}: codes are 0..{len(ALGORITHMS) - 1}")
    key = str(name_or_code).strip().lower()
    if key not in _BY_NAME:
        raise ValueError(f"unknown algorithm {name_or_code!r}: choose one of {', '.join(ALGO_NAMES)}")
    return _BY_NAME[key]


def names(*, uses_q_table: bool | None = None, needs_landmarks: bool | None = None,
          shares: bool | None = None) -> tuple[str, ...]:
    """Names of the algorithms with the given properties (None: either)."""
    out = []
    for a in ALGORITHMS:
        if uses_q_table is not None and a.uses_q_table != uses_q_table:
            continue
        if needs_landmarks is not None and a.needs_landmarks != needs_landmarks:
            continue
        if shares is not None and a.shares != shares:
            continue
        out.append(a.name)
    return tuple(out)


def thesis_order(present) -> list[str]:
    """The names in `present` that the thesis ranks, best first (its expected NAS order)."""
    ranked = [a for a in ALGORITHMS if a.thesis_rank is not None and a.name in present]
    return [a.name for a in sorted(ranked, key=lambda a: a.thesis_rank)]
