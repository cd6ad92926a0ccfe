/* perf_plant: nanoseconds per substep of the plant model against the same equations
 * integrated with GSL's odeiv2 RK4, on one core.
 *
 *     perf_plant [OUTDIR]      prints JSON on stdout, writes OUTDIR/plant.json
 *
 * The command: a closed-loop run first records one command voltage per 10 kHz frame
 * (a P position loop and a PI velocity loop on the quantised motor encoder, as ctrld
 * will do), over a 10 s programme that dwells, creeps through stick-slip at 0.2-0.5
 * mm/s, runs the paper's reciprocal moves (3.6 and 5.7 mm/s, Ta 200 and 50 ms) and
 * feed moves up to 40 mm/s. The timed runs replay that voltage sequence open-loop
 * (deterministic plant: the same trajectory), so only the model is timed.
 *
 * Baseline: the same eqs. 1-3 as an ODE system for gsl_odeiv2_step_apply with
 * gsl_odeiv2_step_rk4 at the same fixed step, with the same stick/slip and end-stop
 * logic between steps. GSL's rk4 also estimates its error by step doubling (12
 * right-hand sides per step); a hand-written 4-evaluation RK4 is timed as well so the
 * figure can be read both ways. Each figure is the best of REPS repetitions.
 */
#include <errno.h>
#include <gsl/gsl_errno.h>
#include <gsl/gsl_odeiv2.h>
#include <math.h>
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "perf/jsonout.h"
#include "plant/plant.h"

#define FRAME_HZ 10000
#define SUBSTEPS 8
#define DURATION_S 10.0
#define REPS 7

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* ---- the motion programme and the recording controller ------------------------- */

/* Reference position [m] at time t: segments of dwell, creep and moves. */
struct seg {
    double t_end, v_mps, ta_s, dist_m; /* a move of dist at speed v with ramps ta */
};

static double ref_mixed(double t, double *v_ref)
{
    /* (duration, peak speed, accel time, signed distance); dist 0 = dwell */
    static const struct seg prog[] = {
        {0.5, 0, 0, 0},
        {1.5, 0.0002, 0.05, 0.0002}, /* creep, stick-slip */
        {2.5, 0.0005, 0.05, -0.0004},
        {2.8, 0, 0, 0},
        {4.2, 0.0036, 0.2, 0.004},
        {5.6, 0.0036, 0.2, -0.004}, /* Table 2 moves */
        {6.6, 0.0057, 0.05, 0.005},
        {7.6, 0.0057, 0.05, -0.005},
        {8.0, 0, 0, 0},
        {9.0, 0.040, 0.05, 0.030}, /* feed moves */
        {10.0, 0.040, 0.05, -0.030},
    };
    double t0 = 0, x = 0;
    *v_ref = 0;
    for (size_t i = 0; i < sizeof prog / sizeof prog[0]; i++) {
        const struct seg *s = &prog[i];
        if (s->dist_m == 0) {
            if (t < s->t_end)
                return x;
            t0 = s->t_end;
            continue;
        }
        double sgn = s->dist_m > 0 ? 1 : -1, d = fabs(s->dist_m), a = s->v_mps / s->ta_s;
        double tc = d / s->v_mps - s->ta_s; /* cruise time (moves are long enough) */
        double tm = 2 * s->ta_s + tc, tau = t - t0, p, v;
        if (tau >= tm || t >= s->t_end) {
            if (t < s->t_end) {
                return x + s->dist_m;
            }
            x += s->dist_m;
            t0 = s->t_end;
            continue;
        }
        if (tau < s->ta_s)
            p = 0.5 * a * tau * tau, v = a * tau;
        else if (tau < s->ta_s + tc)
            p = 0.5 * a * s->ta_s * s->ta_s + s->v_mps * (tau - s->ta_s), v = s->v_mps;
        else {
            double r = tm - tau;
            p = d - 0.5 * a * r * r, v = a * r;
        }
        *v_ref = sgn * v;
        return x + sgn * p;
    }
    return x;
}

/* The paper's Fig. 9 motion: a sine of 50 mm amplitude and period 2 pi s about mid-
 * stroke (amplitude ramped in over the first 0.5 s); the axis moves except at the
 * reversals. */
static double ref_sine(double t, double *v_ref)
{
    double ramp = t < 0.5 ? t / 0.5 : 1.0;
    *v_ref = 0.05 * (ramp * cos(t) + (t < 0.5 ? sin(t) / 0.5 : 0.0));
    return 0.05 * ramp * sin(t);
}

typedef double (*ref_fn)(double t, double *v_ref);

/* Records the closed-loop command of the programme; returns the number of frames. */
static size_t record_command(const struct plant_params *p, ref_fn ref_pos, double *u,
                             size_t max)
{
    struct plant pl;
    struct hb_err e;
    if (plant_init(&pl, p, 1.0 / (FRAME_HZ * SUBSTEPS), &e) < 0) {
        fprintf(stderr, "perf_plant: %s\n", e.msg);
        exit(1);
    }
    const double kp = 150.0;              /* position loop [1/s] */
    const double kv = 20000.0, ti = 0.01; /* velocity PI [N s/m], [s] */
    const double T = 1.0 / FRAME_HZ, ku = pl.k_u, res = pl.motor_res_m;
    double integ = 0, prev = NAN, v_f = 0;
    struct plant_out o;
    plant_frame(&pl, 0, true, 0, &o);
    size_t n = 0;
    for (; n < max && n * T < DURATION_S; n++) {
        double t = n * T, vr;
        double xr = p->x0_m + ref_pos(t, &vr);
        double xm = (double)o.motor_counts * res;
        double vm = isnan(prev) ? 0 : (xm - prev) / T;
        prev = xm;
        v_f += (vm - v_f) * 0.3; /* first-order filter on the encoder velocity */
        double vc = vr + kp * (xr - xm);
        double ev = vc - v_f;
        integ += ev * T / ti;
        double f = kv * (ev + integ);
        double volt = f / ku;
        if (volt > 10)
            volt = 10;
        if (volt < -10)
            volt = -10;
        u[n] = volt;
        plant_frame(&pl, volt, true, SUBSTEPS, &o);
    }
    return n;
}

/* ---- baseline: eqs. 1-3 for GSL --------------------------------------------------- */

struct base {
    const struct plant *pl; /* constants only (friction table, mass) */
    double f;               /* applied force this step */
    double x_lo, x_hi;      /* end stops of the motor position for this frame's force */
    int dir;                /* 0 positive, 1 negative */
    double x, v;
    int stuck, stop;
    long stuck_steps;
};

static double base_friction(const struct plant_dir *d, double v)
{
    /* Eq. 3 as a C user writes it: one exp() per evaluation. */
    return d->fc + d->mu * v + d->ds * exp(-fabs(v) * d->inv_vs);
}

static int base_rhs(double t, const double y[], double dydt[], void *params)
{
    (void)t;
    const struct base *b = params;
    dydt[0] = y[1];
    dydt[1] = (b->f - base_friction(&b->pl->dir[b->dir], y[1])) * b->pl->inv_mass;
    return GSL_SUCCESS;
}

static int base_breakaway(const struct base *b)
{
    if (b->f > b->pl->dir[0].fbreak && b->stop != 1)
        return 1;
    if (b->f < b->pl->dir[1].fbreak && b->stop != -1)
        return -1;
    return 0;
}

static void base_clamp(struct base *b)
{
    if (b->x < b->x_lo)
        b->x = b->x_lo, b->v = 0, b->stuck = 1, b->stop = -1;
    else if (b->x > b->x_hi)
        b->x = b->x_hi, b->v = 0, b->stuck = 1, b->stop = 1;
}

typedef void (*stepper_fn)(void *ctx, struct base *b, double h, double y[2]);

/* The same between-step logic as the plant: stick, break away, stop at v = 0 inside a
 * step (with the rest of the step after an immediate reversal), clamp at the stops. */
static void base_substep(struct base *b, double dt, stepper_fn step, void *ctx)
{
    double h = dt;
    if (b->stuck) {
        int d = base_breakaway(b);
        if (!d) {
            b->stuck_steps++;
            return;
        }
        b->stuck = 0, b->stop = 0, b->dir = d > 0 ? 0 : 1, b->v = 0;
    }
    for (int pass = 0; pass < 2 && h > 0; pass++) {
        double y[2] = {b->x, b->v};
        double sgn = b->dir ? -1 : 1;
        step(ctx, b, h, y);
        if (sgn * y[1] <= 0) {
            double tau = b->v != y[1] ? h * b->v / (b->v - y[1]) : 0;
            b->x += 0.5 * tau * b->v, b->v = 0, b->stuck = 1;
            base_clamp(b);
            int d = b->stop ? 0 : base_breakaway(b);
            if (!d)
                return;
            b->stuck = 0, b->dir = d > 0 ? 0 : 1;
            h -= tau;
            continue;
        }
        b->x = y[0], b->v = y[1];
        base_clamp(b);
        return;
    }
}

struct gsl_ctx {
    gsl_odeiv2_step *s;
    gsl_odeiv2_system sys;
    double yerr[2];
};

static void gsl_stepper(void *ctx, struct base *b, double h, double y[2])
{
    struct gsl_ctx *g = ctx;
    g->sys.params = b; /* the right-hand side reads this step's force and direction */
    gsl_odeiv2_step_apply(g->s, 0.0, h, y, g->yerr, NULL, NULL, &g->sys);
}

static void hand_rk4(void *ctx, struct base *b, double h, double y[2])
{
    (void)ctx;
    double k1[2], k2[2], k3[2], k4[2], t[2];
    base_rhs(0, y, k1, b);
    t[0] = y[0] + 0.5 * h * k1[0], t[1] = y[1] + 0.5 * h * k1[1];
    base_rhs(0, t, k2, b);
    t[0] = y[0] + 0.5 * h * k2[0], t[1] = y[1] + 0.5 * h * k2[1];
    base_rhs(0, t, k3, b);
    t[0] = y[0] + h * k3[0], t[1] = y[1] + h * k3[1];
    base_rhs(0, t, k4, b);
    y[0] += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]);
    y[1] += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]);
}

/* Runs the baseline over the command; returns seconds, fills the final x and the
 * largest distance from the plant's frame positions in xs (when given). */
static double run_base(const struct plant *pl, const double *u, size_t n, stepper_fn step,
                       void *ctx, const double *xs, double *maxdx, long *stuck)
{
    struct base b = {.pl = pl, .x = pl->s.x_m, .stuck = 1, .stop = pl->s.stop};
    const double dt = pl->dt_s;
    double md = 0;
    double t0 = now_s();
    for (size_t k = 0; k < n; k++) {
        b.f = pl->k_u * u[k];
        /* The stops hold the table; the motor winds by f C(x) beyond them (eq. 9). */
        const struct plant_params *p = &pl->p;
        b.x_lo = b.f * (p->c1_per_n * p->lt_m + p->c2_m_per_n);
        b.x_hi = p->stroke_m + b.f * (p->c1_per_n * (p->lt_m - p->stroke_m) + p->c2_m_per_n);
        for (int i = 0; i < SUBSTEPS; i++)
            base_substep(&b, dt, step, ctx);
        if (xs) {
            double d = fabs(b.x - xs[k]);
            md = d > md ? d : md;
        }
    }
    double t = now_s() - t0;
    if (maxdx)
        *maxdx = md;
    if (stuck)
        *stuck = b.stuck_steps;
    return t;
}

struct figures {
    double plant_ns, gsl_ns, hand_ns, stuck_fraction;
    double checksum;
};

/* Times the plant and both baselines on the command u[0..n). */
static struct figures measure(struct plant *pl, const double *u, size_t n, double *xs)
{
    struct figures fg = {INFINITY, INFINITY, INFINITY, 0, 0};
    const double steps = (double)n * SUBSTEPS;
    struct plant_out o;
    for (int r = 0; r < REPS; r++) {
        plant_reset(pl);
        long stuck = 0;
        double t0 = now_s();
        for (size_t k = 0; k < n; k++) {
            plant_frame(pl, u[k], true, SUBSTEPS, &o);
            xs[k] = pl->s.x_m;
            stuck += (o.flags & PLANT_FLAG_STUCK) != 0;
        }
        double t = now_s() - t0;
        fg.checksum = o.x_table_m;
        fg.stuck_fraction = (double)stuck / (double)n;
        fg.plant_ns = fmin(fg.plant_ns, t / steps * 1e9);
    }
    struct gsl_ctx g = {.s = gsl_odeiv2_step_alloc(gsl_odeiv2_step_rk4, 2)};
    g.sys = (gsl_odeiv2_system){base_rhs, NULL, 2, NULL};
    plant_reset(pl);
    for (int r = 0; r < REPS; r++) {
        double t = run_base(pl, u, n, gsl_stepper, &g, NULL, NULL, NULL);
        fg.gsl_ns = fmin(fg.gsl_ns, t / steps * 1e9);
        t = run_base(pl, u, n, hand_rk4, NULL, NULL, NULL, NULL);
        fg.hand_ns = fmin(fg.hand_ns, t / steps * 1e9);
    }
    gsl_odeiv2_step_free(g.s);
    return fg;
}

/* Open-loop agreement of plant and GSL RK4 where the motion is stable: 2 V for 0.2 s
 * from rest (break-away, acceleration to ~70 mm/s), then -2 V (deceleration, a stop at
 * v = 0 inside a substep, immediate reversal), 0.4 s in all. Largest |dx| [m]. */
static double agreement(struct plant *pl)
{
    enum { N = 4000 };
    static double u[N], xs[N];
    for (int k = 0; k < N; k++)
        u[k] = k < 2000 ? 2.0 : -2.0;
    plant_reset(pl);
    struct plant_out o;
    for (int k = 0; k < N; k++) {
        plant_frame(pl, u[k], true, SUBSTEPS, &o);
        xs[k] = pl->s.x_m;
    }
    struct gsl_ctx g = {.s = gsl_odeiv2_step_alloc(gsl_odeiv2_step_rk4, 2)};
    g.sys = (gsl_odeiv2_system){base_rhs, NULL, 2, NULL};
    plant_reset(pl);
    double md = 0;
    run_base(pl, u, N, gsl_stepper, &g, xs, &md, NULL);
    gsl_odeiv2_step_free(g.s);
    return md;
}

int main(int argc, char **argv)
{
    const char *outdir = argc > 1 ? argv[1] : NULL;
    /* One core: pin to the CPU we start on so the timing is not split by migrations. */
    cpu_set_t set;
    CPU_ZERO(&set);
    int cpu = sched_getcpu();
    if (cpu >= 0) {
        CPU_SET(cpu, &set);
        sched_setaffinity(0, sizeof set, &set);
    }

    struct plant_params p;
    plant_params_default(&p);
    size_t max = (size_t)(DURATION_S * FRAME_HZ) + 1;
    double *u = malloc(max * sizeof *u), *us = malloc(max * sizeof *us);
    double *xs = malloc(max * sizeof *xs);
    if (!u || !us || !xs)
        return 1;
    size_t n = record_command(&p, ref_mixed, u, max);
    size_t ns = record_command(&p, ref_sine, us, max);

    struct plant pl;
    struct hb_err e;
    if (plant_init(&pl, &p, 1.0 / (FRAME_HZ * SUBSTEPS), &e) < 0) {
        fprintf(stderr, "perf_plant: %s\n", e.msg);
        return 1;
    }
    struct figures mix = measure(&pl, u, n, xs);
    struct figures sine = measure(&pl, us, ns, xs);
    double agree = agreement(&pl);

    double rt_ns = 1e9 / (FRAME_HZ * SUBSTEPS); /* 12500 ns per substep at 80 kHz */
    json_t *o = json_object();
    bench_json_num(o, "plant_ns_per_step", mix.plant_ns);
    bench_json_num(o, "plant_x_realtime_80khz", rt_ns / mix.plant_ns);
    bench_json_num(o, "gsl_ns_per_step", mix.gsl_ns);
    bench_json_num(o, "gsl_x_realtime_80khz", rt_ns / mix.gsl_ns);
    bench_json_num(o, "speedup_vs_gsl", mix.gsl_ns / mix.plant_ns);
    bench_json_num(o, "rk4_hand_ns_per_step", mix.hand_ns);
    bench_json_num(o, "speedup_vs_rk4_hand", mix.hand_ns / mix.plant_ns);
    bench_json_num(o, "stuck_frame_fraction", mix.stuck_fraction);
    bench_json_num(o, "sine_plant_ns_per_step", sine.plant_ns);
    bench_json_num(o, "sine_plant_x_realtime_80khz", rt_ns / sine.plant_ns);
    bench_json_num(o, "sine_gsl_ns_per_step", sine.gsl_ns);
    bench_json_num(o, "sine_speedup_vs_gsl", sine.gsl_ns / sine.plant_ns);
    bench_json_num(o, "sine_stuck_frame_fraction", sine.stuck_fraction);
    json_object_set_new(o, "target_1000x_realtime_met",
                        json_boolean(rt_ns / fmax(mix.plant_ns, sine.plant_ns) >= 1000));
    json_object_set_new(
        o, "target_5x_gsl_met",
        json_boolean(fmin(mix.gsl_ns / mix.plant_ns, sine.gsl_ns / sine.plant_ns) >= 5));
    bench_json_num(o, "open_loop_max_dx_vs_gsl_m", agree);
    json_object_set_new(o, "substeps_per_run", json_integer((json_int_t)(n * SUBSTEPS)));
    json_object_set_new(o, "repetitions", json_integer(REPS));
    /* The checksum must read back as the same double: all 17 digits. */
    char sum[40];
    snprintf(sum, sizeof sum, "%.17g", mix.checksum);
    json_object_set_new(o, "checksum_x_table_m", json_string(sum));
    char cmd[400];
    snprintf(
        cmd, sizeof cmd,
        "closed-loop P/PI recording (motor encoder, 10 kHz) replayed open-loop, %d substeps "
        "per frame: dwell, 0.2-0.5 mm/s stick-slip creep, 3.6 and 5.7 mm/s reciprocal moves "
        "(Ta 200/50 ms), 40 mm/s feed moves; sine_*: the Fig. 9 sine, 50 mm amplitude, "
        "period 2 pi s",
        SUBSTEPS);
    json_object_set_new(o, "command", json_string(cmd));
    json_object_set_new(
        o, "baseline",
        json_string("gsl_odeiv2_step_apply with gsl_odeiv2_step_rk4, same step and "
                    "stick/stop logic; GSL's rk4 estimates its error by step "
                    "doubling (12 right-hand sides per step), rk4_hand is a plain "
                    "4-evaluation RK4"));
    char path[4096];
    if (outdir)
        snprintf(path, sizeof path, "%s/plant.json", outdir);
    if (bench_json_write(o, outdir ? path : NULL) < 0) {
        fprintf(stderr, "perf_plant: cannot write %s\n", path);
        return 1;
    }
    printf("plant %.2f ns/substep = %.0fx real time at 80 kHz (sine %.2f ns = %.0fx); GSL "
           "rk4 %.2f ns, %.1fx slower (sine %.1fx); hand RK4 %.2f ns, %.1fx slower\n",
           mix.plant_ns, rt_ns / mix.plant_ns, sine.plant_ns, rt_ns / sine.plant_ns, mix.gsl_ns,
           mix.gsl_ns / mix.plant_ns, sine.gsl_ns / sine.plant_ns, mix.hand_ns,
           mix.hand_ns / mix.plant_ns);
    free(u);
    free(us);
    free(xs);
    return 0;
}
