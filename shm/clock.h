/* clock: the bench's one master clock (docs/architecture.md, "The clock").
 *
 * Bench time is an integer tick (one frame, 1/frame_hz). The clock segment
 * /hil.<instance>.clock holds `released`, the highest tick participants may work
 * on, and one record per participant (name, pid, heartbeat, last tick done,
 * overruns). Two modes:
 *   lockstep  tick k+1 is released only when every participant has finished tick
 *             k. The last participant to finish releases it (no extra hop through
 *             a master), so the bench runs as fast as the machine allows, and
 *             deterministically. A participant that dies holds the clock where it
 *             stopped until it is restarted and rejoins under its name.
 *   realtime  the master releases tick k at epoch + k * period on CLOCK_MONOTONIC;
 *             a participant that finishes tick k after tick k+1 was released
 *             counts an overrun.
 * The run ends after end_tick - 1: waiting for end_tick returns -ECANCELED, as
 * does any wait after shm_clock_stop(). The controller may end it earlier, at the end
 * of a batch (shm_clock_end_at): an external controller ends the run when its
 * program ends, which no end_tick fixed at creation can know.
 *
 * Batches (the loop's lookahead, docs/architecture.md "Lookahead"). With a horizon
 * H > 1 the ticks are granted a batch at a time: tick 0 alone, then 1 .. H-1, then
 * every aligned H ticks (H .. 2H-1, ...). H is the controller's servo cycle: between
 * two servo frames nothing that one stage computes changes what another computes,
 * so a whole batch can pass through the chain in one hop per stage. Tick 0 is a
 * batch of its own because the controller takes its start from the feedback of
 * frame 0 at frame 1. Every participant works a batch through and calls
 * shm_clock_done once, for its last tick.
 *   lockstep  `released` keeps its meaning (every participant has finished
 *             released - 1); a participant may work up to shm_clock_granted(), the
 *             end of the batch that holds the released tick.
 *   realtime  the master releases a batch's last tick at the batch's first tick's
 *             due time; the batch must be done before the next batch is due, and
 *             the latency histogram counts batches (from their due time).
 * H = 1 is the per-frame clock.
 *
 * Who calls what: the supervisor creates the clock, reserves the participants it
 * will start (so tick 0 waits for all of them), starts it, in realtime mode
 * releases ticks, and watches shm_clock_status() to tell a dead participant from a
 * slow one. Each participant joins by name once per process and then loops
 * wait(k) / work / done(k).
 *
 *     shm_clock_join(&c, "plantd", &me, &e);
 *     for (int64_t k = resume; shm_clock_wait(&c, me, k, &w, SHM_DEADLINE_NONE) == 0; k++) {
 *         step(k);
 *         shm_clock_done(&c, me, k);
 *     }
 */
#ifndef HIL_SHM_CLOCK_H
#define HIL_SHM_CLOCK_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>

#include "common/err.h"
#include "shm/seg.h"
#include "shm/wait.h"

#define SHM_CLOCK_VERSION 5
#define SHM_CLOCK_MAX_PARTS 16
#define SHM_CLOCK_NAME_MAX 24
#define SHM_CLOCK_LAT_BINS 4096
#define SHM_CLOCK_KEY_BYTES 32

enum shm_clock_mode { SHM_CLOCK_LOCKSTEP = 1, SHM_CLOCK_REALTIME = 2 };

struct shm_clock_part {
    _Atomic uint32_t state;    /* free, reserved (not joined yet), joined */
    _Atomic int32_t pid;       /* process of the latest join */
    _Atomic uint32_t joins;    /* joins so far; restarts = joins - 1 */
    uint32_t pad_;
    _Atomic int64_t done;      /* last tick finished, -1 none */
    _Atomic int64_t beat_ns;   /* CLOCK_MONOTONIC of its last sign of life */
    _Atomic uint64_t overruns; /* realtime: ticks finished after the next was due */
    _Atomic int64_t worst_late_ns; /* realtime: the latest a tick was finished */
    char name[SHM_CLOCK_NAME_MAX];
    uint8_t pad2_[56];
};
_Static_assert(sizeof(struct shm_clock_part) == 2 * SHM_CACHELINE, "two lines a participant");

struct shm_clock_hdr {
    struct shm_seg_hdr seg;
    uint32_t mode;         /* enum shm_clock_mode */
    uint32_t frame_hz;
    uint32_t plant_hz;
    uint32_t horizon;      /* frames per batch (the lookahead, >= 1; see "Batches") */
    int64_t end_tick;      /* ticks 0 .. end_tick-1 run; INT64_MAX: until stopped */
    _Atomic int64_t epoch_ns; /* realtime: CLOCK_MONOTONIC time of tick 0 */
    _Alignas(SHM_CACHELINE) _Atomic int64_t released; /* -1 before start */
    _Atomic uint32_t futex;
    _Atomic uint32_t waiters;
    _Atomic uint32_t started;
    _Atomic uint32_t stop;
    _Atomic int64_t end_at; /* shm_clock_end_at: the run's end, end_tick until then */
    _Atomic int64_t end_req; /* realtime: the end the controller asked for (its last
                                tick), INT64_MAX: none; the releaser applies it */
    /* The run's secret: 32 random bytes, new with every clock. Messages that cross LCM
     * (fault commands, the lcm I/O driver) carry a MAC with it (msg/auth.h), and the
     * segment's 0600 keeps it to the bench's user: a datagram from anyone else is
     * told apart. */
    uint8_t key[SHM_CLOCK_KEY_BYTES];
    _Alignas(SHM_CACHELINE) struct shm_clock_part parts[SHM_CLOCK_MAX_PARTS];
    /* Realtime: each participant's frame latency, from the tick's due time to its
     * shm_clock_done, in 1 us bins (the last bin: that or more). Written only by the
     * participant, kept across its restarts. */
    _Alignas(SHM_CACHELINE) _Atomic uint32_t lat_hist[SHM_CLOCK_MAX_PARTS][SHM_CLOCK_LAT_BINS];
};

struct shm_clock_spec {
    enum shm_clock_mode mode;
    uint32_t frame_hz;
    uint32_t plant_hz;
    int64_t end_tick;
    uint32_t horizon; /* frames per batch; 0 or 1: one frame at a time */
};

struct shm_clock {
    struct shm_seg seg;
    struct shm_clock_hdr *h;
};

enum shm_part_health {
    SHM_PART_DONE = 0,      /* finished the released tick */
    SHM_PART_WORKING = 1,   /* alive, on the released tick, heartbeat fresh */
    SHM_PART_STALLED = 2,   /* alive but no heartbeat for longer than stale_ns */
    SHM_PART_DEAD = 3,      /* its process is gone */
    SHM_PART_NOT_JOINED = 4 /* reserved, never joined */
};

struct shm_clock_part_status {
    char name[SHM_CLOCK_NAME_MAX];
    int32_t pid;
    int64_t done;
    uint64_t overruns;
    int64_t worst_late_ns;
    uint32_t restarts;
    int64_t beat_age_ns;
    enum shm_part_health health;
};

int shm_clock_create(struct shm_clock *c, const char *name, const struct shm_clock_spec *spec,
                     struct hb_err *e);
/* Attaches (shm_seg_attach) and checks the clock's own numbers: a mode, rates and an
 * end a daemon can divide by and count to. Returns 0, or the errors of shm_seg_attach
 * and -EPROTO naming the field. */
int shm_clock_attach(struct shm_clock *c, const char *name, struct hb_err *e);

/* What never changes in a running clock: the segment header, the mode, the rates, the
 * end and the epoch. The supervisor takes a copy after shm_clock_start and compares
 * it now and then (shm_clock_verify), so that a header overwritten under a running
 * bench is noticed, not run on. */
struct shm_clock_fixed {
    struct shm_seg_hdr seg;
    uint32_t mode, frame_hz, plant_hz, horizon;
    int64_t end_tick, epoch_ns;
};

void shm_clock_fixed_of(const struct shm_clock *c, struct shm_clock_fixed *out);

/* 0 when c still has the fixed fields of want and its released tick lies in
 * -1 .. end_tick - 1; else -EPROTO naming the first field that changed, its value
 * and the one expected. */
int shm_clock_verify(const struct shm_clock *c, const struct shm_clock_fixed *want,
                     struct hb_err *e);
void shm_clock_close(struct shm_clock *c);

/* A unique id of this clock's incarnation (checkpoints of another run are ignored). */
uint64_t shm_clock_run_id(const struct shm_clock *c);

/* The run's secret (see the header's key): copied into out. */
void shm_clock_key(const struct shm_clock *c, uint8_t out[SHM_CLOCK_KEY_BYTES]);

/* Period of a frame [ns] (rounded). */
int64_t shm_clock_period_ns(const struct shm_clock *c);

/* Supervisor: reserves a participant record. Returns its index, -EEXIST, -ENOSPC. */
int shm_clock_reserve(struct shm_clock *c, const char *pname, struct hb_err *e);

/* Supervisor: starts the run (realtime: tick 0 is due at epoch_ns). Lockstep releases
 * tick 0 once every reserved participant has joined. Returns 0. */
int shm_clock_start(struct shm_clock *c, int64_t epoch_ns);

/* Supervisor (realtime): releases ticks up to tick (never past end_tick - 1), after
 * applying an end the controller asked for (shm_clock_end_at). One thread releases. */
void shm_clock_release(struct shm_clock *c, int64_t tick);

/* The controller (the head of the chain): the run ends after tick last, on its word.
 * Later ticks are never released, waits for them return -ECANCELED, and
 * shm_clock_end_tick says where the run ends; the participants finish what was
 * granted and leave as at end_tick. The end only moves earlier.
 *   lockstep  last must end a batch no participant may have passed: at least the
 *             granted tick. The head calls it while it works on that batch, before it
 *             publishes anything of it, so every stage downstream reads the new end
 *             before its last input; nobody releases past it meanwhile, since the head
 *             has not finished the batch. Returns 0, or -EINVAL (not the end of a
 *             batch, or before the granted tick).
 *   realtime  the supervisor's clock thread releases by time, concurrently: the call
 *             only asks, and that thread ends the run at the end of the batch that holds
 *             last or of the one it released last, whichever is later, so no release
 *             can overtake the end (shm_clock_release applies it). Returns 0. */
int shm_clock_end_at(struct shm_clock *c, int64_t last);

/* The tick the run ends before: end_tick, or last + 1 of shm_clock_end_at. */
int64_t shm_clock_end_tick(const struct shm_clock *c);

/* Supervisor: ends the run now; every wait returns -ECANCELED. */
void shm_clock_stop(struct shm_clock *c);

/* Participant: joins under pname (a reserved record, a record of an earlier process
 * of the same name, or a free one). *idx is the record; the return value is the last
 * tick that name finished (-1: none), where a restarted process resumes. Negative
 * errno: -EBUSY (the name is held by another live process), -ENOSPC, -EINVAL. */
int64_t shm_clock_join(struct shm_clock *c, const char *pname, int *idx, struct hb_err *e);

/* Participant: frees its record (it no longer holds the clock). */
void shm_clock_leave(struct shm_clock *c, int idx);

/* Participant: waits until tick is released. Returns 0; -ECANCELED when the run is
 * over (tick >= end_tick) or stopped; -ETIMEDOUT at deadline_ns. Keeps the heartbeat
 * fresh while waiting. */
int shm_clock_wait(struct shm_clock *c, int idx, int64_t tick, const struct shm_wait *w,
                   int64_t deadline_ns);

/* Participant: tick is finished (with a horizon: the last tick of its batch).
 * Lockstep: releases the next tick when it was the last one. Realtime: counts an
 * overrun when tick+1 was already due. Returns 1 when it counted an overrun, else 0. */
int shm_clock_done(struct shm_clock *c, int idx, int64_t tick);

/* Participant: shows a sign of life without finishing a tick (long waits). */
void shm_clock_beat(struct shm_clock *c, int idx);

/* Realtime: participant idx's frame latency histogram (SHM_CLOCK_LAT_BINS bins of
 * 1 us, the last one open-ended) copied into out; returns the number of frames. */
uint64_t shm_clock_latency_hist(const struct shm_clock *c, int idx, uint64_t *out);

/* The released tick (-1 before the start). */
int64_t shm_clock_released(const struct shm_clock *c);

/* The highest tick a participant may work on now (lockstep: the end of the batch of
 * the released tick; realtime: the released tick). -1 before the start. */
int64_t shm_clock_granted(const struct shm_clock *c);

/* Whether shm_clock_stop() was called. */
bool shm_clock_stopped(const struct shm_clock *c);

/* Realtime: CLOCK_MONOTONIC time of tick 0 (set by shm_clock_start). */
int64_t shm_clock_epoch_ns(const struct shm_clock *c);

/* The last tick participant idx finished (-1: none). */
int64_t shm_clock_part_done(const struct shm_clock *c, int idx);

/* Whether every participant (reserved or joined) has finished tick: then all its
 * outputs and events are out. A reader off the clock (logd) asks this. */
bool shm_clock_all_done(const struct shm_clock *c, int64_t tick);

/* Frames per batch (>= 1). */
uint32_t shm_clock_horizon(const struct shm_clock *c);

/* The last tick of the batch that holds tick k (k itself when the horizon is 1),
 * never past end_tick - 1 when k is before it. */
int64_t shm_clock_batch_end(const struct shm_clock *c, int64_t k);

/* The first tick of the batch that holds tick k. */
int64_t shm_clock_batch_start(const struct shm_clock *c, int64_t k);

/* The slot index of participant name (reserved or joined), for
 * shm_clock_latency_hist; -1 when there is none. */
int shm_clock_part_index(const struct shm_clock *c, const char *name);

/* Fills up to max records; returns how many participants there are. */
int shm_clock_status(const struct shm_clock *c, struct shm_clock_part_status *out, int max,
                     int64_t stale_ns);

/* Writes one line naming every participant that holds the released tick back and
 * why (dead with its pid, stalled, working). Returns how many hold it. */
int shm_clock_describe_holdup(const struct shm_clock *c, int64_t stale_ns, char *buf,
                              size_t len);

#endif
