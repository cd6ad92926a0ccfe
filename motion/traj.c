#include "motion/traj.h"

#include "motion/path.h"

#include <math.h>

void traj_init(struct traj *t, const struct scen_motion *m, double x0_m)
{
    t->m = *m;
    t->x0 = x0_m;
    t->a = m->velocity_mps / m->accel_time_s;
    t->t_const = (fabs(m->distance_m) - m->velocity_mps * m->accel_time_s) / m->velocity_mps;
    t->t_move = 2 * m->accel_time_s + t->t_const;
}

/* One trapezoidal move of |D| in direction sgn, tau seconds into it. */
static void move(const struct traj *t, double tau, double sgn, double *x, double *v, double *a)
{
    double V = t->m.velocity_mps, Ta = t->m.accel_time_s, A = t->a;
    if (tau <= 0) {
        *x = *v = *a = 0;
    } else if (tau < Ta) {
        *x = 0.5 * A * tau * tau;
        *v = A * tau;
        *a = A;
    } else if (tau < Ta + t->t_const) {
        *x = 0.5 * A * Ta * Ta + V * (tau - Ta);
        *v = V;
        *a = 0;
    } else if (tau < t->t_move) {
        double r = t->t_move - tau;
        *x = fabs(t->m.distance_m) - 0.5 * A * r * r;
        *v = A * r;
        *a = -A;
    } else {
        *x = fabs(t->m.distance_m);
        *v = *a = 0;
    }
    *x *= sgn;
    *v *= sgn;
    *a *= sgn;
}

void traj_eval(const struct traj *t, double t_s, double *x, double *v, double *a)
{
    const struct scen_motion *m = &t->m;
    double tau = t_s - m->start_s;
    *x = t->x0;
    *v = *a = 0;
    if (tau < 0)
        return;
    switch (m->profile) {
    case SCEN_PROFILE_NONE:
    case SCEN_PROFILE_GCODE: /* LinuxCNC's own planner: ctrld never runs it */
    case SCEN_PROFILE_CIRCLE: /* paths of two axes: motion/path.h, ctrld/stage.c */
    case SCEN_PROFILE_LINE:
    case SCEN_PROFILE_SQUARE:
        return;
    case SCEN_PROFILE_STEP:
        *x = t->x0 + m->step_m;
        return;
    case SCEN_PROFILE_SINE: {
        double w = 2 * M_PI / m->period_s, sn = sin(w * tau);
        *x = t->x0 + m->amplitude_m * sn;
        *v = m->amplitude_m * w * cos(w * tau);
        *a = -m->amplitude_m * w * w * sn;
        return;
    }
    case SCEN_PROFILE_RECIPROCAL: {
        /* Forward move, dwell, backward move, dwell: one cycle. */
        double leg = t->t_move + m->dwell_s, cycle = 2 * leg;
        if (tau >= m->cycles * cycle)
            return;
        double in = tau < cycle ? tau : fmod(tau, cycle); /* exactly fmod's, without the call */
        double sgn = m->distance_m > 0 ? 1 : -1;
        double dx, dv, da;
        bool back = in >= leg; /* one call of move, which then is inline */
        move(t, back ? in - leg : in, back ? -sgn : sgn, &dx, &dv, &da);
        *x = back ? t->x0 + m->distance_m + dx : t->x0 + dx;
        *v = dv;
        *a = da;
        return;
    }
    }
}

double traj_end_s(const struct traj *t)
{
    switch (t->m.profile) {
    case SCEN_PROFILE_STEP:
        return t->m.start_s;
    case SCEN_PROFILE_RECIPROCAL:
        return t->m.start_s + t->m.cycles * 2 * (t->t_move + t->m.dwell_s);
    default:
        return INFINITY;
    }
}

int traj_path_init(struct path *p, const struct scenario *s, struct hb_err *e)
{
    const struct scen_motion *m = &s->motion;
    struct path_spec sp;
    path_spec_default(&sp);
    sp.kind = m->profile == SCEN_PROFILE_CIRCLE ? PATH_CIRCLE
              : m->profile == SCEN_PROFILE_LINE ? PATH_LINE
                                                : PATH_SQUARE;
    sp.n_axes = 2;
    sp.start_s = m->start_s;
    sp.feed_mps = m->feed_mm_min / 60e3;
    sp.accel_mps2 = m->accel_mps2;
    sp.delta_m[0] = m->dx_mm * 1e-3;
    sp.delta_m[1] = m->dy_mm * 1e-3;
    sp.radius_m = m->radius_mm * 1e-3;
    sp.revolutions = m->revolutions;
    sp.dir = m->direction == SCEN_DIR_CW ? PATH_CW : m->direction == SCEN_DIR_CCW ? PATH_CCW
                                                                                 : PATH_BOTH;
    sp.dwell_s = m->profile == SCEN_PROFILE_CIRCLE ? m->dwell_s : 0;
    sp.side_m = m->side_mm * 1e-3;
    return path_init(p, &sp, e);
}
