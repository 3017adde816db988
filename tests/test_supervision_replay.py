"""Red team: replayed genuine statuses never make a dead robot look alive.

The replay harness captures every status a robot sends (it is on the robot's network, as any
laptop is: here a second status destination on loopback), waits until the robot is dead, then
sends the captured statuses, genuine and correctly signed, to supervisors: the one that watched
the robot, a fresh one that remembers what it saw before (its seen-file), and a fresh one on a
machine that never saw the robot. Each must show the robot stale within 3 s of its death, and
none may take the replayer's address as the robot's (where commands would go).
"""

from __future__ import annotations

import json
import socket
import threading
import time

from kobot.cli.supervisor import Supervisor
from kobot.controller import supervision as sv
from kobot.controller import supervision_wire as wire

KEY = bytes(range(32))


class StillRobot:
    def status_fields(self):
        return {"algo": "srla", "mode": "walking", "on_cue": False, "floor": 12.0}

    def stop_motors(self):
        return True

    def save(self):
        pass

    def set_params(self, values):
        raise KeyError(next(iter(values)))

    def file_path(self, name):
        return None


def _capture(sock: socket.socket) -> list[bytes]:
    sock.settimeout(0.0)
    out = []
    while True:
        try:
            out.append(sock.recv(wire.MAX_DATAGRAM_BYTES + 1))
        except (BlockingIOError, TimeoutError):
            return out


def _replay(datagrams, destinations, seconds: float, source=("127.0.0.1", 0)) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(source)
        end = time.monotonic() + seconds
        k = 0
        while time.monotonic() < end:
            for dest in destinations:
                s.sendto(datagrams[k % len(datagrams)], dest)
            k += 1
            time.sleep(0.05)


def test_replayed_statuses_of_a_dead_robot_show_it_stale_within_3_s(tmp_path):
    seen = tmp_path / "seen.json"
    watcher = Supervisor(KEY, port=0, bind_address="127.0.0.1", seen_path=seen)
    sniffer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sniffer.bind(("127.0.0.1", 0))
    sniffer.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    agent = sv.SupervisionAgent(3, KEY, StillRobot(), port=0, bind_address="127.0.0.1",
                                broadcast=False, status_period_s=0.2, start_running=False,
                                status_destinations=[watcher._sock.getsockname(),
                                                     sniffer.getsockname()])
    robot_address = agent.address
    alive = threading.Event()
    alive.set()

    def loop():
        while alive.is_set():
            agent.poll()
            agent.wait(0.1)

    t = threading.Thread(target=loop)
    t.start()
    try:
        watcher.discover(2.0)
        assert 3 in watcher.robots and not watcher.is_stale(3)
        assert watcher.robots[3].address == robot_address
    finally:
        alive.clear()
        t.join()
        agent.close()              # the robot dies
    died = time.monotonic()
    captured = _capture(sniffer)
    sniffer.close()
    assert len(captured) >= 5
    watcher.save_seen()            # what the watcher saw survives it (its seen-file)
    late = Supervisor(KEY, port=0, bind_address="127.0.0.1", seen_path=seen)
    stranger = Supervisor(KEY, port=0, bind_address="127.0.0.1")
    supervisors = {"watcher": watcher, "restarted": late, "stranger": stranger}
    try:
        dests = [s._sock.getsockname() for s in supervisors.values()]
        # from another address, and from the dead robot's own (its port is free now)
        for source in (("127.0.0.1", 0), robot_address):
            r = threading.Thread(target=_replay, args=(captured, dests, 1.5, source))
            r.start()
            while r.is_alive():
                for s in supervisors.values():
                    s.receive(0.02)
            r.join()
        for s in supervisors.values():
            s.receive(0.1)
        assert time.monotonic() - died < 3.5
        while time.monotonic() - died < 3.05:
            for s in supervisors.values():
                s.receive(0.05)
        report = {}
        for name, s in supervisors.items():
            view = s.robots.get(3)
            report[name] = None if view is None else {
                "stale": s.is_stale(3), "verified": view.verified, "address": view.address,
                "replayed_refused": s.stats.refused["replayed"]}
        print("\n" + json.dumps(report, default=str))
        for name, s in supervisors.items():
            # before: a fresh supervisor showed the dead robot `stopped`, 0.05 s old, at the
            # replayer's address
            assert s.robots.get(3) is None or s.is_stale(3), name
            view = s.robots.get(3)
            if view is not None and view.verified:
                assert view.address == robot_address, name
        assert watcher.robots[3].verified and watcher.robots[3].address == robot_address
        # the restarted supervisor refused what it had seen before by its persisted counter
        assert late.stats.refused["replayed"] > 0
    finally:
        for s in supervisors.values():
            s.close()


def test_a_live_robot_is_verified_by_its_answer_to_a_challenge_and_a_new_address_is_checked():
    sup = Supervisor(KEY, port=0, bind_address="127.0.0.1", supervisor_id=5)
    agent = sv.SupervisionAgent(4, KEY, StillRobot(), port=0, bind_address="127.0.0.1",
                                broadcast=False, status_period_s=0.2,
                                status_destinations=[sup._sock.getsockname()])
    alive = threading.Event()
    alive.set()

    def loop():
        while alive.is_set():
            agent.poll()
            agent.wait(0.05)

    t = threading.Thread(target=loop)
    t.start()
    try:
        sup.discover(1.5)
        view = sup.robots[4]
        assert view.verified and not sup.is_stale(4)
        assert sup.stats.challenges_sent >= 1 and sup.stats.challenges_answered >= 1
        # one genuine status re-sent from elsewhere: not trusted, the view keeps the robot's
        # own address, and it is challenged there (answered by the real robot)
        status = wire.encode(KEY, wire.KIND_STATUS, 4, 2 ** 63, {"robot": 4,
                                                             "session": agent.session})
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            s.sendto(status, sup._sock.getsockname())
        sup.receive(0.5)
        assert sup.robots[4].address == agent.address
        assert sup.stats.untrusted_status >= 1
        ack = sup.command([4], "pause")[4]
        assert ack is not None and ack.ok
    finally:
        alive.clear()
        t.join()
        agent.close()
        sup.close()
