"""The Q-table of RLA/SRLA: epsilon-greedy choice, the update, and the SRLA merge.

Rows are states (landmark 0..n-1, then "no landmark"), columns are actions. NaN marks an entry
never visited: it is never chosen greedily and never wins a merge.
"""

from __future__ import annotations

import math

from kobot.controller.jit import jitable

from .layout import (
    EPS_VDBE,
    Q_FIRST_TAKE_REWARD,
    STATE_LAST_REWARD,
    STATE_N_UPDATES,
    STATE_VDBE_EPS,
)


@jitable
def pick_index(u, n):
    """Uniform u in [0, 1) -> index 0..n-1 (guarding against u rounding up to n)."""
    i = int(u * n)
    if i >= n:
        i = n - 1
    return i


@jitable
def choose_action(q, row, epsilon, u_decide, u_pick):
    """Epsilon-greedy over the row: explore with probability epsilon, else the best visited entry.

    A row with no visited entry explores. Equal best values are broken uniformly at random, so
    a table full of equal rewards does not bias the robot towards the first action.
    """
    n = q.shape[1]
    if u_decide < epsilon:
        return pick_index(u_pick, n)
    best = -math.inf
    count = 0
    for a in range(n):
        v = q[row, a]
        if math.isnan(v):
            continue
        if v > best:
            best = v
            count = 1
        elif v == best:
            count += 1
    if count == 0:
        return pick_index(u_pick, n)
    k = pick_index(u_pick, count)
    for a in range(n):
        if q[row, a] == best:
            if k == 0:
                return a
            k -= 1
    return n - 1  # not reached: the loop above always finds the k-th best


@jitable
def choose_action_empty_as_zero(q, row, epsilon, u_decide, u_pick):
    """Epsilon-greedy as the reference simulator does it: an empty entry counts as 0 and the
    lowest index wins among equal best values (numpy's argmax over a table of zeros)."""
    n = q.shape[1]
    if u_decide < epsilon:
        return pick_index(u_pick, n)
    best = -math.inf
    best_a = 0
    for a in range(n):
        v = q[row, a]
        if math.isnan(v):
            v = 0.0
        if v > best:
            best = v
            best_a = a
    return best_a


@jitable
def update_q(q, row, action, reward, params, state):
    """Q(s, a) <- (1 - alpha) Q(s, a) + alpha r (gamma = 0: no bootstrapping)."""
    alpha = params.alpha
    old = q[row, action]
    if math.isnan(old):
        if int(params.q_first) == Q_FIRST_TAKE_REWARD:
            q[row, action] = reward
        else:
            q[row, action] = alpha * reward
    else:
        q[row, action] = (1.0 - alpha) * old + alpha * reward
    state[STATE_N_UPDATES] += 1.0
    state[STATE_LAST_REWARD] = reward
    if int(params.eps_schedule) == EPS_VDBE:
        # VDBE (the reference simulator, HEADER.py updateRLparameters at b61e1d7): the state's
        # epsilon moves by 1/n_actions towards f = (1 - e)/(1 + e), e = exp(-|dQ| / sigma); an
        # empty entry counts as 0, as in the simulator's table of zeros
        before = 0.0 if math.isnan(old) else old
        e = math.exp(-abs(q[row, action] - before) / params.vdbe_sigma)
        f = (1.0 - e) / (1.0 + e)
        delta = 1.0 / q.shape[1]
        k = STATE_VDBE_EPS + row
        state[k] = delta * f + (1.0 - delta) * state[k]


@jitable
def merge_q(q_mine, q_other):
    """SRLA merge, in place: per entry the higher value wins; unvisited (NaN) never wins.

    Returns how many entries of q_mine changed. Shapes must match (the caller checks: a table
    from the network is validated before it gets here).
    """
    changed = 0
    n_states, n_actions = q_mine.shape
    for s in range(n_states):
        for a in range(n_actions):
            other = q_other[s, a]
            if math.isnan(other):
                continue
            mine = q_mine[s, a]
            if math.isnan(mine) or other > mine:
                q_mine[s, a] = other
                changed += 1
    return changed


@jitable
def merge_q_empty_as_zero(q_mine, q_other):
    """Entry-wise max, in place, with an empty (NaN) entry counting as 0: the reference
    simulator's maximum over tables of zeros (HEADER.py talk at b61e1d7). An entry stays empty
    only when both are. Returns how many entries of q_mine changed."""
    changed = 0
    n_states, n_actions = q_mine.shape
    for s in range(n_states):
        for a in range(n_actions):
            other = q_other[s, a]
            mine = q_mine[s, a]
            # Without branches (the compiler turns these into selects over a row at a time; the
            # simulator pools every robot on the cue each step this way, measured: 1/5 of a
            # thesis-code robot-step when it branched). Entry by entry:
            # - other empty: mine, or 0 when mine < 0 (max(mine, 0); an empty mine stays empty);
            # - mine empty, other not: other unless other < 0 (max(0, other) = the empty 0 stands);
            # - neither empty: the larger.
            zero = math.isnan(other) & (mine < 0.0)
            take = (not math.isnan(other)) & ((math.isnan(mine) & (other >= 0.0)) | (other > mine))
            q_mine[s, a] = other if take else (0.0 if zero else mine)
            changed += take | zero
    return changed


@jitable
def copy_q(q_dst, q_src):
    """q_dst takes q_src's entries (a robot adopting a merged table)."""
    n_states, n_actions = q_dst.shape
    for s in range(n_states):
        for a in range(n_actions):
            q_dst[s, a] = q_src[s, a]


@jitable
def average_q(q_a, q_b):
    """Both tables become their entry-wise mean rounded to 3 decimals (the reference simulator's
    TableCompare at 03d9b2e), an empty entry counting as 0 and staying empty when both are."""
    n_states, n_actions = q_a.shape
    for s in range(n_states):
        for a in range(n_actions):
            x = q_a[s, a]
            y = q_b[s, a]
            if math.isnan(x) and math.isnan(y):
                continue
            if math.isnan(x):
                x = 0.0
            if math.isnan(y):
                y = 0.0
            # numpy's round to 3 decimals, written out so both engines give the same bits
            m = math.floor((x + y) / 2.0 * 1000.0 + 0.5) / 1000.0
            q_a[s, a] = m
            q_b[s, a] = m
