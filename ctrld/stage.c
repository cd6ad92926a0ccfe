#include "ctrld/stage.h"

#include <errno.h>
#include <stdio.h>

#include "node/topo.h"

static int init(struct stage *st, const struct scenario *s, struct stage_io *io,
                struct hb_err *e)
{
    struct ctrl_stage *t = st->self;
    t->naxes = scenario_naxes(s);
    for (int a = 0; a < t->naxes; a++) {
        t->d[a] = (struct ctrl_driver){.ops = t->drv, .s = s, .io = io, .n = io->node, .axis = a};
        char ctrl[TOPO_NAME_MAX];
        topo_ring_name(a, s->axes[a].name, "ctrl", ctrl, sizeof ctrl);
        int rc;
        if ((rc = t->out_ctrl[a] = stage_output(io, ctrl, e)) < 0 ||
            (rc = t->d[a].ops->open(&t->d[a], e)) < 0 ||
            (rc = ctrl_init_axis(&t->ctl[a], s, a, e)) < 0)
            return rc;
        t->ck[a] = t->ctl[a].s;
    }
    t->interpolates = scenario_profile_is_path(s->motion.profile);
    if (t->interpolates) {
        int rc = traj_path_init(&t->path, s, e);
        if (rc < 0)
            return hb_err_prefix(e, rc, "ctrld: [motion]");
    }
    st->state = t->ck;
    st->state_size = (uint32_t)(t->naxes * sizeof t->ck[0]);
    return 0;
}

static void load(void *self, struct stage_io *io)
{
    struct ctrl_stage *t = self;
    (void)io;
    for (int a = 0; a < t->naxes; a++)
        t->ctl[a].s = t->ck[a];
}

static void save(void *self)
{
    struct ctrl_stage *t = self;
    for (int a = 0; a < t->naxes; a++)
        t->ck[a] = t->ctl[a].s;
}

static int frames(void *self, struct stage_io *io, int64_t first, int64_t last)
{
    struct ctrl_stage *t = self;
    for (int64_t k = first; k <= last; k++) {
        double pos[MOTION_MAX_AXES] = {0}, vel[MOTION_MAX_AXES] = {0},
               acc[MOTION_MAX_AXES] = {0};
        if (t->interpolates)
            path_eval(&t->path, k * t->ctl[0].frame_s, pos, vel, acc);
        bool killed = false;
        struct ctrl_out out[SCEN_MAX_AXES];
        for (int a = 0; a < t->naxes; a++) {
            struct ctrl *c = &t->ctl[a];
            struct ctrl_driver *d = &t->d[a];
            struct ctrl_fb fb;
            int rc = -EAGAIN;
            if (io->horizon == 1 || ctrl_needs_feedback(c, k)) {
                /* Lockstep: the clock's horizon must end where feedback is read.
                 * Realtime: the first feedback may not have come in a batch's first
                 * frame (a loaded host), and the counters read whatever they last
                 * said at any frame. */
                if (k != first && io->lockstep) {
                    fprintf(stderr, "ctrld: frame %lld needs feedback inside a batch of %lld "
                                    ".. %lld: the clock's horizon (%u) is not the servo "
                                    "cycle\n",
                            (long long)k, (long long)first, (long long)last, io->horizon);
                    return -EPROTO;
                }
                rc = d->ops->read_feedback(d, k, &fb);
                if (rc < 0 && rc != -EAGAIN)
                    return rc;
            }
            out[a].msg = stage_out(io, t->out_ctrl[a], k, &t->msg[a]);
            if (t->interpolates && a < MOTION_MAX_AXES)
                ctrl_step_ref(c, k, rc >= 0 ? &fb : NULL, pos[a], vel[a], acc[a], &out[a]);
            else
                ctrl_step(c, k, rc >= 0 ? &fb : NULL, &out[a]);
            if ((rc = d->ops->write_command(d, k, out[a].u_v, out[a].enable)) < 0)
                return rc;
            if (out[a].killed_now) {
                char text[160];
                ctrl_kill_text(c, &out[a], text, sizeof text);
                if (t->naxes > 1)
                    stage_event(io, k, HIL_EV_KILL, true, out[a].msg->fe_m, "axis %s: %s",
                                d->s->axes[a].name, text);
                else
                    stage_event(io, k, HIL_EV_KILL, true, out[a].msg->fe_m, "%s", text);
                killed = true;
            }
            if ((rc = stage_publish(io, t->out_ctrl[a], k, out[a].msg)) < 0)
                return rc;
        }
        if (killed)
            for (int a = 0; a < t->naxes; a++)
                ctrl_kill(&t->ctl[a], k);
    }
    return 0;
}

static void close_stage(void *self)
{
    struct ctrl_stage *t = self;
    for (int a = 0; a < t->naxes; a++)
        if (t->d[a].ops && t->d[a].ops->close)
            t->d[a].ops->close(&t->d[a]);
}

const struct stage_ops ctrl_stage_ops = {
    .name = "ctrld",
    .head = true,
    .cpu = 1,
    .init = init,
    .load = load,
    .npaths = 1,
    .path = {frames},
    .save = save,
    .close = close_stage,
};
