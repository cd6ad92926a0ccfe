/* perf_campaign: how fast hil campaign runs, each figure beside a baseline
 * measured in the same run on the same machine:
 *   fig10_inproc_s          the Fig. 10 map (42 cases) with --engine inproc --jobs 2
 *                           (target: under 10 s)
 *   fig10_loop_s            the same 42 cases' loop_run called one after another in
 *                           this process, divided by the 2 jobs: the work itself, without
 *                           processes, files or reports
 *   mc_inproc_s, mc_loop_s  the same for the 2000-case Monte Carlo (target: under 120 s;
 *                           the baseline from an even sample of 100 cases, scaled)
 *   bench_jobs1_s, bench_jobs2_s, bench_jobs2_speedup
 *                           perf/campaign-speed.ini (4 cases of table2-1, each a full
 *                           multi-process hil run) with --jobs 1 and --jobs 2 (each case
 *                           pinned to its CPU), alternating, twice each, the best of each
 *                           (target: a speedup of at least 1.7); every sample, with
 *                           the others' share, in bench_jobs*_samples_s_others
 *   bench_jobs2_nopin_s     --jobs 2 --no-pin, the same way: what the pinning gives
 *   bench_one_pinned_over_free  one case alone, its bench confined to one CPU
 *                           (taskset) over the same case free on all CPUs, best of 2
 *                           each: what a bench loses when pinned, the ceiling of the
 *                           --jobs 2 speedup being 2 over it
 *   bench_slurm_s           the same through --slurm on a one-node cluster
 *                           (tests/slurm/cluster.sh), 2 array tasks; null when Slurm
 *                           cannot start here
 *   *_identical_to_*        whether campaign.csv, timing columns apart, is the same
 *   *_cpu_s, *_others       for each run, its CPU time (every process it started) and
 *                           the share of the machine's CPUs other processes took while
 *                           it ran (/proc/stat less ours): the machine is shared, and
 *                           that load changes every wall time here
 *   mc_idle_estimate_s      the Monte Carlo's CPU time over the 2 CPUs: what it would
 *                           take with the machine to itself (an estimate)
 *   loadavg_start/end       /proc/loadavg
 * Writes argv[1]/campaign.json and prints it. */
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "campaign/campaign.h"
#include "metrics/metrics.h"
#include "loop/loop.h"
#include "scenario/scenario.h"
#include "harness/proc.h"

static char hil[300], base[256];
static char log_[65536];

static double loadavg(void)
{
    double l = NAN;
    FILE *f = fopen("/proc/loadavg", "r");
    if (f) {
        if (fscanf(f, "%lf", &l) != 1)
            l = NAN;
        fclose(f);
    }
    return l;
}

/* The whole machine's busy CPU seconds so far (/proc/stat: all but idle and iowait). */
static double busy_s(void)
{
    unsigned long long v[8] = {0};
    FILE *f = fopen("/proc/stat", "r");
    if (!f)
        return NAN;
    int n = fscanf(f, "cpu %llu %llu %llu %llu %llu %llu %llu %llu", &v[0], &v[1], &v[2], &v[3],
                   &v[4], &v[5], &v[6], &v[7]);
    fclose(f);
    if (n != 8)
        return NAN;
    return (double)(v[0] + v[1] + v[2] + v[5] + v[6] + v[7]) / sysconf(_SC_CLK_TCK);
}

/* CPU seconds of the children waited for so far (all descendants: each waits for its
 * own). */
static double children_cpu_s(void)
{
    struct rusage ru;
    getrusage(RUSAGE_CHILDREN, &ru);
    return ru.ru_utime.tv_sec + ru.ru_utime.tv_usec / 1e6 + ru.ru_stime.tv_sec +
           ru.ru_stime.tv_usec / 1e6;
}

/* One measured command: its wall time, its CPU time (with every process it started),
 * and the share of the machine's CPUs that other processes took meanwhile. */
struct run {
    double wall_s, cpu_s, others;
};

static struct run measure(char *const argv[])
{
    double b0 = busy_s(), c0 = children_cpu_s();
    int64_t t0 = hb_now_ns();
    int st = proc_run(argv, log_, sizeof log_, 1800);
    struct run r;
    r.wall_s = (hb_now_ns() - t0) / 1e9;
    r.cpu_s = children_cpu_s() - c0;
    r.others = (busy_s() - b0 - r.cpu_s) / (r.wall_s * sysconf(_SC_NPROCESSORS_ONLN));
    if (r.others < 0)
        r.others = 0;
    if (st != 0) {
        fprintf(stderr, "perf_campaign: %s %s failed (exit %d):\n%s\n", argv[0], argv[1], st,
                log_);
        r.wall_s = r.cpu_s = NAN;
    }
    return r;
}

/* `hil campaign FILE --out DIR --quiet ARGS...` */
static struct run campaign(const char *file, const char *dir, const char *a1, const char *a2,
                           const char *a3, const char *a4)
{
    char *argv[16] = {hil, "campaign", (char *)file, "--out", (char *)dir, "--quiet"};
    int n = 6;
    const char *a[4] = {a1, a2, a3, a4};
    for (int i = 0; i < 4 && a[i]; i++)
        argv[n++] = (char *)a[i];
    argv[n] = NULL;
    return measure(argv);
}

/* campaign.csv without the timing columns (the last two). */
static char *csv_metrics(const char *dir)
{
    char path[400];
    snprintf(path, sizeof path, "%s/campaign.csv", dir);
    FILE *f = fopen(path, "r");
    if (!f)
        return NULL;
    size_t cap = 1 << 16, n = 0;
    char *out = malloc(cap), line[8192];
    while (out && fgets(line, sizeof line, f)) {
        /* the error column is empty in these campaigns, so no quoted commas */
        char *p = strrchr(line, ',');
        if (p)
            *p = 0;
        p = strrchr(line, ',');
        if (p)
            *p = 0;
        size_t l = strlen(line);
        if (n + l + 2 > cap) {
            cap = 2 * (n + l + 2);
            char *o = realloc(out, cap);
            if (!o) {
                free(out);
                out = NULL;
                break;
            }
            out = o;
        }
        memcpy(out + n, line, l);
        n += l;
        out[n++] = '\n';
    }
    if (out)
        out[n] = 0;
    fclose(f);
    return out;
}

static json_t *same(const char *d1, const char *d2)
{
    char *a = csv_metrics(d1), *b = csv_metrics(d2);
    bool eq = a && b && !strcmp(a, b);
    free(a);
    free(b);
    return json_boolean(eq);
}

static int on_frame(void *arg, const struct loop_frame *f)
{
    metrics_frame(arg, f->state, f->ctrl);
    return 0;
}

static void on_event(void *arg, const hil_event_t *ev)
{
    metrics_event(arg, ev);
}

/* Seconds of loop_run (with the metrics, as a case computes them) over the cases of a
 * campaign, one after another in this process: all of them, or an even sample of at
 * most `sample` cases scaled to all. */
static double loop_seconds(const char *file, int sample)
{
    struct campaign c;
    struct hb_err e;
    if (campaign_load(&c, file, &e) < 0) {
        fprintf(stderr, "perf_campaign: %s\n", e.msg);
        return NAN;
    }
    double total = 0;
    int step = c.ncases > sample ? c.ncases / sample : 1, n = 0;
    for (int i = 0; i < c.ncases; i += step, n++) {
        static struct scenario s;
        static struct metrics m;
        if (scenario_load(&s, c.scenario, c.cases[i].set, c.cases[i].nset, &e) < 0) {
            fprintf(stderr, "perf_campaign: %s\n", e.msg);
            total = NAN;
            break;
        }
        metrics_init(&m, &s);
        struct loop_hooks h = {on_frame, on_event, &m};
        int64_t t0 = hb_now_ns();
        loop_run(&s, &h, &e);
        total += (hb_now_ns() - t0) / 1e9;
        scenario_free(&s);
    }
    total *= (double)c.ncases / n;
    campaign_free(&c);
    return total;
}

static json_t *num(double v)
{
    return isfinite(v) ? json_real(v) : json_null();
}

/* Adds "<key>_s", "<key>_cpu_s", "<key>_others" for a run. */
static void put(json_t *o, const char *key, struct run r)
{
    char k[96];
    snprintf(k, sizeof k, "%s_s", key);
    json_object_set_new(o, k, num(r.wall_s));
    snprintf(k, sizeof k, "%s_cpu_s", key);
    json_object_set_new(o, k, num(r.cpu_s));
    snprintf(k, sizeof k, "%s_others", key);
    json_object_set_new(o, k, num(r.others));
}

/* The faster of two runs. */
static struct run best(struct run a, struct run b)
{
    return !isfinite(a.wall_s) || (isfinite(b.wall_s) && b.wall_s < a.wall_s) ? b : a;
}

int main(int argc, char **argv)
{
    const char *dir = argc > 1 ? argv[1] : "build/bench";
    snprintf(base, sizeof base, "/tmp/hil-bench-campaign-%d", (int)getpid());
    proc_bin("hil", hil, sizeof hil);
    double load0 = loadavg();
    char d[8][400], rd[400];
    for (int i = 0; i < 8; i++)
        snprintf(d[i], sizeof d[i], "%s/%d", base, i);
    json_t *o = json_object();

    struct run fig10 = campaign("scenarios/campaigns/fig10-map.ini", d[0], "--engine", "inproc",
                                "--jobs", "2");
    double fig10_loop = loop_seconds("scenarios/campaigns/fig10-map.ini", 42) / 2;
    struct run mc = campaign("scenarios/campaigns/monte-carlo.ini", d[1], "--engine", "inproc",
                             "--jobs", "2");
    double mc_loop = loop_seconds("scenarios/campaigns/monte-carlo.ini", 100) / 2;
    json_object_set_new(o, "fig10_cases", json_integer(42));
    put(o, "fig10_inproc", fig10);
    json_object_set_new(o, "fig10_loop_s", num(fig10_loop));
    json_object_set_new(o, "fig10_over_loop", num(fig10.wall_s / fig10_loop));
    json_object_set_new(o, "fig10_target_s", json_real(10));
    json_object_set_new(o, "mc_cases", json_integer(2000));
    put(o, "mc_inproc", mc);
    json_object_set_new(o, "mc_loop_s", num(mc_loop));
    json_object_set_new(o, "mc_over_loop", num(mc.wall_s / mc_loop));
    /* What the Monte Carlo takes with both CPUs to itself: its CPU time over 2. */
    json_object_set_new(o, "mc_idle_estimate_s", num(mc.cpu_s / 2));
    json_object_set_new(o, "mc_target_s", json_real(120));

    /* The bench engine: alternating, so that a change in the shared machine's load
     * hits every configuration alike; each run in a fresh directory. */
    struct run j1 = {NAN, NAN, NAN}, j2 = j1, j2n = j1;
    json_t *s1 = json_array(), *s2 = json_array(), *s2n = json_array();
    for (int rep = 0; rep < 2; rep++) {
        snprintf(rd, sizeof rd, "%s/j1-%d", base, rep);
        struct run r =
            campaign("perf/campaign-speed.ini", rep ? rd : d[2], "--jobs", "1", NULL, NULL);
        json_array_append_new(s1, json_pack("[o,o]", num(r.wall_s), num(r.others)));
        j1 = best(j1, r);
        snprintf(rd, sizeof rd, "%s/j2-%d", base, rep);
        r = campaign("perf/campaign-speed.ini", rep ? rd : d[3], "--jobs", "2", NULL, NULL);
        json_array_append_new(s2, json_pack("[o,o]", num(r.wall_s), num(r.others)));
        j2 = best(j2, r);
        snprintf(rd, sizeof rd, "%s/j2n-%d", base, rep);
        r = campaign("perf/campaign-speed.ini", rd, "--jobs", "2", "--no-pin", NULL);
        json_array_append_new(s2n, json_pack("[o,o]", num(r.wall_s), num(r.others)));
        j2n = best(j2n, r);
    }
    /* One case alone, free and confined to one CPU (what --jobs 2 pins each bench to). */
    struct run free1 = {NAN, NAN, NAN}, pin1 = free1;
    for (int rep = 0; rep < 2; rep++) {
        snprintf(rd, sizeof rd, "%s/one-free-%d", base, rep);
        free1 =
            best(free1, campaign("perf/campaign-speed.ini", rd, "--cases", "1", NULL, NULL));
        snprintf(rd, sizeof rd, "%s/one-pinned-%d", base, rep);
        char *argv[] = {"/usr/bin/taskset",
                        "-c",
                        "0",
                        hil,
                        "campaign",
                        "perf/campaign-speed.ini",
                        "--out",
                        rd,
                        "--quiet",
                        "--cases",
                        "1",
                        NULL};
        pin1 = best(pin1, measure(argv));
    }
    json_object_set_new(o, "bench_cases", json_integer(4));
    put(o, "bench_jobs1", j1);
    put(o, "bench_jobs2", j2);
    json_object_set_new(o, "bench_jobs2_speedup", num(j1.wall_s / j2.wall_s));
    json_object_set_new(o, "bench_speedup_target", json_real(1.7));
    put(o, "bench_jobs2_nopin", j2n);
    json_object_set_new(o, "bench_jobs2_nopin_speedup", num(j1.wall_s / j2n.wall_s));
    json_object_set_new(o, "bench_jobs1_samples_s_others", s1);
    json_object_set_new(o, "bench_jobs2_samples_s_others", s2);
    json_object_set_new(o, "bench_jobs2_nopin_samples_s_others", s2n);
    put(o, "bench_one_free", free1);
    put(o, "bench_one_pinned", pin1);
    json_object_set_new(o, "bench_one_pinned_over_free", num(pin1.wall_s / free1.wall_s));
    json_object_set_new(o, "bench_jobs2_identical_to_jobs1", same(d[2], d[3]));

    /* Slurm, when a one-node cluster starts here. */
    struct run sl = {NAN, NAN, NAN};
    char cluster[400], conf[500] = "";
    snprintf(cluster, sizeof cluster, "%s/slurm-bench-%d", proc_build(), (int)getpid());
    char *start[] = {"/bin/sh", "tests/slurm/cluster.sh", "start", cluster, NULL};
    if (proc_run(start, log_, sizeof log_, 90) == 0 && strstr(log_, "SLURM_CONF=")) {
        snprintf(conf, sizeof conf, "%s", strstr(log_, "SLURM_CONF=") + strlen("SLURM_CONF="));
        conf[strcspn(conf, "\n")] = 0;
        setenv("SLURM_CONF", conf, 1);
        sl = campaign("perf/campaign-speed.ini", d[4], "--slurm", "--tasks", "2", NULL);
        char *stop[] = {"/bin/sh", "tests/slurm/cluster.sh", "stop", cluster, NULL};
        proc_run(stop, log_, sizeof log_, 60);
    } else
        fprintf(stderr, "perf_campaign: no Slurm here:\n%s\n", log_);
    /* The Slurm tasks' CPU time is slurmstepd's children, not ours: only the wall. */
    json_object_set_new(o, "bench_slurm_s", num(sl.wall_s));
    json_object_set_new(o, "bench_slurm_over_jobs2", num(sl.wall_s / j2.wall_s));
    json_object_set_new(o, "bench_slurm_identical_to_jobs2",
                        isfinite(sl.wall_s) ? same(d[3], d[4]) : json_null());
    json_object_set_new(o, "loadavg_start", num(load0));
    json_object_set_new(o, "loadavg_end", num(loadavg()));
    json_object_set_new(o, "cpus", json_integer(sysconf(_SC_NPROCESSORS_ONLN)));
    char path[400];
    snprintf(path, sizeof path, "%s/campaign.json", dir);
    json_dump_file(o, path, JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(5));
    char *text = json_dumps(o, JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(5));
    printf("%s\n", text);
    free(text);
    json_decref(o);
    printf("perf_campaign: Fig. 10 map %.1f s (target 10), Monte Carlo %.1f s (target 120; "
           "%.0f s of CPU), bench engine --jobs 2 %.2fx faster than --jobs 1 (target 1.7); "
           "other processes took %.0f-%.0f %% of the %ld CPUs meanwhile\n",
           fig10.wall_s, mc.wall_s, mc.cpu_s, j1.wall_s / j2.wall_s,
           100 * fmin(j1.others, j2.others), 100 * fmax(j1.others, j2.others),
           sysconf(_SC_NPROCESSORS_ONLN));
    char cmd[1000];
    snprintf(cmd, sizeof cmd, "rm -rf %s %s", base, cluster);
    if (system(cmd) != 0)
        fprintf(stderr, "perf_campaign: could not remove %s\n", base);
    return isfinite(fig10.wall_s) && isfinite(mc.wall_s) && isfinite(j1.wall_s) &&
                   isfinite(j2.wall_s)
               ? 0
               : 1;
}
