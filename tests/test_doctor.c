/* test_doctor: hil doctor on measured-like data, a representative subset of make
 * doctor-eval's matrices.
 * - From the bench itself (tools/eval/docgen.h, the model the doctor fits): clean data
 *   names nothing; a hidden backlash, scale delay and cogging are named first, fitted
 *   within 10 %, and the gap shrinks at least 5x; a motor-friction effect through the
 *   library; a bench log as input; model.ini loads and replays.
 * - From the independent simulator (tools/eval/indsim.h: LuGre friction, an adaptive
 *   Runge-Kutta integrator, a PID controller; written without reading plant/): a clean
 *   record names nothing although the base leaves a disagreement; a hidden backlash is
 *   named and the gap falls to the clean record's; a base with the compliance's shape
 *   of the wrong sign gets compliance refit; a 1 kHz record with one sensor and jittered
 *   timestamps names a hidden offset force; the one-sensor forms are accepted.
 * - Bad CSVs are errors naming their line: a bad value, a missing column, timestamps
 *   that go back, skip samples or drift; timestamps that only jitter pass.
 * Runs build/bin/hil (HIL_BUILD) from the repository root; scratch files go to
 * $HIL_TEST_OUT (default build/test-out/doctor). doctor.json is read with jansson. */
#include <errno.h>
#include <ftw.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "doctor/doctor.h"
#include "plant/plant.h"
#include "tests/check.h"
#include "tools/eval/cases.h"
#include "tools/eval/docgen.h"
#include "tools/eval/indsim.h"
#include "harness/proc.h"

#include <jansson.h>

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

static int rm_one(const char *path, const struct stat *sb, int flag, struct FTW *ftw)
{
    (void)sb, (void)flag, (void)ftw;
    return remove(path) < 0 ? -1 : 0;
}

/* The scratch directory is this test's alone: what an earlier run left (directories
 * hil doctor refuses as not its own) goes first. */
static void clean_dir(const char *path)
{
    nftw(path, rm_one, 16, FTW_DEPTH | FTW_PHYS);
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

static void write_file(const char *path, const char *text);

/* doctor.json, or NULL. */
static json_t *load_json(const char *path)
{
    json_error_t err;
    return json_load_file(path, 0, &err);
}

/* A number at the top level of doctor.json (NAN: absent or null). */
static double json_num(const char *path, const char *key)
{
    json_t *j = load_json(path);
    json_t *v = j ? json_object_get(j, key) : NULL;
    double x = json_is_number(v) ? json_number_value(v) : NAN;
    json_decref(j);
    return x;
}

/* The effects named in doctor.json's "steps", in order, as "a,b" ("" for none); a refit
 * is marked "effect*". */
static void steps_of(const char *json_path, char *out, size_t n)
{
    out[0] = 0;
    json_t *j = load_json(json_path), *st = j ? json_object_get(j, "steps") : NULL;
    size_t m = 0, i;
    json_t *s;
    json_array_foreach(st, i, s)
    {
        const char *eff = json_string_value(json_object_get(s, "effect"));
        const char *act = json_string_value(json_object_get(s, "action"));
        m += (size_t)snprintf(out + m, m < n ? n - m : 0, "%s%s%s", m ? "," : "",
                              eff ? eff : "?", act && !strcmp(act, "refit") ? "*" : "");
    }
    json_decref(j);
}

/* A number of the first step of doctor.json: key in the step, or a fitted parameter. */
static double step_num(const char *json_path, const char *key)
{
    json_t *j = load_json(json_path);
    json_t *s0 = j ? json_array_get(json_object_get(j, "steps"), 0) : NULL;
    json_t *v = json_object_get(s0, key);
    if (!v)
        v = json_object_get(json_object_get(s0, "params"), key);
    double x = json_is_number(v) ? json_number_value(v) : NAN;
    json_decref(j);
    return x;
}

/* A channel's gap ("motor_um" or "table_um") before or after ("gap_before_channels",
 * "gap_after_channels"). */
static double gap_channel(const char *json_path, const char *which, const char *ch)
{
    json_t *j = load_json(json_path);
    json_t *v = j ? json_object_get(json_object_get(j, which), ch) : NULL;
    double x = json_is_number(v) ? json_number_value(v) : NAN;
    json_decref(j);
    return x;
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
    struct hb_err e = {0};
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
    struct hb_err e = {0};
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
        struct hb_err e = {0};
        CHECK(plant_params_load(&p, ini, &e) == 0, "model.ini: %s", e.msg);
        plant_params_load(&b, "params/paper.ini", &e);
        CHECK(p.backlash == b.backlash && p.cogging == b.cogging && p.mass_kg == b.mass_kg &&
                  p.fc_pos_n == b.fc_pos_n && p.c2_m_per_n == b.c2_m_per_n,
              "model.ini equals the base");
        double g = json_num(json, "gap_before"), fl = json_num(json, "gap_floor");
        CHECK(g <= 2 * fl, "gap %g um at the noise floor %g um", g, fl);
        printf("    clean: gap %.4f um (floor %.4f)\n", g, fl);
    }
    /* Each hidden effect: what the case names, the sets that hide it in the data, the
     * key of model.ini that must recover it and its truth. */
    static const struct {
        const char *what, *name;
        int effect, seed;
        const char *sets[3], *key;
        double truth;
    } hidden[] = {
        {"backlash 4 um", "backlash", DOCTOR_BACKLASH, 2,
         {"plant.backlash=on", "plant.backlash_m=4e-6"}, "backlash_m", 4e-6},
        {"feedback delay 1 ms", "delay", DOCTOR_FEEDBACK_DELAY, 3,
         {"plant.feedback_delay=on", "plant.scale_delay_s=1e-3"}, "scale_delay_s", 1e-3},
        {"cogging 3 N", "cogging", DOCTOR_COGGING, 4,
         {"plant.cogging=on", "plant.cogging_n=3", "plant.cogging_phase_rad=-1.1"},
         "cogging_n", 3},
    };
    for (size_t k = 0; k < sizeof hidden / sizeof hidden[0]; k++)
        CHECK_CASE("hidden %s: named first, within 10 %%, gap 5x smaller", hidden[k].what)
        {
            doccase_clean(&c, (uint64_t)hidden[k].seed);
            snprintf(c.name, sizeof c.name, "%s", hidden[k].name);
            c.effect = hidden[k].effect;
            c.nsets = 0;
            for (int i = 0; i < 3 && hidden[k].sets[i]; i++)
                snprintf(c.sets[c.nsets++], sizeof c.sets[0], "%s", hidden[k].sets[i]);
            check_named(&c, hidden[k].key, hidden[k].truth);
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
        struct hb_err e = {0};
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
                         "tools/eval/excite.ini",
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

/* hil doctor on the CSV path against the paper's params, output to dir; its exit status,
 * what it printed in out. */
static int doctor_csv(char *path, char *dir, char *out, size_t len)
{
    char *argv[] = {g_hil,   "doctor", "--data", path, "--params", "params/paper.ini",
                    "--out", dir,      NULL};
    return proc_run(argv, out, len, 30);
}

/* A CSV of 2000 rows 0.1 ms apart, standing still, whose row bad is written with the
 * format bad_fmt instead (of the timestamp). */
static void write_rows(const char *path, int bad, const char *bad_fmt)
{
    FILE *f = fopen(path, "w");
    fprintf(f, "t_s,u_V,x_motor_m,x_table_m\n");
    for (int k = 0; k < 2000; k++)
        fprintf(f, k == bad ? bad_fmt : "%.4f,0.1,0.075,0.075\n", k * 1e-4);
    fclose(f);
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
        int st = doctor_csv(path, dir, out, sizeof out);
        char want[700];
        snprintf(want, sizeof want, "%s:7", path);
        CHECK(st == 1 && strstr(out, want), "exit %d, want '%s' in: %s", st, want, out);
    }
    CHECK_CASE("missing column: the error names it and the header's line")
    {
        snprintf(path, sizeof path, "%s/nocol.csv", g_out);
        write_file(path, "# measured\nt_s,x_motor_m,x_table_m\n0,0.075,0.075\n0.0001,0.075,0.075\n");
        int st = doctor_csv(path, dir, out, sizeof out);
        CHECK(st == 1 && strstr(out, "nocol.csv:2: missing column 'u_V'"), "exit %d: %s", st,
              out);
    }
    /* The timestamps of "good" are k * 1e-4 s; line L holds row L - 2. */
    struct {
        const char *name, *want;
        int line;    /* the line the error must name */
        double dt_s; /* what is added to the timestamp of lines >= line (NaN: swap) */
    } ts[] = {
        {"timestamps that go back: the error names the line", "does not increase", 101, NAN},
        {"a gap of lost samples: the error names the line", "a gap", 1201, 5e-4},
        {"timestamps that drift off the grid: the error names the first line", "off the",
         0, 0},
    };
    for (int c = 0; c < 3; c++) {
        CHECK_CASE("%s", ts[c].name)
        {
            snprintf(path, sizeof path, "%s/ts%d.csv", g_out, c);
            FILE *f = fopen(path, "w");
            fprintf(f, "t_s,u_V,x_motor_m,x_table_m\n");
            int first_bad = -1;
            for (int k = 0; k < 2000; k++) {
                int line = k + 2;
                double t = k * 1e-4;
                if (c == 0 && line == ts[c].line)
                    t = (k - 1) * 1e-4; /* equals the row before */
                if (c == 1 && line >= ts[c].line)
                    t += ts[c].dt_s;
                if (c == 2 && k >= 1000) {
                    /* the clock runs 0.1 % fast from row 1000: off the line through all
                     * rows by more than 0.1 periods somewhere after row 1000 */
                    t += (k - 1000) * 1e-7;
                }
                fprintf(f, "%.10f,0.1,0.075,0.075\n", t);
            }
            fclose(f);
            /* drift: the first line farther than 0.1 periods from the least-squares line */
            if (c == 2) {
                double sk = 0, st2 = 0, skk = 0, skt = 0, n = 2000;
                for (int k = 0; k < 2000; k++) {
                    double t = k * 1e-4 + (k >= 1000 ? (k - 1000) * 1e-7 : 0);
                    sk += k, st2 += t;
                }
                double km = sk / n, tm = st2 / n;
                for (int k = 0; k < 2000; k++) {
                    double t = k * 1e-4 + (k >= 1000 ? (k - 1000) * 1e-7 : 0);
                    skk += (k - km) * (k - km), skt += (k - km) * (t - tm);
                }
                double h = skt / skk, a0 = tm - h * km;
                for (int k = 0; k < 2000 && first_bad < 0; k++) {
                    double t = k * 1e-4 + (k >= 1000 ? (k - 1000) * 1e-7 : 0);
                    if (fabs(t - (a0 + h * k)) / h > 0.1)
                        first_bad = k + 2;
                }
                ts[c].line = first_bad;
            }
            int st = doctor_csv(path, dir, out, sizeof out);
            char want[700];
            snprintf(want, sizeof want, "%s:%d:", path, ts[c].line);
            CHECK(ts[c].line > 0 && st == 1 && strstr(out, want) && strstr(out, ts[c].want),
                  "exit %d, want '%s' and '%s' in: %s", st, want, ts[c].want, out);
        }
    }
    CHECK_CASE("timestamps that jitter about the grid pass the sampling check")
    {
        /* +-4 % of a period, uniform, no drift: the check passes, and what fails then is
         * the lack of motion of this record, a later test */
        snprintf(path, sizeof path, "%s/jitter.csv", g_out);
        FILE *f = fopen(path, "w");
        fprintf(f, "t_s,u_V,x_motor_m,x_table_m\n");
        uint64_t r = 12345;
        for (int k = 0; k < 2000; k++) {
            r = r * 6364136223846793005ull + 1442695040888963407ull;
            double j = ((double)(r >> 11) / 9007199254740992.0 - 0.5) * 0.08e-4;
            fprintf(f, "%.10f,0.1,0.075,0.075\n", k * 1e-4 + j);
        }
        fclose(f);
        int st = doctor_csv(path, dir, out, sizeof out);
        CHECK(st == 1 && !strstr(out, "sampling") && !strstr(out, "gap") &&
                  strstr(out, "windows"),
              "exit %d: %s", st, out);
    }
    /* One row of 2000 written badly: the line and column the error must name, and a
     * word it must say besides (NULL: none). */
    static const struct {
        const char *title, *file, *fmt, *at, *also;
        int row;
    } rows[] = {
        {"a table column empty on some rows only is an error naming the line", "halfempty",
         "%.4f,0.1,0.075,\n", ":702: column x_table_m is empty", NULL, 700},
        {"a value that is not plausible is an error naming the line and column", "huge",
         "%.4f,1e308,0.075,0.075\n", ":902: column u_V", "plausible", 900},
    };
    for (int c = 0; c < 2; c++)
        CHECK_CASE("%s", rows[c].title)
        {
            snprintf(path, sizeof path, "%s/%s.csv", g_out, rows[c].file);
            write_rows(path, rows[c].row, rows[c].fmt);
            int st = doctor_csv(path, dir, out, sizeof out);
            char want[700];
            snprintf(want, sizeof want, "%s%s", path, rows[c].at);
            CHECK(st == 1 && strstr(out, want) && (!rows[c].also || strstr(out, rows[c].also)),
                  "exit %d, want '%s' in: %s", st, want, out);
        }
    CHECK_CASE("too short, or no motion: an error that says so")
    {
        snprintf(path, sizeof path, "%s/short.csv", g_out);
        write_file(path,
                   "t_s,u_V,x_motor_m,x_table_m\n0,0,0.075,0.075\n0.0001,0,0.075,0.075\n");
        int st = doctor_csv(path, dir, out, sizeof out);
        CHECK(st == 1 && strstr(out, "at least"), "exit %d: %s", st, out);
        snprintf(path, sizeof path, "%s/still.csv", g_out);
        write_file(path, good); /* 0.2 s standing still */
        st = doctor_csv(path, dir, out, sizeof out);
        CHECK(st == 1 && strstr(out, "windows"), "exit %d: %s", st, out);
    }
    free(good);
}


/* ---------------------------------------------------------------------------------- */
/* Records of the independent simulator                                               */
/* ---------------------------------------------------------------------------------- */

/* Writes an indsim record to DIR/NAME.csv; sets are bare params keys. Returns 0 or -1
 * with the message in out. */
static int indsim_record(const char *name, struct indsim_opts *o, char *csv, size_t cl,
                         char *out, size_t ol)
{
    snprintf(csv, cl, "%s/%s.csv", g_out, name);
    struct hb_err e = {0};
    if (indsim_run(o, csv, &e) < 0) {
        snprintf(out, ol, "indsim: %s", e.msg);
        return -1;
    }
    return 0;
}

static int doctor_on(const char *csv, const char *base, const char *name, char *json,
                     size_t jl, char *out, size_t ol)
{
    char dir[600];
    snprintf(dir, sizeof dir, "%s/%s", g_out, name);
    snprintf(json, jl, "%s/doctor.json", dir);
    char *argv[] = {g_hil, "doctor", "--data", (char *)csv, "--params", (char *)base,
                    "--out", dir,    NULL};
    return proc_run(argv, out, ol, 300);
}

static void test_indsim(void)
{
    char csv[600], json[700], out[16384], steps[200];
    double clean_gap = NAN;
    CHECK_CASE("independent simulator, clean: the base leaves a disagreement, nothing named")
    {
        struct indsim_opts o = indsim_defaults();
        o.duration_s = 10;
        int st = indsim_record("ind-clean", &o, csv, sizeof csv, out, sizeof out);
        st = st ? st : doctor_on(csv, "params/paper.ini", "ind-clean", json, sizeof json, out,
                                 sizeof out);
        CHECK(st == 0, "exit %d:\n%s", st, out);
        steps_of(json, steps, sizeof steps);
        CHECK(!steps[0], "steps '%s'\n%s", steps, out);
        clean_gap = json_num(json, "gap_before");
        double fl = json_num(json, "gap_floor");
        /* LuGre's pre-sliding and frictional lag at the reversals, which the vocabulary
         * lacks: well above the noise */
        CHECK(clean_gap > 20 * fl, "gap %g um, floor %g um", clean_gap, fl);
        CHECK(strstr(out, "unexplained (motor channel)"), "reported as unexplained:\n%s", out);
        printf("    independent clean: gap %.4g um unexplained (floor %.3g um)\n", clean_gap, fl);
    }
    CHECK_CASE("independent simulator, backlash 5 um: named first, the gap down to the "
               "clean record's")
    {
        struct indsim_opts o = indsim_defaults();
        o.duration_s = 10;
        o.sets[o.nsets++] = "backlash=on";
        o.sets[o.nsets++] = "backlash_m=5e-6";
        int st = indsim_record("ind-backlash", &o, csv, sizeof csv, out, sizeof out);
        st = st ? st : doctor_on(csv, "params/paper.ini", "ind-backlash", json, sizeof json,
                                 out, sizeof out);
        CHECK(st == 0, "exit %d:\n%s", st, out);
        steps_of(json, steps, sizeof steps);
        CHECK(!strcmp(steps, "backlash"), "steps '%s'\n%s", steps, out);
        double b = step_num(json, "backlash_m"), g = json_num(json, "gap_after");
        CHECK(fabs(b - 5e-6) <= 0.5e-6, "backlash_m %g (truth 5e-6)", b);
        /* the same noise and controller as the clean record (seed 1): after the step
         * the gap is that record's, within 25 % */
        CHECK(g <= 1.25 * clean_gap, "gap after %g um, clean record %g um", g, clean_gap);
        printf("    independent backlash: backlash_m %.4g, gap %.4g um (clean %.4g)\n", b, g,
               clean_gap);
    }
    CHECK_CASE("independent simulator, compliance of the wrong sign: refit, the table "
               "channel's gap 5x smaller")
    {
        /* reciprocating moves over 100 mm: the compliance's shape along the screw shows */
        struct indsim_opts o = indsim_defaults();
        o.duration_s = 10;
        o.profile = INDSIM_PROFILE_TRAPEZOID;
        o.distance_m = 0.1;
        o.speeds_mps[0] = 0.005, o.speeds_mps[1] = 0.02, o.speeds_mps[2] = 0.05;
        o.nspeeds = 3;
        char base[600];
        snprintf(base, sizeof base, "%s/c1-flipped.ini", g_out);
        write_file(base, "[deflection]\nc1_per_n = 8.644e-8\n"); /* the paper: -8.644e-8 */
        int st = indsim_record("ind-wide", &o, csv, sizeof csv, out, sizeof out);
        st = st ? st : doctor_on(csv, base, "ind-refit", json, sizeof json, out, sizeof out);
        CHECK(st == 0, "exit %d:\n%s", st, out);
        steps_of(json, steps, sizeof steps);
        CHECK(!strncmp(steps, "compliance*", 11), "steps '%s' (compliance refit first)\n%s",
              steps, out);
        double t0 = gap_channel(json, "gap_before_channels", "table_um");
        double t1 = gap_channel(json, "gap_after_channels", "table_um");
        double c1 = step_num(json, "c1_per_n");
        CHECK(t0 >= 5 * t1, "table gap %g -> %g um", t0, t1);
        CHECK(c1 < 0 && fabs(c1 + 8.644e-8) <= 0.1 * 8.644e-8, "c1_per_n %g (truth -8.644e-8)",
              c1);
        printf("    refit: compliance c1_per_n %.4g, table gap %.4g -> %.4g um\n", c1, t0, t1);
    }
    CHECK_CASE("independent simulator, 1 kHz, one sensor, jittered timestamps: a hidden "
               "offset force named")
    {
        struct indsim_opts o = indsim_defaults();
        o.duration_s = 10;
        o.rate_hz = 1000;
        o.seed = 4;
        o.sensors = INDSIM_ONE_NONE;
        o.jitter_ns = 30;
        o.sets[o.nsets++] = "offset_force=on";
        o.sets[o.nsets++] = "offset_force_n=10";
        int st = indsim_record("ind-1khz", &o, csv, sizeof csv, out, sizeof out);
        st = st ? st : doctor_on(csv, "params/paper.ini", "ind-1khz", json, sizeof json, out,
                                 sizeof out);
        CHECK(st == 0, "exit %d:\n%s", st, out);
        steps_of(json, steps, sizeof steps);
        CHECK(!strncmp(steps, "offset_force", 12), "steps '%s'\n%s", steps, out);
        double f = step_num(json, "offset_force_n");
        CHECK(fabs(f - 10) <= 1, "offset_force_n %g (truth 10)", f);
        CHECK(json_num(json, "sensors") == 1 && strstr(out, "one sensor"),
              "one sensor reported:\n%s", out);
        CHECK(fabs(json_num(json, "rate_hz") - 1000) < 1e-3, "rate %g Hz",
              json_num(json, "rate_hz"));
        /* its controller runs at the record's rate: the convention holds */
        json_t *jj = load_json(json);
        CHECK(json_is_false(json_object_get(json_object_get(jj, "aliasing"), "detected")) &&
                  !strstr(out, "not constant over a sample"),
              "not aliased:\n%s", out);
        json_decref(jj);
        char png[700];
        snprintf(png, sizeof png, "%s/ind-1khz/residual_time.png", g_out);
        CHECK(access(png, R_OK) == 0, "%s written", png);
        CHECK(!strstr(out, "Warning"), "gnuplot quiet:\n%s", out);
        printf("    1 kHz one sensor: offset_force_n %.4g\n", f);
    }
    CHECK_CASE("one sensor as an empty x_table_m column, or a copy of x_motor_m: accepted")
    {
        static const enum indsim_sensors kinds[] = {INDSIM_ONE_EMPTY, INDSIM_ONE_EQUAL};
        static const char *why[] = {"x_table_m is empty", "x_table_m equals x_motor_m"};
        for (int i = 0; i < 2; i++) {
            struct indsim_opts o = indsim_defaults();
            o.duration_s = 3;
            o.rate_hz = 1000;
            o.sensors = kinds[i];
            char name[32];
            snprintf(name, sizeof name, "ind-one%d", i);
            int st = indsim_record(name, &o, csv, sizeof csv, out, sizeof out);
            st = st ? st : doctor_on(csv, "params/paper.ini", name, json, sizeof json, out,
                                     sizeof out);
            CHECK(st == 0 && strstr(out, why[i]), "exit %d, want '%s':\n%s", st, why[i], out);
        }
    }
}

/* ---------------------------------------------------------------------------------- */
/* Records that cannot be replayed exactly, or at all                                 */
/* ---------------------------------------------------------------------------------- */

/* Copies the header and every `every`-th data row of src to dst: a DAQ sampling at a
 * fraction of the simulator's rate. Returns 0 or -1. */
static int decimate(const char *src, const char *dst, int every)
{
    FILE *in = fopen(src, "r"), *out = fopen(dst, "w");
    char line[512];
    long k = -1;
    int rc = in && out ? 0 : -1;
    while (rc == 0 && fgets(line, sizeof line, in)) {
        if (k < 0 || k % every == 0)
            fputs(line, out);
        k++;
    }
    if (in)
        fclose(in);
    if (out && fclose(out) != 0)
        rc = -1;
    return rc < 0 || k < 1 ? -1 : 0;
}

/* Whether the array of strings key at doctor.json's top level holds one containing
 * needle. */
static bool json_has_string(const char *path, const char *key, const char *needle)
{
    json_t *j = load_json(path), *v = j ? json_object_get(j, key) : NULL;
    bool found = false;
    size_t i;
    json_t *x;
    json_array_foreach(v, i, x)
    {
        if (json_is_string(x) && strstr(json_string_value(x), needle))
            found = true;
    }
    json_decref(j);
    return found;
}

/* Every step of doctor.json shrinks the gap; returns the number of steps (-1: a step
 * that does not, or no doctor.json). */
static int steps_shrink(const char *path)
{
    json_t *j = load_json(path);
    if (!j)
        return -1;
    double prev = json_number_value(json_object_get(j, "gap_before"));
    json_t *st = json_object_get(j, "steps"), *s;
    size_t i;
    int n = 0;
    json_array_foreach(st, i, s)
    {
        double g = json_number_value(json_object_get(s, "gap_after"));
        if (!(g < prev))
            n = -1000;
        prev = g, n++;
    }
    json_decref(j);
    return n < 0 ? -1 : n;
}

/* hil doctor on data against the paper's params into dir, with one more option and
 * its value, no plots; its exit status, the report in out. */
static int doctor_with(char *data, char *dir, char *opt, char *val, char *out, size_t len)
{
    char *argv[] = {g_hil, "doctor", "--data", data, "--params", "params/paper.ini",
                    "--out", dir,   opt,      val,  "--no-plots", NULL};
    return proc_run(argv, out, len, 300);
}

static void test_aliased(void)
{
    char fast[600], alias[600], json[700], jfast[700], out[16384], dir[600];
    /* The independent simulator with its controller at 2.5 kHz on a 10 kHz clock (the
     * command held for 4 samples), and the same record as a 1 kHz DAQ would take it:
     * every tenth row, so the command changes 2 to 3 times within each sample. */
    struct indsim_opts o = indsim_defaults();
    o.duration_s = 10;
    o.rate_hz = 10000;
    o.ctrl_hz = 2500;
    o.sensors = INDSIM_ONE_NONE;
    int st = indsim_record("ind-fast", &o, fast, sizeof fast, out, sizeof out);
    snprintf(alias, sizeof alias, "%s/ind-alias.csv", g_out);
    if (st == 0 && decimate(fast, alias, 10) < 0)
        st = -1, snprintf(out, sizeof out, "cannot decimate %s into %s", fast, alias);
    int setup = st;
    char report[16384] = "";
    CHECK_CASE("a 2.5 kHz controller recorded at 1 kHz (the independent simulator, every "
               "tenth row): named as aliased in the report and doctor.json; its 10 kHz "
               "record is not")
    {
        CHECK(setup == 0, "setup: %s", out);
        /* 0.15 s windows: the doctor as it once accepted a mass refit on this record
         * that grew the gap from 6.82 to 6.92 um */
        snprintf(dir, sizeof dir, "%s/ind-alias", g_out);
        snprintf(json, sizeof json, "%s/doctor.json", dir);
        st = setup ? setup
                   : doctor_with(alias, dir, "--window-s", "0.15", report, sizeof report);
        CHECK(st == 0, "exit %d:\n%s", st, report);
        CHECK(strstr(report, "warning: the command is not constant over a sample"),
              "the report warns:\n%s", report);
        json_t *j = load_json(json), *a = j ? json_object_get(j, "aliasing") : NULL;
        CHECK(json_is_true(json_object_get(a, "detected")), "aliasing.detected");
        printf("    aliased: lead %.3f +- %.3f over %lld spans\n",
               json_number_value(json_object_get(a, "lead")),
               json_number_value(json_object_get(a, "lead_se")),
               (long long)json_integer_value(json_object_get(a, "spans")));
        json_decref(j);
        CHECK(json_has_string(json, "warnings", "aliased"), "doctor.json's warnings");
        /* the same simulation at its own 10 kHz keeps the convention */
        snprintf(dir, sizeof dir, "%s/ind-fast", g_out);
        snprintf(jfast, sizeof jfast, "%s/doctor.json", dir);
        st = setup ? setup : doctor_with(fast, dir, "--max-steps", "0", out, sizeof out);
        CHECK(st == 0, "exit %d:\n%s", st, out);
        j = load_json(jfast), a = j ? json_object_get(j, "aliasing") : NULL;
        CHECK(json_is_false(json_object_get(a, "detected")), "10 kHz: aliasing.detected %s",
              json_is_true(json_object_get(a, "detected")) ? "true" : "absent");
        json_decref(j);
        CHECK(!strstr(out, "not constant over a sample"), "10 kHz: no warning:\n%s", out);
    }
    CHECK_CASE("a step that would grow the gap is not accepted: the report names the "
               "candidate, the gap before and after, and that it was rejected")
    {
        CHECK(setup == 0, "setup: %s", out);
        CHECK(steps_shrink(json) >= 0, "every accepted step shrinks the gap");
        json_t *j = load_json(json), *scr = j ? json_object_get(j, "screenings") : NULL, *sc;
        size_t i, k;
        int grew = 0;
        json_array_foreach(scr, i, sc)
        {
            json_t *c;
            json_array_foreach(json_object_get(sc, "candidates"), k, c)
            {
                if (!json_is_true(json_object_get(c, "gap_grew")))
                    continue;
                grew++;
                double g0 = json_number_value(json_object_get(c, "gap_before"));
                double g1 = json_number_value(json_object_get(c, "gap_after"));
                const char *eff = json_string_value(json_object_get(c, "effect"));
                const char *v = json_string_value(json_object_get(c, "verdict"));
                CHECK(isfinite(g0) && isfinite(g1) && g1 >= g0, "gap %g -> %g", g0, g1);
                CHECK(v && strstr(v, "a step must shrink the gap"), "verdict: %s", v);
                CHECK(!json_is_true(json_object_get(c, "accepted")), "not accepted");
                char want[200];
                snprintf(want, sizeof want, "step %zu tried: %s", i + 1, eff ? eff : "?");
                CHECK(strstr(report, want), "the report has '%s':\n%s", want, report);
                snprintf(want, sizeof want, "gap %.4f -> %.4f um: rejected", g0, g1);
                CHECK(strstr(report, want), "the report has '%s':\n%s", want, report);
                printf("    rejected: %s, gap %.4f -> %.4f um\n", eff, g0, g1);
            }
        }
        json_decref(j);
        CHECK(grew > 0, "a candidate that would grow the gap was tried (none found):\n%s",
              report);
    }
    CHECK_CASE("library: with every threshold of the evidence off, each accepted step still "
               "shrinks the gap, and the candidates that would grow it are rejected")
    {
        CHECK(setup == 0, "setup: %s", out);
        struct doctor_data d;
        struct plant_params base;
        struct hb_err e = {0};
        int rc = setup ? setup : plant_params_load(&base, "params/paper.ini", &e);
        rc = rc ? rc : doctor_data_load_csv(&d, alias, &e);
        CHECK(rc == 0, "load: %s", e.msg);
        if (rc == 0) {
            struct doctor_opts opt;
            doctor_opts_default(&opt);
            opt.min_dbic = opt.min_share = opt.min_eq_share = opt.min_z = opt.min_z_holdout =
                -INFINITY;
            opt.max_split = INFINITY;
            opt.lookalike_margin = -INFINITY;
            struct doctor_result r;
            rc = doctor_run(&d, &base, &opt, &r, &e);
            CHECK(rc == 0, "doctor_run: %s", e.msg);
            if (rc == 0) {
                double prev = r.gap_before.total_um;
                for (int i = 0; i < r.nsteps; i++) {
                    CHECK(r.steps[i].gap_after.total_um < prev, "step %d: %s, gap %g -> %g",
                          i + 1, doctor_effect_name(r.steps[i].effect), prev,
                          r.steps[i].gap_after.total_um);
                    prev = r.steps[i].gap_after.total_um;
                }
                int grew = 0;
                for (int s = 0; s < r.nscreens; s++)
                    for (int i = 0; i < r.ncand[s]; i++) {
                        const struct doctor_candidate *c = &r.cand[s][i];
                        if (!c->gap_grew)
                            continue;
                        grew++;
                        CHECK(c->gap_after_um >= c->gap_before_um && !c->ev.accepted,
                              "%s: gap %g -> %g, accepted %d", doctor_effect_name(c->effect),
                              c->gap_before_um, c->gap_after_um, c->ev.accepted);
                    }
                CHECK(r.nsteps >= 1 && grew >= 1,
                      "%d steps, %d candidates rejected for the gap", r.nsteps, grew);
                printf("    thresholds off: %d steps, %d candidates rejected for the gap\n",
                       r.nsteps, grew);
                doctor_result_free(&r);
            }
            doctor_data_free(&d);
        }
    }
}

/* Records without motion: nothing can be told apart, and nothing is diagnosed. */
static void test_no_motion(void)
{
    char json[700], out[16384], dir[600];
    int st;
    CHECK_CASE("a record without motion (zero command and positions; a still axis under a "
               "command below break-away): refused as not exciting the model, no doctor.json")
    {
        static const char *const rows[] = {"%.3f,0,0\n", "%.3f,0.3,0.075\n"};
        for (int i = 0; i < 2; i++) {
            char path[600], js[700];
            snprintf(path, sizeof path, "%s/still%d.csv", g_out, i);
            snprintf(dir, sizeof dir, "%s/still%d", g_out, i);
            snprintf(js, sizeof js, "%s/doctor.json", dir);
            FILE *f = fopen(path, "w");
            CHECK(f, "cannot write %s", path);
            if (!f)
                continue;
            fprintf(f, "t_s,u_V,x_motor_m\n");
            for (int k = 0; k < 10000; k++)
                fprintf(f, rows[i], k * 1e-3);
            fclose(f);
            char *argv[] = {g_hil,   "doctor", "--data", path, "--params", "params/paper.ini",
                            "--out", dir,      NULL};
            st = proc_run(argv, out, sizeof out, 60);
            CHECK(st == 1 && strstr(out, "does not excite the model") &&
                      strstr(out, "moves in none of its 100 windows"),
                  "exit %d:\n%s", st, out);
            CHECK(!strstr(out, "nothing is missing"), "no diagnosis:\n%s", out);
            CHECK(access(js, F_OK) != 0, "%s is not written", js);
        }
    }
    CHECK_CASE("a record that moves in fewer windows than the window tests need: 'too little "
               "motion to tell', never 'nothing is missing'")
    {
        /* at rest but for one smooth 2 mm move over 0.4 s, in the middle of 10 s */
        char path[600];
        snprintf(path, sizeof path, "%s/onemove.csv", g_out);
        snprintf(dir, sizeof dir, "%s/onemove", g_out);
        snprintf(json, sizeof json, "%s/doctor.json", dir);
        FILE *f = fopen(path, "w");
        CHECK(f, "cannot write %s", path);
        if (f) {
            fprintf(f, "t_s,u_V,x_motor_m\n");
            for (int k = 0; k < 10000; k++) {
                double t = k * 1e-3, s = fmin(fmax((t - 5) / 0.4, 0), 1);
                double a = s > 0 && s < 1 ? 0.002 * (6 - 12 * s) / 0.16 : 0;
                fprintf(f, "%.4f,%.6f,%.12f\n", t, 0.75 * a + (s > 0 && s < 1 ? 0.62 : 0),
                        0.075 + 0.002 * s * s * (3 - 2 * s));
            }
            fclose(f);
            char *argv[] = {
                g_hil,   "doctor", "--data",     path, "--params", "params/paper.ini",
                "--out", dir,      "--no-plots", NULL};
            st = proc_run(argv, out, sizeof out, 60);
            CHECK(st == 0 && strstr(out, "too little motion to tell") &&
                      !strstr(out, "nothing is missing"),
                  "exit %d:\n%s", st, out);
            json_t *j = load_json(json), *x = j ? json_object_get(j, "excitation") : NULL;
            json_int_t m = json_integer_value(json_object_get(x, "windows_moving"));
            json_int_t need = json_integer_value(json_object_get(x, "windows_moving_needed"));
            CHECK(m >= 1 && m < need && need == 16 &&
                      json_is_false(json_object_get(x, "enough")),
                  "excitation: %lld of %lld", (long long)m, (long long)need);
            CHECK(json_array_size(json_object_get(j, "steps")) == 0, "nothing named");
            json_decref(j);
            CHECK(json_has_string(json, "warnings", "too little motion"), "warned");
        }
    }
}

/* A base whose replay goes non-finite on the record. */
static void test_nonfinite(void)
{
    char json[700], out[16384], dir[600];
    int st;
    CHECK_CASE("a base whose replay is not finite (cogging 1e6 N, 0.5 s windows): refused "
               "naming the record's line and the quantity, no doctor.json")
    {
        /* the replay's sensitivities follow a cogging stiffness of 1.3e8 / s^2 with one Heun
         * step per 1 ms sample: they overflow within a window */
        char one[600];
        struct indsim_opts q = indsim_defaults();
        q.duration_s = 10;
        q.rate_hz = 1000;
        st = indsim_record("ind-1k", &q, one, sizeof one, out, sizeof out);
        CHECK(st == 0, "setup: %s", out);
        snprintf(dir, sizeof dir, "%s/diverge", g_out);
        snprintf(json, sizeof json, "%s/doctor.json", dir);
        char *argv[] = {g_hil,        "doctor",
                        "--data",     one,
                        "--params",   "params/paper.ini",
                        "--out",      dir,
                        "--set",      "plant.cogging=on",
                        "--set",      "plant.cogging_n=1e6",
                        "--window-s", "0.5",
                        NULL};
        st = st ? st : proc_run(argv, out, sizeof out, 120);
        char want[700];
        snprintf(want, sizeof want, "%s:", one);
        const char *at = strstr(out, want);
        long line = at ? strtol(at + strlen(want), NULL, 10) : -1;
        CHECK(st == 1 && at && line >= 2 && line <= 10001 &&
                  strstr(out, "the replay is not finite") && strstr(out, "u_V = ") &&
                  strstr(out, "sensitivity") && strstr(out, "inf"),
              "exit %d, line %ld:\n%s", st, line, out);
        CHECK(access(json, F_OK) != 0, "%s is not written", json);
        CHECK(!strstr(out, "gap (RMS"), "no gap reported:\n%s", out);
    }
}

int main(void)
{
    const char *env = getenv("HIL_TEST_OUT");
    if (env && *env)
        snprintf(g_out, sizeof g_out, "%s", env);
    clean_dir(g_out);
    mkdir_p(g_out);
    proc_bin("hil", g_hil, sizeof g_hil);
    test_errors();
    test_cases();
    test_library();
    test_log();
    test_indsim();
    test_aliased();
    test_nonfinite();
    test_no_motion();
    return check_done();
}
