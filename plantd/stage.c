#include "plantd/stage.h"

#include "node/topo.h"
#include "plant/state_msg.h"

static int init(struct stage *st, const struct scenario *s, struct stage_io *io,
                struct hb_err *e)
{
    struct plant_stage *p = st->self;
    const struct plant_params *pp = p->params ? p->params : &s->plant;
    const char *axis = s && p->axis < s->naxes ? s->axes[p->axis].name : "x";
    char drive[TOPO_NAME_MAX], state[TOPO_NAME_MAX];
    topo_ring_name(p->axis, axis, "drive", drive, sizeof drive);
    topo_ring_name(p->axis, axis, "state", state, sizeof state);
    int rc;
    if ((rc = p->in_drive = stage_input(io, drive, e)) < 0 ||
        (rc = p->out_state = stage_output(io, state, e)) < 0 ||
        (rc = plant_init(&p->pl, pp, 1.0 / io->plant_hz, e)) < 0)
        return rc;
    p->substeps = (int)(io->plant_hz / io->frame_hz);
    p->st.ps = p->pl.s;
    p->st.last_flags = PLANT_FLAG_STUCK;
    st->state = &p->st;
    st->state_size = sizeof p->st;
    return 0;
}

static void load(void *self, struct stage_io *io)
{
    struct plant_stage *p = self;
    p->pl.s = p->st.ps;
    double frame_s = 1.0 / io->frame_hz;
    const struct plant_params *pp = &p->pl.p;
    if (!io->restarted && pp->feedback_delay && pp->scale_delay_s > plant_delay_max_s(frame_s))
        stage_event(io, 0, HIL_EV_INFO, true, pp->scale_delay_s,
                    "scale delay %.3g s beyond the delay line (%.3g s), clamped",
                    pp->scale_delay_s, plant_delay_max_s(frame_s));
}

static int frames(void *self, struct stage_io *io, int64_t first, int64_t last)
{
    struct plant_stage *p = self;
    for (int64_t k = first; k <= last; k++) {
        hil_drive_t dbuf = {0};
        int rc;
        const hil_drive_t *d = stage_in(io, p->in_drive, k, &dbuf, &rc);
        if (rc < 0)
            return rc;
        struct plant_out o;
        plant_frame(&p->pl, d->u_v, d->enable, p->substeps, &o);
        hil_state_t sbuf, *s = stage_out(io, p->out_state, k, &sbuf);
        *s = plant_state_msg(k, &o);
        if ((rc = stage_publish(io, p->out_state, k, s)) < 0)
            return rc;
        if ((o.flags ^ p->st.last_flags) & (PLANT_FLAG_END_LO | PLANT_FLAG_END_HI)) {
            char t[64];
            int ev = plant_end_stop_event(p->st.last_flags, o.flags, t, sizeof t);
            if (ev >= 0)
                stage_event(io, k, HIL_EV_END_STOP, ev, o.x_table_m, "%s", t);
        }
        p->st.last_flags = o.flags;
    }
    return 0;
}

static void save(void *self)
{
    struct plant_stage *p = self;
    p->st.ps = p->pl.s;
}

const struct stage_ops plant_stage_ops = {
    .name = "plantd",
    .cpu = 0,
    .init = init,
    .load = load,
    .npaths = 1,
    .path = {frames},
    .save = save,
};
