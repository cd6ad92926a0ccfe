/* path: the multi-axis interpolation of the NCK (numerical control kernel) of the
 * reference controller. Three kinds of path, each rest to rest with a trapezoidal
 * velocity profile along its arc length:
 *
 *   line    a straight move by delta_m from the start position;
 *   circle  a circle run as a ballbar test runs it (ISO 230-4): from the centre a
 *           lead-in semicircle of radius R/2, the full circle (revolutions times),
 *           a lead-out semicircle back to the centre; clockwise, counter-clockwise,
 *           or both (CW run, dwell, CCW run);
 *   square  four sides with an exact stop at every corner (each side its own move
 *           from rest to rest), one corner at the start position.
 *
 * Like motion/traj (the 1-axis profiles), a path is a pure function of time: the
 * controller's checkpoint needs only the spec and the start positions, and a
 * restarted controller evaluates the same reference at the same tick. docs/motion.md
 * has the geometry and the profile.
 *
 * Lifecycle: path_spec_default, set the fields of the kind, path_init (checks the spec
 * and plans the timeline once). After that nothing writes a struct path: path_eval,
 * path_where, path_distance, path_bounds and path_check_stroke only read it, allocate
 * nothing and make no system call, so any thread may call them at once, and path_eval
 * and path_where are fit for the servo tick (10 kHz): O(log spans) with at most
 * PATH_MAX_SPANS spans.
 *
 *     struct path_spec s;
 *     path_spec_default(&s);
 *     s.kind = PATH_CIRCLE, s.radius_m = 0.05, s.feed_mps = 0.02, s.accel_mps2 = 0.5;
 *     struct path p;
 *     struct hb_err e;
 *     if (path_init(&p, &s, &e) < 0)
 *         return fprintf(stderr, "ctrld: %s\n", e.msg), 1;
 *     double pos[MOTION_MAX_AXES], vel[MOTION_MAX_AXES], acc[MOTION_MAX_AXES];
 *     path_eval(&p, t_s, pos, vel, acc);
 *
 * Axes: a path has n_axes axes (1 to MOTION_MAX_AXES). Circles and squares lie in the
 * plane of axes 0 and 1 (X and Y) and need two axes; further axes rest at their start
 * positions. A line moves every axis. Every array of positions below has n_axes
 * entries.
 */
#ifndef HIL_MOTION_PATH_H
#define HIL_MOTION_PATH_H

#include "common/err.h"

/* The most axes a path drives. The code loops over n_axes, so raising it is enough
 * for lines; circles and squares stay in the plane of axes 0 and 1. */
#define MOTION_MAX_AXES 2

/* The timeline's size: a square run both ways has 8 sides and 7 dwells. */
#define PATH_MAX_SPANS 16
#define PATH_MAX_PIECES 8

/* Kinds, directions and corners start at 1: a spec left at zero is refused by name. */
enum path_kind { PATH_LINE = 1, PATH_CIRCLE, PATH_SQUARE };
enum path_dir { PATH_CW = 1, PATH_CCW, PATH_BOTH };
enum path_corner { PATH_CORNER_EXACT_STOP = 1 };

/* Each number has a plausible range (in brackets), orders of magnitude around any
 * machine's, so that a typo is refused rather than run. */
struct path_spec {
    enum path_kind kind;
    int n_axes;                      /* 1..MOTION_MAX_AXES; circle, square: >= 2 */
    double start_m[MOTION_MAX_AXES]; /* where the axes rest before start_s, a circle's
                                        centre, a square's first corner [m, |x| <= 1e3] */
    double start_s;                  /* when the first move starts [s, 0..1e6] */
    double feed_mps;                 /* feed along the path [m/s, 1e-9..100] */
    double accel_mps2;               /* acceleration along the path [m/s^2, 1e-6..1e6] */
    /* line */
    double delta_m[MOTION_MAX_AXES]; /* the end point relative to start_m [m, |x| <= 1e3],
                                        at least 1e-9 m long */
    /* circle */
    double radius_m;        /* R [m, 1e-6..100] */
    double start_angle_deg; /* where the lead-in meets the circle, CCW from +X about
                               the centre [deg, |x| <= 1e6, default 0: (+R, 0)] */
    int revolutions;        /* full circles between the lead arcs [1..1e6, default 1] */
    /* circle and square */
    enum path_dir dir; /* default PATH_CCW */
    double dwell_s;    /* rest between two moves: between the CW and the CCW run, at
                          each corner of a square [s, 0..1e6] */
    /* square */
    double side_m;           /* the square spans start_m to start_m + side_m in axes 0
                                and 1 [m, 1e-6..100] */
    enum path_corner corner; /* default PATH_CORNER_EXACT_STOP */
};

/* Where a path is at a time (path_where). */
enum path_seg {
    PATH_SEG_REST = 1, /* before start_s: at the start position */
    PATH_SEG_LEAD_IN,  /* circle: the semicircle from the centre onto the circle */
    PATH_SEG_CIRCLE,   /* circle: the evaluated circle */
    PATH_SEG_LEAD_OUT, /* circle: the semicircle back to the centre */
    PATH_SEG_DWELL,    /* between two moves, at rest */
    PATH_SEG_LINE,     /* line: the move */
    PATH_SEG_SIDE,     /* square: side k */
    PATH_SEG_DONE,     /* from path_end_s on: at rest at the end position */
};

struct path_where {
    enum path_seg seg;
    enum path_dir dir;  /* circle, square: the run's direction, PATH_CW or PATH_CCW
                           (rest, done: the first or last run's); line: 0 */
    int run;            /* 0; 1 during the CCW run of dir = both (and its dwell) */
    int side;           /* square: side k = 0..3 of the run, from its corner k to
                           corner k + 1 in the order travelled (a dwell at a corner:
                           the side just done); otherwise -1 */
    int rev;            /* evaluated circle: whole revolutions done, 0..revolutions-1;
                           otherwise -1 */
    double theta_deg;   /* evaluated circle: the nominal point's polar angle about
                           the centre, CCW from +X, in [0, 360); otherwise NAN */
    double s_m;         /* arc length done in the current move [m] (0 outside moves) */
    double centre_m[2]; /* circle: the evaluated circle's centre (axes 0 and 1) */
    double radius_m;    /* circle: R; otherwise 0 */
};

/* The timeline, private to path.c: filled by path_init, then only read. */
struct path_piece {
    int arc; /* 0: straight, p0 to p1; 1: arc in axes 0, 1 */
    enum path_seg seg;
    double s0_m, len_m; /* where it starts along its move, its length */
    double p0[MOTION_MAX_AXES], p1[MOTION_MAX_AXES]; /* end points (arc: off-plane
                                                        axes from p0) */
    double c[2], r_m, a0_rad, a1_rad; /* arc: centre, radius, start and end angle */
    double sigma;                     /* arc: +1 CCW, -1 CW */
};

struct path_span {
    double t0_s, t1_s;  /* active on [t0_s, t1_s) */
    int piece, npieces; /* a move's pieces; a dwell has none */
    int run, side;      /* as in struct path_where */
    enum path_dir dir;
    double len_m;                           /* move: its trapezoid (or triangle) */
    double v_mps, a_mps2, ta_s, tc_s, da_m; /* peak speed, acceleration, ramp time,
                                               time at v_mps, ramp length */
    double at_m[MOTION_MAX_AXES];           /* dwell: where the axes rest */
};

struct path {
    struct path_spec spec;
    int nspans, npieces;
    struct path_span spans[PATH_MAX_SPANS];
    struct path_piece pieces[PATH_MAX_PIECES];
    double end_m[MOTION_MAX_AXES]; /* where the axes rest after the path */
    double end_s;
};

/* Fills s with the defaults: n_axes 2, start at 0, dir CCW, revolutions 1, start angle
 * 0, dwell 0, exact stop; kind 0 and the sizes, feed and acceleration 0, which
 * path_init refuses until the caller sets them. */
void path_spec_default(struct path_spec *s);

/* Checks s and plans the path into p. Returns 0, or -EINVAL with a message naming the
 * field, its value and what would be right (a circle's ramp that does not fit in the
 * lead-in names feed_mps, accel_mps2 and radius_m and the bound of each). p is
 * unusable after a failure. */
int path_init(struct path *p, const struct path_spec *s, struct hb_err *e);

/* Reference position, velocity and acceleration at bench time t_s. vel and acc may
 * be NULL. Position and velocity are continuous everywhere (the lead arcs are tangent
 * to the circle); the acceleration jumps where the profile or the curvature does. */
void path_eval(const struct path *p, double t_s, double pos[], double vel[], double acc[]);

/* When the last move ends [s]: from then on the axes rest at the end position (a
 * circle's centre, a square's first corner, a line's end point). */
double path_end_s(const struct path *p);

/* Which segment is active at t_s, the run, side, revolution and angle (struct
 * path_where). Segments change exactly where path_eval changes piece. */
void path_where(const struct path *p, double t_s, struct path_where *w);

/* The contour error of pos: its distance [m] to the commanded geometry, the segment
 * of a line, the circle of a circle (without the lead arcs, which the metrics leave
 * out), the four sides of a square; off-plane axes count with their distance to the
 * start position. nearest (may be NULL) gets the nearest point of the geometry;
 * radial_m (may be NULL) gets r - R for a circle (positive outside), NAN otherwise. */
double path_distance(const struct path *p, const double pos[], double nearest[],
                     double *radial_m);

/* The box the path covers, every axis: lo[k] <= position k <= hi[k] at all times,
 * and every bound is reached. */
void path_bounds(const struct path *p, double lo[], double hi[]);

/* Refuses a path that leaves an axis's stroke [lo_m[k], hi_m[k]]. Returns 0, or
 * -ERANGE with a message naming the axis, the bound and by how much it is passed. */
int path_check_stroke(const struct path *p, const double lo_m[], const double hi_m[],
                      struct hb_err *e);

/* Names as a scenario writes them ("line", "cw", "lead-in", ...); "?" if unknown. */
const char *path_kind_name(enum path_kind k);
const char *path_dir_name(enum path_dir d);
const char *path_seg_name(enum path_seg s);

#endif
