"""The Pi-side control loop: boards in, behaviour step, command out, ten times a second.

One class, :class:`RobotController`, runs unchanged on a Kobot-T (smbus2 on ``/dev/i2c-1``, or a
serial link) and against the emulator (the emulated boards on a virtual bus). Each cycle:

1. read the LLC telemetry and the RnB telemetry, one CRC-checked transaction each;
2. integrate the odometry from the encoder counts;
3. take the camera's latest landmark sighting (:class:`Camera`: an ArUco detector on a robot,
   the emulated camera against the emulator);
4. fill the observation array of ``docs/design/contracts.md``, draw the behaviour's uniforms from
   the controller's seeded generator and call ``behaviour_step``;
5. turn (v, omega) into track speeds with the calibrated axle and write the LLC command (one
   transaction with its CRC), read it back (a write lost on the bus is written again, and a
   command the board never took fails the cycle with ``verify``). The command goes out every cycle, so it is also the heartbeat: if
   the controller dies, the LLC board stops the tracks after its command timeout;
6. SRLA: while the behaviour waits with a partner, exchange Q-tables over UDP
   (``QTableLink.share_with``);
7. persistence: every Q-table change is counted in the :class:`StateStore`, which saves every
   N updates; a per-cycle JSON line goes to the log when one is given.

Degraded mode: every cycle either succeeds or is counted as failed with its cause
(``LoopStats.failures``: ``link_lost``, ``timeout``, ``io``, ``crc``, ``verify``,
``command_not_taken``, ``board_write_rejected``, ``board_reset``, ``identity``, ``reconfigure``).

- A board that fails after the client's retries costs one cycle: the controller commands a stop
  (best effort), counts and logs the failure, and tries again next cycle. After
  ``max_failed_cycles`` such cycles in a row it stops the robot and raises
  :class:`PersistentBoardFailure` with what to check.
- Each cycle's bus operations share one time budget (``cycle_budget_s``, default 0.25 s): no
  retry starts after it and a serial link's reply timeout is cut to what is left, so a hung link
  costs a bounded time per cycle (budget + one short stop attempt), never retries x timeouts.
- A lost or hung link (``link_lost``, ``timeout``) is not a board failure: the controller tries
  to stop the tracks (the LLC's own command timeout, 0.5 s, stops them anyway when nothing gets
  through), saves, and reopens the transport with exponential back-off (0.2 s doubling to 2 s);
  the boards are tried every cycle meanwhile, so a link that answers again (a frozen peer let
  go) is back at the next cycle. Reopening never blocks the loop: the transport closes the old
  port and opens the new one in the background (``REOPEN_WAIT_S``). When the link has been down for ``link_grace_s`` (default 5 s) it raises :class:`LinkLostFailure`
  (a PersistentBoardFailure: ``kobot run`` exits 3 with the message).
- A board reset (its ``uptime`` went back, its identity changed, or its configuration blocks,
  compared with the setup every ``setup_check_s`` = 2 s, no longer match) stops motion for that cycle;
  the board is re-identified and re-configured (LLC config: gains, limits, command timeout; floor
  calibration; RnB config: ranges, rates, robot ID) from the setup remembered at start
  (:meth:`RobotController.remember_board_setup`), each block written and read back, before
  motion resumes. Until that succeeds every cycle fails with ``reconfigure`` and commands a stop.
- The LLC status is checked every cycle: ``cmd_timeout`` or an ``active_mode`` other than the
  one commanded last cycle means the board did not take our command (``command_not_taken``);
  sticky ``crc_error`` / ``write_rejected`` mean it refused a write (``board_write_rejected``;
  cleared with the next command's ``status_clear``). Either is a failed cycle.
- A failing state save (ENOSPC, EROFS, ...) never ends the loop: it is logged, counted
  (``save_failures``), and retried every ``save_retry_s`` with the learning kept in memory.

Timing is the caller's: :meth:`RobotController.run` paces cycles with ``time.monotonic`` on a
robot; :mod:`kobot.emulator.emulated_run` calls :meth:`RobotController.cycle` in virtual time.
"""

from __future__ import annotations

import errno
import json
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import IO

import numpy as np

from kobot.controller.behaviours import layout as behaviour_layout
from kobot.controller.behaviours.algorithms import algorithm
from kobot.controller.behaviours.dispatch import algo_code, behaviour_step, uses_q_table
from kobot.controller.behaviours.layout import (
    CMD_OMEGA_RAD_S,
    CMD_PARTNER_ID,
    CMD_SHARE,
    CMD_SIZE,
    CMD_V_M_S,
    CMD_WAITING,
    MODE_GOTO,
    MODE_TURN,
    MODE_WAIT,
    MODE_WALK,
    N_RNB_SECTORS,
    NO_LANDMARK,
    NO_ROBOT,
    OBS_DT_S,
    OBS_FLOOR,
    OBS_LM_BEARING_RAD,
    OBS_LM_DIST_M,
    OBS_LM_INDEX,
    OBS_LM_NORMAL_RAD,
    OBS_ODO_THETA_RAD,
    OBS_ODO_X_M,
    OBS_ODO_Y_M,
    OBS_RNB_CLASS,
    OBS_RNB_ID,
    OBS_RNB_RANGE_M,
    OBS_SIZE,
    OBS_T_S,
    RAND_PER_STEP,
    RNB_CLASS_NONE,
    RNB_CLASS_OBSTACLE,
    RNB_CLASS_ROBOT,
    STATE_LM_CHANGES,
    STATE_MODE,
    STATE_N_UPDATES,
    STATE_N_WAITS,
)
from kobot.controller.behaviours.params import BehaviourParams
from kobot.controller.behaviours.state import new_state
from kobot.controller.camera import Camera, NoCamera, Sighting
from kobot.controller.geometry import tracks_from_unicycle
from kobot.controller.odometry import Odometry, count_delta
from kobot.controller.persistence import LearningState, StateStore
from kobot.controller.ratelimit import drain_while_waiting
from kobot.controller.runlog import RunStamp
from kobot.protocol.client import (
    BoardCommunicationError,
    BoardIdentityError,
    LlcClient,
    RnbClient,
    rnb_range_m,
)
from kobot.protocol.generated import llc_map, rnb_map

log = logging.getLogger(__name__)

MODE_NAMES = {MODE_WALK: "walk", MODE_WAIT: "wait", MODE_TURN: "turn", MODE_GOTO: "goto"}
DEFAULT_PERIOD_S = 0.1
DEFAULT_MAX_FAILED_CYCLES = 30  # 3 s at 10 Hz: far beyond a glitch, well before a wall is hit
#: how long a wait's Q-table exchange keeps going: both robots must have heard each other
#: once, and a lost datagram costs one cycle, so a second of retries is ample
DEFAULT_SHARE_WINDOW_S = 2.0
#: all bus operations of one cycle together: a healthy cycle takes ~13 ms of bus time at
#: 100 kbit/s, a retried one a few tens; a hung link is given up after this
DEFAULT_CYCLE_BUDGET_S = 0.25
#: one attempt to command a stop after a failed cycle
STOP_BUDGET_S = 0.1
#: how long a lost link may stay lost before the run ends (exit 3)
DEFAULT_LINK_GRACE_S = 5.0
RECONNECT_FIRST_S = 0.2
RECONNECT_MAX_S = 2.0
#: how often a failed save is tried again
DEFAULT_SAVE_RETRY_S = 1.0
#: how often the boards' identity blocks are read to catch a swapped or re-flashed board
DEFAULT_IDENTITY_CHECK_S = 5.0
#: how often the boards' configuration blocks are compared with the remembered setup: catches
#: a reset that the uptime cannot show (a second reset right after the first one was seen)
DEFAULT_SETUP_CHECK_S = 2.0
#: causes that mean the link, not a board, is in trouble (governed by link_grace_s)
LINK_CAUSES = frozenset({"link_lost", "timeout"})
FAILURE_CAUSES = ("link_lost", "timeout", "io", "crc", "verify", "command_not_taken",
                  "board_write_rejected", "board_reset", "identity", "reconfigure")

# status masks, made once (an enum Flag's | costs more than the rest of a status check)
_LLC_REFUSED = int(llc_map.Status.CRC_ERROR | llc_map.Status.WRITE_REJECTED)
_LLC_CMD_TIMEOUT = int(llc_map.Status.CMD_TIMEOUT)
_RNB_REFUSED = int(rnb_map.Status.CRC_ERROR | rnb_map.Status.WRITE_REJECTED)
# The class codes of the RnB map and the behaviours' observation layout are separate namespaces;
# NO_DATA (a dead ranging sensor) is nothing seen, for the behaviours.
_RNB_CLASS = {int(rnb_map.SectorClass.NONE): RNB_CLASS_NONE,
              int(rnb_map.SectorClass.OBSTACLE): RNB_CLASS_OBSTACLE,
              int(rnb_map.SectorClass.ROBOT): RNB_CLASS_ROBOT,
              int(rnb_map.SectorClass.NO_DATA): RNB_CLASS_NONE}
from kobot.protocol.generated.robot import RNB_NO_ROBOT_ID as _RNB_NO_ID  # robot_id_seen: no robot


def _setpoint_limit_m_s() -> float:
    """The largest track speed the LLC command register holds (from the generated map)."""
    spec = next(f for f in llc_map.Command.FIELDS if f.attr == "wheel_speed_setpoint_m_s")
    return min(abs(spec.min), abs(spec.max)) * spec.scale


TRACK_SPEED_LIMIT_M_S = _setpoint_limit_m_s()


class PersistentBoardFailure(RuntimeError):
    """A board kept failing for too many cycles in a row; the robot has been told to stop."""


class LinkLostFailure(PersistentBoardFailure):
    """The link to the boards stayed lost for longer than the grace time."""


# ------------------------------------------------------------------------------------ results
@dataclass
class CycleRecord:
    """What one cycle saw and decided (also the per-cycle log line)."""

    t_s: float
    ok: bool
    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0
    floor: float = math.nan
    robots_seen: tuple[int, ...] = ()
    obstacle_sectors: tuple[int, ...] = ()
    landmark: int = NO_LANDMARK
    mode: str = ""
    v_m_s: float = 0.0
    omega_rad_s: float = 0.0
    waiting: bool = False
    partner: int = NO_ROBOT
    q_updates: int = 0
    merged_entries: int = 0
    error: str = ""

    def as_json(self, stamp: dict | None = None) -> str:
        """The log line; ``stamp``: the run's fields (kobot.controller.runlog), after t_s."""
        d = {"t_s": round(self.t_s, 4), "ok": self.ok, **(stamp or {})}
        if self.ok:
            d.update(odometry={"x_m": round(self.x_m, 4), "y_m": round(self.y_m, 4),
                               "theta_rad": round(self.theta_rad, 4)},
                     floor=round(self.floor, 2),
                     sectors={"robots": list(self.robots_seen),
                              "obstacles": list(self.obstacle_sectors)},
                     landmark=self.landmark, state=self.mode, v_m_s=round(self.v_m_s, 4),
                     omega_rad_s=round(self.omega_rad_s, 4), waiting=self.waiting,
                     partner=self.partner, q_updates=self.q_updates,
                     merged_entries=self.merged_entries)
        else:
            d["error"] = self.error
        return json.dumps(d)


def _causes() -> dict[str, int]:
    return dict.fromkeys(FAILURE_CAUSES, 0)


@dataclass
class LoopStats:
    cycles: int = 0
    failed_cycles: int = 0
    consecutive_failures: int = 0
    q_updates: int = 0
    shares: int = 0
    merged_entries: int = 0
    saves: int = 0
    overruns: int = 0  # cycles that took longer than the period (real-time pacing only)
    failures: dict[str, int] = field(default_factory=_causes)  # failed cycles by cause
    save_failures: int = 0
    board_resets: dict[str, int] = field(default_factory=lambda: {"llc": 0, "rnb": 0})
    reconfigurations: dict[str, int] = field(default_factory=lambda: {"llc": 0, "rnb": 0})
    reconnects: int = 0
    reconnect_attempts: int = 0
    link_losses: int = 0      # times the link went down (each followed by reconnect attempts)
    save_recoveries: int = 0  # times a failing save later succeeded
    log_failures: int = 0     # cycle-log lines that could not be written
    status_clears: int = 0

    @property
    def cycles_ok(self) -> int:
        return self.cycles - self.failed_cycles

    def summary(self) -> dict:
        """What `kobot run --json` reports for one robot."""
        return {"cycles": self.cycles, "cycles_ok": self.cycles_ok,
                "cycles_failed": self.failed_cycles,
                "failures": {k: v for k, v in self.failures.items() if v},
                "q_updates": self.q_updates, "saves": self.saves,
                "save_failures": self.save_failures, "board_resets": dict(self.board_resets),
                "reconfigurations": dict(self.reconfigurations), "reconnects": self.reconnects,
                "overruns": self.overruns}


# ------------------------------------------------------------------------------------ loop
def _check_timing(max_failed_cycles: int, period_s: float, **durations_s) -> None:
    """The loop's limits and periods are usable: at least one failed cycle, finite periods > 0."""
    if max_failed_cycles < 1:
        raise ValueError("max_failed_cycles must be at least 1")
    if not period_s > 0:
        raise ValueError("the control period must be > 0 s")
    for name, value in durations_s.items():
        if not (isinstance(value, (int, float)) and 0 < value < math.inf):
            raise ValueError(f"{name} must be a finite number of seconds > 0, got {value!r}")


def learning_layout(algo: str, params: BehaviourParams) -> str:
    """What a saved table's axes mean: a table learnt with another action set is refused."""
    spec = algorithm(algo)
    if spec.memory_layout:
        return spec.memory_layout
    lengths = ",".join(f"{v:g}" for v in params.action_lengths_m)
    angles = ",".join(f"{math.degrees(v):g}" for v in params.action_angles_rad)
    return (f"{algo} {params.n_states} states ({params.n_landmarks} landmarks + none) x "
            f"{params.n_actions} actions (lengths_m {lengths} x angles_deg {angles})")


class RobotController:
    """One robot's controller; see the module docstring for the cycle."""

    def __init__(self, llc: LlcClient, rnb: RnbClient, *, algo: str, robot_id: int,
                 params: BehaviourParams, seed: int = 0, camera: Camera | None = None,
                 landmark_ids: Sequence[int] | None = None, odometry: Odometry | None = None,
                 link=None, store: StateStore | None = None, log_file: IO[str] | None = None,
                 period_s: float = DEFAULT_PERIOD_S,
                 max_failed_cycles: int = DEFAULT_MAX_FAILED_CYCLES,
                 share_window_s: float = DEFAULT_SHARE_WINDOW_S,
                 cycle_budget_s: float = DEFAULT_CYCLE_BUDGET_S,
                 link_grace_s: float = DEFAULT_LINK_GRACE_S,
                 save_retry_s: float = DEFAULT_SAVE_RETRY_S,
                 identity_check_s: float = DEFAULT_IDENTITY_CHECK_S,
                 setup_check_s: float = DEFAULT_SETUP_CHECK_S,
                 reconnect: Callable[[], None] | None = None,
                 stamp: RunStamp | None = None) -> None:
        self.algo = algo.strip().lower()
        self.code = algo_code(self.algo)
        #: the registry's memory hook: (counter key, STATE_* index, type) of what it keeps
        self._memory_fields = tuple((key, getattr(behaviour_layout, field), kind)
                                    for key, field, kind in algorithm(self.algo).memory)
        _check_timing(max_failed_cycles, period_s, cycle_budget_s=cycle_budget_s,
                      link_grace_s=link_grace_s, save_retry_s=save_retry_s,
                      identity_check_s=identity_check_s, setup_check_s=setup_check_s)
        self.llc, self.rnb = llc, rnb
        self.robot_id = int(robot_id)
        self.params = params
        self.params_record = params.to_record()
        self.camera = camera or NoCamera()
        ids = tuple(range(params.n_landmarks)) if landmark_ids is None else tuple(landmark_ids)
        if len(ids) != params.n_landmarks or len(set(ids)) != len(ids):
            raise ValueError(f"landmark_ids must list {params.n_landmarks} distinct ArUco IDs "
                             f"(one per landmark), got {list(ids)}")
        self.landmark_index = {int(a): i for i, a in enumerate(ids)}
        self.odometry = odometry or Odometry()
        self.link = link
        if algorithm(self.code).shares and link is None:
            raise ValueError(f"{algorithm(self.code).label} shares Q-tables: give the controller a QTableLink")
        self.store = store
        self.log_file = log_file
        # what every log line carries to be lined up with a capture (kobot.controller.runlog);
        # its monotonic clock is the one cycle(t_s) is called with
        self.stamp = stamp or RunStamp()
        self._cycle_t_s: float | None = None
        self.period_s = period_s
        self.max_failed_cycles = max_failed_cycles
        self.share_window_s = share_window_s
        self.cycle_budget_s = float(cycle_budget_s)
        self.link_grace_s = float(link_grace_s)
        self.save_retry_s = float(save_retry_s)
        self.identity_check_s = float(identity_check_s)
        self.setup_check_s = float(setup_check_s)
        self._reconnect_fn = reconnect
        # Seeded per robot so that robots started with the same --seed still draw differently.
        self.rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, self.robot_id])))
        self.state = new_state()
        self.q = params.new_q_table() if uses_q_table(self.code) else np.full((1, 1), np.nan)
        self.obs = np.zeros(OBS_SIZE)
        self.cmd = np.zeros(CMD_SIZE)
        self.stats = LoopStats()
        self._last_counts: tuple[int, int] | None = None
        self._last_uptime_s: float | None = None
        self._last_rnb_uptime_s: float | None = None
        self._t0_s: float | None = None
        self._last_t_s: float | None = None
        self._share_partner = NO_ROBOT
        self._share_until_s = -math.inf
        self._started = False
        self._reset_degraded_mode()

    def _reset_degraded_mode(self) -> None:
        """The degraded mode's bookkeeping, as at construction: no failures, no link down."""
        self._board_failures_in_a_row = 0
        self._link_down_since_s: float | None = None
        self._next_reconnect_s = -math.inf
        self._reconnect_wait_s = RECONNECT_FIRST_S
        self._needs_reconfigure: set[str] = set()
        self._setup: dict[str, object] = {}
        self._commanded_mode: int | None = None  # mode of the last command the board ACKed
        self._status_clear = 0
        self._save_pending = False
        self._next_save_retry_s = -math.inf
        self._next_identity_check_s = -math.inf
        self._next_setup_check_s = -math.inf

    # -------------------------------------------------------------------- start / stop
    def start(self, identify: bool = True) -> None:
        """Check the boards, restore what was learnt, remember the boards' setup."""
        if identify:
            self.llc.identify()
            self.rnb.identify()
        if self.store is not None:
            self._restore(self.store.load())
        self.remember_board_setup()
        self._started = True
        self.log_event("segment_start", robot_id=self.robot_id, algo=self.algo,
                       version=self.stamp.version)

    def log_event(self, event: str, **fields) -> None:
        """One stamped event line in the cycle log (a segment's start, a parameter change)."""
        if self.log_file is None:
            return
        self._write_line(self.stamp.event(event, **fields))

    def remember_board_setup(self) -> None:
        """Read the boards' configuration blocks as what a reset board gets back.

        Called by :meth:`start`; call it again after changing a board's configuration (``kobot
        run`` does after restoring the floor calibration from its file)."""
        self._setup = {"llc_config": self.llc.read_block(llc_map.Config),
                       "llc_floor": self.llc.read_block(llc_map.FloorCalibration),
                       "rnb_config": self.rnb.read_block(rnb_map.Config)}

    def _restore(self, saved: LearningState) -> None:
        c = saved.counters
        if uses_q_table(self.code):
            self.q[...] = saved.q
        elif self._memory_fields and self._memory_fields[0][0] in c:
            for key, index, _kind in self._memory_fields:
                self.state[index] = float(c.get(key, 0.0))
        if uses_q_table(self.code):
            self.state[STATE_N_UPDATES] = float(c.get("updates", 0))
        self.state[STATE_LM_CHANGES] = float(c.get("landmark_changes", 0))
        self.state[STATE_N_WAITS] = float(c.get("waits", 0))
        self.stats.q_updates = int(c.get("updates", 0))
        if c:
            log.info("robot %d: restored %s updates from %s", self.robot_id, c.get("updates", 0),
                     self.store.path)

    def learning_state(self) -> LearningState:
        # a memory's changes (LBA's) count as updates too (the behaviour counts Q updates only)
        counters = {"updates": self.stats.q_updates,
                    "landmark_changes": int(self.state[STATE_LM_CHANGES]),
                    "waits": int(self.state[STATE_N_WAITS]),
                    "merged_entries": self.stats.merged_entries}
        counters.update({key: kind(self.state[index]) for key, index, kind in self._memory_fields})
        return LearningState(q=self.q.copy(), counters=counters)

    def save(self) -> bool:
        """Write the learning state now; False (logged, counted, retried later) when it fails."""
        if self.store is None:
            return True
        try:
            self.store.save(self.learning_state())
        except OSError as exc:
            self._save_failed(exc)
            return False
        self.stats.saves = self.store.saves
        if self._save_pending:
            self.stats.save_recoveries += 1
            log.warning("robot %d: learning state saved to %s again", self.robot_id,
                        self.store.path)
        self._save_pending = False
        return True

    def _save_failed(self, exc: OSError) -> None:
        self.stats.save_failures += 1
        if not self._save_pending or self.stats.save_failures % 50 == 0:
            log.error("robot %d: cannot save the learning state to %s (%s); the learning is kept "
                      "in memory and the save retried every %g s (%d failures so far)",
                      self.robot_id, self.store.path, exc.strerror or exc, self.save_retry_s,
                      self.stats.save_failures)
        self._save_pending = True
        self._next_save_retry_s = (self._last_t_s if self._last_t_s is not None else 0.0) \
            + self.save_retry_s

    @property
    def save_pending(self) -> bool:
        """True while learning exists only in memory because the last save failed."""
        return self._save_pending

    def stop_motors(self) -> bool:
        """Command the tracks off (best effort, one short attempt: True when the board took it)."""
        self.llc.set_deadline(self.llc.clock() + STOP_BUDGET_S)
        retries, self.llc.retries = self.llc.retries, 1
        try:
            self.llc.stop(verify=True)
            self._commanded_mode = int(llc_map.ControlMode.OFF)
            return True
        except BoardCommunicationError as exc:
            log.error("robot %d: could not command a stop: %s", self.robot_id, exc)
            return False
        finally:
            self.llc.retries = retries
            self.llc.set_deadline(None)

    def shutdown(self, save_attempts: int = 3, retry_wait_s: float = 0.2,
                 sleep: Callable[[float], None] = time.sleep) -> bool:
        """Stop the motors and save the learning state (SIGINT/SIGTERM, end of run).

        Never raises on a board or disk problem; a failing save is tried ``save_attempts``
        times. Returns False when the learning state could not be written (it is lost)."""
        self.stop_motors()
        for attempt in range(max(1, save_attempts)):
            if attempt:
                sleep(retry_wait_s)
            if self.save():
                return True
        log.error("robot %d: the learning state could NOT be saved to %s at exit: %d updates are "
                  "lost. Free space on that disk or set files.state to a writable place.",
                  self.robot_id, self.store.path, self.stats.q_updates)
        return False

    # -------------------------------------------------------------------- one cycle
    def cycle(self, t_s: float) -> CycleRecord:
        """One control cycle at time ``t_s`` (monotonic on a robot, virtual in the emulator).

        Never raises on a board, link or disk problem except :class:`PersistentBoardFailure`
        (too many failed cycles in a row, or the link lost for longer than ``link_grace_s``)."""
        if not self._started:
            raise RuntimeError("call start() before cycle()")
        if self._t0_s is None:
            self._t0_s = t_s
        dt_s = self.period_s if self._last_t_s is None else max(t_s - self._last_t_s, 1e-6)
        self._last_t_s = t_s
        self.stats.cycles += 1
        if self._save_pending and t_s >= self._next_save_retry_s:
            self.save()
        self._cycle_t_s = t_s
        deadline = self.llc.clock() + self.cycle_budget_s
        for client in (self.llc, self.rnb):
            client.set_deadline(deadline)
        try:
            return self._cycle(t_s, dt_s)
        except BoardIdentityError as exc:
            return self._failed_cycle(t_s, "identity", exc)
        except BoardCommunicationError as exc:
            return self._failed_cycle(t_s, exc.cause if exc.cause in FAILURE_CAUSES else "io", exc)
        finally:
            for client in (self.llc, self.rnb):
                client.set_deadline(None)

    def _cycle(self, t_s: float, dt_s: float) -> CycleRecord:
        if self._link_down_since_s is not None:
            # reopen when the back-off allows; either way the boards are tried (within the
            # cycle's budget): a link that answers again (a peer that was frozen) is back at
            # once, and a closed one fails at once
            self._try_reconnect(t_s)
        tel = self.llc.read_telemetry()
        rnb = self.rnb.read_telemetry()
        self._link_up()
        self._detect_resets(tel, rnb)
        if t_s >= self._next_identity_check_s:
            self._check_identity(t_s)
        if t_s >= self._next_setup_check_s and not self._needs_reconfigure:
            self._check_setup(t_s)
        if self._needs_reconfigure:
            boards = ", ".join(sorted(self._needs_reconfigure))
            try:
                self._reconfigure()
            except BoardCommunicationError as exc:  # motion stays off; tried again next cycle
                cause = exc.cause if exc.cause in LINK_CAUSES else "reconfigure"
                return self._failed_cycle(t_s, cause, exc)
            return self._failed_cycle(t_s, "board_reset", None,
                                      f"{boards} board reset: re-identified and re-configured; "
                                      "motion resumes next cycle")
        not_taken = self._check_status(tel) or self._check_rnb_status(rnb)
        self._update_odometry(tel, dt_s)
        obs = self._observe(tel, rnb, t_s, dt_s)
        odo = self.odometry
        updates_before = self.state[STATE_N_UPDATES]
        memory_before = self._memory()
        rand = self.rng.random(RAND_PER_STEP)
        cmd = self.cmd
        behaviour_step(self.code, self.state, self.q, self.params_record, obs, rand, cmd)
        new_updates = int(self.state[STATE_N_UPDATES] - updates_before)
        if memory_before != self._memory():
            new_updates += 1  # LBA learnt where the cue is: as precious as a Q-table update
        self._note_learning(new_updates, 0)  # counted even if the command below fails
        v, omega = float(cmd[CMD_V_M_S]), float(cmd[CMD_OMEGA_RAD_S])
        left, right = self.track_speeds(v, omega)
        clear, self._status_clear = self._status_clear, 0
        try:
            # read back: a write the board did not take (lost on the bus) is written again
            self.llc.set_wheel_speeds(left, right, status_clear=clear, verify=True)
        except BoardCommunicationError as exc:
            self._status_clear |= clear  # not applied: ask again next time
            if exc.cause == "verify":  # it answered, but never held our command
                exc.cause = "command_not_taken"
            raise
        if clear:
            self.stats.status_clears += 1
        self._commanded_mode = int(llc_map.ControlMode.VELOCITY)
        merged = self._share(t_s)
        if merged:
            self._note_learning(0, merged)
        if not_taken is not None:
            # The board's status says the previous command did not take effect (or a write was
            # refused): this cycle's command went out, but the cycle is not counted as working.
            return self._failed_cycle(t_s, not_taken[0], None, not_taken[1], stop=False)
        self.stats.consecutive_failures = 0
        self._board_failures_in_a_row = 0
        rec = CycleRecord(t_s=obs[OBS_T_S], ok=True, x_m=odo.x_m, y_m=odo.y_m,
                          theta_rad=odo.theta_rad, floor=float(obs[OBS_FLOOR]),
                          landmark=int(obs[OBS_LM_INDEX]),
                          mode=MODE_NAMES.get(int(self.state[STATE_MODE]), "?"), v_m_s=v,
                          omega_rad_s=omega, waiting=bool(cmd[CMD_WAITING]),
                          partner=int(cmd[CMD_PARTNER_ID]), q_updates=self.stats.q_updates,
                          merged_entries=merged)
        if self.log_file is not None:
            rec.robots_seen = tuple(int(obs[OBS_RNB_ID + k]) for k in range(N_RNB_SECTORS)
                                    if obs[OBS_RNB_CLASS + k] == RNB_CLASS_ROBOT)
            rec.obstacle_sectors = tuple(k for k in range(N_RNB_SECTORS)
                                         if obs[OBS_RNB_CLASS + k] == RNB_CLASS_OBSTACLE)
            self._log(rec)
        return rec

    def _observe(self, tel, rnb, t_s: float, dt_s: float) -> np.ndarray:
        """The behaviour's observation of this cycle: time, floor, odometry, RnB, camera."""
        obs = self.obs
        obs[OBS_T_S] = t_s - self._t0_s
        obs[OBS_DT_S] = dt_s
        floor = tel.floor_intensity
        obs[OBS_FLOOR] = (floor[0] + floor[1] + floor[2] + floor[3]) * 0.25
        odo = self.odometry
        obs[OBS_ODO_X_M] = odo.x_m
        obs[OBS_ODO_Y_M] = odo.y_m
        obs[OBS_ODO_THETA_RAD] = odo.theta_rad
        self._fill_rnb(rnb)
        self._fill_landmark(self.camera.look())
        return obs

    # -------------------------------------------------------------------- board health
    def _detect_resets(self, tel, rnb) -> None:
        """A board whose uptime went back has restarted: its registers hold reset values."""
        llc_up, rnb_up = float(tel.uptime_s), float(rnb.uptime_s)
        if self._last_rnb_uptime_s is not None and rnb_up < self._last_rnb_uptime_s:
            self._board_reset("rnb", f"uptime went back from {self._last_rnb_uptime_s:.3f} s "
                                     f"to {rnb_up:.3f} s")
        self._last_rnb_uptime_s = rnb_up
        if self._last_uptime_s is not None and llc_up < self._last_uptime_s:
            self._board_reset("llc", f"uptime went back from {self._last_uptime_s:.3f} s to "
                                     f"{llc_up:.3f} s")
            self._last_counts = None
        self._last_uptime_s = llc_up

    def _board_reset(self, board: str, why: str) -> None:
        self.stats.board_resets[board] += 1
        self._needs_reconfigure.add(board)
        log.warning("robot %d: the %s board reset (%s): re-identifying and re-configuring it "
                    "before the robot moves again", self.robot_id, board.upper(), why)

    def _check_identity(self, t_s: float) -> None:
        """Read both identity blocks now and then: a board swapped or re-flashed under a running
        controller (another magic, protocol or layout) is refused until it is the right one."""
        self._next_identity_check_s = t_s + self.identity_check_s
        for name, client in (("llc", self.llc), ("rnb", self.rnb)):
            try:
                client.identify()
            except BoardIdentityError:
                self._needs_reconfigure.add(name)  # once it is right again, it gets its setup
                self._next_identity_check_s = t_s  # look again next cycle
                raise

    def _check_setup(self, t_s: float) -> None:
        """Compare the boards' configuration blocks with the remembered setup now and then."""
        self._next_setup_check_s = t_s + self.setup_check_s
        if not self._setup:
            return
        if (self.llc.read_block(llc_map.Config) != self._setup["llc_config"]
                or self.llc.read_block(llc_map.FloorCalibration) != self._setup["llc_floor"]):
            self._board_reset("llc", "its configuration no longer matches the setup")
            self._last_counts = None
        if self.rnb.read_block(rnb_map.Config) != self._setup["rnb_config"]:
            self._board_reset("rnb", "its configuration no longer matches the setup")

    def _reconfigure(self) -> None:
        """Re-identify and write the remembered setup back, each block read back and compared."""
        for board in sorted(self._needs_reconfigure):
            client = self.llc if board == "llc" else self.rnb
            client.identify()
            if board == "llc":
                for key in ("llc_config", "llc_floor"):
                    if key in self._setup:
                        self.llc.write_block(self._setup[key], verify=True)
                # the reset's sticky reasons (watchdog, brown-out) are known now: clear them
                self._status_clear |= int(llc_map.Status.WATCHDOG_RESET | llc_map.Status.BROWN_OUT)
                self._last_counts = None  # encoders count from 0 again
                self._commanded_mode = None
            elif "rnb_config" in self._setup:
                self.rnb.write_block(self._setup["rnb_config"], verify=True)
            self._needs_reconfigure.discard(board)
            self.stats.reconfigurations[board] += 1
            log.info("robot %d: %s board re-configured", self.robot_id, board.upper())

    def _check_status(self, tel) -> tuple[str, str] | None:
        """Did the LLC take our last command? (cause, message) when it did not."""
        status = int(tel.status)
        S = llc_map.Status
        refused = status & _LLC_REFUSED
        if refused:
            self._status_clear |= refused
            what = " and ".join(n for n, b in (("crc_error", S.CRC_ERROR),
                                               ("write_rejected", S.WRITE_REJECTED)) if status & b)
            return "board_write_rejected", f"the LLC board refused a write ({what})"
        if self._commanded_mode is None:
            return None
        if status & _LLC_CMD_TIMEOUT:
            return ("command_not_taken", ("the LLC board reports cmd_timeout: our commands are "
                                          "not reaching it (dropped writes?)"))
        if int(tel.active_mode) != self._commanded_mode:
            return ("command_not_taken", (f"the LLC board runs mode {int(tel.active_mode)}, "
                                          f"we commanded {self._commanded_mode}"))
        return None

    def _check_rnb_status(self, rnb) -> tuple[str, str] | None:
        """The RnB board's sticky refusals (the controller writes it only to configure it; its
        ``cmd_timeout`` is expected, it keeps ranging). Cleared with an RnB command."""
        refused = int(rnb.status) & _RNB_REFUSED
        if not refused:
            return None
        try:
            self.rnb.send_command(replace(self.rnb.command, status_clear=refused))
            self.stats.status_clears += 1
        except BoardCommunicationError:
            pass  # seen again next cycle
        finally:
            self.rnb.command = replace(self.rnb.command, status_clear=0)
        return "board_write_rejected", "the RnB board refused a write (crc_error/write_rejected)"

    # -------------------------------------------------------------------- link loss
    def _link_up(self) -> None:
        if self._link_down_since_s is not None:
            log.warning("robot %d: the link is back", self.robot_id)
        self._link_down_since_s = None
        self._reconnect_wait_s = RECONNECT_FIRST_S

    def _try_reconnect(self, t_s: float) -> bool:
        """Reopen the transport when the back-off allows; True when it is open again."""
        if t_s < self._next_reconnect_s:
            return False
        self._next_reconnect_s = t_s + self._reconnect_wait_s
        self._reconnect_wait_s = min(2 * self._reconnect_wait_s, RECONNECT_MAX_S)
        reopen = self._reconnect_fn or getattr(self.llc.transport, "reopen", None)
        if reopen is None:
            return True  # nothing to reopen: just try the boards again
        self.stats.reconnect_attempts += 1
        try:
            reopen()
        except OSError as exc:
            if exc.errno != errno.EINPROGRESS:
                log.info("robot %d: reconnect failed (%s); next try in %.1f s", self.robot_id,
                         exc, self._next_reconnect_s - t_s)
                return False
            # still opening in the background (a peer slow to accept): look again next cycle,
            # the back-off stays where it was
            self._next_reconnect_s = t_s
            self._reconnect_wait_s = max(self._reconnect_wait_s / 2, RECONNECT_FIRST_S)
            return False
        except Exception as exc:  # noqa: BLE001 - pyserial/OS errors while the port is absent
            log.info("robot %d: reconnect failed (%s); next try in %.1f s", self.robot_id,
                     exc, self._next_reconnect_s - t_s)
            return False
        self.stats.reconnects += 1
        log.warning("robot %d: link reopened", self.robot_id)
        return True

    # -------------------------------------------------------------------- learning
    def _memory(self) -> tuple[float, ...] | None:
        """What the algorithm keeps besides a Q-table now (the registry's memory hook)."""
        if not self._memory_fields:
            return None
        return tuple(self.state[index] for _key, index, _kind in self._memory_fields)

    def track_speeds(self, v_m_s: float, omega_rad_s: float) -> tuple[float, float]:
        """(left, right) track speeds for a unicycle command, within the register's range.

        The difference of the track speeds is omega times the calibrated rotation divisor (the
        effective axle), the inverse of what the odometry integrates. A command beyond the
        register's range is scaled down as a whole so the robot keeps the commanded curvature.
        """
        return tracks_from_unicycle(v_m_s, omega_rad_s,
                                    self.odometry.calibration.rotation_divisor_m,
                                    TRACK_SPEED_LIMIT_M_S)

    def _update_odometry(self, tel, dt_s: float) -> None:
        counts = (int(tel.encoder_counts[0]), int(tel.encoder_counts[1]))
        if self._last_counts is not None:
            self.odometry.step_counts(count_delta(counts[0], self._last_counts[0]),
                                      count_delta(counts[1], self._last_counts[1]), dt_s)
        # else: the first reading, or the LLC board restarted and its encoders count from 0
        # again: the motion during the reset is lost, but a jump back to 0 must not be
        # integrated as a huge move; the new counts are the reference.
        self._last_counts = counts

    def _fill_rnb(self, tel) -> None:
        obs = self.obs
        classes, ranges, ids = tel.sector_class, tel.range_m, tel.robot_id_seen
        for k in range(N_RNB_SECTORS):
            cls = _RNB_CLASS.get(int(classes[k]), RNB_CLASS_NONE)
            obs[OBS_RNB_CLASS + k] = cls
            # a robot heard beyond ranging reach has no range (register 0): far, never touching
            obs[OBS_RNB_RANGE_M + k] = rnb_range_m(ranges[k]) if cls != RNB_CLASS_NONE else math.inf
            rid = int(ids[k])
            obs[OBS_RNB_ID + k] = rid if cls == RNB_CLASS_ROBOT and rid != _RNB_NO_ID else NO_ROBOT

    def _fill_landmark(self, sighting: Sighting | None) -> None:
        obs = self.obs
        index = NO_LANDMARK if sighting is None else self.landmark_index.get(int(sighting.aruco_id),
                                                                             NO_LANDMARK)
        obs[OBS_LM_INDEX] = index
        if index == NO_LANDMARK:
            obs[OBS_LM_DIST_M] = math.inf
            obs[OBS_LM_BEARING_RAD] = 0.0
            obs[OBS_LM_NORMAL_RAD] = 0.0
        else:
            obs[OBS_LM_DIST_M] = sighting.distance_m
            obs[OBS_LM_BEARING_RAD] = sighting.bearing_rad
            obs[OBS_LM_NORMAL_RAD] = sighting.normal_bearing_rad

    def _share(self, t_s: float) -> int:
        """SRLA's Q-table exchange; the rest of the time, keep the socket drained."""
        if self.link is None:
            return 0
        cmd = self.cmd
        partner = int(cmd[CMD_PARTNER_ID])
        if cmd[CMD_SHARE] and partner != NO_ROBOT:
            self._share_partner = partner
            self._share_until_s = t_s + self.share_window_s
            self.stats.shares += 1
        if (self._share_partner != NO_ROBOT and cmd[CMD_WAITING] and partner == self._share_partner
                and t_s <= self._share_until_s):
            return self.link.share_with(self.q, self._share_partner)
        self._share_partner = NO_ROBOT
        self.link.poll()
        return 0

    def _note_learning(self, new_updates: int, merged: int) -> None:
        if merged:
            self.stats.merged_entries += merged
        if new_updates:
            self.stats.q_updates += new_updates
        changes = new_updates + (1 if merged else 0)
        if changes and self.store is not None:
            try:
                if self.store.note_update(self.learning_state(), changes):
                    self.stats.saves = self.store.saves
                    if self._save_pending:
                        self.stats.save_recoveries += 1
                    self._save_pending = False
            except OSError as exc:
                self._save_failed(exc)

    def _failed_cycle(self, t_s: float, cause: str, exc: Exception | None,
                      message: str = "", stop: bool = True) -> CycleRecord:
        self.stats.failed_cycles += 1
        self.stats.consecutive_failures += 1
        self.stats.failures[cause] = self.stats.failures.get(cause, 0) + 1
        text = message or str(exc)
        link_trouble = cause in LINK_CAUSES
        if not link_trouble:
            self._board_failures_in_a_row += 1
        if self.stats.consecutive_failures <= 3 or self.stats.consecutive_failures % 10 == 0:
            log.error("robot %d: cycle failed [%s] (%d in a row): %s", self.robot_id, cause,
                      self.stats.consecutive_failures, text)
        if stop:
            self.stop_motors()
        if link_trouble and self._link_down_since_s is None:  # the link just went down
            self._link_down_since_s = t_s
            self.stats.link_losses += 1
            self._next_reconnect_s = t_s  # a timed-out link is reopened at the next cycle
            if self._save_pending or (self.store is not None and self.store.updates_since_save):
                self.save()  # what was learnt is on disk before anything else goes wrong
        rec = CycleRecord(t_s=t_s - (self._t0_s or t_s), ok=False, error=f"[{cause}] {text}")
        if self.log_file is not None:
            self._log(rec)
        if link_trouble and t_s - self._link_down_since_s >= self.link_grace_s:
            raise LinkLostFailure(
                f"robot {self.robot_id}: the link to the boards has been lost for "
                f"{t_s - self._link_down_since_s:.1f} s (grace {self.link_grace_s:g} s; last "
                f"error: {text}). The LLC board's command timeout has stopped the tracks. Check "
                "the serial cable / USB adapter (or that `kobot emulate --serve` is still "
                "running), then start the robot again.")
        if self._board_failures_in_a_row >= self.max_failed_cycles:
            raise PersistentBoardFailure(
                f"robot {self.robot_id}: the boards failed {self._board_failures_in_a_row} "
                f"control cycles in a row (last error: {text}). The robot was told to stop. Check "
                "that both boards are powered (battery charged, switch on), the I2C wiring and "
                "pull-ups, that `i2cdetect -y 1` lists 0x14 and 0x60, and the bus speed in "
                "/boot/firmware/config.txt (docs/robot.md).")
        return rec

    def _log(self, rec: CycleRecord) -> None:
        self._write_line(rec.as_json(self.stamp.fields(self._cycle_t_s)))

    def _write_line(self, line: str) -> None:
        try:
            self.log_file.write(line + "\n")
            self.log_file.flush()
        except OSError as exc:  # a full disk costs log lines, never the robot
            self.stats.log_failures += 1
            if self.stats.log_failures in (1, 100) or self.stats.log_failures % 10_000 == 0:
                log.error("robot %d: cannot write the cycle log (%s); %d lines lost so far",
                          self.robot_id, exc.strerror or exc, self.stats.log_failures)

    # -------------------------------------------------------------------- real-time loop
    def run(self, stop_event: threading.Event, duration_s: float | None = None,
            clock: Callable[[], float] = time.monotonic, supervisor=None,
            watchdog: Callable[[], object] | None = None) -> None:
        """Cycle every ``period_s`` of ``clock`` until ``stop_event`` is set (or ``duration_s``
        has passed). Raises PersistentBoardFailure; the caller stops and saves either way.
        ``watchdog`` is called once per cycle (systemd's watchdog, kobot.controller.sdnotify:
        fed from the loop itself, so a loop that hangs is restarted).

        With a ``supervisor`` (a kobot.controller.supervision.SupervisionAgent), its commands
        are taken between two cycles, and the behaviour runs only while its run state is
        ``running``; otherwise each cycle holds the tracks still (which also feeds the LLC's
        heartbeat) and the behaviour's state stays as it was."""
        start = clock()
        next_t = start
        while not stop_event.is_set():
            now = clock()
            if duration_s is not None and now - start >= duration_s:
                return
            if supervisor is not None:
                supervisor.poll()
            if supervisor is None or supervisor.run_state == "running":
                record = self.cycle(now)
                if supervisor is not None:
                    supervisor.robot.note(record)
            else:
                self.stop_motors()
            if watchdog is not None:
                watchdog()
            next_t += self.period_s
            now = clock()
            if next_t < now:
                # Late (e.g. a slow camera frame or a retry): skip the missed slots rather than
                # firing a burst of cycles to catch up.
                self.stats.overruns += 1
                next_t = now
            # sleep reading the sockets: commands are answered and Q-tables kept as they
            # arrive, and a flood cannot fill a socket's buffer meanwhile
            drain_while_waiting([s for s in (supervisor, self.link) if hasattr(s, "fileno")],
                                next_t - now, stop_event)

