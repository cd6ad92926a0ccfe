/* replayfaults: the manual fault commands of a recorded run, for `hil run
 * --replay-faults RUN.lcm`.
 *
 * faultd records every manual fault it applied as an event of its tick
 * (msg/faultmsg.h). This reads them back out of a run's event log and writes
 * them as faultd's replay script, which the new run's faultd applies at the same
 * ticks: with the same scenario in lockstep mode the new run.lcm is byte-identical.
 *
 *     struct replayfaults rf;
 *     if (replayfaults_load(&rf, "runs/x/run.lcm", &e) < 0) die(e.msg);
 *     replayfaults_write(&rf, "runs/y/manual_faults.txt", &e);
 *     replayfaults_free(&rf);
 */
#ifndef HIL_HIL_REPLAYFAULTS_H
#define HIL_HIL_REPLAYFAULTS_H

#include <stdbool.h>

#include "common/err.h"
#include "msg/faultmsg.h"
#include "msg/msg.h"

struct replayfaults {
    char path[512];
    int n;
    struct faultcmd_line *v; /* in log order: ticks increasing */
    bool have_bench;
    hil_bench_t bench; /* what the run was recorded from */
};

/* Streams the log (only the bench record and the events are decoded). Returns 0,
 * -ENOENT, -EINVAL (not an LCM log, an event that does not decode), -ENOMEM. */
int replayfaults_load(struct replayfaults *r, const char *lcm_path, struct hb_err *e);

/* Writes the replay script. Returns 0 or -EIO. */
int replayfaults_write(const struct replayfaults *r, const char *path, struct hb_err *e);

void replayfaults_free(struct replayfaults *r);

#endif
