/* runlog: a run.lcm read back into arrays, one per channel.
 *
 * logd writes every ring of a run to an LCM event log: channel "bench" once, first
 * (what the run was), then per tick "cmd", "drive", "state", "fb", "ctrl" and any
 * "event"s. The file format is LCM's (lcm_eventlog_write_event, what lcm-logplayer
 * reads): per event a 28-byte big-endian header (sync word 0xEDA1DA01, event number,
 * timestamp, channel length, data length), the channel name and the LCM-encoded data.
 *
 * runlog reads it with its own strict parser rather than LCM's reader, which resyncs
 * over garbage and treats a cut event as the end of the file: a log is a run's record,
 * and a corrupted or truncated one must say so. Every event is checked against the
 * file's length before anything is allocated; the bench record's numbers (rates,
 * end_tick) are range-checked; every message must decode with LCM's generated decoders
 * and carry a tick in 0 .. end_tick - 1 (data) or 0 .. end_tick (events), increasing
 * per data channel; its floating-point fields must be finite, its booleans 0 or 1, its
 * strings NUL-terminated; event numbers must run 0, 1, 2, .... Channels we do not know
 * are counted and skipped. A log whose data ends before end_tick is incomplete, unless
 * the controller ended the run early: then an HIL_EV_END event names the last tick
 * (l->end_event_tick), the data must end there, and no data may follow it.
 *
 * By default any of these is an error that names the byte offset, the event and where
 * the log ends against end_tick. With RUNLOG_PARTIAL the whole, valid events before
 * the first bad one are kept (an interrupted run, a file cut short) and l->note says
 * where it ends and why.
 *
 *     struct runlog l;
 *     if (runlog_load(&l, "runs/x/run.lcm", &e) < 0) die(e.msg);
 *     for (size_t i = 0; i < l.n[HIL_MSG_STATE]; i++) use(&runlog_state(&l)[i]);
 *     runlog_free(&l);
 *
 * Not thread-safe per struct runlog; separate ones may be used in parallel.
 */
#ifndef HIL_RUNLOG_RUNLOG_H
#define HIL_RUNLOG_RUNLOG_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "common/err.h"
#include "msg/msg.h"

/* The limits of a bench record, as scenario_load (scenario/scenario.c) enforces them
 * when a run starts. */
#define RUNLOG_MAX_TICKS 1000000000LL

/* runlog_load_flags: keep what is whole before a truncation or corruption, and accept
 * a log that ends before end_tick (l->note tells where it ends). */
#define RUNLOG_PARTIAL 1u
/* ... and the log is the run's own, that hil run's logd has just written into the run
 * directory it claimed: no other user's input, so it is bounded by RUNLOG_MAX_OWN, not
 * by INFILE_MAX_DATA (1 GiB: 4 minutes of a 10 kHz bench), and mapped, not copied. */
#define RUNLOG_OWN 2u
#define RUNLOG_MAX_OWN ((int64_t)1 << 36)

/* Axes beyond the first: a bench of several axes logs axis NAME's data on channels
 * "NAME.cmd", "NAME.state", ... (node/topo.h); the first axis's are the one-axis
 * channels, in data[]. */
#define RUNLOG_MAX_AXES 3
struct runlog_axis {
    char name[8];
    void *data[HIL_MSG_N];
    size_t n[HIL_MSG_N];
    size_t cap[HIL_MSG_N];
};

struct runlog {
    char path[256];
    bool have_bench;
    hil_bench_t bench;
    void *data[HIL_MSG_N]; /* arrays of the message structs, in log order */
    size_t n[HIL_MSG_N];
    size_t cap[HIL_MSG_N];
    int naxes;               /* 1 + the further axes seen */
    struct runlog_axis ax[RUNLOG_MAX_AXES]; /* ax[0] unused: axis 0 is data[] */
    uint64_t other_channels; /* events on channels we do not know (skipped) */
    uint64_t events;         /* events read (kept or skipped) */
    int64_t ticks;           /* last tick of any data channel + 1 (0: no data) */
    int64_t end_event_tick;  /* tick of the controller's HIL_EV_END, -1: none */
    bool complete;           /* the file read to its end and ticks == bench.end_tick, or
                                end_event_tick + 1 */
    char note[600];          /* RUNLOG_PARTIAL and !complete: where the log ends, why */
};

/* Loads path (a regular file of at most INFILE_MAX_DATA bytes) strictly. Returns 0,
 * -ENOENT or another errno of open (message names the path), -EINVAL (not an LCM log,
 * no bench record first, bad bench numbers, a corrupt or truncated event, a log that
 * ends before end_tick: the message names byte, event, channel and tick), -ENOMEM. */
int runlog_load(struct runlog *l, const char *path, struct hb_err *e);

/* As runlog_load, with RUNLOG_PARTIAL or 0. */
int runlog_load_flags(struct runlog *l, const char *path, unsigned flags, struct hb_err *e);

/* Parses a log held in memory (buf, len); name is used in messages. As
 * runlog_load_flags; for tests and the fuzzer. */
int runlog_parse(struct runlog *l, const uint8_t *buf, size_t len, const char *name,
                 unsigned flags, struct hb_err *e);

void runlog_free(struct runlog *l);

static inline const hil_cmd_t *runlog_cmd(const struct runlog *l)
{
    return l->data[HIL_MSG_CMD];
}
static inline const hil_drive_t *runlog_drive(const struct runlog *l)
{
    return l->data[HIL_MSG_DRIVE];
}
static inline const hil_state_t *runlog_state(const struct runlog *l)
{
    return l->data[HIL_MSG_STATE];
}
static inline const hil_fb_t *runlog_fb(const struct runlog *l)
{
    return l->data[HIL_MSG_FB];
}
static inline const hil_ctrl_t *runlog_ctrl(const struct runlog *l)
{
    return l->data[HIL_MSG_CTRL];
}
/* Axis a's messages of a kind (a = 0: the one-axis arrays above), and how many; NULL
 * and 0 for an axis the log does not have. */
static inline const void *runlog_axis_data(const struct runlog *l, int a, enum hil_msg_kind k,
                                           size_t *n)
{
    if (a == 0) {
        *n = l->n[k];
        return l->data[k];
    }
    if (a < 0 || a >= l->naxes) {
        *n = 0;
        return NULL;
    }
    *n = l->ax[a].n[k];
    return l->ax[a].data[k];
}

/* The index of axis name in the log (the first axis: "x" or whatever the scenario
 * calls it, always 0), or -1. */
int runlog_axis(const struct runlog *l, const char *name);

/* A view of l whose data channels (cmd, drive, state, fb, ctrl) are axis a's, its
 * events and bench record l's own: for the readers of one axis (hil log export --axis).
 * It borrows l's arrays: use it while l lives, and never runlog_free it. */
void runlog_axis_view(const struct runlog *l, int a, struct runlog *view);

static inline const hil_event_t *runlog_events(const struct runlog *l)
{
    return l->data[HIL_MSG_EVENT];
}

/* Frame rate of the run (from the bench record, always present after a load). */
static inline double runlog_frame_hz(const struct runlog *l)
{
    return l->have_bench ? l->bench.frame_hz : 0;
}

#endif
