"""A virtual I2C bus with smbus2's whole API, holding emulated slaves at their addresses.

Code written for a Raspberry Pi's ``smbus2.SMBus(1)`` runs unchanged against it::

    from kobot.emulator.virtual_bus import VirtualBus
    bus = VirtualBus({0x14: llc_board, 0x60: rnb_board})
    with bus:
        bus.read_i2c_block_data(0x60, 0x00, 8)

Every public method of ``smbus2.SMBus`` is here with its signature, and each puts on the virtual
wire the bytes Linux's i2c core puts on a real one when it emulates that SMBus call on a plain I2C
adapter (``i2c_smbus_xfer_emulated``): SMBus block calls with their count byte, process calls with
a repeated START, packet error checking (``enable_pec``/``pec``) with the SMBus CRC-8.

Slaves implement the slave event interface (start_write, rx, start_read, tx, stop; see
docs/design/contracts.md). Failure modes are a Pi's: the Pi's I2C driver (Linux
``i2c-bcm2835``) answers any NAK, on the address or on data, with ``-EREMOTEIO`` (its status
register has one ACK-error bit, ``S.ERR``, and the driver maps it to EREMOTEIO; it does not use the
ENXIO that Documentation/i2c/fault-codes.rst suggests for an address NAK), so an absent address or
a NAK raises ``OSError(errno.EREMOTEIO)``, "Remote I/O error", as smbus2 surfaces it. The same
driver refuses an ``i2c_rdwr`` with a read before its last message (``EOPNOTSUPP``); a bad SMBus
block count is ``EPROTO``, a PEC mismatch ``EBADMSG``. ``funcs`` is what that driver reports
(``I2C | SMBUS_EMUL | PROTOCOL_MANGLING``). A :class:`BusFaults` object can inject NAKs, bit
flips in read data and dropped writes, each at a rate, from a seeded generator.
"""

from __future__ import annotations

import ctypes
import errno
import os
import random
import threading
from dataclasses import dataclass, field

I2C_M_RD = 0x0001  # linux/i2c.h
I2C_SMBUS_BLOCK_MAX = 32  # linux/i2c.h
I2C_FUNC_I2C = 0x00000001
I2C_FUNC_PROTOCOL_MANGLING = 0x00000004
I2C_FUNC_SMBUS_PEC = 0x00000008
I2C_FUNC_SMBUS_EMUL = 0x0EFF0008  # every SMBus call but block read / block process call, + PEC
#: what i2c-bcm2835 (a Raspberry Pi's I2C adapter) reports to I2C_FUNCS
PI_I2C_FUNCS = I2C_FUNC_I2C | I2C_FUNC_SMBUS_EMUL | I2C_FUNC_PROTOCOL_MANGLING


def _pec(data: bytes) -> int:
    """SMBus packet error code: CRC-8, polynomial x^8 + x^2 + x + 1, initial value 0."""
    crc = 0
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def _read_not_last() -> OSError:
    # i2c-bcm2835: "only one read message supported, has to be last"
    return OSError(errno.EOPNOTSUPP, os.strerror(errno.EOPNOTSUPP)
                   + " (i2c-bcm2835 takes a read only as the last message)")


def _nak(address: int) -> OSError:
    return OSError(errno.EREMOTEIO, os.strerror(errno.EREMOTEIO) + f" (no ACK from 0x{address:02X})")


@dataclass
class BusFaults:
    """Fault rates per transaction (0..1) and a seed; counts what was injected."""

    nak_rate: float = 0.0          # the addressed slave does not ACK: OSError(EREMOTEIO)
    bit_flip_rate: float = 0.0     # one random bit of the read data is flipped
    drop_write_rate: float = 0.0   # the write reaches the master's side but not the slave
    seed: int = 0
    injected: dict = field(default_factory=lambda: {"nak": 0, "bit_flip": 0, "drop_write": 0,
                                                    "delay": 0, "timeout": 0})
    delay_rate: float = 0.0        # the slave stretches the clock for delay_s
    delay_s: float = 0.05
    timeout_s: float = 1.0         # a stretch this long is ETIMEDOUT (the adapter gives up)
    unplugged: bool = False        # the link is gone: nothing answers, open() fails
    sleep: object = None           # how a stretch passes (time.sleep; virtual in emulated runs)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)

    def stretch(self, address: int) -> None:
        """A delayed transaction: wait, and time out as the adapter would past timeout_s."""
        if not self.roll("delay", self.delay_rate):
            return
        import time

        (self.sleep or time.sleep)(min(self.delay_s, self.timeout_s))
        if self.delay_s >= self.timeout_s:
            self.injected["timeout"] += 1
            raise OSError(errno.ETIMEDOUT, os.strerror(errno.ETIMEDOUT)
                          + f" (0x{address:02X} held the clock low)")

    def roll(self, kind: str, rate: float) -> bool:
        if rate > 0 and self._rng.random() < rate:
            self.injected[kind] += 1
            return True
        return False

    def flip(self, data: bytearray) -> None:
        if data and self.roll("bit_flip", self.bit_flip_rate):
            i = self._rng.randrange(len(data))
            data[i] ^= 1 << self._rng.randrange(8)


def _rx_all(slave, data: bytes) -> None:
    bulk = getattr(slave, "rx_many", None)
    if bulk is not None:
        bulk(data)
    else:
        for b in data:
            slave.rx(b)


def _tx_all(slave, n: int) -> bytes:
    bulk = getattr(slave, "tx_many", None)
    if bulk is not None:
        return bulk(n)
    return bytes(slave.tx() & 0xFF for _ in range(n))


class VirtualBus:
    """smbus2.SMBus look-alike over in-process slaves."""

    def __init__(self, devices: dict[int, object] | None = None, faults: BusFaults | None = None,
                 bus: int | str | None = None, force: bool = False,
                 funcs: int = PI_I2C_FUNCS) -> None:
        self.devices: dict[int, object] = dict(devices or {})
        self.faults = faults or BusFaults()
        self.fd = None
        self.funcs = funcs
        self.address = None
        self.force = force
        self._pec = 0
        self.transactions = 0
        self._lock = threading.RLock()
        self._closed = False

    # ------------------------------------------------------------------ house-keeping
    def attach(self, address: int, slave: object) -> None:
        with self._lock:
            self.devices[address] = slave

    def detach(self, address: int) -> None:
        with self._lock:
            self.devices.pop(address, None)

    def open(self, bus) -> None:
        """smbus2's open: a bus number or a device path; nothing to open here."""
        if not isinstance(bus, (int, str)):
            raise TypeError(f"Unexpected type(bus)={type(bus)}")
        if self.faults.unplugged:
            raise OSError(errno.ENOENT, "the virtual bus is unplugged")
        self._closed = False

    def close(self) -> None:
        self._closed = True
        self._pec = 0

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _slave(self, address: int):
        if self._closed:
            raise OSError(errno.EBADF, "the virtual bus is closed")
        slave = self.devices.get(address)
        if slave is None or getattr(slave, "answering", True) is False:
            raise _nak(address)
        faults = self.faults
        # a rate of 0 draws nothing from the fault generator: skipping the call changes nothing
        if faults.nak_rate > 0 and faults.roll("nak", faults.nak_rate):
            raise _nak(address)
        if faults.delay_rate > 0:
            faults.stretch(address)
        return slave

    # ------------------------------------------------------------------ the core
    def _transaction(self, address: int, write: bytes | None, read_len: int,
                     recv_len: int = 0) -> bytes:
        """START, [write], [repeated START, read], STOP on one slave. With ``recv_len`` the read
        is an SMBus block read: a count byte, then that many bytes plus ``recv_len - 1`` (the
        PEC byte); a count outside 1..32 ends the read after the count byte."""
        with self._lock:
            slave = self._slave(address)
            self.transactions += 1
            drop = write is not None and len(write) > 1 and self.faults.roll(
                "drop_write", self.faults.drop_write_rate)
            out = bytearray()
            if write is not None and not drop:
                slave.start_write()
                _rx_all(slave, write)
            elif drop:  # the pointer still arrives, the data does not
                slave.start_write()
                slave.rx(write[0])
            if read_len:
                slave.start_read()
                out.extend(_tx_all(slave, read_len))
            if recv_len:
                slave.start_read()
                out.extend(_tx_all(slave, 1))
                if 1 <= out[0] <= I2C_SMBUS_BLOCK_MAX:
                    out.extend(_tx_all(slave, out[0] + recv_len - 1))
            slave.stop()
            self.faults.flip(out)
            return bytes(out)

    def i2c_rdwr(self, *i2c_msgs) -> None:
        """Combined transaction of smbus2 ``i2c_msg`` objects (repeated START between them)."""
        faults = self.faults
        if len(i2c_msgs) == 2:  # [write, read], a register read: first, as it is the commonest
            w, r = i2c_msgs
            if w.flags & I2C_M_RD:
                raise _read_not_last()
            if self._one_transfer(w, r, faults):
                return
        else:
            for msg in i2c_msgs[:-1]:
                if msg.flags & I2C_M_RD:
                    raise _read_not_last()
            if len(i2c_msgs) == 1 and not i2c_msgs[0].flags & I2C_M_RD \
                    and self._one_transfer(i2c_msgs[0], None, faults):
                return
        with self._lock:
            addr = slave = None
            for msg in i2c_msgs:
                if slave is not None and msg.addr != addr:
                    slave.stop()
                    slave = None
                if slave is None:
                    addr = msg.addr
                    slave = self._slave(addr)
                    self.transactions += 1
                n = msg.len
                if msg.flags & I2C_M_RD:
                    slave.start_read()
                    data = _tx_all(slave, n)
                    if faults.bit_flip_rate > 0:  # at 0, flip draws nothing: skip the copy
                        data = bytearray(data)
                        faults.flip(data)
                        data = bytes(data)
                    ctypes.memmove(msg.buf, data, n)
                else:
                    payload = ctypes.string_at(msg.buf, n)
                    if n > 1 and faults.drop_write_rate > 0 and faults.roll(
                            "drop_write", faults.drop_write_rate):
                        payload = payload[:1]
                    slave.start_write()
                    _rx_all(slave, payload)
            if slave is not None:
                slave.stop()

    def _one_transfer(self, w, r, faults: BusFaults) -> bool:
        """[write ``w``] or [write ``w``, read ``r``] to one slave that takes a whole transaction
        in one call (``transfer``): the same events, fault draws and order as the general path;
        False when the messages are anything else (the general path then runs). ``w`` is a
        write (the caller checked its flags)."""
        address = w.addr
        if r is not None and (r.addr != address or not r.flags & I2C_M_RD):
            return False
        slave = self.devices.get(address)
        transfer = getattr(slave, "transfer", None)
        if transfer is None:
            return False
        with self._lock:
            # _slave's checks, called only when one of them can refuse or draw (a closed bus, a
            # board that stopped answering, NAK or delay faults): a healthy bus draws nothing
            if self._closed or getattr(slave, "answering", True) is False or faults.nak_rate > 0 \
                    or faults.delay_rate > 0 or self.devices.get(address) is not slave:
                self._slave(address)
            self.transactions += 1
            n = w.len
            if n > 1 and faults.drop_write_rate > 0 and faults.roll(
                    "drop_write", faults.drop_write_rate):
                n = 1  # the pointer arrives, the data does not
            if r is None:
                transfer(w.buf, n, None, 0)
                return True
            n_read = r.len
            transfer(w.buf, n, r.buf, n_read)  # straight from and into the messages' buffers
            if faults.bit_flip_rate > 0:
                data = bytearray(ctypes.string_at(r.buf, n_read))
                faults.flip(data)
                ctypes.memmove(r.buf, bytes(data), n_read)
            return True

    # ------------------------------------------------------------------ smbus2 API
    # Each method is the SMBus transaction Linux's i2c core emulates on a plain I2C adapter
    # (i2c_smbus_xfer_emulated), so the bytes on the virtual wire are the bytes a Pi sends.
    def _check_block(self, data) -> bytes:
        data = bytes(data)
        if len(data) > I2C_SMBUS_BLOCK_MAX:
            raise ValueError(f"Data length cannot exceed {I2C_SMBUS_BLOCK_MAX} bytes")
        return data

    def _smbus(self, address: int, write: bytes | None, read_len: int, pec: bool = True) -> bytes:
        """One SMBus transaction, with packet error checking when it is enabled: the PEC byte
        (CRC-8 over the address bytes and all data, SMBus 2.0) is appended to a write-only
        transaction and read and checked after the data of a read (EBADMSG on a mismatch)."""
        if not (self._pec and pec):
            return self._transaction(address, write, read_len)
        if read_len:
            out = self._transaction(address, write, read_len + 1)
            head = b"" if write is None else bytes([(address << 1) & 0xFE]) + write
            want = _pec(head + bytes([(address << 1) | 1]) + out[:-1])
            if out[-1] != want:
                raise OSError(errno.EBADMSG, os.strerror(errno.EBADMSG)
                              + f" (PEC 0x{out[-1]:02X} from 0x{address:02X}, expected 0x{want:02X})")
            return out[:-1]
        write = write or b""
        return self._transaction(address, write + bytes([_pec(bytes([(address << 1) & 0xFE]) + write)]), 0)

    def _get_pec(self) -> int:
        return self._pec

    def enable_pec(self, enable=True) -> None:
        """SMBus packet error checking on every SMBus call but write_quick and the I2C-block ones,
        as Linux's ``I2C_PEC`` ioctl; ``IOError`` when the adapter lacks ``SMBUS_PEC``."""
        if not (self.funcs & I2C_FUNC_SMBUS_PEC):
            raise OSError("SMBUS_PEC is not a feature")  # smbus2 raises IOError, the same class
        self._pec = int(enable)

    pec = property(_get_pec, enable_pec)

    def write_quick(self, i2c_addr: int, force=None) -> None:
        """START, address + W, STOP: only the ACK matters."""
        self._transaction(i2c_addr, b"", 0)

    def read_byte(self, i2c_addr: int, force=None) -> int:
        return self._smbus(i2c_addr, None, 1)[0]

    def write_byte(self, i2c_addr: int, value: int, force=None) -> None:
        self._smbus(i2c_addr, bytes([value & 0xFF]), 0)

    def read_byte_data(self, i2c_addr: int, register: int, force=None) -> int:
        return self._smbus(i2c_addr, bytes([register & 0xFF]), 1)[0]

    def write_byte_data(self, i2c_addr: int, register: int, value: int, force=None) -> None:
        self._smbus(i2c_addr, bytes([register & 0xFF, value & 0xFF]), 0)

    def read_word_data(self, i2c_addr: int, register: int, force=None) -> int:
        d = self._smbus(i2c_addr, bytes([register & 0xFF]), 2)
        return d[0] | d[1] << 8  # SMBus words are little-endian

    def write_word_data(self, i2c_addr: int, register: int, value: int, force=None) -> None:
        self._smbus(i2c_addr, bytes([register & 0xFF, value & 0xFF, (value >> 8) & 0xFF]), 0)

    def process_call(self, i2c_addr: int, register: int, value: int, force=None) -> int:
        """Write a word, repeated START, read a word back."""
        d = self._smbus(i2c_addr, bytes([register & 0xFF, value & 0xFF, (value >> 8) & 0xFF]), 2)
        return d[0] | d[1] << 8

    def _block_read(self, i2c_addr: int, write: bytes) -> list[int]:
        """An SMBus block read: the slave sends a count byte, then that many bytes (1..32)."""
        head = self._transaction(i2c_addr, write, 0, recv_len=2 if self._pec else 1)
        count = head[0]
        if not 1 <= count <= I2C_SMBUS_BLOCK_MAX:
            # what i2c_smbus_xfer_emulated answers to a count it cannot take
            raise OSError(errno.EPROTO, os.strerror(errno.EPROTO)
                          + f" (block count {count} from 0x{i2c_addr:02X})")
        if self._pec:
            want = _pec(bytes([(i2c_addr << 1) & 0xFE]) + write + bytes([(i2c_addr << 1) | 1])
                        + head[:count + 1])
            if head[count + 1] != want:
                raise OSError(errno.EBADMSG, os.strerror(errno.EBADMSG)
                              + f" (PEC 0x{head[count + 1]:02X} from 0x{i2c_addr:02X}, expected 0x{want:02X})")
        return list(head[1:count + 1])

    def read_block_data(self, i2c_addr: int, register: int, force=None) -> list[int]:
        """SMBus block read. Note: a Pi's i2c-bcm2835 does not offer it (``funcs`` lacks
        ``SMBUS_READ_BLOCK_DATA``); the project's clients never use it."""
        return self._block_read(i2c_addr, bytes([register & 0xFF]))

    def write_block_data(self, i2c_addr: int, register: int, data, force=None) -> None:
        """SMBus block write: register, count, data."""
        data = self._check_block(data)
        self._smbus(i2c_addr, bytes([register & 0xFF, len(data)]) + data, 0)

    def block_process_call(self, i2c_addr: int, register: int, data, force=None) -> list[int]:
        """SMBus 2.0 block process call: register, count, data, repeated START, count, data.
        Like read_block_data, not offered by a Pi's i2c-bcm2835."""
        data = self._check_block(data)
        return self._block_read(i2c_addr, bytes([register & 0xFF, len(data)]) + data)

    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int, force=None) -> list[int]:
        """I2C block read (no count byte): register, repeated START, ``length`` bytes."""
        if length > I2C_SMBUS_BLOCK_MAX:
            raise ValueError(f"Desired block length over {I2C_SMBUS_BLOCK_MAX} bytes")
        if length < 1:
            raise OSError(errno.EINVAL, os.strerror(errno.EINVAL) + f" (block length {length})")
        return list(self._transaction(i2c_addr, bytes([register & 0xFF]), length))

    def write_i2c_block_data(self, i2c_addr: int, register: int, data, force=None) -> None:
        """I2C block write (no count byte): register, data."""
        data = self._check_block(data)
        self._transaction(i2c_addr, bytes([register & 0xFF]) + data, 0)
