"""How close a robot gets to a wall, and whether a wall can hide a robot from the RnB: the
reference simulator's two wall rules as world switches (docs/design/fidelity.md R04, R05, R35).

The simulator (github arash-sadeghi/RLA) clamps robot centres to [1, L - 1] px (03d9b2e
H:781-784, b61e1d7 H:626-629) and meets robots by centre distance alone (03d9b2e H:498-510,
b61e1d7 H:360-373): its robots sense no walls. Off by default (the robot's rim stops at the
wall, walls fill RnB sectors)."""

from __future__ import annotations

import numpy as np
import pytest

from kobot.sim.profiles import load_profile
from kobot.world import engine as W
from kobot.world.config import WorldConfig
from kobot.world.layout import RNB_NONE, RNB_OBSTACLE, RNB_ROBOT, S_RNB_CLASS, S_RNB_ID

DT_S = 0.512
PX_M = 2 / 512  # the reference simulator's pixel


def _step(cfg, poses, v_m_s):
    xs, ys, ths = zip(*poses)
    n = len(poses)
    world = W.new_world(1, n)
    W.set_poses(world, cfg, [list(xs)], [list(ys)], [list(ths)])
    p = cfg.pack()
    vl = np.zeros(n)
    vr = np.zeros(n)
    for i in range(n):
        vl[i], vr[i] = W.tracks_from_unicycle(p, v_m_s[i], 0.0)
    st = W.new_sense(1, n, W.S_SIZE_MECH)[0]
    W.step_trial(p, world[0], vl, vr, DT_S, np.full((n, cfg.noise_width), 0.5), st)
    return world[0], st


def test_a_robot_driving_into_a_wall_stops_with_its_rim_at_the_wall_by_default():
    cfg = WorldConfig(instant_turns=True)
    wt, _ = _step(cfg, [(0.07, 2.0, np.pi)], [0.0546875])
    assert wt[W.W_X, 0] == pytest.approx(cfg.robot_radius_m)


def test_with_the_simulators_clearance_its_centre_stops_1_px_from_the_wall():
    cfg = WorldConfig(instant_turns=True, wall_clearance_m=PX_M)
    wt, _ = _step(cfg, [(0.03, 2.0, np.pi), (2.47, 3.0, 0.0)], [0.0546875, 0.0546875])
    assert wt[W.W_X, 0] == pytest.approx(PX_M)
    assert wt[W.W_X, 1] == pytest.approx(2.5 - PX_M)


def _pressed_pair(senses_walls):
    # two robots pressed against x = 0 (centres 1 px from it), 0.17 m apart along the wall:
    # within the simulator's meeting distance (49.17 px = 0.192 m between centres)
    cfg = WorldConfig(instant_turns=True, wall_clearance_m=PX_M, rnb_max_range_m=0.0720625,
                      rnb_senses_walls=senses_walls)
    _, st = _step(cfg, [(PX_M, 2.0, 0.0), (PX_M, 2.17, 0.0)], [0.0, 0.0])
    return st


def test_a_wall_beside_a_robot_pressed_against_it_hides_the_robot_next_to_it():
    st = _pressed_pair(True)
    # robot 0 faces +x: robot 1 is at +90 deg, sector 2, and the wall fills that sector at range 0
    assert st[0, S_RNB_CLASS + 2] == RNB_OBSTACLE
    assert RNB_ROBOT not in st[0, S_RNB_CLASS:S_RNB_CLASS + 8]


def test_without_wall_sensing_the_robots_pressed_against_a_wall_see_each_other_and_no_wall():
    st = _pressed_pair(False)
    assert st[0, S_RNB_CLASS + 2] == RNB_ROBOT and st[0, S_RNB_ID + 2] == 1
    assert st[1, S_RNB_CLASS + 6] == RNB_ROBOT and st[1, S_RNB_ID + 6] == 0
    for i in (0, 1):
        assert RNB_OBSTACLE not in st[i, S_RNB_CLASS:S_RNB_CLASS + 8]
        assert sum(st[i, S_RNB_CLASS + k] != RNB_NONE for k in range(8)) == 1


@pytest.mark.parametrize("name", ["thesis-code", "thesis-cases", "rla-reference"])
def test_the_reference_profiles_take_both_rules_and_use_no_wall_reading(name):
    prof = load_profile(name)
    world = prof.world_config(2.5, 5.0, 0.35)
    assert world.wall_clearance_m == pytest.approx(PX_M)
    assert world.rnb_senses_walls is False
    # nothing in the behaviour reads a wall: no virtual force, no RnB hit rule
    bp = prof.behaviour_params(2.5, 5.0, 6, {})
    assert bp.avoid_range_m == 0.0 and bp.hit_range_m == 0.0


@pytest.mark.parametrize("name", ["thesis", "session1"])
def test_the_thesis_profiles_keep_the_robot_body_and_wall_sensing(name):
    world = load_profile(name).world_config(2.5, 5.0, 0.7)
    assert world.wall_clearance_m is None and world.rnb_senses_walls is True


def test_a_clearance_outside_the_arena_is_refused():
    with pytest.raises(ValueError, match="wall_clearance_m"):
        WorldConfig(wall_clearance_m=-0.01)
