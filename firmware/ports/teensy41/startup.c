/*
 * Teensy 4.1 start-up without Teensyduino: the boot header the i.MX RT1062's boot ROM
 * reads from the QSPI flash (FlexSPI configuration block at 0x60000000, image vector
 * table and boot data at 0x60001000), the vector table, and the reset handler.
 *
 * The header's layout follows the RT1060 reference manual (9.6 "Program image", 9.13.2
 * "FlexSPI NOR configuration block") with the values PJRC's bootloader-era
 * bootdata.c uses for the Teensy 4.1's 8 MB W25Q64JV (quad read 0xEB, 6 dummy cycles).
 * NOT CHECKED ON HARDWARE: if the ROM rejects it the Teensy stays in its bootloader
 * (teensy_loader_cli then can still reprogram it).
 */
#include <stdint.h>

#include "imxrt_regs.h"

extern uint32_t __data_load, __data_start, __data_end, __bss_start, __bss_end, __stack_top;
extern uint32_t __flash_image_length;
extern const uint32_t vector_table[];

int main(void);
void reset_handler(void);
void reset_continue(void);
void default_handler(void);
void isr_gpio1_16_31(void); /* port.c */
void isr_usb1(void);        /* port.c */

/* -- boot header ------------------------------------------------------------------------- */

__attribute__((section(".flashconfig"), used)) static const uint32_t flexspi_config[128] = {
    0x42464346u, /* tag "FCFB" */
    0x56010000u, /* version 1.0.0 */
    0,
    0x00020101u, /* readSampleClkSrc 1 (loopback from DQS pad), csHold 1, csSetup 2 */
    0, 0, 0,     /* device mode configuration: none */
    0,           /* config commands: none */
    0, 0, 0, 0, 0, 0, 0, 0,
    0,           /* controllerMiscOption */
    0x00030401u, /* deviceType 1 (serial NOR), sflashPadType 4 (quad), serialClkFreq 3 */
    0, 0,
    0x00800000u, /* sflashA1Size: 8 MB */
    0, 0, 0,
    0, 0, 0, 0,  /* pad setting overrides */
    0, 0, 0, 0,  /* timeout, command interval, data valid time, busy bit */
    /* lookupTable[64] from 0x80: 16 sequences of 4 words, 2 instructions a word */
    [32] = 0x0A1804EBu, 0x26043206u, /* 0 read: CMD 0xEB, RADDR 24 bits x4, DUMMY 6, READ */
    [36] = 0x24040405u,              /* 1 read status: CMD 0x05, READ 4 */
    [44] = 0x00000406u,              /* 3 write enable: CMD 0x06 */
    [52] = 0x08180420u,              /* 5 erase sector: CMD 0x20, RADDR 24 */
    [68] = 0x08180402u, 0x00002004u, /* 9 page program: CMD 0x02, RADDR 24, WRITE */
    [76] = 0x00000460u,              /* 11 chip erase: CMD 0x60 */
    [112] = 256u,                    /* 0x1C0 pageSize */
    [113] = 4096u,                   /* sectorSize */
    [114] = 1u,                      /* ipCmdSerialClkFreq */
    [116] = 0x00010000u,             /* blockSize 64 KB */
};

extern const uint32_t boot_data[3];
__attribute__((section(".ivt"), used)) static const uint32_t image_vector_table[8] = {
    0x402000D1u,                      /* header: tag 0xD1, length 32, version 4.0 */
    (uint32_t)(uintptr_t)reset_handler, /* entry */
    0,                                /* reserved */
    0,                                /* DCD: none */
    (uint32_t)(uintptr_t)boot_data,   /* boot data */
    (uint32_t)(uintptr_t)image_vector_table, /* self */
    0,                                /* CSF: unsigned image */
    0,
};

__attribute__((section(".bootdata"), used)) const uint32_t boot_data[3] = {
    0x60000000u,                                  /* image start */
    (uint32_t)(uintptr_t)&__flash_image_length,   /* image size */
    0,                                            /* not a plugin */
};

/* -- reset ------------------------------------------------------------------------------ */

/* The ROM jumps here with its own stack: take ours first (OCRAM2, always on). */
__attribute__((naked, noreturn)) void reset_handler(void) {
    __asm__ volatile("ldr r0, =__stack_top\n"
                     "msr msp, r0\n"
                     "b reset_continue\n");
}

void reset_continue(void) {
    REG32(SCB_CPACR) |= 0xFu << 20; /* CP10, CP11: the FPU (the code uses hard float) */
    __asm__ volatile("dsb\nisb" ::: "memory");
    REG32(SCB_VTOR) = (uint32_t)(uintptr_t)vector_table;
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
    for (;;) { /* an unexpected exception: stop here (the host's watchdog trips) */
    }
}

typedef void (*vector_t)(void);

/* 16 system exceptions and the RT1062's 160 interrupts; 1024-byte aligned (VTOR). */
__attribute__((section(".vectors"), used, aligned(1024))) const uint32_t vector_table[16 + 160] = {
    (uint32_t)(uintptr_t)&__stack_top,
    (uint32_t)(uintptr_t)reset_handler,
    (uint32_t)(uintptr_t)default_handler, /* NMI */
    (uint32_t)(uintptr_t)default_handler, /* HardFault */
    (uint32_t)(uintptr_t)default_handler, /* MemManage */
    (uint32_t)(uintptr_t)default_handler, /* BusFault */
    (uint32_t)(uintptr_t)default_handler, /* UsageFault */
    [11] = (uint32_t)(uintptr_t)default_handler, /* SVCall */
    [14] = (uint32_t)(uintptr_t)default_handler, /* PendSV */
    [15] = (uint32_t)(uintptr_t)default_handler, /* SysTick */
    [16 + IRQ_GPIO1_16_31] = (uint32_t)(uintptr_t)isr_gpio1_16_31,
    [16 + IRQ_USB_OTG1] = (uint32_t)(uintptr_t)isr_usb1,
};
