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


class PinMap(dict):
    """pin -> source, counting the changes of which pins it holds (``version``): the port's
    IDR plan (:meth:`GpioPort.idr`) is made again after one."""

    version = 0

    def __setitem__(self, pin, value) -> None:
        if pin not in self:
            self.version += 1
        super().__setitem__(pin, value)

    def __delitem__(self, pin) -> None:
        self.version += 1
        super().__delitem__(pin)

    def pop(self, *args):
        self.version += 1
        return super().pop(*args)

    def popitem(self):
        self.version += 1
        return super().popitem()

    def clear(self) -> None:
        self.version += 1
        super().clear()

    def setdefault(self, pin, default=None):
        if pin not in self:
            self.version += 1
        return super().setdefault(pin, default)

    def update(self, *args, **kw) -> None:
        self.version += 1
        super().update(*args, **kw)

    def __ior__(self, other):
        self.update(other)
        return self


class GpioPort(Periph):
    def __init__(self, m, rcc, name: str, enable_bit: int) -> None:
        super().__init__(m, rcc)
        self.name = name
        self.clock = ("apb2enr", enable_bit)
        self.lines: dict[int, Line] = PinMap()     # pin -> open-drain wire
        self.inputs: dict[int, Input] = PinMap()   # pin -> plant-driven level
        self.af: dict[int, object] = PinMap()      # pin -> peripheral with af_level(pin_id)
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
        """IDR: :meth:`level` of the 16 pins (the images read it every millisecond), from a plan
        of the pins made once per configuration (CRL/CRH and which pins have a line, an input
        or an alternate-function source): the levels themselves are read every time."""
        lines, inputs = self.lines, self.inputs
        key = (self.crl, self.crh, lines.version, inputs.version, self.af.version)
        plan = self._idr_plan if key == self._idr_key else self._make_idr_plan(key)
        odr_mask, line_pins, in_pins, od_in_pins, af_pins = plan
        odr = self.odr
        v = odr & odr_mask
        for p in line_pins:
            if lines[p].level:
                v |= 1 << p
        for p in in_pins:
            if inputs[p].value:
                v |= 1 << p
        for p in od_in_pins:  # an open-drain output released: what is outside
            if odr >> p & 1 and inputs[p].value:
                v |= 1 << p
        if af_pins:
            af, name = self.af, self.name
            for p, od in af_pins:
                src = af.get(p)
                own = src.af_level(name, p) if src is not None else 0
                if od:
                    if own == 0:
                        continue
                    inp = inputs.get(p)
                    if inp is None or inp.value:
                        v |= 1 << p
                elif own:
                    v |= 1 << p
        return v

    _idr_key = None
    _idr_plan = None

    def _make_idr_plan(self, key):
        """(ODR mask, line pins, input pins, open-drain output pins with an input, AF pins and
        whether each is open-drain): :meth:`level`'s cases, sorted once."""
        lines, inputs = self.lines, self.inputs
        odr_mask = 0
        line_pins, in_pins, od_in_pins, af_pins = [], [], [], []
        for p in range(16):
            if p in lines:
                line_pins.append(p)
                continue
            mode, cnf = self.config(p)
            if mode:  # an output: what the chip drives (_own_drive)
                if cnf in (AF_PP, AF_OD):
                    af_pins.append((p, cnf == AF_OD))
                elif cnf == OUT_PP:
                    odr_mask |= 1 << p
                elif p in inputs:  # OUT_OD: low, or released to what is outside
                    od_in_pins.append(p)
                else:
                    odr_mask |= 1 << p  # released with nothing outside: floats high
            elif cnf == IN_ANALOG:
                continue  # the Schmitt trigger is off: 0
            elif p in inputs:
                in_pins.append(p)
            elif cnf == IN_PULL:
                odr_mask |= 1 << p  # pull-up when ODR = 1, pull-down when 0
        plan = (odr_mask, tuple(line_pins), tuple(in_pins), tuple(od_in_pins), tuple(af_pins))
        self._idr_key, self._idr_plan = key, plan
        return plan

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
