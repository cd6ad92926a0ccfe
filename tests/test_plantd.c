/* plantd in a ring loop: fed a recorded command sequence through the
 * `drive` ring, it gives exactly (bit for bit) the states of the plant library run
 * in-process; killed with SIGKILL and restarted mid-sequence, several times and at
 * arbitrary points of its loop, it still does. Also its command-line contract. */
#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "loop/loop.h"
#include "msg/msg.h"
#include "node/inst.h"
#include "plant/plant.h"
#include "tests/check.h"
#include "tests/msgcmp.h"
#include "harness/proc.h"

#define FRAMES 30000
#define FRAME_HZ 10000
#define PLANT_HZ 80000

/* The recorded command sequence: the drive commands of a closed-loop run of the
 * bench's own controller (the in-process loop, loop/loop.h) on Table 2's third
 * condition with 3 mm moves, two cycles, so that the 3 s hold two reversals and
 * dwells where the axis sticks. */
static double recorded_u[FRAMES];

static int record_frame(void *arg, const struct loop_frame *f)
{
    int64_t *n = arg;
    recorded_u[*n] = f->drive->u_v;
    return ++*n >= FRAMES;
}

static int record_commands(struct hb_err *e)
{
    static struct scenario sc;
    char *sets[] = {"motion.distance_m=0.003", "motion.cycles=2", "bench.duration_s=4"};
    if (scenario_load(&sc, "scenarios/paper/table2-3.ini", sets, 3, e) < 0)
        return -1;
    int64_t n = 0;
    int64_t rc = loop_run(&sc, &(struct loop_hooks){.frame = record_frame, .arg = &n}, e);
    scenario_free(&sc);
    if (rc < 0)
        return -1;
    if (n < FRAMES)
        return hb_err_set(e, -EIO, "the recording run gave %lld frames, not %d", (long long)n,
                           FRAMES);
    return 0;
}

static double command_v(int64_t k)
{
    return recorded_u[k];
}

static char instance[64], outpath[128], plantd[256];

static pid_t start_plantd(const char *crash)
{
    char *argv[] = {plantd, "--instance", instance, "--params", "params/paper.ini", NULL};
    if (crash)
        setenv("HIL_CRASH", crash, 1);
    pid_t p = proc_start(argv, outpath);
    unsetenv("HIL_CRASH");
    return p;
}

int main(void)
{
    snprintf(instance, sizeof instance, "test-plantd-%d", (int)getpid());
    snprintf(outpath, sizeof outpath, "/tmp/%s.log", instance);
    proc_bin("plantd", plantd, sizeof plantd);
    struct hb_err e = {0};
    char out[8192];

    CHECK_CASE("plantd --help exits 0 and shows its options") {
        int st = proc_run((char *[]){plantd, "--help", NULL}, out, sizeof out, 10);
        CHECK(st == 0 && strstr(out, "--instance") && strstr(out, "--params"), "exit %d: %s", st,
              out);
    }

    CHECK_CASE("a params file with an unknown key: plantd exits non-zero naming key and line") {
        const char *bad = "/tmp/hil-test-plantd-bad.ini";
        FILE *f = fopen(bad, "w");
        fprintf(f, "[mechanics]\nmass_kg = 70\n\n[friction]\nfc_pos_nn = 61.5\n");
        fclose(f);
        int st = proc_run((char *[]){plantd, "--params", (char *)bad, NULL}, out, sizeof out, 10);
        CHECK(st != 0, "exit %d", st);
        CHECK(strstr(out, "hil-test-plantd-bad.ini:5") && strstr(out, "fc_pos_nn"),
              "message names file:line and key: %s", out);
        unlink(bad);
    }

    CHECK_CASE("a bad number and an impossible value are named too") {
        const char *bad = "/tmp/hil-test-plantd-bad2.ini";
        FILE *f = fopen(bad, "w");
        fprintf(f, "[mechanics]\nmass_kg = 7O\n");
        fclose(f);
        int st = proc_run((char *[]){plantd, "--params", (char *)bad, NULL}, out, sizeof out, 10);
        CHECK(st != 0 && strstr(out, ":2") && strstr(out, "mass_kg") && strstr(out, "7O"),
              "exit %d: %s", st, out);
        st = proc_run((char *[]){plantd, "--params", "params/paper.ini", "--set", "plant.mass_kg=-3", NULL}, out, sizeof out, 10);
        CHECK(st != 0 && strstr(out, "mass_kg"), "exit %d: %s", st, out);
        unlink(bad);
    }

    CHECK_CASE("plantd without a bench instance says so") {
        int st = proc_run((char *[]){plantd, "--instance", "no-such-bench", NULL}, out,
                          sizeof out, 10);
        CHECK(st != 0 && strstr(out, "no-such-bench") && strstr(out, "clock"), "exit %d: %s",
              st, out);
    }

    if (record_commands(&e) < 0) {
        fprintf(stderr, "recording the commands: %s\n", e.msg);
        return 2;
    }

    /* The in-process reference. */
    static hil_state_t want[FRAMES];
    struct plant_params p;
    static struct plant pl;
    if (plant_params_load(&p, "params/paper.ini", &e) < 0 ||
        plant_init(&pl, &p, 1.0 / PLANT_HZ, &e) < 0) {
        fprintf(stderr, "%s\n", e.msg);
        return 2;
    }
    long stuck = 0;
    int reversals = 0, last_sign = 0;
    for (int64_t k = 0; k < FRAMES; k++) {
        struct plant_out o;
        plant_frame(&pl, command_v(k), true, PLANT_HZ / FRAME_HZ, &o);
        want[k] = (hil_state_t){k,
                                o.x_table_m,
                                o.x_motor_m,
                                o.v_mps,
                                o.a_mps2,
                                o.f_drive_n,
                                o.f_friction_n,
                                o.defl_m,
                                o.motor_counts,
                                o.scale_counts,
                                o.flags & PLANT_FLAG_STATE_MASK};
        stuck += (o.flags & PLANT_FLAG_STUCK) != 0;
        if (o.v_mps != 0) {
            int sign = o.v_mps > 0 ? 1 : -1;
            reversals += sign == -last_sign;
            last_sign = sign;
        }
    }
    CHECK_CASE("the recorded sequence moves the axis both ways and sticks it") {
        CHECK(reversals >= 2 && stuck >= 1000, "%d reversals, %ld frames stuck", reversals,
              stuck);
    }

    /* 0: no kill; 1: SIGKILL from outside at 7 arbitrary moments; 2: it kills itself
     * at each point of the restart protocol in turn (after reading, after publishing,
     * after the checkpoint), where a wrong protocol would duplicate or lose a tick.
     * Once a frame at a time, once in batches of 4 (shm/clock.h "Batches"): the feeder
     * then publishes a batch's drives at once, and the crashes fall inside a batch. */
    static const char *const crash_points[] = {"read", "publish", "ckpt"};
    for (int horizon = 1; horizon <= 4; horizon += 3)
    for (int with_kills = 0; with_kills < 3; with_kills++)
        CHECK_CASE("plantd through the rings equals the library bit for bit%s, %s",
                   with_kills == 1   ? ", killed and restarted 7 times"
                   : with_kills == 2 ? ", crashing at each step of its tick protocol"
                                     : "",
                   horizon == 1 ? "a frame at a time" : "in batches of 4 frames") {
            unlink(outpath);
            struct inst in;
            struct inst_spec sp = {.instance = instance,
                                   .mode = SHM_CLOCK_LOCKSTEP,
                                   .frame_hz = FRAME_HZ,
                                   .plant_hz = PLANT_HZ,
                                   .end_tick = FRAMES,
                                   .horizon = (uint32_t)horizon,
                                   .participants = (const char *[]){"plantd", "feeder", NULL}};
            if (inst_create(&sp, &in, &e) < 0) {
                CHECK(0, "inst_create: %s", e.msg);
                break;
            }
            struct shm_ring *drive = inst_ring(&in, "drive");
            shm_ring_producer_claim(drive, &e);
            struct shm_ring_consumer sc;
            shm_ring_consumer_open(&sc, inst_ring(&in, "state"), "faultd", SHM_RING_READER, &e);
            int me;
            shm_clock_join(&in.clock, "feeder", &me, &e);
            /* Inside a batch of 4 (2001 is the second frame of 2000..2003). */
            const int64_t crash0 = 2001;
            int crash_i = 0;
            char crash[64] = "";
            if (with_kills == 2)
                snprintf(crash, sizeof crash, "plantd:%s:%lld", crash_points[0],
                         (long long)crash0);
            pid_t pid = start_plantd(with_kills == 2 ? crash : NULL);
            shm_clock_start(&in.clock, hb_now_ns());

            struct shm_wait w = SHM_WAIT_DEFAULT;
            int64_t mismatch = -1, kills = 0, k, last = -1;
            bool broken = false;
            for (k = 0; k < FRAMES && !broken; k = last + 1) {
                last = shm_clock_batch_end(&in.clock, k);
                if (shm_clock_wait(&in.clock, me, last, &w, hb_now_ns() + 20000000000) < 0)
                    break;
                bool kill_now = false;
                for (int64_t j = k; j <= last; j++) {
                    hil_drive_t d = {.tick = j, .u_v = command_v(j), .enable = 1};
                    shm_ring_publish(drive, j, &d, &w, SHM_DEADLINE_NONE);
                    kill_now |= j % 4321 == 1000;
                }
                if (with_kills == 1 && kill_now) {
                    /* Somewhere inside its batch: right away, or a little later. */
                    if (k % 2)
                        usleep(30);
                    kill(pid, SIGKILL);
                    proc_wait(pid, 5);
                    kills++;
                    pid = start_plantd(NULL);
                }
                int64_t ct = crash0 + 5000 * crash_i;
                if (with_kills == 2 && crash_i < 3 && ct >= k && ct <= last) {
                    /* It kills itself inside this batch: before publishing (read) or
                     * after (publish, ckpt); the restart must give the same state. */
                    int st = proc_wait(pid, 5);
                    CHECK(st == 128 + SIGKILL, "crash at %s: exit %d", crash_points[crash_i], st);
                    kills++;
                    crash_i++;
                    if (crash_i < 3)
                        snprintf(crash, sizeof crash, "plantd:%s:%lld", crash_points[crash_i],
                                 (long long)(crash0 + 5000 * crash_i));
                    pid = start_plantd(crash_i < 3 ? crash : NULL);
                }
                for (int64_t j = k; j <= last; j++) {
                    hil_state_t got;
                    int64_t t;
                    int rc;
                    while ((rc = shm_ring_read(&sc, &t, &got, NULL)) == -EAGAIN)
                        if (shm_ring_wait(&sc, &w, hb_now_ns() + 20000000000) < 0)
                            break;
                    if (rc < 0 || t != j) {
                        CHECK(0, "no state for tick %lld (rc %d, tick %lld)", (long long)j, rc,
                              (long long)t);
                        broken = true;
                        break;
                    }
                    if (mismatch < 0 && !msg_equal(HIL_MSG_STATE, &got, &want[j]))
                        mismatch = j;
                }
                shm_ring_commit(&sc);
                if (!broken)
                    shm_clock_done(&in.clock, me, last);
            }
            CHECK(k == FRAMES, "ran %lld of %d frames", (long long)k, FRAMES);
            CHECK(mismatch < 0, "first differing state at tick %lld", (long long)mismatch);
            if (with_kills)
                CHECK(kills == (with_kills == 1 ? 7 : 3), "kills %lld", (long long)kills);
            int st = proc_wait(pid, 10);
            CHECK(st == 0, "plantd exit %d at the end of the run", st);
            if (k != FRAMES || mismatch >= 0 || st != 0) {
                proc_slurp(outpath, out, sizeof out);
                printf("    plantd output:\n%s\n", out);
            }
            inst_close(&in);
            CHECK(inst_destroy(instance) > 0, "segments removed");
        }
    unlink(outpath);
    return check_done();
}
