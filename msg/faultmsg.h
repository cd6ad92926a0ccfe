/* faultmsg: the manual fault command as hil fault, hil scope and faultd speak it, and
 * the command log faultd's LCM thread writes it into (msg/faultlcm.h carries it on
 * LCM). faultd/faultcmd.h applies it to the fault state; its top comment has the
 * exactness rules, the event text and the log's protocol.
 *
 *     struct faultcmd c = {.kind = faultcmd_kind_parse("delay"), .on = true};
 *     if (faultcmd_value(&c, 2.5, 10000, err, sizeof err) < 0)   // 2.5 ms
 *         fprintf(stderr, "hil fault: %s\n", err);
 */
#ifndef HIL_MSG_FAULTMSG_H
#define HIL_MSG_FAULTMSG_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "msg/msg.h"
#include "scenario/scenario.h"

/* The kinds of enum scen_fault_kind, and the delay line's length in frames (faultd's,
 * faultd/faults.h, which checks both against its own). */
#define FAULTCMD_KINDS 7
#define FAULTCMD_DELAY_FRAMES (SCEN_DELAY_MAX_FRAMES + 1)

struct faultcmd {
    int kind;    /* enum scen_fault_kind */
    bool on;
    int channel; /* enum scen_channel; 0: the kind's default (see above) */
    double value; /* delay [s], sigma [m], p, limit [V]; ignored by the others */
};

/* Makes c exact (see above). Returns 0, or -EINVAL (c unchanged) for an unknown kind or
 * channel, or a value that is not a finite number. */
int faultcmd_normalize(struct faultcmd *c, uint32_t frame_hz);

/* A command's number as hil fault and hil scope take it, in their units (delay ms,
 * noise sigma um, dropout p, saturation limit V), checked against what faultd does
 * (frame_hz: its delay line's length; 0: unknown, the delay's length not checked)
 * and turned into c->value (SI).
 * Returns 0, or -EINVAL with the reason in err: not a finite number, or outside
 * 0..the delay line, 0..1e6 um, 0..1, 0..100 V (faultd would clip those silently). */
int faultcmd_value(struct faultcmd *c, double v, uint32_t frame_hz, char *err, size_t errlen);

/* The command a manual fault event records. Returns 0, or -ENOENT when ev is not one
 * (another code, another source than faultd, or a scenario fault's text). */
int faultcmd_from_event(const hil_event_t *ev, struct faultcmd *c);

/* "collision" .. "stuck" to the kind (-EINVAL for another word); channel names
 * "motor", "scale", "both" to enum scen_channel (-EINVAL). */
int faultcmd_kind_parse(const char *name);
int faultcmd_channel_parse(const char *name);
const char *faultcmd_channel_name(int channel); /* "" for 0 */

/* The feedback path's kinds act on channels; collision and saturation on the command. */
static inline bool faultcmd_feedback_kind(int kind)
{
    return kind >= SCEN_FAULT_ENCODER_LOSS;
}

/* The command log in shared memory (see above). Its size: FAULTCMD_LOG_BYTES. */
#define FAULTCMD_LOG_CAP 256
struct faultcmd_entry {
    _Atomic int64_t applied; /* tick + 1 it was applied at; 0: not yet */
    struct faultcmd c;
};
struct faultcmd_log {
    _Atomic uint64_t written; /* entries appended; entry i is in slot i % CAP */
    _Atomic uint64_t taken;   /* entries the tick loop has taken and committed */
    _Atomic uint64_t dropped; /* pushes refused because the log was full */
    int64_t last_seq;         /* the writer's: the highest command seq it accepted, so a
                                 copy of a command is told after a restart of faultd */
    uint64_t pad_[4];
    struct faultcmd_entry e[FAULTCMD_LOG_CAP];
};
#define FAULTCMD_LOG_BYTES sizeof(struct faultcmd_log)

/* Writer (one thread). Returns 0, or -ENOSPC when the tick loop is FAULTCMD_LOG_CAP
 * entries behind (the command is dropped and counted). */
int faultcmd_log_push(struct faultcmd_log *log, const struct faultcmd *c);

/* A line of faultd's replay script (faultd/faultcmd.h, "Script"), which hil run
 * --replay-faults writes and faultd reads: "TICK KIND on|off CHANNEL VALUE", VALUE as
 * a C hex float (exact). */
struct faultcmd_line {
    int64_t tick;
    struct faultcmd c;
};

/* Writes one script line. Returns 0 or -EIO. */
int faultcmd_script_write(FILE *f, int64_t tick, const struct faultcmd *c);

#endif
