"""Mechanics of the reference simulator that the world engine can follow, each off by default.

The thesis' kinematic results were produced by the RLA simulator (github arash-sadeghi/RLA,
``MAIN_SIMULATOR_FILES/HEADER.py`` at b61e1d7 = H). Two of its world rules have no counterpart
in this engine's physics, so they are here as options of :class:`WorldConfig` (the rule table in
docs/design/fidelity.md says where each profile uses them):

- **blocked moves** (``blocked_move_distance_m``, R05; H:633-649): robots move in index order,
  and a move that would bring a robot's centre within the distance of another robot's centre
  (the others as they stand: lower indices already moved, higher ones not yet) is not made. The
  robot keeps its heading and its sensor record says so (``S_BLOCKED``): what it does about it
  (the simulator's forced wait) is behaviour, ``BehaviourParams.wait_when_blocked``.
- **random reflection at walls** (``wall_reflect_distance_m``, R06; H:320-338): a robot whose
  centre is within the distance of a wall while heading at it (or along it) gets a uniformly
  random heading in the half-plane away from that wall; the walls are checked in the
  simulator's order (x = w, x = 0, y = h, y = 0), each against the heading before the step's
  reflections, and the last one that applies wins. The sensor record says so (``S_WALL_HIT``):
  the behaviour ends an action there with r = -1 (H:339-341). With ``unwrapped_aim_headings``
  a robot whose heading was last set by an aim towards x = 0 (its behaviour says so, CMD_AIMED ->
  ``S_AIMED``) is never reflected: the simulator's LBA leaves that heading negative and its wall
  test matches only [0, 360] deg.

Nothing here draws random numbers: the reflection takes its uniform from the world's noise array
(``NZ_REFLECT``), drawn by the caller from the trial's seed.
"""

from __future__ import annotations

import math

import numpy as np

from kobot.controller.geometry import wrap_angle_rad
from kobot.controller.jit import hot_jitable, jitable
from kobot.world.config import (
    P_ARENA_H_M,
    P_ARENA_W_M,
    P_BLOCKED_MOVE_DISTANCE_M,
    P_UNWRAPPED_AIM_HEADINGS,
    P_WALL_REFLECT_DISTANCE_M,
)
from kobot.world.layout import (
    NZ_REFLECT,
    PI,
    S_AIMED,
    S_BLOCKED,
    S_WALL_HIT,
    W_COS_THETA,
    W_PREV_X,
    W_PREV_Y,
    W_SIN_THETA,
    W_THETA,
    W_X,
    W_Y,
)


@hot_jitable
def _count_within(xs, ys, lo, hi, x, y, d2):
    """How many robots j in [lo, hi) have (xs[j], ys[j]) within sqrt(d2) of (x, y): a count
    without branches over an unsigned index, which the compiler runs four robots at a time
    (see world.sensors.near_count)."""
    count = 0
    for j in range(lo, hi):
        u = np.uint64(j)
        dx = xs[u] - x
        dy = ys[u] - y
        count += dx * dx + dy * dy <= d2
    return count


@jitable
def block_moves(params, wt, st):
    """Undo, in index order, every move that ends within blocked_move_distance_m of another
    robot (lower indices where they ended up, higher ones where they started); S_BLOCKED says
    which. A robot that did not move is never blocked."""
    n = wt.shape[1]
    d = params[P_BLOCKED_MOVE_DISTANCE_M]
    d2 = d * d
    xs = wt[W_X]
    ys = wt[W_Y]
    px = wt[W_PREV_X]
    py = wt[W_PREV_Y]
    for i in range(n):
        xi = xs[i]
        yi = ys[i]
        near = 0
        if xi != px[i] or yi != py[i]:
            near = (_count_within(xs, ys, 0, i, xi, yi, d2)
                    + _count_within(px, py, i + 1, n, xi, yi, d2))
        if near > 0:
            xs[i] = px[i]
            ys[i] = py[i]
            st[i, S_BLOCKED] = 1.0
        else:
            st[i, S_BLOCKED] = 0.0


@jitable
def _set_heading(wt, i, theta):
    th = wrap_angle_rad(theta)
    wt[W_THETA, i] = th
    wt[W_COS_THETA, i] = math.cos(th)
    wt[W_SIN_THETA, i] = math.sin(th)


@jitable
def reflect_at_walls(params, wt, nt, st):
    """Turn every robot near a wall and heading at it to a random heading away from it
    (uniform over the half-plane, from nt[i, NZ_REFLECT]); S_WALL_HIT says which. With
    unwrapped_aim_headings, a robot aimed (S_AIMED) towards x = 0 is left alone."""
    n = wt.shape[1]
    d = params[P_WALL_REFLECT_DISTANCE_M]
    w = params[P_ARENA_W_M]
    h = params[P_ARENA_H_M]
    unwrapped = params[P_UNWRAPPED_AIM_HEADINGS] != 0.0
    for i in range(n):
        x = wt[W_X, i]
        y = wt[W_Y, i]
        c = wt[W_COS_THETA, i]
        s = wt[W_SIN_THETA, i]
        if unwrapped and st[i, S_AIMED] != 0.0 and c < 0.0:
            st[i, S_WALL_HIT] = 0.0  # the simulator's heading is negative: no wall matches it
            continue
        spread = (nt[i, NZ_REFLECT] - 0.5) * PI
        hit = False
        new = 0.0
        if x >= w - d and c >= 0.0:
            hit = True
            new = PI + spread
        if x <= d and c <= 0.0:
            hit = True
            new = spread
        if y >= h - d and s >= 0.0:
            hit = True
            new = -0.5 * PI + spread
        if y <= d and s <= 0.0:
            hit = True
            new = 0.5 * PI + spread
        if hit:
            _set_heading(wt, i, new)
            st[i, S_WALL_HIT] = 1.0
        else:
            st[i, S_WALL_HIT] = 0.0
