/* Realtime mode: the default scenario for 10 s at the default rates (10 kHz
 * frames, 80 kHz plant) against the wall clock. On this 2-core machine the six
 * processes cannot all make every 100 us deadline; the run must still complete, count
 * its overruns in summary.json, measure its latency, and leave nothing behind. By
 * default the clock hands over a servo cycle (2 frames) at a time and times cycles;
 * with [bench] lookahead = off, frames. */
#include <dirent.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "tests/check.h"
#include "harness/json.h"
#include "harness/proc.h"

int main(void)
{
    char inst[64], out[128], sum[200];
    static char log[65536];
    snprintf(inst, sizeof inst, "test-rt-%d", (int)getpid());
    snprintf(out, sizeof out, "/tmp/hil-test-rt-%d", (int)getpid());
    snprintf(sum, sizeof sum, "%s/summary.json", out);

    for (int la = 1; la >= 0; la--)
    CHECK_CASE("realtime, 10 s at 10 kHz, %s: the run completes and counts its overruns",
               la ? "a servo cycle at a time" : "a frame at a time") {
        int st = proc_hil_run("scenarios/default.ini", out, inst,
                              (const char *[]){"--mode", "realtime", "--set", "bench.duration_s=10",
                                               "--set", la ? "bench.lookahead=on" : "bench.lookahead=off",
                                               NULL},
                              log, sizeof log, 120);
        CHECK(st == 0, "exit %d:\n%s", st, log);
        printf("%s", log);
        CHECK(json_num(sum, "ticks") == 100000, "ticks %g", json_num(sum, "ticks"));
        double ov = json_num(sum, "overruns");
        CHECK(isfinite(ov) && ov >= 0, "overruns %g", ov);
        const char *unit = la ? "cycle" : "frame";
        char measured[64], p999[64];
        snprintf(measured, sizeof measured, "rt.%ss_measured", unit);
        snprintf(p999, sizeof p999, "rt.%s_latency_p99_9_us", unit);
        /* Every batch iod finished: 0, 1, then 2 frames each. */
        double want = la ? 1 + 99999 / 2.0 + 0.5 : 100000;
        CHECK(json_num(sum, measured) == want, "%s %g (want %g)", measured,
              json_num(sum, measured), want);
        CHECK(isfinite(json_num(sum, p999)), "%s %g", p999, json_num(sum, p999));
        CHECK(json_num(sum, "lookahead_frames") == (la ? 2 : 1), "lookahead_frames %g",
              json_num(sum, "lookahead_frames"));
        CHECK(isfinite(json_num(sum, "fe_peak_um")), "the motion ran: fe_peak_um %g",
              json_num(sum, "fe_peak_um"));
        CHECK(json_num(sum, "restarts") == 0, "no daemon died: %g restarts",
              json_num(sum, "restarts"));
        /* Against the wall clock on a shared host: a loop whose feedback comes
         * milliseconds late goes unstable (the paper's Fig. 10, at 2.5 ms), and the
         * controller rightly kills it. With frames on time it must not. */
        char p99[64];
        snprintf(p99, sizeof p99, "rt.%s_latency_p99_us", unit);
        CHECK(json_num(sum, "killed") == 0 || json_num(sum, p99) >= 1000,
              "killed although %s was %g us", p99, json_num(sum, p99));
        if (json_num(sum, "killed") != 0)
            printf("# killed with %s %g us: the host held the bench back\n", p99,
                   json_num(sum, p99));
        double wall = json_num(sum, "wall_s");
        CHECK(wall >= 10.0 && wall < 12.0, "paced by the wall clock: %g s", wall);
        DIR *d = opendir("/dev/shm");
        struct dirent *de;
        int left = 0;
        char pre[96];
        snprintf(pre, sizeof pre, "hil.%s.", inst);
        while (d && (de = readdir(d)))
            left += !strncmp(de->d_name, pre, strlen(pre));
        if (d)
            closedir(d);
        CHECK(left == 0, "%d segments left", left);
    }
    /* The controller starts from its first feedback. With iod stopped as the run
     * begins, that feedback comes late, in the middle of a servo cycle: ctrld must
     * take it there, not die (it did: "frame 3 needs feedback inside a batch"). */
    CHECK_CASE("realtime: iod stopped for 0.3 s as the run starts: ctrld waits for its "
               "first feedback and nothing restarts")
    {
        char hil[300], logpath[200];
        snprintf(logpath, sizeof logpath, "%s.log", out);
        unlink(logpath);
        char *argv[] = {(char *)proc_bin("hil", hil, sizeof hil), "run", "scenarios/default.ini",
                        "--out", out, "--instance", inst, "--mode", "realtime", "--set",
                        "bench.duration_s=2", NULL};
        pid_t h = proc_start(argv, logpath);
        /* hil says "running" once every daemon has joined the clock; the clock starts
         * 20 ms later. Stopped before that, iod would only delay the start. */
        pid_t iod = -1;
        for (int i = 0; i < 20000; i++) {
            proc_slurp(logpath, log, sizeof log);
            if (strstr(log, "running")) {
                iod = proc_child(h, "iod");
                break;
            }
            usleep(500);
        }
        CHECK(iod > 0, "iod of %s not found", inst);
        if (iod > 0) {
            kill(iod, SIGSTOP);
            usleep(300000);
            kill(iod, SIGCONT);
        }
        int st = proc_wait(h, 60);
        proc_slurp(logpath, log, sizeof log);
        unlink(logpath);
        CHECK(st == 0, "exit %d:\n%s", st, log);
        CHECK(!strstr(log, "died"), "a daemon died:\n%s", log);
        CHECK(json_num(sum, "restarts") == 0, "restarts %g", json_num(sum, "restarts"));
        CHECK(json_num(sum, "ticks") == 20000, "ticks %g", json_num(sum, "ticks"));
        CHECK(isfinite(json_num(sum, "fe_peak_um")), "the motion ran: fe_peak_um %g",
              json_num(sum, "fe_peak_um"));
        /* The stop landed in the run: the controller enabled the drive at its first
         * feedback, well after the start. */
        char lcm[200], ev[1 << 16];
        snprintf(lcm, sizeof lcm, "%s/run.lcm", out);
        char *ex[] = {hil, "log", "export", lcm, "--channels", "event", NULL};
        proc_run(ex, ev, sizeof ev, 60);
        const char *en = strstr(ev, "drive enabled by the controller");
        const char *line = en;
        while (line && line > ev && line[-1] != '\n')
            line--;
        long tick = line ? atol(line) : -1;
        CHECK(tick >= 1000, "the drive was enabled at tick %ld (-1: never; before 1000: the "
                            "stop came too early)", tick);
        printf("# iod stopped 0.3 s at the start: the controller enabled the drive at tick %ld\n",
               tick);
    }
    char cmd[200];
    snprintf(cmd, sizeof cmd, "rm -rf %s", out);
    if (system(cmd) != 0)
        fprintf(stderr, "cleanup failed\n");
    return check_done();
}
