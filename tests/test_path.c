/* test_path: the path interpolation (motion/path.h) against what it does not compute
 * itself: closed forms of the geometry (the circle's radius, the tangent at the joint,
 * the arc length pi R / 2 + 2 pi R n + pi R / 2, the corners, the end times), numerical
 * derivatives of its own positions, a brute-force nearest-point search over a dense
 * sampling of the path, and the extremes of a dense sampling.
 *
 * Tolerances. A central difference (f(t+h) - f(t-h)) / 2h is off from f'(t) by at most
 * h^2 / 6 max|f'''| plus delta / h, delta the rounding of f. On an arc of radius r run
 * at speed v <= F with |dv/dt| <= A (and d2v/dt2 = 0 within a phase of the trapezoid),
 * z = c + r e^(i phi) has |z'''| <= 3 A F / r + F^3 / r^2 and
 * |z''''| <= 3 A^2 / r + 6 A F^2 / r^2 + F^4 / r^3 (derived in docs/motion.md); a
 * straight move has z''' = 0. Windows that hold a jump of the acceleration (a phase
 * change of the profile, a change of curvature) are left out: they are those whose
 * acceleration changes by more than 2 h max|z'''|. A chord of an arc of angle dphi is
 * shorter than the arc by at most arc dphi^2 / 24, which bounds the chord sum's deficit.
 */
#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "motion/path.h"
#include "tests/check.h"

#define N MOTION_MAX_AXES
#define EPS DBL_EPSILON

static const double CX = 0.1, CY = 0.05; /* every path's start: off the origin */

static struct path_spec circle_spec(enum path_dir dir, int revs, double phi_deg)
{
    struct path_spec s;
    path_spec_default(&s);
    s.kind = PATH_CIRCLE;
    s.start_m[0] = CX;
    s.start_m[1] = CY;
    s.start_s = 0.25;
    s.feed_mps = 0.1;
    s.accel_mps2 = 2;
    s.radius_m = 0.02;
    s.revolutions = revs;
    s.start_angle_deg = phi_deg;
    s.dir = dir;
    s.dwell_s = 0.1;
    return s;
}

static struct path_spec square_spec(enum path_dir dir, double dwell_s)
{
    struct path_spec s;
    path_spec_default(&s);
    s.kind = PATH_SQUARE;
    s.start_m[0] = CX;
    s.start_m[1] = CY;
    s.start_s = 0.1;
    s.feed_mps = 0.05;
    s.accel_mps2 = 1;
    s.side_m = 0.03;
    s.dir = dir;
    s.dwell_s = dwell_s;
    return s;
}

static struct path_spec line_spec(double dx, double dy, double feed, double accel)
{
    struct path_spec s;
    path_spec_default(&s);
    s.kind = PATH_LINE;
    s.start_m[0] = CX;
    s.start_m[1] = CY;
    s.start_s = 0.2;
    s.feed_mps = feed;
    s.accel_mps2 = accel;
    s.delta_m[0] = dx;
    s.delta_m[1] = dy;
    return s;
}

static int init_ok(struct path *p, const struct path_spec *s)
{
    struct hb_err e = {{0}};
    int rc = path_init(p, s, &e);
    CHECK(rc == 0, "path_init: %d: %s", rc, e.msg);
    return rc;
}

static double norm2(const double v[2])
{
    return hypot(v[0], v[1]);
}

/* ---- the evaluated circle ---- */

static void check_circle(enum path_dir dir, int revs, double phi_deg)
{
    struct path_spec s = circle_spec(dir, revs, phi_deg);
    struct path p;
    if (init_ok(&p, &s))
        return;
    double R = s.radius_m, F = s.feed_mps, t1 = path_end_s(&p), dt = 2e-5;
    double worst_r = 0, worst_v = 0, worst_x = 0, worst_th = 0;
    int n = 0, flips = 0, wrongdir = 0, badwhere = 0, revmax = -1;
    enum path_dir last = 0;
    double phi0 = phi_deg * M_PI / 180, mx = CX + R / 2 * cos(phi0),
           my = CY + R / 2 * sin(phi0);
    double travel = 0, prev = phi0, worst_lead = 0, worst_s = 0;
    int nlead = 0, was_circle = 0, badrev = 0;
    for (double t = s.start_s - 0.01; t < t1 + 0.01; t += dt) {
        struct path_where w;
        double x[N], v[N];
        path_eval(&p, t, x, v, NULL);
        path_where(&p, t, &w);
        double sg = w.dir == PATH_CCW ? 1 : -1;
        if (w.seg == PATH_SEG_LEAD_IN || w.seg == PATH_SEG_LEAD_OUT) {
            /* on the circle of radius R/2 about M = C + R/2 e(phi0), turning the run's
             * way, no faster than the feed */
            double lx = x[0] - mx, ly = x[1] - my, sp = norm2(v);
            worst_lead = fmax(worst_lead, fabs(hypot(lx, ly) - R / 2));
            if (sp > 1e-9 && (sg * (lx * v[1] - ly * v[0]) <= 0 || sp > F * (1 + 1e-12)))
                badwhere++;
            nlead++;
        }
        if (w.seg != PATH_SEG_CIRCLE) {
            was_circle = 0;
            continue;
        }
        n++;
        double dx = x[0] - CX, dy = x[1] - CY, th_rad = atan2(dy, dx);
        /* the angle travelled on the circle, unwrapped from phi0 */
        if (!was_circle)
            travel = 0, prev = phi0;
        travel += sg * remainder(th_rad - prev, 2 * M_PI);
        prev = th_rad;
        was_circle = 1;
        double turns = travel / (2 * M_PI);
        if (fabs(turns - round(turns)) > 1e-9 && w.rev != (int)floor(turns))
            badrev++;
        worst_s = fmax(worst_s, fabs(w.s_m - (M_PI * R / 2 + R * travel)));
        /* cross (x - C) x v: +R F counter-clockwise, -R F clockwise */
        double cross = (dx * v[1] - dy * v[0]) / (R * F), want = w.dir == PATH_CCW ? 1 : -1;
        worst_r = fmax(worst_r, fabs(hypot(dx, dy) - R));
        worst_v = fmax(worst_v, fabs(norm2(v) - F) / F);
        worst_x = fmax(worst_x, fabs(cross - want));
        double th = atan2(dy, dx) * 180 / M_PI, dth = fmod(w.theta_deg - th + 720, 360);
        worst_th = fmax(worst_th, fmin(dth, 360 - dth));
        if (w.dir != dir && dir != PATH_BOTH)
            wrongdir++;
        if (last && w.dir != last)
            flips++;
        if (last == PATH_CCW && w.dir == PATH_CW)
            wrongdir++; /* both: the CW run comes first */
        last = w.dir;
        if (w.centre_m[0] != CX || w.centre_m[1] != CY || w.radius_m != R ||
            !(w.theta_deg >= 0 && w.theta_deg < 360) || w.rev < 0 || w.rev >= revs)
            badwhere++;
        revmax = w.rev > revmax ? w.rev : revmax;
    }
    /* samples 2 pi R n / (F dt) per run */
    int want_n = (int)(2 * M_PI * R * revs / (F * dt)) * (dir == PATH_BOTH ? 2 : 1);
    CHECK(abs(n - want_n) <= 4, "%d samples on the circle, expected %d", n, want_n);
    CHECK(worst_r <= 1e-12, "radius off by %.3g m", worst_r);
    CHECK(worst_v <= 1e-9, "speed off by %.3g relative", worst_v);
    CHECK(worst_x <= 1e-9, "(x - C) x v / (R F) off from +-1 by %.3g", worst_x);
    CHECK(worst_th <= 1e-9, "theta_deg off from atan2 by %.3g deg", worst_th);
    CHECK(wrongdir == 0, "%d samples in the wrong direction", wrongdir);
    CHECK(flips == (dir == PATH_BOTH), "%d changes of direction", flips);
    CHECK(badwhere == 0, "%d samples with a wrong centre, radius, theta or rev", badwhere);
    CHECK(revmax == revs - 1, "last revolution %d of %d", revmax, revs);
    CHECK(badrev == 0, "%d samples with rev off the angle travelled", badrev);
    CHECK(worst_s <= 1e-12, "s_m off pi R / 2 + R travel by %.3g m", worst_s);
    CHECK(nlead > 1000, "%d samples on the lead arcs", nlead);
    CHECK(worst_lead <= 1e-12, "lead arcs off radius R/2 about M by %.3g m", worst_lead);
}

/* ---- joints: found by bisection on path_where, checked on path_eval ---- */

struct joint {
    double lo, hi; /* where(lo) is the old segment, where(hi) the new */
    struct path_where from, to;
};

static int same_where(const struct path_where *a, const struct path_where *b)
{
    return a->seg == b->seg && a->run == b->run && a->side == b->side && a->dir == b->dir;
}

static int find_joints(const struct path *p, double t0, double t1, struct joint *j, int max)
{
    int nj = 0;
    struct path_where a, b;
    path_where(p, t0, &a);
    for (double t = t0 + 1e-3, prev = t0; t <= t1; prev = t, t += 1e-3) {
        path_where(p, t, &b);
        if (same_where(&a, &b))
            continue;
        double lo = prev, hi = t;
        while (hi - lo > 1e-12) {
            double mid = 0.5 * (lo + hi);
            struct path_where m;
            path_where(p, mid, &m);
            if (same_where(&m, &a))
                lo = mid;
            else
                hi = mid;
        }
        if (nj < max)
            j[nj] = (struct joint){lo, hi, a, b};
        nj++;
        a = b;
    }
    return nj;
}

/* Position and velocity agree across each joint up to what the speed and acceleration
 * can change in hi - lo. */
static void check_continuity(const struct path *p, const struct joint *j, int nj, double vmax,
                             double amax)
{
    double worst_x = 0, worst_v = 0;
    for (int i = 0; i < nj; i++) {
        double xa[N], va[N], xb[N], vb[N], d = j[i].hi - j[i].lo;
        path_eval(p, j[i].lo, xa, va, NULL);
        path_eval(p, j[i].hi, xb, vb, NULL);
        for (int k = 0; k < 2; k++) {
            worst_x = fmax(worst_x, fabs(xb[k] - xa[k]) - vmax * d);
            worst_v = fmax(worst_v, fabs(vb[k] - va[k]) - amax * d);
        }
    }
    CHECK(worst_x <= 1e-15, "position jumps by %.3g m beyond vmax dt", worst_x);
    CHECK(worst_v <= 1e-12, "velocity jumps by %.3g m/s beyond amax dt", worst_v);
}

static void check_circle_joints(enum path_dir dir, double phi_deg)
{
    struct path_spec s = circle_spec(dir, 1, phi_deg);
    struct path p;
    if (init_ok(&p, &s))
        return;
    struct joint j[16];
    int nj = find_joints(&p, s.start_s - 0.05, path_end_s(&p) + 0.05, j, 16);
    static const enum path_seg one[] = {PATH_SEG_LEAD_IN, PATH_SEG_CIRCLE, PATH_SEG_LEAD_OUT,
                                        PATH_SEG_DONE};
    static const enum path_seg two[] = {PATH_SEG_LEAD_IN,  PATH_SEG_CIRCLE,  PATH_SEG_LEAD_OUT,
                                        PATH_SEG_DWELL,    PATH_SEG_LEAD_IN, PATH_SEG_CIRCLE,
                                        PATH_SEG_LEAD_OUT, PATH_SEG_DONE};
    const enum path_seg *want = dir == PATH_BOTH ? two : one;
    int nwant = dir == PATH_BOTH ? 8 : 4;
    CHECK(nj == nwant, "%d joints, expected %d", nj, nwant);
    if (nj != nwant)
        return;
    for (int i = 0; i < nj; i++)
        CHECK(j[i].to.seg == want[i], "joint %d into %s, expected %s", i,
              path_seg_name(j[i].to.seg), path_seg_name(want[i]));
    CHECK(j[0].from.seg == PATH_SEG_REST, "starts in %s", path_seg_name(j[0].from.seg));
    double R = s.radius_m, F = s.feed_mps, A = s.accel_mps2, phi = phi_deg * M_PI / 180;
    check_continuity(&p, j, nj, F, A + 2 * F * F / R);
    /* The closed form: the lead-in starts at the centre at rest and meets the circle at
     * P0 = C + R e(phi0) with velocity F sigma (-sin phi0, cos phi0), tangent to both
     * arcs; the lead-out ends at the centre at rest. */
    double x[N], v[N];
    path_eval(&p, s.start_s, x, v, NULL);
    CHECK(x[0] == CX && x[1] == CY && v[0] == 0 && v[1] == 0,
          "at start_s: (%.17g, %.17g) moving at (%g, %g)", x[0], x[1], v[0], v[1]);
    for (int i = 0; i < nj; i++) {
        double sg = j[i].to.dir == PATH_CCW ? 1 : -1;
        if (j[i].to.seg == PATH_SEG_CIRCLE || j[i].to.seg == PATH_SEG_LEAD_OUT) {
            /* hi is up to 1e-12 s into the new arc: F (hi - lo) on from P0 */
            double moved = F * (j[i].hi - j[i].lo) + 1e-15;
            path_eval(&p, j[i].hi, x, v, NULL);
            CHECK_NEAR(x[0], CX + R * cos(phi), moved);
            CHECK_NEAR(x[1], CY + R * sin(phi), moved);
            /* and the velocity turned by at most amax (hi - lo) */
            double turned = (A + 2 * F * F / R) * (j[i].hi - j[i].lo) + 1e-15;
            CHECK_NEAR(v[0], -sg * F * sin(phi), turned);
            CHECK_NEAR(v[1], sg * F * cos(phi), turned);
        }
        if (j[i].to.seg == PATH_SEG_DWELL || j[i].to.seg == PATH_SEG_DONE) {
            path_eval(&p, j[i].hi, x, v, NULL);
            CHECK(x[0] == CX && x[1] == CY && v[0] == 0 && v[1] == 0,
                  "into %s at (%.17g, %.17g) moving at (%g, %g)", path_seg_name(j[i].to.seg),
                  x[0], x[1], v[0], v[1]);
            path_eval(&p, j[i].lo, x, v, NULL);
            CHECK_NEAR(hypot(x[0] - CX, x[1] - CY), 0, 1e-15);
            CHECK_NEAR(norm2(v), 0, A * (j[i].hi - j[i].lo) + 1e-15);
        }
    }
    /* The two halves of the run: the lead-in's end and the lead-out's start are the same
     * point, the times of each lead arc the same. */
    double lead_in = j[1].lo - j[0].lo, lead_out = j[3].lo - j[2].lo;
    CHECK_NEAR(lead_in, lead_out, 4e-12);
}

/* ---- numerical derivatives ---- */

static void check_derivatives(const struct path *p, double F, double A, double rmin,
                              double xmax)
{
    const struct path_spec *s = &p->spec;
    double h = 1e-5;
    int straight = isinf(rmin);
    double J = straight ? 0 : 3 * A * F / rmin + F * F * F / (rmin * rmin);
    double Q =
        straight ? 0
                 : 3 * A * A / rmin + 6 * A * F * F / (rmin * rmin) + pow(F, 4) / pow(rmin, 3);
    double amax = A + (straight ? 0 : F * F / rmin);
    double dpos = 64 * EPS * xmax, dvel = 64 * EPS * F, dacc = 64 * EPS * amax;
    double t0 = s->start_s - 0.01, t1 = path_end_s(p) + 0.01;
    int steps = 20000, checked = 0, skipped = 0;
    double ratio_v = 0, ratio_a = 0;
    for (int i = 0; i <= steps; i++) {
        double t = t0 + (t1 - t0) * i / steps, tm = t - h, tp = t + h, H = 0.5 * (tp - tm);
        double xm[N], vm[N], am[N], x[N], v[N], a[N], xp[N], vp[N], ap[N];
        path_eval(p, tm, xm, vm, am);
        path_eval(p, t, x, v, a);
        path_eval(p, tp, xp, vp, ap);
        double jump = 0;
        for (int k = 0; k < s->n_axes; k++)
            jump = fmax(jump, fabs(ap[k] - am[k]));
        if (jump > 2 * H * J + 2 * dacc) {
            skipped++;
            continue;
        }
        checked++;
        /* t is the centre of [tm, tp] up to its rounding, which moves f' by f'' ulp(t). */
        double off = 2 * EPS * fabs(t);
        double bound_v = H * H / 6 * J + dpos / H + amax * off;
        double bound_a = H * H / 6 * Q + dvel / H + J * off;
        for (int k = 0; k < s->n_axes; k++) {
            double ev = fabs((xp[k] - xm[k]) / (2 * H) - v[k]);
            double ea = fabs((vp[k] - vm[k]) / (2 * H) - a[k]);
            ratio_v = fmax(ratio_v, ev / bound_v);
            ratio_a = fmax(ratio_a, ea / bound_a);
        }
    }
    printf("# %s: %d windows checked, %d across a jump; worst error / bound: vel %.3g, acc "
           "%.3g\n",
           path_kind_name(s->kind), checked, skipped, ratio_v, ratio_a);
    CHECK(checked >= steps * 0.98, "only %d of %d windows checked", checked, steps);
    CHECK(ratio_v <= 1, "velocity off its numerical derivative by %.3g x the bound", ratio_v);
    CHECK(ratio_a <= 1, "acceleration off its numerical derivative by %.3g x the bound",
          ratio_a);
}

/* ---- arc length: chord sum of a dense sampling against the closed form ---- */

static void check_arc_length(enum path_dir dir, int revs)
{
    struct path_spec s = circle_spec(dir, revs, 0);
    struct path p;
    if (init_ok(&p, &s))
        return;
    double R = s.radius_m, F = s.feed_mps, A = s.accel_mps2;
    int runs = dir == PATH_BOTH ? 2 : 1;
    double L = M_PI * R / 2 + 2 * M_PI * R * revs + M_PI * R / 2;
    /* rest to rest, trapezoid: T = L / F + F / A a run */
    double T = L / F + F / A, end = s.start_s + runs * T + (runs - 1) * s.dwell_s;
    CHECK_NEAR(path_end_s(&p), end, 1e-12 * end);
    int steps = 200000;
    double sum = 0, prev[N], dt = (path_end_s(&p) - s.start_s) / steps;
    path_eval(&p, s.start_s, prev, NULL, NULL);
    for (int i = 1; i <= steps; i++) {
        double x[N];
        path_eval(&p, s.start_s + (path_end_s(&p) - s.start_s) * i / steps, x, NULL, NULL);
        sum += hypot(x[0] - prev[0], x[1] - prev[1]);
        prev[0] = x[0];
        prev[1] = x[1];
    }
    double dphi = F * dt / (R / 2), deficit = runs * L * dphi * dphi / 24;
    /* each position within 8 eps (|C| + R) (the angle's rounding included), so each
     * chord within twice that */
    double round = steps * 16 * EPS * (fabs(CX) + R);
    printf("# arc length %s x%d: closed form %.15g m, chords %.15g m\n", path_dir_name(dir),
           revs, runs * L, sum);
    CHECK(runs * L - sum >= -round, "chords %.15g longer than the path %.15g", sum, runs * L);
    CHECK(runs * L - sum <= deficit + round, "chords %.15g short of %.15g by more than %.3g",
          sum, runs * L, deficit + round);
}

/* ---- squares: corners exactly, at rest ---- */

static void check_square(enum path_dir dir, double dwell_s)
{
    struct path_spec s = square_spec(dir, dwell_s);
    struct path p;
    if (init_ok(&p, &s))
        return;
    double L = s.side_m, F = s.feed_mps, A = s.accel_mps2;
    double q[4][2] = {{CX, CY}, {CX + L, CY}, {CX + L, CY + L}, {CX, CY + L}};
    int runs = dir == PATH_BOTH ? 2 : 1;
    double T = L / F + F / A; /* one side, rest to rest */
    double end = s.start_s + runs * 4 * T + (runs * 4 - 1) * dwell_s;
    CHECK_NEAR(path_end_s(&p), end, 1e-12 * end);
    struct joint j[32];
    int nj = find_joints(&p, s.start_s - 0.05, path_end_s(&p) + 0.05, j, 32);
    int spans = runs * 4 + (dwell_s > 0) * (runs * 4 - 1), want_nj = spans + 1;
    CHECK(nj == want_nj, "%d joints, expected %d", nj, want_nj);
    if (nj != want_nj)
        return;
    check_continuity(&p, j, nj, F, A);
    int corner = 0; /* index into q of the corner last left */
    for (int i = 0; i < nj; i++) {
        if (j[i].from.seg != PATH_SEG_SIDE)
            continue;
        enum path_dir d = j[i].from.dir;
        int next = (corner + (d == PATH_CCW ? 1 : 3)) % 4;
        CHECK(j[i].from.side >= 0 && j[i].from.side < 4, "side %d", j[i].from.side);
        /* Approaching the corner the axes decelerate from rest backwards:
         * |x - corner| = A tau^2 / 2 and |v| = A tau, tau before the end. */
        for (double tau = 1e-2; tau >= 1e-6; tau /= 10) {
            double x[N], v[N];
            path_eval(&p, j[i].lo - tau, x, v, NULL);
            double dx = hypot(x[0] - q[next][0], x[1] - q[next][1]), dtau = j[i].hi - j[i].lo;
            CHECK_NEAR(dx, 0.5 * A * tau * tau, A * tau * dtau + 1e-16);
            CHECK_NEAR(norm2(v), A * tau, A * dtau + 1e-15);
        }
        double x[N], v[N], a[N];
        path_eval(&p, j[i].hi, x, v, a);
        if (dwell_s > 0 || j[i].to.seg == PATH_SEG_DONE) {
            /* the dwell, the end: exactly at the corner, at rest */
            CHECK(x[0] == q[next][0] && x[1] == q[next][1],
                  "corner %d: (%.17g, %.17g) vs (%.17g, %.17g)", next, x[0], x[1], q[next][0],
                  q[next][1]);
            CHECK(v[0] == 0 && v[1] == 0 && a[0] == 0 && a[1] == 0,
                  "corner %d: moving at (%g, %g), (%g, %g)", next, v[0], v[1], a[0], a[1]);
        } else {
            /* the next side starts there: within what it moves in hi - lo */
            double dtau = j[i].hi - j[i].lo;
            CHECK_NEAR(hypot(x[0] - q[next][0], x[1] - q[next][1]), 0, A * dtau * dtau + 1e-17);
            CHECK_NEAR(norm2(v), 0, A * dtau + 1e-17);
        }
        corner = next;
    }
    CHECK(corner == 0, "ends at corner %d", corner);
    /* the order of the corners: a CCW square's first side goes +X, a CW one's +Y */
    double x[N], v[N];
    path_eval(&p, s.start_s + T / 2, x, v, NULL);
    int ccw_first = dir == PATH_CCW;
    CHECK(ccw_first ? (v[0] > 0 && v[1] == 0) : (v[0] == 0 && v[1] > 0),
          "first side moving at (%g, %g)", v[0], v[1]);
}

/* ---- lines ---- */

static void check_line(double dx, double dy, double F, double A)
{
    struct path_spec s = line_spec(dx, dy, F, A);
    struct path p;
    if (init_ok(&p, &s))
        return;
    double L = hypot(dx, dy), vpeak = L >= F * F / A ? F : sqrt(A * L);
    double T = L >= F * F / A ? L / F + F / A : 2 * sqrt(L / A);
    CHECK_NEAR(path_end_s(&p), s.start_s + T, 1e-12 * (s.start_s + T));
    double vmax = 0, worst_par = 0, worst_off = 0;
    for (double t = s.start_s; t < path_end_s(&p); t += 1e-4) {
        double x[N], v[N];
        struct path_where w;
        path_eval(&p, t, x, v, NULL);
        path_where(&p, t, &w);
        vmax = fmax(vmax, norm2(v));
        /* along delta: v x delta = 0, (x - x0) x delta = 0 */
        worst_par = fmax(worst_par, fabs(v[0] * dy - v[1] * dx) / L);
        worst_off = fmax(worst_off, fabs((x[0] - CX) * dy - (x[1] - CY) * dx) / L);
        CHECK(w.seg == PATH_SEG_LINE, "at %g s: %s", t, path_seg_name(w.seg));
    }
    CHECK(vmax <= vpeak * (1 + 1e-12), "peak speed %.15g above %.15g", vmax, vpeak);
    CHECK(vmax >= vpeak - A * 1e-4, "peak speed %.15g short of %.15g", vmax, vpeak);
    CHECK(worst_par <= 1e-15, "velocity off the line's direction by %.3g m/s", worst_par);
    CHECK(worst_off <= 1e-15, "position off the line by %.3g m", worst_off);
    double x[N], v[N];
    struct path_where w;
    path_eval(&p, path_end_s(&p), x, v, NULL);
    path_where(&p, path_end_s(&p), &w);
    CHECK(x[0] == CX + dx && x[1] == CY + dy && v[0] == 0 && v[1] == 0,
          "end: (%.17g, %.17g) moving at (%g, %g)", x[0], x[1], v[0], v[1]);
    CHECK(w.seg == PATH_SEG_DONE, "end: %s", path_seg_name(w.seg));
    path_eval(&p, s.start_s - 1, x, v, NULL);
    path_where(&p, s.start_s - 1, &w);
    CHECK(x[0] == CX && x[1] == CY && v[0] == 0 && v[1] == 0 && w.seg == PATH_SEG_REST,
          "before the start: (%.17g, %.17g), %s", x[0], x[1], path_seg_name(w.seg));
}

/* ---- geometry: a dense sampling of what path_distance and path_bounds describe ---- */

#define SAMPLES_MAX 40000
static double sx[SAMPLES_MAX][N];

/* Samples the contour (the segments path_distance measures to) every dt; the largest
 * step between two samples into *gap. */
static int sample_contour(const struct path *p, double dt, double *gap)
{
    int n = 0;
    *gap = 0;
    for (double t = p->spec.start_s; t <= path_end_s(p) && n < SAMPLES_MAX; t += dt) {
        struct path_where w;
        path_where(p, t, &w);
        if (w.seg != PATH_SEG_CIRCLE && w.seg != PATH_SEG_LINE && w.seg != PATH_SEG_SIDE)
            continue;
        if (p->spec.dir == PATH_BOTH && w.run > 0)
            break; /* the second run traces the same geometry */
        path_eval(p, t, sx[n], NULL, NULL);
        if (n)
            *gap = fmax(*gap, hypot(sx[n][0] - sx[n - 1][0], sx[n][1] - sx[n - 1][1]));
        n++;
    }
    return n;
}

static unsigned long long rng = 88172645463325252ull;
static double uniform(double lo, double hi)
{
    rng ^= rng << 13, rng ^= rng >> 7, rng ^= rng << 17; /* xorshift64 */
    return lo + (hi - lo) * (double)(rng >> 11) / 9007199254740992.0;
}

static void check_distance(const struct path_spec *s)
{
    struct path p;
    if (init_ok(&p, s))
        return;
    double gap, lo[N], hi[N];
    int n = sample_contour(&p, 1e-4, &gap);
    path_bounds(&p, lo, hi);
    CHECK(n > 1000 && n < SAMPLES_MAX, "%d samples", n);
    double worst_lo = 0, worst_hi = 0, worst_near = 0, worst_rad = 0;
    int queries = 300;
    for (int i = 0; i < queries; i++) {
        double q[N];
        for (int k = 0; k < 2; k++) {
            double w = hi[k] - lo[k];
            q[k] = uniform(lo[k] - w / 2, hi[k] + w / 2);
        }
        if (i == 0) /* the centre of a circle, a square's or a line's start */
            q[0] = CX, q[1] = CY;
        double near[N], radial;
        double d = path_distance(&p, q, near, &radial);
        double bf = INFINITY;
        for (int k = 0; k < n; k++)
            bf = fmin(bf, hypot(q[0] - sx[k][0], q[1] - sx[k][1]));
        /* d is the true minimum: no sample is nearer, and the nearest sample is at most
         * half a step further than the nearest point */
        worst_lo = fmax(worst_lo, d - bf);
        worst_hi = fmax(worst_hi, bf - d - gap / 2);
        worst_near = fmax(worst_near, fabs(hypot(q[0] - near[0], q[1] - near[1]) - d));
        if (s->kind == PATH_CIRCLE)
            worst_rad =
                fmax(worst_rad, fabs(hypot(q[0] - CX, q[1] - CY) - s->radius_m - radial));
        else
            CHECK(isnan(radial), "radial %g for a %s", radial, path_kind_name(s->kind));
        /* the nearest point lies on the sampled contour */
        double bn = INFINITY;
        for (int k = 0; k < n; k++)
            bn = fmin(bn, hypot(near[0] - sx[k][0], near[1] - sx[k][1]));
        CHECK(bn <= gap / 2 + 1e-15, "nearest point %.3g m off the contour", bn);
    }
    printf("# distance, %s: %d samples, gap %.3g m, %d queries\n", path_kind_name(s->kind), n,
           gap, queries);
    CHECK(worst_lo <= 1e-15, "path_distance %.3g m above the brute force", worst_lo);
    CHECK(worst_hi <= 1e-15, "brute force %.3g m below path_distance - gap/2", worst_hi);
    CHECK(worst_near <= 1e-15, "|q - nearest| off the distance by %.3g m", worst_near);
    CHECK(worst_rad <= 1e-15, "radial off r - R by %.3g m", worst_rad);
    CHECK(gap > 0 && gap <= s->feed_mps * 1e-4 * (1 + 1e-9), "gap %.3g m", gap);
}

static void check_bounds(const struct path_spec *s)
{
    struct path p;
    if (init_ok(&p, s))
        return;
    double lo[N], hi[N], mn[N] = {INFINITY, INFINITY}, mx[N] = {-INFINITY, -INFINITY};
    double dt = 1e-4;
    for (double t = s->start_s - 0.01; t <= path_end_s(&p) + 0.01; t += dt) {
        double x[N];
        path_eval(&p, t, x, NULL, NULL);
        for (int k = 0; k < 2; k++) {
            mn[k] = fmin(mn[k], x[k]);
            mx[k] = fmax(mx[k], x[k]);
        }
    }
    path_bounds(&p, lo, hi);
    /* inside, and each bound reached within half a step's travel */
    double reach = s->feed_mps * dt / 2;
    for (int k = 0; k < 2; k++) {
        CHECK(mn[k] >= lo[k] - 1e-16 && mx[k] <= hi[k] + 1e-16,
              "axis %d: samples in [%.17g, %.17g], bounds [%.17g, %.17g]", k, mn[k], mx[k],
              lo[k], hi[k]);
        CHECK(mn[k] - lo[k] <= reach && hi[k] - mx[k] <= reach,
              "axis %d: bounds [%.17g, %.17g] not reached by [%.17g, %.17g]", k, lo[k], hi[k],
              mn[k], mx[k]);
    }
    /* the stroke check: the box itself passes, a stroke 1 um short on either end fails */
    struct hb_err e = {{0}};
    CHECK(path_check_stroke(&p, lo, hi, &e) == 0, "%s", e.msg);
    for (int k = 0; k < 2; k++) {
        double l2[N] = {lo[0], lo[1]}, h2[N] = {hi[0], hi[1]};
        char axis[24];
        snprintf(axis, sizeof axis, "axis %d", k);
        h2[k] -= 1e-6;
        int rc = path_check_stroke(&p, l2, h2, &e);
        CHECK(rc == -ERANGE && strstr(e.msg, axis) && strstr(e.msg, "end"), "%d: %s", rc,
              e.msg);
        h2[k] += 1e-6;
        l2[k] += 1e-6;
        rc = path_check_stroke(&p, l2, h2, &e);
        CHECK(rc == -ERANGE && strstr(e.msg, axis) && strstr(e.msg, "start"), "%d: %s", rc,
              e.msg);
    }
}

/* ---- bad specs ---- */

struct bad {
    const char *what;
    struct path_spec s;
    const char *names[3];
};

static void check_refusals(void)
{
    struct bad b[40];
    int n = 0;
#define BAD(base, stmt, ...)                                                                   \
    do {                                                                                       \
        struct path_spec s_ = base;                                                            \
        stmt;                                                                                  \
        b[n++] = (struct bad){#stmt, s_, {__VA_ARGS__}};                                       \
    } while (0)
    struct path_spec c = circle_spec(PATH_CCW, 1, 0), q = square_spec(PATH_CCW, 0);
    struct path_spec l = line_spec(0.01, 0.02, 0.05, 1), z;
    path_spec_default(&z);
    BAD(z, (void)0, "kind");
    BAD(c, s_.kind = 7, "kind");
    BAD(c, s_.n_axes = 1, "n_axes");
    BAD(c, s_.n_axes = MOTION_MAX_AXES + 1, "n_axes");
    BAD(l, s_.n_axes = 0, "n_axes");
    BAD(c, s_.feed_mps = 0, "feed_mps");
    BAD(c, s_.feed_mps = NAN, "feed_mps");
    BAD(l, s_.feed_mps = -0.1, "feed_mps", "-0.1");
    BAD(q, s_.accel_mps2 = -1, "accel_mps2", "-1");
    BAD(c, s_.accel_mps2 = INFINITY, "accel_mps2");
    BAD(c, s_.radius_m = 0, "radius_m");
    BAD(c, s_.radius_m = INFINITY, "radius_m");
    BAD(c, s_.start_angle_deg = NAN, "start_angle_deg");
    BAD(c, s_.revolutions = 0, "revolutions");
    BAD(c, s_.dir = 0, "dir");
    BAD(q, s_.dir = 9, "dir");
    BAD(c, s_.dwell_s = -0.5, "dwell_s", "-0.5");
    BAD(q, s_.side_m = -0.01, "side_m", "-0.01");
    BAD(q, s_.side_m = 0, "side_m");
    BAD(q, s_.corner = 0, "corner");
    BAD(c, s_.start_m[1] = INFINITY, "start_m[1]");
    BAD(l, s_.start_m[0] = NAN, "start_m[0]");
    BAD(q, s_.start_s = NAN, "start_s");
    BAD(l, (s_.delta_m[0] = 0, s_.delta_m[1] = 0), "delta_m");
    BAD(l, s_.delta_m[0] = NAN, "delta_m[0]");
    BAD(l, s_.delta_m[1] = 1e200, "delta_m");
    BAD(c, (s_.feed_mps = 0.5, s_.accel_mps2 = 1, s_.radius_m = 0.01), "feed_mps", "accel_mps2",
        "radius_m");
    BAD(l, s_.feed_mps = 1e-300, "feed_mps");
    BAD(c, s_.start_s = 1e300, "start_s");
    BAD(q, s_.dwell_s = 1e-300, "dwell_s", "1e-300");
    BAD(c, (s_.dir = PATH_BOTH, s_.dwell_s = 1e-300), "dwell_s");
#undef BAD
    for (int i = 0; i < n; i++) {
        struct path p;
        struct hb_err e = {{0}};
        int rc = path_init(&p, &b[i].s, &e);
        CHECK(rc == -EINVAL, "%s: returned %d: %s", b[i].what, rc, e.msg);
        for (int k = 0; k < 3 && b[i].names[k]; k++)
            CHECK(strstr(e.msg, b[i].names[k]), "%s: message does not name %s: %s", b[i].what,
                  b[i].names[k], e.msg);
        CHECK(path_init(&p, &b[i].s, NULL) == -EINVAL, "%s: without an err", b[i].what);
    }
    printf("# %d bad specs\n", n);
}

/* The ramp's message suggests bounds; each as printed makes the spec pass, and a ramp of
 * exactly the lead-in's length passes and holds the feed on the circle. */
static void check_ramp_bounds(void)
{
    struct path_spec s = circle_spec(PATH_CCW, 1, 0);
    s.feed_mps = 0.5, s.accel_mps2 = 1, s.radius_m = 0.01;
    struct path p;
    struct hb_err e = {{0}};
    CHECK(path_init(&p, &s, &e) == -EINVAL, "accepted");
    static const char *const keys[] = {
        "accel_mps2 to >= ", "radius_m to >= ", "feed_mps to <= "};
    for (int k = 0; k < 3; k++) {
        const char *at = strstr(e.msg, keys[k]);
        double v;
        CHECK(at && sscanf(at + strlen(keys[k]), "%lg", &v) == 1, "no %s in: %s", keys[k],
              e.msg);
        if (!at)
            continue;
        sscanf(at + strlen(keys[k]), "%lg", &v);
        struct path_spec t = s;
        *(k == 0 ? &t.accel_mps2 : k == 1 ? &t.radius_m : &t.feed_mps) = v;
        struct hb_err e2 = {{0}};
        CHECK(path_init(&p, &t, &e2) == 0, "%s%g refused: %s", keys[k], v, e2.msg);
    }
    /* 1e-6 beyond the fit: refused */
    s.radius_m = s.feed_mps * s.feed_mps / (M_PI * s.accel_mps2) / (1 + 1e-6);
    CHECK(path_init(&p, &s, NULL) == -EINVAL, "a ramp 1e-6 longer than the lead-in passed");
    s.radius_m = s.feed_mps * s.feed_mps / (M_PI * s.accel_mps2);
    if (init_ok(&p, &s))
        return;
    double worst = 0;
    for (double t = s.start_s; t < path_end_s(&p); t += 1e-5) {
        struct path_where w;
        double x[N], v[N];
        path_where(&p, t, &w);
        path_eval(&p, t, x, v, NULL);
        if (w.seg == PATH_SEG_CIRCLE)
            worst = fmax(worst, fabs(norm2(v) - s.feed_mps) / s.feed_mps);
    }
    CHECK(worst <= 1e-9, "speed on the circle off by %.3g relative", worst);
}

/* One axis: a line of a single axis is a 1-axis trapezoid. */
static void check_one_axis(void)
{
    struct path_spec s = line_spec(-0.02, 0, 0.05, 1);
    s.n_axes = 1;
    struct path p;
    if (init_ok(&p, &s))
        return;
    double x[N], v[N], a[N], lo[N], hi[N];
    path_eval(&p, s.start_s + 0.5 * s.feed_mps / s.accel_mps2, x, v, a);
    CHECK_NEAR(x[0], CX - 0.5 * 1 * 0.025 * 0.025, 1e-17);
    CHECK_NEAR(v[0], -0.025, 1e-17);
    CHECK_NEAR(a[0], -1, 0);
    path_bounds(&p, lo, hi);
    CHECK(lo[0] == CX - 0.02 && hi[0] == CX, "bounds [%.17g, %.17g]", lo[0], hi[0]);
    double q[N] = {CX + 0.01};
    CHECK_NEAR(path_distance(&p, q, NULL, NULL), 0.01, 1e-17);
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

int main(void)
{
    static const enum path_dir dirs[] = {PATH_CW, PATH_CCW, PATH_BOTH};
    for (int i = 0; i < 3; i++) {
        CHECK_CASE("circle %s: radius R to 1e-12 m, speed F to 1e-9, direction, theta",
                   path_dir_name(dirs[i]))
        check_circle(dirs[i], 1, 0);
    }
    CHECK_CASE("circle both, 3 revolutions from 135 deg: the same on every revolution")
    check_circle(PATH_BOTH, 3, 135);
    for (int i = 0; i < 3; i++) {
        CHECK_CASE("circle %s from 30 deg: segments in order, continuous, tangent at P0",
                   path_dir_name(dirs[i]))
        check_circle_joints(dirs[i], 30);
    }
    CHECK_CASE("circle ccw from -90 deg: tangent at P0 = (0, -R)")
    check_circle_joints(PATH_CCW, -90);
    for (int i = 0; i < 3; i++) {
        CHECK_CASE("circle %s: arc length pi R/2 + 2 pi R n + pi R/2 and the end time",
                   path_dir_name(dirs[i]))
        check_arc_length(dirs[i], i + 1);
    }
    CHECK_CASE("circle both: vel and acc are the numerical derivatives of pos and vel")
    {
        struct path_spec s = circle_spec(PATH_BOTH, 2, 30);
        struct path p;
        if (!init_ok(&p, &s))
            check_derivatives(&p, s.feed_mps, s.accel_mps2, s.radius_m / 2, CX + s.radius_m);
    }
    CHECK_CASE("square both, dwell: vel and acc are the numerical derivatives")
    {
        struct path_spec s = square_spec(PATH_BOTH, 0.05);
        struct path p;
        if (!init_ok(&p, &s))
            check_derivatives(&p, s.feed_mps, s.accel_mps2, INFINITY, CX + s.side_m);
    }
    CHECK_CASE("line (triangle): vel and acc are the numerical derivatives")
    {
        struct path_spec s = line_spec(0.003, -0.004, 0.1, 1);
        struct path p;
        if (!init_ok(&p, &s))
            check_derivatives(&p, sqrt(0.005), s.accel_mps2, INFINITY, CX + 0.01);
    }
    CHECK_CASE("square ccw, no dwell: the corners exactly, reached at rest")
    check_square(PATH_CCW, 0);
    CHECK_CASE("square cw, dwell: the corners exactly, at rest in the dwell")
    check_square(PATH_CW, 0.05);
    CHECK_CASE("square both, dwell: CW then CCW on the same square")
    check_square(PATH_BOTH, 0.05);
    CHECK_CASE("line: trapezoid, along delta, ends at the end point at rest")
    check_line(0.03, -0.04, 0.05, 0.5);
    CHECK_CASE("line: triangle below the feed, peak sqrt(A L), end time 2 sqrt(L/A)")
    check_line(0.003, 0.004, 0.1, 1);
    CHECK_CASE("line of one axis")
    check_one_axis();
    {
        struct path_spec specs[] = {circle_spec(PATH_BOTH, 1, 30), square_spec(PATH_CW, 0.05),
                                    line_spec(-0.03, 0.02, 0.05, 0.5)};
        for (int i = 0; i < 3; i++) {
            CHECK_CASE("%s: path_distance against a brute-force search over the path",
                       path_kind_name(specs[i].kind))
            check_distance(&specs[i]);
            CHECK_CASE("%s: path_bounds against a dense sampling, the stroke check",
                       path_kind_name(specs[i].kind))
            check_bounds(&specs[i]);
        }
    }
    CHECK_CASE("bad specs refused with the field's name")
    check_refusals();
    CHECK_CASE("circle ramp: the suggested bounds pass, an exact fit holds the feed")
    check_ramp_bounds();
    CHECK_CASE("path_eval is cheap: time per call")
    {
        struct path_spec s = circle_spec(PATH_BOTH, 1, 0);
        struct path p;
        if (!init_ok(&p, &s)) {
            double x[N], v[N], a[N], sum = 0, t0 = now_s();
            int calls = 1000000;
            for (int i = 0; i < calls; i++) {
                path_eval(&p, path_end_s(&p) * i / calls, x, v, a);
                sum += x[0] + v[1] + a[0];
            }
            double ns = (now_s() - t0) / calls * 1e9;
            printf("# path_eval: %.0f ns a call (checksum %g)\n", ns, sum);
            /* a 10 kHz tick is 100 us: even a loaded machine stays far below */
            CHECK(ns < 10000, "%.0f ns a call", ns);
        }
    }
    return check_done();
}
