/*
 * libFuzzer target for the IR data frame decoder (core/rnb_irdata.c). The input's first byte
 * picks the mode:
 *   even: the rest is a frame's payload, receiver delays and jitter; the frame is built, played
 *         through a TSOP-like distortion within the decoder's design limits and must decode to
 *         exactly its bytes, once;
 *   odd:  the rest is arbitrary receiver edges (gaps and levels); whatever comes out, a frame
 *         the decoder delivers has a valid CRC-16 and the length its header says.
 * Beyond the sanitizers, a violation aborts.
 */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "kobot_crc.h"
#include "rnb_irdata.h"

static rnb_ird_rx_t rx;

static void check_delivered(void)
{
    uint8_t n = rx.len;
    if (n < RNB_IRD_OVERHEAD || n > RNB_IRD_MAX_FRAME || rx.buf[3] + RNB_IRD_OVERHEAD != n)
        abort();
    uint16_t crc = kobot_crc16(rx.buf, (size_t)(n - 2u), KOBOT_CRC16_INIT);
    if (rx.buf[n - 2u] != (uint8_t)(crc >> 8) || rx.buf[n - 1u] != (uint8_t)crc)
        abort();
}

static void round_trip(const uint8_t *data, size_t size)
{
    if (size < 4)
        return;
    uint32_t on = 100u + data[0] % 151u;               /* 100..250 us late on */
    int32_t width = -125 + (int32_t)(data[1] % 276u);  /* -125..+150 us (TSOP pulse width) */
    uint8_t len = (uint8_t)((size - 4u) > RNB_IRD_MAX_PAYLOAD ? RNB_IRD_MAX_PAYLOAD : size - 4u);
    uint8_t f[RNB_IRD_MAX_FRAME];
    uint8_t n = rnb_ird_build(data[2], 1, data[3], data + 4, len, data, f);
    rnb_ird_rx_init(&rx);
    uint32_t t = 1000, poll = 0;
    int frames = 0;
    for (uint16_t i = 0; i < RNB_IRD_ENTRIES(n); i++) {
        uint32_t d = rnb_ird_units(f, n, i) * RNB_IR_T_US;
        if ((i & 1u) == 0) {
            uint32_t s = t + on, e = (uint32_t)((int32_t)(t + d + on) + width);
            for (; poll < s; poll += 100u)
                frames += rnb_ird_rx_poll(&rx, poll) == RNB_IRD_FRAME;
            rnb_ird_rx_edge(&rx, s, 1);
            for (; poll < e; poll += 100u)
                frames += rnb_ird_rx_poll(&rx, poll) == RNB_IRD_FRAME;
            rnb_ird_rx_edge(&rx, e, 0);
        }
        t += d;
    }
    for (uint32_t end = t + 5000u; poll < end; poll += 100u)
        frames += rnb_ird_rx_poll(&rx, poll) == RNB_IRD_FRAME;
    if (frames != 1 || rx.len != n || memcmp(rx.buf, f, n) != 0)
        abort();
}

static void arbitrary(const uint8_t *data, size_t size)
{
    rnb_ird_rx_init(&rx);
    uint32_t t = 1000;
    uint8_t mark = 0;
    for (size_t i = 0; i < size; i++) {
        t += (uint32_t)data[i] * 8u; /* 0..2 ms apart */
        if (data[i] & 1u) {
            if (rnb_ird_rx_poll(&rx, t) == RNB_IRD_FRAME)
                check_delivered();
            continue;
        }
        mark = (uint8_t)!mark;
        rnb_ird_rx_edge(&rx, t, mark);
    }
    if (rnb_ird_rx_poll(&rx, t + 5000u) == RNB_IRD_FRAME)
        check_delivered();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 1)
        return 0;
    if (data[0] & 1u)
        arbitrary(data + 1, size - 1u);
    else
        round_trip(data + 1, size - 1u);
    return 0;
}
