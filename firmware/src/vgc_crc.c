/* CRC-16/CCITT-FALSE (docs/serial-protocol.md, "CRC"): poly 0x1021, init 0xFFFF, no
 * reflection, no final xor. Table-driven by nibbles (32 bytes of table), which is as
 * fast as a bitwise loop is slow on a Cortex-M0+ and small enough for any board. */
#include "vgc_protocol.h"

static const uint16_t crc_nibble[16] = {
    0x0000, 0x1021, 0x2042, 0x3063, 0x4084, 0x50A5, 0x60C6, 0x70E7,
    0x8108, 0x9129, 0xA14A, 0xB16B, 0xC18C, 0xD1AD, 0xE1CE, 0xF1EF,
};

uint16_t vgc_crc16_update(uint16_t crc, const uint8_t *data, size_t n) {
    for (size_t i = 0; i < n; i++) {
        crc = (uint16_t)((crc << 4) ^ crc_nibble[((crc >> 12) ^ (data[i] >> 4)) & 0x0Fu]);
        crc = (uint16_t)((crc << 4) ^ crc_nibble[((crc >> 12) ^ (data[i] & 0x0Fu)) & 0x0Fu]);
    }
    return crc;
}

uint16_t vgc_crc16(const uint8_t *data, size_t n) {
    return vgc_crc16_update(0xFFFFu, data, n);
}
