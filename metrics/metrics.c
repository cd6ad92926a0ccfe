#include "metrics/metrics.h"

#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <string.h>

/* A number, or null for NaN (jansson has no NaN: json_real(NAN) is NULL). */
static json_t *num(double v)
{
    return isfinite(v) ? json_real(v) : json_null();
}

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
    m->per_move = s->motion.profile == SCEN_PROFILE_GCODE;
    m->full_loop = s->ctrl.loop == SCEN_LOOP_FULL;
    m->servo_ticks = s->ctrl.servo_frames;
    m->settle_ticks = (int64_t)llround(s->motion.settle_s * s->bench.frame_hz);
    if (m->per_move) {
        m->win_lo = 0;
        m->win_hi = INT64_MAX;
    }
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
    /* Moves of the commanded position: it changes once a servo cycle while it moves,
     * so a cycle without a change ends a move, and so does a reversal. Only while the
     * drive is on: a controller's command follows the feedback when it is off
     * (LinuxCNC's jumps from 0 to the encoder's position at start-up). */
    if (m->have_ref && c->x_ref_m != m->last_ref && c->enabled && !c->killed) {
        int dir = c->x_ref_m > m->last_ref ? 1 : -1;
        if (m->moving && dir != m->last_dir)
            m->moving = false; /* a reversal: the next move begins here */
        m->last_dir = dir;
        if (!m->moving) {
            m->moving = true;
            if (m->nmoves < METRICS_MAX_MOVES)
                m->moves[m->nmoves++] = (struct metrics_move){.start = k, .stop = k};
            m->moves_total++;
        }
        m->last_change = k;
    } else if (m->moving && k - m->last_change >= m->servo_ticks) {
        m->moving = false;
    }
    m->last_ref = c->x_ref_m;
    m->have_ref = true;
    if (m->moving)
        m->last_stop = k;
    struct metrics_move *mv = NULL;
    if (m->moves_total && m->moves_total == m->nmoves) {
        mv = &m->moves[m->nmoves - 1];
        if (m->moving)
            mv->stop = k;
        else if (k > mv->stop + m->settle_ticks)
            mv = NULL; /* settled: until the next move */
    }
    bool in = k >= m->win_lo && k < m->win_hi && !c->killed && c->enabled &&
              (!m->per_move || (m->moves_total && (m->moving || k <= m->last_stop + m->settle_ticks)));
    double bfe = c->x_ref_m - (m->full_loop ? st->x_table_m : st->x_motor_m);
    if (in) {
        double fe = fabs(c->fe_m);
        if (fe > m->fe_peak)
            m->fe_peak = fe;
        m->fe_sq += c->fe_m * c->fe_m;
        m->fe_n++;
        if (fabs(bfe) > m->bfe_peak)
            m->bfe_peak = fabs(bfe);
        m->bfe_sq += bfe * bfe;
        double te = fabs(c->x_ref_m - st->x_table_m);
        if (te > m->table_err_peak)
            m->table_err_peak = te;
    }
    if (mv && !c->killed && c->enabled) {
        if (fabs(c->fe_m) > mv->fe_peak)
            mv->fe_peak = fabs(c->fe_m);
        mv->fe_sq += c->fe_m * c->fe_m;
        if (fabs(bfe) > mv->bfe_peak)
            mv->bfe_peak = fabs(bfe);
        mv->bfe_sq += bfe * bfe;
        mv->n++;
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

double metrics_bench_fe_peak_um(const struct metrics *m)
{
    return m->fe_n ? m->bfe_peak * 1e6 : NAN;
}

double metrics_bench_fe_rms_um(const struct metrics *m)
{
    return m->fe_n ? sqrt(m->bfe_sq / m->fe_n) * 1e6 : NAN;
}

/* The moves as summary.json has them: times from the first move's start, so two
 * runs whose programs started at different bench times compare directly. */
static json_t *moves_json(const struct metrics *m)
{
    json_t *a = json_array();
    if (!a)
        return NULL;
    int64_t t0 = m->nmoves ? m->moves[0].start : 0;
    for (int i = 0; i < m->nmoves; i++) {
        const struct metrics_move *v = &m->moves[i];
        double n = v->n ? (double)v->n : NAN;
        json_t *o = json_pack("{s:o, s:o, s:o, s:o, s:o, s:o}", "start_s",
                              json_real((v->start - t0) * m->frame_s), "duration_s",
                              json_real((v->stop + 1 - v->start) * m->frame_s), "fe_peak_um",
                              num(v->n ? v->fe_peak * 1e6 : NAN), "fe_rms_um",
                              num(sqrt(v->fe_sq / n) * 1e6), "bench_fe_peak_um",
                              num(v->n ? v->bfe_peak * 1e6 : NAN), "bench_fe_rms_um",
                              num(sqrt(v->bfe_sq / n) * 1e6));
        if (!o || json_array_append_new(a, o) < 0) {
            json_decref(a);
            return NULL;
        }
    }
    return a;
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

json_t *metrics_json(const struct metrics *m)
{
    json_t *o = json_object();
    if (!o)
        return NULL;
    int bad = 0;
    bad |= json_object_set_new(o, "fe_peak_um", num(metrics_fe_peak_um(m)));
    bad |= json_object_set_new(o, "fe_rms_um", num(metrics_fe_rms_um(m)));
    bad |= json_object_set_new(o, "bench_fe_peak_um", num(metrics_bench_fe_peak_um(m)));
    bad |= json_object_set_new(o, "bench_fe_rms_um", num(metrics_bench_fe_rms_um(m)));
    bad |= json_object_set_new(o, "table_err_peak_um",
                               num(m->fe_n ? m->table_err_peak * 1e6 : NAN));
    bad |= json_object_set_new(o, "step.rise_ms", num(metrics_rise_ms(m)));
    bad |= json_object_set_new(o, "step.overshoot_pct", num(metrics_overshoot_pct(m)));
    bad |= json_object_set_new(o, "step.settle_ms", num(metrics_settle_ms(m)));
    bad |= json_object_set_new(o, "killed", json_boolean(m->killed));
    bad |=
        json_object_set_new(o, "kill_time_s", num(m->killed ? m->kill_tick * m->frame_s : NAN));
    bad |= json_object_set_new(o, "fe_at_kill_um", num(m->killed ? m->fe_at_kill * 1e6 : NAN));
    bad |= json_object_set_new(o, "fault_time_s",
                               num(m->fault_tick >= 0 ? m->fault_tick * m->frame_s : NAN));
    bad |= json_object_set_new(o, "detect_time_s",
                               num(m->killed && m->fault_tick >= 0
                                       ? (m->kill_tick - m->fault_tick) * m->frame_s
                                       : NAN));
    bad |= json_object_set_new(o, "travel_after_fault_mm",
                               num(m->fault_tick >= 0 ? m->travel_after_fault * 1e3 : NAN));
    bad |= json_object_set_new(o, "overruns", json_integer((json_int_t)m->overruns));
    bad |= json_object_set_new(o, "lost_samples", json_integer((json_int_t)m->lost_samples));
    bad |= json_object_set_new(o, "restarts", json_integer((json_int_t)m->restarts));
    bad |= json_object_set_new(o, "ticks", json_integer((json_int_t)m->ticks));
    bad |= json_object_set_new(o, "motion_start_s",
                               num(m->nmoves ? m->moves[0].start * m->frame_s : NAN));
    bad |= json_object_set_new(o, "moves", moves_json(m));
    if (m->moves_total > m->nmoves)
        bad |= json_object_set_new(o, "moves_not_listed",
                                   json_integer((json_int_t)(m->moves_total - m->nmoves)));
    if (bad) {
        json_decref(o);
        return NULL;
    }
    return o;
}

int metrics_dump_json(const json_t *o, FILE *f)
{
    if (json_dumpf(o, f, JSON_INDENT(2) | JSON_PRESERVE_ORDER | JSON_REAL_PRECISION(9)) < 0 ||
        fputc('\n', f) == EOF)
        return -EIO;
    return ferror(f) ? -EIO : 0;
}
