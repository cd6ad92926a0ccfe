#include "node/daemon.h"

#include <errno.h>
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

volatile sig_atomic_t daemon_stop;

static void on_signal(int sig)
{
    (void)sig;
    daemon_stop = 1;
}

void daemon_signals(void)
{
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);
}

int daemon_fatal(const char *name, const char *msg)
{
    fprintf(stderr, "%s: %s\n", name, msg);
    fflush(stderr);
    const char *v = getenv(DAEMON_STATUS_FD_ENV);
    char *end;
    long fd = v ? strtol(v, &end, 10) : -1;
    if (v && *v && !*end && fd > 2 && fd < 1024) {
        /* One write: the supervisor reads the pipe once the daemon has exited, so a
         * line of a few hundred bytes (below PIPE_BUF) arrives whole. */
        char line[1100];
        int n = snprintf(line, sizeof line, "%s\n", msg);
        if (n > (int)sizeof line - 1)
            n = (int)sizeof line - 1;
        ssize_t w;
        do
            w = write((int)fd, line, (size_t)n);
        while (w < 0 && errno == EINTR);
    }
    return DAEMON_EXIT_FATAL;
}

int daemon_rt_setup(int prio, int cpu, char *warn, size_t len)
{
    int skipped = 0;
    size_t off = 0;
    warn[0] = 0;
    struct sched_param sp = {.sched_priority = prio};
    if (sched_setscheduler(0, SCHED_FIFO, &sp) < 0) {
        off += (size_t)snprintf(warn + off, len - off, "SCHED_FIFO %d not permitted (%s); ",
                                prio, strerror(errno));
        skipped++;
    }
    if (mlockall(MCL_CURRENT | MCL_FUTURE) < 0 && off < len) {
        off += (size_t)snprintf(warn + off, len - off, "mlockall failed (%s); ",
                                strerror(errno));
        skipped++;
    }
    if (cpu >= 0 && off < len) {
        cpu_set_t set;
        CPU_ZERO(&set);
        CPU_SET(cpu, &set);
        if (sched_setaffinity(0, sizeof set, &set) < 0) {
            snprintf(warn + off, len - off, "pinning to CPU %d failed (%s); ", cpu,
                     strerror(errno));
            skipped++;
        }
    }
    return skipped;
}
