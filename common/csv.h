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
int csv_load(struct csv *t, const char *path, struct hil_err *e);

/* Column index of name, or -1. */
int csv_col(const struct csv *t, const char *name);

/* -EINVAL naming the first of the required (NULL-terminated) columns that is missing. */
int csv_require(const struct csv *t, const char *const *names, struct hil_err *e);

/* Checks that column col increases by a constant step (within 0.1 % of
 * the step); *step gets it. -EINVAL naming the first line that breaks it. */
int csv_uniform(const struct csv *t, int col, double *step, struct hil_err *e);

static inline double csv_at(const struct csv *t, size_t row, int col)
{
    return t->v[row * (size_t)t->ncols + (size_t)col];
}

void csv_free(struct csv *t);

#endif
