"""Emulated INA219 battery monitor and PCA9685 PWM controller, as register-level I2C slaves.

They implement the slave event interface of docs/design/contracts.md (``start_write``, ``rx``,
``start_read``, ``tx``, ``stop``, ``device_write``, ``tick``), so the emulator's virtual I2C bus
holds them at their addresses (INA219 at 0x41, PCA9685 at 0x40) beside the emulated boards, and the
drivers in ``kobot.controller.peripherals`` cannot tell them from the chips.

What is modelled is what a driver can observe through the registers: the pointer register and
(PCA9685) auto-increment, reset values, read-only and reserved bits, the INA219's PGA clipping and
its current/power arithmetic with overflow flag, the PCA9685's "PRE_SCALE only while asleep" and
RESTART rules. Conversions and the oscillator start-up are instantaneous: the emulated INA219
converts whenever its inputs change, so ``tick`` has nothing to time.
"""

from __future__ import annotations

INA219_ADDRESS = 0x41
PCA9685_ADDRESS = 0x40


def _signed16(value: int) -> int:
    return value - 0x10000 if value & 0x8000 else value


def _clamp(value: int, low: int, high: int) -> int:
    return max(low, min(high, value))


def _nothing_to_time(tick):
    """Marks a peripheral's ``tick`` that does nothing (``tick.idle``): the swarm's 20 ms tick
    leaves it out rather than call it for every robot at every tick."""
    tick.idle = True
    return tick


class EmulatedINA219:
    """TI INA219 seen from the bus: six 16-bit registers, MSB first, one pointer, no auto-increment.

    Device side: ``set_battery(voltage_v, current_a)`` (or the two setters) puts the battery's
    terminal voltage and the robot's current draw on the chip's inputs.
    """

    REG_CONFIG, REG_SHUNT, REG_BUS, REG_POWER, REG_CURRENT, REG_CAL = range(6)
    CONFIG_RESET_VALUE = 0x399F

    def __init__(self, shunt_ohms: float = 0.1, battery_voltage_v: float = 3.9,
                 current_a: float = 0.0):
        self.shunt_ohms = shunt_ohms
        self._battery_voltage_v = battery_voltage_v
        self._current_a = current_a
        self._pointer = 0
        self._rx: list[int] = []
        self._writing = False
        self._reply = b""
        self._reply_pos = 0
        self._reset()

    # --- device side -------------------------------------------------------------------------

    def set_battery(self, voltage_v: float, current_a: float) -> None:
        self._battery_voltage_v = float(voltage_v)
        self._current_a = float(current_a)
        self._convert(triggered=False)

    def set_battery_voltage_v(self, voltage_v: float) -> None:
        self.set_battery(voltage_v, self._current_a)

    def set_current_a(self, current_a: float) -> None:
        self.set_battery(self._battery_voltage_v, current_a)

    def register(self, reg: int) -> int:
        """A register's value as the chip holds it (for tests and the emulator's inspector)."""
        return self._regs[reg]

    def device_write(self, offset: int, data: bytes) -> None:
        """Overwrite registers from the device side; ``offset`` counts bytes (2 per register)."""
        for i, byte in enumerate(bytes(data)):
            reg, lo_byte = divmod(offset + i, 2)
            if reg >= 6:
                break
            shift = 0 if lo_byte else 8
            self._regs[reg] = (self._regs[reg] & ~(0xFF << shift)) | (byte << shift)

    @_nothing_to_time
    def tick(self, ms: float) -> None:
        """Nothing to time: conversions are instantaneous in this model."""

    # --- bus side ------------------------------------------------------------------------------

    def start_write(self) -> None:
        self._writing = True
        self._rx = []

    def rx(self, byte: int) -> None:
        self._rx.append(byte & 0xFF)

    def start_read(self) -> None:
        # A repeated start ends the write phase, which then only moved the pointer.
        self._finish_write()
        value = self._regs[self._pointer]
        if self._pointer == self.REG_POWER:
            # Reading the power register clears the conversion-ready flag.
            self._regs[self.REG_BUS] &= ~0x0002
        self._reply = bytes([(value >> 8) & 0xFF, value & 0xFF])
        self._reply_pos = 0

    def tx(self) -> int:
        # Reading past the two bytes repeats the register, as the chip keeps its pointer.
        byte = self._reply[self._reply_pos % 2]
        self._reply_pos += 1
        return byte

    def stop(self) -> None:
        self._finish_write()

    # --- chip logic ----------------------------------------------------------------------------

    def _finish_write(self) -> None:
        if not self._writing:
            return
        self._writing = False
        data, self._rx = self._rx, []
        if not data:
            return
        if data[0] <= self.REG_CAL:
            self._pointer = data[0]
        # The chip takes the pointer and, when two more bytes follow, a whole register.
        if len(data) >= 3 and data[0] <= self.REG_CAL:
            self._write_register(data[0], (data[1] << 8) | data[2])

    def _write_register(self, reg: int, value: int) -> None:
        if reg == self.REG_CONFIG:
            if value & 0x8000:
                self._reset()
                return
            self._regs[self.REG_CONFIG] = value & 0x7FFF
            self._convert(triggered=True)
        elif reg == self.REG_CAL:
            self._regs[self.REG_CAL] = value & 0xFFFE  # bit 0 is void
            self._convert(triggered=False)
        # Shunt, bus, power and current registers are read-only.

    def _reset(self) -> None:
        self._regs = [self.CONFIG_RESET_VALUE, 0, 0, 0, 0, 0]
        self._pointer = 0
        self._convert(triggered=True)

    def _convert(self, triggered: bool) -> None:
        config = self._regs[self.REG_CONFIG]
        mode = config & 0b111
        continuous = mode >= 5
        if mode in (0, 4) or not (continuous or triggered):
            return  # powered down / ADC off, or a triggered mode with no trigger: hold values
        converts_shunt = mode & 0b001
        converts_bus = mode & 0b010
        gain_code = (config >> 11) & 0b11
        full_scale = 4000 << gain_code  # in 10 uV units: 40, 80, 160, 320 mV
        if converts_shunt:
            shunt = round(self._current_a * self.shunt_ohms / 10e-6)
            self._regs[self.REG_SHUNT] = _clamp(shunt, -full_scale, full_scale) & 0xFFFF
        bus_word = self._regs[self.REG_BUS] >> 3
        if converts_bus:
            bus_range_v = 32.0 if config & 0x2000 else 16.0
            bus_word = _clamp(round(min(self._battery_voltage_v, bus_range_v) / 4e-3), 0, 0x1FFF)
        shunt_value = _signed16(self._regs[self.REG_SHUNT])
        cal = self._regs[self.REG_CAL]
        overflow = False
        if cal:
            current = (shunt_value * cal) // 4096 if shunt_value >= 0 else \
                -((-shunt_value * cal) // 4096)
            power = abs(current) * bus_word // 5000
            if not -32768 <= current <= 32767 or power > 0xFFFF:
                overflow = True
                current = _clamp(current, -32768, 32767)
                power = min(power, 0xFFFF)
            self._regs[self.REG_CURRENT] = current & 0xFFFF
            self._regs[self.REG_POWER] = power
        else:
            # Without calibration the chip does no current or power maths.
            self._regs[self.REG_CURRENT] = 0
            self._regs[self.REG_POWER] = 0
        self._regs[self.REG_BUS] = (bus_word << 3) | 0x0002 | (0x0001 if overflow else 0)


class EmulatedPCA9685:
    """NXP PCA9685 seen from the bus: MODE1/2, 16 x LEDn ON/OFF, ALL_LED, PRE_SCALE.

    Device side: ``frequency_hz``, ``pulse_width_us(ch)``, ``is_sleeping``, ``outputs_running``.
    """

    MODE1, MODE2, PRE_SCALE = 0x00, 0x01, 0xFE
    LED0 = 0x06
    LED_LAST = 0x45
    ALL_LED = 0xFA
    RESTART, EXTCLK, AI, SLEEP = 0x80, 0x40, 0x20, 0x10
    OCH = 0x08  # MODE2: outputs change on ACK (1) or on STOP (0)

    def __init__(self, oscillator_hz: float = 25_000_000.0):
        self.oscillator_hz = oscillator_hz
        self._pointer = 0
        self._writing = False
        self._got_pointer = False
        self._pwm_written_since_start = False
        self._regs = bytearray(256)
        self._power_on_reset()

    def _power_on_reset(self) -> None:
        self._regs = bytearray(256)
        self._regs[self.MODE1] = 0x11            # SLEEP | ALLCALL
        self._regs[self.MODE2] = 0x04            # OUTDRV totem pole
        self._regs[0x02:0x06] = bytes([0xE2, 0xE4, 0xE8, 0xE0])  # sub-call and all-call addresses
        for ch in range(16):
            self._regs[self.LED0 + 4 * ch + 3] = 0x10  # LEDn_OFF_H: full off
        self._regs[self.PRE_SCALE] = 0x1E        # 200 Hz

    # --- device side -------------------------------------------------------------------------

    @property
    def is_sleeping(self) -> bool:
        return bool(self._regs[self.MODE1] & self.SLEEP)

    @property
    def prescale(self) -> int:
        return self._regs[self.PRE_SCALE]

    @property
    def frequency_hz(self) -> float:
        return self.oscillator_hz / (4096 * (self.prescale + 1))

    @property
    def outputs_running(self) -> bool:
        """PWM is being produced: awake, and not waiting for a RESTART after a sleep."""
        return not self.is_sleeping and not self._regs[self.MODE1] & self.RESTART

    def channel_counts(self, channel: int) -> tuple[int, int, bool, bool]:
        """(on_count, off_count, full_on, full_off) of a channel."""
        base = self.LED0 + 4 * channel
        on_l, on_h, off_l, off_h = self._regs[base:base + 4]
        return ((on_h & 0x0F) << 8 | on_l, (off_h & 0x0F) << 8 | off_l,
                bool(on_h & 0x10), bool(off_h & 0x10))

    def pulse_width_us(self, channel: int) -> float:
        """The high time per period on a channel's pin right now (0 when off or not running)."""
        if not 0 <= channel < 16:
            raise ValueError("channel must be 0..15")
        if not self.outputs_running:
            return 0.0
        on, off, full_on, full_off = self.channel_counts(channel)
        period_us = 1e6 / self.frequency_hz
        if full_off:  # full off wins over full on (datasheet)
            return 0.0
        if full_on:
            return period_us
        return ((off - on) % 4096) / 4096 * period_us

    def device_write(self, offset: int, data: bytes) -> None:
        self._regs[offset:offset + len(data)] = bytes(data)

    @_nothing_to_time
    def tick(self, ms: float) -> None:
        """Nothing to time: the oscillator start-up is instantaneous in this model."""

    # --- bus side ------------------------------------------------------------------------------

    def start_write(self) -> None:
        self._writing = True
        self._got_pointer = False
        self._pwm_written_since_start = False

    def rx(self, byte: int) -> None:
        byte &= 0xFF
        if not self._got_pointer:
            self._pointer = byte
            self._got_pointer = True
            return
        self._write(self._pointer, byte)
        self._advance()

    def start_read(self) -> None:
        self._writing = False

    def tx(self) -> int:
        reg = self._pointer
        if self.ALL_LED <= reg <= self.ALL_LED + 3 or self.LED_LAST < reg < self.ALL_LED:
            value = 0  # ALL_LED registers read zero; reserved ones answer nothing useful
        else:
            value = self._regs[reg]
        self._advance()
        return value

    def stop(self) -> None:
        self._writing = False
        if self._pwm_written_since_start and not self._regs[self.MODE2] & self.OCH:
            self._clear_restart()
        self._pwm_written_since_start = False

    # --- chip logic ----------------------------------------------------------------------------

    def _advance(self) -> None:
        if not self._regs[self.MODE1] & self.AI:
            return
        p = self._pointer
        if p == self.LED_LAST or p == self.PRE_SCALE or p == 0xFF:
            self._pointer = 0
        elif self.LED_LAST < p < self.ALL_LED:
            self._pointer = p  # reserved range: not part of either auto-increment loop
        else:
            self._pointer = p + 1

    def _write(self, reg: int, value: int) -> None:
        if reg == self.MODE1:
            self._write_mode1(value)
        elif reg == self.PRE_SCALE:
            if self.is_sleeping:  # writes are blocked while the oscillator runs
                self._regs[reg] = max(3, value)
        elif self.LED0 <= reg <= self.LED_LAST:
            if (reg - self.LED0) % 2:  # ON_H / OFF_H: bits 7..5 reserved
                value &= 0x1F
            self._regs[reg] = value
            self._pwm_register_written(reg - self.LED0)
        elif self.ALL_LED <= reg <= self.ALL_LED + 3:
            byte = reg - self.ALL_LED
            if byte % 2:
                value &= 0x1F
            for ch in range(16):
                self._regs[self.LED0 + 4 * ch + byte] = value
            self._pwm_register_written(byte)
        elif reg in (0x01, 0x02, 0x03, 0x04, 0x05):
            self._regs[reg] = value
        # 0x46..0xF9 reserved, 0xFF test mode: ignored.

    def _pwm_register_written(self, byte_in_channel: int) -> None:
        # A PWM register write also ends a pending RESTART: at the STOP when MODE2.OCH = 0, or
        # (modelled here) with the channel's last byte, OFF_H, when OCH = 1.
        self._pwm_written_since_start = True
        if self._regs[self.MODE2] & self.OCH and byte_in_channel % 4 == 3:
            self._clear_restart()

    def _clear_restart(self) -> None:
        if not self.is_sleeping:
            self._regs[self.MODE1] &= ~self.RESTART & 0xFF

    def _write_mode1(self, value: int) -> None:
        old = self._regs[self.MODE1]
        running_before = not old & self.SLEEP and not old & self.RESTART
        new = value & 0x7F
        # RESTART: writing 1 clears it (and restarts PWM); writing 0 leaves it as it was.
        restart = old & self.RESTART
        if value & self.RESTART and not new & self.SLEEP:
            restart = 0
        if new & self.SLEEP and not old & self.SLEEP and running_before:
            restart = self.RESTART  # going to sleep with PWM running: remember for restart
        # EXTCLK is sticky: only a power cycle or software reset clears it.
        new |= old & self.EXTCLK
        self._regs[self.MODE1] = new | restart
