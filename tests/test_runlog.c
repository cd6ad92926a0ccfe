/* The run-log reader (runlog/runlog.h) against logs written with LCM's own writer
 * (lcm_eventlog_write_event, the library logd uses), intact and damaged as a careless
 * or hostile user leaves them: a tick of 2^40 or 2^62, a bench record with frame_hz
 * 0, -1 or 3, a log cut to half, a corrupted event length, non-finite values,
 * unterminated strings, events out of order, and 200 random corruptions (truncations,
 * 1/4/16-bit flips)
 * that must each give a clean error or a log whose every value passes the checks. */
#include <errno.h>
#include <lcm/eventlog.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "common/infile.h"
#include "runlog/runlog.h"
#include "tests/check.h"
#include "tests/corrupt.h"

#define TICKS 500

static char path[128];

struct opts {
    int64_t end_tick, frame_hz, plant_hz;
    int64_t state_tick_at; /* tick at which the state message gets bad_tick */
    int64_t bad_tick;
    double state_x;         /* x_table_m of every state (NAN to corrupt) */
    bool unterminated_text; /* the event's text fills all 96 bytes */
    int64_t end_at;         /* an HIL_EV_END at this tick (-1: none) */
    int64_t ticks;          /* data ticks written (0: TICKS) */
    int64_t end_again;      /* a second HIL_EV_END at this tick (-1: none) */
    int64_t cut_data_after; /* no data messages after this tick, events still (-1: none) */
};

static const struct opts good = {TICKS, 10000, 80000, -1, 0, 0.075, false, -1, 0, -1, -1};

static void put(lcm_eventlog_t *log, enum hil_msg_kind k, const void *msg)
{
    uint8_t buf[1024];
    const struct hil_msg_type *t = &hil_msg_types[k];
    int n = t->encode(buf, sizeof buf, msg);
    lcm_eventlog_event_t ev = {0};
    ev.timestamp = (int64_t)((uint64_t)hil_msg_tick(msg) * 100u); /* wraps for the 2^62 ticks */
    ev.channel = (char *)t->channel;
    ev.channellen = (int32_t)strlen(t->channel);
    ev.data = buf;
    ev.datalen = n;
    if (n < 0 || lcm_eventlog_write_event(log, &ev) < 0) {
        fprintf(stderr, "cannot write the test log\n");
        exit(2);
    }
}

/* A log as logd writes one: the bench record, then per tick every data channel, and an
 * event at tick 10. */
static void write_log(const struct opts *o)
{
    lcm_eventlog_t *log = lcm_eventlog_create(path, "w");
    if (!log)
        exit(2);
    hil_bench_t b = {0};
    b.frame_hz = (int32_t)o->frame_hz;
    b.plant_hz = (int32_t)o->plant_hz;
    b.mode = 1;
    b.seed = 1;
    b.end_tick = o->end_tick;
    hil_msg_strcpy(b.instance, sizeof b.instance, "test");
    put(log, HIL_MSG_BENCH, &b);
    int64_t ticks = o->ticks ? o->ticks : TICKS;
    for (int64_t k = 0; k < ticks; k++) {
        hil_cmd_t c = {.tick = k, .u_v = 0.1, .enable = 1};
        hil_drive_t d = {.tick = k, .u_v = 0.1, .enable = 1};
        hil_state_t s = {.tick = k == o->state_tick_at ? o->bad_tick : k,
                         .x_table_m = o->state_x,
                         .x_motor_m = 0.075,
                         .motor_counts = 19660800};
        hil_fb_t f = {.tick = k, .motor_counts = 19660800};
        hil_ctrl_t t = {.tick = k, .x_ref_m = 0.075, .pos_fb_m = 0.075, .enabled = 1};
        if (o->cut_data_after < 0 || k <= o->cut_data_after) {
            put(log, HIL_MSG_CMD, &c);
            put(log, HIL_MSG_DRIVE, &d);
            put(log, HIL_MSG_STATE, &s);
            put(log, HIL_MSG_FB, &f);
            put(log, HIL_MSG_CTRL, &t);
        }
        if (k == 10) {
            hil_event_t ev = {.tick = k, .code = 1, .on = 1, .value = 2};
            hil_msg_strcpy(ev.source, sizeof ev.source, "faultd");
            hil_msg_strcpy(ev.text, sizeof ev.text, "fault on");
            if (o->unterminated_text)
                memset(ev.text, 'x', sizeof ev.text);
            put(log, HIL_MSG_EVENT, &ev);
        }
        for (int i = 0; i < 2; i++)
            if (k == (i ? o->end_again : o->end_at)) {
                hil_event_t ev = {.tick = k, .code = HIL_EV_END, .on = 1};
                hil_msg_strcpy(ev.source, sizeof ev.source, "linuxcnc");
                put(log, HIL_MSG_EVENT, &ev);
            }
    }
    lcm_eventlog_destroy(log);
}

static uint8_t *slurp(size_t *len)
{
    FILE *f = fopen(path, "rb");
    fseek(f, 0, SEEK_END);
    *len = (size_t)ftell(f);
    fseek(f, 0, SEEK_SET);
    uint8_t *b = malloc(*len + 1);
    if (fread(b, 1, *len, f) != *len)
        exit(2);
    fclose(f);
    return b;
}

static int load(struct runlog *l, unsigned flags, struct hb_err *e)
{
    e->msg[0] = 0;
    return runlog_load_flags(l, path, flags, e);
}

/* Everything a loaded log promises its users (the invariants the commands rely on). */
static const char *invariants(const struct runlog *l)
{
    if (!l->have_bench || l->bench.frame_hz < 100 || l->bench.plant_hz % l->bench.frame_hz)
        return "bench record";
    for (int k = 0; k < HIL_MSG_N; k++) {
        if (k == HIL_MSG_BENCH)
            continue;
        size_t sz = hil_msg_types[k].size;
        int64_t prev = -1;
        for (size_t i = 0; i < l->n[k]; i++) {
            int64_t t = hil_msg_tick((const char *)l->data[k] + i * sz);
            if (t < 0 || t > l->bench.end_tick || (k != HIL_MSG_EVENT && t <= prev))
                return "tick range or order";
            prev = t;
        }
    }
    for (size_t i = 0; i < l->n[HIL_MSG_STATE]; i++)
        if (!isfinite(runlog_state(l)[i].x_table_m))
            return "a non-finite state";
    for (size_t i = 0; i < l->n[HIL_MSG_EVENT]; i++)
        if (!memchr(runlog_events(l)[i].text, 0, sizeof runlog_events(l)[i].text))
            return "an unterminated text";
    return NULL;
}

int main(void)
{
    snprintf(path, sizeof path, "/tmp/hil-test-runlog-%d.lcm", (int)getpid());
    struct runlog l;
    struct hb_err e;

    CHECK_CASE("a log written by LCM's writer reads back whole")
    {
        write_log(&good);
        int rc = load(&l, 0, &e);
        CHECK(rc == 0, "rc %d: %s", rc, e.msg);
        CHECK(l.complete && l.ticks == TICKS && l.n[HIL_MSG_STATE] == TICKS &&
                  l.n[HIL_MSG_EVENT] == 1 && l.bench.frame_hz == 10000,
              "complete %d ticks %lld states %zu", l.complete, (long long)l.ticks,
              l.n[HIL_MSG_STATE]);
        CHECK(!invariants(&l), "%s", invariants(&l));
        runlog_free(&l);
    }
    CHECK_CASE("a run's own log (RUNLOG_OWN: hil run's summary) reads as any log, mapped; "
               "beyond INFILE_MAX_DATA (a 10 kHz run of more than 4 minutes) it is not refused "
               "for its size, another input is")
    {
        write_log(&good);
        int rc = load(&l, RUNLOG_OWN, &e);
        CHECK(rc == 0 && l.complete && l.ticks == TICKS && l.n[HIL_MSG_STATE] == TICKS,
              "rc %d: %s", rc, e.msg);
        CHECK(!invariants(&l), "%s", invariants(&l));
        runlog_free(&l);
        /* A sparse file of 1 GiB + 1 byte: zeros, which are no LCM log. */
        FILE *f = fopen(path, "w");
        CHECK(f && ftruncate(fileno(f), INFILE_MAX_DATA + 1) == 0, "sparse file");
        if (f)
            fclose(f);
        rc = load(&l, 0, &e);
        CHECK(rc == -EFBIG && strstr(e.msg, "larger than"), "as an input: rc %d: %s", rc, e.msg);
        rc = load(&l, RUNLOG_OWN, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "not an LCM log"), "as the run's own: rc %d: %s",
              rc, e.msg);
        runlog_free(&l);
        unlink(path);
    }
    CHECK_CASE("a run the controller ended early: complete at its HIL_EV_END; data after it, "
               "a second end, or a file cut before it are refused")
    {
        struct opts o = good;
        o.end_tick = 100000;
        o.end_at = 299;
        o.ticks = 300;
        write_log(&o);
        int rc = load(&l, 0, &e);
        CHECK(rc == 0 && l.complete && l.end_event_tick == 299 && l.ticks == 300,
              "rc %d complete %d end %lld: %s", rc, l.complete, (long long)l.end_event_tick, e.msg);
        if (rc == 0)
            runlog_free(&l);
        o.ticks = 320; /* data after the end */
        write_log(&o);
        rc = load(&l, 0, &e);
        CHECK(rc < 0 && strstr(e.msg, "after the controller ended the run at tick 299"), "rc %d: %s",
              rc, e.msg);
        /* The end event at 299, but the data stop at 249: a file cut short. */
        o.ticks = 300;
        o.cut_data_after = 249;
        write_log(&o);
        rc = load(&l, 0, &e);
        CHECK(rc < 0 && strstr(e.msg, "the controller ended the run at tick 299: a truncated file"),
              "rc %d: %s", rc, e.msg);
        o.cut_data_after = -1;
        o.ticks = 300;
        o.end_again = 299;
        write_log(&o);
        rc = load(&l, 0, &e);
        CHECK(rc < 0 && strstr(e.msg, "a second end"), "rc %d: %s", rc, e.msg);
        o.end_again = -1;
        o.end_at = -1;
        write_log(&o); /* no end: ends before end_tick */
        rc = load(&l, 0, &e);
        CHECK(rc < 0 && strstr(e.msg, "an interrupted run or a truncated file"), "rc %d: %s", rc,
              e.msg);
    }
    CHECK_CASE("a state tick of 2^40 or 2^62 is refused, naming the tick and end_tick")
    {
        static const int64_t bad[] = {(int64_t)1 << 40, (int64_t)1 << 62, -5, TICKS};
        for (int i = 0; i < 4; i++) {
            struct opts o = good;
            o.state_tick_at = 7;
            o.bad_tick = bad[i];
            write_log(&o);
            int rc = load(&l, 0, &e);
            char t[32];
            snprintf(t, sizeof t, "tick %lld", (long long)bad[i]);
            CHECK(rc == -EINVAL && strstr(e.msg, t) && strstr(e.msg, "end_tick 500"),
                  "tick %lld: rc %d: %s", (long long)bad[i], rc, e.msg);
            /* --partial keeps what comes before it. */
            rc = load(&l, RUNLOG_PARTIAL, &e);
            CHECK(rc == 0 && l.n[HIL_MSG_STATE] == 7 && !l.complete && strstr(l.note, t),
                  "partial: rc %d states %zu note %s", rc, l.n[HIL_MSG_STATE], l.note);
            if (rc == 0)
                runlog_free(&l);
        }
    }
    CHECK_CASE("a bench record with frame_hz 0, -1 or 3, or plant_hz not a multiple, is "
               "refused")
    {
        static const int64_t fhz[] = {0, -1, 3, 10000}, phz[] = {80000, 80000, 80000, 75000};
        for (int i = 0; i < 4; i++) {
            struct opts o = good;
            o.frame_hz = fhz[i];
            o.plant_hz = phz[i];
            write_log(&o);
            int rc = load(&l, RUNLOG_PARTIAL, &e);
            CHECK(rc == -EINVAL && strstr(e.msg, "bench record") &&
                      strstr(e.msg, i < 3 ? "frame_hz" : "multiple"),
                  "frame_hz %lld plant_hz %lld: rc %d: %s", (long long)fhz[i],
                  (long long)phz[i], rc, e.msg);
        }
        struct opts o = good;
        o.end_tick = 0;
        write_log(&o);
        CHECK(load(&l, 0, &e) == -EINVAL && strstr(e.msg, "end_tick 0"), "end_tick 0: %s",
              e.msg);
    }
    CHECK_CASE("a log cut to half is an error saying where it ends against end_tick; "
               "--partial reads the whole events before the cut")
    {
        write_log(&good);
        size_t len;
        uint8_t *b = slurp(&len);
        int rc = runlog_parse(&l, b, len / 2, "half.lcm", 0, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "half.lcm") && strstr(e.msg, "truncated") &&
                  strstr(e.msg, "of end_tick 500"),
              "rc %d: %s", rc, e.msg);
        rc = runlog_parse(&l, b, len / 2, "half.lcm", RUNLOG_PARTIAL, &e);
        CHECK(rc == 0 && !l.complete && l.ticks > 200 && l.ticks < 300 && l.note[0],
              "partial: rc %d ticks %lld note %s", rc, (long long)l.ticks, l.note);
        if (rc == 0)
            runlog_free(&l);
        /* Cut exactly between two events: every event is whole, the data still ends early. */
        size_t cut = 0, off = 0;
        while (off + 28 <= len / 2) {
            size_t ev = 28 +
                        ((size_t)b[off + 20] << 24 | (size_t)b[off + 21] << 16 |
                         (size_t)b[off + 22] << 8 | b[off + 23]) +
                        ((size_t)b[off + 24] << 24 | (size_t)b[off + 25] << 16 |
                         (size_t)b[off + 26] << 8 | b[off + 27]);
            if (off + ev > len / 2)
                break;
            off += ev;
            cut = off;
        }
        rc = runlog_parse(&l, b, cut, "cut.lcm", 0, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "ends at tick") && strstr(e.msg, "500 ticks"),
              "cut between events: rc %d: %s", rc, e.msg);
        free(b);
    }
    CHECK_CASE("a corrupted event length, a broken sync word or event number: errors with "
               "the byte offset")
    {
        write_log(&good);
        size_t len;
        uint8_t *b = slurp(&len);
        /* the third event's data length */
        size_t third = 0;
        for (int i = 0; i < 2; i++)
            third += 28 + (b[third + 23]) + ((size_t)b[third + 26] << 8 | b[third + 27]);
        uint8_t *c = malloc(len);
        memcpy(c, b, len);
        c[third + 24] = 0x7f;
        int rc = runlog_parse(&l, c, len, "x.lcm", 0, &e);
        char at[64];
        snprintf(at, sizeof at, "byte %zu, event 2", third);
        CHECK(rc == -EINVAL && strstr(e.msg, at) && strstr(e.msg, "truncated"), "length: %s",
              e.msg);
        memcpy(c, b, len);
        c[third] ^= 0x10;
        rc = runlog_parse(&l, c, len, "x.lcm", 0, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, at) && strstr(e.msg, "sync"), "sync: %s", e.msg);
        memcpy(c, b, len);
        c[third + 11] ^= 1;
        rc = runlog_parse(&l, c, len, "x.lcm", 0, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "event number"), "event number: %s", e.msg);
        rc = runlog_parse(&l, (const uint8_t *)"not a log at all, not at all", 28, "t.lcm", 0,
                          &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "not an LCM log"), "text: %s", e.msg);
        rc = runlog_parse(&l, b, 0, "empty.lcm", RUNLOG_PARTIAL, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "empty"), "empty: %s", e.msg);
        free(c);
        free(b);
    }
    CHECK_CASE("non-finite values and unterminated strings are refused, naming the field")
    {
        struct opts o = good;
        o.state_x = NAN;
        write_log(&o);
        int rc = load(&l, 0, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "x_table_m is not finite") &&
                  strstr(e.msg, "tick 0"),
              "NaN: %s", e.msg);
        o = good;
        o.state_x = INFINITY;
        write_log(&o);
        CHECK(load(&l, 0, &e) == -EINVAL && strstr(e.msg, "not finite"), "inf: %s", e.msg);
        o = good;
        o.unterminated_text = true;
        write_log(&o);
        CHECK(load(&l, 0, &e) == -EINVAL && strstr(e.msg, "NUL-terminated"), "text: %s", e.msg);
    }
    CHECK_CASE("a state tick out of order is refused")
    {
        struct opts o = good;
        o.state_tick_at = 20;
        o.bad_tick = 3;
        write_log(&o);
        int rc = load(&l, 0, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "tick 3 after tick 19"), "rc %d: %s", rc, e.msg);
    }
    CHECK_CASE("200 random corruptions: each a clean error or a log that keeps every promise")
    {
        write_log(&good);
        size_t len;
        uint8_t *b = slurp(&len);
        uint8_t *c = malloc(len);
        uint64_t x = 88172645463325252ull;
        int errors = 0, fine = 0, broken = 0;
        for (int i = 0; i < 200; i++) {
            size_t n = corrupt(c, b, len, i, &x);
            int rc = runlog_parse(&l, c, n, "c.lcm", 0, &e);
            if (rc < 0) {
                errors++;
                if (!strstr(e.msg, "c.lcm"))
                    broken++;
                continue;
            }
            const char *why = invariants(&l);
            if (why) {
                broken++;
                CHECK(!why, "corruption %d: loaded but %s", i, why);
            } else
                fine++;
            runlog_free(&l);
        }
        CHECK(broken == 0 && errors + fine == 200, "%d errors, %d fine, %d broken", errors,
              fine, broken);
        printf("# 200 corruptions: %d clean errors, %d valid logs (bit flips inside values)\n",
               errors, fine);
        free(c);
        free(b);
    }
    unlink(path);
    return check_done();
}
