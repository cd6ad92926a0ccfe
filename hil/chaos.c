#include "hil/chaos.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>

#include "common/rng.h"

/* Streams of the plan's draws: the tick, the daemon, the action, the stop's length. */
enum { S_TICK = RNG_STREAM_USER + 1, S_TARGET, S_ACTION, S_STOP };

/* By tick, and for equal ticks in the order drawn: the same plan on every machine. */
static int by_tick(const void *a, const void *b)
{
    const struct chaos_ev *x = a, *y = b;
    if (x->tick != y->tick)
        return (x->tick > y->tick) - (x->tick < y->tick);
    return (x->draw > y->draw) - (x->draw < y->draw);
}

int chaos_plan(struct chaos *c, uint64_t seed, int n, int64_t end_tick, int ntargets)
{
    memset(c, 0, sizeof *c);
    c->seed = seed;
    if (n < 0 || ntargets <= 0 || (n > 0 && end_tick < 3))
        return -EINVAL;
    if (n == 0)
        return 0;
    if (!(c->ev = calloc((size_t)n, sizeof *c->ev)))
        return -ENOMEM;
    int64_t span = end_tick - 2;
    for (int i = 0; i < n; i++) {
        struct chaos_ev *e = &c->ev[i];
        e->draw = i;
        e->tick = 1 + (int64_t)(rng_uniform(seed, i, S_TICK) * (double)span);
        if (e->tick > end_tick - 2)
            e->tick = end_tick - 2;
        e->target = (int)(rng_uniform(seed, i, S_TARGET) * ntargets);
        if (e->target >= ntargets)
            e->target = ntargets - 1;
        double a = rng_uniform(seed, i, S_ACTION);
        e->action = a < 0.45 ? CHAOS_KILL : a < 0.7 ? CHAOS_TERM : CHAOS_STOP;
        e->stop_ms = 1 + (int)(rng_uniform(seed, i, S_STOP) * 300);
    }
    qsort(c->ev, (size_t)n, sizeof *c->ev, by_tick);
    c->n = n;
    return 0;
}

const char *chaos_action_name(enum chaos_action a)
{
    return a == CHAOS_KILL ? "SIGKILL" : a == CHAOS_TERM ? "SIGTERM" : "SIGSTOP";
}

void chaos_free(struct chaos *c)
{
    free(c->ev);
    memset(c, 0, sizeof *c);
}
