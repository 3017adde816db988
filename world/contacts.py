"""Contacts: robots never overlap and never leave the arena (Gauss-Seidel relaxation).

The solver's last, contact-free pass over the pairs doubles as the RnB robot-robot pass, so
sensing costs no second pass. A pass visits the pairs in index order (i, then j > i) and skips
a robot i at once when no robot j > i has its centre within sensing reach (a branch-free count
over j that the compiler turns into vector instructions): most robots of a step have no
neighbour at all, and the pairs that are visited are visited in the same order as without the
test, so the results are the same bit for bit.
"""

from __future__ import annotations

import math

from kobot.controller.jit import hot_jitable, jitable
from kobot.world.config import (
    P_ARENA_H_M,
    P_ARENA_W_M,
    P_CONTACT_PASSES,
    P_ROBOT_RADIUS_M,
    P_WALL_CLEARANCE_M,
)
from kobot.world.layout import W_PREV_X, W_PREV_Y, W_X, W_Y
from kobot.world.sensors import (
    clear_sectors,
    near_count,
    rnb_reach,
    robot_pair_seen,
    robots_into_sectors,
)

# separation the contact solver pushes to: a hair beyond touching, so the pair is not seen as
# overlapping again because of rounding
_CONTACT_MARGIN_M = 1e-12


@hot_jitable
def _clamp(v, lo, hi):
    return min(max(v, lo), hi)


@hot_jitable
def _push_apart(wt, i, j, xi, yi, dx, dy, d2, lo, hi_x, hi_y, target):
    """Separate overlapping robots i (at xi, yi) and j (j - i = (dx, dy)) to a centre distance
    of ``target``, each clamped into the arena ([lo, hi]); returns i's new position (j's is
    written)."""
    xs = wt[W_X]
    ys = wt[W_Y]
    px = wt[W_PREV_X]
    py = wt[W_PREV_Y]
    # Push along the pair's line of centres *before* the move, which was contact-free: that
    # keeps each robot on its own side, so two robots meeting head-on cannot pass through each
    # other within one long step.
    nx = px[j] - px[i]
    ny = py[j] - py[i]
    nn = math.sqrt(nx * nx + ny * ny)
    if nn > 0.0:
        nx = nx / nn
        ny = ny / nn
    elif d2 > 0.0:
        nn = math.sqrt(d2)
        nx = dx / nn
        ny = dy / nn
    else:  # coincident now and before: split along x, lower index to -x
        nx = 1.0
        ny = 0.0
    # smallest push s along n with |d + s n| = target
    dn = dx * nx + dy * ny
    push = -dn + math.sqrt(dn * dn - d2 + target * target)
    # each takes half; what a wall stops one of them from taking, the other takes
    nxi = _clamp(xi - 0.5 * push * nx, lo, hi_x)
    nyi = _clamp(yi - 0.5 * push * ny, lo, hi_y)
    rest = push - ((xi - nxi) * nx + (yi - nyi) * ny)
    xj = xs[j]
    yj = ys[j]
    nxj = _clamp(xj + rest * nx, lo, hi_x)
    nyj = _clamp(yj + rest * ny, lo, hi_y)
    rest -= (nxj - xj) * nx + (nyj - yj) * ny
    if rest > 0.0:
        nxi = _clamp(nxi - rest * nx, lo, hi_x)
        nyi = _clamp(nyi - rest * ny, lo, hi_y)
    xs[i] = nxi
    ys[i] = nyi
    xs[j] = nxj
    ys[j] = nyj
    return nxi, nyi


@jitable
def _relax_pass(wt, st, record, r, lo, hi_x, hi_y, reach, target):
    """One Gauss-Seidel pass over the pairs: push every overlapping pair apart. Until the first
    push, with record, the robot-robot RnB readings go into st (they are complete when the
    pass finds no overlap). Returns whether any pair overlapped."""
    n = wt.shape[1]
    xs = wt[W_X]
    ys = wt[W_Y]
    dmin = 2.0 * r
    dmin2 = dmin * dmin
    centre_reach2 = (reach + dmin) * (reach + dmin)
    touched = False
    if record:
        clear_sectors(st, n)
    for i in range(n):
        if near_count(xs, ys, i, centre_reach2) == 0:
            continue  # nothing near i: every pair (i, j > i) would be skipped below
        xi = xs[i]
        yi = ys[i]
        for j in range(i + 1, n):
            dx = xs[j] - xi
            dy = ys[j] - yi
            d2 = dx * dx + dy * dy
            if d2 > centre_reach2:
                continue
            if d2 >= dmin2:
                if record and not touched:
                    robot_pair_seen(wt, st, i, j, dx, dy, d2, dmin, reach)
                continue
            touched = True
            xi, yi = _push_apart(wt, i, j, xi, yi, dx, dy, d2, lo, hi_x, hi_y, target)
    return touched


@jitable
def _send_back_jammed(wt, dmin2):
    """Undo the moves of robots still overlapping until the crowd is contact-free (positions
    before the move were); returns how many robots were sent back."""
    n = wt.shape[1]
    xs = wt[W_X]
    ys = wt[W_Y]
    px = wt[W_PREV_X]
    py = wt[W_PREV_Y]
    sent_back = 0
    for _ in range(n + 1):
        any_overlap = False
        for i in range(n):
            for j in range(i + 1, n):
                dx = xs[j] - xs[i]
                dy = ys[j] - ys[i]
                if dx * dx + dy * dy < dmin2:
                    any_overlap = True
                    for k in (i, j):
                        if xs[k] != px[k] or ys[k] != py[k]:
                            xs[k] = px[k]
                            ys[k] = py[k]
                            sent_back += 1
        if not any_overlap:
            break
    return sent_back


@jitable
def solve_contacts(params, wt, st, record):
    """Contact solver behind resolve_contacts; with record, its final contact-free pass also
    fills the robot-robot RnB readings into st, which saves the sensors a second pass over
    all pairs."""
    n = wt.shape[1]
    xs = wt[W_X]
    ys = wt[W_Y]
    r = params[P_ROBOT_RADIUS_M]
    lo = params[P_WALL_CLEARANCE_M]   # the robot radius unless a profile says otherwise
    hi_x = params[P_ARENA_W_M] - lo
    hi_y = params[P_ARENA_H_M] - lo
    dmin = 2.0 * r
    target = dmin + _CONTACT_MARGIN_M
    reach = rnb_reach(params)
    for i in range(n):
        xs[i] = _clamp(xs[i], lo, hi_x)
        ys[i] = _clamp(ys[i], lo, hi_y)
    for _ in range(int(params[P_CONTACT_PASSES])):
        if not _relax_pass(wt, st, record, r, lo, hi_x, hi_y, reach, target):
            return 0
    # jammed: undo the moves of robots still overlapping until the crowd is contact-free
    sent_back = _send_back_jammed(wt, dmin * dmin)
    if record:
        clear_sectors(st, n)
        robots_into_sectors(params, wt, st)
    return sent_back


@jitable
def resolve_contacts(params, wt):
    """Separate overlapping robots of one trial (state wt) and keep them inside the walls.

    Gauss-Seidel relaxation: every overlapping pair is pushed apart, each robot clamped into
    the arena, until a full pass finds no overlap. Valid while no robot moves 2r or more in
    one step (0.12 m, ~0.23 m/s at dt = 0.512 s), so that every crossing shows up as an
    overlap. If ``contact_passes`` passes do not settle a jam, every robot still in an overlap
    goes back to its position before the move (which was contact-free), repeated until none
    overlaps. So the guarantee holds for any crowd: no two robots closer than 2r, none outside
    the walls. Returns how many robots had to be sent back (0 almost always).
    """
    # wt stands in for the sensor record: with record False it is never touched
    return solve_contacts(params, wt, wt, False)
