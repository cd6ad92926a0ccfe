/* ckpt: a daemon's state in shared memory, committed once per tick, so that a
 * process killed with SIGKILL and started again continues from the last tick it
 * completed (docs/architecture.md, "Checkpoints and restart": any daemon may be killed
 * and restarted).
 *
 * The segment /hil.<instance>.ckpt.<daemon> holds two copies of the state and one
 * commit word, (tick + 1) << 1 | copy. A commit writes the copy not in use, then
 * flips the word with one release store: a kill at any instant leaves either the
 * previous or the new state, never a mix. The clock's run id is kept beside it, so
 * a checkpoint left by another run is never restored.
 *
 * Each copy carries a checksum (XXH3 of its bytes, seeded with the run id and the
 * tick), written before the commit word: a copy that does not match it (memory
 * overwritten by a stray or hostile writer) is refused with a message, never
 * half-restored. A header that is not a checkpoint's is refused the same way.
 *
 * Owner: the daemon whose state it is (one process at a time). Cost per commit:
 * one memcpy of the state, its checksum and one store (plantd's 4.4 kB: about
 * 0.08 us of copy and 0.8 us of XXH3 on this 2-core host, against a frame of about
 * 60 us in lockstep).
 *
 *     struct shm_ckpt k;
 *     shm_ckpt_open(&k, "/hil.x.ckpt.plantd", sizeof st, run_id, &e);
 *     int64_t done = -1;
 *     if (shm_ckpt_restore(&k, &st, &done) == 1) ...resume at done + 1...
 *     ... each tick: shm_ckpt_commit(&k, &st, tick);
 */
#ifndef HIL_SHM_CKPT_H
#define HIL_SHM_CKPT_H

#include <stdatomic.h>
#include <stdint.h>

#include "common/err.h"
#include "shm/seg.h"

#define SHM_CKPT_VERSION 2

struct shm_ckpt_hdr {
    struct shm_seg_hdr seg;
    _Atomic uint64_t run_id;
    _Atomic uint64_t commit; /* 0: nothing committed; else (tick + 1) << 1 | copy */
    uint64_t sum[2];         /* checksum of each copy, for the tick it holds */
    uint8_t pad_[32];
};
_Static_assert(sizeof(struct shm_ckpt_hdr) == 192, "checkpoint header layout");

struct shm_ckpt {
    struct shm_seg seg;
    struct shm_ckpt_hdr *h;
    uint8_t *copy[2];
    uint32_t size;
};

/* Attaches to the checkpoint of this name when it exists with this size and run id,
 * else creates it empty (replacing one of another state size, or another run's whose
 * checksum holds), and holds its lock while open (shm/seg.h: the owner's lock,
 * released when the process ends). Returns 1 when an existing checkpoint was attached,
 * 0 when a fresh one was created, or negative errno: -EPROTO (a corrupt checkpoint:
 * not a checkpoint's header, or another run's state that fails its checksum; the
 * message says so and how to remove it), -EBUSY (another live process has it open),
 * -EPERM (not this user's 0600 file), others of shm_seg_create. */
int shm_ckpt_open(struct shm_ckpt *k, const char *name, uint32_t size, uint64_t run_id,
                  struct hb_err *e);

/* Copies the committed state into state and its tick into *tick. Returns 1, 0 when
 * nothing was committed yet, or -EPROTO when the copy fails its checksum (state is
 * then untouched, and e says which tick and segment). */
int shm_ckpt_restore(const struct shm_ckpt *k, void *state, int64_t *tick, struct hb_err *e);

/* Reads the committed state of checkpoint name as an observer (a test's checker, a
 * tool): maps it without taking its owner's lock, so the daemon that owns it keeps
 * running and may restart meanwhile. A commit landing during the copy is told by the
 * commit word changing, and the read is tried again. Returns 1 (state and *tick set),
 * 0 (no such checkpoint, another state size or run, or nothing committed), -EAGAIN
 * (the owner committed throughout 100 tries), -EPROTO (the copy fails its checksum
 * while no commit is in flight), or the errors of shm_seg_attach. */
int shm_ckpt_peek(const char *name, uint32_t size, uint64_t run_id, void *state, int64_t *tick,
                  struct hb_err *e);

/* Commits state as the state after tick. */
void shm_ckpt_commit(struct shm_ckpt *k, const void *state, int64_t tick);

/* The first copy as plain memory, for state that needs no double buffering because
 * every write to it is idempotent (a restarted daemon writes the same bytes again,
 * e.g. a delay line indexed by tick). Do not mix with restore/commit. */
void *shm_ckpt_raw(struct shm_ckpt *k);

void shm_ckpt_close(struct shm_ckpt *k);

#endif
