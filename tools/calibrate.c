/* calibrate: fits the reference controller's default gains so that the bench
 * reproduces the paper's Table 2 (HIL column: peak and RMS following error of three
 * reciprocal motions), using the in-process loop (loop/loop.h: the very code the
 * daemons run). The fit minimises the sum of squared relative errors of the six
 * numbers over kp, kv, ki, kvff and kaff (log-parametrised, GSL's Nelder-Mead).
 *
 *   calibrate                       fit from the scenario defaults, print the result
 *   calibrate --eval [--set k=v]..  evaluate the current defaults (or overrides)
 *   calibrate --run S.ini [--trace F.csv] [--set k=v]..  one scenario, its metrics
 *
 * The result is copied by hand into scenario/scenario.c's defaults and documented in
 * docs/paper.md ("Calibration"); `make paper` re-evaluates it. */
#include <gsl/gsl_multimin.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "metrics/metrics.h"
#include "loop/loop.h"
#include "scenario/scenario.h"

static const char *const files[3] = {"scenarios/paper/table2-1.ini", "scenarios/paper/table2-2.ini",
                                     "scenarios/paper/table2-3.ini"};
static const double paper_peak[3] = {39.39, 48.05, 60.07};
static const double paper_rms[3] = {10.41, 13.19, 14.92};

static const char *names[5] = {"kp", "kv", "ki", "kvff", "kaff"};
static char *sets[16];
static int nsets;
static int fixed = -1; /* --fix NAME=VALUE: a gain held fixed during the fit */
static double fixed_value;

static FILE *trace; /* --trace FILE: every frame of --run as CSV */

static int on_frame(void *arg, const struct loop_frame *f)
{
    metrics_frame(arg, f->state, f->ctrl);
    if (trace)
        fprintf(trace, "%lld,%.9g,%.9g,%.9g,%.9g,%.6g,%.6g,%d\n", (long long)f->state->tick,
                f->ctrl->x_ref_m, f->state->x_table_m, f->state->x_motor_m, f->ctrl->fe_m,
                f->ctrl->u_v, f->state->v_mps, f->state->flags);
    return 0;
}

/* Runs the three conditions with gains g (NULL: the defaults with the --set list). */
static int evaluate(const double *g, double peak[3], double rms[3])
{
    for (int i = 0; i < 3; i++) {
        char buf[5][64], *all[21];
        int n = 0;
        for (int j = 0; j < nsets; j++)
            all[n++] = sets[j];
        if (g)
            for (int j = 0; j < 5; j++) {
                snprintf(buf[j], sizeof buf[j], "controller.%s=%.9g", names[j], g[j]);
                all[n++] = buf[j];
            }
        struct scenario s;
        struct hb_err e;
        if (scenario_load(&s, files[i], all, n, &e) < 0) {
            fprintf(stderr, "calibrate: %s\n", e.msg);
            return -1;
        }
        struct metrics m;
        metrics_init(&m, &s);
        struct loop_hooks h = {on_frame, NULL, &m};
        if (loop_run(&s, &h, &e) < 0) {
            fprintf(stderr, "calibrate: %s\n", e.msg);
            scenario_free(&s);
            return -1;
        }
        peak[i] = metrics_fe_peak_um(&m);
        rms[i] = metrics_fe_rms_um(&m);
        scenario_free(&s);
    }
    return 0;
}

static double cost_of(const double peak[3], const double rms[3])
{
    double c = 0;
    for (int i = 0; i < 3; i++) {
        double a = peak[i] / paper_peak[i] - 1, b = rms[i] / paper_rms[i] - 1;
        c += a * a + b * b;
    }
    return c;
}

/* x: log of kp, kv, ki; kvff and kaff through a softplus-free square (>= 0). */
static void gains(const gsl_vector *x, double g[5])
{
    g[0] = exp(gsl_vector_get(x, 0));
    g[1] = exp(gsl_vector_get(x, 1));
    g[2] = exp(gsl_vector_get(x, 2));
    g[3] = gsl_vector_get(x, 3) * gsl_vector_get(x, 3);
    g[4] = gsl_vector_get(x, 4) * gsl_vector_get(x, 4);
    if (g[3] > 1)
        g[3] = 1;
    if (fixed >= 0)
        g[fixed] = fixed_value;
}

static double cost(const gsl_vector *x, void *arg)
{
    (void)arg;
    double g[5], peak[3], rms[3];
    gains(x, g);
    if (evaluate(g, peak, rms) < 0 || !isfinite(peak[0]))
        return 1e9;
    return cost_of(peak, rms);
}

static void report(const double peak[3], const double rms[3])
{
    printf("condition            bench peak/RMS um   paper HIL peak/RMS um   ratio\n");
    for (int i = 0; i < 3; i++)
        printf("%-22s %7.2f / %6.2f      %7.2f / %6.2f        %.3f / %.3f\n", files[i] + 16,
               peak[i], rms[i], paper_peak[i], paper_rms[i], peak[i] / paper_peak[i],
               rms[i] / paper_rms[i]);
    printf("cost (sum of squared relative errors) %.5f\n", cost_of(peak, rms));
}

int main(int argc, char **argv)
{
    int eval = 0;
    const char *run = NULL;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--eval"))
            eval = 1;
        else if (!strcmp(argv[i], "--run") && i + 1 < argc)
            run = argv[++i];
        else if (!strcmp(argv[i], "--fix") && i + 1 < argc) {
            char name[16];
            if (sscanf(argv[++i], "%15[^=]=%lf", name, &fixed_value) == 2)
                for (int j = 0; j < 5; j++)
                    if (!strcmp(names[j], name))
                        fixed = j;
            if (fixed < 0) {
                fprintf(stderr, "calibrate: --fix NAME=VALUE with NAME one of kp kv ki kvff kaff\n");
                return 1;
            }
        } else if (!strcmp(argv[i], "--trace") && i + 1 < argc) {
            trace = fopen(argv[++i], "w");
            if (trace)
                fprintf(trace, "tick,x_ref_m,x_table_m,x_motor_m,fe_m,u_v,v_mps,flags\n");
        }
        else if (!strcmp(argv[i], "--set") && i + 1 < argc && nsets < 16)
            sets[nsets++] = argv[++i];
        else {
            fprintf(stderr, "usage: calibrate [--eval] [--set section.key=value]...\n");
            return 1;
        }
    }
    double peak[3], rms[3];
    if (run) {
        struct scenario s;
        struct hb_err e;
        if (scenario_load(&s, run, sets, nsets, &e) < 0) {
            fprintf(stderr, "calibrate: %s\n", e.msg);
            return 1;
        }
        struct metrics m;
        metrics_init(&m, &s);
        struct loop_hooks h = {on_frame, NULL, &m};
        loop_run(&s, &h, &e);
        json_t *j = metrics_json(&m);
        if (!j || metrics_dump_json(j, stdout) < 0)
            fprintf(stderr, "calibrate: cannot write the summary\n");
        json_decref(j);
        scenario_free(&s);
        return 0;
    }
    if (eval) {
        if (evaluate(NULL, peak, rms) < 0)
            return 1;
        report(peak, rms);
        return 0;
    }
    struct scenario s;
    struct hb_err e;
    if (scenario_load(&s, files[0], sets, nsets, &e) < 0) {
        fprintf(stderr, "calibrate: %s\n", e.msg);
        return 1;
    }
    gsl_vector *x = gsl_vector_alloc(5), *step = gsl_vector_alloc(5);
    gsl_vector_set(x, 0, log(s.ctrl.kp));
    gsl_vector_set(x, 1, log(s.ctrl.kv));
    gsl_vector_set(x, 2, log(s.ctrl.ki));
    gsl_vector_set(x, 3, sqrt(s.ctrl.kvff));
    gsl_vector_set(x, 4, sqrt(s.ctrl.kaff));
    scenario_free(&s);
    gsl_vector_set_all(step, 0.4);
    gsl_vector_set(step, 3, 0.3);
    gsl_vector_set(step, 4, 1.0);
    gsl_multimin_function fn = {cost, 5, NULL};
    gsl_multimin_fminimizer *mm = gsl_multimin_fminimizer_alloc(gsl_multimin_fminimizer_nmsimplex2, 5);
    gsl_multimin_fminimizer_set(mm, &fn, x, step);
    for (int it = 0; it < 400; it++) {
        if (gsl_multimin_fminimizer_iterate(mm))
            break;
        double size = gsl_multimin_fminimizer_size(mm);
        if (it % 10 == 0) {
            double g[5];
            gains(mm->x, g);
            fprintf(stderr, "iter %3d cost %.5f kp %.4g kv %.4g ki %.4g kvff %.4g kaff %.4g\n",
                    it, mm->fval, g[0], g[1], g[2], g[3], g[4]);
        }
        if (gsl_multimin_test_size(size, 1e-3) == GSL_SUCCESS)
            break;
    }
    double g[5];
    gains(mm->x, g);
    printf("kp = %.4g\nkv = %.4g\nki = %.4g\nkvff = %.4g\nkaff = %.4g\n", g[0], g[1], g[2],
           g[3], g[4]);
    evaluate(g, peak, rms);
    report(peak, rms);
    gsl_multimin_fminimizer_free(mm);
    gsl_vector_free(x);
    gsl_vector_free(step);
    return 0;
}
