"""ADC1 (RM0008 chapter 11) and DMA1 (chapter 13).

Conversions are timed from the ADC clock (PCLK2 / ADCPRE): each takes its sample time plus 12.5
cycles (11.6); calibration 83 cycles (datasheet t_CAL). The regular sequence (SQR1-3, scan and
continuous modes) is converted in order; each end of conversion writes DR, sets EOC and, with
DMA = 1, requests DMA1 channel 1, which moves DR to memory (peripheral-to-memory, circular).
Conversions are computed in batches when a register of the ADC or DMA is read, and every 2 ms
of virtual time, so SRAM written by the DMA lags the conversion by at most that long.
"""

from __future__ import annotations

import random

import numpy as np

from kobot.emulator.stm32.cortex import TQ_HZ
from kobot.emulator.stm32.system import Periph

SMP_CYCLES_X2 = (3, 15, 27, 57, 83, 111, 143, 479)  # 1.5 ... 239.5 cycles, doubled
CAL_CYCLES = 83


class Dma(Periph):
    clock = ("ahbenr", 0)

    def reset(self, cause: str) -> None:
        self.isr = 0
        self.ch = [{"ccr": 0, "cndtr": 0, "cpar": 0, "cmar": 0, "idx": 0, "start_ndtr": 0}
                   for _ in range(7)]
        self.transfers = 0

    def sync(self) -> None:
        adc = getattr(self.m.chip, "adc1", None)
        if adc is not None:
            adc.sync()

    def read32(self, off: int) -> int:
        self.sync()
        if off == 0x00:
            return self.isr
        if off == 0x04:
            return 0
        k, r = divmod(off - 0x08, 20)
        if 0 <= k < 7:
            c = self.ch[k]
            return (c["ccr"], c["cndtr"], c["cpar"], c["cmar"], 0)[r // 4]
        return 0

    def write32(self, off: int, v: int) -> None:
        self.sync()
        if off == 0x04:  # IFCR: clear flags (CGIFx clears all four of channel x)
            for k in range(7):
                bits = (v >> (4 * k)) & 0xF
                if bits & 1:
                    bits = 0xF
                self.isr &= ~(bits << (4 * k))
            self._irq()
            return
        k, r = divmod(off - 0x08, 20)
        if not 0 <= k < 7:
            return
        c = self.ch[k]
        if r == 0:
            was = c["ccr"] & 1
            c["ccr"] = v & 0x7FFF
            if c["ccr"] & 1 and not was:
                c["idx"] = 0
                c["start_ndtr"] = c["cndtr"]
        elif c["ccr"] & 1:
            return  # CNDTR/CPAR/CMAR are read-only while the channel is enabled
        elif r == 4:
            c["cndtr"] = v & 0xFFFF
        elif r == 8:
            c["cpar"] = v
        elif r == 12:
            c["cmar"] = v

    def ring_left(self, k: int):
        """(transfers left before the wrap, ring length) of a running circular channel."""
        c = self.ch[k]
        if not c["ccr"] & 1 or not c["ccr"] & (1 << 5) or not self.clocked():
            return None
        return c["cndtr"], c["start_ndtr"]

    def advance(self, k: int, n: int) -> None:
        """``n`` transfers whose data a later transfer of the same batch overwrites: counters
        and flags only."""
        c = self.ch[k]
        total = c["start_ndtr"]
        if n <= 0 or not total:
            return
        self.transfers += n
        done = c["idx"] + n
        half = total - total // 2
        if c["idx"] < half <= done or done >= total + half:
            self.isr |= (0x4 | 1) << (4 * k)
        if done >= total:
            self.isr |= (0x2 | 1) << (4 * k)
        c["idx"] = done % total
        c["cndtr"] = total - c["idx"]
        self._irq()

    def request_many(self, k: int, values) -> bool:
        """Several requests in a row (a circular 16-bit channel in one or two memory writes)."""
        c = self.ch[k]
        ccr = c["ccr"]
        total = c["start_ndtr"]
        n = len(values)
        if not (ccr & 1 and ccr & (1 << 5) and ccr & (1 << 7) and (ccr >> 10) & 3 == 1
                and total and n <= total and self.clocked()):
            ok = True
            for v in values:
                ok = self.request(k, int(v), irq=False) and ok
            self._irq()
            return ok
        data = np.asarray(values, dtype="<u2").tobytes()
        idx = c["idx"]
        first = min(n, total - idx)
        self.m.mem_write(c["cmar"] + 2 * idx, data[:2 * first])
        if first < n:
            self.m.mem_write(c["cmar"], data[2 * first:])
        self.advance(k, n)
        return True

    def request(self, k: int, value: int, irq: bool = True) -> bool:
        """Peripheral request on channel ``k`` (0-based) with the peripheral's data register
        value; returns False when the channel is not ready (disabled or done)."""
        c = self.ch[k]
        ccr = c["ccr"]
        if not ccr & 1 or c["cndtr"] == 0 or not self.clocked():
            return False
        msize = 1 << ((ccr >> 10) & 3)
        pos = c["idx"] * msize if ccr & (1 << 7) else 0  # MINC
        self.m.mem_write(c["cmar"] + pos, int(value).to_bytes(4, "little")[:msize])
        self.transfers += 1
        c["idx"] += 1
        c["cndtr"] -= 1
        half = c["start_ndtr"] // 2
        if c["cndtr"] == half:
            self.isr |= 0x4 << (4 * k) | 1 << (4 * k)  # HTIF
        if c["cndtr"] == 0:
            self.isr |= 0x2 << (4 * k) | 1 << (4 * k)  # TCIF
            if ccr & (1 << 5):  # CIRC: reload
                c["cndtr"] = c["start_ndtr"]
                c["idx"] = 0
        if irq:
            self._irq()
        return True

    def _irq(self) -> None:
        m, isr = self.m, self.isr
        level = m.level
        for k, c in enumerate(self.ch):
            ie = (c["ccr"] >> 1) & 7  # TCIE, HTIE, TEIE
            flags = (isr >> (4 * k + 1)) & 7
            # a low line that is already low is left alone (irq_level(n, False) only writes
            # the level byte): the ADC's DMA batches come every 2 ms
            if ie & flags:
                m.irq_level(11 + k, True)
            elif level[27 + k]:
                m.irq_level(11 + k, False)


class Adc(Periph):
    clock = ("apb2enr", 9)
    poll_regs = (0x00, 0x08)

    def __init__(self, m, rcc, dma: Dma, seed: int = 1) -> None:
        super().__init__(m, rcc)
        self.dma = dma
        self._ideal = np.zeros(18)  # the ideal 12-bit code at each input channel
        self.noise_counts = 0.0
        self._rng = random.Random(seed)
        self.seed(seed)
        self.conversions = 0
        self.reset("power_on")

    def reset(self, cause: str) -> None:
        self.sr = self.cr1 = self.cr2 = 0
        self.smpr1 = self.smpr2 = 0
        self.sqr = [0, 0, 0]
        self.dr = 0
        self.running = False
        self.seq_pos = 0
        self.next_eoc = 0
        self.cal_done_t = None
        self.rstcal_done_t = None
        self._tick_ev = None

    def _adc_tq(self) -> int:
        return TQ_HZ // self.rcc.adc_hz()

    def _conv_tq(self, ch: int) -> int:
        smp = (self.smpr2 >> (3 * ch)) & 7 if ch < 10 else (self.smpr1 >> (3 * (ch - 10))) & 7
        return (SMP_CYCLES_X2[smp] + 25) * self._adc_tq() // 2

    def _sequence(self) -> list[int]:
        length = ((self.sqr[0] >> 20) & 0xF) + 1
        chans = []
        for i in range(length):
            reg = 2 - i // 6
            chans.append((self.sqr[reg] >> (5 * (i % 6))) & 0x1F)
        if not self.cr1 & (1 << 8):
            chans = chans[:1]  # without SCAN only the first channel of the sequence
        return chans

    @property
    def analog_counts(self):
        return self._ideal

    def seed(self, seed: int) -> None:
        self._np_rng = np.random.Generator(np.random.PCG64(seed))
        self._z = np.zeros(0)  # standard normals drawn ahead (_noise)
        self._z_pos = 0

    def _noise(self, n: int):
        """``n`` draws of N(0, noise_counts): the generator's next standard normals, drawn
        ahead in blocks, times noise_counts. The same values as ``normal(0.0, noise_counts,
        n)`` call by call (numpy's normal is loc + scale times the next standard normal, one
        after the other whatever the batches), without a generator call per batch."""
        z, pos = self._z, self._z_pos
        if pos + n > len(z):
            z = self._z = np.concatenate((z[pos:], self._np_rng.standard_normal(max(n, 4096))))
            pos = 0
        self._z_pos = pos + n
        return z[pos:pos + n] * self.noise_counts

    def _convert(self, ch: int) -> int:
        v = self.analog_counts[ch] if ch < len(self.analog_counts) else 0.0
        if self.noise_counts:
            v += self._rng.gauss(0.0, self.noise_counts)
        return int(min(4095, max(0, round(v))))

    def sync(self) -> None:
        t = self.m.t
        if self.cal_done_t is not None and t >= self.cal_done_t:
            self.cr2 &= ~(1 << 2)
            self.cal_done_t = None
        if self.rstcal_done_t is not None and t >= self.rstcal_done_t:
            self.cr2 &= ~(1 << 3)
            self.rstcal_done_t = None
        if not self.running or self.next_eoc > t:
            return
        seq, seq_arr, conv, lap = self._sequence_timing()
        pos, nxt = self.seq_pos, self.next_eoc
        n_seq = len(seq)
        if self.cr2 & 2:  # continuous
            # conversions end at nxt, then conv[pos + 1], conv[pos + 2], ... later (cyclic):
            # count those that ended by t in closed form (whole laps, then the partial one)
            full, rem = divmod(t - nxt, lap)
            part = acc = 0
            step = conv[(pos + 1) % n_seq]
            while acc + step <= rem:
                acc += step
                part += 1
                step = conv[(pos + 1 + part) % n_seq]
            count = 1 + full * n_seq + part
            due = self._positions(n_seq, pos, count)  # (pos + k) % n_seq, k < count
            pos = (pos + count) % n_seq
            nxt += full * lap + acc + step
        else:
            due = []  # sequence positions of the conversions that ended by now, in order
            while nxt <= t:
                due.append(pos)
                pos += 1
                if pos >= n_seq:
                    pos = 0
                    self.running = False
                    self.sr &= ~0x10
                    break
                nxt += conv[pos]
        self.seq_pos, self.next_eoc = pos, nxt
        self.conversions += len(due)
        dma = self.dma if self.cr2 & (1 << 8) else None
        ring = dma.ring_left(0) if dma is not None else None
        if ring is not None and ring[1] and len(due) > ring[1]:
            # circular DMA: conversions a later one of the same batch overwrites leave no trace
            # but the counters and flags; only the last lap's values are computed
            skip = len(due) - ring[1]
            dma.advance(0, skip)
            due = due[skip:]
        if len(due):
            ideal = self._ideal[seq_arr[due]]
            if self.noise_counts:
                # the noise plus the ideal code (the same sum as ideal + noise), in place
                v = self._noise(len(due))
                v += ideal
            else:
                v = ideal
            # rounded and clipped to the 12-bit range (np.clip's value, without its wrapper),
            # in place: these are a new array already
            np.rint(v, out=v)
            np.maximum(v, 0.0, out=v)
            np.minimum(v, 4095.0, out=v)
            values = v.astype(np.uint16)
            self.dr = values[-1]
            self.sr |= 0x2  # EOC
            if dma is not None and dma.request_many(0, values):
                self.sr &= ~0x2  # the DMA's read of DR clears EOC
        self.m.irq_level(18, bool(self.sr & 2 and self.cr1 & (1 << 5)))

    _timing_key = None
    _tile = np.zeros(0, dtype=np.intp)

    def _positions(self, n_seq: int, pos: int, count: int):
        """Sequence positions (pos + k) % n_seq for k < count, as a view of a cached array."""
        tile = self._tile
        if len(tile) < pos + count or self._tile_n != n_seq:
            tile = self._tile = np.arange(2 * (pos + count) + n_seq, dtype=np.intp) % n_seq
            self._tile_n = n_seq
        return tile[pos:pos + count]

    _tile_n = 0

    def _sequence_timing(self):
        """The regular sequence, as a list and an array, each conversion's duration (tq) and
        their sum (one lap), recomputed only when a register they depend on changes."""
        key = (self.sqr[0], self.sqr[1], self.sqr[2], self.cr1 & (1 << 8), self.smpr1,
               self.smpr2, self.rcc.cfgr)
        if key != self._timing_key:
            seq = self._sequence()
            conv = [self._conv_tq(ch) for ch in seq]
            self._timing = (seq, np.array(seq, dtype=np.intp), conv, sum(conv))
            self._timing_key = key
        return self._timing

    def _start(self) -> None:
        if not self.cr2 & 1:
            return
        seq = self._sequence()
        self.running = True
        self.seq_pos = 0
        self.sr |= 0x10  # STRT
        self.next_eoc = self.m.t + self._conv_tq(seq[0])
        self._arm_tick()

    def _arm_tick(self) -> None:
        if self._tick_ev is None and self.running:
            self._tick_ev = self.m.schedule(self.m.t + TQ_HZ // 500, self._tick, in_run=True)

    def _tick(self) -> None:
        self._tick_ev = None
        self.sync()
        self._arm_tick()

    def read32(self, off: int) -> int:
        self.sync()
        if off == 0x00:
            return self.sr
        if off == 0x04:
            return self.cr1
        if off == 0x08:
            return self.cr2
        if off == 0x0C:
            return self.smpr1
        if off == 0x10:
            return self.smpr2
        if off in (0x2C, 0x30, 0x34):
            return self.sqr[(off - 0x2C) // 4]
        if off == 0x4C:
            self.sr &= ~0x2  # reading DR clears EOC
            return self.dr
        return 0

    def write32(self, off: int, v: int) -> None:
        self.sync()
        if off == 0x00:
            self.sr &= v | ~0x1F
        elif off == 0x04:
            self.cr1 = v & 0xFFFFFF
        elif off == 0x08:
            old = self.cr2
            new = v & 0xFEF90F
            # CAL/RSTCAL are cleared by hardware only
            self.cr2 = (new & ~(1 << 22) & ~0xC) | ((old | new) & 0xC)
            if not new & 1:
                self.running = False
                self.cr2 &= ~0xC
                return
            if new & 4 and not old & 4:
                self.cal_done_t = self.m.t + CAL_CYCLES * self._adc_tq()
            if new & 8 and not old & 8:
                self.rstcal_done_t = self.m.t + 4 * self._adc_tq()
            # ADON written 1 while already 1 starts a conversion, unless another bit changed
            # in the same write (RM0008 11.12.3, ADON note)
            exttrig_sw = (new >> 17) & 7 == 7 and new & (1 << 20)
            rewrite = old & 1 and (old ^ new) & ~(1 << 22) & 0xFFFFFF == 0 and not new & 0xC
            if (new & (1 << 22) and exttrig_sw) or rewrite:
                self._start()
        elif off == 0x0C:
            self.smpr1 = v & 0xFFFFFF
        elif off == 0x10:
            self.smpr2 = v & 0x3FFFFFFF
        elif off in (0x2C, 0x30, 0x34):
            self.sqr[(off - 0x2C) // 4] = v & 0xFFFFFF
