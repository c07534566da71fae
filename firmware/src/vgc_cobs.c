/* COBS (Cheshire and Baker 1999), as docs/serial-protocol.md "On the wire" and
 * vgc_core.serial_protocol.cobs_encode / cobs_decode define it. */
#include "vgc_mem.h"
#include "vgc_protocol.h"

#define COBS_BLOCK 254u /* non-zero bytes in a 0xFF block */

int32_t vgc_cobs_encode(const uint8_t *in, size_t n, uint8_t *out, size_t cap) {
    if (n > (size_t)INT32_MAX / 2u) {
        return VGC_ERR_SPACE;
    }
    size_t o = 0;
    size_t i = 0;
    for (;;) {
        size_t end = i; /* this segment is in[i .. end), up to the next zero or the end */
        while (end < n && in[end] != 0u) {
            end++;
        }
        const bool last = end == n;
        size_t start = i;
        while (end - start >= COBS_BLOCK) {
            if (cap - o < COBS_BLOCK + 1u) { /* o <= cap throughout */
                return VGC_ERR_SPACE;
            }
            out[o++] = 0xFFu;
            memcpy(out + o, in + start, COBS_BLOCK);
            o += COBS_BLOCK;
            start += COBS_BLOCK;
        }
        /* Canonical form: data ending exactly on a full 0xFF block ends there. */
        if (!(last && start > i && start == end)) {
            const size_t k = end - start;
            if (cap - o < k + 1u) {
                return VGC_ERR_SPACE;
            }
            out[o++] = (uint8_t)(k + 1u);
            if (k > 0u) {
                memcpy(out + o, in + start, k);
            }
            o += k;
        }
        if (last) {
            break;
        }
        i = end + 1u;
    }
    return (int32_t)o;
}

int32_t vgc_cobs_decode(const uint8_t *in, size_t n, uint8_t *out, size_t cap) {
    if (n == 0u) {
        return VGC_ERR_COBS; /* the encoding of no bytes is 0x01 */
    }
    if (n > (size_t)INT32_MAX) {
        return VGC_ERR_SPACE;
    }
    size_t i = 0;
    size_t o = 0;
    while (i < n) {
        const uint8_t code = in[i];
        if (code == 0u) {
            return VGC_ERR_COBS;
        }
        const size_t end = i + code;
        if (end > n) {
            return VGC_ERR_COBS; /* the block needs more bytes than remain */
        }
        if (cap - o < (size_t)code - 1u) {
            return VGC_ERR_SPACE;
        }
        /* Byte by byte and forwards: out may be in (o <= i always), so no memcpy. */
        for (size_t k = i + 1u; k < end; k++) {
            if (in[k] == 0u) {
                return VGC_ERR_COBS;
            }
            out[o++] = in[k];
        }
        i = end;
        if (code != 0xFFu && i < n) {
            if (o >= cap) {
                return VGC_ERR_SPACE;
            }
            out[o++] = 0u;
        }
    }
    return (int32_t)o;
}
