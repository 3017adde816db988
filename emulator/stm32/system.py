"""RCC, FLASH interface, PWR, EXTI, AFIO and IWDG of the STM32F103 (RM0008 chapters 3, 5, 7,
9, 10 and 19)."""

from __future__ import annotations

from kobot.emulator.stm32.cortex import EXC_NMI, TQ_HZ

HSI_HZ = 8_000_000
CIR_CSSF = 1 << 7   # RCC_CIR: clock security system interrupt flag (RM0008 7.3.3)
CIR_CSSC = 1 << 23  # RCC_CIR: its clear bit

# RCC_CSR reset flags
CSR_LSION, CSR_LSIRDY, CSR_RMVF = 1 << 0, 1 << 1, 1 << 24
CSR_PINRSTF, CSR_PORRSTF, CSR_SFTRSTF = 1 << 26, 1 << 27, 1 << 28
CSR_IWDGRSTF, CSR_WWDGRSTF, CSR_LPWRRSTF = 1 << 29, 1 << 30, 1 << 31
_CAUSE_FLAGS = {
    "power_on": CSR_PORRSTF | CSR_PINRSTF,
    "pin": CSR_PINRSTF,
    # An internal reset source pulls NRST low for >= 20 us (RM0008 7.1.1, figure 8), so the pin
    # flag comes with it: see README "ambiguities".
    "software": CSR_SFTRSTF | CSR_PINRSTF,
    "watchdog": CSR_IWDGRSTF | CSR_PINRSTF,
    "brown_out": CSR_PORRSTF | CSR_PINRSTF,
}


class Periph:
    """A register block. ``clock`` names the RCC enable bit gating it: with the clock off,
    writes are ignored and reads return 0 (the bus interface is not clocked)."""

    clock: tuple[str, int] | None = None

    def __init__(self, m, rcc=None) -> None:
        self.m = m
        self.rcc = rcc

    def clocked(self) -> bool:
        if self.clock is None or self.rcc is None:
            return True
        reg, bit = self.clock
        return bool(getattr(self.rcc, reg) >> bit & 1)

    def read(self, off: int, size: int) -> int:
        clock, rcc = self.clock, self.rcc
        if clock is not None and rcc is not None and not getattr(rcc, clock[0]) >> clock[1] & 1:
            return 0  # clocked(), inline: every register access
        v = self.read32(off & ~3)
        return v >> (8 * (off & 3))

    def write(self, off: int, size: int, value: int) -> None:
        clock, rcc = self.clock, self.rcc
        if clock is not None and rcc is not None and not getattr(rcc, clock[0]) >> clock[1] & 1:
            return
        if size < 4:  # a byte or halfword write lands in its lane (the APB bridge replicates)
            shift = 8 * (off & 3)
            mask = ((1 << (8 * size)) - 1) << shift
            old = self.read32(off & ~3) if size < 4 else 0
            value = (old & ~mask) | ((value << shift) & mask)
        self.write32(off & ~3, value & 0xFFFFFFFF)

    def read32(self, off: int) -> int:
        return 0

    def write32(self, off: int, value: int) -> None:
        pass

    def reset(self, cause: str) -> None:
        pass


class Rcc(Periph):
    poll_regs = (0x00, 0x04)
    def __init__(self, m, hse_hz: int | None = 8_000_000, hse_startup_s: float = 2e-3,
                 pll_lock_s: float = 200e-6) -> None:
        super().__init__(m)
        self.hse_hz = hse_hz
        self.hse_startup_s = hse_startup_s
        self.pll_lock_s = pll_lock_s
        self.csr_flags = CSR_PORRSTF | CSR_PINRSTF
        self.resettable: dict[tuple[str, int], object] = {}
        self.reset("power_on")

    def reset(self, cause: str) -> None:
        self.csr_flags |= _CAUSE_FLAGS.get(cause, 0)
        self.cr = 0x0000_0083  # HSION, HSIRDY, HSITRIM = 16
        self.cfgr = 0
        self.cir = 0
        self.apb2rstr = self.apb1rstr = 0
        self.ahbenr = 0x14  # SRAM and FLITF clocks on
        self.apb2enr = self.apb1enr = 0
        self.bdcr = 0
        self.csr_lsi = 0
        self._hse_ev = self._pll_ev = self._lsi_ev = None

    # ---------------------------------------------------------------- clock tree
    def pll_hz(self) -> int:
        mul = min(((self.cfgr >> 18) & 0xF) + 2, 16)
        if self.cfgr & (1 << 16):
            src = (self.hse_hz or 0) // (2 if self.cfgr & (1 << 17) else 1)
        else:
            src = HSI_HZ // 2
        return src * mul

    def sysclk_hz(self) -> int:
        sws = (self.cfgr >> 2) & 3
        if sws == 1:
            return self.hse_hz or HSI_HZ
        if sws == 2:
            return self.pll_hz()
        return HSI_HZ

    def hclk_hz(self) -> int:
        hpre = (self.cfgr >> 4) & 0xF
        div = 1 if hpre < 8 else (2, 4, 8, 16, 64, 128, 256, 512)[hpre - 8]
        return self.sysclk_hz() // div

    def _apb_div(self, field: int) -> int:
        return 1 if field < 4 else (2, 4, 8, 16)[field - 4]

    def pclk1_hz(self) -> int:
        if self._clk_cache[0] != (self.cfgr, self.hse_hz):
            self._refresh_cache()
        return self._clk_cache[3]

    def _pclk1_hz(self) -> int:
        return self.hclk_hz() // self._apb_div((self.cfgr >> 8) & 7)

    def pclk2_hz(self) -> int:
        return self.hclk_hz() // self._apb_div((self.cfgr >> 11) & 7)

    def tim_apb1_hz(self) -> int:
        if self._clk_cache[0] != (self.cfgr, self.hse_hz):
            self._refresh_cache()
        return self._clk_cache[1]

    def tim_apb2_hz(self) -> int:
        if self._clk_cache[0] != (self.cfgr, self.hse_hz):
            self._refresh_cache()
        return self._clk_cache[2]

    _clk_cache = (None, 0, 0, 0)

    def _refresh_cache(self) -> None:
        """The clocks that the timers and I2C ask for on every access, per CFGR (and crystal)."""
        d1 = self._apb_div((self.cfgr >> 8) & 7)
        d2 = self._apb_div((self.cfgr >> 11) & 7)
        pclk1 = self._pclk1_hz()
        self._clk_cache = ((self.cfgr, self.hse_hz), pclk1 * (1 if d1 == 1 else 2),
                           self.pclk2_hz() * (1 if d2 == 1 else 2), pclk1)

    def adc_hz(self) -> int:
        return self.pclk2_hz() // (2, 4, 6, 8)[(self.cfgr >> 14) & 3]

    # ---------------------------------------------------------------- registers
    def read32(self, off: int) -> int:
        return {0x00: self.cr, 0x04: self.cfgr, 0x08: self.cir, 0x0C: self.apb2rstr,
                0x10: self.apb1rstr, 0x14: self.ahbenr, 0x18: self.apb2enr,
                0x1C: self.apb1enr, 0x20: self.bdcr,
                0x24: self.csr_flags | self.csr_lsi}.get(off, 0)

    def write32(self, off: int, v: int) -> None:
        m = self.m
        m.invalidate()  # enables, resets and prescalers change what other blocks read
        if off == 0x00:
            old = self.cr
            rw = (1 << 0) | (0x1F << 3) | (1 << 16) | (1 << 18) | (1 << 19) | (1 << 24)
            new = (old & ~rw) | (v & rw)
            if (self.cfgr >> 2) & 3 == 0:
                new |= 1  # HSI cannot be stopped while it clocks the system
            if (self.cfgr >> 2) & 3 == 2:
                new |= 1 << 24  # nor the PLL
            self.cr = new
            if new & (1 << 16) and not old & (1 << 16) and self.hse_hz:
                self._hse_ev = m.schedule(m.after_s(self.hse_startup_s), self._hse_ready)
            if not new & (1 << 16):
                self.cr &= ~(1 << 17)
                if self._hse_ev:
                    self._hse_ev.cancel()
            if new & (1 << 24) and not old & (1 << 24):
                self._pll_ev = m.schedule(m.after_s(self.pll_lock_s), self._pll_ready)
            if not new & (1 << 24):
                self.cr &= ~(1 << 25)
                if self._pll_ev:
                    self._pll_ev.cancel()
        elif off == 0x04:
            old_sys = self.sysclk_hz()
            sws = (self.cfgr >> 2) & 3
            # PLL source and multiplier are writable only while the PLL is off
            keep = 0
            if self.cr & (1 << 24):
                keep = 0x3F << 16
            self.cfgr = (self.cfgr & (keep | 0xC)) | (v & ~(keep | 0xC) & 0x07FFFFF3)
            sw = v & 3
            ready = {0: True, 1: bool(self.cr & (1 << 17)), 2: bool(self.cr & (1 << 25))}
            ok = ready.get(sw, False)
            sws = sw if ok else sws
            self.cfgr = (self.cfgr & ~0xC) | (sws << 2)
            if self.hclk_hz() != m.sysclk_hz or self.sysclk_hz() != old_sys:
                m.set_sysclk(self.hclk_hz())
        elif off == 0x08:
            # RCC_CIR (RM0008 7.3.3): interrupt enables (LSI..PLL RDYIE, bits 8-12) read/write;
            # CSSC (bit 23) clears CSSF, which holds the NMI while set; the ready flags' clear
            # bits (16-20) clear their flags. CSSF itself is read-only.
            self.cir = (self.cir & ~0x1F00) | (v & 0x1F00)
            self.cir &= ~((v >> 16) & 0x1F)
            if v & CIR_CSSC:
                self.cir &= ~CIR_CSSF
                m.level[EXC_NMI] = 0
                m.clear_pending(EXC_NMI)
        elif off == 0x0C:
            self._apply_resets("apb2rstr", self.apb2rstr, v)
            self.apb2rstr = v
        elif off == 0x10:
            self._apply_resets("apb1rstr", self.apb1rstr, v)
            self.apb1rstr = v
        elif off == 0x14:
            self.ahbenr = v & 0x557
        elif off == 0x18:
            self.apb2enr = v & 0x38FFFD
        elif off == 0x1C:
            self.apb1enr = v & 0x3AFEC9FF
        elif off == 0x20:
            self.bdcr = v
        elif off == 0x24:
            if v & CSR_RMVF:
                self.csr_flags = 0
            if v & CSR_LSION and not self.csr_lsi & CSR_LSION:
                self.csr_lsi |= CSR_LSION
                self._lsi_ev = m.schedule(m.after_s(85e-6), self._lsi_ready)
            elif not v & CSR_LSION and not m_iwdg_running(m):
                self.csr_lsi = 0

    def _apply_resets(self, reg: str, old: int, new: int) -> None:
        for bit in range(32):
            if new >> bit & 1 and not old >> bit & 1:
                p = self.resettable.get((reg, bit))
                if p is not None:
                    p.reset("peripheral")

    def fail_hse(self) -> None:
        """The crystal stops (and stays dead: a later boot finds no HSE). Clock security system,
        RM0008 7.2.7: with CSSON set and the HSE ready, the HSE is switched off; if it clocked
        the system, directly or through the PLL, SYSCLK switches to the HSI (SW and SWS read 00)
        and the PLL fed by it is disabled; CSSF is set and raises the NMI, which is taken again
        and again until CSSC clears the flag. Without CSSON the system just loses its clock
        source (here: it keeps running on what the model last had; RM0008 does not say what the
        core does without a clock). Not modelled: the clock-failure event on TIM1's break input."""
        m = self.m
        self.hse_hz = None
        if self._hse_ev:
            self._hse_ev.cancel()
        if not (self.cr & (1 << 19) and self.cr & (1 << 17)):
            self.cr &= ~(1 << 17)
            return
        sws = (self.cfgr >> 2) & 3
        via_pll = sws == 2 and self.cfgr & (1 << 16)
        self.cr &= ~((1 << 16) | (1 << 17))
        if sws == 1 or via_pll:
            self.cfgr &= ~0xF  # SW = SWS = HSI
            if via_pll:
                self.cr &= ~((1 << 24) | (1 << 25))
                if self._pll_ev:
                    self._pll_ev.cancel()
            m.set_sysclk(self.hclk_hz())
        self.cir |= CIR_CSSF
        m.level[EXC_NMI] = 1
        m.set_pending(EXC_NMI)

    def _hse_ready(self) -> None:
        if self.cr & (1 << 16):
            self.cr |= 1 << 17

    def _pll_ready(self) -> None:
        if self.cr & (1 << 24):
            self.cr |= 1 << 25

    def _lsi_ready(self) -> None:
        self.csr_lsi |= CSR_LSIRDY


def m_iwdg_running(m) -> bool:
    iw = getattr(m, "iwdg", None)
    return bool(iw and iw.running)


class FlashIf(Periph):
    def reset(self, cause: str) -> None:
        self.acr = 0x30
        self.regs = {}
        self.m.set_flash_timing(0, True)

    def read32(self, off: int) -> int:
        if off == 0x00:
            return self.acr
        if off == 0x1C:
            return 0x03FFFFFC  # OBR: options at their erased defaults, RDPRT off
        if off == 0x20:
            return 0xFFFFFFFF  # WRPR: nothing write-protected
        return self.regs.get(off, 0)

    def write32(self, off: int, v: int) -> None:
        if off == 0x00:
            prftbe = v & 0x10
            self.acr = (v & 0x1F) | (0x20 if prftbe else 0)
            self.m.set_flash_timing(self.acr & 7, bool(self.acr & 0x20))
        else:
            self.regs[off] = v


class Pwr(Periph):
    clock = ("apb1enr", 28)

    def reset(self, cause: str) -> None:
        self.cr = 0
        self.pvdo = 0  # set by a brown-out injection

    def read32(self, off: int) -> int:
        if off == 0:
            return self.cr
        if off == 4:
            return (self.pvdo << 2)
        return 0

    def write32(self, off: int, v: int) -> None:
        if off == 0:
            self.cr = v & 0x1FF


class Exti(Periph):
    PVD_LINE = 16
    PVD_IRQ = 1

    def reset(self, cause: str) -> None:
        self.imr = self.emr = self.rtsr = self.ftsr = self.pr = 0

    def read32(self, off: int) -> int:
        return {0: self.imr, 4: self.emr, 8: self.rtsr, 0xC: self.ftsr, 0x10: 0,
                0x14: self.pr}.get(off, 0)

    def write32(self, off: int, v: int) -> None:
        v &= 0x7FFFF
        if off == 0:
            self.imr = v
        elif off == 4:
            self.emr = v
        elif off == 8:
            self.rtsr = v
        elif off == 0xC:
            self.ftsr = v
        elif off == 0x10:
            self._trigger(v & self.imr)
        elif off == 0x14:
            self.pr &= ~v  # rc_w1
        self._irq()

    def edge(self, line: int, rising: bool) -> None:
        if (self.rtsr if rising else self.ftsr) >> line & 1:
            self._trigger(1 << line)

    def _trigger(self, bits: int) -> None:
        self.pr |= bits & self.imr
        self._irq()

    def _irq(self) -> None:
        self.m.irq_level(self.PVD_IRQ, bool(self.pr & (1 << self.PVD_LINE)))


class Afio(Periph):
    clock = ("apb2enr", 0)

    def reset(self, cause: str) -> None:
        self.regs = {}

    def read32(self, off: int) -> int:
        return self.regs.get(off, 0)

    def write32(self, off: int, v: int) -> None:
        self.regs[off] = v


class Iwdg(Periph):
    poll_regs = (0x0C,)

    """Independent watchdog on the LSI. Once started (KR = 0xCCCC) nothing stops it; PR/RLR
    are writable only after KR = 0x5555, and a reload (0xAAAA) reloads RLR into the counter.
    Expiry resets the system with IWDGRSTF."""

    def __init__(self, m, lsi_hz: int = 40_000) -> None:
        super().__init__(m)
        self.lsi_hz = lsi_hz
        self.expiries = 0
        m.iwdg = self
        self.reset("power_on")

    def reset(self, cause: str) -> None:
        self.pr = 0
        self.rlr = 0xFFF
        self.unlocked = False
        self.running = False
        self.t0 = 0
        self._ev = None
        self._busy_until = 0

    def _period_tq(self) -> int:
        return TQ_HZ * (4 << self.pr) // self.lsi_hz

    def counter(self) -> int:
        if not self.running:
            return self.rlr
        return max(0, self.rlr - (self.m.t - self.t0) // self._period_tq())

    def _reload(self) -> None:
        m = self.m
        self.t0 = m.t
        if self._ev:
            self._ev.cancel()
        self._ev = m.schedule(m.t + (self.rlr + 1) * self._period_tq(), self._expire)

    def _expire(self) -> None:
        self.expiries += 1
        self.m.reset("watchdog")

    def read32(self, off: int) -> int:
        if off == 0x4:
            return self.pr
        if off == 0x8:
            return self.rlr
        if off == 0xC:  # PVU/RVU: an update takes up to 5 LSI periods / 32 (RM0008 19.4.4)
            busy = self.m.t < self._busy_until
            return 3 if busy else 0
        return 0

    def write32(self, off: int, v: int) -> None:
        if off == 0x0:
            key = v & 0xFFFF
            if key == 0x5555:
                self.unlocked = True
            elif key == 0xAAAA:
                self.unlocked = False
                if self.running:
                    self._reload()
            elif key == 0xCCCC:
                self.unlocked = False
                if not self.running:
                    self.running = True
                    self._reload()
            else:
                self.unlocked = False
        elif off == 0x4 and self.unlocked:
            self.pr = v & 7
            self._busy_until = self.m.t + 5 * TQ_HZ * 32 // self.lsi_hz
        elif off == 0x8 and self.unlocked:
            self.rlr = v & 0xFFF
            self._busy_until = self.m.t + 5 * TQ_HZ * 32 // self.lsi_hz
