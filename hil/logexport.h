/* logexport: a run log as CSV (hil log export), one row per tick the log has (every
 * tick of a complete lockstep log; a realtime tap's lost ticks have none), SI units (positions
 * in metres, voltages in volts, forces in newtons; encoder counts as counts): tick,t_s, then
 * each chosen channel's fields prefixed with its name; `event` adds one column with the tick's
 * events (source:text, separated by
 * '; ', quoted).
 *
 *     if (logexport_csv(&l, "state,ctrl", stdout, &e) < 0) die(e.msg);
 *
 * The runlog must come from runlog_load (its ticks are checked against end_tick and
 * increase per data channel, which the cursors here rely on). */
#ifndef HIL_HIL_LOGEXPORT_H
#define HIL_HIL_LOGEXPORT_H

#include <stdio.h>

#include "common/err.h"
#include "runlog/runlog.h"

/* channels: a comma-separated list of cmd, drive, state, fb, ctrl, event. Returns 0,
 * -EINVAL (an unknown channel, named), -ENOMEM, -EIO (a write to out failed). */
int logexport_csv(const struct runlog *l, const char *channels, FILE *out, struct hb_err *e);

#endif
