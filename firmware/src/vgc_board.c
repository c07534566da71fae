/* The board's state machine: docs/serial-protocol.md "Messages", "Requests and answers",
 * "Watchdog" and "Faults", as the virtual rig (vgc_core/backends/rig.py) implements them.
 * Where the document leaves a choice to the board, the choice is said here and in
 * firmware/README.md. */
#include "vgc_board.h"

#include "vgc_mem.h"

#define US_PER_MS 1000u
#define US_PER_S 1000000u
#define F32_INT32_LIMIT 2147483520.0f /* largest float below 2^31 */

/* -- small helpers (no library: no printf, no libm) ---------------------------------- */

typedef struct {
    char buf[VGC_MAX_FAULT_TEXT];
    uint8_t len;
} text_t;

static void text_add(text_t *t, const char *s) {
    while (*s != '\0' && t->len < VGC_MAX_FAULT_TEXT) {
        t->buf[t->len++] = *s++;
    }
}

static void text_u32(text_t *t, uint32_t v) {
    char digits[10];
    unsigned k = 0;
    do {
        digits[k++] = (char)('0' + (char)(v % 10u));
        v /= 10u;
    } while (v != 0u);
    while (k > 0u && t->len < VGC_MAX_FAULT_TEXT) {
        t->buf[t->len++] = digits[--k];
    }
}

static void text_i32(text_t *t, int32_t v) {
    if (v < 0) {
        text_add(t, "-");
        text_u32(t, 0u - (uint32_t)v);
    } else {
        text_u32(t, (uint32_t)v);
    }
}

static int32_t to_i32(uint32_t u) { /* two's complement, defined for every u */
    return u <= 0x7FFFFFFFu ? (int32_t)u : -(int32_t)(~u) - 1;
}

static float clampf(float x, float limit) {
    return x > limit ? limit : (x < -limit ? -limit : x);
}

static uint32_t now_us(const vgc_board_t *b) {
    return b->hal->micros(b->hal->ctx);
}

static uint8_t motor_mask(const vgc_board_t *b) {
    return (uint8_t)((1u << b->cfg.motors) - 1u);
}

/* -- configuration ---------------------------------------------------------------- */

void vgc_board_default_config(vgc_board_config_t *cfg) {
    memset(cfg, 0, sizeof *cfg);
    memcpy(cfg->firmware, VGC_BOARD_FIRMWARE_DEFAULT, sizeof VGC_BOARD_FIRMWARE_DEFAULT);
    cfg->motors = VGC_MOTORS;
    cfg->counts_per_m = 1000000u;
    cfg->supply_v = 24.0f;
    cfg->voltage_limit_v = 24.0f;
    cfg->watchdog_ms = VGC_DEFAULT_WATCHDOG_MS;
    cfg->watchdog_min_ms = 1u;
    cfg->watchdog_max_ms = 65535u;
    cfg->homing = true;
    cfg->bad_frames = 10u;
    cfg->setpoint_period_us = 1000u;
}

static bool positive(float x) {
    return vgc_f32_finite(x) && x > 0.0f;
}

static bool config_ok(const vgc_board_config_t *c) {
    bool ok = c->motors >= 1u && c->motors <= VGC_MOTORS && c->counts_per_m > 0u &&
              positive(c->supply_v) && positive(c->voltage_limit_v) && c->watchdog_ms > 0u &&
              c->watchdog_min_ms > 0u && c->watchdog_max_ms >= c->watchdog_min_ms &&
              c->travel_counts >= 0 && vgc_f32_finite(c->setpoint_kp_v_per_m) &&
              vgc_f32_finite(c->setpoint_kd_v_s_per_m) && c->setpoint_kp_v_per_m >= 0.0f &&
              c->setpoint_kd_v_s_per_m >= 0.0f &&
              (c->setpoint_kp_v_per_m == 0.0f || c->setpoint_period_us > 0u);
    for (unsigned j = 0; j < VGC_MOTORS; j++) {
        ok = ok && vgc_f32_finite(c->rod_zero_m[j]);
    }
    return ok;
}

/* -- outputs ---------------------------------------------------------------------- */

void vgc_board_outputs_off(vgc_board_t *b) {
    const vgc_hal_t *h = b->hal;
    h->drivers_enable(h->ctx, false);
    for (unsigned j = 0; j < VGC_MOTORS; j++) {
        h->pwm_write(h->ctx, j, 0);
    }
}

/* Zero everything the motors get: the state and the hardware. */
static void outputs_zero(vgc_board_t *b) {
    b->outputs_on = false;
    memset(b->volts, 0, sizeof b->volts);
    vgc_board_outputs_off(b);
}

/* Write b->volts (already clamped) to the drivers and enable them. */
static void outputs_apply(vgc_board_t *b, uint32_t now) {
    const vgc_hal_t *h = b->hal;
    for (unsigned j = 0; j < VGC_MOTORS; j++) {
        int16_t duty = 0;
        if (j < b->cfg.motors) {
            float d = b->volts[j] / b->cfg.supply_v * (float)VGC_DUTY_MAX;
            d = clampf(d, (float)VGC_DUTY_MAX);
            duty = (int16_t)(d >= 0.0f ? d + 0.5f : d - 0.5f);
            if (b->cfg.motor_invert & (1u << j)) {
                duty = (int16_t)-duty;
            }
        }
        h->pwm_write(h->ctx, j, duty);
    }
    if (!b->outputs_on && b->tracker_bad) {
        b->tracker_bad_since_us = now; /* TRACKER_LOST counts time with outputs on */
    }
    h->drivers_enable(h->ctx, true);
    b->outputs_on = true;
}

/* -- measurements ------------------------------------------------------------------- */

int32_t vgc_board_counts(const vgc_board_t *b, unsigned j) {
    if (j >= b->cfg.motors) {
        return 0;
    }
    const uint32_t raw = (uint32_t)b->hal->encoder_read(b->hal->ctx, j);
    uint32_t rel = raw - b->home_raw[j];
    if (b->cfg.encoder_invert & (1u << j)) {
        rel = 0u - rel;
    }
    return to_i32(rel);
}

static void read_tracker(vgc_board_t *b, uint32_t now) {
    const vgc_hal_t *h = b->hal;
    if (h->tracker_read == NULL) {
        return;
    }
    float tip[3];
    uint32_t t = 0;
    const bool valid = h->tracker_read(h->ctx, tip, &t) && vgc_f32_finite(tip[0]) &&
                       vgc_f32_finite(tip[1]) && vgc_f32_finite(tip[2]);
    if (valid) {
        memcpy(b->tip_m, tip, sizeof b->tip_m);
        b->tip_time_us = t;
        b->tip_valid = true;
        b->tracker_bad = false;
    } else {
        b->tip_valid = false;
        if (!b->tracker_bad) {
            b->tracker_bad = true;
            b->tracker_bad_since_us = now;
        }
    }
}

uint16_t vgc_board_capabilities(const vgc_board_t *b) {
    uint16_t caps = VGC_CAP_VOLTAGE;
    caps |= b->cfg.setpoint_kp_v_per_m > 0.0f ? VGC_CAP_SETPOINT : 0u;
    caps |= b->hal->tracker_read != NULL ? VGC_CAP_TRACKER : 0u;
    caps |= b->cfg.homing ? VGC_CAP_HOMING : 0u;
    return caps;
}

uint16_t vgc_board_status(const vgc_board_t *b) {
    uint16_t st = 0;
    st |= b->homed ? VGC_ST_HOMED : 0u;
    st |= b->tip_valid ? VGC_ST_TRACKER_VALID : 0u;
    st |= b->fault != 0u ? VGC_ST_FAULT : 0u;
    st |= b->watchdog_tripped ? VGC_ST_WATCHDOG : 0u;
    st |= b->outputs_on ? VGC_ST_OUTPUTS_ON : 0u;
    return st;
}

/* -- frames out ------------------------------------------------------------------- */

static void send(vgc_board_t *b, vgc_message_t *m) {
    uint8_t wire[VGC_MAX_WIRE_FRAME];
    m->seq = b->tx_seq;
    const int32_t n = vgc_encode_frame(m, wire, sizeof wire);
    if (n <= 0) {
        return; /* unreachable for the board's own messages (every float is checked) */
    }
    b->tx_seq++;
    b->counters.frames_sent++;
    b->hal->serial_write(b->hal->ctx, wire, (size_t)n);
}

static void send_ack(vgc_board_t *b, const vgc_message_t *cmd) {
    vgc_message_t m;
    memset(&m, 0, sizeof m);
    m.type = VGC_TYPE_ACK;
    m.u.ack.acked_seq = cmd->seq;
    m.u.ack.acked_type = cmd->type;
    send(b, &m);
}

static void send_fault(vgc_board_t *b, uint16_t code, const text_t *why) {
    vgc_message_t m;
    memset(&m, 0, sizeof m);
    m.type = VGC_TYPE_FAULT;
    m.u.fault.code = code;
    m.u.fault.text_len = why->len;
    memcpy(m.u.fault.text, why->buf, why->len);
    send(b, &m);
}

static void send_telemetry(vgc_board_t *b) {
    vgc_message_t m;
    memset(&m, 0, sizeof m);
    m.type = VGC_TYPE_TELEMETRY;
    vgc_telemetry_t *t = &m.u.telemetry;
    t->board_time_us = now_us(b); /* the counts are latched right after */
    for (unsigned j = 0; j < VGC_MOTORS; j++) {
        t->counts[j] = vgc_board_counts(b, j);
    }
    read_tracker(b, t->board_time_us);
    memcpy(t->tip_m, b->tip_m, sizeof t->tip_m);
    t->tip_time_us = b->tip_time_us;
    t->ack_seq = b->ack_seq;
    t->status = vgc_board_status(b);
    send(b, &m);
}

static void send_hello_ack(vgc_board_t *b) {
    vgc_message_t m;
    memset(&m, 0, sizeof m);
    m.type = VGC_TYPE_HELLO_ACK;
    vgc_hello_ack_t *a = &m.u.hello_ack;
    a->protocol_version = VGC_PROTOCOL_VERSION;
    a->motors = b->cfg.motors;
    a->capabilities = vgc_board_capabilities(b);
    a->counts_per_m = b->cfg.counts_per_m;
    for (unsigned j = 0; j < b->cfg.motors; j++) {
        a->rod_zero_m[j] = b->cfg.rod_zero_m[j];
    }
    a->watchdog_ms = b->watchdog_ms;
    a->voltage_limit_v = b->cfg.voltage_limit_v;
    memcpy(a->firmware, b->cfg.firmware, VGC_FIRMWARE_SIZE);
    send(b, &m);
}

/* -- faults --------------------------------------------------------------------------- */

/* Latch a fault (only the first since the last ClearFault), zero the outputs and send
 * its Fault frame. */
static void latch(vgc_board_t *b, uint16_t code, const text_t *why) {
    if (b->fault != 0u) {
        return;
    }
    b->fault = code;
    b->watchdog_tripped = code == VGC_FAULT_WATCHDOG;
    b->counters.faults++;
    outputs_zero(b);
    send_fault(b, code, why);
}

static void latch_text(vgc_board_t *b, uint16_t code, const char *text) {
    text_t why = {{0}, 0};
    text_add(&why, text);
    latch(b, code, &why);
}

/* Causes that persist (a driver's fault line, a rod beyond its travel): checked
 * continually and right after ClearFault, which latches again while they last. */
static void check_causes(vgc_board_t *b) {
    text_t why = {{0}, 0};
    if (b->fault != 0u) {
        return;
    }
    const vgc_hal_t *h = b->hal;
    const uint8_t bad = h->drive_fault != NULL ? (uint8_t)(h->drive_fault(h->ctx) & motor_mask(b)) : 0u;
    for (unsigned j = 0; bad != 0u && j < b->cfg.motors; j++) {
        if (bad & (1u << j)) {
            text_add(&why, "motor driver ");
            text_u32(&why, j + 1u);
            text_add(&why, " reports a fault (current, temperature or supply)");
            latch(b, VGC_FAULT_DRIVE, &why);
            return;
        }
    }
    const int32_t travel = b->cfg.travel_counts;
    for (unsigned j = 0; travel > 0 && b->homed && j < b->cfg.motors; j++) {
        const int32_t c = vgc_board_counts(b, j);
        if (c > travel || c < -travel) {
            text_add(&why, "rod ");
            text_u32(&why, j + 1u);
            text_add(&why, " is beyond its travel: ");
            text_i32(&why, c);
            text_add(&why, " counts, limit ");
            text_i32(&why, travel);
            latch(b, VGC_FAULT_OVER_TRAVEL, &why);
            return;
        }
    }
}

static void count_bad_frame(vgc_board_t *b, uint32_t now) {
    if (b->cfg.bad_frames == 0u) {
        return;
    }
    if (b->bad_in_window == 0u || (uint32_t)(now - b->bad_window_us) >= US_PER_S) {
        b->bad_window_us = now;
        b->bad_in_window = 0;
    }
    if (++b->bad_in_window >= b->cfg.bad_frames) {
        text_t why = {{0}, 0};
        text_u32(&why, b->bad_in_window);
        text_add(&why, " invalid frames within 1 s");
        b->bad_in_window = 0;
        latch(b, VGC_FAULT_BAD_FRAMES, &why);
    }
}

/* -- the rod-length loop (CAP_SETPOINT) --------------------------------------------- */

static void setpoint_step(vgc_board_t *b, uint32_t now) {
    const float dt = (float)(uint32_t)(now - b->loop_us) * 1e-6f;
    const float per_count = 1.0f / (float)b->cfg.counts_per_m;
    for (unsigned j = 0; j < b->cfg.motors; j++) {
        const int32_t c = vgc_board_counts(b, j);
        /* int32 to float each (exact below 2^24 counts); no 64-bit conversion, which
         * on a Cortex-M0+ pulls in libgcc's soft double */
        const float error_m = ((float)b->setpoint[j] - (float)c) * per_count;
        const float moved_m = ((float)c - (float)b->loop_counts[j]) * per_count;
        const float speed = dt > 0.0f ? moved_m / dt : 0.0f;
        const float u = b->cfg.setpoint_kp_v_per_m * error_m - b->cfg.setpoint_kd_v_s_per_m * speed;
        b->volts[j] = clampf(u, b->cfg.voltage_limit_v);
        b->loop_counts[j] = c;
    }
    b->loop_us = now;
    outputs_apply(b, now);
}

/* -- commands --------------------------------------------------------------------- */

static void feed_watchdog(vgc_board_t *b, uint32_t now) {
    b->armed = true;
    b->last_feed_us = now;
}

static void on_hello(vgc_board_t *b, const vgc_message_t *m) {
    outputs_zero(b); /* a Hello is the safe state: outputs zero, watchdog disarmed */
    b->armed = false;
    b->mode = VGC_MODE_VOLTAGE;
    const uint8_t version = m->u.hello.protocol_version;
    if (version != VGC_PROTOCOL_VERSION) {
        text_t why = {{0}, 0};
        text_add(&why, "protocol version ");
        text_u32(&why, version);
        text_add(&why, " not supported");
        if (b->fault == 0u) {
            latch(b, VGC_FAULT_OTHER, &why);
        } else {
            send_fault(b, VGC_FAULT_OTHER, &why); /* still the Hello's one answer */
        }
        return;
    }
    uint16_t wd = m->u.hello.watchdog_ms;
    wd = wd < b->cfg.watchdog_min_ms ? b->cfg.watchdog_min_ms : wd;
    wd = wd > b->cfg.watchdog_max_ms ? b->cfg.watchdog_max_ms : wd;
    b->watchdog_ms = wd;
    b->ack_seq = m->seq;
    send_hello_ack(b);
}

static void on_set_voltages(vgc_board_t *b, const vgc_message_t *m, uint32_t now) {
    if (b->fault != 0u) {
        return; /* answered, not applied */
    }
    b->mode = VGC_MODE_VOLTAGE;
    for (unsigned j = 0; j < VGC_MOTORS; j++) {
        const float v = m->u.set_voltages.volts[j];
        b->volts[j] = j < b->cfg.motors ? clampf(v, b->cfg.voltage_limit_v) : 0.0f;
    }
    outputs_apply(b, now);
    b->ack_seq = m->seq;
}

/* A length in m to counts from Home; false if beyond the travel or i32. */
static bool setpoint_counts(const vgc_board_t *b, unsigned j, float length_m, int32_t *out) {
    const float x = (length_m - b->cfg.rod_zero_m[j]) * (float)b->cfg.counts_per_m;
    if (!(x > -F32_INT32_LIMIT && x < F32_INT32_LIMIT)) {
        return false;
    }
    const int32_t c = (int32_t)(x >= 0.0f ? x + 0.5f : x - 0.5f);
    const int32_t travel = b->cfg.travel_counts;
    *out = c;
    return travel == 0 || (c <= travel && c >= -travel);
}

static void on_set_rod_setpoints(vgc_board_t *b, const vgc_message_t *m, uint32_t now) {
    if (b->fault != 0u) {
        return;
    }
    if (b->cfg.setpoint_kp_v_per_m <= 0.0f) {
        latch_text(b, VGC_FAULT_OTHER, "rod setpoints are not supported by this board");
        return;
    }
    if (!b->homed) {
        latch_text(b, VGC_FAULT_NOT_HOMED, "rod setpoints need Home first");
        return;
    }
    int32_t target[VGC_MOTORS] = {0};
    for (unsigned j = 0; j < b->cfg.motors; j++) {
        if (!setpoint_counts(b, j, m->u.set_rod_setpoints.lengths_m[j], &target[j])) {
            text_t why = {{0}, 0};
            text_add(&why, "setpoint of rod ");
            text_u32(&why, j + 1u);
            text_add(&why, " is beyond the travel limit");
            latch(b, VGC_FAULT_OVER_TRAVEL, &why);
            return;
        }
    }
    if (b->mode != VGC_MODE_SETPOINT || !b->outputs_on) {
        for (unsigned j = 0; j < VGC_MOTORS; j++) {
            b->loop_counts[j] = vgc_board_counts(b, j);
        }
        b->loop_us = now;
    }
    memcpy(b->setpoint, target, sizeof b->setpoint);
    b->mode = VGC_MODE_SETPOINT;
    setpoint_step(b, now);
    b->ack_seq = m->seq;
}

static void on_home(vgc_board_t *b) {
    if (!b->cfg.homing) {
        return; /* homed from power-up: answered, nothing done */
    }
    for (unsigned j = 0; j < VGC_MOTORS; j++) {
        const int32_t before = vgc_board_counts(b, j);
        b->home_raw[j] = j < b->cfg.motors ? (uint32_t)b->hal->encoder_read(b->hal->ctx, j) : 0u;
        /* a running rod loop keeps its physical targets */
        b->setpoint[j] = to_i32((uint32_t)b->setpoint[j] - (uint32_t)before);
        b->loop_counts[j] = 0;
    }
    b->homed = true;
}

static void handle(vgc_board_t *b, const vgc_message_t *m) {
    const uint32_t now = now_us(b);
    switch (m->type) {
    case VGC_TYPE_HELLO:
        on_hello(b, m);
        break;
    case VGC_TYPE_SET_VOLTAGES:
        feed_watchdog(b, now);
        on_set_voltages(b, m, now);
        send_telemetry(b);
        break;
    case VGC_TYPE_SET_ROD_SETPOINTS:
        feed_watchdog(b, now);
        on_set_rod_setpoints(b, m, now);
        send_telemetry(b);
        break;
    case VGC_TYPE_HEARTBEAT:
        feed_watchdog(b, now);
        b->ack_seq = m->seq;
        send_ack(b, m);
        break;
    case VGC_TYPE_CLEAR_FAULT:
        b->fault = 0;
        b->watchdog_tripped = false;
        b->last_feed_us = now; /* restarts the timer; arms nothing */
        b->ack_seq = m->seq;
        check_causes(b); /* a cause still present latches again, its Fault first */
        send_ack(b, m);
        break;
    case VGC_TYPE_HOME:
        on_home(b);
        b->ack_seq = m->seq;
        send_ack(b, m);
        break;
    default:
        return; /* a board -> host type: ignored, not answered */
    }
    b->counters.commands++;
}

/* -- the loop ----------------------------------------------------------------------- */

void vgc_board_receive(vgc_board_t *b, const uint8_t *data, size_t n) {
    vgc_message_t m;
    for (size_t i = 0; i < n; i++) {
        const int rc = vgc_receiver_push(&b->rx, data[i], &m);
        if (rc == VGC_OK) {
            handle(b, &m);
        } else if (rc < 0) {
            count_bad_frame(b, now_us(b));
        }
    }
}

void vgc_board_tick(vgc_board_t *b) {
    const uint32_t now = now_us(b);
    if (b->armed && b->fault == 0u &&
        (uint32_t)(now - b->last_feed_us) > (uint32_t)b->watchdog_ms * US_PER_MS) {
        text_t why = {{0}, 0};
        text_add(&why, "no command for ");
        text_u32(&why, b->watchdog_ms);
        text_add(&why, " ms: outputs zeroed");
        latch(b, VGC_FAULT_WATCHDOG, &why);
    }
    read_tracker(b, now);
    if (b->tracker_bad && b->outputs_on && b->cfg.tracker_lost_ms > 0u &&
        (uint32_t)(now - b->tracker_bad_since_us) > (uint32_t)b->cfg.tracker_lost_ms * US_PER_MS) {
        latch_text(b, VGC_FAULT_TRACKER_LOST, "tracker lost with the outputs on");
    }
    check_causes(b);
    if (b->mode == VGC_MODE_SETPOINT && b->outputs_on && b->fault == 0u &&
        (uint32_t)(now - b->loop_us) >= b->cfg.setpoint_period_us) {
        setpoint_step(b, now);
    }
}

void vgc_board_poll(vgc_board_t *b) {
    uint8_t buf[64];
    for (unsigned k = 0; k < 8u; k++) { /* bounded: the timed checks run every poll */
        const size_t n = b->hal->serial_read(b->hal->ctx, buf, sizeof buf);
        if (n == 0u) {
            break;
        }
        vgc_board_receive(b, buf, n);
    }
    vgc_board_tick(b);
}

int vgc_board_init(vgc_board_t *b, const vgc_hal_t *hal, const vgc_board_config_t *cfg) {
    memset(b, 0, sizeof *b);
    if (hal == NULL || cfg == NULL || !config_ok(cfg) || hal->micros == NULL ||
        hal->serial_read == NULL || hal->serial_write == NULL || hal->pwm_write == NULL ||
        hal->drivers_enable == NULL || hal->encoder_read == NULL) {
        return VGC_ERR_FIELD;
    }
    b->hal = hal;
    b->cfg = *cfg;
    b->cfg.firmware[VGC_FIRMWARE_SIZE] = '\0';
    if (b->cfg.voltage_limit_v > b->cfg.supply_v) {
        b->cfg.voltage_limit_v = b->cfg.supply_v; /* it cannot apply more than its supply */
    }
    for (unsigned j = b->cfg.motors; j < VGC_MOTORS; j++) {
        b->cfg.rod_zero_m[j] = 0.0f;
    }
    vgc_receiver_init(&b->rx);
    b->watchdog_ms = cfg->watchdog_ms;
    b->homed = !cfg->homing;
    b->last_feed_us = now_us(b);
    outputs_zero(b);
    return VGC_OK;
}

size_t vgc_board_size(void) {
    return sizeof(vgc_board_t);
}

size_t vgc_board_config_size(void) {
    return sizeof(vgc_board_config_t);
}
