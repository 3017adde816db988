"""The master side of the I2C model (i2c.py): START/SB, the address phase, transmission and
the 1-, 2- and N-byte receptions with ACK/POS/STOP (RM0008 26.3.3), timed from CCR/TRISE,
driving the device models on the bus. A mixin of :class:`kobot.emulator.stm32.i2c.I2c`."""

from __future__ import annotations

from kobot.emulator.stm32.cortex import TQ_HZ
from kobot.emulator.stm32.i2c_defs import (
    ACK,
    ADDR,
    AF,
    BTF,
    BUSY,
    MSL,
    POS,
    RXNE,
    SB,
    START,
    STOP,
    TRA,
    TXE,
)


class MasterSide:
    """Master-mode transfers (I2C2 on the RnB, the sensor bus)."""

    _byte_tq_key = None
    _byte_tq_value = 0
    _bt_cfgr = _bt_hse = _bt_ccr = _bt_trise = None  # what _bt_tq was computed for
    _bt_tq = 0

    def _byte_tq(self) -> int:
        """Nine SCL periods at the rate CCR sets (RM0008 26.6.8)."""
        pclk = self.rcc.pclk1_hz()
        key = (pclk, self.ccr, self.trise)
        if key != self._byte_tq_key:
            self._byte_tq_key, self._byte_tq_value = key, self._byte_tq_for(pclk)
        return self._byte_tq_value

    def _byte_tq_for(self, pclk: int) -> int:
        ccr = self.ccr & 0xFFF
        if self.ccr & (1 << 15):  # fast mode
            period_clks = ccr * (25 if self.ccr & (1 << 14) else 3)
        else:
            period_clks = ccr * 2
        period_clks = max(period_clks, 4) + 2 * max(self.trise - 1, 0) // 2
        return 9 * TQ_HZ // pclk * period_clks

    def _master_after(self, n_bytes: float, fn) -> None:
        ev = self._ev
        if ev:
            ev.cancel()
        # _byte_tq, with what it depends on compared in place (every byte of the sensor bus):
        # PCLK1 follows from CFGR and the crystal, the SCL period from CCR and TRISE
        rcc = self.rcc
        if rcc.cfgr == self._bt_cfgr and rcc.hse_hz == self._bt_hse and \
                self.ccr == self._bt_ccr and self.trise == self._bt_trise:
            tq = self._bt_tq
        else:
            tq = self._byte_tq()
            self._bt_cfgr, self._bt_hse, self._bt_ccr, self._bt_trise, self._bt_tq = \
                rcc.cfgr, rcc.hse_hz, self.ccr, self.trise, tq
        m = self.m
        self._ev = m.schedule(m._st.t + int(tq * n_bytes), fn, True)

    def _master_start(self) -> None:
        if self.busy_stuck or (self.sr2 & BUSY and self.mode != "master"):
            return  # the bus looks busy: START waits (forever, with the lock-up)
        self.mode = "master"
        self.sr2 |= MSL | BUSY
        self.master_log.append((self.m.t, "START"))
        self._master_after(0.25, self._sb)

    def _sb(self) -> None:
        self.cr1 = self._cr1 & ~START
        # BTF and TXE cleared by hardware after a START (RM0008 26.6.6), SB set
        self.sr1 = (self._sr1 & ~(BTF | TXE)) | SB
        self._irq()

    def _master_addr(self, byte: int) -> None:
        addr7, read = byte >> 1, bool(byte & 1)
        dev = self.bus_devices
        self.master_log.append((self.m.t, f"ADDR {addr7:#x}{'R' if read else 'W'}"))

        def done():
            ack = dev is not None and dev.i2c_address(addr7, read)
            if not ack:
                self.sr1 = self._sr1 | AF
                self.master_dev = None
            else:
                self.master_dev = dev
                self.master_reading = read
                self.sr1 = self._sr1 | (ADDR if read else ADDR | TXE)
                self.sr2 = (self.sr2 & ~TRA) | (0 if read else TRA)
            self._irq()
        self._master_after(1, done)

    def _master_tx(self) -> None:
        """Move DR to the shift register and clock it out."""
        if self.master_dev is None or self.dr is None or self._ev_busy:
            return
        byte, self.dr = self.dr, None
        self.sr1 = (self._sr1 | TXE) & ~BTF
        self._ev_busy = True
        dev = self.master_dev

        def done():
            self._ev_busy = False
            ack = dev.i2c_write(byte)
            self.bytes_moved += 1  # _byte_moved, inline
            if self._inject_at:
                self._byte_injection()
            if self.mode != "master":  # an injected ARLO took the bus away
                return
            if not ack:
                self.sr1 = self._sr1 | AF
            elif self.dr is not None:
                self._master_tx()
            else:
                self.sr1 = self._sr1 | BTF
            self._finish_stop()
            self._irq()
        self._master_after(1, done)
        self._irq()

    _ev_busy = False

    def _master_rx_next(self) -> None:
        """Clock in the next byte unless DR and the shift register are full (BTF stall)."""
        if self.master_dev is None or self._ev_busy or self.mode != "master":
            return
        if self.rx_shift is not None:
            return
        dev = self.master_dev
        self._ev_busy = True

        def done():
            self._ev_busy = False
            # the ACK bit goes out after the byte: decided by ACK (and POS for the next byte)
            nack = not self._cr1 & ACK or (self._cr1 & POS and self._pos_nack)
            b = dev.i2c_read(not nack)
            self.bytes_moved += 1  # _byte_moved, inline
            if self._inject_at:
                self._byte_injection()
            if self.mode != "master":  # an injected ARLO took the bus away
                return
            if self.dr is None:
                self.dr = b
                self.sr1 = self._sr1 | RXNE
            else:
                self.rx_shift = b
                self.sr1 = self._sr1 | BTF
            if nack:
                self.master_dev = None  # after a NACK the slave stops driving
            self._finish_stop()
            self._irq()
            if (self.dr is None or self.rx_shift is None) and self.master_dev is not None:
                self._master_rx_next()
        self._master_after(1, done)

    _pos_nack = False

    def _finish_stop(self) -> None:
        if self._cr1 & STOP and not self._ev_busy:
            self._generate_stop()
        elif self._cr1 & START and not self._ev_busy and self.mode == "master" and \
                not (self.master_reading and self.master_dev is not None):
            self._master_after(0.25, self._sb)

    def _generate_stop(self) -> None:
        def done():
            self._stop_ev = None
            self.cr1 = self._cr1 & ~STOP
            # BTF: "cleared by hardware after a start or a stop condition in transmission"
            # (26.6.6): not after a STOP that ends a reception; TXE (transmitter only) with it
            if self.sr2 & TRA:
                self.sr1 = self._sr1 & ~(BTF | TXE)
            self.sr2 &= ~(MSL | BUSY | TRA)
            self.mode = "idle"
            if self.bus_devices is not None:
                self.bus_devices.i2c_stop()
            self.master_dev = None
            self.master_log.append((self.m.t, "STOP"))
            self._irq()
            if self._start_after_stop:
                self._start_after_stop = False
                self._master_start()
        if self._stop_ev is None:
            self._stop_ev = self.m.schedule(self.m.t + self._byte_tq() * 15 // 100, done,
                                            in_run=True)

    _stop_ev = None
    _start_after_stop = False
    _ninth_ev = None

    def _master_rx_begin(self) -> None:
        self._pos_nack = bool(self._cr1 & POS)
        self._master_rx_next()
