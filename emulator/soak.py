"""The soak: a swarm of SRLA controllers against emulated robots with every fault at a high rate.

Bus faults (NAKs, bit flips, dropped writes, delayed transactions), board resets and brown-outs,
stuck encoders, noise bursts, boards and ranging sensors that stop answering, links that are
unplugged, disks that fill up, and a UDP flood of junk and forged datagrams at every robot's
Q-table port, all at once, in virtual time (:func:`kobot.emulator.emulated_run.run_emulated`).
While it runs, it checks after every control cycle, through a fault-free view of each board:

- no controller crashes (any exception but a controlled give-up fails the soak, and no robot
  may give up either);
- no invalid command applied: the command block each LLC board holds is always one the
  controller sent (or the block's reset value after a reset);
- every board reset is followed by re-configuration: from the first cycle after the reset, the
  board's configuration blocks must equal the setup the controller remembered within
  ``RECONFIGURE_WITHIN_S`` (the board may be unreachable meanwhile: a dropped link, a board
  that stops answering);
- the learning state on disk is never older than the save interval: every ``CHECK_EVERY_S``,
  unless that robot's disk is full or was full within the last ``DISK_GRACE_S`` (the retry
  period), the file holds at least ``updates - save_every_updates`` updates.

``run_soak`` returns a :class:`SoakReport` with the counts: faults injected, detected and
recovered, cycles failed by cause, re-configurations, UDP drops by reason.
"""

from __future__ import annotations

import os
import socket
import struct
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kobot.controller.persistence import decode_state
from kobot.controller.qtable_wire import HEADER_BYTES, MAC_BYTES, MAGIC, VERSION
from kobot.emulator.emulated_run import run_emulated, state_key, state_path
from kobot.emulator.faults import FaultConfig
from kobot.protocol.client import LlcClient, RnbClient
from kobot.protocol.generated import llc_map, rnb_map
from kobot.protocol.transport import InProcessTransport

#: every fault at once, at rates that make each happen many times an hour per robot
SOAK_FAULTS = FaultConfig(
    nak_rate=0.02, bit_flip_rate=0.02, drop_write_rate=0.02, delay_rate=0.01, delay_s=0.05,
    board_reset_per_s=1 / 60, brown_out_per_s=1 / 300, stuck_encoder_per_s=1 / 60,
    noise_burst_per_s=1 / 60, stop_answering_per_s=1 / 300, dead_sensor_per_s=1 / 60,
    link_drop_per_s=1 / 300, disk_full_per_s=1 / 120, disk_full_s=30.0, fault_duration_s=1.0)
#: junk datagrams per robot per control cycle (10 Hz: 50/s per robot, 500/s for ten)
FLOOD_PER_CYCLE = 5
RECONFIGURE_WITHIN_S = 5.0
CHECK_EVERY_S = 10.0
DISK_GRACE_S = 3.0
SAVE_EVERY_UPDATES = 1
FORCED_SPELL_AT_S = 60.0   # robot 0's disk fills up then and a save is asked for (see _Checker)
#: what the soak writes to every board before the controllers start, so that a reset is seen
#: (factory values come back) and a re-configuration is needed
FLOOR_BLACK, FLOOR_WHITE = (3000,) * 4, (900,) * 4
PID_KP_S_M = 6.5
RNB_SAMPLE_RATE_HZ = 20


@dataclass
class SoakReport:
    robots: int
    duration_s: float
    wall_s: float = 0.0
    cycles: int = 0
    cycles_failed: int = 0
    failures: dict[str, int] = field(default_factory=dict)
    injected: dict[str, int] = field(default_factory=dict)
    detected: dict[str, int] = field(default_factory=dict)
    recovered: dict[str, int] = field(default_factory=dict)
    board_resets_injected: dict[str, int] = field(default_factory=dict)
    board_resets_detected: dict[str, int] = field(default_factory=dict)
    reconfigurations: dict[str, int] = field(default_factory=dict)
    udp: dict[str, int] = field(default_factory=dict)
    flood_sent: int = 0
    merged_entries: int = 0
    crashes: int = 0
    robots_given_up: int = 0
    invalid_commands: list[str] = field(default_factory=list)
    unconfigured_resets: list[str] = field(default_factory=list)
    stale_state: list[str] = field(default_factory=list)
    state_checks: int = 0
    reset_latency_max_s: float = 0.0

    def lines(self) -> list[str]:
        return [
            f"soak: {self.robots} robots x {self.duration_s:g} s virtual in {self.wall_s:.0f} s",
            f"  cycles {self.cycles}, failed {self.cycles_failed}: {self.failures}",
            f"  faults injected: {self.injected}",
            f"  detected: {self.detected}",
            f"  recovered: {self.recovered}",
            (f"  board resets injected {self.board_resets_injected}, detected "
            f"{self.board_resets_detected}, re-configured {self.reconfigurations} (slowest "
            f"{self.reset_latency_max_s:.1f} s)"),
            (f"  UDP: flood sent {self.flood_sent}, {self.udp}; SRLA merged "
            f"{self.merged_entries} entries"),
            (f"  crashes {self.crashes}, robots given up {self.robots_given_up}, invalid commands "
            f"{len(self.invalid_commands)}, unconfigured resets {len(self.unconfigured_resets)}, "
            f"stale state {len(self.stale_state)} of {self.state_checks} checks"),
        ]


def _configure(swarm) -> None:
    for robot in swarm.robots:
        view = LlcClient(InProcessTransport({llc_map.I2C_ADDRESS: robot.llc}))
        view.calibrate_floor(FLOOR_BLACK, FLOOR_WHITE)
        view.configure_pid(kp_s_m=PID_KP_S_M)
        RnbClient(InProcessTransport({rnb_map.I2C_ADDRESS: robot.rnb})).configure(
            sample_rate_hz=RNB_SAMPLE_RATE_HZ)


def _junk(rng: np.random.Generator) -> bytes:
    kind = rng.integers(3)
    if kind == 0:  # noise
        return rng.bytes(int(rng.integers(1, 600)))
    if kind == 1:  # looks like ours, forged without the key
        n = 7 * 6
        header = struct.pack("<4sBBHQdBBHHH", MAGIC, VERSION, 0, int(rng.integers(255)),
                             int(rng.integers(2**63)), 0.0, 1, 0, 1, 7, 6)
        return header + rng.bytes(8 * n + MAC_BYTES)
    return rng.bytes(HEADER_BYTES // 2)  # truncated


class _Checker:
    """The after-every-cycle checks (see the module docstring)."""

    def __init__(self, report: SoakReport, state_dir: Path, period_s: float,
                 duration_s: float = 0.0) -> None:
        self.report = report
        self.duration_s = duration_s
        self.forced_save_done = False
        self.state_dir = state_dir
        self.period_s = period_s
        self.rng = np.random.default_rng(7)
        self.flood = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sent: list[deque] = []
        self.views: list[tuple[LlcClient, RnbClient]] = []
        self.seen_resets: list[dict[str, int]] = []
        self.pending: list[dict[str, float]] = []
        self.disk_full_at: list[float] = []
        self.next_check_s = CHECK_EVERY_S
        self.reset_value = llc_map.Command().to_bytes()
        self.resets_injected: list[dict[str, int]] = []

    def close(self) -> None:
        self.flood.close()

    def _save_into_a_full_disk(self, swarm, controllers, now: float) -> None:
        """Once, early enough for the spell to end before the run does: robot 0's disk fills
        up and a save is asked for at once (as `kobot swarm save` would), so that a failed save
        and its later recovery happen whatever the random spells hit (saves come with Q updates,
        and how often a robot learns depends on the behaviour)."""
        if self.forced_save_done or now < FORCED_SPELL_AT_S or self.duration_s < FORCED_SPELL_AT_S \
                + 3 * SOAK_FAULTS.disk_full_s:
            return
        self.forced_save_done = True
        injector = swarm.injector
        disk = injector.disks[0]
        if not disk.full:
            injector.events["disk_full"] += 1
            disk.full = True
            injector._until.append((now + SOAK_FAULTS.disk_full_s, "disk_full", swarm.robots[0], disk))
        self.disk_full_at[0] = now
        controllers[0].save()   # refused by the full disk: kept in memory and retried

    def _init(self, swarm, controllers) -> None:
        for robot in swarm.robots:
            self.sent.append(deque(maxlen=8))
            self.views.append((LlcClient(InProcessTransport({llc_map.I2C_ADDRESS: robot.llc})),
                               RnbClient(InProcessTransport({rnb_map.I2C_ADDRESS: robot.rnb}))))
            self.seen_resets.append({"llc": 0, "rnb": 0})
            self.pending.append({})
            self.disk_full_at.append(-1e9)

    def __call__(self, swarm, controllers) -> None:
        if not self.views:
            self._init(swarm, controllers)
            self.resets_injected = swarm.injector.resets
        now = swarm.time_s
        injector = swarm.injector
        self._save_into_a_full_disk(swarm, controllers, now)
        for i, (robot, c) in enumerate(zip(swarm.robots, controllers)):
            llc_view, rnb_view = self.views[i]
            # 1. the command the board holds is one we sent (or its reset value)
            self.sent[i].append(c.llc.command.to_bytes())
            held = llc_view.read_block(llc_map.Command).to_bytes()
            if held not in self.sent[i] and held != self.reset_value:
                self.report.invalid_commands.append(f"robot {c.robot_id} t={now:.1f}: {held.hex()}")
            # 2. a reset board gets its setup back
            for board in ("llc", "rnb"):
                n = injector.resets[i][board]
                if n != self.seen_resets[i][board]:
                    self.seen_resets[i][board] = n
                    self.pending[i].setdefault(board, now)
            for board, since in list(self.pending[i].items()):
                if board == "llc":
                    ok = (llc_view.read_block(llc_map.Config) == c._setup["llc_config"]
                          and llc_view.read_block(llc_map.FloorCalibration)
                          == c._setup["llc_floor"])
                else:
                    ok = rnb_view.read_block(rnb_map.Config) == c._setup["rnb_config"]
                if ok:
                    del self.pending[i][board]
                    self.report.reset_latency_max_s = max(self.report.reset_latency_max_s,
                                                          now - since)
                elif now - since > RECONFIGURE_WITHIN_S:
                    self.report.unconfigured_resets.append(
                        f"robot {c.robot_id} {board} reset at t={since:.1f} s not re-configured "
                        f"after {now - since:.1f} s")
                    del self.pending[i][board]
            if injector.disks[i].full:
                self.disk_full_at[i] = now
            # 3. the flood
            if c.link is not None:
                for _ in range(FLOOD_PER_CYCLE):
                    try:
                        self.flood.sendto(_junk(self.rng), c.link.address)
                        self.report.flood_sent += 1
                    except BlockingIOError:
                        pass
        # 4. the state on disk is recent
        if now >= self.next_check_s:
            self.next_check_s += CHECK_EVERY_S
            for i, c in enumerate(controllers):
                if c.store is None or now - self.disk_full_at[i] < DISK_GRACE_S:
                    continue
                self.report.state_checks += 1
                path = state_path(self.state_dir, c.robot_id)
                on_disk = 0
                if path.exists():
                    on_disk = int(decode_state(path.read_bytes(), state_key(self.state_dir))[0]
                                  .counters["updates"])
                if on_disk < c.stats.q_updates - SAVE_EVERY_UPDATES:
                    self.report.stale_state.append(
                        f"robot {c.robot_id} t={now:.0f} s: {on_disk} updates on disk, "
                        f"{c.stats.q_updates} learnt")


def run_soak(n_robots: int = 10, duration_s: float = 7200.0, seed: int = 1,
             state_dir: str | Path | None = None, faults: FaultConfig = SOAK_FAULTS) -> SoakReport:
    """Run the soak; the checks' findings are in the report (empty lists: all held)."""
    import logging
    import tempfile

    report = SoakReport(robots=n_robots, duration_s=duration_s)
    tmp = None
    if state_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="kobot-soak-")
        state_dir = tmp.name
    checker = _Checker(report, Path(state_dir), 0.1, duration_s)
    quiet = logging.getLogger("kobot")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)  # thousands of expected failures: the report counts them
    t0 = time.perf_counter()
    try:
        result = run_emulated("srla", n_robots, duration_s=duration_s, seed=seed,
                              state_dir=state_dir, save_every_updates=SAVE_EVERY_UPDATES,
                              faults=faults, max_failed_cycles=1000, on_cycle=checker,
                              before_start=_configure, link_grace_s=60.0)
    except Exception as exc:  # noqa: BLE001 - a crash is what the soak counts
        report.crashes += 1
        report.failures["crash"] = 1
        report.invalid_commands.append(f"crash: {exc!r}")
        return report
    finally:
        quiet.setLevel(level)
        checker.close()
        report.wall_s = time.perf_counter() - t0
        if tmp is not None:
            tmp.cleanup()
    stats = result.robot_stats
    report.robots_given_up = len(result.failed_robots)
    totals = result.totals()
    report.cycles = totals["cycles_ok"] + totals["cycles_failed"]
    report.cycles_failed = totals["cycles_failed"]
    report.failures = totals["failures"]
    report.injected = dict(result.faults_injected)
    for r in stats:
        report.merged_entries += r["merged_entries"]
        udp = r["udp"]
        report.udp["accepted"] = report.udp.get("accepted", 0) + udp.get("accepted", 0)
        report.udp["kernel_drops"] = report.udp.get("kernel_drops", 0) + udp.get("kernel_drops", 0)
        for reason, n in udp.get("dropped", {}).items():
            report.udp[reason] = report.udp.get(reason, 0) + n
    report.board_resets_detected = {b: sum(r["board_resets"][b] for r in stats)
                                    for b in ("llc", "rnb")}
    report.reconfigurations = {b: sum(r["reconfigurations"][b] for r in stats)
                               for b in ("llc", "rnb")}
    report.recovered = {"reconfigurations": sum(report.reconfigurations.values()),
                        "reconnects": sum(r["reconnects"] for r in stats),
                        "save_recoveries": sum(r["save_recoveries"] for r in stats)}
    bus = {k: sum(r["bus"][b][k] for r in stats for b in ("llc", "rnb"))
           for k in ("crc_errors", "io_errors", "timeouts", "verify_mismatches", "retries")}
    report.detected = {"crc_errors": bus["crc_errors"], "io_errors": bus["io_errors"],
                       "timeouts": bus["timeouts"], "lost_writes": bus["verify_mismatches"],
                       "board_resets": sum(report.board_resets_detected.values()),
                       "link_losses": sum(r["link_losses"] for r in stats),
                       "save_failures": sum(r["save_failures"] for r in stats)}
    report.recovered["retried_operations"] = bus["retries"]
    report.board_resets_injected = {b: sum(x[b] for x in checker.resets_injected)
                                    for b in ("llc", "rnb")}
    return report


if __name__ == "__main__":  # pragma: no cover - `python -m kobot.emulator.soak [robots] [s]`
    import sys

    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    d = float(sys.argv[2]) if len(sys.argv) > 2 else 7200.0
    report = run_soak(n, d)
    for line in report.lines():
        print(line)
    for finding in report.invalid_commands + report.unconfigured_resets + report.stale_state:
        print("  !", finding)
    os._exit(0)
