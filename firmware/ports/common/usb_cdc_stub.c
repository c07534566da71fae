/* Weak stand-ins for TinyUSB (see usb_cdc.h): a build without TinyUSB links and does
 * nothing on USB. Linking TinyUSB's device stack overrides every one of them; a real
 * build leaves this file out. */
#include <stddef.h>

#include "usb_cdc.h"

#define WEAK __attribute__((weak))

WEAK bool tud_init(uint8_t rhport) {
    (void)rhport;
    return false;
}

WEAK void tud_task_ext(uint32_t timeout_ms, bool in_isr) {
    (void)timeout_ms;
    (void)in_isr;
}

WEAK void dcd_int_handler(uint8_t rhport) {
    (void)rhport;
}

WEAK bool tud_cdc_n_connected(uint8_t itf) {
    (void)itf;
    return false;
}

WEAK uint32_t tud_cdc_n_available(uint8_t itf) {
    (void)itf;
    return 0;
}

WEAK uint32_t tud_cdc_n_read(uint8_t itf, void *buffer, uint32_t bufsize) {
    (void)itf;
    (void)buffer;
    (void)bufsize;
    return 0;
}

WEAK uint32_t tud_cdc_n_write_available(uint8_t itf) {
    (void)itf;
    return 0;
}

WEAK uint32_t tud_cdc_n_write(uint8_t itf, const void *buffer, uint32_t bufsize) {
    (void)itf;
    (void)buffer;
    (void)bufsize;
    return 0;
}

WEAK uint32_t tud_cdc_n_write_flush(uint8_t itf) {
    (void)itf;
    return 0;
}
