/* path: plans a path's timeline once (path_init) and evaluates it as a function of
 * time (path_eval, path_where), with its geometry's distance and bounds.
 *
 * A path is a list of spans in time, each a move or a dwell. A move runs one
 * trapezoidal profile s(t) from rest to rest over a chain of pieces (straight
 * segments, arcs) laid end to end along its arc length. Pieces join with a common
 * tangent, so position and velocity are continuous; the lead arcs and the circle
 * meet where their centres and the joint lie on one line.
 *
 * Rounding: a piece is evaluated from its nearer end (the distance done or the
 * distance left, which the profile computes from the end in the deceleration), so a
 * move ends on its end point exactly, and a square's corners are the corners. */
#include "motion/path.h"

#include <errno.h>
#include <float.h>
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#define DEG (M_PI / 180)
#define REVOLUTIONS_MAX 1000000

/* ---- names ---- */

const char *path_kind_name(enum path_kind k)
{
    switch (k) {
    case PATH_LINE:
        return "line";
    case PATH_CIRCLE:
        return "circle";
    case PATH_SQUARE:
        return "square";
    }
    return "?";
}

const char *path_dir_name(enum path_dir d)
{
    switch (d) {
    case PATH_CW:
        return "cw";
    case PATH_CCW:
        return "ccw";
    case PATH_BOTH:
        return "both";
    }
    return "?";
}

const char *path_seg_name(enum path_seg s)
{
    switch (s) {
    case PATH_SEG_REST:
        return "rest";
    case PATH_SEG_LEAD_IN:
        return "lead-in";
    case PATH_SEG_CIRCLE:
        return "circle";
    case PATH_SEG_LEAD_OUT:
        return "lead-out";
    case PATH_SEG_DWELL:
        return "dwell";
    case PATH_SEG_LINE:
        return "line";
    case PATH_SEG_SIDE:
        return "side";
    case PATH_SEG_DONE:
        return "done";
    }
    return "?";
}

/* ---- the spec: one table for the checks of its scalar fields ---- */

#define KIND(k) (1u << (k))
#define ALL_KINDS (KIND(PATH_LINE) | KIND(PATH_CIRCLE) | KIND(PATH_SQUARE))

/* The plausible ranges: orders of magnitude around any machine's, as plant/params.c
 * keeps them, so that a typo (1e300, 1e-300) is refused here rather than met as an
 * overflow or a move of 1e298 s. start_s and the lower bound of feed_mps are the
 * scenario's ([motion] start_s, velocity_mps). */
static const struct field {
    const char *name;
    size_t off;
    unsigned kinds; /* the kinds it belongs to; the others ignore it */
    double lo, hi;
    const char *what;
} fields[] = {
    {"start_s", offsetof(struct path_spec, start_s), ALL_KINDS, 0, 1e6, "the start time [s]"},
    {"feed_mps", offsetof(struct path_spec, feed_mps), ALL_KINDS, 1e-9, 100,
     "the feed along the path [m/s]"},
    {"accel_mps2", offsetof(struct path_spec, accel_mps2), ALL_KINDS, 1e-6, 1e6,
     "the acceleration along the path [m/s^2]"},
    {"radius_m", offsetof(struct path_spec, radius_m), KIND(PATH_CIRCLE), 1e-6, 100,
     "the circle's radius [m]"},
    {"start_angle_deg", offsetof(struct path_spec, start_angle_deg), KIND(PATH_CIRCLE), -1e6,
     1e6, "the angle where the lead-in meets the circle [deg]"},
    {"dwell_s", offsetof(struct path_spec, dwell_s), KIND(PATH_CIRCLE) | KIND(PATH_SQUARE), 0,
     1e6, "the rest between two moves [s]"},
    {"side_m", offsetof(struct path_spec, side_m), KIND(PATH_SQUARE), 1e-6, 100,
     "the square's side [m]"},
};

/* Positions and a line's offsets [m]. */
#define POS_MAX_M 1e3

/* "(x, y, ...)" of n values into buf. */
static const char *fmt_vec(char *buf, size_t size, const double *v, int n)
{
    size_t at = 0;
    for (int k = 0; k < n && at < size; k++)
        at += (size_t)snprintf(buf + at, size - at, "%s%g", k ? ", " : "(", v[k]);
    if (at < size)
        snprintf(buf + at, size - at, ")");
    return buf;
}

void path_spec_default(struct path_spec *s)
{
    memset(s, 0, sizeof *s);
    s->n_axes = 2;
    s->revolutions = 1;
    s->dir = PATH_CCW;
    s->corner = PATH_CORNER_EXACT_STOP;
}

static int check_spec(const struct path_spec *s, struct hb_err *e)
{
    if (s->kind != PATH_LINE && s->kind != PATH_CIRCLE && s->kind != PATH_SQUARE)
        return hb_err_set(e, -EINVAL,
                           "path: kind = %d: must be PATH_LINE (%d), PATH_CIRCLE (%d) or "
                           "PATH_SQUARE (%d)",
                           (int)s->kind, PATH_LINE, PATH_CIRCLE, PATH_SQUARE);
    const char *kn = path_kind_name(s->kind);
    int nmin = s->kind == PATH_LINE ? 1 : 2;
    if (s->n_axes < nmin || s->n_axes > MOTION_MAX_AXES)
        return hb_err_set(e, -EINVAL, "%s: n_axes = %d: must be %d to %d%s", kn, s->n_axes,
                           nmin, MOTION_MAX_AXES,
                           nmin > 1 ? " (it lies in the plane of axes 0 and 1)" : "");
    for (size_t i = 0; i < sizeof fields / sizeof fields[0]; i++) {
        const struct field *f = &fields[i];
        double v = *(const double *)((const char *)s + f->off);
        if ((f->kinds & KIND(s->kind)) && !(v >= f->lo && v <= f->hi))
            return hb_err_set(e, -EINVAL, "%s: %s = %g: %s must be in [%g, %g]", kn, f->name,
                               v, f->what, f->lo, f->hi);
    }
    for (int k = 0; k < s->n_axes; k++)
        if (!(fabs(s->start_m[k]) <= POS_MAX_M))
            return hb_err_set(e, -EINVAL,
                               "%s: start_m[%d] = %g: the start position of axis %d [m] must "
                               "be in [%g, %g]",
                               kn, k, s->start_m[k], k, -POS_MAX_M, POS_MAX_M);
    switch (s->kind) {
    case PATH_LINE: {
        double len2 = 0;
        for (int k = 0; k < s->n_axes; k++) {
            if (!(fabs(s->delta_m[k]) <= POS_MAX_M))
                return hb_err_set(e, -EINVAL,
                                   "line: delta_m[%d] = %g: the end point's offset on axis "
                                   "%d [m] must be in [%g, %g]",
                                   k, s->delta_m[k], k, -POS_MAX_M, POS_MAX_M);
            len2 += s->delta_m[k] * s->delta_m[k];
        }
        /* 1 nm: below it a move is rounding, not a line */
        if (!(len2 >= 1e-18)) {
            char v[160];
            return hb_err_set(e, -EINVAL,
                               "line: delta_m = %s: the line's length %g m must be at least "
                               "1e-9 m",
                               fmt_vec(v, sizeof v, s->delta_m, s->n_axes), sqrt(len2));
        }
        break;
    }
    case PATH_CIRCLE: {
        if (s->revolutions < 1 || s->revolutions > REVOLUTIONS_MAX)
            return hb_err_set(e, -EINVAL, "circle: revolutions = %d: must be 1 to %d",
                               s->revolutions, REVOLUTIONS_MAX);
        /* The feed holds on the whole evaluated circle: the ramp F^2 / 2A ends in the
         * lead-in of length pi R / 2 (and starts again in the lead-out). The slack of
         * 1e-12 lets a spec made to fit exactly pass its own rounding; the speed on the
         * circle is then off by 1e-12 at most. The bounds in the message are rounded
         * outward, so that each value as printed is accepted. */
        double F = s->feed_mps, A = s->accel_mps2, R = s->radius_m;
        double ramp = F * F / (2 * A), lead = M_PI * R / 2;
        if (!(ramp <= lead * (1 + 1e-12)))
            return hb_err_set(
                e, -EINVAL,
                "circle: feed_mps = %g at accel_mps2 = %g needs %g m to reach the feed, "
                "more than the lead-in arc of radius_m = %g (pi R / 2 = %g m): raise "
                "accel_mps2 to >= %.6g or radius_m to >= %.6g, or lower feed_mps to <= %.6g",
                F, A, ramp, R, lead, F * F / (M_PI * R) * (1 + 1e-5),
                F * F / (M_PI * A) * (1 + 1e-5), sqrt(M_PI * R * A) * (1 - 1e-5));
        break;
    }
    case PATH_SQUARE:
        if (s->corner != PATH_CORNER_EXACT_STOP)
            return hb_err_set(e, -EINVAL,
                               "square: corner = %d: must be PATH_CORNER_EXACT_STOP (%d), "
                               "the only corner behaviour",
                               (int)s->corner, PATH_CORNER_EXACT_STOP);
        break;
    }
    if (s->kind != PATH_LINE && s->dir != PATH_CW && s->dir != PATH_CCW && s->dir != PATH_BOTH)
        return hb_err_set(
            e, -EINVAL, "%s: dir = %d: must be PATH_CW (%d), PATH_CCW (%d) or PATH_BOTH (%d)",
            kn, (int)s->dir, PATH_CW, PATH_CCW, PATH_BOTH);
    return 0;
}

/* ---- planning ---- */

static void set_plane(double x[], const struct path_spec *s, double x0, double x1)
{
    for (int k = 0; k < s->n_axes; k++)
        x[k] = s->start_m[k];
    x[0] = x0;
    x[1] = x1;
}

static void add_line(struct path *p, enum path_seg seg, const double a[], const double b[])
{
    struct path_piece *q = &p->pieces[p->npieces++];
    double len2 = 0;
    q->seg = seg;
    for (int k = 0; k < p->spec.n_axes; k++) {
        q->p0[k] = a[k];
        q->p1[k] = b[k];
        len2 += (b[k] - a[k]) * (b[k] - a[k]);
    }
    q->len_m = sqrt(len2);
}

/* An arc about c of radius r from angle a0 to a1 = a0 + sigma len / r. */
static void add_arc(struct path *p, enum path_seg seg, const double c[2], double r, double a0,
                    double a1, double sigma, double len)
{
    struct path_piece *q = &p->pieces[p->npieces++];
    q->arc = 1;
    q->seg = seg;
    q->c[0] = c[0];
    q->c[1] = c[1];
    q->r_m = r;
    q->a0_rad = a0;
    q->a1_rad = a1;
    q->sigma = sigma;
    q->len_m = len;
    set_plane(q->p0, &p->spec, c[0] + r * cos(a0), c[1] + r * sin(a0));
    set_plane(q->p1, &p->spec, c[0] + r * cos(a1), c[1] + r * sin(a1));
}

/* The move over the pieces [first, npieces), from *t; *t becomes its end. A trapezoid
 * when the ramps fit (len >= F^2 / A), else a triangle peaking at sqrt(A len). */
static void add_move(struct path *p, double *t, int first, int run, int side, enum path_dir dir)
{
    struct path_span *m = &p->spans[p->nspans++];
    double F = p->spec.feed_mps, A = p->spec.accel_mps2, len = 0;
    for (int i = first; i < p->npieces; i++) {
        p->pieces[i].s0_m = len;
        len += p->pieces[i].len_m;
    }
    m->piece = first;
    m->npieces = p->npieces - first;
    m->run = run;
    m->side = side;
    m->dir = dir;
    m->len_m = len;
    m->a_mps2 = A;
    if (len >= F * F / A) {
        m->v_mps = F;
        m->ta_s = F / A;
        m->da_m = F * F / (2 * A);
        m->tc_s = fmax(0, (len - 2 * m->da_m) / F);
    } else {
        m->v_mps = sqrt(A * len);
        m->ta_s = m->v_mps / A;
        m->da_m = len / 2;
        m->tc_s = 0;
    }
    m->t0_s = *t;
    m->t1_s = *t + 2 * m->ta_s + m->tc_s;
    *t = m->t1_s;
}

static void add_dwell(struct path *p, double *t, const double at[], int run, int side,
                      enum path_dir dir)
{
    if (!(p->spec.dwell_s > 0))
        return;
    struct path_span *m = &p->spans[p->nspans++];
    m->run = run;
    m->side = side;
    m->dir = dir;
    for (int k = 0; k < p->spec.n_axes; k++)
        m->at_m[k] = at[k];
    m->t0_s = *t;
    m->t1_s = *t + p->spec.dwell_s;
    *t = m->t1_s;
}

/* ISO 230-4 with the lead arcs of a ballbar: C the centre, phi0 the start angle,
 * M = C + R/2 e(phi0) the lead arcs' centre. Lead-in: about M from C (angle
 * phi0 - sigma pi) to P0 = C + R e(phi0) (angle phi0); the circle: about C from phi0,
 * 2 pi revolutions; lead-out: about M from P0 on to C. At P0 both circles' centres lie
 * on the ray from C through P0, so the arcs are tangent there, and in the direction of
 * travel sigma (-sin phi0, cos phi0) on both. Lead-in and lead-out make one circle. */
static void plan_circle(struct path *p, double *t)
{
    const struct path_spec *s = &p->spec;
    double R = s->radius_m, r = R / 2, phi0 = fmod(s->start_angle_deg, 360) * DEG;
    double c[2] = {s->start_m[0], s->start_m[1]};
    double mid[2] = {c[0] + r * cos(phi0), c[1] + r * sin(phi0)};
    double full = 2 * M_PI * s->revolutions;
    int nruns = s->dir == PATH_BOTH ? 2 : 1;
    for (int run = 0; run < nruns; run++) {
        enum path_dir dir = s->dir == PATH_BOTH ? (run ? PATH_CCW : PATH_CW) : s->dir;
        double sigma = dir == PATH_CCW ? 1 : -1;
        int first = p->npieces;
        if (run)
            add_dwell(p, t, s->start_m, run, -1, dir);
        add_arc(p, PATH_SEG_LEAD_IN, mid, r, phi0 - sigma * M_PI, phi0, sigma, M_PI * r);
        add_arc(p, PATH_SEG_CIRCLE, c, R, phi0, phi0 + sigma * full, sigma, full * R);
        add_arc(p, PATH_SEG_LEAD_OUT, mid, r, phi0, phi0 + sigma * M_PI, sigma, M_PI * r);
        add_move(p, t, first, run, -1, dir);
    }
    for (int k = 0; k < s->n_axes; k++)
        p->end_m[k] = s->start_m[k];
}

/* Corners q0 = start, q1 = q0 + (side, 0), q2 = q0 + (side, side), q3 = q0 + (0, side):
 * CCW travels q0 q1 q2 q3 q0, CW q0 q3 q2 q1 q0, so both runs trace one square. */
static void plan_square(struct path *p, double *t)
{
    const struct path_spec *s = &p->spec;
    double x0 = s->start_m[0], y0 = s->start_m[1], L = s->side_m;
    double q[4][MOTION_MAX_AXES];
    set_plane(q[0], s, x0, y0);
    set_plane(q[1], s, x0 + L, y0);
    set_plane(q[2], s, x0 + L, y0 + L);
    set_plane(q[3], s, x0, y0 + L);
    int nruns = s->dir == PATH_BOTH ? 2 : 1;
    for (int run = 0; run < nruns; run++) {
        enum path_dir dir = s->dir == PATH_BOTH ? (run ? PATH_CCW : PATH_CW) : s->dir;
        int step = dir == PATH_CCW ? 1 : 3;
        for (int k = 0; k < 4; k++) {
            const double *a = q[(k * step) % 4], *b = q[((k + 1) * step) % 4];
            if (run || k)
                add_dwell(p, t, a, run, k ? k - 1 : -1, dir);
            int first = p->npieces;
            add_line(p, PATH_SEG_SIDE, a, b);
            add_move(p, t, first, run, k, dir);
        }
    }
    for (int k = 0; k < s->n_axes; k++)
        p->end_m[k] = q[0][k];
}

static void plan_line(struct path *p, double *t)
{
    const struct path_spec *s = &p->spec;
    for (int k = 0; k < s->n_axes; k++)
        p->end_m[k] = s->start_m[k] + s->delta_m[k];
    add_line(p, PATH_SEG_LINE, s->start_m, p->end_m);
    add_move(p, t, 0, 0, -1, 0);
}

int path_init(struct path *p, const struct path_spec *s, struct hb_err *e)
{
    memset(p, 0, sizeof *p);
    int rc = check_spec(s, e);
    if (rc < 0)
        return rc;
    p->spec = *s;
    double t = s->start_s;
    switch (s->kind) {
    case PATH_LINE:
        plan_line(p, &t);
        break;
    case PATH_CIRCLE:
        plan_circle(p, &t);
        break;
    case PATH_SQUARE:
        plan_square(p, &t);
        break;
    }
    p->end_s = t;
    /* Every span must last: within the ranges a move always does, but a dwell of
     * 1e-300 s vanishes in the rounding of its start time. */
    for (int i = 0; i < p->nspans; i++) {
        const struct path_span *m = &p->spans[i];
        if (isfinite(m->t1_s) && m->t1_s > m->t0_s)
            continue;
        if (!m->npieces)
            return hb_err_set(e, -EINVAL,
                               "%s: dwell_s = %g: vanishes in the rounding of its start at "
                               "%.17g s; make it 0 or at least %g",
                               path_kind_name(s->kind), s->dwell_s, m->t0_s,
                               4 * DBL_EPSILON * fabs(m->t0_s));
        return hb_err_set(e, -EINVAL,
                           "%s: start_s = %g, feed_mps = %g, accel_mps2 = %g: move %d from "
                           "%.17g s to %.17g s over %g m does not fit in a double",
                           path_kind_name(s->kind), s->start_s, s->feed_mps, s->accel_mps2, i,
                           m->t0_s, m->t1_s, m->len_m);
    }
    return 0;
}

/* ---- evaluation ---- */

/* The profile tau into move m: distance done, distance left, speed, acceleration. The
 * deceleration is written from the end, so that the move ends with left = 0 exactly. */
static void profile(const struct path_span *m, double tau, double *s, double *left, double *v,
                    double *a)
{
    double A = m->a_mps2, T = 2 * m->ta_s + m->tc_s;
    if (!(tau > 0)) {
        *s = *v = *a = 0;
        *left = m->len_m;
    } else if (tau < m->ta_s) {
        *s = 0.5 * A * tau * tau;
        *left = m->len_m - *s;
        *v = A * tau;
        *a = A;
    } else if (tau < m->ta_s + m->tc_s) {
        *s = m->da_m + m->v_mps * (tau - m->ta_s);
        *left = m->len_m - *s;
        *v = m->v_mps;
        *a = 0;
    } else if (tau < T) {
        double r = T - tau;
        *left = 0.5 * A * r * r;
        *s = m->len_m - *left;
        *v = A * r;
        *a = -A;
    } else {
        *s = m->len_m;
        *left = *v = *a = 0;
    }
}

/* What is active at t: the span (NULL before the first and from the end on), the piece,
 * the distance into it (u) and left of it (w), the profile. */
struct at {
    const struct path_span *m;
    const struct path_piece *q;
    int done;
    double s, u, w, v, a;
};

static void locate(const struct path *p, double t, struct at *at)
{
    memset(at, 0, sizeof *at);
    if (!(t >= p->spans[0].t0_s))
        return; /* before the start (or t is NaN): at rest */
    if (t >= p->end_s) {
        at->done = 1;
        return;
    }
    int lo = 0, hi = p->nspans - 1; /* the last span with t0 <= t */
    while (lo < hi) {
        int mid = (lo + hi + 1) / 2;
        if (p->spans[mid].t0_s <= t)
            lo = mid;
        else
            hi = mid - 1;
    }
    const struct path_span *m = at->m = &p->spans[lo];
    if (!m->npieces)
        return;
    double left;
    profile(m, t - m->t0_s, &at->s, &left, &at->v, &at->a);
    int i = m->piece, last = m->piece + m->npieces - 1;
    while (i < last && at->s >= p->pieces[i + 1].s0_m)
        i++;
    const struct path_piece *q = at->q = &p->pieces[i];
    at->u = fmax(0, at->s - q->s0_m);
    at->w = fmax(0, i == last ? left : q->s0_m + q->len_m - at->s);
}

static double arc_angle(const struct path_piece *q, double u, double w)
{
    return u <= w ? q->a0_rad + q->sigma * u / q->r_m : q->a1_rad - q->sigma * w / q->r_m;
}

void path_eval(const struct path *p, double t_s, double pos[], double vel[], double acc[])
{
    int n = p->spec.n_axes;
    struct at at;
    locate(p, t_s, &at);
    for (int k = 0; k < n; k++) {
        if (vel)
            vel[k] = 0;
        if (acc)
            acc[k] = 0;
    }
    if (!at.q) {
        const double *x = at.m ? at.m->at_m : at.done ? p->end_m : p->spec.start_m;
        for (int k = 0; k < n; k++)
            pos[k] = x[k];
        return;
    }
    const struct path_piece *q = at.q;
    if (!q->arc) {
        for (int k = 0; k < n; k++) {
            double d = q->p1[k] - q->p0[k], dir = d / q->len_m;
            pos[k] = at.u <= at.w ? q->p0[k] + d * (at.u / q->len_m)
                                  : q->p1[k] - d * (at.w / q->len_m);
            if (vel)
                vel[k] = dir * at.v;
            if (acc)
                acc[k] = dir * at.a;
        }
        return;
    }
    double ang = arc_angle(q, at.u, at.w), c = cos(ang), s = sin(ang), sg = q->sigma;
    for (int k = 2; k < n; k++)
        pos[k] = q->p0[k];
    pos[0] = q->c[0] + q->r_m * c;
    pos[1] = q->c[1] + q->r_m * s;
    /* d/dt of r e(ang) with dang/dt = sigma v / r: tangential sigma v (-s, c); the
     * acceleration adds the centripetal -(v^2 / r) (c, s). */
    if (vel) {
        vel[0] = -sg * at.v * s;
        vel[1] = sg * at.v * c;
    }
    if (acc) {
        double cen = at.v * at.v / q->r_m;
        acc[0] = -sg * at.a * s - cen * c;
        acc[1] = sg * at.a * c - cen * s;
    }
}

double path_end_s(const struct path *p)
{
    return p->end_s;
}

void path_where(const struct path *p, double t_s, struct path_where *w)
{
    const struct path_spec *s = &p->spec;
    struct at at;
    locate(p, t_s, &at);
    memset(w, 0, sizeof *w);
    w->side = w->rev = -1;
    w->theta_deg = NAN;
    if (s->kind == PATH_CIRCLE) {
        w->centre_m[0] = s->start_m[0];
        w->centre_m[1] = s->start_m[1];
        w->radius_m = s->radius_m;
    }
    if (!at.m) {
        const struct path_span *m = &p->spans[at.done ? p->nspans - 1 : 0];
        w->seg = at.done ? PATH_SEG_DONE : PATH_SEG_REST;
        w->dir = m->dir;
        w->run = m->run;
        return;
    }
    w->dir = at.m->dir;
    w->run = at.m->run;
    w->side = at.m->side;
    if (!at.q) {
        w->seg = PATH_SEG_DWELL;
        return;
    }
    w->seg = at.q->seg;
    w->s_m = at.s;
    if (w->seg == PATH_SEG_CIRCLE) {
        double per = 2 * M_PI * s->radius_m;
        w->rev = (int)floor(at.u / per);
        if (w->rev > s->revolutions - 1)
            w->rev = s->revolutions - 1;
        double th = fmod(arc_angle(at.q, at.u, at.w), 2 * M_PI) / DEG;
        if (th < 0)
            th += 360;
        w->theta_deg = th < 360 ? th : 0;
    }
}

/* ---- geometry ---- */

/* Squared distance of x to the segment a-b (n axes); its nearest point into near. */
static double segment_dist2(const double a[], const double b[], const double x[], int n,
                            double near[])
{
    double ab2 = 0, dot = 0;
    for (int k = 0; k < n; k++) {
        ab2 += (b[k] - a[k]) * (b[k] - a[k]);
        dot += (x[k] - a[k]) * (b[k] - a[k]);
    }
    double f = ab2 > 0 ? fmin(1, fmax(0, dot / ab2)) : 0, d2 = 0;
    for (int k = 0; k < n; k++) {
        near[k] = f < 1 ? a[k] + f * (b[k] - a[k]) : b[k];
        d2 += (x[k] - near[k]) * (x[k] - near[k]);
    }
    return d2;
}

double path_distance(const struct path *p, const double pos[], double nearest[],
                     double *radial_m)
{
    const struct path_spec *s = &p->spec;
    int n = s->n_axes;
    double near[MOTION_MAX_AXES], d2 = 0;
    if (radial_m)
        *radial_m = NAN;
    switch (s->kind) {
    case PATH_LINE:
        d2 = segment_dist2(p->pieces[0].p0, p->pieces[0].p1, pos, n, near);
        break;
    case PATH_SQUARE:
        d2 = INFINITY;
        for (int i = 0; i < 4; i++) {
            double cand[MOTION_MAX_AXES];
            double c2 = segment_dist2(p->pieces[i].p0, p->pieces[i].p1, pos, n, cand);
            if (c2 < d2) {
                d2 = c2;
                memcpy(near, cand, sizeof near);
            }
        }
        break;
    case PATH_CIRCLE: {
        double R = s->radius_m, dx = pos[0] - s->start_m[0], dy = pos[1] - s->start_m[1];
        double r = hypot(dx, dy), ux, uy;
        if (r > 0) {
            ux = dx / r;
            uy = dy / r;
        } else { /* the centre: every point of the circle is nearest; take P0 */
            double phi0 = fmod(s->start_angle_deg, 360) * DEG;
            ux = cos(phi0);
            uy = sin(phi0);
        }
        set_plane(near, s, s->start_m[0] + R * ux, s->start_m[1] + R * uy);
        d2 = (r - R) * (r - R);
        for (int k = 2; k < n; k++)
            d2 += (pos[k] - near[k]) * (pos[k] - near[k]);
        if (radial_m)
            *radial_m = r - R;
        break;
    }
    }
    if (nearest)
        memcpy(nearest, near, (size_t)n * sizeof near[0]);
    return sqrt(d2);
}

void path_bounds(const struct path *p, double lo[], double hi[])
{
    const struct path_spec *s = &p->spec;
    for (int k = 0; k < s->n_axes; k++)
        lo[k] = hi[k] = s->start_m[k];
    switch (s->kind) {
    case PATH_LINE:
        for (int k = 0; k < s->n_axes; k++) {
            lo[k] = fmin(s->start_m[k], p->end_m[k]);
            hi[k] = fmax(s->start_m[k], p->end_m[k]);
        }
        break;
    case PATH_CIRCLE: /* a whole revolution reaches every side; the lead arcs lie inside */
        for (int k = 0; k < 2; k++) {
            lo[k] = s->start_m[k] - s->radius_m;
            hi[k] = s->start_m[k] + s->radius_m;
        }
        break;
    case PATH_SQUARE:
        hi[0] = s->start_m[0] + s->side_m;
        hi[1] = s->start_m[1] + s->side_m;
        break;
    }
}

int path_check_stroke(const struct path *p, const double lo_m[], const double hi_m[],
                      struct hb_err *e)
{
    double lo[MOTION_MAX_AXES], hi[MOTION_MAX_AXES];
    const char *kn = path_kind_name(p->spec.kind);
    path_bounds(p, lo, hi);
    for (int k = 0; k < p->spec.n_axes; k++) {
        if (lo[k] < lo_m[k])
            return hb_err_set(e, -ERANGE,
                               "%s: axis %d reaches %g m, %g m below its stroke's start at "
                               "%g m",
                               kn, k, lo[k], lo_m[k] - lo[k], lo_m[k]);
        if (hi[k] > hi_m[k])
            return hb_err_set(e, -ERANGE,
                               "%s: axis %d reaches %g m, %g m beyond its stroke's end at "
                               "%g m",
                               kn, k, hi[k], hi[k] - hi_m[k], hi_m[k]);
    }
    return 0;
}
