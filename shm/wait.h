/* wait: how a process waits for another one across shared memory.
 *
 * Three strategies, chosen per consumer (docs/architecture.md, "Wait strategies"):
 *   spin        busy-poll; the lowest latency (~0.3 us a hop here) when each
 *               process owns a core; yields the CPU every ~20 us so that an
 *               over-subscribed machine still makes progress.
 *   spin-futex  poll for spin_ns, yielding the CPU between polls (so that on a
 *               machine with more processes than cores the one we wait for can
 *               run), then sleep in the kernel. The default.
 *   futex       sleep at once (~4 us a hop here); cheapest on the CPU.
 *
 * The waker side is always the same two steps: publish the data (release), then
 * shm_wake() on the segment's futex word. A waiter re-reads the word (acquire)
 * before each check of its condition and sleeps only while the word still holds
 * the value it read, so no wake-up is lost (see shm_wait_for).
 *
 *     struct shm_wait w = SHM_WAIT_DEFAULT;
 *     rc = shm_wait_for(&w, &h->futex, &h->waiters, has_data, ring, deadline_ns);
 *     // 0 ready, -ETIMEDOUT, -ECANCELED (*w.stop became non-zero)
 *
 * Callable from any process or thread; the words live in shared memory.
 */
#ifndef HIL_SHM_WAIT_H
#define HIL_SHM_WAIT_H

#include <signal.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>

enum shm_wait_kind { SHM_WAIT_SPIN, SHM_WAIT_SPIN_FUTEX, SHM_WAIT_FUTEX };

struct shm_wait {
    enum shm_wait_kind kind;
    int64_t spin_ns;                     /* spin-futex: how long to poll first */
    const volatile sig_atomic_t *stop;   /* when non-NULL and set: give up, -ECANCELED */
};

#define SHM_WAIT_DEFAULT {SHM_WAIT_SPIN_FUTEX, 5000, NULL}
#define SHM_DEADLINE_NONE INT64_MAX

typedef bool (*shm_ready_fn)(void *arg);

/* Waits until ready(arg) is true or CLOCK_MONOTONIC reaches deadline_ns.
 * Returns 0, -ETIMEDOUT or -ECANCELED. A signal wakes a futex sleep; the stop flag
 * is checked after every wake-up, so SIGTERM handlers that set it end the wait. */
int shm_wait_for(const struct shm_wait *w, _Atomic uint32_t *word, _Atomic uint32_t *waiters,
                 shm_ready_fn ready, void *arg, int64_t deadline_ns);

/* Bumps the word and wakes every sleeper on it, if there may be any. The store
 * that made the waiters' condition true must be seq_cst and come before this call,
 * and ready() must read it with seq_cst: then either the waiter sees it, or this
 * sees the waiter (and the futex word changes under it). */
void shm_wake(_Atomic uint32_t *word, _Atomic uint32_t *waiters);

/* Parses "spin", "spin-futex" or "futex". Returns 0 or -EINVAL. */
int shm_wait_parse(const char *s, enum shm_wait_kind *out);

const char *shm_wait_name(enum shm_wait_kind k);

/* A CPU hint inside spin loops. */
static inline void shm_cpu_relax(void)
{
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#else
    atomic_signal_fence(memory_order_seq_cst);
#endif
}

#endif
