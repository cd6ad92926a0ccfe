/* campaign: campaign.csv, campaign.json and the reports (gnuplot plots, tables). */
#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "campaign/campaign.h"
#include "rundir/outdir.h"
#include "plot/plot.h"

/* pngcairo where gnuplot has it, png (libgd) otherwise, as plot/plot.c. */
#define TERM(w, h)                                                                             \
    "if (strstrt(GPVAL_TERMINALS, 'pngcairo') > 0) { set terminal pngcairo size " #w "," #h    \
    " } else { set terminal png size " #w "," #h " }\nset termoption noenhanced\n"

static const char *status_name(enum campaign_status s)
{
    return s == CAMPAIGN_OK ? "ok" : s == CAMPAIGN_FAILED ? "failed" : "todo";
}

void campaign_progress_count(const struct campaign *c, const struct campaign_result *res,
                             struct campaign_progress *p)
{
    p->total = c->ncases;
    p->ok = p->failed = p->todo = 0;
    for (int i = 0; i < c->ncases; i++) {
        if (res[i].status == CAMPAIGN_OK)
            p->ok++;
        else if (res[i].status == CAMPAIGN_FAILED)
            p->failed++;
        else
            p->todo++;
    }
}

/* A metric's text as a number: true 1, false 0, "" NAN. */
static double num_of(const char *t)
{
    if (!t[0])
        return NAN;
    if (!strcmp(t, "true"))
        return 1;
    if (!strcmp(t, "false"))
        return 0;
    char *end;
    double v = strtod(t, &end);
    return *end ? NAN : v;
}

static bool is_number(const char *t, double *v)
{
    char *end;
    if (!t[0])
        return false;
    *v = strtod(t, &end);
    return !*end && isfinite(*v);
}

/* Write path through path.tmp and a rename, so that readers never see half a file;
 * the temporary file is made afresh (outdir_fopen: a link at its name is removed, not
 * written through). */
static FILE *open_tmp(const char *dir, const char *name, char *tmp, size_t len)
{
    char base[96];
    snprintf(base, sizeof base, ".%s.tmp%d", name, (int)getpid());
    snprintf(tmp, len, "%s/%s", dir, base);
    return outdir_fopen(dir, base, NULL);
}

/* A report's file DIR/BASE.EXT, made afresh as open_tmp makes its file; its plot's
 * name DIR/BASE.png is cleared too, as gnuplot opens that name as it finds it. */
static FILE *report_file(const char *dir, const char *base, const char *ext, char *path,
                         size_t len)
{
    char name[128];
    snprintf(name, sizeof name, "%s.png", base);
    snprintf(path, len, "%s/%s", dir, name);
    unlink(path);
    snprintf(name, sizeof name, "%s.%s", base, ext);
    snprintf(path, len, "%s/%s", dir, name);
    return outdir_fopen(dir, name, NULL);
}

static int close_tmp(FILE *f, const char *tmp, const char *dir, const char *name,
                     struct hb_err *e)
{
    char path[1300];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    bool bad = ferror(f);
    if (fclose(f) != 0 || bad || rename(tmp, path) < 0) {
        unlink(tmp);
        return hb_err_set(e, -EIO, "%s: cannot write", path);
    }
    return 0;
}

static void csv_field(FILE *f, const char *s)
{
    if (!strpbrk(s, ",\"\n")) {
        fputs(s, f);
        return;
    }
    fputc('"', f);
    for (; *s; s++) {
        if (*s == '"')
            fputc('"', f);
        fputc(*s == '\n' ? ' ' : *s, f);
    }
    fputc('"', f);
}

int campaign_write_csv(const struct campaign *c, const char *dir,
                       const struct campaign_result *res, struct hb_err *e)
{
    char tmp[1300];
    FILE *f = open_tmp(dir, "campaign.csv", tmp, sizeof tmp);
    if (!f)
        return hb_err_set(e, -errno, "%s/campaign.csv: %s", dir, strerror(errno));
    fputs("case", f);
    for (int j = 0; j < c->ncolumns; j++)
        fprintf(f, ",%s", c->columns[j]);
    for (int m = 0; m < c->nmetrics; m++)
        fprintf(f, ",%s", c->metrics[m]);
    /* The timing columns last, so that comparing runs is `cut` away from them. */
    fputs(",status,attempts,engine,dir,log,error,wall_s,host\n", f);
    for (int i = 0; i < c->ncases; i++) {
        const struct campaign_result *r = &res[i];
        fprintf(f, "%d", i);
        for (int j = 0; j < c->ncolumns; j++) {
            fputc(',', f);
            csv_field(f, c->cases[i].val[j]);
        }
        for (int m = 0; m < c->nmetrics; m++) {
            fputc(',', f);
            csv_field(f, r->status == CAMPAIGN_OK ? r->metric[m] : "");
        }
        char cd[32], wall[32] = "";
        campaign_case_dir(i, cd, sizeof cd);
        if (r->status != CAMPAIGN_TODO && isfinite(r->wall_s))
            snprintf(wall, sizeof wall, "%.3f", r->wall_s);
        fprintf(f, ",%s,%d,%s,%s,", status_name(r->status), r->attempts,
                r->status == CAMPAIGN_TODO ? "" : campaign_engine_name(r->engine), cd);
        csv_field(f, r->log);
        fputc(',', f);
        csv_field(f, r->error);
        fprintf(f, ",%s,", wall);
        csv_field(f, r->host);
        fputc('\n', f);
    }
    return close_tmp(f, tmp, dir, "campaign.csv", e);
}

/* Campaign text as JSON: numbers as numbers (every text here has at most 15
 * significant digits: summary.json's 6, the axes' 10 or 12, so %.15g gives it back
 * exactly), true/false, null for "". */
static json_t *jvalue(const char *t)
{
    double v;
    if (!t[0])
        return json_null();
    if (!strcmp(t, "true"))
        return json_true();
    if (!strcmp(t, "false"))
        return json_false();
    if (is_number(t, &v)) {
        if (!strpbrk(t, ".eEn") && fabs(v) < 9e15)
            return json_integer((json_int_t)v);
        return json_real(v);
    }
    return json_string(t);
}

static json_t *jnum(double v)
{
    return isfinite(v) ? json_real(v) : json_null();
}

int campaign_write_json(const struct campaign *c, const char *dir,
                        const struct campaign_result *res, const struct campaign_progress *p,
                        const struct campaign_finding *fd, int nf, struct hb_err *e)
{
    char now[32];
    time_t t = time(NULL);
    struct tm tm;
    gmtime_r(&t, &tm);
    strftime(now, sizeof now, "%Y-%m-%dT%H:%M:%SZ", &tm);
    json_t *cases = json_array(), *cols = json_array(), *mets = json_array(),
           *finds = json_array();
    for (int j = 0; j < c->ncolumns; j++)
        json_array_append_new(cols, json_string(c->columns[j]));
    for (int m = 0; m < c->nmetrics; m++)
        json_array_append_new(mets, json_string(c->metrics[m]));
    for (int i = 0; i < c->ncases; i++) {
        const struct campaign_result *r = &res[i];
        json_t *vals = json_object(), *ms = json_object();
        for (int j = 0; j < c->ncolumns; j++)
            json_object_set_new(vals, c->columns[j], jvalue(c->cases[i].val[j]));
        for (int m = 0; m < c->nmetrics; m++) {
            /* a string stays one ("1" from a string key is not the number 1) */
            const char *t = r->status == CAMPAIGN_OK ? r->metric[m] : "";
            json_object_set_new(ms, c->metrics[m],
                                t[0] && campaign_summary_type(c->metrics[m]) ==
                                            CAMPAIGN_SUM_STRING
                                    ? json_string(t)
                                    : jvalue(t));
        }
        char cd[32];
        campaign_case_dir(i, cd, sizeof cd);
        json_t *o = json_pack(
            "{s:i,s:o,s:o,s:s,s:i,s:s,s:s}", "case", i, "values", vals, "metrics", ms, "status",
            status_name(r->status), "attempts", r->attempts, "engine",
            r->status == CAMPAIGN_TODO ? "" : campaign_engine_name(r->engine), "dir", cd);
        if (r->status != CAMPAIGN_TODO) {
            json_object_set_new(o, "log", json_string(r->log));
            if (r->error[0])
                json_object_set_new(o, "error", json_string(r->error));
            json_object_set_new(o, "wall_s", jnum(r->wall_s));
            json_object_set_new(o, "host", json_string(r->host));
        }
        json_array_append_new(cases, o);
    }
    static const char *const kinds[] = {"heatmap", "matrix", "histogram", "crossing", "curve"};
    for (int k = 0; k < nf; k++) {
        const struct campaign_finding *x = &fd[k];
        json_t *o = json_pack("{s:s,s:s,s:s,s:s}", "kind", kinds[x->kind], "name", x->name,
                              "text", x->text, "file", x->file);
        if (x->kind == CAMPAIGN_CROSSING) {
            json_object_set_new(o, "first_worse", jnum(x->first));
            json_object_set_new(o, "crossing", jnum(x->cross));
        } else if (x->kind == CAMPAIGN_HISTOGRAM) {
            json_object_set_new(o, "cases", json_integer(x->n));
            json_object_set_new(o, "pass", json_integer(x->pass));
            json_object_set_new(o, "yield", jnum(x->yield));
            json_object_set_new(o, "yield_ci95", json_pack("[o,o]", jnum(x->lo), jnum(x->hi)));
        }
        json_array_append_new(finds, o);
    }
    json_t *prog =
        json_pack("{s:s,s:s,s:s,s:i,s:i,s:i,s:i,s:i,s:o,s:o,s:s}", "state", p->state, "runner",
                  p->runner, "engine", campaign_engine_name(p->engine), "total", p->total, "ok",
                  p->ok, "failed", p->failed, "running", p->running, "todo", p->todo,
                  "elapsed_s", jnum(p->elapsed_s), "eta_s", jnum(p->eta_s), "updated", now);
    json_t *root = json_pack("{s:s,s:s,s:s,s:o,s:o,s:o,s:o,s:o}", "campaign", c->path, "name",
                             c->name, "scenario", c->scenario, "columns", cols, "metrics", mets,
                             "progress", prog, "findings", finds, "cases", cases);
    if (!root)
        return hb_err_set(e, -ENOMEM, "campaign.json: out of memory");
    char tmp[1300];
    FILE *f = open_tmp(dir, "campaign.json", tmp, sizeof tmp);
    if (!f) {
        json_decref(root);
        return hb_err_set(e, -errno, "%s/campaign.json: %s", dir, strerror(errno));
    }
    json_dumpf(root, f, JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(15));
    fputc('\n', f);
    json_decref(root);
    return close_tmp(f, tmp, dir, "campaign.json", e);
}

/* ---- reports ----------------------------------------------------------------------- */

/* The distinct values of column col over the cases, in order of first appearance. */
static int values_of(const struct campaign *c, int col, const char **out, int max)
{
    int n = 0;
    for (int i = 0; i < c->ncases; i++) {
        const char *v = c->cases[i].val[col];
        bool seen = false;
        for (int j = 0; j < n && !seen; j++)
            seen = !strcmp(out[j], v);
        if (!seen && n < max)
            out[n++] = v;
    }
    return n;
}

static int index_of(const char **v, int n, const char *s)
{
    for (int i = 0; i < n; i++)
        if (!strcmp(v[i], s))
            return i;
    return -1;
}

/* A colour range gnuplot accepts also when every value is the same, or none is
 * finite (boxes drawn with boxxyerror: any number of cells, empty ones left out). */
static const char *cbrange(double lo, double hi)
{
    static char buf[128];
    if (!isfinite(lo) || !isfinite(hi))
        return "set cbrange [0:1]\n";
    if (hi <= lo)
        snprintf(buf, sizeof buf, "set cbrange [%.9g:%.9g]\n", lo - fmax(1, fabs(lo) * 0.01),
                 hi + fmax(1, fabs(hi) * 0.01));
    else
        buf[0] = 0;
    return buf;
}

static double metric_num(const struct campaign *c, const struct campaign_result *res, int i,
                         int m)
{
    (void)c;
    return res[i].status == CAMPAIGN_OK ? num_of(res[i].metric[m]) : NAN;
}

/* Text for a gnuplot '...' string (the plots use noenhanced text, so _ is literal):
 * gnuplot has no escape within single quotes, so a ' becomes a typographic one. */
static void gp_str(const char *s, char *out, size_t len)
{
    size_t n = 0;
    for (; *s && n + 4 < len; s++) {
        if (*s == '\'') {
            memcpy(out + n, "\xe2\x80\x99", 3);
            n += 3;
        } else
            out[n++] = *s;
    }
    out[n] = 0;
}

/* "(\"a\" 0, \"b\" 1, ...)": tic labels at indexes, at most about 24 shown. */
static void tics(const char **v, int n, char *out, size_t len)
{
    int every = n > 24 ? (n + 23) / 24 : 1;
    size_t off = (size_t)snprintf(out, len, "(");
    for (int i = 0; i < n && off < len; i += every) {
        char q[128];
        gp_str(v[i], q, sizeof q);
        off += (size_t)snprintf(out + off, len - off, "%s'%s' %d", i ? ", " : "", q, i);
    }
    if (off < len)
        snprintf(out + off, len - off, ")");
}

static int heatmap(const struct campaign *c, const char *dir, const struct campaign_result *res,
                   const struct campaign_report *r, struct campaign_finding *f,
                   struct hb_err *e)
{
    int cx = campaign_column(c, r->x), cy = campaign_column(c, r->y),
        m = campaign_metric(c, r->metric);
    static const char *xv[CAMPAIGN_MAX_VALUES * 4], *yv[CAMPAIGN_MAX_VALUES * 4];
    int nx = values_of(c, cx, xv, CAMPAIGN_MAX_VALUES * 4),
        ny = values_of(c, cy, yv, CAMPAIGN_MAX_VALUES * 4);
    char base[96], path[1300];
    snprintf(base, sizeof base, "heatmap%s%s", r->name[0] ? "-" : "", r->name);
    FILE *fp = report_file(dir, base, "dat", path, sizeof path);
    if (!fp)
        return hb_err_set(e, -errno, "%s: %s", path, strerror(errno));
    double *z = malloc(sizeof *z * (size_t)nx * ny);
    if (!z) {
        fclose(fp);
        return hb_err_set(e, -ENOMEM, "out of memory");
    }
    for (int k = 0; k < nx * ny; k++)
        z[k] = NAN;
    for (int i = 0; i < c->ncases; i++) {
        int a = index_of(xv, nx, c->cases[i].val[cx]),
            b = index_of(yv, ny, c->cases[i].val[cy]);
        z[b * nx + a] = metric_num(c, res, i, m);
    }
    double lo = INFINITY, hi = -INFINITY;
    int ilo = -1, ihi = -1;
    for (int k = 0; k < nx * ny; k++) {
        if (isfinite(z[k]) && z[k] < lo)
            lo = z[k], ilo = k;
        if (isfinite(z[k]) && z[k] > hi)
            hi = z[k], ihi = k;
    }
    /* The label colour of each cell: white on the palette's dark ends, black between. */
    fprintf(fp, "# x index, y index, %s (x = %s, y = %s), label colour\n", r->metric, r->x,
            r->y);
    for (int b = 0; b < ny; b++) {
        for (int a = 0; a < nx; a++) {
            double v = z[b * nx + a], t = hi > lo ? (v - lo) / (hi - lo) : 0.5;
            fprintf(fp, "%d %d %.9g %d\n", a, b, v, t < 0.25 || t > 0.85 ? 0xffffff : 0);
        }
        fputc('\n', fp);
    }
    fclose(fp);
    free(z);
    static char script[16384];
    char xt[4096], yt[4096], xl[200], yl[200], ml[200];
    tics(xv, nx, xt, sizeof xt);
    tics(yv, ny, yt, sizeof yt);
    gp_str(r->x, xl, sizeof xl);
    gp_str(r->y, yl, sizeof yl);
    gp_str(r->metric, ml, sizeof ml);
    int w = nx > 24 ? 1400 : 1100, h = ny > 8 ? 800 : 220 + 90 * ny;
    /* Labels in the cells when they fit. */
    const char *font = nx * ny <= 300 ? (nx > 16 ? ",7" : ",9") : NULL;
    int off = snprintf(
        script, sizeof script,
        "if (strstrt(GPVAL_TERMINALS, 'pngcairo') > 0) { set terminal pngcairo "
        "size %d,%d } else { set terminal png size %d,%d }\nset termoption noenhanced\n"
        "set output '%s.png'\nset datafile missing 'nan'\n"
        "set title '%s over %s and %s'\nset xlabel '%s'\nset ylabel '%s'\n"
        "set cblabel '%s'\nset xtics %s\nset ytics %s\n"
        "set xrange [-0.5:%d.5]\nset yrange [-0.5:%d.5]\nunset key\n"
        "set palette defined (0 '#30123b', 1 '#4686fb', 2 '#1ae4b6', 3 '#a2fc3c', "
        "4 '#fabb39', 5 '#e4460a', 6 '#7a0403')\n"
        "%s"
        "plot '%s.dat' u 1:2:(0.5):(0.5):3 w boxxyerror fs solid 1.0 noborder "
        "lc palette",
        w, h, w, h, base, ml, xl, yl, xl, yl, ml, xt, yt, nx - 1, ny - 1, cbrange(lo, hi),
        base);
    if (font)
        off += snprintf(
            script + off, sizeof script - off,
            ", '' u 1:2:(sprintf('%%.4g', $3)):4 w labels font '%s' tc rgb variable", font);
    snprintf(script + off, sizeof script - off, "\n");
    int rc = plot_gnuplot(dir, script, e);
    if (rc < 0)
        return rc;
    char a[48], b[48];
    snprintf(
        f->text, sizeof f->text,
        "heat map of %s over %s x %s: lowest %s at (%s, %s), highest %s at (%s, %s): %s.png",
        r->metric, r->x, r->y, ilo >= 0 ? campaign_fmt_num(lo, a, sizeof a) : "-",
        ilo >= 0 ? xv[ilo % nx] : "-", ilo >= 0 ? yv[ilo / nx] : "-",
        ihi >= 0 ? campaign_fmt_num(hi, b, sizeof b) : "-", ihi >= 0 ? xv[ihi % nx] : "-",
        ihi >= 0 ? yv[ihi / nx] : "-", base);
    snprintf(f->file, sizeof f->file, "%s.png", base);
    return 0;
}

static int crossing(const struct campaign *c, const char *dir,
                    const struct campaign_result *res, const struct campaign_report *r,
                    struct campaign_finding *f, struct hb_err *e)
{
    int cx = campaign_column(c, r->x), cc = campaign_column(c, r->worse_col),
        m = campaign_metric(c, r->metric);
    static const char *xv[CAMPAIGN_MAX_VALUES * 4];
    int nx = values_of(c, cx, xv, CAMPAIGN_MAX_VALUES * 4);
    double *w = malloc(sizeof *w * nx), *t = malloc(sizeof *t * nx);
    if (!w || !t) {
        free(w);
        free(t);
        return hb_err_set(e, -ENOMEM, "out of memory");
    }
    for (int a = 0; a < nx; a++)
        w[a] = t[a] = NAN;
    for (int i = 0; i < c->ncases; i++) {
        int a = index_of(xv, nx, c->cases[i].val[cx]);
        if (!strcmp(c->cases[i].val[cc], r->worse_val))
            w[a] = metric_num(c, res, i, m);
        else if (!strcmp(c->cases[i].val[cc], r->than_val))
            t[a] = metric_num(c, res, i, m);
    }
    f->first = f->cross = NAN;
    int first = -1, back = -1;
    for (int a = 0; a < nx; a++) {
        if (!isfinite(w[a]) || !isfinite(t[a]))
            continue;
        if (first < 0 && w[a] > t[a])
            first = a;
        else if (first >= 0 && back < 0 && w[a] <= t[a])
            back = a;
    }
    bool numeric = true;
    double xnum[CAMPAIGN_MAX_VALUES * 4];
    for (int a = 0; a < nx; a++)
        numeric &= is_number(xv[a], &xnum[a]);
    if (first >= 0 && numeric) {
        f->first = xnum[first];
        /* Where the difference worse - than changes sign, linearly between the last
         * grid value that was not worse and the first that was. */
        int p = first - 1;
        while (p >= 0 && !(isfinite(w[p]) && isfinite(t[p])))
            p--;
        if (p < 0)
            f->cross = xnum[first];
        else {
            double d0 = w[p] - t[p], d1 = w[first] - t[first];
            f->cross = xnum[p] + (xnum[first] - xnum[p]) * (-d0) / (d1 - d0);
        }
    }
    char base[96], path[1300];
    snprintf(base, sizeof base, "crossing%s%s", r->name[0] ? "-" : "", r->name);
    FILE *fp = report_file(dir, base, "dat", path, sizeof path);
    if (!fp) {
        free(w);
        free(t);
        return hb_err_set(e, -errno, "%s: %s", path, strerror(errno));
    }
    fprintf(fp, "# %s, %s (%s=%s), %s (%s=%s)\n", r->x, r->metric, r->worse_col, r->worse_val,
            r->metric, r->than_col, r->than_val);
    for (int a = 0; a < nx; a++)
        fprintf(fp, "%s %.9g %.9g\n", numeric ? xv[a] : "0", w[a], t[a]);
    fclose(fp);
    char xl[200], ml[200], wl[200], tl[200], cross[256] = "";
    gp_str(r->x, xl, sizeof xl);
    gp_str(r->metric, ml, sizeof ml);
    snprintf(path, sizeof path, "%s = %s", r->worse_col, r->worse_val);
    gp_str(path, wl, sizeof wl);
    snprintf(path, sizeof path, "%s = %s", r->than_col, r->than_val);
    gp_str(path, tl, sizeof tl);
    if (isfinite(f->cross))
        snprintf(cross, sizeof cross,
                 "set arrow from %.9g, graph 0 to %.9g, graph 1 nohead dt 2 lc 'black'\n"
                 "set label 'crossing %.3g' at %.9g, graph 0.06 offset 0.5,0\n",
                 f->cross, f->cross, f->cross, f->cross);
    int rc = 0;
    if (numeric) {
        static char script[4096];
        snprintf(
            script, sizeof script,
            TERM(1000, 500) "set output '%s.png'\nset datafile missing 'nan'\nset grid\n"
                            "set title '%s: %s against %s'\nset xlabel '%s'\nset ylabel '%s'\n"
                            "set key top left\n%s"
                            "plot '%s.dat' u 1:2 w lp pt 7 t '%s', '' u 1:3 w lp pt 5 t '%s'\n",
            base, ml, wl, tl, xl, ml, cross, base, wl, tl);
        rc = plot_gnuplot(dir, script, e);
        snprintf(f->file, sizeof f->file, "%s.png", base);
    }
    free(w);
    free(t);
    if (rc < 0)
        return rc;
    char a[48], b[48];
    if (first < 0)
        snprintf(f->text, sizeof f->text,
                 "crossing: %s = %s is nowhere worse than %s in %s "
                 "over %s %s..%s",
                 r->worse_col, r->worse_val, r->than_val, r->metric, r->x, xv[0], xv[nx - 1]);
    else
        snprintf(f->text, sizeof f->text,
                 "crossing: %.64s = %.48s is worse than %.48s in %.48s from %.64s = %.48s on"
                 "%s%.48s%s; the difference changes sign at %.64s = %s (linear "
                 "interpolation)%s%.100s",
                 r->worse_col, r->worse_val, r->than_val, r->metric, r->x, xv[first],
                 back >= 0 ? " (better again at " : "", back >= 0 ? xv[back] : "",
                 back >= 0 ? ")" : "", r->x,
                 isfinite(f->cross) ? (snprintf(a, sizeof a, "%.3g", f->cross), a) : "?",
                 f->file[0] ? ": " : "", f->file[0] ? f->file : "");
    (void)b;
    return 0;
}

/* A metric against a numeric axis, one curve per value of the series axis: the
 * curve's first and last points and the ratio between them in the finding. */
static int curve(const struct campaign *c, const char *dir, const struct campaign_result *res,
                 const struct campaign_report *r, struct campaign_finding *f, struct hb_err *e)
{
    int cx = campaign_column(c, r->x), cs = r->y[0] ? campaign_column(c, r->y) : -1,
        m = campaign_metric(c, r->metric);
    static const char *xv[CAMPAIGN_MAX_VALUES * 4], *sv[CAMPAIGN_MAX_VALUES * 4];
    int nx = values_of(c, cx, xv, CAMPAIGN_MAX_VALUES * 4),
        ns = cs >= 0 ? values_of(c, cs, sv, CAMPAIGN_MAX_VALUES * 4) : 1;
    double *z = malloc(sizeof *z * (size_t)nx * ns);
    if (!z)
        return hb_err_set(e, -ENOMEM, "out of memory");
    for (int k = 0; k < nx * ns; k++)
        z[k] = NAN;
    for (int i = 0; i < c->ncases; i++) {
        int a = index_of(xv, nx, c->cases[i].val[cx]),
            b = cs >= 0 ? index_of(sv, ns, c->cases[i].val[cs]) : 0;
        z[b * nx + a] = metric_num(c, res, i, m);
    }
    /* In the order of x's values: a grid axis lists them as given. */
    int *ord = malloc(sizeof *ord * nx);
    double *xn = malloc(sizeof *xn * nx);
    if (!ord || !xn) {
        free(z), free(ord), free(xn);
        return hb_err_set(e, -ENOMEM, "out of memory");
    }
    for (int a = 0; a < nx; a++)
        ord[a] = a, xn[a] = num_of(xv[a]);
    for (int a = 1; a < nx; a++)
        for (int b = a; b > 0 && xn[ord[b]] < xn[ord[b - 1]]; b--) {
            int t = ord[b];
            ord[b] = ord[b - 1], ord[b - 1] = t;
        }
    char base[96], path[1300];
    snprintf(base, sizeof base, "curve%s%s", r->name[0] ? "-" : "", r->name);
    FILE *fp = report_file(dir, base, "dat", path, sizeof path);
    if (!fp) {
        free(z), free(ord), free(xn);
        return hb_err_set(e, -errno, "%s: %s", path, strerror(errno));
    }
    fprintf(fp, "# %s, then %s for each %s\n", r->x, r->metric, cs >= 0 ? r->y : "case");
    for (int a = 0; a < nx; a++) {
        fprintf(fp, "%s", xv[ord[a]]);
        for (int b = 0; b < ns; b++)
            fprintf(fp, " %.9g", z[b * nx + ord[a]]);
        fputc('\n', fp);
    }
    fclose(fp);
    static char script[16384];
    char xl[200], ml[200];
    gp_str(r->x, xl, sizeof xl);
    gp_str(r->metric, ml, sizeof ml);
    int off = snprintf(script, sizeof script,
                       TERM(1000, 560) "set output '%s.png'\nset datafile missing 'nan'\n"
                                       "set grid\nset title '%s against %s'\nset xlabel '%s'\n"
                                       "set ylabel '%s'\nset key top left\nplot",
                       base, ml, xl, xl, ml);
    for (int b = 0; b < ns && off < (int)sizeof script; b++) {
        char t[400], tl[420];
        snprintf(t, sizeof t, "%.180s = %.180s", r->y, cs >= 0 ? sv[b] : "");
        gp_str(t, tl, sizeof tl);
        off += snprintf(script + off, sizeof script - off, "%s '%s.dat' u 1:%d w lp pt 7 t '%s'",
                        b ? "," : "", base, b + 2, cs >= 0 ? tl : ml);
    }
    snprintf(script + off, sizeof script - off, "\n");
    int rc = plot_gnuplot(dir, script, e);
    size_t o = 0;
    f->text[0] = 0;
    o += snprintf(f->text, sizeof f->text, "%s against %s", r->metric, r->x);
    for (int b = 0; b < ns && o < sizeof f->text; b++) {
        double lo = z[b * nx + ord[0]], hi = z[b * nx + ord[nx - 1]];
        char a1[48], a2[48];
        o += snprintf(f->text + o, sizeof f->text - o, "%s%s%s%s%s: %s at %s, %s at %s",
                      b ? ";" : ":", cs >= 0 ? " " : "", cs >= 0 ? r->y : "",
                      cs >= 0 ? " = " : "", cs >= 0 ? sv[b] : "",
                      campaign_fmt_num(lo, a1, sizeof a1), xv[ord[0]],
                      campaign_fmt_num(hi, a2, sizeof a2), xv[ord[nx - 1]]);
    }
    if (rc == 0) {
        snprintf(f->file, sizeof f->file, "%s.png", base);
        o += snprintf(f->text + (o < sizeof f->text ? o : sizeof f->text - 1),
                      o < sizeof f->text ? sizeof f->text - o : 1, ": %s", f->file);
    }
    free(z), free(ord), free(xn);
    return rc;
}

/* The row of case i: the index of its row-axis values among the distinct tuples, in
 * order of first appearance (only the combinations that occur). */
static int row_of(const struct campaign *c, const int *rc, int nr, int i, const int *first,
                  int nrow)
{
    for (int r = 0; r < nrow; r++) {
        bool same = true;
        for (int k = 0; k < nr && same; k++)
            same = !strcmp(c->cases[first[r]].val[rc[k]], c->cases[i].val[rc[k]]);
        if (same)
            return r;
    }
    return -1;
}

/* A [matrix] report as it is made: its rows (the distinct tuples of the row axes'
 * values, in order of first appearance), its columns (the column axis' values, or one
 * column) and the case in each cell. */
struct matrix_report {
    const struct campaign *c;
    const struct campaign_result *res;
    const struct campaign_report *r;
    int rcol[3], ccol;                       /* the axes' columns (ccol -1: one column) */
    const char *cv[CAMPAIGN_MAX_VALUES * 4]; /* the column axis' values */
    int ncv;
    long nrow;
    int *first;          /* nrow: each row's first case */
    int *cell;           /* nrow x ncv: the case in each cell, -1 for none */
    int mi[4];           /* the cells' metrics */
    char base[96];       /* matrix[-NAME] */
    char rowtics[16384]; /* the rows' labels, as gnuplot's ytics */
    double lo, hi;       /* the first metric's range over the cells */
};

/* The rows, the columns, the case in each cell and the cells' metrics. Returns 0 or
 * -ENOMEM (message in e). */
static int matrix_cells(struct matrix_report *m, struct hb_err *e)
{
    const struct campaign *c = m->c;
    const struct campaign_report *r = m->r;
    m->ccol = r->cols[0] ? campaign_column(c, r->cols) : -1;
    m->ncv = 1;
    for (int k = 0; k < r->nrows; k++)
        m->rcol[k] = campaign_column(c, r->rows[k]);
    if (m->ccol >= 0)
        m->ncv = values_of(c, m->ccol, m->cv, CAMPAIGN_MAX_VALUES * 4);
    m->first = malloc(sizeof *m->first * (size_t)c->ncases);
    m->cell = malloc(sizeof *m->cell * (size_t)c->ncases * (size_t)m->ncv);
    if (!m->first || !m->cell)
        return hb_err_set(e, -ENOMEM, "out of memory");
    m->nrow = 0;
    for (int i = 0; i < c->ncases; i++)
        if (row_of(c, m->rcol, r->nrows, i, m->first, (int)m->nrow) < 0)
            m->first[m->nrow++] = i;
    for (long k = 0; k < m->nrow * m->ncv; k++)
        m->cell[k] = -1;
    for (int i = 0; i < c->ncases; i++) {
        long row = row_of(c, m->rcol, r->nrows, i, m->first, (int)m->nrow);
        int col = m->ccol >= 0 ? index_of(m->cv, m->ncv, c->cases[i].val[m->ccol]) : 0;
        m->cell[row * m->ncv + col] = i;
    }
    for (int k = 0; k < r->ncells; k++)
        m->mi[k] = campaign_metric(c, r->cells[k]);
    return 0;
}

/* The text of the cell of case i (-1 for none): each metric's value ("-" for none, yes
 * or no for a flag), or failed or todo for a case without a result, " / " between. */
static void cell_text(const struct matrix_report *m, int i, char *txt, size_t len)
{
    const struct campaign_result *res = m->res;
    size_t o = 0;
    txt[0] = 0;
    for (int k = 0; k < m->r->ncells; k++) {
        const char *t = i < 0                              ? ""
                        : res[i].status == CAMPAIGN_OK     ? res[i].metric[m->mi[k]]
                        : res[i].status == CAMPAIGN_FAILED ? "failed"
                                                           : "todo";
        double v;
        char nb[48];
        if (is_number(t, &v)) {
            snprintf(nb, sizeof nb, "%.4g", v);
            t = nb;
        } else if (!strcmp(t, "true") || !strcmp(t, "false"))
            t = t[0] == 't' ? "yes" : "no";
        else if (!t[0])
            t = "-";
        o += (size_t)snprintf(txt + o, len - o, "%s%s", k ? " / " : "", t);
    }
}

/* A cell's text as a gnuplot label between double quotes: a line for each metric. */
static void cell_label(const char *txt, char *lab, size_t len)
{
    size_t n = 0;
    for (const char *p = txt; *p && n + 3 < len; p++) {
        if (p[0] == ' ' && p[1] == '/' && p[2] == ' ') {
            lab[n++] = '\\';
            lab[n++] = 'n';
            p += 2;
        } else if (*p != '"')
            lab[n++] = *p;
    }
    lab[n] = 0;
}

/* Row row: its line of the table (md), its cells' lines of the plot's data (dat) and
 * its label in m->rowtics from *toff on; widens m->lo and m->hi to its cells. */
static void matrix_row(struct matrix_report *m, long row, FILE *md, FILE *dat, size_t *toff)
{
    const struct campaign_report *r = m->r;
    char label[256] = "";
    size_t n = 0;
    for (int k = 0; k < r->nrows; k++) {
        const char *v = m->c->cases[m->first[row]].val[m->rcol[k]];
        if (v[0])
            n += (size_t)snprintf(label + n, sizeof label - n, "%s%s", n ? ", " : "", v);
    }
    fprintf(md, "| %s", label);
    char q[300];
    gp_str(label, q, sizeof q);
    if (*toff < sizeof m->rowtics)
        *toff += (size_t)snprintf(m->rowtics + *toff, sizeof m->rowtics - *toff, "%s'%s' %ld",
                                  row ? ", " : "", q, m->nrow - 1 - row);
    for (int j = 0; j < m->ncv; j++) {
        int i = m->cell[row * m->ncv + j];
        char txt[256], lab[300];
        cell_text(m, i, txt, sizeof txt);
        fprintf(md, " | %s", txt);
        double v0 = i >= 0 ? metric_num(m->c, m->res, i, m->mi[0]) : NAN;
        if (isfinite(v0) && v0 < m->lo)
            m->lo = v0;
        if (isfinite(v0) && v0 > m->hi)
            m->hi = v0;
        /* gnuplot: column, row (top row first), colour value, label (\n between
         * metrics) */
        cell_label(txt, lab, sizeof lab);
        fprintf(dat, "%d %ld %.9g \"%s\"\n", j, m->nrow - 1 - row, v0, lab);
    }
    fprintf(md, " |\n");
    fprintf(dat, "\n");
}

/* Writes the table (md) and the plot's data (dat); makes m->rowtics, m->lo and m->hi. */
static void matrix_write(struct matrix_report *m, FILE *md, FILE *dat)
{
    const struct campaign_report *r = m->r;
    fprintf(md, "| ");
    for (int k = 0; k < r->nrows; k++)
        fprintf(md, "%s%s", k ? ", " : "", r->rows[k]);
    for (int j = 0; j < m->ncv; j++)
        fprintf(md, " | %s%s%s", m->ccol >= 0 ? r->cols : "", m->ccol >= 0 ? " = " : "",
                m->ccol >= 0 ? m->cv[j] : "");
    fprintf(md, " |\n|---");
    for (int j = 0; j < m->ncv; j++)
        fprintf(md, "|---");
    fprintf(md, "|\n");
    size_t toff = (size_t)snprintf(m->rowtics, sizeof m->rowtics, "(");
    m->lo = INFINITY;
    m->hi = -INFINITY;
    for (long row = 0; row < m->nrow; row++)
        matrix_row(m, row, md, dat, &toff);
    if (toff < sizeof m->rowtics)
        snprintf(m->rowtics + toff, sizeof m->rowtics - toff, ")");
    fprintf(md, "\nEach cell: ");
    for (int k = 0; k < r->ncells; k++)
        fprintf(md, "%s%s", k ? " / " : "", r->cells[k]);
    fprintf(md, " (\"-\": none, e.g. not killed).\n");
}

/* The plot (BASE.png: the cells coloured by the first metric, labelled with their
 * text) and the finding. Returns 0 or negative errno (message in e). */
static int matrix_plot(struct matrix_report *m, const char *dir, struct campaign_finding *f,
                       struct hb_err *e)
{
    const struct campaign_report *r = m->r;
    static char script[40000];
    char ct[4096] = "('' 0)", title[400], q[300];
    if (m->ccol >= 0)
        tics(m->cv, m->ncv, ct, sizeof ct);
    size_t o = 0;
    for (int k = 0; k < r->ncells; k++)
        o += (size_t)snprintf(title + o, sizeof title - o, "%s%s", k ? " / " : "", r->cells[k]);
    gp_str(title, q, sizeof q);
    char xl[200] = "", yl[300] = "", cbl[100];
    if (m->ccol >= 0)
        gp_str(r->cols, xl, sizeof xl);
    o = 0;
    for (int k = 0; k < r->nrows; k++) {
        char t[200];
        gp_str(r->rows[k], t, sizeof t);
        o += (size_t)snprintf(yl + o, sizeof yl - o, "%s%s", k ? ", " : "", t);
    }
    gp_str(r->cells[0], cbl, sizeof cbl);
    int w = 300 + 220 * m->ncv, h = 160 + (int)(r->ncells * 22 + 16) * (int)m->nrow;
    if (w > 2400)
        w = 2400;
    if (h > 3000)
        h = 3000;
    snprintf(script, sizeof script,
             "if (strstrt(GPVAL_TERMINALS, 'pngcairo') > 0) { set terminal pngcairo size %d,%d "
             "} else { set terminal png size %d,%d }\nset termoption noenhanced\n"
             "set output '%s.png'\nset datafile missing 'nan'\nunset key\n"
             "set title 'Fault matrix: %s in each cell'\nset xlabel '%s'\nset ylabel '%s'\n"
             "set xtics %s\nset ytics %s\nset x2tics %s\nunset xtics\nset xlabel ''\n"
             "set x2label '%s'\nset xrange [-0.5:%d.5]\nset x2range [-0.5:%d.5]\n"
             "set yrange [-0.5:%ld.5]\nset cblabel '%s (colour)'\n"
             "set palette defined (0 '#f7fbff', 1 '#c6dbef', 2 '#6baed6')\n"
             "%s"
             "plot '%s.dat' u 1:2:(0.5):(0.5):3 w boxxyerror fs solid 1.0 noborder lc palette, "
             "'' u 1:2:4 w labels font ',9' tc 'black'\n",
             w, h, w, h, m->base, q, xl, yl, ct, m->rowtics, ct, xl, m->ncv - 1, m->ncv - 1,
             m->nrow - 1, cbl, cbrange(m->lo, m->hi), m->base);
    int rc = plot_gnuplot(dir, script, e);
    if (rc < 0)
        return rc;
    snprintf(f->file, sizeof f->file, "%s.png", m->base);
    snprintf(f->text, sizeof f->text,
             "fault matrix (%ld rows x %d columns, cells %s): %s.md, %s.png", m->nrow, m->ncv,
             title, m->base, m->base);
    return 0;
}

static int matrix(const struct campaign *c, const char *dir, const struct campaign_result *res,
                  const struct campaign_report *r, struct campaign_finding *f,
                  struct hb_err *e)
{
    static struct matrix_report m;
    m.c = c;
    m.res = res;
    m.r = r;
    snprintf(m.base, sizeof m.base, "matrix%s%s", r->name[0] ? "-" : "", r->name);
    int rc = matrix_cells(&m, e);
    if (rc < 0)
        goto out;
    /* The table as Markdown (for docs and reading) and the data for the plot. */
    char path[1300];
    FILE *md = report_file(dir, m.base, "md", path, sizeof path);
    FILE *dat = report_file(dir, m.base, "dat", path, sizeof path);
    if (!md || !dat) {
        if (md)
            fclose(md);
        if (dat)
            fclose(dat);
        rc = hb_err_set(e, -errno, "%s: %s", path, strerror(errno));
        goto out;
    }
    matrix_write(&m, md, dat);
    fclose(md);
    fclose(dat);
    rc = matrix_plot(&m, dir, f, e);
out:
    free(m.first);
    free(m.cell);
    m.first = m.cell = NULL;
    return rc;
}

/* 1, 2 or 5 times a power of ten, at least r (0 when r is not positive). */
static double nice_step(double r)
{
    if (!(r > 0) || !isfinite(r))
        return 0;
    double p = pow(10, floor(log10(r))), m = r / p;
    return (m <= 1 ? 1 : m <= 2 ? 2 : m <= 5 ? 5 : 10) * p;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* A [histogram] report as it is made: the metric's values, their statistics and the
 * bins. */
struct hist_report {
    const struct campaign *c;
    const struct campaign_result *res;
    const struct campaign_report *r;
    int m;        /* the metric */
    double *v;    /* n values, sorted: those of the cases that have one */
    long n, pass; /* pass: the values at or below the limit */
    double mean, sd, lo, hi;
    double a, b, bw; /* the bins, from a to b, each bw wide */
    int nin;         /* the random inputs */
    char base[96];   /* histogram[-NAME] */
    char limit[48];  /* the limit as text */
};

/* The yield pass/n and its 95 % Wilson score interval into f. */
static void wilson(struct campaign_finding *f, long pass, long n)
{
    double p = (double)pass / n, z = 1.959964, z2 = z * z;
    double centre = (p + z2 / (2 * n)) / (1 + z2 / n);
    double half = z * sqrt(p * (1 - p) / n + z2 / (4.0 * n * n)) / (1 + z2 / n);
    f->yield = p;
    f->lo = fmax(0, centre - half);
    f->hi = fmin(1, centre + half);
}

/* The values of the cases that have one into h->v, sorted, their count, mean, sd and
 * range, and the cases within the limit; f gets the counts and, with a limit, the
 * yield (NaN else, and when no case has a value). */
static void hist_values(struct hist_report *h, struct campaign_finding *f)
{
    const struct campaign_report *r = h->r;
    double sum = 0, sq = 0;
    h->n = h->pass = 0;
    for (int i = 0; i < h->c->ncases; i++) {
        double x = metric_num(h->c, h->res, i, h->m);
        if (!isfinite(x))
            continue;
        h->v[h->n++] = x;
        sum += x;
        sq += x * x;
        h->pass += r->have_limit && x <= r->limit;
    }
    long n = h->n;
    f->n = n;
    f->pass = h->pass;
    f->yield = f->lo = f->hi = NAN;
    if (n == 0)
        return;
    qsort(h->v, (size_t)n, sizeof *h->v, cmp_double);
    h->mean = sum / n;
    h->sd = n > 1 ? sqrt(fmax(0, (sq - n * h->mean * h->mean) / (n - 1))) : 0;
    h->lo = h->v[0];
    h->hi = h->v[n - 1];
    if (r->have_limit)
        wilson(f, h->pass, n);
}

/* The bins' centres and counts into fp (BASE.dat). */
static void hist_bins(const struct hist_report *h, FILE *fp)
{
    int bins = h->r->bins;
    long *cnt = calloc((size_t)bins, sizeof *cnt);
    for (long k = 0; cnt && k < h->n; k++) {
        int bi = (int)((h->v[k] - h->a) / h->bw);
        cnt[bi < 0 ? 0 : bi >= bins ? bins - 1 : bi]++;
    }
    fprintf(fp, "# bin centre, cases (%s, bin width %.6g)\n", h->r->metric, h->bw);
    for (int k = 0; cnt && k < bins; k++)
        fprintf(fp, "%.9g %ld\n", h->a + (k + 0.5) * h->bw, cnt[k]);
    free(cnt);
}

/* The metric against each random input (which tolerance matters): BASE-inputs.dat, a
 * line for each case with a value, its inputs and the value; none without random
 * inputs (or where it cannot be made). */
static void hist_inputs(const struct hist_report *h, const char *dir)
{
    const struct campaign *c = h->c;
    char ibase[112], path[1300];
    FILE *fp;
    snprintf(ibase, sizeof ibase, "%s-inputs", h->base);
    if (h->nin > 0 && (fp = report_file(dir, ibase, "dat", path, sizeof path))) {
        for (int i = 0; i < c->ncases; i++) {
            double x = metric_num(c, h->res, i, h->m);
            if (!isfinite(x))
                continue;
            for (int j = c->random_from; j < c->ncolumns - 1; j++)
                fprintf(fp, "%s ", c->cases[i].val[j]);
            fprintf(fp, "%.9g\n", x);
        }
        fclose(fp);
    }
}

/* Appends to script (from off on) the plot of BASE-inputs.png: a panel for each random
 * input, the metric against it (ml: the metric's name for gnuplot). */
static void hist_inputs_script(const struct hist_report *h, const char *ml, char *script,
                               size_t len, int off)
{
    const struct campaign *c = h->c;
    int nin = h->nin, ncol = nin < 3 ? nin : 3, nrw = (nin + ncol - 1) / ncol;
    off += snprintf(
        script + off, len - off,
        "reset\n" TERM(1200,
                       900) "set output '%s-inputs.png'\n"
                            "set multiplot layout %d,%d title '%s against each random input'\n"
                            "unset key\nset grid\n",
        h->base, nrw, ncol, ml);
    if (h->r->have_limit)
        off += snprintf(script + off, len - off,
                        "set arrow from graph 0, first %.9g to graph 1, first %.9g nohead "
                        "lc 'red'\n",
                        h->r->limit, h->r->limit);
    for (int j = 0; j < nin; j++) {
        char xl[200];
        gp_str(c->columns[c->random_from + j], xl, sizeof xl);
        /* Three or four tics a panel: small values (Stribeck velocities) would crowd. */
        double x0 = INFINITY, x1 = -INFINITY;
        for (int i = 0; i < c->ncases; i++) {
            double x = atof(c->cases[i].val[c->random_from + j]);
            x0 = fmin(x0, x);
            x1 = fmax(x1, x);
        }
        double step = nice_step((x1 - x0) / 3);
        char tic[80] = "set xtics autofreq\n";
        if (step > 0)
            snprintf(tic, sizeof tic, "set xtics %.6g\nset format x '%%g'\n", step);
        off += snprintf(script + off, len - off,
                        "set xlabel '%s'\nset ylabel '%s'\n%s"
                        "plot '%s-inputs.dat' u %d:%d w p pt 7 ps 0.3 lc '#4292c6'\n",
                        xl, ml, tic, h->base, j + 1, nin + 1);
    }
    snprintf(script + off, len - off, "unset multiplot\n");
}

/* The plots: BASE.png, the histogram with the limit (red) and the yield in f, and with
 * random inputs BASE-inputs.png. Returns 0 or negative errno (message in e). */
static int hist_plot(const struct hist_report *h, const struct campaign_finding *f,
                     const char *dir, struct hb_err *e)
{
    const struct campaign_report *r = h->r;
    char ml[200], lim[512] = "", ttl[300];
    gp_str(r->metric, ml, sizeof ml);
    if (r->have_limit)
        snprintf(lim, sizeof lim,
                 "set arrow from %.9g, graph 0 to %.9g, graph 1 nohead lw 2 lc 'red'\n"
                 "set label 'limit %s (red): yield %.1f %% (%ld of %ld within it), 95 %% "
                 "interval %.1f-%.1f %%' at graph 0.02, graph 0.95 tc 'red'\n",
                 r->limit, r->limit, h->limit, 100 * f->yield, h->pass, h->n, 100 * f->lo,
                 100 * f->hi);
    snprintf(ttl, sizeof ttl, "%s over %ld cases: mean %.4g, sd %.3g", r->metric, h->n, h->mean,
             h->sd);
    char tq[400];
    gp_str(ttl, tq, sizeof tq);
    static char script[16384];
    int off = snprintf(script, sizeof script,
                       TERM(1000, 550) "set output '%s.png'\nset grid\nunset key\n"
                                       "set title '%s'\nset xlabel '%s'\nset ylabel 'cases'\n"
                                       "set style fill solid 0.6 border -1\nset boxwidth %.9g\n"
                                       "set xrange [%.9g:%.9g]\nset yrange [0:*]\n"
                                       "set offsets 0, 0, graph 0.12, 0\n%s"
                                       "plot '%s.dat' u 1:2 w boxes lc '#4292c6'\n",
                       h->base, tq, ml, h->bw, h->a - h->bw, h->b + h->bw, lim, h->base);
    if (h->nin > 0)
        hist_inputs_script(h, ml, script, sizeof script, off);
    return plot_gnuplot(dir, script, e);
}

/* The finding's text: the yield with its interval (with a limit), the statistics. */
static void hist_finding(const struct hist_report *h, struct campaign_finding *f)
{
    const struct campaign_report *r = h->r;
    char lo[48], hi[48];
    campaign_fmt_num(h->lo, lo, sizeof lo);
    campaign_fmt_num(h->hi, hi, sizeof hi);
    if (r->have_limit)
        snprintf(
            f->text, sizeof f->text,
            "yield: %ld of %ld cases (%.1f %%, 95 %% interval %.1f-%.1f %%) have %s <= %s; "
            "mean %.4g, sd %.3g, range %s..%s: %s.png%s",
            h->pass, h->n, 100 * f->yield, 100 * f->lo, 100 * f->hi, r->metric, h->limit,
            h->mean, h->sd, lo, hi, h->base, h->nin > 0 ? " (and -inputs.png)" : "");
    else
        snprintf(f->text, sizeof f->text,
                 "histogram of %s over %ld cases: mean %.4g, sd %.3g, "
                 "range %s..%s: %s.png",
                 r->metric, h->n, h->mean, h->sd, lo, hi, h->base);
}

static int histogram(const struct campaign *c, const char *dir,
                     const struct campaign_result *res, const struct campaign_report *r,
                     struct campaign_finding *f, struct hb_err *e)
{
    struct hist_report h = {.c = c, .res = res, .r = r, .m = campaign_metric(c, r->metric)};
    h.v = malloc(sizeof *h.v * (size_t)(c->ncases ? c->ncases : 1));
    if (!h.v)
        return hb_err_set(e, -ENOMEM, "out of memory");
    hist_values(&h, f);
    if (h.n == 0) {
        free(h.v);
        snprintf(f->text, sizeof f->text, "histogram of %s: no case has a value", r->metric);
        return 0;
    }
    /* The bins span the values and the limit. */
    h.a = h.lo;
    h.b = h.hi;
    if (r->have_limit && isfinite(r->limit)) {
        h.a = fmin(h.a, r->limit);
        h.b = fmax(h.b, r->limit);
    }
    if (h.b <= h.a)
        h.b = h.a + (fabs(h.a) > 0 ? fabs(h.a) * 1e-3 : 1);
    h.bw = (h.b - h.a) / r->bins;
    char path[1300];
    snprintf(h.base, sizeof h.base, "histogram%s%s", r->name[0] ? "-" : "", r->name);
    FILE *fp = report_file(dir, h.base, "dat", path, sizeof path);
    if (!fp) {
        free(h.v);
        return hb_err_set(e, -errno, "%s: %s", path, strerror(errno));
    }
    hist_bins(&h, fp);
    fclose(fp);
    h.nin = c->ncolumns - 1 - c->random_from;
    hist_inputs(&h, dir);
    if (r->have_limit)
        campaign_fmt_num(r->limit, h.limit, sizeof h.limit);
    int rc = hist_plot(&h, f, dir, e);
    free(h.v);
    if (rc < 0)
        return rc;
    snprintf(f->file, sizeof f->file, "%s.png", h.base);
    hist_finding(&h, f);
    return 0;
}

int campaign_reports(const struct campaign *c, const char *dir,
                     const struct campaign_result *res, struct campaign_finding *f,
                     struct hb_err *e)
{
    int n = 0;
    for (int k = 0; k < c->nreports; k++) {
        const struct campaign_report *r = &c->reports[k];
        struct campaign_finding *x = &f[n];
        memset(x, 0, sizeof *x);
        x->kind = r->kind;
        snprintf(x->name, sizeof x->name, "%s", r->name);
        x->first = x->cross = x->yield = x->lo = x->hi = NAN;
        int rc = 0;
        switch (r->kind) {
        case CAMPAIGN_HEATMAP:
            rc = heatmap(c, dir, res, r, x, e);
            break;
        case CAMPAIGN_MATRIX:
            rc = matrix(c, dir, res, r, x, e);
            break;
        case CAMPAIGN_HISTOGRAM:
            rc = histogram(c, dir, res, r, x, e);
            break;
        case CAMPAIGN_CROSSING:
            rc = crossing(c, dir, res, r, x, e);
            break;
        case CAMPAIGN_CURVE:
            rc = curve(c, dir, res, r, x, e);
            break;
        }
        if (rc < 0)
            return rc;
        n++;
    }
    return n;
}
