/* summary.json's figures (metrics/metrics.h) from frames made by hand, against what each
 * must be by construction: the moves of the commanded position (a pause of a servo
 * cycle or a reversal splits them; a command that moves while the drive is off is
 * none), the per-move windows of a G-code program (settle_s after each move, cut by
 * the next), and the bench's own following error beside the controller's. */
#include <math.h>
#include <stdio.h>
#include <string.h>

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
    struct hil_err e;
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
    return check_done();
}
