/* perf_loop: the whole bench's speed, with baselines measured in
 * the same run on the same machine:
 *   lockstep_x_realtime   simulated seconds per wall second of the multi-process bench
 *                         (hil run scenarios/default.ini, lockstep, 10 kHz / 80 kHz),
 *                         handing over a servo cycle at a time ([bench] lookahead = on)
 *   lockstep_perframe_x_realtime  the same, one frame at a time (lookahead = off)
 *   lockstep_spin5_x_realtime  a servo cycle at a time with [bench] spin_us = 5 instead
 *                         of auto (200 us in lockstep): what polling longer before a
 *                         futex sleep gives (spin_auto_over_spin5)
 *   inproc_x_realtime     the same plant and controller code called in one process with
 *                         no rings (loop/loop.h): the cost of the process architecture
 *   inproc_plant_x_realtime  in the same run, the plant alone: plant_frame over the drive
 *                         commands the loop made, the physics without the stages around
 *                         it; inproc_over_plant the ratio, inproc_stages_ns_per_frame
 *                         what the stages add to a frame (the loop's time less the
 *                         plant's). Each best of INPROC_REPS, the two alternating so
 *                         that the others' load on a shared machine falls on both alike.
 *                         perf_loop DIR --inproc measures only these (DIR/inproc.json)
 *   inproc_1axis_x_realtime, inproc_2axis_x_realtime  the loop on default.ini and on a
 *                         two-axis circle (scenarios/contour/circle.ini, R 10 mm at 3000
 *                         mm/min, a plant stage per axis), alternating, best of
 *                         INPROC_REPS each; inproc_2axis_over_1axis
 *   lockstep_2axis_x_realtime  the bench on that circle (a plantd per axis) in the same
 *                         rounds as lockstep_x_realtime; lockstep_2axis_over_1axis
 *   lockstep_hops_per_servo_cycle  process hand-overs per servo cycle: 6 per batch on
 *                         the shmwire chain (ctrld, iod, faultd, plantd, faultd, iod,
 *                         back to ctrld) times the batches in a servo cycle;
 *                         lockstep_2axis_hops_per_servo_cycle the same for two axes
 *                         (the chain's length: the axes' plantds work at once)
 *   hop_us                lockstep wall time per hand-over (us_per_cycle / hops)
 *   futex_ring6_hop_us    six processes passing a token round a ring of futexes, per
 *                         hand-over: the machine's floor for the chain's hops
 *   spin_hop_us           one hand-over on a machine with a core per daemon: the ring
 *                         hop between two processes on the two CPUs with the spin wait
 *                         (ring_p50_ns of perf_ring, which make bench runs first), or
 *                         when ring.json is not there two threads handing a cache line
 *                         back and forth
 *   spin_core_per_daemon_x_realtime_est  what lockstep with [bench] wait = spin would
 *                         reach with a core per daemon, from the hop count:
 *                         servo cycle / (hops * spin_hop_us + in-process time a cycle)
 *   rt_cycle_overrun_rate realtime mode, 10 kHz frames, a servo cycle at a time:
 *                         servo cycles finished after the next was due, per
 *                         participant cycle
 *   rt_cycle_p50/p99/p99_9_us  realtime servo-cycle latency: from a cycle's due time to
 *                         iod finishing it (the encoder output the next cycle reads)
 *   rt_overrun_rate, rt_p50/p99/p99_9_us  the same one frame at a time (lookahead off)
 *   timer_* / timer_cycle_* a bare timer loop waking at each 100 us (one frame) or each
 *                         servo cycle the way the bench's clock does (SCHED_FIFO when
 *                         permitted, sleep, then spin the last 30 us), doing nothing else:
 *                         the machine's own floor
 *   sleep_p50/p99/p99_9_us the same with a plain clock_nanosleep, normal priority
 *   linuxcnc_lockstep_x_realtime  LinuxCNC as the controller (scenarios/linuxcnc/
 *                         table2-2.ini, lockstep): bench seconds per wall second, from
 *                         the clock's start to the run's end on LinuxCNC's word
 *   ctrld_table2_x_realtime  ctrld on the same motion (scenarios/paper/table2-2.ini)
 *                         in the same run: the baseline; linuxcnc_over_ctrld the ratio.
 *                         LinuxCNC's servo thread sleeps until its last start plus one
 *                         period (SERVO_PERIOD, the bench's servo cycle), so it never
 *                         runs faster than real time: that bounds the figure, not the
 *                         bench. No LinuxCNC (or its HAL component not installed): the
 *                         LinuxCNC figures are null and the run says why
 * Writes argv[1]/bench.json and prints it with the ratios. */
#include <linux/futex.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include "perf/jsonout.h"
#include "perf/stats.h"
#include "common/timeutil.h"
#include "loop/loop.h"
#include "plant/plant.h"
#include "scenario/scenario.h"
#include "harness/json.h"
#include "harness/proc.h"

/* Six processes pass a token round a ring, each sleeping on its own futex word until
 * the one before wakes it: the hand-over the chain's daemons make, with no work. */
static double futex_ring_hop_us(int np, int rounds)
{
    _Atomic uint32_t *w = mmap(NULL, 4096, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS,
                               -1, 0);
    if (w == MAP_FAILED)
        return NAN;
    int64_t t0 = hb_now_ns();
    pid_t pid[8];
    for (int i = 0; i < np; i++) {
        if ((pid[i] = fork()) == 0) {
            _Atomic uint32_t *me = &w[i * 16], *next = &w[((i + 1) % np) * 16];
            for (int r = 0; r < rounds; r++) {
                if (i > 0 || r > 0)
                    while (!atomic_load(me))
                        syscall(SYS_futex, me, FUTEX_WAIT, 0, NULL, NULL, 0);
                atomic_store(me, 0);
                atomic_store(next, 1);
                syscall(SYS_futex, next, FUTEX_WAKE, 1, NULL, NULL, 0);
            }
            _exit(0);
        }
    }
    for (int i = 0; i < np; i++)
        waitpid(pid[i], NULL, 0);
    double us = (hb_now_ns() - t0) / 1e3 / ((double)rounds * np);
    munmap((void *)w, 4096);
    return us;
}

struct spin_arg {
    _Atomic uint64_t *line;
    int n, cpu, side;
};

static void *spin_side(void *p)
{
    struct spin_arg *a = p;
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(a->cpu, &set);
    pthread_setaffinity_np(pthread_self(), sizeof set, &set);
    for (uint64_t i = (uint64_t)a->side; i < 2 * (uint64_t)a->n; i += 2) {
        while (atomic_load_explicit(a->line, memory_order_acquire) != i)
            __builtin_ia32_pause();
        atomic_store_explicit(a->line, i + 1, memory_order_release);
    }
    return NULL;
}

/* Two threads on the two CPUs hand a cache line back and forth, spinning. */
static double spin_hop_us(int n)
{
    static _Alignas(64) _Atomic uint64_t line;
    atomic_store(&line, 0);
    long ncpu = sysconf(_SC_NPROCESSORS_ONLN);
    struct spin_arg a[2] = {{&line, n, 0, 0}, {&line, n, ncpu > 1 ? 1 : 0, 1}};
    pthread_t th[2];
    int64_t t0 = hb_now_ns();
    for (int i = 0; i < 2; i++)
        pthread_create(&th[i], NULL, spin_side, &a[i]);
    for (int i = 0; i < 2; i++)
        pthread_join(th[i], NULL);
    return (hb_now_ns() - t0) / 1e3 / (2.0 * n);
}

/* The in-process figures of one scenario. */
#define INPROC_REPS 41

struct drive_rec {
    double *u_v;
    bool *enable;
    int64_t n, cap;
};

static int record_drive(void *arg, const struct loop_frame *f)
{
    struct drive_rec *r = arg;
    if (r->n < r->cap) {
        r->u_v[r->n] = f->drive->u_v;
        r->enable[r->n] = f->drive->enable;
        r->n++;
    }
    return 0;
}

struct inproc {
    double loop_x, plant_x; /* simulated seconds per wall second */
    double frame_hz;
};

static int inproc_figures(const struct scenario *s, struct inproc *out)
{
    struct hb_err e;
    int64_t n = scenario_ticks(s);
    struct drive_rec r = {malloc(n * sizeof *r.u_v), malloc(n * sizeof *r.enable), 0, n};
    struct loop_hooks rec = {.frame = record_drive, .arg = &r};
    int rc = -1;
    if (!r.u_v || !r.enable) {
        fprintf(stderr, "bench: out of memory\n");
        goto out;
    }
    if (loop_run(s, &rec, &e) != n) {
        fprintf(stderr, "bench: the in-process run failed: %s\n", e.msg);
        goto out;
    }
    const int substeps = (int)(s->bench.plant_hz / s->bench.frame_hz);
    *out = (struct inproc){0, 0, s->bench.frame_hz};
    for (int rep = 0; rep < INPROC_REPS; rep++) {
        int64_t t0 = hb_now_ns();
        if (loop_run(s, &(struct loop_hooks){0}, &e) != n) {
            fprintf(stderr, "bench: the in-process run failed: %s\n", e.msg);
            goto out;
        }
        double x = s->bench.duration_s / ((hb_now_ns() - t0) / 1e9);
        out->loop_x = fmax(out->loop_x, x);
        struct plant pl;
        struct plant_out o;
        if (plant_init(&pl, &s->plant, 1.0 / s->bench.plant_hz, &e) < 0) {
            fprintf(stderr, "bench: %s\n", e.msg);
            goto out;
        }
        t0 = hb_now_ns();
        for (int64_t k = 0; k < n; k++)
            plant_frame(&pl, r.u_v[k], r.enable[k], substeps, &o);
        x = s->bench.duration_s / ((hb_now_ns() - t0) / 1e9);
        out->plant_x = fmax(out->plant_x, x);
    }
    rc = 0;
out:
    free(r.u_v);
    free(r.enable);
    return rc;
}

/* The two-axis circle of the speed figures: R 10 mm at 3000 mm/min, counter-clockwise,
 * 2.6 s (scenarios/contour/circle.ini: Y carries X). */
static char *const circle_sets[] = {"motion.radius_mm=10", "motion.feed_mm_min=3000",
                                    "motion.direction=ccw", "bench.duration_s=2.6"};

/* The in-process loop on one axis (s1) and on two (s2), alternating, best of
 * INPROC_REPS each. */
static int inproc_axes(const struct scenario *s1, const struct scenario *s2, double *x1,
                       double *x2)
{
    struct hb_err e;
    *x1 = *x2 = 0;
    for (int rep = 0; rep < 2 * INPROC_REPS; rep++) {
        const struct scenario *s = rep % 2 ? s2 : s1;
        int64_t t0 = hb_now_ns();
        if (loop_run(s, &(struct loop_hooks){0}, &e) != scenario_ticks(s)) {
            fprintf(stderr, "bench: the in-process run failed: %s\n", e.msg);
            return -1;
        }
        double x = s->bench.duration_s / ((hb_now_ns() - t0) / 1e9);
        double *best = rep % 2 ? x2 : x1;
        *best = fmax(*best, x);
    }
    return 0;
}

static void inproc_json(json_t *o, const struct inproc *f)
{
    double loop_ns = 1e9 / f->frame_hz / f->loop_x, plant_ns = 1e9 / f->frame_hz / f->plant_x;
    bench_json_num(o, "inproc_x_realtime", f->loop_x);
    bench_json_num(o, "inproc_plant_x_realtime", f->plant_x);
    bench_json_num(o, "inproc_over_plant", f->loop_x / f->plant_x);
    bench_json_num(o, "inproc_us_per_frame", loop_ns / 1e3);
    bench_json_num(o, "inproc_plant_us_per_frame", plant_ns / 1e3);
    bench_json_num(o, "inproc_stages_ns_per_frame", loop_ns - plant_ns);
}

/* The multi-process runs: their instance, run directory and summary.json, and the
 * output of the last hil run (for a failure's message). */
static char inst[64], out[128], sum[200];
static char run_log[65536];

/* The figures main measures, in the order it measures them. */
struct figures {
    struct inproc ip;  /* default.ini in-process, and its plant alone */
    double in1, in2;   /* the in-process loop on one axis and on two */
    int servo_frames;  /* default.ini's servo cycle */
    /* lockstep, best of 2 each: a servo cycle at a time, a frame at a time, with
     * spin_us = 5, the two-axis circle; and the frames of a batch */
    double lockstep, perframe, spin5, lock2, hor;
    /* realtime, a frame ([0]) and a servo cycle ([1]) at a time: the overrun rate and
     * the latency's p50, p99, p99.9 (us) */
    double rt[2][4];
    /* the bare timer loops (a frame, plain sleep, a servo cycle): p50, p99, p99.9 (us)
     * of their lateness, and how often a wake-up came after the next was due */
    double tp[3][3];
    int64_t timer_over[3];
    double ring6, spin; /* one hand-over (us): a futex ring of six, a spin wait */
    double lcnc, ctrld_t2; /* lockstep x real time on Table 2's condition 2 */
};

/* What a servo cycle of the lockstep bench takes, from the figures. */
struct per_cycle {
    double frames;        /* frames in a servo cycle */
    double hops;          /* process hand-overs, a servo cycle at a time */
    double hops_perframe; /* the same a frame at a time */
    double us;            /* wall time (us), a servo cycle at a time */
};

/* From the figures of lockstep_runs. */
static struct per_cycle per_cycle(const struct figures *f)
{
    struct per_cycle c = {.frames = f->servo_frames};
    double batches_per_cycle = c.frames / f->hor;
    c.hops = 6 * batches_per_cycle, c.hops_perframe = 6 * c.frames;
    c.us = c.frames * 100.0 / f->lockstep;
    return c;
}

/* The in-process baseline: default.ini against its plant alone in the same run, and the
 * loop on one axis against two. Returns 0, or -1 after saying why. */
static int inproc_runs(struct figures *f)
{
    struct scenario s;
    struct hb_err e;
    if (scenario_load(&s, "scenarios/default.ini", NULL, 0, &e) < 0) {
        fprintf(stderr, "bench: %s\n", e.msg);
        return -1;
    }
    if (inproc_figures(&s, &f->ip) < 0)
        return -1;
    f->servo_frames = s.ctrl.servo_frames;
    struct scenario s2;
    if (scenario_load(&s2, "scenarios/contour/circle.ini", circle_sets, 4, &e) < 0) {
        fprintf(stderr, "bench: %s\n", e.msg);
        return -1;
    }
    if (inproc_axes(&s, &s2, &f->in1, &f->in2) < 0)
        return -1;
    scenario_free(&s2);
    scenario_free(&s);
    return 0;
}

/* perf_loop DIR --inproc: the in-process figures alone, into DIR/inproc.json. Returns
 * the exit status. */
static int write_inproc(const char *dir, const struct figures *f)
{
    char path[300];
    snprintf(path, sizeof path, "%s/inproc.json", dir);
    json_t *o = json_object();
    inproc_json(o, &f->ip);
    bench_json_num(o, "inproc_1axis_x_realtime", f->in1);
    bench_json_num(o, "inproc_2axis_x_realtime", f->in2);
    bench_json_num(o, "inproc_2axis_over_1axis", f->in2 / f->in1);
    json_object_set_new(o, "scenario",
                        json_string("scenarios/default.ini (10 kHz frames, 80 kHz plant)"));
    int w = bench_json_write(o, path);
    if (w < 0)
        fprintf(stderr, "perf_loop: cannot write %s\n", path);
    return w < 0;
}

/* The multi-process bench in lockstep, each way best of 2, interleaved so that the
 * others' load on this shared machine falls on all alike: a frame at a time, a servo
 * cycle at a time, that with spin_us = 5 instead of auto, and the two-axis circle.
 * Returns 0, or -1 after saying why. */
static int lockstep_runs(struct figures *f)
{
    for (int rep = 0; rep < 8; rep++) {
        int way = rep % 4;
        /* way 3: the two-axis circle, a plantd per axis */
        const char *const *args =
            way == 3 ? (const char *[]){"--quiet", "--set", circle_sets[0], "--set",
                                        circle_sets[1], "--set", circle_sets[2], "--set",
                                        circle_sets[3], NULL}
                     : (const char *[]){"--quiet", "--set",
                                        way ? "bench.lookahead=on" : "bench.lookahead=off",
                                        "--set",
                                        way == 2 ? "bench.spin_us=5" : "bench.spin_us=auto",
                                        NULL};
        int st = proc_hil_run(way == 3 ? "scenarios/contour/circle.ini"
                                       : "scenarios/default.ini",
                              out, inst, args, run_log, sizeof run_log, 300);
        if (st) {
            fprintf(stderr, "bench: hil run failed:\n%s\n", run_log);
            return -1;
        }
        double x = json_num(sum, "x_realtime");
        double *best = way == 0   ? &f->perframe
                       : way == 1 ? &f->lockstep
                       : way == 2 ? &f->spin5
                                  : &f->lock2;
        if (x > *best)
            *best = x;
        if (way == 1)
            f->hor = json_num(sum, "lookahead_frames");
    }
    return 0;
}

/* Realtime mode, 5 s, a frame at a time and a servo cycle at a time. Returns 0, or -1
 * after saying why. */
static int realtime_runs(struct figures *f)
{
    for (int la = 0; la < 2; la++) {
        int st = proc_hil_run("scenarios/default.ini", out, inst,
                              (const char *[]){"--quiet", "--mode", "realtime", "--set",
                                               "bench.duration_s=5", "--set",
                                               la ? "bench.lookahead=on" : "bench.lookahead=off",
                                               NULL},
                              run_log, sizeof run_log, 300);
        if (st) {
            fprintf(stderr, "bench: realtime run failed:\n%s\n", run_log);
            return -1;
        }
        if (json_num(sum, "restarts") != 0) {
            /* A restart's gap would be counted as the bench's own lateness. */
            fprintf(stderr, "bench: a daemon died in the realtime run:\n%s\n", run_log);
            return -1;
        }
        const char *u = la ? "cycle" : "frame";
        char k50[64], k99[64], k999[64];
        snprintf(k50, sizeof k50, "rt.%s_latency_p50_us", u);
        snprintf(k99, sizeof k99, "rt.%s_latency_p99_us", u);
        snprintf(k999, sizeof k999, "rt.%s_latency_p99_9_us", u);
        double ticks = json_num(sum, "ticks"), h = json_num(sum, "lookahead_frames");
        /* Four clock participants, each finishing one batch per horizon. */
        f->rt[la][0] = json_num(sum, "overruns") / (4 * ticks / h);
        f->rt[la][1] = json_num(sum, k50);
        f->rt[la][2] = json_num(sum, k99);
        f->rt[la][3] = json_num(sum, k999);
    }
    return 0;
}

/* The periods of one frame a bare timer loop waits. */
enum { TIMER_PERIODS = 50000 };

/* Bare timer loops: TIMER_PERIODS periods of one frame (100 us), as the clock waits,
 * then plain sleep; then half as many servo cycles. */
static void timer_loops(struct figures *f)
{
    static int64_t late[TIMER_PERIODS];
    for (int variant = 0; variant < 3; variant++) {
        int64_t period = variant == 2 ? 100000 * (int64_t)f->servo_frames : 100000;
        int n = variant == 2 ? TIMER_PERIODS / 2 : TIMER_PERIODS;
        struct sched_param sp = {.sched_priority = variant != 1 ? 51 : 0};
        int fifo = variant != 1 && sched_setscheduler(0, SCHED_FIFO, &sp) == 0;
        int64_t epoch = hb_now_ns() + 1000000;
        for (int k = 0; k < n; k++) {
            int64_t due = epoch + (int64_t)k * period;
            if (variant != 1)
                hb_wait_until_ns(due, 30000);
            else
                hb_sleep_until_ns(due);
            late[k] = hb_now_ns() - due;
            f->timer_over[variant] += late[k] > period;
        }
        if (fifo) {
            sp.sched_priority = 0;
            sched_setscheduler(0, SCHED_OTHER, &sp);
        }
        bench_sort_i64(late, n);
        for (int q = 0; q < 3; q++)
            f->tp[variant][q] =
                bench_pct_i64(late, n, q == 0 ? 0.5 : q == 1 ? 0.99 : 0.999) / 1000.0;
    }
}

/* The machine's floors for one hand-over: the futex ring, and the spin wait of
 * dir/ring.json (bench_ring's) or, without it, of two threads. */
static void hop_floors(struct figures *f, const char *dir)
{
    f->ring6 = futex_ring_hop_us(6, 20000);
    char ring[300];
    snprintf(ring, sizeof ring, "%s/ring.json", dir);
    f->spin = json_num(ring, "ring_p50_ns") / 1e3;
    if (!(f->spin > 0))
        f->spin = spin_hop_us(200000);
}

/* LinuxCNC against ctrld on Table 2's condition 2, interleaved, best of 2 each; LinuxCNC's
 * runs in lout, a run directory of its own: as root, LinuxCNC's run gives its directory
 * to the user LinuxCNC runs as. Without LinuxCNC its figure stays NaN, with the reason
 * said. Returns 0, or -1 after saying why ctrld's run failed. */
static int linuxcnc_runs(struct figures *f, const char *lout)
{
    char lsum[220];
    snprintf(lsum, sizeof lsum, "%s/summary.json", lout);
    f->lcnc = NAN, f->ctrld_t2 = 0;
    for (int rep = 0; rep < 4; rep++) {
        bool l = rep % 2 == 0;
        int st = proc_hil_run(l ? "scenarios/linuxcnc/table2-2.ini"
                                : "scenarios/paper/table2-2.ini",
                              l ? lout : out, inst, (const char *[]){"--quiet", NULL}, run_log,
                              sizeof run_log, 300);
        if (st && l) {
            fprintf(stderr, "bench: the LinuxCNC run failed, so its figures are null (is "
                            "LinuxCNC installed, and the HAL component with it? make "
                            "install-linuxcnc):\n%s\n",
                    run_log);
            continue;
        }
        if (st) {
            fprintf(stderr, "bench: hil run failed:\n%s\n", run_log);
            return -1;
        }
        double x = json_num(l ? lsum : sum, "x_realtime");
        if (l)
            f->lcnc = isnan(f->lcnc) || x > f->lcnc ? x : f->lcnc;
        else if (x > f->ctrld_t2)
            f->ctrld_t2 = x;
    }
    return 0;
}

/* bench.json's realtime figures and the timer loops', the machine's own floor for them. */
static void rt_json(json_t *o, const struct figures *f)
{
    const double(*rt)[4] = f->rt, (*tp)[3] = f->tp;
    bench_json_num(o, "rt_cycle_overrun_rate", rt[1][0]);
    bench_json_num(o, "rt_cycle_p50_us", rt[1][1]);
    bench_json_num(o, "rt_cycle_p99_us", rt[1][2]);
    bench_json_num(o, "rt_cycle_p99_9_us", rt[1][3]);
    bench_json_num(o, "rt_overrun_rate", rt[0][0]);
    bench_json_num(o, "rt_p50_us", rt[0][1]);
    bench_json_num(o, "rt_p99_us", rt[0][2]);
    bench_json_num(o, "rt_p99_9_us", rt[0][3]);
    bench_json_num(o, "timer_p50_us", tp[0][0]);
    bench_json_num(o, "timer_p99_us", tp[0][1]);
    bench_json_num(o, "timer_p99_9_us", tp[0][2]);
    bench_json_num(o, "timer_overrun_rate", (double)f->timer_over[0] / TIMER_PERIODS);
    bench_json_num(o, "timer_cycle_p50_us", tp[2][0]);
    bench_json_num(o, "timer_cycle_p99_us", tp[2][1]);
    bench_json_num(o, "timer_cycle_p99_9_us", tp[2][2]);
    bench_json_num(o, "timer_cycle_overrun_rate",
                   (double)f->timer_over[2] / (TIMER_PERIODS / 2));
    bench_json_num(o, "rt_p99_9_over_timer_p99_9", rt[0][3] / tp[0][2]);
    bench_json_num(o, "rt_cycle_p99_9_over_timer_cycle_p99_9", rt[1][3] / tp[2][2]);
    bench_json_num(o, "sleep_p50_us", tp[1][0]);
    bench_json_num(o, "sleep_p99_us", tp[1][1]);
    bench_json_num(o, "sleep_p99_9_us", tp[1][2]);
}

/* dir/bench.json (and stdout): the figures and their ratios. */
static void write_json(const char *dir, const struct figures *f)
{
    struct per_cycle c = per_cycle(f);
    double inproc = f->ip.loop_x;
    double spin_est = c.frames * 100.0 / (c.hops * f->spin + c.frames * 100.0 / inproc);
    char path[300];
    snprintf(path, sizeof path, "%s/bench.json", dir);
    json_t *o = json_object();
    bench_json_num(o, "linuxcnc_lockstep_x_realtime", f->lcnc);
    bench_json_num(o, "ctrld_table2_x_realtime", f->ctrld_t2);
    bench_json_num(o, "linuxcnc_over_ctrld", f->lcnc / f->ctrld_t2);
    bench_json_num(o, "lockstep_x_realtime", f->lockstep);
    bench_json_num(o, "lockstep_perframe_x_realtime", f->perframe);
    bench_json_num(o, "lockstep_spin5_x_realtime", f->spin5);
    bench_json_num(o, "spin_auto_over_spin5", f->lockstep / f->spin5);
    bench_json_num(o, "lookahead_over_perframe", f->lockstep / f->perframe);
    inproc_json(o, &f->ip);
    bench_json_num(o, "lockstep_over_inproc", f->lockstep / inproc);
    bench_json_num(o, "lockstep_us_per_frame", 100.0 / f->lockstep);
    bench_json_num(o, "lockstep_us_per_servo_cycle", c.us);
    bench_json_num(o, "servo_frames", c.frames);
    bench_json_num(o, "lookahead_frames", f->hor);
    bench_json_num(o, "lockstep_hops_per_servo_cycle", c.hops);
    /* Two axes: faultd hands each axis's drive to its own plantd and waits for both
     * states; the plants work at once, so the chain a servo cycle crosses is as long. */
    bench_json_num(o, "lockstep_2axis_hops_per_servo_cycle", c.hops);
    bench_json_num(o, "lockstep_2axis_x_realtime", f->lock2);
    bench_json_num(o, "lockstep_2axis_over_1axis", f->lock2 / f->lockstep);
    bench_json_num(o, "inproc_1axis_x_realtime", f->in1);
    bench_json_num(o, "inproc_2axis_x_realtime", f->in2);
    bench_json_num(o, "inproc_2axis_over_1axis", f->in2 / f->in1);
    bench_json_num(o, "lockstep_perframe_hops_per_servo_cycle", c.hops_perframe);
    bench_json_num(o, "hop_us", c.us / c.hops);
    bench_json_num(o, "futex_ring6_hop_us", f->ring6);
    bench_json_num(o, "hop_over_futex_ring6", c.us / c.hops / f->ring6);
    bench_json_num(o, "futex_floor_x_realtime", c.frames * 100.0 / (c.hops * f->ring6));
    bench_json_num(o, "spin_hop_us", f->spin);
    bench_json_num(o, "spin_core_per_daemon_x_realtime_est", spin_est);
    rt_json(o, f);
    json_object_set_new(o, "scenario",
                        json_string("scenarios/default.ini (10 kHz frames, 80 kHz plant)"));
    if (bench_json_write(o, path) < 0)
        fprintf(stderr, "perf_loop: cannot write %s\n", path);
}

/* The figures' summary on stdout, after the JSON. */
static void print_figures(const struct figures *f)
{
    struct per_cycle c = per_cycle(f);
    printf("bench: lockstep %.2fx real time a servo cycle at a time (%.0f hops a cycle), %.2fx "
           "a frame at a time (%.0f hops), in-process %.0fx (the plant alone %.0fx in the same "
           "run); realtime at 10 kHz: %.2f %% of servo cycles late (cycle latency p99.9 %.0f us "
           "vs %.1f us for a bare timer), %.1f %% of frames late a frame at a time\n",
           f->lockstep, c.hops, f->perframe, c.hops_perframe, f->ip.loop_x, f->ip.plant_x,
           100 * f->rt[1][0], f->rt[1][3], f->tp[2][2], 100 * f->rt[0][0]);
    printf("bench: lockstep with LinuxCNC %.2fx real time (its servo thread keeps its period: at "
           "most 1x), ctrld on the same motion %.2fx\n",
           f->lcnc, f->ctrld_t2);
}

int main(int argc, char **argv)
{
    const char *dir = argc > 1 ? argv[1] : "build/bench";
    snprintf(inst, sizeof inst, "bench-%d", (int)getpid());
    snprintf(out, sizeof out, "/tmp/hil-bench-%d", (int)getpid());
    snprintf(sum, sizeof sum, "%s/summary.json", out);
    static struct figures f;
    if (inproc_runs(&f) < 0)
        return 1;
    if (argc > 2 && !strcmp(argv[2], "--inproc"))
        return write_inproc(dir, &f);
    if (lockstep_runs(&f) < 0 || realtime_runs(&f) < 0)
        return 1;
    timer_loops(&f);
    hop_floors(&f, dir);
    char lout[160];
    snprintf(lout, sizeof lout, "%s-linuxcnc", out);
    if (linuxcnc_runs(&f, lout) < 0)
        return 1;
    write_json(dir, &f);
    print_figures(&f);
    char cmd[400];
    snprintf(cmd, sizeof cmd, "rm -rf %s %s", out, lout);
    if (system(cmd) != 0)
        return 1;
    return 0;
}
