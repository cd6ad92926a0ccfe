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

int csv_load(struct csv *t, const char *path, struct hil_err *e)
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
                    rc = hil_err_set(e, -EINVAL, "%s:%d: bad header (at most %d columns, "
                                                 "names of at most 31 characters)",
                                     path, lineno, CSV_MAX_COLS);
                    goto out;
                }
                if (csv_col(t, name) >= 0) {
                    rc = hil_err_set(e, -EINVAL, "%s:%d: column '%s' appears twice", path,
                                     lineno, name);
                    goto out;
                }
                snprintf(t->names[t->ncols++], sizeof t->names[0], "%s", name);
            }
            continue;
        }
        if ((t->nrows + 1) * (size_t)t->ncols > CSV_MAX_VALUES) {
            rc = hil_err_set(e, -EFBIG, "%s:%d: more than %d values (%d columns): too large",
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
                rc = hil_err_set(e, -ENOMEM, "%s: out of memory", path);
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
                rc = hil_err_set(e, -EINVAL, "%s:%d: %d values, the header has %d columns",
                                 path, lineno, c + 1, t->ncols);
                goto out;
            }
            char *field = trim(p), *end;
            errno = 0;
            row[c] = strtod(field, &end);
            if (!*field || *end || errno == ERANGE || !isfinite(row[c])) {
                rc = hil_err_set(e, -EINVAL, "%s:%d: column %s: '%s' is not a finite number",
                                 path, lineno, t->names[c], field);
                goto out;
            }
            p = comma ? comma + 1 : p + strlen(p);
            if (c == t->ncols - 1 && comma) {
                rc = hil_err_set(e, -EINVAL, "%s:%d: more values than the %d header columns",
                                 path, lineno, t->ncols);
                goto out;
            }
        }
        t->line[t->nrows++] = lineno;
    }
    if (!t->ncols)
        rc = hil_err_set(e, -EINVAL, "%s: empty (no header line)", path);
    else if (!t->nrows)
        rc = hil_err_set(e, -EINVAL, "%s: a header but no data rows", path);
    if (rc == 0 && ferror(f))
        rc = hil_err_set(e, -EIO, "%s: read error", path);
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

int csv_require(const struct csv *t, const char *const *names, struct hil_err *e)
{
    for (int i = 0; names[i]; i++)
        if (csv_col(t, names[i]) < 0) {
            char have[CSV_MAX_COLS * 34] = "";
            for (int c = 0; c < t->ncols; c++) {
                size_t n = strlen(have);
                snprintf(have + n, sizeof have - n, "%s%s", c ? "," : "", t->names[c]);
            }
            return hil_err_set(e, -EINVAL, "%s:%d: missing column '%s' (the header has %s)",
                               t->path, t->header_line, names[i], have);
        }
    return 0;
}

int csv_uniform(const struct csv *t, int col, double *step, struct hil_err *e)
{
    if (t->nrows < 2)
        return hil_err_set(e, -EINVAL, "%s: needs at least two rows", t->path);
    double h = csv_at(t, 1, col) - csv_at(t, 0, col);
    if (!(h > 0))
        return hil_err_set(e, -EINVAL, "%s:%d: column %s does not increase", t->path, t->line[1],
                           t->names[col]);
    double t0 = csv_at(t, 0, col);
    for (size_t r = 1; r < t->nrows; r++) {
        double want = t0 + (double)r * h;
        if (fabs(csv_at(t, r, col) - want) > 1e-3 * h) {
            return hil_err_set(e, -EINVAL,
                               "%s:%d: non-uniform sampling: %s = %.9g, expected %.9g (step "
                               "%.9g)",
                               t->path, t->line[r], t->names[col], csv_at(t, r, col), want, h);
        }
    }
    *step = h;
    return 0;
}

void csv_free(struct csv *t)
{
    free(t->v);
    free(t->line);
    t->v = NULL;
    t->line = NULL;
    t->nrows = 0;
}
