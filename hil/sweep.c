/* hil sweep: run a scenario once per value of one key and overlay the results (the
 * paper's Fig. 6: step responses for several gain sets).
 *
 *   hil sweep scenarios/paper/fig6-step.ini --vary controller.kp=70.63,150,250,400
 *
 * Each run goes to DIR/<key>=<value>/ (a normal run directory); DIR/sweep.json lists
 * each value with its summary, DIR/overlay.png overlays the controller's position
 * (relative to where it started) and DIR/overlay_fe.png the following errors. */
#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/cliopt.h"
#include "hil/commands.h"
#include "rundir/outdir.h"
#include "plot/plot.h"
#include "runlog/runlog.h"

#define MAX_VALUES 16

static int sweep_runs(const char *scen, const char *dir, const char *key, char *const *v,
                      int nv, char *const *sets, int nsets, const char *instance);

static void usage(FILE *f)
{
    fprintf(f, "usage: hil sweep SCENARIO.ini --vary sec.key=v1,v2,... [--out DIR] [--set sec.key=val]...\n"
               "  runs the scenario once per value (each into DIR/<key>=<value>/), writes\n"
               "  DIR/sweep.json and the overlays DIR/overlay.png, DIR/overlay_fe.png\n"
               "  (default DIR: runs/sweep-<scenario name>)\n");
}

/* A --vary value as JSON: a number when the whole text is one (finite), else the
 * text as a string ("semi", "full": bare, they would not be JSON). */
static json_t *value_json(const char *v)
{
    char *end;
    double x = strtod(v, &end);
    if (end != v && !*end && isfinite(x))
        return json_real(x);
    return json_string(v);
}

int hil_cmd_sweep(int argc, char **argv)
{
    const char *vary = NULL, *out = NULL, *instance = "hil";
    char *setv[30];
    struct cliopt_list sets = {setv, 0, 30};
    const struct cliopt opts[] = {{"vary", 'v', CLIOPT_STR, &vary, NULL, NULL},
                                  {"out", 'o', CLIOPT_STR, &out, NULL, NULL},
                                  {"set", 'S', CLIOPT_CALL, NULL, cliopt_append, &sets},
                                  {"instance", 'i', CLIOPT_STR, &instance, NULL, NULL},
                                  {0}};
    int first = cliopt_parse("hil sweep", argc, argv, opts, usage);
    if (first < 0)
        return first == CLIOPT_HELP ? 0 : 1;
    if (first != argc - 1 || !vary) {
        fprintf(stderr, "hil sweep: expected SCENARIO.ini and --vary sec.key=v1,v2,...\n");
        usage(stderr);
        return 1;
    }
    const char *scen = argv[first];
    const char *eq = strchr(vary, '=');
    if (!eq || eq == vary || !eq[1]) {
        fprintf(stderr, "hil sweep: --vary %s: expected sec.key=v1,v2,...\n", vary);
        return 1;
    }
    char key[128], vals[1024];
    if ((size_t)(eq - vary) >= sizeof key || strlen(eq + 1) >= sizeof vals) {
        fprintf(stderr, "hil sweep: --vary %s: too long\n", vary);
        return 1;
    }
    snprintf(key, sizeof key, "%.*s", (int)(eq - vary), vary);
    snprintf(vals, sizeof vals, "%s", eq + 1);
    /* Split on every comma (strtok would merge ",,," into no value at all, and the
     * sweep then read its first run's log from an uninitialised slot). Each value names
     * a run directory DIR/<key>=<value>: it must not be empty, repeat, or leave DIR. */
    char *v[MAX_VALUES];
    int nv = 0;
    for (char *t = vals, *comma;; t = comma + 1) {
        comma = strchr(t, ',');
        if (comma)
            *comma = 0;
        if (nv == MAX_VALUES) {
            fprintf(stderr, "hil sweep: --vary %s: at most %d values\n", key, MAX_VALUES);
            return 1;
        }
        if (!*t) {
            fprintf(stderr, "hil sweep: --vary %s: value %d is empty (expected v1,v2,...)\n",
                    vary, nv + 1);
            return 1;
        }
        /* Letters, digits and . _ + - : only: no '/' (out of DIR), no quote (the
         * gnuplot script quotes it), not only dots. */
        if (strspn(t, "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._+-:") !=
                strlen(t) ||
            strspn(t, ".") == strlen(t)) {
            fprintf(stderr,
                    "hil sweep: --vary %s: value '%s' cannot name a run directory (letters, "
                    "digits and . _ + - : only, not only dots)\n",
                    vary, t);
            return 1;
        }
        for (int i = 0; i < nv; i++)
            if (!strcmp(v[i], t)) {
                fprintf(stderr, "hil sweep: --vary %s: value '%s' is given twice\n", vary, t);
                return 1;
            }
        v[nv++] = t;
        if (!comma)
            break;
    }
    if (strspn(key, "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-") !=
        strlen(key)) {
        fprintf(stderr, "hil sweep: --vary %s: a key is section.key (letters, digits, . _ -)\n",
                vary);
        return 1;
    }
    char dir[1024];
    if (out)
        snprintf(dir, sizeof dir, "%s", out);
    else {
        const char *b = strrchr(scen, '/');
        b = b ? b + 1 : scen;
        snprintf(dir, sizeof dir, "runs/sweep-%.*s", (int)strcspn(b, "."), b);
    }
    /* The sweep's directory is its own while it runs, as a run directory is
     * (rundir/outdir.h); each run below claims its own directory inside it. */
    static const char *const outputs[] = {"sweep.json", "overlay.dat", "overlay.png",
                                          "overlay_fe.png", NULL};
    const char *inputs[] = {scen, NULL};
    struct outdir od;
    struct hb_err e;
    if (strlen(dir) + strlen(key) + 40 > OUTDIR_MAX) {
        fprintf(stderr, "hil sweep: --out %s: too long for the run directories inside it\n",
                dir);
        return 1;
    }
    if (outdir_claim(&od, dir, "sweep", inputs, outputs, &e) < 0) {
        fprintf(stderr, "hil sweep: %s\n", e.msg);
        return 1;
    }
    int ret = sweep_runs(scen, dir, key, v, nv, sets.v, sets.n, instance);
    outdir_release(&od);
    return ret;
}

/* A sweep as it runs: the scenario, once for each value of one key, each run in its own
 * directory. */
struct sweep {
    const char *scen, *dir, *key, *instance;
    char *const *v; /* the values, nv of them */
    int nv;
    char *const *sets; /* the --set, nsets of them */
    int nsets;
    char runs[MAX_VALUES][1200]; /* DIR/<key>=<value> */
};

/* The run of value i: hil run (quiet) into its directory. Returns 0 or -1 (printed). */
static int run_value(struct sweep *s, int i)
{
    snprintf(s->runs[i], sizeof s->runs[i], "%s/%s=%s", s->dir, s->key, s->v[i]);
    char set[300];
    snprintf(set, sizeof set, "%s=%s", s->key, s->v[i]);
    char *av[80];
    int ac = 0;
    av[ac++] = "run";
    av[ac++] = (char *)s->scen;
    av[ac++] = "--out";
    av[ac++] = s->runs[i];
    av[ac++] = "--instance";
    av[ac++] = (char *)s->instance;
    av[ac++] = "--quiet";
    av[ac++] = "--set";
    av[ac++] = set;
    for (int j = 0; j < s->nsets; j++) {
        av[ac++] = "--set";
        av[ac++] = s->sets[j];
    }
    av[ac] = NULL;
    printf("== %s = %s\n", s->key, s->v[i]);
    fflush(stdout);
    if (hil_cmd_run(ac, av) != 0) {
        fprintf(stderr, "hil sweep: the run with %s failed\n", set);
        return -1;
    }
    return 0;
}

/* The summary.json keys that sweep.json and the table show. */
static const char *const summary_keys[] = {
    "fe_peak_um",     "fe_rms_um", "table_err_peak_um", "step.rise_ms", "step.overshoot_pct",
    "step.settle_ms", NULL};

/* Value i's summary.json (read with jansson): its metrics as a row of arr and as a line
 * of the table. Returns 0 or -1 (printed). */
static int summary_row(const struct sweep *s, int i, json_t *arr)
{
    char sp[1300];
    snprintf(sp, sizeof sp, "%.1200s/summary.json", s->runs[i]);
    json_error_t jerr;
    json_t *sum = json_load_file(sp, JSON_REJECT_DUPLICATES, &jerr);
    if (!sum) {
        fprintf(stderr, "hil sweep: %s: %s (line %d)\n", sp, jerr.text, jerr.line);
        return -1;
    }
    json_t *row = json_object();
    json_object_set_new(row, "value", value_json(s->v[i]));
    char cell[6][32];
    for (int k = 0; summary_keys[k]; k++) {
        json_t *x = json_object_get(sum, summary_keys[k]);
        json_object_set(row, summary_keys[k], json_is_number(x) ? x : json_null());
        if (json_is_number(x))
            snprintf(cell[k], sizeof cell[k], "%.4g", json_number_value(x));
        else
            snprintf(cell[k], sizeof cell[k], "-");
    }
    json_array_append_new(arr, row);
    json_decref(sum);
    printf("%-14s %10s %10s %10s %12s %10s\n", s->v[i], cell[3], cell[4], cell[5], cell[0],
           cell[1]);
    return 0;
}

/* Writes root as DIR/sweep.json. Returns 0 or -1 (printed). */
static int write_sweep_json(const struct sweep *s, json_t *root)
{
    char path[1300];
    snprintf(path, sizeof path, "%s/sweep.json", s->dir);
    struct hb_err e;
    FILE *jf = outdir_fopen(s->dir, "sweep.json", &e);
    int jrc = -1;
    if (jf) {
        jrc =
            json_dumpf(root, jf, JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(9));
        if (fputc('\n', jf) == EOF)
            jrc = -1;
        if (outdir_fclose(jf, s->dir, "sweep.json", &e) < 0)
            jrc = -1;
    }
    if (jrc < 0) {
        fprintf(stderr, "hil sweep: %s: cannot write\n", path);
        return -1;
    }
    return 0;
}

/* sweep.json (the scenario, the key and each value with its summary's metrics) and the
 * same as a table on stdout. Returns 0 or -1 (printed). */
static int sweep_json(const struct sweep *s)
{
    json_t *root = json_pack("{s:s, s:s, s:[]}", "scenario", s->scen, "key", s->key, "runs");
    json_t *arr = root ? json_object_get(root, "runs") : NULL;
    if (!arr) {
        fprintf(stderr, "hil sweep: out of memory (or a name that is not UTF-8)\n");
        json_decref(root);
        return -1;
    }
    printf("\n%-14s %10s %10s %10s %12s %10s\n", s->key, "rise ms", "overshoot%", "settle ms",
           "fe_peak um", "fe_rms um");
    for (int i = 0; i < s->nv; i++)
        if (summary_row(s, i, arr) < 0) {
            json_decref(root);
            return -1;
        }
    int rc = write_sweep_json(s, root);
    json_decref(root);
    return rc;
}

/* Where a run's controller started: the trajectory's origin at the frame it enabled the
 * drive (0 when it never did). */
static double start_of(const struct runlog *l)
{
    const hil_ctrl_t *cc = runlog_ctrl(l);
    for (size_t t = 0; t < l->n[HIL_MSG_CTRL]; t++)
        if (cc[t].enabled)
            return cc[t].x_ref_m;
    return 0;
}

/* Overlay data, DIR/overlay.dat: time and each run's position (relative to where it
 * started) and following error, at most about 20000 lines of the runs' common length.
 * Returns 0, or -1 when a run.lcm cannot be read (printed); a file that cannot be
 * written is said and left out. */
static int write_overlay(const struct sweep *s)
{
    struct hb_err e;
    FILE *df = outdir_fopen(s->dir, "overlay.dat", &e);
    struct runlog l[MAX_VALUES];
    size_t nmin = SIZE_MAX;
    double frame_s = 1e-4;
    for (int i = 0; i < s->nv; i++) {
        char lp[1300];
        snprintf(lp, sizeof lp, "%.1200s/run.lcm", s->runs[i]);
        if (runlog_load(&l[i], lp, &e) < 0) {
            fprintf(stderr, "hil sweep: %s\n", e.msg);
            return -1;
        }
        if (l[i].n[HIL_MSG_CTRL] < nmin)
            nmin = l[i].n[HIL_MSG_CTRL];
        if (l[i].have_bench)
            frame_s = 1.0 / l[i].bench.frame_hz;
    }
    double origin[MAX_VALUES];
    for (int i = 0; i < s->nv; i++)
        origin[i] = start_of(&l[i]);
    size_t step = nmin > 20000 ? nmin / 20000 : 1;
    for (size_t t = 0; df && t < nmin; t += step) {
        fprintf(df, "%.6f", runlog_ctrl(&l[0])[t].tick * frame_s);
        for (int i = 0; i < s->nv; i++) {
            const hil_ctrl_t *cc = runlog_ctrl(&l[i]);
            if (cc[t].enabled)
                fprintf(df, " %.4f %.4f", (cc[t].pos_fb_m - origin[i]) * 1e6, cc[t].fe_m * 1e6);
            else
                fprintf(df, " nan nan");
        }
        fprintf(df, "\n");
    }
    if (df && outdir_fclose(df, s->dir, "overlay.dat", &e) < 0)
        fprintf(stderr, "hil sweep: %s\n", e.msg);
    for (int i = 0; i < s->nv; i++)
        runlog_free(&l[i]);
    return 0;
}

/* The overlays of overlay.dat: overlay.png the positions, overlay_fe.png the following
 * errors, a line for each value. A plot that fails is said, not an error. */
static void plot_overlay(const struct sweep *s)
{
    char script[8192];
    plot_sweep_script(s->key, s->v, s->nv, script, sizeof script);
    struct hb_err e;
    if (plot_gnuplot(s->dir, script, &e) < 0)
        fprintf(stderr, "hil sweep: plots: %s\n", e.msg);
}

/* The runs, sweep.json, the overlays. Returns the exit code. */
static int sweep_runs(const char *scen, const char *dir, const char *key, char *const *v,
                      int nv, char *const *sets, int nsets, const char *instance)
{
    struct sweep s = {.scen = scen,
                      .dir = dir,
                      .key = key,
                      .instance = instance,
                      .v = v,
                      .nv = nv,
                      .sets = sets,
                      .nsets = nsets};
    for (int i = 0; i < nv; i++)
        if (run_value(&s, i) < 0)
            return 1;
    if (sweep_json(&s) < 0 || write_overlay(&s) < 0)
        return 1;
    plot_overlay(&s);
    printf("\nsweep: %s/sweep.json, %s/overlay.png, %s/overlay_fe.png\n", dir, dir, dir);
    return 0;
}

int plot_sweep_script(const char *key, char *const *v, int nv, char *script, size_t size)
{
    /* noenhanced: the key and values are names (plant.mass_kg), printed as written */
    int off = snprintf(
        script, size,
        "if (strstrt(GPVAL_TERMINALS, 'pngcairo') > 0) { set terminal pngcairo "
        "size 1000,600 } else { set terminal png size 1000,600 }\n"
        "set termoption noenhanced\n"
        "set datafile missing 'nan'\nset grid\nset xlabel 'time (s)'\nset key bottom right\n"
        "set output 'overlay.png'\nset ylabel 'position from start (um)'\n"
        "set title 'Response for %s'\nplot ",
        key);
    for (int i = 0; i < nv && off >= 0 && (size_t)off < size; i++)
        off +=
            snprintf(script + off, size - (size_t)off, "%s'overlay.dat' u 1:%d w l t '%s = %s'",
                     i ? ", " : "", 2 + 2 * i, key, v[i]);
    if (off >= 0 && (size_t)off < size)
        off += snprintf(script + off, size - (size_t)off,
                        "\nset output 'overlay_fe.png'\nset ylabel 'following error (um)'\n"
                        "set key top right\nplot ");
    for (int i = 0; i < nv && off >= 0 && (size_t)off < size; i++)
        off +=
            snprintf(script + off, size - (size_t)off, "%s'overlay.dat' u 1:%d w l t '%s = %s'",
                     i ? ", " : "", 3 + 2 * i, key, v[i]);
    if (off >= 0 && (size_t)off < size)
        off += snprintf(script + off, size - (size_t)off, "\n");
    return off;
}
