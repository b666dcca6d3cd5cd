/* @STAMP@ */
/* Skeleton: the controller and the filter at 1 kHz on a Teensy 4.0 / 4.1 (NXP i.MX RT1062,
 * Cortex-M7, 600 MHz, double-precision FPU). Generate with `omnihinf codegen --dt 0.001`
 * (double) or with --float32 (about twice as fast on the M7's FPU for the same code).
 *
 * With Teensyduino (Arduino IDE or PlatformIO, board teensy41): copy the generated
 * folder into the sketch folder, rename this file to a .cpp or include it from the
 * sketch with extern "C", and call @prefix@_setup() from setup(); @prefix@_tick() runs
 * from an IntervalTimer:
 *     IntervalTimer t;  t.begin(@prefix@_tick, 1000);   // microseconds: 1 kHz
 * The core's DWT cycle counter (ARM_DWT_CYCCNT in Teensyduino, enabled by its startup
 * code) times each tick; the registers are defined here so that the file compiles on
 * its own (-mcpu=cortex-m7 -mthumb -mfloat-abi=hard -mfpu=fpv5-d16), as in the tests.
 * Fill in board_read_pose(), board_reference() and board_write_torques(). */
#include <stdint.h>

#include "omnihinf.h"

#define DWT_CTRL (*(volatile uint32_t *)0xE0001000u)
#define DWT_CYCCNT (*(volatile uint32_t *)0xE0001004u)
#define DEMCR (*(volatile uint32_t *)0xE000EDFCu)

static @prefix@_ctrl ctrl;
static @prefix@_filter filt;
volatile uint32_t omnihinf_cycles_last, omnihinf_cycles_max, omnihinf_errors;

__attribute__((weak)) void board_read_pose(@prefix@_real y[3])
{
    y[0] = y[1] = y[2] = 0; /* x (m), y (m), theta (rad) */
}

__attribute__((weak)) void board_reference(@prefix@_real x_ref[6])
{
    int i;
    for (i = 0; i < 6; i++)
        x_ref[i] = 0; /* [x, xdot, y, ydot, theta, thetadot] */
}

__attribute__((weak)) void board_write_torques(const @prefix@_real u[4])
{
    (void)u; /* N m at the motor shaft, already clipped at u_max */
}

/* Once, before the timer starts. Returns 0 on success. */
int @prefix@_setup(void)
{
    const @prefix@_real x0[6] = {0, 0, 0, 0, 0, 0};
    DEMCR |= 1u << 24; /* TRCENA */
    DWT_CTRL |= 1u;    /* CYCCNTENA */
    if (@prefix@_ctrl_init(&ctrl) != 0)
        return -1;
    return @prefix@_filter_init(&filt, x0);
}

/* Every period dt (the timer's callback). */
void @prefix@_tick(void)
{
    @prefix@_real y[3], xh[6], xr[6], u[4];
    uint32_t c0 = DWT_CYCCNT, c;
    int st;
    board_read_pose(y);
    board_reference(xr);
    st = @prefix@_filter_update(&filt, y);
    @prefix@_filter_state(&filt, xh);
    st |= @prefix@_ctrl_step(&ctrl, xh, xr, u);
    board_write_torques(u);
    st |= @prefix@_filter_predict(&filt, u);
    c = DWT_CYCCNT - c0;
    omnihinf_cycles_last = c;
    if (c > omnihinf_cycles_max)
        omnihinf_cycles_max = c;
    if (st != 0)
        omnihinf_errors++;
}
