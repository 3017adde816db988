"""Loads the C hot paths (fast_block_hook.c: the block hook with the cycle model, the divide and
long-multiply hook, the unmasking hook, the MMIO trampolines with published register values and
the spin-wait bookkeeping of the status registers they answer; kobot_exc.c: exception entry and
return inside a run),
compiling them on first use with the host C compiler into the user's cache; without a compiler
the machine keeps Python hooks (same results, several times slower)."""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
from pathlib import Path

SRC = Path(__file__).with_name("fast_block_hook.c")
SOURCES = (SRC, Path(__file__).with_name("kobot_exc.c"))  # the second is #included by the first

_u8, _u16, _u32, _u64, _vp = (ctypes.c_uint8, ctypes.c_uint16, ctypes.c_uint32, ctypes.c_uint64,
                               ctypes.c_void_p)


class ClockState(ctypes.Structure):
    _fields_ = [("t", _u64), ("icount", _u64), ("cycles", _u64), ("deadline", _u64),
                ("tq_per_cycle", _u64), ("stop_flag", _u32), ("cur_block", _u32),
                ("flash_base", _u32), ("flash_size", _u32), ("flash", _vp), ("stop", _vp),
                ("cycle_model", _u32), ("flash_ws", _u32), ("prefetch", _u32),
                ("prev_end", _u32), ("prev_kind", _u32), ("pad0", _u32),
                ("table", _vp), ("miss", _vp),
                ("pending", _vp), ("n_pending", _u32), ("pad1", _u32),
                ("reg_read", _vp), ("dyn_kind", _vp), ("mmio_fast", _u64),
                ("max_spin_tq", _u64), ("spins", _u64), ("enabled", _vp),
                ("poll_epoch", _u32), ("poll_live", _u32), ("spin_enabled", _u32),
                ("poll_overflow", _u32), ("events", _vp), ("run_end", _u64),
                ("in_run_events", _u64),
                # the exception model shared with kobot_exc.c
                ("c_exc", _u32), ("intr", _u32), ("n_active", _u32), ("ipsr", _u32),
                ("prigroup", _u32), ("vtor", _u32), ("ccr", _u32), ("deadline_stale", _u32),
                ("active", _vp), ("act_count", _vp), ("level", _vp), ("prio", _vp),
                ("reg_read_batch", _vp), ("reg_write_batch", _vp), ("mem_read", _vp),
                ("mem_write", _vp), ("regid", ctypes.c_int32 * 13), ("pad2", _u32),
                ("c_entries", _u64), ("c_returns", _u64), ("reg_write", _vp)]


class BlockEntry(ctypes.Structure):
    _fields_ = [("size", _u16), ("n_instr", _u16), ("cycles0", _u16), ("literal_loads", _u8),
                ("lines", _u8), ("end", _u8), ("first_wide", _u8), ("pad", _u16)]


POLL_SLOTS = 8
REG_POLL, REG_HITS = 1, 2  # fast_block_hook.c: spin bookkeeping in C; count and OR the reads


class RegEntry(ctypes.Structure):
    _fields_ = [("valid_until", _u64), ("t0", _u64), ("div", _u64), ("base", _u32),
                ("mask", _u32), ("epoch", _u32), ("flags", _u32), ("hits", _u32),
                ("seen_or", _u32), ("slot_block", _u32 * POLL_SLOTS),
                ("slot_value", _u32 * POLL_SLOTS), ("slot_epoch", _u32 * POLL_SLOTS)]


class Region(ctypes.Structure):
    _fields_ = [("clock", _vp), ("regs", _vp), ("n_regs", _u32), ("epoch", _u32),
                ("region", _u32), ("pad", _u32), ("read", _vp), ("write", _vp)]


class ScsState(ctypes.Structure):
    _fields_ = [("clock", _vp), ("enabled", _vp), ("prio", _vp), ("n_irq", _u32),
                ("slow", _u32), ("region", _u32), ("pad", _u32), ("write", _vp), ("read", _vp)]


MISS_FN = ctypes.CFUNCTYPE(None, _u32, _u32)
PY_READ_FN = ctypes.CFUNCTYPE(_u64, _u32, _u32, _u32)
PY_WRITE_FN = ctypes.CFUNCTYPE(None, _u32, _u32, _u32, _u64)
EVENTS_FN = ctypes.CFUNCTYPE(_u32)

_lib = None
_tried = False


def load():
    """The compiled hook library, or None."""
    global _lib, _tried
    if _tried:
        return _lib
    _tried = True
    if os.environ.get("KOBOT_ELF_PYTHON_HOOK"):
        return None
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if not cc or not all(p.is_file() for p in SOURCES):
        return None
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in SOURCES)).hexdigest()[:16]
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "kobot"
    so = cache / f"fast_block_hook-{digest}.so"
    if not so.exists():
        cache.mkdir(parents=True, exist_ok=True)
        tmp = so.with_suffix(f".{os.getpid()}.tmp")
        r = subprocess.run([cc, "-O2", "-shared", "-fPIC", str(SRC), "-o", str(tmp)], check=False,
                           capture_output=True)
        if r.returncode != 0:
            return None
        os.replace(tmp, so)
    _lib = ctypes.CDLL(str(so))
    _lib.kobot_dynamic_extra.restype = _u32
    _lib.kobot_dynamic_extra.argtypes = [ctypes.c_int, _u32, _u32]
    _lib.kobot_poll_note.restype = _u32
    _lib.kobot_poll_note.argtypes = [_vp, _vp, _u32]
    _lib.kobot_take.restype = ctypes.c_int
    _lib.kobot_take.argtypes = [_vp, _vp, _u32]
    return _lib
