"""The control loop's degraded mode: board resets, swapped boards, refused commands, a lost link.

:class:`BoardHealth` is the part of :class:`kobot.controller.robot.RobotController` that keeps the
boards trustworthy (see that module's docstring, "Degraded mode"): it detects a board reset
(uptime back, identity or configuration changed) and writes the remembered setup back, checks the
LLC status for commands not taken, counts failed cycles by cause and reopens a lost link with
back-off. The per-cycle path calls it; nothing here runs on a healthy cycle but the checks.
"""

from __future__ import annotations

import errno
import logging
from dataclasses import replace

from kobot.controller.loop_records import LINK_CAUSES, CycleRecord
from kobot.protocol.client import BoardCommunicationError, BoardIdentityError
from kobot.protocol.generated import llc_map, rnb_map

# one logger for the whole control loop, whichever module of it speaks
log = logging.getLogger("kobot.controller.robot")

#: one attempt to command a stop after a failed cycle
STOP_BUDGET_S = 0.1
RECONNECT_FIRST_S = 0.2
RECONNECT_MAX_S = 2.0

# status masks, made once (an enum Flag's | costs more than the rest of a status check)
_LLC_REFUSED = int(llc_map.Status.CRC_ERROR | llc_map.Status.WRITE_REJECTED)
_LLC_CMD_TIMEOUT = int(llc_map.Status.CMD_TIMEOUT)
_RNB_REFUSED = int(rnb_map.Status.CRC_ERROR | rnb_map.Status.WRITE_REJECTED)


class PersistentBoardFailure(RuntimeError):
    """A board kept failing for too many cycles in a row; the robot has been told to stop."""


class LinkLostFailure(PersistentBoardFailure):
    """The link to the boards stayed lost for longer than the grace time."""


class BoardHealth:
    """Mixin of RobotController: the degraded mode's checks and recovery (module docstring)."""

    def remember_board_setup(self) -> None:
        """Read the boards' configuration blocks as what a reset board gets back.

        Called by :meth:`start`; call it again after changing a board's configuration (``kobot
        run`` does after restoring the floor calibration from its file)."""
        self._setup = {"llc_config": self.llc.read_block(llc_map.Config),
                       "llc_floor": self.llc.read_block(llc_map.FloorCalibration),
                       "rnb_config": self.rnb.read_block(rnb_map.Config)}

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
