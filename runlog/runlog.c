#include "runlog/runlog.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdalign.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include "common/infile.h"
#include "scenario/scenario.h" /* SCEN_AXIS_NAMES */

/* An LCM log event header: sync, event number, timestamp, channel and data lengths. */
#define LCM_SYNC 0xEDA1DA01u
#define EV_HDR 28
/* LCM channel names are short; ours are at most 5 characters. */
#define MAX_CHANNEL 255

static uint32_t be32(const uint8_t *p)
{
    return (uint32_t)p[0] << 24 | (uint32_t)p[1] << 16 | (uint32_t)p[2] << 8 | p[3];
}

static uint64_t be64(const uint8_t *p)
{
    return (uint64_t)be32(p) << 32 | be32(p + 4);
}

struct parser {
    struct runlog *l;
    const char *name;
    unsigned flags;
    struct hb_err *e;
    size_t off;    /* byte offset of the event being read */
    int64_t evnum; /* its number */
    char chan[MAX_CHANNEL + 1];
    int64_t last_tick[RUNLOG_MAX_AXES][HIL_MSG_N]; /* per data channel, for the order check */
};

/* Where the log stands, for messages: "the whole events before it end at tick T of
 * end_tick E". */
static void where_it_ends(const struct parser *p, char *buf, size_t len)
{
    const struct runlog *l = p->l;
    if (!l->have_bench)
        snprintf(buf, len, "no bench record read yet");
    else if (l->bench.end_tick > 0)
        snprintf(buf, len, "the whole events before it end at tick %lld of end_tick %lld",
                 (long long)l->ticks - 1, (long long)l->bench.end_tick);
    else
        snprintf(buf, len, "the whole events before it end at tick %lld (open-ended run)",
                 (long long)l->ticks - 1);
}

/* A corrupt or truncated event at p->off: an error, or with RUNLOG_PARTIAL the end
 * of what is read (l->note). Returns the negative code to stop with, or 1 (stop,
 * keeping what was read). */
static int bad(struct parser *p, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static int bad(struct parser *p, const char *fmt, ...)
{
    char why[300], ends[160];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(why, sizeof why, fmt, ap);
    va_end(ap);
    where_it_ends(p, ends, sizeof ends);
    if ((p->flags & RUNLOG_PARTIAL) && p->l->have_bench) {
        snprintf(p->l->note, sizeof p->l->note,
                 "%.250s: byte %zu, event %lld: %.300s; read up to it", p->name, p->off,
                 (long long)p->evnum, why);
        return 1;
    }
    return hb_err_set(p->e, -EINVAL, "%s: byte %zu, event %lld: %s; %s%s", p->name, p->off,
                       (long long)p->evnum, why, ends,
                       p->l->have_bench ? " (--partial reads up to it)" : "");
}

static bool finite_all(const double *v, int n, int *which)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i])) {
            *which = i;
            return false;
        }
    return true;
}

static bool nul_terminated(const int8_t *s, size_t n)
{
    return memchr(s, 0, n) != NULL;
}

/* What is wrong with a decoded message's values, or NULL. */
static const char *check_values(enum hil_msg_kind k, const void *m, char *buf, size_t len)
{
    int i;
    switch (k) {
    case HIL_MSG_CMD: {
        const hil_cmd_t *c = m;
        if (!isfinite(c->u_v))
            return "u_v is not finite";
        if (c->enable != 0 && c->enable != 1)
            return "enable is neither 0 nor 1";
        return NULL;
    }
    case HIL_MSG_DRIVE: {
        const hil_drive_t *d = m;
        if (!isfinite(d->u_v))
            return "u_v is not finite";
        if (d->enable != 0 && d->enable != 1)
            return "enable is neither 0 nor 1";
        return NULL;
    }
    case HIL_MSG_STATE: {
        static const char *const names[] = {"x_table_m", "x_motor_m",    "v_mps", "a_mps2",
                                            "f_drive_n", "f_friction_n", "defl_m"};
        const hil_state_t *s = m;
        const double v[] = {s->x_table_m, s->x_motor_m,    s->v_mps, s->a_mps2,
                            s->f_drive_n, s->f_friction_n, s->defl_m};
        if (!finite_all(v, 7, &i)) {
            snprintf(buf, len, "%s is not finite", names[i]);
            return buf;
        }
        return NULL;
    }
    case HIL_MSG_FB:
        return NULL;
    case HIL_MSG_CTRL: {
        static const char *const names[] = {"x_ref_m",    "v_ref_mps", "a_ref_mps2", "pos_fb_m",
                                            "vel_fb_mps", "fe_m",      "u_v"};
        const hil_ctrl_t *c = m;
        const double v[] = {c->x_ref_m,    c->v_ref_mps, c->a_ref_mps2, c->pos_fb_m,
                            c->vel_fb_mps, c->fe_m,      c->u_v};
        if (!finite_all(v, 7, &i)) {
            snprintf(buf, len, "%s is not finite", names[i]);
            return buf;
        }
        if ((c->enabled != 0 && c->enabled != 1) || (c->killed != 0 && c->killed != 1))
            return "enabled or killed is neither 0 nor 1";
        return NULL;
    }
    case HIL_MSG_EVENT: {
        const hil_event_t *v = m;
        if (v->on != 0 && v->on != 1)
            return "on is neither 0 nor 1";
        if (!nul_terminated(v->source, sizeof v->source) ||
            !nul_terminated(v->text, sizeof v->text))
            return "its source or text is not NUL-terminated";
        return NULL;
    }
    case HIL_MSG_BENCH: {
        /* Everything that divides, sizes or counts later (replay's substeps, export's
         * rows) is checked here, with the bounds hil run starts a bench with. */
        const hil_bench_t *b = m;
        if (b->tick != 0)
            snprintf(buf, len, "bench record with tick %lld, not 0", (long long)b->tick);
        else if (b->frame_hz < 100 || b->frame_hz > 1000000)
            snprintf(buf, len, "bench record: frame_hz %d outside 100 .. 1000000", b->frame_hz);
        else if (b->plant_hz < 100 || b->plant_hz > 10000000)
            snprintf(buf, len, "bench record: plant_hz %d outside 100 .. 10000000",
                     b->plant_hz);
        else if (b->plant_hz % b->frame_hz)
            snprintf(buf, len,
                     "bench record: plant_hz %d is not a whole multiple of frame_hz %d",
                     b->plant_hz, b->frame_hz);
        else if (b->mode != 1 && b->mode != 2)
            snprintf(buf, len, "bench record: mode %d, neither 1 (lockstep) nor 2 (realtime)",
                     b->mode);
        else if (b->end_tick != -1 && (b->end_tick < 1 || b->end_tick > RUNLOG_MAX_TICKS))
            snprintf(buf, len, "bench record: end_tick %lld outside 1 .. %lld",
                     (long long)b->end_tick, RUNLOG_MAX_TICKS);
        else if (!nul_terminated(b->instance, sizeof b->instance))
            snprintf(buf, len, "bench record: instance name not NUL-terminated");
        else
            return NULL;
        return buf;
    }
    default:
        return "unknown message kind";
    }
}

static int append(struct parser *p, const struct hil_msg_type *t, int axis, const void *msg)
{
    struct runlog *l = p->l;
    int k = t->kind;
    void **data = axis ? &l->ax[axis].data[k] : &l->data[k];
    size_t *n = axis ? &l->ax[axis].n[k] : &l->n[k];
    size_t *capp = axis ? &l->ax[axis].cap[k] : &l->cap[k];
    if (*n == *capp) {
        size_t cap = *capp ? 2 * *capp : 1024;
        void *d = realloc(*data, cap * t->size);
        if (!d)
            return hb_err_set(p->e, -ENOMEM, "%s: out of memory at event %lld", p->name,
                               (long long)p->evnum);
        *data = d;
        *capp = cap;
    }
    memcpy((char *)*data + *n * t->size, msg, t->size);
    (*n)++;
    return 0;
}

int runlog_axis(const struct runlog *l, const char *name)
{
    for (int a = 1; a < l->naxes; a++)
        if (!strcmp(l->ax[a].name, name))
            return a;
    return -1;
}

void runlog_axis_view(const struct runlog *l, int a, struct runlog *view)
{
    *view = *l;
    if (a <= 0 || a >= l->naxes)
        return;
    for (int k = 0; k < HIL_MSG_N; k++)
        if (k != HIL_MSG_EVENT && k != HIL_MSG_BENCH) {
            view->data[k] = l->ax[a].data[k];
            view->n[k] = l->ax[a].n[k];
            view->cap[k] = l->ax[a].cap[k];
        }
}

/* "y.state": a data channel of a further axis. Returns its type and sets *axis (a new
 * axis is added), or NULL. */
static const struct hil_msg_type *axis_channel(struct parser *p, int *axis)
{
    struct runlog *l = p->l;
    const char *dot = strchr(p->chan, '.');
    if (!dot || dot - p->chan != 1 || !strchr(SCEN_AXIS_NAMES, p->chan[0]))
        return NULL;
    const struct hil_msg_type *t = hil_msg_by_channel(dot + 1);
    if (!t || t->kind == HIL_MSG_EVENT || t->kind == HIL_MSG_BENCH)
        return NULL;
    char name[2] = {p->chan[0], 0};
    int a = runlog_axis(l, name);
    if (a < 0) {
        if (l->naxes >= RUNLOG_MAX_AXES)
            return NULL;
        a = l->naxes++;
        snprintf(l->ax[a].name, sizeof l->ax[a].name, "%s", name);
    }
    *axis = a;
    return t;
}

/* One event at p->off of length evlen (header included, already within the file).
 * Returns 0 (go on), 1 (stop, partial), or negative errno. */
static int event(struct parser *p, const uint8_t *data, int32_t dlen)
{
    struct runlog *l = p->l;
    const struct hil_msg_type *t = hil_msg_by_channel(p->chan);
    int axis = 0;
    if (!t && p->evnum > 0)
        t = axis_channel(p, &axis);
    if (p->evnum == 0 && (!t || t->kind != HIL_MSG_BENCH))
        return bad(p,
                   "the first event is on channel '%.40s', not the bench record (not a run "
                   "log written by logd?)",
                   p->chan);
    if (!t) {
        l->other_channels++;
        return 0;
    }
    /* Decoded into a zeroed buffer: padding bytes too, so structs can be compared. */
    alignas(16) uint8_t msg[512];
    _Static_assert(sizeof(hil_event_t) <= sizeof msg && sizeof(hil_state_t) <= sizeof msg &&
                       sizeof(hil_ctrl_t) <= sizeof msg && sizeof(hil_bench_t) <= sizeof msg,
                   "messages fit");
    memset(msg, 0, sizeof msg);
    if (t->decode(data, dlen, msg) < 0 || t->encoded_size(msg) != dlen)
        return bad(p, "%d bytes on channel %s do not decode as one %s message", dlen, p->chan,
                   t->channel);
    char buf[160];
    const char *why = check_values(t->kind, msg, buf, sizeof buf);
    int64_t tick = hil_msg_tick(msg);
    if (why)
        return bad(p, "channel %s, tick %lld: %s", p->chan, (long long)tick, why);
    if (t->kind == HIL_MSG_BENCH) {
        if (l->have_bench)
            return bad(p, "a second bench record");
        l->have_bench = true;
        memcpy(&l->bench, msg, sizeof l->bench);
        return append(p, t, 0, msg);
    }
    int64_t end = l->bench.end_tick > 0 ? l->bench.end_tick : RUNLOG_MAX_TICKS;
    bool data_ch = t->kind != HIL_MSG_EVENT;
    /* An event may come at end_tick: a daemon restarted after its last tick says it
     * resumed there. */
    if (tick < 0 || tick > end - (data_ch ? 1 : 0))
        return bad(p, "channel %s: tick %lld outside 0 .. %lld (end_tick %lld)", p->chan,
                   (long long)tick, (long long)(end - (data_ch ? 1 : 0)),
                   (long long)l->bench.end_tick);
    if (data_ch && l->end_event_tick >= 0 && tick > l->end_event_tick)
        return bad(p, "channel %s: tick %lld after the controller ended the run at tick %lld",
                   p->chan, (long long)tick, (long long)l->end_event_tick);
    if (!data_ch && ((const hil_event_t *)msg)->code == HIL_EV_END) {
        if (l->end_event_tick >= 0)
            return bad(p, "a second end of the run (tick %lld, after tick %lld)",
                       (long long)tick, (long long)l->end_event_tick);
        if (tick < l->ticks - 1)
            return bad(p, "the run ends at tick %lld, but data of tick %lld came before",
                       (long long)tick, (long long)l->ticks - 1);
        l->end_event_tick = tick;
    }
    if (data_ch) {
        if (tick <= p->last_tick[axis][t->kind])
            return bad(p, "channel %s: tick %lld after tick %lld (out of order)", p->chan,
                       (long long)tick, (long long)p->last_tick[axis][t->kind]);
        p->last_tick[axis][t->kind] = tick;
        if (tick + 1 > l->ticks)
            l->ticks = tick + 1;
    }
    return append(p, t, axis, msg);
}

int runlog_parse(struct runlog *l, const uint8_t *buf, size_t len, const char *name,
                 unsigned flags, struct hb_err *e)
{
    memset(l, 0, sizeof *l);
    l->end_event_tick = -1;
    snprintf(l->path, sizeof l->path, "%s", name);
    struct parser p = {.l = l, .name = name, .flags = flags, .e = e};
    l->naxes = 1;
    for (int a = 0; a < RUNLOG_MAX_AXES; a++)
        for (int k = 0; k < HIL_MSG_N; k++)
            p.last_tick[a][k] = -1;
    int rc = 0;
    if (len == 0) {
        rc = hb_err_set(e, -EINVAL, "%s: empty file, not a run log", name);
        goto out;
    }
    while (p.off < len) {
        size_t left = len - p.off;
        const uint8_t *h = buf + p.off;
        if (left < EV_HDR) {
            rc = bad(&p, "truncated: %zu bytes of an event header (28)", left);
            break;
        }
        if (be32(h) != LCM_SYNC) {
            rc = p.off == 0
                     ? hb_err_set(e, -EINVAL,
                                   "%s: not an LCM log (it starts with 0x%08x, not LCM's "
                                   "sync word 0xEDA1DA01)",
                                   name, be32(h))
                     : bad(&p,
                           "no event starts here (0x%08x, not LCM's sync word "
                           "0xEDA1DA01)",
                           be32(h));
            break;
        }
        int64_t num = (int64_t)be64(h + 4);
        int32_t clen = (int32_t)be32(h + 20), dlen = (int32_t)be32(h + 24);
        if (num != p.evnum) {
            rc = bad(&p, "event number %lld, expected %lld (events lost or corrupt)",
                     (long long)num, (long long)p.evnum);
            break;
        }
        if (clen < 1 || clen > MAX_CHANNEL || dlen < 0) {
            rc = bad(&p, "channel length %d, data length %d (corrupt header)", clen, dlen);
            break;
        }
        if ((uint64_t)clen + (uint64_t)dlen > left - EV_HDR) {
            rc = bad(&p, "truncated: the event needs %llu bytes, the file has %zu left",
                     (unsigned long long)EV_HDR + (uint64_t)clen + (uint64_t)dlen, left);
            break;
        }
        memcpy(p.chan, h + EV_HDR, (size_t)clen);
        p.chan[clen] = 0;
        if (strlen(p.chan) != (size_t)clen) {
            rc = bad(&p, "a NUL byte in the channel name");
            break;
        }
        rc = event(&p, h + EV_HDR + clen, dlen);
        if (rc != 0)
            break;
        l->events++;
        p.evnum++;
        p.off += EV_HDR + (size_t)clen + (size_t)dlen;
    }
    if (rc < 0)
        goto out;
    bool whole = rc == 0; /* read to the end of the file */
    rc = 0;
    if (!l->have_bench) {
        rc = hb_err_set(e, -EINVAL, "%s: no bench record (not a run log written by logd?)",
                         name);
        goto out;
    }
    int64_t want = l->end_event_tick >= 0 ? l->end_event_tick + 1 : l->bench.end_tick;
    l->complete = whole && (want < 0 || l->ticks == want);
    if (whole && !l->complete) {
        char msg[sizeof l->note];
        if (l->end_event_tick >= 0)
            snprintf(msg, sizeof msg,
                     "%.250s: the log ends at tick %lld, but the controller ended the run at "
                     "tick %lld: a truncated file",
                     name, (long long)l->ticks - 1, (long long)l->end_event_tick);
        else
            snprintf(msg, sizeof msg,
                     "%.250s: the log ends at tick %lld, but the run was to have %lld ticks "
                     "(end_tick): an interrupted run or a truncated file",
                     name, (long long)l->ticks - 1, (long long)l->bench.end_tick);
        if (!(flags & RUNLOG_PARTIAL)) {
            rc = hb_err_set(e, -EINVAL, "%s (--partial reads it anyway)", msg);
            goto out;
        }
        snprintf(l->note, sizeof l->note, "%s", msg);
    }
out:
    if (rc < 0)
        runlog_free(l);
    return rc;
}

static int load_own(struct runlog *l, const char *path, unsigned flags, struct hb_err *e)
{
    int fd = open(path, O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
    if (fd < 0)
        return hb_err_set(e, -errno, "cannot open %s: %s", path, strerror(errno));
    struct stat st;
    int rc = 0;
    if (fstat(fd, &st) < 0)
        rc = hb_err_set(e, -errno, "%s: %s", path, strerror(errno));
    else if (!S_ISREG(st.st_mode))
        rc = hb_err_set(e, -EINVAL, "%s is not a regular file", path);
    else if (st.st_size > RUNLOG_MAX_OWN)
        rc = hb_err_set(e, -EFBIG, "%s: %lld bytes, larger than the %lld a run's own log may "
                         "have", path, (long long)st.st_size, (long long)RUNLOG_MAX_OWN);
    if (rc < 0) {
        close(fd);
        return rc;
    }
    size_t len = (size_t)st.st_size;
    void *m = len ? mmap(NULL, len, PROT_READ, MAP_PRIVATE, fd, 0) : NULL;
    close(fd);
    if (len && m == MAP_FAILED)
        return hb_err_set(e, -errno, "cannot map %s: %s", path, strerror(errno));
    rc = runlog_parse(l, m, len, path, flags, e);
    if (m)
        munmap(m, len);
    return rc;
}

int runlog_load_flags(struct runlog *l, const char *path, unsigned flags, struct hb_err *e)
{
    memset(l, 0, sizeof *l);
    if (flags & RUNLOG_OWN)
        return load_own(l, path, flags, e);
    uint8_t *buf;
    size_t len;
    int rc = infile_read(path, INFILE_MAX_DATA, &buf, &len, e);
    if (rc < 0)
        return rc;
    rc = runlog_parse(l, buf, len, path, flags, e);
    free(buf);
    return rc;
}

int runlog_load(struct runlog *l, const char *path, struct hb_err *e)
{
    return runlog_load_flags(l, path, 0, e);
}

void runlog_free(struct runlog *l)
{
    for (int k = 0; k < HIL_MSG_N; k++) {
        free(l->data[k]);
        l->data[k] = NULL;
        l->n[k] = l->cap[k] = 0;
        for (int a = 1; a < RUNLOG_MAX_AXES; a++) {
            free(l->ax[a].data[k]);
            l->ax[a].data[k] = NULL;
            l->ax[a].n[k] = l->ax[a].cap[k] = 0;
        }
    }
}
