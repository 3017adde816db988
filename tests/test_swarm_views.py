"""Every supervisor view survives every status a robot can send.

`kobot swarm status`, `kobot swarm watch` (the rich view, on a pseudo-terminal as a person runs
it) and the dashboard (its API and its page) are run against robots in every state a robot's
status can be in: waiting for `start`, just restarted (and restarting while `watch` runs),
degraded, with sensors missing, with fields null or absent, from an older controller (no status
version, fewer fields) and from a newer one (a higher version, fields of other types). A view
that raises on any of them fails here; so does one that hides what state the robot is in.
"""

from __future__ import annotations

import json
import os
import pty
import select
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import pytest

from kobot.cli import swarm_view
from kobot.controller import supervision as sv

ROOT = Path(__file__).resolve().parents[1]
KOBOT = [sys.executable, "-m", "kobot.cli.main"]

#: robot ID -> (what it is, the status body it sends: exactly these keys)
STATES = {
    1: ("waiting for start", {
        "status_version": 2, "robot": 1, "run": "stopped", "uptime_s": 3.0, "algo": "rla",
        "mode": "stopped", "behaviour_state": "", "on_cue": False, "floor": None, "cycles": 0,
        "q_updates": 0, "shares": 0, "cycles_failed": 0, "pose": None, "refused": {},
        "bus_errors": {"llc": 0, "rnb": 0}, "firmware": {"llc": "2.0.0", "rnb": "2.1.0"}}),
    2: ("running, healthy", {
        "status_version": 2, "robot": 2, "run": "running", "uptime_s": 40.0, "algo": "lba",
        "mode": "waiting", "on_cue": True, "floor": 201.5, "battery_v": 3.91, "cycles": 400,
        "q_updates": 12, "shares": 3, "cycles_failed": 1, "pose": [0.1, 0.2, 0.3],
        "refused": {}, "bus_errors": {"llc": 0, "rnb": 1},
        "firmware": {"llc": "2.0.0", "rnb": "2.1.0"}}),
    3: ("degraded", {
        "status_version": 2, "robot": 3, "run": "running", "uptime_s": 99.0, "algo": "srla",
        "mode": "walking", "on_cue": False, "floor": None, "cycles": 990,
        "cycles_failed": 870, "status_error": "[red]OSError", "bus_errors": {"llc": 512, "rnb": 77},
        "refused": {"bad_mac": 4, "replayed": 1}, "pose": None}),
    4: ("sensors missing", {
        "status_version": 2, "robot": 4, "run": "running", "uptime_s": 5.0, "algo": "beeclust",
        "mode": "walking", "on_cue": False, "floor": None, "cycles": 50,
        "firmware": {"llc": None, "rnb": None}, "layout_hash": {"llc": None, "rnb": None},
        "pose": None, "refused": {}}),
    5: ("fields null", {
        "status_version": None, "robot": 5, "run": None, "uptime_s": None, "algo": None,
        "mode": None, "on_cue": None, "floor": None, "battery_v": None, "cycles": None,
        "q_updates": None, "shares": None, "cycles_failed": None, "bus_errors": None,
        "refused": None, "firmware": None, "pose": None}),
    6: ("fields absent", {"robot": 6}),
    7: ("older status version", {
        "robot": 7, "run": "running", "uptime_s": 12.0, "algo": "rla", "mode": "acting",
        "on_cue": True, "floor": 180.0, "q_updates": 2, "refused": {}}),
    8: ("newer status version", {
        "status_version": 9, "robot": 8, "run": "charging", "uptime_s": "12 s",
        "algo": {"name": "rla2"}, "mode": ["walking"], "on_cue": "maybe",
        "floor": {"mean": 3.0, "raw": [1, 2, 3, 4]}, "battery_v": "3.9 V", "cycles": 1e30,
        "q_updates": 2.5, "shares": -1, "cycles_failed": [1], "bus_errors": {"llc": "many"},
        "refused": ["bad_mac"], "firmware": ["2.0"], "pose": {"x": 1},
        "thermal": {"cpu_c": 61.2}}),
}


class Robot:
    def status_fields(self):
        return {}

    def stop_motors(self):
        return True

    def save(self):
        pass

    def set_params(self, values):
        raise KeyError("none")

    def file_path(self, name):
        return None


class ScriptedAgent(sv.SupervisionAgent):
    """A robot whose status body is exactly what the test says (an older or newer controller,
    or a broken one), sent signed like any robot's."""

    def __init__(self, rid, key, port, body, session=None):
        super().__init__(rid, key, Robot(), port=0, bind_address="127.0.0.1", broadcast=False,
                         status_destinations=[("127.0.0.1", port)], status_period_s=0.15,
                         session=session)
        self.body = body

    def status_body(self):
        return {**self.body, "session": self.session}


class Swarm:
    def __init__(self, key, port, states):
        self.key, self.port = key, port
        self.agents = {rid: ScriptedAgent(rid, key, port, body) for rid, (_w, body) in
                       states.items()}
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self):
        while not self.stop.is_set():
            with self.lock:
                for a in self.agents.values():
                    a.poll()
            self.stop.wait(0.03)

    def restart(self, rid, body):
        """The robot's `kobot run` restarts: silent a moment, then back with a new session and
        the status of a controller that has not read its sensors yet."""
        with self.lock:
            self.agents.pop(rid).close()
        time.sleep(0.4)
        with self.lock:
            self.agents[rid] = ScriptedAgent(rid, self.key, self.port, body)

    def close(self):
        self.stop.set()
        self.thread.join()
        for a in self.agents.values():
            a.close()


def _free_port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def swarm(tmp_path):
    key = os.urandom(32)
    port = _free_port()
    cfg = tmp_path / "swarm.toml"
    cfg.write_text(f'[swarm]\nkey_hex = "{key.hex()}"\nsupervision_port = {port}\n')
    s = Swarm(key, port, STATES)
    yield cfg, s
    s.close()


def _swarm(*args, timeout=60):
    env = {**os.environ, "COLUMNS": "250"}
    return subprocess.run(KOBOT + ["swarm", *args], check=False, cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, env=env)


def test_the_formatters_take_any_json_value_a_robot_can_send():
    for value in (None, True, "x", "", 1, -1, 1.5, 1e308, [], {}, [1, "a"], {"a": None},
                  {"a": {"b": 1}}, float("nan"), float("inf")):
        for fmt in (swarm_view.number, swarm_view.count, swarm_view.total, swarm_view.text,
                    swarm_view.yes_no, swarm_view.firmware):
            assert isinstance(fmt(value), str)
        status = {k: value for k in ("status_version", "run", "floor", "uptime_s", "refused",
                                     "bus_errors", "firmware", "status_error", "cycles")}
        cells = swarm_view.row(1, status, age_s=0.5, stale=False)
        assert set(cells) == {k for k, _ in swarm_view.COLUMNS}
        assert all(isinstance(v, str) for v in cells.values())
    assert swarm_view.row(1, ["not", "an", "object"], age_s=0, stale=True)["link"] == "STALE"


def test_status_prints_one_line_per_robot_in_every_state(swarm):
    cfg, _ = swarm
    out = _swarm("status", "--config", str(cfg), "--expect", str(len(STATES)), "--wait", "10")
    assert out.returncode == 0 and "Traceback" not in out.stderr, out.stderr
    lines = {int(line.split()[1]): line for line in out.stdout.splitlines()}
    assert sorted(lines) == sorted(STATES)
    assert "waiting for start" in lines[1] and "floor=    -" in lines[1]
    assert "floor=201.5" in lines[2] and "batt=3.91 V" in lines[2]
    assert "bus_err=589" in lines[3] and "status error: [red]OSError" in lines[3]
    assert "fw=-/-" in lines[4] and "batt=     -" in lines[4]
    assert "status version unreadable" in lines[5]
    assert "status v1 (older controller)" in lines[6] and "status v1" in lines[7]
    assert "status v9 (newer than this kobot's v2" in lines[8] and "q_updates=?" in lines[8]
    out = _swarm("status", "--config", str(cfg), "--expect", str(len(STATES)), "--wait", "10",
                 "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["8"]["thermal"] == {"cpu_c": 61.2} and data["1"]["floor"] is None


#: ``kobot`` started as from a script, a CI job or `cmd &` in a non-interactive shell: with SIGINT
#: ignored, which exec keeps (and Python then installs no KeyboardInterrupt handler of its own)
KOBOT_SIGINT_IGNORED = [sys.executable, "-c",
                        ("import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); "
                         "os.execv(sys.executable, [sys.executable, '-m', 'kobot.cli.main', "
                         "*sys.argv[1:]])")]


def _read_pty(fd, seconds, until=None) -> str:
    """What the terminal shows for up to ``seconds`` (or until ``until`` appears)."""
    chunks = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 0.1)
        if ready:
            try:
                data = os.read(fd, 65536)
            except OSError:  # the child closed the terminal
                break
            if not data:
                break
            chunks.append(data.decode("utf-8", "replace"))
            if until is not None and until in "".join(chunks):
                break
    return "".join(chunks)


def test_watch_on_a_terminal_follows_every_state_and_a_robot_restarting_mid_watch(swarm):
    cfg, robots = swarm
    master, slave = pty.openpty()
    env = {**os.environ, "COLUMNS": "250", "LINES": "60", "TERM": "xterm-256color"}
    proc = subprocess.Popen(KOBOT_SIGINT_IGNORED + ["swarm", "watch", "--config", str(cfg),
                                                    "--refresh", "0.2", "--expect",
                                                    str(len(STATES)), "--wait", "10"],
                            cwd=ROOT, stdin=slave, stdout=slave, stderr=slave, env=env,
                            start_new_session=True)
    os.close(slave)
    try:
        screen = _read_pty(master, 30, until="newer than this")
        assert "Kobot-T swarm: 8 robots" in screen, screen[-2000:]
        # (a robot's text is shown as it is, never read as rich markup)
        for words in ("waiting for start", "status error: [red]OSError", "status v1 (older",
                      "status v9 (newer than this"):
            assert words in screen, (words, screen[-3000:])
        # robot 2 restarts while watch runs: it comes back with a new session and no floor yet
        robots.restart(2, {**STATES[1][1], "robot": 2, "uptime_s": 0.4})
        screen = _read_pty(master, 20, until="restarted")
        assert "restarted" in screen, screen[-3000:]
        assert proc.poll() is None, "watch ended when a robot restarted"
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C stops it, even started with SIGINT ignored
        # read until the watch closes the terminal, so it never blocks on a full pty while it
        # exits; the bounds are guards for a loaded machine, not timing claims
        rest = _read_pty(master, 60)
        assert proc.wait(30) == 0
        assert "Traceback" not in screen + rest
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(master)


def test_the_dashboard_api_and_page_show_every_state(swarm):
    cfg, robots = swarm
    http = _free_port(socket.SOCK_STREAM)
    proc = subprocess.Popen(KOBOT_SIGINT_IGNORED + ["swarm", "dashboard", "--config", str(cfg), "--wait", "0",
                                     "--http-port", str(http)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert "dashboard on http://127.0.0.1" in proc.stdout.readline()
        deadline = time.monotonic() + 20
        while True:
            with urllib.request.urlopen(f"http://127.0.0.1:{http}/api/swarm", timeout=5) as r:
                data = json.loads(r.read())
            # every robot heard, and robot 3 verified (it answered the supervisor's challenge):
            # only a restart of a verified robot counts as one (an unverified status may be a
            # recording), so restarting it before that would test nothing
            verified = any(r["robot"] == 3 and not r["stale"] for r in data["robots"])
            if (len(data["robots"]) == len(STATES) and verified) or time.monotonic() > deadline:
                break
            time.sleep(0.2)
        cells = {r["robot"]: r["cells"] for r in data["robots"]}
        assert sorted(cells) == sorted(STATES)
        assert cells[1]["floor"] == "-" and "waiting for start" in cells[1]["note"]
        assert cells[3]["bus_errors"] == "589" and cells[3]["refused"] == "5"
        assert cells[8]["q_updates"] == "?" and "newer" in cells[8]["note"]
        assert all(isinstance(v, str) for c in cells.values() for v in c.values())
        robots.restart(3, {**STATES[1][1], "robot": 3})
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            with urllib.request.urlopen(f"http://127.0.0.1:{http}/api/swarm", timeout=5) as r:
                data = json.loads(r.read())
            row3 = next(r for r in data["robots"] if r["robot"] == 3)
            if "restarted" in row3["cells"]["note"]:
                break
            time.sleep(0.2)
        assert "restarted" in row3["cells"]["note"]
        with urllib.request.urlopen(f"http://127.0.0.1:{http}/", timeout=5) as r:
            page = r.read().decode()
        # the page draws the server's cells in the server's column order
        columns = json.loads(page.split("const COLUMNS = ")[1].split(";")[0])
        assert columns == [k for k, _ in swarm_view.COLUMNS]
        assert "r.cells[key]" in page and "toFixed" not in page
    finally:
        proc.send_signal(signal.SIGINT)  # Ctrl-C ends it cleanly (started with SIGINT ignored)
        try:
            out = proc.communicate(timeout=30)[0]
        except subprocess.TimeoutExpired:
            proc.kill()
            out = proc.communicate()[0]
    assert proc.returncode == 0 and "Traceback" not in out, out
