/*
 * i.MX RT1062 registers the Teensy 4.1 port uses, from NXP's i.MX RT1060 Processor
 * Reference Manual (IMXRT1060RM rev. 3): CCM (clock gates), IOMUXC (pad mux and pad
 * control), GPIO, GPT, FlexPWM, USB PHY/PLL. Only what port.c touches. NOT CHECKED ON
 * HARDWARE (see firmware/README.md): a bring-up checks each against the manual.
 */
#ifndef VGC_IMXRT_REGS_H
#define VGC_IMXRT_REGS_H

#include <stdint.h>

#define REG32(addr) (*(volatile uint32_t *)(uintptr_t)(addr))
#define REG16(addr) (*(volatile uint16_t *)(uintptr_t)(addr))

/* CCM clock gates (RM 14.7): two bits per gate, 0b11 = on in all modes */
#define CCM_CCGR0 0x400FC068u
#define CCM_CCGR1 0x400FC06Cu
#define CCM_CCGR3 0x400FC074u
#define CCM_CCGR4 0x400FC078u
#define CCM_CCGR6 0x400FC080u
#define CCGR_ON(n) (3u << (2u * (n)))
#define CCGR1_GPT1 (CCGR_ON(10) | CCGR_ON(11)) /* gpt1 bus and serial clocks */
#define CCGR1_GPIO1 CCGR_ON(13)
#define CCGR0_GPIO2 CCGR_ON(15)
#define CCGR3_GPIO4 CCGR_ON(6)
#define CCGR4_PWM(n) CCGR_ON(7u + (n)) /* FlexPWM1..4: CG8..CG11 */
#define CCGR6_USBOH3 CCGR_ON(0)

/* IOMUXC (RM 11.6): mux and pad control of each pad */
#define IOMUXC_BASE 0x401F8000u
#define MUX_EMC(n) (IOMUXC_BASE + 0x014u + 4u * (n))
#define MUX_AD_B0(n) (IOMUXC_BASE + 0x0BCu + 4u * (n))
#define MUX_AD_B1(n) (IOMUXC_BASE + 0x0FCu + 4u * (n))
#define MUX_B0(n) (IOMUXC_BASE + 0x13Cu + 4u * (n))
#define MUX_B1(n) (IOMUXC_BASE + 0x17Cu + 4u * (n))
#define PAD_EMC(n) (IOMUXC_BASE + 0x204u + 4u * (n))
#define PAD_AD_B0(n) (IOMUXC_BASE + 0x2ACu + 4u * (n))
#define PAD_AD_B1(n) (IOMUXC_BASE + 0x2ECu + 4u * (n))
#define PAD_B0(n) (IOMUXC_BASE + 0x32Cu + 4u * (n))
#define PAD_B1(n) (IOMUXC_BASE + 0x36Cu + 4u * (n))
#define MUX_ALT5_GPIO 5u
#define PAD_OUTPUT 0x0008u                      /* DSE 1 (R0), slow slew, no keeper */
#define PAD_INPUT_PULLUP ((1u << 16) | (3u << 14) | (1u << 13) | (1u << 12)) /* HYS, 22k up */

/* GPIO (RM 12.5) */
#define GPIO1_BASE 0x401B8000u
#define GPIO2_BASE 0x401BC000u
#define GPIO4_BASE 0x401C4000u
#define GPIO_DR 0x00u
#define GPIO_GDIR 0x04u
#define GPIO_PSR 0x08u
#define GPIO_IMR 0x14u
#define GPIO_ISR 0x18u
#define GPIO_EDGE_SEL 0x1Cu
#define GPIO_DR_SET 0x84u
#define GPIO_DR_CLEAR 0x88u

/* GPT1 (RM 52): free-running, clocked by the 24 MHz crystal divided to 1 MHz */
#define GPT1_BASE 0x401EC000u
#define GPT_CR (GPT1_BASE + 0x00u)
#define GPT_PR (GPT1_BASE + 0x04u)
#define GPT_CNT (GPT1_BASE + 0x24u)
#define GPT_CR_EN (1u << 0)
#define GPT_CR_ENMOD (1u << 1)
#define GPT_CR_CLKSRC_24M (5u << 6)
#define GPT_CR_FRR (1u << 9)
#define GPT_CR_EN_24M (1u << 10)
#define GPT_CR_SWR (1u << 15)
#define GPT_PR_PRESCALER24M(n) ((uint32_t)((n) - 1u) << 12)
#define GPT_PR_PRESCALER(n) ((uint32_t)((n) - 1u))

/* FlexPWM (RM 55.4): 16-bit registers; submodule s at 0x60 * s */
#define FLEXPWM1_BASE 0x403DC000u
#define FLEXPWM2_BASE 0x403E0000u
#define FLEXPWM4_BASE 0x403E8000u
#define PWM_SM_INIT(s) (0x02u + 0x60u * (s))
#define PWM_SM_CTRL2(s) (0x04u + 0x60u * (s))
#define PWM_SM_CTRL(s) (0x06u + 0x60u * (s))
#define PWM_SM_VAL0(s) (0x0Au + 0x60u * (s))
#define PWM_SM_VAL1(s) (0x0Eu + 0x60u * (s))
#define PWM_SM_VAL2(s) (0x12u + 0x60u * (s))
#define PWM_SM_VAL3(s) (0x16u + 0x60u * (s))
#define PWM_OUTEN 0x180u
#define PWM_MCTRL 0x188u
#define PWM_CTRL2_INDEP (1u << 13)
#define PWM_CTRL_FULL (1u << 2)
#define PWM_OUTEN_PWMA(s) (1u << (8u + (s)))
#define PWM_MCTRL_LDOK(s) (1u << (s))
#define PWM_MCTRL_CLDOK(s) (1u << (4u + (s)))
#define PWM_MCTRL_RUN(s) (1u << (8u + (s)))

/* USB 1 (the Teensy's micro-USB port): PLL, PHY (RM 14.8, 42) */
#define CCM_ANALOG_PLL_USB1 0x400D8010u
#define CCM_ANALOG_PLL_USB1_SET 0x400D8014u
#define CCM_ANALOG_PLL_USB1_CLR 0x400D8018u
#define PLL_USB1_LOCK (1u << 31)
#define PLL_USB1_BYPASS (1u << 16)
#define PLL_USB1_ENABLE (1u << 13)
#define PLL_USB1_POWER (1u << 12)
#define PLL_USB1_EN_USB_CLKS (1u << 6)
#define USBPHY1_PWD 0x400D9000u
#define USBPHY1_CTRL_CLR 0x400D9038u
#define USBPHY_CTRL_SFTRST (1u << 31)
#define USBPHY_CTRL_CLKGATE (1u << 30)

/* Cortex-M7 */
#define SCB_VTOR 0xE000ED08u
#define SCB_CPACR 0xE000ED88u
#define NVIC_ISER(n) (0xE000E100u + 4u * (n))
#define IRQ_GPIO1_16_31 81u
#define IRQ_USB_OTG1 113u

#endif /* VGC_IMXRT_REGS_H */
