/*
 * RP2040 registers the port uses, from the RP2040 datasheet (Raspberry Pi, build
 * 2023-06), chapter 2 (system: resets, clocks, XOSC, PLL, watchdog tick, timer) and
 * chapters 2.19 (GPIO), 3 (PIO) and 4.5 (PWM). Only what port.c touches. Not checked on
 * hardware (see firmware/README.md).
 */
#ifndef VGC_RP2040_REGS_H
#define VGC_RP2040_REGS_H

#include <stdint.h>

#define REG(addr) (*(volatile uint32_t *)(uintptr_t)(addr))
/* Atomic register aliases (datasheet 2.1.2): +0x1000 XOR, +0x2000 SET, +0x3000 CLR. */
#define REG_SET(addr) REG((addr) + 0x2000u)
#define REG_CLR(addr) REG((addr) + 0x3000u)

/* Resets (2.14) */
#define RESETS_BASE 0x4000C000u
#define RESETS_RESET (RESETS_BASE + 0x0u)
#define RESETS_DONE (RESETS_BASE + 0x8u)
#define RESET_IO_BANK0 (1u << 5)
#define RESET_PADS_BANK0 (1u << 8)
#define RESET_PIO0 (1u << 10)
#define RESET_PIO1 (1u << 11)
#define RESET_PLL_SYS (1u << 12)
#define RESET_PLL_USB (1u << 13)
#define RESET_PWM (1u << 14)
#define RESET_TIMER (1u << 21)
#define RESET_USBCTRL (1u << 24)

/* Crystal oscillator (2.16), 12 MHz on the Pico */
#define XOSC_BASE 0x40024000u
#define XOSC_CTRL (XOSC_BASE + 0x00u)
#define XOSC_STATUS (XOSC_BASE + 0x04u)
#define XOSC_STARTUP (XOSC_BASE + 0x0Cu)
#define XOSC_CTRL_RANGE_1_15MHZ 0xAA0u
#define XOSC_CTRL_ENABLE (0xFABu << 12)
#define XOSC_STATUS_STABLE (1u << 31)

/* PLLs (2.18) */
#define PLL_SYS_BASE 0x40028000u
#define PLL_USB_BASE 0x4002C000u
#define PLL_CS 0x0u
#define PLL_PWR 0x4u
#define PLL_FBDIV_INT 0x8u
#define PLL_PRIM 0xCu
#define PLL_CS_LOCK (1u << 31)
#define PLL_PWR_PD (1u << 0)
#define PLL_PWR_POSTDIVPD (1u << 3)
#define PLL_PWR_VCOPD (1u << 5)

/* Clocks (2.15) */
#define CLOCKS_BASE 0x40008000u
#define CLK_REF_CTRL (CLOCKS_BASE + 0x30u)
#define CLK_REF_DIV (CLOCKS_BASE + 0x34u)
#define CLK_REF_SELECTED (CLOCKS_BASE + 0x38u)
#define CLK_SYS_CTRL (CLOCKS_BASE + 0x3Cu)
#define CLK_SYS_DIV (CLOCKS_BASE + 0x40u)
#define CLK_SYS_SELECTED (CLOCKS_BASE + 0x44u)
#define CLK_PERI_CTRL (CLOCKS_BASE + 0x48u)
#define CLK_USB_CTRL (CLOCKS_BASE + 0x54u)
#define CLK_USB_DIV (CLOCKS_BASE + 0x58u)
#define CLK_SYS_RESUS_CTRL (CLOCKS_BASE + 0x78u)
#define CLK_CTRL_ENABLE (1u << 11)
#define CLK_REF_SRC_ROSC 0x0u
#define CLK_REF_SRC_XOSC 0x2u
#define CLK_SYS_SRC_REF 0x0u
#define CLK_SYS_SRC_AUX 0x1u

/* Watchdog tick: the 1 us timebase of the timer (4.7.2) */
#define WATCHDOG_TICK 0x4005802Cu
#define WATCHDOG_TICK_ENABLE (1u << 9)

/* Timer (4.6): a 64-bit microsecond counter; TIMERAWL is its low word, not latched */
#define TIMER_TIMERAWL 0x40054028u

/* GPIO (2.19) */
#define IO_BANK0_BASE 0x40014000u
#define GPIO_CTRL(n) (IO_BANK0_BASE + 0x04u + 8u * (n))
#define FUNC_PWM 4u
#define FUNC_SIO 5u
#define FUNC_PIO0 6u
#define FUNC_PIO1 7u
#define PADS_BANK0_BASE 0x4001C000u
#define PADS_GPIO(n) (PADS_BANK0_BASE + 0x04u + 4u * (n))
#define PAD_IE (1u << 6)
#define PAD_PUE (1u << 3)
#define PAD_SCHMITT (1u << 1)
#define PAD_DRIVE_4MA (1u << 4)
#define SIO_BASE 0xD0000000u
#define SIO_GPIO_IN (SIO_BASE + 0x004u)
#define SIO_GPIO_OUT_SET (SIO_BASE + 0x014u)
#define SIO_GPIO_OUT_CLR (SIO_BASE + 0x018u)
#define SIO_GPIO_OE_SET (SIO_BASE + 0x024u)

/* PWM (4.5): eight slices of two channels; GPIO n is slice (n / 2) % 8, channel n % 2 */
#define PWM_BASE 0x40050000u
#define PWM_CSR(s) (PWM_BASE + 0x14u * (s) + 0x00u)
#define PWM_DIV(s) (PWM_BASE + 0x14u * (s) + 0x04u)
#define PWM_CC(s) (PWM_BASE + 0x14u * (s) + 0x0Cu)
#define PWM_TOP(s) (PWM_BASE + 0x14u * (s) + 0x10u)
#define PWM_CSR_EN (1u << 0)

/* PIO (3.7) */
#define PIO0_BASE 0x50200000u
#define PIO1_BASE 0x50300000u
#define PIO_CTRL 0x000u
#define PIO_FSTAT 0x004u
#define PIO_RXF(sm) (0x020u + 4u * (sm))
#define PIO_INSTR_MEM(i) (0x048u + 4u * (i))
#define PIO_SM_CLKDIV(sm) (0x0C8u + 0x18u * (sm))
#define PIO_SM_EXECCTRL(sm) (0x0CCu + 0x18u * (sm))
#define PIO_SM_SHIFTCTRL(sm) (0x0D0u + 0x18u * (sm))
#define PIO_SM_INSTR(sm) (0x0D8u + 0x18u * (sm))
#define PIO_SM_PINCTRL(sm) (0x0DCu + 0x18u * (sm))
#define PIO_FSTAT_RXEMPTY(sm) (1u << (8u + (sm)))
#define PIO_EXECCTRL_WRAP(top, bottom) (((uint32_t)(top) << 12) | ((uint32_t)(bottom) << 7))
#define PIO_SHIFTCTRL_OUT_RIGHT (1u << 19)
#define PIO_PINCTRL_IN_BASE(pin) ((uint32_t)(pin) << 15)

/* Cortex-M0+ */
#define NVIC_ISER 0xE000E100u
#define IRQ_USBCTRL 5u

#endif /* VGC_RP2040_REGS_H */
