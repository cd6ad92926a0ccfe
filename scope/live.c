#include "scope/live.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

void live_init(struct live *l, const char *instance)
{
    memset(l, 0, sizeof *l);
    snprintf(l->instance, sizeof l->instance, "%s", instance);
    l->run = 1;
    l->last_tick = -1;
}

static void new_run(struct live *l)
{
    l->run++;
    l->run_id = 0;
    l->have_fig = false;
    l->fig_seq = 0;
    l->have_st = false;
    l->ns = l->nev = 0;
    l->last_tick = -1;
}

static void add_sample(struct live *l, const hil_state_t *st, const hil_ctrl_t *c)
{
    struct live_sample *s = &l->s[l->ns % LIVE_SAMPLES];
    s->tick = st->tick;
    s->x_motor_m = st->x_motor_m;
    s->x_table_m = st->x_table_m;
    s->f_drive_n = st->f_drive_n;
    s->bits = st->flags & 0xff;
    s->have_ctrl = c != NULL;
    if (c) {
        s->x_ref_m = c->x_ref_m;
        s->fe_m = c->fe_m;
        s->u_v = c->u_v;
        s->bits |= (c->enabled ? 256 : 0) | (c->killed ? 512 : 0);
    }
    l->ns++;
}

void live_state(struct live *l, const hil_state_t *m)
{
    l->received++;
    /* Ticks going back: another run of this instance has started. */
    if (m->tick < l->last_tick)
        new_run(l);
    l->last_tick = m->tick;
    if (l->have_st) /* its ctrl never came */
        add_sample(l, &l->st, NULL);
    l->st = *m;
    l->have_st = true;
}

void live_ctrl(struct live *l, const hil_ctrl_t *m)
{
    l->received++;
    if (l->have_st && l->st.tick == m->tick) {
        add_sample(l, &l->st, m);
        l->have_st = false;
    }
}

void live_event(struct live *l, const hil_event_t *m)
{
    l->received++;
    l->ev[l->nev % LIVE_EVENTS] = *m;
    l->nev++;
}

void live_figures(struct live *l, const hil_figures_t *m)
{
    l->received++;
    if (l->run_id && m->run_id != l->run_id)
        new_run(l);
    l->run_id = m->run_id;
    l->fig = *m;
    l->have_fig = true;
    l->fig_seq++;
}

bool live_client_pending(const struct live *l, const struct live_client *c)
{
    return c->run != l->run || c->next_s < l->ns || c->next_ev < l->nev ||
           c->fig_seq != l->fig_seq;
}

static const char *mode_name(int m)
{
    return m == 1 ? "lockstep" : m == 2 ? "realtime" : "unknown";
}

static void put_figures(struct jbuf *b, const hil_figures_t *f)
{
    jbuf_printf(b, "{\"tick\":%lld,\"end_tick\":%lld,\"frame_hz\":%d,\"mode\":\"%s\",\"fe_peak_um\":",
                (long long)f->tick, (long long)f->end_tick, f->frame_hz, mode_name(f->mode));
    jbuf_num(b, f->fe_peak_um, 6);
    jbuf_printf(b, ",\"fe_rms_um\":");
    jbuf_num(b, f->fe_rms_um, 6);
    jbuf_printf(b, ",\"table_err_peak_um\":");
    jbuf_num(b, f->table_err_peak_um, 6);
    jbuf_printf(b, ",\"killed\":%s,\"kill_time_s\":", f->killed ? "true" : "false");
    jbuf_num(b, f->kill_time_s, 8);
    jbuf_printf(b, ",\"overruns\":%lld,\"lost_samples\":%lld}", (long long)f->overruns,
                (long long)f->lost_samples);
}

static void put_event(struct jbuf *b, const hil_event_t *e)
{
    jbuf_printf(b, "{\"tick\":%lld,\"code\":%d,\"on\":%s,\"value\":", (long long)e->tick, e->code,
                e->on ? "true" : "false");
    jbuf_num(b, e->value, 9);
    jbuf_printf(b, ",\"source\":");
    jbuf_str(b, (const char *)e->source, sizeof e->source);
    jbuf_printf(b, ",\"text\":");
    jbuf_str(b, (const char *)e->text, sizeof e->text);
    jbuf_printf(b, "}");
}

static void put_sample(struct jbuf *b, const struct live_sample *s)
{
    jbuf_printf(b, "[%lld,", (long long)s->tick);
    if (s->have_ctrl)
        jbuf_num(b, s->x_ref_m, 10);
    else
        jbuf_printf(b, "null");
    jbuf_printf(b, ",");
    jbuf_num(b, s->x_motor_m, 10);
    jbuf_printf(b, ",");
    jbuf_num(b, s->x_table_m, 10);
    jbuf_printf(b, ",");
    if (s->have_ctrl) {
        jbuf_num(b, s->fe_m, 6);
        jbuf_printf(b, ",");
        jbuf_num(b, s->u_v, 6);
    } else {
        jbuf_printf(b, "null,null");
    }
    jbuf_printf(b, ",");
    jbuf_num(b, s->f_drive_n, 6);
    jbuf_printf(b, ",%d]", s->bits);
}

int live_client_next(const struct live *l, struct live_client *c, struct jbuf *out)
{
    if (!live_client_pending(l, c))
        return 0;
    jbuf_reset(out);
    jbuf_printf(out, "{\"t\":\"d\"");
    if (c->run != l->run) {
        c->run = l->run;
        c->next_s = c->next_ev = 0;
        c->fig_seq = 0;
    }
    /* The run header with every message until the figures have said what the run is. */
    if (c->next_s == 0 || c->fig_seq == 0 || c->fig_seq != l->fig_seq) {
        jbuf_printf(out, ",\"run\":{\"n\":%llu,\"instance\":", (unsigned long long)l->run);
        jbuf_str(out, l->instance, sizeof l->instance);
        if (l->have_fig)
            jbuf_printf(out, ",\"run_id\":\"%lld\",\"frame_hz\":%d,\"end_tick\":%lld,\"mode\":\"%s\"",
                        (long long)l->run_id, l->fig.frame_hz, (long long)l->fig.end_tick,
                        mode_name(l->fig.mode));
        jbuf_printf(out, "}");
    }
    /* Fallen behind the history: skip to what is still there. */
    uint64_t lo_s = l->ns > LIVE_SAMPLES ? l->ns - LIVE_SAMPLES : 0;
    uint64_t lo_ev = l->nev > LIVE_EVENTS ? l->nev - LIVE_EVENTS : 0;
    if (c->next_s < lo_s) {
        c->skipped += lo_s - c->next_s;
        c->next_s = lo_s;
    }
    if (c->next_ev < lo_ev) {
        c->skipped += lo_ev - c->next_ev;
        c->next_ev = lo_ev;
    }
    if (c->next_s < l->ns) {
        jbuf_printf(out, ",\"s\":[");
        for (int i = 0; c->next_s < l->ns && i < LIVE_MSG_SAMPLES; i++, c->next_s++) {
            if (i)
                jbuf_printf(out, ",");
            put_sample(out, &l->s[c->next_s % LIVE_SAMPLES]);
        }
        jbuf_printf(out, "]");
    }
    if (c->next_ev < l->nev) {
        jbuf_printf(out, ",\"ev\":[");
        for (int i = 0; c->next_ev < l->nev && i < LIVE_MSG_EVENTS; i++, c->next_ev++) {
            if (i)
                jbuf_printf(out, ",");
            put_event(out, &l->ev[c->next_ev % LIVE_EVENTS]);
        }
        jbuf_printf(out, "]");
    }
    if (c->fig_seq != l->fig_seq && l->have_fig) {
        jbuf_printf(out, ",\"fig\":");
        put_figures(out, &l->fig);
    }
    c->fig_seq = l->fig_seq;
    if (c->skipped) {
        jbuf_printf(out, ",\"skipped\":%llu", (unsigned long long)c->skipped);
        c->skipped = 0;
    }
    jbuf_printf(out, "}");
    return out->oom ? -ENOMEM : 1;
}

int live_parse_fault(const struct jflat *o, uint32_t frame_hz, struct faultcmd *c, long *id,
                     char *err, size_t errlen)
{
    double d;
    *id = jflat_num(o, "id", &d) == 0 ? (long)d : -1;
    const char *kind = jflat_str(o, "kind");
    struct faultcmd r = {0};
    if (!kind || (r.kind = faultcmd_kind_parse(kind)) < 0) {
        snprintf(err, errlen, "unknown fault kind '%s' (collision, saturation, encoder_loss, "
                              "delay, noise, dropout, stuck)", kind ? kind : "");
        return -EINVAL;
    }
    if (jflat_bool(o, "on", &r.on) < 0) {
        snprintf(err, errlen, "\"on\" must be true or false");
        return -EINVAL;
    }
    const char *ch = jflat_str(o, "channel");
    if (ch && ch[0] && (r.channel = faultcmd_channel_parse(ch)) < 0) {
        snprintf(err, errlen, "channel '%s': expected motor, scale or both", ch);
        return -EINVAL;
    }
    bool valued = r.kind == SCEN_FAULT_DELAY || r.kind == SCEN_FAULT_NOISE ||
                  r.kind == SCEN_FAULT_DROPOUT || r.kind == SCEN_FAULT_SATURATION;
    if (r.on && valued) {
        int rc = jflat_num(o, "value", &d);
        if (rc < 0) {
            snprintf(err, errlen, "%s needs a number in \"value\"", kind);
            return -EINVAL;
        }
        /* The page's units, the limits faultd would otherwise clip to silently. */
        if (faultcmd_value(&r, d, frame_hz, err, errlen) < 0)
            return -EINVAL;
    }
    /* faultd normalises (whole frames of its own rate); here only what it would refuse. */
    *c = r;
    return 0;
}
