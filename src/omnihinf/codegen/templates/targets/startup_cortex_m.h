/* @STAMP@ */
/* The startup code's stack measurement (startup_cortex_m.c). */
#ifndef OMNIHINF_STARTUP_CORTEX_M_H
#define OMNIHINF_STARTUP_CORTEX_M_H

#include <stdint.h>

#define OMNIHINF_STACK_PATTERN 0xA5C3A5C3u

/* Bytes of the stack ever used since reset (the painted pattern overwritten). */
uint32_t omnihinf_stack_high_water(void);
/* The lowest stack address ever written since reset. */
uint32_t omnihinf_stack_low_address(void);

#endif
