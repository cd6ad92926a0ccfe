/* logger: logd's work (logd/main.c is its wiring). It records every logged ring of
 * a bench instance to an LCM event log and publishes decimated telemetry over LCM.
 *
 * run.lcm is a standard LCM log (lcm-logplayer plays it): first a "bench" record, then
 * per tick the data channels cmd, drive, state, fb, ctrl and the tick's events.
 *
 * Lockstep mode: the logger is a reader of every ring (the supervisor reserved it),
 * so the log is complete; it writes tick by tick in a fixed order with the bench time
 * as the timestamp, so two runs of a scenario give byte-identical logs. It is not a
 * clock participant: it never holds the loop back per tick; only a full ring (4096
 * frames behind) would make a producer wait. Its position (file offset, event count,
 * ring cursors) is checkpointed every LOGD_COMMIT_TICKS ticks after a flush; a
 * logger killed and restarted keeps the file up to the checkpoint and rewrites what
 * follows, byte for byte.
 * Realtime mode: a tap on every ring, never waited for; it writes what it gets with
 * wall-clock timestamps and logs how many samples it lost (HIL_EV_TAP_LOST).
 * Telemetry: the state, ctrl and event messages (decimated to telemetry_hz; events
 * all), and with each decimated ctrl the run's figures so far (logd/figures.h).
 *
 * LCM's C API only: it has no flush, so a commit flushes the stream of LCM's public
 * struct (its FILE) and checks the file's size against the bytes written; and it numbers
 * a log's events from 0 and cannot continue a file, so a restart copies the committed
 * events into a new log and puts it in the old one's place (logger.c, resume_log).
 * A write of the file that fails (ENOSPC, EIO, ...) is no crash: the logger stops with
 * the file and the errno in L->err and L->log_failed set, and cuts the file back to its
 * last commit; logd then exits with DAEMON_EXIT_FATAL (node/daemon.h), not restarted.
 *
 *     struct logd_cfg cfg = {.instance = "x", .out = "run.lcm", .s = &scenario,
 *                            .lcm_url = "none", .stop = &daemon_stop};
 *     static struct logd L;
 *     if (logd_open(&L, &cfg, &e) == 0) { rc = logd_run(&L); rc2 = logd_close(&L); }
 */
#ifndef HIL_LOGD_LOGGER_H
#define HIL_LOGD_LOGGER_H

#include <lcm/eventlog.h>
#include <lcm/lcm.h>
#include <signal.h>
#include <stdbool.h>
#include <stdint.h>

#include "common/err.h"
#include "logd/figures.h"
#include "node/topo.h"
#include "runlog/writer.h"
#include "scenario/scenario.h"
#include "shm/ckpt.h"
#include "shm/clock.h"
#include "shm/ring.h"

#define LOGD_COMMIT_TICKS 256
#define LOGD_POLL_NS 500000
#define LOGD_MAX_RINGS 32

struct logd_ring {
    const struct topo_ring *t;
    char name[TOPO_NAME_MAX];    /* the ring's ("y.state") */
    char channel[TOPO_NAME_MAX]; /* its LCM channel: the message type's, prefixed by the
                                    axis beyond the first ("y.state"); events: "event" */
    int axis;
    struct shm_ring ring;
    struct shm_ring_consumer c;
    bool data; /* one sample per tick */
    uint64_t lost_logged;
};

struct logd_ck {
    int64_t next_tick;   /* lockstep: the next tick to write */
    int64_t offset;      /* bytes of run.lcm committed */
    int64_t eventnum;    /* events written */
    int32_t wrote_bench;
    int32_t pad_;
    uint64_t cursor[LOGD_MAX_RINGS];
    uint64_t lost[LOGD_MAX_RINGS];
    struct figures fig; /* counted up to next_tick, as the log */
};

struct logd {
    const volatile sig_atomic_t *stop;
    struct shm_clock clock;
    struct logd_ring r[LOGD_MAX_RINGS];
    int nr;
    struct runlog_writer w; /* the log's records; w.written: the next checkpoint's offset */
    char path[4096]; /* of the log */
    struct shm_ckpt ckpt;
    struct logd_ck ck;
    bool lockstep;
    int64_t end_tick;
    struct shm_clock_fixed fx; /* the clock's mode and rates */
    double tick_us;
    struct shm_wait wait;
    lcm_t *lcm;
    char prefix[80];
    int64_t decim;
    int64_t last_pub;
    struct hb_err err; /* why logd_run or logd_close failed */
    bool log_failed;    /* the file failed (a write, a flush, its size): not a crash to
                           restart from, the next logger would meet the same disk */
};

struct logd_cfg {
    const char *instance;
    const char *out;          /* the LCM log to write */
    const struct scenario *s; /* its seed, and the figures' targets */
    const char *lcm_url;      /* telemetry; NULL: $LCM_DEFAULT_URL or LCM's default;
                                 "none": off */
    double telemetry_hz;      /* <= 0: none */
    const volatile sig_atomic_t *stop; /* set: the logger ends, flushing */
};

/* Attaches to the instance's clock and logged rings, restores its checkpoint (a
 * restart keeps out up to it) and opens out. Returns 0 or negative errno with a
 * message. */
int logd_open(struct logd *L, const struct logd_cfg *cfg, struct hb_err *e);

/* Writes until the run's end (or a stop). Returns 0, -ECANCELED (stopped), or negative
 * errno with the message in L->err: the file's own errno (-ENOSPC, -EIO, -EDQUOT, ...;
 * L->log_failed is then set, as it is when logd_open fails on the file), -EPROTO (a ring
 * skipped a tick). */
int logd_run(struct logd *L);

/* After logd_run: writes what is still in the rings (a stopped run's last ticks),
 * commits, publishes the last figures and closes. ran: logd_run's result. After a
 * failure of the file it cuts the file back to its last commit, so that it holds whole
 * events only. Returns 0 or negative errno (the message in L->err). */
int logd_close(struct logd *L, int ran);

#endif
