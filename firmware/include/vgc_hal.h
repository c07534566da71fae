/*
 * The hardware layer a board implements for the vgc-lab board core (vgc_board.h).
 *
 * A port fills one vgc_hal_t with its functions and hands it to vgc_board_init; the
 * core calls nothing else. Every function gets the port's ctx pointer back. The core
 * calls them from one context only (the main loop that calls vgc_board_poll), so none
 * needs to be reentrant; an encoder counted in an interrupt must be read atomically.
 *
 * What a port provides:
 *   - six PWM outputs, each with a direction (an H-bridge per motor), written as a
 *     signed duty cycle, and one enable for all drivers;
 *   - six quadrature encoder counters (x4 decoding, any width wrapped into 32 bits);
 *   - a free-running microsecond clock (32 bits, wrapping every 71.6 minutes);
 *   - the serial link's byte stream (on the RP2040 and Teensy ports: native USB CDC);
 *   - optionally a tip tracker and the drivers' fault lines (NULL when absent: the
 *     board then announces no CAP_TRACKER and never latches a DRIVE fault).
 *
 * The voltage scale is the board's supply, vgc_board_config_t.supply_v: a duty of
 * VGC_DUTY_MAX applies +supply_v to the motor, -VGC_DUTY_MAX applies -supply_v. The
 * core does the clamping to voltage_limit_v, the sign inversion of motors wired the
 * other way, the homing offsets and the encoders' sign, so a port stays a thin layer
 * of register writes.
 */
#ifndef VGC_HAL_H
#define VGC_HAL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Full-scale duty cycle: VGC_DUTY_MAX is 100 % of the supply in the positive direction. */
#define VGC_DUTY_MAX 32767

typedef struct vgc_hal {
    void *ctx; /* passed back to every function */

    /* Microseconds since any fixed moment, wrapping at 2^32. Monotonic. */
    uint32_t (*micros)(void *ctx);

    /* Copy up to cap received bytes into buf; return how many (0 when none). Must not
     * block. */
    size_t (*serial_read)(void *ctx, uint8_t *buf, size_t cap);

    /* Send n bytes (one whole frame, at most 136 bytes). May wait for room briefly; a
     * port whose link is down (no USB host) drops the bytes: the host resynchronises. */
    void (*serial_write)(void *ctx, const uint8_t *data, size_t n);

    /* Motor `motor` (0 .. 5): duty -VGC_DUTY_MAX .. VGC_DUTY_MAX; the sign is the
     * H-bridge direction, the magnitude the PWM duty cycle. 0 holds the bridge off
     * (brake or coast, as the port's driver does at 0 % duty). */
    void (*pwm_write)(void *ctx, unsigned motor, int16_t duty);

    /* Enable (true) or disable (false) all six drivers. Disabled means no current in
     * any motor, whatever pwm_write said. */
    void (*drivers_enable)(void *ctx, bool on);

    /* The raw quadrature count of encoder `motor` (0 .. 5), wrapping modulo 2^32 (a
     * 16-bit hardware counter is extended to 32 bits by the port). */
    int32_t (*encoder_read)(void *ctx, unsigned motor);

    /* Optional (NULL: no tracker). The latest tip sample: true and tip_m (m, the robot's
     * base frame) and time_us (the micros() clock when it was measured) if it is valid,
     * false while the tracker has no valid sample. */
    bool (*tracker_read)(void *ctx, float tip_m[3], uint32_t *time_us);

    /* Optional (NULL: no fault lines). Bit j set: driver j reports a fault
     * (over-current, over-temperature, under-voltage). */
    uint8_t (*drive_fault)(void *ctx);
} vgc_hal_t;

#ifdef __cplusplus
}
#endif

#endif /* VGC_HAL_H */
