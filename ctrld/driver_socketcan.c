/* socketcan, controller side: ctrld as the CANopen master of the bench's drive (node
 * [iod] can_node on [iod] can_if; the frames of can/canopen.h).
 *
 * First frame of the run: NMT start for the node (lockstep: once its boot-up or first
 * heartbeat has been seen; realtime: at once, and again whenever its heartbeat says
 * boot-up or pre-operational). Every servo cycle (frame k, k % servo_frames == 0):
 * SYNC with the cycle's counter (1..240); the drive answers with TPDO1 (motor encoder,
 * statusword) and TPDO2 (linear scale, feedback flags), both carrying the counter:
 * the encoder counters as they were at the end of frame k-1, which read_feedback(k)
 * returns; then write_command(k) sends RPDO1 (controlword: "enable operation" while
 * the controller enables the drive, "shutdown" otherwise; torque in per mille of the
 * rated torque; the counter). Between servo frames the command is held (the controller
 * changes it only at servo frames: ctrld/ctrl.h) and read_feedback returns the last
 * reading. Frame 0 gets no answer (nothing measured yet).
 *
 * Lockstep: read_feedback waits for both TPDOs of the cycle, sending the SYNC again every
 * 20 ms (a lost SYNC or TPDO, or a drive restarted); write_command resends the RPDO until
 * iod has finished the frame on the shared clock (drv/drvutil.h). Nothing is lost for
 * good and the run is the same. With the interface down the waits go on until it is up.
 * Realtime: the answer is waited for until 3/4 of the frame; late, the last reading is
 * used and the late answer counted; the RPDO is sent and not waited for.
 *
 * The master's own SYNC comes back with its kernel timestamp (CAN_RAW_RECV_OWN_MSGS):
 * the time from it to the TPDO1 answering it is the drive's reply latency on the bus,
 * which the last frame's event reports (p50, p99, max, and how many took longer than
 * a frame). The drive's heartbeat and EMCY frames are events.
 *
 * No state of the run lives here: the counter follows from the tick, the reading is
 * asked for again after a restart. */
#include <errno.h>
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ctrld/driver.h"
#include "can/canif.h"
#include "can/canopen.h"
#include "drv/drvutil.h"
#include "drv/stats.h"

#define SCM_LAT_BINS 10000 /* 1 us bins up to 10 ms */

struct can_ctl {
    struct canif c;
    int node, sf, iod;
    bool lockstep;
    /* The cycle being asked for and what has come of it. */
    uint8_t want;
    bool got1, got2;
    struct canopen_tpdo1 t1;
    struct canopen_tpdo2 t2;
    struct ctrl_fb fb; /* the last reading */
    bool have_fb;
    struct canopen_frame rpdo;                  /* the last command, for a resend */
    int64_t k;                                  /* its frame */
    int64_t sync_ns[CANOPEN_SYNC_OVERFLOW + 1]; /* bus time of our SYNC, by counter */
    uint64_t lat[SCM_LAT_BINS + 1], lat_n, lat_over_frame;
    int64_t lat_max_ns, period_ns;
    uint8_t hb_state;
    bool hb_seen, down, gone, started;
    struct drv_stats stats;
    uint64_t n_resync, n_stale, n_unknown, n_emcy, n_foreign_sync;
    uint64_t n_resend, n_sync;
    long drop_every, drop_n;
};

static void send_frame(struct ctrl_driver *d, int64_t k, const struct canopen_frame *f,
                       bool cyclic)
{
    struct can_ctl *w = d->priv;
    if (cyclic && w->drop_every > 0 && ++w->drop_n % w->drop_every == 0)
        return;
    int rc = canif_send(&w->c, f);
    if (rc == -ENETDOWN || rc == -ENODEV) {
        if (!w->down)
            node_event(d->n, k, HIL_EV_IO, false, 0, "CAN %s down: master waits", w->c.name);
        w->down = true;
        w->gone |= rc == -ENODEV;
    }
}

static void send_nmt_start(struct ctrl_driver *d, int64_t k)
{
    struct can_ctl *w = d->priv;
    struct canopen_frame f;
    canopen_nmt_pack(&f, CANOPEN_NMT_START, (uint8_t)w->node);
    send_frame(d, k, &f, false);
}

static void check_link(struct ctrl_driver *d, int64_t k)
{
    struct can_ctl *w = d->priv;
    int l = canif_link(&w->c);
    if (l == -ENODEV)
        w->gone = true;
    if (l != 1)
        return;
    /* Deleted and made again: the old socket is unbound, open a new one. */
    if (w->gone && canif_reopen(&w->c, NULL) < 0)
        return;
    w->gone = false;
    {
        w->down = false;
        node_event(d->n, k, HIL_EV_IO, true, 0, "CAN %s up again", w->c.name);
    }
}

static const char *hb_name(uint8_t s)
{
    switch (s) {
    case CANOPEN_STATE_BOOTUP:
        return "boot-up";
    case CANOPEN_STATE_STOPPED:
        return "stopped";
    case CANOPEN_STATE_OPERATIONAL:
        return "operational";
    default:
        return "pre-operational";
    }
}

static void on_frame(struct ctrl_driver *d, int64_t k, const struct canif_rx *rx)
{
    struct can_ctl *w = d->priv;
    if (rx->error) {
        w->stats.bad++;
        return;
    }
    struct canopen_msg m;
    enum canopen_kind kind = canopen_decode(&rx->f, w->node, CANOPEN_ROLE_MASTER, &m);
    if (rx->own) {
        /* The bus time of a cycle's first SYNC (a SYNC sent again keeps it). */
        if (kind == CANOPEN_SYNC && !w->sync_ns[m.u.sync_counter])
            w->sync_ns[m.u.sync_counter] = rx->ts_ns;
        return; /* our RPDOs and NMT come back too: nothing to do */
    }
    switch (kind) {
    case CANOPEN_TPDO1: {
        /* The reply time of the first answer to a SYNC, in time or late. */
        int64_t *s = &w->sync_ns[m.u.tpdo1.counter];
        if (*s > 0 && rx->ts_ns > 0) {
            int64_t ns = rx->ts_ns - *s;
            int64_t us = ns < 0 ? 0 : ns / 1000;
            w->lat[us > SCM_LAT_BINS ? SCM_LAT_BINS : us]++;
            w->lat_n++;
            w->lat_over_frame += ns > w->period_ns;
            if (ns > w->lat_max_ns)
                w->lat_max_ns = ns;
            *s = 0;
        }
        if (m.u.tpdo1.counter == w->want && !w->got1) {
            w->t1 = m.u.tpdo1;
            w->got1 = true;
        } else {
            w->n_stale++;
        }
        break;
    }
    case CANOPEN_TPDO2:
        if (m.u.tpdo2.counter == w->want && !w->got2) {
            w->t2 = m.u.tpdo2;
            w->got2 = true;
        } else {
            w->n_stale++;
        }
        break;
    case CANOPEN_SYNC:
        w->n_foreign_sync++; /* another master on the bus */
        break;
    case CANOPEN_HEARTBEAT:
        if (!w->hb_seen || m.u.state != w->hb_state)
            node_event(d->n, k, HIL_EV_IO, m.u.state == CANOPEN_STATE_OPERATIONAL, m.u.state,
                       "node %d heartbeat: %s", w->node, hb_name(m.u.state));
        w->hb_seen = true;
        w->hb_state = m.u.state;
        /* Realtime: a drive that booted after our NMT start (or was reset) is started
         * again. (Not in lockstep, where frame 0's NMT start is the only one, so that a
         * run does not depend on when a heartbeat is seen.) */
        if (!d->n->lockstep && w->started &&
            (m.u.state == CANOPEN_STATE_BOOTUP || m.u.state == CANOPEN_STATE_PREOP))
            send_nmt_start(d, k);
        break;
    case CANOPEN_EMCY:
        w->n_emcy++;
        node_event(d->n, k, HIL_EV_IO, m.u.emcy.code != 0, m.u.emcy.flags,
                   "EMCY from node %d: 0x%04X, register 0x%02X, flags 0x%X", w->node,
                   m.u.emcy.code, m.u.emcy.reg, m.u.emcy.flags);
        break;
    case CANOPEN_BAD:
        w->stats.bad++;
        break;
    case CANOPEN_UNKNOWN:
        w->n_unknown++;
        break;
    default:
        break;
    }
}

static void drain(struct ctrl_driver *d, int64_t k)
{
    struct can_ctl *w = d->priv;
    struct canif_rx rx;
    int r;
    while ((r = canif_recv(&w->c, &rx)) == 1)
        on_frame(d, k, &rx);
    if (r == -ENETDOWN || r == -ENODEV) {
        if (!w->down)
            node_event(d->n, k, HIL_EV_IO, false, 0, "CAN %s down: master waits", w->c.name);
        w->down = true;
        w->gone |= r == -ENODEV;
    }
}

static int last_reading(struct can_ctl *w, struct ctrl_fb *fb)
{
    if (!w->have_fb)
        return -EAGAIN;
    *fb = w->fb;
    return 1;
}

static int scm_read_feedback(struct ctrl_driver *d, int64_t k, struct ctrl_fb *fb)
{
    struct can_ctl *w = d->priv;
    struct node *n = d->n;
    if (!w->started) {
        /* The run's first frame (0 in lockstep; realtime may begin later): start the
         * node, as a CANopen master does, once it has shown up on the bus (its boot-up
         * or heartbeat: then its socket is there and hears the NMT, SYNC and RPDO that
         * follow, in that order). Not after a restart, which resumes a started node. */
        w->started = true;
        if (!n->restarted) {
            int64_t t0 = hb_now_ns();
            bool told = false;
            while (n->lockstep && !w->hb_seen) {
                if (drvutil_stopped(n))
                    return -ECANCELED;
                if (canif_wait(&w->c, DRVUTIL_RETRY_NS) == 0)
                    drvutil_beat(n);
                drain(d, k);
                if (!told && hb_now_ns() - t0 > 2000000000) {
                    node_event(n, k, HIL_EV_IO, false, 0,
                               "no boot-up or heartbeat of node %d on %s yet ([iod] can_node)",
                               w->node, w->c.name);
                    told = true;
                }
            }
            send_nmt_start(d, k);
        }
    }
    if (k % w->sf) {
        drain(d, k);
        if (w->down)
            check_link(d, k);
        return last_reading(w, fb);
    }
    w->want = canopen_sync_counter(k / w->sf);
    w->got1 = w->got2 = false;
    w->sync_ns[w->want] = 0;
    drain(d, k); /* what is queued belongs to earlier cycles */
    struct canopen_frame sync;
    canopen_sync_pack(&sync, w->want);
    send_frame(d, k, &sync, true);
    w->n_sync++;
    if (k == 0)
        return -EAGAIN;
    int64_t t0 = hb_now_ns();
    int64_t deadline =
        n->lockstep ? INT64_MAX : n->epoch_ns + k * n->period_ns + n->period_ns * 3 / 4;
    int64_t last_sync = t0;
    for (;;) {
        drain(d, k);
        if (w->got1 && w->got2)
            break;
        if (drvutil_stopped(n))
            return -ECANCELED;
        int64_t now = hb_now_ns();
        if (now >= deadline) {
            w->stats.missing++;
            return last_reading(w, fb);
        }
        if (w->down) {
            check_link(d, k);
            if (w->down) {
                hb_sleep_ns(2000000);
                drvutil_beat(n);
                continue;
            }
            last_sync = 0; /* up again: ask at once */
        }
        if (n->lockstep && now - last_sync >= DRVUTIL_RETRY_NS) {
            if (last_sync)
                w->n_resync++;
            send_frame(d, k, &sync, true);
            drvutil_beat(n);
            last_sync = now;
            continue;
        }
        int64_t wait = deadline - now < DRVUTIL_RETRY_NS ? deadline - now : DRVUTIL_RETRY_NS;
        canif_wait(&w->c, wait);
    }
    w->fb.motor_counts = w->t1.position;
    w->fb.scale_counts = w->t2.scale;
    w->fb.flags = w->t2.flags;
    w->have_fb = true;
    *fb = w->fb;
    return 0;
}

static void resend(void *arg)
{
    struct ctrl_driver *d = arg;
    struct can_ctl *w = d->priv;
    w->n_resend++;
    if (w->down)
        check_link(d, w->k);
    send_frame(d, w->k, &w->rpdo, true);
}

static void tally(struct ctrl_driver *d, int64_t k)
{
    struct can_ctl *w = d->priv;
    node_event(d->n, k, HIL_EV_INFO, 0, (double)w->n_resync,
               "CAN master: %" PRIu64 " SYNC resent, %" PRIu64 " RPDO resent, %" PRIu64
               " late or repeated TPDO, %" PRIu64 " missing",
               w->n_resync, w->n_resend, w->n_stale, w->stats.missing);
    node_event(d->n, k, HIL_EV_INFO, 0, (double)(w->stats.bad + w->n_unknown),
               "CAN master dropped: %" PRIu64 " malformed, %" PRIu64 " unknown id, %" PRIu64
               " foreign SYNC, %" PRIu64 " EMCY",
               w->stats.bad, w->n_unknown, w->n_foreign_sync, w->n_emcy);
    if (!w->lat_n)
        return;
    uint64_t acc = 0, p50 = 0, p99 = 0;
    for (int i = 0; i <= SCM_LAT_BINS; i++) {
        acc += w->lat[i];
        if (!p50 && acc * 2 >= w->lat_n)
            p50 = (uint64_t)i + 1;
        if (!p99 && acc * 100 >= w->lat_n * 99)
            p99 = (uint64_t)i + 1;
    }
    node_event(d->n, k, HIL_EV_INFO, 0, w->lat_max_ns / 1e9,
               "SYNC->TPDO1: %" PRIu64 " of %" PRIu64 " timed, p50 <%" PRIu64
               " us p99 <%" PRIu64 " us max %.0f us, %" PRIu64 " over a frame",
               w->lat_n, w->n_sync, p50, p99, w->lat_max_ns / 1e3, w->lat_over_frame);
}

static int scm_write_command(struct ctrl_driver *d, int64_t k, double u_v, bool enable)
{
    struct can_ctl *w = d->priv;
    struct node *n = d->n;
    int rc = 0;
    if (k % w->sf == 0) {
        struct canopen_rpdo r = {enable ? CANOPEN_CW_ENABLE_OP : CANOPEN_CW_SHUTDOWN,
                                 canopen_torque_pm_from_v(u_v),
                                 canopen_sync_counter(k / w->sf)};
        canopen_rpdo_pack(&w->rpdo, w->node, &r);
        w->k = k;
        send_frame(d, k, &w->rpdo, true);
        if (n->lockstep)
            rc = drvutil_wait_peer(n, w->iod, k, 2000000, resend, d);
    }
    if (k == n->end_tick - 1)
        tally(d, k);
    return rc;
}

static void scm_close(struct ctrl_driver *d);

static int scm_open(struct ctrl_driver *d, struct hb_err *e)
{
    struct can_ctl *w = calloc(1, sizeof *w);
    if (!w)
        return hb_err_set(e, -ENOMEM, "ctrld: out of memory");
    d->priv = w;
    w->c.fd = -1;
    const struct scenario *s = d->s;
    int rc = 0;
    w->node = s->iod.can_node;
    w->sf = s->ctrl.servo_frames > 0 ? s->ctrl.servo_frames : 1;
    w->lockstep = d->n->lockstep;
    w->period_ns = d->n->period_ns;
    w->drop_every = drvutil_drop_every("HIL_CAN_DROP");
    if (w->lockstep && (w->iod = drvutil_peer(d->n, "iod")) < 0) {
        rc = hb_err_set(e, -EINVAL, "socketcan in lockstep mode needs iod on the same clock");
        goto fail;
    }
    /* Our node's ids (TPDOs, heartbeat, EMCY) and SYNC (our own, looped back with its
     * timestamp, or another master's). */
    const struct canif_filter f[] = {{CANOPEN_ID_SYNC, 0x7FF}, {(uint32_t)w->node, 0x07F}};
    rc = canif_open(&w->c, s->iod.can_if, f, 2, true, e);
    if (rc < 0) {
        hb_err_prefix(e, rc, "socketcan");
        goto fail;
    }
    return 0;
fail:
    scm_close(d);
    return rc;
}

static void scm_close(struct ctrl_driver *d)
{
    struct can_ctl *w = d->priv;
    if (!w)
        return;
    canif_close(&w->c);
    free(w);
    d->priv = NULL;
}

const struct ctrl_driver_ops ctrl_driver_socketcan = {
    .name = "socketcan",
    .open = scm_open,
    .read_feedback = scm_read_feedback,
    .write_command = scm_write_command,
    .close = scm_close,
};
