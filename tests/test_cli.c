/* Bad input everywhere a user can give it: every daemon's command line,
 * every hil subcommand, scenario files with an unknown key, a bad number, a missing
 * file, impossible combinations. Each must fail before anything starts, with a
 * message that names the file, line and key (or the option) and exit non-zero;
 * --help exits 0. */
#include <dirent.h>
#include <fcntl.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <jansson.h>
#include <lcm/eventlog.h>

#include "tests/check.h"
#include "tests/corrupt.h"
#include "harness/json.h"
#include "harness/proc.h"

static char hil[256], dir[128], out[65536];

static const char *write_file(const char *name, const char *text)
{
    static char path[4][300];
    static int k;
    char *p = path[k++ % 4];
    snprintf(p, 300, "%s/%s", dir, name);
    FILE *f = fopen(p, "w");
    fputs(text, f);
    fclose(f);
    return p;
}

static int shm_count(const char *inst)
{
    char pre[96];
    snprintf(pre, sizeof pre, "hil.%s.", inst);
    DIR *d = opendir("/dev/shm");
    int n = 0;
    struct dirent *de;
    while (d && (de = readdir(d)))
        n += !strncmp(de->d_name, pre, strlen(pre));
    if (d)
        closedir(d);
    return n;
}

/* hil run on a bad scenario: non-zero, the message has every needle, and nothing ran. */
static void bad_run(const char *scen, const char *set, const char *const *needles)
{
    char rd[300], rm[400];
    snprintf(rd, sizeof rd, "%s/run", dir);
    snprintf(rm, sizeof rm, "rm -rf %s", rd);
    if (system(rm) != 0) {
        CHECK_FAIL("%s failed: the case cannot run hil", rm);
        return;
    }
    char *argv[12];
    int n = 0;
    argv[n++] = hil;
    argv[n++] = "run";
    argv[n++] = (char *)scen;
    argv[n++] = "--out";
    argv[n++] = rd;
    argv[n++] = "--instance";
    argv[n++] = "test-cli";
    if (set) {
        argv[n++] = "--set";
        argv[n++] = (char *)set;
    }
    argv[n] = NULL;
    int st = proc_run(argv, out, sizeof out, 30);
    CHECK(st == 1, "exit %d: %s", st, out);
    for (int i = 0; needles[i]; i++)
        CHECK(strstr(out, needles[i]), "message lacks '%s': %s", needles[i], out);
    struct stat sb;
    char lg[400];
    snprintf(lg, sizeof lg, "%s/plantd.log", rd);
    CHECK(stat(lg, &sb) != 0, "a daemon was started");
    CHECK(stat(rd, &sb) != 0, "the run directory was created");
    CHECK(shm_count("test-cli") == 0, "shared memory was created");
}

static unsigned char *slurp_bin(const char *p, size_t *len)
{
    FILE *f = fopen(p, "rb");
    if (!f)
        return NULL;
    fseek(f, 0, SEEK_END);
    *len = (size_t)ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char *b = malloc(*len ? *len : 1);
    if (fread(b, 1, *len, f) != *len) {
        free(b);
        b = NULL;
    }
    fclose(f);
    return b;
}

static void spit_bin(const char *p, const unsigned char *b, size_t len)
{
    FILE *f = fopen(p, "wb");
    if (f) {
        fwrite(b, 1, len, f);
        fclose(f);
    }
}

/* Writes to dst the log src with the first event on channel patched: n big-endian bytes
 * of v at offset off of its LCM payload (after the 8-byte type fingerprint). */
static void patch_log(const char *src, const char *dst, const char *channel, size_t off,
                      uint64_t v, int n)
{
    size_t len;
    unsigned char *b = slurp_bin(src, &len);
    for (size_t at = 0; b && at + 28 <= len;) {
        size_t cl = (size_t)b[at + 22] << 8 | b[at + 23];
        size_t dl = (size_t)b[at + 24] << 24 | (size_t)b[at + 25] << 16 |
                    (size_t)b[at + 26] << 8 | b[at + 27];
        if (cl == strlen(channel) && !memcmp(b + at + 28, channel, cl)) {
            unsigned char *d = b + at + 28 + cl + 8 + off;
            for (int i = 0; i < n; i++)
                d[i] = (unsigned char)(v >> (8 * (n - 1 - i)));
            break;
        }
        at += 28 + cl + dl;
    }
    if (b)
        spit_bin(dst, b, len);
    free(b);
}

/* argv with its stdout and stderr in files of their own. Returns proc_wait's status. */
static int run_split(char *const argv[], const char *out_path, const char *err_path,
                     double timeout_s)
{
    fflush(stdout);
    fflush(stderr);
    pid_t p = fork();
    if (p == 0) {
        int o = open(out_path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
        int e = open(err_path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
        if (o < 0 || e < 0)
            _exit(126);
        dup2(o, 1);
        dup2(e, 2);
        execv(argv[0], argv);
        _exit(127);
    }
    return proc_wait(p, timeout_s);
}

/* The last line of text (without its newline) into line. */
static void last_line(const char *text, char *line, size_t len)
{
    size_t n = strlen(text);
    while (n && text[n - 1] == '\n')
        n--;
    size_t b = n;
    while (b && text[b - 1] != '\n')
        b--;
    snprintf(line, len, "%.*s", (int)(n - b), text + b);
}

/* A tmpfs of its own at mnt (made here). Returns 0, or -1 after a failed CHECK. */
static int mount_tmpfs(const char *mnt, const char *opts)
{
    char cmd[600];
    if (geteuid() != 0) {
        CHECK(0, "needs root to mount a tmpfs (run it as root, or as another user under "
                 "`unshare -rm`)");
        return -1;
    }
    mkdir(mnt, 0755);
    snprintf(cmd, sizeof cmd, "mount -t tmpfs -o %s tmpfs %s", opts, mnt);
    if (system(cmd) != 0) {
        CHECK(0, "%s failed", cmd);
        rmdir(mnt);
        return -1;
    }
    return 0;
}

static void umount_tmpfs(const char *mnt)
{
    char cmd[400];
    snprintf(cmd, sizeof cmd, "umount %s", mnt);
    CHECK(system(cmd) == 0, "%s failed", cmd);
    rmdir(mnt);
}

/* Whether path is a whole PNG as node's zlib reads it (not our check): the signature,
 * chunks whose CRC-32 is right, IHDR first, IEND last, nothing after it. */
static bool png_whole(const char *path)
{
    char js[1400], res[256];
    snprintf(js, sizeof js,
             "const b = require('fs').readFileSync(process.argv[1]), z = require('zlib');"
             "let ok = b.subarray(0, 8).equals(Buffer.from([137,80,78,71,13,10,26,10]));"
             "let at = 8, types = [];"
             "while (ok && at + 12 <= b.length) {"
             "  const n = b.readUInt32BE(at), t = b.subarray(at + 4, at + 8);"
             "  if (at + 12 + n > b.length) { ok = false; break; }"
             "  ok = z.crc32(b.subarray(at + 4, at + 8 + n)) === b.readUInt32BE(at + 8 + n);"
             "  types.push(t.toString('latin1')); at += 12 + n;"
             "}"
             "ok = ok && at === b.length && types[0] === 'IHDR' && types.at(-1) === 'IEND';"
             "console.log(ok ? 'whole' : 'not whole');");
    int st = proc_run((char *[]){"/usr/bin/env", "node", "-e", js, (char *)path, NULL}, res,
                      sizeof res, 30);
    return st == 0 && !strncmp(res, "whole", 5);
}

/* Whether path is an LCM log of whole events to its very end, as LCM's reader reads it;
 * *states: its state events. */
static bool lcm_whole(const char *path, long long *states)
{
    *states = 0;
    lcm_eventlog_t *log = lcm_eventlog_create(path, "r");
    if (!log)
        return false;
    lcm_eventlog_event_t *ev;
    int64_t n = 0;
    bool numbered = true;
    while ((ev = lcm_eventlog_read_next_event(log))) {
        numbered &= ev->eventnum == n++;
        *states += !strcmp(ev->channel, "state");
        lcm_eventlog_free_event(ev);
    }
    struct stat sb;
    bool whole = numbered && n > 0 && stat(path, &sb) == 0 && ftell(log->f) == sb.st_size;
    lcm_eventlog_destroy(log);
    return whole;
}

/* The outputs of a run that the last line of hil run may list. */
static const char *const run_results[] = {"run.lcm", "summary.json", "position.png",
                                          "following_error.png", "command.png", NULL};

/* Checks the last line of hil run's stdout against the run directory rd: it lists
 * exactly the results that are there, and each is whole. Returns the state events of
 * run.lcm (-1 when it is not listed). */
static long long check_listing(const char *stdout_text, const char *rd)
{
    char line[1200], want[400];
    last_line(stdout_text, line, sizeof line);
    snprintf(want, sizeof want, "  run directory: %s (", rd);
    CHECK(!strncmp(line, want, strlen(want)), "the last line: %s", line);
    long long states = -1;
    for (int i = 0; run_results[i]; i++) {
        char path[500], item[64];
        snprintf(path, sizeof path, "%s/%s", rd, run_results[i]);
        /* "(run.lcm ...", ", summary.json", ", position.png)" */
        bool listed = false;
        for (const char *sep = "(,"; *sep; sep++) {
            snprintf(item, sizeof item, "%c%s%s", *sep, *sep == ',' ? " " : "", run_results[i]);
            const char *at = strstr(line, item);
            size_t k = strlen(item);
            listed |= at && (at[k] == ',' || at[k] == ')' || at[k] == ' ');
        }
        struct stat sb;
        bool there = lstat(path, &sb) == 0;
        CHECK(listed == there, "%s is %slisted and %sthere: %s", run_results[i],
              listed ? "" : "not ", there ? "" : "not ", line);
        if (!there)
            continue;
        CHECK(S_ISREG(sb.st_mode) && sb.st_size > 0, "%s is not a file with bytes", path);
        if (strstr(run_results[i], ".png")) {
            CHECK(png_whole(path), "%s is listed but not a whole PNG", path);
        } else if (!strcmp(run_results[i], "run.lcm")) {
            CHECK(lcm_whole(path, &states), "%s is not whole events to its end", path);
        } else {
            json_error_t err;
            json_t *root = json_load_file(path, JSON_REJECT_DUPLICATES, &err);
            CHECK(root, "%s: not JSON: %s", path, err.text);
            json_decref(root);
        }
    }
    return states;
}

int main(void)
{
    snprintf(dir, sizeof dir, "/tmp/hil-test-cli-%d", (int)getpid());
    mkdir(dir, 0755);
    proc_bin("hil", hil, sizeof hil);

    CHECK_CASE("hil run: an unknown key names file, line and key") {
        const char *f = write_file("unknown.ini", "[bench]\nduration_s = 1\n\n[controller]\nkpp = 5\n");
        bad_run(f, NULL, (const char *[]){"unknown.ini:5", "kpp", "[controller]", NULL});
    }
    CHECK_CASE("hil run: a bad number names file, line and key") {
        const char *f = write_file("badnum.ini", "[bench]\nduration_s = 1.5s\n");
        bad_run(f, NULL, (const char *[]){"badnum.ini:2", "duration_s", "1.5s", NULL});
    }
    CHECK_CASE("hil run: a missing scenario file is named") {
        bad_run("/nonexistent/scenario.ini", NULL,
                (const char *[]){"/nonexistent/scenario.ini", "cannot open", NULL});
    }
    CHECK_CASE("hil run: a missing params file names the scenario line that points to it") {
        const char *f = write_file("noparams.ini", "[plant]\nparams = nowhere.ini\n");
        bad_run(f, NULL, (const char *[]){"noparams.ini:2", "nowhere.ini", NULL});
    }
    CHECK_CASE("hil run: frame_hz not dividing plant_hz is refused") {
        const char *f = write_file("rates.ini", "[bench]\nframe_hz = 3000\nplant_hz = 80000\n");
        bad_run(f, NULL, (const char *[]){"rates.ini:3", "plant_hz", "frame_hz", NULL});
    }
    CHECK_CASE("hil run: a bad --set is named as such") {
        bad_run("scenarios/default.ini", "bench.frame_hz=ten",
                (const char *[]){"--set bench.frame_hz=ten", "frame_hz", NULL});
        bad_run("scenarios/default.ini", "nodot", (const char *[]){"--set nodot", NULL});
    }
    CHECK_CASE("hil run: impossible combinations (motion leaving the stroke, mismatched drivers, "
               "a fault without a kind)") {
        const char *f = write_file("stroke.ini", "[motion]\nprofile = sine\namplitude_m = 0.2\n");
        bad_run(f, NULL, (const char *[]){"stroke.ini:3", "amplitude_m", "stroke", NULL});
        bad_run("scenarios/default.ini", "controller.driver=lcm",
                (const char *[]){"controller", "driver", "must match", NULL});
        const char *g = write_file("fault.ini", "[fault.x]\nstart_s = 1\n");
        bad_run(g, NULL, (const char *[]){"fault.x", "kind", NULL});
        const char *h = write_file("delay.ini",
                                   "[fault.d]\nkind = delay\ndelay_ms = 1.25\n");
        bad_run(h, NULL, (const char *[]){"delay.ini:3", "delay_ms", "1.2", "1.3", NULL});
        const char *l = write_file("longdelay.ini", "[fault.d]\nkind = delay\ndelay_ms = 300\n");
        bad_run(l, NULL, (const char *[]){"longdelay.ini:3", "delay_ms", "delay line", NULL});
    }
    CHECK_CASE("hil run: LinuxCNC's keys in a scenario that cannot use them, and the entries "
               "of its INI the bench owns, are refused before anything starts") {
        bad_run("scenarios/default.ini", "motion.profile=gcode",
                (const char *[]){"gcode = FILE.ngc", NULL});
        const char *g = write_file("gcode.ini", "[motion]\nprofile = gcode\ngcode = x.ngc\n");
        bad_run(g, NULL, (const char *[]){"ctrld has no G-code interpreter", NULL});
        bad_run("scenarios/default.ini", "controller.kind=linuxcnc",
                (const char *[]){"profile = gcode", NULL});
        bad_run("scenarios/linuxcnc/table2-2.ini", "linuxcnc.JOINT_0.FERROR=9",
                (const char *[]){"FERROR", "fe_limit_m", NULL});
        bad_run("scenarios/linuxcnc/table2-2.ini", "linuxcnc.EMCMOT.SERVO_PERIOD=1000000",
                (const char *[]){"SERVO_PERIOD", "servo cycle", "realtime", NULL});
        bad_run("scenarios/linuxcnc/table2-2.ini", "linuxcnc.HILBENCH.INSTANCE=x",
                (const char *[]){"[HILBENCH] is written by hil run", NULL});
        bad_run("scenarios/linuxcnc/table2-2.ini", "controller.loop=full",
                (const char *[]){"loop", "motor encoder", NULL});
        const char *c = write_file("ctrlx.ini", "[linuxcnc.AXIS_X]\nMAX_ACCELERATION = 10\n");
        bad_run(c, NULL, (const char *[]){"ctrlx.ini:2", "kind = linuxcnc", NULL});
    }
    CHECK_CASE("hil run: a bad plant override names the key") {
        bad_run("scenarios/default.ini", "plant.fs_pos_n=10",
                (const char *[]){"fs_pos_n", NULL});
        bad_run("scenarios/default.ini", "plant.no_such_key=1", (const char *[]){"no_such_key", NULL});
    }

    CHECK_CASE("hil run: a directory, /dev/zero or an empty file as scenario or params is "
               "refused, naming it (not run with defaults, nor read without end)")
    {
        bad_run("/dev/zero", NULL, (const char *[]){"/dev/zero", "character device", NULL});
        bad_run("/tmp", NULL, (const char *[]){"/tmp", "directory", NULL});
        const char *empty = write_file("empty.ini", "");
        bad_run(empty, NULL, (const char *[]){"empty.ini", "empty", NULL});
        const char *comments = write_file("comments.ini", "; nothing here\n[bench]\n");
        bad_run(comments, NULL, (const char *[]){"comments.ini", "no settings", NULL});
        bad_run("scenarios/default.ini", "plant.params=/tmp",
                (const char *[]){"/tmp", "directory", "[plant] params", NULL});
        bad_run("scenarios/default.ini", "plant.params=/dev/zero",
                (const char *[]){"/dev/zero", "character device", NULL});
        char set[400];
        snprintf(set, sizeof set, "plant.params=%s", empty);
        bad_run("scenarios/default.ini", set, (const char *[]){"empty.ini", "empty", NULL});
        /* A pseudo-file of /proc has size 0 whatever it holds (/proc/kmsg blocks a read). */
        bad_run("scenarios/default.ini", "plant.params=/proc/self/status",
                (const char *[]){"/proc/self/status", "empty", NULL});
    }
    CHECK_CASE("hil replay, hil doctor: /dev/zero behind a .csv name, a directory: refused")
    {
        char zero[300];
        snprintf(zero, sizeof zero, "%s/zero.csv", dir);
        unlink(zero);
        CHECK(symlink("/dev/zero", zero) == 0, "symlink");
        int st =
            proc_run((char *[]){hil, "replay", zero, "--out", dir, NULL}, out, sizeof out, 20);
        CHECK(st == 1 && strstr(out, "zero.csv") && strstr(out, "character device"),
              "replay: exit %d: %s", st, out);
        char dd[300];
        snprintf(dd, sizeof dd, "%s/doctor", dir);
        st = proc_run((char *[]){hil, "doctor", "--data", zero, "--params", "params/paper.ini",
                                 "--out", dd, NULL},
                      out, sizeof out, 20);
        CHECK(st == 1 && strstr(out, "zero.csv") && strstr(out, "character device"),
              "doctor: exit %d: %s", st, out);
        st = proc_run((char *[]){hil, "doctor", "--data", zero, "--params", "/dev/zero",
                                 "--out", dd, NULL},
                      out, sizeof out, 20);
        CHECK(st == 1 && strstr(out, "/dev/zero") && strstr(out, "character device"),
              "doctor --params /dev/zero: exit %d: %s", st, out);
        st = proc_run((char *[]){hil, "replay", zero, "--params", "/tmp", "--out", dir, NULL},
                      out, sizeof out, 20);
        CHECK(st == 1, "replay --params /tmp: exit %d: %s", st, out);
        st = proc_run((char *[]){hil, "log", "export", "/dev/zero", NULL}, out, sizeof out, 20);
        CHECK(st == 1 && strstr(out, "character device"), "log export /dev/zero: exit %d: %s",
              st, out);
        st = proc_run((char *[]){hil, "doctor", "--data", zero, "--params", "params/paper.ini",
                                 "--out", dd, "--window-s", "1e-300", NULL},
                      out, sizeof out, 20);
        CHECK(st == 1 && strstr(out, "--window-s"), "doctor --window-s 1e-300: exit %d: %s", st,
              out);
        st = proc_run((char *[]){hil, "doctor", "--data", zero, "--params", "params/paper.ini",
                                 "--out", dd, "--plant-hz", "2.5e13", NULL},
                      out, sizeof out, 20);
        CHECK(st == 1 && strstr(out, "--plant-hz"), "doctor --plant-hz 2.5e13: exit %d: %s", st,
              out);
    }

    /* A real run's log, then damaged copies of it (as a careless or hostile user leaves
     * them). */
    char small[300], lcm[400], bad[400];
    snprintf(small, sizeof small, "%s/small", dir);
    snprintf(lcm, sizeof lcm, "%s/run.lcm", small);
    snprintf(bad, sizeof bad, "%s/bad.lcm", dir);
    {
        char *argv[] = {hil,
                        "run",
                        "scenarios/default.ini",
                        "--out",
                        small,
                        "--instance",
                        "test-cli",
                        "--quiet",
                        "--set",
                        "bench.duration_s=0.05",
                        "--set",
                        "motion.start_s=0.01",
                        NULL};
        int st = proc_run(argv, out, sizeof out, 60);
        CHECK_CASE("a small run for the log tests")
        {
            CHECK(st == 0, "exit %d: %s", st, out);
        }
    }
    CHECK_CASE("hil log export: a state tick of 2^40 or 2^62 is an error, not SIGSEGV or abort")
    {
        static const int sh[] = {40, 62};
        for (int i = 0; i < 2; i++) {
            patch_log(lcm, bad, "state", 0, (uint64_t)1 << sh[i], 8);
            int st = proc_run((char *[]){hil, "log", "export", bad, NULL}, out, sizeof out, 20);
            char t[40];
            snprintf(t, sizeof t, "tick %llu", 1ull << sh[i]);
            CHECK(st == 1 && strstr(out, "bad.lcm") && strstr(out, t) &&
                      strstr(out, "end_tick 500"),
                  "2^%d: exit %d: %.400s", sh[i], st, out);
        }
    }
    CHECK_CASE("hil replay: a bench record with frame_hz 0, -1 or 3 is an error, not SIGFPE")
    {
        static const int64_t fhz[] = {0, -1, 3};
        char ro[300];
        snprintf(ro, sizeof ro, "%s/replay-bad", dir);
        for (int i = 0; i < 3; i++) {
            /* hil_bench_t: tick (8 bytes), then frame_hz */
            patch_log(lcm, bad, "bench", 8, (uint64_t)fhz[i], 4);
            int st = proc_run((char *[]){hil, "replay", bad, "--out", ro, NULL}, out,
                              sizeof out, 20);
            CHECK(st == 1 && strstr(out, "frame_hz") && strstr(out, "bench record"),
                  "frame_hz %lld: exit %d: %s", (long long)fhz[i], st, out);
        }
    }
    CHECK_CASE("a run.lcm cut to half: an error saying where it ends against end_tick; "
               "--partial exports what is whole")
    {
        size_t len;
        unsigned char *b = slurp_bin(lcm, &len);
        CHECK(b != NULL, "read %s", lcm);
        if (b) {
            spit_bin(bad, b, len / 2);
            int st = proc_run((char *[]){hil, "log", "export", bad, NULL}, out, sizeof out, 20);
            CHECK(st == 1 && strstr(out, "of end_tick 500") && strstr(out, "--partial"),
                  "exit %d: %.500s", st, out);
            st = proc_run((char *[]){hil, "log", "export", bad, "--partial", NULL}, out,
                          sizeof out, 20);
            int rows = 0;
            for (const char *q = out; (q = strchr(q, '\n')); q++)
                rows++;
            CHECK(st == 0 && strstr(out, "warning") && rows > 200 && rows < 300,
                  "--partial: exit %d, %d lines", st, rows);
            /* A corrupted event length ends with rc 1, not 0. */
            b[24 + 0] = 0x7f;
            spit_bin(bad, b, len);
            st = proc_run((char *[]){hil, "log", "export", bad, NULL}, out, sizeof out, 20);
            CHECK(st == 1 && strstr(out, "byte 0, event 0"), "event length: exit %d: %.300s",
                  st, out);
            free(b);
        }
    }
    CHECK_CASE("hil log export on 200 random corruptions of a run.lcm (truncations, 1/4/16-bit "
               "flips): a clean error or an export, never a signal")
    {
        size_t len;
        unsigned char *b = slurp_bin(lcm, &len);
        unsigned char *c = b ? malloc(len) : NULL;
        uint64_t x = 0x9E3779B97F4A7C15ull;
        int errors = 0, exports = 0, other = 0;
        for (int i = 0; c && i < 200; i++) {
            size_t n = corrupt(c, b, len, i, &x);
            spit_bin(bad, c, n);
            int st =
                proc_run((char *[]){hil, "log", "export", bad, "--channels", "state", NULL},
                         out, sizeof out, 20);
            if (st == 1 && strstr(out, "bad.lcm"))
                errors++;
            else if (st == 0 && !strncmp(out, "tick,t_s,state.x_table_m", 24))
                exports++;
            else {
                other++;
                CHECK(0, "corruption %d (%d flips, %zu bytes): exit %d: %.300s", i,
                      corrupt_flips(i), n, st, out);
            }
        }
        CHECK(errors + exports == 200, "%d errors, %d exports, %d other", errors, exports,
              other);
        printf("# hil log export on 200 corruptions: %d clean errors, %d exports\n", errors,
               exports);
        free(c);
        free(b);
    }

    CHECK_CASE("hil replay --set takes plant.KEY=VALUE as hil run does; a bare key, another "
               "section or an unknown key is an error, not ignored without a word")
    {
        char ro[300];
        snprintf(ro, sizeof ro, "%s/replay-set", dir);
        int st =
            proc_run((char *[]){hil, "replay", lcm, "--out", ro, NULL}, out, sizeof out, 30);
        CHECK(st == 0 && strstr(out, "x_table 0 m"), "own parameters: exit %d: %s", st, out);
        st = proc_run(
            (char *[]){hil, "replay", lcm, "--out", ro, "--set", "plant.mass_kg=90", NULL}, out,
            sizeof out, 30);
        CHECK(st == 0 && strstr(out, "largest difference") && !strstr(out, "x_table 0 m"),
              "plant.mass_kg=90 changes the replay: exit %d: %s", st, out);
        st = proc_run((char *[]){hil, "replay", lcm, "--out", ro, "--set", "mass_kg=90", NULL},
                      out, sizeof out, 30);
        CHECK(st == 1 && strstr(out, "plant.KEY=VALUE"), "bare key: exit %d: %s", st, out);
        st = proc_run(
            (char *[]){hil, "replay", lcm, "--out", ro, "--set", "plant.bogus=1", NULL}, out,
            sizeof out, 30);
        CHECK(st == 1 && strstr(out, "bogus"), "unknown key: exit %d: %s", st, out);
        st = proc_run(
            (char *[]){hil, "replay", lcm, "--out", ro, "--set", "bench.frame_hz=5", NULL}, out,
            sizeof out, 30);
        CHECK(st == 1 && strstr(out, "only the plant parameters"),
              "another section: exit %d: %s", st, out);
        st = proc_run((char *[]){hil, "replay", lcm, "--out", ro, "--set",
                                 "plant.kt_nm_per_v=1e300", NULL},
                      out, sizeof out, 30);
        CHECK(st == 1 && strstr(out, "kt_nm_per_v") && strstr(out, "plausible"),
              "Kt 1e300: exit %d: %s", st, out);
    }
    CHECK_CASE("hil replay of a CSV: --plant-hz 2.5e13 and u_V = 1e308 are errors naming the "
               "option and the row (not -2147483648 plant steps, nor -nan states)")
    {
        const char *csv =
            write_file("big.csv", "t_s,u_V\n0,0\n0.0001,0\n0.0002,1e308\n0.0003,0\n");
        char ro[300];
        snprintf(ro, sizeof ro, "%s/replay-csv", dir);
        int st = proc_run(
            (char *[]){hil, "replay", (char *)csv, "--out", ro, "--plant-hz", "2.5e13", NULL},
            out, sizeof out, 30);
        CHECK(st == 1 && strstr(out, "--plant-hz 2.5e13"), "plant-hz: exit %d: %s", st, out);
        st = proc_run((char *[]){hil, "replay", (char *)csv, "--out", ro, NULL}, out,
                      sizeof out, 30);
        CHECK(st == 1 && strstr(out, "big.csv:4") && strstr(out, "1e+308"),
              "u_V 1e308: exit %d: %s", st, out);
    }

    CHECK_CASE("hil replay of a CSV that goes non-finite (u_V = 1e308, 1e200) or holds inf or "
               "nan: an error naming the line and the quantity, and no states.csv left")
    {
        /* 2000 rows at 10 kHz, the bad value on line 902 (row 900) */
        static const char *const bad[][4] = {
            {"1e308", "x_table_m = ", "nan", "drives the model"},
            {"1e200", "x_motor_m = ", "beyond int64", "drives the model"},
            {"inf", "column u_V", "'inf'", "not a finite number"},
            {"nan", "column u_V", "'nan'", "not a finite number"}};
        for (int b = 0; b < 4; b++) {
            static char text[80000];
            size_t m = (size_t)sprintf(text, "t_s,u_V,x_motor_m,x_table_m\n");
            for (int k = 0; k < 2000; k++)
                m += (size_t)sprintf(text + m, "%.4f,%s,0.075,0.075\n", k * 1e-4,
                                     k == 900 ? bad[b][0] : "0.1");
            char name[40], ro[300], states[400];
            snprintf(name, sizeof name, "nonfinite%d.csv", b);
            const char *csv = write_file(name, text);
            snprintf(ro, sizeof ro, "%s/replay-nonfinite%d", dir, b);
            snprintf(states, sizeof states, "%s/states.csv", ro);
            int st = proc_run((char *[]){hil, "replay", (char *)csv, "--out", ro, NULL}, out,
                              sizeof out, 30);
            char line[120];
            snprintf(line, sizeof line, "%s:902", name);
            CHECK(st == 1 && strstr(out, line) && strstr(out, bad[b][1]) &&
                      strstr(out, bad[b][2]) && strstr(out, bad[b][3]) &&
                      !strstr(out, "replayed"),
                  "u_V %s: exit %d: %s", bad[b][0], st, out);
            CHECK(access(states, F_OK) != 0, "u_V %s: %s left behind", bad[b][0], states);
        }
    }

    CHECK_CASE("hil run: a duration shorter than one frame is refused (0 ticks would give a "
               "clock without an end)")
    {
        bad_run("scenarios/default.ini", "bench.duration_s=0.00001",
                (const char *[]){"--set bench.duration_s=0.00001", "duration_s", "one frame",
                                 NULL});
    }
    CHECK_CASE("hil run: a motion that cannot start before the run ends is refused, naming "
               "[motion] start_s and [bench] duration_s with their values and origins")
    {
        /* default.ini's motion starts at 0.2 s (line 24), its run lasts 5.5 s (line 9) */
        bad_run("scenarios/default.ini", "bench.duration_s=0.05",
                (const char *[]){"default.ini:24: [motion] start_s = '0.2'",
                                 "[bench] duration_s = 0.05 (--set", NULL});
        bad_run("scenarios/default.ini", "bench.duration_s=0.2",
                (const char *[]){"default.ini:24: [motion] start_s = '0.2'",
                                 "[bench] duration_s = 0.2 (--set", NULL});
        bad_run("scenarios/default.ini", "motion.start_s=5.5",
                (const char *[]){"--set motion.start_s=5.5", "[motion] start_s = '5.5'",
                                 "[bench] duration_s = 5.5 (scenarios/default.ini:9)", NULL});
        bad_run("scenarios/paper/fig6-step.ini", "motion.start_s=5",
                (const char *[]){"start_s = '5'",
                                 "duration_s = 0.8 (scenarios/paper/fig6-step.ini:7)", NULL});
        /* a G-code program too: LinuxCNC would be started for nothing */
        bad_run("scenarios/linuxcnc/table2-2.ini", "motion.start_s=40",
                (const char *[]){"start_s = '40'", "duration_s = 30", NULL});
    }
    CHECK_CASE("hil run without motion in its window prints \"no motion\" and writes null, "
               "never nan; a step that never settles says so")
    {
        char rd[300], sj[400];
        snprintf(rd, sizeof rd, "%s/nomotion", dir);
        snprintf(sj, sizeof sj, "%s/summary.json", rd);
        /* no profile: the window still starts at [motion] start_s (default 0.1 s), after
         * this run's 0.05 s */
        char text[800], cwd[512];
        if (!getcwd(cwd, sizeof cwd))
            cwd[0] = 0;
        snprintf(text, sizeof text,
                 "[bench]\nduration_s = 0.05\n[plant]\nparams = %s/params/paper.ini\n", cwd);
        const char *f = write_file("nomotion.ini", text);
        int st = proc_run(
            (char *[]){hil, "run", (char *)f, "--out", rd, "--instance", "test-cli", NULL}, out,
            sizeof out, 60);
        CHECK(st == 0 && strstr(out, "following error: no motion") && !strstr(out, "nan"),
              "exit %d: %s", st, out);
        json_error_t je;
        json_t *root = json_load_file(sj, JSON_REJECT_DUPLICATES, &je);
        CHECK(root, "%s: %s", sj, je.text);
        static const char *const keys[] = {"fe_peak_um", "fe_rms_um", "bench_fe_peak_um",
                                           "bench_fe_rms_um", "table_err_peak_um"};
        for (int k = 0; root && k < 5; k++)
            CHECK(json_is_null(json_object_get(root, keys[k])), "%s is not null", keys[k]);
        json_decref(root);
        /* a step run that ends before the step has risen */
        snprintf(rd, sizeof rd, "%s/shortstep", dir);
        st = proc_run((char *[]){hil, "run", "scenarios/paper/fig6-step.ini", "--out", rd,
                                 "--instance", "test-cli", "--set", "bench.duration_s=0.2001",
                                 NULL},
                      out, sizeof out, 60);
        CHECK(st == 0 &&
                  strstr(out, "step: rise not reached, overshoot not reached, settling "
                              "not settled") &&
                  !strstr(out, "nan"),
              "exit %d: %s", st, out);
    }
    CHECK_CASE("hil run: implausible plant parameters are refused before anything starts "
               "(Kt 1e300 would give a peak of 0.00 um; mass 1e-300 would fail only in plantd, "
               "after 10 restarts)")
    {
        static const char *const sets[][2] = {{"plant.kt_nm_per_v=1e300", "kt_nm_per_v"},
                                              {"plant.lead_m=1e-300", "lead_m"},
                                              {"plant.c1_per_n=1e300", "c1_per_n"},
                                              {"plant.mass_kg=1e-300", "mass_kg"}};
        for (int i = 0; i < 4; i++)
            bad_run("scenarios/default.ini", sets[i][0],
                    (const char *[]){sets[i][1], "plausible", "--set", NULL});
        /* Plausible, but too light for the integrator at 80 kHz: plantd's own check, made
         * before the start too. */
        bad_run("scenarios/default.ini", "plant.mass_kg=1",
                (const char *[]){"mass_kg", "plant_hz", NULL});
    }
    CHECK_CASE("hil run: numbers that divide, size or count in a daemon are range-checked at "
               "load (enc_res_m = 1e-300 overflowed the encoder counts)")
    {
        bad_run("scenarios/default.ini", "iod.enc_res_m=1e-300",
                (const char *[]){"enc_res_m", "between", NULL});
        bad_run("scenarios/default.ini", "motion.velocity_mps=1e300",
                (const char *[]){"velocity_mps", "between", NULL});
        const char *f = write_file("noise.ini", "[fault.n]\nkind = noise\nsigma_m = 10\n");
        bad_run(f, NULL, (const char *[]){"noise.ini:3", "sigma_m", "between", NULL});
    }
    CHECK_CASE("hil run: a fault section without a name, or with one too long, is refused")
    {
        const char *f = write_file("noname.ini", "[fault.]\nkind = collision\nstart_s = 1\n");
        bad_run(f, NULL, (const char *[]){"noname.ini:2", "[fault.]", "NAME", NULL});
        /* inih cuts section names at 49 characters without a word. */
        const char *g = write_file("longname.ini",
                                   "[fault.a_name_of_more_than_forty_two_characters_is_cut]\n"
                                   "kind = collision\n");
        bad_run(g, NULL, (const char *[]){"longname.ini:2", "too long", NULL});
        bad_run("scenarios/default.ini",
                "fault.a_name_of_more_than_forty_seven_characters_is_too_long.kind=collision",
                (const char *[]){"NAME", "1 to 47", NULL});
    }
    CHECK_CASE("hil run --kill: NaN, infinity or a time after the end are refused (NaN passes "
               "t < 0: plantd@nan would kill at tick 0)")
    {
        static const char *const kills[] = {"plantd@nan", "plantd@inf", "plantd@",
                                            "plantd@100"};
        for (int i = 0; i < 4; i++) {
            int st = proc_run((char *[]){hil, "run", "scenarios/default.ini", "--instance",
                                         "test-cli", "--kill", (char *)kills[i], NULL},
                              out, sizeof out, 10);
            CHECK(st == 1 && strstr(out, kills[i]), "--kill %s: exit %d: %s", kills[i], st,
                  out);
        }
        CHECK(shm_count("test-cli") == 0, "nothing started");
    }
    CHECK_CASE("hil run: a seed beyond 2^53 reaches the daemons exactly (an integer in "
               "scenario.ini: %%.17g would make them fail, or round it)")
    {
        static const char *const seeds[] = {"123456789012345678", "9007199254740993"};
        for (int i = 0; i < 2; i++) {
            char rd[300], set[64], ini[400], text[8192];
            snprintf(rd, sizeof rd, "%s/seed%d", dir, i);
            snprintf(set, sizeof set, "bench.seed=%s", seeds[i]);
            int st = proc_run((char *[]){hil, "run", "scenarios/default.ini", "--out", rd,
                                         "--instance", "test-cli", "--quiet", "--set",
                                         "bench.duration_s=0.01", "--set",
                                         "motion.start_s=0.001", "--set", set, NULL},
                              out, sizeof out, 60);
            CHECK(st == 0, "seed %s: exit %d: %s", seeds[i], st, out);
            snprintf(ini, sizeof ini, "%s/scenario.ini", rd);
            proc_slurp(ini, text, sizeof text);
            char want[64];
            snprintf(want, sizeof want, "seed = %s ;", seeds[i]);
            CHECK(strstr(text, want), "scenario.ini lacks '%s'", want);
        }
    }

    CHECK_CASE("hil sweep --vary: empty, repeated or path-like values are refused (',,,' "
               "is four empty values)")
    {
        static const char *const vary[][2] = {
            {"bench.duration_s=,,,", "empty"},
            {"controller.kp=1,,2", "value 2 is empty"},
            {"controller.kp=1,", "value 2 is empty"},
            {"controller.kp=5,5", "twice"},
            {"plant.params=../../etc/x.ini", "run directory"},
            {"controller.kp=..", "run directory"},
            {"controller.kp=1',system('x')", "run directory"}};
        for (int i = 0; i < 7; i++) {
            int st = proc_run((char *[]){hil, "sweep", "scenarios/default.ini", "--instance",
                                         "test-cli", "--vary", (char *)vary[i][0], "--out", dir,
                                         NULL},
                              out, sizeof out, 20);
            CHECK(st == 1 && strstr(out, vary[i][1]), "--vary %s: exit %d: %s", vary[i][0], st,
                  out);
        }
    }
    CHECK_CASE(
        "hil sweep --vary controller.loop=semi,full writes valid JSON (jansson reads it; "
        "\"value\": \"semi\", a string)")
    {
        char sd[300], sj[400];
        snprintf(sd, sizeof sd, "%s/sweep", dir);
        snprintf(sj, sizeof sj, "%s/sweep.json", sd);
        int st =
            proc_run((char *[]){hil, "sweep", "scenarios/default.ini", "--instance", "test-cli",
                                "--vary", "controller.loop=semi,full", "--out", sd, "--set",
                                "bench.duration_s=0.02", "--set", "motion.start_s=0.005", NULL},
                     out, sizeof out, 120);
        CHECK(st == 0, "exit %d: %s", st, out);
        json_error_t err;
        json_t *root = json_load_file(sj, JSON_REJECT_DUPLICATES, &err);
        CHECK(root, "sweep.json does not parse: %s (line %d)", err.text, err.line);
        json_t *runs = root ? json_object_get(root, "runs") : NULL;
        CHECK(json_array_size(runs) == 2, "two runs");
        const char *v0 = json_string_value(json_object_get(json_array_get(runs, 0), "value"));
        const char *v1 = json_string_value(json_object_get(json_array_get(runs, 1), "value"));
        CHECK(v0 && v1 && !strcmp(v0, "semi") && !strcmp(v1, "full"), "values %s %s",
              v0 ? v0 : "(not a string)", v1 ? v1 : "(not a string)");
        CHECK(json_is_number(json_object_get(json_array_get(runs, 1), "fe_peak_um")),
              "fe_peak_um is a number");
        json_decref(root);
    }

    CHECK_CASE("two runs given the same --out: the second is refused before it touches "
               "anything; the first completes with its own result (its run.lcm is not deleted)")
    {
        char a[300], alog[300], lcmA[400], mark[400];
        snprintf(a, sizeof a, "%s/shared", dir);
        snprintf(alog, sizeof alog, "%s/shared.log", dir);
        snprintf(lcmA, sizeof lcmA, "%s/run.lcm", a);
        snprintf(mark, sizeof mark, "%s/.hil-run", a);
        char *argv[] = {
            hil,       "run",   "scenarios/default.ini", "--out", a, "--instance", "test-cli",
            "--quiet", "--set", "bench.duration_s=3",    NULL};
        pid_t p = proc_start(argv, alog);
        struct stat sb;
        for (int t = 0; t < 1000 && !(stat(lcmA, &sb) == 0 && sb.st_size > 0); t++)
            usleep(10000);
        CHECK(stat(lcmA, &sb) == 0 && sb.st_size > 0, "the first run started logging");
        int st =
            proc_run((char *[]){hil, "run", "scenarios/default.ini", "--out", a, "--instance",
                                "test-cli2", "--set", "bench.duration_s=0.01", "--set",
                                "motion.start_s=0.001", NULL},
                     out, sizeof out, 30);
        char want[64];
        snprintf(want, sizeof want, "pid %d", (int)p);
        CHECK(st == 1 && strstr(out, "in use") && strstr(out, want), "second run: exit %d: %s",
              st, out);
        CHECK(stat(lcmA, &sb) == 0 && sb.st_size > 0, "the first run's run.lcm is gone");
        st = proc_wait(p, 120);
        CHECK(st == 0, "the first run: exit %d", st);
        char sum[400], text[4096];
        snprintf(sum, sizeof sum, "%s/summary.json", a);
        proc_slurp(sum, text, sizeof text);
        CHECK(strstr(text, "\"ticks\": 30000"), "the first run's own summary: %s", text);
        CHECK(shm_count("test-cli2") == 0, "the second run created shared memory");
    }
    CHECK_CASE("--out set to the folder of the user's scenario.ini and params.ini, or to a run "
               "directory whose scenario.ini is the input: refused, the files unchanged (not "
               "overwritten with the resolved copies)")
    {
        char u[300], us[400], up[400], before_s[4096], before_p[8192], after[8192];
        snprintf(u, sizeof u, "%s/user", dir);
        mkdir(u, 0755);
        snprintf(us, sizeof us, "%s/scenario.ini", u);
        snprintf(up, sizeof up, "%s/params.ini", u);
        FILE *f = fopen(us, "w");
        fputs("; my scenario, with comments\n[bench]\nduration_s = 0.01\n\n[plant]\nparams = "
              "params.ini\n",
              f);
        fclose(f);
        f = fopen(up, "w");
        fputs("; my params\n[mechanics]\nmass_kg = 80\n", f);
        fclose(f);
        proc_slurp(us, before_s, sizeof before_s);
        proc_slurp(up, before_p, sizeof before_p);
        int st =
            proc_run((char *[]){hil, "run", us, "--out", u, "--instance", "test-cli", NULL},
                     out, sizeof out, 30);
        CHECK(st == 1 && strstr(out, "not empty") && strstr(out, "scenario.ini"), "exit %d: %s",
              st, out);
        proc_slurp(us, after, sizeof after);
        CHECK(!strcmp(after, before_s), "scenario.ini changed: %s", after);
        proc_slurp(up, after, sizeof after);
        CHECK(!strcmp(after, before_p), "params.ini changed: %s", after);
        /* A run directory's own resolved scenario as the input of a run into it. */
        char rs[400];
        snprintf(rs, sizeof rs, "%s/scenario.ini", small);
        st =
            proc_run((char *[]){hil, "run", rs, "--out", small, "--instance", "test-cli", NULL},
                     out, sizeof out, 30);
        CHECK(st == 1 && strstr(out, "an input"), "rerun into its own directory: exit %d: %s",
              st, out);
        struct stat sb;
        char lcm2[400];
        snprintf(lcm2, sizeof lcm2, "%s/run.lcm", small);
        CHECK(stat(lcm2, &sb) == 0, "its run.lcm was removed");
    }
    CHECK_CASE("symbolic links planted in a run directory (params.ini, plot.dat, ...) are "
               "removed, not written through")
    {
        char rd[300], victim[400], lnk[400], text[256];
        snprintf(rd, sizeof rd, "%s/links", dir);
        snprintf(victim, sizeof victim, "%s/victim.txt", dir);
        char *argv[] = {hil, "run", "scenarios/default.ini", "--out", rd, "--instance",
                        "test-cli", "--quiet", "--set", "bench.duration_s=0.01", "--set",
                        "motion.start_s=0.001", NULL};
        int st = proc_run(argv, out, sizeof out, 60);
        CHECK(st == 0, "first run: exit %d: %s", st, out);
        FILE *f = fopen(victim, "w");
        fputs("victim", f);
        fclose(f);
        static const char *const names[] = {"params.ini",   "plot.dat",   "summary.json",
                                            "scenario.ini", "plantd.log", "run.lcm",
                                            "position.png", NULL};
        for (int i = 0; names[i]; i++) {
            snprintf(lnk, sizeof lnk, "%s/%s", rd, names[i]);
            unlink(lnk);
            CHECK(symlink(victim, lnk) == 0, "plant %s", lnk);
        }
        st = proc_run(argv, out, sizeof out, 60);
        CHECK(st == 0, "second run: exit %d: %s", st, out);
        proc_slurp(victim, text, sizeof text);
        CHECK(!strcmp(text, "victim"), "written through a link: %s", text);
        for (int i = 0; names[i]; i++) {
            struct stat sb;
            snprintf(lnk, sizeof lnk, "%s/%s", rd, names[i]);
            CHECK(lstat(lnk, &sb) == 0 && S_ISREG(sb.st_mode), "%s is not a regular file", lnk);
        }
    }
    CHECK_CASE("--out: a directory of nobody's (with links planted), a world-writable one, a "
               "link, a non-empty one that is not a run directory: refused")
    {
        char pub[300], r[400], victim[400], cmd[2000], text[256];
        snprintf(pub, sizeof pub, "%s/pub", dir);
        mkdir(pub, 0755);
        chmod(pub, 01777);
        chmod(dir, 0755);
        snprintf(r, sizeof r, "%s/r", pub);
        snprintf(victim, sizeof victim, "%s/victim2.txt", dir);
        FILE *f = fopen(victim, "w");
        fputs("victim", f);
        fclose(f);
        snprintf(
            cmd, sizeof cmd,
            "setpriv --reuid=nobody --regid=nogroup --clear-groups sh -c 'mkdir %s && touch "
            "%s/.hil-run && ln -s %s %s/params.ini'",
            r, r, victim, r);
        CHECK(system(cmd) == 0, "nobody prepared %s", r);
        char *argv[] = {hil, "run", "scenarios/default.ini", "--out", r, "--instance",
                        "test-cli", "--set", "bench.duration_s=0.01", "--set",
                        "motion.start_s=0.001", NULL};
        int st = proc_run(argv, out, sizeof out, 30);
        CHECK(st == 1 && strstr(out, "uid 65534"), "nobody's directory: exit %d: %s", st, out);
        proc_slurp(victim, text, sizeof text);
        CHECK(!strcmp(text, "victim"), "written through nobody's link: %s", text);
        char w[300];
        snprintf(w, sizeof w, "%s/mine-but-open", dir);
        mkdir(w, 0755);
        chmod(w, 0777);
        argv[4] = w;
        st = proc_run(argv, out, sizeof out, 30);
        CHECK(st == 1 && strstr(out, "every user"), "world-writable: exit %d: %s", st, out);
        char l[300];
        snprintf(l, sizeof l, "%s/link-to-dir", dir);
        unlink(l);
        CHECK(symlink(small, l) == 0, "symlink");
        argv[4] = l;
        st = proc_run(argv, out, sizeof out, 30);
        CHECK(st == 1 && strstr(out, "symbolic link"), "a link: exit %d: %s", st, out);
        char busy[300], note[400];
        snprintf(busy, sizeof busy, "%s/notes", dir);
        mkdir(busy, 0755);
        snprintf(note, sizeof note, "%s/todo.txt", busy);
        f = fopen(note, "w");
        fputs("mine", f);
        fclose(f);
        argv[4] = busy;
        st = proc_run(argv, out, sizeof out, 30);
        CHECK(st == 1 && strstr(out, "not empty") && strstr(out, "todo.txt"),
              "non-empty: exit %d: %s", st, out);
        CHECK(shm_count("test-cli") == 0, "shared memory was created");
    }
    CHECK_CASE("--out longer than the paths inside can be: refused before anything is created "
               "(not a truncated directory, then a confusing error)")
    {
        char longdir[1200];
        int n = snprintf(longdir, sizeof longdir, "%s/", dir);
        while (n < 1100)
            n += snprintf(longdir + n, sizeof longdir - (size_t)n, "abcdefghij/");
        int st = proc_run((char *[]){hil, "run", "scenarios/default.ini", "--out", longdir,
                                     "--instance", "test-cli", NULL},
                          out, sizeof out, 30);
        CHECK(st == 1 && strstr(out, "characters long"), "exit %d: %s", st, out);
        char first[300];
        snprintf(first, sizeof first, "%s/abcdefghij", dir);
        struct stat sb;
        CHECK(stat(first, &sb) != 0, "a directory was created");
    }

    CHECK_CASE("hil doctor --set takes plant.KEY=VALUE as hil run does; a bare key, another "
               "section, an unknown key or an implausible value is an error")
    {
        char rd[300], rl[400], dd[300], ini[400], text[16384];
        snprintf(rd, sizeof rd, "%s/doc-run", dir);
        snprintf(rl, sizeof rl, "%s/run.lcm", rd);
        snprintf(dd, sizeof dd, "%s/doc", dir);
        snprintf(ini, sizeof ini, "%s/model.ini", dd);
        int st =
            proc_run((char *[]){hil, "run", "scenarios/default.ini", "--out", rd, "--instance",
                                "test-cli", "--quiet", "--set", "bench.duration_s=0.3", "--set",
                                "motion.start_s=0.01", NULL},
                     out, sizeof out, 60);
        CHECK(st == 0, "run: exit %d: %s", st, out);
        st = proc_run((char *[]){hil, "doctor", "--data", rl, "--params", "params/paper.ini",
                                 "--out", dd, "--max-steps", "0", "--no-plots", "--window-s",
                                 "0.02", "--set", "plant.mass_kg=80", NULL},
                      out, sizeof out, 120);
        proc_slurp(ini, text, sizeof text);
        CHECK(st == 0 && strstr(text, "mass_kg = 80\n"), "plant.mass_kg=80: exit %d: %s", st,
              out);
        static const char *const bad[][2] = {{"mass_kg=80", "plant.KEY=VALUE"},
                                             {"plant.bogus=1", "bogus"},
                                             {"bench.frame_hz=5", "only the plant parameters"},
                                             {"plant.kt_nm_per_v=1e300", "plausible"}};
        for (int i = 0; i < 4; i++) {
            st =
                proc_run((char *[]){hil, "doctor", "--data", rl, "--params", "params/paper.ini",
                                    "--out", dd, "--set", (char *)bad[i][0], NULL},
                         out, sizeof out, 30);
            CHECK(st == 1 && strstr(out, bad[i][1]), "--set %s: exit %d: %s", bad[i][0], st,
                  out);
        }
    }

    static const char *const daemons[] = {"plantd", "faultd", "iod", "ctrld", "logd"};
    for (int i = 0; i < 5; i++)
        CHECK_CASE("%s: --help exits 0; a bad option, a bad scenario, no bench: exit 1 naming it",
                   daemons[i]) {
            char exe[300];
            proc_bin(daemons[i], exe, sizeof exe);
            int st = proc_run((char *[]){exe, "--help", NULL}, out, sizeof out, 10);
            CHECK(st == 0 && strstr(out, "--instance") && strstr(out, daemons[i]), "--help: %d %s",
                  st, out);
            st = proc_run((char *[]){exe, "--bogus", NULL}, out, sizeof out, 10);
            CHECK(st == 1 && strstr(out, daemons[i]), "--bogus: %d %s", st, out);
            st = proc_run((char *[]){exe, "stray", NULL}, out, sizeof out, 10);
            CHECK(st == 1 && strstr(out, "stray"), "stray argument: %d %s", st, out);
            /* logd needs --out; the others must not get it. */
            char *o1 = i == 4 ? "--out" : NULL, *o2 = "/tmp/x.lcm";
            const char *f = write_file("d.ini", "[bench]\nseed = -1x\n");
            st = proc_run((char *[]){exe, "--scenario", (char *)f, o1, o2, NULL}, out, sizeof out, 10);
            CHECK(st == 1 && strstr(out, "d.ini:2") && strstr(out, "seed"), "bad scenario: %d %s", st,
                  out);
            st = proc_run((char *[]){exe, "--instance", "no-such-bench", o1, o2, NULL}, out,
                          sizeof out, 10);
            CHECK(st == 1 && strstr(out, "no-such-bench"), "no bench: %d %s", st, out);
            st = proc_run((char *[]){exe, "--instance", "a/b", o1, o2, NULL}, out, sizeof out, 10);
            CHECK(st == 1 && strstr(out, "a/b"), "bad instance name: %d %s", st, out);
        }
    CHECK_CASE("logd without --out says it is required") {
        char exe[300];
        proc_bin("logd", exe, sizeof exe);
        int st = proc_run((char *[]){exe, NULL}, out, sizeof out, 10);
        CHECK(st == 1 && strstr(out, "--out"), "%d %s", st, out);
    }
    CHECK_CASE("hil: unknown command, missing arguments, bad files") {
        int st = proc_run((char *[]){hil, "frobnicate", NULL}, out, sizeof out, 10);
        CHECK(st == 1 && strstr(out, "frobnicate"), "%d %s", st, out);
        st = proc_run((char *[]){hil, "--help", NULL}, out, sizeof out, 10);
        CHECK(st == 0 && strstr(out, "run SCENARIO.ini"), "%d %s", st, out);
        st = proc_run((char *[]){hil, "run", NULL}, out, sizeof out, 10);
        CHECK(st == 1, "run without a scenario: %d", st);
        st = proc_run((char *[]){hil, "run", "scenarios/default.ini", "--mode", "fast", NULL}, out,
                      sizeof out, 10);
        CHECK(st == 1 && strstr(out, "fast"), "bad mode: %d %s", st, out);
        st = proc_run((char *[]){hil, "run", "scenarios/default.ini", "--kill", "nobody@1", NULL},
                      out, sizeof out, 10);
        CHECK(st == 1 && strstr(out, "nobody"), "bad --kill: %d %s", st, out);
        st = proc_run((char *[]){hil, "replay", "/nonexistent.lcm", "--out", dir, NULL}, out,
                      sizeof out, 10);
        CHECK(st == 1 && strstr(out, "/nonexistent.lcm"), "replay missing: %d %s", st, out);
        const char *notlog = write_file("notalog.lcm", "this is not an LCM log\n");
        st = proc_run((char *[]){hil, "replay", (char *)notlog, "--out", dir, NULL}, out,
                      sizeof out, 10);
        CHECK(st == 1 && strstr(out, "notalog.lcm"), "replay not a log: %d %s", st, out);
        st = proc_run((char *[]){hil, "replay", (char *)notlog, NULL}, out, sizeof out, 10);
        CHECK(st == 1 && strstr(out, "--out"), "replay without --out: %d %s", st, out);
        const char *csv = write_file("cmd.csv", "t_s,u_V\n0,0\n0.0001,oops\n");
        st = proc_run((char *[]){hil, "replay", (char *)csv, "--out", dir, NULL}, out, sizeof out, 10);
        CHECK(st == 1 && strstr(out, "cmd.csv:3") && strstr(out, "oops"), "bad CSV row: %d %s", st,
              out);
        /* A good CSV: states.csv in the input's convention, so replaying it again gives
         * exactly its own positions back. */
        char rows[200000] = "t_s,u_V\n";
        for (int k = 0; k < 3000; k++) {
            size_t n = strlen(rows);
            snprintf(rows + n, sizeof rows - n, "%.4f,%.6f\n", k * 1e-4,
                     2.0 * sin(2 * M_PI * 2.0 * k * 1e-4));
        }
        const char *good = write_file("sine.csv", rows);
        char rd1[300], rd2[300], states[320];
        snprintf(rd1, sizeof rd1, "%s/replay1", dir);
        snprintf(rd2, sizeof rd2, "%s/replay2", dir);
        snprintf(states, sizeof states, "%s/states.csv", rd1);
        st = proc_run((char *[]){hil, "replay", (char *)good, "--out", rd1, NULL}, out, sizeof out,
                      30);
        CHECK(st == 0 && strstr(out, "replayed 3000 samples"), "CSV replay: %d %s", st, out);
        st = proc_run((char *[]){hil, "replay", states, "--out", rd2, NULL}, out, sizeof out, 30);
        CHECK(st == 0 && strstr(out, "x_table 0 m") && strstr(out, "x_motor 0 m"),
              "states.csv replayed again: %d %s", st, out);
        st = proc_run((char *[]){hil, "log", "export", (char *)notlog, NULL}, out, sizeof out, 10);
        CHECK(st == 1 && strstr(out, "notalog.lcm"), "export not a log: %d %s", st, out);
        st = proc_run((char *[]){hil, "sweep", "scenarios/default.ini", NULL}, out, sizeof out, 10);
        CHECK(st == 1 && strstr(out, "--vary"), "sweep without --vary: %d %s", st, out);
        st = proc_run((char *[]){hil, "sweep", "scenarios/default.ini", "--vary",
                                 "controller.kp=1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16,17", NULL},
                      out, sizeof out, 10);
        CHECK(st == 1 && strstr(out, "at most 16 values"), "sweep with 17 values: %d %s", st,
              out);
    }
    CHECK_CASE("hil run with a 2 MB tmpfs as --out: logd stops on ENOSPC, named first and "
               "last, and is not restarted; exit 1; the last line lists only the files written "
               "whole") {
        char mnt[300], rd[400], so[400], se[400], inst[64], text[8192], line[1200], want[800];
        snprintf(mnt, sizeof mnt, "%s/full", dir);
        snprintf(rd, sizeof rd, "%s/run", mnt);
        snprintf(so, sizeof so, "%s/full.out", dir);
        snprintf(se, sizeof se, "%s/full.err", dir);
        snprintf(inst, sizeof inst, "test-cli-full-%d", (int)getpid());
        if (mount_tmpfs(mnt, "size=2m") < 0)
            break;
        /* The default run's log is about 23 MB: the disk fills in its first half second. */
        int st = run_split((char *[]){hil, "run", "scenarios/default.ini", "--out", rd,
                                      "--instance", inst, NULL},
                           so, se, 120);
        proc_slurp(se, text, sizeof text);
        CHECK(st == 1, "exit %d: %s", st, text);
        snprintf(want, sizeof want,
                 "hil: logd: cannot write %s/run.lcm: No space left on device (ENOSPC)\n", rd);
        const char *run = strstr(text, "' running ");
        const char *next = run ? strchr(run, '\n') : NULL;
        CHECK(next && !strncmp(next + 1, want, strlen(want)),
              "the first line after the start is not logd's error (%s): %s", want, text);
        CHECK(strstr(text, "logd stopped on an error that a restart would meet again: not "
                           "restarted"),
              "not said that logd is not restarted: %s", text);
        CHECK(!strstr(text, "died") && !strstr(text, "restarted as") &&
                  !strstr(text, "keeps dying"),
              "logd was restarted: %s", text);
        last_line(text, line, sizeof line);
        snprintf(want, sizeof want,
                 "hil run: failed: logd: cannot write %s/run.lcm: No space left on device "
                 "(ENOSPC)",
                 rd);
        CHECK(!strcmp(line, want), "the last line of stderr: %s", line);
        proc_slurp(so, text, sizeof text);
        long long states = check_listing(text, rd);
        last_line(text, line, sizeof line);
        snprintf(want, sizeof want, "run.lcm (its first %lld of 55000 ticks)", states);
        CHECK(states > 0 && strstr(line, want), "run.lcm has %lld states: %s", states, line);
        char path[500];
        snprintf(path, sizeof path, "%s/summary.json", rd);
        if (access(path, F_OK) == 0)
            CHECK(json_num(path, "ticks") == states && json_num(path, "restarts") == 0,
                  "summary.json: %g ticks, %g restarts", json_num(path, "ticks"),
                  json_num(path, "restarts"));
        snprintf(path, sizeof path, "%s/run.lcm.resume", rd);
        CHECK(access(path, F_OK) != 0, "%s left behind", path);
        CHECK(shm_count(inst) == 0, "shared memory left behind");
        printf("# %s\n", line);
        umount_tmpfs(mnt);
    }

    /* The bench's own run fits; the disk runs out of inodes two files before the run's
     * last: gnuplot then cannot open following_error.png and command.png, and exits 0 or
     * not; a PNG cut short or missing must not be listed. */
    CHECK_CASE("hil run on a tmpfs without inodes for the last two PNGs: exit 1 naming them, "
               "the last line lists the PNG that was written and not the others, stdout stays "
               "text") {
        char mnt[300], rd[400], so[400], se[400], inst[64], text[8192], opts[64];
        snprintf(mnt, sizeof mnt, "%s/inodes", dir);
        snprintf(rd, sizeof rd, "%s/run", mnt);
        snprintf(so, sizeof so, "%s/inodes.out", dir);
        snprintf(se, sizeof se, "%s/inodes.err", dir);
        snprintf(inst, sizeof inst, "test-cli-inodes-%d", (int)getpid());
        char *argv[] = {hil, "run", "scenarios/default.ini", "--out", rd, "--instance", inst,
                        "--set", "bench.duration_s=0.5", NULL};
        /* How many inodes a whole run takes, on the same file system. */
        if (mount_tmpfs(mnt, "size=16m,nr_inodes=1000") < 0)
            break;
        int st = run_split(argv, so, se, 120);
        proc_slurp(se, text, sizeof text);
        CHECK(st == 0, "the run with inodes to spare: exit %d: %s", st, text);
        struct statvfs v;
        long long used = statvfs(mnt, &v) == 0 ? (long long)(v.f_files - v.f_ffree) : -1;
        umount_tmpfs(mnt);
        if (st != 0 || used < 4)
            break;
        snprintf(opts, sizeof opts, "size=16m,nr_inodes=%lld", used - 2);
        if (mount_tmpfs(mnt, opts) < 0)
            break;
        st = run_split(argv, so, se, 120);
        proc_slurp(se, text, sizeof text);
        CHECK(st == 1, "exit %d: %s", st, text);
        CHECK(strstr(text, "following_error.png, command.png") && strstr(text, "full"),
              "the PNGs not written are not named: %s", text);
        proc_slurp(so, text, sizeof text);
        for (const char *c = text; *c; c++)
            if ((unsigned char)*c < 0x20 && *c != '\n') {
                CHECK(0, "stdout has byte 0x%02x at %zu (a PNG?)", (unsigned char)*c,
                      (size_t)(c - text));
                break;
            }
        check_listing(text, rd);
        char path[500];
        snprintf(path, sizeof path, "%s/position.png", rd);
        CHECK(access(path, F_OK) == 0, "position.png, for which there was an inode, is missing");
        snprintf(path, sizeof path, "%s/command.png", rd);
        CHECK(access(path, F_OK) != 0, "command.png is there without an inode for it");
        CHECK(shm_count(inst) == 0, "shared memory left behind");
        umount_tmpfs(mnt);
    }
    char cmd[200];
    snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
    if (system(cmd) != 0)
        fprintf(stderr, "cleanup failed\n");
    return check_done();
}
