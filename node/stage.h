/* stage: one daemon's work behind one contract (docs/architecture.md, "Stages").
 *
 * plantd, faultd, iod and ctrld are each a stage. node_run() runs a stage as a bench
 * daemon: its own process, its ports on the instance's rings, its state in a
 * checkpoint, paced by the clock. loop/ chains the same stages in one process with
 * their ports in memory. A run of either gives the same messages and events, because
 * the same code makes them. A stage is also the way to replace a daemon: write one,
 * give it a main.c that calls node_run, and name its binary in the scenario
 * (examples/rigidd: a rigid mass with viscous friction in place of plantd).
 *
 * The contract, in the order node_run calls it:
 *   init      from the scenario (NULL for a stage that needs none, e.g. plantd
 *             --params): open the ports (stage_input, stage_output, by ring
 *             name from node/topo.c; each returns the port's index), get scratch
 *             memory, initialise the model, and point state/state_size at the bytes
 *             that are the stage's state between batches. Nothing is read or
 *             published yet.
 *   load      (may be NULL) the state bytes were restored from the checkpoint, or
 *             are the fresh ones: put them into the model. io->restarted tells
 *             which; events raised here belong to io->first_tick or later.
 *   paths     frames first .. last of a batch (docs/architecture.md, "Lookahead"),
 *             path after path. A path reads its inputs with stage_read (or stage_in,
 *             in place), writes with stage_publish (building the message where
 *             stage_out says) and raises events with stage_event, frame by frame in
 *             tick order. Path p of frame k+1 must not depend on a later path of
 *             frame k (path 0 of the whole batch runs before path 1 of its first
 *             frame). A path returns 0, or negative errno to end the stage.
 *   save      (may be NULL) the batch is done: copy the model into the state bytes,
 *             which are then checkpointed.
 *   close     (may be NULL) free what init took.
 * Determinism is what makes a stage restartable: the outputs of a batch depend only on
 * the state before it and the inputs, so a stage killed inside a batch and restarted
 * recomputes the batch, and node skips what it had already published.
 *
 * The ring ABI a replacement must keep: every message starts with its int64 tick
 * (msg/msg.h, the LCM types in msg/); a stage publishes exactly one message per
 * tick on each output, for ticks in order (in realtime mode it may skip ticks); its
 * events carry the tick they belong to.
 */
#ifndef HIL_NODE_STAGE_H
#define HIL_NODE_STAGE_H

#include <errno.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "common/err.h"
#include "msg/msg.h"
#include "scenario/scenario.h"
#include "shm/wait.h"

#define STAGE_MAX_PATHS 2
#define STAGE_MAX_PORTS 16
#define STAGE_SLOT_BYTES 240 /* at least the largest ring message (msg/msg.h) */

struct stage_io;
struct stage;
struct node;

struct stage_ops {
    const char *name; /* its clock participant, checkpoint and event ring (ev.<name>) */
    bool head;        /* paced by the clock rather than by an input (the controller) */
    int cpu;          /* realtime with rt_pin: the CPU to pin it to */
    int (*init)(struct stage *st, const struct scenario *s, struct stage_io *io,
                struct hb_err *e);
    void (*load)(void *self, struct stage_io *io);
    int npaths;
    int (*path[STAGE_MAX_PATHS])(void *self, struct stage_io *io, int64_t first, int64_t last);
    void (*save)(void *self);
    void (*close)(void *self);
};

struct stage {
    const struct stage_ops *ops;
    void *self;
    void *state;         /* set by init */
    uint32_t state_size;
    /* Its participant name when it is not ops->name: a stage that runs once per axis
     * ("plantd.y", node/topo.h) */
    const char *name;
};

/* Where a stage's ports lead: the rings of a bench instance (node_run) or memory
 * (loop/). Stages use it only through the functions below. */
struct stage_io_ops {
    int (*input)(struct stage_io *io, const char *ring, struct hb_err *e);
    int (*output)(struct stage_io *io, const char *ring, struct hb_err *e);
    int (*read)(struct stage_io *io, int port, int64_t k, void *msg);
    int (*read_latest)(struct stage_io *io, int port, void *msg, int64_t *tick);
    int (*publish)(struct stage_io *io, int port, int64_t k, const void *msg);
    void (*event)(struct stage_io *io, int64_t k, int code, bool on, double value,
                  const char *text);
    void *(*scratch)(struct stage_io *io, const char *name, uint32_t size, struct hb_err *e);
};

/* A sample of a ring kept in plain memory (loop/): tick k is in slot k & slot_mask of
 * its port. stage_read and stage_publish copy such a slot themselves, with the
 * message's size known where they are called, rather than through ops: in one
 * process the call and a copy of a size read at run time cost more than most
 * stages' work. */
struct stage_slot {
    int64_t tick; /* of msg; INT64_MIN before the first */
    _Alignas(16) unsigned char msg[STAGE_SLOT_BYTES];
};
_Static_assert(sizeof(struct stage_slot) == 256, "a power of two: a slot's address is a shift");

struct stage_io {
    const struct stage_io_ops *ops;
    struct stage_slot *slots[STAGE_MAX_PORTS]; /* per port, or NULL: through ops */
    uint32_t slot_mask;                        /* slots per port - 1 (a power of two) */
    const char *name;   /* the stage's */
    bool lockstep;
    bool restarted;     /* this process resumed a checkpoint (always false in loop/) */
    int64_t first_tick; /* the first tick this process runs */
    int64_t end_tick;
    uint32_t horizon;   /* frames per batch */
    uint32_t frame_hz, plant_hz;
    struct node *node;  /* the daemon's node, for drivers that need the process (CAN,
                           LCM); NULL in loop/ */
};

/* Opens ring as an input (a reader called after the stage) / output (its producer).
 * Returns the port index, or negative errno with a message. */
static inline int stage_input(struct stage_io *io, const char *ring, struct hb_err *e)
{
    return io->ops->input(io, ring, e);
}

static inline int stage_output(struct stage_io *io, const char *ring, struct hb_err *e)
{
    return io->ops->output(io, ring, e);
}

enum { NODE_FRESH = 0, NODE_HELD = 1, NODE_NONE = 2 };

/* The input of tick k: NODE_FRESH (0), NODE_HELD (1: realtime, it came too late, the
 * last value is in msg), NODE_NONE (2: realtime, nothing ever came), or negative
 * errno (-ECANCELED: the run stopped; -EPROTO: a slot holds another tick, a wiring
 * bug). Lockstep waits for it. msg points to the port's message type: its size is
 * what is copied from a slot. */
#define stage_read(io, port, k, msg)                                                           \
    stage_read_size((io), (port), (k), (msg), STAGE_MSG_SIZE(msg))

/* sizeof *msg, refused at compile time for a pointer to void (GNU C would say 1): every
 * message starts with its int64 tick. */
#define STAGE_MSG_SIZE(msg)                                                                    \
    (sizeof *(msg) + 0 * sizeof(char[sizeof *(msg) >= sizeof(int64_t) ? 1 : -1]))

static inline int stage_read_size(struct stage_io *io, int port, int64_t k, void *msg,
                                  size_t size)
{
    const struct stage_slot *s = io->slots[port];
    if (!s)
        return io->ops->read(io, port, k, msg);
    s += k & io->slot_mask;
    if (s->tick != k)
        return -EPROTO;
    memcpy(msg, s->msg, size);
    return NODE_FRESH;
}

/* The input of tick k where it is: a pointer to the port's message, valid until the
 * path returns. Where the port is memory (loop/) that is its slot, with nothing
 * copied; else stage_read reads it into buf, which keeps what the caller put there
 * when nothing came (NODE_NONE). *rc: what stage_read returns. */
static inline const void *stage_in(struct stage_io *io, int port, int64_t k, void *buf, int *rc)
{
    const struct stage_slot *s = io->slots[port];
    if (!s) {
        *rc = io->ops->read(io, port, k, buf);
        return buf;
    }
    s += k & io->slot_mask;
    *rc = s->tick == k ? NODE_FRESH : -EPROTO;
    return s->msg;
}

/* Where to build the message of tick k on an output, to hand to stage_publish: the
 * port's slot where the port is memory (stage_publish then copies nothing), else buf.
 * Every field is the caller's to set. */
static inline void *stage_out(struct stage_io *io, int port, int64_t k, void *buf)
{
    return io->slots[port] ? io->slots[port][k & io->slot_mask].msg : buf;
}

/* The newest sample of an input without waiting (realtime). 0, or -EAGAIN. */
static inline int stage_read_latest(struct stage_io *io, int port, void *msg, int64_t *tick)
{
    return io->ops->read_latest(io, port, msg, tick);
}

/* Publishes msg (its tick field is k; msg points to the port's message type, as for
 * stage_read, or is what stage_out gave). 0, or -ECANCELED. */
#define stage_publish(io, port, k, msg)                                                        \
    stage_publish_size((io), (port), (k), (msg), STAGE_MSG_SIZE(msg))

static inline int stage_publish_size(struct stage_io *io, int port, int64_t k, const void *msg,
                                     size_t size)
{
    struct stage_slot *s = io->slots[port];
    if (!s)
        return io->ops->publish(io, port, k, msg);
    s += k & io->slot_mask;
    if (msg != s->msg)
        memcpy(s->msg, msg, size);
    s->tick = k;
    return 0;
}

/* An event of tick k on the stage's event ring (source: the stage's name). */
static inline void stage_event(struct stage_io *io, int64_t k, int code, bool on, double value,
                               const char *fmt, ...) __attribute__((format(printf, 6, 7)));
static inline void stage_event(struct stage_io *io, int64_t k, int code, bool on, double value,
                               const char *fmt, ...)
{
    char text[sizeof(((hil_event_t *)0)->text)];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    io->ops->event(io, k, code, on, value, text);
}

/* Memory of size bytes, zero at the start of a run, that survives a restart of the
 * daemon within the run: for state whose writes are idempotent per tick. NULL (with
 * a message) when there is none. */
static inline void *stage_scratch(struct stage_io *io, const char *name, uint32_t size,
                                  struct hb_err *e)
{
    return io->ops->scratch(io, name, size, e);
}

/* How node_run runs a stage as a daemon. */
struct node_run_cfg {
    const char *instance;
    const struct scenario *s;  /* the stage's init gets it; its [bench] wait too */
    long ticks;                /* exit after that many ticks (tests); 0: the run's end */
    bool wait_set;             /* use wait/spin_ns, not the scenario's */
    enum shm_wait_kind wait;
    int64_t spin_ns;
    /* Called once the state is loaded, before the first batch (may be NULL): where a
     * daemon starts what it has beside the stage (faultd's LCM listener). */
    void (*started)(void *arg);
    /* Called after the last batch, before the ports and scratch memory go (may be
     * NULL): where it stops what started began. */
    void (*stopping)(void *arg);
    void *arg;
};

/* Runs the stage as the bench daemon of cfg->instance until the run ends or a
 * SIGTERM: joins the clock, opens the ports, restores the checkpoint, works batch
 * after batch and commits each. Prints its errors prefixed by the stage's name.
 * Returns the process's exit status (0: the run ended or it was stopped). */
int node_run(struct stage *st, const struct node_run_cfg *cfg);

#endif
