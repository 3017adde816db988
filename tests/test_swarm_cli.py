"""`kobot swarm` as a researcher types it: status, watch, start, set, collect, bad options."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from kobot.controller import supervision as sv
from kobot.controller.behaviours.params import BehaviourParams
from kobot.controller.supervised_controller import changed_params

ROOT = Path(__file__).resolve().parents[1]
KOBOT = [sys.executable, "-m", "kobot.cli.main"]


class Robot:
    def __init__(self, rid, tmp):
        self.rid = rid
        self.params = BehaviourParams.for_robot()
        self.stops = 0
        self.log = tmp / f"r{rid}.jsonl"
        self.log.write_text('{"t_s": 0.1, "ok": true}\n' * 50)

    def status_fields(self):
        return {"algo": "rla", "mode": "acting", "on_cue": True, "floor": 200.0,
                "battery_v": 3.9, "q_updates": 4, "w_max_s": self.params.w_max_s}

    def stop_motors(self):
        self.stops += 1
        return True

    def save(self):
        pass

    def set_params(self, values):
        self.params = changed_params(self.params, values)

    def file_path(self, name):
        return self.log if name == "log" else None


@pytest.fixture
def robots(tmp_path):
    key = os.urandom(32)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        port = s.getsockname()[1]
    (tmp_path / "swarm.toml").write_text(f'[swarm]\nkey_hex = "{key.hex()}"\n'
                                         f"supervision_port = {port}\n")
    fakes = [Robot(rid, tmp_path) for rid in (4, 5)]
    agents = [sv.SupervisionAgent(r.rid, key, r, port=0, bind_address="127.0.0.1",
                                  broadcast=False, status_destinations=[("127.0.0.1", port)],
                                  status_period_s=0.2) for r in fakes]
    stop = threading.Event()

    def loop():
        while not stop.is_set():
            for a in agents:
                a.poll()
            stop.wait(0.05)

    t = threading.Thread(target=loop)
    t.start()
    yield tmp_path / "swarm.toml", fakes, agents
    stop.set()
    t.join()
    for a in agents:
        a.close()


def swarm(*args, timeout=60):
    env = {**os.environ, "COLUMNS": "200"}   # a laptop's terminal, not an 80-column pipe
    return subprocess.run(KOBOT + ["swarm", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, env=env, check=False)


def test_status_lists_every_robot_and_json_carries_its_fields(robots):
    cfg, _fakes, _agents = robots
    out = swarm("status", "--config", str(cfg), "--wait", "1.5")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert len(lines) == 2 and lines[0].startswith("robot   4  ok") and "rla" in lines[0]
    out = swarm("status", "--config", str(cfg), "--expect", "2", "--json")
    data = json.loads(out.stdout)
    assert sorted(data) == ["4", "5"] and data["5"]["on_cue"] is True
    assert data["4"]["stale"] is False


def test_watch_draws_a_table_of_the_swarm(robots):
    cfg, _, _ = robots
    out = swarm("watch", "--config", str(cfg), "--expect", "2", "--once")
    assert out.returncode == 0, out.stderr
    assert "Kobot-T swarm: 2 robots" in out.stdout and "acting" in out.stdout


def test_start_set_and_stop_reach_each_robot_and_say_so(robots):
    cfg, fakes, agents = robots
    out = swarm("start", "--config", str(cfg), "--expect", "2")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "2 of 2 robots acknowledged start" in out.stdout
    assert all(a.run_state == "running" for a in agents)
    out = swarm("set", "w_max_s=45", "--robots", "5", "--config", str(cfg), "--expect", "2")
    assert out.returncode == 0 and fakes[1].params.w_max_s == 45 and fakes[0].params.w_max_s == 90
    out = swarm("set", "alpha=3", "--config", str(cfg), "--expect", "2")
    # out of the registry's bounds: refused here, in one line, before anything is sent
    assert out.returncode == 2 and "alpha" in out.stderr and len(out.stderr.splitlines()) == 1
    out = swarm("set", "n_landmarks=3", "--config", str(cfg), "--expect", "2")
    assert out.returncode == 1 and "refused set: bad_value" in out.stdout   # the robot's rule
    out = swarm("stop", "4", "--config", str(cfg), "--expect", "2")
    assert out.returncode == 0 and agents[0].run_state == "stopped"
    assert agents[1].run_state == "running"


def test_collect_writes_each_robots_files(robots, tmp_path):
    cfg, fakes, _ = robots
    out = swarm("collect", str(tmp_path / "run1"), "--config", str(cfg), "--expect", "2")
    assert out.returncode == 0, out.stdout + out.stderr
    for r in fakes:
        assert (tmp_path / "run1" / f"robot-{r.rid}" / "cycles.jsonl").read_bytes() == \
            r.log.read_bytes()
        assert json.loads((tmp_path / "run1" / f"robot-{r.rid}" / "status.json").read_text())


@pytest.mark.parametrize("args, says", [
    (["status", "--config", "/nonexistent/swarm.toml"], "no such file"),
    (["set", "warp=9", "--config", "CFG"], "not a behaviour parameter"),
    (["set", "w_max_s", "--config", "CFG"], "NAME=VALUE"),
    (["start", "--config", "CFG", "--port", "70000"], "--port"),
])
def test_bad_options_get_one_line_and_exit_2(robots, args, says):
    cfg, _, _ = robots
    out = swarm(*[str(cfg) if a == "CFG" else a for a in args])
    assert out.returncode == 2, out.stdout + out.stderr
    assert says in out.stderr and "Traceback" not in out.stderr
