/* test_outdir: claiming a results directory (rundir/outdir.h) against the promises of its
 * header, with directories, links and rival claimers made here:
 * - a new directory (parents too) is made 0755, ours, with the marker .hil-<kind>; an
 *   empty one gets the marker; a directory of this kind is claimed again, the listed
 *   outputs of the earlier command removed (a link, not what it points to) and other
 *   files kept; release keeps the directory and its files;
 * - refused, touching nothing: a non-empty directory without the marker, or with the
 *   marker of another kind (-ENOTEMPTY); a symbolic link in place of the directory,
 *   dangling or not (-ELOOP); a file (-ENOTDIR); a directory writable by every user or
 *   another user's (-EPERM; writable by its group is allowed); an output that is an
 *   input, by any name or a hard link (-EEXIST); a path of 0 or over OUTDIR_MAX
 *   characters (-ENAMETOOLONG, and nothing made);
 * - one claimer at a time: a second claim, in this process or another, is -EBUSY naming
 *   the holder's pid and removes none of the holder's outputs; the lock goes with
 *   outdir_release, the holder's exit or its SIGKILL; of several processes claiming one
 *   new directory at once exactly one gets it;
 * - outdir_fopen writes a new file 0644 and never through a link or hard link planted at
 *   its name; outdir_fclose of a write that failed returns its errno and removes the file;
 * - outdir_claim_for: the directory is the bench user's, made so when new; root's own is
 *   refused. */
#include <errno.h>
#include <fcntl.h>
#include <pwd.h>
#include <signal.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "rundir/outdir.h"
#include "tests/check.h"
#include "tests/unit.h"

static char base[128];

/* base/name, in one of a few static buffers. */
static const char *at(const char *name)
{
    return unit_path(base, name);
}

/* Writes text as the whole of path; returns path. */
static const char *put(const char *path, const char *text)
{
    return unit_write(path, text, strlen(text));
}

/* The contents of path ("" when unreadable), in a static buffer. */
static const char *slurp(const char *path)
{
    static char buf[4096];
    return unit_read_into(path, buf, sizeof buf);
}

static bool exists(const char *path)
{
    struct stat st;
    return lstat(path, &st) == 0;
}

static bool has_marker(const char *dir, const char *kind)
{
    char m[1300];
    snprintf(m, sizeof m, "%s/.hil-%s", dir, kind);
    struct stat st;
    return lstat(m, &st) == 0 && S_ISREG(st.st_mode);
}

/* The number of entries of dir other than . and .., -1 when it cannot be read. */
static int entries(const char *dir)
{
    char cmd[1400];
    snprintf(cmd, sizeof cmd, "ls -A '%s' 2>/dev/null | wc -l", dir);
    FILE *p = popen(cmd, "r");
    int n = -1;
    if (p && fscanf(p, "%d", &n) != 1)
        n = -1;
    if (p)
        pclose(p);
    return n;
}

static int claim(struct outdir *d, const char *path, const char *const *in,
                 const char *const *out, struct hb_err *e)
{
    e->msg[0] = 0;
    return outdir_claim(d, path, "run", in, out, e);
}

/* base/name claimed once and released: a run directory of an earlier command, for the
 * cases that claim it again. The check names the path, which names the case. */
static const char *run_dir(const char *name)
{
    const char *p = at(name);
    struct outdir d;
    struct hb_err e;
    CHECK(claim(&d, p, NULL, NULL, &e) == 0, "first claim of %s: %s", p, e.msg);
    outdir_release(&d);
    return p;
}

struct holder {
    pid_t pid;
    int go; /* closing it lets the child exit */
};

/* A child that claims path for a run with outputs and holds it until go closes (it
 * exits without outdir_release). pid -1 when it could not claim. */
static struct holder hold_in_child(const char *path, const char *const *out)
{
    struct holder h = {.pid = -1, .go = -1};
    int go[2], ready[2];
    pid_t pid = unit_fork_piped(go, ready);
    if (pid < 0)
        return h;
    if (pid == 0) {
        close(go[1]);
        close(ready[0]);
        struct outdir d;
        struct hb_err e;
        char r = claim(&d, path, NULL, out, &e) == 0 ? 'y' : 'n';
        if (write(ready[1], &r, 1) != 1)
            _exit(3);
        char b;
        while (read(go[0], &b, 1) > 0)
            ;
        _exit(0);
    }
    close(go[0]);
    close(ready[1]);
    char r = 0;
    if (read(ready[0], &r, 1) != 1 || r != 'y') {
        CHECK_FAIL("the child could not claim %s", path);
        unit_end_child(pid, go[1], SIGKILL);
    } else {
        h.pid = pid;
        h.go = go[1];
    }
    close(ready[0]);
    return h;
}

static void end_holder(struct holder *h, int sig)
{
    if (h->pid <= 0)
        return;
    unit_end_child(h->pid, h->go, sig);
    h->pid = -1;
}

/* A child that claims path and exits with -rc (0 on success). */
static int claim_in_child(const char *path)
{
    fflush(stdout);
    pid_t pid = fork();
    if (pid == 0) {
        struct outdir d;
        struct hb_err e;
        int rc = claim(&d, path, NULL, NULL, &e);
        _exit(rc < 0 ? -rc : 0);
    }
    int st = unit_exit_status(pid);
    return st < 0 ? 1000 : -st;
}

int main(void)
{
    umask(022);
    signal(SIGPIPE, SIG_IGN);
    if (!unit_scratch(base, sizeof base, "test_outdir", 0755))
        return check_done();
    struct hb_err e;
    struct outdir d;

    CHECK_CASE("a new directory and its parents are made 0755, ours, with the marker") {
        const char *p = at("new/a/b/run1");
        int rc = claim(&d, p, NULL, NULL, &e);
        struct stat st, fst;
        CHECK(rc == 0, "rc %d: %s", rc, e.msg);
        CHECK(stat(p, &st) == 0 && S_ISDIR(st.st_mode) && (st.st_mode & 07777) == 0755 &&
                  st.st_uid == geteuid(),
              "mode %04o uid %u", (unsigned)(st.st_mode & 07777), (unsigned)st.st_uid);
        CHECK(has_marker(p, "run") && slurp(at("new/a/b/run1/.hil-run"))[0],
              "no marker with words in it");
        CHECK(!strcmp(d.path, p) && d.fd >= 0 && fstat(d.fd, &fst) == 0 &&
                  fst.st_ino == st.st_ino,
              "d.path '%s', d.fd %d is not the directory", d.path, d.fd);
        outdir_release(&d);
        CHECK(d.fd == -1 && has_marker(p, "run"), "released: fd %d, the directory stays", d.fd);
    }

    CHECK_CASE("an empty directory is claimed and gets the marker") {
        const char *p = at("empty");
        mkdir(p, 0755);
        int rc = claim(&d, p, NULL, NULL, &e);
        CHECK(rc == 0 && has_marker(p, "run") && entries(p) == 1, "rc %d: %s", rc, e.msg);
        outdir_release(&d);
    }

    CHECK_CASE("a run directory again: the listed outputs go (a link, not its target)") {
        const char *p = run_dir("again");
        const char *target = put(at("precious.txt"), "keep me\n");
        put(at("again/summary.json"), "{}\n");
        put(at("again/notes.txt"), "the user's own\n");
        if (symlink(target, at("again/run.lcm")) < 0)
            CHECK_FAIL("symlink: %s", strerror(errno));
        static const char *const outs[] = {"summary.json", "run.lcm", "plot.png", NULL};
        int rc = claim(&d, p, NULL, outs, &e);
        CHECK(rc == 0, "rc %d: %s", rc, e.msg);
        CHECK(!exists(at("again/summary.json")) && !exists(at("again/run.lcm")),
              "an output of the earlier run is still there");
        CHECK(exists(at("again/notes.txt")), "a file that is no output was removed");
        CHECK(!strcmp(slurp(target), "keep me\n"), "the link's target changed: '%s'",
              slurp(target));
        outdir_release(&d);
    }

    CHECK_CASE("a non-empty directory without the marker is refused, untouched") {
        const char *p = at("theirs");
        mkdir(p, 0755);
        put(at("theirs/thesis.tex"), "years of work\n");
        static const char *const outs[] = {"thesis.tex", NULL};
        int rc = claim(&d, p, NULL, outs, &e);
        CHECK(rc == -ENOTEMPTY && strstr(e.msg, p) && strstr(e.msg, "thesis.tex"), "rc %d: %s",
              rc, e.msg);
        CHECK(!strcmp(slurp(at("theirs/thesis.tex")), "years of work\n") &&
                  !has_marker(p, "run") && entries(p) == 1,
              "the directory was changed");
        if (rc == 0)
            outdir_release(&d);
    }

    CHECK_CASE("a directory of another kind is refused (-ENOTEMPTY)") {
        const char *p = at("sweep");
        struct outdir s;
        int rc = outdir_claim(&s, p, "sweep", NULL, NULL, &e);
        CHECK(rc == 0 && has_marker(p, "sweep"), "the sweep's claim: rc %d: %s", rc, e.msg);
        if (rc == 0)
            outdir_release(&s);
        rc = claim(&d, p, NULL, NULL, &e);
        CHECK(rc == -ENOTEMPTY && !has_marker(p, "run"), "as a run: rc %d: %s", rc, e.msg);
        if (rc == 0)
            outdir_release(&d);
    }

    CHECK_CASE("a symbolic link in place of the directory is refused (-ELOOP)") {
        const char *real = at("real");
        mkdir(real, 0755);
        const char *link = at("link");
        const char *dangling = at("dangling");
        const char *nowhere = at("nowhere");
        if (symlink(real, link) < 0 || symlink(nowhere, dangling) < 0)
            CHECK_FAIL("symlink: %s", strerror(errno));
        int rc = claim(&d, link, NULL, NULL, &e);
        CHECK(rc == -ELOOP && strstr(e.msg, link), "to a directory: rc %d: %s", rc, e.msg);
        CHECK(entries(real) == 0, "the link's target was written into");
        if (rc == 0)
            outdir_release(&d);
        rc = claim(&d, dangling, NULL, NULL, &e);
        CHECK(rc == -ELOOP && !exists(nowhere), "dangling: rc %d, target made %d: %s", rc,
              exists(nowhere), e.msg);
        if (rc == 0)
            outdir_release(&d);
    }

    CHECK_CASE("a file in place of the directory, or of a parent, is -ENOTDIR") {
        const char *f = put(at("afile"), "x\n");
        int rc = claim(&d, f, NULL, NULL, &e);
        CHECK(rc == -ENOTDIR && strstr(e.msg, f), "rc %d: %s", rc, e.msg);
        rc = claim(&d, at("afile/sub"), NULL, NULL, &e);
        CHECK(rc == -ENOTDIR, "under a file: rc %d: %s", rc, e.msg);
        CHECK(!strcmp(slurp(f), "x\n"), "the file changed");
    }

    CHECK_CASE("a directory every user may write to is refused; its group may write") {
        static const mode_t bad[] = {0777, 0757, 01777, 0703};
        for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
            const char *p = at("open");
            rmdir(p);
            mkdir(p, 0755);
            chmod(p, bad[i]);
            int rc = claim(&d, p, NULL, NULL, &e);
            CHECK(rc == -EPERM && strstr(e.msg, p) && entries(p) == 0, "mode %04o: rc %d: %s",
                  (unsigned)bad[i], rc, e.msg);
            if (rc == 0)
                outdir_release(&d);
        }
        const char *g = at("group");
        mkdir(g, 0755);
        chmod(g, 0775);
        int rc = claim(&d, g, NULL, NULL, &e);
        CHECK(rc == 0, "mode 0775: rc %d: %s", rc, e.msg);
        if (rc == 0)
            outdir_release(&d);
    }

    struct passwd *pw = getpwnam("nobody");
    CHECK_CASE("another user's directory is refused (-EPERM), untouched") {
        CHECK(geteuid() == 0 && pw, "this case needs root and the user nobody");
        if (geteuid() != 0 || !pw)
            break;
        const char *p = at("nobodys");
        mkdir(p, 0755);
        if (chown(p, pw->pw_uid, pw->pw_gid) < 0)
            CHECK_FAIL("chown: %s", strerror(errno));
        int rc = claim(&d, p, NULL, NULL, &e);
        CHECK(rc == -EPERM && strstr(e.msg, p) && entries(p) == 0, "rc %d: %s", rc, e.msg);
        if (rc == 0)
            outdir_release(&d);
    }

    CHECK_CASE("an output that is an input is refused (-EEXIST), by any name") {
        const char *p = run_dir("inputs");
        const char *params = put(at("inputs/params.ini"), "[plant]\nmass_kg = 80\n");
        static const char *const outs[] = {"summary.json", "params.ini", NULL};
        const char *in1[] = {params, NULL};
        int rc = claim(&d, p, in1, outs, &e);
        CHECK(rc == -EEXIST && strstr(e.msg, "params.ini"), "same name: rc %d: %s", rc, e.msg);
        if (rc == 0)
            outdir_release(&d);
        char roundabout[1300];
        snprintf(roundabout, sizeof roundabout, "%s/../inputs/./params.ini", p);
        const char *in2[] = {at("nonexistent.ini"), roundabout, NULL};
        rc = claim(&d, p, in2, outs, &e);
        CHECK(rc == -EEXIST, "another name of it: rc %d: %s", rc, e.msg);
        if (rc == 0)
            outdir_release(&d);
        CHECK(!strcmp(slurp(params), "[plant]\nmass_kg = 80\n"), "the input changed");
        /* A hard link to an input elsewhere, under an output's name. */
        const char *scen = put(at("scenario.ini"), "[bench]\nduration_s = 1\n");
        unlink(params);
        if (link(scen, params) < 0)
            CHECK_FAIL("link: %s", strerror(errno));
        const char *in3[] = {scen, NULL};
        rc = claim(&d, p, in3, outs, &e);
        CHECK(rc == -EEXIST && exists(params), "hard link: rc %d: %s", rc, e.msg);
        if (rc == 0)
            outdir_release(&d);
        CHECK(!strcmp(slurp(scen), "[bench]\nduration_s = 1\n"), "the input changed");
    }

    CHECK_CASE("a symbolic link to an input at an output's name never harms the input") {
        const char *p = run_dir("inlink");
        const char *scen = put(at("scen2.ini"), "[bench]\nduration_s = 2\n");
        if (symlink(scen, at("inlink/scenario.ini")) < 0)
            CHECK_FAIL("symlink: %s", strerror(errno));
        static const char *const outs[] = {"scenario.ini", NULL};
        const char *in[] = {scen, NULL};
        int rc = claim(&d, p, in, outs, &e);
        CHECK(rc == -EEXIST || (rc == 0 && !exists(at("inlink/scenario.ini"))), "rc %d: %s", rc,
              e.msg);
        CHECK(!strcmp(slurp(scen), "[bench]\nduration_s = 2\n"), "the input changed");
        if (rc == 0)
            outdir_release(&d);
    }

    CHECK_CASE("a path of 0 or over OUTDIR_MAX characters is -ENAMETOOLONG; nothing made") {
        /* Components of 98 characters (a name may have 255), cut to OUTDIR_MAX + 1. */
        char p[OUTDIR_MAX + 200];
        int n = snprintf(p, sizeof p, "%s/long", base);
        while (n <= OUTDIR_MAX) {
            p[n] = '/';
            memset(p + n + 1, 'd', 98);
            n += 99;
        }
        p[OUTDIR_MAX + 1] = 0;
        if (p[OUTDIR_MAX] == '/')
            p[OUTDIR_MAX] = 'e';
        int rc = claim(&d, p, NULL, NULL, &e);
        CHECK(rc == -ENAMETOOLONG, "%zu characters: rc %d: %s", strlen(p), rc, e.msg);
        CHECK(!exists(p), "the refused directory of %zu characters was made", strlen(p));
        if (rc == 0)
            outdir_release(&d);
        p[OUTDIR_MAX] = 0;
        if (p[OUTDIR_MAX - 1] == '/')
            p[OUTDIR_MAX - 1] = 'e';
        rc = claim(&d, p, NULL, NULL, &e);
        CHECK(rc == 0 && has_marker(p, "run"), "%zu characters: rc %d: %s", strlen(p), rc,
              e.msg);
        if (rc == 0)
            outdir_release(&d);
        char cwd[1024];
        rc = -1;
        if (getcwd(cwd, sizeof cwd) && chdir(base) == 0) {
            int before = entries(".");
            rc = claim(&d, "", NULL, NULL, &e);
            CHECK(rc == -ENAMETOOLONG && entries(".") == before, "'': rc %d: %s", rc, e.msg);
            if (rc == 0)
                outdir_release(&d);
            if (chdir(cwd) < 0)
                CHECK_FAIL("chdir back: %s", strerror(errno));
        } else {
            CHECK_FAIL("chdir %s: %s", base, strerror(errno));
        }
    }

    CHECK_CASE("a second claim in this process is -EBUSY naming us; after release it's ok") {
        const char *p = at("twice");
        struct outdir d2;
        int rc = claim(&d, p, NULL, NULL, &e);
        CHECK(rc == 0, "first: rc %d: %s", rc, e.msg);
        char pid[32];
        snprintf(pid, sizeof pid, "pid %d", (int)getpid());
        rc = claim(&d2, p, NULL, NULL, &e);
        CHECK(rc == -EBUSY && strstr(e.msg, pid) && strstr(e.msg, p), "second: rc %d: %s", rc,
              e.msg);
        outdir_release(&d);
        rc = claim(&d2, p, NULL, NULL, &e);
        CHECK(rc == 0, "after release: rc %d: %s", rc, e.msg);
        if (rc == 0)
            outdir_release(&d2);
    }

    CHECK_CASE("a claim another process holds is -EBUSY naming it, its outputs kept") {
        const char *p = at("held");
        static const char *const outs[] = {"summary.json", NULL};
        struct holder h = hold_in_child(p, outs);
        put(at("held/summary.json"), "the holder's\n");
        char pid[32];
        snprintf(pid, sizeof pid, "pid %d", (int)h.pid);
        int rc = claim(&d, p, NULL, outs, &e);
        CHECK(rc == -EBUSY && strstr(e.msg, pid), "rc %d (holder %d): %s", rc, (int)h.pid,
              e.msg);
        CHECK(!strcmp(slurp(at("held/summary.json")), "the holder's\n"),
              "the holder's output was touched");
        if (rc == 0)
            outdir_release(&d);
        end_holder(&h, 0);
        rc = claim(&d, p, NULL, outs, &e);
        CHECK(rc == 0 && !exists(at("held/summary.json")), "after its exit: rc %d: %s", rc,
              e.msg);
        if (rc == 0)
            outdir_release(&d);
    }

    CHECK_CASE("the lock goes with a SIGKILL of its holder, and with outdir_release") {
        const char *p = at("killed");
        struct holder h = hold_in_child(p, NULL);
        int rc = claim(&d, p, NULL, NULL, &e);
        CHECK(rc == -EBUSY, "held: rc %d: %s", rc, e.msg);
        end_holder(&h, SIGKILL);
        rc = claim(&d, p, NULL, NULL, &e);
        CHECK(rc == 0, "after SIGKILL: rc %d: %s", rc, e.msg);
        int child = claim_in_child(p);
        CHECK(child == -EBUSY, "a child while we hold it: %d", child);
        outdir_release(&d);
        child = claim_in_child(p);
        CHECK(child == 0, "a child after our release: %d", child);
    }

    CHECK_CASE("of processes claiming one new directory at once, exactly one gets it") {
        enum { N = 8 };
        for (int round = 0; round < 5; round++) {
            char name[64];
            snprintf(name, sizeof name, "race%d/run", round);
            const char *p = at(name);
            int start[2], res[2], done[2];
            if (pipe(start) < 0 || pipe(res) < 0 || pipe(done) < 0) {
                CHECK_FAIL("pipe: %s", strerror(errno));
                break;
            }
            fflush(stdout);
            pid_t kids[N];
            for (int i = 0; i < N; i++) {
                kids[i] = fork();
                if (kids[i] == 0) {
                    close(start[1]);
                    close(res[0]);
                    close(done[1]);
                    char b;
                    if (read(start[0], &b, 1) != 0) /* all go when it closes */
                        _exit(3);
                    struct outdir k;
                    struct hb_err ke;
                    int rc = claim(&k, p, NULL, NULL, &ke);
                    int code = -rc;
                    if (write(res[1], &code, sizeof code) != sizeof code)
                        _exit(4);
                    /* Held until every rival has tried (done closes). */
                    while (read(done[0], &b, 1) > 0)
                        ;
                    _exit(0);
                }
            }
            close(start[0]);
            close(res[1]);
            close(done[0]);
            close(start[1]);
            int won = 0, busy = 0, other = 0, code, last = 0;
            for (int i = 0; i < N && read(res[0], &code, sizeof code) == sizeof code; i++) {
                if (code == 0) {
                    won++;
                } else if (code == EBUSY) {
                    busy++;
                } else {
                    other++;
                    last = code;
                }
            }
            close(res[0]);
            close(done[1]);
            for (int i = 0; i < N; i++)
                if (kids[i] > 0)
                    waitpid(kids[i], NULL, 0);
            CHECK(won == 1 && busy == N - 1 && other == 0,
                  "round %d: %d won, %d busy, %d other (last %s)", round, won, busy, other,
                  other ? strerror(last) : "-");
        }
    }

    CHECK_CASE("outdir_fopen writes a new file 0644, never through a planted link") {
        const char *p = at("files");
        CHECK(claim(&d, p, NULL, NULL, &e) == 0, "claim: %s", e.msg);
        const char *victim = put(at("victim.txt"), "not yours\n");
        if (symlink(victim, at("files/summary.json")) < 0 ||
            link(victim, at("files/events.csv")) < 0)
            CHECK_FAIL("planting: %s", strerror(errno));
        put(at("files/old.txt"), "old contents that are longer\n");
        static const char *const names[] = {"summary.json", "events.csv", "old.txt", "new.txt"};
        for (size_t i = 0; i < sizeof names / sizeof *names; i++) {
            FILE *f = outdir_fopen(p, names[i], &e);
            CHECK(f != NULL, "%s: %s", names[i], e.msg);
            if (!f)
                continue;
            fprintf(f, "written %zu\n", i);
            int rc = outdir_fclose(f, p, names[i], &e);
            char path[1300], want[32];
            snprintf(path, sizeof path, "%s/%s", p, names[i]);
            snprintf(want, sizeof want, "written %zu\n", i);
            struct stat st;
            CHECK(rc == 0 && lstat(path, &st) == 0 && S_ISREG(st.st_mode) &&
                      (st.st_mode & 07777) == 0644 && st.st_nlink == 1 &&
                      !strcmp(slurp(path), want),
                  "%s: rc %d, '%s': %s", names[i], rc, slurp(path), e.msg);
        }
        CHECK(!strcmp(slurp(victim), "not yours\n"), "written through a link: '%s'",
              slurp(victim));
        outdir_release(&d);
    }

    CHECK_CASE("outdir_fclose of a write that failed returns its errno, the file gone") {
        /* A file size limit makes write(2) fail with EFBIG past it. */
        const char *p = at("full");
        CHECK(claim(&d, p, NULL, NULL, &e) == 0, "claim: %s", e.msg);
        int fds[2];
        if (pipe(fds) < 0)
            CHECK_FAIL("pipe: %s", strerror(errno));
        fflush(stdout);
        pid_t pid = fork();
        if (pid == 0) {
            signal(SIGXFSZ, SIG_IGN);
            struct rlimit rl = {.rlim_cur = 1000, .rlim_max = RLIM_INFINITY};
            setrlimit(RLIMIT_FSIZE, &rl);
            struct hb_err ce = {{0}};
            FILE *f = outdir_fopen(p, "big.csv", &ce);
            int rc = -1;
            if (f) {
                for (int i = 0; i < 1000; i++)
                    fprintf(f, "%d,%d,%d\n", i, i * i, i * i * i);
                rc = outdir_fclose(f, p, "big.csv", &ce);
            }
            if (write(fds[1], &rc, sizeof rc) < 0 || write(fds[1], ce.msg, sizeof ce.msg) < 0)
                _exit(3);
            _exit(0);
        }
        close(fds[1]);
        int rc = 0;
        char msg[1024] = "";
        if (read(fds[0], &rc, sizeof rc) != sizeof rc || read(fds[0], msg, sizeof msg) <= 0)
            CHECK_FAIL("the child said nothing");
        close(fds[0]);
        waitpid(pid, NULL, 0);
        msg[sizeof msg - 1] = 0;
        CHECK(rc == -EFBIG && strstr(msg, "big.csv"), "rc %d: %s", rc, msg);
        CHECK(!exists(at("full/big.csv")), "the cut file is still there");
        outdir_release(&d);
    }

    CHECK_CASE("outdir_claim_for: the bench user's directory, made so when new") {
        CHECK(geteuid() == 0 && pw, "this case needs root and the user nobody");
        if (geteuid() != 0 || !pw)
            break;
        /* Under a parent nobody may not write to: made by root and given away. */
        const char *p = at("for/run");
        int rc = outdir_claim_for(&d, p, "run", NULL, NULL, pw->pw_uid, pw->pw_gid, &e);
        struct stat st;
        CHECK(rc == 0 && stat(p, &st) == 0 && st.st_uid == pw->pw_uid &&
                  (st.st_mode & 07777) == 0755 && has_marker(p, "run"),
              "rc %d, uid %u: %s", rc, (unsigned)st.st_uid, e.msg);
        if (rc == 0)
            outdir_release(&d);
        /* Under a parent of nobody's: made by nobody. */
        const char *parent = at("nobodys-parent");
        mkdir(parent, 0755);
        if (chown(parent, pw->pw_uid, pw->pw_gid) < 0)
            CHECK_FAIL("chown: %s", strerror(errno));
        const char *q = at("nobodys-parent/run");
        rc = outdir_claim_for(&d, q, "run", NULL, NULL, pw->pw_uid, pw->pw_gid, &e);
        CHECK(rc == 0 && stat(q, &st) == 0 && st.st_uid == pw->pw_uid &&
                  st.st_gid == pw->pw_gid,
              "rc %d, uid %u: %s", rc, (unsigned)st.st_uid, e.msg);
        if (rc == 0)
            outdir_release(&d);
        /* Root's own directory is not the bench user's. */
        const char *r = at("roots");
        mkdir(r, 0755);
        rc = outdir_claim_for(&d, r, "run", NULL, NULL, pw->pw_uid, pw->pw_gid, &e);
        CHECK(rc == -EPERM && entries(r) == 0, "root's: rc %d: %s", rc, e.msg);
        if (rc == 0)
            outdir_release(&d);
    }

    unit_rm_rf(base, "test_outdir");
    return check_done();
}
