"""What every emulated board shares: the slave event interface, served by the board's firmware
core in the compiled boards library (:mod:`kobot.emulator.native`), and reset.

A board is one robot's LLC or RnB in a :class:`~kobot.emulator.native.NativeBoards` swarm; a
board made on its own (``EmulatedLlcBoard()``) gets a swarm of one, stepped by :meth:`tick`.
Nothing of the boards' behaviour is in Python: these classes only carry bytes and switch the
hardware models around the cores (faults, the legacy sensor).
"""

from __future__ import annotations

import ctypes
import functools
import struct

from kobot.emulator.native import NativeBoards, unchecked
from kobot.protocol import spec as spec_mod

_SPECS: dict = {}


def _spec(name: str):
    """The board's spec, parsed once per process (every board of a swarm shares it)."""
    if name not in _SPECS:
        _SPECS[name] = spec_mod.load(name)
    return _SPECS[name]


class EmulatedBoard:
    BOARD = -1          # native.LLC or native.RNB
    SPEC = ""

    def __init__(self, boards: NativeBoards | None = None, index: int = 0, seed: int = 0) -> None:
        self.spec = _spec(self.SPEC)
        self.boards = boards if boards is not None else NativeBoards(1, [seed])
        self.index = index
        self._lib = self.boards.lib
        self._h = self.boards.handle
        self._transfer = unchecked(self._lib, "kb_transfer")  # every transaction
        self._h_ptr = ctypes.c_void_p(self._h)
        self._size = self._lib.kb_map_size(self.BOARD)
        self._buf = ctypes.create_string_buffer(max(256, self._size))
        self.answering = True  # False: the board does not ACK (fault "stops answering")
        # transfer() below as one C-level call (no Python frame): the virtual bus calls it for
        # every transaction
        self.transfer = functools.partial(self._transfer, self._h_ptr, self.index, self.BOARD)

    # ---------------------------------------------------------------- slave interface
    def start_write(self):
        self._lib.kb_start_write(self._h, self.index, self.BOARD)

    def rx(self, byte):
        self._lib.kb_rx(self._h, self.index, self.BOARD, byte & 0xFF)

    def start_read(self):
        self._lib.kb_start_read(self._h, self.index, self.BOARD)

    def tx(self):
        return self._lib.kb_tx(self._h, self.index, self.BOARD)

    def stop(self):
        self._lib.kb_stop(self._h, self.index, self.BOARD)

    def rx_many(self, data):
        data = bytes(data)
        self._lib.kb_rx_many(self._h, self.index, self.BOARD, data, len(data))

    def tx_many(self, n):
        if n > len(self._buf):
            self._buf = ctypes.create_string_buffer(n)
        self._lib.kb_tx_many(self._h, self.index, self.BOARD, self._buf, n)
        return ctypes.string_at(self._buf, n)

    def transfer(self, write, n_write: int, read_into, n_read: int) -> None:
        """A whole transaction in one call: START, the first ``n_write`` bytes of the buffer
        ``write``, then (``n_read`` > 0) a repeated START and ``n_read`` bytes read into the
        buffer ``read_into``, STOP; the events of start_write .. stop, for the virtual bus's fast
        path (buffers: ctypes arrays or pointers, e.g. smbus2 i2c_msg.buf, or None for no read;
        counts: ints). Each board's own ``transfer`` attribute is this, bound in C."""
        self._transfer(self._h_ptr, self.index, self.BOARD, write, n_write, read_into, n_read)

    def device_write(self, offset, data):
        data = bytes(data)
        if self._lib.kb_device_write(self._h, self.index, self.BOARD, offset, data, len(data)):
            raise ValueError(f"device write of {len(data)} bytes at 0x{offset:02X} is outside the map")

    def tick(self, ms):
        """Vector-runner hook: one register-file cycle (heartbeat + publish) only."""
        self._lib.kb_rf_tick(self._h, self.index, self.BOARD, ms)

    def power_on_image(self) -> None:
        """The register file back at the map's power-on image (where the conformance vectors
        start), with the core still around it."""
        self._lib.kb_rf_reinit(self._h, self.index, self.BOARD)

    # ---------------------------------------------------------------- what the master would read
    def published(self) -> bytes:
        self._lib.kb_published(self._h, self.index, self.BOARD, self._buf)
        return self._buf.raw[:self._size]

    def get(self, name: str):
        """A register's raw value(s) as a read starting now would return them."""
        reg = self.spec.register(name)
        img = self.published()
        vals = struct.unpack_from("<" + reg.struct_code * reg.count, img, reg.offset)
        return vals[0] if reg.count == 1 else vals

    # ---------------------------------------------------------------- power
    def power_cycle(self, cause: str = "power_on") -> None:
        """A reset: the core's init runs again and reports ``cause``."""
        causes = self.spec.enums["reset_cause"]
        code = next(v.value for v in causes.values if v.name == cause)
        self._lib.kb_reset(self._h, self.index, self.BOARD, code)
