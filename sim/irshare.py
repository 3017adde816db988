"""The batch simulator's model of SRLA's Q-table exchange over the RnB board's infrared link
(issue 26, item 5; the link itself: docs/design/ir-link.md and kobot.controller.irlink).

With ``SimSetup(sharing="wifi")`` (the default) two robots that start waiting with each other
merge their tables at once and without loss (:func:`kobot.sim.engine.share`). With
``sharing="ir"`` the same meeting rule (:func:`kobot.controller.behaviours.srla.may_merge`)
*starts* an exchange, which then has to get both tables across the link:

- each table is encoded as the robot would send it (``kobot.controller.irshare.table_message``:
  a 2-byte header, then ``irlink.encode_q_table``'s 8-bit codes, the shorter of dense and
  "visited entries only"; :func:`message_bytes` gives the encoder's length, checked against it
  in tests) and cut into frames (``irlink.fragment``);
- the tables go one after the other (the link is half duplex): first the initiator's, then the
  partner's, each frame costing the listen-before-talk idle time plus its airtime at the link's
  guaranteed rate (``irlink.frame_airtime_s``, worst case), so the time of an exchange is
  ``irlink.transfer_time_s`` of each table;
- a frame is lost with the frame-error rate of its length, ``1 - (1 - p) ** marks``, for the
  per-mark symbol error rate ``ir_symbol_error_rate`` (default: the emulator's fault rate of the
  same name, kobot.emulator.faults, 1e-4) and the frame's marks in irlink's line code; a lost
  frame is sent again;
- time on the link counts only while each robot sees the other in one of its RnB sectors, as
  the world reports them (range, bearing sector and the nearest-object-per-sector occlusion of
  kobot.world.sensors); a frame in flight when the partner drops out of sight is lost;
- the exchange is dropped (and counted) when either robot stops waiting with the other before
  both tables are across; a table already across stays merged;
- a receiver merges the table as it was when the exchange started, decoded from its 8-bit
  codes (quantisation error at most 0.504), with SRLA's merge (entry-wise max).

Not modelled here: contention between several exchanging pairs within range of each other
(the emulator's link model has collisions), acknowledgements and their airtime.

The frame-loss draws come from a fourth per-trial stream (``ir_generator``): one uniform per
robot and step, drawn only when ``sharing="ir"``, so other runs draw exactly what they drew
before. Within a step, one uniform decides several frames: after a frame's outcome the uniform
is rescaled to [0, 1) within the outcome's interval (as in arithmetic decoding), which keeps the
draws exact in distribution and the same in both engines.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from kobot.controller import irlink
from kobot.controller.behaviours.layout import CMD_PARTNER_ID, CMD_SHARE, CMD_WAITING, N_RNB_SECTORS
from kobot.controller.behaviours.srla import may_merge
from kobot.controller.irshare import SHARINGS, TABLE_HEADER_BYTES
from kobot.controller.jit import jitable
from kobot.emulator.faults import FaultConfig
from kobot.sim.exchange import exchange_partner
from kobot.world.layout import S_RNB_ID

#: the emulator's default per-mark symbol error rate of the IR data link (one source)
DEFAULT_SYMBOL_ERROR_RATE = FaultConfig().ir_symbol_error_rate
SHARING_NAMES = SHARINGS   # the robot's names (kobot.controller.irshare)
SHARING_WIFI = 0
SHARING_IR = 1

#: codes on the link: the encoder's default
IR_BITS = 8
_STREAM_IR_LINK = 3   # after placement, behaviour and world noise (kobot.sim.engine)
irlink_Q_MIN = irlink.Q_MIN   # module-level floats: numba reads them as constants
irlink_Q_MAX = irlink.Q_MAX

# ---- the link's parameters as the compiled loop reads them (one float array) ------------------
IRP_SHARING = 0          # SHARING_WIFI / SHARING_IR
IRP_BITS = 1             # bits per code
IRP_PER_FRAME_BYTES = 2  # table bytes per frame (payload minus the fragment header)
IRP_FRAGMENT_BYTES = 3
IRP_HEADER_BYTES = 4     # before the encoded table: partner and tag (kobot.controller.irshare)
IRP_FRAME_S = 5          # + b, b = 0..MAX_PAYLOAD_BYTES: LBT idle + airtime of a frame of b bytes
IRP_FER = IRP_FRAME_S + irlink.MAX_PAYLOAD_BYTES + 1   # + b: frame-error rate of that frame
IRP_SIZE = IRP_FER + irlink.MAX_PAYLOAD_BYTES + 1

# ---- per robot: the exchange it is in (the initiator holds the progress) -----------------------
IRS_PEER = 0          # the other robot of its exchange, -1 for none
IRS_HOLDER = 1        # 1 at the initiator, which keeps the fields below
IRS_DIRECTION = 2     # 0: the initiator's table is on the link, 1: the partner's
IRS_FRAME = 3         # frame of the current table being sent
IRS_ELAPSED_S = 4     # time spent on that frame so far
IRS_BYTES = 5         # + direction: encoded length of each table
IRS_SIZE = 7

# ---- per trial: counters ---------------------------------------------------------------------
IRC_STARTED = 0       # exchanges begun on the meeting rule
IRC_COMPLETED = 1     # both tables across
IRC_DROPPED = 2       # a robot stopped waiting before both tables were across
IRC_TABLES = 3        # tables delivered (two per completed exchange, maybe one per dropped)
IRC_FRAMES_SENT = 4   # frames put on the link, retransmissions included
IRC_FRAMES_FAILED = 5  # of those, lost to bit errors or to the partner leaving sight
IRC_SIZE = 6
IRC_NAMES = ("started", "completed", "dropped", "tables_delivered", "frames_sent",
             "frames_failed")


def sharing_code(name: str) -> int:
    if name not in SHARING_NAMES:
        raise ValueError(f"sharing must be one of {', '.join(SHARING_NAMES)}, got {name!r}")
    return SHARING_NAMES.index(name)


def frame_marks(payload_bytes: int, link: irlink.IrLinkParams = irlink.RNB_IR_LINK) -> int:
    """Marks of a frame with payload_bytes in irlink's line code (start mark, one per symbol, stop)."""
    return (len(irlink.frame_durations_us(bytes(payload_bytes + link.frame_overhead_bytes),
                                          link)) + 1) // 2


def frame_error_rate(payload_bytes: int, symbol_error_rate: float) -> float:
    """Probability that at least one mark of the frame is received off by a unit (the frame is
    then refused by its CRC)."""
    marks = frame_marks(payload_bytes)
    return -math.expm1(marks * math.log1p(-symbol_error_rate)) if symbol_error_rate < 1 else 1.0


def link_params(sharing: str, symbol_error_rate: float = 0.0,
                link: irlink.IrLinkParams = irlink.RNB_IR_LINK) -> np.ndarray:
    """The float array the compiled loop reads, from kobot.controller.irlink (the one source)."""
    if not (0.0 <= symbol_error_rate < 1.0 and math.isfinite(symbol_error_rate)):
        raise ValueError(f"ir_symbol_error_rate must be in [0, 1), got {symbol_error_rate!r}")
    p = np.zeros(IRP_SIZE)
    p[IRP_SHARING] = sharing_code(sharing)
    p[IRP_BITS] = IR_BITS
    p[IRP_PER_FRAME_BYTES] = irlink.MAX_PAYLOAD_BYTES - irlink.FRAGMENT_BYTES
    p[IRP_FRAGMENT_BYTES] = irlink.FRAGMENT_BYTES
    p[IRP_HEADER_BYTES] = TABLE_HEADER_BYTES
    for b in range(irlink.MAX_PAYLOAD_BYTES + 1):
        p[IRP_FRAME_S + b] = (link.lbt_idle_t * link.t_s
                              + irlink.frame_airtime_s(b, link, worst_case=True))
        p[IRP_FER + b] = frame_error_rate(b, symbol_error_rate)
    return p


def ir_generator(seed: int, trial: int) -> np.random.Generator:
    """The trial's frame-loss stream, independent of its other three (kobot.sim.engine)."""
    child = np.random.SeedSequence(entropy=seed, spawn_key=(trial, _STREAM_IR_LINK))
    return np.random.Generator(np.random.PCG64(child))


def new_ir_state(n_trials: int, n_robots: int) -> np.ndarray:
    s = np.zeros((n_trials, n_robots, IRS_SIZE))
    s[:, :, IRS_PEER] = -1.0
    return s


def check_setup(setup) -> None:
    """A SimSetup's sharing options (called from SimSetup.__post_init__)."""
    sharing_code(setup.sharing)
    link_params(setup.sharing, setup.ir_symbol_error_rate)  # the rate's range
    if setup.sharing == "ir" and setup.behaviour_params.sharing_rule != "pair-max-at-wait":
        raise ValueError(f"sharing = 'ir' carries the thesis' pair exchange only; the profile's "
                         f"sharing_rule is {setup.behaviour_params.sharing_rule!r} (use "
                         "'pair-max-at-wait' or sharing = 'wifi')")


@dataclass
class IrRun:
    """The link's arrays of a run (what the loop reads and writes) and its frame-loss
    generators; carried in RunState so that a resumed run goes on bit for bit."""

    params: np.ndarray     # (IRP_SIZE,)
    state: np.ndarray      # (n_trials, n_robots, IRS_SIZE)
    counts: np.ndarray     # (n_trials, IRC_SIZE) int64
    snapshot: np.ndarray   # (n_trials, n_robots, n_states, n_actions); (n_trials, 1, 1, 1) unused
    generators: list       # one per trial; empty when unused

    @property
    def active(self) -> bool:
        return int(self.params[IRP_SHARING]) == SHARING_IR

    @classmethod
    def new(cls, setup, seed: int, trial_ids, q_shape) -> IrRun:
        n_trials, n = int(q_shape[0]), int(q_shape[1])
        params = link_params(setup.sharing, setup.ir_symbol_error_rate)
        active = setup.sharing == "ir"
        snap = np.full(q_shape if active else (n_trials, 1, 1, 1), np.nan)
        gens = [ir_generator(seed, int(k)) for k in trial_ids] if active else []
        return cls(params, new_ir_state(n_trials, n), np.zeros((n_trials, IRC_SIZE), np.int64),
                   snap, gens)

    def draw(self, k: int) -> np.ndarray:
        """The uniforms of the next k steps, (n_trials, k, n_robots); a stand-in when unused."""
        n_trials, n = self.state.shape[0], self.state.shape[1]
        if not self.active:
            return _UNUSED_UNIFORMS
        out = np.empty((n_trials, k, n))
        for t, g in enumerate(self.generators):
            g.random(out=out[t])
        return out

    def copy(self) -> IrRun:
        return IrRun(self.params.copy(), self.state.copy(), self.counts.copy(),
                     self.snapshot.copy(), [copy.deepcopy(g) for g in self.generators])

    def select(self, pos) -> IrRun:
        gens = [copy.deepcopy(self.generators[k]) for k in pos] if self.generators else []
        return IrRun(self.params.copy(), self.state[pos].copy(), self.counts[pos].copy(),
                     self.snapshot[pos].copy(), gens)

    @staticmethod
    def join(parts: list, order) -> IrRun | None:
        if any(p is None for p in parts):
            return None
        gens = [g for p in parts for g in p.generators]
        return IrRun(parts[0].params.copy(),
                     np.concatenate([p.state for p in parts])[order],
                     np.concatenate([p.counts for p in parts])[order],
                     np.concatenate([p.snapshot for p in parts])[order],
                     [gens[k] for k in order] if gens else [])


_UNUSED_UNIFORMS = np.zeros((1, 1, 1))


def wifi_arrays(n_trials: int, n_robots: int) -> tuple:
    """The loop's IR arguments (params, state, counts, snapshot, uniforms) of a Wi-Fi run."""
    r = IrRun(link_params("wifi"), new_ir_state(n_trials, n_robots),
              np.zeros((n_trials, IRC_SIZE), np.int64), np.full((n_trials, 1, 1, 1), np.nan), [])
    return r.params, r.state, r.counts, r.snapshot, r.draw(1)


# =================================================================================================
# compiled part (numba's subset)
# =================================================================================================
@jitable
def message_bytes(q, bits):
    """Length of irlink.encode_q_table(q, bits=bits) with no baseline: the shorter of dense and
    sparse (bitmap of the visited entries, then their codes)."""
    n = q.shape[0] * q.shape[1]
    visited = 0
    for s in range(q.shape[0]):
        for a in range(q.shape[1]):
            if not math.isnan(q[s, a]):
                visited += 1
    width = bits // 8
    dense = 4 + n * width
    sparse = 4 + (n + 7) // 8 + visited * width
    return min(dense, sparse)


@jitable
def frames_of(message, per_frame):
    return max(1, (message + per_frame - 1) // per_frame)


@jitable
def frame_payload_bytes(irp, message, k):
    """Payload bytes of frame k of a message (as irlink.fragment cuts it)."""
    per = int(irp[IRP_PER_FRAME_BYTES])
    chunk = min(per, message - k * per)
    return int(irp[IRP_FRAGMENT_BYTES]) + max(0, chunk)


@jitable
def merge_decoded(q_mine, q_sent, bits):
    """merge_q of q_sent as the receiver decodes it from its codes (irlink.quantise/dequantise)."""
    step = (irlink_Q_MAX - irlink_Q_MIN) / ((1 << bits) - 2)
    top = (1 << bits) - 1
    for s in range(q_sent.shape[0]):
        for a in range(q_sent.shape[1]):
            v = q_sent[s, a]
            if math.isnan(v):
                continue
            code = 1.0 + np.rint((v - irlink_Q_MIN) / step)
            code = min(max(code, 1.0), float(top))
            r = min(irlink_Q_MIN + (code - 1.0) * step, irlink_Q_MAX)
            mine = q_mine[s, a]
            if math.isnan(mine) or r > mine:
                q_mine[s, a] = r


@jitable
def sees(st, i, j):
    """Robot i's RnB board reports robot j in one of its sectors."""
    for k in range(N_RNB_SECTORS):
        if st[i, S_RNB_ID + k] == j:
            return True
    return False


@jitable
def still_waiting_together(ct, i, j):
    """An exchange under way goes on while SRLA's rule still lets the pair merge (i waits with
    j, j with i): srla.may_merge, as when it started."""
    return may_merge(i, ct[i, CMD_WAITING] == 1.0, int(ct[i, CMD_PARTNER_ID]), j,
                     ct[j, CMD_WAITING] == 1.0, int(ct[j, CMD_PARTNER_ID]))


@jitable
def end_exchange(irs, i, j):
    irs[i, IRS_PEER] = -1.0
    irs[j, IRS_PEER] = -1.0
    irs[i, IRS_HOLDER] = 0.0
    irs[i, IRS_ELAPSED_S] = 0.0


@jitable
def advance_exchange(irp, qt, qsnap, irs, irc, i, j, u, dt_s):
    """dt_s of link time for the exchange held by i; returns 1 when it completed."""
    x = u
    budget = dt_s
    while True:
        direction = int(irs[i, IRS_DIRECTION])
        k = int(irs[i, IRS_FRAME])
        message = int(irs[i, IRS_BYTES + direction])
        b = frame_payload_bytes(irp, message, k)
        need = irp[IRP_FRAME_S + b] - irs[i, IRS_ELAPSED_S]
        if need > budget:
            irs[i, IRS_ELAPSED_S] += budget
            return 0
        budget -= need
        irs[i, IRS_ELAPSED_S] = 0.0
        irc[IRC_FRAMES_SENT] += 1
        p = irp[IRP_FER + b]
        if x < p:  # lost: the same frame again
            irc[IRC_FRAMES_FAILED] += 1
            x = x / p
            continue
        x = (x - p) / (1.0 - p)
        if x >= 1.0:
            x = 0.9999999999999999
        k += 1
        if k < frames_of(message, int(irp[IRP_PER_FRAME_BYTES])):
            irs[i, IRS_FRAME] = k
            continue
        # the whole table is across: the receiver merges it
        if direction == 0:
            merge_decoded(qt[j], qsnap[i], int(irp[IRP_BITS]))
        else:
            merge_decoded(qt[i], qsnap[j], int(irp[IRP_BITS]))
        irc[IRC_TABLES] += 1
        if direction == 0:
            irs[i, IRS_DIRECTION] = 1.0
            irs[i, IRS_FRAME] = 0.0
            continue
        end_exchange(irs, i, j)
        irc[IRC_COMPLETED] += 1
        return 1


@jitable
def start_exchange(irp, qt, qsnap, irs, i, j):
    for s in range(qt.shape[1]):
        for a in range(qt.shape[2]):
            qsnap[i, s, a] = qt[i, s, a]
            qsnap[j, s, a] = qt[j, s, a]
    bits = int(irp[IRP_BITS])
    irs[i, IRS_PEER] = j
    irs[j, IRS_PEER] = i
    irs[i, IRS_HOLDER] = 1.0
    irs[i, IRS_DIRECTION] = 0.0
    irs[i, IRS_FRAME] = 0.0
    irs[i, IRS_ELAPSED_S] = 0.0
    irs[i, IRS_BYTES] = irp[IRP_HEADER_BYTES] + message_bytes(qt[i], bits)
    irs[i, IRS_BYTES + 1] = irp[IRP_HEADER_BYTES] + message_bytes(qt[j], bits)


@jitable
def ir_share_step(irp, qt, qsnap, ct, st, irs, irc, u, dt_s):
    """One step of the IR exchanges of one trial (after the world step: st holds the readings
    at the step's end). Pending exchanges go on (or are dropped), then the meeting rule starts
    new ones. u: one uniform per robot. Returns the exchanges completed in this step."""
    n = ct.shape[0]
    completed = 0
    for i in range(n):
        if irs[i, IRS_HOLDER] != 1.0:
            continue
        j = int(irs[i, IRS_PEER])
        if not still_waiting_together(ct, i, j):
            end_exchange(irs, i, j)
            irc[IRC_DROPPED] += 1
        elif not (sees(st, i, j) and sees(st, j, i)):
            if irs[i, IRS_ELAPSED_S] > 0.0:  # the frame on the link is lost
                irs[i, IRS_ELAPSED_S] = 0.0
                irc[IRC_FRAMES_SENT] += 1
                irc[IRC_FRAMES_FAILED] += 1
        else:
            completed += advance_exchange(irp, qt, qsnap, irs, irc, i, j, u[i], dt_s)
    for i in range(n):
        if ct[i, CMD_SHARE] != 1.0:
            continue  # the common case, answered before the rule is asked
        j = exchange_partner(ct, i)
        if j < 0:
            continue
        if irs[i, IRS_PEER] >= 0.0 or irs[j, IRS_PEER] >= 0.0:
            continue  # one of them is still in another exchange
        start_exchange(irp, qt, qsnap, irs, i, j)
        irc[IRC_STARTED] += 1
    return completed


__all__ = ["IRC_NAMES", "SHARING_NAMES", "ir_generator", "ir_share_step", "link_params",
           "message_bytes", "new_ir_state"]
