"""What the control loop learns and keeps: the Q-table (or LBA's memory), its counters, and
their saving through the :class:`~kobot.controller.persistence.StateStore`.

:class:`LearningKeeper` is the part of :class:`kobot.controller.robot.RobotController` that
restores the learning state at start, counts every change, saves every N changes and at exit, and
keeps the learning in memory (retrying) while a save fails.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable

from kobot.controller.behaviours.algorithms import algorithm
from kobot.controller.behaviours.dispatch import uses_q_table
from kobot.controller.behaviours.layout import STATE_LM_CHANGES, STATE_N_UPDATES, STATE_N_WAITS
from kobot.controller.behaviours.params import BehaviourParams
from kobot.controller.persistence import LearningState

# one logger for the whole control loop, whichever module of it speaks
log = logging.getLogger("kobot.controller.robot")


def learning_layout(algo: str, params: BehaviourParams) -> str:
    """What a saved table's axes mean: a table learnt with another action set is refused."""
    spec = algorithm(algo)
    if spec.memory_layout:
        return spec.memory_layout
    lengths = ",".join(f"{v:g}" for v in params.action_lengths_m)
    angles = ",".join(f"{math.degrees(v):g}" for v in params.action_angles_rad)
    return (f"{algo} {params.n_states} states ({params.n_landmarks} landmarks + none) x "
            f"{params.n_actions} actions (lengths_m {lengths} x angles_deg {angles})")


class LearningKeeper:
    """Mixin of RobotController: restoring, counting and saving what the robot learnt."""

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
        for n, (key, index, kind) in enumerate(self._memory_fields):
            # the first is always written (a restore looks for it); the rest at 0 restore as 0
            if n == 0 or self.state[index] != 0.0:
                counters[key] = kind(self.state[index])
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

    def _memory(self) -> tuple[float, ...] | None:
        """What the algorithm keeps besides a Q-table now (the registry's memory hook)."""
        if not self._memory_fields:
            return None
        return tuple(self.state[index] for _key, index, _kind in self._memory_fields)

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
