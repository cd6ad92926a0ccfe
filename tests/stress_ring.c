/* Multi-process ring stress: one producer and three reader processes,
 * 10^7 samples (HIL_STRESS_N overrides). Every reader checks it sees every tick
 * exactly once, in order, untorn. Reader c1 is killed with SIGKILL and restarted
 * at least five times during the run; it resumes from its saved cursor and still
 * receives every sample it is owed. A deliberately slow tap is overrun and must
 * report exactly the number of samples it lost, checked against the producer's
 * count and against the gaps in what it saw.
 *
 * The readers keep their checking state in a checkpoint segment (shm/ckpt.h) and
 * commit it before committing the ring cursor: after a kill between the two, the
 * ring hands out the last sample again and the checker recognises it as the one
 * it already counted (tick == next - 1), which is the only duplicate allowed. */
#include <errno.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "shm/ckpt.h"
#include "shm/ring.h"
#include "tests/check.h"

#define CAPACITY 4096
#define MIN_KILLS 5

struct sample {
    uint64_t n;
    uint64_t w[5];
};

static uint64_t word(uint64_t n, int i)
{
    uint64_t x = n * 0x9E3779B97F4A7C15ull + (uint64_t)i * 0xBF58476D1CE4E5B9ull;
    return x ^ (x >> 31);
}

struct reader_state {
    uint64_t next;       /* the tick owed next */
    uint64_t count;      /* samples counted */
    uint64_t bad;        /* torn, out of order, missing or unexpected duplicates */
    uint64_t starts;     /* processes that ran this reader */
    uint64_t resume_bad; /* a restart that did not resume from the saved cursor */
    uint64_t redelivered;
};

struct shared { /* anonymous shared memory for the results of processes that exit */
    uint64_t published;
    uint64_t tap_got, tap_lost, tap_gaps, tap_bad, tap_lost_in_segment;
};

static uint64_t N = 10000000;
static char ring_name[64], inst[32];
static struct shared *sh;

static void die(const char *who, const char *msg)
{
    fprintf(stderr, "%s: %s\n", who, msg);
    _exit(2);
}

static void producer(void)
{
    struct shm_ring r;
    struct hb_err e;
    if (shm_ring_attach(&r, ring_name, &(struct shm_ring_spec){sizeof(struct sample), CAPACITY},
                        &e) < 0 ||
        shm_ring_producer_claim(&r, &e) < 0)
        die("producer", e.msg);
    struct shm_wait w = SHM_WAIT_DEFAULT;
    struct sample s;
    for (uint64_t n = 0; n < N; n++) {
        s.n = n;
        for (int i = 0; i < 5; i++)
            s.w[i] = word(n, i);
        if (shm_ring_publish(&r, (int64_t)n, &s, &w, SHM_DEADLINE_NONE) < 0)
            die("producer", "publish failed");
    }
    sh->published = N;
    _exit(0);
}

static void reader(const char *name, enum shm_wait_kind wk)
{
    struct shm_ring r;
    struct hb_err e;
    if (shm_ring_attach(&r, ring_name, &(struct shm_ring_spec){sizeof(struct sample), CAPACITY},
                        &e) < 0)
        die(name, e.msg);
    char kn[96];
    snprintf(kn, sizeof kn, "/hil.%s.ckpt.%s", inst, name);
    struct shm_ckpt k;
    if (shm_ckpt_open(&k, kn, sizeof(struct reader_state), 1, &e) < 0)
        die(name, e.msg);
    struct reader_state st = {0};
    int64_t ignored;
    shm_ckpt_restore(&k, &st, &ignored, NULL);
    struct shm_ring_consumer c;
    if (shm_ring_consumer_open(&c, &r, name, SHM_RING_READER, &e) < 0)
        die(name, e.msg);
    /* The saved cursor is where the checker's state says, or one behind it when
     * the kill fell between the two commits. */
    if (c.cursor != st.next && c.cursor + 1 != st.next)
        st.resume_bad++;
    st.starts++;
    shm_ckpt_commit(&k, &st, (int64_t)st.next);
    struct shm_wait w = {wk, 3000, NULL};
    while (st.next < N) {
        if (shm_ring_wait(&c, &w, SHM_DEADLINE_NONE) < 0)
            die(name, "wait failed");
        struct sample s;
        int64_t tick;
        if (shm_ring_read(&c, &tick, &s, NULL) < 0)
            continue;
        if ((uint64_t)tick + 1 == st.next) {
            st.redelivered++;
        } else {
            int whole = s.n == (uint64_t)tick;
            for (int i = 0; i < 5; i++)
                whole &= s.w[i] == word(s.n, i);
            if (!whole || (uint64_t)tick != st.next)
                st.bad++;
            st.next = (uint64_t)tick + 1;
            st.count++;
        }
        shm_ckpt_commit(&k, &st, tick);
        shm_ring_commit(&c);
    }
    _exit(0);
}

static void tap(void)
{
    struct shm_ring r;
    struct hb_err e;
    if (shm_ring_attach(&r, ring_name, &(struct shm_ring_spec){sizeof(struct sample), CAPACITY},
                        &e) < 0)
        die("tap", e.msg);
    struct shm_ring_consumer c;
    if (shm_ring_consumer_open(&c, &r, "tap", SHM_RING_TAP, &e) < 0)
        die("tap", e.msg);
    struct shm_wait w = {SHM_WAIT_FUTEX, 0, NULL};
    int64_t prev = -1;
    uint64_t got = 0, lost = 0, gaps = 0, bad = 0;
    while (c.cursor < N) {
        if (shm_ring_wait(&c, &w, SHM_DEADLINE_NONE) < 0)
            die("tap", "wait failed");
        struct sample s;
        int64_t tick;
        if (shm_ring_read(&c, &tick, &s, &lost) < 0)
            continue;
        int whole = s.n == (uint64_t)tick;
        for (int i = 0; i < 5; i++)
            whole &= s.w[i] == word(s.n, i);
        if (!whole || tick <= prev)
            bad++;
        gaps += (uint64_t)(tick - prev - 1);
        prev = tick;
        got++;
        if (got % 100000 == 0) {
            /* Slow on purpose: stand still until the producer has lapped us. */
            shm_ring_commit(&c);
            while (shm_ring_head(&r) < c.cursor + 2 * CAPACITY && shm_ring_head(&r) < N)
                usleep(200);
        }
    }
    gaps += N - 1 - (uint64_t)prev; /* lost at the very end */
    shm_ring_commit(&c);
    sh->tap_got = got;
    sh->tap_lost = lost;
    sh->tap_gaps = gaps;
    sh->tap_bad = bad;
    sh->tap_lost_in_segment = atomic_load(&c.rec->lost);
    _exit(0);
}

static pid_t spawn(void (*fn)(void), const char *rname, enum shm_wait_kind wk)
{
    fflush(stdout);
    pid_t p = fork();
    if (p == 0) {
        alarm(600);
        if (fn)
            fn();
        reader(rname, wk);
    }
    return p;
}

static int read_state(const char *name, struct reader_state *st)
{
    char kn[96];
    snprintf(kn, sizeof kn, "/hil.%s.ckpt.%s", inst, name);
    struct hb_err e;
    memset(st, 0, sizeof *st);
    /* As an observer: opening it as its owner would take the lock that c1 needs when
     * it is started again. */
    int64_t t;
    return shm_ckpt_peek(kn, sizeof *st, 1, st, &t, &e) == 1;
}

int main(void)
{
    const char *env = getenv("HIL_STRESS_N");
    if (env)
        N = strtoull(env, NULL, 10);
    snprintf(inst, sizeof inst, "stress-%d", (int)getpid());
    snprintf(ring_name, sizeof ring_name, "/hil.%s.ring", inst);
    sh = mmap(NULL, sizeof *sh, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0);

    struct shm_ring r;
    struct hb_err e;
    if (shm_ring_create(&r, ring_name, &(struct shm_ring_spec){sizeof(struct sample), CAPACITY},
                        &e) < 0) {
        fprintf(stderr, "%s\n", e.msg);
        return 2;
    }
    const char *names[3] = {"c0", "c1", "c2"};
    const enum shm_wait_kind kinds[3] = {SHM_WAIT_SPIN, SHM_WAIT_SPIN_FUTEX, SHM_WAIT_FUTEX};
    for (int i = 0; i < 3; i++)
        shm_ring_consumer_reserve(&r, names[i], SHM_RING_READER, &e);
    shm_ring_consumer_reserve(&r, "tap", SHM_RING_TAP, &e);

    int64_t t0 = hb_now_ns();
    pid_t readers[3];
    for (int i = 0; i < 3; i++)
        readers[i] = spawn(NULL, names[i], kinds[i]);
    pid_t ptap = spawn(tap, NULL, 0);
    pid_t pprod = spawn(producer, NULL, 0);

    /* Kill c1 each time it has made another N/12 of progress, at whatever point of
     * its loop it happens to be, and start it again. */
    int kills = 0, failed_child = 0;
    uint64_t last_kill_at = 0;
    int alive = 5;
    pid_t all[5] = {readers[0], readers[1], readers[2], ptap, pprod};
    while (alive > 0) {
        if (hb_now_ns() - t0 > 540e9) {
            fprintf(stderr, "timeout: killing everything\n");
            for (int i = 0; i < 5; i++)
                if (all[i] > 0)
                    kill(all[i], SIGKILL);
            failed_child = 1;
        }
        struct reader_state st;
        if (all[1] > 0 && read_state("c1", &st) && st.next < N &&
            st.next - last_kill_at >= N / 12) {
            kill(all[1], SIGKILL);
            waitpid(all[1], NULL, 0);
            kills++;
            last_kill_at = st.next;
            all[1] = spawn(NULL, "c1", kinds[1]);
        }
        int status;
        pid_t p = waitpid(-1, &status, WNOHANG);
        if (p > 0) {
            for (int i = 0; i < 5; i++)
                if (all[i] == p) {
                    all[i] = -1;
                    alive--;
                    if (!WIFEXITED(status) || WEXITSTATUS(status)) {
                        fprintf(stderr, "child %d (slot %d) failed: status 0x%x\n", (int)p, i,
                                status);
                        failed_child = 1;
                    }
                }
            continue;
        }
        usleep(500);
    }
    double secs = (hb_now_ns() - t0) / 1e9;

    CHECK_CASE("all processes finished cleanly") {
        CHECK(!failed_child, "a child failed (see above)");
        CHECK(sh->published == N, "producer published %llu of %llu",
              (unsigned long long)sh->published, (unsigned long long)N);
    }
    for (int i = 0; i < 3; i++)
        CHECK_CASE("reader %s (%s) saw every tick exactly once, in order, untorn", names[i],
                   shm_wait_name(kinds[i])) {
            struct reader_state st;
            CHECK(read_state(names[i], &st), "no state");
            CHECK(st.count == N && st.next == N && st.bad == 0,
                  "count %llu next %llu bad %llu", (unsigned long long)st.count,
                  (unsigned long long)st.next, (unsigned long long)st.bad);
            CHECK(st.resume_bad == 0, "%llu restarts did not resume from the saved cursor",
                  (unsigned long long)st.resume_bad);
            if (i == 1)
                printf("    c1: %llu processes, %llu samples handed out again after a kill "
                       "between the two commits\n",
                       (unsigned long long)st.starts, (unsigned long long)st.redelivered);
        }
    CHECK_CASE("reader c1 was killed with SIGKILL and restarted at least %d times", MIN_KILLS) {
        struct reader_state st;
        read_state("c1", &st);
        CHECK(kills >= MIN_KILLS && st.starts == (uint64_t)kills + 1, "kills %d starts %llu",
              kills, (unsigned long long)st.starts);
    }
    CHECK_CASE("the slow tap was overrun and lost exactly what it did not see") {
        CHECK(sh->tap_bad == 0, "tap saw %llu torn or out-of-order samples",
              (unsigned long long)sh->tap_bad);
        CHECK(sh->tap_lost > 0, "the tap was never overrun");
        CHECK(sh->tap_got + sh->tap_lost == sh->published,
              "got %llu + lost %llu != published %llu", (unsigned long long)sh->tap_got,
              (unsigned long long)sh->tap_lost, (unsigned long long)sh->published);
        CHECK(sh->tap_gaps == sh->tap_lost, "gaps in what it saw %llu, reported lost %llu",
              (unsigned long long)sh->tap_gaps, (unsigned long long)sh->tap_lost);
        CHECK(sh->tap_lost_in_segment == sh->tap_lost, "segment says lost %llu",
              (unsigned long long)sh->tap_lost_in_segment);
    }
    printf("    %llu samples in %.1f s (%.2f M/s), %d kills, tap got %llu lost %llu\n",
           (unsigned long long)N, secs, N / secs / 1e6, kills, (unsigned long long)sh->tap_got,
           (unsigned long long)sh->tap_lost);

    shm_ring_close(&r);
    shm_seg_unlink(ring_name);
    for (int i = 0; i < 3; i++) {
        char kn[96];
        snprintf(kn, sizeof kn, "/hil.%s.ckpt.%s", inst, names[i]);
        shm_seg_unlink(kn);
    }
    return check_done();
}
