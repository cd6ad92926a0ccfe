#include "shm/clock.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <sys/random.h>
#include <unistd.h>

#include "common/procstate.h"
#include "common/timeutil.h"

#define PART_FREE 0u
#define PART_RESERVED 1u
#define PART_JOINED 2u
#define PART_INIT 3u

/* While a participant waits, its heartbeat is refreshed this often. */
#define BEAT_EVERY_NS 50000000

static uint64_t clock_size(uint32_t slot_size, uint32_t capacity)
{
    (void)slot_size;
    (void)capacity;
    return sizeof(struct shm_clock_hdr);
}

static struct shm_seg_spec seg_spec(void)
{
    return (struct shm_seg_spec){
        .magic = SHM_MAGIC_CLOCK,
        .version = SHM_CLOCK_VERSION,
        .kind = "clock",
        .hdr_size = sizeof(struct shm_clock_hdr),
        .slot_size = 0,
        .capacity = SHM_CLOCK_MAX_PARTS,
        .total_size = sizeof(struct shm_clock_hdr),
        .size_fn = clock_size,
    };
}

int shm_clock_create(struct shm_clock *c, const char *name, const struct shm_clock_spec *spec,
                     struct hb_err *e)
{
    memset(c, 0, sizeof *c);
    if (spec->mode != SHM_CLOCK_LOCKSTEP && spec->mode != SHM_CLOCK_REALTIME)
        return hb_err_set(e, -EINVAL, "%s: unknown clock mode %d", name, (int)spec->mode);
    if (!spec->frame_hz || !spec->plant_hz || spec->plant_hz % spec->frame_hz)
        return hb_err_set(e, -EINVAL,
                           "%s: plant_hz %u must be a positive multiple of frame_hz %u", name,
                           spec->plant_hz, spec->frame_hz);
    struct shm_seg_spec ss = seg_spec();
    int rc = shm_seg_create(&c->seg, name, &ss, e);
    if (rc < 0)
        return rc;
    c->h = c->seg.base;
    c->h->mode = spec->mode;
    c->h->frame_hz = spec->frame_hz;
    c->h->plant_hz = spec->plant_hz;
    c->h->horizon = spec->horizon > 1 ? spec->horizon : 1;
    c->h->end_tick = spec->end_tick > 0 ? spec->end_tick : INT64_MAX;
    atomic_store(&c->h->end_at, c->h->end_tick);
    atomic_store(&c->h->end_req, INT64_MAX);
    atomic_store(&c->h->released, -1);
    /* Written, as the fields above, before the supervisor starts anyone who reads it. */
    size_t got = 0;
    while (got < sizeof c->h->key) {
        ssize_t n = getrandom(c->h->key + got, sizeof c->h->key - got, 0);
        if (n < 0 && errno == EINTR)
            continue;
        if (n <= 0) {
            int err = n < 0 ? errno : EIO;
            shm_clock_close(c);
            shm_seg_unlink(name);
            return hb_err_set(e, -err, "%s: no random bytes for the run's key: %s", name,
                               strerror(err));
        }
        got += (size_t)n;
    }
    return rc;
}

int shm_clock_attach(struct shm_clock *c, const char *name, struct hb_err *e)
{
    memset(c, 0, sizeof *c);
    struct shm_seg_spec ss = seg_spec();
    int rc = shm_seg_attach(&c->seg, name, &ss, e);
    if (rc < 0)
        return rc;
    c->h = c->seg.base;
    /* Every daemon divides by frame_hz and counts to end_tick: a corrupt header must
     * be refused here, not turn into SIGFPE or a run without end. */
    const struct shm_clock_hdr *h = c->h;
    if ((h->mode != SHM_CLOCK_LOCKSTEP && h->mode != SHM_CLOCK_REALTIME) || !h->frame_hz ||
        !h->plant_hz || h->plant_hz % h->frame_hz || h->end_tick < 1 || h->horizon < 1 ||
        h->horizon > h->frame_hz || atomic_load(&h->end_at) < 1 ||
        atomic_load(&h->end_at) > h->end_tick) {
        rc = hb_err_set(e, -EPROTO,
                         "%s: corrupt clock: mode %u, frame_hz %u, plant_hz %u, end_tick %lld, "
                         "horizon %u, early end %lld",
                         name, h->mode, h->frame_hz, h->plant_hz, (long long)h->end_tick,
                         h->horizon, (long long)atomic_load(&h->end_at));
        shm_clock_close(c);
        return rc;
    }
    return 0;
}

void shm_clock_fixed_of(const struct shm_clock *c, struct shm_clock_fixed *out)
{
    memset(out, 0, sizeof *out);
    memcpy(&out->seg, &c->h->seg, sizeof out->seg);
    out->mode = c->h->mode;
    out->frame_hz = c->h->frame_hz;
    out->plant_hz = c->h->plant_hz;
    out->horizon = c->h->horizon;
    out->end_tick = c->h->end_tick;
    out->epoch_ns = atomic_load(&c->h->epoch_ns);
}

int shm_clock_verify(const struct shm_clock *c, const struct shm_clock_fixed *want,
                     struct hb_err *e)
{
    struct shm_clock_fixed now;
    shm_clock_fixed_of(c, &now);
    const char *name = c->seg.name;
#define SAME(field, fmt, cast)                                                                 \
    if (now.field != want->field)                                                              \
        return hb_err_set(e, -EPROTO,                                                         \
                           "%s: the clock's " #field " changed under the running bench: " fmt  \
                           ", it was " fmt " (written by another process?)",                   \
                           name, (cast)now.field, (cast)want->field);
    SAME(seg.magic, "0x%016llx", unsigned long long)
    SAME(seg.version, "%u", unsigned)
    SAME(seg.hdr_size, "%u", unsigned)
    SAME(seg.total_size, "%llu", unsigned long long)
    SAME(seg.slot_size, "%u", unsigned)
    SAME(seg.capacity, "%u", unsigned)
    SAME(seg.creator_pid, "%d", int)
    SAME(seg.created_ns, "%llu", unsigned long long)
    SAME(mode, "%u", unsigned)
    SAME(frame_hz, "%u", unsigned)
    SAME(plant_hz, "%u", unsigned)
    SAME(horizon, "%u", unsigned)
    SAME(end_tick, "%lld", long long)
    SAME(epoch_ns, "%lld", long long)
#undef SAME
    if (atomic_load(&c->h->seg.ready) != SHM_SEG_READY ||
        memcmp(now.seg.name, want->seg.name, sizeof now.seg.name))
        return hb_err_set(e, -EPROTO,
                           "%s: the clock's segment header changed under the running bench "
                           "(ready word or name; written by another process?)",
                           name);
    int64_t end = atomic_load(&c->h->end_at);
    if (end < 1 || end > want->end_tick)
        return hb_err_set(e, -EPROTO,
                           "%s: the clock's early end is tick %lld, outside 1 .. %lld (written "
                           "by another process?)",
                           name, (long long)end, (long long)want->end_tick);
    int64_t rel = atomic_load(&c->h->released);
    if (rel < -1 || rel >= want->end_tick)
        return hb_err_set(e, -EPROTO,
                           "%s: the clock's released tick is %lld, outside -1 .. %lld (written "
                           "by another process?)",
                           name, (long long)rel, (long long)want->end_tick - 1);
    return 0;
}

void shm_clock_close(struct shm_clock *c)
{
    shm_seg_detach(&c->seg);
    c->h = NULL;
}

void shm_clock_key(const struct shm_clock *c, uint8_t out[SHM_CLOCK_KEY_BYTES])
{
    memcpy(out, c->h->key, SHM_CLOCK_KEY_BYTES);
}

uint64_t shm_clock_run_id(const struct shm_clock *c)
{
    return c->h->seg.created_ns ^ ((uint64_t)(uint32_t)c->h->seg.creator_pid << 32);
}

int64_t shm_clock_period_ns(const struct shm_clock *c)
{
    return (1000000000 + c->h->frame_hz / 2) / c->h->frame_hz;
}

static int take_part(struct shm_clock *c, const char *pname, uint32_t as, struct hb_err *e)
{
    if (strlen(pname) >= SHM_CLOCK_NAME_MAX)
        return hb_err_set(e, -EINVAL, "participant name '%s' too long (at most %d)", pname,
                           SHM_CLOCK_NAME_MAX - 1);
    for (int i = 0; i < SHM_CLOCK_MAX_PARTS; i++) {
        struct shm_clock_part *p = &c->h->parts[i];
        uint32_t expect = PART_FREE;
        if (!atomic_compare_exchange_strong(&p->state, &expect, PART_INIT))
            continue;
        memset(p->name, 0, sizeof p->name);
        memcpy(p->name, pname, strlen(pname));
        atomic_store(&p->pid, 0);
        atomic_store(&p->joins, 0);
        /* A participant added to a running clock owes the released tick; before the
         * start it owes tick 0. */
        int64_t rel = atomic_load(&c->h->released);
        atomic_store(&p->done, rel < 0 ? -1 : rel - 1);
        atomic_store(&p->beat_ns, hb_now_ns());
        atomic_store(&p->overruns, 0);
        atomic_store(&p->worst_late_ns, 0);
        for (int b = 0; b < SHM_CLOCK_LAT_BINS; b++)
            atomic_store_explicit(&c->h->lat_hist[i][b], 0, memory_order_relaxed);
        atomic_store(&p->state, as);
        return i;
    }
    return hb_err_set(e, -ENOSPC, "clock: all %d participant records are taken",
                       SHM_CLOCK_MAX_PARTS);
}

static int find_part(const struct shm_clock *c, const char *pname)
{
    for (int i = 0; i < SHM_CLOCK_MAX_PARTS; i++) {
        const struct shm_clock_part *p = &c->h->parts[i];
        uint32_t st = atomic_load(&p->state);
        if ((st == PART_RESERVED || st == PART_JOINED) &&
            !strncmp(p->name, pname, SHM_CLOCK_NAME_MAX))
            return i;
    }
    return -1;
}

int shm_clock_reserve(struct shm_clock *c, const char *pname, struct hb_err *e)
{
    if (find_part(c, pname) >= 0)
        return hb_err_set(e, -EEXIST, "clock: participant '%s' already reserved", pname);
    return take_part(c, pname, PART_RESERVED, e);
}

/* Lockstep: releases the tick after the one every participant has finished. With
 * batches, done jumps a batch at a time, so this is the minimum over participants,
 * not tick + 1. */
static void try_release(struct shm_clock *c)
{
    struct shm_clock_hdr *h = c->h;
    if (h->mode != SHM_CLOCK_LOCKSTEP || !atomic_load(&h->started))
        return;
    int64_t low = INT64_MAX;
    for (int i = 0; i < SHM_CLOCK_MAX_PARTS; i++) {
        struct shm_clock_part *p = &h->parts[i];
        uint32_t st = atomic_load(&p->state);
        if (st == PART_FREE)
            continue;
        if (st != PART_JOINED)
            return;
        int64_t d = atomic_load(&p->done);
        if (d < low)
            low = d;
    }
    if (low == INT64_MAX)
        return;
    int64_t end = atomic_load(&h->end_at);
    int64_t want = low + 1 < end ? low + 1 : end - 1;
    /* Several participants may get here at once; released only grows. */
    int64_t cur = atomic_load(&h->released);
    while (cur < want) {
        if (atomic_compare_exchange_weak(&h->released, &cur, want)) {
            shm_wake(&h->futex, &h->waiters);
            return;
        }
    }
}

int shm_clock_start(struct shm_clock *c, int64_t epoch_ns)
{
    atomic_store(&c->h->epoch_ns, epoch_ns);
    atomic_store(&c->h->started, 1);
    if (c->h->mode == SHM_CLOCK_LOCKSTEP)
        try_release(c);
    return 0;
}

static int64_t batch_end(const struct shm_clock_hdr *h, int64_t k);

/* Realtime: the releaser is the only writer of released, so an end applied here is
 * never overtaken by a release that read the end before it changed. */
static void apply_end_req(struct shm_clock_hdr *h)
{
    int64_t req = atomic_load(&h->end_req);
    if (req == INT64_MAX)
        return;
    int64_t rel = atomic_load(&h->released);
    int64_t last = batch_end(h, req > rel ? req : rel);
    int64_t cur = atomic_load(&h->end_at);
    while (last + 1 < cur)
        if (atomic_compare_exchange_weak(&h->end_at, &cur, last + 1)) {
            shm_wake(&h->futex, &h->waiters);
            break;
        }
}

void shm_clock_release(struct shm_clock *c, int64_t tick)
{
    apply_end_req(c->h);
    int64_t end = atomic_load(&c->h->end_at);
    if (tick >= end)
        tick = end - 1;
    if (tick <= atomic_load(&c->h->released))
        return;
    atomic_store(&c->h->released, tick);
    shm_wake(&c->h->futex, &c->h->waiters);
}

void shm_clock_stop(struct shm_clock *c)
{
    /* seq_cst store, then the wake: waiters re-check stop after announcing. */
    atomic_store(&c->h->stop, 1);
    shm_wake(&c->h->futex, &c->h->waiters);
}

int64_t shm_clock_join(struct shm_clock *c, const char *pname, int *idx, struct hb_err *e)
{
    int i = find_part(c, pname);
    if (i < 0) {
        i = take_part(c, pname, PART_RESERVED, e);
        if (i < 0)
            return i;
    }
    struct shm_clock_part *p = &c->h->parts[i];
    int32_t self = (int32_t)getpid();
    int32_t old = atomic_load(&p->pid);
    /* Alive is what holds the participant's record (shm_seg_hold), not its pid. */
    int rc = shm_seg_hold(&c->seg, (uint64_t)((char *)p - (char *)c->h), sizeof *p);
    if (rc == -EBUSY)
        return hb_err_set(e, -EBUSY, "clock: participant '%s' is held by running pid %d",
                           pname, (int)old);
    if (rc < 0)
        return hb_err_set(e, rc, "clock: cannot hold participant '%s': %s", pname,
                           strerror(-rc));
    atomic_store(&p->pid, self);
    atomic_store(&p->beat_ns, hb_now_ns());
    atomic_fetch_add(&p->joins, 1);
    atomic_store(&p->state, PART_JOINED);
    *idx = i;
    int64_t done = atomic_load(&p->done);
    /* The last one to join may be what tick 0 (or a held tick) was waiting for. */
    try_release(c);
    return done;
}

void shm_clock_leave(struct shm_clock *c, int idx)
{
    struct shm_clock_part *p = &c->h->parts[idx];
    atomic_store(&p->pid, 0);
    atomic_store(&p->state, PART_FREE);
    shm_seg_unhold(&c->seg, (uint64_t)((char *)p - (char *)c->h), sizeof *p);
    try_release(c);
}

struct rel_arg {
    const struct shm_clock_hdr *h;
    int64_t tick;
};

static int64_t batch_end(const struct shm_clock_hdr *h, int64_t k)
{
    int64_t H = h->horizon;
    int64_t e = H <= 1 || k <= 0 ? k : k / H * H + H - 1;
    return e < h->end_tick || k >= h->end_tick ? e : h->end_tick - 1;
}

static int64_t batch_start(const struct shm_clock_hdr *h, int64_t k)
{
    int64_t H = h->horizon;
    if (H <= 1 || k <= 0)
        return k;
    return k < H ? 1 : k / H * H;
}

static int64_t granted(const struct shm_clock_hdr *h)
{
    int64_t rel = atomic_load(&h->released);
    return h->mode == SHM_CLOCK_LOCKSTEP && rel >= 0 ? batch_end(h, rel) : rel;
}

static bool is_released(void *arg)
{
    struct rel_arg *a = arg;
    return granted(a->h) >= a->tick || atomic_load(&a->h->stop) ||
           a->tick >= atomic_load(&a->h->end_at);
}

int shm_clock_end_at(struct shm_clock *c, int64_t last)
{
    struct shm_clock_hdr *h = c->h;
    if (h->mode == SHM_CLOCK_REALTIME) {
        int64_t cur = atomic_load(&h->end_req);
        while (last < cur && !atomic_compare_exchange_weak(&h->end_req, &cur, last))
            ;
        return 0;
    }
    if (last < 0 || batch_end(h, last) != last || last < granted(h))
        return -EINVAL;
    int64_t cur = atomic_load(&h->end_at);
    while (last + 1 < cur)
        if (atomic_compare_exchange_weak(&h->end_at, &cur, last + 1))
            break;
    /* Waiters for later ticks re-check the end after announcing themselves. */
    shm_wake(&h->futex, &h->waiters);
    return 0;
}

int64_t shm_clock_end_tick(const struct shm_clock *c)
{
    return atomic_load(&c->h->end_at);
}

int shm_clock_wait(struct shm_clock *c, int idx, int64_t tick, const struct shm_wait *w,
                   int64_t deadline_ns)
{
    struct shm_clock_hdr *h = c->h;
    if (tick >= atomic_load(&h->end_at) || atomic_load(&h->stop))
        return -ECANCELED;
    struct rel_arg a = {h, tick};
    for (;;) {
        int64_t now = hb_now_ns();
        int64_t chunk = now + BEAT_EVERY_NS < deadline_ns ? now + BEAT_EVERY_NS : deadline_ns;
        int rc = shm_wait_for(w, &h->futex, &h->waiters, is_released, &a, chunk);
        if (atomic_load(&h->stop) || tick >= atomic_load(&h->end_at))
            return -ECANCELED;
        if (rc == 0)
            return 0;
        if (rc != -ETIMEDOUT || chunk == deadline_ns)
            return rc;
        shm_clock_beat(c, idx);
    }
}

int shm_clock_done(struct shm_clock *c, int idx, int64_t tick)
{
    struct shm_clock_hdr *h = c->h;
    struct shm_clock_part *p = &h->parts[idx];
    int64_t now = hb_now_ns();
    atomic_store(&p->done, tick);
    atomic_store_explicit(&p->beat_ns, now, memory_order_relaxed);
    if (h->mode == SHM_CLOCK_LOCKSTEP) {
        try_release(c);
        return 0;
    }
    /* Realtime: tick is due at epoch + tick*period and must be done before the next.
     * The histogram measures from the due time of tick's batch. */
    int64_t period = shm_clock_period_ns(c);
    int64_t epoch = atomic_load(&h->epoch_ns);
    int64_t late = now - (epoch + (tick + 1) * period);
    int64_t bin = (now - (epoch + batch_start(h, tick) * period)) / 1000;
    bin = bin < 0 ? 0 : bin >= SHM_CLOCK_LAT_BINS ? SHM_CLOCK_LAT_BINS - 1 : bin;
    atomic_fetch_add_explicit(&h->lat_hist[idx][bin], 1, memory_order_relaxed);
    if (late > atomic_load_explicit(&p->worst_late_ns, memory_order_relaxed))
        atomic_store_explicit(&p->worst_late_ns, late, memory_order_relaxed);
    if (late > 0) {
        atomic_fetch_add_explicit(&p->overruns, 1, memory_order_relaxed);
        return 1;
    }
    return 0;
}

void shm_clock_beat(struct shm_clock *c, int idx)
{
    atomic_store_explicit(&c->h->parts[idx].beat_ns, hb_now_ns(), memory_order_relaxed);
}

uint64_t shm_clock_latency_hist(const struct shm_clock *c, int idx, uint64_t *out)
{
    uint64_t n = 0;
    for (int b = 0; b < SHM_CLOCK_LAT_BINS; b++) {
        out[b] = atomic_load_explicit(&c->h->lat_hist[idx][b], memory_order_relaxed);
        n += out[b];
    }
    return n;
}

int64_t shm_clock_released(const struct shm_clock *c)
{
    return atomic_load(&c->h->released);
}

bool shm_clock_stopped(const struct shm_clock *c)
{
    return atomic_load(&c->h->stop) != 0;
}

int64_t shm_clock_epoch_ns(const struct shm_clock *c)
{
    return atomic_load(&c->h->epoch_ns);
}

int64_t shm_clock_part_done(const struct shm_clock *c, int idx)
{
    return atomic_load(&c->h->parts[idx].done);
}

bool shm_clock_all_done(const struct shm_clock *c, int64_t tick)
{
    const struct shm_clock_hdr *h = c->h;
    if (h->mode == SHM_CLOCK_LOCKSTEP && atomic_load(&h->released) > tick)
        return true; /* lockstep released tick+1: everyone finished tick */
    for (int i = 0; i < SHM_CLOCK_MAX_PARTS; i++) {
        const struct shm_clock_part *p = &h->parts[i];
        uint32_t st = atomic_load(&p->state);
        if ((st == PART_RESERVED || st == PART_JOINED) && atomic_load(&p->done) < tick)
            return false;
    }
    return true;
}

int64_t shm_clock_granted(const struct shm_clock *c)
{
    return granted(c->h);
}

uint32_t shm_clock_horizon(const struct shm_clock *c)
{
    return c->h->horizon;
}

int64_t shm_clock_batch_end(const struct shm_clock *c, int64_t k)
{
    return batch_end(c->h, k);
}

int64_t shm_clock_batch_start(const struct shm_clock *c, int64_t k)
{
    return batch_start(c->h, k);
}

int shm_clock_part_index(const struct shm_clock *c, const char *name)
{
    for (int i = 0; i < SHM_CLOCK_MAX_PARTS; i++) {
        const struct shm_clock_part *p = &c->h->parts[i];
        uint32_t st = atomic_load(&p->state);
        if ((st == PART_RESERVED || st == PART_JOINED) &&
            !strncmp(p->name, name, SHM_CLOCK_NAME_MAX))
            return i;
    }
    return -1;
}

int shm_clock_status(const struct shm_clock *c, struct shm_clock_part_status *out, int max,
                     int64_t stale_ns)
{
    int n = 0;
    int64_t now = hb_now_ns();
    int64_t rel = atomic_load(&c->h->released);
    for (int i = 0; i < SHM_CLOCK_MAX_PARTS; i++) {
        const struct shm_clock_part *p = &c->h->parts[i];
        uint32_t st = atomic_load(&p->state);
        if (st != PART_RESERVED && st != PART_JOINED)
            continue;
        if (n < max) {
            struct shm_clock_part_status *s = &out[n];
            memset(s, 0, sizeof *s);
            memcpy(s->name, p->name, sizeof s->name);
            s->name[SHM_CLOCK_NAME_MAX - 1] = 0;
            s->pid = atomic_load(&p->pid);
            s->done = atomic_load(&p->done);
            s->overruns = atomic_load(&p->overruns);
            s->worst_late_ns = atomic_load(&p->worst_late_ns);
            uint32_t joins = atomic_load(&p->joins);
            s->restarts = joins ? joins - 1 : 0;
            s->beat_age_ns = now - atomic_load(&p->beat_ns);
            /* Its record's lock says whether it lives (our own record: we do). */
            int held = s->pid == (int32_t)getpid()
                           ? 1
                           : shm_seg_held(&c->seg, (uint64_t)((const char *)p - (const char *)c->h),
                                          sizeof *p);
            if (st == PART_RESERVED)
                s->health = SHM_PART_NOT_JOINED;
            else if (held == 0 || (held < 0 && !shm_pid_alive(s->pid)))
                s->health = SHM_PART_DEAD;
            else if (s->done >= rel)
                s->health = SHM_PART_DONE;
            else if (s->beat_age_ns > stale_ns)
                s->health = SHM_PART_STALLED;
            else
                s->health = SHM_PART_WORKING;
        }
        n++;
    }
    return n;
}

int shm_clock_describe_holdup(const struct shm_clock *c, int64_t stale_ns, char *buf,
                              size_t len)
{
    struct shm_clock_part_status st[SHM_CLOCK_MAX_PARTS];
    int n = shm_clock_status(c, st, SHM_CLOCK_MAX_PARTS, stale_ns);
    int64_t rel = shm_clock_released(c);
    int held = 0;
    size_t off = 0;
    buf[0] = 0;
    for (int i = 0; i < n && i < SHM_CLOCK_MAX_PARTS; i++) {
        const struct shm_clock_part_status *s = &st[i];
        if (s->health == SHM_PART_DONE)
            continue;
        char one[256];
        switch (s->health) {
        case SHM_PART_DEAD:
            snprintf(one, sizeof one, "%.23s (pid %d) is dead, last finished tick %lld", s->name,
                     (int)s->pid, (long long)s->done);
            break;
        case SHM_PART_NOT_JOINED:
            snprintf(one, sizeof one, "%.23s has not joined yet", s->name);
            break;
        case SHM_PART_STALLED: {
            char st = procstate_of(s->pid);
            snprintf(one, sizeof one,
                     "%.23s (pid %d) is alive but stalled: no sign of life for %.1f s, at tick "
                     "%lld%s",
                     s->name, (int)s->pid, s->beat_age_ns / 1e9, (long long)s->done + 1,
                     st == 'T' || st == 't' ? " (it is stopped: SIGCONT resumes it)" : "");
            break;
        }
        default:
            snprintf(one, sizeof one, "%.23s (pid %d) is slow: still working on tick %lld",
                     s->name, (int)s->pid, (long long)rel);
            break;
        }
        int w = snprintf(buf + off, len - off, "%s%s", held ? "; " : "", one);
        if (w > 0 && (size_t)w < len - off)
            off += (size_t)w;
        held++;
    }
    return held;
}
