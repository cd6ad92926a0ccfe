/* cases: the evaluation matrix of hil doctor (make doctor-eval) and the subset that
 * make test runs. Each case is a truth (scenario overrides of the plant) and the base
 * model the doctor starts from: the truth without the effect (switched off, or the
 * paper's mass where the truth's differs). */
#ifndef HIL_TOOLS_EVAL_CASES_H
#define HIL_TOOLS_EVAL_CASES_H

#include <stdint.h>

#define DOCCASE_MAX_SETS 12

struct doccase {
    char name[48];
    int effect, effect2; /* expected (enum doctor_effect); -1: none (clean), no second */
    char magnitude[48];  /* for the tables */
    const char *base;    /* base params file */
    int nsets;
    char sets[DOCCASE_MAX_SETS][64]; /* the truth: "plant.key=value" */
    uint64_t seed;
};

/* The single effect eff (enum doctor_effect) at magnitude m (0 or 1) for seed. */
int doccase_single(struct doccase *c, int eff, int m, uint64_t seed);
/* Clean data (the truth is the base, params/paper.ini) for seed. */
void doccase_clean(struct doccase *c, uint64_t seed);
/* Pair i (0 .. DOCCASE_NPAIRS-1) for seed. */
#define DOCCASE_NPAIRS 6
void doccase_pair(struct doccase *c, int i, uint64_t seed);

#endif
