#include "hil/metrics.h"

#include <errno.h>
#include <math.h>
#include <string.h>

void metrics_init(struct metrics *m, const struct scenario *s)
{
    memset(m, 0, sizeof *m);
    m->frame_s = 1.0 / s->bench.frame_hz;
    struct traj t;
    traj_init(&t, &s->motion, s->plant.x0_m);
    double end = traj_end_s(&t);
    m->win_lo = scenario_tick_of(s, s->motion.start_s);
    m->win_hi = isfinite(end) && s->motion.profile == SCEN_PROFILE_RECIPROCAL
                    ? scenario_tick_of(s, end)
                    : INT64_MAX;
    m->profile = s->motion.profile;
    m->step_m = s->motion.step_m;
    m->step_tick = scenario_tick_of(s, s->motion.start_s);
    m->fault_tick = -1;
    m->kill_tick = -1;
    m->t10 = m->t90 = m->last_out = -1;
}

void metrics_frame(struct metrics *m, const hil_state_t *st, const hil_ctrl_t *c)
{
    int64_t k = st->tick;
    m->ticks = k + 1 > m->ticks ? k + 1 : m->ticks;
    if (!m->have_last)
        m->x_at_fault = st->x_table_m; /* a fault from the first tick on */
    m->last_x = st->x_table_m;
    m->have_last = true;
    if (m->fault_tick >= 0 && k >= m->fault_tick) {
        double d = fabs(st->x_table_m - m->x_at_fault);
        if (d > m->travel_after_fault)
            m->travel_after_fault = d;
    }
    if (!c)
        return;
    if (c->killed && !m->killed) {
        m->killed = true;
        m->kill_tick = k;
        m->fe_at_kill = c->fe_m;
    }
    bool in = k >= m->win_lo && k < m->win_hi && !c->killed && c->enabled;
    if (in) {
        double fe = fabs(c->fe_m);
        if (fe > m->fe_peak)
            m->fe_peak = fe;
        m->fe_sq += c->fe_m * c->fe_m;
        m->fe_n++;
        double te = fabs(c->x_ref_m - st->x_table_m);
        if (te > m->table_err_peak)
            m->table_err_peak = te;
    }
    /* The step response as the controller measures it (its position feedback: the
     * motor encoder in a semi-closed loop), as a tuning engineer sees it. */
    if (m->profile == SCEN_PROFILE_STEP && c->enabled && !c->killed) {
        if (k < m->step_tick) {
            m->x0 = c->pos_fb_m; /* where it stood before the step */
            m->have_x0 = true;
            m->target = c->x_ref_m + m->step_m;
        } else if (m->have_x0) {
            double frac = (c->pos_fb_m - m->x0) / (m->target - m->x0);
            if (m->t10 < 0 && frac >= 0.1)
                m->t10 = k;
            if (m->t90 < 0 && frac >= 0.9)
                m->t90 = k;
            if (frac - 1 > m->peak_excess)
                m->peak_excess = frac - 1;
            if (fabs(frac - 1) > 0.02)
                m->last_out = k;
        }
    }
}

void metrics_event(struct metrics *m, const hil_event_t *ev)
{
    /* Events of a tick come before its frame: the fault acts from this frame on, and
     * the table was where the previous frame left it. */
    if (ev->code == HIL_EV_FAULT && ev->on && m->fault_tick < 0) {
        m->fault_tick = ev->tick;
        if (m->have_last)
            m->x_at_fault = m->last_x;
    }
    if (ev->code == HIL_EV_RESTART)
        m->restarts++;
}

double metrics_fe_peak_um(const struct metrics *m)
{
    return m->fe_n ? m->fe_peak * 1e6 : NAN;
}

double metrics_fe_rms_um(const struct metrics *m)
{
    return m->fe_n ? sqrt(m->fe_sq / m->fe_n) * 1e6 : NAN;
}

double metrics_rise_ms(const struct metrics *m)
{
    return m->t10 >= 0 && m->t90 >= 0 ? (m->t90 - m->t10) * m->frame_s * 1e3 : NAN;
}

double metrics_overshoot_pct(const struct metrics *m)
{
    return m->t90 >= 0 ? 100 * m->peak_excess : NAN;
}

double metrics_settle_ms(const struct metrics *m)
{
    if (m->t90 < 0)
        return NAN;
    /* Still outside the band at the end: not settled. */
    if (m->last_out >= m->ticks - 1)
        return NAN;
    return (m->last_out + 1 - m->step_tick) * m->frame_s * 1e3;
}

static void num(FILE *f, const char *key, double v, bool last)
{
    if (isfinite(v))
        fprintf(f, "  \"%s\": %.6g%s\n", key, v, last ? "" : ",");
    else
        fprintf(f, "  \"%s\": null%s\n", key, last ? "" : ",");
}

int metrics_write_json(const struct metrics *m, FILE *f, const char *extra)
{
    fprintf(f, "{\n");
    num(f, "fe_peak_um", metrics_fe_peak_um(m), false);
    num(f, "fe_rms_um", metrics_fe_rms_um(m), false);
    num(f, "table_err_peak_um", m->fe_n ? m->table_err_peak * 1e6 : NAN, false);
    num(f, "step.rise_ms", metrics_rise_ms(m), false);
    num(f, "step.overshoot_pct", metrics_overshoot_pct(m), false);
    num(f, "step.settle_ms", metrics_settle_ms(m), false);
    fprintf(f, "  \"killed\": %s,\n", m->killed ? "true" : "false");
    num(f, "kill_time_s", m->killed ? m->kill_tick * m->frame_s : NAN, false);
    num(f, "fe_at_kill_um", m->killed ? m->fe_at_kill * 1e6 : NAN, false);
    num(f, "fault_time_s", m->fault_tick >= 0 ? m->fault_tick * m->frame_s : NAN, false);
    num(f, "detect_time_s",
        m->killed && m->fault_tick >= 0 ? (m->kill_tick - m->fault_tick) * m->frame_s : NAN,
        false);
    num(f, "travel_after_fault_mm", m->fault_tick >= 0 ? m->travel_after_fault * 1e3 : NAN,
        false);
    fprintf(f, "  \"overruns\": %llu,\n", (unsigned long long)m->overruns);
    fprintf(f, "  \"lost_samples\": %llu,\n", (unsigned long long)m->lost_samples);
    fprintf(f, "  \"restarts\": %llu,\n", (unsigned long long)m->restarts);
    if (extra)
        fputs(extra, f);
    fprintf(f, "  \"ticks\": %lld\n}\n", (long long)m->ticks);
    return ferror(f) ? -EIO : 0;
}
