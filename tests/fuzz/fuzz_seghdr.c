/* Fuzz target: the shared-memory segment header check (shm_seg_check, shm/seg.h), and a
 * ring attached from a real segment file holding the input (shm_ring_attach, a tap
 * reading it): what another process may have left in /dev/shm. What the check accepts
 * must be safe to map and index. Input: byte 0 picks the expected kind (ring of the
 * bench's state ring, any ring, the clock, a checkpoint), bytes 1..8 the file length
 * for the pure check (little-endian), the rest the segment's bytes. */
#include <fcntl.h>
#include <string.h>
#include <sys/stat.h>

#include "shm/ckpt.h"
#include "shm/clock.h"
#include "shm/ring.h"
#include "tests/fuzz/fuzz.h"

static uint64_t ckpt_size(uint32_t size, uint32_t capacity)
{
    (void)capacity;
    uint64_t stride = ((uint64_t)size + SHM_CACHELINE - 1) / SHM_CACHELINE * SHM_CACHELINE;
    return sizeof(struct shm_ckpt_hdr) + 2 * stride;
}

static uint64_t clock_size(uint32_t slot_size, uint32_t capacity)
{
    (void)slot_size, (void)capacity;
    return sizeof(struct shm_clock_hdr);
}

/* The ring read as a tap would: whatever the header and slots say, reads end. */
static void tap_ring(const uint8_t *seg, size_t n)
{
    char name[64], path[96];
    snprintf(name, sizeof name, "/hil.fuzz-%d.ring", (int)getpid());
    snprintf(path, sizeof path, "/dev/shm%s", name);
    unlink(path);
    int fd = open(path, O_RDWR | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
    if (fd < 0)
        return;
    fchmod(fd, 0600);
    FUZZ_ASSERT(write(fd, seg, n) == (ssize_t)n);
    close(fd);
    struct shm_ring r;
    struct hb_err e;
    if (shm_ring_attach(&r, name, &(struct shm_ring_spec){0, 0}, &e) == 0) {
        FUZZ_ASSERT(r.capacity >= 2 && !(r.capacity & (r.capacity - 1)) &&
                    r.slot_size % 8 == 0);
        FUZZ_ASSERT(shm_ring_size(r.slot_size, r.capacity) <= n);
        struct shm_ring_consumer c;
        if (shm_ring_consumer_open(&c, &r, "fuzz", SHM_RING_TAP, &e) == 0) {
            uint8_t *buf = malloc(r.slot_size ? r.slot_size : 1);
            int64_t tick;
            uint64_t lost = 0;
            for (int i = 0; i < 8 && shm_ring_read(&c, &tick, buf, &lost) == 0; i++)
                ;
            (void)shm_ring_peek_tick(&c, &tick);
            (void)shm_ring_last_tick(&r);
            free(buf);
            shm_ring_consumer_release(&c);
        }
        shm_ring_close(&r);
    }
    unlink(path);
}

int fuzz_seghdr(const uint8_t *data, size_t size)
{
    if (size < 9 + sizeof(struct shm_seg_hdr))
        return 0;
    uint64_t file_size = 0;
    for (int i = 0; i < 8; i++)
        file_size |= (uint64_t)data[1 + i] << (8 * i);
    struct shm_seg_hdr h;
    memcpy(&h, data + 9, sizeof h);
    struct shm_seg_spec sp[4] = {
        {SHM_MAGIC_RING, SHM_RING_VERSION, "ring", sizeof(struct shm_ring_hdr), 192, 4096,
         shm_ring_size(192, 4096), shm_ring_size},
        {SHM_MAGIC_RING, SHM_RING_VERSION, "ring", sizeof(struct shm_ring_hdr), 0, 0, 0,
         shm_ring_size},
        {SHM_MAGIC_CLOCK, SHM_CLOCK_VERSION, "clock", sizeof(struct shm_clock_hdr), 0,
         SHM_CLOCK_MAX_PARTS, sizeof(struct shm_clock_hdr), clock_size},
        {SHM_MAGIC_CKPT, SHM_CKPT_VERSION, "checkpoint", sizeof(struct shm_ckpt_hdr), 0, 2, 0,
         ckpt_size},
    };
    const struct shm_seg_spec *s = &sp[data[0] % 4];
    struct hb_err e;
    uint32_t ready = atomic_load(&h.ready);
    if (shm_seg_check(&h, ready, file_size, s, "/hil.fuzz", &e) == 0) {
        /* Safe to map h.total_size bytes of a file of file_size, and to index what the
         * kind's layout says. */
        FUZZ_ASSERT(h.magic == s->magic && h.version == s->version && ready == SHM_SEG_READY);
        FUZZ_ASSERT(h.total_size >= s->hdr_size && h.total_size <= file_size);
        FUZZ_ASSERT(h.total_size == s->size_fn(h.slot_size, h.capacity));
        FUZZ_ASSERT(!s->slot_size || h.slot_size == s->slot_size);
        FUZZ_ASSERT(!s->capacity || h.capacity == s->capacity);
    }
    if (data[0] % 4 < 2)
        tap_ring(data + 9, size - 9);
    return 0;
}

FUZZ_ENTRY(seghdr)
