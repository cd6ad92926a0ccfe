/* ctlport (ctlport/ctlport.h) driven as LinuxCNC's servo thread drives it, against a
 * bench this test stands in for: it creates the instance, releases the clock and
 * publishes the encoder lines itself, and reads what the controller wrote.
 * - lockstep: a period that is not the bench's servo cycle is refused; each period is
 *   one batch, with the feedback of the frame before it; the controller's end lands at
 *   the end of the cycle its tail reaches, with HIL_EV_END at that tick;
 * - realtime: the clock applies an end asked for in the middle of a batch at the end
 *   of that batch (shm/clock.c), frames after the tick asked for; the controller
 *   must still see the run over and finish its last tick, not wait for a frame after
 *   the asked tick that never comes (the run would hang at its end).
 * - two axes: each axis's encoder line reaches the controller apart, and each axis's
 *   command and view go out on that axis's rings ("y.wire.dac", "y.ctrl"), read back
 *   as iod and logd read them. */
#include <errno.h>
#include <stdio.h>
#include <string.h>

#include "common/timeutil.h"
#include "ctlport/ctlport.h"
#include "msg/msg.h"
#include "node/inst.h"
#include "tests/check.h"

static char instance[64];

static int mk_topo(enum shm_clock_mode mode, uint32_t frame_hz, uint32_t horizon, int64_t end,
                   const struct topo *t, struct inst *in)
{
    struct hb_err e = {0};
    inst_destroy(instance);
    struct inst_spec sp = {.instance = instance,
                           .mode = mode,
                           .frame_hz = frame_hz,
                           .plant_hz = 8 * frame_hz,
                           .end_tick = end,
                           .horizon = horizon,
                           .participants = (const char *[]){"linuxcnc", NULL},
                           .controller = "linuxcnc",
                           .with_logd = true,
                           .topo = t};
    int rc = inst_create(&sp, in, &e);
    if (rc < 0)
        fprintf(stderr, "inst_create: %s\n", e.msg);
    return rc;
}

static int mk(enum shm_clock_mode mode, uint32_t frame_hz, uint32_t horizon, int64_t end,
              struct inst *in)
{
    return mk_topo(mode, frame_hz, horizon, end, NULL, in);
}

/* The events the controller raised, read as logd reads them. */
static int events(struct inst *in, enum shm_ring_role role, hil_event_t *ev, int max)
{
    struct shm_ring_consumer c;
    struct hb_err e = {0};
    if (shm_ring_consumer_open(&c, inst_ring(in, "ev.linuxcnc"), "logd", role, &e) < 0)
        return -1;
    int n = 0;
    int64_t t;
    while (n < max && shm_ring_read(&c, &t, &ev[n], NULL) == 0)
        n++;
    shm_ring_consumer_release(&c);
    return n;
}

static int64_t end_event_tick(const hil_event_t *ev, int n)
{
    for (int i = 0; i < n; i++)
        if (ev[i].code == HIL_EV_END)
            return ev[i].tick;
    return -1;
}

int main(void)
{
    snprintf(instance, sizeof instance, "tctl%d", (int)getpid());
    struct hb_err e = {0};
    struct inst in;
    hil_event_t ev[64];

    CHECK_CASE("lockstep: one period is one servo cycle with the frame before it as "
               "feedback; the controller's end lands at the end of a cycle") {
        /* 1 kHz frames, 5 per cycle: a 5 ms servo period. */
        CHECK(mk(SHM_CLOCK_LOCKSTEP, 1000, 5, 1000, &in) == 0, "no instance");
        struct shm_ring *enc = inst_ring(&in, "wire.enc");
        CHECK(shm_ring_producer_claim(enc, &e) == 0, "%s", e.msg);
        struct ctlport p;
        int rc = ctlport_open(&p, &(struct ctlport_cfg){.instance = instance, .name = "linuxcnc"}, &e);
        CHECK(rc == 0, "ctlport_open: %s", e.msg);
        shm_clock_start(&in.clock, hb_now_ns());
        struct ctlport_in ci;
        struct ctlport_out co = {.enable = true, .ax[0].u_v = 1.5};
        CHECK(ctlport_begin(&p, 1000000, SHM_DEADLINE_NONE, &ci) == -ERANGE,
              "a 1 ms period against a 5 ms servo cycle was not refused");
        int64_t ticks[5] = {-1, -1, -1, -1, -1}, fbt[5] = {-1, -1, -1, -1, -1}, counts[5] = {0};
        int i = 0, r = 0;
        for (; i < 8; i++) {
            r = ctlport_begin(&p, 5000000, hb_now_ns() + 2000000000LL, &ci);
            if (r != CTLPORT_RUN)
                break;
            if (i < 5) {
                ticks[i] = ci.tick;
                fbt[i] = ci.have_fb ? ci.fb_tick : -1;
                counts[i] = ci.ax[0].motor_counts;
            }
            if (i == 2) /* 6 frames after the last tick published, 4 */
                ctlport_request_end(&p, 0.006, "the program ended");
            ctlport_end(&p, &co);
            /* The bench's encoder lines for the cycle just commanded. */
            for (int64_t k = p.first; k <= p.last; k++) {
                hil_fb_t fb = {.tick = k, .motor_counts = 100 * k};
                shm_ring_publish(enc, k, &fb, &(struct shm_wait)SHM_WAIT_DEFAULT, 0);
            }
        }
        /* Tick 0 is a batch of its own (shm/clock.h "Batches"), then 1..4, 5..9, ... */
        CHECK(ticks[0] == 0 && ticks[1] == 1 && ticks[2] == 5 && ticks[3] == 10,
              "periods at ticks %lld %lld %lld %lld", (long long)ticks[0], (long long)ticks[1],
              (long long)ticks[2], (long long)ticks[3]);
        CHECK(fbt[0] == -1 && fbt[1] == 0 && fbt[2] == 4 && counts[2] == 400 && fbt[3] == 9 &&
                  counts[3] == 900,
              "feedback of ticks %lld, %lld (%lld counts), %lld (%lld counts)", (long long)fbt[1],
              (long long)fbt[2], (long long)counts[2], (long long)fbt[3], (long long)counts[3]);
        /* Asked after tick 4 with 6 frames of tail: tick 10 falls in the cycle 10..14. */
        CHECK(i == 4 && r == CTLPORT_OVER, "%d periods, then %d", i, r);
        CHECK(shm_clock_end_tick(&in.clock) == 15, "the clock ends at %lld",
              (long long)shm_clock_end_tick(&in.clock));
        CHECK(ctlport_ended(&p) == CTLPORT_END_CONTROLLER, "ended by %d", ctlport_ended(&p));
        int n = events(&in, SHM_RING_READER, ev, 64);
        CHECK(end_event_tick(ev, n) == 14, "HIL_EV_END at %lld (of %d events)",
              (long long)end_event_tick(ev, n), n);
        CHECK(ctlport_begin(&p, 5000000, SHM_DEADLINE_NONE, &ci) == CTLPORT_OVER, "over is for good");
        ctlport_close(&p);
        inst_close(&in);
        inst_destroy(instance);
    }

    CHECK_CASE("realtime: an end asked for in the middle of a batch ends the run at the "
               "batch's end, and the controller finishes that tick") {
        /* 20 Hz frames, 4 per cycle: wide enough that a late wake-up of this test does
         * not move which frame is due. */
        CHECK(mk(SHM_CLOCK_REALTIME, 20, 4, 1000, &in) == 0, "no instance");
        struct ctlport p;
        int rc = ctlport_open(&p, &(struct ctlport_cfg){.instance = instance, .name = "linuxcnc"}, &e);
        CHECK(rc == 0, "ctlport_open: %s", e.msg);
        int me = shm_clock_part_index(&in.clock, "linuxcnc");
        int64_t epoch = hb_now_ns();
        shm_clock_start(&in.clock, epoch);
        shm_clock_release(&in.clock, 3); /* the batch 0..3, as the clock's thread does */
        hb_wait_until_ns(epoch + 75000000, 30000); /* in frame 1 */
        struct ctlport_in ci;
        struct ctlport_out co = {.enable = true};
        int r = ctlport_begin(&p, 50000000 * 4, 0, &ci);
        CHECK(r == CTLPORT_RUN && ci.tick >= 1 && ci.tick < 3, "begin %d at tick %lld: not in the "
              "middle of the batch 0..3", r, (long long)ci.tick);
        ctlport_request_end(&p, 0, "the program ended");
        ctlport_end(&p, &co);
        /* Not applied yet: the controller holds its command and commits nothing. */
        CHECK(ctlport_begin(&p, 200000000, 0, &ci) == CTLPORT_WAIT, "before the end applies");
        CHECK(atomic_load(&in.clock.h->parts[me].done) < 0, "committed tick %lld before the end",
              (long long)atomic_load(&in.clock.h->parts[me].done));
        shm_clock_release(&in.clock, 7); /* the clock's next release applies the end */
        CHECK(shm_clock_end_tick(&in.clock) == 4 && shm_clock_released(&in.clock) == 3,
              "end %lld, released %lld", (long long)shm_clock_end_tick(&in.clock),
              (long long)shm_clock_released(&in.clock));
        r = ctlport_begin(&p, 200000000, 0, &ci);
        CHECK(r == CTLPORT_OVER, "after the end applied: %d (CTLPORT_OVER is %d)", r, CTLPORT_OVER);
        CHECK(ctlport_ended(&p) == CTLPORT_END_CONTROLLER, "ended by %d", ctlport_ended(&p));
        CHECK(atomic_load(&in.clock.h->parts[me].done) == 3, "the controller finished tick %lld, "
              "not the run's last (3)", (long long)atomic_load(&in.clock.h->parts[me].done));
        int n = events(&in, SHM_RING_TAP, ev, 64);
        CHECK(end_event_tick(ev, n) == 3, "HIL_EV_END at %lld (of %d events)",
              (long long)end_event_tick(ev, n), n);
        ctlport_close(&p);
        inst_close(&in);
        inst_destroy(instance);
    }

    CHECK_CASE("lockstep, two axes: each axis's feedback comes from its own encoder ring and "
               "each axis's command goes out on its own rings, at every frame of the cycle") {
        struct topo t;
        topo_init(&t, 2, (const char[][8]){"x", "y"});
        CHECK(mk_topo(SHM_CLOCK_LOCKSTEP, 1000, 5, 1000, &t, &in) == 0, "no instance");
        struct shm_ring *enc[2] = {inst_ring(&in, "wire.enc"), inst_ring(&in, "y.wire.enc")};
        CHECK(enc[0] && enc[1], "the bench lacks y.wire.enc");
        for (int a = 0; a < 2; a++)
            CHECK(shm_ring_producer_claim(enc[a], &e) == 0, "%s", e.msg);
        struct ctlport p3;
        int rc = ctlport_open(&p3, &(struct ctlport_cfg){.instance = instance, .name = "linuxcnc",
                                                      .naxes = 3, .axes = {"x", "y", "z"}},
                          &e);
        CHECK(rc == -ENOENT && strstr(e.msg, "z.wire.dac"), "a third axis the bench lacks: %d %s",
              rc, e.msg);
        struct ctlport p;
        rc = ctlport_open(&p, &(struct ctlport_cfg){.instance = instance, .name = "linuxcnc",
                                                         .naxes = 2, .axes = {"x", "y"}},
                              &e);
        CHECK(rc == 0, "ctlport_open: %s", e.msg);
        shm_clock_start(&in.clock, hb_now_ns());
        struct ctlport_in ci;
        int64_t got[2] = {-1, -1};
        for (int i = 0; i < 3; i++) {
            CHECK(ctlport_begin(&p, 5000000, hb_now_ns() + 2000000000LL, &ci) == CTLPORT_RUN,
                  "period %d", i);
            if (i == 2)
                got[0] = ci.ax[0].motor_counts, got[1] = ci.ax[1].motor_counts;
            struct ctlport_out co = {.enable = true,
                                     .ax = {{.u_v = 1.0 + i, .x_ref_m = 0.1},
                                            {.u_v = -2.0 - i, .x_ref_m = 0.2}}};
            ctlport_end(&p, &co);
            for (int64_t k = p.first; k <= p.last; k++)
                for (int a = 0; a < 2; a++) {
                    hil_fb_t fb = {.tick = k, .motor_counts = (a ? -1000 : 100) * k};
                    shm_ring_publish(enc[a], k, &fb, &(struct shm_wait)SHM_WAIT_DEFAULT, 0);
                }
        }
        /* Period 2 is the cycle 5..9, with the feedback of tick 4. */
        CHECK(got[0] == 400 && got[1] == -4000, "feedback %lld and %lld (want 400, -4000)",
              (long long)got[0], (long long)got[1]);
        /* What iod reads of y's DAC line and logd of y's view, tick by tick: 0, 1..4, 5..9. */
        const char *rn[2][2] = {{"wire.dac", "ctrl"}, {"y.wire.dac", "y.ctrl"}};
        for (int a = 0; a < 2; a++) {
            struct shm_ring_consumer c, cc;
            CHECK(shm_ring_consumer_open(&c, inst_ring(&in, rn[a][0]), "iod", SHM_RING_READER,
                                         &e) == 0 &&
                      shm_ring_consumer_open(&cc, inst_ring(&in, rn[a][1]), "logd",
                                             SHM_RING_READER, &e) == 0,
                  "%s", e.msg);
            hil_cmd_t cmd;
            hil_ctrl_t ct;
            int64_t tk, tc;
            int n = 0, bad = 0;
            while (shm_ring_read(&c, &tk, &cmd, NULL) == 0 && shm_ring_read(&cc, &tc, &ct, NULL) == 0) {
                int i = tk == 0 ? 0 : tk < 5 ? 1 : 2;
                double want = a ? -2.0 - i : 1.0 + i;
                bad += tk != n || tc != tk || cmd.u_v != want || ct.u_v != want ||
                       ct.x_ref_m != (a ? 0.2 : 0.1);
                n++;
            }
            CHECK(n == 10 && bad == 0, "axis %d: %d ticks, %d wrong", a, n, bad);
            shm_ring_consumer_release(&c);
            shm_ring_consumer_release(&cc);
        }
        ctlport_close(&p);
        inst_close(&in);
        inst_destroy(instance);
    }
    return check_done();
}
