/* node: what every bench daemon does around its own work.
 *
 * A daemon (plantd, faultd, iod, ctrld) is a participant of the instance's clock
 * with input rings it reads, output rings it produces, an event ring of its own and
 * a checkpoint. node wires these up and runs the per-tick protocol that makes a
 * daemon restartable at any instant:
 *
 *   1. read the inputs of tick k           node_read()
 *   2. compute, publish the outputs of k   node_publish(), node_event()
 *   3. commit state + output heads + input cursors in one checkpoint store
 *   4. commit the input cursors to the rings, tell the clock k is done
 *                                          node_commit() does 3 and 4
 * A process killed anywhere in 1-4 and started again restores the checkpoint of
 * tick k-1 (or k) and recomputes what follows. Outputs it had already published
 * before the kill are not published twice: the difference between a ring's head and
 * the head in the checkpoint is how many publications to skip. The computation is
 * deterministic, so the skipped ones are identical to the recomputed ones, and in
 * lockstep mode a run with a kill gives the same data as one without.
 *
 * Batches (the loop's lookahead, shm/clock.h and docs/architecture.md "Lookahead"):
 * when the clock's horizon is above 1, node_next begins a batch of frames
 * batch_first .. batch_last, the node works every frame of it (path by path: all of
 * its command path, then all of its feedback path), and node_commit(batch_last)
 * commits once. Its events are queued and go out in tick order at the commit. A
 * restarted node recomputes the whole batch; what it had published is skipped as
 * above. With a horizon of 1 every batch is one frame: the per-frame protocol.
 *
 * Lockstep: every input of tick k is waited for. The head of the chain (the one
 * with no input for the current tick, e.g. ctrld) waits for the clock instead.
 * Realtime: the head follows the clock (skipping ticks it is too late for);
 * every other stage waits for its input of tick k until the end of tick k's period,
 * then holds the last value and counts a late input.
 *
 * One thread per node; no allocation or printing after node_open / node_restore.
 *
 *     struct node n; struct node_in in; struct node_out out;
 *     node_open(&n, "plantd", instance, &stop, &e);
 *     node_input(&n, &in, "drive", &e); node_output(&n, &out, "state", &e);
 *     for (int64_t k = node_restore(&n, &st, sizeof st, &e); (k = node_next(&n, k)) >= 0;
 *          k = n.batch_last + 1) {
 *         for (int64_t j = k; j <= n.batch_last; j++) {
 *             node_read(&n, &in, j, &drive); step(&st, &drive, &state);
 *             node_publish(&n, &out, j, &state);
 *         }
 *         node_commit(&n, &st, n.batch_last);
 *     }
 */
#ifndef HIL_NODE_NODE_H
#define HIL_NODE_NODE_H

#include <signal.h>
#include <stdbool.h>
#include <stdint.h>

#include "common/err.h"
#include "msg/msg.h"
#include "node/stage.h" /* NODE_FRESH, NODE_HELD, NODE_NONE */
#include "node/topo.h"
#include "shm/ckpt.h"
#include "shm/clock.h"
#include "shm/ring.h"

#define NODE_MAX_IO 8
#define NODE_EVQ_MAX 64

struct node_in {
    struct shm_ring ring;
    struct shm_ring_consumer c;
    const struct topo_ring *t;
    uint8_t last[256]; /* the last sample read (held when an input is late) */
    bool have_last;
    int64_t last_tick;
};

struct node_out {
    struct shm_ring ring;
    const struct topo_ring *t;
    uint64_t skip; /* publications to skip after a restart (already in the ring) */
};

/* Scratch areas a daemon may have: faultd's delay line per axis and its command log. */
#define NODE_MAX_SCRATCH (SCEN_MAX_AXES + 1)

struct node {
    char name[SHM_CLOCK_NAME_MAX];
    char instance[64];
    struct shm_clock clock;
    int part;
    bool lockstep;
    bool head; /* waits for the clock rather than for an input */
    uint32_t frame_hz, plant_hz;
    int64_t period_ns, epoch_ns, end_tick;
    uint32_t horizon;      /* frames per batch (shm/clock.h "Batches") */
    int64_t batch_first, batch_last; /* the batch node_next began */
    hil_event_t *evq;      /* events of the batch, in tick order, until node_commit */
    int nevq;
    struct shm_wait wait;
    const volatile sig_atomic_t *stop;
    struct node_out ev;
    struct node_in *in[NODE_MAX_IO];
    struct node_out *out[NODE_MAX_IO];
    int nin, nout;
    struct shm_ckpt ckpt;
    struct shm_ckpt scratch[NODE_MAX_SCRATCH];
    int nscratch;
    uint8_t *ckbuf;
    uint32_t user_size;
    int64_t done;          /* last tick committed */
    uint64_t late_inputs;  /* realtime: inputs held because they came too late */
    uint64_t overruns;     /* realtime: ticks this node finished after their deadline */
    bool restarted;        /* this process resumed a checkpoint */
    char err[256];         /* what the last -EPROTO of node_read was, for the daemon's end */
    int crash_at;          /* tests: SIGKILL ourselves at this point of crash_tick */
    int64_t crash_tick;
};

/* Crash points for tests of the restart protocol. The environment variable
 * HIL_CRASH=<node>:<point>:<tick> makes that node kill itself with SIGKILL at that
 * point of that tick: "read" (inputs read, nothing published), "publish" (after its
 * first publication of the tick), "ckpt" (the checkpoint of the batch that holds
 * the tick stored, input cursors and the clock not told yet). */
enum { NODE_CRASH_NONE, NODE_CRASH_READ, NODE_CRASH_PUBLISH, NODE_CRASH_CKPT };

/* Attaches to the instance's clock and joins it as name; claims the event ring
 * ev.<name>. stop: the daemon's signal flag (waits end when it is set).
 * Returns 0 or negative errno with a message. */
int node_open(struct node *n, const char *name, const char *instance,
              const volatile sig_atomic_t *stop, struct hb_err *e);

/* Marks this node as the head of the chain: node_next waits for the clock. */
void node_set_head(struct node *n, bool head);

/* Sets the wait strategy for inputs and the clock (default spin-futex 5 us). */
void node_set_wait(struct node *n, enum shm_wait_kind kind, int64_t spin_ns);

/* Opens ring name as a reader called after the node. */
int node_input(struct node *n, struct node_in *in, const char *ring, struct hb_err *e);

/* Opens ring name as its producer. */
int node_output(struct node *n, struct node_out *out, const char *ring, struct hb_err *e);

/* Opens the checkpoint (after every node_input/node_output) and restores state
 * (user_size bytes) from it when it holds this run's state. Returns the first tick
 * to run (0 on a fresh start), or negative errno. */
int64_t node_restore(struct node *n, void *state, uint32_t user_size, struct hb_err *e);

/* The first tick of the batch to run after k-1 finished (k itself, or later for a
 * realtime head that is behind), or -1 when the run is over or stopped. The batch
 * ends at n->batch_last. The head waits for the clock to grant the whole batch. */
int64_t node_next(struct node *n, int64_t k);

/* node_next with a deadline: the first tick of the batch, -ETIMEDOUT at deadline_ns
 * (call again), or -ECANCELED when the run is over or stopped. For a head whose own
 * loop must not block for ever (an external controller's servo thread). */
int64_t node_next_until(struct node *n, int64_t k, int64_t deadline_ns);

/* Realtime, for a head that keeps its own time and must never wait (an external
 * controller): the frame due now, if it is k or later (the batch is that one frame),
 * -EAGAIN when the clock has not started or the frame due now is before k (this
 * period came early), -ECANCELED when the run is over or stopped. */
int64_t node_next_due(struct node *n, int64_t k);

/* Reads input tick k into msg. Returns NODE_FRESH, NODE_HELD (realtime: it did not
 * come in time, the last value is in msg), NODE_NONE (realtime: nothing ever came,
 * msg untouched), -ECANCELED (run stopped), -EPROTO (the ring is corrupt: a slot claims
 * a sample beyond its head; or, lockstep, the ring skipped tick k, a broken producer),
 * with n->err naming the ring and what is wrong: a restart would meet it again. */
int node_read(struct node *n, struct node_in *in, int64_t k, void *msg);

/* Latest sample of an input without waiting (realtime head reading feedback).
 * Returns 0 with msg and its tick, or -EAGAIN when there has never been one. */
int node_read_latest(struct node *n, struct node_in *in, void *msg, int64_t *tick);

/* Publishes msg (its tick field must be k) on out. Lockstep: waits while a reader
 * has not caught up. Realtime: never waits. Returns 0 or -ECANCELED. */
int node_publish(struct node *n, struct node_out *out, int64_t k, const void *msg);

/* Publishes an event on the node's event ring (in a batch: at node_commit). */
void node_event(struct node *n, int64_t k, int code, bool on, double value, const char *fmt,
                ...) __attribute__((format(printf, 6, 7)));

/* Commits state (user_size bytes) as the state after tick k (the batch's last),
 * publishes the batch's events, commits the input cursors and tells the clock. */
void node_commit(struct node *n, const void *state, int64_t k);

/* Shared memory of size bytes that survives a restart within the run (zeroed at the
 * start of a run), for state whose writes are idempotent per tick. name is unique
 * per node. Returns the memory or NULL (message in e). */
void *node_scratch(struct node *n, const char *name, uint32_t size, struct hb_err *e);

/* The state (user_size bytes) node name of instance last committed, read as an
 * observer (shm_ckpt_peek) while the instance exists: 1, 0 (nothing committed), or
 * negative errno with a message. */
int node_peek_state(const char *instance, const char *name, void *state, uint32_t user_size,
                    struct hb_err *e);

/* Detaches everything (the checkpoint stays for a restart). */
void node_close(struct node *n);

#endif
