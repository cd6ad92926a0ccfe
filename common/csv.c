#include "common/csv.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/infile.h"

static char *trim(char *s)
{
    while (*s == ' ' || *s == '\t')
        s++;
    size_t n = strlen(s);
    while (n && (s[n - 1] == ' ' || s[n - 1] == '\t' || s[n - 1] == '\r' || s[n - 1] == '\n'))
        s[--n] = 0;
    return s;
}

int csv_load(struct csv *t, const char *path, struct hb_err *e)
{
    return csv_load_flags(t, path, 0, e);
}

int csv_load_flags(struct csv *t, const char *path, unsigned flags, struct hb_err *e)
{
    memset(t, 0, sizeof *t);
    snprintf(t->path, sizeof t->path, "%s", path);
    /* A directory or /dev/zero would read as empty, or never end. */
    FILE *f;
    int orc = infile_open(&f, path, INFILE_MAX_DATA, NULL, e);
    if (orc < 0)
        return orc;
    char *buf = NULL;
    size_t cap = 0, rcap = 0;
    ssize_t len;
    int lineno = 0, rc = 0;
    while ((len = getline(&buf, &cap, f)) >= 0) {
        lineno++;
        char *s = trim(buf);
        if (!*s || *s == '#')
            continue;
        if (!t->ncols) {
            t->header_line = lineno;
            for (char *tok = strtok(s, ","); tok; tok = strtok(NULL, ",")) {
                char *name = trim(tok);
                if (t->ncols == CSV_MAX_COLS || strlen(name) >= sizeof t->names[0] || !*name) {
                    rc = hb_err_set(e, -EINVAL, "%s:%d: bad header (at most %d columns, "
                                                 "names of at most 31 characters)",
                                     path, lineno, CSV_MAX_COLS);
                    goto out;
                }
                if (csv_col(t, name) >= 0) {
                    rc = hb_err_set(e, -EINVAL, "%s:%d: column '%s' appears twice", path,
                                     lineno, name);
                    goto out;
                }
                snprintf(t->names[t->ncols++], sizeof t->names[0], "%s", name);
            }
            continue;
        }
        if ((t->nrows + 1) * (size_t)t->ncols > CSV_MAX_VALUES) {
            rc = hb_err_set(e, -EFBIG, "%s:%d: more than %d values (%d columns): too large",
                             path, lineno, CSV_MAX_VALUES, t->ncols);
            goto out;
        }
        if (t->nrows == rcap) {
            rcap = rcap ? 2 * rcap : 4096;
            double *v = realloc(t->v, rcap * (size_t)t->ncols * sizeof *v);
            int *l = realloc(t->line, rcap * sizeof *l);
            if (!v || !l) {
                free(v ? v : t->v);
                t->v = NULL;
                free(l ? l : t->line);
                t->line = NULL;
                rc = hb_err_set(e, -ENOMEM, "%s: out of memory", path);
                goto out;
            }
            t->v = v;
            t->line = l;
        }
        double *row = t->v + t->nrows * (size_t)t->ncols;
        char *p = s;
        for (int c = 0; c < t->ncols; c++) {
            char *comma = strchr(p, ',');
            if (comma)
                *comma = 0;
            else if (c < t->ncols - 1) {
                rc = hb_err_set(e, -EINVAL, "%s:%d: %d values, the header has %d columns",
                                 path, lineno, c + 1, t->ncols);
                goto out;
            }
            char *field = trim(p), *end;
            errno = 0;
            row[c] = strtod(field, &end);
            if (!*field && (flags & CSV_EMPTY_NAN)) {
                row[c] = NAN;
            } else if (!*field || *end || errno == ERANGE || !isfinite(row[c])) {
                rc = hb_err_set(e, -EINVAL, "%s:%d: column %s: '%s' is not a finite number",
                                 path, lineno, t->names[c], field);
                goto out;
            }
            p = comma ? comma + 1 : p + strlen(p);
            if (c == t->ncols - 1 && comma) {
                rc = hb_err_set(e, -EINVAL, "%s:%d: more values than the %d header columns",
                                 path, lineno, t->ncols);
                goto out;
            }
        }
        t->line[t->nrows++] = lineno;
    }
    if (!t->ncols)
        rc = hb_err_set(e, -EINVAL, "%s: empty (no header line)", path);
    else if (!t->nrows)
        rc = hb_err_set(e, -EINVAL, "%s: a header but no data rows", path);
    if (rc == 0 && ferror(f))
        rc = hb_err_set(e, -EIO, "%s: read error", path);
out:
    free(buf);
    fclose(f);
    if (rc < 0)
        csv_free(t);
    return rc;
}

int csv_col(const struct csv *t, const char *name)
{
    for (int c = 0; c < t->ncols; c++)
        if (!strcmp(t->names[c], name))
            return c;
    return -1;
}

int csv_require(const struct csv *t, const char *const *names, struct hb_err *e)
{
    for (int i = 0; names[i]; i++)
        if (csv_col(t, names[i]) < 0) {
            char have[CSV_MAX_COLS * 34] = "";
            for (int c = 0; c < t->ncols; c++) {
                size_t n = strlen(have);
                snprintf(have + n, sizeof have - n, "%s%s", c ? "," : "", t->names[c]);
            }
            return hb_err_set(e, -EINVAL, "%s:%d: missing column '%s' (the header has %s)",
                               t->path, t->header_line, names[i], have);
        }
    return 0;
}

static int cmp_dbl(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

int csv_grid(const struct csv *t, int col, double *t0, double *step, double *max_dev,
             struct hb_err *e)
{
    size_t n = t->nrows;
    if (n < 2)
        return hb_err_set(e, -EINVAL, "%s: needs at least two rows", t->path);
    double *d = malloc((n - 1) * sizeof *d);
    if (!d)
        return hb_err_set(e, -ENOMEM, "%s: out of memory", t->path);
    for (size_t r = 1; r < n; r++) {
        d[r - 1] = csv_at(t, r, col) - csv_at(t, r - 1, col);
        if (!(d[r - 1] > 0)) {
            free(d);
            return hb_err_set(e, -EINVAL,
                               "%s:%d: column %s does not increase (%.9g after %.9g): "
                               "timestamps must increase row by row",
                               t->path, t->line[r], t->names[col], csv_at(t, r, col),
                               csv_at(t, r - 1, col));
        }
    }
    /* The median increment is the step whatever a few jittered or missing rows do. */
    qsort(d, n - 1, sizeof *d, cmp_dbl);
    double med = d[(n - 1) / 2];
    free(d);
    for (size_t r = 1; r < n; r++) {
        double inc = csv_at(t, r, col) - csv_at(t, r - 1, col);
        if (inc > 1.5 * med)
            return hb_err_set(e, -EINVAL,
                               "%s:%d: a gap in %s: %.9g after %.9g is %.3g sample periods "
                               "(%.9g s): samples are missing",
                               t->path, t->line[r], t->names[col], csv_at(t, r, col),
                               csv_at(t, r - 1, col), inc / med, med);
    }
    /* Least squares of t on the row index, centred for precision. */
    double km = 0.5 * (double)(n - 1), tm = 0;
    for (size_t r = 0; r < n; r++)
        tm += csv_at(t, r, col);
    tm /= (double)n;
    double skk = 0, skt = 0;
    for (size_t r = 0; r < n; r++) {
        double dk = (double)r - km;
        skk += dk * dk;
        skt += dk * (csv_at(t, r, col) - tm);
    }
    double h = skt / skk, a = tm - h * km, worst = 0;
    for (size_t r = 0; r < n; r++) {
        double dev = fabs(csv_at(t, r, col) - (a + h * (double)r)) / h;
        if (dev > CSV_GRID_MAX_DEV)
            return hb_err_set(e, -EINVAL,
                               "%s:%d: non-uniform sampling: %s = %.9g is %.3g sample periods "
                               "off the record's grid %.9g + k * %.9g s (at most %g allowed: "
                               "jitter passes, drift does not)",
                               t->path, t->line[r], t->names[col], csv_at(t, r, col), dev, a, h,
                               CSV_GRID_MAX_DEV);
        worst = fmax(worst, dev);
    }
    if (t0)
        *t0 = a;
    *step = h;
    if (max_dev)
        *max_dev = worst;
    return 0;
}

int csv_uniform(const struct csv *t, int col, double *step, struct hb_err *e)
{
    return csv_grid(t, col, NULL, step, NULL, e);
}

void csv_free(struct csv *t)
{
    free(t->v);
    free(t->line);
    t->v = NULL;
    t->line = NULL;
    t->nrows = 0;
}
