/* @STAMP@ */
/* Processor-in-the-loop main for the QEMU MPS2 boards (what `omnihinf pil` runs):
 * the controller and the filter on the target, the plant on the host, one exchange
 * per control period over the semihosting console.
 *
 * Protocol (one text line each way per message; reals as the hexadecimal of their
 * IEEE-754 bits, 8 digits for float, 16 for double):
 *   target -> host at start:  "ready <sizeof(@prefix@_real)> <n> <ticks>": a loop of n
 *                             instructions took ticks SysTick counts
 *   host -> target:           "i x0[6]"       init the controller, the filter at x0
 *   target -> host:           "ok"
 *   host -> target:           "s y[3] xref[6]" one period: filter update, controller
 *                                              step, filter predict
 *   target -> host:           "u u[4] x_hat[6] st_ctrl st_update st_predict ticks_ctrl
 *                              ticks_filter" (x_hat: the estimate the step used)
 *   host -> target:           "q"             report and exit
 *   target -> host:           "end <stack high-water, bytes> <stack below the API call>"
 * ticks: SysTick counts (the core clock) around @prefix@_ctrl_step and around the
 * filter's update + state + predict; under `qemu -icount shift=0` the emulated clock
 * advances one nanosecond per instruction, so instructions = ticks x the calibration
 * sent in "ready" (n / ticks, measured on a loop of known length). */
#include <stdint.h>

#include "omnihinf.h"
#include "semihost.h"
#include "startup_cortex_m.h"

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)

static @prefix@_ctrl ctrl;
static @prefix@_filter filt;
static int fd_in, fd_out;
static char inbuf[512];
static unsigned in_len, in_pos;
static char line[512];

void HardFault_Handler(void)
{
    sh_exit(70);
}

static void put(const char *s)
{
    unsigned long n = 0;
    while (s[n])
        n++;
    sh_write(fd_out, s, n);
}

/* Next line from the host into `line` (without the newline); 0 at end of input. */
static int get_line(void)
{
    unsigned n = 0;
    for (;;) {
        if (in_pos == in_len) {
            int left = sh_read(fd_in, inbuf, sizeof inbuf);
            in_len = (unsigned)(sizeof inbuf - (unsigned)left);
            in_pos = 0;
            if (in_len == 0 || left < 0)
                return 0;
        }
        while (in_pos < in_len) {
            char ch = inbuf[in_pos++];
            if (ch == '\n') {
                line[n] = 0;
                return 1;
            }
            if (n + 1 < sizeof line)
                line[n++] = ch;
        }
    }
}

static const char *parse_real(const char *p, @prefix@_real *v)
{
    uint64_t bits = 0;
    while (*p == ' ')
        p++;
    for (; *p && *p != ' '; p++) {
        char ch = *p;
        unsigned d = ch <= '9' ? (unsigned)(ch - '0') : (unsigned)((ch | 32) - 'a' + 10);
        bits = (bits << 4) | d;
    }
    if (sizeof(@prefix@_real) == 4) {
        union {
            uint32_t u;
            float f;
        } c;
        c.u = (uint32_t)bits;
        *v = (@prefix@_real)c.f;
    } else {
        union {
            uint64_t u;
            double d;
        } c;
        c.u = bits;
        *v = (@prefix@_real)c.d;
    }
    return p;
}

static char *put_hex(char *o, uint64_t bits, int digits)
{
    int i;
    *o++ = ' ';
    for (i = digits - 1; i >= 0; i--)
        *o++ = "0123456789abcdef"[(bits >> (4 * i)) & 15u];
    return o;
}

static char *put_real(char *o, @prefix@_real v)
{
    if (sizeof(@prefix@_real) == 4) {
        union {
            uint32_t u;
            float f;
        } c;
        c.f = (float)v;
        return put_hex(o, c.u, 8);
    } else {
        union {
            uint64_t u;
            double d;
        } c;
        c.d = (double)v;
        return put_hex(o, c.u, 16);
    }
}

static char *put_int(char *o, long v)
{
    char tmp[24];
    int n = 0;
    unsigned long m = v < 0 ? (unsigned long)(-v) : (unsigned long)v;
    *o++ = ' ';
    if (v < 0)
        *o++ = '-';
    do {
        tmp[n++] = (char)('0' + m % 10);
        m /= 10;
    } while (m);
    while (n)
        *o++ = tmp[--n];
    return o;
}

static uint32_t ticks(void)
{
    return SYST_CVR;
}

/* SysTick counts of a loop of 2 x 2^20 instructions (subs, bne). */
static uint32_t calibrate(void)
{
    uint32_t t0, t1, n = 1u << 20;
    t0 = ticks();
    __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(n) : : "cc");
    t1 = ticks();
    return (t0 - t1) & 0xFFFFFFu;
}

int main(void)
{
    char out[256], *o;
    @prefix@_real v[9], u[4], xh[6];
    uintptr_t sp_call;
    int i;
    fd_in = sh_open_console(0);
    fd_out = sh_open_console(4);
    SYST_RVR = 0xFFFFFFu;
    SYST_CVR = 0;
    SYST_CSR = 5u; /* enabled, core clock, no interrupt */
    __asm__ volatile("mov %0, sp" : "=r"(sp_call));
    o = out;
    *o++ = 'r', *o++ = 'e', *o++ = 'a', *o++ = 'd', *o++ = 'y';
    o = put_int(o, (long)sizeof(@prefix@_real));
    o = put_int(o, 2L * 1048576L);
    o = put_int(o, (long)calibrate());
    *o++ = '\n', *o = 0;
    put(out);
    while (get_line()) {
        const char *p = line + 1;
        if (line[0] == 'i') {
            for (i = 0; i < 6; i++)
                p = parse_real(p, &v[i]);
            i = @prefix@_ctrl_init(&ctrl);
            if (i == 0)
                i = @prefix@_filter_init(&filt, v);
            put(i == 0 ? "ok\n" : "fail\n");
        } else if (line[0] == 's') {
            uint32_t t0, t1, t2, t3;
            int st_u, st_c, st_p;
            for (i = 0; i < 9; i++)
                p = parse_real(p, &v[i]);
            t0 = ticks();
            st_u = @prefix@_filter_update(&filt, v);
            @prefix@_filter_state(&filt, xh);
            t1 = ticks();
            st_c = @prefix@_ctrl_step(&ctrl, xh, v + 3, u);
            t2 = ticks();
            st_p = @prefix@_filter_predict(&filt, u);
            t3 = ticks();
            o = out;
            *o++ = 'u';
            for (i = 0; i < 4; i++)
                o = put_real(o, u[i]);
            for (i = 0; i < 6; i++)
                o = put_real(o, xh[i]);
            o = put_int(o, st_c);
            o = put_int(o, st_u);
            o = put_int(o, st_p);
            o = put_int(o, (long)((t1 - t2) & 0xFFFFFFu));
            o = put_int(o, (long)(((t0 - t1) + (t2 - t3)) & 0xFFFFFFu));
            *o++ = '\n', *o = 0;
            put(out);
        } else if (line[0] == 'q') {
            break;
        }
    }
    o = out;
    *o++ = 'e', *o++ = 'n', *o++ = 'd';
    o = put_int(o, (long)omnihinf_stack_high_water());
    o = put_int(o, (long)(sp_call - omnihinf_stack_low_address()));
    *o++ = '\n', *o = 0;
    put(out);
    sh_exit(0);
    return 0;
}
