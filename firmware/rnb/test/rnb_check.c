#include "rnb_check.h"

unsigned rnb_checks_run;
unsigned rnb_checks_failed;

void rnb_print(const char *s)
{
    rnb_port_print(s);
}

void rnb_print_int(int32_t v)
{
    char buf[12];
    char *p = buf + sizeof buf;
    uint32_t u = v < 0 ? (uint32_t)(-(v + 1)) + 1u : (uint32_t)v;
    *--p = '\0';
    do {
        *--p = (char)('0' + u % 10u);
        u /= 10u;
    } while (u);
    if (v < 0)
        *--p = '-';
    rnb_port_print(p);
}

void rnb_check_failed(const char *file, int line, const char *what)
{
    rnb_checks_failed++;
    rnb_print("FAIL ");
    rnb_print(file);
    rnb_print(":");
    rnb_print_int(line);
    rnb_print(": ");
    rnb_print(what);
    rnb_print("\n");
}

void rnb_check_failed_eq(const char *file, int line, const char *what, int32_t got, int32_t want)
{
    rnb_check_failed(file, line, what);
    rnb_print("    got ");
    rnb_print_int(got);
    rnb_print(", want ");
    rnb_print_int(want);
    rnb_print("\n");
}

#ifndef RNB_BOARD_TEST /* the board tests have their own entry points */
int rnb_run_all(void)
{
    test_vl6180x_suite();
    test_tof_suite();
    test_ir_suite();
    test_irdata_suite();
    test_sectors_suite();
    test_app_suite();
    test_legacy_suite();
    test_vectors_suite();
    rnb_print("rnb core: ");
    rnb_print_int((int32_t)rnb_checks_run);
    rnb_print(" checks, ");
    rnb_print_int((int32_t)rnb_checks_failed);
    rnb_print(" failed\n");
    return rnb_checks_failed ? 1 : 0;
}
#endif
