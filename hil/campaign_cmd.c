/* hil campaign: run a campaign file's cases here (--jobs N) or as a Slurm job array
 * (--slurm), resumably, and write campaign.csv, campaign.json and the reports
 * (campaign/campaign.h). `hil campaign --worker` is what each Slurm array task runs. */
#include <errno.h>
#include <sched.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "common/cliopt.h"
#include "common/timeutil.h"
#include "campaign/campaign.h"
#include "hil/commands.h"
#include "rundir/outdir.h"

static volatile sig_atomic_t camp_stop;

static void on_signal(int sig)
{
    (void)sig;
    camp_stop = 1;
}

static void usage(FILE *f)
{
    fprintf(
        f,
        "usage: hil campaign CAMPAIGN.ini [--out DIR] [--jobs N] [--engine bench|inproc]\n"
        "                    [--slurm[=SBATCH OPTIONS]] [--tasks N] [--cases LIST]\n"
        "                    [--case-timeout S] [--retry-failed] [--no-pin] [--quiet]\n\n"
        "  runs every case of the campaign (docs/campaigns.md) and writes DIR/campaign.csv,\n"
        "  DIR/campaign.json and the reports' plots; DIR/cases/NNNNN/ is each case's run.\n"
        "  Run again, it continues where it stopped: finished cases are not run again.\n\n"
        "  --out DIR          campaign directory (default runs/campaign-<name>)\n"
        "  --jobs N           cases at once on this machine (default: the CPUs)\n"
        "  --engine E         bench: each case a full multi-process hil run on its own\n"
        "                     instance; inproc: the same code in one process (loop/),\n"
        "                     hundreds of times faster (default: the file's, else bench)\n"
        "  --slurm[=OPTS]     submit the cases as a Slurm job array (sbatch OPTS, e.g.\n"
        "                     --slurm='--partition=batch --account=lab'), wait, collect;\n"
        "                     DIR, the scenario and hil must be on a shared filesystem\n"
        "  --tasks N          Slurm array tasks (default 16, at most the cases to run)\n"
        "  --cases LIST       run only these cases (e.g. 0,5,10-19); the others stay to do\n"
        "  --case-timeout S   a case running longer fails (and is retried once)\n"
        "  --retry-failed     run the cases that failed before again\n"
        "  --no-pin           bench engine: do not pin each of the N running cases to\n"
        "                     its own CPU (the default when N is at most the CPUs)\n"
        "  --quiet            no progress line\n\n"
        "exit status: 0 every case ok, 1 some failed or not run, 2 usage or campaign error,\n"
        "130 interrupted (run again to continue).\n"
        "example: hil campaign scenarios/campaigns/fig10-map.ini --engine inproc\n");
}

struct cmd {
    struct campaign c;
    char dir[1024];
    struct campaign_result *res;
    int *todo;  /* the cases this invocation runs, nrun of them */
    int lockfd; /* the campaign directory's lock, -1 before it is taken */
    char exe[1024];
    struct campaign_progress prog;
    enum campaign_engine engine;
    char runner[128];
    int64_t t0;
    int done_at_start;
    int nrun, ran; /* cases this invocation runs, and has finished */
    int64_t last_json, last_line;
    bool quiet, tty;
    int line_pct;
    char last_text[300];
};

static void print_progress(struct cmd *m, bool final)
{
    struct campaign_progress *p = &m->prog;
    int64_t now = hb_now_ns();
    p->elapsed_s = (now - m->t0) / 1e9;
    int finished = m->ran, left = m->nrun - m->ran;
    p->eta_s = finished > 0 && p->elapsed_s > 0 ? left * p->elapsed_s / finished : NAN;
    if (m->quiet)
        return;
    char eta[48] = "";
    if (isfinite(p->eta_s) && left > 0)
        snprintf(eta, sizeof eta, ", about %.0f s left", ceil(p->eta_s));
    char line[300];
    snprintf(line, sizeof line, "campaign %s: %d/%d done, %d failed, %d running, %.1f s%s",
             m->c.name, p->ok + p->failed, p->total, p->failed, p->running, p->elapsed_s, eta);
    if (m->tty) {
        fprintf(stderr, "\r%-100s%s", line, final ? "\n" : "");
        return;
    }
    if (!strcmp(line, m->last_text))
        return;
    /* Not a terminal (a log, CI): a line every 10 % or 30 s. */
    int pct = p->total ? 100 * (p->ok + p->failed) / p->total : 100;
    if (final || pct / 10 > m->line_pct / 10 || now - m->last_line > 30e9) {
        fprintf(stderr, "%s\n", line);
        snprintf(m->last_text, sizeof m->last_text, "%s", line);
        m->line_pct = pct;
        m->last_line = now;
    }
}

static void write_json(struct cmd *m, const char *state, const struct campaign_finding *f,
                       int nf)
{
    struct hb_err e;
    m->prog.state = state;
    m->prog.runner = m->runner;
    m->prog.engine = m->engine;
    if (campaign_write_json(&m->c, m->dir, m->res, &m->prog, f, nf, &e) < 0)
        fprintf(stderr, "hil campaign: %s\n", e.msg);
    m->last_json = hb_now_ns();
}

static void tail_file(const char *path, int lines)
{
    FILE *f = campaign_fopen_read(path);
    if (!f)
        return;
    char ring[8][400];
    int n = 0;
    char l[400];
    while (fgets(l, sizeof l, f))
        snprintf(ring[n++ % 8], sizeof ring[0], "%s", l);
    fclose(f);
    if (lines > 8)
        lines = 8;
    for (int i = n > lines ? n - lines : 0; i < n; i++)
        fprintf(stderr, "    | %s", ring[i % 8]);
}

static void report_failed(struct cmd *m, int i, const struct campaign_result *r)
{
    if (m->tty && !m->quiet)
        fprintf(stderr, "\r%-100s\r", "");
    fprintf(stderr, "hil campaign: case %d failed %s: %s\n    log: %s/%s\n", i,
            r->attempts > 1 ? "twice" : "", r->error, m->dir, r->log);
}

static void on_case(void *arg, int i, const struct campaign_result *r)
{
    struct cmd *m = arg;
    m->res[i] = *r;
    m->ran++;
    campaign_progress_count(&m->c, m->res, &m->prog);
    if (r->status == CAMPAIGN_FAILED)
        report_failed(m, i, r);
}

static struct campaign_exec *exec_of;

static void on_tick(void *arg)
{
    struct cmd *m = arg;
    if (exec_of)
        m->prog.running = exec_of->running;
    campaign_progress_count(&m->c, m->res, &m->prog);
    print_progress(m, false);
    /* campaign.json holds every case: rewriting it costs ~20 ms at 2000 cases, so
     * every 3 s. */
    if (hb_now_ns() - m->last_json > 3e9)
        write_json(m, "running", NULL, 0);
}

/* "0,5,10-19" into a mask of c->ncases. Returns 0 or -1. */
static int parse_cases(const char *s, bool *mask, int n)
{
    char buf[4096];
    snprintf(buf, sizeof buf, "%s", s);
    for (char *t = strtok(buf, ","); t; t = strtok(NULL, ",")) {
        char *end;
        long a = strtol(t, &end, 10), b = a;
        if (end == t)
            return -1;
        if (*end == '-') {
            char *e2;
            b = strtol(end + 1, &e2, 10);
            if (e2 == end + 1 || *e2)
                return -1;
        } else if (*end)
            return -1;
        if (a < 0 || b >= n || b < a)
            return -1;
        for (long i = a; i <= b; i++)
            mask[i] = true;
    }
    return 0;
}

static int self_exe(char *out, size_t len)
{
    ssize_t n = readlink("/proc/self/exe", out, len - 1);
    if (n < 0)
        return -1;
    out[n] = 0;
    return 0;
}

static void catch_signals(void)
{
    struct sigaction sa = {0};
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
}

/* The CPUs this process may run on. */
static int allowed_cpus(void)
{
    cpu_set_t set;
    return sched_getaffinity(0, sizeof set, &set) == 0 ? CPU_COUNT(&set) : 1;
}

/* What each Slurm array task runs: its slice of a todo list, through the pool. */
static int worker(const char *dir, const char *todo, int task, int tasks, int jobs,
                  enum campaign_engine eng, double timeout_s)
{
    struct hb_err e = {0};
    struct campaign c;
    if (campaign_plan_load(&c, dir, &e) < 0) {
        fprintf(stderr, "hil campaign --worker: %s\n", e.msg);
        return 2;
    }
    int *slice = NULL;
    int n = campaign_slurm_slice(todo, task, tasks, &slice, &e);
    if (n < 0) {
        fprintf(stderr, "hil campaign --worker: %s\n", e.msg);
        campaign_free(&c);
        return 2;
    }
    /* A case another submission finished meanwhile is not run again. */
    int k = 0;
    for (int j = 0; j < n; j++) {
        struct campaign_result r;
        if (slice[j] < 0 || slice[j] >= c.ncases) {
            fprintf(stderr, "hil campaign --worker: %s: case %d is not in the plan\n", todo,
                    slice[j]);
            free(slice);
            campaign_free(&c);
            return 2;
        }
        if (campaign_result_load(&c, dir, slice[j], &r, &e) != 1)
            slice[k++] = slice[j];
    }
    char exe[1024], host[64] = "";
    self_exe(exe, sizeof exe);
    gethostname(host, sizeof host);
    printf("hil campaign --worker: task %d of %d on %s: %d cases (%d of its slice done "
           "before), %d at once, engine %s\n",
           task, tasks, host, k, n - k, jobs, campaign_engine_name(eng));
    fflush(stdout);
    catch_signals();
    /* Pinned only where Slurm gave the task exactly its CPUs: without task affinity
     * every task sees the whole node, and two tasks would pin to the same cores. */
    struct campaign_exec x = {.c = &c,
                              .dir = dir,
                              .engine = eng,
                              .jobs = jobs,
                              .case_timeout_s = timeout_s,
                              .hil_exe = exe,
                              .todo = slice,
                              .ntodo = k,
                              .stop = &camp_stop,
                              .pin =
                                  eng == CAMPAIGN_BENCH && jobs > 1 && jobs == allowed_cpus()};
    int rc = campaign_exec_run(&x, &e);
    printf("hil campaign --worker: task %d: %d ok, %d failed, %d retried%s\n", task, x.ok,
           x.failed, x.retried, rc == -ECANCELED ? ", stopped (signal)" : "");
    if (rc < 0 && rc != -ECANCELED)
        fprintf(stderr, "hil campaign --worker: %s\n", e.msg);
    free(slice);
    campaign_free(&c);
    return rc == 0 ? 0 : 1;
}

/* Submits (or re-attaches to) the Slurm job and waits for it. Returns 0 when the job
 * has ended, 1 on an error (printed), 130 when interrupted (the job keeps running). */
static int run_slurm(struct cmd *m, const int *todo, int ntodo, const char *opts, int tasks,
                     double timeout_s, const char *exe)
{
    struct hb_err e = {0};
    char job[64];
    campaign_slurm_job(m->dir, job, sizeof job);
    int act = job[0] ? campaign_slurm_active(job, &e) : 0;
    if (act < 0) {
        fprintf(stderr, "hil campaign: %s\n", e.msg);
        return 1;
    }
    if (act > 0) {
        fprintf(stderr,
                "hil campaign: Slurm job %s of this campaign is still queued or "
                "running: waiting for it\n",
                job);
    } else {
        struct campaign_slurm s = {.dir = m->dir,
                                   .hil_exe = exe,
                                   .sbatch_opts = opts,
                                   .tasks = tasks,
                                   .engine = m->engine,
                                   .case_timeout_s = timeout_s,
                                   .todo = todo,
                                   .ntodo = ntodo};
        if (campaign_slurm_submit(&s, job, sizeof job, &e) < 0) {
            fprintf(stderr, "hil campaign: %s\n", e.msg);
            return 1;
        }
        fprintf(stderr, "hil campaign: submitted Slurm job %s: %d cases in %d array tasks\n",
                job, ntodo, tasks < ntodo ? tasks : ntodo);
    }
    snprintf(m->runner, sizeof m->runner, "slurm job %s", job);
    /* Wait: the results appear in DIR as the tasks finish cases. */
    int fails = 0;
    for (;;) {
        for (int k = 0; k < ntodo; k++) {
            int i = todo[k];
            if (m->res[i].status != CAMPAIGN_TODO)
                continue;
            struct campaign_result r;
            if (campaign_result_load(&m->c, m->dir, i, &r, &e) == 1) {
                m->res[i] = r;
                m->ran++;
                if (r.status == CAMPAIGN_FAILED)
                    report_failed(m, i, &r);
            }
        }
        campaign_progress_count(&m->c, m->res, &m->prog);
        act = campaign_slurm_active(job, &e);
        if (act < 0) {
            /* The controller may be briefly unreachable; give up after a minute. */
            if (++fails > 30) {
                fprintf(stderr,
                        "hil campaign: %s\nhil campaign: job %s may still run; run "
                        "the same command again to wait for it\n",
                        e.msg, job);
                return 1;
            }
        } else
            fails = 0;
        m->prog.running = act > 0 ? act : 0;
        print_progress(m, false);
        write_json(m, "waiting for Slurm", NULL, 0);
        if (act == 0)
            break;
        if (camp_stop) {
            print_progress(m, true);
            fprintf(stderr,
                    "hil campaign: interrupted; Slurm job %s keeps running: run the "
                    "same command again to wait for it and collect it, or `scancel %s`\n",
                    job, job);
            return 130;
        }
        for (int t = 0; t < 20 && !camp_stop; t++)
            hb_sleep_ns(100000000);
    }
    /* The last results, written just before the job left the queue. */
    for (int k = 0; k < ntodo; k++) {
        struct campaign_result r;
        if (m->res[todo[k]].status == CAMPAIGN_TODO &&
            campaign_result_load(&m->c, m->dir, todo[k], &r, &e) == 1) {
            m->res[todo[k]] = r;
            m->ran++;
        }
    }
    campaign_progress_count(&m->c, m->res, &m->prog);
    return 0;
}

/* The command line (parse_opts reads it). */
struct opts {
    const char *file; /* CAMPAIGN.ini */
    const char *out, *engine, *slurm_opts, *cases, *wdir, *todo_file;
    bool slurm, retry_failed, quiet, no_pin;
    int jobs, tasks, task;
    double timeout_s;
    enum campaign_engine eng; /* --engine's, when it is given */
};

/* What the option table cannot check: the engine's name, a worker's options, one campaign file
 * otherwise (o->file); --jobs defaults to the CPUs. Returns -1 when the command goes
 * on, else the exit status 2 (the usage error printed). */
static int check_opts(struct opts *o, int argc, char **argv, int first)
{
    o->eng = CAMPAIGN_BENCH;
    if (o->engine && campaign_engine_parse(o->engine, &o->eng) < 0) {
        fprintf(stderr, "hil campaign: --engine %s: expected bench or inproc\n", o->engine);
        return 2;
    }
    if (o->jobs == 0) {
        long n = sysconf(_SC_NPROCESSORS_ONLN);
        o->jobs = n > 0 ? (int)n : 1;
    }
    if (o->wdir) {
        if (!o->todo_file || o->task < 0 || !o->engine) {
            fprintf(stderr, "hil campaign --worker DIR needs --todo FILE --task I --tasks N "
                            "--engine E\n");
            return 2;
        }
        return -1;
    }
    if (first != argc - 1) {
        fprintf(stderr, "hil campaign: expected one CAMPAIGN.ini\n");
        usage(stderr);
        return 2;
    }
    o->file = argv[first];
    return -1;
}

/* Reads the command line into o and checks it (check_opts). Returns -1 when the
 * command goes on, as a campaign (o->file) or as a Slurm task's worker (o->wdir),
 * else its exit status: 0 after --help, 2 after a usage error (printed). */
static int take_slurm(void *arg, const char *v, char *err, size_t errlen)
{
    (void)err, (void)errlen;
    struct opts *o = arg;
    o->slurm = true;
    o->slurm_opts = v;
    return 0;
}

static int take_seconds(void *arg, const char *v, char *err, size_t errlen)
{
    char *end;
    double t = strtod(v, &end);
    if (!v[0] || *end || !(t >= 0)) {
        snprintf(err, errlen, "expected seconds >= 0");
        return -EINVAL;
    }
    *(double *)arg = t;
    return 0;
}

static int parse_opts(int argc, char **argv, struct opts *o)
{
    memset(o, 0, sizeof *o);
    o->tasks = 16;
    o->task = -1;
    struct cliopt_range jobs = {&o->jobs, 1, 1024}, tasks = {&o->tasks, 1, 100000};
    const struct cliopt opts[] = {
        {"out", 'o', CLIOPT_STR, &o->out, NULL, NULL},
        {"jobs", 'j', CLIOPT_CALL, NULL, cliopt_int_in, &jobs},
        {"engine", 'E', CLIOPT_STR, &o->engine, NULL, NULL},
        {"slurm", 0, CLIOPT_CALL_OPT, NULL, take_slurm, o},
        {"tasks", 'T', CLIOPT_CALL, NULL, cliopt_int_in, &tasks},
        {"cases", 'C', CLIOPT_STR, &o->cases, NULL, NULL},
        {"case-timeout", 't', CLIOPT_CALL, NULL, take_seconds, &o->timeout_s},
        {"retry-failed", 0, CLIOPT_FLAG, &o->retry_failed, NULL, NULL},
        {"no-pin", 0, CLIOPT_FLAG, &o->no_pin, NULL, NULL},
        {"quiet", 'q', CLIOPT_FLAG, &o->quiet, NULL, NULL},
        {"worker", 0, CLIOPT_STR, &o->wdir, NULL, NULL},
        {"todo", 0, CLIOPT_STR, &o->todo_file, NULL, NULL},
        {"task", 0, CLIOPT_CALL, NULL, cliopt_int, &o->task},
        {0}};
    int first = cliopt_parse("hil campaign", argc, argv, opts, usage);
    if (first < 0)
        return first == CLIOPT_HELP ? 0 : 2;
    return check_opts(o, argc, argv, first);
}

/* Makes m->dir and locks it (waiting a while for a killed run's processes), refuses it
 * when it holds another campaign and writes this one's plan. Returns 0 or -1 (printed). */
static int claim_dir(struct cmd *m)
{
    struct hb_err e = {0};
    int rc = outdir_mkdirs(m->dir);
    if (rc < 0) {
        fprintf(stderr, "hil campaign: cannot create %s: %s\n", m->dir, strerror(-rc));
        return -1;
    }
    if (campaign_lock(m->dir, 0, &m->lockfd, &e) < 0) {
        /* A killed run's processes may still be stopping (they end with it). */
        fprintf(stderr, "hil campaign: %s; waiting up to 60 s\n", e.msg);
        if (campaign_lock(m->dir, 60, &m->lockfd, &e) < 0) {
            fprintf(stderr, "hil campaign: %s\n", e.msg);
            return -1;
        }
    }
    if (campaign_plan_compare(&m->c, m->dir, &e) < 0) {
        fprintf(stderr, "hil campaign: %s; choose another --out\n", e.msg);
        return -1;
    }
    if (campaign_plan_write(&m->c, m->dir, &e) < 0) {
        fprintf(stderr, "hil campaign: %s\n", e.msg);
        return -1;
    }
    return 0;
}

/* Sets case i's result.json aside as result-invalid.json (it cannot be read) or
 * result-failed.json (a failure run again), and forgets the result. Returns 0 or -1
 * (printed). */
static int set_aside(struct cmd *m, int i, bool invalid)
{
    /* The file is set aside, so that the case is to do for this process and for
     * Slurm's tasks alike: a result that cannot be read is none (rename moves a
     * link, not what it points to), and a failure run again is kept. */
    char cd[32], from[1300], to[1300];
    campaign_case_dir(i, cd, sizeof cd);
    snprintf(from, sizeof from, "%s/%s/result.json", m->dir, cd);
    snprintf(to, sizeof to, "%s/%s/result-%s.json", m->dir, cd, invalid ? "invalid" : "failed");
    if (rename(from, to) < 0) {
        fprintf(stderr, "hil campaign: %s: %s\n", from, strerror(errno));
        return -1;
    }
    memset(&m->res[i], 0, sizeof m->res[i]);
    return 0;
}

/* Reads the results there are into m->res and lists the cases to run in m->todo
 * (m->nrun): those of --cases (every case without it) that have none, and with
 * --retry-failed those that failed; counts m->done_at_start. Returns 0 or -1
 * (printed). */
static int select_todo(struct cmd *m, const struct opts *o)
{
    struct hb_err e = {0};
    bool *mask = calloc((size_t)m->c.ncases, sizeof *mask);
    if (!mask) {
        fprintf(stderr, "hil campaign: out of memory\n");
        return -1;
    }
    int ret = -1;
    if (o->cases) {
        if (parse_cases(o->cases, mask, m->c.ncases) < 0) {
            fprintf(stderr,
                    "hil campaign: --cases %s: expected case numbers 0 to %d, e.g. "
                    "0,5,10-19\n",
                    o->cases, m->c.ncases - 1);
            goto out;
        }
    } else
        for (int i = 0; i < m->c.ncases; i++)
            mask[i] = true;
    for (int i = 0; i < m->c.ncases; i++) {
        int rc = campaign_result_load(&m->c, m->dir, i, &m->res[i], &e);
        if (rc == -ENOTDIR) {
            fprintf(stderr, "hil campaign: %s\n", e.msg);
            goto out;
        }
        bool invalid = rc < 0;
        bool again = mask[i] && o->retry_failed && m->res[i].status == CAMPAIGN_FAILED;
        if (invalid)
            fprintf(stderr,
                    "hil campaign: %s: not a result of case %d; the case is to do again (the "
                    "file is kept as result-invalid.json)\n",
                    e.msg, i);
        if (invalid || again) {
            if (set_aside(m, i, invalid) < 0)
                goto out;
            rc = 0;
        }
        if (mask[i] && (rc == 0 || again))
            m->todo[m->nrun++] = i;
        else if (rc == 1)
            m->done_at_start++;
    }
    ret = 0;
out:
    free(mask);
    return ret;
}

/* Loads and checks the campaign of o->file, claims its directory (claim_dir) and finds
 * the cases to run (select_todo). Returns 0, or -1 with the error printed (exit status
 * 2); finish frees what it made, also after an error. */
static int prepare(struct cmd *m, const struct opts *o)
{
    struct hb_err e = {0};
    /* Before anything is made: the directory's name goes into the Slurm script, the
     * terminal's lines and campaign.csv. */
    if (o->out && (o->slurm ? campaign_slurm_path_check("--out", o->out, &e)
                            : campaign_text_check("--out", o->out, &e)) < 0) {
        fprintf(stderr, "hil campaign: %s\n", e.msg);
        return -1;
    }
    if (campaign_load(&m->c, o->file, &e) < 0) {
        fprintf(stderr, "hil campaign: %s\n", e.msg);
        return -1;
    }
    m->engine = o->engine ? o->eng : m->c.engine_given ? m->c.engine : CAMPAIGN_BENCH;
    /* Every case is checked before anything runs. */
    if (campaign_check(&m->c, m->engine, &e) < 0) {
        fprintf(stderr, "hil campaign: %s\n", e.msg);
        return -1;
    }
    if (o->out)
        snprintf(m->dir, sizeof m->dir, "%s", o->out);
    else
        snprintf(m->dir, sizeof m->dir, "runs/campaign-%.*s", (int)sizeof m->c.name - 1,
                 m->c.name);
    if (claim_dir(m) < 0)
        return -1;
    m->res = calloc((size_t)m->c.ncases, sizeof *m->res);
    m->todo = calloc((size_t)m->c.ncases, sizeof *m->todo);
    if (!m->res || !m->todo) {
        fprintf(stderr, "hil campaign: out of memory\n");
        return -1;
    }
    if (select_todo(m, o) < 0)
        return -1;
    if (self_exe(m->exe, sizeof m->exe) < 0) {
        fprintf(stderr, "hil campaign: cannot find my own executable: %s\n", strerror(errno));
        return -1;
    }
    return 0;
}

/* Runs m->todo on this machine, o->jobs at once; the bench engine's cases each pinned
 * to a CPU when they fit the CPUs (unless --no-pin). Returns 0, 1 (an error, printed)
 * or 130 (interrupted). */
static int run_local(struct cmd *m, const struct opts *o)
{
    struct hb_err e = {0};
    bool pin =
        m->engine == CAMPAIGN_BENCH && o->jobs > 1 && !o->no_pin && o->jobs <= allowed_cpus();
    snprintf(m->runner, sizeof m->runner, "local, %d jobs%s", o->jobs,
             pin ? " pinned to CPUs" : "");
    struct campaign_exec x = {.c = &m->c,
                              .dir = m->dir,
                              .engine = m->engine,
                              .jobs = o->jobs,
                              .case_timeout_s = o->timeout_s,
                              .hil_exe = m->exe,
                              .todo = m->todo,
                              .ntodo = m->nrun,
                              .stop = &camp_stop,
                              .on_case = on_case,
                              .on_tick = on_tick,
                              .arg = m,
                              .pin = pin};
    exec_of = &x;
    int rc = campaign_exec_run(&x, &e);
    exec_of = NULL;
    m->prog.running = 0;
    if (rc == -ECANCELED)
        return 130;
    if (rc < 0) {
        fprintf(stderr, "hil campaign: %s\n", e.msg);
        return 1;
    }
    return 0;
}

/* Says what it runs and runs the cases to do: as a Slurm job with --slurm, else here
 * (run_local). Returns 0, 1 (an error, printed) or 130 (interrupted). */
static int run(struct cmd *m, const struct opts *o)
{
    campaign_progress_count(&m->c, m->res, &m->prog);
    printf("campaign %s: %d cases (%s), engine %s: %d done before, %d to run%s%s\n", m->c.name,
           m->c.ncases, m->c.scenario, campaign_engine_name(m->engine), m->done_at_start,
           m->nrun, o->slurm ? " on Slurm" : "", "");
    fflush(stdout);
    catch_signals();
    m->t0 = hb_now_ns();
    if (m->nrun > 0 && o->slurm)
        return run_slurm(m, m->todo, m->nrun, o->slurm_opts, o->tasks, o->timeout_s, m->exe);
    if (m->nrun > 0)
        return run_local(m, o);
    snprintf(m->runner, sizeof m->runner, "none (every case was done)");
    return 0;
}

/* The failed cases with their logs, the first few in full. */
static void show_failed(const struct cmd *m)
{
    int shown = 0;
    for (int i = 0; i < m->c.ncases; i++) {
        const struct campaign_result *r = &m->res[i];
        if (r->status != CAMPAIGN_FAILED)
            continue;
        if (shown++ < 5) {
            char lp[1300];
            fprintf(stderr, "failed: case %d after %d attempts: %s\n  log %s/%s:\n", i,
                    r->attempts, r->error, m->dir, r->log);
            snprintf(lp, sizeof lp, "%s/%s", m->dir, r->log);
            tail_file(lp, 6);
        }
    }
    if (shown > 5)
        fprintf(stderr, "... and %d more failed cases (campaign.csv, column status)\n",
                shown - 5);
}

/* The exit status after run returned run_rc: 130 interrupted, 1 for an error, a failed
 * case or a case not run (saying why), else 0. */
static int exit_status(const struct cmd *m, int run_rc)
{
    if (run_rc == 130) {
        fprintf(stderr, "hil campaign: interrupted; run the same command again to continue\n");
        return 130;
    }
    if (run_rc)
        return 1;
    if (m->ran < m->nrun) {
        fprintf(stderr,
                "hil campaign: %d cases were not run (a cancelled Slurm job or a "
                "task that died: %s/slurm/task-*.out); run the same command again "
                "to run them\n",
                m->nrun - m->ran, m->dir);
        return 1;
    }
    return m->prog.failed ? 1 : 0;
}

/* Writes campaign.csv, the reports and campaign.json, also of an interrupted campaign
 * (what is done so far), and prints the findings, the failed cases and the totals.
 * run_rc is what run returned. Returns the exit status. */
static int report(struct cmd *m, int run_rc)
{
    struct hb_err e = {0};
    campaign_progress_count(&m->c, m->res, &m->prog);
    print_progress(m, true);
    static struct campaign_finding f[CAMPAIGN_MAX_REPORTS];
    int nf = 0;
    if (campaign_write_csv(&m->c, m->dir, m->res, &e) < 0)
        fprintf(stderr, "hil campaign: %s\n", e.msg);
    nf = campaign_reports(&m->c, m->dir, m->res, f, &e);
    if (nf < 0) {
        fprintf(stderr, "hil campaign: reports: %s\n", e.msg);
        nf = 0;
    }
    const char *state = run_rc == 130 ? "interrupted" : m->prog.todo ? "incomplete" : "done";
    write_json(m, state, f, nf);
    for (int k = 0; k < nf; k++)
        printf("%s\n", f[k].text);
    show_failed(m);
    printf("campaign %s: %d cases: %d ok, %d failed, %d not run; engine %s, %s, %.1f s: "
           "%s/campaign.csv, %s/campaign.json\n",
           m->c.name, m->prog.total, m->prog.ok, m->prog.failed, m->prog.todo,
           campaign_engine_name(m->engine), m->runner, m->prog.elapsed_s, m->dir, m->dir);
    return exit_status(m, run_rc);
}

/* Frees what prepare made and unlocks the campaign directory. */
static void finish(struct cmd *m)
{
    free(m->todo);
    free(m->res);
    campaign_free(&m->c);
    if (m->lockfd >= 0)
        close(m->lockfd);
}

int hil_cmd_campaign(int argc, char **argv)
{
    struct opts o;
    int rc = parse_opts(argc, argv, &o);
    if (rc >= 0)
        return rc;
    if (o.wdir)
        return worker(o.wdir, o.todo_file, o.task, o.tasks, o.jobs, o.eng, o.timeout_s);
    static struct cmd M;
    struct cmd *m = &M;
    memset(m, 0, sizeof *m);
    m->quiet = o.quiet;
    m->tty = isatty(2);
    m->lockfd = -1;
    int ret = 2;
    if (prepare(m, &o) == 0)
        ret = report(m, run(m, &o));
    finish(m);
    return ret;
}
