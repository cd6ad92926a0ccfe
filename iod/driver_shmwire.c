/* shmwire: the simulated wire between ctrld and iod, in shared memory.
 *
 * The controller's DAC output arrives on the wire.dac ring (one sample per frame),
 * the ADC model samples it; the encoder outputs go back on wire.enc. In lockstep mode
 * the ADC waits for the controller's sample of the frame; in realtime mode it takes
 * what is on the wire when the frame ends (the last value if nothing new came). A
 * controller that keeps its own timer (LinuxCNC, [controller] kind = linuxcnc) writes
 * whenever its servo period comes, at no frame of ours: in realtime the ADC then
 * samples the newest command at every frame, as an ADC samples a line, and marks it
 * held when none came within a servo cycle. */
#include <errno.h>
#include <stdlib.h>
#include <string.h>

#include "iod/driver.h"
#include "iod/ifmodel.h"
#include "node/topo.h"

struct shmwire {
    int dac, enc; /* ports */
    struct ifmodel m;
};

_Static_assert(sizeof(struct ifmodel_state) <= IOD_DRIVER_STATE_MAX, "fits the checkpoint");

static int sw_open(struct iod_driver *d, struct hb_err *e)
{
    struct shmwire *w = calloc(1, sizeof *w);
    if (!w)
        return hb_err_set(e, -ENOMEM, "iod: out of memory");
    d->priv = w;
    const char *an = d->s->axes[d->axis].name;
    char dac[TOPO_NAME_MAX], enc[TOPO_NAME_MAX];
    topo_ring_name(d->axis, an, "wire.dac", dac, sizeof dac);
    topo_ring_name(d->axis, an, "wire.enc", enc, sizeof enc);
    int rc;
    if ((rc = w->dac = stage_input(d->io, dac, e)) < 0 ||
        (rc = w->enc = stage_output(d->io, enc, e)) < 0)
        return rc;
    return ifmodel_init_axis(&w->m, d->s, d->axis);
}

static int sw_read_command(struct iod_driver *d, int64_t k, hil_cmd_t *cmd)
{
    struct shmwire *w = d->priv;
    const struct ifmodel_state *st = (const struct ifmodel_state *)d->state;
    w->m.s.scale_out = st->scale_out; /* field by field: see sw_write_feedback */
    w->m.s.started = st->started;
    w->m.s.overspeed = st->overspeed;
    hil_cmd_t buf = {0};
    const hil_cmd_t *dac = &buf;
    int rc;
    if (!d->io->lockstep && d->s->ctrl.kind != SCEN_CTRL_CTRLD) {
        int64_t t;
        rc = stage_read_latest(d->io, w->dac, &buf, &t);
        rc = rc == -EAGAIN ? NODE_NONE
                           : rc < 0 ? rc
                           : t < k - (int64_t)d->s->ctrl.servo_frames ? NODE_HELD : NODE_FRESH;
    } else {
        dac = stage_in(d->io, w->dac, k, &buf, &rc);
    }
    if (rc < 0)
        return rc;
    cmd->tick = k;
    cmd->enable = dac->enable;
    cmd->flags = rc != NODE_FRESH ? HIL_CMD_HELD : 0; /* none yet: 0 V, disabled */
    cmd->u_v = ifmodel_adc(&w->m, dac->u_v, k, &cmd->flags);
    return rc;
}

static int sw_write_feedback(struct iod_driver *d, int64_t k, const hil_fb_t *fb)
{
    struct shmwire *w = d->priv;
    hil_fb_t buf, *out = stage_out(d->io, w->enc, k, &buf);
    int32_t was = w->m.s.overspeed;
    ifmodel_encoders(&w->m, fb, out);
    out->tick = k; /* fb may be a held older sample in realtime mode */
    if (w->m.s.overspeed != was)
        stage_event(d->io, k, HIL_EV_OVERSPEED, w->m.s.overspeed, d->s->iod.edge_rate_hz,
                    w->m.s.overspeed ? "scale faster than the encoder interface's %.0f edges/s: "
                                       "the counter lags"
                                     : "scale back within the encoder interface's %.0f edges/s",
                    d->s->iod.edge_rate_hz);
    /* Field by field, as the model wrote them: a block copy's loads would span several
     * stores, which the CPU cannot forward, and wait for them. */
    struct ifmodel_state *st = (struct ifmodel_state *)d->state;
    st->scale_out = w->m.s.scale_out;
    st->started = w->m.s.started;
    st->overspeed = w->m.s.overspeed;
    return stage_publish(d->io, w->enc, k, out);
}

static void sw_close(struct iod_driver *d)
{
    free(d->priv);
    d->priv = NULL;
}

const struct iod_driver_ops iod_driver_shmwire = {
    .name = "shmwire",
    .state_size = sizeof(struct ifmodel_state),
    .open = sw_open,
    .read_command = sw_read_command,
    .write_feedback = sw_write_feedback,
    .close = sw_close,
};
