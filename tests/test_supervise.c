/* test_supervise: the supervisor (hil/supervise.h) against its header, with stand-in
 * daemons: this program itself, started under the names fake_* (links in a bindir of
 * its own), each doing one thing a daemon may do. Checked:
 * - sup_add takes SUP_MAX_PROCS daemons, then -ENOSPC; sup_proc_of finds them by name;
 * - a daemon is started as <bindir>/<program> --instance I --scenario
 *   <outdir>/scenario.ini (logd also --out <outdir>/run.lcm), its output appended to
 *   <outdir>/<name>.log, in a process group of its own, ignoring SIGINT, with SIGTERM as
 *   its parent-death signal and HIL_STATUS_FD naming an open pipe;
 * - sup_start: a participant that exits at start-up is -1, what it wrote to its status
 *   pipe kept in failure, else its log's last lines printed; one that never joins is -1
 *   after join_timeout_s;
 * - sup_watch: a daemon that dies is restarted (a HIL_EV_RESTART event on ev.hil whose
 *   value is the new pid) and the run ends when it finishes; one that exits with
 *   DAEMON_EXIT_FATAL is not restarted, its words are in failure, the bench stops; one
 *   that keeps dying without getting further is given up after SUP_MAX_RESTARTS;
 * - sup_finish(abort): SIGTERM to every daemon, SIGKILL 5 s later to one that ignores
 *   it, all reaped;
 * - sup_tail_log: the log's last 8 lines, each prefixed by the name unless it starts
 *   with it. */
#include <errno.h>
#include <fcntl.h>
#include <libgen.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "hil/supervise.h"
#include "msg/flags.h"
#include "msg/msg.h"
#include "node/daemon.h"
#include "node/inst.h"
#include "tests/check.h"
#include "tests/unit.h"

static char base[128], bindir[160], outdir[160], instance[64];

/* ---- The stand-in daemons (this program as fake_*). ---- */

/* The directory of --scenario's file: the run directory. */
static void run_dir_of(int argc, char **argv, char *out, size_t len)
{
    out[0] = 0;
    for (int i = 1; i + 1 < argc; i++)
        if (!strcmp(argv[i], "--scenario")) {
            char tmp[1200];
            snprintf(tmp, sizeof tmp, "%s", argv[i + 1]);
            snprintf(out, len, "%s", dirname(tmp));
        }
}

static int fake_main(const char *as, int argc, char **argv)
{
    char dir[1200];
    run_dir_of(argc, argv, dir, sizeof dir);
    const char *sfd = getenv(DAEMON_STATUS_FD_ENV);
    int status_fd = sfd ? atoi(sfd) : -1;
    if (!strcmp(as, "fake_report")) {
        printf("args:");
        for (int i = 1; i < argc; i++)
            printf(" %s", argv[i]);
        printf("\n");
        struct sigaction sa;
        sigaction(SIGINT, NULL, &sa);
        int pdeath = 0;
        prctl(PR_GET_PDEATHSIG, &pdeath);
        printf("own group: %d\nSIGINT ignored: %d\nparent-death signal: %d\n",
               getpgrp() == getpid(), sa.sa_handler == SIG_IGN, pdeath);
        printf("status fd open: %d\n", status_fd >= 3 && fcntl(status_fd, F_GETFD) >= 0);
        printf("ready\n");
        fflush(stdout);
        for (;;)
            pause(); /* until SIGTERM */
    }
    if (!strcmp(as, "fake_fatal")) {
        printf("fake_fatal: about to fail\n");
        fflush(stdout);
        if (status_fd < 0 || write(status_fd, "disk full on /x\n", 16) != 16)
            return 1;
        return DAEMON_EXIT_FATAL;
    }
    if (!strcmp(as, "fake_quiet")) {
        for (int i = 1; i <= 12; i++)
            printf("line %d\n", i);
        return 1;
    }
    if (!strcmp(as, "fake_stubborn")) {
        signal(SIGTERM, SIG_IGN);
        alarm(30); /* gone even if the test dies before its SIGKILL */
        printf("ready\n");
        fflush(stdout);
        for (;;)
            pause();
    }
    if (!strcmp(as, "fake_crash_once")) {
        char mark[1300];
        snprintf(mark, sizeof mark, "%s/crashed", dir);
        if (access(mark, F_OK) != 0) {
            int fd = open(mark, O_WRONLY | O_CREAT, 0644);
            if (fd >= 0)
                close(fd);
            printf("first start: dying\n");
            fflush(stdout);
            kill(getpid(), SIGKILL);
        }
        printf("second start: done\n");
        return 0;
    }
    if (!strcmp(as, "fake_crash_always")) {
        kill(getpid(), SIGKILL);
        pause();
    }
    return 2;
}

/* ---- The test. ---- */

/* Runs fn(arg) with stderr into a file; returns what it wrote (static buffer). */
static const char *stderr_of(void (*fn)(void *), void *arg)
{
    static char buf[16384];
    char path[200];
    snprintf(path, sizeof path, "%s/stderr.txt", base);
    fflush(stderr);
    int keep = dup(2);
    int fd = open(path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd < 0 || keep < 0) {
        CHECK_FAIL("cannot capture stderr: %s", strerror(errno));
        fn(arg);
        return "";
    }
    dup2(fd, 2);
    close(fd);
    fn(arg);
    fflush(stderr);
    dup2(keep, 2);
    close(keep);
    return unit_read_into(path, buf, sizeof buf);
}

/* The contents of path ("" when unreadable), in a static buffer. */
static const char *slurp(const char *path)
{
    static char buf[16384];
    return unit_read_into(path, buf, sizeof buf);
}

/* Waits up to 5 s for the log of name to contain text. */
static bool log_says(const char *name, const char *text)
{
    char path[300];
    snprintf(path, sizeof path, "%s/%s.log", outdir, name);
    for (int i = 0; i < 500; i++) {
        if (strstr(slurp(path), text))
            return true;
        hb_sleep_ns(10000000);
    }
    return false;
}

/* The participants of the benches of one stand-in daemon. */
static const char *const FAKEP[] = {"fakep", NULL};

static struct inst in;
static bool have_inst;

/* Closes and destroys the instance of the last new_bench, if any: shared memory outlives
 * the test otherwise. */
static void drop_inst(void)
{
    if (have_inst) {
        inst_close(&in);
        inst_destroy(instance);
        have_inst = false;
    }
}

/* A fresh instance whose clock has these participants (NULL: none), and a fresh run
 * directory. */
static int new_bench(const char *const *participants)
{
    drop_inst();
    char cmd[600];
    snprintf(cmd, sizeof cmd, "rm -rf %s && mkdir -p %s && touch %s/scenario.ini", outdir,
             outdir, outdir);
    if (system(cmd) != 0) {
        CHECK_FAIL("%s failed", cmd);
        return -1;
    }
    struct hb_err e;
    struct inst_spec sp = {.instance = instance,
                           .mode = SHM_CLOCK_LOCKSTEP,
                           .frame_hz = 10000,
                           .plant_hz = 80000,
                           .end_tick = 1000,
                           .participants = participants,
                           .with_logd = true};
    if (inst_create(&sp, &in, &e) < 0) {
        CHECK_FAIL("inst_create: %s", e.msg);
        return -1;
    }
    have_inst = true;
    if (shm_ring_producer_claim(inst_ring(&in, "ev.hil"), &e) < 0) {
        CHECK_FAIL("ev.hil: %s", e.msg);
        return -1;
    }
    return 0;
}

static volatile sig_atomic_t no_stop;

static void sup_new(struct sup *s)
{
    memset(s, 0, sizeof *s);
    s->instance = instance;
    s->bindir = bindir;
    s->outdir = outdir;
    s->quiet = true;
    s->in = &in;
    s->end = 1000;
    s->stop = &no_stop;
}

/* A fresh bench (participants: new_bench's) and s made new with the one daemon name
 * running program, for the cases about one daemon; -1 when the bench could not be made. */
static int bench_of_one(struct sup *s, const char *const *participants, const char *name,
                        const char *program, bool participant)
{
    if (new_bench(participants) < 0)
        return -1;
    sup_new(s);
    sup_add(s, name, program, participant);
    return 0;
}

static bool gone(pid_t pid)
{
    return pid > 0 && kill(pid, 0) < 0 && errno == ESRCH;
}

struct call {
    struct sup *s;
    int rc;
    bool abort;
};
static void call_start(void *a)
{
    struct call *c = a;
    c->rc = sup_start(c->s);
}
static void call_watch(void *a)
{
    struct call *c = a;
    c->rc = sup_watch(c->s);
}
static void call_finish(void *a)
{
    struct call *c = a;
    sup_finish(c->s, c->abort);
}
static void call_tail(void *a)
{
    struct call *c = a;
    sup_tail_log(c->s, "tl");
}

int main(int argc, char **argv)
{
    const char *as = strrchr(argv[0], '/') ? strrchr(argv[0], '/') + 1 : argv[0];
    if (!strncmp(as, "fake_", 5))
        return fake_main(as, argc, argv);

    signal(SIGPIPE, SIG_IGN);
    snprintf(base, sizeof base, "/tmp/test_supervise.%d", (int)getpid());
    snprintf(bindir, sizeof bindir, "%s/bin", base);
    snprintf(outdir, sizeof outdir, "%s/run", base);
    snprintf(instance, sizeof instance, "tsup%d", (int)getpid());
    char self[1024];
    ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
    if (n <= 0 || mkdir(base, 0755) < 0 || mkdir(bindir, 0755) < 0) {
        CHECK_FAIL("set-up of %s: %s", base, strerror(errno));
        return check_done();
    }
    self[n] = 0;
    static const char *const fakes[] = {"fake_report",     "fake_fatal",
                                        "fake_quiet",      "fake_stubborn",
                                        "fake_crash_once", "fake_crash_always"};
    for (size_t i = 0; i < sizeof fakes / sizeof *fakes; i++) {
        char l[300];
        snprintf(l, sizeof l, "%s/%s", bindir, fakes[i]);
        if (symlink(self, l) < 0)
            CHECK_FAIL("symlink %s: %s", l, strerror(errno));
    }
    struct sup s;
    struct call c = {.s = &s};

    CHECK_CASE("sup_add takes SUP_MAX_PROCS daemons, then -ENOSPC; sup_proc_of finds them") {
        sup_new(&s);
        static const char *const names[] = {"a", "b", "c", "d", "e", "f", "g", "h", "i"};
        int rc = 0, added = 0;
        for (int i = 0; i < 9 && rc == 0; i++)
            if ((rc = sup_add(&s, names[i], "prog", i % 2)) == 0)
                added++;
        CHECK(added == SUP_MAX_PROCS && rc == -ENOSPC && s.np == SUP_MAX_PROCS,
              "%d added, then %d", added, rc);
        struct sup_proc *p = sup_proc_of(&s, "c");
        CHECK(p && !strcmp(p->name, "c") && !strcmp(p->program, "prog") && p->pid == 0,
              "sup_proc_of(c)");
        CHECK(sup_proc_of(&s, "zz") == NULL && sup_proc_of(&s, "i") == NULL,
              "an absent name is NULL");
    }

    CHECK_CASE("a daemon's start: its arguments, appended log, own group, SIGINT ignored, "
               "parent-death signal, status pipe; sup_finish ends it") {
        if (bench_of_one(&s, NULL, "report", "fake_report", false) < 0)
            break;
        sup_add(&s, "logd", "fake_report", false);
        char log[300];
        snprintf(log, sizeof log, "%s/report.log", outdir);
        FILE *f = fopen(log, "w");
        if (!f || fputs("an earlier start's line\n", f) < 0 || fclose(f) != 0)
            CHECK_FAIL("cannot write %s", log);
        c.rc = -9;
        call_start(&c);
        CHECK(c.rc == 0, "sup_start: %d", c.rc);
        bool ready = log_says("report", "ready") && log_says("logd", "ready");
        CHECK(ready, "the daemons never said they were ready");
        const char *t = slurp(log);
        char want[600];
        snprintf(want, sizeof want, "args: --instance %s --scenario %s/scenario.ini\n",
                 instance, outdir);
        CHECK(strstr(t, want), "not '%s' in:\n%s", want, t);
        CHECK(!strncmp(t, "an earlier start's line\n", 24), "the log was not appended to");
        CHECK(strstr(t, "own group: 1\n") && strstr(t, "SIGINT ignored: 1\n") &&
                  strstr(t, "status fd open: 1\n"),
              "%s", t);
        char pd[64];
        snprintf(pd, sizeof pd, "parent-death signal: %d\n", SIGTERM);
        CHECK(strstr(t, pd), "%s", t);
        snprintf(log, sizeof log, "%s/logd.log", outdir);
        snprintf(want, sizeof want,
                 "args: --instance %s --scenario %s/scenario.ini --out %s/run.lcm\n", instance,
                 outdir, outdir);
        CHECK(strstr(slurp(log), want), "logd: not '%s' in:\n%s", want, slurp(log));
        pid_t p0 = s.p[0].pid, p1 = s.p[1].pid;
        int64_t t0 = hb_now_ns();
        c.abort = true;
        stderr_of(call_finish, &c);
        double secs = (hb_now_ns() - t0) / 1e9;
        CHECK(s.p[0].pid == 0 && s.p[1].pid == 0 && gone(p0) && gone(p1) && secs < 4,
              "after sup_finish: pids %d %d, %.1f s", (int)s.p[0].pid, (int)s.p[1].pid, secs);
    }

    CHECK_CASE("sup_start: a participant that stops on a fatal error says why in failure") {
        if (bench_of_one(&s, FAKEP, "fakep", "fake_fatal", true) < 0)
            break;
        const char *err = stderr_of(call_start, &c);
        CHECK(c.rc == -1 && !strcmp(s.failure, "fakep: disk full on /x"),
              "rc %d, failure '%s'; stderr:\n%s", c.rc, s.failure, err);
        CHECK(strstr(err, "disk full on /x"), "not printed:\n%s", err);
        c.abort = true;
        stderr_of(call_finish, &c);
    }

    CHECK_CASE("sup_start: a participant that exits without a word: its log's last lines") {
        if (bench_of_one(&s, FAKEP, "fakep", "fake_quiet", true) < 0)
            break;
        const char *err = stderr_of(call_start, &c);
        CHECK(c.rc == -1 && strstr(err, "fakep") && strstr(err, "line 12") &&
                  strstr(err, "line 5\n") && !strstr(err, "line 4\n"),
              "rc %d; stderr:\n%s", c.rc, err);
        c.abort = true;
        stderr_of(call_finish, &c);
    }

    CHECK_CASE("sup_start: one that never joins is -1 after join_timeout_s; sup_finish "
               "SIGKILLs it 5 s after the SIGTERM it ignores") {
        if (bench_of_one(&s, FAKEP, "fakep", "fake_stubborn", true) < 0)
            break;
        s.join_timeout_s = 0.3;
        int64_t t0 = hb_now_ns();
        const char *err = stderr_of(call_start, &c);
        double secs = (hb_now_ns() - t0) / 1e9;
        CHECK(c.rc == -1 && secs >= 0.3 && secs < 3 && strstr(err, "fakep"),
              "rc %d after %.2f s; stderr:\n%s", c.rc, secs, err);
        CHECK(log_says("fakep", "ready"), "the stand-in never started");
        pid_t pid = s.p[0].pid;
        t0 = hb_now_ns();
        c.abort = true;
        stderr_of(call_finish, &c);
        secs = (hb_now_ns() - t0) / 1e9;
        CHECK(gone(pid) && s.p[0].pid == 0 && secs >= 5 && secs < 8,
              "pid %d gone %d after %.2f s", (int)pid, gone(pid), secs);
    }

    CHECK_CASE("sup_watch: a daemon that dies is restarted, with HIL_EV_RESTART on ev.hil") {
        if (new_bench(NULL) < 0)
            break;
        struct hb_err e;
        struct shm_ring_consumer ev;
        int orc =
            shm_ring_consumer_open(&ev, inst_ring(&in, "ev.hil"), "logd", SHM_RING_READER, &e);
        CHECK(orc == 0, "ev.hil as logd: %s", e.msg);
        sup_new(&s);
        sup_add(&s, "crashy", "fake_crash_once", false);
        call_start(&c);
        CHECK(c.rc == 0, "sup_start: %d", c.rc);
        pid_t first = s.p[0].pid;
        const char *err = stderr_of(call_watch, &c);
        CHECK(c.rc == 0 && s.p[0].restarts == 1 && s.p[0].finished,
              "sup_watch %d, %d restarts; stderr:\n%s", c.rc, s.p[0].restarts, err);
        char log[300];
        snprintf(log, sizeof log, "%s/crashy.log", outdir);
        const char *t = slurp(log);
        CHECK(strstr(t, "first start: dying\n") && strstr(t, "second start: done\n"),
              "log:\n%s", t);
        hil_event_t got = {0};
        int64_t tick;
        int rrc = orc == 0 ? shm_ring_read(&ev, &tick, &got, NULL) : -1;
        CHECK(rrc == 0 && got.code == HIL_EV_RESTART && got.value > 0 &&
                  (pid_t)got.value != first && strstr((const char *)got.text, "crashy"),
              "read %d: code %d, value %g (first pid %d), '%s'", rrc, got.code, got.value,
              (int)first, (const char *)got.text);
        if (orc == 0)
            shm_ring_consumer_release(&ev);
        c.abort = false;
        call_finish(&c);
    }

    CHECK_CASE("sup_watch: a fatal exit is not restarted; failure holds what it said") {
        if (bench_of_one(&s, NULL, "faulty", "fake_fatal", false) < 0)
            break;
        call_start(&c);
        const char *err = stderr_of(call_watch, &c);
        CHECK(c.rc == -1 && s.p[0].restarts == 0 &&
                  !strcmp(s.failure, "faulty: disk full on /x"),
              "sup_watch %d, %d restarts, failure '%s'; stderr:\n%s", c.rc, s.p[0].restarts,
              s.failure, err);
        c.abort = true;
        stderr_of(call_finish, &c);
    }

    CHECK_CASE("sup_watch: one that keeps dying without getting further is given up") {
        if (bench_of_one(&s, NULL, "loop", "fake_crash_always", false) < 0)
            break;
        call_start(&c);
        int64_t t0 = hb_now_ns();
        const char *err = stderr_of(call_watch, &c);
        double secs = (hb_now_ns() - t0) / 1e9;
        CHECK(c.rc == -1 && s.p[0].restarts == SUP_MAX_RESTARTS && strstr(err, "loop") &&
                  secs < 10,
              "sup_watch %d, %d restarts after %.1f s; stderr:\n%s", c.rc, s.p[0].restarts,
              secs, err);
        c.abort = true;
        stderr_of(call_finish, &c);
    }

    CHECK_CASE("sup_tail_log: the last 8 lines, prefixed by the name unless they are") {
        sup_new(&s);
        char log[300];
        snprintf(log, sizeof log, "%s/tl.log", outdir);
        FILE *f = fopen(log, "w");
        for (int i = 1; f && i <= 10; i++)
            fprintf(f, i == 9 ? "tl: line %d\n" : "line %d\n", i);
        if (f)
            fclose(f);
        const char *err = stderr_of(call_tail, &c);
        int lines = 0;
        for (const char *q = err; (q = strchr(q, '\n')); q++)
            lines++;
        CHECK(lines == 8 && !strstr(err, "line 2\n") && strstr(err, "tl: line 3\n") &&
                  strstr(err, "tl: line 10\n") && strstr(err, "tl: line 9\n") &&
                  !strstr(err, "tl: tl:"),
              "%d lines:\n%s", lines, err);
    }

    drop_inst();
    unit_rm_rf(base, "test_supervise");
    return check_done();
}
