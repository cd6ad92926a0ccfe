/* chaos: a planned storm of signals against one run's daemons (hil run --chaos N).
 *
 * N events at ticks drawn uniformly over the run, each against a daemon drawn from the
 * run's (logd included): SIGKILL (the supervisor restarts it), SIGTERM (it ends as on
 * Ctrl-C, before the end: the supervisor must restart it too, not take it for
 * finished), or SIGSTOP and, 1 to 300 ms of wall time later, SIGCONT. Everything is a
 * pure function of the seed (common/rng.h), printed at the start, so a failing storm
 * is replayed exactly by giving the seed back. In lockstep mode the data a run records
 * do not depend on the storm: tests/test_chaos.c compares every data channel with an
 * undisturbed run's.
 *
 * The plan is the pure part; the supervisor (hil/supervise.c) carries it out at the
 * ticks the clock releases and counts what it did.
 *
 *     struct chaos c;
 *     chaos_plan(&c, seed, 20, end_tick, ndaemons);
 *     ... c.ev[i].tick, .target, .action, .stop_ms ...
 *     chaos_free(&c);
 */
#ifndef HIL_HIL_CHAOS_H
#define HIL_HIL_CHAOS_H

#include <stdbool.h>
#include <stdint.h>

enum chaos_action { CHAOS_KILL = 0, CHAOS_TERM = 1, CHAOS_STOP = 2 };

struct chaos_ev {
    int64_t tick;     /* carried out once the clock has released it */
    int target;       /* index of the daemon */
    enum chaos_action action;
    int stop_ms;      /* CHAOS_STOP: how long it stays stopped */
    int draw;         /* its place in the draws */
    /* The supervisor's. */
    bool done, skipped; /* skipped: the daemon was not running then (being restarted) */
    int64_t cont_at_ns;
    int pid;
};

struct chaos {
    uint64_t seed;
    int n;
    struct chaos_ev *ev; /* by tick */
    int next;            /* the first not carried out */
    int kills, terms, stops, skipped;
    int victims; /* processes SIGKILL or SIGTERM reached: each dies once, and is restarted */
};

/* Plans n events over ticks 1 .. end_tick - 2 against ntargets daemons. Returns 0, or
 * -ENOMEM, -EINVAL (n < 0, or a run too short or without daemons). */
int chaos_plan(struct chaos *c, uint64_t seed, int n, int64_t end_tick, int ntargets);

const char *chaos_action_name(enum chaos_action a);

void chaos_free(struct chaos *c);

#endif
