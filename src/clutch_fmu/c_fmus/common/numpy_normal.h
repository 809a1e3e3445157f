/* numpy's seeded standard normals in C, bit for bit: what
 *
 *     np.random.Generator(np.random.PCG64(seed)).standard_normal(n)
 *
 * returns, for an integer seed >= 0 (clutch_fmu.control.sensors draws its sensor noise so). Three
 * parts, each as numpy defines it (numpy 2.x; Copyright (c) NumPy Developers, BSD-3-Clause):
 *
 *   numpy_seed_sequence()   SeedSequence(entropy).generate_state(4, np.uint64), numpy/random/
 *                           bit_generator.pyx: the seed as 32-bit words, lowest first (0 -> [0]),
 *                           hashed into a pool of 4 words (hashmix, mix), the pool hashed out.
 *   numpy_pcg64_*()         PCG64 = pcg_setseq_128_xsl_rr_64 (numpy/random/src/pcg64/pcg64.h, .c):
 *                           128-bit LCG, output xor of the halves rotated by the top 6 bits; seeded
 *                           by pcg64_set_seed from the 4 words (state s0:s1, sequence s2:s3).
 *   numpy_standard_normal() random_standard_normal (numpy/random/src/distributions/distributions.c):
 *                           the 256-layer ziggurat with numpy's tables (numpy_ziggurat.h).
 *
 * The generator state is plain data (NumpyPcg64: 4 x uint64), so a model holding it in its struct
 * keeps FMU state get/set a byte copy. Header-only (each FMU ships it in its sources/); the 128-bit
 * arithmetic uses unsigned __int128 (gcc, clang, mingw-w64). Tested against numpy itself
 * (tests/c_fmus/test_numpy_normal_c.py). */
#ifndef NUMPY_NORMAL_H
#define NUMPY_NORMAL_H

#include <math.h>
#include <stdint.h>

#include "numpy_ziggurat.h"

__extension__ typedef unsigned __int128 numpy_u128; /* __extension__: also under -pedantic */

/* -- SeedSequence (bit_generator.pyx) ---------------------------------------------------------- */
#define NUMPY_POOL_SIZE 4
#define NUMPY_INIT_A 0x43b0d7e5u
#define NUMPY_MULT_A 0x931e8875u
#define NUMPY_INIT_B 0x8b51f9ddu
#define NUMPY_MULT_B 0x58f38dedu
#define NUMPY_MIX_MULT_L 0xca01f9ddu
#define NUMPY_MIX_MULT_R 0x4973f715u
#define NUMPY_XSHIFT 16 /* half the bits of a uint32 */

static uint32_t numpy_hashmix(uint32_t value, uint32_t *hash_const)
{
    value ^= *hash_const;
    *hash_const *= NUMPY_MULT_A;
    value *= *hash_const;
    return value ^ (value >> NUMPY_XSHIFT);
}

static uint32_t numpy_mix(uint32_t x, uint32_t y)
{
    const uint32_t result = NUMPY_MIX_MULT_L * x - NUMPY_MIX_MULT_R * y;
    return result ^ (result >> NUMPY_XSHIFT);
}

/* SeedSequence(entropy).generate_state(4, np.uint64) for the entropy words entropy[0..n-1] (numpy's
 * _coerce_to_uint32_array of the seed: lowest word first; no spawn key) into out[4]. */
static void numpy_seed_sequence(const uint32_t *entropy, int n, uint64_t out[4])
{
    uint32_t pool[NUMPY_POOL_SIZE], hash_const = NUMPY_INIT_A, words[8];
    for (int i = 0; i < NUMPY_POOL_SIZE; i++) pool[i] = numpy_hashmix(i < n ? entropy[i] : 0u, &hash_const);
    for (int src = 0; src < NUMPY_POOL_SIZE; src++) /* mix_entropy: every word into every other */
        for (int dst = 0; dst < NUMPY_POOL_SIZE; dst++)
            if (src != dst) pool[dst] = numpy_mix(pool[dst], numpy_hashmix(pool[src], &hash_const));
    for (int src = NUMPY_POOL_SIZE; src < n; src++) /* the entropy beyond the pool's size */
        for (int dst = 0; dst < NUMPY_POOL_SIZE; dst++)
            pool[dst] = numpy_mix(pool[dst], numpy_hashmix(entropy[src], &hash_const));
    hash_const = NUMPY_INIT_B; /* generate_state: 8 uint32 words, cycling over the pool */
    for (int i = 0; i < 8; i++) {
        uint32_t value = pool[i % NUMPY_POOL_SIZE] ^ hash_const;
        hash_const *= NUMPY_MULT_B;
        value *= hash_const;
        words[i] = value ^ (value >> NUMPY_XSHIFT);
    }
    for (int i = 0; i < 4; i++) out[i] = (uint64_t)words[2 * i] | (uint64_t)words[2 * i + 1] << 32; /* uint64 view, little-endian */
}

/* -- PCG64 (pcg64.h: pcg_setseq_128_xsl_rr_64) ---------------------------------------------------- */
typedef struct { uint64_t state_high, state_low, inc_high, inc_low; } NumpyPcg64;

#define NUMPY_PCG_MULTIPLIER (((numpy_u128)0x2360ED051FC65DA4u << 64) | 0x4385DF649FCCF645u)

static numpy_u128 numpy_pcg64_join(uint64_t high, uint64_t low) { return ((numpy_u128)high << 64) | low; }

/* pcg_setseq_128_step_r: state = state * multiplier + inc (mod 2^128) */
static numpy_u128 numpy_pcg64_step(NumpyPcg64 *g)
{
    const numpy_u128 s = numpy_pcg64_join(g->state_high, g->state_low) * NUMPY_PCG_MULTIPLIER
                         + numpy_pcg64_join(g->inc_high, g->inc_low);
    g->state_high = (uint64_t)(s >> 64);
    g->state_low = (uint64_t)s;
    return s;
}

/* pcg_setseq_128_xsl_rr_64_random_r: step, then the output of the new state */
static uint64_t numpy_pcg64_next64(NumpyPcg64 *g)
{
    const numpy_u128 s = numpy_pcg64_step(g);
    const uint64_t value = (uint64_t)(s >> 64) ^ (uint64_t)s;
    const unsigned rot = (unsigned)(s >> 122);
    return (value >> rot) | (value << ((-rot) & 63u));
}

/* pcg64_next_double: 53 random bits in [0, 1) */
static double numpy_pcg64_next_double(NumpyPcg64 *g)
{
    return (double)(numpy_pcg64_next64(g) >> 11) * (1.0 / 9007199254740992.0);
}

/* np.random.PCG64(seed) for an integer seed: SeedSequence(seed), then pcg64_set_seed, which is
 * pcg_setseq_128_srandom_r(initstate = s0:s1, initseq = s2:s3): inc = 2 initseq + 1, state = 0,
 * step, state += initstate, step. */
static void numpy_pcg64_seed(NumpyPcg64 *g, uint64_t seed)
{
    const uint32_t words[2] = {(uint32_t)seed, (uint32_t)(seed >> 32)};
    uint64_t s[4];
    numpy_u128 inc, state;
    numpy_seed_sequence(words, seed >> 32 ? 2 : 1, s);
    inc = (numpy_pcg64_join(s[2], s[3]) << 1) | 1u;
    g->inc_high = (uint64_t)(inc >> 64);
    g->inc_low = (uint64_t)inc;
    g->state_high = g->state_low = 0;
    state = numpy_pcg64_step(g) + numpy_pcg64_join(s[0], s[1]);
    g->state_high = (uint64_t)(state >> 64);
    g->state_low = (uint64_t)state;
    numpy_pcg64_step(g);
}

/* -- random_standard_normal (distributions.c) ------------------------------------------------------ */
/* How draws went, for the tests (NULL in the models): accepted in a layer's rectangle, accepted in a
 * wedge, rejected in a wedge (a new try), from the tail (layer 0 beyond r). */
typedef struct { int64_t rectangle, wedge, wedge_rejected, tail; } NumpyNormalPaths;

static double numpy_standard_normal(NumpyPcg64 *g, NumpyNormalPaths *paths)
{
    for (;;) {
        /* one uint64: 8 bits layer, 1 bit sign, 52 bits magnitude (numpy: r = e3n52sb8) */
        const uint64_t r = numpy_pcg64_next64(g);
        const int idx = (int)(r & 0xff);
        const uint64_t rest = r >> 8;
        const uint64_t rabs = (rest >> 1) & 0x000fffffffffffffu;
        double x = (double)rabs * NUMPY_ZIG_W[idx];
        if (rest & 0x1) x = -x;
        if (rabs < NUMPY_ZIG_K[idx]) { /* inside the rectangle: 99.3 % of the draws */
            if (paths) paths->rectangle++;
            return x;
        }
        if (idx == 0) { /* the tail beyond r (Marsaglia's exponential rejection); 1 - U avoids log(0) */
            if (paths) paths->tail++;
            for (;;) {
                const double xx = -NUMPY_ZIG_INV_R * log1p(-numpy_pcg64_next_double(g));
                const double yy = -log1p(-numpy_pcg64_next_double(g));
                if (yy + yy > xx * xx) return ((rabs >> 8) & 0x1) ? -(NUMPY_ZIG_R + xx) : NUMPY_ZIG_R + xx;
            }
        }
        /* the wedge: accept under the density */
        if ((NUMPY_ZIG_F[idx - 1] - NUMPY_ZIG_F[idx]) * numpy_pcg64_next_double(g) + NUMPY_ZIG_F[idx] < exp(-0.5 * x * x)) {
            if (paths) paths->wedge++;
            return x;
        }
        if (paths) paths->wedge_rejected++;
    }
}

#endif
