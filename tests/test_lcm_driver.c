/* The LCM drivers (iod/driver_lcm.c, ctrld/driver_lcm.c) over real UDP multicast
 * (the scenario's [iod] lcm_url, udpm://239.255.76.67:7667?ttl=0 by default):
 * - table2-1 over LCM gives the fe_peak of shmwire within 5 % (in lockstep the data
 *   channels are in fact equal frame for frame);
 * - datagrams lost on purpose (HIL_LCM_DROP), iod and ctrld killed mid-run, and
 *   undecodable datagrams on the command channel: resent / counted, the run unchanged;
 * - realtime: the loop closes over LCM; a controller that stops sending: the command is
 *   held [iod] hold_frames frames, then the drive is disabled (an event), and enabled
 *   again when commands come back;
 * - an LCM URL that does not open is an error naming [iod] lcm_url. */
#include <dirent.h>
#include <stdbool.h>
#include <lcm/lcm.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "hil_io_cmd_t.h"
#include "hil_io_fb_t.h"
#include "drv/lcmio.h"
#include "tests/check.h"
#include "harness/proc.h"

static char hil[256], inst[64], base[160];
static const char *scen = "scenarios/paper/table2-1.ini";
static char out[65536];

static const char *dir(const char *name)
{
    static char b[4][300];
    static int i;
    i = (i + 1) % 4;
    snprintf(b[i], sizeof b[i], "%s/%s", base, name);
    return b[i];
}

/* hil run scen --out base/name --instance inst --quiet extra... (NULL-terminated). */
static pid_t start(const char *name, const char *const *extra, const char *log)
{
    char *argv[40];
    int n = 0;
    argv[n++] = hil;
    argv[n++] = "run";
    argv[n++] = (char *)scen;
    argv[n++] = "--out";
    argv[n++] = (char *)dir(name);
    argv[n++] = "--instance";
    argv[n++] = inst;
    argv[n++] = "--quiet";
    for (int i = 0; extra && extra[i] && n < 38; i++)
        argv[n++] = (char *)extra[i];
    argv[n] = NULL;
    unlink(log);
    return proc_start(argv, log);
}

static int run(const char *name, const char *const *extra)
{
    const char *args[40] = {"--quiet"};
    int n = 1;
    for (int i = 0; extra && extra[i] && n < 39; i++)
        args[n++] = extra[i];
    args[n] = NULL;
    return proc_hil_run(scen, dir(name), inst, args, out, sizeof out, 300);
}

static double summary(const char *name, const char *key)
{
    char path[400], buf[8192], pat[80];
    snprintf(path, sizeof path, "%s/summary.json", dir(name));
    proc_slurp(path, buf, sizeof buf);
    snprintf(pat, sizeof pat, "\"%s\": ", key);
    const char *p = strstr(buf, pat);
    if (!p)
        return NAN;
    p += strlen(pat);
    if (!strncmp(p, "false", 5))
        return 0;
    if (!strncmp(p, "true", 4))
        return 1;
    return strtod(p, NULL);
}

/* `hil log export RUN --channels CH` into the file base/RUN.CH.csv (its path in
 * path); the beginning of it into buf. */
static void export_to(const char *name, const char *ch, char *path, size_t plen, char *buf,
                      size_t len)
{
    char lcm[400];
    snprintf(lcm, sizeof lcm, "%s/run.lcm", dir(name));
    char *argv[] = {hil, "log", "export", lcm, "--channels", (char *)ch, NULL};
    snprintf(path, plen, "%s.%s.csv", dir(name), ch);
    unlink(path);
    proc_wait(proc_start(argv, path), 120);
    if (buf)
        proc_slurp(path, buf, len);
}

static void export(const char *name, const char *ch, char *buf, size_t len)
{
    char path[400];
    export_to(name, ch, path, sizeof path, buf, len);
}

static char ea[4 << 20];

/* The data channels of two runs are equal (as exported: every field, every frame); the
 * first difference in why. */
static int same_data(const char *a, const char *b, char *why, size_t len)
{
    static const char *const chans[] = {"cmd", "drive", "state", "fb", "ctrl"};
    for (int i = 0; i < 5; i++) {
        char pa[400], pb[400], cmd[1300];
        export_to(a, chans[i], pa, sizeof pa, ea, 4096);
        export_to(b, chans[i], pb, sizeof pb, NULL, 0);
        if (strlen(ea) < 200) {
            snprintf(why, len, "%s: no export of %s", a, chans[i]);
            return 0;
        }
        snprintf(cmd, sizeof cmd, "cmp %s %s > %s.cmp 2>&1", pa, pb, pa);
        if (system(cmd) != 0) {
            char c[300];
            snprintf(cmd, sizeof cmd, "%s.cmp", pa);
            proc_slurp(cmd, c, sizeof c);
            snprintf(why, len, "%s: %s", chans[i], c);
            return 0;
        }
    }
    return 1;
}

static void events(const char *name, char *buf, size_t len)
{
    export(name, "event", buf, len);
}

/* The pid of this test's ctrld (argv has "--instance inst"), or -1. */
static pid_t find_ctrld(void)
{
    DIR *d = opendir("/proc");
    struct dirent *de;
    pid_t found = -1;
    while (d && (de = readdir(d)) && found < 0) {
        char path[300], cl[1024];
        snprintf(path, sizeof path, "/proc/%s/cmdline", de->d_name);
        FILE *f = fopen(path, "r");
        if (!f)
            continue;
        size_t n = fread(cl, 1, sizeof cl - 1, f);
        fclose(f);
        cl[n] = 0;
        bool is_ctrld = strlen(cl) >= 5 && !strcmp(cl + strlen(cl) - 5, "ctrld");
        bool ours = false;
        for (size_t i = 0; i + 1 < n; i += strlen(cl + i) + 1)
            if (!strcmp(cl + i, inst))
                ours = true;
        if (is_ctrld && ours)
            found = atoi(de->d_name);
    }
    if (d)
        closedir(d);
    return found;
}

static const char *const LCM[] = {"--set", "iod.driver=lcm", "--set", "controller.driver=lcm",
                                  NULL};
#define LCM_AND(...)                                                                           \
    ((const char *const[]){"--set", "iod.driver=lcm", "--set", "controller.driver=lcm",        \
                           __VA_ARGS__, NULL})

int main(void)
{
    snprintf(inst, sizeof inst, "test-lcm-%d", (int)getpid());
    snprintf(base, sizeof base, "/tmp/hil-test-lcm-%d", (int)getpid());
    proc_bin("hil", hil, sizeof hil);
    mkdir(base, 0755);
    char why[1200];
    static char ev[1 << 20];

    CHECK_CASE("table2-1 over LCM: fe_peak within 5 %% of shmwire; data channels equal frame "
               "for frame")
    {
        int s1 = run("shm", NULL);
        int s2 = run("lcm", LCM);
        double ps = summary("shm", "fe_peak_um"), pl = summary("lcm", "fe_peak_um");
        CHECK(s1 == 0 && s2 == 0, "exit %d %d: %.800s", s1, s2, out);
        CHECK(ps > 0 && fabs(pl - ps) <= 0.05 * ps, "fe_peak_um LCM %.4f vs shmwire %.4f", pl,
              ps);
        printf("# table2-1 7.5 s: fe_peak_um LCM %.4f, shmwire %.4f; fe_rms_um LCM %.4f, "
               "shmwire %.4f\n",
               pl, ps, summary("lcm", "fe_rms_um"), summary("shm", "fe_rms_um"));
        CHECK(same_data("lcm", "shm", why, sizeof why), "%s", why);
    }

    const char *two = "bench.duration_s=2";
    CHECK_CASE("every 97th datagram lost each way (HIL_LCM_DROP): resent, the run unchanged")
    {
        int s1 = run("shm2", (const char *const[]){"--set", two, NULL});
        setenv("HIL_LCM_DROP", "97", 1);
        int s2 = run("drop", LCM_AND("--set", two));
        unsetenv("HIL_LCM_DROP");
        CHECK(s1 == 0 && s2 == 0, "exit %d %d: %.800s", s1, s2, out);
        CHECK(same_data("drop", "shm2", why, sizeof why), "%s", why);
        events("drop", ev, sizeof ev);
        const char *t = strstr(ev, "LCM controller:");
        long nfb = 0, resent = -1, asked = -1;
        if (t)
            sscanf(t, "LCM controller: %ld fb, %ld cmd resent, %ld fb asked again", &nfb,
                   &resent, &asked);
        CHECK(resent >= 100 && asked >= 100, "controller's tally: %.160s", t ? t : "(none)");
        printf("# %.*s\n", t ? (int)strcspn(t, ";\"") : 0, t ? t : "");
    }

    CHECK_CASE("iod and ctrld killed mid-run over LCM: restarted, the run unchanged")
    {
        int st = run("kill", LCM_AND("--set", two, "--kill", "iod@0.6", "--kill", "ctrld@1.3"));
        CHECK(st == 0, "exit %d: %.800s", st, out);
        events("kill", ev, sizeof ev);
        CHECK(strstr(ev, "hil:iod died") && strstr(ev, "hil:ctrld died"), "no restart events");
        CHECK(same_data("kill", "shm2", why, sizeof why), "%s", why);
    }

    CHECK_CASE("undecodable datagrams on the command channel: counted, the run unchanged")
    {
        char log[400], ch[128];
        snprintf(log, sizeof log, "%s.log", dir("junk"));
        lcmio_channel(ch, sizeof ch, inst, "cmd");
        lcm_t *l = lcm_create("udpm://239.255.76.67:7667?ttl=0");
        CHECK(l, "lcm_create");
        pid_t p = start("junk", LCM_AND("--set", two), log);
        int sent = 0, st;
        int64_t t0 = hb_now_ns();
        for (;;) {
            int wst;
            if (waitpid(p, &wst, WNOHANG) == p) {
                st = WIFEXITED(wst) ? WEXITSTATUS(wst) : 128 + WTERMSIG(wst);
                break;
            }
            if (l && hb_now_ns() - t0 > 500000000LL && sent < 50) {
                static const char junk[] = "not a hil_cmd_t";
                lcm_publish(l, ch, junk, sizeof junk);
                sent++;
            }
            usleep(10000);
        }
        if (l)
            lcm_destroy(l);
        proc_slurp(log, out, sizeof out);
        CHECK(st == 0 && sent == 50, "exit %d, %d sent: %.800s", st, sent, out);
        events("junk", ev, sizeof ev);
        const char *t = strstr(ev, "LCM bench:");
        long bad = -1;
        if (t)
            sscanf(t, "LCM bench: %*d commands, %*d dup, %ld bad", &bad);
        CHECK(bad == 50, "bench's tally: %.160s", t ? t : "(none)");
        CHECK(strstr(ev, "undecodable"), "no counts event");
        CHECK(same_data("junk", "shm2", why, sizeof why), "%s", why);
    }

    CHECK_CASE("another user's datagrams in the loop's message types, without the run's key: "
               "commands and feedback dropped and counted, the run unchanged")
    {
        char log[400], chc[128], chf[128];
        snprintf(log, sizeof log, "%s.log", dir("forged"));
        lcmio_channel(chc, sizeof chc, inst, "cmd");
        lcmio_channel(chf, sizeof chf, inst, "fb");
        pid_t p = start("forged", LCM_AND("--set", two), log);
        usleep(300000);
        /* The forger: nobody, sending what a controller and a bench would, for every frame
         * (full voltage, the drive on; positions far off), with MACs that are not the run's. */
        pid_t f = fork();
        if (f == 0) {
            if (setgid(65534) < 0 || setuid(65534) < 0)
                _exit(3);
            lcm_t *l = lcm_create("udpm://239.255.76.67:7667?ttl=0");
            if (!l)
                _exit(4);
            uint8_t buf[256];
            for (int64_t k = 0; k < 50; k++) {
                hil_io_cmd_t c = {.cmd = {.tick = 1000 + k * 200, .u_v = 10, .enable = 1}};
                hil_io_fb_t b = {.fb = {.tick = 1000 + k * 200, .motor_counts = 1 << 30}};
                memset(c.mac, (int)k, sizeof c.mac);
                memset(b.mac, (int)k, sizeof b.mac);
                int n = hil_io_cmd_t_encode(buf, 0, sizeof buf, &c);
                if (n > 0)
                    lcm_publish(l, chc, buf, (unsigned)n);
                n = hil_io_fb_t_encode(buf, 0, sizeof buf, &b);
                if (n > 0)
                    lcm_publish(l, chf, buf, (unsigned)n);
                usleep(2000);
            }
            lcm_destroy(l);
            _exit(0);
        }
        int fst = proc_wait(f, 30);
        int st = proc_wait(p, 300);
        proc_slurp(log, out, sizeof out);
        CHECK(fst == 0 && st == 0, "forger exit %d, run exit %d: %.800s", fst, st, out);
        events("forged", ev, sizeof ev);
        const char *t = strstr(ev, "LCM bench:"), *c = strstr(ev, "LCM controller:");
        long cmds = -1, fbs = -1;
        if (t)
            sscanf(t, "LCM bench: %*d commands, %*d dup, %*d bad, %ld not signed", &cmds);
        if (c)
            sscanf(c, "LCM controller: %*d fb, %*d cmd resent, %*d fb asked again, rt %*d late "
                      "%*d missing, %ld forged", &fbs);
        CHECK(cmds == 50 && fbs == 50, "dropped %ld commands, %ld feedback; events: %.300s", cmds,
              fbs, ev);
        CHECK(strstr(ev, "not signed with the run's key (dropped)"), "no counts event");
        CHECK(same_data("forged", "shm2", why, sizeof why), "%s", why);
    }

    CHECK_CASE("realtime over LCM (1 kHz frames): the loop closes, commands come in time")
    {
        int st = run(
            "rt", LCM_AND("--mode", "realtime", "--set", "bench.frame_hz=1000", "--set", two));
        CHECK(st == 0, "exit %d: %.800s", st, out);
        CHECK(summary("rt", "killed") == 0, "killed");
        events("rt", ev, sizeof ev);
        const char *t = strstr(ev, "LCM bench:");
        long fresh = -1;
        if (t)
            sscanf(t, "LCM bench: %ld commands", &fresh);
        CHECK(fresh >= 1000, "fewer than half of the 2000 commands in time: %.160s",
              t ? t : "(none)");
        printf("# realtime 1 kHz: fe_peak_um %.2f, overruns %.0f; %.*s\n",
               summary("rt", "fe_peak_um"), summary("rt", "overruns"),
               t ? (int)strcspn(t, ";\"") : 0, t ? t : "");
    }

    CHECK_CASE("realtime: a silent controller's command is held hold_frames frames, then the "
               "drive is disabled (event), enabled when commands return")
    {
        char log[400];
        snprintf(log, sizeof log, "%s.log", dir("hold"));
        pid_t p = start("hold",
                        LCM_AND("--mode", "realtime", "--set", "bench.frame_hz=1000", "--set",
                                "bench.duration_s=3", "--set", "iod.hold_frames=20",
                                /* What is held is the controller's enable: a loop
                                 * killed before the silence (a loaded host makes
                                 * commands late and the error grow) holds nothing
                                 * enabled. The hold, not the kill, is under test. */
                                "--set", "controller.fe_limit_m=1"),
                        log);
        pid_t c = -1;
        for (int i = 0; i < 500 && c < 0; i++) {
            usleep(10000);
            c = find_ctrld();
        }
        CHECK(c > 0, "ctrld of %s not found", inst);
        if (c > 0) {
            usleep(1000000);
            kill(c, SIGSTOP);
            usleep(300000);
            kill(c, SIGCONT);
        }
        int st = proc_wait(p, 120);
        proc_slurp(log, out, sizeof out);
        CHECK(st == 0, "exit %d: %.800s", st, out);
        events("hold", ev, sizeof ev);
        CHECK(strstr(ev, "no LCM command for 21 frames: drive disabled"), "no disable event");
        CHECK(strstr(ev, "LCM commands again: drive may be enabled"), "no enable event");
        CHECK(!strstr(ev, "loop killed"), "the loop was killed: nothing enabled to hold");
        /* The frames: after the last command, hold_frames held and still enabled, then
         * disabled, until commands return. */
        export("hold", "cmd", ea, sizeof ea);
        long held_on = 0, held_off = 0, best_on = 0, best_off = 0;
        for (char *line = strchr(ea, '\n'); line && line[1]; line = strchr(line + 1, '\n')) {
            long tick;
            double u;
            int en, fl;
            if (sscanf(line + 1, "%ld,%*[^,],%lf,%d,%d", &tick, &u, &en, &fl) != 4)
                continue;
            if (fl & 2) {
                if (en)
                    held_on++;
                else
                    held_off++;
            } else {
                if (held_off > best_off) {
                    best_off = held_off;
                    best_on = held_on;
                }
                held_on = held_off = 0;
            }
        }
        /* (Exactly 20 after the last command received: the event's count says so; a
         * late command just before the silence makes the held stretch longer.) */
        CHECK(best_on >= 20 && best_off > 100,
              "the longest silence: %ld frames held enabled (want 20), %ld disabled", best_on,
              best_off);
        printf("# SIGSTOP 0.3 s: %ld frames held enabled, then %ld disabled\n", best_on,
               best_off);
    }

    CHECK_CASE("an LCM URL that does not open: an error naming [iod] lcm_url")
    {
        int st = run("badurl", LCM_AND("--set", "iod.lcm_url=nosuch://x", "--set",
                                       "bench.duration_s=0.3"));
        CHECK(st != 0 && strstr(out, "lcm_url"), "exit %d: %.600s", st, out);
    }

    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf %s", base);
    if (check_failed_ == 0 && system(cmd) != 0)
        printf("# could not remove %s\n", base);
    return check_done();
}
