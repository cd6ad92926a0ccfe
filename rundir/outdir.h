/* outdir: the directories hil writes its results into (a run directory, a sweep's).
 *
 * A run directory is the record of one run, and other things may sit where a user
 * points --out: another run writing there right now, the scenario and params files
 * being run, someone else's files, links planted by another user. outdir_claim takes
 * a directory for one command:
 *
 *   - it creates it if needed (mkdir -p, 0755) and opens it without following a link
 *     (a symbolic link as the last component is refused: give the real directory);
 *   - the directory must be the user's own and not writable by every user, so nobody
 *     else can plant files in it while the command runs;
 *   - the command holds an exclusive flock on it until outdir_release (or its exit): a
 *     second command given the same directory is refused before it touches anything,
 *     naming the holder's pid;
 *   - it must be empty, or carry the marker file of its kind (".hil-run", ".hil-sweep")
 *     that outdir_claim writes: a non-empty directory that is not a directory of that
 *     kind is refused;
 *   - none of the outputs may be one of the inputs (same file): --out set to the folder
 *     of the scenario and params being run would overwrite them;
 *   - the outputs left by an earlier command are removed (the links, not what they
 *     point to), so every output is created afresh.
 * outdir_fopen then creates an output with O_CREAT | O_EXCL | O_NOFOLLOW: a link or a
 * hard link put in its place is never written through.
 *
 *     struct outdir d;
 *     if (outdir_claim(&d, "runs/x", "run", inputs, outputs, &e) < 0) die(e.msg);
 *     FILE *f = outdir_fopen(d.path, "summary.json", &e);
 *     ...
 *     outdir_release(&d);
 *
 * Paths are at most OUTDIR_MAX characters, so every file name inside fits the 1024-byte
 * buffers of the commands. Not thread-safe per struct outdir. */
#ifndef HIL_RUNDIR_OUTDIR_H
#define HIL_RUNDIR_OUTDIR_H

#include <stdbool.h>
#include <stdio.h>
#include <sys/types.h>

#include "common/err.h"

#define OUTDIR_MAX 900

struct outdir {
    char path[OUTDIR_MAX + 1];
    int fd; /* the directory, locked; -1 when released */
};

/* Claims path for a command of kind ("run", "sweep": the marker is ".hil-<kind>").
 * inputs: NULL-terminated paths of the files the command reads (may be NULL);
 * outputs: NULL-terminated names the command writes inside (may be NULL). Returns 0,
 * or -ENAMETOOLONG, -ELOOP (a link), -ENOTDIR, -EPERM (another user's, or writable by
 * all), -EBUSY (another command holds it), -ENOTEMPTY (not empty and not of this
 * kind), -EEXIST (an output is an input), or an errno of mkdir/open; the message names
 * the directory and what to do. */
int outdir_claim(struct outdir *d, const char *path, const char *kind,
                 const char *const *inputs, const char *const *outputs, struct hb_err *e);

/* outdir_claim for a command that goes on as another user (root running a bench as
 * the user LinuxCNC runs as, hil/linuxcnc.h): the directory must be owner's, and a
 * new one is made by owner (a child that becomes it), so root gives nothing away. */
int outdir_claim_for(struct outdir *d, const char *path, const char *kind,
                     const char *const *inputs, const char *const *outputs, uid_t owner,
                     gid_t group, struct hb_err *e);

/* Creates dir/name afresh for writing (0644): removes what is there (a link is removed,
 * not followed) and opens with O_CREAT | O_EXCL | O_NOFOLLOW. Returns the stream, or
 * NULL with the message in e. */
FILE *outdir_fopen(const char *dir, const char *name, struct hb_err *e);

/* Closes the stream opened by outdir_fopen. Returns 0, or the negative errno of the
 * first write that failed (-ENOSPC, -EIO, ...): the file is then removed, and the
 * message names dir/name and the errno. */
int outdir_fclose(FILE *f, const char *dir, const char *name, struct hb_err *e);

/* Releases the lock (the directory and its files stay). */
void outdir_release(struct outdir *d);

/* Creates dir and its parents (like mkdir -p). Returns 0 or negative errno. */
int outdir_mkdirs(const char *dir);

#endif
