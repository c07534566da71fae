/*
 * Native USB serial (CDC ACM) for the board ports: the few functions of TinyUSB's device
 * stack (https://github.com/hathach/tinyusb, MIT) that the ports call. TinyUSB runs on
 * both targets (dcd_rp2040 for the RP2040's USB controller, dcd_ci_hs for the i.MX
 * RT1062's) and is what pico-sdk uses for stdio over USB.
 *
 * A real build compiles TinyUSB's src/ with a tusb_config.h (CFG_TUSB_MCU
 * OPT_MCU_RP2040 or OPT_MCU_MIMXRT1XXX, CFG_TUD_ENABLED 1, CFG_TUD_CDC 1, on the
 * RT1062 CFG_TUD_MAX_SPEED OPT_MODE_FULL_SPEED: the descriptors are full-speed ones)
 * and links it with the port, usb_serial.c and usb_descriptors.c. The cross builds of
 * this repository have no TinyUSB (no network to fetch it): usb_cdc_stub.c gives weak
 * do-nothing definitions so the image links and its size can be measured; linking
 * TinyUSB replaces them.
 */
#ifndef VGC_USB_CDC_H
#define VGC_USB_CDC_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* TinyUSB device API (tusb.h, device/usbd.h, class/cdc/cdc_device.h) */
bool tud_init(uint8_t rhport);
void tud_task_ext(uint32_t timeout_ms, bool in_isr);
void dcd_int_handler(uint8_t rhport); /* the USB interrupt's handler */
bool tud_cdc_n_connected(uint8_t itf);
uint32_t tud_cdc_n_available(uint8_t itf);
uint32_t tud_cdc_n_read(uint8_t itf, void *buffer, uint32_t bufsize);
uint32_t tud_cdc_n_write_available(uint8_t itf);
uint32_t tud_cdc_n_write(uint8_t itf, const void *buffer, uint32_t bufsize);
uint32_t tud_cdc_n_write_flush(uint8_t itf);

/* The serial port over USB, for a port's HAL: the same on both boards. */
void vgc_usb_init(void);
void vgc_usb_task(void);
size_t vgc_usb_read(uint8_t *buf, size_t cap);
/* Queue a whole frame, running the USB stack while the queue is full for at most
 * `spin` tries; drops the rest if no host takes it (unplugged: nothing to wait for). */
void vgc_usb_write(const uint8_t *data, size_t n, uint32_t spin);

#endif /* VGC_USB_CDC_H */
