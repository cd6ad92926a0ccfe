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
#include <stddef.h>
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
#include "hil/commands.h"
#include "hil/lcncconf.h"
#include "motion/traj.h"
#include "motion/gcode.h"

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
    struct hb_err e;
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

/* Root: this build's HAL component into LinuxCNC's module directory, the only place
 * rtapi_app loads one from, as make install-linuxcnc puts it there. Written beside it
 * and renamed over it, so a LinuxCNC that has the old one loaded keeps its copy and
 * one that loads it now never reads half a file. Returns 0 or -1 (said). */
static int install_module(const char *from, const char *dir)
{
    uint8_t *buf = NULL;
    size_t n = 0;
    struct hb_err e;
    if (infile_read(from, INFILE_MAX_DATA, &buf, &n, &e) < 0)
        return fail("%s", e.msg);
    char tmp[1200], to[1200];
    snprintf(tmp, sizeof tmp, "%s/.hilbench.so.XXXXXX", dir);
    snprintf(to, sizeof to, "%s/hilbench.so", dir);
    int fd = mkstemp(tmp);
    if (fd < 0) {
        free(buf);
        return fail("cannot write in %s: %s", dir, strerror(errno));
    }
    size_t off = 0;
    errno = 0;
    while (off < n) {
        ssize_t w = write(fd, buf + off, n - off);
        if (w < 0 && errno == EINTR)
            continue;
        if (w <= 0)
            break;
        off += (size_t)w;
    }
    free(buf);
    int err = off < n ? (errno ? errno : EIO) : 0;
    if (!err && (fchmod(fd, 0644) < 0 || fsync(fd) < 0))
        err = errno;
    if (close(fd) < 0 && !err)
        err = errno;
    if (!err && rename(tmp, to) < 0)
        err = errno;
    if (err) {
        unlink(tmp);
        return fail("cannot install %s as %s: %s", from, to, strerror(err));
    }
    fprintf(stderr, "hil: installed this checkout's HAL component as %s (LinuxCNC loads "
                    "components only from there)\n",
            to);
    return 0;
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
    if (same != 1 && same != -1 && geteuid() == 0) {
        if (install_module(l->module, HIL_LINUXCNC_RTLIB) < 0)
            return -1;
        same = same_file_bytes(l->module, inst);
    }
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
 * through the switch to the bench's user, and nothing else of root's: an ordinary
 * user's RLIMIT_RTPRIO is 0, and raising it may be refused (a container without
 * CAP_SYS_RESOURCE). hil's clock thread uses them; the daemons get them as ambient
 * capabilities when hil starts them (sup_child_caps), LinuxCNC's processes do not.
 * Returns 0, 1 when the kernel refused them (then no capability is left at all), or
 * -1 when not even the empty set could be set. */
static int keep_rt_caps(void)
{
    struct __user_cap_header_struct h = {_LINUX_CAPABILITY_VERSION_3, 0};
    struct __user_cap_data_struct d[2] = {{0}};
    uint32_t want = (1u << CAP_SYS_NICE) | (1u << CAP_IPC_LOCK);
    d[0].effective = d[0].permitted = d[0].inheritable = want;
    if (syscall(SYS_capset, &h, d) == 0)
        return 0;
    memset(d, 0, sizeof d);
    if (syscall(SYS_capset, &h, d) < 0)
        return -1;
    return 1;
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
    int caps = keep_rt_caps();
    prctl(PR_SET_KEEPCAPS, 0, 0, 0, 0);
    if (caps < 0)
        return fail("cannot drop root's capabilities after becoming %s: %s", l->user,
                    strerror(errno));
    bool rt = caps == 0;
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

/* A file read whole, kept until the run's copy is written. */
struct blob {
    char name[256]; /* in the run's copy */
    uint8_t *data;
    size_t len;
};

#define MAX_BLOBS 16

struct prep {
    const struct lcnc *l;
    char srcdir[1100];
    struct blob b[MAX_BLOBS];
    int nb;
};

static int keep(struct prep *p, const char *name, const char *from, const char *what)
{
    for (int i = 0; i < p->nb; i++)
        if (!strcmp(p->b[i].name, name))
            return 0; /* named twice */
    if (p->nb == MAX_BLOBS || strlen(name) >= sizeof p->b[0].name)
        return fail("%s: too many files, or a name too long", what);
    struct hb_err e = {0};
    struct blob *b = &p->b[p->nb];
    if (infile_read(from, INFILE_MAX_DATA, &b->data, &b->len, &e) < 0)
        return fail("%s: %s", what, e.msg);
    snprintf(b->name, sizeof b->name, "%s", name);
    p->nb++;
    return 0;
}

static int keep_named(void *arg, const char *section, const char *key, const char *name)
{
    struct prep *p = arg;
    if (!strcmp(name, "program.ngc") || !strcmp(name, "display.json"))
        return fail("[%s] %s = %s: a name the run's copy keeps for its own", section, key, name);
    char from[1400], what[300];
    snprintf(from, sizeof from, "%.1100s/%.250s", p->srcdir, name);
    snprintf(what, sizeof what, "[%s] %s = %.200s", section, key, name);
    return keep(p, name, from, what);
}

static int write_text(int dirfd, const char *name, const void *data, size_t len)
{
    int fd = openat(dirfd, name, O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
    if (fd < 0)
        return -errno;
    size_t off = 0;
    while (off < len) {
        ssize_t w = write(fd, (const char *)data + off, len - off);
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

/* <run>/linuxcnc afresh: the old copy's files go (never through a link: the
 * directory is opened with O_NOFOLLOW and its entries unlinked relative to it). The
 * inputs were read before, so a scenario of the run itself may be run again. Returns
 * the directory's descriptor or -1. */
static int fresh_confdir(const struct lcnc *l)
{
    int dfd = open(l->confdir, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
    if (dfd >= 0) {
        int d2 = dup(dfd);
        DIR *d = d2 >= 0 ? fdopendir(d2) : NULL;
        struct dirent *de;
        while (d && (de = readdir(d)))
            if (strcmp(de->d_name, ".") && strcmp(de->d_name, "..") &&
                unlinkat(dfd, de->d_name, 0) < 0) {
                int err = errno;
                closedir(d);
                close(dfd);
                return fail("cannot remove %s/%s of the last run: %s", l->confdir, de->d_name,
                            strerror(err));
            }
        if (d)
            closedir(d);
        return dfd;
    }
    if (errno != ENOENT)
        return fail("%s: %s (a link, or not a directory: not ours to empty)", l->confdir,
                    strerror(errno));
    if (mkdir(l->confdir, 0755) < 0)
        return fail("cannot create %s: %s", l->confdir, strerror(errno));
    dfd = open(l->confdir, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
    return dfd >= 0 ? dfd : fail("%s: %s", l->confdir, strerror(errno));
}

/* The value the bench gives an entry it owns (scenario.h, scen_lcnc_owned); a
 * JOINT_N entry is joint j's, from the scenario's axis j. */
static int bench_value(const struct lcnc *l, const struct scen_lcnc_owned *o, int j,
                       struct lcncconf *c)
{
    const struct scenario *s = l->s;
    const struct scen_axis *a = &s->axes[j];
    char why[300], sec[48];
    snprintf(why, sizeof why, "the bench's: %s%s%s", o->from, s->axis_sections ? " of axis " : "",
             s->axis_sections ? a->name : "");
    snprintf(sec, sizeof sec, "%s", o->section);
    if (!strcmp(o->section, "JOINT_N"))
        snprintf(sec, sizeof sec, "JOINT_%d", j);
    if (!strcmp(o->key, "SERVO_PERIOD"))
        return lcncconf_set(c, sec, o->key, why, "%lld",
                            (long long)llround(scenario_servo_s(s) * 1e9));
    if (!strcmp(o->key, "FERROR"))
        return lcncconf_set(c, sec, o->key, why, "%.9g", a->ctrl.fe_limit_m * 1e3);
    if (!strcmp(o->key, "HOME") || !strcmp(o->key, "HOME_OFFSET"))
        return lcncconf_set(c, sec, o->key, why, "%.9g", a->plant.x0_m * 1e3);
    if (!strcmp(o->key, "INPUT_SCALE"))
        return lcncconf_set(c, sec, o->key, why, "%.12g",
                            a->plant.motor_counts_per_rev / (a->plant.lead_m * 1e3));
    if (!strcmp(o->key, "SCALE_INPUT_SCALE"))
        return lcncconf_set(c, sec, o->key, why, "%.12g", 1e-3 / a->enc_res_m);
    if (!strcmp(o->key, "DISPLAY"))
        return lcncconf_set(c, o->section, o->key, why, "%.900s/linuxcnc/hil-display",
                            l->srcroot);
    return -EINVAL; /* an entry of the table this does not know: a bug */
}

/* The entries of the run's copy: the bench's, the scenario's overrides (which
 * scenario.c refuses for the bench's own), the scenario's HAL file, [HILBENCH]. */
static int entries(const struct lcnc *l, struct lcncconf *c, const char *hal_base)
{
    const struct scenario *s = l->s;
    int rc = 0;
    for (int i = 0; i < scen_nlcnc_owned && rc == 0; i++)
        for (int j = 0; j < (strcmp(scen_lcnc_owned[i].section, "JOINT_N") ? 1 : s->naxes) &&
                        rc == 0;
             j++)
            rc = bench_value(l, &scen_lcnc_owned[i], j, c);
    for (int i = 0; i < s->lcnc.nsets && rc == 0; i++)
        rc = lcncconf_set(c, s->lcnc.sets[i].section, s->lcnc.sets[i].key, s->lcnc.sets[i].origin,
                          "%s", s->lcnc.sets[i].value);
    if (rc == 0 && hal_base)
        rc = lcncconf_add(c, "HAL", "HALFILE", "[linuxcnc] hal: the scenario's, after the "
                                               "configuration's",
                          hal_base);
    const char *own = "written by hil run";
    if (rc == 0)
        rc = lcncconf_set(c, "HILBENCH", "INSTANCE", own, "%s", l->instance);
    char axes[TOPO_MAX_AXES + 1] = "";
    for (int j = 0; j < s->naxes; j++)
        axes[j] = s->axes[j].name[0];
    if (rc == 0)
        rc = lcncconf_set(c, "HILBENCH", "AXES", "the scenario's axes: joint j is axis j",
                          "%s", axes);
    if (rc == 0)
        rc = lcncconf_set(c, "HILBENCH", "PROGRAM", own, "program.ngc");
    if (rc == 0)
        rc = lcncconf_set(c, "HILBENCH", "START_S", "[motion] start_s", "%.9g", s->motion.start_s);
    if (rc == 0)
        rc = lcncconf_set(c, "HILBENCH", "END_TAIL", "[linuxcnc] tail_s", "%.9g", s->lcnc.tail_s);
    if (rc == 0)
        rc = lcncconf_set(c, "HILBENCH", "STATUS", own, "display.json");
    return rc < 0 ? fail("the run's copy of the configuration: %s", strerror(-rc)) : 0;
}

/* What the run's copy must say for the bench to mean what it writes. */
static int check_copy(const struct lcnc *l, const char *text, const char *src)
{
    char units[64], per[64];
    lcncconf_get(text, "TRAJ", "LINEAR_UNITS", units, sizeof units);
    if (strcmp(units, "mm") && strcmp(units, "metric"))
        return fail("%s: [TRAJ] LINEAR_UNITS = %s: the bench writes the limit, the home and the "
                    "encoder scales in mm, so the configuration must work in mm",
                    src, units[0] ? units : "(none)");
    int64_t period = (int64_t)llround(scenario_servo_s(l->s) * 1e9);
    lcncconf_get(text, "EMCMOT", "SERVO_PERIOD", per, sizeof per);
    if (l->s->bench.mode == SCEN_LOCKSTEP && atoll(per) != period)
        return fail("[linuxcnc.EMCMOT] SERVO_PERIOD = %s: in lockstep LinuxCNC's servo period "
                    "is the bench's servo cycle (%lld ns)",
                    per, (long long)period);
    /* hilbench serves joint j as the scenario's axis j: one joint an axis. */
    char joints[64];
    lcncconf_get(text, "KINS", "JOINTS", joints, sizeof joints);
    if (atoi(joints) != l->s->naxes)
        return fail("%s: [KINS] JOINTS = %s, and the scenario has %d ax%s: LinuxCNC's joint j is "
                    "the bench's axis j (hilbench axes=[HILBENCH]AXES)",
                    src, joints[0] ? joints : "(none)", l->s->naxes,
                    l->s->naxes == 1 ? "is" : "es");
    return 0;
}

/* A path profile as the program LinuxCNC runs (motion/gcode.h), into a blob. */
static int path_program(struct prep *p)
{
    const struct scenario *s = p->l->s;
    struct path path;
    struct hb_err e = {0};
    if (traj_path_init(&path, s, &e) < 0)
        return fail("[motion]: %s", e.msg);
    double org[MOTION_MAX_AXES];
    char letters[MOTION_MAX_AXES + 1] = "";
    for (int k = 0; k < path.spec.n_axes; k++) {
        org[k] = s->axes[k].plant.x0_m;
        letters[k] = (char)toupper((unsigned char)s->axes[k].name[0]);
    }
    char title[700];
    snprintf(title, sizeof title, "hil run: [motion] profile = %s of %.600s",
             path_kind_name(path.spec.kind), s->path);
    for (char *c = title; *c; c++)
        if (*c == '(' || *c == ')')
            *c = ' ';
    if (p->nb == MAX_BLOBS)
        return fail("[motion]: too many files");
    struct blob *b = &p->b[p->nb];
    size_t cap = 16384;
    if (!(b->data = malloc(cap)))
        return fail("out of memory");
    int n = path_gcode(&path, org, letters, title, (char *)b->data, cap, &e);
    if (n < 0) {
        free(b->data);
        return fail("[motion]: %s", e.msg);
    }
    b->len = (size_t)n;
    snprintf(b->name, sizeof b->name, "program.ngc");
    p->nb++;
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
        if (fd < 0)
            _exit(125);
        dup2(fd, 1);
        dup2(fd, 2);
        execl("/usr/bin/python3", "python3", check, l->ini, prog,
              l->s->motion.profile == SCEN_PROFILE_GCODE ? l->s->motion.gcode : prog,
              (char *)NULL);
        _exit(127);
    }
    int st = 0;
    while (waitpid(pid, &st, 0) < 0)
        if (errno != EINTR)
            return fail("waitpid: %s", strerror(errno));
    int code = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
    if (code == 0)
        return 0;
    /* 1: the program is bad; anything else: the check could not run. */
    fprintf(stderr, code == 1 ? "hil run: LinuxCNC's interpreter refuses %s; "
                                "the bench has not started:\n"
                              : "hil run: cannot check %s with LinuxCNC's "
                                "interpreter (hil-gcode-check exit %d):\n",
            l->program, code);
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
    else if (s->naxes == 1)
        snprintf(src, sizeof src, "%.1000s/linuxcnc/configs/feed-axis/feed-axis.ini", l->srcroot);
    else if (s->naxes == 2)
        snprintf(src, sizeof src, "%.1000s/linuxcnc/configs/xy-table/xy-table.ini", l->srcroot);
    else
        return fail("%s: %d axes: the checkout has LinuxCNC configurations of one axis "
                    "(feed-axis) and two (xy-table); name yours of %d joints in [linuxcnc] ini",
                    s->path, s->naxes, s->naxes);
    static struct prep p;
    memset(&p, 0, sizeof p);
    p.l = l;
    char *real = realpath(src, NULL);
    if (!real)
        return fail("[linuxcnc] ini = %s: %s", src, strerror(errno));
    snprintf(p.srcdir, sizeof p.srcdir, "%s", real);
    char *slash = strrchr(p.srcdir, '/');
    *slash = 0;
    char base[256];
    snprintf(base, sizeof base, "%s", strrchr(real, '/') + 1);
    free(real);
    snprintf(l->confdir, sizeof l->confdir, "%.1000s/linuxcnc", l->outdir);
    snprintf(l->ini, sizeof l->ini, "%.1000s/%.190s", l->confdir, base);
    /* Everything is read before anything is written. */
    uint8_t *raw;
    size_t n;
    struct hb_err e = {0};
    if (infile_read(src, INFILE_MAX_INI, &raw, &n, &e) < 0)
        return fail("[linuxcnc] ini: %s", e.msg);
    const char *hb = NULL;
    if (s->lcnc.hal[0]) {
        hb = strrchr(s->lcnc.hal, '/') ? strrchr(s->lcnc.hal, '/') + 1 : s->lcnc.hal;
        if (keep(&p, hb, s->lcnc.hal, "[linuxcnc] hal") < 0)
            goto fail;
    }
    struct lcncconf c;
    memset(&c, 0, sizeof c);
    char *copy = NULL;
    if (entries(l, &c, hb) < 0 || !(copy = lcncconf_rewrite((char *)raw, &c, p.srcdir, &e))) {
        if (e.msg[0])
            fail("%s", e.msg);
        goto fail;
    }
    if (check_copy(l, copy, src) < 0 || lcncconf_files(copy, keep_named, &p) < 0 ||
        (s->motion.profile == SCEN_PROFILE_GCODE
             ? keep(&p, "program.ngc", s->motion.gcode, "[motion] gcode")
             : path_program(&p)) < 0)
        goto fail_copy;
    int dfd = fresh_confdir(l);
    if (dfd < 0)
        goto fail_copy;
    char head[1400];
    int hl = snprintf(head, sizeof head,
                      "# The run's copy of %s, written by hil run: the entries followed by a "
                      "comment in ( ) are the bench's or the scenario's.\n",
                      src);
    int rc = 0;
    for (int i = 0; i < p.nb && rc == 0; i++)
        rc = write_text(dfd, p.b[i].name, p.b[i].data, p.b[i].len);
    char *all = rc == 0 ? malloc((size_t)hl + strlen(copy) + 1) : NULL;
    if (rc == 0 && !all)
        rc = -ENOMEM;
    if (rc == 0) {
        memcpy(all, head, (size_t)hl);
        memcpy(all + hl, copy, strlen(copy) + 1);
        rc = write_text(dfd, base, all, strlen(all));
        free(all);
    }
    close(dfd);
    if (rc < 0) {
        fail("cannot write the run's copy in %s: %s", l->confdir, strerror(-rc));
        goto fail_copy;
    }
    free(copy);
    free(raw);
    for (int i = 0; i < p.nb; i++)
        free(p.b[i].data);
    if (s->motion.profile == SCEN_PROFILE_GCODE)
        snprintf(l->program, sizeof l->program, "%s", s->motion.gcode);
    else
        snprintf(l->program, sizeof l->program, "the G-code hil run wrote from [motion] "
                 "profile = %s (linuxcnc/program.ngc)",
                 s->motion.profile == SCEN_PROFILE_CIRCLE ? "circle"
                 : s->motion.profile == SCEN_PROFILE_LINE ? "line"
                                                          : "square");
    snprintf(gcode_out, glen, "linuxcnc/program.ngc");
    snprintf(ini_out, ilen, "linuxcnc/%.200s", base);
    char prog[1300];
    snprintf(prog, sizeof prog, "%.1100s/program.ngc", l->confdir);
    return check_program(l, prog);
fail_copy:
    free(copy);
fail:
    free(raw);
    for (int i = 0; i < p.nb; i++)
        free(p.b[i].data);
    return -1;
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
    /* Read-only is enough for flock, so the lock file of another user serves too. It
     * is opened without O_CREAT first: with fs.protected_regular an O_CREAT open of
     * another user's file in the sticky /tmp is refused even when the file exists. */
    int fd = open(LCNC_HOST_LOCK, O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
    if (fd < 0 && errno == ENOENT) {
        fd = open(LCNC_HOST_LOCK, O_RDONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
        if (fd < 0 && errno == EEXIST) /* another bench made it meanwhile */
            fd = open(LCNC_HOST_LOCK, O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
        if (fd >= 0)
            fchmod(fd, 0644); /* whatever the umask: readable, so others can lock it */
    }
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
    l->started_ns = hb_now_ns();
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

/* LinuxCNC's processes: descendants of its script, and the orphans it left to us.
 * linuxcncsvr daemonizes with two forks: between reading a process's parent and
 * reading that parent, the parent can exit and be reaped, its child already ours
 * (hil is the subreaper). A parent that vanished mid-walk means the walk starts again
 * from the process, which then names its new parent. */
static bool ours(pid_t pid, pid_t script, pid_t self)
{
    for (int tries = 0; tries < 4; tries++) {
        pid_t p = pid;
        bool vanished = false;
        for (int depth = 0; depth < 16 && p > 1; depth++) {
            char comm[64], st;
            pid_t pp;
            if (!read_stat(p, comm, sizeof comm, &st, &pp)) {
                vanished = depth > 0;
                break;
            }
            if (pp == script || (pp == self && depth == 0))
                return true;
            p = pp;
        }
        if (!vanished)
            return false;
    }
    return false;
}

/* Which of LinuxCNC's long-lived processes run now. A daemon may fork before it
 * settles (linuxcncsvr does), so a name counts as gone only when no process of ours
 * has it any more, in two scans in a row: /proc read while a process forks and its
 * parent exits need not show either of them. */
static void scan(struct lcnc *l)
{
    if (!l->nwatch)
        for (int i = 0; watched[i] && i < LCNC_MAX_WATCH; i++) {
            snprintf(l->watch[i].comm, sizeof l->watch[0].comm, "%s", watched[i]);
            l->watch[i].pid = 0;
            l->watch[i].missed = 0;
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
            l->watch[i].missed = 0;
            l->watch[i].gone = false;
        } else if (l->watch[i].pid && ++l->watch[i].missed >= 2) {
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
    int64_t now = hb_now_ns();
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
    /* Its process group, also once the script is gone (a group id is not reused while
     * a member lives): halcmd, and what loadusr started (halsampler, halui). */
    if (l->script > 0)
        kill(-l->script, sig);
}

static bool any_left(struct lcnc *l)
{
    scan(l);
    for (int i = 0; i < l->nwatch; i++)
        if (!l->watch[i].gone && l->watch[i].pid && alive(l->watch[i].pid))
            return true;
    return (l->rtapi && alive(l->rtapi)) ||
           (l->script > 0 && (!l->script_done || kill(-l->script, 0) == 0));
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
    int64_t until = hb_now_ns() + (int64_t)(secs * 1e9);
    while (hb_now_ns() < until) {
        reap_all(l);
        if (!any_left(l))
            return;
        hb_sleep_ns(20000000);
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
    struct hb_err e = {0};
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

/* The exchange of realtime mode: its keys, and a line of them. */
static int report_rt(const struct lcnc *l, json_t *o)
{
    const struct ctlport_stats *ps = &l->port.st;
    struct ctlport_figures f;
    ctlport_figures_of(ps, &f);
    static const struct {
        const char *key;
        size_t off;
    } figs[] = {
        {"linuxcnc.rt.phase_mean_us", offsetof(struct ctlport_figures, phase_mean_us)},
        {"linuxcnc.rt.phase_dev_p50_us", offsetof(struct ctlport_figures, phase_dev_p50_us)},
        {"linuxcnc.rt.phase_dev_p99_us", offsetof(struct ctlport_figures, phase_dev_p99_us)},
        {"linuxcnc.rt.drift_ppm", offsetof(struct ctlport_figures, drift_ppm)},
        {"linuxcnc.rt.period_p99_us", offsetof(struct ctlport_figures, period_p99_us)},
        {"linuxcnc.rt.period_max_us", offsetof(struct ctlport_figures, period_max_us)},
        {"linuxcnc.rt.cycles_without_command_share",
         offsetof(struct ctlport_figures, cycles_no_cmd_share)},
        {"linuxcnc.rt.feedback_late_share", offsetof(struct ctlport_figures, fb_late_share)},
    };
    int bad = 0;
    for (size_t i = 0; i < sizeof figs / sizeof figs[0]; i++)
        bad |= set_num(o, figs[i].key, *(const double *)((const char *)&f + figs[i].off));
    bad |= set_num(o, "linuxcnc.rt.period_nominal_us", ps->nominal_ns / 1e3);
    bad |= set_num(o, "linuxcnc.rt.bench_cycle_us", ps->cycle_ns / 1e3);
    static const struct {
        const char *key;
        size_t off;
    } counts[] = {
        {"linuxcnc.rt.periods", offsetof(struct ctlport_stats, periods)},
        {"linuxcnc.rt.exchanges", offsetof(struct ctlport_stats, exchanges)},
        {"linuxcnc.rt.periods_skipped", offsetof(struct ctlport_stats, skipped)},
        {"linuxcnc.rt.feedback_late", offsetof(struct ctlport_stats, fb_late)},
        {"linuxcnc.rt.feedback_stale", offsetof(struct ctlport_stats, fb_stale)},
        {"linuxcnc.rt.bench_cycles", offsetof(struct ctlport_stats, cycles)},
        {"linuxcnc.rt.cycles_without_command", offsetof(struct ctlport_stats, cycles_no_cmd)},
        {"linuxcnc.rt.commands_doubled", offsetof(struct ctlport_stats, cmd_doubled)},
    };
    for (size_t i = 0; i < sizeof counts / sizeof counts[0]; i++)
        bad |= json_object_set_new(
            o, counts[i].key,
            json_integer((json_int_t) * (const uint64_t *)((const char *)ps + counts[i].off)));
    printf("  LinuxCNC on its own timer: %llu exchanges at %.0f us against the bench's %.0f us "
           "cycle; its period starts %.1f us into the cycle (within %.1f us for 99 %%), drift "
           "%.2f ppm; its period p99 %.0f us, longest %.0f us; %.2f %% of bench cycles without "
           "a command, %.2f %% of exchanges with feedback over a cycle old\n",
           (unsigned long long)ps->exchanges, ps->nominal_ns / 1e3, ps->cycle_ns / 1e3,
           f.phase_mean_us, f.phase_dev_p99_us, f.drift_ppm, f.period_p99_us, f.period_max_us,
           100 * f.cycles_no_cmd_share, 100 * f.fb_late_share);
    return bad;
}

/* Whether the first move started in the servo cycle at [motion] start_s, held there by
 * hilbench.hold (docs/linuxcnc.md): then it starts at the same tick every run. A
 * program that reached the planner after start_s (a start-up slower than start_s)
 * starts when it got there. null: no start_s, or no motion. */
static json_t *first_move_held(const struct lcnc *l, json_t *o)
{
    json_t *m = json_object_get(o, "motion_start_s");
    double t0 = l->s->motion.start_s;
    if (!(t0 > 0) || !json_is_number(m))
        return json_null();
    double t = json_number_value(m);
    double slack = scenario_servo_s(l->s) + 1.0 / l->s->bench.frame_hz;
    return json_boolean(t >= t0 && t < t0 + slack);
}

/* What LinuxCNC said and did, from hil-display's status, into summary.json's keys. */
static int report_status(const struct lcnc *l, json_t *o, json_t *st, const char *why)
{
    const char *result = st ? json_string_value(json_object_get(st, "result")) : NULL;
    const char *error = st ? json_string_value(json_object_get(st, "error")) : NULL;
    json_t *bs = st ? json_object_get(st, "bench_s") : NULL;
    int bad = json_object_set_new(o, "controller", json_string("linuxcnc"));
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
    bad |= json_object_set_new(o, "linuxcnc.messages",
                               json_is_array(msgs) ? json_incref(msgs) : json_array());
    bad |= json_object_set_new(o, "linuxcnc.ended_by", json_string(why));
    if (l->have_port)
        bad |= json_object_set_new(o, "linuxcnc.servo_periods",
                                   json_integer((json_int_t)l->port.st.periods));
    bad |= json_object_set_new(o, "linuxcnc.sysv_segments_removed",
                               json_integer((json_int_t)l->sysv_removed));
    bad |= json_object_set_new(o, "linuxcnc.killed_at_shutdown", json_boolean(l->killed_leftovers));
    bad |= json_object_set_new(o, "linuxcnc.first_move_held", first_move_held(l, o));
    return bad;
}

int lcnc_report(struct lcnc *l, json_t *o, bool killed, const char *why)
{
    json_t *st = read_status(l);
    int bad = report_status(l, o, st, why);
    if (l->have_port && l->s->bench.mode == SCEN_REALTIME)
        bad |= report_rt(l, o);
    if (bad)
        fprintf(stderr, "hil: summary.json: out of memory for LinuxCNC's keys\n");
    /* What LinuxCNC said, in its own words. */
    json_t *msgs = st ? json_object_get(st, "messages") : NULL;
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
    const char *result = st ? json_string_value(json_object_get(st, "result")) : NULL;
    const char *error = st ? json_string_value(json_object_get(st, "error")) : NULL;
    int rc = 0;
    if (!st) {
        printf("  LinuxCNC's front end left no status (%s/display.json)\n", l->confdir);
        rc = -1;
    } else if (result && !strcmp(result, "done")) {
        printf("  LinuxCNC ran %s to its end; the run ended on its word\n", l->program);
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
    json_t *held = json_object_get(o, "linuxcnc.first_move_held");
    if (json_is_false(held))
        printf("  LinuxCNC's first move started at %.4f s, not at [motion] start_s = %g s: the "
               "program reached the planner later (start-up took longer, or no hilbench.hold "
               "on motion.feed-inhibit), so its start is not a fixed tick; a later start_s "
               "gives it one\n",
               json_number_value(json_object_get(o, "motion_start_s")), l->s->motion.start_s);
    if (l->failed)
        rc = -1;
    json_decref(st);
    return rc;
}
