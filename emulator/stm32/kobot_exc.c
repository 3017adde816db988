/* The exception model of exceptions.py in C, for the cases that need no Python (included by
 * fast_block_hook.c; the same arithmetic, step for step, so that both paths compute the same
 * run: tests/test_elf_cycles.py compares them):
 *
 * - kobot_take: the run loop's "an exception is takeable: enter it" (_takeable, _enter,
 *   _dispatch), called by the run loop and, inside a run, by the block hook when a look was
 *   asked for (kobot_take_in_run): the handler then starts without ending the run.
 * - kobot_intr_hook: an exception return (Unicorn's EXCP_EXCEPTION_EXIT, interrupt 8) done
 *   inside the run (_exception_return, tail-chaining included); any other interrupt, or a
 *   return this file does not handle, ends the run as before.
 *
 * Handled here: the main stack only (thread mode without CONTROL.SPSEL; both images), no
 * exception tracing, a deadline that is not stale (a cancelled event at the deadline: the run
 * loop recomputes it when it starts the next run, so an exception taken here would see another
 * deadline for its spin waits than the Python path). Anything else returns -1 and the run stops
 * at the same place as before: Python does it, with the same state. */

typedef int (*uc_batch_fn)(void *uc, const int *regs, void *const *vals, int count);
typedef int (*uc_mem_fn)(void *uc, uint64_t address, void *bytes, uint64_t size);
typedef int (*uc_reg_write_fn)(void *uc, int regid, const void *value);

enum { R_CONTROL, R_PSP, R_MSP, R_XPSR, R_R0, R_R1, R_R2, R_R3, R_R12, R_LR, R_PC, R_PRIMASK,
       R_BASEPRI };

#define EXC_NMI 2u
#define EXC_HARDFAULT 3u
#define ACTIVE_DEPTH 64u

static int regs_rw(void *uc, kobot_clock_t *s, int write, const int *which, uint64_t *vals,
                   int n)
{
    if (write && which[n - 1] == R_PC) {
        /* the PC last and on its own: uc_reg_write makes a run inside a hook go on from it;
         * with bit 0 set, the Thumb state (emu_start sets it from its start address) */
        vals[n - 1] |= 1u;
        int r = n > 1 ? regs_rw(uc, s, 1, which, vals, n - 1) : 0;
        return r | ((uc_reg_write_fn)s->reg_write)(uc, s->regid[R_PC], &vals[n - 1]);
    }
    int ids[13];
    void *ptrs[13];
    for (int i = 0; i < n; i++) {
        ids[i] = s->regid[which[i]];
        ptrs[i] = &vals[i];
    }
    uc_batch_fn fn = (uc_batch_fn)(write ? s->reg_write_batch : s->reg_read_batch);
    return fn(uc, ids, ptrs, n);
}

static int32_t group_prio(const kobot_clock_t *s, uint32_t exc)
{
    if (exc == 1)
        return -3;
    if (exc == EXC_NMI)
        return -2;
    if (exc == EXC_HARDFAULT)
        return -1;
    uint32_t mask = s->prigroup < 7 ? (0xFFu & ~((1u << (s->prigroup + 1u)) - 1u)) : 0u;
    return (int32_t)((s->prio[exc] & 0xF0u) & mask);
}

/* _best_pending: the pending exception of highest priority (ties: the lower number), -1 none */
static int32_t best_pending(const kobot_clock_t *s)
{
    int32_t best = -1;
    int64_t best_key = (int64_t)1 << 30;
    for (uint32_t exc = 2; exc < s->n_pending; exc++) {
        if (s->pending[exc] != 1 || !(exc < 16u || s->enabled[exc]))
            continue;
        int64_t gp = group_prio(s, exc);
        int64_t key = exc > 3u ? (gp << 10) | ((int64_t)s->prio[exc] << 1) : gp;
        if (key < best_key) {
            best = (int32_t)exc;
            best_key = key;
        }
    }
    return best;
}

static int exec_prio(void *uc, kobot_clock_t *s, int32_t *out)
{
    int32_t p = 256;
    for (uint32_t i = 0; i < s->n_active; i++) {
        int32_t g = group_prio(s, s->active[i]);
        if (g < p)
            p = g;
    }
    static const int masks[2] = {R_PRIMASK, R_BASEPRI};
    uint64_t v[2] = {0, 0};
    if (regs_rw(uc, s, 0, masks, v, 2))
        return -1;
    if ((v[0] & 1u) && p > 0)
        p = 0;
    int32_t basepri = (int32_t)(v[1] & 0xF0u);
    if (basepri && basepri < p)
        p = basepri;
    *out = p;
    return 0;
}

/* _vector: from the image's flash (at 0 or 0x08000000), else from memory */
static int vector(void *uc, kobot_clock_t *s, uint32_t exc, uint32_t *out)
{
    uint32_t a = s->vtor + 4u * exc;
    uint32_t off = a >= s->flash_base ? a - s->flash_base : a;
    if (off + 4u <= s->flash_size && (a < s->flash_size || a >= s->flash_base)) {
        const uint8_t *p = s->flash + off;
        *out = (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
        return 0;
    }
    uint32_t v = 0;
    if (((uc_mem_fn)s->mem_read)(uc, a, &v, 4))
        return -1;
    *out = v;
    return 0;
}

static void add_cycles(kobot_clock_t *s, int64_t n)
{
    s->cycles += (uint64_t)n;
    s->t += (uint64_t)(n * (int64_t)s->tq_per_cycle);
}

/* _dispatch: the exception made active, LR = EXC_RETURN, xPSR, PC = its vector (and MSP, when
 * the frame went on the main stack), 12 cycles */
static int dispatch(void *uc, kobot_clock_t *s, uint32_t exc, uint32_t exc_return, int set_msp,
                    uint32_t msp)
{
    uint32_t vec;
    if (s->n_active >= ACTIVE_DEPTH || vector(uc, s, exc, &vec))
        return -1;
    ((uint8_t *)s->pending)[exc] = 0;
    s->active[s->n_active++] = (uint8_t)exc;
    s->act_count[exc]++;
    s->ipsr = exc;
    static const int with_msp[4] = {R_MSP, R_LR, R_XPSR, R_PC};
    uint64_t v[4] = {msp, exc_return, 0x01000000u | exc, vec & ~1u};
    if (set_msp)
        regs_rw(uc, s, 1, with_msp, v, 4);
    else
        regs_rw(uc, s, 1, with_msp + 1, v + 1, 3);
    s->prev_kind = 0;
    add_cycles(s, 12);
    s->c_entries++;
    return 0;
}

/* _enter on the main stack: the frame (r0-r3, r12, lr, return address, xPSR) pushed, then
 * dispatch. -1 (nothing changed): Python does it (process stack, a stacking fault) */
static int enter(void *uc, kobot_clock_t *s, uint32_t exc, uint32_t return_pc)
{
    static const int which[10] = {R_CONTROL, R_PSP, R_MSP, R_XPSR, R_R0, R_R1, R_R2, R_R3,
                                  R_R12, R_LR};
    uint64_t v[10] = {0};
    uint32_t vec;
    if (regs_rw(uc, s, 0, which, v, 10) || (s->ipsr == 0 && (v[R_CONTROL] & 2u)) ||
        s->n_active >= ACTIVE_DEPTH || vector(uc, s, exc, &vec))
        return -1;
    uint32_t xpsr = ((uint32_t)v[R_XPSR] & ~0x1FFu) | s->ipsr;
    uint32_t frame_sp = (uint32_t)v[R_MSP] - 32u;
    if ((s->ccr & (1u << 9)) && (frame_sp & 4u)) {
        frame_sp -= 4u;
        xpsr |= 1u << 9;
    } else {
        xpsr &= ~(1u << 9);
    }
    uint32_t frame[8] = {(uint32_t)v[R_R0], (uint32_t)v[R_R1], (uint32_t)v[R_R2],
                         (uint32_t)v[R_R3], (uint32_t)v[R_R12], (uint32_t)v[R_LR],
                         return_pc & ~1u, xpsr};
    if (((uc_mem_fn)s->mem_write)(uc, frame_sp, frame, sizeof frame))
        return -1;
    return dispatch(uc, s, exc, s->ipsr ? 0xFFFFFFF1u : 0xFFFFFFF9u, 1, frame_sp);
}

/* _takeable then _enter: the exception entered (> 0), 0 none takeable, -1 Python must look */
int kobot_take(void *uc, kobot_clock_t *s, uint32_t return_pc)
{
    int32_t exc = best_pending(s);
    if (exc < 0)
        return 0;
    int32_t ep;
    if (exec_prio(uc, s, &ep))
        return -1;
    if (!(group_prio(s, (uint32_t)exc) < ep))
        return 0;
    return enter(uc, s, (uint32_t)exc, return_pc) ? -1 : exc;
}

static int kobot_take_in_run(void *uc, kobot_clock_t *s, uint32_t return_pc)
{
    if (s->deadline_stale)
        return -1;
    return kobot_take(uc, s, return_pc);
}

/* _exception_return on the main stack, inside the run: 0 done, -1 (nothing changed) Python */
static int exc_return(void *uc, kobot_clock_t *s)
{
    static const int sp_pc[2] = {R_MSP, R_PC};
    uint64_t v[2] = {0, 0};
    if (!s->c_exc || s->deadline_stale || !s->n_active || regs_rw(uc, s, 0, sp_pc, v, 2))
        return -1;
    uint32_t ret = (uint32_t)v[1] | 1u;
    if ((ret & 0xFu) == 0xDu)
        return -1; /* back to the process stack */
    uint32_t frame[8];
    if (((uc_mem_fn)s->mem_read)(uc, v[0], frame, sizeof frame))
        return -1; /* unstacking fault: Python locks the core up */
    uint32_t done = s->active[--s->n_active];
    s->act_count[done]--;
    if ((done >= 16u || done == EXC_NMI) && s->level[done])
        ((uint8_t *)s->pending)[done] = 1; /* a line still high pends again */
    int to_thread = (ret & 0xFu) == 0x9u;
    /* tail-chaining: a pending exception that may preempt what we return to runs now */
    int32_t exc = best_pending(s);
    int32_t ep;
    if (exc >= 0) {
        if (exec_prio(uc, s, &ep))
            ep = 256; /* a register read cannot fail here */
        if (group_prio(s, (uint32_t)exc) < ep) {
            s->ipsr = 0;
            dispatch(uc, s, (uint32_t)exc, ret, 0, 0);
            add_cycles(s, -6); /* tail-chain: 6 cycles, not 12 + 12 */
            s->c_returns++;
            return 0;
        }
    }
    uint32_t xpsr = frame[7];
    uint32_t sp = (uint32_t)v[0] + 32u + ((xpsr & (1u << 9)) ? 4u : 0u);
    s->ipsr = s->n_active ? s->active[s->n_active - 1] : 0u;
    if (to_thread && s->n_active) { /* malformed nesting: trust EXC_RETURN */
        while (s->n_active)
            s->act_count[s->active[--s->n_active]]--;
        s->ipsr = 0;
    }
    static const int back[9] = {R_R0, R_R1, R_R2, R_R3, R_R12, R_LR, R_MSP, R_XPSR, R_PC};
    uint64_t w[9] = {frame[0], frame[1], frame[2], frame[3], frame[4], frame[5], sp,
                     (xpsr & ~0x3FFu) | 0x01000000u | s->ipsr, frame[6] & ~1u};
    regs_rw(uc, s, 1, back, w, 9);
    s->prev_kind = 0;
    add_cycles(s, 10);
    s->c_returns++;
    return 0;
}

void kobot_intr_hook(void *uc, uint32_t intno, void *user_data)
{
    kobot_clock_t *s = (kobot_clock_t *)user_data;
    if (intno == 8u && exc_return(uc, s) == 0)
        return; /* the run goes on at the return address (or the tail-chained handler) */
    s->intr = intno ? intno : 0x100u;
    s->stop(uc);
}

/* The run loop's sleep after a WFI (machine.py run_until), inside the run: the events that may
 * run inside a run are run, the clock jumps to the next one, an exception that becomes
 * takeable is entered (its frame returns after the WFI) and any pending one wakes the core.
 * Anything this cannot do here (an event only the run loop runs, the end of the run, a stale
 * deadline) leaves the WFI to execute: Unicorn halts there and the run loop goes on sleeping
 * from the same state (WFI_STOP in intr). */
#define WFI_STOP 0x200u

void kobot_wfi_hook(void *uc, uint64_t address, uint32_t size, void *user_data)
{
    kobot_clock_t *s = (kobot_clock_t *)user_data;
    (void)size;
    s->intr = WFI_STOP;
    if (!s->c_exc)
        return;
    /* code that sleeps between two reads of a status register is not spinning on it */
    s->poll_epoch++;
    s->poll_live = 0;
    uint32_t after = (uint32_t)address + 2u;
    for (;;) {
        if (s->t >= s->deadline) {
            if (s->t >= s->run_end || !s->events || !s->events())
                return;
            s->in_run_events++;
        }
        if (s->deadline_stale)
            return;
        int r = kobot_take(uc, s, after);
        if (r < 0)
            return;
        if (r > 0 || best_pending(s) >= 0) {
            s->intr = 0;
            s->stop_flag = r > 0; /* after an entry, one more look (as the run loop takes) */
            if (r == 0) { /* woken: on after the WFI */
                static const int pc[1] = {R_PC};
                uint64_t v[1] = {after};
                regs_rw(uc, s, 1, pc, v, 1);
            }
            return;
        }
        if (s->t < s->deadline)
            s->t = s->deadline; /* asleep until the next event (or the end of the run) */
    }
}
