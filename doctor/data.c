/* The measured data: loading and checking, and what the analysis derives from it once
 * (velocity and acceleration of the motor, the re-initialisation windows, the blocks of
 * the equation-error balance, the measurement noise). */
#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <gsl/gsl_errno.h>
#include <gsl/gsl_linalg.h>
#include <gsl/gsl_multifit.h>

#include "common/csv.h"
#include "doctor/priv.h"

/* Fewer samples than this cannot hold a window and its statistics. */
#define MIN_SAMPLES 1000

/* Plausibility bounds of the readings: a command beyond +-1000 V or a position beyond
 * +-100 m is not a feed drive's record (a unit mix-up, or garbage); such values would
 * overflow the replay into NaN and a meaningless "gap 0". */
#define U_MAX_V 1000.0
#define X_MAX_M 100.0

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

/* Values must be finite and plausible; the sampling long enough. */
static int check_data(const struct doctor_data *d, const char *where, struct hb_err *e)
{
    if (d->n < MIN_SAMPLES)
        return hb_err_set(e, -EINVAL,
                           "%s: %zu samples; the analysis needs at least %d (0.1 s at 10 kHz)",
                           where, d->n, MIN_SAMPLES);
    if (!(d->dt_s > 0 && isfinite(d->dt_s)))
        return hb_err_set(e, -EINVAL, "%s: sample period %g s: must be positive", where,
                           d->dt_s);
    if (!(d->dt_s >= 1e-5 * (1 - 1e-9) && d->dt_s <= 2e-3 * (1 + 1e-9)))
        return hb_err_set(e, -EINVAL,
                           "%s: sample period %.6g s (%.4g Hz): the analysis takes 500 Hz to "
                           "100 kHz",
                           where, d->dt_s, 1 / d->dt_s);
    const char *names[] = {"u_V", "x_motor_m", "x_table_m", "x_ref_m"};
    const double *cols[] = {d->u_v, d->x_motor_m, d->has_table ? d->x_table_m : NULL,
                            d->x_ref_m};
    const double lim[] = {U_MAX_V, X_MAX_M, X_MAX_M, X_MAX_M};
    const char *unit[] = {"V", "m", "m", "m"};
    for (int c = 0; c < 4; c++) {
        if (!cols[c])
            continue;
        for (size_t k = 0; k < d->n; k++) {
            if (!isfinite(cols[c][k]))
                return hb_err_set(e, -EINVAL, "%s:%ld: column %s: %g is not a finite number",
                                   where, d->line[k], names[c], cols[c][k]);
            if (fabs(cols[c][k]) > lim[c])
                return hb_err_set(e, -EINVAL,
                                   "%s:%ld: column %s: %g %s is not plausible (at most %g %s "
                                   "in magnitude)",
                                   where, d->line[k], names[c], cols[c][k], unit[c], lim[c],
                                   unit[c]);
        }
    }
    return 0;
}

/* One sensor: the table column absent, empty on every row, or the motor's copy. A
 * column empty on some rows only is a damaged record, not a missing sensor. */
static int table_presence(struct doctor_data *d, bool column, const char *where,
                          struct hb_err *e)
{
    d->has_table = column;
    if (!column) {
        snprintf(d->one_sensor, sizeof d->one_sensor, "no x_table_m column");
    } else {
        size_t nan = 0, same = 0, first_nan = 0, first_num = 0;
        bool seen_nan = false, seen_num = false;
        for (size_t k = 0; k < d->n; k++) {
            if (isnan(d->x_table_m[k])) {
                nan++;
                if (!seen_nan)
                    first_nan = k, seen_nan = true;
            } else {
                if (!seen_num)
                    first_num = k, seen_num = true;
                same += d->x_table_m[k] == d->x_motor_m[k];
            }
        }
        if (nan == d->n) {
            d->has_table = false;
            snprintf(d->one_sensor, sizeof d->one_sensor, "x_table_m is empty");
        } else if (nan > 0) {
            return hb_err_set(e, -EINVAL,
                               "%s:%ld: column x_table_m is empty here but not at line %ld: "
                               "a linear scale is either recorded on every row or on none",
                               where, d->line[first_nan], d->line[first_num]);
        } else if (same == d->n) {
            d->has_table = false;
            snprintf(d->one_sensor, sizeof d->one_sensor, "x_table_m equals x_motor_m");
        }
    }
    if (!d->has_table)
        memcpy(d->x_table_m, d->x_motor_m, d->n * sizeof *d->x_table_m);
    return 0;
}

int doctor_data_load_csv(struct doctor_data *d, const char *path, struct hb_err *e)
{
    struct csv t;
    memset(d, 0, sizeof *d);
    int rc = csv_load_flags(&t, path, CSV_EMPTY_NAN, e);
    if (rc < 0)
        return rc;
    rc = doctor_data_from_table(d, &t, e);
    csv_free(&t);
    return rc;
}

int doctor_data_from_table(struct doctor_data *d, const struct csv *tp, struct hb_err *e)
{
    const struct csv *t = tp;
    const char *path = t->path;
    memset(d, 0, sizeof *d);
    int rc;
    static const char *const req[] = {"t_s", "u_V", "x_motor_m", NULL};
    double step, t0, dev;
    int it = csv_col(t, "t_s");
    if ((rc = csv_require(t, req, e)) < 0)
        return rc;
    int iu = csv_col(t, "u_V"), im = csv_col(t, "x_motor_m"), ix = csv_col(t, "x_table_m");
    int ir = csv_col(t, "x_ref_m");
    /* Only the table and reference columns may have empty fields. */
    for (size_t k = 0; k < t->nrows; k++) {
        int cols[3] = {it, iu, im};
        for (int j = 0; j < 3; j++)
            if (isnan(csv_at(t, k, cols[j])))
                return hb_err_set(e, -EINVAL, "%s:%d: column %s is empty", path, t->line[k],
                                   t->names[cols[j]]);
    }
    if ((rc = csv_grid(t, it, &t0, &step, &dev, e)) < 0)
        return rc;
    bool ref = ir >= 0;
    for (size_t k = 0; ref && k < t->nrows; k++)
        ref = !isnan(csv_at(t, k, ir)); /* a partial reference is dropped: it is not used */
    if ((rc = alloc_data(d, t->nrows, ref)) < 0)
        return hb_err_set(e, rc, "out of memory for %zu rows", t->nrows);
    d->dt_s = step;
    d->t0_s = t0;
    d->jitter_max = dev;
    snprintf(d->source, sizeof d->source, "%s", path);
    for (size_t k = 0; k < t->nrows; k++) {
        d->u_v[k] = csv_at(t, k, iu);
        d->x_motor_m[k] = csv_at(t, k, im);
        d->x_table_m[k] = ix >= 0 ? csv_at(t, k, ix) : NAN;
        if (ref)
            d->x_ref_m[k] = csv_at(t, k, ir);
        d->line[k] = t->line[k];
    }
    if ((rc = table_presence(d, ix >= 0, path, e)) < 0 || (rc = check_data(d, path, e)) < 0)
        doctor_data_free(d);
    return rc;
}

int doctor_data_set(struct doctor_data *d, size_t n, double dt_s, const double *u_v,
                    const double *x_motor_m, const double *x_table_m, const double *x_ref_m,
                    const long *line, const char *source, struct hb_err *e)
{
    if (alloc_data(d, n, x_ref_m != NULL) < 0)
        return hb_err_set(e, -ENOMEM, "out of memory for %zu samples", n);
    d->dt_s = dt_s;
    snprintf(d->source, sizeof d->source, "%s", source ? source : "data");
    memcpy(d->u_v, u_v, n * sizeof *u_v);
    memcpy(d->x_motor_m, x_motor_m, n * sizeof *x_motor_m);
    if (x_table_m)
        memcpy(d->x_table_m, x_table_m, n * sizeof *x_table_m);
    if (x_ref_m)
        memcpy(d->x_ref_m, x_ref_m, n * sizeof *x_ref_m);
    for (size_t k = 0; k < n; k++)
        d->line[k] = line ? line[k] : (long)k;
    int rc = table_presence(d, x_table_m != NULL, d->source, e);
    if (rc == 0)
        rc = check_data(d, d->source, e);
    if (rc < 0)
        doctor_data_free(d);
    return rc;
}

/* ---------------------------------------------------------------------------------- */
/* Derived signals                                                                    */
/* ---------------------------------------------------------------------------------- */

/* Every window, filter and block is a time span; in samples it is that span at the
 * record's rate, but never fewer than the least that its estimator needs (a quadratic
 * fit needs a few points beyond its three coefficients). At 10 kHz the spans give the
 * sample counts the analysis was first built with (+-10, +-25, +-5, 20). */
#define SG_S 1e-3        /* half-width of the velocity/acceleration fit */
#define SG_MIN 3
#define NOISE_S 2.5e-3   /* half-width of the local fit of the noise estimate */
#define NOISE_MIN 6
#define START_S 0.5e-3   /* a window's moving start: one direction over +-START_S */
#define START_MIN 2
#define BLOCK_S 2e-3     /* a block of the equation-error balance */
#define BLOCK_MIN 10

static int span(double s, double dt, int min)
{
    long k = lround(s / dt);
    return k < min ? min : (int)k;
}

/* Velocity and acceleration of a quadratic least-squares fit over k-h .. k+h (the
 * orthogonal polynomials 1, j, j^2 - m2 make the coefficients independent). Near the
 * ends the nearest full fit is used. */
static void sg_derivatives(const double *x, size_t n, int h, double dt, double *v, double *a)
{
    double s2 = 0, m2, s22 = 0;
    for (int j = -h; j <= h; j++)
        s2 += (double)j * j;
    m2 = s2 / (2 * h + 1);
    for (int j = -h; j <= h; j++)
        s22 += ((double)j * j - m2) * ((double)j * j - m2);
    for (size_t k = (size_t)h; k + (size_t)h < n; k++) {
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
 * +-NOISE_S, whose variance is sigma^2 (1 - c0) for white noise (c0: the fit's weight of
 * the centre sample), only where the motor moves faster than 2 mm/s and the command has
 * no step within the fit: there the motion is smooth on that scale (no stick, no
 * break-away, no jump of the wind-up). A step is a change above 0.2 V in one sample at
 * 10 kHz, scaled to the rate (a loop's command moves more per sample at a lower rate).
 * (The local fit over-estimates coarse quantisation noise by about 25 %: its error
 * pattern is not white; hence the first estimate.) When too few samples qualify, all
 * are used. */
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

/* The local fit of the noise estimate: x over k-h .. k+h against 1, j, j^2, j^3 and the
 * command's own contribution to the position, p_j, the double integral of the held
 * command u over the span (a free coefficient: the drive's gain over the mass, which
 * the data need not be told). Without p the fit would take every change of the command
 * within its span for noise (a position loop changes it every sample; at 1 kHz that
 * moves the position by nanometres); the cubic takes the friction's change with the
 * velocity. The centre's residual has variance sigma^2 (1 - h_cc) for white noise, h_cc
 * the fit's leverage of the centre sample. The columns are orthonormalised (modified
 * Gram-Schmidt, twice): p is nearly a polynomial where the command varies little, and
 * normal equations would lose the nanometres to rounding. A column that is (nearly)
 * in the span of the others is dropped. */
#define NF 5
static double noise_of(const double *x, const double *v, const double *u, size_t n, int h,
                       double dt)
{
    size_t m = (size_t)(2 * h + 1);
    double *q = malloc(NF * m * sizeof *q), *y = malloc(m * sizeof *y);
    if (!q || !y) {
        free(q), free(y);
        return 0;
    }
    double jump_v = 0.2 * fmax(1, dt / 1e-4);
    double res = 0;
    /* At most about 40000 fits: the variance is then known to better than 1 %, and a
     * long record at a high rate does not pay for more. */
    size_t stride = n / 40000 + 1;
    for (int pass = 0; pass < 2; pass++) {
        double sum = 0, cnt = 0;
        for (size_t k = (size_t)h; k + (size_t)h < n; k += stride) {
            if (pass == 0) {
                if (fabs(v[k]) < 2e-3)
                    continue;
                bool jump = false;
                for (size_t j = k - (size_t)h; j < k + (size_t)h && !jump; j++)
                    jump = fabs(u[j + 1] - u[j]) > jump_v;
                if (jump)
                    continue;
            }
            size_t k0 = k - (size_t)h;
            double vel = 0, pos = 0;
            for (size_t j = 0; j < m; j++) {
                double t = ((double)j - h) / h;
                q[0 * m + j] = 1, q[1 * m + j] = t, q[2 * m + j] = t * t;
                q[3 * m + j] = t * t * t;
                q[4 * m + j] = pos; /* p, in units of u dt^2 */
                double uj = u[k0 + j];
                pos += vel + 0.5 * uj;
                vel += uj;
                y[j] = x[k0 + j] - x[k];
            }
            int nq = 0;
            for (int c = 0; c < NF; c++) {
                double *col = q + (size_t)nq * m, norm0 = 0;
                if (nq != c)
                    memcpy(col, q + (size_t)c * m, m * sizeof *col);
                for (size_t j = 0; j < m; j++)
                    norm0 += col[j] * col[j];
                for (int pass2 = 0; pass2 < 2; pass2++)
                    for (int i = 0; i < nq; i++) {
                        const double *qi = q + (size_t)i * m;
                        double d = 0;
                        for (size_t j = 0; j < m; j++)
                            d += qi[j] * col[j];
                        for (size_t j = 0; j < m; j++)
                            col[j] -= d * qi[j];
                    }
                double norm = 0;
                for (size_t j = 0; j < m; j++)
                    norm += col[j] * col[j];
                if (!(norm > 1e-18 * norm0) || !(norm > 0))
                    continue; /* in the span of the others: dropped */
                norm = sqrt(norm);
                for (size_t j = 0; j < m; j++)
                    col[j] /= norm;
                nq++;
            }
            double r = y[h], lev = 0;
            for (int i = 0; i < nq; i++) {
                const double *qi = q + (size_t)i * m;
                double d = 0;
                for (size_t j = 0; j < m; j++)
                    d += qi[j] * y[j];
                r -= d * qi[h];
                lev += qi[h] * qi[h];
            }
            if (!(lev < 1))
                continue;
            sum += r * r / (1 - lev), cnt++;
        }
        if (cnt >= 0.1 * (double)n / (double)stride || (pass == 1 && cnt > 0)) {
            res = sqrt(sum / cnt);
            break;
        }
    }
    free(q), free(y);
    return res;
}

/* Is the command constant over a sample? The record's convention (row k's command acts
 * over [t_k, t_k+1); the positions of row k+1 are read before row k+1's command acts)
 * holds when the controller runs at the record's rate or slower. A controller faster
 * than the record changes the command within a sample: part of the change that row k+1
 * records already acts before t_k+1, and no replay of the rows can be exact.
 *
 * The test asks the positions whether they respond to a command before its row. The
 * record is cut into spans of 2h+1 samples of steady sliding (|v| > 2 mm/s throughout:
 * no stick, no reversal, a smooth friction) that do not overlap, so that their
 * residuals are independent. In each span a cubic in time is removed from every column
 * (the span's initial position and velocity, the friction's slow change), and the
 * position is regressed on three columns with coefficients common to all spans:
 *   p  the double integral of the held command (its coefficient: the drive's gain over
 *      the mass, which the data need not be told);
 *   q  the double integral of the change to the next row's command, held over the
 *      sample before it: the part of row i+1's command that would act within sample i;
 *   r  the triple integral of the held command: the friction's slope makes the velocity,
 *      and with it the friction force, follow the command's integral.
 * lead = g_q / g_p is the fraction of a command change that acts before its row, with
 * its standard error from the regression (GSL; for the ratio by the delta method).
 *
 * In a closed loop this is not a clean estimate: the controller answers every error of
 * the model (and reading k's noise, in command k) with its next commands, so the next
 * command correlates with the present position for reasons other than aliasing. The
 * rule is therefore empirical, calibrated on the independent simulator (tools/eval/
 * indsim.h), whose clock and controller rate can be set apart:
 *   - it decides only where the record resolves the lead to ALIAS_SE. Where it does
 *     not, the command's change within a sample moves the position by far less than
 *     the noise (at 5 and 10 kHz: standard errors 0.08 to 0.16, and leads of -1.3 to
 *     +2.1 on records that keep the convention, a controller at 2.5 kHz holding its
 *     command for 4 samples among them; the EMPS stand-in's 0.2 um of motor noise:
 *     0.07), or the command changes little (moves at constant speed: 0.08 to 0.25);
 *   - where it decides, the records that keep the convention (1 and 2 kHz, PID, P-PI, PD,
 *     commands held for 2 samples, the sine and the moves, three friction laws, seeds)
 *     read -0.11 to 0.07, and those whose controller runs 1.25 to 10 times faster than
 *     the record read 0.17 to 0.62: aliased is a lead of ALIAS_LEAD or more.
 * What else reads as a lead: an axis whose velocity time constant M / mu is 5 ms (ten
 * times the paper's viscous friction: 0.51), and a record without noise and without
 * feedforward (0.15). */
#define ALIAS_V_MIN 2e-3
#define ALIAS_MIN_SPANS 20
#define ALIAS_LEAD 0.15
#define ALIAS_SE 0.05
#define ALIAS_POLY 4 /* the cubic removed per span */

static bool alias_span_ok(const struct doctor_ctx *c, size_t k0, size_t m)
{
    for (size_t j = k0; j < k0 + m; j++)
        if (!(fabs(c->v[j]) > ALIAS_V_MIN && c->v[j] * c->v[k0] > 0))
            return false;
    return true;
}

static int alias_check(struct doctor_ctx *c, int h)
{
    const struct doctor_data *d = c->d;
    const double *u = d->u_v, *x = d->x_motor_m;
    size_t n = d->n, m = (size_t)(2 * h + 1), ns = 0;
    c->alias_lead = c->alias_se = NAN;
    c->alias_spans = 0;
    c->alias = c->alias_decided = false;
    for (size_t k0 = 0; k0 + m <= n; k0 += m)
        ns += alias_span_ok(c, k0, m);
    if (ns < ALIAS_MIN_SPANS)
        return 0;
    int rc = -ENOMEM;
    gsl_matrix *V = gsl_matrix_alloc(m, ALIAS_POLY), *X = gsl_matrix_alloc(ns * m, 3);
    gsl_matrix *cov = gsl_matrix_alloc(3, 3), *col = gsl_matrix_alloc(m, 4);
    gsl_vector *tau = gsl_vector_alloc(ALIAS_POLY), *coef = gsl_vector_alloc(ALIAS_POLY),
               *res = gsl_vector_alloc(m), *Y = gsl_vector_alloc(ns * m),
               *g = gsl_vector_alloc(3);
    gsl_multifit_linear_workspace *w = gsl_multifit_linear_alloc(ns * m, 3);
    if (!V || !X || !cov || !col || !tau || !coef || !res || !Y || !g || !w)
        goto out;
    for (size_t j = 0; j < m; j++) {
        double t = ((double)j - h) / h;
        gsl_matrix_set(V, j, 0, 1), gsl_matrix_set(V, j, 1, t);
        gsl_matrix_set(V, j, 2, t * t), gsl_matrix_set(V, j, 3, t * t * t);
    }
    rc = 0;
    if (gsl_linalg_QR_decomp(V, tau) != GSL_SUCCESS)
        goto out;
    size_t row = 0;
    for (size_t k0 = 0; k0 + m <= n; k0 += m) {
        if (!alias_span_ok(c, k0, m))
            continue;
        /* x, p, q, r from the span's start (its initial state is in the cubic), in units
         * of the sample period */
        double pv = 0, pp = 0, qv = 0, qp = 0, r1 = 0, r2 = 0, r3 = 0;
        for (size_t j = 0; j < m; j++) {
            gsl_matrix_set(col, j, 0, x[k0 + j] - x[k0]);
            gsl_matrix_set(col, j, 1, pp);
            gsl_matrix_set(col, j, 2, qp);
            gsl_matrix_set(col, j, 3, r3);
            double a = u[k0 + j], b = j + 1 < m ? u[k0 + j + 1] - u[k0 + j] : 0;
            pp += pv + 0.5 * a, pv += a;
            qp += qv + 0.5 * b, qv += b;
            r3 += r2 + 0.5 * r1 + a / 6, r2 += r1 + 0.5 * a, r1 += a;
        }
        for (size_t k = 0; k < 4; k++) {
            gsl_vector_view b = gsl_matrix_column(col, k);
            if (gsl_linalg_QR_lssolve(V, tau, &b.vector, coef, res) != GSL_SUCCESS)
                goto out;
            for (size_t j = 0; j < m; j++) {
                if (k == 0)
                    gsl_vector_set(Y, row + j, gsl_vector_get(res, j));
                else
                    gsl_matrix_set(X, row + j, k - 1, gsl_vector_get(res, j));
            }
        }
        row += m;
    }
    double chisq;
    if (gsl_multifit_linear(X, Y, g, cov, &chisq, w) != GSL_SUCCESS)
        goto out;
    double gp = gsl_vector_get(g, 0), gq = gsl_vector_get(g, 1);
    /* gsl_multifit_linear scales the covariance by chisq / (N - 3); the cubics took four
     * more degrees of freedom per span. */
    double N = (double)row, dof = N - 3 - ALIAS_POLY * (double)ns;
    double sc = dof > 0 ? (N - 3) / dof : NAN;
    double vp = gsl_matrix_get(cov, 0, 0) * sc, vq = gsl_matrix_get(cov, 1, 1) * sc,
           vpq = gsl_matrix_get(cov, 0, 1) * sc;
    if (!(gp != 0) || !isfinite(gp) || !isfinite(gq))
        goto out;
    double lead = gq / gp;
    double var = (vq - 2 * lead * vpq + lead * lead * vp) / (gp * gp);
    c->alias_lead = lead;
    c->alias_se = var > 0 ? sqrt(var) : NAN;
    c->alias_spans = ns;
    c->alias_decided = c->alias_se <= ALIAS_SE;
    c->alias = c->alias_decided && lead >= ALIAS_LEAD;
out:
    gsl_matrix_free(V), gsl_matrix_free(X), gsl_matrix_free(cov), gsl_matrix_free(col);
    gsl_vector_free(tau), gsl_vector_free(coef), gsl_vector_free(res);
    gsl_vector_free(Y), gsl_vector_free(g);
    gsl_multifit_linear_free(w);
    return rc;
}

/* Velocity below which a sliding block is not trusted (the friction's slope there is
 * steep, the velocity estimate relatively poor) and above which a window may start
 * moving. */
#define V_SLIDE 2e-4
#define V_GO 1e-3

/* A sample where a window can start: clearly moving (|v| >= V_GO in one direction over
 * +-start_h samples) or certainly at rest (|v| within the noise of the velocity
 * estimate over +-sg_h samples). */
static int start_kind(const struct doctor_ctx *c, size_t k, double v_rest)
{
    const double *v = c->v;
    size_t n = c->d->n, hs = (size_t)c->start_h, h = (size_t)c->sg_h;
    if (k < h || k < hs || k + h >= n || k + hs >= n)
        return 0;
    if (fabs(v[k]) >= V_GO) {
        for (size_t j = k - hs; j <= k + hs; j++)
            if (v[j] * v[k] <= 0 || fabs(v[j]) < 0.5 * V_GO)
                return 0;
        return 1;
    }
    for (size_t j = k - h; j <= k + h; j++)
        if (fabs(v[j]) > v_rest)
            return 0;
    return 2;
}

static int make_windows(struct doctor_ctx *c, struct hb_err *e)
{
    size_t n = c->d->n, h = (size_t)c->sg_h;
    size_t W = (size_t)llround(c->o.window_s / c->d->dt_s);
    if (W < 50)
        return hb_err_set(e, -EINVAL, "window %g s is %zu samples at %g s: at least 50 needed",
                           c->o.window_s, W, c->d->dt_s);
    /* Noise of the SG velocity estimate: sigma_m / (dt sqrt(sum j^2)). */
    double s2 = (double)h * (double)(h + 1) * (2.0 * (double)h + 1) / 3;
    double v_rest = fmax(6 * c->sig_m / (c->d->dt_s * sqrt(s2)), 1e-6);
    size_t cap = n / (W / 2) + 2;
    c->w = calloc(cap, sizeof *c->w);
    if (!c->w)
        return hb_err_set(e, -ENOMEM, "out of memory");
    size_t k = h, nw = 0;
    while (k + W / 4 < n - h) {
        /* The next clean start at or after k. */
        size_t s = k;
        int kind = 0;
        while (s + W / 4 < n - h && !(kind = start_kind(c, s, v_rest)))
            s++;
        if (!kind)
            break;
        /* A window ends at the next clean start, but after at most 2 W: where no start
         * comes for long (slow creep, neither clearly moving nor at rest), an
         * integrating replay would drift from any small error for as long; the samples
         * until the next start join no window. */
        if (nw > 0)
            c->w[nw - 1].k1 = s < c->w[nw - 1].k0 + 2 * W ? s : c->w[nw - 1].k0 + 2 * W;
        c->w[nw].k0 = s;
        c->w[nw].moving = kind == 1;
        c->w[nw].v0 = kind == 1 ? c->v[s] : 0.0;
        nw++;
        k = s + W;
        if (nw == cap)
            break;
    }
    if (nw == 0)
        return hb_err_set(e, -EINVAL,
                           "%s: no sample where the motor is clearly moving or at rest; "
                           "the analysis needs motion",
                           c->d->source);
    /* The last window runs to the end unless that is too short: then it is dropped
     * (its samples join no window). */
    size_t last_end = n - 1;
    if (last_end - c->w[nw - 1].k0 < W / 4 && nw > 1) {
        nw--;
    }
    c->w[nw - 1].k1 = last_end < c->w[nw - 1].k0 + 2 * W ? last_end : c->w[nw - 1].k0 + 2 * W;
    size_t off = 0;
    for (size_t i = 0; i < nw; i++) {
        c->w[i].off = off;
        off += c->w[i].k1 - c->w[i].k0;
        /* splitmix64 of the index: a fixed, balanced-on-average assignment */
        uint64_t z = (uint64_t)i + 0x9E3779B97F4A7C15ull;
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        c->w[i].half_b = ((z ^ (z >> 31)) & 1) != 0;
    }
    c->nw = nw;
    c->nres = off;
    if (nw < 8)
        return hb_err_set(e, -EINVAL,
                           "%s: %zu windows of %g s; the tests over windows need at least 8 "
                           "(a longer record or --window-s)",
                           c->d->source, nw, c->o.window_s);
    return 0;
}

/* Blocks of blk samples sliding in one direction, |v| >= V_SLIDE throughout. */
static int make_blocks(struct doctor_ctx *c, struct hb_err *e)
{
    size_t n = c->d->n, B = (size_t)c->blk, h = (size_t)c->sg_h;
    c->b = calloc(n / B + 1, sizeof *c->b);
    if (!c->b)
        return hb_err_set(e, -ENOMEM, "out of memory");
    size_t nb = 0;
    for (size_t ka = h; ka + B + h < n; ka += B) {
        size_t kb = ka + B;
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

double doctor_plant_hz_auto(double dt_s)
{
    return fmin(fmax(8 / dt_s, 20000), 80000);
}

int doctor_ctx_init(struct doctor_ctx *c, const struct doctor_data *d,
                    const struct doctor_opts *o, const struct plant_params *base,
                    struct hb_err *e)
{
    memset(c, 0, sizeof *c);
    c->d = d;
    c->o = *o;
    /* The replay integrates at the record's rate times a whole number of substeps, as
     * near the rate asked for as that allows (at least one substep: a 100 kHz record
     * runs at 100 kHz). Not asked for: 8 substeps per sample, within 20 .. 80 kHz (at
     * 10 kHz, 80 kHz as the bench's plant; at 1 kHz, 20 kHz, which replays the same
     * records as 80 kHz does to 0.1 nm at a quarter of the cost). */
    double hz = o->plant_hz > 0 ? o->plant_hz : doctor_plant_hz_auto(d->dt_s);
    if (!(hz > 0 && isfinite(hz)))
        return hb_err_set(e, -EINVAL, "plant rate %g Hz (--plant-hz): must be positive",
                           o->plant_hz);
    double sub = hz * d->dt_s;
    if (!(sub < 1e4))
        return hb_err_set(e, -EINVAL,
                           "%s: %g plant steps per sample at %g Hz (--plant-hz): at most 10000",
                           d->source, sub, hz);
    c->sub = sub < 1 ? 1 : (int)lround(sub);
    c->dt_plant = d->dt_s / c->sub;
    c->has_table = d->has_table;
    c->sg_h = span(SG_S, d->dt_s, SG_MIN);
    c->start_h = span(START_S, d->dt_s, START_MIN);
    c->blk = span(BLOCK_S, d->dt_s, BLOCK_MIN);
    int noise_h = span(NOISE_S, d->dt_s, NOISE_MIN);
    c->ku = base->kt_nm_per_v * 2 * M_PI / base->lead_m;
    c->lead_m = base->lead_m;
    size_t n = d->n;
    c->v = malloc(n * sizeof *c->v);
    c->a = malloc(n * sizeof *c->a);
    c->xmid = malloc(n * sizeof *c->xmid);
    c->vmid = malloc(n * sizeof *c->vmid);
    if (!c->v || !c->a || !c->xmid || !c->vmid) {
        doctor_ctx_free(c);
        return hb_err_set(e, -ENOMEM, "out of memory");
    }
    sg_derivatives(d->x_motor_m, n, c->sg_h, d->dt_s, c->v, c->a);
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
        c->sig_m = noise_of(d->x_motor_m, c->v, d->u_v, n, noise_h, d->dt_s);
    if (c->has_table) {
        c->sig_t = noise_wrapped(d->x_table_m, n, tres);
        if (c->sig_t < 0)
            c->sig_t = noise_of(d->x_table_m, c->v, d->u_v, n, noise_h, d->dt_s);
    }
    /* A noiseless reading (exact simulation output) still has rounding; keep the
     * normalisation finite. */
    c->sig_m = fmax(c->sig_m, 1e-12);
    c->sig_t = fmax(c->sig_t, 1e-12);
    int rc;
    gsl_set_error_handler_off();
    if (alias_check(c, noise_h) < 0) {
        doctor_ctx_free(c);
        return hb_err_set(e, -ENOMEM, "out of memory");
    }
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
    free(c->wfit);
    free(c->wcap);
    free(c->eq0);
    free(c->eqw);
    free(c->eqt);
    c->wfit = c->wcap = c->eq0 = c->eqw = c->eqt = NULL;
    c->v = c->a = c->xmid = c->vmid = NULL;
    c->w = NULL;
    c->b = NULL;
}
