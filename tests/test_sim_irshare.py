"""The batch simulator's infrared link for SRLA (sim/irshare.py): tables cross in the time the
link needs for them, only while the pair waits together in sight, with frame loss, and a run is
the same in both engines, split or resumed."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kobot.controller import irlink
from kobot.controller.behaviours.layout import CMD_PARTNER_ID, CMD_SHARE, CMD_SIZE, CMD_WAITING
from kobot.controller.behaviours.qtable import merge_q
from kobot.controller.irshare import SHARINGS, table_message
from kobot.sim import irshare as IR
from kobot.sim.engine import SimSetup, join_trials, select_trials, simulate
from kobot.sim.experiment_config import SHARINGS as EXPERIMENT_SHARINGS
from kobot.world import engine as W

SHORT = SimSetup.thesis("srla", 1.4, 2.8, 0.3, 6, duration_s=400.0).with_(sharing="ir")


def tables(shape=(7, 44)):
    """Q-tables with a random share of entries visited, values in the channel's range."""
    def build(args):
        frac, seed = args
        rng = np.random.default_rng(seed)
        q = rng.uniform(irlink.Q_MIN, irlink.Q_MAX, shape)
        q[rng.random(shape) >= frac] = np.nan
        return q
    return st.tuples(st.floats(0, 1), st.integers(0, 2**32 - 1)).map(build)


@settings(max_examples=60, deadline=None)
@given(tables())
def test_the_simulated_table_length_is_the_encoders(q):
    assert IR.message_bytes(q, 8) == len(irlink.encode_q_table(q, bits=8))
    assert IR.message_bytes(q, 16) == len(irlink.encode_q_table(q, bits=16))


@settings(max_examples=60, deadline=None)
@given(tables(), tables())
def test_a_receiver_merges_the_table_it_decodes_from_the_link(mine, sent):
    expected = mine.copy()
    merge_q(expected, irlink.decode_q_table(irlink.encode_q_table(sent)))
    got = mine.copy()
    IR.merge_decoded(got, sent, 8)
    np.testing.assert_array_equal(got, expected)


def _pair(n=2):
    """Two robots that start waiting with each other and see each other (sectors 0 and 4)."""
    ct = np.zeros((n, CMD_SIZE))
    ct[:, CMD_PARTNER_ID] = -1
    for i, j in ((0, 1), (1, 0)):
        ct[i, CMD_WAITING] = 1.0
        ct[i, CMD_PARTNER_ID] = j
    ct[0, CMD_SHARE] = ct[1, CMD_SHARE] = 1.0
    sense = np.zeros((n, W.S_SIZE_MECH))
    sense[:, W.S_RNB_ID:W.S_RNB_ID + 8] = -1
    sense[0, W.S_RNB_ID + 0] = 1
    sense[1, W.S_RNB_ID + 4] = 0
    return ct, sense


def _exchange(q0, q1, *, ser=0.0, dt_s=0.01, max_s=60.0, blocked=lambda t: False,
              wait_s=math.inf, seed=0):
    """Drive ir_share_step for one pair; returns (time of completion or None, counters, q)."""
    irp = IR.link_params("ir", ser)
    qt = np.stack([q0, q1]).copy()
    snap = np.full_like(qt, np.nan)
    irs = IR.new_ir_state(1, 2)[0]
    irc = np.zeros(IR.IRC_SIZE, np.int64)
    ct, sense = _pair()
    rng = np.random.default_rng(seed)
    t = 0.0
    IR.ir_share_step(irp, qt, snap, ct, sense, irs, irc, rng.random(2), dt_s)  # starts it
    ct[:, CMD_SHARE] = 0.0
    while t < max_s:
        if t + dt_s > wait_s:
            ct[:, CMD_WAITING] = 0.0
        s = sense.copy()
        if blocked(t):
            s[0, W.S_RNB_ID] = -1
        done = IR.ir_share_step(irp, qt, snap, ct, s, irs, irc, rng.random(2), dt_s)
        t += dt_s
        if done:
            return t, irc, qt
        if irs[0, IR.IRS_PEER] < 0:
            return None, irc, qt
    return None, irc, qt


def _table(frac, seed=1, shape=(7, 44)):
    rng = np.random.default_rng(seed)
    q = rng.uniform(0, 200, shape)
    q[rng.random(shape) >= frac] = np.nan
    return q


def test_both_tables_cross_in_the_links_transfer_time_one_after_the_other():
    q0, q1 = _table(1.0, 1), _table(0.3, 2)
    t, irc, qt = _exchange(q0, q1, dt_s=0.001)
    need = (irlink.transfer_time_s(len(table_message(q0, 1, 1)))
            + irlink.transfer_time_s(len(table_message(q1, 0, 1))))
    assert need - 0.001 <= t <= need + 0.002
    frames = sum(len(irlink.fragment(table_message(q, 0, 1))) for q in (q0, q1))
    assert frames == 7 + 3                        # 314 B dense; 30 % visited: sparse, 3 frames
    assert list(irc) == [1, 1, 0, 2, frames, 0]
    for mine, other in ((0, q1), (1, q0)):
        expected = (q0 if mine == 0 else q1).copy()
        merge_q(expected, irlink.decode_q_table(irlink.encode_q_table(other)))
        np.testing.assert_array_equal(qt[mine], expected)


def test_the_link_makes_no_progress_while_the_partner_is_out_of_sight():
    q0, q1 = _table(0.5, 3), _table(0.5, 4)
    free, _, _ = _exchange(q0, q1)
    late, irc, _ = _exchange(q0, q1, blocked=lambda t: 0.2 <= t < 1.2)
    assert late >= free + 1.0 - 0.02
    assert irc[IR.IRC_FRAMES_FAILED] == 1   # the frame on air when sight was lost


def test_an_exchange_that_outlasts_the_wait_is_dropped_and_counted():
    q0, q1 = _table(1.0, 5), _table(1.0, 6)   # 2 x 312 B: about 5.8 s at the guaranteed rate
    t, irc, qt = _exchange(q0, q1, wait_s=4.0)
    assert t is None
    assert irc[IR.IRC_DROPPED] == 1 and irc[IR.IRC_COMPLETED] == 0
    assert irc[IR.IRC_TABLES] == 1           # the first table had crossed and stays merged
    np.testing.assert_array_equal(np.isnan(qt[0]), np.isnan(q0))


def test_symbol_errors_cost_retransmissions_at_the_frame_error_rate():
    q0, q1 = _table(1.0, 7), _table(1.0, 8)
    sent = failed = 0
    for seed in range(40):
        _, irc, _ = _exchange(q0, q1, ser=3e-3, seed=seed, dt_s=0.05)
        sent += irc[IR.IRC_FRAMES_SENT]
        failed += irc[IR.IRC_FRAMES_FAILED]
    fer = IR.frame_error_rate(48, 3e-3)          # full frames: 48 B of payload, 234 marks
    assert IR.frame_marks(48) == 234 and 0.4 < fer < 0.6
    rate = failed / sent
    se = math.sqrt(fer * (1 - fer) / sent)
    assert abs(rate - fer) < 4 * se + 0.05       # the last frames of a table are shorter


def test_sharing_over_ir_is_identical_in_both_engines_and_counts_every_exchange_it_starts():
    setup = SHORT.with_(ir_symbol_error_rate=1e-3)
    a = simulate(setup, 2, seed=3, engine="python")
    b = simulate(setup, 2, seed=3, engine="numba")
    np.testing.assert_array_equal(a.nas, b.nas)
    np.testing.assert_array_equal(a.final_world, b.final_world)
    np.testing.assert_array_equal(a.merges, b.merges)
    np.testing.assert_array_equal(a.ir_counts, b.ir_counts)
    np.testing.assert_array_equal(a.run_state.q, b.run_state.q)
    c = a.ir_counts.sum(axis=0)
    assert c[IR.IRC_STARTED] > 0 and c[IR.IRC_FRAMES_FAILED] > 0
    assert c[IR.IRC_COMPLETED] == a.merges.sum()
    assert c[IR.IRC_STARTED] >= c[IR.IRC_COMPLETED] + c[IR.IRC_DROPPED]


def _first_merge_step(setup, seed):
    """The first step by whose end a trial has merged a table (bisection over run lengths: a
    shorter run is the prefix of a longer one)."""
    lo, hi = 0, setup.n_steps
    assert simulate(setup, 1, seed=seed).merges.sum() > 0
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if simulate(setup.with_(duration_s=mid * setup.dt_s), 1, seed=seed).merges.sum() > 0:
            hi = mid
        else:
            lo = mid
    return hi


@pytest.mark.parametrize("seed", [3, 5])
def test_over_ir_the_first_table_merges_after_the_meeting_that_merges_it_over_wifi(seed):
    wifi, ir = SHORT.with_(sharing="wifi"), SHORT
    w = _first_merge_step(wifi, seed)
    # the link has its own random stream: until the first meeting the two swarms are one swarm
    before = {"duration_s": w * SHORT.dt_s, "nas_period_s": SHORT.dt_s}
    np.testing.assert_array_equal(simulate(wifi.with_(**before), 1, seed=seed).nas,
                                  simulate(ir.with_(**before), 1, seed=seed).nas)
    i = _first_merge_step(ir, seed)
    p = IR.link_params("ir")
    assert (i - w) * SHORT.dt_s >= 2 * p[IR.IRP_FRAME_S]   # at least a frame each way on the air


def test_an_ir_run_split_over_workers_or_resumed_is_the_same_run():
    whole = simulate(SHORT, [0, 1, 2], seed=4)
    parts = join_trials([simulate(SHORT, [2], seed=4), simulate(SHORT, [0, 1], seed=4)])
    np.testing.assert_array_equal(whole.nas, parts.nas)
    np.testing.assert_array_equal(whole.ir_counts, parts.ir_counts)
    half = simulate(SHORT.with_(duration_s=200.0), [0, 1, 2], seed=4)
    resumed = simulate(SHORT, [0, 1, 2], seed=4, resume=half)
    np.testing.assert_array_equal(whole.nas, resumed.nas)
    np.testing.assert_array_equal(whole.ir_counts, resumed.ir_counts)
    one = simulate(SHORT, [1], seed=4, resume=select_trials(half, [1]))
    np.testing.assert_array_equal(whole.nas[1], one.nas[0])


def test_the_default_frame_loss_is_the_emulators_fault_rate():
    from kobot.emulator.faults import FaultConfig

    assert SHORT.ir_symbol_error_rate == FaultConfig().ir_symbol_error_rate
    marks = sum(1 for k, _ in enumerate(irlink.frame_durations_us(bytes(58))) if k % 2 == 0)
    assert IR.frame_error_rate(48, 1e-4) == pytest.approx(1 - (1 - 1e-4) ** marks)


def test_wifi_runs_draw_nothing_for_the_link():
    wifi = simulate(SHORT.with_(sharing="wifi"), 1, seed=2)
    assert wifi.ir_counts is None
    assert wifi.run_state.ir.generators == []


def test_the_robot_the_simulator_and_experiment_files_know_the_same_sharings():
    assert IR.SHARING_NAMES == SHARINGS == EXPERIMENT_SHARINGS


def test_bad_sharing_options_are_refused_with_what_to_do():
    with pytest.raises(ValueError, match="sharing must be one of wifi, ir"):
        SHORT.with_(sharing="radio")
    with pytest.raises(ValueError, match="ir_symbol_error_rate"):
        SHORT.with_(ir_symbol_error_rate=1.5)
    bp = SHORT.behaviour_params
    with pytest.raises(ValueError, match="pair-max-at-wait"):
        SHORT.with_(behaviour=bp.replace(sharing_rule="cue-max-all"))
