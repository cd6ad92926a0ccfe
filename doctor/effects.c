/* The vocabulary: each effect as a parameterised change of a struct plant_params.
 *
 * A candidate is "add" when its switch is off in the model (it is switched on; at
 * z = z0 it changes nothing, so the model without it is nested in the model with it)
 * or "refit" when it is already on (its parameters start at their values). Internal
 * parameters z are SI values in units chosen so that the fit's steps are of order 1:
 *
 *   viscous             mu_pos [, mu_neg]                    unit 100 N s/m
 *   coulomb             Fc_pos [, |Fc_neg|]                  unit 1 N; adding keeps the
 *                       Stribeck excess Fs - Fc (so Fc = 0 is the model without it),
 *                       refitting keeps Fs (the break-away) and moves the level at speed
 *   stribeck            Fs - Fc, |vs| [per direction]        1 N, 1e-4 m/s
 *   friction_asymmetry  the negative branch: |Fc|, |Fs - Fc|, |vs|, mu (those whose
 *                       term is on), starting from the mirror of the positive branch
 *   mass                Ms                                   1 kg
 *   compliance          k, scaling the base's (C1, C2)       0.01; or C2 with C1 = 0
 *                       when the base has no compliance shape (C at the data <= 0);
 *                       C1 and C2 both (1e-9 each) when the data cover a fifth of Lt
 *   backlash            play width                           1e-7 m
 *   feedback_delay      scale delay                          1e-5 s
 *   cogging             (A cos phi, A sin phi), harmonics per revolution chosen by the
 *                       screening                            0.1 N
 *   lead_error          (A cos phi, A sin phi), period chosen by the screening   1e-7 m
 *   offset_force        F                                    0.1 N
 */
#include <math.h>
#include <string.h>

#include "doctor/priv.h"

static const char *const names[DOCTOR_N_EFFECTS] = {
    "viscous",  "coulomb",        "stribeck", "friction_asymmetry", "mass",        "compliance",
    "backlash", "feedback_delay", "cogging",  "lead_error",         "offset_force"};

const char *doctor_effect_name(int effect)
{
    return effect >= 0 && effect < DOCTOR_N_EFFECTS ? names[effect] : "?";
}

int doctor_effect_parse(const char *name)
{
    for (int i = 0; i < DOCTOR_N_EFFECTS; i++)
        if (!strcmp(name, names[i]))
            return i;
    return -1;
}

enum doctor_channel doctor_effect_channel(int effect)
{
    switch (effect) {
    case DOCTOR_COMPLIANCE:
    case DOCTOR_BACKLASH:
    case DOCTOR_FEEDBACK_DELAY:
    case DOCTOR_LEAD_ERROR:
        return DOCTOR_CH_TABLE;
    default:
        return DOCTOR_CH_MOTOR;
    }
}

int doctor_lookalikes(int eff, int *out)
{
    switch (eff) {
    case DOCTOR_COMPLIANCE:
        out[0] = DOCTOR_FEEDBACK_DELAY, out[1] = DOCTOR_BACKLASH;
        return 2;
    case DOCTOR_FEEDBACK_DELAY:
    case DOCTOR_BACKLASH:
        out[0] = DOCTOR_COMPLIANCE;
        return 1;
    case DOCTOR_FRICTION_ASYMMETRY:
        out[0] = DOCTOR_OFFSET_FORCE;
        return 1;
    case DOCTOR_OFFSET_FORCE:
        out[0] = DOCTOR_FRICTION_ASYMMETRY;
        return 1;
    case DOCTOR_LEAD_ERROR:
        out[0] = DOCTOR_COGGING;
        return 1;
    case DOCTOR_COGGING:
        out[0] = DOCTOR_LEAD_ERROR;
        return 1;
    default:
        return 0;
    }
}

int doctor_confounders(int eff, const struct plant_params *p, int *out)
{
    /* Backlash and a scale delay both move the table against the motor where the
     * drive force (and so the wind-up) changes: refit the compliance with them. */
    if ((eff == DOCTOR_BACKLASH || eff == DOCTOR_FEEDBACK_DELAY) && p->compliance) {
        out[0] = DOCTOR_COMPLIANCE;
        return 1;
    }
    return 0;
}

int doctor_signature(int eff)
{
    switch (eff) {
    case DOCTOR_VISCOUS:
    case DOCTOR_STRIBECK:
    case DOCTOR_FRICTION_ASYMMETRY:
        return DOCTOR_VAR_F_VELOCITY;
    case DOCTOR_COULOMB:
    case DOCTOR_OFFSET_FORCE:
        return DOCTOR_VAR_F_DIRECTION;
    case DOCTOR_MASS:
        return DOCTOR_VAR_F_ACCEL;
    case DOCTOR_COGGING:
        return DOCTOR_VAR_F_ANGLE;
    case DOCTOR_COMPLIANCE:
        return DOCTOR_VAR_T_FORCE;
    case DOCTOR_BACKLASH:
        return DOCTOR_VAR_T_REVERSAL;
    case DOCTOR_FEEDBACK_DELAY:
        return DOCTOR_VAR_T_VELOCITY;
    case DOCTOR_LEAD_ERROR:
        return DOCTOR_VAR_T_POS_MOD_LEAD;
    default:
        return DOCTOR_VAR_F_VELOCITY;
    }
}

static void par(struct doctor_cand *k, const char *name, double unit, double value, double zero)
{
    int i = k->np++;
    k->name[i] = name;
    k->unit[i] = unit;
    k->z[i] = value / unit;
    k->z0[i] = zero / unit;
}

/* Compliance of the model at the middle of the data's positions, per unit of k. */
static double comp_at(double c1, double c2, const struct plant_params *p, double x)
{
    return c1 * (p->lt_m - x) + c2;
}

int doctor_cand_setup(struct doctor_cand *k, int eff, const struct plant_params *p,
                      const struct doctor_ctx *c)
{
    memset(k, 0, sizeof *k);
    k->eff = eff;
    k->asym = p->friction_asymmetry;
    bool on;
    switch (eff) {
    case DOCTOR_VISCOUS:
        on = p->viscous;
        par(k, "muv_pos_nspm", 100, on ? p->muv_pos_nspm : 0, on ? p->muv_pos_nspm : 0);
        if (k->asym)
            par(k, "muv_neg_nspm", 100, on ? p->muv_neg_nspm : 0, on ? p->muv_neg_nspm : 0);
        break;
    case DOCTOR_COULOMB:
        on = p->coulomb;
        par(k, "fc_pos_n", 1, on ? p->fc_pos_n : 0, on ? p->fc_pos_n : 0);
        if (k->asym)
            par(k, "fc_neg_n", 1, on ? -p->fc_neg_n : 0, on ? -p->fc_neg_n : 0);
        break;
    case DOCTOR_STRIBECK: {
        on = p->stribeck;
        /* The Stribeck term is the static friction's excess over the Coulomb level at
         * low speed; without a Coulomb level to exceed, a term that decays over a free
         * |vs| would only stand in for the Coulomb friction itself (with |vs| large). */
        if (!p->coulomb)
            return -1;
        double dsp = p->fs_pos_n - p->fc_pos_n, dsn = p->fc_neg_n - p->fs_neg_n;
        par(k, "fs_pos_n", 1, on ? dsp : 0, on ? dsp : 0);
        par(k, "vs_pos_mps", 1e-4, fabs(p->vs_pos_mps), fabs(p->vs_pos_mps));
        if (k->asym) {
            par(k, "fs_neg_n", 1, on ? dsn : 0, on ? dsn : 0);
            par(k, "vs_neg_mps", 1e-4, fabs(p->vs_neg_mps), fabs(p->vs_neg_mps));
        }
        break;
    }
    case DOCTOR_FRICTION_ASYMMETRY: {
        on = p->friction_asymmetry;
        /* Off: the negative branch mirrors the positive one; that is where it starts. */
        double fc = on ? -p->fc_neg_n : p->fc_pos_n;
        double ds = on ? p->fc_neg_n - p->fs_neg_n : p->fs_pos_n - p->fc_pos_n;
        double vs = on ? fabs(p->vs_neg_mps) : fabs(p->vs_pos_mps);
        double mu = on ? p->muv_neg_nspm : p->muv_pos_nspm;
        if (p->coulomb)
            par(k, "fc_neg_n", 1, fc, fc), k->fric_mask |= 1;
        if (p->stribeck) {
            par(k, "fs_neg_n", 1, ds, ds);
            par(k, "vs_neg_mps", 1e-4, vs, vs);
            k->fric_mask |= 2;
        }
        if (p->viscous)
            par(k, "muv_neg_nspm", 100, mu, mu), k->fric_mask |= 4;
        if (!k->np)
            return -1;
        break;
    }
    case DOCTOR_MASS:
        on = true;
        par(k, "mass_kg", 1, p->mass_kg, p->mass_kg);
        break;
    case DOCTOR_COMPLIANCE: {
        on = p->compliance;
        double xm = 0, lo = INFINITY, hi = -INFINITY;
        for (size_t i = 0; i < c->d->n; i++) {
            double x = c->d->x_motor_m[i];
            xm += x, lo = fmin(lo, x), hi = fmax(hi, x);
        }
        xm /= (double)c->d->n;
        k->c1_ref = p->c1_per_n;
        k->c2_ref = p->c2_m_per_n;
        /* Over a fifth of the screw or more the shape along it (C1 against C2) shows in
         * the data: both are fitted, which also repairs a shape of the wrong sign.
         * Over less, only the level is identified: the base's shape is scaled, or, when
         * the base has none, C2 is fitted with C1 = 0. */
        k->comp_two = hi - lo >= 0.2 * p->lt_m;
        k->comp_shape = !k->comp_two && comp_at(p->c1_per_n, p->c2_m_per_n, p, xm) > 0 &&
                        comp_at(p->c1_per_n, p->c2_m_per_n, p, 0) >= 0 &&
                        comp_at(p->c1_per_n, p->c2_m_per_n, p, p->stroke_m) >= 0;
        if (k->comp_two) {
            par(k, "c1_per_n", 1e-9, on ? p->c1_per_n : 0, on ? p->c1_per_n : 0);
            par(k, "c2_m_per_n", 1e-9, on ? p->c2_m_per_n : 0, on ? p->c2_m_per_n : 0);
        } else if (k->comp_shape) {
            par(k, "compliance_scale", 0.01, on ? 1 : 0, on ? 1 : 0);
        } else {
            par(k, "c2_m_per_n", 1e-9, on ? p->c2_m_per_n : 0, on ? p->c2_m_per_n : 0);
        }
        break;
    }
    case DOCTOR_BACKLASH:
        on = p->backlash;
        par(k, "backlash_m", 1e-7, on ? p->backlash_m : 0, on ? p->backlash_m : 0);
        break;
    case DOCTOR_FEEDBACK_DELAY:
        on = p->feedback_delay;
        par(k, "scale_delay_s", 1e-5, on ? p->scale_delay_s : 0, on ? p->scale_delay_s : 0);
        break;
    case DOCTOR_COGGING: {
        on = p->cogging;
        double A = on ? p->cogging_n : 0, ph = p->cogging_phase_rad;
        k->per_rev = (int)p->cogging_per_rev;
        par(k, "cogging_a_n", 0.1, A * cos(ph), A * cos(ph));
        par(k, "cogging_b_n", 0.1, A * sin(ph), A * sin(ph));
        break;
    }
    case DOCTOR_LEAD_ERROR: {
        on = p->lead_error;
        double A = on ? p->lead_error_m : 0, ph = p->lead_error_phase_rad;
        k->period_m = p->lead_error_period_m;
        par(k, "lead_error_a_m", 1e-7, A * cos(ph), A * cos(ph));
        par(k, "lead_error_b_m", 1e-7, A * sin(ph), A * sin(ph));
        break;
    }
    case DOCTOR_OFFSET_FORCE:
        on = p->offset_force;
        par(k, "offset_force_n", 0.1, on ? p->offset_force_n : 0, on ? p->offset_force_n : 0);
        break;
    default:
        return -1;
    }
    k->refit = on;
    return 0;
}

static double pos(double x)
{
    return x > 0 ? x : 0;
}

void doctor_cand_apply(const struct doctor_cand *k, const double *z, struct plant_params *p)
{
    double v[DOC_CAND_MAXP];
    for (int i = 0; i < k->np; i++)
        v[i] = z[i] * k->unit[i];
    switch (k->eff) {
    case DOCTOR_VISCOUS:
        p->viscous = true;
        p->muv_pos_nspm = pos(v[0]);
        if (k->asym)
            p->muv_neg_nspm = pos(v[1]);
        break;
    case DOCTOR_COULOMB:
        if (!k->refit) {
            /* Adding Coulomb friction keeps the Stribeck excess above it. */
            double dsp = p->fs_pos_n - p->fc_pos_n, dsn = p->fs_neg_n - p->fc_neg_n;
            p->coulomb = true;
            p->fc_pos_n = pos(v[0]);
            p->fs_pos_n = p->fc_pos_n + dsp;
            if (k->asym) {
                p->fc_neg_n = -pos(v[1]);
                p->fs_neg_n = p->fc_neg_n + dsn;
            }
        } else if (p->stribeck) {
            /* Refitting the level at speed keeps the break-away force. */
            p->fc_pos_n = fmin(pos(v[0]), p->fs_pos_n);
            if (k->asym)
                p->fc_neg_n = fmax(-pos(v[1]), p->fs_neg_n);
        } else {
            /* Without a Stribeck term the break-away is the Coulomb level itself. */
            p->fc_pos_n = p->fs_pos_n = pos(v[0]);
            if (k->asym)
                p->fc_neg_n = p->fs_neg_n = -pos(v[1]);
        }
        break;
    case DOCTOR_STRIBECK:
        /* |vs| from 0.01 to 100 mm/s: a Stribeck velocity beyond a feed drive's speeds
         * would make the term a second Coulomb level. */
        p->stribeck = true;
        p->fs_pos_n = p->fc_pos_n + pos(v[0]);
        p->vs_pos_mps = fmin(fmax(fabs(v[1]), 1e-5), 0.1);
        if (k->asym) {
            p->fs_neg_n = p->fc_neg_n - pos(v[2]);
            p->vs_neg_mps = -fmin(fmax(fabs(v[3]), 1e-5), 0.1);
        }
        break;
    case DOCTOR_FRICTION_ASYMMETRY: {
        if (!k->refit) {
            p->fc_neg_n = -p->fc_pos_n;
            p->fs_neg_n = -p->fs_pos_n;
            p->vs_neg_mps = -p->vs_pos_mps;
            p->muv_neg_nspm = p->muv_pos_nspm;
        }
        p->friction_asymmetry = true;
        int i = 0;
        double ds = p->fc_neg_n - p->fs_neg_n;
        if (k->fric_mask & 1)
            p->fc_neg_n = -pos(v[i++]);
        if (k->fric_mask & 2) {
            ds = pos(v[i++]);
            p->vs_neg_mps = -fmax(fabs(v[i++]), 1e-5);
        }
        p->fs_neg_n = p->fc_neg_n - ds;
        if (k->fric_mask & 4)
            p->muv_neg_nspm = pos(v[i++]);
        break;
    }
    case DOCTOR_MASS:
        /* Below ~5 kg the integrator's step limit (plant_init) would reject the model. */
        p->mass_kg = fmax(v[0], 5.0);
        break;
    case DOCTOR_COMPLIANCE:
        p->compliance = true;
        if (k->comp_two) {
            p->c1_per_n = v[0];
            p->c2_m_per_n = v[1];
        } else if (k->comp_shape) {
            double s = pos(v[0]);
            p->c1_per_n = k->c1_ref * s;
            p->c2_m_per_n = k->c2_ref * s;
        } else {
            p->c1_per_n = 0;
            p->c2_m_per_n = pos(v[0]);
        }
        break;
    case DOCTOR_BACKLASH:
        p->backlash = true;
        p->backlash_m = pos(v[0]);
        break;
    case DOCTOR_FEEDBACK_DELAY:
        p->feedback_delay = true;
        /* At most the delay line (plant_delay_max_s); 10 kHz frames: 51 ms. */
        p->scale_delay_s = fmin(pos(v[0]), 0.05);
        break;
    case DOCTOR_COGGING:
        p->cogging = true;
        p->cogging_n = hypot(v[0], v[1]);
        p->cogging_phase_rad = atan2(v[1], v[0]);
        p->cogging_per_rev = k->per_rev;
        break;
    case DOCTOR_LEAD_ERROR: {
        p->lead_error = true;
        p->lead_error_period_m = k->period_m;
        double A = hypot(v[0], v[1]);
        /* table = y + A sin(2 pi y / P + phi) must stay monotone: 2 pi A < P. */
        p->lead_error_m = fmin(A, 0.9 * k->period_m / (2 * M_PI));
        p->lead_error_phase_rad = atan2(v[1], v[0]);
        break;
    }
    case DOCTOR_OFFSET_FORCE:
        p->offset_force = true;
        p->offset_force_n = v[0];
        break;
    }
}

/* The key of plant params that holds what z[i] stands for, its value in p. */
static void put(struct doctor_param *o, const char *key, double before, double after, double se)
{
    snprintf(o->key, sizeof o->key, "%s", key);
    o->before = before;
    o->value = after;
    o->se = se;
}

int doctor_cand_report(const struct doctor_cand *k, const struct plant_params *b,
                       const struct plant_params *a, const double *se, struct doctor_param *out)
{
    int n = 0;
    double s0 = se ? se[0] : 0, s1 = se && k->np > 1 ? se[1] : 0;
#define SE(i) (se && (i) < k->np ? se[i] * k->unit[i] : 0)
    switch (k->eff) {
    case DOCTOR_VISCOUS:
        put(&out[n++], "muv_pos_nspm", b->viscous ? b->muv_pos_nspm : 0, a->muv_pos_nspm,
            SE(0));
        if (k->asym)
            put(&out[n++], "muv_neg_nspm", b->viscous ? b->muv_neg_nspm : 0, a->muv_neg_nspm,
                SE(1));
        break;
    case DOCTOR_COULOMB:
        put(&out[n++], "fc_pos_n", b->coulomb ? b->fc_pos_n : 0, a->fc_pos_n, SE(0));
        if (k->asym)
            put(&out[n++], "fc_neg_n", b->coulomb ? b->fc_neg_n : 0, a->fc_neg_n, SE(1));
        if (!k->refit) {
            put(&out[n++], "fs_pos_n", b->fs_pos_n, a->fs_pos_n, SE(0));
            if (k->asym)
                put(&out[n++], "fs_neg_n", b->fs_neg_n, a->fs_neg_n, SE(1));
        }
        break;
    case DOCTOR_STRIBECK:
        put(&out[n++], "fs_pos_n", b->fs_pos_n, a->fs_pos_n, SE(0));
        put(&out[n++], "vs_pos_mps", b->vs_pos_mps, a->vs_pos_mps, SE(1));
        if (k->asym) {
            put(&out[n++], "fs_neg_n", b->fs_neg_n, a->fs_neg_n, SE(2));
            put(&out[n++], "vs_neg_mps", b->vs_neg_mps, a->vs_neg_mps, SE(3));
        }
        break;
    case DOCTOR_FRICTION_ASYMMETRY: {
        int i = 0;
        /* "before": what the model used for the negative direction. */
        bool on = b->friction_asymmetry;
        if (k->fric_mask & 1)
            put(&out[n++], "fc_neg_n", on ? b->fc_neg_n : -b->fc_pos_n, a->fc_neg_n, SE(i)),
                i++;
        if (k->fric_mask & 2) {
            put(&out[n++], "fs_neg_n", on ? b->fs_neg_n : -b->fs_pos_n, a->fs_neg_n, SE(i)),
                i++;
            put(&out[n++], "vs_neg_mps", on ? b->vs_neg_mps : -b->vs_pos_mps, a->vs_neg_mps,
                SE(i)),
                i++;
        }
        if (k->fric_mask & 4)
            put(&out[n++], "muv_neg_nspm", on ? b->muv_neg_nspm : b->muv_pos_nspm,
                a->muv_neg_nspm, SE(i)),
                i++;
        break;
    }
    case DOCTOR_MASS:
        put(&out[n++], "mass_kg", b->mass_kg, a->mass_kg, SE(0));
        break;
    case DOCTOR_COMPLIANCE: {
        if (k->comp_two) {
            put(&out[n++], "c1_per_n", b->compliance ? b->c1_per_n : 0, a->c1_per_n, SE(0));
            put(&out[n++], "c2_m_per_n", b->compliance ? b->c2_m_per_n : 0, a->c2_m_per_n,
                SE(1));
            break;
        }
        double sc = k->comp_shape ? SE(0) : 0;
        put(&out[n++], "c1_per_n", b->compliance ? b->c1_per_n : 0, a->c1_per_n,
            k->comp_shape ? fabs(k->c1_ref) * sc : 0);
        put(&out[n++], "c2_m_per_n", b->compliance ? b->c2_m_per_n : 0, a->c2_m_per_n,
            k->comp_shape ? fabs(k->c2_ref) * sc : SE(0));
        break;
    }
    case DOCTOR_BACKLASH:
        put(&out[n++], "backlash_m", b->backlash ? b->backlash_m : 0, a->backlash_m, SE(0));
        break;
    case DOCTOR_FEEDBACK_DELAY:
        put(&out[n++], "scale_delay_s", b->feedback_delay ? b->scale_delay_s : 0,
            a->scale_delay_s, SE(0));
        break;
    case DOCTOR_COGGING: {
        /* Amplitude and phase from (a, b); first-order error propagation. */
        double A = a->cogging_n, u = k->unit[0];
        double ca = cos(a->cogging_phase_rad), sa = sin(a->cogging_phase_rad);
        double seA = hypot(ca * s0, sa * s1) * u;
        double seP = A > 0 ? hypot(sa * s0, ca * s1) * u / A : 0;
        put(&out[n++], "cogging_n", b->cogging ? b->cogging_n : 0, A, seA);
        put(&out[n++], "cogging_phase_rad", b->cogging_phase_rad, a->cogging_phase_rad, seP);
        put(&out[n++], "cogging_per_rev", (double)b->cogging_per_rev,
            (double)a->cogging_per_rev, 0);
        break;
    }
    case DOCTOR_LEAD_ERROR: {
        double A = a->lead_error_m, u = k->unit[0];
        double ca = cos(a->lead_error_phase_rad), sa = sin(a->lead_error_phase_rad);
        double seA = hypot(ca * s0, sa * s1) * u;
        double seP = A > 0 ? hypot(sa * s0, ca * s1) * u / A : 0;
        put(&out[n++], "lead_error_m", b->lead_error ? b->lead_error_m : 0, A, seA);
        put(&out[n++], "lead_error_phase_rad", b->lead_error_phase_rad, a->lead_error_phase_rad,
            seP);
        put(&out[n++], "lead_error_period_m", b->lead_error_period_m, a->lead_error_period_m,
            0);
        break;
    }
    case DOCTOR_OFFSET_FORCE:
        put(&out[n++], "offset_force_n", b->offset_force ? b->offset_force_n : 0,
            a->offset_force_n, SE(0));
        break;
    }
#undef SE
    return n;
}
