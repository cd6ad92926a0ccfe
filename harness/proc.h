/* proc: starting helper processes from tests, with a time limit, capturing what
 * they print (so a failing test can show it), and killing them.
 *
 *     char out[4096];
 *     int st = proc_run((char *[]){"build/bin/plantd", "--help", NULL}, out, sizeof out, 10);
 *     CHECK(st == 0, "exit %d: %s", st, out);
 *
 * Header-only, for the tests, the benchmarks and the tools that drive the bench's
 * programs (harness/: nothing in a daemon includes it). */
#ifndef HIL_HARNESS_PROC_H
#define HIL_HARNESS_PROC_H

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

/* Directory of the build (HIL_BUILD, default "build"). */
static inline const char *proc_build(void)
{
    const char *b = getenv("HIL_BUILD");
    return b && b[0] ? b : "build";
}

/* "<build>/bin/<name>" in a static buffer (one per call site is enough for tests). */
static inline const char *proc_bin(const char *name, char *buf, size_t len)
{
    snprintf(buf, len, "%s/bin/%s", proc_build(), name);
    return buf;
}

/* Starts argv with stdout and stderr going to the file out_path (NULL: inherited).
 * Returns the pid. */
static inline pid_t proc_start(char *const argv[], const char *out_path)
{
    fflush(stdout);
    fflush(stderr);
    pid_t p = fork();
    if (p == 0) {
        if (out_path) {
            int fd = open(out_path, O_WRONLY | O_CREAT | O_APPEND, 0644);
            if (fd >= 0) {
                dup2(fd, 1);
                dup2(fd, 2);
                close(fd);
            }
        }
        execv(argv[0], argv);
        fprintf(stderr, "exec %s: %s\n", argv[0], strerror(errno));
        _exit(127);
    }
    return p;
}

/* Waits up to timeout_s for pid; kills it (SIGKILL) when it runs over. Returns the
 * exit status (0..255), 128+signal when killed by a signal, or -1 on a timeout. */
static inline int proc_wait(pid_t pid, double timeout_s)
{
    struct timespec t0, t;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (;;) {
        int st;
        pid_t r = waitpid(pid, &st, WNOHANG);
        if (r == pid)
            return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
        clock_gettime(CLOCK_MONOTONIC, &t);
        if ((t.tv_sec - t0.tv_sec) + (t.tv_nsec - t0.tv_nsec) / 1e9 > timeout_s) {
            kill(pid, SIGKILL);
            waitpid(pid, &st, 0);
            return -1;
        }
        usleep(2000);
    }
}

/* Reads a whole file into buf (NUL-terminated, truncated to len). */
static inline void proc_slurp(const char *path, char *buf, size_t len)
{
    buf[0] = 0;
    FILE *f = fopen(path, "r");
    if (!f)
        return;
    size_t n = fread(buf, 1, len - 1, f);
    buf[n] = 0;
    fclose(f);
}

/* The pid of a child of parent whose command name (comm) is name, or -1: a test's own
 * processes only, never a search by name across the machine. */
static inline pid_t proc_child(pid_t parent, const char *name)
{
    DIR *d = opendir("/proc");
    struct dirent *de;
    pid_t found = -1;
    while (d && found < 0 && (de = readdir(d))) {
        char path[300], st[512];
        snprintf(path, sizeof path, "/proc/%s/stat", de->d_name);
        proc_slurp(path, st, sizeof st);
        /* pid (comm) state ppid ...: comm may hold spaces and parentheses. */
        char *open = strchr(st, '('), *close = strrchr(st, ')');
        int ppid;
        if (!open || !close || sscanf(close + 1, " %*c %d", &ppid) != 1 || ppid != parent)
            continue;
        if ((size_t)(close - open - 1) == strlen(name) && !strncmp(open + 1, name, strlen(name)))
            found = (pid_t)atoi(de->d_name);
    }
    if (d)
        closedir(d);
    return found;
}

/* Runs argv to completion (timeout_s), its output captured into out. */
static inline int proc_run(char *const argv[], char *out, size_t outlen, double timeout_s)
{
    char path[] = "/tmp/hil-proc-XXXXXX";
    int fd = mkstemp(path);
    if (fd >= 0)
        close(fd);
    int st = proc_wait(proc_start(argv, path), timeout_s);
    proc_slurp(path, out, outlen);
    unlink(path);
    return st;
}

/* Runs `<build>/bin/hil run SCENARIO --out OUT --instance INSTANCE ARGS...` (args:
 * NULL-terminated, passed as they are, e.g. "--set", "bench.duration_s=2", "--quiet"),
 * its output captured into log. Returns as proc_run. */
static inline int proc_hil_run(const char *scen, const char *out, const char *instance,
                        const char *const *args, char *log, size_t len, double timeout_s)
{
    char hil[300];
    proc_bin("hil", hil, sizeof hil);
    char *argv[64] = {hil, "run", (char *)scen, "--out", (char *)out, "--instance",
                      (char *)instance};
    int n = 7;
    for (int i = 0; args && args[i] && n < 63; i++)
        argv[n++] = (char *)args[i];
    argv[n] = NULL;
    return proc_run(argv, log, len, timeout_s);
}

#endif
