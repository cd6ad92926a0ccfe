/* The paper's experiments (the scenarios in scenarios/paper/) on the bench in lockstep mode, with
 * the qualitative results of its section 3 and Table 2:
 *   Table 2  peak and RMS following error within 10 % of the paper's HIL column (the
 *            calibration of the default gains leaves at most 7.7 %; docs/paper.md)
 *   Fig. 6   overshoot grows with the position gain
 *   Fig. 7   the controller kills the loop on a collision and on an encoder loss
 *   Fig. 9   the full-closed loop beats the semi-closed one (following error and table
 *            error)
 *   Fig. 10  the full-closed following error grows with the scale delay and crosses
 *            the semi-closed one
 * Durations are shortened where the result does not need the whole run. */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "tests/check.h"
#include "harness/json.h"
#include "harness/proc.h"

static char inst[64], base[128], out[400], sum[500];
static char log_[65536];

/* Runs a paper scenario with up to 4 overrides; sum gets its summary.json path. */
static int run(const char *name, const char *tag, const char *s1, const char *s2, const char *s3,
               const char *s4)
{
    char scen[200];
    snprintf(scen, sizeof scen, "scenarios/paper/%s.ini", name);
    snprintf(out, sizeof out, "%s/%s%s", base, name, tag);
    snprintf(sum, sizeof sum, "%s/summary.json", out);
    const char *args[10] = {"--quiet"};
    int n = 1;
    const char *s[4] = {s1, s2, s3, s4};
    for (int i = 0; i < 4; i++)
        if (s[i]) {
            args[n++] = "--set";
            args[n++] = s[i];
        }
    args[n] = NULL;
    int st = proc_hil_run(scen, out, inst, args, log_, sizeof log_, 600);
    if (st != 0)
        printf("    hil run %s failed (exit %d):\n%s\n", name, st, log_);
    return st;
}

int main(void)
{
    snprintf(inst, sizeof inst, "test-paper-%d", (int)getpid());
    snprintf(base, sizeof base, "/tmp/hil-test-paper-%d", (int)getpid());

    static const double peak[3] = {39.39, 48.05, 60.07}, rms[3] = {10.41, 13.19, 14.92};
    for (int i = 0; i < 3; i++)
        CHECK_CASE("Table 2 condition %d: peak and RMS following error within 10 %% of the "
                   "paper's HIL column",
                   i + 1) {
            char name[32];
            snprintf(name, sizeof name, "table2-%d", i + 1);
            CHECK(run(name, "", NULL, NULL, NULL, NULL) == 0, "run failed");
            double p = json_num(sum, "fe_peak_um"), r = json_num(sum, "fe_rms_um");
            printf("    bench %.2f / %.2f um, paper HIL %.2f / %.2f um\n", p, r, peak[i], rms[i]);
            CHECK(fabs(p / peak[i] - 1) <= 0.10, "peak %.2f vs %.2f", p, peak[i]);
            CHECK(fabs(r / rms[i] - 1) <= 0.10, "RMS %.2f vs %.2f", r, rms[i]);
        }

    CHECK_CASE("Fig. 6: the step response overshoots more as the position gain grows") {
        static const char *const kp[4] = {"controller.kp=70.63", "controller.kp=150",
                                          "controller.kp=250", "controller.kp=400"};
        double os[4], rise[4];
        for (int i = 0; i < 4; i++) {
            char tag[16];
            snprintf(tag, sizeof tag, "-%d", i);
            CHECK(run("fig6-step", tag, kp[i], NULL, NULL, NULL) == 0, "run %s", kp[i]);
            os[i] = json_num(sum, "step.overshoot_pct");
            rise[i] = json_num(sum, "step.rise_ms");
            printf("    %s: rise %.1f ms, overshoot %.2f %%, settle %.1f ms\n", kp[i], rise[i],
                   os[i], json_num(sum, "step.settle_ms"));
        }
        for (int i = 1; i < 4; i++) {
            CHECK(os[i] >= os[i - 1], "overshoot %g then %g", os[i - 1], os[i]);
            CHECK(rise[i] < rise[i - 1], "rise %g then %g", rise[i - 1], rise[i]);
        }
        CHECK(os[3] > os[0] + 5, "overshoot grows: %g -> %g %%", os[0], os[3]);
    }

    static const char *const fig7[2] = {"fig7-collision", "fig7-encoder-loss"};
    for (int i = 0; i < 2; i++)
        CHECK_CASE("Fig. 7: %s at 5 s: the controller kills the loop", fig7[i]) {
            CHECK(run(fig7[i], "", NULL, NULL, NULL, NULL) == 0, "run failed");
            double k = json_num(sum, "killed"), kt = json_num(sum, "kill_time_s");
            printf("    killed %g at %.4f s, travel after the fault %.2f mm\n", k, kt,
                   json_num(sum, "travel_after_fault_mm"));
            CHECK(k == 1, "killed: %g", k);
            CHECK(kt > 5.0 && kt < 6.0, "kill time %g", kt);
            if (i == 1) {
                /* The runaway ends at the upper end stop, and plantd says so. */
                char hil[256], cmd[1200], line[512];
                snprintf(cmd, sizeof cmd, "%s log export %s/run.lcm --channels event",
                         proc_bin("hil", hil, sizeof hil), out);
                FILE *p = popen(cmd, "r");
                int stop = 0;
                while (p && fgets(line, sizeof line, p))
                    stop |= strstr(line, "plantd:table at the upper end stop") != NULL;
                if (p)
                    pclose(p);
                CHECK(stop, "no end-stop event from plantd in run.lcm");
            }
        }

    double semi_fe, semi_te;
    CHECK_CASE("Fig. 9: the full-closed loop has the smaller following error and table error") {
        CHECK(run("fig9-semi", "", NULL, NULL, NULL, NULL) == 0, "semi run");
        semi_fe = json_num(sum, "fe_peak_um");
        semi_te = json_num(sum, "table_err_peak_um");
        CHECK(run("fig9-full", "", NULL, NULL, NULL, NULL) == 0, "full run");
        double full_fe = json_num(sum, "fe_peak_um"), full_te = json_num(sum, "table_err_peak_um");
        printf("    following error peak: semi %.1f um, full %.1f um (paper 598.9, 571)\n", semi_fe,
               full_fe);
        printf("    table error peak: semi %.1f um, full %.1f um\n", semi_te, full_te);
        CHECK(full_fe < semi_fe, "fe full %g vs semi %g", full_fe, semi_fe);
        CHECK(full_te < semi_te, "table error full %g vs semi %g", full_te, semi_te);
    }

    CHECK_CASE("Fig. 10: the following error grows with the scale delay and crosses the "
               "semi-closed loop's") {
        /* 2.5 s: the start and the first peak of velocity; semi at the same rates. */
        CHECK(run("fig9-semi", "-20k", "bench.frame_hz=20000", "controller.servo_frames=4",
                  "bench.duration_s=2.5", NULL) == 0,
              "semi run");
        double semi = json_num(sum, "fe_peak_um");
        static const char *const d[5] = {"0", "1.25", "2.5", "3.75", "5"};
        double fe[5];
        for (int i = 0; i < 5; i++) {
            char set[64], tag[16];
            snprintf(set, sizeof set, "fault.delay.delay_ms=%s", d[i]);
            snprintf(tag, sizeof tag, "-%d", i);
            CHECK(run("fig10-delay", tag, set, "bench.duration_s=2.5", NULL, NULL) == 0, "delay %s",
                  d[i]);
            fe[i] = json_num(sum, "fe_peak_um");
            printf("    delay %s ms: following error peak %.1f um (semi %.1f um)\n", d[i], fe[i],
                   semi);
        }
        for (int i = 1; i < 5; i++)
            CHECK(fe[i] > fe[i - 1], "delay %s: %g not above %g", d[i], fe[i], fe[i - 1]);
        CHECK(fe[0] < semi && fe[4] > semi, "no crossing: full %g .. %g, semi %g", fe[0], fe[4],
              semi);
    }

    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf %s", base);
    if (system(cmd) != 0)
        fprintf(stderr, "cleanup failed\n");
    return check_done();
}
