"""Q-tables between the controllers of an emulated run: real UDP on loopback, read in virtual time.

The robots of ``kobot run --emulate`` swap tables exactly as robots do, through their own
:class:`kobot.controller.comms.QTableLink` (a UDP socket each on 127.0.0.1, the same datagrams,
checks and budgets). What the emulator adds is *when* a datagram is read. The kernel hands a
loopback datagram to the receiving socket when it gets round to it: almost always inside the
sender's ``sendto``, but later when the machine is busy (softirq work deferred to ``ksoftirqd``),
and the receiver's own ``poll`` stops on a wall-clock budget. Left to that, a table sent in one
cycle could be read a cycle or more later on a loaded machine than on a quiet one, and the run's
merges, and so its result, would depend on the machine's timing instead of on its seed.

So before each robot's control cycle :meth:`LoopbackDelivery.before_cycle` reads that robot's
socket (with its link's own ``poll``: the checks a robot makes) until every datagram sent to it
up to this moment of virtual time has been read: what a robot's loop does while it sleeps
between cycles (``drain_while_waiting``), done to the end. The datagrams are counted where they
are sent (``SendStats.sent`` of every other link, each sending to all the others) and where they
are read (``ReceiveStats.received``). A datagram the kernel does not deliver within
``guard_s`` of wall time, or a send that failed, ends the run with
:class:`LoopbackDeliveryError` (loudly, never a silently different result).
"""

from __future__ import annotations

import math
import select
import time

from kobot.controller.comms import QTableLink

#: wall-clock seconds a datagram sent on loopback may take to become readable before the run
#: gives up (a loopback datagram normally takes microseconds; a stalled machine, seconds)
DELIVERY_GUARD_S = 10.0


class LoopbackDeliveryError(RuntimeError):
    """A loopback Q-table datagram of an emulated run was not delivered (a send failed, or the
    kernel dropped it or did not hand it over within the guard)."""


class LoopbackDelivery:
    """Per robot (controller index), its UDP link (None for robots without one) and the
    datagrams sent to it so far; ``after_cycle(i)`` counts robot ``i``'s sends,
    ``before_cycle(j)`` reads robot ``j``'s socket until it has read them all."""

    def __init__(self, links: list, guard_s: float = DELIVERY_GUARD_S,
                 wall_clock=time.monotonic) -> None:
        self.links = [link if isinstance(link, QTableLink) else None for link in links]
        self.guard_s = guard_s
        self._wall_clock = wall_clock
        self._sent = [0] * len(self.links)      # send() calls that reached every destination
        self._sent_total = 0
        self._counted = [0] * len(self.links)   # SendStats.sent already counted
        self._failures = [0] * len(self.links)  # would_block + errors already seen

    def after_cycle(self, i: int) -> None:
        """Count what robot ``i``'s cycle sent (to each of its destinations, all the others)."""
        link = self.links[i]
        if link is None:
            return
        stats = link.send_stats
        sent = stats.sent - self._counted[i]
        if not sent and stats.would_block + stats.errors == self._failures[i]:
            return
        failures = stats.would_block + stats.errors - self._failures[i]
        n_dest = len(link.destinations)
        if failures or (n_dest and sent % n_dest):
            raise LoopbackDeliveryError(
                f"robot {link.robot_id}: a Q-table send on loopback failed "
                f"({stats.last_error or 'socket buffer full'}); the emulated run stops rather "
                "than go on with a table lost to the machine's timing")
        self._counted[i] = stats.sent
        if n_dest:
            self._sent[i] += sent // n_dest
            self._sent_total += sent // n_dest

    def before_cycle(self, j: int) -> None:
        """Read robot ``j``'s socket until every datagram sent to it so far has been read."""
        link = self.links[j]
        if link is None:
            return
        expected = self._sent_total - self._sent[j]
        stats = link.stats
        if stats.received >= expected:
            return
        link.poll(budget_s=math.inf)
        if stats.received >= expected:
            return
        self._wait(link, expected)

    def _wait(self, link: QTableLink, expected: int) -> None:
        """The slow path: the kernel has not handed every datagram over yet; wait for them in
        wall time (virtual time stands still), up to ``guard_s``."""
        readable = select.poll()
        readable.register(link.fileno(), select.POLLIN)
        deadline = self._wall_clock() + self.guard_s
        stats = link.stats
        while stats.received < expected:
            left = deadline - self._wall_clock()
            if left <= 0:
                raise LoopbackDeliveryError(
                    f"robot {link.robot_id}: {expected - stats.received} of the Q-table "
                    f"datagrams sent to it on loopback not readable after {self.guard_s:g} s "
                    f"of wall time (kernel drops {stats.kernel_drops}); the emulated run stops "
                    "rather than go on with a result that depends on the machine's timing")
            if readable.poll(min(left, 0.05) * 1000):
                link.poll(budget_s=math.inf)


__all__ = ["DELIVERY_GUARD_S", "LoopbackDelivery", "LoopbackDeliveryError"]
