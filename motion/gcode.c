#include "motion/gcode.h"

#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

struct out {
    char *buf;
    size_t len, n;
    bool full;
};

static void put(struct out *o, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void put(struct out *o, const char *fmt, ...)
{
    if (o->full)
        return;
    va_list ap;
    va_start(ap, fmt);
    int w = vsnprintf(o->buf + o->n, o->len - o->n, fmt, ap);
    va_end(ap);
    if (w < 0 || (size_t)w >= o->len - o->n)
        o->full = true;
    else
        o->n += (size_t)w;
}

/* mm with a nanometre's digits: the interpreter reads doubles. */
static double mm(double m)
{
    double v = m * 1e3;
    return fabs(v) < 5e-7 ? 0 : v;
}

static void words(struct out *o, const char *letters, int n, const double *p, const double *org)
{
    for (int k = 0; k < n; k++)
        put(o, " %c%.6f", letters[k], mm(org[k] + p[k]));
}

static void piece(struct out *o, const struct path *p, const struct path_piece *pc,
                  const char *letters, const double *org)
{
    int n = p->spec.n_axes;
    if (!pc->arc) {
        put(o, "G1");
        words(o, letters, n, pc->p1, org);
        put(o, "\n");
        return;
    }
    double end[MOTION_MAX_AXES];
    for (int k = 0; k < n; k++)
        end[k] = pc->p1[k];
    double turns = fabs(pc->a1_rad - pc->a0_rad) / (2 * M_PI);
    put(o, "%s", pc->sigma > 0 ? "G3" : "G2");
    words(o, letters, n, end, org);
    put(o, " I%.6f J%.6f", mm(pc->c[0] - pc->p0[0]), mm(pc->c[1] - pc->p0[1]));
    /* A whole number of turns returns to its start: P says how many. */
    if (turns > 0.999999)
        put(o, " P%ld", lround(turns));
    put(o, "\n");
}

int path_gcode(const struct path *p, const double origin_m[], const char *letters,
               const char *title, char *out, size_t len, struct hb_err *e)
{
    int n = p->spec.n_axes;
    if ((int)strlen(letters) < n)
        return hb_err_set(e, -EINVAL, "path_gcode: %d axes, %zu letters", n, strlen(letters));
    for (int k = 0; k < n; k++)
        if (!strchr("XYZABCUVW", letters[k]))
            return hb_err_set(e, -EINVAL, "path_gcode: '%c' is not an axis word of RS274NGC",
                               letters[k]);
    struct out o = {.buf = out, .len = len};
    if (len)
        out[0] = 0;
    put(&o, "(%s)\n", title);
    put(&o, "(%s of motion/path.h, written by motion/gcode.c)\n", path_kind_name(p->spec.kind));
    /* mm, the XY plane, absolute, feed per minute; a square stops at its corners. */
    put(&o, "G21 G17 G90 G94 %s\n", p->spec.kind == PATH_SQUARE ? "G61" : "G64");
    put(&o, "F%.6f\n", p->spec.feed_mps * 60e3);
    /* Where the axes rest: no motion on the machine, and the interpreter's start for
     * a check that runs the program from its own origin. */
    put(&o, "G0");
    words(&o, letters, p->spec.n_axes, p->spec.start_m, origin_m);
    put(&o, "\n");
    for (int i = 0; i < p->nspans; i++) {
        const struct path_span *sp = &p->spans[i];
        if (!sp->npieces) {
            put(&o, "(a dwell of %.6g s left out: LinuxCNC times G4 by the wall clock)\n",
                sp->t1_s - sp->t0_s);
            continue;
        }
        if (p->spec.kind == PATH_CIRCLE)
            put(&o, "(run %d: %s)\n", sp->run + 1, path_dir_name(sp->dir));
        for (int j = 0; j < sp->npieces; j++)
            piece(&o, p, &p->pieces[sp->piece + j], letters, origin_m);
    }
    put(&o, "M2\n");
    if (o.full)
        return hb_err_set(e, -ENOSPC, "path_gcode: the program does not fit in %zu bytes", len);
    return (int)o.n;
}
