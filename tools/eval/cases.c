/* The truths of the evaluation: every effect of the vocabulary at two magnitudes of the
 * size a real axis of this kind has (backlash a few um, scale delay 0.3 and 2 ms,
 * cogging 1.5 and 4 N, lead error 1.5 and 4 um, ...). Phases and harmonics change with
 * the seed, so the seeds test more than the noise. */
#include "tools/eval/cases.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "doctor/doctor.h"

#define BASE_DIR "tools/eval/base/"
#define PAPER "params/paper.ini"

static void set(struct doccase *c, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void set(struct doccase *c, const char *fmt, ...)
{
    if (c->nsets >= DOCCASE_MAX_SETS)
        return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(c->sets[c->nsets++], sizeof c->sets[0], fmt, ap);
    va_end(ap);
}

static void init(struct doccase *c, int eff, uint64_t seed)
{
    memset(c, 0, sizeof *c);
    c->effect = eff;
    c->effect2 = -1;
    c->seed = seed;
    c->base = PAPER;
}

/* A phase that differs from seed to seed, in (-pi, pi]. */
static double phase(uint64_t seed, double first)
{
    double p = fmod(first + 2.1 * (double)(seed - 1), 2 * M_PI);
    return p > M_PI ? p - 2 * M_PI : p;
}

/* Adds the truth of effect eff at magnitude m to c (the base stays as set). */
static int add_effect(struct doccase *c, int eff, int m, uint64_t seed, char *mag, size_t ml)
{
    switch (eff) {
    case DOCTOR_VISCOUS:
        /* the paper's mu_v, and half of it */
        c->base = BASE_DIR "no-viscous.ini";
        if (m)
            set(c, "plant.muv_pos_nspm=710"), set(c, "plant.muv_neg_nspm=740");
        snprintf(mag, ml, m ? "mu 710/740 N s/m" : "mu 1420/1480 N s/m");
        break;
    case DOCTOR_COULOMB:
        c->base = m ? BASE_DIR "no-coulomb-fc30.ini" : BASE_DIR "no-coulomb.ini";
        if (m)
            set(c, "plant.fc_pos_n=30"), set(c, "plant.fc_neg_n=-29");
        snprintf(mag, ml, m ? "Fc 30/-29 N" : "Fc 61.5/-59.2 N");
        break;
    case DOCTOR_STRIBECK:
        c->base = BASE_DIR "no-stribeck.ini";
        if (m)
            set(c, "plant.fs_pos_n=94.7"), set(c, "plant.fs_neg_n=-109.4");
        snprintf(mag, ml, m ? "Fs 94.7/-109.4 N" : "Fs 78.1/-84.3 N");
        break;
    case DOCTOR_FRICTION_ASYMMETRY:
        /* the paper's asymmetry, and twice its departure from the mirror image */
        c->base = BASE_DIR "no-asymmetry.ini";
        if (m) {
            set(c, "plant.fc_neg_n=-56.9"), set(c, "plant.fs_neg_n=-90.5");
            set(c, "plant.vs_neg_mps=-9.46e-4"), set(c, "plant.muv_neg_nspm=1540");
        }
        snprintf(mag, ml, m ? "2x the paper's" : "the paper's");
        break;
    case DOCTOR_MASS:
        set(c, "plant.mass_kg=%s", m ? "95" : "60");
        snprintf(mag, ml, m ? "95 kg (base 75)" : "60 kg (base 75)");
        break;
    case DOCTOR_COMPLIANCE:
        c->base = BASE_DIR "no-compliance.ini";
        if (m)
            set(c, "plant.c1_per_n=-4.322e-8"), set(c, "plant.c2_m_per_n=5.175e-8");
        snprintf(mag, ml, m ? "half the paper's" : "the paper's");
        break;
    case DOCTOR_BACKLASH:
        set(c, "plant.backlash=on"), set(c, "plant.backlash_m=%s", m ? "6e-6" : "2e-6");
        snprintf(mag, ml, m ? "6 um" : "2 um");
        break;
    case DOCTOR_FEEDBACK_DELAY:
        set(c, "plant.feedback_delay=on"),
            set(c, "plant.scale_delay_s=%s", m ? "2e-3" : "3e-4");
        snprintf(mag, ml, m ? "2 ms" : "0.3 ms");
        break;
    case DOCTOR_COGGING: {
        static const int harm[3] = {6, 4, 8};
        int h = harm[(seed - 1) % 3];
        set(c, "plant.cogging=on"), set(c, "plant.cogging_n=%s", m ? "4" : "1.5");
        set(c, "plant.cogging_per_rev=%d", h);
        set(c, "plant.cogging_phase_rad=%.4f", phase(seed, 0.8));
        snprintf(mag, ml, "%s N, %d/rev", m ? "4" : "1.5", h);
        break;
    }
    case DOCTOR_LEAD_ERROR: {
        double per = (seed - 1) % 3 == 2 ? 0.002 : 0.004;
        set(c, "plant.lead_error=on"), set(c, "plant.lead_error_m=%s", m ? "4e-6" : "1.5e-6");
        set(c, "plant.lead_error_period_m=%g", per);
        set(c, "plant.lead_error_phase_rad=%.4f", phase(seed, 1.2));
        snprintf(mag, ml, "%s um, period %g mm", m ? "4" : "1.5", per * 1e3);
        break;
    }
    case DOCTOR_OFFSET_FORCE:
        set(c, "plant.offset_force=on"), set(c, "plant.offset_force_n=%s", m ? "10" : "3");
        snprintf(mag, ml, m ? "10 N" : "3 N");
        break;
    default:
        return -1;
    }
    return 0;
}

int doccase_single(struct doccase *c, int eff, int m, uint64_t seed)
{
    init(c, eff, seed);
    if (add_effect(c, eff, m, seed, c->magnitude, sizeof c->magnitude) < 0)
        return -1;
    snprintf(c->name, sizeof c->name, "%s-%d-s%llu", doctor_effect_name(eff), m + 1,
             (unsigned long long)seed);
    return 0;
}

void doccase_clean(struct doccase *c, uint64_t seed)
{
    init(c, -1, seed);
    snprintf(c->magnitude, sizeof c->magnitude, "-");
    snprintf(c->name, sizeof c->name, "clean-s%llu", (unsigned long long)seed);
}

void doccase_pair(struct doccase *c, int i, uint64_t seed)
{
    /* Pairs in the same channel (the look-alikes among them) and across channels; both
     * effects at the magnitude between the two of the single cases. */
    static const int pairs[DOCCASE_NPAIRS][2] = {
        {DOCTOR_BACKLASH, DOCTOR_FEEDBACK_DELAY}, {DOCTOR_COGGING, DOCTOR_LEAD_ERROR},
        {DOCTOR_OFFSET_FORCE, DOCTOR_BACKLASH},   {DOCTOR_MASS, DOCTOR_COGGING},
        {DOCTOR_BACKLASH, DOCTOR_COGGING},        {DOCTOR_OFFSET_FORCE, DOCTOR_FEEDBACK_DELAY}};
    init(c, pairs[i][0], seed);
    c->effect2 = pairs[i][1];
    char m1[48], m2[48];
    add_effect(c, pairs[i][0], 0, seed, m1, sizeof m1);
    add_effect(c, pairs[i][1], 1, seed, m2, sizeof m2);
    snprintf(c->magnitude, sizeof c->magnitude, "%.22s + %.22s", m1, m2);
    snprintf(c->name, sizeof c->name, "%s+%s-s%llu", doctor_effect_name(pairs[i][0]),
             doctor_effect_name(pairs[i][1]), (unsigned long long)seed);
}
