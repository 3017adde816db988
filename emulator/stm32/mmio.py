"""Peripheral register blocks on the machine's bus (the MMIO half of machine.py): ``map`` attaches
a model at its address, through the C trampolines of fast_block_hook.c (one thunk per block,
published registers answered in C, the NVIC's enable/priority writes applied in C) or through
Unicorn's Python MMIO hooks; the spin-wait bookkeeping on status reads; ``bus_read`` /
``bus_write`` for tests. A mixin of :class:`kobot.emulator.stm32.machine.Machine`."""

from __future__ import annotations

import ctypes

from unicorn import UcError
from unicorn.unicorn_py3 import unicorn as U

from kobot.emulator.stm32.cortex import N_IRQ
from kobot.emulator.stm32.fasthook import (
    PY_READ_FN,
    PY_WRITE_FN,
    REG_POLL,
    RegEntry,
    Region,
    ScsState,
)

FOREVER = (1 << 64) - 1


class MmioBus:
    """The machine's peripheral regions and published register values."""

    # ------------------------------------------------------------------ peripherals & memory
    def map(self, base: int, size: int, periph, after_write=None) -> None:
        """Attach ``periph`` at ``base``; ``after_write`` (offsets, fn) calls ``fn()`` after a
        write to one of those offsets (the clock-tree check)."""
        self._regions.append((base, size, periph))
        if periph not in self.peripherals:
            self.peripherals.append(periph)
        region = len(self._region_rd)
        rd = self._reader(base, periph, region)
        wr = self._writer(base, periph, after_write)
        self._region_rd.append(rd)
        self._region_wr.append(wr)
        self._region_of.setdefault(id(periph), region)
        if self._lib is None:
            self.uc.mmio_map(base, size, rd, None, wr, None)
            self._region_c.append(None)
            return
        if getattr(periph, "c_scs", False):
            self._map_scs(base, size, periph, region)
            return
        c_regs = dict(getattr(periph, "c_regs", None) or ())
        # the C trampoline's thunks: the same callbacks, with a hook's exception kept for
        # after emu_start (one Python call per access, no wrapper around the callback)
        self._map_c(base, size, region, self._reader(base, periph, region, thunk=True),
                    self._writer(base, periph, after_write, thunk=True),
                    getattr(periph, "publishes", False) or bool(c_regs))
        self._c_regions_of.setdefault(id(periph), []).append(self._region_c[region][0])
        if c_regs:
            r, regs = self._region_c[region]
            entries = {}
            for off, flags in c_regs.items():
                e = regs[off >> 2]
                e.flags = flags
                entries[off] = e
            self._c_poll_entries[region].update(  # the dict the region's reader holds
                {off: ctypes.addressof(e) for off, e in entries.items() if c_regs[off] & REG_POLL})
            periph.attach_c_regs(entries, r)

    def _reader(self, base: int, periph, region: int, thunk: bool = False):
        """The region's read callback: the model's read and the spin-wait check (in C for the
        registers the C trampoline answers too, see ``c_regs``: one bookkeeping per register).
        ``thunk``: the C trampoline's (called as (region, off, size)): an exception is kept
        for after emu_start instead of raised through the trampoline."""
        polls = getattr(periph, "poll_regs", ())
        publishes = getattr(periph, "publishes", False)
        st, read = self._st, periph.read
        masks = {1: 0xFF, 2: 0xFFFF, 4: 0xFFFFFFFF}
        c_entries = self._c_poll_entries.setdefault(region, {})
        polls_d = self._polls

        def rd(uc, off, sz, _ud=None):
            try:
                if publishes:
                    self._published = False
                v = read(off, sz) & masks[sz]
                # a value published as a function of time (a counter, a flag that cannot
                # change before a known time) is not a poll: the C path answers the next reads
                # of it without a spin check, and so must this one
                if off in polls and st.spin_enabled and not (publishes and self._published):
                    if st.poll_epoch != self._poll_ep:  # C forgot the polls (a spin it made)
                        polls_d.clear()
                        self._poll_ep = st.poll_epoch
                    e = c_entries.get(off)
                    if e is not None:
                        self._lib.kobot_poll_note(self._st_addr, e, v)
                        self._poll_ep = st.poll_epoch
                        return v
                    key = (st.cur_block, base + off)
                    if polls_d.get(key) == v:
                        self._spin()
                    else:
                        polls_d[key] = v
                return v
            except BaseException as exc:  # re-raised after emu_start (thunk) or here
                if not thunk:
                    raise
                self._hook_failed(exc)
                return 0
        return rd

    def _writer(self, base: int, periph, after_write, thunk: bool = False):
        """The region's write callback: the model's write, the after-write check and the end
        of a spin (``thunk``: as for ``_reader``)."""
        st, write = self._st, periph.write
        ends_spins = getattr(periph, "ends_spins", True)
        watched, check = after_write if after_write else ((), None)

        def wr(uc, off, sz, value, _ud=None):
            try:
                write(off, sz, value)
                if check is not None and off & ~3 in watched:
                    check()
                if not ends_spins:
                    return
                if st.poll_epoch != self._poll_ep:  # C forgot the polls (a spin it made)
                    self._polls.clear()
                    self._poll_ep = st.poll_epoch
                if self._polls or st.poll_live:
                    # a write that repeats the last one from the same code (a watchdog feed in
                    # a delay loop) does not end a spin
                    key = (st.cur_block, base + off)
                    if self._last_write.get(key) != value:
                        self._clear_polls()
                        self._last_write[key] = value
            except BaseException as exc:  # re-raised after emu_start (thunk) or here
                if not thunk:
                    raise
                self._hook_failed(exc)
        return wr

    def _map_c(self, base: int, size: int, region: int, rd, wr, publishes: bool) -> None:
        """The region through the C trampolines (kobot_mmio_read/write) with one C-callable
        thunk per block (``rd``/``wr`` made with ``thunk=True``), so the trampoline calls the
        model with no dispatch."""

        regs = (RegEntry * (size // 4))()
        cbs = (PY_READ_FN(rd), PY_WRITE_FN(wr))  # called as (region, off, size[, value])
        self._region_cbs.append(cbs)
        r = Region(clock=ctypes.addressof(self._st), regs=ctypes.addressof(regs),
                   n_regs=size // 4 if publishes else 0, epoch=1,
                   region=region, read=ctypes.cast(cbs[0], ctypes.c_void_p).value,
                   write=ctypes.cast(cbs[1], ctypes.c_void_p).value)
        self._region_c.append((r, regs))
        if r.n_regs:  # a region without entries never answers in C: its epoch is unused
            self._c_region_list.append(r)
        lib = self._lib
        status = U.uclib.uc_mmio_map(self.uc._uch, base, size,
                                     ctypes.cast(lib.kobot_mmio_read, ctypes.c_void_p).value,
                                     ctypes.addressof(r),
                                     ctypes.cast(lib.kobot_mmio_write, ctypes.c_void_p).value,
                                     ctypes.addressof(r))
        if status != 0:
            raise UcError(status)

    def _map_scs(self, base: int, size: int, periph, region: int) -> None:
        """The SCS with the C fast path for NVIC enable/priority writes (kobot_scs_write)."""
        self._enabled_view = (ctypes.c_uint8 * len(self.enabled)).from_buffer(self.enabled)
        self._prio_view = (ctypes.c_uint8 * len(self.prio)).from_buffer(self.prio)
        c = ScsState(clock=ctypes.addressof(self._st), enabled=ctypes.addressof(self._enabled_view),
                     prio=ctypes.addressof(self._prio_view), n_irq=N_IRQ, slow=0, region=region,
                     write=ctypes.cast(self._py_write_cb, ctypes.c_void_p).value,
                     read=ctypes.cast(self._py_read_cb, ctypes.c_void_p).value)
        self._scs_c = c
        self._region_c.append(None)
        lib = self._lib
        status = U.uclib.uc_mmio_map(self.uc._uch, base, size,
                                     ctypes.cast(lib.kobot_scs_read, ctypes.c_void_p).value,
                                     ctypes.addressof(c),
                                     ctypes.cast(lib.kobot_scs_write, ctypes.c_void_p).value,
                                     ctypes.addressof(c))
        if status != 0:
            raise UcError(status)

    def scs_slow_path(self, slow: bool) -> None:
        """Send every SCS write to the Python model (an observer watches the NVIC)."""
        c = getattr(self, "_scs_c", None)
        if c is not None:
            c.slow = 1 if slow else 0

    def _region_at(self, addr: int) -> tuple[int, int]:
        for i, (base, size, _p) in enumerate(self._regions):
            if base <= addr < base + size:
                return i, addr - base
        raise ValueError(f"no peripheral at 0x{addr:08x}")

    def bus_write(self, addr: int, value: int, size: int = 4) -> None:
        """A store to a peripheral register, as the core's would reach it (the model's write,
        the spin bookkeeping and the clock-tree check included): the peripheral model API."""
        i, off = self._region_at(addr)
        self._region_wr[i](None, off, size, value, None)

    def bus_read(self, addr: int, size: int = 4) -> int:
        """A load from a peripheral register, as the core's would reach it."""
        i, off = self._region_at(addr)
        return self._region_rd[i](None, off, size, None)

    def _py_read(self, region: int, off: int, size: int) -> int:
        try:
            return self._region_rd[region](None, off, size, None)
        except BaseException as exc:  # noqa: BLE001 (re-raised after emu_start, as the binding does)
            self._hook_failed(exc)
            return 0

    def _py_write(self, region: int, off: int, size: int, value: int) -> None:
        try:
            self._region_wr[region](None, off, size, value, None)
        except BaseException as exc:  # noqa: BLE001
            self._hook_failed(exc)

    def _hook_failed(self, exc: BaseException) -> None:
        if self.uc._hook_exception is None:
            self.uc._hook_exception = exc
        self.uc.emu_stop()

    # ------------------------------------------------------------------ published registers
    def publish(self, periph, off: int, value: int, valid_until: int = FOREVER, t0: int = 0,
                div: int = 0, mask: int = 0xFFFFFFFF) -> None:
        """``periph``'s register at ``off`` reads ``value + (t - t0) // div`` (``div`` 0: a
        constant) until ``valid_until`` or until :meth:`invalidate`: the C path answers it
        without calling the model. The model must invalidate whenever its state changes other
        than with time (a write, an edge from the plant, a reset)."""
        self._published = True
        c = self._region_c[self._region_of[id(periph)]] if self._region_c else None
        if c is None:
            return
        r, regs = c
        if not r.n_regs:
            return
        e = regs[off >> 2]
        e.base, e.t0, e.div, e.mask = value & 0xFFFFFFFF, t0, div, mask
        e.valid_until = valid_until
        e.epoch = r.epoch

    def invalidate(self, periph=None) -> None:
        """Forget what ``periph`` (all peripherals when None) published."""
        if periph is None:  # every run starts here (the Pi master's runs are a few us long)
            for r in self._c_region_list:
                r.epoch += 1
            return
        for r in self._c_regions_of.get(id(periph), ()):  # the plant's edges come here
            r.epoch += 1

    @property
    def mmio_fast_reads(self) -> int:
        """Register reads answered from a published value, without the Python model."""
        return self._st.mmio_fast

    def _spin(self) -> None:
        """The same status register read again from the same block with the same value and no
        register write since: the firmware is spinning on a flag. Jump to the next scheduled
        event if it is near (``max_spin_tq, 25 us``): the loop then sees the flag (or the time) it
        waits for after fewer iterations; time itself stays exact (see README)."""
        if self._best_pending() is not None:
            # an interrupt waits (masked by PRIMASK/BASEPRI or below the running handler's
            # priority): it is taken as soon as the loop unmasks, which a jump would delay by up
            # to max_spin_tq (the RnB image polls TIM2 inside irq_save: its I2C1 address match
            # was held 25 us, past what the BCM2835 master tolerates)
            return
        # never past the end of the run: whoever asked for it (the Pi master clocking a bit)
        # acts at that time, and a core that ran ahead would answer it late (the RnB image's
        # address match was seen 4-25 us late, an SCL stretch the BCM2835 does not honour)
        target = self.deadline
        nxt = self._next_event_t()
        if nxt is not None:
            target = min(target, nxt)
        if self.t < target <= self.t + self.max_spin_tq:
            self._py_spins += 1
            self.t = target
            self._clear_polls()

    def _clear_polls(self) -> None:
        """Forget every poll: Python's and those recorded in C (fast_block_hook.c)."""
        self._polls.clear()
        st = self._st
        st.poll_epoch += 1
        st.poll_live = 0
        self._poll_ep = st.poll_epoch

    @property
    def spins(self) -> int:
        """Spin-wait compressions made (by the Python and the C bookkeeping)."""
        return self._py_spins + self._st.spins

    @property
    def max_spin_tq(self) -> int:
        return self._st.max_spin_tq

    @max_spin_tq.setter
    def max_spin_tq(self, v: int) -> None:
        self._st.max_spin_tq = v

    @property
    def spin_compression(self) -> bool:
        return bool(self._st.spin_enabled)

    @spin_compression.setter
    def spin_compression(self, on: bool) -> None:
        self._st.spin_enabled = 1 if on else 0
