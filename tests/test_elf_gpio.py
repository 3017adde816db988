"""GPIO input data register of the emulated STM32F103 (emulator/stm32/gpio.py)."""

from __future__ import annotations

import random

from tests.elf_support import build_image


def test_idr_reads_every_pins_level_in_any_configuration():
    """IDR (RM0008 9.2.3) holds each pin's level: what the chip drives on an output, the plant
    or the bus line on an input, the pull on an input with pull-up/down, 0 on an analog input.
    The register is computed in one pass (the images read it every millisecond); it must be
    the same as the pins' levels one by one, for the images' own set-up and for random ones."""
    from kobot.emulator.stm32.boards import ElfLlcBoard, ElfRnbBoard
    rng = random.Random(23)
    checked = 0
    for board, cls in (("llc", ElfLlcBoard), ("rnb", ElfRnbBoard)):
        b = cls(build_image(board), seed=0)
        for _ in range(8):
            b.chip.run_for(0.005)
            for port in b.chip.gpio.values():
                levels = sum(1 << pin for pin in range(16) if port.level(pin))
                assert port.idr() == levels
                saved = (port.crl, port.crh, port.odr)
                for _ in range(25):
                    port.crl, port.crh = rng.getrandbits(32), rng.getrandbits(32)
                    port.odr = rng.getrandbits(16)
                    assert port.idr() == sum(1 << pin for pin in range(16) if port.level(pin))
                    checked += 1
                port.crl, port.crh, port.odr = saved
    assert checked == 2 * 8 * 4 * 25


def test_idr_follows_what_is_wired_to_the_pins_after_a_read():
    """IDR reads the pins as they are wired at the read: a plant input connected, removed or
    moved to another pin after the last read shows in the next one, as do its level changes
    (the port plans its IDR once per configuration, and the wiring is part of it)."""
    from kobot.emulator.stm32.boards import ElfLlcBoard
    from kobot.emulator.stm32.gpio import Input
    b = ElfLlcBoard(build_image("llc"), seed=0)
    port = b.chip.gpio["C"]
    port.crl = port.crh = 0x44444444  # floating inputs: with nothing outside they read 0
    assert port.idr() == 0
    sensor = Input(1)
    port.inputs[13] = sensor
    assert port.idr() == 1 << 13
    sensor.set(0)
    assert port.idr() == 0
    del port.inputs[13]
    port.inputs[2] = Input(1)  # as many inputs as before, on another pin
    assert port.idr() == 1 << 2
    port.crl = 0x44444044  # PC2 analog: the Schmitt trigger is off
    assert port.idr() == 0
