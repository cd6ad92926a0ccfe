/* Plant parameters: defaults (the paper's values), INI load/apply with per-key
 * origins, checks of impossible values, and an exact round-trip writer. */
#include "plant/plant.h"

#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

enum kind { K_DOUBLE, K_BOOL, K_INT };

struct key_desc {
    const char *name;
    const char *section;
    enum kind kind;
    size_t off;
    /* The plausible range (plant_params_plausible): orders of magnitude around any
     * feed drive, so that a typo (1e300, 1e-300) is caught before a run, not as an
     * overflow in the integrator. Unused for booleans. */
    double lo, hi;
    const char *doc; /* unit and meaning, written as the comment above the key */
};

/* One token names the struct field, the INI key (#key) and the enum index, so the
 * table cannot disagree with struct plant_params or enum plant_key. */
#define KEY(kind, key, sec, lo, hi, doc)                                                       \
    [PLANT_KEY_##key] = {#key, sec, kind, offsetof(struct plant_params, key), lo, hi, doc}
#define D(key, sec, lo, hi, doc) KEY(K_DOUBLE, key, sec, lo, hi, doc)
#define B(key, sec, doc) KEY(K_BOOL, key, sec, 0, 0, doc)
#define I(key, sec, lo, hi, doc) KEY(K_INT, key, sec, lo, hi, doc)

static const struct key_desc keys[PLANT_KEY_COUNT] = {
    D(kt_nm_per_v, "drive", 1e-5, 1e2,
      "[N m/V] torque per command volt of the servo drive, Kt (eq. 2)"),
    D(lead_m, "drive", 1e-4, 1,
      "[m] ball-screw lead, Lb (eq. 2; motor position theta Lb / 2 pi)"),
    D(mass_kg, "mechanics", 1e-3, 1e5,
      "[kg] Ms, total table-equivalent mass (eq. 1; not in the paper)"),
    D(stroke_m, "mechanics", 1e-3, 100, "[m] end stops at table position 0 and stroke_m"),
    D(x0_m, "mechanics", 0, 100, "[m] table position at start"),
    B(endstops, "mechanics", "[on/off] hard end stops at 0 and stroke_m"),
    B(coulomb, "friction", "[on/off] the Coulomb term Fc of eq. 3"),
    B(stribeck, "friction", "[on/off] the Stribeck term (Fs - Fc) exp(-|v/vs|) of eq. 3"),
    B(viscous, "friction", "[on/off] the viscous term mu_v v of eq. 3"),
    B(friction_asymmetry, "friction",
      "[on/off] separate negative-direction parameters; off: the negative direction "
      "mirrors the positive one"),
    D(fc_pos_n, "friction", 0, 1e6, "[N] Coulomb friction, positive direction (Table 1)"),
    D(fc_neg_n, "friction", -1e6, 0,
      "[N] Coulomb friction, negative direction (negative, Table 1)"),
    D(fs_pos_n, "friction", 0, 1e6, "[N] break-away friction, positive direction (Table 1)"),
    D(fs_neg_n, "friction", -1e6, 0,
      "[N] break-away friction, negative direction (negative, Table 1)"),
    D(vs_pos_mps, "friction", -10, 10, "[m/s] Stribeck velocity, positive direction (Table 1)"),
    D(vs_neg_mps, "friction", -10, 10,
      "[m/s] Stribeck velocity, negative direction (printed negative; only |vs| is used)"),
    D(muv_pos_nspm, "friction", 0, 1e8,
      "[N s/m] viscous coefficient, positive direction (Table 1)"),
    D(muv_neg_nspm, "friction", 0, 1e8,
      "[N s/m] viscous coefficient, negative direction (Table 1)"),
    B(compliance, "deflection", "[on/off] deflection of coupling and ball screw, eqs. 4-11"),
    D(c1_per_n, "deflection", -1e-3, 1e-3,
      "[1/N = m/N per m] C1 of eq. 9-10, compliance per metre of nut travel (paper prints "
      "s^2)"),
    D(c2_m_per_n, "deflection", -1e-3, 1e-3, "[m/N] C2 of eq. 9, 11 (paper prints s^2/m)"),
    D(lt_m, "deflection", 1e-3, 100, "[m] Lt of eq. 9, travel length"),
    B(quantisation, "encoders", "[on/off] encoder readings in whole counts"),
    I(motor_counts_per_rev, "encoders", 1, 4294967296.0, "[counts/rev] motor encoder, 20 bit"),
    D(scale_res_m, "encoders", 1e-12, 1e-2, "[m] linear-scale resolution"),
    B(backlash, "effects", "[on/off] lost motion between motor and table (play operator)"),
    D(backlash_m, "effects", 0, 1e-2, "[m] width of the play (lost motion at a reversal)"),
    B(cogging, "effects", "[on/off] force ripple periodic in motor angle"),
    D(cogging_n, "effects", 0, 1e6, "[N] cogging force amplitude (table-equivalent)"),
    I(cogging_per_rev, "effects", 1, 1e4, "[1] cogging periods per motor revolution"),
    D(cogging_phase_rad, "effects", -1e3, 1e3, "[rad] cogging phase at motor angle 0"),
    B(lead_error, "effects", "[on/off] table-position error periodic in table position"),
    D(lead_error_m, "effects", 0, 1e-2, "[m] lead-error amplitude"),
    D(lead_error_period_m, "effects", 1e-6, 100, "[m] lead-error period in table position"),
    D(lead_error_phase_rad, "effects", -1e3, 1e3, "[rad] lead-error phase at table position 0"),
    B(offset_force, "effects", "[on/off] constant force on the table (cable drag, tilt)"),
    D(offset_force_n, "effects", -1e6, 1e6, "[N] offset force, opposing +x when positive"),
    B(feedback_delay, "effects", "[on/off] delay of the linear-scale reading"),
    D(scale_delay_s, "effects", 0, 10, "[s] linear-scale delay (at most 510 frame periods)"),
};

static const char *const sections[] = {"drive",      "mechanics", "friction",
                                       "deflection", "encoders",  "effects"};
#define NSECTIONS (sizeof sections / sizeof sections[0])

const char *plant_key_name(enum plant_key k)
{
    return (k >= 0 && k < PLANT_KEY_COUNT) ? keys[k].name : NULL;
}

const char *plant_key_section(enum plant_key k)
{
    return (k >= 0 && k < PLANT_KEY_COUNT) ? keys[k].section : NULL;
}

static int find_key(const char *name)
{
    const struct key_desc *t = keys;
    for (int i = 0; i < PLANT_KEY_COUNT; i++)
        if (!strcmp(t[i].name, name))
            return i;
    return -1;
}

const char *plant_params_origin(const struct plant_params *p, const char *key)
{
    int k = find_key(key);
    return k < 0 ? NULL : p->origin[k];
}

#define FIELD(p, k, type) ((type *)((char *)(p) + keys[k].off))
#define CFIELD(p, k, type) ((const type *)((const char *)(p) + keys[k].off))

int plant_params_default(struct plant_params *p)
{
    memset(p, 0, sizeof *p);
    /* Eq. 2 and section 2.3: Kt = 0.0637 N m/V (10 V = 0.637 N m, the rated torque of
     * the 200 W SGM7J-02A), BNK1004 lead 4 mm, stroke 150 mm. */
    p->kt_nm_per_v = 0.0637;
    p->lead_m = 0.004;
    /* Ms is not in the paper: rotor 64.9 + screw 4.9 + coupling 2.5 + bearings 0.2 +
     * table, nut and blocks 2.5 kg (docs/model.md, "Ms"). */
    p->mass_kg = 75.0;
    p->stroke_m = 0.150;
    p->x0_m = 0.075;
    p->endstops = true;
    /* Table 1, signs as printed. */
    p->coulomb = p->stribeck = p->viscous = p->friction_asymmetry = true;
    p->fc_pos_n = 61.5;
    p->fc_neg_n = -59.2;
    p->fs_pos_n = 78.1;
    p->fs_neg_n = -84.3;
    p->vs_pos_mps = 1.02e-3;
    p->vs_neg_mps = -9.83e-4;
    p->muv_pos_nspm = 1.42e3;
    p->muv_neg_nspm = 1.48e3;
    /* Section 2.3: C1, C2 fitted to Fig. 4; Lt the 150 mm travel. */
    p->compliance = true;
    p->c1_per_n = -8.644e-8;
    p->c2_m_per_n = 1.035e-7;
    p->lt_m = 0.150;
    /* 20-bit motor encoder, 0.1 um Renishaw Tonic scale. */
    p->quantisation = true;
    p->motor_counts_per_rev = 1048576;
    p->scale_res_m = 1e-7;
    /* The discrepancy workflow's effects: present, off, with plausible numbers. */
    p->backlash = false;
    p->backlash_m = 5e-6;
    p->cogging = false;
    p->cogging_n = 2.0;
    p->cogging_per_rev = 6;
    p->cogging_phase_rad = 0.0;
    p->lead_error = false;
    p->lead_error_m = 2e-6;
    p->lead_error_period_m = 0.004;
    p->lead_error_phase_rad = 0.0;
    p->offset_force = false;
    p->offset_force_n = 10.0;
    p->feedback_delay = false;
    p->scale_delay_s = 0.0025;
    for (int k = 0; k < PLANT_KEY_COUNT; k++)
        snprintf(p->origin[k], sizeof p->origin[k], "default");
    return 0;
}

/* Parses the entry en (already found) into key k with conf's typed getters, which
 * produce the standard "origin: [section] key = 'value': ..." message. */
static int set_key(struct plant_params *p, int k, struct conf *c, const struct conf_entry *en,
                   struct hb_err *e)
{
    const struct key_desc *d = &keys[k];
    int rc;
    switch (d->kind) {
    case K_DOUBLE:
        rc = conf_double(c, en->section, en->key, FIELD(p, k, double), e);
        break;
    case K_BOOL:
        rc = conf_bool(c, en->section, en->key, FIELD(p, k, bool), e);
        break;
    case K_INT: {
        long v = 0;
        rc = conf_int(c, en->section, en->key, &v, e);
        if (rc > 0)
            *FIELD(p, k, int64_t) = v;
        break;
    }
    default:
        rc = -EINVAL;
    }
    if (rc < 0)
        return rc;
    snprintf(p->origin[k], sizeof p->origin[k], "%s", en->origin);
    return 0;
}

int plant_params_apply(struct plant_params *p, struct conf *c, const char *section,
                       struct hb_err *e)
{
    for (size_t i = 0; i < c->n; i++) {
        const struct conf_entry *en = &c->v[i];
        if (en->used || strcmp(en->section, section))
            continue;
        int k = find_key(en->key);
        if (k < 0)
            return conf_err(e, -EINVAL, en,
                            "unknown plant parameter (params/paper.ini lists them all)");
        int rc = set_key(p, k, c, en, e);
        if (rc < 0)
            return rc;
    }
    return plant_params_check(p, e);
}

int plant_params_load(struct plant_params *p, const char *path, struct hb_err *e)
{
    plant_params_default(p);
    struct conf c;
    int rc = conf_load(&c, path, e);
    if (rc < 0)
        return rc;
    /* A params file is strict: every key in the section that groups it, so a file
     * reads the same way as paper.ini. */
    for (size_t i = 0; i < c.n; i++) {
        const struct conf_entry *en = &c.v[i];
        int k = find_key(en->key);
        if (k < 0) {
            bool known = false;
            for (size_t s = 0; s < NSECTIONS; s++)
                known |= !strcmp(sections[s], en->section);
            rc = hb_err_set(e, -EINVAL, "%s: unknown key '%s' in section [%s]%s", en->origin,
                             en->key, en->section,
                             known ? ""
                                   : " (params sections: drive mechanics friction "
                                     "deflection encoders effects)");
            goto out;
        }
        if (strcmp(keys[k].section, en->section)) {
            rc = hb_err_set(e, -EINVAL, "%s: key '%s' belongs in section [%s], not [%s]",
                             en->origin, en->key, keys[k].section, en->section);
            goto out;
        }
        rc = set_key(p, k, &c, en, e);
        if (rc < 0)
            goto out;
    }
    rc = plant_params_check(p, e);
out:
    conf_free(&c);
    return rc;
}

/* "origin: [section] key = value: why" for key k of p; returns -EINVAL. */
static int badv(struct hb_err *e, const struct plant_params *p, int k, const char *why)
{
    const struct key_desc *d = &keys[k];
    char val[64];
    switch (d->kind) {
    case K_DOUBLE: {
        /* the shortest %g that reads back as the value: what the user typed */
        double v = *CFIELD(p, k, double);
        for (int digits = 6; digits <= 17; digits++) {
            snprintf(val, sizeof val, "%.*g", digits, v);
            if (strtod(val, NULL) == v)
                break;
        }
        break;
    }
    case K_BOOL:
        snprintf(val, sizeof val, "%s", *CFIELD(p, k, bool) ? "on" : "off");
        break;
    default:
        snprintf(val, sizeof val, "%" PRId64, *CFIELD(p, k, int64_t));
    }
    return hb_err_set(e, -EINVAL, "%s: [%s] %s = %s: %s", p->origin[k], d->section, d->name,
                       val, why);
}

/* Of two keys that break a rule together, the one to name: b when a still has its
 * default and b was set (by a file or --set), else a. */
static int blame(const struct plant_params *p, int a, int b)
{
    return !strcmp(p->origin[a], "default") && strcmp(p->origin[b], "default") ? b : a;
}

int plant_params_check(const struct plant_params *p, struct hb_err *e)
{
    char why[512];
    /* Every double must be finite first: a NaN would pass the comparisons below. */
    for (int k = 0; k < PLANT_KEY_COUNT; k++)
        if (keys[k].kind == K_DOUBLE && !isfinite(*CFIELD(p, k, double)))
            return badv(e, p, k, "not a finite number");
    if (!(p->kt_nm_per_v > 0))
        return badv(e, p, PLANT_KEY_kt_nm_per_v, "must be > 0 (paper: 0.0637)");
    if (!(p->lead_m > 0))
        return badv(e, p, PLANT_KEY_lead_m, "must be > 0 (paper: 0.004)");
    if (!(p->mass_kg > 0))
        return badv(e, p, PLANT_KEY_mass_kg, "must be > 0");
    if (!(p->stroke_m > 0))
        return badv(e, p, PLANT_KEY_stroke_m, "must be > 0 (paper: 0.150)");
    if (!(p->x0_m >= 0 && p->x0_m <= p->stroke_m)) {
        snprintf(why, sizeof why, "must lie on the stroke, 0 .. %g (stroke_m, %s)",
                 p->stroke_m, p->origin[PLANT_KEY_stroke_m]);
        return badv(e, p, PLANT_KEY_x0_m, why);
    }
    /* Eq. 3: friction opposes motion, so the positive-direction forces are >= 0 and the
     * negative-direction ones <= 0 (Table 1 prints them negative). */
    if (!(p->fc_pos_n >= 0))
        return badv(e, p, PLANT_KEY_fc_pos_n, "must be >= 0 (friction opposes +v)");
    if (!(p->fc_neg_n <= 0))
        return badv(e, p, PLANT_KEY_fc_neg_n,
                    "must be <= 0 (negative direction, as Table 1 prints it: -59.2)");
    if (!(p->fs_pos_n >= p->fc_pos_n)) {
        if (blame(p, PLANT_KEY_fs_pos_n, PLANT_KEY_fc_pos_n) == PLANT_KEY_fc_pos_n) {
            snprintf(why, sizeof why, "|Fc| must be <= |Fs| = %g (fs_pos_n, %s)",
                     p->fs_pos_n, p->origin[PLANT_KEY_fs_pos_n]);
            return badv(e, p, PLANT_KEY_fc_pos_n, why);
        }
        snprintf(why, sizeof why, "|Fs| must be >= |Fc| = %g (fc_pos_n, %s)", p->fc_pos_n,
                 p->origin[PLANT_KEY_fc_pos_n]);
        return badv(e, p, PLANT_KEY_fs_pos_n, why);
    }
    if (!(p->fs_neg_n <= p->fc_neg_n)) {
        if (blame(p, PLANT_KEY_fs_neg_n, PLANT_KEY_fc_neg_n) == PLANT_KEY_fc_neg_n) {
            snprintf(why, sizeof why,
                     "|Fc| must be <= |Fs| = %g (fs_neg_n, %s); both negative, as in Table 1",
                     -p->fs_neg_n, p->origin[PLANT_KEY_fs_neg_n]);
            return badv(e, p, PLANT_KEY_fc_neg_n, why);
        }
        snprintf(why, sizeof why,
                 "|Fs| must be >= |Fc| = %g (fc_neg_n, %s); both negative, as in Table 1",
                 -p->fc_neg_n, p->origin[PLANT_KEY_fc_neg_n]);
        return badv(e, p, PLANT_KEY_fs_neg_n, why);
    }
    if (!(p->vs_pos_mps != 0))
        return badv(e, p, PLANT_KEY_vs_pos_mps, "must not be 0 (it divides v in eq. 3)");
    if (!(p->vs_neg_mps != 0))
        return badv(e, p, PLANT_KEY_vs_neg_mps, "must not be 0 (it divides v in eq. 3)");
    if (!(p->muv_pos_nspm >= 0))
        return badv(e, p, PLANT_KEY_muv_pos_nspm, "must be >= 0");
    if (!(p->muv_neg_nspm >= 0))
        return badv(e, p, PLANT_KEY_muv_neg_nspm,
                    "must be >= 0 (Table 1 prints it positive: 1.48e3)");
    if (!(p->lt_m > 0))
        return badv(e, p, PLANT_KEY_lt_m, "must be > 0 (paper: 0.150)");
    if (p->compliance) {
        /* Eq. 9's bracket is a compliance: it may not be negative anywhere on the
         * stroke, and it is linear in x, so the two ends decide. */
        double c0 = p->c1_per_n * (p->lt_m - 0) + p->c2_m_per_n;
        double c1 = p->c1_per_n * (p->lt_m - p->stroke_m) + p->c2_m_per_n;
        if (!(c0 >= 0 && c1 >= 0)) {
            snprintf(why, sizeof why,
                     "gives a negative compliance C1 (Lt - x) + C2 = %.3g m/N at x = %s "
                     "(c2_m_per_n = %g, %s)",
                     c0 < 0 ? c0 : c1, c0 < 0 ? "0" : "stroke_m", p->c2_m_per_n,
                     p->origin[PLANT_KEY_c2_m_per_n]);
            return badv(e, p, PLANT_KEY_c1_per_n, why);
        }
    }
    if (!(p->motor_counts_per_rev > 0))
        return badv(e, p, PLANT_KEY_motor_counts_per_rev, "must be > 0 (SGM7J: 1048576)");
    if (!(p->scale_res_m > 0))
        return badv(e, p, PLANT_KEY_scale_res_m, "must be > 0 (paper: 1e-7)");
    if (!(p->backlash_m >= 0))
        return badv(e, p, PLANT_KEY_backlash_m, "must be >= 0");
    if (!(p->cogging_n >= 0))
        return badv(e, p, PLANT_KEY_cogging_n,
                    "must be >= 0 (use cogging_phase_rad for the sign)");
    if (!(p->cogging_per_rev >= 1))
        return badv(e, p, PLANT_KEY_cogging_per_rev, "must be a whole number >= 1");
    if (!(p->lead_error_m >= 0))
        return badv(e, p, PLANT_KEY_lead_error_m, "must be >= 0 (use the phase for the sign)");
    if (!(p->lead_error_period_m > 0))
        return badv(e, p, PLANT_KEY_lead_error_period_m, "must be > 0");
    if (p->lead_error && !(2 * M_PI * p->lead_error_m < p->lead_error_period_m)) {
        /* table = y + A sin(2 pi y / P + phi) must grow with y, or the table would move
         * backwards while the screw turns forwards. */
        snprintf(why, sizeof why,
                 "2 pi * amplitude must be < the period %g m (lead_error_period_m, %s), "
                 "else the table position is not monotone in the screw position",
                 p->lead_error_period_m, p->origin[PLANT_KEY_lead_error_period_m]);
        return badv(e, p, PLANT_KEY_lead_error_m, why);
    }
    if (!(p->scale_delay_s >= 0))
        return badv(e, p, PLANT_KEY_scale_delay_s, "must be >= 0");
    return 0;
}

int plant_params_plausible(const struct plant_params *p, struct hb_err *e)
{
    for (int k = 0; k < PLANT_KEY_COUNT; k++) {
        const struct key_desc *d = &keys[k];
        double v;
        if (d->kind == K_DOUBLE)
            v = *CFIELD(p, k, double);
        else if (d->kind == K_INT)
            v = (double)*CFIELD(p, k, int64_t);
        else
            continue;
        if (!(v >= d->lo && v <= d->hi)) {
            char why[200];
            snprintf(why, sizeof why, "outside the plausible range %g .. %g for any feed drive",
                     d->lo, d->hi);
            return badv(e, p, k, why);
        }
    }
    return plant_params_check(p, e);
}

int plant_params_write(const struct plant_params *p, FILE *f)
{
    const struct key_desc *t = keys;
    fprintf(f, "; hilbench plant parameters (plant_params_write). SI units; docs/model.md\n"
               "; explains every key. Reads back exactly with plant_params_load.\n");
    for (size_t s = 0; s < NSECTIONS; s++) {
        fprintf(f, "\n[%s]\n", sections[s]);
        for (int k = 0; k < PLANT_KEY_COUNT; k++) {
            if (strcmp(t[k].section, sections[s]))
                continue;
            fprintf(f, "; %s\n", t[k].doc);
            switch (t[k].kind) {
            case K_DOUBLE:
                /* %.17g: 17 significant digits identify every double uniquely, and
                 * strtod rounds the decimal back to the same bits. */
                fprintf(f, "%s = %.17g\n", t[k].name, *CFIELD(p, k, double));
                break;
            case K_BOOL:
                fprintf(f, "%s = %s\n", t[k].name, *CFIELD(p, k, bool) ? "on" : "off");
                break;
            case K_INT:
                fprintf(f, "%s = %" PRId64 "\n", t[k].name, *CFIELD(p, k, int64_t));
                break;
            }
        }
    }
    fflush(f);
    return ferror(f) ? -EIO : 0;
}
