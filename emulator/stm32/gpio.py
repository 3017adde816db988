"""GPIO ports (RM0008 chapter 9) and the wires outside them.

A pin's level is what the port's configuration makes of its sources: the output data register
(general-purpose output), the alternate-function output of a peripheral (AF modes), and what is
outside: an open-drain ``Line`` shared with other devices (I2C: wired-AND with a pull-up) or an
``Input`` the plant drives (encoders, IR receivers)."""

from __future__ import annotations

from kobot.emulator.stm32.system import Periph


class Line:
    """An open-drain wire with a pull-up: high unless someone pulls it low. Every change is
    recorded (time, level) when ``trace`` is a list."""

    def __init__(self, m, name: str) -> None:
        self.m = m
        self.name = name
        self.pullers: dict[object, bool] = {}  # who -> pulling low
        self.level = 1
        self.trace: list | None = None
        self.listeners: list = []

    def pull(self, who, low: bool) -> None:
        if self.pullers.get(who, False) == low:
            return
        self.pullers[who] = low
        self._update()

    def _update(self) -> None:
        level = 0 if any(self.pullers.values()) else 1
        if level != self.level:
            self.level = level
            if self.trace is not None:
                self.trace.append((self.m.t, level))
            for fn in self.listeners:
                fn(level)


class Input:
    """A level the plant drives onto a pin (push-pull source outside the chip)."""

    def __init__(self, level: int = 1) -> None:
        self.value = level
        self.listeners: list = []

    def set(self, level: int) -> None:
        level = 1 if level else 0
        if level != self.value:
            self.value = level
            for fn in self.listeners:
                fn(level)


IN_ANALOG, IN_FLOATING, IN_PULL = 0, 1, 2
OUT_PP, OUT_OD, AF_PP, AF_OD = 0, 1, 2, 3


class GpioPort(Periph):
    def __init__(self, m, rcc, name: str, enable_bit: int) -> None:
        super().__init__(m, rcc)
        self.name = name
        self.clock = ("apb2enr", enable_bit)
        self.lines: dict[int, Line] = {}     # pin -> open-drain wire
        self.inputs: dict[int, Input] = {}   # pin -> plant-driven level
        self.af: dict[int, object] = {}      # pin -> peripheral with af_level(pin_id)
        self.listeners: list = []            # called after a change of ODR or configuration
        self.reset("power_on")

    def reset(self, cause: str) -> None:
        self.crl = self.crh = 0x44444444  # input floating
        self.odr = 0
        self.lckr = 0
        for pin in self.lines:
            self._drive_line(pin)

    # ---------------------------------------------------------------- configuration
    def config(self, pin: int) -> tuple[int, int]:
        cr = self.crl if pin < 8 else self.crh
        f = (cr >> (4 * (pin & 7))) & 0xF
        return f & 3, f >> 2  # MODE, CNF

    def is_output(self, pin: int) -> bool:
        return self.config(pin)[0] != 0

    def _own_drive(self, pin: int):
        """What this chip drives onto the pin: 0, 1 or None (released / input)."""
        mode, cnf = self.config(pin)
        if mode == 0:
            return None
        if cnf in (AF_PP, AF_OD):
            src = self.af.get(pin)
            v = src.af_level(self.name, pin) if src is not None else 0
        else:
            v = self.odr >> pin & 1
        if cnf in (OUT_OD, AF_OD):
            return 0 if v == 0 else None
        return v

    def _drive_line(self, pin: int) -> None:
        line = self.lines.get(pin)
        if line is not None:
            line.pull((self, pin), self._own_drive(pin) == 0)

    def af_changed(self, pin: int) -> None:
        """A peripheral's alternate-function output changed."""
        self._drive_line(pin)

    def level(self, pin: int) -> int:
        line = self.lines.get(pin)
        if line is not None:
            return line.level
        mode, cnf = self.config(pin)
        own = self._own_drive(pin)
        if own is not None:
            return own
        if mode == 0 and cnf == IN_ANALOG:
            return 0  # the Schmitt trigger is off: IDR reads 0
        inp = self.inputs.get(pin)
        if inp is not None:
            return inp.value
        if mode == 0 and cnf == IN_PULL:
            return self.odr >> pin & 1  # pull-up when ODR = 1, pull-down when 0
        return 1 if mode else 0  # an open-drain output released with nothing outside: floats

    def idr(self) -> int:
        """IDR: :meth:`level` of the 16 pins, inlined (the images read it every millisecond)."""
        lines, inputs, af, odr, name = self.lines, self.inputs, self.af, self.odr, self.name
        crl, crh = self.crl, self.crh
        v = 0
        for p in range(16):
            bit = 1 << p
            line = lines.get(p)
            if line is not None:
                if line.level:
                    v |= bit
                continue
            f = ((crl if p < 8 else crh) >> (4 * (p & 7))) & 0xF
            mode, cnf = f & 3, f >> 2
            if mode:  # an output: what the chip drives (_own_drive)
                if cnf in (AF_PP, AF_OD):
                    src = af.get(p)
                    own = src.af_level(name, p) if src is not None else 0
                else:
                    own = odr >> p & 1
                if cnf in (OUT_OD, AF_OD):
                    if own == 0:
                        continue
                elif own:
                    v |= bit
                    continue
                else:
                    continue
            elif cnf == IN_ANALOG:
                continue
            inp = inputs.get(p)
            if inp is not None:
                if inp.value:
                    v |= bit
            elif mode == 0 and cnf == IN_PULL:
                v |= odr & bit
            elif mode:
                v |= bit
        return v

    # ---------------------------------------------------------------- registers
    def read32(self, off: int) -> int:
        if off == 0x00:
            return self.crl
        if off == 0x04:
            return self.crh
        if off == 0x08:
            return self.idr()
        if off == 0x0C:
            return self.odr
        if off == 0x18:
            return self.lckr
        return 0

    def write32(self, off: int, v: int) -> None:
        old_odr, old_cr = self.odr, (self.crl, self.crh)
        if off == 0x00:
            self.crl = v
        elif off == 0x04:
            self.crh = v
        elif off == 0x0C:
            self.odr = v & 0xFFFF
        elif off == 0x10:  # BSRR: set wins over reset (RM0008 9.2.5)
            self.odr = (self.odr & ~(v >> 16) | v) & 0xFFFF
        elif off == 0x14:
            self.odr &= ~v & 0xFFFF
        elif off == 0x18:
            self.lckr = v & 0x1FFFF
        if self.odr != old_odr or (self.crl, self.crh) != old_cr:
            for pin in self.lines:
                self._drive_line(pin)
            for fn in self.listeners:
                fn()
