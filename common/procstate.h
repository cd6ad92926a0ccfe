/* procstate: what a process is doing, in the kernel's words (/proc/PID/stat), for
 * messages about a bench that stands still: a stopped process (SIGSTOP, a debugger)
 * and a dead one look the same from a segment, and the way out differs.
 *
 *     printf("logd (pid %d) %s\n", pid, procstate_says(pid));  // "is stopped (SIGSTOP?)"
 *
 * Linux only. Thread-safe. */
#ifndef HIL_COMMON_PROCSTATE_H
#define HIL_COMMON_PROCSTATE_H

#include <sys/types.h>

/* The state letter of pid (R, S, D, T, t, Z, ...), or 0 when there is no such process. */
char procstate_of(pid_t pid);

/* A phrase for it: "is stopped by a signal (SIGSTOP or SIGTSTP; SIGCONT resumes it)",
 * "is stopped by a debugger", "is dead", "is a zombie", "is waiting in the kernel
 * (uninterruptible)", "is running", "is sleeping". */
const char *procstate_says(pid_t pid);

#endif
