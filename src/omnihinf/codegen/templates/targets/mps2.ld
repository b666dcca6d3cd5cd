/* @STAMP@ */
/* Memory map of the QEMU MPS2 boards (mps2-an386: Cortex-M4F, mps2-an500: Cortex-M7):
 * 4 MiB of SSRAM at 0x00000000 holds the code and constants ("FLASH": a real board's
 * flash), 4 MiB at 0x20000000 the data, the bss and the stack. */
MEMORY
{
    FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 4M
    RAM (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}

STACK_SIZE = 16K;

SECTIONS
{
    .text : {
        KEEP(*(.vectors))
        *(.text*)
        *(.rodata*)
        . = ALIGN(4);
    } > FLASH
    .ARM.exidx : { *(.ARM.exidx*) } > FLASH
    __data_load = LOADADDR(.data);
    .data : {
        . = ALIGN(4);
        __data_start = .;
        *(.data*)
        . = ALIGN(4);
        __data_end = .;
    } > RAM AT > FLASH
    .bss (NOLOAD) : {
        . = ALIGN(4);
        __bss_start = .;
        *(.bss*)
        *(COMMON)
        . = ALIGN(4);
        __bss_end = .;
    } > RAM
    .stack (NOLOAD) : {
        . = ALIGN(8);
        __stack_limit = .;
        . += STACK_SIZE;
        __stack_top = .;
    } > RAM
}
