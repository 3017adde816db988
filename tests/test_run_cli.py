"""`kobot run`, `kobot calibrate floor` and `kobot bench controller` from the command line."""

from __future__ import annotations

import json
import math

import pytest

from kobot.cli import main as cli
from kobot.cli.bench import bench_controller
from kobot.cli.floor_calibration import calibrate_floor, load_floor_file
from kobot.emulator.bridge import serve
from kobot.emulator.llc_board import FLOOR_BLACK_ADC, FLOOR_WHITE_ADC
from kobot.emulator.swarm import EmulatedSwarm, emulator_world_config
from kobot.protocol.client import LlcClient
from kobot.protocol.generated import llc_map
from kobot.protocol.transport import SMBusTransport


def test_emulated_run_prints_one_json_object_with_nas_every_10_s(capsys):
    rc = cli.main(["run", "--emulate", "--robots", "2", "--algo", "beeclust", "--duration", "20",
                   "--seed", "1", "--json"])
    assert rc == 0
    result = json.loads(capsys.readouterr().out)
    assert result["algo"] == "beeclust" and result["robots"] == 2
    assert result["duration_s"] == 20.0
    assert [t for t, _ in result["nas"]] == [10.0, 20.0]
    assert all(v in (0.0, 0.5, 1.0) for _, v in result["nas"])  # 2 robots: 0, 1 or 2 on the cue
    assert result["nas_final"] == result["nas"][-1][1]  # the last 10 % holds the last sample


def test_emulated_run_without_json_prints_nas_over_time(capsys):
    assert cli.main(["run", "--emulate", "--robots", "1", "--algo", "rla", "--duration",
                     "10"]) == 0
    out = capsys.readouterr().out
    assert "t =     10.0 s  NAS =" in out
    assert "mean NAS over the last 10 %" in out


LANDMARK_IDS = (10, 11, 12, 13, 14, 15)


@pytest.fixture
def seen(monkeypatch):
    """What `kobot run --emulate` handed the emulator: seen["world"], the emulated world."""
    from kobot.emulator import emulated_run

    seen = {}
    real = emulated_run.run_emulated

    def capture(algo, n_robots, world, **kw):
        seen["world"] = world
        return real(algo, n_robots, world=world, **kw)

    monkeypatch.setattr(emulated_run, "run_emulated", capture)
    return seen


def test_emulated_run_puts_the_given_landmark_ids_on_the_arenas_markers(seen, capsys):
    assert cli.main(["run", "--emulate", "--robots", "1", "--algo", "rla", "--duration", "10",
                     "--landmark-ids", ",".join(map(str, LANDMARK_IDS)), "--json"]) == 0
    assert tuple(lm.aruco_id for lm in seen["world"].landmark_list()) == LANDMARK_IDS


def test_emulated_run_gives_its_camera_the_given_range_and_keeps_the_ids(seen, capsys):
    assert cli.main(["run", "--emulate", "--robots", "1", "--algo", "rla", "--duration", "10",
                     "--camera-range-m", "0.3", "--landmark-ids", ",".join(map(str, LANDMARK_IDS)),
                     "--json"]) == 0
    assert seen["world"].camera_range_m == 0.3
    assert tuple(lm.aruco_id for lm in seen["world"].landmark_list()) == LANDMARK_IDS
    # without the option the emulated camera keeps the lab's 0.5 m
    assert cli.main(["run", "--emulate", "--robots", "1", "--algo", "rla", "--duration", "10",
                     "--json"]) == 0
    assert seen["world"].camera_range_m == 0.5


def test_emulated_rla_finds_landmarks_that_carry_the_given_ids(tmp_path, capsys):
    """The controllers look for the IDs the markers carry: landmarks are seen and learnt on."""
    logs = tmp_path / "logs"
    assert cli.main(["run", "--emulate", "--robots", "2", "--algo", "rla", "--duration", "120",
                     "--seed", "2", "--landmark-ids", ",".join(map(str, LANDMARK_IDS)),
                     "--log-dir", str(logs), "--json"]) == 0
    seen = set()
    for f in logs.iterdir():
        for line in f.read_text().splitlines():
            rec = json.loads(line)
            if rec.get("ok") and rec["landmark"] >= 0:   # event lines have no "ok"
                seen.add(rec["landmark"])
    assert seen  # landmark indices 0..5, found by their IDs 10..15


@pytest.mark.parametrize("argv, message", [
    (["--arena", "1.4by2.8"], "WIDTHxHEIGHT"),
    (["--cue-radius", "-1"], "> 0"),
    (["--w-max-s", "-5"], "w_max_s must be a positive number"),
])
def test_bad_emulation_options_are_refused_with_what_to_write(argv, message, capsys):
    try:
        rc = cli.main(["run", "--emulate", "--algo", "beeclust", "--duration", "10"] + argv)
    except SystemExit as exc:  # argparse's own refusal
        rc = exc.code
    assert rc == 2
    assert message in capsys.readouterr().err


def test_running_on_a_robot_without_a_config_says_how_to_make_one(tmp_path, capsys):
    rc = cli.main(["run", "--algo", "beeclust", "--config", str(tmp_path / "none.toml")])
    assert rc == 2
    assert "no such config file" in capsys.readouterr().err


def test_a_robot_id_that_disagrees_with_the_config_is_refused(tmp_path, capsys):
    config = tmp_path / "robot.toml"
    config.write_text('robot_id = 3\n[swarm]\nbroadcast_address = "127.255.255.255"\nkey_hex = "' + "0123456789abcdef" * 4 + '"\n')
    rc = cli.main(["run", "--algo", "beeclust", "--robot-id", "4", "--config", str(config)])
    assert rc == 2
    assert "--robot-id 4 disagrees with robot_id = 3" in capsys.readouterr().err


def test_floor_calibration_measures_black_and_white_and_the_board_keeps_them():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=3, poses=[(0.2, 0.3, 0.0)])
    robot = swarm.robots[0]
    llc = LlcClient(SMBusTransport(robot.bus))
    cue_x, cue_y = swarm.config.cue_centre_m

    def prompt(surface):
        # the emulated arena's floor is black away from the cue and white at its centre
        x, y = (0.2, 0.3) if surface == "black" else (cue_x, cue_y)
        from kobot.world import engine as W

        W.set_poses(swarm.world, swarm.config, [[x]], [[y]], [[0.0]])
        swarm.advance(0.1)  # the robot settles before the user confirms

    cal = calibrate_floor(llc, seconds=0.5, prompt=prompt, sleep=swarm.advance)
    assert all(abs(b - FLOOR_BLACK_ADC) < 20 for b in cal.floor_black), cal
    # the sensors sit 3 cm off the cue's centre, where the floor is just short of white
    assert all(FLOOR_WHITE_ADC <= w < FLOOR_WHITE_ADC + 150 for w in cal.floor_white), cal
    assert llc.read_block(llc_map.FloorCalibration) == cal


def test_calibrate_floor_cli_writes_the_board_and_keeps_a_copy(tmp_path, capsys):
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=0)
    copy = tmp_path / "floor.toml"
    with serve(swarm.robots[0].bus, "tcp") as bridge:
        rc = cli.main(["calibrate", "floor", "--serial", bridge.url,
                       "--config", str(tmp_path / "no-config.toml"), "--output", str(copy),
                       "--black-counts", "3500,3510,3520,3530",
                       "--white-counts", "300,310,320,330"])
    assert rc == 0, capsys.readouterr().err
    board = swarm.robots[0].llc  # what a read of the firmware core returns now
    assert board.get("floor_black") == (3500, 3510, 3520, 3530)
    assert board.get("floor_white") == (300, 310, 320, 330)
    assert load_floor_file(copy) == ((3500, 3510, 3520, 3530), (300, 310, 320, 330))


def test_swapped_black_and_white_are_refused():
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=0)
    llc = LlcClient(SMBusTransport(swarm.robots[0].bus))
    with pytest.raises(ValueError, match="black must read higher"):
        calibrate_floor(llc, black=(400,) * 4, white=(3600,) * 4)


def test_bench_controller_reports_the_controllers_own_cost_per_cycle():
    result = bench_controller(cycles=30)
    assert result["algo"] == "srla"
    assert 0 < result["cycle_s"] < result["gross_cycle_s"]  # the emulated boards' time is out
    assert math.isclose(result["cycle_s"] + result["emulator_share_s"], result["gross_cycle_s"])
