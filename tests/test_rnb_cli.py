"""`kobot rnb id` / `kobot rnb set-id N` against an emulated robot served on a TCP bridge, and
`kobot run` writing the config's robot ID to a board that forgot it."""

from __future__ import annotations

import pytest

from kobot.cli.main import main
from kobot.cli.run_robot import _check_rnb_id
from kobot.emulator.bridge import serve
from kobot.emulator.swarm import EmulatedSwarm, emulator_world_config
from kobot.protocol.client import RnbClient
from kobot.protocol.generated import rnb_map
from kobot.protocol.transport import SMBusTransport


@pytest.fixture
def served():
    swarm = EmulatedSwarm(2, emulator_world_config(), seed=1)
    bridge = serve(swarm.robots[1].bus, "tcp")
    yield swarm, bridge.url
    bridge.close()


def test_rnb_id_prints_the_id_the_board_sends(served, tmp_path, capsys):
    swarm, url = served
    assert main(["rnb", "id", "--serial", url, "--config", str(tmp_path / "none.toml")]) == 0
    assert capsys.readouterr().out.strip() == str(swarm.robots[1].robot_id) == "2"


def test_rnb_set_id_changes_what_the_board_sends_and_what_the_others_see(served, tmp_path,
                                                                          capsys):
    swarm, url = served
    assert main(["rnb", "set-id", "42", "--serial", url, "--config",
                 str(tmp_path / "none.toml")]) == 0
    assert "now sends robot ID 42 (until it resets)" in capsys.readouterr().out
    assert swarm.robots[1].rnb.get("robot_id") == 42  # the emulated board's register
    assert main(["rnb", "id", "--serial", url, "--config", str(tmp_path / "none.toml")]) == 0
    assert capsys.readouterr().out.strip() == "42"


def test_set_id_warns_when_the_config_says_otherwise(served, tmp_path, capsys):
    _, url = served
    cfg = tmp_path / "robot.toml"
    cfg.write_text('robot_id = 5\n[swarm]\nbroadcast_address = "127.255.255.255"\nkey_hex = '
                   '"3f1c9a27d84e6b05c2f7a91e3d48b6c0e5a2f7d19b3c8e4a6f0d2b7c9e1a5f38"\n')
    assert main(["rnb", "set-id", "9", "--serial", url, "--config", str(cfg)]) == 0
    assert "says robot_id = 5" in capsys.readouterr().err


def test_run_writes_the_config_id_to_a_board_that_forgot_it():
    """The RnB board starts at ID 0 after a reset; `kobot run` sets the config's ID at start."""
    swarm = EmulatedSwarm(1, emulator_world_config(), seed=1)
    rnb = RnbClient(SMBusTransport(swarm.robots[0].bus))
    rnb.configure(robot_id=0)
    _check_rnb_id(rnb, 7, "srla")
    assert rnb.read_block(rnb_map.Config).robot_id == 7
    assert swarm.robots[0].rnb.get("robot_id") == 7
