#include "msg/faultmsg.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

static const char *const channel_names[] = {"", "motor", "scale", "both"};

int faultcmd_kind_parse(const char *name)
{
    for (int k = 0; k < FAULTCMD_KINDS; k++)
        if (!strcmp(name, scenario_fault_kind_name((enum scen_fault_kind)k)))
            return k;
    return -EINVAL;
}

int faultcmd_channel_parse(const char *name)
{
    for (int c = SCEN_CH_MOTOR; c <= SCEN_CH_BOTH; c++)
        if (!strcmp(name, channel_names[c]))
            return c;
    return -EINVAL;
}

const char *faultcmd_channel_name(int channel)
{
    return channel >= 0 && channel <= SCEN_CH_BOTH ? channel_names[channel] : "";
}


int faultcmd_normalize(struct faultcmd *c, uint32_t frame_hz)
{
    if (c->kind < 0 || c->kind >= FAULTCMD_KINDS || c->channel < 0 || c->channel > SCEN_CH_BOTH)
        return -EINVAL;
    struct faultcmd n = *c;
    if (!n.on) {
        /* Off names only the slot. */
        n.channel = 0;
        n.value = 0;
        *c = n;
        return 0;
    }
    if (!faultcmd_feedback_kind(n.kind))
        n.channel = 0;
    else if (n.channel == 0)
        n.channel = n.kind == SCEN_FAULT_DELAY ? SCEN_CH_SCALE : SCEN_CH_BOTH;
    switch (n.kind) {
    case SCEN_FAULT_DELAY: {
        if (!isfinite(n.value))
            return -EINVAL;
        double fr = n.value * frame_hz;
        long long frames = fr <= 0 ? 0 : fr >= FAULTCMD_DELAY_FRAMES - 1 ? FAULTCMD_DELAY_FRAMES - 1 : llround(fr);
        /* frames / frame_hz, multiplied by frame_hz again, is within an ulp of frames:
         * normalising the result gives the same frames and the same value. */
        n.value = (double)frames / frame_hz;
        break;
    }
    case SCEN_FAULT_NOISE:
    case SCEN_FAULT_SATURATION:
        if (!isfinite(n.value))
            return -EINVAL;
        n.value = n.value < 0 ? 0 : n.value;
        break;
    case SCEN_FAULT_DROPOUT:
        if (!isfinite(n.value))
            return -EINVAL;
        n.value = n.value < 0 ? 0 : n.value > 1 ? 1 : n.value;
        break;
    default:
        n.value = 0;
        break;
    }
    *c = n;
    return 0;
}

int faultcmd_value(struct faultcmd *c, double v, uint32_t frame_hz, char *err, size_t errlen)
{
    const char *name = scenario_fault_kind_name((enum scen_fault_kind)c->kind);
    if (!isfinite(v)) {
        snprintf(err, errlen, "%s %g: not a finite number", name, v);
        return -EINVAL;
    }
    double max_delay_ms = frame_hz ? (FAULTCMD_DELAY_FRAMES - 1) * 1e3 / frame_hz : INFINITY;
    switch (c->kind) {
    case SCEN_FAULT_DELAY:
        if (v < 0 && !frame_hz) {
            snprintf(err, errlen, "delay %g ms: must not be negative", v);
            return -EINVAL;
        }
        if (v < 0 || v > max_delay_ms) {
            snprintf(err, errlen, "delay %g ms: must be 0..%g ms (faultd's delay line)", v,
                     max_delay_ms);
            return -EINVAL;
        }
        c->value = v * 1e-3;
        return 0;
    case SCEN_FAULT_NOISE:
        if (v < 0 || v > 1e6) {
            snprintf(err, errlen, "noise sigma %g um: must be 0..1e6 um", v);
            return -EINVAL;
        }
        c->value = v * 1e-6;
        return 0;
    case SCEN_FAULT_DROPOUT:
        if (v < 0 || v > 1) {
            snprintf(err, errlen, "dropout p %g: must be 0..1", v);
            return -EINVAL;
        }
        c->value = v;
        return 0;
    case SCEN_FAULT_SATURATION:
        if (v < 0 || v > 100) {
            snprintf(err, errlen, "saturation limit %g V: must be 0..100 V", v);
            return -EINVAL;
        }
        c->value = v;
        return 0;
    default:
        snprintf(err, errlen, "%s takes no value", name);
        return -EINVAL;
    }
}

int faultcmd_from_event(const hil_event_t *ev, struct faultcmd *c)
{
    char text[sizeof ev->text + 1], source[sizeof ev->source + 1];
    memcpy(text, ev->text, sizeof ev->text);
    text[sizeof ev->text] = 0;
    memcpy(source, ev->source, sizeof ev->source);
    source[sizeof ev->source] = 0;
    if (ev->code != HIL_EV_FAULT || strcmp(source, "faultd") || strncmp(text, "manual ", 7))
        return -ENOENT;
    char kind[16], st[4], ch[8];
    int n = sscanf(text, "manual %15s %3s %7s", kind, st, ch);
    if (n < 2)
        return -ENOENT;
    int k = faultcmd_kind_parse(kind);
    if (k < 0 || (strcmp(st, "on") && strcmp(st, "off")))
        return -ENOENT;
    struct faultcmd r = {.kind = k, .on = !strcmp(st, "on")};
    if (r.on) {
        if (faultcmd_feedback_kind(k)) {
            if (n < 3 || (r.channel = faultcmd_channel_parse(ch)) < 0)
                return -ENOENT;
        }
        r.value = ev->value;
    }
    *c = r;
    return 0;
}

int faultcmd_log_push(struct faultcmd_log *log, const struct faultcmd *c)
{
    uint64_t w = atomic_load_explicit(&log->written, memory_order_relaxed);
    if (w - atomic_load_explicit(&log->taken, memory_order_acquire) >= FAULTCMD_LOG_CAP) {
        atomic_fetch_add_explicit(&log->dropped, 1, memory_order_relaxed);
        return -ENOSPC;
    }
    struct faultcmd_entry *en = &log->e[w % FAULTCMD_LOG_CAP];
    atomic_store_explicit(&en->applied, 0, memory_order_relaxed);
    en->c = *c;
    /* Release: the reader that sees the new count sees the entry. */
    atomic_store_explicit(&log->written, w + 1, memory_order_release);
    return 0;
}

int faultcmd_script_write(FILE *f, int64_t tick, const struct faultcmd *c)
{
    const char *ch = faultcmd_channel_name(c->channel);
    fprintf(f, "%lld %s %s %s %a\n", (long long)tick,
            scenario_fault_kind_name((enum scen_fault_kind)c->kind), c->on ? "on" : "off",
            ch[0] ? ch : "-", c->value);
    return ferror(f) ? -EIO : 0;
}
