/* hil doctor: the discrepancy workflow (docs/doctor.md) as a command. Reads the
 * measured data (the CSV of docs/doctor.md section 1, or a bench log), runs doctor_run
 * (doctor/doctor.h) with the base parameters, and writes DIR/doctor.json, DIR/model.ini
 * (the base with the accepted effects, for hil run's [plant] params and hil replay
 * --params), the residual plots, and a short report on stdout. */
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/csv.h"
#include "common/halsampler.h"
#include "doctor/doctor.h"
#include "hil/commands.h"
#include "rundir/outdir.h"
#include "plot/plot.h"
#include "runlog/runlog.h"
#include "plant/plant.h"

static void usage(FILE *f)
{
    fprintf(f,
            "usage: hil doctor --data MEASURED.csv|RUN.lcm --params BASE.ini --out DIR\n"
            "       hil doctor --data RECORDING --map MAP.ini --params BASE.ini --out DIR\n"
            "                  [--set plant.KEY=VALUE]...\n"
            "                  [--plant-hz N] [--window-s S] [--max-steps N] [--threads N]\n"
            "                  [--no-plots] [--partial]\n\n"
            "  --data F       measured data: CSV with header t_s,u_V,x_motor_m[,x_table_m]\n"
            "                 [,x_ref_m] (500 Hz .. 100 kHz, timestamps uniform up to a jitter\n"
            "                 of 0.1 periods; row k: the command applied from t_s for one\n"
            "                 period, the positions read at t_s; no x_table_m: one sensor),\n"
            "                 or a bench log (run.lcm: the drive commands, the encoders' counts)\n"
            "  --map MAP      --data is a LinuxCNC halsampler(1) recording; MAP (INI) says\n"
            "                 what its columns are, their units, the sampler's period and\n"
            "                 what an overrun does (docs/linuxcnc.md, \"halsampler\")\n"
            "  --params P     the base model (a params file, e.g. params/paper.ini)\n"
            "  --set plant.KEY=V\n"
            "                 override a parameter of the base, as hil run does (e.g. --set\n"
            "                 plant.mass_kg=80); an unknown key is an error\n"
            "  --out DIR      doctor.json, model.ini, residual_*.png\n"
            "  --plant-hz N   integration rate of the replay for CSV data (default: 8\n"
            "                 substeps per sample within 20 .. 80 kHz; a log gives its own)\n"
            "  --window-s S   length of the re-initialised replay windows (0.1)\n"
            "  --max-steps N  steps (effects added or refit) at most (4)\n"
            "  --threads N    threads of the replay (2)\n"
            "  --partial      a bench log that is cut short or corrupt: use the whole\n"
            "                 events before that point (else it is an error)\n\n"
            "example:\n"
            "  hil doctor --data axis.csv --params params/paper.ini --out runs/doctor\n"
            "  hil doctor --data axis.txt --map axis.map --params params/paper.ini --out runs/doc\n");
}

/* A bench log as measured data. Frame k's drive command (0 V while disabled) is the
 * command applied over frame k; the positions at its start are the encoders' counts
 * at the end of frame k-1, from the state ring: what the motor encoder and the linear
 * scale read (the scale delayed when the plant has a feedback delay), before any
 * fault the bench injected on the feedback path (that is the bench's instrumentation,
 * not the axis). The model's exact positions in the state message are not used: no
 * real sensor gives them. Frame 0 has no preceding state and is skipped. */
static int data_from_log(struct doctor_data *d, const char *path, const struct plant_params *p,
                         double *plant_hz, bool partial, struct hb_err *e)
{
    struct runlog l;
    int rc = runlog_load_flags(&l, path, partial ? RUNLOG_PARTIAL : 0, e);
    if (rc < 0)
        return rc;
    if (l.note[0])
        fprintf(stderr, "hil doctor: warning: %s\n", l.note);
    if (l.naxes > 1)
        fprintf(stderr, "hil doctor: note: the log has %d axes; this reads the first (channels "
                        "cmd, drive, state, fb, ctrl), not %s's\n",
                l.naxes, l.ax[1].name);
    double *u = NULL, *xm = NULL, *xt = NULL, *xr = NULL;
    long *line = NULL;
    if (!l.have_bench) {
        rc = hb_err_set(e, -EINVAL, "%s: no bench record (not written by logd?)", path);
        goto out;
    }
    size_t nd = l.n[HIL_MSG_DRIVE], ns = l.n[HIL_MSG_STATE], nc = l.n[HIL_MSG_CTRL];
    const hil_drive_t *dr = runlog_drive(&l);
    const hil_state_t *st = runlog_state(&l);
    const hil_ctrl_t *ct = runlog_ctrl(&l);
    if (nd < 2 || ns < 2) {
        rc = hb_err_set(e, -EINVAL, "%s: %zu drive and %zu state messages: too few", path, nd,
                         ns);
        goto out;
    }
    size_t n = 0, cap = nd;
    u = malloc(cap * sizeof *u), xm = malloc(cap * sizeof *xm), xt = malloc(cap * sizeof *xt);
    xr = malloc(cap * sizeof *xr), line = malloc(cap * sizeof *line);
    if (!u || !xm || !xt || !xr || !line) {
        rc = hb_err_set(e, -ENOMEM, "out of memory");
        goto out;
    }
    double mres = p->lead_m / (double)p->motor_counts_per_rev;
    size_t j = 0, jc = 0;
    bool have_ref = nc > 0;
    for (size_t i = 0; i < nd; i++) {
        int64_t k = dr[i].tick;
        if (i > 0 && k != dr[i - 1].tick + 1) {
            rc = hb_err_set(e, -EINVAL,
                             "%s: drive ticks jump from %lld to %lld (a realtime run's lost "
                             "samples): the data must be uniformly sampled",
                             path, (long long)dr[i - 1].tick, (long long)k);
            goto out;
        }
        while (j < ns && st[j].tick < k - 1)
            j++;
        if (k == 0 || j >= ns || st[j].tick != k - 1)
            continue; /* frame 0, or no state of the frame before */
        while (jc < nc && ct[jc].tick < k)
            jc++;
        u[n] = dr[i].enable ? dr[i].u_v : 0.0;
        xm[n] = (double)st[j].motor_counts * mres;
        xt[n] = (double)st[j].scale_counts * p->scale_res_m;
        xr[n] = have_ref && jc < nc && ct[jc].tick == k ? ct[jc].x_ref_m : NAN;
        if (!isfinite(xr[n]))
            have_ref = false;
        line[n] = (long)k;
        n++;
    }
    *plant_hz = l.bench.plant_hz;
    char src[300];
    snprintf(src, sizeof src, "%s (ticks)", path);
    rc = doctor_data_set(d, n, 1.0 / l.bench.frame_hz, u, xm, xt, have_ref ? xr : NULL, line,
                         src, e);
    if (rc == 0)
        d->t0_s = n ? (double)line[0] / l.bench.frame_hz : 0;
out:
    free(u), free(xm), free(xt), free(xr), free(line);
    runlog_free(&l);
    return rc;
}

/* ---------------------------------------------------------------------------------- */
/* Plots                                                                              */
/* ---------------------------------------------------------------------------------- */

/* Enhanced text, asked for by name: the acceleration's unit mm/s^2 prints with a
 * superscript 2. A name in a text (an effect's) goes through plot_text, which escapes
 * its underscores. */
#define TERM                                                                                   \
    "if (strstrt(GPVAL_TERMINALS, 'pngcairo') > 0) { set terminal pngcairo size 1000,500 "     \
    "enhanced } else { set terminal png size 1000,500 enhanced }\n"

static void num(FILE *f, double x)
{
    if (isfinite(x))
        fprintf(f, " %.6g", x);
    else
        fprintf(f, " nan");
}

/* What the signature variable of a step is, for the plot. */
static const double *sig_var(const struct doctor_result *r, int var, double *scale,
                             const char **label)
{
    *scale = 1;
    switch (var) {
    case DOCTOR_VAR_F_VELOCITY:
    case DOCTOR_VAR_T_VELOCITY:
        *scale = 1e3, *label = "velocity (mm/s)";
        return r->v_mps;
    case DOCTOR_VAR_F_DIRECTION:
        *scale = 1e3, *label = "velocity (mm/s): the sign is the direction";
        return r->v_mps;
    case DOCTOR_VAR_F_ACCEL:
        *scale = 1e3, *label = "acceleration (mm/s^2)";
        return r->a_mps2;
    case DOCTOR_VAR_F_POSITION:
    case DOCTOR_VAR_T_POSITION:
        *scale = 1e3, *label = "position (mm)";
        return r->x_m;
    case DOCTOR_VAR_F_ANGLE:
    case DOCTOR_VAR_T_ANGLE:
        *scale = 180 / M_PI, *label = "motor angle (deg)";
        return r->angle_rad;
    case DOCTOR_VAR_T_FORCE:
        *label = "drive force (N)";
        return r->f_drive_n;
    case DOCTOR_VAR_T_POS_MOD_LEAD:
        *scale = 1e3, *label = "position modulo the lead (mm)";
        return r->pos_mod_lead_m;
    case DOCTOR_VAR_T_REVERSAL:
        *scale = 1e6,
        *label = "motor travel since the last reversal (um, + while moving in +x)";
        return r->travel_m;
    default:
        *label = "?";
        return r->v_mps;
    }
}

static int cmp_d(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* The range holding 99 % of the finite values of x (scaled) where y is finite: the
 * start's kick would otherwise squeeze the rest of a plot into a corner. */
static void robust_range(const double *x, const double *y, size_t n, double sc, double *lo,
                         double *hi)
{
    double *v = malloc(n * sizeof *v);
    size_t m = 0;
    for (size_t k = 0; v && k < n; k++)
        if (isfinite(x[k]) && isfinite(y[k]))
            v[m++] = x[k] * sc;
    *lo = *hi = NAN;
    if (m > 10) {
        qsort(v, m, sizeof *v, cmp_d);
        double a = v[m / 200], b = v[m - 1 - m / 200], pad = 0.05 * (b - a);
        *lo = a - pad, *hi = b + pad;
    }
    free(v);
}

static int write_plots(const struct doctor_result *r, const char *dir, struct hb_err *e)
{
    char path[1200];
    FILE *f = outdir_fopen(dir, "residual_time.dat", e);
    if (!f)
        return -EIO;
    const struct doctor_trace *t0 = &r->traces[0], *t1 = &r->traces[r->nsteps];
    size_t step = r->n > 20000 ? r->n / 20000 : 1;
    fprintf(f, "# t_s motor_before_um motor_after_um table_before_um table_after_um\n");
    for (size_t k = 0; k < r->n; k += step) {
        fprintf(f, "%.6f", r->t_s[k]);
        num(f, t0->r_motor_m[k] * 1e6);
        num(f, t1->r_motor_m[k] * 1e6);
        num(f, t0->r_table_m[k] * 1e6);
        num(f, t1->r_table_m[k] * 1e6);
        fputc('\n', f);
    }
    fclose(f);
    for (int i = 0; i < r->nsteps; i++) {
        const struct doctor_step *s = &r->steps[i];
        double sc;
        const char *label;
        const double *x = sig_var(r, s->signature, &sc, &label);
        bool motor = doctor_effect_channel(s->effect) == DOCTOR_CH_MOTOR;
        const struct doctor_trace *a = &r->traces[i], *b = &r->traces[i + 1];
        const double *ra = motor ? a->f_res_n : a->r_table_m,
                     *rb = motor ? b->f_res_n : b->r_table_m;
        double rs = motor ? 1 : 1e6;
        snprintf(path, sizeof path, "residual_step%d.dat", i + 1);
        f = outdir_fopen(dir, path, e);
        if (!f)
            return -EIO;
        fprintf(f, "# %s before after\n", doctor_var_name(s->signature));
        size_t dstep = r->n > 30000 ? r->n / 30000 : 1;
        for (size_t k = 0; k < r->n; k += dstep) {
            if (!isfinite(ra[k]) && !isfinite(rb[k]))
                continue;
            num(f, x[k] * sc);
            num(f, ra[k] * rs);
            num(f, rb[k] * rs);
            fputc('\n', f);
        }
        fclose(f);
    }
    char script[4096];
    plot_doctor_script(r, script, sizeof script);
    return plot_gnuplot(dir, script, e);
}

int plot_doctor_script(const struct doctor_result *r, char *script, size_t size)
{
    /* With one sensor there is no table channel to plot. */
    int m = snprintf(
        script, size,
        TERM "set datafile missing 'nan'\nset grid\nset key top right\n"
             "set output 'residual_time.png'\nset multiplot layout %d,1 title 'Output error "
             "of the replay: base model and after %d step%s'\n"
             "%sset ylabel 'motor (um)'\nplot 'residual_time.dat' u 1:2 w l lc rgb '#c03030' t "
             "'base', '' u 1:3 w l lc rgb '#2060c0' t 'after'\n"
             "%s"
             "unset multiplot\n",
        r->one_sensor ? 1 : 2, r->nsteps, r->nsteps == 1 ? "" : "s",
        r->one_sensor ? "set xlabel 'time (s)'\n" : "",
        r->one_sensor ? ""
                      : "set xlabel 'time (s)'\nset ylabel 'table (um)'\nplot "
                        "'residual_time.dat' u 1:4 w l lc rgb '#c03030' t 'base', '' u 1:5 w l "
                        "lc rgb '#2060c0' t 'after'\n");
    for (int i = 0; i < r->nsteps && m >= 0 && (size_t)m + 600 < size; i++) {
        const struct doctor_step *s = &r->steps[i];
        double sc;
        const char *label;
        const double *x = sig_var(r, s->signature, &sc, &label);
        bool motor = doctor_effect_channel(s->effect) == DOCTOR_CH_MOTOR;
        const double *ra = motor ? r->traces[i].f_res_n : r->traces[i].r_table_m;
        /* around the reversals, where the play shows; else where 99 % of the data is */
        char xr[96];
        double lo, hi;
        robust_range(x, ra, r->n, sc, &lo, &hi);
        if (s->signature == DOCTOR_VAR_T_REVERSAL)
            snprintf(xr, sizeof xr, "set xrange [-25:25]\n");
        else if (isfinite(lo) && hi > lo)
            snprintf(xr, sizeof xr, "set xrange [%.6g:%.6g]\n", lo, hi);
        else
            snprintf(xr, sizeof xr, "set autoscale x\n");
        /* The file name as it is; in the title the name as it prints. */
        char name[96];
        plot_text(doctor_effect_name(s->effect), name, sizeof name);
        m += snprintf(script + m, size - (size_t)m,
                      "%sset output 'residual_step%d_%s.png'\nset multiplot layout 1,1\n"
                      "set title 'Step %d: %s. %s against %s'\nset xlabel '%s'\n"
                      "set ylabel '%s'\nplot 'residual_step%d.dat' u 1:2 w d lc rgb "
                      "'#c03030' t 'before the step', '' u 1:3 w d lc rgb '#2060c0' t 'after'\n"
                      "unset multiplot\n",
                      xr, i + 1, doctor_effect_name(s->effect), i + 1, name,
                      motor ? "force residual of eq. 1" : "table output error", label, label,
                      motor ? "force residual (N)" : "table output error (um)", i + 1);
    }
    return m;
}

/* ---------------------------------------------------------------------------------- */

static const char *chan_name(int ch)
{
    return ch == DOCTOR_CH_TABLE ? "table" : "motor";
}

/* The candidates of screening s that passed the evidence but would have grown the
 * gap: tried as step s + 1 and rejected. */
static void report_rejected(const struct doctor_result *r, int s)
{
    for (int i = 0; s < r->nscreens && i < r->ncand[s]; i++) {
        const struct doctor_candidate *c = &r->cand[s][i];
        if (!c->gap_grew)
            continue;
        printf("  step %d tried: %s (%s):", s + 1, doctor_effect_name(c->effect),
               c->refit ? "refit" : "added");
        for (int j = 0; j < c->nparams; j++) {
            if (c->refit)
                printf(" %s %.4g -> %.4g", c->params[j].key, c->params[j].before,
                       c->params[j].value);
            else
                printf(" %s = %.4g", c->params[j].key, c->params[j].value);
        }
        printf("\n          gap %.4f -> %.4f um: rejected, a step must shrink the gap (the "
               "windowed score said it removes %.1f %% of the %s channel's output error)\n",
               c->gap_before_um, c->gap_after_um, 100 * c->ev.share,
               chan_name(doctor_effect_channel(c->effect)));
    }
}

static void report(const struct doctor_result *r, const struct doctor_data *d,
                   const char *params, const char *out)
{
    printf("hil doctor: %s, %zu samples at %.6g kHz, base model %s\n", d->source, d->n,
           1e-3 / d->dt_s, params);
    if (d->jitter_max > 1e-3)
        printf("  timestamps: jitter up to %.3g sample periods about the grid (accepted)\n",
               d->jitter_max);
    if (r->aliasing.detected)
        printf("  warning: the command is not constant over a sample: the positions respond "
               "to %.0f +- %.0f %% of each change of u_V before its row (%zu spans of steady "
               "sliding); the controller ran faster than the record (aliased), so no replay "
               "of it can be exact, and a step may stand in for the timing\n",
               100 * r->aliasing.lead, 100 * r->aliasing.se, r->aliasing.spans);
    if (r->one_sensor)
        printf("  one sensor (%s): the motor channel only; the table-side effects "
               "(compliance, backlash, feedback_delay, lead_error) are not tested\n",
               r->one_sensor_why);
    if (r->one_sensor)
        printf("  measurement noise (from the data): motor %.4g um RMS\n", r->noise_motor_um);
    else
        printf("  measurement noise (from the data): motor %.4g um, table %.4g um RMS\n",
               r->noise_motor_um, r->noise_table_um);
    printf("  gap (RMS output error less the noise): %.4f um  [motor %.4f", r->gap_before.total_um,
           r->gap_before.motor_um);
    if (!r->one_sensor)
        printf(", table %.4f", r->gap_before.table_um);
    printf("; resolved down to %.4f]\n", r->gap_floor_um);
    /* The two variables the base model's residuals depend on most. */
    int v1 = -1, v2 = -1;
    for (int v = 0; v < DOCTOR_N_VARS; v++) {
        if (r->one_sensor && v >= DOCTOR_VAR_T_VELOCITY)
            break;
        double x = r->analysis_before.eta2[v];
        if (v1 < 0 || x > r->analysis_before.eta2[v1])
            v2 = v1, v1 = v;
        else if (v2 < 0 || x > r->analysis_before.eta2[v2])
            v2 = v;
    }
    printf("  where it disagrees: %s (eta2 %.2f), %s (%.2f)\n", doctor_var_name(v1),
           r->analysis_before.eta2[v1], doctor_var_name(v2), r->analysis_before.eta2[v2]);
    double prev = r->gap_before.total_um;
    for (int i = 0; i < r->nsteps; i++) {
        const struct doctor_step *s = &r->steps[i];
        report_rejected(r, i);
        printf("  step %d: %s (%s):", i + 1, doctor_effect_name(s->effect),
               s->refit ? "refit" : "added");
        for (int j = 0; j < s->nparams; j++) {
            if (s->refit)
                printf(" %s %.4g -> %.4g", s->params[j].key, s->params[j].before,
                       s->params[j].value);
            else
                printf(" %s = %.4g", s->params[j].key, s->params[j].value);
        }
        printf("\n          gap %.4f -> %.4f um (%.1fx); removes %.1f %% of the %s channel's "
               "output error (held out %.1f / %.1f %%)\n",
               prev, s->gap_after.total_um, prev / fmax(s->gap_after.total_um, r->gap_floor_um),
               100 * s->ev.share, chan_name(doctor_effect_channel(s->effect)),
               100 * s->ev.share_holdout[0], 100 * s->ev.share_holdout[1]);
        printf("          window z %.1f, held-out z %.1f/%.1f, halves %.3f, dBIC %.3g",
               s->ev.z_windows, s->ev.z_holdout[0], s->ev.z_holdout[1], s->ev.split, s->ev.dbic);
        if (s->ev.lookalike >= 0)
            printf(", look-alike %s %.1f %%", doctor_effect_name(s->ev.lookalike),
                   100 * s->ev.lookalike_share);
        printf("\n          given away by %s: eta2 %.2f -> %.2f\n",
               doctor_var_name(s->signature), s->eta2_before, s->eta2_after);
        prev = s->gap_after.total_um;
    }
    report_rejected(r, r->nsteps);
    bool left = false;
    for (int ch = 0; ch < 2; ch++)
        left = left || r->unexplained[ch].present;
    if (r->nsteps == 0 && r->n_windows_moving < r->min_windows_moving)
        printf("  too little motion to tell: the motor moves in %zu of %zu windows, and the "
               "window tests need %zu to name an effect; none named, which says nothing "
               "(%s)\n",
               r->n_windows_moving, r->n_windows, r->min_windows_moving, r->stop_reason);
    else if (r->nsteps == 0)
        printf("  %s: %s\n", left ? "no effect of the vocabulary explains the gap" : "nothing is missing",
               r->stop_reason);
    else
        printf("  then: %s\n", r->stop_reason);
    for (int ch = 0; ch < 2; ch++) {
        const struct doctor_unexplained *u = &r->unexplained[ch];
        if (!u->present)
            continue;
        printf("  unexplained (%s channel): %.4f um, %.0f %% of the base model's; where: ",
               chan_name(ch), u->gap_um, 100 * u->share_of_base);
        for (int i = 0; i < 3 && u->var[i] >= 0; i++)
            printf("%s%s (eta2 %.2f)", i ? ", " : "", doctor_var_name(u->var[i]), u->eta2[i]);
        printf("\n          largest in");
        for (int i = 0; i < 3 && u->rms_um[i] >= 0; i++)
            printf("%s %.2f-%.2f s (%.3g um)", i ? "," : "", u->t_from_s[i], u->t_to_s[i],
                   u->rms_um[i]);
        if (u->best_effect >= 0)
            printf("; the best candidate, %s, removes %.1f %% (held out)",
                   doctor_effect_name(u->best_effect), 100 * u->best_share);
        printf("\n");
    }
    int ls = r->nscreens - 1;
    if (ls >= 0 && r->ncand[ls] > 0) {
        const struct doctor_candidate *c = &r->cand[ls][0];
        printf("  best remaining candidate: %s (%s; held-out share %.1f %%): %s\n",
               doctor_effect_name(c->effect), c->refit ? "refit" : "add",
               100 * c->share_holdout, c->verdict);
    }
    printf("  %s/doctor.json, %s/model.ini; %.1f s (%.1f s CPU), %d replays\n", out, out,
           r->runtime_s, r->cpu_s, r->evaluations);
}

/* The command line. */
struct args {
    const char *data, *params, *out, *map;
    bool plots, hz_given, partial;
    struct doctor_opts o;
    struct conf sets; /* --set plant.KEY=V */
};

/* The value of --plant-hz (c 'z'), --window-s ('w'), --max-steps ('m') or --threads
 * ('t') into a->o. Returns 0, or -1 after saying what is expected. */
static int number_opt(struct args *a, int c, const char *arg)
{
    char *end;
    switch (c) {
    case 'z':
        a->o.plant_hz = strtod(arg, &end);
        a->hz_given = true;
        /* The rates hil run accepts ([bench] plant_hz). */
        if (*end || !(a->o.plant_hz >= 100 && a->o.plant_hz <= 1e7)) {
            fprintf(stderr, "hil doctor: --plant-hz %s: expected a rate of 100 .. 10^7 Hz\n",
                    arg);
            return -1;
        }
        return 0;
    case 'w':
        a->o.window_s = strtod(arg, &end);
        /* It sizes the windows the record is cut into: 1e-300 would be an allocation
         * of every sample as a window of its own, and more. */
        if (*end || !(a->o.window_s >= 1e-3 && a->o.window_s <= 1e3)) {
            fprintf(stderr, "hil doctor: --window-s %s: expected 0.001 .. 1000 s\n", arg);
            return -1;
        }
        return 0;
    case 'm':
        a->o.max_steps = (int)strtol(arg, &end, 10);
        if (*end || a->o.max_steps < 0 || a->o.max_steps > DOCTOR_MAX_STEPS) {
            fprintf(stderr, "hil doctor: --max-steps %s: expected 0 .. %d\n", arg,
                    DOCTOR_MAX_STEPS);
            return -1;
        }
        return 0;
    default:
        a->o.threads = (int)strtol(arg, &end, 10);
        if (*end || a->o.threads < 1 || a->o.threads > 8) {
            fprintf(stderr, "hil doctor: --threads %s: expected 1 .. 8\n", arg);
            return -1;
        }
        return 0;
    }
}

/* The command line into a; a->sets is the caller's to free, whatever this returns: 0,
 * 1 after printing a usage error, or 2 for --help (printed). */
static int parse_args(int argc, char **argv, struct args *a, struct hb_err *e)
{
    static const struct option opts[] = {
        {"data", required_argument, 0, 'd'},     {"params", required_argument, 0, 'p'},
        {"out", required_argument, 0, 'o'},      {"plant-hz", required_argument, 0, 'z'},
        {"window-s", required_argument, 0, 'w'}, {"max-steps", required_argument, 0, 'm'},
        {"threads", required_argument, 0, 't'},  {"no-plots", no_argument, 0, 'P'},
        {"partial", no_argument, 0, 'A'},        {"set", required_argument, 0, 'S'},
        {"map", required_argument, 0, 'M'},      {"help", no_argument, 0, 'h'},
        {0, 0, 0, 0}};
    a->plots = true;
    doctor_opts_default(&a->o);
    conf_init(&a->sets);
    int c;
    optind = 1;
    while ((c = getopt_long(argc, argv, "d:p:o:z:w:m:t:PAS:M:h", opts, NULL)) != -1) {
        switch (c) {
        case 'd':
            a->data = optarg;
            break;
        case 'M':
            a->map = optarg;
            break;
        case 'p':
            a->params = optarg;
            break;
        case 'o':
            a->out = optarg;
            break;
        case 'z':
        case 'w':
        case 'm':
        case 't':
            if (number_opt(a, c, optarg) < 0)
                return 1;
            break;
        case 'P':
            a->plots = false;
            break;
        case 'A':
            a->partial = true;
            break;
        case 'S':
            if (hil_plant_set(&a->sets, optarg, e) < 0) {
                fprintf(stderr, "hil doctor: %s\n", e->msg);
                return 1;
            }
            break;
        case 'h':
            usage(stdout);
            return 2;
        default:
            usage(stderr);
            return 1;
        }
    }
    if (optind != argc || !a->data || !a->params || !a->out) {
        fprintf(stderr, "hil doctor: %s\n",
                optind != argc ? "unexpected argument"
                : !a->data     ? "--data is required"
                : !a->params   ? "--params is required"
                               : "--out is required");
        usage(stderr);
        return 1;
    }
    return 0;
}

/* The base model: the params file with the --set overrides (an unknown or unused key
 * is an error, as for hil run), plausible as hil run requires. Returns 0, or -1 after
 * saying why. */
static int load_base(struct plant_params *base, struct args *a, struct hb_err *e)
{
    if (plant_params_load(base, a->params, e) < 0 ||
        (a->sets.n && plant_params_apply(base, &a->sets, "plant", e) < 0) ||
        conf_unused(&a->sets, e) < 0 || plant_params_plausible(base, e) < 0) {
        fprintf(stderr, "hil doctor: %s\n", e->msg);
        return -1;
    }
    return 0;
}

/* The measured data: a halsampler recording with --map, a CSV, or else a bench log,
 * whose plant rate becomes the replay's unless --plant-hz gives one. Returns 0, or -1
 * after saying why. */
static int load_data(struct doctor_data *d, struct args *a, const struct plant_params *base,
                     struct hb_err *e)
{
    size_t n = strlen(a->data);
    int rc;
    if (a->map) {
        struct csv t;
        char note[400];
        rc = halsampler_load(&t, a->data, a->map, note, sizeof note, e);
        if (rc == 0) {
            if (note[0])
                fprintf(stderr, "hil doctor: warning: %s\n", note);
            rc = doctor_data_from_table(d, &t, e);
            csv_free(&t);
        }
    } else if (n > 4 && !strcmp(a->data + n - 4, ".csv")) {
        rc = doctor_data_load_csv(d, a->data, e);
    } else {
        double hz = a->o.plant_hz;
        rc = data_from_log(d, a->data, base, &hz, a->partial, e);
        if (!a->hz_given)
            a->o.plant_hz = hz;
    }
    if (rc < 0) {
        fprintf(stderr, "hil doctor: %s\n", e->msg);
        return -1;
    }
    return 0;
}

/* The output directory, this command's alone (rundir/outdir.h): locked, the user's
 * own, empty or a doctor directory, none of its files an input, every file created
 * afresh (a link planted in it is removed, not written through; gnuplot then writes the
 * plots into a directory only the user can write). Returns 0, or -1 after saying why. */
static int claim_outdir(struct outdir *od, const struct args *a, struct hb_err *e)
{
    static char names[8 + 2 * DOCTOR_MAX_STEPS * (DOCTOR_N_EFFECTS + 1)][64];
    const char *outputs[sizeof names / sizeof names[0] + 1];
    int no = 0;
    static const char *const fixed[] = {"doctor.json", "model.ini", "residual_time.dat",
                                        "residual_time.png"};
    for (size_t i = 0; i < sizeof fixed / sizeof fixed[0]; i++)
        outputs[no++] = fixed[i];
    for (int i = 1; i <= DOCTOR_MAX_STEPS; i++) {
        snprintf(names[no], sizeof names[0], "residual_step%d.dat", i);
        outputs[no] = names[no], no++;
        for (int x = 0; x < DOCTOR_N_EFFECTS; x++) {
            snprintf(names[no], sizeof names[0], "residual_step%d_%s.png", i,
                     doctor_effect_name(x));
            outputs[no] = names[no], no++;
        }
    }
    outputs[no] = NULL;
    const char *inputs[] = {a->data, a->params, a->map, NULL};
    if (outdir_claim(od, a->out, "doctor", inputs, outputs, e) < 0) {
        fprintf(stderr, "hil doctor: %s\n", e->msg);
        return -1;
    }
    return 0;
}

/* dir/doctor.json, and dir/model.ini: the base with the effects found, as a params
 * file. Returns 0, or -1 after saying why. */
static int write_results(const struct doctor_result *r, const char *dir, const struct args *a,
                         struct hb_err *e)
{
    FILE *f = outdir_fopen(dir, "doctor.json", e);
    if (!f || doctor_write_json(r, a->data, a->params, f) < 0 ||
        outdir_fclose(f, dir, "doctor.json", e) < 0) {
        fprintf(stderr, "hil doctor: %s\n", e->msg);
        return -1;
    }
    f = outdir_fopen(dir, "model.ini", e);
    if (!f) {
        fprintf(stderr, "hil doctor: %s\n", e->msg);
        return -1;
    }
    fprintf(f, "; hil doctor: the base model %s with the effects found in %s:", a->params,
            a->data);
    for (int i = 0; i < r->nsteps; i++)
        fprintf(f, " %s%s", doctor_effect_name(r->steps[i].effect),
                r->steps[i].refit ? " (refit)" : "");
    fprintf(f, "%s\n", r->nsteps ? "" : " none");
    if (plant_params_write(&r->model, f) < 0) {
        fprintf(stderr, "hil doctor: %s/model.ini: write failed\n", dir);
        fclose(f);
        return -1;
    }
    if (outdir_fclose(f, dir, "model.ini", e) < 0) {
        fprintf(stderr, "hil doctor: %s\n", e->msg);
        return -1;
    }
    return 0;
}

int hil_cmd_doctor(int argc, char **argv)
{
    struct args a = {0};
    struct hb_err e = {0};
    int pa = parse_args(argc, argv, &a, &e);
    if (pa) {
        conf_free(&a.sets);
        return pa == 2 ? 0 : 1;
    }
    struct plant_params base;
    int rc = load_base(&base, &a, &e);
    conf_free(&a.sets);
    if (rc < 0)
        return 1;
    struct doctor_data d;
    if (load_data(&d, &a, &base, &e) < 0)
        return 1;
    static struct outdir od;
    if (claim_outdir(&od, &a, &e) < 0) {
        doctor_data_free(&d);
        return 1;
    }
    struct doctor_result r;
    if (doctor_run(&d, &base, &a.o, &r, &e) < 0) {
        fprintf(stderr, "hil doctor: %s\n", e.msg);
        doctor_data_free(&d);
        outdir_release(&od);
        return 1;
    }
    int ret = 1;
    if (write_results(&r, od.path, &a, &e) == 0) {
        if (a.plots && write_plots(&r, od.path, &e) < 0)
            fprintf(stderr, "hil doctor: plots: %s (the results are written)\n", e.msg);
        report(&r, &d, a.params, a.out);
        ret = 0;
    }
    outdir_release(&od);
    doctor_result_free(&r);
    doctor_data_free(&d);
    return ret;
}
