/* lcm: the controller's command and the bench's feedback as LCM messages (drv/lcmio.h:
 * one channel per direction, named after the instance), so the controller can run in
 * another process or on another machine.
 *
 * The command is the controller's DAC voltage; the bench's interface model does the
 * rest as on shmwire (iod/ifmodel.h: the ADC with its bits, range and noise; the
 * encoder outputs with the scale's 1 um counter and edge-rate limit), so a lockstep run
 * over LCM is the same run as over shmwire, frame for frame.
 *
 * Lockstep: the command of frame k is waited for (the controller resends it until iod
 * has finished the frame, drv/drvutil.h), duplicates are dropped, and a command or
 * request for one of the last two frames is answered by sending that frame's feedback
 * again: a lost datagram in either direction costs a resend, not a different run.
 * Realtime: the command of frame k is waited for until the frame ends; then the last
 * command is held (counted missing; one that arrives later counts late; one for a
 * frame still ahead is kept for it). After [iod] hold_frames frames without a command
 * the drive is disabled (an event) until commands come again.
 *
 * Checkpointed state (d->state): the interface model's counter, the last command, the
 * feedback of the last two frames, the counters. */
#include <errno.h>
#include <inttypes.h>
#include <lcm/lcm.h>
#include <poll.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "iod/driver.h"
#include "drv/drvutil.h"
#include "drv/lcmio.h"
#include "drv/stats.h"
#include "iod/ifmodel.h"

struct lcm_bench_state {
    struct ifmodel_state enc; /* first, as on shmwire */
    hil_fb_t fb[2];           /* the feedback of the last two frames, by tick parity */
    hil_cmd_t cmd;            /* the last command taken (held when none comes) */
    int64_t fresh_tick;       /* frame of the last fresh command (have_fresh) */
    int64_t rx_tick;          /* frame at which the last command (fresh or late) came */
    struct drv_stats stats;
    uint64_t n_fresh, n_dup, n_resent, n_ahead;
    uint64_t n_unsigned; /* commands whose MAC is not the run's (drv/lcmio.h) */
    uint8_t have_cmd, have_fresh, holding, fb_valid, pad_[4]; /* fb_valid: bit per fb[] */
};
_Static_assert(sizeof(struct lcm_bench_state) <= IOD_DRIVER_STATE_MAX, "fits the checkpoint");

#define LIO_QUEUE 8

struct lcm_bench {
    struct lcmio_end io;
    struct ifmodel m;
    hil_cmd_t q[LIO_QUEUE]; /* what the handler received during one lcm_handle */
    int nq;
    hil_cmd_t ahead; /* realtime: a command for a frame not yet due */
    bool have_ahead;
    int64_t hold_frames, report_frames;
    uint8_t buf[160];
    long drop_every, drop_n;
};

static struct lcm_bench_state *state(struct iod_driver *d)
{
    return (struct lcm_bench_state *)d->state;
}

static void on_cmd(const lcm_recv_buf_t *rb, const char *channel, void *arg)
{
    (void)channel;
    struct iod_driver *d = arg;
    struct lcm_bench *w = d->priv;
    hil_cmd_t m;
    int rc = lcmio_decode_cmd(lcmio_end_auth(&w->io), rb->data, (int)rb->data_size, &m);
    if (rc == -2) {
        state(d)->n_unsigned++;
        return;
    }
    if (rc < 0) {
        state(d)->stats.bad++;
        return;
    }
    if (w->nq < LIO_QUEUE)
        w->q[w->nq++] = m;
}

static void publish_fb(struct iod_driver *d, const hil_fb_t *fb)
{
    struct lcm_bench *w = d->priv;
    if (w->drop_every > 0 && ++w->drop_n % w->drop_every == 0)
        return; /* HIL_LCM_DROP: a lost datagram, for the tests */
    int len = lcmio_encode_fb(lcmio_end_auth(&w->io), fb, w->buf, sizeof w->buf);
    if (len > 0)
        lcm_publish(w->io.lcm, w->io.ch_fb, w->buf, (unsigned)len);
}

/* Waits up to timeout_ns for a datagram and dispatches what came. Returns 1 (something
 * was handled), 0 (timeout), -errno. */
static int pump(struct iod_driver *d, int64_t timeout_ns)
{
    struct lcm_bench *w = d->priv;
    struct pollfd p = {w->io.fd, POLLIN, 0};
    if (timeout_ns < 0)
        timeout_ns = 0;
    struct timespec ts = {timeout_ns / 1000000000, timeout_ns % 1000000000};
    int r = ppoll(&p, 1, &ts, NULL);
    if (r < 0)
        return errno == EINTR ? 0 : -errno;
    if (r == 0)
        return 0;
    if (lcm_handle(w->io.lcm) < 0)
        return -EIO;
    return 1;
}

/* One received message in frame k's read. Returns true when it is frame k's command. */
static bool consider(struct iod_driver *d, int64_t k, const hil_cmd_t *m, hil_cmd_t *out)
{
    struct lcm_bench *w = d->priv;
    struct lcm_bench_state *st = state(d);
    bool request = (m->flags & LCMIO_REQUEST) != 0;
    if (m->tick == k && !request) {
        *out = *m;
        return true;
    }
    if (m->tick < k) {
        /* A resend or a request for a frame done: its feedback again, if kept. */
        const hil_fb_t *fb = &st->fb[m->tick & 1];
        if (d->n->lockstep && (st->fb_valid >> (m->tick & 1) & 1) && fb->tick == m->tick) {
            publish_fb(d, fb);
            st->n_resent++;
        }
        if (!request) {
            if (!d->n->lockstep && (!st->have_cmd || m->tick > st->cmd.tick)) {
                /* Realtime: it missed its frame; it is still the newest command. */
                st->stats.late++;
                st->cmd = *m;
                st->have_cmd = 1;
                st->rx_tick = k;
            } else {
                st->n_dup++;
            }
        }
        return false;
    }
    if (!request) {
        /* A frame ahead of us (realtime: we are behind): keep it for its frame. */
        st->n_ahead++;
        w->ahead = *m;
        w->have_ahead = true;
    }
    return false;
}

static void report(struct iod_driver *d, int64_t k)
{
    struct lcm_bench *w = d->priv;
    struct lcm_bench_state *st = state(d);
    uint64_t n = st->stats.late + st->stats.missing + st->stats.bad + st->n_unsigned;
    if (!drv_stats_report_due(&st->stats, n, k, w->report_frames))
        return;
    node_event(d->n, k, HIL_EV_IO, true, (double)n,
               "LCM commands: %" PRIu64 " missing, %" PRIu64 " late, %" PRIu64
               " undecodable, %" PRIu64 " not signed with the run's key (dropped)",
               st->stats.missing, st->stats.late, st->stats.bad, st->n_unsigned);
}

static int lio_read_command(struct iod_driver *d, int64_t k, hil_cmd_t *cmd)
{
    struct lcm_bench *w = d->priv;
    struct lcm_bench_state *st = state(d);
    struct node *n = d->n;
    hil_cmd_t got;
    bool fresh = false;
    if (w->have_ahead && w->ahead.tick <= k) {
        w->have_ahead = false;
        if (w->ahead.tick == k) {
            got = w->ahead;
            fresh = true;
        }
    }
    int64_t deadline = n->epoch_ns + (k + 1) * n->period_ns;
    while (!fresh) {
        for (int i = 0; i < w->nq; i++)
            fresh |= consider(d, k, &w->q[i], &got);
        w->nq = 0;
        if (fresh)
            break;
        if (drvutil_stopped(n))
            return -ECANCELED;
        int64_t now = hb_now_ns();
        if (!n->lockstep && now >= deadline)
            break;
        int64_t wait = n->lockstep || deadline - now > DRVUTIL_RETRY_NS ? DRVUTIL_RETRY_NS
                                                                        : deadline - now;
        int r = pump(d, wait);
        if (r < 0)
            return r;
        if (r == 0)
            drvutil_beat(n);
    }
    int rc = 0;
    if (fresh) {
        st->cmd = got;
        st->have_cmd = 1;
        st->fresh_tick = st->rx_tick = k;
        st->have_fresh = 1;
        st->n_fresh++;
    } else {
        rc = 1;
        st->stats.missing++;
    }
    if (!n->lockstep) {
        /* Late commands still count as coming; none at all for hold_frames: off. */
        bool starved = st->have_cmd && k - st->rx_tick > w->hold_frames;
        if (starved && !st->holding) {
            st->holding = 1;
            node_event(n, k, HIL_EV_IO, true, (double)(k - st->rx_tick),
                       "no LCM command for %" PRId64 " frames: drive disabled",
                       k - st->rx_tick);
        } else if (!starved && st->holding) {
            st->holding = 0;
            node_event(n, k, HIL_EV_IO, false, 0, "LCM commands again: drive may be enabled");
        }
    }
    report(d, k);
    memcpy(&w->m.s, &st->enc, sizeof st->enc);
    cmd->tick = k;
    cmd->flags = rc == 1 ? HIL_CMD_HELD : 0;
    cmd->enable = st->have_cmd && st->cmd.enable && !st->holding;
    cmd->u_v = ifmodel_adc(&w->m, st->have_cmd ? st->cmd.u_v : 0, k, &cmd->flags);
    return rc;
}

static int lio_write_feedback(struct iod_driver *d, int64_t k, const hil_fb_t *fb)
{
    struct lcm_bench *w = d->priv;
    struct lcm_bench_state *st = state(d);
    memcpy(&w->m.s, &st->enc, sizeof st->enc);
    hil_fb_t out;
    ifmodel_encoders(&w->m, fb, &out);
    out.tick = k; /* fb may be a held older sample in realtime mode */
    drvutil_overspeed_event(d->n, k, st->enc.overspeed, w->m.s.overspeed,
                            d->s->iod.edge_rate_hz);
    memcpy(&st->enc, &w->m.s, sizeof st->enc);
    st->fb[k & 1] = out;
    st->fb_valid |= (uint8_t)(1u << (k & 1));
    publish_fb(d, &out);
    if (k == d->n->end_tick - 1)
        node_event(d->n, k, HIL_EV_INFO, 0, (double)st->n_fresh,
                   "LCM bench: %" PRIu64 " commands, %" PRIu64 " dup, %" PRIu64 " bad, %" PRIu64
                   " not signed, %" PRIu64 " fb resent, rt %" PRIu64 " missing %" PRIu64 " late",
                   st->n_fresh, st->n_dup, st->stats.bad, st->n_unsigned, st->n_resent,
                   st->stats.missing, st->stats.late);
    return 0;
}

static void lio_close(struct iod_driver *d);

static int lio_open(struct iod_driver *d, struct hb_err *e)
{
    struct lcm_bench *w = calloc(1, sizeof *w);
    if (!w)
        return hb_err_set(e, -ENOMEM, "iod: out of memory");
    d->priv = w;
    const struct scenario *s = d->s;
    int rc = 0;
    ifmodel_init(&w->m, s);
    w->hold_frames = s->iod.hold_frames;
    w->report_frames = s->bench.frame_hz / 10 > 0 ? s->bench.frame_hz / 10 : 1;
    w->drop_every = drvutil_drop_every("HIL_LCM_DROP");
    uint8_t key[SHM_CLOCK_KEY_BYTES];
    shm_clock_key(&d->n->clock, key);
    if ((rc = lcmio_end_open(&w->io, s->iod.lcm_url, d->n->instance, "cmd",
                             s->iod.lcm_auth ? key : NULL, on_cmd, d, e)) < 0)
        goto fail;
    return 0;
fail:
    lio_close(d);
    return rc;
}

static void lio_close(struct iod_driver *d)
{
    struct lcm_bench *w = d->priv;
    if (!w)
        return;
    lcmio_end_close(&w->io);
    free(w);
    d->priv = NULL;
}

const struct iod_driver_ops iod_driver_lcm = {
    .name = "lcm",
    .state_size = sizeof(struct lcm_bench_state),
    .open = lio_open,
    .read_command = lio_read_command,
    .write_feedback = lio_write_feedback,
    .close = lio_close,
};
