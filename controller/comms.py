"""Q-table sharing between robots: authenticated UDP datagrams, non-blocking, garbage-proof.

SRLA robots that meet on the cue exchange their Q-tables. While a robot waits with a partner it
sends its table (saying it waits, and with whom) and keeps the latest valid table heard from every
other robot; ``QTableLink.share_with`` merges the partner's table, but only when that partner says
it waits with this robot. The merge rule itself is the behaviour's
(``kobot.controller.behaviours.srla.merge_q``); this module only carries and checks tables.

The datagram (layout, value rules, sequence numbers) is kobot.controller.qtable_wire's.

Sequence numbers are ``epoch << 32 | counter``. The epoch is the robot's boot counter, kept in a
file beside its learning state and incremented at every start (``qtable_wire.next_boot_epoch``;
``kobot run`` does this), so a robot that restarts is above what receivers last saw whatever its clock
says: a Pi without RTC that boots with an older clock is not locked out. Without such a file the
epoch is the Unix time in seconds (as good as the clock) and the counter starts at its
milliseconds. The counter starts at 0 and counts one per datagram. A receiver accepts only a
sequence number above the last one it accepted from that sender (equal is a replay, lower is stale), and only a plausible one: since the last accepted
datagram, at most ``1 + elapsed / MIN_REBOOT_S`` new epochs (a reboot takes longer than a second;
the Unix-seconds epoch advances one per second) and, within one epoch, at most
``MAX_SEND_RATE_PER_S * elapsed + MAX_SEND_BURST`` datagrams (``too_far_ahead`` otherwise). So a
key holder cannot lock a robot out with sequence 2**64 - 1 once receivers know that robot; and a
sender from which nothing has been accepted for ``SENDER_TTL_S`` is forgotten, so even a first
contact taken by a forged maximal sequence locks the real robot out for at most that long. The
price: one replay of an old datagram per sender and TTL is possible; the ``time_s`` field is
checked only when the receiver is given ``max_clock_skew_s`` (robots' clocks are not
synchronised unless the network runs NTP), and closes that when it is.

Bounded work and memory under flood: ``poll`` drains the socket until it is empty or its time
budget (``POLL_BUDGET_S``) is spent, and a robot's control loop also drains it while it sleeps
between cycles (``drain_ready``, kobot.controller.ratelimit.drain_while_waiting), so junk does
not fill the buffer where the kernel would drop a partner's table with it. Before any MAC a
datagram must have the right size (exactly one table of the expected shape), magic and
version; datagrams beyond ``RATE_PER_SOURCE_PER_S`` (burst ``RATE_BURST``) from one source
address (whatever its port) are dropped (``rate_limited``), and all sources together get at
most ``MACS_PER_S`` MACs (burst ``MAC_BURST``, ``over_budget``). Addresses that sent a datagram
which verified within ``SENDER_TTL_S`` (the swarm's robots, once heard) draw on a budget of their
own of the same size, so a flood of forged datagrams from many addresses, each under its
per-address rate, spends the budget of the unknown and cannot starve a partner already heard
(only a first contact competes with such a flood). A flood that forges a partner's own address
would share that address' buckets with it; so a datagram from the address a sender verified
from, claiming that sender's robot ID and one of its next sequence numbers (above the last
accepted, at most ``LANE_SEQUENCE_SLACK + LANE_RATE_PER_S * elapsed`` ahead: what a 10 Hz robot
counts, not the ``MAX_SEND_RATE_PER_S`` the acceptance allows), goes to the MAC check on that
sender's own lane (``LANE_RATE_PER_S``, burst ``LANE_BURST``) instead of the address' buckets.
A forger without the key who does not read the partner's traffic cannot hit that window (a
64-bit sequence), so its flood spends only the address' buckets; one who reads it and forges
the next sequence numbers costs at most the lane's MACs per second per sender, and then competes
with the partner as before (only the MAC tells those apart). Nothing is refused for being
outside the window: it takes the address' path. The kernel's own drops on a full receive buffer are read from
``SO_RXQ_OVFL`` (``ReceiveStats.kernel_drops``). Per-sender state (last sequence, latest table)
is kept for at most ``MAX_SENDERS`` robots, least recently heard evicted first (RnB robot IDs
are 0..254, so a swarm never needs more); per-source rate state for ``MAX_SOURCES`` addresses.

A receiver never raises on what it receives; it drops the datagram and counts the reason in
``ReceiveStats``.
"""

from __future__ import annotations

import errno
import select
import socket
import struct
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from kobot.controller import qtable_wire
from kobot.controller.config import check_swarm_key
from kobot.controller.qtable_wire import (
    DROP_REASONS,
    HEADER_BYTES,
    MAC_BYTES,
    MAGIC,
    MAX_DATAGRAM_BYTES,
    MAX_ROBOT_ID,
    SEQUENCE_COUNTER_BITS,
    VERSION,
    MessageRejected,
    QTableMessage,
    decode_message,
    encode_message,
    sequence_epoch,
)
from kobot.controller.ratelimit import RateLimiter

# Receive buffer larger than the limit, so an oversize datagram is seen as oversize, not cut.
_RECV_BUFFER_BYTES = 65536
MIN_REBOOT_S = 1.0
MAX_SEND_RATE_PER_S = 1000.0
MAX_SEND_BURST = 1000
SENDER_TTL_S = 30.0
MAX_SENDERS = 256
MAX_SOURCES = 1024
RATE_PER_SOURCE_PER_S = 100.0
RATE_BURST = 200.0
MACS_PER_S = 500.0      # MACs computed per second, all sources together (50 per 10 Hz cycle) ...
MAC_BURST = 50.0        # ... at most this many in one go
POLL_BUDGET_S = 0.005
LANE_RATE_PER_S = 20.0    # a known sender's own MAC lane: twice a 10 Hz robot's sends ...
LANE_BURST = 20.0         # ... at most this many in one go
LANE_SEQUENCE_SLACK = 16  # sequence numbers a sender may be ahead beyond LANE_RATE_PER_S * elapsed
_CLAIM = struct.Struct("<HQ")   # robot_id, sequence at offset 6 (qtable_wire's header)
SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40)  # Linux <asm-generic/socket.h>


@dataclass
class ReceiveStats:
    received: int = 0          # datagrams read from the socket, whatever became of them
    accepted: int = 0
    dropped: dict[str, int] = field(default_factory=lambda: dict.fromkeys(DROP_REASONS, 0))
    receive_errors: int = 0
    kernel_drops: int = 0      # datagrams the kernel dropped on a full buffer (SO_RXQ_OVFL)
    budget_exhausted: int = 0  # polls that stopped on their time budget with data still queued
    evicted_senders: int = 0

    def as_dict(self) -> dict:
        return {"received": self.received, "accepted": self.accepted,
                "dropped": {k: v for k, v in self.dropped.items() if v},
                "kernel_drops": self.kernel_drops, "receive_errors": self.receive_errors,
                "budget_exhausted": self.budget_exhausted}

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())


@dataclass
class SendStats:
    sent: int = 0
    would_block: int = 0  # socket buffer full: the datagram was skipped, the loop went on
    errors: int = 0       # e.g. Wi-Fi down (ENETUNREACH); the loop went on
    last_error: str = ""



def _address(source):
    """The address of a source: an (address, port) pair counts by its address alone."""
    return source[0] if isinstance(source, tuple) else source


@dataclass
class _Sender:
    last_sequence: int
    accepted_at: float
    latest: QTableMessage
    merged_sequence: int | None = None
    address: object = None          # where its last accepted datagram came from
    lane: list[float] = field(default_factory=lambda: [LANE_BURST, -1.0])  # tokens, at


class QTableReceiver:
    """The receiving half without sockets: verification, per-sender sequence tracking, counting."""

    def __init__(self, key: bytes, own_robot_id: int | None = None,
                 expected_shape: tuple[int, int] | None = None,
                 clock=time.monotonic, max_clock_skew_s: float | None = None,
                 wall_clock=time.time, max_senders: int = MAX_SENDERS,
                 sender_ttl_s: float = SENDER_TTL_S):
        self._key = check_swarm_key(key)
        self.own_robot_id = own_robot_id
        # With synchronised clocks (NTP on the robots' network) this also refuses datagrams
        # replayed after the receiver restarted and forgot the senders' sequence numbers.
        self.max_clock_skew_s = max_clock_skew_s
        self._wall_clock = wall_clock
        self.expected_shape = None if expected_shape is None else tuple(expected_shape)
        self.stats = ReceiveStats()
        self.max_senders = max_senders
        self.sender_ttl_s = sender_ttl_s
        self._senders: OrderedDict[int, _Sender] = OrderedDict()
        self._clock = clock
        self._limiter = RateLimiter(RATE_PER_SOURCE_PER_S, RATE_BURST, max_sources=MAX_SOURCES,
                                    clock=clock)
        self._macs = RateLimiter(MACS_PER_S, MAC_BURST, max_sources=1, clock=clock)
        # addresses whose datagrams verified lately, and the MAC budget they share
        self._proven: OrderedDict[str, float] = OrderedDict()
        self._proven_macs = RateLimiter(MACS_PER_S, MAC_BURST, max_sources=1, clock=clock)

    @property
    def n_senders(self) -> int:
        return len(self._senders)

    def rate_ok(self, source, data: bytes | None = None) -> bool:
        """Token bucket per source *address* (a port is free to rotate: ``source`` may be an
        (address, port) pair, only the address counts) and the MAC budget of all sources
        together; checked before any cryptography. With ``data`` (a datagram past
        ``precheck``), one that continues a known sender's stream from its own address takes
        that sender's lane instead (module docstring)."""
        address = _address(source)
        if data is not None and self._senders and self._lane_ok(address, data):
            return True
        if not self._limiter.allow(address):
            self.stats.dropped["rate_limited"] += 1
            return False
        budget = self._proven_macs if self._is_proven(address) else self._macs
        if not budget.allow("all"):
            self.stats.dropped["over_budget"] += 1
            return False
        return True

    def _lane_ok(self, address, data: bytes) -> bool:
        """True (a lane token spent) when ``data`` claims a sender heard from ``address``
        within the TTL and one of that sender's next sequence numbers, and its lane has a
        token."""
        robot_id, sequence = _CLAIM.unpack_from(data, 6)
        sender = self._senders.get(robot_id)
        if sender is None or sender.address != address:
            return False
        now = self._clock()
        elapsed = now - sender.accepted_at
        if not (sender.last_sequence < sequence <= sender.last_sequence + LANE_SEQUENCE_SLACK
                + LANE_RATE_PER_S * max(elapsed, 0.0)) or elapsed > self.sender_ttl_s:
            return False
        lane = sender.lane
        if lane[1] >= 0.0:
            lane[0] = min(LANE_BURST, lane[0] + max(now - lane[1], 0.0) * LANE_RATE_PER_S)
        lane[1] = now
        if lane[0] < 1.0:
            return False
        lane[0] -= 1.0
        return True

    def _is_proven(self, address) -> bool:
        heard = self._proven.get(address)
        if heard is None:
            return False
        if self._clock() - heard > self.sender_ttl_s:
            del self._proven[address]
            return False
        return True

    def _prove(self, source, now: float) -> None:
        address = _address(source)
        self._proven[address] = now
        self._proven.move_to_end(address)
        if len(self._proven) > self.max_senders:
            self._proven.popitem(last=False)

    def precheck(self, data: bytes) -> str | None:
        """What is wrong with a datagram by its size and first bytes alone (no MAC): a drop
        reason, or None when it is worth a MAC. With an expected shape the length is exact."""
        n = len(data)
        if n > MAX_DATAGRAM_BYTES:
            return "oversize"
        if n < HEADER_BYTES + MAC_BYTES:
            return "truncated"
        if data[:4] != MAGIC:
            return "garbage"
        if data[4] != VERSION:
            return "bad_version"
        if self.expected_shape is not None:
            want = HEADER_BYTES + 8 * self.expected_shape[0] * self.expected_shape[1] + MAC_BYTES
            if n != want:   # a table of another shape (unauthenticated: counted, not trusted)
                return "wrong_shape" if (n - want) % 8 == 0 else "malformed"
        return None

    def _check_sequence(self, sender: _Sender | None, sequence: int, now: float) -> None:
        if sender is None:
            return
        last = sender.last_sequence
        if sequence <= last:
            raise MessageRejected("replayed" if sequence == last else "stale")
        elapsed = max(now - sender.accepted_at, 0.0)
        epochs = sequence_epoch(sequence) - sequence_epoch(last)
        counter_cap = MAX_SEND_RATE_PER_S * elapsed + MAX_SEND_BURST
        counter = sequence & ((1 << SEQUENCE_COUNTER_BITS) - 1)
        if epochs > 1 + elapsed / MIN_REBOOT_S:
            raise MessageRejected("too_far_ahead")
        if epochs == 0 and counter - (last & ((1 << SEQUENCE_COUNTER_BITS) - 1)) > counter_cap:
            raise MessageRejected("too_far_ahead")
        if epochs > 0 and counter > counter_cap:
            raise MessageRejected("too_far_ahead")

    def _sender(self, robot_id: int, now: float) -> _Sender | None:
        sender = self._senders.get(robot_id)
        if sender is not None and now - sender.accepted_at > self.sender_ttl_s:
            del self._senders[robot_id]  # silent for long: forget it (see the module docstring)
            return None
        return sender

    def accept(self, data: bytes, source=None) -> QTableMessage | None:
        """The message if acceptable, else None with the reason counted. Never raises. With
        ``source`` (where it came from), an accepted message makes that address a known one
        (its own MAC budget, see ``rate_ok``)."""
        now = self._clock()
        try:
            msg = decode_message(self._key, data, self.expected_shape)
            if msg.robot_id == self.own_robot_id:
                raise MessageRejected("own")
            sender = self._sender(msg.robot_id, now)
            self._check_sequence(sender, msg.sequence, now)
            if self.max_clock_skew_s is not None and \
                    not abs(msg.time_s - self._wall_clock()) <= self.max_clock_skew_s:
                raise MessageRejected("stale")
        except MessageRejected as rejected:
            self.stats.dropped[rejected.reason] += 1
            return None
        except Exception:  # noqa: BLE001 - a receiver must survive any input; count it as garbage
            self.stats.dropped["garbage"] += 1
            return None
        address = None if source is None else _address(source)
        if sender is None:
            self._senders[msg.robot_id] = _Sender(msg.sequence, now, msg, address=address)
            if len(self._senders) > self.max_senders:
                self._senders.popitem(last=False)
                self.stats.evicted_senders += 1
        else:
            sender.last_sequence, sender.accepted_at, sender.latest = msg.sequence, now, msg
            sender.address = address
            self._senders.move_to_end(msg.robot_id)
        if source is not None:
            self._prove(source, now)
        self.stats.accepted += 1
        return msg

    def latest_from(self, robot_id: int, max_age_s: float | None = None) -> QTableMessage | None:
        """The newest accepted message from ``robot_id`` (received within ``max_age_s``)."""
        sender = self._senders.get(robot_id)
        if sender is None:
            return None
        if max_age_s is not None and self._clock() - sender.accepted_at > max_age_s:
            return None
        return sender.latest

    def partner_table(self, partner_id: int, max_age_s: float = 5.0) -> np.ndarray | None:
        """The Q-table of the robot we are waiting with, if it recently said it waits with us.

        SRLA merges only with the robot actually met (its RnB robot ID) while both wait, so a table
        from a robot that waits with someone else, or stopped waiting, is not returned.
        """
        msg = self._partner_message(partner_id, max_age_s)
        return None if msg is None else msg.q

    def _partner_message(self, partner_id: int, max_age_s: float) -> QTableMessage | None:
        """The partner's newest message if SRLA's rule lets the two merge now (srla.may_merge):
        we are in an exchange with it (the caller only asks while we wait with it) and it says
        it waits with us."""
        from kobot.controller.behaviours.srla import may_merge

        msg = self.latest_from(partner_id, max_age_s)
        if msg is None or self.own_robot_id is None or not may_merge(
                self.own_robot_id, True, partner_id, msg.robot_id, msg.waiting, msg.partner_id):
            return None
        return msg

    def merge_partner_into(self, q: np.ndarray, partner_id: int, max_age_s: float = 5.0) -> int:
        """Merge the partner's newest table into ``q`` in place (SRLA), once per received table.

        Uses the behaviour's own rule, ``kobot.controller.behaviours.srla.merge_q`` (per entry the
        higher value wins, unvisited never wins). Returns how many entries changed; 0 when there
        is no fresh table from a partner waiting with us, or it was merged already.
        """
        from kobot.controller.behaviours.srla import merge_q

        msg = self._partner_message(partner_id, max_age_s)
        sender = self._senders.get(partner_id)
        if msg is None or sender is None or sender.merged_sequence == msg.sequence:
            return 0
        if msg.q.shape != q.shape:  # only reachable when no expected_shape was given
            self.stats.dropped["wrong_shape"] += 1
            return 0
        sender.merged_sequence = msg.sequence
        return int(merge_q(q, msg.q))


class QTableLink:
    """A robot's UDP endpoint for Q-table sharing, safe to call from a 10 Hz control loop.

    ``send`` and ``poll`` never block and never raise on network trouble: a full socket buffer or a
    missing network is counted in ``send_stats`` and the control loop carries on.

    On a robot: ``QTableLink.from_config(cfg, q.shape)`` (broadcast on the config's port). On
    loopback (several controllers in one machine) give each its own port and list the others'
    addresses as destinations.
    """

    def __init__(self, robot_id: int, key: bytes, *, port: int, bind_address: str = "",
                 destinations: list[tuple[str, int]] | None = None, broadcast: bool = False,
                 expected_shape: tuple[int, int] | None = None,
                 initial_sequence: int | None = None, clock=time.monotonic,
                 max_clock_skew_s: float | None = None):
        if not 0 <= robot_id <= MAX_ROBOT_ID:
            raise ValueError(f"robot_id {robot_id} outside 0..{MAX_ROBOT_ID}")
        self.robot_id = robot_id
        self._key = check_swarm_key(key)
        self.receiver = QTableReceiver(self._key, robot_id, expected_shape, clock,
                                       max_clock_skew_s)
        self.destinations = list(destinations or [])
        self.send_stats = SendStats()
        if initial_sequence is None:  # no persisted boot counter: the clock's seconds, and its
            # milliseconds as the counter's start (a restart within the second still goes up)
            now_ms = time.time_ns() // 1_000_000
            initial_sequence = qtable_wire.initial_sequence(now_ms // 1000) + now_ms % 1000
        if not 0 <= initial_sequence < 2**64:
            raise ValueError("initial_sequence must fit in uint64")
        self._sequence = initial_sequence
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:  # room for a burst; and the kernel's drop counter with every datagram
                self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
                self._sock.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)
                self._rxq_ovfl = True
            except OSError:
                self._rxq_ovfl = False
            if broadcast:
                self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
            self._sock.bind((bind_address, port))
        except OSError as exc:
            self._sock.close()
            if exc.errno == errno.EADDRINUSE:
                raise OSError(exc.errno, f"UDP port {port} is already in use; stop the other "
                              f"controller or set swarm.udp_port to a free port") from None
            raise
        self._sock.setblocking(False)
        # one poll(2) tells an empty socket (the usual cycle) for less than a failing recvmsg
        self._readable = select.poll()
        self._readable.register(self._sock, select.POLLIN)

    @classmethod
    def from_config(cls, config, expected_shape: tuple[int, int] | None = None,
                    initial_sequence: int | None = None) -> QTableLink:
        """The robot's link as its config file describes it (a ``RobotConfig``);
        ``initial_sequence`` from :func:`next_boot_epoch` / :func:`initial_sequence`."""
        return cls(config.robot_id, config.swarm_key, port=config.udp_port,
                   destinations=[(config.broadcast_address, config.udp_port)], broadcast=True,
                   expected_shape=expected_shape, initial_sequence=initial_sequence)

    @property
    def address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    @property
    def stats(self) -> ReceiveStats:
        return self.receiver.stats

    @property
    def next_sequence(self) -> int:
        """The sequence number of the next datagram (persist it if clocks are unreliable)."""
        return self._sequence

    def send(self, q: np.ndarray, *, waiting: bool = False, partner_id: int = -1) -> bool:
        """Send our table to every destination; True when every destination took it."""
        data = encode_message(self._key, self.robot_id, self._sequence, q,
                              waiting=waiting, partner_id=partner_id)
        self._sequence += 1
        ok = True
        for dest in self.destinations:
            try:
                self._sock.sendto(data, dest)
                self.send_stats.sent += 1
            except BlockingIOError:
                self.send_stats.would_block += 1
                ok = False
            except OSError as exc:
                self.send_stats.errors += 1
                self.send_stats.last_error = f"{dest}: {exc.strerror or exc}"
                ok = False
        return ok

    def poll(self, max_datagrams: int = 100_000, budget_s: float = POLL_BUDGET_S,
             clock=time.perf_counter) -> list[QTableMessage]:
        """Read what has arrived, until the socket is empty or ``budget_s`` is spent, and return
        the accepted messages (only the newest per sender is kept for merging anyway)."""
        accepted = []
        if not self._readable.poll(0):  # nothing arrived and no error pending
            return accepted
        t_end = clock() + budget_s
        sock = self._sock
        cmsg_space = socket.CMSG_SPACE(4) if self._rxq_ovfl else 0
        for n in range(max_datagrams):
            if n and clock() > t_end:
                self.receiver.stats.budget_exhausted += 1
                break
            try:
                if cmsg_space:
                    data, ancdata, _flags, addr = sock.recvmsg(_RECV_BUFFER_BYTES, cmsg_space)
                    for level, kind, value in ancdata:
                        if level == socket.SOL_SOCKET and kind == SO_RXQ_OVFL and len(value) >= 4:
                            # the kernel's running count of drops on this socket
                            self.receiver.stats.kernel_drops = int.from_bytes(value[:4], "little")
                else:
                    data, addr = sock.recvfrom(_RECV_BUFFER_BYTES)
            except BlockingIOError:
                break
            except OSError:
                # e.g. ECONNREFUSED reported by ICMP from an earlier send; nothing to read here.
                self.receiver.stats.receive_errors += 1
                continue
            self.receiver.stats.received += 1
            reason = self.receiver.precheck(data)
            if reason is not None:
                self.receiver.stats.dropped[reason] += 1
                continue
            if not self.receiver.rate_ok(addr, data):
                continue
            msg = self.receiver.accept(data, addr)
            if msg is not None:
                accepted.append(msg)
        return accepted

    def fileno(self) -> int:
        return self._sock.fileno()

    def drain_ready(self) -> None:
        """Read what arrived between two cycles (``drain_while_waiting``); the accepted tables
        are kept in the receiver (the newest per sender) for the next merge."""
        self.poll()

    def partner_table(self, partner_id: int, max_age_s: float = 5.0) -> np.ndarray | None:
        return self.receiver.partner_table(partner_id, max_age_s)

    def share_with(self, q: np.ndarray, partner_id: int, max_age_s: float = 5.0) -> int:
        """One control cycle of an SRLA exchange while waiting with ``partner_id``.

        Reads what arrived, merges the partner's table into ``q`` (in place) if the partner says
        it waits with us, then sends our (merged) table saying we wait with the partner. Called
        every cycle of the wait, it completes the exchange whichever robot starts first and
        survives a lost datagram. Returns how many of our entries the merge changed.
        """
        self.poll()
        changed = self.receiver.merge_partner_into(q, partner_id, max_age_s)
        self.send(q, waiting=True, partner_id=partner_id)
        return changed

    def close(self) -> None:
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
