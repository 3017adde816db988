"""The virtual bus's one-call transfer to an emulated board is the general path, only faster:
an emulated swarm with every bus and board fault gives the same run either way."""

from __future__ import annotations

import json

from kobot.emulator.board_base import EmulatedBoard
from kobot.emulator.emulated_run import run_emulated
from kobot.emulator.faults import FaultConfig

FAULTS = FaultConfig(nak_rate=0.02, bit_flip_rate=0.02, drop_write_rate=0.02, delay_rate=0.01,
                     delay_s=0.05, board_reset_per_s=1 / 30, stuck_encoder_per_s=1 / 30,
                     noise_burst_per_s=1 / 30, stop_answering_per_s=1 / 100,
                     dead_sensor_per_s=1 / 30, link_drop_per_s=1 / 100)


def _run(tmp_path, name):
    poses = {}
    result = run_emulated("srla", 3, duration_s=20.0, seed=5, faults=FAULTS,
                          state_dir=tmp_path / name, on_swarm=lambda s: poses.update(swarm=s))
    d = result.as_dict()
    d["poses"] = poses["swarm"].poses().round(9).tolist()
    d["transactions"] = [r.bus.transactions for r in poses["swarm"].robots]
    return json.dumps(d, sort_keys=True), d


def test_one_call_transfers_give_the_run_the_general_path_gives(tmp_path, monkeypatch):
    fast, d = _run(tmp_path, "fast")
    assert d["faults_injected"]["bit_flip"] and d["faults_injected"]["drop_write"]
    assert d["faults_injected"]["nak"] and d["faults_injected"]["delay"]
    monkeypatch.delattr(EmulatedBoard, "transfer")  # every transaction takes the general path
    general, _ = _run(tmp_path, "general")
    assert fast == general
