/* The hot paths of emulator/stm32/machine.py in C (a Python callback per block, per unmasking
 * instruction or per timer read would cost more than the code it accounts for):
 *
 * - kobot_block_hook: Unicorn calls it for every translated block it runs. It charges the
 *   block's cycles (the cycle model of cycles.py: each block is decoded once, by Python, into a
 *   table entry; LATENCY and the prefetch buffer multiply in here), the refill after a taken
 *   branch (the previous block's end was a branch and this block is not its fall-through),
 *   advances the virtual clock and stops the run at the next peripheral event (or when Python
 *   asked for a look).
 * - kobot_dyn_hook: on SDIV/UDIV/long multiplies only, the operand-dependent cycles.
 * - kobot_unmask_hook: on CPSIE I / MSR to a mask register: stop at the next block when an
 *   exception is pending, so it is taken right after the unmasking.
 * - kobot_mmio_read / kobot_mmio_write: a peripheral block's registers; a read the peripheral
 *   model published as a function of time (a free-running counter, a flag that cannot change
 *   before a known time) is answered here, anything else goes to the Python model.
 */
#include <stdint.h>

typedef int (*uc_stop_fn)(void *uc);
typedef int (*uc_reg_read_fn)(void *uc, int regid, void *value);
typedef void (*miss_fn)(uint32_t address, uint32_t size);
typedef uint64_t (*py_read_fn)(uint32_t region, uint32_t offset, uint32_t size);
typedef void (*py_write_fn)(uint32_t region, uint32_t offset, uint32_t size, uint64_t value);

typedef struct {
    uint16_t size;        /* block size in bytes (0: not decoded yet) */
    uint16_t n_instr;
    uint16_t cycles0;     /* at 0 wait states, final branch's refill excluded */
    uint8_t literal_loads;
    uint8_t lines;        /* 64-bit flash lines the fetch enters */
    uint8_t end;          /* 0 none, 1 direct branch, 2 indirect branch */
    uint8_t first_wide;
    uint16_t pad;
} block_entry_t;

typedef struct {
    uint64_t t;            /* virtual time, ticks of 576 MHz */
    uint64_t icount;       /* instructions executed */
    uint64_t cycles;       /* core clock cycles */
    uint64_t deadline;     /* stop before running a block at or after this time */
    uint64_t tq_per_cycle;
    uint32_t stop_flag;
    uint32_t cur_block;
    uint32_t flash_base;
    uint32_t flash_size;
    const uint8_t *flash;
    uc_stop_fn stop;
    /* cycle model */
    uint32_t cycle_model;  /* 0: one cycle per instruction */
    uint32_t flash_ws;     /* FLASH_ACR LATENCY */
    uint32_t prefetch;     /* FLASH_ACR PRFTBS */
    uint32_t prev_end;     /* fall-through address of the last block run */
    uint32_t prev_kind;    /* how it ended (0: no branch, or the PC was set from outside) */
    uint32_t pad0;
    block_entry_t *table;  /* one entry per halfword of flash */
    miss_fn miss;
    /* exceptions */
    const uint8_t *pending;
    uint32_t n_pending;
    uint32_t pad1;
    uc_reg_read_fn reg_read;
    const int32_t *dyn_kind; /* per halfword of flash: operand-dependent instruction kind */
    uint64_t mmio_fast;    /* reads answered here */
    /* spin-wait bookkeeping of the status registers answered here (mmio.py _spin): the same
     * rules, on the machine's pending/enabled bytes and one poll epoch with Python's */
    uint64_t max_spin_tq;
    uint64_t spins;        /* spin compressions made here */
    const uint8_t *enabled;
    uint32_t poll_epoch;   /* bumped whenever the polls are forgotten (here or in Python) */
    uint32_t poll_live;    /* entries recorded here in the current epoch */
    uint32_t spin_enabled; /* Machine.spin_compression */
    uint32_t poll_overflow; /* a register read from more blocks than it has slots (inexact) */
    /* events that may run inside a run (machine.py _in_run_events): called when the deadline
     * is reached before the run's end; 1 when they ran and the run goes on */
    uint32_t (*events)(void);
    uint64_t run_end;
    uint64_t in_run_events; /* deadlines met without ending the run */
    /* the exception model (exceptions.py), shared with Python: kobot_exc.c */
    uint32_t c_exc;         /* 1: exception entry and return may happen inside a run, here */
    uint32_t intr;          /* the interrupt number that ended the last run (0: none) */
    uint32_t n_active;      /* depth of the active-exception stack */
    uint32_t ipsr;
    uint32_t prigroup;      /* AIRCR.PRIGROUP */
    uint32_t vtor;
    uint32_t ccr;           /* SCB CCR (STKALIGN) */
    uint32_t deadline_stale; /* an event at the deadline was cancelled: Python recomputes it */
    uint8_t *active;        /* the active-exception stack (64 deep) */
    uint8_t *act_count;     /* per exception: times on that stack */
    const uint8_t *level;   /* peripheral interrupt lines (level-sensitive) */
    const uint8_t *prio;    /* raw 8-bit priority fields */
    void *reg_read_batch;
    void *reg_write_batch;
    void *mem_read;
    void *mem_write;
    int32_t regid[13];      /* CONTROL PSP MSP XPSR R0 R1 R2 R3 R12 LR PC PRIMASK BASEPRI */
    uint32_t pad2;
    uint64_t c_entries;     /* exceptions entered here, inside a run or from the run loop */
    uint64_t c_returns;     /* exception returns done here, inside a run */
    void *reg_write;        /* uc_reg_write: the PC alone (a batch write does not redirect a run) */
} kobot_clock_t;

static int kobot_take_in_run(void *uc, kobot_clock_t *s, uint32_t return_pc);

/* A published register value: v(t) = base + (t - t0) / div (div 0: constant), valid while
 * epoch matches the region's and t < valid_until. */
#define POLL_SLOTS 8u
#define REG_POLL 1u  /* a status register: its reads take part in spin detection */
#define REG_HITS 2u  /* count the reads answered here, and OR their values (SR1's read side) */

typedef struct {
    uint64_t valid_until;
    uint64_t t0;
    uint64_t div;
    uint32_t base;
    uint32_t mask;
    uint32_t epoch;
    uint32_t flags;
    uint32_t hits;
    uint32_t seen_or;
    /* the last value read from each block in the current poll epoch (Python keeps the other
     * registers' in a dict keyed by (block, address)) */
    uint32_t slot_block[POLL_SLOTS];
    uint32_t slot_value[POLL_SLOTS];
    uint32_t slot_epoch[POLL_SLOTS];
} reg_entry_t;

typedef struct {
    kobot_clock_t *clock;
    reg_entry_t *regs;     /* one per 32-bit register of the block */
    uint32_t n_regs;
    uint32_t epoch;
    uint32_t region;
    uint32_t pad;
    py_read_fn read;
    py_write_fn write;
} kobot_region_t;

static inline const block_entry_t *entry_for(kobot_clock_t *s, uint32_t a, uint32_t size)
{
    uint32_t off;
    if (a >= s->flash_base && a - s->flash_base + size <= s->flash_size)
        off = a - s->flash_base;
    else if (a + size <= s->flash_size)
        off = a; /* the boot alias at 0 */
    else
        return 0;
    block_entry_t *e = &s->table[off >> 1];
    if (e->size != size)
        s->miss(a, size);
    return e;
}

void kobot_block_hook(void *uc, uint64_t address, uint32_t size, void *user_data)
{
    kobot_clock_t *s = (kobot_clock_t *)user_data;
    if (s->t >= s->deadline && !s->stop_flag) {
        /* the next event is due: the byte events of a peripheral run here when they can (no
         * stop, no restart); anything else ends the run and the run loop takes it */
        if (!(s->t < s->run_end && s->events && s->events())) {
            s->stop(uc);
            return;
        }
        s->in_run_events++;
    }
    if (s->t >= s->deadline) {
        s->stop(uc);
        return;
    }
    uint32_t a = (uint32_t)address;
    if (s->stop_flag) {
        /* a look was asked for (something pending may be takeable): the run loop's next step
         * (exceptions.py _takeable, _enter) done here, this block not run when one is taken */
        int r = s->c_exc ? kobot_take_in_run(uc, s, a) : -1;
        if (r < 0) {
            s->stop(uc);
            return;
        }
        if (r > 0)
            return; /* the PC is the vector now: the handler's first block comes next */
        s->stop_flag = 0;
    }
    const block_entry_t *e = entry_for(s, a, size);
    uint64_t n, c;
    uint32_t ws = 0;
    if (e) {
        n = e->n_instr;
        ws = s->flash_ws;
        c = e->cycles0 + (uint64_t)ws * (e->literal_loads + (s->prefetch ? 0u : e->lines));
    } else {
        n = size / 2u;
        if (n == 0)
            n = 1;
        c = n;
    }
    if (s->cycle_model) {
        if (s->prev_kind && a != s->prev_end)
            c += (s->prev_kind == 2 ? 2u : 1u) + ((e && e->first_wide && (a & 2u)) ? 1u : 0u) + ws;
    } else {
        c = n;
    }
    s->prev_end = a + size;
    s->prev_kind = e ? e->end : 0;
    s->cur_block = a;
    s->icount += n;
    s->cycles += c;
    s->t += c * s->tq_per_cycle;
}

/* cycles.py: div_cycles, long_mul_cycles (the same interpolation) */
static uint32_t bits(uint32_t v)
{
    uint32_t n = 0;
    while (v) {
        n++;
        v >>= 1;
    }
    return n;
}

static uint32_t mag(uint32_t v, int is_signed)
{
    return (is_signed && (v & 0x80000000u)) ? (uint32_t)(-(int64_t)(int32_t)v) : v;
}

static int wide16(uint32_t v, int is_signed)
{
    if (is_signed) {
        int32_t x = (int32_t)v;
        return !(x >= -0x8000 && x <= 0x7FFF);
    }
    return v > 0xFFFFu;
}

uint32_t kobot_dynamic_extra(int kind, uint32_t rn, uint32_t rm)
{
    if (kind == 1 || kind == 2) { /* SDIV, UDIV */
        uint32_t n = mag(rn, kind == 1), d = mag(rm, kind == 1);
        if (d == 0 || n < d)
            return 0;
        uint32_t q = bits(n) - bits(d) + 1u;
        return (10u * q + 31u) / 32u;
    }
    int is_signed = kind == 3 || kind == 5;
    uint32_t w = (uint32_t)wide16(rn, is_signed) + (uint32_t)wide16(rm, is_signed);
    if (kind == 3 || kind == 4)
        return w;
    if (kind == 5 || kind == 6)
        return w + (w == 2 ? 1u : 0u);
    return 0;
}

#define UC_ARM_REG_R0 66

void kobot_dyn_hook(void *uc, uint64_t address, uint32_t size, void *user_data)
{
    kobot_clock_t *s = (kobot_clock_t *)user_data;
    (void)size;
    uint32_t a = (uint32_t)address;
    uint32_t off = a >= s->flash_base ? a - s->flash_base : a;
    if (off + 4u > s->flash_size || !s->cycle_model)
        return;
    int kind = s->dyn_kind[off >> 1];
    if (!kind)
        return;
    const uint8_t *p = s->flash + off;
    uint32_t hw1 = (uint32_t)p[0] | (uint32_t)p[1] << 8;
    uint32_t hw2 = (uint32_t)p[2] | (uint32_t)p[3] << 8;
    uint64_t rn = 0, rm = 0;
    /* r0..r12 are consecutive Unicorn ids; sp, lr, pc are never divide operands here */
    s->reg_read(uc, UC_ARM_REG_R0 + (int)(hw1 & 0xFu), &rn);
    s->reg_read(uc, UC_ARM_REG_R0 + (int)(hw2 & 0xFu), &rm);
    uint32_t extra = kobot_dynamic_extra(kind, (uint32_t)rn, (uint32_t)rm);
    s->cycles += extra;
    s->t += (uint64_t)extra * s->tq_per_cycle;
}

void kobot_unmask_hook(void *uc, uint64_t address, uint32_t size, void *user_data)
{
    kobot_clock_t *s = (kobot_clock_t *)user_data;
    (void)uc;
    (void)address;
    (void)size;
    for (uint32_t i = 0; i < s->n_pending; i++) {
        if (s->pending[i]) {
            s->stop_flag = 1;
            return;
        }
    }
}

/* mmio.py MmioBus._spin: no jump while an exception is pending that _best_pending would name
 * (a system exception, or an enabled interrupt), never past the run's deadline (which is at or
 * before the next event), at most max_spin_tq ahead; a jump forgets every poll. */
static void spin(kobot_clock_t *s)
{
    for (uint32_t i = 2; i < s->n_pending; i++)
        if (s->pending[i] && (i < 16u || s->enabled[i]))
            return;
    uint64_t target = s->deadline;
    if (s->t < target && target <= s->t + s->max_spin_tq) {
        s->spins++;
        s->t = target;
        s->poll_epoch++;
        s->poll_live = 0;
    }
}

/* A read of a status register from the current block (mmio.py MmioBus._reader): the same value
 * read again from the same block since the polls were last forgotten is a spin. Returns 1 when
 * it was one. Python calls it for the reads it answers itself. */
uint32_t kobot_poll_note(kobot_clock_t *s, reg_entry_t *e, uint32_t v)
{
    if (!s->spin_enabled)
        return 0;
    uint32_t blk = s->cur_block, ep = s->poll_epoch, free_slot = POLL_SLOTS;
    for (uint32_t i = 0; i < POLL_SLOTS; i++) {
        if (e->slot_epoch[i] == ep) {
            if (e->slot_block[i] != blk)
                continue;
            if (e->slot_value[i] == v) {
                spin(s);
                return 1;
            }
            e->slot_value[i] = v;
            return 0;
        }
        if (free_slot == POLL_SLOTS)
            free_slot = i;
    }
    if (free_slot == POLL_SLOTS) {
        s->poll_overflow++;
        free_slot = 0;
    }
    e->slot_epoch[free_slot] = ep;
    e->slot_block[free_slot] = blk;
    e->slot_value[free_slot] = v;
    s->poll_live++;
    return 0;
}

uint64_t kobot_mmio_read(void *uc, uint64_t offset, unsigned size, void *user_data)
{
    kobot_region_t *r = (kobot_region_t *)user_data;
    (void)uc;
    uint32_t idx = (uint32_t)offset >> 2;
    if (size == 4 && !(offset & 3) && idx < r->n_regs) {
        reg_entry_t *e = &r->regs[idx];
        kobot_clock_t *s = r->clock;
        if (e->epoch == r->epoch && s->t < e->valid_until) {
            uint32_t v = e->base;
            if (e->div)
                v += (uint32_t)((s->t - e->t0) / e->div);
            v &= e->mask;
            s->mmio_fast++;
            if (e->flags & REG_HITS) {
                e->hits++;
                e->seen_or |= v;
            }
            if (e->flags & REG_POLL)
                (void)kobot_poll_note(s, e, v);
            return v;
        }
    }
    return r->read(r->region, (uint32_t)offset, size);
}

void kobot_mmio_write(void *uc, uint64_t offset, unsigned size, uint64_t value, void *user_data)
{
    kobot_region_t *r = (kobot_region_t *)user_data;
    (void)uc;
    r->write(r->region, (uint32_t)offset, size, value);
}

/* The NVIC's enable and priority registers (PM0056 4.3: ISER, ICER, IPR), written on every pass
 * of the images' main loops (the I2C slave's lock around its poll): applied here to the
 * machine's arrays, as core_periph.Scs does, and the run stopped when something pending may
 * have become takeable. Anything else (or a model with observers) goes to Python. */
typedef struct {
    kobot_clock_t *clock;
    uint8_t *enabled;
    uint8_t *prio;
    uint32_t n_irq;
    uint32_t slow;        /* 1: everything to Python (an observer watches the NVIC) */
    uint32_t region;
    uint32_t pad;
    py_write_fn write;
    py_read_fn read;
} kobot_scs_t;

static void scs_check(kobot_clock_t *s)
{
    for (uint32_t i = 0; i < s->n_pending; i++) {
        if (s->pending[i]) {
            s->stop_flag = 1;
            return;
        }
    }
}

void kobot_scs_write(void *uc, uint64_t offset, unsigned size, uint64_t value, void *user_data)
{
    kobot_scs_t *c = (kobot_scs_t *)user_data;
    (void)uc;
    uint32_t off = (uint32_t)offset;
    if (!c->slow) {
        if (size == 4 && ((off >= 0x100 && off < 0x120) || (off >= 0x180 && off < 0x1A0))) {
            uint32_t base = (off & 0x1Fu) / 4u * 32u;
            uint8_t level = off < 0x180 ? 1 : 0;
            for (uint32_t k = 0; k < 32; k++)
                if ((value >> k) & 1u && base + k < c->n_irq)
                    c->enabled[16 + base + k] = level;
            scs_check(c->clock);
            return;
        }
        if (off >= 0x400 && off < 0x400 + c->n_irq) {
            for (uint32_t k = 0; k < size; k++)
                if (off - 0x400 + k < c->n_irq)
                    c->prio[16 + off - 0x400 + k] = (uint8_t)((value >> (8 * k)) & 0xF0);
            scs_check(c->clock);
            return;
        }
    }
    c->write(c->region, off, size, value);
}

uint64_t kobot_scs_read(void *uc, uint64_t offset, unsigned size, void *user_data)
{
    kobot_scs_t *c = (kobot_scs_t *)user_data;
    (void)uc;
    return c->read(c->region, (uint32_t)offset, size);
}

#include "kobot_exc.c"
