/* daemon: process-level plumbing every bench daemon's main.c shares.
 *
 * daemon_stop is the one global a daemon keeps: SIGINT and SIGTERM set it, and
 * every wait in node/ and shm/ gives up when it is set, so a daemon ends its loop,
 * flushes and exits 0. The handlers are installed without SA_RESTART, so a futex
 * sleep is interrupted too.
 *
 * A daemon that dies is restarted by its supervisor (hil/supervise.h) and resumes from
 * its checkpoint. An error that a restart would meet again (the disk of the log is
 * full) is not such a death: the daemon says why with daemon_fatal and exits with
 * DAEMON_EXIT_FATAL, and the supervisor stops the bench instead of restarting it.
 *
 *     daemon_signals();
 *     node_open(&n, "plantd", instance, &daemon_stop, &e);
 *     ...
 *     if (write_failed) return daemon_fatal("logd", e.msg);
 */
#ifndef HIL_NODE_DAEMON_H
#define HIL_NODE_DAEMON_H

#include <signal.h>
#include <stdbool.h>
#include <stddef.h>

extern volatile sig_atomic_t daemon_stop;

/* The exit status of a deliberate stop on an error a restart cannot mend. Any other
 * non-zero status, and death by a signal, is a crash the supervisor restarts. */
#define DAEMON_EXIT_FATAL 3

/* The supervisor's status pipe: the environment variable naming the descriptor a daemon
 * writes its fatal message to. The daemon's own log may sit on the disk that is full,
 * so the message reaches the supervisor this way too. */
#define DAEMON_STATUS_FD_ENV "HIL_STATUS_FD"

/* Prints "name: msg" on stderr, writes msg as one line to the supervisor's status pipe
 * (when $HIL_STATUS_FD names one) and returns DAEMON_EXIT_FATAL, for main to return. */
int daemon_fatal(const char *name, const char *msg);

/* Installs the SIGINT/SIGTERM handlers and ignores SIGPIPE. */
void daemon_signals(void);

/* Realtime set-up for realtime mode: SCHED_FIFO at prio, mlockall, and pinning to
 * cpu (-1: no pinning). Each step that is not permitted is skipped; what was skipped
 * is described in warn (empty when everything worked). Returns the number of steps
 * skipped. */
int daemon_rt_setup(int prio, int cpu, char *warn, size_t len);

#endif
