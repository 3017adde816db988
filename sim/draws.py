"""The loop's uniforms drawn inside the loop, bit for bit what numpy's PCG64 generators give.

Every trial has its own behaviour and world-noise generators (``np.random.Generator`` over
``PCG64``, from ``(seed, trial)``: engine.trial_generators). The stream layout is fixed: per step
and robot, RAND_PER_STEP behaviour uniforms and ``noise_width`` noise uniforms, in that C order,
as ``g.random(out=...)`` fills a (steps, robots, width) block. The loop used to get those blocks
filled by numpy before each chunk: three behaviour uniforms and, in a world with noise or the
wall reflection, 15-16 noise uniforms per robot-step, most of which the world never reads (the
thesis-code profile reads one: the reflection's). Here the loop steps the generators' own state
itself and produces only the values it reads, jumping over the others; the state left behind is
put back into the numpy generators, so a run continues (or resumes) exactly where numpy would be.
The simulator does this for the world noise; the behaviour's three uniforms, all drawn anyway,
numpy still fills (the loop's own steps measured no cheaper: docs/performance.md).

PCG64 (O'Neill's PCG XSL RR 128/64, as numpy implements it): a 128-bit LCG
``s <- M s + inc (mod 2**128)``; each draw steps first, then outputs ``rotr64(hi ^ lo, hi >> 58)``,
and a double is ``(out >> 11) * 2**-53``. d steps are one affine map ``s <- A_d s + C_d``
(computed here in Python integers), so skipping k values costs one step.

The two primitives, :func:`affine` and :func:`affine_double`, are plain Python integer
arithmetic when run interpreted (``engine="python"``); compiled, :func:`register_compiled` gives
numba twins that do the 128-bit arithmetic in LLVM's i128. Tests hold both to numpy's own draws.
"""

from __future__ import annotations

import numpy as np

from kobot.controller.jit import hot_jitable

_M64 = (1 << 64) - 1
_M128 = (1 << 128) - 1
#: numpy's PCG64 multiplier (PCG_DEFAULT_MULTIPLIER_128)
PCG64_MULTIPLIER = (2549297995355413924 << 64) | 4865540595714422341
_TO_UNIT = 1.0 / 9007199254740992.0  # 2**-53

# a jump table's row: A (hi, lo), C (hi, lo) of s <- A s + C
J_A_HI, J_A_LO, J_C_HI, J_C_LO = 0, 1, 2, 3


# ---- the two primitives (interpreted versions; compiled ones in register_compiled) -------------
def affine(a_hi, a_lo, c_hi, c_lo, s_hi, s_lo):
    """The 128-bit state (s_hi, s_lo) moved by s <- A s + C: (hi, lo)."""
    s = ((((int(a_hi) << 64) | int(a_lo)) * ((int(s_hi) << 64) | int(s_lo))
          + ((int(c_hi) << 64) | int(c_lo))) & _M128)
    return s >> 64, s & _M64


def affine_double(a_hi, a_lo, c_hi, c_lo, s_hi, s_lo):
    """The uniform in [0, 1) PCG64 outputs at the state (s_hi, s_lo) moved by A s + C."""
    hi, lo = affine(a_hi, a_lo, c_hi, c_lo, s_hi, s_lo)
    x = hi ^ lo
    r = hi >> 58
    v = ((x >> r) | (x << ((64 - r) & 63))) & _M64
    return (v >> 11) * _TO_UNIT


@hot_jitable
def draw_block(st, jt, cols, out):
    """One robot-step's block of a stream: out[cols[k]] gets the block's value in column
    cols[k], and st (uint64 [hi, lo]) moves to the start of the next block. jt is the layout's
    jump table (:func:`jump_table`): every row jumps from the block's start, so the draws of a
    block do not wait for each other."""
    s_hi = st[0]
    s_lo = st[1]
    n = cols.shape[0]
    for k in range(n):
        out[cols[k]] = affine_double(jt[k, J_A_HI], jt[k, J_A_LO], jt[k, J_C_HI], jt[k, J_C_LO],
                                     s_hi, s_lo)
    hi, lo = affine(jt[n, J_A_HI], jt[n, J_A_LO], jt[n, J_C_HI], jt[n, J_C_LO], s_hi, s_lo)
    st[0] = hi
    st[1] = lo


# ---- Python side: jump tables and the generators' states ---------------------------------------
def affine_power(steps: int, inc: int) -> tuple[int, int]:
    """(A, C) with s -> A s + C equal to `steps` PCG64 steps of increment inc."""
    a, c = 1, 0                     # the result so far
    pa, pc = PCG64_MULTIPLIER, inc  # the map for 2**bit steps
    while steps:
        if steps & 1:
            a, c = (pa * a) & _M128, (pa * c + pc) & _M128
        pa, pc = (pa * pa) & _M128, (pa * pc + pc) & _M128
        steps >>= 1
    return a, c


def jump_table(width: int, cols, inc: int) -> np.ndarray:
    """(len(cols) + 1, 4) uint64: row k moves a block's start state to the state that outputs
    column cols[k] (cols[k] + 1 steps); the last row to the next block's start (width steps)."""
    cols = [int(c) for c in cols]
    if any(not 0 <= c < width for c in cols) or cols != sorted(set(cols)):
        raise ValueError(f"columns {cols} must be distinct, sorted and within a block of {width}")
    deltas = [c + 1 for c in cols] + [width]
    out = np.empty((len(deltas), 4), dtype=np.uint64)
    for k, d in enumerate(deltas):
        a, c = affine_power(d, inc)
        out[k] = (a >> 64, a & _M64, c >> 64, c & _M64)
    return out


def upcoming_blocks(state, table, cols, width: int, n_blocks: int) -> np.ndarray:
    """(n_blocks, width): the next blocks a stream at state (uint64 [hi, lo]) gives, the
    columns not in cols at 0.5, as the loop would fill them (state is not moved)."""
    st = np.array(state, dtype=np.uint64)
    cols = np.asarray(cols, dtype=np.int64)
    out = np.full((n_blocks, width), 0.5)
    for b in range(n_blocks):
        draw_block(st, table, cols, out[b])
    return out


def no_draws(n_trials: int) -> tuple:
    """The loop's draw arguments when it replays recorded uniforms instead (draws False)."""
    empty = np.zeros((n_trials, 2), np.uint64), np.zeros((n_trials, 1, 4), np.uint64)
    return (False, *empty, np.zeros(0, np.int64), *empty, np.zeros(0, np.int64))


def _pcg64_of(gen: np.random.Generator):
    bg = gen.bit_generator
    if not isinstance(bg, np.random.PCG64):
        raise TypeError(f"the loop draws PCG64 streams only (got {type(bg).__name__})")
    return bg


def stream_arrays(gens, width: int, cols) -> tuple[np.ndarray, np.ndarray]:
    """The loop's arrays of one stream per trial: states (T, 2) and jump tables (T, J + 1, 4)."""
    states = np.empty((len(gens), 2), dtype=np.uint64)
    tables = np.empty((len(gens), len(cols) + 1, 4), dtype=np.uint64)
    for t, g in enumerate(gens):
        st = _pcg64_of(g).state["state"]
        states[t] = (st["state"] >> 64, st["state"] & _M64)
        tables[t] = jump_table(width, cols, st["inc"])
    return states, tables


def load_states(gens, states: np.ndarray) -> None:
    """Each generator's current state into states (T, 2)."""
    for t, g in enumerate(gens):
        s = _pcg64_of(g).state["state"]["state"]
        states[t] = (s >> 64, s & _M64)


def store_states(gens, states: np.ndarray) -> None:
    """Put the loop's states (T, 2) back into the generators (their increment and their 32-bit
    buffer, which doubles never touch, unchanged)."""
    for t, g in enumerate(gens):
        bg = _pcg64_of(g)
        full = bg.state
        full["state"]["state"] = (int(states[t, 0]) << 64) | int(states[t, 1])
        bg.state = full


# ---- compiled twins ------------------------------------------------------------------------------
_REGISTERED = False


def register_compiled() -> None:
    """Give numba the compiled versions of affine and affine_double (before compiling a loop
    that calls draw_block)."""
    global _REGISTERED
    if _REGISTERED:
        return
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic, overload

    i64 = ir.IntType(64)
    i128 = ir.IntType(128)

    @intrinsic
    def _affine_u128(typingctx, a_hi, a_lo, s_hi, s_lo, c_hi, c_lo):
        u = types.uint64
        sig = types.UniTuple(u, 2)(u, u, u, u, u, u)

        def codegen(context, builder, signature, args):
            def join(h, lo):
                return builder.or_(builder.shl(builder.zext(h, i128), ir.Constant(i128, 64)),
                                   builder.zext(lo, i128))

            a = join(args[0], args[1])
            s = join(args[2], args[3])
            c = join(args[4], args[5])
            r = builder.add(builder.mul(a, s), c)
            hi = builder.trunc(builder.lshr(r, ir.Constant(i128, 64)), i64)
            lo = builder.trunc(r, i64)
            return context.make_tuple(builder, signature.return_type, (hi, lo))

        return sig, codegen

    @intrinsic
    def _xsl_rr_double(typingctx, s_hi, s_lo):
        sig = types.float64(types.uint64, types.uint64)

        def codegen(context, builder, signature, args):
            hi, lo = args
            # rotr64(hi ^ lo, hi >> 58), then its top 53 bits as a double in [0, 1)
            x = builder.xor(hi, lo)
            r = builder.lshr(hi, ir.Constant(i64, 58))
            left = builder.and_(builder.sub(ir.Constant(i64, 64), r), ir.Constant(i64, 63))
            v = builder.or_(builder.lshr(x, r), builder.shl(x, left))
            d = builder.uitofp(builder.lshr(v, ir.Constant(i64, 11)), ir.DoubleType())
            return builder.fmul(d, ir.Constant(ir.DoubleType(), _TO_UNIT))

        return sig, codegen

    @overload(affine, inline="always")
    def _affine(a_hi, a_lo, c_hi, c_lo, s_hi, s_lo):
        def impl(a_hi, a_lo, c_hi, c_lo, s_hi, s_lo):
            return _affine_u128(a_hi, a_lo, s_hi, s_lo, c_hi, c_lo)
        return impl

    @overload(affine_double, inline="always")
    def _affine_double(a_hi, a_lo, c_hi, c_lo, s_hi, s_lo):
        def impl(a_hi, a_lo, c_hi, c_lo, s_hi, s_lo):
            hi, lo = _affine_u128(a_hi, a_lo, s_hi, s_lo, c_hi, c_lo)
            return _xsl_rr_double(hi, lo)
        return impl

    _REGISTERED = True
