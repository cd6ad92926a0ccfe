/* The whole bench end to end, on the simulated wire in lockstep mode:
 * - the multi-process bench gives exactly (bit for bit) the messages of the same
 *   scenario run in one process (loop/loop.h), frame for frame;
 * - two runs give byte-identical run.lcm files;
 * - each daemon killed with SIGKILL once mid-run: the run completes and the data
 *   channels of run.lcm are identical to the uninterrupted run's (by `hil run --kill`,
 *   and once from outside with kill -9);
 * - hil replay of the log with the run's parameters reproduces the states exactly;
 * - run.lcm is accepted by the stock lcm-logplayer, hil log export gives CSV;
 * - nothing is left in /dev/shm. */
#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "runlog/runlog.h"
#include "loop/loop.h"
#include "node/inst.h"
#include "scenario/scenario.h"
#include "tests/check.h"
#include "tests/corrupt.h"
#include "harness/json.h"
#include "tests/msgcmp.h"
#include "harness/proc.h"

static char hil[256], inst[64], base[128];
static char why[1100];
static const char *scen = "scenarios/paper/table2-3.ini";

static int run(const char *out, const char *extra1, const char *extra2, char *log, size_t len)
{
    const char *args[] = {"--set", "bench.duration_s=2.0", extra1, extra2, NULL};
    return proc_hil_run(scen, out, inst, args, log, len, 300);
}

/* Compares the data channels of two logs message by message; returns the first
 * differing "channel:index" in why, or 0 when equal. */
static int same_data(const char *a, const char *b, char *why, size_t len)
{
    struct runlog la, lb;
    struct hb_err e;
    if (runlog_load(&la, a, &e) < 0 || runlog_load(&lb, b, &e) < 0) {
        snprintf(why, len, "%s", e.msg);
        return -1;
    }
    int rc = 0;
    for (int k = 0; k < HIL_MSG_N && !rc; k++) {
        if (k == HIL_MSG_EVENT)
            continue;
        if (la.n[k] != lb.n[k]) {
            snprintf(why, len, "%s: %zu vs %zu messages", hil_msg_types[k].channel, la.n[k], lb.n[k]);
            rc = 1;
            break;
        }
        size_t sz = hil_msg_types[k].size;
        for (size_t i = 0; i < la.n[k]; i++)
            if (!msg_equal(k, (char *)la.data[k] + i * sz, (char *)lb.data[k] + i * sz)) {
                snprintf(why, len, "%s: message %zu differs", hil_msg_types[k].channel, i);
                rc = 1;
                break;
            }
    }
    runlog_free(&la);
    runlog_free(&lb);
    return rc;
}

static int shm_left(void)
{
    DIR *d = opendir("/dev/shm");
    int n = 0;
    struct dirent *de;
    char pre[96];
    snprintf(pre, sizeof pre, "hil.%s.", inst);
    while (d && (de = readdir(d)))
        n += !strncmp(de->d_name, pre, strlen(pre));
    if (d)
        closedir(d);
    return n;
}

/* Pids of the live daemons (argv[0] one of topo_daemons) whose command line has
 * "--instance <inst>"; returns how many. */
static int daemons_of(int *pids, int max)
{
    DIR *d = opendir("/proc");
    int n = 0;
    struct dirent *de;
    while (d && (de = readdir(d)) && n < max) {
        int pid = atoi(de->d_name);
        if (pid <= 0)
            continue;
        char path[64], buf[4096];
        snprintf(path, sizeof path, "/proc/%d/cmdline", pid);
        FILE *f = fopen(path, "r");
        if (!f)
            continue;
        size_t len = fread(buf, 1, sizeof buf - 1, f);
        fclose(f);
        buf[len] = 0;
        const char *exe = strrchr(buf, '/') ? strrchr(buf, '/') + 1 : buf;
        bool daemon = false;
        for (int i = 0; i < topo_ndaemons; i++)
            daemon |= !strcmp(exe, topo_daemons[i]);
        bool ours = false;
        for (size_t off = 0; off < len; off += strlen(buf + off) + 1)
            if (!strcmp(buf + off, "--instance") && off + 11 < len &&
                !strcmp(buf + off + 11, inst))
                ours = true;
        if (daemon && ours && shm_pid_alive(pid))
            pids[n++] = pid;
    }
    if (d)
        closedir(d);
    return n;
}

/* The segments of instance inst as hil run creates them for a lockstep bench of the four
 * participants and logd, ending at end_tick. */
static int create_instance(int64_t end_tick, struct inst *in, struct hb_err *e)
{
    const char *parts[] = {"plantd", "faultd", "iod", "ctrld", NULL};
    struct inst_spec sp = {.instance = inst,
                           .mode = SHM_CLOCK_LOCKSTEP,
                           .frame_hz = 10000,
                           .plant_hz = 80000,
                           .end_tick = end_tick,
                           .participants = parts,
                           .with_logd = true};
    return inst_create(&sp, in, e);
}

/* A crashed bench: a child creates the instance's segments and exits without removing
 * them (their locks go with it). */
static void crashed_bench(void)
{
    pid_t p = fork();
    if (p == 0) {
        struct inst in;
        struct hb_err e;
        _exit(create_instance(10, &in, &e) < 0);
    }
    proc_wait(p, 10);
}

/* Waits up to timeout_s for pid (not our child) to be gone. */
static bool gone(int pid, double timeout_s)
{
    for (int i = 0; i < timeout_s * 100; i++) {
        if (!shm_pid_alive(pid))
            return true;
        usleep(10000);
    }
    return !shm_pid_alive(pid);
}

/* The in-process run's messages, to compare with the log. */
struct acc {
    hil_state_t *st;
    hil_ctrl_t *ct;
    hil_cmd_t *cmd;
    size_t n, cap;
};

static int on_frame(void *arg, const struct loop_frame *f)
{
    struct acc *a = arg;
    if (a->n < a->cap) {
        a->st[a->n] = *f->state;
        a->ct[a->n] = *f->ctrl;
        a->cmd[a->n] = *f->cmd;
        a->n++;
    }
    return 0;
}

/* Starts hil run of scen for dur seconds into base/name, its output going to the log
 * base.tag.log, cleared first; out (256) and lp (300) get the two paths. Returns hil's
 * pid. */
static pid_t start_bench(const char *name, const char *tag, const char *dur, char *out,
                         char *lp)
{
    char set[64];
    snprintf(out, 256, "%s/%s", base, name);
    snprintf(lp, 300, "%s.%s.log", base, tag);
    snprintf(set, sizeof set, "bench.duration_s=%s", dur);
    unlink(lp);
    char *argv[] = {hil, "run", (char *)scen, "--out", out, "--instance", inst, "--set", set,
                    NULL};
    return proc_start(argv, lp);
}

/* Waits (30 s at most) until the log lp says that the bench runs, what it says in log,
 * and 0.2 s more. */
static void wait_running(const char *lp, char *log, size_t len)
{
    log[0] = 0;
    for (int t = 0; t < 3000 && !strstr(log, "' running "); t++) {
        usleep(10000);
        proc_slurp(lp, log, len);
    }
    usleep(200000);
}

/* Waits up to timeout_s for hil (pid p) to end; its exit status, its log lp in log. */
static int ended(pid_t p, double timeout_s, const char *lp, char *log, size_t len)
{
    int st = proc_wait(p, timeout_s);
    proc_slurp(lp, log, len);
    return st;
}

/* The pid of the first process of this instance pgrep -f finds for the daemon pattern
 * ("plant[d]": the brackets keep it from matching the shell that runs pgrep), asking every
 * 20 ms up to tries times; 0 when none. */
static int pgrep_daemon(const char *daemon, int tries)
{
    char pattern[200], pidbuf[64] = "";
    snprintf(pattern, sizeof pattern, "pgrep -f '%s --instance %s ' | head -1", daemon, inst);
    for (int t = 0; t < tries && !pidbuf[0]; t++) {
        usleep(20000);
        FILE *f = popen(pattern, "r");
        if (f) {
            if (!fgets(pidbuf, sizeof pidbuf, f))
                pidbuf[0] = 0;
            pclose(f);
        }
    }
    return atoi(pidbuf);
}

int main(void)
{
    snprintf(inst, sizeof inst, "test-bench-%d", (int)getpid());
    snprintf(base, sizeof base, "/tmp/hil-test-bench-%d", (int)getpid());
    proc_bin("hil", hil, sizeof hil);
    static char log[65536];
    char ref[256], path[400];
    snprintf(ref, sizeof ref, "%s/ref", base);

    CHECK_CASE("hil run completes and writes run.lcm, summary.json, plots, the resolved scenario") {
        int st = run(ref, NULL, NULL, log, sizeof log);
        CHECK(st == 0, "exit %d:\n%s", st, log);
        static const char *const files[] = {"run.lcm", "summary.json", "scenario.ini",
                                            "params.ini", "position.png", "following_error.png",
                                            "command.png", NULL};
        for (int i = 0; files[i]; i++) {
            struct stat sb;
            snprintf(path, sizeof path, "%s/%s", ref, files[i]);
            CHECK(stat(path, &sb) == 0 && sb.st_size > 0, "%s missing or empty", path);
        }
        snprintf(path, sizeof path, "%s/summary.json", ref);
        CHECK(json_num(path, "ticks") == 20000, "ticks %g", json_num(path, "ticks"));
        CHECK(json_num(path, "killed") == 0, "not killed");
        CHECK(isfinite(json_num(path, "fe_peak_um")), "fe_peak_um present");
        CHECK(strstr(log, "following error: peak"), "prints a summary: %s", log);
        CHECK(shm_left() == 0, "%d segments left in /dev/shm", shm_left());
    }

    CHECK_CASE("the multi-process bench equals the in-process loop bit for bit") {
        struct scenario s;
        struct hb_err e;
        char *sets[] = {"bench.duration_s=2.0"};
        if (scenario_load(&s, scen, sets, 1, &e) < 0) {
            CHECK(0, "%s", e.msg);
            break;
        }
        static hil_state_t st[20000];
        static hil_ctrl_t ct[20000];
        static hil_cmd_t cmd[20000];
        struct acc a = {st, ct, cmd, 0, 20000};
        struct loop_hooks h = {on_frame, NULL, &a};
        loop_run(&s, &h, &e);
        scenario_free(&s);
        struct runlog l;
        snprintf(path, sizeof path, "%s/run.lcm", ref);
        if (runlog_load(&l, path, &e) < 0) {
            CHECK(0, "%s", e.msg);
            break;
        }
        CHECK(l.n[HIL_MSG_STATE] == a.n && l.n[HIL_MSG_CTRL] == a.n && l.n[HIL_MSG_CMD] == a.n,
              "counts: state %zu ctrl %zu cmd %zu, loop %zu", l.n[HIL_MSG_STATE],
              l.n[HIL_MSG_CTRL], l.n[HIL_MSG_CMD], a.n);
        long bad = -1;
        for (size_t i = 0; i < a.n && i < l.n[HIL_MSG_STATE] && bad < 0; i++)
            if (!msg_equal(HIL_MSG_STATE, &runlog_state(&l)[i], &st[i]) ||
                !msg_equal(HIL_MSG_CTRL, &runlog_ctrl(&l)[i], &ct[i]) ||
                !msg_equal(HIL_MSG_CMD, &runlog_cmd(&l)[i], &cmd[i]))
                bad = (long)i;
        CHECK(bad < 0, "frame %ld differs", bad);
        runlog_free(&l);
    }

    CHECK_CASE("two runs of the same scenario give byte-identical logs") {
        char again[256];
        snprintf(again, sizeof again, "%s/again", base);
        int st = run(again, NULL, NULL, log, sizeof log);
        CHECK(st == 0, "exit %d:\n%s", st, log);
        char cmd[700];
        snprintf(cmd, sizeof cmd, "cmp -s %s/run.lcm %s/run.lcm", ref, again);
        CHECK(system(cmd) == 0, "run.lcm differs between two runs");
    }

    /* The lookahead hands a servo cycle at a time from stage to stage; the log must be
     * the one of a run that hands over one frame at a time, byte for byte, events
     * included. */
    CHECK_CASE("a frame at a time ([bench] lookahead = off) gives the lookahead run's "
               "run.lcm byte for byte") {
        char pf[256];
        snprintf(pf, sizeof pf, "%s/perframe", base);
        int st = run(pf, "--set", "bench.lookahead=off", log, sizeof log);
        CHECK(st == 0, "exit %d:\n%s", st, log);
        char sa[300], sb[300];
        snprintf(sa, sizeof sa, "%s/summary.json", ref);
        snprintf(sb, sizeof sb, "%s/summary.json", pf);
        CHECK(json_num(sa, "lookahead_frames") == 2 && json_num(sb, "lookahead_frames") == 1,
              "lookahead_frames %g and %g", json_num(sa, "lookahead_frames"),
              json_num(sb, "lookahead_frames"));
        char cmd[700];
        snprintf(cmd, sizeof cmd, "cmp %s/run.lcm %s/run.lcm", ref, pf);
        CHECK(system(cmd) == 0, "run.lcm differs between the lookahead and the per-frame run");
    }

    CHECK_CASE("five faults switching inside servo cycles of 5 frames, a kill and a restart: "
               "the lookahead run's log equals the per-frame run's byte for byte") {
        char ini[300], cwd[256];
        snprintf(ini, sizeof ini, "%s-faults.ini", base);
        FILE *f = fopen(ini, "w");
        if (!f || !getcwd(cwd, sizeof cwd)) {
            CHECK(0, "cannot write %s", ini);
            break;
        }
        /* Starts and ends off the 5-frame grid, on both paths of faultd. */
        fprintf(f, "[bench]\nduration_s = 1.5\n[plant]\nparams = %s/params/paper.ini\n"
                   "[controller]\nservo_frames = 5\nfe_limit_m = 0.01\n"
                   "[motion]\nprofile = reciprocal\nstart_s = 0.1\ndistance_m = 0.004\n"
                   "velocity_mps = 0.01\naccel_time_s = 0.1\ndwell_s = 0.2\ncycles = 1\n"
                   "[fault.noise]\nkind = noise\nchannel = motor\nsigma_m = 2e-6\n"
                   "start_s = 0.3001\nend_s = 0.9003\n"
                   "[fault.drop]\nkind = dropout\nchannel = scale\np = 0.2\n"
                   "start_s = 0.2502\nend_s = 0.7\n"
                   "[fault.delay]\nkind = delay\nchannel = motor\ndelay_ms = 0.7\n"
                   "start_s = 0.4003\nend_s = 1.0001\n"
                   "[fault.sat]\nkind = saturation\nlimit_v = 0.3\nstart_s = 0.6001\n"
                   "end_s = 0.8002\n"
                   "[fault.loss]\nkind = encoder_loss\nchannel = motor\nstart_s = 1.2001\n"
                   "end_s = 1.2503\n",
                cwd);
        fclose(f);
        char la[256], pf[256], kl[256];
        snprintf(la, sizeof la, "%s/faults-la", base);
        snprintf(pf, sizeof pf, "%s/faults-pf", base);
        snprintf(kl, sizeof kl, "%s/faults-kill", base);
        int st = proc_hil_run(ini, la, inst, (const char *[]){"--quiet", NULL}, log, sizeof log,
                              300);
        CHECK(st == 0, "lookahead run: exit %d:\n%s", st, log);
        st = proc_hil_run(ini, pf, inst,
                          (const char *[]){"--quiet", "--set", "bench.lookahead=off", NULL}, log,
                          sizeof log, 300);
        CHECK(st == 0, "per-frame run: exit %d:\n%s", st, log);
        st = proc_hil_run(ini, kl, inst, (const char *[]){"--quiet", "--kill", "faultd@0.5", NULL},
                          log, sizeof log, 300);
        CHECK(st == 0, "run with faultd killed: exit %d:\n%s", st, log);
        char sa[300];
        snprintf(sa, sizeof sa, "%s/summary.json", la);
        CHECK(json_num(sa, "lookahead_frames") == 5, "lookahead_frames %g",
              json_num(sa, "lookahead_frames"));
        struct runlog l;
        struct hb_err e;
        char rl[300];
        snprintf(rl, sizeof rl, "%s/run.lcm", pf);
        size_t faults = 0;
        if (runlog_load(&l, rl, &e) == 0) {
            for (size_t i = 0; i < l.n[HIL_MSG_EVENT]; i++)
                faults += runlog_events(&l)[i].code == HIL_EV_FAULT;
            runlog_free(&l);
        }
        CHECK(faults == 10, "%zu fault events in the per-frame log (want 10)", faults);
        char cmd[700];
        snprintf(cmd, sizeof cmd, "cmp %s/run.lcm %s/run.lcm", la, pf);
        CHECK(system(cmd) == 0, "run.lcm differs between the lookahead and the per-frame run");
        char a[300], b[300];
        snprintf(a, sizeof a, "%s/run.lcm", pf);
        snprintf(b, sizeof b, "%s/run.lcm", kl);
        CHECK(same_data(a, b, why, sizeof why) == 0, "killed faultd: %s", why);
        unlink(ini);
    }

    /* A replacement plant written to the stage contract, without plant/, runs
     * in the bench unchanged, restart included. Its physics is checked from the log
     * against the closed form of a mass with viscous friction under the logged drive. */
    CHECK_CASE("examples/rigidd in plantd's place ([bench] plant_daemon = rigidd): the run "
               "completes, its states obey m dv/dt = F - mu v, and a kill -9 of it changes "
               "no data") {
        char rg[256], rk[256];
        snprintf(rg, sizeof rg, "%s/rigid", base);
        snprintf(rk, sizeof rk, "%s/rigid-kill", base);
        int st = run(rg, "--set", "bench.plant_daemon=rigidd", log, sizeof log);
        CHECK(st == 0, "exit %d:\n%s", st, log);
        const char *args[] = {"--set", "bench.duration_s=2.0", "--set",
                              "bench.plant_daemon=rigidd", "--kill", "plantd@0.9", NULL};
        st = proc_hil_run(scen, rk, inst, args, log, sizeof log, 300);
        CHECK(st == 0 && strstr(log, "restarted as pid"), "killed run: exit %d:\n%s", st, log);
        char a[300], b[300];
        snprintf(a, sizeof a, "%s/run.lcm", rg);
        snprintf(b, sizeof b, "%s/run.lcm", rk);
        CHECK(same_data(a, b, why, sizeof why) == 0, "%s", why);
        struct scenario sc;
        struct hb_err e;
        struct runlog l;
        if (scenario_load(&sc, scen, NULL, 0, &e) < 0 || runlog_load(&l, a, &e) < 0) {
            CHECK(0, "%s", e.msg);
            break;
        }
        /* One frame of v' = (F - mu v) / m from the logged drive, in closed form for a
         * constant F over the frame. rigidd's 8 Euler substeps a frame differ from it by
         * about (mu dt / m)^2 / 2 * |v - F / mu| a substep: below 1e-7 m/s a frame for
         * the paper's axis, against |v| of several mm/s. */
        double m = sc.plant.mass_kg, mu = sc.plant.muv_pos_nspm, T = 1.0 / sc.bench.frame_hz;
        double k_u = sc.plant.kt_nm_per_v * 2 * M_PI / sc.plant.lead_m, worst = 0, vmax = 0;
        const hil_state_t *S = runlog_state(&l);
        const hil_drive_t *D = runlog_drive(&l);
        for (size_t i = 1; i < l.n[HIL_MSG_STATE] && i < l.n[HIL_MSG_DRIVE]; i++) {
            double f = D[i].enable ? k_u * D[i].u_v : 0, v0 = S[i - 1].v_mps;
            double v = mu > 0 ? f / mu + (v0 - f / mu) * exp(-mu / m * T) : v0 + f / m * T;
            if (fabs(S[i].v_mps - v) > worst)
                worst = fabs(S[i].v_mps - v);
            if (fabs(S[i].v_mps) > vmax)
                vmax = fabs(S[i].v_mps);
        }
        printf("    rigidd: |v| up to %g m/s, closed form within %g m/s\n", vmax, worst);
        CHECK(vmax > 1e-3 && worst < 1e-4 * vmax,
              "the axis moved (|v| up to %g m/s) and follows the closed form within %g m/s",
              vmax, worst);
        snprintf(path, sizeof path, "%s/summary.json", rg);
        CHECK(json_num(path, "killed") == 0 && json_num(path, "fe_peak_um") < 200,
              "the controller holds the rigid axis: fe_peak %g um", json_num(path, "fe_peak_um"));
        runlog_free(&l);
        scenario_free(&sc);
    }

    static const char *const daemons[] = {"logd", "plantd", "faultd", "iod", "ctrld"};
    for (int i = 0; i < 5; i++)
        CHECK_CASE("%s killed with SIGKILL mid-run: the run completes, data channels identical",
                   daemons[i]) {
            char out[256], kill[64];
            snprintf(out, sizeof out, "%s/kill-%s", base, daemons[i]);
            snprintf(kill, sizeof kill, "%s@%.2f", daemons[i], 0.55 + 0.2 * i);
            int st = run(out, "--kill", kill, log, sizeof log);
            CHECK(st == 0, "exit %d:\n%s", st, log);
            CHECK(strstr(log, "restarted as pid"), "the supervisor restarted it:\n%s", log);
            char a[300], b[300];
            snprintf(a, sizeof a, "%s/run.lcm", ref);
            snprintf(b, sizeof b, "%s/run.lcm", out);
            CHECK(same_data(a, b, why, sizeof why) == 0, "%s", why);
            snprintf(path, sizeof path, "%s/summary.json", out);
            CHECK(json_num(path, "restarts") == 1, "one restart in summary.json: %g",
                  json_num(path, "restarts"));
            CHECK(shm_left() == 0, "segments left");
        }

    CHECK_CASE("plantd killed from outside with kill -9: same data") {
        char out[256], lp[300];
        pid_t p = start_bench("kill-outside", "outside", "2.0", out, lp);
        /* Wait until plantd has run for a while, then kill it by its pid. */
        int victim = pgrep_daemon("plant[d]", 200);
        usleep(300000);
        CHECK(victim > 0, "found plantd");
        if (victim > 0)
            kill(victim, SIGKILL);
        int st = ended(p, 300, lp, log, sizeof log);
        CHECK(st == 0 && strstr(log, "plantd died"), "exit %d:\n%s", st, log);
        char a[300], b[300];
        snprintf(a, sizeof a, "%s/run.lcm", ref);
        snprintf(b, sizeof b, "%s/run.lcm", out);
        CHECK(same_data(a, b, why, sizeof why) == 0, "%s", why);
        unlink(lp);
    }

    CHECK_CASE("a crashed bench's shared memory is cleaned up, with notices, and reused") {
        pid_t p = fork();
        if (p == 0) {
            struct inst in;
            struct hb_err e;
            struct inst_spec sp = {.instance = inst, .mode = SHM_CLOCK_LOCKSTEP,
                                   .frame_hz = 10000, .plant_hz = 80000, .end_tick = 10,
                                   .with_logd = true};
            _exit(inst_create(&sp, &in, &e) < 0); /* and "crash": nothing removed */
        }
        proc_wait(p, 10);
        CHECK(shm_left() > 10, "the crashed bench left %d segments", shm_left());
        char out[256];
        snprintf(out, sizeof out, "%s/after-crash", base);
        int st = run(out, NULL, NULL, log, sizeof log);
        CHECK(st == 0, "exit %d:\n%s", st, log);
        CHECK(strstr(log, "which is not running") && strstr(log, "cleaning up after it") &&
                  strstr(log, "reusing a stale segment"),
              "notices:\n%s", log);
        CHECK(shm_left() == 0, "segments left");
    }

    CHECK_CASE("SIGKILL of hil: its daemons end with it (PDEATHSIG); its segments are 0600 and "
               "ours; the next bench cleans them up (no orphans run on under pid 1)")
    {
        char out[256], lp[300];
        pid_t p = start_bench("sigkill", "sigkill", "60", out, lp);
        int pids[16], n = 0;
        for (int t = 0; t < 500 && (n = daemons_of(pids, 16)) < topo_ndaemons; t++)
            usleep(20000);
        CHECK(n == topo_ndaemons, "%d daemons started", n);
        char seg[200];
        snprintf(seg, sizeof seg, "/dev/shm/hil.%s.clock", inst);
        struct stat sb;
        CHECK(stat(seg, &sb) == 0 && (sb.st_mode & 07777) == 0600 && sb.st_uid == geteuid(),
              "the clock is mode %04o, uid %d", (unsigned)(sb.st_mode & 07777), (int)sb.st_uid);
        usleep(300000);
        kill(p, SIGKILL);
        waitpid(p, NULL, 0);
        bool all_gone = true;
        for (int i = 0; i < n; i++)
            all_gone &= gone(pids[i], 5);
        CHECK(all_gone && daemons_of(pids, 16) == 0, "daemons still running after hil died");
        for (int i = 0, m = daemons_of(pids, 16); i < m; i++)
            kill(pids[i], SIGKILL); /* only those of this test's instance */
        CHECK(shm_left() > 0, "a killed hil leaves its segments");
        snprintf(out, sizeof out, "%s/after-sigkill", base);
        int st = run(out, NULL, NULL, log, sizeof log);
        CHECK(st == 0 && strstr(log, "cleaning up"), "the next bench: exit %d:\n%s", st, log);
        CHECK(shm_left() == 0, "segments left");
        unlink(lp);
    }

    CHECK_CASE("daemons that outlived their supervisor: a new bench refuses and names them; "
               "once they are stopped it runs (it does not reset the segments under them)")
    {
        int pfd[2];
        CHECK(pipe(pfd) == 0, "pipe");
        pid_t c = fork();
        if (c == 0) {
            struct inst in;
            struct hb_err e;
            if (create_instance(20000, &in, &e) < 0)
                _exit(1);
            char exe[300], ck[200];
            proc_bin("plantd", exe, sizeof exe);
            /* Started without PDEATHSIG, so it outlives this "supervisor". */
            pid_t d = proc_start(
                (char *[]){exe, "--instance", inst, "--scenario", (char *)scen, NULL},
                "/dev/null");
            snprintf(ck, sizeof ck, "/dev/shm/hil.%s.ckpt.plantd", inst);
            struct stat sb;
            for (int t = 0; t < 500 && stat(ck, &sb) != 0; t++)
                usleep(20000);
            usleep(100000);
            if (write(pfd[1], &d, sizeof d) != sizeof d)
                _exit(1);
            _exit(0);
        }
        pid_t d = -1;
        CHECK(read(pfd[0], &d, sizeof d) == sizeof d && d > 0, "the orphan started");
        proc_wait(c, 10);
        close(pfd[0]);
        close(pfd[1]);
        char out[256], want[64];
        snprintf(out, sizeof out, "%s/orphans", base);
        int st = run(out, NULL, NULL, log, sizeof log);
        snprintf(want, sizeof want, "plantd (pid %d)", (int)d);
        CHECK(st == 1 && strstr(log, want) && strstr(log, "still running"), "exit %d:\n%s", st,
              log);
        CHECK(d > 0 && shm_pid_alive(d), "the orphan was left alone");
        if (d > 0) {
            kill(d, SIGKILL);
            CHECK(gone(d, 5), "the orphan did not die");
        }
        st = run(out, NULL, NULL, log, sizeof log);
        CHECK(st == 0, "once it is stopped: exit %d:\n%s", st, log);
        CHECK(shm_left() == 0, "segments left");
    }

    CHECK_CASE("a valid clock planted by nobody with mode 0666 at the instance's name is "
               "refused, naming owner, mode and the way out; it is neither reset nor reused")
    {
        crashed_bench();
        char seg[200], tmpl[200], cmd[800];
        snprintf(seg, sizeof seg, "/dev/shm/hil.%s.clock", inst);
        snprintf(tmpl, sizeof tmpl, "%s.clock-copy", base);
        snprintf(cmd, sizeof cmd, "cp %s %s && chmod 0644 %s", seg, tmpl, tmpl);
        CHECK(system(cmd) == 0, "copy");
        inst_destroy(inst);
        snprintf(
            cmd, sizeof cmd,
            "setpriv --reuid=nobody --regid=nogroup --clear-groups sh -c 'umask 0; cat %s > "
            "%s'",
            tmpl, seg);
        CHECK(system(cmd) == 0, "nobody planted %s", seg);
        char out[256];
        snprintf(out, sizeof out, "%s/planted", base);
        int st = run(out, NULL, NULL, log, sizeof log);
        CHECK(st == 1 && strstr(log, "nobody") && strstr(log, "0666") &&
                  strstr(log, "rm /dev/shm"),
              "exit %d:\n%s", st, log);
        snprintf(cmd, sizeof cmd, "cmp -s %s %s", seg, tmpl);
        CHECK(system(cmd) == 0, "the planted clock was changed");
        struct stat sb;
        CHECK(stat(seg, &sb) == 0 && sb.st_uid != geteuid(), "the planted clock was removed");
        unlink(seg);
        unlink(tmpl);
        CHECK(shm_left() == 0, "segments left");
    }

    CHECK_CASE("a forged creator_pid of 1 on a stale clock does not block the instance (no "
               "'is running (pid 1)' for ever)")
    {
        crashed_bench();
        char seg[200];
        snprintf(seg, sizeof seg, "/dev/shm/hil.%s.clock", inst);
        int fd = open(seg, O_RDWR);
        int32_t one = 1;
        CHECK(fd >= 0 && pwrite(fd, &one, sizeof one,
                                offsetof(struct shm_seg_hdr, creator_pid)) == sizeof one,
              "patch %s", seg);
        if (fd >= 0)
            close(fd);
        char out[256];
        snprintf(out, sizeof out, "%s/forged", base);
        int st = run(out, NULL, NULL, log, sizeof log);
        CHECK(st == 0 && strstr(log, "left by pid 1,"), "exit %d:\n%s", st, log);
        CHECK(shm_left() == 0, "segments left");
    }

    CHECK_CASE("plantd's checkpoint overwritten with random bytes, then plantd killed: the "
               "restarted plantd refuses it with a message and the run fails (not exit 0, "
               "silently, 10 times)")
    {
        char out[256], lp[300], ck[200];
        snprintf(ck, sizeof ck, "/dev/shm/hil.%s.ckpt.plantd", inst);
        pid_t p = start_bench("ckpt-junk", "ckpt", "30", out, lp);
        struct stat sb;
        for (int t = 0; t < 1000 && stat(ck, &sb) != 0; t++)
            usleep(10000);
        usleep(300000);
        int pids[16], n = daemons_of(pids, 16), plantd = -1;
        for (int i = 0; i < n; i++) {
            char path[64], comm[32] = "";
            snprintf(path, sizeof path, "/proc/%d/comm", pids[i]);
            proc_slurp(path, comm, sizeof comm);
            if (!strncmp(comm, "plantd", 6))
                plantd = pids[i];
        }
        CHECK(plantd > 0 && stat(ck, &sb) == 0, "plantd %d and its checkpoint", plantd);
        int fd = open(ck, O_WRONLY);
        if (fd >= 0 && plantd > 0) {
            uint8_t *junk = malloc((size_t)sb.st_size);
            corrupt_fill(junk, (size_t)sb.st_size, 0x9E3779B97F4A7C15ull);
            CHECK(pwrite(fd, junk, (size_t)sb.st_size, 0) == sb.st_size, "overwrite");
            free(junk);
            kill(plantd, SIGKILL);
        }
        if (fd >= 0)
            close(fd);
        int st = ended(p, 120, lp, log, sizeof log);
        CHECK(st == 1 && strstr(log, "corrupt checkpoint") && strstr(log, "plantd keeps dying"),
              "exit %d:\n%s", st, log);
        CHECK(shm_left() == 0, "%d segments left", shm_left());
        CHECK(daemons_of(pids, 16) == 0, "daemons left");
        unlink(lp);
    }

    CHECK_CASE("the clock's header overwritten under a running bench: noticed, the bench stops "
               "with a message")
    {
        char out[256], lp[300], seg[200];
        pid_t p = start_bench("clock-junk", "clock", "30", out, lp);
        /* Once every daemon has joined and the clock runs (hil says so): the supervisor's
         * check is what this tests, not a daemon's at its start. */
        wait_running(lp, log, sizeof log);
        snprintf(seg, sizeof seg, "/dev/shm/hil.%s.clock", inst);
        int fd = open(seg, O_WRONLY);
        uint32_t hz = 3;
        CHECK(fd >= 0 && pwrite(fd, &hz, sizeof hz, offsetof(struct shm_clock_hdr, frame_hz)) ==
                             sizeof hz,
              "overwrite frame_hz");
        if (fd >= 0)
            close(fd);
        int st = ended(p, 60, lp, log, sizeof log);
        CHECK(st == 1 && strstr(log, "frame_hz changed under the running bench") &&
                  strstr(log, "stopping the bench"),
              "exit %d:\n%s", st, log);
        CHECK(shm_left() == 0, "%d segments left", shm_left());
        unlink(lp);
    }

    CHECK_CASE("a ring corrupted under a running bench: its reader names the ring and stops "
               "the bench (no wait for ever, reported as a stalled clock)")
    {
        char out[256], lp[300], seg[200];
        snprintf(seg, sizeof seg, "/hil.%s.drive", inst);
        pid_t p = start_bench("ring-junk", "ring", "30", out, lp);
        wait_running(lp, log, sizeof log);
        /* drive's producer held still, so that nothing writes over the slot; then the
         * slot plantd reads next claims a sample far beyond the head. */
        pid_t faultd = proc_child(p, "faultd");
        CHECK(faultd > 0 && kill(faultd, SIGSTOP) == 0, "no faultd under hil");
        usleep(50000);
        struct shm_ring r;
        struct hb_err e = {0};
        int rc = shm_ring_attach(&r, seg, &(struct shm_ring_spec){0, 0}, &e);
        CHECK(rc == 0, "%s", e.msg);
        if (rc == 0) {
            uint64_t h = shm_ring_head(&r);
            struct shm_ring_slot *sl = (struct shm_ring_slot *)(r.slots + (h % r.capacity) * r.stride);
            atomic_store(&sl->seq, 2 * (h + 100000) + 2);
            shm_ring_close(&r);
        }
        bool said = false;
        for (int t = 0; t < 1000 && !said; t++) {
            usleep(10000);
            proc_slurp(lp, log, sizeof log);
            said = strstr(log, "ring drive is corrupt") != NULL;
        }
        if (faultd > 0)
            kill(faultd, SIGCONT);
        int st = ended(p, 60, lp, log, sizeof log);
        CHECK(said && st == 1 && strstr(log, "plantd: ring drive is corrupt") &&
                  strstr(log, "not restarted, the bench stops") && !strstr(log, "restarted as"),
              "exit %d:\n%s", st, log);
        CHECK(shm_left() == 0, "%d segments left", shm_left());
        unlink(lp);
    }

    CHECK_CASE("a second bench with a running bench's instance name is refused, the first "
               "goes on") {
        char a[256], b[256], la[300];
        snprintf(b, sizeof b, "%s/second", base);
        pid_t p = start_bench("first", "first", "2.0", a, la);
        for (int t = 0; t < 200 && shm_left() == 0; t++)
            usleep(10000);
        usleep(200000);
        int st = run(b, NULL, NULL, log, sizeof log);
        CHECK(st == 1 && strstr(log, "is running"), "second: exit %d:\n%s", st, log);
        st = proc_wait(p, 300);
        CHECK(st == 0, "the first bench: exit %d", st);
        snprintf(la, sizeof la, "%s/summary.json", a);
        CHECK(json_num(la, "ticks") == 20000, "the first bench completed: %g ticks",
              json_num(la, "ticks"));
    }

    CHECK_CASE("SIGTERM to a daemon: it exits 0 (and is restarted); SIGINT to hil: everything "
               "stops, nothing is left, what was logged is readable") {
        char out[256], lp[300];
        pid_t p = start_bench("interrupted", "int", "60", out, lp);
        int faultd = pgrep_daemon("fault[d]", 300);
        usleep(500000);
        if (faultd > 0)
            kill(faultd, SIGTERM);
        usleep(800000);
        kill(p, SIGINT);
        int st = ended(p, 30, lp, log, sizeof log);
        CHECK(strstr(log, "faultd died (exit 0"), "faultd exited 0 on SIGTERM:\n%s", log);
        CHECK(st == 1 && strstr(log, "interrupted"), "hil: exit %d:\n%s", st, log);
        CHECK(shm_left() == 0, "%d segments left", shm_left());
        char rl[400];
        snprintf(rl, sizeof rl, "%s/run.lcm", out);
        struct runlog l;
        struct hb_err e;
        CHECK(runlog_load(&l, rl, &e) == -EINVAL && strstr(e.msg, "interrupted"),
              "an interrupted run's log is incomplete: %s", e.msg);
        int prc = runlog_load_flags(&l, rl, RUNLOG_PARTIAL, &e);
        CHECK(prc == 0 && l.n[HIL_MSG_STATE] > 1000 && !l.complete &&
                  strstr(l.note, "ends at tick"),
              "partial log: rc %d, %zu states, complete %d, note '%s': %s", prc,
              prc == 0 ? l.n[HIL_MSG_STATE] : 0, prc == 0 && l.complete, prc == 0 ? l.note : "",
              prc == 0 ? "" : e.msg);
        runlog_free(&l);
        char cmd[200];
        snprintf(cmd, sizeof cmd, "pgrep -f -- '[-]-instance %s ' > /dev/null", inst);
        CHECK(system(cmd) != 0, "no daemon of the instance is left running");
        unlink(lp);
    }

    CHECK_CASE("hil replay of the log with the run's parameters: difference exactly 0") {
        char rl[400], ro[300];
        snprintf(rl, sizeof rl, "%s/run.lcm", ref);
        snprintf(ro, sizeof ro, "%s/replay", base);
        int st = proc_run((char *[]){hil, "replay", rl, "--out", ro, NULL}, log, sizeof log, 60);
        CHECK(st == 0, "exit %d: %s", st, log);
        snprintf(path, sizeof path, "%s/replay.json", ro);
        CHECK(json_num(path, "max_diff_x_table_m") == 0 && json_num(path, "max_diff_v_mps") == 0 &&
                  json_num(path, "compared") == 20000,
              "max diff %g compared %g", json_num(path, "max_diff_x_table_m"),
              json_num(path, "compared"));
        /* Other parameters: a difference, reported. */
        st = proc_run(
            (char *[]){hil, "replay", rl, "--out", ro, "--set", "plant.mass_kg=90", NULL}, log,
            sizeof log, 60);
        CHECK(st == 0 && json_num(path, "max_diff_x_table_m") > 1e-7, "with 90 kg: %g",
              json_num(path, "max_diff_x_table_m"));
    }

    CHECK_CASE("the stock lcm-logplayer plays run.lcm; hil log export gives one CSV row per tick") {
        char cmd[700];
        snprintf(cmd, sizeof cmd,
                 "lcm-logplayer -s 100 -l 'udpm://239.255.76.67:7667?ttl=0' %s/run.lcm >/dev/null 2>&1",
                 ref);
        CHECK(system(cmd) == 0, "lcm-logplayer failed");
        snprintf(cmd, sizeof cmd, "%s log export %s/run.lcm > %s/export.csv", hil, ref, base);
        CHECK(system(cmd) == 0, "export failed");
        snprintf(path, sizeof path, "%s/export.csv", base);
        FILE *f = fopen(path, "r");
        long lines = 0;
        char line[4096], head[4096] = "";
        while (f && fgets(line, sizeof line, f))
            if (lines++ == 0)
                snprintf(head, sizeof head, "%s", line);
        if (f)
            fclose(f);
        CHECK(lines == 20001, "%ld lines", lines);
        CHECK(strstr(head, "tick,t_s,cmd.u_V") && strstr(head, "state.x_table_m") &&
                  strstr(head, "ctrl.fe_m"),
              "header: %s", head);
        snprintf(cmd, sizeof cmd, "%s log export %s/run.lcm --channels bogus > /dev/null 2>&1", hil, ref);
        CHECK(system(cmd) != 0, "an unknown channel is an error");
    }

    char cmd[400];
    snprintf(cmd, sizeof cmd, "rm -rf %s", base);
    if (system(cmd) != 0)
        fprintf(stderr, "cleanup failed\n");
    return check_done();
}
