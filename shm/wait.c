#include "shm/wait.h"

#include <errno.h>
#include <linux/futex.h>
#include <sched.h>
#include <string.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include "common/timeutil.h"

/* Shared (not FUTEX_PRIVATE) futexes: the words live in segments mapped by several
 * processes. FUTEX_WAIT_BITSET takes an absolute CLOCK_MONOTONIC deadline. */
static int futex_wait_abs(_Atomic uint32_t *word, uint32_t val, int64_t deadline_ns)
{
    struct timespec ts, *tp = NULL;
    if (deadline_ns != SHM_DEADLINE_NONE) {
        ts.tv_sec = deadline_ns / 1000000000;
        ts.tv_nsec = deadline_ns % 1000000000;
        tp = &ts;
    }
    long r = syscall(SYS_futex, (uint32_t *)word, FUTEX_WAIT_BITSET, val, tp, NULL,
                     FUTEX_BITSET_MATCH_ANY);
    return r < 0 ? -errno : 0;
}

void shm_wake(_Atomic uint32_t *word, _Atomic uint32_t *waiters)
{
    /* Nobody announced: nobody sleeps, or a waiter that announces later re-checks
     * its condition after announcing and sees the (seq_cst) publication. */
    if (!atomic_load_explicit(waiters, memory_order_seq_cst))
        return;
    atomic_fetch_add_explicit(word, 1, memory_order_seq_cst);
    syscall(SYS_futex, (uint32_t *)word, FUTEX_WAKE, INT32_MAX, NULL, NULL, 0);
}

int shm_wait_for(const struct shm_wait *w, _Atomic uint32_t *word, _Atomic uint32_t *waiters,
                 shm_ready_fn ready, void *arg, int64_t deadline_ns)
{
    if (ready(arg))
        return 0;
    int64_t now = hb_now_ns();
    int64_t spin_until = w->kind == SHM_WAIT_SPIN         ? INT64_MAX
                         : w->kind == SHM_WAIT_SPIN_FUTEX ? now + w->spin_ns
                                                          : now;
    int64_t next_yield = now + 20000;
    unsigned n = 0;
    for (;;) {
        if (w->stop && *w->stop)
            return -ECANCELED;
        /* Acquire: pairs with shm_wake's bump, so the data published before it is
         * visible to ready() below. A pure spinner never sleeps on the word, and does
         * not read it: polling only what ready() reads keeps the line it shares with
         * the waker out of its way. */
        uint32_t v =
            w->kind == SHM_WAIT_SPIN ? 0 : atomic_load_explicit(word, memory_order_acquire);
        if (ready(arg))
            return 0;
        if ((++n & 63) == 0 || w->kind != SHM_WAIT_SPIN) {
            now = hb_now_ns();
            if (now >= deadline_ns)
                return -ETIMEDOUT;
        }
        if (now < spin_until) {
            shm_cpu_relax();
            if (w->kind == SHM_WAIT_SPIN_FUTEX)
                sched_yield();
            if (w->kind == SHM_WAIT_SPIN && now >= next_yield) {
                sched_yield();
                next_yield = now + 20000;
            }
            continue;
        }
        atomic_fetch_add_explicit(waiters, 1, memory_order_seq_cst);
        /* Re-check after announcing ourselves: a publisher that missed our
         * announcement published before it, and ready() sees that. */
        if (ready(arg)) {
            atomic_fetch_sub_explicit(waiters, 1, memory_order_seq_cst);
            return 0;
        }
        int rc = futex_wait_abs(word, v, deadline_ns);
        atomic_fetch_sub_explicit(waiters, 1, memory_order_seq_cst);
        if (rc == -ETIMEDOUT) {
            if (ready(arg))
                return 0;
            return -ETIMEDOUT;
        }
        /* 0 (woken), -EAGAIN (word changed), -EINTR (signal): loop and re-check. */
    }
}

int shm_wait_parse(const char *s, enum shm_wait_kind *out)
{
    if (!strcmp(s, "spin"))
        *out = SHM_WAIT_SPIN;
    else if (!strcmp(s, "spin-futex"))
        *out = SHM_WAIT_SPIN_FUTEX;
    else if (!strcmp(s, "futex"))
        *out = SHM_WAIT_FUTEX;
    else
        return -EINVAL;
    return 0;
}

const char *shm_wait_name(enum shm_wait_kind k)
{
    return k == SHM_WAIT_SPIN ? "spin" : k == SHM_WAIT_SPIN_FUTEX ? "spin-futex" : "futex";
}
