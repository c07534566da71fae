/*
 * The board side of the vgc-lab serial protocol (docs/serial-protocol.md): the state
 * machine that answers the host, drives the motors through the hardware layer
 * (vgc_hal.h) and stops them when the host goes quiet.
 *
 *   vgc_board_config_t cfg;
 *   vgc_board_default_config(&cfg);   then set what the board is (counts_per_m, ...)
 *   vgc_board_init(&board, &hal, &cfg);
 *   for (;;) vgc_board_poll(&board);  as often as possible (at least every millisecond)
 *
 * Behaviour, as the protocol document and the virtual rig (vgc_core/backends/rig.py):
 * Hello -> HelloAck (or Fault(OTHER) for another protocol version), SetVoltages and
 * SetRodSetpoints -> Telemetry, Heartbeat/ClearFault/Home -> Ack, one Fault frame each
 * time a fault latches (before the answer of the command that caused it), nothing else.
 * The watchdog: armed by the first SetVoltages/SetRodSetpoints/Heartbeat after power-up
 * or a Hello, disarmed by a Hello; when armed and not fed for more than watchdog_ms it
 * zeroes the outputs and latches WATCHDOG (ST_FAULT | ST_WATCHDOG) until ClearFault.
 */
#ifndef VGC_BOARD_H
#define VGC_BOARD_H

#include "vgc_hal.h"
#include "vgc_protocol.h"

#ifdef __cplusplus
extern "C" {
#endif

#define VGC_BOARD_FIRMWARE_DEFAULT "vgc-board 1"

/* What the board is. vgc_board_default_config fills a plain 6-motor voltage board. */
typedef struct {
    char firmware[VGC_FIRMWARE_SIZE + 1]; /* HelloAck.firmware, ASCII (NUL-terminated) */
    uint8_t motors;                       /* motors fitted, 1 .. 6; the rest read 0 */
    uint32_t counts_per_m;                /* encoder counts per metre of rod, > 0 */
    float rod_zero_m[VGC_MOTORS];         /* rod lengths at counts 0 (the rest lengths) */
    float supply_v;                       /* the drivers' supply: duty VGC_DUTY_MAX = this */
    float voltage_limit_v;                /* clamp and HelloAck.voltage_limit_v (<= supply) */
    uint8_t motor_invert;                 /* bit j: motor j is wired the other way */
    uint8_t encoder_invert;               /* bit j: encoder j counts the other way */
    uint16_t watchdog_ms;                 /* the timeout from power-up until a Hello (50) */
    uint16_t watchdog_min_ms;             /* a Hello's timeout is clamped to min .. max */
    uint16_t watchdog_max_ms;
    bool homing;            /* CAP_HOMING; false: homed from power-up (absolute encoders) */
    int32_t travel_counts;  /* once homed, |counts| above this latch OVER_TRAVEL; 0: none */
    uint16_t bad_frames;    /* this many invalid frames within 1 s latch BAD_FRAMES; 0: never */
    uint16_t tracker_lost_ms; /* tracker invalid this long with outputs on: TRACKER_LOST; 0: never */
    /* CAP_SETPOINT when setpoint_kp_v_per_m > 0: the board's own rod-length loop,
     * volts = kp * (setpoint - length) - kd * rod speed, every setpoint_period_us. */
    float setpoint_kp_v_per_m;
    float setpoint_kd_v_s_per_m;
    uint32_t setpoint_period_us;
} vgc_board_config_t;

/* Link counters beyond the receiver's (rx): for a port's diagnostics. */
typedef struct {
    uint32_t frames_sent;
    uint32_t commands; /* valid host -> board frames handled */
    uint32_t faults;   /* faults latched */
} vgc_board_counters_t;

typedef enum { VGC_MODE_VOLTAGE = 0, VGC_MODE_SETPOINT = 1 } vgc_mode_t;

/* The board's state. Plain data (no pointers into it), zeroed by vgc_board_init. */
typedef struct vgc_board {
    const vgc_hal_t *hal;
    vgc_board_config_t cfg;
    vgc_receiver_t rx;
    vgc_board_counters_t counters;
    uint16_t tx_seq;       /* this board's next sequence number */
    uint16_t ack_seq;      /* seq of the last host frame accepted and acted on */
    uint16_t watchdog_ms;  /* the timeout in effect */
    uint16_t fault;        /* the latched fault's code, 0 for none */
    bool watchdog_tripped; /* the latched fault is the watchdog (ST_WATCHDOG) */
    bool armed;            /* the watchdog runs */
    bool homed;
    bool outputs_on;
    vgc_mode_t mode;
    uint32_t last_feed_us;
    float volts[VGC_MOTORS];    /* what the motors get while outputs_on (after clamp) */
    uint32_t home_raw[VGC_MOTORS]; /* raw encoder counts at Home */
    int32_t setpoint[VGC_MOTORS];  /* SetRodSetpoints targets, counts */
    int32_t loop_counts[VGC_MOTORS];
    uint32_t loop_us;
    uint32_t bad_window_us; /* BAD_FRAMES: start of the 1 s window and frames in it */
    uint16_t bad_in_window;
    bool tip_valid;
    float tip_m[3]; /* the last valid tracker sample (zeros before the first) */
    uint32_t tip_time_us;
    bool tracker_bad;
    uint32_t tracker_bad_since_us;
} vgc_board_t;

/* A plain 6-motor voltage board: 1e6 counts/m, rest lengths 0, 24 V supply and limit,
 * watchdog 50 ms (clamped to 1 .. 65535), homing, no travel limit, 10 bad frames per
 * second, no setpoint loop (CAP_SETPOINT off). */
void vgc_board_default_config(vgc_board_config_t *cfg);

/* Start the board: outputs off, not homed (unless cfg->homing is false), no fault, the
 * watchdog disarmed with cfg->watchdog_ms. VGC_OK, or VGC_ERR_FIELD for a config that
 * cannot work (no motors or more than 6, counts_per_m 0, a voltage limit or supply not
 * above 0, a watchdog of 0 ms). The HAL and config are copied (hal by pointer: it must
 * outlive the board). */
int vgc_board_init(vgc_board_t *b, const vgc_hal_t *hal, const vgc_board_config_t *cfg);

/* Read what the serial link has, answer every complete command, run the watchdog, the
 * fault checks and (in setpoint mode) the rod loops. Call it continually. */
void vgc_board_poll(vgc_board_t *b);

/* Feed received bytes by hand (a port whose serial driver pushes bytes, or a test);
 * vgc_board_poll does this with what hal->serial_read returns. */
void vgc_board_receive(vgc_board_t *b, const uint8_t *data, size_t n);

/* Run the timed checks only (watchdog, faults, rod loops), as vgc_board_poll does. */
void vgc_board_tick(vgc_board_t *b);

/* The Telemetry status bits now. */
uint16_t vgc_board_status(const vgc_board_t *b);

/* Capabilities announced in HelloAck (from the config and the HAL). */
uint16_t vgc_board_capabilities(const vgc_board_t *b);

/* Encoder counts of motor j relative to Home, the encoder's sign applied. */
int32_t vgc_board_counts(const vgc_board_t *b, unsigned j);

/* Outputs off now (drivers disabled, duties 0): for a port's shutdown path. The
 * protocol state is unchanged; the next applied command turns them on again. */
void vgc_board_outputs_off(vgc_board_t *b);

/* sizeof(vgc_board_t) and sizeof(vgc_board_config_t), for bindings (ctypes). */
size_t vgc_board_size(void);
size_t vgc_board_config_size(void);

#ifdef __cplusplus
}
#endif

#endif /* VGC_BOARD_H */
