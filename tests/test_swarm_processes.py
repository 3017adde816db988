"""A swarm run from a laptop, for real: robot processes against an emulator, a supervisor.

Three `kobot run --serial socket://...` processes drive three robots that `kobot emulate --serve
tcp --realtime` serves; the emulator also sends its ground truth (poses, track speeds) signed with
the swarm key. The supervisor (kobot.cli.supervisor, as `kobot swarm` uses it) discovers the
robots, starts them, changes a parameter mid-run, stops them and collects their logs; a forged
command is refused and counted.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from kobot.cli.supervisor import Supervisor
from kobot.controller import supervision_wire as wire

ROOT = Path(__file__).resolve().parents[1]
KOBOT = [sys.executable, "-m", "kobot.cli.main"]
N_ROBOTS = 3


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        return s.getsockname()[1]


def _spawn(args, **kw):
    return subprocess.Popen(KOBOT + args, cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def _until(predicate, timeout_s, what, sup=None):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if sup is not None:
            sup.receive(0.1)
        value = predicate()
        if value:
            return value
        if sup is None:
            time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


@pytest.fixture
def swarm(tmp_path):
    key_hex = os.urandom(32).hex()
    sup_port = _free_udp_port()
    (tmp_path / "swarm.toml").write_text(f'[swarm]\nkey_hex = "{key_hex}"\n'
                                         f"supervision_port = {sup_port}\n")
    procs = []
    emu = _spawn(["emulate", "--robots", str(N_ROBOTS), "--serve", "tcp", "--realtime",
                  "--seed", "4", "--supervision-config", str(tmp_path / "swarm.toml"),
                  "--supervision-address", f"127.0.0.1:{sup_port}"])
    procs.append(emu)
    try:
        urls = []
        for _ in range(N_ROBOTS):
            line = emu.stdout.readline()
            assert line.startswith("robot"), line + emu.stderr.read()
            urls.append("socket://" + line.rsplit(" ", 1)[1].strip())
        robots = {}
        for i, url in enumerate(urls):
            rid = i + 1          # the emulator's robots carry RnB IDs 1..N, in this order
            cfg = tmp_path / f"robot{rid}.toml"
            cfg.write_text(f"robot_id = {rid}\n[swarm]\nkey_hex = \"{key_hex}\"\n"
                           f"udp_port = {_free_udp_port()}\nbroadcast_address = \"127.0.0.1\"\n"
                           f"supervision_port = {sup_port}\n")
            log = tmp_path / f"robot{rid}.jsonl"
            p = _spawn(["run", "--algo", "beeclust", "--config", str(cfg), "--serial", url,
                        "--wait-for-start", "--supervision-bind-port", "0", "--log", str(log)])
            procs.append(p)
            robots[rid] = (p, log, cfg)
        sup = Supervisor(bytes.fromhex(key_hex), port=sup_port)
        yield sup, robots, key_hex
        sup.close()
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(15)
            except subprocess.TimeoutExpired:
                p.kill()


def _moved_m(a, b) -> float:
    return max(abs(a[k][0] - b[k][0]) + abs(a[k][1] - b[k][1]) for k in a)


def test_a_supervisor_starts_changes_stops_and_collects_a_swarm(swarm, tmp_path):
    sup, robots, key_hex = swarm
    _until(lambda: len(sup.robots) == N_ROBOTS and sup.world is not None, 60,
           "every robot's status and the emulator's world", sup)
    assert sorted(sup.robots) == [1, 2, 3]
    assert all(v.status["run"] == "stopped" for v in sup.robots.values())
    held = dict(sup.world["poses"])
    sup.receive(1.5)
    assert _moved_m(held, sup.world["poses"]) < 1e-3, "robots waiting for start must hold still"

    t0 = time.monotonic()
    acks = sup.command(sorted(sup.robots), "start")
    start_s = time.monotonic() - t0
    assert all(a is not None and a.ok for a in acks.values()), acks
    before = dict(sup.world["poses"])
    _until(lambda: _moved_m(before, sup.world["poses"]) > 0.05, 20, "the robots to drive", sup)
    _until(lambda: all(v.status.get("run") == "running" and v.status.get("cycles", 0) > 5
                       for v in sup.robots.values()), 20, "running statuses", sup)

    acks = sup.command(sorted(sup.robots), "set", {"params": {"w_max_s": 60.0}})
    assert all(a.ok for a in acks.values()), acks
    bad = sup.command([1], "set", {"params": {"w_max_s": -5.0}})[1]
    assert not bad.ok and "bad_value" in bad.error

    forged = wire.encode(os.urandom(32), wire.KIND_COMMAND, 99, 2 ** 60,
                       {"robot": 2, "session": sup.robots[2].status["session"], "op": "stop",
                        "args": {}})
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(forged, sup.robots[2].address)
    _until(lambda: sup.robots[2].status.get("refused", {}).get("bad_mac", 0) >= 1, 10,
           "robot 2 to report the forged command", sup)
    assert sup.robots[2].status["run"] == "running"

    acks = sup.command(sorted(sup.robots), "stop")
    assert all(a.ok and a.body["run"] == "stopped" for a in acks.values()), acks
    sup.receive(0.8)
    _until(lambda: all(abs(v) < 1e-3 for lr in sup.world["track_speeds_m_s"].values()
                       for v in lr), 5, "every track to stop in the emulator", sup)
    still = dict(sup.world["poses"])
    sup.receive(1.5)
    assert _moved_m(still, sup.world["poses"]) < 5e-3, "stopped robots must not move"

    for rid, (_p, log, cfg) in robots.items():
        lines = [json.loads(x) for x in log.read_text().splitlines()]
        assert any(x.get("event") == "set" and x["params"] == {"w_max_s": 60.0} for x in lines)
        got = sup.fetch_file(rid, "log")
        assert got == log.read_bytes()
        config = sup.fetch_file(rid, "config").decode()
        assert key_hex not in config and f"robot_id = {rid}" in config
    print(f"\nstart acknowledged by {N_ROBOTS} robots in {start_s * 1000:.0f} ms; "
          f"status {sup.robots[1].status and len(wire.encode(bytes(32), 1, 1, 1, sup.robots[1].status))} "
          "bytes per datagram at 1 Hz")


def test_the_supervision_benchmark_hears_and_commands_every_robot():
    out = subprocess.run(KOBOT + ["bench", "supervision", "--robots", "5", "--rounds", "2",
                                  "--json"], cwd=ROOT, capture_output=True, text=True, timeout=120,
                         check=False)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["heard"] == 5 and result["unacknowledged"] == 0


def test_the_status_reads_the_battery_from_the_robots_ina219():
    from kobot.cli.run_robot import _battery_monitor
    from kobot.emulator.swarm import EmulatedSwarm, emulator_world_config
    from kobot.protocol.transport import SMBusTransport

    swarm = EmulatedSwarm(1, emulator_world_config(), seed=1)
    monitor = _battery_monitor(SMBusTransport(swarm.robots[0].bus))
    assert monitor is not None and 3.0 < monitor.read().bus_voltage_v < 4.3   # one LiPo cell

    class NoChip:                     # a link on which no INA219 answers (a board-only bridge)
        def write_read(self, address, data, read_len):
            raise OSError(5, f"no reply from 0x{address:02X}")

        def write(self, address, data):
            raise OSError(5, f"no reply from 0x{address:02X}")

    assert _battery_monitor(NoChip()) is None
    # over a serial bridge the INA219 is reached as the boards are (kobot emulate's bridge; the
    # browser test sees its 3.90 V on the dashboard)
    from kobot.cli.run_robot import _TransportBus

    bridged = _battery_monitor(type("Bridge", (), {
        "write_read": lambda self, a, d, n: SMBusTransport(swarm.robots[0].bus).write_read(a, d, n),
        "write": lambda self, a, d: SMBusTransport(swarm.robots[0].bus).write(a, d)})())
    assert bridged is not None and isinstance(bridged.bus, _TransportBus)
    assert bridged.read().bus_voltage_v == pytest.approx(monitor.read().bus_voltage_v)
