#include "faultd/faultcmd.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

_Static_assert(FAULTS_KINDS == FAULTCMD_KINDS && FAULTS_DELAY_FRAMES == FAULTCMD_DELAY_FRAMES,
               "msg/faultmsg.h counts the kinds and the delay line as faultd does");

static void describe(const struct faults_act *a, int kind, bool on, char *buf, size_t len)
{
    int n = snprintf(buf, len, "manual %s %s", scenario_fault_kind_name((enum scen_fault_kind)kind),
                     on ? "on" : "off");
    if (n < 0 || (size_t)n >= len)
        return;
    if (faultcmd_feedback_kind(kind))
        n += snprintf(buf + n, len - (size_t)n, " %s", faultcmd_channel_name(a->channel));
    if ((size_t)n >= len)
        return;
    switch (kind) {
    case SCEN_FAULT_DELAY:
        snprintf(buf + n, len - (size_t)n, " %g ms", a->value * 1e3);
        break;
    case SCEN_FAULT_NOISE:
        snprintf(buf + n, len - (size_t)n, " sigma %g um", a->value * 1e6);
        break;
    case SCEN_FAULT_DROPOUT:
        snprintf(buf + n, len - (size_t)n, " p %g", a->value);
        break;
    case SCEN_FAULT_SATURATION:
        snprintf(buf + n, len - (size_t)n, " %g V", a->value);
        break;
    default:
        break;
    }
}

int faultcmd_apply(struct faults *f, int64_t k, const struct faultcmd *c,
                   struct faults_event *ev)
{
    if (c->kind < 0 || c->kind >= FAULTS_KINDS)
        return 0;
    struct faults_state *s = &f->s;
    uint32_t bit = 1u << c->kind;
    struct faults_act *a = &s->manual[c->kind];
    bool was = s->manual_on & bit;
    if (c->on) {
        struct faults_act n = {
            .kind = c->kind,
            .channel = c->channel,
            .value = c->value,
            .start = k,
            .delay_frames = c->kind == SCEN_FAULT_DELAY ? llround(c->value * f->frame_hz) : 0};
        if (was && a->channel == n.channel && a->value == n.value)
            return 0;
        *a = n;
        s->manual_on |= bit;
    } else {
        if (!was)
            return 0;
        s->manual_on &= ~bit;
    }
    ev->index = f->n + c->kind;
    ev->on = c->on;
    ev->value = a->value;
    describe(a, c->kind, c->on, ev->text, sizeof ev->text);
    return 1;
}

int faultcmd_log_take(struct faultcmd_log *log, struct faults *f, int64_t k, bool resumed,
                      struct faults_event *ev, int max)
{
    struct faults_state *s = &f->s;
    /* Everything before the cursor was taken in ticks that are committed by now: the
     * writer may reuse those slots. */
    if (atomic_load_explicit(&log->taken, memory_order_relaxed) != s->cmd_next)
        atomic_store_explicit(&log->taken, s->cmd_next, memory_order_release);
    uint64_t w = atomic_load_explicit(&log->written, memory_order_acquire);
    int n = 0;
    while (s->cmd_next < w) {
        struct faultcmd_entry *en = &log->e[s->cmd_next % FAULTCMD_LOG_CAP];
        int64_t applied = atomic_load_explicit(&en->applied, memory_order_relaxed);
        if (applied == 0) {
            if (resumed)
                break; /* new since the tick we are running again: next tick */
            atomic_store_explicit(&en->applied, k + 1, memory_order_relaxed);
        }
        struct faults_event one;
        if (faultcmd_apply(f, k, &en->c, &one) == 1 && n < max)
            ev[n++] = one;
        s->cmd_next++;
    }
    return n;
}

int faultcmd_script_load(struct faultcmd_script *s, const char *path, uint32_t frame_hz,
                         struct hb_err *e)
{
    memset(s, 0, sizeof *s);
    FILE *f = fopen(path, "r");
    if (!f)
        return hb_err_set(e, -ENOENT, "%s: %s", path, strerror(errno));
    int rc = 0, cap = 0;
    char line[256];
    long lineno = 0;
    int64_t last = -1;
    while (fgets(line, sizeof line, f)) {
        lineno++;
        char *hash = strchr(line, '#');
        if (hash)
            *hash = 0;
        long long tick;
        char kind[16], st[4], ch[8], val[64];
        int got = sscanf(line, "%lld %15s %3s %7s %63s", &tick, kind, st, ch, val);
        if (got <= 0)
            continue; /* blank or comment */
        struct faultcmd c = {0};
        char *end = NULL;
        if (got == 5) {
            c.kind = faultcmd_kind_parse(kind);
            c.on = !strcmp(st, "on");
            c.channel = strcmp(ch, "-") ? faultcmd_channel_parse(ch) : 0;
            c.value = strtod(val, &end);
        }
        if (got != 5 || tick < last || c.kind < 0 || (strcmp(st, "on") && strcmp(st, "off")) ||
            c.channel < 0 || *end || faultcmd_normalize(&c, frame_hz) < 0) {
            rc = hb_err_set(e, -EINVAL,
                             "%s:%ld: expected \"TICK KIND on|off CHANNEL|- VALUE\" with ticks "
                             "in increasing order",
                             path, lineno);
            goto fail;
        }
        if (s->n == cap) {
            cap = cap ? 2 * cap : 64;
            void *p = realloc(s->v, (size_t)cap * sizeof *s->v);
            if (!p) {
                rc = hb_err_set(e, -ENOMEM, "%s: out of memory", path);
                goto fail;
            }
            s->v = p;
        }
        s->v[s->n++] = (struct faultcmd_line){tick, c};
        last = tick;
    }
    fclose(f);
    return 0;
fail:
    fclose(f);
    faultcmd_script_free(s);
    return rc;
}

int faultcmd_script_take(struct faultcmd_script *s, struct faults *f, int64_t k,
                         struct faults_event *ev, int max)
{
    while (s->next < s->n && s->v[s->next].tick < k)
        s->next++;
    int n = 0;
    for (; s->next < s->n && s->v[s->next].tick == k; s->next++) {
        struct faults_event one;
        if (faultcmd_apply(f, k, &s->v[s->next].c, &one) == 1 && n < max)
            ev[n++] = one;
    }
    return n;
}

void faultcmd_script_free(struct faultcmd_script *s)
{
    free(s->v);
    s->v = NULL;
    s->n = s->next = 0;
}
