#include "ctrld/ctrl.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

int ctrl_init(struct ctrl *c, const struct scenario *s, struct hb_err *e)
{
    return ctrl_init_axis(c, s, 0, e);
}

int ctrl_init_axis(struct ctrl *c, const struct scenario *s, int axis, struct hb_err *e)
{
    memset(c, 0, sizeof *c);
    /* The first axis is the scenario's [plant], [controller] and [iod] (the same as
     * axes[0] once loaded; a scenario built by hand may have no axes[]). */
    const struct plant_params *pp = axis ? &s->axes[axis].plant : &s->plant;
    c->cfg = axis ? s->axes[axis].ctrl : s->ctrl;
    c->frame_s = 1.0 / s->bench.frame_hz;
    c->motor_res_m = pp->lead_m / (double)pp->motor_counts_per_rev;
    c->scale_res_m = axis ? s->axes[axis].enc_res_m : s->iod.enc_res_m;
    c->servo_s = c->cfg.servo_frames * c->frame_s;
    /* The velocity filter's weight, used when vel_filter_s > 0. */
    c->vel_al = c->servo_s / (c->cfg.vel_filter_s + c->servo_s);
    if (!(c->motor_res_m > 0) || !(c->scale_res_m > 0))
        return hb_err_set(e, -EINVAL, "controller: encoder resolutions must be positive");
    traj_init(&c->traj, &s->motion, pp->x0_m);
    return 0;
}

static double clamp(double x, double m)
{
    return x > m ? m : x < -m ? -m : x;
}

/* First feedback: take the measured position as the trajectory's start. */
static void start(struct ctrl *c, const struct ctrl_fb *fb)
{
    struct ctrl_state *s = &c->s;
    const struct scen_ctrl *g = &c->cfg;
    if (fb && !s->started) {
        /* First feedback: take the measured position as the trajectory's start. */
        double x = g->loop == SCEN_LOOP_FULL ? fb->scale_counts * c->scale_res_m
                                             : fb->motor_counts * c->motor_res_m;
        s->x_start = x;
        s->pos_fb_m = x;
        s->last_motor_m = fb->motor_counts * c->motor_res_m;
        c->traj.x0 = x;
        s->started = 1;
    }
    if (s->started)
        c->traj.x0 = s->x_start; /* after a restart the checkpoint holds it */
}

/* The loops of frame k on the reference in s->x_ref, v_ref, a_ref. */
static void loops(struct ctrl *c, int64_t k, const struct ctrl_fb *fb, struct ctrl_out *out)
{
    struct ctrl_state *s = &c->s;
    const struct scen_ctrl *g = &c->cfg;
    out->killed_now = false;
    bool servo = k % g->servo_frames == 0;
    if (s->started && !s->killed && fb && servo) {
        double dt = c->servo_s;
        double motor = fb->motor_counts * c->motor_res_m;
        double v = (motor - s->last_motor_m) / dt;
        s->last_motor_m = motor;
        if (g->vel_filter_s > 0) {
            s->v_filt += c->vel_al * (v - s->v_filt);
        } else {
            s->v_filt = v;
        }
        s->pos_fb_m = g->loop == SCEN_LOOP_FULL ? fb->scale_counts * c->scale_res_m : motor;
        s->vel_fb_mps = s->v_filt;
        s->fe_m = s->x_ref - s->pos_fb_m;
        double v_cmd = g->kp * s->fe_m + g->kvff * s->v_ref;
        double ev = v_cmd - s->vel_fb_mps;
        double u_free = g->kv * (ev + g->ki * s->integ) + g->kaff * s->a_ref;
        /* Anti-windup: integrate only while the output is not pushed into the limit
         * in the direction the integral would grow. */
        if (fabs(u_free) < g->u_max_v || (u_free > 0) != (ev > 0))
            s->integ += ev * dt;
        s->u_v = clamp(g->kv * (ev + g->ki * s->integ) + g->kaff * s->a_ref, g->u_max_v);
        if (fabs(s->fe_m) > g->fe_limit_m) {
            s->killed = 1;
            s->kill_tick = k;
            s->u_v = 0;
            out->killed_now = true;
        }
    }
    bool enable = s->started && !s->killed;
    out->u_v = enable ? s->u_v : 0;
    out->enable = enable;
    hil_ctrl_t *m = out->msg; /* field by field: see the ctrl_out comment */
    m->tick = k;
    m->x_ref_m = s->x_ref;
    m->v_ref_mps = s->v_ref;
    m->a_ref_mps2 = s->a_ref;
    m->pos_fb_m = s->pos_fb_m;
    m->vel_fb_mps = s->vel_fb_mps;
    m->fe_m = s->fe_m;
    m->u_v = out->u_v;
    m->enabled = enable;
    m->killed = s->killed;
}

void ctrl_step(struct ctrl *c, int64_t k, const struct ctrl_fb *fb, struct ctrl_out *out)
{
    struct ctrl_state *s = &c->s;
    start(c, fb);
    traj_eval(&c->traj, k * c->frame_s, &s->x_ref, &s->v_ref, &s->a_ref);
    loops(c, k, fb, out);
}

void ctrl_step_ref(struct ctrl *c, int64_t k, const struct ctrl_fb *fb, double dx, double v,
                   double a, struct ctrl_out *out)
{
    struct ctrl_state *s = &c->s;
    start(c, fb);
    /* traj.x0: where the axis starts, as traj_eval has it (before the first feedback the
     * plant's x0, then the measured start) */
    s->x_ref = c->traj.x0 + dx;
    s->v_ref = v;
    s->a_ref = a;
    loops(c, k, fb, out);
}

void ctrl_kill(struct ctrl *c, int64_t k)
{
    if (c->s.killed)
        return;
    c->s.killed = 1;
    c->s.kill_tick = k;
    c->s.u_v = 0;
}

void ctrl_kill_text(const struct ctrl *c, const struct ctrl_out *out, char *text, size_t len)
{
    snprintf(text, len, "following error %.4f mm beyond the limit of %.3f mm: loop killed",
             out->msg->fe_m * 1e3, c->cfg.fe_limit_m * 1e3);
}

/* The scenario's path as motion/path.h plans it, relative to where the axes start. */
