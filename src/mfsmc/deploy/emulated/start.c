/* A bare-metal start for the emulated Cortex-M boards (QEMU's mps2-an386 and mps2-an500): the vector table, a reset
   handler that sets up .data and .bss and turns the FPU on, and ARM semihosting for output and the exit code. */
#include <stdint.h>

extern uint32_t __stack_top, __data_load, __data_start, __data_end, __bss_start, __bss_end;
int main(void);

static uint32_t semihost(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void emu_write(const char *text) /* SYS_WRITE0: a NUL-terminated string to the host's standard output */
{
    semihost(0x04, text);
}

void emu_exit(int code) /* SYS_EXIT_EXTENDED, ADP_Stopped_ApplicationExit: the emulator exits with code */
{
    uint32_t block[2] = {0x20026u, (uint32_t)code};
    semihost(0x20, block);
    for (;;) {
    }
}

/* What the compiler may call for a struct copy or a cleared array when there is no C library. */
void *memcpy(void *to, const void *from, unsigned int n)
{
    unsigned char *t = to;
    const unsigned char *f = from;
    while (n--) {
        *t++ = *f++;
    }
    return to;
}

void *memset(void *to, int value, unsigned int n)
{
    unsigned char *t = to;
    while (n--) {
        *t++ = (unsigned char)value;
    }
    return to;
}

void emu_reset(void)
{
    uint32_t *src = &__data_load, *dst = &__data_start;
    while (dst < &__data_end) {
        *dst++ = *src++;
    }
    for (dst = &__bss_start; dst < &__bss_end; dst++) {
        *dst = 0u;
    }
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20; /* CPACR: CP10 and CP11, the FPU, full access */
    __asm__ volatile("dsb\n\tisb");
    emu_exit(main());
}

static void emu_fault(void)
{
    emu_write("fault\n");
    emu_exit(3);
}

__attribute__((section(".vectors"), used)) static const void *const vectors[16] = {
    &__stack_top, (const void *)emu_reset, (const void *)emu_fault, (const void *)emu_fault,
    (const void *)emu_fault, (const void *)emu_fault, (const void *)emu_fault,
};
