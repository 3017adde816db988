"""Red team: a keyless junk flood on the supervision port never keeps `stop` from the robot.

One `kobot run` process drives a robot that `kobot emulate --serve tcp --realtime` serves; a
flood process (tests/flood.py) sends random junk at the robot's supervision port at 1 000, 10 000
and 30 000 datagrams/s from 64 source ports (loopback, a few seconds each). Through each flood
the supervisor (as `kobot swarm` uses it) starts the robot, changes a parameter and stops it:
every command must be acknowledged (within the supervisor's own give-up times, 3 s, 10 s for
``stop``) and applied exactly once, none of the supervisor's datagrams may be refused by the
flood's defences (the robot's own refusal counts by reason: junk is refused by the cheap checks
alone, so a ``rate_limited``, ``over_budget`` or ``bad_mac`` count would be a command of ours
dropped), and the robot must keep cycling under the flood (its cycle log grows). The acks'
latencies and the median interval between cycles are printed, not bounded: a loaded 2-core
machine delays a process, not a robot (`kobot bench flood` measures them).

That the control loop keeps its *period* under a 30 000 pps flood is judged on the robot's own
time instead (CPU time of its work plus the sleeps it asks for, which the machine's load does
not move), in one process: the last test.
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
import threading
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
                # the robot runs under flood for 3 s: its cycles are logged
                n_before = len(_cycle_times(log))
                time.sleep(3.0)
                times = _cycle_times(log)[n_before:]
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
    assert len(intervals) >= 10          # it kept cycling (its period: the test below)


class _RobotTime:
    """The robot's own time: the CPU time its thread spends on the robot's work plus the sleeps
    its loop asks for. A loaded machine delays the process, not this clock; a loop that spends
    its cycles on junk moves it. What the test itself does (the flood, the world) is excluded."""

    def __init__(self) -> None:
        self._cpu0 = time.thread_time()
        self.slept_s = 0.0
        self.excluded_s = 0.0

    def __call__(self) -> float:
        return time.thread_time() - self._cpu0 - self.excluded_s + self.slept_s

    def excluding(self, work):
        c0 = time.thread_time()
        try:
            return work()
        finally:
            self.excluded_s += time.thread_time() - c0


def test_the_loop_keeps_its_period_through_30000_junk_datagrams_per_second(monkeypatch):
    """The same robot as above, in one process on the robot's own time (``_RobotTime``): the
    flood's datagrams arrive as that time passes (30 000 per second, random junk, as
    tests/flood.py sends), the loop sleeps reading its socket (``drain_while_waiting``'s part
    done here, the drain being the agent's own), and the cycles' times come from the loop's
    clock, as its log's ``t_s`` do. Every interval between two cycles is the period (10 %): a
    loop that spent its cycles draining junk would stretch them."""
    import numpy as np

    from kobot.controller import robot as robot_module
    from kobot.controller.behaviours.params import BehaviourParams
    from kobot.controller.robot import RobotController
    from kobot.controller.supervised_controller import ControllerSupervision
    from kobot.controller.supervision import SupervisionAgent
    from kobot.emulator.emulated_run import EmulatedCamera
    from kobot.emulator.swarm import EmulatedSwarm
    from kobot.protocol.client import LlcClient, RnbClient
    from kobot.protocol.transport import SMBusTransport

    rate_pps, slice_s = 30_000, 0.02       # one world tick per slice
    clock = _RobotTime()
    swarm = EmulatedSwarm(1, seed=5)
    bot = swarm.robots[0]
    transport = SMBusTransport(bot.bus)
    controller = RobotController(
        LlcClient(transport, clock=clock), RnbClient(transport, clock=clock), algo="beeclust",
        robot_id=bot.robot_id, params=BehaviourParams.for_robot(), seed=3,
        camera=EmulatedCamera(bot), landmark_ids=[lm.aruco_id for lm in swarm.config.landmark_list()])
    controller.start()
    status_sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    status_sink.bind(("127.0.0.1", 0))
    agent = SupervisionAgent(bot.robot_id, os.urandom(32), ControllerSupervision(controller),
                             port=0, bind_address="127.0.0.1",
                             status_destinations=[status_sink.getsockname()], broadcast=False,
                             clock=clock)
    rng = np.random.default_rng(5)
    pool = [rng.bytes(int(n)) for n in rng.integers(20, 600, 512)]
    floods = []
    for _ in range(64):                    # 64 source ports, rotated
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setblocking(False)
        floods.append(s)
    sent = [0]
    start_s = clock()
    world_s = [start_s]

    def arrive() -> None:
        """The flood's datagrams due by now on the robot's time, and the world's ticks."""
        for k in range(sent[0], round(rate_pps * (clock() - start_s))):
            try:
                floods[k % 64].sendto(pool[k % 512], agent.address)
            except BlockingIOError:
                pass
            sent[0] += 1
        while world_s[0] + slice_s <= clock():
            swarm.step()
            world_s[0] += slice_s

    cycle_times = []

    def note(record, _note=agent.robot.note):
        cycle_times.append(clock())
        _note(record)

    monkeypatch.setattr(agent.robot, "note", note)

    def wait(sources, timeout_s, stop_event=None):
        end = clock() + max(timeout_s, 0.0)
        while (left := end - clock()) > 0:
            step = min(slice_s, left)
            clock.excluding(arrive)
            c0 = time.thread_time()
            for source in sources:
                source.drain_ready()
            # the drain ran inside the sleep: the sleep is what is left of the slice
            clock.slept_s += max(step - (time.thread_time() - c0), 0.0)

    monkeypatch.setattr(robot_module, "drain_while_waiting", wait)
    stop = threading.Event()
    try:
        controller.run(stop, duration_s=3.0, clock=clock, supervisor=agent)
    finally:
        agent.close()
        status_sink.close()
        for s in floods:
            s.close()
    intervals = [b - a for a, b in itertools.pairwise(cycle_times)]
    refused = {k: v for k, v in agent.stats.refused.items() if v}
    print(f"\n{sent[0]} junk datagrams in {clock():.2f} s of the robot's time: {len(intervals)} "
          f"intervals, longest {max(intervals) * 1e3:.1f} ms, refused {refused}, kernel drops "
          f"{agent.stats.kernel_drops}")
    assert sent[0] >= rate_pps * 2.9
    assert agent.stats.received >= 0.9 * sent[0]     # the loop read the flood, it did not vanish
    assert {"rate_limited", "over_budget", "bad_mac", "malformed"}.isdisjoint(refused), refused
    assert len(intervals) >= 28
    assert all(abs(dt - PERIOD_S) <= 0.1 * PERIOD_S for dt in intervals), intervals
