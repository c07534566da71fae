/* RP2040 start-up without the SDK: the vector table (placed at 0x10000100, right after
 * the 256-byte second-stage bootloader the boot ROM runs first, see rp2040.ld) and the
 * reset handler (copy .data, zero .bss, call main). */
#include <stdint.h>

extern uint32_t __data_load, __data_start, __data_end, __bss_start, __bss_end, __stack_top;

int main(void);
void reset_handler(void);
void default_handler(void);
void isr_usbctrl(void); /* port.c */

void reset_handler(void) {
    const uint32_t *src = &__data_load;
    for (uint32_t *dst = &__data_start; dst < &__data_end;) {
        *dst++ = *src++;
    }
    for (uint32_t *dst = &__bss_start; dst < &__bss_end;) {
        *dst++ = 0u;
    }
    (void)main();
    for (;;) {
    }
}

void default_handler(void) {
    for (;;) { /* an unexpected exception: stop here (the watchdog of the host trips) */
    }
}

typedef void (*vector_t)(void);

/* 16 system exceptions, then the RP2040's 26 interrupts (datasheet 2.3.2). */
__attribute__((section(".vectors"), used)) static const vector_t vectors[16 + 26] = {
    (vector_t)(uintptr_t)&__stack_top, /* initial stack pointer */
    reset_handler,
    default_handler, /* NMI */
    default_handler, /* HardFault */
    [11] = default_handler, /* SVCall */
    [14] = default_handler, /* PendSV */
    [15] = default_handler, /* SysTick */
    [16 + 5] = isr_usbctrl, /* USBCTRL_IRQ */
};
