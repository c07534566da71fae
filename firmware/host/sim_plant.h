/*
 * The simulated hardware behind the host build of vgc-board: six rods, each a DC motor
 * driving a ball screw through an H-bridge, read by a quadrature encoder on the motor.
 *
 * Per rod j, with u_j the voltage the H-bridge applies (duty / VGC_DUTY_MAX * supply_v
 * while the drivers are enabled, 0 otherwise):
 *
 *     tau * dv/dt = gain * u - v        (rod speed v, m/s: a first-order lag)
 *     dx/dt = v                          (rod displacement x, m, from power-up)
 *     encoder_j = round(x * counts_per_m) + offset_j
 *
 * the usual reduction of a DC motor with a light load: the electrical time constant
 * neglected, tau the mechanical one, gain the no-load speed per volt (motor speed
 * constant times the screw lead). With 5 mm/s per volt and 24 V, a rod runs at most
 * 0.12 m/s. Integrated exactly between events (the voltage is piecewise constant), so
 * the encoders are right at any instant the core reads them, whatever the poll rate.
 * There is no tracker (the board announces no CAP_TRACKER).
 */
#ifndef VGC_SIM_PLANT_H
#define VGC_SIM_PLANT_H

#include <stdbool.h>
#include <stdint.h>

#include "vgc_hal.h"
#include "vgc_protocol.h"

typedef struct {
    double supply_v;
    double gain_m_s_per_v[VGC_MOTORS];
    double tau_s[VGC_MOTORS];
    double counts_per_m;
    double x_m[VGC_MOTORS];
    double v_m_s[VGC_MOTORS];
    int32_t offset[VGC_MOTORS]; /* the encoder counters' values at x = 0 */
    double duty[VGC_MOTORS];    /* -1 .. 1 */
    bool enabled;
    double t_s; /* the plant's time */
} sim_plant_t;

/* gain and tau for every rod, spread by +-variation (a fraction, e.g. 0.05) and rods
 * started within +-start_spread_m of 0 with counters at random values, drawn from seed
 * (variation and spread 0: six identical rods at 0 and counters at 0). */
void sim_plant_init(sim_plant_t *p, double supply_v, double gain_m_s_per_v, double tau_s,
                    double counts_per_m, double variation, double start_spread_m,
                    uint32_t seed, double t_s);

/* Integrate to time t_s with the present inputs. */
void sim_plant_advance(sim_plant_t *p, double t_s);

/* The voltage rod j gets now. */
double sim_plant_voltage(const sim_plant_t *p, unsigned j);

int32_t sim_plant_encoder(const sim_plant_t *p, unsigned j);

#endif /* VGC_SIM_PLANT_H */
