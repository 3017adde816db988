"""The report's section on SRLA over the IR link (sim/ir_report.py) and the experiment file's
``sharing`` key: every number computed from the per-trial values, and bad values refused."""

import numpy as np
import pytest

from kobot.sim.experiment_config import ExperimentConfigError, check_experiment
from kobot.sim.ir_report import derive_ir, ir_section


def _setting(name, sharing, algos, arena=(2.5, 5.0)):
    return {"name": name, "sharing": sharing, "arena": list(arena), "cue_radius_m": 0.7,
            "robots": 5, "behaviour": {}, "world": {}, "durations_s": [1000.0], "ratio": 0.12,
            "algos": [{"algo": a, "steady_trials": list(v), "merges_median": 10.0,
                       **({"ir_trials": ir} if ir else {})} for a, v, ir in algos]}


def _summary():
    rng = np.random.default_rng(0)
    wifi = rng.uniform(0.5, 0.7, 10)
    ir = rng.uniform(0.2, 0.3, 10)
    rla = rng.uniform(0.4, 0.5, 10)
    counts = {"started": [10] * 10, "completed": [9] * 10, "dropped": [1] * 10,
              "tables_delivered": [19] * 10, "frames_sent": [100] * 10, "frames_failed": [5] * 10}
    return {"seed": 3, "settings": [
        _setting("A", "wifi", [("srla", wifi, None), ("rla", rla, None)]),
        _setting("A, IR", "ir", [("srla", ir, counts)]),
        _setting("B, IR", "ir", [("srla", ir, counts)], arena=(5.0, 10.0)),   # no twin
    ]}, wifi, ir, rla


def test_each_ir_setting_is_set_against_its_wifi_twin_with_medians_and_intervals():
    summary, wifi, ir, rla = _summary()
    rows = derive_ir(summary)
    assert [r["setting"] for r in rows] == ["A, IR"]
    r = rows[0]
    d = r["ir_minus_wifi"]
    assert d["difference"] == pytest.approx(np.median(ir) - np.median(wifi), abs=1e-4)
    assert d["ci"][1] < 0 and d["p"] < 0.05
    assert r["ir_minus_rla"]["difference"] == pytest.approx(np.median(ir) - np.median(rla), abs=1e-4)
    lo, hi = r["wifi"]["ci"]
    assert lo <= r["wifi"]["median"] <= hi
    assert r["link"]["frame_loss"] == 0.05 and r["link"]["dropped_fraction"] == 0.1
    assert derive_ir(summary) == rows   # seeded: the same numbers every time


def test_the_section_says_only_what_the_rows_hold():
    summary, *_ = _summary()
    summary["ir_sharing"] = derive_ir(summary)
    text = "\n".join(ir_section(summary))
    assert "| A, IR |" in text and "SRLA-WiFi higher" in text
    assert "Of 1 setting, SRLA over IR is higher in 0, SRLA over Wi-Fi is higher in 1" in text
    assert ir_section({"settings": []}) == []


@pytest.mark.parametrize("extra, message", [
    ({"sharing": "radio"}, "sharing = 'radio' is not allowed: one of wifi, ir"),
    ({"sharing": "ir", "algos": ["rla"]}, "a setting that runs srla"),
])
def test_a_bad_sharing_in_an_experiment_file_is_refused_naming_the_key(extra, message):
    s = {"name": "x", "arena": [2.5, 5.0], "cue_radius_m": 0.7, "robots": 5, "algos": ["srla"]}
    with pytest.raises(ExperimentConfigError, match=message):
        check_experiment({"experiment": {}, "setting": [{**s, **extra}]}, "f.toml")
