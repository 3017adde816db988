/*
 * The smallest test harness that runs unchanged on the host and on a Cortex-M3 under QEMU: no
 * libc I/O (the port prints through stdout or semihosting), no allocation. CHECK records a
 * failure and carries on, so one run reports every broken statement.
 */
#ifndef RNB_CHECK_H
#define RNB_CHECK_H

#include <stdint.h>

extern unsigned rnb_checks_run;
extern unsigned rnb_checks_failed;

/* Provided by the entry point: test/main_host.c or test/main_qemu.c. */
void rnb_port_print(const char *s);

void rnb_print(const char *s);
void rnb_print_int(int32_t v);
void rnb_check_failed(const char *file, int line, const char *what);
void rnb_check_failed_eq(const char *file, int line, const char *what, int32_t got, int32_t want);

#define CHECK(cond)                                                                            \
    do {                                                                                       \
        rnb_checks_run++;                                                                      \
        if (!(cond))                                                                           \
            rnb_check_failed(__FILE__, __LINE__, #cond);                                       \
    } while (0)

#define CHECK_EQ(a, b)                                                                         \
    do {                                                                                       \
        int32_t check_a_ = (int32_t)(a), check_b_ = (int32_t)(b);                              \
        rnb_checks_run++;                                                                      \
        if (check_a_ != check_b_)                                                              \
            rnb_check_failed_eq(__FILE__, __LINE__, #a " == " #b, check_a_, check_b_);         \
    } while (0)

/* Each test file exposes one suite function; rnb_run_all runs them and returns 0 on success. */
void test_vl6180x_suite(void);
void test_tof_suite(void);
void test_ir_suite(void);
void test_irdata_suite(void);
void test_sectors_suite(void);
void test_app_suite(void);
void test_legacy_suite(void);
void test_vectors_suite(void);
int rnb_run_all(void);

#endif /* RNB_CHECK_H */
