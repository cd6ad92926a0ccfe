/* perf_ring: one ring hop between two processes on different cores, with
 * the baselines measured in the same run on the same machine:
 *   raw   a shared cache line, both sides spinning: the machine's physical limit
 *   ring  shm_ring_publish -> shm_ring_wait (spin) + shm_ring_read + shm_ring_commit
 *   pipe  write(2) -> read(2) on a pipe, the reader blocked in the kernel
 *   unix  send(2) -> recv(2) on an AF_UNIX datagram socket pair
 *   lcm   lcm_publish -> lcm_handle over udpm://239.255.76.67:7667?ttl=0 (loopback)
 *
 * Latency is one way: the sender stamps CLOCK_MONOTONIC into the message, the receiver
 * reads the clock as soon as it has the message (the same clock on both cores; its
 * cost, clock_read_ns, is in every figure). The receiver then answers on the same kind
 * of channel and the sender waits for the answer before the next message, so no
 * message ever queues behind another. Each transport is measured in ROUNDS rounds,
 * interleaved, and the samples of all rounds pooled, so a noisy minute of the shared
 * machine falls on all of them alike. Throughput: the producer publishes THRU_N
 * samples as fast as the reader takes them (the reader commits every one, as the
 * daemons do), ring and pipe.
 *
 * Writes argv[1]/ring.json and prints it with the ratios against the targets
 * (ring p50 within 1.5x of raw, at least 10x below the pipe and 30x below LCM). */
#include <errno.h>
#include <lcm/lcm.h>
#include <math.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include "perf/jsonout.h"
#include "perf/stats.h"
#include "common/timeutil.h"
#include "shm/ring.h"

#define ROUNDS 3
#define PAYLOAD 48
#define THRU_N 4000000
#define LCM_URL "udpm://239.255.76.67:7667?ttl=0"

struct msg {
    int64_t t_send;
    uint64_t n;
    uint64_t pad[(PAYLOAD - 16) / 8];
};
_Static_assert(sizeof(struct msg) == PAYLOAD, "payload size");

/* What the two processes share (anonymous, MAP_SHARED, set up before fork). */
struct shared {
    _Alignas(64) _Atomic uint64_t ping_seq; /* raw: sample n is ready when == n + 1 */
    int64_t ping_t;
    _Alignas(64) _Atomic uint64_t pong_seq;
    _Alignas(64) _Atomic int ready; /* the receiver is set up */
    int64_t thru_end_ns;
    uint64_t thru_got, thru_bad;
    int64_t lat[]; /* one-way latency of sample n, -1 where lost */
};

static struct shared *sh;
static int ncpu;

static void pin(int cpu)
{
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(cpu % ncpu, &set);
    sched_setaffinity(0, sizeof set, &set);
}

static void die(const char *what)
{
    fprintf(stderr, "perf_ring: %s: %s\n", what, strerror(errno));
    _exit(2);
}

/* One transport: its channels, made before fork (open) and in each process after it
 * (attach, side 0 the sender, 1 the receiver; NULL: nothing to do). send/recv move
 * one message from this side to the other; recv returns 0, or -1 when nothing came
 * in time (LCM only). */
struct transport {
    const char *name;
    uint64_t samples; /* per round */
    void (*open)(void);
    void (*attach)(int side);
    void (*send)(int side, const struct msg *m);
    int (*recv)(int side, struct msg *m);
    void (*close)(void);
};

/* raw: one cache line each way, spinning. */
static void raw_open(void)
{
    atomic_store(&sh->ping_seq, 0);
    atomic_store(&sh->pong_seq, 0);
}
static void raw_send(int side, const struct msg *m)
{
    if (side == 0) {
        sh->ping_t = m->t_send;
        atomic_store_explicit(&sh->ping_seq, m->n + 1, memory_order_release);
    } else {
        atomic_store_explicit(&sh->pong_seq, m->n + 1, memory_order_release);
    }
}
static uint64_t raw_next[2];
static int raw_recv(int side, struct msg *m)
{
    _Atomic uint64_t *w = side == 1 ? &sh->ping_seq : &sh->pong_seq;
    uint64_t want = ++raw_next[side];
    while (atomic_load_explicit(w, memory_order_acquire) != want)
        shm_cpu_relax();
    m->n = want - 1;
    m->t_send = side == 1 ? sh->ping_t : 0;
    return 0;
}
static void raw_close(void)
{
    raw_next[0] = raw_next[1] = 0;
}

/* ring: a ring each way, one reader each, spin waits. */
static char ring_name[2][64];
static struct shm_ring rings[2];
static struct shm_ring_consumer rcons;
static const struct shm_wait spin = {SHM_WAIT_SPIN, 0, NULL};
static void ring_open(void)
{
    struct hb_err e;
    for (int i = 0; i < 2; i++) {
        snprintf(ring_name[i], sizeof ring_name[i], "/hil.benchring-%d.%s", (int)getpid(),
                 i ? "pong" : "ping");
        if (shm_ring_create(&rings[i], ring_name[i], &(struct shm_ring_spec){PAYLOAD, 1024},
                            &e) < 0 ||
            shm_ring_consumer_reserve(&rings[i], "rx", SHM_RING_READER, &e) < 0) {
            fprintf(stderr, "perf_ring: %s\n", e.msg);
            exit(2);
        }
    }
}
static void ring_attach(int side)
{
    struct hb_err e;
    /* side 0 produces ping (ring 0) and reads pong (ring 1); side 1 the other way. */
    if (shm_ring_producer_claim(&rings[side], &e) < 0 ||
        shm_ring_consumer_open(&rcons, &rings[1 - side], "rx", SHM_RING_READER, &e) < 0) {
        fprintf(stderr, "perf_ring: %s\n", e.msg);
        _exit(2);
    }
}
static void ring_send(int side, const struct msg *m)
{
    if (shm_ring_publish(&rings[side], (int64_t)m->n, m, &spin, SHM_DEADLINE_NONE) < 0)
        die("shm_ring_publish");
}
static int ring_recv(int side, struct msg *m)
{
    (void)side;
    int64_t tick;
    while (shm_ring_read(&rcons, &tick, m, NULL) < 0)
        shm_ring_wait(&rcons, &spin, SHM_DEADLINE_NONE);
    shm_ring_commit(&rcons);
    return 0;
}
static void ring_close(void)
{
    for (int i = 0; i < 2; i++) {
        shm_ring_close(&rings[i]);
        shm_seg_unlink(ring_name[i]);
    }
}

/* pipe: a pipe each way. */
static int pfd[2][2];
static void pipe_open(void)
{
    if (pipe(pfd[0]) < 0 || pipe(pfd[1]) < 0)
        die("pipe");
}
static void pipe_send(int side, const struct msg *m)
{
    if (write(pfd[side][1], m, sizeof *m) != (ssize_t)sizeof *m)
        die("write");
}
static int pipe_recv(int side, struct msg *m)
{
    size_t got = 0;
    while (got < sizeof *m) {
        ssize_t r = read(pfd[1 - side][0], (char *)m + got, sizeof *m - got);
        if (r <= 0)
            die("read");
        got += (size_t)r;
    }
    return 0;
}
static void pipe_close(void)
{
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 2; j++)
            close(pfd[i][j]);
}

/* unix: one datagram socket pair, both directions. */
static int ufd[2];
static void unix_open(void)
{
    if (socketpair(AF_UNIX, SOCK_DGRAM, 0, ufd) < 0)
        die("socketpair");
}
static void unix_send(int side, const struct msg *m)
{
    if (send(ufd[side], m, sizeof *m, 0) != (ssize_t)sizeof *m)
        die("send");
}
static int unix_recv(int side, struct msg *m)
{
    if (recv(ufd[side], m, sizeof *m, 0) != (ssize_t)sizeof *m)
        die("recv");
    return 0;
}
static void unix_close(void)
{
    close(ufd[0]);
    close(ufd[1]);
}

/* lcm: a channel each way on UDP multicast; a message lost is sent again (counted). */
static lcm_t *lc;
static char lch[2][64];
static struct msg lmsg;
static int lgot;
static void on_lcm(const lcm_recv_buf_t *rb, const char *ch, void *u)
{
    (void)ch;
    (void)u;
    if (rb->data_size == sizeof lmsg) {
        memcpy(&lmsg, rb->data, sizeof lmsg);
        lgot = 1;
    }
}
static void lcm_open_(void)
{
    for (int i = 0; i < 2; i++)
        snprintf(lch[i], sizeof lch[i], "BENCHRING_%d_%s", (int)getpid(), i ? "PONG" : "PING");
}
static void lcm_attach(int side)
{
    lc = lcm_create(LCM_URL);
    if (!lc || !lcm_subscribe(lc, lch[1 - side], on_lcm, NULL)) {
        fprintf(stderr, "perf_ring: cannot open LCM on %s\n", LCM_URL);
        _exit(2);
    }
}
static void lcm_send(int side, const struct msg *m)
{
    lcm_publish(lc, lch[side], m, sizeof *m);
}
static int lcm_recv(int side, struct msg *m)
{
    (void)side;
    int64_t give_up = hb_now_ns() + 200000000;
    for (;;) {
        lgot = 0;
        if (lcm_handle_timeout(lc, 50) < 0)
            die("lcm_handle_timeout");
        if (lgot && (side == 1 || lmsg.n == m->n)) {
            *m = lmsg;
            return 0;
        }
        if (hb_now_ns() > give_up)
            return -1;
    }
}

static const struct transport T[] = {
    {"raw", 100000, raw_open, NULL, raw_send, raw_recv, raw_close},
    {"ring", 100000, ring_open, ring_attach, ring_send, ring_recv, ring_close},
    {"pipe", 30000, pipe_open, NULL, pipe_send, pipe_recv, pipe_close},
    {"unix", 30000, unix_open, NULL, unix_send, unix_recv, unix_close},
    {"lcm", 10000, lcm_open_, lcm_attach, lcm_send, lcm_recv, NULL},
};
enum { NT = sizeof T / sizeof T[0], WARM = 1000 };

/* One round of transport t: samples + WARM ping-pongs; the receiver's latencies land in
 * sh->lat. Returns the number of messages the sender had to send again (LCM). */
static uint64_t one_round(const struct transport *t)
{
    uint64_t n_all = t->samples + WARM, resent = 0;
    for (uint64_t i = 0; i < n_all; i++)
        sh->lat[i] = -1;
    atomic_store(&sh->ready, 0);
    t->open();
    pid_t pid = fork();
    if (pid < 0)
        die("fork");
    if (pid == 0) {
        pin(1);
        if (t->attach)
            t->attach(1);
        atomic_store(&sh->ready, 1);
        struct msg m;
        for (;;) {
            if (t->recv(1, &m) < 0)
                continue;
            int64_t now = hb_now_ns();
            if (m.n >= n_all)
                break;
            if (sh->lat[m.n] < 0)
                sh->lat[m.n] = now - m.t_send;
            t->send(1, &m);
        }
        _exit(0);
    }
    pin(0);
    if (t->attach)
        t->attach(0);
    while (!atomic_load(&sh->ready))
        sched_yield();
    struct msg m = {0};
    for (uint64_t i = 0; i < n_all; i++) {
        for (;;) {
            m.n = i;
            m.t_send = hb_now_ns();
            t->send(0, &m);
            struct msg r = m;
            if (t->recv(0, &r) == 0)
                break;
            resent++; /* lost one way or the other: again (only the first arrival counts) */
        }
    }
    /* The stop message (n == n_all), again until the receiver has gone (LCM may lose
     * it; the other channels take the extra copies without harm). */
    int st;
    m.n = n_all;
    for (;;) {
        t->send(0, &m);
        pid_t w = waitpid(pid, &st, WNOHANG);
        if (w == pid)
            break;
        if (w < 0)
            die("waitpid");
        hb_sleep_ns(20000000);
    }
    if (!WIFEXITED(st) || WEXITSTATUS(st) != 0) {
        fprintf(stderr, "perf_ring: %s receiver failed\n", t->name);
        exit(2);
    }
    if (t->close)
        t->close();
    if (lc) {
        lcm_destroy(lc);
        lc = NULL;
    }
    return resent;
}

/* Throughput: THRU_N samples, ring (spin both sides) or pipe. Returns messages/s. */
static double throughput(int use_ring)
{
    struct msg m = {0};
    if (use_ring)
        ring_open();
    else
        pipe_open();
    sh->thru_got = sh->thru_bad = 0;
    atomic_store(&sh->ready, 0);
    pid_t pid = fork();
    if (pid < 0)
        die("fork");
    if (pid == 0) {
        pin(1);
        struct hb_err e;
        if (use_ring &&
            shm_ring_consumer_open(&rcons, &rings[0], "rx", SHM_RING_READER, &e) < 0) {
            fprintf(stderr, "perf_ring: %s\n", e.msg);
            _exit(2);
        }
        atomic_store(&sh->ready, 1);
        for (uint64_t i = 0; i < THRU_N; i++) {
            if (use_ring)
                ring_recv(1, &m);
            else
                pipe_recv(1, &m);
            sh->thru_bad += m.n != i;
        }
        sh->thru_end_ns = hb_now_ns();
        sh->thru_got = THRU_N;
        _exit(0);
    }
    pin(0);
    struct hb_err e;
    if (use_ring && shm_ring_producer_claim(&rings[0], &e) < 0) {
        fprintf(stderr, "perf_ring: %s\n", e.msg);
        exit(2);
    }
    while (!atomic_load(&sh->ready))
        sched_yield();
    int64_t t0 = hb_now_ns();
    for (uint64_t i = 0; i < THRU_N; i++) {
        m.n = i;
        if (use_ring)
            ring_send(0, &m);
        else
            pipe_send(0, &m);
    }
    int st;
    waitpid(pid, &st, 0);
    if (use_ring)
        ring_close();
    else
        pipe_close();
    if (!WIFEXITED(st) || WEXITSTATUS(st) != 0 || sh->thru_got != THRU_N || sh->thru_bad) {
        fprintf(stderr, "perf_ring: throughput reader failed (%llu bad)\n",
                (unsigned long long)sh->thru_bad);
        exit(2);
    }
    return THRU_N / ((sh->thru_end_ns - t0) / 1e9);
}

int main(int argc, char **argv)
{
    const char *dir = argc > 1 ? argv[1] : "build/bench";
    ncpu = (int)sysconf(_SC_NPROCESSORS_ONLN);
    if (ncpu < 1)
        ncpu = 1;
    uint64_t most = 0;
    for (int t = 0; t < NT; t++)
        most = T[t].samples + WARM > most ? T[t].samples + WARM : most;
    sh = mmap(NULL, sizeof *sh + most * sizeof(int64_t), PROT_READ | PROT_WRITE,
              MAP_SHARED | MAP_ANONYMOUS, -1, 0);
    if (sh == MAP_FAILED)
        die("mmap");

    /* The clock's own cost, in every latency. */
    int64_t c0 = hb_now_ns(), c1 = c0;
    for (int i = 0; i < 1000000; i++)
        c1 = hb_now_ns();
    double clock_ns = (double)(c1 - c0) / 1e6;

    static int64_t *pool[NT];
    size_t npool[NT] = {0};
    uint64_t resent[NT] = {0};
    for (int t = 0; t < NT; t++)
        if (!(pool[t] = malloc(ROUNDS * T[t].samples * sizeof(int64_t))))
            die("malloc");
    for (int round = 0; round < ROUNDS; round++)
        for (int t = 0; t < NT; t++) {
            resent[t] += one_round(&T[t]);
            for (uint64_t i = WARM; i < T[t].samples + WARM; i++)
                if (sh->lat[i] >= 0)
                    pool[t][npool[t]++] = sh->lat[i];
        }
    double p[NT][4];
    for (int t = 0; t < NT; t++) {
        if (npool[t] == 0) {
            fprintf(stderr, "perf_ring: no %s samples\n", T[t].name);
            return 1;
        }
        bench_sort_i64(pool[t], npool[t]);
        p[t][0] = bench_pct_i64(pool[t], npool[t], 0.5);
        p[t][1] = bench_pct_i64(pool[t], npool[t], 0.99);
        p[t][2] = bench_pct_i64(pool[t], npool[t], 0.999);
        p[t][3] = (double)pool[t][npool[t] - 1];
    }
    double ring_tp = 0, pipe_tp = 0;
    for (int round = 0; round < ROUNDS; round++) {
        double r = throughput(1), q = throughput(0);
        ring_tp = r > ring_tp ? r : ring_tp;
        pipe_tp = q > pipe_tp ? q : pipe_tp;
    }

    enum { RAW, RING, PIPE, UNIX_, LCM };
    double over_raw = p[RING][0] / p[RAW][0], pipe_x = p[PIPE][0] / p[RING][0],
           unix_x = p[UNIX_][0] / p[RING][0], lcm_x = p[LCM][0] / p[RING][0];
    char path[300];
    snprintf(path, sizeof path, "%s/ring.json", dir);
    json_t *o = json_object();
    for (int t = 0; t < NT; t++) {
        static const char *const sfx[] = {"p50_ns", "p99_ns", "p99_9_ns", "max_ns"};
        char k[64];
        for (int q = 0; q < 4; q++) {
            snprintf(k, sizeof k, "%s_%s", T[t].name, sfx[q]);
            bench_json_num(o, k, p[t][q]);
        }
        snprintf(k, sizeof k, "%s_samples", T[t].name);
        json_object_set_new(o, k, json_integer((json_int_t)npool[t]));
    }
    json_object_set_new(o, "lcm_resent", json_integer((json_int_t)resent[LCM]));
    bench_json_num(o, "ring_msgs_per_s", ring_tp);
    bench_json_num(o, "pipe_msgs_per_s", pipe_tp);
    bench_json_num(o, "ring_over_pipe_msgs_per_s", ring_tp / pipe_tp);
    bench_json_num(o, "ring_over_raw_p50", over_raw);
    bench_json_num(o, "pipe_over_ring_p50", pipe_x);
    bench_json_num(o, "unix_over_ring_p50", unix_x);
    bench_json_num(o, "lcm_over_ring_p50", lcm_x);
    json_object_set_new(o, "target_ring_within_1_5x_raw_met", json_boolean(over_raw <= 1.5));
    json_object_set_new(o, "target_10x_below_pipe_met", json_boolean(pipe_x >= 10));
    json_object_set_new(o, "target_30x_below_lcm_met", json_boolean(lcm_x >= 30));
    bench_json_num(o, "clock_read_ns", clock_ns);
    json_object_set_new(o, "payload_bytes", json_integer(PAYLOAD));
    json_object_set_new(o, "cpus", json_integer(ncpu));
    char method[400];
    snprintf(
        method, sizeof method,
        "one-way latency stamped with CLOCK_MONOTONIC, sender on cpu 0 waits for the answer "
        "before the next message, receiver on cpu %d; %d rounds interleaved, pooled; "
        "throughput: %d samples, the reader committing each, best of %d",
        1 % ncpu, ROUNDS, THRU_N, ROUNDS);
    json_object_set_new(o, "method", json_string(method));
    if (bench_json_write(o, path) < 0) {
        fprintf(stderr, "perf_ring: cannot write %s: %s\n", path, strerror(errno));
        return 1;
    }
    printf("bench: ring hop p50 %.0f ns (%.2fx the raw cache line's %.0f ns), pipe %.1fx, "
           "unix %.1fx, LCM %.1fx slower; %.1f M msgs/s (%.1fx a pipe)\n",
           p[RING][0], over_raw, p[RAW][0], pipe_x, unix_x, lcm_x, ring_tp / 1e6,
           ring_tp / pipe_tp);
    return 0;
}
