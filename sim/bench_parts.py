"""`kobot bench sim --parts`: nanoseconds per robot-step of each part of the simulator's loop.

A benchmark of the pieces, not a profile: numba inlines everything into one loop, so the parts
are timed as compiled variants that replay recorded inputs. The bench scene (SRLA, 20 robots,
5 x 10 m) runs for a while so the swarm is in a realistic state (aggregated, learning); at
several points its full state and the next steps' random draws are recorded. Then, on copies of
those snapshots:

- ``run_steps``: the whole loop for ``replay_steps`` steps from each snapshot;
- the world step of one recorded step, built up stage by stage (each stage minus the one before
  it is that part's cost): copying the state (the harness' own overhead, subtracted), ``move``,
  the contact solver ``resolve`` (with the RnB robot-robot pass), ``odometry``, ``sense_own``
  (floor, walls, camera, noise);
- ``behaviour``: observe (the step's time and odometry into the sensor record) + behaviour_step
  + tracks_from_unicycle for every robot of the recorded step, on copies of its behaviour state;
- ``rest``: run_steps minus the world step and the behaviour (the SRLA exchange, NAS, the loop).

Each recorded trial-step is replayed ``reps`` times in a row, so its arrays are in the cache as
they are in the loop (which runs one trial's steps one after another). Sweeping all the recorded
trial-steps once per repetition (as before) read every stage's input from a 2.5 MB working set
(24 snapshots x 8 trials) while the loop works on one trial's 15 kB: the stages came out slower
than inside the loop, so their sum exceeded the whole loop and the derived parts went negative
(``observe_ns`` -5.5, ``rest_ns`` -21.9 in session 7). A part that still comes out below zero is
smaller than the noise of the two figures it is the difference of. The other way round, a
step replayed reps times in a row lets the branch predictor learn its branches, so the parts
may come out a little below their cost in the loop and ``rest`` a little above.

``run_steps`` replays recorded uniforms (no drawing), so numpy's fill of the behaviour's
uniforms (about 10 ns per robot-step in the profile) is in neither it nor the parts; for the
share of each compiled function in a real run, use ``scripts/sim_perf_profile.py``.

Figures are the minimum over ``repeats`` (the least disturbed run on a shared machine).
"""

from __future__ import annotations

import json
import time

import numpy as np

from kobot.controller.behaviours.dispatch import behaviour_step
from kobot.controller.behaviours.layout import CMD_OMEGA_RAD_S, CMD_V_M_S
from kobot.controller.jit import hot_jitable
from kobot.controller.runlog import kobot_version
from kobot.sim import draws as D
from kobot.sim import engine as E
from kobot.sim import irshare as IR
from kobot.sim.bench import bench_scene
from kobot.world import engine as W
from kobot.world.contacts import solve_contacts
from kobot.world.motion import move_trial, odometry_trial
from kobot.world.sensors import sense_own


@hot_jitable
def _copy2(dst, src):
    for a in range(src.shape[0]):
        for b in range(src.shape[1]):
            dst[a, b] = src[a, b]


# ---- the stages (compiled below); s: snapshot index, each robot-step on fresh copies --------------
# One compiled function for the world's stages and one for the behaviour's, the stage (level) an
# argument: every stage then runs the same machine code (its later stages branched over, a
# branch taken the same way for a whole call), and compiling --parts costs one inlined copy of
# the behaviour, not one per stage (numba's frontend time grows faster than the code it inlines).
def stage_world(level, params, worlds, senses, vls, vrs, noises, scratch_w, scratch_s, reps,
                dt_s):
    n_snap = worlds.shape[0]
    sent = 0
    for s in range(n_snap):
        for t in range(worlds.shape[1]):
            for _ in range(reps):
                wt = scratch_w
                st = scratch_s
                _copy2(wt, worlds[s, t])
                _copy2(st, senses[s, t])
                if level >= 1:
                    move_trial(params, wt, vls[s, t], vrs[s, t], dt_s, noises[s, t])
                if level >= 2:
                    sent += solve_contacts(params, wt, st, True)
                if level >= 3:
                    odometry_trial(params, wt)
                if level >= 4:
                    sense_own(params, wt, noises[s, t], st)
    return sent


def stage_behaviour(level, algo, params, bparams, worlds, senses, states, qs, rands,
                    scratch_state, cmd, reps, t_s, dt_s):
    n_snap = worlds.shape[0]
    acc = 0.0
    for s in range(n_snap):
        for t in range(worlds.shape[1]):
            for _ in range(reps):
                wt = worlds[s, t]
                st = senses[s, t]
                for i in range(wt.shape[1]):
                    src = states[s, t, i]
                    for k in range(src.shape[0]):
                        scratch_state[k] = src[k]
                    o = st[i]
                    if level >= 1:
                        E.observe(o, wt, i, t_s[s], dt_s)
                    if level >= 2:
                        behaviour_step(algo, scratch_state, qs[s, t, i], bparams, o, rands[s, t, i],
                                       cmd)
                    if level >= 3:
                        vl, vr = W.tracks_from_unicycle(params, cmd[CMD_V_M_S],
                                                        cmd[CMD_OMEGA_RAD_S])
                        acc += vl + vr
    return acc


_COMPILED = {}


def _compiled(func):
    if func.__name__ not in _COMPILED:
        from kobot.controller import behaviours
        from kobot.world.jit import compile_with_dependencies

        _COMPILED[func.__name__] = compile_with_dependencies(
            func, [behaviours, W, E, E.exchange, *W.jit_dependencies()], _nrt=False)
    return _COMPILED[func.__name__]


# ---- recording the scene's state ----------------------------------------------------------------
def record(setup, trials: int, seed: int, every_steps: int, n_snapshots: int, replay_steps: int):
    """Run the scene and keep the full loop state at n_snapshots chunk starts (every_steps apart)."""
    snaps = []
    real = E.compiled_run_steps()

    def recording(*args):
        (_algo, _wparams, _bparams, world, sense, state, q, cmd, _v_left, _v_right,
         rand, noise, _noisy, first, _dt_s, _slots, _nas, _merges, _sent_back, *_ir) = args[:24]
        _draws, b_state, b_jumps, b_cols, n_state, n_jumps, n_cols = args[24:]
        if first > 0 and first % every_steps == 0 and len(snaps) < n_snapshots:
            # the uniforms the loop is about to draw, for replays of these steps
            n = world.shape[2]

            def upcoming(states, tables, cols, width):
                return np.stack([D.upcoming_blocks(states[t], tables[t], cols, width,
                                                   replay_steps * n).reshape(replay_steps, n, width)
                                 for t in range(world.shape[0])])

            noisy = n_cols.size > 0
            snaps.append({"world": world.copy(), "sense": sense.copy(), "state": state.copy(),
                          "q": q.copy(), "cmd": cmd.copy(),
                          "rand": (upcoming(b_state, b_jumps, b_cols, rand.shape[-1])
                                   if b_cols.size else rand[:, :replay_steps].copy()),
                          "noise": (upcoming(n_state, n_jumps, n_cols, noise.shape[-1]) if noisy
                                    else noise.copy()),
                          "noisy": noisy, "first": first})
        return real(*args)

    saved = E.compiled_run_steps
    E.compiled_run_steps = lambda: recording
    try:
        E.simulate(setup.with_(duration_s=setup.dt_s * every_steps * (n_snapshots + 1)),
                   trials, seed)
    finally:
        E.compiled_run_steps = saved
    return snaps


def _best(fn, repeats):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _first_step_inputs(snaps, run, code, wparams, bparams, trials, n, dt_s, noisy):
    """One recorded step per snapshot: its inputs, with the track speeds the loop's first step
    commands (run once from each snapshot to get them)."""
    worlds = np.stack([s["world"] for s in snaps])
    senses = np.stack([s["sense"] for s in snaps])
    states = np.stack([s["state"] for s in snaps])
    qs = np.stack([s["q"] for s in snaps])
    rands = np.stack([s["rand"][:, 0] for s in snaps])
    noises = np.stack([(s["noise"][:, 0]) for s in snaps])
    t_s = np.array([s["first"] * dt_s for s in snaps])
    vls = np.zeros((len(snaps), trials, n))
    vrs = np.zeros((len(snaps), trials, n))
    for k, sn in enumerate(snaps):
        world = sn["world"].copy()
        run(code, wparams, bparams, world, sn["sense"].copy(), sn["state"].copy(),
            sn["q"].copy(), sn["cmd"].copy(), vls[k], vrs[k], np.ascontiguousarray(sn["rand"][:, :1]),
            np.ascontiguousarray(sn["noise"][:, :1]), sn["noisy"], sn["first"], dt_s,
            np.full(1, -1, dtype=np.int64), np.zeros((trials, 1)), np.zeros(trials, dtype=np.int64),
            np.zeros(trials, dtype=np.int64), *IR.wifi_arrays(trials, n), *D.no_draws(trials))
    return worlds, senses, states, qs, rands, noises, t_s, vls, vrs


def measure(trials: int = 8, every_steps: int = 4096, n_snapshots: int = 24,
            replay_steps: int = 64, reps: int = 10, repeats: int = 15, seed: int = 1) -> dict:
    setup = bench_scene(1.0)
    wparams = setup.world.pack()
    bparams = setup.behaviour_params.to_record(compiled=True)
    code = E.algo_code(setup.algo)
    dt_s = setup.dt_s
    noisy = setup.world.has_noise
    snaps = record(setup, trials, seed, every_steps, n_snapshots, replay_steps)
    n = setup.n_robots
    run = E.compiled_run_steps()
    ir_wifi = IR.wifi_arrays(trials, n)

    # the whole loop, replay_steps from every snapshot
    def whole():
        for sn in snaps:
            world = sn["world"].copy()
            sense = sn["sense"].copy()
            state = sn["state"].copy()
            q = sn["q"].copy()
            cmd = sn["cmd"].copy()
            vl = np.zeros((trials, n))
            vr = np.zeros((trials, n))
            slots = np.full(replay_steps, -1, dtype=np.int64)
            nas = np.zeros((trials, 1))
            m = np.zeros(trials, dtype=np.int64)
            sb = np.zeros(trials, dtype=np.int64)
            run(code, wparams, bparams, world, sense, state, q, cmd, vl, vr, sn["rand"],
                sn["noise"], sn["noisy"], sn["first"], dt_s, slots, nas, m, sb, *ir_wifi,
                *D.no_draws(trials))

    whole_s = _best(whole, repeats)
    whole_ns = whole_s / (len(snaps) * trials * n * replay_steps) * 1e9

    worlds, senses, states, qs, rands, noises, t_s, vls, vrs = _first_step_inputs(
        snaps, run, code, wparams, bparams, trials, n, dt_s, noisy)
    sw = np.empty_like(worlds[0, 0])
    ss = np.empty_like(senses[0, 0])
    per = len(snaps) * trials * n * reps
    s_state = np.empty(states.shape[-1])
    cmd = np.zeros(E.CMD_SIZE)
    world_fn = _compiled(stage_world)
    beh_fn = _compiled(stage_behaviour)
    n_world, n_beh = 5, 4  # the stages: world 0..4, behaviour 0..3 (see the module's docstring)
    calls = ([lambda k=k: world_fn(k, wparams, worlds, senses, vls, vrs, noises, sw, ss, reps, dt_s)
              for k in range(n_world)]
             + [lambda k=k: beh_fn(k, code, wparams, bparams, worlds, senses, states, qs, rands,
                                   s_state, cmd, reps, t_s, dt_s) for k in range(n_beh)])
    # every stage once per round, round after round: a change in the machine's load falls on
    # all of them alike, and the minimum over the rounds is each one's least disturbed run
    best = [float("inf")] * len(calls)
    for _ in range(repeats):
        for k, call in enumerate(calls):
            best[k] = min(best[k], _best(call, 1))
    world_ns = [b / per * 1e9 for b in best[:n_world]]
    beh_ns = [b / per * 1e9 for b in best[n_world:]]
    parts = {
        "run_steps": whole_ns,
        "world_step": world_ns[4] - world_ns[0],
        "move": world_ns[1] - world_ns[0],
        "resolve": world_ns[2] - world_ns[1],
        "odometry": world_ns[3] - world_ns[2],
        "sense_own": world_ns[4] - world_ns[3],
        "behaviour": beh_ns[3] - beh_ns[0],
        "observe": beh_ns[1] - beh_ns[0],
        "behaviour_step": beh_ns[2] - beh_ns[1],
        "tracks": beh_ns[3] - beh_ns[2],
    }
    parts["rest"] = parts["run_steps"] - parts["world_step"] - parts["behaviour"]
    out = {f"{k}_ns": round(v, 1) for k, v in parts.items()}
    out["harness_copy_ns"] = {"world": round(world_ns[0], 1), "behaviour": round(beh_ns[0], 1)}
    out["scene"] = (f"srla, 20 robots, 5x10 m, {trials} trials, {len(snaps)} snapshots "
                    f"{every_steps * dt_s:g} s apart, {replay_steps} steps replayed from each")
    return out


def run(args) -> int:
    """`kobot bench sim --parts`."""
    result = measure()
    if getattr(args, "json", False):
        print(json.dumps({**result, "version": kobot_version()}))
    else:
        for k, v in result.items():
            print(f"{k:32s} {v}")
    return 0
