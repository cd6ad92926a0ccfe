/* The halsampler reader (common/halsampler.h) against text written as LinuxCNC's
 * halsampler(1) writes it: the formats of its source (src/hal/components/
 * sampler_usr.c: "%u " for the sample number with -t, "%f " for each float, a line
 * "overrun" before the sample after a gap). The recording of a real halsampler, read
 * by hil doctor, is tests/test_linuxcnc.c's. */
#include <errno.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "common/halsampler.h"
#include "tests/check.h"

static char rec[128], map[128];

static void write_map(const char *text)
{
    FILE *f = fopen(map, "w");
    fputs(text, f);
    fclose(f);
}

/* n samples, tagged or not, an overrun (and a jump of lost samples) before sample
 * gap_at when gap_at >= 0. */
static void write_rec(int n, bool tagged, int gap_at, int lost)
{
    FILE *f = fopen(rec, "w");
    unsigned num = 0;
    for (int i = 0; i < n; i++) {
        if (i == gap_at) {
            fprintf(f, "overrun\n");
            num += (unsigned)lost;
        }
        if (tagged)
            fprintf(f, "%u ", num);
        fprintf(f, "%f ", 0.5 + 0.001 * i);   /* volts */
        fprintf(f, "%f ", 75.0 + 0.01 * i);   /* motor, mm */
        fprintf(f, "%f ", 75.0 + 0.0099 * i); /* scale, mm */
        fprintf(f, "\n");
        num++;
    }
    fclose(f);
}

static const char *map_ok = "[halsampler]\nperiod_s = 0.0002\ntagged = on\n"
                            "[u_V]\ncolumn = 2\n[x_motor_m]\ncolumn = 3\nunit = mm\n"
                            "[x_table_m]\ncolumn = 4\nunit = mm\n";

int main(void)
{
    snprintf(rec, sizeof rec, "/tmp/hil-test-halsampler-%d.txt", (int)getpid());
    snprintf(map, sizeof map, "/tmp/hil-test-halsampler-%d.map", (int)getpid());
    struct csv t;
    struct hb_err e;
    char note[400];

    CHECK_CASE("a tagged recording: time from the sample numbers and the period, SI units, "
               "each row its line")
    {
        write_rec(1000, true, -1, 0);
        write_map(map_ok);
        int rc = halsampler_load(&t, rec, map, note, sizeof note, &e);
        CHECK(rc == 0, "%s", e.msg);
        if (rc == 0) {
            int it = csv_col(&t, "t_s"), iu = csv_col(&t, "u_V"), im = csv_col(&t, "x_motor_m"),
                ix = csv_col(&t, "x_table_m");
            CHECK(t.nrows == 1000 && it >= 0 && iu >= 0 && im >= 0 && ix >= 0, "%zu rows",
                  t.nrows);
            CHECK_NEAR(csv_at(&t, 10, it), 10 * 0.0002, 1e-12);
            CHECK_NEAR(csv_at(&t, 10, iu), 0.51, 1e-9);
            CHECK_NEAR(csv_at(&t, 10, im), 0.0751, 1e-12);
            CHECK_NEAR(csv_at(&t, 10, ix), 0.075099, 1e-12);
            CHECK(t.line[10] == 11 && !note[0], "line %d, note '%s'", t.line[10], note);
            double step;
            CHECK(csv_uniform(&t, it, &step, &e) == 0, "%s", e.msg);
            csv_free(&t);
        }
    }

    CHECK_CASE("an overrun is an error naming the line, or with overrun = skip the longest "
               "stretch without one is kept and the note says what was dropped")
    {
        write_rec(1000, true, 300, 7);
        write_map(map_ok);
        int rc = halsampler_load(&t, rec, map, note, sizeof note, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, ":302:") && strstr(e.msg, "overrun = skip"), "rc %d: %s",
              rc, e.msg);
        char skip[600];
        snprintf(skip, sizeof skip, "%s", map_ok);
        char *p = strstr(skip, "tagged = on\n");
        memmove(p + strlen("tagged = on\noverrun = skip\n"), p + strlen("tagged = on\n"),
                strlen(p + strlen("tagged = on\n")) + 1);
        memcpy(p, "tagged = on\noverrun = skip\n", strlen("tagged = on\noverrun = skip\n"));
        write_map(skip);
        rc = halsampler_load(&t, rec, map, note, sizeof note, &e);
        CHECK(rc == 0 && t.nrows == 700 && strstr(note, "dropped 300 samples"), "rc %d rows %zu: %s %s",
              rc, t.nrows, e.msg, note);
        if (rc == 0) {
            /* The stretch after the gap: its time carries the lost samples. */
            CHECK_NEAR(csv_at(&t, 0, csv_col(&t, "t_s")), 307 * 0.0002, 1e-12);
            csv_free(&t);
        }
        /* Without tags the overrun line alone marks the gap. */
        write_rec(1000, false, 500, 3);
        write_map("[halsampler]\nperiod_s = 0.001\n[u_V]\ncolumn = 1\n[x_motor_m]\ncolumn = 2\n"
                  "unit = mm\n");
        rc = halsampler_load(&t, rec, map, note, sizeof note, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, ":502:"), "rc %d: %s", rc, e.msg);
    }

    CHECK_CASE("what is wrong with a recording or a map is named")
    {
        write_rec(100, true, -1, 0);
        FILE *f = fopen(rec, "a");
        fprintf(f, "100 0.5 nan-ish 75.0 \n");
        fclose(f);
        write_map(map_ok);
        int rc = halsampler_load(&t, rec, map, note, sizeof note, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, ":101: column 3"), "%s", e.msg);
        static const struct {
            const char *map, *says;
        } bad[] = {
            {"[u_V]\ncolumn = 2\n[x_motor_m]\ncolumn = 3\n", "period_s"},
            {"[halsampler]\nperiod_s = 0.0002\ntagged = on\n[u_V]\ncolumn = 1\n"
             "[x_motor_m]\ncolumn = 3\n", "not the sample number"},
            {"[halsampler]\nperiod_s = 0.0002\n[u_V]\ncolumn = 2\n[x_motor_m]\ncolumn = 3\n"
             "unit = furlong\n", "m, mm, um or in"},
            {"[halsampler]\nperiod_s = 0.0002\n[x_motor_m]\ncolumn = 3\n", "[u_V] column is required"},
            {"[halsampler]\nperiod_s = 0.0002\n[u_V]\ncolumn = 2\n[x_motor_m]\ncolumn = 9\n",
             "puts x_motor_m in column 9"},
            {"[halsampler]\nperiod_s = 0.0002\noverrun = ignore\n[u_V]\ncolumn = 2\n"
             "[x_motor_m]\ncolumn = 3\n", "expected error or skip"},
        };
        write_rec(100, true, -1, 0);
        for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
            write_map(bad[i].map);
            rc = halsampler_load(&t, rec, map, note, sizeof note, &e);
            CHECK(rc < 0 && strstr(e.msg, bad[i].says), "map %zu: rc %d: %s", i, rc, e.msg);
        }
    }
    unlink(rec);
    unlink(map);
    return check_done();
}
