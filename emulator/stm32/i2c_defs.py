"""The I2C peripheral's register bits and the readings of what RM0008 leaves open (i2c.py).
"""

from __future__ import annotations

from dataclasses import dataclass

SB, ADDR, BTF, ADD10, STOPF, RXNE, TXE = 1, 2, 4, 8, 16, 64, 128
BERR, ARLO, AF, OVR, PECERR, TIMEOUT = 1 << 8, 1 << 9, 1 << 10, 1 << 11, 1 << 12, 1 << 14
SR1_ERRORS = BERR | ARLO | AF | OVR | PECERR | TIMEOUT | (1 << 15)
MSL, BUSY, TRA = 1, 2, 4
PE, NOSTRETCH, START, STOP, ACK, POS, SWRST = 1, 1 << 7, 1 << 8, 1 << 9, 1 << 10, 1 << 11, 1 << 15
INJECTIONS = ("berr", "arlo", "misplaced_start", "misplaced_stop")


@dataclass(frozen=True)
class Reading:
    """One answer to each question RM0008 leaves open (see the module docstring)."""

    addr_clear: str = "seen"          # "seen" | "any"
    flush_dr_on_nack: bool = False
    ninth_clock: str = "start"        # "start" | "sample" | "end"

    def __post_init__(self) -> None:
        if self.addr_clear not in ("seen", "any"):
            raise ValueError(f"addr_clear: {self.addr_clear!r} is not 'seen' or 'any'")
        if self.ninth_clock not in ("start", "sample", "end"):
            raise ValueError(f"ninth_clock: {self.ninth_clock!r} is not start/sample/end")

    @property
    def name(self) -> str:
        return (f"addr_{self.addr_clear}-{'flush' if self.flush_dr_on_nack else 'keep'}_dr-"
                f"ninth_{self.ninth_clock}")


DEFAULT_READING = Reading()
# every combination of the three answers (2 x 2 x 3), the default first: the images must work
# under each, not only under each answer alone
READINGS = tuple(Reading(addr_clear=a, flush_dr_on_nack=f, ninth_clock=n)
                 for a in ("seen", "any") for f in (False, True)
                 for n in ("start", "sample", "end"))
