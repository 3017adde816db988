"""The cycle model's instruction classes, checked against what we did not write (binutils'
disassembly of both flashed images), its Cortex-M3 TRM figures on known sequences, and the C
and Python hooks computing the same run of the RnB image (published timer reads included)."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from tests.elf_support import FIRMWARE, build_image

pytest.importorskip("unicorn", minversion="2.1")

_CC = r"(eq|ne|cs|cc|mi|pl|vs|vc|hi|ls|ge|lt|gt|le|hs|lo)"


def _expected(mn: str, ops: str):
    """(cycles at 0 wait states, class, branch kind) of one objdump line, from the TRM's table
    3.1 (a conditional branch at its not-taken cost; P charged by the next block)."""
    base = mn if mn in ("teq", "mls", "muls", "bls", "bhi", "bcs", "bcc", "bne", "beq", "bmi",
                        "bpl", "bge", "blt", "bgt", "ble") else re.sub(_CC + "$", "", mn)
    pc_dst = "pc" in ops.split(",")[0] or "pc}" in ops
    if base in ("ldr", "ldrb", "ldrh", "ldrsh", "ldrsb", "str", "strb", "strh"):
        if "[pc" in ops:
            return 2, "lit", 0
        return (2, "other", 2) if pc_dst else (2, "ls", 0)
    if base in ("b", "bl") or re.fullmatch("b" + _CC, mn) or mn in ("cbz", "cbnz"):
        return 1, "other", 1
    if base in ("bx", "blx"):
        return 1, "other", 2
    if base in ("push", "pop", "ldmia", "stmia", "stmdb", "ldm", "stm", "ldmdb"):
        regs = ops[ops.index("{") + 1:ops.index("}")]
        n = 0
        for r in regs.split(","):
            a, _, b = r.strip().partition("-")
            n += int(b[1:]) - int(a[1:]) + 1 if b else 1
        return 1 + n, "other", 2 if "pc" in regs and base in ("pop", "ldmia", "ldm") else 0
    return {"ldrd": (3, "other", 0), "strd": (3, "other", 0), "tbb": (2, "other", 2),
            "tbh": (2, "other", 2), "udiv": (2, "other", 0), "sdiv": (2, "other", 0),
            "umull": (3, "other", 0), "smull": (3, "other", 0), "mla": (2, "other", 0),
            "mls": (2, "other", 0), "isb": (2, "other", 0)}.get(
        base, (1, "other", 2) if base in ("mov", "add") and pc_dst else (1, "other", 0))


@pytest.mark.parametrize("board, elf", [("llc", "llc_bluepill.elf"), ("rnb", "rnb.elf")])
def test_every_instruction_of_both_images_gets_the_trm_cost_of_its_class(board, elf):
    from kobot.emulator.stm32 import cycles
    if not shutil.which("arm-none-eabi-objdump"):
        pytest.skip("arm-none-eabi-objdump not installed")
    build_image(board)
    out = subprocess.run(["arm-none-eabi-objdump", "-d", str(FIRMWARE[board] / "build" / elf)],
                         capture_output=True, text=True, check=True).stdout
    n, wrong = 0, []
    for line in out.splitlines():
        # an instruction line: address, tab, one or two halfwords, tab, mnemonic (a hex dump of
        # data in .rodata, "8003944:\t8e7c   |.", has no second tab)
        m = re.match(r"\s*[0-9a-f]+:\t([0-9a-f]{4})(?: ([0-9a-f]{4}))? *\t(\S+)\s*(.*)", line)
        if not m:
            continue
        hw1 = int(m.group(1), 16)
        hw2 = int(m.group(2), 16) if m.group(2) else None
        if cycles.is_wide(hw1) != (hw2 is not None):
            continue  # a literal pool word objdump shows as data
        mn = m.group(3).split(".")[0]
        n += 1
        got, want = cycles.classify(hw1, hw2), _expected(mn, m.group(4))
        if got != want:
            wrong.append((line.strip(), got, want))
    assert n > 3000
    assert wrong == []


def test_divide_and_long_multiply_costs_grow_with_their_operands_within_the_trm_ranges():
    from kobot.emulator.stm32 import cycles
    assert cycles.div_cycles(5, 7, signed=False) == 2           # quotient 0: early out
    assert cycles.div_cycles(123, 0, signed=False) == 2         # divide by zero
    assert cycles.div_cycles(0xFFFF_FFFF, 1, signed=False) == 12  # a 32-bit quotient
    small = cycles.div_cycles(1000, 10, signed=False)
    assert 2 < small < cycles.div_cycles(1_000_000, 10, signed=False) < 12
    assert cycles.div_cycles((-1000) & 0xFFFF_FFFF, 10, signed=True) == small
    assert cycles.long_mul_cycles(3, 4, signed=False, accumulate=False) == 3
    assert cycles.long_mul_cycles(0x10000, 0x10000, signed=False, accumulate=False) == 5
    assert cycles.long_mul_cycles(0x10000, 0x10000, signed=False, accumulate=True) == 7
    assert cycles.long_mul_cycles(0xFFFF_FFFF, 2, signed=True, accumulate=True) == 4  # -1 x 2


def test_a_block_costs_what_the_trm_says_and_flash_wait_states_add_per_literal_and_line():
    from kobot.emulator.stm32 import cycles
    # ldr r0, [r1]; ldr r2, [r1, #4]; str r2, [r1, #8]; adds r0, #1; ldr r3, [pc, #4]; bne
    code = bytes.fromhex("0868 4a68 8a60 0130 014b fcd1")
    bc = cycles.block_cost(code, 0x0800_0100)
    # 2 + 1 + 1 (pipelined neighbours) + 1 + 2 (literal) + 1 (bne, not taken)
    assert (bc.n_instr, bc.cycles0, bc.literal_loads, bc.end) == (6, 8, 1, cycles.END_DIRECT)
    assert bc.lines == 2  # 12 bytes from 0x100 touch two 64-bit flash lines
    assert cycles.refill_cycles(cycles.END_DIRECT, 0x0800_0100, False, ws=2) == 3
    assert cycles.refill_cycles(cycles.END_INDIRECT, 0x0800_0102, True, ws=2) == 5


def test_the_c_and_python_hooks_compute_the_same_rnb_run():
    from kobot.emulator.stm32.boards import ElfRnbBoard
    image = build_image("rnb")

    def run(fast_hook: bool):
        b = ElfRnbBoard(image, seed=4, fast_hook=fast_hook)
        b.set_ranges_mm([60, 90, None, 130, 70, 100, 120, None])
        b.chip.run_for(0.12)
        m = b.chip.m
        return (m.icount, m.cycles, m.t, m.spins, bytes(m.mem_read(0x2000_0000, 0x1000))), \
            m.mmio_fast_reads

    fast, published = run(True)
    assert published > 10_000  # the timer reads the C path answered itself
    assert run(False)[0] == fast


def test_the_c_and_python_exception_models_compute_the_same_llc_run_under_pi_traffic():
    """The LLC image with the modelled Pi's transactions, its 1 ms SysTick, the ADC's DMA and
    the I2C slave's interrupts: the exception entries, returns, tail-chains and WFI sleeps the C
    model (kobot_exc.c) takes inside a run leave the core where the Python model leaves it."""
    from kobot.emulator.stm32.boards import ElfLlcBoard
    from kobot.protocol.client import LlcClient
    from tests.elf_support import client_for
    image = build_image("llc")

    def run(fast_hook: bool):
        b = ElfLlcBoard(image, seed=2, fast_hook=fast_hook)
        b.chip.run_for(0.03)
        client = client_for(b, LlcClient)
        client.identify()
        client.set_wheel_speeds(0.05, -0.04)
        travel = [0.0, 0.0]
        for k in range(15):
            vl, vr = b.control_tick(tuple(travel), (90, 140, 128, 200))
            travel[0] += vl * 0.02
            travel[1] += vr * 0.02
            if k % 5 == 4:
                client.send_command()
        m = b.chip.m
        state = (m.icount, m.cycles, m.t, m.spins, m.active, m.ipsr,
                 bytes(m.mem_read(0x2000_0000, 0x1000)), tuple(travel))
        return state, (m._st.c_entries, m._st.c_returns)

    fast, (entries, returns) = run(True)
    assert entries > 300 and returns > 300  # SysTick alone: one per ms, taken in C
    slow, (py_entries, _) = run(False)
    assert py_entries == 0
    assert slow == fast
