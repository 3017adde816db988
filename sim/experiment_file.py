"""An experiment file (``kobot experiment FILE``): its settings as :class:`Setting` and
:class:`Experiment`, read by :func:`load_experiment` after sim/experiment_config.py has checked
the values, and each setting's scenario and simulator setups."""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from kobot.controller.behaviours.algorithms import names as algo_names
from kobot.sim.experiment_config import check_experiment

EXPERIMENT_KEYS = {"name", "title", "trials", "duration_s", "seed", "dt_s", "nas_period_s",
                   "box_last_s", "tolerance", "compare", "profile", "settled_before_fraction",
                   "max_duration_s"}
SETTING_KEYS = {"name", "arena", "cue_radius_m", "robots", "algos", "thesis", "series",
                "duration_s", "behaviour", "world", "trend", "extend", "length_reason",
                "sharing"}
#: a row is settled when the steady-state band was entered before this fraction of the run
SETTLED_BEFORE_FRACTION = 0.8
#: the issue's comparison: the algorithm that shares Q-tables against the one that learns alone
SHARING = algo_names(uses_q_table=True, shares=True)[0]
ALONE = algo_names(uses_q_table=True, shares=False)[0]


def slug_of(name: str) -> str:
    """A setting's file-name part (its nas_<slug>.csv)."""
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def is_main_comparison(c: dict) -> bool:
    return c["a"] == SHARING and c["b"] == ALONE


@dataclass
class Setting:
    name: str
    arena: tuple[float, float]
    cue_radius_m: float
    robots: int
    algos: list[str]
    thesis: dict[str, float] = field(default_factory=dict)
    series: str = ""
    duration_s: float | None = None
    behaviour: dict = field(default_factory=dict)
    world: dict = field(default_factory=dict)
    #: part of the trend of SRLA - RLA against the cue-to-arena ratio
    trend: bool = True
    #: False: the run keeps its duration (e.g. a real experiment's length), never extended
    extend: bool = True
    #: why a fixed-length setting has its length (said in the report)
    length_reason: str = ""
    #: how SRLA's tables travel: "wifi" or "ir" (sim/irshare.py)
    sharing: str = "wifi"

    @property
    def slug(self) -> str:
        return slug_of(self.name)

    @property
    def ratio(self) -> float:
        """Cue area over arena area."""
        return math.pi * self.cue_radius_m ** 2 / (self.arena[0] * self.arena[1])


@dataclass
class Experiment:
    name: str
    title: str
    trials: int
    duration_s: float
    seed: int
    dt_s: float
    nas_period_s: float
    box_last_s: float
    tolerance: float
    settings: list[Setting]
    world: dict
    behaviour: dict
    path: Path
    profile: str = "thesis"
    settled_before_fraction: float = SETTLED_BEFORE_FRACTION
    #: settings whose rows are not settled (and not flat) run on up to this long; None: duration_s
    max_duration_s: float | None = None


def load_experiment(path: Path) -> Experiment:
    try:
        data = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ValueError(f"{path}: no such experiment file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    check_experiment(data, path)  # types, finite ranges, sizes (sim/experiment_config.py)
    exp = data.get("experiment", {})
    bad = set(exp) - EXPERIMENT_KEYS
    if bad:
        raise ValueError(f"{path}: unknown [experiment] key(s) {', '.join(sorted(bad))}")
    settings = []
    for i, s in enumerate(data.get("setting", [])):
        where = f"{path}: [[setting]] #{i + 1}"
        bad = set(s) - SETTING_KEYS
        if bad:
            raise ValueError(f"{where}: unknown key(s) {', '.join(sorted(bad))}")
        for key in ("name", "arena", "cue_radius_m", "robots", "algos"):
            if key not in s:
                raise ValueError(f"{where}: missing {key!r}")
        if not (isinstance(s["arena"], list) and len(s["arena"]) == 2):
            raise ValueError(f"{where}: arena must be [width_m, height_m]")
        settings.append(Setting(
            s["name"], (float(s["arena"][0]), float(s["arena"][1])), float(s["cue_radius_m"]),
            int(s["robots"]), list(s["algos"]),
            {k: float(v) for k, v in s.get("thesis", {}).items()}, str(s.get("series", "")),
            None if "duration_s" not in s else float(s["duration_s"]),
            dict(s.get("behaviour", {})), dict(s.get("world", {})), bool(s.get("trend", True)),
            bool(s.get("extend", True)), str(s.get("length_reason", "")),
            str(s.get("sharing", "wifi"))))
    if not settings:
        raise ValueError(f"{path}: no [[setting]] tables")
    names = [s.name for s in settings]
    if len(set(names)) != len(names):
        raise ValueError(f"{path}: setting names must be unique")
    return Experiment(
        name=exp.get("name", Path(path).stem), title=exp.get("title", ""),
        trials=int(exp.get("trials", 5)), duration_s=float(exp.get("duration_s", 500_000)),
        seed=int(exp.get("seed", 1)), dt_s=float(exp.get("dt_s", 0.512)),
        nas_period_s=float(exp.get("nas_period_s", 10)),
        box_last_s=float(exp.get("box_last_s", 50_000)), tolerance=float(exp.get("tolerance", 0.1)),
        settings=settings, world=dict(data.get("world", {})),
        behaviour=dict(data.get("behaviour", {})), path=Path(path),
        profile=str(exp.get("profile", "thesis")),
        settled_before_fraction=float(exp.get("settled_before_fraction", SETTLED_BEFORE_FRACTION)),
        max_duration_s=None if "max_duration_s" not in exp else float(exp["max_duration_s"]))


def scenario_for(exp: Experiment, s: Setting, algos=None, duration_s=None) -> dict:
    world = dict(exp.world)
    world.update(s.world)
    behaviour = dict(exp.behaviour)
    behaviour.update(s.behaviour)
    return {"algos": list(algos or s.algos), "arena": list(s.arena), "cue_radius_m": s.cue_radius_m,
            "robots": s.robots, "duration_s": duration_s or s.duration_s or exp.duration_s,
            "trials": exp.trials, "seed": exp.seed, "dt_s": exp.dt_s,
            "nas_period_s": exp.nas_period_s, "world": world, "behaviour": behaviour,
            "profile": exp.profile, "sharing": s.sharing}


def setups_for(exp: Experiment):
    from kobot.sim.scenario import make_setups

    return [make_setups(scenario_for(exp, s))[0] for s in exp.settings]
