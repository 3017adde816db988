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

import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import IO

import numpy as np

from kobot.controller.behaviours import layout as behaviour_layout
from kobot.controller.behaviours.algorithm_entry import memory_index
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
    STATE_MODE,
    STATE_N_UPDATES,
)
from kobot.controller.behaviours.params import BehaviourParams
from kobot.controller.behaviours.state import new_state
from kobot.controller.board_health import (
    RECONNECT_FIRST_S,
    BoardHealth,
    LinkLostFailure,
    PersistentBoardFailure,
)
from kobot.controller.camera import Camera, NoCamera, Sighting
from kobot.controller.geometry import tracks_from_unicycle
from kobot.controller.learning import LearningKeeper, learning_layout
from kobot.controller.loop_records import FAILURE_CAUSES, LINK_CAUSES, CycleRecord, LoopStats
from kobot.controller.odometry import Odometry, count_delta
from kobot.controller.persistence import StateStore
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
#: how long a lost link may stay lost before the run ends (exit 3)
DEFAULT_LINK_GRACE_S = 5.0
#: how often a failed save is tried again
DEFAULT_SAVE_RETRY_S = 1.0
#: how often the boards' identity blocks are read to catch a swapped or re-flashed board
DEFAULT_IDENTITY_CHECK_S = 5.0
#: how often the boards' configuration blocks are compared with the remembered setup: catches
#: a reset that the uptime cannot show (a second reset right after the first one was seen)
DEFAULT_SETUP_CHECK_S = 2.0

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


def _check_timing(max_failed_cycles: int, period_s: float, **durations_s) -> None:
    """The loop's limits and periods are usable: at least one failed cycle, finite periods > 0."""
    if max_failed_cycles < 1:
        raise ValueError("max_failed_cycles must be at least 1")
    if not period_s > 0:
        raise ValueError("the control period must be > 0 s")
    for name, value in durations_s.items():
        if not (isinstance(value, (int, float)) and 0 < value < math.inf):
            raise ValueError(f"{name} must be a finite number of seconds > 0, got {value!r}")


class RobotController(BoardHealth, LearningKeeper):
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
        self._memory_fields = tuple((key, memory_index(behaviour_layout, field), kind)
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
        self._rnb_seen: tuple | None = None  # the RnB rows last written into obs (_fill_rnb)
        self._rnb_classes: list = []  # ... and the classes they were written with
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
        llc, rnb = self.llc, self.rnb
        # both boards' clients stop starting attempts past the cycle's budget
        deadline = llc.clock() + self.cycle_budget_s
        llc.set_deadline(deadline)
        rnb.set_deadline(deadline)
        try:
            return self._cycle(t_s, dt_s)
        except BoardIdentityError as exc:
            return self._failed_cycle(t_s, "identity", exc)
        except BoardCommunicationError as exc:
            return self._failed_cycle(t_s, exc.cause if exc.cause in FAILURE_CAUSES else "io", exc)
        finally:
            llc.set_deadline(None)
            rnb.set_deadline(None)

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
        # the eight sectors' three rows, each one slice of the observation written only here,
        # and only when what it is made of changed (the classes row from the sector classes, the
        # ranges and IDs rows from the classes and their own registers): the board mostly
        # reports what it reported last cycle, nothing in view, or the same robots at new ranges
        sector_class, range_m, ids = tel.sector_class, tel.range_m, tel.robot_id_seen
        last = self._rnb_seen
        obs = self.obs
        if last is not None and sector_class == last[0]:
            if range_m == last[1] and ids == last[2]:
                return
            classes, new_classes = self._rnb_classes, False
        else:
            classes = self._rnb_classes = [_RNB_CLASS.get(int(c), RNB_CLASS_NONE)
                                           for c in sector_class]
            obs[OBS_RNB_CLASS:OBS_RNB_CLASS + N_RNB_SECTORS] = classes
            new_classes = True
        self._rnb_seen = (sector_class, range_m, ids)
        if new_classes or range_m != last[1]:
            # a robot heard beyond ranging reach has no range (register 0): far, never touching
            obs[OBS_RNB_RANGE_M:OBS_RNB_RANGE_M + N_RNB_SECTORS] = [
                rnb_range_m(r) if cls != RNB_CLASS_NONE else math.inf
                for r, cls in zip(range_m, classes)]
        if new_classes or ids != last[2]:
            obs[OBS_RNB_ID:OBS_RNB_ID + N_RNB_SECTORS] = [
                rid if cls == RNB_CLASS_ROBOT and rid != _RNB_NO_ID else NO_ROBOT
                for rid, cls in zip(map(int, ids), classes)]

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


# what callers import from here (the loop's records, failures and helpers live beside it)
__all__ = ["DEFAULT_LINK_GRACE_S", "DEFAULT_MAX_FAILED_CYCLES", "DEFAULT_PERIOD_S",
           "TRACK_SPEED_LIMIT_M_S", "CycleRecord", "LinkLostFailure", "LoopStats", "NoCamera",
           "PersistentBoardFailure", "RobotController", "learning_layout"]
