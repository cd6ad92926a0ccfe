/* infile: opening a file the user named as input (a scenario, a params file, a CSV,
 * a run log), so that what is read is a regular file of a bounded size.
 *
 * A directory, /dev/zero, a FIFO or a terminal given where a file is expected would
 * otherwise read as empty (and the program would carry on with defaults) or never
 * end. infile_open() opens the path first and checks the open descriptor (fstat), so
 * the check and the read concern the same file even if the name is replaced in
 * between. The limit is the caller's: a few MiB for INI files, more for data.
 *
 *     FILE *f;
 *     if (infile_open(&f, path, INFILE_MAX_INI, &e) < 0) return e;   // message names path
 *     ... fgets(..., f) ...
 *     fclose(f);
 *
 * Thread-safe (no state). */
#ifndef HIL_COMMON_INFILE_H
#define HIL_COMMON_INFILE_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "common/err.h"

/* Limits of the bench's inputs. A scenario or params file is a few kB. A CSV of 10 s
 * at 10 kHz is about 12 MB; a run.lcm of 10^6 frames about 400 MB. */
#define INFILE_MAX_INI ((int64_t)1 << 20)
#define INFILE_MAX_DATA ((int64_t)1 << 30)

/* Opens path for reading. Returns 0 with *f set, or -ENOENT/-EACCES/... (cannot
 * open), -EISDIR (a directory), -EINVAL (not a regular file: a device, FIFO or
 * socket; or empty: 0 bytes, which is also what pseudo-files of /proc and /sys
 * report, some of which block a read), -EFBIG (larger than max_bytes); the message
 * names the path and what it is. *size (may be NULL) gets the file's length. */
int infile_open(FILE **f, const char *path, int64_t max_bytes, int64_t *size,
                struct hb_err *e);

/* Reads the whole of path (checked as infile_open does) into a malloc'd buffer with
 * one NUL byte after the data (so text parsers may treat it as a string; *len does
 * not count it). Returns 0, or the errors of infile_open, -EIO, -ENOMEM. */
int infile_read(const char *path, int64_t max_bytes, uint8_t **buf, size_t *len,
                struct hb_err *e);

/* infile_read of a file this program wrote itself and reads back (a campaign case's
 * summary.json or result.json): a symbolic link at path is refused, not followed
 * (O_NOFOLLOW), and so is a file another user owns, so that what is read, and may be
 * quoted, is ours. Returns as infile_read, and -ELOOP (a link), -EPERM (another
 * user's file). */
int infile_read_own(const char *path, int64_t max_bytes, uint8_t **buf, size_t *len,
                    struct hb_err *e);

#endif
