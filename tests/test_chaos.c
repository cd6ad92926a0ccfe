/* hil run under a storm of signals (--chaos, hil/chaos.h) and a stopped logd, against
 * an undisturbed run of the same scenario: every data message of run.lcm (the bench
 * record, cmd, drive, state, fb, ctrl) must be the same, message by message, read with
 * LCM's own log reader. Also: the run ends with rc 0, every restart is an event in the
 * log, logd ending with rc 0 before the end (SIGTERM) is restarted, not taken for
 * finished, and the supervisor names a stopped logd as what holds the bench.
 *
 * CHAOS_EVENTS (default 20) and CHAOS_SEED (default fixed, for make test) choose the
 * storm; make chaos runs a long one with a seed of the clock. A failure prints the
 * seed, which replays the storm: hil run ... --chaos N --chaos-seed S. */
#include <errno.h>
#include <inttypes.h>
#include <lcm/eventlog.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "hil/chaos.h"
#include "msg/flags.h"
#include "msg/msg.h"
#include "tests/check.h"
#include "harness/json.h"
#include "tests/msgcmp.h"
#include "harness/proc.h"

static char inst[64], base[160], hil[300];
static char log_[1 << 16];

/* Every event of path with LCM's reader, decoded by channel: data messages into per-
 * channel arrays, HIL_EV_RESTART events counted. Returns 0, or -1 with why. */
struct rec {
    void *data[HIL_MSG_N];
    size_t n[HIL_MSG_N], cap[HIL_MSG_N];
    long restarts;
};

static int read_rec(const char *path, struct rec *r, char *why, size_t len)
{
    memset(r, 0, sizeof *r);
    lcm_eventlog_t *l = lcm_eventlog_create(path, "r");
    if (!l) {
        snprintf(why, len, "%s: %s", path, strerror(errno));
        return -1;
    }
    lcm_eventlog_event_t *ev;
    while ((ev = lcm_eventlog_read_next_event(l))) {
        const struct hil_msg_type *t = hil_msg_by_channel(ev->channel);
        if (t) {
            int k = (int)(t - hil_msg_types);
            if (r->n[k] == r->cap[k]) {
                r->cap[k] = r->cap[k] ? 2 * r->cap[k] : 4096;
                r->data[k] = realloc(r->data[k], r->cap[k] * t->size);
            }
            char *m = (char *)r->data[k] + r->n[k] * t->size;
            if (t->decode(ev->data, (int)ev->datalen, m) == 0) {
                r->n[k]++;
                if (k == HIL_MSG_EVENT && ((hil_event_t *)m)->code == HIL_EV_RESTART)
                    r->restarts++;
            }
        }
        lcm_eventlog_free_event(ev);
    }
    lcm_eventlog_destroy(l);
    return 0;
}

static void free_rec(struct rec *r)
{
    for (int k = 0; k < HIL_MSG_N; k++)
        free(r->data[k]);
}

/* The data messages of a and b equal one by one; the first difference in why. */
static int same_data(const struct rec *a, const struct rec *b, char *why, size_t len)
{
    for (int k = 0; k < HIL_MSG_N; k++) {
        if (k == HIL_MSG_EVENT)
            continue;
        if (a->n[k] != b->n[k] || !a->n[k]) {
            snprintf(why, len, "%s: %zu and %zu messages", hil_msg_types[k].channel, a->n[k],
                     b->n[k]);
            return 0;
        }
        size_t sz = hil_msg_types[k].size;
        for (size_t i = 0; i < a->n[k]; i++)
            if (!msg_equal(k, (char *)a->data[k] + i * sz, (char *)b->data[k] + i * sz)) {
                snprintf(why, len, "%s: message %zu differs", hil_msg_types[k].channel, i);
                return 0;
            }
    }
    return 1;
}

static const char *path_of(const char *name, const char *file)
{
    static char b[4][400];
    static int i;
    char *p = b[i++ % 4];
    snprintf(p, 400, "%s/%s/%s", base, name, file);
    return p;
}

static const char *dir(const char *name)
{
    static char b[4][300];
    static int i;
    char *p = b[i++ % 4];
    snprintf(p, 300, "%s/%s", base, name);
    return p;
}

/* Starts hil run of the default scenario with the --set dur into dir(name), its output
 * going to base/name.log (lp, 400 bytes), cleared first; returns hil's pid. */
static pid_t start_run(const char *name, char *dur, char *lp)
{
    snprintf(lp, 400, "%s/%s.log", base, name);
    unlink(lp);
    char *argv[] = {hil, "run", "scenarios/default.ini", "--out", (char *)dir(name),
                    "--instance", inst, "--set", dur, NULL};
    return proc_start(argv, lp);
}

/* The pid of hil's (p) child name, waiting 1 s at most for it to start; <= 0 if none. */
static pid_t child_of(pid_t p, const char *name)
{
    pid_t c = -1;
    for (int i = 0; i < 500 && c <= 0; i++, usleep(2000))
        c = proc_child(p, name);
    return c;
}

/* Sends sig to hil's (p) child name once that has run for wait_us; its pid (checked that
 * there is one). */
static pid_t signal_child(pid_t p, const char *name, int wait_us, int sig)
{
    pid_t c = child_of(p, name);
    usleep(wait_us);
    CHECK(c > 0 && kill(c, sig) == 0, "no %s under hil", name);
    return c;
}

/* Waits (300 s at most) for hil (p) to end: its exit status, its log lp in log_. */
static int ended(pid_t p, const char *lp)
{
    int st = proc_wait(p, 300);
    proc_slurp(lp, log_, sizeof log_);
    return st;
}

/* Checks that the run name's data equal ref's; read_rec's result (why says what went
 * wrong when it is not 0). */
static int same_as(const struct rec *ref, const char *name, char *why, size_t len)
{
    struct rec r;
    int rc = read_rec(path_of(name, "run.lcm"), &r, why, len);
    if (rc == 0) {
        CHECK(same_data(ref, &r, why, len), "%s", why);
        free_rec(&r);
    }
    return rc;
}

int main(void)
{
    snprintf(inst, sizeof inst, "tchaos%d", (int)getpid());
    snprintf(base, sizeof base, "/tmp/hil-%s", inst);
    proc_bin("hil", hil, sizeof hil);
    const char *ev_env = getenv("CHAOS_EVENTS"), *seed_env = getenv("CHAOS_SEED"),
               *dur_env = getenv("CHAOS_DURATION_S");
    int events = ev_env ? atoi(ev_env) : 20;
    char seed[32], dur[48];
    snprintf(seed, sizeof seed, "%s", seed_env ? seed_env : "20261223");
    snprintf(dur, sizeof dur, "bench.duration_s=%s", dur_env ? dur_env : "5");
    char why[400];

    CHECK_CASE("the plan is a function of the seed: the same events again, in tick order, "
               "within the run") {
        struct chaos a, b;
        CHECK(chaos_plan(&a, 42, 200, 55000, 5) == 0 && chaos_plan(&b, 42, 200, 55000, 5) == 0,
              "plan");
        bool same = true, order = true, inside = true;
        int kinds[3] = {0};
        for (int i = 0; i < 200; i++) {
            same &= a.ev[i].tick == b.ev[i].tick && a.ev[i].target == b.ev[i].target &&
                    a.ev[i].action == b.ev[i].action && a.ev[i].stop_ms == b.ev[i].stop_ms;
            order &= i == 0 || a.ev[i].tick >= a.ev[i - 1].tick;
            inside &= a.ev[i].tick >= 1 && a.ev[i].tick <= 54998 && a.ev[i].target >= 0 &&
                      a.ev[i].target < 5 && a.ev[i].stop_ms >= 1 && a.ev[i].stop_ms <= 300;
            kinds[a.ev[i].action]++;
        }
        CHECK(same && order && inside, "same %d, in order %d, inside %d", same, order, inside);
        CHECK(kinds[0] > 50 && kinds[1] > 20 && kinds[2] > 30, "kill %d term %d stop %d",
              kinds[0], kinds[1], kinds[2]);
        struct chaos c;
        CHECK(chaos_plan(&c, 43, 200, 55000, 5) == 0 && c.ev[0].tick != a.ev[0].tick,
              "another seed, the same plan");
        CHECK(chaos_plan(&c, 1, 5, 2, 5) == -EINVAL, "a run of 2 ticks took 5 events");
        chaos_free(&a);
        chaos_free(&b);
        chaos_free(&c);
    }

    /* The reference: the same scenario, undisturbed. */
    int st = proc_hil_run("scenarios/default.ini", dir("calm"), inst,
                          (const char *[]){"--set", dur, "--quiet", NULL}, log_, sizeof log_, 300);
    struct rec calm;
    bool have_calm = st == 0 && read_rec(path_of("calm", "run.lcm"), &calm, why, sizeof why) == 0;

    CHECK_CASE("--chaos: a storm of SIGKILL, SIGTERM and SIGSTOP/SIGCONT on every daemon, logd "
               "included: rc 0, every restart an event, the data of an undisturbed run") {
        CHECK(have_calm, "the undisturbed run: exit %d: %s\n%s", st, why, log_);
        char n[16];
        snprintf(n, sizeof n, "%d", events);
        int64_t t0 = hb_now_ns();
        int cst = proc_hil_run("scenarios/default.ini", dir("storm"), inst,
                               (const char *[]){"--set", dur, "--chaos", n, "--chaos-seed", seed,
                                                NULL},
                               log_, sizeof log_, 1800);
        double wall = (hb_now_ns() - t0) / 1e9;
        const char *sum = path_of("storm", "summary.json");
        double kills = json_num(sum, "chaos.kills"), terms = json_num(sum, "chaos.terms"),
               stops = json_num(sum, "chaos.stops"), skipped = json_num(sum, "chaos.skipped");
        printf("# seed %s: %d events, %g SIGKILL, %g SIGTERM, %g SIGSTOP, %g skipped, %.1f s\n",
               seed, events, kills, terms, stops, skipped, wall);
        size_t ll = strlen(log_); /* a long storm's report: its end says why */
        CHECK(cst == 0, "seed %s: exit %d:\n%s%s", seed, cst, ll > 6000 ? "...\n" : "",
              log_ + (ll > 6000 ? ll - 6000 : 0));
        CHECK(kills + terms + stops + skipped == events && kills + terms + stops >= events * 0.8,
              "seed %s: %g + %g + %g carried out, %g skipped of %d", seed, kills, terms, stops,
              skipped, events);
        struct rec storm;
        if (have_calm && read_rec(path_of("storm", "run.lcm"), &storm, why, sizeof why) == 0) {
            CHECK(same_data(&calm, &storm, why, sizeof why), "seed %s: %s", seed, why);
            /* The supervisor's own lines against the log's events and what the storm hit. */
            long said = 0;
            for (const char *q = log_; (q = strstr(q, "; restarted as pid")); q++)
                said++;
            double victims = json_num(sum, "chaos.victims");
            CHECK(storm.restarts == said && said == (long)victims,
                  "seed %s: %ld restart events in run.lcm, %ld restarts said by hil, %g "
                  "processes ended by the storm",
                  seed, storm.restarts, said, victims);
            free_rec(&storm);
        } else {
            CHECK(0, "seed %s: %s", seed, why);
        }
    }

    CHECK_CASE("logd ended by SIGTERM mid-run (it exits 0) is restarted, not taken for "
               "finished: the log is whole") {
        char lp[400];
        pid_t p = start_run("term", dur, lp);
        signal_child(p, "logd", 300000, SIGTERM);
        int tst = ended(p, lp);
        CHECK(tst == 0 && strstr(log_, "logd died (exit 0"), "exit %d:\n%s", tst, log_);
        if (have_calm)
            same_as(&calm, "term", why, sizeof why);
    }

    CHECK_CASE("logd ended by SIGTERM in the middle of a tick (faultd stopped, so logd has "
               "read that tick's cmd and waits for its drive) resumes at the tick's start: "
               "the data of an undisturbed run") {
        char lp[400];
        pid_t p = start_run("midtick", dur, lp);
        pid_t l = -1, f = -1;
        for (int i = 0; i < 500 && (l <= 0 || f <= 0); i++, usleep(2000))
            l = proc_child(p, "logd"), f = proc_child(p, "faultd");
        usleep(300000);
        CHECK(f > 0 && kill(f, SIGSTOP) == 0, "no faultd under hil");
        usleep(200000); /* logd catches up with what is there */
        CHECK(l > 0 && kill(l, SIGTERM) == 0, "no logd under hil");
        bool restarted = false;
        for (int i = 0; i < 100 && !restarted; i++, usleep(20000)) {
            proc_slurp(lp, log_, sizeof log_);
            restarted = strstr(log_, "logd died (exit 0") && strstr(log_, "restarted as pid");
        }
        usleep(300000); /* the new logd resumes while faultd is still stopped */
        kill(f, SIGCONT);
        int mst = ended(p, lp);
        CHECK(restarted && mst == 0, "exit %d:\n%s", mst, log_);
        if (!have_calm || same_as(&calm, "midtick", why, sizeof why) != 0)
            CHECK(0, "%s", why);
    }

    CHECK_CASE("logd stopped (SIGSTOP) in lockstep: the supervisor names logd as what holds "
               "the bench, and the data come out the same after SIGCONT") {
        char lp[400];
        pid_t p = start_run("stop", dur, lp);
        pid_t l = signal_child(p, "logd", 200000, SIGSTOP);
        /* The report comes after 5 s without progress. */
        char named[64];
        snprintf(named, sizeof named, "logd (pid %d) is stopped", (int)l);
        bool seen = false;
        for (int i = 0; i < 120 && !seen; i++) {
            usleep(100000);
            proc_slurp(lp, log_, sizeof log_);
            seen = strstr(log_, named) != NULL;
        }
        kill(l, SIGCONT);
        int sst = ended(p, lp);
        CHECK(seen && strstr(log_, "holds the bench back"), "'%s' not said:\n%s", named, log_);
        CHECK(sst == 0, "exit %d:\n%s", sst, log_);
        if (have_calm)
            same_as(&calm, "stop", why, sizeof why);
    }

    if (have_calm)
        free_rec(&calm);
    char rm[300];
    snprintf(rm, sizeof rm, "rm -rf %s", base);
    if (system(rm) != 0)
        fprintf(stderr, "could not remove %s\n", base);
    return check_done();
}
