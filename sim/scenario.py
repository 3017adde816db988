"""From a scenario (arena, cue, swarm, behaviour and world options, profile) to the batch
simulator's setups: used by `kobot sim`, the experiment runner and the plots alike."""

from __future__ import annotations

import dataclasses


class ScenarioError(ValueError):
    """A scenario the simulator cannot be set up for (an unknown world option, a bad value)."""


def make_setups(scenario: dict, args=None):
    """The simulator's setups for a scenario dict (kobot.cli.sim.build_scenario's, or an
    experiment setting's): one SimSetup per algorithm, the WorldConfig and the behaviour
    parameters (the profile's, with ``args``' behaviour options on top when given)."""
    from kobot.controller.behaviours.param_options import from_args
    from kobot.sim.engine import SimSetup
    from kobot.sim.profiles import DEFAULT_PROFILE, load_profile
    from kobot.world.config import WorldConfig

    w, h = scenario["arena"]
    fields = {f.name for f in dataclasses.fields(WorldConfig)}
    bad = set(scenario["world"]) - fields
    if bad:
        raise ScenarioError(f"unknown world option(s) {', '.join(sorted(bad))}; see "
                         "world/config.py for the WorldConfig fields")
    try:
        profile = load_profile(scenario.get("profile_path") or scenario.get("profile")
                               or DEFAULT_PROFILE)
    except ValueError as exc:
        raise ScenarioError(f"profile: {exc}") from None
    try:
        world = profile.world_config(w, h, scenario["cue_radius_m"], scenario["world"])
        bp = profile.behaviour_params(w, h, world.n_landmarks, scenario["behaviour"])
        if args is not None:
            bp = from_args(args, bp)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"invalid scenario: {exc}") from None
    try:
        setups = [SimSetup(algo=a, world=world, behaviour=bp, n_robots=scenario["robots"],
                           duration_s=scenario["duration_s"], dt_s=scenario["dt_s"],
                           nas_period_s=scenario["nas_period_s"],
                           sharing=scenario.get("sharing", "wifi")) for a in scenario["algos"]]
    except ValueError as exc:
        raise ScenarioError(f"invalid scenario: {exc}") from None
    return setups, world, bp
