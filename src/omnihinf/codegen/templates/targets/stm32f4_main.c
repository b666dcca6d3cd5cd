/* @STAMP@ */
/* Skeleton: the controller and the filter at 1 kHz on an STM32F4 (Cortex-M4F, 168 MHz).
 * Generate the folder with `omnihinf codegen --float32 --dt 0.001`.
 *
 * Add this file and the five library files (../oh_model.c ../oh_linalg.c ../oh_ctrl.c
 * ../oh_filter.c ../omnihinf.c) to a CubeMX/CMSIS project, build with
 *   -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -O2
 * and define OMNIHINF_HAVE_CMSIS so that the device header ("stm32f4xx.h") is used;
 * without it the few core registers used here are defined below (the ARMv7-M
 * addresses, the CMSIS names), which is how the tests compile it.
 *
 * The 1 kHz tick is SysTick (any timer interrupt works the same way). Each tick:
 * read the sensors, run the filter update, the controller step and the filter
 * predict, write the torques. The DWT cycle counter times the three calls; the
 * worst case so far is kept in `omnihinf_cycles_max` (read it with a debugger).
 * Fill in board_read_pose(), board_reference() and board_write_torques(). */
#include <stdint.h>

#include "omnihinf.h"

#ifdef OMNIHINF_HAVE_CMSIS
#include "stm32f4xx.h"
#else
typedef struct {
    volatile uint32_t CTRL, LOAD, VAL, CALIB;
} SysTick_Type;
typedef struct {
    volatile uint32_t CTRL, CYCCNT;
} DWT_Type;
typedef struct {
    volatile uint32_t DHCSR, DCRSR, DCRDR, DEMCR;
} CoreDebug_Type;
#define SysTick ((SysTick_Type *)0xE000E010u)
#define DWT ((DWT_Type *)0xE0001000u)
#define CoreDebug ((CoreDebug_Type *)0xE000EDF0u)
#define CoreDebug_DEMCR_TRCENA_Msk (1u << 24)
#define DWT_CTRL_CYCCNTENA_Msk 1u
#define SysTick_CTRL_CLKSOURCE_Msk 4u
#define SysTick_CTRL_TICKINT_Msk 2u
#define SysTick_CTRL_ENABLE_Msk 1u
#endif

#define CORE_CLOCK_HZ 168000000u

static @prefix@_ctrl ctrl;
static @prefix@_filter filt;
volatile uint32_t omnihinf_cycles_last, omnihinf_cycles_max, omnihinf_errors;

/* Board hooks: replace with the encoders / motion capture and the motor drivers. */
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

void SysTick_Handler(void)
{
    @prefix@_real y[3], xh[6], xr[6], u[4];
    uint32_t c0 = DWT->CYCCNT, c;
    int st;
    board_read_pose(y);
    board_reference(xr);
    st = @prefix@_filter_update(&filt, y);
    @prefix@_filter_state(&filt, xh);
    st |= @prefix@_ctrl_step(&ctrl, xh, xr, u); /* u is finite whatever the status */
    board_write_torques(u);
    st |= @prefix@_filter_predict(&filt, u);
    c = DWT->CYCCNT - c0;
    omnihinf_cycles_last = c;
    if (c > omnihinf_cycles_max)
        omnihinf_cycles_max = c;
    if (st != 0)
        omnihinf_errors++;
}

int main(void)
{
    const @prefix@_real x0[6] = {0, 0, 0, 0, 0, 0};
    /* (clock tree, GPIO and the motor drivers: CubeMX's init code goes here) */
    CoreDebug->DEMCR |= CoreDebug_DEMCR_TRCENA_Msk;
    DWT->CYCCNT = 0;
    DWT->CTRL |= DWT_CTRL_CYCCNTENA_Msk;
    if (@prefix@_ctrl_init(&ctrl) != 0 || @prefix@_filter_init(&filt, x0) != 0)
        for (;;) {
        }
    SysTick->LOAD = CORE_CLOCK_HZ / 1000u - 1u; /* 1 kHz: the dt baked in */
    SysTick->VAL = 0;
    SysTick->CTRL = SysTick_CTRL_CLKSOURCE_Msk | SysTick_CTRL_TICKINT_Msk | SysTick_CTRL_ENABLE_Msk;
    for (;;)
        __asm__ volatile("wfi");
}
