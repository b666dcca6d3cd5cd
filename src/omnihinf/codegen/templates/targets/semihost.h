/* @STAMP@ */
/* ARM semihosting (the debugger's or the emulator's host I/O) for the bare-metal
 * mains: open, read and write the host's console (":tt") and exit with a status.
 * Every call is a `bkpt 0xAB` trap: it halts a board that has no debugger attached,
 * so only the QEMU main uses it. */
#ifndef OMNIHINF_SEMIHOST_H
#define OMNIHINF_SEMIHOST_H

#define SH_OPEN 0x01
#define SH_WRITE 0x05
#define SH_READ 0x06
#define SH_EXIT_EXTENDED 0x20

static inline int sh_call(int op, void *arg)
{
    register int r0 __asm__("r0") = op;
    register void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

/* mode 0: read, 4: write (the "r" and "w" of fopen) */
static inline int sh_open_console(int mode)
{
    unsigned long a[3];
    a[0] = (unsigned long)":tt";
    a[1] = (unsigned long)mode;
    a[2] = 3;
    return sh_call(SH_OPEN, a);
}

/* Returns the number of bytes NOT written (0: all). */
static inline int sh_write(int fd, const void *buf, unsigned long n)
{
    unsigned long a[3];
    a[0] = (unsigned long)fd;
    a[1] = (unsigned long)buf;
    a[2] = n;
    return sh_call(SH_WRITE, a);
}

/* Returns the number of bytes NOT read (n: end of file). */
static inline int sh_read(int fd, void *buf, unsigned long n)
{
    unsigned long a[3];
    a[0] = (unsigned long)fd;
    a[1] = (unsigned long)buf;
    a[2] = n;
    return sh_call(SH_READ, a);
}

/* Ends the emulation with exit status `code` (ADP_Stopped_ApplicationExit). */
static inline void sh_exit(int code)
{
    unsigned long a[2];
    a[0] = 0x20026;
    a[1] = (unsigned long)code;
    sh_call(SH_EXIT_EXTENDED, a);
    for (;;) {
    }
}

#endif
