"""Every statistic of an experiment's report, derived from the per-trial values of its
results.json (:func:`derive`), and the raw part of a stored results.json (:func:`raw_part`)
that ``kobot experiment --check`` derives again."""

from __future__ import annotations

import json

import numpy as np

from kobot.controller.behaviours.algorithms import thesis_order
from kobot.sim.experiment_file import ALONE, SHARING, is_main_comparison
from kobot.sim.ir_report import derive_ir
from kobot.sim.stats import bootstrap_diff_ci, bootstrap_mean_ci, mann_whitney_p, trend


def _r(v, nd=4):
    return None if v is None else round(float(v), nd)


def _derive_drift_and_learning(a: dict, rng: np.random.Generator, tolerance: float) -> None:
    """A row's drift (last quarter - third quarter, per trial; mean over trials with its
    bootstrap 95 % interval), whether it is flat, and the median learning counts."""
    for key, trials in (("q_updates_median", "q_updates_per_robot_trials"),
                        ("actions_median", "actions_per_robot_trials")):
        a[key] = _r(np.median(a[trials]), 3) if a.get(trials) else None
    if a.get("third_quarter_trials") is None:  # a run of fewer than 4 samples
        a["drift"], a["drift_ci"], a["level"], a["flat"] = None, [None, None], None, False
        return
    third = np.asarray(a["third_quarter_trials"], dtype=np.float64)
    last = np.asarray(a["last_quarter_trials"], dtype=np.float64)
    d = last - third
    lo, hi = bootstrap_mean_ci(d, rng)
    level = float(last.mean())
    a["drift"], a["drift_ci"], a["level"] = _r(d.mean()), [_r(lo), _r(hi)], _r(level)
    band = tolerance * abs(level)
    a["flat"] = bool(level > 0 and -band <= lo and hi <= band)


def _degenerate(x: dict, y: dict) -> dict | None:
    """Why a comparison of two learning algorithms cannot show anything, or None: their trials
    are the very same runs (every trial's NAS series equal), and/or no robot of one of them
    learned anything (no Q-table update in any trial)."""
    dx, dy = x.get("nas_digest_trials"), y.get("nas_digest_trials")
    same = int(sum(p == q for p, q in zip(dx or [], dy or [])))
    identical = bool(dx) and dx == dy
    unlearned = [a["algo"] for a in (x, y)
                 if a.get("q_updates_per_robot_trials") and max(a["q_updates_per_robot_trials"]) == 0]
    if not identical and not unlearned:
        return None
    return {"identical_trials": same, "trials": len(dx or []), "identical": identical,
            "no_learning": unlearned}


def derive(data: dict) -> dict:
    """Every statistic of the report, from the per-trial values in ``data`` (deterministic:
    the bootstrap is seeded from the experiment's seed)."""
    out = _derive_settings(data)
    out["ir_sharing"] = derive_ir(out)   # SRLA over IR against its Wi-Fi twins (sim/ir_report.py)
    return out


def _derive_settings(data: dict) -> dict:
    """The per-setting statistics and the trend of SRLA - RLA."""
    out = json.loads(json.dumps(data))  # a deep copy that stays JSON
    rng = np.random.Generator(np.random.PCG64(int(data["seed"]) + 12_345))
    frac = float(data["settled_before_fraction"])
    v3 = int(data.get("version", 2)) >= 3
    # its own stream, so the comparisons' intervals do not depend on whether drift is computed
    drift_rng = np.random.Generator(np.random.PCG64(int(data["seed"]) + 54_321))
    half_rng = np.random.Generator(np.random.PCG64(int(data["seed"]) + 77_777))
    diffs = []
    for s in out["settings"]:
        by = {a["algo"]: a for a in s["algos"]}
        for a in s["algos"]:
            if v3:
                _derive_drift_and_learning(a, drift_rng, float(data["flat_tolerance"]))
            v = np.asarray(a["steady_trials"])
            q1, med, q3 = np.quantile(v, [0.25, 0.5, 0.75])
            a["steady_median"], a["steady_q1"], a["steady_q3"] = _r(med), _r(q1), _r(q3)
            a["steady_mean"] = _r(v.mean())
            a["nas_mean_median"] = _r(np.median(a["mean_trials"]))
            if a.get("last_half_trials"):
                a["nas_last_half_median"] = _r(np.median(a["last_half_trials"]))
            ss = a["steady_state_s"]
            a["settled"] = ss is not None and ss <= frac * a["duration_s"]
            th = s["thesis"].get(a["algo"])
            a["thesis"] = th
        comps = []
        order = thesis_order(by)  # best first, as the thesis ranks them
        pairs = [(order[i], order[j]) for i in range(len(order)) for j in range(i + 1, len(order))]
        for hi, lo in pairs:
            if hi in by and lo in by:
                x = np.asarray(by[hi]["steady_trials"])
                y = np.asarray(by[lo]["steady_trials"])
                ci = bootstrap_diff_ci(x, y, rng)
                xm = np.asarray(by[hi]["mean_trials"])
                ym = np.asarray(by[lo]["mean_trials"])
                cim = bootstrap_diff_ci(xm, ym, rng)
                comps.append({"a": hi, "b": lo, "difference": _r(x.mean() - y.mean()),
                              "ci": [_r(ci[0]), _r(ci[1])], "p": _r(mann_whitney_p(x, y), 5),
                              "n": [int(x.size), int(y.size)],
                              "mean_difference": _r(xm.mean() - ym.mean()),
                              "mean_ci": [_r(cim[0]), _r(cim[1])],
                              "mean_p": _r(mann_whitney_p(xm, ym), 5)})
                if v3 and is_main_comparison(comps[-1]):
                    comps[-1]["degenerate"] = _degenerate(by[hi], by[lo])
        if (SHARING in by and ALONE in by and by[SHARING].get("last_half_trials")
                and by[ALONE].get("last_half_trials")):
            # the last half's means (their own bootstrap stream: the other intervals stay put)
            x = np.asarray(by[SHARING]["last_half_trials"])
            y = np.asarray(by[ALONE]["last_half_trials"])
            ci = bootstrap_diff_ci(x, y, half_rng)
            s["last_half_gap"] = {"difference": _r(x.mean() - y.mean()), "ci": [_r(ci[0]), _r(ci[1])],
                                  "p": _r(mann_whitney_p(x, y), 5)}
        s["comparisons"] = comps
        if SHARING in by and ALONE in by:
            diffs.append(s)
    # A setting that two series share (e.g. 5x10 m, r 0.7 m is in the cue-0.7 series and the
    # ratio-0.03 series) is one run: it is shown under both names but counted once.
    seen: dict[str, str] = {}
    for s in diffs:
        key = json.dumps([s.get("arena"), s.get("cue_radius_m"), s.get("robots"),
                          s.get("behaviour"), s.get("world"),
                          [a["steady_trials"] for a in s["algos"]]], sort_keys=True)
        if key in seen:
            s["same_as"] = seen[key]
        else:
            seen[key] = s["name"]
    kin = [s for s in diffs if s.get("trend", True) and "same_as" not in s]
    if len(kin) >= 3:
        out["trend"] = trend([s["ratio"] for s in kin],
                             [next(a for a in s["algos"] if a["algo"] == SHARING)["steady_trials"] for s in kin],
                             [next(a for a in s["algos"] if a["algo"] == ALONE)["steady_trials"] for s in kin],
                             rng)
        out["trend"] = {k: (_r(v, 4) if isinstance(v, float) else
                            ([_r(x, 4) for x in v] if isinstance(v, list) else v))
                        for k, v in out["trend"].items()}
    else:
        out["trend"] = None
    return out


_DERIVED_ALGO_KEYS = ("steady_median", "steady_q1", "steady_q3", "steady_mean", "nas_mean_median",
                      "nas_last_half_median",
                      "settled", "thesis", "drift", "drift_ci", "level", "flat", "q_updates_median",
                      "actions_median")


def raw_part(stored: dict) -> dict:
    raw = json.loads(json.dumps(stored))
    raw.pop("trend", None)
    raw.pop("ir_sharing", None)
    for s in raw["settings"]:
        s.pop("comparisons", None)
        s.pop("last_half_gap", None)
        for a in s["algos"]:
            for k in _DERIVED_ALGO_KEYS:
                a.pop(k, None)
    return raw
