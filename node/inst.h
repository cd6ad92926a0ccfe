/* inst: creating and removing the shared memory of one bench instance.
 *
 * The supervisor (hil run, or a test standing in for it) calls inst_create before it
 * starts any daemon: it creates the clock and every ring of the topology (node/topo.h),
 * reserves each ring's readers (and logd, as a reader in lockstep mode or a tap in
 * realtime mode) and the clock participants, so that nothing is published before the
 * ones who must see it can hold it back. inst_destroy removes every segment of the
 * instance, checkpoints included, so no shared memory is left behind.
 *
 *     struct inst_spec sp = { .instance = "x", .mode = SHM_CLOCK_LOCKSTEP,
 *                             .frame_hz = 10000, .plant_hz = 80000, .end_tick = 1000,
 *                             .participants = (const char *[]){"plantd", NULL} };
 *     if (inst_create(&sp, &inst, &e) < 0) die(e.msg);
 *     ... run ...
 *     inst_close(&inst); inst_destroy("x");
 */
#ifndef HIL_NODE_INST_H
#define HIL_NODE_INST_H

#include <stdbool.h>
#include <stdint.h>

#include "common/err.h"
#include "node/topo.h"
#include "shm/clock.h"
#include "shm/ring.h"

struct inst_spec {
    const char *instance;
    enum shm_clock_mode mode;
    uint32_t frame_hz, plant_hz;
    int64_t end_tick;
    uint32_t horizon;                /* frames per batch (shm/clock.h); 0: 1 */
    const char *const *participants; /* clock participants to reserve, NULL-terminated */
    const char *controller;          /* who takes the controller's place (node/topo.h):
                                        its rings' reader; NULL: ctrld */
    bool with_logd;                  /* reserve logd on every logged ring */
    const struct topo *topo;         /* the bench's rings (node/topo.h); NULL: one axis */
    void (*notice)(void *arg, const char *msg); /* stale segments found, or NULL */
    void *notice_arg;
};

struct inst {
    char instance[64];
    struct shm_clock clock;
    struct topo topo;
    struct shm_ring rings[TOPO_MAX_RINGS];
    int nrings;
};

/* Creates the clock and all rings; the caller holds their locks until inst_close
 * (shm/seg.h), which is how another bench tells this one is running. A running bench
 * of the same instance name (its clock's lock is held, whatever pid its header names)
 * is -EEXIST and left alone; daemons of a dead bench still holding their checkpoints
 * are -EBUSY, naming them and their pids; a segment that is not this user's 0600 file
 * is -EPERM, naming owner and mode. The segments of a crashed bench are reused or
 * replaced, each with a notice. Returns 0 or negative errno (nothing is left behind on
 * failure). */
int inst_create(const struct inst_spec *sp, struct inst *in, struct hb_err *e);

/* The ring of that topology name, or NULL. */
struct shm_ring *inst_ring(struct inst *in, const char *name);

/* Unmaps (the segments stay). */
void inst_close(struct inst *in);

/* Removes every /dev/shm/hil.<instance>.* segment owned by this user (another user's
 * file under the name is left where it is). Returns how many. */
int inst_destroy(const char *instance);

#endif
