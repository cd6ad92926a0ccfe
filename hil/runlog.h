/* runlog: a run.lcm read back into arrays, one per channel.
 *
 * logd writes every ring of a run to an LCM event log: channel "bench" once (what
 * the run was), then per tick "cmd", "drive", "state", "fb", "ctrl" and any "event"s.
 * runlog_load decodes the whole file with LCM's own reader and generated decoders;
 * channels it does not know are counted and skipped, an event that does not decode
 * is an error naming its event number.
 *
 *     struct runlog l;
 *     if (runlog_load(&l, "runs/x/run.lcm", &e) < 0) die(e.msg);
 *     for (size_t i = 0; i < l.n[HIL_MSG_STATE]; i++) use(&runlog_state(&l)[i]);
 *     runlog_free(&l);
 */
#ifndef HIL_HIL_RUNLOG_H
#define HIL_HIL_RUNLOG_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "common/err.h"
#include "msg/msg.h"

struct runlog {
    char path[256];
    bool have_bench;
    hil_bench_t bench;
    void *data[HIL_MSG_N]; /* arrays of the message structs, in log order */
    size_t n[HIL_MSG_N];
    size_t cap[HIL_MSG_N];
    uint64_t other_channels; /* events on channels we do not know (skipped) */
    uint64_t events;         /* all events in the file */
};

/* Returns 0, -ENOENT, -EINVAL (not an LCM log, or an event that does not decode),
 * -ENOMEM. */
int runlog_load(struct runlog *l, const char *path, struct hil_err *e);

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
static inline const hil_event_t *runlog_events(const struct runlog *l)
{
    return l->data[HIL_MSG_EVENT];
}

/* Frame rate of the run (from the bench record; 0 if there is none). */
static inline double runlog_frame_hz(const struct runlog *l)
{
    return l->have_bench ? l->bench.frame_hz : 0;
}

#endif
