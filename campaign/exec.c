/* campaign: running cases in a bounded pool of child processes (--jobs N, and each
 * Slurm task's slice), with one retry, timeouts, and the campaign directory's lock. */
#include <errno.h>
#include <fcntl.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "campaign/campaign.h"
#include "rundir/outdir.h"

struct slot {
    int cpu; /* pinned to it, or -1 */
    pid_t pid;
    int i, attempt;
    int64_t t0_ns, term_ns;
    bool timed_out;
};

struct job {
    int i, attempt;
};

int campaign_lock(const char *dir, double wait_s, int *fd_out, struct hb_err *e)
{
    /* The directory must be ours and closed to other users, as a run directory is
     * (rundir/outdir.h): a link planted in it by someone else (campaign.lock to
     * /etc/shadow, truncated below as root) is then impossible. */
    int dfd = open(dir, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
    if (dfd < 0 && (errno == ELOOP || errno == ENOTDIR))
        return hb_err_set(e, -ELOOP,
                           "%s is a symbolic link (or not a directory): give the directory it "
                           "points to, if you mean it",
                           dir);
    if (dfd < 0)
        return hb_err_set(e, -errno, "%s: %s", dir, strerror(errno));
    struct stat st;
    int rc = fstat(dfd, &st) < 0 ? -errno : 0;
    close(dfd);
    if (rc < 0)
        return hb_err_set(e, rc, "%s: fstat: %s", dir, strerror(-rc));
    if (st.st_uid != geteuid() || (st.st_mode & S_IWOTH))
        return hb_err_set(e, -EPERM,
                           "%s: owned by uid %u with mode %04o: a campaign directory must be "
                           "yours and not writable by every user (choose another --out)",
                           dir, (unsigned)st.st_uid, (unsigned)(st.st_mode & 07777));
    char path[1200];
    snprintf(path, sizeof path, "%s/campaign.lock", dir);
    /* Not O_CLOEXEC: every child (a hil run and its daemons) inherits the lock, so a
     * campaign killed with SIGKILL keeps its directory locked until the last process
     * it started has gone, and a second run cannot start a case the first one still
     * writes. */
    int fd = open(path, O_RDWR | O_CREAT | O_NOFOLLOW, 0644);
    if (fd < 0 && errno == ELOOP)
        return hb_err_set(e, -ELOOP, "%s is a symbolic link: not followed (remove it)", path);
    if (fd < 0)
        return hb_err_set(e, -errno, "%s: %s", path, strerror(errno));
    int64_t until = hb_now_ns() + (int64_t)(wait_s * 1e9);
    for (;;) {
        if (flock(fd, LOCK_EX | LOCK_NB) == 0)
            break;
        if (errno != EWOULDBLOCK && errno != EINTR) {
            int rc = -errno;
            close(fd);
            return hb_err_set(e, rc, "%s: flock: %s", path, strerror(-rc));
        }
        if (hb_now_ns() >= until) {
            char pid[32] = "?";
            ssize_t n = pread(fd, pid, sizeof pid - 1, 0);
            pid[n > 0 ? n : 1] = 0;
            pid[strcspn(pid, "\n")] = 0;
            close(fd);
            return hb_err_set(e, -EBUSY,
                               "%s is in use: by campaign pid %s or processes it started "
                               "(`fuser -v %s` lists them)",
                               dir, pid, path);
        }
        hb_sleep_ns(100000000);
    }
    char pid[32];
    int n = snprintf(pid, sizeof pid, "%d\n", (int)getpid());
    if (ftruncate(fd, 0) < 0 || pwrite(fd, pid, (size_t)n, 0) != n) {
        /* the pid is only for the message above */
    }
    *fd_out = fd;
    return 0;
}

/* What a failing case's log says went wrong: the first message of the hil command
 * itself ("hil: ..." or "hil run: ...", with the indented line after it: the daemon's
 * own words; what follows it is consequence, e.g. no plots), or else the last
 * non-empty line. */
static void log_error(const char *path, char *out, size_t len)
{
    out[0] = 0;
    FILE *f = campaign_fopen_read(path);
    if (!f)
        return;
    char line[512], last[512] = "", hil[1100] = "";
    bool after_hil = false;
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\n")] = 0;
        char *p = line;
        while (*p == ' ')
            p++;
        if (!*p)
            continue;
        if (!hil[0] && (!strncmp(line, "hil: ", 5) || !strncmp(line, "hil run: ", 9))) {
            snprintf(hil, sizeof hil, "%.500s", line);
            after_hil = true;
            continue;
        }
        if (after_hil && p != line) {
            size_t n = strlen(hil);
            snprintf(hil + n, sizeof hil - n, " %.500s", p);
        }
        after_hil = false;
        snprintf(last, sizeof last, "%s", p);
    }
    fclose(f);
    snprintf(out, len, "%.*s", (int)(len - 1), hil[0] ? hil : last);
}

static void iso_now(char *out, size_t len)
{
    time_t t = time(NULL);
    struct tm tm;
    gmtime_r(&t, &tm);
    strftime(out, len, "%Y-%m-%dT%H:%M:%SZ", &tm);
}

/* The instance a bench case runs on: unique per campaign directory and case, so that
 * two campaigns, or the cases of one, never share shared memory; the same on a second
 * run, so that a crashed case's segments are found and replaced. */
static void instance_of(const char *dir, int i, char *out, size_t len)
{
    char abs[1200];
    const char *p = realpath(dir, abs) ? abs : dir;
    uint64_t h = 1469598103934665603ull; /* FNV-1a */
    for (; *p; p++)
        h = (h ^ (unsigned char)*p) * 1099511628211ull;
    snprintf(out, len, "hc%06x-%d", (unsigned)(h & 0xffffff), i);
}

static pid_t start_case(struct campaign_exec *x, const struct slot *s, const sigset_t *oldmask,
                        struct hb_err *e)
{
    const struct campaign *c = x->c;
    char cd[32], casedir[1200], log[1300], path[1300];
    campaign_case_dir(s->i, cd, sizeof cd);
    snprintf(casedir, sizeof casedir, "%s/%s", x->dir, cd);
    /* The case directory is the case's run directory: claimed as one (rundir/outdir.h)
     * before the attempt logs go in, so the hil run below accepts it with them, and
     * released again before that run takes it for itself. */
    struct outdir od;
    int rc = outdir_claim(&od, casedir, "run", NULL, NULL, e);
    if (rc < 0)
        return rc;
    outdir_release(&od);
    snprintf(log, sizeof log, "%s/attempt-%d.log", casedir, s->attempt);
    /* One line per start: a resumed campaign shows which cases it ran again. Appended,
     * never through a link (one is removed: the directory is the case's). */
    snprintf(path, sizeof path, "%s/attempts.log", casedir);
    struct stat ls;
    if (lstat(path, &ls) == 0 && !S_ISREG(ls.st_mode))
        unlink(path);
    int afd = open(path, O_WRONLY | O_APPEND | O_CREAT | O_NOFOLLOW | O_CLOEXEC, 0644);
    FILE *al = afd >= 0 ? fdopen(afd, "a") : NULL;
    if (!al && afd >= 0)
        close(afd);
    if (al) {
        char t[32];
        iso_now(t, sizeof t);
        fprintf(al, "%s attempt %d engine %s host %s pid %d\n", t, s->attempt,
                campaign_engine_name(x->engine), x->host, (int)getpid());
        fclose(al);
    }
    char inst[64];
    instance_of(x->dir, s->i, inst, sizeof inst);
    pid_t parent = getpid();
    fflush(stdout);
    fflush(stderr);
    pid_t p = fork();
    if (p < 0)
        return hb_err_set(e, -errno, "fork: %s", strerror(errno));
    if (p != 0)
        return p;
    /* The child. It dies with the campaign: a bench case gets SIGTERM (hil run then
     * stops its daemons and removes its shared memory), an inproc case SIGKILL. */
    prctl(PR_SET_PDEATHSIG, x->engine == CAMPAIGN_BENCH ? SIGTERM : SIGKILL);
    if (getppid() != parent)
        _exit(1);
    if (s->cpu >= 0) {
        /* inherited by hil run and every daemon it starts */
        cpu_set_t set;
        CPU_ZERO(&set);
        CPU_SET(s->cpu, &set);
        sched_setaffinity(0, sizeof set, &set);
    }
    signal(SIGINT, SIG_DFL);
    signal(SIGTERM, SIG_DFL);
    sigprocmask(SIG_SETMASK, oldmask, NULL);
    /* Afresh: a link or an old log in its place is removed, not written through. */
    unlink(log);
    int fd = open(log, O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW, 0644);
    if (fd >= 0) {
        dup2(fd, 1);
        dup2(fd, 2);
        close(fd);
    }
    if (x->engine == CAMPAIGN_BENCH) {
        char *argv[CAMPAIGN_MAX_SETS * 2 + 16];
        int n = 0;
        argv[n++] = (char *)x->hil_exe;
        argv[n++] = "run";
        argv[n++] = (char *)c->scenario;
        argv[n++] = "--out";
        argv[n++] = casedir;
        argv[n++] = "--instance";
        argv[n++] = inst;
        argv[n++] = "--quiet";
        for (int j = 0; j < c->cases[s->i].nset; j++) {
            argv[n++] = "--set";
            argv[n++] = c->cases[s->i].set[j];
        }
        argv[n] = NULL;
        execv(x->hil_exe, argv);
        fprintf(stderr, "campaign: cannot start %s: %s\n", x->hil_exe, strerror(errno));
        _exit(127);
    }
    /* This child's stdout and stderr are the attempt's log, not the user's terminal:
     * what it writes is the record the failure report points to. */
    struct hb_err ce = {0};
    rc = campaign_inproc_case(c, s->i, casedir, &ce);
    if (rc < 0)
        fprintf(stderr, "case %d (inproc): %s\n", s->i, ce.msg);
    else
        fprintf(stdout, "case %d (inproc): done\n", s->i);
    fflush(NULL);
    _exit(rc < 0 ? 1 : 0);
}

/* A case's child has ended: its result, a retry, or nothing (stopped). */
static void finish(struct campaign_exec *x, struct slot *s, int status, struct job *q, int *qh)
{
    const struct campaign *c = x->c;
    x->running--;
    bool ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
    /* Stopped by us (Ctrl-C, SIGTERM, Slurm's scancel): the case was not finished and
     * is not a failure; it stays to do. */
    if (*x->stop && !ok) {
        x->interrupted++;
        return;
    }
    struct campaign_result r = {0};
    r.attempts = s->attempt;
    r.engine = x->engine;
    r.wall_s = (hb_now_ns() - s->t0_ns) / 1e9;
    snprintf(r.host, sizeof r.host, "%s", x->host);
    char cd[32], path[1300];
    campaign_case_dir(s->i, cd, sizeof cd);
    snprintf(r.log, sizeof r.log, "%s/attempt-%d.log", cd, s->attempt);
    struct hb_err e = {0};
    bool again = true;
    if (ok) {
        int mrc = campaign_result_metrics(c, x->dir, s->i, &r, &e);
        if (mrc < 0) {
            ok = false;
            snprintf(r.error, sizeof r.error, "%.250s", e.msg);
        }
        /* A run without motion says so itself: running it again would say it again. */
        again = mrc != -ENODATA;
    } else {
        snprintf(path, sizeof path, "%s/%s", x->dir, r.log);
        char tail[200];
        log_error(path, tail, sizeof tail);
        if (s->timed_out)
            snprintf(r.error, sizeof r.error, "timed out after %g s (--case-timeout); %s",
                     x->case_timeout_s, tail);
        else if (WIFSIGNALED(status))
            snprintf(r.error, sizeof r.error, "killed by signal %d; %s", WTERMSIG(status),
                     tail);
        else
            snprintf(r.error, sizeof r.error, "exit %d: %s", WEXITSTATUS(status), tail);
    }
    if (!ok && again && s->attempt < 2) {
        /* Once more, next: a failure that does not repeat was the machine's. */
        q[--*qh] = (struct job){s->i, s->attempt + 1};
        x->retried++;
        return;
    }
    r.status = ok ? CAMPAIGN_OK : CAMPAIGN_FAILED;
    if (campaign_result_write(c, x->dir, s->i, &r, &e) < 0) {
        /* Not written: the case will run again next time. Say so through the hook. */
        r.status = CAMPAIGN_FAILED;
        snprintf(r.error, sizeof r.error, "%.250s", e.msg);
    }
    if (r.status == CAMPAIGN_OK)
        x->ok++;
    else
        x->failed++;
    if (x->on_case)
        x->on_case(x->arg, s->i, &r);
}

int campaign_exec_run(struct campaign_exec *x, struct hb_err *e)
{
    static const volatile sig_atomic_t never;
    if (!x->stop)
        x->stop = &never;
    if (x->jobs < 1)
        x->jobs = 1;
    if (!x->host[0] && gethostname(x->host, sizeof x->host) < 0)
        snprintf(x->host, sizeof x->host, "?");
    x->host[sizeof x->host - 1] = 0;
    x->ok = x->failed = x->running = x->retried = x->interrupted = 0;
    /* The queue has room in front for the retries (each case is retried at most once). */
    struct job *q = calloc((size_t)x->ntodo * 2 + 1, sizeof *q);
    struct slot *sl = calloc((size_t)x->jobs, sizeof *sl);
    if (!q || !sl) {
        free(q);
        free(sl);
        return hb_err_set(e, -ENOMEM, "out of memory");
    }
    /* The CPUs we may use, for pinning: slot j on the j-th of them. */
    int cpus[CPU_SETSIZE], ncpu = 0;
    cpu_set_t allowed;
    if (x->pin && sched_getaffinity(0, sizeof allowed, &allowed) == 0)
        for (int c = 0; c < CPU_SETSIZE; c++)
            if (CPU_ISSET(c, &allowed))
                cpus[ncpu++] = c;
    bool pin = x->pin && ncpu >= x->jobs;
    int qh = x->ntodo, qt = x->ntodo;
    for (int k = 0; k < x->ntodo; k++)
        q[qt++] = (struct job){x->todo[k], 1};
    /* SIGCHLD blocked and taken with sigtimedwait: a finished case is noticed at once,
     * without polling, and the wait still wakes for progress and timeouts. */
    sigset_t chld, old;
    sigemptyset(&chld);
    sigaddset(&chld, SIGCHLD);
    sigprocmask(SIG_BLOCK, &chld, &old);
    int rc = 0;
    bool termed = false, fatal = false;
    int64_t last_tick = 0;
    while (qh < qt || x->running > 0) {
        if (*x->stop && !termed) {
            for (int j = 0; j < x->jobs; j++)
                if (sl[j].pid > 0)
                    kill(sl[j].pid, SIGTERM);
            termed = true;
        }
        while (!*x->stop && x->running < x->jobs && qh < qt) {
            int j = 0;
            while (sl[j].pid > 0)
                j++;
            struct job jb = q[qh++];
            sl[j] = (struct slot){.cpu = pin ? cpus[j] : -1,
                                  .i = jb.i,
                                  .attempt = jb.attempt,
                                  .t0_ns = hb_now_ns()};
            pid_t p = start_case(x, &sl[j], &old, e);
            if (p < 0) {
                rc = hb_err_prefix(e, (int)p, "case %d: cannot start", jb.i);
                fatal = true;
                break;
            }
            sl[j].pid = p;
            x->running++;
        }
        if (*x->stop || fatal)
            qh = qt; /* nothing new */
        if (x->running == 0)
            continue;
        struct timespec ts = {0, 200000000};
        sigtimedwait(&chld, NULL, &ts); /* EAGAIN (timeout) and EINTR are fine */
        int st;
        pid_t p;
        while ((p = waitpid(-1, &st, WNOHANG)) > 0)
            for (int j = 0; j < x->jobs; j++)
                if (sl[j].pid == p) {
                    sl[j].pid = 0;
                    finish(x, &sl[j], st, q, &qh);
                }
        int64_t now = hb_now_ns();
        for (int j = 0; j < x->jobs; j++) {
            struct slot *s = &sl[j];
            if (s->pid <= 0 || x->case_timeout_s <= 0)
                continue;
            if (!s->term_ns && now - s->t0_ns > x->case_timeout_s * 1e9) {
                s->timed_out = true;
                s->term_ns = now;
                kill(s->pid, SIGTERM);
            } else if (s->term_ns && now - s->term_ns > 10e9) {
                kill(s->pid, SIGKILL);
            }
        }
        if (x->on_tick && now - last_tick > 500000000) {
            last_tick = now;
            x->on_tick(x->arg);
        }
    }
    sigprocmask(SIG_SETMASK, &old, NULL);
    free(q);
    free(sl);
    if (x->on_tick)
        x->on_tick(x->arg);
    if (rc < 0)
        return rc;
    return *x->stop ? -ECANCELED : 0;
}
