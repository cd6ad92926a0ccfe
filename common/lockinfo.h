/* lockinfo: who holds a flock(2) on a file, in the kernel's own words (/proc/locks).
 *
 * Several parts of the bench tell a live owner by a lock it holds (shared-memory
 * segments, run directories): the lock goes when the process dies, however it dies,
 * and unlike a pid written into a file it cannot be forged. When the lock is busy, the
 * message should name the process that holds it; this finds it.
 *
 *     struct stat st; fstat(fd, &st);
 *     if (flock(fd, LOCK_EX | LOCK_NB) < 0) printf("held by pid %d\n", lockinfo_holder(&st));
 *
 * Linux only (/proc/locks). Thread-safe. */
#ifndef HIL_COMMON_LOCKINFO_H
#define HIL_COMMON_LOCKINFO_H

#include <sys/stat.h>

/* The pid holding a FLOCK lock on the file st describes, or 0 when none is listed
 * (or /proc/locks cannot be read). */
int lockinfo_holder(const struct stat *st);

#endif
