"""N robot controllers against N emulated robots in one emulated world, in virtual time.

Each robot gets the very controller a Kobot-T runs (:class:`kobot.controller.robot.RobotController`)
with its board clients on the robot's virtual I2C bus (through the smbus2 transport, exactly as on
``/dev/i2c-1``), the emulated camera, and a Q-table link on its own UDP port of 127.0.0.1. Virtual
time advances in lock-step: every controller runs one cycle, then the world is stepped by one
control period (five 20 ms board ticks at 10 Hz). Nothing sleeps, so a run goes as fast as the
emulator and the controllers compute, and it is reproducible from its seed.

Behaviour parameters default to the real robots' (``BehaviourParams.for_robot``: 2 x 3 actions,
cue threshold 50), since the emulator models the hardware rather than the thesis' kinematic
simulation; any of them can be overridden.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from kobot.controller.behaviours.algorithms import algorithm
from kobot.controller.behaviours.params import BehaviourParams
from kobot.controller.camera import Sighting
from kobot.controller.comms import QTableLink
from kobot.controller.irshare import SHARE_WINDOW_S, IrTableLink, check_sharing, ir_link
from kobot.controller.persistence import StateStore
from kobot.controller.qtable_wire import initial_sequence
from kobot.controller.robot import (
    DEFAULT_LINK_GRACE_S,
    DEFAULT_MAX_FAILED_CYCLES,
    DEFAULT_PERIOD_S,
    PersistentBoardFailure,
    RobotController,
    learning_layout,
)
from kobot.controller.runlog import RunStamp
from kobot.emulator.loopback import LoopbackDelivery
from kobot.protocol.client import LlcClient, RnbClient
from kobot.protocol.transport import SMBusTransport

log = logging.getLogger(__name__)

DEFAULT_NAS_PERIOD_S = 10.0
LOOPBACK = "127.0.0.1"
#: the boot epoch of every emulated robot's Q-table sequence numbers (each run's receivers are
#: as new as its senders), so the datagrams do not take the wall clock's seconds as a robot
#: without a boot counter does
EMULATED_BOOT_EPOCH = 1


class EmulatedCamera:
    """The emulated robot's camera behind the controller's camera interface."""

    def __init__(self, robot) -> None:
        self.robot = robot

    def look(self) -> Sighting | None:
        return self.robot.camera()


@dataclass
class EmulatedRunResult:
    algo: str
    robots: int
    duration_s: float
    nas: list[tuple[float, float]] = field(default_factory=list)
    nas_final: float = math.nan
    wall_s: float = 0.0
    cpu_s: float = 0.0  # this process's CPU time (the wall time also counts other work)
    stopped_early: bool = False
    robot_stats: list[dict] = field(default_factory=list)
    #: robots whose controller gave up (PersistentBoardFailure): robot ID -> message; the
    #: others ran on to the end
    failed_robots: dict[int, str] = field(default_factory=dict)
    #: robots whose learning state could not be saved at the end
    unsaved_robots: list[int] = field(default_factory=list)
    faults_injected: dict[str, int] = field(default_factory=dict)

    def totals(self) -> dict:
        """Cycles over all robots: ok, failed, and the failures by cause."""
        causes: dict[str, int] = {}
        for r in self.robot_stats:
            for k, v in r["failures"].items():
                if v:
                    causes[k] = causes.get(k, 0) + v
        return {"cycles_ok": sum(r["cycles_ok"] for r in self.robot_stats),
                "cycles_failed": sum(r["cycles_failed"] for r in self.robot_stats),
                "failures": causes}

    def as_dict(self) -> dict:
        """The JSON object `kobot run --emulate --json` prints."""
        d = {"algo": self.algo, "robots": self.robots, "duration_s": self.duration_s,
             "nas": [[round(t, 3), round(v, 6)] for t, v in self.nas],
             "nas_final": self.nas_final}
        d.update(self.totals())
        d["per_robot"] = [{"robot_id": r["robot_id"], "cycles_ok": r["cycles_ok"],
                           "cycles_failed": r["cycles_failed"],
                           "failures": {k: v for k, v in r["failures"].items() if v},
                           "save_failures": r["save_failures"],
                           "board_resets": r["board_resets"],
                           "reconfigurations": r["reconfigurations"],
                           "reconnects": r["reconnects"],
                           **{k: v for k, v in r.items() if k.startswith("ir_")}}
                          for r in self.robot_stats]
        if self.failed_robots:
            d["failed_robots"] = {str(k): v for k, v in self.failed_robots.items()}
        if self.unsaved_robots:
            d["unsaved_robots"] = list(self.unsaved_robots)
        if self.faults_injected:
            d["faults_injected"] = dict(self.faults_injected)
        return d


def nas_final(samples: list[tuple[float, float]], duration_s: float) -> float:
    """Mean NAS over the samples of the last 10 % of the run (the last sample if none is)."""
    if not samples:
        return math.nan
    tail = [v for t, v in samples if t >= 0.9 * duration_s - 1e-9]
    return float(np.mean(tail if tail else [samples[-1][1]]))


def state_path(state_dir: str | Path, robot_id: int) -> Path:
    return Path(state_dir) / f"robot-{robot_id}-state.json"


STATE_KEY_FILE = "state.key"


def state_key(state_dir: str | Path) -> bytes:
    """The key that signs the emulated robots' state files in ``state_dir`` (the robots' keyed
    HMAC format, as `kobot run` writes under the swarm key): 32 random bytes kept in
    ``state_dir/state.key`` (mode 0600), made at the first run, so a later run resumes from the
    same files and a file edited, or made elsewhere, is refused. Not a simulation draw: no seed.
    OSError when it cannot be read or written; ValueError when the file is not such a key."""
    import os
    import secrets

    from kobot.controller.persistence import atomic_write_bytes
    from kobot.controller.safefile import read_regular_file

    path = Path(state_dir) / STATE_KEY_FILE
    try:
        text = read_regular_file(path, 1024).decode("ascii", "replace").strip()
    except FileNotFoundError:
        key = secrets.token_bytes(32)
        Path(state_dir).mkdir(parents=True, exist_ok=True)
        old = os.umask(0o077)
        try:
            atomic_write_bytes(path, (key.hex() + "\n").encode())
        finally:
            os.umask(old)
        return key
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != 32:
        raise ValueError(f"{path}: not a state key (64 hex digits); remove it to start the "
                         "states in that folder afresh")
    return key


def _check_period(period_s: float) -> int:
    from kobot.emulator.swarm import TICK_S

    ticks = round(period_s / TICK_S)
    if ticks < 1 or abs(ticks * TICK_S - period_s) > 1e-9:
        raise ValueError(f"the control period must be a whole number of the emulator's "
                         f"{TICK_S * 1000:g} ms ticks, got {period_s} s")
    return ticks


def run_emulated(algo: str, n_robots: int, *, world=None, params: BehaviourParams | None = None,
                 duration_s: float = 600.0, seed: int = 0, period_s: float = DEFAULT_PERIOD_S,
                 nas_period_s: float = DEFAULT_NAS_PERIOD_S, state_dir: str | Path | None = None,
                 save_every_updates: int = 10, log_dir: str | Path | None = None, faults=None,
                 max_failed_cycles: int = DEFAULT_MAX_FAILED_CYCLES,
                 on_sample: Callable[[float, float], None] | None = None,
                 stop_event: threading.Event | None = None,
                 link_grace_s: float = DEFAULT_LINK_GRACE_S,
                 on_cycle: Callable[[object, list], None] | None = None,
                 on_swarm: Callable[[object], None] | None = None,
                 before_start: Callable[[object], None] | None = None,
                 boards: str = "core", sharing: str = "wifi",
                 elf_workers: int | None = None) -> EmulatedRunResult:
    """Run ``n_robots`` controllers of ``algo`` for ``duration_s`` virtual seconds.

    ``world``: a WorldConfig (default: the emulator's, the lab's arena and cue of
    kobot.world.scenes).
    ``state_dir``: keep each robot's learning state there (restored at start, saved every
    ``save_every_updates`` updates and at the end). ``log_dir``: one JSON-lines log per robot.
    ``on_sample(t, nas)`` is called at every NAS sample. Setting ``stop_event`` ends the run
    early (motors stopped, state saved). A robot whose controller gives up
    (:class:`PersistentBoardFailure`: its boards failed too many cycles in a row, or its link
    stayed lost past ``link_grace_s``) is stopped, saved and retired; the others run on, and the
    result lists it in ``failed_robots``. Every robot's exit save is attempted whatever happened to
    the others. Bus delays pass in virtual time (each robot's clients see a virtual clock), so a
    stretched transaction uses up the cycle's time budget as it would on a robot.
    ``on_cycle(swarm, controllers)`` is called after every control cycle (tests, the soak);
    ``on_swarm(swarm)`` sees the emulated swarm before the first cycle (the benchmark
    instruments it); ``before_start(swarm)`` runs before the controllers start (e.g. to
    configure the boards: what they hold then is what a reset board gets back).
    ``sharing``: how SRLA's robots swap tables, "wifi" (UDP on loopback) or "ir" (each robot's
    emulated RnB board, kobot.controller.irshare).
    ``elf_workers`` (``boards="elf"``): worker processes that run the robots' images at once
    (kobot.emulator.stm32.swarm_workers; the same result as 1, in this process); None: one per
    core this process may use, at most one per robot.
    """
    from kobot.emulator.swarm import EmulatedSwarm

    spec = algorithm(algo)
    check_sharing(sharing)
    ticks_per_cycle, world, params = _checked_setup(n_robots, duration_s, nas_period_s,
                                                    period_s, world, params)
    elf = {}
    if boards != "core":
        from kobot.emulator.stm32.swarm_workers import default_workers

        elf = {"boards": boards, "elf_workers": (default_workers(n_robots) if elf_workers is None
                                                 else elf_workers)}
    swarm = EmulatedSwarm(n_robots, world, seed=seed, faults=faults, **elf)
    try:
        return _run_swarm(swarm, spec, algo, n_robots, world, params, duration_s, seed,
                          period_s, nas_period_s, state_dir, save_every_updates, log_dir,
                          max_failed_cycles, on_sample, stop_event, link_grace_s, on_cycle,
                          on_swarm, before_start, sharing, ticks_per_cycle)
    finally:
        swarm.close()


def _run_swarm(swarm, spec, algo, n_robots, world, params, duration_s, seed, period_s,
               nas_period_s, state_dir, save_every_updates, log_dir, max_failed_cycles,
               on_sample, stop_event, link_grace_s, on_cycle, on_swarm, before_start, sharing,
               ticks_per_cycle) -> EmulatedRunResult:
    landmark_ids = [lm.aruco_id for lm in world.landmark_list()]
    if on_swarm is not None:
        on_swarm(swarm)
    stop_event = stop_event or threading.Event()
    key = np.random.Generator(np.random.PCG64([seed, 0x51A])).bytes(32)
    result = EmulatedRunResult(algo=algo, robots=n_robots, duration_s=float(duration_s))
    wall0, cpu0 = time.perf_counter(), time.process_time()
    lag = _VirtualLag(swarm, n_robots)
    stamp, wall_start = _virtual_stamp(swarm)
    keyed = None if state_dir is None else state_key(state_dir)   # the robots' keyed format
    with ExitStack() as stack:
        controllers, links = _make_controllers(
            stack, swarm, lag, stamp, key, keyed, spec, algo, params, seed, landmark_ids,
            state_dir, save_every_updates, log_dir, period_s, max_failed_cycles, link_grace_s,
            sharing)
        truth = _truth_log(stack, log_dir, world, wall_start, swarm)
        for link in links:  # loopback: every robot sends to every other robot's port
            link.destinations = [other.address for other in links if other is not link]
        if before_start is not None:
            before_start(swarm)
        for c in controllers:
            c.start()
        delivery = LoopbackDelivery([c.link for c in controllers])
        try:
            _run_cycles(swarm, controllers, result, lag.lag_s, round(duration_s / period_s),
                        ticks_per_cycle, nas_period_s, stop_event, on_cycle, on_sample, truth,
                        delivery)
        finally:
            _shut_down(controllers, result)
        _record_stats(result, swarm, controllers)
    result.nas_final = nas_final(result.nas, duration_s)
    swarm.close()  # the image workers, if any, say their CPU time
    result.wall_s = time.perf_counter() - wall0
    result.cpu_s = time.process_time() - cpu0 + swarm.elf_workers_cpu_s
    return result


def _make_controllers(stack, swarm, lag, stamp, key, keyed, spec, algo, params, seed,
                      landmark_ids, state_dir, save_every_updates, log_dir, period_s,
                      max_failed_cycles, link_grace_s, sharing="wifi"):
    """One RobotController per emulated robot, on its virtual bus and clock, with its Q-table
    link (SRLA), state file and log; returns them and the links."""
    controllers = []
    links = []
    for robot in swarm.robots:
        robot.bus.faults.sleep = lag.sleep(robot.index)
        transport = SMBusTransport(robot.bus)
        # the link's rate limits count virtual seconds: the run goes faster than real time,
        # and every emulated robot shares the loopback address
        clock = lag.clock(robot.index)
        rnb = RnbClient(transport, clock=clock)
        link = None
        if spec.shares and sharing == "ir":   # the RnB board's IR outbox and inbox
            link = ir_link(rnb, robot.robot_id, key, params.new_q_table().shape, clock=clock)
        elif spec.shares:
            link = stack.enter_context(QTableLink(
                robot.robot_id, key, port=0, bind_address=LOOPBACK,
                expected_shape=params.new_q_table().shape, clock=clock,
                initial_sequence=initial_sequence(EMULATED_BOOT_EPOCH)))
            links.append(link)
        store = _state_store(state_dir, robot, swarm, spec, algo, params, save_every_updates,
                             keyed)
        log_file = None if log_dir is None else stack.enter_context(_open_log(log_dir, robot))
        controllers.append(RobotController(
            LlcClient(transport, clock=clock), rnb, algo=algo, share_window_s=SHARE_WINDOW_S[sharing],
            robot_id=robot.robot_id, params=params, seed=seed, camera=EmulatedCamera(robot),
            landmark_ids=landmark_ids, link=link, store=store, log_file=log_file,
            period_s=period_s, max_failed_cycles=max_failed_cycles,
            link_grace_s=link_grace_s, stamp=stamp))
    return controllers, links


def _virtual_stamp(swarm) -> tuple[RunStamp, float]:
    """One run ID for the run's robots, and the real start; their logs' wall time is the virtual
    time from the real start, so an emulated run's logs line up as a real run's do
    (kobot.controller.runlog)."""
    wall_start = time.time()
    return (RunStamp(wall_clock=lambda: wall_start + swarm.time_s,
                     mono_clock=lambda: swarm.time_s), wall_start)


class _VirtualLag:
    """Virtual time each robot spends in stretched bus transactions this cycle: its clients'
    clock runs ahead by it, and a delayed transaction adds to it instead of sleeping."""

    def __init__(self, swarm, n_robots: int) -> None:
        self.swarm = swarm
        self.lag_s = [0.0] * n_robots

    def clock(self, i: int):
        return lambda: self.swarm.time_s + self.lag_s[i]

    def sleep(self, i: int):
        def sleep(seconds: float) -> None:
            self.lag_s[i] += seconds
        return sleep


def _truth_log(stack, log_dir, world, wall_start, swarm):
    """The emulator's ground truth beside the robots' logs (None without a log folder), with
    the poses at the start."""
    if log_dir is None:
        return None
    from kobot.world.truthlog import TRUTH_FILE, TruthLog, arena_of

    truth = TruthLog(Path(log_dir) / TRUTH_FILE, arena_of(world), wall_start)
    stack.callback(truth.close)
    truth.poses(swarm.time_s, dict(zip([r.robot_id for r in swarm.robots], swarm.poses())))
    return truth


def _open_log(log_dir, robot):
    """The robot's JSON-lines log in log_dir (appended to)."""
    Path(log_dir).mkdir(parents=True, exist_ok=True)
    return open(Path(log_dir) / f"robot-{robot.robot_id}.jsonl", "a", encoding="utf-8")


def _checked_setup(n_robots, duration_s, nas_period_s, period_s, world, params):
    """The run's control ticks per cycle, world and behaviour parameters, each checked."""
    from kobot.emulator.swarm import emulator_world_config

    if n_robots < 1:
        raise ValueError("an emulated run needs at least one robot (--robots N)")
    if not duration_s > 0:
        raise ValueError(f"the duration must be > 0 s, got {duration_s}")
    if not nas_period_s > 0:
        raise ValueError(f"the NAS sampling period must be > 0 s, got {nas_period_s}")
    ticks_per_cycle = _check_period(period_s)
    world = world or emulator_world_config()
    if params is None:
        params = BehaviourParams.for_robot(n_landmarks=world.n_landmarks)
    if params.n_landmarks != world.n_landmarks:
        raise ValueError(f"the behaviour expects {params.n_landmarks} landmarks but the arena has "
                         f"{world.n_landmarks}: pass --n-landmarks {world.n_landmarks}")
    return ticks_per_cycle, world, params


def _state_store(state_dir, robot, swarm, spec, algo, params, save_every_updates, keyed):
    """The robot's learning-state file (its disk as the fault injector models it), or None."""
    if state_dir is None:
        return None
    shape = params.new_q_table().shape if spec.uses_q_table else (1, 1)
    return StateStore(state_path(state_dir, robot.robot_id), shape,
                      layout=learning_layout(algo, params), save_every_updates=save_every_updates,
                      key=keyed, write_bytes=swarm.injector.disks[robot.index].write_bytes)


def _run_cycles(swarm, controllers, result, lag_s, n_cycles, ticks_per_cycle, nas_period_s,
                stop_event, on_cycle, on_sample, truth, delivery) -> None:
    """Every robot's control cycle, then the world's ticks up to the next cycle, NAS sampled
    (and, with a truth log, the true poses after every cycle). Before its cycle a robot has read
    every Q-table datagram sent to it so far (``delivery``, kobot.emulator.loopback), so what it
    hears does not depend on the machine's timing."""
    ids = [r.robot_id for r in swarm.robots]
    next_sample = nas_period_s
    at_once = None
    if getattr(swarm, "elf_pool", None) is not None and len(controllers) > 1:
        at_once = _CyclesAtOnce(controllers, result, lag_s, delivery)
    try:
        _cycles(swarm, controllers, result, lag_s, n_cycles, ticks_per_cycle, nas_period_s,
                stop_event, on_cycle, on_sample, truth, delivery, ids, next_sample, at_once)
    finally:
        if at_once is not None:
            at_once.close()


def _cycles(swarm, controllers, result, lag_s, n_cycles, ticks_per_cycle, nas_period_s,
            stop_event, on_cycle, on_sample, truth, delivery, ids, next_sample, at_once):
    for _ in range(n_cycles):
        if stop_event.is_set():
            result.stopped_early = True
            break
        t = swarm.time_s
        if at_once is not None:
            at_once.cycle(t)
        for i, c in enumerate(controllers if at_once is None else ()):
            if c.robot_id in result.failed_robots:
                continue
            lag_s[i] = 0.0
            delivery.before_cycle(i)
            try:
                c.cycle(t)
            except PersistentBoardFailure as exc:
                # this robot stops (its boards' timeouts stop it if nothing gets through);
                # the swarm goes on
                result.failed_robots[c.robot_id] = str(exc)
                if not c.shutdown(save_attempts=1):
                    result.unsaved_robots.append(c.robot_id)
            delivery.after_cycle(i)
        if on_cycle is not None:
            on_cycle(swarm, controllers)
        for _ in range(ticks_per_cycle):
            swarm.step()
        if truth is not None:
            truth.poses(swarm.time_s, dict(zip(ids, swarm.poses())))
        if swarm.time_s >= next_sample - 1e-9:
            nas = swarm.nas()
            result.nas.append((next_sample, nas))
            if truth is not None:
                truth.nas(next_sample, nas)
            if on_sample is not None:
                on_sample(next_sample, nas)
            next_sample += nas_period_s


class _TurnGate:
    """A robot's Q-table link while the robots' cycles run at once: its first use in a cycle
    (SRLA's exchange, at the end of the cycle) waits for the robot's turn, when every robot
    before it has finished its cycle, and first reads what was sent to it so far
    (``delivery.before_cycle``, with the robot's clock as at the start of its cycle, where
    the robots one after the other read it)."""

    def __init__(self, link, index: int, delivery, lag_s) -> None:
        self._link, self._index, self._delivery, self._lag_s = link, index, delivery, lag_s
        self._turn: threading.Event | None = None
        self.delivered = True

    def arm(self, turn: threading.Event) -> None:
        self._turn, self.delivered = turn, False

    def deliver(self) -> None:
        if self.delivered:
            return
        self._turn.wait()
        i = self._index
        lag, self._lag_s[i] = self._lag_s[i], 0.0
        try:
            self._delivery.before_cycle(i)
        finally:
            self._lag_s[i] = lag
        self.delivered = True

    def poll(self, *args, **kw):
        self.deliver()
        return self._link.poll(*args, **kw)

    def share_with(self, *args, **kw):
        self.deliver()
        return self._link.share_with(*args, **kw)

    def __getattr__(self, name):
        return getattr(self._link, name)


class _CyclesAtOnce:
    """Every robot's control cycle in a thread of its own, for a swarm whose images run in
    worker processes: the robots' bus transactions (most of a cycle's time) go to their
    workers at once. The robots depend on each other within a round only through SRLA's
    Q-tables (robot i reads what robots 0..i-1 sent this round): each robot's link is a
    :class:`_TurnGate`, and a robot's end of cycle (its delivery count, a robot giving up)
    waits for the robot before it, so the run is the one the robots make one after the other."""

    def __init__(self, controllers, result, lag_s, delivery) -> None:
        from concurrent.futures import ThreadPoolExecutor

        self.controllers, self.result, self.lag_s, self.delivery = (controllers, result, lag_s,
                                                                   delivery)
        self.gates = []
        for i, c in enumerate(controllers):
            gate = None
            if delivery.links[i] is not None and c.link is delivery.links[i]:
                gate = _TurnGate(c.link, i, delivery, lag_s)
                c.link = gate
            self.gates.append(gate)
        self.pool = ThreadPoolExecutor(max_workers=len(controllers),
                                       thread_name_prefix="kobot-cycle")

    def close(self) -> None:
        self.pool.shutdown(wait=True)
        for c, gate in zip(self.controllers, self.gates):
            if gate is not None:
                c.link = gate._link

    def cycle(self, t: float) -> None:
        n = len(self.controllers)
        turns = [threading.Event() for _ in range(n + 1)]
        turns[0].set()
        futures = [self.pool.submit(self._one, i, c, t, turns)
                   for i, c in enumerate(self.controllers)]
        errors = [f.exception() for f in futures]  # waits for each
        for exc in errors:
            if exc is not None:
                raise exc

    def _one(self, i: int, c, t: float, turns: list) -> None:
        try:
            if c.robot_id in self.result.failed_robots:
                turns[i].wait()
                return
            gate = self.gates[i]
            self.lag_s[i] = 0.0
            if gate is not None:
                gate.arm(turns[i])
            failure = None
            try:
                c.cycle(t)
            except PersistentBoardFailure as exc:
                failure = exc
            turns[i].wait()
            if gate is not None:
                gate.deliver()  # a cycle that ended before the exchange: read it now
            else:
                self.delivery.before_cycle(i)
            if failure is not None:
                # this robot stops (its boards' timeouts stop it if nothing gets through);
                # the swarm goes on
                self.result.failed_robots[c.robot_id] = str(failure)
                if not c.shutdown(save_attempts=1):
                    self.result.unsaved_robots.append(c.robot_id)
            self.delivery.after_cycle(i)
        finally:
            turns[i + 1].set()


def _shut_down(controllers, result) -> None:
    """Every robot's exit (motors stopped, state saved), whatever happened to the others."""
    for c in controllers:
        if c.robot_id in result.failed_robots:
            continue  # stopped and saved when it gave up
        try:
            if not c.shutdown(save_attempts=1):
                result.unsaved_robots.append(c.robot_id)
        except Exception:
            log.exception("robot %d: shutdown failed", c.robot_id)
            result.unsaved_robots.append(c.robot_id)


def _link_stats(link) -> dict:
    """A robot's link counters: the IR link's (ir_tables_sent, ...) or the UDP link's."""
    if isinstance(link, IrTableLink):
        link.close()        # an exchange still open is counted, and the board's last errors
        return {"udp": {}, **link.ir_summary()}
    return {"udp": link.stats.as_dict() if link is not None else {}}


def _record_stats(result, swarm, controllers) -> None:
    result.robot_stats = [dict(robot_id=c.robot_id, cycles_ok=c.stats.cycles_ok,
                               cycles_failed=c.stats.failed_cycles, **asdict(c.stats),
                               bus={"llc": asdict(c.llc.stats), "rnb": asdict(c.rnb.stats)},
                               **_link_stats(c.link))
                          for c in controllers]
    result.faults_injected = {k: v for k, v in swarm.injector.events.items() if v}
    for kind in swarm.robots[0].bus.faults.injected:
        total = sum(r.bus.faults.injected.get(kind, 0) for r in swarm.robots)
        if total:
            result.faults_injected[kind] = total


__all__ = ["EmulatedCamera", "EmulatedRunResult", "PersistentBoardFailure", "nas_final",
           "run_emulated", "state_path"]
