"""The slave side of the I2C model (i2c.py): the bus events an external master clocks
(START, address, data bytes, acknowledges, STOP) and the end of a clock stretch after a
register access. A mixin of :class:`kobot.emulator.stm32.i2c.I2c`."""

from __future__ import annotations

from kobot.emulator.stm32.i2c_defs import (
    ACK,
    ADDR,
    AF,
    BTF,
    BUSY,
    NOSTRETCH,
    OVR,
    PE,
    RXNE,
    STOPF,
    TRA,
    TXE,
)


class SlaveSide:
    """Slave-mode bus events (I2C1 on both boards)."""

    def _release_check(self) -> None:
        """Re-evaluate a stretch after a register access."""
        h = self.hold
        if h is None:
            return
        if h == "addr" and not self._sr1 & ADDR:
            if self.mode == "slave_tx":
                if self.dr is not None:
                    self.shift, self.dr = self.dr, None
                    self.sr1 |= TXE
                    self._hold(None)
                else:
                    self.hold = "tx_empty"
            else:
                self._hold(None)
        elif h == "tx_empty" and self.dr is not None:
            self.shift, self.dr = self.dr, None
            self.sr1 |= TXE
            self.sr1 &= ~BTF
            self._hold(None)
        elif h == "rx_full" and not self._sr1 & RXNE:
            self.dr, self.rx_shift = self.rx_shift, None
            self.sr1 |= RXNE
            self.sr1 &= ~BTF
            self._hold(None)

    def enabled(self) -> bool:
        return bool(self._cr1 & PE) and self.clocked()

    def bus_start(self) -> None:
        self._flush_ninth()
        if self.enabled() and not self.busy_stuck:
            self.sr2 |= BUSY
            if self.mode != "slave_tx" or self.dr is None:
                self.sr1 &= ~TXE  # cleared by hardware after a start (26.6.6)

    def bus_address(self, addr7: int, read: bool) -> bool:
        """The master sent an address; True when this slave acknowledges it (the ninth clock
        starts now: ADDR rises where the reading puts it)."""
        self._flush_ninth()
        if not self.enabled() or self.mode == "master" or self.busy_stuck:
            return False  # with the ES096 lock-up the filters show no START: deaf
        own = (self.oar1 >> 1) & 0x7F
        own2 = (self.oar2 >> 1) & 0x7F if self.oar2 & 1 else None
        if addr7 != own and addr7 != own2:
            return False
        if not self._cr1 & ACK:
            return False
        # a receiver byte left in the shift register when a repeated start comes is lost
        self.mode = "slave_tx" if read else "slave_rx"
        self.sr2 = (self.sr2 | BUSY) & ~TRA | (TRA if read else 0)

        def addr_flags():
            self.sr1 |= ADDR
            if read and self.dr is None:
                self.sr1 |= TXE
            if not self._cr1 & NOSTRETCH:
                self._hold("addr")
            self._irq()
        self._at_ninth(addr_flags)
        return True

    def scl_hold_reason(self) -> str | None:
        return self.hold

    def bus_write(self, byte: int) -> bool:
        """The master clocked eight data bits into this slave receiver; returns the ACK the
        peripheral gives on the ninth clock (False while it stretches: ask again on release)."""
        self._flush_ninth()
        if self.mode != "slave_rx":
            return False
        self._byte_moved()
        if self.mode != "slave_rx":  # an injected error ended the transfer on this byte
            return False
        if self.reading.ninth_clock != "start":
            # the byte is acknowledged, its flags rise later in the ninth clock (and a DR still
            # full then stretches SCL after the acknowledge, not before it)
            ack = bool(self._cr1 & ACK)
            self._at_ninth(lambda: self._rx_byte(byte))
            return ack
        return self._rx_byte(byte)

    def _rx_byte(self, byte: int) -> bool:
        if self.mode != "slave_rx":
            return False
        if not self._sr1 & RXNE:  # the byte moves to DR whatever DR held (a stale TX byte)
            self.dr = byte
            self.sr1 |= RXNE
            self._irq()
            return bool(self._cr1 & ACK)
        # DR still full: BTF, SCL held low (before the acknowledge with ninth_clock "start")
        # until DR is read
        self.rx_shift = byte
        self.sr1 |= BTF
        if self._cr1 & NOSTRETCH:
            self.sr1 |= OVR
            self.rx_shift = None
        else:
            self._hold("rx_full")
        self._irq()
        return bool(self._cr1 & ACK)

    def bus_read(self) -> int:
        """The master clocks out the byte in the shift register."""
        self._flush_ninth()
        if self.mode != "slave_tx" or self.shift is None:
            return 0xFF  # nothing driven: SDA stays high
        b = self.shift
        self.shift = None
        self._byte_moved()
        if self.mode != "slave_tx":  # an injected ARLO: the slave let go of SDA mid-byte
            return 0xFF
        return b

    def bus_ack(self, ack: bool) -> None:
        """The master's acknowledge of the byte just read (the ninth clock starts now)."""
        self._flush_ninth()
        if self.mode != "slave_tx":
            return
        self._at_ninth(lambda: self._master_acked(ack))

    def _master_acked(self, ack: bool) -> None:
        if self.mode != "slave_tx":
            return
        if not ack:
            self.sr1 |= AF
            self.sr1 &= ~TXE
            if self.flush_dr_on_nack:
                self.dr = None
            self.mode = "idle"
            self._irq()
            return
        if self.dr is not None:
            self.shift, self.dr = self.dr, None
            self.sr1 |= TXE
        else:
            self.sr1 |= BTF
            if not self._cr1 & NOSTRETCH:
                self._hold("tx_empty")
        self._irq()

    def bus_stop(self) -> None:
        self._flush_ninth()
        if not self.enabled() or self.busy_stuck:
            return
        if self.mode == "slave_tx" or self.sr2 & TRA:
            self.sr1 &= ~BTF  # BTF: "cleared by hardware after a ... stop condition in
            # transmission" (26.6.6); in reception it stays until SR1 then DR is accessed
        self.sr1 &= ~TXE  # TXE: "cleared ... by hardware after a start or a stop condition"
        self.sr2 &= ~(BUSY | TRA)
        if self.mode == "slave_rx" or (self.mode == "idle" and self._sr1 & ADDR):
            self.sr1 |= STOPF
        if self.mode != "master":
            self.mode = "idle"
        self._irq()
