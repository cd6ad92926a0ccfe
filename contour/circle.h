/* circle: the ISO 230-4 circular test of an X-Y table, evaluated on the plant's true
 * table positions as a ballbar would see them (docs/contour.md has the derivations).
 *
 * Two axes interpolate a circle of nominal centre and radius; the caller feeds the
 * true table positions of the evaluated part (the lead-in and lead-out arcs already
 * left out) in path order, one direction per struct circ_eval. circ_finish evaluates
 * that direction; circ_pair combines a clockwise and a counter-clockwise run into the
 * figures that need both (hysteresis H, squareness against servo mismatch).
 *
 * Lifecycle: circ_init, circ_add for each sample, circ_finish (once), then any number
 * of reads (circ_profile_um, circ_hysteresis_um, circ_pair), then circ_free. One
 * struct circ_eval belongs to one thread; the library keeps no global state, prints
 * nothing and allocates only in circ_init, in circ_add's growing arrays (doubling, not
 * per sample) and for circ_finish's scratch.
 *
 *     struct circ_spec s = {.cx_m = 0, .cy_m = 0, .r_m = 0.025, .dir = CIRC_CCW,
 *                           .feed_mm_min = 1000};
 *     struct circ_eval c;
 *     struct circ_result r;
 *     if (circ_init(&c, &s, &e) < 0) die(e.msg);
 *     for (i = 0; i < n; i++) if (circ_add(&c, x[i], y[i], &e) < 0) die(e.msg);
 *     if (circ_finish(&c, &r, &e) < 0) die(e.msg);
 *     printf("G = %.2f um\n", r.g_mz_um);
 *     circ_free(&c);
 *
 * Units: inputs in metres (as the plant writes them), results as a machine-tool
 * builder reads them: um of radius, degrees of angle (0 along +X, counter-clockwise),
 * ppm, um/m, ms.
 *
 * What the evaluation assumes (first order in deviation/R; docs/contour.md, section 2):
 *   - every sample lies within 10 % of R of the nominal circle, and deviations are
 *     small against R, so r(theta) = R + (radial component of the position error);
 *   - samples come at a steady rate along a path of constant feed, so that the plain
 *     least-squares circle weighs the angles evenly (a ballbar's record);
 *   - r(theta) is binned on a common grid of CIRC_GRID_N angles about a centre: the
 *     nominal one for F and H, the LSQ one for the harmonics, spikes and steps.
 */
#ifndef HIL_CONTOUR_CIRCLE_H
#define HIL_CONTOUR_CIRCLE_H

#include <stdbool.h>
#include <stddef.h>

#include <jansson.h>

#include "common/err.h"

/* The direction of travel: the sign of d(theta)/dt. */
enum circ_dir { CIRC_CCW = 1, CIRC_CW = -1 };

/* The common angle grid: bin k holds the mean of the samples within half a bin of
 * k * 360 / CIRC_GRID_N degrees, so the quadrant crossings sit on bin centres. Empty
 * bins are filled by linear interpolation between their filled neighbours. */
#define CIRC_GRID_N 3600

/* Refused below these: a record that cannot show a 1-degree feature is no circular
 * test. Angles between consecutive samples (about the nominal centre) must not exceed
 * CIRC_MAX_STEP_DEG. */
#define CIRC_MIN_SAMPLES 360
#define CIRC_MAX_STEP_DEG 1.0

/* The window about each quadrant crossing, in path-order degrees (phi = dir * (theta -
 * crossing)): the axis's reversal transient (backlash take-up, friction spike) lies in
 * [-CIRC_WIN_BEFORE_DEG, CIRC_WIN_AFTER_DEG]; the baseline fit leaves it out, the spike
 * is searched in it, and a step compares the CIRC_STEP_AVG_DEG either side of it. */
#define CIRC_WIN_BEFORE_DEG 3.0
#define CIRC_WIN_AFTER_DEG 30.0
#define CIRC_STEP_AVG_DEG 10.0

/* When a signature counts as present: its radial size is at least
 * max(floor_um, CIRC_SIGMA_K * sigma). The size is the p-v of its part of the second
 * harmonic (scale: cos 2theta, squareness and servo: sin 2theta), |b| for backlash, the
 * height for a spike. sigma is that size's standard error: from the scatter of r(theta)
 * about the baseline fit (robust, per bin) through (A'A)^-1 of the fit, times
 * sqrt(bins / samples) where samples are sparser than bins (interpolated bins are not
 * independent); for a spike, the per-bin scatter itself. The floor is the resolution a
 * builder acts on; a clean circle (0.1 um noise, 0.1 um quantisation) stays well under
 * it (docs/contour.md, section 4). */
#define CIRC_FLOOR_UM 0.5
#define CIRC_SIGMA_K 6.0

/* Refused: a sample further than this share of R from the nominal circle (a wrong
 * centre, or millimetres given for metres). */
#define CIRC_MAX_DEV_REL 0.1

struct circ_spec {
    double cx_m, cy_m; /* nominal centre */
    double r_m;        /* nominal radius, > 0 */
    enum circ_dir dir;
    double feed_mm_min; /* programmed feed, for servo mismatch in ms; 0 when unknown */
    double floor_um;    /* presence floor; 0 takes CIRC_FLOOR_UM */
};

/* A signature of the diagnosis. value is in the signature's unit (named at each
 * member of struct circ_diag), NaN when it cannot be evaluated; size_um is its radial
 * size, thresh_um the size from which it is present. */
struct circ_sig {
    bool present;
    double value;
    double size_um;
    double thresh_um;
};

/* The named signatures. Closed forms, first order (docs/contour.md, section 2):
 *   scale:      x_true = (1 + e_x) x    -> r = R + R e_x cos^2(theta): ellipse at 0 deg,
 *               p-v R e_x; value (e_x - e_y) in ppm, + when X reads long (0 deg).
 *   squareness: x_true = x + alpha y    -> r = R + (R alpha / 2) sin 2theta: ellipse at
 *               45 deg in both directions, p-v R alpha; value alpha in um/m.
 *   servo:      each axis lags its command by tau -> r = R + dir (R w dtau / 2) sin 2theta,
 *               w = feed / R: ellipse at 45/135 deg that flips with the direction, p-v
 *               feed * |dtau|; value dtau = tau_x - tau_y in ms (+: X lags more). Needs
 *               both directions: NaN in a one-direction result.
 *   backlash_x, backlash_y: the table trails the motor by b/2 -> r = R + b s_X(theta),
 *               s_X = dir sgn(sin theta) cos(theta) / 2: a jump of b in path order at
 *               that axis's reversals (0 and 180 deg for X, 90 and 270 for Y), H about b;
 *               value b in um.
 *   spikes:     an axis that sticks at its reversal leaves an outward spike after the
 *               crossing; value the largest spike's height in um (width in
 *               spike_width_deg). */
struct circ_diag {
    struct circ_sig scale;
    struct circ_sig squareness;
    struct circ_sig servo;
    struct circ_sig backlash_x, backlash_y;
    struct circ_sig spikes;
    double spike_width_deg; /* at half height, of the largest spike */
    /* One direction only: a 45-degree ellipse is squareness or servo mismatch, which
     * only circ_pair tells apart; squareness then holds the whole of it. */
    bool ambiguous_45;
};

/* One quadrant crossing, where an axis reverses. */
struct circ_crossing {
    double angle_deg;       /* 0, 90, 180, 270 */
    double spike_um;        /* largest excess of r over its baseline in the window, outward + */
    double spike_width_deg; /* at half height (NaN when no spike is present) */
    double spike_at_deg;    /* where it peaks, path-order degrees after the crossing */
    bool spike_present;
    double step_um; /* jump of r in path order, harmonics removed */
};

struct circ_result {
    size_t n;        /* samples */
    double span_deg; /* path angle covered (about the nominal centre) */
    /* |distance to the nominal circle| */
    double contour_peak_um, contour_rms_um;
    /* F: radial deviation about the nominal centre and radius */
    double f_max_um, f_min_um, f_um;
    /* G: minimum zone (the narrowest concentric annulus holding every sample) */
    double g_mz_um;
    double mz_dx_um, mz_dy_um; /* its centre, from the nominal centre */
    /* the least-squares (geometric) circle, and G about its centre */
    double g_lsq_um;
    double lsq_dx_um, lsq_dy_um; /* LSQ centre from the nominal centre */
    double lsq_dr_um;            /* LSQ radius minus nominal */
    /* the second harmonic of r(theta) about the LSQ centre: r = ... + c2 cos 2theta +
     * s2 sin 2theta; the ellipse's p-v is 2 sqrt(c2^2 + s2^2), its major axis at
     * atan2(s2, c2) / 2 in [0, 180) */
    double h2_cos_um, h2_sin_um, h2_sigma_um; /* and the standard error of each */
    double ellipse_pv_um, ellipse_deg;
    double noise_um; /* robust sigma of r(theta) about the fitted baseline, per bin */
    struct circ_crossing cross[4];
    struct circ_diag diag;
};

/* The e45 class of circ_pair: the 45-degree ellipse keeps its orientation in both
 * directions (squareness), flips (servo mismatch), both, or there is none. */
enum circ_e45 { CIRC_E45_NONE, CIRC_E45_SAME, CIRC_E45_FLIP, CIRC_E45_BOTH };

struct circ_pair_result {
    double h_um;  /* H: max |r_cw(theta) - r_ccw(theta)| on the grid, nominal centre */
    double h_deg; /* where */
    enum circ_e45 e45;
    /* the 45-degree part split: (s2_ccw + s2_cw)/2 keeps its sign (squareness),
     * (s2_ccw - s2_cw)/2 flips (servo); p-v of each */
    double e45_same_pv_um, e45_flip_pv_um;
    /* both directions' figures combined: scale, squareness, backlash and spikes the
     * mean (spikes the larger), servo from the flipping part */
    struct circ_diag diag;
};

/* Private to the library; read through the functions below. */
struct circ_eval {
    struct circ_spec spec;
    double *x, *y; /* samples relative to the nominal centre, m */
    size_t n, cap;
    bool finished;
    double *prof_nom, *prof_lsq; /* CIRC_GRID_N each, um */
    struct circ_result res;
};

/* Checks the spec and allocates the grids. Returns 0, -EINVAL (r_m not > 0 or not
 * finite, a non-finite centre or feed, dir not CIRC_CW or CIRC_CCW: the message names
 * the field and its value) or -ENOMEM. On failure nothing needs freeing. */
int circ_init(struct circ_eval *c, const struct circ_spec *s, struct hb_err *e);

/* Appends one true table position. Returns 0, -EINVAL (a non-finite coordinate: the
 * message names the sample's index; after circ_finish), -ENOMEM. A refused sample is
 * not added. */
int circ_add(struct circ_eval *c, double x_m, double y_m, struct hb_err *e);

/* Evaluates the direction and copies the result into *r (also kept in c). Returns 0,
 * -EINVAL (fewer than CIRC_MIN_SAMPLES samples, a sample off the nominal circle by more
 * than CIRC_MAX_DEV_REL R, a step between samples over CIRC_MAX_STEP_DEG, a path that
 * runs against dir or covers less than 360 degrees, a second call: the message names
 * which, with the values) or -EDOM (the fits did not converge; not seen on a path that
 * passed the checks), -ENOMEM. */
int circ_finish(struct circ_eval *c, struct circ_result *r, struct hb_err *e);

/* r(theta) - R on the grid, um, at theta = k * 360 / CIRC_GRID_N degrees: about the
 * nominal centre (lsq false: what F and H see) or about the LSQ centre minus the LSQ
 * radius (lsq true). NULL before circ_finish. */
const double *circ_profile_um(const struct circ_eval *c, bool lsq);

/* H: max over the grid of |r_cw(theta) - r_ccw(theta)| about the nominal centre, um;
 * NaN unless both are finished, on the same nominal circle, in opposite directions. */
double circ_hysteresis_um(const struct circ_eval *cw, const struct circ_eval *ccw);

/* Both directions' evaluation (both finished with circ_finish). Returns 0 or -EINVAL
 * (not finished, the same direction twice, nominal circles that differ by more than
 * 0.1 um, feeds that differ: the message says which). */
int circ_pair(const struct circ_eval *cw, const struct circ_eval *ccw,
              struct circ_pair_result *p, struct hb_err *e);

/* Releases the samples and grids; c may be reused with circ_init. Safe on a zeroed or
 * freed struct. */
void circ_free(struct circ_eval *c);

/* The minimum-zone centre and width of n points (m): the centre (a, b) that minimises
 * max_i |p_i - (a, b)| - min_i |p_i - (a, b)|, started from (*a, *b) (a centre within
 * a few percent of the radius; the LSQ centre is a good one). Linearised about the
 * current centre it is the discrete Chebyshev fit of the distances by 1, cos, sin (a
 * Haar system on the circle), solved exactly by Stiefel's exchange; relinearised until
 * the centre stops moving. *g_m is the exact width about the final centre. Returns 0,
 * -EINVAL (n < 4) or -EDOM (a quadrant about the start without a point within 45
 * degrees of its axis: not a circle's worth of points; or no convergence). */
int circ_minzone(const double *x, const double *y, size_t n, double *a, double *b, double *g_m);

/* The class's name: "none", "same", "flip", "both". */
const char *circ_e45_name(enum circ_e45 k);

/* JSON (contour/json.c; docs/contour.md, section 5, lists the keys): adds the result's
 * keys to the object o, as summary.json writes its own (units in the key: _um, _deg,
 * ...; NaN and infinities as null), the crossings as an array "crossings" and the
 * diagnosis as an object "diagnosis" of {present, value, size_um, thresh_um} per
 * signature. Returns 0, or -ENOMEM (o may then hold some of the keys). */
int circ_result_json(json_t *o, const struct circ_result *r);
int circ_pair_json(json_t *o, const struct circ_pair_result *p);

#endif
