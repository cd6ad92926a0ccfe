/* The master clock (lockstep and realtime) and checkpoints. */
#include <errno.h>
#include <fcntl.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "shm/ckpt.h"
#include "shm/clock.h"
#include "tests/check.h"
#include "tests/corrupt.h"

static char name[64];
static struct shm_clock clk;
static const struct shm_wait wdef = SHM_WAIT_DEFAULT;
static uint32_t mk_horizon = 1; /* frames per batch of the next mk() */

static void mk(enum shm_clock_mode mode, uint32_t frame_hz, int64_t end)
{
    struct hb_err e;
    shm_seg_unlink(name);
    if (shm_clock_create(&clk, name, &(struct shm_clock_spec){mode, frame_hz, frame_hz * 8, end, mk_horizon},
                         &e) < 0) {
        fprintf(stderr, "%s\n", e.msg);
        exit(2);
    }
}

#define LS_TICKS 20000
struct part_arg {
    const char *name;
    int idx;
    long violations;
    long ticks;
};

static void *lockstep_part(void *p)
{
    struct part_arg *a = p;
    struct hb_err e;
    int64_t done = shm_clock_join(&clk, a->name, &a->idx, &e);
    for (int64_t k = done + 1; shm_clock_wait(&clk, a->idx, k, &wdef, SHM_DEADLINE_NONE) == 0;
         k++) {
        /* Lockstep: while anyone works on k, everyone has finished k-1. */
        for (int i = 0; i < SHM_CLOCK_MAX_PARTS; i++)
            if (atomic_load(&clk.h->parts[i].state) == 2 && atomic_load(&clk.h->parts[i].done) < k - 1)
                a->violations++;
        if (shm_clock_released(&clk) > k)
            a->violations++; /* released ran ahead of us */
        a->ticks++;
        shm_clock_done(&clk, a->idx, k);
    }
    return NULL;
}

/* A participant working batches (shm/clock.h "Batches"): it may work up to the
 * granted tick, never past its batch, and the batches it gets are the clock's. */
struct batch_arg {
    const char *name;
    int idx;
    long violations, batches, ticks;
    char why[160];
};

static void *batch_part(void *p)
{
    struct batch_arg *a = p;
    struct hb_err e;
    int64_t done = shm_clock_join(&clk, a->name, &a->idx, &e);
    for (int64_t k = done + 1; shm_clock_wait(&clk, a->idx, shm_clock_batch_end(&clk, k), &wdef,
                                              SHM_DEADLINE_NONE) == 0;) {
        int64_t last = shm_clock_batch_end(&clk, k);
        int64_t rel = shm_clock_released(&clk), gr = shm_clock_granted(&clk);
        /* Everyone has finished the batch before this one, nobody has finished this. */
        bool bad = shm_clock_batch_start(&clk, k) != k || rel != k || gr != last;
        for (int i = 0; i < SHM_CLOCK_MAX_PARTS; i++)
            if (atomic_load(&clk.h->parts[i].state) == 2 &&
                (atomic_load(&clk.h->parts[i].done) < k - 1 ||
                 atomic_load(&clk.h->parts[i].done) > last))
                bad = true;
        if (bad && !a->violations++)
            snprintf(a->why, sizeof a->why, "batch %lld .. %lld: released %lld granted %lld",
                     (long long)k, (long long)last, (long long)rel, (long long)gr);
        a->batches++;
        a->ticks += last - k + 1;
        shm_clock_done(&clk, a->idx, last);
        k = last + 1;
    }
    return NULL;
}

/* A child process that joins under pname, finishes ticks until `until`, then
 * exits (how 0) or sleeps until killed (how 2). */
static pid_t spawn_part(const char *pname, int64_t until, int how)
{
    pid_t p = fork();
    if (p)
        return p;
    struct shm_clock c;
    struct hb_err e;
    if (shm_clock_attach(&c, name, &e) < 0)
        _exit(3);
    int idx;
    int64_t done = shm_clock_join(&c, pname, &idx, &e);
    if (done < -1)
        _exit(4);
    for (int64_t k = done + 1; k <= until; k++) {
        if (shm_clock_wait(&c, idx, k, &wdef, SHM_DEADLINE_NONE) < 0)
            _exit(0);
        shm_clock_done(&c, idx, k);
    }
    if (how == 2)
        for (;;)
            pause();
    _exit(0);
}

struct end_waiter {
    int idx, rc;
    int64_t tick;
};

static void *wait_tick(void *arg)
{
    struct end_waiter *w = arg;
    /* A futex sleeper from the start (no polling), ten seconds at most. */
    struct shm_wait fw = {.kind = SHM_WAIT_FUTEX};
    w->rc = shm_clock_wait(&clk, w->idx, w->tick, &fw, hb_now_ns() + 10000000000LL);
    return NULL;
}

static int health_of(const char *pname, struct shm_clock_part_status *out)
{
    struct shm_clock_part_status st[SHM_CLOCK_MAX_PARTS];
    int n = shm_clock_status(&clk, st, SHM_CLOCK_MAX_PARTS, 200000000);
    for (int i = 0; i < n; i++)
        if (!strcmp(st[i].name, pname)) {
            if (out)
                *out = st[i];
            return (int)st[i].health;
        }
    return -1;
}

int main(void)
{
    snprintf(name, sizeof name, "/hil.test-clock-%d.clock", (int)getpid());
    struct hb_err e;

    CHECK_CASE("lockstep: no participant ever runs ahead; the last to finish releases") {
        mk(SHM_CLOCK_LOCKSTEP, 10000, LS_TICKS);
        struct part_arg a[3] = {{"a", 0, 0, 0}, {"b", 0, 0, 0}, {"c", 0, 0, 0}};
        for (int i = 0; i < 3; i++)
            shm_clock_reserve(&clk, a[i].name, &e);
        pthread_t th[3];
        for (int i = 0; i < 3; i++)
            pthread_create(&th[i], NULL, lockstep_part, &a[i]);
        usleep(20000);
        CHECK(shm_clock_released(&clk) == -1, "nothing released before start");
        shm_clock_start(&clk, hb_now_ns());
        for (int i = 0; i < 3; i++)
            pthread_join(th[i], NULL);
        for (int i = 0; i < 3; i++)
            CHECK(a[i].ticks == LS_TICKS && a[i].violations == 0, "%s: ticks %ld violations %ld",
                  a[i].name, a[i].ticks, a[i].violations);
        CHECK(shm_clock_released(&clk) == LS_TICKS - 1, "released %lld",
              (long long)shm_clock_released(&clk));
        shm_clock_close(&clk);
    }

    CHECK_CASE("lockstep with a horizon of 4: batches 0, 1..3, 4..7, ...; nobody runs past "
               "its batch or starts one before everyone finished the last") {
        mk_horizon = 4;
        mk(SHM_CLOCK_LOCKSTEP, 10000, 1003);
        mk_horizon = 1;
        CHECK(shm_clock_batch_end(&clk, 0) == 0 && shm_clock_batch_end(&clk, 1) == 3 &&
                  shm_clock_batch_start(&clk, 3) == 1 && shm_clock_batch_end(&clk, 4) == 7 &&
                  shm_clock_batch_start(&clk, 7) == 4 && shm_clock_batch_end(&clk, 1000) == 1002,
              "batch ends: %lld %lld %lld", (long long)shm_clock_batch_end(&clk, 0),
              (long long)shm_clock_batch_end(&clk, 1), (long long)shm_clock_batch_end(&clk, 1000));
        struct batch_arg a[3] = {{.name = "a"}, {.name = "b"}, {.name = "c"}};
        for (int i = 0; i < 3; i++)
            shm_clock_reserve(&clk, a[i].name, &e);
        pthread_t th[3];
        for (int i = 0; i < 3; i++)
            pthread_create(&th[i], NULL, batch_part, &a[i]);
        usleep(20000);
        CHECK(shm_clock_granted(&clk) == -1, "nothing granted before start");
        shm_clock_start(&clk, hb_now_ns());
        for (int i = 0; i < 3; i++)
            pthread_join(th[i], NULL);
        /* 0, 1..3, then 250 batches of 4 up to 1002 (the last one of 3). */
        for (int i = 0; i < 3; i++)
            CHECK(a[i].ticks == 1003 && a[i].batches == 252 && a[i].violations == 0,
                  "%s: ticks %ld batches %ld violations %ld %s", a[i].name, a[i].ticks,
                  a[i].batches, a[i].violations, a[i].why);
        CHECK(shm_clock_released(&clk) == 1002, "released %lld",
              (long long)shm_clock_released(&clk));
        shm_clock_close(&clk);
    }

    CHECK_CASE("realtime with a horizon of 4: a batch is released whole at its first tick's "
               "due time, and its latency counts from there") {
        mk_horizon = 4;
        mk(SHM_CLOCK_REALTIME, 1000, 100);
        mk_horizon = 1;
        int me;
        shm_clock_reserve(&clk, "rt", &e);
        shm_clock_join(&clk, "rt", &me, &e);
        int64_t epoch = hb_now_ns();
        shm_clock_start(&clk, epoch);
        shm_clock_release(&clk, shm_clock_batch_end(&clk, 4)); /* batch 4..7 due at 4 ms */
        CHECK(shm_clock_granted(&clk) == 7 &&
                  shm_clock_wait(&clk, me, 7, &wdef, hb_now_ns() + 1000000) == 0,
              "granted %lld", (long long)shm_clock_granted(&clk));
        /* Finished about 1.5 ms after the batch was due (4 ms), in time (due by 8 ms).
         * The latency counts from the batch's due time, so its bin lies between the
         * times taken just before and after shm_clock_done, from 4 ms: the sleep may
         * wake late on a loaded machine, and the bounds follow it. */
        hb_wait_until_ns(epoch + 5500000, 30000);
        int64_t t0 = hb_now_ns();
        int late = shm_clock_done(&clk, me, 7);
        int64_t t1 = hb_now_ns();
        uint64_t hist[SHM_CLOCK_LAT_BINS];
        shm_clock_latency_hist(&clk, me, hist);
        int bin = -1;
        for (int b = 0; b < SHM_CLOCK_LAT_BINS; b++)
            if (hist[b])
                bin = b;
        int64_t due = epoch + 4000000, next = epoch + 8000000;
        int lo = (int)((t0 - due) / 1000), hi = (int)((t1 - due) / 1000);
        CHECK(bin >= 1500 && bin >= lo && bin <= hi, "latency bin %d us, done %d .. %d us after "
              "the batch was due", bin, lo, hi);
        CHECK(t1 > next || late == 0, "done %d us after the batch was due, before the next: "
              "late %d", hi, late);
        CHECK(t0 <= next || late == 1, "done after the next batch was due: late %d", late);
        /* The next batch finished after 12 ms: late. */
        shm_clock_release(&clk, 11);
        hb_wait_until_ns(epoch + 12200000, 30000);
        CHECK(shm_clock_done(&clk, me, 11) == 1, "batch 8..11 done at 12.2 ms is late");
        shm_clock_close(&clk);
    }

    CHECK_CASE("lockstep: tick 0 waits for every reserved participant to join") {
        mk(SHM_CLOCK_LOCKSTEP, 1000, 100);
        shm_clock_reserve(&clk, "early", &e);
        shm_clock_reserve(&clk, "late", &e);
        int i1;
        shm_clock_join(&clk, "early", &i1, &e);
        shm_clock_start(&clk, hb_now_ns());
        CHECK(shm_clock_released(&clk) == -1, "held by the one not joined");
        CHECK(health_of("late", NULL) == SHM_PART_NOT_JOINED, "late not joined");
        int i2;
        int late = shm_clock_part_index(&clk, "late");
        shm_clock_join(&clk, "late", &i2, &e);
        CHECK(shm_clock_released(&clk) == 0, "released when the last joined");
        CHECK(late == i2 && shm_clock_part_index(&clk, "early") == i1 &&
                  shm_clock_part_index(&clk, "absent") == -1,
              "shm_clock_part_index: late %d (joined as %d), early %d (%d)", late, i2,
              shm_clock_part_index(&clk, "early"), i1);
        shm_clock_close(&clk);
    }

    CHECK_CASE("a dead participant is told apart from a stalled one and a working one") {
        mk(SHM_CLOCK_LOCKSTEP, 1000, 1000000);
        shm_clock_reserve(&clk, "dies", &e);
        shm_clock_reserve(&clk, "stops", &e);
        int me;
        shm_clock_reserve(&clk, "test", &e);
        shm_clock_join(&clk, "test", &me, &e);
        pid_t pd = spawn_part("dies", 4, 0);      /* finishes ticks 0..4, exits */
        pid_t ps = spawn_part("stops", 1000, 0);  /* keeps going */
        shm_clock_start(&clk, hb_now_ns());
        for (int64_t k = 0; k <= 5; k++) {
            shm_clock_wait(&clk, me, k, &wdef, hb_now_ns() + 2000000000);
            shm_clock_done(&clk, me, k);
        }
        waitpid(pd, NULL, 0);
        usleep(100000);
        CHECK(shm_clock_released(&clk) == 5, "held at tick 5 by the dead one: released %lld",
              (long long)shm_clock_released(&clk));
        struct shm_clock_part_status sd;
        CHECK(health_of("dies", &sd) == SHM_PART_DEAD && sd.pid == pd && sd.done == 4,
              "dies: health %d pid %d done %lld", health_of("dies", NULL), (int)sd.pid,
              (long long)sd.done);
        CHECK(health_of("stops", NULL) == SHM_PART_DONE, "stops finished tick 5: %d",
              health_of("stops", NULL));
        CHECK(health_of("test", NULL) == SHM_PART_DONE, "test finished tick 5");
        char buf[512], want[64];
        int held = shm_clock_describe_holdup(&clk, 200000000, buf, sizeof buf);
        snprintf(want, sizeof want, "dies (pid %d) is dead, last finished tick 4", (int)pd);
        CHECK(held == 1 && strstr(buf, want), "held %d: %s", held, buf);

        /* The replacement rejoins under the same name and resumes at tick 5. */
        pid_t pd2 = spawn_part("dies", 1000, 0);
        int64_t t0 = hb_now_ns();
        while (shm_clock_released(&clk) < 6 && hb_now_ns() - t0 < 2000000000)
            usleep(1000);
        CHECK(shm_clock_released(&clk) == 6, "resumed: released %lld",
              (long long)shm_clock_released(&clk));
        struct shm_clock_part_status s2;
        health_of("dies", &s2);
        CHECK(s2.restarts == 1 && s2.pid == pd2 && s2.done >= 5, "restarts %u pid %d done %lld",
              s2.restarts, (int)s2.pid, (long long)s2.done);

        /* Everyone else waits for us at tick 6. A waiting process refreshes its
         * heartbeat; a SIGSTOPped one cannot. */
        usleep(300000);
        CHECK(health_of("stops", NULL) == SHM_PART_DONE, "waiting is done: %d",
              health_of("stops", NULL));
        shm_clock_done(&clk, me, 6); /* now released 7; stops and dies work on it */
        kill(ps, SIGSTOP);
        usleep(300000);
        int hs = health_of("stops", NULL);
        CHECK(hs == SHM_PART_STALLED || hs == SHM_PART_DONE,
              "a stopped process is stalled (or finished 7 before the stop): %d", hs);
        if (hs == SHM_PART_STALLED) {
            held = shm_clock_describe_holdup(&clk, 200000000, buf, sizeof buf);
            snprintf(want, sizeof want, "stops (pid %d) is alive but stalled", (int)ps);
            CHECK(strstr(buf, want), "holdup: %s", buf);
        }
        /* Hold the clock ourselves at tick 8 and stop "stops" while it waits. */
        shm_clock_done(&clk, me, 7);
        kill(ps, SIGCONT);
        t0 = hb_now_ns();
        struct shm_clock_part_status sst = {0};
        while ((shm_clock_released(&clk) < 8 || (health_of("stops", &sst), sst.done < 8)) &&
               hb_now_ns() - t0 < 2000000000)
            usleep(1000);
        kill(ps, SIGSTOP);
        usleep(300000);
        CHECK(health_of("test", NULL) == SHM_PART_STALLED || health_of("test", NULL) == SHM_PART_WORKING,
              "we hold tick 8");
        CHECK(health_of("stops", NULL) == SHM_PART_DONE, "stopped after finishing: done");
        held = shm_clock_describe_holdup(&clk, 200000000, buf, sizeof buf);
        CHECK(held == 1 && strstr(buf, "test (pid"), "only we hold tick 8: %s", buf);

        kill(ps, SIGKILL);
        kill(pd2, SIGKILL);
        waitpid(ps, NULL, 0);
        waitpid(pd2, NULL, 0);
        shm_clock_close(&clk);
    }

    CHECK_CASE("a name held by a live process cannot be joined twice") {
        mk(SHM_CLOCK_LOCKSTEP, 1000, 100);
        pid_t p = spawn_part("solo", -1, 2);
        usleep(100000);
        int idx;
        int64_t rc = shm_clock_join(&clk, "solo", &idx, &e);
        CHECK(rc == -EBUSY && strstr(e.msg, "held by running pid"), "rc %lld %s", (long long)rc,
              e.msg);
        kill(p, SIGKILL);
        waitpid(p, NULL, 0);
        shm_clock_close(&clk);
    }

    CHECK_CASE("a participant lives while its process holds the record, whatever pid it "
               "names: forged 0 does not free a live one, forged 1 does not keep a dead one") {
        mk(SHM_CLOCK_LOCKSTEP, 1000, 100);
        pid_t p = spawn_part("solo", -1, 2);
        usleep(100000);
        int i = shm_clock_part_index(&clk, "solo");
        atomic_store(&clk.h->parts[i].pid, 0);
        int idx;
        int64_t rc = shm_clock_join(&clk, "solo", &idx, &e);
        CHECK(rc == -EBUSY, "a live holder's record joined: rc %lld %s", (long long)rc, e.msg);
        kill(p, SIGKILL);
        waitpid(p, NULL, 0);
        atomic_store(&clk.h->parts[i].pid, 1); /* init: alive for ever */
        CHECK(health_of("solo", NULL) == SHM_PART_DEAD, "a record of pid 1 nobody holds: %d",
              health_of("solo", NULL));
        rc = shm_clock_join(&clk, "solo", &idx, &e);
        CHECK(rc >= -1, "the dead one's record not taken over: rc %lld %s", (long long)rc, e.msg);
        shm_clock_close(&clk);
    }

    CHECK_CASE("the run ends at end_tick; stop cancels every wait") {
        mk(SHM_CLOCK_LOCKSTEP, 1000, 3);
        int me;
        shm_clock_join(&clk, "only", &me, &e);
        shm_clock_start(&clk, hb_now_ns());
        int64_t k = 0;
        while (shm_clock_wait(&clk, me, k, &wdef, hb_now_ns() + 1000000000) == 0) {
            shm_clock_done(&clk, me, k);
            k++;
        }
        CHECK(k == 3, "ran %lld ticks", (long long)k);
        CHECK(shm_clock_wait(&clk, me, 3, &wdef, SHM_DEADLINE_NONE) == -ECANCELED, "end");
        shm_clock_close(&clk);

        mk(SHM_CLOCK_LOCKSTEP, 1000, 0);
        shm_clock_join(&clk, "only", &me, &e);
        shm_clock_reserve(&clk, "never", &e);
        shm_clock_start(&clk, hb_now_ns());
        shm_clock_stop(&clk);
        CHECK(shm_clock_wait(&clk, me, 0, &wdef, SHM_DEADLINE_NONE) == -ECANCELED, "stopped");
        shm_clock_close(&clk);
    }

    CHECK_CASE("the controller ends the run early at the end of a batch: the others finish it "
               "and wait for no later tick; a bad end is refused") {
        mk_horizon = 2;
        mk(SHM_CLOCK_LOCKSTEP, 1000, 1000);
        mk_horizon = 1;
        int head, tail;
        shm_clock_reserve(&clk, "head", &e);
        shm_clock_reserve(&clk, "tail", &e);
        shm_clock_join(&clk, "head", &head, &e);
        shm_clock_join(&clk, "tail", &tail, &e);
        shm_clock_start(&clk, hb_now_ns());
        CHECK(shm_clock_end_tick(&clk) == 1000, "end %lld", (long long)shm_clock_end_tick(&clk));
        /* Batches 0, 1, 2..3, 4..5: the head is working on 4..5 once 3 is done. */
        for (int64_t last = 0; last <= 3; last = shm_clock_batch_end(&clk, last + 1)) {
            shm_clock_wait(&clk, head, last, &wdef, SHM_DEADLINE_NONE);
            shm_clock_done(&clk, head, last);
            shm_clock_done(&clk, tail, last);
        }
        CHECK(shm_clock_wait(&clk, head, 5, &wdef, hb_now_ns() + 100000000) == 0, "batch 4..5");
        /* A participant already asleep for a later tick is woken by the end. */
        struct end_waiter w = {.idx = tail, .tick = 8};
        pthread_t th;
        pthread_create(&th, NULL, wait_tick, &w);
        usleep(20000);
        CHECK(shm_clock_end_at(&clk, 4) == -EINVAL, "tick 4 does not end a batch");
        CHECK(shm_clock_end_at(&clk, 3) == -EINVAL, "batch 2..3 is passed");
        CHECK(shm_clock_end_at(&clk, 7) == 0, "a later batch's end");
        CHECK(shm_clock_end_at(&clk, 5) == 0 && shm_clock_end_tick(&clk) == 6, "end %lld",
              (long long)shm_clock_end_tick(&clk));
        pthread_join(th, NULL);
        CHECK(w.rc == -ECANCELED, "the sleeper of tick 8: rc %d", w.rc);
        CHECK(shm_clock_end_at(&clk, 9) == 0 && shm_clock_end_tick(&clk) == 6,
              "the end moves only earlier: %lld", (long long)shm_clock_end_tick(&clk));
        shm_clock_done(&clk, head, 5);
        shm_clock_done(&clk, tail, 5);
        CHECK(shm_clock_wait(&clk, tail, 6, &wdef, SHM_DEADLINE_NONE) == -ECANCELED, "tick 6");
        CHECK(shm_clock_released(&clk) == 5, "released %lld", (long long)shm_clock_released(&clk));
        struct shm_clock_fixed fx;
        shm_clock_fixed_of(&clk, &fx);
        CHECK(shm_clock_verify(&clk, &fx, &e) == 0, "%s", e.msg);
        shm_clock_close(&clk);
    }

    CHECK_CASE("realtime: ticks come by the clock; late finishes count as overruns") {
        mk(SHM_CLOCK_REALTIME, 1000, 0); /* 1 ms frames */
        int me;
        shm_clock_join(&clk, "rt", &me, &e);
        int64_t epoch = hb_now_ns() + 2000000;
        shm_clock_start(&clk, epoch);
        int flagged = 0, deliberate_flagged = 0, disagree = 0;
        for (int64_t k = 0; k < 40; k++) {
            hb_sleep_until_ns(epoch + k * 1000000);
            shm_clock_release(&clk, k);
            CHECK(shm_clock_wait(&clk, me, k, &wdef, hb_now_ns() + 100000000) == 0, "tick %lld",
                  (long long)k);
            if (k % 10 == 5)
                hb_sleep_ns(1500000); /* finish half a period after the deadline */
            int64_t before = hb_now_ns();
            int late = shm_clock_done(&clk, me, k);
            int64_t after = hb_now_ns();
            int64_t deadline = epoch + (k + 1) * 1000000;
            flagged += late;
            if (k % 10 == 5)
                deliberate_flagged += late;
            /* Independently of the clock: late iff finished after the deadline. */
            else if ((after < deadline && late) || (before > deadline && !late))
                disagree++;
        }
        struct shm_clock_part_status s;
        health_of("rt", &s);
        CHECK(deliberate_flagged == 4, "the 4 deliberately late ticks were flagged: %d",
              deliberate_flagged);
        CHECK(disagree == 0, "%d ticks judged otherwise than measured", disagree);
        CHECK(s.overruns == (uint64_t)flagged, "overruns %llu, flagged %d",
              (unsigned long long)s.overruns, flagged);
        CHECK(s.worst_late_ns >= 500000, "worst late %lld ns", (long long)s.worst_late_ns);
        /* The latency histogram has every frame; the deliberately late ones (about 1.5 ms
         * after their due time) in the bins from 1500 us on, the late ones from 1000 us. */
        static uint64_t hist[SHM_CLOCK_LAT_BINS];
        uint64_t n = shm_clock_latency_hist(&clk, me, hist), over = 0, slow = 0;
        for (int b = 1000; b < SHM_CLOCK_LAT_BINS; b++)
            over += hist[b];
        for (int b = 1500; b < SHM_CLOCK_LAT_BINS; b++)
            slow += hist[b];
        CHECK(n == 40 && over == (uint64_t)flagged && slow >= 4,
              "histogram: %llu frames, %llu at or over 1 ms (flagged %d), %llu from 1.5 ms",
              (unsigned long long)n, (unsigned long long)over, flagged, (unsigned long long)slow);
        shm_clock_close(&clk);
    }

    CHECK_CASE("checkpoints: the last commit is restored, another run's is ignored") {
        char kn[64];
        snprintf(kn, sizeof kn, "/hil.test-clock-%d.ckpt", (int)getpid());
        shm_seg_unlink(kn);
        struct shm_ckpt k;
        double st[4] = {0}, back[4];
        int64_t t = -5;
        CHECK(shm_ckpt_open(&k, kn, sizeof st, 42, &e) == 0, "fresh: %s", e.msg);
        CHECK(shm_ckpt_restore(&k, back, &t, &e) == 0, "nothing to restore");
        for (int i = 0; i < 10; i++) {
            st[0] = i;
            st[3] = -i;
            shm_ckpt_commit(&k, st, 100 + i);
        }
        shm_ckpt_close(&k);
        CHECK(shm_ckpt_open(&k, kn, sizeof st, 42, &e) == 1, "attached");
        CHECK(shm_ckpt_restore(&k, back, &t, &e) == 1 && t == 109 && back[0] == 9 &&
                  back[3] == -9,
              "restored tick %lld %g %g", (long long)t, back[0], back[3]);
        shm_ckpt_close(&k);
        CHECK(shm_ckpt_open(&k, kn, sizeof st, 43, &e) == 0, "other run: fresh");
        CHECK(shm_ckpt_restore(&k, back, &t, &e) == 0, "nothing from the other run");
        shm_ckpt_close(&k);
        CHECK(shm_ckpt_open(&k, kn, 2 * sizeof st, 43, &e) == 0, "other size: fresh: %s", e.msg);
        shm_ckpt_close(&k);
        shm_seg_unlink(kn);
    }

    CHECK_CASE("checkpoints carry a checksum: a flipped byte, another run's damaged state or "
               "random bytes over the segment are refused with a message, never restored "
               "(a restarted plantd does not exit 0 silently)")
    {
        char kn[64], path[80];
        snprintf(kn, sizeof kn, "/hil.test-clock-%d.ckpt2", (int)getpid());
        snprintf(path, sizeof path, "/dev/shm%s", kn);
        shm_seg_unlink(kn);
        struct shm_ckpt k;
        double st[4] = {1, 2, 3, 4}, back[4] = {7, 7, 7, 7};
        int64_t t = -5;
        CHECK(shm_ckpt_open(&k, kn, sizeof st, 42, &e) == 0, "fresh: %s", e.msg);
        shm_ckpt_commit(&k, st, 10);
        st[0] = 5;
        shm_ckpt_commit(&k, st, 11);
        shm_ckpt_close(&k);
        /* one flipped bit in the committed copy (tick 11, copy 1) */
        int fd = open(path, O_RDWR);
        uint8_t b;
        off_t at = (off_t)sizeof(struct shm_ckpt_hdr) + 64 + 3;
        CHECK(fd >= 0 && pread(fd, &b, 1, at) == 1, "read");
        b ^= 0x10;
        CHECK(pwrite(fd, &b, 1, at) == 1, "write");
        CHECK(shm_ckpt_open(&k, kn, sizeof st, 42, &e) == 1, "attached: %s", e.msg);
        e.msg[0] = 0;
        int rc = shm_ckpt_restore(&k, back, &t, &e);
        CHECK(rc == -EPROTO && strstr(e.msg, "checksum") && strstr(e.msg, "tick 11"),
              "flipped bit: rc %d: %s", rc, e.msg);
        CHECK(back[0] == 7 && back[3] == 7 && t == -5, "half restored: %g %lld", back[0],
              (long long)t);
        shm_ckpt_close(&k);
        /* The same damage seen from another run: not a whole checkpoint of any run. */
        rc = shm_ckpt_open(&k, kn, sizeof st, 43, &e);
        CHECK(rc == -EPROTO && strstr(e.msg, "corrupt checkpoint"), "other run: rc %d: %s", rc,
              e.msg);
        /* Random bytes over everything, the size kept. */
        struct stat sb;
        fstat(fd, &sb);
        uint8_t *junk = malloc((size_t)sb.st_size);
        corrupt_fill(junk, (size_t)sb.st_size, 0x2545F4914F6CDD1Dull);
        CHECK(pwrite(fd, junk, (size_t)sb.st_size, 0) == sb.st_size, "write junk");
        free(junk);
        close(fd);
        e.msg[0] = 0;
        rc = shm_ckpt_open(&k, kn, sizeof st, 42, &e);
        CHECK(rc == -EPROTO && strstr(e.msg, "corrupt checkpoint") && strstr(e.msg, kn),
              "random bytes: rc %d: %s", rc, e.msg);
        if (rc >= 0)
            shm_ckpt_close(&k);
        shm_seg_unlink(kn);
    }

    CHECK_CASE(
        "the clock's fixed fields are verified: a changed frame_hz, end_tick or magic, or "
        "a released tick out of range, is named")
    {
        struct shm_clock c;
        shm_seg_unlink(name);
        struct shm_clock_spec cs = {SHM_CLOCK_LOCKSTEP, 10000, 80000, 100, 1};
        CHECK(shm_clock_create(&c, name, &cs, &e) >= 0, "create: %s", e.msg);
        shm_clock_start(&c, 0);
        struct shm_clock_fixed want;
        shm_clock_fixed_of(&c, &want);
        CHECK(shm_clock_verify(&c, &want, &e) == 0, "unchanged: %s", e.msg);
        c.h->frame_hz = 5;
        CHECK(shm_clock_verify(&c, &want, &e) == -EPROTO && strstr(e.msg, "frame_hz") &&
                  strstr(e.msg, "10000"),
              "frame_hz: %s", e.msg);
        c.h->frame_hz = 10000;
        c.h->end_tick = 1 << 30;
        CHECK(shm_clock_verify(&c, &want, &e) == -EPROTO && strstr(e.msg, "end_tick"),
              "end: %s", e.msg);
        c.h->end_tick = 100;
        c.h->seg.magic ^= 1;
        CHECK(shm_clock_verify(&c, &want, &e) == -EPROTO && strstr(e.msg, "magic"), "magic: %s",
              e.msg);
        c.h->seg.magic ^= 1;
        atomic_store(&c.h->released, 1000);
        CHECK(shm_clock_verify(&c, &want, &e) == -EPROTO && strstr(e.msg, "released"),
              "released: %s", e.msg);
        atomic_store(&c.h->released, 0);
        /* A daemon attaching to a clock with frame_hz 0 is refused, not divided by. */
        c.h->frame_hz = 0;
        struct shm_clock d;
        CHECK(shm_clock_attach(&d, name, &e) == -EPROTO && strstr(e.msg, "frame_hz 0"),
              "attach: %s", e.msg);
        shm_clock_close(&c);
        shm_seg_unlink(name);
    }

    shm_seg_unlink(name);
    return check_done();
}
