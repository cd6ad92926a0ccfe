/* resolved: the resolved scenario of a run directory (hil run) or a campaign case's:
 * params.ini (the first axis's plant), params.NAME.ini for every further axis, and
 * scenario.ini naming them (scenario_write), each through outdir_fopen, so that the
 * directory holds what ran and runs again as it is. */
#ifndef HIL_RUNDIR_RESOLVED_H
#define HIL_RUNDIR_RESOLVED_H

#include "common/err.h"

/* what says whose ("run", "case") in the files' first line. Returns 0, or negative
 * errno with the message in e. */
struct scenario;
int outdir_write_resolved(const char *dir, const struct scenario *s, const char *what,
                          struct hb_err *e);

#endif
