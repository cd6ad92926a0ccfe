/* One direction of the circular test: checks, F, the LSQ and minimum-zone circles, the
 * profile grids, the baseline fit and the signatures (docs/contour.md). */
#include "contour/circle.h"
#include "contour/internal.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define DEG (M_PI / 180)
#define BIN_DEG (360.0 / CIRC_GRID_N)

/* The baseline's basis: 1, cos, sin, cos 2, sin 2 and the two axes' backlash steps. */
enum { B_ONE, B_COS, B_SIN, B_COS2, B_SIN2, B_STEP_X, B_STEP_Y, NB };

int circ_init(struct circ_eval *c, const struct circ_spec *s, struct hb_err *e)
{
    memset(c, 0, sizeof *c);
    if (!isfinite(s->cx_m) || !isfinite(s->cy_m))
        return hb_err_set(e, -EINVAL, "circle: centre (%g, %g) m is not finite", s->cx_m,
                           s->cy_m);
    if (!isfinite(s->r_m) || !(s->r_m > 0))
        return hb_err_set(e, -EINVAL, "circle: radius r_m = %g m must be finite and > 0",
                           s->r_m);
    if (s->dir != CIRC_CW && s->dir != CIRC_CCW)
        return hb_err_set(e, -EINVAL, "circle: dir = %d must be CIRC_CW (-1) or CIRC_CCW (1)",
                           (int)s->dir);
    if (!isfinite(s->feed_mm_min) || s->feed_mm_min < 0)
        return hb_err_set(e, -EINVAL,
                           "circle: feed_mm_min = %g must be finite and >= 0 (0: unknown)",
                           s->feed_mm_min);
    if (!isfinite(s->floor_um) || s->floor_um < 0)
        return hb_err_set(e, -EINVAL,
                           "circle: floor_um = %g must be finite and >= 0 (0: the default %g)",
                           s->floor_um, CIRC_FLOOR_UM);
    c->spec = *s;
    if (c->spec.floor_um == 0)
        c->spec.floor_um = CIRC_FLOOR_UM;
    c->prof_nom = calloc(CIRC_GRID_N, sizeof *c->prof_nom);
    c->prof_lsq = calloc(CIRC_GRID_N, sizeof *c->prof_lsq);
    if (!c->prof_nom || !c->prof_lsq) {
        circ_free(c);
        return hb_err_set(e, -ENOMEM, "circle: out of memory for the profile grids");
    }
    return 0;
}

int circ_add(struct circ_eval *c, double x_m, double y_m, struct hb_err *e)
{
    if (c->finished)
        return hb_err_set(e, -EINVAL, "circle: sample %zu added after circ_finish", c->n);
    if (!isfinite(x_m) || !isfinite(y_m))
        return hb_err_set(e, -EINVAL, "circle: sample %zu: (x, y) = (%g, %g) m is not finite",
                           c->n, x_m, y_m);
    if (c->n == c->cap) {
        size_t cap = c->cap ? 2 * c->cap : 4096;
        double *nx = realloc(c->x, cap * sizeof *nx);
        if (!nx)
            return hb_err_set(e, -ENOMEM, "circle: out of memory at sample %zu", c->n);
        c->x = nx;
        double *ny = realloc(c->y, cap * sizeof *ny);
        if (!ny)
            return hb_err_set(e, -ENOMEM, "circle: out of memory at sample %zu", c->n);
        c->y = ny;
        c->cap = cap;
    }
    /* Relative to the nominal centre: the deviations (um) stay well above rounding of
     * coordinates that may be tenths of a metre. */
    c->x[c->n] = x_m - c->spec.cx_m;
    c->y[c->n] = y_m - c->spec.cy_m;
    c->n++;
    return 0;
}

void circ_free(struct circ_eval *c)
{
    free(c->x);
    free(c->y);
    free(c->prof_nom);
    free(c->prof_lsq);
    c->x = c->y = c->prof_nom = c->prof_lsq = NULL;
    c->n = c->cap = 0;
    c->finished = false;
}

const double *circ_profile_um(const struct circ_eval *c, bool lsq)
{
    if (!c->finished)
        return NULL;
    return lsq ? c->prof_lsq : c->prof_nom;
}

/* The path's checks, its span and F about the nominal circle. */
static int check_path(struct circ_eval *c, struct circ_result *r, struct hb_err *e)
{
    const double R = c->spec.r_m;
    const int dir = c->spec.dir;
    if (c->n < CIRC_MIN_SAMPLES)
        return hb_err_set(e, -EINVAL, "circle: %zu samples; a circular test needs at least %d",
                           c->n, CIRC_MIN_SAMPLES);
    double span = 0, maxstep = 0, sq = 0;
    r->f_max_um = -INFINITY;
    r->f_min_um = INFINITY;
    r->contour_peak_um = 0;
    for (size_t i = 0; i < c->n; i++) {
        double u = c->x[i], v = c->y[i], rho = hypot(u, v);
        if (fabs(rho - R) > CIRC_MAX_DEV_REL * R)
            return hb_err_set(e, -EINVAL,
                               "circle: sample %zu lies %.6g mm from the nominal centre, "
                               "the nominal radius is %.6g mm: more than %g %% off (a wrong "
                               "centre, or not in metres?)",
                               i, rho * 1e3, R * 1e3, 100 * CIRC_MAX_DEV_REL);
        double d = (rho - R) * 1e6;
        r->f_max_um = fmax(r->f_max_um, d);
        r->f_min_um = fmin(r->f_min_um, d);
        r->contour_peak_um = fmax(r->contour_peak_um, fabs(d));
        sq += d * d;
        if (i == 0)
            continue;
        /* The signed angle between consecutive radius vectors: no unwrapping needed. */
        double pu = c->x[i - 1], pv = c->y[i - 1];
        double step = atan2(pu * v - pv * u, pu * u + pv * v) / DEG;
        if (fabs(step) > CIRC_MAX_STEP_DEG)
            return hb_err_set(e, -EINVAL,
                               "circle: samples %zu and %zu are %.3g degrees apart, at most "
                               "%g allowed (record faster or move slower)",
                               i - 1, i, fabs(step), CIRC_MAX_STEP_DEG);
        span += step;
        maxstep = fmax(maxstep, fabs(step));
    }
    if (dir * span <= 0)
        return hb_err_set(e, -EINVAL, "circle: the path turns %.1f degrees %s, but dir is %s",
                           fabs(span), span > 0 ? "counter-clockwise" : "clockwise",
                           dir > 0 ? "CIRC_CCW" : "CIRC_CW");
    /* Covered: the gap from the last sample back to the first is no wider than the
     * widest step between samples. */
    if (360 - dir * span > maxstep + 1e-9)
        return hb_err_set(e, -EINVAL,
                           "circle: the path covers %.3f degrees; a circular test needs 360 "
                           "(the gap to its start, %.3f degrees, exceeds its largest step, "
                           "%.3f)",
                           dir * span, 360 - dir * span, maxstep);
    r->span_deg = dir * span;
    r->n = c->n;
    r->f_um = r->f_max_um - r->f_min_um;
    r->contour_rms_um = sqrt(sq / c->n);
    return 0;
}

/* The geometric least-squares circle: minimises sum (|p_i - (a, b)| - rho)^2 by
 * Gauss-Newton from the nominal circle (points around the whole circle make the
 * problem well posed; it converges quadratically from there). */
static int lsq_circle(const struct circ_eval *c, double *a, double *b, double *rho)
{
    double ca = 0, cb = 0, cr = c->spec.r_m;
    for (int it = 0; it < 50; it++) {
        double jtj[9] = {0}, jtr[3] = {0};
        for (size_t i = 0; i < c->n; i++) {
            double u = c->x[i] - ca, v = c->y[i] - cb, d = hypot(u, v);
            double res = d - cr, j[3] = {-u / d, -v / d, -1};
            for (int p = 0; p < 3; p++) {
                jtr[p] -= j[p] * res;
                for (int q = 0; q < 3; q++)
                    jtj[p * 3 + q] += j[p] * j[q];
            }
        }
        if (circ_linsolve(3, jtj, jtr) < 0)
            return -EDOM;
        ca += jtr[0];
        cb += jtr[1];
        cr += jtr[2];
        if (fabs(jtr[0]) + fabs(jtr[1]) + fabs(jtr[2]) < 1e-12 * c->spec.r_m) {
            *a = ca, *b = cb, *rho = cr;
            return 0;
        }
    }
    return -EDOM;
}

/* Bins r - r0 (um) about (a, b) into prof; empty bins interpolated between filled
 * neighbours around the circle. */
static void fill_grid(const struct circ_eval *c, double a, double b, double r0, double *prof,
                      double *sum, int *cnt)
{
    memset(sum, 0, CIRC_GRID_N * sizeof *sum);
    memset(cnt, 0, CIRC_GRID_N * sizeof *cnt);
    for (size_t i = 0; i < c->n; i++) {
        double u = c->x[i] - a, v = c->y[i] - b;
        long k = lround(atan2(v, u) / (2 * M_PI) * CIRC_GRID_N);
        k = ((k % CIRC_GRID_N) + CIRC_GRID_N) % CIRC_GRID_N;
        sum[k] += (hypot(u, v) - r0) * 1e6;
        cnt[k]++;
    }
    int first = -1;
    for (int k = 0; k < CIRC_GRID_N; k++)
        if (cnt[k]) {
            prof[k] = sum[k] / cnt[k];
            if (first < 0)
                first = k;
        }
    /* check_path's limits leave at least one filled bin per degree. */
    int prev = first;
    for (int s = 1; s <= CIRC_GRID_N; s++) {
        int k = (first + s) % CIRC_GRID_N;
        if (!cnt[k])
            continue;
        int gap = s - ((prev - first + CIRC_GRID_N) % CIRC_GRID_N);
        for (int j = 1; j < gap; j++)
            prof[(prev + j) % CIRC_GRID_N] = prof[prev] + (prof[k] - prof[prev]) * j / gap;
        prev = k;
    }
}

static double sgn(double v)
{
    return v > 0 ? 1 : v < 0 ? -1 : 0;
}

static void basis(double th, int dir, double g[NB])
{
    double co = cos(th), si = sin(th);
    g[B_ONE] = 1;
    g[B_COS] = co;
    g[B_SIN] = si;
    g[B_COS2] = cos(2 * th);
    g[B_SIN2] = sin(2 * th);
    /* The table trails the motor by half the play: a jump of 1 in path order at 0 and
     * 180 degrees (X), at 90 and 270 (Y); docs/contour.md, "Backlash". */
    g[B_STEP_X] = dir * sgn(si) * co / 2;
    g[B_STEP_Y] = -dir * sgn(co) * si / 2;
}

/* Path-order degrees of bin k after crossing j (0 .. 3), in (-180, 180]. */
static double phi_deg(int k, int j, int dir)
{
    double d = remainder(k * BIN_DEG - 90.0 * j, 360.0);
    return remainder(dir * d, 360.0);
}

static bool in_window(int k, int dir)
{
    for (int j = 0; j < 4; j++) {
        double p = phi_deg(k, j, dir);
        if (p >= -CIRC_WIN_BEFORE_DEG && p <= CIRC_WIN_AFTER_DEG)
            return true;
    }
    return false;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Bin index m path-order bins after crossing j. */
static int bin_after(int j, int m, int dir)
{
    int kc = j * CIRC_GRID_N / 4;
    return (((kc + dir * m) % CIRC_GRID_N) + CIRC_GRID_N) % CIRC_GRID_N;
}

static double mean_resid(const double *res, int j, int dir, double from_deg, double to_deg)
{
    double s = 0;
    int n = 0;
    for (int m = (int)lround(from_deg / BIN_DEG); m <= (int)lround(to_deg / BIN_DEG); m++) {
        s += res[bin_after(j, m, dir)];
        n++;
    }
    return s / n;
}

/* The spike after crossing j: peak of the residual in the window and its width at half
 * height (the half-height points interpolated between bins, searched up to the step
 * windows' far ends). */
static void spike(const double *res, int j, int dir, struct circ_crossing *x)
{
    int m0 = -(int)lround(CIRC_WIN_BEFORE_DEG / BIN_DEG);
    int m1 = (int)lround(CIRC_WIN_AFTER_DEG / BIN_DEG);
    int mp = m0;
    for (int m = m0; m <= m1; m++)
        if (res[bin_after(j, m, dir)] > res[bin_after(j, mp, dir)])
            mp = m;
    double h = res[bin_after(j, mp, dir)];
    x->spike_um = h;
    x->spike_at_deg = mp * BIN_DEG;
    int lim = (int)lround(CIRC_STEP_AVG_DEG / BIN_DEG);
    double lo = (m0 - lim) * BIN_DEG, hi = (m1 + lim) * BIN_DEG;
    for (int m = mp; m > m0 - lim; m--) {
        double a = res[bin_after(j, m - 1, dir)], b = res[bin_after(j, m, dir)];
        if (a < h / 2) {
            lo = (m - (b - h / 2) / (b - a)) * BIN_DEG;
            break;
        }
    }
    for (int m = mp; m < m1 + lim; m++) {
        double a = res[bin_after(j, m, dir)], b = res[bin_after(j, m + 1, dir)];
        if (b < h / 2) {
            hi = (m + (a - h / 2) / (a - b)) * BIN_DEG;
            break;
        }
    }
    x->spike_width_deg = hi - lo;
}

static struct circ_sig sig(double value, double size_um, double thresh_um)
{
    return (struct circ_sig){.present = size_um >= thresh_um,
                             .value = value,
                             .size_um = size_um,
                             .thresh_um = thresh_um};
}

/* The baseline of r(theta) about the LSQ centre, outside the crossing windows, and
 * what stands out of it. */
static int signatures(struct circ_eval *c, struct circ_result *r)
{
    const int dir = c->spec.dir;
    const double R_um = c->spec.r_m * 1e6, floor = c->spec.floor_um;
    double ata[NB * NB] = {0}, atb[NB] = {0}, g[NB];
    for (int k = 0; k < CIRC_GRID_N; k++) {
        if (in_window(k, dir))
            continue;
        basis(k * BIN_DEG * DEG, dir, g);
        for (int p = 0; p < NB; p++) {
            atb[p] += g[p] * c->prof_lsq[k];
            for (int q = 0; q < NB; q++)
                ata[p * NB + q] += g[p] * g[q];
        }
    }
    double coef[NB], var[NB], m[NB * NB];
    memcpy(m, ata, sizeof m);
    memcpy(coef, atb, sizeof coef);
    if (circ_linsolve(NB, m, coef) < 0)
        return -EDOM;
    /* The diagonal of (A'A)^-1, for the coefficients' standard errors. */
    for (int p = 0; p < NB; p++) {
        double col[NB] = {0};
        col[p] = 1;
        memcpy(m, ata, sizeof m);
        if (circ_linsolve(NB, m, col) < 0)
            return -EDOM;
        var[p] = col[p];
    }
    double res[CIRC_GRID_N], absres[CIRC_GRID_N];
    int na = 0;
    for (int k = 0; k < CIRC_GRID_N; k++) {
        basis(k * BIN_DEG * DEG, dir, g);
        double mdl = 0;
        for (int p = 0; p < NB; p++)
            mdl += coef[p] * g[p];
        res[k] = c->prof_lsq[k] - mdl;
        if (!in_window(k, dir))
            absres[na++] = fabs(res[k]);
    }
    qsort(absres, na, sizeof *absres, cmp_double);
    /* MAD to sigma for a normal scatter. */
    double sigma = 1.4826 * absres[na / 2];
    r->noise_um = sigma;
    /* Fewer samples than bins: the bins between samples are interpolations, not
     * independent, so the coefficients are known only as well as the samples allow. */
    double spb = (double)c->n / CIRC_GRID_N;
    double infl = spb < 1 ? sqrt(1 / spb) : 1;
    double se[NB];
    for (int p = 0; p < NB; p++)
        se[p] = sigma * infl * sqrt(var[p]);

    r->h2_cos_um = coef[B_COS2];
    r->h2_sin_um = coef[B_SIN2];
    r->h2_sigma_um = fmax(se[B_COS2], se[B_SIN2]);
    r->ellipse_pv_um = 2 * hypot(coef[B_COS2], coef[B_SIN2]);
    double o = atan2(coef[B_SIN2], coef[B_COS2]) / 2 / DEG;
    r->ellipse_deg = o < 0 ? o + 180 : o;

    double spike_thr = fmax(floor, CIRC_SIGMA_K * sigma);
    struct circ_diag *d = &r->diag;
    int big = -1;
    for (int j = 0; j < 4; j++) {
        struct circ_crossing *x = &r->cross[j];
        x->angle_deg = 90.0 * j;
        spike(res, j, dir, x);
        x->spike_present = x->spike_um >= spike_thr;
        if (!x->spike_present)
            x->spike_width_deg = NAN;
        /* The fitted axis's jump, plus what the residual adds locally. */
        double jump = coef[j % 2 ? B_STEP_Y : B_STEP_X];
        x->step_um = jump +
                     mean_resid(res, j, dir, CIRC_WIN_AFTER_DEG,
                                CIRC_WIN_AFTER_DEG + CIRC_STEP_AVG_DEG) -
                     mean_resid(res, j, dir, -CIRC_WIN_BEFORE_DEG - CIRC_STEP_AVG_DEG,
                                -CIRC_WIN_BEFORE_DEG);
        if (big < 0 || x->spike_um > r->cross[big].spike_um)
            big = j;
    }
    double k2 = CIRC_SIGMA_K * 2;
    d->scale = sig(2 * coef[B_COS2] / R_um * 1e6, 2 * fabs(coef[B_COS2]),
                   fmax(floor, k2 * se[B_COS2]));
    d->squareness = sig(2 * coef[B_SIN2] / R_um * 1e6, 2 * fabs(coef[B_SIN2]),
                        fmax(floor, k2 * se[B_SIN2]));
    d->servo =
        (struct circ_sig){.present = false, .value = NAN, .size_um = NAN, .thresh_um = NAN};
    d->ambiguous_45 = true;
    d->backlash_x =
        sig(coef[B_STEP_X], fabs(coef[B_STEP_X]), fmax(floor, CIRC_SIGMA_K * se[B_STEP_X]));
    d->backlash_y =
        sig(coef[B_STEP_Y], fabs(coef[B_STEP_Y]), fmax(floor, CIRC_SIGMA_K * se[B_STEP_Y]));
    d->spikes = sig(r->cross[big].spike_um, r->cross[big].spike_um, spike_thr);
    d->spike_width_deg = d->spikes.present ? r->cross[big].spike_width_deg : NAN;
    return 0;
}

int circ_finish(struct circ_eval *c, struct circ_result *out, struct hb_err *e)
{
    if (c->finished)
        return hb_err_set(e, -EINVAL, "circle: circ_finish called twice");
    if (!c->prof_nom)
        return hb_err_set(e, -EINVAL, "circle: circ_finish before circ_init");
    struct circ_result *r = &c->res;
    memset(r, 0, sizeof *r);
    int rc = check_path(c, r, e);
    if (rc < 0)
        return rc;
    double a, b, rho;
    if (lsq_circle(c, &a, &b, &rho) < 0)
        return hb_err_set(e, -EDOM, "circle: the least-squares circle did not converge");
    double lo = INFINITY, hi = -INFINITY;
    for (size_t i = 0; i < c->n; i++) {
        double d = hypot(c->x[i] - a, c->y[i] - b) - rho;
        lo = fmin(lo, d);
        hi = fmax(hi, d);
    }
    r->g_lsq_um = (hi - lo) * 1e6;
    r->lsq_dx_um = a * 1e6;
    r->lsq_dy_um = b * 1e6;
    r->lsq_dr_um = (rho - c->spec.r_m) * 1e6;
    double ma = a, mb = b, g;
    if (circ_minzone(c->x, c->y, c->n, &ma, &mb, &g) < 0)
        return hb_err_set(e, -EDOM, "circle: the minimum-zone search did not converge");
    r->g_mz_um = g * 1e6;
    r->mz_dx_um = ma * 1e6;
    r->mz_dy_um = mb * 1e6;

    double *sum = malloc(CIRC_GRID_N * sizeof *sum);
    int *cnt = malloc(CIRC_GRID_N * sizeof *cnt);
    if (!sum || !cnt) {
        free(sum);
        free(cnt);
        return hb_err_set(e, -ENOMEM, "circle: out of memory");
    }
    fill_grid(c, 0, 0, c->spec.r_m, c->prof_nom, sum, cnt);
    fill_grid(c, a, b, rho, c->prof_lsq, sum, cnt);
    free(sum);
    free(cnt);
    if (signatures(c, r) < 0)
        return hb_err_set(e, -EDOM, "circle: the baseline fit of r(theta) is singular");
    c->finished = true;
    *out = *r;
    return 0;
}
