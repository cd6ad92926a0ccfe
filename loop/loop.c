#include "loop/loop.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ctrld/stage.h"
#include "faultd/stage.h"
#include "iod/stage.h"
#include "node/topo.h"
#include "plantd/stage.h"

/* The stages' rings, in memory: each keeps its last samples in stage_slots
 * (node/stage.h), tick k in slot k & mask. Every input of a batch is published earlier
 * in the chain's order, or (ctrld's encoder input) in the batch before, so a ring
 * needs the slots of one batch and one more. stage_read and stage_publish copy the
 * slots themselves; the ops below are what they fall back to (stage_read_latest,
 * which lockstep never calls). */
#define MAX_RINGS 32 /* 7 a bench axis, and the observer's */

struct bus_ring {
    char name[TOPO_NAME_MAX]; /* as the stages name it: "drive", "y.drive" */
    size_t size;
    struct stage_slot *slot; /* mask + 1 of them */
};

/* The events of a batch, kept until its frames are handed to the hooks in tick order
 * (as a frame at a time would raise them). */
struct evbuf {
    hil_event_t *ev;
    size_t n, cap;
    bool failed; /* no memory to keep one: loop_run fails */
};

struct bus {
    struct bus_ring r[MAX_RINGS];
    int n;
    uint32_t mask;
    struct evbuf evq;
};

struct mio {
    struct stage_io io; /* first: the stage's io is the mio */
    struct bus *bus;
    int ring[STAGE_MAX_PORTS];
    int nport;
    void *scratch[SCEN_MAX_AXES + 1]; /* faultd: each axis's delay line, its command log */
    int nscratch;
};

static struct mio *mio_of(struct stage_io *io)
{
    return (struct mio *)io;
}

static int port(struct stage_io *io, const char *name, struct hb_err *e)
{
    struct mio *m = mio_of(io);
    struct bus *b = m->bus;
    const struct topo_ring *t = topo_ring_by_name(name);
    if (!t)
        return hb_err_set(e, -EINVAL, "%s: no ring called '%s' in the topology", io->name, name);
    if (m->nport == STAGE_MAX_PORTS)
        return hb_err_set(e, -ENOSPC, "%s: more than %d ports", io->name, STAGE_MAX_PORTS);
    int i = 0;
    while (i < b->n && strcmp(b->r[i].name, name))
        i++;
    if (i == b->n) {
        if (b->n == MAX_RINGS)
            return hb_err_set(e, -ENOSPC, "loop: more than %d rings", MAX_RINGS);
        size_t size = hil_msg_types[t->kind].size;
        if (size > STAGE_SLOT_BYTES)
            return hb_err_set(e, -EINVAL, "loop: %s's messages (%zu bytes) beyond a slot (%d)",
                               name, size, STAGE_SLOT_BYTES);
        struct stage_slot *slot = calloc((size_t)b->mask + 1, sizeof *slot);
        if (!slot)
            return hb_err_set(e, -ENOMEM, "loop: out of memory");
        for (uint32_t j = 0; j <= b->mask; j++)
            slot[j].tick = INT64_MIN;
        struct bus_ring *r = &b->r[b->n++];
        snprintf(r->name, sizeof r->name, "%s", name);
        r->size = size;
        r->slot = slot;
    }
    m->ring[m->nport] = i;
    io->slots[m->nport] = b->r[i].slot;
    io->slot_mask = b->mask;
    return m->nport++;
}

static struct stage_slot *slot_of(struct stage_io *io, int p, int64_t k)
{
    struct mio *m = mio_of(io);
    return &m->bus->r[m->ring[p]].slot[k & m->bus->mask];
}

static size_t size_of(struct stage_io *io, int p)
{
    struct mio *m = mio_of(io);
    return m->bus->r[m->ring[p]].size;
}

static int m_read(struct stage_io *io, int p, int64_t k, void *msg)
{
    const struct stage_slot *s = slot_of(io, p, k);
    if (k < 0 || s->tick != k)
        return -EPROTO; /* a stage read what the chain had not made: a wiring bug */
    memcpy(msg, s->msg, size_of(io, p));
    return NODE_FRESH;
}

static int m_read_latest(struct stage_io *io, int p, void *msg, int64_t *tick)
{
    /* The newest is the one of the highest tick among the slots. */
    struct mio *m = mio_of(io);
    const struct bus_ring *r = &m->bus->r[m->ring[p]];
    const struct stage_slot *best = NULL;
    for (uint32_t j = 0; j <= m->bus->mask; j++)
        if (r->slot[j].tick != INT64_MIN && (!best || r->slot[j].tick > best->tick))
            best = &r->slot[j];
    if (!best)
        return -EAGAIN;
    memcpy(msg, best->msg, r->size);
    *tick = best->tick;
    return 0;
}

static int m_publish(struct stage_io *io, int p, int64_t k, const void *msg)
{
    struct stage_slot *s = slot_of(io, p, k);
    memcpy(s->msg, msg, size_of(io, p));
    s->tick = k;
    return 0;
}

static void m_event(struct stage_io *io, int64_t k, int code, bool on, double value,
                    const char *text)
{
    struct evbuf *q = &mio_of(io)->bus->evq;
    if (q->n == q->cap) {
        size_t cap = q->cap ? 2 * q->cap : 256;
        hil_event_t *ev = realloc(q->ev, cap * sizeof *ev);
        if (!ev) {
            q->failed = true;
            return;
        }
        q->ev = ev, q->cap = cap;
    }
    q->ev[q->n++] = hil_event_make(k, code, on, value, io->name, text);
}

static void *m_scratch(struct stage_io *io, const char *name, uint32_t size, struct hb_err *e)
{
    struct mio *m = mio_of(io);
    void *p = m->nscratch < SCEN_MAX_AXES + 1 ? calloc(1, size) : NULL;
    if (!p)
        hb_err_set(e, -ENOMEM, "%s: no memory for %s", io->name, name);
    else
        m->scratch[m->nscratch++] = p;
    return p;
}

static const struct stage_io_ops mio_ops = {port,      port,    m_read,   m_read_latest,
                                            m_publish, m_event, m_scratch};

/* The stages: the plant's once per axis (PLANT + a). */
enum { CTRL, IOD, FAULT, PLANT, NSTAGES = PLANT + SCEN_MAX_AXES };

struct loop {
    struct bus bus;
    int nst; /* PLANT + the scenario's axes */
    struct mio io[NSTAGES];
    struct mio obs; /* the frame hook's view of the rings, as logd's */
    struct stage st[NSTAGES];
    struct ctrl_stage ctrl;
    struct iod_stage iod;
    struct fault_stage fault;
    struct plant_stage plant[SCEN_MAX_AXES];
    char plant_name[SCEN_MAX_AXES][TOPO_NAME_MAX];
    int naxes;
    int cmd, drive, fb; /* ports of obs: the first axis's */
    int state[SCEN_MAX_AXES], ctrl_msg[SCEN_MAX_AXES];
};

/* The message of tick k of an observed ring, in its slot: the hook reads it there,
 * before the next batch publishes. */
static const void *message(struct loop *L, int port, int64_t k)
{
    return L->obs.io.slots[port][k & L->bus.mask].msg;
}

/* Every axis's plant, one after the other (the daemons run them in parallel). */
static int plants(struct loop *L, int64_t first, int64_t last, int *failed)
{
    for (int a = PLANT; a < L->nst; a++) {
        int rc = L->st[a].ops->path[0](L->st[a].self, &L->io[a].io, first, last);
        if (rc < 0) {
            *failed = a;
            return rc;
        }
    }
    return 0;
}

/* The chain of a batch, path by path in the hot path's order (docs/architecture.md,
 * "One tick"): each path works the whole batch, as the daemons do with the lookahead.
 * One call site a path, so that each indirect call always goes to the same place. */
static int run_batch(struct loop *L, int64_t first, int64_t last, struct hb_err *e)
{
    struct stage *st = L->st;
    int rc, i;
    if ((rc = st[i = CTRL].ops->path[0](st[CTRL].self, &L->io[CTRL].io, first, last)) < 0 ||
        (rc = st[i = IOD].ops->path[0](st[IOD].self, &L->io[IOD].io, first, last)) < 0 ||
        (rc = st[i = FAULT].ops->path[0](st[FAULT].self, &L->io[FAULT].io, first, last)) < 0 ||
        (rc = plants(L, first, last, &i)) < 0 ||
        (rc = st[i = FAULT].ops->path[1](st[FAULT].self, &L->io[FAULT].io, first, last)) < 0 ||
        (rc = st[i = IOD].ops->path[1](st[IOD].self, &L->io[IOD].io, first, last)) < 0)
        return hb_err_set(e, rc, "loop: %s failed in ticks %lld .. %lld", L->io[i].io.name,
                           (long long)first, (long long)last);
    return 0;
}

static int by_tick(const void *a, const void *b)
{
    const hil_event_t *x = a, *y = b;
    if (x->tick != y->tick)
        return x->tick < y->tick ? -1 : 1;
    return x < y ? -1 : x > y; /* stable: the chain's order within a tick */
}

/* Hands frames first .. last and their events to the hooks, tick by tick: a tick's
 * events, then its frame. Returns the frames handed over before a frame hook asked to
 * stop (that frame included), or last - first + 1. */
static int64_t hand_over(struct loop *L, const struct loop_hooks *h, int64_t first,
                         int64_t last)
{
    struct evbuf *q = &L->bus.evq;
    if (q->n > 1 && last > first)
        qsort(q->ev, q->n, sizeof *q->ev, by_tick);
    size_t e = 0;
    int64_t k = first;
    for (; k <= last; k++) {
        for (; e < q->n && q->ev[e].tick <= k; e++)
            if (h->event)
                h->event(h->arg, &q->ev[e]);
        if (h->frame) {
            struct loop_frame fr = {.cmd = message(L, L->cmd, k),
                                    .drive = message(L, L->drive, k),
                                    .state = message(L, L->state[0], k),
                                    .fb = message(L, L->fb, k),
                                    .ctrl = message(L, L->ctrl_msg[0], k),
                                    .naxes = L->naxes};
            for (int a = 0; a < L->naxes; a++) {
                fr.axis_state[a] = message(L, L->state[a], k);
                fr.axis_ctrl[a] = message(L, L->ctrl_msg[a], k);
            }
            if (h->frame(h->arg, &fr)) {
                k++;
                break;
            }
        }
    }
    q->n = 0;
    return k - first;
}

int64_t loop_run(const struct scenario *s, const struct loop_hooks *h, struct hb_err *e)
{
    struct loop *L = calloc(1, sizeof *L);
    if (!L)
        return hb_err_set(e, -ENOMEM, "out of memory");
    /* A batch is what the bench's clock grants with the lookahead (shm/clock.h,
     * "Batches"): tick 0 alone, then 1 .. H-1, then every aligned H ticks. */
    const uint32_t H = scenario_horizon(s, NULL);
    uint32_t slots = 2;
    while (slots < H + 1)
        slots *= 2;
    L->bus.mask = slots - 1;
    L->ctrl.drv = &ctrl_driver_shmwire;
    L->iod.drv = &iod_driver_shmwire;
    L->st[CTRL] = (struct stage){&ctrl_stage_ops, &L->ctrl, NULL, 0, NULL};
    L->st[IOD] = (struct stage){&iod_stage_ops, &L->iod, NULL, 0, NULL};
    L->st[FAULT] = (struct stage){&fault_stage_ops, &L->fault, NULL, 0, NULL};
    L->naxes = scenario_naxes(s);
    L->nst = PLANT + L->naxes;
    for (int a = 0; a < L->naxes; a++) {
        const char *an = s->axes[a].name; /* unused for the first axis */
        topo_daemon_name(a, an, "plantd", L->plant_name[a], sizeof L->plant_name[a]);
        L->plant[a].axis = a;
        L->plant[a].params = a ? &s->axes[a].plant : NULL;
        L->st[PLANT + a] =
            (struct stage){&plant_stage_ops, &L->plant[a], NULL, 0, L->plant_name[a]};
    }
    int64_t n = scenario_ticks(s), rc = 0, k = 0;
    int inited = 0;
    for (; inited < L->nst; inited++) {
        struct mio *m = &L->io[inited];
        m->bus = &L->bus;
        m->io = (struct stage_io){.ops = &mio_ops,
                                  .name = L->st[inited].name ? L->st[inited].name
                                                             : L->st[inited].ops->name,
                                  .lockstep = true,
                                  .end_tick = n,
                                  .horizon = H,
                                  .frame_hz = s->bench.frame_hz,
                                  .plant_hz = s->bench.plant_hz};
        if ((rc = L->st[inited].ops->init(&L->st[inited], s, &m->io, e)) < 0)
            goto out;
    }
    L->obs = (struct mio){.io = {.ops = &mio_ops, .name = "loop"}, .bus = &L->bus};
    if ((rc = L->cmd = port(&L->obs.io, "cmd", e)) < 0 ||
        (rc = L->drive = port(&L->obs.io, "drive", e)) < 0 ||
        (rc = L->fb = port(&L->obs.io, "fb", e)) < 0)
        goto out;
    for (int a = 0; a < L->naxes; a++) {
        char st[TOPO_NAME_MAX], ct[TOPO_NAME_MAX];
        const char *an = s->axes[a].name; /* unused for the first axis */
        topo_ring_name(a, an, "state", st, sizeof st);
        topo_ring_name(a, an, "ctrl", ct, sizeof ct);
        if ((rc = L->state[a] = port(&L->obs.io, st, e)) < 0 ||
            (rc = L->ctrl_msg[a] = port(&L->obs.io, ct, e)) < 0)
            goto out;
    }
    for (int i = 0; i < L->nst; i++)
        if (L->st[i].ops->load)
            L->st[i].ops->load(L->st[i].self, &L->io[i].io);
    while (k < n) {
        int64_t last = H <= 1 || k == 0 ? k : k / H * H + H - 1;
        if (last >= n)
            last = n - 1;
        if ((rc = run_batch(L, k, last, e)) < 0)
            goto out;
        /* No save: it only copies a model into its state bytes for the checkpoint
         * (plantd's are 4 KiB), and the loop has none. */
        if (L->bus.evq.failed) {
            rc = hb_err_set(e, -ENOMEM, "loop: no memory for the events of ticks %lld .. %lld",
                             (long long)k, (long long)last);
            goto out;
        }
        int64_t done = hand_over(L, h, k, last);
        k += done;
        if (k <= last)
            break; /* the frame hook stopped the run */
    }
    rc = k;
out:
    for (int i = 0; i < L->nst && i <= inited; i++)
        if (L->st[i].ops->close)
            L->st[i].ops->close(L->st[i].self);
    for (int i = 0; i < L->nst; i++)
        for (int j = 0; j < L->io[i].nscratch; j++)
            free(L->io[i].scratch[j]);
    for (int i = 0; i < L->bus.n; i++)
        free(L->bus.r[i].slot);
    free(L->bus.evq.ev);
    free(L);
    return rc;
}
