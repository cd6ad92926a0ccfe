/* lcm, controller side: the DAC voltage out as hil_cmd_t on hil.<instance>.io.cmd, the
 * encoder counters in as hil_fb_t on hil.<instance>.io.fb (drv/lcmio.h), one message
 * per frame each way.
 *
 * Lockstep: write_command(k) publishes the command of frame k and waits until iod has
 * finished frame k on the shared clock, publishing it again every 20 ms (a datagram
 * lost, or a bench restarted before it read it; drv/drvutil.h). read_feedback(k) needs
 * the feedback of frame k-1; if it has not come (lost, or this process was restarted)
 * it asks for it again (a hil_cmd_t flagged LCMIO_REQUEST) every 20 ms. Both ends drop
 * duplicates by tick, so a run with lost datagrams is the same run.
 * Realtime: commands are published and not waited for; read_feedback takes the newest
 * feedback that has come (0 when it is frame k-1's, 1 when older: counted late; none
 * at all: -EAGAIN).
 *
 * No state of the run lives here (what was lost is asked for again). */
#include <errno.h>
#include <inttypes.h>
#include <lcm/lcm.h>
#include <poll.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "ctrld/driver.h"
#include "drv/drvutil.h"
#include "drv/lcmio.h"
#include "drv/stats.h"

struct lcm_ctl {
    struct lcmio_end io;
    int iod;
    hil_fb_t fb[2]; /* the newest feedback of each tick parity */
    bool have[2];
    hil_fb_t newest;
    bool have_newest;
    hil_cmd_t cmd; /* the last command, for a resend */
    uint8_t buf[160];
    struct drv_stats stats;
    uint64_t n_fb, n_resend, n_request, n_unsigned;
    long drop_every, drop_n;
};

static void on_fb(const lcm_recv_buf_t *rb, const char *channel, void *arg)
{
    (void)channel;
    struct lcm_ctl *w = arg;
    hil_fb_t m;
    int rc = lcmio_decode_fb(lcmio_end_auth(&w->io), rb->data, (int)rb->data_size, &m);
    if (rc == -2) {
        w->n_unsigned++; /* another user's positions: never the controller's feedback */
        return;
    }
    if (rc < 0) {
        w->stats.bad++;
        return;
    }
    w->n_fb++;
    w->fb[m.tick & 1] = m;
    w->have[m.tick & 1] = true;
    if (!w->have_newest || m.tick > w->newest.tick) {
        w->newest = m;
        w->have_newest = true;
    }
}

static void publish(struct lcm_ctl *w, const hil_cmd_t *m)
{
    if (w->drop_every > 0 && ++w->drop_n % w->drop_every == 0)
        return; /* HIL_LCM_DROP: a lost datagram, for the tests */
    int len = lcmio_encode_cmd(lcmio_end_auth(&w->io), m, w->buf, sizeof w->buf);
    if (len > 0)
        lcm_publish(w->io.lcm, w->io.ch_cmd, w->buf, (unsigned)len);
}

/* Dispatches what comes within timeout_ns (0: only what is there). Returns 1 when
 * something was handled, 0 on a timeout, -EIO. */
static int pump(struct lcm_ctl *w, int64_t timeout_ns)
{
    int any = 0;
    for (;;) {
        struct pollfd p = {w->io.fd, POLLIN, 0};
        struct timespec ts = {timeout_ns / 1000000000, timeout_ns % 1000000000};
        int r = ppoll(&p, 1, &ts, NULL);
        if (r <= 0)
            return any;
        if (lcm_handle(w->io.lcm) < 0)
            return -EIO;
        any = 1;
        timeout_ns = 0; /* then whatever else is queued */
    }
}

static bool have_fb(const struct lcm_ctl *w, int64_t t)
{
    return w->have[t & 1] && w->fb[t & 1].tick == t;
}

static void copy_fb(const hil_fb_t *m, struct ctrl_fb *fb)
{
    fb->motor_counts = m->motor_counts;
    fb->scale_counts = m->scale_counts;
    fb->flags = m->flags;
}

static int lct_read_feedback(struct ctrl_driver *d, int64_t k, struct ctrl_fb *fb)
{
    struct lcm_ctl *w = d->priv;
    struct node *n = d->n;
    if (k == 0)
        return -EAGAIN;
    if (!n->lockstep) {
        if (pump(w, 0) < 0)
            return -EIO;
        if (!w->have_newest) {
            w->stats.missing++;
            return -EAGAIN;
        }
        copy_fb(&w->newest, fb);
        if (w->newest.tick >= k - 1)
            return 0;
        w->stats.late++;
        return 1;
    }
    int64_t last_ask = hb_now_ns();
    while (!have_fb(w, k - 1)) {
        if (drvutil_stopped(n))
            return -ECANCELED;
        int64_t now = hb_now_ns();
        if (now - last_ask >= DRVUTIL_RETRY_NS) {
            hil_cmd_t q = {.tick = k - 1, .flags = LCMIO_REQUEST};
            publish(w, &q);
            w->n_request++;
            drvutil_beat(n);
            last_ask = now;
        }
        if (pump(w, DRVUTIL_RETRY_NS - (now - last_ask)) < 0)
            return -EIO;
    }
    copy_fb(&w->fb[(k - 1) & 1], fb);
    return 0;
}

static void resend(void *arg)
{
    struct lcm_ctl *w = arg;
    w->n_resend++;
    publish(w, &w->cmd);
}

static int lct_write_command(struct ctrl_driver *d, int64_t k, double u_v, bool enable)
{
    struct lcm_ctl *w = d->priv;
    struct node *n = d->n;
    w->cmd = (hil_cmd_t){.tick = k, .u_v = u_v, .enable = enable};
    publish(w, &w->cmd);
    int rc = 0;
    if (n->lockstep) {
        /* The feedback of frame k comes just before iod finishes it: sleep on the socket
         * until it is here, then wait the last microseconds for the clock record. */
        int64_t t0 = hb_now_ns();
        while (!have_fb(w, k) && hb_now_ns() - t0 < DRVUTIL_RETRY_NS && !drvutil_stopped(n))
            if (pump(w, DRVUTIL_RETRY_NS) < 0)
                return -EIO;
        rc = drvutil_wait_peer(n, w->iod, k, 2000000, resend, w);
    }
    if (k == n->end_tick - 1)
        node_event(n, k, HIL_EV_INFO, 0, (double)w->n_resend,
                   "LCM controller: %" PRIu64 " fb, %" PRIu64 " cmd resent, %" PRIu64
                   " fb asked again, rt %" PRIu64 " late %" PRIu64 " missing, %" PRIu64
                   " forged",
                   w->n_fb, w->n_resend, w->n_request, w->stats.late, w->stats.missing, w->n_unsigned);
    return rc;
}

static void lct_close(struct ctrl_driver *d);

static int lct_open(struct ctrl_driver *d, struct hb_err *e)
{
    struct lcm_ctl *w = calloc(1, sizeof *w);
    if (!w)
        return hb_err_set(e, -ENOMEM, "ctrld: out of memory");
    d->priv = w;
    const struct scenario *s = d->s;
    int rc = 0;
    w->drop_every = drvutil_drop_every("HIL_LCM_DROP");
    if (d->n->lockstep && (w->iod = drvutil_peer(d->n, "iod")) < 0) {
        rc = hb_err_set(e, -EINVAL, "lcm in lockstep mode needs iod on the same clock");
        goto fail;
    }
    uint8_t key[SHM_CLOCK_KEY_BYTES];
    shm_clock_key(&d->n->clock, key);
    if ((rc = lcmio_end_open(&w->io, s->iod.lcm_url, d->n->instance, "fb",
                             s->iod.lcm_auth ? key : NULL, on_fb, w, e)) < 0)
        goto fail;
    return 0;
fail:
    lct_close(d);
    return rc;
}

static void lct_close(struct ctrl_driver *d)
{
    struct lcm_ctl *w = d->priv;
    if (!w)
        return;
    lcmio_end_close(&w->io);
    free(w);
    d->priv = NULL;
}

const struct ctrl_driver_ops ctrl_driver_lcm = {
    .name = "lcm",
    .open = lct_open,
    .read_feedback = lct_read_feedback,
    .write_command = lct_write_command,
    .close = lct_close,
};
