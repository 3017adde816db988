"""The VL6180X time-of-flight sensor as an I2C slave (ST datasheet DocID026171, application
note AN4545), at register level.

- GPIO0/CE low: hardware standby, no I2C; raising it boots the device (t_BOOT, 1 ms) with its
  registers at reset values, SYSTEM__FRESH_OUT_OF_RESET = 1 and the address 0x29.
- 16-bit register index, big-endian, auto-incremented over multi-byte reads and writes;
  I2C_SLAVE__DEVICE_ADDRESS takes effect from the next transaction.
- SYSRANGE__START = 1 starts a single-shot measurement that takes pre-calibration (3.2 ms) +
  convergence + readout averaging (1.3 ms + 64.5 us x READOUT__AVERAGING_SAMPLE_PERIOD)
  (datasheet 2.11.2). Convergence for the 17 % grey target the world stands for is the
  datasheet's 3 % target at 50 mm (4.35 ms) scaled by reflectance and by the square of distance
  (the return rate falls as 1/r^2), capped at SYSRANGE__MAX_CONVERGENCE_TIME; no target: the
  cap, error code 7 (max convergence), range 255.
- At the end RESULT__RANGE_VAL / RANGE_STATUS (error code << 4 | device ready) / RETURN_RATE are
  written and, with SYSTEM__INTERRUPT_CONFIG_GPIO's range field at 4 (new sample ready),
  RESULT__INTERRUPT_STATUS_GPIO gets 4 until SYSTEM__INTERRUPT_CLEAR.
- SYSRANGE__VHV_RECALIBRATE = 1 clears itself when the recalibration is done (modelled 0.5 ms).
"""

from __future__ import annotations

import random

from kobot.emulator.stm32.cortex import TQ_HZ

DEFAULT_ADDRESS = 0x29
RESET = {0x000: 0xB4, 0x001: 0x01, 0x002: 0x03, 0x003: 0x01, 0x004: 0x02, 0x014: 0x00,
         0x016: 0x01, 0x01C: 0x31, 0x10A: 0x30, 0x04D: 0x01, 0x212: DEFAULT_ADDRESS}
REFLECTANCE = 0.17


class Vl6180x:
    def __init__(self, m, index: int, seed: int = 0, noise_mm: float = 2.0) -> None:
        self.m = m
        self.index = index
        self.noise_mm = noise_mm
        self._rng = random.Random(seed * 31 + index)
        self.target_mm: float | None = None
        self.powered = False
        #: False: the part does not answer on the bus (a fault: a broken wire, a dead part)
        self.answering = True
        self.ready_t = 0
        self.regs: dict[int, int] = {}
        self.address = DEFAULT_ADDRESS
        self.ptr = 0
        self.nbytes = 0
        self.selected = False
        self.reading = False
        self.measurements = 0
        self.ce_push_pull_high = 0  # times GPIO0 was driven high push-pull (it is pulled to 2.8 V)
        # a slow or failing part (fault models): VHV recalibration time, and a device that
        # never reports range_device_ready (RESULT__RANGE_STATUS bit 0) after its boot
        self.vhv_s = 0.5e-3
        self.never_ready = False

    # ---------------------------------------------------------------- power
    def set_ce(self, level: int, push_pull: bool) -> None:
        if level and push_pull:
            self.ce_push_pull_high += 1
        if level and not self.powered:
            self.powered = True
            self.regs = dict(RESET)
            if self.never_ready:
                self.regs[0x04D] = 0
            self.address = DEFAULT_ADDRESS
            self.ready_t = self.m.t + TQ_HZ // 1000
            self._ev = None
        elif not level and self.powered:
            self.powered = False
            if getattr(self, "_ev", None):
                self._ev.cancel()

    # ---------------------------------------------------------------- I2C slave
    def i2c_address(self, addr7: int, read: bool) -> bool:
        if (not self.powered or self.m.t < self.ready_t or addr7 != self.address
                or not self.answering):
            self.selected = False
            return False
        self.selected = True
        self.reading = read
        self.nbytes = 0
        return True

    def i2c_write(self, byte: int) -> bool:
        if not self.selected:
            return False
        if self.nbytes == 0:
            self.ptr = byte << 8
        elif self.nbytes == 1:
            self.ptr |= byte
        else:
            self._write_reg(self.ptr, byte)
            self.ptr = (self.ptr + 1) & 0xFFFF
        self.nbytes += 1
        return True

    def i2c_read(self, ack_next: bool) -> int:
        if not self.selected:
            return 0xFF
        v = self.regs.get(self.ptr, 0)
        self.ptr = (self.ptr + 1) & 0xFFFF
        return v

    def i2c_stop(self) -> None:
        if self.selected and not self.reading and self._pending_address is not None:
            self.address = self._pending_address
        self._pending_address = None
        self.selected = False

    _pending_address = None

    # ---------------------------------------------------------------- registers
    def _write_reg(self, reg: int, v: int) -> None:
        if reg == 0x212:
            self._pending_address = v & 0x7F
            self.regs[reg] = v & 0x7F
        elif reg == 0x015:  # SYSTEM__INTERRUPT_CLEAR
            if v & 1:
                self.regs[0x04F] = self.regs.get(0x04F, 0) & ~0x07
            if v & 2:
                self.regs[0x04F] = self.regs.get(0x04F, 0) & ~0x38
            if v & 4:
                self.regs[0x04F] = self.regs.get(0x04F, 0) & ~0xC0
        elif reg == 0x018:
            if v & 1 and not self.regs.get(0x018, 0) & 1:
                self._start()
        elif reg == 0x02E:
            self.regs[reg] = v
            if v & 1:
                self.m.schedule(self.m.t + int(self.vhv_s * TQ_HZ),
                                lambda: self.regs.__setitem__(0x02E, 0))
        else:
            self.regs[reg] = v

    def measurement_tq(self) -> int:
        max_conv_ms = self.regs.get(0x01C, 0x31)
        if self.target_mm is None:
            conv_ms = float(max_conv_ms)
        else:
            conv_ms = min(max_conv_ms, 4.35 * (0.03 / REFLECTANCE) * (self.target_mm / 50.0) ** 2)
        avg_ms = 1.3 + 0.0645 * self.regs.get(0x10A, 0x30)
        return int((3.2 + conv_ms + avg_ms) * 1e-3 * TQ_HZ)

    def _start(self) -> None:
        self.regs[0x018] = 1
        self.regs[0x04D] = self.regs.get(0x04D, 0) & ~1  # busy: not ready
        self._ev = self.m.schedule(self.m.t + self.measurement_tq(), self._done, in_run=True)

    def _done(self) -> None:
        self._ev = None
        if not self.powered:
            return
        self.measurements += 1
        self.regs[0x018] = 0
        if self.target_mm is None:
            err, val, rate = 7, 255, 0
        else:
            r = self.target_mm + self._rng.gauss(0.0, self.noise_mm)
            val = int(min(255, max(0, round(r))))
            err = 0
            rate = int(min(0xFFFF, 128 * 10.0 * (50.0 / max(self.target_mm, 5.0)) ** 2))
        self.regs[0x04D] = (err << 4) | 1
        self.regs[0x062] = val
        self.regs[0x064] = val
        self.regs[0x066] = rate >> 8
        self.regs[0x067] = rate & 0xFF
        if self.regs.get(0x014, 0) & 7 == 4:
            self.regs[0x04F] = (self.regs.get(0x04F, 0) & ~7) | 4


class SensorBus:
    """All devices on one I2C bus as the master sees them: those that ACK an address answer,
    reads are the wired-AND of everyone driving."""

    def __init__(self, devices) -> None:
        self.devices = list(devices)
        self.active: list = []

    def i2c_address(self, addr7: int, read: bool) -> bool:
        active = []
        m = t = None
        for d in self.devices:
            if type(d) is not Vl6180x:  # another model: its own method
                if d.i2c_address(addr7, read):
                    active.append(d)
                continue
            # Vl6180x.i2c_address, inline (eight parts, every transaction of the sensor bus)
            if d.m is not m:
                m = d.m
                t = m.t
            if not d.powered or t < d.ready_t or addr7 != d.address or not d.answering:
                d.selected = False
                continue
            d.selected = True
            d.reading = read
            d.nbytes = 0
            active.append(d)
        self.active = active
        return bool(active)

    def i2c_write(self, byte: int) -> bool:
        # every device on the bus sees the byte: a list, not a short-circuiting generator
        return all([d.i2c_write(byte) for d in self.active]) and bool(self.active)  # noqa: C419

    def i2c_read(self, ack_next: bool) -> int:
        v = 0xFF
        for d in self.active:
            v &= d.i2c_read(ack_next)
        return v

    def i2c_stop(self) -> None:
        for d in self.devices:
            # Vl6180x.i2c_stop, inline for a part that was not addressed (the common case)
            if type(d) is Vl6180x and not d.selected:
                d._pending_address = None
                continue
            d.i2c_stop()
        self.active = []


# GPIO0/CE of sensor k (RnB pins.h: PB12 PB13 PB14 PB15 PA4 PA5 PB8 PB9)
CE_PINS = (("B", 12), ("B", 13), ("B", 14), ("B", 15), ("A", 4), ("A", 5), ("B", 8), ("B", 9))


def attach_ring(chip, seed: int = 0) -> list[Vl6180x]:
    sensors = [Vl6180x(chip.m, k, seed=seed) for k in range(8)]
    chip.i2c[2].bus_devices = SensorBus(sensors)

    def update_ce():
        for s, (port, pin) in zip(sensors, CE_PINS):
            g = chip.gpio[port]
            mode, cnf = g.config(pin)
            level = g.level(pin)
            s.set_ce(level, push_pull=bool(mode) and cnf == 0 and level == 1 and not s.powered)

    for name in ("A", "B"):
        g = chip.gpio[name]
        g.listeners.append(update_ce)
    return sensors
