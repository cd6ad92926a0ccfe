#include "hil/runlog.h"

#include <errno.h>
#include <lcm/eventlog.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

int runlog_load(struct runlog *l, const char *path, struct hil_err *e)
{
    memset(l, 0, sizeof *l);
    snprintf(l->path, sizeof l->path, "%s", path);
    struct stat st;
    if (stat(path, &st) < 0)
        return hil_err_set(e, -ENOENT, "%s: %s", path, strerror(errno));
    lcm_eventlog_t *log = lcm_eventlog_create(path, "r");
    if (!log)
        return hil_err_set(e, -EINVAL, "%s: cannot open as an LCM log", path);
    int rc = 0;
    lcm_eventlog_event_t *ev;
    while ((ev = lcm_eventlog_read_next_event(log))) {
        l->events++;
        const struct hil_msg_type *t = hil_msg_by_channel(ev->channel);
        if (!t) {
            l->other_channels++;
            lcm_eventlog_free_event(ev);
            continue;
        }
        int k = t->kind;
        if (l->n[k] == l->cap[k]) {
            size_t cap = l->cap[k] ? 2 * l->cap[k] : 1024;
            void *p = realloc(l->data[k], cap * t->size);
            if (!p) {
                lcm_eventlog_free_event(ev);
                rc = hil_err_set(e, -ENOMEM, "%s: out of memory", path);
                break;
            }
            l->data[k] = p;
            l->cap[k] = cap;
        }
        void *slot = (char *)l->data[k] + l->n[k] * t->size;
        memset(slot, 0, t->size); /* padding bytes too: structs can be compared */
        if (t->decode(ev->data, ev->datalen, slot) < 0) {
            rc = hil_err_set(e, -EINVAL, "%s: event %lld on channel %s does not decode as %s",
                             path, (long long)ev->eventnum, ev->channel, t->channel);
            lcm_eventlog_free_event(ev);
            break;
        }
        l->n[k]++;
        lcm_eventlog_free_event(ev);
    }
    lcm_eventlog_destroy(log);
    if (rc == 0 && l->events == 0 && st.st_size > 0)
        rc = hil_err_set(e, -EINVAL, "%s: not an LCM event log (no event could be read)", path);
    if (rc == 0 && l->n[HIL_MSG_BENCH]) {
        l->have_bench = true;
        l->bench = *(const hil_bench_t *)l->data[HIL_MSG_BENCH];
    }
    if (rc < 0)
        runlog_free(l);
    return rc;
}

void runlog_free(struct runlog *l)
{
    for (int k = 0; k < HIL_MSG_N; k++) {
        free(l->data[k]);
        l->data[k] = NULL;
        l->n[k] = l->cap[k] = 0;
    }
}
