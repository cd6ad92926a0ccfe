#include "shm/ckpt.h"

#include <errno.h>
#include <string.h>

static uint64_t stride(uint32_t size)
{
    return ((uint64_t)size + SHM_CACHELINE - 1) / SHM_CACHELINE * SHM_CACHELINE;
}

static uint64_t ckpt_size(uint32_t size, uint32_t capacity)
{
    (void)capacity;
    return sizeof(struct shm_ckpt_hdr) + 2 * stride(size);
}

static void bind(struct shm_ckpt *k)
{
    k->h = k->seg.base;
    k->size = k->h->seg.slot_size;
    k->copy[0] = (uint8_t *)k->seg.base + sizeof(struct shm_ckpt_hdr);
    k->copy[1] = k->copy[0] + stride(k->size);
}

int shm_ckpt_open(struct shm_ckpt *k, const char *name, uint32_t size, uint64_t run_id,
                  struct hil_err *e)
{
    memset(k, 0, sizeof *k);
    struct shm_seg_spec sp = {
        .magic = SHM_MAGIC_CKPT,
        .version = SHM_CKPT_VERSION,
        .kind = "checkpoint",
        .hdr_size = sizeof(struct shm_ckpt_hdr),
        .slot_size = size,
        .capacity = 2,
        .total_size = ckpt_size(size, 2),
        .size_fn = ckpt_size,
    };
    /* Its owner takes its lock: a second live process of the same daemon is refused,
     * and a bench can tell a daemon that outlived its supervisor (inst_create). */
    int rc = shm_seg_attach_owned(&k->seg, name, &sp, e);
    if (rc == -EBUSY || rc == -EPERM)
        return rc;
    if (rc == 0) {
        bind(k);
        if (atomic_load(&k->h->run_id) == run_id)
            return 1;
        /* Another run's state: start afresh in the same segment. */
        atomic_store(&k->h->commit, 0);
        atomic_store(&k->h->run_id, run_id);
        return 0;
    }
    if (rc == -EPROTO)
        shm_seg_unlink(name); /* another layout: this build's state does not fit it */
    rc = shm_seg_create(&k->seg, name, &sp, e);
    if (rc < 0)
        return rc;
    bind(k);
    atomic_store(&k->h->run_id, run_id);
    return 0;
}

int shm_ckpt_restore(const struct shm_ckpt *k, void *state, int64_t *tick)
{
    uint64_t w = atomic_load_explicit(&k->h->commit, memory_order_acquire);
    if (!w)
        return 0;
    memcpy(state, k->copy[w & 1], k->size);
    *tick = (int64_t)(w >> 1) - 1;
    return 1;
}

void shm_ckpt_commit(struct shm_ckpt *k, const void *state, int64_t tick)
{
    uint64_t w = atomic_load_explicit(&k->h->commit, memory_order_relaxed);
    unsigned next = w ? !(w & 1) : 0;
    memcpy(k->copy[next], state, k->size);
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
