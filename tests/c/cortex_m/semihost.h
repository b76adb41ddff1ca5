/* Arm semihosting (QEMU's -semihosting-config enable=on): text out, and the exit. */
#ifndef SEMIHOST_H
#define SEMIHOST_H

void semihost_write0(const char *text);
void semihost_exit(int status) __attribute__((noreturn));

#endif
