"""An STM32F103C8 running a flashed image: a Unicorn Cortex-M3 core, the NVIC/SCB/SysTick, the
exception model (entry with the stacked frame, return through EXC_RETURN, priorities, pending
bits, tail-chaining) and a virtual clock that advances with the cycles the code takes.

Time: the unit is one tick of 576 MHz (``TQ_HZ``), a common multiple of every clock the firmware
uses (8 MHz HSI, 64/72 MHz SYSCLK, 36 MHz APB1, 12 MHz ADC, 1 MHz timer ticks, 40 kHz LSI), so
all peripheral timing is exact integer arithmetic. The CPU advances by the Cortex-M3 cycle model
of cycles.py (per-class instruction costs, pipeline refills after taken branches, flash wait
states from FLASH_ACR), charged per translated block by the block hook, so a peripheral register
read sees the time at the start of the block that makes it plus that block's cost.

Unicorn executes instructions only; it has no NVIC. Exceptions are taken here between runs: a run
stops at the next scheduled peripheral event, at a WFI, at CPSIE, after a register write that
may have made an interrupt takeable, and at an exception return (a branch to 0xFFFFFFF1/9/D
raises Unicorn's EXCP_EXCEPTION_EXIT, interrupt number 8, with PC at the magic address). With the
compiled hooks, kobot_exc.c takes the common cases of those stops inside the run instead (the
same steps on the same state; see README.md).
"""

from __future__ import annotations

import ctypes
import heapq
import itertools
import struct

try:
    import unicorn  # noqa: F401
except ImportError as exc:  # the `elf` extra
    raise ImportError("the STM32 image emulator needs Unicorn >= 2.1: pip install 'kobot[elf]' "
                      "(or pip install unicorn)") from exc
from unicorn import (
    UC_ARCH_ARM,
    UC_HOOK_BLOCK,
    UC_HOOK_CODE,
    UC_HOOK_INTR,
    UC_MODE_MCLASS,
    UC_MODE_THUMB,
    Uc,
    UcError,
)
from unicorn import arm_const as A
from unicorn.unicorn_py3 import unicorn as U

from kobot.emulator.stm32 import cycles as cyc
from kobot.emulator.stm32 import fasthook
from kobot.emulator.stm32.cortex import TQ_HZ
from kobot.emulator.stm32.exceptions import ExceptionModel
from kobot.emulator.stm32.fasthook import (
    EVENTS_FN,
    MISS_FN,
    PY_READ_FN,
    PY_WRITE_FN,
    BlockEntry,
    ClockState,
)
from kobot.emulator.stm32.image import FLASH_BASE, FirmwareImage
from kobot.emulator.stm32.mmio import FOREVER, MmioBus

__all__ = ["FLASH_SIZE", "FOREVER", "SRAM_BASE", "SRAM_SIZE", "TQ_HZ", "Event", "Machine"]

FLASH_SIZE = 64 * 1024
SRAM_BASE = 0x2000_0000
SRAM_SIZE = 20 * 1024


class Event:
    __slots__ = ("cancelled", "fn", "in_run", "st", "t")

    def __init__(self, t: int, fn, in_run: bool = False, st=None) -> None:
        self.t, self.fn, self.cancelled, self.in_run, self.st = t, fn, False, in_run, st

    def cancel(self) -> None:
        self.cancelled = True
        st = self.st
        # a future event at the deadline: the deadline is now earlier than the next event's
        # time, as the run loop would not compute it (kobot_exc.c leaves such a case to it)
        if st is not None and self.t == st.deadline and self.t > st.t:
            st.deadline_stale = 1


class Machine(ExceptionModel, MmioBus):
    """The CPU, memory, interrupt controller and scheduler; peripherals attach with ``map``."""

    def __init__(self, image: FirmwareImage, fast_hook: bool = True,
                 cycle_model: bool = True) -> None:
        self.image = image
        self.cycle_model = cycle_model
        self.uc = uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB | UC_MODE_MCLASS)
        uc.ctl_set_cpu_model(A.UC_CPU_ARM_CORTEX_M3)
        flash = image.flash[:FLASH_SIZE]
        uc.mem_map(FLASH_BASE, FLASH_SIZE)
        uc.mem_write(FLASH_BASE, flash)
        uc.mem_map(0, FLASH_SIZE)  # boot from main flash: aliased at 0 (BOOT0 = 0)
        uc.mem_write(0, flash)
        uc.mem_map(SRAM_BASE, 0x10000)  # 20 KB on the C8; the rest reads as unmapped on silicon
        uc.mem_map(0xFFFFF000, 0x1000)  # EXC_RETURN fetches land here (intr 8 fires first)
        self._regbuf = ctypes.c_uint64(0)
        self._regref = ctypes.byref(self._regbuf)
        self._st = ClockState()       # t, icount, deadline: shared with the C block hook
        self._flash = flash
        self._init_cycle_tables(flash)
        self._init_state()
        self._wfi_addrs, self._cpsie_addrs = self._scan_code(flash)
        self._wfi_set = set(self._wfi_addrs)
        self._batches()
        self._install_hooks(fast_hook)
        from kobot.emulator.stm32.core_periph import Scs
        self.scs = Scs(self)
        self.map(0xE000E000, 0x1000, self.scs)

    def _init_cycle_tables(self, flash: bytes) -> None:
        """The cycle model's per-block table (decoded once, cycles.block_cost) and the
        operand-dependent instructions (divides, long multiplies), shared with the C hooks."""
        st = self._st
        self._flash_buf = ctypes.create_string_buffer(bytes(flash), FLASH_SIZE)
        st.flash = ctypes.cast(self._flash_buf, ctypes.c_void_p)
        st.flash_base = FLASH_BASE
        st.flash_size = FLASH_SIZE
        st.cycle_model = 1 if self.cycle_model else 0
        self._blocks = (BlockEntry * (FLASH_SIZE // 2))()
        st.table = ctypes.addressof(self._blocks)
        self._miss_cb = MISS_FN(self._decode_block)
        st.miss = ctypes.cast(self._miss_cb, ctypes.c_void_p).value
        self._dyn = (ctypes.c_int32 * (FLASH_SIZE // 2))()
        self._dyn_addrs = cyc.scan_dynamic(flash, FLASH_BASE)
        for a, kind in self._dyn_addrs:
            self._dyn[(a - FLASH_BASE) >> 1] = kind
        st.dyn_kind = ctypes.addressof(self._dyn)
        st.reg_read = ctypes.cast(U.uclib.uc_reg_read, ctypes.c_void_p).value
        self._py_blocks: dict[tuple[int, int], cyc.BlockCost | None] = {}

    def _init_state(self) -> None:
        """Clock, scheduler, spin bookkeeping, peripheral regions and the exception state."""
        self.sysclk_hz = 8_000_000
        self.tq_per_cycle = TQ_HZ // self.sysclk_hz
        self.set_flash_timing(0, True)
        self._events: list = []
        self._seq = itertools.count()
        self._stop_reason = None
        self._polls: dict = {}
        self._last_write: dict = {}
        self._c_poll_entries: dict = {}  # region -> {offset: C entry address} (mmio.py)
        self._st_addr = ctypes.addressof(self._st)
        self._st.poll_epoch = self._poll_ep = 1  # the C poll slots start at epoch 0: empty
        self.spin_compression = True
        self.max_spin_tq = TQ_HZ // 40_000  # 25 us
        self._py_spins = 0
        self.peripherals: list = []
        self._regions: list[tuple[int, int, object]] = []
        self._region_rd: list = []
        self._region_wr: list = []
        self._region_c: list = []
        self._c_region_list: list = []  # the C regions with published entries (invalidate)
        self._c_regions_of: dict[int, list] = {}  # id(periph) -> its C regions (invalidate)
        self._region_of: dict[int, int] = {}
        self._region_cbs: list = []
        self._published = False
        self.resets = 0
        self.reset_log: list[tuple[int, str]] = []
        self.exception_log: list[tuple[int, int]] = []
        self._init_exception_state()
        self.sleeping = False
        self.locked_up = None

    def _install_hooks(self, fast_hook: bool) -> None:
        """The block, divide and unmasking hooks (C when the compiled library loads, else their
        Python twins), the interrupt hook and a stop at every WFI."""
        uc = self.uc
        self._lib = lib = fasthook.load() if fast_hook else None
        self._c_hooks: list = []
        if lib is not None:
            self._st.stop = ctypes.cast(U.uclib.uc_emu_stop, ctypes.c_void_p).value
            self._c_hook(UC_HOOK_BLOCK, lib.kobot_block_hook, 1, 0)
            for a, _kind in self._dyn_addrs:
                self._c_hook(UC_HOOK_CODE, lib.kobot_dyn_hook, a, a)
            for a in self._cpsie_addrs:
                self._c_hook(UC_HOOK_CODE, lib.kobot_unmask_hook, a, a)
            self._py_read_cb = PY_READ_FN(self._py_read)
            self._py_write_cb = PY_WRITE_FN(self._py_write)
            self._events_cb = EVENTS_FN(self._in_run_events)
            self._st.events = ctypes.cast(self._events_cb, ctypes.c_void_p).value
            self._c_hook(UC_HOOK_INTR, lib.kobot_intr_hook, 1, 0)
            for a in self._wfi_addrs:
                self._c_hook(UC_HOOK_CODE, lib.kobot_wfi_hook, a, a)
            self._init_c_exceptions()
            self.fast_hook = True
        else:
            uc.hook_add(UC_HOOK_INTR, self._on_intr)
            for a in self._wfi_addrs:
                uc.hook_add(UC_HOOK_CODE, self._on_wfi, begin=a, end=a)
            uc.hook_add(UC_HOOK_BLOCK, self._on_block)
            for a, _kind in self._dyn_addrs:
                uc.hook_add(UC_HOOK_CODE, self._on_dyn, begin=a, end=a)
            for a in self._cpsie_addrs:
                uc.hook_add(UC_HOOK_CODE, self._on_cpsie, begin=a, end=a)
            self.fast_hook = False

    def _c_hook(self, kind: int, fn, begin: int, end: int) -> None:
        hh = U.uc_hook_h()
        status = U.uclib.uc_hook_add(self.uc._uch, ctypes.byref(hh), kind,
                                     ctypes.cast(fn, ctypes.c_void_p),
                                     ctypes.cast(ctypes.pointer(self._st), ctypes.c_void_p),
                                     begin, end)
        if status != 0:
            raise UcError(status)
        self._c_hooks.append(hh)

    # ------------------------------------------------------------------ cycle model
    def set_flash_timing(self, latency: int, prefetch: bool) -> None:
        """FLASH_ACR: LATENCY wait states and the prefetch buffer (PRFTBS) the fetches see."""
        self._st.flash_ws = latency
        self._st.prefetch = 1 if prefetch else 0

    def _block_cost(self, addr: int, size: int) -> cyc.BlockCost | None:
        if FLASH_BASE <= addr and addr - FLASH_BASE + size <= FLASH_SIZE:
            off = addr - FLASH_BASE
        elif addr + size <= FLASH_SIZE:
            off = addr
        else:
            return None
        return cyc.block_cost(self._flash[off:off + size], addr)

    def _decode_block(self, addr: int, size: int) -> None:
        """A block the C hook has not seen (at this size): decode it into its table entry."""
        off = addr - FLASH_BASE if addr >= FLASH_BASE else addr
        e = self._blocks[off >> 1]
        bc = self._block_cost(addr, size)
        e.n_instr, e.cycles0 = bc.n_instr, bc.cycles0
        e.literal_loads, e.lines = min(bc.literal_loads, 255), min(bc.lines, 255)
        e.end, e.first_wide = bc.end, 1 if bc.first_wide else 0
        e.size = size

    # ------------------------------------------------------------------ registers (fast path)
    def rr(self, reg: int) -> int:
        """A 32-bit core register through the C API (the binding's reg_read is slow)."""
        U.uclib.uc_reg_read(self.uc._uch, reg, self._regref)
        return self._regbuf.value & 0xFFFFFFFF

    def rw(self, reg: int, value: int) -> None:
        self._regbuf.value = value & 0xFFFFFFFF
        U.uclib.uc_reg_write(self.uc._uch, reg, self._regref)

    # ------------------------------------------------------------------ code scan
    @staticmethod
    def _scan_code(flash: bytes):
        """Addresses of WFI (0xBF30), and of CPSIE I (0xB662) and MSR to a mask register (either may
        unmask), on instruction boundaries, found by walking the image from each halfword as
        Thumb (data decoded as code never executes, so a false hit costs nothing)."""
        wfi, cpsie = [], []
        for i in range(0, len(flash) - 1, 2):
            hw = flash[i] | flash[i + 1] << 8
            if hw == 0xBF30:
                wfi.append(FLASH_BASE + i)
            elif hw == 0xB662:
                cpsie.append(FLASH_BASE + i)
            elif (hw & 0xFFF0) == 0xF380 and i + 3 < len(flash):
                # MSR PRIMASK/BASEPRI/BASEPRI_MAX/FAULTMASK, Rn (T1: F38n 88ss, SYSm 0x10..0x13):
                # restoring a saved PRIMASK of 0 unmasks like CPSIE I, and a pending interrupt
                # is taken right after it (ARMv7-M ARM B5.2.3), not at the next event
                hw2 = flash[i + 2] | flash[i + 3] << 8
                if (hw2 & 0xFF00) == 0x8800 and 0x10 <= (hw2 & 0xFF) <= 0x13:
                    cpsie.append(FLASH_BASE + i)
        return wfi, cpsie


    def request_check(self) -> None:
        """A register write may have changed what is pending: stop at the next block and look.
        (Stopping inside a memory access would make Unicorn restart the instruction, and
        repeat its side effect.)"""
        self._st.stop_flag = 1  # _stop_flag, without the property (every pended interrupt)

    def mem_read(self, addr: int, n: int) -> bytes:
        # the C API directly (the binding's wrapper copies twice): every exception return
        buf = ctypes.create_string_buffer(n)
        status = U.uclib.uc_mem_read(self.uc._uch, addr, buf, n)
        if status:
            raise UcError(status)
        return buf.raw

    def mem_write(self, addr: int, data: bytes) -> None:
        data = bytes(data)
        status = U.uclib.uc_mem_write(self.uc._uch, addr, data, len(data))
        if status:
            raise UcError(status)

    def read_u32(self, addr: int) -> int:
        return struct.unpack("<I", self.mem_read(addr, 4))[0]

    # ------------------------------------------------------------------ scheduler
    def schedule(self, t: int, fn, in_run: bool = False) -> Event:
        """Call ``fn`` at virtual time ``t``. ``in_run``: ``fn`` only changes peripheral state
        (registers, flags, interrupt lines, other events), never the core's registers, so it
        may run inside a run when its time comes (see :meth:`_in_run_events`)."""
        st = self._st
        now = st.t
        if t < now:  # noqa: PLR1730 (max(), without the builtin call: every event)
            t = now
        ev = Event(t, fn, in_run, st)
        heapq.heappush(self._events, (t, next(self._seq), ev))
        if t < st.deadline:  # noqa: PLR1730 (a ctypes field: written only when it moves)
            st.deadline = t
        return ev

    def after_s(self, seconds: float) -> int:
        return self.t + round(seconds * TQ_HZ)

    def set_sysclk(self, hz: int) -> None:
        for p in self.peripherals:
            rebase = getattr(p, "rebase_clock", None)
            if rebase:
                rebase()
        self.sysclk_hz = hz
        self.tq_per_cycle = TQ_HZ // hz
        self.invalidate()

    def _run_due_events(self) -> None:
        ev_heap = self._events
        while ev_heap and ev_heap[0][0] <= self.t:
            _, _, ev = heapq.heappop(ev_heap)
            if not ev.cancelled:
                ev.fn()

    def _in_run_events(self) -> int:
        """The C block hook reached the deadline before the run's end: run the due events
        here if they are all ``in_run`` ones and none asks for a look (an interrupt pending,
        a check requested), then move the deadline on and let the run go on (1). Otherwise 0:
        the run stops and the run loop does what it did at every deadline (the events left,
        then exceptions). Either way the events run at the same time, in the same order."""
        try:
            st = self._st
            heap = self._events
            pop = heapq.heappop
            t = st.t
            while heap and heap[0][0] <= t:
                ev = heap[0][2]
                if not ev.cancelled:
                    if not ev.in_run:
                        return 0
                    pop(heap)
                    ev.fn()
                    if st.stop_flag and not st.c_exc:
                        return 0
                else:
                    pop(heap)
            while heap and heap[0][2].cancelled:  # _next_event_t, inline
                pop(heap)
            end = st.run_end
            deadline = heap[0][0] if heap and heap[0][0] <= end else end
            st.deadline = deadline
            st.deadline_stale = 0
            return 1 if st.t < deadline else 0
        except BaseException as exc:  # noqa: BLE001 (re-raised after emu_start)
            self._hook_failed(exc)
            return 0

    def _next_event_t(self) -> int | None:
        ev_heap = self._events
        while ev_heap and ev_heap[0][2].cancelled:
            heapq.heappop(ev_heap)
        return ev_heap[0][0] if ev_heap else None

    # ------------------------------------------------------------------ hooks
    def _on_block(self, uc, addr, size, _):
        """The Python twin of kobot_block_hook (fast_block_hook.c): same arithmetic."""
        st = self._st
        if st.stop_flag or st.t >= st.deadline:
            uc.emu_stop()
            return
        key = (addr, size)
        if key in self._py_blocks:
            bc = self._py_blocks[key]
        else:
            bc = self._py_blocks[key] = self._block_cost(addr, size)
        ws = 0
        if bc is not None:
            n = bc.n_instr
            ws = st.flash_ws
            c = bc.cycles0 + ws * (bc.literal_loads + (0 if st.prefetch else bc.lines))
        else:
            n = c = max(1, size // 2)
        if st.cycle_model:
            if st.prev_kind and addr != st.prev_end:
                c += cyc.refill_cycles(st.prev_kind, addr, bool(bc and bc.first_wide), ws)
        else:
            c = n
        st.prev_end = addr + size
        st.prev_kind = bc.end if bc is not None else 0
        st.cur_block = addr
        st.icount += n
        st.cycles += c
        st.t += c * st.tq_per_cycle

    def _on_dyn(self, uc, addr, size, _):
        """The Python twin of kobot_dyn_hook."""
        st = self._st
        off = addr - FLASH_BASE if addr >= FLASH_BASE else addr
        kind = self._dyn[off >> 1]
        if not kind or not st.cycle_model:
            return
        f = self._flash
        hw1, hw2 = f[off] | f[off + 1] << 8, f[off + 2] | f[off + 3] << 8
        extra = cyc.dynamic_extra_cycles(kind, self.rr(A.UC_ARM_REG_R0 + (hw1 & 0xF)),
                                         self.rr(A.UC_ARM_REG_R0 + (hw2 & 0xF)))
        st.cycles += extra
        st.t += extra * st.tq_per_cycle

    # the clock lives in the C-shared structure
    t = property(lambda self: self._st.t, lambda self, v: setattr(self._st, "t", v))
    icount = property(lambda self: self._st.icount,
                      lambda self, v: setattr(self._st, "icount", v))
    deadline = property(lambda self: self._st.deadline,
                        lambda self, v: setattr(self._st, "deadline", max(0, v)))
    _stop_flag = property(lambda self: bool(self._st.stop_flag),
                          lambda self, v: setattr(self._st, "stop_flag", 1 if v else 0))
    _cur_block = property(lambda self: self._st.cur_block)

    cycles = property(lambda self: self._st.cycles,
                      lambda self, v: setattr(self._st, "cycles", v))

    @property
    def tq_per_cycle(self) -> int:
        return self._st.tq_per_cycle

    @tq_per_cycle.setter
    def tq_per_cycle(self, v: int) -> None:
        self._st.tq_per_cycle = v

    def _add_cycles(self, n: int) -> None:
        self._st.cycles += n
        self._st.t += n * self._st.tq_per_cycle

    def _on_intr(self, uc, intno, _):
        self._stop_reason = self._intr_reason(intno)
        uc.emu_stop()

    @staticmethod
    def _intr_reason(intno: int) -> str:
        if intno == 0x200:  # kobot_exc.c WFI_STOP: the sleep goes on in the run loop
            return "wfi"
        intno &= 0xFF
        if intno == 8:      # EXCP_EXCEPTION_EXIT
            return "exc_return"
        if intno in (1, 7, 9):  # UDEF, BKPT (no debugger), NOCP: escalate
            return "fault"
        return f"intr{intno}"

    def _on_wfi(self, uc, addr, size, _):
        self._stop_reason = "wfi"  # Unicorn halts at the WFI itself, PC after it

    def _on_cpsie(self, uc, addr, size, _):
        if any(self.pending):
            self.request_check()

    # ------------------------------------------------------------------ reset
    def reset(self, cause: str = "power_on") -> None:
        """System reset: core and peripherals to their reset state; SRAM keeps its contents."""
        self.resets += 1
        self.reset_log.append((self.t, cause))
        for r in range(A.UC_ARM_REG_R0, A.UC_ARM_REG_R12 + 1):
            self.rw(r, 0)
        self.rw(A.UC_ARM_REG_PRIMASK, 0)
        self.rw(A.UC_ARM_REG_BASEPRI, 0)
        self.rw(A.UC_ARM_REG_CONTROL, 0)
        self._clear_active()
        self.ipsr = 0
        self.pending[:] = bytes(len(self.pending))
        self.level[:] = bytes(len(self.level))
        self.enabled[:] = bytes(len(self.enabled))
        self.prio[:] = bytes(len(self.prio))
        self.prigroup = 0
        self.vtor = 0
        self.sleeping = False
        self.locked_up = None
        self._events.clear()
        self.set_sysclk(8_000_000)
        for p in self.peripherals:
            p.reset(cause)
        self.rw(A.UC_ARM_REG_MSP, self.read_u32(0))
        self.rw(A.UC_ARM_REG_XPSR, 0x0100_0000)
        self.pc = self.read_u32(4) & ~1
        self._st.prev_kind = 0
        self.invalidate()

    # ------------------------------------------------------------------ running
    def run_until(self, t_end: int) -> None:
        """Execute until virtual time ``t_end``, servicing events and exceptions."""
        uc = self.uc
        st = self._st
        uch, start = uc._uch, U.uclib.uc_emu_start
        ev_heap = self._events
        self.invalidate()  # whatever the caller changed in the models since the last run
        st.run_end = t_end
        while st.t < t_end:
            if ev_heap and ev_heap[0][0] <= st.t:
                self._run_due_events()
            if self.locked_up:
                nxt = self._next_event_t()
                self.t = t_end if nxt is None else min(t_end, max(self.t, nxt))
                continue
            if any(self.pending) and self._take():
                self.sleeping = False
                self.pc = self.rr(A.UC_ARM_REG_PC)
                continue
            if self.sleeping:
                # WFI: asleep until an event makes an exception pending (any priority wakes)
                if self._best_pending() is not None:
                    self.sleeping = False
                    continue
                nxt = self._next_event_t()
                self.t = t_end if nxt is None else min(t_end, max(self.t, nxt))
                continue
            nxt = self._next_event_t()
            st.deadline = t_end if nxt is None or nxt > t_end else nxt
            st.deadline_stale = 0
            self._stop_reason = None
            st.stop_flag = st.intr = 0
            try:
                # the C API directly: the binding's wrapper costs as much as a short run
                uc._hook_exception = None
                status = start(uch, self.pc | 1, 0xFFFFFFFF, 0, 0)
                if uc._hook_exception is not None:
                    raise uc._hook_exception
                if status:
                    raise UcError(status)
            except UcError as e:
                self.pc = self.rr(A.UC_ARM_REG_PC)
                self.last_fault = (self.pc, str(e))
                self._fault(self.pc)
                self.pc = self.rr(A.UC_ARM_REG_PC)
                continue
            pc = self.rr(A.UC_ARM_REG_PC)
            reason = self._stop_reason or (st.intr and self._intr_reason(st.intr))
            if reason == "exc_return":
                self._exception_return(pc | 1)
                pc = self.rr(A.UC_ARM_REG_PC)
            elif reason == "wfi":
                if pc in self._wfi_set:
                    pc += 2
                self.sleeping = True
                # code that sleeps between two reads of a status register is not spinning on
                # it: the LLC's 1 ms slave poll read SR1 as a "spin" and jumped up to 25 us
                # with the I2C interrupts masked, a stretch the BCM2835 master mishandles
                self._clear_polls()
            elif reason == "fault":
                self._fault(pc)
                pc = self.rr(A.UC_ARM_REG_PC)
            self.pc = pc

    def run_for(self, seconds: float) -> None:
        self.run_until(self.t + round(seconds * TQ_HZ))

    @property
    def time_s(self) -> float:
        return self.t / TQ_HZ
