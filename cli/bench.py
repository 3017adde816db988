"""`kobot bench controller|emulator|sim`: how fast the pieces run on this machine.

``kobot bench controller`` measures the Pi-side control loop's cost per cycle: reading both
boards through the protocol client (one CRC-checked transaction each, over the smbus2 transport),
odometry, the observation, the SRLA behaviour step (interpreted, as on a robot), the Q-table
link's poll and the command write. The robot is an emulated one, and the emulator's own time is
excluded: the world is stepped outside the timed region, and the time spent inside the emulated
boards (the virtual bus's ``i2c_rdwr``, where a Pi would wait for the wire) and the emulated
camera is measured separately and subtracted. Times are the process's CPU time, so that other
work on the machine does not inflate them. Target: <= 1 ms per cycle here, so that a Pi Zero
(roughly 20 x slower) stays under 20 % CPU at 10 Hz.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import socket
import sys
import time

from kobot.controller.behaviours.algorithms import ALGO_NAMES, algorithm
from kobot.controller.runlog import kobot_version

CYCLE_TARGET_S = 1e-3


def register(subparsers) -> None:
    p = subparsers.add_parser("bench", help="measure the controller, emulator or simulator speed")
    sub = p.add_subparsers(dest="bench_what", metavar="WHAT")
    sub.required = True
    c = sub.add_parser("controller", help="the control loop's cost per cycle (emulator excluded)")
    c.add_argument("--cycles", type=int, default=2000, help="cycles to time (default 2000)")
    c.add_argument("--algo", default="srla", choices=ALGO_NAMES,
                   help="behaviour in the loop (default srla)")
    c.add_argument("--seed", type=int, default=0, help="seed of the behaviour's draws (default 0)")
    c.add_argument("--json", action="store_true", help='print {"cycle_s": ...} and details')
    c.set_defaults(func=run_controller)
    v = sub.add_parser("supervision", help="kobot swarm: time for N robots to acknowledge start")
    v.add_argument("--robots", type=int, default=20, help="robots (default 20)")
    v.add_argument("--rounds", type=int, default=10, help="start/stop rounds (default 10)")
    v.add_argument("--json", action="store_true", help="print one JSON object")
    v.set_defaults(func=run_supervision)
    from kobot.cli import bench_all, bench_collect

    bench_collect.register(sub)
    bench_all.register(sub)
    from kobot.cli import bench_flood

    bench_flood.register(sub)
    for name, module, what in (("emulator", "kobot.emulator.bench", "the emulator"),
                               ("sim", "kobot.sim.bench", "the batch simulator"),
                               ("elf", "kobot.emulator.bench_elf", "the flashed images")):
        e = sub.add_parser(name, help=f"speed of {what} (options: see {module})")
        e.add_argument("--json", action="store_true", help="print one JSON object")
        if name == "sim":
            e.add_argument("--parts", action="store_true",
                           help="nanoseconds per robot-step of each part of the loop instead")
        if name == "elf":
            e.add_argument("--seconds", type=float, default=2.0,
                           help="virtual seconds per board (default 2)")
        e.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
        e.set_defaults(func=_delegate(module, name))


# `--parts`: the benchmark of a loop's parts is a module of its own
PARTS_OF = {"kobot.sim.bench": "kobot.sim.bench_parts"}


def _delegate(module: str, name: str):
    def run(args) -> int:
        if importlib.util.find_spec(module) is None:
            print(f"kobot bench {name}: {module} is not part of this install (the `sim` extra "
                  f"or a newer checkout provides it)", file=sys.stderr)
            return 2
        chosen = PARTS_OF.get(module, module) if getattr(args, "parts", False) else module
        rc = importlib.import_module(chosen).run(args)  # prints its own figures
        return rc if isinstance(rc, int) else 0
    return run


class _Stopwatch:
    """Accumulates the time spent inside the wrapped object's calls (the emulator's share)."""

    def __init__(self) -> None:
        self.total_s = 0.0


class _TimedBus:
    def __init__(self, bus, watch: _Stopwatch) -> None:
        self._bus, self._watch = bus, watch

    def i2c_rdwr(self, *msgs):
        t = time.process_time()
        try:
            return self._bus.i2c_rdwr(*msgs)
        finally:
            self._watch.total_s += time.process_time() - t


class _TimedCamera:
    def __init__(self, camera, watch: _Stopwatch) -> None:
        self._camera, self._watch = camera, watch

    def look(self):
        t = time.process_time()
        try:
            return self._camera.look()
        finally:
            self._watch.total_s += time.process_time() - t


def bench_controller(cycles: int = 2000, algo: str = "srla", seed: int = 0) -> dict:
    """Per-cycle cost of the controller against one emulated robot; see the module docstring."""
    import numpy as np

    from kobot.controller.behaviours.params import BehaviourParams
    from kobot.controller.comms import QTableLink
    from kobot.controller.robot import RobotController
    from kobot.controller.supervised_controller import ControllerSupervision
    from kobot.controller.supervision import SupervisionAgent
    from kobot.emulator.emulated_run import LOOPBACK, EmulatedCamera
    from kobot.emulator.swarm import EmulatedSwarm, emulator_world_config
    from kobot.protocol.client import LlcClient, RnbClient
    from kobot.protocol.transport import SMBusTransport

    if cycles < 10:
        raise ValueError("time at least 10 cycles (--cycles)")
    world = emulator_world_config()
    swarm = EmulatedSwarm(1, world, seed=seed)
    robot = swarm.robots[0]
    emulator = _Stopwatch()
    transport = SMBusTransport(_TimedBus(robot.bus, emulator))
    params = BehaviourParams.for_robot(n_landmarks=world.n_landmarks)
    link = QTableLink(robot.robot_id, np.random.default_rng(seed).bytes(32), port=0,
                      bind_address=LOOPBACK, expected_shape=params.new_q_table().shape)
    try:
        controller = RobotController(
            LlcClient(transport), RnbClient(transport), algo=algo, robot_id=robot.robot_id,
            params=params, seed=seed, camera=_TimedCamera(EmulatedCamera(robot), emulator),
            landmark_ids=[lm.aruco_id for lm in world.landmark_list()],
            link=link if algorithm(algo).shares else None)
        controller.start()
        # The supervision channel as `kobot run` has it: a status every second of virtual time
        # (sent to a loopback sink) and a look for commands every cycle.
        sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sink.bind((LOOPBACK, 0))
        agent = SupervisionAgent(robot.robot_id, np.random.default_rng(seed).bytes(32),
                                 ControllerSupervision(controller), port=0,
                                 bind_address=LOOPBACK, broadcast=False,
                                 status_destinations=[sink.getsockname()],
                                 clock=lambda: swarm.time_s)
        warmup = 50
        gross_s = supervision_s = 0.0
        for k in range(warmup + cycles):
            if k == warmup:
                gross_s = supervision_s = 0.0
                emulator.total_s = 0.0
                agent.stats.status_bytes = 0
                t_start = swarm.time_s
            t0 = time.process_time()
            agent.poll()
            t1 = time.process_time()
            agent.robot.note(controller.cycle(swarm.time_s))
            t2 = time.process_time()
            gross_s += t2 - t1
            supervision_s += t1 - t0
            swarm.advance(controller.period_s)  # outside the timed region
        status_bytes_per_s = agent.stats.status_bytes / max(swarm.time_s - t_start, 1e-9)
        controller.shutdown()
        agent.close()
        sink.close()
    finally:
        link.close()
    cycle_s = (gross_s - emulator.total_s) / cycles
    return {"cycle_s": cycle_s, "gross_cycle_s": gross_s / cycles,
            "emulator_share_s": emulator.total_s / cycles, "cycles": cycles, "algo": algo,
            "supervision_s": supervision_s / cycles,
            "status_bytes_per_s": round(status_bytes_per_s, 1),
            "target_s": CYCLE_TARGET_S,
            "pi_zero_cpu_at_10hz_estimate": (cycle_s + supervision_s / cycles) * 20 * 10}


def run_controller(args) -> int:
    try:
        result = bench_controller(args.cycles, args.algo, args.seed)
    except ValueError as exc:
        print(f"kobot bench controller: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({**result, "version": kobot_version()}))
    else:
        print(f"controller cycle ({result['algo']}, {result['cycles']} cycles): "
              f"{result['cycle_s'] * 1e3:.3f} ms (target <= {CYCLE_TARGET_S * 1e3:g} ms); with the "
              f"emulated boards {result['gross_cycle_s'] * 1e3:.3f} ms; supervision "
              f"{result['supervision_s'] * 1e3:.3f} ms per cycle and "
              f"{result['status_bytes_per_s']:.0f} B/s of status; a Pi Zero at 10 Hz would "
              f"spend ~{result['pi_zero_cpu_at_10hz_estimate'] * 100:.0f} % CPU")
    return 0


def bench_supervision(n_robots: int = 20, rounds: int = 10) -> dict:
    """Time from `start` to every robot's acknowledgement, robots polling at 10 Hz as in
    `kobot run` (each robot's loop in its own thread, on loopback), the supervisor as in
    `kobot swarm`; a robot answers at its next cycle, so expect up to one period (100 ms)."""
    import os
    import statistics
    import threading

    from kobot.cli.supervisor import Supervisor
    from kobot.controller.behaviours.params import BehaviourParams
    from kobot.controller.supervised_controller import changed_params
    from kobot.controller.supervision import SupervisionAgent

    if n_robots < 1 or rounds < 1:
        raise ValueError("--robots and --rounds must be >= 1")

    class Still:
        def __init__(self):
            self.params = BehaviourParams.for_robot()

        def status_fields(self):
            return {"algo": "srla", "mode": "walking", "on_cue": False, "floor": 20.0}

        def stop_motors(self):
            return True

        def save(self):
            pass

        def set_params(self, values):
            self.params = changed_params(self.params, values)

        def file_path(self, name):
            return None

    key = os.urandom(32)
    sup = Supervisor(key, port=0, bind_address="127.0.0.1")
    agents = [SupervisionAgent(rid, key, Still(), port=0, bind_address="127.0.0.1",
                               broadcast=False, status_destinations=[sup._sock.getsockname()])
              for rid in range(1, n_robots + 1)]
    stop = threading.Event()

    def loop(agent):
        while not stop.is_set():
            agent.poll()
            stop.wait(0.1)

    threads = [threading.Thread(target=loop, args=(a,), daemon=True) for a in agents]
    for t in threads:
        t.start()
    try:
        sup.discover(5.0, expect=n_robots)
        times, missing = [], 0
        for _ in range(rounds):
            for op in ("start", "stop"):
                t0 = time.monotonic()
                acks = sup.command(sorted(sup.robots), op)
                missing += sum(1 for a in acks.values() if a is None or not a.ok)
                if op == "start":
                    times.append(time.monotonic() - t0)
    finally:
        stop.set()
        for t in threads:
            t.join(1.0)
        for a in agents:
            a.close()
        sup.close()
    return {"robots": n_robots, "heard": len(sup.robots), "rounds": rounds,
            "start_all_acked_s_median": statistics.median(times),
            "start_all_acked_s_max": max(times), "unacknowledged": missing}


def run_supervision(args) -> int:
    try:
        result = bench_supervision(args.robots, args.rounds)
    except ValueError as exc:
        print(f"kobot bench supervision: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({**result, "version": kobot_version()}))
    else:
        print(f"start acknowledged by all {result['heard']} of {result['robots']} robots in "
              f"{result['start_all_acked_s_median'] * 1e3:.0f} ms (median of "
              f"{result['rounds']}; worst {result['start_all_acked_s_max'] * 1e3:.0f} ms), "
              f"{result['unacknowledged']} unacknowledged")
    return 0
