#include "hil/linuxcnc.h"

#include <ctype.h>
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <grp.h>
#include <linux/capability.h>
#include <math.h>
#include <pwd.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/ipc.h>
#include <sys/prctl.h>
#include <sys/shm.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include "common/infile.h"
#include "common/lockinfo.h"
#include "common/timeutil.h"
#include "hil/hil.h"

#ifndef HIL_LINUXCNC_RTLIB
#define HIL_LINUXCNC_RTLIB "/usr/lib/linuxcnc/modules"
#endif
/* LinuxCNC's NML buffers (the linuxcnc script removes them by these keys), and the
 * fixed keys of its HAL and RTAPI shared memory (hal_priv.h, rtapi_common.h,
 * uspace_common.h; motion's is [EMCMOT] SHMEM_KEY, 100 by default). */
#define LCNC_NML_FILE "/usr/share/linuxcnc/linuxcnc.nml"
#define HAL_KEY 0x48414C32
#define RTAPI_KEY 0x90280A48
#define UUID_KEY 0x48484c34
#define EMCMOT_KEY 100
#define SAMPLER_KEY 0x48534130  /* streamer.h: sampler's and streamer's FIFOs, + channel */
#define STREAMER_KEY 0x48535430

static void say(const struct lcnc *l, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void say(const struct lcnc *l, const char *fmt, ...)
{
    if (l->quiet)
        return;
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "hil: ");
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\n");
    va_end(ap);
}

static int fail(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static int fail(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "hil run: ");
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\n");
    va_end(ap);
    return -1;
}

/* A program on PATH, as the linuxcnc script and LinuxCNC's tools find each other. */
static bool on_path(const char *prog)
{
    const char *path = getenv("PATH");
    char buf[4096];
    snprintf(buf, sizeof buf, "%s", path && path[0] ? path : "/usr/bin:/bin");
    for (char *save = NULL, *d = strtok_r(buf, ":", &save); d; d = strtok_r(NULL, ":", &save)) {
        char p[4200];
        snprintf(p, sizeof p, "%s/%s", d, prog);
        if (access(p, X_OK) == 0)
            return true;
    }
    return false;
}

static int same_file_bytes(const char *a, const char *b)
{
    uint8_t *x = NULL, *y = NULL;
    size_t nx = 0, ny = 0;
    struct hil_err e;
    if (infile_read(a, INFILE_MAX_DATA, &x, &nx, &e) < 0)
        return -1;
    if (infile_read(b, INFILE_MAX_DATA, &y, &ny, &e) < 0) {
        free(x);
        return -2;
    }
    int same = nx == ny && !memcmp(x, y, nx);
    free(x);
    free(y);
    return same;
}

int lcnc_check(struct lcnc *l)
{
    l->lock_fd = -1;
    l->script = -1;
    /* The checkout: hil is <checkout>/<build>/bin/hil, with the build one or two
     * directories deep (build/, build/asan/). */
    char base[1024];
    snprintf(base, sizeof base, "%s", l->bindir);
    for (int up = 0; up < 4 && !l->srcroot[0]; up++) {
        char *slash = strrchr(base, '/');
        if (!slash)
            break;
        *slash = 0;
        char probe[1200];
        snprintf(probe, sizeof probe, "%s/linuxcnc/hil-display", base);
        if (access(probe, R_OK) == 0)
            snprintf(l->srcroot, sizeof l->srcroot, "%s", base);
    }
    if (!l->srcroot[0])
        return fail("[controller] kind = linuxcnc: cannot find the checkout's linuxcnc/ "
                    "(hil-display) above %s",
                    l->bindir);
    static const char *const progs[] = {"linuxcnc", "halcmd", "rtapi_app", "milltask", NULL};
    for (int i = 0; progs[i]; i++)
        if (!on_path(progs[i]))
            return fail("[controller] kind = linuxcnc: LinuxCNC is not installed (no %s on "
                        "PATH): sudo apt-get install linuxcnc-uspace linuxcnc-uspace-dev",
                        progs[i]);
    if (access("/usr/bin/python3", X_OK) < 0)
        return fail("[controller] kind = linuxcnc: hil-display needs /usr/bin/python3 with "
                    "LinuxCNC's modules: sudo apt-get install linuxcnc-uspace");
    snprintf(l->module, sizeof l->module, "%s/../linuxcnc/hilbench.so", l->bindir);
    const char *inst = HIL_LINUXCNC_RTLIB "/hilbench.so";
    if (access(l->module, R_OK) < 0)
        return fail("[controller] kind = linuxcnc: this checkout's HAL component is not built "
                    "(%s): it needs LinuxCNC's development files (sudo apt-get install "
                    "linuxcnc-uspace-dev), then make",
                    l->module);
    int same = same_file_bytes(l->module, inst);
    if (same == -2)
        return fail("[controller] kind = linuxcnc: LinuxCNC loads HAL components only from "
                    "%s, which has no hilbench.so: install this build with sudo make "
                    "install-linuxcnc",
                    HIL_LINUXCNC_RTLIB);
    if (same < 0)
        return fail("cannot read %s", l->module);
    if (!same)
        return fail("[controller] kind = linuxcnc: the HAL component LinuxCNC would load (%s) "
                    "is not this checkout's build (%s): install it with sudo make "
                    "install-linuxcnc",
                    inst, l->module);
    return 0;
}

int lcnc_user(struct lcnc *l)
{
    if (geteuid() != 0) {
        l->uid = geteuid();
        l->gid = getegid();
        return 0;
    }
    struct passwd *pw = getpwnam(LCNC_BENCH_USER);
    if (!pw)
        return fail("LinuxCNC refuses to run as root, so hil runs a LinuxCNC bench as the "
                    "user '%s', and there is none: create it with sudo sh scripts/deps.sh (or "
                    "useradd -m %s)",
                    LCNC_BENCH_USER, LCNC_BENCH_USER);
    if (pw->pw_uid == 0)
        return fail("the user '%s' is root: LinuxCNC needs an ordinary user", LCNC_BENCH_USER);
    l->uid = pw->pw_uid;
    l->gid = pw->pw_gid;
    snprintf(l->user, sizeof l->user, "%s", pw->pw_name);
    snprintf(l->home, sizeof l->home, "%s", pw->pw_dir);
    l->as_user = true;
    return 0;
}

/* Whether path is reachable for what: after the switch to the bench user, every
 * directory above it must let that user through. */
static int reach(const char *path, int mode, const char *what, const struct lcnc *l)
{
    if (access(path, mode) == 0)
        return 0;
    int err = errno;
    return fail("%s (%s): %s for user %s, who runs the bench: make the directories above it "
                "searchable for others (chmod o+x), or use a checkout and --out it can reach",
                what, path, strerror(err), l->user);
}

/* The two capabilities the bench's realtime mode uses (SCHED_FIFO, mlockall) kept
 * through the switch to the bench's user, and passed on to the daemons it starts as
 * ambient capabilities, so a bench that root starts runs as it would as root. An
 * ordinary user's RLIMIT_RTPRIO is 0, and raising it may be refused (a container
 * without CAP_SYS_RESOURCE). Returns 0, or -1 when the kernel refuses (the bench then
 * runs without SCHED_FIFO, and its daemons say so). */
static int keep_rt_caps(void)
{
    struct __user_cap_header_struct h = {_LINUX_CAPABILITY_VERSION_3, 0};
    struct __user_cap_data_struct d[2] = {{0}};
    uint32_t want = (1u << CAP_SYS_NICE) | (1u << CAP_IPC_LOCK);
    d[0].effective = d[0].permitted = d[0].inheritable = want;
    if (syscall(SYS_capset, &h, d) < 0)
        return -1;
    if (prctl(PR_CAP_AMBIENT, PR_CAP_AMBIENT_RAISE, CAP_SYS_NICE, 0, 0) < 0 ||
        prctl(PR_CAP_AMBIENT, PR_CAP_AMBIENT_RAISE, CAP_IPC_LOCK, 0, 0) < 0)
        return -1;
    return 0;
}

int lcnc_become(struct lcnc *l)
{
    if (!l->as_user)
        return 0;
    /* Kept through setuid: the permitted set, from which keep_rt_caps takes two. */
    if (prctl(PR_SET_KEEPCAPS, 1, 0, 0, 0) < 0)
        return fail("prctl(PR_SET_KEEPCAPS): %s", strerror(errno));
    if (initgroups(l->user, l->gid) < 0 || setgid(l->gid) < 0 || setuid(l->uid) < 0)
        return fail("cannot become user %s: %s", l->user, strerror(errno));
    if (setuid(0) == 0)
        return fail("still root after becoming %s", l->user);
    bool rt = keep_rt_caps() == 0;
    prctl(PR_SET_KEEPCAPS, 0, 0, 0, 0);
    setenv("HOME", l->home, 1);
    setenv("USER", l->user, 1);
    setenv("LOGNAME", l->user, 1);
    say(l, "LinuxCNC refuses root: the bench runs as user %s (uid %u)%s", l->user,
        (unsigned)l->uid,
        rt ? ", keeping root's right to realtime scheduling"
           : ", without root's right to realtime scheduling (the kernel refused to pass it on)");
    char p[1200];
    snprintf(p, sizeof p, "%s/plantd", l->bindir);
    if (reach(l->outdir, W_OK | X_OK, "the run directory", l) < 0 ||
        reach(p, X_OK, "the bench's programs", l) < 0)
        return -1;
    snprintf(p, sizeof p, "%s/linuxcnc/hil-display", l->srcroot);
    return reach(p, R_OK | X_OK, "LinuxCNC's front end", l);
}

/* ---- the run's configuration ------------------------------------------------------ */

struct kv {
    char sec[64], key[64], val[600];
    const char *why; /* the comment the run's copy gets */
    bool done;
    bool append;     /* one more entry of the key (another HALFILE), not its value */
};

#define MAX_KV (SCEN_LCNC_MAX_SETS + 16)

static void put(struct kv *kv, int *n, const char *sec, const char *key, const char *why,
                const char *fmt, ...) __attribute__((format(printf, 6, 7)));
static void put(struct kv *kv, int *n, const char *sec, const char *key, const char *why,
                const char *fmt, ...)
{
    if (*n == MAX_KV)
        return;
    struct kv *k = &kv[(*n)++];
    snprintf(k->sec, sizeof k->sec, "%s", sec);
    snprintf(k->key, sizeof k->key, "%s", key);
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(k->val, sizeof k->val, fmt, ap);
    va_end(ap);
    k->why = why;
    k->done = false;
    k->append = false;
}

static char *trim(char *s)
{
    while (isspace((unsigned char)*s))
        s++;
    size_t n = strlen(s);
    while (n && isspace((unsigned char)s[n - 1]))
        s[--n] = 0;
    return s;
}

/* The value of [sec] key in an INI text (the first one), or "" . */
static void ini_get(const char *text, const char *sec, const char *key, char *out, size_t len)
{
    out[0] = 0;
    char cur[64] = "";
    const char *p = text;
    while (*p) {
        const char *nl = strchr(p, '\n');
        size_t n = nl ? (size_t)(nl - p) : strlen(p);
        char line[1024];
        snprintf(line, sizeof line, "%.*s", (int)(n < sizeof line ? n : sizeof line - 1), p);
        char *t = trim(line);
        if (t[0] == '[') {
            char *e = strchr(t, ']');
            if (e) {
                *e = 0;
                snprintf(cur, sizeof cur, "%s", t + 1);
            }
        } else if (t[0] != '#' && t[0] != ';' && !strcmp(cur, sec)) {
            char *eq = strchr(t, '=');
            if (eq) {
                *eq = 0;
                if (!strcmp(trim(t), key)) {
                    snprintf(out, len, "%s", trim(eq + 1));
                    return;
                }
            }
        }
        p += n + (nl ? 1 : 0);
    }
}

static int write_text(const char *path, const char *text, size_t len)
{
    int fd = open(path, O_WRONLY | O_CREAT | O_TRUNC | O_NOFOLLOW | O_CLOEXEC, 0644);
    if (fd < 0)
        return -errno;
    size_t off = 0;
    while (off < len) {
        ssize_t w = write(fd, text + off, len - off);
        if (w < 0 && errno == EINTR)
            continue;
        if (w <= 0) {
            int err = errno ? errno : EIO;
            close(fd);
            return -err;
        }
        off += (size_t)w;
    }
    return close(fd) < 0 ? -errno : 0;
}

static int copy_file(const char *from, const char *to)
{
    uint8_t *b;
    size_t n;
    struct hil_err e;
    int rc = infile_read(from, INFILE_MAX_DATA, &b, &n, &e);
    if (rc < 0)
        return rc;
    rc = write_text(to, (const char *)b, n);
    free(b);
    return rc;
}

/* The old copy goes: its files (never through a link), then the directory. */
static void clear_confdir(const char *dir)
{
    DIR *d = opendir(dir);
    if (!d)
        return;
    struct dirent *de;
    while ((de = readdir(d)))
        if (strcmp(de->d_name, ".") && strcmp(de->d_name, ".."))
            unlinkat(dirfd(d), de->d_name, 0);
    closedir(d);
    rmdir(dir);
}

/* The configuration's text with the entries of kv set: a line of an entry gets the
 * new value, entries the file lacks go at the end of their section (or into a new
 * one), and the [HILBENCH] section is hil run's. */
static char *rewrite(const char *text, struct kv *kv, int n)
{
    size_t cap = strlen(text) + 8192 + (size_t)n * 800, len = 0;
    char *out = malloc(cap);
    if (!out)
        return NULL;
#define EMIT(...) (len += (size_t)snprintf(out + len, cap - len, __VA_ARGS__))
    char cur[64] = "";
    const char *p = text;
    bool skip = false;
    for (;;) {
        const char *nl = strchr(p, '\n');
        size_t ln = nl ? (size_t)(nl - p) : strlen(p);
        if (!nl && !ln)
            break;
        char line[1024];
        snprintf(line, sizeof line, "%.*s", (int)(ln < sizeof line ? ln : sizeof line - 1), p);
        char work[1024];
        snprintf(work, sizeof work, "%s", line);
        char *t = trim(work);
        if (t[0] == '[' && strchr(t, ']')) {
            /* Entries of the section we leave that it did not have. */
            for (int i = 0; i < n; i++)
                if (!kv[i].done && !strcmp(kv[i].sec, cur)) {
                    EMIT("%s = %s\n# (%s)\n", kv[i].key, kv[i].val, kv[i].why);
                    kv[i].done = true;
                }
            *strchr(t, ']') = 0;
            snprintf(cur, sizeof cur, "%s", t + 1);
            skip = !strcmp(cur, "HILBENCH");
            if (!skip)
                EMIT("%s\n", line);
        } else if (!skip) {
            bool replaced = false;
            char *eq = t[0] != '#' && t[0] != ';' ? strchr(t, '=') : NULL;
            if (eq) {
                *eq = 0;
                const char *key = trim(t);
                for (int i = 0; i < n && !replaced; i++)
                    if (!kv[i].append && !strcmp(kv[i].sec, cur) && !strcmp(kv[i].key, key)) {
                        if (!kv[i].done)
                            EMIT("%s = %s\n# (%s)\n", kv[i].key, kv[i].val, kv[i].why);
                        kv[i].done = true;
                        replaced = true;
                    }
            }
            if (!replaced)
                EMIT("%s\n", line);
        }
        if (!nl)
            break;
        p = nl + 1;
    }
    for (int i = 0; i < n; i++)
        if (!kv[i].done && strcmp(kv[i].sec, "HILBENCH") && !strcmp(kv[i].sec, cur)) {
            EMIT("%s = %s\n# (%s)\n", kv[i].key, kv[i].val, kv[i].why);
            kv[i].done = true;
        }
    /* Sections the configuration does not have, [HILBENCH] last. */
    for (int pass = 0; pass < 2; pass++)
        for (int i = 0; i < n; i++) {
            if (kv[i].done || (pass == 0) == !strcmp(kv[i].sec, "HILBENCH"))
                continue;
            EMIT("\n[%s]\n", kv[i].sec);
            for (int j = i; j < n; j++)
                if (!kv[j].done && !strcmp(kv[j].sec, kv[i].sec)) {
                    EMIT("%s = %s\n# (%s)\n", kv[j].key, kv[j].val, kv[j].why);
                    kv[j].done = true;
                }
        }
#undef EMIT
    return out;
}

/* Files the INI names that LinuxCNC reads from the configuration's directory. */
static int copy_named(const struct lcnc *l, const char *text, const char *srcdir)
{
    static const char *const named[][2] = {{"HAL", "HALFILE"}, {"EMCIO", "TOOL_TABLE"}};
    for (size_t i = 0; i < sizeof named / sizeof named[0]; i++) {
        /* Every HALFILE line, not only the first. */
        char cur[64] = "";
        const char *p = text;
        while (*p) {
            const char *nl = strchr(p, '\n');
            size_t n = nl ? (size_t)(nl - p) : strlen(p);
            char line[1024];
            snprintf(line, sizeof line, "%.*s", (int)(n < sizeof line ? n : sizeof line - 1), p);
            char *t = trim(line);
            if (t[0] == '[' && strchr(t, ']')) {
                *strchr(t, ']') = 0;
                snprintf(cur, sizeof cur, "%s", t + 1);
            } else if (!strcmp(cur, named[i][0])) {
                char *eq = strchr(t, '=');
                if (eq) {
                    *eq = 0;
                    const char *v = trim(eq + 1);
                    if (!strcmp(trim(t), named[i][1]) && v[0] && !strchr(v, '/')) {
                        char from[2400], to[2400];
                        snprintf(from, sizeof from, "%.1200s/%.1000s", srcdir, v);
                        snprintf(to, sizeof to, "%.1100s/%.1000s", l->confdir, v);
                        int rc = copy_file(from, to);
                        if (rc < 0)
                            return fail("[%s] %s = %s: cannot copy %s into the run: %s",
                                        named[i][0], named[i][1], v, from, strerror(-rc));
                    }
                }
            }
            p += n + (nl ? 1 : 0);
        }
    }
    return 0;
}

static int check_program(const struct lcnc *l, const char *prog)
{
    char check[1200], out[1200];
    snprintf(check, sizeof check, "%s/linuxcnc/hil-gcode-check", l->srcroot);
    snprintf(out, sizeof out, "%s/gcode-check.txt", l->confdir);
    fflush(stdout);
    fflush(stderr);
    pid_t pid = fork();
    if (pid < 0)
        return fail("fork: %s", strerror(errno));
    if (pid == 0) {
        int fd = open(out, O_WRONLY | O_CREAT | O_TRUNC | O_NOFOLLOW, 0644);
        if (fd >= 0) {
            dup2(fd, 1);
            dup2(fd, 2);
        }
        execl("/usr/bin/python3", "python3", check, l->ini, prog, l->s->motion.gcode,
              (char *)NULL);
        _exit(127);
    }
    int st;
    while (waitpid(pid, &st, 0) < 0 && errno == EINTR)
        ;
    if (WIFEXITED(st) && WEXITSTATUS(st) == 0)
        return 0;
    fprintf(stderr, "hil run: LinuxCNC's interpreter refuses [motion] gcode = %s; the bench "
                    "has not started:\n",
            l->s->motion.gcode);
    FILE *f = fopen(out, "r");
    char line[800];
    while (f && fgets(line, sizeof line, f))
        fprintf(stderr, "  %s", line);
    if (f)
        fclose(f);
    return -1;
}

int lcnc_prepare(struct lcnc *l, char *gcode_out, size_t glen, char *ini_out, size_t ilen)
{
    const struct scenario *s = l->s;
    char src[1200];
    if (s->lcnc.ini[0])
        snprintf(src, sizeof src, "%s", s->lcnc.ini);
    else
        snprintf(src, sizeof src, "%s/linuxcnc/configs/feed-axis/feed-axis.ini", l->srcroot);
    uint8_t *raw;
    size_t n;
    struct hil_err e = {0};
    if (infile_read(src, INFILE_MAX_DATA, &raw, &n, &e) < 0)
        return fail("[linuxcnc] ini: %s", e.msg);
    char *text = malloc(n + 1);
    if (!text) {
        free(raw);
        return fail("out of memory");
    }
    memcpy(text, raw, n);
    text[n] = 0;
    free(raw);
    char units[64];
    ini_get(text, "TRAJ", "LINEAR_UNITS", units, sizeof units);
    if (strcmp(units, "mm") && strcmp(units, "metric")) {
        free(text);
        return fail("%s: [TRAJ] LINEAR_UNITS = %s: the bench writes the limit, the home and the "
                    "encoder scales in mm, so the configuration must work in mm",
                    src, units[0] ? units : "(none)");
    }
    snprintf(l->confdir, sizeof l->confdir, "%s/linuxcnc", l->outdir);
    clear_confdir(l->confdir);
    if (mkdir(l->confdir, 0755) < 0) {
        free(text);
        return fail("cannot create %s: %s", l->confdir, strerror(errno));
    }
    char srcdir[1200];
    snprintf(srcdir, sizeof srcdir, "%s", src);
    char *slash = strrchr(srcdir, '/');
    if (slash)
        *slash = 0;
    else
        snprintf(srcdir, sizeof srcdir, ".");
    const char *base = slash ? slash + 1 : src;
    if (strlen(base) > 200) {
        free(text);
        return fail("%s: the file name is too long", src);
    }
    snprintf(l->ini, sizeof l->ini, "%.990s/%.200s", l->confdir, base);
    if (copy_named(l, text, srcdir) < 0) {
        free(text);
        return -1;
    }
    char prog[1200];
    snprintf(prog, sizeof prog, "%s/program.ngc", l->confdir);
    int rc = copy_file(s->motion.gcode, prog);
    if (rc < 0) {
        free(text);
        return fail("[motion] gcode = %s: %s", s->motion.gcode, strerror(-rc));
    }
    /* What the bench owns, then the scenario's overrides. */
    struct kv kv[MAX_KV];
    int nk = 0;
    int64_t period = (int64_t)llround(scenario_servo_s(s) * 1e9);
    const char *own = "set by hil run";
    put(kv, &nk, "EMCMOT", "SERVO_PERIOD", "the bench's servo cycle, set by hil run",
        "%lld", (long long)period);
    put(kv, &nk, "JOINT_0", "FERROR", "[controller] fe_limit_m, set by hil run", "%.9g",
        s->ctrl.fe_limit_m * 1e3);
    put(kv, &nk, "JOINT_0", "HOME", "where the plant starts, set by hil run", "%.9g",
        s->plant.x0_m * 1e3);
    put(kv, &nk, "JOINT_0", "HOME_OFFSET", "where the plant starts, set by hil run", "%.9g",
        s->plant.x0_m * 1e3);
    put(kv, &nk, "JOINT_0", "INPUT_SCALE", "the bench's motor encoder: counts per mm", "%.12g",
        s->plant.motor_counts_per_rev / (s->plant.lead_m * 1e3));
    put(kv, &nk, "JOINT_0", "SCALE_INPUT_SCALE",
        "the bench's linear scale at its interface: counts per mm", "%.12g",
        1e-3 / s->iod.enc_res_m);
    put(kv, &nk, "DISPLAY", "DISPLAY", "hil run's front end", "%s/linuxcnc/hil-display",
        l->srcroot);
    for (int i = 0; i < s->lcnc.nsets; i++)
        put(kv, &nk, s->lcnc.sets[i].section, s->lcnc.sets[i].key, s->lcnc.sets[i].origin, "%s",
            s->lcnc.sets[i].value);
    if (s->lcnc.hal[0]) {
        const char *hb = strrchr(s->lcnc.hal, '/');
        hb = hb ? hb + 1 : s->lcnc.hal;
        char to[2400];
        snprintf(to, sizeof to, "%.1100s/%.500s", l->confdir, hb);
        int hrc = copy_file(s->lcnc.hal, to);
        if (hrc < 0) {
            free(text);
            return fail("[linuxcnc] hal = %s: %s", s->lcnc.hal, strerror(-hrc));
        }
        put(kv, &nk, "HAL", "HALFILE", "[linuxcnc] hal: the scenario's, after the configuration's",
            "%s", hb);
        kv[nk - 1].append = true;
    }
    put(kv, &nk, "HILBENCH", "INSTANCE", own, "%s", l->instance);
    put(kv, &nk, "HILBENCH", "PROGRAM", own, "program.ngc");
    put(kv, &nk, "HILBENCH", "START_S", "[motion] start_s", "%.9g", s->motion.start_s);
    put(kv, &nk, "HILBENCH", "END_TAIL", "[linuxcnc] tail_s", "%.9g", s->lcnc.tail_s);
    put(kv, &nk, "HILBENCH", "STATUS", own, "display.json");
    /* A later entry of the same key wins: the scenario's over the bench's defaults. */
    for (int i = 0; i < nk; i++)
        for (int j = i + 1; j < nk; j++)
            if (!kv[i].append && !kv[j].append && !strcmp(kv[i].sec, kv[j].sec) &&
                !strcmp(kv[i].key, kv[j].key))
                kv[i].done = true;
    char *out = rewrite(text, kv, nk);
    char head[1600];
    snprintf(head, sizeof head,
             "# The run's copy of %s, written by hil run: the entries marked (...) are the "
             "bench's or the scenario's.\n",
             src);
    free(text);
    if (!out)
        return fail("out of memory");
    size_t hl = strlen(head), ol = strlen(out);
    char *all = malloc(hl + ol + 1);
    if (!all) {
        free(out);
        return fail("out of memory");
    }
    memcpy(all, head, hl);
    memcpy(all + hl, out, ol + 1);
    free(out);
    /* The lockstep period: LinuxCNC's servo thread is the bench's servo cycle. */
    char per[64];
    ini_get(all, "EMCMOT", "SERVO_PERIOD", per, sizeof per);
    if (s->bench.mode == SCEN_LOCKSTEP && atoll(per) != period) {
        free(all);
        return fail("[linuxcnc.EMCMOT] SERVO_PERIOD = %s: in lockstep LinuxCNC's servo period "
                    "is the bench's servo cycle (%lld ns)",
                    per, (long long)period);
    }
    rc = write_text(l->ini, all, strlen(all));
    free(all);
    if (rc < 0)
        return fail("cannot write %s: %s", l->ini, strerror(-rc));
    snprintf(gcode_out, glen, "linuxcnc/program.ngc");
    snprintf(ini_out, ilen, "linuxcnc/%.200s", base);
    return check_program(l, prog);
}

/* ---- one LinuxCNC per host --------------------------------------------------------- */

static bool read_stat(pid_t pid, char *comm, size_t clen, char *state, pid_t *ppid)
{
    char p[64], buf[512];
    snprintf(p, sizeof p, "/proc/%d/stat", (int)pid);
    FILE *f = fopen(p, "r");
    if (!f)
        return false;
    size_t n = fread(buf, 1, sizeof buf - 1, f);
    fclose(f);
    buf[n] = 0;
    char *o = strchr(buf, '('), *c = strrchr(buf, ')');
    if (!o || !c || c < o)
        return false;
    snprintf(comm, clen, "%.*s", (int)(c - o - 1), o + 1);
    int pp = 0;
    if (sscanf(c + 1, " %c %d", state, &pp) != 2)
        return false;
    *ppid = pp;
    return true;
}

/* A running process of LinuxCNC's on this host (whoever's): its pid, or 0. */
static pid_t running_linuxcnc(char *which, size_t len)
{
    static const char *const names[] = {"milltask", "linuxcncsvr", "rtapi_app", NULL};
    DIR *d = opendir("/proc");
    if (!d)
        return 0;
    struct dirent *de;
    pid_t found = 0;
    while (!found && (de = readdir(d))) {
        pid_t pid = (pid_t)atoi(de->d_name);
        char comm[64], st;
        pid_t pp;
        if (pid <= 0 || !read_stat(pid, comm, sizeof comm, &st, &pp) || st == 'Z')
            continue;
        for (int i = 0; names[i]; i++)
            if (!strcmp(comm, names[i])) {
                found = pid;
                snprintf(which, len, "%s", comm);
            }
    }
    closedir(d);
    return found;
}

int lcnc_lock(struct lcnc *l)
{
    /* Read-only is enough for flock, so the lock file of another user serves too. */
    int fd = open(LCNC_HOST_LOCK, O_RDONLY | O_CREAT | O_NOFOLLOW | O_CLOEXEC, 0644);
    if (fd < 0)
        return fail("cannot open %s: %s", LCNC_HOST_LOCK, strerror(errno));
    if (flock(fd, LOCK_EX | LOCK_NB) < 0) {
        struct stat st;
        fstat(fd, &st);
        int holder = lockinfo_holder(&st);
        close(fd);
        return fail("another bench drives LinuxCNC on this host (pid %d holds %s): LinuxCNC runs "
                    "one instance per host; wait for it to end",
                    holder, LCNC_HOST_LOCK);
    }
    char which[64];
    pid_t other = running_linuxcnc(which, sizeof which);
    if (other) {
        close(fd);
        return fail("LinuxCNC is already running on this host (%s, pid %d): it runs one "
                    "instance per host, and its script would stop the other one",
                    which, (int)other);
    }
    l->lock_fd = fd;
    return 0;
}

/* ---- running it --------------------------------------------------------------------- */

int lcnc_start(struct lcnc *l, struct inst *in)
{
    l->in = in;
    l->started_ns = hil_now_ns();
    /* LinuxCNC's daemons leave their parents (rtapi_app makes itself a session
     * leader): as a subreaper hil inherits them, sees them die, and can stop them. */
    if (prctl(PR_SET_CHILD_SUBREAPER, 1) < 0)
        return fail("prctl(PR_SET_CHILD_SUBREAPER): %s", strerror(errno));
    char log[1200];
    snprintf(log, sizeof log, "%s/linuxcnc.log", l->outdir);
    fflush(stdout);
    fflush(stderr);
    pid_t parent = getpid();
    pid_t pid = fork();
    if (pid < 0)
        return fail("fork: %s", strerror(errno));
    if (pid == 0) {
        if (prctl(PR_SET_PDEATHSIG, SIGTERM) < 0 || getppid() != parent)
            _exit(126);
        hil_child_detach(log, O_NOFOLLOW | O_CLOEXEC);
        int dn = open("/dev/null", O_RDONLY);
        if (dn >= 0)
            dup2(dn, 0);
        if (chdir(l->confdir) < 0)
            _exit(126);
        /* Headless: no X display, so no dialog; LinuxCNC's own error copies land here. */
        unsetenv("DISPLAY");
        setenv("HOME", l->confdir, 1);
        /* -r: its output to our log, not to temporary files. */
        execlp("linuxcnc", "linuxcnc", "-r", l->ini, (char *)NULL);
        fprintf(stderr, "cannot start linuxcnc: %s\n", strerror(errno));
        _exit(127);
    }
    l->script = pid;
    say(l, "LinuxCNC started (linuxcnc script, pid %d) on %s", (int)pid, l->ini);
    return 0;
}

static const char *const watched[] = {"milltask", "io", "linuxcncsvr", "hil-display", NULL};

static bool is_watched(const char *comm)
{
    for (int i = 0; watched[i]; i++)
        if (!strcmp(comm, watched[i]))
            return true;
    return false;
}

/* LinuxCNC's processes: descendants of its script, and the orphans it left to us. */
static bool ours(pid_t pid, pid_t script, pid_t self)
{
    for (int depth = 0; depth < 16 && pid > 1; depth++) {
        char comm[64], st;
        pid_t pp;
        if (!read_stat(pid, comm, sizeof comm, &st, &pp))
            return false;
        if (pp == script || (pp == self && depth == 0))
            return true;
        pid = pp;
    }
    return false;
}

/* Which of LinuxCNC's long-lived processes run now. A daemon may fork before it
 * settles (linuxcncsvr does), so a name counts as gone only when no process of ours
 * has it any more. */
static void scan(struct lcnc *l)
{
    if (!l->nwatch)
        for (int i = 0; watched[i] && i < LCNC_MAX_WATCH; i++) {
            snprintf(l->watch[i].comm, sizeof l->watch[0].comm, "%s", watched[i]);
            l->watch[i].pid = 0;
            l->watch[i].gone = false;
            l->nwatch++;
        }
    pid_t now[LCNC_MAX_WATCH] = {0};
    DIR *d = opendir("/proc");
    if (!d)
        return;
    pid_t self = getpid();
    struct dirent *de;
    while ((de = readdir(d))) {
        pid_t pid = (pid_t)atoi(de->d_name);
        char comm[64], st;
        pid_t pp;
        if (pid <= 0 || !read_stat(pid, comm, sizeof comm, &st, &pp) || st == 'Z' ||
            !is_watched(comm) || !ours(pid, l->script, self))
            continue;
        for (int i = 0; i < l->nwatch; i++)
            if (!strcmp(l->watch[i].comm, comm))
                now[i] = pid;
    }
    closedir(d);
    for (int i = 0; i < l->nwatch; i++) {
        if (now[i]) {
            l->watch[i].pid = now[i];
            l->watch[i].gone = false;
        } else if (l->watch[i].pid) {
            l->watch[i].gone = true; /* seen before, none now */
        }
    }
}

static bool alive(pid_t pid)
{
    char comm[64], st;
    pid_t pp;
    return read_stat(pid, comm, sizeof comm, &st, &pp) && st != 'Z';
}

/* The run is over, or ending on the controller's word: LinuxCNC may go now. */
static bool run_over(const struct lcnc *l)
{
    const struct shm_clock *c = &l->in->clock;
    int64_t end = shm_clock_end_tick(c);
    struct shm_clock_fixed fx;
    shm_clock_fixed_of(c, &fx);
    return shm_clock_stopped(c) || end < fx.end_tick || shm_clock_all_done(c, end - 1);
}

static void script_exit(struct lcnc *l, int status)
{
    l->script_done = true;
    l->script_status = status;
    if (run_over(l) || l->failed)
        return;
    char why[64];
    if (WIFSIGNALED(status))
        snprintf(why, sizeof why, "killed by signal %d", WTERMSIG(status));
    else
        snprintf(why, sizeof why, "exit %d", WEXITSTATUS(status));
    fprintf(stderr, "hil: LinuxCNC's linuxcnc script (pid %d) ended before the run (%s); "
                    "stopping the bench. The end of %s/linuxcnc.log:\n",
            (int)l->script, why, l->outdir);
    char path[1200], line[512], lines[8][512];
    snprintf(path, sizeof path, "%s/linuxcnc.log", l->outdir);
    FILE *f = fopen(path, "r");
    int n = 0;
    while (f && fgets(line, sizeof line, f))
        snprintf(lines[n++ % 8], sizeof lines[0], "%s", line);
    if (f)
        fclose(f);
    for (int i = n > 8 ? n - 8 : 0; i < n; i++)
        fprintf(stderr, "  linuxcnc: %s", lines[i % 8]);
    l->failed = true;
}

int lcnc_reaped(void *arg, pid_t pid, int status)
{
    struct lcnc *l = arg;
    if (pid == l->script) {
        script_exit(l, status);
        return l->failed ? -1 : 0;
    }
    /* An orphan of LinuxCNC's that we inherited: rtapi_app above all. */
    if (pid == l->rtapi && !run_over(l) && !l->failed) {
        char why[64];
        if (WIFSIGNALED(status))
            snprintf(why, sizeof why, "killed by signal %d", WTERMSIG(status));
        else
            snprintf(why, sizeof why, "exit %d", WEXITSTATUS(status));
        fprintf(stderr, "hil: LinuxCNC's rtapi_app (pid %d), which runs its servo thread and the "
                        "bench's HAL component, died (%s); stopping the bench\n",
                (int)pid, why);
        l->failed = true;
        return -1;
    }
    return 0;
}

int lcnc_poll(void *arg)
{
    struct lcnc *l = arg;
    if (l->failed)
        return -1;
    if (!l->script_done && l->script > 0) {
        int st;
        if (waitpid(l->script, &st, WNOHANG) == l->script) {
            script_exit(l, st);
            if (l->failed)
                return -1;
        }
    }
    int64_t now = hil_now_ns();
    if (now < l->next_scan_ns)
        return 0;
    l->next_scan_ns = now + 50000000;
    if (!l->rtapi) {
        int i = shm_clock_part_index(&l->in->clock, "linuxcnc");
        struct shm_clock_part_status st[SHM_CLOCK_MAX_PARTS];
        int np = shm_clock_status(&l->in->clock, st, SHM_CLOCK_MAX_PARTS, INT64_MAX);
        for (int j = 0; j < np && i >= 0; j++)
            if (!strcmp(st[j].name, "linuxcnc") && st[j].health != SHM_PART_NOT_JOINED)
                l->rtapi = st[j].pid;
    }
    scan(l);
    if (run_over(l))
        return 0;
    if (l->rtapi && !alive(l->rtapi)) {
        fprintf(stderr, "hil: LinuxCNC's rtapi_app (pid %d), which runs its servo thread and the "
                        "bench's HAL component, is gone; stopping the bench\n",
                (int)l->rtapi);
        l->failed = true;
        return -1;
    }
    for (int i = 0; i < l->nwatch; i++)
        if (l->watch[i].gone) {
            fprintf(stderr, "hil: LinuxCNC's %s (pid %d) died before the run ended; stopping the "
                            "bench\n",
                    l->watch[i].comm, (int)l->watch[i].pid);
            l->failed = true;
            return -1;
        }
    return 0;
}

/* The keys of LinuxCNC's SysV segments: its NML buffers, motion's, HAL's, RTAPI's. */
static int sysv_keys(key_t *keys, int max)
{
    int n = 0;
    keys[n++] = HAL_KEY;
    keys[n++] = (key_t)RTAPI_KEY;
    keys[n++] = UUID_KEY;
    keys[n++] = EMCMOT_KEY;
    for (int ch = 0; ch < 8; ch++) {
        keys[n++] = SAMPLER_KEY + ch;
        keys[n++] = STREAMER_KEY + ch;
    }
    FILE *f = fopen(LCNC_NML_FILE, "r");
    char line[512];
    while (f && fgets(line, sizeof line, f) && n < max) {
        /* B name SHMEM host size neut 0 buffer max_proc key ... (the script's own read) */
        char b[8], name[64], type[16], host[64];
        long x[5], key;
        if (sscanf(line, "%7s %63s %15s %63s %ld %ld %ld %ld %ld %ld", b, name, type, host, &x[0],
                   &x[1], &x[2], &x[3], &x[4], &key) == 10 &&
            !strcmp(b, "B") && !strcmp(type, "SHMEM"))
            keys[n++] = (key_t)key;
    }
    if (f)
        fclose(f);
    return n;
}

/* What LinuxCNC left in System V shared memory (after a kill its own clean-up did
 * not run): this user's segments under its keys that nobody has attached. */
static void remove_sysv(struct lcnc *l)
{
    key_t keys[64];
    int nk = sysv_keys(keys, 64);
    struct shm_info info;
    int max = shmctl(0, SHM_INFO, (struct shmid_ds *)&info);
    for (int i = 0; i <= max; i++) {
        struct shmid_ds ds;
        int id = shmctl(i, SHM_STAT, &ds);
        if (id < 0 || ds.shm_perm.uid != getuid() || ds.shm_nattch != 0)
            continue;
        for (int k = 0; k < nk; k++)
            if (ds.shm_perm.__key == keys[k] && shmctl(id, IPC_RMID, NULL) == 0) {
                l->sysv_removed++;
                break;
            }
    }
}

static void signal_leftovers(struct lcnc *l, int sig)
{
    for (int i = 0; i < l->nwatch; i++)
        if (!l->watch[i].gone && l->watch[i].pid && alive(l->watch[i].pid))
            kill(l->watch[i].pid, sig);
    if (l->rtapi && alive(l->rtapi))
        kill(l->rtapi, sig);
    if (l->script > 0 && !l->script_done)
        kill(-l->script, sig); /* its process group: halcmd and the like */
}

static bool any_left(struct lcnc *l)
{
    scan(l);
    for (int i = 0; i < l->nwatch; i++)
        if (!l->watch[i].gone && l->watch[i].pid && alive(l->watch[i].pid))
            return true;
    return (l->rtapi && alive(l->rtapi)) || (l->script > 0 && !l->script_done);
}

/* Reaps whatever of ours ended (the script, inherited orphans). */
static void reap_all(struct lcnc *l)
{
    int st;
    pid_t pid;
    while ((pid = waitpid(-1, &st, WNOHANG)) > 0)
        if (pid == l->script) {
            l->script_done = true;
            l->script_status = st;
        }
}

static void wait_gone(struct lcnc *l, double secs)
{
    int64_t until = hil_now_ns() + (int64_t)(secs * 1e9);
    while (hil_now_ns() < until) {
        reap_all(l);
        if (!any_left(l))
            return;
        hil_sleep_ns(20000000);
    }
}

void lcnc_finish(struct lcnc *l, bool abort)
{
    if (l->script > 0) {
        /* The normal end: the display saw the run end and exits, and LinuxCNC's script
         * stops its threads, unloads HAL and removes its shared memory. After a failure
         * the bench's clock is stopped already, the HAL component has told LinuxCNC
         * (amp fault), and the script is asked to clean up (SIGTERM: its trap). */
        if (abort && !l->script_done) {
            wait_gone(l, 3);
            if (!l->script_done)
                kill(l->script, SIGTERM);
        }
        wait_gone(l, abort ? 20 : 40);
        if (any_left(l)) {
            signal_leftovers(l, SIGTERM);
            wait_gone(l, 5);
        }
        if (any_left(l)) {
            l->killed_leftovers++;
            signal_leftovers(l, SIGKILL);
            wait_gone(l, 5);
        }
        reap_all(l);
        if (l->killed_leftovers)
            fprintf(stderr, "hil: LinuxCNC did not shut down by itself; its processes were "
                            "killed\n");
        remove_sysv(l);
        if (l->sysv_removed)
            say(l, "removed %llu System V segments LinuxCNC left", (unsigned long long)l->sysv_removed);
        /* The script's own lock, when it was killed before it removed it. */
        struct stat st;
        char which[64];
        if (lstat("/tmp/linuxcnc.lock", &st) == 0 && st.st_uid == getuid() &&
            !running_linuxcnc(which, sizeof which))
            unlink("/tmp/linuxcnc.lock");
    }
    if (l->lock_fd >= 0) {
        close(l->lock_fd);
        l->lock_fd = -1;
    }
}

void lcnc_collect(struct lcnc *l)
{
    struct hil_err e = {0};
    l->have_port = ctlport_peek(l->instance, "linuxcnc", &l->port, &e) == 1;
}

static json_t *read_status(const struct lcnc *l)
{
    char path[1200];
    snprintf(path, sizeof path, "%s/display.json", l->confdir);
    json_error_t je;
    return json_load_file(path, 0, &je);
}

static int set_num(json_t *o, const char *k, double v)
{
    return json_object_set_new(o, k, isfinite(v) ? json_real(v) : json_null());
}

int lcnc_report(struct lcnc *l, json_t *o, bool killed, const char *why)
{
    int bad = json_object_set_new(o, "controller", json_string("linuxcnc"));
    json_t *st = read_status(l);
    const char *result = st ? json_string_value(json_object_get(st, "result")) : NULL;
    const char *error = st ? json_string_value(json_object_get(st, "error")) : NULL;
    json_t *bs = st ? json_object_get(st, "bench_s") : NULL;
    bad |= json_object_set_new(o, "linuxcnc.result", result ? json_string(result) : json_null());
    bad |= json_object_set_new(o, "linuxcnc.error", error ? json_string(error) : json_null());
    static const char *const phases[] = {"homed", "running", "ended", NULL};
    for (int i = 0; phases[i]; i++) {
        char k[64];
        snprintf(k, sizeof k, "linuxcnc.%s_at_s", phases[i]);
        json_t *v = bs ? json_object_get(bs, phases[i]) : NULL;
        bad |= json_object_set_new(o, k, json_is_number(v) ? json_real(json_number_value(v))
                                                            : json_null());
    }
    json_t *msgs = st ? json_object_get(st, "messages") : NULL;
    bad |= json_object_set(o, "linuxcnc.messages", json_is_array(msgs) ? msgs : json_array());
    bad |= json_object_set_new(o, "linuxcnc.ended_by", json_string(why));
    if (l->have_port) {
        const struct ctlport_stats *ps = &l->port.st;
        bad |= json_object_set_new(o, "linuxcnc.servo_periods", json_integer((json_int_t)ps->periods));
        if (l->s->bench.mode == SCEN_REALTIME) {
            struct ctlport_figures f;
            ctlport_figures_of(ps, &f);
            bad |= set_num(o, "linuxcnc.rt.phase_mean_us", f.phase_mean_us);
            bad |= set_num(o, "linuxcnc.rt.phase_dev_p50_us", f.phase_dev_p50_us);
            bad |= set_num(o, "linuxcnc.rt.phase_dev_p99_us", f.phase_dev_p99_us);
            bad |= set_num(o, "linuxcnc.rt.drift_ppm", f.drift_ppm);
            bad |= set_num(o, "linuxcnc.rt.period_p99_us", f.period_p99_us);
            bad |= set_num(o, "linuxcnc.rt.period_max_us", f.period_max_us);
            bad |= set_num(o, "linuxcnc.rt.period_nominal_us", ps->nominal_ns / 1e3);
            bad |= set_num(o, "linuxcnc.rt.bench_cycle_us", ps->cycle_ns / 1e3);
            bad |= json_object_set_new(o, "linuxcnc.rt.exchanges", json_integer((json_int_t)ps->periods));
            bad |= json_object_set_new(o, "linuxcnc.rt.feedback_late",
                                       json_integer((json_int_t)ps->fb_late));
            bad |= json_object_set_new(o, "linuxcnc.rt.feedback_stale",
                                       json_integer((json_int_t)ps->fb_stale));
            bad |= json_object_set_new(o, "linuxcnc.rt.bench_cycles", json_integer((json_int_t)ps->cycles));
            bad |= json_object_set_new(o, "linuxcnc.rt.cycles_without_command",
                                       json_integer((json_int_t)ps->cycles_no_cmd));
            bad |= set_num(o, "linuxcnc.rt.cycles_without_command_share", f.cycles_no_cmd_share);
            bad |= json_object_set_new(o, "linuxcnc.rt.commands_doubled",
                                       json_integer((json_int_t)ps->cmd_doubled));
            printf("  LinuxCNC on its own timer: %llu exchanges at %.0f us against the bench's "
                   "%.0f us cycle; its period starts %.1f us into the cycle (within %.1f us "
                   "for 99 %%), drift %.2f ppm; its period p99 %.0f us, longest %.0f us; "
                   "%.2f %% of bench cycles without a command, %.2f %% of exchanges with "
                   "feedback over a cycle old\n",
                   (unsigned long long)ps->periods, ps->nominal_ns / 1e3, ps->cycle_ns / 1e3,
                   f.phase_mean_us, f.phase_dev_p99_us, f.drift_ppm, f.period_p99_us,
                   f.period_max_us, 100 * f.cycles_no_cmd_share, 100 * f.fb_late_share);
        }
    }
    bad |= json_object_set_new(o, "linuxcnc.sysv_segments_left", json_integer((json_int_t)l->sysv_removed));
    bad |= json_object_set_new(o, "linuxcnc.killed_at_shutdown", json_boolean(l->killed_leftovers));
    if (bad)
        fprintf(stderr, "hil: summary.json: out of memory for LinuxCNC's keys\n");
    /* What LinuxCNC said, in its own words. */
    for (size_t i = 0; json_is_array(msgs) && i < json_array_size(msgs); i++) {
        json_t *m = json_array_get(msgs, i);
        const char *kind = json_string_value(json_object_get(m, "kind"));
        const char *text = json_string_value(json_object_get(m, "text"));
        json_t *t = json_object_get(m, "bench_s");
        if (text && json_is_number(t))
            printf("  LinuxCNC %s at %.4f s: %s\n", kind ? kind : "message", json_number_value(t),
                   text);
        else if (text)
            printf("  LinuxCNC %s: %s\n", kind ? kind : "message", text);
    }
    int rc = 0;
    if (!st) {
        printf("  LinuxCNC's front end left no status (%s/display.json)\n", l->confdir);
        rc = -1;
    } else if (result && !strcmp(result, "done")) {
        printf("  LinuxCNC ran %s to its end; the run ended on its word\n", l->s->motion.gcode);
    } else if (killed) {
        printf("  LinuxCNC's following-error limit tripped: it took the machine off (%s)\n",
               error ? error : "no message");
    } else {
        if (!strcmp(why, "duration"))
            printf("  the program had not ended when the bench reached [bench] duration_s = %g s\n",
                   l->s->bench.duration_s);
        printf("  LinuxCNC did not finish the program: %s%s%s\n", result ? result : "no result",
               error ? ": " : "", error ? error : "");
        rc = -1;
    }
    if (l->failed)
        rc = -1;
    json_decref(st);
    return rc;
}
