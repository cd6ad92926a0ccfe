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

static int load_map(struct map *m, const char *path, struct hb_err *e)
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
        rc = hb_err_set(e, -EINVAL,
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
                rc = hb_err_set(e, -EINVAL, "%s: [%s] column is required (which column of "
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

/* What halsampler_load keeps from line to line. */
struct reader {
    const struct map *m;
    const char *path, *map; /* the recording's and the map's, for the messages */
    int colof[NQ];          /* each quantity's column in the csv; -1: not mapped */
    size_t cap;             /* rows allocated */
    /* The stretches between gaps, for overrun = skip: the current one's first row, the
     * longest one's so far and its length. */
    size_t seg_from, best_from, best_n;
    int gaps, first_gap_line;
    long long last_tag; /* the last line's sample number (tagged; -1: none yet) */
    long long n_index;  /* the next sample's number, untagged */
    int lineno;
    bool gap_pending; /* samples were lost before the next one */
};

/* The csv's columns: t_s, then each quantity the map has, in the order of quantities[]
 * (r->colof). */
static void name_columns(struct csv *t, struct reader *r)
{
    t->ncols = 1;
    snprintf(t->names[0], sizeof t->names[0], "t_s");
    for (int q = 0; q < NQ; q++) {
        r->colof[q] = -1;
        if (r->m->column[q]) {
            r->colof[q] = t->ncols;
            snprintf(t->names[t->ncols++], sizeof t->names[0], "%s", quantities[q].name);
        }
    }
}

/* The numbers of line s, separated by blanks, into val (CSV_MAX_COLS + 1). Returns
 * their count, or -EINVAL with the message. */
static int parse_numbers(const struct reader *r, char *s, double *val, struct hb_err *e)
{
    int nv = 0;
    for (char *save = NULL, *tok = strtok_r(s, " \t", &save); tok;
         tok = strtok_r(NULL, " \t", &save)) {
        char *end;
        errno = 0;
        double v = strtod(tok, &end);
        if (*end || errno == ERANGE || !isfinite(v))
            return hb_err_set(e, -EINVAL, "%s:%d: column %d: '%s' is not a number (a "
                                           "halsampler recording has numbers and 'overrun' "
                                           "lines)",
                               r->path, r->lineno, nv + 1, tok);
        if (nv == CSV_MAX_COLS + 1)
            return hb_err_set(e, -EINVAL, "%s:%d: more than %d columns", r->path, r->lineno,
                               CSV_MAX_COLS + 1);
        val[nv++] = v;
    }
    return nv;
}

/* The sample number of a line with the values val: with tags its first column, a
 * number that does not follow the last being a gap; else the one after the last.
 * Returns 0, or -EINVAL with the message. */
static int sample_index(struct reader *r, const double *val, long long *idx,
                        struct hb_err *e)
{
    *idx = r->n_index;
    if (!r->m->tagged)
        return 0;
    /* Checked before the cast: a double beyond long long's range is undefined. */
    if (!(val[0] >= 0 && val[0] < 9.2e18 && floor(val[0]) == val[0]))
        return hb_err_set(e, -EINVAL, "%s:%d: the sample number '%g' (column 1, the map "
                                       "says tagged) is not a count",
                           r->path, r->lineno, val[0]);
    *idx = (long long)val[0];
    if (r->last_tag >= 0 && *idx != r->last_tag + 1)
        r->gap_pending = true;
    if (r->last_tag >= 0 && *idx <= r->last_tag)
        return hb_err_set(e, -EINVAL, "%s:%d: sample number %lld after %lld: not a "
                                       "halsampler -t recording",
                           r->path, r->lineno, *idx, r->last_tag);
    r->last_tag = *idx;
    return 0;
}

/* The stretch without a gap ends before row `rows`: the longest so far is kept. */
static void end_stretch(struct reader *r, size_t rows)
{
    if (rows - r->seg_from > r->best_n) {
        r->best_from = r->seg_from;
        r->best_n = rows - r->seg_from;
    }
}

/* A gap before the current line, after rows of t: with overrun = error an error naming
 * the line; with skip, the end of a stretch. Returns 0, or -EINVAL with the message. */
static int at_gap(struct reader *r, const struct csv *t, struct hb_err *e)
{
    if (!r->m->skip)
        return hb_err_set(e, -EINVAL,
                           "%s:%d: samples were lost before this line (halsampler's FIFO "
                           "overran%s): the record has a gap; set [halsampler] overrun = skip "
                           "in %s to use its longest stretch without one",
                           r->path, r->lineno,
                           r->m->tagged ? ", or a sample number is missing" : "", r->map);
    if (!r->gaps++)
        r->first_gap_line = r->lineno;
    end_stretch(r, t->nrows);
    r->seg_from = t->nrows;
    return 0;
}

/* Sample idx with the line's values val, as a row of t in SI units. Returns 0, or
 * -EFBIG or -ENOMEM with the message. */
static int append_row(struct reader *r, struct csv *t, long long idx, const double *val,
                      struct hb_err *e)
{
    if (t->nrows == r->cap) {
        r->cap = r->cap ? 2 * r->cap : 4096;
        if (r->cap * (size_t)t->ncols > CSV_MAX_VALUES)
            return hb_err_set(e, -EFBIG, "%s:%d: too many samples", r->path, r->lineno);
        double *v = realloc(t->v, r->cap * (size_t)t->ncols * sizeof *v);
        int *l = realloc(t->line, r->cap * sizeof *l);
        if (!v || !l) {
            free(v ? v : t->v);
            free(l ? l : t->line);
            t->v = NULL;
            t->line = NULL;
            return hb_err_set(e, -ENOMEM, "%s: out of memory", r->path);
        }
        t->v = v;
        t->line = l;
    }
    double *row = t->v + t->nrows * (size_t)t->ncols;
    row[0] = (double)idx * r->m->period_s;
    for (int q = 0; q < NQ; q++)
        if (r->colof[q] >= 0)
            row[r->colof[q]] = val[r->m->column[q] - 1] * r->m->factor[q];
    t->line[t->nrows++] = r->lineno;
    return 0;
}

/* One line of the recording (buf, changed): blank, "overrun", or a sample for t.
 * Returns 0, or negative errno with the message. */
static int read_line(struct reader *r, struct csv *t, char *buf, struct hb_err *e)
{
    char *s = buf;
    while (*s == ' ' || *s == '\t')
        s++;
    size_t len = strlen(s);
    while (len && (s[len - 1] == '\n' || s[len - 1] == '\r' || s[len - 1] == ' '))
        s[--len] = 0;
    if (!*s)
        return 0;
    if (!strcmp(s, "overrun")) {
        r->gap_pending = true;
        return 0;
    }
    double val[CSV_MAX_COLS + 1];
    int nv = parse_numbers(r, s, val, e);
    if (nv < 0)
        return nv;
    for (int q = 0; q < NQ; q++)
        if (r->m->column[q] > nv)
            return hb_err_set(e, -EINVAL, "%s:%d: %d columns, but the map puts %s in column "
                                           "%d",
                               r->path, r->lineno, nv, quantities[q].name, r->m->column[q]);
    long long idx;
    int rc = sample_index(r, val, &idx, e);
    if (rc < 0)
        return rc;
    if (r->gap_pending && t->nrows && (rc = at_gap(r, t, e)) < 0)
        return rc;
    r->gap_pending = false;
    if ((rc = append_row(r, t, idx, val, e)) < 0)
        return rc;
    r->n_index = idx + 1;
    return 0;
}

/* After gaps (overrun = skip): t keeps the longest stretch without one, and note says
 * what was dropped. */
static void keep_longest(const struct reader *r, struct csv *t, char *note, size_t notelen)
{
    size_t dropped = t->nrows - r->best_n;
    memmove(t->v, t->v + r->best_from * (size_t)t->ncols,
            r->best_n * (size_t)t->ncols * sizeof *t->v);
    memmove(t->line, t->line + r->best_from, r->best_n * sizeof *t->line);
    if (note && notelen)
        snprintf(note, notelen,
                 "%s: %d gap%s (the first before line %d): kept lines %d .. %d, the longest "
                 "stretch without one, and dropped %zu samples",
                 r->path, r->gaps, r->gaps > 1 ? "s" : "", r->first_gap_line, t->line[0],
                 t->line[r->best_n - 1], dropped);
    t->nrows = r->best_n;
}

int halsampler_load(struct csv *t, const char *path, const char *map, char *note,
                    size_t notelen, struct hb_err *e)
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
    struct reader r = {.m = &m, .path = path, .map = map, .last_tag = -1};
    name_columns(t, &r);
    char *buf = NULL;
    size_t bcap = 0;
    while (rc == 0 && getline(&buf, &bcap, f) >= 0) {
        r.lineno++;
        rc = read_line(&r, t, buf, e);
    }
    if (rc == 0 && ferror(f))
        rc = hb_err_set(e, -EIO, "%s: read error", path);
    if (rc == 0) {
        end_stretch(&r, t->nrows);
        if (r.gaps)
            keep_longest(&r, t, note, notelen);
        if (t->nrows < 2)
            rc = hb_err_set(e, -EINVAL, "%s: %zu samples: too few", path, t->nrows);
    }
    free(buf);
    fclose(f);
    if (rc < 0)
        csv_free(t);
    return rc;
}
