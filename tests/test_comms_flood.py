"""Q-table sharing holds under flood, forged sequence numbers and a robot whose clock went back."""

from __future__ import annotations

import os
import socket

import numpy as np

from kobot.controller import comms, qtable_wire
from kobot.controller.comms import QTableLink, QTableReceiver
from kobot.controller.qtable_wire import encode_message, initial_sequence, next_boot_epoch

KEY = bytes(range(32))


def table(v=1.0):
    return np.full((7, 6), v)


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_a_junk_flood_of_1000_datagrams_per_second_starves_no_partner_table():
    rx = QTableLink(2, KEY, port=0, bind_address="127.0.0.1", expected_shape=(7, 6))
    tx = QTableLink(1, KEY, port=0, bind_address="127.0.0.1", destinations=[rx.address])
    flood = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    heard = 0
    try:
        for _cycle in range(50):  # 5 s at 10 Hz
            for _ in range(100):  # 1000 junk datagrams per second, from one source
                flood.sendto(os.urandom(400), rx.address)
            tx.send(table(), waiting=True, partner_id=2)
            heard += len(rx.poll())
        heard += len(rx.poll(budget_s=1.0))  # a loaded machine may leave the last one queued
    finally:
        flood.close()
        tx.close()
        rx.close()
    # before: at most 64 datagrams read per cycle, ~95 % of partner tables lost
    assert heard == 50
    dropped = rx.stats.dropped
    assert dropped["garbage"] + dropped["rate_limited"] + rx.stats.kernel_drops >= 4900


def test_kernel_drops_on_a_full_receive_buffer_are_counted():
    rx = QTableLink(2, KEY, port=0, bind_address="127.0.0.1")
    rx._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # tiny: overflow quickly
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for _ in range(2000):
            tx.sendto(b"x" * 1000, rx.address)
        rx.poll()
        # the kernel stamps its running drop count on each datagram it queues: the next one
        # after the overflow tells
        tx.sendto(b"y" * 100, rx.address)
        rx.poll()
        assert 1000 < rx.stats.kernel_drops < 2000
    finally:
        tx.close()
        rx.close()


def test_one_source_address_is_rate_limited_before_any_mac_whatever_its_ports():
    clock = Clock()
    rx = QTableReceiver(KEY, 2, clock=clock)
    # one address rotating over 1000 source ports is one source (before: 1000 sources)
    passed = sum(rx.rate_ok(("10.0.0.9", 1 + k)) for k in range(1000))
    assert rx.stats.dropped["rate_limited"] == 1000 - comms.RATE_BURST
    # and of what the address' bucket let through, the MAC budget of all sources took its share
    assert passed == comms.MAC_BURST
    assert rx.stats.dropped["over_budget"] == comms.RATE_BURST - comms.MAC_BURST
    clock.t += 1.0
    assert rx.rate_ok(("127.0.0.1", 5))  # another source is not affected
    assert sum(rx.rate_ok(("10.0.0.9", 1)) for _ in range(1000)) == comms.MAC_BURST - 1
    assert rx.stats.dropped["rate_limited"] == 2000 - comms.RATE_BURST - comms.RATE_PER_SOURCE_PER_S


def test_a_partner_keeps_90_percent_of_its_tables_through_10000_pps_from_rotating_ports():
    """Red team: forged datagrams of exactly a table's size with the right magic and version (so
    only the MAC tells them) at 10 000 per second from 512 source ports of one address, while a
    genuine partner sends its table at 10 Hz from another; the receiver runs as a robot's loop
    does (a poll per cycle, its sleep reading the socket). Before: keyed on (address, port),
    every datagram cost a MAC and 34 % of the partner's tables arrived."""
    import json
    import subprocess
    import sys
    import time
    from pathlib import Path

    from kobot.controller.ratelimit import drain_while_waiting

    rx = QTableLink(2, KEY, port=0, bind_address="127.0.0.1", expected_shape=(7, 6))
    tx = QTableLink(1, KEY, port=0, bind_address="127.0.0.1", destinations=[rx.address])
    length = qtable_wire.HEADER_BYTES + 8 * 42 + qtable_wire.MAC_BYTES
    flood = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name("flood.py")), "127.0.0.1",
         str(rx.address[1]), "10000", "7", "--sources", "512", "--source-address", "127.0.0.2",
         "--valid-header", (qtable_wire.MAGIC + bytes([qtable_wire.VERSION, 0])).hex(),
         "--length", str(length)], stdout=subprocess.PIPE, text=True)
    heard = sent = 0
    try:
        drain_while_waiting([rx], 1.0)          # the flood is on
        next_t = time.monotonic()
        for _cycle in range(50):                # 5 s at 10 Hz
            tx.send(table(), waiting=True, partner_id=2)
            sent += 1
            rx.poll()
            if rx.partner_table(1, max_age_s=0.15) is not None:
                heard += 1
            next_t += 0.1
            drain_while_waiting([rx], next_t - time.monotonic())
        offered = json.loads(flood.communicate(timeout=30)[0].strip().splitlines()[-1])
    finally:
        if flood.poll() is None:
            flood.kill()
            flood.communicate()
        tx.close()
        rx.close()
    dropped = rx.stats.dropped
    print(f"\n{offered['pps']} forged pps: {rx.stats.accepted} of {sent} tables accepted, "
          f"{heard} cycles with a fresh one; MACs spent on forgeries {dropped['bad_mac']}, "
          f"rate_limited {dropped['rate_limited']}, over_budget {dropped['over_budget']}, "
          f"kernel drops {rx.stats.kernel_drops}")
    assert offered["pps"] >= 5000, "the flood did not reach half its rate here"
    assert rx.stats.accepted >= 0.9 * sent
    # MACs computed on forgeries: the address' burst, then its rate (not one per datagram)
    assert dropped["bad_mac"] <= comms.RATE_BURST + 8 * comms.RATE_PER_SOURCE_PER_S


def test_a_key_holder_cannot_lock_a_known_robot_out_with_sequence_2_64_minus_1():
    clock = Clock()
    rx = QTableReceiver(KEY, 2, clock=clock)
    seq = initial_sequence(5)
    assert rx.accept(encode_message(KEY, 1, seq, table())) is not None
    clock.t += 0.1
    assert rx.accept(encode_message(KEY, 1, 2**64 - 1, table(9.0))) is None
    assert rx.stats.dropped["too_far_ahead"] == 1
    clock.t += 0.1
    assert rx.accept(encode_message(KEY, 1, seq + 1, table())) is not None


def test_a_forged_first_contact_locks_a_robot_out_for_at_most_the_sender_ttl():
    clock = Clock()
    rx = QTableReceiver(KEY, 2, clock=clock)
    assert rx.accept(encode_message(KEY, 1, 2**64 - 1, table(9.0))) is not None
    genuine = initial_sequence(7)
    assert rx.accept(encode_message(KEY, 1, genuine, table())) is None  # stale meanwhile
    clock.t += comms.SENDER_TTL_S + 0.1  # nothing can follow 2**64 - 1: the entry expires
    assert rx.accept(encode_message(KEY, 1, genuine + 1, table())) is not None


def test_a_robot_whose_clock_went_back_is_not_locked_out_with_its_boot_counter(tmp_path):
    clock = Clock()
    rx = QTableReceiver(KEY, 2, clock=clock)
    path = tmp_path / "boot.json"
    wall = 1_800_000_000.0
    first = next_boot_epoch(path, wall_clock=lambda: wall)
    for k in range(5):
        assert rx.accept(encode_message(KEY, 1, initial_sequence(first) + k, table())) is not None
    clock.t += 20.0  # the robot restarts, its RTC-less clock now a year behind
    second = next_boot_epoch(path, wall_clock=lambda: wall - 3e7)
    assert second == first + 1
    assert rx.accept(encode_message(KEY, 1, initial_sequence(second), table())) is not None
    # without the counter, a clock-based epoch a year back is stale to this receiver
    assert rx.accept(encode_message(KEY, 1, initial_sequence(int(wall - 3e7)), table())) is None


def test_a_damaged_boot_counter_file_still_gives_a_higher_epoch(tmp_path):
    path = tmp_path / "boot.json"
    path.write_text("{not json")
    assert next_boot_epoch(path, wall_clock=lambda: 1000.0) == 1001
    assert next_boot_epoch(path, wall_clock=lambda: 5.0) == 1002


def test_65k_forged_robot_ids_keep_the_receivers_memory_bounded():
    clock = Clock()
    rx = QTableReceiver(KEY, 2, clock=clock)
    for rid in range(0, 65535, 1):
        if rid == 2:
            continue
        rx.accept(encode_message(KEY, rid, 1, table()))
    assert rx.n_senders == comms.MAX_SENDERS  # least recently heard evicted: ~2 MB at most
    assert rx.stats.evicted_senders == 65534 - comms.MAX_SENDERS
    assert rx.latest_from(65534) is not None


def test_the_link_starts_from_the_given_initial_sequence():
    link = QTableLink(1, KEY, port=0, bind_address="127.0.0.1",
                      initial_sequence=initial_sequence(42))
    try:
        assert link.next_sequence >> 32 == 42
    finally:
        link.close()


def test_the_flood_benchmark_prints_what_got_through():
    import json
    import subprocess
    import sys
    from pathlib import Path

    out = subprocess.run([sys.executable, "-m", "kobot.cli.main", "bench", "flood", "--pps",
                          "2000", "--seconds", "1", "--sources", "64", "--json"],
                         cwd=Path(__file__).resolve().parents[1], capture_output=True, text=True,
                         timeout=180, check=False)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    q, s = result["qtable"], result["supervision"]
    assert q["tables_sent"] == 10 and q["tables_accepted"] >= 9
    assert q["macs_on_forgeries"] <= comms.RATE_BURST + 3 * comms.RATE_PER_SOURCE_PER_S
    assert all(v is not None for v in s["ack_s"].values()), s


def _forged_flood_cycle(rx, n, cycle):
    """n datagrams of the right shape under another key, each from its own address: every one
    is under its address' rate, so only the MAC can tell it from a partner's."""
    forged = encode_message(bytes(range(1, 33)), 7, 1000 + cycle, table())
    for k in range(n):
        source = (f"10.1.{(cycle * n + k) // 250 % 250}.{(cycle * n + k) % 250 + 1}", 4000)
        if rx.rate_ok(source):
            rx.accept(forged, source)


def test_a_forged_flood_from_many_addresses_starves_no_partner_already_heard():
    clock = Clock()
    rx = QTableReceiver(KEY, 2, expected_shape=(7, 6), clock=clock)
    partner = ("10.0.0.1", 5000)
    assert rx.rate_ok(partner) and rx.accept(encode_message(KEY, 1, 10, table()), partner)
    heard = 0
    for cycle in range(50):            # 5 s at 10 Hz, 2000 forged datagrams per second
        clock.t += 0.1
        _forged_flood_cycle(rx, 200, cycle)
        if rx.rate_ok(partner) and rx.accept(encode_message(KEY, 1, 11 + cycle, table()), partner):
            heard += 1
    assert heard == 50                 # before: the flood spent the one MAC budget first, 0 heard
    dropped = rx.stats.dropped
    assert dropped["bad_mac"] + dropped["over_budget"] == 50 * 200
    assert dropped["bad_mac"] <= comms.MAC_BURST + comms.MACS_PER_S * 5.0   # the unknown's budget


def test_a_partner_silent_for_longer_than_the_sender_ttl_is_a_first_contact_again():
    clock = Clock()
    rx = QTableReceiver(KEY, 2, expected_shape=(7, 6), clock=clock)
    partner = ("10.0.0.1", 5000)
    assert rx.rate_ok(partner) and rx.accept(encode_message(KEY, 1, 10, table()), partner)
    clock.t += comms.SENDER_TTL_S + 1.0
    _forged_flood_cycle(rx, 200, 0)    # the unknown's budget is spent ...
    assert not rx.rate_ok(partner)     # ... and the partner, forgotten, shares it
    assert rx.stats.dropped["over_budget"] >= 1


def _forged_as_partner(rx, partner, n, cycle, forge):
    """n forged datagrams (under another key, so only the MAC tells them) from the partner's
    own source address; ``forge(k)`` gives each one's (robot ID, sequence)."""
    other_key = bytes(range(1, 33))
    for k in range(n):
        robot_id, sequence = forge(cycle * n + k)
        data = encode_message(other_key, robot_id, sequence, table(9.0), waiting=True,
                              partner_id=2)
        assert rx.precheck(data) is None           # past the cheap checks: right size, magic
        if rx.rate_ok(partner, data):
            rx.accept(data, partner)


def _partner_under_forged_flood(forge, cycles=50, per_cycle=200):
    """A partner heard once, then 5 s of its 10 Hz tables among 2000 forged datagrams per
    second from its own address; the tables of the partner accepted, and the receiver."""
    clock = Clock()
    rx = QTableReceiver(KEY, 2, expected_shape=(7, 6), clock=clock)
    partner = ("10.0.0.1", 5000)
    first = encode_message(KEY, 1, initial_sequence(3), table(), waiting=True, partner_id=2)
    assert rx.rate_ok(partner, first) and rx.accept(first, partner)
    heard = 0
    for cycle in range(cycles):
        clock.t += 0.1
        _forged_as_partner(rx, partner, per_cycle, cycle, forge)
        data = encode_message(KEY, 1, initial_sequence(3) + 1 + cycle, table(), waiting=True,
                              partner_id=2)
        if rx.rate_ok(partner, data) and rx.accept(data, partner):
            heard += 1
    return heard, rx


def test_a_forged_flood_from_the_partners_own_address_starves_none_of_its_tables():
    # forgeries that claim another robot, and forgeries that claim the partner with sequence
    # numbers a forger who does not read its traffic can only guess (its epoch right, here)
    rng = np.random.default_rng(4)
    for forge in (lambda k: (7, 1000 + k),
                  lambda k: (1, initial_sequence(3) + int(rng.integers(1000, 2**32)))):
        heard, rx = _partner_under_forged_flood(forge)
        # before: the flood spent the partner's address bucket (100/s) first, 0 of 50 heard
        assert heard == 50, rx.stats.dropped
        dropped = rx.stats.dropped
        assert dropped["bad_mac"] + dropped["over_budget"] + dropped["rate_limited"] == 10_000
        # what the forgeries cost: the address' rate, never more
        assert dropped["bad_mac"] <= comms.RATE_BURST + comms.RATE_PER_SOURCE_PER_S * 5.0


def test_a_forger_reading_the_partners_traffic_costs_at_most_its_lane_in_macs():
    # the worst case: every forgery claims the partner's very next sequence numbers; only the
    # MAC tells them apart, so the flood's MACs are bounded (lane + address rate), and the
    # partner competes with it for them
    seq0 = initial_sequence(3)
    heard, rx = _partner_under_forged_flood(lambda k: (1, seq0 + 1 + k // 200))
    dropped = rx.stats.dropped
    lane_macs = comms.LANE_BURST + comms.LANE_RATE_PER_S * 5.0
    assert dropped["bad_mac"] <= lane_macs + comms.RATE_BURST + comms.RATE_PER_SOURCE_PER_S * 5.0
    print(f"\nforged next sequence numbers, 2000/s from the partner's address: {heard} of 50 "
          f"tables heard; MACs on forgeries {dropped['bad_mac']}")


def test_the_lane_is_the_senders_own_address_only():
    # a datagram claiming the partner's next sequence number from another address takes that
    # address' path (its buckets), not the partner's lane
    clock = Clock()
    rx = QTableReceiver(KEY, 2, expected_shape=(7, 6), clock=clock)
    partner, other = ("10.0.0.1", 5000), ("10.0.0.9", 5000)
    first = encode_message(KEY, 1, 10, table())
    assert rx.rate_ok(partner, first) and rx.accept(first, partner)
    forged = encode_message(bytes(range(1, 33)), 1, 11, table())
    passed = sum(rx.rate_ok(other, forged) for _ in range(1000))
    # the unknown's MAC budget, as before (the partner's first contact took one)
    assert passed == comms.MAC_BURST - 1
    assert rx.stats.dropped["rate_limited"] == 1000 - comms.RATE_BURST


def test_a_robots_link_hears_its_partner_through_2000_forged_pps_from_the_partners_address():
    """The same through the robot's UDP link: on loopback the partner and the forger share the
    address 127.0.0.1 (the forger rotates ports); the link's clock is virtual (10 Hz cycles)."""
    clock = Clock()
    rx = QTableLink(2, KEY, port=0, bind_address="127.0.0.1", expected_shape=(7, 6),
                    clock=clock)
    tx = QTableLink(1, KEY, port=0, bind_address="127.0.0.1", destinations=[rx.address],
                    initial_sequence=initial_sequence(3))
    forgers = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(8)]
    rng = np.random.default_rng(9)
    other_key = bytes(range(1, 33))
    heard = 0
    try:
        tx.send(table(), waiting=True, partner_id=2)   # the partner is heard before the flood
        rx.poll(budget_s=10.0)
        assert rx.stats.accepted == 1
        for cycle in range(50):             # 5 s at 10 Hz, 200 forgeries per cycle
            clock.t += 0.1
            for k in range(200):
                claim = (1, initial_sequence(3) + int(rng.integers(1000, 2**32))) if k % 2 \
                    else (7, 1000 + 200 * cycle + k)
                forgers[k % 8].sendto(encode_message(other_key, *claim, table(9.0), waiting=True,
                                                     partner_id=2), rx.address)
            tx.send(table(), waiting=True, partner_id=2)
            rx.poll(budget_s=10.0)            # this test's machine may be slow; the robot's is 5 ms
            if rx.partner_table(1, max_age_s=0.05) is not None:
                heard += 1
    finally:
        for s in forgers:
            s.close()
        tx.close()
        rx.close()
    assert heard == 50, rx.stats.as_dict()       # without the lane: 0 (the address bucket spent)
    assert rx.stats.dropped["bad_mac"] <= comms.RATE_BURST + comms.RATE_PER_SOURCE_PER_S * 5.0
