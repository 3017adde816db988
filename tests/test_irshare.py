"""The robot's Q-table exchange over the RnB board's IR link (controller/irshare.py), against a
stand-in for two boards and the air between them that keeps the registers' documented rules
(docs/design/ir-link.md, section 6): an outbox of 2 frames, ir_tx_busy while one waits or is on
air, one frame on air at a time for its exact airtime, a CRC check on the receiving board (bit
errors from a seeded rate, counted in err_ir_crc), an inbox of 4 frames consumed by tag."""

from collections import deque

import numpy as np
import pytest

from kobot.controller import irlink
from kobot.controller.behaviours.qtable import merge_q
from kobot.controller.irshare import IrTableLink, check_sharing
from kobot.protocol.crc import crc16_block
from kobot.protocol.generated import rnb_map

KEY = bytes(range(32))
SHAPE = (7, 6)
CYCLE_S = 0.1


class Board:
    def __init__(self, air, robot_id):
        self.air, self.robot_id = air, robot_id
        self.outbox, self.inbox = deque(), deque()
        self.tag = 0
        self.err_ir_crc = self.err_ir_dropped = 0
        air.boards.append(self)

    def ir_send(self, msg_type, seq, payload, mac):
        if len(self.outbox) >= 2:
            self.err_ir_dropped += 1
        else:
            self.outbox.append((msg_type, seq, bytes(payload), bytes(mac)))

    def read_telemetry(self):
        busy = bool(self.outbox) or self.air.on_air_from is self
        return rnb_map.Telemetry(status=int(rnb_map.Status.IR_TX_BUSY) if busy else 0)

    def read_diagnostics(self):
        return rnb_map.Diagnostics(err_ir_crc=min(self.err_ir_crc, 0xFFFF))  # u16, saturating as on the board

    def read_ir_inbox(self):
        if not self.inbox:
            return rnb_map.IrInbox()
        tag, sender, t, s, p, mac = self.inbox[0]
        return rnb_map.IrInbox(ir_rx_tag=tag, ir_rx_sender=sender, ir_rx_type=t, ir_rx_seq=s,
                               ir_rx_len=len(p), ir_rx_sector=0,
                               ir_rx_payload=tuple(p.ljust(48, b"\0")), ir_rx_mac=tuple(mac))

    def ir_consume(self, tag):
        if self.inbox and self.inbox[0][0] == tag:
            self.inbox.popleft()

    def hear(self, data: bytes):
        if crc16_block(data[:-2]).to_bytes(2, "big") != data[-2:]:
            self.err_ir_crc += 1
            return
        if len(self.inbox) >= 4:
            self.err_ir_dropped += 1
            return
        self.tag = self.tag % 255 + 1
        sender, t, s, n = data[:4]
        self.inbox.append((self.tag, sender, t, s, data[4:4 + n], data[4 + n:8 + n]))


class Air:
    """One frame on air at a time, each for its exact airtime plus the listen-before-talk idle."""

    def __init__(self, ber=0.0, seed=0, in_sight=lambda t: True):
        self.boards, self.t = [], 0.0
        self.ber, self.rng, self.in_sight = ber, np.random.default_rng(seed), in_sight
        self.on_air_from, self.on_air, self.ends_at = None, None, 0.0
        self.turn = 0

    def advance(self, dt):
        end = self.t + dt
        while True:
            if self.on_air is None:
                ready = [b for b in self.boards if b.outbox]
                if not ready:
                    break
                b = ready[self.turn % len(ready)]
                self.turn += 1
                t, s, p, mac = b.outbox.popleft()
                self.on_air_from = b
                self.on_air = irlink.inbox_frame_bytes(b.robot_id, t, s, p, mac)
                p_ = irlink.RNB_IR_LINK
                self.ends_at = max(self.t, self.ends_at) + p_.lbt_idle_t * p_.t_s + \
                    irlink.frame_airtime_s(len(p), frame=self.on_air)
            if self.ends_at > end:
                break
            self.t = self.ends_at
            bits = np.unpackbits(np.frombuffer(self.on_air, np.uint8))
            bits ^= (self.rng.random(bits.size) < self.ber).astype(np.uint8)
            heard = np.packbits(bits).tobytes()
            for b in self.boards:
                if b is not self.on_air_from and self.in_sight(self.t):
                    b.hear(heard)
            self.on_air_from, self.on_air = None, None
        self.t = end


def table(seed, frac=0.6):
    rng = np.random.default_rng(seed)
    q = rng.uniform(0, 200, SHAPE)
    q[rng.random(SHAPE) >= frac] = np.nan
    return q


def run_wait(air, qa, qb, wait_s, *, partner_of_b=0, key_b=KEY):
    """Robots 0 and 1 wait with each other for wait_s (robot 1 waits with partner_of_b), then
    stop; returns the two links and the time each exchange completed (None: never)."""
    a = IrTableLink(Board(air, 0), 0, KEY, SHAPE)
    b = IrTableLink(Board(air, 1), 1, key_b, SHAPE)
    done = [None, None]
    t = 0.0
    while t < wait_s:
        a.share_with(qa, 1)
        b.share_with(qb, partner_of_b)
        air.advance(CYCLE_S)
        t += CYCLE_S
        for k, link in enumerate((a, b)):
            if done[k] is None and link.stats.ir_exchanges_completed:
                done[k] = t
    a.poll()
    b.poll()
    a.close()
    b.close()
    return a, b, done


def test_two_waiting_robots_swap_their_tables_over_ir_in_about_the_links_time():
    qa, qb = table(1), table(2)
    a0, b0 = qa.copy(), qb.copy()
    a, b, done = run_wait(Air(), qa, qb, wait_s=8.2)   # the shortest BEECLUST wait on the cue
    for mine, theirs, got in ((a0, b0, qa), (b0, a0, qb)):
        expected = mine.copy()
        merge_q(expected, irlink.decode_q_table(irlink.encode_q_table(theirs)))
        np.testing.assert_array_equal(got, expected)
    one_way = irlink.transfer_time_s(len(irlink.encode_q_table(a0)) + 2)
    assert one_way < done[0] < 4 * one_way + 1.0
    for link in (a, b):
        s = link.stats
        assert (s.ir_tables_sent, s.ir_tables_received, s.ir_frames_failed) == (1, 1, 0)
        assert (s.ir_exchanges_completed, s.ir_exchanges_dropped) == (1, 0)


def test_bit_errors_cost_frames_that_are_counted_and_resent():
    qa, qb = table(3), table(4)
    a, b, done = run_wait(Air(ber=2e-3, seed=5), qa, qb, wait_s=30.0)
    assert done[0] is not None and done[1] is not None
    failed = a.stats.ir_frames_failed + b.stats.ir_frames_failed
    assert failed == a.rnb.err_ir_crc + b.rnb.err_ir_crc > 0


def test_an_exchange_that_does_not_finish_within_the_wait_is_dropped_and_counted():
    qa, qb = table(6, frac=1.0), table(7, frac=1.0)
    air = Air(in_sight=lambda t: t < 0.7)      # a third robot steps between them
    a0 = qa.copy()
    a, b, done = run_wait(air, qa, qb, wait_s=3.0)
    assert done == [None, None]
    assert a.stats.ir_exchanges_dropped + b.stats.ir_exchanges_dropped >= 1
    assert a.stats.ir_exchanges_completed == b.stats.ir_exchanges_completed == 0
    if a.stats.ir_tables_received == 0:
        np.testing.assert_array_equal(qa, a0)


def test_a_table_from_another_swarm_or_a_robot_waiting_with_someone_else_is_not_merged():
    qa, qb = table(8), table(9)
    a0 = qa.copy()
    a, _, _ = run_wait(Air(), qa, qb, wait_s=5.0, key_b=bytes(range(1, 33)))
    np.testing.assert_array_equal(qa, a0)
    assert a.stats.ir_tables_received == 0 and a.stats.ir_frames_failed > 0   # bad MAC
    qa = a0.copy()
    a, _, _ = run_wait(Air(), qa, qb, wait_s=5.0, partner_of_b=3)
    np.testing.assert_array_equal(qa, a0)
    assert a.stats.ir_tables_received == 0 and a.stats.ir_tables_sent == 0
    assert a.stats.ir_exchanges_unanswered == 1 and a.stats.ir_exchanges_dropped == 0


def test_sharing_names_are_checked():
    assert check_sharing("ir") == "ir"
    with pytest.raises(ValueError, match="sharing must be one of wifi, ir"):
        check_sharing("bluetooth")


def test_the_config_chooses_the_sharing_and_refuses_anything_else_naming_the_key():
    from kobot.controller.config import ConfigError, parse_config

    base = {"robot_id": 3, "swarm": {"key_hex": KEY.hex()}}
    assert parse_config(base).sharing == "wifi"
    assert parse_config({**base, "swarm": {**base["swarm"], "sharing": "ir"}}).sharing == "ir"
    with pytest.raises(ConfigError, match=r"key 'swarm.sharing' is 'radio'; use one of 'wifi', 'ir'"):
        parse_config({**base, "swarm": {**base["swarm"], "sharing": "radio"}})


def test_kobot_run_refuses_an_unknown_sharing_with_exit_2(capsys):
    from kobot.cli import main as cli

    with pytest.raises(SystemExit) as exc:
        cli.main(["run", "--emulate", "--algo", "srla", "--sharing", "radio"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "--sharing" in err[-1] and "Traceback" not in "".join(err)


def test_an_emulated_ir_run_reports_the_links_counters_per_robot(capsys):
    import json

    from kobot.cli import main as cli

    rc = cli.main(["run", "--emulate", "--robots", "2", "--algo", "srla", "--duration", "20",
                   "--seed", "1", "--sharing", "ir", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for r in out["per_robot"]:
        assert {"ir_tables_sent", "ir_tables_received", "ir_frames_failed"} <= set(r)


def test_an_emulated_run_takes_the_sharing_from_the_config_as_a_robot_does(tmp_path, capsys):
    """`kobot run --emulate --config F` with swarm.sharing = "ir" in F and no --sharing shares
    over IR (it once ran Wi-Fi silently: the config's choice was ignored under --emulate)."""
    import json

    from kobot.cli import main as cli

    cfg = tmp_path / "robot.toml"
    cfg.write_text(f'robot_id = 1\n[swarm]\nkey_hex = "{KEY.hex()}"\nsharing = "ir"\n')
    rc = cli.main(["run", "--emulate", "--robots", "2", "--algo", "srla", "--duration", "20",
                   "--seed", "1", "--config", str(cfg), "--state-dir", str(tmp_path / "state"),
                   "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for r in out["per_robot"]:
        assert {"ir_tables_sent", "ir_tables_received", "ir_frames_failed"} <= set(r)


def _datagrams_sent(monkeypatch):
    """Every datagram any socket of this process sends from now on: (family, destination)."""
    import socket

    sent = []
    plain_sendto, plain_send = socket.socket.sendto, socket.socket.send

    def sendto(self, data, *args):
        if self.type == socket.SOCK_DGRAM:
            sent.append((self.family, args[-1]))
        return plain_sendto(self, data, *args)

    def send(self, data, *args):
        if self.type == socket.SOCK_DGRAM:
            sent.append((self.family, self.getpeername()))
        return plain_send(self, data, *args)

    monkeypatch.setattr(socket.socket, "sendto", sendto)
    monkeypatch.setattr(socket.socket, "send", send)
    return sent


def test_two_emulated_robots_that_meet_on_the_cue_swap_tables_over_their_rnb_boards(tmp_path,
                                                                                     monkeypatch):
    """The full stack (issue 26): controllers, the generated client, the RnB firmware cores with
    their IR framing, and the emulator's link between the boards, in virtual time."""
    import json

    from kobot.emulator.emulated_run import run_emulated

    datagrams = _datagrams_sent(monkeypatch)
    result = run_emulated("srla", 2, duration_s=300.0, seed=0, log_dir=tmp_path, sharing="ir")
    assert datagrams == []                          # no table (nor anything else) went over UDP
    by_id = {r["robot_id"]: r for r in result.robot_stats}
    assert set(by_id) == {1, 2}
    for r in by_id.values():
        assert r["ir_tables_received"] >= 1 and r["ir_tables_sent"] >= 1
        assert r["ir_exchanges_completed"] >= 1
    # the cycle logs: a table merged while waiting with the other robot, no sooner after the
    # pair's wait began (the earlier robot's first cycle of it) than one frame's airtime
    starts, merges = {1: [], 2: []}, []
    for robot_id, other in ((1, 2), (2, 1)):
        was = False
        for line in (tmp_path / f"robot-{robot_id}.jsonl").read_text().splitlines():
            d = json.loads(line)
            if not d.get("ok"):
                continue   # the log's header line, or a failed cycle
            with_other = d["waiting"] and d["partner"] == other
            if with_other and not was:
                starts[robot_id].append(d["t_s"])
            if with_other and d["merged_entries"] > 0:
                merges.append((robot_id, other, d["t_s"]))
            was = with_other
    assert merges
    shortest = irlink.frame_airtime_s(0, frame=bytes(irlink.RNB_IR_LINK.frame_overhead_bytes))
    for robot_id, other, t in merges:
        began = max(s for s in starts[robot_id] if s <= t)
        theirs = [s for s in starts[other] if s <= t]
        began = min([began] + theirs[-1:])
        assert t - began >= shortest


def test_the_same_swarm_over_wifi_sends_its_tables_as_datagrams(tmp_path, monkeypatch):
    """The check above can fail: over Wi-Fi the same run's tables leave as UDP datagrams."""
    from kobot.emulator.emulated_run import run_emulated

    datagrams = _datagrams_sent(monkeypatch)
    result = run_emulated("srla", 2, duration_s=300.0, seed=0, log_dir=tmp_path, sharing="wifi")
    assert datagrams
    assert sum(r["udp"]["accepted"] for r in result.robot_stats) >= 1   # and were taken in


def test_the_boards_broken_frame_counters_are_counted_whole_past_one_byte_and_stop_at_their_top():
    """err_ir_crc and err_ir_collision are u16 on the board and saturate: 300 broken frames
    between two looks are 300 (not 300 mod 256), and a counter at 0xFFFF adds nothing more."""

    class Board:
        crc = collision = 0

        def read_diagnostics(self):
            return rnb_map.Diagnostics(err_ir_crc=self.crc, err_ir_collision=self.collision)

    board = Board()
    link = IrTableLink(board, 1, KEY, (7, 6))
    link.close()                               # the baseline
    board.crc, board.collision = 300, 0xFFFF
    link.close()
    assert link.stats.ir_frames_failed == 300 + 0xFFFF
    link.close()                               # nothing new; the saturated counter stays
    assert link.stats.ir_frames_failed == 300 + 0xFFFF
