"""What the reference simulator's mechanics (issue 19) cost a profile that does not use them.

Builds two scratch copies of this checkout's package: one as it is, one with every branch of
those mechanics taken out (each switch replaced by its off value, so numba compiles the branch
away), then runs the `kobot bench sim` scene (SRLA, 20 robots, 5 x 10 m, the default = thesis
parameters, none of the mechanics on) in both, one process at a time, rounds interleaved, and
prints robot-steps per CPU-second of each and the difference. Both copies must give the same
NAS (the switches are off in that scene); the script says so when they do not.

    python scripts/mechanics_cost.py [--rounds 3] [--trials 16] [--duration 50000]

The first round of each copy compiles the simulator (minutes; numba's cache keeps it). A
substitution that no longer matches the source stops the script: the list below must follow
the code.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LAYERS = ("controller", "world", "sim", "protocol", "emulator", "cli")

# (file, exact text, replacement): the world's mechanics and the behaviour's rule switches
STRIP = [
    ("world/engine.py", "if params[P_BLOCKED_MOVE_DISTANCE_M] > 0.0:", "if False:"),
    ("world/engine.py", "if params[P_WALL_REFLECT_DISTANCE_M] > 0.0:", "if False:"),
    ("world/motion.py", "instant = params[P_INSTANT_TURNS] != 0.0", "instant = False"),
    ("world/sensors.py", "sees_walls = params[P_RNB_SENSES_WALLS] != 0.0", "sees_walls = True"),
    ("world/contacts.py", "lo = params[P_WALL_CLEARANCE_M]", "lo = r"),
    ("sim/engine.py", "aims_seen = wparams[P_UNWRAPPED_AIM_HEADINGS] != 0.0", "aims_seen = False"),
    ("controller/behaviours/epsilon.py", "if int(params.epsilon_counts) == EPS_COUNT_UPDATES:",
     "if False:"),
    ("controller/behaviours/epsilon.py",
     ("    if int(params.eps_schedule) == EPS_VDBE:\n"
     "        eps = max(state[STATE_VDBE_EPS + row], params.eps_min)\n"
     "        return min(eps, 1.0)\n"
     "    nu = schedule_count(params, state)\n"
     "    shared = state[STATE_EPS_SHARED]\n"
     "    if math.isnan(shared):\n"
     "        return epsilon_at(params, nu)"),
     ("    nu = schedule_count(params, state)\n"
     "    if True:\n"
     "        return epsilon_at(params, nu)\n"
     "    shared = state[STATE_EPS_SHARED]")),
    ("controller/behaviours/srla.py", "rule = int(params.sharing_rule)", "rule = SHARE_PAIR_MAX_AT_WAIT"),
    ("controller/behaviours/srla.py", "if cue and int(params.sharing_rule) == SHARE_CUE_MAX_ALL:",
     "if False:"),
    ("sim/exchange.py",
     ("    rule = int(bparams.sharing_rule)\n"
     "    if rule == SHARE_CUE_MAX_ALL:\n"
     "        return share_on_cue(qt, ct)\n"
     "    if rule == SHARE_MEET_AVERAGE:\n"
     "        return share_at_meetings(bparams, qt, ct, st)\n"
     "    return share_q_tables(qt, ct)"),
     "    return share_q_tables(qt, ct)"),
]
# behaviour switches read as params.<name>: replaced by 0.0 (off) wherever they are read
SWITCHES = ("turn_and_move", "wait_when_blocked", "turn_away_in_range", "goto_aim_once",
            "act_on_any_landmark", "encounter_pair_flags", "encounter_pair_flags_multi",
            "lba_vector_per_landmark",
            "lba_drive_straight", "lba_forget_after_hits", "lba_aim_on_meeting")

RUN_ONE = """
import json, sys, time
sys.path.insert(0, sys.argv[1])
import kobot
assert kobot.__file__.startswith(sys.argv[1]), kobot.__file__
from kobot.sim.bench import bench_scene
from kobot.sim.engine import simulate, warm_up
setup = bench_scene(float(sys.argv[3]))
warm_up(setup)
simulate(setup, 1, 1, engine="numba")
c0 = time.process_time()
res = simulate(setup, int(sys.argv[2]), 1, engine="numba")
cpu = time.process_time() - c0
print(json.dumps({"robot_steps": int(res.robot_steps), "cpu_s": cpu,
                  "nas": [float(v) for v in res.nas[:, -1]]}))
"""


def copy_package(dest: Path) -> Path:
    pkg = dest / "kobot"
    shutil.copytree(REPO / "top", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    for layer in LAYERS:
        shutil.copytree(REPO / layer, pkg / layer, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(REPO / "experiments" / "profiles", pkg / "experiments" / "profiles")
    return pkg


def strip(pkg: Path) -> int:
    for rel, old, new in STRIP:
        path = pkg / rel
        text = path.read_text()
        if old not in text:
            raise SystemExit(f"mechanics_cost: {rel} no longer holds {old.splitlines()[0]!r}; "
                             "update STRIP to follow the code")
        path.write_text(text.replace(old, new))
    changed = 0
    for path in list((pkg / "controller" / "behaviours").glob("*.py")) + list((pkg / "sim").glob("*.py")):
        text = path.read_text()
        new = text
        for name in SWITCHES:
            new = re.sub(rf"\bparams\.{name}\b", "0.0", new)
        if new != text:
            path.write_text(new)
            changed += 1
    return changed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--trials", type=int, default=16)
    ap.add_argument("--duration", type=float, default=50_000.0)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="kobot-mechanics-cost-") as tmp:
        roots = {"with": Path(tmp) / "with", "stripped": Path(tmp) / "stripped"}
        copy_package(roots["with"])
        strip(copy_package(roots["stripped"]))
        figures = {k: [] for k in roots}
        nas = {}
        for r in range(args.rounds):
            for name, root in roots.items():
                out = subprocess.run([sys.executable, "-c", RUN_ONE, str(root), str(args.trials),
                                      str(args.duration)], capture_output=True, text=True,
                                     check=True).stdout
                rec = json.loads(out.strip().splitlines()[-1])
                figures[name].append(rec["robot_steps"] / rec["cpu_s"])
                nas[name] = rec["nas"]
                print(f"round {r + 1} {name:8s} {figures[name][-1] / 1e6:.2f} M robot-steps per CPU-s",
                      flush=True)
    mean = {k: sum(v) / len(v) for k, v in figures.items()}
    cost = 1.0 - mean["with"] / mean["stripped"]
    print(json.dumps({"with_mechanics_per_cpu_s": round(mean["with"]),
                      "stripped_per_cpu_s": round(mean["stripped"]),
                      "cost_fraction": round(cost, 4), "rounds": args.rounds,
                      "same_nas": nas["with"] == nas["stripped"]}))
    if nas["with"] != nas["stripped"]:
        print("mechanics_cost: the two copies gave different NAS: a switch was not off", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
