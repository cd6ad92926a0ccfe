#include "common/timeutil.h"

#include <errno.h>
#include <time.h>

int64_t hil_now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

int64_t hil_wall_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return (int64_t)ts.tv_sec * 1000000 + ts.tv_nsec / 1000;
}

void hil_sleep_until_ns(int64_t t_ns)
{
    struct timespec ts = {.tv_sec = t_ns / 1000000000, .tv_nsec = t_ns % 1000000000};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR)
        ;
}

void hil_sleep_ns(int64_t ns)
{
    hil_sleep_until_ns(hil_now_ns() + ns);
}

void hil_wait_until_ns(int64_t t_ns, int64_t spin_ns)
{
    if (hil_now_ns() < t_ns - spin_ns)
        hil_sleep_until_ns(t_ns - spin_ns);
    while (hil_now_ns() < t_ns)
        ;
}
