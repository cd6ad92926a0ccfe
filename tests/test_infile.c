/* test_infile: opening a named input (common/infile.h) against its header and POSIX:
 * - a regular file opens, with its size, and reads back byte for byte (binary zeros
 *   too) with one NUL after the data that the length does not count;
 * - the limit: a file of exactly max_bytes is read, one byte more is -EFBIG;
 * - what is no regular file is refused by name, and never blocks: a directory
 *   (-EISDIR), a FIFO with and without a writer, /dev/zero, /dev/null, a terminal,
 *   an empty file and a pseudo-file of /proc (size 0: -EINVAL), a socket (refused);
 * - a missing path is -ENOENT; a file the user may not read is -EACCES (as another
 *   user: root reads everything);
 * - infile_open and infile_read follow a symbolic link (and refuse what it points to
 *   as they would the file itself); infile_read_own refuses a link (-ELOOP) and a
 *   file another user owns (-EPERM), and reads our own;
 * - every message names the path; a NULL struct hb_err * still returns the code.
 * A watchdog (alarm) turns a read that blocks into a failed run. */
#include <errno.h>
#include <fcntl.h>
#include <pwd.h>
#include <signal.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include "common/infile.h"
#include "tests/check.h"
#include "tests/unit.h"

static char dir[128];

/* dir/name, in one of a few static buffers. */
static const char *in_dir(const char *name)
{
    return unit_path(dir, name);
}

/* Writes n bytes of data to dir/name; returns the path. */
static const char *put(const char *name, const void *data, size_t n)
{
    return unit_write(in_dir(name), data, n);
}

static void on_alarm(int sig)
{
    (void)sig;
    static const char msg[] = "test_infile: a call blocked for 20 s\n";
    if (write(2, msg, sizeof msg - 1) < 0)
        _exit(2);
    _exit(2);
}

/* infile_open of path, closing what it opened; the code, message in e. */
static int try_open(const char *path, int64_t max, int64_t *size, struct hb_err *e)
{
    FILE *f = NULL;
    e->msg[0] = 0;
    int rc = infile_open(&f, path, max, size, e);
    if (rc == 0 && f)
        fclose(f);
    return rc;
}

/* The shape of infile_read and infile_read_own, which the try_ helpers share. */
typedef int reader_fn(const char *, int64_t, uint8_t **, size_t *, struct hb_err *);

/* read (infile_read or infile_read_own) of path, freeing the buffer; the code. */
static int try_reader(reader_fn *read, const char *path, int64_t max, struct hb_err *e)
{
    uint8_t *buf = NULL;
    size_t len = 0;
    e->msg[0] = 0;
    int rc = read(path, max, &buf, &len, e);
    free(buf);
    return rc;
}

/* infile_read of path, freeing the buffer; the code. */
static int try_read(const char *path, int64_t max, struct hb_err *e)
{
    return try_reader(infile_read, path, max, e);
}

/* infile_read_own of path, freeing the buffer; the code. */
static int try_read_own(const char *path, int64_t max, struct hb_err *e)
{
    return try_reader(infile_read_own, path, max, e);
}

/* A child that becomes user pw and calls infile_open (own: infile_read_own) on path;
 * its code as the exit status (negated), 100 when it could not become pw. */
static int as_user(const struct passwd *pw, const char *path, bool own)
{
    fflush(stdout);
    pid_t pid = fork();
    if (pid == 0) {
        if (setgid(pw->pw_gid) < 0 || setuid(pw->pw_uid) < 0)
            _exit(100);
        struct hb_err e;
        int rc = own ? try_read_own(path, INFILE_MAX_INI, &e) : try_open(path, 1000, NULL, &e);
        _exit(rc < 0 ? -rc : 0);
    }
    int st = unit_exit_status(pid);
    if (st < 0)
        return 101;
    return st == 100 ? 100 : -st;
}

int main(void)
{
    signal(SIGALRM, on_alarm);
    alarm(20);
    signal(SIGPIPE, SIG_IGN);
    if (!unit_scratch(dir, sizeof dir, "test_infile", 0755))
        return check_done();
    struct hb_err e;

    CHECK_CASE("a regular file opens with its size and reads as written")
    {
        const char *p = put("plain.txt", "line one\nline two\n", 18);
        FILE *f = NULL;
        int64_t size = -1;
        int rc = infile_open(&f, p, 1000, &size, &e);
        char line[64] = "";
        CHECK(rc == 0 && f && size == 18, "rc %d, size %lld: %s", rc, (long long)size, e.msg);
        CHECK(f && fgets(line, sizeof line, f) && !strcmp(line, "line one\n"), "read '%s'",
              line);
        if (f)
            fclose(f);
        rc = infile_open(&f, p, 1000, NULL, &e);
        CHECK(rc == 0 && f, "size may be NULL: rc %d", rc);
        if (f)
            fclose(f);
    }

    CHECK_CASE("infile_read: every byte, zeros too, and one NUL the length does not count")
    {
        static const uint8_t data[] = {'a', 0, 'b', 0xff, 0, '\n', 'z'};
        const char *p = put("bin.dat", data, sizeof data);
        uint8_t *buf = NULL;
        size_t len = 0;
        int rc = infile_read(p, 1000, &buf, &len, &e);
        CHECK(rc == 0 && buf && len == sizeof data && !memcmp(buf, data, len) && buf[len] == 0,
              "rc %d, %zu bytes: %s", rc, len, e.msg);
        free(buf);
    }

    CHECK_CASE("a file of exactly max_bytes is read; one byte more is -EFBIG by name")
    {
        char data[101];
        memset(data, 'x', sizeof data);
        const char *p = put("hundred.txt", data, 100);
        uint8_t *buf = NULL;
        size_t len = 0;
        int rc = infile_read(p, 100, &buf, &len, &e);
        CHECK(rc == 0 && len == 100, "at the limit: rc %d, %zu: %s", rc, len, e.msg);
        free(buf);
        int64_t size = 0;
        CHECK(try_open(p, 100, &size, &e) == 0 && size == 100, "open at the limit: %s", e.msg);
        p = put("hundred1.txt", data, 101);
        rc = try_read(p, 100, &e);
        CHECK(rc == -EFBIG && strstr(e.msg, p), "read over the limit: rc %d: %s", rc, e.msg);
        rc = try_open(p, 100, NULL, &e);
        CHECK(rc == -EFBIG && strstr(e.msg, p), "open over the limit: rc %d: %s", rc, e.msg);
        rc = try_open(p, 0, NULL, &e);
        CHECK(rc == -EFBIG, "a limit of 0: rc %d: %s", rc, e.msg);
    }

    CHECK_CASE("an empty file is -EINVAL by name, not an empty input")
    {
        const char *p = put("empty.ini", "", 0);
        int rc = try_open(p, 1000, NULL, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, p), "open: rc %d: %s", rc, e.msg);
        rc = try_read(p, 1000, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, p), "read: rc %d: %s", rc, e.msg);
    }

    CHECK_CASE("a missing path is -ENOENT by name")
    {
        const char *p = in_dir("no-such-file");
        int rc = try_open(p, 1000, NULL, &e);
        CHECK(rc == -ENOENT && strstr(e.msg, p), "open: rc %d: %s", rc, e.msg);
        rc = try_read(p, 1000, &e);
        CHECK(rc == -ENOENT && strstr(e.msg, p), "read: rc %d: %s", rc, e.msg);
        CHECK(infile_read(p, 1000, &(uint8_t *){NULL}, &(size_t){0}, NULL) == -ENOENT,
              "a NULL e still returns the code");
    }

    CHECK_CASE("a directory is -EISDIR by name")
    {
        int rc = try_open(dir, INFILE_MAX_DATA, NULL, &e);
        CHECK(rc == -EISDIR && strstr(e.msg, dir), "open: rc %d: %s", rc, e.msg);
        rc = try_read("/", INFILE_MAX_DATA, &e);
        CHECK(rc == -EISDIR && strstr(e.msg, "/"), "read /: rc %d: %s", rc, e.msg);
    }

    CHECK_CASE("a FIFO is -EINVAL at once, with no writer and with one")
    {
        const char *p = in_dir("fifo");
        if (mkfifo(p, 0644) < 0)
            CHECK_FAIL("mkfifo %s: %s", p, strerror(errno));
        int rc = try_open(p, 1000, NULL, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, p), "no writer: rc %d: %s", rc, e.msg);
        /* A writer that keeps it open and writes: a read would get data, then block. */
        int w = open(p, O_RDWR | O_NONBLOCK);
        if (w < 0 || write(w, "[s]\nk = 1\n", 10) != 10)
            CHECK_FAIL("writer: %s", strerror(errno));
        rc = try_read(p, 1000, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, p), "with a writer: rc %d: %s", rc, e.msg);
        if (w >= 0)
            close(w);
    }

    CHECK_CASE("devices are -EINVAL by name: /dev/zero, /dev/null, a terminal")
    {
        static const char *const devs[] = {"/dev/zero", "/dev/null", "/dev/urandom"};
        for (size_t i = 0; i < sizeof devs / sizeof *devs; i++) {
            int rc = try_read(devs[i], INFILE_MAX_DATA, &e);
            CHECK(rc == -EINVAL && strstr(e.msg, devs[i]), "%s: rc %d: %s", devs[i], rc, e.msg);
        }
        /* A terminal with nobody typing would block a read for ever. */
        int m = posix_openpt(O_RDWR | O_NOCTTY);
        const char *pts = m >= 0 && grantpt(m) == 0 && unlockpt(m) == 0 ? ptsname(m) : NULL;
        if (!pts) {
            CHECK_FAIL("no pseudo-terminal: %s", strerror(errno));
        } else {
            char name[64];
            snprintf(name, sizeof name, "%s", pts);
            int rc = try_read(name, INFILE_MAX_DATA, &e);
            CHECK(rc == -EINVAL && strstr(e.msg, name), "%s: rc %d: %s", name, rc, e.msg);
        }
        if (m >= 0)
            close(m);
    }

    CHECK_CASE("a pseudo-file of /proc (size 0) is -EINVAL, not read as empty")
    {
        int rc = try_read("/proc/self/status", INFILE_MAX_DATA, &e);
        CHECK(rc == -EINVAL && strstr(e.msg, "/proc/self/status"), "rc %d: %s", rc, e.msg);
    }

    CHECK_CASE("a socket is refused by name")
    {
        /* open(2) of a socket fails with ENXIO before anything can look at it. */
        const char *p = in_dir("sock");
        int s = socket(AF_UNIX, SOCK_STREAM, 0);
        struct sockaddr_un a = {.sun_family = AF_UNIX};
        snprintf(a.sun_path, sizeof a.sun_path, "%s", p);
        if (s < 0 || bind(s, (struct sockaddr *)&a, sizeof a) < 0 || listen(s, 1) < 0)
            CHECK_FAIL("socket %s: %s", p, strerror(errno));
        int rc = try_read(p, 1000, &e);
        CHECK(rc < 0 && strstr(e.msg, p), "rc %d: %s", rc, e.msg);
        if (s >= 0)
            close(s);
    }

    CHECK_CASE("a link is followed by infile_open and infile_read, to what it points to")
    {
        const char *target = put("target.ini", "[s]\nk = 1\n", 10);
        const char *link = in_dir("link.ini");
        const char *dlink = in_dir("dirlink");
        const char *dangling = in_dir("dangling");
        if (symlink(target, link) < 0 || symlink(dir, dlink) < 0 ||
            symlink(in_dir("nowhere"), dangling) < 0)
            CHECK_FAIL("symlink: %s", strerror(errno));
        int64_t size = 0;
        CHECK(try_open(link, 1000, &size, &e) == 0 && size == 10, "to a file: %s", e.msg);
        uint8_t *buf = NULL;
        size_t len = 0;
        int rc = infile_read(link, 1000, &buf, &len, &e);
        CHECK(rc == 0 && len == 10 && !memcmp(buf, "[s]\nk = 1\n", 10), "read: rc %d: %s", rc,
              e.msg);
        free(buf);
        rc = try_open(dlink, 1000, NULL, &e);
        CHECK(rc == -EISDIR && strstr(e.msg, dlink), "to a directory: rc %d: %s", rc, e.msg);
        rc = try_open(dangling, 1000, NULL, &e);
        CHECK(rc == -ENOENT && strstr(e.msg, dangling), "dangling: rc %d: %s", rc, e.msg);
    }

    CHECK_CASE("infile_read_own reads our file and refuses a link to it (-ELOOP)")
    {
        const char *own = put("summary.json", "{\"ok\": true}\n", 13);
        const char *link = in_dir("summary-link.json");
        if (symlink(own, link) < 0)
            CHECK_FAIL("symlink: %s", strerror(errno));
        uint8_t *buf = NULL;
        size_t len = 0;
        int rc = infile_read_own(own, 1000, &buf, &len, &e);
        CHECK(rc == 0 && len == 13 && buf && buf[13] == 0, "own: rc %d: %s", rc, e.msg);
        free(buf);
        rc = try_read_own(link, 1000, &e);
        CHECK(rc == -ELOOP && strstr(e.msg, link), "link: rc %d: %s", rc, e.msg);
        /* The checks of infile_read hold too. */
        rc = try_read_own(put("own-empty", "", 0), 1000, &e);
        CHECK(rc == -EINVAL, "empty: rc %d: %s", rc, e.msg);
        rc = try_read_own(own, 5, &e);
        CHECK(rc == -EFBIG, "over the limit: rc %d: %s", rc, e.msg);
        rc = try_read_own(dir, 1000, &e);
        CHECK(rc == -EISDIR, "a directory: rc %d: %s", rc, e.msg);
    }

    /* Another user: root reads every file, so what a user may not read is seen as one. */
    struct passwd *pw = getpwnam("nobody");
    CHECK_CASE("another user's file: infile_read reads it, infile_read_own refuses it")
    {
        CHECK(geteuid() == 0 && pw, "this case needs root and the user nobody");
        if (geteuid() != 0 || !pw)
            break;
        const char *theirs = put("theirs.json", "{\"planted\": 1}\n", 15);
        if (chown(theirs, pw->pw_uid, pw->pw_gid) < 0)
            CHECK_FAIL("chown: %s", strerror(errno));
        CHECK(try_read(theirs, 1000, &e) == 0, "infile_read: %s", e.msg);
        int rc = try_read_own(theirs, 1000, &e);
        CHECK(rc == -EPERM && strstr(e.msg, theirs), "infile_read_own: rc %d: %s", rc, e.msg);
        /* And the other way round: root's file, to nobody, is not nobody's own. */
        chmod(dir, 0755);
        const char *roots = put("roots.json", "{}\n", 3);
        chmod(roots, 0644);
        rc = as_user(pw, roots, true);
        CHECK(rc == -EPERM, "root's file read as nobody's own: rc %d", rc);
    }

    CHECK_CASE("a file the user may not read is -EACCES by name")
    {
        CHECK(geteuid() == 0 && pw, "this case needs root and the user nobody");
        if (geteuid() != 0 || !pw)
            break;
        const char *secret = put("secret.ini", "[s]\nk = 1\n", 10);
        chmod(secret, 0600);
        int rc = as_user(pw, secret, false);
        CHECK(rc == -EACCES, "as nobody: rc %d", rc);
        chmod(secret, 0644);
        rc = as_user(pw, secret, false);
        CHECK(rc == 0, "made readable, as nobody: rc %d", rc);
    }

    unit_rm_rf(dir, "test_infile");
    return check_done();
}
