"""General-purpose and advanced-control timers TIM1-TIM4 (RM0008 chapters 14 and 15).

The counter is computed from the time it last changed state (lazily): ``_sync`` walks forward
one update event at a time, transferring the preloaded ARR/PSC/CCRx and the repetition counter at
each, and setting UIF unless UDIS; UG re-initialises the counter and generates an update event
that sets UIF only while URS = 0 (RM0008 15.4.1, "URS"). Modelled: up/down edge-aligned
counting with the internal clock, encoder modes 1-3 driven by a plant position, input capture on
the pins' edges (CCRx latched, CCxIF / CCxOF), trigger mode started by another timer's TRGO
(MMS = enable), PWM mode 1/2 and forced outputs for the output level and the emitter envelope.
Not modelled: centre-aligned modes, output-compare flags in PWM (CCxIF on match), dead time, DMA
requests, external clock modes, the input filters' delay (8 clocks at most here: 111 ns).
"""

from __future__ import annotations

from kobot.emulator.stm32.cortex import TQ_HZ
from kobot.emulator.stm32.machine import FOREVER
from kobot.emulator.stm32.system import Periph

UIF = 1
CR1_CEN, CR1_UDIS, CR1_URS, CR1_OPM, CR1_DIR, CR1_ARPE = 1, 2, 4, 8, 16, 128


class Timer(Periph):
    poll_regs = (0x10,)
    #: CNT and SR are published to the machine as functions of time (see read32), so a loop
    #: that reads the time from a timer (the RnB's microsecond clock) runs without a Python call
    publishes = True

    def __init__(self, m, rcc, n: int, clock, advanced: bool = False, irq_up: int = 0,
                 irq_cc: int | None = None) -> None:
        super().__init__(m, rcc)
        self.n = n
        self.clock = clock
        self.advanced = advanced
        self.irq_up = irq_up
        self.irq_cc = irq_cc if irq_cc is not None else irq_up
        self.trigger_sources: dict[int, Timer] = {}
        self.pins: dict[int, tuple[str, int]] = {}
        self.gpio = {}
        self.envelope_trace: list | None = None  # (t, carrier on) for TIM1 CH1
        self.uev_count = 0
        self.reset("power_on")

    def reset(self, cause: str) -> None:
        self.m.invalidate(self)
        self.cr1 = self.cr2 = self.smcr = self.dier = self.sr = 0
        self.ccmr1 = self.ccmr2 = self.ccer = 0
        self.cnt = 0
        self.psc = self.psc_active = 0
        self.arr = self.arr_active = 0xFFFF
        self.rcr = self.rcr_active = 0
        self.rep = 0
        self.ccr = [0, 0, 0, 0]
        self.ccr_active = [0, 0, 0, 0]
        self.bdtr = 0
        self.t0 = self.m.t    # time of the last counter tick accounted
        self._ev = None
        self.encoder_pos = 0
        self._env = False
        if self.envelope_trace is not None:
            self._envelope()

    # ---------------------------------------------------------------- clocking
    def tim_hz(self) -> int:
        return self.rcc.tim_apb2_hz() if self.n == 1 else self.rcc.tim_apb1_hz()

    def _tick_tq(self) -> int:
        return TQ_HZ // self.tim_hz() * (self.psc_active + 1)

    def counting(self) -> bool:
        return self.cr1 & CR1_CEN and (self.smcr & 7) not in (1, 2, 3) and self.clocked()

    def rebase_clock(self) -> None:
        self._sync()
        self.m.invalidate(self)

    def _sync(self) -> None:
        """Bring the counter up to now."""
        t = self.m.t
        if not self.counting():
            self.t0 = t
            return
        while True:
            tick = self._tick_tq()
            if t - self.t0 < tick:
                return
            n = (t - self.t0) // tick
            down = bool(self.cr1 & CR1_DIR)
            to_wrap = (self.cnt + 1) if down else (self.arr_active - self.cnt + 1)
            if n < to_wrap:
                self.cnt = self.cnt - n if down else self.cnt + n
                self.t0 += n * tick
                return
            # overflow (or underflow) at tick ``to_wrap``
            self.t0 += to_wrap * tick
            self.cnt = self.arr_active if down else 0
            self._overflow()
            if not self.counting():
                self.t0 = t
                return
            # whole update periods with nothing preloaded to transfer: all alike, skip them
            if (self.rep == 0 and self.arr == self.arr_active and self.psc == self.psc_active
                    and self.rcr == self.rcr_active and self.ccr == self.ccr_active
                    and not self.cr1 & CR1_OPM):
                span = (self.arr_active + 1) * (self.rcr_active + 1 if self.advanced else 1)
                k = ((t - self.t0) // tick) // span - 1
                if k > 0:
                    self.t0 += k * span * tick
                    if not self.cr1 & CR1_UDIS:
                        self.uev_count += k
                        self.sr |= UIF
                        self._irq()

    def _overflow(self) -> None:
        if self.rep:
            self.rep -= 1
            return
        self._update_event(from_ug=False)
        if self.cr1 & CR1_OPM:
            self.cr1 &= ~CR1_CEN
            self._trgo_changed()

    def _update_event(self, from_ug: bool) -> None:
        if self.cr1 & CR1_UDIS:
            return
        self.uev_count += 1
        self.psc_active = self.psc
        self.arr_active = self.arr
        self.rcr_active = self.rcr
        self.rep = self.rcr if self.advanced else 0
        for ch in range(4):
            ccmr = self.ccmr1 if ch < 2 else self.ccmr2
            ocpe = ccmr >> (8 * (ch & 1) + 3) & 1
            if ocpe:
                self.ccr_active[ch] = self.ccr[ch]
        if not (from_ug and self.cr1 & CR1_URS):
            self.sr |= UIF
            self._irq()

    def _schedule(self) -> None:
        if self._ev:
            self._ev.cancel()
            self._ev = None
        if not self.counting() or not (self.dier & 1):
            return
        # next update event: counter wrap plus the remaining repetitions
        tick = self._tick_tq()
        down = bool(self.cr1 & CR1_DIR)
        to_wrap = (self.cnt + 1) if down else (self.arr_active - self.cnt + 1)
        ticks = to_wrap + self.rep * (self.arr_active + 1)
        self._ev = self.m.schedule(self.t0 + ticks * tick, self._on_event, in_run=True)

    def _on_event(self) -> None:
        self._ev = None
        self._sync()
        self._schedule()

    def _irq(self) -> None:
        up = bool(self.sr & self.dier & UIF)
        cc = bool(self.sr & self.dier & 0x1E)
        if self.irq_cc == self.irq_up:
            self.m.irq_level(self.irq_up, up or cc or bool(self.sr & self.dier & 0x40))
        else:
            self.m.irq_level(self.irq_up, up)
            self.m.irq_level(self.irq_cc, cc)

    # ---------------------------------------------------------------- slave / master modes
    def _trgo(self) -> bool:
        mms = (self.cr2 >> 4) & 7
        return mms == 1 and bool(self.cr1 & CR1_CEN)

    def _trgo_changed(self) -> None:
        for other in getattr(self.m.chip, "tim", {}).values():
            ts = (other.smcr >> 4) & 7
            if other.trigger_sources.get(ts) is self and (other.smcr & 7) == 6 and self._trgo():
                other._trigger()

    def _trigger(self) -> None:
        """Trigger mode: the counter starts (CEN set by hardware) at TRGI's rising edge."""
        self._sync()
        self.m.invalidate(self)
        if not self.cr1 & CR1_CEN:
            self.cr1 |= CR1_CEN
            self.t0 = self.m.t
        self.sr |= 0x40  # TIF
        self._irq()
        self._schedule()

    # ---------------------------------------------------------------- encoder (plant side)
    def set_encoder_position(self, edges: int) -> None:
        """The plant's quadrature position in edges (four per encoder line period). In
        encoder mode 3 each edge counts; in modes 1/2 only one input's edges (half)."""
        sms = self.smcr & 7
        old, self.encoder_pos = self.encoder_pos, edges
        self.m.invalidate(self)
        if sms not in (1, 2, 3) or not (self.cr1 & CR1_CEN) or not self.clocked():
            return
        delta = edges - old if sms == 3 else (edges // 2 - old // 2)
        if (self.ccer >> 1 & 1) ^ (self.ccer >> 5 & 1):
            delta = -delta  # one input inverted reverses the counting direction
        if delta == 0:
            return
        self.cr1 = (self.cr1 | CR1_DIR) if delta < 0 else (self.cr1 & ~CR1_DIR)
        period = self.arr_active + 1
        new = self.cnt + delta
        wraps = abs(new // period) if new < 0 else new // period
        self.cnt = new % period
        for _ in range(min(wraps, 2)):
            self._overflow()

    # ---------------------------------------------------------------- input capture
    def capture_edge(self, ch: int, level: int) -> None:
        """An edge on TIx (ch 0..3) reached the capture stage."""
        ccmr = self.ccmr1 if ch < 2 else self.ccmr2
        ccs = ccmr >> (8 * (ch & 1)) & 3
        if ccs != 1 or not self.ccer >> (4 * ch) & 1 or not self.clocked():
            return
        falling = self.ccer >> (4 * ch + 1) & 1
        if level != (0 if falling else 1):
            return
        self._sync()
        self.m.invalidate(self)
        self.ccr[ch] = self.cnt
        bit = 1 << (ch + 1)
        if self.sr & bit:
            self.sr |= 1 << (ch + 9)  # CCxOF
        self.sr |= bit
        self._irq()

    def _pin_changed(self, ch: int, level: int) -> None:
        self.capture_edge(ch, level)

    def attach_inputs(self) -> None:
        for ch, (port, pin) in self.pins.items():
            inp = self.gpio[port].inputs.get(pin)
            if inp is not None:
                inp.listeners.append(lambda lv, _ch=ch: self._pin_changed(_ch, lv))

    # ---------------------------------------------------------------- outputs
    def oc_mode(self, ch: int) -> int:
        ccmr = self.ccmr1 if ch < 2 else self.ccmr2
        return ccmr >> (8 * (ch & 1) + 4) & 7

    def duty(self, ch: int) -> float:
        """Fraction of the period the output is active (PWM modes) or 0/1 when forced."""
        mode = self.oc_mode(ch)
        if not self.ccer >> (4 * ch) & 1 or (self.advanced and not self.bdtr & 0x8000):
            return 0.0
        if mode == 4:
            return 0.0
        if mode == 5:
            return 1.0
        if mode not in (6, 7) or not self.cr1 & CR1_CEN:
            return 0.0
        period = self.arr_active + 1
        d = min(1.0, self.ccr_active[ch] / period)
        d = d if mode == 6 else 1.0 - d
        if self.ccer >> (4 * ch + 1) & 1:
            d = 1.0 - d
        return d

    def af_level(self, port: str, pin: int) -> int:
        for ch, (p, n) in self.pins.items():
            if (p, n) == (port, pin):
                self._sync()
                mode = self.oc_mode(ch)
                if mode in (6, 7):
                    active = self.cnt < self.ccr_active[ch]
                    return int(active if mode == 6 else not active)
                return int(mode == 5)
        return 0

    def carrier_on(self) -> bool:
        """TIM1 CH1 is toggling (PWM with a duty strictly between 0 and 1)."""
        d = self.duty(0)
        return 0.0 < d < 1.0

    def _envelope(self) -> None:
        on = self.carrier_on()
        if on != self._env:
            self._env = on
            if self.envelope_trace is not None:
                self.envelope_trace.append((self.m.t, on))

    # ---------------------------------------------------------------- registers
    def _wrap_t(self) -> int | None:
        """When the counter next overflows (the earliest UIF/CNT change not linear in time), or
        None when it does not count up on the internal clock."""
        if not self.counting() or self.cr1 & CR1_DIR:
            return None
        return self.t0 + (self.arr_active - self.cnt + 1) * self._tick_tq()

    def _publish(self, off: int) -> None:
        """CNT counts linearly and SR stays as it is until the next overflow, or until the
        model's state changes otherwise (a write, a capture or trigger edge, the encoder plant,
        a clock change: each invalidates)."""
        m = self.m
        wrap = self._wrap_t()
        if off == 0x24:
            if wrap is None:
                if not self.counting():
                    m.publish(self, off, self.cnt)
                return
            m.publish(self, off, self.cnt, valid_until=wrap, t0=self.t0, div=self._tick_tq(),
                      mask=0xFFFF)
        elif off == 0x10:
            if wrap is None and self.counting():
                return
            m.publish(self, off, self.sr, valid_until=wrap if wrap is not None else FOREVER)

    def read32(self, off: int) -> int:
        self._sync()
        if off in (0x10, 0x24):
            self._publish(off)
        if off == 0x00:
            return self.cr1
        if off == 0x04:
            return self.cr2
        if off == 0x08:
            return self.smcr
        if off == 0x0C:
            return self.dier
        if off == 0x10:
            return self.sr
        if off == 0x18:
            return self.ccmr1
        if off == 0x1C:
            return self.ccmr2
        if off == 0x20:
            return self.ccer
        if off == 0x24:
            return self.cnt
        if off == 0x28:
            return self.psc
        if off == 0x2C:
            return self.arr
        if off == 0x30 and self.advanced:
            return self.rcr
        if 0x34 <= off <= 0x40:
            ch = (off - 0x34) // 4
            ccmr = self.ccmr1 if ch < 2 else self.ccmr2
            if ccmr >> (8 * (ch & 1)) & 3:  # input: reading CCRx clears CCxIF
                self.m.invalidate(self)
                self.sr &= ~(1 << (ch + 1))
                self._irq()
                return self.ccr[ch]
            return self.ccr[ch]
        if off == 0x44 and self.advanced:
            return self.bdtr
        return 0

    def write32(self, off: int, v: int) -> None:
        self._sync()
        self.m.invalidate(self)
        trgo_before = self._trgo()
        if off == 0x00:
            was = self.cr1
            self.cr1 = v & 0x3FF
            if self.cr1 & CR1_CEN and not was & CR1_CEN:
                self.t0 = self.m.t
        elif off == 0x04:
            self.cr2 = v & 0xFF
        elif off == 0x08:
            self.smcr = v & 0xFFF7
        elif off == 0x0C:
            self.dier = v & 0x7FFF
        elif off == 0x10:
            self.sr &= v  # rc_w0
        elif off == 0x14:
            if v & 1:  # UG
                self.cnt = self.arr if self.cr1 & CR1_DIR else 0
                self.t0 = self.m.t
                self._update_event(from_ug=True)
            for ch in range(4):
                if v >> (ch + 1) & 1:
                    self.ccr[ch] = self.cnt
                    self.sr |= 1 << (ch + 1)
            if v & 0x40:
                self.sr |= 0x40
        elif off == 0x18:
            self.ccmr1 = v & 0xFFFF
        elif off == 0x1C:
            self.ccmr2 = v & 0xFFFF
        elif off == 0x20:
            self.ccer = v & 0x3FFF
        elif off == 0x24:
            self.cnt = v & 0xFFFF
            self.t0 = self.m.t
        elif off == 0x28:
            self.psc = v & 0xFFFF
        elif off == 0x2C:
            self.arr = v & 0xFFFF
            if not self.cr1 & CR1_ARPE:
                self.arr_active = self.arr
        elif off == 0x30 and self.advanced:
            self.rcr = v & 0xFF
        elif 0x34 <= off <= 0x40:
            ch = (off - 0x34) // 4
            ccmr = self.ccmr1 if ch < 2 else self.ccmr2
            if not ccmr >> (8 * (ch & 1)) & 3:
                self.ccr[ch] = v & 0xFFFF
                if not ccmr >> (8 * (ch & 1) + 3) & 1:
                    self.ccr_active[ch] = self.ccr[ch]
        elif off == 0x44 and self.advanced:
            self.bdtr = v & 0xFFFF
        self._irq()
        if self._trgo() != trgo_before:
            self._trgo_changed()
        self._schedule()
        if self.envelope_trace is not None:
            self._envelope()
        for ch, (port, pin) in self.pins.items():
            g = self.gpio.get(port)
            if g is not None and pin in g.lines:
                g.af_changed(pin)
