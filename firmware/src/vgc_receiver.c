/* The streaming receiver (docs/serial-protocol.md, "Receiving"): byte by byte, the same
 * frames and the same counters as vgc_core.serial_protocol.FrameDecoder fed the same
 * stream in chunks of any size. It holds at most one encoded frame (135 bytes): a frame
 * that grows longer is dropped as it arrives, up to and including the next 0x00. */
#include "vgc_mem.h"
#include "vgc_protocol.h"

void vgc_receiver_init(vgc_receiver_t *r) {
    memset(r, 0, sizeof *r);
}

void vgc_receiver_reset(vgc_receiver_t *r) {
    r->bytes_discarded += r->len;
    r->len = 0;
    r->overlong = 0;
}

int vgc_receiver_push(vgc_receiver_t *r, uint8_t byte, vgc_message_t *m) {
    r->bytes_received++;
    if (byte != 0u) {
        if (r->overlong) {
            r->bytes_discarded++;
        } else if (r->len >= VGC_MAX_ENCODED_FRAME) {
            r->bytes_discarded += (uint32_t)r->len + 1u; /* what was held and this byte */
            r->len = 0;
            r->overlong = 1;
        } else {
            r->buf[r->len++] = byte;
        }
        return VGC_RX_PENDING;
    }
    if (r->overlong) {
        r->overlong = 0;
        r->framing_errors++;
        r->bytes_discarded++; /* the delimiter */
        return VGC_ERR_OVERLONG;
    }
    if (r->len == 0u) {
        return VGC_RX_IDLE;
    }
    const size_t n = r->len;
    r->len = 0;
    /* In place: COBS decoding never writes ahead of what it reads. */
    const int32_t size = vgc_cobs_decode(r->buf, n, r->buf, sizeof r->buf);
    const int rc = size < 0 ? (int)size : vgc_decode_raw(r->buf, (size_t)size, m);
    if (rc == VGC_OK) {
        r->frames_ok++;
        return VGC_OK;
    }
    if (rc == VGC_ERR_CRC) {
        r->crc_errors++;
    } else {
        r->framing_errors++;
    }
    r->bytes_discarded += (uint32_t)n + 1u;
    return rc;
}

size_t vgc_receiver_size(void) {
    return sizeof(vgc_receiver_t);
}
