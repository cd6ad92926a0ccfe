/* stats: the counts every driver of the wire keeps, the bench's and the controller's,
 * as Linux's network drivers count into struct net_device_stats: one name for one kind
 * of trouble, so that a driver's report reads alike whichever driver ran, and one rule
 * for when a driver reports them. What only one driver can see (an odd SYNC, a bus
 * overflow, a message not signed with the run's key) it counts beside them.
 *
 * The bench's drivers keep theirs in their checkpoint (iod/driver.h), so the counts of
 * a run go on across a restart of iod; the controller's keep theirs in memory.
 *
 *     s->stats.late++;
 *     if (drv_stats_report_due(&s->stats, s->stats.late + s->stats.missing, k, every))
 *         node_event(n, k, HIL_EV_IO, true, ..., "%" PRIu64 " late", s->stats.late);
 */
#ifndef HIL_DRV_STATS_H
#define HIL_DRV_STATS_H

#include <stdbool.h>
#include <stdint.h>

struct drv_stats {
    uint64_t late;     /* came after the frame they were for */
    uint64_t missing;  /* frames that something should have come for, and nothing did */
    uint64_t bad;      /* could not be decoded */
    uint64_t reported; /* the problems the last report counted */
    int64_t report_tick;
};

/* Whether to report now that problems (the driver's sum of its counts) have come: some
 * are new since the last report, and the first report goes out at once, the next ones
 * no more often than every frames. When it is due, it counts as made at frame k. */
static inline bool drv_stats_report_due(struct drv_stats *s, uint64_t problems, int64_t k,
                                        int64_t every)
{
    if (problems == s->reported || (s->reported && k - s->report_tick < every))
        return false;
    s->reported = problems;
    s->report_tick = k;
    return true;
}

#endif
