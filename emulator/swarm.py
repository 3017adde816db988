"""An emulated swarm: N robots in one world, each with its boards on its own virtual I2C bus.

Virtual time advances in control ticks of 20 ms (the LLC's 50 Hz loop). The boards are the
firmware cores built for the host (:mod:`kobot.emulator.native`); one call per tick steps every
board of every robot: the RnB cores run their main loops for the tick against the world's
sector ranges (and hear the IR bursts of the robots they see), and each LLC core runs one
control cycle on encoder counts from its tracks' travel and floor ADC samples from the intensity
under each floor sensor. The LLC's motor model returns how far each track moved; the world
engine then moves the robots by that and resolves contacts. The emulator runs as fast as it can by
default; :meth:`EmulatedSwarm.run` can pace it to wall-clock time; in-process clients step it
deterministically with :meth:`EmulatedSwarm.step` / :meth:`EmulatedSwarm.advance`.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import replace

import numpy as np

from kobot.controller import jit
from kobot.controller.camera import Sighting
from kobot.controller.jit import HAVE_NUMBA
from kobot.emulator.faults import FaultConfig, FaultInjector
from kobot.emulator.llc_board import EmulatedLlcBoard
from kobot.emulator.native import NativeBoards
from kobot.emulator.peripherals import EmulatedINA219, EmulatedPCA9685
from kobot.emulator.rnb_board import EmulatedRnbBoard
from kobot.emulator.virtual_bus import BusFaults, VirtualBus
from kobot.protocol.generated import llc_map, rnb_map, robot
from kobot.world import config as _world_config
from kobot.world import engine as W
from kobot.world.config import WorldConfig
from kobot.world.scenes import LAB_ARENA_M, LAB_CUE_RADIUS_M

TICK_S = robot.LLC_CONTROL_PERIOD_MS / 1000.0
TICK_MS = round(TICK_S * 1000)
INA219_ADDRESS = robot.INA219_I2C_ADDRESS
PCA9685_ADDRESS = robot.PCA9685_I2C_ADDRESS


def emulator_world_config(arena_width_m: float = LAB_ARENA_M[0],
                          arena_height_m: float = LAB_ARENA_M[1],
                          cue_radius_m: float = LAB_CUE_RADIUS_M, **overrides) -> WorldConfig:
    """World defaults for emulating real Kobot-T hardware (rather than the thesis' kinematic
    simulation): the RnB board sees 0.2 m, the camera 0.5 m (the lab's setting) within the Pi
    camera's 62.2 deg field of view, tracks saturate at the motors' top speed (protocol/robot.toml:
    track_speed_max_m_s, 0.12 m/s on the 5 V supply, as the motor models), and odometry
    integrates the encoders (pushes are not seen)."""
    base = {"arena_width_m": arena_width_m, "arena_height_m": arena_height_m,
            "cue_radius_m": cue_radius_m, "rnb_max_range_m": 0.2,
            "camera_range_m": robot.LANDMARK_DETECTION_RANGE_M,
            "camera_fov_rad": math.radians(62.2),
            "track_speed_limit_m_s": robot.TRACK_SPEED_MAX_M_S, "odometry_ideal": False}
    base.update(overrides)
    return WorldConfig(**base)


class EmulatedRobot:
    """One robot's hardware: the boards on its virtual I2C bus, and its camera."""

    def __init__(self, swarm: EmulatedSwarm, index: int, robot_id: int,
                 bus_faults: BusFaults | None) -> None:
        self.swarm = swarm
        self.index = index
        if swarm.elf_pool is not None:  # the flashed images, in a worker process
            from kobot.emulator.stm32.swarm_workers import RemoteLlc, RemoteRnb
            self.llc = RemoteLlc(swarm.elf_pool, index)
            self.rnb = RemoteRnb(swarm.elf_pool, index, robot_id)
        elif swarm.board_kind == "elf":  # the flashed images on emulated STM32F103s
            from kobot.emulator.stm32.swarm_boards import make_elf_boards
            self.llc, self.rnb = make_elf_boards(swarm.seed * 1000 + index, robot_id)
        else:
            self.llc = EmulatedLlcBoard(swarm.boards, index)
            self.rnb = EmulatedRnbBoard(robot_id, swarm.boards, index)
        self.battery = EmulatedINA219()
        self.gripper = EmulatedPCA9685()
        self.bus = VirtualBus({llc_map.I2C_ADDRESS: self.llc, rnb_map.I2C_ADDRESS: self.rnb,
                               INA219_ADDRESS: self.battery, PCA9685_ADDRESS: self.gripper},
                              faults=bus_faults)
        # The cores' port lock: a bus transaction (the I2C interrupt on a board) and a tick of
        # the cores (their control cycles) never overlap, whichever thread serves the bus. The
        # C calls release the GIL, so without it they would run at the same time. With the
        # images in worker processes each bus keeps its own lock, so that the robots'
        # controllers can make their transactions at once (from threads, kobot.emulator.
        # emulated_run): whoever steps such a swarm does not step it during a transaction.
        if swarm.elf_pool is None:
            self.bus._lock = swarm.lock

    @property
    def robot_id(self) -> int:
        """The ID this robot was given (its RnB board sends it until a reset forgets it)."""
        return self.rnb.provisioned_id

    def pose(self) -> tuple[float, float, float]:
        w = self.swarm.world[0]
        return float(w[W.W_X, self.index]), float(w[W.W_Y, self.index]), float(w[W.W_THETA, self.index])

    def camera(self) -> Sighting | None:
        """The nearest landmark in view of the emulated camera, or None."""
        s = self.swarm.sense[0, self.index]
        idx = int(s[W.S_LM_INDEX])
        if idx < 0:
            return None
        return Sighting(int(s[W.S_LM_ARUCO_ID]), float(s[W.S_LM_DIST_M]),
                        float(s[W.S_LM_BEARING_RAD]), float(s[W.S_LM_NORMAL_RAD]),
                        landmark_index=idx)

    def on_cue(self) -> bool:
        return bool(self.swarm.sense[0, self.index, W.S_ON_CUE])


#: with ``run(realtime=True)``: the most virtual time the world makes up at full speed after it
#: fell behind the wall clock (a few ticks of jitter); a longer lag is dropped, not made up
REALTIME_CATCH_UP_S = 0.1


def _check_boards(n_robots: int, boards: str, faults: FaultConfig | None, elf_workers: int) -> None:
    """EmulatedSwarm's arguments about its robots and boards, each refused with what to do."""
    if n_robots < 1:
        raise ValueError("an emulated swarm needs at least one robot")
    if boards not in ("core", "elf"):
        raise ValueError(f"unknown board kind {boards!r}: use core or elf")
    if boards == "core" and faults is not None and faults.i2c_lockup_per_s > 0:
        raise ValueError("fault i2c_lockup_per_s needs --boards elf: the firmware cores have "
                         "no I2C peripheral to lock up (set it to 0 or use --boards elf)")
    if elf_workers < 1:
        raise ValueError(f"elf_workers must be >= 1, got {elf_workers}")
    if boards == "core" and elf_workers != 1:
        raise ValueError("elf_workers: the worker processes run flashed images; use "
                         "boards='elf' (the firmware cores step in one native call)")


class EmulatedSwarm:
    def __init__(self, n_robots: int, config: WorldConfig | None = None, seed: int = 0,
                 faults: FaultConfig | None = None, robot_ids: list[int] | None = None,
                 poses: list[tuple[float, float, float]] | None = None,
                 engine: str = "auto", boards: str = "core", elf_workers: int = 1) -> None:
        _check_boards(n_robots, boards, faults, elf_workers)
        # core: the firmware cores in the native library (self.boards steps them all per tick);
        # elf: the flashed images on emulated STM32F103s (kobot.emulator.stm32), one per board
        self.board_kind = boards
        #: with boards="elf" and elf_workers > 1: the worker processes that own the images
        #: (kobot.emulator.stm32.swarm_workers; at most one per robot); None: in this process
        self.elf_pool = None
        self.config = config or emulator_world_config()
        self.params = self.config.pack()
        self.n = n_robots
        self.seed = seed
        self.rng = np.random.Generator(np.random.PCG64(seed))
        self.world = W.new_world(1, n_robots)
        if poses is not None:
            xs, ys, ths = (np.array([[p[k] for p in poses]]) for k in range(3))
            W.set_poses(self.world, self.config, xs, ys, ths)
        else:
            W.place_robots(self.world, self.config, seed, clearance_m=0.02)
        self.sense = W.new_sense(1, n_robots)
        self.noise = W.quiet_noise(1, n_robots)
        self._noisy = self.config.has_noise
        if engine == "auto":
            engine = "numba" if HAVE_NUMBA else "python"
        # the world is sensed once on its own, here (then every tick with the step): the
        # interpreted twin of the compiled function (bit-identical, the engines' lock-step tests)
        # takes under a millisecond for it, where compiling it costs a cold start ~7 s of CPU
        # and loading it from the cache a warm start ~0.05 s
        self._sense_world = W.sense_world
        if engine == "numba":
            self._step_and_sense = W.compiled().step_and_sense_world
        else:
            self._step_and_sense = W.step_and_sense_world
        self.faults_config = faults or FaultConfig()
        ids = robot_ids if robot_ids is not None else list(range(1, n_robots + 1))
        if len(ids) != n_robots or len(set(ids)) != n_robots:
            raise ValueError("robot_ids needs one distinct ID per robot")
        self.lock = threading.RLock()
        self.boards = (NativeBoards(n_robots, [seed * 1000 + i for i in range(n_robots)])
                       if boards == "core" else None)
        if boards == "elf" and min(elf_workers, n_robots) > 1:
            from kobot.emulator.stm32.swarm_workers import ElfWorkerPool
            self.elf_pool = ElfWorkerPool(min(elf_workers, n_robots),
                                          [(i, seed * 1000 + i, ids[i]) for i in range(n_robots)])
        try:
            self.robots = [
                EmulatedRobot(self, i, ids[i], self.faults_config.bus_faults(seed * 1000 + i))
                for i in range(n_robots)
            ]
        except BaseException:
            self.close()
            raise
        self._travel = np.zeros((n_robots, 2))
        self._floors = np.zeros((n_robots, 4))
        self._rnb_range = np.zeros((n_robots, 8))
        self._rnb_class = np.zeros((n_robots, 8), dtype=np.int32)
        self._rnb_other = np.zeros((n_robots, 8), dtype=np.int32)
        self._inputs = _compiled_inputs() if engine == "numba" else board_inputs
        if self.boards is not None:
            self.boards.bind(self._travel, self._floors, self._rnb_range, self._rnb_class,
                             self._rnb_other)
        try:
            self.injector = FaultInjector(self.faults_config, self, seed)
        except BaseException:
            self.close()
            raise
        self.v_left = np.zeros((1, n_robots))
        self.v_right = np.zeros((1, n_robots))
        self.time_s = 0.0
        self.ticks = 0
        self._prepare_ticks(engine == "numba")
        self._sense_world(self.params, self.world, self.noise, self.sense)

    def _prepare_ticks(self, compiled: bool) -> None:
        """What every tick uses, made once: the array views it passes (the arrays are never
        replaced; each view is an allocation per tick otherwise), the peripherals it ticks, and
        (``compiled``) the tick's compiled functions loaded now for these arrays, with the
        collector paused (kobot.world.jit.load_for), rather than at the first tick."""
        self._world0, self._sense0 = self.world[0], self.sense[0]
        self._v_rows = (self.v_left[0], self.v_right[0])
        self._moved_tracks = (None if self.boards is None else
                              (self.boards.moved_m[0::2], self.boards.moved_m[1::2]))
        self._ticking = [p for r in self.robots for p in (r.battery, r.gripper)
                         if not getattr(p.tick, "idle", False)]  # those with something to time
        if compiled:
            from kobot.world.jit import load_for

            load_for(self._inputs, self.params, self._world0, self._sense0, self._travel,
                     self._floors, self._rnb_range, self._rnb_class, self._rnb_other)
            load_for(self._step_and_sense, self.params, self.world, self.v_left, self.v_right,
                     TICK_S, self.noise, self.sense)

    # ---------------------------------------------------------------- stepping
    def step(self) -> None:
        """One 20 ms control tick of the whole swarm."""
        with self.lock:
            self._inputs(self.params, self._world0, self._sense0, self._travel, self._floors,
                         self._rnb_range, self._rnb_class, self._rnb_other)
            v_left, v_right = self._v_rows
            if self.boards is not None:
                self.boards.step()  # into boards.moved_m, whose two tracks' views these are
                moved_left, moved_right = self._moved_tracks
            else:
                moved = self._step_elf()
                moved_left, moved_right = moved[0::2], moved[1::2]
            np.divide(moved_left, TICK_S, out=v_left)  # into place: no temporaries
            np.divide(moved_right, TICK_S, out=v_right)
            if self._noisy:
                self.noise = self.rng.random((1, self.n, W.NZ_SIZE))
            self._step_and_sense(self.params, self.world, self.v_left, self.v_right, TICK_S,
                                 self.noise, self.sense)
            for p in self._ticking:  # each robot's battery monitor and gripper driver that times
                p.tick(TICK_MS)
            self.injector.tick(TICK_S)
            self.time_s += TICK_S
            self.ticks += 1

    def _step_elf(self) -> np.ndarray:
        """One tick of the image boards (``boards="elf"``) from the same inputs the cores get:
        each LLC image runs 20 ms with its tracks' travel and floor intensities and returns how
        far its tracks moved (the one motor/track model, in the native library); then each RnB
        image runs 20 ms against its sector ranges, hearing one tick later what the robots it
        sees emitted (SwarmRnb.scan and hear: the same for every pair of robots whatever the
        order the images run in, so they may run at once, in worker processes)."""
        moved = np.zeros(2 * self.n)
        robots = self.robots
        ids = [r.robot_id for r in robots]
        rows = [(i, tuple(self._travel[i].tolist()), tuple(self._floors[i].tolist()),
                 self._rnb_range[i].tolist(), self._rnb_class[i].tolist(),
                 [ids[j] if j >= 0 else -1 for j in self._rnb_other[i].tolist()])
                for i in range(self.n)]
        if self.elf_pool is not None:
            for i, v_left, v_right, envelope in self.elf_pool.tick(rows):
                moved[2 * i], moved[2 * i + 1] = v_left * TICK_S, v_right * TICK_S
                robots[i].rnb.world_envelope = envelope
            return moved
        for i, travel, floors, _r, _c, _o in rows:
            v_left, v_right = robots[i].llc.control_tick(travel, floors, TICK_MS)
            moved[2 * i], moved[2 * i + 1] = v_left * TICK_S, v_right * TICK_S
        pending = {r.robot_id: r.rnb.pending_envelope() for r in robots}
        for i, _t, _f, ranges, classes, others in rows:
            robots[i].rnb.scan(ranges, classes, others, pending)
        envelopes = {r.robot_id: r.rnb.world_envelope for r in robots}
        for r in robots:
            r.rnb.hear(envelopes)
        return moved

    def close(self) -> None:
        """Stop the image workers, if any (the swarm cannot step after that)."""
        if self.elf_pool is not None:
            self.elf_pool.close()
            self.elf_workers_cpu_s = self.elf_pool.worker_cpu_s

    #: CPU seconds the image workers reported when they were stopped (0 without workers)
    elf_workers_cpu_s = 0.0

    def advance(self, duration_s: float) -> None:
        """Step until ``duration_s`` more virtual seconds have passed."""
        for _ in range(round(duration_s / TICK_S)):
            self.step()

    def run(self, realtime: bool = False, stop_event: threading.Event | None = None,
            duration_s: float | None = None) -> None:
        """Step in a loop until ``stop_event`` is set (or ``duration_s`` has passed); paced to
        wall-clock time with ``realtime``, else as fast as it goes."""
        stop_event = stop_event or threading.Event()
        t0_wall = time.monotonic()
        t0_sim = self.time_s
        while not stop_event.is_set():
            if duration_s is not None and self.time_s - t0_sim >= duration_s - 1e-9:
                return
            self.step()
            if not realtime:
                time.sleep(0)  # let bridge threads serve their clients between ticks
            if realtime:
                now = time.monotonic()
                ahead = (self.time_s - t0_sim) - (now - t0_wall)
                if ahead > 0:
                    stop_event.wait(ahead)
                elif ahead < -REALTIME_CATCH_UP_S:
                    # fallen behind (a loaded machine, a stopped process): the world runs on
                    # slower than the wall clock instead of bursting through the lag, which a
                    # controller would see as time jumping ahead
                    t0_wall = now - (self.time_s - t0_sim) - REALTIME_CATCH_UP_S

    # ---------------------------------------------------------------- observation
    def nas(self) -> float:
        """Fraction of robots inside the cue radius now."""
        return float(np.mean(self.sense[0, :, W.S_ON_CUE]))

    def poses(self) -> np.ndarray:
        wt = self.world[0]
        return np.stack([wt[W.W_X], wt[W.W_Y], wt[W.W_THETA]], axis=1).copy()

    def with_config(self, **changes) -> WorldConfig:
        return replace(self.config, **changes)


def board_inputs(params, wt, st, travel, floors, rnb_range, rnb_class, rnb_other):
    """What the boards' pins see, for every robot of one trial: track travel (encoders), the
    floor intensity under each floor sensor, and per RnB sector the range, class and the index
    of the robot seen."""
    for i in range(wt.shape[1]):
        travel[i, 0] = wt[W.W_TRACK_LEFT_M, i]
        travel[i, 1] = wt[W.W_TRACK_RIGHT_M, i]
        W.floor_sensor_intensities(params, wt[W.W_X, i], wt[W.W_Y, i], wt[W.W_THETA, i], floors[i])
        for k in range(8):
            rnb_range[i, k] = st[i, W.S_RNB_RANGE_M + k]
            rnb_class[i, k] = int(st[i, W.S_RNB_CLASS + k])
            rnb_other[i, k] = int(st[i, W.S_RNB_ID + k])


_COMPILED_INPUTS = None


def compiled_functions() -> list:
    """The numba-compiled functions an emulated swarm calls (not compiled until first called);
    with :func:`kobot.world.jit.is_cached`, whether a first run will compile them."""
    return [W.compiled().step_and_sense_world, _compiled_inputs()]


def _compiled_inputs():
    global _COMPILED_INPUTS
    if _COMPILED_INPUTS is None:
        from kobot.world.jit import compile_with_dependencies

        _COMPILED_INPUTS = compile_with_dependencies(board_inputs, [W, _world_config, jit])
    return _COMPILED_INPUTS
