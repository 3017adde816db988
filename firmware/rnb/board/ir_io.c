#include "ir_io.h"

#include <stdatomic.h>

#include "pins.h"
#include "rnb_ir.h"
#include "rnb_irdata.h"
#include "stm32f1_regs.h"

/* Timer bits used here that stm32f1_regs.h does not name. */
#define TIM_DIER_UIE (1u << 0)
#define TIM_DIER_CCIE(ch) (1u << (1u + (ch)))
#define TIM_SR_UIF (1u << 0)
#define TIM_SR_CCIF(ch) (1u << (1u + (ch)))
#define TIM_SR_CCOF(ch) (1u << (9u + (ch)))
#define TIM_CCER_CCE(ch) (1u << (4u * (ch)))
#define TIM_CCER_CCP(ch) (1u << (4u * (ch) + 1u))
#define TIM_CR1_URS (1u << 2)
#define TIM_CR2_MMS_ENABLE (1u << 4)
#define TIM_SMCR_SMS_TRIGGER (6u << 0)
#define TIM_SMCR_TS_ITR1 (1u << 4) /* for TIM3, ITR1 is TIM2's TRGO (RM0008 table 86) */
#define TIM_CCMR_IC_TI(ch) (1u << (8u * ((ch) & 1u)))         /* CCxS = 01: ICx on TIx */
#define TIM_CCMR_IC_FILTER(ch, f) ((uint32_t)(f) << (8u * ((ch) & 1u) + 4u))
#define TIM_CCMR_OC1M_MASK (7u << 4)
#define TIM_CCMR_OC1M_FORCE_INACTIVE (4u << 4)
/* Input filter: 8 samples at the 72 MHz timer clock, rejects sub-microsecond glitches. */
#define CAPTURE_FILTER 3u

#define CARRIER_HZ 40000u
#define CARRIER_PERIODS_PER_T 12u
_Static_assert(1000000u / CARRIER_HZ * CARRIER_PERIODS_PER_T == RNB_IR_T_US,
               "one line-code unit is a whole number of carrier periods");

/* Eight receivers hearing bursts at once during a 5 ms sensor retry: ~130 edges. */
#define EDGE_QUEUE 128u
_Static_assert((EDGE_QUEUE & (EDGE_QUEUE - 1u)) == 0, "power of two");

static volatile uint32_t clock_high; /* TIM2 overflows */
static ir_edge_t edges[EDGE_QUEUE];
static volatile uint16_t edge_head, edge_tail;
static volatile uint32_t edges_lost;
static const rnb_pin_t receiver_pins[8] = RNB_RECEIVER_PINS;

static uint16_t burst[RNB_IR_BURST_DURATIONS];
static volatile uint16_t burst_len, burst_index; /* entries; 0: nothing playing */
static volatile uint16_t units_left;
/* A data frame plays its line code from its bytes (rnb_ird_units), not from a duration list. */
static uint8_t frame[RNB_IRD_MAX_FRAME];
static volatile uint8_t frame_len; /* 0: an ID burst (or nothing) is playing */

static uint16_t entry_units(uint16_t i)
{
    if (frame_len)
        return rnb_ird_units(frame, frame_len, i);
    return (uint16_t)(burst[i] / RNB_IR_T_US);
}

static void configure_capture(stm32_tim_t *tim)
{
    tim->PSC = 0; /* set by ir_io_init */
    tim->ARR = 0xFFFFu;
    tim->CCMR1 = TIM_CCMR_IC_TI(0) | TIM_CCMR_IC_FILTER(0, CAPTURE_FILTER) | TIM_CCMR_IC_TI(1) |
                 TIM_CCMR_IC_FILTER(1, CAPTURE_FILTER);
    tim->CCMR2 = TIM_CCMR_IC_TI(2) | TIM_CCMR_IC_FILTER(2, CAPTURE_FILTER) | TIM_CCMR_IC_TI(3) |
                 TIM_CCMR_IC_FILTER(3, CAPTURE_FILTER);
    /* Idle receivers are high: every channel first waits for a falling edge (a mark). */
    uint32_t ccer = 0;
    for (unsigned ch = 0; ch < 4; ch++)
        ccer |= TIM_CCER_CCE(ch) | TIM_CCER_CCP(ch);
    tim->CCER = ccer;
    tim->DIER = TIM_DIER_CCIE(0) | TIM_DIER_CCIE(1) | TIM_DIER_CCIE(2) | TIM_DIER_CCIE(3);
}

void ir_io_init(uint32_t apb1_timer_hz, uint32_t apb2_timer_hz)
{
    RCC->APB1ENR |= RCC_APB1_TIM2 | RCC_APB1_TIM3;
    RCC->APB2ENR |= RCC_APB2ENR_TIM1EN;

    configure_capture(TIM2);
    configure_capture(TIM3);
    TIM2->PSC = apb1_timer_hz / 1000000u - 1u;
    TIM3->PSC = apb1_timer_hz / 1000000u - 1u;
    TIM2->DIER |= TIM_DIER_UIE;
    TIM2->EGR = TIM_EGR_UG;
    TIM3->EGR = TIM_EGR_UG;
    TIM2->SR = 0;
    TIM3->SR = 0;
    TIM2->CR2 = TIM_CR2_MMS_ENABLE;
    TIM3->SMCR = TIM_SMCR_TS_ITR1 | TIM_SMCR_SMS_TRIGGER;
    TIM2->CR1 = TIM_CR1_CEN; /* starts TIM3 too */

    TIM1->PSC = 0;
    TIM1->ARR = apb2_timer_hz / CARRIER_HZ - 1u;
    TIM1->CCR1 = (TIM1->ARR + 1u) / 2u;
    TIM1->CCMR1 = TIM_CCMR_OC1M_FORCE_INACTIVE | TIM_CCMR_OC1PE;
    TIM1->CCER = TIM_CCER_CC1E;
    TIM1->RCR = CARRIER_PERIODS_PER_T - 1u;
    TIM1->BDTR = TIM_BDTR_MOE;
    TIM1->DIER = TIM_DIER_UIE;

    /* Below the I2C slave (0), above SysTick: edge timestamps are taken from the capture
     * registers, so latency only needs to stay well under the 65 ms counter wrap. */
    nvic_enable_irq(IRQ_TIM2, 1);
    nvic_enable_irq(IRQ_TIM3, 1);
    nvic_enable_irq(IRQ_TIM1_UP, 1);
}

uint32_t ir_io_now_us(void)
{
    uint32_t primask = irq_save();
    uint32_t high = clock_high;
    uint32_t count = TIM2->CNT;
    if (TIM2->SR & TIM_SR_UIF) {
        /* An overflow not yet counted: the count read again is after it. */
        count = TIM2->CNT;
        high++;
    }
    irq_restore(primask);
    return (high << 16) | (count & 0xFFFFu);
}

/* A capture from either timer (TIM3 counts in step with TIM2) is at most one counter wrap
 * (65.5 ms) old: it is the latest time at or before now with those low 16 bits. This holds
 * whichever of TIM2 (overflow) and TIM3 (capture) is served first, which the old
 * "pending UIF and count < 0x8000" rule did not: with both pending, TIM2's handler counts the
 * overflow first and a TIM3 capture taken just before it came out 65.5 ms late. */
static uint32_t extend(uint16_t count)
{
    uint32_t now = ir_io_now_us();
    return now - (uint16_t)((uint16_t)now - count);
}

static void queue_edge(uint32_t t, uint8_t sector, uint8_t mark)
{
    uint16_t head = edge_head;
    if ((uint16_t)(head - edge_tail) >= EDGE_QUEUE) {
        edges_lost++;
        return;
    }
    edges[head & (EDGE_QUEUE - 1u)] = (ir_edge_t){t, sector, mark};
    atomic_signal_fence(memory_order_release); /* the entry is complete before it is counted */
    edge_head = (uint16_t)(head + 1u);
}

static volatile uint32_t *ccr(stm32_tim_t *tim, unsigned ch)
{
    return &tim->CCR1 + ch;
}

static void service_captures(stm32_tim_t *tim, uint8_t first_sector)
{
    uint32_t sr = tim->SR;
    for (unsigned ch = 0; ch < 4; ch++) {
        if (!(sr & TIM_SR_CCIF(ch)))
            continue;
        uint8_t sector = (uint8_t)(first_sector + ch);
        uint16_t count = (uint16_t)*ccr(tim, ch); /* reading clears CCxIF */
        uint8_t mark = (tim->CCER & TIM_CCER_CCP(ch)) ? 1u : 0u; /* falling edge: mark begins */
        queue_edge(extend(count), sector, mark);
        const rnb_pin_t *pin = &receiver_pins[sector];
        int low = !(pin->port->IDR & (1u << pin->pin));
        if (low != (int)mark) {
            /* The opposite edge came before we got here: report it now (the decoder will
             * judge the mark) and keep waiting for the edge after it. */
            queue_edge(extend((uint16_t)tim->CNT), sector, (uint8_t)!mark);
        }
        /* Wait for the edge that leaves the current level. */
        if (low)
            tim->CCER &= ~TIM_CCER_CCP(ch);
        else
            tim->CCER |= TIM_CCER_CCP(ch);
        if (sr & TIM_SR_CCOF(ch))
            tim->SR = ~TIM_SR_CCOF(ch);
    }
}

void TIM2_IRQHandler(void);
void TIM2_IRQHandler(void)
{
    service_captures(TIM2, 0);
    /* Captures first: they decide by the pending overflow flag which half they belong to. */
    if (TIM2->SR & TIM_SR_UIF) {
        TIM2->SR = ~TIM_SR_UIF;
        clock_high++;
    }
}

void TIM3_IRQHandler(void);
void TIM3_IRQHandler(void)
{
    service_captures(TIM3, 4);
}

int ir_io_next_edge(ir_edge_t *e)
{
    uint16_t tail = edge_tail;
    if (tail == edge_head)
        return 0;
    atomic_signal_fence(memory_order_acquire); /* the entry is read after its count */
    *e = edges[tail & (EDGE_QUEUE - 1u)];
    atomic_signal_fence(memory_order_release); /* read out before the slot is handed back */
    edge_tail = (uint16_t)(tail + 1u);
    return 1;
}

int ir_io_edges_queued(void)
{
    return edge_tail != edge_head;
}

uint32_t ir_io_lost_edges(void)
{
    return edges_lost;
}

static void carrier(int on)
{
    uint32_t m = TIM1->CCMR1 & ~TIM_CCMR_OC1M_MASK;
    TIM1->CCMR1 = m | (on ? TIM_CCMR_OC1M_PWM1 : TIM_CCMR_OC1M_FORCE_INACTIVE);
}

static void start_playing(uint16_t n_entries)
{
    burst_index = 0;
    units_left = entry_units(0);
    /* Counter, prescaler and repetition counter restart with UG. With URS = 0 that update
     * would also set UIF (RM0008 15.4.1/15.4.5) and, UIE being on, run TIM1_UP at once: the
     * first mark one unit short (a 3T start mark, a 5T start period, the decoder's minimum).
     * URS = 1 first makes UG silent; the stale flag and NVIC pending bit are cleared as well. */
    TIM1->CR1 = TIM_CR1_URS;
    TIM1->EGR = TIM_EGR_UG;
    TIM1->SR = 0;
    nvic_clear_pending(IRQ_TIM1_UP);
    burst_len = n_entries;
    carrier(1);
    TIM1->CR1 = TIM_CR1_URS | TIM_CR1_CEN;
}

void ir_io_emit(const uint16_t *durations_us, uint8_t n)
{
    if (burst_len || n == 0 || n > RNB_IR_BURST_DURATIONS)
        return;
    for (uint8_t i = 0; i < n; i++)
        burst[i] = durations_us[i];
    frame_len = 0;
    start_playing(n);
}

void ir_io_emit_frame(const uint8_t *bytes, uint8_t n)
{
    if (burst_len || n < RNB_IRD_OVERHEAD || n > RNB_IRD_MAX_FRAME)
        return;
    for (uint8_t i = 0; i < n; i++)
        frame[i] = bytes[i];
    frame_len = n;
    start_playing((uint16_t)RNB_IRD_ENTRIES(n));
}

void ir_io_abort(void)
{
    uint32_t primask = irq_save();
    carrier(0);
    TIM1->CR1 = 0;
    burst_len = 0;
    irq_restore(primask);
}

int ir_io_emitting(void)
{
    return burst_len != 0;
}

void TIM1_UP_IRQHandler(void);
void TIM1_UP_IRQHandler(void)
{
    TIM1->SR = ~TIM_SR_UIF;
    if (!burst_len || --units_left)
        return;
    uint16_t i = (uint16_t)(burst_index + 1u);
    if (i >= burst_len) {
        carrier(0);
        TIM1->CR1 = 0;
        burst_len = 0;
        return;
    }
    burst_index = i;
    units_left = entry_units(i);
    carrier((i & 1u) == 0); /* even entries are marks */
}
