"""I2C1/I2C2 of the STM32F103 (RM0008 chapter 26), byte-timed.

The bus is modelled byte by byte with its timing (eight data clocks and one acknowledge clock
per byte at the master's SCL rate), not bit by bit; what matters at bit level is kept explicit:
where the peripheral holds SCL low (clock stretching, RM0008 26.3.2/26.3.3) and for how long.

Slave mode (I2C1 here): a modelled master calls ``bus_start``, ``bus_address``, ``bus_write``,
``bus_read``, ``bus_ack`` and ``bus_stop`` at the times its clock reaches them; the peripheral
answers and reports, through ``scl_hold_reason``, whether it is stretching SCL at that point,
and calls ``on_scl_release`` when the CPU's register access ends a stretch.

Master mode (I2C2 here): START/STOP/ACK/POS and DR drive device models attached with
``attach`` (they implement ``i2c_address(read) -> bool``, ``i2c_write(byte) -> bool``,
``i2c_read(ack_next) -> int``, ``i2c_stop()``), with SB, ADDR, TXE, BTF, RXNE timed from CCR.

The analog-filter BUSY lock-up of the errata (ES096 2.13.7) can be injected on either peripheral:
BUSY then stays set with both lines high, no START is generated (master) and no address is heard
(slave), SWRST and a peripheral or system reset leave it set, and only the errata's sequence clears
it: the lines driven low and high again as GPIO open-drain outputs (SDA low, SCL low, SCL high, SDA
high) followed by SWRST.

Where RM0008 does not settle what the silicon does, the model takes a :class:`Reading` (one
option per question, ``I2c.reading``), so that the firmware can be run under each in turn:

- ``addr_clear``: ADDR is "cleared by software reading SR1 register followed by reading SR2"
  (26.6.6). ``"seen"``: only when ADDR was already set at that SR1 read; ``"any"``: an SR2 read
  clears a set ADDR after any SR1 read since the last SR2 read, even one that did not see it.
- ``flush_dr_on_nack``: whether a byte waiting in DR when the master NACKs is dropped (True) or
  kept and sent first by the next read (False); 26.3.2 does not say.
- ``ninth_clock``: where in the ninth (acknowledge) clock ADDR, a transmitter's TXE/BTF after
  the master's ACK, and a receiver's RXNE/BTF rise: ``"start"`` (its falling edge before, when
  the ACK is about to be driven: the most time for the firmware), ``"sample"`` (the rising edge,
  where the ACK bit is sampled) or ``"end"`` (the falling edge that ends it: after the ACK, the
  least time). Figures 240-243 place EV1/EV2/EV3 "after A" without a clock edge.

Error injection (26.3.4) with :meth:`I2c.inject`: BERR (a spurious bus error: the flag alone, as
ES096 describes in master mode), a misplaced START or STOP (BERR, and in slave mode the transfer
is dropped and the lines released: a misplaced START waits for an address, a misplaced STOP acts
as a STOP; in master mode the state is not affected), ARLO (slave transmitter: the lines released,
back to idle; master: back to slave mode, the transfer abandoned). ``inject_on_byte`` schedules
one at the n-th byte the peripheral moves.
"""

from __future__ import annotations

from collections import deque

from kobot.emulator.stm32.fasthook import REG_HITS, REG_POLL
from kobot.emulator.stm32.gpio import Line
from kobot.emulator.stm32.i2c_defs import (
    ACK,
    ADD10,
    ADDR,
    ARLO,
    BERR,
    BTF,
    BUSY,
    DEFAULT_READING,
    INJECTIONS,
    MSL,
    PE,
    READINGS,
    RXNE,
    SB,
    SR1_ERRORS,
    START,
    STOP,
    STOPF,
    SWRST,
    TRA,
    TXE,
    Reading,
)
from kobot.emulator.stm32.i2c_master import MasterSide
from kobot.emulator.stm32.i2c_slave import SlaveSide
from kobot.emulator.stm32.mmio import FOREVER
from kobot.emulator.stm32.system import Periph

MASTER_LOG_LEN = 4096

__all__ = ["DEFAULT_READING", "INJECTIONS", "READINGS", "I2c", "Reading"]

_EV_BITS = SB | ADDR | ADD10 | STOPF | BTF  # the event interrupt's flags (ITEVTEN)
_BUF_BITS = TXE | RXNE                       # ... and the buffer ones (ITBUFEN)


class I2c(SlaveSide, MasterSide, Periph):
    poll_regs = (0x00, 0x14, 0x18)
    #: SR1 and CR1, answered by the C trampoline from the model's current values
    #: (``attach_c_regs``), with the spin bookkeeping in C as well (fast_block_hook.c), on both
    #: peripherals: I2C2, the RnB's sensor bus, whose master driver polls SR1 (and CR1 for a
    #: STOP) tens of thousands of times a second, and I2C1, the Pi's slave, whose SR1 the LLC's
    #: 1 ms idle poll and both images' interrupt handlers read
    C_REGS = ((0x00, REG_POLL), (0x14, REG_POLL | REG_HITS))

    def __init__(self, m, rcc, n: int, clock, port, scl: int, sda: int, irq_ev: int,
                 irq_er: int) -> None:
        super().__init__(m, rcc)
        self.n = n
        self.c_regs = self.C_REGS
        self.clock = clock
        self._clk_reg, self._clk_bit = clock  # the SR1/CR1 setters' clocked(), inline
        self.port = port
        self.scl_pin, self.sda_pin = scl, sda
        self.irq_ev, self.irq_er = irq_ev, irq_er
        self.scl = Line(m, f"I2C{n}_SCL")
        self.sda = Line(m, f"I2C{n}_SDA")
        port.lines[scl] = self.scl
        port.lines[sda] = self.sda
        port.af[scl] = self
        port.af[sda] = self
        self.bus_devices = None  # the slaves on the bus when this peripheral is master
        self.reading = DEFAULT_READING
        self.scl_period_tq = 0  # the external master's SCL period (slave mode), for ninth_clock
        self.busy_stuck = False
        self.injected: list[tuple[int, str, str]] = []  # (time, kind, mode at injection)
        self._inject_at: dict[int, str] = {}
        self.after_sr1_read = None
        self.bytes_moved = 0
        self._es096_seen: list[str] = []
        self.scl.listeners.append(lambda lv: self._line_seen("SCL", lv))
        self.sda.listeners.append(lambda lv: self._line_seen("SDA", lv))
        self.on_scl_release = None
        self.stretches: list[tuple[int, int, str]] = []  # (start, end, where)
        self.violations: list[tuple[int, str]] = []  # register rules of RM0008 broken
        #: the master's last START/RESTART/ADDR/STOP events (t, what), for a look in a debugger:
        #: bounded, as a swarm's sensor buses log some 1 700 a second per robot
        self.master_log: deque[tuple[int, str]] = deque(maxlen=MASTER_LOG_LEN)
        self.reset("power_on")

    # ---------------------------------------------------------------- SR1 and CR1 in C
    # The model keeps SR1 and CR1 in _sr1/_cr1; every change goes through the properties, which
    # publish the value to the trampoline's entries while the peripheral is clocked and no
    # test hook waits for an SR1 read. A read answered in C is counted there (hits, with the
    # OR of the values seen) and its side effects on the clear sequences (RM0008 26.6.6: SR1
    # then SR2 clears ADDR, SR1 then DR/CR1 clears SB, BTF, STOPF) are applied before the
    # model's next register access; only register accesses consult them.
    _sr1 = _cr1 = 0
    _sr1_e = _cr1_e = _c_region = None
    _c_hits_seen = 0
    _hook = None

    def attach_c_regs(self, entries, region) -> None:
        self._sr1_e, self._cr1_e, self._c_region = entries[0x14], entries[0x00], region
        for e in (self._sr1_e, self._cr1_e):
            e.valid_until, e.div, e.mask = FOREVER, 0, 0xFFFFFFFF
        self._c_hits_seen = self._sr1_e.hits
        self._c_publish()

    def _c_epoch(self) -> int:
        if self._hook is not None:
            return 0
        reg, bit = self.clock  # clocked(), inline: every SR1/CR1 change publishes
        return self._c_region.epoch if getattr(self.rcc, reg) >> bit & 1 else 0

    def _c_publish(self) -> None:
        if self._c_region is not None:
            ep = self._c_epoch()
            self._sr1_e.base, self._sr1_e.epoch = self._sr1, ep
            self._cr1_e.base, self._cr1_e.epoch = self._cr1, ep

    @property
    def sr1(self) -> int:
        return self._sr1

    @sr1.setter
    def sr1(self, v: int) -> None:
        self._sr1 = v
        e = self._sr1_e
        if e is not None:  # _c_epoch, inline (every flag change)
            e.base = v
            e.epoch = 0 if self._hook is not None or \
                not getattr(self.rcc, self._clk_reg) >> self._clk_bit & 1 \
                else self._c_region.epoch

    @property
    def cr1(self) -> int:
        return self._cr1

    @cr1.setter
    def cr1(self, v: int) -> None:
        self._cr1 = v
        e = self._cr1_e
        if e is not None:
            e.base = v
            e.epoch = 0 if self._hook is not None or \
                not getattr(self.rcc, self._clk_reg) >> self._clk_bit & 1 \
                else self._c_region.epoch

    @property
    def after_sr1_read(self):
        """Called once right after the next SR1 read (a test hook)."""
        return self._hook

    @after_sr1_read.setter
    def after_sr1_read(self, fn) -> None:
        self._hook = fn
        self._c_publish()

    # ---------------------------------------------------------------- state
    def reset(self, cause: str) -> None:
        if self._sr1_e is not None:  # reads before the reset: their flags go with it
            self._c_hits_seen = self._sr1_e.hits
            self._sr1_e.seen_or = 0
        self.cr1 = self.cr2 = self.oar1 = self.oar2 = 0
        self.sr1 = self.sr2 = 0
        self.ccr = 0
        self.trise = 2
        self.dr = None          # DR contents (None: empty)
        self.shift = None       # byte in the shift register (slave transmitter)
        self.rx_shift = None    # received byte waiting for DR (slave receiver, BTF)
        self.hold = None        # why SCL is held low now (None: released)
        self.hold_since = 0
        self.mode = "idle"      # idle | slave_rx | slave_tx | master
        self._sr1_read = False
        self._addr_sr1_read = False
        self._sr1_since_sr2 = False
        self._ev = None
        if self._ninth_ev is not None:
            self._ninth_ev.cancel()
        self._ninth_ev = None
        self.master_dev = None
        self.master_reading = False
        self.master_stop_pending = False
        self.master_nbytes_left = 0
        if self._stop_ev is not None:
            self._stop_ev.cancel()
        self._stop_ev = None
        self._start_after_stop = False
        if cause == "power_on":
            self.busy_stuck = False
        if self.busy_stuck:
            # ES096 2.13.7: "BUSY bit is cleared under reset, but it is set high again as soon
            # as the reset is released, because the analog filter output is still at low level"
            self.sr2 |= BUSY
        self._drive()
        self._irq()

    def _drive(self) -> None:
        self.port.af_changed(self.scl_pin)
        self.port.af_changed(self.sda_pin)

    def af_level(self, port: str, pin: int) -> int:
        """The peripheral's open-drain outputs: SCL low while stretching."""
        if pin == self.scl_pin:
            return 0 if self.hold is not None else 1
        return 1

    @property
    def flush_dr_on_nack(self) -> bool:
        return self.reading.flush_dr_on_nack

    @flush_dr_on_nack.setter
    def flush_dr_on_nack(self, flush: bool) -> None:
        from dataclasses import replace
        self.reading = replace(self.reading, flush_dr_on_nack=bool(flush))

    def _ninth_delay_tq(self) -> int:
        """From the start of the ninth clock to where this reading raises its flags."""
        return {"start": 0, "sample": self.scl_period_tq // 2,
                "end": self.scl_period_tq}[self.reading.ninth_clock]

    def _at_ninth(self, fn) -> None:
        """Run ``fn`` (the flags of an acknowledge phase) where the reading puts them."""
        d = self._ninth_delay_tq()
        if d <= 0:
            fn()
            return

        def fire():
            self._ninth_ev = None
            fn()
        self._ninth_ev = self.m.schedule(self.m.t + d, fire)

    def _flush_ninth(self) -> None:
        """A bus event comes before the pending acknowledge-phase flags would have: raise them."""
        ev = self._ninth_ev
        if ev is not None:
            self._ninth_ev = None
            ev.cancel()
            ev.fn()

    # ---------------------------------------------------------------- error injection
    def inject(self, kind: str) -> None:
        """A bus error of ``kind`` (INJECTIONS) now, with RM0008 26.3.4's consequences."""
        if kind not in INJECTIONS:
            raise ValueError(f"inject: {kind!r} is not one of {', '.join(INJECTIONS)}")
        if not self.enabled():
            return
        self._flush_ninth()
        mode = self.mode
        self.injected.append((self.m.t, kind, mode))
        slave = mode in ("slave_rx", "slave_tx") or (mode == "idle" and self.sr2 & BUSY)
        if kind == "berr" or (kind.startswith("misplaced") and mode == "master"):
            self.sr1 = self._sr1 | BERR  # master: "the lines are not released and the state of the
            self._irq()       # current transmission is not affected"
            return
        if kind == "arlo":
            self.sr1 = self._sr1 | ARLO
            if mode == "master":
                # back to slave mode (MSL cleared), the byte in progress abandoned
                if self._ev:
                    self._ev.cancel()
                self._ev_busy = False
                self.master_dev = None
                self.sr2 &= ~(MSL | TRA)
                self.mode = "idle"
                self.cr1 = self._cr1 & ~(START | STOP)
            elif mode == "slave_tx":
                self.shift = None  # the slave stops driving: the master reads 1s
                self.mode = "idle"
                self._hold(None)
            self._irq()
            return
        # a misplaced START or STOP in slave mode: data discarded, lines released
        if slave:
            self.sr1 = self._sr1 | BERR
            self.rx_shift = None
            if self.hold is not None:
                self._hold(None)
            if kind == "misplaced_stop":
                self.bus_stop()  # "the slave behaves like for a Stop condition"
            else:
                self.mode = "idle"  # "considers it is a restart and waits for an address"
                self.sr2 |= BUSY
            self._irq()

    def inject_on_byte(self, n: int, kind: str) -> None:
        """Inject ``kind`` when the peripheral has moved its n-th byte (counted from now)."""
        if kind not in INJECTIONS:
            raise ValueError(f"inject: {kind!r} is not one of {', '.join(INJECTIONS)}")
        self._inject_at[self.bytes_moved + n] = kind

    def _byte_moved(self) -> None:
        self.bytes_moved += 1
        self._byte_injection()

    def _byte_injection(self) -> None:
        """An injection ``inject_on_byte`` placed at the byte just moved."""
        kind = self._inject_at.pop(self.bytes_moved, None)
        if kind is not None:
            self.inject(kind)

    # ---------------------------------------------------------------- ES096 lock-up
    def inject_busy_lockup(self) -> None:
        """A glitch left the analog filter's output low: BUSY stays set on an idle bus."""
        self.busy_stuck = True
        self._es096_seen = []
        self.sr2 |= BUSY

    def _line_seen(self, which: str, level: int) -> None:
        if not self.busy_stuck:
            return
        step = f"{which}{'high' if level else 'low'}"
        want = ("SDAlow", "SCLlow", "SCLhigh", "SDAhigh")
        seen = self._es096_seen
        if len(seen) < 4 and step == want[len(seen)]:
            seen.append(step)
        elif step == want[0]:
            self._es096_seen = [step]

    # ---------------------------------------------------------------- interrupts
    def _irq(self) -> None:
        sr1, cr2 = self._sr1, self.cr2
        m = self.m
        # ITEVTEN (bit 9) with an event flag, or with ITBUFEN (bit 10) and a buffer flag;
        # ITERREN (bit 8) with an error flag. A low line that is already low is left alone:
        # irq_level(n, False) only writes the level byte (the I2C2 master polls: this is
        # nearly every call, and the polled sensor bus calls it tens of thousands of times
        # a second)
        if cr2 & 0x200 and (sr1 & _EV_BITS or (cr2 & 0x400 and sr1 & _BUF_BITS)):
            m.irq_level(self.irq_ev, True)
        elif m.level[16 + self.irq_ev]:
            m.irq_level(self.irq_ev, False)
        if cr2 & 0x100 and sr1 & SR1_ERRORS:
            m.irq_level(self.irq_er, True)
        elif m.level[16 + self.irq_er]:
            m.irq_level(self.irq_er, False)

    def _hold(self, why: str | None) -> None:
        if why == self.hold:
            return
        if why is None:
            self.stretches.append((self.hold_since, self.m.t, self.hold))
            self.hold = None
            self._drive()
            cb = self.on_scl_release
            if cb:
                cb()
        else:
            self.hold = why
            self.hold_since = self.m.t
            self._drive()

    # ---------------------------------------------------------------- registers
    def read(self, off: int, size: int) -> int:
        """Periph.read with clocked() inline (the sensor bus's driver reads all the time)."""
        reg, bit = self.clock
        if not getattr(self.rcc, reg) >> bit & 1:
            return 0
        return self.read32(off & ~3) >> (8 * (off & 3))

    def write(self, off: int, size: int, value: int) -> None:
        if size < 4:  # a byte or halfword lane: Periph's merge
            super().write(off, size, value)
            return
        reg, bit = self.clock
        if getattr(self.rcc, reg) >> bit & 1:
            self.write32(off & ~3, value & 0xFFFFFFFF)

    def _c_sr1_reads(self, e) -> None:
        """The SR1 reads the C trampoline answered since the last access, taken as if read
        here (an ADDR among them, too)."""
        self._c_hits_seen = e.hits
        self._sr1_read = True
        self._sr1_since_sr2 = True
        if e.seen_or & ADDR:
            self._addr_sr1_read = True
        e.seen_or = 0

    def read32(self, off: int) -> int:
        e = self._sr1_e
        if e is not None:
            if e.hits != self._c_hits_seen:  # the trampoline answered SR1 reads meanwhile
                self._c_sr1_reads(e)
            if off == 0x14 or off == 0x00:
                self._c_publish()  # after an invalidation: answered in C again from now
        if off == 0x10:  # DR and SR2 first: the registers Python answers most
            v = self.dr if self.dr is not None else 0
            if (self.mode in ("slave_rx", "master") or self.dr is not None) and \
                    (self._sr1 & RXNE or self.dr is not None):
                self.dr = None
                # RXNE cleared, BTF too after an SR1 read (one publish, not three)
                sr1 = self._sr1 & ~(RXNE | BTF if self._sr1_read else RXNE)
                if self.rx_shift is not None and self.mode == "master":
                    self.dr, self.rx_shift = self.rx_shift, None
                    self.sr1 = (sr1 | RXNE) & ~BTF  # the shift register's byte moves to DR
                    self._master_rx_next()
                else:
                    self.sr1 = sr1
                    if self.mode == "master" and self.master_dev is not None:
                        self._master_rx_next()
            self._release_check()
            self._irq()
            return v
        if off == 0x14:
            self._sr1_read = True
            self._sr1_since_sr2 = True
            if self._sr1 & ADDR:
                self._addr_sr1_read = True
            v = self._sr1
            hook = self._hook
            if hook is not None:  # (none: nothing to reset, SR1/CR1 were published above)
                self.after_sr1_read = None
                hook()  # e.g. an error raised between this read and the write that clears
            return v
        if off == 0x18:
            v = self.sr2
            armed = self._addr_sr1_read if self.reading.addr_clear == "seen" else \
                self._sr1_since_sr2
            self._sr1_since_sr2 = False
            if armed and self._sr1 & ADDR:  # SR1 then SR2 read clears ADDR
                self.sr1 = self._sr1 & ~ADDR
                self._addr_sr1_read = False
                self._release_check()
                if self.mode == "master" and self.master_reading:
                    self._master_rx_begin()
                self._irq()
            return v
        if off == 0x00:
            return self._cr1
        if off == 0x04:
            return self.cr2
        if off == 0x08:
            return self.oar1
        if off == 0x0C:
            return self.oar2
        if off == 0x1C:
            return self.ccr
        if off == 0x20:
            return self.trise
        return 0

    def write32(self, off: int, v: int) -> None:
        e = self._sr1_e
        if e is not None and e.hits != self._c_hits_seen:  # the trampoline answered SR1 reads
            self._c_sr1_reads(e)
        if off == 0x00:
            self._write_cr1(v)
        elif off == 0x10:
            self._write_dr(v)
        elif off == 0x04:
            self.cr2 = v & 0x1F3F
            self._irq()
        elif off == 0x08:
            self.oar1 = v & 0xC3FF
        elif off == 0x0C:
            self.oar2 = v & 0xFF
        elif off == 0x14:
            self.sr1 = self._sr1 & (v | ~SR1_ERRORS)  # error flags: rc_w0
            self._irq()
        elif off == 0x1C:
            if not self._cr1 & PE:
                self.ccr = v & 0xCFFF
        elif off == 0x20 and not self._cr1 & PE:
            self.trise = v & 0x3F

    def _software_reset(self) -> None:
        """CR1.SWRST: the peripheral's state machine and flags reset; BUSY stays with the
        ES096 lock-up unless its GPIO sequence was run first."""
        self.cr1 = SWRST
        stuck = self.busy_stuck and len(self._es096_seen) < 4
        self.sr1 = 0
        self.sr2 = BUSY if stuck else 0
        self.busy_stuck = stuck
        self.mode = "idle"
        self.dr = self.shift = self.rx_shift = None
        if self._ninth_ev is not None:
            self._ninth_ev.cancel()
            self._ninth_ev = None
        if self._ev:
            self._ev.cancel()
        self._ev_busy = False
        self.hold = None
        self._drive()
        self._irq()

    def _write_cr1(self, v: int) -> None:
        if v & SWRST:
            self._software_reset()
            return
        old = self._cr1
        if self._stop_ev is not None and (v ^ old) & 0xBFFF:
            # RM0008 26.6.1: no CR1 write while START/STOP/PEC are pending. What the
            # silicon does then is not documented: recorded, and a START waits for the STOP
            self.violations.append((self.m.t, "CR1 written while STOP pending"))
            if v & START and not old & START:
                self._start_after_stop = True
                v &= ~START
            v |= STOP
        self.cr1 = v & 0xBFFF
        if not v & PE:
            # PE = 0 resets the state machine but not BUSY's filter, nor SR bits (26.6.1)
            self.cr1 = self._cr1 & ~(START | STOP | ACK)
            self.mode = "idle" if self.mode != "master" else self.mode
            if self.hold:
                self.hold = None
                self._drive()
        if self._sr1_read and self._sr1 & STOPF:
            self.sr1 = self._sr1 & ~STOPF  # SR1 read then CR1 write clears STOPF
        self._sr1_read = False
        if self._cr1 & PE:
            self._master_cr1(v, old)
        self._irq()

    def _master_cr1(self, v: int, old: int) -> None:
        """START and STOP written to an enabled peripheral."""
        if v & START and not old & START:
            if self.mode != "master":
                self._master_start()
            elif not self._ev_busy and not (self.master_reading and self.master_dev):
                self.master_log.append((self.m.t, "RESTART"))
                self._master_after(0.25, self._sb)
            # else: a repeated start after the current byte (_finish_stop)
        # a STOP while a byte is being received comes after it (its ACK bit is a NACK)
        receiving = self.master_dev is not None and self.master_reading
        if v & STOP and not old & STOP and self.mode == "master" and not self._ev_busy and \
                not receiving:
            self._generate_stop()

    def _write_dr(self, v: int) -> None:
        if self._sr1 & SB and self._sr1_read:  # SR1 read then DR write clears SB
            self.sr1 = self._sr1 & ~SB
            self._sr1_read = False
            self._master_addr(v & 0xFF)
            self._irq()
            return
        self.dr = v & 0xFF
        self.sr1 = self._sr1 & ~(TXE | BTF if self._sr1_read else TXE)
        self._sr1_read = False
        if self.mode == "master" and not self._sr1 & ADDR:
            self._master_tx()
        self._release_check()
        self._irq()
