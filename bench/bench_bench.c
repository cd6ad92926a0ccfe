/* bench_bench: the whole bench's speed (issue 4), with baselines measured in the
 * same run on the same machine:
 *   lockstep_x_realtime   simulated seconds per wall second of the multi-process bench
 *                         (hil run scenarios/default.ini, lockstep, 10 kHz / 80 kHz)
 *   inproc_x_realtime     the same plant and controller code called in one process with
 *                         no rings (loop/loop.h): the cost of the process architecture
 *   rt_overrun_rate       realtime mode, 10 kHz: ticks finished after their deadline per
 *                         participant tick
 *   rt_p50/p99/p99_9_us   realtime frame latency: from tick k's due time to iod finishing
 *                         it (the encoder output that answers the tick's ADC sample),
 *                         every frame (iod's histogram in the clock segment)
 *   timer_p50/p99/p99_9_us a bare timer loop waking at each 100 us deadline the way the
 *                         bench's clock does (SCHED_FIFO when permitted, sleep, then spin
 *                         the last 30 us), doing nothing else: the machine's own floor
 *   sleep_p50/p99/p99_9_us the same with a plain clock_nanosleep, normal priority
 * Writes argv[1]/bench.json and prints it with the ratios. */
#include <math.h>
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "bench/jsonout.h"
#include "bench/stats.h"
#include "common/timeutil.h"
#include "loop/loop.h"
#include "scenario/scenario.h"
#include "tests/json.h"
#include "tests/proc.h"

int main(int argc, char **argv)
{
    const char *dir = argc > 1 ? argv[1] : "build/bench";
    char inst[64], out[128], sum[200];
    static char log[65536];
    snprintf(inst, sizeof inst, "bench-%d", (int)getpid());
    snprintf(out, sizeof out, "/tmp/hil-bench-%d", (int)getpid());
    snprintf(sum, sizeof sum, "%s/summary.json", out);

    /* In-process baseline, best of 3. */
    struct scenario s;
    struct hil_err e;
    if (scenario_load(&s, "scenarios/default.ini", NULL, 0, &e) < 0) {
        fprintf(stderr, "bench: %s\n", e.msg);
        return 1;
    }
    double inproc = 0;
    for (int rep = 0; rep < 3; rep++) {
        int64_t t0 = hil_now_ns();
        loop_run(&s, &(struct loop_hooks){0}, &e);
        double x = s.bench.duration_s / ((hil_now_ns() - t0) / 1e9);
        if (x > inproc)
            inproc = x;
    }
    scenario_free(&s);

    /* The multi-process bench in lockstep, best of 2. */
    double lockstep = 0;
    for (int rep = 0; rep < 2; rep++) {
        int st = proc_hil_run("scenarios/default.ini", out, inst, (const char *[]){"--quiet", NULL},
                              log, sizeof log, 300);
        if (st) {
            fprintf(stderr, "bench: hil run failed:\n%s\n", log);
            return 1;
        }
        double x = json_num(sum, "x_realtime");
        if (x > lockstep)
            lockstep = x;
    }

    /* Realtime mode, 5 s. */
    int st = proc_hil_run("scenarios/default.ini", out, inst,
                          (const char *[]){"--quiet", "--mode", "realtime", "--set",
                                           "bench.duration_s=5", NULL},
                          log, sizeof log, 300);
    if (st) {
        fprintf(stderr, "bench: realtime run failed:\n%s\n", log);
        return 1;
    }
    double ticks = json_num(sum, "ticks"), overruns = json_num(sum, "overruns");
    double rt50 = json_num(sum, "rt.frame_latency_p50_us"),
           rt99 = json_num(sum, "rt.frame_latency_p99_us"),
           rt999 = json_num(sum, "rt.frame_latency_p99_9_us");
    double rate = overruns / (ticks * 4); /* four clock participants */

    /* Bare timer loops: 50000 periods of 100 us, as the clock waits, then plain sleep. */
    enum { N = 50000 };
    static int64_t late[N];
    double tp[2][3];
    int64_t period = 100000, timer_over = 0;
    for (int variant = 0; variant < 2; variant++) {
        struct sched_param sp = {.sched_priority = variant ? 0 : 51};
        int fifo = variant == 0 && sched_setscheduler(0, SCHED_FIFO, &sp) == 0;
        int64_t epoch = hil_now_ns() + 1000000;
        for (int k = 0; k < N; k++) {
            int64_t due = epoch + (int64_t)k * period;
            if (variant == 0)
                hil_wait_until_ns(due, 30000);
            else
                hil_sleep_until_ns(due);
            late[k] = hil_now_ns() - due;
            if (variant == 0)
                timer_over += late[k] > period;
        }
        if (fifo) {
            sp.sched_priority = 0;
            sched_setscheduler(0, SCHED_OTHER, &sp);
        }
        bench_sort_i64(late, N);
        tp[variant][0] = bench_pct_i64(late, N, 0.5) / 1000.0;
        tp[variant][1] = bench_pct_i64(late, N, 0.99) / 1000.0;
        tp[variant][2] = bench_pct_i64(late, N, 0.999) / 1000.0;
    }
    double t50 = tp[0][0], t99 = tp[0][1], t999 = tp[0][2];

    char path[300];
    snprintf(path, sizeof path, "%s/bench.json", dir);
    json_t *o = json_object();
    bench_json_num(o, "lockstep_x_realtime", lockstep);
    bench_json_num(o, "inproc_x_realtime", inproc);
    bench_json_num(o, "lockstep_over_inproc", lockstep / inproc);
    bench_json_num(o, "lockstep_us_per_frame", 100.0 / lockstep);
    bench_json_num(o, "inproc_us_per_frame", 100.0 / inproc);
    bench_json_num(o, "rt_overrun_rate", rate);
    bench_json_num(o, "rt_p50_us", rt50);
    bench_json_num(o, "rt_p99_us", rt99);
    bench_json_num(o, "rt_p99_9_us", rt999);
    bench_json_num(o, "timer_p50_us", t50);
    bench_json_num(o, "timer_p99_us", t99);
    bench_json_num(o, "timer_p99_9_us", t999);
    bench_json_num(o, "timer_overrun_rate", (double)timer_over / N);
    bench_json_num(o, "rt_p99_9_over_timer_p99_9", rt999 / t999);
    bench_json_num(o, "sleep_p50_us", tp[1][0]);
    bench_json_num(o, "sleep_p99_us", tp[1][1]);
    bench_json_num(o, "sleep_p99_9_us", tp[1][2]);
    json_object_set_new(o, "scenario",
                        json_string("scenarios/default.ini (10 kHz frames, 80 kHz plant)"));
    if (bench_json_write(o, path) < 0)
        fprintf(stderr, "bench_bench: cannot write %s\n", path);
    printf("bench: lockstep %.2fx real time, in-process %.0fx (%.4f of it); realtime at 10 kHz: "
           "%.1f %% overruns, frame latency p99.9 %.0f us vs %.1f us for a bare timer\n",
           lockstep, inproc, lockstep / inproc, 100 * rate, rt999, t999);
    char cmd[200];
    snprintf(cmd, sizeof cmd, "rm -rf %s", out);
    if (system(cmd) != 0)
        return 1;
    return 0;
}
