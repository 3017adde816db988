"""USART1-3 (RM0008 chapter 27), asynchronous 8N1 as the images use them: a byte written to DR
moves to the shift register when it is empty (TXE sets again at once), and leaves the pin one
frame time (10 bits at BRR's rate) later (TC). Received bytes are injected with ``receive``."""

from __future__ import annotations

from kobot.emulator.stm32.cortex import TQ_HZ
from kobot.emulator.stm32.system import Periph

SR_PE, SR_FE, SR_NE, SR_ORE, SR_IDLE, SR_RXNE, SR_TC, SR_TXE = 1, 2, 4, 8, 16, 32, 64, 128


class Usart(Periph):
    poll_regs = (0x00,)
    def __init__(self, m, rcc, n: int, clock, irq: int, apb: int) -> None:
        super().__init__(m, rcc)
        self.n = n
        self.clock = clock
        self.irq = irq
        self.apb = apb
        self.sent = bytearray()      # every byte that left the TX pin
        # frames cut by a BRR write or UE cleared while they shift out (RM0008 27.6.4: UE = 0
        # stops the prescalers and outputs; the rest of the frame goes at another rate or not)
        self.cut_frames: list[tuple[int, str]] = []
        self.reset("power_on")

    def reset(self, cause: str) -> None:
        self.sr = SR_TXE | SR_TC
        self.cr1 = self.cr2 = self.cr3 = self.brr = 0
        self.tdr = None        # byte waiting in DR
        self.shifting = None   # byte in the shift register
        self.rdr = 0
        self._ev = None
        self._sr_read = False

    def pclk(self) -> int:
        return self.rcc.pclk2_hz() if self.apb == 2 else self.rcc.pclk1_hz()

    def frame_tq(self) -> int:
        brr = max(self.brr, 16)
        return TQ_HZ // self.pclk() * brr * 10  # 16x oversampling: bit = BRR / PCLK

    def _irq(self) -> None:
        c = self.cr1
        on = ((c & (1 << 7)) and self.sr & SR_TXE) or ((c & (1 << 6)) and self.sr & SR_TC) or \
             ((c & (1 << 5)) and self.sr & (SR_RXNE | SR_ORE))
        self.m.irq_level(self.irq, bool(on))

    def _load(self) -> None:
        if self.shifting is None and self.tdr is not None and self.cr1 & (1 << 13) and \
                self.cr1 & (1 << 3):
            self.shifting, self.tdr = self.tdr, None
            self.sr |= SR_TXE
            self.sr &= ~SR_TC
            self._ev = self.m.schedule(self.m.t + self.frame_tq(), self._shifted, in_run=True)

    def _shifted(self) -> None:
        self.sent.append(self.shifting)
        self.shifting = None
        self._load()
        if self.shifting is None:
            self.sr |= SR_TC
        self._irq()

    def receive(self, data: bytes) -> None:
        for b in data:
            if not (self.cr1 & (1 << 13) and self.cr1 & (1 << 2)):
                return
            if self.sr & SR_RXNE:
                self.sr |= SR_ORE
            else:
                self.rdr = b
                self.sr |= SR_RXNE
        self._irq()

    def read32(self, off: int) -> int:
        if off == 0x00:
            self._sr_read = True
            return self.sr
        if off == 0x04:
            v = self.rdr
            self.sr &= ~SR_RXNE
            if self._sr_read:  # SR read then DR read clears ORE, NE, FE, PE, IDLE
                self.sr &= ~(SR_ORE | SR_NE | SR_FE | SR_PE | SR_IDLE)
            self._sr_read = False
            self._irq()
            return v
        return {0x08: self.brr, 0x0C: self.cr1, 0x10: self.cr2, 0x14: self.cr3}.get(off, 0)

    def write32(self, off: int, v: int) -> None:
        if off == 0x00:
            self.sr &= v | ~(SR_RXNE | SR_TC)  # only RXNE and TC clear by writing 0
        elif off == 0x04:
            if self._sr_read:
                self.sr &= ~SR_TC  # SR read then DR write clears TC
            self._sr_read = False
            self.tdr = v & 0xFF
            self.sr &= ~SR_TXE
            self._load()
        elif off == 0x08:
            if self.shifting is not None and (v & 0xFFFF) != self.brr:
                self.cut_frames.append((self.m.t, "BRR written mid-frame"))
            self.brr = v & 0xFFFF
        elif off == 0x0C:
            if self.shifting is not None and self.cr1 & (1 << 13) and not v & (1 << 13):
                self.cut_frames.append((self.m.t, "UE cleared mid-frame"))
            self.cr1 = v & 0x3FFF
            self._load()
        elif off == 0x10:
            self.cr2 = v & 0x7F7F
        elif off == 0x14:
            self.cr3 = v & 0x7FF
        self._irq()

    def text(self) -> str:
        return self.sent.decode("latin-1")
