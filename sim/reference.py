"""Agreement tables between the thesis' own simulator (github arash-sadeghi/RLA) and this engine.

``scripts/reference_sim.py`` runs both sides at the settings of ``experiments/reference.toml``
and stores per-run NAS series (robots on the cue per 10-s sample) under ``raw/<setting>/<algo>/``:
``ref_seed_<n>.json`` (one reference run each; ``.failed.json`` for a run that crashed) and
``ours.json`` (this engine's trials). This module turns them into the tables, from the data alone.

Per run: the whole-run mean NAS and the last-half mean NAS (the samples from the middle of the run
on). Per side: the median over runs with its percentile-bootstrap 95 % interval. Between the
sides: the difference of medians (ours − reference) with its bootstrap interval (each side
resampled within itself), and, where a setting has both RLA and SRLA, the SRLA − RLA gap of each
side (difference of medians) and the interval of the difference of the gaps. A row *agrees* when
the interval of its difference contains 0 or lies within ±``TOLERANCE`` (issue 19).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from kobot.sim.stats import bootstrap_median_ci, bootstrap_stat_ci

TOLERANCE = 0.03
#: fewer runs than this on either side: the row is shown, marked preliminary, and not counted
MIN_RUNS = 10
METRICS = ("whole_run", "last_half")
N_BOOT = 10_000


def run_metrics(on_cue_counts, robots: int) -> dict[str, float]:
    """Whole-run and last-half mean NAS of one run from its on-cue counts."""
    nas = np.asarray(on_cue_counts, dtype=np.float64) / float(robots)
    if nas.size == 0:
        raise ValueError("a run with no NAS samples")
    return {"whole_run": float(nas.mean()), "last_half": float(nas[nas.size // 2:].mean())}


def agrees(ci: tuple[float, float], tol: float = TOLERANCE) -> bool:
    lo, hi = ci
    return bool(lo <= 0.0 <= hi or (lo >= -tol and hi <= tol))


def _median_diff(a, b):
    return np.median(a, axis=1) - np.median(b, axis=1)


def _gap_diff(ours_s, ours_r, ref_s, ref_r):
    return _median_diff(ours_s, ours_r) - _median_diff(ref_s, ref_r)


def load_side(directory: Path, until_s: float | None = None) -> dict:
    """Per-run metrics of both sides in one ``raw/<setting>/<algo>`` directory."""
    ref, failed, cpu = [], [], 0.0
    for f in sorted(directory.glob("ref_seed_*.json"), key=lambda p: p.name):
        rec = json.loads(f.read_text())
        if f.name.endswith(".failed.json"):
            failed.append({"seed": rec["seed"], "error": rec.get("error", "")})
            continue
        counts = _cut(rec["on_cue_counts"], rec.get("nas_period_s", 10.0), until_s)
        ref.append(dict(seed=rec["seed"], **run_metrics(counts, rec["robots"])))
        cpu += float(rec.get("cpu_s", 0.0))
    ours = []
    ours_info = {}
    f = directory / "ours.json"
    if f.exists():
        rec = json.loads(f.read_text())
        for k, counts in enumerate(rec["on_cue_counts"]):
            ours.append(dict(trial=k, **run_metrics(_cut(counts, rec["nas_period_s"], until_s),
                                                    rec["robots"])))
        ours_info = {k: rec[k] for k in ("profile", "command", "seed", "wall_s", "project_commit")
                     if k in rec}
    return {"ref": ref, "ref_failed": failed, "ref_cpu_s": round(cpu, 1), "ours": ours,
            "ours_info": ours_info}


def _cut(counts, period_s: float, until_s: float | None):
    if until_s is None:
        return counts
    return counts[:round(until_s / period_s)]


def _side_stats(values, rng) -> dict:
    return {"n": len(values), "median": float(np.median(values)),
            "ci": list(bootstrap_median_ci(values, rng, N_BOOT))}


def build_tables(cfg: dict, raw_dir: Path, seed: int = 1) -> dict:
    """The agreement tables (a JSON-able dict) from the raw runs of every setting in ``cfg``."""
    rng = np.random.default_rng(seed)
    rows, gaps, failures, views = [], [], [], []
    for s in cfg["setting"]:
        windows = [None] + [float(t) for t in s.get("also_at_s", [])]
        for until in windows:
            view = s["id"] if until is None else f"{s['id']} @ {until:g} s"
            length = s["duration_s"] if until is None else until
            per_algo = {}
            for algo in s["algos"]:
                side = load_side(raw_dir / s["id"] / algo, until)
                per_algo[algo] = side
                if until is None and side["ref_failed"]:
                    failures.append({"setting": s["id"], "algo": algo,
                                     "runs": len(side["ref_failed"]),
                                     "error": side["ref_failed"][0]["error"]})
                if not side["ref"]:
                    continue
                for m in METRICS:
                    ref_v = [r[m] for r in side["ref"]]
                    row = {"setting": view, "commit": s["commit"], "params": s["params"],
                           "profile": s.get("profile", ""), "algo": algo, "metric": m,
                           "duration_s": length, "ref": _side_stats(ref_v, rng),
                           "ref_runs": [round(v, 4) for v in ref_v]}
                    if side["ours"]:
                        ours_v = [r[m] for r in side["ours"]]
                        ci = bootstrap_stat_ci([ours_v, ref_v], _median_diff, rng, N_BOOT)
                        row.update(ours=_side_stats(ours_v, rng),
                                   ours_runs=[round(v, 4) for v in ours_v],
                                   diff=float(np.median(ours_v) - np.median(ref_v)),
                                   diff_ci=list(ci), agrees=agrees(ci),
                                   preliminary=min(len(ours_v), len(ref_v)) < MIN_RUNS)
                    rows.append(row)
            r_, s_ = per_algo.get("rla"), per_algo.get("srla")
            if r_ and s_ and r_["ref"] and s_["ref"]:
                for m in METRICS:
                    rr, rs = [x[m] for x in r_["ref"]], [x[m] for x in s_["ref"]]
                    gap = {"setting": view, "profile": s.get("profile", ""), "metric": m,
                           "duration_s": length,
                           "ref_gap": float(np.median(rs) - np.median(rr)),
                           "ref_gap_ci": list(bootstrap_stat_ci([rs, rr], _median_diff, rng, N_BOOT))}
                    if r_["ours"] and s_["ours"]:
                        orr, ors = [x[m] for x in r_["ours"]], [x[m] for x in s_["ours"]]
                        ci = bootstrap_stat_ci([ors, orr, rs, rr], _gap_diff, rng, N_BOOT)
                        gap.update(ours_gap=float(np.median(ors) - np.median(orr)),
                                   ours_gap_ci=list(bootstrap_stat_ci([ors, orr], _median_diff,
                                                                      rng, N_BOOT)),
                                   diff=float((np.median(ors) - np.median(orr))
                                              - (np.median(rs) - np.median(rr))),
                                   diff_ci=list(ci), agrees=agrees(ci),
                                   preliminary=min(len(rr), len(rs), len(orr), len(ors)) < MIN_RUNS)
                    gaps.append(gap)
            if until is None:
                views.append({"setting": s["id"], "commit": s["commit"], "params": s["params"],
                              "profile": s.get("profile", ""), "arena_m": s.get("arena_m"),
                              "robots": s.get("robots"), "cue_radius_m": s.get("cue_radius_m"),
                              "duration_s": s["duration_s"],
                              "ref_cpu_s": round(sum(v["ref_cpu_s"] for v in per_algo.values()), 1),
                              "ref_runs": {a: len(v["ref"]) for a, v in per_algo.items()},
                              "ref_failed_runs": {a: len(v["ref_failed"]) for a, v in per_algo.items()},
                              "ours_trials": {a: len(v["ours"]) for a, v in per_algo.items()},
                              "ours": {a: v["ours_info"] for a, v in per_algo.items() if v["ours_info"]}})
    return {"tolerance": TOLERANCE, "bootstrap": {"n": N_BOOT, "seed": seed, "level": 0.95},
            "settings": views, "rows": rows, "gaps": gaps, "failures": failures}


def _ci(c) -> str:
    return f"[{c[0]:+.3f}, {c[1]:+.3f}]"


def _med(side: dict) -> str:
    return f"{side['median']:.3f} [{side['ci'][0]:.3f}, {side['ci'][1]:.3f}] (n {side['n']})"


def _yes(row) -> str:
    if "agrees" not in row:
        return "– (no run of ours)"
    verdict = "yes" if row["agrees"] else "**no**"
    return verdict + (f" (preliminary: < {MIN_RUNS} runs)" if row.get("preliminary") else "")


def render_markdown(t: dict) -> str:
    """The README of the results directory, from the tables alone."""
    tol = t["tolerance"]
    L = ["# Agreement with the thesis' own simulator (github arash-sadeghi/RLA)", "",
         ("Generated by `scripts/reference_sim.py table` from `agreement.json` (rebuilt from the "
         "per-run series under `raw/`). Reference: the simulator's code unmodified, run by "
         "`scripts/reference_sim.py run` with only arena, robots, cue radius, length, seed, method "
         "and `communicate` set (output-only flags off; at 03d9b2e its NAS logging fixed at run "
         "time). Ours: this engine with the setting's profile. Per run: mean NAS over the whole "
         "run and over its last half; per side the median over runs with its bootstrap 95 % "
         f"interval ({t['bootstrap']['n']} resamples, seed {t['bootstrap']['seed']}); "
         "*ours − ref* is the difference of medians with its bootstrap interval. A row agrees "
         f"when that interval contains 0 or lies within ±{tol:g}."), "",
         ("What the rows say about the rules (the rules found by them, the rows that still differ "
          "and why) is written by hand in [NOTES.md](NOTES.md); the rule table is "
          "docs/design/fidelity.md."), "", "## Settings", "",
         "| setting | commit | params | arena, robots, cue | length | reference runs (failed) | profile (ours), trials | reference CPU |",
         "|---|---|---|---|---|---|---|---|"]
    for v in t["settings"]:
        geo = ("its own" if v["arena_m"] is None else
               f"{v['arena_m'][0]:g} × {v['arena_m'][1]:g} m, {v['robots']}, r {v['cue_radius_m']:g} m")
        runs = ", ".join(f"{a} {n} ({v['ref_failed_runs'][a]})" for a, n in v["ref_runs"].items())
        ours = ", ".join(f"{a} {n}" for a, n in v["ours_trials"].items())
        L.append(f"| {v['setting']} | {v['commit']} | {v['params']} | {geo} | {v['duration_s']:,} s "
                 f"| {runs} | {v['profile']}: {ours} | {v['ref_cpu_s']:,.0f} s |")
    total = sum(v["ref_cpu_s"] for v in t["settings"])
    L += ["", f"Reference CPU time over all stored runs: {total:,.0f} s.", ""]
    for m, title in (("whole_run", "whole-run mean NAS"), ("last_half", "last-half mean NAS")):
        L += [f"## Levels: {title}", "",
              "| setting | algo | reference median [95 % CI] | ours median [95 % CI] | ours − ref [95 % CI] | agrees |",
              "|---|---|---|---|---|---|"]
        for r in t["rows"]:
            if r["metric"] != m:
                continue
            ours = _med(r["ours"]) if "ours" in r else "–"
            diff = f"{r['diff']:+.3f} {_ci(r['diff_ci'])}" if "diff" in r else "–"
            L.append(f"| {r['setting']} | {r['algo']} | {_med(r['ref'])} | {ours} | {diff} | {_yes(r)} |")
        L.append("")
    if t["gaps"]:
        L += ["## SRLA − RLA gap (difference of medians)", "",
              "| setting | metric | reference gap [95 % CI] | ours gap [95 % CI] | ours − ref [95 % CI] | agrees |",
              "|---|---|---|---|---|---|"]
        for g in t["gaps"]:
            ours = f"{g['ours_gap']:+.3f} {_ci(g['ours_gap_ci'])}" if "ours_gap" in g else "–"
            diff = f"{g['diff']:+.3f} {_ci(g['diff_ci'])}" if "diff" in g else "–"
            L.append(f"| {g['setting']} | {g['metric'].replace('_', ' ')} | {g['ref_gap']:+.3f} "
                     f"{_ci(g['ref_gap_ci'])} | {ours} | {diff} | {_yes(g)} |")
        L.append("")
    compared = [r for r in t["rows"] + t["gaps"] if "agrees" in r and not r.get("preliminary")]
    if compared:
        n_ok = sum(1 for r in compared if r["agrees"])
        L += [(f"{n_ok} of {len(compared)} compared rows with at least {MIN_RUNS} runs a side agree "
              "(levels and gaps, both metrics)."), ""]
    n_pre = sum(1 for r in t["rows"] + t["gaps"] if r.get("preliminary"))
    if n_pre:
        L += [f"{n_pre} rows are preliminary (fewer than {MIN_RUNS} runs on a side) and not counted.", ""]
    if t["failures"]:
        L += ["## Reference runs that crashed", "", "| setting | algo | runs | error (last lines) |",
              "|---|---|---|---|"]
        for f in t["failures"]:
            err = f["error"].replace("|", "/")[-160:]
            L.append(f"| {f['setting']} | {f['algo']} | {f['runs']} | {err} |")
        L.append("")
    return "\n".join(L)


def write_csv(t: dict, path: Path) -> None:
    """One line per level row and per gap row."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["kind", "setting", "algo", "metric", "duration_s", "ref_n", "ref_median",
                    "ref_ci_lo", "ref_ci_hi", "ours_n", "ours_median", "ours_ci_lo", "ours_ci_hi",
                    "diff", "diff_ci_lo", "diff_ci_hi", "agrees"])
        for r in t["rows"]:
            o = r.get("ours")
            w.writerow(["level", r["setting"], r["algo"], r["metric"], r["duration_s"],
                        r["ref"]["n"], f"{r['ref']['median']:.4f}", f"{r['ref']['ci'][0]:.4f}",
                        f"{r['ref']['ci'][1]:.4f}",
                        o["n"] if o else "", f"{o['median']:.4f}" if o else "",
                        f"{o['ci'][0]:.4f}" if o else "", f"{o['ci'][1]:.4f}" if o else "",
                        f"{r['diff']:.4f}" if o else "", f"{r['diff_ci'][0]:.4f}" if o else "",
                        f"{r['diff_ci'][1]:.4f}" if o else "", r.get("agrees", "")])
        for g in t["gaps"]:
            has = "ours_gap" in g
            w.writerow(["gap_srla_minus_rla", g["setting"], "srla-rla", g["metric"], g["duration_s"],
                        "", f"{g['ref_gap']:.4f}", f"{g['ref_gap_ci'][0]:.4f}",
                        f"{g['ref_gap_ci'][1]:.4f}", "",
                        f"{g['ours_gap']:.4f}" if has else "",
                        f"{g['ours_gap_ci'][0]:.4f}" if has else "",
                        f"{g['ours_gap_ci'][1]:.4f}" if has else "",
                        f"{g['diff']:.4f}" if has else "", f"{g['diff_ci'][0]:.4f}" if has else "",
                        f"{g['diff_ci'][1]:.4f}" if has else "", g.get("agrees", "")])
