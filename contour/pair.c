/* Both directions: hysteresis, and the 45-degree ellipse split into the part that keeps
 * its orientation (squareness) and the part that flips (servo mismatch). */
#include "contour/circle.h"

#include <errno.h>
#include <math.h>
#include <string.h>

#define BIN_DEG (360.0 / CIRC_GRID_N)

const char *circ_e45_name(enum circ_e45 k)
{
    switch (k) {
    case CIRC_E45_NONE:
        return "none";
    case CIRC_E45_SAME:
        return "same";
    case CIRC_E45_FLIP:
        return "flip";
    case CIRC_E45_BOTH:
        return "both";
    }
    return "?";
}

/* Why the two cannot be paired, or NULL. */
static const char *unpairable(const struct circ_eval *cw, const struct circ_eval *ccw)
{
    if (!cw->finished || !ccw->finished)
        return "both directions must be evaluated with circ_finish first";
    if (cw->spec.dir != CIRC_CW || ccw->spec.dir != CIRC_CCW)
        return "the first must run clockwise and the second counter-clockwise";
    /* The two runs must be of one nominal circle, to 0.1 um. */
    if (fabs(cw->spec.cx_m - ccw->spec.cx_m) > 1e-7 ||
        fabs(cw->spec.cy_m - ccw->spec.cy_m) > 1e-7 ||
        fabs(cw->spec.r_m - ccw->spec.r_m) > 1e-7)
        return "the two runs are of different nominal circles (centre or radius)";
    if (fabs(cw->spec.feed_mm_min - ccw->spec.feed_mm_min) >
        1e-9 * fmax(cw->spec.feed_mm_min, ccw->spec.feed_mm_min))
        return "the two runs have different feeds";
    return NULL;
}

double circ_hysteresis_um(const struct circ_eval *cw, const struct circ_eval *ccw)
{
    if (unpairable(cw, ccw))
        return NAN;
    double h = 0;
    for (int k = 0; k < CIRC_GRID_N; k++)
        h = fmax(h, fabs(cw->prof_nom[k] - ccw->prof_nom[k]));
    return h;
}

/* The mean of two directions' signatures of one kind (a sizeless value stays NaN). */
static struct circ_sig mean_sig(double v, double size, double thresh)
{
    return (struct circ_sig){
        .present = size >= thresh, .value = v, .size_um = size, .thresh_um = thresh};
}

int circ_pair(const struct circ_eval *cw, const struct circ_eval *ccw,
              struct circ_pair_result *p, struct hb_err *e)
{
    const char *why = unpairable(cw, ccw);
    if (why)
        return hb_err_set(e, -EINVAL, "circle pair: %s", why);
    memset(p, 0, sizeof *p);
    const struct circ_result *a = &cw->res, *b = &ccw->res;
    const double R_um = ccw->spec.r_m * 1e6;
    const double floor = fmax(cw->spec.floor_um, ccw->spec.floor_um);
    int kh = 0;
    for (int k = 0; k < CIRC_GRID_N; k++)
        if (fabs(cw->prof_nom[k] - ccw->prof_nom[k]) >
            fabs(cw->prof_nom[kh] - ccw->prof_nom[kh]))
            kh = k;
    p->h_um = fabs(cw->prof_nom[kh] - ccw->prof_nom[kh]);
    p->h_deg = kh * BIN_DEG;

    /* Standard error of a half sum or half difference of the two directions. */
    double se = hypot(a->h2_sigma_um, b->h2_sigma_um) / 2;
    double thr = fmax(floor, CIRC_SIGMA_K * 2 * se);
    double s_same = (b->h2_sin_um + a->h2_sin_um) / 2;
    double s_flip = (b->h2_sin_um - a->h2_sin_um) / 2;
    double c_same = (b->h2_cos_um + a->h2_cos_um) / 2;
    p->e45_same_pv_um = 2 * fabs(s_same);
    p->e45_flip_pv_um = 2 * fabs(s_flip);
    struct circ_diag *d = &p->diag;
    d->scale = mean_sig(2 * c_same / R_um * 1e6, 2 * fabs(c_same), thr);
    d->squareness = mean_sig(2 * s_same / R_um * 1e6, p->e45_same_pv_um, thr);
    /* s_flip = R w dtau / 2 = v dtau / 2; v in um/ms is feed_mm_min / 60. */
    double v_um_ms = ccw->spec.feed_mm_min / 60;
    d->servo = mean_sig(v_um_ms > 0 ? 2 * s_flip / v_um_ms : NAN, p->e45_flip_pv_um, thr);
    d->ambiguous_45 = false;
    p->e45 = d->squareness.present ? (d->servo.present ? CIRC_E45_BOTH : CIRC_E45_SAME)
                                   : (d->servo.present ? CIRC_E45_FLIP : CIRC_E45_NONE);

    const struct circ_sig *bx[2] = {&a->diag.backlash_x, &b->diag.backlash_x};
    const struct circ_sig *by[2] = {&a->diag.backlash_y, &b->diag.backlash_y};
    /* thresh_um of one direction is max(floor, K se); the mean's se is sqrt(2) smaller. */
    double bvx = (bx[0]->value + bx[1]->value) / 2, bvy = (by[0]->value + by[1]->value) / 2;
    double tx = fmax(floor, hypot(bx[0]->thresh_um, bx[1]->thresh_um) / 2);
    double ty = fmax(floor, hypot(by[0]->thresh_um, by[1]->thresh_um) / 2);
    d->backlash_x = mean_sig(bvx, fabs(bvx), tx);
    d->backlash_y = mean_sig(bvy, fabs(bvy), ty);
    const struct circ_result *sp = a->diag.spikes.value >= b->diag.spikes.value ? a : b;
    d->spikes = sp->diag.spikes;
    d->spike_width_deg = sp->diag.spike_width_deg;
    return 0;
}
