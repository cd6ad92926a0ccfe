/* test_plant: the plant model against closed-form results and the paper's numbers, and
 * the params files. Tolerances come from the integrator's documented error
 * (docs/model.md) or from rounding bounds, stated at each check.
 *
 * The friction case writes friction.csv and friction.png (the paper's Fig. 3), and the
 * deflection case deflection.csv, into $HIL_TEST_OUT (default build/test-out/plant/). */
#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "msg/flags.h"
#include "plant/plant.h"
#include "tests/check.h"

_Static_assert(PLANT_FLAG_STUCK == HIL_STATE_STUCK, "flags copy into the state message");
_Static_assert(PLANT_FLAG_END_LO == HIL_STATE_END_LO, "flags copy into the state message");
_Static_assert(PLANT_FLAG_END_HI == HIL_STATE_END_HI, "flags copy into the state message");

#define DT (1.0 / 80000)
#define SUB 8
#define FRAME (SUB * DT)
#define EPS DBL_EPSILON

/* The paper's numbers, typed here again so the library is checked against the paper,
 * not against itself. */
#define P_KT 0.0637
#define P_LB 0.004
#define P_FCP 61.5
#define P_FCN -59.2
#define P_FSP 78.1
#define P_FSN -84.3
#define P_VSP 1.02e-3
#define P_VSN -9.83e-4
#define P_MUP 1.42e3
#define P_MUN 1.48e3
#define P_C1 -8.644e-8
#define P_C2 1.035e-7
#define P_LT 0.150

static const char *g_out = "build/test-out/plant";

/* Eq. 3 with Table 1, exponent exp(-|v / vs|). */
static double eq3(double v)
{
    if (v >= 0)
        return P_MUP * v + P_FCP + (P_FSP - P_FCP) * exp(-fabs(v / P_VSP));
    return P_MUN * v + P_FCN + (P_FSN - P_FCN) * exp(-fabs(v / P_VSN));
}

/* dFf/dv of eq. 3. */
static double eq3_slope(double v)
{
    if (v >= 0)
        return P_MUP - (P_FSP - P_FCP) / P_VSP * exp(-fabs(v / P_VSP));
    return P_MUN + (P_FSN - P_FCN) / fabs(P_VSN) * exp(-fabs(v / P_VSN)) * -1.0;
}

static double ku(void)
{
    return P_KT * 2 * M_PI / P_LB; /* eq. 2: N per V */
}

static void mkdir_p(const char *path)
{
    char tmp[512];
    snprintf(tmp, sizeof tmp, "%s", path);
    for (char *p = tmp + 1; *p; p++)
        if (*p == '/') {
            *p = 0;
            mkdir(tmp, 0777);
            *p = '/';
        }
    mkdir(tmp, 0777);
}

static struct plant_params paper(void)
{
    struct plant_params p;
    plant_params_default(&p);
    return p;
}

static int init(struct plant *pl, const struct plant_params *p)
{
    struct hb_err e = {{0}};
    int rc = plant_init(pl, p, DT, &e);
    if (rc < 0)
        fprintf(stderr, "plant_init: %s\n", e.msg);
    return rc;
}

/* A PI velocity controller on the plant's velocity, one update per frame, as the paper's
 * constant-velocity friction measurement needs. Returns the command voltage. */
struct vctl {
    double kp, ki, integ;
};

static double vctl_step(struct vctl *c, double v_ref, double v)
{
    double err = v_ref - v;
    c->integ += c->ki * err * FRAME;
    double f = c->kp * err + c->integ;
    double volt = f / ku();
    return fmax(-10.0, fmin(10.0, volt));
}

/* Drives at v_ref for settle_s, then averages the drive force over win_s. Fills the mean
 * force, the velocity change over the window, the largest |v - v_ref| in it. */
struct cv_result {
    double f_mean, dv, vdev_max, v_mean;
};

static struct cv_result const_velocity(struct plant *pl, double v_ref, double settle_s,
                                       double win_s)
{
    struct vctl c = {20000.0, 20000.0 * 50, 0};
    struct plant_out o;
    plant_frame(pl, 0, true, 0, &o);
    int ns = (int)lround(settle_s / FRAME), nw = (int)lround(win_s / FRAME);
    for (int k = 0; k < ns; k++)
        plant_frame(pl, vctl_step(&c, v_ref, o.v_mps), true, SUB, &o);
    struct cv_result r = {0, 0, 0, 0};
    double v0 = o.v_mps, sum = 0, vsum = 0;
    for (int k = 0; k < nw; k++) {
        /* the force applied during this frame is the one computed from the last state */
        double volt = vctl_step(&c, v_ref, o.v_mps);
        plant_frame(pl, volt, true, SUB, &o);
        sum += o.f_drive_n;
        vsum += o.v_mps;
        r.vdev_max = fmax(r.vdev_max, fabs(o.v_mps - v_ref));
    }
    r.f_mean = sum / nw;
    r.v_mean = vsum / nw;
    r.dv = o.v_mps - v0;
    return r;
}

/* ---------------------------------------------------------------------------------- */

static void test_constant_force(void)
{
    CHECK_CASE("friction off: constant force gives x = F t^2 / (2 Ms)")
    {
        struct plant_params p = paper();
        p.coulomb = p.stribeck = p.viscous = false;
        p.compliance = false;
        struct plant pl;
        CHECK(init(&pl, &p) == 0, "init");
        const double volt = 0.8, F = volt * ku(); /* 80 N */
        struct plant_out o;
        int frames = 2000; /* 0.2 s */
        for (int k = 0; k < frames; k++)
            plant_frame(&pl, volt, true, SUB, &o);
        double t = frames * FRAME;
        double x_exact = p.x0_m + F * t * t / (2 * p.mass_kg);
        double v_exact = F * t / p.mass_kg;
        /* The scheme integrates a constant acceleration exactly (x gets the trapezoid
         * rule, exact for linear v). What is left is rounding: each of the N steps adds
         * at most 2 ulp to x and v. */
        double n = frames * SUB;
        CHECK_NEAR(o.x_motor_m, x_exact, 2 * n * EPS * fabs(x_exact));
        CHECK_NEAR(o.v_mps, v_exact, 2 * n * EPS * v_exact);
        CHECK_NEAR(o.a_mps2, F / p.mass_kg, 4 * EPS * F / p.mass_kg);
        CHECK_NEAR(o.t_s, t, 4 * EPS * t);
        CHECK(o.x_motor_m - p.x0_m > 1e-3, "it moved %g m", o.x_motor_m - p.x0_m);
    }
    CHECK_CASE("disabled drive gives u = 0 (eq. 2)")
    {
        struct plant_params p = paper();
        p.coulomb = p.stribeck = p.viscous = false;
        struct plant pl;
        init(&pl, &p);
        struct plant_out o;
        for (int k = 0; k < 100; k++)
            plant_frame(&pl, 5.0, false, SUB, &o);
        CHECK(o.f_drive_n == 0 && o.x_motor_m == p.x0_m, "u %g x %g", o.f_drive_n, o.x_motor_m);
        plant_frame(&pl, 5.0, true, SUB, &o);
        CHECK_NEAR(o.f_drive_n, 5.0 * ku(), 4 * EPS * 5.0 * ku());
    }
}

static void test_friction_curve(void)
{
    CHECK_CASE("steady-state friction equals eq. 3 at 10 velocities each way (Fig. 3)")
    {
        static const double vmm[10] = {1, 2, 3, 5, 8, 12, 18, 25, 35, 50};
        char path[600];
        snprintf(path, sizeof path, "%s/friction.csv", g_out);
        FILE *csv = fopen(path, "w");
        CHECK(csv != NULL, "cannot write %s: %s", path, strerror(errno));
        if (csv)
            fprintf(csv, "v_mps,f_measured_n,f_eq3_n,tolerance_n\n");
        double worst = 0;
        for (int sgn = 1; sgn >= -1; sgn -= 2) {
            for (int i = 0; i < 10; i++) {
                struct plant_params p = paper();
                p.x0_m = sgn > 0 ? 0.010 : 0.140;
                struct plant pl;
                init(&pl, &p);
                double v = sgn * vmm[i] * 1e-3;
                struct cv_result r = const_velocity(&pl, v, 0.4, 1.6);
                double f = eq3(v);
                /* Over the window, mean(u) = Ms dv / T + mean(Ff(v(t))) by eq. 1; the
                 * friction at the actual velocities differs from eq. 3 at v_ref by at
                 * most |Ff'| max|v - v_ref| (second order is smaller still). Rounding of
                 * the sum: N eps |u|. */
                double tol = p.mass_kg * fabs(r.dv) / 1.6 +
                             (fabs(eq3_slope(v)) + 1) * r.vdev_max + 16000 * EPS * fabs(f);
                CHECK(fabs(r.f_mean - f) <= tol,
                      "v = %g mm/s: mean drive force %.9g N, eq. 3 %.9g N, diff %.3g > %.3g",
                      v * 1e3, r.f_mean, f, fabs(r.f_mean - f), tol);
                CHECK(fabs(r.v_mean - v) < 1e-6 * fabs(v) + 1e-9,
                      "velocity loop held %g, wanted %g", r.v_mean, v);
                worst = fmax(worst, fabs(r.f_mean - f));
                if (csv)
                    fprintf(csv, "%.6g,%.9g,%.9g,%.3g\n", v, r.f_mean, f, tol);
            }
        }
        if (csv)
            fclose(csv);
        /* Fig. 3: measured points and the eq. 3 curve, friction [N] vs velocity [mm/s]. */
        char png[600];
        snprintf(png, sizeof png, "%s/friction.png", g_out);
        remove(png);
        FILE *gp = popen("gnuplot 2>&1", "w");
        CHECK(gp != NULL, "cannot run gnuplot");
        if (gp) {
            fprintf(
                gp,
                "if (strstrt(GPVAL_TERMINALS, 'pngcairo') > 0) "
                "{ set terminal pngcairo size 900,600 } else { set terminal png size 900,600 "
                "}\n"
                "set output '%s'\n"
                "set title 'Stribeck curve of the feed drive (paper Fig. 3): plant at constant "
                "velocity vs eq. 3'\n"
                "set xlabel 'Velocity (mm/s)'\nset ylabel 'Friction (N)'\nset grid\n"
                "set key left top\nset datafile separator ','\nset samples 2000\n"
                "fp(v) = %g*v + %g + (%g - %g)*exp(-abs(v/%g))\n"
                "fn(v) = %g*v + %g + (%g - %g)*exp(-abs(v/%g))\n"
                "f(v) = v >= 0 ? fp(v) : fn(v)\n"
                "plot [-52:52] f(x/1000.0) with lines lw 2 title 'Estimated (eq. 3, Table 1)', "
                "'%s/friction.csv' using ($1*1000):2 every ::1 with points pt 7 ps 1.3 "
                "title 'Measured (plant, mean drive force)'\n",
                png, P_MUP, P_FCP, P_FSP, P_FCP, P_VSP, P_MUN, P_FCN, P_FSN, P_FCN, P_VSN,
                g_out);
            int rc = pclose(gp);
            CHECK(rc == 0, "gnuplot exited with %d", rc);
        }
        FILE *f = fopen(png, "rb");
        unsigned char sig[8] = {0};
        size_t got = f ? fread(sig, 1, 8, f) : 0;
        if (f)
            fclose(f);
        CHECK(got == 8 && !memcmp(sig, "\x89PNG\r\n\x1a\n", 8), "no PNG written at %s", png);
        printf("    friction: worst |mean force - eq. 3| = %.3g N; %s\n", worst, png);
    }
}

static void test_friction_switches(void)
{
    CHECK_CASE("effect switches remove their terms of eq. 3; asymmetry off mirrors")
    {
        const double v = 0.004, r = exp(-v / P_VSP);
        struct plant_params p = paper();
        p.coulomb = false;
        CHECK_NEAR(plant_friction_n(&p, v), P_MUP * v + (P_FSP - P_FCP) * r, 1e-12);
        CHECK_NEAR(plant_breakaway_n(&p, 1), P_FSP - P_FCP, 1e-12);
        p = paper();
        p.stribeck = false;
        CHECK_NEAR(plant_friction_n(&p, v), P_MUP * v + P_FCP, 1e-12);
        CHECK_NEAR(plant_breakaway_n(&p, -1), P_FCN, 1e-12);
        p = paper();
        p.viscous = false;
        CHECK_NEAR(plant_friction_n(&p, -v), P_FCN + (P_FSN - P_FCN) * exp(-v / -P_VSN), 1e-12);
        p.coulomb = p.stribeck = false;
        CHECK(plant_friction_n(&p, v) == 0 && plant_breakaway_n(&p, 1) == 0, "all off: 0");
        p = paper();
        p.friction_asymmetry = false;
        CHECK_NEAR(plant_friction_n(&p, -v), -eq3(v), 1e-12);
        CHECK_NEAR(plant_breakaway_n(&p, -1), -P_FSP, 1e-12);
        p = paper();
        CHECK_NEAR(plant_friction_n(&p, -v), eq3(-v), 1e-12);
        CHECK_NEAR(plant_breakaway_n(&p, 1), P_FSP, 1e-12);
        CHECK_NEAR(plant_breakaway_n(&p, -1), P_FSN, 1e-12);
        /* and in the dynamics: asymmetry off, the negative direction takes +mu_v etc. */
        p.friction_asymmetry = false;
        p.x0_m = 0.14;
        struct plant pl;
        init(&pl, &p);
        struct cv_result cr = const_velocity(&pl, -0.010, 0.4, 1.0);
        double tol = p.mass_kg * fabs(cr.dv) / 1.0 + (fabs(eq3_slope(0.01)) + 1) * cr.vdev_max +
                     16000 * EPS * 100;
        CHECK_NEAR(cr.f_mean, -eq3(0.010), tol);
    }
    CHECK_CASE("sliding friction output equals eq. 3 at the current velocity, every frame")
    {
        /* The Stribeck term is carried by a series between exp() refreshes (every 64
         * substeps at most): each carried step adds at most 2 ulp, so the term is exact
         * to 128 ulp; the rest of eq. 3 is a few roundings of |Ff|. */
        struct plant_params p = paper();
        p.endstops = false;
        struct plant pl;
        init(&pl, &p);
        struct plant_out o;
        double worst = 0, amax = 0;
        int sliding = 0;
        for (int k = 0; k < 20000; k++) {
            double volt = 0.9 * sin(k * 0.0015) + 0.4 * sin(k * 0.037) + 6.0 * sin(k * 0.5);
            plant_frame(&pl, volt, true, SUB, &o);
            if (o.flags & PLANT_FLAG_STUCK)
                continue;
            sliding++;
            amax = fmax(amax, fabs(o.a_mps2));
            double want = eq3(o.v_mps);
            double tol = 128 * EPS * 25 + 8 * EPS * fabs(want);
            worst = fmax(worst, fabs(o.f_friction_n - want) / tol);
        }
        CHECK(worst <= 1, "friction off eq. 3 by %.3g of the bound", worst);
        CHECK(sliding > 5000 && amax > 5, "exercised: %d sliding frames, |a| up to %g", sliding,
              amax);
    }
}

static void test_deflection(void)
{
    CHECK_CASE("deflection equals eq. 9 at 5 positions; the table trails the motor")
    {
        static const double xs[5] = {0.010, 0.040, 0.075, 0.110, 0.140};
        struct plant_params p = paper();
        p.x0_m = 0.002;
        struct plant pl;
        init(&pl, &p);
        char path[600];
        snprintf(path, sizeof path, "%s/deflection.csv", g_out);
        FILE *csv = fopen(path, "w");
        if (csv)
            fprintf(csv, "x_table_m,defl_m,f_load_n,eq9_m\n");
        struct vctl c = {20000.0, 20000.0 * 50, 0};
        struct plant_out o;
        plant_frame(&pl, 0, true, 0, &o);
        const double v = 0.010;
        int next = 0;
        for (int k = 0; k < 200000 && next < 5; k++) {
            plant_frame(&pl, vctl_step(&c, v, o.v_mps), true, SUB, &o);
            if (csv && k % 100 == 0)
                fprintf(csv, "%.9g,%.9g,%.9g,%.9g\n", o.x_table_m, o.defl_m,
                        p.mass_kg * o.a_mps2 + o.f_friction_n,
                        (p.mass_kg * o.a_mps2 + o.f_friction_n) *
                            (P_C1 * (P_LT - o.x_table_m) + P_C2));
            if (o.x_table_m < xs[next])
                continue;
            /* Eq. 9 with the outputs: (Ms a + Ff) [C1 (Lt - x) + C2], x the table. The
             * plant computes Ms a + Ff as the drive force; the two agree to a few
             * roundings of the larger term. */
            double load = p.mass_kg * o.a_mps2 + o.f_friction_n;
            double bracket = P_C1 * (P_LT - o.x_table_m) + P_C2;
            double eq9 = load * bracket;
            double tol =
                16 * EPS * (fabs(p.mass_kg * o.a_mps2) + fabs(o.f_friction_n)) * bracket;
            CHECK_NEAR(o.defl_m, eq9, tol);
            /* At constant velocity the load is the friction of eq. 3 (Fig. 4's
             * experiment): off by Ms |a| only. */
            CHECK_NEAR(o.defl_m, eq3(o.v_mps) * bracket,
                       (p.mass_kg * fabs(o.a_mps2) + 1e-9) * bracket);
            /* Sign: positive force, table behind the motor by delta_t. */
            CHECK(o.defl_m > 0, "defl %g", o.defl_m);
            CHECK_NEAR(o.x_motor_m - o.x_table_m, o.defl_m, 4 * EPS * o.x_motor_m);
            CHECK_NEAR(plant_compliance_m_per_n(&p, o.x_table_m), bracket, 4 * EPS * bracket);
            printf("    x = %.3f m: delta_t = %.4f um (eq. 9: %.4f um)\n", o.x_table_m,
                   o.defl_m * 1e6, eq9 * 1e6);
            next++;
        }
        CHECK(next == 5, "reached %d of 5 positions", next);
        if (csv)
            fclose(csv);
        /* Negative direction: the force is negative, the table is ahead (x larger). */
        init(&pl, &p);
        pl.p.x0_m = 0.1;
        plant_reset(&pl);
        c.integ = 0;
        plant_frame(&pl, 0, true, 0, &o);
        for (int k = 0; k < 3000; k++)
            plant_frame(&pl, vctl_step(&c, -v, o.v_mps), true, SUB, &o);
        CHECK(o.defl_m < 0 && o.x_table_m > o.x_motor_m, "defl %g, table %g, motor %g",
              o.defl_m, o.x_table_m, o.x_motor_m);
    }
}

/* Runs frames at a constant voltage; returns the largest |x - x(first frame)| of the
 * table and of the motor over them, and whether every frame was stuck with v = 0. */
static bool hold(struct plant *pl, double volt, int frames, double *dx_table, double *dx_motor)
{
    struct plant_out o;
    plant_frame(pl, volt, true, SUB, &o);
    double t0 = o.x_table_m, m0 = o.x_motor_m;
    bool stuck = (o.flags & PLANT_FLAG_STUCK) && o.v_mps == 0;
    *dx_table = *dx_motor = 0;
    for (int k = 1; k < frames; k++) {
        plant_frame(pl, volt, true, SUB, &o);
        *dx_table = fmax(*dx_table, fabs(o.x_table_m - t0));
        *dx_motor = fmax(*dx_motor, fabs(o.x_motor_m - m0));
        stuck = stuck && (o.flags & PLANT_FLAG_STUCK) && o.v_mps == 0 && o.a_mps2 == 0;
    }
    return stuck;
}

static void test_sticking(void)
{
    const double up = 0.95 * P_FSP / ku(), down = 0.95 * P_FSN / ku();
    const int one_s = (int)lround(1.0 / FRAME);
    CHECK_CASE("below break-away from rest: table moves < 1 nm in 1 s, both directions")
    {
        struct plant_params p = paper();
        struct plant pl;
        init(&pl, &p);
        double dt, dm, m_before = pl.s.x_m;
        /* 0.95 Fs is above Fc: a model without sticking would slide. */
        CHECK(0.95 * P_FSP > P_FCP && 0.95 * -P_FSN > -P_FCN, "the test force is above Fc");
        bool stuck = hold(&pl, up, one_s, &dt, &dm);
        CHECK(stuck, "stuck with v = 0 in every frame (no chatter)");
        CHECK(dt < 1e-9 && dm == 0, "+0.95 Fs: table %.3g m, motor %.3g m", dt, dm);
        CHECK(pl.s.x_m == m_before, "the rigid-body coordinate never moved");
        stuck = hold(&pl, down, one_s, &dt, &dm);
        CHECK(stuck && dt < 1e-9 && dm == 0, "-0.95 |Fs|: table %.3g m, motor %.3g m", dt, dm);
        /* ...and just above break-away it does move. */
        struct plant_out o;
        double x0 = pl.s.x_m;
        for (int k = 0; k < 1000; k++)
            plant_frame(&pl, 1.01 * P_FSP / ku(), true, SUB, &o);
        CHECK(o.x_motor_m - x0 > 1e-6 && !(o.flags & PLANT_FLAG_STUCK), "1.01 Fs moved %g m",
              o.x_motor_m - x0);
    }
    CHECK_CASE("below break-away after a motion stopped: no creep, no chatter")
    {
        struct plant_params p = paper();
        struct plant pl;
        init(&pl, &p);
        const_velocity(&pl, 0.005, 0.3, 0.0);
        struct plant_out o;
        int k = 0;
        for (; k < 20000; k++) { /* coast: friction stops it */
            plant_frame(&pl, 0, true, SUB, &o);
            if (o.flags & PLANT_FLAG_STUCK)
                break;
        }
        CHECK(o.flags & PLANT_FLAG_STUCK, "stopped after coasting (%d frames)", k);
        CHECK(o.v_mps == 0, "v exactly 0 once stuck: %g", o.v_mps);
        double dt, dm;
        bool stuck = hold(&pl, up, one_s, &dt, &dm);
        CHECK(stuck && dt < 1e-9 && dm == 0, "+0.95 Fs after motion: table %.3g, motor %.3g",
              dt, dm);
        stuck = hold(&pl, down, one_s, &dt, &dm);
        CHECK(stuck && dt < 1e-9 && dm == 0, "-0.95 |Fs| after motion: table %.3g, motor %.3g",
              dt, dm);
        /* Static friction reported = the applied force while stuck. */
        plant_frame(&pl, down, true, SUB, &o);
        CHECK_NEAR(o.f_friction_n, down * ku(), 8 * EPS * fabs(down * ku()));
    }
    CHECK_CASE("zero crossing inside a substep: stops exactly at v = 0, reverses at once")
    {
        struct plant_params p = paper();
        struct plant pl;
        init(&pl, &p);
        const_velocity(&pl, 0.010, 0.2, 0.0);
        struct plant_out o;
        /* A strong reversing force: through v = 0 without sticking (|u| > |Fs|). */
        double vmin = 1, vmax = -1;
        int stuck_frames = 0;
        for (int k = 0; k < 400; k++) {
            plant_frame(&pl, -5.0, true, SUB, &o);
            vmin = fmin(vmin, o.v_mps), vmax = fmax(vmax, o.v_mps);
            stuck_frames += (o.flags & PLANT_FLAG_STUCK) != 0;
        }
        CHECK(vmax > 0 && vmin < -0.01 && stuck_frames == 0,
              "reversed without a stuck frame: v %g..%g, %d stuck", vmin, vmax, stuck_frames);
    }
}

/* Coulomb friction only: piecewise constant acceleration, which the scheme integrates
 * exactly and whose zero crossing the linear-in-t interpolation finds exactly. */
static void test_coulomb_events(void)
{
    CHECK_CASE("Coulomb only: stop and reversal inside substeps match the closed form")
    {
        struct plant_params p = paper();
        p.stribeck = p.viscous = false;
        p.compliance = false;
        p.endstops = false;
        const double M = p.mass_kg, v0 = 0.01, x0 = p.x0_m;
        for (int rev = 0; rev < 2; rev++) {
            struct plant pl;
            init(&pl, &p);
            pl.s.stuck = 0, pl.s.dir = 0, pl.s.v_mps = v0, pl.s.f_str = 0;
            double volt = rev ? -2.0 : 0.0, F = volt * ku();
            double a1 = (F - P_FCP) / M, t1 = v0 / -a1, x1 = x0 + 0.5 * v0 * t1;
            double a2 = rev ? (F - P_FCN) / M : 0.0; /* reverses, or sticks */
            struct plant_out o;
            double worst_x = 0, worst_v = 0;
            int frames = 300; /* 30 ms: past t1 (12.2 ms coasting, 2.9 ms reversing) */
            for (int k = 1; k <= frames; k++) {
                plant_frame(&pl, volt, true, SUB, &o);
                double t = k * FRAME, x, v;
                if (t < t1)
                    x = x0 + v0 * t + 0.5 * a1 * t * t, v = v0 + a1 * t;
                else
                    x = x1 + 0.5 * a2 * (t - t1) * (t - t1), v = a2 * (t - t1);
                worst_x = fmax(worst_x, fabs(o.x_motor_m - x));
                worst_v = fmax(worst_v, fabs(o.v_mps - v));
            }
            /* t1 is not a multiple of the step: the event lands inside a substep. Only
             * rounding remains: 2 ulp of x and of v per step. */
            double n = frames * SUB;
            CHECK(fmod(t1, DT) > 0.01 * DT && fmod(t1, DT) < 0.99 * DT, "t1 inside a step");
            CHECK(worst_x <= 2 * n * EPS * x0, "%s: |x - closed form| %.3g m",
                  rev ? "reversal" : "stop", worst_x);
            CHECK(worst_v <= 2 * n * EPS * v0, "%s: |v - closed form| %.3g m/s",
                  rev ? "reversal" : "stop", worst_v);
            CHECK(rev || (o.flags & PLANT_FLAG_STUCK), "stuck after the stop");
        }
    }
}

/* Viscous decay v' = -(mu/Ms) v: closed form, and the scheme's own discrete solution
 * v_N = v0 R^N, R = 1 + z + z^2/2, z = -h mu / Ms (the second-order Taylor step). */
static void viscous_run(double h, double T, double *x_err, double *v_err, double *v_pred_err)
{
    struct plant_params p = paper();
    p.coulomb = p.stribeck = false;
    p.compliance = false;
    p.endstops = false;
    p.mass_kg = 10; /* a faster decay: the truncation error stands well above rounding */
    struct hb_err e;
    struct plant pl;
    plant_init(&pl, &p, h, &e);
    const double v0 = 0.01, mu = p.muv_pos_nspm, lam = -mu / p.mass_kg;
    pl.s.stuck = 0, pl.s.dir = 0, pl.s.v_mps = v0, pl.s.f_str = 0;
    int n = (int)lround(T / h);
    for (int i = 0; i < n; i++)
        plant_step(&pl, 0, true);
    double t = n * h;
    double v_exact = v0 * exp(lam * t);
    double x_exact = p.x0_m + v0 / -lam * (1 - exp(lam * t));
    *x_err = pl.s.x_m - x_exact;
    *v_err = pl.s.v_mps - v_exact;
    double z = lam * h;
    *v_pred_err = v0 * pow(1 + z + z * z / 2, n) - v_exact;
}

static void test_order(void)
{
    CHECK_CASE("halving the step divides the error by 4 (second order, viscous decay)")
    {
        const double T = 0.02, h0 = DT;
        double xe[3], ve[3], vp[3];
        for (int i = 0; i < 3; i++)
            viscous_run(h0 / (1 << i), T, &xe[i], &ve[i], &vp[i]);
        /* docs/model.md: the global error of v is v(T) (-lambda^3 h^2 T / 6)(1 + O(z));
         * with c z the next term, the ratio e(h)/e(h/2) = 4 (1 + c z / 2), |c| <= 1. */
        double z = 1.42e3 / 10 * h0;
        for (int i = 0; i < 2; i++) {
            double rv = ve[i] / ve[i + 1], rx = xe[i] / xe[i + 1];
            double tol = 4 * z / (1 << i) + 1e-6;
            CHECK(fabs(rv / 4 - 1) <= tol, "v error ratio h/%d : h/%d = %.6f", 1 << i, 2 << i,
                  rv);
            CHECK(fabs(rx / 4 - 1) <= tol, "x error ratio h/%d : h/%d = %.6f", 1 << i, 2 << i,
                  rx);
            printf("    h/%d -> h/%d: error ratio v %.5f, x %.5f\n", 1 << i, 2 << i, rv, rx);
        }
        /* The error is what the documented scheme predicts: v0 R^N - v(T), to rounding
         * (N steps of 2 ulp of v0). */
        for (int i = 0; i < 3; i++)
            CHECK_NEAR(ve[i], vp[i], 2 * (T / (h0 / (1 << i))) * EPS * 0.01);
        /* and its leading term -lambda^3 h^2 T / 6 v(T), to O(z) relative */
        double lam = -1.42e3 / 10, vT = 0.01 * exp(lam * T);
        double lead = -lam * lam * lam * h0 * h0 * T / 6 * vT;
        CHECK(fabs(ve[0] / lead - 1) <= 2 * z + 1e-6, "error %.4g vs leading term %.4g", ve[0],
              lead);
    }
}

/* x(T) from rest under a constant voltage with step h (no stick events after the
 * start: the force stays above break-away). */
static double smooth_run(const struct plant_params *p, double h, double volt, double T)
{
    struct hb_err e;
    struct plant pl;
    plant_init(&pl, p, h, &e);
    int n = (int)lround(T / h);
    for (int i = 0; i < n; i++)
        plant_step(&pl, volt, true);
    return pl.s.x_m;
}

static void test_order_nonlinear(void)
{
    CHECK_CASE("measured order 2 on smooth nonlinear motion (Stribeck, cogging)")
    {
        /* Richardson: with x_h = x + C h^2 + ..., (x_h - x_h/2) / (x_h/2 - x_h/4) = 4,
         * i.e. the order estimate log2 of it is 2; a first-order scheme gives 1. The
         * estimate is accepted within +-0.5, half-way to the neighbouring orders. */
        for (int c = 0; c < 2; c++) {
            struct plant_params p = paper();
            p.endstops = false;
            if (c) {
                p.coulomb = p.stribeck = p.viscous = false;
                p.cogging = true;
                p.cogging_n = 20;
            }
            double volt = c ? 0.05 : 1.2, T = 0.05, h = 1.0 / 10000;
            double x1 = smooth_run(&p, h, volt, T), x2 = smooth_run(&p, h / 2, volt, T);
            double x4 = smooth_run(&p, h / 4, volt, T);
            double order = log2((x1 - x2) / (x2 - x4));
            CHECK(fabs(order - 2) <= 0.5, "%s: measured order %.3f (differences %.3g, %.3g)",
                  c ? "cogging" : "Stribeck friction", order, x1 - x2, x2 - x4);
            printf("    %s: measured order %.3f\n", c ? "cogging" : "Stribeck friction", order);
        }
    }
}

static void test_endstop_events(void)
{
    CHECK_CASE(
        "end-stop events: which stop is reached, leaving it, and no event without a change")
    {
        char t[64] = "";
        CHECK(plant_end_stop_event(0, PLANT_FLAG_END_HI, t, sizeof t) == 1 &&
                  !strcmp(t, "table at the upper end stop"),
              "upper: %s", t);
        CHECK(plant_end_stop_event(PLANT_FLAG_STUCK, PLANT_FLAG_END_LO | PLANT_FLAG_STUCK, t,
                                   sizeof t) == 1 &&
                  !strcmp(t, "table at the lower end stop"),
              "lower: %s", t);
        CHECK(plant_end_stop_event(PLANT_FLAG_END_LO, 0, t, sizeof t) == 0 &&
                  !strcmp(t, "table left the end stop"),
              "left: %s", t);
        CHECK(plant_end_stop_event(PLANT_FLAG_END_HI, PLANT_FLAG_END_HI | PLANT_FLAG_STUCK, t,
                                   sizeof t) == -1,
              "a change of another flag is no end-stop event");
    }
}

static void test_endstops(void)
{
    CHECK_CASE("end stops: driven in, the table stays at the stop and the flag is set")
    {
        struct plant_params p = paper();
        p.x0_m = 0.005;
        struct plant pl;
        init(&pl, &p);
        struct plant_out o;
        for (int k = 0; k < 3000; k++)
            plant_frame(&pl, -3.0, true, SUB, &o);
        CHECK(o.flags & PLANT_FLAG_END_LO, "lower stop flag: flags %#x", o.flags);
        CHECK(o.x_table_m == 0 && o.v_mps == 0, "table at 0: %g, v %g", o.x_table_m, o.v_mps);
        /* The motor winds beyond the stop by delta_t = u C(0) (negative). */
        double c0 = P_C1 * P_LT + P_C2;
        CHECK_NEAR(o.x_motor_m, -3.0 * ku() * c0, 1e-6 * 3.0 * ku() * c0);
        double dt, dm;
        hold(&pl, -5.0, 1000, &dt, &dm);
        plant_frame(&pl, -5.0, true, SUB, &o);
        CHECK(o.x_table_m == 0 && (o.flags & PLANT_FLAG_END_LO), "pushed harder: table %g",
              o.x_table_m);
        /* pushed away below break-away: stays */
        for (int k = 0; k < 2000; k++)
            plant_frame(&pl, 0.5, true, SUB, &o);
        CHECK(o.x_table_m == 0 && (o.flags & PLANT_FLAG_END_LO),
              "0.5 V (50 N < Fs) away: table %g, flags %#x", o.x_table_m, o.flags);
        /* pushed away beyond break-away: leaves */
        for (int k = 0; k < 500; k++)
            plant_frame(&pl, 2.0, true, SUB, &o);
        CHECK(o.x_table_m > 1e-4 && !(o.flags & (PLANT_FLAG_END_LO | PLANT_FLAG_STUCK)),
              "2 V away: table %g, flags %#x", o.x_table_m, o.flags);

        p.x0_m = 0.145;
        init(&pl, &p);
        for (int k = 0; k < 3000; k++)
            plant_frame(&pl, 3.0, true, SUB, &o);
        CHECK((o.flags & PLANT_FLAG_END_HI) && o.x_table_m == p.stroke_m && o.v_mps == 0,
              "upper stop: table %.17g, flags %#x", o.x_table_m, o.flags);
        for (int k = 0; k < 500; k++)
            plant_frame(&pl, -2.0, true, SUB, &o);
        CHECK(o.x_table_m < p.stroke_m - 1e-4 && !(o.flags & PLANT_FLAG_END_HI),
              "left the upper stop: %g", o.x_table_m);
        /* endstops off: no clamping */
        p.endstops = false;
        p.x0_m = 0.005;
        init(&pl, &p);
        for (int k = 0; k < 3000; k++)
            plant_frame(&pl, -3.0, true, SUB, &o);
        CHECK(o.x_table_m < -0.01 && !(o.flags & PLANT_FLAG_END_LO), "endstops off: %g",
              o.x_table_m);
    }
}

static void test_effects(void)
{
    CHECK_CASE("backlash: lost motion of backlash_m at a reversal")
    {
        struct plant_params p = paper();
        p.backlash = true;
        p.backlash_m = 20e-6;
        p.compliance = false;
        p.quantisation = false;
        struct plant pl;
        init(&pl, &p);
        struct plant_out o;
        const_velocity(&pl, 0.002, 0.2, 0.0);
        plant_frame(&pl, 0, true, 0, &o);
        /* moving +: the nut trails the screw by half the gap */
        CHECK_NEAR(o.x_motor_m - o.x_table_m, 10e-6, 8 * EPS * o.x_motor_m);
        /* reverse slowly; the table stands still while the motor crosses the gap */
        struct vctl c = {20000.0, 20000.0 * 50, 0};
        double m_rev = NAN, t_rev = NAN, lost = NAN;
        for (int k = 0; k < 4000; k++) {
            double prev_t = o.x_table_m, prev_m = o.x_motor_m;
            plant_frame(&pl, vctl_step(&c, -0.002, o.v_mps), true, SUB, &o);
            if (isnan(m_rev) && o.x_motor_m < prev_m)
                m_rev = prev_m, t_rev = prev_t; /* the reversal */
            if (!isnan(m_rev) && isnan(lost) && o.x_table_m < t_rev)
                lost = m_rev - o.x_motor_m - (t_rev - o.x_table_m); /* motor travel before */
        }
        CHECK_NEAR(lost, 20e-6, 8 * EPS * m_rev);
        /* moving -: the nut trails by half the gap on the other side */
        CHECK_NEAR(o.x_motor_m - o.x_table_m, -10e-6, 8 * EPS * o.x_motor_m);
    }
    CHECK_CASE("cogging: force ripple of cogging_n, period Lb / cogging_per_rev")
    {
        struct plant_params p = paper();
        p.coulomb = p.stribeck = p.viscous = false;
        p.compliance = false;
        p.cogging = true;
        p.cogging_n = 5;
        p.cogging_per_rev = 6;
        p.cogging_phase_rad = 0.3;
        struct plant pl;
        init(&pl, &p);
        struct plant_out o;
        const double volt = 0.2, u = volt * ku(), k = 2 * M_PI * 6 / P_LB;
        double worst = 0, prev_f = NAN, prev_x = NAN, last_zero = NAN, dxmax = 0;
        double zsum = 0;
        int zeros = 0;
        for (int i = 0; i < 4000; i++) {
            plant_frame(&pl, volt, true, SUB, &o);
            double fc = p.mass_kg * o.a_mps2 - u; /* eq. 1 without friction */
            double want = 5 * sin(k * o.x_motor_m + 0.3);
            worst = fmax(worst, fabs(fc - want));
            if (!isnan(prev_f) && (prev_f < 0) != (fc < 0)) {
                double xz = prev_x + (o.x_motor_m - prev_x) * prev_f / (prev_f - fc);
                if (!isnan(last_zero))
                    zsum += xz - last_zero, zeros++;
                last_zero = xz;
            }
            dxmax = fmax(dxmax, o.x_motor_m - prev_x);
            prev_f = fc, prev_x = o.x_motor_m;
        }
        /* pointwise: Ms a - u is the cogging term, to roundings of u */
        CHECK(worst <= 16 * EPS * (u + 5) * 4, "ripple differs from 5 sin(k x + 0.3) by %g N",
              worst);
        /* zero crossings every half period; linear interpolation of a sine near its zero
         * errs by at most k^2 dx^3 / 6 per crossing */
        double half = P_LB / 6 / 2;
        CHECK(zeros >= 4, "%d zero-crossing intervals", zeros);
        CHECK_NEAR(zsum / zeros, half, k * k * dxmax * dxmax * dxmax / 3 + 1e-15);
        printf("    cogging: mean zero spacing %.6g um (half period %.6g um), %d intervals\n",
               zsum / zeros * 1e6, half * 1e6, zeros);
    }
    CHECK_CASE("lead error: table error A sin(2 pi x / P + phase), periodic in position")
    {
        struct plant_params p = paper();
        p.compliance = false;
        p.quantisation = false;
        p.lead_error = true;
        p.lead_error_m = 3e-6;
        p.lead_error_period_m = P_LB;
        p.lead_error_phase_rad = 0.5;
        p.x0_m = 0.02;
        struct plant pl;
        init(&pl, &p);
        CHECK_NEAR(pl.s.x_m + 3e-6 * sin(2 * M_PI * pl.s.x_m / P_LB + 0.5), 0.02, 1e-17);
        struct vctl c = {20000.0, 20000.0 * 50, 0};
        struct plant_out o;
        plant_frame(&pl, 0, true, 0, &o);
        double worst = 0, emin = 1, emax = -1;
        for (int i = 0; i < 4000; i++) { /* 8 mm at 20 mm/s: two periods */
            plant_frame(&pl, vctl_step(&c, 0.020, o.v_mps), true, SUB, &o);
            double err = o.x_table_m - o.x_motor_m;
            double want = 3e-6 * sin(2 * M_PI * o.x_motor_m / P_LB + 0.5);
            worst = fmax(worst, fabs(err - want));
            if (i > 500)
                emin = fmin(emin, err), emax = fmax(emax, err);
        }
        CHECK(worst <= 8 * EPS * 0.03, "table error differs from A sin(...) by %g m", worst);
        /* sampled every ~2 um over two periods, the extremes reach A to within
         * A (1 - cos(k dx / 2)) */
        CHECK_NEAR(emax, 3e-6, 3e-6 * 1e-4);
        CHECK_NEAR(emin, -3e-6, 3e-6 * 1e-4);
    }
    CHECK_CASE("offset force: a constant force, the same sign in both directions")
    {
        struct plant_params p = paper();
        p.offset_force = true;
        p.offset_force_n = 20;
        struct plant pl;
        init(&pl, &p);
        struct plant_out o;
        for (int i = 0; i < 100; i++)
            plant_frame(&pl, 0, true, SUB, &o);
        CHECK((o.flags & PLANT_FLAG_STUCK) && o.f_friction_n == -20,
              "20 N < break-away: held by static friction %g N", o.f_friction_n);
        for (int sgn = 1; sgn >= -1; sgn -= 2) {
            p.x0_m = sgn > 0 ? 0.01 : 0.14;
            init(&pl, &p);
            double v = sgn * 0.010;
            struct cv_result r = const_velocity(&pl, v, 0.4, 1.6);
            double tol = p.mass_kg * fabs(r.dv) / 1.6 + (fabs(eq3_slope(v)) + 1) * r.vdev_max +
                         16000 * EPS * 100;
            CHECK_NEAR(r.f_mean - eq3(v), 20.0, tol);
        }
    }
    CHECK_CASE("feedback delay: the scale reading lags by scale_delay_s")
    {
        static const double delays[2] = {0.0025, 0.00123}; /* 25 and 12.3 frames */
        for (int d = 0; d < 2; d++) {
            struct plant_params p = paper();
            p.coulomb = p.stribeck = p.viscous = false;
            p.compliance = false;
            p.quantisation = false;
            p.feedback_delay = true;
            p.scale_delay_s = delays[d];
            p.x0_m = 0.01;
            struct plant pl;
            init(&pl, &p);
            const double v = 0.02;
            pl.s.stuck = 0, pl.s.dir = 0, pl.s.v_mps = v;
            struct plant_out o;
            double worst = 0;
            for (int i = 0; i < 200; i++) {
                plant_frame(&pl, 0, true, SUB, &o);
                if (i < 60)
                    continue; /* the line holds the start position before that */
                /* linear motion: the linearly interpolated delayed sample is exact */
                worst = fmax(worst, fabs(o.x_scale_m - (o.x_table_m - v * delays[d])));
            }
            CHECK(worst <= 64 * EPS * 0.02, "delay %g s: scale - (table - v delay) = %g m",
                  delays[d], worst);
            CHECK(!(o.flags & PLANT_FLAG_DELAY_CLAMPED), "not clamped");
        }
        struct plant_params p = paper();
        p.feedback_delay = true;
        p.scale_delay_s = 1.0;
        struct plant pl;
        init(&pl, &p);
        struct plant_out o;
        plant_frame(&pl, 0, true, SUB, &o);
        CHECK(o.flags & PLANT_FLAG_DELAY_CLAMPED, "a 1 s delay is clamped and flagged");
        CHECK_NEAR(plant_delay_max_s(FRAME), 0.051, 1e-15);
    }
    CHECK_CASE("quantisation: counts are floor(x / resolution); off exposes exact positions")
    {
        struct plant_params p = paper();
        struct plant pl;
        init(&pl, &p);
        struct plant_out o;
        for (int i = 0; i < 300; i++)
            plant_frame(&pl, 1.2, true, SUB, &o);
        double mres = P_LB / 1048576;
        CHECK(o.motor_counts == (int64_t)floor(o.x_motor_m / mres), "motor counts %lld",
              (long long)o.motor_counts);
        CHECK(o.scale_counts == (int64_t)floor(o.x_table_m / 1e-7), "scale counts %lld",
              (long long)o.scale_counts);
        CHECK(o.x_motor_enc_m == o.motor_counts * mres && o.x_scale_m == o.scale_counts * 1e-7,
              "readings are whole counts");
        CHECK(o.x_motor_enc_m <= o.x_motor_m && o.x_motor_m - o.x_motor_enc_m < mres,
              "within one count");
        p.quantisation = false;
        init(&pl, &p);
        for (int i = 0; i < 300; i++)
            plant_frame(&pl, 1.2, true, SUB, &o);
        CHECK(o.x_motor_enc_m == o.x_motor_m && o.x_scale_m == o.x_table_m,
              "quantisation off: exact readings");
        CHECK(o.motor_counts == (int64_t)floor(o.x_motor_m / mres), "counts still given");
    }
}

static void test_determinism(void)
{
    CHECK_CASE("bit-identical: same inputs, and a state restored from a byte copy")
    {
        struct plant_params p = paper();
        p.backlash = p.cogging = p.lead_error = p.offset_force = p.feedback_delay = true;
        struct plant a, b, c;
        init(&a, &p);
        init(&b, &p);
        /* zeroed: memcmp below also compares the tail padding plant_frame never writes */
        struct plant_out oa, ob, oc;
        memset(&oa, 0, sizeof oa), memset(&ob, 0, sizeof ob), memset(&oc, 0, sizeof oc);
        struct plant_state saved;
        bool same = true, restored_same = true;
        for (int k = 0; k < 6000; k++) {
            double volt = 1.5 * sin(k * 0.003) + 0.3 * sin(k * 0.05);
            plant_frame(&a, volt, true, SUB, &oa);
            plant_frame(&b, volt, true, SUB, &ob);
            same = same && !memcmp(&oa, &ob, sizeof oa);
            if (k == 2999) {
                memcpy(&saved, &a.s, sizeof saved);
                init(&c, &p);
                memcpy(&c.s, &saved, sizeof saved);
            } else if (k > 2999) {
                plant_frame(&c, volt, true, SUB, &oc);
                restored_same = restored_same && !memcmp(&oa, &oc, sizeof oa);
            }
        }
        CHECK(same, "two plants with the same inputs agree bit for bit");
        CHECK(restored_same, "a plant restored from a copied state continues identically");
        /* SUB plant_step calls are one plant_frame of SUB substeps */
        struct plant_params q = paper();
        init(&a, &q);
        init(&b, &q);
        for (int k = 0; k < 500; k++) {
            double volt = 1.2 * sin(k * 0.02);
            plant_frame(&a, volt, true, SUB, &oa);
            for (int i = 0; i < SUB; i++)
                plant_step(&b, volt, true);
        }
        CHECK(a.s.x_m == b.s.x_m && a.s.v_mps == b.s.v_mps, "steps %.17g vs frame %.17g",
              b.s.x_m, a.s.x_m);
    }
}

/* ---------------------------------------------------------------------------------- */

static void write_file(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    if (f) {
        fputs(text, f);
        fclose(f);
    }
}

static char *params_text(const struct plant_params *p)
{
    char *buf = NULL;
    size_t len = 0;
    FILE *f = open_memstream(&buf, &len);
    plant_params_write(p, f);
    fclose(f);
    return buf;
}

static void test_params(void)
{
    char tmp[600];
    snprintf(tmp, sizeof tmp, "%s/tmp.ini", g_out);
    struct hb_err e;
    CHECK_CASE("params/paper.ini loads and holds the paper's values")
    {
        struct plant_params p;
        memset(&e, 0, sizeof e);
        int rc = plant_params_load(&p, "params/paper.ini", &e);
        CHECK(rc == 0, "load: %s", e.msg);
        CHECK(p.kt_nm_per_v == P_KT && p.lead_m == P_LB && p.stroke_m == 0.150,
              "Kt %g Lb %g stroke %g", p.kt_nm_per_v, p.lead_m, p.stroke_m);
        CHECK(p.fc_pos_n == P_FCP && p.fc_neg_n == P_FCN && p.fs_pos_n == P_FSP &&
                  p.fs_neg_n == P_FSN,
              "Table 1 Fc, Fs");
        CHECK(p.vs_pos_mps == P_VSP && p.vs_neg_mps == P_VSN && p.muv_pos_nspm == P_MUP &&
                  p.muv_neg_nspm == P_MUN,
              "Table 1 vs, mu_v");
        CHECK(p.c1_per_n == P_C1 && p.c2_m_per_n == P_C2 && p.lt_m == P_LT, "C1 C2 Lt");
        CHECK(p.motor_counts_per_rev == 1048576 && p.scale_res_m == 1e-7, "encoders");
        CHECK(p.x0_m == 0.075 && p.mass_kg > 60 && p.mass_kg < 90, "x0 %g, Ms %g", p.x0_m,
              p.mass_kg);
        CHECK(p.coulomb && p.stribeck && p.viscous && p.friction_asymmetry && p.compliance &&
                  p.quantisation && p.endstops,
              "the paper's effects on");
        CHECK(!p.backlash && !p.cogging && !p.lead_error && !p.offset_force &&
                  !p.feedback_delay,
              "the workflow's effects present and off");
        CHECK(strstr(plant_params_origin(&p, "fs_neg_n"), "paper.ini:") != NULL, "origin %s",
              plant_params_origin(&p, "fs_neg_n"));
        struct plant_params d;
        plant_params_default(&d);
        char *a = params_text(&p), *b = params_text(&d);
        CHECK(!strcmp(a, b), "plant_params_default() equals paper.ini");
        free(a);
        free(b);
        for (int k = 0; k < PLANT_KEY_COUNT; k++)
            CHECK(plant_key_name(k) && plant_key_section(k), "key %d has a name", k);
    }
    CHECK_CASE("unknown key: rejected, naming the key and the line")
    {
        write_file(tmp, "[friction]\nfc_pos_n = 61.5\nfc_posn = 1\n");
        struct plant_params p;
        int rc = plant_params_load(&p, tmp, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "fc_posn") && strstr(e.msg, "tmp.ini:3"),
              "rc %d: %s", rc, e.msg);
        write_file(tmp, "[mechanics]\nfc_pos_n = 61.5\n");
        rc = plant_params_load(&p, tmp, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "[friction]") && strstr(e.msg, "tmp.ini:2"),
              "key in the wrong section: %s", e.msg);
    }
    CHECK_CASE("bad number: rejected, naming the key and the line")
    {
        write_file(tmp, "[drive]\nkt_nm_per_v = 0.0637\n\n[mechanics]\nmass_kg = 75kg\n");
        struct plant_params p;
        int rc = plant_params_load(&p, tmp, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "mass_kg") && strstr(e.msg, "tmp.ini:5"),
              "rc %d: %s", rc, e.msg);
        write_file(tmp, "[mechanics]\nendstops = maybe\n");
        rc = plant_params_load(&p, tmp, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "endstops") && strstr(e.msg, ":2"), "%s", e.msg);
    }
    CHECK_CASE("impossible values: Fs < Fc, mass <= 0, ... name the key and the line")
    {
        struct plant_params p;
        write_file(tmp, "[friction]\n; comment\nfs_pos_n = 50\n");
        int rc = plant_params_load(&p, tmp, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "fs_pos_n") && strstr(e.msg, "tmp.ini:3") &&
                  strstr(e.msg, "|Fs|"),
              "Fs < Fc: %s", e.msg);
        write_file(tmp, "[friction]\nfs_neg_n = -50\n");
        rc = plant_params_load(&p, tmp, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "fs_neg_n") && strstr(e.msg, "tmp.ini:2"),
              "negative direction Fs < Fc: %s", e.msg);
        /* Fc raised above the default Fs: the key the file set is the one named. */
        write_file(tmp, "[friction]\nfc_pos_n = 90\n");
        rc = plant_params_load(&p, tmp, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "tmp.ini:2: [friction] fc_pos_n = 90: |Fc|"),
              "Fc > default Fs: %s", e.msg);
        write_file(tmp, "[mechanics]\nmass_kg = 0\n");
        rc = plant_params_load(&p, tmp, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "mass_kg") && strstr(e.msg, "tmp.ini:2"),
              "mass 0: %s", e.msg);
        static const char *const bad[] = {
            "[drive]\nlead_m = -0.004\n",
            "lead_m",
            "[mechanics]\nx0_m = 0.2\n",
            "x0_m",
            "[mechanics]\nstroke_m = 0\n",
            "stroke_m",
            "[friction]\nvs_neg_mps = 0\n",
            "vs_neg_mps",
            "[friction]\nmuv_pos_nspm = -1\n",
            "muv_pos_nspm",
            "[friction]\nfc_neg_n = 59.2\n",
            "fc_neg_n",
            "[effects]\nbacklash_m = -1e-6\n",
            "backlash_m",
            "[encoders]\nscale_res_m = 0\n",
            "scale_res_m",
            "[encoders]\nmotor_counts_per_rev = 0\n",
            "motor_counts_per_rev",
            "[deflection]\nc2_m_per_n = 1e-9\n",
            "c1_per_n",
            "[effects]\ncogging_per_rev = 0\n",
            "cogging_per_rev",
            "[effects]\nlead_error = on\nlead_error_m = 0.001\n",
            "lead_error_m",
        };
        for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i += 2) {
            write_file(tmp, bad[i]);
            rc = plant_params_load(&p, tmp, &e);
            CHECK(rc == -EINVAL && strstr(e.msg, bad[i + 1]) && strstr(e.msg, "tmp.ini:"),
                  "%s-> rc %d: %s", bad[i], rc, e.msg);
        }
        rc = plant_params_load(&p, "no/such/params.ini", &e);
        CHECK(rc == -ENOENT && strstr(e.msg, "no/such/params.ini"), "missing file: %s", e.msg);
        struct plant pl;
        p = paper();
        p.mass_kg = 0.1;
        rc = plant_init(&pl, &p, DT, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "mass_kg"), "step too long for the mass: %s",
              e.msg);
    }
    CHECK_CASE("apply: [plant] overrides by key name, unknown keys named with origin")
    {
        struct plant_params p = paper();
        struct conf c;
        conf_init(&c);
        conf_set(&c, "plant.mass_kg=80", &e);
        conf_set(&c, "plant.stribeck=off", &e);
        conf_put(&c, "plant", "params", "params/paper.ini", "scenario.ini:4");
        conf_find(&c, "plant", "params"); /* the scenario loader consumed it */
        int rc = plant_params_apply(&p, &c, "plant", &e);
        CHECK(rc == 0 && p.mass_kg == 80 && !p.stribeck, "rc %d: %s", rc, e.msg);
        CHECK(!strcmp(plant_params_origin(&p, "mass_kg"), "--set plant.mass_kg=80"),
              "origin %s", plant_params_origin(&p, "mass_kg"));
        CHECK(conf_unused(&c, &e) == 0, "all consumed: %s", e.msg);
        conf_set(&c, "plant.mass=80", &e);
        rc = plant_params_apply(&p, &c, "plant", &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "--set plant.mass=80") && strstr(e.msg, "mass"),
              "unknown: %s", e.msg);
        conf_free(&c);
        conf_init(&c);
        conf_set(&c, "plant.mass_kg=-1", &e);
        rc = plant_params_apply(&p, &c, "plant", &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "--set plant.mass_kg=-1"), "checked: %s", e.msg);
        conf_free(&c);
    }
    CHECK_CASE("write/load round-trips exactly")
    {
        struct plant_params p = paper();
        p.mass_kg = 1.0 / 3.0 + 74;
        p.c1_per_n = -8.644e-8 * (1 + DBL_EPSILON);
        p.vs_neg_mps = -M_PI * 1e-4;
        p.backlash = true;
        p.backlash_m = 0.1 + 0.2; /* 0.30000000000000004 */
        p.cogging_per_rev = 8;
        p.scale_delay_s = 1e-3 / 3;
        FILE *f = fopen(tmp, "w");
        CHECK(f && plant_params_write(&p, f) == 0, "write");
        if (f)
            fclose(f);
        struct plant_params q;
        int rc = plant_params_load(&q, tmp, &e);
        CHECK(rc == 0, "load back: %s", e.msg);
        char *a = params_text(&p), *b = params_text(&q);
        CHECK(!strcmp(a, b), "same text after the round trip");
        free(a);
        free(b);
        bool same = true;
        const double *da[] = {&p.mass_kg, &p.c1_per_n, &p.vs_neg_mps, &p.backlash_m,
                              &p.scale_delay_s};
        const double *db[] = {&q.mass_kg, &q.c1_per_n, &q.vs_neg_mps, &q.backlash_m,
                              &q.scale_delay_s};
        for (int i = 0; i < 5; i++)
            same = same && !memcmp(da[i], db[i], sizeof(double));
        CHECK(same && q.backlash && q.cogging_per_rev == 8, "bit-identical values");
    }
    remove(tmp);
}

/* plant_set_motion and plant_frame_follow, the helpers hil doctor's replay uses. */
static void test_replay_helpers(void)
{
    CHECK_CASE("set_motion: a plant set to another's moving state continues the same way")
    {
        struct plant_params p = paper();
        p.cogging = true;
        p.cogging_n = 3;
        p.quantisation = false;
        struct plant a, b;
        init(&a, &p);
        init(&b, &p);
        struct plant_out oa, ob;
        /* a run through the Stribeck region into steady sliding, then a sine command */
        for (int k = 0; k < 3000; k++)
            plant_frame(&a, 1.2 + 0.3 * sin(k * 0.01), true, SUB, &oa);
        CHECK(!(oa.flags & PLANT_FLAG_STUCK) && oa.v_mps > 1e-3, "moving: v %g", oa.v_mps);
        plant_set_motion(&b, a.s.x_m, a.s.v_mps);
        double worst = 0;
        for (int k = 3000; k < 6000; k++) {
            double u = 1.2 + 0.3 * sin(k * 0.01);
            plant_frame(&a, u, true, SUB, &oa);
            plant_frame(&b, u, true, SUB, &ob);
            worst = fmax(worst, fabs(oa.x_motor_m - ob.x_motor_m));
        }
        /* The only difference is the Stribeck term, which b computed with exp() and a
         * carried by its series (both within a few ulp of eq. 3, docs/model.md "Cost"),
         * at speed where its slope is small: rounding, far below a motor count. */
        CHECK(worst < 1e-12, "motor positions differ by up to %g m in 0.3 s", worst);
        printf("    set_motion: largest difference over 0.3 s %.3g m\n", worst);
    }
    CHECK_CASE("set_motion: v = 0 is at rest, stays below break-away, leaves above it")
    {
        struct plant_params p = paper();
        p.quantisation = false;
        struct plant b;
        init(&b, &p);
        struct plant_out o;
        for (int k = 0; k < 2000; k++)
            plant_frame(&b, 0.5, true, SUB, &o);
        plant_set_motion(&b, 0.08, 0.0);
        for (int k = 0; k < 1000; k++)
            plant_frame(&b, 0.7, true, SUB, &o); /* 70 N < Fs = 78.1 N */
        CHECK(o.flags & PLANT_FLAG_STUCK, "stuck under 70 N");
        CHECK(o.x_motor_m == 0.08, "no creep: %.17g", o.x_motor_m);
        plant_frame(&b, 0.8, true, SUB, &o); /* 80 N > 78.1 N */
        CHECK(!(o.flags & PLANT_FLAG_STUCK) && o.v_mps > 0, "breaks away: v %g", o.v_mps);
    }
    CHECK_CASE("frame_follow: the transmission driven by a motor trajectory reads as plant_frame")
    {
        struct plant_params p = paper();
        p.quantisation = false;
        p.backlash = true, p.backlash_m = 4e-6;
        p.lead_error = true, p.lead_error_m = 2e-6, p.lead_error_phase_rad = 0.4;
        p.feedback_delay = true, p.scale_delay_s = 1.3e-3;
        p.cogging = true, p.cogging_n = 2;
        struct plant a, b;
        init(&a, &p);
        init(&b, &p);
        struct plant_out oa, ob;
        /* a sine command: reversals (the play), sticking, the delay line, the wind-up */
        double worst_t = 0, worst_s = 0;
        for (int k = 0; k < 40000; k++) {
            double u = 1.5 * sin(2 * M_PI * k / 10000.0);
            plant_frame(&a, u, true, SUB, &oa);
            plant_frame_follow(&b, oa.x_motor_m, oa.v_mps, u, true, SUB, &ob);
            worst_t = fmax(worst_t, fabs(oa.x_table_m - ob.x_table_m));
            worst_s = fmax(worst_s, fabs(oa.x_scale_m - ob.x_scale_m));
        }
        /* Bound (plant.h): the play's extremum inside a frame is missed by at most the
         * travel after it, a dt^2 / 8 with a <= 1000 N / 75 kg: 1.7e-8 m; everything
         * else agrees to rounding. */
        double bound = 1000.0 / p.mass_kg * FRAME * FRAME / 8;
        CHECK(worst_t <= bound, "table differs by %g m (bound %g)", worst_t, bound);
        CHECK(worst_s <= bound, "scale reading differs by %g m (bound %g)", worst_s, bound);
        printf("    frame_follow: largest difference table %.3g m, scale %.3g m (bound %.3g)\n",
               worst_t, worst_s, bound);
    }
}

int main(void)
{
    const char *env = getenv("HIL_TEST_OUT");
    if (env && *env)
        g_out = env;
    mkdir_p(g_out);
    /* Run from the repository root (make test does); params/paper.ini is read there. */
    test_params();
    test_constant_force();
    test_friction_curve();
    test_friction_switches();
    test_deflection();
    test_sticking();
    test_coulomb_events();
    test_order();
    test_order_nonlinear();
    test_endstops();
    test_endstop_events();
    test_effects();
    test_determinism();
    test_replay_helpers();
    return check_done();
}
