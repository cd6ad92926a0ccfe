/* test_lockinfo: who holds a flock (common/lockinfo.h) against flock(2) itself, with
 * locks held by children forked here, on the two file systems the bench locks on (the
 * disk of /tmp and the tmpfs of /dev/shm):
 * - no lock: 0; our own lock: our pid;
 * - a child's exclusive or shared lock: the child's pid, while our LOCK_NB is refused;
 *   a stopped child still holds it;
 * - released (LOCK_UN, a normal exit, SIGKILL): 0, and our own LOCK_NB succeeds;
 * - a process blocked waiting for the lock is not its holder; once the holder is
 *   killed, the waiter holds it and is named;
 * - a POSIX record lock (fcntl) is no flock: 0;
 * - among many locks (a child holding some on other files) only the file's own counts.
 * A child reports on a pipe when it holds its lock (or waits for it); it goes when the
 * pipe we hold closes or it is killed. */
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "common/lockinfo.h"
#include "tests/check.h"
#include "tests/unit.h"

enum how { EXCL, SHARED, POSIX, WAITER };

struct child {
    pid_t pid;
    int go;    /* our write end: closing it lets the child exit */
    int ready; /* the child's reports */
};

/* A byte from fd within ms; -1 on none. */
static int byte_within(int fd, int ms)
{
    struct pollfd p = {.fd = fd, .events = POLLIN};
    char b;
    if (poll(&p, 1, ms) != 1 || read(fd, &b, 1) != 1)
        return -1;
    return (unsigned char)b;
}

/* Forks a child that opens path and locks it as how; returns once it reports. A WAITER
 * reports before its blocking flock and again once it holds the lock. */
static struct child lock_in_child(const char *path, enum how how)
{
    struct child c = {.pid = -1, .go = -1, .ready = -1};
    int go[2], ready[2];
    pid_t pid = unit_fork_piped(go, ready);
    if (pid < 0)
        return c;
    if (pid == 0) {
        /* Only its own pipes: an earlier child's go end held here would keep it alive. */
        for (int fd = 3; fd < 1024; fd++)
            if (fd != go[0] && fd != ready[1])
                close(fd);
        int fd = open(path, O_RDWR);
        if (fd < 0)
            _exit(3);
        if (how == WAITER && write(ready[1], "w", 1) != 1)
            _exit(4);
        if (how == POSIX) {
            struct flock fl = {.l_type = F_WRLCK, .l_whence = SEEK_SET};
            if (fcntl(fd, F_SETLK, &fl) < 0)
                _exit(5);
        } else if (flock(fd, how == SHARED ? LOCK_SH
                             : how == EXCL ? LOCK_EX | LOCK_NB
                                           : LOCK_EX) < 0) {
            _exit(6);
        }
        if (write(ready[1], "l", 1) != 1)
            _exit(7);
        char b;
        while (read(go[0], &b, 1) > 0) /* until we close it */
            if (b == 'u' && (flock(fd, LOCK_UN) < 0 || write(ready[1], "u", 1) != 1))
                _exit(8);
        _exit(0);
    }
    close(go[0]);
    close(ready[1]);
    c.pid = pid;
    c.go = go[1];
    c.ready = ready[0];
    int want = how == WAITER ? 'w' : 'l';
    if (byte_within(c.ready, 5000) != want)
        CHECK_FAIL("the child did not report its lock (%s)", path);
    return c;
}

/* Ends a child: kill with sig, or (sig 0) close its pipe and let it exit 0. Reaped. */
static void end_child(struct child *c, int sig)
{
    if (c->pid <= 0)
        return;
    unit_end_child(c->pid, c->go, sig);
    close(c->ready);
    c->pid = -1;
}

static int holder_of(const char *path)
{
    struct stat st;
    if (stat(path, &st) < 0) {
        CHECK_FAIL("stat %s: %s", path, strerror(errno));
        return -1;
    }
    return lockinfo_holder(&st);
}

/* Whether a LOCK_EX | LOCK_NB of our own on path is granted (and then dropped). */
static bool we_may_lock(const char *path)
{
    int fd = open(path, O_RDWR);
    bool ok = fd >= 0 && flock(fd, LOCK_EX | LOCK_NB) == 0;
    if (fd >= 0)
        close(fd);
    return ok;
}

/* Whether /proc/locks lists pid as blocked on a flock ("-> FLOCK"), within 5 s. */
static bool listed_waiting(pid_t pid)
{
    for (int i = 0; i < 500; i++) {
        FILE *f = fopen("/proc/locks", "r");
        char line[256];
        bool seen = false;
        while (f && !seen && fgets(line, sizeof line, f)) {
            char tag[8], type[16];
            int p;
            seen = sscanf(line, "%*d: %7s %15s %*s %*s %d", tag, type, &p) == 3 &&
                   !strcmp(tag, "->") && !strcmp(type, "FLOCK") && p == pid;
        }
        if (f)
            fclose(f);
        if (seen)
            return true;
        nanosleep(&(struct timespec){0, 10000000}, NULL);
    }
    return false;
}

static void new_file(const char *path)
{
    int fd = open(path, O_RDWR | O_CREAT | O_TRUNC, 0644);
    if (fd < 0 || write(fd, "x", 1) != 1)
        CHECK_FAIL("create %s: %s", path, strerror(errno));
    if (fd >= 0)
        close(fd);
}

int main(void)
{
    char dirs[2][128];
    snprintf(dirs[0], sizeof dirs[0], "/tmp/test_lockinfo.%d", (int)getpid());
    snprintf(dirs[1], sizeof dirs[1], "/dev/shm/test_lockinfo.%d", (int)getpid());
    static const char *const fs[] = {"/tmp", "/dev/shm"};

    for (int d = 0; d < 2; d++) {
        const char *dir = dirs[d];
        if (mkdir(dir, 0755) < 0) {
            CHECK_FAIL("mkdir %s: %s", dir, strerror(errno));
            continue;
        }
        char path[300], other[300];
        snprintf(path, sizeof path, "%s/lock", dir);
        snprintf(other, sizeof other, "%s/other", dir);
        new_file(path);
        new_file(other);

        CHECK_CASE("%s: a file nobody locks has no holder", fs[d])
        {
            CHECK(holder_of(path) == 0, "holder %d", holder_of(path));
        }

        CHECK_CASE("%s: our own lock names us", fs[d])
        {
            int fd = open(path, O_RDWR);
            bool locked = fd >= 0 && flock(fd, LOCK_EX | LOCK_NB) == 0;
            CHECK(locked, "flock: %s", strerror(errno));
            int h = holder_of(path);
            CHECK(h == getpid(), "holder %d, we are %d", h, (int)getpid());
            if (fd >= 0)
                close(fd);
            CHECK(holder_of(path) == 0, "after close: holder %d", holder_of(path));
        }

        CHECK_CASE("%s: a child's exclusive lock names it; it goes with a normal exit", fs[d])
        {
            struct child c = lock_in_child(path, EXCL);
            int h = holder_of(path);
            CHECK(h == c.pid && c.pid > 0, "holder %d, child %d", h, (int)c.pid);
            CHECK(!we_may_lock(path), "our LOCK_NB was granted while the child held it");
            CHECK(holder_of(other) == 0, "another file: holder %d", holder_of(other));
            end_child(&c, 0);
            CHECK(holder_of(path) == 0, "after its exit: holder %d", holder_of(path));
            CHECK(we_may_lock(path), "our LOCK_NB was refused after its exit");
        }

        CHECK_CASE("%s: a child's shared lock names it", fs[d])
        {
            struct child c = lock_in_child(path, SHARED);
            int h = holder_of(path);
            CHECK(h == c.pid && c.pid > 0, "holder %d, child %d", h, (int)c.pid);
            CHECK(!we_may_lock(path), "our exclusive LOCK_NB was granted");
            end_child(&c, 0);
            CHECK(holder_of(path) == 0, "after its exit: holder %d", holder_of(path));
        }

        CHECK_CASE("%s: a stopped child still holds; SIGKILL releases", fs[d])
        {
            struct child c = lock_in_child(path, EXCL);
            kill(c.pid, SIGSTOP);
            int st;
            waitpid(c.pid, &st, WUNTRACED);
            int h = holder_of(path);
            CHECK(WIFSTOPPED(st) && h == c.pid, "stopped: holder %d, child %d", h, (int)c.pid);
            end_child(&c, SIGKILL);
            CHECK(holder_of(path) == 0, "after SIGKILL: holder %d", holder_of(path));
            CHECK(we_may_lock(path), "our LOCK_NB was refused after SIGKILL");
        }

        CHECK_CASE("%s: LOCK_UN by a living child releases", fs[d])
        {
            struct child c = lock_in_child(path, EXCL);
            CHECK(holder_of(path) == c.pid, "held: holder %d", holder_of(path));
            bool told = write(c.go, "u", 1) == 1 && byte_within(c.ready, 5000) == 'u';
            CHECK(told, "the child did not report its LOCK_UN");
            CHECK(holder_of(path) == 0, "unlocked: holder %d", holder_of(path));
            end_child(&c, 0);
        }

        CHECK_CASE("%s: a waiter is not the holder; it is once the holder dies", fs[d])
        {
            struct child h = lock_in_child(path, EXCL);
            struct child w = lock_in_child(path, WAITER);
            CHECK(listed_waiting(w.pid), "the waiter %d never showed as blocked", (int)w.pid);
            int got = holder_of(path);
            CHECK(got == h.pid, "holder %d; holder child %d, waiter %d", got, (int)h.pid,
                  (int)w.pid);
            end_child(&h, SIGKILL);
            CHECK(byte_within(w.ready, 5000) == 'l', "the waiter did not get the lock");
            got = holder_of(path);
            CHECK(got == w.pid, "holder %d, the waiter %d", got, (int)w.pid);
            end_child(&w, SIGKILL);
            CHECK(holder_of(path) == 0, "both gone: holder %d", holder_of(path));
        }

        CHECK_CASE("%s: a POSIX record lock is no flock: no holder", fs[d])
        {
            struct child c = lock_in_child(path, POSIX);
            struct flock fl = {.l_type = F_WRLCK, .l_whence = SEEK_SET};
            int fd = open(path, O_RDWR);
            bool busy = fd >= 0 && fcntl(fd, F_GETLK, &fl) == 0 && fl.l_pid == c.pid;
            if (fd >= 0)
                close(fd);
            CHECK(busy, "the child's record lock is not seen by F_GETLK");
            CHECK(holder_of(path) == 0, "holder %d, child %d", holder_of(path), (int)c.pid);
            end_child(&c, 0);
        }

        CHECK_CASE("%s: among many locks only the file's own counts", fs[d])
        {
            enum { N = 40 };
            char many[N][300];
            struct child c[N];
            for (int i = 0; i < N; i++) {
                snprintf(many[i], sizeof many[i], "%s/many.%d", dir, i);
                new_file(many[i]);
            }
            /* Every other file locked, each by a child of its own. */
            for (int i = 0; i < N; i += 2)
                c[i] = lock_in_child(many[i], EXCL);
            int wrong = 0;
            for (int i = 0; i < N; i++) {
                int h = holder_of(many[i]);
                int want = i % 2 ? 0 : c[i].pid;
                if (h != want && wrong++ < 3)
                    CHECK(h == want, "%s: holder %d, not %d", many[i], h, want);
            }
            CHECK(wrong == 0, "%d of %d files with the wrong holder", wrong, N);
            for (int i = 0; i < N; i += 2)
                end_child(&c[i], SIGKILL);
            for (int i = 0; i < N; i++)
                unlink(many[i]);
        }

        unlink(path);
        unlink(other);
        rmdir(dir);
    }
    return check_done();
}
