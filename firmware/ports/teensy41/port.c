/*
 * The Teensy 4.1 board port (NXP i.MX RT1062, Cortex-M7): the HAL of vgc_hal.h on bare
 * registers, and main(). NOT YET RUN ON HARDWARE: it compiles and links (make
 * teensy41); see firmware/README.md for what a first bring-up must check.
 *
 * Pins (Teensy 4.1 pin numbers, i.MX pads in brackets):
 *   PWM       4 [EMC_06 FlexPWM2 A0], 5 [EMC_08 FlexPWM2 A1], 6 [B0_10 FlexPWM2 A2],
 *             8 [B1_00 FlexPWM1 A3], 22 [AD_B1_08 FlexPWM4 A0], 23 [AD_B1_09 FlexPWM4 A1]
 *             (rods 0..5), to each H-bridge's EN/PWM input
 *   direction 2 [EMC_04], 3 [EMC_05], 9 [B0_11], 10 [B0_00], 11 [B0_02], 12 [B0_01]
 *   enable    24 [AD_B0_12]: all drivers' enable (nSLEEP), high = enabled
 *   nFAULT    25 [AD_B0_13]: the drivers' fault outputs wired together, active low
 *   encoders  A/B: 14/15, 16/17, 18/19, 20/21, 38/39, 40/41 (rods 0..5), all pads
 *             AD_B1_xx = GPIO1 bits 16..31, so one interrupt serves all twelve lines
 *   USB       the Teensy's micro-USB port: the host's serial link (CDC ACM via TinyUSB)
 *
 * Encoders are decoded in software, in the GPIO1 (16..31) interrupt, on both edges of
 * every line: simple and the same for all six. At the rods' top speed (0.12 m/s at 1e6
 * counts/m: 120 k edges/s per encoder) that is up to 720 k interrupts/s; a production
 * port would put four of them on the chip's ENC1..4 quadrature decoders (through the
 * XBAR) and keep this for two.
 */
#include <stddef.h>
#include <stdint.h>

#include "imxrt_regs.h"
#include "usb_cdc.h"
#include "vgc_board.h"

#define PWM_MODULO 7500u /* IPG clock 150 MHz / 7500 = 20 kHz */

typedef struct {
    uint32_t mux, pad; /* IOMUXC registers of the pad */
    uint32_t alt;      /* its mux mode */
    uint32_t gpio;     /* GPIO module base (for ALT5 pads) */
    uint32_t bit;      /* GPIO bit */
} pin_t;

typedef struct {
    pin_t pin;
    uint32_t flexpwm; /* module base */
    uint32_t sm;      /* submodule, channel A */
} pwm_t;

static const pwm_t pwm[VGC_MOTORS] = {
    {{MUX_EMC(6), PAD_EMC(6), 1, 0, 0}, FLEXPWM2_BASE, 0},
    {{MUX_EMC(8), PAD_EMC(8), 1, 0, 0}, FLEXPWM2_BASE, 1},
    {{MUX_B0(10), PAD_B0(10), 2, 0, 0}, FLEXPWM2_BASE, 2},
    {{MUX_B1(0), PAD_B1(0), 6, 0, 0}, FLEXPWM1_BASE, 3},
    {{MUX_AD_B1(8), PAD_AD_B1(8), 1, 0, 0}, FLEXPWM4_BASE, 0},
    {{MUX_AD_B1(9), PAD_AD_B1(9), 1, 0, 0}, FLEXPWM4_BASE, 1},
};

static const pin_t dir_pin[VGC_MOTORS] = {
    {MUX_EMC(4), PAD_EMC(4), MUX_ALT5_GPIO, GPIO4_BASE, 4},
    {MUX_EMC(5), PAD_EMC(5), MUX_ALT5_GPIO, GPIO4_BASE, 5},
    {MUX_B0(11), PAD_B0(11), MUX_ALT5_GPIO, GPIO2_BASE, 11},
    {MUX_B0(0), PAD_B0(0), MUX_ALT5_GPIO, GPIO2_BASE, 0},
    {MUX_B0(2), PAD_B0(2), MUX_ALT5_GPIO, GPIO2_BASE, 2},
    {MUX_B0(1), PAD_B0(1), MUX_ALT5_GPIO, GPIO2_BASE, 1},
};

static const pin_t enable_pin = {MUX_AD_B0(12), PAD_AD_B0(12), MUX_ALT5_GPIO, GPIO1_BASE, 12};
static const pin_t fault_pin = {MUX_AD_B0(13), PAD_AD_B0(13), MUX_ALT5_GPIO, GPIO1_BASE, 13};

/* Encoder lines: the AD_B1 pad number, which is also GPIO1 bit (16 + pad). */
static const uint8_t enc_a_pad[VGC_MOTORS] = {2, 7, 1, 10, 12, 4};
static const uint8_t enc_b_pad[VGC_MOTORS] = {3, 6, 0, 11, 13, 5};

/* -- pins ------------------------------------------------------------------------------ */

static void pin_setup(const pin_t *p, uint32_t pad_ctl) {
    REG32(p->pad) = pad_ctl;
    REG32(p->mux) = p->alt;
}

static void gpio_write(const pin_t *p, bool high) {
    REG32(p->gpio + (high ? GPIO_DR_SET : GPIO_DR_CLEAR)) = 1u << p->bit;
}

static void gpio_output(const pin_t *p) {
    gpio_write(p, false);
    REG32(p->gpio + GPIO_GDIR) |= 1u << p->bit;
    pin_setup(p, PAD_OUTPUT);
}

/* -- clock: GPT1 at 1 MHz from the 24 MHz crystal ---------------------------------------- */

static void timer_init(void) {
    REG32(CCM_CCGR1) |= CCGR1_GPT1;
    REG32(GPT_CR) = 0;
    REG32(GPT_CR) = GPT_CR_SWR;
    while (REG32(GPT_CR) & GPT_CR_SWR) {
    }
    /* 24 MHz / 8 / 3 = 1 MHz */
    REG32(GPT_PR) = GPT_PR_PRESCALER24M(8u) | GPT_PR_PRESCALER(3u);
    REG32(GPT_CR) = GPT_CR_EN_24M | GPT_CR_CLKSRC_24M | GPT_CR_FRR | GPT_CR_ENMOD;
    REG32(GPT_CR) |= GPT_CR_EN;
}

static uint32_t hal_micros(void *ctx) {
    (void)ctx;
    return REG32(GPT_CNT);
}

/* -- PWM and direction ------------------------------------------------------------------- */

static void outputs_init(void) {
    REG32(CCM_CCGR4) |= CCGR4_PWM(1) | CCGR4_PWM(2) | CCGR4_PWM(4);
    REG32(CCM_CCGR0) |= CCGR0_GPIO2;
    REG32(CCM_CCGR1) |= CCGR1_GPIO1;
    REG32(CCM_CCGR3) |= CCGR3_GPIO4;
    for (unsigned j = 0; j < VGC_MOTORS; j++) {
        const uint32_t base = pwm[j].flexpwm;
        const uint32_t sm = pwm[j].sm;
        REG16(base + PWM_SM_CTRL2(sm)) = PWM_CTRL2_INDEP;
        REG16(base + PWM_SM_CTRL(sm)) = PWM_CTRL_FULL; /* reload every period, no prescale */
        REG16(base + PWM_SM_INIT(sm)) = 0;
        REG16(base + PWM_SM_VAL0(sm)) = 0;
        REG16(base + PWM_SM_VAL1(sm)) = PWM_MODULO - 1u;
        REG16(base + PWM_SM_VAL2(sm)) = 0; /* A rises at the period's start */
        REG16(base + PWM_SM_VAL3(sm)) = 0; /* and falls at the duty: 0 = off */
        REG16(base + PWM_OUTEN) |= (uint16_t)PWM_OUTEN_PWMA(sm);
        REG16(base + PWM_MCTRL) |= (uint16_t)(PWM_MCTRL_LDOK(sm) | PWM_MCTRL_RUN(sm));
        pin_setup(&pwm[j].pin, PAD_OUTPUT);
        gpio_output(&dir_pin[j]);
    }
    gpio_output(&enable_pin); /* low: drivers off until the first command */
    REG32(fault_pin.gpio + GPIO_GDIR) &= ~(1u << fault_pin.bit);
    pin_setup(&fault_pin, PAD_INPUT_PULLUP);
}

static void hal_pwm_write(void *ctx, unsigned motor, int16_t duty) {
    (void)ctx;
    const pwm_t *p = &pwm[motor];
    const uint32_t magnitude = (uint32_t)(duty < 0 ? -duty : duty);
    const uint32_t level = magnitude * PWM_MODULO / VGC_DUTY_MAX;
    gpio_write(&dir_pin[motor], duty >= 0);
    /* VALx are double-buffered: clear LDOK, write, set LDOK (loaded at the next reload) */
    REG16(p->flexpwm + PWM_MCTRL) |= (uint16_t)PWM_MCTRL_CLDOK(p->sm);
    REG16(p->flexpwm + PWM_SM_VAL3(p->sm)) = (uint16_t)level;
    REG16(p->flexpwm + PWM_MCTRL) |= (uint16_t)PWM_MCTRL_LDOK(p->sm);
}

static void hal_drivers_enable(void *ctx, bool on) {
    (void)ctx;
    gpio_write(&enable_pin, on);
}

static uint8_t hal_drive_fault(void *ctx) {
    (void)ctx;
    /* One wired-OR line: which driver it is cannot be told, so it reports driver 1. */
    return (REG32(fault_pin.gpio + GPIO_PSR) & (1u << fault_pin.bit)) ? 0u : 0x01u;
}

/* -- encoders: x4 decoding in the GPIO interrupt ------------------------------------------- */

static volatile int32_t enc_count[VGC_MOTORS];
static uint8_t enc_state[VGC_MOTORS];
static uint32_t enc_mask;

/* Count change for (previous AB << 2) | new AB; A is bit 0. 00 -> 01 -> 11 -> 10 counts up. */
static const int8_t quadrature[16] = {0, 1, -1, 0, -1, 0, 0, 1, 1, 0, 0, -1, 0, -1, 1, 0};

static uint32_t enc_ab(uint32_t psr, unsigned j) {
    const uint32_t a = (psr >> (16u + enc_a_pad[j])) & 1u;
    const uint32_t b = (psr >> (16u + enc_b_pad[j])) & 1u;
    return (b << 1) | a;
}

void isr_gpio1_16_31(void);
void isr_gpio1_16_31(void) {
    REG32(GPIO1_BASE + GPIO_ISR) = enc_mask; /* clear first: a later edge interrupts again */
    const uint32_t psr = REG32(GPIO1_BASE + GPIO_PSR);
    for (unsigned j = 0; j < VGC_MOTORS; j++) {
        const uint32_t s = enc_ab(psr, j);
        enc_count[j] += quadrature[(enc_state[j] << 2) | s];
        enc_state[j] = (uint8_t)s;
    }
    __asm__ volatile("dsb" ::: "memory"); /* the flag clear lands before the return */
}

static void encoders_init(void) {
    for (unsigned j = 0; j < VGC_MOTORS; j++) {
        const uint8_t pads[2] = {enc_a_pad[j], enc_b_pad[j]};
        for (unsigned k = 0; k < 2u; k++) {
            const pin_t p = {MUX_AD_B1(pads[k]), PAD_AD_B1(pads[k]), MUX_ALT5_GPIO,
                             GPIO1_BASE, 16u + pads[k]};
            REG32(GPIO1_BASE + GPIO_GDIR) &= ~(1u << p.bit);
            pin_setup(&p, PAD_INPUT_PULLUP);
            enc_mask |= 1u << p.bit;
        }
    }
    const uint32_t psr = REG32(GPIO1_BASE + GPIO_PSR);
    for (unsigned j = 0; j < VGC_MOTORS; j++) {
        enc_state[j] = (uint8_t)enc_ab(psr, j);
    }
    REG32(GPIO1_BASE + GPIO_EDGE_SEL) |= enc_mask; /* both edges */
    REG32(GPIO1_BASE + GPIO_ISR) = enc_mask;
    REG32(GPIO1_BASE + GPIO_IMR) |= enc_mask;
    REG32(NVIC_ISER(IRQ_GPIO1_16_31 / 32u)) = 1u << (IRQ_GPIO1_16_31 % 32u);
}

static int32_t hal_encoder_read(void *ctx, unsigned motor) {
    (void)ctx;
    return enc_count[motor]; /* one aligned 32-bit load: atomic against the interrupt */
}

/* -- USB ------------------------------------------------------------------------------ */

static void usb_hw_init(void) {
    REG32(CCM_CCGR6) |= CCGR6_USBOH3;
    REG32(CCM_ANALOG_PLL_USB1_SET) = PLL_USB1_POWER | PLL_USB1_ENABLE | PLL_USB1_EN_USB_CLKS;
    REG32(CCM_ANALOG_PLL_USB1_CLR) = PLL_USB1_BYPASS;
    while (!(REG32(CCM_ANALOG_PLL_USB1) & PLL_USB1_LOCK)) {
    }
    REG32(USBPHY1_CTRL_CLR) = USBPHY_CTRL_SFTRST | USBPHY_CTRL_CLKGATE;
    REG32(USBPHY1_PWD) = 0;
}

void isr_usb1(void);
void isr_usb1(void) {
    dcd_int_handler(0);
}

static size_t hal_serial_read(void *ctx, uint8_t *buf, size_t cap) {
    (void)ctx;
    return vgc_usb_read(buf, cap);
}

static void hal_serial_write(void *ctx, const uint8_t *data, size_t n) {
    (void)ctx;
    vgc_usb_write(data, n, 1000u);
}

/* -- the board ----------------------------------------------------------------------- */

static const vgc_hal_t hal = {
    .ctx = NULL,
    .micros = hal_micros,
    .serial_read = hal_serial_read,
    .serial_write = hal_serial_write,
    .pwm_write = hal_pwm_write,
    .drivers_enable = hal_drivers_enable,
    .encoder_read = hal_encoder_read,
    .tracker_read = NULL, /* no tracker on this board: CAP_TRACKER is not announced */
    .drive_fault = hal_drive_fault,
};

static vgc_board_t board;

int main(void);
int main(void) {
    timer_init();
    outputs_init();
    encoders_init();
    usb_hw_init();
    vgc_usb_init();
    REG32(NVIC_ISER(IRQ_USB_OTG1 / 32u)) = 1u << (IRQ_USB_OTG1 % 32u);

    vgc_board_config_t cfg;
    vgc_board_default_config(&cfg);
    static const char name[] = "vgc-teensy41 1";
    for (unsigned i = 0; i < sizeof name; i++) {
        cfg.firmware[i] = name[i];
    }
    /* As the RP2040 port: 500-line encoders (x4) and 2 mm ball screws, 1e6 counts/m. */
    cfg.counts_per_m = 1000000u;
    static const float rest[VGC_MOTORS] = {0.435f, 0.435f, 0.435f, 0.87f, 0.87f, 0.87f};
    for (unsigned j = 0; j < VGC_MOTORS; j++) {
        cfg.rod_zero_m[j] = rest[j];
    }
    cfg.supply_v = 24.0f;
    cfg.voltage_limit_v = 24.0f;
    cfg.travel_counts = 70000; /* 70 mm */
    if (vgc_board_init(&board, &hal, &cfg) != VGC_OK) {
        for (;;) {
        }
    }
    for (;;) {
        vgc_board_poll(&board);
    }
}
