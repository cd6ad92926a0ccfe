/* Multi-process lockstep clock stress: four participant processes run 10^6
 * ticks (HIL_STRESS_CLOCK_N overrides). Each checks, at every tick k it is given, that
 * every participant has finished k-1 and that nothing beyond k is released while it
 * has not finished k: no participant ever observes tick k+1 before all have finished
 * tick k. Then a participant is killed with SIGKILL, repeatedly: the supervisor's
 * status names it, dead, with its pid within 100 ms, the clock holds, and the
 * participant restarted under its name resumes the run. */
#include <errno.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "shm/clock.h"
#include "tests/check.h"

#define NPART 4
#define KILLS 5

struct result { /* one per participant, in anonymous shared memory */
    long ticks;
    long ran_ahead;      /* tick k given while someone had not finished k-1 */
    long released_ahead; /* released beyond k before this one finished k */
    int failed;          /* attach, join or wait failed */
};

static char name[64];
static struct result *res;
static const char *const PNAME[NPART] = {"p0", "p1", "p2", "p3"};

/* A participant: joins as PNAME[i], runs until the run ends. */
static pid_t participant(int i)
{
    pid_t p = fork();
    if (p)
        return p;
    struct shm_clock c;
    struct hb_err e;
    const struct shm_wait w = SHM_WAIT_DEFAULT;
    int me;
    int64_t done;
    if (shm_clock_attach(&c, name, &e) < 0 ||
        (done = shm_clock_join(&c, PNAME[i], &me, &e)) < -1) {
        res[i].failed = 1;
        _exit(3);
    }
    struct result r = res[i];
    for (int64_t k = done + 1;; k++) {
        int rc = shm_clock_wait(&c, me, k, &w, SHM_DEADLINE_NONE);
        if (rc == -ECANCELED)
            break;
        if (rc < 0) {
            r.failed = 1;
            break;
        }
        for (int j = 0; j < SHM_CLOCK_MAX_PARTS; j++) {
            struct shm_clock_part *q = &c.h->parts[j];
            if (atomic_load(&q->state) != 0 && atomic_load(&q->done) < k - 1)
                r.ran_ahead++;
        }
        if (shm_clock_released(&c) > k)
            r.released_ahead++;
        r.ticks++;
        /* Publish the counts before finishing the tick: a kill after done() loses
         * nothing the supervisor reads. */
        res[i] = r;
        shm_clock_done(&c, me, k);
    }
    res[i] = r;
    _exit(r.failed ? 4 : 0);
}

static void mk(struct shm_clock *c, int64_t end)
{
    struct hb_err e;
    shm_seg_unlink(name);
    if (shm_clock_create(
            c, name, &(struct shm_clock_spec){SHM_CLOCK_LOCKSTEP, 10000, 80000, end, 1}, &e) < 0) {
        fprintf(stderr, "%s\n", e.msg);
        exit(2);
    }
    for (int i = 0; i < NPART; i++)
        if (shm_clock_reserve(c, PNAME[i], &e) < 0) {
            fprintf(stderr, "%s\n", e.msg);
            exit(2);
        }
}

int main(void)
{
    snprintf(name, sizeof name, "/hil.stress-clock-%d.clock", (int)getpid());
    res = mmap(NULL, NPART * sizeof *res, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS,
               -1, 0);
    if (res == MAP_FAILED)
        return 2;
    const char *env = getenv("HIL_STRESS_CLOCK_N");
    int64_t N = env ? atoll(env) : 1000000;

    CHECK_CASE("lockstep, %d processes, %lld ticks: nobody sees tick k+1 before all finished k",
               NPART, (long long)N)
    {
        struct shm_clock c;
        mk(&c, N);
        memset(res, 0, NPART * sizeof *res);
        pid_t pid[NPART];
        for (int i = 0; i < NPART; i++)
            pid[i] = participant(i);
        int64_t t0 = hb_now_ns();
        shm_clock_start(&c, t0);
        for (int i = 0; i < NPART; i++) {
            int st;
            waitpid(pid[i], &st, 0);
            CHECK(WIFEXITED(st) && WEXITSTATUS(st) == 0, "%s exit status %d", PNAME[i], st);
        }
        double s = (hb_now_ns() - t0) / 1e9;
        for (int i = 0; i < NPART; i++)
            CHECK(res[i].ticks == N && res[i].ran_ahead == 0 && res[i].released_ahead == 0 &&
                      !res[i].failed,
                  "%s: %ld ticks, %ld given ahead of another, %ld released ahead, failed %d",
                  PNAME[i], res[i].ticks, res[i].ran_ahead, res[i].released_ahead,
                  res[i].failed);
        CHECK(shm_clock_released(&c) == N - 1, "released %lld",
              (long long)shm_clock_released(&c));
        printf("    %lld ticks x %d processes in %.1f s (%.1f us a tick)\n", (long long)N,
               NPART, s, s * 1e6 / (double)N);
        shm_clock_close(&c);
        shm_seg_unlink(name);
    }

    CHECK_CASE("a participant killed with SIGKILL is named, dead, with its pid within 100 ms "
               "(%d kills); restarted, it resumes",
               KILLS)
    {
        struct shm_clock c;
        mk(&c, INT64_MAX);
        memset(res, 0, NPART * sizeof *res);
        pid_t pid[NPART];
        for (int i = 0; i < NPART; i++)
            pid[i] = participant(i);
        shm_clock_start(&c, hb_now_ns());
        int64_t worst = 0;
        for (int kill_no = 0; kill_no < KILLS; kill_no++) {
            int v = 1 + kill_no % (NPART - 1); /* p1, p2, p3, p1, ... */
            hb_sleep_ns(100000000);
            int64_t before = shm_clock_released(&c);
            kill(pid[v], SIGKILL);
            int64_t t_kill = hb_now_ns(), t_seen = 0;
            char buf[1024] = "", want[64];
            snprintf(want, sizeof want, "%s (pid %d) is dead", PNAME[v], (int)pid[v]);
            while (hb_now_ns() - t_kill < 1000000000) {
                if (shm_clock_describe_holdup(&c, 200000000, buf, sizeof buf) >= 1 &&
                    strstr(buf, want)) {
                    t_seen = hb_now_ns();
                    break;
                }
                hb_sleep_ns(1000000);
            }
            CHECK(t_seen && t_seen - t_kill <= 100000000, "kill %d of %s: %s after %.1f ms",
                  kill_no, PNAME[v], t_seen ? "named" : "not named", (t_seen - t_kill) / 1e6);
            if (t_seen - t_kill > worst)
                worst = t_seen - t_kill;
            /* The clock holds while it is dead: never past the tick after the last one
             * it finished (it may have finished the released tick just before it
             * died; then the others finish it too and the next one is held). */
            int64_t last = atomic_load(&c.h->parts[v].done), held = -1, past = 0;
            for (int64_t t0 = hb_now_ns(); hb_now_ns() - t0 < 50000000;) {
                held = shm_clock_released(&c);
                past += held > last + 1;
                hb_sleep_ns(1000000);
            }
            CHECK(past == 0 && held == last + 1 && held >= before,
                  "%s dead after tick %lld: released %lld (%lld polls past it)", PNAME[v],
                  (long long)last, (long long)held, (long long)past);
            waitpid(pid[v], NULL, 0);
            pid[v] = participant(v);
            int64_t t0 = hb_now_ns();
            while (shm_clock_released(&c) < held + 100 && hb_now_ns() - t0 < 2000000000)
                hb_sleep_ns(1000000);
            CHECK(shm_clock_released(&c) >= held + 100, "no progress after restarting %s",
                  PNAME[v]);
        }
        shm_clock_stop(&c);
        for (int i = 0; i < NPART; i++) {
            int st;
            waitpid(pid[i], &st, 0);
            CHECK(WIFEXITED(st) && WEXITSTATUS(st) == 0, "%s exit status %d", PNAME[i], st);
            CHECK(res[i].ran_ahead == 0 && res[i].released_ahead == 0 && !res[i].failed,
                  "%s: %ld given ahead, %ld released ahead, failed %d", PNAME[i],
                  res[i].ran_ahead, res[i].released_ahead, res[i].failed);
        }
        printf("    worst time from SIGKILL to the dead participant named: %.2f ms\n",
               worst / 1e6);
        shm_clock_close(&c);
        shm_seg_unlink(name);
    }
    return check_done();
}
