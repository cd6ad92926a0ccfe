/* timeutil: CLOCK_MONOTONIC in nanoseconds, and sleeping without EINTR surprises. */
#ifndef HIL_COMMON_TIMEUTIL_H
#define HIL_COMMON_TIMEUTIL_H

#include <stdint.h>

/* CLOCK_MONOTONIC now [ns]. Async-signal-safe. */
int64_t hb_now_ns(void);

/* CLOCK_REALTIME now [us since the epoch] (LCM log timestamps in realtime mode). */
int64_t hb_wall_us(void);

/* Sleeps until the absolute CLOCK_MONOTONIC time t_ns, retrying EINTR. */
void hb_sleep_until_ns(int64_t t_ns);

/* Waits until t_ns by sleeping until spin_ns before it, then spinning: clock_nanosleep
 * wakes ~20 us late here, spinning the last stretch makes the wake-up punctual at the
 * cost of spin_ns of CPU per wait. */
void hb_wait_until_ns(int64_t t_ns, int64_t spin_ns);

/* Sleeps for ns nanoseconds, retrying EINTR. */
void hb_sleep_ns(int64_t ns);

#endif
