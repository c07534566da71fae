/* Frames and messages (docs/serial-protocol.md, "Framing" and "Messages"): the raw
 * frame version | type | seq | payload | crc, little-endian, COBS-encoded and ended by
 * 0x00. Encoding checks every field the way vgc_core.serial_protocol.encode_frame does
 * (what C types cannot hold wrong, such as a u16 above 65535, needs no check); decoding
 * rejects exactly what its decoder rejects, so both accept the same frames. */
#include "vgc_mem.h"
#include "vgc_protocol.h"

#define HELLO_SIZE 3
#define SIX_F32_SIZE 24
#define HELLO_ACK_SIZE 54
#define TELEMETRY_SIZE 48
#define FAULT_MIN_SIZE 2
#define ACK_SIZE 3

_Static_assert(sizeof(float) == 4, "the wire's f32 is a 4-byte float");
_Static_assert(sizeof(uint32_t) == 4, "uint32_t has 4 bytes");

/* -- f32 and text fields ------------------------------------------------------------ */

static uint32_t f32_bits(float x) {
    uint32_t bits;
    memcpy(&bits, &x, sizeof bits);
    return bits;
}

static float f32_from_bits(uint32_t bits) {
    float x;
    memcpy(&x, &bits, sizeof x);
    return x;
}

bool vgc_f32_finite(float x) {
    return vgc_f32_bits_finite(f32_bits(x));
}

static uint8_t *put_f32s(uint8_t *p, const float *x, size_t n, bool *ok) {
    for (size_t i = 0; i < n; i++) {
        const uint32_t bits = f32_bits(x[i]);
        *ok = *ok && vgc_f32_bits_finite(bits);
        vgc_put_u32(p, bits);
        p += 4;
    }
    return p;
}

static bool get_f32s(const uint8_t *p, float *x, size_t n) {
    bool ok = true;
    for (size_t i = 0; i < n; i++) {
        const uint32_t bits = vgc_get_u32(p + 4u * i);
        ok = ok && vgc_f32_bits_finite(bits);
        x[i] = f32_from_bits(bits);
    }
    return ok;
}

/* ASCII text without NUL: every byte 1 .. 127. */
static bool ascii_text(const char *text, size_t n) {
    for (size_t i = 0; i < n; i++) {
        const uint8_t c = (uint8_t)text[i];
        if (c == 0u || c > 0x7Fu) {
            return false;
        }
    }
    return true;
}

/* -- payloads ----------------------------------------------------------------------- */

int32_t vgc_payload_size(uint8_t type) {
    switch (type) {
    case VGC_TYPE_HELLO:
        return HELLO_SIZE;
    case VGC_TYPE_SET_VOLTAGES:
    case VGC_TYPE_SET_ROD_SETPOINTS:
        return SIX_F32_SIZE;
    case VGC_TYPE_HEARTBEAT:
    case VGC_TYPE_CLEAR_FAULT:
    case VGC_TYPE_HOME:
        return 0;
    case VGC_TYPE_HELLO_ACK:
        return HELLO_ACK_SIZE;
    case VGC_TYPE_TELEMETRY:
        return TELEMETRY_SIZE;
    case VGC_TYPE_FAULT:
        return FAULT_MIN_SIZE;
    case VGC_TYPE_ACK:
        return ACK_SIZE;
    default:
        return VGC_ERR_TYPE;
    }
}

static int32_t encode_hello_ack(const vgc_hello_ack_t *a, uint8_t *p) {
    bool ok = a->counts_per_m > 0u && a->watchdog_ms > 0u;
    p[0] = a->protocol_version;
    p[1] = a->motors;
    vgc_put_u16(p + 2, a->capabilities);
    vgc_put_u32(p + 4, a->counts_per_m);
    put_f32s(p + 8, a->rod_zero_m, VGC_MOTORS, &ok);
    vgc_put_u16(p + 32, a->watchdog_ms);
    put_f32s(p + 34, &a->voltage_limit_v, 1, &ok);
    /* The name up to its first NUL (or all 16 bytes), then NUL padding. */
    size_t n = 0;
    while (n < VGC_FIRMWARE_SIZE && a->firmware[n] != '\0') {
        n++;
    }
    ok = ok && ascii_text(a->firmware, n);
    memset(p + 38, 0, VGC_FIRMWARE_SIZE);
    memcpy(p + 38, a->firmware, n);
    return ok ? HELLO_ACK_SIZE : VGC_ERR_FIELD;
}

static int32_t encode_telemetry(const vgc_telemetry_t *t, uint8_t *p) {
    bool ok = true;
    vgc_put_u32(p, t->board_time_us);
    vgc_put_u16(p + 4, t->ack_seq);
    for (size_t j = 0; j < VGC_MOTORS; j++) {
        vgc_put_u32(p + 6 + 4 * j, (uint32_t)t->counts[j]); /* two's complement, mod 2^32 */
    }
    put_f32s(p + 30, t->tip_m, 3, &ok);
    vgc_put_u32(p + 42, t->tip_time_us);
    vgc_put_u16(p + 46, t->status);
    return ok ? TELEMETRY_SIZE : VGC_ERR_FIELD;
}

/* The payload of m into p (room for VGC_MAX_PAYLOAD bytes): its length or an error. */
static int32_t encode_payload(const vgc_message_t *m, uint8_t *p) {
    bool ok = true;
    switch (m->type) {
    case VGC_TYPE_HELLO:
        p[0] = m->u.hello.protocol_version;
        vgc_put_u16(p + 1, m->u.hello.watchdog_ms);
        return m->u.hello.watchdog_ms > 0u ? HELLO_SIZE : VGC_ERR_FIELD;
    case VGC_TYPE_SET_VOLTAGES:
        put_f32s(p, m->u.set_voltages.volts, VGC_MOTORS, &ok);
        return ok ? SIX_F32_SIZE : VGC_ERR_FIELD;
    case VGC_TYPE_SET_ROD_SETPOINTS:
        put_f32s(p, m->u.set_rod_setpoints.lengths_m, VGC_MOTORS, &ok);
        return ok ? SIX_F32_SIZE : VGC_ERR_FIELD;
    case VGC_TYPE_HEARTBEAT:
    case VGC_TYPE_CLEAR_FAULT:
    case VGC_TYPE_HOME:
        return 0;
    case VGC_TYPE_HELLO_ACK:
        return encode_hello_ack(&m->u.hello_ack, p);
    case VGC_TYPE_TELEMETRY:
        return encode_telemetry(&m->u.telemetry, p);
    case VGC_TYPE_FAULT: {
        const vgc_fault_t *f = &m->u.fault;
        if (f->text_len > VGC_MAX_FAULT_TEXT || !ascii_text(f->text, f->text_len)) {
            return VGC_ERR_FIELD;
        }
        vgc_put_u16(p, f->code);
        memcpy(p + 2, f->text, f->text_len);
        return FAULT_MIN_SIZE + (int32_t)f->text_len;
    }
    case VGC_TYPE_ACK:
        vgc_put_u16(p, m->u.ack.acked_seq);
        p[2] = m->u.ack.acked_type;
        return ACK_SIZE;
    default:
        return VGC_ERR_TYPE;
    }
}

static int decode_hello_ack(const uint8_t *p, vgc_hello_ack_t *a) {
    a->protocol_version = p[0];
    a->motors = p[1];
    a->capabilities = vgc_get_u16(p + 2);
    a->counts_per_m = vgc_get_u32(p + 4);
    bool ok = get_f32s(p + 8, a->rod_zero_m, VGC_MOTORS);
    a->watchdog_ms = vgc_get_u16(p + 32);
    ok = get_f32s(p + 34, &a->voltage_limit_v, 1) && ok;
    memcpy(a->firmware, p + 38, VGC_FIRMWARE_SIZE);
    return ok && a->watchdog_ms > 0u && a->counts_per_m > 0u ? VGC_OK : VGC_ERR_FIELD;
}

static int decode_telemetry(const uint8_t *p, vgc_telemetry_t *t) {
    t->board_time_us = vgc_get_u32(p);
    t->ack_seq = vgc_get_u16(p + 4);
    for (size_t j = 0; j < VGC_MOTORS; j++) {
        const uint32_t u = vgc_get_u32(p + 6 + 4 * j);
        /* two's complement without implementation-defined conversion */
        t->counts[j] = u <= 0x7FFFFFFFu ? (int32_t)u : -(int32_t)(~u) - 1;
    }
    const bool ok = get_f32s(p + 30, t->tip_m, 3);
    t->tip_time_us = vgc_get_u32(p + 42);
    t->status = vgc_get_u16(p + 46);
    return ok ? VGC_OK : VGC_ERR_FIELD;
}

static int decode_payload(const uint8_t *p, size_t n, vgc_message_t *m) {
    const int32_t size = vgc_payload_size(m->type);
    if (size < 0) {
        return VGC_ERR_TYPE;
    }
    if (m->type == VGC_TYPE_FAULT ? n < FAULT_MIN_SIZE || n > FAULT_MIN_SIZE + VGC_MAX_FAULT_TEXT
                                  : n != (size_t)size) {
        return VGC_ERR_PAYLOAD;
    }
    switch (m->type) {
    case VGC_TYPE_HELLO:
        m->u.hello.protocol_version = p[0];
        m->u.hello.watchdog_ms = vgc_get_u16(p + 1);
        return m->u.hello.watchdog_ms > 0u ? VGC_OK : VGC_ERR_FIELD;
    case VGC_TYPE_SET_VOLTAGES:
        return get_f32s(p, m->u.set_voltages.volts, VGC_MOTORS) ? VGC_OK : VGC_ERR_FIELD;
    case VGC_TYPE_SET_ROD_SETPOINTS:
        return get_f32s(p, m->u.set_rod_setpoints.lengths_m, VGC_MOTORS) ? VGC_OK
                                                                           : VGC_ERR_FIELD;
    case VGC_TYPE_HELLO_ACK:
        return decode_hello_ack(p, &m->u.hello_ack);
    case VGC_TYPE_TELEMETRY:
        return decode_telemetry(p, &m->u.telemetry);
    case VGC_TYPE_FAULT:
        m->u.fault.code = vgc_get_u16(p);
        m->u.fault.text_len = (uint8_t)(n - FAULT_MIN_SIZE);
        memcpy(m->u.fault.text, p + FAULT_MIN_SIZE, n - FAULT_MIN_SIZE);
        return VGC_OK;
    case VGC_TYPE_ACK:
        m->u.ack.acked_seq = vgc_get_u16(p);
        m->u.ack.acked_type = p[2];
        return VGC_OK;
    default: /* Heartbeat, ClearFault, Home: no fields */
        return VGC_OK;
    }
}

/* -- frames ------------------------------------------------------------------------- */

int32_t vgc_encode_frame(const vgc_message_t *m, uint8_t *out, size_t cap) {
    uint8_t raw[VGC_MAX_FRAME];
    const int32_t size = encode_payload(m, raw + VGC_HEADER_SIZE);
    if (size < 0) {
        return size;
    }
    raw[0] = VGC_PROTOCOL_VERSION;
    raw[1] = m->type;
    vgc_put_u16(raw + 2, m->seq);
    const size_t body = VGC_HEADER_SIZE + (size_t)size;
    vgc_put_u16(raw + body, vgc_crc16(raw, body));
    const int32_t n = vgc_cobs_encode(raw, body + VGC_CRC_SIZE, out, cap);
    if (n < 0 || (size_t)n >= cap) {
        return VGC_ERR_SPACE;
    }
    out[n] = 0u;
    return n + 1;
}

int vgc_decode_raw(const uint8_t *raw, size_t n, vgc_message_t *m) {
    if (n < VGC_MIN_FRAME || n > VGC_MAX_FRAME) {
        return VGC_ERR_LENGTH;
    }
    const size_t body = n - VGC_CRC_SIZE;
    if (vgc_crc16(raw, body) != vgc_get_u16(raw + body)) {
        return VGC_ERR_CRC;
    }
    if (raw[0] != VGC_PROTOCOL_VERSION) {
        return VGC_ERR_VERSION;
    }
    memset(m, 0, sizeof *m);
    m->type = raw[1];
    m->seq = vgc_get_u16(raw + 2);
    return decode_payload(raw + VGC_HEADER_SIZE, body - VGC_HEADER_SIZE, m);
}

int vgc_decode_frame(const uint8_t *frame, size_t n, vgc_message_t *m) {
    uint8_t raw[VGC_MAX_FRAME];
    if (n > 0u && frame[n - 1u] == 0u) {
        n--;
    }
    const int32_t size = vgc_cobs_decode(frame, n, raw, sizeof raw);
    if (size == VGC_ERR_SPACE) {
        return VGC_ERR_LENGTH; /* decodes to more than 134 bytes */
    }
    if (size < 0) {
        return (int)size;
    }
    return vgc_decode_raw(raw, (size_t)size, m);
}

size_t vgc_message_size(void) {
    return sizeof(vgc_message_t);
}
