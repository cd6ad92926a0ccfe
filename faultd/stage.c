#include "faultd/stage.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>

#include "node/node.h"
#include "node/topo.h"

static int init(struct stage *st, const struct scenario *s, struct stage_io *io,
                struct hb_err *e)
{
    struct fault_stage *t = st->self;
    t->naxes = scenario_naxes(s);
    int rc;
    for (int a = 0; a < t->naxes; a++) {
        struct fault_axis *x = &t->ax[a];
        const char *an = s->axes[a].name;
        char cmd[TOPO_NAME_MAX], state[TOPO_NAME_MAX], drive[TOPO_NAME_MAX], fb[TOPO_NAME_MAX],
            line_name[TOPO_NAME_MAX];
        topo_ring_name(a, an, "cmd", cmd, sizeof cmd);
        topo_ring_name(a, an, "state", state, sizeof state);
        topo_ring_name(a, an, "drive", drive, sizeof drive);
        topo_ring_name(a, an, "fb", fb, sizeof fb);
        topo_ring_name(a, an, "line", line_name, sizeof line_name);
        if ((rc = x->in_cmd = stage_input(io, cmd, e)) < 0 ||
            (rc = x->in_state = stage_input(io, state, e)) < 0 ||
            (rc = x->out_drive = stage_output(io, drive, e)) < 0 ||
            (rc = x->out_fb = stage_output(io, fb, e)) < 0)
            return rc;
        int64_t(*line)[2] = stage_scratch(io, line_name, FAULTS_LINE_BYTES, e);
        if (!line || (rc = faults_init_axis(&x->f, s, a, line, e)) < 0)
            return line ? rc : -ENOMEM;
        if (!(x->sw = calloc(io->horizon, sizeof *x->sw)))
            return hb_err_set(e, -ENOMEM, "faultd: out of memory");
        t->ck[a] = x->f.s;
    }
    if (!(t->cmds = stage_scratch(io, "cmds", FAULTCMD_LOG_BYTES, e)))
        return -ENOMEM;
    if (io->node) {
        shm_clock_key(&io->node->clock, t->key);
        t->have_key = true;
    }
    if (t->manual && (rc = faultcmd_script_load(&t->script, t->manual, io->frame_hz, e)) < 0)
        return rc;
    st->state = t->ck;
    st->state_size = (uint32_t)(t->naxes * sizeof t->ck[0]);
    return 0;
}

static void load(void *self, struct stage_io *io)
{
    struct fault_stage *t = self;
    (void)io;
    for (int a = 0; a < t->naxes; a++)
        t->ax[a].f.s = t->ck[a];
}

static void save(void *self)
{
    struct fault_stage *t = self;
    for (int a = 0; a < t->naxes; a++)
        t->ck[a] = t->ax[a].f.s;
}

static int command(void *self, struct stage_io *io, int64_t first, int64_t last)
{
    struct fault_stage *t = self;
    t->batch_manual = 0;
    for (int64_t k = first; k <= last; k++) {
        for (int a = 0; a < t->naxes; a++) {
            struct fault_axis *x = &t->ax[a];
            enum { MAXEV = SCEN_MAX_FAULTS + 4 * FAULTS_KINDS };
            struct faults_event ev[MAXEV];
            int nev = x->f.n ? faults_update(&x->f, k, ev, MAXEV) : 0; /* else none to switch */
            if (a == 0) {
                if (t->script.next < t->script.n) /* else the script has nothing left */
                    nev += faultcmd_script_take(&t->script, &x->f, k, ev + nev, MAXEV - nev);
                if (faultcmd_log_pending(t->cmds, &x->f))
                    nev += faultcmd_log_take(t->cmds, &x->f, k,
                                             io->restarted && k == io->first_tick, ev + nev,
                                             MAXEV - nev);
            }
            for (int i = 0; i < nev; i++)
                stage_event(io, k, HIL_EV_FAULT, ev[i].on, ev[i].value, "%s", ev[i].text);
            if (last > first) {
                faults_switches_get(&x->f, &x->sw[k - first]);
                if (a == 0)
                    t->batch_manual |= x->f.s.manual_on;
            }
            hil_cmd_t cbuf = {.tick = k}; /* nothing ever came: drive off */
            int rc;
            const hil_cmd_t *cmd = stage_in(io, x->in_cmd, k, &cbuf, &rc);
            if (rc < 0)
                return rc;
            hil_drive_t dbuf, *drive = stage_out(io, x->out_drive, k, &dbuf);
            faults_cmd(&x->f, k, cmd, drive);
            if ((rc = stage_publish(io, x->out_drive, k, drive)) < 0)
                return rc;
        }
    }
    if (t->batch_manual)
        memcpy(t->manual_end, t->ax[0].f.s.manual, sizeof t->manual_end);
    return 0;
}

static int feedback(void *self, struct stage_io *io, int64_t first, int64_t last)
{
    struct fault_stage *t = self;
    for (int64_t k = first; k <= last; k++) {
        for (int a = 0; a < t->naxes; a++) {
            struct fault_axis *x = &t->ax[a];
            hil_state_t sbuf;
            int rs;
            const hil_state_t *st = stage_in(io, x->in_state, k, &sbuf, &rs);
            if (rs < 0)
                return rs;
            if (last > first) /* one frame: the switches are that frame's already */
                faults_switches_set(&x->f, &x->sw[k - first]);
            if (rs != NODE_NONE) {
                hil_fb_t fbuf, *fb = stage_out(io, x->out_fb, k, &fbuf);
                faults_fb(&x->f, k, st, fb);
                int rc = stage_publish(io, x->out_fb, k, fb);
                if (rc < 0)
                    return rc;
            }
        }
    }
    /* The slots that are off hold what an earlier frame's switches left: put back the
     * batch's end, which a frame at a time would have. */
    if (t->batch_manual)
        memcpy(t->ax[0].f.s.manual, t->manual_end, sizeof t->ax[0].f.s.manual);
    return 0;
}

static void close_stage(void *self)
{
    struct fault_stage *t = self;
    faultcmd_script_free(&t->script);
    for (int a = 0; a < t->naxes; a++) {
        free(t->ax[a].sw);
        t->ax[a].sw = NULL;
    }
}

const struct stage_ops fault_stage_ops = {
    .name = "faultd",
    .cpu = 0,
    .init = init,
    .load = load,
    .npaths = 2,
    .path = {command, feedback},
    .save = save,
    .close = close_stage,
};
