/* runscope: `hil run --scope[=ADDR]`: a `hil scope` process beside the bench.
 *
 * hil run starts it before the daemons, so that a page already open sees the run from
 * its first tick, and stops it once the summary is written. It is a separate process
 * that only listens to LCM telemetry: the bench runs exactly as without it. The scope
 * says on a pipe (hil scope --ready-fd) where it listens; runscope_start waits for that
 * line, so a port already in use fails the run before anything starts.
 *
 *     struct runscope sc;
 *     if (runscope_start(&sc, self_exe, "127.0.0.1:8080", "hil", "runs", "runs/x/scope.log", &e) < 0) die(e.msg);
 *     printf("scope: %s\n", sc.url);
 *     ... run ...
 *     runscope_stop(&sc);
 */
#ifndef HIL_HIL_RUNSCOPE_H
#define HIL_HIL_RUNSCOPE_H

#include <sys/types.h>

#include "common/err.h"

struct runscope {
    pid_t pid;
    char url[512];
};

/* Starts `self scope --listen addr --instance instance --runs runs_dir --ready-fd N`,
 * its output going to log_path, and waits up to 10 s for its URL. Returns 0, or -EIO
 * (it exited or said nothing; the message names its log). */
int runscope_start(struct runscope *s, const char *self, const char *addr, const char *instance,
                   const char *runs_dir, const char *log_path, struct hb_err *e);

/* SIGTERM, and SIGKILL after 3 s. Nothing when it was not started. */
void runscope_stop(struct runscope *s);

/* Rewrites "--scope ADDR" as "--scope=ADDR" in argv (in place; ADDR: PORT, HOST:PORT or
 * [V6]:PORT), so that getopt's optional argument also takes the separate form. Returns
 * the new argc. */
int runscope_fix_argv(int argc, char **argv);

#endif
