/*
 * The RP2040 board port (a Raspberry Pi Pico or any RP2040 board): the HAL of
 * vgc_hal.h on bare registers, and main(). NOT YET RUN ON HARDWARE: it compiles and
 * links (make rp2040); see firmware/README.md for what a first bring-up must check.
 *
 * Pins (GPIO numbers; all 26 of a Pico's user GPIOs are used):
 *   encoders  A/B: GP0/1, GP2/3, GP4/5, GP6/7, GP8/9, GP10/11 (rods 0..5; B = A + 1,
 *             as the PIO program reads two consecutive pins), pulled up
 *   PWM       GP12 .. GP17 (rods 0..5): 20 kHz, to each H-bridge's EN/PWM input
 *   direction GP18 .. GP22, GP26 (rods 0..5): to each H-bridge's PH/DIR input
 *   enable    GP27: all drivers' enable (nSLEEP), high = enabled
 *   nFAULT    GP28: the drivers' fault outputs wired together (open drain, active low)
 *   USB       the RP2040's own USB port: the host's serial link (CDC ACM via TinyUSB)
 *
 * Encoders: one PIO state machine per encoder (PIO0 SM0..3, PIO1 SM0..1), running a
 * x4 quadrature decoder that keeps the count in its Y register and pushes it to the RX
 * FIFO continually; the CPU reads the newest. Counting in the PIO, the CPU never misses
 * an edge, whatever the main loop does.
 */
#include <stddef.h>
#include <stdint.h>

#include "rp2040_regs.h"
#include "usb_cdc.h"
#include "vgc_board.h"

#define XOSC_HZ 12000000u
#define PWM_WRAP 6249u /* 125 MHz / 6250 = 20 kHz */
#define ENABLE_PIN 27u
#define FAULT_PIN 28u

static const uint8_t pwm_pin[VGC_MOTORS] = {12, 13, 14, 15, 16, 17};
static const uint8_t dir_pin[VGC_MOTORS] = {18, 19, 20, 21, 22, 26};
static const uint8_t enc_pin_a[VGC_MOTORS] = {0, 2, 4, 6, 8, 10};

/* -- clocks: 12 MHz crystal, clk_sys 125 MHz, clk_usb 48 MHz, 1 us timer tick --------- */

static void unreset(uint32_t mask) {
    REG_CLR(RESETS_RESET) = mask;
    while ((REG(RESETS_DONE) & mask) != mask) {
    }
}

static void pll_start(uint32_t base, uint32_t fbdiv, uint32_t post1, uint32_t post2) {
    REG(base + PLL_CS) = 1u; /* reference divider 1: 12 MHz */
    REG(base + PLL_FBDIV_INT) = fbdiv;
    REG_CLR(base + PLL_PWR) = PLL_PWR_PD | PLL_PWR_VCOPD;
    while (!(REG(base + PLL_CS) & PLL_CS_LOCK)) {
    }
    REG(base + PLL_PRIM) = (post1 << 16) | (post2 << 12);
    REG_CLR(base + PLL_PWR) = PLL_PWR_POSTDIVPD;
}

static void clocks_init(void) {
    REG(CLK_SYS_RESUS_CTRL) = 0;
    REG(XOSC_CTRL) = XOSC_CTRL_RANGE_1_15MHZ;
    REG(XOSC_STARTUP) = ((XOSC_HZ / 1000u) + 128u) / 256u; /* about 1 ms */
    REG_SET(XOSC_CTRL) = XOSC_CTRL_ENABLE;
    while (!(REG(XOSC_STATUS) & XOSC_STATUS_STABLE)) {
    }
    /* Off the PLLs' outputs before restarting them (glitchless muxes). */
    REG_CLR(CLK_SYS_CTRL) = 0x1u;
    while (REG(CLK_SYS_SELECTED) != (1u << CLK_SYS_SRC_REF)) {
    }
    REG(CLK_REF_CTRL) = CLK_REF_SRC_ROSC;
    while (REG(CLK_REF_SELECTED) != (1u << CLK_REF_SRC_ROSC)) {
    }
    REG_SET(RESETS_RESET) = RESET_PLL_SYS | RESET_PLL_USB;
    unreset(RESET_PLL_SYS | RESET_PLL_USB);
    pll_start(PLL_SYS_BASE, 125u, 6u, 2u); /* VCO 1500 MHz / 6 / 2 = 125 MHz */
    pll_start(PLL_USB_BASE, 100u, 5u, 5u); /* VCO 1200 MHz / 5 / 5 = 48 MHz */
    REG(CLK_REF_DIV) = 1u << 8;
    REG(CLK_REF_CTRL) = CLK_REF_SRC_XOSC;
    while (REG(CLK_REF_SELECTED) != (1u << CLK_REF_SRC_XOSC)) {
    }
    REG(CLK_SYS_DIV) = 1u << 8;
    REG(CLK_SYS_CTRL) = 0u << 5; /* aux source: pll_sys */
    REG(CLK_SYS_CTRL) = (0u << 5) | CLK_SYS_SRC_AUX;
    while (REG(CLK_SYS_SELECTED) != (1u << CLK_SYS_SRC_AUX)) {
    }
    REG(CLK_USB_DIV) = 1u << 8;
    REG(CLK_USB_CTRL) = CLK_CTRL_ENABLE | (0u << 5); /* pll_usb */
    REG(CLK_PERI_CTRL) = CLK_CTRL_ENABLE | (0u << 5); /* clk_sys */
    REG(WATCHDOG_TICK) = WATCHDOG_TICK_ENABLE | (XOSC_HZ / 1000000u); /* 1 MHz tick */
}

/* -- GPIO and PWM ------------------------------------------------------------------- */

static void gpio_function(uint32_t pin, uint32_t func, uint32_t pad) {
    REG(PADS_GPIO(pin)) = pad;
    REG(GPIO_CTRL(pin)) = func;
}

static void outputs_init(void) {
    for (unsigned j = 0; j < VGC_MOTORS; j++) {
        const uint32_t slice = (pwm_pin[j] >> 1) & 7u;
        REG(PWM_DIV(slice)) = 1u << 4; /* divide by 1.0 */
        REG(PWM_TOP(slice)) = PWM_WRAP;
        REG(PWM_CSR(slice)) = PWM_CSR_EN;
        gpio_function(pwm_pin[j], FUNC_PWM, PAD_DRIVE_4MA);
        gpio_function(dir_pin[j], FUNC_SIO, PAD_DRIVE_4MA);
        REG(SIO_GPIO_OE_SET) = 1u << dir_pin[j];
    }
    REG(SIO_GPIO_OUT_CLR) = 1u << ENABLE_PIN; /* drivers off until the first command */
    gpio_function(ENABLE_PIN, FUNC_SIO, PAD_DRIVE_4MA);
    REG(SIO_GPIO_OE_SET) = 1u << ENABLE_PIN;
    gpio_function(FAULT_PIN, FUNC_SIO, PAD_IE | PAD_PUE | PAD_SCHMITT);
}

static void hal_pwm_write(void *ctx, unsigned motor, int16_t duty) {
    (void)ctx;
    const uint32_t pin = pwm_pin[motor];
    const uint32_t slice = (pin >> 1) & 7u;
    const uint32_t magnitude = (uint32_t)(duty < 0 ? -duty : duty);
    const uint32_t level = magnitude * (PWM_WRAP + 1u) / VGC_DUTY_MAX;
    if (duty >= 0) {
        REG(SIO_GPIO_OUT_SET) = 1u << dir_pin[motor];
    } else {
        REG(SIO_GPIO_OUT_CLR) = 1u << dir_pin[motor];
    }
    const uint32_t cc = REG(PWM_CC(slice));
    REG(PWM_CC(slice)) = (pin & 1u) ? (cc & 0x0000FFFFu) | (level << 16)
                                    : (cc & 0xFFFF0000u) | level;
}

static void hal_drivers_enable(void *ctx, bool on) {
    (void)ctx;
    if (on) {
        REG(SIO_GPIO_OUT_SET) = 1u << ENABLE_PIN;
    } else {
        REG(SIO_GPIO_OUT_CLR) = 1u << ENABLE_PIN;
    }
}

static uint8_t hal_drive_fault(void *ctx) {
    (void)ctx;
    /* One wired-OR line: which driver it is cannot be told, so it reports driver 1. */
    return (REG(SIO_GPIO_IN) & (1u << FAULT_PIN)) ? 0u : 0x01u;
}

/* -- encoders: PIO quadrature decoding ----------------------------------------------- */

/* The program, hand-assembled (PIO instruction encoding, datasheet 3.4). Loaded at
 * offset 0 of each PIO: `mov pc, isr` jumps into the 16-entry table at 0..15, indexed by
 * (previous AB << 2) | new AB, whose entries go to increment, decrement or no change.
 *
 *  0..15  jmp update / increment / decrement   (the transition table)
 *  16 decrement: jmp y--, update
 *  17 update:    mov isr, y          .wrap_target
 *  18            push noblock        the count, for the CPU
 *  19            out isr, 2          previous AB (OSR shifts right)
 *  20            in pins, 2          new AB (ISR shifts left): ISR = prev << 2 | new
 *  21            mov osr, isr        keep it: its low 2 bits are the next "previous"
 *  22            mov pc, isr         into the table
 *  23 increment: mov y, ~y           y + 1 = ~(~y - 1)
 *  24            jmp y--, 25
 *  25            mov y, ~y           .wrap (back to 17)
 */
#define PIO_UPDATE 17u
#define PIO_DECREMENT 16u
#define PIO_INCREMENT 23u
#define JMP(addr) ((uint16_t)(0x0000u | (addr)))
#define JMP_Y_DEC(addr) ((uint16_t)(0x0080u | (addr)))

static const uint16_t quadrature_program[26] = {
    /* AB states in Gray order 00 -> 01 -> 11 -> 10 -> 00 count up */
    JMP(PIO_UPDATE),    JMP(PIO_INCREMENT), JMP(PIO_DECREMENT), JMP(PIO_UPDATE),    /* 00 -> */
    JMP(PIO_DECREMENT), JMP(PIO_UPDATE),    JMP(PIO_UPDATE),    JMP(PIO_INCREMENT), /* 01 -> */
    JMP(PIO_INCREMENT), JMP(PIO_UPDATE),    JMP(PIO_UPDATE),    JMP(PIO_DECREMENT), /* 10 -> */
    JMP(PIO_UPDATE),    JMP(PIO_DECREMENT), JMP(PIO_INCREMENT), JMP(PIO_UPDATE),    /* 11 -> */
    JMP_Y_DEC(PIO_UPDATE), /* 16 */
    0xA0C2u,               /* 17 mov isr, y */
    0x8000u,               /* 18 push noblock */
    0x60C2u,               /* 19 out isr, 2 */
    0x4002u,               /* 20 in pins, 2 */
    0xA0E6u,               /* 21 mov osr, isr */
    0xA0A6u,               /* 22 mov pc, isr */
    0xA04Au,               /* 23 mov y, ~y */
    JMP_Y_DEC(25u),        /* 24 */
    0xA04Au,               /* 25 mov y, ~y */
};
#define PIO_SET_Y_0 0xE040u     /* set y, 0 */
#define PIO_MOV_OSR_PINS 0xA0E0u /* mov osr, pins: start from the present AB */

static uint32_t pio_base(unsigned encoder) {
    return encoder < 4u ? PIO0_BASE : PIO1_BASE;
}

static void encoders_init(void) {
    for (unsigned i = 0; i < 26u; i++) {
        REG(PIO0_BASE + PIO_INSTR_MEM(i)) = quadrature_program[i];
        REG(PIO1_BASE + PIO_INSTR_MEM(i)) = quadrature_program[i];
    }
    for (unsigned j = 0; j < VGC_MOTORS; j++) {
        const uint32_t base = pio_base(j);
        const uint32_t sm = j % 4u;
        const uint32_t a = enc_pin_a[j];
        const uint32_t func = j < 4u ? FUNC_PIO0 : FUNC_PIO1;
        gpio_function(a, func, PAD_IE | PAD_PUE | PAD_SCHMITT);
        gpio_function(a + 1u, func, PAD_IE | PAD_PUE | PAD_SCHMITT);
        REG(base + PIO_SM_CLKDIV(sm)) = 1u << 16; /* full speed: ~12 M samples/s */
        REG(base + PIO_SM_EXECCTRL(sm)) = PIO_EXECCTRL_WRAP(25u, PIO_UPDATE);
        REG(base + PIO_SM_SHIFTCTRL(sm)) = PIO_SHIFTCTRL_OUT_RIGHT; /* IN shifts left */
        REG(base + PIO_SM_PINCTRL(sm)) = PIO_PINCTRL_IN_BASE(a);
        REG(base + PIO_SM_INSTR(sm)) = PIO_SET_Y_0;
        REG(base + PIO_SM_INSTR(sm)) = PIO_MOV_OSR_PINS;
        REG(base + PIO_SM_INSTR(sm)) = JMP(PIO_UPDATE);
    }
    REG_SET(PIO0_BASE + PIO_CTRL) = 0xFu; /* enable SM0..3 */
    REG_SET(PIO1_BASE + PIO_CTRL) = 0x3u; /* enable SM0..1 */
}

static int32_t last_count[VGC_MOTORS];

static int32_t hal_encoder_read(void *ctx, unsigned motor) {
    (void)ctx;
    const uint32_t base = pio_base(motor);
    const uint32_t sm = motor % 4u;
    /* Drain the FIFO: the state machine refills it as it empties, so the last value
     * read is at most a few cycles old. */
    while (!(REG(base + PIO_FSTAT) & PIO_FSTAT_RXEMPTY(sm))) {
        last_count[motor] = (int32_t)REG(base + PIO_RXF(sm));
    }
    return last_count[motor];
}

/* -- clock, serial ------------------------------------------------------------------ */

static uint32_t hal_micros(void *ctx) {
    (void)ctx;
    return REG(TIMER_TIMERAWL);
}

static size_t hal_serial_read(void *ctx, uint8_t *buf, size_t cap) {
    (void)ctx;
    return vgc_usb_read(buf, cap);
}

static void hal_serial_write(void *ctx, const uint8_t *data, size_t n) {
    (void)ctx;
    vgc_usb_write(data, n, 1000u);
}

/* The USB controller's interrupt (vector table slot IRQ_USBCTRL, startup.c). */
void isr_usbctrl(void);
void isr_usbctrl(void) {
    dcd_int_handler(0);
}

/* -- the board ------------------------------------------------------------------------ */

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
    clocks_init();
    unreset(RESET_IO_BANK0 | RESET_PADS_BANK0 | RESET_PIO0 | RESET_PIO1 | RESET_PWM |
            RESET_TIMER | RESET_USBCTRL);
    outputs_init();
    encoders_init();
    vgc_usb_init();
    REG(NVIC_ISER) = 1u << IRQ_USBCTRL;

    vgc_board_config_t cfg;
    vgc_board_default_config(&cfg);
    static const char name[] = "vgc-rp2040 1";
    for (unsigned i = 0; i < sizeof name; i++) {
        cfg.firmware[i] = name[i];
    }
    /* The rig this port is for: 500-line encoders (x4) on the motors, 2 mm ball screws:
     * 2000 counts per 2 mm = 1e6 counts/m. Rest lengths of vgc-lab's default arm. */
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
