/* LinuxCNC as the controller under test: a real CNC (Debian's linuxcnc-uspace, its
 * interpreter, planner and HAL loops) drives the bench through the HAL component
 * linuxcnc/hilbench.c. Checked against LinuxCNC itself: its own following error
 * (joint.0.f-error) against the bench's, its own FERROR trip against the closed form
 * of an encoder loss, its own interpreter's refusal, its halsampler recording read by
 * hil doctor, and the processes, SysV segments and lock LinuxCNC leaves (none).
 * Scenarios: tests/linuxcnc/. Every case starts LinuxCNC for real; one at a time (one
 * LinuxCNC per host). */
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <jansson.h>
#include <math.h>
#include <pwd.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/file.h>
#include <sys/ipc.h>
#include <sys/shm.h>
#include <sys/stat.h>
#include <unistd.h>

#include "campaign/campaign.h"
#include "hil/linuxcnc.h"
#include "runlog/runlog.h"
#include "tests/check.h"
#include "harness/json.h"
#include "harness/proc.h"

static char base[128], inst[64];
static char log_[65536];
static uid_t bench_uid;

static void path_of(char *buf, size_t len, const char *run, const char *file)
{
    snprintf(buf, len, "%s/%s/%s", base, run, file);
}

static int hil_run(const char *scen, const char *run, const char *const *args, double timeout)
{
    char out[256];
    snprintf(out, sizeof out, "%s/%s", base, run);
    return proc_hil_run(scen, out, inst, args, log_, sizeof log_, timeout);
}

/* What LinuxCNC may leave: a process of the bench's user (rtapi_app keeps root as
 * its real and effective uid and the user's as its saved and file-system one), a
 * segment of the instance, a System V segment of the user, LinuxCNC's lock, hil's
 * lock held. Returns how many, described in why. */
static int leftovers(char *why, size_t len)
{
    static const char *const names[] = {"rtapi_app", "milltask", "io", "linuxcncsvr",
                                        "hil-display", "halsampler", "linuxcnc", "halcmd",
                                        "plantd", "faultd", "iod", "logd", NULL};
    int n = 0;
    why[0] = 0;
    DIR *d = opendir("/proc");
    struct dirent *de;
    while (d && (de = readdir(d))) {
        char p[300], st[2048], comm[64] = "";
        snprintf(p, sizeof p, "/proc/%s/comm", de->d_name);
        proc_slurp(p, comm, sizeof comm);
        comm[strcspn(comm, "\n")] = 0;
        bool named = false;
        for (int i = 0; names[i]; i++)
            named |= !strcmp(comm, names[i]);
        if (!named)
            continue;
        snprintf(p, sizeof p, "/proc/%s/status", de->d_name);
        proc_slurp(p, st, sizeof st);
        const char *u = strstr(st, "\nUid:");
        unsigned a, b, c, f;
        if (u && sscanf(u + 5, "%u %u %u %u", &a, &b, &c, &f) == 4 &&
            (a == bench_uid || b == bench_uid || c == bench_uid || f == bench_uid) &&
            strstr(st, "State:\tZ") == NULL) {
            size_t o = strlen(why);
            snprintf(why + o, len - o, "process %s (pid %s); ", comm, de->d_name);
            n++;
        }
    }
    if (d)
        closedir(d);
    char prefix[96];
    snprintf(prefix, sizeof prefix, "hil.%s.", inst);
    d = opendir("/dev/shm");
    while (d && (de = readdir(d)))
        if (!strncmp(de->d_name, prefix, strlen(prefix))) {
            size_t o = strlen(why);
            snprintf(why + o, len - o, "/dev/shm/%s; ", de->d_name);
            n++;
        }
    if (d)
        closedir(d);
    struct shm_info info;
    int max = shmctl(0, SHM_INFO, (struct shmid_ds *)&info);
    for (int i = 0; i <= max; i++) {
        struct shmid_ds ds;
        int id = shmctl(i, SHM_STAT, &ds);
        if (id >= 0 && ds.shm_perm.uid == bench_uid) {
            size_t o = strlen(why);
            snprintf(why + o, len - o, "SysV segment key 0x%08x; ", (unsigned)ds.shm_perm.__key);
            n++;
        }
    }
    if (access("/tmp/linuxcnc.lock", F_OK) == 0) {
        size_t o = strlen(why);
        snprintf(why + o, len - o, "/tmp/linuxcnc.lock; ");
        n++;
    }
    int fd = open(LCNC_HOST_LOCK, O_RDONLY);
    if (fd >= 0) {
        if (flock(fd, LOCK_EX | LOCK_NB) < 0) {
            size_t o = strlen(why);
            snprintf(why + o, len - o, "%s held; ", LCNC_HOST_LOCK);
            n++;
        }
        close(fd);
    }
    return n;
}

/* The per-move figures of a summary.json: the controller's and the bench's peak and
 * RMS following error, four per move. Returns the number of moves. */
static int moves_of(const char *path, double *out, int max)
{
    json_error_t je;
    json_t *x = json_load_file(path, 0, &je);
    json_t *a = x ? json_object_get(x, "moves") : NULL;
    int n = 0;
    for (size_t i = 0; json_is_array(a) && i < json_array_size(a) && n < max; i++, n++) {
        json_t *m = json_array_get(a, i);
        static const char *const k[] = {"fe_peak_um", "fe_rms_um", "bench_fe_peak_um",
                                        "bench_fe_rms_um"};
        for (int j = 0; j < 4; j++)
            out[4 * n + j] = json_number_value(json_object_get(m, k[j]));
    }
    json_decref(x);
    return n;
}

static const char *json_str(const char *path, const char *key, char *buf, size_t len)
{
    json_error_t je;
    json_t *x = json_load_file(path, 0, &je);
    buf[0] = 0;
    const char *v = x ? json_string_value(json_object_get(x, key)) : NULL;
    if (v)
        snprintf(buf, len, "%s", v);
    json_decref(x);
    return buf;
}

/* Busy loops beside the bench: the host under load. */
static pid_t hog[2];
static void hogs(bool on)
{
    for (int i = 0; i < 2; i++) {
        if (on) {
            hog[i] = fork();
            if (hog[i] == 0)
                for (volatile unsigned long x = 0;; x++)
                    ;
        } else if (hog[i] > 0) {
            kill(hog[i], SIGKILL);
            waitpid(hog[i], NULL, 0);
        }
    }
}

/* Waits until hil-display reports the program running (or timeout_s). */
static bool wait_running(const char *run, double timeout_s)
{
    char p[300], buf[4096];
    path_of(p, sizeof p, run, "linuxcnc/display.json");
    for (int i = 0; i < timeout_s * 100; i++) {
        proc_slurp(p, buf, sizeof buf);
        if (strstr(buf, "\"phase\": \"running\""))
            return true;
        usleep(10000);
    }
    return false;
}

/* One of LinuxCNC's processes (comm) under hil killed with SIGKILL while the program
 * runs: hil must name it with its pid, stop the bench, exit non-zero, leave nothing. */
static void kill_mid_run(const char *tag, const char *comm)
{
    char out[256], hil[300], path[300];
    snprintf(out, sizeof out, "%s/%s", base, tag);
    snprintf(path, sizeof path, "%s/%s.log", base, tag);
    unlink(path);
    char *argv[] = {(char *)proc_bin("hil", hil, sizeof hil), "run", "tests/linuxcnc/short.ini",
                    "--out", out, "--instance", inst, NULL};
    pid_t p = proc_start(argv, path);
    CHECK(wait_running(tag, 60), "the program never ran");
    pid_t victim = proc_child(p, comm);
    CHECK(victim > 0, "no %s under hil (pid %d)", comm, (int)p);
    if (victim > 0)
        kill(victim, SIGKILL);
    int st = proc_wait(p, 90);
    proc_slurp(path, log_, sizeof log_);
    char named[96];
    snprintf(named, sizeof named, "%s (pid %d)", comm, (int)victim);
    CHECK(st != 0, "exit 0 after LinuxCNC's %s died:\n%s", comm, log_);
    CHECK(strstr(log_, named) != NULL, "'%s' not named:\n%s", named, log_);
    char why[512];
    CHECK(leftovers(why, sizeof why) == 0, "left behind: %s", why);
}

int main(void)
{
    snprintf(inst, sizeof inst, "test-lcnc-%d", (int)getpid());
    snprintf(base, sizeof base, "/tmp/hil-test-lcnc-%d", (int)getpid());
    /* Searchable by the bench's user, which root runs LinuxCNC as. */
    mkdir(base, 0755);
    chmod(base, 0755);
    struct passwd *pw = geteuid() == 0 ? getpwnam(LCNC_BENCH_USER) : getpwuid(geteuid());
    bench_uid = pw ? pw->pw_uid : geteuid();
    char why[4096], sum[300], lcm[300], buf[256];
    double ref[64];
    int nref = 0;

    CHECK_CASE("a G-code program through LinuxCNC in lockstep: it ends the run when the program "
               "ends, the table follows its command, and nothing of LinuxCNC is left")
    {
        int st = hil_run("tests/linuxcnc/short.ini", "short", NULL, 90);
        CHECK(st == 0, "exit %d:\n%s", st, log_);
        path_of(sum, sizeof sum, "short", "summary.json");
        CHECK(!strcmp(json_str(sum, "controller", buf, sizeof buf), "linuxcnc"), "controller %s",
              buf);
        CHECK(!strcmp(json_str(sum, "linuxcnc.result", buf, sizeof buf), "done"), "result %s", buf);
        CHECK(!strcmp(json_str(sum, "linuxcnc.ended_by", buf, sizeof buf), "controller"),
              "ended by %s", buf);
        CHECK(json_num(sum, "killed") == 0, "LinuxCNC's limit tripped");
        nref = moves_of(sum, ref, 16);
        CHECK(nref == 2, "%d moves (the program has two)", nref);
        /* The table went where LinuxCNC commanded: 80 mm, then back to 75. */
        path_of(lcm, sizeof lcm, "short", "run.lcm");
        struct runlog l;
        struct hb_err e = {0};
        CHECK(runlog_load(&l, lcm, &e) == 0, "%s", e.msg);
        double xmax = 0;
        const hil_state_t *s = runlog_state(&l);
        for (size_t i = 0; i < l.n[HIL_MSG_STATE]; i++)
            xmax = fmax(xmax, s[i].x_table_m);
        double xend = l.n[HIL_MSG_STATE] ? s[l.n[HIL_MSG_STATE] - 1].x_table_m : NAN;
        CHECK_NEAR(xmax, 0.080, 10e-6);
        CHECK_NEAR(xend, 0.075, 10e-6);
        CHECK(l.end_event_tick == l.ticks - 1 && l.complete, "the log ends on LinuxCNC's word");
        runlog_free(&l);
        /* Campaigns read these summaries too: every key must be one they know. */
        json_error_t je;
        json_t *x = json_load_file(sum, 0, &je);
        const char *k;
        json_t *v;
        json_object_foreach(x, k, v) CHECK(campaign_summary_key(k), "summary key %s unknown to "
                                                                   "campaigns (campaign/campaign.c)", k);
        json_decref(x);
        CHECK(leftovers(why, sizeof why) == 0, "left behind: %s", why);
    }

    /* LinuxCNC's error at cycle c is its previous command against the encoder's count
     * at the cycle's start (motion computes f-error before the new command); the bench's
     * is the new command against the motor's true position at the frame. Their
     * difference is the command's move over one cycle less the axis's move since the
     * cycle's start, plus the encoder's quantisation: at most the resolution plus one
     * servo cycle of the command's and of the axis's motion (its path, frame by frame). */
    CHECK_CASE("LinuxCNC's own following error and the bench's agree sample by sample, within "
               "the encoder's resolution plus one servo cycle of motion")
    {
        path_of(lcm, sizeof lcm, "short", "run.lcm");
        struct runlog l;
        struct hb_err e = {0};
        CHECK(runlog_load(&l, lcm, &e) == 0, "%s", e.msg);
        const hil_state_t *s = runlog_state(&l);
        const hil_ctrl_t *c = runlog_ctrl(&l);
        size_t n = l.n[HIL_MSG_STATE] < l.n[HIL_MSG_CTRL] ? l.n[HIL_MSG_STATE] : l.n[HIL_MSG_CTRL];
        /* The paper's 20-bit encoder on a 4 mm lead; a servo cycle of 2 frames. */
        const double res = 0.004 / 1048576;
        int64_t checked = 0, worst_k = -1;
        double worst = 0;
        for (size_t i = 2; i < n; i++) {
            if (c[i].tick != s[i].tick || !c[i].enabled || !c[i - 2].enabled)
                continue;
            double bench = c[i].x_ref_m - s[i].x_motor_m;
            /* The axis's path over the cycle, frame by frame (it may reverse in it). */
            double tol = res + fabs(c[i].x_ref_m - c[i - 2].x_ref_m) +
                         fabs(s[i].x_motor_m - s[i - 1].x_motor_m) +
                         fabs(s[i - 1].x_motor_m - s[i - 2].x_motor_m);
            double r = fabs(bench - c[i].fe_m) / tol;
            if (r > worst) {
                worst = r;
                worst_k = c[i].tick;
            }
            checked++;
        }
        CHECK(checked > 10000, "%lld samples compared", (long long)checked);
        CHECK(worst <= 1, "at tick %lld the difference is %.3f times the tolerance", (long long)worst_k,
              worst);
        printf("# %lld samples: the largest difference is %.3f of resolution + one cycle's motion\n",
               (long long)checked, worst);
        runlog_free(&l);
    }

    CHECK_CASE("lockstep: the same figures (to 0.01 um) beside a CPU hog")
    {
        hogs(true);
        int st = hil_run("tests/linuxcnc/short.ini", "hog", NULL, 180);
        hogs(false);
        CHECK(st == 0, "exit %d:\n%s", st, log_);
        path_of(sum, sizeof sum, "hog", "summary.json");
        double m[64];
        int n = moves_of(sum, m, 16);
        CHECK(n == nref, "%d moves, %d without the hog", n, nref);
        for (int i = 0; i < 4 * n && i < 4 * nref; i++)
            CHECK_NEAR(m[i], ref[i], 0.01);
        char sum0[300];
        path_of(sum0, sizeof sum0, "short", "summary.json");
        printf("# beside the hog: %.2fx real time and the motion from %.4f s; without: %.2fx "
               "and from %.4f s\n",
               json_num(sum, "x_realtime"), json_num(sum, "motion_start_s"),
               json_num(sum0, "x_realtime"), json_num(sum0, "motion_start_s"));
        /* hilbench.hold holds the first move to [motion] start_s (1 s): it starts at
         * the same tick, in the first servo cycle there, however late the display sent
         * the program. */
        double hz = json_num(sum0, "frame_hz"), t0 = json_num(sum0, "motion_start_s");
        CHECK(fabs(json_num(sum, "motion_start_s") - t0) < 0.5 / hz && t0 >= 1.0 && t0 < 1.0 + 0.0011,
              "the motion from %.4f s beside the hog, %.4f s without", json_num(sum, "motion_start_s"),
              t0);
        CHECK(json_num(sum, "linuxcnc.first_move_held") == 1 &&
                  json_num(sum0, "linuxcnc.first_move_held") == 1,
              "summary.json does not say the first move was held to start_s");
    }

    CHECK_CASE("a bench daemon killed mid-program in lockstep is restarted without LinuxCNC "
               "noticing: no trip, the same figures")
    {
        int st = hil_run("tests/linuxcnc/short.ini", "kill-plantd",
                         (const char *[]){"--kill", "plantd@1.3", "--kill", "faultd@1.6", NULL}, 90);
        CHECK(st == 0, "exit %d:\n%s", st, log_);
        path_of(sum, sizeof sum, "kill-plantd", "summary.json");
        CHECK(json_num(sum, "restarts") == 2, "%g restarts", json_num(sum, "restarts"));
        CHECK(json_num(sum, "killed") == 0, "LinuxCNC's limit tripped");
        CHECK(!strcmp(json_str(sum, "linuxcnc.result", buf, sizeof buf), "done"), "result %s", buf);
        double m[64];
        int n = moves_of(sum, m, 16);
        CHECK(n == nref, "%d moves", n);
        for (int i = 0; i < 4 * n && i < 4 * nref; i++)
            CHECK_NEAR(m[i], ref[i], 0.01);
        CHECK(leftovers(why, sizeof why) == 0, "left behind: %s", why);
    }

    CHECK_CASE("encoder loss: LinuxCNC's FERROR trips after (FERROR - lag) / v, takes the "
               "machine off, and the bench records the trip")
    {
        int st = hil_run("tests/linuxcnc/encoder-loss.ini", "enc", NULL, 90);
        CHECK(st == 0, "exit %d:\n%s", st, log_);
        path_of(sum, sizeof sum, "enc", "summary.json");
        CHECK(json_num(sum, "killed") == 1, "no trip recorded");
        CHECK(strstr(log_, "following error") != NULL, "LinuxCNC's message is missing:\n%s", log_);
        /* The counters stop: LinuxCNC's error grows at the commanded 10 mm/s from the lag
         * it had, up to FERROR = 5 mm. */
        path_of(lcm, sizeof lcm, "enc", "run.lcm");
        struct runlog l;
        struct hb_err e = {0};
        CHECK(runlog_load(&l, lcm, &e) == 0, "%s", e.msg);
        const hil_ctrl_t *c = runlog_ctrl(&l);
        int64_t kf = (int64_t)llround(json_num(sum, "fault_time_s") * l.bench.frame_hz);
        double lag = NAN;
        for (size_t i = 0; i < l.n[HIL_MSG_CTRL]; i++)
            if (c[i].tick == kf - 1)
                lag = c[i].fe_m;
        double want = (0.005 - lag) / 0.010, cycle = 2.0 / l.bench.frame_hz;
        CHECK_NEAR(json_num(sum, "detect_time_s"), want, 2 * cycle);
        CHECK(json_num(sum, "travel_after_fault_mm") > 5, "travel %g mm",
              json_num(sum, "travel_after_fault_mm"));
        runlog_free(&l);
        CHECK(leftovers(why, sizeof why) == 0, "left behind: %s", why);
    }

    /* The circular test (ISO 230-4) with LinuxCNC as the controller: the program is the
     * G2/G3 text hil run writes from [motion] (motion/gcode.h), run by LinuxCNC's
     * interpreter and planner on two joints (linuxcnc/configs/xy-table). Checked
     * against LinuxCNC's own reference (what its planner made of the program), and
     * against ctrld on the same plant with the same gains: the ISO 230-4 figures of
     * the two controllers agreed within 1.1 % when this was written (G 69.67 against
     * 68.93 um); 3 % leaves room for LinuxCNC's own timing and no more. */
    static const char *const iso[] = {"iso230.cw.G_um", "iso230.ccw.G_um", "iso230.cw.F_um",
                                      "iso230.ccw.F_um", "iso230.H_um", "iso230.reversal_spike_um"};
    double lc[6] = {NAN, NAN, NAN, NAN, NAN, NAN};
    CHECK_CASE("a G2/G3 circle through LinuxCNC on two joints: its reference runs on the "
               "circle both ways at the programmed feed, and the ISO 230-4 figures are ctrld's "
               "within 3 %%")
    {
        int st = hil_run("tests/linuxcnc/circle.ini", "circle", NULL, 120);
        CHECK(st == 0, "exit %d:\n%s", st, log_);
        path_of(sum, sizeof sum, "circle", "summary.json");
        CHECK(!strcmp(json_str(sum, "linuxcnc.result", buf, sizeof buf), "done"), "result %s", buf);
        CHECK(json_num(sum, "killed") == 0, "LinuxCNC's limit tripped");
        char prog[300], text[8192] = "";
        path_of(prog, sizeof prog, "circle", "linuxcnc/program.ngc");
        proc_slurp(prog, text, sizeof text);
        CHECK(strstr(text, "G2 X") && strstr(text, "G3 X") && strstr(text, " P1"),
              "program.ngc has no full G2 and G3 circle:\n%s", text);
        /* LinuxCNC's commanded X-Y (joint.N.motor-pos-cmd, on ctrl and y.ctrl) about the
         * centre, the plant's start (75, 75) mm. */
        path_of(lcm, sizeof lcm, "circle", "run.lcm");
        struct runlog l;
        struct hb_err e = {0};
        CHECK(runlog_load(&l, lcm, &e) == 0, "%s", e.msg);
        int ay = runlog_axis(&l, "y");
        size_t nx = 0, ny = 0;
        const hil_ctrl_t *cx = runlog_axis_data(&l, 0, HIL_MSG_CTRL, &nx);
        const hil_ctrl_t *cy = ay > 0 ? runlog_axis_data(&l, ay, HIL_MSG_CTRL, &ny) : NULL;
        CHECK(cx && cy && nx == ny && nx > 50000, "ctrl %zu, y.ctrl %zu samples", nx, ny);
        const double R = 0.010, F = 2000 / 60e3;
        double rmax = 0, turned[2] = {0, 0}, vdev = 0, last = NAN;
        size_t on = 0;
        for (size_t i = 0; cy && i < nx && i < ny; i++) {
            if (cx[i].tick < (int64_t)l.bench.frame_hz) /* before start_s: homing */
                continue;
            double qx = cx[i].x_ref_m - 0.075, qy = cy[i].x_ref_m - 0.075, r = hypot(qx, qy);
            rmax = fmax(rmax, r);
            double a = atan2(qy, qx);
            if (fabs(r - R) < 1e-6 && isfinite(last)) {
                double d = a - last;
                d -= 2 * M_PI * round(d / (2 * M_PI));
                turned[d < 0 ? 0 : 1] += fabs(d);
                /* Away from where the lead arcs meet the circle: the programmed feed. */
                if (fabs(sin(a)) > 0.2) {
                    double v = hypot(cx[i].v_ref_mps, cy[i].v_ref_mps);
                    vdev = fmax(vdev, fabs(v - F) / F);
                    on++;
                }
            }
            last = a;
        }
        CHECK(rmax < R + 1e-6, "LinuxCNC's reference went %.3f um outside the circle",
              (rmax - R) * 1e6);
        CHECK(turned[0] > 1.99 * M_PI && turned[0] < 2.01 * M_PI && turned[1] > 1.99 * M_PI &&
                  turned[1] < 2.01 * M_PI,
              "on the circle it turned %.1f deg clockwise, %.1f counter-clockwise",
              turned[0] * 180 / M_PI, turned[1] * 180 / M_PI);
        CHECK(on > 10000 && vdev < 0.005, "its feed on the circle is off by %.2f %% (%zu samples)",
              vdev * 100, on);
        runlog_free(&l);
        for (int i = 0; i < 6; i++)
            lc[i] = json_num(sum, iso[i]);
        char sum2[300];
        int st2 = hil_run("tests/linuxcnc/circle.ini", "circle-ctrld",
                          (const char *[]){"--set", "controller.kind=ctrld", NULL}, 120);
        CHECK(st2 == 0, "ctrld: exit %d:\n%s", st2, log_);
        path_of(sum2, sizeof sum2, "circle-ctrld", "summary.json");
        for (int i = 0; i < 6; i++) {
            double c = json_num(sum2, iso[i]);
            CHECK(isfinite(lc[i]) && lc[i] > 1 && fabs(lc[i] - c) <= 0.03 * c,
                  "%s: LinuxCNC %.3f um, ctrld %.3f um", iso[i], lc[i], c);
        }
        CHECK(leftovers(why, sizeof why) == 0, "left behind: %s", why);
    }

    CHECK_CASE("the Y axis's plant killed with SIGKILL mid-circle under LinuxCNC: restarted, "
               "no trip, the same ISO 230-4 figures to 0.01 um")
    {
        int st = hil_run("tests/linuxcnc/circle.ini", "circle-kill",
                         (const char *[]){"--kill", "plantd.y@3.5", NULL}, 120);
        CHECK(st == 0, "exit %d:\n%s", st, log_);
        path_of(sum, sizeof sum, "circle-kill", "summary.json");
        CHECK(json_num(sum, "restarts") == 1, "%g restarts", json_num(sum, "restarts"));
        CHECK(json_num(sum, "killed") == 0, "LinuxCNC's limit tripped");
        for (int i = 0; i < 6; i++)
            CHECK_NEAR(json_num(sum, iso[i]), lc[i], 0.01);
        CHECK(leftovers(why, sizeof why) == 0, "left behind: %s", why);
    }

    CHECK_CASE("LinuxCNC's rtapi_app killed with SIGKILL mid-run: named with its pid, the bench "
               "stops, nothing is left")
    kill_mid_run("kill-rtapi", "rtapi_app");

    /* milltask leaves its parent; hil, a subreaper, inherits it. */
    CHECK_CASE("LinuxCNC's milltask (its interpreter and task) killed mid-run: named with its "
               "pid, the bench stops, nothing is left")
    kill_mid_run("kill-task", "milltask");

    CHECK_CASE("hil run interrupted (SIGINT) mid-program: the bench and LinuxCNC stop, nothing "
               "is left")
    {
        char out[256], hil[300], path[300];
        snprintf(out, sizeof out, "%s/interrupt", base);
        snprintf(path, sizeof path, "%s/interrupt.log", base);
        unlink(path);
        char *argv[] = {(char *)proc_bin("hil", hil, sizeof hil), "run", "tests/linuxcnc/short.ini",
                        "--out", out, "--instance", inst, NULL};
        pid_t p = proc_start(argv, path);
        CHECK(wait_running("interrupt", 60), "the program never ran");
        kill(p, SIGINT);
        int st = proc_wait(p, 90);
        proc_slurp(path, log_, sizeof log_);
        CHECK(st == 1, "exit %d:\n%s", st, log_);
        CHECK(strstr(log_, "interrupted") != NULL, "%s", log_);
        CHECK(leftovers(why, sizeof why) == 0, "left behind: %s", why);
    }

    CHECK_CASE("a program LinuxCNC refuses ends the run before the bench starts, with "
               "LinuxCNC's words and the program's line")
    {
        static const struct {
            const char *prog, *says;
        } bad[] = {{"tests/linuxcnc/syntax.ngc:4:", "No characters found in reading real value"},
                   {"tests/linuxcnc/limit.ngc:3:", "MAX_LIMIT"}};
        for (int i = 0; i < 2; i++) {
            char set[200];
            snprintf(set, sizeof set, "motion.gcode=%.*s", (int)(strlen(bad[i].prog) - 3),
                     bad[i].prog);
            int st = hil_run("tests/linuxcnc/short.ini", "bad", (const char *[]){"--set", set, NULL},
                             60);
            CHECK(st == 1, "%s: exit %d:\n%s", bad[i].prog, st, log_);
            CHECK(strstr(log_, bad[i].prog) && strstr(log_, bad[i].says), "%s:\n%s", bad[i].prog,
                  log_);
            char l[300];
            path_of(l, sizeof l, "bad", "run.lcm");
            CHECK(access(l, F_OK) != 0, "%s: the bench ran", bad[i].prog);
            CHECK(leftovers(why, sizeof why) == 0, "left behind: %s", why);
        }
    }

    CHECK_CASE("no LinuxCNC on the machine: the message names the package")
    {
        char hil[300], out[256];
        snprintf(out, sizeof out, "%s/nolcnc", base);
        /* LinuxCNC's programs are looked for on PATH, as its own script finds them. */
        char *argv[] = {"/usr/bin/env", "PATH=/nonexistent", (char *)proc_bin("hil", hil, sizeof hil),
                        "run", "tests/linuxcnc/short.ini", "--out", out, "--instance", inst, NULL};
        int st = proc_run(argv, log_, sizeof log_, 30);
        CHECK(st == 1 && strstr(log_, "apt-get install linuxcnc-uspace"), "exit %d:\n%s", st, log_);
    }

    CHECK_CASE("realtime: LinuxCNC on its own timer beside the bench's; the exchange is "
               "measured")
    {
        int st = hil_run("tests/linuxcnc/short.ini", "rt", (const char *[]){"--mode", "realtime", NULL},
                         90);
        CHECK(st == 0, "exit %d:\n%s", st, log_);
        path_of(sum, sizeof sum, "rt", "summary.json");
        CHECK(!strcmp(json_str(sum, "linuxcnc.result", buf, sizeof buf), "done"), "result %s", buf);
        double ex = json_num(sum, "linuxcnc.rt.exchanges"), cyc = json_num(sum, "linuxcnc.rt.bench_cycles");
        CHECK(ex > 5000 && cyc > 5000, "%g exchanges, %g bench cycles", ex, cyc);
        /* One clock (CLOCK_MONOTONIC) under both, the same period. */
        CHECK(fabs(json_num(sum, "linuxcnc.rt.drift_ppm")) < 50, "drift %g ppm",
              json_num(sum, "linuxcnc.rt.drift_ppm"));
        CHECK(isfinite(json_num(sum, "linuxcnc.rt.phase_mean_us")), "no phase");
        CHECK(json_num(sum, "linuxcnc.rt.cycles_without_command_share") < 0.5, "%g of the cycles "
              "without a command", json_num(sum, "linuxcnc.rt.cycles_without_command_share"));
        CHECK(leftovers(why, sizeof why) == 0, "left behind: %s", why);
    }

    CHECK_CASE("LinuxCNC's halsampler recording of a plant with an offset force: hil doctor "
               "names the effect from it")
    {
        int st = hil_run("tests/linuxcnc/offset.ini", "offset", NULL, 120);
        CHECK(st == 0, "exit %d:\n%s", st, log_);
        char rec[300], dout[300], hil[300], docjson[400];
        path_of(rec, sizeof rec, "offset", "linuxcnc/record.txt");
        snprintf(dout, sizeof dout, "%s/doctor", base);
        char *argv[] = {(char *)proc_bin("hil", hil, sizeof hil), "doctor", "--data", rec, "--map",
                        "tests/linuxcnc/record.map", "--params", "params/paper.ini", "--out", dout,
                        "--no-plots", NULL};
        st = proc_run(argv, log_, sizeof log_, 120);
        CHECK(st == 0, "hil doctor: exit %d:\n%s", st, log_);
        snprintf(docjson, sizeof docjson, "%s/doctor.json", dout);
        json_error_t je;
        json_t *d = json_load_file(docjson, 0, &je);
        json_t *step = d ? json_array_get(json_object_get(d, "steps"), 0) : NULL;
        const char *eff = json_string_value(json_object_get(step, "effect"));
        CHECK(eff && !strcmp(eff, "offset_force"), "first step: %s\n%s", eff ? eff : "none", log_);
        json_decref(d);
        CHECK(strstr(log_, "offset_force_n = 10") != NULL, "the fitted force is not 10 N:\n%s", log_);
        /* The same recording through hil replay: its commands through the model with the
         * force, every sample a state. */
        char rout[300];
        snprintf(rout, sizeof rout, "%s/replay", base);
        char *rargv[] = {(char *)proc_bin("hil", hil, sizeof hil), "replay", rec, "--map",
                         "tests/linuxcnc/record.map", "--set", "plant.offset_force=on", "--set",
                         "plant.offset_force_n=10", "--out", rout, NULL};
        st = proc_run(rargv, log_, sizeof log_, 120);
        CHECK(st == 0 && strstr(log_, "replayed "), "hil replay: exit %d:\n%s", st, log_);
    }

    CHECK_CASE("an installed HAL component that is not this build: an ordinary user is told "
               "how to install it, root installs it (as make install-linuxcnc does)")
    {
        char so[300], cmd[1200], hil[300];
        snprintf(so, sizeof so, "%s/linuxcnc/hilbench.so", proc_build());
        const char *inst_so = HIL_LINUXCNC_RTLIB "/hilbench.so";
        snprintf(cmd, sizeof cmd, "cmp -s %s %s", so, inst_so);
        CHECK(system(cmd) == 0, "the cases above ran another build than %s", so);
        if (geteuid() == 0) {
            /* Another build: this one with a byte more. */
            snprintf(cmd, sizeof cmd, "printf x >> %s", inst_so);
            CHECK(system(cmd) == 0, "%s", cmd);
            char out[256];
            snprintf(out, sizeof out, "%s/other", base);
            mkdir(out, 0755);
            CHECK(chown(out, bench_uid, (gid_t)-1) == 0, "chown: %s", strerror(errno));
            char *argv[] = {"/usr/sbin/runuser", "-u", LCNC_BENCH_USER, "--",
                            (char *)proc_bin("hil", hil, sizeof hil), "run", "tests/linuxcnc/short.ini",
                            "--out", out, "--instance", inst, NULL};
            int st = proc_run(argv, log_, sizeof log_, 30);
            CHECK(st == 1 && strstr(log_, "is not this checkout's build") &&
                      strstr(log_, "sudo make install-linuxcnc"),
                  "as %s: exit %d:\n%s", LCNC_BENCH_USER, st, log_);
            /* Root: installed, then the run goes on (to LinuxCNC's refusal of the
             * program, which needs the component loaded: it is the quick way through). */
            st = hil_run("tests/linuxcnc/short.ini", "other",
                         (const char *[]){"--set", "motion.gcode=tests/linuxcnc/syntax.ngc", NULL}, 60);
            CHECK(st == 1 && strstr(log_, "installed this checkout's HAL component as") &&
                      strstr(log_, "No characters found in reading real value"),
                  "as root: exit %d:\n%s", st, log_);
            snprintf(cmd, sizeof cmd, "cmp -s %s %s", so, inst_so);
            bool same = system(cmd) == 0;
            CHECK(same, "root's run did not install %s", so);
            snprintf(cmd, sizeof cmd, "install -m 644 %s %s", so, inst_so);
            if (!same && system(cmd) != 0)
                fprintf(stderr, "could not put %s back\n", so);
            struct stat sb;
            CHECK(stat(inst_so, &sb) == 0 && (sb.st_mode & 07777) == 0644 && sb.st_uid == 0,
                  "%s: mode %o uid %u", inst_so, (unsigned)(sb.st_mode & 07777), (unsigned)sb.st_uid);
            CHECK(leftovers(why, sizeof why) == 0, "left behind: %s", why);
        }
    }

    CHECK_CASE("hil run works for an ordinary user too (root runs it as %s)", LCNC_BENCH_USER)
    {
        if (geteuid() != 0) {
            /* Every case above ran as this ordinary user. */
            CHECK(nref == 2, "the first case did not run");
        } else {
            char out[256], hil[300], cwd[512];
            snprintf(out, sizeof out, "%s/user", base);
            mkdir(out, 0755);
            CHECK(chown(out, bench_uid, (gid_t)-1) == 0, "chown: %s", strerror(errno));
            CHECK(getcwd(cwd, sizeof cwd) != NULL, "getcwd");
            char *argv[] = {"/usr/sbin/runuser", "-u", LCNC_BENCH_USER, "--",
                            (char *)proc_bin("hil", hil, sizeof hil), "run", "tests/linuxcnc/short.ini",
                            "--out", out, "--instance", inst, "--quiet", NULL};
            int st = proc_run(argv, log_, sizeof log_, 90);
            CHECK(st == 0, "exit %d:\n%s", st, log_);
            path_of(sum, sizeof sum, "user", "summary.json");
            double m[64];
            int n = moves_of(sum, m, 16);
            CHECK(n == nref, "%d moves", n);
            for (int i = 0; i < 4 * n && i < 4 * nref; i++)
                CHECK_NEAR(m[i], ref[i], 0.01);
        }
        CHECK(leftovers(why, sizeof why) == 0, "left behind: %s", why);
    }

    char rm[300];
    snprintf(rm, sizeof rm, "rm -rf %s", base);
    if (system(rm) != 0)
        fprintf(stderr, "could not remove %s\n", base);
    return check_done();
}
