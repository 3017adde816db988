"""The report's section on SRLA over the infrared link (issue 26): each setting with
``sharing = "ir"`` against its Wi-Fi twin (the setting of the same arena, cue, swarm, behaviour,
world and run length), and the link's counts. :func:`derive_ir` computes every number from the
per-trial values in results.json; :func:`ir_section` only writes them down."""

from __future__ import annotations

import json

import numpy as np

from kobot.sim.experiment_file import ALONE, SHARING
from kobot.sim.stats import bootstrap_median_ci, bootstrap_stat_ci, mann_whitney_p

ALPHA_LEVEL = 0.05
_SEED_OFFSET = 26_026   # the section's own bootstrap stream (the other intervals stay put)


def _r(v, nd=4):
    return None if v is None else round(float(v), nd)


def _twin_key(s: dict) -> str:
    return json.dumps([s.get("arena"), s.get("cue_radius_m"), s.get("robots"), s.get("behaviour"),
                       s.get("world"), s.get("durations_s")], sort_keys=True)


def _median_diff(x, y, rng) -> dict:
    lo, hi = bootstrap_stat_ci([x, y], lambda a, b: np.median(a, axis=1) - np.median(b, axis=1), rng)
    return {"difference": _r(np.median(x) - np.median(y)), "ci": [_r(lo), _r(hi)],
            "p": _r(mann_whitney_p(x, y), 5)}


def _median(x, rng) -> dict:
    lo, hi = bootstrap_median_ci(x, rng)
    return {"median": _r(np.median(x)), "ci": [_r(lo), _r(hi)]}


def _link(ir: dict) -> dict:
    """Medians over trials of the link's counts, and the pooled rates."""
    tot = {k: int(np.sum(v)) for k, v in ir.items()}
    return {"medians": {k: _r(np.median(v), 1) for k, v in ir.items()}, "totals": tot,
            "completed_fraction": _r(tot["completed"] / tot["started"]) if tot["started"] else None,
            "dropped_fraction": _r(tot["dropped"] / tot["started"]) if tot["started"] else None,
            "frame_loss": _r(tot["frames_failed"] / tot["frames_sent"]) if tot["frames_sent"] else None}


def derive_ir(data: dict) -> list[dict]:
    """One row per IR setting that has a Wi-Fi twin running SRLA."""
    rng = np.random.Generator(np.random.PCG64(int(data["seed"]) + _SEED_OFFSET))
    twins = {_twin_key(s): s for s in data["settings"] if s.get("sharing", "wifi") == "wifi"}
    rows = []
    for s in data["settings"]:
        if s.get("sharing", "wifi") != "ir":
            continue
        w = twins.get(_twin_key(s))
        ir = next((a for a in s["algos"] if a["algo"] == SHARING), None)
        wifi = None if w is None else next((a for a in w["algos"] if a["algo"] == SHARING), None)
        if ir is None or wifi is None:
            continue
        rla = next((a for a in w["algos"] if a["algo"] == ALONE), None)
        x = np.asarray(ir["steady_trials"])
        y = np.asarray(wifi["steady_trials"])
        row = {"setting": s["name"], "wifi_setting": w["name"], "ratio": s.get("ratio"),
               "ir": _median(x, rng), "wifi": _median(y, rng),
               "ir_minus_wifi": _median_diff(x, y, rng),
               "merges_median": {"ir": ir.get("merges_median"), "wifi": wifi.get("merges_median")}}
        if rla is not None:
            z = np.asarray(rla["steady_trials"])
            row["rla"] = _median(z, rng)
            row["ir_minus_rla"] = _median_diff(x, z, rng)
            row["wifi_minus_rla"] = _median_diff(y, z, rng)
        if ir.get("ir_trials"):
            row["link"] = _link(ir["ir_trials"])
        rows.append(row)
    return rows


def _s(v, nd=3):
    return "–" if v is None else f"{v:+.{nd}f}"


def _f(v, nd=3):
    return "–" if v is None else f"{v:.{nd}f}"


def _verdict(d: dict, a: str, b: str) -> str:
    lo, hi = d["ci"]
    if lo > 0 and d["p"] < ALPHA_LEVEL:
        return f"{a} higher"
    if hi < 0 and d["p"] < ALPHA_LEVEL:
        return f"{b} higher"
    return "no difference shown"


def _med(m: dict) -> str:
    return f"{_f(m['median'])} [{_f(m['ci'][0])}, {_f(m['ci'][1])}]"


def _diff(d: dict) -> str:
    return f"{_s(d['difference'])} [{_s(d['ci'][0])}, {_s(d['ci'][1])}], p {d['p']:.4f}"


def ir_section(summary: dict) -> list[str]:
    rows = summary.get("ir_sharing") or []
    if not rows:
        return []
    L = ["", "## SRLA over the infrared link", "",
         ("Each setting run with `sharing = \"ir\"` beside its Wi-Fi twin (same arena, cue, swarm, "
          "parameters and length; RLA is the twin's). Over IR an exchange starts on the same "
          "meeting rule, carries both tables (8-bit codes, dense or visited entries only) one after "
          "the other at the link's guaranteed rate, counts time only while each robot sees the "
          "other in an RnB sector, and is dropped when the wait ends first (sim/irshare.py). "
          "Steady-state NAS per trial; medians over trials with 95 % bootstrap intervals; "
          "differences of medians with 95 % bootstrap intervals and Mann-Whitney p."), "",
         "| setting | SRLA-IR | SRLA-WiFi | RLA | SRLA-IR − SRLA-WiFi | verdict | SRLA-IR − RLA | verdict |",
         "|---|---|---|---|---|---|---|---|"]
    n_ir, n_wifi, n_none = 0, 0, 0
    for r in rows:
        d = r["ir_minus_wifi"]
        v = _verdict(d, "SRLA-IR", "SRLA-WiFi")
        n_ir += v == "SRLA-IR higher"
        n_wifi += v == "SRLA-WiFi higher"
        n_none += v == "no difference shown"
        rla = _med(r["rla"]) if "rla" in r else "–"
        dr = _diff(r["ir_minus_rla"]) if "ir_minus_rla" in r else "–"
        vr = _verdict(r["ir_minus_rla"], "SRLA-IR", "RLA") if "ir_minus_rla" in r else "–"
        L.append(f"| {r['setting']} | {_med(r['ir'])} | {_med(r['wifi'])} | {rla} | {_diff(d)} | "
                 f"{v} | {dr} | {vr} |")
    n = len(rows)
    L += ["", (f"Of {n} setting{'s' if n != 1 else ''}, SRLA over IR is higher in {n_ir}, SRLA over "
               f"Wi-Fi is higher in {n_wifi} (95 % interval of the difference of medians on one side "
               f"of 0 and p < {ALPHA_LEVEL}), and {n_none} show{'s' if n_none == 1 else ''} no "
               "difference.")]
    links = [r for r in rows if r.get("link")]
    if links:
        L += ["", ("The link, per setting (medians over trials of the per-trial counts; fractions "
                   "pooled over trials):"), "",
              "| setting | exchanges begun | completed | dropped (wait ended first) | tables across | frames sent | frames lost | Wi-Fi exchanges |",
              "|---|---|---|---|---|---|---|---|"]
        for r in links:
            m, k = r["link"]["medians"], r["link"]
            L.append(f"| {r['setting']} | {m['started']:g} | {m['completed']:g} "
                     f"({_f(k['completed_fraction'], 3)}) | {m['dropped']:g} "
                     f"({_f(k['dropped_fraction'], 3)}) | {m['tables_delivered']:g} | "
                     f"{m['frames_sent']:g} | {m['frames_failed']:g} ({_f(k['frame_loss'], 4)}) | "
                     f"{_f(r['merges_median']['wifi'], 0)} |")
    return L
