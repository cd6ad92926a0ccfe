#include "common/procstate.h"

#include <stdio.h>
#include <string.h>

char procstate_of(pid_t pid)
{
    if (pid <= 0)
        return 0;
    char path[64], buf[512];
    snprintf(path, sizeof path, "/proc/%d/stat", (int)pid);
    FILE *f = fopen(path, "r");
    if (!f)
        return 0;
    size_t n = fread(buf, 1, sizeof buf - 1, f);
    fclose(f);
    buf[n] = 0;
    /* pid (comm) state ...: comm may hold spaces and parentheses. */
    const char *rp = strrchr(buf, ')');
    return rp && rp[1] == ' ' && rp[2] ? rp[2] : 0;
}

const char *procstate_says(pid_t pid)
{
    switch (procstate_of(pid)) {
    case 0:
    case 'X':
        return "is dead";
    case 'Z':
        return "is a zombie (dead, not yet reaped)";
    case 'T':
        return "is stopped by a signal (SIGSTOP or SIGTSTP; SIGCONT resumes it)";
    case 't':
        return "is stopped by a debugger";
    case 'D':
        return "is waiting in the kernel (uninterruptible)";
    case 'R':
        return "is running";
    default:
        return "is sleeping";
    }
}
