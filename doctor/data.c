/* The measured data: loading and checking, and what the analysis derives from it once
 * (velocity and acceleration of the motor, the re-initialisation windows, the blocks of
 * the equation-error balance, the measurement noise). */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "common/csv.h"
#include "doctor/priv.h"

/* Fewer samples than this cannot hold a window and its statistics. */
#define MIN_SAMPLES 1000

/* Savitzky-Golay half-width for the motor velocity and acceleration: +-1 ms at 10 kHz.
 * A quadratic fit over 21 samples; its velocity noise is sigma / (dt sqrt(770)). */
#define SG_H 10

void doctor_data_free(struct doctor_data *d)
{
    free(d->u_v);
    free(d->x_motor_m);
    free(d->x_table_m);
    free(d->x_ref_m);
    free(d->line);
    memset(d, 0, sizeof *d);
}

static int alloc_data(struct doctor_data *d, size_t n, bool ref)
{
    memset(d, 0, sizeof *d);
    d->n = n;
    d->u_v = malloc(n * sizeof *d->u_v);
    d->x_motor_m = malloc(n * sizeof *d->x_motor_m);
    d->x_table_m = malloc(n * sizeof *d->x_table_m);
    d->x_ref_m = ref ? malloc(n * sizeof *d->x_ref_m) : NULL;
    d->line = malloc(n * sizeof *d->line);
    if (!d->u_v || !d->x_motor_m || !d->x_table_m || (ref && !d->x_ref_m) || !d->line) {
        doctor_data_free(d);
        return -ENOMEM;
    }
    return 0;
}

/* Values must be finite; the sampling long enough. */
static int check_data(const struct doctor_data *d, const char *where, struct hil_err *e)
{
    if (d->n < MIN_SAMPLES)
        return hil_err_set(e, -EINVAL,
                           "%s: %zu samples; the analysis needs at least %d (0.1 s at 10 kHz)",
                           where, d->n, MIN_SAMPLES);
    if (!(d->dt_s > 0 && isfinite(d->dt_s)))
        return hil_err_set(e, -EINVAL, "%s: sample period %g s: must be positive", where,
                           d->dt_s);
    const char *names[] = {"u_V", "x_motor_m", "x_table_m", "x_ref_m"};
    const double *cols[] = {d->u_v, d->x_motor_m, d->x_table_m, d->x_ref_m};
    for (int c = 0; c < 4; c++) {
        if (!cols[c])
            continue;
        for (size_t k = 0; k < d->n; k++)
            if (!isfinite(cols[c][k]))
                return hil_err_set(e, -EINVAL, "%s:%ld: column %s: %g is not a finite number",
                                   where, d->line[k], names[c], cols[c][k]);
    }
    return 0;
}

int doctor_data_load_csv(struct doctor_data *d, const char *path, struct hil_err *e)
{
    struct csv t;
    int rc = csv_load(&t, path, e);
    if (rc < 0)
        return rc;
    static const char *const req[] = {"t_s", "u_V", "x_motor_m", "x_table_m", NULL};
    double step;
    int it = csv_col(&t, "t_s");
    if ((rc = csv_require(&t, req, e)) < 0 || (rc = csv_uniform(&t, it, &step, e)) < 0)
        goto out;
    int iu = csv_col(&t, "u_V"), im = csv_col(&t, "x_motor_m"), ix = csv_col(&t, "x_table_m");
    int ir = csv_col(&t, "x_ref_m");
    if ((rc = alloc_data(d, t.nrows, ir >= 0)) < 0) {
        hil_err_set(e, rc, "out of memory for %zu rows", t.nrows);
        goto out;
    }
    d->dt_s = step;
    d->t0_s = t.nrows ? csv_at(&t, 0, it) : 0;
    snprintf(d->source, sizeof d->source, "%s", path);
    for (size_t k = 0; k < t.nrows; k++) {
        d->u_v[k] = csv_at(&t, k, iu);
        d->x_motor_m[k] = csv_at(&t, k, im);
        d->x_table_m[k] = csv_at(&t, k, ix);
        if (ir >= 0)
            d->x_ref_m[k] = csv_at(&t, k, ir);
        d->line[k] = t.line[k];
    }
    if ((rc = check_data(d, path, e)) < 0)
        doctor_data_free(d);
out:
    csv_free(&t);
    return rc;
}

int doctor_data_set(struct doctor_data *d, size_t n, double dt_s, const double *u_v,
                    const double *x_motor_m, const double *x_table_m, const double *x_ref_m,
                    const long *line, const char *source, struct hil_err *e)
{
    if (alloc_data(d, n, x_ref_m != NULL) < 0)
        return hil_err_set(e, -ENOMEM, "out of memory for %zu samples", n);
    d->dt_s = dt_s;
    snprintf(d->source, sizeof d->source, "%s", source ? source : "data");
    memcpy(d->u_v, u_v, n * sizeof *u_v);
    memcpy(d->x_motor_m, x_motor_m, n * sizeof *x_motor_m);
    memcpy(d->x_table_m, x_table_m, n * sizeof *x_table_m);
    if (x_ref_m)
        memcpy(d->x_ref_m, x_ref_m, n * sizeof *x_ref_m);
    for (size_t k = 0; k < n; k++)
        d->line[k] = line ? line[k] : (long)k;
    int rc = check_data(d, d->source, e);
    if (rc < 0)
        doctor_data_free(d);
    return rc;
}

/* ---------------------------------------------------------------------------------- */
/* Derived signals                                                                    */
/* ---------------------------------------------------------------------------------- */

/* Velocity and acceleration of a quadratic least-squares fit over k-h .. k+h (the
 * orthogonal polynomials 1, j, j^2 - m2 make the coefficients independent). Near the
 * ends the nearest full fit is used. */
static void sg_derivatives(const double *x, size_t n, double dt, double *v, double *a)
{
    const int h = SG_H;
    double s2 = 0, m2, s22 = 0;
    for (int j = -h; j <= h; j++)
        s2 += (double)j * j;
    m2 = s2 / (2 * h + 1);
    for (int j = -h; j <= h; j++)
        s22 += ((double)j * j - m2) * ((double)j * j - m2);
    for (size_t k = h; k + h < n; k++) {
        double sv = 0, sa = 0;
        for (int j = -h; j <= h; j++) {
            double xj = x[k + j] - x[k]; /* relative: keeps the sums small */
            sv += j * xj;
            sa += ((double)j * j - m2) * xj;
        }
        v[k] = sv / (s2 * dt);
        a[k] = 2 * sa / (s22 * dt * dt);
    }
    for (size_t k = 0; k < (size_t)h && k < n; k++) {
        v[k] = v[h], a[k] = a[h];
        v[n - 1 - k] = v[n - 1 - h], a[n - 1 - k] = a[n - 1 - h];
    }
}

/* Measurement noise of a reading.
 *
 * A quantised reading with electrical noise, x = floor(y / res) res + n, is the noise n
 * wrapped modulo res: the mean resultant length of the phases 2 pi x / res is
 * R = exp(-2 pi^2 sigma_n^2 / res^2) for Gaussian n, whatever the motion. Where R is
 * clearly above 0 (sigma_n below a third of a count) the reading's noise is the
 * quantisation's res^2 / 12 plus sigma_n^2 (res: the model's resolution of that sensor).
 * Otherwise (fine quantisation, or none): the residual of a local quadratic fit over
 * +-25 samples (+-2.5 ms at 10 kHz), whose variance is sigma^2 (1 - c0) for white noise
 * (c0: the fit's weight of the centre sample), only where the motor moves faster than
 * 2 mm/s and the command has no step above 0.2 V within the fit: there the motion is
 * smooth on that scale (no stick, no break-away, no jump of the wind-up). (The local
 * fit over-estimates coarse quantisation noise by about 25 %: its error pattern is not
 * white; hence the first estimate.) When too few samples qualify, all are used. */
static double noise_wrapped(const double *x, size_t n, double res)
{
    if (!(res > 0))
        return -1;
    double sc = 0, ss = 0;
    for (size_t k = 0; k < n; k++) {
        double ph = 2 * M_PI * fmod(x[k], res) / res;
        sc += cos(ph), ss += sin(ph);
    }
    double R = hypot(sc, ss) / (double)n;
    if (!(R > 0.3))
        return -1;
    double sn2 = -log(R) * res * res / (2 * M_PI * M_PI);
    return sqrt(res * res / 12 + sn2);
}

static double noise_of(const double *x, const double *v, const double *u, size_t n)
{
    const int h = 25;
    double s2 = 0, s4 = 0, N = 2 * h + 1;
    for (int j = -h; j <= h; j++)
        s2 += (double)j * j, s4 += (double)j * j * j * j;
    double den = N * s4 - s2 * s2;
    double c[2 * 25 + 1];
    for (int j = -h; j <= h; j++)
        c[j + h] = (s4 - s2 * j * j) / den;
    for (int pass = 0; pass < 2; pass++) {
        double sum = 0, cnt = 0;
        for (size_t k = h; k + h < n; k++) {
            if (pass == 0) {
                if (fabs(v[k]) < 2e-3)
                    continue;
                bool jump = false;
                for (size_t j = k - h; j < k + h && !jump; j++)
                    jump = fabs(u[j + 1] - u[j]) > 0.2;
                if (jump)
                    continue;
            }
            double s = 0;
            for (int j = -h; j <= h; j++)
                s += c[j + h] * (x[k + j] - x[k]);
            sum += s * s, cnt++;
        }
        if (cnt >= 0.1 * (double)n || (pass == 1 && cnt > 0))
            return sqrt(sum / cnt / (1 - c[h]));
    }
    return 0;
}

/* Velocity below which a sliding block is not trusted (the friction's slope there is
 * steep, the velocity estimate relatively poor) and above which a window may start
 * moving. */
#define V_SLIDE 2e-4
#define V_GO 1e-3

/* A sample where a window can start: clearly moving (|v| >= V_GO in one direction over
 * +-5 samples) or certainly at rest (|v| within the noise of the velocity estimate
 * over +-h samples). */
static int start_kind(const struct doctor_ctx *c, size_t k, double v_rest)
{
    const double *v = c->v;
    size_t n = c->d->n;
    if (k < SG_H || k + SG_H >= n)
        return 0;
    if (fabs(v[k]) >= V_GO) {
        for (size_t j = k - 5; j <= k + 5; j++)
            if (v[j] * v[k] <= 0 || fabs(v[j]) < 0.5 * V_GO)
                return 0;
        return 1;
    }
    for (size_t j = k - SG_H; j <= k + SG_H; j++)
        if (fabs(v[j]) > v_rest)
            return 0;
    return 2;
}

static int make_windows(struct doctor_ctx *c, struct hil_err *e)
{
    size_t n = c->d->n;
    size_t W = (size_t)llround(c->o.window_s / c->d->dt_s);
    if (W < 50)
        return hil_err_set(e, -EINVAL, "window %g s is %zu samples at %g s: at least 50 needed",
                           c->o.window_s, W, c->d->dt_s);
    /* Noise of the SG velocity estimate: sigma_m / (dt sqrt(sum j^2)). */
    double s2 = SG_H * (SG_H + 1) * (2.0 * SG_H + 1) / 3;
    double v_rest = fmax(6 * c->sig_m / (c->d->dt_s * sqrt(s2)), 1e-6);
    size_t cap = n / (W / 2) + 2;
    c->w = calloc(cap, sizeof *c->w);
    if (!c->w)
        return hil_err_set(e, -ENOMEM, "out of memory");
    size_t k = SG_H, nw = 0;
    while (k + W / 4 < n - SG_H) {
        /* The next clean start at or after k. */
        size_t s = k;
        int kind = 0;
        while (s + W / 4 < n - SG_H && !(kind = start_kind(c, s, v_rest)))
            s++;
        if (!kind)
            break;
        if (nw > 0)
            c->w[nw - 1].k1 = s;
        c->w[nw].k0 = s;
        c->w[nw].moving = kind == 1;
        c->w[nw].v0 = kind == 1 ? c->v[s] : 0.0;
        nw++;
        k = s + W;
        if (nw == cap)
            break;
    }
    if (nw == 0)
        return hil_err_set(e, -EINVAL,
                           "%s: no sample where the motor is clearly moving or at rest; "
                           "the analysis needs motion",
                           c->d->source);
    /* The last window runs to the end unless that is too short: then it is dropped
     * (its samples join no window). */
    size_t last_end = n - 1;
    if (last_end - c->w[nw - 1].k0 < W / 4 && nw > 1) {
        nw--;
    }
    c->w[nw - 1].k1 = last_end;
    size_t off = 0;
    for (size_t i = 0; i < nw; i++) {
        c->w[i].off = off;
        off += c->w[i].k1 - c->w[i].k0;
    }
    c->nw = nw;
    c->nres = off;
    if (nw < 8)
        return hil_err_set(e, -EINVAL,
                           "%s: %zu windows of %g s; the tests over windows need at least 8 "
                           "(a longer record or --window-s)",
                           c->d->source, nw, c->o.window_s);
    return 0;
}

/* Blocks of BLOCK samples sliding in one direction, |v| >= V_SLIDE throughout. */
#define BLOCK 20

static int make_blocks(struct doctor_ctx *c, struct hil_err *e)
{
    size_t n = c->d->n;
    c->b = calloc(n / BLOCK + 1, sizeof *c->b);
    if (!c->b)
        return hil_err_set(e, -ENOMEM, "out of memory");
    size_t nb = 0;
    for (size_t ka = SG_H; ka + BLOCK + SG_H < n; ka += BLOCK) {
        size_t kb = ka + BLOCK;
        int dir = c->v[ka] > 0 ? 1 : -1;
        bool ok = true;
        for (size_t k = ka; k <= kb && ok; k++)
            ok = dir * c->v[k] >= V_SLIDE;
        if (ok)
            c->b[nb++] = (struct doctor_block){ka, kb, dir};
    }
    c->nb = nb;
    return 0;
}

int doctor_ctx_init(struct doctor_ctx *c, const struct doctor_data *d,
                    const struct doctor_opts *o, const struct plant_params *base,
                    struct hil_err *e)
{
    memset(c, 0, sizeof *c);
    c->d = d;
    c->o = *o;
    double sub = o->plant_hz * d->dt_s;
    if (!(o->plant_hz > 0) || fabs(sub - round(sub)) > 1e-6 * sub || round(sub) < 1)
        return hil_err_set(e, -EINVAL,
                           "%s: sample period %.9g s is not a whole number of plant steps at "
                           "%.9g Hz (--plant-hz)",
                           d->source, d->dt_s, o->plant_hz);
    c->sub = (int)round(sub);
    c->dt_plant = d->dt_s / c->sub;
    c->ku = base->kt_nm_per_v * 2 * M_PI / base->lead_m;
    c->lead_m = base->lead_m;
    size_t n = d->n;
    c->v = malloc(n * sizeof *c->v);
    c->a = malloc(n * sizeof *c->a);
    c->xmid = malloc(n * sizeof *c->xmid);
    c->vmid = malloc(n * sizeof *c->vmid);
    if (!c->v || !c->a || !c->xmid || !c->vmid) {
        doctor_ctx_free(c);
        return hil_err_set(e, -ENOMEM, "out of memory");
    }
    sg_derivatives(d->x_motor_m, n, d->dt_s, c->v, c->a);
    for (size_t k = 0; k + 1 < n; k++) {
        c->xmid[k] = 0.5 * (d->x_motor_m[k] + d->x_motor_m[k + 1]);
        c->vmid[k] = 0.5 * (c->v[k] + c->v[k + 1]);
    }
    c->xmid[n - 1] = d->x_motor_m[n - 1];
    c->vmid[n - 1] = c->v[n - 1];
    double mres = base->quantisation ? base->lead_m / (double)base->motor_counts_per_rev : 0;
    double tres = base->quantisation ? base->scale_res_m : 0;
    c->sig_m = noise_wrapped(d->x_motor_m, n, mres);
    if (c->sig_m < 0)
        c->sig_m = noise_of(d->x_motor_m, c->v, d->u_v, n);
    c->sig_t = noise_wrapped(d->x_table_m, n, tres);
    if (c->sig_t < 0)
        c->sig_t = noise_of(d->x_table_m, c->v, d->u_v, n);
    /* A noiseless reading (exact simulation output) still has rounding; keep the
     * normalisation finite. */
    c->sig_m = fmax(c->sig_m, 1e-12);
    c->sig_t = fmax(c->sig_t, 1e-12);
    int rc;
    if ((rc = make_windows(c, e)) < 0 || (rc = make_blocks(c, e)) < 0) {
        doctor_ctx_free(c);
        return rc;
    }
    return 0;
}

void doctor_ctx_free(struct doctor_ctx *c)
{
    free(c->v);
    free(c->a);
    free(c->xmid);
    free(c->vmid);
    free(c->w);
    free(c->b);
    c->v = c->a = c->xmid = c->vmid = NULL;
    c->w = NULL;
    c->b = NULL;
}
