/* Ring unit tests in one process, and a threaded producer/consumer run that
 * `make check` repeats under ThreadSanitizer. */
#include <errno.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "shm/ring.h"
#include "tests/check.h"

struct sample {
    uint64_t n;
    uint64_t w[5]; /* words derived from n: a torn copy shows */
};

static uint64_t word(uint64_t n, int i)
{
    uint64_t x = n * 0x9E3779B97F4A7C15ull + (uint64_t)i * 0xBF58476D1CE4E5B9ull;
    return x ^ (x >> 29);
}

static void fill(struct sample *s, uint64_t n)
{
    s->n = n;
    for (int i = 0; i < 5; i++)
        s->w[i] = word(n, i);
}

static int whole(const struct sample *s)
{
    for (int i = 0; i < 5; i++)
        if (s->w[i] != word(s->n, i))
            return 0;
    return 1;
}

static char name[64];
static const struct shm_wait wait_default = SHM_WAIT_DEFAULT;

static void mk(struct shm_ring *r, uint32_t cap)
{
    struct hb_err e;
    shm_seg_unlink(name);
    if (shm_ring_create(r, name, &(struct shm_ring_spec){sizeof(struct sample), cap}, &e) < 0) {
        fprintf(stderr, "%s\n", e.msg);
        exit(2);
    }
    shm_ring_producer_claim(r, &e);
}

/* ---- threaded run ---- */
#define T_N 400000
struct targ {
    struct shm_ring *r;
    const char *name;
    enum shm_ring_role role;
    enum shm_wait_kind wk;
    uint64_t got, lost, bad, dup;
};

static void *consumer_thread(void *p)
{
    struct targ *a = p;
    struct shm_ring_consumer c;
    struct hb_err e;
    if (shm_ring_consumer_open(&c, a->r, a->name, a->role, &e) < 0) {
        a->bad = 1;
        return NULL;
    }
    struct shm_wait w = {a->wk, 2000, NULL};
    int64_t last = -1;
    uint64_t lost_seen = 0;
    while (c.cursor < T_N) {
        if (shm_ring_wait(&c, &w, SHM_DEADLINE_NONE) < 0)
            break;
        struct sample s;
        int64_t tick;
        uint64_t lost = 0;
        if (shm_ring_read(&c, &tick, &s, &lost) < 0)
            continue;
        lost_seen += lost;
        if (!whole(&s) || (uint64_t)tick != s.n)
            a->bad++;
        if (tick <= last)
            a->dup++;
        if (a->role == SHM_RING_READER && tick != last + 1)
            a->bad++;
        last = tick;
        a->got++;
        if (a->role == SHM_RING_TAP && (a->got & 1023) == 0)
            usleep(200); /* fall behind on purpose */
        shm_ring_commit(&c);
    }
    a->lost = lost_seen;
    if (lost_seen != c.lost)
        a->bad++;
    return NULL;
}

int main(void)
{
    snprintf(name, sizeof name, "/hil.test-ring-%d.r", (int)getpid());
    struct hb_err e;
    struct shm_ring r;
    struct sample s, out;
    int64_t tick;

    CHECK_CASE("publish then read returns the same sample and tick") {
        mk(&r, 8);
        struct shm_ring_consumer c;
        CHECK(shm_ring_consumer_open(&c, &r, "a", SHM_RING_READER, &e) == 0, "%s", e.msg);
        CHECK(shm_ring_read(&c, &tick, &out, NULL) == -EAGAIN, "empty ring");
        CHECK(shm_ring_last_tick(&r) == -1, "no last tick yet");
        fill(&s, 7);
        CHECK(shm_ring_publish(&r, 100, &s, &wait_default, 0) == 0, "publish");
        CHECK(shm_ring_last_tick(&r) == 100, "last tick %lld", (long long)shm_ring_last_tick(&r));
        int64_t pt = -1;
        CHECK(shm_ring_peek_tick(&c, &pt) == 0 && pt == 100, "peek %lld", (long long)pt);
        CHECK(shm_ring_read(&c, &tick, &out, NULL) == 0, "read");
        CHECK(tick == 100 && out.n == 7 && whole(&out), "tick %lld n %llu", (long long)tick,
              (unsigned long long)out.n);
        CHECK(shm_ring_read(&c, &tick, &out, NULL) == -EAGAIN, "nothing more");
        shm_ring_close(&r);
    }

    CHECK_CASE("a reader holds back the producer: full ring is -EAGAIN, commit frees it") {
        mk(&r, 4);
        struct shm_ring_consumer c;
        shm_ring_consumer_open(&c, &r, "slow", SHM_RING_READER, &e);
        for (uint64_t i = 0; i < 4; i++) {
            fill(&s, i);
            CHECK(shm_ring_publish(&r, (int64_t)i, &s, &wait_default, 0) == 0, "publish %llu",
                  (unsigned long long)i);
        }
        fill(&s, 4);
        CHECK(shm_ring_publish(&r, 4, &s, &wait_default, 0) == -EAGAIN, "full");
        CHECK(shm_ring_read(&c, &tick, &out, NULL) == 0 && tick == 0, "read 0");
        CHECK(shm_ring_publish(&r, 4, &s, &wait_default, 0) == -EAGAIN,
              "still full: read but not committed");
        shm_ring_commit(&c);
        CHECK(shm_ring_publish(&r, 4, &s, &wait_default, 0) == 0, "space after commit");
        for (int i = 1; i <= 4; i++)
            CHECK(shm_ring_read(&c, &tick, &out, NULL) == 0 && tick == i && out.n == (uint64_t)i,
                  "read %d got %lld", i, (long long)tick);
        shm_ring_close(&r);
    }

    CHECK_CASE("publish with a deadline times out on a full ring") {
        mk(&r, 2);
        struct shm_ring_consumer c;
        shm_ring_consumer_open(&c, &r, "slow", SHM_RING_READER, &e);
        fill(&s, 0);
        shm_ring_publish(&r, 0, &s, &wait_default, 0);
        shm_ring_publish(&r, 1, &s, &wait_default, 0);
        int rc = shm_ring_publish(&r, 2, &s, &wait_default, hb_now_ns() + 2000000);
        CHECK(rc == -ETIMEDOUT, "rc %d", rc);
        shm_ring_close(&r);
    }

    CHECK_CASE("a tap is never waited for and counts exactly what it lost") {
        mk(&r, 8);
        struct shm_ring_consumer c;
        shm_ring_consumer_open(&c, &r, "tap", SHM_RING_TAP, &e);
        for (uint64_t i = 0; i < 30; i++) {
            fill(&s, i);
            CHECK(shm_ring_publish(&r, (int64_t)i, &s, &wait_default, 0) == 0, "never full");
        }
        uint64_t lost = 0;
        CHECK(shm_ring_read(&c, &tick, &out, &lost) == 0, "read");
        /* head 30, capacity 8: 22..29 are in the ring, 22's slot is the next to be
         * overwritten, so the oldest safe sample is 23. */
        CHECK(tick == 23 && lost == 23, "tick %lld lost %llu", (long long)tick,
              (unsigned long long)lost);
        uint64_t got = 1;
        while (shm_ring_read(&c, &tick, &out, &lost) == 0)
            got++;
        CHECK(got + lost == 30 && c.lost == lost, "got %llu lost %llu", (unsigned long long)got,
              (unsigned long long)lost);
        shm_ring_commit(&c);
        CHECK(r.h->cons[0].lost == 23, "lost committed to the segment");
        CHECK(shm_ring_consumer_lost(&r, "tap") == 23 &&
                  shm_ring_consumer_lost(&r, "nobody") == 0,
              "shm_ring_consumer_lost: %llu",
              (unsigned long long)shm_ring_consumer_lost(&r, "tap"));
        shm_ring_close(&r);
    }

    CHECK_CASE("a consumer reopened under its name resumes from its committed cursor") {
        mk(&r, 16);
        struct shm_ring_consumer c;
        shm_ring_consumer_open(&c, &r, "x", SHM_RING_READER, &e);
        for (uint64_t i = 0; i < 10; i++) {
            fill(&s, i);
            shm_ring_publish(&r, (int64_t)i, &s, &wait_default, 0);
        }
        for (int i = 0; i < 4; i++)
            shm_ring_read(&c, &tick, &out, NULL);
        shm_ring_commit(&c);
        shm_ring_read(&c, &tick, &out, NULL); /* read but not committed: redelivered */
        struct shm_ring_consumer c2;
        CHECK(shm_ring_consumer_open(&c2, &r, "x", SHM_RING_READER, &e) == 0, "%s", e.msg);
        CHECK(shm_ring_read(&c2, &tick, &out, NULL) == 0 && tick == 4, "resumed at %lld",
              (long long)tick);
        CHECK(shm_ring_consumer_open(&c2, &r, "x", SHM_RING_TAP, &e) == -EINVAL,
              "role mismatch refused: %s", e.msg);
        shm_ring_close(&r);
    }

    CHECK_CASE("a record lives while a process holds it, whatever pid it names: a forged pid "
               "of a live process (1) does not block a restart, a forged 0 does not free a "
               "live holder") {
        mk(&r, 16);
        int pipefd[2];
        CHECK(pipe(pipefd) == 0, "pipe");
        pid_t ch = fork();
        if (ch == 0) {
            /* Another process, its own attach: a consumer and the producer. */
            struct shm_ring cr;
            struct shm_ring_consumer cc, gone;
            struct hb_err ce;
            if (shm_ring_attach(&cr, name, &(struct shm_ring_spec){0, 0}, &ce) < 0 ||
                shm_ring_consumer_open(&cc, &cr, "held", SHM_RING_READER, &ce) < 0 ||
                shm_ring_consumer_open(&gone, &cr, "ghost", SHM_RING_READER, &ce) < 0)
                _exit(3);
            shm_ring_consumer_release(&gone); /* free, then named busy again below */
            if (shm_ring_consumer_open(&gone, &cr, "ghost", SHM_RING_READER, &ce) < 0)
                _exit(4);
            if (write(pipefd[1], "x", 1) != 1)
                _exit(5);
            pause();
            _exit(0);
        }
        char x;
        CHECK(read(pipefd[0], &x, 1) == 1, "the child did not open its records");
        struct shm_ring r2;
        CHECK(shm_ring_attach(&r2, name, &(struct shm_ring_spec){0, 0}, &e) == 0, "%s", e.msg);
        for (int i = 0; i < SHM_RING_MAX_CONSUMERS; i++)
            if (!strcmp(r2.h->cons[i].name, "held"))
                atomic_store(&r2.h->cons[i].pid, 0); /* forged: as if nobody */
        struct shm_ring_consumer c;
        CHECK(shm_ring_consumer_open(&c, &r2, "held", SHM_RING_READER, &e) == -EBUSY,
              "a live holder's record taken: %s", e.msg);
        kill(ch, SIGKILL);
        waitpid(ch, NULL, 0);
        for (int i = 0; i < SHM_RING_MAX_CONSUMERS; i++)
            if (!strcmp(r2.h->cons[i].name, "ghost"))
                atomic_store(&r2.h->cons[i].pid, 1); /* forged: init, alive for ever */
        CHECK(shm_ring_consumer_open(&c, &r2, "held", SHM_RING_READER, &e) == 0,
              "the dead holder's record: %s", e.msg);
        struct shm_ring_consumer g;
        CHECK(shm_ring_consumer_open(&g, &r2, "ghost", SHM_RING_READER, &e) == 0,
              "a record naming pid 1 that nobody holds: %s", e.msg);
        close(pipefd[0]);
        close(pipefd[1]);
        shm_ring_close(&r2);
        shm_ring_close(&r);
    }

    CHECK_CASE("a reserved reader holds samples from the first one on") {
        mk(&r, 8);
        CHECK(shm_ring_consumer_reserve(&r, "late", SHM_RING_READER, &e) == 0, "%s", e.msg);
        for (uint64_t i = 0; i < 8; i++) {
            fill(&s, i);
            shm_ring_publish(&r, (int64_t)i, &s, &wait_default, 0);
        }
        CHECK(shm_ring_publish(&r, 8, &s, &wait_default, 0) == -EAGAIN, "held back");
        struct shm_ring_consumer c;
        shm_ring_consumer_open(&c, &r, "late", SHM_RING_READER, &e);
        CHECK(shm_ring_read(&c, &tick, &out, NULL) == 0 && tick == 0, "gets sample 0");
        struct shm_ring_consumer c2;
        shm_ring_consumer_open(&c2, &r, "newcomer", SHM_RING_READER, &e);
        CHECK(shm_ring_read(&c2, &tick, &out, NULL) == -EAGAIN, "a newcomer starts at head");
        shm_ring_consumer_release(&c2);
        shm_ring_consumer_release(&c);
        CHECK(shm_ring_publish(&r, 8, &s, &wait_default, 0) == 0, "released: no reader left");
        shm_ring_close(&r);
    }

    CHECK_CASE("consumer records run out cleanly") {
        mk(&r, 8);
        int ok = 0;
        for (int i = 0; i < SHM_RING_MAX_CONSUMERS + 1; i++) {
            char n[16];
            snprintf(n, sizeof n, "c%d", i);
            if (shm_ring_consumer_reserve(&r, n, SHM_RING_TAP, &e) == 0)
                ok++;
        }
        CHECK(ok == SHM_RING_MAX_CONSUMERS, "ok %d", ok);
        CHECK(strstr(e.msg, "consumer records are taken"), "msg %s", e.msg);
        shm_ring_close(&r);
    }

    CHECK_CASE("a restarted producer completes a publication cut short by a kill") {
        mk(&r, 8);
        fill(&s, 0);
        shm_ring_publish(&r, 0, &s, &wait_default, 0);
        /* Simulate a kill after slot 1 was completed but before head moved. */
        struct shm_ring_slot *sl = (struct shm_ring_slot *)(r.slots + r.stride);
        atomic_store(&sl->tick, 1);
        atomic_store(&sl->seq, 2 * 1 + 2);
        CHECK(shm_ring_last_tick(&r) == 0, "head not moved");
        atomic_store(&r.h->producer_pid, 0);
        CHECK(shm_ring_producer_claim(&r, &e) == 0, "%s", e.msg);
        CHECK(shm_ring_head(&r) == 2 && shm_ring_last_tick(&r) == 1, "head %llu",
              (unsigned long long)shm_ring_head(&r));
        shm_ring_close(&r);
    }

    CHECK_CASE("threads: readers see every sample once in order; a lapped tap counts its loss") {
        mk(&r, 256);
        struct targ a[4] = {
            {&r, "spin", SHM_RING_READER, SHM_WAIT_SPIN, 0, 0, 0, 0},
            {&r, "spinfutex", SHM_RING_READER, SHM_WAIT_SPIN_FUTEX, 0, 0, 0, 0},
            {&r, "futex", SHM_RING_READER, SHM_WAIT_FUTEX, 0, 0, 0, 0},
            {&r, "tap", SHM_RING_TAP, SHM_WAIT_FUTEX, 0, 0, 0, 0},
        };
        for (int i = 0; i < 4; i++)
            shm_ring_consumer_reserve(&r, a[i].name, a[i].role, &e);
        pthread_t th[4];
        for (int i = 0; i < 4; i++)
            pthread_create(&th[i], NULL, consumer_thread, &a[i]);
        for (uint64_t i = 0; i < T_N; i++) {
            fill(&s, i);
            if (shm_ring_publish(&r, (int64_t)i, &s, &wait_default, SHM_DEADLINE_NONE) < 0)
                break;
        }
        for (int i = 0; i < 4; i++)
            pthread_join(th[i], NULL);
        for (int i = 0; i < 3; i++)
            CHECK(a[i].got == T_N && a[i].bad == 0 && a[i].dup == 0,
                  "%s: got %llu bad %llu dup %llu", a[i].name, (unsigned long long)a[i].got,
                  (unsigned long long)a[i].bad, (unsigned long long)a[i].dup);
        CHECK(a[3].bad == 0 && a[3].dup == 0, "tap bad %llu dup %llu",
              (unsigned long long)a[3].bad, (unsigned long long)a[3].dup);
        CHECK(a[3].got + a[3].lost == T_N, "tap got %llu + lost %llu != %d",
              (unsigned long long)a[3].got, (unsigned long long)a[3].lost, T_N);
        CHECK(a[3].lost > 0, "the tap was overrun (lost %llu)", (unsigned long long)a[3].lost);
        shm_ring_close(&r);
    }

    shm_seg_unlink(name);
    return check_done();
}
