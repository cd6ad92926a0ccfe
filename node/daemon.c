#include "node/daemon.h"

#include <errno.h>
#include <sched.h>
#include <stdio.h>
#include <string.h>
#include <sys/mman.h>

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
