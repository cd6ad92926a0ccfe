#include "hil/supervise.h"

#include <errno.h>
#include <fcntl.h>
#include <sched.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <linux/capability.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include "common/procstate.h"
#include "common/timeutil.h"
#include "hil/commands.h"
#include "msg/msg.h"
#include "node/daemon.h"
#include "node/topo.h"

/* The realtime clock spins the last 30 us before each batch (see hb_wait_until_ns). */
#define RT_SPIN_NS 30000

void sup_say(const struct sup *s, const char *fmt, ...)
{
    if (s->quiet)
        return;
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "hil: ");
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\n");
    va_end(ap);
}

static bool stopped(const struct sup *s)
{
    return s->stop && *s->stop;
}

int sup_add(struct sup *s, const char *name, const char *program, bool participant)
{
    if (s->np == SUP_MAX_PROCS)
        return -ENOSPC;
    s->p[s->np++] = (struct sup_proc){
        .name = name, .program = program, .participant = participant, .status_fd = -1};
    return 0;
}

struct sup_proc *sup_proc_of(struct sup *s, const char *name)
{
    for (int i = 0; i < s->np; i++)
        if (!strcmp(s->p[i].name, name))
            return &s->p[i];
    return NULL;
}

/* The environment of a daemon: ours, with HIL_STATUS_FD naming its status pipe. Made
 * before fork: the child of a threaded hil may not allocate. NULL: no memory (the
 * daemon then runs without the pipe). */
static char **status_env(int fd, char *var, size_t len)
{
    extern char **environ;
    size_t n = 0, k = strlen(DAEMON_STATUS_FD_ENV);
    while (environ[n])
        n++;
    char **env = malloc((n + 2) * sizeof *env);
    if (!env)
        return NULL;
    size_t j = 0;
    for (size_t i = 0; i < n; i++)
        if (strncmp(environ[i], DAEMON_STATUS_FD_ENV, k) || environ[i][k] != '=')
            env[j++] = environ[i];
    snprintf(var, len, "%s=%d", DAEMON_STATUS_FD_ENV, fd);
    env[j++] = var;
    env[j] = NULL;
    return env;
}

static void status_close(struct sup_proc *p)
{
    if (p->status_fd >= 0)
        close(p->status_fd);
    p->status_fd = -1;
}

/* The last line the daemon wrote to its status pipe ("" for none), once it has exited;
 * the pipe is closed. */
static void status_read(struct sup_proc *p, char *out, size_t len)
{
    out[0] = 0;
    if (p->status_fd < 0)
        return;
    char buf[4096];
    size_t n = 0;
    for (;;) {
        ssize_t r = read(p->status_fd, buf + n, sizeof buf - 1 - n);
        if (r < 0 && errno == EINTR)
            continue;
        if (r <= 0)
            break;
        n += (size_t)r;
        if (n == sizeof buf - 1)
            break;
    }
    buf[n] = 0;
    status_close(p);
    while (n && buf[n - 1] == '\n')
        buf[--n] = 0;
    const char *last = strrchr(buf, '\n');
    last = last ? last + 1 : buf;
    size_t m = strlen(last) < len ? strlen(last) : len - 1;
    memcpy(out, last, m);
    out[m] = 0;
}

static pid_t spawn(struct sup *s, struct sup_proc *p)
{
    char exe[1200], log[1200], scen[1200], lcm[1200];
    snprintf(exe, sizeof exe, "%.1000s/%s", s->bindir, p->program);
    snprintf(log, sizeof log, "%.1000s/%s.log", s->outdir, p->name);
    snprintf(scen, sizeof scen, "%.1000s/scenario.ini", s->outdir);
    snprintf(lcm, sizeof lcm, "%.1000s/run.lcm", s->outdir);
    char *argv[] = {exe, "--instance", (char *)s->instance, "--scenario", scen,
                    strcmp(p->name, "logd") ? NULL : "--out", lcm, NULL, NULL};
    if (!strcmp(p->name, "faultd") && s->manual && s->manual[0]) {
        argv[5] = "--manual";
        argv[6] = (char *)s->manual;
    }
    if (p->axis) {
        argv[5] = "--axis";
        argv[6] = (char *)p->axis;
    }
    status_close(p);
    /* Both ends close on exec; the child clears that on its own end only. A descriptor
     * below 3 would be replaced by the daemon's log: then no pipe. */
    int sp[2] = {-1, -1};
    char var[48];
    char **env = NULL;
    if (pipe2(sp, O_CLOEXEC | O_NONBLOCK) == 0 &&
        (sp[0] < 3 || sp[1] < 3 || !(env = status_env(sp[1], var, sizeof var)))) {
        close(sp[0]);
        close(sp[1]);
        sp[0] = sp[1] = -1;
    }
    fflush(stdout);
    fflush(stderr);
    pid_t parent = getpid();
    pid_t pid = fork();
    if (pid == 0) {
        /* A daemon dies with its supervisor: if hil is killed (even with SIGKILL), the
         * kernel sends SIGTERM, and the daemon ends as on Ctrl-C (logd flushes the log).
         * The setting survives exec; the parent may have died before it was made. */
        if (prctl(PR_SET_PDEATHSIG, SIGTERM) < 0 || getppid() != parent)
            _exit(126);
        /* O_NOFOLLOW: the run directory is ours (rundir/outdir.h), and still no link is
         * written through. Appended: a restarted daemon adds to its log. Daemons end
         * on SIGTERM from us, not on the terminal's Ctrl-C. */
        hil_child_detach(log, O_NOFOLLOW | O_CLOEXEC);
        sup_child_caps();
        if (sp[1] >= 0 && fcntl(sp[1], F_SETFD, 0) == 0)
            execve(exe, argv, env);
        execv(exe, argv);
        fprintf(stderr, "cannot start %s: %s\n", exe, strerror(errno));
        _exit(127);
    }
    free(env);
    if (sp[1] >= 0)
        close(sp[1]);
    p->status_fd = pid > 0 ? sp[0] : -1;
    if (pid <= 0 && sp[0] >= 0)
        close(sp[0]);
    return pid;
}

void sup_child_caps(void)
{
    /* Fails, and changes nothing, where hil has not kept them (not started as root, or
     * started as root without LinuxCNC: then the daemons are root anyway). */
    prctl(PR_CAP_AMBIENT, PR_CAP_AMBIENT_RAISE, CAP_SYS_NICE, 0, 0);
    prctl(PR_CAP_AMBIENT, PR_CAP_AMBIENT_RAISE, CAP_IPC_LOCK, 0, 0);
}

void sup_event(struct sup *s, int code, double value, const char *fmt, ...)
{
    int64_t k = shm_clock_released(&s->in->clock);
    char text[sizeof(((hil_event_t *)0)->text)];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    hil_event_t ev = hil_event_make(k < 0 ? 0 : k, code, true, value, "hil", text);
    struct shm_wait w = SHM_WAIT_DEFAULT;
    if (shm_ring_publish(inst_ring(s->in, "ev.hil"), ev.tick, &ev, &w, 0) < 0)
        s->ev_dropped++;
}

void sup_tail_log(const struct sup *s, const char *name)
{
    char path[1200], line[512];
    snprintf(path, sizeof path, "%.1000s/%s.log", s->outdir, name);
    FILE *f = fopen(path, "r");
    if (!f)
        return;
    char lines[8][512];
    int n = 0;
    while (fgets(line, sizeof line, f))
        snprintf(lines[n++ % 8], sizeof lines[0], "%s", line);
    fclose(f);
    size_t nl = strlen(name);
    for (int i = n > 8 ? n - 8 : 0; i < n; i++) {
        const char *l = lines[i % 8];
        /* The daemon's own "name: ..." lines are not prefixed again. */
        if (!strncmp(l, name, nl) && l[nl] == ':')
            fprintf(stderr, "  %s", l);
        else
            fprintf(stderr, "  %s: %s", name, l);
    }
}

static int64_t done_of(const struct sup *s, const char *name)
{
    int i = shm_clock_part_index(&s->in->clock, name);
    return i < 0 ? -1 : shm_clock_part_done(&s->in->clock, i);
}

int sup_start(struct sup *s)
{
    for (int i = 0; i < s->np; i++)
        s->p[i].pid = spawn(s, &s->p[i]);
    int64_t t0 = hb_now_ns();
    for (;;) {
        struct shm_clock_part_status st[SHM_CLOCK_MAX_PARTS];
        int n = shm_clock_status(&s->in->clock, st, SHM_CLOCK_MAX_PARTS, INT64_MAX);
        int joined = 0;
        for (int i = 0; i < n; i++)
            joined += st[i].health != SHM_PART_NOT_JOINED;
        if (joined == n)
            return 0;
        for (int i = 0; i < s->np; i++) {
            int status;
            if (waitpid(s->p[i].pid, &status, WNOHANG) == s->p[i].pid) {
                char said[1100];
                status_read(&s->p[i], said, sizeof said);
                fprintf(stderr, "hil: %s exited at start-up (status %d):\n", s->p[i].name,
                        WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status));
                if (said[0]) {
                    fprintf(stderr, "  %s: %s\n", s->p[i].name, said);
                    snprintf(s->failure, sizeof s->failure, "%s: %s", s->p[i].name, said);
                } else
                    sup_tail_log(s, s->p[i].name);
                s->p[i].pid = 0;
                return -1;
            }
        }
        if (stopped(s) || (s->poll && s->poll(s->hook_arg) < 0))
            return -1;
        double limit = s->join_timeout_s > 0 ? s->join_timeout_s : 20;
        if (hb_now_ns() - t0 > limit * 1e9) {
            char buf[600];
            shm_clock_describe_holdup(&s->in->clock, INT64_MAX, buf, sizeof buf);
            fprintf(stderr, "hil: the bench's participants did not start within %g s: %s\n",
                    limit, buf);
            return -1;
        }
        hb_sleep_ns(2000000);
    }
}

/* Realtime: release batch k .. batch_end(k) at epoch + k * period: sleep to shortly
 * before, then spin (clock_nanosleep wakes ~20 us late here). The frame (or batch)
 * latency is each participant's own histogram in the clock segment (shm_clock_done). */
static void *clock_main(void *arg)
{
    struct sup *s = arg;
    struct sched_param sp = {.sched_priority = s->rt_prio > 0 ? s->rt_prio + 1 : 0};
    if (sp.sched_priority)
        pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
    struct shm_clock *c = &s->in->clock;
    int64_t period = shm_clock_period_ns(c);
    for (int64_t k = 0; k < shm_clock_end_tick(c) && !s->clock_quit;) {
        int64_t due = s->epoch_ns + k * period, last = shm_clock_batch_end(c, k);
        hb_wait_until_ns(due, RT_SPIN_NS);
        int64_t late = hb_now_ns() - due;
        if (late > s->release_late_max_ns)
            s->release_late_max_ns = late;
        shm_clock_release(c, last);
        k = last + 1;
    }
    return NULL;
}

void sup_start_clock(struct sup *s, bool lockstep, int rt_prio)
{
    int64_t now = hb_now_ns();
    if (lockstep) {
        shm_clock_start(&s->in->clock, now);
        return;
    }
    s->rt_prio = rt_prio;
    s->epoch_ns = now + 20000000;
    shm_clock_start(&s->in->clock, s->epoch_ns);
    if (pthread_create(&s->clock_thread, NULL, clock_main, s) == 0)
        s->clock_running = true;
}

/* How far a daemon has got: a participant, the last tick it finished; logd, the
 * samples it has read of every ring it logs. */
static int64_t progress(const struct sup *s, const struct sup_proc *p)
{
    if (p->participant)
        return done_of(s, p->name);
    int64_t n = 0;
    for (int i = 0; i < s->in->nrings; i++)
        if (s->in->topo.r[i].t->logged) {
            int64_t c = shm_ring_consumer_cursor(&s->in->rings[i], p->name);
            n += c > 0 ? c : 0;
        }
    return n;
}

/* logd is done when the run is: every participant at the end, and every ring it logs
 * read to its head. An exit 0 before that (SIGTERM) is not the end of its work. */
static bool logd_done(const struct sup *s, const struct sup_proc *p)
{
    int64_t last = shm_clock_end_tick(&s->in->clock) - 1;
    for (int i = 0; i < s->np; i++)
        if (s->p[i].participant && done_of(s, s->p[i].name) < last)
            return false;
    for (int i = 0; i < s->in->nrings; i++)
        if (s->in->topo.r[i].t->logged) {
            int64_t c = shm_ring_consumer_cursor(&s->in->rings[i], p->name);
            if (c >= 0 && (uint64_t)c < shm_ring_head(&s->in->rings[i]))
                return false;
        }
    return true;
}

/* A daemon stopped with DAEMON_EXIT_FATAL: what it said, once. */
static void fatal_said(struct sup *s, const struct sup_proc *p, const char *said)
{
    if (said[0])
        fprintf(stderr, "hil: %s: %s\n", p->name, said);
    else {
        fprintf(stderr, "hil: %s stopped on a fatal error without saying it here; its log:\n",
                p->name);
        sup_tail_log(s, p->name);
    }
    fprintf(stderr,
            "hil: %s stopped on an error that a restart would meet again: not restarted, "
            "the bench stops\n",
            p->name);
    if (!s->failure[0])
        snprintf(s->failure, sizeof s->failure, "%s: %s", p->name,
                 said[0] ? said : "stopped on a fatal error (see its log)");
}

/* Reaps children; restarts those that died before the end. Returns -1 to abort. */
static int reap(struct sup *s)
{
    int status;
    pid_t pid;
    while ((pid = waitpid(-1, &status, WNOHANG)) > 0) {
        struct sup_proc *p = NULL;
        for (int i = 0; i < s->np; i++)
            if (s->p[i].pid == pid)
                p = &s->p[i];
        if (!p) {
            if (s->reaped && s->reaped(s->hook_arg, pid, status) < 0)
                return -1;
            continue;
        }
        p->pid = 0;
        char said[1100];
        status_read(p, said, sizeof said);
        bool ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
        bool at_end = p->participant
                          ? done_of(s, p->name) >= shm_clock_end_tick(&s->in->clock) - 1
                          : logd_done(s, p);
        if (ok && (at_end || stopped(s))) {
            p->finished = true;
            continue;
        }
        if (WIFEXITED(status) && WEXITSTATUS(status) == DAEMON_EXIT_FATAL) {
            /* Said also when the run was being stopped: it is why the results are short. */
            fatal_said(s, p, said);
            return -1;
        }
        if (stopped(s))
            continue;
        char why[64];
        if (WIFSIGNALED(status))
            snprintf(why, sizeof why, "killed by signal %d", WTERMSIG(status));
        else
            snprintf(why, sizeof why, "exit %d", WEXITSTATUS(status));
        int64_t mark = progress(s, p);
        if (mark > p->death_mark)
            p->strikes = 0;
        p->death_mark = mark;
        if (++p->strikes > SUP_MAX_RESTARTS) {
            fprintf(stderr, "hil: %s keeps dying (%s) without getting further (%d times at %s "
                            "%lld), giving up:\n",
                    p->name, why, p->strikes, p->participant ? "tick" : "sample",
                    (long long)mark);
            sup_tail_log(s, p->name);
            return -1;
        }
        p->restarts++;
        p->pid = spawn(s, p);
        sup_say(s, "%s died (%s, pid %d); restarted as pid %d", p->name, why, (int)pid, (int)p->pid);
        sup_event(s, HIL_EV_RESTART, p->pid, "%s died (%s, pid %d), restarted", p->name, why,
                  (int)pid);
    }
    return 0;
}

/* Who holds a stalled bench back, first the rings' readers (logd in lockstep mode is
 * one: a reader that stops reading fills its rings, and their producers, clock
 * participants, then wait in the middle of a tick and look merely slow), then the
 * clock's participants. */
static void describe_stall(const struct sup *s, char *buf, size_t len)
{
    struct holder {
        char name[SHM_RING_NAME_MAX];
        int32_t pid;
        char rings[200];
        uint64_t behind;
    } hs[8];
    int nh = 0;
    for (int i = 0; i < s->in->nrings; i++) {
        struct shm_ring_holder h[4];
        int n = shm_ring_holders(&s->in->rings[i], h, 4);
        for (int j = 0; j < n && j < 4; j++) {
            int k = 0;
            while (k < nh && (strcmp(hs[k].name, h[j].name) || hs[k].pid != h[j].pid))
                k++;
            if (k == nh) {
                if (nh == 8)
                    continue;
                memset(&hs[nh], 0, sizeof hs[nh]);
                snprintf(hs[nh].name, sizeof hs[nh].name, "%.*s", (int)sizeof hs[nh].name - 1,
                         h[j].name);
                hs[nh].pid = h[j].pid;
                hs[nh].behind = h[j].behind;
                nh++;
            }
            size_t o = strlen(hs[k].rings);
            snprintf(hs[k].rings + o, sizeof hs[k].rings - o, "%s%s", o ? ", " : "",
                     s->in->topo.r[i].name);
        }
    }
    size_t off = 0;
    buf[0] = 0;
    for (int k = 0; k < nh && off < len; k++) {
        int w = snprintf(buf + off, len - off,
                         "%s%s (pid %d) %s and holds the bench back: it has not read %llu "
                         "samples of %s, whose producers wait for room",
                         k ? "; " : "", hs[k].name, (int)hs[k].pid, procstate_says(hs[k].pid),
                         (unsigned long long)hs[k].behind, hs[k].rings);
        if (w > 0)
            off += (size_t)w < len - off ? (size_t)w : len - off - 1;
    }
    if (off < len - 1) {
        char clk[800];
        if (shm_clock_describe_holdup(&s->in->clock, 2000000000, clk, sizeof clk) > 0)
            snprintf(buf + off, len - off, "%s%s", nh ? "; waiting on it: " : "", clk);
    }
}

/* The chaos plan's events whose ticks the clock has released (hil/chaos.h), and the
 * SIGCONTs that are due. */
static void chaos_step(struct sup *s, int64_t rel, int64_t now)
{
    struct chaos *c = s->chaos;
    for (int i = 0; i < c->next; i++) {
        struct chaos_ev *e = &c->ev[i];
        if (e->cont_at_ns && now >= e->cont_at_ns) {
            kill(e->pid, SIGCONT); /* gone meanwhile (a later SIGKILL): harmless */
            e->cont_at_ns = 0;
        }
    }
    while (c->next < c->n && c->ev[c->next].tick <= rel) {
        struct chaos_ev *e = &c->ev[c->next++];
        struct sup_proc *p = &s->p[e->target];
        /* Being restarted, or the run's last cycle released (a daemon there may have
         * finished: a SIGTERM would be its normal end). */
        if (p->pid <= 0 || rel >= s->end - 1) {
            e->skipped = true;
            c->skipped++;
            continue;
        }
        int sig = e->action == CHAOS_KILL ? SIGKILL : e->action == CHAOS_TERM ? SIGTERM : SIGSTOP;
        e->pid = p->pid;
        e->done = true;
        if (e->action == CHAOS_STOP) {
            e->cont_at_ns = now + (int64_t)e->stop_ms * 1000000;
            c->stops++;
        } else {
            if (e->action == CHAOS_KILL)
                c->kills++;
            else
                c->terms++;
            /* A process dies once: a second SIGTERM or SIGKILL before its death (or while
             * it is stopped) is no second restart. */
            bool again = false;
            for (int i = 0; i < c->next - 1 && !again; i++)
                again = c->ev[i].done && c->ev[i].pid == p->pid && c->ev[i].action != CHAOS_STOP;
            c->victims += !again;
        }
        sup_say(s, "chaos: %s %s (pid %d) at tick %lld%s", chaos_action_name(e->action), p->name,
                (int)p->pid, (long long)rel, e->action == CHAOS_STOP ? " for a while" : "");
        kill(p->pid, sig);
    }
}

int sup_watch(struct sup *s)
{
    /* The clock's fixed fields are compared with a copy every pass: a header
     * overwritten under the bench stops it with a message instead of running on with
     * other numbers than the daemons read at their start. */
    struct shm_clock *c = &s->in->clock;
    struct shm_clock_fixed fixed;
    shm_clock_fixed_of(c, &fixed);
    struct hb_err e = {0};
    int64_t last_rel = -2, max_rel = -1, last_progress = hb_now_ns(), last_report = 0;
    for (;;) {
        if (reap(s) < 0)
            return -1;
        int64_t rel = shm_clock_released(c);
        if (shm_clock_verify(c, &fixed, &e) < 0 || rel < max_rel) {
            if (rel < max_rel)
                hb_err_set(&e, -EPROTO,
                            "the clock's released tick went back from %lld to %lld (written by "
                            "another process?)",
                            (long long)max_rel, (long long)rel);
            fprintf(stderr, "hil: %s; stopping the bench\n", e.msg);
            return -1;
        }
        if (rel > max_rel)
            max_rel = rel;
        if (s->poll && s->poll(s->hook_arg) < 0)
            return -1;
        bool all = true;
        for (int i = 0; i < s->np; i++)
            all &= s->p[i].finished;
        if (all)
            return 0;
        if (stopped(s)) {
            fprintf(stderr, "hil: interrupted, stopping the bench\n");
            return -1;
        }
        int64_t now = hb_now_ns();
        for (int i = 0; i < s->nkill; i++) {
            struct sup_proc *p = sup_proc_of(s, s->kill[i].name);
            if (!s->kill[i].done && rel >= s->kill[i].tick && p && p->pid > 0) {
                sup_say(s, "--kill: SIGKILL %s (pid %d) at tick %lld", p->name, (int)p->pid,
                    (long long)rel);
                kill(p->pid, SIGKILL);
                s->kill[i].done = true;
            }
        }
        if (s->chaos)
            chaos_step(s, rel, now);
        if (rel != last_rel) {
            last_rel = rel;
            last_progress = now;
        } else if (now - last_progress > 5e9 && now - last_report > 5e9) {
            char buf[1600];
            describe_stall(s, buf, sizeof buf);
            fprintf(stderr, "hil: the clock has not moved for %.0f s (tick %lld): %s\n",
                    (now - last_progress) / 1e9, (long long)rel, buf);
            last_report = now;
            if (now - last_progress > 60e9) {
                fprintf(stderr, "hil: giving up\n");
                return -1;
            }
        }
        hb_sleep_ns(1000000);
    }
}

static void signal_all(struct sup *s, int sig)
{
    for (int i = 0; i < s->np; i++)
        if (s->p[i].pid > 0)
            kill(s->p[i].pid, sig);
}

void sup_finish(struct sup *s, bool abort)
{
    if (s->clock_running) {
        s->clock_quit = 1;
        pthread_join(s->clock_thread, NULL);
        s->clock_running = false;
    }
    if (!abort) {
        for (int i = 0; i < s->np; i++)
            status_close(&s->p[i]);
        return;
    }
    shm_clock_stop(&s->in->clock);
    signal_all(s, SIGTERM);
    int64_t t0 = hb_now_ns();
    for (;;) {
        bool any = false;
        for (int i = 0; i < s->np; i++)
            if (s->p[i].pid > 0) {
                int status;
                if (waitpid(s->p[i].pid, &status, WNOHANG) == s->p[i].pid) {
                    char said[1100];
                    status_read(&s->p[i], said, sizeof said);
                    if (WIFEXITED(status) && WEXITSTATUS(status) == DAEMON_EXIT_FATAL)
                        fatal_said(s, &s->p[i], said);
                    s->p[i].pid = 0;
                } else
                    any = true;
            }
        if (!any)
            break;
        if (hb_now_ns() - t0 > 5e9) {
            signal_all(s, SIGKILL);
            t0 = hb_now_ns();
        }
        hb_sleep_ns(5000000);
    }
    for (int i = 0; i < s->np; i++)
        status_close(&s->p[i]);
}
