"""Fault injection for the emulator: each fault is a rate (per transaction or per second) in a
config, drawn from a seeded generator so a faulty run is reproducible.

Bus faults (per transaction, on each robot's virtual bus): NAK, a bit flip in read data, a dropped
write, a delayed transaction (the slave stretches the clock for ``delay_s``; a stretch at least as
long as the bus timeout, ``bus_timeout_s``, is an ``ETIMEDOUT`` as the Linux I2C driver reports
it). Board faults (events per second per robot): a board reset or brown-out (the firmware core's
init runs again: registers back to their reset values, reset cause set), a stuck encoder, a
stalled (blocked) track, a burst of floor-sensor noise, a board that stops answering for a while,
an RnB ranging sensor that stops answering, symbol errors on the RnB's IR data link
(``ir_symbol_error_rate``, per mark of a data frame, the one fault that is on by default), and (flashed images only, ``--boards elf``) a board
whose I2C slave a glitch leaves in the ES096 2.13.7 BUSY lock-up. With ``--boards elf`` each
board fault acts on the emulated STM32F103: a reset sets RCC_CSR's flags for its cause, a
brown-out first trips the PVD, a stuck encoder holds the timer's count, a stalled track stops its
motor model, a noise burst raises the ADC noise, a dead sensor stops answering on I2C2. Link and
disk faults (events per second per robot):
the link to the boards is unplugged for ``fault_duration_s`` (every operation fails with
``EBADF`` and the link stays down until the controller reopens it), the disk holding the learning
state is full for ``fault_duration_s`` (every save fails with ``ENOSPC``).

A fault file is TOML with a ``[faults]`` table (or the keys at the top level). Every value is
checked when the file is loaded: a number (not a boolean), finite, within its range (rates per
transaction 0..1, events 0..``MAX_EVENTS_PER_S`` per second, durations 0..``MAX_DURATION_S``);
the error names the key.
"""

from __future__ import annotations

import errno
import math
import os
import sys
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from kobot.controller.persistence import atomic_write_bytes
from kobot.emulator.virtual_bus import BusFaults

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: 100 events per second per robot is already one every two control cycles
MAX_EVENTS_PER_S = 100.0
#: a transient fault lasting more than an hour is a different experiment
MAX_DURATION_S = 3600.0


@dataclass(frozen=True)
class FaultConfig:
    # per transaction, 0..1
    nak_rate: float = 0.0
    bit_flip_rate: float = 0.0
    drop_write_rate: float = 0.0
    delay_rate: float = 0.0
    # events per second per robot
    board_reset_per_s: float = 0.0
    brown_out_per_s: float = 0.0
    stuck_encoder_per_s: float = 0.0
    stalled_track_per_s: float = 0.0
    noise_burst_per_s: float = 0.0
    stop_answering_per_s: float = 0.0
    dead_sensor_per_s: float = 0.0
    link_drop_per_s: float = 0.0
    disk_full_per_s: float = 0.0
    i2c_lockup_per_s: float = 0.0  # flashed images only (--boards elf)
    # the RnB's IR data link (firmware cores, --boards core): per mark of a data frame, the
    # probability that a receiver sees it one unit T (300 us) early or late, a symbol error the
    # frame's CRC-16 catches. Not measured: the TSOP38240 datasheet gives no error rate, and at
    # the RnB's 0.2 m reach the signal is far above the receiver's threshold, so misses come from
    # ambient light disturbing the AGC. 1e-4 is an assumption of that order: a 58-byte frame
    # (233 marks) is lost with probability 2.3 %, so the default run exercises the CRC path.
    # Collisions are not a rate: they follow from robots sending at once.
    ir_symbol_error_rate: float = 1e-4
    # how long a transient fault lasts
    fault_duration_s: float = 1.0
    # how long a delayed transaction stretches the clock, and the bus's own timeout
    delay_s: float = 0.05
    bus_timeout_s: float = 1.0
    # how long a full disk stays full
    disk_full_s: float = 10.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"fault {f.name} must be a number, got {v!r} "
                                 f"({type(v).__name__})")
            if not math.isfinite(v) or v < 0:
                raise ValueError(f"fault {f.name} must be a finite number >= 0, got {v!r}")
            if f.name.endswith("_rate") and v > 1:
                raise ValueError(f"fault {f.name} is a probability per transaction: 0..1 (got {v})")
            if f.name.endswith("_per_s") and v > MAX_EVENTS_PER_S:
                raise ValueError(f"fault {f.name} is events per second per robot: 0.."
                                 f"{MAX_EVENTS_PER_S:g} (got {v})")
            if f.name.endswith("_s") and not f.name.endswith("_per_s") and v > MAX_DURATION_S:
                raise ValueError(f"fault {f.name} is a duration: 0..{MAX_DURATION_S:g} s (got {v})")
        if self.bus_timeout_s <= 0:
            raise ValueError("fault bus_timeout_s must be > 0 s")

    @classmethod
    def from_dict(cls, data: dict, where: str = "fault config") -> FaultConfig:
        if not isinstance(data, dict):
            raise ValueError(f"{where}: [faults] must be a table of name = rate, got "
                             f"{type(data).__name__} {data!r}")
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"{where}: unknown fault(s) {', '.join(sorted(map(str, unknown)))}; "
                             f"known: {', '.join(sorted(known))}")
        try:
            return cls(**data)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None

    @classmethod
    def from_toml(cls, path: str | Path) -> FaultConfig:
        try:
            data = tomllib.loads(Path(path).read_text())
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise ValueError(f"{path}: cannot read fault config: {exc}") from None
        return cls.from_dict(data.get("faults", data), where=str(path))

    def bus_faults(self, seed: int) -> BusFaults:
        return BusFaults(self.nak_rate, self.bit_flip_rate, self.drop_write_rate, seed=seed,
                         delay_rate=self.delay_rate, delay_s=self.delay_s,
                         timeout_s=self.bus_timeout_s)

    @property
    def any_board_faults(self) -> bool:
        d = asdict(self)
        return any(v > 0 for k, v in d.items() if k.endswith("_per_s"))


class DiskFaults:
    """Writes of the learning state, failing with ENOSPC while the disk is "full"."""

    def __init__(self) -> None:
        self.full = False
        self.refused_writes = 0

    def write_bytes(self, path, data: bytes) -> None:
        if self.full:
            self.refused_writes += 1
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        atomic_write_bytes(path, data)


class FaultInjector:
    """Applies the board faults of a swarm once per tick."""

    def __init__(self, config: FaultConfig, swarm, seed: int) -> None:
        self.config = config
        self.swarm = swarm
        self.rng = np.random.Generator(np.random.PCG64(seed + 7_777))
        self.events: dict[str, int] = {k: 0 for k in (
            "board_reset", "brown_out", "stuck_encoder", "stalled_track", "noise_burst",
            "stop_answering", "dead_sensor", "link_drop", "disk_full", "i2c_lockup")}
        #: board resets per robot index and board ("llc"/"rnb"), for checks that each was handled
        self.resets: list[dict[str, int]] = [{"llc": 0, "rnb": 0} for _ in swarm.robots]
        #: one disk per robot (its learning state); emulated_run gives it to the robot's store
        self.disks = [DiskFaults() for _ in swarm.robots]
        self._until: list[tuple[float, str, object, object]] = []
        self._active = config.any_board_faults
        boards = getattr(swarm, "boards", None)
        if boards is not None:  # the firmware cores' host port draws the IR link's errors
            ppm = round(config.ir_symbol_error_rate * 1e6)
            for i in range(len(swarm.robots)):
                boards.lib.kb_rnb_ir_symbol_error_ppm(boards.handle, i, ppm)
        else:  # the flashed images: the envelope path between them (emulator/stm32/swarm_boards)
            for i, r in enumerate(swarm.robots):
                if hasattr(r.rnb, "set_ir_symbol_error_rate"):
                    r.rnb.set_ir_symbol_error_rate(config.ir_symbol_error_rate, seed * 1000 + i)

    def _happens(self, rate_per_s: float, dt_s: float) -> bool:
        return rate_per_s > 0 and self.rng.random() < rate_per_s * dt_s

    def tick(self, dt_s: float) -> None:
        c = self.config
        if not self._active and not self._until:
            return
        now = self.swarm.time_s
        keep = []
        for until, kind, robot, what in self._until:  # end transient faults
            if now < until:
                keep.append((until, kind, robot, what))
            elif kind == "stuck_encoder":
                robot.llc.encoder_stuck[what] = False
            elif kind == "stalled_track":
                robot.llc.stalled[what] = False
            elif kind == "stop_answering":
                what.answering = True
            elif kind == "dead_sensor":
                robot.rnb.dead_sensors.discard(what)
            elif kind == "link_drop":
                robot.bus.faults.unplugged = False  # plugged back: the controller must reopen
            elif kind == "disk_full":
                what.full = False
        self._until = keep
        for robot in self.swarm.robots:
            if self._happens(c.board_reset_per_s, dt_s):
                self.events["board_reset"] += 1
                name = "llc" if self.rng.random() < 0.5 else "rnb"
                board = robot.llc if name == "llc" else robot.rnb
                board.power_cycle("watchdog" if self.rng.random() < 0.5 else "software")
                self.resets[robot.index][name] += 1
            if self._happens(c.brown_out_per_s, dt_s):
                self.events["brown_out"] += 1
                robot.llc.power_cycle("brown_out")
                robot.rnb.power_cycle("brown_out")
                self.resets[robot.index]["llc"] += 1
                self.resets[robot.index]["rnb"] += 1
            if self._happens(c.stuck_encoder_per_s, dt_s):
                self.events["stuck_encoder"] += 1
                side = int(self.rng.integers(2))
                robot.llc.encoder_stuck[side] = True
                self._until.append((now + c.fault_duration_s, "stuck_encoder", robot, side))
            if self._happens(c.stalled_track_per_s, dt_s):
                self.events["stalled_track"] += 1
                side = int(self.rng.integers(2))
                robot.llc.stalled[side] = True
                self._until.append((now + c.fault_duration_s, "stalled_track", robot, side))
            if self._happens(c.noise_burst_per_s, dt_s):
                self.events["noise_burst"] += 1
                robot.llc.noise_burst_ticks = int(c.fault_duration_s / 0.02)
            if self._happens(c.stop_answering_per_s, dt_s):
                self.events["stop_answering"] += 1
                board = robot.llc if self.rng.random() < 0.5 else robot.rnb
                board.answering = False
                self._until.append((now + c.fault_duration_s, "stop_answering", robot, board))
            if self._happens(c.dead_sensor_per_s, dt_s):
                self.events["dead_sensor"] += 1
                k = int(self.rng.integers(8))
                robot.rnb.dead_sensors.add(k)
                self._until.append((now + c.fault_duration_s, "dead_sensor", robot, k))
            if self._happens(c.link_drop_per_s, dt_s) and not robot.bus.faults.unplugged:
                self.events["link_drop"] += 1
                robot.bus.faults.unplugged = True
                robot.bus.close()
                self._until.append((now + c.fault_duration_s, "link_drop", robot, None))
            disk = self.disks[robot.index]
            if self._happens(c.disk_full_per_s, dt_s) and not disk.full:
                self.events["disk_full"] += 1
                disk.full = True
                self._until.append((now + c.disk_full_s, "disk_full", robot, disk))
            if self._happens(c.i2c_lockup_per_s, dt_s):  # drawn last: the others' draws stay
                self.events["i2c_lockup"] += 1
                board = robot.llc if self.rng.random() < 0.5 else robot.rnb
                board.i2c_lockup()
