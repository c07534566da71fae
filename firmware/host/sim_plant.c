/* The rods' plant for the host build (see sim_plant.h). */
#include "sim_plant.h"

#include <math.h>
#include <string.h>

/* xorshift32: a small deterministic generator, so that --seed reproduces a board. */
static uint32_t next_random(uint32_t *state) {
    uint32_t x = *state;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    *state = x;
    return x;
}

/* Uniform in [-1, 1]. */
static double uniform(uint32_t *state) {
    return (double)next_random(state) / 2147483647.5 - 1.0;
}

void sim_plant_init(sim_plant_t *p, double supply_v, double gain_m_s_per_v, double tau_s,
                    double counts_per_m, double variation, double start_spread_m,
                    uint32_t seed, double t_s) {
    memset(p, 0, sizeof *p);
    uint32_t state = seed * 2654435761u + 0x9E3779B9u;
    if (state == 0) {
        state = 1;
    }
    p->supply_v = supply_v;
    p->counts_per_m = counts_per_m;
    p->t_s = t_s;
    for (unsigned j = 0; j < VGC_MOTORS; j++) {
        p->gain_m_s_per_v[j] = gain_m_s_per_v * (1.0 + variation * uniform(&state));
        p->tau_s[j] = tau_s * (1.0 + variation * uniform(&state));
        p->x_m[j] = start_spread_m * uniform(&state);
        p->offset[j] = start_spread_m > 0.0 ? (int32_t)(next_random(&state) & 0xFFFFu) - 0x8000 : 0;
    }
}

double sim_plant_voltage(const sim_plant_t *p, unsigned j) {
    return p->enabled ? p->duty[j] * p->supply_v : 0.0;
}

void sim_plant_advance(sim_plant_t *p, double t_s) {
    const double h = t_s - p->t_s;
    if (!(h > 0.0)) {
        return;
    }
    for (unsigned j = 0; j < VGC_MOTORS; j++) {
        /* exact for a constant input: v -> v_end along exp(-t / tau) */
        const double v_end = p->gain_m_s_per_v[j] * sim_plant_voltage(p, j);
        const double tau = p->tau_s[j];
        const double decay = tau > 0.0 ? exp(-h / tau) : 0.0;
        const double v0 = p->v_m_s[j];
        p->x_m[j] += v_end * h + (v0 - v_end) * tau * (1.0 - decay);
        p->v_m_s[j] = v_end + (v0 - v_end) * decay;
    }
    p->t_s = t_s;
}

int32_t sim_plant_encoder(const sim_plant_t *p, unsigned j) {
    const double c = nearbyint(p->x_m[j] * p->counts_per_m);
    const double wrapped = c - 4294967296.0 * floor((c + 2147483648.0) / 4294967296.0);
    /* modulo 2^32 like a hardware counter (unsigned: no signed overflow) */
    const uint32_t raw = (uint32_t)(int64_t)wrapped + (uint32_t)p->offset[j];
    return raw <= 0x7FFFFFFFu ? (int32_t)raw : -(int32_t)(~raw) - 1;
}
