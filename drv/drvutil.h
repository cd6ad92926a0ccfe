/* drvutil: small helpers the network drivers of both ends share (iod/driver_socketcan.c,
 * iod/driver_lcm.c, ctrld/driver_socketcan.c, ctrld/driver_lcm.c): how a driver that
 * waits on a socket instead of a ring stays a good participant of the clock (notices a
 * stop, keeps its heartbeat fresh), and how the master end sees, in lockstep mode, that
 * the bench has finished a frame.
 *
 * Lockstep over a network transport: the master (ctrld) must not finish frame k before
 * the bench has taken the command of frame k, or a command lost on the way (or with a
 * bench killed before it read it) would never be sent again and the clock would stop.
 * So after sending it, the master resends it until iod's record on the shared clock says
 * frame k is done (drvutil_peer_done). Lockstep is a single-machine mode (one clock in
 * shared memory) so this needs nothing of the transport. In realtime mode nothing waits.
 *
 * Header-only, static functions; called from the node's one thread.
 */
#ifndef HIL_DRV_DRVUTIL_H
#define HIL_DRV_DRVUTIL_H

#include <errno.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "common/timeutil.h"
#include "node/node.h"

/* How long a lockstep driver waits for a reply before it asks again, and how often a
 * long wait shows the clock a sign of life. */
#define DRVUTIL_RETRY_NS 20000000

/* The run is being stopped (signal or supervisor). */
static inline bool drvutil_stopped(const struct node *n)
{
    return (n->stop && *n->stop) || shm_clock_stopped(&n->clock);
}

static inline void drvutil_beat(struct node *n)
{
    shm_clock_beat(&n->clock, n->part);
}

/* The clock record of participant name (reserved or joined), or -1. */
static inline int drvutil_peer(const struct node *n, const char *name)
{
    return shm_clock_part_index(&n->clock, name);
}

/* The last tick participant record `part` finished (-1: none). */
static inline int64_t drvutil_peer_done(const struct node *n, int part)
{
    return shm_clock_part_done(&n->clock, part);
}

/* Lockstep master: waits until peer `part` has finished tick k. The wait is short
 * (the bench's frame: a few tens of us), so it yields rather than sleeps for the first
 * spin_ns, then sleeps 50 us at a time. resend(arg) is called every DRVUTIL_RETRY_NS
 * (the command is sent again). Returns 0 or -ECANCELED. */
static inline int drvutil_wait_peer(struct node *n, int part, int64_t k, int64_t spin_ns,
                                    void (*resend)(void *arg), void *arg)
{
    int64_t t0 = hb_now_ns(), last = t0;
    while (drvutil_peer_done(n, part) < k) {
        if (drvutil_stopped(n))
            return -ECANCELED;
        int64_t now = hb_now_ns();
        if (now - last >= DRVUTIL_RETRY_NS) {
            resend(arg);
            drvutil_beat(n);
            last = now;
        }
        if (now - t0 < spin_ns)
            sched_yield();
        else
            hb_sleep_ns(50000);
    }
    return 0;
}

/* The interface model's overspeed flag changed (as shmwire reports it): an event. */
static inline void drvutil_overspeed_event(struct node *n, int64_t k, int32_t was, int32_t now,
                                           double edge_rate_hz)
{
    if (now == was)
        return;
    node_event(n, k, HIL_EV_OVERSPEED, now, edge_rate_hz,
               now ? "scale faster than the encoder interface's %.0f edges/s: the counter lags"
                   : "scale back within the encoder interface's %.0f edges/s",
               edge_rate_hz);
}

/* Test hook: HIL_<what>_DROP=N makes a driver lose every Nth frame or message it sends
 * of its cyclic exchange (as a lossy link would), to test the recovery. 0: off. */
static inline long drvutil_drop_every(const char *var)
{
    const char *v = getenv(var);
    return v ? strtol(v, NULL, 10) : 0;
}

#endif
