/* Fuzz target: the CSV reader (csv_load, common/csv.h) with the checks hil replay makes
 * on a command CSV (csv_require, csv_uniform). Input: the bytes of a CSV file. */
#include <math.h>
#include <string.h>

#include "common/csv.h"
#include "tests/fuzz/fuzz.h"

int fuzz_csv(const uint8_t *data, size_t size)
{
    char path[64];
    int fd = fuzz_memfile(data, size, path, sizeof path);
    if (fd < 0)
        return 0;
    struct csv t;
    struct hb_err e;
    if (csv_load(&t, path, &e) == 0) {
        FUZZ_ASSERT(t.ncols >= 1 && t.ncols <= CSV_MAX_COLS && t.nrows >= 1);
        FUZZ_ASSERT(t.nrows * (size_t)t.ncols <= CSV_MAX_VALUES);
        for (size_t r = 0; r < t.nrows; r++) {
            FUZZ_ASSERT(t.line[r] > t.header_line && (r == 0 || t.line[r] > t.line[r - 1]));
            for (int c = 0; c < t.ncols; c++)
                FUZZ_ASSERT(isfinite(csv_at(&t, r, c)));
        }
        for (int c = 0; c < t.ncols; c++)
            FUZZ_ASSERT(t.names[c][0] && csv_col(&t, t.names[c]) == c);
        if (csv_require(&t, (const char *[]){"t_s", "u_V", NULL}, &e) == 0) {
            double step = NAN;
            if (csv_uniform(&t, csv_col(&t, "t_s"), &step, &e) == 0)
                FUZZ_ASSERT(step > 0 && isfinite(step));
        }
        csv_free(&t);
    }
    close(fd);
    return 0;
}

FUZZ_ENTRY(csv)
