/* node/ through its own headers, against what node/topo.h, node/inst.h and node/node.h
 * promise, with this test standing in for the bench: it creates each instance with
 * inst_create, starts the clock itself and plays the daemons on either side of a ring
 * (faultd producing "drive", plantd reading it) in one process.
 * - topo: a one-axis bench is the table, with its producers and readers; a second
 *   axis adds "y.<ring>", "ev.plantd.y" and the daemon "plantd.y"; topo_ring_by_name
 *   maps every bench's names onto the table and rejects what it lacks;
 * - inst: every ring of the bench exists; a running instance is -EEXIST; inst_destroy
 *   leaves no segment of it behind;
 * - a tick published on an output is read back on the input side; lockstep, a ring
 *   that skipped the tick is -EPROTO naming it; realtime, a tick that never came is
 *   NODE_NONE (msg untouched) and then NODE_HELD with the last value;
 * - node_commit and node_restore: a re-opened node restores the state committed at
 *   tick k, resumes at k + 1, reads its input from its committed cursor, skips what it
 *   had published after the commit and says it resumed;
 * - node_event reaches ev.<name> with its tick, code, value, source and text; in a
 *   batch, events wait for the commit and go out in tick order;
 * - bad input: a ring the topology lacks, a ring this bench lacks, an instance that
 *   does not exist and a name already held are refused with a message naming them. */
#include <dirent.h>
#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "msg/msg.h"
#include "node/inst.h"
#include "node/node.h"
#include "node/topo.h"
#include "tests/check.h"

static char instance[64];

static void notice(void *arg, const char *msg)
{
    (void)arg;
    fprintf(stderr, "notice: %s\n", msg);
}

/* The instance, with faultd and plantd (or plantd.y) as its clock's participants. */
static int mk(enum shm_clock_mode mode, uint32_t frame_hz, uint32_t horizon,
              const struct topo *t, struct inst *in)
{
    struct hb_err e = {0};
    inst_destroy(instance);
    struct inst_spec sp = {.instance = instance,
                           .mode = mode,
                           .frame_hz = frame_hz,
                           .plant_hz = 8 * frame_hz,
                           .end_tick = 1000,
                           .horizon = horizon,
                           .participants = (const char *[]){"faultd", "plantd", NULL},
                           .with_logd = true,
                           .topo = t,
                           .notice = notice};
    int rc = inst_create(&sp, in, &e);
    if (rc < 0)
        CHECK_FAIL("inst_create: %s", e.msg);
    return rc;
}

static void done(struct inst *in)
{
    inst_close(in);
    inst_destroy(instance);
}

/* The bench's ring of that name, or NULL. */
static const struct topo_perf_ring *ring_of(const struct topo *t, const char *name)
{
    for (int i = 0; i < t->nr; i++)
        if (!strcmp(t->r[i].name, name))
            return &t->r[i];
    return NULL;
}

/* The events on ring name, read as logd reads them (its reserved reader record). */
static int events(struct inst *in, const char *name, hil_event_t *ev, int max)
{
    struct shm_ring_consumer c;
    struct hb_err e = {0};
    if (shm_ring_consumer_open(&c, inst_ring(in, name), "logd", SHM_RING_READER, &e) < 0) {
        CHECK_FAIL("%s: %s", name, e.msg);
        return -1;
    }
    int n = 0;
    int64_t t;
    while (n < max && shm_ring_read(&c, &t, &ev[n], NULL) == 0)
        n++;
    shm_ring_consumer_release(&c);
    return n;
}

/* How many /dev/shm/hil.<instance>.* segments there are. */
static int segments(void)
{
    char prefix[96];
    snprintf(prefix, sizeof prefix, "hil.%s.", instance);
    DIR *d = opendir("/dev/shm");
    if (!d)
        return -1;
    int n = 0;
    struct dirent *de;
    while ((de = readdir(d)))
        n += !strncmp(de->d_name, prefix, strlen(prefix));
    closedir(d);
    return n;
}

/* What plantd keeps between ticks in the restart case. */
struct pstate {
    double sum;
    int64_t last;
};

int main(void)
{
    snprintf(instance, sizeof instance, "tnode%d", (int)getpid());
    struct hb_err e = {0};
    struct inst in;
    hil_event_t ev[64];

    CHECK_CASE("topo: a one-axis bench is the table's rings, with their producers and "
               "readers, and the daemons in start order") {
        struct topo t;
        topo_init(&t, 1, NULL);
        CHECK(t.naxes == 1 && !strcmp(t.axis[0], "x"), "%d axes, the first '%s'", t.naxes,
              t.axis[0]);
        CHECK(t.nr == topo_nrings, "%d rings, the table has %d", t.nr, topo_nrings);
        for (int i = 0; i < t.nr && i < topo_nrings; i++)
            CHECK(!strcmp(t.r[i].name, topo_rings[i].name) && t.r[i].t == &topo_rings[i],
                  "ring %d is '%s', the table's '%s'", i, t.r[i].name, topo_rings[i].name);
        const struct topo_perf_ring *d = ring_of(&t, "drive");
        CHECK(d && !strcmp(d->producer, "faultd") && d->nreaders == 1 &&
                  !strcmp(d->readers[0], "plantd") && d->t->kind == HIL_MSG_DRIVE,
              "drive: producer %s, %d readers", d ? d->producer : "-", d ? d->nreaders : -1);
        const struct topo_perf_ring *w = ring_of(&t, "wire.enc");
        CHECK(w && !strcmp(w->producer, "iod") && w->nreaders == 2 &&
                  !strcmp(w->readers[0], "ctrld") && !strcmp(w->readers[1], "linuxcnc") &&
                  !w->t->logged,
              "wire.enc: both controllers read it and logd does not");
        const struct topo_perf_ring *h = ring_of(&t, "ev.hil");
        CHECK(h && !strcmp(h->producer, "hil") && h->nreaders == 0 && h->t->logged &&
                  h->t->capacity == TOPO_EVENT_CAPACITY,
              "the supervisor's event ring ev.hil");
        const char *order[] = {"logd", "plantd", "faultd", "iod", "ctrld"};
        CHECK(t.ndaemons == 5, "%d daemons", t.ndaemons);
        for (int i = 0; i < 5 && i < t.ndaemons; i++)
            CHECK(!strcmp(t.daemons[i], order[i]), "daemon %d is %s, not %s", i, t.daemons[i],
                  order[i]);
        CHECK(topo_is_controller("ctrld") && topo_is_controller("linuxcnc") &&
                  !topo_is_controller("iod"),
              "the controllers are ctrld and linuxcnc");
    }

    CHECK_CASE("topo: a second axis adds 'y.<ring>', 'ev.plantd.y' and the daemon "
               "'plantd.y'; topo_ring_by_name finds every bench's names and rejects others") {
        struct topo t;
        const char names[2][8] = {"x", "y"};
        topo_init(&t, 2, names);
        int per_axis = 0;
        for (int i = 0; i < topo_nrings; i++)
            per_axis += topo_rings[i].per_axis;
        CHECK(per_axis > 0 && t.nr == topo_nrings + per_axis, "%d rings, %d per axis", t.nr,
              per_axis);
        const struct topo_perf_ring *yd = ring_of(&t, "y.drive"), *xd = ring_of(&t, "drive");
        CHECK(yd && yd->axis == 1 && !strcmp(yd->producer, "faultd") && yd->nreaders == 1 &&
                  !strcmp(yd->readers[0], "plantd.y"),
              "y.drive: producer %s, reader %s", yd ? yd->producer : "-",
              yd ? yd->readers[0] : "-");
        CHECK(xd && xd->axis == 0 && !strcmp(xd->readers[0], "plantd"),
              "the first axis keeps the one-axis names");
        const struct topo_perf_ring *ys = ring_of(&t, "y.state"),
                                    *ye = ring_of(&t, "ev.plantd.y");
        CHECK(ys && !strcmp(ys->producer, "plantd.y") && !strcmp(ys->readers[0], "faultd"),
              "y.state is plantd.y's, read by faultd");
        CHECK(ye && !strcmp(ye->producer, "plantd.y"), "plantd.y's event ring ev.plantd.y");
        CHECK(!ring_of(&t, "y.ev.hil") && !ring_of(&t, "ev.faultd.y"),
              "rings that are not per axis are there once");
        CHECK(t.ndaemons == 6 && !strcmp(t.daemons[1], "plantd") &&
                  !strcmp(t.daemons[2], "plantd.y"),
              "%d daemons, plantd.y after plantd", t.ndaemons);
        CHECK(topo_ring_by_name("y.drive") == topo_ring_by_name("drive") &&
                  topo_ring_by_name("drive") != NULL,
              "y.drive is the table's drive");
        const struct topo_ring *ep = topo_ring_by_name("ev.plantd.y");
        CHECK(ep && !strcmp(ep->name, "ev.plantd"), "ev.plantd.y is the table's ev.plantd");
        const char *bad[] = {"nonesuch",    "q.drive",  "y.nonesuch", "ev.faultd.y",
                             "y.ev.plantd", "y.ev.hil", "drive.y",    ""};
        for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++)
            CHECK(topo_ring_by_name(bad[i]) == NULL, "'%s' was found", bad[i]);
        char nm[TOPO_NAME_MAX];
        topo_ring_name(1, "y", "ev.plantd", nm, sizeof nm);
        CHECK(!strcmp(nm, "ev.plantd.y"), "topo_ring_name: %s", nm);
        topo_ring_name(2, "z", "cmd", nm, sizeof nm);
        CHECK(!strcmp(nm, "z.cmd"), "topo_ring_name: %s", nm);
        topo_daemon_name(0, "x", "plantd", nm, sizeof nm);
        CHECK(!strcmp(nm, "plantd"), "topo_daemon_name of axis 0: %s", nm);
    }

    CHECK_CASE("inst: every ring of the bench exists; a running instance is -EEXIST; "
               "inst_destroy removes every segment") {
        if (mk(SHM_CLOCK_LOCKSTEP, 1000, 1, NULL, &in) == 0) {
            struct topo t;
            topo_init(&t, 1, NULL);
            CHECK(in.nrings == t.nr, "%d rings of %d", in.nrings, t.nr);
            CHECK(inst_ring(&in, "drive") && inst_ring(&in, "ev.plantd") &&
                      !inst_ring(&in, "y.drive"),
                  "a one-axis instance has drive and ev.plantd and no y.drive");
            int before = segments();
            CHECK(before == t.nr + 1, "%d segments, %d rings and the clock", before, t.nr);
            struct inst again;
            struct inst_spec sp = {.instance = instance,
                                   .mode = SHM_CLOCK_LOCKSTEP,
                                   .frame_hz = 1000,
                                   .plant_hz = 8000,
                                   .end_tick = 10};
            int rc = inst_create(&sp, &again, &e);
            CHECK(rc == -EEXIST && strstr(e.msg, instance) && strstr(e.msg, "running"),
                  "a second inst_create: %d (%s)", rc, e.msg);
            CHECK(segments() == before, "the refused inst_create touched the segments");
            inst_close(&in);
            int n = inst_destroy(instance);
            CHECK(n == before && segments() == 0, "inst_destroy removed %d, %d left", n,
                  segments());
        }
    }

    CHECK_CASE("a tick published on an output is read back on the input side; lockstep, a "
               "ring that skipped a tick is -EPROTO naming it") {
        if (mk(SHM_CLOCK_LOCKSTEP, 1000, 1, NULL, &in) == 0) {
            struct node f, p;
            struct node_out out;
            struct node_in inp;
            int rf = node_open(&f, "faultd", instance, NULL, &e);
            CHECK(rf == 0, "node_open faultd: %s", e.msg);
            int rp = node_open(&p, "plantd", instance, NULL, &e);
            CHECK(rp == 0, "node_open plantd: %s", e.msg);
            if (rf == 0 && rp == 0) {
                CHECK(p.lockstep && p.frame_hz == 1000 && p.plant_hz == 8000 &&
                          p.end_tick == 1000 && p.horizon == 1,
                      "the node took the clock's settings");
                CHECK(node_output(&f, &out, "drive", &e) == 0, "node_output: %s", e.msg);
                CHECK(node_input(&p, &inp, "drive", &e) == 0, "node_input: %s", e.msg);
                shm_clock_start(&in.clock, hb_now_ns());
                for (int64_t k = 0; k < 2; k++) {
                    hil_drive_t d = {
                        .tick = k, .u_v = 1.25 + (double)k, .enable = true, .faults = 3};
                    CHECK(node_publish(&f, &out, k, &d) == 0, "publish %lld", (long long)k);
                }
                CHECK(shm_ring_head(inst_ring(&in, "drive")) == 2, "the ring's head is %llu",
                      (unsigned long long)shm_ring_head(inst_ring(&in, "drive")));
                for (int64_t k = 0; k < 2; k++) {
                    hil_drive_t got = {0};
                    int rc = node_read(&p, &inp, k, &got);
                    CHECK(rc == NODE_FRESH && got.tick == k && got.u_v == 1.25 + (double)k &&
                              got.enable && got.faults == 3,
                          "tick %lld: rc %d, tick %lld, u %g", (long long)k, rc,
                          (long long)got.tick, got.u_v);
                }
                /* Tick 2 never comes: the producer jumps to 3. */
                hil_drive_t d3 = {.tick = 3, .u_v = 9};
                CHECK(node_publish(&f, &out, 3, &d3) == 0, "publish 3");
                hil_drive_t got = {.u_v = -7};
                int rc = node_read(&p, &inp, 2, &got);
                CHECK(rc == -EPROTO && strstr(p.err, "drive") && strstr(p.err, "skipped") &&
                          got.u_v == -7,
                      "reading the skipped tick: %d (%s)", rc, p.err);
                node_close(&p);
                node_close(&f);
            }
            done(&in);
        }
    }

    CHECK_CASE("realtime: a tick that never came is NODE_NONE with msg untouched, then "
               "NODE_HELD with the last value; node_read_latest is -EAGAIN until a sample") {
        /* 100 Hz: each read of a missing tick waits for the end of its 10 ms period. */
        if (mk(SHM_CLOCK_REALTIME, 100, 1, NULL, &in) == 0) {
            struct node f, p;
            struct node_out out;
            struct node_in inp;
            int rf = node_open(&f, "faultd", instance, NULL, &e);
            CHECK(rf == 0, "node_open faultd: %s", e.msg);
            int rp = node_open(&p, "plantd", instance, NULL, &e);
            CHECK(rp == 0, "node_open plantd: %s", e.msg);
            if (rf == 0 && rp == 0) {
                CHECK(!p.lockstep, "the node took the realtime mode");
                CHECK(node_output(&f, &out, "drive", &e) == 0, "node_output: %s", e.msg);
                CHECK(node_input(&p, &inp, "drive", &e) == 0, "node_input: %s", e.msg);
                struct pstate st = {0};
                shm_clock_start(&in.clock, hb_now_ns());
                int64_t first = node_restore(&p, &st, sizeof st, &e);
                CHECK(first == 0 && !p.restarted, "a fresh start at %lld", (long long)first);
                hil_drive_t got = {.tick = -5, .u_v = -7};
                int64_t lt = -9;
                CHECK(node_read_latest(&p, &inp, &got, &lt) == -EAGAIN && lt == -9,
                      "node_read_latest of an empty ring");
                int rc = node_read(&p, &inp, 0, &got);
                CHECK(rc == NODE_NONE && got.tick == -5 && got.u_v == -7 && p.late_inputs == 1,
                      "tick 0 never came: rc %d, msg tick %lld, %llu late", rc,
                      (long long)got.tick, (unsigned long long)p.late_inputs);
                hil_drive_t d1 = {.tick = 1, .u_v = 2.5, .enable = true};
                CHECK(node_publish(&f, &out, 1, &d1) == 0, "publish 1");
                rc = node_read(&p, &inp, 1, &got);
                CHECK(rc == NODE_FRESH && got.tick == 1 && got.u_v == 2.5, "tick 1: rc %d", rc);
                got = (hil_drive_t){.tick = -5};
                rc = node_read(&p, &inp, 2, &got);
                CHECK(rc == NODE_HELD && got.tick == 1 && got.u_v == 2.5 && got.enable &&
                          p.late_inputs == 2,
                      "tick 2 never came: rc %d, held tick %lld, %llu late", rc,
                      (long long)got.tick, (unsigned long long)p.late_inputs);
                hil_drive_t d3 = {.tick = 3, .u_v = 4.5};
                CHECK(node_publish(&f, &out, 3, &d3) == 0, "publish 3");
                rc = node_read_latest(&p, &inp, &got, &lt);
                CHECK(rc == 0 && lt == 3 && got.u_v == 4.5, "node_read_latest: %d, tick %lld",
                      rc, (long long)lt);
                node_close(&p);
                node_close(&f);
            }
            done(&in);
        }
    }

    CHECK_CASE("node_commit then node_restore: the state committed at tick k comes back, "
               "the node resumes at k + 1 from its committed input cursor, skips what it "
               "had published since and raises HIL_EV_RESUMED") {
        if (mk(SHM_CLOCK_LOCKSTEP, 1000, 1, NULL, &in) == 0) {
            struct node f, p;
            struct node_out fout, sout;
            struct node_in inp;
            struct pstate fst = {0}, st = {0};
            int rf = node_open(&f, "faultd", instance, NULL, &e);
            if (rf == 0 && (rf = node_output(&f, &fout, "drive", &e)) == 0)
                rf = (int)node_restore(&f, &fst, sizeof fst, &e);
            CHECK(rf == 0, "faultd: %s", e.msg);
            int rp = node_open(&p, "plantd", instance, NULL, &e);
            if (rp == 0 && (rp = node_input(&p, &inp, "drive", &e)) == 0)
                rp = node_output(&p, &sout, "state", &e);
            CHECK(rp == 0, "plantd: %s", e.msg);
            if (rf == 0 && rp == 0) {
                CHECK(node_peek_state(instance, "plantd", &st, sizeof st, &e) == 0,
                      "a state before any commit: %s", e.msg);
                int64_t first = node_restore(&p, &st, sizeof st, &e);
                CHECK(first == 0 && !p.restarted && p.done == -1, "a fresh start at %lld",
                      (long long)first);
                shm_clock_start(&in.clock, hb_now_ns());
                /* Ticks 0..2 committed; tick 3 read and published, then "killed". */
                for (int64_t k = 0; k <= 3; k++) {
                    hil_drive_t d = {.tick = k, .u_v = 0.5 + (double)k};
                    node_publish(&f, &fout, k, &d);
                    node_commit(&f, &fst, k);
                    CHECK(node_next(&p, k) == k, "node_next(%lld)", (long long)k);
                    hil_drive_t got;
                    CHECK(node_read(&p, &inp, k, &got) == NODE_FRESH && got.tick == k,
                          "read %lld", (long long)k);
                    st.sum += got.u_v;
                    st.last = k;
                    hil_state_t s = {.tick = k, .x_table_m = st.sum};
                    node_publish(&p, &sout, k, &s);
                    if (k < 3)
                        node_commit(&p, &st, k);
                }
                CHECK(p.done == 2 && shm_clock_part_done(&in.clock, p.part) == 2,
                      "plantd done %lld", (long long)p.done);
                node_close(&p);
                struct shm_ring *sr = inst_ring(&in, "state");
                CHECK(shm_ring_head(sr) == 4, "state's head %llu",
                      (unsigned long long)shm_ring_head(sr));
                struct pstate peek = {0};
                int pk = node_peek_state(instance, "plantd", &peek, sizeof peek, &e);
                CHECK(pk == 1 && peek.sum == 0.5 + 1.5 + 2.5 && peek.last == 2,
                      "node_peek_state: %d, sum %g, last %lld", pk, peek.sum,
                      (long long)peek.last);

                /* The process that follows. */
                struct pstate back = {.sum = -1, .last = -1};
                rp = node_open(&p, "plantd", instance, NULL, &e);
                if (rp == 0 && (rp = node_input(&p, &inp, "drive", &e)) == 0)
                    rp = node_output(&p, &sout, "state", &e);
                CHECK(rp == 0, "plantd again: %s", e.msg);
                if (rp == 0) {
                    first = node_restore(&p, &back, sizeof back, &e);
                    CHECK(first == 3 && p.restarted && p.done == 2,
                          "resumed at %lld (restarted %d): %s", (long long)first, p.restarted,
                          first < 0 ? e.msg : "");
                    CHECK(back.sum == 0.5 + 1.5 + 2.5 && back.last == 2,
                          "restored sum %g, last %lld", back.sum, (long long)back.last);
                    CHECK(sout.skip == 1, "%llu publications to skip",
                          (unsigned long long)sout.skip);
                    hil_drive_t got = {0};
                    int rc = node_read(&p, &inp, 3, &got);
                    CHECK(rc == NODE_FRESH && got.tick == 3 && got.u_v == 3.5,
                          "tick 3 again: rc %d, tick %lld", rc, (long long)got.tick);
                    hil_state_t s = {.tick = 3, .x_table_m = back.sum + got.u_v};
                    node_publish(&p, &sout, 3, &s);
                    CHECK(shm_ring_head(sr) == 4, "tick 3 was published twice");
                    node_commit(&p, &back, 3);
                    hil_drive_t d4 = {.tick = 4, .u_v = 4.5};
                    node_publish(&f, &fout, 4, &d4);
                    CHECK(node_read(&p, &inp, 4, &got) == NODE_FRESH && got.tick == 4,
                          "tick 4 after the restart");
                    s.tick = 4;
                    node_publish(&p, &sout, 4, &s);
                    CHECK(shm_ring_head(sr) == 5, "tick 4 was not published");
                    int n = events(&in, "ev.plantd", ev, 64);
                    CHECK(n == 1 && ev[0].code == HIL_EV_RESUMED && ev[0].tick == 3 &&
                              !strcmp((const char *)ev[0].source, "plantd") &&
                              strstr((const char *)ev[0].text, "after tick 2"),
                          "%d events, the first code %d tick %lld: %s", n,
                          n > 0 ? ev[0].code : -1, n > 0 ? (long long)ev[0].tick : -1LL,
                          n > 0 ? (const char *)ev[0].text : "");
                    node_close(&p);
                }
                node_close(&f);
            }
            done(&in);
        }
    }

    CHECK_CASE("node_event reaches ev.<name> at once with its tick, code, value, source and "
               "text") {
        if (mk(SHM_CLOCK_LOCKSTEP, 1000, 1, NULL, &in) == 0) {
            struct node p;
            int rp = node_open(&p, "plantd", instance, NULL, &e);
            CHECK(rp == 0, "node_open: %s", e.msg);
            if (rp == 0) {
                node_event(&p, 7, HIL_EV_END_STOP, true, 0.125, "table at the %s end", "upper");
                node_event(&p, 9, HIL_EV_END_STOP, false, 0.0, "off the end stop");
                int n = events(&in, "ev.plantd", ev, 64);
                CHECK(n == 2, "%d events", n);
                CHECK(
                    n >= 1 && ev[0].tick == 7 && ev[0].code == HIL_EV_END_STOP && ev[0].on &&
                        ev[0].value == 0.125 && !strcmp((const char *)ev[0].source, "plantd") &&
                        !strcmp((const char *)ev[0].text, "table at the upper end"),
                    "the first: tick %lld code %d '%s'", n >= 1 ? (long long)ev[0].tick : -1LL,
                    n >= 1 ? ev[0].code : -1, n >= 1 ? (const char *)ev[0].text : "");
                CHECK(n >= 2 && ev[1].tick == 9 && !ev[1].on, "the second");
                hil_event_t none[4];
                CHECK(events(&in, "ev.faultd", none, 4) == 0, "another node's ring has events");
                node_close(&p);
            }
            done(&in);
        }
    }

    CHECK_CASE("in a batch (horizon 4: 0, 1 .. 3, 4 .. 7), events wait for node_commit and "
               "go out in tick order") {
        if (mk(SHM_CLOCK_LOCKSTEP, 1000, 4, NULL, &in) == 0) {
            struct node p;
            struct pstate st = {0};
            int rp = node_open(&p, "plantd", instance, NULL, &e);
            CHECK(rp == 0, "node_open: %s", e.msg);
            if (rp == 0) {
                CHECK(node_restore(&p, &st, sizeof st, &e) == 0, "node_restore: %s", e.msg);
                shm_clock_start(&in.clock, hb_now_ns());
                int64_t k = node_next(&p, 0);
                CHECK(k == 0 && p.batch_first == 0, "the first batch at %lld", (long long)k);
                node_commit(&p, &st, p.batch_last);
                /* shm/clock.h "Batches": tick 0 alone, then 1 .. H-1, then aligned H. */
                k = node_next(&p, p.batch_last + 1);
                CHECK(k == 1 && p.batch_first == 1 && p.batch_last == 3,
                      "the batch %lld .. %lld", (long long)p.batch_first,
                      (long long)p.batch_last);
                struct shm_ring *er = inst_ring(&in, "ev.plantd");
                node_event(&p, 3, HIL_EV_INFO, true, 3, "of tick 3");
                node_event(&p, 1, HIL_EV_INFO, true, 1, "of tick 1");
                CHECK(shm_ring_head(er) == 0, "%llu events out before the commit",
                      (unsigned long long)shm_ring_head(er));
                node_commit(&p, &st, p.batch_last);
                int n = events(&in, "ev.plantd", ev, 64);
                CHECK(n == 2 && ev[0].tick == 1 && ev[1].tick == 3 &&
                          !strcmp((const char *)ev[0].text, "of tick 1"),
                      "%d events, ticks %lld, %lld", n, n > 0 ? (long long)ev[0].tick : -1LL,
                      n > 1 ? (long long)ev[1].tick : -1LL);
                CHECK(p.done == 3, "done %lld", (long long)p.done);
                k = node_next(&p, p.batch_last + 1);
                CHECK(k == 4 && p.batch_last == 7, "the next batch %lld .. %lld", (long long)k,
                      (long long)p.batch_last);
                node_close(&p);
            }
            done(&in);
        }
    }

    CHECK_CASE("two axes: plantd.y reads y.drive, apart from the first axis's drive") {
        struct topo t;
        const char names[2][8] = {"x", "y"};
        topo_init(&t, 2, names);
        if (mk(SHM_CLOCK_LOCKSTEP, 1000, 1, &t, &in) == 0) {
            CHECK(inst_ring(&in, "y.drive") && inst_ring(&in, "ev.plantd.y") &&
                      !inst_ring(&in, "z.drive"),
                  "the instance's rings are the two-axis bench's");
            struct node f, py;
            struct node_out ox, oy;
            struct node_in iy;
            int rf = node_open(&f, "faultd", instance, NULL, &e);
            if (rf == 0 && (rf = node_output(&f, &ox, "drive", &e)) == 0)
                rf = node_output(&f, &oy, "y.drive", &e);
            CHECK(rf == 0, "faultd: %s", e.msg);
            int rp = node_open(&py, "plantd.y", instance, NULL, &e);
            if (rp == 0)
                rp = node_input(&py, &iy, "y.drive", &e);
            CHECK(rp == 0, "plantd.y: %s", e.msg);
            if (rf == 0 && rp == 0) {
                hil_drive_t dx = {.tick = 0, .u_v = 1}, dy = {.tick = 0, .u_v = -1};
                node_publish(&f, &ox, 0, &dx);
                node_publish(&f, &oy, 0, &dy);
                hil_drive_t got = {0};
                int rc = node_read(&py, &iy, 0, &got);
                CHECK(rc == NODE_FRESH && got.u_v == -1, "plantd.y read %g (rc %d)", got.u_v,
                      rc);
                node_event(&py, 0, HIL_EV_INFO, true, 0, "axis y");
                int n = events(&in, "ev.plantd.y", ev, 64);
                CHECK(n == 1 && !strcmp((const char *)ev[0].source, "plantd.y"),
                      "%d events on ev.plantd.y", n);
                CHECK(events(&in, "ev.plantd", ev, 64) == 0, "plantd.y's event on ev.plantd");
                node_close(&py);
                node_close(&f);
            }
            done(&in);
        }
    }

    CHECK_CASE("bad input: a ring the topology lacks, a ring this bench lacks, an instance "
               "that does not exist and a name already held are refused, naming them") {
        if (mk(SHM_CLOCK_LOCKSTEP, 1000, 1, NULL, &in) == 0) {
            struct node p, p2;
            struct node_in inp;
            struct node_out out;
            int rp = node_open(&p, "plantd", instance, NULL, &e);
            CHECK(rp == 0, "node_open: %s", e.msg);
            if (rp == 0) {
                e.msg[0] = 0;
                int rc = node_input(&p, &inp, "nonesuch", &e);
                CHECK(rc == -EINVAL && strstr(e.msg, "nonesuch") && strstr(e.msg, "plantd"),
                      "an unknown ring: %d (%s)", rc, e.msg);
                e.msg[0] = 0;
                rc = node_output(&p, &out, "y.drive", &e);
                CHECK(rc < 0 && strstr(e.msg, "y.drive"), "y.drive on one axis: %d (%s)", rc,
                      e.msg);
                CHECK(p.nin == 0 && p.nout == 0, "a refused port was kept: %d in, %d out",
                      p.nin, p.nout);
                e.msg[0] = 0;
                rc = node_open(&p2, "plantd", instance, NULL, &e);
                CHECK(rc == -EBUSY && strstr(e.msg, "plantd"), "plantd twice: %d (%s)", rc,
                      e.msg);
                if (rc == 0)
                    node_close(&p2);
                node_close(&p);
            }
            char other[80];
            snprintf(other, sizeof other, "%snone", instance);
            e.msg[0] = 0;
            int rc = node_open(&p2, "plantd", other, NULL, &e);
            CHECK(rc < 0 && strstr(e.msg, other), "no such instance: %d (%s)", rc, e.msg);
            done(&in);
        }
    }

    return check_done();
}
