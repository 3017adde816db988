"""An emulated run is a function of its seed and options: the machine's timing does not change
what a robot hears, learns or does (the project's rule: every random draw from a seed the user
can set; an emulated run reproducible from it).

The robots keep talking real UDP on loopback; the disturbances below are injected into the
socket path of this process, as a loaded or stalled machine would impose them: datagrams that
become readable only some wall-clock time after ``sendto`` (softirq work deferred), and reads
that stall (a process descheduled inside ``poll``, past its wall-clock budget)."""

from __future__ import annotations

import _socket
import json
import queue
import socket
import threading
import time

import numpy as np
import pytest

from kobot.controller.comms import QTableLink
from kobot.emulator.emulated_run import run_emulated
from kobot.emulator.loopback import LoopbackDelivery, LoopbackDeliveryError

KEY = bytes(range(32))
# seed 7: the first exchange that changes a table comes within 60 s (robot 2 merges an entry)
RUN = {"algo": "srla", "n_robots": 4, "duration_s": 60.0, "seed": 7}


def _run(**kw):
    """The run's JSON object, every robot's counters (bus, loop, link) and final Q-table."""
    seen = {}

    def keep(swarm, controllers):
        seen["controllers"] = controllers

    result = run_emulated(RUN["algo"], RUN["n_robots"], duration_s=RUN["duration_s"],
                          seed=RUN["seed"], on_cycle=keep, **kw)
    return (json.dumps(result.as_dict(), sort_keys=True),
            json.dumps(result.robot_stats, sort_keys=True),
            [c.q.copy() for c in seen["controllers"]])


@pytest.fixture(scope="module")
def undisturbed():
    return _run()


class _LateDelivery:
    """Every datagram this process sends becomes readable ``delay_s`` of wall time after its
    ``sendto`` returned (in order), as when the kernel defers loopback delivery."""

    def __init__(self, delay_s: float, drop=lambda data: False) -> None:
        self.delay_s, self.drop = delay_s, drop
        self.queue: queue.Queue = queue.Queue()
        self.sent = 0
        self.thread = threading.Thread(target=self._deliver, daemon=True)
        self.thread.start()

    def sendto(self, sock, data, dest):
        if not self.drop(data):
            self.queue.put((time.monotonic() + self.delay_s, sock, bytes(data), dest))
        return len(data)

    def _deliver(self) -> None:
        while (item := self.queue.get()) is not None:
            due, sock, data, dest = item
            time.sleep(max(due - time.monotonic(), 0.0))
            try:
                _socket.socket.sendto(sock, data, dest)
                self.sent += 1
            except OSError:
                pass

    def close(self) -> None:
        self.queue.put(None)
        self.thread.join(5)


@pytest.fixture
def late_delivery(monkeypatch):
    made = []

    def install(delay_s, **kw):
        late = _LateDelivery(delay_s, **kw)
        made.append(late)
        monkeypatch.setattr(socket.socket, "sendto",
                            lambda sock, data, dest: late.sendto(sock, data, dest))
        return late

    yield install
    for late in made:
        late.close()


def test_tables_that_become_readable_late_change_nothing_a_robot_hears_or_learns(
        undisturbed, late_delivery):
    # 50 ms of wall time is several control cycles of this run: read at the next poll, the
    # tables of an exchange would be merged cycles later, or after the wait, or never
    late = late_delivery(0.05)
    disturbed = _run()
    assert late.sent > 0            # the tables did go through the (slowed) sockets
    assert disturbed[0] == undisturbed[0]         # the run's JSON
    assert disturbed[1] == undisturbed[1]         # each robot's counters, link's included
    for q_late, q in zip(disturbed[2], undisturbed[2]):
        np.testing.assert_array_equal(q_late, q)  # what each robot learned


def test_a_robot_stalled_while_reading_its_socket_hears_the_same_tables(undisturbed,
                                                                        monkeypatch):
    # every read takes longer than the link's whole wall-clock poll budget (5 ms)
    reads = []
    recvmsg = _socket.socket.recvmsg

    def slow_recvmsg(sock, *args):
        out = recvmsg(sock, *args)
        reads.append(1)
        time.sleep(0.006)
        return out

    monkeypatch.setattr(socket.socket, "recvmsg", slow_recvmsg)
    disturbed = _run()
    assert reads
    assert disturbed[0] == undisturbed[0]
    assert disturbed[1] == undisturbed[1]
    for q_slow, q in zip(disturbed[2], undisturbed[2]):
        np.testing.assert_array_equal(q_slow, q)


def _pair():
    a = QTableLink(1, KEY, port=0, bind_address="127.0.0.1", expected_shape=(2, 3))
    b = QTableLink(2, KEY, port=0, bind_address="127.0.0.1", expected_shape=(2, 3))
    a.destinations, b.destinations = [b.address], [a.address]
    return a, b


def test_the_receiver_has_read_every_table_sent_to_it_before_its_cycle():
    a, b = _pair()
    with a, b:
        delivery = LoopbackDelivery([a, b])
        for k in range(3):
            a.send(np.full((2, 3), float(k)), waiting=True, partner_id=2)
        delivery.after_cycle(0)
        delivery.before_cycle(1)
        assert b.stats.received == 3 and b.stats.accepted == 3
        assert b.receiver.latest_from(1).q[0, 0] == 2.0
        delivery.before_cycle(0)            # nothing was sent to robot 1: nothing to wait for
        assert a.stats.received == 0


def test_a_table_the_kernel_never_delivers_stops_the_run_loudly(late_delivery):
    a, b = _pair()
    with a, b:
        late_delivery(0.0, drop=lambda data: True)   # sendto "succeeds", nothing arrives
        delivery = LoopbackDelivery([a, b], guard_s=0.2)
        a.send(np.zeros((2, 3)))
        delivery.after_cycle(0)
        with pytest.raises(LoopbackDeliveryError, match="robot 2: 1 of the Q-table datagrams"):
            delivery.before_cycle(1)


def test_a_failed_loopback_send_stops_the_run_loudly():
    a, b = _pair()
    with a, b:
        delivery = LoopbackDelivery([a, b])
        b.close()
        a.destinations = [("127.0.0.1", 0)]     # port 0: the kernel refuses the send
        a.send(np.zeros((2, 3)))
        assert a.send_stats.errors == 1
        with pytest.raises(LoopbackDeliveryError, match="robot 1: a Q-table send"):
            delivery.after_cycle(0)


def test_kobot_run_says_in_one_line_that_a_table_was_not_delivered_and_exits_1(
        late_delivery, monkeypatch, capsys):
    from kobot.cli import main as cli
    from kobot.emulator import loopback

    late_delivery(0.0, drop=lambda data: True)       # every table lost on the way
    # the guard of 10 s wall, shortened: LoopbackDelivery(links, guard_s, wall_clock)
    monkeypatch.setattr(loopback.LoopbackDelivery.__init__, "__defaults__", (0.2, time.monotonic))
    rc = cli.main(["run", "--emulate", "--robots", "2", "--algo", "srla", "--duration", "600",
                   "--seed", "7", "--json"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    assert len(err) == 1 and err[0].startswith("kobot run: robot "), err
    assert "not readable after 0.2 s of wall time" in err[0] and "Traceback" not in err[0]
