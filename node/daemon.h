/* daemon: process-level plumbing every bench daemon's main.c shares.
 *
 * daemon_stop is the one global a daemon keeps: SIGINT and SIGTERM set it, and
 * every wait in node/ and shm/ gives up when it is set, so a daemon ends its loop,
 * flushes and exits 0. The handlers are installed without SA_RESTART, so a futex
 * sleep is interrupted too.
 *
 *     daemon_signals();
 *     node_open(&n, "plantd", instance, &daemon_stop, &e);
 */
#ifndef HIL_NODE_DAEMON_H
#define HIL_NODE_DAEMON_H

#include <signal.h>
#include <stdbool.h>
#include <stddef.h>

extern volatile sig_atomic_t daemon_stop;

/* Installs the SIGINT/SIGTERM handlers and ignores SIGPIPE. */
void daemon_signals(void);

/* Realtime set-up for realtime mode: SCHED_FIFO at prio, mlockall, and pinning to
 * cpu (-1: no pinning). Each step that is not permitted is skipped; what was skipped
 * is described in warn (empty when everything worked). Returns the number of steps
 * skipped. */
int daemon_rt_setup(int prio, int cpu, char *warn, size_t len);

#endif
