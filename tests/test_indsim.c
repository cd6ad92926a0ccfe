/* test_indsim: the independent simulator (tools/eval/indsim.h) against closed-form
 * results it does not compute by simulation: free acceleration, energy with cogging and an
 * offset force, viscous approach and decay, sticking below break-away for each friction
 * law (exact for the switch law, the creep and pre-sliding bounds derived here for tanh
 * and LuGre), the wind-up of eq. 9, the play of the backlash across a reversal, the lead
 * error, the delayed scale, the quantisation, and the CSV's timing convention.
 *
 * Tolerances come from the integrator's error control: each accepted step keeps its local
 * error below tol_x (position) and tol_v (velocity), so after n steps a position is off by
 * at most n (tol_x + t tol_v) (a velocity error made at t' moves the position by
 * dv (t - t')), plus round-off. Where the dynamics contract (viscous decay) errors do not
 * grow, so the same sum bounds them. Run from the repository root (params/paper.ini).
 */
#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "tests/check.h"
#include "tools/eval/indsim.h"

#define PAPER "params/paper.ini"

static double tol_x, tol_v, tol_z;

/* params/paper.ini with everything switched off but the mass and the drive, then sets. */
static int bare_truth(struct indsim_truth *t, const char *const *sets)
{
    struct hb_err e = {0};
    static const char *const off[] = {"coulomb=off",    "stribeck=off",     "viscous=off",
                                      "compliance=off", "quantisation=off", NULL};
    if (indsim_truth_load(t, PAPER, &e) < 0) {
        CHECK_FAIL("%s", e.msg);
        return -1;
    }
    for (int i = 0; off[i]; i++)
        indsim_truth_set(t, off[i], &e);
    for (int i = 0; sets && sets[i]; i++)
        if (indsim_truth_set(t, sets[i], &e) < 0) {
            CHECK_FAIL("%s", e.msg);
            return -1;
        }
    return 0;
}

static double drive_gain(const struct indsim_truth *t)
{
    return t->kt_nm_per_v * 2 * M_PI / t->lead_m;
}

/* The position bound after st's steps at time t (file comment). */
static double x_bound(const struct indsim_state *st, double x)
{
    return (double)st->steps * (tol_x + st->t_s * tol_v + 4 * DBL_EPSILON * fabs(x));
}

/* An axis, its tolerances in tol_x/tol_v/tol_z. */
static struct indsim_axis *axis_tol(const struct indsim_truth *t, enum indsim_friction law,
                                    double rate_hz, double tol_scale)
{
    struct indsim_opts o = indsim_defaults();
    o.friction = law;
    o.rate_hz = rate_hz;
    o.tol_scale = tol_scale;
    struct indsim_axis *a = NULL;
    struct hb_err e = {0};
    if (indsim_axis_new(&a, t, &o, &e) < 0)
        CHECK_FAIL("%s", e.msg);
    else
        indsim_axis_tolerances(a, &tol_x, &tol_v, &tol_z);
    return a;
}

static struct indsim_axis *axis(const struct indsim_truth *t, enum indsim_friction law,
                                double rate_hz)
{
    return axis_tol(t, law, rate_hz, 1);
}

static const char *const law_names[] = {"lugre", "tanh", "switch"};

static void test_free_acceleration(void)
{
    for (int law = 0; law < 3; law++) {
        CHECK_CASE("free acceleration, friction off (%s): x = x0 + F t^2 / 2M", law_names[law])
        {
            struct indsim_truth t;
            CHECK(bare_truth(&t, NULL) == 0, "truth");
            struct indsim_axis *a = axis(&t, (enum indsim_friction)law, 10000);
            CHECK(a, "axis");
            if (!a)
                continue;
            double u = 0.5, acc = u * drive_gain(&t) / t.mass_kg, worst = 0;
            struct indsim_state st;
            struct hb_err e = {0};
            for (int k = 0; k < 2000; k++) {
                CHECK(indsim_axis_advance(a, u, &e) == 0, "%s", e.msg);
                indsim_axis_state(a, &st);
                double x = t.x0_m + 0.5 * acc * st.t_s * st.t_s;
                double err = fabs(st.x_motor_m - x), tol = x_bound(&st, x);
                worst = fmax(worst, err / tol);
                if (err > tol) {
                    CHECK_NEAR(st.x_motor_m, x, tol);
                    break;
                }
                if (fabs(st.v_mps - acc * st.t_s) > (double)st.steps * tol_v) {
                    CHECK_NEAR(st.v_mps, acc * st.t_s, (double)st.steps * tol_v);
                    break;
                }
            }
            printf("# %s: 0.2 s, %llu steps, worst error %.2g of the bound\n", law_names[law],
                   (unsigned long long)st.steps, worst);
            indsim_axis_free(a);
        }
    }
}

static void test_energy(void)
{
    CHECK_CASE("cogging and offset force, friction off: work = kinetic energy")
    {
        static const char *const sets[] = {"cogging=on", "offset_force=on", NULL};
        struct indsim_truth t;
        CHECK(bare_truth(&t, sets) == 0, "truth");
        struct indsim_axis *a = axis(&t, INDSIM_FRICTION_LUGRE, 10000);
        if (!a)
            break;
        double u = 0.3, f = u * drive_gain(&t) - t.offset_force_n;
        double k = 2 * M_PI * t.cogging_per_rev / t.lead_m, ph = t.cogging_phase_rad;
        struct indsim_state st;
        struct hb_err e = {0};
        for (int i = 0; i < 3000; i++) {
            CHECK(indsim_axis_advance(a, u, &e) == 0, "%s", e.msg);
            indsim_axis_state(a, &st);
            double x = st.x_motor_m, dx = x - t.x0_m;
            /* W = (Fd - F0) dx + int A sin(k x + ph) dx */
            double w = f * dx - t.cogging_n / k * (cos(k * x + ph) - cos(k * t.x0_m + ph));
            double ekin = 0.5 * t.mass_kg * st.v_mps * st.v_mps;
            double tol = t.mass_kg * fabs(st.v_mps) * (double)st.steps * tol_v +
                         (fabs(f) + t.cogging_n) * x_bound(&st, x);
            if (fabs(ekin - w) > tol) {
                CHECK_NEAR(ekin, w, tol);
                break;
            }
        }
        printf("# 0.3 s, %.1f mm, %.1f motor revolutions of cogging\n",
               (st.x_motor_m - t.x0_m) * 1e3, (st.x_motor_m - t.x0_m) / t.lead_m);
        indsim_axis_free(a);
    }
}

static void test_viscous(void)
{
    for (int law = 0; law < 3; law++) {
        CHECK_CASE("viscous only (%s): exponential approach to F/mu and decay", law_names[law])
        {
            static const char *const sets[] = {"viscous=on", NULL};
            struct indsim_truth t;
            CHECK(bare_truth(&t, sets) == 0, "truth");
            struct indsim_axis *a = axis(&t, (enum indsim_friction)law, 10000);
            if (!a)
                break;
            double mu = t.muv_pos_nspm, tau = t.mass_kg / mu, u = 0.5;
            double vinf = u * drive_gain(&t) / mu, t1 = 0.3;
            struct indsim_state st;
            struct hb_err e = {0};
            for (int i = 0; i < 6000; i++) {
                double uk = i < 3000 ? u : 0;
                CHECK(indsim_axis_advance(a, uk, &e) == 0, "%s", e.msg);
                indsim_axis_state(a, &st);
                double tt = st.t_s, v, x;
                if (i < 3000) {
                    v = vinf * (1 - exp(-tt / tau));
                    x = t.x0_m + vinf * (tt - tau * (1 - exp(-tt / tau)));
                } else {
                    double v1 = vinf * (1 - exp(-t1 / tau));
                    double x1 = t.x0_m + vinf * (t1 - tau * (1 - exp(-t1 / tau)));
                    v = v1 * exp(-(tt - t1) / tau);
                    x = x1 + v1 * tau * (1 - exp(-(tt - t1) / tau));
                }
                /* Contracting: a velocity error decays with tau, so its effect on x is at
                 * most tau dv; the sum of local errors bounds both. */
                double tolv = (double)st.steps * tol_v;
                double tolx = (double)st.steps * (tol_x + tau * tol_v + 4 * DBL_EPSILON * x);
                if (fabs(st.v_mps - v) > tolv || fabs(st.x_motor_m - x) > tolx) {
                    CHECK_NEAR(st.v_mps, v, tolv);
                    CHECK_NEAR(st.x_motor_m, x, tolx);
                    break;
                }
            }
            indsim_axis_free(a);
        }
    }
}

/* Paper friction, everything else off, from rest: force(k) N for n samples at rate; the
 * tolerances tightened by tol_scale. */
static int stuck_run(enum indsim_friction law, double rate, int n, double (*force)(int, int),
                     double tol_scale, struct indsim_truth *t, double *dx_at, int at,
                     double *vmin, double *vmax, struct indsim_state *end)
{
    static const char *const sets[] = {"coulomb=on", "stribeck=on", "viscous=on", NULL};
    if (bare_truth(t, sets) < 0)
        return -1;
    struct indsim_axis *a = axis_tol(t, law, rate, tol_scale);
    if (!a)
        return -1;
    struct hb_err e = {0};
    struct indsim_state st;
    *vmin = INFINITY, *vmax = -INFINITY;
    for (int k = 0; k < n; k++) {
        if (indsim_axis_advance(a, force(k, n) / drive_gain(t), &e) < 0) {
            CHECK_FAIL("%s", e.msg);
            indsim_axis_free(a);
            return -1;
        }
        indsim_axis_state(a, &st);
        *vmin = fmin(*vmin, st.v_mps);
        *vmax = fmax(*vmax, st.v_mps);
        if (k == at - 1)
            *dx_at = st.x_motor_m - t->x0_m;
    }
    *end = st;
    indsim_axis_free(a);
    return 0;
}

static double stuck_force;
static double force_const(int k, int n)
{
    (void)k, (void)n;
    return stuck_force;
}

/* A ramp over the first half of the run, then held. */
static double force_ramp(int k, int n)
{
    return stuck_force * fmin(1.0, (k + 1.0) / (n / 2));
}

static void test_stuck(void)
{
    CHECK_CASE("switch: a force below break-away leaves the axis exactly where it was")
    {
        for (int s = 0; s < 2; s++) {
            struct indsim_truth t;
            struct indsim_state st;
            double dx, vmin, vmax;
            CHECK(bare_truth(&t, NULL) == 0, "truth");
            stuck_force = s ? -0.9 * fabs(t.fs_neg_n) : 0.5 * fabs(t.fs_pos_n);
            CHECK(stuck_run(INDSIM_FRICTION_SWITCH, 10000, 5000, force_const, 1, &t, &dx, 5000,
                            &vmin, &vmax, &st) == 0,
                  "run");
            CHECK(dx == 0 && vmin == 0 && vmax == 0, "%g N: moved %g m, v %g .. %g",
                  stuck_force, dx, vmin, vmax);
        }
    }
    CHECK_CASE("tanh: creep at v_c = root of mu v + tanh(v/eps) g(v) = F, within the bounds")
    {
        struct indsim_opts o = indsim_defaults();
        double eps = o.tanh_eps_mps, T = 0.1, dx, vmin, vmax;
        struct indsim_truth t;
        struct indsim_state st;
        CHECK(bare_truth(&t, NULL) == 0, "truth");
        double fs = fabs(t.fs_pos_n), fc = fabs(t.fc_pos_n), vs = fabs(t.vs_pos_mps);
        double mu = t.muv_pos_nspm, f = 0.5 * fs;
        stuck_force = f;
        CHECK(stuck_run(INDSIM_FRICTION_TANH, 10000, 1000, force_const, 0.01, &t, &dx, 1000,
                        &vmin, &vmax, &st) == 0,
              "run");
#define FF(v) (mu * (v) + tanh((v) / eps) * (fc + (fs - fc) * exp(-(v) / vs)))
        /* Ff is increasing and concave on [0, v_c] (tanh'' g and 2 tanh' g' outweigh
         * tanh g''), so the chord and the tangent at v_c bound the approach from rest:
         * v_c (1 - e^(-t/tau2)) <= v <= v_c (1 - e^(-t/tau1)), tau1 = M v_c / F,
         * tau2 = M / Ff'(v_c). */
        double lo = 0, hi = 100 * eps;
        for (int i = 0; i < 200; i++) {
            double mid = 0.5 * (lo + hi);
            *(FF(mid) < f ? &lo : &hi) = mid;
        }
        double vc = 0.5 * (lo + hi), h = 1e-6 * vc;
        double dff = (FF(vc + h) - FF(vc - h)) / (2 * h);
#undef FF
        double tau1 = t.mass_kg * vc / f, tau2 = t.mass_kg / dff;
        double upper = vc * (T - tau1 * (1 - exp(-T / tau1)));
        double lower = vc * (T - tau2 * (1 - exp(-T / tau2)));
        /* The velocity relaxes within tau2, so a velocity error moves x by at most
         * tau2 dv: the integration bound is steps (tol_x + tau2 tol_v). */
        double tol = (double)st.steps * (tol_x + tau2 * tol_v);
        CHECK(dx <= upper + tol && dx >= lower - tol,
              "moved %.9g m, bounds %.9g .. %.9g (+- %.2g)", dx, lower, upper, tol);
        CHECK(vmin >= 0, "v went negative: %g", vmin);
        printf("# v_c = %.4g m/s (eps atanh(F/Fs) = %.4g), moved %.5g nm in %.1f s (bounds "
               "%.5g .. %.5g, +- %.2g)\n",
               vc, eps * atanh(0.5), dx * 1e9, T, lower * 1e9, upper * 1e9, tol * 1e9);
    }
    CHECK_CASE("lugre: a slow ramp to F < Fs follows x = -(G/sigma0) ln(1 - F/G), then stays")
    {
        /* Quasi-static (M a, sigma1 dz/dt and mu v negligible): sigma0 z = F, and with
         * v >= 0, dz/dx = 1 - sigma0 z / G, z(0) = 0, so x = -(G/sigma0) ln(1 - F/G),
         * G = g(v) = Fs at creep speeds. The neglected forces are at most
         * (sigma1 + mu) v + M a with v ~ Fdot / (sigma0 (1 - F/G)); they shift x by
         * dF / (sigma0 (1 - F/G)). */
        struct indsim_opts o = indsim_defaults();
        struct indsim_truth t;
        struct indsim_state st;
        double dx_ramp, vmin, vmax, T = 2.0, rate = 1000;
        CHECK(bare_truth(&t, NULL) == 0, "truth");
        double fs = fabs(t.fs_pos_n), f = 0.5 * fs, m = t.mass_kg;
        double sigma0 = fmax(fs, fabs(t.fs_neg_n)) / o.lugre_z_break_m;
        double sigma1 = 2 * o.lugre_zeta * sqrt(sigma0 * m), mu = t.muv_pos_nspm;
        stuck_force = f;
        int n = (int)(T * rate);
        CHECK(stuck_run(INDSIM_FRICTION_LUGRE, rate, n, force_ramp, 0.01, &t, &dx_ramp, n / 2,
                        &vmin, &vmax, &st) == 0,
              "run");
        double want = -(fs / sigma0) * log(1 - f / fs);
        double slope = 1 / (sigma0 * (1 - f / fs)); /* dx/dF at the end */
        double vq = f / (T / 2) * slope;            /* the ramp's creep speed */
        double dyn = ((sigma1 + mu) * vq) * slope;  /* neglected, as x */
        /* Integration: x errors stay, z errors shift the equilibrium by dz / (1 - F/G), v
         * errors die out in the critically damped bristle, moving x by at most 2 dv / w. */
        double w = sqrt(sigma0 * (1 - f / fs) / m);
        double tol = (double)st.steps * (tol_x + tol_z / (1 - f / fs) + 2 * tol_v / w);
        CHECK(fabs(dx_ramp - want) <= dyn + tol,
              "at the end of the ramp %.9g m, want %.9g "
              "+- %.2g (dynamics) +- %.2g (integration)",
              dx_ramp, want, dyn, tol);
        double dx_end = st.x_motor_m - t.x0_m;
        /* Held: what is left is the ramp's creep speed dying out, vq / w. */
        CHECK(fabs(dx_end - dx_ramp) <= vq / w + tol, "moved %.3g m more while held",
              dx_end - dx_ramp);
        CHECK(vmin >= -(double)st.steps * tol_v, "v went negative (%g): the premise", vmin);
        printf("# z_break %.2g m: %.5g nm at %.1f N (closed form %.5g, +- %.2g dynamics, "
               "+- %.2g integration), %.3g nm more while held; %llu steps\n",
               o.lugre_z_break_m, dx_ramp * 1e9, f, want * 1e9, dyn * 1e9, tol * 1e9,
               (dx_end - dx_ramp) * 1e9, (unsigned long long)st.steps);
    }
    CHECK_CASE("lugre: after a force step below break-away the axis comes to rest")
    {
        struct indsim_truth t;
        struct indsim_state st;
        double dx_half, vmin, vmax;
        CHECK(bare_truth(&t, NULL) == 0, "truth");
        stuck_force = 0.9 * fabs(t.fs_pos_n);
        CHECK(stuck_run(INDSIM_FRICTION_LUGRE, 10000, 2000, force_const, 0.01, &t, &dx_half,
                        1000, &vmin, &vmax, &st) == 0,
              "run");
        double dx = st.x_motor_m - t.x0_m;
        CHECK(fabs(dx - dx_half) <= (double)st.steps * (tol_x + tol_z),
              "still moving: %.3g m in the second 0.1 s", dx - dx_half);
        printf("# 0.9 Fs: %.4g nm, then %.3g nm in the second 0.1 s\n", dx * 1e9,
               (dx - dx_half) * 1e9);
    }
}

static void test_compliance(void)
{
    CHECK_CASE("compliance: motor - table = f [C1 (Lt - x_t) + C2] (eq. 9)")
    {
        static const char *const sets[] = {"compliance=on", NULL};
        struct indsim_truth t;
        CHECK(bare_truth(&t, sets) == 0, "truth");
        struct indsim_axis *a = axis(&t, INDSIM_FRICTION_LUGRE, 10000);
        if (!a)
            break;
        struct indsim_state st;
        struct hb_err e = {0};
        double worst = 0;
        for (int k = 0; k < 2000; k++) {
            double u = k < 1000 ? 0.5 : -0.8;
            CHECK(indsim_axis_advance(a, u, &e) == 0, "%s", e.msg);
            indsim_axis_state(a, &st);
            double f = u * drive_gain(&t);
            CHECK(fabs(st.force_n - f) <= 1e-12 * fabs(f), "force %g vs %g", st.force_n, f);
            double want = f * (t.c1_per_n * (t.lt_m - st.x_table_m) + t.c2_m_per_n);
            /* The fixed point is solved to 1e-16 relative: round-off of the positions. */
            double tol = 8 * DBL_EPSILON * t.stroke_m;
            worst = fmax(worst, fabs(want));
            if (fabs(st.x_motor_m - st.x_table_m - want) > tol) {
                CHECK_NEAR(st.x_motor_m - st.x_table_m, want, tol);
                break;
            }
        }
        printf("# wind-up up to %.3g um\n", worst * 1e6);
        indsim_axis_free(a);
    }
}

static void test_backlash(void)
{
    CHECK_CASE("backlash: the table waits until the motor has crossed the play")
    {
        static const char *const sets[] = {"backlash=on", "backlash_m=5e-6", NULL};
        struct indsim_truth t;
        CHECK(bare_truth(&t, sets) == 0, "truth");
        struct indsim_axis *a = axis(&t, INDSIM_FRICTION_LUGRE, 10000);
        if (!a)
            break;
        /* +u for T1, then -2u: the motor turns at 1.5 T1, inside a sample period, at
         * x_max = x0 + 0.75 a T1^2. */
        double b = t.backlash_m, u = 0.05, acc = u * drive_gain(&t) / t.mass_kg;
        int n1 = 201;
        double t1 = n1 * 1e-4, xmax = t.x0_m + 0.75 * acc * t1 * t1;
        struct indsim_state st;
        struct hb_err e = {0};
        int waited = 0;
        for (int k = 0; k < 4 * n1; k++) {
            CHECK(indsim_axis_advance(a, k < n1 ? u : -2 * u, &e) == 0, "%s", e.msg);
            indsim_axis_state(a, &st);
            double tt = st.t_s, xm;
            if (tt <= t1)
                xm = t.x0_m + 0.5 * acc * tt * tt;
            else
                xm = t.x0_m + 0.5 * acc * t1 * t1 + acc * t1 * (tt - t1) -
                     acc * (tt - t1) * (tt - t1);
            double want;
            if (tt <= 1.5 * t1) /* forwards: the play starts centred */
                want = xm <= t.x0_m + 0.5 * b ? t.x0_m : xm - 0.5 * b;
            else if (xm > xmax - b) /* back across the gap: the table waits */
                want = xmax - 0.5 * b, waited++;
            else
                want = xm + 0.5 * b;
            double tol = x_bound(&st, xm);
            CHECK(fabs(st.x_motor_m - xm) <= tol, "motor %.9g vs %.9g at %g s", st.x_motor_m,
                  xm, tt);
            if (fabs(st.x_table_m - want) > 2 * tol) {
                CHECK_NEAR(st.x_table_m, want, 2 * tol);
                printf("#   at t = %.4f s, motor %.9g\n", tt, st.x_motor_m);
                break;
            }
        }
        CHECK(waited > 10, "the table waited only %d samples", waited);
        printf("# turn at %.4f s, table held for %d samples\n", 1.5 * t1, waited);
        indsim_axis_free(a);
    }
}

static void test_lead_error(void)
{
    CHECK_CASE("lead error: table = nut + A sin(2 pi nut / P + phase)")
    {
        static const char *const sets[] = {"lead_error=on", "lead_error_phase_rad=0.7", NULL};
        struct indsim_truth t;
        CHECK(bare_truth(&t, sets) == 0, "truth");
        struct indsim_axis *a = axis(&t, INDSIM_FRICTION_LUGRE, 10000);
        if (!a)
            break;
        struct indsim_state st;
        struct hb_err e = {0};
        for (int k = 0; k < 2000; k++) {
            CHECK(indsim_axis_advance(a, 0.5, &e) == 0, "%s", e.msg);
            indsim_axis_state(a, &st);
            double want = st.x_motor_m +
                          t.lead_error_m * sin(2 * M_PI * st.x_motor_m / t.lead_error_period_m +
                                               t.lead_error_phase_rad);
            if (fabs(st.x_table_m - want) > 4 * DBL_EPSILON * t.stroke_m) {
                CHECK_NEAR(st.x_table_m, want, 4 * DBL_EPSILON * t.stroke_m);
                break;
            }
        }
        printf("# %.2f periods of the lead error\n",
               (st.x_motor_m - t.x0_m) / t.lead_error_period_m);
        indsim_axis_free(a);
    }
}

static void test_delay(void)
{
    static const struct {
        double rate, delay;
    } cases[] = {{10000, 0.0025}, {1000, 0.0025}, {1000, 0.00037}, {500, 0.005}};
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        CHECK_CASE("feedback delay %.2f ms at %.0f Hz: the scale reads the table d earlier",
                   cases[c].delay * 1e3, cases[c].rate)
        {
            char set[64];
            snprintf(set, sizeof set, "scale_delay_s=%.17g", cases[c].delay);
            const char *const sets[] = {"feedback_delay=on", set, NULL};
            struct indsim_truth t;
            CHECK(bare_truth(&t, sets) == 0, "truth");
            struct indsim_axis *a = axis(&t, INDSIM_FRICTION_LUGRE, cases[c].rate);
            if (!a)
                break;
            struct indsim_opts o = indsim_defaults();
            o.motor_noise_m = o.scale_noise_m = 0;
            double u = 0.5, acc = u * drive_gain(&t) / t.mass_kg, d = cases[c].delay;
            struct indsim_state st;
            struct hb_err e = {0};
            int n = (int)(0.05 * cases[c].rate);
            for (int k = 0; k < n; k++) {
                CHECK(indsim_axis_advance(a, u, &e) == 0, "%s", e.msg);
                indsim_axis_state(a, &st);
                double td = st.t_s - d;
                double want = td <= 0 ? t.x0_m : t.x0_m + 0.5 * acc * td * td;
                double motor, scale;
                indsim_axis_read(a, &o, &motor, &scale);
                CHECK(scale == st.x_scale_m && motor == st.x_motor_m,
                      "quantisation off, no noise: readings are the positions");
                if (fabs(st.x_scale_m - want) > x_bound(&st, want)) {
                    CHECK_NEAR(st.x_scale_m, want, x_bound(&st, want));
                    break;
                }
            }
            indsim_axis_free(a);
        }
    }
}

static void test_quantisation(void)
{
    CHECK_CASE("quantisation: readings are floor(x / res) res")
    {
        static const char *const sets[] = {"quantisation=on", NULL};
        struct indsim_truth t;
        CHECK(bare_truth(&t, sets) == 0, "truth");
        struct indsim_axis *a = axis(&t, INDSIM_FRICTION_LUGRE, 10000);
        if (!a)
            break;
        struct indsim_opts o = indsim_defaults();
        o.motor_noise_m = o.scale_noise_m = 0;
        double rm = t.lead_m / (double)t.motor_counts_per_rev, rs = t.scale_res_m;
        struct indsim_state st;
        struct hb_err e = {0};
        for (int k = 0; k < 500; k++) {
            CHECK(indsim_axis_advance(a, 0.2, &e) == 0, "%s", e.msg);
            indsim_axis_state(a, &st);
            double m, s;
            indsim_axis_read(a, &o, &m, &s);
            if (m != floor(st.x_motor_m / rm) * rm || s != floor(st.x_scale_m / rs) * rs ||
                !(st.x_motor_m - m >= 0 && st.x_motor_m - m < rm * (1 + 1e-9))) {
                CHECK(0, "motor %.15g -> %.15g, scale %.15g -> %.15g", st.x_motor_m, m,
                      st.x_scale_m, s);
                break;
            }
        }
        indsim_axis_free(a);
    }
}

#define REC_COLS 8

/* Reads a CSV written by indsim_run into rows of up to REC_COLS numbers; empty fields are
 * NaN. */
static int read_csv(const char *path, char *header, size_t hlen, double (*rows)[REC_COLS],
                    int max, int *ncols)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return -1;
    char line[512];
    if (!fgets(header, (int)hlen, f)) {
        fclose(f);
        return -1;
    }
    header[strcspn(header, "\n")] = 0;
    int n = 0;
    while (n < max && fgets(line, sizeof line, f)) {
        int c = 0;
        char *p = line;
        while (c < REC_COLS) {
            char *end;
            double v = strtod(p, &end);
            rows[n][c++] = end == p ? NAN : v;
            p = strchr(end, ',');
            if (!p)
                break;
            p++;
        }
        *ncols = c;
        n++;
    }
    fclose(f);
    return n;
}

static void test_run(void)
{
    char path[] = "/tmp/test_indsim_XXXXXX";
    int fd = mkstemp(path);
    if (fd >= 0)
        close(fd);
    static double rows[2000][REC_COLS];
    char header[256];
    int ncols = 0;

    CHECK_CASE("run: row k+1's readings follow from row k's command (docs/doctor.md 1)")
    {
        struct indsim_opts o = indsim_defaults();
        o.rate_hz = 1000;
        o.duration_s = 1.5;
        o.jitter_ns = 0;
        struct hb_err e = {0};
        int64_t n = indsim_run(&o, path, &e);
        CHECK(n == 1500, "rows %lld: %s", (long long)n, e.msg);
        int got = read_csv(path, header, sizeof header, rows, 2000, &ncols);
        CHECK(got == 1500 && ncols == 5, "read %d rows of %d columns", got, ncols);
        CHECK(strcmp(header, "t_s,u_V,x_motor_m,x_table_m,x_ref_m") == 0, "header '%s'",
              header);
        /* The same axis, driven by the recorded commands, reads what the next rows say
         * (the noise is a function of the sample number, so it repeats). */
        struct indsim_truth t;
        struct indsim_axis *a = NULL;
        CHECK(indsim_truth_resolve(&o, &t, &e) == 0, "%s", e.msg);
        CHECK(indsim_axis_new(&a, &t, &o, &e) == 0, "%s", e.msg);
        if (!a || got != 1500)
            break;
        for (int k = 0; k < got; k++) {
            double m, s;
            indsim_axis_read(a, &o, &m, &s);
            if (fabs(rows[k][2] - m) > 1e-12 || fabs(rows[k][3] - s) > 1e-12 ||
                fabs(rows[k][0] - k * 1e-3) > 1e-12) {
                CHECK(0, "row %d: t %.15g motor %.15g scale %.15g, replay %.15g %.15g", k,
                      rows[k][0], rows[k][2], rows[k][3], m, s);
                break;
            }
            CHECK(indsim_axis_advance(a, rows[k][1], &e) == 0, "%s", e.msg);
        }
        CHECK(fabs(rows[0][2] - t.x0_m) < 1e-8 && rows[0][4] == t.x0_m, "row 0 not at rest");
        double fe = 0;
        for (int k = 0; k < got; k++)
            fe = fmax(fe, fabs(rows[k][4] - rows[k][2]));
        CHECK(fe > 1e-6 && fe < 100e-6, "peak following error %.3g um", fe * 1e6);
        indsim_axis_free(a);
    }
    CHECK_CASE("run: one sensor (none, empty, equal) and jitter")
    {
        static const char *const want[] = {"", "t_s,u_V,x_motor_m,x_ref_m",
                                           "t_s,u_V,x_motor_m,x_table_m,x_ref_m",
                                           "t_s,u_V,x_motor_m,x_table_m,x_ref_m"};
        for (int s = INDSIM_ONE_NONE; s <= INDSIM_ONE_EQUAL; s++) {
            struct indsim_opts o = indsim_defaults();
            o.rate_hz = 1000;
            o.duration_s = 0.3;
            o.sensors = (enum indsim_sensors)s;
            o.jitter_ns = 30;
            struct hb_err e = {0};
            CHECK(indsim_run(&o, path, &e) == 300, "%s", e.msg);
            int got = read_csv(path, header, sizeof header, rows, 2000, &ncols);
            CHECK(got == 300 && strcmp(header, want[s]) == 0, "sensors %d: header '%s'", s,
                  header);
            double jmax = 0;
            for (int k = 0; k < got; k++) {
                jmax = fmax(jmax, fabs(rows[k][0] - k * 1e-3));
                if (s == INDSIM_ONE_EMPTY)
                    CHECK(isnan(rows[k][3]), "row %d: x_table_m not empty", k);
                if (s == INDSIM_ONE_EQUAL)
                    CHECK(rows[k][3] == rows[k][2], "row %d: x_table_m != x_motor_m", k);
            }
            /* 30 ns RMS over 300 samples: some above 10 ns, none beyond 7 sigma. */
            CHECK(jmax > 10e-9 && jmax < 210e-9, "largest jitter %.3g ns", jmax * 1e9);
        }
    }
    CHECK_CASE("run: a controller slower than the clock (ctrl_hz) holds its command between "
               "its ticks; a rate that does not divide the clock's is refused")
    {
        struct indsim_opts o = indsim_defaults();
        o.rate_hz = 10000;
        o.ctrl_hz = 2500;
        o.duration_s = 0.15;
        o.adc_noise_v = 0, o.adc_bits = 0; /* the command as the controller wrote it */
        struct hb_err e = {0};
        CHECK(indsim_run(&o, path, &e) == 1500, "%s", e.msg);
        int got = read_csv(path, header, sizeof header, rows, 2000, &ncols);
        int held = 0, ticks = 0;
        for (int k = 1; k < got; k++) {
            if (k % 4)
                held += rows[k][1] == rows[k - 1][1];
            else
                ticks += rows[k][1] != rows[k - 1][1];
        }
        /* every sample between ticks repeats the command; after the start (0.1 s) the
         * loop moves it at nearly every tick */
        CHECK(got == 1500 && held == 1500 - 375, "%d of %d samples held", held, 1500 - 375);
        CHECK(ticks > 100, "the command changed at %d of 374 ticks", ticks);
        o.ctrl_hz = 3000;
        CHECK(indsim_run(&o, path, &e) == -EINVAL && strstr(e.msg, "controller rate 3000"),
              "%s", e.msg);
    }
    CHECK_CASE("truth: written, read back, written again: the same file")
    {
        char p2[] = "/tmp/test_indsim_XXXXXX";
        int fd2 = mkstemp(p2);
        if (fd2 >= 0)
            close(fd2);
        struct indsim_truth t, back;
        struct hb_err e = {0};
        indsim_truth_emps(&t, 0.05);
        CHECK(indsim_truth_write(&t, path, "a comment\nof two lines", &e) == 0, "%s", e.msg);
        CHECK(indsim_truth_load(&back, path, &e) == 0, "%s", e.msg);
        CHECK(indsim_truth_write(&back, p2, "a comment\nof two lines", &e) == 0, "%s", e.msg);
        char cmd[200];
        snprintf(cmd, sizeof cmd, "cmp -s %s %s", path, p2);
        CHECK(system(cmd) == 0, "%s and %s differ", path, p2);
        CHECK(back.fc_pos_n == t.fc_pos_n && back.kt_nm_per_v == t.kt_nm_per_v, "values");
        unlink(p2);
    }
    CHECK_CASE("errors: unknown key, bad value, a profile leaving the stroke")
    {
        struct indsim_opts o = indsim_defaults();
        struct indsim_truth t;
        struct hb_err e = {0};
        o.sets[0] = "plant.mass_kg=80";
        o.nsets = 1;
        CHECK(indsim_truth_resolve(&o, &t, &e) == -EINVAL && strstr(e.msg, "plant.mass_kg"),
              "%s", e.msg);
        o.sets[0] = "backlash=maybe";
        CHECK(indsim_truth_resolve(&o, &t, &e) == -EINVAL && strstr(e.msg, "maybe"), "%s",
              e.msg);
        o.nsets = 0;
        o.amplitude_m = 0.1;
        o.duration_s = 0.1;
        CHECK(indsim_run(&o, path, &e) == -EINVAL && strstr(e.msg, "stroke"), "%s", e.msg);
    }
    unlink(path);
}

/* ---------------------------------------------------------------- ctrld and --ref */

typedef void (*ref_fn)(double t, const void *ctx, double *x, double *v, double *a);

/* Writes n rows of fn at rate as a reference file (indsim_ref_load's format). */
static int write_ref(const char *path, double rate, int n, ref_fn fn, const void *ctx)
{
    FILE *f = fopen(path, "w");
    if (!f)
        return -1;
    fprintf(f, "t_s,x_ref_m,v_ref_mps,a_ref_mps2\n");
    for (int k = 0; k < n; k++) {
        double t = k / rate, x, v, a;
        fn(t, ctx, &x, &v, &a);
        fprintf(f, "%.17g,%.17g,%.17g,%.17g\n", t, x, v, a);
    }
    return fclose(f) == 0 ? 0 : -1;
}

/* From rest at x0: constant acceleration to v, then v. */
struct ramp {
    double x0, v, acc;
};

static void ramp_at(double t, const void *ctx, double *x, double *v, double *a)
{
    const struct ramp *r = ctx;
    double acc = copysign(r->acc, r->v), ta = r->v / acc;
    if (t < ta)
        *x = r->x0 + 0.5 * acc * t * t, *v = acc * t, *a = acc;
    else
        *x = r->x0 + 0.5 * acc * ta * ta + r->v * (t - ta), *v = r->v, *a = 0;
}

/* x0 + A (1 - cos w t): from rest, reversals at t = P/2 (to -) and t = P (to +). */
struct wave {
    double x0, amp, period;
};

static void wave_at(double t, const void *ctx, double *x, double *v, double *a)
{
    const struct wave *c = ctx;
    double w = 2 * M_PI / c->period;
    *x = c->x0 + c->amp * (1 - cos(w * t));
    *v = c->amp * w * sin(w * t);
    *a = c->amp * w * w * cos(w * t);
}

/* Runs o and reads its record into a fresh array of max rows. */
static double (*run_record(const struct indsim_opts *o, const char *out, int max, int *got,
                           char *header, size_t hlen))[REC_COLS]
{
    double(*rows)[REC_COLS] = malloc((size_t)max * sizeof *rows);
    struct hb_err e = {0};
    int ncols = 0;
    *got = -1;
    if (!rows)
        return NULL;
    int64_t n = indsim_run(o, out, &e);
    if (n < 0) {
        CHECK_FAIL("%s", e.msg);
        return rows;
    }
    *got = read_csv(out, header, hlen, rows, max, &ncols);
    return rows;
}

static void test_ctrld(void)
{
    char ref[] = "/tmp/test_indsim_ref_XXXXXX", out[] = "/tmp/test_indsim_out_XXXXXX";
    int fd = mkstemp(ref);
    if (fd >= 0)
        close(fd);
    fd = mkstemp(out);
    if (fd >= 0)
        close(fd);
    char header[256];
    const double rate = 10000;
    const struct indsim_ctrld g = indsim_defaults().ctrld;

    static const struct {
        double v;
        enum indsim_loop loop;
    } ramps[] = {
        {0.010, INDSIM_LOOP_SEMI}, {-0.020, INDSIM_LOOP_SEMI}, {0.010, INDSIM_LOOP_FULL}};
    for (size_t r = 0; r < sizeof ramps / sizeof ramps[0]; r++) {
        CHECK_CASE("ctrld, %s loop, ramp at %+g mm/s, friction on: x_ref - x_fb settles to "
                   "(1 - kvff) v / kp and u to Ff(v) / Kf (within 2 %%)",
                   ramps[r].loop == INDSIM_LOOP_FULL ? "full" : "semi", ramps[r].v * 1e3)
        {
            struct indsim_truth t;
            struct hb_err e = {0};
            CHECK(indsim_truth_load(&t, PAPER, &e) == 0, "%s", e.msg);
            struct ramp rp = {.x0 = t.x0_m, .v = ramps[r].v, .acc = 0.5};
            int n = (int)(1.0 * rate);
            CHECK(write_ref(ref, rate, n, ramp_at, &rp) == 0, "writing %s", ref);
            struct indsim_opts o = indsim_defaults();
            o.controller = INDSIM_CTRL_CTRLD;
            o.ctrld.loop = ramps[r].loop;
            o.ref_path = ref;
            o.true_table = true;
            int got;
            double(*rows)[REC_COLS] = run_record(&o, out, n + 1, &got, header, sizeof header);
            CHECK(got == n, "%d rows, want %d", got, n);
            if (!rows || got != n) {
                free(rows);
                break;
            }
            CHECK(strcmp(header, "t_s,u_V,x_motor_m,x_table_m,x_ref_m,x_table_true_m") == 0,
                  "header '%s'", header);
            /* At rest at the reference's start; the reference column is the file's. */
            double res = t.lead_m / (double)t.motor_counts_per_rev;
            CHECK(rows[0][5] == rp.x0 && fabs(rows[0][2] - rp.x0) <= res + 10 * o.motor_noise_m,
                  "row 0: table %.15g motor %.15g, not at rest at %.15g", rows[0][5],
                  rows[0][2], rp.x0);
            double xr, vr, ar;
            ramp_at(0.5, &rp, &xr, &vr, &ar);
            CHECK(fabs(rows[5000][4] - xr) <= 1e-12, "x_ref_m %.15g, the file's %.15g",
                  rows[5000][4], xr);
            /* Steady state, the last 0.2 s: v_fb = v, so the integral has taken the
             * friction, the velocity error is 0 and v_cmd = v. */
            int fb = ramps[r].loop == INDSIM_LOOP_FULL ? 3 : 2, cnt = 0;
            double esum = 0, usum = 0;
            for (int k = (int)(0.8 * rate); k < n; k++, cnt++) {
                esum += rows[k][4] - rows[k][fb];
                usum += rows[k][1];
            }
            double e_ss = esum / cnt, u_ss = usum / cnt, v = ramps[r].v;
            double e_cf = (1 - g.kvff) * v / g.kp;
            /* LuGre in steady sliding: Ff = g(v) + mu v (indsim.h), this direction's. */
            bool pos = v > 0 || !t.friction_asymmetry;
            double fc = fabs(pos ? t.fc_pos_n : t.fc_neg_n),
                   fs = fabs(pos ? t.fs_pos_n : t.fs_neg_n);
            double vs = fabs(pos ? t.vs_pos_mps : t.vs_neg_mps);
            double mu = pos ? t.muv_pos_nspm : t.muv_neg_nspm;
            double ff = copysign(fc + (fs - fc) * exp(-fabs(v) / vs), v) + mu * v;
            double u_cf = ff / drive_gain(&t);
            CHECK(fabs(e_ss - e_cf) <= 0.02 * fabs(e_cf), "error %.6g um, closed form %.6g um",
                  e_ss * 1e6, e_cf * 1e6);
            CHECK(fabs(u_ss - u_cf) <= 0.02 * fabs(u_cf), "u %.6g V, Ff / Kf = %.6g V", u_ss,
                  u_cf);
            printf("# steady following error %.4f um, closed form (1 - kvff) v / kp = %.4f um "
                   "(%+.3f %%); u %.5f V, Ff / Kf %.5f V\n",
                   e_ss * 1e6, e_cf * 1e6, 100 * (e_ss / e_cf - 1), u_ss, u_cf);
            free(rows);
        }
    }

    CHECK_CASE("ctrld: the loops run every servo_frames samples, the output held between; "
               "a --ctrl-hz other than the servo rate is refused")
    {
        struct indsim_truth t;
        struct hb_err e = {0};
        CHECK(indsim_truth_load(&t, PAPER, &e) == 0, "%s", e.msg);
        struct ramp rp = {.x0 = t.x0_m, .v = 0.01, .acc = 0.5};
        CHECK(write_ref(ref, rate, 600, ramp_at, &rp) == 0, "writing %s", ref);
        for (int sf = 2; sf <= 3; sf++) {
            struct indsim_opts o = indsim_defaults();
            o.controller = INDSIM_CTRL_CTRLD;
            o.ctrld.servo_frames = sf;
            o.ref_path = ref;
            o.adc_noise_v = 0, o.adc_bits = 0; /* the command as the controller wrote it */
            int got, held = 0, ticks = 0;
            double(*rows)[REC_COLS] = run_record(&o, out, 601, &got, header, sizeof header);
            CHECK(got == 600, "%d rows", got);
            for (int k = 1; rows && k < got; k++) {
                if (k % sf)
                    held += rows[k][1] == rows[k - 1][1];
                else
                    ticks += rows[k][1] != rows[k - 1][1];
            }
            int nt = (600 + sf - 1) / sf;
            CHECK(held == 599 - (nt - 1), "servo_frames %d: %d of %d samples held", sf, held,
                  599 - (nt - 1));
            CHECK(ticks == nt - 1, "servo_frames %d: the command changed at %d of %d ticks", sf,
                  ticks, nt - 1);
            free(rows);
        }
        struct indsim_opts o = indsim_defaults();
        o.controller = INDSIM_CTRL_CTRLD;
        o.ref_path = ref;
        o.ctrl_hz = 2500;
        CHECK(indsim_run(&o, out, &e) == -EINVAL && strstr(e.msg, "servo_frames"), "%s", e.msg);
    }

    CHECK_CASE("ctrld: a reversal with Coulomb friction gives a spike in the position error "
               "after it; without Coulomb and Stribeck friction none")
    {
        struct indsim_truth t;
        struct hb_err e = {0};
        CHECK(indsim_truth_load(&t, PAPER, &e) == 0, "%s", e.msg);
        struct wave w = {.x0 = t.x0_m, .amp = 0.005, .period = 1.0};
        int n = (int)(1.2 * rate);
        CHECK(write_ref(ref, rate, n, wave_at, &w) == 0, "writing %s", ref);
        /* The spike's scale: the deviation at which the proportional paths alone would
         * supply the friction's jump at the reversal, dF / (Kf kv kp), dF the break-away
         * force of the new direction plus the Coulomb force of the old one (97 um here).
         * The integral takes the jump over about 1 / ki, so the spike is a fraction of it;
         * without Coulomb friction the error follows (1 - kvff) v_ref / kp smoothly. */
        double kf = drive_gain(&t);
        double df_up = fabs(t.fs_pos_n) + fabs(t.fc_neg_n),
               df_dn = fabs(t.fs_neg_n) + fabs(t.fc_pos_n);
        double spike[2][2]; /* [friction on/off][reversal to -, to +] */
        for (int on = 1; on >= 0; on--) {
            struct indsim_opts o = indsim_defaults();
            o.controller = INDSIM_CTRL_CTRLD;
            o.ref_path = ref;
            o.true_table = true;
            if (!on) {
                o.sets[0] = "coulomb=off", o.sets[1] = "stribeck=off";
                o.nsets = 2;
            }
            int got;
            double(*rows)[REC_COLS] = run_record(&o, out, n + 1, &got, header, sizeof header);
            CHECK(got == n, "%d rows", got);
            for (int r = 0; r < 2; r++) {
                double tr = (r + 1) * 0.5 * w.period, sgn = r ? 1 : -1, base = 0, peak = -1;
                /* s (e - e_lin) over 0.1 s from the reversal, against its value there */
                for (int k = (int)(tr * rate); rows && got == n && k < (int)((tr + 0.1) * rate);
                     k++) {
                    double xr, vr, ar;
                    wave_at(k / rate, &w, &xr, &vr, &ar);
                    double d = sgn * (rows[k][4] - rows[k][2] - (1 - g.kvff) * vr / g.kp);
                    if (k == (int)(tr * rate))
                        base = d;
                    peak = fmax(peak, d - base);
                }
                spike[on][r] = peak;
            }
            free(rows);
        }
        for (int r = 0; r < 2; r++) {
            double scale = (r ? df_up : df_dn) / (kf * g.kv * g.kp);
            CHECK(spike[1][r] >= 0.2 * scale,
                  "reversal to %c with friction: spike %.3g um < "
                  "0.2 dF / (Kf kv kp) = %.3g um",
                  r ? '+' : '-', spike[1][r] * 1e6, 0.2 * scale * 1e6);
            CHECK(spike[0][r] >= 0 && spike[0][r] <= 0.05 * scale,
                  "reversal to %c without: spike %.3g um > 0.05 dF / (Kf kv kp) = %.3g um",
                  r ? '+' : '-', spike[0][r] * 1e6, 0.05 * scale * 1e6);
            printf("# reversal to %c at %.1f s: spike %.2f um with friction, %.3f um without "
                   "(dF / (Kf kv kp) = %.1f um)\n",
                   r ? '+' : '-', (r + 1) * 0.5 * w.period, spike[1][r] * 1e6,
                   spike[0][r] * 1e6, scale * 1e6);
        }
    }
    unlink(ref);
    unlink(out);
}

static void test_ref_errors(void)
{
    char ref[] = "/tmp/test_indsim_ref_XXXXXX", out[] = "/tmp/test_indsim_out_XXXXXX";
    int fd = mkstemp(ref);
    if (fd >= 0)
        close(fd);
    fd = mkstemp(out);
    if (fd >= 0)
        close(fd);
    static const struct {
        const char *what, *text;
        int line;
        const char *says;
    } bad[] = {
        {"a missing column", "t_s,x_ref_m,v_ref_mps\n0,0.075,0\n", 1, "a_ref_mps2"},
        {"NaN",
         "t_s,x_ref_m,v_ref_mps,a_ref_mps2\n0,0.075,0,0\n0.0001,0.075,0,0\n"
         "0.0002,0.075,nan,0\n",
         4, "v_ref_mps = 'nan'"},
        {"infinity", "t_s,a_ref_mps2,x_ref_m,v_ref_mps\n0,0,0.075,0\n0.0001,0,inf,0\n", 3,
         "x_ref_m = 'inf'"},
        {"a jump in time",
         "t_s,x_ref_m,v_ref_mps,a_ref_mps2\n0,0.075,0,0\n0.0001,0.075,0,0\n"
         "0.0002,0.075,0,0\n0.00035,0.075,0,0\n",
         5, "t_s = 0.00035"},
        {"another rate", "t_s,x_ref_m,v_ref_mps,a_ref_mps2\n0,0.075,0,0\n0.001,0.075,0,0\n", 3,
         "expected 0.0001"},
        {"a start after 0", "t_s,x_ref_m,v_ref_mps,a_ref_mps2\n0.5,0.075,0,0\n", 2,
         "t_s = 0.5"},
        {"a short row", "t_s,x_ref_m,v_ref_mps,a_ref_mps2\n0,0.075,0,0\n0.0001,0.075,0\n", 3,
         "3 fields"},
        {"an empty line inside",
         "t_s,x_ref_m,v_ref_mps,a_ref_mps2\n0,0.075,0,0\n\n"
         "0.0001,0.075,0,0\n",
         3, "empty line"},
        {"a position outside the stroke",
         "t_s,x_ref_m,v_ref_mps,a_ref_mps2\n0,0.075,0,0\n"
         "0.0001,0.2,0,0\n",
         3, "outside the stroke"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        CHECK_CASE("ref: %s is refused, the message naming the line", bad[i].what)
        {
            FILE *f = fopen(ref, "w");
            CHECK(f, "%s", ref);
            if (!f)
                break;
            fputs(bad[i].text, f);
            fclose(f);
            struct indsim_opts o = indsim_defaults();
            o.controller = INDSIM_CTRL_CTRLD;
            o.ref_path = ref;
            struct hb_err e = {0};
            char where[96];
            snprintf(where, sizeof where, "%s:%d:", ref, bad[i].line);
            int64_t rc = indsim_run(&o, out, &e);
            CHECK(rc == -EINVAL && strstr(e.msg, where) && strstr(e.msg, bad[i].says),
                  "rc %lld: '%s', want '%s' and '%s'", (long long)rc, e.msg, where,
                  bad[i].says);
            CHECK(access(out, F_OK) != 0 || unlink(out) == 0, "no record");
        }
    }
    CHECK_CASE("ref: a good file with trailing empty lines, CRLF and an extra column loads")
    {
        FILE *f = fopen(ref, "w");
        CHECK(f, "%s", ref);
        if (!f)
            break;
        fputs("note,t_s,x_ref_m,v_ref_mps,a_ref_mps2\r\nx,0,0.075,0,0\r\ny,0.0001,0.0751,1,"
              "2\r\n\n",
              f);
        fclose(f);
        struct indsim_ref *r = NULL;
        struct hb_err e = {0};
        CHECK(indsim_ref_load(&r, ref, 10000, &e) == 0, "%s", e.msg);
        CHECK(r && r->n == 2 && r->x_m[1] == 0.0751 && r->v_mps[1] == 1 && r->a_mps2[1] == 2,
              "read back");
        indsim_ref_free(r);
    }
    unlink(ref);
    unlink(out);
}

int main(void)
{
    test_free_acceleration();
    test_energy();
    test_viscous();
    test_stuck();
    test_compliance();
    test_backlash();
    test_lead_error();
    test_delay();
    test_quantisation();
    test_run();
    test_ctrld();
    test_ref_errors();
    return check_done();
}
