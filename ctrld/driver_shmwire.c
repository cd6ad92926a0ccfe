/* shmwire, controller side: the DAC writes wire.dac, the encoder interface reads
 * wire.enc. */
#include <errno.h>
#include <stdlib.h>

#include "ctrld/driver.h"
#include "node/topo.h"

struct shmwire {
    int dac, enc; /* ports */
};

static int sw_open(struct ctrl_driver *d, struct hb_err *e)
{
    struct shmwire *w = calloc(1, sizeof *w);
    if (!w)
        return hb_err_set(e, -ENOMEM, "ctrld: out of memory");
    d->priv = w;
    const char *an = d->s->axes[d->axis].name;
    char dac[TOPO_NAME_MAX], enc[TOPO_NAME_MAX];
    topo_ring_name(d->axis, an, "wire.dac", dac, sizeof dac);
    topo_ring_name(d->axis, an, "wire.enc", enc, sizeof enc);
    int rc;
    if ((rc = w->dac = stage_output(d->io, dac, e)) < 0 ||
        (rc = w->enc = stage_input(d->io, enc, e)) < 0)
        return rc;
    return 0;
}

static int sw_read_feedback(struct ctrl_driver *d, int64_t k, struct ctrl_fb *fb)
{
    struct shmwire *w = d->priv;
    if (k == 0)
        return -EAGAIN;
    hil_fb_t buf;
    const hil_fb_t *m = &buf;
    int rc;
    if (d->io->lockstep) {
        m = stage_in(d->io, w->enc, k - 1, &buf, &rc);
        if (rc == NODE_NONE)
            return -EAGAIN;
    } else {
        /* Realtime: the counters hold whatever the lines last said. */
        int64_t t;
        rc = stage_read_latest(d->io, w->enc, &buf, &t);
        if (rc == 0 && t < k - 1)
            rc = 1;
    }
    if (rc < 0)
        return rc;
    fb->motor_counts = m->motor_counts;
    fb->scale_counts = m->scale_counts;
    fb->flags = m->flags;
    return rc;
}

static int sw_write_command(struct ctrl_driver *d, int64_t k, double u_v, bool enable)
{
    struct shmwire *w = d->priv;
    hil_cmd_t buf, *m = stage_out(d->io, w->dac, k, &buf);
    *m = (hil_cmd_t){.tick = k, .u_v = u_v, .enable = enable};
    return stage_publish(d->io, w->dac, k, m);
}

static void sw_close(struct ctrl_driver *d)
{
    free(d->priv);
    d->priv = NULL;
}

const struct ctrl_driver_ops ctrl_driver_shmwire = {
    .name = "shmwire",
    .open = sw_open,
    .read_feedback = sw_read_feedback,
    .write_command = sw_write_command,
    .close = sw_close,
};
