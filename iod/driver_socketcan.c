/* socketcan: the bench as a CANopen-style servo drive (node [iod] can_node) on the
 * SocketCAN interface [iod] can_if. The frames are can/canopen.h's; the socket is
 * can/canif.h's; this file is the drive's protocol and timing.
 *
 * One servo cycle ([controller] servo_frames frames, the SYNC period) at frame k:
 *   master  SYNC(c)            c = the cycle's counter, 1..240
 *   drive   TPDO1(c), TPDO2(c) the encoder outputs at the end of frame k-1, i.e. at the
 *                              instant of the SYNC (what shmwire's controller reads at
 *                              frame k), sent from the receive path at once
 *   master  RPDO1(c)           controlword and torque for frame k, applied at once
 * and the command holds for the rest of the cycle. The encoder values go through the
 * same interface model as on shmwire (iod/ifmodel.h: the scale's 1 um counter with its
 * edge-rate limit), so the controller reads exactly what it would through shmwire; the
 * command arrives quantised to the torque field's 0.01 V instead of through the ADC.
 *
 * The drive's power stage is on when NMT says operational and the controlword says
 * "enable operation"; anything else gives cmd.enable = false (faultd -> drive.enable ->
 * no force in plantd). Unlike CiA 301, TPDOs keep answering SYNC in NMT stopped and
 * pre-operational (the statusword then says "switch on disabled"): the controller keeps
 * seeing the axis, and a lockstep bench cannot hang on a stopped drive.
 *
 * Lockstep: at a servo frame the drive waits for the cycle's RPDO (answering the SYNC
 * when it comes; every 20 ms of waiting it sends its heartbeat, so that a master that
 * came onto the bus after the boot-up message sees the drive and starts it); at the
 * other frames the command is known (held) and nothing is waited for. A repeated SYNC of the
 * last cycle (the master lost a TPDO, or restarted) is answered again with the same TPDOs; an
 * RPDO of the current cycle is accepted without its SYNC (a restarted iod whose predecessor
 * answered it). The master resends what was not answered (drv/drvutil.h), so a lost frame costs
 * time, not a different run. Realtime: every SYNC is answered at once with the latest encoder
 * values; at a servo frame the RPDO is waited for until the frame ends, then the last command
 * is held (counted missing; one that comes later counts late); after [iod] hold_frames frames
 * beyond the cycle without a command the drive is disabled (an event) until commands come
 * again.
 *
 * Malformed frames (wrong length, extended or remote frames on our ids, bad values),
 * frames for our node with functions we do not serve, SYNCs with an unexpected counter
 * and frames the kernel dropped for a full queue are counted and dropped; an event
 * with the counts comes at most every 0.1 s of bench time. The interface going down is
 * an event; the driver polls it while down and goes on when it is up (an event),
 * reopening the socket if the interface was deleted and made again.
 *
 * Checkpointed state (struct can_bench_state in d->state): the interface counter, the answer
 * to the next SYNC and to a repeated one, the NMT state, the last command, the EMCY
 * bookkeeping and the counters: a restarted iod resumes mid-cycle exactly. */
#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "can/canif.h"
#include "can/canopen.h"
#include "iod/driver.h"
#include "drv/drvutil.h"
#include "drv/stats.h"
#include "iod/ifmodel.h"

/* Feedback flags worth an EMCY: the feedback faults and the interface's overspeed. */
#define SC_FAULT_MASK                                                                          \
    (HIL_FAULT_ENC_LOSS | HIL_FAULT_DELAY | HIL_FAULT_NOISE | HIL_FAULT_DROPOUT |              \
     HIL_FAULT_STUCK | HIL_FB_OVERSPEED)
#define SC_LAT_BINS 2000 /* 1 us bins */

struct can_bench_state {
    struct ifmodel_state enc; /* first, as on shmwire */
    int64_t fresh_tick;       /* frame of the last fresh command (have_fresh) */
    int64_t missing_cycle;    /* realtime: the cycle whose RPDO missed its frame */
    struct drv_stats stats;
    uint64_t n_sync, n_rpdo, n_nmt, n_unknown, n_sync_odd, n_stale, n_overflow, n_repeat;
    int32_t next_pos, next_scale; /* the answer to the next SYNC: the latest encoder outputs */
    int32_t last_pos, last_scale; /* the answer given to the last cycle's SYNC */
    int32_t clear_frames;         /* frames without a feedback fault since the last one */
    uint16_t next_flags, last_flags, last_sw, cw, emcy_flags;
    int16_t torque_pm;
    /* All zero at the start of a run: nmt 0 (boot-up) counts as pre-operational. */
    uint8_t have_next, last_counter, nmt, holding, have_fresh, have_missing;
};
_Static_assert(sizeof(struct can_bench_state) <= IOD_DRIVER_STATE_MAX, "fits the checkpoint");

struct can_bench {
    struct canif c;
    struct ifmodel m;
    int node, sf;
    int64_t hb_frames, report_frames, hold_frames;
    double range_v;
    bool got;              /* this frame's cycle's RPDO came */
    bool down, gone;       /* the interface is down / was deleted (not run state) */
    uint64_t dropped_seen; /* canif's kernel-drop count already added to n_overflow */
    long drop_every, drop_n;
    /* The drive's reply time: kernel receive timestamp of a SYNC to the TPDOs written. */
    uint64_t lat[SC_LAT_BINS + 1], lat_n;
    int64_t lat_max_ns;
};

static struct can_bench_state *state(struct iod_driver *d)
{
    return (struct can_bench_state *)d->state;
}

static int64_t wall_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_REALTIME, &t);
    return (int64_t)t.tv_sec * 1000000000 + t.tv_nsec;
}

/* Frames of the cyclic exchange may be lost on purpose (HIL_CAN_DROP, tests). */
static void send_frame(struct iod_driver *d, int64_t k, const struct canopen_frame *f,
                       bool cyclic)
{
    struct can_bench *w = d->priv;
    if (cyclic && w->drop_every > 0 && ++w->drop_n % w->drop_every == 0)
        return;
    int rc = canif_send(&w->c, f);
    if (rc == -ENETDOWN || rc == -ENODEV) {
        if (!w->down)
            node_event(d->n, k, HIL_EV_IO, false, 0, "CAN %s down: the drive holds its command",
                       w->c.name);
        w->down = 1;
        w->gone |= rc == -ENODEV;
    }
}

static void answer(struct iod_driver *d, int64_t k, uint8_t counter, int32_t pos, int32_t scale,
                   uint16_t flags, uint16_t sw, int64_t rx_ns)
{
    struct can_bench *w = d->priv;
    struct canopen_frame f;
    canopen_tpdo1_pack(&f, w->node, &(struct canopen_tpdo1){pos, sw, counter});
    send_frame(d, k, &f, true);
    canopen_tpdo2_pack(&f, w->node, &(struct canopen_tpdo2){scale, flags, counter});
    send_frame(d, k, &f, true);
    if (rx_ns > 0) {
        int64_t ns = wall_ns() - rx_ns;
        int64_t us = ns < 0 ? 0 : ns / 1000;
        w->lat[us > SC_LAT_BINS ? SC_LAT_BINS : us]++;
        w->lat_n++;
        if (ns > w->lat_max_ns)
            w->lat_max_ns = ns;
    }
}

static bool enabled_now(const struct can_bench_state *st)
{
    return st->nmt == CANOPEN_STATE_OPERATIONAL && canopen_cw_enables(st->cw) && !st->holding;
}

/* The answer of a new cycle: the latest encoder outputs, remembered for a repeat. */
static void take_cycle(struct can_bench_state *st, uint8_t counter)
{
    st->last_counter = counter;
    st->last_pos = st->next_pos;
    st->last_scale = st->next_scale;
    st->last_flags = st->next_flags;
    st->last_sw = canopen_statusword(st->nmt, enabled_now(st), st->next_flags != 0);
}

static const char *nmt_name(uint8_t cmd)
{
    switch (cmd) {
    case CANOPEN_NMT_START:
        return "start";
    case CANOPEN_NMT_STOP:
        return "stop";
    case CANOPEN_NMT_PREOP:
        return "enter pre-operational";
    case CANOPEN_NMT_RESET_NODE:
        return "reset node";
    default:
        return "reset communication";
    }
}

static const char *state_name(uint8_t s)
{
    return s == CANOPEN_STATE_OPERATIONAL ? "operational"
           : s == CANOPEN_STATE_STOPPED   ? "stopped"
                                          : "pre-operational";
}

static void on_nmt(struct iod_driver *d, int64_t k, uint8_t cmd)
{
    struct can_bench *w = d->priv;
    struct can_bench_state *st = state(d);
    st->n_nmt++;
    uint8_t before = st->nmt;
    st->nmt = canopen_nmt_next(st->nmt, cmd);
    if (cmd == CANOPEN_NMT_RESET_NODE || cmd == CANOPEN_NMT_RESET_COMM) {
        struct canopen_frame f;
        canopen_heartbeat_pack(&f, w->node, CANOPEN_STATE_BOOTUP);
        send_frame(d, k, &f, false);
    }
    if (st->nmt != before || cmd >= CANOPEN_NMT_RESET_NODE)
        node_event(d->n, k, HIL_EV_IO, st->nmt == CANOPEN_STATE_OPERATIONAL, st->nmt,
                   "NMT %s: node %d %s, drive %s", nmt_name(cmd), w->node, state_name(st->nmt),
                   st->nmt == CANOPEN_STATE_OPERATIONAL ? "may be enabled" : "disabled");
}

static void on_sync(struct iod_driver *d, int64_t k, uint8_t c, int64_t rx_ns)
{
    struct can_bench *w = d->priv;
    struct can_bench_state *st = state(d);
    if (!d->n->lockstep) {
        st->n_sync++;
        if (!st->have_next)
            return;
        take_cycle(st, c);
        answer(d, k, c, st->last_pos, st->last_scale, st->last_flags, st->last_sw, rx_ns);
        return;
    }
    uint8_t expect = canopen_sync_counter(k / w->sf);
    if (c == st->last_counter) {
        /* The cycle answered last, asked again: the same answer. */
        st->n_repeat++;
        answer(d, k, c, st->last_pos, st->last_scale, st->last_flags, st->last_sw, rx_ns);
    } else if (c == expect && k % w->sf == 0) {
        st->n_sync++;
        if (!st->have_next)
            return; /* frame 0: nothing measured yet; the master knows */
        take_cycle(st, c);
        answer(d, k, c, st->last_pos, st->last_scale, st->last_flags, st->last_sw, rx_ns);
    } else {
        st->n_sync_odd++;
    }
}

static void take_command(struct can_bench_state *st, const struct canopen_rpdo *r, int64_t k)
{
    st->cw = r->controlword;
    st->torque_pm = r->torque_pm;
    st->fresh_tick = k;
    st->have_fresh = 1;
    st->n_rpdo++;
}

static void on_rpdo(struct iod_driver *d, int64_t k, const struct canopen_rpdo *r)
{
    struct can_bench *w = d->priv;
    struct can_bench_state *st = state(d);
    int64_t cycle = k / w->sf;
    if (!d->n->lockstep) {
        /* The latest command is the one to hold, late or not. */
        if (st->have_missing &&
            canopen_cycle_of_counter(r->counter, cycle) == st->missing_cycle) {
            st->stats.late++;
            st->have_missing = 0;
        }
        take_command(st, r, k);
        w->got = true;
        return;
    }
    if (r->counter == canopen_sync_counter(cycle) && k % w->sf == 0 && !w->got) {
        if (st->last_counter != r->counter && st->have_next)
            take_cycle(st, r->counter); /* its SYNC was answered before a restart */
        take_command(st, r, k);
        w->got = true;
    } else {
        st->n_stale++; /* a resend of a command already taken */
    }
}

static void on_frame(struct iod_driver *d, int64_t k, const struct canif_rx *rx)
{
    struct can_bench *w = d->priv;
    struct can_bench_state *st = state(d);
    if (rx->own)
        return;
    if (rx->error) {
        st->stats.bad++;
        return;
    }
    struct canopen_msg m;
    switch (canopen_decode(&rx->f, w->node, CANOPEN_ROLE_DRIVE, &m)) {
    case CANOPEN_NMT:
        on_nmt(d, k, m.u.nmt.cmd);
        break;
    case CANOPEN_SYNC:
        on_sync(d, k, m.u.sync_counter, rx->ts_ns);
        break;
    case CANOPEN_RPDO:
        on_rpdo(d, k, &m.u.rpdo);
        break;
    case CANOPEN_BAD:
        st->stats.bad++;
        break;
    case CANOPEN_UNKNOWN:
        st->n_unknown++;
        break;
    default:
        break; /* other nodes' traffic */
    }
}

/* Link down: is it back? Reopens a socket whose interface was made again. */
static void check_link(struct iod_driver *d, int64_t k)
{
    struct can_bench *w = d->priv;
    int l = canif_link(&w->c);
    if (l == 1 && w->gone) {
        if (canif_reopen(&w->c, NULL) < 0)
            return;
        w->gone = 0;
    }
    if (l == 1) {
        w->down = 0;
        node_event(d->n, k, HIL_EV_IO, true, 0, "CAN %s up again", w->c.name);
    } else if (l == -ENODEV) {
        w->gone = 1;
    }
}

/* Receives everything queued. */
static void drain(struct iod_driver *d, int64_t k)
{
    struct can_bench *w = d->priv;
    struct can_bench_state *st = state(d);
    struct canif_rx rx;
    for (;;) {
        int r = canif_recv(&w->c, &rx);
        if (r == 1) {
            on_frame(d, k, &rx);
            continue;
        }
        if (r == -ENETDOWN || r == -ENODEV) {
            if (!w->down)
                node_event(d->n, k, HIL_EV_IO, false, 0,
                           "CAN %s down: the drive holds its command", w->c.name);
            w->down = 1;
            w->gone |= r == -ENODEV;
        }
        break;
    }
    st->n_overflow += w->c.dropped - w->dropped_seen;
    w->dropped_seen = w->c.dropped;
}

static void report(struct iod_driver *d, int64_t k)
{
    struct can_bench *w = d->priv;
    struct can_bench_state *st = state(d);
    uint64_t n = st->stats.bad + st->n_unknown + st->n_sync_odd + st->n_overflow;
    if (!drv_stats_report_due(&st->stats, n, k, w->report_frames))
        return;
    node_event(d->n, k, HIL_EV_IO, true, (double)n,
               "CAN frames dropped: %" PRIu64 " malformed, %" PRIu64 " unknown id, %" PRIu64
               " odd SYNC, %" PRIu64 " overflow",
               st->stats.bad, st->n_unknown, st->n_sync_odd, st->n_overflow);
}

static int sc_read_command(struct iod_driver *d, int64_t k, hil_cmd_t *cmd)
{
    struct can_bench *w = d->priv;
    struct can_bench_state *st = state(d);
    struct node *n = d->n;
    bool servo = k % w->sf == 0;
    w->got = false;
    if (k % w->hb_frames == 0) {
        struct canopen_frame f;
        canopen_heartbeat_pack(&f, w->node, st->nmt ? st->nmt : CANOPEN_STATE_PREOP);
        send_frame(d, k, &f, false);
    }
    /* Lockstep: a servo frame waits for its RPDO. Realtime: a servo frame waits until
     * the frame is over; the others take what has come (node_next waited for the tick). */
    int64_t deadline = n->lockstep || !servo ? 0 : n->epoch_ns + (k + 1) * n->period_ns;
    for (;;) {
        drain(d, k);
        if (!servo || w->got)
            break;
        if (drvutil_stopped(n))
            return -ECANCELED;
        int64_t now = hb_now_ns();
        if (!n->lockstep && now >= deadline)
            break;
        int64_t wait = n->lockstep || deadline - now > DRVUTIL_RETRY_NS ? DRVUTIL_RETRY_NS
                                                                        : deadline - now;
        if (w->down && wait > 2000000)
            wait = 2000000;
        int r = canif_wait(&w->c, wait);
        if (r == 0) {
            drvutil_beat(n);
            if (n->lockstep && wait == DRVUTIL_RETRY_NS) {
                /* Waited long for the master: show it we are here (it starts the node
                 * once it has seen us; before that its socket may have missed us). */
                struct canopen_frame f;
                canopen_heartbeat_pack(&f, w->node, st->nmt ? st->nmt : CANOPEN_STATE_PREOP);
                send_frame(d, k, &f, false);
            }
        }
        if (w->down)
            check_link(d, k);
    }
    if (w->down && !servo)
        check_link(d, k);
    int rc = 0;
    if (servo && !w->got) {
        rc = 1; /* realtime only: held */
        st->stats.missing++;
        st->missing_cycle = k / w->sf;
        st->have_missing = 1;
    }
    if (!n->lockstep) {
        bool starved = st->have_fresh && k - st->fresh_tick > w->hold_frames + w->sf - 1;
        if (starved && !st->holding) {
            st->holding = 1;
            node_event(n, k, HIL_EV_IO, true, (double)(k - st->fresh_tick),
                       "no RPDO for %" PRId64 " frames: drive disabled", k - st->fresh_tick);
        } else if (w->got && st->holding) {
            st->holding = 0;
            node_event(n, k, HIL_EV_IO, false, 0, "RPDOs again: drive may be enabled");
        }
    }
    report(d, k);
    cmd->tick = k;
    cmd->enable = enabled_now(st);
    cmd->flags = rc == 1 ? HIL_CMD_HELD : 0;
    double u = canopen_torque_v(st->torque_pm);
    if (fabs(u) > w->range_v) {
        u = u > 0 ? w->range_v : -w->range_v;
        cmd->flags |= HIL_CMD_CLIPPED;
    }
    cmd->u_v = u; /* with enable off the plant gives no force (as on shmwire) */
    return rc;
}

static void emcy(struct iod_driver *d, int64_t k, uint16_t code, uint16_t flags)
{
    struct can_bench *w = d->priv;
    struct canopen_frame f;
    canopen_emcy_pack(&f, w->node,
                      &(struct canopen_emcy){code, code ? CANOPEN_ERRREG_GENERIC : 0, flags});
    send_frame(d, k, &f, false);
    if (code)
        node_event(d->n, k, HIL_EV_IO, true, flags,
                   "EMCY 0x%04X sent: feedback fault flags 0x%X", code, flags);
    else
        node_event(d->n, k, HIL_EV_IO, false, 0, "EMCY 0x0000 sent: feedback faults cleared");
}

static int sc_write_feedback(struct iod_driver *d, int64_t k, const hil_fb_t *fb)
{
    struct can_bench *w = d->priv;
    struct can_bench_state *st = state(d);
    memcpy(&w->m.s, &st->enc, sizeof st->enc);
    hil_fb_t out;
    ifmodel_encoders(&w->m, fb, &out);
    drvutil_overspeed_event(d->n, k, st->enc.overspeed, w->m.s.overspeed,
                            d->s->iod.edge_rate_hz);
    memcpy(&st->enc, &w->m.s, sizeof st->enc);
    st->next_pos = canopen_pos32(out.motor_counts);
    st->next_scale = canopen_pos32(out.scale_counts);
    st->next_flags = (uint16_t)out.flags;
    st->have_next = 1;
    /* EMCY when a fault appears; the reset once the feedback has been clean for a
     * tenth of a second (a flickering fault such as dropouts gives one pair). */
    uint16_t faults = (uint16_t)(out.flags & SC_FAULT_MASK);
    if (faults & ~st->emcy_flags) {
        st->emcy_flags |= faults;
        emcy(d, k, CANOPEN_EMCY_SENSOR, st->emcy_flags);
    }
    if (faults) {
        st->clear_frames = 0;
    } else if (st->emcy_flags && ++st->clear_frames >= w->report_frames) {
        st->emcy_flags = 0;
        emcy(d, k, CANOPEN_EMCY_RESET, 0);
    }
    if (k == d->n->end_tick - 1) {
        /* The run's tally, once, in the log. */
        node_event(d->n, k, HIL_EV_INFO, 0, (double)st->n_sync,
                   "CAN drive: %" PRIu64 " SYNC, %" PRIu64 " RPDO, %" PRIu64 " NMT, %" PRIu64
                   " reanswered, %" PRIu64 " repeats, rt %" PRIu64 " missing %" PRIu64 " late",
                   st->n_sync, st->n_rpdo, st->n_nmt, st->n_repeat, st->n_stale, st->stats.missing,
                   st->stats.late);
        node_event(d->n, k, HIL_EV_INFO, 0, (double)(st->stats.bad + st->n_unknown),
                   "CAN drive dropped: %" PRIu64 " malformed, %" PRIu64 " unknown id, %" PRIu64
                   " odd SYNC, %" PRIu64 " overflow",
                   st->stats.bad, st->n_unknown, st->n_sync_odd, st->n_overflow);
        if (w->lat_n) {
            uint64_t acc = 0, p50 = 0, p99 = 0;
            for (int i = 0; i <= SC_LAT_BINS; i++) {
                acc += w->lat[i];
                if (!p50 && acc * 2 >= w->lat_n)
                    p50 = (uint64_t)i + 1;
                if (!p99 && acc * 100 >= w->lat_n * 99)
                    p99 = (uint64_t)i + 1;
            }
            node_event(d->n, k, HIL_EV_INFO, 0, w->lat_max_ns / 1e9,
                       "CAN drive SYNC rx->TPDO sent: n %" PRIu64 " p50 <%" PRIu64
                       " us p99 <%" PRIu64 " us max %.0f us",
                       w->lat_n, p50, p99, w->lat_max_ns / 1e3);
        }
    }
    return 0;
}

static void sc_close(struct iod_driver *d);

static int sc_open(struct iod_driver *d, struct hb_err *e)
{
    struct can_bench *w = calloc(1, sizeof *w);
    if (!w)
        return hb_err_set(e, -ENOMEM, "iod: out of memory");
    d->priv = w;
    w->c.fd = -1;
    const struct scenario *s = d->s;
    w->node = s->iod.can_node;
    w->sf = s->ctrl.servo_frames > 0 ? s->ctrl.servo_frames : 1;
    w->hb_frames = s->bench.frame_hz / 10 > 0 ? s->bench.frame_hz / 10 : 1; /* 0x1017: 100 ms */
    w->report_frames = w->hb_frames;
    w->hold_frames = s->iod.hold_frames;
    w->range_v = s->iod.adc_range_v;
    w->drop_every = drvutil_drop_every("HIL_CAN_DROP");
    ifmodel_init(&w->m, s);
    /* NMT and SYNC (broadcast) and every id carrying our node number: the kernel drops
     * the rest of the bus, what passes is served or counted. */
    const struct canif_filter f[] = {
        {CANOPEN_ID_NMT, 0x7FF}, {CANOPEN_ID_SYNC, 0x7FF}, {(uint32_t)w->node, 0x07F}};
    int rc = canif_open(&w->c, s->iod.can_if, f, 3, false, e);
    if (rc < 0) {
        sc_close(d);
        return hb_err_prefix(e, rc, "socketcan");
    }
    /* The boot-up message (also after a restart: the master sees one, nothing more). */
    struct canopen_frame hb;
    canopen_heartbeat_pack(&hb, w->node, CANOPEN_STATE_BOOTUP);
    canif_send(&w->c, &hb);
    return 0;
}

static void sc_close(struct iod_driver *d)
{
    struct can_bench *w = d->priv;
    if (!w)
        return;
    canif_close(&w->c);
    free(w);
    d->priv = NULL;
}

const struct iod_driver_ops iod_driver_socketcan = {
    .name = "socketcan",
    .state_size = sizeof(struct can_bench_state),
    .open = sc_open,
    .read_command = sc_read_command,
    .write_feedback = sc_write_feedback,
    .close = sc_close,
};
