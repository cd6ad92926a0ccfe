/* Initial values for the candidates, from linear regressions that need no replay (or a
 * few): the output-error fits (fit.c) then start near their optimum, which matters for
 * effects whose absence makes the replay diverge far (60 N of Coulomb friction missing
 * moves a 0.1 s window by millimetres).
 *
 * Motor effects: the equation-error balance of eq. 1 over blocks of sliding samples
 * (data.c): the force the model is missing,
 *
 *     e_b = mean over the block of (u - F(x, v)) - Ms (v(kb) - v(ka)) / (kb - ka) dt,
 *
 * is regressed on the derivative of the resisting force F with respect to the
 * candidate's parameters (and on the acceleration for the mass). Nonlinear choices are
 * made on a grid: the Stribeck velocity (0.1 .. 10 mm/s) and the cogging harmonic
 * (1 .. 24 per revolution).
 *
 * Table effects: the table output error of the current model is regressed on what each
 * effect adds to the table position: -f C(x) (compliance), -v (a scale delay),
 * sin/cos of 2 pi x / P (lead error, P a lead or a fraction of one); the backlash
 * width is chosen on a grid of replays.
 */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "doctor/priv.h"

/* Friction of eq. 3 with the switches, as the plant's make_dir builds it. */
struct fric {
    double fc[2], ds[2], ivs[2], mu[2];
    double off;
    bool cog;
    double cog_a, cog_k, cog_ph;
    double ku;
};

static void fric_init(struct fric *f, const struct plant_params *p)
{
    for (int i = 0; i < 2; i++) {
        double fc, fs, vs, mu;
        if (!i)
            fc = p->fc_pos_n, fs = p->fs_pos_n, vs = p->vs_pos_mps, mu = p->muv_pos_nspm;
        else if (p->friction_asymmetry)
            fc = p->fc_neg_n, fs = p->fs_neg_n, vs = p->vs_neg_mps, mu = p->muv_neg_nspm;
        else
            fc = -p->fc_pos_n, fs = -p->fs_pos_n, vs = -p->vs_pos_mps, mu = p->muv_pos_nspm;
        f->fc[i] = p->coulomb ? fc : 0;
        f->ds[i] = p->stribeck ? fs - fc : 0;
        f->mu[i] = p->viscous ? mu : 0;
        f->ivs[i] = 1 / fabs(vs);
    }
    f->off = p->offset_force ? p->offset_force_n : 0;
    f->cog = p->cogging;
    f->cog_a = p->cogging_n;
    f->cog_k = 2 * M_PI * (double)p->cogging_per_rev / p->lead_m;
    f->cog_ph = p->cogging_phase_rad;
    f->ku = p->kt_nm_per_v * 2 * M_PI / p->lead_m;
}

/* The resisting force of eq. 1: friction plus offset minus cogging. */
static inline double resist(const struct fric *f, double x, double v)
{
    int i = v < 0;
    double F = f->fc[i] + f->mu[i] * v;
    if (f->ds[i] != 0)
        F += f->ds[i] * exp(-fabs(v) * f->ivs[i]);
    F += f->off;
    if (f->cog)
        F -= f->cog_a * sin(f->cog_k * x + f->cog_ph);
    return F;
}

void doctor_force_residual(const struct doctor_ctx *c, const struct plant_params *p,
                           double *out)
{
    struct fric f;
    fric_init(&f, p);
    const double T = c->d->dt_s;
    for (size_t b = 0; b < c->nb; b++) {
        const struct doctor_block *bl = &c->b[b];
        double s = 0;
        for (size_t k = bl->ka; k < bl->kb; k++)
            s += f.ku * c->d->u_v[k] - resist(&f, c->xmid[k], c->vmid[k]);
        double nb = (double)(bl->kb - bl->ka);
        out[b] = s / nb - p->mass_kg * (c->v[bl->kb] - c->v[bl->ka]) / (nb * T);
    }
}

/* ---------------------------------------------------------------------------------- */
/* Small linear least squares                                                         */
/* ---------------------------------------------------------------------------------- */

#define LS_MAX 8

/* Accumulates the normal equations of y ~ X beta, X with m columns. */
struct ls {
    int m;
    double A[LS_MAX][LS_MAX], b[LS_MAX], yy;
    double n;
};

static void ls_addw(struct ls *l, const double *x, double y, double w)
{
    for (int i = 0; i < l->m; i++) {
        for (int j = 0; j < l->m; j++)
            l->A[i][j] += w * x[i] * x[j];
        l->b[i] += w * x[i] * y;
    }
    l->yy += w * y * y;
    l->n++;
}

static void ls_add(struct ls *l, const double *x, double y)
{
    ls_addw(l, x, y, 1);
}

/* A block's weight in the regressions: the Winsorising weight of the step's
 * equation-error test (run.c), so that the starting values minimise the same force
 * balance that test scores, and a few blocks where the model fails far worse than
 * elsewhere (a stick-slip burst the velocity fit cannot follow) cannot pull them. */
static double blkw(const struct doctor_ctx *c, size_t b)
{
    return c->eqw ? c->eqw[b] : 1;
}

/* Solves (Gauss-Jordan with a tiny ridge); returns the residual sum of squares. */
static double ls_solve(const struct ls *l, double *beta)
{
    int m = l->m;
    double A[LS_MAX][LS_MAX + 1];
    for (int i = 0; i < m; i++) {
        for (int j = 0; j < m; j++)
            A[i][j] = l->A[i][j];
        A[i][i] += 1e-12 * (l->A[i][i] + 1e-300);
        A[i][m] = l->b[i];
    }
    for (int c = 0; c < m; c++) {
        int piv = c;
        for (int r = c + 1; r < m; r++)
            if (fabs(A[r][c]) > fabs(A[piv][c]))
                piv = r;
        for (int j = 0; j <= m; j++) {
            double t = A[c][j];
            A[c][j] = A[piv][j];
            A[piv][j] = t;
        }
        if (A[c][c] == 0) {
            for (int i = 0; i < m; i++)
                beta[i] = 0;
            return l->yy;
        }
        for (int r = 0; r < m; r++) {
            if (r == c)
                continue;
            double q = A[r][c] / A[c][c];
            for (int j = c; j <= m; j++)
                A[r][j] -= q * A[c][j];
        }
    }
    double rss = l->yy;
    for (int i = 0; i < m; i++) {
        beta[i] = A[i][m] / A[i][i];
        rss -= beta[i] * l->b[i];
    }
    return rss;
}

/* ---------------------------------------------------------------------------------- */
/* Motor effects                                                                      */
/* ---------------------------------------------------------------------------------- */

/* Column function: the derivative of the resisting force (or, for the mass, the
 * block's acceleration) for parameter j of a candidate at (x, v). */
typedef void (*colfn)(const struct doctor_cand *k, const struct fric *f, double x, double v,
                      double aux, double *col);

/* Regresses the force residual on a candidate's columns (block means). beta in SI. */
static double regress_blocks(const struct doctor_ctx *c, const double *e, int m, colfn fn,
                             const struct doctor_cand *k, const struct fric *f, double aux,
                             double *beta, int dir_only)
{
    struct ls l;
    memset(&l, 0, sizeof l);
    l.m = m;
    double col[LS_MAX], acc[LS_MAX];
    const double T = c->d->dt_s;
    for (size_t b = 0; b < c->nb; b++) {
        const struct doctor_block *bl = &c->b[b];
        if (dir_only && bl->dir != dir_only)
            continue;
        for (int j = 0; j < m; j++)
            acc[j] = 0;
        double nb = (double)(bl->kb - bl->ka);
        if (k->eff == DOCTOR_MASS) {
            acc[0] = (c->v[bl->kb] - c->v[bl->ka]) / (nb * T);
        } else {
            for (size_t i = bl->ka; i < bl->kb; i++) {
                fn(k, f, c->xmid[i], c->vmid[i], aux, col);
                for (int j = 0; j < m; j++)
                    acc[j] += col[j] / nb;
            }
        }
        ls_addw(&l, acc, e[b], blkw(c, b));
    }
    if (l.n < m + 2) {
        for (int j = 0; j < m; j++)
            beta[j] = 0;
        return l.yy;
    }
    return ls_solve(&l, beta);
}

static void col_viscous(const struct doctor_cand *k, const struct fric *f, double x, double v,
                        double aux, double *col)
{
    (void)f, (void)x, (void)aux;
    if (k->asym)
        col[0] = v >= 0 ? v : 0, col[1] = v < 0 ? v : 0;
    else
        col[0] = v;
}

static void col_coulomb(const struct doctor_cand *k, const struct fric *f, double x, double v,
                        double aux, double *col)
{
    (void)x, (void)aux;
    int i = v < 0;
    /* Adding keeps the Stribeck excess (a constant per direction); refitting keeps the
     * break-away (the level at speed moves, the excess shrinks by as much). */
    double g = k->refit && f->ds[i] != 0 ? 1 - exp(-fabs(v) * f->ivs[i]) : 1;
    double s = i ? -1 : 1;
    if (k->asym)
        col[0] = i ? 0 : g, col[1] = i ? -g : 0; /* z1 is |Fc_neg| */
    else
        col[0] = s * g;
}

static void col_offset(const struct doctor_cand *k, const struct fric *f, double x, double v,
                       double aux, double *col)
{
    (void)k, (void)f, (void)x, (void)v, (void)aux;
    col[0] = 1;
}

/* The negative branch of eq. 3 linearised in |Fc|, |Fs - Fc|, |vs|, mu at k's z. */
static void col_asym(const struct doctor_cand *k, const struct fric *f, double x, double v,
                     double aux, double *col)
{
    (void)f, (void)x, (void)aux;
    int j = 0;
    bool neg = v < 0;
    double ds = 0, vs = 1;
    if (k->fric_mask & 2) {
        int o = (k->fric_mask & 1) ? 1 : 0;
        ds = k->z[o] * k->unit[o];
        vs = k->z[o + 1] * k->unit[o + 1];
    }
    if (k->fric_mask & 1)
        col[j++] = neg ? -1 : 0;
    if (k->fric_mask & 2) {
        double g = exp(-fabs(v) / vs);
        col[j++] = neg ? -g : 0;
        col[j++] = neg ? -ds * fabs(v) / (vs * vs) * g : 0;
    }
    if (k->fric_mask & 4)
        col[j++] = neg ? v : 0;
}

/* Cogging columns for harmonic m: -sin, -cos of m theta, theta the motor angle. */
static double regress_cogging(const struct doctor_ctx *c, const double *e, int m, double *beta)
{
    struct ls l;
    memset(&l, 0, sizeof l);
    l.m = 2;
    double kx = 2 * M_PI * m / c->lead_m;
    for (size_t b = 0; b < c->nb; b++) {
        const struct doctor_block *bl = &c->b[b];
        double acc[2] = {0, 0}, nb = (double)(bl->kb - bl->ka);
        for (size_t i = bl->ka; i < bl->kb; i++) {
            double th = kx * c->xmid[i];
            acc[0] -= sin(th) / nb;
            acc[1] -= cos(th) / nb;
        }
        ls_addw(&l, acc, e[b], blkw(c, b));
    }
    return ls_solve(&l, beta);
}

static int init_motor(struct doctor_ctx *c, const struct plant_params *p, struct doctor_cand *k)
{
    if (c->nb < 20)
        return 0; /* too little sliding to regress: the fit starts where it is */
    double *e = malloc(c->nb * sizeof *e);
    if (!e)
        return -ENOMEM;
    doctor_force_residual(c, p, e);
    struct fric f;
    fric_init(&f, p);
    double beta[LS_MAX];
    switch (k->eff) {
    case DOCTOR_VISCOUS:
        regress_blocks(c, e, k->np, col_viscous, k, &f, 0, beta, 0);
        for (int j = 0; j < k->np; j++)
            k->z[j] += beta[j] / k->unit[j];
        break;
    case DOCTOR_COULOMB:
        regress_blocks(c, e, k->np, col_coulomb, k, &f, 0, beta, 0);
        for (int j = 0; j < k->np; j++)
            k->z[j] += beta[j] / k->unit[j];
        break;
    case DOCTOR_STRIBECK: {
        /* Per direction (or mirrored): the best |vs| on a grid, then the amplitude. The
         * current amplitude is part of the model's residual already; the regression
         * gives the amplitude change at each vs, the grid point that explains most
         * wins. */
        int nd = k->asym ? 2 : 1;
        for (int d = 0; d < nd; d++) {
            double best = INFINITY, bvs = k->z[2 * d + 1] * k->unit[2 * d + 1], bamp = 0;
            for (int g = 0; g <= 20; g++) {
                double vs = 1e-4 * pow(10, g / 10.0); /* 0.1 .. 10 mm/s */
                double b1[1];
                /* Residual with the current Stribeck term of this direction removed,
                 * so that the grid compares whole terms. */
                struct ls l;
                memset(&l, 0, sizeof l);
                l.m = 1;
                for (size_t b = 0; b < c->nb; b++) {
                    const struct doctor_block *bl = &c->b[b];
                    int bi = bl->dir < 0;
                    if (k->asym && bi != d)
                        continue;
                    double acc = 0, cur = 0, nb = (double)(bl->kb - bl->ka);
                    for (size_t i = bl->ka; i < bl->kb; i++) {
                        double v = c->vmid[i];
                        double gg = exp(-fabs(v) / vs);
                        acc += (bi ? -gg : gg) / nb;
                        if (f.ds[bi] != 0)
                            cur += f.ds[bi] * exp(-fabs(v) * f.ivs[bi]) / nb;
                    }
                    double col = acc;
                    ls_addw(&l, &col, e[b] + cur, blkw(c, b));
                }
                if (l.n < 3)
                    continue;
                double rss = ls_solve(&l, b1);
                if (rss < best && b1[0] >= 0)
                    best = rss, bvs = vs, bamp = b1[0];
            }
            if (isfinite(best)) {
                k->z[2 * d] = bamp / k->unit[2 * d];
                k->z[2 * d + 1] = bvs / k->unit[2 * d + 1];
            }
        }
        break;
    }
    case DOCTOR_FRICTION_ASYMMETRY:
        regress_blocks(c, e, k->np, col_asym, k, &f, 0, beta, -1);
        for (int j = 0; j < k->np; j++)
            k->z[j] += beta[j] / k->unit[j];
        /* keep |vs| in a sane range: the linearisation may overshoot */
        if (k->fric_mask & 2) {
            int o = (k->fric_mask & 1) ? 1 : 0;
            double vs = k->z[o + 1] * k->unit[o + 1];
            if (!(vs > 1e-5 && vs < 2e-2))
                k->z[o + 1] = fmin(fmax(fabs(vs), 1e-5), 2e-2) / k->unit[o + 1];
        }
        break;
    case DOCTOR_MASS: /* regress_blocks uses the block's acceleration as the column */
        regress_blocks(c, e, 1, col_offset, k, &f, 0, beta, 0);
        k->z[0] += beta[0] / k->unit[0];
        break;
    case DOCTOR_OFFSET_FORCE:
        regress_blocks(c, e, 1, col_offset, k, &f, 0, beta, 0);
        k->z[0] += beta[0] / k->unit[0];
        break;
    case DOCTOR_COGGING: {
        /* The harmonic that explains most; with cogging on, its current harmonic is
         * refit (a second harmonic would be another effect). The current ripple is
         * added back so that the regression sees the whole term. */
        double *e2 = malloc(c->nb * sizeof *e2);
        if (!e2) {
            free(e);
            return -ENOMEM;
        }
        struct plant_params q = *p;
        q.cogging = false;
        doctor_force_residual(c, &q, e2);
        int lo = k->refit ? k->per_rev : 1, hi = k->refit ? k->per_rev : 24;
        double best = INFINITY;
        for (int m = lo; m <= hi; m++) {
            double rss = regress_cogging(c, e2, m, beta);
            if (rss < best) {
                best = rss;
                k->per_rev = m;
                k->z[0] = beta[0] / k->unit[0];
                k->z[1] = beta[1] / k->unit[1];
            }
        }
        free(e2);
        break;
    }
    default:
        break;
    }
    free(e);
    return 0;
}

/* ---------------------------------------------------------------------------------- */
/* Table effects                                                                      */
/* ---------------------------------------------------------------------------------- */

/* Regression of the table error r (per sample, NaN outside the windows) on m columns
 * with the mean removed (the scale offset is a nuisance). */
struct tcols {
    int m;
    double (*fn)(const struct doctor_ctx *c, const struct plant_params *p, size_t k, int j,
                 double aux);
    double aux;
};

static double regress_table(const struct doctor_ctx *c, const struct plant_params *p,
                            const double *r, const struct tcols *tc, double *beta)
{
    /* Two passes: means, then centred normal equations. */
    int m = tc->m;
    double mx[LS_MAX] = {0}, my = 0, cnt = 0;
    for (size_t k = 0; k < c->d->n; k++) {
        if (isnan(r[k]))
            continue;
        for (int j = 0; j < m; j++)
            mx[j] += tc->fn(c, p, k, j, tc->aux);
        my += r[k];
        cnt++;
    }
    if (cnt < 10)
        return INFINITY;
    for (int j = 0; j < m; j++)
        mx[j] /= cnt;
    my /= cnt;
    struct ls l;
    memset(&l, 0, sizeof l);
    l.m = m;
    double x[LS_MAX];
    for (size_t k = 0; k < c->d->n; k++) {
        if (isnan(r[k]))
            continue;
        for (int j = 0; j < m; j++)
            x[j] = tc->fn(c, p, k, j, tc->aux) - mx[j];
        ls_add(&l, x, r[k] - my);
    }
    return ls_solve(&l, beta);
}

/* The force that winds the screw at sample k (frame k-1's command). */
static double wind(const struct doctor_ctx *c, const struct plant_params *p, size_t k)
{
    double u = k ? c->d->u_v[k - 1] : 0;
    double f = p->kt_nm_per_v * 2 * M_PI / p->lead_m * u;
    if (p->cogging)
        f += p->cogging_n *
             sin(2 * M_PI * (double)p->cogging_per_rev * c->d->x_motor_m[k] / p->lead_m +
                 p->cogging_phase_rad);
    return f;
}

static double tc_comp_shape(const struct doctor_ctx *c, const struct plant_params *p, size_t k,
                            int j, double aux)
{
    (void)j, (void)aux;
    /* d x_table / d k for C = k (C1 (Lt - x) + C2) */
    double x = c->d->x_motor_m[k];
    return -wind(c, p, k) * (p->c1_per_n * (p->lt_m - x) + p->c2_m_per_n);
}

static double tc_comp_flat(const struct doctor_ctx *c, const struct plant_params *p, size_t k,
                           int j, double aux)
{
    (void)j, (void)aux;
    return -wind(c, p, k);
}

static double tc_comp_two(const struct doctor_ctx *c, const struct plant_params *p, size_t k,
                          int j, double aux)
{
    (void)aux;
    /* d x_table / d C1 and d C2 */
    double f = wind(c, p, k);
    return j == 0 ? -f * (p->lt_m - c->d->x_motor_m[k]) : -f;
}

static double tc_delay(const struct doctor_ctx *c, const struct plant_params *p, size_t k,
                       int j, double aux)
{
    (void)p, (void)j, (void)aux;
    return -c->v[k];
}

static double tc_lead(const struct doctor_ctx *c, const struct plant_params *p, size_t k, int j,
                      double aux)
{
    (void)p;
    double th = 2 * M_PI * c->d->x_motor_m[k] / aux;
    return j ? cos(th) : sin(th);
}

static int init_table(struct doctor_ctx *c, const struct plant_params *p, struct doctor_cand *k)
{
    size_t n = c->d->n;
    double *r = malloc(n * sizeof *r);
    if (!r)
        return -ENOMEM;
    int rc = doctor_replay(c, p, DOC_SEL_ALL, DOC_CH_T, NULL, NULL, NULL, r);
    if (rc < 0)
        goto out;
    double beta[LS_MAX];
    switch (k->eff) {
    case DOCTOR_COMPLIANCE: {
        if (k->comp_two) {
            /* what the current compliance leaves, regressed on the two columns; the
             * columns need no current values (they are linear in C1, C2) */
            struct tcols tc = {2, tc_comp_two, 0};
            if (isfinite(regress_table(c, p, r, &tc, beta)))
                for (int j = 0; j < 2; j++)
                    k->z[j] += beta[j] / k->unit[j];
            break;
        }
        struct plant_params ref = *p;
        ref.c1_per_n = k->c1_ref, ref.c2_m_per_n = k->c2_ref;
        struct tcols tc = {1, k->comp_shape ? tc_comp_shape : tc_comp_flat, 0};
        if (isfinite(regress_table(c, &ref, r, &tc, beta))) {
            /* the columns are per unit of the scale (shape) or of C2 */
            double dz = beta[0] / k->unit[0];
            k->z[0] = fmax(0, k->z[0] + dz);
        }
        break;
    }
    case DOCTOR_FEEDBACK_DELAY: {
        struct tcols tc = {1, tc_delay, 0};
        if (isfinite(regress_table(c, p, r, &tc, beta)))
            k->z[0] = fmax(0, k->z[0] + beta[0] / k->unit[0]);
        break;
    }
    case DOCTOR_LEAD_ERROR: {
        /* The period: a lead, a fraction of one, or two (a lead error is periodic in
         * the screw's turns). With the effect on, its period is refit. */
        double L = p->lead_m;
        double periods[] = {L, L / 2, L / 3, L / 4, 2 * L};
        int np = k->refit ? 1 : 5;
        if (k->refit)
            periods[0] = k->period_m;
        double best = INFINITY;
        double a0 = k->z[0] * k->unit[0], b0 = k->z[1] * k->unit[1];
        for (int i = 0; i < np; i++) {
            struct tcols tc = {2, tc_lead, periods[i]};
            double rss = regress_table(c, p, r, &tc, beta);
            if (rss < best) {
                best = rss;
                k->period_m = periods[i];
                double add = k->refit ? 1 : 0;
                k->z[0] = (add * a0 + beta[0]) / k->unit[0];
                k->z[1] = (add * b0 + beta[1]) / k->unit[1];
            }
        }
        break;
    }
    case DOCTOR_BACKLASH: {
        if (k->refit)
            break;
        /* A grid of widths, 0.25 .. 64 um in factors of 2, each a replay of the table
         * channel; the fit refines within a factor of 2. */
        double *rr = malloc(2 * c->nres * sizeof *rr);
        if (!rr) {
            rc = -ENOMEM;
            goto out;
        }
        double best = INFINITY, bz = 0;
        for (int g = 0; g <= 8; g++) {
            double b = 0.25e-6 * pow(2, g);
            double z = b / k->unit[0];
            struct plant_params q = *p;
            doctor_cand_apply(k, &z, &q);
            if (doctor_replay(c, &q, DOC_SEL_ALL, DOC_CH_T, rr, NULL, NULL, NULL) < 0)
                continue;
            double chi = 0;
            for (size_t i = 0; i < c->nres; i++)
                chi += rr[i] * rr[i];
            if (chi < best)
                best = chi, bz = z;
        }
        free(rr);
        k->z[0] = bz;
        break;
    }
    default:
        break;
    }
out:
    free(r);
    return rc;
}

int doctor_screen_init(struct doctor_ctx *c, const struct plant_params *p,
                       struct doctor_cand *k)
{
    double z[DOC_CAND_MAXP];
    memcpy(z, k->z, sizeof z);
    int rc = doctor_effect_channel(k->eff) == DOCTOR_CH_TABLE ? init_table(c, p, k)
                                                              : init_motor(c, p, k);
    if (rc < 0)
        return rc;
    /* A regression can land where the plant refuses to integrate (a steep Stribeck
     * slope: plant_init's step limit): then the fit starts where the candidate was. */
    struct plant_params q = *p;
    doctor_cand_apply(k, k->z, &q);
    doctor_replay_params(&q);
    static _Thread_local struct plant probe;
    if (plant_init(&probe, &q, c->dt_plant, NULL) < 0)
        memcpy(k->z, z, sizeof z);
    return 0;
}

/* ---------------------------------------------------------------------------------- */
/* A candidate with the effects it is refit with                                      */
/* ---------------------------------------------------------------------------------- */

/* The effects whose force is linear in their parameters: their columns over block bl
 * (the block means of d F / d theta; for the mass, the block's acceleration), in the
 * convention of regress_blocks. Returns the count, 0 for an effect that is not linear. */
static int lin_cols(const struct doctor_ctx *c, const struct doctor_cand *k,
                    const struct fric *f, const struct doctor_block *bl, double *acc)
{
    colfn fn;
    switch (k->eff) {
    case DOCTOR_VISCOUS:
        fn = col_viscous;
        break;
    case DOCTOR_COULOMB:
        fn = col_coulomb;
        break;
    case DOCTOR_OFFSET_FORCE:
        fn = col_offset;
        break;
    case DOCTOR_MASS: {
        double nb = (double)(bl->kb - bl->ka);
        acc[0] = (c->v[bl->kb] - c->v[bl->ka]) / (nb * c->d->dt_s);
        return 1;
    }
    default:
        return 0;
    }
    double col[LS_MAX], nb = (double)(bl->kb - bl->ka);
    for (int j = 0; j < k->np; j++)
        acc[j] = 0;
    for (size_t i = bl->ka; i < bl->kb; i++) {
        fn(k, f, c->xmid[i], c->vmid[i], 0, col);
        for (int j = 0; j < k->np; j++)
            acc[j] += col[j] / nb;
    }
    return k->np;
}

int doctor_screen_init_set(struct doctor_ctx *c, const struct plant_params *p,
                           struct doctor_cand *ks, int nk)
{
    /* Only a set with two or more linear motor effects gains from a joint step: one
     * alone has had its own regression. */
    int nlin = 0, m = 0;
    double acc[LS_MAX];
    struct fric f;
    struct plant_params q = *p;
    for (int i = 0; i < nk; i++)
        doctor_cand_apply(&ks[i], ks[i].z, &q);
    fric_init(&f, &q);
    for (int i = 0; i < nk; i++) {
        if (doctor_effect_channel(ks[i].eff) != DOCTOR_CH_MOTOR || c->nb == 0)
            continue;
        int n = lin_cols(c, &ks[i], &f, &c->b[0], acc);
        if (n > 0)
            nlin++, m += n;
    }
    if (nlin < 2 || m > LS_MAX || c->nb < 20)
        return 0;
    double *e = malloc(c->nb * sizeof *e);
    if (!e)
        return -ENOMEM;
    /* The force the set's current values still leave, regressed on all their columns
     * at once: a term that soaked up another's force while that one was missing (a
     * viscous coefficient standing in for Coulomb friction) gives it back. */
    doctor_force_residual(c, &q, e);
    struct ls l;
    memset(&l, 0, sizeof l);
    l.m = m;
    for (size_t b = 0; b < c->nb; b++) {
        int j = 0;
        for (int i = 0; i < nk; i++)
            if (doctor_effect_channel(ks[i].eff) == DOCTOR_CH_MOTOR)
                j += lin_cols(c, &ks[i], &f, &c->b[b], acc + j);
        ls_addw(&l, acc, e[b], blkw(c, b));
    }
    double beta[LS_MAX];
    ls_solve(&l, beta);
    free(e);
    double zs[DOC_FIT_MAXB][DOC_CAND_MAXP];
    int j = 0;
    for (int i = 0; i < nk; i++) {
        memcpy(zs[i], ks[i].z, sizeof zs[i]);
        if (doctor_effect_channel(ks[i].eff) != DOCTOR_CH_MOTOR)
            continue;
        int n = lin_cols(c, &ks[i], &f, &c->b[0], acc);
        for (int t = 0; t < n; t++)
            ks[i].z[t] += beta[j + t] / ks[i].unit[t];
        j += n;
    }
    /* as doctor_screen_init: a start the plant refuses falls back */
    q = *p;
    for (int i = 0; i < nk; i++)
        doctor_cand_apply(&ks[i], ks[i].z, &q);
    doctor_replay_params(&q);
    static _Thread_local struct plant probe;
    if (plant_init(&probe, &q, c->dt_plant, NULL) < 0)
        for (int i = 0; i < nk; i++)
            memcpy(ks[i].z, zs[i], sizeof zs[i]);
    return 0;
}
