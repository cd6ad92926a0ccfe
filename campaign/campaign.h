/* campaign: one scenario run over many cases (gain maps, fault matrices, Monte Carlo
 * tolerance studies), on this machine or as a Slurm job array, resumable.
 *
 * A campaign file (INI, docs/campaigns.md) names a base scenario and the axes that
 * make its cases:
 *   [campaign]  scenario = FILE (relative to the campaign file), metrics = keys of
 *               summary.json to collect, optional name and engine (bench | inproc);
 *   [set]       scenario keys fixed for every case (sec.key = value);
 *   [grid]      sec.key = v1, v2, ...  or  start:step:stop (inclusive); several keys
 *               that move together: a.k|b.k = x1|y1, x2|y2;
 *   [faults]    a fault matrix: kind = k1, k2, ...; start_s = ...; the magnitudes of
 *               the kinds that have one (limit_v, delay_ms, sigma_m, p); end_s and
 *               channel for every row; section = the [fault.NAME] it fills
 *               (default fault.campaign);
 *   [random]    samples = N, seed = S, sec.key = uniform(lo, hi) | uniform(nom +- tol)
 *               | uniform(nom +- pct%) | normal(mean, sd): each sample draws every key
 *               from a counter-based generator keyed by (seed, sample, key), so a
 *               campaign replays exactly, whatever ran it and in whatever order;
 *   [heatmap], [matrix], [histogram], [crossing], [curve] (each also as [KIND.NAME]): the
 *               reports and plots written after the run.
 * The cases are the product grid x fault rows x samples, first axis outermost.
 *
 * Lifecycle: campaign_load parses and expands (all cases in memory), campaign_check
 * loads every case's scenario as `hil run` would (so a bad value fails before
 * anything runs, naming the campaign line and the case), then the caller runs the
 * cases through campaign_exec (campaign/exec.c, a pool of child processes) or a
 * Slurm array (campaign/slurm.c), and writes the results with the functions of
 * campaign/report.c. Single-threaded; nothing here prints.
 *
 * On disk, under the campaign directory DIR:
 *   plan.json            the expanded cases (what a Slurm task or a resumed run reads)
 *   cases/NNNNN/         one run directory per case: a full `hil run` directory
 *                        (bench) or summary.json, scenario.ini, params.ini (inproc);
 *                        attempt-A.log per attempt, attempts.log (one line per start)
 *                        and result.json, written last and atomically: a case is done
 *                        exactly when its result.json exists
 *   campaign.csv, campaign.json, *.png   the results, progress and reports
 *
 *     struct campaign c;
 *     if (campaign_load(&c, "scenarios/campaigns/fig10-map.ini", &e) < 0 ||
 *         campaign_check(&c, CAMPAIGN_INPROC, &e) < 0) die(e.msg);
 *     ... c.ncases, c.cases[i].set[...] ...
 *     campaign_free(&c);
 */
#ifndef HIL_CAMPAIGN_CAMPAIGN_H
#define HIL_CAMPAIGN_CAMPAIGN_H

#include <signal.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>

#include "common/err.h"

#define CAMPAIGN_MAX_COLUMNS 24 /* value columns of a case */
#define CAMPAIGN_MAX_METRICS 24
#define CAMPAIGN_MAX_VALUES 400 /* values of one grid axis */
#define CAMPAIGN_MAX_SETS 56    /* --set of one case (hil run takes 62) */
#define CAMPAIGN_MAX_REPORTS 12
#define CAMPAIGN_MAX_CASES 200000
#define CAMPAIGN_NAME_MAX 96

enum campaign_engine { CAMPAIGN_BENCH, CAMPAIGN_INPROC };

enum campaign_report_kind {
    CAMPAIGN_HEATMAP,   /* metric over two grid axes */
    CAMPAIGN_MATRIX,    /* table: rows x columns of axes, cells of metrics */
    CAMPAIGN_HISTOGRAM, /* a metric's distribution, yield against a limit */
    CAMPAIGN_CROSSING,  /* first value along an axis where one case is worse than another */
    CAMPAIGN_CURVE,     /* a metric against a numeric axis, a curve per value of another */
};

struct campaign_report {
    enum campaign_report_kind kind;
    char name[64];                   /* the section's NAME, "" for the plain [heatmap] */
    char metric[64];                 /* heatmap, histogram, crossing */
    char x[CAMPAIGN_NAME_MAX];       /* heatmap x axis; crossing: the axis along which */
    char y[CAMPAIGN_NAME_MAX];       /* heatmap y axis; curve: the series axis ("": one) */
    char rows[3][CAMPAIGN_NAME_MAX]; /* matrix: row axes (outer first) */
    int nrows;
    char cols[CAMPAIGN_NAME_MAX]; /* matrix: column axis ("" for one column) */
    char cells[4][64];            /* matrix: metrics shown in each cell */
    int ncells;
    bool have_limit;
    double limit; /* histogram: a case passes when metric <= limit */
    int bins;     /* histogram */
    /* crossing: the first value along x where metric(worse) > metric(than) */
    char worse_col[CAMPAIGN_NAME_MAX], worse_val[64];
    char than_col[CAMPAIGN_NAME_MAX], than_val[64];
    int line; /* campaign file line of the section's first key, for messages */
};

struct campaign_case {
    char **val; /* ncolumns values, as passed to the scenario (exact text) */
    char **set; /* "sec.key=value", [set] first, then the axes' */
    int nset;
};

struct campaign {
    char path[512]; /* the campaign file */
    char name[128];
    char scenario[1024]; /* the base scenario, absolute */
    bool engine_given;   /* [campaign] engine was set */
    enum campaign_engine engine;
    char metrics[CAMPAIGN_MAX_METRICS][64];
    int nmetrics;
    char columns[CAMPAIGN_MAX_COLUMNS][CAMPAIGN_NAME_MAX];
    int ncolumns;
    int random_from; /* first random column (== ncolumns when there is none) */
    long samples;    /* random samples (1 without [random]) */
    struct campaign_report reports[CAMPAIGN_MAX_REPORTS];
    int nreports;
    struct campaign_case *cases;
    int ncases;
};

/* Parses the campaign file and expands its cases. Returns 0, or negative errno with
 * "file:line: [section] key = 'value': why" (or "file: why") in e. */
int campaign_load(struct campaign *c, const char *path, struct hb_err *e);

/* Loads every case's scenario with its sets, as `hil run` does, and checks what the
 * engine needs (inproc: lockstep and the shmwire driver; it is the loop of loop/).
 * Returns 0 or -EINVAL naming the case, its values and the scenario's message. */
int campaign_check(const struct campaign *c, enum campaign_engine eng, struct hb_err *e);

/* The column index of name, or -1. */
int campaign_column(const struct campaign *c, const char *name);

/* The index of a metric, or -1. */
int campaign_metric(const struct campaign *c, const char *name);

/* Whether key is one summary.json can have (the list both engines write). */
bool campaign_summary_key(const char *key);

/* The JSON type of a summary.json key's value when it is not null. */
enum campaign_summary_type {
    CAMPAIGN_SUM_UNKNOWN, /* not a summary.json key */
    CAMPAIGN_SUM_NUMBER,
    CAMPAIGN_SUM_BOOL,
    CAMPAIGN_SUM_STRING,
    CAMPAIGN_SUM_LIST, /* an array: never a metric */
};
enum campaign_summary_type campaign_summary_type(const char *key);

/* A text file of the campaign's own to read (a case's log), or NULL: a symbolic link
 * is not followed (O_NOFOLLOW). */
FILE *campaign_fopen_read(const char *path);

/* A JSON file that the campaign wrote itself into DIR and reads back (plan.json, a
 * case's result.json or summary.json), rel below dir: a symbolic link, at the file or
 * at a directory between dir and it, is refused, not followed, and so is a file of
 * another user's (common/infile.h, infile_read_own); a parse error names the line and
 * column, never the text there. Returns 0 (*out set, the caller's to json_decref),
 * -ENOENT (no such file), -ENOTDIR (a directory on the way is a link), or another
 * negative errno (the file: -ELOOP a link, -EPERM another user's, -EINVAL not JSON)
 * with why in e. */
struct json_t;
int campaign_json_read(const char *dir, const char *rel, struct json_t **out,
                       struct hb_err *e);

/* The expanded campaign as DIR/plan.json (atomic). Returns 0 or negative errno. */
int campaign_plan_write(const struct campaign *c, const char *dir, struct hb_err *e);

/* Reads DIR/plan.json into c (cases, columns, metrics, scenario; no reports). What a
 * Slurm task runs from. Returns 0, -ENOENT, or -EINVAL for a malformed plan. */
int campaign_plan_load(struct campaign *c, const char *dir, struct hb_err *e);

/* 0 when DIR has no plan.json or the same cases (scenario, sets); -EEXIST naming the
 * first difference when DIR holds another campaign. */
int campaign_plan_compare(const struct campaign *c, const char *dir, struct hb_err *e);

void campaign_free(struct campaign *c);

/* Engine names: "bench", "inproc". campaign_engine_parse returns 0 or -EINVAL. */
const char *campaign_engine_name(enum campaign_engine eng);
int campaign_engine_parse(const char *s, enum campaign_engine *out);

/* Refuses a path or name with a control character (a byte below 0x20, or 0x7f): one
 * in a line of the Slurm job script ends the line, and the rest of it is a command
 * (quoting cannot protect a comment), and one in a terminal's or campaign.csv's line
 * forges lines. Returns 0, or -EINVAL with 'WHAT "TEXT": a newline (byte 0x0a) at
 * character N ...' in e, TEXT with its control characters written as \n, \t, \xNN. */
int campaign_text_check(const char *what, const char *s, struct hb_err *e);

/* A number as the shortest text that reads back to the same double (at most 17
 * significant digits); "nan"/"inf" as such. Returns buf. */
char *campaign_fmt_num(double v, char *buf, size_t len);

/* ------------------------------------------------------------------------------ */
/* Results of cases (campaign/result.c). */

enum campaign_status { CAMPAIGN_TODO, CAMPAIGN_OK, CAMPAIGN_FAILED };

struct campaign_result {
    enum campaign_status status;
    int attempts;
    enum campaign_engine engine;
    double wall_s; /* the last attempt's, fork to exit */
    char host[64];
    char log[128];   /* relative to DIR: the last attempt's log */
    char error[256]; /* failed: the last line of that log (or what went wrong) */
    /* metric values as text: numbers (campaign_fmt_num), true/false, "" for null or
     * absent */
    char metric[CAMPAIGN_MAX_METRICS][40];
};

/* "cases/NNNNN", the case's directory relative to DIR. */
void campaign_case_dir(int i, char *out, size_t len);

/* Reads DIR/cases/NNNNN/result.json (campaign_json_read). Returns 1 (r filled; a case
 * that was ok and whose summary.json no longer gives its metrics is failed, with why),
 * 0 (no result.json: the case is to do), or -EINVAL for a file there that is not a
 * whole result of this case (not JSON, a key missing or of another type, another
 * case's number, a status that is neither ok nor failed, a link, not ours), with why
 * in e: the caller sets it aside and the case is to do (docs/campaigns.md); -ENOTDIR
 * when the case's directory is a symbolic link (nothing in it is touched). */
int campaign_result_load(const struct campaign *c, const char *dir, int i,
                         struct campaign_result *r, struct hb_err *e);

/* Writes the case's result.json atomically (write to a temporary file, rename).
 * Returns 0 or negative errno. */
int campaign_result_write(const struct campaign *c, const char *dir, int i,
                          const struct campaign_result *r, struct hb_err *e);

/* Fills r's metrics from case i's summary.json in dir (campaign_json_read). Returns 0,
 * -ENOENT (none written), -EINVAL (not one we can read, or a metric of another type
 * than its key's), or -ENODATA when the run had no motion (fe_peak_um null: no frame
 * in the following error's window), which makes the case failed, not ok. */
int campaign_result_metrics(const struct campaign *c, const char *dir, int i,
                            struct campaign_result *r, struct hb_err *e);

/* Runs case i in this process with loop/ (the inproc engine): loads its scenario,
 * writes casedir/scenario.ini, params.ini and summary.json (the keys `hil run` writes,
 * with "engine": "inproc"). Returns 0 or negative errno. */
int campaign_inproc_case(const struct campaign *c, int i, const char *casedir,
                         struct hb_err *e);

/* ------------------------------------------------------------------------------ */
/* Running cases here (campaign/exec.c): a pool of at most `jobs` child processes.
 * A bench case is `hil run` on its own instance, in its case directory; an inproc case
 * a fork that calls campaign_inproc_case. A case that fails (exit status, signal,
 * summary.json missing, --case-timeout) is run once more at once; failing again, it is
 * done with status failed and its last log. A run without motion (-ENODATA from
 * campaign_result_metrics) fails at once: running it again would say the same.
 * Children die with the pool's process (PR_SET_PDEATHSIG). The pool blocks SIGCHLD
 * while it runs; the caller's SIGINT and SIGTERM handlers set *stop, upon which running
 * cases get SIGTERM, are waited for and stay to do. The hooks run in the calling
 * process. */

struct campaign_exec {
    const struct campaign *c;
    const char *dir; /* the campaign directory */
    enum campaign_engine engine;
    int jobs;
    double case_timeout_s; /* 0: none */
    const char *hil_exe;   /* bench: the hil executable (its daemons beside it) */
    const int *todo;       /* the cases to run, in order */
    int ntodo;
    const volatile sig_atomic_t *stop; /* may be NULL */
    /* Pin slot k's case (a bench: all its processes) to the k-th CPU this process may
     * use: one bench then hands its frames over on one core instead of competing with
     * the other benches for both. Only when jobs <= those CPUs. */
    bool pin;
    char host[64]; /* recorded in results; "" fills in gethostname */
    void (*on_case)(void *arg, int i, const struct campaign_result *r); /* a case done */
    void (*on_tick)(void *arg); /* about twice a second, and at the end */
    void *arg;
    /* counts of this run, readable from the hooks */
    int ok, failed, running, retried, interrupted;
};

/* Runs x->todo. Returns 0 when every case is done (ok or failed), -ECANCELED when
 * *stop ended it early, another negative errno (in e) when a case could not be
 * started. */
int campaign_exec_run(struct campaign_exec *x, struct hb_err *e);

/* Locks DIR/campaign.lock (flock), waiting up to wait_s while another campaign, or
 * what a killed one started, still holds it. The descriptor is inherited by every
 * case's processes on purpose. Returns 0 (*fd set), -EBUSY naming the holder, or
 * negative errno. */
int campaign_lock(const char *dir, double wait_s, int *fd, struct hb_err *e);

/* ------------------------------------------------------------------------------ */
/* Slurm (campaign/slurm.c): the campaign as a job array. Each array task runs
 * `hil campaign --worker DIR --todo FILE --task $SLURM_ARRAY_TASK_ID --tasks N`, that
 * is the cases at positions task, task + N, ... of the todo list, through the same
 * pool (as many at once as $SLURM_CPUS_PER_TASK). The submitting command waits for the
 * job and collects the results from DIR, which every node must see under the same
 * path, as the hil executable and the scenario. sbatch, squeue and scancel are found
 * on PATH; SLURM_CONF and the user's options choose the cluster. */

struct campaign_slurm {
    const char *dir;
    const char *hil_exe;
    const char *sbatch_opts; /* extra sbatch options, split at blanks; NULL or "" none */
    int tasks;               /* array tasks (at most ntodo) */
    enum campaign_engine engine;
    double case_timeout_s;
    const int *todo;
    int ntodo;
};

/* A path the job script and sbatch's --output take: campaign_text_check's, and no
 * backslash (Slurm then expands no %A or %a in --output, and every array task writes
 * the same file). Returns 0, or -EINVAL naming what and why. */
int campaign_slurm_path_check(const char *what, const char *path, struct hb_err *e);

/* Writes DIR/slurm/todo-K.txt and job-K.sh, submits with `sbatch --parsable`, records
 * DIR/slurm/job (the job id). Returns 0 with the job id, or negative errno with what
 * sbatch said. */
int campaign_slurm_submit(const struct campaign_slurm *s, char *jobid, size_t len,
                          struct hb_err *e);

/* Array tasks of the job still pending or running (squeue), 0 when it has ended, or
 * negative errno when squeue fails. */
int campaign_slurm_active(const char *jobid, struct hb_err *e);

/* The job id DIR/slurm/job records, "" when none. */
void campaign_slurm_job(const char *dir, char *jobid, size_t len);

/* The slice of a todo file that array task `task` of `tasks` runs (positions task,
 * task + tasks, ...). Returns the count (*out malloc'd) or negative errno. */
int campaign_slurm_slice(const char *todo_path, int task, int tasks, int **out,
                         struct hb_err *e);

/* ------------------------------------------------------------------------------ */
/* Results and reports (campaign/report.c). */

struct campaign_progress {
    const char *state;  /* "running", "waiting for Slurm", "done", "interrupted", ... */
    const char *runner; /* "local, 2 jobs", "slurm job 12, 4 tasks" */
    enum campaign_engine engine;
    int total, ok, failed, running, todo;
    double elapsed_s, eta_s; /* eta NAN while unknown */
};

struct campaign_finding {
    enum campaign_report_kind kind;
    char name[64];
    char text[700]; /* what the terminal shows */
    char file[160]; /* the plot or table written, relative to DIR; "" none */
    /* crossing: the first value along the axis that is worse, and where the
     * difference changes sign by linear interpolation (NAN when never) */
    double first, cross;
    /* histogram: cases with a value, those within the limit, the yield and its 95 %
     * Wilson interval */
    long n, pass;
    double yield, lo, hi;
};

/* Counts res[] (c->ncases entries) into p->ok, failed and todo. */
void campaign_progress_count(const struct campaign *c, const struct campaign_result *res,
                             struct campaign_progress *p);

/* DIR/campaign.csv: case, the value columns, the metrics, status, attempts, engine,
 * dir, log, error, and the timing columns last (wall_s, host). Atomic. Returns 0 or
 * negative errno. */
int campaign_write_csv(const struct campaign *c, const char *dir,
                       const struct campaign_result *res, struct hb_err *e);

/* DIR/campaign.json: the campaign, its progress, every case, the findings. Atomic.
 * Returns 0 or negative errno. */
int campaign_write_json(const struct campaign *c, const char *dir,
                        const struct campaign_result *res, const struct campaign_progress *p,
                        const struct campaign_finding *f, int nf, struct hb_err *e);

/* The reports of the campaign file: plots (gnuplot PNGs) and tables in DIR, one
 * finding each (f has room for CAMPAIGN_MAX_REPORTS). Cases not ok are left out of
 * them. Returns the number of findings, or negative errno (a plot that failed). */
int campaign_reports(const struct campaign *c, const char *dir,
                     const struct campaign_result *res, struct campaign_finding *f,
                     struct hb_err *e);

#endif
