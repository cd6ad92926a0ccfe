/* Fuzz target: the run-log reader behind hil log export, replay and doctor
 * (runlog_parse, runlog/runlog.h), strict and partial, and log export's CSV writer on
 * every log it accepts. Input: the bytes of a run.lcm. */
#include <math.h>
#include <string.h>

#include "hil/logexport.h"
#include "runlog/runlog.h"
#include "tests/fuzz/fuzz.h"

/* What runlog promises about a log it loaded (runlog/runlog.h). */
static void check(const struct runlog *l)
{
    FUZZ_ASSERT(l->have_bench);
    const hil_bench_t *b = &l->bench;
    FUZZ_ASSERT(b->frame_hz >= 100 && b->frame_hz <= 1000000);
    FUZZ_ASSERT(b->plant_hz >= 100 && b->plant_hz <= 10000000 &&
                b->plant_hz % b->frame_hz == 0);
    FUZZ_ASSERT(b->end_tick == -1 || (b->end_tick >= 1 && b->end_tick <= RUNLOG_MAX_TICKS));
    int64_t end = b->end_tick > 0 ? b->end_tick : RUNLOG_MAX_TICKS;
    FUZZ_ASSERT(l->ticks >= 0 && l->ticks <= end);
    for (int k = 0; k < HIL_MSG_N; k++) {
        if (k == HIL_MSG_BENCH)
            continue;
        size_t sz = hil_msg_types[k].size;
        int64_t prev = -1;
        for (size_t i = 0; i < l->n[k]; i++) {
            int64_t t = hil_msg_tick((const char *)l->data[k] + i * sz);
            FUZZ_ASSERT(t >= 0 && t <= end);
            if (k != HIL_MSG_EVENT) {
                FUZZ_ASSERT(t > prev && t < l->ticks);
                prev = t;
            }
        }
    }
    for (size_t i = 0; i < l->n[HIL_MSG_STATE]; i++)
        FUZZ_ASSERT(isfinite(runlog_state(l)[i].x_table_m) &&
                    isfinite(runlog_state(l)[i].v_mps));
    for (size_t i = 0; i < l->n[HIL_MSG_EVENT]; i++) {
        const hil_event_t *ev = &runlog_events(l)[i];
        FUZZ_ASSERT(memchr(ev->text, 0, sizeof ev->text) &&
                    memchr(ev->source, 0, sizeof ev->source));
    }
    FUZZ_ASSERT(!l->complete || b->end_tick < 0 || l->ticks == b->end_tick);
}

int fuzz_runlog(const uint8_t *data, size_t size)
{
    static FILE *sink;
    if (!sink && !(sink = fopen("/dev/null", "w")))
        abort();
    for (unsigned flags = 0; flags <= RUNLOG_PARTIAL; flags++) {
        struct runlog l;
        struct hb_err e;
        if (runlog_parse(&l, data, size, "fuzz.lcm", flags, &e) < 0)
            continue;
        check(&l);
        /* A strict load is complete; a partial one says why it is not. */
        FUZZ_ASSERT(flags || l.complete);
        FUZZ_ASSERT(l.complete || l.note[0]);
        FUZZ_ASSERT(logexport_csv(&l, "cmd,drive,state,fb,ctrl,event", sink, &e) == 0);
        runlog_free(&l);
    }
    return 0;
}

FUZZ_ENTRY(runlog)
