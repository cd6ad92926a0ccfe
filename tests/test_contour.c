/* test_contour: the circular test (contour/circle.h) against what it did not compute.
 *
 * Synthetic X-Y paths, not from the bench: a commanded circle at a feed, sampled like a
 * 1 to 10 kHz record, passed through this file's own models of each effect in the
 * axes' coordinates (a first-order lag per axis integrated exactly, a play operator for
 * backlash, a sticking axis's spike after its reversal, scale and squareness of the
 * axes), plus 0.1 um noise and 0.1 um quantisation. The library sees only the sampled
 * table positions. Its figures are held against:
 *   - the closed forms of docs/contour.md, section 2 (orientation within 5 degrees,
 *     magnitude within 20 %);
 *   - a brute-force minimum zone: every centre of a 0.05 um grid, exact distances;
 *     f(c) = max - min is 2-Lipschitz in c, so grid minimum and optimum agree within
 *     sqrt(2) times the grid step;
 *   - exact geometry for the LSQ circle and F of an offset, noise-free circle.
 * The polar plot goes to $HIL_TEST_OUT (default build/test-out/contour/). */
#include "tests/check.h"

#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "common/rng.h"
#include "contour/circle.h"
#include "plot/plot.h"

#define DEG (M_PI / 180)

static const char *g_out = "build/test-out/contour";

/* One synthetic run: the commanded circle, the effects, the record. */
struct gen {
    double r_m, cx_m, cy_m;
    enum circ_dir dir;
    double fs_hz, feed_mm_min;
    double theta0_deg;         /* the evaluated part starts here */
    double scale_x, scale_y;   /* x_true = cx + (1 + scale_x) (x - cx) */
    double alpha;              /* rad: x_true += alpha (y - cy) */
    double tau_x_s, tau_y_s;   /* first-order lag of each axis */
    double play_x_m, play_y_m; /* backlash: the table trails the motor by play/2 */
    double spike_m, spike_deg; /* outward spike h x e^(1-x), x = phi / spike_deg */
    double noise_m, quant_m;   /* measurement */
    uint64_t seed;
};

/* The defaults every case starts from: a clean circle, noise and quantisation on. */
static struct gen gen_default(double r_mm, enum circ_dir dir, double fs_hz, double feed)
{
    return (struct gen){.r_m = r_mm * 1e-3,
                        .cx_m = 0.1234,
                        .cy_m = -0.0456,
                        .dir = dir,
                        .fs_hz = fs_hz,
                        .feed_mm_min = feed,
                        .theta0_deg = 10,
                        .noise_m = 0.1e-6,
                        .quant_m = 0.1e-6,
                        .seed = 7};
}

/* An axis's first-order lag, the command linear over a substep: exact. */
struct lag {
    double x, tau;
};
static double lag_step(struct lag *l, double u0, double u1, double dt)
{
    if (l->tau <= 0)
        return l->x = u1;
    double a = exp(-dt / l->tau), du = (u1 - u0) / dt;
    l->x = u1 - l->tau * du + (l->x - u0 + l->tau * du) * a;
    return l->x;
}

/* The play operator: the table moves only once the motor has taken up the gap. */
static double play_step(double *p, double m, double b)
{
    if (m - *p > b / 2)
        *p = m - b / 2;
    else if (m - *p < -b / 2)
        *p = m + b / 2;
    return *p;
}

static double alpha_fn(double x)
{
    return x < 0 ? 0 : x * exp(1 - x);
}

/* Runs g, feeding the evaluated part (commanded path angle 0 .. 360 degrees after
 * theta0) into c (initialised here). Returns what circ_finish returned. */
static int gen_run(const struct gen *g, struct circ_eval *c, struct circ_result *r,
                   struct hb_err *e)
{
    struct circ_spec s = {.cx_m = g->cx_m,
                          .cy_m = g->cy_m,
                          .r_m = g->r_m,
                          .dir = g->dir,
                          .feed_mm_min = g->feed_mm_min};
    int rc = circ_init(c, &s, e);
    if (rc < 0)
        return rc;
    const double R = g->r_m, v = g->feed_mm_min / 60000, w = v / R, dt = 1 / g->fs_hz;
    const double lead = 45 * DEG, th0 = g->theta0_deg * DEG;
    /* Substeps for the lag: 100 kHz or finer (the others act on the samples). */
    int sub = g->tau_x_s > 0 || g->tau_y_s > 0 ? (int)ceil(1e5 / g->fs_hz) : 1;
    double h = dt / sub;
    double ths = th0 - g->dir * lead;
    long nsteps = (long)ceil((2 * lead + 2 * M_PI) / (w * dt));
    double ux = g->cx_m + R * cos(ths), uy = g->cy_m + R * sin(ths);
    /* Started on their steady lag behind the command. */
    struct lag lx = {ux - g->tau_x_s * (-g->dir * R * w * sin(ths)), g->tau_x_s};
    struct lag ly = {uy - g->tau_y_s * (g->dir * R * w * cos(ths)), g->tau_y_s};
    double vx0 = -g->dir * sin(ths), vy0 = g->dir * cos(ths);
    double px = ux - (vx0 > 0 ? 1 : -1) * g->play_x_m / 2;
    double py = uy - (vy0 > 0 ? 1 : -1) * g->play_y_m / 2;
    double mx = lx.x, my = ly.x;
    for (long k = 0; k <= nsteps; k++) {
        double th = ths + g->dir * w * k * dt;
        if (k > 0)
            for (int j = 1; j <= sub; j++) {
                double ta = ths + g->dir * w * ((k - 1) * dt + (j - 1) * h);
                double tb = ths + g->dir * w * ((k - 1) * dt + j * h);
                mx = lag_step(&lx, g->cx_m + R * cos(ta), g->cx_m + R * cos(tb), h);
                my = lag_step(&ly, g->cy_m + R * sin(ta), g->cy_m + R * sin(tb), h);
            }
        double tx = play_step(&px, mx, g->play_x_m), ty = play_step(&py, my, g->play_y_m);
        if (g->spike_m > 0) {
            /* The command's last reversal of X (theta = m pi) and of Y (pi/2 + m pi) in
             * path order; the spike points outward, to the side the axis reversed at. */
            double rx = g->dir > 0 ? floor(th / M_PI) * M_PI : ceil(th / M_PI) * M_PI;
            double ry = M_PI / 2 + (g->dir > 0 ? floor((th - M_PI / 2) / M_PI)
                                               : ceil((th - M_PI / 2) / M_PI)) *
                                       M_PI;
            double wd = g->spike_deg * DEG;
            tx += cos(rx) * g->spike_m * alpha_fn(g->dir * (th - rx) / wd);
            ty += sin(ry) * g->spike_m * alpha_fn(g->dir * (th - ry) / wd);
        }
        double xt = g->cx_m + (1 + g->scale_x) * (tx - g->cx_m) + g->alpha * (ty - g->cy_m);
        double yt = g->cy_m + (1 + g->scale_y) * (ty - g->cy_m);
        double phi = g->dir * (th - th0);
        if (phi < -1e-12 || phi > 2 * M_PI + 1e-12)
            continue;
        double xm = xt + g->noise_m * rng_gauss(g->seed, k, RNG_STREAM_USER);
        double ym = yt + g->noise_m * rng_gauss(g->seed, k, RNG_STREAM_USER + 1);
        if (g->quant_m > 0) {
            xm = g->quant_m * round(xm / g->quant_m);
            ym = g->quant_m * round(ym / g->quant_m);
        }
        if ((rc = circ_add(c, xm, ym, e)) < 0)
            return rc;
    }
    return circ_finish(c, r, e);
}

/* Both directions of g; returns 0 when both evaluated and paired. */
struct both {
    struct circ_eval cw, ccw;
    struct circ_result rcw, rccw;
    struct circ_pair_result p;
};
static int gen_both(struct gen g, struct both *b)
{
    struct hb_err e = {{0}};
    memset(b, 0, sizeof *b);
    g.dir = CIRC_CW;
    int rc = gen_run(&g, &b->cw, &b->rcw, &e);
    CHECK(rc == 0, "CW: %s", e.msg);
    g.dir = CIRC_CCW;
    g.seed += 1000;
    int rc2 = gen_run(&g, &b->ccw, &b->rccw, &e);
    CHECK(rc2 == 0, "CCW: %s", e.msg);
    if (rc < 0 || rc2 < 0)
        return -1;
    rc = circ_pair(&b->cw, &b->ccw, &b->p, &e);
    CHECK(rc == 0, "pair: %s", e.msg);
    return rc;
}

static void both_free(struct both *b)
{
    circ_free(&b->cw);
    circ_free(&b->ccw);
}

/* |a - b| on the half circle of an ellipse's orientation. */
static double orient_diff(double a, double b)
{
    return fabs(remainder(a - b, 180.0));
}

#define CHECK_REL(got, want, rel)                                                              \
    CHECK(fabs((got) - (want)) <= (rel)*fabs(want), "%s = %.4g, closed form %.4g (%+.1f %%)",  \
          #got, (double)(got), (double)(want), 100 * ((got) - (want)) / (want))

/* The sampling of each radius: slow records at the large radius, fast feeds at the
 * small, as a 1 .. 10 kHz record at 500 .. 5000 mm/min. */
static const struct {
    double r_mm, fs_hz, feed;
} cfg[3] = {{10, 1000, 5000}, {25, 5000, 2000}, {50, 10000, 500}};

/* What no case but the named one may show, in one direction. */
static void check_absent(const struct circ_result *r, const char *what, bool scale, bool square,
                         bool bx, bool by, bool spikes)
{
    const struct circ_diag *d = &r->diag;
    if (scale)
        CHECK(!d->scale.present, "%s: scale %.3g ppm (p-v %.3g um, threshold %.3g)", what,
              d->scale.value, d->scale.size_um, d->scale.thresh_um);
    if (square)
        CHECK(!d->squareness.present, "%s: 45-degree ellipse p-v %.3g um (threshold %.3g)",
              what, d->squareness.size_um, d->squareness.thresh_um);
    if (bx)
        CHECK(!d->backlash_x.present, "%s: backlash X %.3g um (threshold %.3g)", what,
              d->backlash_x.value, d->backlash_x.thresh_um);
    if (by)
        CHECK(!d->backlash_y.present, "%s: backlash Y %.3g um (threshold %.3g)", what,
              d->backlash_y.value, d->backlash_y.thresh_um);
    if (spikes)
        CHECK(!d->spikes.present, "%s: spike %.3g um (threshold %.3g)", what, d->spikes.value,
              d->spikes.thresh_um);
}

static void test_clean(void)
{
    const struct {
        double r_mm, fs, feed;
    } runs[] = {{10, 1000, 5000},
                {10, 10000, 500},
                {25, 5000, 2000},
                {50, 10000, 500},
                {50, 1000, 5000}};
    for (size_t i = 0; i < sizeof runs / sizeof runs[0]; i++)
        CHECK_CASE("clean circle R = %g mm, %g kHz, %g mm/min: no signature, H < 1 um",
                   runs[i].r_mm, runs[i].fs / 1e3, runs[i].feed)
        {
            struct both b;
            struct gen g = gen_default(runs[i].r_mm, CIRC_CCW, runs[i].fs, runs[i].feed);
            g.seed = 11 + i;
            if (gen_both(g, &b) == 0) {
                check_absent(&b.rcw, "CW", true, true, true, true, true);
                check_absent(&b.rccw, "CCW", true, true, true, true, true);
                CHECK(b.p.e45 == CIRC_E45_NONE, "45-degree class %s (same %.3g, flip %.3g um)",
                      circ_e45_name(b.p.e45), b.p.e45_same_pv_um, b.p.e45_flip_pv_um);
                CHECK(!b.p.diag.servo.present && !b.p.diag.scale.present,
                      "pair shows a signature");
                CHECK(b.p.h_um < 1, "H = %.3g um", b.p.h_um);
                CHECK(b.rccw.g_mz_um <= b.rccw.g_lsq_um + 1e-9, "MZ %.4g > LSQ %.4g",
                      b.rccw.g_mz_um, b.rccw.g_lsq_um);
                printf("    n %zu: G_mz %.3f G_lsq %.3f F %.3f H %.3f um, noise %.3f um, "
                       "ellipse %.3f um, largest spike %.3f um\n",
                       b.rccw.n, b.rccw.g_mz_um, b.rccw.g_lsq_um, b.rccw.f_um, b.p.h_um,
                       b.rccw.noise_um, b.rccw.ellipse_pv_um, b.rccw.diag.spikes.value);
            }
            both_free(&b);
        }
}

static void test_scale(void)
{
    const double e_ppm[3] = {150, -150, 100}; /* X long, Y long (as -), X long */
    for (int i = 0; i < 3; i++)
        CHECK_CASE("scale mismatch %+g ppm at R = %g mm: ellipse at %g deg, p-v R e", e_ppm[i],
                   cfg[i].r_mm, e_ppm[i] > 0 ? 0.0 : 90.0)
        {
            struct gen g = gen_default(cfg[i].r_mm, CIRC_CCW, cfg[i].fs_hz, cfg[i].feed);
            if (e_ppm[i] > 0)
                g.scale_x = e_ppm[i] * 1e-6;
            else
                g.scale_y = -e_ppm[i] * 1e-6;
            struct both b;
            if (gen_both(g, &b) == 0) {
                const struct circ_result *rs[2] = {&b.rcw, &b.rccw};
                for (int d = 0; d < 2; d++) {
                    const struct circ_result *r = rs[d];
                    CHECK(r->diag.scale.present, "scale not present (p-v %.3g um)",
                          r->diag.scale.size_um);
                    CHECK_REL(r->diag.scale.value, e_ppm[i], 0.2);
                    CHECK_REL(r->ellipse_pv_um, fabs(e_ppm[i]) * cfg[i].r_mm * 1e-3, 0.2);
                    CHECK(orient_diff(r->ellipse_deg, e_ppm[i] > 0 ? 0 : 90) <= 5,
                          "orientation %.2f deg", r->ellipse_deg);
                    check_absent(r, d ? "CCW" : "CW", false, true, true, true, true);
                }
                CHECK(b.p.e45 == CIRC_E45_NONE, "45-degree class %s", circ_e45_name(b.p.e45));
                CHECK_REL(b.p.diag.scale.value, e_ppm[i], 0.2);
                printf("    scale %.2f ppm (closed form %g), ellipse %.3f um at %.2f deg\n",
                       b.p.diag.scale.value, e_ppm[i], b.rccw.ellipse_pv_um,
                       b.rccw.ellipse_deg);
            }
            both_free(&b);
        }
}

static void test_squareness(void)
{
    const double a_um_m[3] = {150, -100, 50};
    for (int i = 0; i < 3; i++)
        CHECK_CASE("squareness %+g um/m at R = %g mm: ellipse at %g deg both ways, p-v R alpha",
                   a_um_m[i], cfg[i].r_mm, a_um_m[i] > 0 ? 45.0 : 135.0)
        {
            struct gen g = gen_default(cfg[i].r_mm, CIRC_CCW, cfg[i].fs_hz, cfg[i].feed);
            g.alpha = a_um_m[i] * 1e-6;
            double want_deg = a_um_m[i] > 0 ? 45 : 135;
            struct both b;
            if (gen_both(g, &b) == 0) {
                const struct circ_result *rs[2] = {&b.rcw, &b.rccw};
                for (int d = 0; d < 2; d++) {
                    const struct circ_result *r = rs[d];
                    CHECK(r->diag.squareness.present, "not present");
                    CHECK_REL(r->diag.squareness.value, a_um_m[i], 0.2);
                    CHECK(orient_diff(r->ellipse_deg, want_deg) <= 5, "orientation %.2f deg",
                          r->ellipse_deg);
                    check_absent(r, d ? "CCW" : "CW", true, false, true, true, true);
                }
                CHECK(b.p.e45 == CIRC_E45_SAME, "class %s (same %.3g, flip %.3g um)",
                      circ_e45_name(b.p.e45), b.p.e45_same_pv_um, b.p.e45_flip_pv_um);
                CHECK_REL(b.p.diag.squareness.value, a_um_m[i], 0.2);
                CHECK(!b.p.diag.servo.present, "servo %.3g ms", b.p.diag.servo.value);
                printf("    squareness %.2f um/m (closed form %g), CW %.2f deg, CCW %.2f deg\n",
                       b.p.diag.squareness.value, a_um_m[i], b.rcw.ellipse_deg,
                       b.rccw.ellipse_deg);
            }
            both_free(&b);
        }
}

static void test_servo(void)
{
    /* tau_x, tau_y: dtau = tau_x - tau_y */
    const double tx[3] = {1.0e-3, 1.6e-3, 2.0e-3}, ty[3] = {1.3e-3, 1.2e-3, 1.5e-3};
    for (int i = 0; i < 3; i++) {
        double dtau_ms = (tx[i] - ty[i]) * 1e3;
        double v_mm_s = cfg[i].feed / 60;
        CHECK_CASE("servo mismatch %+.1f ms at R = %g mm, %g mm/min: flipping 45-degree "
                   "ellipse, p-v feed * dtau = %.2f um",
                   dtau_ms, cfg[i].r_mm, cfg[i].feed, v_mm_s * fabs(dtau_ms))
        {
            struct gen g = gen_default(cfg[i].r_mm, CIRC_CCW, cfg[i].fs_hz, cfg[i].feed);
            g.tau_x_s = tx[i];
            g.tau_y_s = ty[i];
            struct both b;
            if (gen_both(g, &b) == 0) {
                double ccw_deg = dtau_ms > 0 ? 45 : 135, cw_deg = 180 - ccw_deg;
                CHECK(orient_diff(b.rccw.ellipse_deg, ccw_deg) <= 5, "CCW orientation %.2f",
                      b.rccw.ellipse_deg);
                CHECK(orient_diff(b.rcw.ellipse_deg, cw_deg) <= 5, "CW orientation %.2f",
                      b.rcw.ellipse_deg);
                CHECK(b.p.e45 == CIRC_E45_FLIP, "class %s (same %.3g, flip %.3g um)",
                      circ_e45_name(b.p.e45), b.p.e45_same_pv_um, b.p.e45_flip_pv_um);
                CHECK(b.p.diag.servo.present, "servo not present");
                CHECK_REL(b.p.diag.servo.value, dtau_ms, 0.2);
                CHECK_REL(b.p.e45_flip_pv_um, v_mm_s * fabs(dtau_ms), 0.2);
                CHECK(!b.p.diag.squareness.present, "squareness %.3g um/m",
                      b.p.diag.squareness.value);
                /* The lag's amplitude loss is second order (scale-like); not checked. */
                check_absent(&b.rcw, "CW", false, false, true, true, true);
                check_absent(&b.rccw, "CCW", false, false, true, true, true);
                printf("    dtau %.4f ms (closed form %.4f), flip p-v %.3f um, same %.3f um, "
                       "scale-like %.3f um\n",
                       b.p.diag.servo.value, dtau_ms, b.p.e45_flip_pv_um, b.p.e45_same_pv_um,
                       b.p.diag.scale.size_um);
            }
            both_free(&b);
        }
    }
}

static void test_backlash(void)
{
    const double b_um[3] = {4, 4, 6};
    const bool on_x[3] = {true, false, true};
    for (int i = 0; i < 3; i++)
        CHECK_CASE("backlash %g um on %c at R = %g mm: steps of b at its reversals, H = b",
                   b_um[i], on_x[i] ? 'X' : 'Y', cfg[i].r_mm)
        {
            struct gen g = gen_default(cfg[i].r_mm, CIRC_CCW, cfg[i].fs_hz, cfg[i].feed);
            if (on_x[i])
                g.play_x_m = b_um[i] * 1e-6;
            else
                g.play_y_m = b_um[i] * 1e-6;
            struct both b;
            if (gen_both(g, &b) == 0) {
                const struct circ_result *rs[2] = {&b.rcw, &b.rccw};
                for (int d = 0; d < 2; d++) {
                    const struct circ_result *r = rs[d];
                    const struct circ_sig *s =
                        on_x[i] ? &r->diag.backlash_x : &r->diag.backlash_y;
                    CHECK(s->present, "%s: backlash not present", d ? "CCW" : "CW");
                    CHECK_REL(s->value, b_um[i], 0.2);
                    for (int j = 0; j < 4; j++) {
                        bool its = (j % 2 == 0) == on_x[i];
                        if (its)
                            CHECK_REL(r->cross[j].step_um, b_um[i], 0.2);
                        else
                            CHECK(fabs(r->cross[j].step_um) < CIRC_FLOOR_UM,
                                  "step %.3g um at %g deg", r->cross[j].step_um,
                                  r->cross[j].angle_deg);
                    }
                    check_absent(r, d ? "CCW" : "CW", true, false, !on_x[i], on_x[i], true);
                }
                CHECK_REL(b.p.h_um, b_um[i], 0.2);
                CHECK(b.p.e45 == CIRC_E45_NONE, "class %s (same %.3g, flip %.3g um)",
                      circ_e45_name(b.p.e45), b.p.e45_same_pv_um, b.p.e45_flip_pv_um);
                printf("    backlash %.3f um (b = %g), H %.3f um at %.1f deg, steps CCW "
                       "%.3f %.3f %.3f %.3f um\n",
                       (on_x[i] ? b.p.diag.backlash_x : b.p.diag.backlash_y).value, b_um[i],
                       b.p.h_um, b.p.h_deg, b.rccw.cross[0].step_um, b.rccw.cross[1].step_um,
                       b.rccw.cross[2].step_um, b.rccw.cross[3].step_um);
            }
            both_free(&b);
        }
}

/* The width at half height of x e^(1-x), in units of its peak's position, by
 * bisection on each side of the peak at x = 1. */
static double alpha_width(void)
{
    double lo[2] = {0, 1}, hi[2] = {1, 20};
    for (int it = 0; it < 200; it++) {
        double m0 = (lo[0] + hi[0]) / 2, m1 = (lo[1] + hi[1]) / 2;
        if (alpha_fn(m0) < 0.5)
            lo[0] = m0;
        else
            hi[0] = m0;
        if (alpha_fn(m1) > 0.5)
            lo[1] = m1;
        else
            hi[1] = m1;
    }
    return lo[1] - lo[0];
}

static void test_spikes(void)
{
    const double h_um[3] = {3, 4, 3}, at_deg[3] = {1.5, 2.0, 1.0};
    double wrel = alpha_width();
    for (int i = 0; i < 3; i++)
        CHECK_CASE("reversal spikes %g um peaking %g deg after each crossing at R = %g mm: "
                   "height, width %.2f deg",
                   h_um[i], at_deg[i], cfg[i].r_mm, wrel * at_deg[i])
        {
            struct gen g = gen_default(cfg[i].r_mm, CIRC_CCW, cfg[i].fs_hz, cfg[i].feed);
            g.spike_m = h_um[i] * 1e-6;
            g.spike_deg = at_deg[i];
            struct both b;
            if (gen_both(g, &b) == 0) {
                const struct circ_result *rs[2] = {&b.rcw, &b.rccw};
                for (int d = 0; d < 2; d++) {
                    const struct circ_result *r = rs[d];
                    CHECK(r->diag.spikes.present, "no spike");
                    for (int j = 0; j < 4; j++) {
                        const struct circ_crossing *x = &r->cross[j];
                        CHECK(x->spike_present, "%s, %g deg: no spike", d ? "CCW" : "CW",
                              x->angle_deg);
                        CHECK_REL(x->spike_um, h_um[i], 0.2);
                        CHECK_REL(x->spike_width_deg, wrel * at_deg[i], 0.2);
                        /* The top of x e^(1-x) is flat (2 % down at 1.2 x its
                         * peak's angle): the peak's place is only bounded. */
                        CHECK(x->spike_at_deg > 0 && x->spike_at_deg < wrel * at_deg[i],
                              "peak %.2f deg after the crossing", x->spike_at_deg);
                        CHECK(fabs(x->step_um) < CIRC_FLOOR_UM, "step %.3g um at %g deg",
                              x->step_um, x->angle_deg);
                    }
                    check_absent(r, d ? "CCW" : "CW", true, true, true, true, false);
                }
                CHECK(b.p.e45 == CIRC_E45_NONE, "class %s", circ_e45_name(b.p.e45));
                printf("    CCW spikes %.3f %.3f %.3f %.3f um (h = %g), widths %.2f %.2f %.2f "
                       "%.2f deg (closed form %.2f)\n",
                       b.rccw.cross[0].spike_um, b.rccw.cross[1].spike_um,
                       b.rccw.cross[2].spike_um, b.rccw.cross[3].spike_um, h_um[i],
                       b.rccw.cross[0].spike_width_deg, b.rccw.cross[1].spike_width_deg,
                       b.rccw.cross[2].spike_width_deg, b.rccw.cross[3].spike_width_deg,
                       wrel * at_deg[i]);
            }
            both_free(&b);
        }
}

/* The minimum zone of samples of a wavy circle against every centre of a grid. */
static void test_minzone(void)
{
    for (uint64_t seed = 1; seed <= 3; seed++)
        CHECK_CASE("minimum zone = brute-force grid (0.05 um) within sqrt(2) x step, <= LSQ "
                   "(seed %llu)",
                   (unsigned long long)seed)
        {
            const double R = 0.025, cx = 0.05, cy = 0.02;
            const size_t n = 1500;
            struct circ_spec s = {.cx_m = cx, .cy_m = cy, .r_m = R, .dir = CIRC_CCW};
            struct circ_eval c;
            struct hb_err e = {{0}};
            CHECK(circ_init(&c, &s, &e) == 0, "%s", e.msg);
            double amp[9], ph[9];
            for (int k = 2; k <= 8; k++) {
                amp[k] = (0.5 + 1.5 * rng_uniform(seed, k, 1)) * 1e-6;
                ph[k] = 2 * M_PI * rng_uniform(seed, k, 2);
            }
            double *x = malloc(n * sizeof *x), *y = malloc(n * sizeof *y);
            for (size_t i = 0; i < n; i++) {
                double th = 2 * M_PI * i / (n - 1), r = R;
                for (int k = 2; k <= 8; k++)
                    r += amp[k] * cos(k * th + ph[k]);
                r += 0.2e-6 * rng_gauss(seed, (int64_t)i, 3);
                x[i] = cx + 3e-6 + r * cos(th);
                y[i] = cy - 2e-6 + r * sin(th);
                circ_add(&c, x[i], y[i], &e);
            }
            struct circ_result res;
            int rc = circ_finish(&c, &res, &e);
            CHECK(rc == 0, "%s", e.msg);
            if (rc == 0) {
                double lx = cx + res.lsq_dx_um * 1e-6, ly = cy + res.lsq_dy_um * 1e-6;
                const double step = 0.05e-6, span = 4e-6;
                int m = (int)lround(span / step);
                double best = INFINITY, bx = 0, by = 0;
                for (int i = -m; i <= m; i++)
                    for (int j = -m; j <= m; j++) {
                        double a = lx + i * step, b = ly + j * step, lo = INFINITY,
                               hi = -INFINITY;
                        for (size_t k = 0; k < n; k++) {
                            double d = hypot(x[k] - a, y[k] - b);
                            lo = fmin(lo, d);
                            hi = fmax(hi, d);
                        }
                        if (hi - lo < best)
                            best = hi - lo, bx = a, by = b;
                    }
                double mzx = cx + res.mz_dx_um * 1e-6, mzy = cy + res.mz_dy_um * 1e-6;
                CHECK(fabs(mzx - lx) < span - 2 * step && fabs(mzy - ly) < span - 2 * step,
                      "the MZ centre lies outside the grid: the comparison would be void");
                double grid_um = best * 1e6;
                CHECK(res.g_mz_um <= grid_um + 1e-6, "MZ %.5f um above the grid's minimum %.5f",
                      res.g_mz_um, grid_um);
                CHECK(grid_um - res.g_mz_um <= sqrt(2) * step * 1e6,
                      "grid minimum %.5f um, MZ %.5f: more apart than sqrt(2) x step", grid_um,
                      res.g_mz_um);
                CHECK(res.g_mz_um <= res.g_lsq_um + 1e-9, "MZ %.5f > LSQ %.5f", res.g_mz_um,
                      res.g_lsq_um);
                printf("    G_mz %.4f um, grid %.4f um (centre %.3f, %.3f um from MZ's), "
                       "G_lsq %.4f um\n",
                       res.g_mz_um, grid_um, (bx - mzx) * 1e6, (by - mzy) * 1e6, res.g_lsq_um);
            }
            free(x);
            free(y);
            circ_free(&c);
        }
}

/* An exact circle off the nominal one: the LSQ circle finds it, F is 2 |offset|. */
static void test_offset_circle(void)
{
    CHECK_CASE("offset circle (5, -3) um, radius +2 um, no noise: LSQ exact, F = 2 |d|, G = 0")
    {
        struct gen g = gen_default(25, CIRC_CCW, 2000, 3000);
        g.noise_m = g.quant_m = 0;
        g.cx_m += 5e-6;
        g.cy_m -= 3e-6;
        g.r_m += 2e-6;
        struct circ_eval c;
        struct circ_result r;
        struct hb_err e = {{0}};
        /* The nominal circle is gen_default's; the path is g's, 5, -3 um and 2 um off. */
        struct circ_spec s = {.cx_m = 0.1234,
                              .cy_m = -0.0456,
                              .r_m = 0.025,
                              .dir = CIRC_CCW,
                              .feed_mm_min = 3000};
        CHECK(circ_init(&c, &s, &e) == 0, "%s", e.msg);
        size_t n = 4000;
        for (size_t i = 0; i <= n; i++) {
            double th = 2 * M_PI * i / n;
            circ_add(&c, g.cx_m + g.r_m * cos(th), g.cy_m + g.r_m * sin(th), &e);
        }
        int rc = circ_finish(&c, &r, &e);
        CHECK(rc == 0, "%s", e.msg);
        if (rc == 0) {
            double d = hypot(5, 3);
            CHECK_NEAR(r.lsq_dx_um, 5, 1e-6);
            CHECK_NEAR(r.lsq_dy_um, -3, 1e-6);
            CHECK_NEAR(r.lsq_dr_um, 2, 1e-6);
            /* r - R = dr + d cos(theta - phi) + O(d^2 / R): 1e-3 um. */
            CHECK_NEAR(r.f_max_um, 2 + d, 2e-3);
            CHECK_NEAR(r.f_min_um, 2 - d, 2e-3);
            CHECK_NEAR(r.g_lsq_um, 0, 1e-6);
            CHECK_NEAR(r.g_mz_um, 0, 1e-6);
            CHECK_NEAR(r.mz_dx_um, 5, 1e-3);
            check_absent(&r, "offset", true, true, true, true, true);
        }
        circ_free(&c);
    }
}

static bool has(const char *msg, const char *want)
{
    return strstr(msg, want) != NULL;
}

/* A perfect circle of n samples over span_deg in direction dir (the path's own). */
static int feed_circle(struct circ_eval *c, size_t n, double span_deg, int path_dir,
                       struct hb_err *e)
{
    for (size_t i = 0; i < n; i++) {
        double th = path_dir * span_deg * DEG * i / (n - 1);
        int rc = circ_add(c, 0.025 * cos(th), 0.025 * sin(th), e);
        if (rc < 0)
            return rc;
    }
    return 0;
}

/* Checks that circ_finish refuses what c was fed (saying why in e), then frees c. */
static void finish_refused(struct circ_eval *c, struct hb_err *e)
{
    struct circ_result r;
    CHECK(circ_finish(c, &r, e) == -EINVAL, "accepted");
    circ_free(c);
}

static void test_bad_input(void)
{
    struct circ_spec ok = {.r_m = 0.025, .dir = CIRC_CCW, .feed_mm_min = 1000};
    struct circ_eval c;
    struct hb_err e;
    const double bad_r[] = {0, -0.01, NAN, INFINITY};
    for (size_t i = 0; i < 4; i++)
        CHECK_CASE("refused: radius %g", bad_r[i])
        {
            struct circ_spec s = ok;
            s.r_m = bad_r[i];
            e.msg[0] = 0;
            CHECK(circ_init(&c, &s, &e) == -EINVAL, "accepted");
            CHECK(has(e.msg, "radius"), "message: %s", e.msg);
        }
    CHECK_CASE("refused: direction 0, a NaN centre, a negative feed")
    {
        struct circ_spec s = ok;
        s.dir = 0;
        CHECK(circ_init(&c, &s, &e) == -EINVAL && has(e.msg, "dir"), "%s", e.msg);
        s = ok;
        s.cx_m = NAN;
        CHECK(circ_init(&c, &s, &e) == -EINVAL && has(e.msg, "centre"), "%s", e.msg);
        s = ok;
        s.feed_mm_min = -5;
        CHECK(circ_init(&c, &s, &e) == -EINVAL && has(e.msg, "feed"), "%s", e.msg);
    }
    CHECK_CASE("refused: a non-finite sample, named by its index")
    {
        CHECK(circ_init(&c, &ok, &e) == 0, "%s", e.msg);
        feed_circle(&c, 3, 1, 1, &e);
        CHECK(circ_add(&c, NAN, 0.01, &e) == -EINVAL, "accepted");
        CHECK(has(e.msg, "sample 3") && has(e.msg, "not finite"), "message: %s", e.msg);
        CHECK(circ_add(&c, 0.01, INFINITY, &e) == -EINVAL, "accepted");
        CHECK(c.n == 3, "a refused sample was added: n = %zu", c.n);
        circ_free(&c);
    }
    CHECK_CASE("refused: fewer than %d samples", CIRC_MIN_SAMPLES)
    {
        circ_init(&c, &ok, &e);
        feed_circle(&c, 200, 360, 1, &e);
        finish_refused(&c, &e);
        CHECK(has(e.msg, "200 samples") && has(e.msg, "at least 360"), "message: %s", e.msg);
    }
    CHECK_CASE("refused: a span of 300 degrees")
    {
        circ_init(&c, &ok, &e);
        feed_circle(&c, 2000, 300, 1, &e);
        finish_refused(&c, &e);
        CHECK(has(e.msg, "covers 300.000 degrees") && has(e.msg, "needs 360"), "message: %s",
              e.msg);
    }
    CHECK_CASE("refused: a clockwise path declared counter-clockwise")
    {
        circ_init(&c, &ok, &e);
        feed_circle(&c, 2000, 360, -1, &e);
        finish_refused(&c, &e);
        CHECK(has(e.msg, "clockwise") && has(e.msg, "CIRC_CCW"), "message: %s", e.msg);
    }
    CHECK_CASE("refused: samples 2 degrees apart")
    {
        circ_init(&c, &ok, &e);
        feed_circle(&c, 181, 360, 1, &e);
        feed_circle(&c, 400, 1, 1, &e); /* enough samples, still a gap */
        finish_refused(&c, &e);
        CHECK(has(e.msg, "degrees apart"), "message: %s", e.msg);
    }
    CHECK_CASE("refused: millimetres given as metres (a sample off the circle)")
    {
        circ_init(&c, &ok, &e);
        feed_circle(&c, 2000, 360, 1, &e);
        circ_add(&c, 25.0, 0, &e);
        finish_refused(&c, &e);
        CHECK(has(e.msg, "sample 2000") && has(e.msg, "metres"), "message: %s", e.msg);
    }
    CHECK_CASE("refused: circ_finish twice, a sample after it; pairing mismatches")
    {
        struct circ_eval a, b;
        struct circ_result r;
        circ_init(&a, &ok, &e);
        feed_circle(&a, 2000, 360, 1, &e);
        CHECK(circ_finish(&a, &r, &e) == 0, "%s", e.msg);
        CHECK(circ_finish(&a, &r, &e) == -EINVAL && has(e.msg, "twice"), "%s", e.msg);
        CHECK(circ_add(&a, 0.025, 0, &e) == -EINVAL && has(e.msg, "after circ_finish"), "%s",
              e.msg);
        struct circ_spec s = ok;
        s.r_m = 0.0251;
        circ_init(&b, &s, &e);
        feed_circle(&b, 2000, 360, 1, &e);
        circ_finish(&b, &r, &e);
        struct circ_pair_result p;
        CHECK(circ_pair(&a, &b, &p, &e) == -EINVAL && has(e.msg, "clockwise"), "%s", e.msg);
        CHECK(isnan(circ_hysteresis_um(&a, &b)), "H of two CCW runs");
        circ_free(&b);
        s = ok;
        s.dir = CIRC_CW;
        s.r_m = 0.0251;
        circ_init(&b, &s, &e);
        feed_circle(&b, 2000, 360, -1, &e);
        circ_finish(&b, &r, &e);
        CHECK(circ_pair(&b, &a, &p, &e) == -EINVAL && has(e.msg, "different nominal circles"),
              "%s", e.msg);
        circ_free(&a);
        circ_free(&b);
    }
}

static void test_json_plot(void)
{
    CHECK_CASE("JSON: every key, NaN as null, read back by jansson; polar plot PNG in %s",
               g_out)
    {
        struct gen g = gen_default(10, CIRC_CCW, 1000, 2000);
        g.play_x_m = 5e-6;
        g.spike_m = 2e-6;
        g.spike_deg = 2;
        struct both b;
        if (gen_both(g, &b) == 0) {
            json_t *o = json_object(), *po = json_object(), *cw = json_object();
            CHECK(circ_result_json(o, &b.rccw) == 0, "circ_result_json");
            CHECK(circ_result_json(cw, &b.rcw) == 0, "circ_result_json");
            CHECK(circ_pair_json(po, &b.p) == 0, "circ_pair_json");
            json_t *top = json_pack("{s:o, s:o, s:o}", "ccw", o, "cw", cw, "pair", po);
            char *text = json_dumps(top, JSON_REAL_PRECISION(9));
            json_decref(top);
            json_error_t je;
            json_t *back = text ? json_loads(text, 0, &je) : NULL;
            CHECK(back, "not read back: %s", text ? je.text : "dump failed");
            if (back) {
                json_t *r = json_object_get(back, "ccw");
                CHECK(json_is_real(json_object_get(r, "g_mz_um")), "g_mz_um");
                CHECK_NEAR(json_real_value(json_object_get(r, "g_mz_um")), b.rccw.g_mz_um,
                           1e-6);
                CHECK(json_array_size(json_object_get(r, "crossings")) == 4, "crossings");
                json_t *dg = json_object_get(r, "diagnosis");
                CHECK(json_is_null(json_object_get(json_object_get(dg, "servo"), "value")),
                      "servo in one direction is not null");
                CHECK(
                    json_is_true(json_object_get(json_object_get(dg, "backlash_x"), "present")),
                    "backlash_x.present");
                json_t *p = json_object_get(back, "pair");
                CHECK(json_is_string(json_object_get(p, "e45")), "e45");
                CHECK(json_is_real(json_object_get(
                          json_object_get(json_object_get(p, "diagnosis"), "servo"), "value")),
                      "pair servo value");
                json_decref(back);
            }
            free(text);
            struct hb_err e = {{0}};
            int rc = plot_polar(g_out, "polar", &b.cw, &b.ccw, &b.p, &e);
            CHECK(rc == 0, "plot_polar: %s", e.msg);
            char path[600];
            snprintf(path, sizeof path, "%s/polar.png", g_out);
            CHECK(plot_png_whole(path), "%s not whole", path);
            snprintf(path, sizeof path, "%s/polar.dat", g_out);
            FILE *f = fopen(path, "r");
            int rows = 0;
            char line[512];
            while (f && fgets(line, sizeof line, f))
                rows += line[0] != '#';
            if (f)
                fclose(f);
            CHECK(rows == CIRC_GRID_N + 1, "%s: %d rows", path, rows);
            CHECK(plot_polar(g_out, "none", NULL, NULL, NULL, &e) == -EINVAL,
                  "nothing plotted");
        }
        both_free(&b);
    }
}

static void mkdir_p(const char *dir)
{
    char p[512];
    snprintf(p, sizeof p, "%s", dir);
    for (char *s = p + 1; *s; s++)
        if (*s == '/') {
            *s = 0;
            mkdir(p, 0755);
            *s = '/';
        }
    mkdir(p, 0755);
}

int main(void)
{
    const char *env = getenv("HIL_TEST_OUT");
    if (env && *env)
        g_out = env;
    mkdir_p(g_out);
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    test_bad_input();
    test_offset_circle();
    test_minzone();
    test_clean();
    test_scale();
    test_squareness();
    test_servo();
    test_backlash();
    test_spikes();
    test_json_plot();
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("    %.2f s\n", (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec));
    return check_done();
}
