"""Base of the generated block dataclasses: conversion between SI values and wire bytes.

The generated modules (kobot.protocol.generated.<board>_map) declare one dataclass per block
with SI-unit fields and a FIELDS table; this base does the packing, the CRC and the range checks,
so the conversion logic exists once.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

from .crc import block_crc


class CrcError(ValueError):
    """A block read back whose CRC-16 block check does not match its bytes, offset and board."""


@dataclass(frozen=True)
class FieldSpec:
    attr: str          # Python field name, SI unit suffix included
    register: str      # register name in the spec
    count: int
    scale: float       # SI per raw count
    min: float | None  # raw
    max: float | None  # raw
    kind: str          # "int" or "float" (f32 on the wire)
    unit: str

    @property
    def converts(self) -> bool:
        return self.scale != 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "_conv", self.scale != 1.0)

    def to_si(self, raw):
        return raw * self.scale if self.converts else raw

    def to_raw(self, value, block: str):
        if self.kind == "int" and not self._conv and type(value) is int \
                and (self.min is None or value >= self.min) \
                and (self.max is None or value <= self.max):
            return value  # the common case: an in-range integer register
        if self.kind == "float":
            raw = float(value)
            if not math.isfinite(raw):
                raise ValueError(f"{block}.{self.attr}: {value!r} is not a finite number")
        else:
            if self._conv:
                x = float(value) / self.scale
                if not math.isfinite(x):
                    raise ValueError(f"{block}.{self.attr}: {value!r} is not a finite number")
                raw = math.floor(x + 0.5)
            else:
                if isinstance(value, float) and not value.is_integer():
                    raise ValueError(f"{block}.{self.attr}: {value!r} must be a whole number")
                raw = int(value)
        if (self.min is not None and raw < self.min) or (self.max is not None and raw > self.max):
            unit = f" {self.unit}" if self.unit not in ("", "1", "count") else ""
            lo = "-inf" if self.min is None else f"{self.to_si(self.min):g}"
            hi = "inf" if self.max is None else f"{self.to_si(self.max):g}"
            raise ValueError(f"{block}.{self.attr} = {value!r}{unit} is outside its range "
                             f"[{lo}, {hi}]{unit}")
        return raw


class BlockCodec:
    NAME: ClassVar[str]
    ADDRESS: ClassVar[int]  # the board's 7-bit I2C address: the block check covers it
    OFFSET: ClassVar[int]
    SIZE: ClassVar[int]
    HAS_CRC: ClassVar[bool]
    WRITABLE: ClassVar[bool]
    FORMAT: ClassVar
    FIELDS: ClassVar[tuple[FieldSpec, ...]]
    # made once per block class (below), for the clients' per-cycle path
    POINTER: ClassVar[bytes]      # the register pointer byte that starts a transaction on it
    READ_WHAT: ClassVar[str]      # how an error names a read of it
    WRITE_WHAT: ClassVar[str]     # ... and a write

    def __init_subclass__(cls, **kw) -> None:
        super().__init_subclass__(**kw)
        if "OFFSET" in cls.__dict__:
            cls.POINTER = bytes([cls.OFFSET])
            cls.READ_WHAT = f"read of block {cls.NAME!r}"
            cls.WRITE_WHAT = f"write of block {cls.NAME!r}"

    @classmethod
    def _plan(cls):
        """Per-class table (attr, first index, count, scale or None, field): built once."""
        plan = cls.__dict__.get("_PLAN")
        if plan is None:
            rows, i = [], 0
            for f in cls.FIELDS:
                rows.append((f.attr, i, f.count, f.scale if f.converts else None, f))
                i += f.count
            plan = tuple(rows)
            cls._PLAN = plan
        return plan

    @classmethod
    def _codec(cls):
        """The class's decoder (raw tuple -> block) and encoder (block -> raw list), built once
        from its FIELDS as straight-line code, the way dataclasses builds __init__: a block is
        read or written several times per control cycle, and a loop over the field table with
        per-field calls cost more than the bus transaction itself. Same values, same checks and
        the same errors as FieldSpec.to_si / FieldSpec.to_raw (which the encoder falls back to
        for anything but an in-range plain integer)."""
        codec = cls.__dict__.get("_CODEC")
        if codec is not None:
            return codec
        ns = {"cls": cls, "NAME": cls.NAME, "_tuple": tuple, "_len": len, "_int": int,
              "_float": float, "_floor": math.floor, "_INF": math.inf, "_ValueError": ValueError}
        args, enc = [], ["def encode(block):", "    out = []", "    append = out.append"]
        for k, (attr, i0, n, scale, f) in enumerate(cls._plan()):
            ns[f"S{k}"], ns[f"F{k}"] = scale, f
            if n == 1:
                args.append(f"r[{i0}]" if scale is None else f"r[{i0}] * S{k}")
            elif scale is None:
                args.append(f"r[{i0}:{i0 + n}]")
            else:
                args.append("(" + "".join(f"r[{i0 + j}] * S{k}, " for j in range(n)) + ")")
            # the commonest values inline, each as FieldSpec.to_raw computes it; anything else
            # (another type, out of range, not finite) goes to to_raw, which gives the error
            if f.min is not None:
                ns[f"LO{k}"] = f.min
            if f.max is not None:
                ns[f"HI{k}"] = f.max

            def in_range(x, k=k, f=f):
                return "".join([f" and {x} >= LO{k}" if f.min is not None else "",
                                f" and {x} <= HI{k}" if f.max is not None else ""])
            if f.kind == "int" and not f.converts:  # an integer
                one = [f"append(v if type(v) is _int{in_range('v')} else F{k}.to_raw(v, NAME))"]
            elif f.kind == "int":  # a float in SI units, scaled to a whole count (rounded)
                checked = f.min is not None or f.max is not None
                one = [(f"if type(v) is _float and -_INF < (x := v / S{k}) < _INF"
                        + (in_range("(raw := _floor(x + 0.5))") if checked else "") + ":"),
                       "    append(raw)" if checked else "    append(_floor(x + 0.5))",
                       "else:", f"    append(F{k}.to_raw(v, NAME))"]
            else:  # an f32 on the wire
                one = [(f"append(v if type(v) is _float and -_INF < v < _INF{in_range('v')} "
                        f"else F{k}.to_raw(v, NAME))")]
            if n == 1:
                enc += [f"    v = block.{attr}"] + [f"    {line}" for line in one]
            else:
                enc += [f"    values = _tuple(block.{attr})",
                        f"    if _len(values) != {n}:",
                        (f"        raise _ValueError(f\"{{NAME}}.{attr}: expected {n} values, got "
                        f"{{_len(values)}}\")"),
                        "    for v in values:"] + [f"        {line}" for line in one]
        enc.append("    return out")
        attrs = [row[0] for row in cls._plan()]
        if [f.name for f in dataclasses.fields(cls)] != attrs:  # not in wire order: by name
            args = [f"{a}={e}" for a, e in zip(attrs, args)]
        src = "def decode(r):\n    return cls(" + ", ".join(args) + ")\n" + "\n".join(enc) + "\n"
        # the codec is generated from this block's own field list (the spec), never from input
        exec(compile(src, f"<{cls.__module__}.{cls.__qualname__} codec>", "exec"), ns)  # noqa: S102
        codec = (ns["decode"], ns["encode"])
        cls._CODEC = codec
        return codec

    @classmethod
    def from_bytes(cls, data: bytes | bytearray, check_crc: bool = True):
        if type(data) is not bytes:
            data = bytes(data)
        if len(data) != cls.SIZE:
            raise ValueError(f"{cls.NAME}: expected {cls.SIZE} bytes, got {len(data)}")
        # The block check over the whole block, its own check included, is 0 exactly when the
        # check matches (a CRC without final xor, stored most significant byte first): one pass,
        # no slicing the body off; check_block says what was expected.
        if cls.HAS_CRC and check_crc and block_crc(cls.ADDRESS, cls.OFFSET, data):
            check_block(cls, data)  # raises CrcError
        codec = cls.__dict__.get("_CODEC") or cls._codec()
        return codec[0](cls.FORMAT.unpack(data))

    def to_raw(self) -> list:
        """Raw values of every register in wire order, range-checked (ValueError names the field)."""
        return self._codec()[1](self)

    def to_bytes(self) -> bytes:
        raw = self._codec()[1](self)
        if self.HAS_CRC:
            body = self.FORMAT.pack(*raw, b"\0\0")[:-2]
            return body + block_crc(self.ADDRESS, self.OFFSET, body).to_bytes(2, "big")
        return self.FORMAT.pack(*raw)


def check_block(cls: type[BlockCodec], data: bytes) -> None:
    """Raises :class:`CrcError` unless ``data`` (one whole block of ``cls``, as read) carries
    its valid block check."""
    want = block_crc(cls.ADDRESS, cls.OFFSET, data[:-2])
    got = int.from_bytes(data[-2:], "big")
    if got != want:
        raise CrcError(f"{cls.NAME}: block check 0x{got:04X} does not match its bytes "
                       f"(expected 0x{want:04X})")
