CC ?= cc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic
LDLIBS ?= -lm
SRC = oh_model.c oh_linalg.c oh_ctrl.c oh_dare.c oh_filter.c oh_latency.c omnihinf.c
OBJ = $(SRC:.c=.o)

all: libomnihinf.a example

libomnihinf.a: $(OBJ)
	$(AR) rcs $@ $(OBJ)

example: example_main.o libomnihinf.a
	$(CC) $(CFLAGS) -o $@ example_main.o libomnihinf.a $(LDLIBS)

libomnihinf.so: $(SRC) *.h
	$(CC) $(CFLAGS) -fPIC -shared -o $@ $(SRC) $(LDLIBS)

%.o: %.c *.h
	$(CC) $(CFLAGS) -c $< -o $@

clean:
	rm -f *.o *.a *.so example

.PHONY: all clean
