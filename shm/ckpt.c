#include "shm/ckpt.h"

#include <errno.h>
#include <string.h>

/* xxHash (Debian libxxhash-dev) as a header-only library: no link flag, and the hash
 * of a few kB per tick stays in the daemon's own code. */
#define XXH_INLINE_ALL
#include <xxhash.h>

static uint64_t stride(uint32_t size)
{
    return ((uint64_t)size + SHM_CACHELINE - 1) / SHM_CACHELINE * SHM_CACHELINE;
}

static uint64_t ckpt_size(uint32_t size, uint32_t capacity)
{
    (void)capacity;
    return sizeof(struct shm_ckpt_hdr) + 2 * stride(size);
}

/* The checksum of a copy holding the state after tick of run run_id: the bytes, and
 * which run and tick they are (a copy moved to another tick or run does not match). */
static uint64_t sum_of(const uint8_t *copy, uint32_t size, uint64_t run_id, int64_t tick)
{
    return XXH3_64bits_withSeed(copy, size, run_id ^ ((uint64_t)tick * 0x9E3779B97F4A7C15ull));
}

/* The segment layout of a checkpoint of state size bytes; slot_size is what an attach
 * checks against (0: any). */
static struct shm_seg_spec ckpt_spec(uint32_t slot_size, uint32_t size)
{
    return (struct shm_seg_spec){
        .magic = SHM_MAGIC_CKPT,
        .version = SHM_CKPT_VERSION,
        .kind = "checkpoint",
        .hdr_size = sizeof(struct shm_ckpt_hdr),
        .slot_size = slot_size,
        .capacity = 2,
        .total_size = ckpt_size(size, 2),
        .size_fn = ckpt_size,
    };
}

static void bind(struct shm_ckpt *k)
{
    k->h = k->seg.base;
    k->size = k->h->seg.slot_size;
    k->copy[0] = (uint8_t *)k->seg.base + sizeof(struct shm_ckpt_hdr);
    k->copy[1] = k->copy[0] + stride(k->size);
}

/* Whether the committed copy of k matches its checksum (nothing committed: true). */
static bool committed_ok(const struct shm_ckpt *k, uint64_t run_id)
{
    uint64_t w = atomic_load_explicit(&k->h->commit, memory_order_acquire);
    if (!w)
        return true;
    return sum_of(k->copy[w & 1], k->size, run_id, (int64_t)(w >> 1) - 1) == k->h->sum[w & 1];
}

int shm_ckpt_open(struct shm_ckpt *k, const char *name, uint32_t size, uint64_t run_id,
                  struct hb_err *e)
{
    memset(k, 0, sizeof *k);
    /* slot_size 0: any; another state size is told apart below */
    struct shm_seg_spec sp = ckpt_spec(0, size);
    /* Its owner takes its lock: a second live process of the same daemon is refused,
     * and a bench can tell a daemon that outlived its supervisor (inst_create). */
    int rc = shm_seg_attach_owned(&k->seg, name, &sp, e);
    if (rc == -EBUSY || rc == -EPERM)
        return rc;
    if (rc == -EPROTO)
        /* Not a checkpoint's header: inst_create removed every stale checkpoint before
         * the run, so this is one of ours, overwritten. Starting afresh would silently
         * run from tick 0 (or, with a garbage commit word, past the end). */
        return hb_err_prefix(e, -EPROTO,
                              "corrupt checkpoint, refusing to resume from it (rm /dev/shm%s "
                              "starts this daemon afresh)",
                              name);
    if (rc == 0) {
        bind(k);
        if (k->size == size) {
            uint64_t id = atomic_load(&k->h->run_id);
            if (id == run_id)
                return 1;
            /* Another run's state: start afresh in the same segment, if it is one. */
            if (!committed_ok(k, id)) {
                shm_ckpt_close(k);
                return hb_err_set(
                    e, -EPROTO,
                    "%s: corrupt checkpoint: neither this run's (run id %016llx) "
                    "nor a whole one of another run (%016llx); refusing to "
                    "resume (rm /dev/shm%s starts this daemon afresh)",
                    name, (unsigned long long)run_id, (unsigned long long)id, name);
            }
            atomic_store(&k->h->commit, 0);
            atomic_store(&k->h->run_id, run_id);
            return 0;
        }
        /* Another state size: another build's daemon; its state does not fit ours. */
        shm_ckpt_close(k);
        shm_seg_unlink(name);
    }
    sp.slot_size = size;
    rc = shm_seg_create(&k->seg, name, &sp, e);
    if (rc < 0)
        return rc;
    bind(k);
    atomic_store(&k->h->run_id, run_id);
    return 0;
}

int shm_ckpt_restore(const struct shm_ckpt *k, void *state, int64_t *tick, struct hb_err *e)
{
    uint64_t w = atomic_load_explicit(&k->h->commit, memory_order_acquire);
    if (!w)
        return 0;
    int64_t t = (int64_t)(w >> 1) - 1;
    const uint8_t *c = k->copy[w & 1];
    uint64_t want = sum_of(c, k->size, atomic_load(&k->h->run_id), t);
    if (want != k->h->sum[w & 1])
        return hb_err_set(
            e, -EPROTO,
            "%s: corrupt checkpoint: the state of tick %lld (copy %d) fails its "
            "checksum (%016llx, the bytes give %016llx); refusing to resume from "
            "it (rm /dev/shm%s starts this daemon afresh)",
            k->seg.name, (long long)t, (int)(w & 1), (unsigned long long)k->h->sum[w & 1],
            (unsigned long long)want, k->seg.name);
    memcpy(state, c, k->size);
    *tick = t;
    return 1;
}

int shm_ckpt_peek(const char *name, uint32_t size, uint64_t run_id, void *state, int64_t *tick,
                  struct hb_err *e)
{
    struct shm_seg_spec sp = ckpt_spec(size, size);
    struct shm_ckpt k = {0};
    int rc = shm_seg_attach(&k.seg, name, &sp, e);
    if (rc == -ENOENT || rc == -EPROTO)
        return rc == -ENOENT ? 0 : rc;
    if (rc < 0)
        return rc;
    bind(&k);
    rc = -EAGAIN;
    for (int attempt = 0; attempt < 100 && rc == -EAGAIN; attempt++) {
        if (atomic_load(&k.h->run_id) != run_id) {
            rc = 0;
            break;
        }
        uint64_t w = atomic_load_explicit(&k.h->commit, memory_order_acquire);
        if (!w) {
            rc = 0;
            break;
        }
        int64_t t = (int64_t)(w >> 1) - 1;
        memcpy(state, k.copy[w & 1], k.size);
        uint64_t sum = k.h->sum[w & 1];
        atomic_thread_fence(memory_order_acquire);
        /* The owner writes the other copy first: only a second commit since w was
         * read can have touched this one, and it changes the word. */
        if (atomic_load_explicit(&k.h->commit, memory_order_relaxed) != w)
            continue;
        if (sum_of(state, k.size, run_id, t) != sum) {
            rc = hb_err_set(e, -EPROTO,
                             "%s: corrupt checkpoint: the state of tick %lld fails its "
                             "checksum",
                             name, (long long)t);
            break;
        }
        *tick = t;
        rc = 1;
    }
    if (rc == -EAGAIN)
        hb_err_set(e, -EAGAIN, "%s: its owner committed during every one of 100 reads", name);
    shm_seg_detach(&k.seg);
    return rc;
}

void shm_ckpt_commit(struct shm_ckpt *k, const void *state, int64_t tick)
{
    uint64_t w = atomic_load_explicit(&k->h->commit, memory_order_relaxed);
    unsigned next = w ? !(w & 1) : 0;
    memcpy(k->copy[next], state, k->size);
    /* Before the release store below: a restore that sees the new word sees its sum. */
    k->h->sum[next] = sum_of(k->copy[next], k->size,
                             atomic_load_explicit(&k->h->run_id, memory_order_relaxed), tick);
    atomic_store_explicit(&k->h->commit, (uint64_t)(tick + 1) << 1 | next,
                          memory_order_release);
}

void *shm_ckpt_raw(struct shm_ckpt *k)
{
    return k->copy[0];
}

void shm_ckpt_close(struct shm_ckpt *k)
{
    shm_seg_detach(&k->seg);
    k->h = NULL;
}
