"""The SRLA Q-table exchange of one trial and step, under each profile's sharing rule.

Called by the batch simulator's loop (kobot.sim.engine.run_steps) after the world step; each
function reads the behaviours' commands of the step (CMD_SHARE, CMD_PARTNER_ID, CMD_WAITING)
and merges the tables in place.
"""

from __future__ import annotations

from kobot.controller.behaviours.epsilon import keep_smaller_epsilon
from kobot.controller.behaviours.layout import (
    CMD_PARTNER_ID,
    CMD_SHARE,
    CMD_WAITING,
    SHARE_CUE_MAX_ALL,
    SHARE_MEET_AVERAGE,
)
from kobot.controller.behaviours.qtable import average_q, copy_q, merge_q, merge_q_empty_as_zero
from kobot.controller.behaviours.srla import may_merge
from kobot.controller.jit import jitable


@jitable
def exchange_partner(ct, i):
    """The robot that robot ``i`` starts an exchange with in this step, or -1: ``i`` raised
    CMD_SHARE naming a partner j, SRLA's rule (srla.may_merge, the robots' rule too) lets the two
    merge now, and the pair is not handled at j (when both started this step, the lower index
    takes it). Every sharing of the wait-together rule (Wi-Fi here, IR in kobot.sim.irshare)
    asks it."""
    n = ct.shape[0]
    if ct[i, CMD_SHARE] != 1.0:
        return -1
    j = int(ct[i, CMD_PARTNER_ID])
    if j < 0 or j >= n or j == i:
        return -1
    if not may_merge(i, True, j, j, ct[j, CMD_WAITING] == 1.0, int(ct[j, CMD_PARTNER_ID])):
        return -1
    if ct[j, CMD_SHARE] == 1.0 and j < i:
        return -1  # both started this step: the pair was handled at j
    return j


@jitable
def share_q_tables(qt, ct):
    """SRLA exchange in one trial: a robot that starts waiting with a partner who is waiting with
    it merges tables with it (both ways, so both end with the entry-wise max). Returns the number
    of exchanges."""
    n = ct.shape[0]
    exchanges = 0
    for i in range(n):
        if ct[i, CMD_SHARE] != 1.0:
            continue  # the common case, answered before the rule is asked
        j = exchange_partner(ct, i)
        if j < 0:
            continue
        merge_q(qt[i], qt[j])
        merge_q(qt[j], qt[i])
        exchanges += 1
    return exchanges


@jitable
def share_on_cue(qt, ct):
    """SRLA exchange of the reference simulator at b61e1d7 (HEADER.py talk): every robot that is
    on the cue this step (CMD_SHARE) takes the entry-wise max of all their tables, an empty
    entry counting as 0. Returns the number of robots whose table was pooled with others'
    (0 when fewer than two are on the cue)."""
    n = ct.shape[0]
    first = -1
    members = 0
    for i in range(n):
        if ct[i, CMD_SHARE] != 1.0:
            continue
        members += 1
        if first < 0:
            first = i
        else:
            merge_q_empty_as_zero(qt[first], qt[i])
    if members < 2:
        return 0
    for i in range(first + 1, n):
        if ct[i, CMD_SHARE] == 1.0:
            copy_q(qt[i], qt[first])
    return members


@jitable
def share_at_meetings(bparams, qt, ct, st):
    """SRLA exchange of the reference simulator's talk at 03d9b2e: every pair that met this step
    averages its two tables (each pair once) and both keep the smaller epsilon (st: the trial's
    behaviour states). Returns the number of pairs."""
    n = ct.shape[0]
    pairs = 0
    for i in range(n):
        if ct[i, CMD_SHARE] != 1.0:
            continue
        j = int(ct[i, CMD_PARTNER_ID])
        if j < 0 or j >= n or j == i:
            continue
        if ct[j, CMD_SHARE] == 1.0 and int(ct[j, CMD_PARTNER_ID]) == i and j < i:
            continue  # both reported the meeting: the pair was averaged at j
        average_q(qt[i], qt[j])
        keep_smaller_epsilon(bparams, st[i], st[j])
        pairs += 1
    return pairs


@jitable
def share(bparams, qt, ct, st):
    """The SRLA exchange of one trial and step under the profile's sharing rule."""
    rule = int(bparams.sharing_rule)
    if rule == SHARE_CUE_MAX_ALL:
        return share_on_cue(qt, ct)
    if rule == SHARE_MEET_AVERAGE:
        return share_at_meetings(bparams, qt, ct, st)
    return share_q_tables(qt, ct)
