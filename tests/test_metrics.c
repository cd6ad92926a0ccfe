/* summary.json's figures (metrics/metrics.h) from frames made by hand, against what each
 * must be by construction: the moves of the commanded position (a pause of a servo
 * cycle or a reversal splits them; a command that moves while the drive is off is
 * none), the per-move windows of a G-code program (settle_s after each move, cut by
 * the next), and the bench's own following error beside the controller's. A step
 * response drawn by hand (a ramp through 10 and 90 %, a plateau above the 2 % band, then
 * inside it) has its rise, overshoot and settling time read off the drawing; a run's
 * following error (values of +3 and -4 um, a kill, a fault) has peak, RMS, kill and
 * travel figures computed on paper. */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "metrics/metrics.h"
#include "scenario/scenario.h"
#include "tests/check.h"

static void frame(struct metrics *m, int64_t k, double x_ref, double fe, bool en, double x_motor)
{
    hil_state_t st = {.tick = k, .x_table_m = x_motor, .x_motor_m = x_motor};
    hil_ctrl_t c = {.tick = k, .x_ref_m = x_ref, .fe_m = fe, .enabled = en};
    metrics_frame(m, &st, &c);
}

int main(void)
{
    struct scenario s;
    struct hb_err e;
    /* A G-code scenario: 10 kHz frames, servo cycles of 2, settle_s 0.2 (2000 ticks). */
    if (scenario_load(&s, "tests/linuxcnc/short.ini", NULL, 0, &e) < 0) {
        fprintf(stderr, "%s\n", e.msg);
        return 1;
    }

    CHECK_CASE("moves: a pause splits them, so does a reversal; a command that moves while the "
               "drive is off is not one")
    {
        struct metrics m;
        metrics_init(&m, &s);
        double x = 0;
        for (int64_t k = 0; k < 12000; k++) {
            bool en = k >= 100;
            if (k < 100)
                x = 0.001 * k; /* off: the command follows the feedback */
            else if ((k >= 1000 && k < 2000) || (k >= 5000 && k < 6000))
                x += k % 2 == 0 ? 1e-6 : 0; /* once a servo cycle, held between */
            else if ((k >= 3000 && k < 4000) || (k >= 6000 && k < 7000))
                x -= k % 2 == 0 ? 1e-6 : 0;
            double fe = k >= 1000 && k < 2000 ? 1e-6 : k >= 3000 && k < 4000 ? 2e-6 : 0.5e-6;
            frame(&m, k, x, fe, en, x - fe);
        }
        CHECK(m.moves_total == 4 && m.nmoves == 4, "%lld moves", (long long)m.moves_total);
        static const int64_t want[4][2] = {{1000, 1999}, {3000, 3999}, {5000, 5999}, {6000, 6999}};
        for (int i = 0; i < 4 && i < m.nmoves; i++)
            CHECK(m.moves[i].start == want[i][0] && m.moves[i].stop == want[i][1],
                  "move %d: %lld .. %lld", i, (long long)m.moves[i].start, (long long)m.moves[i].stop);
        /* Move 1's window: its 1000 ticks at 1 um and 1000 of the 2000 settle ticks at
         * 0.5 um, cut by move 2 at 3000. */
        CHECK_NEAR(m.moves[0].fe_peak * 1e6, 1, 1e-9);
        CHECK_NEAR(sqrt(m.moves[0].fe_sq / m.moves[0].n) * 1e6, sqrt((1000 * 1 + 1000 * 0.25) / 2000.0),
                   1e-9);
        CHECK(m.moves[0].n == 2000 && m.moves[1].n == 2000, "windows %lld, %lld ticks",
              (long long)m.moves[0].n, (long long)m.moves[1].n);
        CHECK_NEAR(m.moves[1].fe_peak * 1e6, 2, 1e-9);
        /* The run's figures: the union of the windows, 1000 ticks to 9000 (move 4 and its
         * settle), not the time before the first move. */
        CHECK(m.fe_n == 8000, "%lld ticks in the windows", (long long)m.fe_n);
        CHECK_NEAR(metrics_fe_peak_um(&m), 2, 1e-9);
        /* The bench's figure: commanded minus the true motor position, here fe itself. */
        CHECK_NEAR(metrics_bench_fe_peak_um(&m), 2, 1e-9);
        CHECK_NEAR(metrics_bench_fe_rms_um(&m), metrics_fe_rms_um(&m), 1e-9);
    }
    scenario_free(&s);

    /* A step of 1 mm at 0.1 s (tick 1000 at 10 kHz) in a run of 0.5 s. */
    char step_ini[64];
    snprintf(step_ini, sizeof step_ini, "/tmp/test_metrics.%d.ini", (int)getpid());
    FILE *f = fopen(step_ini, "w");
    if (!f || fputs("[bench]\nframe_hz = 10000\nduration_s = 0.5\n\n[motion]\n"
                    "profile = step\nstart_s = 0.1\nstep_m = 0.001\n",
                    f) < 0 || fclose(f) != 0) {
        CHECK_FAIL("cannot write %s", step_ini);
        return check_done();
    }
    int rc = scenario_load(&s, step_ini, NULL, 0, &e);
    unlink(step_ini);
    if (rc < 0) {
        CHECK_FAIL("%s", e.msg);
        return check_done();
    }
    enum { S = 1000, END = 5000 };
    const double STEP = 0.001;

    CHECK_CASE("a step response drawn by hand: rise 80 ms, overshoot 25 %%, settle 150 ms") {
        /* The feedback, as a fraction of the step j ticks after it: (j + 0.5) / 1000 up to
         * j = 1199 (so 10 % is first reached at j = 100, 90 % at j = 900: no value falls
         * on a threshold), 1.25 for j in [1200, 1500), 1.01 (inside the 2 % band) after. */
        struct metrics m;
        metrics_init(&m, &s);
        for (int64_t k = 0; k < END; k++) {
            int64_t j = k - S;
            double frac = j < 0 ? 0 : j < 1200 ? (j + 0.5) / 1000 : j < 1500 ? 1.25 : 1.01;
            double ref = j < 0 ? 0 : STEP;
            hil_state_t st = {.tick = k, .x_table_m = frac * STEP, .x_motor_m = frac * STEP};
            hil_ctrl_t c = {.tick = k, .x_ref_m = ref, .pos_fb_m = frac * STEP,
                            .fe_m = ref - frac * STEP, .enabled = 1};
            metrics_frame(&m, &st, &c);
        }
        CHECK_NEAR(metrics_rise_ms(&m), (900 - 100) * 0.1, 1e-9);
        CHECK_NEAR(metrics_overshoot_pct(&m), 25, 1e-9);
        CHECK_NEAR(metrics_settle_ms(&m), 1500 * 0.1, 1e-9);
        json_t *o = metrics_json(&m);
        json_t *r = o ? json_object_get(o, "step.rise_ms") : NULL;
        CHECK(r && json_is_number(r) && fabs(json_number_value(r) - 80) < 1e-9,
              "summary's step.rise_ms: %g", r ? json_number_value(r) : NAN);
        json_decref(o);
    }

    CHECK_CASE("a step that never settles has no settling time; one short of 90 %% none") {
        struct metrics m;
        metrics_init(&m, &s);
        /* Up to the step, then 1.05 for ever: above the band to the end. */
        for (int64_t k = 0; k < END; k++) {
            double frac = k < S ? 0 : k < S + 500 ? (k - S + 0.5) / 500 : 1.05;
            hil_ctrl_t c = {.tick = k, .x_ref_m = k < S ? 0 : STEP, .pos_fb_m = frac * STEP,
                            .enabled = 1};
            hil_state_t st = {.tick = k};
            metrics_frame(&m, &st, &c);
        }
        CHECK(isnan(metrics_settle_ms(&m)), "settle %g ms", metrics_settle_ms(&m));
        CHECK_NEAR(metrics_overshoot_pct(&m), 5, 1e-9);
        metrics_init(&m, &s);
        /* To 80 % only. */
        for (int64_t k = 0; k < END; k++) {
            double frac = k < S ? 0 : 0.8;
            hil_ctrl_t c = {.tick = k, .x_ref_m = k < S ? 0 : STEP, .pos_fb_m = frac * STEP,
                            .enabled = 1};
            hil_state_t st = {.tick = k};
            metrics_frame(&m, &st, &c);
        }
        CHECK(isnan(metrics_rise_ms(&m)) && isnan(metrics_overshoot_pct(&m)) &&
                  isnan(metrics_settle_ms(&m)),
              "rise %g, overshoot %g, settle %g", metrics_rise_ms(&m),
              metrics_overshoot_pct(&m), metrics_settle_ms(&m));
    }

    CHECK_CASE("following error, kill and fault of a run computed on paper") {
        /* Before the motion's start (tick 1000) a following error of 1 mm that is no part
         * of the figures; from it, +3 um on even ticks and -4 um on odd ones, the motor
         * 2 um behind the command; the fault on at tick 2000 with the table at 0.5 mm, it
         * then goes to 0.8 mm and back to 0.4 mm; the kill at tick 3000 with 50 um, after
         * which 1 mm again, left out. Peak 4 um, RMS sqrt((9 + 16) / 2) um, the bench's
         * 2 um, travel 0.3 mm (the largest excursion from 0.5 mm). */
        enum { F = 2000, K = 3000 };
        struct metrics m;
        metrics_init(&m, &s);
        for (int64_t k = 0; k < END; k++) {
            if (k == F) {
                hil_event_t ev = hil_event_make(k, HIL_EV_FAULT, true, 1, "faultd", "test");
                metrics_event(&m, &ev);
            }
            double table = k < F ? 0.0005 : k < F + 300 ? 0.0008 : 0.0004;
            double fe = k < S || k > K ? 1e-3 : k == K ? 50e-6 : k % 2 ? -4e-6 : 3e-6;
            double ref = table + 2e-6;
            hil_state_t st = {.tick = k, .x_table_m = table, .x_motor_m = table};
            hil_ctrl_t c = {.tick = k, .x_ref_m = ref, .pos_fb_m = ref - fe, .fe_m = fe,
                            .enabled = 1, .killed = k >= K};
            metrics_frame(&m, &st, &c);
        }
        CHECK(m.fe_n == K - S, "%lld ticks in the window, not %d", (long long)m.fe_n, K - S);
        CHECK_NEAR(metrics_fe_peak_um(&m), 4, 1e-9);
        CHECK_NEAR(metrics_fe_rms_um(&m), sqrt(12.5), 1e-9);
        CHECK_NEAR(metrics_bench_fe_peak_um(&m), 2, 1e-9);
        CHECK_NEAR(metrics_bench_fe_rms_um(&m), 2, 1e-9);
        json_t *o = metrics_json(&m);
        if (!o)
            CHECK_FAIL("metrics_json: NULL");
        static const struct {
            const char *key;
            double want;
        } keys[] = {{"kill_time_s", K * 1e-4},          {"fe_at_kill_um", 50},
                    {"fault_time_s", F * 1e-4},         {"detect_time_s", (K - F) * 1e-4},
                    {"travel_after_fault_mm", 0.3},     {"table_err_peak_um", 2},
                    {"ticks", END}};
        for (size_t i = 0; o && i < sizeof keys / sizeof *keys; i++) {
            json_t *v = json_object_get(o, keys[i].key);
            CHECK(v && json_is_number(v) && fabs(json_number_value(v) - keys[i].want) < 1e-9,
                  "%s: %.12g, not %.12g", keys[i].key, v ? json_number_value(v) : NAN,
                  keys[i].want);
        }
        CHECK(o && json_is_true(json_object_get(o, "killed")), "killed is not true");
        json_decref(o);
    }
    scenario_free(&s);
    return check_done();
}
