/* csv: numeric CSV tables with a header line, read whole into memory.
 *
 * For measured data (`t_s,u_V,x_motor_m,x_table_m[,x_ref_m]`) and command sequences
 * (`t_s,u_V`): every row must have one number per header column; a bad row is an
 * error naming its line number and column. Blank lines and lines starting with '#'
 * are skipped.
 *
 *     struct csv t;
 *     if (csv_load(&t, "data.csv", &e) < 0) die(e.msg);
 *     int iu = csv_col(&t, "u_V");
 *     for (size_t r = 0; r < t.nrows; r++) use(csv_at(&t, r, iu));
 *     csv_free(&t);
 */
#ifndef HIL_COMMON_CSV_H
#define HIL_COMMON_CSV_H

#include <stddef.h>

#include "common/err.h"

#define CSV_MAX_COLS 32
/* At most this many values (rows times columns, 512 MiB of doubles): 11 minutes of
 * five columns at 10 kHz. The file itself is at most INFILE_MAX_DATA bytes. */
#define CSV_MAX_VALUES (1 << 26)

struct csv {
    char path[256];
    int ncols;
    int header_line; /* file line of the header */
    char names[CSV_MAX_COLS][32];
    size_t nrows;
    double *v;    /* nrows * ncols, row-major */
    int *line;    /* file line of each row */
};

/* path must be a regular file (common/infile.h: not a directory or a device) of at
 * most INFILE_MAX_DATA bytes. Returns 0, -ENOENT or another errno of open, -EISDIR,
 * -EINVAL (not a regular file; no header, duplicate column, bad row: message with
 * path:line and column), -EFBIG (too large), -EIO, -ENOMEM. */
int csv_load(struct csv *t, const char *path, struct hb_err *e);

/* csv_load with flags. CSV_EMPTY_NAN: an empty field is a missing value, read as NaN
 * (a record with a sensor that is not fitted leaves its column empty); anything else
 * that is not a finite number is still an error. */
#define CSV_EMPTY_NAN 1u
int csv_load_flags(struct csv *t, const char *path, unsigned flags, struct hb_err *e);

/* Column index of name, or -1. */
int csv_col(const struct csv *t, const char *name);

/* -EINVAL naming the first of the required (NULL-terminated) columns that is missing. */
int csv_require(const struct csv *t, const char *const *names, struct hb_err *e);

/* Timestamps of a real record: column col samples the grid t0 + k step, k the row.
 * A real DAQ's timestamps jitter (clock quantisation, a float32 time, software
 * timestamps), so the grid is the least-squares line through all rows, not the first
 * two. Refused, naming the first row that breaks it: a value that does not increase (a
 * reversal), an increment above 1.5 times the median increment (a gap: lost samples),
 * or a timestamp farther than CSV_GRID_MAX_DEV steps from the line (drift: the record's
 * clock is not uniform). *t0 (may be NULL) and *step get the line; *max_dev (may be
 * NULL) the largest deviation from it, in steps. Returns 0 or -EINVAL. */
#define CSV_GRID_MAX_DEV 0.1
int csv_grid(const struct csv *t, int col, double *t0, double *step, double *max_dev,
             struct hb_err *e);

/* csv_grid without the intercept and deviation. */
int csv_uniform(const struct csv *t, int col, double *step, struct hb_err *e);

static inline double csv_at(const struct csv *t, size_t row, int col)
{
    return t->v[row * (size_t)t->ncols + (size_t)col];
}

void csv_free(struct csv *t);

#endif
