/* rng: counter-based random numbers, so that noise is a pure function of
 * (seed, tick, stream) and a daemon restarted mid-run draws exactly what it would
 * have drawn (lockstep runs stay bit-identical across kills).
 *
 *     double n = rng_gauss(seed, tick, RNG_STREAM_ADC);   // N(0, 1)
 *     double u = rng_uniform(seed, tick, RNG_STREAM_DROPOUT);   // [0, 1)
 */
#ifndef HIL_COMMON_RNG_H
#define HIL_COMMON_RNG_H

#include <math.h>
#include <stdint.h>

enum {
    RNG_STREAM_ADC = 1,
    RNG_STREAM_NOISE_MOTOR = 2,
    RNG_STREAM_NOISE_SCALE = 3,
    RNG_STREAM_DROPOUT = 4,
    RNG_STREAM_USER = 100
};

/* SplitMix64's finaliser: a bijective mix with good avalanche. */
static inline uint64_t rng_mix(uint64_t x)
{
    x += 0x9E3779B97F4A7C15ull;
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
    return x ^ (x >> 31);
}

static inline uint64_t rng_u64(uint64_t seed, int64_t tick, uint32_t stream)
{
    return rng_mix(rng_mix(seed ^ ((uint64_t)stream << 48)) ^ (uint64_t)tick);
}

/* Uniform in [0, 1), 53 bits. */
static inline double rng_uniform(uint64_t seed, int64_t tick, uint32_t stream)
{
    return (double)(rng_u64(seed, tick, stream) >> 11) * 0x1.0p-53;
}

/* Standard normal (Box-Muller on two independent uniforms). */
static inline double rng_gauss(uint64_t seed, int64_t tick, uint32_t stream)
{
    double u1 = rng_uniform(seed, tick, stream);
    double u2 = rng_uniform(seed ^ 0xD1B54A32D192ED03ull, tick, stream);
    if (u1 < 1e-300)
        u1 = 1e-300;
    return sqrt(-2.0 * log(u1)) * cos(2.0 * M_PI * u2);
}

#endif
