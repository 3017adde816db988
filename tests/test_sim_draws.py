"""The loop's own uniforms (sim/draws.py) are numpy's PCG64 streams, bit for bit: the values a
step reads, the ones it skips, and where the generators stand after a run."""

import numpy as np
import pytest

from kobot.controller.behaviours.layout import RAND_PER_STEP
from kobot.sim import draws as D
from kobot.sim.engine import SimSetup, simulate, trial_generators
from kobot.world import engine as W
from kobot.world.config import WorldConfig

LAYOUTS = [(3, (0, 1, 2)), (16, (15,)), (16, (0, 1, 15)), (15, (4, 5, 6, 7, 8, 9, 10, 11)),
           (5, ()), (1, (0,))]


def _gen(k=0):
    return trial_generators(7, k)[1]


def _blocks_by_numpy(width, n_blocks, k=0):
    return _gen(k).random((n_blocks, width))


@pytest.mark.parametrize("width, cols", LAYOUTS)
def test_the_interpreted_draws_are_numpys_values_in_the_columns_read(width, cols):
    expected = _blocks_by_numpy(width, 50)
    g = _gen()
    st, jt = D.stream_arrays([g], width, cols)
    cols_a = np.asarray(cols, dtype=np.int64)
    out = np.full((50, width), 0.5)
    for b in range(50):
        D.draw_block(st[0], jt[0], cols_a, out[b])
    assert np.array_equal(out[:, list(cols)], expected[:, list(cols)])
    unread = [c for c in range(width) if c not in cols]
    assert np.all(out[:, unread] == 0.5)
    # the state is where numpy's fill of the 50 blocks left its generator
    D.store_states([g], st)
    after = _gen()
    after.random((50, width))
    assert g.bit_generator.state == after.bit_generator.state
    assert np.array_equal(g.random(4), after.random(4))


def test_a_jump_of_any_length_is_that_many_steps():
    g = _gen(3)
    inc = g.bit_generator.state["state"]["inc"]
    s0 = g.bit_generator.state["state"]["state"]
    for steps in (0, 1, 2, 15, 16, 1000, 123_457):
        a, c = D.affine_power(steps, inc)
        h = _gen(3)
        h.bit_generator.advance(steps)
        assert (a * s0 + c) % (1 << 128) == h.bit_generator.state["state"]["state"]


def test_a_bad_layout_is_refused():
    with pytest.raises(ValueError, match="sorted"):
        D.jump_table(4, (2, 1), 1)
    with pytest.raises(ValueError, match="within"):
        D.jump_table(4, (4,), 1)


def test_the_compiled_draws_are_numpys_values_too():
    numba = pytest.importorskip("numba")
    from kobot.controller.jit import register_pending

    D.register_compiled()
    register_pending()
    draw = numba.njit(lambda st, jt, cols, out: [D.draw_block(st, jt, cols, out[b])
                                                  for b in range(out.shape[0])] and None)
    for width, cols in LAYOUTS:
        st, jt = D.stream_arrays([_gen(5)], width, cols)
        out = np.full((40, width), 0.5)
        draw(st[0], jt[0], np.asarray(cols, dtype=np.int64), out)
        expected = _blocks_by_numpy(width, 40, 5)
        assert np.array_equal(out[:, list(cols)], expected[:, list(cols)])
        g = _gen(5)
        D.store_states([g], st)
        h = _gen(5)
        h.random((40, width))
        assert g.bit_generator.state == h.bit_generator.state


@pytest.mark.parametrize("engine", ["python", "numba"])
def test_after_a_run_the_generators_stand_where_numpys_fills_would_have_left_them(engine):
    world = WorldConfig(arena_width_m=1.4, arena_height_m=2.8, cue_radius_m=0.3, track_slip=0.05,
                        wall_reflect_distance_m=0.1)
    setup = SimSetup(algo="srla", world=world, n_robots=4, duration_s=300.0)
    res = simulate(setup, [0, 2], 3, engine=engine)
    for pos, trial in enumerate((0, 2)):
        _, g_beh, g_noise = trial_generators(3, trial)
        g_beh.random((setup.n_steps, 4, RAND_PER_STEP))
        g_noise.random((4, world.noise_width))  # the readings before the first step
        g_noise.random((setup.n_steps, 4, world.noise_width))
        rs = res.run_state
        assert rs.behaviour_generators[pos].bit_generator.state == g_beh.bit_generator.state
        assert rs.noise_generators[pos].bit_generator.state == g_noise.bit_generator.state


CONFIGS = {
    "quiet": {},
    "slip": {"track_slip": 0.05},
    "odometry": {"odometry_distance_noise": 0.05, "odometry_heading_noise_rad_per_m": 0.05},
    "rnb": {"rnb_range_noise_m": 0.01},
    "camera": {"camera_distance_noise_m": 0.02, "camera_bearing_noise_rad": 0.05},
    "reflection": {"wall_reflect_distance_m": 0.12},
    "all": {"track_slip": 0.05, "odometry_distance_noise": 0.05, "rnb_range_noise_m": 0.01,
            "odometry_heading_noise_rad_per_m": 0.05, "camera_distance_noise_m": 0.02,
            "camera_bearing_noise_rad": 0.05, "wall_reflect_distance_m": 0.12},
}


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_the_world_reads_no_noise_column_outside_the_ones_it_names(name):
    """The loop leaves the columns outside noise_columns_read at 0.5 (it skips them): any other
    value there must not change a step, or the loop would simulate another world."""
    cfg = WorldConfig(arena_width_m=1.0, arena_height_m=1.0, cue_radius_m=0.3, **CONFIGS[name])
    params = cfg.pack()
    width = cfg.noise_width
    read = list(cfg.noise_columns_read)
    rng = np.random.default_rng(11)
    n = 12
    world = W.new_world(1, n)
    W.place_robots(world, cfg, 5)
    sense = W.new_sense(1, n)
    W.sense_world(params, world, np.full((1, n, width), 0.5), sense)
    read_matters = False
    for step in range(40):
        noise = np.full((1, n, width), 0.5)
        noise[..., read] = rng.random((1, n, len(read)))
        other = rng.random((1, n, width))
        other[..., read] = noise[..., read]
        v = rng.uniform(-0.1, 0.3, (2, 1, n))
        results = []
        for nz in (noise, other):
            w, s = world.copy(), sense.copy()
            W.step_and_sense_world(params, w, v[0], v[1], 0.512, nz, s)
            results.append((w, s))
        assert np.array_equal(results[0][0], results[1][0]), f"step {step}: world differs"
        assert np.array_equal(results[0][1], results[1][1]), f"step {step}: sensors differ"
        if read:  # and the columns it names do matter (the test can tell)
            w, s = world.copy(), sense.copy()
            W.step_and_sense_world(params, w, v[0], v[1], 0.512, 1.0 - noise, s)
            read_matters |= not (np.array_equal(w, results[0][0]) and np.array_equal(s, results[0][1]))
        world, sense = results[0]
    assert read_matters or not read
