/* Where model and measurement disagree: how much of a residual's variance each
 * variable explains (the correlation ratio eta^2 of binned means), and the
 * cross-correlation of the table error with the input and with the velocity.
 *
 * Motor effects are read from the force residual of eq. 1 (screen.c: the force the
 * model is missing, per sliding block) against velocity, acceleration, direction,
 * position and motor angle; table effects from the table output error against
 * velocity, drive force, direction, position, position modulo the lead, the motor's
 * travel since its last reversal (where backlash shows: the table does not follow
 * until the motor has crossed the play) and motor angle. */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "doctor/priv.h"

static const char *const var_names[DOCTOR_N_VARS] = {"force_vs_velocity",
                                                     "force_vs_acceleration",
                                                     "force_vs_direction",
                                                     "force_vs_position",
                                                     "force_vs_motor_angle",
                                                     "table_vs_velocity",
                                                     "table_vs_drive_force",
                                                     "table_vs_direction",
                                                     "table_vs_position",
                                                     "table_vs_position_mod_lead",
                                                     "table_vs_travel_since_reversal",
                                                     "table_vs_motor_angle"};

const char *doctor_var_name(int var)
{
    return var >= 0 && var < DOCTOR_N_VARS ? var_names[var] : "?";
}

#define V_DIR 2e-4 /* below this the direction is not counted (as data.c's V_SLIDE) */

int doctor_signals_make(const struct doctor_ctx *c, const struct plant_params *p,
                        struct doctor_signals *s)
{
    size_t n = c->d->n;
    memset(s, 0, sizeof *s);
    s->t = malloc(n * sizeof *s->t);
    s->v = malloc(n * sizeof *s->v);
    s->a = malloc(n * sizeof *s->a);
    s->f = malloc(n * sizeof *s->f);
    s->angle = malloc(n * sizeof *s->angle);
    s->modlead = malloc(n * sizeof *s->modlead);
    s->travel = malloc(n * sizeof *s->travel);
    s->x = malloc(n * sizeof *s->x);
    if (!s->t || !s->v || !s->a || !s->f || !s->angle || !s->modlead || !s->travel || !s->x)
        return -ENOMEM;
    double ku = p->kt_nm_per_v * 2 * M_PI / p->lead_m, L = p->lead_m;
    int dir = 0;
    double turn = c->d->x_motor_m[0];
    /* A reversal's extremum lies within the last 20 ms (the direction test lags it by
     * less than the velocity fit's span). */
    size_t back = (size_t)fmax(2, round(0.02 / c->d->dt_s));
    for (size_t k = 0; k < n; k++) {
        double x = c->d->x_motor_m[k];
        s->t[k] = c->d->t0_s + (double)k * c->d->dt_s;
        s->v[k] = c->v[k];
        s->a[k] = c->a[k];
        /* the force that winds the screw at sample k is the previous frame's */
        s->f[k] = k ? ku * c->d->u_v[k - 1] : 0;
        double m = fmod(x, L);
        if (m < 0)
            m += L;
        s->modlead[k] = m;
        s->angle[k] = 2 * M_PI * m / L;
        s->x[k] = x;
        int nd = c->v[k] > V_DIR ? 1 : c->v[k] < -V_DIR ? -1 : dir;
        if (nd != dir && dir != 0) {
            /* reversal: the extremum since the last one is where the motor turned */
            turn = x;
            for (size_t j = k; j > 0 && j + back > k; j--) {
                double xj = c->d->x_motor_m[j];
                if ((dir > 0 && xj > turn) || (dir < 0 && xj < turn))
                    turn = xj;
            }
        }
        if (nd != 0)
            dir = nd;
        /* signed: positive while moving in +x, so that the two sides of the play do
         * not cancel in the binned means */
        s->travel[k] = dir >= 0 ? fabs(x - turn) : -fabs(x - turn);
    }
    return 0;
}

static int cmp_d(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* eta^2 of r against x over the samples where both are finite.
 * kind 0: 16 equal-count bins; 1: sign of x (|x| >= V_DIR); 2: 24 equal bins over
 * [lo, hi); 3: 16 equal bins over [-hi, hi) and one bin beyond each end. */
double doctor_eta2(const double *x, const double *r, size_t n, int kind, double lo, double hi)
{
    enum { NB = 26 };
    double sum[NB] = {0}, cnt[NB] = {0};
    double edges[17];
    int nb = kind == 0 ? 16 : kind == 1 ? 2 : kind == 2 ? 24 : 18;
    if (kind == 0) {
        size_t m = 0;
        for (size_t k = 0; k < n; k++)
            m += isfinite(r[k]) && isfinite(x[k]);
        if (m < 64)
            return 0;
        double *s = malloc(m * sizeof *s);
        if (!s)
            return 0;
        m = 0;
        for (size_t k = 0; k < n; k++)
            if (isfinite(r[k]) && isfinite(x[k]))
                s[m++] = x[k];
        qsort(s, m, sizeof *s, cmp_d);
        for (int i = 0; i <= 16; i++)
            edges[i] = s[(size_t)((double)(m - 1) * i / 16)];
        free(s);
    }
    double tot = 0, tot2 = 0, N = 0;
    for (size_t k = 0; k < n; k++) {
        if (!isfinite(r[k]) || !isfinite(x[k]))
            continue;
        int b;
        double xv = x[k];
        switch (kind) {
        case 0: {
            int lo_i = 0, hi_i = 16;
            while (hi_i - lo_i > 1) {
                int mid = (lo_i + hi_i) / 2;
                if (xv >= edges[mid])
                    lo_i = mid;
                else
                    hi_i = mid;
            }
            b = lo_i;
            break;
        }
        case 1:
            if (fabs(xv) < V_DIR)
                continue;
            b = xv > 0;
            break;
        case 2:
            b = (int)floor((xv - lo) / (hi - lo) * 24);
            b = b < 0 ? 0 : b > 23 ? 23 : b;
            break;
        default:
            b = xv >= hi ? 17 : xv < -hi ? 16 : (int)floor((xv + hi) / (2 * hi) * 16);
            break;
        }
        sum[b] += r[k];
        cnt[b]++;
        tot += r[k];
        tot2 += r[k] * r[k];
        N++;
    }
    if (N < 2)
        return 0;
    double mean = tot / N, var = tot2 - N * mean * mean;
    if (!(var > 0))
        return 0;
    double between = 0;
    for (int b = 0; b < nb; b++)
        if (cnt[b] > 0) {
            double mb = sum[b] / cnt[b];
            between += cnt[b] * (mb - mean) * (mb - mean);
        }
    return fmin(1, between / var);
}

/* Peak normalised cross-correlation of r with g over lags -L..L samples. */
static void xcorr(const double *r, const double *g, size_t n, int L, double dt, double *peak,
                  double *lag_ms)
{
    double mr = 0, mg = 0, cnt = 0;
    for (size_t k = 0; k < n; k++)
        if (isfinite(r[k]) && isfinite(g[k]))
            mr += r[k], mg += g[k], cnt++;
    *peak = 0, *lag_ms = 0;
    if (cnt < 100)
        return;
    mr /= cnt, mg /= cnt;
    double srr = 0, sgg = 0;
    for (size_t k = 0; k < n; k++)
        if (isfinite(r[k]) && isfinite(g[k]))
            srr += (r[k] - mr) * (r[k] - mr), sgg += (g[k] - mg) * (g[k] - mg);
    if (!(srr > 0 && sgg > 0))
        return;
    int step = L / 50 > 1 ? L / 50 : 1; /* about a hundred lags at any rate */
    for (int l = -L; l <= L; l += step) {
        double s = 0;
        for (size_t k = (size_t)(l > 0 ? l : 0); k < n && (long)k - l < (long)n; k++) {
            size_t j = (size_t)((long)k - l);
            if (isfinite(r[k]) && isfinite(g[j]))
                s += (r[k] - mr) * (g[j] - mg);
        }
        double rho = s / sqrt(srr * sgg);
        if (fabs(rho) > fabs(*peak))
            *peak = rho, *lag_ms = l * dt * 1e3;
    }
}

void doctor_analyse(const struct doctor_ctx *c, const struct doctor_signals *s,
                    const double *r_table, const double *f_res, struct doctor_analysis *out)
{
    size_t n = c->d->n;
    double L = c->lead_m;
    memset(out, 0, sizeof *out);
    out->eta2[DOCTOR_VAR_F_VELOCITY] = doctor_eta2(s->v, f_res, n, 0, 0, 0);
    out->eta2[DOCTOR_VAR_F_ACCEL] = doctor_eta2(s->a, f_res, n, 0, 0, 0);
    out->eta2[DOCTOR_VAR_F_DIRECTION] = doctor_eta2(s->v, f_res, n, 1, 0, 0);
    out->eta2[DOCTOR_VAR_F_POSITION] = doctor_eta2(s->x, f_res, n, 0, 0, 0);
    out->eta2[DOCTOR_VAR_F_ANGLE] = doctor_eta2(s->angle, f_res, n, 2, 0, 2 * M_PI);
    out->eta2[DOCTOR_VAR_T_VELOCITY] = doctor_eta2(s->v, r_table, n, 0, 0, 0);
    out->eta2[DOCTOR_VAR_T_FORCE] = doctor_eta2(s->f, r_table, n, 0, 0, 0);
    out->eta2[DOCTOR_VAR_T_DIRECTION] = doctor_eta2(s->v, r_table, n, 1, 0, 0);
    out->eta2[DOCTOR_VAR_T_POSITION] = doctor_eta2(s->x, r_table, n, 0, 0, 0);
    out->eta2[DOCTOR_VAR_T_POS_MOD_LEAD] = doctor_eta2(s->modlead, r_table, n, 2, 0, L);
    out->eta2[DOCTOR_VAR_T_REVERSAL] = doctor_eta2(s->travel, r_table, n, 3, 0, 16e-6);
    out->eta2[DOCTOR_VAR_T_ANGLE] = doctor_eta2(s->angle, r_table, n, 2, 0, 2 * M_PI);
    /* lags of +-10 ms */
    int lag = (int)fmax(2, round(0.01 / c->d->dt_s));
    xcorr(r_table, s->f, n, lag, c->d->dt_s, &out->xcorr_u, &out->xcorr_u_lag_ms);
    xcorr(r_table, s->v, n, lag, c->d->dt_s, &out->xcorr_v, &out->xcorr_v_lag_ms);
    double ss = 0, cnt = 0;
    for (size_t k = 0; k < n; k++)
        if (isfinite(f_res[k]))
            ss += f_res[k] * f_res[k], cnt++;
    out->force_rms_n = cnt ? sqrt(ss / cnt) : 0;
}
