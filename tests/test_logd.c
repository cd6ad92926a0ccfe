/* The logger (logd/logger.h), with rings this test fills itself instead of daemons:
 * - run.lcm holds the bench record, then per tick cmd, drive, state, fb, ctrl and
 *   that tick's events from every event ring, in the rings' order, stamped with the
 *   bench time; read back with LCM's own reader (lcm_eventlog_read_next_event);
 * - events raised for a tick before its data, on two rings, and an event ring that
 *   runs ahead of the data, land with their tick;
 * - the logger killed with SIGKILL mid-run and started again writes a file that is
 *   byte-identical to the uninterrupted one, also with garbage after its checkpoint;
 *   a file cut shorter than its checkpoint stops it with an error naming the file;
 * - a ring that skips a tick stops it with -EPROTO, not a silent gap;
 * - a disk that fills (a real tmpfs, mounted here: the test runs as root) stops it with
 *   the file's errno, marked as the file's failure, and the file cut back to whole
 *   events, read with LCM's reader. */
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "logd/logger.h"
#include "msg/msg.h"
#include "node/inst.h"
#include "tests/check.h"
#include "harness/proc.h"

#define TICKS 700 /* more than two commit blocks (LOGD_COMMIT_TICKS) */
#define HZ 10000

static char instance[64], dir[128], path_a[200], path_b[200], path_c[200];
static struct scenario scen;

/* The logger in a child process, as logd runs it. Exit status: 0, or 10 - rc. */
static pid_t start_logger(const char *out)
{
    pid_t p = fork();
    if (p)
        return p;
    static volatile sig_atomic_t stop;
    struct logd_cfg cfg = {.instance = instance, .out = out, .s = &scen, .lcm_url = "none",
                           .stop = &stop};
    static struct logd L;
    struct hb_err e = {0};
    if (logd_open(&L, &cfg, &e) < 0) {
        fprintf(stderr, "logd_open: %s\n", e.msg);
        _exit(2);
    }
    int rc = logd_run(&L);
    int rc2 = logd_close(&L, rc);
    _exit(rc < 0 ? 10 - rc : rc2 < 0 ? 3 : 0);
}

/* The logger in a child, its result written to report: "rc failed offset" on the first
 * line, the message on the second. Exit status: 0, or 10 - rc. */
static pid_t start_logger_report(const char *out, const char *report)
{
    pid_t p = fork();
    if (p)
        return p;
    static volatile sig_atomic_t stop;
    struct logd_cfg cfg = {.instance = instance, .out = out, .s = &scen, .lcm_url = "none",
                           .stop = &stop};
    static struct logd L;
    struct hb_err e = {0};
    int rc = logd_open(&L, &cfg, &e);
    struct hb_err first = e;
    if (rc == 0) {
        rc = logd_run(&L);
        first = L.err;
        int rc2 = logd_close(&L, rc);
        if (rc == 0)
            rc = rc2;
    } else
        logd_close(&L, rc);
    FILE *f = fopen(report, "w");
    if (f) {
        fprintf(f, "%d %d %lld\n%s\n", rc, (int)L.log_failed, (long long)L.ck.offset,
                first.msg);
        fclose(f);
    }
    _exit(rc < 0 ? 10 - rc : 0);
}

struct feeder {
    struct inst in;
    struct shm_ring *data[5], *ev_plantd, *ev_iod;
    int me;
};

static int open_instance(struct feeder *f, struct hb_err *e)
{
    struct inst_spec sp = {.instance = instance,
                           .mode = SHM_CLOCK_LOCKSTEP,
                           .frame_hz = HZ,
                           .plant_hz = 8 * HZ,
                           .end_tick = TICKS,
                           .participants = (const char *[]){"feeder", NULL},
                           .with_logd = true};
    int rc = inst_create(&sp, &f->in, e);
    if (rc < 0)
        return rc;
    static const char *const names[5] = {"cmd", "drive", "state", "fb", "ctrl"};
    for (int i = 0; i < 5; i++) {
        f->data[i] = inst_ring(&f->in, names[i]);
        shm_ring_producer_claim(f->data[i], e);
    }
    f->ev_plantd = inst_ring(&f->in, "ev.plantd");
    f->ev_iod = inst_ring(&f->in, "ev.iod");
    shm_ring_producer_claim(f->ev_plantd, e);
    shm_ring_producer_claim(f->ev_iod, e);
    shm_clock_join(&f->in.clock, "feeder", &f->me, e);
    shm_clock_start(&f->in.clock, hb_now_ns());
    return 0;
}

static void event(struct shm_ring *r, int64_t k, const char *src, int code)
{
    hil_event_t ev = {0};
    ev.tick = k;
    ev.code = code;
    ev.on = 1;
    ev.value = (double)k;
    hil_msg_strcpy(ev.source, sizeof ev.source, src);
    char text[64];
    snprintf(text, sizeof text, "event of tick %lld", (long long)k);
    hil_msg_strcpy(ev.text, sizeof ev.text, text);
    struct shm_wait w = SHM_WAIT_DEFAULT;
    shm_ring_publish(r, k, &ev, &w, SHM_DEADLINE_NONE);
}

/* Publishes ticks from .. to-1 of every data ring, with events: plantd's every 97
 * ticks before the data, iod's every 50 ticks after it and, every 200 ticks, one
 * for the next tick already (an event ring ahead of the data). skip: a tick the cmd
 * ring leaves out (-1: none). */
static void feed(struct feeder *f, int64_t from, int64_t to, int64_t skip)
{
    struct shm_wait w = SHM_WAIT_DEFAULT;
    for (int64_t k = from; k < to; k++) {
        if (k % 97 == 0)
            event(f->ev_plantd, k, "plantd", HIL_EV_END_STOP);
        hil_cmd_t cmd = {.tick = k, .u_v = 0.001 * k, .enable = 1};
        hil_drive_t drive = {.tick = k, .u_v = 0.001 * k, .enable = 1};
        hil_state_t st = {.tick = k, .x_table_m = 1e-6 * k, .motor_counts = k};
        hil_fb_t fb = {.tick = k, .motor_counts = k, .scale_counts = 2 * k};
        hil_ctrl_t ct = {.tick = k, .x_ref_m = 1e-6 * k};
        const void *m[5] = {&cmd, &drive, &st, &fb, &ct};
        for (int i = 0; i < 5; i++)
            if (!(i == 0 && k == skip))
                shm_ring_publish(f->data[i], k, m[i], &w, SHM_DEADLINE_NONE);
        if (k % 50 == 0)
            event(f->ev_iod, k, "iod", HIL_EV_DRIVE);
        if (k % 200 == 199 && k + 1 < TICKS)
            event(f->ev_iod, k + 1, "iod", HIL_EV_INFO);
        shm_clock_done(&f->in.clock, f->me, k);
    }
}

static void close_instance(struct feeder *f)
{
    inst_close(&f->in);
    inst_destroy(instance);
}

static bool same_file(const char *a, const char *b)
{
    char cmd[500];
    snprintf(cmd, sizeof cmd, "cmp -s %s %s", a, b);
    return system(cmd) == 0;
}

static const char *const order[5] = {"cmd", "drive", "state", "fb", "ctrl"};

int main(void)
{
    snprintf(instance, sizeof instance, "test-logd-%d", (int)getpid());
    snprintf(dir, sizeof dir, "/tmp/hil-test-logd-%d", (int)getpid());
    snprintf(path_a, sizeof path_a, "%s-a.lcm", dir);
    snprintf(path_b, sizeof path_b, "%s-b.lcm", dir);
    snprintf(path_c, sizeof path_c, "%s-c.lcm", dir);
    struct hb_err e = {0};
    if (scenario_load(&scen, "scenarios/default.ini", NULL, 0, &e) < 0) {
        fprintf(stderr, "%s\n", e.msg);
        return 2;
    }
    static struct feeder f;

    CHECK_CASE("a lockstep run: bench record, then per tick the five data channels and "
               "the tick's events, stamped with the bench time (LCM's own reader)") {
        if (open_instance(&f, &e) < 0) {
            CHECK(0, "%s", e.msg);
            break;
        }
        pid_t p = start_logger(path_a);
        feed(&f, 0, TICKS, -1);
        int st = proc_wait(p, 60);
        CHECK(st == 0, "logger exit %d", st);
        close_instance(&f);
        lcm_eventlog_t *log = lcm_eventlog_create(path_a, "r");
        CHECK(log, "LCM cannot open %s", path_a);
        if (!log)
            break;
        lcm_eventlog_event_t *ev = lcm_eventlog_read_next_event(log);
        CHECK(ev && !strcmp(ev->channel, "bench") && ev->eventnum == 0, "first: %s",
              ev ? ev->channel : "nothing");
        lcm_eventlog_free_event(ev);
        int64_t n = 1, bad = -1, events = 0, ev_ticks_ok = 1;
        for (int64_t k = 0; k < TICKS && bad < 0; k++) {
            for (int i = 0; i < 5 && bad < 0; i++) {
                ev = lcm_eventlog_read_next_event(log);
                if (!ev || strcmp(ev->channel, order[i]) || ev->timestamp != k * 100 ||
                    ev->eventnum != n)
                    bad = k;
                n++;
                if (ev)
                    lcm_eventlog_free_event(ev);
            }
            int want = (k % 97 == 0) + (k % 50 == 0) + (k % 200 == 0 && k > 0);
            for (int j = 0; j < want && bad < 0; j++) {
                ev = lcm_eventlog_read_next_event(log);
                hil_event_t he;
                if (!ev || strcmp(ev->channel, "event") ||
                    hil_event_t_decode(ev->data, 0, ev->datalen, &he) < 0)
                    bad = k;
                else if (he.tick != k || ev->timestamp != k * 100)
                    ev_ticks_ok = 0;
                events++;
                n++;
                if (ev)
                    lcm_eventlog_free_event(ev);
            }
        }
        ev = lcm_eventlog_read_next_event(log);
        CHECK(bad < 0 && !ev, "tick %lld out of order, or more after the end (%s)",
              (long long)bad, ev ? ev->channel : "none");
        CHECK(ev_ticks_ok && events == 8 + 14 + 3, "%lld events, each at its tick: %lld",
              (long long)events, (long long)ev_ticks_ok);
        if (ev)
            lcm_eventlog_free_event(ev);
        lcm_eventlog_destroy(log);
    }

    CHECK_CASE("the logger killed with SIGKILL mid-run and started again: the file is "
               "byte-identical to the uninterrupted one") {
        if (open_instance(&f, &e) < 0) {
            CHECK(0, "%s", e.msg);
            break;
        }
        pid_t p = start_logger(path_b);
        feed(&f, 0, 400, -1);
        usleep(50000); /* most likely past its first commit (256 ticks); anywhere will do */
        kill(p, SIGKILL);
        int st = proc_wait(p, 60);
        CHECK(st == 128 + SIGKILL, "killed: %d", st);
        p = start_logger(path_b);
        feed(&f, 400, TICKS, -1);
        st = proc_wait(p, 60);
        CHECK(st == 0, "restarted logger exit %d", st);
        close_instance(&f);
        CHECK(same_file(path_a, path_b), "%s and %s differ", path_a, path_b);
    }

    /* What a killed logger left after its checkpoint is dropped; a file shorter than
     * its checkpoint (someone else cut it) is an error that names it. */
    for (int cut = 0; cut < 2; cut++)
    CHECK_CASE("the logger killed, then its file %s: %s", cut ? "cut to 100 bytes" :
               "given 3000 bytes of garbage", cut ? "the restart stops, naming the file" :
               "the restart drops them, byte-identical") {
        if (open_instance(&f, &e) < 0) {
            CHECK(0, "%s", e.msg);
            break;
        }
        pid_t p = start_logger(path_b);
        feed(&f, 0, 600, -1);
        usleep(300000); /* past its second commit (512 ticks) */
        kill(p, SIGKILL);
        proc_wait(p, 60);
        if (cut) {
            CHECK(truncate(path_b, 100) == 0, "truncate: %s", strerror(errno));
        } else {
            FILE *fp = fopen(path_b, "a");
            for (int i = 0; fp && i < 3000; i++)
                fputc((i * 7919) & 0xff, fp);
            CHECK(fp && fclose(fp) == 0, "cannot append to %s", path_b);
        }
        char errpath[240], err[1024];
        snprintf(errpath, sizeof errpath, "%s.err", dir);
        fflush(stderr);
        int save = dup(2), fd = open(errpath, O_WRONLY | O_CREAT | O_TRUNC, 0644);
        dup2(fd, 2);
        p = start_logger(path_b);
        dup2(save, 2);
        close(fd);
        close(save);
        if (!cut)
            feed(&f, 600, TICKS, -1);
        int st = proc_wait(p, 60);
        proc_slurp(errpath, err, sizeof err);
        unlink(errpath);
        if (cut) {
            CHECK(st == 2 && strstr(err, path_b) && strstr(err, "its checkpoint committed"),
                  "exit %d: %s", st, err);
            shm_clock_stop(&f.in.clock);
        } else {
            CHECK(st == 0, "restarted logger exit %d: %s", st, err);
            CHECK(same_file(path_a, path_b), "%s and %s differ", path_a, path_b);
        }
        close_instance(&f);
        char resume[240];
        snprintf(resume, sizeof resume, "%s.resume", path_b);
        CHECK(access(resume, F_OK) != 0, "%s left behind", resume);
        if (err[0])
            printf("# %s", err);
    }

    CHECK_CASE("a ring that skips a tick: the logger stops with -EPROTO") {
        if (open_instance(&f, &e) < 0) {
            CHECK(0, "%s", e.msg);
            break;
        }
        pid_t p = start_logger(path_c);
        feed(&f, 0, 300, 123);
        int st = proc_wait(p, 60);
        CHECK(st == 10 + EPROTO, "exit %d (want %d: -EPROTO)", st, 10 + EPROTO);
        close_instance(&f);
    }
    /* 160 KiB: the log of TICKS ticks takes about 290 KB here, its first commit (256
     * ticks) about 110 KB, so the disk fills between the first and the second commit. */
    CHECK_CASE("the disk fills (a 160 KiB tmpfs): the logger stops with -ENOSPC naming the "
               "file and the errno, as the file's failure, not a crash; the file is cut "
               "back to its last commit, whole events (LCM's reader)") {
        if (geteuid() != 0) {
            CHECK(0, "needs root to mount a tmpfs (run it as root, or as another user "
                     "under `unshare -rm`)");
            break;
        }
        char mnt[160], cmd[400], out[240], report[240], text[2048];
        snprintf(mnt, sizeof mnt, "%s-full", dir);
        snprintf(out, sizeof out, "%s/run.lcm", mnt);
        snprintf(report, sizeof report, "%s.report", dir);
        CHECK(mkdir(mnt, 0700) == 0, "mkdir %s: %s", mnt, strerror(errno));
        snprintf(cmd, sizeof cmd, "mount -t tmpfs -o size=160k,mode=0700 tmpfs %s", mnt);
        if (system(cmd) != 0) {
            CHECK(0, "%s failed", cmd);
            rmdir(mnt);
            break;
        }
        if (open_instance(&f, &e) < 0) {
            CHECK(0, "%s", e.msg);
        } else {
            pid_t p = start_logger_report(out, report);
            feed(&f, 0, TICKS, -1);
            int st = proc_wait(p, 60);
            close_instance(&f);
            CHECK(st == 10 + ENOSPC, "exit %d (want %d: -ENOSPC)", st, 10 + ENOSPC);
            proc_slurp(report, text, sizeof text);
            unlink(report);
            int rc = 0, failed = 0;
            long long offset = -1;
            char *msg = strchr(text, '\n');
            CHECK(sscanf(text, "%d %d %lld", &rc, &failed, &offset) == 3 && msg,
                  "report: %s", text);
            CHECK(rc == -ENOSPC && failed == 1, "rc %d, log_failed %d", rc, failed);
            CHECK(msg && strstr(msg, out) && strstr(msg, "No space left on device") &&
                      strstr(msg, "(ENOSPC)"),
                  "the message names the file and the errno: %s", msg ? msg + 1 : "");
            struct stat sb;
            CHECK(stat(out, &sb) == 0 && sb.st_size == offset && offset > 0,
                  "the file has %lld bytes, its last commit %lld", (long long)sb.st_size,
                  offset);
            /* Whole events to the end: LCM's reader stops exactly at the file's end. */
            lcm_eventlog_t *log = lcm_eventlog_create(out, "r");
            CHECK(log, "LCM cannot open %s", out);
            int64_t states = 0, n = 0, numbered = 1;
            lcm_eventlog_event_t *ev;
            while (log && (ev = lcm_eventlog_read_next_event(log))) {
                numbered &= ev->eventnum == n++;
                states += !strcmp(ev->channel, "state");
                lcm_eventlog_free_event(ev);
            }
            if (log) {
                CHECK(ftell(log->f) == sb.st_size, "LCM's reader stopped at byte %ld of %lld",
                      ftell(log->f), (long long)sb.st_size);
                lcm_eventlog_destroy(log);
            }
            CHECK(numbered && states > 0 && states % LOGD_COMMIT_TICKS == 0 && states < TICKS,
                  "%lld states in %lld events (whole commits of %d ticks, numbered in order: %lld)",
                  (long long)states, (long long)n, LOGD_COMMIT_TICKS, (long long)numbered);
            printf("# %s", msg ? msg + 1 : "\n");
        }
        unlink(out);
        snprintf(cmd, sizeof cmd, "umount %s", mnt);
        CHECK(system(cmd) == 0, "%s failed", cmd);
        rmdir(mnt);
    }
    unlink(path_a);
    unlink(path_b);
    unlink(path_c);
    scenario_free(&scen);
    return check_done();
}
