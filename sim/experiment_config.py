"""Checks an experiment file (TOML) before anything runs: types, finite ranges, sizes.

``kobot experiment FILE`` reads ``[experiment]`` + ``[[setting]]`` tables (a simulation
campaign) or ``[[agreement]]`` tables (batch simulator vs full stack). A value of the wrong type,
infinite, or so large that the run would exhaust memory or hang a plot is refused here with one
line that names the file, the table and the key, and says what is allowed; the loaders then
convert values without surprises. The limits:

| key | allowed |
|---|---|
| ``name``, ``title`` | strings (``name`` non-empty, at most 200 characters) |
| ``trials`` | integer 1..1000 |
| ``duration_s`` | finite number, 0 < d <= 1e8 s (about three years of robot time) |
| ``max_duration_s`` | finite number, duration_s <= m <= 1e8 s |
| ``extend`` | boolean (a setting's; false: never continued past its duration) |
| ``length_reason`` | string (why a fixed-length setting has its length) |
| ``seed`` | integer 0..2**63 - 1 |
| ``dt_s`` | finite number, 0 < dt <= 10 s |
| ``nas_period_s`` | finite number, 0 < p <= duration_s |
| ``box_last_s`` | finite number, 0 < b <= duration_s |
| ``tolerance`` | finite number 0..1 |
| ``arena`` | two finite numbers, each 0.1..1000 m |
| ``cue_radius_m`` | finite number, 0 < r <= half the arena's shorter side |
| ``robots`` | integer 1..MAX_ROBOTS (10 000) |
| ``algos`` / ``algo`` | from beeclust, lba, rla, srla |
| ``thesis`` | table of algorithm = NAS in 0..1 |
| ``seeds`` | 1..1000 integers 0..2**63 - 1 |
| ``sharing`` | a setting's: ``"wifi"`` (default) or ``"ir"`` (SRLA's tables over the RnB link; the setting must run srla) |
"""

from __future__ import annotations

import math

from kobot.controller.behaviours.algorithms import ALGO_NAMES as ALGOS

MAX_ROBOTS = 10_000
SHARINGS = ("wifi", "ir")   # kobot.sim.irshare.SHARING_NAMES (checked equal in its tests)
MAX_DURATION_S = 1e8
MAX_TRIALS = 1000
MAX_SEED = 2**63 - 1
MAX_SEEDS = 1000
MIN_ARENA_SIDE_M = 0.1
MAX_ARENA_SIDE_M = 1000.0
MAX_NAME = 200


class ExperimentConfigError(ValueError):
    """One line: file, table, key, what is allowed."""


def _fail(where: str, key: str, value, allowed: str):
    raise ExperimentConfigError(f"{where}: {key} = {value!r:.60} is not allowed: {allowed}")


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _int(where, key, v, lo, hi):
    if not _is_int(v) or not lo <= v <= hi:
        _fail(where, key, v, f"an integer {lo}..{hi}")


def _num(where, key, v, lo, hi, lo_open=True):
    ok = _is_num(v) and math.isfinite(v) and (lo < v if lo_open else lo <= v) and v <= hi
    if not ok:
        _fail(where, key, v, f"a finite number {'>' if lo_open else '>='} {lo:g} and <= {hi:g}")


def _str(where, key, v, empty_ok=False):
    if not isinstance(v, str) or (not v and not empty_ok) or len(v) > MAX_NAME:
        _fail(where, key, v, f"a {'' if empty_ok else 'non-empty '}string of at most "
                             f"{MAX_NAME} characters")


def _arena(where, v) -> tuple[float, float]:
    if not (isinstance(v, list) and len(v) == 2 and all(_is_num(x) for x in v)
            and all(math.isfinite(x) and MIN_ARENA_SIDE_M <= x <= MAX_ARENA_SIDE_M for x in v)):
        _fail(where, "arena", v, f"[width_m, height_m], each {MIN_ARENA_SIDE_M:g}.."
                                 f"{MAX_ARENA_SIDE_M:g} m")
    return float(v[0]), float(v[1])


def _cue(where, v, arena):
    _num(where, "cue_radius_m", v, 0.0, min(arena) / 2)


def _algo(where, key, v):
    if v not in ALGOS:
        _fail(where, key, v, f"one of {', '.join(ALGOS)}")


def _table(where, v, what) -> dict:
    if not isinstance(v, dict):
        raise ExperimentConfigError(f"{where}: must be a table ({what}), got {type(v).__name__}")
    return v


def check_experiment(data: dict, path) -> None:
    """Validate a parsed experiment file; raise ExperimentConfigError naming the key."""
    if not isinstance(data, dict):
        raise ExperimentConfigError(f"{path}: not a TOML table")
    if "agreement" in data:
        check_agreement(data["agreement"], path)
        return
    exp = _table(f"{path}: [experiment]", data.get("experiment", {}), "name = ..., trials = ...")
    where = f"{path}: [experiment]"
    if "name" in exp:
        _str(where, "name", exp["name"])
    if "title" in exp:
        _str(where, "title", exp["title"], empty_ok=True)
    if "trials" in exp:
        _int(where, "trials", exp["trials"], 1, MAX_TRIALS)
    duration = exp.get("duration_s", 500_000)
    _num(where, "duration_s", duration, 0.0, MAX_DURATION_S)
    if "max_duration_s" in exp:
        _num(where, "max_duration_s", exp["max_duration_s"], 0.0, MAX_DURATION_S)
        if exp["max_duration_s"] < duration:
            _fail(where, "max_duration_s", exp["max_duration_s"],
                  f"at least duration_s ({duration:g} s): the longest a run may be continued to")
    if "seed" in exp:
        _int(where, "seed", exp["seed"], 0, MAX_SEED)
    if "dt_s" in exp:
        _num(where, "dt_s", exp["dt_s"], 0.0, 10.0)
    for key in ("nas_period_s", "box_last_s"):
        if key in exp:
            _num(where, key, exp[key], 0.0, float(duration))
    if "tolerance" in exp:
        _num(where, "tolerance", exp["tolerance"], 0.0, 1.0, lo_open=False)
    settings = data.get("setting", [])
    if not isinstance(settings, list):
        raise ExperimentConfigError(f"{path}: setting must be [[setting]] tables")
    for i, s in enumerate(settings):
        where = f"{path}: [[setting]] #{i + 1}"
        _table(where, s, "name, arena, cue_radius_m, robots, algos")
        if "name" in s:
            _str(where, "name", s["name"])
        arena = _arena(where, s["arena"]) if "arena" in s else None
        if "cue_radius_m" in s and arena is not None:
            _cue(where, s["cue_radius_m"], arena)
        if "robots" in s:
            _int(where, "robots", s["robots"], 1, MAX_ROBOTS)
        if "extend" in s and not isinstance(s["extend"], bool):
            _fail(where, "extend", s["extend"], "true or false")
        if "length_reason" in s:
            _str(where, "length_reason", s["length_reason"], empty_ok=True)
        if "algos" in s:
            algos = s["algos"]
            if not (isinstance(algos, list) and algos):
                _fail(where, "algos", algos, f"a non-empty list from {', '.join(ALGOS)}")
            for a in algos:
                _algo(where, "algos", a)
        if "sharing" in s:
            if s["sharing"] not in SHARINGS:
                _fail(where, "sharing", s["sharing"], f"one of {', '.join(SHARINGS)}")
            if s["sharing"] != "wifi" and "srla" not in s.get("algos", []):
                _fail(where, "sharing", s["sharing"], "a setting that runs srla (only SRLA shares)")
        if "thesis" in s:
            for k, v in _table(f"{where} thesis", s["thesis"], "algorithm = NAS").items():
                _algo(f"{where} thesis", "key", k)
                _num(f"{where} thesis", k, v, 0.0, 1.0, lo_open=False)
    for name in ("world", "behaviour"):
        if name in data:
            _table(f"{path}: [{name}]", data[name], "key = value")


AGREEMENT_KEYS = {"algo", "robots", "arena", "cue_radius_m", "duration_s", "seeds"}


def check_agreement(rows, path) -> None:
    if not (isinstance(rows, list) and rows and all(isinstance(r, dict) for r in rows)):
        raise ExperimentConfigError(f"{path}: agreement must be one or more [[agreement]] "
                                    "tables (algo, robots, arena, cue_radius_m, duration_s, seeds)")
    for i, r in enumerate(rows):
        where = f"{path}: [[agreement]] #{i + 1}"
        unknown = set(r) - AGREEMENT_KEYS
        if unknown:
            raise ExperimentConfigError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}; "
                                        f"known: {', '.join(sorted(AGREEMENT_KEYS))}")
        missing = AGREEMENT_KEYS - set(r)
        if missing:
            raise ExperimentConfigError(f"{where}: missing {', '.join(sorted(missing))}")
        _algo(where, "algo", r["algo"])
        _int(where, "robots", r["robots"], 1, MAX_ROBOTS)
        arena = _arena(where, r["arena"])
        _cue(where, r["cue_radius_m"], arena)
        _num(where, "duration_s", r["duration_s"], 0.0, MAX_DURATION_S)
        seeds = r["seeds"]
        if not (isinstance(seeds, list) and 1 <= len(seeds) <= MAX_SEEDS):
            _fail(where, "seeds", seeds, f"a list of 1..{MAX_SEEDS} integers")
        for s in seeds:
            _int(where, "seeds", s, 0, MAX_SEED)
