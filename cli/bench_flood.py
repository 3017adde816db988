"""`kobot bench flood`: what gets through a junk flood, and what the flood costs the robot.

Two measurements on loopback, each against a flood process that sends at ``--pps`` datagrams per
second from ``--sources`` source ports of 127.0.0.2 (a rotating-port attacker), for
``--seconds``:

- **Q-table sharing**: forged datagrams of exactly a table's size with the right magic and
  version (only the MAC tells them apart) at a robot's Q-table link while a genuine partner sends
  its table at 10 Hz from 127.0.0.1. The receiver runs as a robot's loop does (one ``poll`` per
  100 ms cycle, then its sleep reading the socket, kobot.controller.ratelimit). Prints the
  partner's tables that arrived (of those sent), the MACs spent on forgeries, and the cost of
  the cycle's ``poll`` (median, 99th percentile, worst, in wall time, where a loaded machine
  shows as preemption; and in the thread's CPU time, the work itself).
- **Supervision**: random junk at a robot's supervision port (as kobot.controller.supervision's
  agent in a 10 Hz loop of poll + wait); the supervisor (as `kobot swarm`) sends ``start``,
  ``set`` and ``stop`` in turn. Prints each command's acknowledgement time, or "none".

Figures are wall-clock and depend on the machine's load: compare runs made side by side.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import socket
import statistics
import sys
import threading
import time

ATTACKER = "127.0.0.2"


def register(sub) -> None:
    f = sub.add_parser("flood", help="what gets through a UDP junk flood (Q-tables, commands)")
    f.add_argument("--pps", type=float, default=10_000.0,
                   help="junk datagrams per second (default 10000)")
    f.add_argument("--seconds", type=float, default=5.0, help="flood length (default 5 s)")
    f.add_argument("--sources", type=int, default=512, help="source ports (default 512)")
    f.add_argument("--only", choices=("qtable", "supervision"), default=None,
                   help="measure only the Q-table link or only the supervision channel (default both)")
    f.add_argument("--json", action="store_true", help="print one JSON object")
    f.set_defaults(func=run)


def _flood(port: int, pps: float, seconds: float, sources: int, prefix: bytes, length: int,
           out) -> None:
    socks = []
    for _ in range(sources):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((ATTACKER, 0))
        s.setblocking(False)
        socks.append(s)
    pool = [prefix + os.urandom(max((length or 20 + k % 580) - len(prefix), 0))
            for k in range(256)]
    sent, k = 0, 0
    t0 = time.monotonic()
    while (now := time.monotonic()) < t0 + seconds:
        due = int((now - t0) * pps)
        while sent < due:
            try:
                socks[k % sources].sendto(pool[k % 256], ("127.0.0.1", port))
            except OSError:
                pass
            sent += 1
            k += 1
        time.sleep(0.002)
    out.put(sent / (time.monotonic() - t0))
    for s in socks:
        s.close()


def _start_flood(port, pps, seconds, sources, prefix=b"", length=0):
    ctx = multiprocessing.get_context("spawn")
    out = ctx.Queue()
    proc = ctx.Process(target=_flood, args=(port, pps, seconds, sources, prefix, length, out),
                       daemon=True)
    proc.start()
    return proc, out


def bench_qtable(pps: float, seconds: float, sources: int) -> dict:
    import numpy as np

    from kobot.controller import comms, qtable_wire

    if hasattr(comms.QTableLink, "drain_ready"):
        from kobot.controller.ratelimit import drain_while_waiting
    else:  # an older tree (to compare): its loop slept between cycles
        def drain_while_waiting(_sources, timeout_s):
            time.sleep(max(timeout_s, 0.0))

    key = os.urandom(32)
    rx = comms.QTableLink(2, key, port=0, bind_address="127.0.0.1", expected_shape=(7, 6))
    tx = comms.QTableLink(1, key, port=0, bind_address="127.0.0.1", destinations=[rx.address])
    length = qtable_wire.HEADER_BYTES + 8 * 42 + qtable_wire.MAC_BYTES
    proc, out = _start_flood(rx.address[1], pps, seconds + 1.0, sources,
                             qtable_wire.MAGIC + bytes([qtable_wire.VERSION, 0]), length)
    table = np.full((7, 6), 1.0)
    poll_s, poll_cpu_s, sent = [], [], 0
    try:
        drain_while_waiting([rx], 1.0)
        next_t = time.monotonic()
        for _ in range(int(seconds * 10)):
            tx.send(table, waiting=True, partner_id=2)
            sent += 1
            t0, c0 = time.perf_counter(), time.thread_time()
            rx.poll()
            poll_s.append(time.perf_counter() - t0)
            poll_cpu_s.append(time.thread_time() - c0)
            next_t += 0.1
            drain_while_waiting([rx], next_t - time.monotonic())
        achieved = out.get(timeout=30)
    finally:
        proc.join(10)
        tx.close()
        rx.close()
    poll_s.sort()
    poll_cpu_s.sort()
    return {"pps": round(achieved), "tables_sent": sent, "tables_accepted": rx.stats.accepted,
            "macs_on_forgeries": rx.stats.dropped["bad_mac"],
            "rate_limited": rx.stats.dropped["rate_limited"],
            "over_budget": rx.stats.dropped.get("over_budget", 0),
            "kernel_drops": rx.stats.kernel_drops,
            "poll_ms_median": round(1e3 * statistics.median(poll_s), 3),
            "poll_ms_p99": round(1e3 * poll_s[int(0.99 * (len(poll_s) - 1))], 3),
            "poll_ms_max": round(1e3 * poll_s[-1], 3),
            "poll_cpu_ms_median": round(1e3 * statistics.median(poll_cpu_s), 3),
            "poll_cpu_ms_max": round(1e3 * poll_cpu_s[-1], 3)}


def bench_supervision(pps: float, seconds: float, sources: int) -> dict:
    from kobot.cli.supervisor import Supervisor
    from kobot.controller.behaviours.params import BehaviourParams
    from kobot.controller.supervised_controller import changed_params
    from kobot.controller.supervision import SupervisionAgent

    class Still:
        def __init__(self):
            self.params = BehaviourParams.for_robot()

        def status_fields(self):
            return {"algo": "srla", "mode": "walking"}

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
    agent = SupervisionAgent(1, key, Still(), port=0, bind_address="127.0.0.1", broadcast=False,
                             status_destinations=[sup._sock.getsockname()], start_running=False)
    stop = threading.Event()

    def loop():
        next_t = time.monotonic()
        while not stop.is_set():
            agent.poll()
            next_t += 0.1
            wait = getattr(agent, "wait", None)
            if wait is not None:
                wait(next_t - time.monotonic(), stop)
            else:
                stop.wait(max(next_t - time.monotonic(), 0))

    t = threading.Thread(target=loop, daemon=True)
    t.start()
    proc = None
    try:
        sup.discover(3.0, expect=1)
        proc, out = _start_flood(agent.address[1], pps, seconds, sources)
        time.sleep(1.0)
        acks = {}
        for op, args in (("start", None), ("set", {"params": {"w_max_s": 60.0}}),
                         ("stop", None)):
            t0 = time.monotonic()
            ack = sup.command([1], op, args)[1]
            acks[op] = None if ack is None or not ack.ok else round(time.monotonic() - t0, 3)
        achieved = out.get(timeout=30)
    finally:
        if proc is not None:
            proc.join(10)
        stop.set()
        t.join(2)
        agent.close()
        sup.close()
    return {"pps": round(achieved), "ack_s": acks,
            "refused": {k: v for k, v in agent.stats.refused.items() if v},
            "kernel_drops": getattr(agent.stats, "kernel_drops", None)}


def run(args) -> int:
    if args.pps <= 0 or args.seconds <= 0 or not 1 <= args.sources <= 4096:
        print("kobot bench flood: --pps and --seconds must be > 0, --sources 1..4096",
              file=sys.stderr)
        return 2
    result = {}
    if args.only in (None, "qtable"):
        result["qtable"] = bench_qtable(args.pps, args.seconds, args.sources)
    if args.only in (None, "supervision"):
        result["supervision"] = bench_supervision(args.pps, args.seconds, args.sources)
    if args.json:
        print(json.dumps(result))
        return 0
    q = result.get("qtable")
    if q:
        print(f"Q-tables through {q['pps']} forged datagrams/s from {args.sources} ports: "
              f"{q['tables_accepted']} of {q['tables_sent']} accepted; "
              f"{q['macs_on_forgeries']} MACs on forgeries; poll {q['poll_ms_median']} ms median, "
              f"{q['poll_ms_p99']} ms p99, {q['poll_ms_max']} ms worst (CPU "
              f"{q['poll_cpu_ms_median']} ms median, {q['poll_cpu_ms_max']} ms worst)")
    s = result.get("supervision")
    if s:
        print(f"commands through {s['pps']} junk datagrams/s: "
              + ", ".join(f"{op} {'none' if v is None else f'{v * 1e3:.0f} ms'}"
                          for op, v in s["ack_s"].items())
              + f"; kernel drops {s['kernel_drops']}")
    return 0
