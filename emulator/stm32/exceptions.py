"""The Cortex-M3 exception model of machine.py (PM0056 2.3, ARMv7-M B1.5): priorities (NVIC_IPR/SHPR
with 4 implemented bits, AIRCR.PRIGROUP, PRIMASK, BASEPRI), pending and level-sensitive lines,
entry with the stacked frame, return through EXC_RETURN, tail-chaining, escalation to HardFault
and lock-up. A mixin of :class:`kobot.emulator.stm32.machine.Machine` (it uses the machine's
core registers, memory and clock)."""

from __future__ import annotations

import ctypes
import struct

from unicorn import UcError
from unicorn import arm_const as A
from unicorn.unicorn_py3 import unicorn as U

from kobot.emulator.stm32.cortex import EXC_HARDFAULT, EXC_NMI, EXC_RESET, N_IRQ
from kobot.emulator.stm32.image import FLASH_BASE

_FRAME = struct.Struct("<8I")
_U32 = struct.Struct("<I")
_REG_FRAME = (A.UC_ARM_REG_R0, A.UC_ARM_REG_R1, A.UC_ARM_REG_R2, A.UC_ARM_REG_R3,
              A.UC_ARM_REG_R12, A.UC_ARM_REG_LR)


class _RegBatch:
    """Several core registers read or written in one call of the C API."""

    def __init__(self, uch, regs) -> None:
        n = len(regs)
        self.uch, self.n = uch, n
        self.ids = (ctypes.c_int32 * n)(*regs)
        self.vals = (ctypes.c_uint64 * n)()
        base = ctypes.addressof(self.vals)
        self.ptrs = (ctypes.c_void_p * n)(*[base + 8 * i for i in range(n)])

    def read(self) -> list[int]:
        U.uclib.uc_reg_read_batch(self.uch, self.ids, self.ptrs, self.n)
        return self.vals[:]  # 32-bit registers: the upper halves are never written (stay 0)

    def write(self, values) -> None:
        self.vals[:] = [v & 0xFFFFFFFF for v in values]
        U.uclib.uc_reg_write_batch(self.uch, self.ids, self.ptrs, self.n)



_ACTIVE_DEPTH = 64  # kobot_exc.c ACTIVE_DEPTH


class ExceptionModel:
    """NVIC state and exception entry/return (the machine's ``pending``, ``enabled``, ``level``,
    ``prio``, ``active``, ``ipsr`` and the register batches of :meth:`_batches`). The state the
    C twin (kobot_exc.c) shares lives in the machine's C structure: the active stack, IPSR,
    PRIGROUP, VTOR and CCR; the byte arrays are shared by address."""

    def _init_exception_state(self) -> None:
        st = self._st
        n = 16 + N_IRQ
        self._act = (ctypes.c_uint8 * _ACTIVE_DEPTH)()  # the active stack, st.n_active deep
        st.active = ctypes.addressof(self._act)
        self.act_count = bytearray(n)          # per exception: on the active stack
        self.pending = bytearray(n)  # shared with the C hooks (never resized)
        self.enabled = bytearray(n)
        self.level = bytearray(n)
        self.prio = bytearray(n)     # raw 8-bit priority fields
        self._views = {}
        for name in ("act_count", "pending", "enabled", "level", "prio"):
            view = self._views[name] = (ctypes.c_uint8 * n).from_buffer(getattr(self, name))
            setattr(st, name, ctypes.addressof(view))
        self._pending_view, self._enabled_view = self._views["pending"], self._views["enabled"]
        st.n_pending = n
        st.n_active = st.ipsr = st.prigroup = st.vtor = st.ccr = 0
        self.trace_exceptions = False

    def _init_c_exceptions(self) -> None:
        """Entry and return in C (kobot_exc.c): the Unicorn calls it makes, the register ids."""
        st = self._st
        for field in ("reg_read_batch", "reg_write_batch", "mem_read", "mem_write", "reg_write"):
            setattr(st, field, ctypes.cast(getattr(U.uclib, "uc_" + field), ctypes.c_void_p).value)
        st.regid[:] = [A.UC_ARM_REG_CONTROL, A.UC_ARM_REG_PSP, A.UC_ARM_REG_MSP, A.UC_ARM_REG_XPSR,
                       A.UC_ARM_REG_R0, A.UC_ARM_REG_R1, A.UC_ARM_REG_R2, A.UC_ARM_REG_R3,
                       A.UC_ARM_REG_R12, A.UC_ARM_REG_LR, A.UC_ARM_REG_PC, A.UC_ARM_REG_PRIMASK,
                       A.UC_ARM_REG_BASEPRI]
        st.c_exc = 0 if self.trace_exceptions else 1

    # the shared state (st: the C structure)
    ipsr = property(lambda self: self._st.ipsr, lambda self, v: setattr(self._st, "ipsr", v))
    prigroup = property(lambda self: self._st.prigroup,
                        lambda self, v: setattr(self._st, "prigroup", v))
    vtor = property(lambda self: self._st.vtor, lambda self, v: setattr(self._st, "vtor", v))

    @property
    def active(self) -> list[int]:
        """The active exceptions, outermost first (a copy)."""
        return self._act[:self._st.n_active]

    @property
    def trace_exceptions(self) -> bool:
        """Log every exception entry in ``exception_log`` (Python then takes every one)."""
        return self._trace

    @trace_exceptions.setter
    def trace_exceptions(self, on: bool) -> None:
        self._trace = bool(on)
        if getattr(self, "_lib", None) is not None:
            self._st.c_exc = 0 if on else 1

    def _push_active(self, exc: int) -> None:
        st = self._st
        if st.n_active >= _ACTIVE_DEPTH:
            raise RuntimeError("exception nesting deeper than the model's stack")
        self._act[st.n_active] = exc
        st.n_active += 1
        self.act_count[exc] += 1

    def _pop_active(self) -> int:
        st = self._st
        st.n_active -= 1
        exc = self._act[st.n_active]
        self.act_count[exc] -= 1
        return exc

    def _clear_active(self) -> None:
        while self._st.n_active:
            self._pop_active()

    def _take(self) -> bool:
        """Enter the takeable exception, if there is one (C when it can: kobot_take)."""
        if self._st.c_exc:
            r = self._lib.kobot_take(self.uc._uch, self._st_addr, self.pc)
            if r >= 0:
                return r > 0
        exc = self._takeable()
        if exc is None:
            return False
        self._enter(exc, self.pc)
        return True

    def _batches(self) -> None:
        uch = self.uc._uch
        self._rb_entry = _RegBatch(uch, (A.UC_ARM_REG_CONTROL, A.UC_ARM_REG_PSP, A.UC_ARM_REG_MSP,
                                         A.UC_ARM_REG_XPSR, *_REG_FRAME))
        self._rb_masks = _RegBatch(uch, (A.UC_ARM_REG_PRIMASK, A.UC_ARM_REG_BASEPRI))
        self._rb_dispatch = _RegBatch(uch, (A.UC_ARM_REG_LR, A.UC_ARM_REG_XPSR, A.UC_ARM_REG_PC))
        self._rb_sps = _RegBatch(uch, (A.UC_ARM_REG_PSP, A.UC_ARM_REG_MSP, A.UC_ARM_REG_CONTROL))
        self._rb_return = {sp: _RegBatch(uch, (*_REG_FRAME, sp))
                           for sp in (A.UC_ARM_REG_MSP, A.UC_ARM_REG_PSP)}
        self._rb_xpsr_pc = _RegBatch(uch, (A.UC_ARM_REG_XPSR, A.UC_ARM_REG_PC))
        # the MSP-only cases (no process stack: both images) in one call each
        self._rb_dispatch_msp = _RegBatch(uch, (A.UC_ARM_REG_MSP, A.UC_ARM_REG_LR,
                                                A.UC_ARM_REG_XPSR, A.UC_ARM_REG_PC))
        self._rb_return_msp = _RegBatch(uch, (*_REG_FRAME, A.UC_ARM_REG_MSP, A.UC_ARM_REG_XPSR,
                                              A.UC_ARM_REG_PC))


    def group_prio(self, exc: int) -> int:
        if exc == EXC_RESET:
            return -3
        if exc == EXC_NMI:
            return -2
        if exc == EXC_HARDFAULT:
            return -1
        mask = 0xFF & ~((1 << (self.prigroup + 1)) - 1) if self.prigroup < 7 else 0
        return (self.prio[exc] & 0xF0) & mask

    def exec_prio(self, active=None) -> int:
        active = self.active if active is None else active
        p = 256
        for e in active:
            p = min(p, self.group_prio(e))
        primask, basepri = self._rb_masks.read()
        if primask & 1:
            p = min(p, 0)
        basepri &= 0xF0
        if basepri:
            p = min(p, basepri)
        return p

    def set_pending(self, exc: int) -> None:
        if not self.pending[exc]:
            self.pending[exc] = 1
            self.request_check()

    def clear_pending(self, exc: int) -> None:
        self.pending[exc] = 0

    def irq_level(self, irq: int, level: bool) -> None:
        """A peripheral's interrupt line (level-sensitive, PM0056 4.3.9): the NVIC latches it
        pending while it is high and the interrupt is not active; an ISR that returns with
        the line still high finds it pending again."""
        exc = 16 + irq
        self.level[exc] = 1 if level else 0
        if level and not self.act_count[exc]:
            self.set_pending(exc)

    def relatch_irqs(self) -> None:
        for exc in range(16, 16 + N_IRQ):
            if self.level[exc] and not self.act_count[exc]:
                self.pending[exc] = 1

    def _best_pending(self, need_enabled=True):
        pend = self.pending
        exc = pend.find(1, 2)  # the set bits only, found in C (this runs at every exception)
        if exc < 0:
            return None
        enabled, prio = self.enabled, self.prio
        best, best_p = None, 1 << 30
        while exc >= 0:
            if exc < 16 or enabled[exc] or not need_enabled:
                gp = self.group_prio(exc)
                # sub-priority and number break ties: full priority, then number
                key = (gp << 10) | (prio[exc] << 1) if exc > 3 else gp
                if key < best_p:
                    best, best_p = exc, key
            exc = pend.find(1, exc + 1)
        return best

    def _takeable(self):
        exc = self._best_pending()
        if exc is None:
            return None
        if exc >= 16:
            # refresh level-sensitive lines: a source cleared since it was latched
            pass
        if self.group_prio(exc) < self.exec_prio():
            return exc
        return None

    def _vector(self, exc: int) -> int:
        a = self.vtor + 4 * exc
        # the vector table in flash (the image's, at 0 or 0x08000000) is read from the image
        # bytes, as the cycle model reads its code: the core cannot program flash here
        off = a - FLASH_BASE if a >= FLASH_BASE else a
        if 0 <= off <= len(self._flash) - 4 and (a < len(self._flash) or a >= FLASH_BASE):
            return _U32.unpack_from(self._flash, off)[0]
        return self.read_u32(a)

    def _enter(self, exc: int, return_pc: int) -> None:
        control, psp, msp, xpsr, *regs = self._rb_entry.read()
        on_psp = self.ipsr == 0 and (control & 2)
        sp = psp if on_psp else msp
        xpsr = (xpsr & ~0x1FF) | self.ipsr
        frame_sp = sp - 32
        if self._st.ccr & (1 << 9) and frame_sp & 4:  # STKALIGN (Scs.ccr)
            frame_sp -= 4
            xpsr |= 1 << 9
        else:
            xpsr &= ~(1 << 9)
        try:
            self.mem_write(frame_sp, _FRAME.pack(*regs, return_pc & ~1, xpsr))
        except UcError:
            self._lockup("stacking fault")
            return
        if on_psp:
            self.rw(A.UC_ARM_REG_PSP, frame_sp)
            self.rw(A.UC_ARM_REG_CONTROL, control & ~2)  # handler mode runs on MSP
            exc_return = 0xFFFFFFFD
        else:
            exc_return = 0xFFFFFFF1 if self.ipsr else 0xFFFFFFF9
            self._dispatch(exc, exc_return, msp=frame_sp)
            return
        self._dispatch(exc, exc_return)

    def _dispatch(self, exc: int, exc_return: int, msp: int | None = None) -> None:
        self.pending[exc] = 0
        self._push_active(exc)
        self.ipsr = exc
        if self._trace:
            self.exception_log.append((self.t, exc))
        # LR = EXC_RETURN; xPSR: the T bit, no flags, no IT state; PC = the vector (MSP first,
        # when the frame went on the main stack)
        lr_xpsr_pc = (exc_return, 0x0100_0000 | exc, self._vector(exc) & ~1)
        if msp is None:
            self._rb_dispatch.write(lr_xpsr_pc)
        else:
            self._rb_dispatch_msp.write((msp, *lr_xpsr_pc))
        self._st.prev_kind = 0  # the PC was set from here: no branch of the code to refill
        # entry costs 12 cycles on the M3 (PM0056 2.3.7: latency)
        self._add_cycles(12)

    def _exception_return(self, exc_return: int) -> None:
        if not self._st.n_active:
            self._lockup("exception return in thread mode")
            return
        done = self._pop_active()
        if (done >= 16 or done == EXC_NMI) and self.level[done]:
            self.pending[done] = 1  # a line still high (or CSSF still set: the NMI) pends again
        to_thread = exc_return & 0xF in (0x9, 0xD)
        # tail-chaining: a pending exception that may preempt what we return to runs now
        exc = self._best_pending()
        if exc is not None and self.group_prio(exc) < self.exec_prio():
            self.ipsr = 0
            self._dispatch(exc, exc_return)
            self._add_cycles(-6)  # tail-chain: 6 cycles, not 12+12
            return
        use_psp = exc_return & 0xF == 0xD
        psp, msp, control = self._rb_sps.read()
        sp = psp if use_psp else msp
        try:
            vals = _FRAME.unpack(self.mem_read(sp, 32))
        except UcError:
            self._lockup("unstacking fault")
            return
        xpsr = vals[7]
        sp += 32 + (4 if xpsr & (1 << 9) else 0)
        n = self._st.n_active
        self.ipsr = self._act[n - 1] if n else 0
        if to_thread and n:
            self._clear_active()  # malformed nesting: trust EXC_RETURN
            self.ipsr = 0
        xpsr_pc = ((xpsr & ~0x3FF) | 0x0100_0000 | self.ipsr, vals[6] & ~1)
        if use_psp:
            self._rb_return[A.UC_ARM_REG_PSP].write((*vals[:6], sp))
            self.rw(A.UC_ARM_REG_CONTROL, control | 2)
            self._rb_xpsr_pc.write(xpsr_pc)
        else:  # registers, MSP, xPSR and PC in the order of the three calls it replaces
            self._rb_return_msp.write((*vals[:6], sp, *xpsr_pc))
        self._st.prev_kind = 0
        self._add_cycles(10)

    def _fault(self, pc: int) -> None:
        if self.ipsr == EXC_HARDFAULT or self.act_count[EXC_HARDFAULT]:
            self._lockup("fault in HardFault")
            return
        self.scs.hfsr |= 1 << 30  # FORCED: escalated from a configurable fault
        self._enter(EXC_HARDFAULT, pc)

    def _lockup(self, why: str) -> None:
        """The core locks up (ARMv7-M B1.5.15): it stops executing until a reset; the IWDG
        still runs and resets it."""
        self.locked_up = why
        self.rw(A.UC_ARM_REG_PC, 0xFFFFFFFE & ~1)
        self._st.prev_kind = 0

