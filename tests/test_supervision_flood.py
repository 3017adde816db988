"""Red team: a keyless junk flood on the supervision port never keeps `stop` from the robot.

One `kobot run` process drives a robot that `kobot emulate --serve tcp --realtime` serves; a
flood process (tests/flood.py) sends random junk at the robot's supervision port at 1 000, 10 000
and 30 000 datagrams/s from 64 source ports (loopback, a few seconds each). Through each flood
the supervisor (as `kobot swarm` uses it) starts the robot, changes a parameter and stops it:
every command must be acknowledged (within the supervisor's own give-up times, 3 s, 10 s for
``stop``) and applied exactly once, none of the supervisor's datagrams may be refused by the
flood's defences (the robot's own refusal counts by reason: junk is refused by the cheap checks
alone, so a ``rate_limited``, ``over_budget`` or ``bad_mac`` count would be a command of ours
dropped), and the control loop must keep its period. The acks' latencies are printed, not
bounded: a loaded 2-core machine delays a process, not a robot (`kobot bench flood` measures
them).

The period is read from the robot's own cycle log (``t_s`` of each cycle) and judged by the
median interval between cycles over the ~3 s the robot runs under flood: a loaded 2-core machine
delays a few cycles (the loop then skips slots), which moves the mean but not the median, while
a loop that spends its cycles draining junk moves the median. Bound: within 10 % of 0.1 s, in
one of at most two 3 s windows (the second only when the first missed: a loaded machine's bad
moment is not the loop's fault, a loop slowed by the flood misses both).
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest

from kobot.cli.supervisor import Supervisor

ROOT = Path(__file__).resolve().parents[1]
KOBOT = [sys.executable, "-m", "kobot.cli.main"]
FLOOD = [sys.executable, str(ROOT / "tests" / "flood.py")]
PERIOD_S = 0.1


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _spawn(args, **kw):
    return subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kw)


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("flood")
    key_hex = os.urandom(32).hex()
    sup_port = _free_udp_port()
    procs = []
    emu = _spawn(KOBOT + ["emulate", "--robots", "1", "--serve", "tcp", "--realtime",
                          "--seed", "5"])
    procs.append(emu)
    try:
        line = emu.stdout.readline()
        assert line.startswith("robot"), line + emu.stderr.read()
        url = "socket://" + line.rsplit(" ", 1)[1].strip()
        cfg = tmp / "robot1.toml"
        cfg.write_text(f"robot_id = 1\n[swarm]\nkey_hex = \"{key_hex}\"\n"
                       f"udp_port = {_free_udp_port()}\nbroadcast_address = \"127.0.0.1\"\n"
                       f"supervision_port = {sup_port}\n")
        log = tmp / "cycles.jsonl"
        ctl = _spawn(KOBOT + ["run", "--algo", "beeclust", "--config", str(cfg), "--serial", url,
                              "--wait-for-start", "--supervision-bind-port", "0",
                              "--log", str(log)])
        procs.append(ctl)
        sup = Supervisor(bytes.fromhex(key_hex), port=sup_port, bind_address="127.0.0.1")
        deadline = time.monotonic() + 60
        while 1 not in sup.robots:
            assert ctl.poll() is None, ctl.communicate()
            assert time.monotonic() < deadline, "the robot's status never arrived"
            sup.receive(0.2)
        yield sup, ctl, log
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


def _cycle_times(log: Path) -> list[float]:
    out = []
    for line in log.read_text().splitlines():
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        if "t_s" in rec and "event" not in rec:
            out.append(float(rec["t_s"]))
    return out


@pytest.mark.parametrize("rate_pps", [1_000, 10_000, 30_000])
def test_stop_start_and_set_get_through_a_junk_flood_and_are_applied_once(robot, rate_pps):
    sup, ctl, log = robot
    address = sup.robots[1].address
    sup.receive(1.2)                     # the robot's status before: its commands so far
    applied_before = sup.robots[1].status["commands_applied"]
    flood = _spawn(FLOOD + [address[0], str(address[1]), str(rate_pps), "10", "--sources", "64"])
    try:
        time.sleep(1.0)          # the flood is on before the first command
        latencies = {}
        for op, args in (("start", None), ("set", {"params": {"w_max_s": 40.0 + rate_pps / 1e3}}),
                         ("stop", None)):
            t0 = time.monotonic()
            ack = sup.command([1], op, args)[1]
            latencies[op] = time.monotonic() - t0
            assert ack is not None, f"{op}: no acknowledgement at {rate_pps} junk pps"
            assert ack.ok, ack.error
            if op == "set":
                # the robot runs under flood: its cycles are logged; a second window only
                # when the first one's median was off (a loaded machine's bad moment)
                for _window in range(2):
                    n_before = len(_cycle_times(log))
                    time.sleep(3.0)
                    times = _cycle_times(log)[n_before:]
                    median = statistics.median(b - a for a, b in itertools.pairwise(times))
                    if abs(median - PERIOD_S) <= 0.1 * PERIOD_S:
                        break
        assert ack.body["run"] == "stopped"
        out, _err = flood.communicate(timeout=30)
    finally:
        if flood.poll() is None:
            flood.kill()
            flood.communicate()
    assert ctl.poll() is None, ctl.communicate()
    offered = json.loads(out.strip().splitlines()[-1])
    sup.receive(1.2)                     # the robot's next status: its own counts of the flood
    status = sup.robots[1].status
    refused = status.get("refused", {})
    intervals = [b - a for a, b in itertools.pairwise(times)]
    median = statistics.median(intervals)
    print(f"\n{rate_pps} pps asked, {offered['pps']} sent: acks "
          + ", ".join(f"{op} {s * 1e3:.0f} ms" for op, s in latencies.items())
          + f"; median cycle {median * 1e3:.1f} ms over {len(intervals)}; robot refused "
          f"{status.get('refused')}, kernel drops {status.get('kernel_drops')}")
    assert offered["pps"] >= 0.5 * rate_pps, "the flood did not reach half its rate here"
    # junk is refused by the cheap checks alone: nothing that got past them was refused, so
    # none of the supervisor's datagrams was lost to the flood's defences
    assert {"rate_limited", "over_budget", "bad_mac", "malformed"}.isdisjoint(refused), refused
    # each of the three commands applied once (retries of one are answered, not re-applied)
    assert status["commands_applied"] - applied_before == 3, status
    assert len(intervals) >= 10
    assert abs(median - PERIOD_S) <= 0.1 * PERIOD_S, median
