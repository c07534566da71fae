/* The serial port over USB that both ports' HALs use, written against TinyUSB's CDC
 * API (usb_cdc.h). */
#include <stddef.h>

#include "usb_cdc.h"

void vgc_usb_init(void) {
    (void)tud_init(0);
}

void vgc_usb_task(void) {
    tud_task_ext(0, false);
}

size_t vgc_usb_read(uint8_t *buf, size_t cap) {
    vgc_usb_task();
    if (tud_cdc_n_available(0) == 0u) {
        return 0;
    }
    return tud_cdc_n_read(0, buf, (uint32_t)cap);
}

void vgc_usb_write(const uint8_t *data, size_t n, uint32_t spin) {
    while (n > 0u && spin-- > 0u) {
        const uint32_t k = tud_cdc_n_write(0, data, (uint32_t)n);
        data += k;
        n -= k;
        if (n > 0u) {
            vgc_usb_task(); /* let the stack send what is queued */
        }
    }
    (void)tud_cdc_n_write_flush(0); /* one frame, one USB packet: low latency */
}
