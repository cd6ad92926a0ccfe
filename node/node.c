#include "node/node.h"

#include <errno.h>
#include <stdarg.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "common/timeutil.h"

/* The node's part of the checkpoint, followed by the daemon's state. */
struct node_ck {
    int64_t tick;
    uint64_t ev_head;
    uint64_t out_head[NODE_MAX_IO];
    uint64_t in_cursor[NODE_MAX_IO];
    uint64_t late_inputs;
    uint64_t overruns;
    int64_t last_overrun_event;
};

/* Waits are cut into chunks so that a stopped clock or a signal is noticed and the
 * heartbeat stays fresh while a node waits for a slow or restarting neighbour. */
#define CHUNK_NS 20000000

/* A crash point of a tick in first .. last (one tick, or a batch at the checkpoint). */
static void maybe_crash(const struct node *n, int point, int64_t first, int64_t last)
{
    if (n->crash_at == point && n->crash_tick >= first && n->crash_tick <= last)
        raise(SIGKILL);
}

static void parse_crash(struct node *n)
{
    const char *v = getenv("HIL_CRASH");
    char who[32], where[16];
    long long tick;
    if (!v || sscanf(v, "%31[^:]:%15[^:]:%lld", who, where, &tick) != 3 || strcmp(who, n->name))
        return;
    n->crash_tick = tick;
    n->crash_at = !strcmp(where, "read")      ? NODE_CRASH_READ
                  : !strcmp(where, "publish") ? NODE_CRASH_PUBLISH
                  : !strcmp(where, "ckpt")    ? NODE_CRASH_CKPT
                                              : NODE_CRASH_NONE;
}

static bool stopped(const struct node *n)
{
    return (n->stop && *n->stop) || shm_clock_stopped(&n->clock);
}

static int attach_ring(struct node *n, struct shm_ring *r, const char *ring,
                       const struct topo_ring **tp, struct hb_err *e)
{
    const struct topo_ring *t = topo_ring_by_name(ring);
    if (!t)
        return hb_err_set(e, -EINVAL, "%s: no ring called '%s' in the topology", n->name, ring);
    char nm[SHM_NAME_MAX];
    int rc = shm_name(nm, sizeof nm, n->instance, ring, e);
    if (rc < 0)
        return rc;
    struct shm_ring_spec sp = {(uint32_t)topo_slot_size(t->kind), t->capacity};
    rc = shm_ring_attach(r, nm, &sp, e);
    if (rc < 0)
        return rc;
    *tp = t;
    return 0;
}

int node_open(struct node *n, const char *name, const char *instance,
              const volatile sig_atomic_t *stop, struct hb_err *e)
{
    memset(n, 0, sizeof *n);
    snprintf(n->name, sizeof n->name, "%s", name);
    snprintf(n->instance, sizeof n->instance, "%s", instance);
    n->stop = stop;
    n->wait = (struct shm_wait)SHM_WAIT_DEFAULT;
    n->wait.stop = stop;
    n->done = -1;
    parse_crash(n);
    char nm[SHM_NAME_MAX];
    int rc = shm_name(nm, sizeof nm, instance, "clock", e);
    if (rc < 0)
        return rc;
    rc = shm_clock_attach(&n->clock, nm, e);
    if (rc < 0)
        return rc;
    struct shm_clock_fixed fx;
    shm_clock_fixed_of(&n->clock, &fx);
    n->lockstep = fx.mode == SHM_CLOCK_LOCKSTEP;
    n->frame_hz = fx.frame_hz;
    n->plant_hz = fx.plant_hz;
    n->period_ns = shm_clock_period_ns(&n->clock);
    n->end_tick = fx.end_tick;
    n->horizon = shm_clock_horizon(&n->clock);
    n->batch_first = n->batch_last = -1;
    int64_t j = shm_clock_join(&n->clock, name, &n->part, e);
    if (j < -1) {
        shm_clock_close(&n->clock);
        return (int)j;
    }
    char evname[32];
    snprintf(evname, sizeof evname, "ev.%s", name);
    rc = node_output(n, &n->ev, evname, e);
    if (rc < 0) {
        shm_clock_close(&n->clock);
        return rc;
    }
    n->nout = 0; /* the event ring is kept apart from the data outputs */
    if (n->horizon > 1 && !(n->evq = calloc(NODE_EVQ_MAX, sizeof *n->evq))) {
        shm_clock_close(&n->clock);
        return hb_err_set(e, -ENOMEM, "%s: out of memory", name);
    }
    return 0;
}

void node_set_head(struct node *n, bool head)
{
    n->head = head;
}

void node_set_wait(struct node *n, enum shm_wait_kind kind, int64_t spin_ns)
{
    n->wait.kind = kind;
    n->wait.spin_ns = spin_ns;
}

int node_input(struct node *n, struct node_in *in, const char *ring, struct hb_err *e)
{
    memset(in, 0, sizeof *in);
    if (n->nin == NODE_MAX_IO)
        return hb_err_set(e, -ENOSPC, "%s: too many inputs", n->name);
    int rc = attach_ring(n, &in->ring, ring, &in->t, e);
    if (rc < 0)
        return rc;
    if (hil_msg_types[in->t->kind].size > sizeof in->last)
        return hb_err_set(e, -EINVAL, "%s: message of %s too large", n->name, ring);
    rc = shm_ring_consumer_open(&in->c, &in->ring, n->name, SHM_RING_READER, e);
    if (rc < 0) {
        shm_ring_close(&in->ring);
        return rc;
    }
    in->last_tick = -1;
    n->in[n->nin++] = in;
    return 0;
}

int node_output(struct node *n, struct node_out *out, const char *ring, struct hb_err *e)
{
    memset(out, 0, sizeof *out);
    if (n->nout == NODE_MAX_IO)
        return hb_err_set(e, -ENOSPC, "%s: too many outputs", n->name);
    int rc = attach_ring(n, &out->ring, ring, &out->t, e);
    if (rc < 0)
        return rc;
    rc = shm_ring_producer_claim(&out->ring, e);
    if (rc < 0) {
        shm_ring_close(&out->ring);
        return rc;
    }
    n->out[n->nout++] = out;
    return 0;
}

static uint64_t skip_of(const struct shm_ring *r, uint64_t saved)
{
    uint64_t h = shm_ring_head(r);
    return h > saved ? h - saved : 0;
}

int64_t node_restore(struct node *n, void *state, uint32_t user_size, struct hb_err *e)
{
    char nm[SHM_NAME_MAX], what[48];
    snprintf(what, sizeof what, "ckpt.%s", n->name);
    int rc = shm_name(nm, sizeof nm, n->instance, what, e);
    if (rc < 0)
        return rc;
    n->user_size = user_size;
    uint32_t size = (uint32_t)sizeof(struct node_ck) + user_size;
    rc = shm_ckpt_open(&n->ckpt, nm, size, shm_clock_run_id(&n->clock), e);
    if (rc < 0)
        return rc;
    n->ckbuf = calloc(1, size);
    if (!n->ckbuf)
        return hb_err_set(e, -ENOMEM, "%s: out of memory", n->name);
    int64_t tick;
    int64_t first = 0;
    int got = rc == 1 ? shm_ckpt_restore(&n->ckpt, n->ckbuf, &tick, e) : 0;
    if (got < 0)
        return got;
    if (got == 1 && !(tick >= 0 && tick < n->end_tick))
        return hb_err_set(
            e, -EPROTO,
            "%s: corrupt checkpoint: it holds tick %lld, outside this run's 0 .. "
            "%lld",
            n->name, (long long)tick, (long long)n->end_tick - 1);
    if (got == 1) {
        struct node_ck *ck = (struct node_ck *)n->ckbuf;
        memcpy(state, n->ckbuf + sizeof *ck, user_size);
        n->done = tick;
        n->late_inputs = ck->late_inputs;
        n->overruns = ck->overruns;
        n->restarted = true;
        first = tick + 1;
        /* Publications of the tick that was cut short are in the rings already. */
        n->ev.skip = skip_of(&n->ev.ring, ck->ev_head);
        for (int i = 0; i < n->nout; i++)
            n->out[i]->skip = skip_of(&n->out[i]->ring, ck->out_head[i]);
        for (int i = 0; i < n->nin; i++) {
            shm_ring_seek(&n->in[i]->c, ck->in_cursor[i]);
            shm_ring_commit(&n->in[i]->c);
        }
        /* Killed between the checkpoint and telling the clock. */
        if (shm_clock_part_done(&n->clock, n->part) < tick)
            shm_clock_done(&n->clock, n->part, tick);
    }
    if (!n->lockstep) {
        /* Realtime: what was missed is gone; start at the present. */
        int64_t rel = shm_clock_released(&n->clock);
        if (rel > first) {
            first = rel;
            for (int i = 0; i < n->nout; i++)
                n->out[i]->skip = 0;
            n->ev.skip = 0;
            for (int i = 0; i < n->nin; i++) {
                shm_ring_seek(&n->in[i]->c, shm_ring_head(&n->in[i]->ring));
                shm_ring_commit(&n->in[i]->c);
            }
        }
    }
    if (n->restarted) {
        /* Bypasses the skip count: this event is new. */
        char text[96];
        snprintf(text, sizeof text, "resumed from its checkpoint after tick %lld",
                 (long long)n->done);
        hil_event_t ev = hil_event_make(first, HIL_EV_RESUMED, true, getpid(), n->name, text);
        shm_ring_publish_force(&n->ev.ring, first, &ev);
    }
    n->epoch_ns = shm_clock_epoch_ns(&n->clock);
    return first;
}

static int64_t begin_batch(struct node *n, int64_t k)
{
    n->batch_first = k;
    n->batch_last = shm_clock_batch_end(&n->clock, k);
    /* One wake-up per output per batch: at its last frame (publish) or the commit. */
    if (n->batch_last > k)
        for (int i = 0; i < n->nout; i++)
            shm_ring_hold_wakes(&n->out[i]->ring, true);
    return k;
}

static void release_wakes(struct node *n)
{
    for (int i = 0; i < n->nout; i++)
        shm_ring_hold_wakes(&n->out[i]->ring, false);
}

int64_t node_next(struct node *n, int64_t k)
{
    int64_t r = node_next_until(n, k, SHM_DEADLINE_NONE);
    return r < 0 ? -1 : r;
}

int64_t node_next_until(struct node *n, int64_t k, int64_t deadline_ns)
{
    /* The controller may have ended the run early (shm_clock_end_at): it did so before
     * it published anything of the last batch, so a stage that has read its inputs of
     * that batch sees the new end here. */
    if (k >= shm_clock_end_tick(&n->clock) || stopped(n))
        return -ECANCELED;
    if (!n->head) {
        /* Lockstep: the inputs of tick k pace us. Realtime: tick k must also be due
         * (before the start, or ahead of time, an input deadline would be meaningless);
         * on the hot path it is released already and this is one load. */
        if (!n->lockstep) {
            int rc = shm_clock_wait(&n->clock, n->part, k, &n->wait, deadline_ns);
            if (rc < 0)
                return rc == -ETIMEDOUT ? rc : -ECANCELED;
            n->epoch_ns = shm_clock_epoch_ns(&n->clock);
        }
        return begin_batch(n, k);
    }
    /* The head waits for its whole batch to be granted. */
    int rc = shm_clock_wait(&n->clock, n->part, shm_clock_batch_end(&n->clock, k), &n->wait,
                            deadline_ns);
    if (rc < 0)
        return rc == -ETIMEDOUT ? rc : -ECANCELED;
    n->epoch_ns = shm_clock_epoch_ns(&n->clock);
    if (!n->lockstep) {
        /* Behind: skip to the batch that is due now. */
        int64_t now = shm_clock_batch_start(&n->clock, shm_clock_released(&n->clock));
        if (now > k) {
            n->overruns += (uint64_t)(now - k);
            k = now;
        }
    }
    return begin_batch(n, k);
}

int64_t node_next_due(struct node *n, int64_t k)
{
    if (k >= shm_clock_end_tick(&n->clock) || stopped(n))
        return -ECANCELED;
    int64_t rel = shm_clock_released(&n->clock);
    if (rel < 0)
        return -EAGAIN;
    n->epoch_ns = shm_clock_epoch_ns(&n->clock);
    /* The frame due now by the clock's own time, not the released tick: the batch is
     * released at its first frame's due time, and a command that comes later in the
     * cycle belongs to the frame it arrives in. */
    int64_t now = (hb_now_ns() - n->epoch_ns) / n->period_ns;
    if (now > rel)
        now = rel; /* never ahead of the clock */
    if (now < k)
        return -EAGAIN;
    n->batch_first = n->batch_last = now;
    return now;
}

static void keep(struct node_in *in, const void *msg, int64_t tick)
{
    memcpy(in->last, msg, hil_msg_types[in->t->kind].size);
    in->have_last = true;
    in->last_tick = tick;
}

int node_read(struct node *n, struct node_in *in, int64_t k, void *msg)
{
    uint8_t buf[256];
    size_t size = hil_msg_types[in->t->kind].size;
    /* Realtime: an input may come until its batch is due to be finished. */
    int64_t last = k > n->batch_last ? k : n->batch_last;
    int64_t deadline = n->lockstep ? SHM_DEADLINE_NONE : n->epoch_ns + (last + 1) * n->period_ns;
    for (;;) {
        int64_t t;
        int pr;
        while ((pr = shm_ring_peek_tick(&in->c, &t)) == 0) {
            if (t > k) {
                if (n->lockstep) {
                    snprintf(n->err, sizeof n->err,
                             "ring %s skipped tick %lld: its next sample is of tick %lld (its "
                             "producer is broken, or the ring was written by another process)",
                             in->t->name, (long long)k, (long long)t);
                    return -EPROTO;
                }
                break; /* we are behind; keep it for a later tick */
            }
            if ((pr = shm_ring_read(&in->c, &t, buf, NULL)) < 0)
                break;
            keep(in, buf, t);
            if (t == k) {
                memcpy(msg, buf, size);
                maybe_crash(n, NODE_CRASH_READ, k, k);
                return 0;
            }
            /* t < k: realtime leftovers (or a duplicate after a restart). */
        }
        /* Waiting would not end: the wait sees a written slot that never reads. */
        if (pr == -EPROTO) {
            snprintf(n->err, sizeof n->err,
                     "ring %s is corrupt: a slot claims a sample beyond what its producer "
                     "published (written by another process?)",
                     in->t->name);
            return -EPROTO;
        }
        if (stopped(n))
            return -ECANCELED;
        int64_t now = hb_now_ns();
        if (now >= deadline)
            break;
        int64_t until = now + CHUNK_NS < deadline ? now + CHUNK_NS : deadline;
        int rc = shm_ring_wait(&in->c, &n->wait, until);
        if (rc == -ECANCELED)
            return rc;
        if (rc == -ETIMEDOUT)
            shm_clock_beat(&n->clock, n->part);
    }
    n->late_inputs++;
    if (!in->have_last)
        return NODE_NONE;
    memcpy(msg, in->last, size);
    return NODE_HELD;
}

int node_read_latest(struct node *n, struct node_in *in, void *msg, int64_t *tick)
{
    (void)n;
    uint8_t buf[256];
    int64_t t;
    while (shm_ring_read(&in->c, &t, buf, NULL) == 0)
        keep(in, buf, t);
    if (!in->have_last)
        return -EAGAIN;
    memcpy(msg, in->last, hil_msg_types[in->t->kind].size);
    *tick = in->last_tick;
    return 0;
}

static int publish(struct node *n, struct node_out *out, int64_t k, const void *msg)
{
    if (out->skip) {
        out->skip--;
        return 0;
    }
    if (!n->lockstep) {
        shm_ring_publish_force(&out->ring, k, msg);
        maybe_crash(n, NODE_CRASH_PUBLISH, k, k);
        return 0;
    }
    for (;;) {
        int rc = shm_ring_publish(&out->ring, k, msg, &n->wait, hb_now_ns() + CHUNK_NS);
        if (rc == 0) {
            maybe_crash(n, NODE_CRASH_PUBLISH, k, k);
            return 0;
        }
        if (rc == -ECANCELED || stopped(n))
            return -ECANCELED;
        shm_clock_beat(&n->clock, n->part);
    }
}

int node_publish(struct node *n, struct node_out *out, int64_t k, const void *msg)
{
    int rc = publish(n, out, k, msg);
    if (k >= n->batch_last)
        shm_ring_hold_wakes(&out->ring, false);
    return rc;
}

/* Events of a batch wait here until its commit and then go out in tick order, as
 * in a run one frame at a time: a stage that works its batch path by path (iod's
 * command path for every frame, then its feedback path) raises them out of order. */
static void flush_events(struct node *n)
{
    for (int i = 0; i < n->nevq; i++)
        publish(n, &n->ev, n->evq[i].tick, &n->evq[i]);
    n->nevq = 0;
}

static void queue_event(struct node *n, const hil_event_t *ev)
{
    if (n->nevq == NODE_EVQ_MAX)
        flush_events(n); /* a storm of events: order within the batch is lost */
    int i = n->nevq++;
    while (i > 0 && n->evq[i - 1].tick > ev->tick) {
        n->evq[i] = n->evq[i - 1];
        i--;
    }
    n->evq[i] = *ev;
}

void node_event(struct node *n, int64_t k, int code, bool on, double value, const char *fmt,
                ...)
{
    char text[sizeof(((hil_event_t *)0)->text)];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    hil_event_t ev = hil_event_make(k, code, on, value, n->name, text);
    if (n->horizon > 1)
        queue_event(n, &ev);
    else
        publish(n, &n->ev, k, &ev);
}

void node_commit(struct node *n, const void *state, int64_t k)
{
    if (!n->lockstep) {
        /* Realtime: the clock judges lateness; say so in the log now and then. */
        int64_t deadline = n->epoch_ns + (k + 1) * n->period_ns;
        if (hb_now_ns() > deadline) {
            n->overruns++;
            struct node_ck *ck = (struct node_ck *)n->ckbuf;
            if (n->overruns == 1 || k - ck->last_overrun_event >= (int64_t)n->frame_hz) {
                node_event(n, k, HIL_EV_OVERRUN, true, (double)n->overruns,
                           "%llu ticks finished late so far",
                           (unsigned long long)n->overruns);
                ck->last_overrun_event = k;
            }
        }
    }
    flush_events(n);
    release_wakes(n);
    struct node_ck *ck = (struct node_ck *)n->ckbuf;
    ck->tick = k;
    ck->ev_head = shm_ring_head(&n->ev.ring);
    for (int i = 0; i < n->nout; i++)
        ck->out_head[i] = shm_ring_head(&n->out[i]->ring);
    for (int i = 0; i < n->nin; i++)
        ck->in_cursor[i] = n->in[i]->c.cursor;
    ck->late_inputs = n->late_inputs;
    ck->overruns = n->overruns;
    memcpy(n->ckbuf + sizeof *ck, state, n->user_size);
    shm_ckpt_commit(&n->ckpt, n->ckbuf, k);
    maybe_crash(n, NODE_CRASH_CKPT, n->batch_first, k); /* the crash tick's batch is stored */
    for (int i = 0; i < n->nin; i++)
        shm_ring_commit(&n->in[i]->c);
    shm_clock_done(&n->clock, n->part, k);
    n->done = k;
}

int node_peek_state(const char *instance, const char *name, void *state, uint32_t user_size,
                    struct hb_err *e)
{
    char nm[SHM_NAME_MAX], what[64], cl[SHM_NAME_MAX];
    snprintf(what, sizeof what, "ckpt.%s", name);
    int rc = shm_name(nm, sizeof nm, instance, what, e);
    if (rc < 0 || (rc = shm_name(cl, sizeof cl, instance, "clock", e)) < 0)
        return rc;
    struct shm_clock c;
    if ((rc = shm_clock_attach(&c, cl, e)) < 0)
        return rc;
    uint64_t run = shm_clock_run_id(&c);
    shm_clock_close(&c);
    uint32_t size = (uint32_t)sizeof(struct node_ck) + user_size;
    uint8_t *buf = malloc(size);
    if (!buf)
        return hb_err_set(e, -ENOMEM, "out of memory");
    int64_t tick;
    rc = shm_ckpt_peek(nm, size, run, buf, &tick, e);
    if (rc == 1)
        memcpy(state, buf + sizeof(struct node_ck), user_size);
    free(buf);
    return rc;
}

void *node_scratch(struct node *n, const char *name, uint32_t size, struct hb_err *e)
{
    if (n->nscratch == NODE_MAX_SCRATCH) {
        hb_err_set(e, -ENOSPC, "%s: too many scratch areas", n->name);
        return NULL;
    }
    char nm[SHM_NAME_MAX], what[64];
    snprintf(what, sizeof what, "scratch.%s.%s", n->name, name);
    if (shm_name(nm, sizeof nm, n->instance, what, e) < 0)
        return NULL;
    struct shm_ckpt *k = &n->scratch[n->nscratch];
    if (shm_ckpt_open(k, nm, size, shm_clock_run_id(&n->clock), e) < 0)
        return NULL;
    n->nscratch++;
    return shm_ckpt_raw(k);
}

void node_close(struct node *n)
{
    for (int i = 0; i < n->nscratch; i++)
        shm_ckpt_close(&n->scratch[i]);
    for (int i = 0; i < n->nin; i++)
        shm_ring_close(&n->in[i]->ring);
    for (int i = 0; i < n->nout; i++)
        shm_ring_close(&n->out[i]->ring);
    shm_ring_close(&n->ev.ring);
    if (n->ckpt.h)
        shm_ckpt_close(&n->ckpt);
    free(n->ckbuf);
    n->ckbuf = NULL;
    free(n->evq);
    n->evq = NULL;
    shm_clock_close(&n->clock);
}
