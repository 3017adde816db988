"""Q-table sharing: robots hear each other's tables over UDP and refuse everything untrustworthy."""

import hashlib
import hmac
import socket
import struct
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kobot.controller.comms import QTableLink, QTableReceiver
from kobot.controller.qtable_wire import (
    DROP_REASONS,
    HEADER,
    MAC_BYTES,
    MAGIC,
    MAX_DATAGRAM_BYTES,
    NO_PARTNER,
    MessageRejected,
    decode_message,
    encode_message,
)

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))
SHAPE = (7, 6)


def table(seed: int = 0, shape=SHAPE) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.0, 255.0, size=shape)
    q[rng.uniform(size=shape) < 0.3] = np.nan  # never-visited entries
    return q


def forge(key, robot_id, sequence, payload: bytes, n_states, n_actions, *, version=1, flags=0,
          state=0, partner=NO_PARTNER, magic=MAGIC) -> bytes:
    """A datagram built field by field, signed with ``key`` (a buggy or hostile sender's)."""
    body = HEADER.pack(magic, version, flags, robot_id, sequence, 0.0, state, 0, partner,
                       n_states, n_actions) + payload
    return body + hmac.new(key, body, hashlib.sha256).digest()


def floats(values) -> bytes:
    return np.asarray(values, dtype="<f8").tobytes()


def wait_for(link: QTableLink, n: int = 1, timeout_s: float = 2.0) -> list:
    got, deadline = [], time.monotonic() + timeout_s
    while len(got) < n and time.monotonic() < deadline:
        got += link.poll()
        if len(got) < n:
            time.sleep(0.002)
    return got


def wait_until_counted(link: QTableLink, total: int, timeout_s: float = 2.0) -> None:
    deadline = time.monotonic() + timeout_s
    while link.stats.accepted + link.stats.dropped_total < total and time.monotonic() < deadline:
        link.poll()
        time.sleep(0.002)


@pytest.fixture
def pair():
    a = QTableLink(1, KEY, port=0, bind_address="127.0.0.1", expected_shape=SHAPE)
    b = QTableLink(2, KEY, port=0, bind_address="127.0.0.1", expected_shape=SHAPE)
    a.destinations = [b.address]
    b.destinations = [a.address]
    yield a, b
    a.close()
    b.close()


@pytest.fixture
def raw_sender():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    yield sock
    sock.close()


def test_a_table_crosses_the_network_bit_exactly_with_unvisited_entries_kept(pair):
    a, b = pair
    q = table(1)
    assert a.send(q, waiting=True, partner_id=2)
    (msg,) = wait_for(b)
    assert msg.robot_id == 1 and msg.waiting and msg.partner_id == 2
    assert np.array_equal(np.isnan(msg.q), np.isnan(q))
    assert np.array_equal(msg.q[~np.isnan(q)], q[~np.isnan(q)])
    unvisited_bits = msg.q.view(np.uint64)[np.isnan(q)]
    assert np.all(unvisited_bits == 0x7FF8000000000000)


def test_the_partner_table_is_offered_only_while_the_partner_waits_with_us(pair):
    a, b = pair
    a.send(table(2), waiting=True, partner_id=5)  # waiting, but with robot 5
    wait_for(b)
    assert b.partner_table(1) is None
    a.send(table(3), waiting=False)
    wait_for(b)
    assert b.partner_table(1) is None
    a.send(table(4), waiting=True, partner_id=2)
    wait_for(b)
    assert np.array_equal(b.partner_table(1), table(4), equal_nan=True)
    assert b.partner_table(7) is None  # a robot we never heard


def test_the_partner_table_expires_when_the_partner_falls_silent():
    now = [100.0]
    rx = QTableReceiver(KEY, own_robot_id=2, expected_shape=SHAPE, clock=lambda: now[0])
    rx.accept(encode_message(KEY, 1, 10, table(), waiting=True, partner_id=2))
    assert rx.partner_table(1, max_age_s=5.0) is not None
    now[0] += 6.0
    assert rx.partner_table(1, max_age_s=5.0) is None


def test_sequence_numbers_increase_per_datagram_and_survive_a_restart():
    first = QTableLink(1, KEY, port=0, bind_address="127.0.0.1")
    s0 = first.next_sequence
    first.send(table())
    assert first.next_sequence == s0 + 1
    first.close()
    time.sleep(0.01)  # the clock-based start has millisecond resolution
    restarted = QTableLink(1, KEY, port=0, bind_address="127.0.0.1")
    assert restarted.next_sequence > s0 + 1
    restarted.close()


def test_a_replayed_datagram_is_dropped(pair, raw_sender):
    _, b = pair
    datagram = encode_message(KEY, 9, 1000, table())
    raw_sender.sendto(datagram, b.address)
    raw_sender.sendto(datagram, b.address)
    wait_until_counted(b, 2)
    assert b.stats.accepted == 1 and b.stats.dropped["replayed"] == 1


def test_an_older_sequence_number_is_dropped_as_stale(pair, raw_sender):
    _, b = pair
    raw_sender.sendto(encode_message(KEY, 9, 1000, table()), b.address)
    raw_sender.sendto(encode_message(KEY, 9, 999, table()), b.address)
    raw_sender.sendto(encode_message(KEY, 8, 5, table()), b.address)  # other senders are separate
    wait_until_counted(b, 3)
    assert b.stats.accepted == 2 and b.stats.dropped["stale"] == 1


def test_a_table_signed_with_another_key_is_dropped(pair, raw_sender):
    _, b = pair
    raw_sender.sendto(encode_message(OTHER_KEY, 9, 1, table()), b.address)
    wait_until_counted(b, 1)
    assert b.stats.dropped["bad_mac"] == 1 and b.partner_table(9) is None


def test_a_tampered_table_is_dropped(pair, raw_sender):
    _, b = pair
    datagram = bytearray(encode_message(KEY, 9, 1, table()))
    datagram[40] ^= 0x01
    raw_sender.sendto(bytes(datagram), b.address)
    wait_until_counted(b, 1)
    assert b.stats.dropped["bad_mac"] == 1


def test_a_table_of_another_shape_is_dropped(pair, raw_sender):
    _, b = pair
    raw_sender.sendto(encode_message(KEY, 9, 1, table(shape=(7, 44))), b.address)
    wait_until_counted(b, 1)
    assert b.stats.dropped["wrong_shape"] == 1


@pytest.mark.parametrize("bad_value, reason", [
    (np.inf, "non_finite"),
    (-np.inf, "non_finite"),
    (np.array([0x7FF8000000000001], dtype="<u8").view("<f8")[0], "non_finite"),  # NaN payload
    (np.array([0xFFF8000000000000], dtype="<u8").view("<f8")[0], "non_finite"),  # negative NaN
    (255.5, "out_of_range"),
    (-1.5, "out_of_range"),
    (1e300, "out_of_range"),
])
def test_a_correctly_signed_table_with_impossible_values_is_dropped(pair, raw_sender, bad_value,
                                                                    reason):
    _, b = pair
    values = np.zeros(SHAPE[0] * SHAPE[1])
    values[17] = bad_value
    raw_sender.sendto(forge(KEY, 9, 1, floats(values), *SHAPE), b.address)
    wait_until_counted(b, 1)
    assert b.stats.dropped[reason] == 1 and b.stats.accepted == 0


def test_the_extremes_of_the_value_range_are_accepted():
    rx = QTableReceiver(KEY, own_robot_id=2, expected_shape=(1, 3))
    assert rx.accept(forge(KEY, 9, 1, floats([-1.0, 255.0, np.nan]), 1, 3)) is not None


def test_an_oversize_datagram_is_dropped_unread(pair, raw_sender):
    _, b = pair
    raw_sender.sendto(b"\x00" * (MAX_DATAGRAM_BYTES + 1), b.address)
    wait_until_counted(b, 1)
    assert b.stats.dropped["oversize"] == 1


def test_truncated_and_inconsistent_datagrams_are_dropped():
    rx = QTableReceiver(KEY, own_robot_id=2, expected_shape=SHAPE)
    good = encode_message(KEY, 9, 1, table())
    rx.accept(good[:20])
    rx.accept(good[:-MAC_BYTES - 8] + good[-MAC_BYTES:])  # payload cut, MAC moved: bad MAC
    # Signed, but says 7 x 6 and carries 7 x 5 values: the sender's own bug.
    rx.accept(forge(KEY, 9, 2, floats(np.zeros(35)), *SHAPE))
    rx.accept(forge(KEY, 9, 3, floats(np.zeros(43)), *SHAPE))
    rx.accept(forge(KEY, 9, 4, floats(np.zeros(42)), *SHAPE, flags=1))
    rx.accept(forge(KEY, 9, 5, b"", 0, 6))
    rx.accept(forge(KEY, 9, 6, floats(np.zeros(42)), *SHAPE, version=2))
    rx.accept(forge(KEY, 9, 7, floats(np.zeros(42)), *SHAPE, magic=b"XXXX"))
    d = rx.stats.dropped
    assert (d["truncated"], d["bad_mac"], d["malformed"], d["bad_version"], d["garbage"]) == \
        (2, 1, 3, 1, 1)
    assert rx.stats.accepted == 0


def test_our_own_broadcast_echo_is_ignored():
    link = QTableLink(4, KEY, port=0, bind_address="127.0.0.1", expected_shape=SHAPE)
    try:
        link.destinations = [link.address]
        link.send(table())
        wait_until_counted(link, 1)
        assert link.stats.dropped["own"] == 1 and link.stats.accepted == 0
    finally:
        link.close()


def test_poll_returns_at_once_when_nothing_arrived(pair):
    _, b = pair
    t0 = time.perf_counter()
    for _ in range(100):
        assert b.poll() == []
    assert time.perf_counter() - t0 < 0.5  # generous: 100 non-blocking polls, not a timing claim


def test_sending_into_a_dead_network_does_not_stop_the_control_loop():
    link = QTableLink(1, KEY, port=0, bind_address="127.0.0.1",
                      destinations=[("127.0.0.1", 9), ("0.0.0.0", 0)])
    try:
        for _ in range(5):
            link.send(table())  # must not raise
        assert link.send_stats.sent + link.send_stats.errors == 10
        link.poll()
    finally:
        link.close()


def test_a_port_in_use_gives_a_message_naming_the_config_key():
    first = QTableLink(1, KEY, port=0, bind_address="127.0.0.1")
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", 0))
    try:
        with pytest.raises(OSError, match="swarm.udp_port"):
            QTableLink(2, KEY, port=blocker.getsockname()[1], bind_address="127.0.0.1")
    finally:
        blocker.close()
        first.close()


def test_a_short_swarm_key_is_refused():
    with pytest.raises(ValueError, match="swarm.key_hex"):
        QTableReceiver(b"short")


def test_the_sender_refuses_tables_that_receivers_would_drop():
    for bad in (np.full(SHAPE, np.inf), np.full(SHAPE, 300.0), np.zeros(5),
                np.zeros((100, 100))):
        with pytest.raises(ValueError):
            encode_message(KEY, 1, 1, bad)


def test_a_stream_of_random_datagrams_is_survived_and_counted(pair, raw_sender):
    a, b = pair
    rng = np.random.default_rng(1234)
    n = 300
    for i in range(n):
        length = int(rng.integers(0, 3000))
        junk = rng.integers(0, 256, size=length, dtype=np.uint8).tobytes()
        if i % 3 == 0 and length >= 5:
            junk = MAGIC + b"\x01" + junk[5:]  # gets past the magic, fails the MAC
        raw_sender.sendto(junk, b.address)
        if i % 50 == 49:
            b.poll()
    wait_until_counted(b, n)
    assert b.stats.accepted == 0
    assert b.stats.dropped_total == n
    # ... and the link still works afterwards
    a.send(table(5))
    assert len(wait_for(b)) == 1


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=600))
def test_decoding_arbitrary_bytes_only_ever_rejects(data):
    try:
        decode_message(KEY, data, SHAPE)
    except MessageRejected as rejected:
        assert rejected.reason in DROP_REASONS
    else:
        pytest.fail("random bytes were accepted")


@settings(max_examples=300, deadline=None)
@given(robot_id=st.integers(0, 0xFFFF), sequence=st.integers(0, 2**64 - 1),
       n_states=st.integers(0, 8), n_actions=st.integers(0, 8), flags=st.integers(0, 255),
       state=st.integers(0, 255), partner=st.integers(0, 0xFFFF),
       payload=st.binary(max_size=600))
def test_signed_datagrams_with_arbitrary_fields_never_crash_the_receiver(
        robot_id, sequence, n_states, n_actions, flags, state, partner, payload):
    rx = QTableReceiver(KEY, own_robot_id=0, expected_shape=None)
    msg = rx.accept(forge(KEY, robot_id, sequence, payload, n_states, n_actions, flags=flags,
                          state=state, partner=partner))
    assert rx.stats.accepted + rx.stats.dropped_total == 1
    if msg is not None:  # whatever gets through obeys every rule
        assert msg.q.shape == (n_states, n_actions)
        finite = msg.q[~np.isnan(msg.q)]
        assert np.all((finite >= -1.0) & (finite <= 255.0))


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_any_valid_table_round_trips(data):
    n_states = data.draw(st.integers(1, 10))
    n_actions = data.draw(st.integers(1, 44))
    values = data.draw(st.lists(
        st.one_of(st.floats(-1.0, 255.0), st.just(float("nan"))),
        min_size=n_states * n_actions, max_size=n_states * n_actions))
    q = np.array(values).reshape(n_states, n_actions)
    msg = decode_message(KEY, encode_message(KEY, 3, 7, q), (n_states, n_actions))
    assert np.array_equal(msg.q, q, equal_nan=True)


def test_struct_header_is_32_bytes_little_endian():
    datagram = encode_message(KEY, 0x0102, 0x030405, np.zeros((1, 1)), time_s=0.0)
    assert datagram[:4] == MAGIC and datagram[4] == 1
    assert struct.unpack_from("<H", datagram, 6)[0] == 0x0102
    assert struct.unpack_from("<Q", datagram, 8)[0] == 0x030405
    assert len(datagram) == 32 + 8 + 32


def test_two_robots_waiting_together_end_with_the_merged_table(pair):
    a, b = pair
    qa, qb = table(10), table(11)
    merged = np.fmax(qa, qb)  # fmax ignores NaN: an unvisited entry never wins
    for _ in range(20):  # a few control cycles of the wait
        a.share_with(qa, partner_id=2)
        b.share_with(qb, partner_id=1)
        if np.array_equal(qa, merged, equal_nan=True) and np.array_equal(qb, merged,
                                                                         equal_nan=True):
            break
        time.sleep(0.005)
    assert np.array_equal(qa, merged, equal_nan=True)
    assert np.array_equal(qb, merged, equal_nan=True)


def test_a_table_from_a_robot_waiting_with_someone_else_is_not_merged(pair):
    a, _ = pair
    qa = table(12)
    before = qa.copy()
    third = QTableLink(3, KEY, port=0, bind_address="127.0.0.1", destinations=[a.address])
    try:
        third.send(np.full(SHAPE, 255.0), waiting=True, partner_id=2)  # it waits with robot 2
        wait_for(a)
        assert a.receiver.merge_partner_into(qa, 3) == 0
        assert np.array_equal(qa, before, equal_nan=True)
    finally:
        third.close()


def test_each_received_table_is_merged_once(pair):
    a, b = pair
    b.send(np.full(SHAPE, 200.0), waiting=True, partner_id=1)
    wait_for(a)
    qa = np.full(SHAPE, np.nan)
    assert a.receiver.merge_partner_into(qa, 2) == SHAPE[0] * SHAPE[1]
    qa[:] = np.nan  # even if our table changed since, the same datagram is not applied again
    assert a.receiver.merge_partner_into(qa, 2) == 0


def test_a_link_built_from_the_config_broadcasts_on_the_configured_port(tmp_path):
    from kobot.controller.config import load_config

    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    path = tmp_path / "robot.toml"
    path.write_text(f'robot_id = 4\n[swarm]\nkey_hex = "{KEY.hex()}"\nudp_port = {port}\n'
                    f'broadcast_address = "127.255.255.255"\n')
    with QTableLink.from_config(load_config(path), SHAPE) as link:
        assert link.robot_id == 4 and link.address[1] == port
        assert link.destinations == [("127.255.255.255", port)]


def test_with_synchronised_clocks_an_old_datagram_is_refused_even_after_a_restart():
    now = [1_765_000_000.0]
    rx = QTableReceiver(KEY, own_robot_id=2, expected_shape=SHAPE, max_clock_skew_s=2.0,
                        wall_clock=lambda: now[0])
    recorded = encode_message(KEY, 1, 10, table(), time_s=now[0])
    assert rx.accept(recorded) is not None
    now[0] += 60.0
    restarted = QTableReceiver(KEY, own_robot_id=2, expected_shape=SHAPE, max_clock_skew_s=2.0,
                               wall_clock=lambda: now[0])
    assert restarted.accept(recorded) is None
    assert restarted.stats.dropped["stale"] == 1
    assert restarted.accept(encode_message(KEY, 1, 11, table(), time_s=now[0] - 0.5)) is not None
