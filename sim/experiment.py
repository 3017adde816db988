"""`kobot experiment FILE --out DIR`: run a scenario file and write its figures and report;
`kobot experiment --check DIR`: re-derive a written report from its results.json.

Writes into DIR:
- ``nas_<setting>.csv``: time, and per algorithm the moving-averaged median, Q1 and Q3 over
  trials (every ``CSV_EVERY``-th sample, to keep committed results small);
- ``nas_curves.png``: the thesis-style plot, one panel per setting, one colour per algorithm (a
  dotted line where a run was continued to a longer duration);
- ``nas_boxplots.png``: box plots of every trial's steady-state NAS, per setting and algorithm;
- ``srla_minus_rla.png``: SRLA - RLA with its 95 % interval against the cue-to-arena ratio;
- ``arena.png``: the arena of one run with the robots' trajectories;

(the figures are slide-sized unless ``figure_size="column"``; ``kobot experiment --replot DIR``
redraws the first three from the files below without simulating: :func:`kobot.sim.plots.rerender`)
- ``results.json``: every number the report states, with the per-trial values they come from;
- ``report.md``: generated from results.json alone (``render_report``), so ``--check`` can
  rebuild it and compare.

Every sentence of the report whose claim depends on the numbers is computed from them.

The run goes on until it settles (:func:`run_until_settled`): after the first pass, every setting
(``extend = true``, the default) with a row that is neither settled nor flat, and shorter than
``max_duration_s``, is continued to ``EXTEND_FACTOR`` times its duration (capped), all its
algorithms alike, until no setting qualifies. Continued runs are the runs at the longer duration
bit for bit (``simulate(..., resume=...)``). A setup that several settings hold runs once.

results.json version 3 adds, per row, the final duration and the durations before it, the
third- and last-quarter mean NAS of every trial (drift), each trial's NAS fingerprint (identical
runs) and the Q-table updates and actions started per robot (degenerate comparisons); version 2
files are still checked and rendered as they were written.
"""

from __future__ import annotations

import csv
import hashlib
import json
import platform
import shlex
import sys
import time
from pathlib import Path

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from kobot.sim.derive import derive, raw_part
from kobot.sim.experiment_config import check_experiment
from kobot.sim.experiment_file import SHARING, Experiment, load_experiment, setups_for
from kobot.sim.irshare import IRC_NAMES
from kobot.sim.metrics import moving_average, nas_final, quarter_means, steady_state_index
from kobot.sim.provenance import project_commit
from kobot.sim.report import deviations_for, profile_source, render_report

CSV_EVERY = 10
#: a row is flat when the 95 % interval of its drift lies within +-this fraction of its level
FLAT_TOLERANCE = 0.05
#: an unsettled, not flat row's setting runs on to this many times its duration (capped)
EXTEND_FACTOR = 2.0
RESULTS_VERSION = 3
#: versions --check re-derives (a version-2 report renders as it was written)
READABLE_VERSIONS = (2, 3)


def run_file(path: Path, out: Path, *, workers: int = 2, dask_scheduler: str | None = None,
             engine: str = "numba", trials: int | None = None, duration_s: float | None = None,
             progress: bool = True, profile: str | None = None,
             series: list[str] | None = None, max_duration_s: float | None = None,
             figure_size: str = "slide") -> dict:
    from kobot.sim import (
        plots,  # imported now: a long run must not meet a changed module at its end
    )

    try:
        raw = tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"{path}: cannot read the experiment file: {exc}") from None
    check_experiment(raw, path)
    if "agreement" in raw:  # batch simulator vs full stack (sim/agreement.py)
        from kobot.sim.agreement import run_agreement

        rows = run_agreement(raw["agreement"], Path(out))
        print(f"kobot experiment: {len(rows)} agreement comparisons; wrote {out}/report.md")
        return {"agreement": rows}
    exp = _with_overrides(load_experiment(path), trials, duration_s, max_duration_s, profile,
                          series)
    from kobot.sim.profiles import load_profile

    prof = load_profile(exp.profile)  # fail early, with the profile's own message
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    per_setting = setups_for(exp)
    t0 = time.perf_counter()
    by_setting, batches, history = run_until_settled(
        exp, per_setting, engine=engine, workers=workers, dask_scheduler=dask_scheduler,
        progress=progress)
    wall = time.perf_counter() - t0
    data = collect(exp, by_setting, history)
    data["profile"] = prof.name
    data["profile_file"] = _relative(prof.path)
    data["profile_source"] = profile_source(prof.path)
    data["run"] = {
        "wall_s": round(wall, 1), "robot_steps": int(sum(b.robot_steps for b in batches)),
        "workers": workers, "engine": engine,
        "machine": f"{platform.machine()}, {platform.python_implementation()} "
                   f"{platform.python_version()}",
        "command": f"kobot experiment {_relative(exp.path)} --profile {prof.name}"
                   + (f" --trials {trials}" if trials is not None else "")
                   + (f" --duration {duration_s:g}" if duration_s is not None else "")
                   + (f" --max-duration {max_duration_s:g}" if max_duration_s is not None else "")
                   # last: merge_dirs cuts the command at the first --series
                   + "".join(f" --series {shlex.quote(name)}" for name in (series or []))}
    data["run"]["robot_steps_per_s"] = round(data["run"]["robot_steps"] / max(wall, 1e-9), 0)
    commit = project_commit()
    if commit is not None:
        data["run"]["commit"] = commit
    data["deviations"] = deviations_for(prof.name)
    summary = derive(data)
    # the data first: a figure that fails must not lose a long run
    (out / "results.json").write_text(json.dumps(summary, indent=1) + "\n")
    (out / "report.md").write_text(render_report(summary))
    for s, bs in zip(exp.settings, by_setting):
        _write_csv(out / f"nas_{s.slug}.csv", bs)
    try:
        plots.nas_curves(out / "nas_curves.png", exp, by_setting, history, size=figure_size)
        plots.box_plots(out / "nas_boxplots.png", summary, size=figure_size)
        plots.difference_plot(out / "srla_minus_rla.png", summary, size=figure_size)
        trace_setting = next((s for s in exp.settings if SHARING in s.algos), exp.settings[0])
        plots.arena_picture(out / "arena.png", trace_setting, exp, size=figure_size)
    except Exception as exc:  # noqa: BLE001 - report it, keep the data written above
        print(f"kobot experiment: a figure failed ({type(exc).__name__}: {exc}); the data and "
              f"report are in {out}", file=sys.stderr)
    extended = sum(len(h) > 1 for h in history)
    print(f"kobot experiment: {len(batches)} runs x {exp.trials} trials in {wall:.1f} s "
          f"({extended} setting{'s' if extended != 1 else ''} extended); wrote {out}")
    return summary


def _with_overrides(exp: Experiment, trials, duration_s, max_duration_s, profile,
                    series) -> Experiment:
    """The experiment with the command line's overrides (None / empty: the file's value)."""
    if trials is not None:
        exp.trials = trials
    if duration_s is not None:
        exp.duration_s = duration_s
        for s in exp.settings:
            s.duration_s = None
        exp.max_duration_s = None  # a run of another length is not extended unless asked
    if max_duration_s is not None:
        exp.max_duration_s = max_duration_s
    if exp.max_duration_s is not None and exp.max_duration_s < exp.duration_s:
        raise ValueError(f"max_duration_s = {exp.max_duration_s:g} s is shorter than duration_s = "
                         f"{exp.duration_s:g} s: give at least the run length")
    if profile is not None:
        exp.profile = profile
    if series:
        exp.settings = [s for s in exp.settings if s.series in series]
        if not exp.settings:
            raise ValueError(f"{exp.path}: no setting of series {', '.join(series)}")
    return exp


def _unique_runs(per_setting, extend=None) -> tuple[list, list[list[int]]]:
    """The distinct runs of the settings (two settings may hold the very same setup, e.g. one
    arena in two series: it runs once) and, per setting and algorithm, the index of its run.
    extend: per setting, whether it may be continued; a fixed-length setting never shares a
    run with one that may be (the shared run would be continued past the fixed length)."""
    unique: list = []
    keys: list = []
    index = []
    for i, group in enumerate(per_setting):
        flag = True if extend is None else bool(extend[i])
        row = []
        for su in group:
            k = next((u for u, other in enumerate(keys) if other == (flag, su)), None)
            if k is None:
                unique.append(su)
                keys.append((flag, su))
                k = len(unique) - 1
            row.append(k)
        index.append(row)
    return unique, index


def settings_to_extend(exp: Experiment, summary: dict) -> dict[int, float]:
    """Setting index -> the duration to continue it to: every setting (extend = true) with a
    row that is neither settled nor flat, below max_duration_s, goes to EXTEND_FACTOR times its
    duration, capped at max_duration_s."""
    cap = exp.max_duration_s if exp.max_duration_s is not None else exp.duration_s
    want = {}
    for i, (setting, s) in enumerate(zip(exp.settings, summary["settings"])):
        duration = max(a["duration_s"] for a in s["algos"])
        if not setting.extend or duration >= cap:
            continue
        if any(not a["settled"] and not a.get("flat", False) for a in s["algos"]):
            want[i] = min(EXTEND_FACTOR * duration, cap)
    return want


def run_until_settled(exp: Experiment, per_setting, *, engine="numba", workers=1,
                      dask_scheduler=None, progress=True):
    """Run every distinct setup once, then continue the settings that are not settled (see
    settings_to_extend) until none qualifies. Returns the batches per setting (a shared run
    appears under every setting that holds it), the distinct batches, and per setting the
    durations it ran to (first pass first)."""
    from kobot.sim.runner import continue_settings, run_settings

    unique, index = _unique_runs(per_setting, [s.extend for s in exp.settings])
    label = f"kobot experiment {exp.name}"
    batches = run_settings(unique, exp.trials, exp.seed, engine=engine, workers=workers,
                           dask_scheduler=dask_scheduler, progress=progress, label=label)
    history = [[float(per_setting[i][0].duration_s)] for i in range(len(per_setting))]
    while True:
        by_setting = [[batches[k] for k in row] for row in index]
        want = settings_to_extend(exp, derive(collect(exp, by_setting, history)))
        if not want:
            return by_setting, batches, history
        target = [float(b.setup.duration_s) for b in batches]
        changed = True
        while changed:  # a setting's algorithms, and a run shared by settings, go together
            changed = False
            for i, row in enumerate(index):
                d = max([want.get(i, 0.0)] + [target[k] for k in row])
                for k in row:
                    if target[k] < d:
                        target[k] = d
                        changed = True
        batches = continue_settings(batches, target, engine=engine, workers=workers,
                                    dask_scheduler=dask_scheduler, progress=progress,
                                    label=f"{label} (longer runs)")
        for i, row in enumerate(index):
            d = float(batches[row[0]].setup.duration_s)
            if d != history[i][-1]:
                history[i].append(d)


def _relative(path: Path) -> str:
    root = Path(__file__).resolve().parents[1]
    try:
        return Path(path).resolve().relative_to(root).as_posix()
    except ValueError:
        return Path(path).as_posix()


# ------------------------------------------------------------------------------ data -> numbers
def _trial_digests(nas: np.ndarray) -> list[str]:
    """A short fingerprint of each trial's NAS series: equal exactly when the series are."""
    return [hashlib.sha256(np.ascontiguousarray(row, dtype=np.float64).tobytes()).hexdigest()[:16]
            for row in np.atleast_2d(nas)]


def collect(exp: Experiment, by_setting, history=None) -> dict:
    """The raw material of a report: per setting and algorithm, every trial's values.
    history: per setting, the durations it ran to (first pass first)."""
    settings = []
    for i, (s, batches) in enumerate(zip(exp.settings, by_setting)):
        algos = []
        for b in batches:
            times = b.sample_times_s
            curve = np.median(moving_average(b.nas), axis=0)
            k = steady_state_index(curve)
            duration = float(b.setup.duration_s)
            # fewer than 4 samples have no quarters: the drift is then not computed
            third, last = quarter_means(b.nas) if b.nas.shape[1] >= 4 else (None, None)
            entry = {
                "algo": b.setup.algo,
                "steady_trials": [round(float(v), 6) for v in nas_final(b.nas)],
                "mean_trials": [round(float(v), 6) for v in b.nas.mean(axis=1)],
                "last_half_trials": [round(float(v), 6) for v in nas_final(b.nas, 0.5)],
                "merges_median": float(np.median(b.merges)),
                "steady_state_s": None if k is None else float(times[k]),
                "duration_s": duration,
                "final_smoothed_median": round(float(curve[-1]), 6),
                "third_quarter_trials": None if third is None else [round(float(v), 6) for v in third],
                "last_quarter_trials": None if last is None else [round(float(v), 6) for v in last],
                "nas_digest_trials": _trial_digests(b.nas),
            }
            if b.result is not None and b.result.ir_counts is not None:
                entry["ir_trials"] = {name: [int(v) for v in b.result.ir_counts[:, k]]
                                      for k, name in enumerate(IRC_NAMES)}
            if b.result is not None and b.result.run_state is not None:
                entry["q_updates_per_robot_trials"] = [
                    round(float(v), 3) for v in b.q_updates.mean(axis=1)]
                entry["actions_per_robot_trials"] = [
                    round(float(v), 3) for v in b.actions_started.mean(axis=1)]
            algos.append(entry)
        durations = (history[i] if history is not None
                     else [float(batches[0].setup.duration_s)])
        settings.append({"name": s.name, "series": s.series, "arena": list(s.arena),
                         "cue_radius_m": s.cue_radius_m, "robots": s.robots,
                         "ratio": round(s.ratio, 6), "thesis": s.thesis, "algos": algos,
                         "behaviour": s.behaviour, "world": s.world, "trend": s.trend,
                         "extend": s.extend, "length_reason": s.length_reason,
                         "sharing": s.sharing,
                         "durations_s": [float(d) for d in durations]})
    cap = exp.max_duration_s if exp.max_duration_s is not None else exp.duration_s
    return {"version": RESULTS_VERSION, "experiment": exp.name, "title": exp.title,
            "file": _relative(exp.path), "trials": exp.trials, "duration_s": exp.duration_s,
            "max_duration_s": float(cap), "extend_factor": EXTEND_FACTOR,
            "flat_tolerance": FLAT_TOLERANCE, "seed": exp.seed, "dt_s": exp.dt_s,
            "nas_period_s": exp.nas_period_s,
            "settled_before_fraction": exp.settled_before_fraction, "settings": settings}


# ------------------------------------------------------------------------------ --check
def check_dir(directory: Path) -> list[str]:
    """Re-derive DIR's statistics and report from its results.json; return the differences."""
    directory = Path(directory)
    try:
        stored = json.loads((directory / "results.json").read_text())
    except FileNotFoundError:
        raise ValueError(f"{directory}: no results.json (run kobot experiment --out {directory})") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{directory}/results.json: not valid JSON: {exc}") from None
    if stored.get("version") not in READABLE_VERSIONS:
        raise ValueError(f"{directory}/results.json: results version {stored.get('version')!r}, "
                         f"this kobot reads {', '.join(map(str, READABLE_VERSIONS))}: regenerate it")
    problems = []
    rebuilt = derive(raw_part(stored))
    for key in ("settings", "trend"):
        if json.dumps(rebuilt.get(key), sort_keys=True) != json.dumps(stored.get(key), sort_keys=True):
            problems.append(f"results.json: the stored {key} differ from those re-derived from its trials")
    report_path = directory / "report.md"
    if not report_path.exists():
        problems.append("report.md is missing")
    else:
        want = render_report(dict(stored, settings=rebuilt["settings"], trend=rebuilt["trend"]))
        have = report_path.read_text()
        if want != have:
            a, b = want.splitlines(), have.splitlines()
            first = next((i for i in range(min(len(a), len(b))) if a[i] != b[i]), min(len(a), len(b)))
            problems.append(f"report.md differs from the report re-derived from results.json, first at "
                            f"line {first + 1}: expected {a[first] if first < len(a) else '<end>'!r}, "
                            f"found {b[first] if first < len(b) else '<end>'!r}")
    return problems


# ------------------------------------------------------------------------------ csv
def _write_csv(path: Path, batches) -> None:
    t = batches[0].sample_times_s
    cols = ["time_s"]
    data = [t]
    for b in batches:
        ma = moving_average(b.nas)
        q1, med, q3 = np.percentile(ma, [25, 50, 75], axis=0)
        cols += [f"{b.setup.algo}_median_ma", f"{b.setup.algo}_q1_ma", f"{b.setup.algo}_q3_ma"]
        data += [med, q1, q3]
    n = min(len(d) for d in data)
    idx = list(range(0, n, CSV_EVERY))
    if idx and idx[-1] != n - 1:
        idx.append(n - 1)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for i in idx:
            w.writerow([f"{data[0][i]:g}"] + [f"{d[i]:.4f}" for d in data[1:]])
