"""Golden digests of the batch simulator and the world engine: what a speed-up must not change.

Each case is one simulated setting (algorithm x profile x noise x swarm size, plus jammed crowds
where the contact solver sends robots back, and swarms over 64 robots) run with a fixed seed;
its digest is the sha256 of the raw bytes of ``nas``, ``final_world``, ``merges`` and
``sent_back``. The world engine's own drivers (``random_walk``, ``step_world``) get digests of
their final state and sensor record too. A long case runs compiled only; a short one runs both
compiled and interpreted, and both must give the digest on file.

    python tests/sim_golden.py            # check every case against tests/sim_golden.json
    python tests/sim_golden.py --write    # record them (only on a deliberate behaviour change)
    python tests/sim_golden.py --quick    # the subset tests/test_sim_golden.py runs

The digests on file were recorded on main at 1021dc5, before the simulator's speed work.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

GOLDEN_FILE = Path(__file__).with_name("sim_golden.json")

ALGOS = ("beeclust", "lba", "rla", "srla")
PROFILES = ("thesis", "session1", "rla-reference")
# every noise term of the world on at once
NOISE = {"track_slip": 0.05, "odometry_distance_noise": 0.05,
         "odometry_heading_noise_rad_per_m": 0.05, "rnb_range_noise_m": 0.01,
         "camera_distance_noise_m": 0.02, "camera_bearing_noise_rad": 0.05}
# (arena w, h, cue r, robots)
SIZES = {"small": (1.4, 2.8, 0.3, 4), "large": (5.0, 10.0, 0.7, 20)}
LONG_S = 20_000.0
SHORT_S = 60.0


# The rla-reference cases were recorded with that profile as it stood before issue 19 gave it the
# reference simulator's mechanics (a deliberate change of that profile, not of the engine): they
# keep running that parameter set, so the engine under it must still give the recorded digests.
FROZEN_PROFILES = {"rla-reference": Path(__file__).with_name("golden_profiles")
                   / "rla-reference-before-issue-19.toml"}


def _setup(algo, profile, noise, arena, duration_s, world_extra=None):
    from kobot.sim.engine import SimSetup
    from kobot.sim.profiles import load_profile

    w, h, r, n = arena
    prof = load_profile("rla-reference" if profile == "rla-reference-now"
                        else FROZEN_PROFILES.get(profile, profile))
    overrides = dict(NOISE if noise else {})
    overrides.update(world_extra or {})
    world = prof.world_config(w, h, r, overrides)
    bp = prof.behaviour_params(w, h, world.n_landmarks)
    return SimSetup(algo=algo, world=world, behaviour=bp, n_robots=n, duration_s=duration_s)


def sim_cases():
    """(name, setup, trials, seed, engines) of every simulator case."""
    out = []
    for profile in PROFILES:
        for algo in ALGOS:
            for noise in (False, True):
                for size, arena in SIZES.items():
                    base = f"{profile}/{algo}/{'noisy' if noise else 'quiet'}/{size}"
                    out.append((base + "/long", _setup(algo, profile, noise, arena, LONG_S),
                                2, 11, ("numba",)))
                    out.append((base + "/short", _setup(algo, profile, noise, arena, SHORT_S),
                                1, 12, ("numba", "python")))
    # jammed crowds: many robots in a tiny arena, so the solver's sent-back path runs
    for algo in ALGOS:
        for noise in (False, True):
            name = f"jam/{algo}/{'noisy' if noise else 'quiet'}"
            jam = (1.0, 1.0, 0.3, 40)
            out.append((name + "/long", _setup(algo, "thesis", noise, jam, 2_000.0,
                                               {"contact_passes": 2}), 2, 13, ("numba",)))
            out.append((name + "/short", _setup(algo, "thesis", noise, jam, 20.0,
                                                {"contact_passes": 2}), 1, 14, ("numba", "python")))
            crowd = (1.0, 1.0, 0.3, 40)
            out.append((f"crowd/{algo}/{'noisy' if noise else 'quiet'}/long",
                        _setup(algo, "session1", noise, crowd, 2_000.0), 2, 15, ("numba",)))
    # more robots than one 64-bit mask holds
    for algo in ("srla", "beeclust"):
        for noise in (False, True):
            big = (2.0, 2.0, 0.5, 90)
            name = f"big/{algo}/{'noisy' if noise else 'quiet'}"
            out.append((name + "/long", _setup(algo, "thesis", noise, big, 1_000.0), 1, 16,
                        ("numba",)))
            out.append((name + "/short", _setup(algo, "thesis", noise, big, 10.0), 1, 17,
                        ("numba", "python")))
    # the reference simulator's mechanics (issue 19): the profiles that use them, each algorithm,
    # quiet, the small and the large setting (rla-reference as it is now, not the frozen copy)
    # (re-recorded when those three profiles took the simulator's per-pair meeting flags, R16:
    # a deliberate change of the profiles; every other case kept its digest; and again, 17 of their
    # long cases, when they took the simulator's wall rules, wall_clearance_m = 1 px and
    # rnb_senses_walls = false, R35: every other case kept its digest; and again, their 24 long
    # cases, when they took R16's symmetric multi-flag form, encounter_pair_flags_multi = 1, in the
    # seventh session: every other case, the short ones of these profiles included, kept its digest;
    # and again, 4 LBA long cases (thesis-code small and large, thesis-cases small,
    # rla-reference-mechanics large), when they took LBA's re-aim at a meeting,
    # lba_aim_on_meeting = 1, R35, in the eighth session: every other case kept its digest)
    for label, profile in (("thesis-code", "thesis-code"), ("thesis-cases", "thesis-cases"),
                           ("rla-reference-mechanics", "rla-reference-now")):
        for algo in ALGOS:
            for size, arena in SIZES.items():
                base = f"{label}/{algo}/quiet/{size}"
                out.append((base + "/long", _setup(algo, profile, False, arena, LONG_S), 2, 21,
                            ("numba",)))
                out.append((base + "/short", _setup(algo, profile, False, arena, SHORT_S), 1, 22,
                            ("numba", "python")))
    # the reference scenario itself, and a wide arena (landmarks on the y walls)
    out.append(("rla-reference/scenario/rla", _setup("rla", "rla-reference", False,
                                                     (2.85, 5.65, 1.0, 10), LONG_S), 2, 18,
                ("numba",)))
    out.append(("wide/srla", _setup("srla", "thesis", True, (6.0, 3.0, 0.6, 12), LONG_S), 2, 19,
                ("numba",)))
    return out


def _digest(*arrays):
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def sim_digest(res) -> dict:
    return {"nas": _digest(res.nas), "final_world": _digest(res.final_world),
            "merges": _digest(res.merges), "sent_back": _digest(res.sent_back),
            "sent_back_total": int(res.sent_back.sum()), "merges_total": int(res.merges.sum())}


def world_cases():
    """(name, WorldConfig, trials, robots, steps, seed) of the world engine's own drivers."""
    from kobot.world.config import WorldConfig

    return [
        ("walk/5x10", WorldConfig(arena_width_m=5.0, arena_height_m=10.0), 3, 20, 600, 1),
        ("walk/5x10/noisy", WorldConfig(arena_width_m=5.0, arena_height_m=10.0, **NOISE),
         3, 20, 600, 2),
        ("walk/dense", WorldConfig(arena_width_m=1.4, arena_height_m=2.8, cue_radius_m=0.3),
         2, 120, 200, 5),
        ("walk/jam", WorldConfig(arena_width_m=1.4, arena_height_m=2.8, contact_passes=1),
         1, 150, 150, 7),
        ("walk/tiny", WorldConfig(arena_width_m=0.8, arena_height_m=0.8, **NOISE), 2, 12, 300, 3),
    ]


def recorded_sense_columns(sense):
    """The sensor record in the column order its digests were recorded in (floor, on-cue,
    landmark index, ArUco ID, distance, bearing, normal, then the RnB ranges, classes and IDs):
    the record has since been laid out as the behaviours' observation, which moves its columns
    but none of its values."""
    from kobot.world import layout as L

    cols = [L.S_FLOOR, L.S_ON_CUE, L.S_LM_INDEX, L.S_LM_ARUCO_ID, L.S_LM_DIST_M,
            L.S_LM_BEARING_RAD, L.S_LM_NORMAL_RAD]
    for base in (L.S_RNB_RANGE_M, L.S_RNB_CLASS, L.S_RNB_ID):
        cols.extend(base + k for k in range(L.N_SECTORS))
    return sense[..., cols]


def run_world_case(cfg, trials, robots, steps, seed, engine):
    """random_walk with sensing, then step_world alone: (digest dict)."""
    from kobot.world import engine as W

    params = cfg.pack()
    world = W.new_world(trials, robots)
    W.place_robots(world, cfg, seed)
    sense = W.new_sense(trials, robots)
    rng = np.random.Generator(np.random.PCG64(seed + 100))
    noise = (rng.random((trials, robots, W.NZ_SIZE)) if cfg.has_noise
             else W.quiet_noise(trials, robots))
    vl = np.zeros((trials, robots))
    vr = np.zeros((trials, robots))
    drv = W.compiled() if engine == "numba" else W
    drv.sense_world(params, world, noise, sense)
    turns = rng.random((steps, trials, robots))
    sent = drv.random_walk(params, world, sense, noise, turns, 0.512, 0.12, 0.8, vl, vr)
    sent2 = 0
    for _ in range(steps // 4):
        u = 0.2 * rng.random((trials, robots))
        w = 0.8 * (2 * rng.random((trials, robots)) - 1)
        for t in range(trials):
            for i in range(robots):
                vl[t, i], vr[t, i] = W.tracks_from_unicycle(params, u[t, i], w[t, i])
        sent2 += drv.step_world(params, world, vl, vr, 0.512, noise)
    return {"world": _digest(world), "sense": _digest(recorded_sense_columns(sense)),
            "sent_back": [int(sent), int(sent2)]}


def compute(quick=False, only_engine=None, log=None) -> dict:
    from kobot.sim.engine import simulate

    out = {}
    for name, setup, trials, seed, engines in sim_cases():
        if quick and not name.endswith("/short"):
            continue
        for engine in engines:
            if only_engine and engine != only_engine:
                continue
            if quick and engine == "python" and not name.startswith(("thesis/", "jam/srla",
                                                                     "thesis-code/srla")):
                continue
            res = simulate(setup, trials, seed, engine=engine)
            out[f"{name}@{engine}"] = sim_digest(res)
            if log:
                log(f"{name}@{engine}: sent_back {res.sent_back.sum()} merges {res.merges.sum()}")
    for name, cfg, trials, robots, steps, seed in world_cases():
        engines = ("numba", "python") if robots * steps * trials <= 10_000 else ("numba",)
        for engine in engines:
            if only_engine and engine != only_engine:
                continue
            if quick and robots > 20:
                continue
            out[f"{name}@{engine}"] = run_world_case(cfg, trials, robots, steps, seed, engine)
    return out


def compare(got: dict, want: dict) -> list[str]:
    """Names of the cases whose digests differ (or are missing from the file)."""
    bad = []
    for key, value in got.items():
        if key not in want:
            bad.append(f"{key}: not on file")
        elif value != want[key]:
            fields = [f for f in value if value[f] != want[key].get(f)]
            bad.append(f"{key}: {', '.join(fields)} differ")
    return bad


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="record the digests into the golden file")
    ap.add_argument("--quick", action="store_true", help="only the short cases")
    ap.add_argument("--engine", choices=("numba", "python"), default=None)
    ap.add_argument("--file", type=Path, default=GOLDEN_FILE)
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    got = compute(quick=args.quick, only_engine=args.engine,
                  log=(lambda m: print(m, file=sys.stderr)) if args.verbose else None)
    # numba == python wherever both ran
    mismatch = [k for k in got if k.endswith("@python") and k[:-7] + "@numba" in got
                and got[k] != got[k[:-7] + "@numba"]]
    if args.write:
        if mismatch:
            print("not written: the engines disagree on " + ", ".join(mismatch))
            return 1
        old = json.loads(args.file.read_text()) if args.file.exists() else {}
        old.update(got)
        args.file.write_text(json.dumps(old, indent=1, sort_keys=True) + "\n")
        print(f"{len(got)} digests written to {args.file}")
        return 0
    want = json.loads(args.file.read_text())
    bad = compare(got, want) + [f"{k}: python != numba" for k in mismatch]
    for line in bad:
        print(line)
    print(f"{len(got) - len(bad)} of {len(got)} cases match")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
