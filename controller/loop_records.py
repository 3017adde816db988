"""What the control loop reports: one record per cycle (also its log line) and the loop's
counters (:class:`LoopStats`, what `kobot run --json` reports per robot)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

from kobot.controller.behaviours.layout import NO_LANDMARK, NO_ROBOT

#: causes that mean the link, not a board, is in trouble (governed by link_grace_s)
LINK_CAUSES = frozenset({"link_lost", "timeout"})
FAILURE_CAUSES = ("link_lost", "timeout", "io", "crc", "verify", "command_not_taken",
                  "board_write_rejected", "board_reset", "identity", "reconfigure")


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
