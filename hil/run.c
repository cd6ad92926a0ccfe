/* hil run: start a bench, run a scenario, supervise, write the run directory.
 *
 * 1. Load the scenario with its --set overrides and check everything: a bad file
 *    fails here, before any daemon starts, naming file, line and key.
 * 2. Write the run directory's scenario.ini (resolved, with origins) and params.ini.
 * 3. Create the instance's shared memory (clock and rings; node/inst.h).
 * 4. Start logd, plantd (or [bench] plant_daemon), faultd, iod, ctrld (each with
 *    --instance and the resolved scenario), wait until all have joined the clock,
 *    start the clock (realtime: a clock thread releases each batch at its due time).
 * 5. Supervise: a daemon that dies is started again (it resumes from its checkpoint);
 *    a clock that stops advancing is explained (who holds it: dead, stalled or slow);
 *    Ctrl-C stops everything cleanly. Steps 4 and 5 are hil/supervise.h.
 * 6. At the end: summary.json from run.lcm, PNG plots, a short summary on stdout, and
 *    every shared-memory segment of the instance removed.
 * With --scope a `hil scope` process watches the run (hil/runscope.h); with
 * --replay-faults faultd repeats a recorded run's manual faults (hil/replayfaults.h). */
#include <errno.h>
#include <getopt.h>
#include <stdarg.h>
#include <libgen.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "hil/chaos.h"
#include "hil/commands.h"
#include "hil/linuxcnc.h"
#include "metrics/metrics.h"
#include "rundir/outdir.h"
#include "rundir/resolved.h"
#include "plot/plot.h"
#include "hil/replayfaults.h"
#include "runlog/runlog.h"
#include "metrics/xy.h"
#include "hil/runscope.h"
#include "hil/supervise.h"
#include "node/inst.h"
#include "scenario/scenario.h"

static volatile sig_atomic_t run_stop;

static void on_signal(int sig)
{
    (void)sig;
    run_stop = 1;
}

struct run {
    struct scenario s;
    char out[1024];
    char bindir[1024];
    const char *instance;
    struct topo topo;        /* its rings and daemons, one plant stage per axis */
    struct inst in;
    struct sup sup;          /* the daemons (hil/supervise.h) */
    int64_t end;
    bool lockstep;
    uint32_t horizon;        /* frames per batch (scenario_horizon) */
    const char *horizon_why;
    /* realtime */
    uint64_t lat_hist[SHM_CLOCK_LAT_BINS]; /* iod's frame latency, 1 us bins (shm/clock.h) */
    uint64_t lat_n, lat_missed;            /* frames; those finished after the next was due */
    int iod_part;
    bool quiet;
    const char *scope_addr;  /* --scope[=ADDR]: NULL without */
    struct runscope scope;
    char manual[1200];       /* --replay-faults: faultd's script, "" without */
    bool lcnc;               /* [controller] kind = linuxcnc (hil/linuxcnc.h) */
    struct lcnc lc;
    int chaos_n;             /* --chaos N: signals to send (hil/chaos.h); -1: none */
    uint64_t chaos_seed;
    bool chaos_seeded;       /* --chaos-seed given */
    struct chaos chaos;
};

static void usage(FILE *f)
{
    fprintf(f,
            "usage: hil run SCENARIO.ini [--out DIR] [--mode lockstep|realtime] [--set sec.key=val]...\n\n"
            "  --out DIR        run directory (default runs/<scenario name>)\n"
            "  --mode M         lockstep (deterministic, as fast as possible) or realtime\n"
            "  --set S.K=V      override any scenario key, e.g. --set fault.delay.delay_ms=2.5\n"
            "  --keys           every scenario key, its range, default and meaning (docs/keys.md)\n"
            "  --instance NAME  bench instance (default: hil); two benches need two names\n"
            "  --kill NAME@T    SIGKILL daemon NAME when bench time reaches T s (tests; the\n"
            "                   supervisor restarts it)\n"
            "  --chaos N        send N random SIGKILL, SIGTERM and SIGSTOP/SIGCONT to the\n"
            "                   daemons (logd included) at random ticks; lockstep data stay\n"
            "                   identical to an undisturbed run's (hil/chaos.h)\n"
            "  --chaos-seed S   the storm's seed (default: from the clock; printed)\n"
            "  --quiet          no progress lines\n"
            "  --scope[=ADDR]   watch the run live in a browser: starts `hil scope` on ADDR\n"
            "                   (default 127.0.0.1:8080; see hil scope --help) for the run\n"
            "  --replay-faults RUN.lcm\n"
            "                   apply the manual faults recorded in RUN.lcm (hil scope's\n"
            "                   buttons) at the same ticks; with the same scenario in\n"
            "                   lockstep mode the new run.lcm is byte-identical\n\n"
            "writes DIR/run.lcm, summary.json, scenario.ini, params.ini, position.png,\n"
            "following_error.png, command.png, and one log per daemon.\n"
            "example: hil run scenarios/paper/fig9-semi.ini --out runs/fig9-semi\n"
            "         hil run scenarios/default.ini --scope      # then open the URL it prints\n");
}

static double percentile_us(const struct run *r, double q)
{
    if (!r->lat_n)
        return NAN;
    uint64_t want = (uint64_t)ceil(q * r->lat_n), acc = 0;
    for (int i = 0; i < SHM_CLOCK_LAT_BINS; i++) {
        acc += r->lat_hist[i];
        if (acc >= want)
            return i;
    }
    return SHM_CLOCK_LAT_BINS - 1;
}

static int parse_kill(struct run *r, const char *arg)
{
    const char *at = strchr(arg, '@');
    if (!at || at == arg || r->sup.nkill == SUP_MAX_KILLS)
        return -1;
    snprintf(r->sup.kill[r->sup.nkill].name, sizeof r->sup.kill[0].name, "%.*s", (int)(at - arg), arg);
    char *end;
    double t = strtod(at + 1, &end);
    /* NaN passes t < 0 and became tick 0; inf would overflow the tick. */
    if (end == at + 1 || *end || !isfinite(t) || t < 0 || t > 1e9)
        return -1;
    r->sup.kill[r->sup.nkill].tick = (int64_t)llround(t * 1e6); /* seconds for now, ticks later */
    r->sup.nkill++;
    return 0;
}

static void notice(void *arg, const char *msg)
{
    if (!((struct run *)arg)->quiet)
        fprintf(stderr, "hil: %s\n", msg);
}

static int write_outputs(struct run *r)
{
    struct hb_err e = {0};
    if (outdir_write_resolved(r->out, &r->s, "run", &e) < 0) {
        fprintf(stderr, "hil: %s\n", e.msg);
        return -1;
    }
    return 0;
}

/* A figure of the printed summary: the number with its unit, or what its absence means
 * (never "nan"). Returns buf. */
static const char *fig(double v, int decimals, const char *unit, const char *undefined,
                       char *buf, size_t len)
{
    if (isfinite(v))
        snprintf(buf, len, "%.*f%s", decimals, v, unit);
    else
        snprintf(buf, len, "%s", undefined);
    return buf;
}

/* The metrics of the run's log l, its frames with their controller messages and its
 * events in tick order, and the clock's and rings' figures. */
static void measure(struct metrics *m, const struct run *r, const struct runlog *l,
                    uint64_t overruns, uint64_t lost)
{
    metrics_init(m, &r->s);
    const hil_state_t *s = runlog_state(l);
    const hil_ctrl_t *c = runlog_ctrl(l);
    const hil_event_t *ev = runlog_events(l);
    size_t j = 0, ie = 0;
    for (size_t i = 0; i < l->n[HIL_MSG_STATE]; i++) {
        while (ie < l->n[HIL_MSG_EVENT] && ev[ie].tick <= s[i].tick)
            metrics_event(m, &ev[ie++]);
        while (j < l->n[HIL_MSG_CTRL] && c[j].tick < s[i].tick)
            j++;
        bool paired = j < l->n[HIL_MSG_CTRL] && c[j].tick == s[i].tick;
        metrics_frame(m, &s[i], paired ? &c[j] : NULL);
    }
    while (ie < l->n[HIL_MSG_EVENT])
        metrics_event(m, &ev[ie++]);
    m->overruns = overruns;
    m->lost_samples = lost;
}

/* summary.json's keys of the run itself: its mode, rates, wall time and lookahead.
 * Returns nonzero when one could not be set. */
static int run_keys(json_t *jo, const struct run *r, const struct metrics *m, double secs)
{
    int bad =
        json_object_set_new(jo, "mode", json_string(r->lockstep ? "lockstep" : "realtime"));
    bad |= json_object_set_new(jo, "frame_hz", json_integer(r->s.bench.frame_hz));
    bad |= json_object_set_new(jo, "plant_hz", json_integer(r->s.bench.plant_hz));
    bad |= json_object_set_new(
        jo, "loop", json_string(r->s.ctrl.loop == SCEN_LOOP_FULL ? "full" : "semi"));
    bad |= json_object_set_new(jo, "wall_s", json_real(secs));
    bad |= json_object_set_new(
        jo, "x_realtime",
        json_real(secs > 0 ? m->ticks / (double)r->s.bench.frame_hz / secs : 0));
    bad |= json_object_set_new(jo, "lookahead_frames", json_integer(r->horizon));
    return bad;
}

/* summary.json's keys of a --chaos storm: its seed and what it did. Returns nonzero
 * when one could not be set. */
static int chaos_keys(json_t *jo, const struct chaos *ch)
{
    /* A seed as a string: JSON numbers lose integers beyond 2^53. */
    char seed[24];
    snprintf(seed, sizeof seed, "%llu", (unsigned long long)ch->seed);
    int bad = json_object_set_new(jo, "chaos.seed", json_string(seed));
    bad |= json_object_set_new(jo, "chaos.events", json_integer(ch->n));
    bad |= json_object_set_new(jo, "chaos.kills", json_integer(ch->kills));
    bad |= json_object_set_new(jo, "chaos.terms", json_integer(ch->terms));
    bad |= json_object_set_new(jo, "chaos.stops", json_integer(ch->stops));
    bad |= json_object_set_new(jo, "chaos.skipped", json_integer(ch->skipped));
    bad |= json_object_set_new(jo, "chaos.victims", json_integer(ch->victims));
    return bad;
}

/* summary.json's keys of a realtime run: latency percentiles, the frames (or cycles)
 * measured and late, the clock's latest release. Returns nonzero when one could not be
 * set. */
static int rt_keys(json_t *jo, const struct run *r)
{
    /* One frame or one servo cycle (a batch) is what the clock hands over and times:
     * the keys say which. */
    bool cyc = r->horizon > 1;
    double q[3] = {percentile_us(r, 0.5), percentile_us(r, 0.99), percentile_us(r, 0.999)};
    static const char *const qk[2][3] = {
        {"rt.frame_latency_p50_us", "rt.frame_latency_p99_us", "rt.frame_latency_p99_9_us"},
        {"rt.cycle_latency_p50_us", "rt.cycle_latency_p99_us", "rt.cycle_latency_p99_9_us"}};
    int bad = 0;
    for (int i = 0; i < 3; i++)
        bad |= json_object_set_new(jo, qk[cyc][i],
                                   isfinite(q[i]) ? json_real(q[i]) : json_null());
    bad |= json_object_set_new(jo, cyc ? "rt.cycles_measured" : "rt.frames_measured",
                               json_integer((json_int_t)r->lat_n));
    bad |= json_object_set_new(jo,
                               cyc ? "rt.cycles_unfinished_at_next_cycle"
                                   : "rt.frames_unfinished_at_next_tick",
                               json_integer((json_int_t)r->lat_missed));
    bad |= json_object_set_new(jo, "rt.release_late_max_us",
                               json_real(r->sup.release_late_max_ns / 1e3));
    return bad;
}

/* summary.json: the metrics, the contour figures (xy, NULL without), the run's own keys
 * and LinuxCNC's report (*lrc its result; 0 without). Returns whether it was written;
 * why not is said. */
static bool write_summary(struct run *r, const struct metrics *m, const struct runlog *l,
                          const struct xy *xy, double secs, int *lrc, struct hb_err *e)
{
    json_t *jo = metrics_json(m);
    int bad = !jo;
    if (jo && xy)
        bad |= xy_json(xy, jo) < 0;
    if (jo)
        bad |= run_keys(jo, r, m, secs);
    if (jo && r->chaos_n >= 0)
        bad |= chaos_keys(jo, &r->chaos);
    if (jo && !r->lockstep)
        bad |= rt_keys(jo, r);
    *lrc = 0;
    if (jo && !bad && r->lcnc)
        *lrc = lcnc_report(&r->lc, jo, m->killed,
                           l->end_event_tick >= 0 ? "controller"
                           : l->complete          ? "duration"
                                                  : "stopped");
    FILE *f = bad ? NULL : outdir_fopen(r->out, "summary.json", e);
    if (f) {
        bad = metrics_dump_json(jo, f) < 0;
        bad |= outdir_fclose(f, r->out, "summary.json", e) < 0;
    } else
        bad = true;
    json_decref(jo);
    if (bad) {
        if (e->msg[0])
            fprintf(stderr, "hil: %s\n", e->msg);
        else
            fprintf(stderr, "hil: %s/summary.json: cannot make it\n", r->out);
    }
    return !bad;
}

/* The plots: png[i] says whether plot_run_pngs[i] was written, *polar the ballbar's of
 * a circle (xy, NULL without contour figures). Plots that could not be written fail the
 * run; plots that cannot be made (no gnuplot, too few states) are left out with the
 * message alone. Returns whether they failed. */
static bool make_plots(const struct run *r, const struct runlog *l, const struct xy *xy,
                       bool png[PLOT_RUN_NPNG], bool *polar, struct hb_err *e)
{
    int prc = plot_run(l, r->out, png, e);
    if (prc < 0)
        fprintf(stderr, "hil: plots: %s\n", e->msg);
    bool failed = prc < 0 && prc != -ENOENT && prc != -ENODATA;
    *polar = false;
    if (xy && xy->circle) {
        int xp = xy_plot(xy, r->out, e);
        if (xp < 0)
            fprintf(stderr, "hil: ballbar plot: %s\n", e->msg);
        failed |= xp < 0 && xp != -ENOENT;
        *polar = xp == 0;
    }
    return failed;
}

/* The short summary's figures of the motion: the run's length and speed, the following
 * error (LinuxCNC's beside the bench's), a step's response, a fault and a kill. */
static void print_motion(const struct run *r, const struct metrics *m, double secs)
{
    printf("%s: %lld ticks (%g s at %u Hz, %s) in %.2f s wall (%.1fx real time)\n", r->s.path,
           (long long)m->ticks, m->ticks / (double)r->s.bench.frame_hz, r->s.bench.frame_hz,
           r->lockstep ? "lockstep" : "realtime", secs,
           secs > 0 ? m->ticks / (double)r->s.bench.frame_hz / secs : 0);
    /* No frame in the window (a kill before the motion, LinuxCNC commanding no move):
     * the figures are undefined, summary.json has null, and this says why. */
    if (!m->fe_n)
        printf("  following error: no motion (no frame of the run was in the motion's window): "
               "no peak, RMS or table error\n");
    else
        printf("  following error: peak %.2f um, RMS %.2f um; table error peak %.2f um\n",
               metrics_fe_peak_um(m), metrics_fe_rms_um(m), m->table_err_peak * 1e6);
    if (r->lcnc && m->fe_n && m->nmoves)
        printf("  (LinuxCNC's f-error, over %d move%s from %.4f s; the bench's own, commanded "
               "minus true motor position: peak %.2f um, RMS %.2f um)\n",
               (int)m->moves_total, m->moves_total == 1 ? "" : "s",
               m->moves[0].start * m->frame_s, metrics_bench_fe_peak_um(m),
               metrics_bench_fe_rms_um(m));
    else if (r->lcnc)
        printf("  (LinuxCNC: no motion: %s)\n",
               m->moves_total ? "no frame of its moves was measured" : "it commanded no move");
    if (r->s.motion.profile == SCEN_PROFILE_STEP) {
        char rise[32], over[32], settle[32];
        if (!m->fe_n)
            printf("  step: no motion\n");
        else
            printf("  step: rise %s, overshoot %s, settling %s\n",
                   fig(metrics_rise_ms(m), 1, " ms", "not reached", rise, sizeof rise),
                   fig(metrics_overshoot_pct(m), 1, " %", "not reached", over, sizeof over),
                   fig(metrics_settle_ms(m), 1, " ms", "not settled", settle, sizeof settle));
    }
    if (m->fault_tick >= 0)
        printf("  fault at %.3f s; %s; travel after the fault %.2f mm\n",
               m->fault_tick * m->frame_s,
               m->killed ? "controller killed the loop" : "loop not killed",
               m->travel_after_fault * 1e3);
    if (m->killed) {
        char after[64] = "";
        if (m->fault_tick >= 0)
            snprintf(after, sizeof after, " (%.1f ms after the fault)",
                     (m->kill_tick - m->fault_tick) * m->frame_s * 1e3);
        printf("  killed at %.4f s%s at a following error of %.6g mm (limit %g mm)\n",
               m->kill_tick * m->frame_s, after, m->fe_at_kill * 1e3,
               r->s.ctrl.fe_limit_m * 1e3);
    }
}

/* The short summary's figures of the bench: a realtime run's overruns and latency, the
 * contour figures (xy, NULL without), restarts, a --chaos storm. */
static void print_bench(const struct run *r, const struct metrics *m, const struct xy *xy,
                        uint64_t overruns, uint64_t lost)
{
    if (!r->lockstep && r->lat_n)
        printf("  realtime: %llu overruns, %s latency p50 %.0f us p99 %.0f us p99.9 %.0f us, "
               "%llu samples lost by logd\n",
               (unsigned long long)overruns, r->horizon > 1 ? "servo cycle" : "frame",
               percentile_us(r, 0.5), percentile_us(r, 0.99),
               percentile_us(r, 0.999), (unsigned long long)lost);
    else if (!r->lockstep)
        printf("  realtime: %llu overruns, no %s latency measured, %llu samples lost by logd\n",
               (unsigned long long)overruns, r->horizon > 1 ? "servo cycle" : "frame",
               (unsigned long long)lost);
    if (xy)
        xy_print(xy, stdout);
    if (m->restarts)
        printf("  %llu daemon restarts\n", (unsigned long long)m->restarts);
    if (r->chaos_n >= 0)
        printf("  chaos (seed %llu): %d SIGKILL, %d SIGTERM (%d processes ended by them), %d "
               "SIGSTOP/SIGCONT carried out, %d skipped (the daemon was being restarted, or the "
               "run was in its last cycle)\n",
               (unsigned long long)r->chaos.seed, r->chaos.kills, r->chaos.terms,
               r->chaos.victims, r->chaos.stops, r->chaos.skipped);
}

/* The short summary's last line: what is in the run directory, and whole (a file that
 * failed to be written was removed; summary: summary.json was written). */
static void print_files(const struct run *r, const struct runlog *l, const struct metrics *m,
                        bool summary, const bool png[PLOT_RUN_NPNG], bool polar)
{
    char files[300];
    int n = snprintf(files, sizeof files, "run.lcm");
    if (!l->complete)
        n += snprintf(files + n, sizeof files - (size_t)n, " (its first %lld of %lld ticks)",
                      (long long)m->ticks, (long long)r->end);
    if (summary)
        n += snprintf(files + n, sizeof files - (size_t)n, ", summary.json");
    for (int i = 0; i < PLOT_RUN_NPNG; i++)
        if (png[i])
            n += snprintf(files + n, sizeof files - (size_t)n, ", %s", plot_run_pngs[i]);
    if (polar)
        n += snprintf(files + n, sizeof files - (size_t)n, ", ballbar.png");
    printf("  run directory: %s (%s)\n", r->out, files);
}

/* Step 6: summary.json, the plots and the short summary of run.lcm. partial: the run
 * was stopped early, so its log ends before end_tick; what was logged is still
 * summarized. A finished run's log must be complete. Returns 0, -1 when summary.json or
 * a plot could not be written (said), or LinuxCNC's report's failure (lcnc_report). */
static int summarize(struct run *r, uint64_t overruns, uint64_t lost, double secs, bool partial)
{
    char path[1200];
    snprintf(path, sizeof path, "%.1000s/run.lcm", r->out);
    struct runlog l;
    struct hb_err e = {0};
    if (runlog_load_flags(&l, path, RUNLOG_OWN | (partial ? RUNLOG_PARTIAL : 0), &e) < 0) {
        fprintf(stderr, "hil: %s\n", e.msg);
        return -1;
    }
    struct metrics m;
    measure(&m, r, &l, overruns, lost);
    /* Two axes: the contour and the ISO 230-4 figures (metrics/xy.h). */
    struct xy xy;
    int xrc = xy_eval(&xy, &r->s, &l, &e);
    if (xrc < 0)
        fprintf(stderr, "hil: contour figures: %s\n", e.msg);
    const struct xy *xyp = xrc == 0 ? &xy : NULL;
    int lrc;
    bool summary = write_summary(r, &m, &l, xyp, secs, &lrc, &e);
    bool png[PLOT_RUN_NPNG], polar;
    bool plots_failed = make_plots(r, &l, xyp, png, &polar, &e);
    print_motion(r, &m, secs);
    print_bench(r, &m, xyp, overruns, lost);
    print_files(r, &l, &m, summary, png, polar);
    if (xrc == 0)
        xy_free(&xy);
    runlog_free(&l);
    return !summary || plots_failed ? -1 : lrc;
}

/* The command line, into r and a. Returns 0, 1 after printing a usage error, or 2
 * for --help (printed). */
struct args {
    const char *out, *mode, *replay, *scen;
    char *sets[64];
    int nsets;
    char modeset[64];
};

static int parse_args(struct run *r, int argc, char **argv, struct args *a)
{
    static const struct option opts[] = {{"out", required_argument, 0, 'o'},
                                         {"mode", required_argument, 0, 'm'},
                                         {"set", required_argument, 0, 'S'},
                                         {"instance", required_argument, 0, 'i'},
                                         {"kill", required_argument, 0, 'k'},
                                         {"chaos", required_argument, 0, 'C'},
                                         {"chaos-seed", required_argument, 0, 'D'},
                                         {"quiet", no_argument, 0, 'q'},
                                         {"scope", optional_argument, 0, 'W'},
                                         {"replay-faults", required_argument, 0, 'R'},
                                         {"keys", no_argument, 0, 'K'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    int c;
    argc = runscope_fix_argv(argc, argv);
    optind = 1;
    while ((c = getopt_long(argc, argv, "o:m:S:i:k:qh", opts, NULL)) != -1) {
        switch (c) {
        case 'o':
            a->out = optarg;
            break;
        case 'm':
            a->mode = optarg;
            break;
        case 'S':
            if (a->nsets == 62) {
                fprintf(stderr, "hil run: too many --set\n");
                return 1;
            }
            a->sets[a->nsets++] = optarg;
            break;
        case 'i':
            r->instance = optarg;
            break;
        case 'C':
        case 'D': {
            char *end;
            errno = 0;
            unsigned long long v = strtoull(optarg, &end, 10);
            if (!optarg[0] || *end || errno || optarg[0] == '-' || (c == 'C' && v > 100000)) {
                fprintf(stderr, "hil run: --%s %s: expected %s\n", c == 'C' ? "chaos" : "chaos-seed",
                        optarg, c == 'C' ? "a number of events, 0..100000" : "a whole number");
                return 1;
            }
            if (c == 'C')
                r->chaos_n = (int)v;
            else {
                r->chaos_seed = v;
                r->chaos_seeded = true;
            }
            break;
        }
        case 'k':
            if (parse_kill(r, optarg) < 0) {
                fprintf(stderr, "hil run: --kill %s: expected NAME@SECONDS, e.g. plantd@1.5\n",
                        optarg);
                return 1;
            }
            break;
        case 'q':
            r->quiet = r->sup.quiet = true;
            break;
        case 'W':
            r->scope_addr = optarg ? optarg : "127.0.0.1:8080";
            break;
        case 'R':
            a->replay = optarg;
            break;
        case 'K':
            scenario_keys_write(stdout);
            return 2;
        case 'h':
            usage(stdout);
            return 2;
        default:
            usage(stderr);
            return 1;
        }
    }
    if (optind != argc - 1) {
        fprintf(stderr, "hil run: expected one SCENARIO.ini\n");
        usage(stderr);
        return 1;
    }
    if (a->mode) {
        if (strcmp(a->mode, "lockstep") && strcmp(a->mode, "realtime")) {
            fprintf(stderr, "hil run: --mode %s: expected lockstep or realtime\n", a->mode);
            return 1;
        }
        snprintf(a->modeset, sizeof a->modeset, "bench.mode=%s", a->mode);
        a->sets[a->nsets++] = a->modeset;
    }
    a->scen = argv[optind];
    return 0;
}

/* --kill names a daemon and a time within the run: into ticks. */
static int check_kills(struct run *r)
{
    for (int i = 0; i < r->sup.nkill; i++) {
        bool known = false;
        char names[300] = "";
        for (int j = 0; j < r->topo.ndaemons; j++) {
            known |= !strcmp(r->sup.kill[i].name, r->topo.daemons[j]);
            snprintf(names + strlen(names), sizeof names - strlen(names), "%s%s", j ? " " : "",
                     r->topo.daemons[j]);
        }
        if (!known) {
            fprintf(stderr, "hil run: --kill %s: no such daemon (%s)\n", r->sup.kill[i].name,
                    names);
            return -1;
        }
        r->sup.kill[i].tick = (int64_t)llround(r->sup.kill[i].tick * 1e-6 * r->s.bench.frame_hz);
        if (r->sup.kill[i].tick >= r->end) {
            fprintf(stderr,
                    "hil run: --kill %s@%g: after the run's last tick (%lld ticks, %g s): it "
                    "would never happen\n",
                    r->sup.kill[i].name, r->sup.kill[i].tick / (double)r->s.bench.frame_hz,
                    (long long)r->end, r->s.bench.duration_s);
            return -1;
        }
    }
    return 0;
}

/* The daemons live beside this executable. */
static int find_programs(struct run *r)
{
    char self[1024];
    ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
    if (n < 0) {
        fprintf(stderr, "hil run: cannot find my own executable: %s\n", strerror(errno));
        return -1;
    }
    self[n] = 0;
    snprintf(r->bindir, sizeof r->bindir, "%s", dirname(self));
    for (int i = 0; i < topo_ndaemons; i++) {
        char exe[1200];
        snprintf(exe, sizeof exe, "%.1000s/%s", r->bindir, topo_daemons[i]);
        if (access(exe, X_OK) < 0) {
            fprintf(stderr, "hil run: %s not found (run make first)\n", exe);
            return -1;
        }
    }
    if (strcmp(r->s.bench.plant_daemon, "plantd")) {
        char exe[1200];
        snprintf(exe, sizeof exe, "%.1000s/%.31s", r->bindir, r->s.bench.plant_daemon);
        if (access(exe, X_OK) < 0) {
            fprintf(stderr,
                    "hil run: [bench] plant_daemon = %s: there is no program %s (a replacement "
                    "plant is built beside hil, as make builds examples/rigidd)\n",
                    r->s.bench.plant_daemon, exe);
            return -1;
        }
    }
    return 0;
}

/* What the clock and the rings say of the run, before the segments go. */
static void collect(struct run *r, uint64_t *overruns_out, uint64_t *lost_out)
{
    uint64_t overruns = 0, lost = 0;
    struct shm_clock_part_status st[SHM_CLOCK_MAX_PARTS];
    int np = shm_clock_status(&r->in.clock, st, SHM_CLOCK_MAX_PARTS, INT64_MAX);
    for (int i = 0; i < np; i++)
        overruns += st[i].overruns;
    /* Frame (or cycle) latency: every frame (batch) iod finished, from its due time
     * (shm_clock_done). Late: after the next one was due (a whole cycle's frames; the
     * two short batches at the start are counted alike). */
    if (!r->lockstep && r->iod_part >= 0) {
        r->lat_n = shm_clock_latency_hist(&r->in.clock, r->iod_part, r->lat_hist);
        int64_t period_us = r->horizon * shm_clock_period_ns(&r->in.clock) / 1000;
        r->lat_missed = 0;
        for (int b = (int)period_us; b < SHM_CLOCK_LAT_BINS; b++)
            r->lat_missed += r->lat_hist[b];
    }
    for (int i = 0; i < r->in.nrings; i++)
        lost += shm_ring_consumer_lost(&r->in.rings[i], "logd");
    *overruns_out = overruns;
    *lost_out = lost;
}

/* Step 1's scenario, its --set overrides applied, and the run's figures of it; with
 * --replay-faults the recorded faults, read into rf before the run directory is
 * cleared (it may be this run's own old log). Returns 0, or -1 after saying why. */
static int load_scenario(struct run *r, const struct args *a, struct replayfaults *rf,
                         struct hb_err *e)
{
    if (scenario_load(&r->s, a->scen, a->sets, a->nsets, e) < 0) {
        fprintf(stderr, "hil run: %s\n", e->msg);
        return -1;
    }
    r->lockstep = r->s.bench.mode == SCEN_LOCKSTEP;
    r->end = scenario_ticks(&r->s);
    r->horizon = scenario_horizon(&r->s, &r->horizon_why);
    topo_of_scenario(&r->topo, &r->s);
    if (!a->replay)
        return 0;
    if (replayfaults_load(rf, a->replay, e) < 0) {
        fprintf(stderr, "hil run: --replay-faults: %s\n", e->msg);
        return -1;
    }
    if (rf->have_bench && (uint32_t)rf->bench.frame_hz != r->s.bench.frame_hz) {
        fprintf(stderr, "hil run: --replay-faults %s was recorded at frame_hz %d, the "
                        "scenario has %u: its ticks would mean other times\n",
                a->replay, rf->bench.frame_hz, r->s.bench.frame_hz);
        replayfaults_free(rf);
        return -1;
    }
    return 0;
}

/* --chaos: the storm's plan within the run's ticks, its seed from the clock unless
 * --chaos-seed gives it. Returns 0, or -1 after saying why. */
static int plan_chaos(struct run *r)
{
    if (r->chaos_seeded && r->chaos_n < 0) {
        fprintf(stderr, "hil run: --chaos-seed needs --chaos N\n");
        return -1;
    }
    if (r->chaos_n < 0)
        return 0;
    if (!r->chaos_seeded)
        r->chaos_seed = (uint64_t)hb_now_ns() ^ ((uint64_t)getpid() << 40);
    /* Against the daemons add_daemons gives the supervisor, in the topology's order. */
    int targets = r->topo.ndaemons - (r->lcnc ? 1 : 0);
    if (chaos_plan(&r->chaos, r->chaos_seed, r->chaos_n, r->end, targets) < 0) {
        fprintf(stderr, "hil run: --chaos %d: a run of %lld ticks is too short for it\n",
                r->chaos_n, (long long)r->end);
        return -1;
    }
    return 0;
}

/* The run directory's name: --out, or runs/<the scenario's file name without its
 * extension>. Returns 0, or -1 after saying why. */
static int name_rundir(struct run *r, const struct args *a)
{
    if (a->out) {
        if (strlen(a->out) > OUTDIR_MAX) {
            fprintf(stderr,
                    "hil run: --out is %zu characters long; at most %d (the files inside get "
                    "longer names)\n",
                    strlen(a->out), OUTDIR_MAX);
            return -1;
        }
        snprintf(r->out, sizeof r->out, "%s", a->out);
        return 0;
    }
    char tmp[1024];
    snprintf(tmp, sizeof tmp, "%s", a->scen);
    char *b = basename(tmp), *dot = strrchr(b, '.');
    if (dot)
        *dot = 0;
    snprintf(r->out, sizeof r->out, "runs/%s", b);
    return 0;
}

/* [controller] kind = linuxcnc: LinuxCNC and this build's HAL component are there,
 * and as root the user the bench is to run as is found (hil/linuxcnc.h). Returns 0, or
 * -1 after saying why. */
static int check_lcnc(struct run *r)
{
    r->lcnc = r->s.ctrl.kind == SCEN_CTRL_LINUXCNC;
    if (!r->lcnc)
        return 0;
    r->lc = (struct lcnc){.s = &r->s, .instance = r->instance, .outdir = r->out,
                          .bindir = r->bindir, .quiet = r->quiet};
    return lcnc_check(&r->lc) < 0 || lcnc_user(&r->lc) < 0 ? -1 : 0;
}

/* Step 2's claim of the run directory: this run's alone (locked, before anything in it
 * is touched), a run directory or a new one, none of its files an input; what an
 * earlier run left there goes. Returns 0, or -1 after saying why. */
static int claim_rundir(struct run *r, struct outdir *od, const struct args *a,
                        struct hb_err *e)
{
    static const char *const outputs[] = {"run.lcm",
                                          "summary.json",
                                          "scenario.ini",
                                          "params.ini",
                                          "params.y.ini",
                                          "params.z.ini",
                                          "plot.dat",
                                          "position.png",
                                          "following_error.png",
                                          "command.png",
                                          "logd.log",
                                          "plantd.log",
                                          "plantd.y.log",
                                          "plantd.z.log",
                                          "ballbar.png",
                                          "ballbar.dat",
                                          "faultd.log",
                                          "iod.log",
                                          "ctrld.log",
                                          "linuxcnc.log",
                                          "scope.log",
                                          "manual_faults.txt",
                                          NULL};
    const char *inputs[] = {a->scen, r->s.params_path, a->replay, NULL};
    int claimed = r->lcnc ? outdir_claim_for(od, r->out, "run", inputs, outputs, r->lc.uid,
                                             r->lc.gid, e)
                          : outdir_claim(od, r->out, "run", inputs, outputs, e);
    if (claimed < 0) {
        fprintf(stderr, "hil run: %s\n", e->msg);
        return -1;
    }
    return 0;
}

/* With LinuxCNC as the controller: from here on the bench's user (as root: LinuxCNC's;
 * hil/linuxcnc.h), the run's copies of its configuration and program made, LinuxCNC's
 * lock held. The resolved scenario names the copies. Returns 0, or -1 after saying
 * why. */
static int become_lcnc_user(struct run *r)
{
    if (!r->lcnc)
        return 0;
    char gcode[64], ini[256];
    if (lcnc_become(&r->lc) < 0 ||
        lcnc_prepare(&r->lc, gcode, sizeof gcode, ini, sizeof ini) < 0 || lcnc_lock(&r->lc) < 0)
        return -1;
    snprintf(r->s.motion.gcode, sizeof r->s.motion.gcode, "%s", gcode);
    snprintf(r->s.lcnc.ini, sizeof r->s.lcnc.ini, "%s", ini);
    return 0;
}

/* --replay-faults: the recorded manual faults as faultd's script in the run directory
 * (r->manual); rf is freed. Returns 0, or -1 after saying why. */
static int write_replay(struct run *r, struct replayfaults *rf, const char *replay,
                        struct hb_err *e)
{
    snprintf(r->manual, sizeof r->manual, "%.1000s/manual_faults.txt", r->out);
    int rc = replayfaults_write(rf, r->manual, e);
    sup_say(&r->sup, "replaying %d manual fault commands of %s", rf->n, replay);
    replayfaults_free(rf);
    if (rc < 0) {
        fprintf(stderr, "hil run: %s\n", e->msg);
        return -1;
    }
    return 0;
}

/* A run given up before its daemons start: LinuxCNC's preparations undone when
 * undo_lcnc, the run directory released. Returns 1, the command's exit status. */
static int abandon(struct run *r, struct outdir *od, bool undo_lcnc)
{
    if (undo_lcnc && r->lcnc)
        lcnc_finish(&r->lc, true);
    outdir_release(od);
    scenario_free(&r->s);
    return 1;
}

/* Step 3: the instance's shared memory, the clock's participants every daemon of the
 * topology but logd, with the controller (ctrld or LinuxCNC) last. Returns 0, or -1
 * after saying why. */
static int create_instance(struct run *r, struct hb_err *e)
{
    const char *ctl = r->lcnc ? "linuxcnc" : "ctrld";
    const char *parts[TOPO_MAX_AXES + 5];
    int np = 0;
    for (int i = 0; i < r->topo.ndaemons; i++)
        if (strcmp(r->topo.daemons[i], "logd") && strcmp(r->topo.daemons[i], "ctrld"))
            parts[np++] = r->topo.daemons[i];
    parts[np++] = ctl;
    parts[np] = NULL;
    struct inst_spec sp = {.instance = r->instance,
                           .mode = r->lockstep ? SHM_CLOCK_LOCKSTEP : SHM_CLOCK_REALTIME,
                           .frame_hz = r->s.bench.frame_hz,
                           .plant_hz = r->s.bench.plant_hz,
                           .end_tick = r->end,
                           .horizon = r->horizon,
                           .participants = parts,
                           .controller = ctl,
                           .with_logd = true,
                           .topo = &r->topo,
                           .notice = notice,
                           .notice_arg = r};
    if (inst_create(&sp, &r->in, e) < 0) {
        fprintf(stderr, "hil run: %s\n", e->msg);
        return -1;
    }
    shm_ring_producer_claim(inst_ring(&r->in, "ev.hil"), e);
    r->iod_part = shm_clock_part_index(&r->in.clock, "iod");
    return 0;
}

/* Step 4's supervisor: the daemons in the topology's order, logd first (it reads what
 * the others write), LinuxCNC in ctrld's place with its hooks, and the chaos storm. */
static void add_daemons(struct run *r)
{
    struct sup *sv = &r->sup;
    sv->instance = r->instance;
    sv->bindir = r->bindir;
    sv->outdir = r->out;
    sv->manual = r->manual;
    sv->quiet = r->quiet;
    sv->in = &r->in;
    sv->end = r->end;
    sv->stop = &run_stop;
    for (int i = 0; i < r->topo.ndaemons; i++) {
        const char *name = r->topo.daemons[i];
        if (r->lcnc && !strcmp(name, "ctrld"))
            continue; /* LinuxCNC takes its place */
        bool plant = !strncmp(name, "plantd", 6);
        sup_add(sv, name, plant ? r->s.bench.plant_daemon : name, strcmp(name, "logd") != 0);
        /* plantd.y: the plant stage of axis y */
        if (plant && name[6] == '.')
            sv->p[sv->np - 1].axis = name + 7;
    }
    if (r->chaos_n >= 0) {
        sv->chaos = &r->chaos;
        /* Always shown: the seed is what replays a storm that broke something. */
        fprintf(stderr, "hil: chaos: %d events, seed %llu (--chaos %d --chaos-seed %llu "
                        "replays them)\n",
                r->chaos_n, (unsigned long long)r->chaos_seed, r->chaos_n,
                (unsigned long long)r->chaos_seed);
    }
    if (r->lcnc) {
        sv->poll = lcnc_poll;
        sv->reaped = lcnc_reaped;
        sv->hook_arg = &r->lc;
        /* LinuxCNC takes a few seconds to come up before its HAL component joins. */
        sv->join_timeout_s = 60;
    }
}

/* Steps 4 and 5: Ctrl-C caught, the scope, LinuxCNC and the daemons started, the clock
 * started (*t_start: then), the run supervised to its end. Returns 0, or 1 when it
 * failed or was stopped (said, or in r->sup.failure). */
static int run_bench(struct run *r, const char *scen, int64_t *t_start, struct hb_err *e)
{
    struct sigaction sa = {0};
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    *t_start = hb_now_ns();
    if (r->scope_addr) {
        char slog[1200], runs[1024], hil[1200];
        snprintf(slog, sizeof slog, "%.1000s/scope.log", r->out);
        snprintf(runs, sizeof runs, "%.1000s", r->out);
        snprintf(hil, sizeof hil, "%.1000s/hil", r->bindir);
        if (runscope_start(&r->scope, hil, r->scope_addr, r->instance, dirname(runs), slog,
                           e) < 0) {
            fprintf(stderr, "hil run: %s\n", e->msg);
            return 1;
        }
        /* Always shown, also with --quiet: it may carry the token. */
        fprintf(stderr, "hil: scope: %s\n", r->scope.url);
    }
    struct sup *sv = &r->sup;
    if (r->lcnc && lcnc_start(&r->lc, &r->in) < 0)
        return 1;
    if (sup_start(sv) < 0)
        return 1;
    sup_say(sv, "bench '%s' running %s: %lld ticks at %u Hz, %s mode, %s", r->instance, scen,
        (long long)r->end, r->s.bench.frame_hz, r->lockstep ? "lockstep" : "realtime",
        r->horizon_why);
    *t_start = hb_now_ns();
    sup_start_clock(sv, r->lockstep, r->s.bench.rt_prio);
    /* 5. Supervise (hil/supervise.h). */
    return sup_watch(sv) < 0 ? 1 : 0;
}

/* The end of a run whose daemons were started (failed: it failed or was stopped, secs
 * its wall time): the daemons and LinuxCNC stopped, what the clock and rings say read,
 * every segment of the instance removed; then step 6, the results (also of an
 * interrupted run: what was logged). Returns the command's exit status. */
static int wind_up(struct run *r, bool failed, double secs)
{
    int ret = failed;
    struct sup *sv = &r->sup;
    sup_finish(sv, failed);
    if (r->lcnc) {
        lcnc_finish(&r->lc, failed);
        lcnc_collect(&r->lc);
    }
    uint64_t overruns, lost;
    collect(r, &overruns, &lost);
    inst_close(&r->in);
    inst_destroy(r->instance);
    /* 6. Results. */
    char lcm[1200];
    snprintf(lcm, sizeof lcm, "%.1000s/run.lcm", r->out);
    struct stat sb;
    if (stat(lcm, &sb) == 0 && sb.st_size > 0) {
        if (summarize(r, overruns, lost, secs, failed) < 0)
            ret = 1;
    } else if (ret == 0) {
        fprintf(stderr, "hil run: no run.lcm was written\n");
        ret = 1;
    }
    /* The cause again, last: the summary and later errors (a full disk fails the plots
     * too) came after it. */
    if (ret && sv->failure[0])
        fprintf(stderr, "hil run: failed: %s\n", sv->failure);
    return ret;
}

int hil_cmd_run(int argc, char **argv)
{
    static struct run R;
    struct run *r = &R;
    memset(r, 0, sizeof *r);
    r->instance = "hil";
    r->iod_part = -1;
    r->chaos_n = -1;
    static struct args A;
    memset(&A, 0, sizeof A);
    int pa = parse_args(r, argc, argv, &A);
    if (pa)
        return pa == 2 ? 0 : 1;
    struct hb_err e = {0};
    /* 1. Everything is checked before anything starts. */
    static struct replayfaults rf;
    if (load_scenario(r, &A, &rf, &e) < 0 || check_kills(r) < 0 || plan_chaos(r) < 0 ||
        name_rundir(r, &A) < 0 || find_programs(r) < 0)
        return 1;
    if (check_lcnc(r) < 0) {
        scenario_free(&r->s);
        return 1;
    }
    /* 2. The run directory, and what goes into it before the run. */
    static struct outdir od;
    if (claim_rundir(r, &od, &A, &e) < 0) {
        scenario_free(&r->s);
        return 1;
    }
    if (become_lcnc_user(r) < 0 || write_outputs(r) < 0)
        return abandon(r, &od, true);
    if (A.replay && write_replay(r, &rf, A.replay, &e) < 0)
        return abandon(r, &od, false);
    /* 3. Shared memory. */
    if (create_instance(r, &e) < 0)
        return abandon(r, &od, true);
    /* 4. The daemons; 5. the run, supervised. */
    add_daemons(r);
    int64_t t_start;
    int failed = run_bench(r, A.scen, &t_start, &e);
    double secs = (hb_now_ns() - t_start) / 1e9;
    /* The bench stopped and removed; 6. the results. */
    int ret = wind_up(r, failed, secs);
    runscope_stop(&r->scope);
    outdir_release(&od);
    scenario_free(&r->s);
    chaos_free(&r->chaos);
    return ret;
}
