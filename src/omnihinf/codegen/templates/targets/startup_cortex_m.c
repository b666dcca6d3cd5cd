/* @STAMP@ */
/* Reset handler and vector table of a bare-metal Cortex-M image (the QEMU boards and
 * the skeletons): enables the FPU, copies .data from flash, zeroes .bss, fills the
 * stack with a pattern (the high-water mark is where the pattern ends), calls main.
 * The symbols come from the linker script (mps2.ld). */
#include <stdint.h>

#include "startup_cortex_m.h"

extern uint32_t __data_load, __data_start, __data_end, __bss_start, __bss_end;
extern uint32_t __stack_limit, __stack_top;
extern int main(void);

#define CPACR (*(volatile uint32_t *)0xE000ED88u)

void Reset_Handler(void);
void Default_Handler(void);
void HardFault_Handler(void) __attribute__((weak, alias("Default_Handler")));
void SysTick_Handler(void) __attribute__((weak, alias("Default_Handler")));

void Default_Handler(void)
{
    for (;;) {
    }
}

/* Paint [__stack_limit, sp - 64) with the pattern; runs before any deep call. */
static void paint_stack(void)
{
    uint32_t *p = &__stack_limit, *end;
    __asm__ volatile("mov %0, sp" : "=r"(end));
    end -= 16;
    while (p < end)
        *p++ = OMNIHINF_STACK_PATTERN;
}

uint32_t omnihinf_stack_high_water(void)
{
    const uint32_t *p = &__stack_limit;
    while (p < &__stack_top && *p == OMNIHINF_STACK_PATTERN)
        p++;
    return (uint32_t)((const char *)&__stack_top - (const char *)p);
}

uint32_t omnihinf_stack_low_address(void)
{
    const uint32_t *p = &__stack_limit;
    while (p < &__stack_top && *p == OMNIHINF_STACK_PATTERN)
        p++;
    return (uint32_t)p;
}

void Reset_Handler(void)
{
    uint32_t *src = &__data_load, *dst = &__data_start;
    CPACR |= 0xFu << 20; /* CP10, CP11: full access to the FPU */
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    while (dst < &__data_end)
        *dst++ = *src++;
    for (dst = &__bss_start; dst < &__bss_end; dst++)
        *dst = 0;
    paint_stack();
    main();
    for (;;) {
    }
}

/* Initial stack pointer, then the handlers up to SysTick (exception numbers 1-15). */
typedef union {
    void (*fn)(void);
    const void *sp;
} vector_t;

__attribute__((section(".vectors"), used)) static const vector_t vectors[16] = {
    {.sp = &__stack_top},
    {Reset_Handler},
    {Default_Handler}, /* NMI */
    {HardFault_Handler},
    {HardFault_Handler}, /* MemManage */
    {HardFault_Handler}, /* BusFault */
    {HardFault_Handler}, /* UsageFault */
    {0},
    {0},
    {0},
    {0},
    {Default_Handler}, /* SVCall */
    {Default_Handler}, /* DebugMonitor */
    {0},
    {Default_Handler}, /* PendSV */
    {SysTick_Handler},
};
