#include "semihost.h"

static int call(int operation, const void *argument)
{
    register int r0 __asm("r0") = operation;
    register const void *r1 __asm("r1") = argument;
    __asm volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void semihost_write0(const char *text) { call(0x04, text); } /* SYS_WRITE0 */

void semihost_exit(int status)
{
    /* SYS_EXIT: ADP_Stopped_ApplicationExit ends QEMU with status 0, RunTimeErrorUnknown with 1 */
    call(0x18, (const void *)(status == 0 ? 0x20026 : 0x20023));
    for (;;) {
    }
}
