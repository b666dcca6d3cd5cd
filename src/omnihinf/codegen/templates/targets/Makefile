# @STAMP@
# Bare-metal builds of the generated library (arm-none-eabi-gcc and newlib).
#   make m4f       pil_m4f.elf: the QEMU mps2-an386 (Cortex-M4F) PIL image
#   make m7        pil_m7.elf:  the QEMU mps2-an500 (Cortex-M7) PIL image
#   make skeletons stm32f4_main.o (Cortex-M4F) and teensy4_main.o (Cortex-M7), compiled only
# Generate with --float32 for the Cortex-M4F (single-precision FPU); the Cortex-M7's
# FPU (fpv5-d16) runs either build.
ARM_CC ?= arm-none-eabi-gcc
M4F = -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
M7 = -mcpu=cortex-m7 -mthumb -mfloat-abi=hard -mfpu=fpv5-d16
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic -ffunction-sections -fdata-sections
# the library: every .c file of the generated folder but the hosted example
LIB = $(filter-out ../example_main.c,$(wildcard ../*.c))
LDFLAGS = -nostartfiles --specs=nano.specs --specs=nosys.specs -Wl,--gc-sections -T mps2.ld
PIL = pil_main.c startup_cortex_m.c $(LIB)

all: m4f m7

m4f: pil_m4f.elf
m7: pil_m7.elf

pil_m4f.elf: $(PIL) ../*.h *.h mps2.ld
	$(ARM_CC) $(M4F) $(CFLAGS) -I.. -I. -o $@ $(PIL) $(LDFLAGS) -Wl,-Map=pil_m4f.map -lm

pil_m7.elf: $(PIL) ../*.h *.h mps2.ld
	$(ARM_CC) $(M7) $(CFLAGS) -I.. -I. -o $@ $(PIL) $(LDFLAGS) -Wl,-Map=pil_m7.map -lm

skeletons: stm32f4_main.o teensy4_main.o

stm32f4_main.o: stm32f4_main.c ../*.h
	$(ARM_CC) $(M4F) $(CFLAGS) -I.. -c stm32f4_main.c -o $@

teensy4_main.o: teensy4_main.c ../*.h
	$(ARM_CC) $(M7) $(CFLAGS) -I.. -c teensy4_main.c -o $@

# Run the Cortex-M4F image by hand (type "q" and Enter to end it):
run-m4f: pil_m4f.elf
	qemu-system-arm -M mps2-an386 -display none -monitor none -serial none \
	  -semihosting-config enable=on,target=native -icount shift=0 -kernel pil_m4f.elf

clean:
	rm -f *.elf *.map *.o

.PHONY: all m4f m7 skeletons run-m4f clean
