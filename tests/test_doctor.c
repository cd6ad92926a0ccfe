/* test_doctor: hil doctor on measured-like data from the bench itself (tests/doctor/
 * docgen.h), a representative subset of make doctor-eval's matrix: clean data names
 * nothing; a hidden backlash, scale delay and cogging are named first, fitted within
 * 10 %, and the gap shrinks at least 5x; a motor-friction effect through the library;
 * a bench log as input; model.ini loads and replays; bad CSVs are errors with their
 * line. Runs build/bin/hil (HIL_BUILD) from the repository root; scratch files go to
 * $HIL_TEST_OUT (default build/test-out/doctor). */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "doctor/doctor.h"
#include "plant/plant.h"
#include "tests/check.h"
#include "tests/doctor/cases.h"
#include "tests/doctor/docgen.h"
#include "tests/json.h"
#include "tests/proc.h"

static char g_out[512] = "build/test-out/doctor";
static char g_hil[512];

static void mkdir_p(const char *path)
{
    char tmp[512];
    snprintf(tmp, sizeof tmp, "%s", path);
    for (char *p = tmp + 1; *p; p++)
        if (*p == '/') {
            *p = 0;
            mkdir(tmp, 0777);
            *p = '/';
        }
    mkdir(tmp, 0777);
}

static char *slurp(const char *path)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *b = malloc((size_t)n + 1);
    if (b && fread(b, 1, (size_t)n, f) != (size_t)n)
        n = 0;
    if (b)
        b[n] = 0;
    fclose(f);
    return b;
}

/* The effects named in doctor.json's "steps", in order, as "a,b" ("" for none). */
static void steps_of(const char *json_path, char *out, size_t n)
{
    out[0] = 0;
    char *j = slurp(json_path);
    if (!j)
        return;
    char *s = strstr(j, "\"steps\": [");
    char *end = s ? strstr(s, "\"stop_reason\"") : NULL;
    size_t m = 0;
    for (char *p = s; p && end && (p = strstr(p, "\"effect\": \"")) && p < end; p++) {
        p += strlen("\"effect\": \"");
        char *q = strchr(p, '"');
        if (!q)
            break;
        m += (size_t)snprintf(out + m, m < n ? n - m : 0, "%s%.*s", m ? "," : "", (int)(q - p),
                              p);
    }
    free(j);
}

/* A number in the first step of doctor.json: "key": value after "steps". */
static double step_num(const char *json_path, const char *key)
{
    char *j = slurp(json_path);
    if (!j)
        return NAN;
    char pat[128];
    snprintf(pat, sizeof pat, "\"%s\": ", key);
    char *s = strstr(j, "\"steps\": [");
    char *p = s ? strstr(s, pat) : NULL;
    double v = p ? strtod(p + strlen(pat), NULL) : NAN;
    free(j);
    return v;
}

/* Generates case c into DIR/NAME.csv and runs hil doctor on it into DIR/NAME/. */
static int run_doctor(const struct doccase *c, char *json, size_t jl, char *dir, size_t dl,
                      char *out, size_t ol)
{
    char csv[600];
    snprintf(csv, sizeof csv, "%s/%s.csv", g_out, c->name);
    snprintf(dir, dl, "%s/%s", g_out, c->name);
    snprintf(json, jl, "%s/doctor.json", dir);
    struct docgen_opts g = docgen_defaults();
    char *sets[DOCCASE_MAX_SETS];
    for (int i = 0; i < c->nsets; i++)
        sets[i] = (char *)c->sets[i];
    g.sets = sets, g.nsets = c->nsets, g.seed = c->seed;
    struct hil_err e = {0};
    if (docgen_run(&g, csv, NULL, &e) < 0) {
        snprintf(out, ol, "docgen: %s", e.msg);
        return -1;
    }
    char *argv[] = {g_hil,           "doctor", "--data", csv, "--params",
                    (char *)c->base, "--out",  dir,      NULL};
    return proc_run(argv, out, ol, 120);
}

/* A hidden effect: named first, its parameters within 10 % in model.ini, the gap at
 * least 5x smaller. */
static void check_named(const struct doccase *c, const char *key, double truth)
{
    char json[700], dir[600], out[16384], steps[200];
    int st = run_doctor(c, json, sizeof json, dir, sizeof dir, out, sizeof out);
    CHECK(st == 0, "hil doctor exit %d:\n%s", st, out);
    steps_of(json, steps, sizeof steps);
    const char *want = doctor_effect_name(c->effect);
    CHECK(!strncmp(steps, want, strlen(want)) &&
              (steps[strlen(want)] == 0 || steps[strlen(want)] == ','),
          "named %s first (steps: '%s')\n%s", want, steps, out);
    CHECK(!strcmp(steps, want), "nothing else named (steps: '%s')", steps);
    double ratio = step_num(json, "gap_ratio");
    double before = json_num(json, "gap_before"), after = json_num(json, "gap_after");
    CHECK(ratio >= 5, "gap %g -> %g um: ratio %g < 5", before, after, ratio);
    /* model.ini: the base with the effect, loadable as a params file */
    char ini[700];
    snprintf(ini, sizeof ini, "%s/model.ini", dir);
    struct plant_params p;
    struct hil_err e = {0};
    int rc = plant_params_load(&p, ini, &e);
    CHECK(rc == 0, "model.ini loads: %s", e.msg);
    double v = NAN;
    if (!strcmp(key, "backlash_m"))
        v = p.backlash ? p.backlash_m : 0;
    else if (!strcmp(key, "scale_delay_s"))
        v = p.feedback_delay ? p.scale_delay_s : 0;
    else if (!strcmp(key, "cogging_n"))
        v = p.cogging ? p.cogging_n : 0;
    CHECK(fabs(v - truth) <= 0.10 * truth, "model.ini %s = %g, truth %g (10 %%)", key, v,
          truth);
    char png[700];
    snprintf(png, sizeof png, "%s/residual_time.png", dir);
    CHECK(access(png, R_OK) == 0, "%s written", png);
    snprintf(png, sizeof png, "%s/residual_step1_%s.png", dir, want);
    CHECK(access(png, R_OK) == 0, "%s written", png);
    printf("    %s: gap %.4g -> %.3g um (%.0fx), %s = %.4g (truth %.4g)\n", c->name, before,
           after, ratio, key, v, truth);
}

static void test_cases(void)
{
    struct doccase c;
    CHECK_CASE("clean data: nothing named, steps empty, model.ini is the base")
    {
        doccase_clean(&c, 7);
        char json[700], dir[600], out[16384], steps[200];
        int st = run_doctor(&c, json, sizeof json, dir, sizeof dir, out, sizeof out);
        CHECK(st == 0, "hil doctor exit %d:\n%s", st, out);
        steps_of(json, steps, sizeof steps);
        CHECK(steps[0] == 0, "steps: '%s'\n%s", steps, out);
        char *j = slurp(json);
        CHECK(j && strstr(j, "\"steps\": []"), "doctor.json has \"steps\": []");
        free(j);
        CHECK(strstr(out, "nothing is missing"), "the report says so:\n%s", out);
        char ini[700];
        snprintf(ini, sizeof ini, "%s/model.ini", dir);
        struct plant_params p, b;
        struct hil_err e = {0};
        CHECK(plant_params_load(&p, ini, &e) == 0, "model.ini: %s", e.msg);
        plant_params_load(&b, "params/paper.ini", &e);
        CHECK(p.backlash == b.backlash && p.cogging == b.cogging && p.mass_kg == b.mass_kg &&
                  p.fc_pos_n == b.fc_pos_n && p.c2_m_per_n == b.c2_m_per_n,
              "model.ini equals the base");
        double g = json_num(json, "gap_before"), fl = json_num(json, "gap_floor");
        CHECK(g <= 2 * fl, "gap %g um at the noise floor %g um", g, fl);
        printf("    clean: gap %.4f um (floor %.4f)\n", g, fl);
    }
    CHECK_CASE("hidden backlash 4 um: named first, within 10 %%, gap 5x smaller")
    {
        doccase_clean(&c, 2);
        snprintf(c.name, sizeof c.name, "backlash");
        c.effect = DOCTOR_BACKLASH;
        c.nsets = 2;
        snprintf(c.sets[0], sizeof c.sets[0], "plant.backlash=on");
        snprintf(c.sets[1], sizeof c.sets[1], "plant.backlash_m=4e-6");
        check_named(&c, "backlash_m", 4e-6);
    }
    CHECK_CASE("hidden feedback delay 1 ms: named first, within 10 %%, gap 5x smaller")
    {
        doccase_clean(&c, 3);
        snprintf(c.name, sizeof c.name, "delay");
        c.effect = DOCTOR_FEEDBACK_DELAY;
        c.nsets = 2;
        snprintf(c.sets[0], sizeof c.sets[0], "plant.feedback_delay=on");
        snprintf(c.sets[1], sizeof c.sets[1], "plant.scale_delay_s=1e-3");
        check_named(&c, "scale_delay_s", 1e-3);
    }
    CHECK_CASE("hidden cogging 3 N: named first, within 10 %%, gap 5x smaller")
    {
        doccase_clean(&c, 4);
        snprintf(c.name, sizeof c.name, "cogging");
        c.effect = DOCTOR_COGGING;
        c.nsets = 3;
        snprintf(c.sets[0], sizeof c.sets[0], "plant.cogging=on");
        snprintf(c.sets[1], sizeof c.sets[1], "plant.cogging_n=3");
        snprintf(c.sets[2], sizeof c.sets[2], "plant.cogging_phase_rad=-1.1");
        check_named(&c, "cogging_n", 3);
    }
}

/* Through the library: the Stribeck effect missing from the base (its evaluation case
 * at the paper's magnitude), the friction parameters recovered. */
static void test_library(void)
{
    CHECK_CASE("library: a hidden Stribeck effect, Fs and vs recovered within 10 %%")
    {
        struct doccase c;
        doccase_single(&c, DOCTOR_STRIBECK, 0, 5);
        char csv[600];
        snprintf(csv, sizeof csv, "%s/%s.csv", g_out, c.name);
        struct docgen_opts g = docgen_defaults();
        char *sets[DOCCASE_MAX_SETS];
        for (int i = 0; i < c.nsets; i++)
            sets[i] = c.sets[i];
        g.sets = sets, g.nsets = c.nsets, g.seed = c.seed;
        struct hil_err e = {0};
        struct plant_params truth, base;
        struct doctor_data d;
        struct doctor_result r;
        int rc =
            docgen_run(&g, csv, &truth, &e) < 0 ? -1 : plant_params_load(&base, c.base, &e);
        CHECK(rc == 0, "setup: %s", e.msg);
        rc = rc ? rc : doctor_data_load_csv(&d, csv, &e);
        CHECK(rc == 0, "load: %s", e.msg);
        struct doctor_opts o;
        doctor_opts_default(&o);
        if (rc == 0) {
            rc = doctor_run(&d, &base, &o, &r, &e);
            CHECK(rc == 0, "doctor_run: %s", e.msg);
            if (rc == 0) {
                CHECK(r.nsteps >= 1 && r.steps[0].effect == DOCTOR_STRIBECK, "named %s first",
                      r.nsteps ? doctor_effect_name(r.steps[0].effect) : "nothing");
                const struct plant_params *m = &r.model;
                CHECK(m->stribeck, "stribeck on in the model");
                double e1 = fabs(m->fs_pos_n - truth.fs_pos_n) / truth.fs_pos_n;
                double e2 = fabs(m->fs_neg_n - truth.fs_neg_n) / fabs(truth.fs_neg_n);
                double e3 = fabs(m->vs_pos_mps - truth.vs_pos_mps) / truth.vs_pos_mps;
                double e4 = fabs(m->vs_neg_mps - truth.vs_neg_mps) / fabs(truth.vs_neg_mps);
                CHECK(fmax(fmax(e1, e2), fmax(e3, e4)) <= 0.10,
                      "Fs %g/%g (%g/%g), vs %g/%g (%g/%g)", m->fs_pos_n, m->fs_neg_n,
                      truth.fs_pos_n, truth.fs_neg_n, m->vs_pos_mps, m->vs_neg_mps,
                      truth.vs_pos_mps, truth.vs_neg_mps);
                CHECK(r.runtime_s < 30, "analysed in %.1f s (target 30 s)", r.runtime_s);
                printf("    stribeck: Fs %.4g/%.4g N, vs %.4g/%.4g mm/s; %.1f s\n", m->fs_pos_n,
                       m->fs_neg_n, m->vs_pos_mps * 1e3, m->vs_neg_mps * 1e3, r.runtime_s);
                doctor_result_free(&r);
            }
            doctor_data_free(&d);
        }
        remove(csv);
    }
}

/* A bench log as input: hil run with a hidden backlash, hil doctor on its run.lcm; then
 * the model.ini it wrote drives hil replay. */
static void test_log(void)
{
    CHECK_CASE("bench log: hil run with a backlash, hil doctor on run.lcm names it")
    {
        char run[600], doc[600], out[16384], lcm[700], json[700];
        snprintf(run, sizeof run, "%s/run", g_out);
        snprintf(doc, sizeof doc, "%s/run-doctor", g_out);
        snprintf(lcm, sizeof lcm, "%s/run.lcm", run);
        snprintf(json, sizeof json, "%s/doctor.json", doc);
        char *rargv[] = {g_hil,
                         "run",
                         "tests/doctor/excite.ini",
                         "--out",
                         run,
                         "--set",
                         "bench.duration_s=2",
                         "--set",
                         "plant.backlash=on",
                         "--set",
                         "plant.backlash_m=3e-6",
                         NULL};
        int st = proc_run(rargv, out, sizeof out, 120);
        CHECK(st == 0, "hil run exit %d:\n%s", st, out);
        char *dargv[] = {g_hil,   "doctor", "--data",     lcm, "--params", "params/paper.ini",
                         "--out", doc,      "--no-plots", NULL};
        st = proc_run(dargv, out, sizeof out, 120);
        CHECK(st == 0, "hil doctor exit %d:\n%s", st, out);
        char steps[200];
        steps_of(json, steps, sizeof steps);
        CHECK(!strcmp(steps, "backlash"), "steps '%s'\n%s", steps, out);
        double b = step_num(json, "backlash_m");
        CHECK(fabs(b - 3e-6) <= 0.3e-6, "backlash_m %g (truth 3e-6)", b);
        /* model.ini replays (hil replay --params) */
        char ini[700], rep[700];
        snprintf(ini, sizeof ini, "%s/model.ini", doc);
        snprintf(rep, sizeof rep, "%s/replay", g_out);
        char *pargv[] = {g_hil, "replay", lcm, "--params", ini, "--out", rep, NULL};
        st = proc_run(pargv, out, sizeof out, 60);
        CHECK(st == 0 && strstr(out, "largest difference"),
              "hil replay --params model.ini exit "
              "%d:\n%s",
              st, out);
        printf("    log: backlash_m = %.4g m\n", b);
    }
}

static void write_file(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    if (f) {
        fputs(text, f);
        fclose(f);
    }
}

/* Bad CSVs: errors naming file:line and the column. */
static void test_errors(void)
{
    char path[600], out[4096], dir[600];
    snprintf(dir, sizeof dir, "%s/err", g_out);
    /* A valid header and enough rows, then the fault. */
    char *good = malloc(200000);
    size_t m = (size_t)sprintf(good, "t_s,u_V,x_motor_m,x_table_m\n");
    for (int k = 0; k < 2000; k++)
        m += (size_t)sprintf(good + m, "%.4f,0.1,0.075,0.075\n", k * 1e-4);
    CHECK_CASE("bad row: the error names file:line and the column")
    {
        snprintf(path, sizeof path, "%s/badrow.csv", g_out);
        char *t = strdup(good);
        char *l = t;
        for (int i = 0; i < 6; i++)
            l = strchr(l, '\n') + 1; /* line 7 */
        memcpy(l + 7, "xyz", 3);     /* "0.0005,xyz..." */
        write_file(path, t);
        free(t);
        char *argv[] = {g_hil,   "doctor", "--data", path, "--params", "params/paper.ini",
                        "--out", dir,      NULL};
        int st = proc_run(argv, out, sizeof out, 30);
        char want[700];
        snprintf(want, sizeof want, "%s:7", path);
        CHECK(st == 1 && strstr(out, want), "exit %d, want '%s' in: %s", st, want, out);
    }
    CHECK_CASE("missing column: the error names it and the header's line")
    {
        snprintf(path, sizeof path, "%s/nocol.csv", g_out);
        write_file(path, "# measured\nt_s,u_V,x_motor_m\n0,0,0.075\n0.0001,0,0.075\n");
        char *argv[] = {g_hil,   "doctor", "--data", path, "--params", "params/paper.ini",
                        "--out", dir,      NULL};
        int st = proc_run(argv, out, sizeof out, 30);
        CHECK(st == 1 && strstr(out, "nocol.csv:2: missing column 'x_table_m'"), "exit %d: %s",
              st, out);
    }
    CHECK_CASE("non-uniform sampling: the error names the line")
    {
        snprintf(path, sizeof path, "%s/jump.csv", g_out);
        char *t = strdup(good);
        char *l = t;
        for (int i = 0; i < 100; i++)
            l = strchr(l, '\n') + 1; /* line 101: t = 0.0099 -> 0.0199 */
        l[3] = '1';
        write_file(path, t);
        free(t);
        char *argv[] = {g_hil,   "doctor", "--data", path, "--params", "params/paper.ini",
                        "--out", dir,      NULL};
        int st = proc_run(argv, out, sizeof out, 30);
        char want[700];
        snprintf(want, sizeof want, "%s:101", path);
        CHECK(st == 1 && strstr(out, want), "exit %d, want '%s' in: %s", st, want, out);
    }
    CHECK_CASE("too short, or no motion: an error that says so")
    {
        snprintf(path, sizeof path, "%s/short.csv", g_out);
        write_file(path,
                   "t_s,u_V,x_motor_m,x_table_m\n0,0,0.075,0.075\n0.0001,0,0.075,0.075\n");
        char *argv[] = {g_hil,   "doctor", "--data", path, "--params", "params/paper.ini",
                        "--out", dir,      NULL};
        int st = proc_run(argv, out, sizeof out, 30);
        CHECK(st == 1 && strstr(out, "at least"), "exit %d: %s", st, out);
        snprintf(path, sizeof path, "%s/still.csv", g_out);
        write_file(path, good); /* 0.2 s standing still */
        st = proc_run(argv, out, sizeof out, 30);
        CHECK(st == 1 && strstr(out, "windows"), "exit %d: %s", st, out);
    }
    free(good);
}

int main(void)
{
    const char *env = getenv("HIL_TEST_OUT");
    if (env && *env)
        snprintf(g_out, sizeof g_out, "%s", env);
    mkdir_p(g_out);
    proc_bin("hil", g_hil, sizeof g_hil);
    test_errors();
    test_cases();
    test_library();
    test_log();
    return check_done();
}
