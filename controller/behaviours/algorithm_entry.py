"""What the registry knows of one swarm algorithm: its name, code and properties.

Each algorithm module (beeclust.py, lba.py, rla.py, srla.py) declares its own entry,
``ALGORITHM = Algorithm(...)``, beside its rules; algorithms.py collects them. Pure Python (no
numpy), so command-line help can list the algorithms without loading numpy.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Algorithm:
    #: the name on command lines and in config / experiment files
    name: str
    #: the ALGO_* code behaviour_step() dispatches on
    code: int
    #: how reports and plots write it
    label: str
    #: one line for --help
    summary: str
    #: learns a Q-table (n_states x n_actions) that is saved between runs
    uses_q_table: bool
    #: learns something (a Q-table, LBA's cue memory) that files.state keeps between runs
    keeps_state: bool
    #: needs the camera and the ArUco landmarks on a robot
    needs_landmarks: bool
    #: exchanges its Q-table with the robot it waits with (needs the inter-robot link)
    shares: bool
    #: matplotlib line style of its curves
    line_style: str
    #: matplotlib colour of its curves where one colour per algorithm is drawn
    colour: str
    #: the thesis' expected order of final NAS (0 best; None: not ranked in the thesis)
    thesis_rank: int | None
    #: what it learns besides a Q-table, kept in its state file: (counter key in the state file,
    #: the STATE_* field of the behaviour state holding it, "STATE_X+k" for the k-th of a block,
    #: int or float). The robot loop saves, restores and counts changes of these with no
    #: per-algorithm code; a field at 0 after the first is left out of the file (0 on restore).
    memory: tuple[tuple[str, str, type], ...] = ()
    #: the layout string of a saved state without a Q-table (a table learnt otherwise is refused)
    memory_layout: str = ""


def memory_index(layout, field: str) -> int:
    """The behaviour-state index a memory entry names: "STATE_X" or "STATE_X+k" (layout: the
    module holding the STATE_* constants)."""
    name, _, offset = field.partition("+")
    return int(getattr(layout, name.strip())) + (int(offset) if offset else 0)
