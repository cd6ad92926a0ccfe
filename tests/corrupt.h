/* corrupt: the random corruptions of a file that the tests apply (200 corruptions of
 * a run.lcm give a clean error or a correct export), one generator so
 * that the reader's test and the command's test attack the same way. */
#ifndef HIL_TESTS_CORRUPT_H
#define HIL_TESTS_CORRUPT_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

/* How many bits corruption i flips (0: it truncates). */
static inline int corrupt_flips(int i)
{
    return i % 4 == 0 ? 0 : i % 4 == 1 ? 1 : i % 4 == 2 ? 4 : 16;
}

/* Corruption i of the len bytes of b into c (len bytes): in turn a truncation, then 1, 4
 * and 16 bit flips, at places drawn from the xorshift state *x. Returns how many bytes
 * of c to use. */
static inline size_t corrupt(unsigned char *c, const unsigned char *b, size_t len, int i,
                             uint64_t *x)
{
    memcpy(c, b, len);
    size_t n = len;
    int flips = corrupt_flips(i);
    *x ^= *x << 13, *x ^= *x >> 7, *x ^= *x << 17;
    if (!flips)
        n = (size_t)(*x % len);
    for (int f = 0; f < flips; f++) {
        *x ^= *x << 13, *x ^= *x >> 7, *x ^= *x << 17;
        size_t bit = (size_t)(*x % (len * 8));
        c[bit / 8] ^= (unsigned char)(1u << (bit % 8));
    }
    return n;
}

/* n bytes of xorshift noise from seed into b: a segment or file overwritten with junk. */
static inline void corrupt_fill(unsigned char *b, size_t n, uint64_t seed)
{
    uint64_t x = seed;
    for (size_t i = 0; i < n; i++) {
        x ^= x << 13, x ^= x >> 7, x ^= x << 17;
        b[i] = (unsigned char)x;
    }
}

#endif
