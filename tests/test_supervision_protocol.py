"""A robot obeys its supervisor and nobody else: statuses, commands, acks, replays, forgeries."""

from __future__ import annotations

import json
import socket
import struct
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kobot.cli.supervisor import Supervisor
from kobot.controller import supervision as sv
from kobot.controller import supervision_wire as wire
from kobot.controller.behaviours.params import BehaviourParams
from kobot.controller.supervised_controller import changed_params

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))


class FakeRobot:
    """A robot's loop as the agent sees it: params, motors, saves, files."""

    def __init__(self, tmp: Path):
        self.params = BehaviourParams.for_robot()
        self.motor_stops = 0
        self.saves = 0
        self.files = {"log": tmp / "cycles.jsonl", "state": tmp / "state.json",
                      "config": tmp / "robot.toml"}
        self.files["log"].write_text("".join(json.dumps({"t_s": k / 10}) + "\n"
                                             for k in range(600)))
        self.files["state"].write_text('{"q": [[1.0]]}\n')
        self.files["config"].write_text('robot_id = 3\n[swarm]\nkey_hex = "00ff00ff"\n')

    def status_fields(self):
        return {"algo": "srla", "mode": "walking", "on_cue": False, "floor": 12.0,
                "w_max_s": self.params.w_max_s}

    def stop_motors(self):
        self.motor_stops += 1
        return True

    def save(self):
        self.saves += 1

    def set_params(self, values):
        self.params = changed_params(self.params, values)

    def file_path(self, name):
        return self.files.get(name)


@pytest.fixture
def swarm(tmp_path):
    sup = Supervisor(KEY, port=0, bind_address="127.0.0.1", supervisor_id=7)
    robot = FakeRobot(tmp_path)
    agent = sv.SupervisionAgent(3, KEY, robot, port=0, bind_address="127.0.0.1",
                                status_destinations=[sup._sock.getsockname()], broadcast=False,
                                start_running=False)
    yield sup, agent, robot
    sup.close()
    agent.close()


def _pump(sup, agent, op, args=None, **kw):
    """Send a command while the robot's loop polls (both in this thread)."""
    import threading

    done = threading.Event()

    def loop():
        while not done.is_set():
            agent.poll()
            done.wait(0.01)

    t = threading.Thread(target=loop)
    t.start()
    try:
        return sup.command([agent.robot_id], op, args, **kw)[agent.robot_id]
    finally:
        done.set()
        t.join()


def _discover(sup, agent):
    agent.send_status()
    sup.receive(0.2)
    assert 3 in sup.robots


def test_a_robot_is_discovered_by_its_status_and_starts_only_when_told(swarm):
    sup, agent, robot = swarm
    _discover(sup, agent)
    status = sup.robots[3].status
    assert status["run"] == "stopped" and status["mode"] == "stopped"
    assert status["algo"] == "srla" and status["session"] == agent.session
    ack = _pump(sup, agent, "start")
    assert ack.ok and agent.run_state == "running"
    ack = _pump(sup, agent, "stop")
    assert ack.ok and agent.run_state == "stopped"
    assert robot.motor_stops == 1 and robot.saves == 1


def test_pause_keeps_the_behaviour_and_resume_continues_it(swarm):
    sup, agent, robot = swarm
    _discover(sup, agent)
    _pump(sup, agent, "start")
    assert _pump(sup, agent, "pause").ok and agent.run_state == "paused"
    assert robot.motor_stops == 1 and robot.saves == 0
    assert _pump(sup, agent, "resume").ok and agent.run_state == "running"


def test_set_changes_parameters_all_or_none(swarm):
    sup, agent, robot = swarm
    _discover(sup, agent)
    assert _pump(sup, agent, "set", {"params": {"w_max_s": 45.0, "alpha": 0.2}}).ok
    assert robot.params.w_max_s == 45.0 and robot.params.alpha == 0.2
    ack = _pump(sup, agent, "set", {"params": {"w_max_s": 10.0, "alpha": 7.0}})
    assert not ack.ok and ack.error.startswith("bad_value")
    assert robot.params.w_max_s == 45.0 and robot.params.alpha == 0.2   # neither applied
    ack = _pump(sup, agent, "set", {"params": {"no_such_knob": 1}})
    assert not ack.ok and ack.error.startswith("unknown_param")
    ack = _pump(sup, agent, "set", {"params": {"action_lengths_m": [1.0]}})
    assert not ack.ok and "shape" in ack.error
    ack = _pump(sup, agent, "set", {"params": {"w_max_s": "fast"}})
    assert not ack.ok
    assert agent.stats.refused["unknown_param"] == 1 and agent.stats.refused["bad_value"] == 3


def test_a_lost_ack_is_answered_again_without_acting_twice(swarm):
    sup, agent, robot = swarm
    _discover(sup, agent)
    seq = 10 ** 15
    cmd = wire.encode(KEY, wire.KIND_COMMAND, 9, seq, {"robot": 3, "session": agent.session,
                                                   "op": "stop", "args": {}})
    first = agent.handle(cmd)
    again = agent.handle(cmd)
    assert first is not None and again == first
    assert robot.saves == 1 and agent.stats.duplicates_answered == 1


def test_forged_replayed_and_stale_commands_are_refused_and_counted(swarm):
    _sup, agent, robot = swarm
    body = {"robot": 3, "session": agent.session, "op": "start", "args": {}}
    forged = wire.encode(OTHER_KEY, wire.KIND_COMMAND, 9, 100, body)
    assert agent.handle(forged) is None and agent.stats.refused["bad_mac"] == 1
    old_session = wire.encode(KEY, wire.KIND_COMMAND, 9, 100, {**body, "session": agent.session ^ 1})
    assert agent.handle(old_session) is None and agent.stats.refused["wrong_session"] == 1
    newer = wire.encode(KEY, wire.KIND_COMMAND, 9, 200, body)
    older = wire.encode(KEY, wire.KIND_COMMAND, 9, 150, {**body, "op": "stop"})
    assert agent.handle(newer) is not None and agent.run_state == "running"
    assert agent.handle(older) is None and agent.stats.refused["replayed"] == 1
    assert agent.run_state == "running" and robot.saves == 0
    flipped = bytearray(newer)
    flipped[25] ^= 0x01
    assert agent.handle(bytes(flipped)) is None
    unknown = wire.encode(KEY, wire.KIND_COMMAND, 9, 300, {**body, "op": "self_destruct"})
    ack = wire.decode(KEY, agent.handle(unknown))
    assert not ack.body["ok"] and agent.stats.refused["unknown_op"] == 1


def test_collect_fetches_every_file_and_never_the_swarm_key(swarm):
    sup, agent, robot = swarm
    _discover(sup, agent)
    import threading

    done = threading.Event()

    def loop():
        while not done.is_set():
            agent.poll()
            done.wait(0.005)

    t = threading.Thread(target=loop)
    t.start()
    try:
        log = sup.fetch_file(3, "log")
        state = sup.fetch_file(3, "state")
        config = sup.fetch_file(3, "config")
    finally:
        done.set()
        t.join()
    assert log == robot.files["log"].read_bytes() and len(log) > 3 * sv.FETCH_CHUNK_BYTES
    assert state == robot.files["state"].read_bytes()
    assert b"00ff00ff" not in config and b"robot_id = 3" in config


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=600))
def test_no_bytes_ever_make_the_robot_act_or_raise(data):
    robot = _Counting()
    agent = _agent_without_socket(robot)
    assert agent.handle(data) is None
    assert robot.acted == 0


@settings(max_examples=300, deadline=None)
@given(st.recursive(st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False)
                    | st.text(max_size=8),
                    lambda kids: st.lists(kids, max_size=4)
                    | st.dictionaries(st.text(max_size=8), kids, max_size=4), max_leaves=20))
def test_a_signed_but_malformed_body_is_refused_not_crashed_on(body):
    robot = _Counting()
    agent = _agent_without_socket(robot)
    try:
        data = wire.encode(KEY, wire.KIND_COMMAND, 1, 5, {"robot": 3, "session": 1, "op": body,
                                                      "args": body})
    except ValueError:
        return
    agent.handle(data)   # never raises
    assert robot.acted == 0 or isinstance(body, str) and body in wire.OPS


def test_a_datagram_shorter_than_its_length_field_is_truncated():
    data = wire.encode(KEY, wire.KIND_STATUS, 1, 1, {"a": 1})
    with pytest.raises(wire.Refused) as r:
        wire.decode(KEY, data[:-1])
    assert r.value.reason in ("truncated", "malformed")
    bad = bytearray(data)
    struct.pack_into("<H", bad, 16, 60000)
    with pytest.raises(wire.Refused):
        wire.decode(KEY, bytes(bad))


class _Counting:
    def __init__(self):
        self.acted = 0
        self.params = BehaviourParams.for_robot()

    def status_fields(self):
        return {}

    def stop_motors(self):
        self.acted += 1
        return True

    def save(self):
        self.acted += 1

    def set_params(self, values):
        self.params = changed_params(self.params, values)
        self.acted += 1

    def file_path(self, name):
        return None


def _agent_without_socket(robot):
    agent = sv.SupervisionAgent.__new__(sv.SupervisionAgent)
    agent.robot_id, agent._key, agent.robot = 3, KEY, robot
    agent.run_state, agent.session = "stopped", 1
    agent.stats = sv.SupervisionStats()
    agent._sequence, agent._on_event = 0, (lambda m: None)
    from collections import OrderedDict

    agent._last = OrderedDict()
    agent._forgotten_max_sequence = -1
    return agent


@pytest.mark.parametrize("config", [
    'robot_id = 3\n[swarm]\nkey_hex = "{k}"\n',
    'robot_id = 3\nswarm = {{ key_hex = "{k}" }}\n',
    'robot_id = 3\nswarm.key_hex = "{k}"\n',
    'robot_id = 3\n[swarm]\n"key_hex" = "{k}"\n',
    'robot_id = 3\n[swarm]\nkey_hex = """{K}"""\n',
])
def test_the_config_sent_to_collect_never_holds_the_key_in_any_toml_spelling(config):
    key = "3f1c9a27d84e6b05c2f7a91e3d48b6c0e5a2f7d19b3c8e4a6f0d2b7c9e1a5f38"
    text = config.format(k=key, K=key.upper())
    out = sv.redacted_config(text)
    assert key not in out.lower() and "robot_id = 3" in out


def test_a_config_whose_key_cannot_be_redacted_is_not_sent(tmp_path):
    with pytest.raises(ValueError):
        sv.redacted_config("robot_id = 3\n[swarm\nkey_hex = 'abc'\n")   # does not parse


def test_a_command_from_a_forgotten_supervisor_cannot_be_replayed():
    robot = _Counting()
    agent = _agent_without_socket(robot)
    agent._forgotten_max_sequence = -1
    body = {"robot": 3, "session": 1, "op": "stop", "args": {}}
    captured = wire.encode(KEY, wire.KIND_COMMAND, 100, 1000, body)
    assert agent.handle(captured) is not None and robot.acted == 2      # stop: motors + save
    for sid in range(200, 200 + sv.MAX_SUPERVISORS):                    # 16 other supervisors
        agent.handle(wire.encode(KEY, wire.KIND_COMMAND, sid, 2000 + sid, {**body, "op": "start"}))
    assert agent.handle(captured) is None and robot.acted == 2
    assert agent.stats.refused["replayed"] == 1


def test_a_signed_set_with_an_absurd_number_is_refused_not_fatal():
    robot = _Counting()
    agent = _agent_without_socket(robot)
    agent._forgotten_max_sequence = -1
    data = wire.encode(KEY, wire.KIND_COMMAND, 1, 7, {"robot": 3, "session": 1, "op": "set",
                                                  "args": {"params": {"w_max_s": 10 ** 400}}})
    ack = wire.decode(KEY, agent.handle(data))
    assert not ack.body["ok"] and ack.body["error"].startswith("bad_value")


# ------------------------------------------------------------------ flood: cheap checks first
def _forged_header(sender: int, n_body: int = 60) -> bytes:
    """A datagram that passes every check but the MAC (what a keyless attacker can send)."""
    import os

    head = struct.pack("<4sBBHQH", wire.MAGIC, wire.VERSION, wire.KIND_COMMAND, sender, 2 ** 40,
                       n_body)
    return head + os.urandom(n_body) + os.urandom(wire.MAC_BYTES)


def test_forged_headers_from_rotating_ports_cost_few_macs_and_the_supervisors_stop_gets_in(swarm):
    """One attacker address rotating over 512 source ports is one source: after its burst
    every forged header is dropped before the MAC, and a known supervisor's stop arriving in
    the middle of the flood is acted on in the same poll."""
    sup, agent, _robot = swarm
    _discover(sup, agent)
    assert _pump(sup, agent, "start").ok                      # the supervisor is now known
    attackers = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(512)]
    try:
        for s in attackers:
            s.bind(("127.0.0.2", 0))
        target = agent.address
        t_start = time.monotonic()
        for k in range(3000):
            attackers[k % 512].sendto(_forged_header(k % 65536), target)
            if k == 1500:
                seq = sup._next_sequence()
                sup._sock.sendto(wire.encode(KEY, wire.KIND_COMMAND, sup.supervisor_id, seq,
                                           {"robot": 3, "session": agent.session, "op": "stop",
                                            "args": {}}), target)
        macs_before = agent.stats.refused["bad_mac"]
        read_before = agent.stats.received
        queued = 3001
        # The control loop (a poll, then its sleep) until the stop is acted on or every
        # queued datagram has been read. How many cycles that takes is the machine's speed
        # (each poll drains for POLL_BUDGET_S of wall time; `kobot bench flood` measures it),
        # not the robot's behaviour: a stop refused for want of MAC budget is never acted on
        # however long the loop runs. Each poll reads >= 16 datagrams, so the cap is reached
        # only after the whole queue was read.
        for cycle in range(1, queued // 16 + 2):
            agent.poll()
            if agent.run_state == "stopped":
                break
            agent.wait(0.1)
            if agent.run_state == "stopped" or agent.stats.received - read_before >= queued:
                break
    finally:
        for s in attackers:
            s.close()
    # before: 32 datagrams read per cycle, every one MAC-checked: the stop was still queued
    assert agent.run_state == "stopped", f"not stopped after {cycle} cycles"
    refused = agent.stats.refused
    macs = refused["bad_mac"] - macs_before
    # forged headers of unknown IDs get the newcomers' share of each poll's MAC budget; the
    # one naming the known supervisor's ID (1 in 65536 here) uses its budget
    assert macs <= sv.MACS_PER_POLL_NEWCOMERS * cycle + 1, (macs, cycle)
    read = agent.stats.received - read_before
    assert read > 1500         # the stop came after 1500 forgeries
    # every other forgery read was dropped before any MAC
    assert refused.get("rate_limited", 0) + refused.get("over_budget", 0) >= read - macs - 1
    # the 512 ports are one source: past its burst, the address earns only its rate
    passed_limiter = read - 1 - refused.get("rate_limited", 0)
    allowance = sv.RATE_BURST + sv.RATE_PER_SOURCE_PER_S * (time.monotonic() - t_start)
    assert passed_limiter <= allowance, (passed_limiter, allowance)


def test_statuses_of_other_robots_on_a_shared_port_are_not_mac_checked():
    robot = _Counting()
    agent = _agent_without_socket(robot)
    other = wire.encode(OTHER_KEY, wire.KIND_STATUS, 9, 1, {"robot": 9})
    assert agent.receive(other, ("127.0.0.1", 5)) is None
    assert agent.stats.refused_total == 0          # neither refused nor MAC'd: not for us
    assert wire.precheck(other) == "not_command" and wire.precheck(b"KSV") == "truncated"


def test_a_signed_set_beyond_what_the_tracks_can_do_is_refused_by_the_robot():
    """The robot checks the Kobot-T's own limits (protocol/robot.toml) whoever signed the set."""
    from kobot.controller.behaviours import params as bp

    robot = _Counting()
    agent = _agent_without_socket(robot)
    for seq, (name, value) in enumerate((("u_max_m_s", 0.5), ("omega_max_rad_s", 1e9),
                                         ("kp_heading_per_s", 1e6), ("alpha", 1e-320)), 10):
        data = wire.encode(KEY, wire.KIND_COMMAND, 1, seq, {"robot": 3, "session": 1, "op": "set",
                                                        "args": {"params": {name: value}}})
        ack = wire.decode(KEY, agent.handle(data))
        assert not ack.body["ok"] and name in ack.body["error"], ack.body
    assert bp.ROBOT_BOUNDS["omega_max_rad_s"][1] == pytest.approx(2 * 0.12 / 0.099)
    # the simulators' profiles keep their own stand-ins (no turn-rate limit: 1e6)
    assert BehaviourParams(omega_max_rad_s=1e6).omega_max_rad_s == 1e6


def test_a_laptop_whose_clock_is_behind_still_stops_a_robot_that_forgot_other_supervisors(swarm):
    """Sequence numbers start at the laptop's clock. After 16 other `kobot swarm` runs (a
    random supervisor ID each) the robot keeps only the highest sequence it forgot; a second
    laptop 5 min behind (a lab Wi-Fi without NTP) was refused as a replay, its `stop`
    included. The robot's signed status says that floor; the supervisor starts above it."""
    sup, agent, _robot = swarm
    now_us = time.time_ns() // 1000
    for sid in range(100, 100 + sv.MAX_SUPERVISORS + 1):      # laptop A's runs
        ack = agent.handle(wire.encode(KEY, wire.KIND_COMMAND, sid, now_us + sid,
                                     {"robot": 3, "session": agent.session, "op": "ping",
                                      "args": {}}))
        assert wire.decode(KEY, ack).body["ok"]
    sup._sequence = now_us - 300 * 10**6                     # laptop B, 5 min behind
    _discover(sup, agent)
    ack = _pump(sup, agent, "stop", timeout_s=2.0)
    assert ack is not None and ack.ok, agent.stats.refused
    assert agent.run_state == "stopped"
    # a replay below the floor is still refused
    old = wire.encode(KEY, wire.KIND_COMMAND, 300, now_us, {"robot": 3, "session": agent.session,
                                                        "op": "start", "args": {}})
    assert agent.handle(old) is None and agent.run_state == "stopped"
