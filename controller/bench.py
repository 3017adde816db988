"""Cost of one behaviour step, interpreted (as on a Pi) and compiled (as in the simulator).

``python -m kobot.controller.bench`` prints one line per algorithm. The streams are
sparse like an arena: mostly nothing in view, an obstacle now and then, robots met on the cue.
"""

from __future__ import annotations

import time

import numpy as np

from kobot.controller.behaviours import algorithms as A
from kobot.controller.behaviours import layout as L
from kobot.controller.behaviours.dispatch import behaviour_step
from kobot.controller.behaviours.params import BehaviourParams
from kobot.controller.behaviours.state import new_command, new_observation, new_state

N_ROBOTS = 16


def run_many(algo, states, qs, params, obs_stream, rand, cmd, reps):
    """Step N_ROBOTS robots through the same stream `reps` times (the body the simulator runs)."""
    n_robots = states.shape[0]
    for _ in range(reps):
        for i in range(obs_stream.shape[0]):
            r = i % n_robots
            behaviour_step(algo, states[r], qs[r], params, obs_stream[i], rand[i], cmd)


def bench_streams(seed, n_steps):
    rng = np.random.default_rng(seed)
    obs = np.empty((n_steps, L.OBS_SIZE))
    obs[:] = new_observation()
    obs[:, L.OBS_T_S] = np.arange(n_steps) * 0.512
    obs[:, L.OBS_DT_S] = 0.512
    obs[:, L.OBS_FLOOR] = np.where(rng.random(n_steps) < 0.2, 200.0, 0.0)
    seen = rng.random(n_steps) < 0.02
    obs[seen, L.OBS_LM_INDEX] = rng.integers(0, 6, seen.sum())
    obs[seen, L.OBS_LM_DIST_M] = 0.2
    hit = rng.random((n_steps, L.N_RNB_SECTORS)) < 0.01
    obs[:, L.OBS_RNB_CLASS:L.OBS_RNB_CLASS + L.N_RNB_SECTORS][hit] = L.RNB_CLASS_OBSTACLE
    obs[:, L.OBS_RNB_RANGE_M:L.OBS_RNB_RANGE_M + L.N_RNB_SECTORS][hit] = 0.04
    met = rng.random(n_steps) < 0.002
    obs[met, L.OBS_RNB_CLASS] = L.RNB_CLASS_ROBOT
    obs[met, L.OBS_RNB_RANGE_M] = 0.04
    obs[met, L.OBS_RNB_ID] = 1
    return obs, rng.random((n_steps, L.RAND_PER_STEP))


def measure(n_steps=4096, compiled_reps=50, interpreted_reps=1, seed=0, repeats=3):
    """{algo: (interpreted_s_per_step, compiled_s_per_step or None)}, best of `repeats`.

    The best rather than the mean: on a shared machine other load only ever adds time.
    """
    from kobot.controller.jit import HAVE_NUMBA, compile_njit

    p = BehaviourParams.for_simulation(5.0, 10.0)
    interpreted_params = p.to_record()
    compiled_params = p.to_record(compiled=True)
    obs, rand = bench_streams(seed, n_steps)
    engine = compile_njit(run_many, cache=False) if HAVE_NUMBA else None
    results = {}
    for algo, name in enumerate(A.ALGO_NAMES):
        figures = []
        for run, reps, params in ((run_many, interpreted_reps, interpreted_params),
                                  (engine, compiled_reps, compiled_params)):
            if run is None:
                figures.append(None)
                continue
            best = float("inf")
            for _ in range(repeats):
                states = np.array([new_state() for _ in range(N_ROBOTS)])
                qs = np.array([p.new_q_table() for _ in range(N_ROBOTS)])
                cmd = new_command()
                run(algo, states, qs, params, obs[:64], rand[:64], cmd, 1)  # compile / warm up
                start = time.perf_counter()
                run(algo, states, qs, params, obs, rand, cmd, reps)
                best = min(best, (time.perf_counter() - start) / (n_steps * reps))
            figures.append(best)
        results[name] = tuple(figures)
    return results


def main():
    for name, (interpreted, compiled) in measure().items():
        line = f"{name:9s} interpreted {interpreted * 1e6:7.1f} us/step"
        if compiled is not None:
            line += f"   compiled {compiled * 1e9:6.0f} ns/step ({1 / compiled / 1e6:.1f} M steps/s)"
        print(line)


if __name__ == "__main__":
    main()
