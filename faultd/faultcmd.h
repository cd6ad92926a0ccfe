/* faultcmd: faults switched by hand while a bench runs (hil scope's buttons), as pure
 * logic; the command itself and its log are msg/faultmsg.h, the LCM side that receives
 * them msg/faultlcm.h.
 *
 * A command names a fault kind, on or off, the feedback channels and the kind's
 * number. faultd applies it at the start of a tick, after the scenario's own switches
 * and before the paths, to that kind's manual slot in the fault state (faultd/faults.h):
 * "on" switches the slot on, or changes its value or channels (and starts it again:
 * stuck freezes anew); "off" switches it off. A command that would change nothing is
 * dropped. Every change is one HIL_EV_FAULT event of that tick whose text and value
 * say exactly what was applied (faultcmd_apply), so that `hil run --replay-faults
 * RUN.lcm` reads the commands back out of a run's log (faultcmd_from_event) and
 * applies them at the same ticks, giving in lockstep mode a byte-identical run.lcm.
 *
 * Exactness: faultcmd_normalize makes a command what faultd will do before it is
 * applied or recorded: a delay becomes whole frames within the delay line (value
 * frames / frame_hz), p is clipped to 0..1, sigma and limit to >= 0, the channel gets
 * the kind's default (delay: the scale, as in the paper; other feedback faults: both;
 * command-path faults: none). A recorded value normalises to itself, bit for bit.
 *
 * Event text, "manual KIND on|off[ CHANNEL][ NUMBER UNIT]", e.g.
 *     manual collision on
 *     manual delay on scale 2.5 ms
 *     manual noise on both sigma 1 um
 * with the exact number in the event's value (delay in s, sigma in m, p, limit in V).
 *
 * Command log (struct faultcmd_log): commands reach faultd's tick loop through a small
 * log in shared memory that survives a restart of faultd within a run (node_scratch,
 * zeroed at the start of a run). One writer, faultd's LCM thread (faultcmd_log_push);
 * one reader, its tick loop (faultcmd_log_take), whose cursor (faults_state.cmd_next)
 * is in the checkpoint. The loop marks each entry with the tick it applied it at
 * before the event goes out. A faultd killed during tick k and restarted runs tick k
 * again: it applies the marked entries again (their events may be in the ring
 * already, and node's skip count expects them) and nothing new, which waits for tick
 * k+1, so what the restarted faultd publishes for tick k matches what may already be
 * out. Cost per tick: one atomic load when nothing is new.
 *
 * Script (hil run --replay-faults): one command a line, "TICK KIND on|off CHANNEL
 * VALUE", VALUE as a C hex float (exact); '#' starts a comment. faultd applies the
 * script's commands of tick k before the live ones.
 *
 *     struct faultcmd c = {SCEN_FAULT_DELAY, true, 0, 2.5e-3};
 *     faultcmd_normalize(&c, 10000);                  // 25 frames, on the scale
 *     struct faults_event ev;
 *     if (faultcmd_apply(&f, k, &c, &ev) == 1)
 *         node_event(&n, k, HIL_EV_FAULT, ev.on, ev.value, "%s", ev.text);
 */
#ifndef HIL_FAULTD_FAULTCMD_H
#define HIL_FAULTD_FAULTCMD_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "common/err.h"
#include "faultd/faults.h"
#include "msg/faultmsg.h"
#include "msg/msg.h"

/* Applies a normalised c at tick k to f's manual slot of its kind. Returns 1 when it
 * changed something (ev filled: on, value, text), 0 when it changed nothing. */
int faultcmd_apply(struct faults *f, int64_t k, const struct faultcmd *c,
                   struct faults_event *ev);

/* Reader, at the start of tick k, after faults_update: applies what is due to f and
 * fills up to max events (more changes than max are applied but not reported).
 * resumed: this is the first tick after a restart (only marked entries are taken).
 * Returns the number of events. */
/* Whether faultcmd_log_take has anything to do: an entry to take, or a cursor to
 * store. What a tick loop asks every tick before it calls it. */
static inline bool faultcmd_log_pending(struct faultcmd_log *log, const struct faults *f)
{
    return atomic_load_explicit(&log->written, memory_order_acquire) != f->s.cmd_next ||
           atomic_load_explicit(&log->taken, memory_order_relaxed) != f->s.cmd_next;
}

int faultcmd_log_take(struct faultcmd_log *log, struct faults *f, int64_t k, bool resumed,
                      struct faults_event *ev, int max);

/* A replay script (see above), loaded whole at start-up. */
struct faultcmd_script {
    int n;
    struct faultcmd_line *v;
    int next; /* the first line not before the current tick */
};

/* Loads path, each command normalised for frame_hz. Returns 0, or -ENOENT, -EINVAL
 * (with the file and line), -ENOMEM. */
int faultcmd_script_load(struct faultcmd_script *s, const char *path, uint32_t frame_hz,
                         struct hb_err *e);

/* Applies the script's commands of tick k (ticks are increasing; earlier lines are
 * skipped, as after a restart). Returns the number of events, as faultcmd_log_take. */
int faultcmd_script_take(struct faultcmd_script *s, struct faults *f, int64_t k,
                         struct faults_event *ev, int max);

void faultcmd_script_free(struct faultcmd_script *s);

#endif
