#include "hil/runscope.h"

#include <ctype.h>
#include <errno.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "common/timeutil.h"
#include "hil/commands.h"

int runscope_start(struct runscope *s, const char *self, const char *addr, const char *instance,
                   const char *runs_dir, const char *log_path, struct hb_err *e)
{
    memset(s, 0, sizeof *s);
    int p[2];
    if (pipe(p) < 0)
        return hb_err_set(e, -errno, "pipe: %s", strerror(errno));
    char fdarg[16];
    snprintf(fdarg, sizeof fdarg, "%d", p[1]);
    fflush(stdout);
    fflush(stderr);
    pid_t pid = fork();
    if (pid < 0) {
        int err = errno;
        close(p[0]);
        close(p[1]);
        return hb_err_set(e, -err, "fork: %s", strerror(err));
    }
    if (pid == 0) {
        close(p[0]);
        /* Stopped by hil run, not by the terminal's Ctrl-C (as the daemons). */
        hil_child_detach(log_path, 0);
        char *argv[] = {(char *)self, "scope", "--listen", (char *)addr, "--instance",
                        (char *)instance, "--runs", (char *)runs_dir, "--ready-fd", fdarg, NULL};
        execv(self, argv);
        fprintf(stderr, "cannot start %s scope: %s\n", self, strerror(errno));
        _exit(127);
    }
    close(p[1]);
    s->pid = pid;
    size_t got = 0;
    int64_t deadline = hb_now_ns() + 10000000000LL;
    int rc = 0;
    for (;;) {
        int64_t left = (deadline - hb_now_ns()) / 1000000;
        if (left <= 0) {
            rc = -ETIMEDOUT;
            break;
        }
        struct pollfd pf = {p[0], POLLIN, 0};
        int n = poll(&pf, 1, (int)left);
        if (n < 0 && errno == EINTR)
            continue;
        if (n <= 0) {
            rc = -ETIMEDOUT;
            break;
        }
        ssize_t r = read(p[0], s->url + got, sizeof s->url - 1 - got);
        if (r < 0 && errno == EINTR)
            continue;
        if (r <= 0) {
            rc = -EIO; /* closed without a line: it failed */
            break;
        }
        got += (size_t)r;
        s->url[got] = 0;
        char *nl = strchr(s->url, '\n');
        if (nl) {
            *nl = 0;
            break;
        }
        if (got == sizeof s->url - 1) {
            rc = -EIO;
            break;
        }
    }
    close(p[0]);
    if (rc < 0) {
        runscope_stop(s);
        return hb_err_set(e, -EIO, "--scope %s: hil scope did not start (%s); see %s", addr,
                           rc == -ETIMEDOUT ? "no answer in 10 s" : "it exited", log_path);
    }
    return 0;
}

void runscope_stop(struct runscope *s)
{
    if (s->pid <= 0)
        return;
    kill(s->pid, SIGTERM);
    int64_t t0 = hb_now_ns();
    for (;;) {
        if (waitpid(s->pid, NULL, WNOHANG) == s->pid)
            break;
        if (hb_now_ns() - t0 > 3000000000LL) {
            kill(s->pid, SIGKILL);
            waitpid(s->pid, NULL, 0);
            break;
        }
        hb_sleep_ns(5000000);
    }
    s->pid = 0;
}

/* PORT, HOST:PORT, [V6]:PORT: what --listen takes, and not a scenario file or option. */
static int looks_like_addr(const char *a)
{
    if (!a[0] || a[0] == '-' || strchr(a, '/') || strstr(a, ".ini"))
        return 0;
    const char *c = strrchr(a, ':');
    const char *port = c ? c + 1 : a;
    if (!*port)
        return 0;
    for (const char *q = port; *q; q++)
        if (!isdigit((unsigned char)*q))
            return 0;
    return 1;
}

int runscope_fix_argv(int argc, char **argv)
{
    static char joined[8][300];
    int out = 1, nj = 0;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--") ) {
            while (i < argc)
                argv[out++] = argv[i++];
            break;
        }
        if (!strcmp(argv[i], "--scope") && i + 1 < argc && looks_like_addr(argv[i + 1]) && nj < 8) {
            snprintf(joined[nj], sizeof joined[nj], "--scope=%s", argv[i + 1]);
            argv[out++] = joined[nj++];
            i++;
            continue;
        }
        argv[out++] = argv[i];
    }
    argv[out] = NULL;
    return out;
}
