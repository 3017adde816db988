"""The batch simulator's core: trials x robots of one swarm behaviour on the shared world engine.

Per step and trial: every robot's sensor record (refreshed by the world at the end of the
previous step, and laid out as the behaviour's observation) gets the step's time and the robot's
odometry pose and goes to the behaviour step of ``kobot.controller.behaviours`` as it is (no
copy), which decides a command; the commands drive the tracks, the world
resolves contacts and odometry, SRLA robots that start waiting with each other merge their
Q-tables, and the fraction of robots on the cue is sampled every ``nas_period_s``.

The loop (:func:`run_steps`) is plain Python in numba's subset; ``engine="numba"`` runs it
compiled, ``engine="python"`` runs the very same code interpreted, and both give identical arrays.
All randomness comes from per-trial generators derived from ``(seed, trial index)`` alone, so a
trial's result does not depend on which other trials run beside it, in which process, or on how
the run is cut into chunks.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from kobot.controller.behaviours.algorithms import ALGO_NAMES, ALGO_SHARES
from kobot.controller.behaviours.dispatch import algo_code, behaviour_step, uses_q_table
from kobot.controller.behaviours.layout import (
    CMD_AIMED,
    CMD_OMEGA_RAD_S,
    CMD_SIZE,
    CMD_V_M_S,
    OBS_DT_S,
    OBS_ODO_THETA_RAD,
    OBS_ODO_X_M,
    OBS_ODO_Y_M,
    OBS_T_S,
    RAND_PER_STEP,
    STATE_LM_CHANGES,
    STATE_MODE,
    STATE_N_UPDATES,
)
from kobot.controller.behaviours.params import BehaviourParams
from kobot.controller.behaviours.state import new_state
from kobot.controller.jit import hot_jitable
from kobot.sim import draws as D
from kobot.sim import exchange
from kobot.sim import irshare as IR
from kobot.sim.exchange import share, share_at_meetings, share_on_cue, share_q_tables
from kobot.world import engine as W
from kobot.world.config import P_UNWRAPPED_AIM_HEADINGS, WorldConfig

# the IR link's uniforms one chunk may take (ir_rand), so 1000 trials x 20 robots stay small
_CHUNK_FLOATS = 4_000_000
_MAX_CHUNK_STEPS = 512

# sub-streams of a trial's seed sequence
_STREAM_PLACEMENT = 0
_STREAM_BEHAVIOUR = 1
_STREAM_WORLD_NOISE = 2


@dataclass(frozen=True)
class SimSetup:
    """One simulated setting: algorithm, world, behaviour parameters, swarm size and run length."""

    algo: str = "srla"
    world: WorldConfig = field(default_factory=WorldConfig)
    #: None: BehaviourParams.for_simulation(arena) -- the thesis' simulation action set
    behaviour: BehaviourParams | None = None
    n_robots: int = 5
    duration_s: float = 500_000.0
    dt_s: float = 0.512
    nas_period_s: float = 10.0
    #: extra free space around each robot at the start (random uniform poses otherwise)
    start_clearance_m: float = 0.0
    #: how SRLA's tables travel: "wifi" (at once, lossless) or "ir" (sim/irshare.py)
    sharing: str = "wifi"
    #: with sharing = "ir": per mark of a data frame, the probability that it is received one unit
    #: early or late (a symbol error the CRC catches); default: the emulator's (emulator/faults.py)
    ir_symbol_error_rate: float = IR.DEFAULT_SYMBOL_ERROR_RATE

    def __post_init__(self) -> None:
        algo_code(self.algo)  # raises with the list of valid names
        if self.n_robots < 1:
            raise ValueError(f"n_robots must be >= 1 (got {self.n_robots})")
        if not (self.dt_s > 0 and math.isfinite(self.dt_s)):
            raise ValueError(f"dt_s must be a positive number of seconds (got {self.dt_s})")
        if not self.duration_s >= self.dt_s:
            raise ValueError(f"duration_s must be at least one step ({self.dt_s} s), got {self.duration_s}")
        if not self.nas_period_s > 0:
            raise ValueError(f"nas_period_s must be > 0 (got {self.nas_period_s})")
        if self.behaviour is not None and self.behaviour.n_landmarks != self.world.n_landmarks:
            raise ValueError(
                f"the behaviour expects {self.behaviour.n_landmarks} landmarks but the world has "
                f"{self.world.n_landmarks}: set BehaviourParams(n_landmarks=...) to match")
        IR.check_setup(self)

    @classmethod
    def thesis(cls, algo: str, arena_width_m: float, arena_height_m: float, cue_radius_m: float,
               n_robots: int, duration_s: float = 500_000.0, **world_overrides) -> SimSetup:
        """The thesis' kinematic simulation of one setting (brief, section 3)."""
        world = WorldConfig(arena_width_m=arena_width_m, arena_height_m=arena_height_m,
                            cue_radius_m=cue_radius_m, **world_overrides)
        return cls(algo=algo, world=world, n_robots=n_robots, duration_s=duration_s)

    @property
    def behaviour_params(self) -> BehaviourParams:
        if self.behaviour is not None:
            return self.behaviour
        return BehaviourParams.for_simulation(self.world.arena_width_m, self.world.arena_height_m,
                                              n_landmarks=self.world.n_landmarks)

    @property
    def n_steps(self) -> int:
        return math.ceil(self.duration_s / self.dt_s - 1e-9)

    @property
    def n_samples(self) -> int:
        return math.floor(self.duration_s / self.nas_period_s + 1e-9)

    def sample_steps(self) -> np.ndarray:
        """Step index (0-based) at whose end NAS sample k (at time (k+1) * nas_period_s) is taken:
        the first step ending at or after the sample time."""
        k = np.arange(1, self.n_samples + 1, dtype=np.float64)
        steps = np.ceil(k * self.nas_period_s / self.dt_s - 1e-9).astype(np.int64) - 1
        return np.minimum(steps, self.n_steps - 1)

    def with_(self, **changes) -> SimSetup:
        return replace(self, **changes)


@dataclass
class RunState:
    """Everything a finished run needs to go on: the loop's arrays as the last step left them,
    the behaviour and world-noise generators (their states carried with them) and the number of
    steps done. Picklable, so a pool or dask worker can continue a run another process made."""

    world: np.ndarray
    sense: np.ndarray            # the sensor records, which the behaviours read as observations
    state: np.ndarray
    q: np.ndarray
    cmd: np.ndarray
    behaviour_generators: list   # one np.random.Generator per trial
    noise_generators: list
    steps_done: int
    #: the IR link's arrays and frame-loss generators (sim/irshare.py, IrRun)
    ir: IR.IrRun | None = None


@dataclass
class SimResult:
    """What a batch of trials produced."""

    setup: SimSetup
    trials: np.ndarray           # trial indices, as given
    seed: int
    sample_times_s: np.ndarray   # (n_samples,)
    nas: np.ndarray              # (n_trials, n_samples): fraction of robots on the cue
    merges: np.ndarray           # (n_trials,): SRLA Q-table exchanges
    sent_back: np.ndarray        # (n_trials,): robots the contact solver had to undo
    robot_steps: int
    wall_s: float
    final_world: np.ndarray      # (n_trials, W_SIZE, n_robots), the world after the last step
    trace: np.ndarray | None = None  # (n_trials, frames, 3, n_robots) when traced
    #: with a trace, per frame: each robot's behaviour mode (MODE_*) and its Q-table updates so
    #: far, (n_trials, frames, 2, n_robots)
    trace_state: np.ndarray | None = None
    #: with a trace: the simulated time of each frame, s
    trace_t_s: np.ndarray | None = None
    #: what simulate(..., resume=this result) continues from
    run_state: RunState | None = None
    #: (n_trials, IRC_SIZE) counters of the IR exchanges (sim/irshare.py IRC_NAMES)
    ir_counts: np.ndarray | None = None

    @property
    def q_updates(self) -> np.ndarray:
        """(n_trials, n_robots): Q-table updates each robot made (0 for BEECLUST)."""
        return self.run_state.state[:, :, STATE_N_UPDATES].astype(np.int64)

    @property
    def actions_started(self) -> np.ndarray:
        """(n_trials, n_robots): actions each robot started at a landmark (0 for BEECLUST)."""
        return self.run_state.state[:, :, STATE_LM_CHANGES].astype(np.int64)

    @property
    def robot_steps_per_s(self) -> float:
        return self.robot_steps / self.wall_s if self.wall_s > 0 else math.inf


# =================================================================================================
# the loop (plain Python in numba's subset: compiled() builds its numba twin)
# =================================================================================================
@hot_jitable
def observe(o, wt, i, t_s, dt_s):
    """Complete robot i's sensor record o (the world wrote the rest) into its observation:
    the step's time and the robot's odometry pose."""
    o[OBS_T_S] = t_s
    o[OBS_DT_S] = dt_s
    ox, oy, oth = W.odometry_pose(wt, i)
    o[OBS_ODO_X_M] = ox
    o[OBS_ODO_Y_M] = oy
    o[OBS_ODO_THETA_RAD] = oth


def run_steps(algo, wparams, bparams, world, sense, state, q, cmd, v_left, v_right,
              rand, noise, noise_per_step, first_step, dt_s, sample_slot, nas, merges, sent_back,
              irp, irs, irc, qsnap, ir_rand, draws, b_state, b_jumps, b_cols, n_state, n_jumps,
              n_cols):
    """Advance every trial by sample_slot.shape[0] steps. sense must hold the current readings
    on entry (the world refreshes it at the end of every step); each robot's record is its
    behaviour's observation.

    With draws, the loop draws uniforms itself from the trials' PCG64 states (sim/draws.py):
    n_state (T, 2), n_jumps, n_cols the world noise's (only the columns n_cols the world reads;
    none in a world without noise) into noise (T, 1, N, width; the unread columns 0.5),
    refilled every step; and, when b_cols is not empty, b_state, b_jumps, b_cols the behaviour
    stream's (RAND_PER_STEP per robot-step) into rand (T, 1, N, RAND_PER_STEP). With b_cols
    empty, rand is (T, steps, N, RAND_PER_STEP) behaviour uniforms drawn before the call (all
    three are drawn anyway, and numpy's fill costs no more than the loop's own steps).
    Without draws (replays of recorded draws), rand as just said; noise: (T, steps or 1, N,
    width) world uniforms (noise_per_step False: the single slice is reused, e.g. quiet noise).
    first_step: global index of the first step (time = index * dt_s at its start);
    sample_slot[s]: NAS sample to write at the end of step s, or -1;
    irp, irs, irc, qsnap, ir_rand: the IR link's parameters, state, counters, table snapshots
    and uniforms (T, steps, N) (sim/irshare.py; unused when irp says Wi-Fi).
    """
    n_steps = sample_slot.shape[0]
    n_trials = world.shape[0]
    n = world.shape[2]
    aims_seen = wparams[P_UNWRAPPED_AIM_HEADINGS] != 0.0  # the world reads CMD_AIMED
    fill_noise = draws and n_cols.shape[0] > 0
    draw_rand = draws and b_cols.shape[0] > 0
    # Trials never interact, so each runs all its steps before the next starts: one trial's
    # arrays stay in the cache for the whole chunk.
    for t in range(n_trials):
        wt = world[t]
        st = sense[t]
        for s in range(n_steps):
            t_s = (first_step + s) * dt_s
            slot = sample_slot[s]
            rs = rand[t, 0] if draw_rand else rand[t, s]
            if draws:
                ntr = noise[t, 0]
                if fill_noise:
                    for i in range(n):
                        D.draw_block(n_state[t], n_jumps[t], n_cols, ntr[i])
            else:
                ntr = noise[t, s] if noise_per_step else noise[t, 0]
            for i in range(n):
                o = st[i]
                c = cmd[t, i]
                if draw_rand:
                    D.draw_block(b_state[t], b_jumps[t], b_cols, rs[i])
                observe(o, wt, i, t_s, dt_s)
                behaviour_step(algo, state[t, i], q[t, i], bparams, o, rs[i], c)
                vl, vr = W.tracks_from_unicycle(wparams, c[CMD_V_M_S], c[CMD_OMEGA_RAD_S])
                v_left[t, i] = vl
                v_right[t, i] = vr
                if aims_seen:
                    st[i, W.S_AIMED] = c[CMD_AIMED]
            sent_back[t] += W.step_trial(wparams, wt, v_left[t], v_right[t], dt_s, ntr, st)
            if ALGO_SHARES[algo]:
                if irp[IR.IRP_SHARING] == IR.SHARING_IR:
                    merges[t] += IR.ir_share_step(irp, q[t], qsnap[t], cmd[t], st, irs[t], irc[t],
                                                  ir_rand[t, s], dt_s)
                else:
                    merges[t] += share(bparams, q[t], cmd[t], state[t])
            if slot >= 0:
                nas[t, slot] = W.nas_trial(wparams, wt)


_RUN_STEPS_COMPILED = None


def compiled_run_steps():
    """run_steps compiled; recompiled whenever a behaviour, the world or this file changes."""
    global _RUN_STEPS_COMPILED
    if _RUN_STEPS_COMPILED is None:
        from kobot.controller import behaviours
        from kobot.world.jit import compile_with_dependencies

        D.register_compiled()
        # No reference counting: the loop allocates nothing, and on this class of machine the
        # atomic refcount updates around every call that passes an array view cost more than
        # the behaviour itself (measured: 6x slower with them).
        _RUN_STEPS_COMPILED = compile_with_dependencies(
            run_steps, [behaviours, exchange, D, W, IR, *W.jit_dependencies()], _nrt=False)
    return _RUN_STEPS_COMPILED


def compiled_functions() -> list:
    """The numba-compiled functions :func:`simulate` calls (not compiled until first called);
    with :func:`kobot.world.jit.is_cached`, whether a first run will compile them."""
    return [W.compiled().sense_world, compiled_run_steps()]


# =================================================================================================
# Python driver
# =================================================================================================
def trial_generators(seed: int, trial: int) -> tuple[np.random.Generator, ...]:
    """The three independent generators (placement, behaviour, world noise) of one trial."""
    if seed < 0 or trial < 0:
        raise ValueError(f"seed and trial index must be >= 0 (got {seed}, {trial})")
    children = np.random.SeedSequence(entropy=seed, spawn_key=(trial,)).spawn(3)
    return tuple(np.random.Generator(np.random.PCG64(c)) for c in children)


def simulate(setup: SimSetup, trials, seed: int, *, engine: str = "numba",
             progress=None, trace_every_steps: int | None = None,
             resume: SimResult | None = None) -> SimResult:
    """Run the given trials (an int n means trials 0..n-1) of one setting.

    progress: optional callable(done_steps, total_steps), called between chunks (for a bar).
    trace_every_steps: record every robot's pose every this many steps (``SimResult.trace``,
    shaped (n_trials, frames, 3, n_robots): x, y, theta). Results do not depend on it: the run
    is only cut into shorter chunks.
    resume: a finished result of the same setting, seed and trials at a shorter (or equal)
    duration: the run goes on from where it stopped to ``setup.duration_s``, and gives what a
    run of ``setup.duration_s`` from scratch gives, bit for bit. ``resume`` is not changed.
    With a trace, only the continuation is traced.
    """
    if engine not in ("numba", "python"):
        raise ValueError(f"unknown engine {engine!r}: use 'numba' (compiled) or 'python' (interpreted)")
    trial_ids = np.arange(trials) if isinstance(trials, (int, np.integer)) else np.asarray(trials)
    if trial_ids.ndim != 1 or trial_ids.size == 0:
        raise ValueError("trials must be a positive count or a non-empty list of trial indices")
    if trace_every_steps is not None and trace_every_steps < 1:
        raise ValueError("trace_every_steps must be >= 1")
    bp = setup.behaviour_params
    if bp.n_landmarks != setup.world.n_landmarks:
        raise ValueError(f"the behaviour expects {bp.n_landmarks} landmarks but the world has "
                         f"{setup.world.n_landmarks}: set BehaviourParams(n_landmarks=...) to match")
    nas = np.full((trial_ids.size, setup.n_samples), np.nan)
    sample_at = np.full(setup.n_steps, -1, dtype=np.int64)
    sample_at[setup.sample_steps()] = np.arange(setup.n_samples)
    if resume is not None:
        _check_resumable(resume, setup, trial_ids, seed)
        rs, merges, sent_back = _resumed(resume, setup, nas, sample_at, engine)
        wall_before = resume.wall_s
    else:
        rs, merges, sent_back = _fresh(setup, trial_ids, seed, engine)
        wall_before = 0.0
    t0 = time.perf_counter()
    frames, frame_states, frame_steps = _run_chunks(setup, rs, nas, merges, sent_back, sample_at,
                                                   engine, progress, trace_every_steps)
    wall = time.perf_counter() - t0 + wall_before
    return SimResult(
        setup=setup, trials=trial_ids, seed=seed,
        sample_times_s=setup.nas_period_s * np.arange(1, setup.n_samples + 1),
        nas=nas, merges=merges, sent_back=sent_back,
        robot_steps=int(trial_ids.size) * setup.n_robots * setup.n_steps,
        wall_s=wall, final_world=rs.world,
        trace=np.stack(frames, axis=1) if frames else None,
        trace_state=np.stack(frame_states, axis=1) if frame_states else None,
        trace_t_s=np.asarray(frame_steps, dtype=float) * setup.dt_s if frames else None,
        run_state=rs, ir_counts=rs.ir.counts.copy() if rs.ir.active else None)


def _fresh(setup: SimSetup, trial_ids: np.ndarray, seed: int, engine: str):
    """The run state before the first step (placed robots, their first readings), and zero
    merge and sent-back counts."""
    n_trials = int(trial_ids.size)
    n = setup.n_robots
    wcfg = setup.world
    bp = setup.behaviour_params
    gens = [trial_generators(seed, int(k)) for k in trial_ids]
    noise_gens = [g[2] for g in gens]
    world = W.new_world(n_trials, n)
    one = W.new_world(1, n)
    for t, (g_place, _, _) in enumerate(gens):
        W.place_robots(one, wcfg, int(g_place.integers(0, 2**63 - 1)),
                       clearance_m=setup.start_clearance_m)
        world[t] = one[0]
    sense = W.new_sense(n_trials, n)
    state = np.empty((n_trials, n, new_state().size))
    state[:] = new_state()
    if uses_q_table(algo_code(setup.algo)):
        q = np.full((n_trials, n, bp.n_states, bp.n_actions), np.nan)
    else:
        q = np.zeros((n_trials, n, 1, 1))
    # the readings before the first step, with their own noise draw
    first_noise = W.quiet_noise(n_trials, n)
    if wcfg.needs_uniforms:
        for t, g_noise in enumerate(noise_gens):
            first_noise[t, :, :W.NZ_SIZE] = g_noise.random((n, wcfg.noise_width))[:, :W.NZ_SIZE]
    sense_fn = W.compiled().sense_world if engine == "numba" else W.sense_world
    sense_fn(wcfg.pack(), world, first_noise, sense)
    rs = RunState(world=world, sense=sense, state=state, q=q, cmd=np.zeros((n_trials, n, CMD_SIZE)),
                  behaviour_generators=[g[1] for g in gens], noise_generators=noise_gens,
                  steps_done=0, ir=IR.IrRun.new(setup, seed, trial_ids, q.shape))
    return rs, np.zeros(n_trials, dtype=np.int64), np.zeros(n_trials, dtype=np.int64)


def _resumed(resume: SimResult, setup: SimSetup, nas: np.ndarray, sample_at: np.ndarray,
             engine: str):
    """A copy of a finished run's state and counts to go on from; its NAS samples go into nas."""
    old = resume.run_state
    rs = RunState(world=old.world.copy(), sense=old.sense.copy(), state=old.state.copy(),
                  q=old.q.copy(), cmd=old.cmd.copy(),
                  behaviour_generators=[copy.deepcopy(g) for g in old.behaviour_generators],
                  noise_generators=[copy.deepcopy(g) for g in old.noise_generators],
                  steps_done=int(old.steps_done), ir=old.ir.copy())
    kept = resume.nas.shape[1]
    nas[:, :kept] = resume.nas
    # a sample the shorter run stopped just before (its time fell inside the last step)
    # is taken now, from the world that step left
    late = np.flatnonzero(sample_at[:rs.steps_done] >= kept)
    if late.size:
        snap = np.empty(nas.shape[0])
        nas_fn = W.compiled().nas_world if engine == "numba" else W.nas_world
        nas_fn(setup.world.pack(), rs.world, snap)
        for s_idx in late:
            nas[:, sample_at[s_idx]] = snap
    return rs, resume.merges.copy(), resume.sent_back.copy()


def _run_chunks(setup: SimSetup, rs: RunState, nas, merges, sent_back, sample_at, engine,
                progress, trace_every_steps):
    """Step rs on to setup.n_steps, a chunk of steps (their uniforms drawn first) at a time;
    returns the trace (frames of poses, of behaviour states, and their step indices)."""
    n_trials, n = rs.world.shape[0], rs.world.shape[2]
    wcfg = setup.world
    noisy = wcfg.needs_uniforms
    nz_width = wcfg.noise_width
    wparams = wcfg.pack()
    bparams = setup.behaviour_params.to_record(compiled=engine == "numba")
    code = algo_code(setup.algo)
    chunk = max(1, min(_MAX_CHUNK_STEPS, _CHUNK_FLOATS // (n_trials * n * RAND_PER_STEP)))
    step_fn = compiled_run_steps() if engine == "numba" else run_steps
    # The behaviour's uniforms are filled by numpy before each chunk (a step may read any of the
    # three, so all are drawn; the loop's own PCG64 steps cost no less, measured); the world's
    # noise is drawn in the loop, only the columns the world reads (sim/draws.py).
    b_cols = np.zeros(0, dtype=np.int64)
    b_state, b_jumps = np.zeros((n_trials, 2), np.uint64), np.zeros((n_trials, 1, 4), np.uint64)
    if noisy:
        n_cols = np.asarray(wcfg.noise_columns_read, dtype=np.int64)
        n_state, n_jumps = D.stream_arrays(rs.noise_generators, nz_width, n_cols)
        noise = np.full((n_trials, 1, n, nz_width), 0.5)  # 0.5: no error (never read anyway)
    else:
        n_cols = np.zeros(0, dtype=np.int64)
        n_state, n_jumps = np.zeros((n_trials, 2), np.uint64), np.zeros((n_trials, 1, 4), np.uint64)
        noise = W.quiet_noise(n_trials, n)[:, None]
    v_left = np.zeros((n_trials, n))
    v_right = np.zeros((n_trials, n))
    frames, frame_states, frame_steps = [], [], []

    def record():
        frames.append(rs.world[:, W.W_X:W.W_THETA + 1].copy())
        frame_states.append(np.stack([rs.state[:, :, STATE_MODE], rs.state[:, :, STATE_N_UPDATES]],
                                     axis=1))
        frame_steps.append(rs.steps_done)

    if trace_every_steps is not None:
        chunk = min(chunk, int(trace_every_steps))
        record()
    total = setup.n_steps
    rand = None
    while rs.steps_done < total:
        done = rs.steps_done
        k = min(chunk, total - done)
        if rand is None or rand.shape[1] != k:
            rand = np.empty((n_trials, k, n, RAND_PER_STEP))
        # the same draws, in the same order, as g.random((k, n, RAND_PER_STEP)), in place
        for t in range(n_trials):
            rs.behaviour_generators[t].random(out=rand[t])
        ir = rs.ir
        ir_rand = ir.draw(k)
        step_fn(code, wparams, bparams, rs.world, rs.sense, rs.state, rs.q, rs.cmd, v_left,
                v_right, rand, noise, False, done, setup.dt_s, sample_at[done:done + k], nas,
                merges, sent_back, ir.params, ir.state, ir.counts, ir.snapshot, ir_rand,
                True, b_state, b_jumps, b_cols, n_state, n_jumps, n_cols)
        # the noise generators where g.random((k, n, width)) would have left them
        if noisy:
            D.store_states(rs.noise_generators, n_state)
        rs.steps_done = done + k
        if trace_every_steps is not None:
            record()
        if progress is not None:
            progress(rs.steps_done, total)
    return frames, frame_states, frame_steps


def _check_resumable(previous: SimResult, setup: SimSetup, trial_ids: np.ndarray, seed: int) -> None:
    """A run continues only into the same setting, seed and trials, at least as long."""
    if previous.run_state is None:
        raise ValueError("resume: that result carries no run state to continue from")
    if previous.seed != seed or not np.array_equal(previous.trials, trial_ids):
        raise ValueError(f"resume: the result is of seed {previous.seed}, trials "
                         f"{previous.trials.tolist()}; asked for seed {seed}, trials {trial_ids.tolist()}")
    if previous.setup.with_(duration_s=setup.duration_s) != setup:
        raise ValueError("resume: the result is of another setting (only duration_s may change)")
    if setup.n_steps < previous.run_state.steps_done:
        raise ValueError(f"resume: the result has run {previous.run_state.steps_done} steps, "
                         f"more than the {setup.n_steps} of duration_s = {setup.duration_s:g} s")


def select_trials(result: SimResult, positions) -> SimResult:
    """The part of a result (with its run state) that holds the trials at ``positions`` (indices
    into ``result.trials``): what one worker continues. Its wall time is 0 (not yet spent)."""
    pos = np.asarray(positions, dtype=np.int64)
    rs = result.run_state
    state = None if rs is None else RunState(
        world=rs.world[pos].copy(), sense=rs.sense[pos].copy(),
        state=rs.state[pos].copy(), q=rs.q[pos].copy(), cmd=rs.cmd[pos].copy(),
        behaviour_generators=[copy.deepcopy(rs.behaviour_generators[k]) for k in pos],
        noise_generators=[copy.deepcopy(rs.noise_generators[k]) for k in pos],
        steps_done=rs.steps_done, ir=None if rs.ir is None else rs.ir.select(pos))
    n = result.setup.n_robots
    return SimResult(
        setup=result.setup, trials=result.trials[pos].copy(), seed=result.seed,
        sample_times_s=result.sample_times_s, nas=result.nas[pos].copy(),
        merges=result.merges[pos].copy(), sent_back=result.sent_back[pos].copy(),
        robot_steps=int(pos.size) * n * (0 if rs is None else rs.steps_done), wall_s=0.0,
        final_world=result.final_world[pos].copy(), trace=None, run_state=state,
        ir_counts=None if result.ir_counts is None else result.ir_counts[pos].copy())


def join_trials(parts: list[SimResult]) -> SimResult:
    """One result from parts of the same setting and seed (e.g. one per worker), in trial order;
    its wall time is the parts' sum."""
    if not parts:
        raise ValueError("join_trials needs at least one part")
    first = parts[0]
    for p in parts[1:]:
        if p.setup != first.setup or p.seed != first.seed:
            raise ValueError("join_trials: the parts are of different settings or seeds")
    trials = np.concatenate([p.trials for p in parts])
    order = np.argsort(trials, kind="stable")

    def cat(get):
        return np.concatenate([get(p) for p in parts])[order]

    state = None
    if all(p.run_state is not None for p in parts):
        steps = {p.run_state.steps_done for p in parts}
        if len(steps) != 1:
            raise ValueError("join_trials: the parts have run different numbers of steps")
        beh = [g for p in parts for g in p.run_state.behaviour_generators]
        noi = [g for p in parts for g in p.run_state.noise_generators]
        state = RunState(
            world=cat(lambda p: p.run_state.world), sense=cat(lambda p: p.run_state.sense),
            state=cat(lambda p: p.run_state.state),
            q=cat(lambda p: p.run_state.q), cmd=cat(lambda p: p.run_state.cmd),
            behaviour_generators=[beh[k] for k in order], noise_generators=[noi[k] for k in order],
            steps_done=steps.pop(), ir=IR.IrRun.join([p.run_state.ir for p in parts], order))
    return SimResult(
        setup=first.setup, trials=trials[order], seed=first.seed,
        sample_times_s=first.sample_times_s, nas=cat(lambda p: p.nas),
        merges=cat(lambda p: p.merges), sent_back=cat(lambda p: p.sent_back),
        robot_steps=int(sum(p.robot_steps for p in parts)), wall_s=float(sum(p.wall_s for p in parts)),
        final_world=cat(lambda p: p.final_world), trace=None, run_state=state,
        ir_counts=(cat(lambda p: p.ir_counts) if all(p.ir_counts is not None for p in parts)
                   else None))


def warm_up(setup: SimSetup | None = None) -> float:
    """Compile (or load from the cache) the numba loop with a tiny run; returns seconds taken."""
    t0 = time.perf_counter()
    base = setup or SimSetup()
    tiny = base.with_(duration_s=base.dt_s, nas_period_s=base.dt_s)
    simulate(tiny, 1, 0, engine="numba")
    return time.perf_counter() - t0


__all__ = [
    "ALGO_NAMES",
    "RunState",
    "SimResult",
    "SimSetup",
    "compiled_functions",
    "join_trials",
    "observe",
    "run_steps",
    "select_trials",
    "share",
    "share_at_meetings",
    "share_on_cue",
    "share_q_tables",
    "simulate",
    "trial_generators",
    "warm_up",
]
