/* ring: lock-free broadcast rings in shared memory, one producer, many consumers.
 *
 * A ring is a segment /hil.<instance>.<ring> holding `capacity` (a power of two)
 * fixed-size slots. Sample n (n = 0, 1, ...) goes to slot n mod capacity. Every
 * slot carries the bench tick it belongs to and a sequence word: 2n+1 while sample
 * n is being written, 2n+2 once it is complete. A reader that wants sample n and
 * finds 2n+2 before and after copying has a whole sample; anything else is either
 * "not yet" (smaller) or "overwritten" (larger), never a torn read. There are no
 * locks: the producer and each consumer only write their own cache lines.
 *
 * Consumers come in two roles:
 *   reader  the producer never overwrites a sample a reader has not committed:
 *           when the ring is full it waits (or returns -EAGAIN). Nothing is lost.
 *   tap     never waited for. When the producer laps it, it skips to the oldest
 *           sample still in the ring and counts exactly how many it lost.
 * Consumer records (name, role, pid, heartbeat, cursor, lost count) live in the
 * segment, so a consumer killed and restarted under the same name resumes from
 * the cursor it last committed. A reader record reserved by the supervisor before
 * the producer starts holds back the producer from sample 0 on.
 *
 * Threading: one producer process/thread per ring; each consumer record is used
 * by one process/thread at a time. All calls are allocation-free and never block
 * except the waits, which follow their struct shm_wait.
 *
 *     struct shm_ring r;                        // producer side
 *     shm_ring_create(&r, "/hil.x.state", &(struct shm_ring_spec){sizeof(s), 4096}, &e);
 *     shm_ring_publish(&r, tick, &s, SHM_DEADLINE_NONE);
 *
 *     struct shm_ring_consumer c;               // consumer side
 *     shm_ring_attach(&r, "/hil.x.state", &(struct shm_ring_spec){sizeof(s), 0}, &e);
 *     shm_ring_consumer_open(&c, &r, "faultd", SHM_RING_READER, &e);
 *     while (shm_ring_wait(&c, &w, deadline) == 0 && shm_ring_read(&c, &tick, &s, NULL) == 0)
 *         { use(s); shm_ring_commit(&c); }
 */
#ifndef HIL_SHM_RING_H
#define HIL_SHM_RING_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "common/err.h"
#include "shm/seg.h"
#include "shm/wait.h"

#define SHM_RING_VERSION 1
#define SHM_RING_MAX_CONSUMERS 16
#define SHM_RING_NAME_MAX 24

enum shm_ring_role { SHM_RING_READER = 1, SHM_RING_TAP = 2 };

/* One consumer's record in the segment: one cache line, written only by it (and
 * by the supervisor when it reserves or frees the record). */
struct shm_ring_cons {
    _Atomic uint32_t state;   /* 0 free, 1 in use */
    uint32_t role;            /* enum shm_ring_role */
    _Atomic int32_t pid;      /* last process that opened it; 0 none */
    uint32_t pad_;
    _Atomic uint64_t cursor;  /* next sample to read (committed) */
    _Atomic uint64_t lost;    /* samples lost so far (taps; committed) */
    _Atomic uint64_t beat;    /* bumped at every commit: liveness */
    char name[SHM_RING_NAME_MAX];
};
_Static_assert(sizeof(struct shm_ring_cons) == SHM_CACHELINE, "one cache line per consumer");

struct shm_ring_hdr {
    struct shm_seg_hdr seg;
    /* Producer's line: what it has published. */
    _Alignas(SHM_CACHELINE) _Atomic uint64_t head; /* samples published */
    _Atomic int64_t last_tick;                      /* tick of sample head-1, -1 if none */
    _Atomic int32_t producer_pid;
    _Atomic uint32_t data_futex;   /* bumped after every publish */
    _Atomic uint32_t data_waiters; /* consumers sleeping on data_futex */
    _Atomic uint64_t producer_beat;
    _Atomic uint64_t overwrites;   /* samples forced over a reader (shm_ring_publish_force) */
    /* Consumers' wake-up line for a producer waiting for space. */
    _Alignas(SHM_CACHELINE) _Atomic uint32_t space_futex;
    _Atomic uint32_t space_waiters;
    _Atomic uint64_t space_want; /* a waiting producer needs every reader's cursor >= this */
    _Alignas(SHM_CACHELINE) struct shm_ring_cons cons[SHM_RING_MAX_CONSUMERS];
};
_Static_assert(sizeof(struct shm_ring_hdr) % SHM_CACHELINE == 0, "slots start on a line");

/* The slot header; the payload follows, padded so slots do not share lines. */
struct shm_ring_slot {
    _Atomic uint64_t seq;
    _Atomic int64_t tick;
};

struct shm_ring_spec {
    uint32_t slot_size; /* payload bytes, a multiple of 8; on attach 0 accepts any */
    uint32_t capacity;  /* slots, a power of two; on attach 0 accepts any */
};

struct shm_ring {
    struct shm_seg seg;
    struct shm_ring_hdr *h;
    uint8_t *slots;
    uint32_t slot_size, capacity, stride;
    uint64_t min_cursor_cache; /* producer: a lower bound of the slowest reader */
    bool hold_wakes, held;     /* producer: shm_ring_hold_wakes */
};

struct shm_ring_consumer {
    struct shm_ring *r;
    struct shm_ring_cons *rec;
    enum shm_ring_role role;
    uint64_t cursor; /* local: next sample to read */
    uint64_t lost;   /* local: total lost, committed with the cursor */
};

/* Bytes of a ring segment with these parameters. */
uint64_t shm_ring_size(uint32_t slot_size, uint32_t capacity);

/* Creates the ring (see shm_seg_create for stale segments). Returns 0,
 * SHM_SEG_REUSED/SHM_SEG_REPLACED (message in e), or negative errno; -EINVAL for a
 * capacity that is not a power of two or a slot size that is not a multiple of 8. */
int shm_ring_create(struct shm_ring *r, const char *name, const struct shm_ring_spec *spec,
                    struct hb_err *e);

/* Attaches, checking magic, version, slot size and capacity (non-zero fields of
 * spec) and the length. Returns 0 or negative errno (see shm_seg_attach). */
int shm_ring_attach(struct shm_ring *r, const char *name, const struct shm_ring_spec *spec,
                    struct hb_err *e);

void shm_ring_close(struct shm_ring *r);

/* Producer. Records the caller's pid as the ring's producer. Returns 0, or -EBUSY
 * when another live process is the producer. */
int shm_ring_producer_claim(struct shm_ring *r, struct hb_err *e);

/* Publishes one sample (slot_size bytes at payload) for tick. When a reader has not
 * committed the sample this would overwrite, waits per w until deadline_ns
 * (deadline 0: do not wait). Returns 0, -EAGAIN (full, deadline 0), -ETIMEDOUT,
 * -ECANCELED. */
int shm_ring_publish(struct shm_ring *r, int64_t tick, const void *payload,
                     const struct shm_wait *w, int64_t deadline_ns);

/* Publishes even over readers that have not read the oldest slot (realtime mode,
 * where the producer must not wait); counted in h->overwrites. */
void shm_ring_publish_force(struct shm_ring *r, int64_t tick, const void *payload);

/* Producer: while hold is true, publications do not wake sleeping consumers; set
 * back to false, it wakes them once if anything was published meanwhile. A stage
 * that publishes a batch of frames wakes its consumer once per batch instead of once
 * per frame, so on a machine with fewer cores than processes the consumer does not
 * wake, take one frame and sleep again while the producer works on the next. */
void shm_ring_hold_wakes(struct shm_ring *r, bool hold);

/* Samples published so far. */
uint64_t shm_ring_head(const struct shm_ring *r);

/* Tick of the newest sample, -1 when the ring is empty. A producer restarted after
 * a crash uses it to skip a tick it had already published. */
int64_t shm_ring_last_tick(const struct shm_ring *r);

/* A reader that holds the producer back: its committed cursor is a whole ring behind
 * the head, so the next publish must wait for it. */
struct shm_ring_holder {
    char name[SHM_RING_NAME_MAX];
    int32_t pid;     /* the record's (the last process that opened it) */
    uint64_t behind; /* samples published that it has not committed */
};

/* The readers holding r's producer back now, up to max of them into out. Returns how
 * many there are. For the supervisor's report of a stalled bench: the stalled stage
 * may be a ring's reader, not a clock participant (logd). */
int shm_ring_holders(const struct shm_ring *r, struct shm_ring_holder *out, int max);

/* Consumers. Opens the record called name: an existing one (the same role) resumes
 * from its committed cursor; otherwise a free record is taken, starting at the
 * current head (only samples published from now on). Returns 0, -ENOSPC (all
 * records taken), -EINVAL (name too long, or exists with the other role), -EBUSY
 * (held by another live process). */
int shm_ring_consumer_open(struct shm_ring_consumer *c, struct shm_ring *r, const char *name,
                           enum shm_ring_role role, struct hb_err *e);

/* What the consumers named name (in use) have lost so far: samples overwritten before
 * they read them (taps only; a reader holds the producer back instead). */
uint64_t shm_ring_consumer_lost(const struct shm_ring *r, const char *name);

/* The committed cursor of the consumer called name (in use), or -1 when there is none:
 * how far it has read, for the supervisor's view of a consumer's progress. */
int64_t shm_ring_consumer_cursor(const struct shm_ring *r, const char *name);

/* Supervisor: creates a record called name at cursor 0, before any process opens it,
 * so that a reader holds back the producer from the first sample. Returns 0 or the
 * errors of shm_ring_consumer_open. */
int shm_ring_consumer_reserve(struct shm_ring *r, const char *name, enum shm_ring_role role,
                              struct hb_err *e);

/* Frees the record (the producer stops waiting for it). */
void shm_ring_consumer_release(struct shm_ring_consumer *c);

/* Reads the sample at the cursor into payload (slot_size bytes) and its tick, and
 * advances the local cursor. Returns 0, -EAGAIN (nothing new) or -EPROTO (a slot
 * claims a sample beyond the ring's head: the segment is corrupt). When samples were
 * overwritten before they could be read (a tap that was lapped), skips them, adds
 * their number to *lost (when not NULL) and to the consumer's total, and returns
 * the oldest sample still whole. */
int shm_ring_read(struct shm_ring_consumer *c, int64_t *tick, void *payload, uint64_t *lost);

/* Like shm_ring_read, without advancing: the tick of the next sample, -EAGAIN, or
 * -EPROTO (as shm_ring_read: a slot beyond the head). */
int shm_ring_peek_tick(struct shm_ring_consumer *c, int64_t *tick);

/* Stores the local cursor and lost count in the segment (release), so the producer
 * may reuse the slots and a restart resumes here; wakes a producer waiting for
 * space. */
void shm_ring_commit(struct shm_ring_consumer *c);

/* Sets the local cursor (not committed). A restarted daemon uses it with ticks it
 * already processed. */
void shm_ring_seek(struct shm_ring_consumer *c, uint64_t cursor);

/* Waits until a sample is available at the cursor (or was overwritten).
 * Returns 0, -ETIMEDOUT or -ECANCELED. */
int shm_ring_wait(struct shm_ring_consumer *c, const struct shm_wait *w, int64_t deadline_ns);

#endif
