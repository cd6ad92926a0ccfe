#include "metrics/xy.h"

#include <errno.h>
#include <math.h>
#include <string.h>

#include "motion/traj.h"
#include "plot/plot.h"
#include "motion/path.h"

/* The message of tick k in a tick-ordered array of n (lockstep: index k), or NULL. */
static const void *at_tick(const void *arr, size_t n, size_t size, int64_t k)
{
    if (!arr || n == 0)
        return NULL;
    size_t lo = 0, hi = n;
    if ((size_t)k < n && hil_msg_tick((const char *)arr + (size_t)k * size) == k)
        return (const char *)arr + (size_t)k * size;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        int64_t t = hil_msg_tick((const char *)arr + mid * size);
        if (t < k)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo < n && hil_msg_tick((const char *)arr + lo * size) == k
               ? (const char *)arr + lo * size
               : NULL;
}

int xy_init(struct xy *x, const struct scenario *s, struct hb_err *e)
{
    memset(x, 0, sizeof *x);
    x->cur = -1;
    if (s->naxes < 2 || !scenario_profile_is_path(s->motion.profile))
        return 0;
    int rc = traj_path_init(&x->path, s, e);
    if (rc < 0)
        return rc;
    x->have = true;
    x->circle = s->motion.profile == SCEN_PROFILE_CIRCLE;
    x->frame_s = 1.0 / s->bench.frame_hz;
    x->start_s = s->motion.start_s;
    x->end_s = path_end_s(&x->path);
    /* LinuxCNC plans the path its own way (motion/gcode.h): its timing is not ctrld's,
     * so its circle is found where its own reference runs on it. */
    x->by_ref = s->ctrl.kind == SCEN_CTRL_LINUXCNC;
    if (x->by_ref)
        x->end_s = INFINITY;
    x->radius_m = s->motion.radius_mm * 1e-3;
    x->revolutions = s->motion.revolutions;
    /* The path's origin: each axis's reference just before the motion starts. */
    x->k0 = scenario_tick_of(s, s->motion.start_s) - 1;
    if (x->k0 < 1)
        x->k0 = 1;
    x->ex = s->axes[0].scale_error_ppm * 1e-6;
    x->ey = s->axes[1].scale_error_ppm * 1e-6;
    x->sq = s->machine.squareness_urad * 1e-6;
    if (x->circle)
        for (int d = 0; d < 2; d++) {
            struct circ_spec cs = {.cx_m = 0,
                                   .cy_m = 0,
                                   .r_m = s->motion.radius_mm * 1e-3,
                                   .dir = d == 0 ? CIRC_CW : CIRC_CCW,
                                   .feed_mm_min = s->motion.feed_mm_min};
            if ((rc = circ_init(&x->ev[d], &cs, e)) < 0) {
                xy_free(x);
                return rc;
            }
        }
    return 0;
}

/* The direction of a reference that runs on the circle (0 cw, 1 ccw), -1 off it: on it
 * within XY_ON_CIRCLE_M of R about the centre (the lead arcs touch it only where they
 * meet it), turning about the centre since the last frame. */
#define XY_ON_CIRCLE_M 1e-6
static int ref_dir(struct xy *x, double qx, double qy)
{
    double cross = x->ref_last[0] * qy - x->ref_last[1] * qx;
    bool had = x->have_ref_last;
    x->ref_last[0] = qx, x->ref_last[1] = qy, x->have_ref_last = true;
    if (!had || fabs(hypot(qx, qy) - x->radius_m) > XY_ON_CIRCLE_M || cross == 0)
        return -1;
    return cross < 0 ? 0 : 1;
}

void xy_frame(struct xy *x, int64_t k, const hil_state_t *const st[2],
              const hil_ctrl_t *const ct[2])
{
    if (!x->have || x->failed)
        return;
    if (k == x->k0 && ct[0] && ct[1]) {
        x->start[0] = ct[0]->x_ref_m, x->start[1] = ct[1]->x_ref_m;
        x->have_start = true;
    }
    if (!x->have_start || !st[0] || !st[1])
        return;
    double rx = st[0]->x_table_m - x->start[0], ry = st[1]->x_table_m - x->start[1];
    double p[2] = {(1 + x->ex) * rx + x->sq * (1 + x->ey) * ry, (1 + x->ey) * ry};
    double t = k * x->frame_s;
    if (!x->circle) {
        if (t < x->start_s || t > x->end_s)
            return;
        double d = path_distance(&x->path, p, NULL, NULL);
        x->peak = fmax(x->peak, d);
        x->sum2 += d * d;
        x->n++;
        return;
    }
    int d = -1;
    if (x->by_ref) {
        if (t >= x->start_s && ct[0] && ct[1])
            d = ref_dir(x, ct[0]->x_ref_m - x->start[0], ct[1]->x_ref_m - x->start[1]);
    } else {
        struct path_where w;
        path_where(&x->path, t, &w);
        d = w.seg == PATH_SEG_CIRCLE ? (w.dir == PATH_CW ? 0 : 1) : -1;
    }
    if (d >= 0 && !x->col[d].on && !x->col[d].done)
        x->col[d].on = true, x->cur = d;
    int c = x->cur;
    if (c < 0 || !x->col[c].on)
        return;
    /* Until the table has gone round: it lags the reference into the lead-out. */
    double deg = atan2(p[1], p[0]) * 180 / M_PI;
    if (x->ev[c].n > 0) {
        double step = deg - x->col[c].last_deg;
        step -= 360 * round(step / 360);
        x->col[c].turned_deg += fabs(step);
    }
    x->col[c].last_deg = deg;
    if (d != c && x->col[c].turned_deg >= 360.0 * x->revolutions) {
        x->col[c].on = false, x->col[c].done = true, x->cur = -1;
        return;
    }
    if (circ_add(&x->ev[c], p[0], p[1], &x->err) < 0)
        x->failed = true;
}

int xy_finish(struct xy *x, struct hb_err *e)
{
    if (!x->have)
        return 0;
    if (x->failed) {
        hb_err_set(e, -EINVAL, "%s", x->err.msg);
        xy_free(x);
        return -EINVAL;
    }
    if (!x->circle) {
        x->contour_peak_um = x->peak * 1e6;
        x->contour_rms_um = x->n ? sqrt(x->sum2 / (double)x->n) * 1e6 : NAN;
        return 0;
    }
    double peak = 0, c2 = 0;
    size_t cn = 0;
    for (int d = 0; d < 2; d++) {
        if (!x->col[d].done && !x->col[d].on)
            continue;
        int rc = circ_finish(&x->ev[d], &x->res[d], e);
        if (rc < 0) {
            hb_err_prefix(e, rc, "the %s circle", d ? "counter-clockwise" : "clockwise");
            xy_free(x);
            return rc;
        }
        x->have_dir[d] = true;
        x->ndirs++;
        peak = fmax(peak, x->res[d].contour_peak_um);
        c2 += x->res[d].contour_rms_um * x->res[d].contour_rms_um * (double)x->res[d].n;
        cn += x->res[d].n;
    }
    if (x->ndirs == 0) {
        xy_free(x);
        return hb_err_set(e, -EINVAL, "the run ends before the circle");
    }
    x->contour_peak_um = peak;
    x->contour_rms_um = sqrt(c2 / (double)cn);
    if (x->ndirs == 2) {
        int rc = circ_pair(&x->ev[0], &x->ev[1], &x->pair, e);
        if (rc < 0) {
            xy_free(x);
            return rc;
        }
        x->have_pair = true;
    }
    return 0;
}

int xy_eval(struct xy *x, const struct scenario *s, const struct runlog *l, struct hb_err *e)
{
    int rc = xy_init(x, s, e);
    if (rc < 0 || !x->have)
        return rc;
    int ay = runlog_axis(l, s->axes[1].name);
    size_t ns[2], nc[2];
    const hil_state_t *st[2] = {runlog_axis_data(l, 0, HIL_MSG_STATE, &ns[0]),
                                ay > 0 ? runlog_axis_data(l, ay, HIL_MSG_STATE, &ns[1]) : NULL};
    const hil_ctrl_t *ct[2] = {runlog_axis_data(l, 0, HIL_MSG_CTRL, &nc[0]),
                               ay > 0 ? runlog_axis_data(l, ay, HIL_MSG_CTRL, &nc[1]) : NULL};
    if (ay <= 0 || !st[1] || !ct[1]) {
        xy_free(x);
        return hb_err_set(e, -EINVAL, "%s: no data of axis %s (channels %s.state, %s.ctrl)",
                           l->path, s->axes[1].name, s->axes[1].name, s->axes[1].name);
    }
    for (size_t i = 0; i < ns[0]; i++) {
        int64_t k = st[0][i].tick;
        const hil_state_t *fs[2] = {&st[0][i], at_tick(st[1], ns[1], sizeof *st[1], k)};
        const hil_ctrl_t *fc[2] = {at_tick(ct[0], nc[0], sizeof *ct[0], k),
                                   at_tick(ct[1], nc[1], sizeof *ct[1], k)};
        xy_frame(x, k, fs, fc);
    }
    rc = xy_finish(x, e);
    if (rc < 0)
        hb_err_prefix(e, rc, "%s", l->path);
    return rc;
}

static json_t *num(double v)
{
    return isfinite(v) ? json_real(v) : json_null();
}

/* The diagnosis's signatures under the names summary.json gives them. */
static const struct {
    const char *key, *present;
    size_t off;
} sigs[] = {
    {"iso230.scale_mismatch_ppm", "iso230.scale_mismatch", offsetof(struct circ_diag, scale)},
    {"iso230.squareness_um_per_m", "iso230.squareness", offsetof(struct circ_diag, squareness)},
    {"iso230.servo_mismatch_ms", "iso230.servo_mismatch", offsetof(struct circ_diag, servo)},
    {"iso230.backlash_x_um", "iso230.backlash_x", offsetof(struct circ_diag, backlash_x)},
    {"iso230.backlash_y_um", "iso230.backlash_y", offsetof(struct circ_diag, backlash_y)},
    {"iso230.reversal_spike_um", "iso230.reversal_spike", offsetof(struct circ_diag, spikes)},
};

int xy_json(const struct xy *x, json_t *jo)
{
    if (!x->have)
        return 0;
    int bad = 0;
    bad |= json_object_set_new(jo, "contour.peak_um", num(x->contour_peak_um));
    bad |= json_object_set_new(jo, "contour.rms_um", num(x->contour_rms_um));
    if (!x->circle)
        return bad ? -ENOMEM : 0;
    static const char *const dn[2] = {"cw", "ccw"};
    for (int d = 0; d < 2; d++) {
        if (!x->have_dir[d])
            continue;
        const struct circ_result *r = &x->res[d];
        char k[64];
#define PUT(name, v)                                                                           \
    (snprintf(k, sizeof k, "iso230.%s." name, dn[d]), json_object_set_new(jo, k, num(v)))
        bad |= PUT("G_um", r->g_mz_um);
        bad |= PUT("G_lsq_um", r->g_lsq_um);
        bad |= PUT("F_um", r->f_um);
        bad |= PUT("F_max_um", r->f_max_um);
        bad |= PUT("F_min_um", r->f_min_um);
        bad |= PUT("ellipse_pv_um", r->ellipse_pv_um);
        bad |= PUT("ellipse_deg", r->ellipse_deg);
        bad |= PUT("contour_peak_um", r->contour_peak_um);
        bad |= PUT("contour_rms_um", r->contour_rms_um);
        bad |= PUT("samples", (double)r->n);
        static const char *const q[4] = {"0", "90", "180", "270"};
        for (int c = 0; c < 4; c++) {
            snprintf(k, sizeof k, "iso230.%s.spike_%s_um", dn[d], q[c]);
            bad |= json_object_set_new(jo, k, num(r->cross[c].spike_um));
            snprintf(k, sizeof k, "iso230.%s.step_%s_um", dn[d], q[c]);
            bad |= json_object_set_new(jo, k, num(r->cross[c].step_um));
        }
#undef PUT
    }
    const struct circ_diag *dg = x->have_pair ? &x->pair.diag
                                 : x->have_dir[0]  ? &x->res[0].diag
                                                   : &x->res[1].diag;
    if (x->have_pair) {
        bad |= json_object_set_new(jo, "iso230.H_um", num(x->pair.h_um));
        bad |= json_object_set_new(jo, "iso230.ellipse_45", json_string(circ_e45_name(x->pair.e45)));
    }
    for (size_t i = 0; i < sizeof sigs / sizeof sigs[0]; i++) {
        const struct circ_sig *g = (const struct circ_sig *)((const char *)dg + sigs[i].off);
        bad |= json_object_set_new(jo, sigs[i].key, num(g->value));
        bad |= json_object_set_new(jo, sigs[i].present, json_boolean(g->present));
    }
    bad |= json_object_set_new(jo, "iso230.reversal_spike_width_deg", num(dg->spike_width_deg));
    return bad ? -ENOMEM : 0;
}

void xy_print(const struct xy *x, FILE *f)
{
    if (!x->have)
        return;
    fprintf(f, "  contour error: peak %.2f um, RMS %.2f um (the table's true X-Y position to "
               "the commanded path)\n",
            x->contour_peak_um, x->contour_rms_um);
    if (!x->circle)
        return;
    for (int d = 0; d < 2; d++)
        if (x->have_dir[d])
            fprintf(f, "  ISO 230-4 %-3s: G %.2f um (least squares %.2f um), F %.2f um (%+.2f .. "
                       "%+.2f um)\n",
                    d ? "CCW" : "CW", x->res[d].g_mz_um, x->res[d].g_lsq_um, x->res[d].f_um,
                    x->res[d].f_min_um, x->res[d].f_max_um);
    if (x->have_pair)
        fprintf(f, "  ISO 230-4 H %.2f um (CW against CCW)\n", x->pair.h_um);
    const struct circ_diag *dg = x->have_pair ? &x->pair.diag
                                 : x->have_dir[0]  ? &x->res[0].diag
                                                   : &x->res[1].diag;
    static const char *const what[] = {"scale mismatch %+.1f ppm",
                                       "squareness %+.1f um/m",
                                       "servo mismatch %+.3f ms",
                                       "backlash X %.2f um",
                                       "backlash Y %.2f um",
                                       "reversal spikes %.2f um"};
    char line[400] = "";
    for (size_t i = 0; i < sizeof sigs / sizeof sigs[0]; i++) {
        const struct circ_sig *g = (const struct circ_sig *)((const char *)dg + sigs[i].off);
        if (!g->present)
            continue;
        size_t o = strlen(line);
        snprintf(line + o, sizeof line - o, "%s", o ? "; " : "");
        o = strlen(line);
        snprintf(line + o, sizeof line - o, what[i], g->value);
    }
    fprintf(f, "  diagnosis: %s\n", line[0] ? line : "none of the classic signatures");
}

int xy_plot(const struct xy *x, const char *dir, struct hb_err *e)
{
    if (!x->have || !x->circle)
        return 0;
    return plot_polar(dir, "ballbar", x->have_dir[0] ? &x->ev[0] : NULL,
                      x->have_dir[1] ? &x->ev[1] : NULL, x->have_pair ? &x->pair : NULL, e);
}

void xy_free(struct xy *x)
{
    circ_free(&x->ev[0]);
    circ_free(&x->ev[1]);
}
