#include "iod/stage.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>

#include "node/topo.h"

static int init(struct stage *st, const struct scenario *s, struct stage_io *io,
                struct hb_err *e)
{
    struct iod_stage *t = st->self;
    t->naxes = scenario_naxes(s);
    for (int a = 0; a < t->naxes; a++) {
        t->d[a] = (struct iod_driver){.ops = t->drv, .s = s, .io = io, .n = io->node, .axis = a};
        char cmd[TOPO_NAME_MAX], fb[TOPO_NAME_MAX];
        topo_ring_name(a, s->axes[a].name, "cmd", cmd, sizeof cmd);
        topo_ring_name(a, s->axes[a].name, "fb", fb, sizeof fb);
        int rc;
        if ((rc = t->out_cmd[a] = stage_output(io, cmd, e)) < 0 ||
            (rc = t->in_fb[a] = stage_input(io, fb, e)) < 0 ||
            (rc = t->d[a].ops->open(&t->d[a], e)) < 0)
            return rc;
    }
    st->state = t->st;
    st->state_size = (uint32_t)(t->naxes * sizeof t->st[0]);
    return 0;
}

static void load(void *self, struct stage_io *io)
{
    struct iod_stage *t = self;
    (void)io;
    for (int a = 0; a < t->naxes; a++)
        memcpy(t->d[a].state, t->st[a].drv, sizeof t->d[a].state);
}

static int command(void *self, struct stage_io *io, int64_t first, int64_t last)
{
    struct iod_stage *t = self;
    for (int64_t k = first; k <= last; k++) {
        for (int a = 0; a < t->naxes; a++) {
            struct iod_driver *d = &t->d[a];
            struct iod_axis_state *x = &t->st[a];
            hil_cmd_t cbuf, *cmd = stage_out(io, t->out_cmd[a], k, &cbuf);
            *cmd = (hil_cmd_t){0};
            int rc = d->ops->read_command(d, k, cmd);
            if (rc < 0)
                return rc;
            x->held += rc != NODE_FRESH;
            if (cmd->enable != x->enabled) {
                if (t->naxes > 1)
                    stage_event(io, k, HIL_EV_DRIVE, cmd->enable, 0,
                                "drive of axis %s %s by the controller", d->s->axes[a].name,
                                cmd->enable ? "enabled" : "disabled");
                else
                    stage_event(io, k, HIL_EV_DRIVE, cmd->enable, 0,
                                "drive %s by the controller", cmd->enable ? "enabled" : "disabled");
                x->enabled = cmd->enable;
            }
            if ((rc = stage_publish(io, t->out_cmd[a], k, cmd)) < 0)
                return rc;
        }
    }
    return 0;
}

static int feedback(void *self, struct stage_io *io, int64_t first, int64_t last)
{
    struct iod_stage *t = self;
    for (int64_t k = first; k <= last; k++) {
        for (int a = 0; a < t->naxes; a++) {
            struct iod_driver *d = &t->d[a];
            hil_fb_t fbuf = {0};
            int rc;
            const hil_fb_t *fb = stage_in(io, t->in_fb[a], k, &fbuf, &rc);
            if (rc < 0)
                return rc;
            /* Realtime, nothing measured yet: the encoder lines stay as they are. */
            if (rc != NODE_NONE && (rc = d->ops->write_feedback(d, k, fb)) < 0) {
                if (rc != -ECANCELED)
                    fprintf(stderr, "iod: %s driver: %s\n", d->ops->name, strerror(-rc));
                return rc;
            }
        }
    }
    return 0;
}

static void save(void *self)
{
    struct iod_stage *t = self;
    for (int a = 0; a < t->naxes; a++)
        memcpy(t->st[a].drv, t->d[a].state, sizeof t->st[a].drv);
}

static void close_stage(void *self)
{
    struct iod_stage *t = self;
    for (int a = 0; a < t->naxes; a++)
        if (t->d[a].ops && t->d[a].ops->close)
            t->d[a].ops->close(&t->d[a]);
}

const struct stage_ops iod_stage_ops = {
    .name = "iod",
    .cpu = 1,
    .init = init,
    .load = load,
    .npaths = 2,
    .path = {command, feedback},
    .save = save,
    .close = close_stage,
};
