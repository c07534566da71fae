/* USB descriptors of the boards' serial port: one CDC ACM function (a virtual COM port:
 * /dev/ttyACM0 on Linux, COMn on Windows, no driver needed), full speed, for TinyUSB's
 * descriptor callbacks. The host opens it as any serial port (the baud rate is ignored
 * by USB CDC; the protocol does not depend on it).
 *
 * VID:PID 1209:0001 is pid.codes' test PID, for development only: a board that leaves
 * the lab needs its own (pid.codes hands out free PIDs to open-source hardware). */
#include <stddef.h>
#include <stdint.h>

#ifndef VGC_USB_VID
#define VGC_USB_VID 0x1209u
#endif
#ifndef VGC_USB_PID
#define VGC_USB_PID 0x0001u
#endif
#define BULK_SIZE 64u /* full speed */
#define LO(x) (uint8_t)((x) & 0xFFu)
#define HI(x) (uint8_t)(((x) >> 8) & 0xFFu)

const uint8_t *tud_descriptor_device_cb(void);
const uint8_t *tud_descriptor_configuration_cb(uint8_t index);
const uint16_t *tud_descriptor_string_cb(uint8_t index, uint16_t langid);

static const uint8_t device[18] = {
    18, 0x01, LO(0x0200u), HI(0x0200u), /* USB 2.0 */
    0xEF, 0x02, 0x01,                   /* miscellaneous class, with an IAD */
    64,                                 /* endpoint 0 packet size */
    LO(VGC_USB_VID), HI(VGC_USB_VID), LO(VGC_USB_PID), HI(VGC_USB_PID),
    LO(0x0100u), HI(0x0100u),           /* device release 1.0 */
    1, 2, 3,                            /* manufacturer, product, serial number strings */
    1,                                  /* configurations */
};

#define CONFIG_SIZE 75u
static const uint8_t configuration[CONFIG_SIZE] = {
    /* configuration: 2 interfaces, bus powered, 100 mA */
    9, 0x02, LO(CONFIG_SIZE), HI(CONFIG_SIZE), 2, 1, 0, 0x80, 50,
    /* interface association: interfaces 0 and 1 are one CDC ACM function */
    8, 0x0B, 0, 2, 0x02, 0x02, 0x00, 0,
    /* interface 0: CDC communication, ACM, one notification endpoint */
    9, 0x04, 0, 0, 1, 0x02, 0x02, 0x00, 0,
    5, 0x24, 0x00, LO(0x0120u), HI(0x0120u), /* CDC header, CDC 1.20 */
    5, 0x24, 0x01, 0x00, 1,                  /* call management: data on interface 1 */
    4, 0x24, 0x02, 0x02,                     /* ACM: line coding and serial state */
    5, 0x24, 0x06, 0, 1,                     /* union: control 0, data 1 */
    7, 0x05, 0x81, 0x03, 8, 0, 16,           /* EP1 IN, interrupt, 8 bytes, 16 ms */
    /* interface 1: CDC data, bulk OUT and IN */
    9, 0x04, 1, 0, 2, 0x0A, 0x00, 0x00, 0,
    7, 0x05, 0x02, 0x02, LO(BULK_SIZE), HI(BULK_SIZE), 0, /* EP2 OUT */
    7, 0x05, 0x82, 0x02, LO(BULK_SIZE), HI(BULK_SIZE), 0, /* EP2 IN */
};

static const char *const strings[] = {NULL, "vgc-lab", "vgc-board (vgc-lab serial protocol 1)",
                                      "0001"};

const uint8_t *tud_descriptor_device_cb(void) {
    return device;
}

const uint8_t *tud_descriptor_configuration_cb(uint8_t index) {
    (void)index;
    return configuration;
}

/* UTF-16LE string descriptors, built on request into one buffer (TinyUSB sends it
 * before asking for another). */
const uint16_t *tud_descriptor_string_cb(uint8_t index, uint16_t langid) {
    static uint16_t out[48];
    (void)langid;
    size_t n = 0;
    if (index == 0u) {
        out[1] = 0x0409u; /* English (United States) */
        n = 1;
    } else if (index < sizeof strings / sizeof strings[0]) {
        for (const char *s = strings[index]; *s != '\0' && n < 47u; s++) {
            out[1u + n++] = (uint16_t)(uint8_t)*s;
        }
    } else {
        return NULL;
    }
    out[0] = (uint16_t)((0x03u << 8) | (2u * n + 2u)); /* string descriptor, its length */
    return out;
}
