#include "shm/ring.h"

#include <errno.h>
#include <string.h>
#include <unistd.h>

/* Memory ordering of a slot (a seqlock per slot, Boehm's "Can seqlocks get along
 * with programming language memory models?"):
 *   producer: seq = 2n+1 (relaxed); fence(release); tick and payload words
 *             (relaxed atomics); seq = 2n+2 (seq_cst: a waiter polls it, see
 *             has_data); head = n+1 (seq_cst).
 *   reader:   s1 = seq (acquire); tick and payload (relaxed); fence(acquire);
 *             s2 = seq (relaxed); whole iff s1 == s2 == 2n+2.
 * The payload is copied as relaxed 64-bit atomics, so a racing overwrite is a
 * detected retry, not a data race (and ThreadSanitizer agrees). */

#define STATE_FREE 0u
#define STATE_USED 1u
#define STATE_INIT 2u

static uint32_t stride_of(uint32_t slot_size)
{
    uint32_t n = (uint32_t)sizeof(struct shm_ring_slot) + slot_size;
    return (n + SHM_CACHELINE - 1) / SHM_CACHELINE * SHM_CACHELINE;
}

uint64_t shm_ring_size(uint32_t slot_size, uint32_t capacity)
{
    return sizeof(struct shm_ring_hdr) + (uint64_t)stride_of(slot_size) * capacity;
}

static struct shm_seg_spec seg_spec(const struct shm_ring_spec *rs)
{
    return (struct shm_seg_spec){
        .magic = SHM_MAGIC_RING,
        .version = SHM_RING_VERSION,
        .kind = "ring",
        .hdr_size = sizeof(struct shm_ring_hdr),
        .slot_size = rs->slot_size,
        .capacity = rs->capacity,
        .total_size = shm_ring_size(rs->slot_size, rs->capacity),
        .size_fn = shm_ring_size,
    };
}

static void bind(struct shm_ring *r)
{
    r->h = r->seg.base;
    r->slot_size = r->h->seg.slot_size;
    r->capacity = r->h->seg.capacity;
    r->stride = stride_of(r->slot_size);
    r->slots = (uint8_t *)r->seg.base + sizeof(struct shm_ring_hdr);
    r->min_cursor_cache = 0;
}

static inline struct shm_ring_slot *slot_at(const struct shm_ring *r, uint64_t n)
{
    return (struct shm_ring_slot *)(r->slots + (size_t)(n & (r->capacity - 1)) * r->stride);
}

int shm_ring_create(struct shm_ring *r, const char *name, const struct shm_ring_spec *spec,
                    struct hb_err *e)
{
    memset(r, 0, sizeof *r);
    if (spec->capacity < 2 || (spec->capacity & (spec->capacity - 1)))
        return hb_err_set(e, -EINVAL, "%s: capacity %u is not a power of two >= 2", name,
                           spec->capacity);
    if (spec->slot_size == 0 || spec->slot_size % 8)
        return hb_err_set(e, -EINVAL, "%s: slot size %u is not a positive multiple of 8",
                           name, spec->slot_size);
    struct shm_seg_spec ss = seg_spec(spec);
    int rc = shm_seg_create(&r->seg, name, &ss, e);
    if (rc < 0)
        return rc;
    bind(r);
    return rc;
}

int shm_ring_attach(struct shm_ring *r, const char *name, const struct shm_ring_spec *spec,
                    struct hb_err *e)
{
    memset(r, 0, sizeof *r);
    struct shm_seg_spec ss = seg_spec(spec);
    int rc = shm_seg_attach(&r->seg, name, &ss, e);
    if (rc < 0)
        return rc;
    uint32_t cap = shm_seg_hdr(&r->seg)->capacity;
    uint32_t sz = shm_seg_hdr(&r->seg)->slot_size;
    if (cap < 2 || (cap & (cap - 1)) || sz == 0 || sz % 8) {
        shm_seg_detach(&r->seg);
        return hb_err_set(e, -EPROTO, "%s: corrupt header: capacity %u, slot size %u", name,
                           cap, sz);
    }
    bind(r);
    return 0;
}

void shm_ring_close(struct shm_ring *r)
{
    shm_seg_detach(&r->seg);
    memset(r, 0, sizeof *r);
}

int shm_ring_producer_claim(struct shm_ring *r, struct hb_err *e)
{
    int32_t self = (int32_t)getpid();
    int32_t old = atomic_load(&r->h->producer_pid);
    /* Alive is what holds the producer's line, not the pid in it. */
    int rc = shm_seg_hold(&r->seg, offsetof(struct shm_ring_hdr, head), SHM_CACHELINE);
    if (rc == -EBUSY)
        return hb_err_set(e, -EBUSY, "%s: already has a live producer (pid %d, as its record "
                                      "says)",
                           r->seg.name, (int)old);
    if (rc < 0)
        return hb_err_set(e, rc, "%s: cannot hold the producer's record: %s", r->seg.name,
                           strerror(-rc));
    atomic_store(&r->h->producer_pid, self);
    /* A producer killed between completing a slot and advancing head left a whole
     * sample that readers may already have read: finish that publication. */
    uint64_t n = atomic_load(&r->h->head);
    if (atomic_load(&slot_at(r, n)->seq) == 2 * n + 2)
        atomic_store(&r->h->head, n + 1);
    r->min_cursor_cache = 0;
    return 0;
}

/* The lowest committed cursor of the readers, or head when there are none. */
static uint64_t min_reader_cursor(const struct shm_ring *r, uint64_t head)
{
    uint64_t m = head;
    for (int i = 0; i < SHM_RING_MAX_CONSUMERS; i++) {
        const struct shm_ring_cons *c = &r->h->cons[i];
        if (atomic_load(&c->state) != STATE_USED || c->role != SHM_RING_READER)
            continue;
        uint64_t cur = atomic_load(&c->cursor);
        if (cur < m)
            m = cur;
    }
    return m;
}

struct space_arg {
    struct shm_ring *r;
    uint64_t n;
    uint64_t want; /* min reader cursor that ends the wait */
};

static bool has_space(void *arg)
{
    struct space_arg *a = arg;
    a->r->min_cursor_cache = min_reader_cursor(a->r, a->n);
    return a->r->min_cursor_cache >= a->want;
}

static void write_slot(struct shm_ring *r, uint64_t n, int64_t tick, const void *payload)
{
    struct shm_ring_slot *s = slot_at(r, n);
    atomic_store_explicit(&s->seq, 2 * n + 1, memory_order_relaxed);
    atomic_thread_fence(memory_order_release);
    atomic_store_explicit(&s->tick, tick, memory_order_relaxed);
    uint64_t *dst = (uint64_t *)(s + 1);
    const uint8_t *src = payload;
    for (uint32_t i = 0; i < r->slot_size / 8; i++) {
        uint64_t v;
        memcpy(&v, src + 8 * i, 8);
        __atomic_store_n(&dst[i], v, __ATOMIC_RELAXED);
    }
    /* seq_cst: the store that shm_wake pairs with (has_data reads it). */
    atomic_store_explicit(&s->seq, 2 * n + 2, memory_order_seq_cst);
    atomic_store_explicit(&r->h->head, n + 1, memory_order_seq_cst);
    atomic_fetch_add_explicit(&r->h->producer_beat, 1, memory_order_relaxed);
    if (r->hold_wakes)
        r->held = true;
    else
        shm_wake(&r->h->data_futex, &r->h->data_waiters);
}

void shm_ring_hold_wakes(struct shm_ring *r, bool hold)
{
    r->hold_wakes = hold;
    if (!hold && r->held) {
        r->held = false;
        shm_wake(&r->h->data_futex, &r->h->data_waiters);
    }
}

int shm_ring_publish(struct shm_ring *r, int64_t tick, const void *payload,
                     const struct shm_wait *w, int64_t deadline_ns)
{
    uint64_t n = atomic_load_explicit(&r->h->head, memory_order_relaxed);
    if (n - r->min_cursor_cache >= r->capacity) {
        struct space_arg a = {r, n, n - r->capacity + 1};
        if (!has_space(&a)) {
            if (deadline_ns == 0)
                return -EAGAIN;
            /* Once it has to wait, wait for a quarter of the ring to free up, and say
             * so, so that readers wake it once instead of at every commit. */
            a.want = n - r->capacity + 1 + r->capacity / 4;
            atomic_store(&r->h->space_want, a.want);
            int rc = shm_wait_for(w, &r->h->space_futex, &r->h->space_waiters, has_space, &a,
                                  deadline_ns);
            if (rc < 0 && !(r->min_cursor_cache > n - r->capacity))
                return rc;
        }
    }
    write_slot(r, n, tick, payload);
    return 0;
}

void shm_ring_publish_force(struct shm_ring *r, int64_t tick, const void *payload)
{
    uint64_t n = atomic_load_explicit(&r->h->head, memory_order_relaxed);
    if (n - r->min_cursor_cache >= r->capacity) {
        struct space_arg a = {r, n, n - r->capacity + 1};
        if (!has_space(&a))
            atomic_fetch_add_explicit(&r->h->overwrites, 1, memory_order_relaxed);
    }
    write_slot(r, n, tick, payload);
}

uint64_t shm_ring_head(const struct shm_ring *r)
{
    return atomic_load_explicit(&r->h->head, memory_order_acquire);
}

int64_t shm_ring_last_tick(const struct shm_ring *r)
{
    uint64_t n = shm_ring_head(r);
    if (n == 0)
        return -1;
    return atomic_load_explicit(&slot_at(r, n - 1)->tick, memory_order_relaxed);
}

int64_t shm_ring_consumer_cursor(const struct shm_ring *r, const char *name)
{
    for (int i = 0; i < SHM_RING_MAX_CONSUMERS; i++) {
        const struct shm_ring_cons *c = &r->h->cons[i];
        if (atomic_load_explicit(&c->state, memory_order_acquire) == 1 &&
            !strncmp(c->name, name, SHM_RING_NAME_MAX))
            return (int64_t)atomic_load_explicit(&c->cursor, memory_order_acquire);
    }
    return -1;
}

int shm_ring_holders(const struct shm_ring *r, struct shm_ring_holder *out, int max)
{
    uint64_t head = shm_ring_head(r);
    int n = 0;
    for (int i = 0; i < SHM_RING_MAX_CONSUMERS; i++) {
        const struct shm_ring_cons *c = &r->h->cons[i];
        if (atomic_load_explicit(&c->state, memory_order_acquire) != 1 || c->role != SHM_RING_READER)
            continue;
        uint64_t cur = atomic_load_explicit(&c->cursor, memory_order_acquire);
        if (head - cur < r->capacity)
            continue;
        if (n < max) {
            struct shm_ring_holder *h = &out[n];
            memcpy(h->name, c->name, sizeof h->name);
            h->name[sizeof h->name - 1] = 0;
            h->pid = atomic_load_explicit(&c->pid, memory_order_relaxed);
            h->behind = head - cur;
        }
        n++;
    }
    return n;
}

static struct shm_ring_cons *find_cons(struct shm_ring *r, const char *name)
{
    for (int i = 0; i < SHM_RING_MAX_CONSUMERS; i++) {
        struct shm_ring_cons *c = &r->h->cons[i];
        if (atomic_load_explicit(&c->state, memory_order_acquire) == STATE_USED &&
            !strncmp(c->name, name, SHM_RING_NAME_MAX))
            return c;
    }
    return NULL;
}

static int take_cons(struct shm_ring *r, const char *name, enum shm_ring_role role,
                     struct shm_ring_cons **out, struct hb_err *e)
{
    if (strlen(name) >= SHM_RING_NAME_MAX)
        return hb_err_set(e, -EINVAL, "%s: consumer name '%s' too long (at most %d)",
                           r->seg.name, name, SHM_RING_NAME_MAX - 1);
    struct shm_ring_cons *c = find_cons(r, name);
    if (c) {
        if (c->role != role)
            return hb_err_set(e, -EINVAL, "%s: consumer '%s' exists as a %s, not a %s",
                               r->seg.name, name, c->role == SHM_RING_TAP ? "tap" : "reader",
                               role == SHM_RING_TAP ? "tap" : "reader");
        *out = c;
        return 0;
    }
    for (int i = 0; i < SHM_RING_MAX_CONSUMERS; i++) {
        c = &r->h->cons[i];
        uint32_t expect = STATE_FREE;
        if (!atomic_compare_exchange_strong(&c->state, &expect, STATE_INIT))
            continue;
        memset(c->name, 0, sizeof c->name);
        memcpy(c->name, name, strlen(name));
        c->role = role;
        atomic_store(&c->pid, 0);
        atomic_store(&c->lost, 0);
        /* New consumers get what is published from now on. For a reader, head
         * cannot move past cursor + capacity once the record is visible. */
        atomic_store(&c->cursor, shm_ring_head(r));
        atomic_store_explicit(&c->state, STATE_USED, memory_order_seq_cst);
        *out = c;
        return 0;
    }
    return hb_err_set(e, -ENOSPC, "%s: all %d consumer records are taken", r->seg.name,
                       SHM_RING_MAX_CONSUMERS);
}

uint64_t shm_ring_consumer_lost(const struct shm_ring *r, const char *name)
{
    uint64_t lost = 0;
    for (int j = 0; j < SHM_RING_MAX_CONSUMERS; j++) {
        const struct shm_ring_cons *cr = &r->h->cons[j];
        if (atomic_load(&cr->state) == 1 && !strncmp(cr->name, name, SHM_RING_NAME_MAX))
            lost += atomic_load(&cr->lost);
    }
    return lost;
}

int shm_ring_consumer_reserve(struct shm_ring *r, const char *name, enum shm_ring_role role,
                              struct hb_err *e)
{
    struct shm_ring_cons *c;
    return take_cons(r, name, role, &c, e);
}

int shm_ring_consumer_open(struct shm_ring_consumer *c, struct shm_ring *r, const char *name,
                           enum shm_ring_role role, struct hb_err *e)
{
    memset(c, 0, sizeof *c);
    struct shm_ring_cons *rec;
    int rc = take_cons(r, name, role, &rec, e);
    if (rc < 0)
        return rc;
    int32_t self = (int32_t)getpid();
    int32_t old = atomic_load(&rec->pid);
    rc = shm_seg_hold(&r->seg, (uint64_t)((char *)rec - (char *)r->h), sizeof *rec);
    if (rc == -EBUSY)
        return hb_err_set(e, -EBUSY, "%s: consumer '%s' is held by a live process (pid %d, "
                                      "as its record says)",
                           r->seg.name, name, (int)old);
    if (rc < 0)
        return hb_err_set(e, rc, "%s: cannot hold consumer '%s': %s", r->seg.name, name,
                           strerror(-rc));
    atomic_store(&rec->pid, self);
    c->r = r;
    c->rec = rec;
    c->role = role;
    c->cursor = atomic_load_explicit(&rec->cursor, memory_order_acquire);
    c->lost = atomic_load_explicit(&rec->lost, memory_order_relaxed);
    return 0;
}

void shm_ring_consumer_release(struct shm_ring_consumer *c)
{
    if (!c->rec)
        return;
    atomic_store(&c->rec->pid, 0);
    atomic_store_explicit(&c->rec->state, STATE_FREE, memory_order_seq_cst);
    shm_seg_unhold(&c->r->seg, (uint64_t)((char *)c->rec - (char *)c->r->h), sizeof *c->rec);
    /* A producer waiting for this reader may go on now. */
    shm_wake(&c->r->h->space_futex, &c->r->h->space_waiters);
    c->rec = NULL;
}

int shm_ring_read(struct shm_ring_consumer *c, int64_t *tick, void *payload, uint64_t *lost)
{
    struct shm_ring *r = c->r;
    for (;;) {
        uint64_t n = c->cursor;
        struct shm_ring_slot *s = slot_at(r, n);
        uint64_t s1 = atomic_load_explicit(&s->seq, memory_order_acquire);
        if (s1 < 2 * n + 2)
            return -EAGAIN; /* not written yet, or being written */
        if (s1 == 2 * n + 2) {
            int64_t t = atomic_load_explicit(&s->tick, memory_order_relaxed);
            const uint64_t *src = (const uint64_t *)(s + 1);
            uint8_t *dst = payload;
            for (uint32_t i = 0; i < r->slot_size / 8; i++) {
                uint64_t v = __atomic_load_n(&src[i], __ATOMIC_RELAXED);
                memcpy(dst + 8 * i, &v, 8);
            }
            atomic_thread_fence(memory_order_acquire);
            if (atomic_load_explicit(&s->seq, memory_order_relaxed) == s1) {
                c->cursor = n + 1;
                *tick = t;
                return 0;
            }
        }
        /* Overwritten before or while we copied it: the producer lapped us. Skip
         * to the oldest sample that cannot be in the producer's hands (head - 1 -
         * capacity + 2), counting every skipped one exactly once. */
        uint64_t h = atomic_load_explicit(&r->h->head, memory_order_acquire);
        /* A slot can hold at most sample head (being written: 2 head + 1, or just
         * written before head moves: 2 head + 2). A larger seq is not a lap but a
         * corrupt ring: skipping one sample at a time past it would take up to 2^63
         * rounds (found by tests/fuzz/fuzz_seghdr.c). */
        if (s1 > 2 * h + 2)
            return -EPROTO;
        uint64_t oldest = h + 1 > r->capacity ? h + 1 - r->capacity : 0;
        uint64_t next = oldest > n + 1 ? oldest : n + 1;
        c->lost += next - n;
        if (lost)
            *lost += next - n;
        c->cursor = next;
    }
}

int shm_ring_peek_tick(struct shm_ring_consumer *c, int64_t *tick)
{
    uint64_t n = c->cursor;
    struct shm_ring_slot *s = slot_at(c->r, n);
    uint64_t s1 = atomic_load_explicit(&s->seq, memory_order_acquire);
    /* As in shm_ring_read: a slot beyond anything published is a corrupt ring, not a
     * sample still to come (a waiter would wait for ever). */
    if (s1 > 2 * atomic_load_explicit(&c->r->h->head, memory_order_acquire) + 2)
        return -EPROTO;
    if (s1 != 2 * n + 2)
        return -EAGAIN;
    int64_t t = atomic_load_explicit(&s->tick, memory_order_relaxed);
    atomic_thread_fence(memory_order_acquire);
    if (atomic_load_explicit(&s->seq, memory_order_relaxed) != s1)
        return -EAGAIN;
    *tick = t;
    return 0;
}

void shm_ring_commit(struct shm_ring_consumer *c)
{
    atomic_store_explicit(&c->rec->lost, c->lost, memory_order_relaxed);
    atomic_store_explicit(&c->rec->cursor, c->cursor, memory_order_seq_cst);
    atomic_fetch_add_explicit(&c->rec->beat, 1, memory_order_relaxed);
    /* space_want is read after the waiters check: a producer announces itself after
     * storing it. A wake for a reader that is not the slowest is harmless. */
    if (c->role == SHM_RING_READER &&
        atomic_load_explicit(&c->r->h->space_waiters, memory_order_seq_cst) &&
        c->cursor >= atomic_load_explicit(&c->r->h->space_want, memory_order_seq_cst))
        shm_wake(&c->r->h->space_futex, &c->r->h->space_waiters);
}

void shm_ring_seek(struct shm_ring_consumer *c, uint64_t cursor)
{
    c->cursor = cursor;
}

/* The slot's own seq word, not head: a spinning reader then polls the one line that
 * also carries the sample (one cache-line transfer per hop, as a raw shared line),
 * and leaves the producer's header line alone. The final seq store is seq_cst and
 * comes before shm_wake, which is the pairing shm/wait.h needs. A seq above the
 * sample's means it was overwritten (a lapped tap): ready too, shm_ring_read skips. */
static bool has_data(void *arg)
{
    struct shm_ring_consumer *c = arg;
    return atomic_load_explicit(&slot_at(c->r, c->cursor)->seq, memory_order_seq_cst) >=
           2 * c->cursor + 2;
}

int shm_ring_wait(struct shm_ring_consumer *c, const struct shm_wait *w, int64_t deadline_ns)
{
    return shm_wait_for(w, &c->r->h->data_futex, &c->r->h->data_waiters, has_data, c,
                        deadline_ns);
}
