"""The batch simulator: the compiled and interpreted loops agree, seeds replay, SRLA shares."""

import math

import numpy as np
import pytest

from kobot.controller.behaviours.layout import CMD_PARTNER_ID, CMD_SHARE, CMD_SIZE, CMD_WAITING
from kobot.sim.engine import SimSetup, simulate
from kobot.sim.exchange import share_q_tables
from kobot.world import engine as W

SHORT = SimSetup.thesis("srla", 1.4, 2.8, 0.3, 6, duration_s=300.0)


def test_compiled_and_interpreted_engines_give_identical_results_for_the_same_seed():
    for algo in ("srla", "beeclust"):
        setup = SHORT.with_(algo=algo)
        a = simulate(setup, 2, seed=3, engine="python")
        b = simulate(setup, 2, seed=3, engine="numba")
        np.testing.assert_array_equal(a.nas, b.nas)
        np.testing.assert_array_equal(a.final_world, b.final_world)
        np.testing.assert_array_equal(a.merges, b.merges)


def test_a_noisy_world_is_identical_in_both_engines_too():
    setup = SHORT.with_(world=SHORT.world.__class__(
        arena_width_m=1.4, arena_height_m=2.8, cue_radius_m=0.3, track_slip=0.1,
        odometry_distance_noise=0.02, rnb_range_noise_m=0.005, camera_bearing_noise_rad=0.02),
        duration_s=120.0)
    a = simulate(setup, 1, seed=8, engine="python")
    b = simulate(setup, 1, seed=8, engine="numba")
    np.testing.assert_array_equal(a.final_world, b.final_world)


def test_a_trial_depends_only_on_seed_and_trial_index():
    setup = SHORT.with_(duration_s=600.0)
    together = simulate(setup, [0, 1, 2, 3], seed=5)
    alone = simulate(setup, [2], seed=5)
    np.testing.assert_array_equal(together.nas[2], alone.nas[0])
    np.testing.assert_array_equal(together.final_world[2], alone.final_world[0])
    other_seed = simulate(setup, [2], seed=6)
    assert not np.array_equal(other_seed.final_world, alone.final_world)


def test_nas_is_sampled_every_10_s_as_the_fraction_of_robots_on_the_cue():
    setup = SHORT.with_(duration_s=200.0)
    r = simulate(setup, 2, seed=1)
    assert r.nas.shape == (2, 20)
    np.testing.assert_allclose(r.sample_times_s, np.arange(10.0, 201.0, 10.0))
    assert np.all(np.isfinite(r.nas))
    # every sample is a whole number of robots out of 6
    np.testing.assert_allclose(r.nas * 6, np.round(r.nas * 6), atol=1e-12)
    # the last sample is the final world's state
    world = r.final_world
    dx = world[:, W.W_X] - 0.7
    dy = world[:, W.W_Y] - 1.4
    np.testing.assert_allclose(r.nas[:, -1], ((dx * dx + dy * dy) <= 0.09).mean(axis=1))
    # the samples are taken at the first step ending at or after each 10 s mark
    steps = setup.sample_steps()
    assert np.all((steps + 1) * 0.512 >= np.arange(10.0, 201.0, 10.0) - 1e-9)
    assert np.all(steps * 0.512 < np.arange(10.0, 201.0, 10.0))


def test_robots_stay_contact_free_inside_the_arena_over_a_long_crowded_run():
    setup = SimSetup.thesis("beeclust", 1.4, 2.8, 0.3, 30, duration_s=2000.0)
    r = simulate(setup, 2, seed=2)
    x, y = r.final_world[:, W.W_X], r.final_world[:, W.W_Y]
    d = np.hypot(x[:, :, None] - x[:, None, :], y[:, :, None] - y[:, None, :])
    d[:, np.arange(30), np.arange(30)] = np.inf
    assert d.min() >= 0.12 - 1e-9
    assert x.min() >= 0.06 - 1e-12 and x.max() <= 1.34 + 1e-12
    assert y.min() >= 0.06 - 1e-12 and y.max() <= 2.74 + 1e-12


def test_srla_robots_exchange_q_tables_and_rla_robots_never_do():
    setup = SimSetup.thesis("srla", 1.4, 2.8, 0.3, 8, duration_s=3000.0)
    srla = simulate(setup, 2, seed=4)
    rla = simulate(setup.with_(algo="rla"), 2, seed=4)
    assert srla.merges.sum() > 0
    assert rla.merges.sum() == 0


def _cmds(n, waiting_with, share):
    c = np.zeros((n, CMD_SIZE))
    c[:, CMD_PARTNER_ID] = -1
    for i, j in waiting_with.items():
        c[i, CMD_WAITING] = 1
        c[i, CMD_PARTNER_ID] = j
    for i in share:
        c[i, CMD_SHARE] = 1
    return c


def test_a_q_table_exchange_leaves_both_robots_with_the_entrywise_best_and_keeps_unvisited_empty():
    q = np.full((3, 2, 3), np.nan)
    q[0, 0, 0], q[0, 1, 1] = 5.0, -1.0
    q[1, 0, 0], q[1, 1, 1], q[1, 1, 2] = 2.0, 3.0, 1.0
    q[2, 0, 0] = 100.0
    # robot 0 starts waiting with robot 1, who already waits with robot 0
    n = share_q_tables(q, _cmds(3, {0: 1, 1: 0}, share=[0]))
    assert n == 1
    expected = np.array([[5.0, np.nan, np.nan], [np.nan, 3.0, 1.0]])
    np.testing.assert_array_equal(q[0], expected)
    np.testing.assert_array_equal(q[1], expected)
    assert q[2, 0, 0] == 100.0 and np.isnan(q[2, 1]).all()  # a bystander is untouched


def test_no_exchange_unless_the_partner_waits_with_this_robot():
    q = np.zeros((3, 1, 1))
    q[1, 0, 0] = 9.0
    # robot 0 wants to share with 1, but 1 is waiting with 2
    assert share_q_tables(q, _cmds(3, {0: 1, 1: 2, 2: 1}, share=[0])) == 0
    assert q[0, 0, 0] == 0.0
    # both start waiting with each other on the same step: one exchange, not two
    assert share_q_tables(q, _cmds(3, {0: 1, 1: 0}, share=[0, 1])) == 1
    assert q[0, 0, 0] == 9.0


def test_bad_setups_are_refused_with_what_to_do():
    with pytest.raises(ValueError, match="unknown algorithm"):
        SimSetup(algo="ants")
    with pytest.raises(ValueError, match="n_robots"):
        SimSetup(n_robots=0)
    with pytest.raises(ValueError, match="engine"):
        simulate(SHORT, 1, seed=0, engine="fortran")
    with pytest.raises(ValueError, match="could not place"):
        simulate(SimSetup.thesis("beeclust", 0.5, 0.5, 0.1, 40, duration_s=10.0), 1, seed=0)
    assert math.isclose(SHORT.with_(duration_s=10.0).n_steps * 0.512, 10.24)
