#include "logd/logger.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "msg/msg.h"

/* The figures so far on the telemetry (never in the log). */
static void publish_figures(struct logd *L)
{
    hil_figures_t f = {0};
    figures_fill(&L->ck.fig, &f);
    int64_t end = shm_clock_end_tick(&L->clock);
    f.end_tick = end == INT64_MAX ? -1 : end;
    f.run_id = (int64_t)shm_clock_run_id(&L->clock);
    f.frame_hz = (int32_t)L->fx.frame_hz;
    f.mode = (int8_t)L->fx.mode;
    struct shm_clock_part_status st[SHM_CLOCK_MAX_PARTS];
    int np = shm_clock_status(&L->clock, st, SHM_CLOCK_MAX_PARTS, INT64_MAX);
    for (int i = 0; i < np; i++)
        f.overruns += (int64_t)st[i].overruns;
    for (int i = 0; i < L->nr; i++)
        f.lost_samples += (int64_t)L->r[i].c.lost;
    uint8_t buf[256];
    int n = hil_figures_t_encode(buf, 0, sizeof buf, &f);
    if (n > 0) {
        char ch[128];
        snprintf(ch, sizeof ch, "%s.figures", L->prefix);
        lcm_publish(L->lcm, ch, buf, n);
    }
}

static const char *errname(int err)
{
    const char *n = strerrorname_np(err);
    return n ? n : "?";
}

/* The log cannot be written (ENOSPC, EIO, EDQUOT, EFBIG ...): a restart would meet the
 * same disk, so this is no crash; log_failed tells main, which stops for good. */
static int log_error(struct logd *L, int err)
{
    L->log_failed = true;
    return hb_err_set(&L->err, -err, "cannot write %s: %s (%s)", L->path, strerror(err),
                       errname(err));
}

/* channel: NULL for the message type's own; axis: which axis's message it is (the
 * figures are the first axis's). */
static int write_msg(struct logd *L, const struct hil_msg_type *t, const char *channel, int axis,
                     const void *msg, int64_t ts_us)
{
    if (!channel)
        channel = t->channel;
    int n = runlog_write(&L->w, t, channel, msg, ts_us);
    if (n == -EIO && L->w.write_errno)
        return log_error(L, L->w.write_errno);
    if (n < 0)
        return n;
    L->ck.eventnum++;
    if (axis == 0)
        figures_feed(&L->ck.fig, t->kind, msg);
    /* Telemetry: a decimated copy of the state and controller messages. */
    if (L->lcm && (t->kind == HIL_MSG_STATE || t->kind == HIL_MSG_CTRL || t->kind == HIL_MSG_EVENT)) {
        int64_t tick = hil_msg_tick(msg);
        if (t->kind == HIL_MSG_EVENT || tick % L->decim == 0) {
            char ch[128];
            snprintf(ch, sizeof ch, "%s.%s", L->prefix, channel);
            lcm_publish(L->lcm, ch, L->w.buf, n);
            if (t->kind == HIL_MSG_CTRL && axis == 0)
                publish_figures(L);
        }
    }
    return 0;
}

static int64_t stamp(const struct logd *L, int64_t tick)
{
    return L->lockstep ? (int64_t)(tick * L->tick_us + 0.5) : hb_wall_us();
}

static int write_bench(struct logd *L, const char *instance, uint64_t seed)
{
    hil_bench_t b = {0};
    b.tick = 0;
    b.frame_hz = (int32_t)L->fx.frame_hz;
    b.plant_hz = (int32_t)L->fx.plant_hz;
    b.mode = (int8_t)L->fx.mode;
    b.seed = (int64_t)seed;
    b.end_tick = L->end_tick == INT64_MAX ? -1 : L->end_tick;
    hil_msg_strcpy(b.instance, sizeof b.instance, instance);
    return write_msg(L, &hil_msg_types[HIL_MSG_BENCH], NULL, 0, &b, stamp(L, 0));
}

/* Everything written so far is on disk and the checkpoint says where it ends. */
static int commit(struct logd *L)
{
    int64_t size = runlog_flushed_size(L->w.log, L->path);
    if (size < 0)
        return log_error(L, (int)-size);
    /* The size check stays: the file may have been cut or written by someone else. */
    if (size != L->w.written) {
        L->log_failed = true;
        return hb_err_set(&L->err, -EIO, "%s holds %lld bytes, not the %lld written to it",
                           L->path, (long long)size, (long long)L->w.written);
    }
    L->ck.offset = L->w.written;
    for (int i = 0; i < L->nr; i++) {
        L->ck.cursor[i] = L->r[i].c.cursor;
        L->ck.lost[i] = L->r[i].c.lost;
    }
    shm_ckpt_commit(&L->ckpt, &L->ck, L->ck.next_tick);
    for (int i = 0; i < L->nr; i++)
        shm_ring_commit(&L->r[i].c);
    return 0;
}

/* Lockstep: has every clock participant finished tick? Then all its events are out. */
static bool all_done(const struct logd *L, int64_t tick)
{
    return shm_clock_all_done(&L->clock, tick);
}

static int drain_events(struct logd *L, int64_t upto, bool lockstep)
{
    uint8_t msg[256];
    for (int i = 0; i < L->nr; i++) {
        struct logd_ring *r = &L->r[i];
        if (r->data)
            continue;
        int64_t t;
        while (shm_ring_peek_tick(&r->c, &t) == 0 || (!lockstep && r->c.cursor < shm_ring_head(&r->ring))) {
            if (lockstep && t > upto)
                break;
            uint64_t lost = 0;
            if (shm_ring_read(&r->c, &t, msg, &lost) < 0)
                break;
            int rc = write_msg(L, &hil_msg_types[r->t->kind], r->channel, r->axis, msg, stamp(L, t));
            if (rc < 0)
                return rc;
        }
    }
    return 0;
}

static int lost_event(struct logd *L, struct logd_ring *r, int64_t tick)
{
    uint64_t n = r->c.lost - r->lost_logged;
    r->lost_logged = r->c.lost;
    char text[96];
    snprintf(text, sizeof text, "lost %llu samples of ring %s (total %llu)",
             (unsigned long long)n, r->name, (unsigned long long)r->c.lost);
    hil_event_t ev = hil_event_make(tick, HIL_EV_TAP_LOST, true, (double)n, "logd", text);
    return write_msg(L, &hil_msg_types[HIL_MSG_EVENT], NULL, 0, &ev, stamp(L, tick));
}

static int run_lockstep(struct logd *L)
{
    uint8_t msg[256];
    /* The end is read again every tick: the controller may end the run early, and does
     * so before it publishes the last batch, so by the time the last tick's data are
     * here the new end is visible. */
    for (int64_t T = L->ck.next_tick; T < shm_clock_end_tick(&L->clock) && !*L->stop; T++) {
        for (int i = 0; i < L->nr; i++) {
            struct logd_ring *r = &L->r[i];
            if (!r->data)
                continue;
            for (;;) {
                int64_t t;
                if (shm_ring_peek_tick(&r->c, &t) == 0) {
                    if (t < T) { /* already written before a restart */
                        shm_ring_read(&r->c, &t, msg, NULL);
                        continue;
                    }
                    if (t > T)
                        return hb_err_set(&L->err, -EPROTO,
                                           "ring %s skipped tick %lld (has %lld)", r->name,
                                           (long long)T, (long long)t);
                    shm_ring_read(&r->c, &t, msg, NULL);
                    int rc = write_msg(L, &hil_msg_types[r->t->kind], r->channel, r->axis, msg, stamp(L, T));
                    if (rc < 0)
                        return rc;
                    break;
                }
                if (*L->stop || shm_clock_stopped(&L->clock))
                    return -ECANCELED;
                /* Caught up: sleep instead of waiting on the ring's futex, so that
                 * producers never pay a wake-up for logd (it is never in a hurry: a
                 * ring holds 4096 frames). */
                hb_sleep_ns(LOGD_POLL_NS);
            }
        }
        /* The tick's events: complete once every participant has finished it. */
        while (!all_done(L, T)) {
            if (*L->stop || shm_clock_stopped(&L->clock))
                return -ECANCELED;
            hb_sleep_ns(LOGD_POLL_NS);
        }
        int rc = drain_events(L, T, true);
        if (rc < 0)
            return rc;
        L->ck.next_tick = T + 1;
        if ((T + 1) % LOGD_COMMIT_TICKS == 0 && (rc = commit(L)) < 0)
            return rc;
    }
    return 0;
}

static int run_realtime(struct logd *L)
{
    uint8_t msg[256];
    int64_t last_commit = hb_now_ns();
    for (;;) {
        int64_t end = shm_clock_end_tick(&L->clock);
        bool over = *L->stop || shm_clock_stopped(&L->clock) ||
                    (shm_clock_released(&L->clock) >= end - 1 && all_done(L, end - 1));
        int64_t rel = shm_clock_released(&L->clock);
        for (int i = 0; i < L->nr; i++) {
            struct logd_ring *r = &L->r[i];
            int64_t t;
            uint64_t lost = 0;
            while (shm_ring_read(&r->c, &t, msg, &lost) == 0) {
                int rc = write_msg(L, &hil_msg_types[r->t->kind], r->channel, r->axis, msg, stamp(L, t));
                if (rc < 0)
                    return rc;
            }
            int rc;
            if (r->c.lost != r->lost_logged && (rc = lost_event(L, r, rel)) < 0)
                return rc;
        }
        if (hb_now_ns() - last_commit > 50000000 || over) {
            int rc = commit(L);
            if (rc < 0)
                return rc;
            last_commit = hb_now_ns();
        }
        if (over)
            return 0;
        hb_sleep_ns(500000);
    }
}


/* A restart: LCM's API numbers a log's events from 0 as it writes them and cannot go
 * on with a file. So the committed events (ck.eventnum of them) are copied into a new
 * log, which numbers them as they were, and that log replaces the old one; what the
 * killed logger wrote after its checkpoint is dropped first. The copy costs a read and a
 * write of the log so far (about 4 MB a second of default run), once per restart. */
static int resume_log(struct logd *L, struct hb_err *e)
{
    char tmp[sizeof L->path + 8];
    snprintf(tmp, sizeof tmp, "%s.resume", L->path);
    /* What the killed logger wrote after its checkpoint goes first: LCM's reader looks
     * past each event for the next one's sync word, and refuses an event followed by
     * anything else. */
    struct stat st;
    if (stat(L->path, &st) < 0)
        return hb_err_set(e, -errno, "cannot resume %s: %s", L->path, strerror(errno));
    if (st.st_size < L->ck.offset)
        return hb_err_set(e, -EPROTO, "%s has %lld bytes, fewer than the %lld its "
                           "checkpoint committed", L->path, (long long)st.st_size,
                           (long long)L->ck.offset);
    if (truncate(L->path, L->ck.offset) < 0)
        return hb_err_set(e, -errno, "cannot resume %s: %s", L->path, strerror(errno));
    lcm_eventlog_t *in = lcm_eventlog_create(L->path, "r");
    if (!in)
        return hb_err_set(e, -errno ? -errno : -EIO, "cannot read %s to resume: %s", L->path,
                           strerror(errno));
    lcm_eventlog_t *out = lcm_eventlog_create(tmp, "w");
    if (!out) {
        int err = errno ? errno : EIO;
        lcm_eventlog_destroy(in);
        return hb_err_set(e, -err, "cannot open %s for writing: %s", tmp, strerror(err));
    }
    int rc = 0;
    for (int64_t i = 0; i < L->ck.eventnum && rc == 0; i++) {
        lcm_eventlog_event_t *ev = lcm_eventlog_read_next_event(in);
        if (!ev)
            rc = hb_err_set(e, -EPROTO, "%s ends after %lld of the %lld events its "
                             "checkpoint committed", L->path, (long long)i,
                             (long long)L->ck.eventnum);
        else if (ev->eventnum != i)
            rc = hb_err_set(e, -EPROTO, "%s: event %lld is numbered %lld", L->path,
                             (long long)i, (long long)ev->eventnum);
        else {
            errno = 0;
            if (lcm_eventlog_write_event(out, ev) < 0) {
                int err = errno ? errno : EIO;
                rc = hb_err_set(e, -err, "cannot write %s: %s (%s)", tmp, strerror(err),
                                 errname(err));
            }
        }
        if (ev)
            lcm_eventlog_free_event(ev);
    }
    lcm_eventlog_destroy(in);
    int64_t size = rc == 0 ? runlog_flushed_size(out, tmp) : -1;
    if (rc == 0 && size < 0)
        rc = hb_err_set(e, (int)size, "cannot write %s: %s (%s)", tmp, strerror((int)-size),
                         errname((int)-size));
    if (rc == 0 && size != L->ck.offset)
        rc = hb_err_set(e, -EPROTO, "%s: its first %lld events take %lld bytes, its "
                         "checkpoint says %lld", L->path, (long long)L->ck.eventnum,
                         (long long)size, (long long)L->ck.offset);
    if (rc == 0 && rename(tmp, L->path) < 0)
        rc = hb_err_set(e, -errno, "cannot replace %s: %s", L->path, strerror(errno));
    if (rc < 0) {
        lcm_eventlog_destroy(out);
        unlink(tmp);
        return rc;
    }
    L->w.log = out;
    L->w.written = L->ck.offset;
    return 0;
}

int logd_open(struct logd *L, const struct logd_cfg *cfg, struct hb_err *e)
{
    memset(L, 0, sizeof *L);
    L->stop = cfg->stop;
    const struct scenario *s = cfg->s;
    char nm[SHM_NAME_MAX];
    int rc;
    if ((rc = shm_name(nm, sizeof nm, cfg->instance, "clock", e)) < 0 ||
        (rc = shm_clock_attach(&L->clock, nm, e)) < 0)
        return rc;
    shm_clock_fixed_of(&L->clock, &L->fx);
    L->lockstep = L->fx.mode == SHM_CLOCK_LOCKSTEP;
    L->end_tick = L->fx.end_tick;
    L->tick_us = 1e6 / L->fx.frame_hz;
    L->wait = (struct shm_wait){s->bench.wait, scenario_spin_ns(s, L->lockstep), cfg->stop};
    enum shm_ring_role role = L->lockstep ? SHM_RING_READER : SHM_RING_TAP;
    struct topo topo;
    topo_of_scenario(&topo, s);
    for (int i = 0; i < topo.nr && L->nr < LOGD_MAX_RINGS; i++) {
        const struct topo_perf_ring *br = &topo.r[i];
        const struct topo_ring *t = br->t;
        if (!t->logged)
            continue;
        struct logd_ring *r = &L->r[L->nr];
        r->t = t;
        r->axis = br->axis;
        snprintf(r->name, sizeof r->name, "%s", br->name);
        r->data = t->kind != HIL_MSG_EVENT;
        if (r->data)
            topo_ring_name(br->axis, topo.axis[br->axis], hil_msg_types[t->kind].channel,
                           r->channel, sizeof r->channel);
        else
            snprintf(r->channel, sizeof r->channel, "%s", hil_msg_types[t->kind].channel);
        struct shm_ring_spec sp = {(uint32_t)topo_slot_size(t->kind), t->capacity};
        if ((rc = shm_name(nm, sizeof nm, cfg->instance, br->name, e)) < 0 ||
            (rc = shm_ring_attach(&r->ring, nm, &sp, e)) < 0)
            return rc;
        if ((rc = shm_ring_consumer_open(&r->c, &r->ring, "logd", role, e)) < 0) {
            shm_ring_close(&r->ring);
            return rc;
        }
        L->nr++;
    }
    if ((rc = runlog_writer_init(&L->w, 4096, e)) < 0)
        return hb_err_prefix(e, rc, "logd");
    /* Where we were: a checkpoint of this run means a restart. */
    if ((rc = shm_name(nm, sizeof nm, cfg->instance, "ckpt.logd", e)) < 0 ||
        (rc = shm_ckpt_open(&L->ckpt, nm, sizeof L->ck, shm_clock_run_id(&L->clock), e)) < 0)
        return rc;
    int64_t t0;
    int got = shm_ckpt_restore(&L->ckpt, &L->ck, &t0, e);
    if (got < 0)
        return got;
    bool resumed = got == 1;
    if (strlen(cfg->out) >= sizeof L->path)
        return hb_err_set(e, -ENAMETOOLONG, "logd: the log's path is too long: %s", cfg->out);
    snprintf(L->path, sizeof L->path, "%s", cfg->out);
    if (resumed) {
        /* Every error of the copy is the file's: a restart would meet it again. */
        if ((rc = resume_log(L, e)) < 0) {
            L->log_failed = true;
            return rc;
        }
        for (int i = 0; i < L->nr; i++) {
            shm_ring_seek(&L->r[i].c, L->ck.cursor[i]);
            L->r[i].c.lost = L->r[i].lost_logged = L->ck.lost[i];
        }
    } else if (runlog_writer_create(&L->w, cfg->out, e) < 0) {
        int err = L->w.write_errno;
        L->log_failed = true;
        return hb_err_set(e, -err, "cannot open %s for writing: %s (%s)", cfg->out,
                           strerror(err), errname(err));
    }
    const char *lurl = cfg->lcm_url ? cfg->lcm_url : getenv("LCM_DEFAULT_URL");
    if (!lurl)
        lurl = "udpm://239.255.76.67:7667?ttl=0";
    if (strcmp(lurl, "none")) {
        L->lcm = lcm_create(lurl);
        if (!L->lcm)
            fprintf(stderr, "logd: warning: no telemetry, LCM URL %s did not open\n", lurl);
    }
    snprintf(L->prefix, sizeof L->prefix, "hil.%s", cfg->instance);
    double thz = cfg->telemetry_hz;
    L->decim = thz > 0 ? (int64_t)(L->fx.frame_hz / thz) : INT64_MAX;
    if (L->decim < 1)
        L->decim = 1;
    if (!resumed)
        figures_init(&L->ck.fig, s);
    if (!L->ck.wrote_bench) {
        if ((rc = write_bench(L, cfg->instance, s->bench.seed)) < 0)
            return hb_err_set(e, rc, "%s", L->err.msg);
        L->ck.wrote_bench = 1;
    }
    return 0;
}

int logd_run(struct logd *L)
{
    return L->lockstep ? run_lockstep(L) : run_realtime(L);
}

int logd_close(struct logd *L, int ran)
{
    int rc = 0;
    /* Stopped alone (a SIGTERM to logd while the bench goes on) in the middle of a tick:
     * some of that tick's rings are read and others not, so a commit now would resume
     * with a cursor past a tick that is not whole in the log. The restart resumes from
     * the last commit instead and cuts what was written after it. */
    bool alone = ran == -ECANCELED && L->lockstep && L->clock.h && !shm_clock_stopped(&L->clock);
    if (L->w.log && (ran == 0 || ran == -ECANCELED) && !alone) {
        /* Whatever is still in the rings (a stopped run's last ticks, late events). */
        rc = drain_events(L, INT64_MAX, false);
        if (rc == 0)
            rc = commit(L);
        if (L->lcm && rc == 0)
            publish_figures(L); /* the last ones: the summary's */
    }
    if (L->w.log) {
        lcm_eventlog_destroy(L->w.log);
        /* After the stream failed, what follows the last commit may end in a torn event
         * (fclose wrote what it could of the buffer). The committed part had its size
         * checked: cut back to it, the file is whole events that LCM's reader reads to
         * the end. Cutting needs no space. */
        if (L->log_failed && truncate(L->path, L->ck.offset) < 0 && rc == 0)
            rc = hb_err_set(&L->err, -errno, "cannot cut %s back to its last commit: %s",
                             L->path, strerror(errno));
    }
    L->w.log = NULL;
    if (L->lcm)
        lcm_destroy(L->lcm);
    L->lcm = NULL;
    runlog_writer_close(&L->w); /* the stream is closed above: frees the buffer */
    for (int i = 0; i < L->nr; i++)
        shm_ring_close(&L->r[i].ring);
    L->nr = 0;
    if (L->ckpt.h)
        shm_ckpt_close(&L->ckpt);
    if (L->clock.h)
        shm_clock_close(&L->clock);
    return rc;
}
