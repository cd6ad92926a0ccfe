/* unit: the file and child chores several unit tests share (test_outdir, test_infile,
 * test_conf, test_supervise, test_lockinfo), so that each test spells out only what it
 * checks. A chore that fails records a set-up failure (CHECK_FAIL) naming the path, which
 * fails the case it runs in.
 * Header-only, beside tests/check.h; a test uses the helpers it needs.
 */
#ifndef HIL_TESTS_UNIT_H
#define HIL_TESTS_UNIT_H

#include <errno.h>
#include <stdbool.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include "tests/check.h"

#define UNIT_FN static __attribute__((unused))

/* dir/name in one of eight static buffers, so that a case may hold several paths at once. */
UNIT_FN const char *unit_path(const char *dir, const char *name)
{
    static char paths[8][1200];
    static int k;
    char *p = paths[k++ % 8];
    snprintf(p, sizeof paths[0], "%s/%s", dir, name);
    return p;
}

/* Writes n bytes of data as the whole of path; returns path, for a case to go on with. */
UNIT_FN const char *unit_write(const char *path, const void *data, size_t n)
{
    FILE *f = fopen(path, "w");
    if (!f || fwrite(data, 1, n, f) != n || fclose(f) != 0)
        CHECK_FAIL("cannot write %s: %s", path, strerror(errno));
    return path;
}

/* The contents of path in buf of size bytes, cut to fit and NUL-ended ("" unreadable). */
UNIT_FN const char *unit_read_into(const char *path, char *buf, size_t size)
{
    FILE *f = fopen(path, "r");
    size_t n = f ? fread(buf, 1, size - 1, f) : 0;
    buf[n] = 0;
    if (f)
        fclose(f);
    return buf;
}

/* Ends a child that runs until its pipe go closes: kill with sig first (0: none), close
 * go, reap it, so that no child outlives the case that forked it. */
UNIT_FN void unit_end_child(pid_t pid, int go, int sig)
{
    if (sig)
        kill(pid, sig);
    close(go);
    waitpid(pid, NULL, 0);
}

/* Makes the scratch directory /tmp/<who>.<pid> of this run in dir, with mode; false
 * after a set-up failure, when the test has nowhere to work and ends. */
UNIT_FN bool unit_scratch(char *dir, size_t size, const char *who, mode_t mode)
{
    snprintf(dir, size, "/tmp/%s.%d", who, (int)getpid());
    if (mkdir(dir, mode) < 0) {
        CHECK_FAIL("mkdir %s: %s", dir, strerror(errno));
        return false;
    }
    return true;
}

/* Makes the pipes go and ready and forks: the pid, 0 in the child; -1 after a set-up
 * failure (the pipes closed), for the children a case holds until it closes go. */
UNIT_FN pid_t unit_fork_piped(int go[2], int ready[2])
{
    if (pipe(go) < 0) {
        CHECK_FAIL("pipe: %s", strerror(errno));
        return -1;
    }
    if (pipe(ready) < 0) {
        CHECK_FAIL("pipe: %s", strerror(errno));
        close(go[0]);
        close(go[1]);
        return -1;
    }
    fflush(stdout);
    pid_t pid = fork();
    if (pid < 0) {
        CHECK_FAIL("fork: %s", strerror(errno));
        for (int i = 0; i < 2; i++) {
            close(go[i]);
            close(ready[i]);
        }
    }
    return pid;
}

/* The exit status of child pid once reaped; -1 when it did not exit (a signal), so that
 * a child that dies never reads as a code it returned. */
UNIT_FN int unit_exit_status(pid_t pid)
{
    int st;
    if (pid < 0 || waitpid(pid, &st, 0) != pid || !WIFEXITED(st))
        return -1;
    return WEXITSTATUS(st);
}

/* Removes dir and all below it, saying so on stderr for who when it cannot: a test's
 * scratch directory goes when the test ends. */
UNIT_FN void unit_rm_rf(const char *dir, const char *who)
{
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
    if (system(cmd) != 0)
        fprintf(stderr, "%s: could not remove %s\n", who, dir);
}

#endif
