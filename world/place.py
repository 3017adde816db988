"""Setting a world up: allocation, poses, random contact-free placement, quiet noise."""

from __future__ import annotations

import math

import numpy as np

from kobot.world.config import WorldConfig
from kobot.world.layout import (
    NZ_SIZE,
    S_RNB_WRITTEN,
    S_SIZE,
    W_COS_THETA,
    W_ODO_AIM_THETA,
    W_ODO_AIM_X,
    W_ODO_AIM_Y,
    W_ODO_OFF_COS,
    W_ODO_OFF_SIN,
    W_ODO_OFF_THETA,
    W_ODO_OFF_X,
    W_ODO_OFF_Y,
    W_PREV_X,
    W_PREV_Y,
    W_SIN_THETA,
    W_SIZE,
    W_THETA,
    W_X,
    W_Y,
)


def new_world(n_trials: int, n_robots: int) -> np.ndarray:
    if n_trials < 1 or n_robots < 1:
        raise ValueError(f"need at least one trial and one robot (got {n_trials} x {n_robots})")
    return np.zeros((n_trials, W_SIZE, n_robots), dtype=np.float64)


def new_sense(n_trials: int, n_robots: int, width: int = S_SIZE) -> np.ndarray:
    """A sensor record (the reference simulator's mechanics' flags are part of it); width, if
    given, is at least S_SIZE."""
    sense = np.zeros((n_trials, n_robots, width), dtype=np.float64)
    sense[:, :, S_RNB_WRITTEN] = 1.0  # the zeros are not an empty reading: clear them first
    return sense


def quiet_noise(n_trials: int, n_robots: int) -> np.ndarray:
    """A noise array that means "no error" for every term."""
    return np.full((n_trials, n_robots, NZ_SIZE), 0.5, dtype=np.float64)


def set_poses(world: np.ndarray, config: WorldConfig, x_m, y_m, theta_rad) -> None:
    """Put robots at given poses (each (n_trials, n_robots)) and zero their odometry.

    Raises ValueError when a robot is outside the walls or two robots overlap, since the contact
    solver's guarantee starts from a contact-free crowd.
    """
    x = np.asarray(x_m, dtype=np.float64)
    y = np.asarray(y_m, dtype=np.float64)
    th = np.asarray(theta_rad, dtype=np.float64)
    shape = (world.shape[0], world.shape[2])
    if x.shape != shape or y.shape != shape or th.shape != shape:
        raise ValueError(f"poses must be shaped (n_trials, n_robots) = {shape}")
    r = config.wall_clearance  # the robot radius unless a profile says otherwise
    tol = 1e-9
    if (x.min() < r - tol or x.max() > config.arena_width_m - r + tol
            or y.min() < r - tol or y.max() > config.arena_height_m - r + tol):
        raise ValueError("a robot is outside the arena: keep x in [c, w - c] and y in [c, h - c] "
                         "(c: wall_clearance_m, by default the robot radius)")
    if shape[1] > 1:
        d = np.hypot(x[:, :, None] - x[:, None, :], y[:, :, None] - y[:, None, :])
        d[:, np.arange(shape[1]), np.arange(shape[1])] = np.inf
        if d.min() < 2 * r - tol:
            raise ValueError("two robots overlap: keep centres at least 2 * robot_radius_m apart")
    world[:] = 0.0
    th = th - 2 * np.pi * np.floor((th + np.pi) / (2 * np.pi))
    world[:, W_X] = x
    world[:, W_Y] = y
    world[:, W_THETA] = th
    world[:, W_COS_THETA] = np.cos(th)
    world[:, W_SIN_THETA] = np.sin(th)
    world[:, W_PREV_X] = x
    world[:, W_PREV_Y] = y
    world[:, W_ODO_AIM_X] = x
    world[:, W_ODO_AIM_Y] = y
    world[:, W_ODO_AIM_THETA] = th
    # odometry starts at (0, 0, 0): the transform is the inverse of the start pose
    c = np.cos(-th)
    s = np.sin(-th)
    world[:, W_ODO_OFF_THETA] = -th
    world[:, W_ODO_OFF_COS] = c
    world[:, W_ODO_OFF_SIN] = s
    world[:, W_ODO_OFF_X] = -(c * x - s * y)
    world[:, W_ODO_OFF_Y] = -(s * x + c * y)


def place_robots(world: np.ndarray, config: WorldConfig, seed: int, *,
                 clearance_m: float = 0.0, max_tries: int = 100_000) -> None:
    """Random contact-free poses, uniform over the arena and headings, drawn from ``seed``.

    ``clearance_m`` keeps extra space between robots (and from the walls) at the start.
    """
    n_trials, n_robots = world.shape[0], world.shape[2]
    rng = np.random.Generator(np.random.PCG64(seed))
    if config.start_grid_spacing_m > 0:
        _place_on_grid(world, config, rng)
        return
    r = config.robot_radius_m
    lo = r + clearance_m
    dmin2 = (2 * r + clearance_m) ** 2
    xs = np.empty((n_trials, n_robots))
    ys = np.empty((n_trials, n_robots))
    for t in range(n_trials):
        placed = 0
        tries = 0
        while placed < n_robots:
            tries += 1
            if tries > max_tries:
                raise ValueError(
                    f"could not place {n_robots} robots in a {config.arena_width_m} x "
                    f"{config.arena_height_m} m arena: use fewer robots or a larger arena")
            px = rng.uniform(lo, config.arena_width_m - lo)
            py = rng.uniform(lo, config.arena_height_m - lo)
            dx = xs[t, :placed] - px
            dy = ys[t, :placed] - py
            if placed and np.min(dx * dx + dy * dy) < dmin2:
                continue
            xs[t, placed] = px
            ys[t, placed] = py
            placed += 1
    th = rng.uniform(-math.pi, math.pi, size=(n_trials, n_robots))
    set_poses(world, config, xs, ys, th)


def _place_on_grid(world: np.ndarray, config: WorldConfig, rng: np.random.Generator) -> None:
    """The reference simulator's start (HEADER.py generateRobots at b61e1d7, H:165-177):
    positions drawn without replacement from the grid (k s, l s), k, l >= 1, strictly inside
    the arena less one spacing, headings from start_grid_headings values evenly spaced over
    [0, 360] deg (both ends, as numpy's linspace) measured from the long side, as there."""
    n_trials, n_robots = world.shape[0], world.shape[2]
    s = config.start_grid_spacing_m
    w, h = config.arena_width_m, config.arena_height_m
    xs_grid = np.arange(s, w - s, s)
    ys_grid = np.arange(s, h - s, s)
    cells = [(x, y) for x in xs_grid for y in ys_grid]
    if len(cells) < n_robots:
        raise ValueError(f"the start grid of {s} m has {len(cells)} places in a {w} x {h} m arena, "
                         f"fewer than {n_robots} robots: use fewer robots or start_grid_spacing_m = 0")
    # the simulator's heading rho is measured from the long axis with the short-axis coordinate
    # growing as sin(rho): theta = 90 deg - rho for an arena taller than wide
    rho = np.radians(np.linspace(0.0, 360.0, int(config.start_grid_headings)))
    long_is_y = h >= w
    xs = np.empty((n_trials, n_robots))
    ys = np.empty((n_trials, n_robots))
    th = np.empty((n_trials, n_robots))
    for t in range(n_trials):
        pick = rng.choice(len(cells), size=n_robots, replace=False)
        for k, c in enumerate(pick):
            xs[t, k], ys[t, k] = cells[c]
        heading = rho[rng.integers(0, rho.size, size=n_robots)]
        th[t] = 0.5 * math.pi - heading if long_is_y else heading
    set_poses(world, config, xs, ys, th)
