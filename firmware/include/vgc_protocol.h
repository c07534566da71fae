/*
 * The vgc-lab serial protocol, version 1: the C reference of docs/serial-protocol.md.
 *
 * Bytes in, bytes out: CRC-16/CCITT-FALSE, COBS framing, the encoding and decoding of
 * every message kind, and a streaming receiver that resynchronises after noise exactly
 * as vgc_core/serial_protocol.py's FrameDecoder does (same frames, same counters).
 * Portable C11: no dynamic allocation, no library call but memset/memcpy, no floating
 * point arithmetic (floats are only copied bit for bit), any byte order.
 */
#ifndef VGC_PROTOCOL_H
#define VGC_PROTOCOL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* -- sizes ------------------------------------------------------------------------- */

#define VGC_PROTOCOL_VERSION 1
#define VGC_MAX_PAYLOAD 128
#define VGC_HEADER_SIZE 4
#define VGC_CRC_SIZE 2
#define VGC_MIN_FRAME (VGC_HEADER_SIZE + VGC_CRC_SIZE)                 /* 6 */
#define VGC_MAX_FRAME (VGC_HEADER_SIZE + VGC_MAX_PAYLOAD + VGC_CRC_SIZE) /* 134 */
/* Longest COBS encoding of a raw frame, delimiter excluded (135 bytes). */
#define VGC_MAX_ENCODED_FRAME (VGC_MAX_FRAME + VGC_MAX_FRAME / 254 + 1)
/* Longest frame on the wire: the encoding and its 0x00 delimiter (136 bytes). */
#define VGC_MAX_WIRE_FRAME (VGC_MAX_ENCODED_FRAME + 1)
#define VGC_MOTORS 6
#define VGC_FIRMWARE_SIZE 16
#define VGC_MAX_FAULT_TEXT 64
#define VGC_DEFAULT_WATCHDOG_MS 50

/* -- message types ------------------------------------------------------------------ */

enum vgc_type {
    VGC_TYPE_HELLO = 0x01,
    VGC_TYPE_SET_VOLTAGES = 0x02,
    VGC_TYPE_SET_ROD_SETPOINTS = 0x03,
    VGC_TYPE_HEARTBEAT = 0x04,
    VGC_TYPE_CLEAR_FAULT = 0x05,
    VGC_TYPE_HOME = 0x06,
    VGC_TYPE_HELLO_ACK = 0x81,
    VGC_TYPE_TELEMETRY = 0x82,
    VGC_TYPE_FAULT = 0x83,
    VGC_TYPE_ACK = 0x84
};

/* -- bit fields --------------------------------------------------------------------- */

#define VGC_CAP_VOLTAGE (1u << 0)
#define VGC_CAP_SETPOINT (1u << 1)
#define VGC_CAP_TRACKER (1u << 2)
#define VGC_CAP_HOMING (1u << 3)

#define VGC_ST_HOMED (1u << 0)
#define VGC_ST_TRACKER_VALID (1u << 1)
#define VGC_ST_FAULT (1u << 2)
#define VGC_ST_WATCHDOG (1u << 3)
#define VGC_ST_OUTPUTS_ON (1u << 4)

enum vgc_fault_code {
    VGC_FAULT_WATCHDOG = 1,
    VGC_FAULT_OVER_TRAVEL = 2,
    VGC_FAULT_DRIVE = 3,
    VGC_FAULT_BAD_FRAMES = 4,
    VGC_FAULT_NOT_HOMED = 5,
    VGC_FAULT_TRACKER_LOST = 6,
    VGC_FAULT_OTHER = 255
};

/* -- results ------------------------------------------------------------------------ */

/* What a function returns: a size (>= 0) or VGC_OK, else one of these (< 0). Every
 * error but VGC_ERR_CRC and VGC_ERR_SPACE is what the Python decoder counts as a
 * framing error; VGC_ERR_CRC is its CRC error. */
enum vgc_result {
    VGC_OK = 0,
    VGC_ERR_COBS = -1,     /* malformed COBS: a 0x00 byte, a block past the end, empty */
    VGC_ERR_LENGTH = -2,   /* raw frame shorter than 6 or longer than 134 bytes */
    VGC_ERR_CRC = -3,      /* the CRC does not match the contents */
    VGC_ERR_VERSION = -4,  /* frame version is not 1 */
    VGC_ERR_TYPE = -5,     /* unknown message type */
    VGC_ERR_PAYLOAD = -6,  /* payload length wrong for the type */
    VGC_ERR_FIELD = -7,    /* a field holds a value the message does not allow */
    VGC_ERR_OVERLONG = -8, /* receiver: more than 135 bytes before a 0x00 */
    VGC_ERR_SPACE = -9     /* an output buffer is too small */
};

/* Streaming receiver results besides VGC_OK (a frame) and the errors (an invalid frame). */
#define VGC_RX_PENDING 1 /* the byte belongs to a frame not finished yet */
#define VGC_RX_IDLE 2    /* an empty frame (0x00 after 0x00): idle fill, not an error */

/* -- messages ------------------------------------------------------------------------ */
/* Fields exactly as on the wire (SI units: V, m, us, ms). Floats are IEEE 754 binary32. */

typedef struct {
    uint8_t protocol_version;
    uint16_t watchdog_ms; /* 1 .. 65535 */
} vgc_hello_t;

typedef struct {
    float volts[VGC_MOTORS];
} vgc_set_voltages_t;

typedef struct {
    float lengths_m[VGC_MOTORS];
} vgc_set_rod_setpoints_t;

typedef struct {
    uint8_t protocol_version;
    uint8_t motors;
    uint16_t capabilities;
    uint32_t counts_per_m; /* > 0 */
    float rod_zero_m[VGC_MOTORS];
    uint16_t watchdog_ms; /* >= 1 */
    float voltage_limit_v;
    /* ASCII, NUL-padded on the wire; encoding stops at the first NUL and pads with NULs.
     * Decoding copies the 16 bytes as received (no terminator if all 16 are used). */
    char firmware[VGC_FIRMWARE_SIZE];
} vgc_hello_ack_t;

typedef struct {
    uint32_t board_time_us;
    uint16_t ack_seq;
    int32_t counts[VGC_MOTORS];
    float tip_m[3];
    uint32_t tip_time_us;
    uint16_t status;
} vgc_telemetry_t;

typedef struct {
    uint16_t code;
    uint8_t text_len; /* 0 .. 64 bytes of text, no terminator */
    char text[VGC_MAX_FAULT_TEXT];
} vgc_fault_t;

typedef struct {
    uint16_t acked_seq;
    uint8_t acked_type;
} vgc_ack_t;

/* One frame's message: its type, the sender's sequence number and the payload fields.
 * Heartbeat, ClearFault and Home have no fields. */
typedef struct {
    uint8_t type;
    uint16_t seq;
    union {
        vgc_hello_t hello;
        vgc_set_voltages_t set_voltages;
        vgc_set_rod_setpoints_t set_rod_setpoints;
        vgc_hello_ack_t hello_ack;
        vgc_telemetry_t telemetry;
        vgc_fault_t fault;
        vgc_ack_t ack;
    } u;
} vgc_message_t;

/* -- CRC and COBS ----------------------------------------------------------------------- */

/* CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, xorout 0 ("123456789" ->
 * 0x29B1). vgc_crc16_update continues a CRC over more bytes (start from 0xFFFF). */
uint16_t vgc_crc16(const uint8_t *data, size_t n);
uint16_t vgc_crc16_update(uint16_t crc, const uint8_t *data, size_t n);

/* COBS-encode n bytes into out (capacity cap): the encoded length, or VGC_ERR_SPACE.
 * Canonical form, as the Python encoder: data ending on a full 0xFF block gets no
 * trailing empty block. At most n + n / 254 + 1 bytes are written. */
int32_t vgc_cobs_encode(const uint8_t *in, size_t n, uint8_t *out, size_t cap);

/* Decode n COBS bytes (no delimiter) into out: the decoded length, VGC_ERR_COBS for
 * anything no encoder produces (empty input, a 0x00 byte, a block running past the end)
 * or VGC_ERR_SPACE. At most n - 1 bytes are written; out may equal in (in place). */
int32_t vgc_cobs_decode(const uint8_t *in, size_t n, uint8_t *out, size_t cap);

/* -- frames ------------------------------------------------------------------------- */

/* Payload length of a message type (Fault: its shortest, 2), or VGC_ERR_TYPE. */
int32_t vgc_payload_size(uint8_t type);

/* Encode m (its type, seq and fields) as one frame on the wire: COBS(raw) + 0x00. The
 * number of bytes written (at most VGC_MAX_WIRE_FRAME), or VGC_ERR_TYPE, VGC_ERR_FIELD
 * (a non-finite float, watchdog_ms or counts_per_m 0, a non-ASCII or NUL text byte, a
 * text over 64 bytes) or VGC_ERR_SPACE. */
int32_t vgc_encode_frame(const vgc_message_t *m, uint8_t *out, size_t cap);

/* Decode one raw frame (after COBS): VGC_OK and *m, or the error. The CRC is checked
 * right after the length, before any other field is trusted. */
int vgc_decode_raw(const uint8_t *raw, size_t n, vgc_message_t *m);

/* Decode one encoded frame, with or without its trailing 0x00. */
int vgc_decode_frame(const uint8_t *frame, size_t n, vgc_message_t *m);

/* -- the streaming receiver ------------------------------------------------------------ */

/* Holds at most one encoded frame (135 bytes); counters as vgc_core's FrameDecoder:
 * every non-empty frame counts once as frames_ok, crc_errors or framing_errors;
 * bytes_discarded counts the bytes of rejected frames, delimiter included. */
typedef struct {
    uint8_t buf[VGC_MAX_ENCODED_FRAME];
    uint16_t len;
    uint8_t overlong; /* the frame being received is already too long: dropping it */
    uint32_t frames_ok;
    uint32_t crc_errors;
    uint32_t framing_errors;
    uint32_t bytes_discarded;
    uint32_t bytes_received;
} vgc_receiver_t;

void vgc_receiver_init(vgc_receiver_t *r);

/* Forget any partial frame (after reopening a port); the counters are kept. */
void vgc_receiver_reset(vgc_receiver_t *r);

/* Take one byte: VGC_RX_PENDING (nothing completed), VGC_RX_IDLE (an empty frame),
 * VGC_OK (a valid frame completed: *m holds it) or the error of an invalid frame that
 * this 0x00 completed (VGC_ERR_OVERLONG for one longer than 135 bytes). Never fails on
 * any input. */
int vgc_receiver_push(vgc_receiver_t *r, uint8_t byte, vgc_message_t *m);

/* -- little-endian field access (for ports and tests) ---------------------------------- */

static inline uint16_t vgc_get_u16(const uint8_t *p) {
    return (uint16_t)(p[0] | (uint16_t)(p[1] << 8));
}

static inline uint32_t vgc_get_u32(const uint8_t *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

static inline void vgc_put_u16(uint8_t *p, uint16_t v) {
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}

static inline void vgc_put_u32(uint8_t *p, uint32_t v) {
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8) & 0xFFu);
    p[2] = (uint8_t)((v >> 16) & 0xFFu);
    p[3] = (uint8_t)(v >> 24);
}

/* True when an f32's bits are a finite number (not NaN, not +-inf). */
static inline bool vgc_f32_bits_finite(uint32_t bits) {
    return (bits & 0x7F800000u) != 0x7F800000u;
}

bool vgc_f32_finite(float x);

/* sizeof(vgc_message_t) and sizeof(vgc_receiver_t), for bindings (ctypes) to check
 * their layouts against. */
size_t vgc_message_size(void);
size_t vgc_receiver_size(void);

#ifdef __cplusplus
}
#endif

#endif /* VGC_PROTOCOL_H */
