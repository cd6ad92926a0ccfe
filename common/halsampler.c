#include "common/halsampler.h"

#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/conf.h"
#include "common/infile.h"

/* The quantities a recording may have, in the order of the csv's columns. */
static const struct {
    const char *name;
    bool required;
    bool voltage;
} quantities[] = {
    {"u_V", true, true},
    {"x_motor_m", true, false},
    {"x_table_m", false, false},
    {"x_ref_m", false, false},
};
#define NQ (int)(sizeof quantities / sizeof quantities[0])

struct map {
    double period_s;
    bool tagged;
    bool skip;
    int column[NQ]; /* 0: not mapped */
    double factor[NQ]; /* scale times the unit in SI */
};

static int unit_factor(const char *unit, bool voltage, double *f)
{
    static const struct {
        const char *u;
        double f;
        bool v;
    } units[] = {{"V", 1, true}, {"mV", 1e-3, true}, {"m", 1, false},
                 {"mm", 1e-3, false}, {"um", 1e-6, false}, {"in", 0.0254, false}};
    for (size_t i = 0; i < sizeof units / sizeof units[0]; i++)
        if (!strcmp(unit, units[i].u) && units[i].v == voltage) {
            *f = units[i].f;
            return 0;
        }
    return -1;
}

static int load_map(struct map *m, const char *path, struct hil_err *e)
{
    struct conf c;
    int rc = conf_load(&c, path, e);
    if (rc < 0)
        return rc;
    memset(m, 0, sizeof *m);
    char ov[16] = "error";
    if ((rc = conf_double(&c, "halsampler", "period_s", &m->period_s, e)) < 0)
        goto out;
    if (rc == 0 || !(m->period_s > 0) || m->period_s > 1) {
        rc = hil_err_set(e, -EINVAL,
                         "%s: [halsampler] period_s: the period of the thread sampler runs in, "
                         "in seconds (0 .. 1), is required: halsampler writes no time",
                         path);
        goto out;
    }
    if ((rc = conf_bool(&c, "halsampler", "tagged", &m->tagged, e)) < 0 ||
        (rc = conf_str(&c, "halsampler", "overrun", ov, sizeof ov, e)) < 0)
        goto out;
    if (strcmp(ov, "error") && strcmp(ov, "skip")) {
        const struct conf_entry *en = conf_find(&c, "halsampler", "overrun");
        rc = conf_err(e, -EINVAL, en, "expected error or skip");
        goto out;
    }
    m->skip = !strcmp(ov, "skip");
    for (int q = 0; q < NQ; q++) {
        const char *sec = quantities[q].name;
        long col = 0;
        double scale = 1;
        char unit[16];
        snprintf(unit, sizeof unit, "%s", quantities[q].voltage ? "V" : "m");
        if ((rc = conf_int(&c, sec, "column", &col, e)) < 0 ||
            (rc = conf_double(&c, sec, "scale", &scale, e)) < 0 ||
            (rc = conf_str(&c, sec, "unit", unit, sizeof unit, e)) < 0)
            goto out;
        if (!col) {
            if (quantities[q].required) {
                rc = hil_err_set(e, -EINVAL, "%s: [%s] column is required (which column of "
                                             "the recording holds %s)",
                                 path, sec, quantities[q].voltage ? "the drive's command" : "the motor encoder");
                goto out;
            }
            continue;
        }
        const struct conf_entry *en = conf_find(&c, sec, "column");
        if (col < 1 || col > CSV_MAX_COLS || (m->tagged && col == 1)) {
            rc = conf_err(e, -EINVAL, en, "a column from 1 to %d%s", CSV_MAX_COLS,
                          m->tagged ? ", not the sample number's (1)" : "");
            goto out;
        }
        double f;
        if (unit_factor(unit, quantities[q].voltage, &f) < 0) {
            rc = conf_err(e, -EINVAL, conf_find(&c, sec, "unit"), "expected %s",
                          quantities[q].voltage ? "V or mV" : "m, mm, um or in");
            goto out;
        }
        if (!isfinite(scale) || scale == 0) {
            rc = conf_err(e, -EINVAL, conf_find(&c, sec, "scale"), "a finite non-zero factor");
            goto out;
        }
        m->column[q] = (int)col;
        m->factor[q] = scale * f;
    }
    rc = conf_unused(&c, e);
out:
    conf_free(&c);
    return rc;
}

int halsampler_load(struct csv *t, const char *path, const char *map, char *note,
                    size_t notelen, struct hil_err *e)
{
    memset(t, 0, sizeof *t);
    if (note && notelen)
        note[0] = 0;
    struct map m;
    int rc = load_map(&m, map, e);
    if (rc < 0)
        return rc;
    FILE *f;
    if ((rc = infile_open(&f, path, INFILE_MAX_DATA, NULL, e)) < 0)
        return rc;
    snprintf(t->path, sizeof t->path, "%s", path);
    t->ncols = 1;
    snprintf(t->names[0], sizeof t->names[0], "t_s");
    int colof[NQ];
    for (int q = 0; q < NQ; q++) {
        colof[q] = -1;
        if (m.column[q]) {
            colof[q] = t->ncols;
            snprintf(t->names[t->ncols++], sizeof t->names[0], "%s", quantities[q].name);
        }
    }
    /* Rows as they come; segments between gaps are tracked for overrun = skip. */
    size_t cap = 0, best_from = 0, best_n = 0, seg_from = 0;
    int gaps = 0, first_gap_line = 0;
    long long last_tag = -1, n_index = 0;
    char *buf = NULL;
    size_t bcap = 0;
    int lineno = 0;
    bool gap_pending = false;
    while (getline(&buf, &bcap, f) >= 0) {
        lineno++;
        char *s = buf;
        while (*s == ' ' || *s == '\t')
            s++;
        size_t len = strlen(s);
        while (len && (s[len - 1] == '\n' || s[len - 1] == '\r' || s[len - 1] == ' '))
            s[--len] = 0;
        if (!*s)
            continue;
        if (!strcmp(s, "overrun")) {
            gap_pending = true;
            continue;
        }
        double val[CSV_MAX_COLS + 1];
        int nv = 0;
        for (char *save = NULL, *tok = strtok_r(s, " \t", &save); tok;
             tok = strtok_r(NULL, " \t", &save)) {
            char *end;
            errno = 0;
            double v = strtod(tok, &end);
            if (*end || errno == ERANGE || !isfinite(v)) {
                rc = hil_err_set(e, -EINVAL, "%s:%d: column %d: '%s' is not a number (a "
                                             "halsampler recording has numbers and 'overrun' "
                                             "lines)",
                                 path, lineno, nv + 1, tok);
                goto out;
            }
            if (nv == CSV_MAX_COLS + 1) {
                rc = hil_err_set(e, -EINVAL, "%s:%d: more than %d columns", path, lineno,
                                 CSV_MAX_COLS + 1);
                goto out;
            }
            val[nv++] = v;
        }
        for (int q = 0; q < NQ; q++)
            if (m.column[q] > nv) {
                rc = hil_err_set(e, -EINVAL, "%s:%d: %d columns, but the map puts %s in column "
                                             "%d",
                                 path, lineno, nv, quantities[q].name, m.column[q]);
                goto out;
            }
        long long idx = n_index;
        if (m.tagged) {
            /* Checked before the cast: a double beyond long long's range is undefined. */
            bool count = val[0] >= 0 && val[0] < 9.2e18 && floor(val[0]) == val[0];
            idx = count ? (long long)val[0] : -1;
            if (!count) {
                rc = hil_err_set(e, -EINVAL, "%s:%d: the sample number '%g' (column 1, the map "
                                             "says tagged) is not a count",
                                 path, lineno, val[0]);
                goto out;
            }
            if (last_tag >= 0 && idx != last_tag + 1)
                gap_pending = true;
            if (last_tag >= 0 && idx <= last_tag) {
                rc = hil_err_set(e, -EINVAL, "%s:%d: sample number %lld after %lld: not a "
                                             "halsampler -t recording",
                                 path, lineno, idx, last_tag);
                goto out;
            }
            last_tag = idx;
        }
        if (gap_pending && t->nrows) {
            if (!m.skip) {
                rc = hil_err_set(e, -EINVAL,
                                 "%s:%d: samples were lost before this line (halsampler's "
                                 "FIFO overran%s): the record has a gap; set [halsampler] "
                                 "overrun = skip in %s to use its longest stretch without one",
                                 path, lineno, m.tagged ? ", or a sample number is missing" : "",
                                 map);
                goto out;
            }
            if (!gaps++)
                first_gap_line = lineno;
            if (t->nrows - seg_from > best_n) {
                best_from = seg_from;
                best_n = t->nrows - seg_from;
            }
            seg_from = t->nrows;
        }
        gap_pending = false;
        if (t->nrows == cap) {
            cap = cap ? 2 * cap : 4096;
            if (cap * (size_t)t->ncols > CSV_MAX_VALUES) {
                rc = hil_err_set(e, -EFBIG, "%s:%d: too many samples", path, lineno);
                goto out;
            }
            double *v = realloc(t->v, cap * (size_t)t->ncols * sizeof *v);
            int *l = realloc(t->line, cap * sizeof *l);
            if (!v || !l) {
                free(v ? v : t->v);
                free(l ? l : t->line);
                t->v = NULL;
                t->line = NULL;
                rc = hil_err_set(e, -ENOMEM, "%s: out of memory", path);
                goto out;
            }
            t->v = v;
            t->line = l;
        }
        double *row = t->v + t->nrows * (size_t)t->ncols;
        row[0] = (double)idx * m.period_s;
        for (int q = 0; q < NQ; q++)
            if (colof[q] >= 0)
                row[colof[q]] = val[m.column[q] - 1] * m.factor[q];
        t->line[t->nrows++] = lineno;
        n_index = idx + 1;
    }
    if (ferror(f)) {
        rc = hil_err_set(e, -EIO, "%s: read error", path);
        goto out;
    }
    if (t->nrows - seg_from > best_n) {
        best_from = seg_from;
        best_n = t->nrows - seg_from;
    }
    if (gaps) {
        /* The longest stretch without a gap. */
        size_t dropped = t->nrows - best_n;
        memmove(t->v, t->v + best_from * (size_t)t->ncols, best_n * (size_t)t->ncols * sizeof *t->v);
        memmove(t->line, t->line + best_from, best_n * sizeof *t->line);
        if (note && notelen)
            snprintf(note, notelen,
                     "%s: %d gap%s (the first before line %d): kept lines %d .. %d, the longest "
                     "stretch without one, and dropped %zu samples",
                     path, gaps, gaps > 1 ? "s" : "", first_gap_line, t->line[0],
                     t->line[best_n - 1], dropped);
        t->nrows = best_n;
    }
    if (t->nrows < 2)
        rc = hil_err_set(e, -EINVAL, "%s: %zu samples: too few", path, t->nrows);
out:
    free(buf);
    fclose(f);
    if (rc < 0)
        csv_free(t);
    return rc;
}
