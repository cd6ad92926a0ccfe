#include "hil/replayfaults.h"

#include <errno.h>
#include <lcm/eventlog.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int replayfaults_load(struct replayfaults *r, const char *lcm_path, struct hb_err *e)
{
    memset(r, 0, sizeof *r);
    snprintf(r->path, sizeof r->path, "%s", lcm_path);
    FILE *probe = fopen(lcm_path, "r");
    if (!probe)
        return hb_err_set(e, -ENOENT, "%s: %s", lcm_path, strerror(errno));
    fclose(probe);
    lcm_eventlog_t *log = lcm_eventlog_create(lcm_path, "r");
    if (!log)
        return hb_err_set(e, -EINVAL, "%s: cannot open as an LCM log", lcm_path);
    const struct hil_msg_type *tev = &hil_msg_types[HIL_MSG_EVENT];
    const struct hil_msg_type *tb = &hil_msg_types[HIL_MSG_BENCH];
    int rc = 0, cap = 0;
    long events = 0;
    lcm_eventlog_event_t *ev;
    while ((ev = lcm_eventlog_read_next_event(log))) {
        events++;
        if (!strcmp(ev->channel, tb->channel) && !r->have_bench) {
            if (tb->decode(ev->data, ev->datalen, &r->bench) == 0)
                r->have_bench = true;
        } else if (!strcmp(ev->channel, tev->channel)) {
            hil_event_t he;
            memset(&he, 0, sizeof he);
            if (tev->decode(ev->data, ev->datalen, &he) < 0) {
                rc = hb_err_set(e, -EINVAL, "%s: event %lld does not decode as an event",
                                 lcm_path, (long long)ev->eventnum);
                lcm_eventlog_free_event(ev);
                break;
            }
            struct faultcmd c;
            if (faultcmd_from_event(&he, &c) == 0) {
                if (r->n == cap) {
                    cap = cap ? 2 * cap : 64;
                    void *p = realloc(r->v, (size_t)cap * sizeof *r->v);
                    if (!p) {
                        rc = hb_err_set(e, -ENOMEM, "%s: out of memory", lcm_path);
                        lcm_eventlog_free_event(ev);
                        break;
                    }
                    r->v = p;
                }
                r->v[r->n++] = (struct faultcmd_line){he.tick, c};
            }
        }
        lcm_eventlog_free_event(ev);
    }
    lcm_eventlog_destroy(log);
    if (rc == 0 && events == 0)
        rc = hb_err_set(e, -EINVAL, "%s: not an LCM event log (no event could be read)",
                         lcm_path);
    if (rc < 0)
        replayfaults_free(r);
    return rc;
}

int replayfaults_write(const struct replayfaults *r, const char *path, struct hb_err *e)
{
    FILE *f = fopen(path, "w");
    if (!f)
        return hb_err_set(e, -EIO, "%s: %s", path, strerror(errno));
    fprintf(f, "# manual fault commands of %s (hil run --replay-faults), for faultd --manual:\n"
               "# TICK KIND on|off CHANNEL VALUE (a C hex float: delay s, sigma m, p, limit V)\n",
            r->path);
    for (int i = 0; i < r->n; i++)
        faultcmd_script_write(f, r->v[i].tick, &r->v[i].c);
    int bad = ferror(f);
    if (fclose(f) != 0 || bad)
        return hb_err_set(e, -EIO, "%s: write failed", path);
    return 0;
}

void replayfaults_free(struct replayfaults *r)
{
    free(r->v);
    r->v = NULL;
    r->n = 0;
}
