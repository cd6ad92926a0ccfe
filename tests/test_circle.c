/* The ISO 230-4 circular test on the bench (hil run scenarios/contour/circle.ini, two
 * axes in lockstep): the five classic ballbar signatures, each made on purpose and read
 * back from summary.json, against its closed form (docs/contour.md, section 2), and a
 * clean circle that shows none of them.
 *
 * Every case: R 10 mm at 2000 mm/min, CW then CCW, both axes the paper's 75 kg axis (so
 * that nothing differs between them but the one thing a case changes); the clean cases
 * without Coulomb and Stribeck friction, whose reversal spikes would cover the others.
 *   servo mismatch   X's kp 10 % above Y's: at a constant feed each axis lags its command
 *                    by (1 - kvff) / kp (the P loop with velocity feedforward over an
 *                    integrating velocity loop), so dtau = (1 - kvff)(1/kp_x - 1/kp_y);
 *                    an ellipse at 45/135 degrees that flips between CW and CCW;
 *   squareness       [machine] squareness_urad = 500: an ellipse at 45 degrees, the same
 *                    both ways, of 500 um/m;
 *   scale mismatch   X's scale_error_ppm = 500: an ellipse along X, the same both ways,
 *                    p-v R e = 5 um;
 *   backlash         10 um on X (semi-closed loop): a step of 10 um at 0 and 180 degrees
 *                    and H of about 10 um;
 *   friction         the paper's friction on: outward spikes at the quadrant crossings,
 *                    none without it, higher at 3000 than at 1000 mm/min, and as high as
 *                    an independent simulator (tools/eval/indsim, a Karnopp stick model
 *                    written without plant/) has them on the same circle: within 20 %.
 * Magnitudes within 20 % of the closed form, orientations within 5 degrees. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "common/csv.h"
#include "contour/circle.h"
#include "tests/check.h"
#include "harness/json.h"
#include "harness/proc.h"

static char inst[64], base[160];
static char log_[1 << 16];

static const char *sum_of(const char *name)
{
    static char b[4][300];
    static int i;
    char *p = b[i++ % 4];
    snprintf(p, 300, "%s/%s/summary.json", base, name);
    return p;
}

/* hil run of the circle with the common settings and extra --set pairs. */
static int circle(const char *name, const char *feed, const char *const *sets)
{
    char out[300], fs[64], ds[64];
    snprintf(out, sizeof out, "%s/%s", base, name);
    snprintf(fs, sizeof fs, "motion.feed_mm_min=%s", feed);
    /* Each direction: the lead-in (pi R / 2), the circle, the lead-out, 94.2 mm. */
    snprintf(ds, sizeof ds, "bench.duration_s=%.2f", 0.7 + 2 * 0.0942478 / (atof(feed) / 60e3));
    const char *args[48] = {"--set", "motion.radius_mm=10", "--set", fs, "--set",
                            "motion.dwell_s=0.2", "--set", ds, "--set", "axis.y.mass_kg=75",
                            "--quiet"};
    int n = 11;
    for (int i = 0; sets && sets[i] && n < 46; i++) {
        args[n++] = "--set";
        args[n++] = sets[i];
    }
    args[n] = NULL;
    return proc_hil_run("scenarios/contour/circle.ini", out, inst, args, log_, sizeof log_, 300);
}

static const char *const no_friction[] = {"plant.coulomb=off", "plant.stribeck=off", NULL};

/* no_friction plus more */
static const char *const *with(const char *a, const char *b)
{
    static const char *v[8];
    int n = 0;
    for (int i = 0; no_friction[i]; i++)
        v[n++] = no_friction[i];
    v[n++] = a;
    if (b)
        v[n++] = b;
    v[n] = NULL;
    return v;
}

static double num(const char *name, const char *key)
{
    return json_num(sum_of(name), key);
}

/* 1 or 0 for a boolean, -1 when it is not there */
static int flag(const char *name, const char *key)
{
    double v = json_num(sum_of(name), key);
    return isnan(v) ? -1 : (int)v;
}

static void str_of(const char *name, const char *key, char *out, size_t len)
{
    json_error_t err;
    json_t *root = json_load_file(sum_of(name), 0, &err);
    const char *v = root ? json_string_value(json_object_get(root, key)) : NULL;
    snprintf(out, len, "%s", v ? v : "");
    json_decref(root);
}

/* Angle a within tol degrees of want, on lines (modulo 180). */
static bool near_deg(double a, double want, double tol)
{
    double d = fmod(fabs(a - want), 180);
    return fmin(d, 180 - d) <= tol;
}

/* The largest spike at the 90, 180 and 270 degree crossings of indsim's CCW circle
 * (t_s,x_m,y_m of the true table about (cx, cy)) by the same evaluation as the bench's:
 * the turn at full feed, from the end of the ramp (ta) on, 360 degrees of it. */
static double indsim_spike(const char *csv, double cx, double cy, double r, double ta,
                           double feed_mm_min, char *why, size_t len)
{
    struct csv c;
    struct hb_err e = {0};
    if (csv_load(&c, csv, &e) < 0) {
        snprintf(why, len, "%s", e.msg);
        return NAN;
    }
    int it = csv_col(&c, "t_s"), ix = csv_col(&c, "x_m"), iy = csv_col(&c, "y_m");
    struct circ_spec sp = {.cx_m = cx, .cy_m = cy, .r_m = r, .dir = CIRC_CCW,
                           .feed_mm_min = feed_mm_min};
    struct circ_eval ev;
    struct circ_result res;
    double out = NAN;
    if (it < 0 || ix < 0 || iy < 0 || circ_init(&ev, &sp, &e) < 0) {
        snprintf(why, len, "%.200s: columns t_s, x_m, y_m: %.600s", csv, e.msg);
        csv_free(&c);
        return NAN;
    }
    double turned = 0, last = 0;
    bool first = true;
    for (size_t k = 0; k < c.nrows && turned < 360; k++) {
        if (c.v[k * c.ncols + it] < ta)
            continue;
        double x = c.v[k * c.ncols + ix] - cx, y = c.v[k * c.ncols + iy] - cy;
        double deg = atan2(y, x) * 180 / M_PI;
        if (!first) {
            double s = deg - last;
            s -= 360 * round(s / 360);
            turned += fabs(s);
        }
        first = false;
        last = deg;
        if (circ_add(&ev, x + cx, y + cy, &e) < 0)
            break;
    }
    if (circ_finish(&ev, &res, &e) == 0)
        out = fmax(res.cross[1].spike_um, fmax(res.cross[2].spike_um, res.cross[3].spike_um));
    else
        snprintf(why, len, "%s", e.msg);
    circ_free(&ev);
    csv_free(&c);
    return out;
}

/* Runs circle(name, feed, sets) and checks that hil run exits 0. */
static void circle_ran(const char *name, const char *feed, const char *const *sets)
{
    int st = circle(name, feed, sets);
    CHECK(st == 0, "exit %d:\n%s", st, log_);
}

/* Checks that run name flags iso230.<what> and measures iso230.<key> at 500 within 20 %
 * (say: the message, with a %.1f for the measure). */
static void check_found(const char *name, const char *what, const char *key, const char *say)
{
    char f[64], k[64];
    snprintf(f, sizeof f, "iso230.%s", what);
    snprintf(k, sizeof k, "iso230.%s", key);
    double got = num(name, k);
    CHECK(flag(name, f) == 1 && fabs(got - 500) <= 100, say, got);
}

/* Checks that the CW and the CCW ellipse of run name both lie at deg, within 5 degrees. */
static void check_ellipse(const char *name, double deg)
{
    double cw = num(name, "iso230.cw.ellipse_deg"), ccw = num(name, "iso230.ccw.ellipse_deg");
    CHECK(near_deg(cw, deg, 5) && near_deg(ccw, deg, 5), "ellipse at %.1f / %.1f degrees", cw,
          ccw);
}

int main(void)
{
    snprintf(inst, sizeof inst, "tcircle%d", (int)getpid());
    snprintf(base, sizeof base, "/tmp/hil-%s", inst);
    char cmd[1200];
    snprintf(cmd, sizeof cmd, "rm -rf %s && mkdir -p %s", base, base);
    if (system(cmd) != 0)
        return 1;
    static const char *const sigs[] = {"iso230.scale_mismatch", "iso230.squareness",
                                       "iso230.servo_mismatch", "iso230.backlash_x",
                                       "iso230.backlash_y",     "iso230.reversal_spike"};

    CHECK_CASE("a clean circle (equal axes, no friction, no geometry errors) shows none of "
               "the signatures; its G, F and H stay within a few um") {
        circle_ran("clean", "2000", no_friction);
        for (int i = 0; i < 6; i++)
            CHECK(flag("clean", sigs[i]) == 0, "%s present in a clean circle", sigs[i]);
        CHECK(num("clean", "iso230.cw.G_um") < 5 && num("clean", "iso230.ccw.G_um") < 5 &&
                  num("clean", "iso230.H_um") < 5,
              "G %.2f / %.2f um, H %.2f um", num("clean", "iso230.cw.G_um"),
              num("clean", "iso230.ccw.G_um"), num("clean", "iso230.H_um"));
    }

    CHECK_CASE("servo mismatch (kp of X 10 %% above Y's): an ellipse at 45/135 degrees that "
               "flips between CW and CCW, dtau within 20 %% of (1 - kvff)(1/kp_x - 1/kp_y)") {
        double kp = 70.63, kvff = 0.7995, kpx = 1.1 * kp;
        char set[64];
        snprintf(set, sizeof set, "axis.x.kp=%.6f", kpx);
        circle_ran("servo", "2000", with(set, NULL));
        double want = (1 - kvff) * (1 / kpx - 1 / kp) * 1e3, got = num("servo",
                                                                         "iso230.servo_mismatch_ms");
        printf("# servo mismatch %.4f ms, closed form %.4f ms\n", got, want);
        CHECK(flag("servo", "iso230.servo_mismatch") == 1 && fabs(got - want) <= 0.2 * fabs(want),
              "servo mismatch %.4f ms, closed form %.4f ms", got, want);
        double cw = num("servo", "iso230.cw.ellipse_deg"), ccw = num("servo",
                                                                      "iso230.ccw.ellipse_deg");
        CHECK((near_deg(cw, 45, 5) && near_deg(ccw, 135, 5)) ||
                  (near_deg(cw, 135, 5) && near_deg(ccw, 45, 5)),
              "ellipse at %.1f (CW) and %.1f (CCW) degrees", cw, ccw);
        char e45[16] = "";
        str_of("servo", "iso230.ellipse_45", e45, sizeof e45);
        CHECK(!strcmp(e45, "flip"), "the 45-degree ellipse is '%s'", e45);
        CHECK(flag("servo", "iso230.squareness") == 0 && flag("servo", "iso230.backlash_x") == 0,
              "servo mismatch read as squareness or backlash");
    }

    CHECK_CASE("squareness of 500 urad: an ellipse at 45 degrees, the same CW and CCW, of "
               "500 um/m within 20 %%") {
        circle_ran("square", "2000", with("machine.squareness_urad=500", NULL));
        check_found("square", "squareness", "squareness_um_per_m", "squareness %.1f um/m");
        check_ellipse("square", 45);
        CHECK(flag("square", "iso230.servo_mismatch") == 0, "squareness read as servo mismatch");
    }

    CHECK_CASE("a scale error of 500 ppm on X: an ellipse along X, the same CW and CCW, p-v "
               "R e = 5 um, 500 ppm within 20 %%") {
        circle_ran("scale", "2000", with("axis.x.scale_error_ppm=500", NULL));
        check_found("scale", "scale_mismatch", "scale_mismatch_ppm", "scale mismatch %.1f ppm");
        check_ellipse("scale", 0);
        double pv = num("scale", "iso230.ccw.ellipse_pv_um");
        CHECK(fabs(pv - 5) <= 1, "p-v %.2f um (R e = 5 um)", pv);
    }

    CHECK_CASE("backlash of 10 um on X (semi-closed loop): steps of 10 um at 0 and 180 "
               "degrees, H about 10 um, none on Y") {
        circle_ran("backlash", "2000", with("axis.x.backlash=on", "axis.x.backlash_m=1e-5"));
        double got = num("backlash", "iso230.backlash_x_um"), h = num("backlash", "iso230.H_um");
        CHECK(flag("backlash", "iso230.backlash_x") == 1 && fabs(got - 10) <= 2,
              "backlash X %.2f um", got);
        CHECK(fabs(h - 10) <= 2, "H %.2f um", h);
        double s0 = num("backlash", "iso230.ccw.step_0_um"),
               s180 = num("backlash", "iso230.ccw.step_180_um");
        CHECK(fabs(fabs(s0) - 10) <= 2 && fabs(fabs(s180) - 10) <= 2,
              "steps %.2f um at 0 and %.2f um at 180 degrees", s0, s180);
        CHECK(flag("backlash", "iso230.backlash_y") == 0, "backlash on Y as well");
    }

    CHECK_CASE("friction: outward spikes at the quadrant crossings, none without it, higher "
               "at 3000 than at 1000 mm/min, within 20 %% of the independent simulator's") {
        circle_ran("fric", "2000", NULL);
        double h = num("fric", "iso230.reversal_spike_um");
        CHECK(flag("fric", "iso230.reversal_spike") == 1 && flag("clean", "iso230.reversal_spike") == 0,
              "spikes %.2f um with friction; present without it: %d", h,
              flag("clean", "iso230.reversal_spike"));
        /* Where: the largest spike of each crossing within a few degrees after it. */
        int st1 = circle("fric1000", "1000", NULL), st3 = circle("fric3000", "3000", NULL);
        double h1 = num("fric1000", "iso230.reversal_spike_um"),
               h3 = num("fric3000", "iso230.reversal_spike_um");
        CHECK(st1 == 0 && st3 == 0 && h3 > h1 && h1 > 0, "spikes %.2f um at 1000, %.2f um at "
              "3000 mm/min", h1, h3);
        /* The same circle (R 10 mm, 2000 mm/min, CCW) in the independent simulator. */
        snprintf(cmd, sizeof cmd,
                 "for ax in x y; do awk -v ax=$ax -v R=0.01 -v F=%.17g -v ta=0.2 -v turns=2 -v cx=0.075 "
                 "-v cy=0.075 -v rate=10000 -v hold=0.2 -f tools/eval/circle_ref.awk > "
                 "%s/ref_$ax.csv || exit 1; done && tools/eval/indsim_xy.sh --x %s/ref_x.csv "
                 "--y %s/ref_y.csv --out %s/indsim_xy.csv -- --friction switch",
                 2.0 / 60, base, base, base, base);
        int ist = system(cmd);
        char csv[300], why[1200] = "";
        snprintf(csv, sizeof csv, "%s/indsim_xy.csv", base);
        double want = ist == 0 ? indsim_spike(csv, 0.075, 0.075, 0.01, 0.2, 2000, why, sizeof why)
                               : NAN;
        double ccw = fmax(num("fric", "iso230.ccw.spike_90_um"),
                          fmax(num("fric", "iso230.ccw.spike_180_um"),
                               num("fric", "iso230.ccw.spike_270_um")));
        printf("# spikes: bench %.2f um (CCW, largest at 90/180/270), independent simulator "
               "%.2f um; %.2f um at 1000, %.2f at 3000 mm/min\n",
               ccw, want, h1, h3);
        CHECK(isfinite(want) && fabs(ccw - want) <= 0.2 * want,
              "the bench's largest CCW spike at 90/180/270 degrees %.2f um, the independent "
              "simulator's %.2f um (%s)",
              ccw, want, why);
    }

    snprintf(cmd, sizeof cmd, "rm -rf %s", base);
    if (system(cmd) != 0)
        fprintf(stderr, "could not remove %s\n", base);
    return check_done();
}
