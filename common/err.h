/* err: one clear error message carried out of a library call.
 *
 * Libraries in this project never print and never exit: they return 0 or a
 * negative errno, and where a user must be told what is wrong they also fill
 * a struct hb_err the caller owns. The caller (a daemon's main.c, the hil
 * command, a test) decides what to print.
 *
 *     struct hb_err e = {0};
 *     int rc = shm_ring_attach(&r, "/hil.x.cmd", &spec, &e);
 *     if (rc < 0) {
 *         fprintf(stderr, "plantd: %s\n", e.msg);
 *         return 1;
 *     }
 *
 * A NULL struct hb_err * is allowed everywhere: the code is still returned.
 */
#ifndef HIL_COMMON_ERR_H
#define HIL_COMMON_ERR_H

#include <stddef.h>

struct hb_err {
    char msg[1024];
};

/* Formats the message into e (when e is not NULL) and returns code, so that
 * `return hb_err_set(e, -EINVAL, "...", ...);` reads as one statement. */
int hb_err_set(struct hb_err *e, int code, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* Prepends "prefix: " to an existing message (e.g. a file name). Returns code. */
int hb_err_prefix(struct hb_err *e, int code, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

#endif
