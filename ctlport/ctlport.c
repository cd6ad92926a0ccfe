#include "ctlport/ctlport.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "common/timeutil.h"

int ctlport_open(struct ctlport *p, const struct ctlport_cfg *cfg, struct hb_err *e)
{
    memset(p, 0, sizeof *p);
    int rc = node_open(&p->n, cfg->name, cfg->instance, cfg->stop, e);
    if (rc < 0)
        return rc;
    node_set_head(&p->n, true);
    node_set_wait(&p->n, cfg->wait ? cfg->wait : SHM_WAIT_SPIN_FUTEX,
                  cfg->spin_ns > 0 ? cfg->spin_ns : 200000);
    p->lockstep = p->n.lockstep;
    p->naxes = cfg->naxes > 0 ? cfg->naxes : 1;
    if (p->naxes > CTLPORT_MAX_AXES) {
        rc = hb_err_set(e, -EINVAL, "%s: %d axes, at most %d", cfg->name, p->naxes,
                         CTLPORT_MAX_AXES);
        goto fail;
    }
    for (int a = 0; a < p->naxes; a++) {
        const char *an = cfg->axes[a] ? cfg->axes[a] : "x";
        char dac[TOPO_NAME_MAX], ctrl[TOPO_NAME_MAX], enc[TOPO_NAME_MAX];
        topo_ring_name(a, an, "wire.dac", dac, sizeof dac);
        topo_ring_name(a, an, "ctrl", ctrl, sizeof ctrl);
        topo_ring_name(a, an, "wire.enc", enc, sizeof enc);
        if ((rc = node_output(&p->n, &p->dac[a], dac, e)) < 0 ||
            (rc = node_output(&p->n, &p->ctrl[a], ctrl, e)) < 0 ||
            (rc = node_input(&p->n, &p->enc[a], enc, e)) < 0)
            goto fail;
    }
    p->s.last_tick = p->s.last_fb_tick = p->s.end_at = -1;
    p->s.trip_tick = -1;
    int64_t first = node_restore(&p->n, &p->s, sizeof p->s, e);
    if (first < 0) {
        rc = (int)first;
        goto fail;
    }
    p->s.next = first;
    p->open = true;
    return 0;
fail:
    node_close(&p->n);
    return rc;
}

static int64_t cycle_ns(const struct ctlport *p)
{
    return p->n.horizon * p->n.period_ns;
}

static void over(struct ctlport *p)
{
    if (p->s.ended)
        return;
    int64_t end = shm_clock_end_tick(&p->n.clock);
    if (p->s.end_told && end < p->n.end_tick)
        p->s.ended = CTLPORT_END_CONTROLLER;
    else if (!shm_clock_stopped(&p->n.clock) && end <= p->s.next)
        p->s.ended = CTLPORT_END_TICKS;
    else
        p->s.ended = CTLPORT_END_STOPPED;
}

/* Realtime: the run is over by the clock's time, and the controller, which publishes
 * only at the frames its periods fall in, says it has finished the last tick, so
 * that the readers off the clock (logd) see every participant done; the end event of
 * the controller's word goes with it. Its done of an earlier tick never reached the
 * end: after asking for the end it commits nothing more (ctlport_begin), so logd
 * cannot finish before it has the event. */
static void finish_realtime(struct ctlport *p)
{
    int64_t end = shm_clock_end_tick(&p->n.clock);
    if (shm_clock_stopped(&p->n.clock) || end <= 0 || end == INT64_MAX)
        return;
    p->n.batch_first = p->n.batch_last = end - 1;
    if (p->s.end_told && end < p->n.end_tick)
        node_event(&p->n, end - 1, HIL_EV_END, true, (end - 1) / (double)p->n.frame_hz,
                   "the controller ended the run after tick %lld", (long long)(end - 1));
    p->s.last_tick = end - 1;
    node_commit(&p->n, &p->s, end - 1);
}

/* Realtime: where in the bench's servo cycle this period starts, and how regularly
 * the controller's periods come. */
static void measure(struct ctlport *p, int64_t now)
{
    struct ctlport_stats *st = &p->s.st;
    int64_t cyc = cycle_ns(p);
    st->cycle_ns = cyc;
    st->nominal_ns = p->period_ns;
    int64_t since = now - p->n.epoch_ns;
    double ph = (double)(since % cyc); /* before the epoch: negative, folded below */
    if (ph < 0)
        ph += (double)cyc;
    int bin = (int)(ph * CTLPORT_PHASE_BINS / (double)cyc);
    st->phase_cos += cos(2 * M_PI * ph / (double)cyc);
    st->phase_sin += sin(2 * M_PI * ph / (double)cyc);
    st->phase_hist[bin < 0 ? 0 : bin >= CTLPORT_PHASE_BINS ? CTLPORT_PHASE_BINS - 1 : bin]++;
    /* The phase unwrapped: periods counted at the controller's rate against the
     * bench's cycle grid, so a slow drift accumulates instead of wrapping. */
    if (st->periods) {
        int64_t gap = now - st->last_ns;
        if (gap > st->period_max_ns)
            st->period_max_ns = gap;
        if (p->period_ns > 0) {
            int64_t b = gap * 20 / p->period_ns;
            st->period_hist[b < 0 ? 0 : b >= CTLPORT_PERIOD_BINS ? CTLPORT_PERIOD_BINS - 1 : b]++;
        }
    } else {
        st->first_ns = now;
    }
    /* The drift: the time of this period against where a perfect clock of the
     * controller's nominal period would put it (the periods are counted, none is
     * skipped: LinuxCNC's thread catches up after a late one). */
    double t = (now - st->first_ns) * 1e-9;
    double off = (double)(now - st->first_ns) - (double)st->periods * (double)p->period_ns;
    st->phase_n += 1;
    st->phase_t += t;
    st->phase_p += off;
    st->phase_tt += t * t;
    st->phase_tp += t * off;
    st->last_ns = now;
    st->periods++;
}

/* The feedback of frame k - 1, every axis's. Returns 0, or (lockstep) the errors of
 * node_read: -ECANCELED (the run stopped), -EPROTO (a ring skipped the tick). */
static int read_fb(struct ctlport *p, struct ctlport_in *in, int64_t k)
{
    hil_fb_t fb[CTLPORT_MAX_AXES];
    int64_t t = -1;
    bool fresh = true;
    if (p->lockstep) {
        for (int a = 0; a < p->naxes; a++) {
            int rc = k > 0 ? node_read(&p->n, &p->enc[a], k - 1, &fb[a]) : NODE_NONE;
            if (rc < 0)
                return rc;
            fresh &= rc == NODE_FRESH;
        }
        if (fresh)
            t = k - 1;
    } else {
        /* The axes' lines are sampled by one iod at every frame: the first axis's tick
         * is the cycle's. */
        for (int a = 0; a < p->naxes; a++) {
            int64_t ta = -1;
            fresh &= node_read_latest(&p->n, &p->enc[a], &fb[a], &ta) == 0;
            if (a == 0)
                t = ta;
        }
        if (fresh) {
            if (t <= p->s.last_fb_tick)
                p->s.st.fb_stale++;
            /* The feedback of the cycle before this one is the frame before the cycle. */
            int64_t cyc_start = shm_clock_batch_start(&p->n.clock, k);
            if (t < cyc_start - (int64_t)p->n.horizon - 1)
                p->s.st.fb_late++;
        }
    }
    if (fresh) {
        memcpy(p->s.fb, fb, sizeof fb[0] * (size_t)p->naxes);
        p->s.last_fb_tick = t;
    }
    in->have_fb = p->s.last_fb_tick >= 0;
    in->fb_tick = p->s.last_fb_tick;
    for (int a = 0; a < p->naxes; a++) {
        in->ax[a].motor_counts = p->s.fb[a].motor_counts;
        in->ax[a].scale_counts = p->s.fb[a].scale_counts;
        in->ax[a].flags = p->s.fb[a].flags;
    }
    return 0;
}

int ctlport_begin(struct ctlport *p, int64_t period_ns, int64_t deadline_ns,
                  struct ctlport_in *in)
{
    memset(in, 0, sizeof *in);
    if (!p->open || p->s.ended)
        return CTLPORT_OVER;
    p->period_ns = period_ns;
    int64_t k;
    if (p->lockstep) {
        /* Every servo period of the controller is one servo cycle of the bench, so its
         * notion of time (a velocity is a difference over its period) is the bench's. */
        int64_t cyc = cycle_ns(p);
        if (period_ns > 0 && llabs(period_ns - cyc) > cyc / 1000)
            return -ERANGE;
        k = node_next_until(&p->n, p->s.next, deadline_ns);
        if (k == -ETIMEDOUT)
            return (int)k;
        if (k < 0) {
            over(p);
            return CTLPORT_OVER;
        }
        p->s.st.periods++;
    } else {
        if (shm_clock_released(&p->n.clock) >= 0 && !shm_clock_stopped(&p->n.clock)) {
            p->n.epoch_ns = shm_clock_epoch_ns(&p->n.clock);
            measure(p, hb_now_ns());
        }
        /* The end is asked for: the drive holds the last command, and nothing more is
         * committed, until the clock's thread has applied the end and released the
         * run's last batch. The end it applies is the end of the batch the request
         * fell in, so it can lie frames after the tick asked for: waiting for a frame
         * past the asked tick would wait for ever. */
        if (p->s.end_told) {
            int64_t end = shm_clock_end_tick(&p->n.clock);
            if (!shm_clock_stopped(&p->n.clock) && shm_clock_released(&p->n.clock) < end - 1)
                return CTLPORT_WAIT;
            p->s.next = end;
            finish_realtime(p);
            over(p);
            return CTLPORT_OVER;
        }
        k = node_next_due(&p->n, p->s.last_tick + 1);
        if (k == -EAGAIN) {
            if (p->s.st.exchanges)
                p->s.st.skipped++;
            return CTLPORT_WAIT;
        }
        if (k < 0) {
            p->s.next = shm_clock_end_tick(&p->n.clock);
            finish_realtime(p);
            over(p);
            return CTLPORT_OVER;
        }
    }
    p->first = k;
    p->last = p->n.batch_last;
    p->s.st.exchanges++;
    int rc = read_fb(p, in, k);
    if (rc == -ECANCELED) {
        over(p);
        return CTLPORT_OVER;
    }
    if (rc < 0)
        return rc;
    in->tick = k;
    in->bench_s = k / (double)p->n.frame_hz;
    return CTLPORT_RUN;
}

void ctlport_end(struct ctlport *p, const struct ctlport_out *o)
{
    struct ctlport_state *s = &p->s;
    /* Lockstep: the end goes in before anything of this batch is published, so whoever
     * reads this batch's data sees the new end (shm_clock_end_at); the head works on the
     * granted batch, so the call cannot fail. Realtime: a request, which the clock's
     * thread applies; finish_realtime records it. */
    if (s->end_at >= 0 && p->last >= s->end_at && !s->end_told) {
        int rc = shm_clock_end_at(&p->n.clock, p->last);
        if (rc == 0 && p->lockstep)
            node_event(&p->n, p->last, HIL_EV_END, true, p->last / (double)p->n.frame_hz,
                       "the controller ended the run after tick %lld", (long long)p->last);
        else if (rc < 0)
            node_event(&p->n, p->first, HIL_EV_INFO, true, (double)p->last,
                       "the clock refused the end after tick %lld", (long long)p->last);
        s->end_told = rc == 0;
    }
    if (o->enable != (bool)s->enabled)
        node_event(&p->n, p->first, HIL_EV_INFO, o->enable, o->ax[0].u_v, "%s the drive",
                   o->enable ? "the controller enables" : "the controller disables");
    /* LinuxCNC computes its following-error flag also while the drive is off (at start-up
     * the position jumps from 0 to the encoder's): a trip is one while it drove, or in
     * the period it took the drive off for it. */
    for (int a = 0; a < p->naxes && !s->tripped; a++)
        if (o->ax[a].tripped && (o->enable || s->enabled)) {
            s->tripped = 1;
            s->trip_tick = p->first;
            node_event(&p->n, p->first, HIL_EV_KILL, true, o->ax[a].fe_m, "%s",
                       o->trip_text ? o->trip_text : "the controller's following-error limit");
        }
    s->enabled = o->enable;
    for (int a = 0; a < p->naxes; a++) {
        hil_cmd_t dac = {.u_v = o->enable ? o->ax[a].u_v : 0, .enable = o->enable};
        hil_ctrl_t c = {.x_ref_m = o->ax[a].x_ref_m,
                        .v_ref_mps = o->ax[a].v_ref_mps,
                        .a_ref_mps2 = o->ax[a].a_ref_mps2,
                        .pos_fb_m = o->ax[a].pos_fb_m,
                        .vel_fb_mps = o->ax[a].vel_fb_mps,
                        .fe_m = o->ax[a].fe_m,
                        .u_v = dac.u_v,
                        .enabled = o->enable,
                        .killed = s->tripped};
        for (int64_t j = p->first; j <= p->last; j++) {
            dac.tick = c.tick = j;
            if (node_publish(&p->n, &p->dac[a], j, &dac) < 0 ||
                node_publish(&p->n, &p->ctrl[a], j, &c) < 0)
                break; /* stopped: the next begin says so */
        }
    }
    if (!p->lockstep) {
        /* Bench cycles that passed since the last command without one. */
        int64_t H = p->n.horizon;
        if (s->last_tick >= 0) {
            int64_t from = shm_clock_batch_start(&p->n.clock, s->last_tick);
            int64_t to = shm_clock_batch_start(&p->n.clock, p->first);
            int64_t gap = (to - from) / H;
            if (gap > 1)
                s->st.cycles_no_cmd += (uint64_t)(gap - 1);
            if (gap >= 1)
                s->st.cycles += (uint64_t)gap;
            else
                s->st.cmd_doubled++;
        } else {
            s->st.cycles++;
        }
    }
    s->last_tick = p->last;
    s->next = p->last + 1;
    /* Realtime, the period that asked for the end: its data are out, its commit is
     * finish_realtime's (at the run's last tick, with the end event). */
    if (!p->lockstep && s->end_told)
        return;
    node_commit(&p->n, s, p->last);
}

void ctlport_request_end(struct ctlport *p, double tail_s, const char *why)
{
    if (p->s.end_at >= 0 || p->s.ended)
        return;
    int64_t base = p->s.last_tick >= 0 ? p->s.last_tick : 0;
    int64_t tail = (int64_t)llround((tail_s > 0 ? tail_s : 0) * p->n.frame_hz);
    p->s.end_at = base + tail;
    node_event(&p->n, base, HIL_EV_INFO, true, tail_s, "%s; the run ends %.3f s later",
               why && why[0] ? why : "the controller's program ended", tail_s);
}

enum ctlport_end_why ctlport_ended(const struct ctlport *p)
{
    return (enum ctlport_end_why)p->s.ended;
}

double ctlport_bench_s(const struct ctlport *p)
{
    return p->s.last_tick >= 0 ? p->s.last_tick / (double)p->n.frame_hz : 0;
}

void ctlport_close(struct ctlport *p)
{
    if (!p->open)
        return;
    node_close(&p->n);
    p->open = false;
}

int ctlport_peek(const char *instance, const char *name, struct ctlport_state *out,
                 struct hb_err *e)
{
    return node_peek_state(instance, name, out, sizeof *out, e);
}

static double pct(const uint64_t *h, int nb, double q, double width)
{
    uint64_t n = 0;
    for (int i = 0; i < nb; i++)
        n += h[i];
    if (!n)
        return NAN;
    uint64_t want = (uint64_t)ceil(q * (double)n), acc = 0;
    for (int i = 0; i < nb; i++) {
        acc += h[i];
        if (acc >= want)
            return (i + 0.5) * width;
    }
    return (nb - 0.5) * width;
}

void ctlport_figures_of(const struct ctlport_stats *st, struct ctlport_figures *f)
{
    double cyc_us = st->cycle_ns / 1e3, nom_us = st->nominal_ns / 1e3;
    double w = cyc_us / CTLPORT_PHASE_BINS;
    f->phase_mean_us = f->phase_dev_p50_us = f->phase_dev_p99_us = NAN;
    if (st->phase_cos != 0 || st->phase_sin != 0) {
        double mean = atan2(st->phase_sin, st->phase_cos) / (2 * M_PI) * cyc_us;
        if (mean < 0)
            mean += cyc_us;
        f->phase_mean_us = mean;
        /* The wrapped distance of each bin's centre from the mean, binned again. */
        uint64_t dev[CTLPORT_PHASE_BINS] = {0};
        for (int b = 0; b < CTLPORT_PHASE_BINS; b++) {
            double d = fabs((b + 0.5) * w - mean);
            if (d > cyc_us / 2)
                d = cyc_us - d;
            int i = (int)(d / w);
            dev[i < CTLPORT_PHASE_BINS ? i : CTLPORT_PHASE_BINS - 1] += st->phase_hist[b];
        }
        f->phase_dev_p50_us = pct(dev, CTLPORT_PHASE_BINS, 0.5, w);
        f->phase_dev_p99_us = pct(dev, CTLPORT_PHASE_BINS, 0.99, w);
    }
    double n = st->phase_n, den = n * st->phase_tt - st->phase_t * st->phase_t;
    /* Least squares: the offset [ns] against time [s]: ns per s is ppb. */
    f->drift_ppm = n > 2 && den > 0 ? (n * st->phase_tp - st->phase_t * st->phase_p) / den / 1e3
                                    : NAN;
    f->period_p99_us = pct(st->period_hist, CTLPORT_PERIOD_BINS, 0.99, nom_us / 20);
    f->period_max_us = st->periods > 1 ? st->period_max_ns / 1e3 : NAN;
    f->cycles_no_cmd_share = st->cycles ? (double)st->cycles_no_cmd / (double)st->cycles : NAN;
    f->fb_late_share = st->exchanges ? (double)st->fb_late / (double)st->exchanges : NAN;
    f->fb_stale_share = st->exchanges ? (double)st->fb_stale / (double)st->exchanges : NAN;
}
