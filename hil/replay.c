/* hil replay: drive the plant offline, in one process and as fast as it goes, with
 * the logged drive commands of a run (or the command column of a CSV), and report
 * how far the replayed states are from the logged (or measured) ones. With the run's
 * own parameters the answer is exactly zero: the model is deterministic and the log
 * holds the commands bit for bit. */
#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "common/cliopt.h"
#include "common/csv.h"
#include "common/halsampler.h"
#include "common/infile.h"
#include "hil/commands.h"
#include "rundir/outdir.h"
#include "runlog/runlog.h"
#include "plant/plant.h"
#include "scenario/scenario.h"

static void usage(FILE *f)
{
    fprintf(
        f,
        "usage: hil replay RUN.lcm|COMMANDS.csv [--params P.ini] [--set plant.KEY=VAL]... "
        "--out DIR\n"
        "       hil replay RECORDING --map MAP.ini [...] --out DIR\n\n"
        "  RUN.lcm       a run log: its drive commands are replayed and the states\n"
        "                compared with the logged ones (parameters: --params, else the\n"
        "                run's scenario.ini beside the log, else params/paper.ini)\n"
        "  COMMANDS.csv  header t_s,u_V (uniform sampling; optional x_motor_m and\n"
        "                x_table_m are compared); states written to DIR/states.csv\n"
        "                in the same convention (row k: the command applied from t_s,\n"
        "                the state at t_s), so states.csv can be fed back or to doctor\n"
        "  --map MAP     the input is a LinuxCNC halsampler(1) recording; MAP (INI) says\n"
        "                what its columns are (docs/linuxcnc.md, \"halsampler\")\n"
        "  --params P    plant parameters\n"
        "  --set plant.KEY=V\n"
        "                override a parameter, as hil run does (e.g. --set plant.mass_kg=80)\n"
        "  --plant-hz N  integration rate for CSV input (default 80000; 100 .. 10^7)\n"
        "  --partial     a log cut short or corrupt: replay the whole events before that\n"
        "                point (else it is an error)\n"
        "  --out DIR     output directory (required)\n");
}

struct diff {
    double x_table, x_motor, v;
    long long worst_tick;
};

static void track(struct diff *d, long long tick, double dt, double dm, double dv)
{
    dt = fabs(dt);
    if (dt > d->x_table) {
        d->x_table = dt;
        d->worst_tick = tick;
    }
    if (fabs(dm) > d->x_motor)
        d->x_motor = fabs(dm);
    if (fabs(dv) > d->v)
        d->v = fabs(dv);
}

/* Why the replayed state o is not a state (a command such as u_V = 1e308, or
 * parameters that make the model diverge), or NULL. Counts saturate at INT64_MIN/MAX
 * when the position is not finite or beyond any encoder (plant/model.c count_floor). */
static const char *insane(const struct plant_out *o, char *buf, size_t len)
{
    static const char *const names[] = {"x_table_m", "x_motor_m",    "v_mps", "a_mps2",
                                        "f_drive_n", "f_friction_n", "defl_m"};
    const double v[] = {o->x_table_m, o->x_motor_m,    o->v_mps, o->a_mps2,
                        o->f_drive_n, o->f_friction_n, o->defl_m};
    for (int i = 0; i < 7; i++)
        if (!isfinite(v[i])) {
            snprintf(buf, len, "%s = %g", names[i], v[i]);
            return buf;
        }
    if (o->motor_counts == INT64_MIN || o->motor_counts == INT64_MAX ||
        o->scale_counts == INT64_MIN || o->scale_counts == INT64_MAX) {
        snprintf(buf, len, "encoder counts beyond int64 (x_motor_m = %g)", o->x_motor_m);
        return buf;
    }
    return NULL;
}

/* %.17g: every double reads back as itself, so states.csv replays exactly. */
static void write_row(FILE *f, double t, double u, const struct plant_out *o)
{
    fprintf(f, "%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%lld,%lld\n", t, u,
            o->x_table_m, o->x_motor_m, o->v_mps, o->a_mps2, o->f_drive_n, o->f_friction_n,
            o->defl_m, (long long)o->motor_counts, (long long)o->scale_counts);
}

static const char *const header =
    "t_s,u_V,x_table_m,x_motor_m,v_mps,a_mps2,f_drive_n,f_friction_n,defl_m,motor_counts,"
    "scale_counts\n";

/* The run's parameters: --params, else scenario.ini beside the log, else the paper. */
static int run_params(const char *log, const char *params, struct conf *sets,
                      struct plant_params *p, char *used, size_t usedlen, struct hb_err *e)
{
    int rc;
    if (params) {
        snprintf(used, usedlen, "%s", params);
        rc = plant_params_load(p, params, e);
        return rc == 0 && sets->n ? plant_params_apply(p, sets, "plant", e) : rc;
    }
    /* The run's own scenario.ini: its [plant] section, then the --set overrides. */
    char sc[1024];
    const char *slash = strrchr(log, '/');
    snprintf(sc, sizeof sc, "%.*sscenario.ini", slash ? (int)(slash - log + 1) : 0, log);
    struct conf c;
    if (conf_load(&c, sc, e) == 0) {
        snprintf(used, usedlen, "%s [plant]", sc);
        rc = scenario_plant_params(&c, sets, p, e);
        conf_free(&c);
        return rc;
    }
    snprintf(used, usedlen, "params/paper.ini");
    rc = plant_params_load(p, "params/paper.ini", e);
    return rc == 0 && sets->n ? plant_params_apply(p, sets, "plant", e) : rc;
}

static int replay_log(const char *path, const char *params, struct conf *sets, const char *out,
                      bool partial)
{
    struct hb_err e = {0};
    struct runlog l;
    if (runlog_load_flags(&l, path, partial ? RUNLOG_PARTIAL : 0, &e) < 0) {
        fprintf(stderr, "hil replay: %s\n", e.msg);
        return 1;
    }
    if (l.note[0])
        fprintf(stderr, "hil replay: warning: %s\n", l.note);
    if (l.naxes > 1)
        fprintf(stderr, "hil replay: note: the log has %d axes; this reads the first (channels "
                        "cmd, drive, state, fb, ctrl), not %s's\n",
                l.naxes, l.ax[1].name);
    int ret = 1;
    FILE *f = NULL;
    static struct plant pl;
    struct plant_params p;
    char used[1100], csvpath[1200];
    /* runlog checked the bench record: the rates are in range and plant_hz is a
     * multiple of frame_hz, so the substeps below are a small positive integer. */
    if (run_params(path, params, sets, &p, used, sizeof used, &e) < 0 ||
        conf_unused(sets, &e) < 0 || plant_params_plausible(&p, &e) < 0 ||
        plant_init(&pl, &p, 1.0 / l.bench.plant_hz, &e) < 0) {
        fprintf(stderr, "hil replay: %s\n", e.msg);
        goto out;
    }
    size_t nd = l.n[HIL_MSG_DRIVE], ns = l.n[HIL_MSG_STATE];
    const hil_drive_t *d = runlog_drive(&l);
    const hil_state_t *s = runlog_state(&l);
    if (!nd) {
        fprintf(stderr, "hil replay: %s: no drive commands in the log\n", path);
        goto out;
    }
    snprintf(csvpath, sizeof csvpath, "%s/replay.csv", out);
    f = outdir_fopen(out, "replay.csv", &e);
    if (!f) {
        fprintf(stderr, "hil replay: %s\n", e.msg);
        goto out;
    }
    fprintf(f, "%s", header);
    int substeps = l.bench.plant_hz / l.bench.frame_hz;
    double frame_s = 1.0 / l.bench.frame_hz;
    struct diff df = {0, 0, 0, -1};
    size_t j = 0, compared = 0;
    int64_t expect = d[0].tick;
    long long gaps = 0;
    for (size_t i = 0; i < nd; i++) {
        if (d[i].tick != expect)
            gaps++; /* a realtime run's tap lost samples: the replay cannot be exact */
        expect = d[i].tick + 1;
        struct plant_out o;
        plant_frame(&pl, d[i].u_v, d[i].enable, substeps, &o);
        char why[160];
        if (insane(&o, why, sizeof why)) {
            fprintf(stderr,
                    "hil replay: %s: tick %lld: the replayed state is not a state (%s) after "
                    "u_v = %g with %s\n",
                    path, (long long)d[i].tick, why, d[i].u_v, used);
            goto out;
        }
        write_row(f, (d[i].tick + 1) * frame_s, d[i].u_v, &o);
        while (j < ns && s[j].tick < d[i].tick)
            j++;
        if (j < ns && s[j].tick == d[i].tick) {
            track(&df, d[i].tick, o.x_table_m - s[j].x_table_m, o.x_motor_m - s[j].x_motor_m,
                  o.v_mps - s[j].v_mps);
            compared++;
        }
    }
    int wrc = outdir_fclose(f, out, "replay.csv", &e);
    f = NULL;
    if (wrc < 0) {
        fprintf(stderr, "hil replay: %s\n", e.msg);
        goto out;
    }
    char jpath[1200];
    snprintf(jpath, sizeof jpath, "%s/replay.json", out);
    json_t *jo =
        json_pack("{s:s, s:s, s:I, s:I, s:I, s:f, s:f, s:f, s:I}", "input", path, "params",
                  used, "frames", (json_int_t)nd, "compared", (json_int_t)compared, "gaps",
                  (json_int_t)gaps, "max_diff_x_table_m", df.x_table, "max_diff_x_motor_m",
                  df.x_motor, "max_diff_v_mps", df.v, "worst_tick", (json_int_t)df.worst_tick);
    FILE *jf = jo ? outdir_fopen(out, "replay.json", &e) : NULL;
    bool werr = !jf;
    if (jf) {
        werr = json_dumpf(jo, jf,
                          JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(17)) < 0 ||
               fputc('\n', jf) == EOF;
        werr |= outdir_fclose(jf, out, "replay.json", &e) < 0;
    }
    json_decref(jo);
    if (werr) {
        fprintf(stderr, "hil replay: %s: cannot write\n", jpath);
        goto out;
    }
    printf("replayed %zu frames of %s with %s\n", nd, path, used);
    printf("largest difference from the logged states: x_table %.3g m, x_motor %.3g m, "
           "v %.3g m/s (%zu states compared%s)\n",
           df.x_table, df.x_motor, df.v, compared,
           gaps ? ", the log has gaps: realtime losses" : "");
    printf("states: %s\n", csvpath);
    ret = 0;
out:
    /* A replay that stopped part-way leaves no replay.csv that could pass for its
     * result. */
    if (f) {
        fclose(f);
        unlink(csvpath);
    }
    runlog_free(&l);
    return ret;
}

static int replay_csv(const char *path, const char *map, const char *params, struct conf *sets,
                      double plant_hz, const char *out)
{
    struct hb_err e = {0};
    struct csv t;
    char note[400] = "";
    if ((map ? halsampler_load(&t, path, map, note, sizeof note, &e) : csv_load(&t, path, &e)) < 0 ||
        csv_require(&t, (const char *[]){"t_s", "u_V", NULL}, &e) < 0) {
        fprintf(stderr, "hil replay: %s\n", e.msg);
        return 1;
    }
    if (note[0])
        fprintf(stderr, "hil replay: warning: %s\n", note);
    int ret = 1;
    FILE *f = NULL;
    char csvpath[1200];
    int it = csv_col(&t, "t_s"), iu = csv_col(&t, "u_V");
    int im = csv_col(&t, "x_motor_m"), ix = csv_col(&t, "x_table_m");
    double step;
    struct plant_params p;
    static struct plant pl;
    if (csv_uniform(&t, it, &step, &e) < 0) {
        fprintf(stderr, "hil replay: %s\n", e.msg);
        goto out;
    }
    double sub = plant_hz * step;
    /* At most 10^6 substeps a sample: beyond, the row count times the substeps is a
     * loop of hours (and no int holds it). */
    if (fabs(sub - round(sub)) > 1e-6 || round(sub) < 1 || round(sub) > 1e6) {
        fprintf(stderr,
                "hil replay: %s: sample period %.9g s is not a whole number (1 .. 10^6) of "
                "plant steps at %.9g Hz (--plant-hz)\n",
                path, step, plant_hz);
        goto out;
    }
    const char *pp = params ? params : "params/paper.ini";
    if (plant_params_load(&p, pp, &e) < 0 ||
        (sets->n && plant_params_apply(&p, sets, "plant", &e) < 0) ||
        conf_unused(sets, &e) < 0 || plant_params_plausible(&p, &e) < 0 ||
        plant_init(&pl, &p, 1.0 / plant_hz, &e) < 0) {
        fprintf(stderr, "hil replay: %s\n", e.msg);
        goto out;
    }
    snprintf(csvpath, sizeof csvpath, "%s/states.csv", out);
    f = outdir_fopen(out, "states.csv", &e);
    if (!f) {
        fprintf(stderr, "hil replay: %s\n", e.msg);
        goto out;
    }
    fprintf(f, "%s", header);
    struct diff df = {0, 0, 0, -1};
    /* Row r holds the command applied from t_s for one sample period and the positions
     * measured at t_s: compare the state before applying the command. */
    struct plant_out o;
    plant_frame(&pl, 0, false, 0, &o);
    for (size_t r = 0; r < t.nrows; r++) {
        if (im >= 0 && ix >= 0)
            track(&df, (long long)r, o.x_table_m - csv_at(&t, r, ix),
                  o.x_motor_m - csv_at(&t, r, im), 0);
        double u = csv_at(&t, r, iu);
        write_row(f, csv_at(&t, r, it), u, &o);
        plant_frame(&pl, u, true, (int)round(sub), &o);
        char why[160];
        if (insane(&o, why, sizeof why)) {
            fprintf(stderr,
                    "hil replay: %s:%d (row %zu): u_V = %g drives the model to a state that is "
                    "not one (%s) by the next row\n",
                    path, t.line[r], r, u, why);
            goto out;
        }
    }
    int wrc = outdir_fclose(f, out, "states.csv", &e);
    f = NULL;
    if (wrc < 0) {
        fprintf(stderr, "hil replay: %s\n", e.msg);
        goto out;
    }
    printf("replayed %zu samples of %s (%.9g s each, %d plant steps) with %s\n", t.nrows, path,
           step, (int)round(sub), pp);
    if (im >= 0 && ix >= 0)
        printf("largest difference from the measured positions: x_table %.3g m (row %lld), "
               "x_motor %.3g m\n",
               df.x_table, df.worst_tick, df.x_motor);
    printf("states: %s\n", csvpath);
    ret = 0;
out:
    /* A replay that stopped part-way leaves no states.csv that could pass for its
     * result. */
    if (f) {
        fclose(f);
        unlink(csvpath);
    }
    csv_free(&t);
    return ret;
}

/* --set plant.KEY=VALUE into the conf at arg. */
static int take_set(void *arg, const char *v, char *err, size_t errlen)
{
    struct hb_err e;
    int rc = hil_plant_set(arg, v, &e);
    if (rc < 0) {
        /* cliopt names the option and its value already. */
        char own[512];
        snprintf(own, sizeof own, "--set %s: ", v);
        const char *m = strncmp(e.msg, own, strlen(own)) ? e.msg : e.msg + strlen(own);
        snprintf(err, errlen, "%s", m);
    }
    return rc;
}

/* --plant-hz: the rates hil run accepts ([bench] plant_hz). */
static int take_plant_hz(void *arg, const char *v, char *err, size_t errlen)
{
    char *end;
    double hz = strtod(v, &end);
    if (*end || !(hz >= 100 && hz <= 1e7)) {
        snprintf(err, errlen, "expected a rate of 100 .. 10^7 Hz");
        return -EINVAL;
    }
    *(double *)arg = hz;
    return 0;
}

int hil_cmd_replay(int argc, char **argv)
{
    const char *params = NULL, *out = NULL, *map = NULL;
    double plant_hz = 80000;
    bool partial = false;
    struct conf sets;
    conf_init(&sets);
    const struct cliopt opts[] = {{"params", 'p', CLIOPT_STR, &params, NULL, NULL},
                                  {"set", 'S', CLIOPT_CALL, NULL, take_set, &sets},
                                  {"out", 'o', CLIOPT_STR, &out, NULL, NULL},
                                  {"plant-hz", 'z', CLIOPT_CALL, NULL, take_plant_hz, &plant_hz},
                                  {"partial", 'P', CLIOPT_FLAG, &partial, NULL, NULL},
                                  {"map", 'M', CLIOPT_STR, &map, NULL, NULL},
                                  {0}};
    int first = cliopt_parse("hil replay", argc, argv, opts, usage);
    if (first < 0) {
        conf_free(&sets);
        return first == CLIOPT_HELP ? 0 : 1;
    }
    if (first != argc - 1 || !out) {
        fprintf(stderr, "hil replay: %s\n",
                first != argc - 1 ? "expected one input file (RUN.lcm or COMMANDS.csv)"
                                   : "--out DIR is required");
        usage(stderr);
        return 1;
    }
    const char *in = argv[first];
    if (strlen(out) > OUTDIR_MAX) {
        fprintf(stderr, "hil replay: --out is %zu characters long; at most %d\n", strlen(out),
                OUTDIR_MAX);
        conf_free(&sets);
        return 1;
    }
    int rc = outdir_mkdirs(out);
    if (rc < 0) {
        fprintf(stderr, "hil replay: cannot create %s: %s\n", out, strerror(-rc));
        return 1;
    }
    size_t n = strlen(in);
    int ret = map || (n > 4 && !strcmp(in + n - 4, ".csv"))
                  ? replay_csv(in, map, params, &sets, plant_hz, out)
                  : replay_log(in, params, &sets, out, partial);
    conf_free(&sets);
    return ret;
}
