"""A copy of the simulator's sources with issue 19's switches compiled out, to measure what they
cost a profile that uses none of them (issue 25: at most 20 %).

Every read of such a switch (a behaviour parameter, or a world parameter of the reference
simulator's mechanics) becomes the constant 0.0, so numba folds its branches away; nothing else
changes, so a profile with every switch off gives the same results from both trees.

    python scripts/sim_strip_switches.py /tmp/stripped      # writes /tmp/stripped/kobot/...
    PYTHONPATH=/tmp/stripped python -c "import kobot; print(kobot.__file__)"

Then time the bench scene (SRLA, default profile: no switch on) with and without that
PYTHONPATH, alternating (docs/performance.md, issue 25 item 1).
"""

from __future__ import annotations

import re
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LAYERS = ("controller", "world", "sim", "protocol", "emulator", "cli")
SWITCHES = ("encounter_pair_flags", "lba_vector_per_landmark", "lba_drive_straight",
            "lba_forget_after_hits", "wait_when_blocked", "turn_away_in_range", "goto_aim_once",
            "act_on_any_landmark", "turn_and_move", "q_greedy_zero")
WORLD_SWITCHES = ("P_INSTANT_TURNS", "P_BLOCKED_MOVE_DISTANCE_M", "P_WALL_REFLECT_DISTANCE_M",
                  "P_UNWRAPPED_AIM_HEADINGS")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: sim_strip_switches.py OUT_DIR", file=sys.stderr)
        return 2
    out = Path(argv[0]) / "kobot"
    if out.exists():
        shutil.rmtree(out)
    shutil.copytree(ROOT / "top", out, ignore=shutil.ignore_patterns("__pycache__"))
    for layer in LAYERS:
        shutil.copytree(ROOT / layer, out / layer, ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    for so in (ROOT / "emulator").glob("*.so"):
        shutil.copy2(so, out / "emulator")
    changed = 0
    for f in sorted((out / "controller" / "behaviours").glob("*.py")) + sorted(
            (out / "world").glob("*.py")) + [out / "sim" / "engine.py"]:
        text = f.read_text()
        new = text
        for name in SWITCHES:
            new = re.sub(r"\bparams\." + name + r"\b", "0.0", new)
        for name in WORLD_SWITCHES:
            new = re.sub(r"\bw?params\[" + name + r"\]", "0.0", new)
        if new != text:
            f.write_text(new)
            changed += 1
            print(f"stripped {f.relative_to(out.parent)}")
    print(f"{changed} files changed under {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
