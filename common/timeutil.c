#include "common/timeutil.h"

#include <errno.h>
#include <time.h>

int64_t hb_now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

int64_t hb_wall_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return (int64_t)ts.tv_sec * 1000000 + ts.tv_nsec / 1000;
}

void hb_sleep_until_ns(int64_t t_ns)
{
    struct timespec ts = {.tv_sec = t_ns / 1000000000, .tv_nsec = t_ns % 1000000000};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR)
        ;
}

void hb_sleep_ns(int64_t ns)
{
    hb_sleep_until_ns(hb_now_ns() + ns);
}

void hb_wait_until_ns(int64_t t_ns, int64_t spin_ns)
{
    if (hb_now_ns() < t_ns - spin_ns)
        hb_sleep_until_ns(t_ns - spin_ns);
    while (hb_now_ns() < t_ns)
        ;
}
