"""The simulator's shortcuts change nothing: each gives the very bits of the general formula.

The batch simulator is fast because its hot paths skip work (a division, a modulo, a square
root) where the result is known exactly. These tests hold each shortcut to the general formula
it replaces, bit for bit, interpreted and compiled, so a robot never moves differently because
a run took the fast path.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from kobot.controller.behaviours import layout as L
from kobot.controller.behaviours.avoidance import steer
from kobot.controller.behaviours.geometry import wrap_angle_rad
from kobot.controller.behaviours.params import BehaviourParams
from kobot.controller.behaviours.state import new_observation
from kobot.controller.jit import compile_njit
from kobot.world.engine import wrap_angle

PI = math.pi
TWO_PI = 2.0 * math.pi


def _world_wrap_general(a):
    if -PI <= a < PI:
        return a
    return a - TWO_PI * math.floor((a + PI) / TWO_PI)


def _angles():
    """Random angles over four turns, and runs of neighbouring doubles at every boundary."""
    rng = np.random.default_rng(7)
    values = list(rng.uniform(-4 * PI, 4 * PI, 20_000)) + list(rng.uniform(-60.0, 60.0, 2_000))
    for edge in (PI, -PI, TWO_PI, -TWO_PI, 3 * PI, -3 * PI, 2 * TWO_PI, -2 * TWO_PI, 0.0):
        up = down = edge
        for _ in range(30):
            values += [up, down]
            up = float(np.nextafter(up, math.inf))
            down = float(np.nextafter(down, -math.inf))
    return np.array(values, dtype=np.float64)


def _same_bits(a, b):
    return np.array_equal(np.asarray(a).view(np.int64), np.asarray(b).view(np.int64))


def test_wrapping_an_angle_gives_the_general_formulas_bits_interpreted():
    angles = _angles()
    assert _same_bits([wrap_angle(a) for a in angles], [_world_wrap_general(a) for a in angles])
    assert _same_bits([wrap_angle_rad(a) for a in angles],
                      [_world_wrap_general(a) for a in angles])


def test_wrapping_an_angle_gives_the_general_formulas_bits_compiled():
    pytest.importorskip("numba")

    @functools.partial(compile_njit, cache=False)
    def wrap_all(angles, out_world, out_behaviour):
        for k in range(angles.shape[0]):
            out_world[k] = wrap_angle(angles[k])
            out_behaviour[k] = wrap_angle_rad(angles[k])

    angles = _angles()
    out_world = np.empty_like(angles)
    out_behaviour = np.empty_like(angles)
    wrap_all(angles, out_world, out_behaviour)
    assert _same_bits(out_world, [_world_wrap_general(a) for a in angles])
    assert _same_bits(out_behaviour, [_world_wrap_general(a) for a in angles])


def _steer_general(goal_x, goal_y, goal_dist_m, px, py, params, dt_s):
    """steer() without its clear-path shortcut, the obstacle force given."""
    norm = math.sqrt(goal_x * goal_x + goal_y * goal_y)
    beta = params.avoid_beta
    ax = goal_x / norm + beta * px
    ay = goal_y / norm + beta * py
    e = (0.0 if ax > 0.0 else math.pi) if ay == 0.0 else math.atan2(ay, ax)
    limit = params.omega_max_rad_s
    omega = min(max(params.kp_heading_per_s * e, -limit), limit)
    if ax <= 0.0:
        return 0.0, omega
    cos_e = ax / math.sqrt(ax * ax + ay * ay)
    gamma = params.avoid_gamma
    v = cos_e * params.u_max_m_s if gamma == 1.0 else cos_e**gamma * params.u_max_m_s
    if dt_s > 0.0 and v * dt_s > goal_dist_m:
        v = goal_dist_m / dt_s
    return v, omega


@pytest.mark.parametrize("gamma", [1.0, 2.0])
@pytest.mark.parametrize("goal", [(1.0, 0.0, math.inf), (0.25, 0.0, 0.25), (1.0, 0.0, 0.01),
                                  (3.0, 0.0, 3.0), (1.0, 1e-3, 1.0), (-1.0, 0.0, 1.0)])
def test_a_robot_on_a_clear_path_steers_exactly_as_the_general_formula_says(goal, gamma):
    params = BehaviourParams.for_simulation(5.0, 10.0).to_record()._replace(avoid_gamma=gamma)
    obs = new_observation()
    obs[L.OBS_DT_S] = 0.512
    goal_x, goal_y, dist = goal
    got = steer(goal_x, goal_y, dist, obs, params)
    assert _same_bits(got, _steer_general(goal_x, goal_y, dist, 0.0, 0.0, params, 0.512))


def test_walking_with_a_clear_path_is_full_speed_straight_ahead():
    params = BehaviourParams.for_simulation(5.0, 10.0).to_record()
    obs = new_observation()
    obs[L.OBS_DT_S] = 0.512
    v, omega = steer(1.0, 0.0, math.inf, obs, params)
    assert v == params.u_max_m_s
    assert omega == 0.0


def test_a_wall_ahead_still_bends_the_walk_as_the_general_formula_says():
    params = BehaviourParams.for_simulation(5.0, 10.0).to_record()
    obs = new_observation()
    obs[L.OBS_DT_S] = 0.512
    obs[L.OBS_RNB_CLASS + 1] = L.RNB_CLASS_OBSTACLE  # front-left, 45 deg
    obs[L.OBS_RNB_RANGE_M + 1] = 0.04
    sigma_d = params.avoid_desired_m
    f = -((0.04 - sigma_d) ** 2) / (sigma_d * sigma_d)
    px = f * math.cos(2.0 * math.pi / 8) / 8
    py = f * math.sin(2.0 * math.pi / 8) / 8
    v, omega = steer(1.0, 0.0, math.inf, obs, params)
    assert omega < 0.0  # turns right, away from the wall on its left
    assert _same_bits((v, omega), _steer_general(1.0, 0.0, math.inf, px, py, params, 0.512))
