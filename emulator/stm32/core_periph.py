"""The Cortex-M3 System Control Space at 0xE000E000: SysTick, NVIC and SCB registers
(PM0056, the STM32F10xxx Cortex-M3 programming manual, chapter 4)."""

from __future__ import annotations

from kobot.emulator.stm32.cortex import EXC_PENDSV, EXC_SYSTICK, N_IRQ, TQ_HZ

CPUID_M3_R1P1 = 0x411FC231  # the F103's core revision (ES096: r1p1)


class _Observers(list):
    """NVIC write observers: while there are any, every SCS write goes to this model (the
    machine's C path applies ISER/ICER/IPR writes itself otherwise)."""

    def __init__(self, m) -> None:
        super().__init__()
        self.m = m

    def append(self, fn) -> None:
        super().append(fn)
        self.m.scs_slow_path(True)


class Scs:
    #: the C path of the machine applies NVIC enable/priority writes (kobot_scs_write)
    c_scs = True
    #: enabling or masking an interrupt changes no status flag a loop could be spinning on
    ends_spins = False

    # CCR lives in the machine's C structure (the exception model reads STKALIGN there)
    ccr = property(lambda self: self.m._st.ccr, lambda self, v: setattr(self.m._st, "ccr", v))

    def __init__(self, m) -> None:
        self.m = m
        self.nvic_observers: list = _Observers(m)  # fn(t, enabled, first_irq, bits) on ISER/ICER
        self.reset("power_on")

    def reset(self, cause: str) -> None:
        self.st_ctrl = 0
        self.st_load = 0
        self.st_val_anchor = 0     # VAL at st_t0
        self.st_t0 = 0
        self.st_event = None
        self.st_countflag = 0
        self.aircr_prigroup = 0
        self.scr = 0
        # r1p1: STKALIGN resets to 0 (4-byte frame alignment); r2p0 made it 1 (PM0056 4.4.8)
        self.ccr = 0
        self.shpr = bytearray(12)
        self.hfsr = 0
        self.cfsr = 0

    # ------------------------------------------------------------------ SysTick
    def _st_tq_per_count(self) -> int:
        div = 1 if self.st_ctrl & 4 else 8  # CLKSOURCE: processor clock, or HCLK/8
        return TQ_HZ // self.m.sysclk_hz * div

    def _st_val(self) -> int:
        if not self.st_ctrl & 1:
            return self.st_val_anchor
        counts = (self.m.t - self.st_t0) // self._st_tq_per_count()
        v = self.st_val_anchor
        if counts <= v:
            return v - counts
        period = self.st_load + 1
        return self.st_load - ((counts - v - 1) % period) if period else 0

    def _st_arm(self) -> None:
        if self.st_event:
            self.st_event.cancel()
            self.st_event = None
        if not self.st_ctrl & 1:
            return
        v = self._st_val()
        self.st_val_anchor = v
        self.st_t0 = self.m.t
        # the counter reaches 0 after v counts (when v == 0 it reloads at the next count)
        counts = v if v else self.st_load + 1
        if counts == 0:
            return
        self.st_event = self.m.schedule(self.m.t + counts * self._st_tq_per_count(), self._st_wrap,
                                        in_run=True)

    def _st_wrap(self) -> None:
        m = self.m
        t = m._st.t  # the wrap's time (m.t, without the property: every millisecond)
        self.st_event = None
        self.st_val_anchor = 0
        self.st_t0 = t
        self.st_countflag = 1
        if self.st_ctrl & 2:
            m.set_pending(EXC_SYSTICK)
        if self.st_load:
            # next wrap: reload at the next count, then LOAD counts down to 0
            self.st_event = m.schedule(t + (self.st_load + 1) * self._st_tq_per_count(),
                                       self._st_wrap, in_run=True)
            self._wrap_anchor_pending = True

    def rebase_clock(self) -> None:
        if self.st_ctrl & 1:
            self.st_val_anchor = self._st_val()
            self.st_t0 = self.m.t

    # ------------------------------------------------------------------ registers
    def read(self, off: int, size: int) -> int:
        m = self.m
        if size != 4:
            if 0x400 <= off < 0x400 + 16 + N_IRQ:  # NVIC_IPR byte access
                return m.prio[16 + off - 0x400] if size == 1 else self._ipr_word(off & ~3)
            if 0xD18 <= off < 0xD24:
                return self.shpr[off - 0xD18]
            word = self.read(off & ~3, 4)
            return word >> (8 * (off & 3))
        if off == 0x010:
            v = self.st_ctrl | (self.st_countflag << 16)
            self.st_countflag = 0  # COUNTFLAG clears on read
            return v
        if off == 0x014:
            return self.st_load
        if off == 0x018:
            return self._st_val()
        if off == 0x01C:
            return 0x4000_0000 | 9000  # CALIB: NOREF, TENMS for 9 MHz (HCLK/8 at 72 MHz)
        if 0x100 <= off < 0x120 or 0x180 <= off < 0x1A0:
            base = (off & 0x1F) // 4 * 32
            return self._bits(m.enabled, base)
        if 0x200 <= off < 0x220 or 0x280 <= off < 0x2A0:
            return self._bits(m.pending, (off & 0x1F) // 4 * 32)
        if 0x300 <= off < 0x320:
            base = (off & 0x1F) // 4 * 32
            act = set(m.active)
            return sum(1 << k for k in range(32) if base + k < N_IRQ and 16 + base + k in act)
        if 0x400 <= off < 0x400 + 16 + N_IRQ:
            return self._ipr_word(off)
        if off == 0xD00:
            return CPUID_M3_R1P1
        if off == 0xD04:  # ICSR
            v = m.ipsr
            pend = m._best_pending(need_enabled=False)
            if pend:
                v |= pend << 12
            if any(m.pending[16:]):
                v |= 1 << 22
            if m.pending[EXC_PENDSV]:
                v |= 1 << 28
            if m.pending[EXC_SYSTICK]:
                v |= 1 << 26
            return v
        if off == 0xD08:
            return m.vtor
        if off == 0xD0C:
            return 0xFA05_0000 | (m.prigroup << 8)
        if off == 0xD10:
            return self.scr
        if off == 0xD14:
            return self.ccr
        if 0xD18 <= off < 0xD24:
            s = off - 0xD18
            return int.from_bytes(self.shpr[s:s + 4], "little")
        if off == 0xD28:
            return self.cfsr
        if off == 0xD2C:
            return self.hfsr
        return 0

    def _ipr_word(self, off: int) -> int:
        n = 16 + (off & ~3) - 0x400
        return int.from_bytes(bytes(self.m.prio[n + k] if n + k < len(self.m.prio) else 0
                                    for k in range(4)), "little")

    def _bits(self, arr, base: int) -> int:
        return sum(1 << k for k in range(32) if base + k < N_IRQ and arr[16 + base + k])

    def write(self, off: int, size: int, value: int) -> None:
        self._write(off, size, value)
        # enables, priorities, pending bits: look before going on, if anything is pending
        # that the write may have made takeable (a run that stops needlessly costs a restart)
        if any(self.m.pending):
            self.m.request_check()

    def _write(self, off: int, size: int, value: int) -> None:
        m = self.m
        if 0x400 <= off < 0x400 + N_IRQ:  # NVIC_IPR: 4 implemented bits per field
            for k in range(size):
                if off - 0x400 + k < N_IRQ:
                    m.prio[16 + off - 0x400 + k] = (value >> (8 * k)) & 0xF0
            return
        if 0xD18 <= off < 0xD24:
            for k in range(size):
                s = off - 0xD18 + k
                self.shpr[s] = (value >> (8 * k)) & 0xF0
                m.prio[4 + s] = self.shpr[s]  # SHPR1 byte 0 is MemManage (exception 4)
            return
        if size != 4:
            return
        if off == 0x010:
            was = self.st_ctrl
            if was & 1:
                self.st_val_anchor = self._st_val()
                self.st_t0 = m.t
            self.st_ctrl = value & 7
            if (was ^ self.st_ctrl) & 5:
                self._st_arm()
        elif off == 0x014:
            self.st_load = value & 0xFFFFFF
        elif off == 0x018:
            # any write clears VAL and COUNTFLAG; the counter reloads from LOAD at the next count
            self.st_val_anchor = 0
            self.st_t0 = m.t
            self.st_countflag = 0
            self._st_arm()
        elif 0x100 <= off < 0x120:
            self._set_bits(m.enabled, (off & 0x1F) // 4 * 32, value, 1)
            for fn in self.nvic_observers:
                fn(m.t, True, (off & 0x1F) // 4 * 32, value)
        elif 0x180 <= off < 0x1A0:
            self._set_bits(m.enabled, (off & 0x1F) // 4 * 32, value, 0)
            for fn in self.nvic_observers:
                fn(m.t, False, (off & 0x1F) // 4 * 32, value)
        elif 0x200 <= off < 0x220:
            self._set_bits(m.pending, (off & 0x1F) // 4 * 32, value, 1)
        elif 0x280 <= off < 0x2A0:
            self._set_bits(m.pending, (off & 0x1F) // 4 * 32, value, 0)
            m.relatch_irqs()  # a line still high re-pends at once
        elif off == 0xD04:  # ICSR
            if value & (1 << 28):
                m.set_pending(EXC_PENDSV)
            if value & (1 << 27):
                m.clear_pending(EXC_PENDSV)
            if value & (1 << 26):
                m.set_pending(EXC_SYSTICK)
            if value & (1 << 25):
                m.clear_pending(EXC_SYSTICK)
            if value & (1 << 31):
                m.set_pending(2)
        elif off == 0xD08:
            m.vtor = value & 0x3FFFFF80
        elif off == 0xD0C:  # AIRCR: only with VECTKEY
            if value >> 16 == 0x05FA:
                m.prigroup = (value >> 8) & 7
                if value & 4:  # SYSRESETREQ
                    m.schedule(m.t, lambda: m.reset("software"))
                    m.request_check()
        elif off == 0xD10:
            self.scr = value & 0x16
        elif off == 0xD14:
            self.ccr = value & 0x31B
        elif off == 0xD28:
            self.cfsr &= ~value
        elif off == 0xD2C:
            self.hfsr &= ~value

    @staticmethod
    def _set_bits(arr, base: int, value: int, level: int) -> None:
        value &= 0xFFFFFFFF
        while value:
            k = (value & -value).bit_length() - 1
            value &= value - 1
            if base + k < N_IRQ:
                arr[16 + base + k] = level
