# @STAMP@
CC ?= cc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic
LDLIBS ?= -lm
SRC = @SOURCES@
OBJ = $(SRC:.c=.o)

all: lib@prefix@.a example

lib@prefix@.a: $(OBJ)
	$(AR) rcs $@ $(OBJ)

example: example_main.o lib@prefix@.a
	$(CC) $(CFLAGS) -o $@ example_main.o lib@prefix@.a $(LDLIBS)

lib@prefix@.so: $(SRC) *.h
	$(CC) $(CFLAGS) -fPIC -shared -o $@ $(SRC) $(LDLIBS)

%.o: %.c *.h
	$(CC) $(CFLAGS) -c $< -o $@

clean:
	rm -f *.o *.a *.so example

.PHONY: all clean
